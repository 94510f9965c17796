/* test_examples.c: the multi-block examples (issue 4) through the real
   `esgd run` ($ESG_BIN/esgd, default ./bin/esgd): each converges and shows
   its property, read back from report.json, and the multi-block outputs
   (Plot3D, VTK .vtm + .vts with f and g, CGNS with 1-to-1 records from the
   shared edges) hold every block. */
#include "esg_cgns.h"
#include "esg_json.h"
#include "esg_writer.h"

#include <check.h>
#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <signal.h>
#include <spawn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

extern char **environ;

#define RUN_TIMEOUT_S 120.0

static char esgd[4096];
static char tmpdir[256];

static void setup(void)
{
    const char *bin = getenv("ESG_BIN");
    snprintf(esgd, sizeof esgd, "%s/esgd", bin && bin[0] ? bin : "./bin");
    snprintf(tmpdir, sizeof tmpdir, "/tmp/esg_test_examples_XXXXXX");
    ck_assert_ptr_nonnull(mkdtemp(tmpdir));
}

static void rm_rf(const char *path)
{
    struct stat sb;
    if (lstat(path, &sb) != 0)
        return;
    if (S_ISDIR(sb.st_mode)) {
        DIR *d = opendir(path);
        if (d) {
            struct dirent *e;
            while ((e = readdir(d))) {
                if (strcmp(e->d_name, ".") == 0 || strcmp(e->d_name, "..") == 0)
                    continue;
                char sub[4096];
                snprintf(sub, sizeof sub, "%s/%s", path, e->d_name);
                rm_rf(sub);
            }
            closedir(d);
        }
        rmdir(path);
    } else {
        unlink(path);
    }
}

static void teardown(void) { rm_rf(tmpdir); }

static char *slurp(const char *path)
{
    FILE *fp = fopen(path, "rb");
    if (!fp)
        return strdup("");
    fseek(fp, 0, SEEK_END);
    long n = ftell(fp);
    fseek(fp, 0, SEEK_SET);
    char *b = malloc((size_t)(n > 0 ? n : 0) + 1);
    size_t got = n > 0 ? fread(b, 1, (size_t)n, fp) : 0;
    b[got] = '\0';
    fclose(fp);
    return b;
}

static char **child_env(void)
{
    size_t n = 0;
    while (environ[n])
        n++;
    char **env = calloc(n + 3, sizeof *env);
    size_t m = 0;
    for (size_t k = 0; k < n; k++)
        if (strncmp(environ[k], "ASAN_OPTIONS=", 13) && strncmp(environ[k], "UBSAN_OPTIONS=", 14))
            env[m++] = environ[k];
    env[m++] = "ASAN_OPTIONS=exitcode=86:detect_leaks=1";
    env[m++] = "UBSAN_OPTIONS=exitcode=87:print_stacktrace=1";
    return env;
}

/* Start $ESG_BIN/PROG with args (NULL-terminated), stdout and stderr to
   tmpdir/LOG; sanitizers get exit codes of their own. */
static pid_t spawn(const char *prog, const char *const *args, const char *log)
{
    char path[4200], logpath[600];
    snprintf(path, sizeof path, "%.4090s", esgd);
    char *slash = strrchr(path, '/');
    snprintf(slash + 1, sizeof path - (size_t)(slash + 1 - path), "%s", prog);
    const char *argv[32];
    int n = 0;
    argv[n++] = path;
    for (int k = 0; args[k] && n < 31; k++)
        argv[n++] = args[k];
    argv[n] = NULL;
    snprintf(logpath, sizeof logpath, "%s/%s", tmpdir, log);
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_addopen(&fa, 1, logpath, O_WRONLY | O_CREAT | O_TRUNC, 0644);
    posix_spawn_file_actions_addopen(&fa, 2, logpath, O_WRONLY | O_CREAT | O_APPEND, 0644);
    char **env = child_env();
    pid_t pid;
    int rc = posix_spawn(&pid, path, &fa, NULL, (char *const *)argv, env);
    posix_spawn_file_actions_destroy(&fa);
    free(env);
    ck_assert_msg(rc == 0, "cannot start %s: %s (set ESG_BIN)", path, strerror(rc));
    return pid;
}

/* Wait for pid at most `timeout` s (then kill it and fail); its status. */
static int wait_for(pid_t pid, double timeout, const char *what)
{
    struct timespec t0, now, nap = {0, 5 * 1000 * 1000};
    clock_gettime(CLOCK_MONOTONIC, &t0);
    int status = 0;
    for (;;) {
        pid_t w = waitpid(pid, &status, WNOHANG);
        if (w == pid)
            return status;
        ck_assert_msg(w == 0 || errno == EINTR, "waitpid: %s", strerror(errno));
        clock_gettime(CLOCK_MONOTONIC, &now);
        if ((double)(now.tv_sec - t0.tv_sec) + 1e-9 * (double)(now.tv_nsec - t0.tv_nsec) >
            timeout) {
            kill(pid, SIGKILL);
            waitpid(pid, &status, 0);
            ck_abort_msg("%s: timed out", what);
        }
        nanosleep(&nap, NULL);
    }
}

/* Run PROG to the end; fails the test unless it exits 0. */
static void run_ok(const char *prog, const char *const *args, const char *what)
{
    int status = wait_for(spawn(prog, args, "prog.log"), RUN_TIMEOUT_S, what);
    char logpath[600];
    snprintf(logpath, sizeof logpath, "%s/prog.log", tmpdir);
    char *log = slurp(logpath);
    ck_assert_msg(WIFEXITED(status) && WEXITSTATUS(status) == 0, "%s: status 0x%x; output:\n%s",
                  what, status, log);
    free(log);
}

static cJSON *read_report(const char *dir)
{
    char path[700];
    snprintf(path, sizeof path, "%s/report.json", dir);
    char *text = slurp(path);
    esg_error_t e = {0};
    cJSON *rep = esg_json_parse(text, strlen(text), &e);
    free(text);
    ck_assert_msg(rep != NULL, "%s: %s", path, e.msg);
    ck_assert_msg(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(rep, "converged")),
                  "%s: not converged", path);
    return rep;
}

/* `esgd run CASE --out DIR --quiet`; fails the test unless it exits 0.
   Returns DIR's report.json. */
static cJSON *run_case(const char *case_path, const char *dir)
{
    const char *args[] = {"run", case_path, "--out", dir, "--quiet", NULL};
    run_ok("esgd", args, case_path);
    return read_report(dir);
}

/* Runs examples/NAME.json into tmpdir/NAME; *dir receives that folder. */
static cJSON *run_example(const char *name, char *dir, size_t n)
{
    char case_path[256];
    snprintf(case_path, sizeof case_path, "examples/%s.json", name);
    snprintf(dir, n, "%s/%s", tmpdir, name);
    return run_case(case_path, dir);
}

typedef struct {
    const char *name;
    int I, J;
    double *xyz;   /* [3 I J], owned */
    const cJSON *quality;
} block_t;

static block_t get_block(const cJSON *rep, int k)
{
    const cJSON *b = cJSON_GetArrayItem(cJSON_GetObjectItemCaseSensitive(rep, "blocks"), k);
    ck_assert_msg(b != NULL, "report has no block %d", k);
    block_t r = {0};
    esg_error_t e = {0};
    long I = 0, J = 0;
    ck_assert(esg_json_get_int(b, "I", "block", 1, 3, 4096, &I, &e) == ESG_OK);
    ck_assert(esg_json_get_int(b, "J", "block", 1, 3, 4096, &J, &e) == ESG_OK);
    r.name = cJSON_GetObjectItemCaseSensitive(b, "name")->valuestring;
    r.I = (int)I;
    r.J = (int)J;
    r.xyz = malloc(3 * (size_t)(I * J) * sizeof *r.xyz);
    ck_assert_msg(esg_json_get_doubles(cJSON_GetObjectItemCaseSensitive(b, "xyz"), "xyz", r.xyz,
                                       3 * (size_t)(I * J), &e) == ESG_OK,
                  "%s", e.msg);
    r.quality = cJSON_GetObjectItemCaseSensitive(b, "quality");
    return r;
}

static const double *node(const block_t *b, int i, int j)
{
    return b->xyz + 3 * ((size_t)i + (size_t)b->I * (size_t)j);
}

static double dist3(const double *a, const double *b)
{
    return sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) +
                (a[2] - b[2]) * (a[2] - b[2]));
}

static double num(const cJSON *o, const char *key)
{
    const cJSON *x = cJSON_GetObjectItemCaseSensitive(o, key);
    ck_assert_msg(cJSON_IsNumber(x), "report: '%s' is not a number", key);
    return x->valuedouble;
}

static int side_of(const char *s)
{
    static const char *const names[4] = {"imin", "imax", "jmin", "jmax"};
    for (int k = 0; k < 4; k++)
        if (strcmp(s, names[k]) == 0)
            return k;
    ck_abort_msg("bad side '%s'", s);
    return -1;
}

static int block_index(const cJSON *rep, const char *name)
{
    int k = 0;
    for (const cJSON *b = cJSON_GetObjectItemCaseSensitive(rep, "blocks")->child; b;
         b = b->next, k++)
        if (strcmp(cJSON_GetObjectItemCaseSensitive(b, "name")->valuestring, name) == 0)
            return k;
    ck_abort_msg("no block '%s'", name);
    return -1;
}

/* The multi-block files of DIR hold every block of `rep`: Plot3D block
   count and dims, a .vtm listing a .vts per block with u, v, f and g, and a
   CGNS file with one zone per block and, for every shared edge of the
   report, a 1-to-1 record from each side that decodes back to that edge;
   cgnscheck reports no error. */
static void check_outputs(const char *dir, const cJSON *rep)
{
    const cJSON *blocks = cJSON_GetObjectItemCaseSensitive(rep, "blocks");
    const cJSON *shared = cJSON_GetObjectItemCaseSensitive(rep, "shared_edges");
    const size_t nb = (size_t)cJSON_GetArraySize(blocks), ns = (size_t)cJSON_GetArraySize(shared);
    char path[900];
    esg_error_t e = {0};
    size_t nread = 0;
    int *dims = NULL;
    double *xyz = NULL;
    snprintf(path, sizeof path, "%s/grid.xyz", dir);
    ck_assert_msg(esg_read_plot3d(path, ESG_P3D_BINARY, &nread, &dims, &xyz, &e) == ESG_OK, "%s",
                  e.msg);
    ck_assert_uint_eq(nread, nb);
    size_t off = 0;
    for (size_t k = 0; k < nb; k++) {
        block_t b = get_block(rep, (int)k);
        ck_assert(dims[2 * k] == b.I && dims[2 * k + 1] == b.J);
        /* a report re-printed by `esg solve` may be 1 ulp off: cJSON prints
           a parsed number with 15 digits when that matches to DBL_EPSILON */
        for (size_t q = 0; q < 3 * (size_t)b.I * (size_t)b.J; q++)
            ck_assert_msg(fabs(xyz[off + q] - b.xyz[q]) <= 1e-15 * (1 + fabs(b.xyz[q])),
                          "grid.xyz block %zu differs from the report", k);
        off += 3 * (size_t)b.I * (size_t)b.J;
        free(b.xyz);
    }
    free(dims);

    snprintf(path, sizeof path, "%s/grid.vtm", dir);
    char *vtm = slurp(path);
    for (size_t k = 0; k < nb; k++) {
        const char *name = cJSON_GetObjectItemCaseSensitive(cJSON_GetArrayItem(blocks, (int)k),
                                                            "name")->valuestring;
        char want[200];
        snprintf(want, sizeof want, "file=\"grid_%s.vts\"", name);
        ck_assert_msg(strstr(vtm, want), "grid.vtm lacks %s", want);
        snprintf(path, sizeof path, "%s/grid_%s.vts", dir, name);
        char *vts = slurp(path);
        const char *const arrays[4] = {"Name=\"u\"", "Name=\"v\"", "Name=\"f\"", "Name=\"g\""};
        for (int a = 0; a < 4; a++)
            ck_assert_msg(strstr(vts, arrays[a]), "%s lacks %s", path, arrays[a]);
        free(vts);
    }
    free(vtm);

    snprintf(path, sizeof path, "%s/grid.cgns", dir);
    esg_cgns_grid_t g;
    ck_assert_msg(esg_cgns_read(path, &g, &e) == ESG_OK, "%s", e.msg);
    ck_assert_uint_eq(g.nzone, nb);
    ck_assert_uint_eq(g.n1to1, 2 * ns);
    off = 0;
    for (size_t k = 0; k < nb; k++) {   /* the same doubles as grid.xyz */
        block_t b = get_block(rep, (int)k);
        ck_assert_str_eq(g.zone[k].name, b.name);
        ck_assert(g.zone[k].I == b.I && g.zone[k].J == b.J);
        ck_assert_msg(memcmp(g.zone[k].xyz, xyz + off,
                             3 * (size_t)b.I * (size_t)b.J * sizeof(double)) == 0,
                      "grid.cgns zone %zu differs from grid.xyz", k);
        off += 3 * (size_t)b.I * (size_t)b.J;
        free(b.xyz);
    }
    free(xyz);
    for (size_t s = 0; s < ns; s++) {
        const cJSON *sh = cJSON_GetArrayItem(shared, (int)s);
        const cJSON *a = cJSON_GetObjectItemCaseSensitive(sh, "a");
        const cJSON *b = cJSON_GetObjectItemCaseSensitive(sh, "b");
        int pa = block_index(rep, cJSON_GetObjectItemCaseSensitive(a, "patch")->valuestring);
        int pb = block_index(rep, cJSON_GetObjectItemCaseSensitive(b, "patch")->valuestring);
        int sa = side_of(cJSON_GetObjectItemCaseSensitive(a, "edge")->valuestring);
        int sb = side_of(cJSON_GetObjectItemCaseSensitive(b, "edge")->valuestring);
        int rev = cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(sh, "reversed"));
        int found = 0;
        for (size_t r = 0; r < g.n1to1; r++) {
            esg_cgns_conn_t c;
            ck_assert_msg(esg_cgns_1to1_decode(&g.c[r], &g, &c, &e) == ESG_OK, "%s", e.msg);
            if (c.pa == pa && c.sa == sa && c.pb == pb && c.sb == sb) {
                ck_assert_int_eq(c.reversed, rev);
                found |= 1;
            }
            if (c.pa == pb && c.sa == sb && c.pb == pa && c.sb == sa) {
                ck_assert_int_eq(c.reversed, rev);
                found |= 2;
            }
        }
        ck_assert_msg(found == 3, "grid.cgns lacks a 1-to-1 record of shared edge %zu", s);
    }
    esg_cgns_grid_free(&g);
    if (access("/usr/bin/cgnscheck", X_OK) == 0) {
        char cmd[2000], out[1000];
        snprintf(out, sizeof out, "%s/grid.cgns.check", dir);
        snprintf(cmd, sizeof cmd, "/usr/bin/cgnscheck -w3 '%s/grid.cgns' > '%s' 2>&1", dir, out);
        int rc = system(cmd);
        ck_assert_msg(rc != -1 && WIFEXITED(rc), "cgnscheck did not run");
        char *text = slurp(out);
        ck_assert_msg(!strstr(text, "ERROR") && !strstr(text, " errors") && !strstr(text, " error\n"),
                      "cgnscheck %s/grid.cgns:\n%s", dir, text);
        free(text);
    }
}

/* T1: four intersection edges (planes x = 0.1, x = 1, y = 0.1, y = 1) on
   the polar plane: the uniform grid of [0.1, 1]^2. */
START_TEST(t1_uniform)
{
    char dir[512];
    cJSON *rep = run_example("t1", dir, sizeof dir);
    block_t b = get_block(rep, 0);
    double e = 0;
    for (int j = 0; j < b.J; j++)
        for (int i = 0; i < b.I; i++) {
            const double *r = node(&b, i, j);
            e = fmax(e, fmax(fabs(r[0] - (0.1 + 0.9 * i / (b.I - 1))),
                             fabs(r[1] - (0.1 + 0.9 * j / (b.J - 1)))));
            e = fmax(e, fabs(r[2]));
        }
    printf("examples/t1: %d iterations, max node error %.3g\n",
           (int)num(rep, "iterations"), e);
    ck_assert_double_lt(e, 1e-10);
    check_outputs(dir, rep);
    free(b.xyz);
    cJSON_Delete(rep);
}
END_TEST

/* |x1 - x0 + 3 - 2 h sin(k v)| with v = (x0 - 3 + x1)/2: zero on the wavy
   plane r = (3,0,2) + u (0,0,1) + v (1,1,0) + h sin(k v) (-1,1,0). */
static double off_wavy(const double *r)
{
    const double h = 0.3, k = 4, v = (r[0] - 3 + r[1]) / 2;
    return fabs(r[1] - r[0] + 3 - 2 * h * sin(k * v));
}

/* T4: the wavy intersection edge on the saddle, from TFI and from the
   elliptic-edges start (the same case with "init": "elliptic_edges"):
   converged with every imax node on the wavy plane and no folded cell;
   the report says that the untangling stage removed the elliptic grid's
   folds. */
START_TEST(t4_wavy_edge)
{
    char dir[512];
    cJSON *rep = run_example("t4", dir, sizeof dir);
    char *text = slurp("examples/t4.json");
    char *at = strstr(text, "\"dims\"");
    ck_assert_ptr_nonnull(at);
    size_t n = strlen(text);
    char *alt = malloc(n + 64);
    memcpy(alt, text, (size_t)(at - text));
    int w = sprintf(alt + (at - text), "\"init\": \"elliptic_edges\", ");
    memcpy(alt + (at - text) + w, at, n - (size_t)(at - text) + 1);
    char alt_path[600], alt_dir[600];
    snprintf(alt_path, sizeof alt_path, "%s/t4-elliptic.json", tmpdir);
    snprintf(alt_dir, sizeof alt_dir, "%s/t4-elliptic", tmpdir);
    FILE *fp = fopen(alt_path, "w");
    fputs(alt, fp);
    fclose(fp);
    free(alt);
    free(text);
    cJSON *rep2 = run_case(alt_path, alt_dir);
    cJSON *reps[2] = {rep, rep2};
    for (int q = 0; q < 2; q++) {
        block_t b = get_block(reps[q], 0);
        double worst = 0;
        for (int j = 0; j < b.J; j++)
            worst = fmax(worst, off_wavy(node(&b, b.I - 1, j)));
        const cJSON *un = cJSON_GetObjectItemCaseSensitive(
            cJSON_GetObjectItemCaseSensitive(reps[q], "solver"), "untangle");
        ck_assert_msg(cJSON_IsObject(un), "report.solver.untangle missing");
        printf("examples/t4%s: %d iterations, imax nodes off the wavy plane <= %.3g, %.0f "
               "folded cells (the elliptic grid's %.0f untangled in %.0f iterations)\n",
               q ? " (elliptic_edges)" : "", (int)num(reps[q], "iterations"), worst,
               num(b.quality, "folded"), num(un, "folded_before"), num(un, "iterations"));
        ck_assert_double_lt(worst, 1e-12);
        ck_assert(num(b.quality, "folded") == 0);
        ck_assert(num(un, "folded_before") > 0 && num(un, "folded_after") == 0);
        ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(un, "converged")));
        free(b.xyz);
    }
    check_outputs(dir, rep);
    cJSON_Delete(rep);
    cJSON_Delete(rep2);
}
END_TEST

/* T9: wing and fuselage in one system: the shared nodes coincide on both
   surfaces, no folded cells, the kink is reported, and the outputs hold
   both blocks with the connectivity. */
START_TEST(t9_wing_fuselage)
{
    char dir[512];
    cJSON *rep = run_example("t9", dir, sizeof dir);
    block_t w = get_block(rep, 0), b = get_block(rep, 1);
    ck_assert_str_eq(w.name, "wing");
    ck_assert_str_eq(b.name, "body");
    double gap = 0;
    for (int i = 0; i < w.I; i++)
        gap = fmax(gap, dist3(node(&w, i, 0), node(&b, i, 0)));
    const cJSON *sh = cJSON_GetArrayItem(cJSON_GetObjectItemCaseSensitive(rep, "shared_edges"), 0);
    ck_assert_ptr_nonnull(sh);
    const double kink = num(sh, "kink_max"), rgap = num(sh, "gap_max");
    printf("examples/t9: %d iterations, %.0f unknowns, shared nodes apart <= %.3g (report "
           "%.3g), folded %.0f + %.0f, kink max %.2f deg\n",
           (int)num(rep, "iterations"), num(rep, "unknowns"), gap, rgap,
           num(w.quality, "folded"), num(b.quality, "folded"), kink);
    ck_assert_double_lt(gap, 1e-12);
    ck_assert_double_lt(rgap, 1e-12);
    ck_assert(num(w.quality, "folded") == 0 && num(b.quality, "folded") == 0);
    ck_assert(kink > 0 && kink < 180);
    ck_assert_str_eq(cJSON_GetObjectItemCaseSensitive(sh, "kind")->valuestring, "fixed");
    ck_assert_str_eq(cJSON_GetObjectItemCaseSensitive(sh, "join")->valuestring, "intersection");
    ck_assert(num(sh, "nodes") == w.I);
    const cJSON *wt = cJSON_GetObjectItemCaseSensitive(sh, "weights");
    ck_assert(cJSON_GetArrayItem(wt, 0)->valuedouble == 0.2 &&
              cJSON_GetArrayItem(wt, 1)->valuedouble == 0.8);
    check_outputs(dir, rep);
    free(w.xyz);
    free(b.xyz);
    cJSON_Delete(rep);
}
END_TEST

/* The monkey saddle as 2x2 floating blocks equals the single 27x27 patch
   (the same case as one block, written here) at every node. */
START_TEST(split_saddle_equals_single_block)
{
    char dir[512], one_path[600], one_dir[600];
    cJSON *rep = run_example("split-saddle", dir, sizeof dir);
    snprintf(one_path, sizeof one_path, "%s/one.json", tmpdir);
    snprintf(one_dir, sizeof one_dir, "%s/one", tmpdir);
    FILE *fp = fopen(one_path, "w");
    fputs("{\"name\": \"one\", \"surfaces\": [{\"name\": \"saddle\", \"kind\": \"builtin\", "
          "\"builtin\": \"monkey_saddle\"}], \"patches\": [{\"name\": \"one\", \"surface\": "
          "\"saddle\", \"dims\": [27, 27], \"edges\": {\"imin\": {\"u\": -1}, \"imax\": {\"u\": 1}, "
          "\"jmin\": {\"v\": -1}, \"jmax\": {\"v\": 1}}}]}\n",
          fp);
    fclose(fp);
    cJSON *rone = run_case(one_path, one_dir);
    block_t one = get_block(rone, 0);
    double worst = 0;
    size_t nodes = 0;
    for (int q = 0; q < 4; q++) {
        block_t b = get_block(rep, q);
        for (int j = 0; j < b.J; j++)
            for (int i = 0; i < b.I; i++, nodes++) {
                double best = INFINITY;
                for (int m = 0; m < one.I * one.J; m++)
                    best = fmin(best, dist3(node(&b, i, j), one.xyz + 3 * m));
                worst = fmax(worst, best);
            }
        ck_assert(num(b.quality, "folded") == 0);
        free(b.xyz);
    }
    const cJSON *shared = cJSON_GetObjectItemCaseSensitive(rep, "shared_edges");
    ck_assert_int_eq(cJSON_GetArraySize(shared), 4);
    double kmax = 0;
    for (const cJSON *s = shared->child; s; s = s->next) {
        ck_assert_str_eq(cJSON_GetObjectItemCaseSensitive(s, "kind")->valuestring, "floating");
        ck_assert(num(s, "gap_max") == 0);
        ck_assert_str_eq(cJSON_GetObjectItemCaseSensitive(s, "join")->valuestring, "interface");
        kmax = fmax(kmax, num(s, "kink_max"));
    }
    printf("examples/split-saddle: %d iterations, %.0f unknowns (single block %.0f), max node "
           "distance to the 27x27 grid %.3g over %zu nodes, kink max %.2f deg\n",
           (int)num(rep, "iterations"), num(rep, "unknowns"), num(rone, "unknowns"), worst,
           nodes, kmax);
    ck_assert(num(rep, "unknowns") == num(rone, "unknowns"));   /* shared nodes once */
    ck_assert_double_lt(worst, 1e-10);
    check_outputs(dir, rep);
    free(one.xyz);
    cJSON_Delete(rone);
    cJSON_Delete(rep);
}
END_TEST

/* A full cylinder as one periodic patch (imin and imax one seam, floating):
   uniform in angle and height, the seam once in the unknowns, a 1-to-1
   record of the patch with itself in CGNS (check_outputs). The core suite
   (test_multiblock periodic_cylinder) solves it from a disturbed start. */
START_TEST(cylinder_ogrid)
{
    char dir[512];
    cJSON *rep = run_example("cylinder-ogrid", dir, sizeof dir);
    block_t b = get_block(rep, 0);
    double e = 0;
    for (int j = 0; j < b.J; j++)
        for (int i = 0; i < b.I; i++) {
            const double a = -M_PI + 2 * M_PI * i / (b.I - 1), z = 2.0 * j / (b.J - 1);
            const double x[3] = {cos(a), sin(a), z};
            e = fmax(e, dist3(node(&b, i, j), x));
        }
    const cJSON *sh = cJSON_GetArrayItem(cJSON_GetObjectItemCaseSensitive(rep, "shared_edges"), 0);
    printf("examples/cylinder-ogrid: %d iterations, %.0f unknowns, max distance from the "
           "uniform grid %.3g, seam gap %.3g, kink %.6g deg (the circle's turn per node %.6g)\n",
           (int)num(rep, "iterations"), num(rep, "unknowns"), e, num(sh, "gap_max"),
           num(sh, "kink_max"), 360.0 / (b.I - 1));
    ck_assert_double_lt(e, 1e-10);
    ck_assert(num(rep, "unknowns") == 2.0 * (b.I - 1) * b.J);
    ck_assert_double_lt(num(sh, "gap_max"), 1e-12);
    ck_assert_str_eq(cJSON_GetObjectItemCaseSensitive(sh, "join")->valuestring, "periodic");
    /* the grid line turns at the seam as at every node of the circle */
    ck_assert_double_lt(fabs(num(sh, "kink_max") - 360.0 / (b.I - 1)), 1e-6);
    ck_assert(num(b.quality, "folded") == 0);
    check_outputs(dir, rep);
    free(b.xyz);
    cJSON_Delete(rep);
}
END_TEST

/* A quarter of the spherical cap above 45 degrees with the pole as a
   collapsed side, in the usual angles and in sphere_warped (both singular
   at the pole): no folded cell, and the two grids agree. */
START_TEST(cap_pole)
{
    char dir[512];
    cJSON *rep = run_example("cap-pole", dir, sizeof dir);
    block_t a = get_block(rep, 0), b = get_block(rep, 1);
    double d = 0, pole = 0;
    for (int j = 0; j < a.J; j++)
        for (int i = 0; i < a.I; i++)
            d = fmax(d, dist3(node(&a, i, j), node(&b, i, j)));
    for (int i = 0; i < a.I; i++)
        pole = fmax(pole, fmax(dist3(node(&a, i, a.J - 1), (double[3]){0, 0, 1}),
                               dist3(node(&b, i, b.J - 1), (double[3]){0, 0, 1})));
    printf("examples/cap-pole: %d iterations, the two parameterizations %.3g apart, pole nodes "
           "within %.3g of it, folded %.0f + %.0f\n",
           (int)num(rep, "iterations"), d, pole, num(a.quality, "folded"),
           num(b.quality, "folded"));
    ck_assert_double_lt(d, 1e-9);
    ck_assert_double_lt(pole, 1e-15);
    ck_assert(num(a.quality, "folded") == 0 && num(b.quality, "folded") == 0);
    check_outputs(dir, rep);
    free(a.xyz);
    free(b.xyz);
    cJSON_Delete(rep);
}
END_TEST

/* The unit sphere's band |lat| <= 45 deg as two patches on two differently
   parameterized surfaces (the usual angles; sphere_warped), both seams
   floating: the grid of one periodic patch on one surface (written here),
   node for node. */
START_TEST(sphere_two_surfaces)
{
    char dir[512], one_path[600], one_dir[600];
    cJSON *rep = run_example("sphere-two-surfaces", dir, sizeof dir);
    snprintf(one_path, sizeof one_path, "%s/band.json", tmpdir);
    snprintf(one_dir, sizeof one_dir, "%s/band", tmpdir);
    FILE *fp = fopen(one_path, "w");
    fputs("{\"name\": \"band\", \"surfaces\": [{\"name\": \"s\", \"kind\": \"builtin\", "
          "\"builtin\": \"sphere\"}], \"patches\": [{\"name\": \"band\", \"surface\": \"s\", "
          "\"dims\": [33, 13], \"edges\": {\"imin\": {\"v\": -3.141592653589793}, \"imax\": "
          "{\"v\": 3.141592653589793}, \"jmin\": {\"u\": -0.7853981633974483}, \"jmax\": {\"u\": "
          "0.7853981633974483}}}], \"shared_edges\": [{\"a\": {\"patch\": \"band\", \"edge\": "
          "\"imin\"}, \"b\": {\"patch\": \"band\", \"edge\": \"imax\"}, \"kind\": \"floating\"}]}\n",
          fp);
    fclose(fp);
    cJSON *rone = run_case(one_path, one_dir);
    block_t one = get_block(rone, 0);
    double worst = 0, gap = 0;
    for (int q = 0; q < 2; q++) {
        block_t b = get_block(rep, q);
        for (int j = 0; j < b.J; j++)
            for (int i = 0; i < b.I; i++)
                worst = fmax(worst, dist3(node(&b, i, j), node(&one, i + (b.I - 1) * q, j)));
        ck_assert(num(b.quality, "folded") == 0);
        free(b.xyz);
    }
    for (const cJSON *sh = cJSON_GetObjectItemCaseSensitive(rep, "shared_edges")->child; sh;
         sh = sh->next) {
        ck_assert_str_eq(cJSON_GetObjectItemCaseSensitive(sh, "kind")->valuestring, "floating");
        ck_assert_str_eq(cJSON_GetObjectItemCaseSensitive(sh, "join")->valuestring, "seam");
        gap = fmax(gap, num(sh, "gap_max"));
    }
    printf("examples/sphere-two-surfaces: %d iterations (one periodic patch %d), max node "
           "distance to the one-patch grid %.3g, seam gap %.3g\n",
           (int)num(rep, "iterations"), (int)num(rone, "iterations"), worst, gap);
    ck_assert_double_lt(worst, 1e-10);
    ck_assert_double_lt(gap, 1e-12);
    check_outputs(dir, rep);
    free(one.xyz);
    cJSON_Delete(rone);
    cJSON_Delete(rep);
}
END_TEST

/* The largest difference, over the leading edge's inner nodes, between
   the angles that the xi grid line makes with the seam (its chord through
   the neighbouring seam nodes) arriving on the upper and leaving on the
   lower side: 0 when the line crosses smoothly. */
static double le_angle_jump(const cJSON *rep)
{
    block_t U = get_block(rep, 0), L = get_block(rep, 1);
    double worst = 0;
    for (int j = 1; j < U.J - 1; j++) {
        double T[3], a[3], b[3];
        for (int x = 0; x < 3; x++) {
            T[x] = node(&U, 0, j + 1)[x] - node(&U, 0, j - 1)[x];
            a[x] = node(&U, 0, j)[x] - node(&U, 1, j)[x];
            b[x] = node(&L, 1, j)[x] - node(&L, 0, j)[x];
        }
        double ca = (a[0] * T[0] + a[1] * T[1] + a[2] * T[2]) /
                    sqrt((a[0] * a[0] + a[1] * a[1] + a[2] * a[2]) *
                         (T[0] * T[0] + T[1] * T[1] + T[2] * T[2]));
        double cb = (b[0] * T[0] + b[1] * T[1] + b[2] * T[2]) /
                    sqrt((b[0] * b[0] + b[1] * b[1] + b[2] * b[2]) *
                         (T[0] * T[0] + T[1] * T[1] + T[2] * T[2]));
        worst = fmax(worst, fabs(acos(ca) - acos(cb)) * 180 / M_PI);
    }
    free(U.xyz);
    free(L.xyz);
    return worst;
}

/* A swept wing whose upper and lower surfaces are separate builtins
   (wing_side) meeting tangentially at the leading edge (floating) and at an
   angle at the trailing edge (fixed), with 129 and 193 chordwise nodes:
   shared nodes coincide, CGNS has the 1-to-1 records of both seams, and the
   grid lines cross the leading edge smoothly, which the same case with a
   fixed leading edge (written here) does not. */
START_TEST(wing_seam)
{
    char dir[512], fx_path[600], fx_dir[600];
    cJSON *rep = run_example("wing-seam", dir, sizeof dir);
    block_t U = get_block(rep, 0), L = get_block(rep, 1);
    double gap = 0;
    for (int j = 0; j < U.J; j++)
        gap = fmax(gap, fmax(dist3(node(&U, 0, j), node(&L, 0, j)),
                             dist3(node(&U, U.I - 1, j), node(&L, L.I - 1, j))));
    const double jump = le_angle_jump(rep);
    /* the same with the leading edge fixed */
    char *text = slurp("examples/wing-seam.json");
    char *k = strstr(text, "\"floating\"");
    ck_assert_ptr_nonnull(k);
    memcpy(k, "\"fixed\"   ", 10);
    snprintf(fx_path, sizeof fx_path, "%s/wing-fixed.json", tmpdir);
    snprintf(fx_dir, sizeof fx_dir, "%s/wing-fixed", tmpdir);
    FILE *fp = fopen(fx_path, "w");
    fputs(text, fp);
    fclose(fp);
    free(text);
    cJSON *rfx = run_case(fx_path, fx_dir);
    const double jump_fixed = le_angle_jump(rfx);
    const cJSON *sh = cJSON_GetObjectItemCaseSensitive(rep, "shared_edges");
    printf("examples/wing-seam: %d iterations, %.0f unknowns, shared nodes apart <= %.3g "
           "(report %.3g, %.3g), kinks %.2f (LE) and %.2f (TE) deg, folded %.0f + %.0f, "
           "line-to-seam angle jump at the LE %.3f deg (fixed LE: %.3f deg)\n",
           (int)num(rep, "iterations"), num(rep, "unknowns"), gap,
           num(cJSON_GetArrayItem(sh, 0), "gap_max"), num(cJSON_GetArrayItem(sh, 1), "gap_max"),
           num(cJSON_GetArrayItem(sh, 0), "kink_max"), num(cJSON_GetArrayItem(sh, 1), "kink_max"),
           num(U.quality, "folded"), num(L.quality, "folded"), jump, jump_fixed);
    ck_assert_double_lt(gap, 1e-12);
    ck_assert(num(U.quality, "folded") == 0 && num(L.quality, "folded") == 0);
    ck_assert_double_lt(jump, 1.0);
    ck_assert_double_gt(jump_fixed, 10.0);
    check_outputs(dir, rep);
    free(U.xyz);
    free(L.xyz);
    cJSON_Delete(rfx);
    cJSON_Delete(rep);
}
END_TEST

/* A plane with a curved edge (the circle of radius 3 about (0,-1.5), from
   a cylinder) and orthogonality along it: the grid line leaving each inner
   node of jmax is at 90 +- 0.5 degrees to the circle's exact tangent. */
START_TEST(orthogonal_curved_edge)
{
    char dir[512];
    cJSON *rep = run_example("orthogonal", dir, sizeof dir);
    block_t b = get_block(rep, 0);
    double worst = 0, radius = 0;
    for (int i = 1; i < b.I - 1; i++) {
        const double *r = node(&b, i, b.J - 1), *r2 = node(&b, i, b.J - 2);
        const double rad[2] = {r[0], r[1] + 1.5}, tan[2] = {-rad[1], rad[0]};
        const double d[3] = {r2[0] - r[0], r2[1] - r[1], r2[2] - r[2]};
        double c = (tan[0] * d[0] + tan[1] * d[1]) /
                   (hypot(tan[0], tan[1]) * sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]));
        worst = fmax(worst, fabs(acos(c) * 180 / M_PI - 90));
        radius = fmax(radius, fabs(hypot(rad[0], rad[1]) - 3));
    }
    printf("examples/orthogonal: %d iterations, max |angle - 90| at jmax %.3g deg, nodes off "
           "the circle <= %.3g\n",
           (int)num(rep, "iterations"), worst, radius);
    ck_assert_double_lt(worst, 0.5);
    ck_assert_double_lt(radius, 1e-12);
    check_outputs(dir, rep);
    free(b.xyz);
    cJSON_Delete(rep);
}
END_TEST

/* T9 through the daemon: patch definitions with intersection edges,
   edge.share, one solve; `esg solve` writes what `esgd run` writes (the
   same blocks and shared edges in report.json, grid.cgns included); `esg
   export --format cgns` writes the connectivity; a second `esg solve` in
   the same session re-sends the patches (patch.update: a warm start that
   keeps the other surface's parameters on the intersection edges). */
START_TEST(t9_through_the_daemon)
{
    char run_dir[512], cli_dir[512], cli2_dir[512], ready[512], bind[600], export_dir[512];
    char sess[512], exported[600];
    cJSON *rep = run_example("t9", run_dir, sizeof run_dir);
    snprintf(cli_dir, sizeof cli_dir, "%s/cli-t9", tmpdir);
    snprintf(cli2_dir, sizeof cli2_dir, "%s/cli-t9-again", tmpdir);
    snprintf(ready, sizeof ready, "%s/ready", tmpdir);
    snprintf(export_dir, sizeof export_dir, "%s/export", tmpdir);
    snprintf(sess, sizeof sess, "%s/session.json", tmpdir);
    snprintf(bind, sizeof bind, "ipc://%s/esgd.sock", tmpdir);
    snprintf(exported, sizeof exported, "%s/t9.cgns", export_dir);
    mkdir(export_dir, 0755);
    const char *dargs[] = {"--bind", bind, "--ready-file", ready, "--export-dir", export_dir,
                           "--threads", "1", "--quiet", NULL};
    pid_t daemon = spawn("esgd", dargs, "esgd.log");
    for (int k = 0; k < 2000 && access(ready, R_OK) != 0; k++)
        usleep(10000);
    ck_assert_msg(access(ready, R_OK) == 0, "esgd did not write its ready file");
    const char *solve[] = {"--server", bind, "solve", "examples/t9.json", "--out", cli_dir,
                           "--keep-session", sess, "-q", NULL};
    run_ok("esg", solve, "esg solve examples/t9.json");
    cJSON *cli = read_report(cli_dir);
    /* cJSON_Compare compares numbers to a relative DBL_EPSILON */
    const char *const same[] = {"iterations", "residual", "blocks", "shared_edges"};
    for (int k = 0; k < 4; k++)
        ck_assert_msg(cJSON_Compare(cJSON_GetObjectItemCaseSensitive(rep, same[k]),
                                    cJSON_GetObjectItemCaseSensitive(cli, same[k]), 1),
                      "esg solve's report.json: %s differs from esgd run's", same[k]);
    check_outputs(cli_dir, cli);
    const char *exp[] = {"--server", bind, "--session-file", sess, "export", "--format", "cgns",
                         "--path", "t9.cgns", NULL};
    run_ok("esg", exp, "esg export --format cgns");
    esg_cgns_grid_t g;
    esg_error_t e = {0};
    ck_assert_msg(esg_cgns_read(exported, &g, &e) == ESG_OK, "%s", e.msg);
    ck_assert_uint_eq(g.nzone, 2);
    ck_assert_uint_eq(g.n1to1, 2);
    char p3d[600];
    snprintf(p3d, sizeof p3d, "%s/grid.xyz", run_dir);
    size_t nb = 0;
    int *dims = NULL;
    double *xyz = NULL;
    ck_assert(esg_read_plot3d(p3d, ESG_P3D_BINARY, &nb, &dims, &xyz, &e) == ESG_OK);
    for (size_t z = 0, off = 0; z < 2; z++) {   /* bitwise esgd run's grid */
        ck_assert(g.zone[z].I == dims[2 * z] && g.zone[z].J == dims[2 * z + 1]);
        size_t m = 3 * (size_t)dims[2 * z] * (size_t)dims[2 * z + 1];
        ck_assert(memcmp(g.zone[z].xyz, xyz + off, m * sizeof(double)) == 0);
        off += m;
    }
    ck_assert_str_eq(g.zone[0].name, "wing");
    free(dims);
    free(xyz);
    esg_cgns_conn_t c;
    ck_assert(esg_cgns_1to1_decode(&g.c[0], &g, &c, &e) == ESG_OK);
    ck_assert(c.sa == 2 && c.sb == 2 && c.reversed == 0 && c.pa != c.pb);
    esg_cgns_grid_free(&g);
    const char *again[] = {"--server", bind, "--session-file", sess, "solve", "examples/t9.json",
                           "--out", cli2_dir, "-q", NULL};
    run_ok("esg", again, "esg solve examples/t9.json again, warm");
    cJSON *cli2 = read_report(cli2_dir);
    block_t w = get_block(cli2, 0), b = get_block(cli2, 1), w0 = get_block(rep, 0);
    double gap = 0, moved = 0;
    for (int i = 0; i < w.I; i++)
        gap = fmax(gap, dist3(node(&w, i, 0), node(&b, i, 0)));
    for (int k = 0; k < w.I * w.J; k++)
        moved = fmax(moved, dist3(w.xyz + 3 * k, w0.xyz + 3 * k));
    printf("examples/t9 through esgd: report = esgd run's; warm re-solve %d iterations, shared "
           "nodes apart <= %.3g, moved <= %.3g\n",
           (int)num(cli2, "iterations"), gap, moved);
    ck_assert_double_lt(gap, 1e-12);
    ck_assert_double_lt(moved, 1e-9);
    ck_assert_int_le((int)num(cli2, "iterations"), 2);
    free(w.xyz);
    free(b.xyz);
    free(w0.xyz);
    kill(daemon, SIGTERM);
    int st = wait_for(daemon, 20, "esgd shutdown");
    ck_assert_msg(WIFEXITED(st) && WEXITSTATUS(st) == 0, "esgd exit status 0x%x", st);
    cJSON_Delete(cli2);
    cJSON_Delete(cli);
    cJSON_Delete(rep);
}
END_TEST

/* examples/t0-curves: T0 on four curve sides gives the uniform grid of
   [0,1]^2, by `esgd run` and through the daemon (curve.define, patch.define
   with curve sides: the same report); the curves are kept in --state-dir,
   so that after a kill -9 the session solves again. */
START_TEST(t0_curves_through_the_daemon)
{
    char run_dir[512], cli_dir[512], cli2_dir[512], ready[512], bind[600], state[512], sess[512];
    cJSON *rep = run_example("t0-curves", run_dir, sizeof run_dir);
    block_t b = get_block(rep, 0);
    double e = 0;
    for (int j = 0; j < b.J; j++)
        for (int i = 0; i < b.I; i++) {
            const double *r = b.xyz + 3 * (i + b.I * j);
            e = fmax(e, fmax(fabs(r[0] - (double)i / (b.I - 1)), fabs(r[1] - (double)j / (b.J - 1))));
        }
    printf("examples/t0-curves: max node error %.3g\n", e);
    ck_assert_double_lt(e, 1e-10);
    free(b.xyz);
    snprintf(cli_dir, sizeof cli_dir, "%s/cli-t0c", tmpdir);
    snprintf(cli2_dir, sizeof cli2_dir, "%s/cli-t0c-again", tmpdir);
    snprintf(ready, sizeof ready, "%s/ready-t0c", tmpdir);
    snprintf(state, sizeof state, "%s/state-t0c", tmpdir);
    snprintf(sess, sizeof sess, "%s/session-t0c.json", tmpdir);
    snprintf(bind, sizeof bind, "ipc://%s/esgd-t0c.sock", tmpdir);
    const char *dargs[] = {"--bind", bind, "--ready-file", ready, "--state-dir", state,
                           "--threads", "1", "--quiet", NULL};
    for (int round = 0; round < 2; round++) {
        unlink(ready);
        pid_t daemon = spawn("esgd", dargs, "esgd-t0c.log");
        for (int k = 0; k < 2000 && access(ready, R_OK) != 0; k++)
            usleep(10000);
        ck_assert_msg(access(ready, R_OK) == 0, "esgd did not write its ready file");
        const char *first[] = {"--server", bind, "solve", "examples/t0-curves.json", "--out",
                               cli_dir, "--keep-session", sess, "-q", NULL};
        /* the second round joins the restored session, whose curves exist */
        const char *again[] = {"--server", bind, "--session-file", sess, "solve",
                               "examples/t0-curves.json", "--out", cli2_dir, "-q", NULL};
        run_ok("esg", round ? again : first, "esg solve examples/t0-curves.json");
        cJSON *cli = read_report(round ? cli2_dir : cli_dir);
        ck_assert_msg(cJSON_Compare(cJSON_GetObjectItemCaseSensitive(rep, "blocks"),
                                    cJSON_GetObjectItemCaseSensitive(cli, "blocks"), 1),
                      "round %d: the daemon's blocks differ from esgd run's", round);
        cJSON_Delete(cli);
        kill(daemon, SIGKILL);
        wait_for(daemon, 20, "esgd kill -9");
    }
    cJSON_Delete(rep);
}
END_TEST

/* examples/t0-curves with its surface and its five curves served by
   esg-engine: as remote (curve.eval answered live) the grid is esgd run's
   byte for byte; as lattices (201 samples of c, c', c'' per curve, the
   surface at 201 x 101) it is still the uniform grid. */
START_TEST(t0_curves_from_an_engine)
{
    char run_dir[512], dir[2][512], ready[512], bind[600], sess[2][512];
    cJSON *rep = run_example("t0-curves", run_dir, sizeof run_dir);
    block_t ref = get_block(rep, 0);
    snprintf(ready, sizeof ready, "%s/ready-ec", tmpdir);
    snprintf(bind, sizeof bind, "ipc://%s/esgd-ec.sock", tmpdir);
    const char *dargs[] = {"--bind", bind, "--ready-file", ready, "--threads", "1", "--quiet",
                           NULL};
    pid_t daemon = spawn("esgd", dargs, "esgd-ec.log");
    for (int k = 0; k < 2000 && access(ready, R_OK) != 0; k++)
        usleep(10000);
    ck_assert_msg(access(ready, R_OK) == 0, "esgd did not write its ready file");
    static const char *const as[2] = {"remote", "lattice"};
    for (int m = 0; m < 2; m++) {
        snprintf(dir[m], sizeof dir[m], "%s/t0c-%s", tmpdir, as[m]);
        snprintf(sess[m], sizeof sess[m], "%s/session-ec-%s.json", tmpdir, as[m]);
        const char *eargs[] = {"examples/t0-curves.json", "--server", bind, "--as", as[m],
                               "--session-file", sess[m], "--quiet", NULL};
        pid_t engine = spawn("esg-engine", eargs, "engine-ec.log");
        for (int k = 0; k < 2000 && access(sess[m], R_OK) != 0; k++)
            usleep(10000);
        ck_assert_msg(access(sess[m], R_OK) == 0, "esg-engine (%s) wrote no session file", as[m]);
        const char *solve[] = {"--server", bind, "--session-file", sess[m], "solve",
                               "examples/t0-curves.json", "--out", dir[m], "-q", NULL};
        run_ok("esg", solve, "esg solve examples/t0-curves.json, engine curves");
        if (m == 0)
            kill(engine, SIGTERM);
        wait_for(engine, 20, "esg-engine");
        cJSON *r = read_report(dir[m]);
        block_t b = get_block(r, 0);
        double d = 0, e = 0;
        for (int j = 0; j < b.J; j++)
            for (int i = 0; i < b.I; i++) {
                const double *x = b.xyz + 3 * (i + b.I * j), *y = ref.xyz + 3 * (i + b.I * j);
                d = fmax(d, dist3(x, y));
                e = fmax(e, fmax(fabs(x[0] - (double)i / (b.I - 1)),
                                 fabs(x[1] - (double)j / (b.J - 1))));
            }
        printf("examples/t0-curves, %s surface and curves: %.3g from esgd run's grid, %.3g "
               "from the uniform grid\n", as[m], d, e);
        if (m == 0)
            ck_assert_double_eq(d, 0);
        ck_assert_double_lt(e, 1e-10);
        free(b.xyz);
        cJSON_Delete(r);
    }
    free(ref.xyz);
    cJSON_Delete(rep);
    kill(daemon, SIGTERM);
    int ds = wait_for(daemon, 20, "esgd shutdown");
    ck_assert_msg(WIFEXITED(ds) && WEXITSTATUS(ds) == 0, "esgd exit status 0x%x", ds);
}
END_TEST

/* T9 with both surfaces served live by esg-engine (remote): corners,
   tracing and point inversions ask the engine for whole steps at once
   (METHOD §9), so the solve sends a few hundred eval requests, not the
   18,176 one-point requests it sent before, and the grid is builtin's, byte
   for byte. */
START_TEST(t9_remote_engine_batched)
{
    char run_dir[512], rem_dir[512], ready[512], bind[600], sess[512];
    cJSON *rep = run_example("t9", run_dir, sizeof run_dir);
    cJSON_Delete(rep);
    snprintf(rem_dir, sizeof rem_dir, "%s/remote-t9", tmpdir);
    snprintf(ready, sizeof ready, "%s/ready-rt9", tmpdir);
    snprintf(sess, sizeof sess, "%s/session-rt9.json", tmpdir);
    snprintf(bind, sizeof bind, "ipc://%s/esgd-rt9.sock", tmpdir);
    const char *dargs[] = {"--bind", bind, "--ready-file", ready, "--threads", "1", "--quiet",
                           NULL};
    pid_t daemon = spawn("esgd", dargs, "esgd-rt9.log");
    for (int k = 0; k < 2000 && access(ready, R_OK) != 0; k++)
        usleep(10000);
    ck_assert_msg(access(ready, R_OK) == 0, "esgd did not write its ready file");
    const char *eargs[] = {"examples/t9.json", "--server", bind, "--as", "remote",
                           "--session-file", sess, "--quiet", NULL};
    pid_t engine = spawn("esg-engine", eargs, "engine-rt9.log");
    for (int k = 0; k < 2000 && access(sess, R_OK) != 0; k++)
        usleep(10000);
    ck_assert_msg(access(sess, R_OK) == 0, "esg-engine wrote no session file");
    const char *solve[] = {"--server", bind, "--session-file", sess, "solve",
                           "examples/t9.json", "--out", rem_dir, "-q", NULL};
    run_ok("esg", solve, "esg solve examples/t9.json, remote surfaces");
    const char *stats[] = {"--server", bind, "stats", NULL};
    run_ok("esg", stats, "esg stats");
    char logpath[600];
    snprintf(logpath, sizeof logpath, "%s/prog.log", tmpdir);
    char *text = slurp(logpath);
    esg_error_t e = {0};
    cJSON *st = esg_json_parse(text, strlen(text), &e);
    free(text);
    ck_assert_msg(st, "esg stats: %s", e.msg);
    const double evals = num(st, "evals_forwarded");
    cJSON_Delete(st);
    ck_assert_double_gt(evals, 0);
    ck_assert_double_lt(evals, 1000);
    cJSON *r1 = read_report(run_dir), *r2 = read_report(rem_dir);
    for (int k = 0; k < 2; k++) {
        block_t x = get_block(r1, k), y = get_block(r2, k);
        double d = 0;
        for (int q = 0; q < 3 * x.I * x.J; q++)
            d = fmax(d, fabs(x.xyz[q] - y.xyz[q]));
        printf("examples/t9 with remote surfaces: %.0f eval requests; block %d %.3g from "
               "builtin's\n", evals, k, d);
        ck_assert_msg(d <= 1e-12, "block %d: remote grid %.3g from builtin's", k, d);
        free(x.xyz);
        free(y.xyz);
    }
    cJSON_Delete(r1);
    cJSON_Delete(r2);
    kill(engine, SIGTERM);
    wait_for(engine, 20, "esg-engine shutdown");
    kill(daemon, SIGTERM);
    int ds = wait_for(daemon, 20, "esgd shutdown");
    ck_assert_msg(WIFEXITED(ds) && WEXITSTATUS(ds) == 0, "esgd exit status 0x%x", ds);
}
END_TEST

static Suite *suite(void)
{
    Suite *s = suite_create("examples");
    TCase *tc = tcase_create("examples");
    tcase_add_checked_fixture(tc, setup, teardown);
    tcase_set_timeout(tc, 4 * RUN_TIMEOUT_S);
    tcase_add_test(tc, t1_uniform);
    tcase_add_test(tc, t4_wavy_edge);
    tcase_add_test(tc, t9_wing_fuselage);
    tcase_add_test(tc, split_saddle_equals_single_block);
    tcase_add_test(tc, cylinder_ogrid);
    tcase_add_test(tc, cap_pole);
    tcase_add_test(tc, sphere_two_surfaces);
    tcase_add_test(tc, wing_seam);
    tcase_add_test(tc, orthogonal_curved_edge);
    tcase_add_test(tc, t9_through_the_daemon);
    tcase_add_test(tc, t0_curves_through_the_daemon);
    tcase_add_test(tc, t9_remote_engine_batched);
    tcase_add_test(tc, t0_curves_from_an_engine);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
