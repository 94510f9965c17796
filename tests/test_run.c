/* test_run.c: the real `esgd run` binary ($ESG_BIN/esgd, default ./bin/esgd)
   on every bad case file in tests/cases/bad (exit 1, a message naming the
   field, no signal; among them issue 4's bad multi-block definitions), on
   usage errors (exit 2) and on examples/t0.json. The multi-block examples
   are in test_examples.c. */
#include "esg_json.h"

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

#define BAD_DIR "tests/cases/bad"
#define RUN_TIMEOUT_S 60.0

/* What each bad file must make esgd print on stderr. A file in BAD_DIR
   without an entry here fails the test, so that no case goes unchecked. */
static const struct {
    const char *file;
    const char *expect;
} bad_files[] = {
    {"box-out-of-range.json", "patches[0].control.boxes[0].i[1]"},
    {"corner-not-needed.json", "patches[0].corners.imin_jmin: edges imin and jmin are parameter"},
    {"corner-outside-domain.json", "patches[0].corners.imax_jmin: (3, -1) is outside the domain"},
    {"degenerate-pole.json", "node (i=9, j=1)"},
    {"dims-too-small.json", "patches[0].dims[0]: must be >= 3"},
    {"duplicate-patch.json", "patches[1].name"},
    {"edge-outside-domain.json", "patches[0].edges.imax.u"},
    {"empty.json", "empty"},
    {"huge-dims.json", "patches[0].dims[0]"},
    {"inf-overflow.json", "patches[0].edges.imax.u"},
    {"init-unknown.json", "patches[0].init: must be \"tfi\" or \"elliptic_edges\""},
    {"intersect-edge.json", "patches[0].edges.imin.intersect: 's' is the patch's own surface"},
    {"intersect-never-meets.json", "patches[0]: patch 'lost': corner (i=I, j=1), where imax (the "
                                   "intersection with 'far') meets jmin (v = -1), could not be found"},
    {"intersect-unknown-surface.json", "patches[0].edges.imax.intersect: unknown surface 'nowhere'"},
    {"missing-dims.json", "patches[0].dims: missing"},
    {"nan-literal.json", "line 3, column 28"},
    {"nan-string.json", "patches[0].edges.imin.u"},
    {"negative-f.json", "patches[0].control.boxes[0].f"},
    {"not-converged.json", "solver.max_iter"},
    {"shared-different-curves.json", "shared edge 0 (A.imax - B.imin): the sides lie on "
                                     "different curves: node 2 of A.imax is 0.148 from B.imin"},
    {"shared-floating-surfaces.json", "shared_edges[0].kind: a floating interface along the "
                                      "intersection of 'wing' and 'body' is not supported"},
    {"shared-missing-patch.json", "shared_edges[0].b.patch: unknown patch 'Z'"},
    {"shared-node-counts.json", "shared_edges[0]: edge a has 6 nodes but edge b has 7"},
    {"shared-nodes-apart.json", "shared edge 0 (A.imax - B.imin): node 1 of A.imax and node 1 of "
                                "B.imin do not coincide"},
    {"shared-no-curve.json", "shared_edges[0]: patches 'A' and 'B' lie on different surfaces, so "
                             "A.imax or B.imin must be a parameter line (the seam's curve)"},
    {"shared-orthogonal-partner.json", "shared edge 0 (A.imax - B.imin): orthogonality cannot "
                                       "hold on B.imin: the seam's nodes lie on A.imax's curve"},
    {"shared-twice.json", "shared_edges[1].b: edge A.imax is shared twice (also by "
                          "shared_edges[0])"},
    {"shared-weights.json", "shared_edges[0].weights: must be two numbers >= 0 with sum 1, got "
                            "[0.7, 0.5] (sum 1.2)"},
    {"trailing-garbage.json", "trailing"},
    {"unknown-builtin.json", "surfaces[0].builtin"},
    {"unknown-key.json", "patches[0].Edges"},
    {"unknown-surface.json", "patches[0].surface"},
    {"wrong-type.json", "patches[0].dims"},
};
#define NBAD (sizeof bad_files / sizeof bad_files[0])

static char esgd[4096];
static char tmpdir[256];

static void setup(void)
{
    const char *bin = getenv("ESG_BIN");
    snprintf(esgd, sizeof esgd, "%s/esgd", bin && bin[0] ? bin : "./bin");
    snprintf(tmpdir, sizeof tmpdir, "/tmp/esg_test_run_XXXXXX");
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

typedef struct {
    int exited;       /* 1: exited normally, with `code`            */
    int code;
    int signo;        /* signal that ended it (0: none)             */
    int timed_out;
    char *err;        /* its stderr, NUL-terminated; caller frees   */
} run_t;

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

/* Sanitizers exit with 1 by default, which a bad case also does: give
   them codes of their own so that a sanitizer report cannot pass. */
static char **child_env(void)
{
    size_t n = 0;
    while (environ[n])
        n++;
    char **env = calloc(n + 3, sizeof *env);
    size_t m = 0;
    for (size_t k = 0; k < n; k++)
        if (strncmp(environ[k], "ASAN_OPTIONS=", 13) != 0 &&
            strncmp(environ[k], "UBSAN_OPTIONS=", 14) != 0)
            env[m++] = environ[k];
    env[m++] = "ASAN_OPTIONS=exitcode=86:detect_leaks=1";
    env[m++] = "UBSAN_OPTIONS=exitcode=87:print_stacktrace=1";
    env[m] = NULL;
    return env;
}

/* Run esgd with argv (argv[0] is set here), stdout to /dev/null, stderr
   to a file; wait at most RUN_TIMEOUT_S, then kill it. */
static run_t run_esgd(const char *const *args)
{
    run_t r = {0};
    const char *argv[16];
    size_t n = 0;
    argv[n++] = esgd;
    for (size_t k = 0; args[k] && n < 15; k++)
        argv[n++] = args[k];
    argv[n] = NULL;
    char errpath[300];
    snprintf(errpath, sizeof errpath, "%s/stderr.txt", tmpdir);
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_addopen(&fa, 1, "/dev/null", O_WRONLY, 0);
    posix_spawn_file_actions_addopen(&fa, 2, errpath, O_WRONLY | O_CREAT | O_TRUNC, 0644);
    char **env = child_env();
    pid_t pid;
    int rc = posix_spawn(&pid, esgd, &fa, NULL, (char *const *)argv, env);
    posix_spawn_file_actions_destroy(&fa);
    free(env);
    ck_assert_msg(rc == 0, "cannot start %s: %s (set ESG_BIN)", esgd, strerror(rc));
    struct timespec t0, now, nap = {0, 5 * 1000 * 1000};
    clock_gettime(CLOCK_MONOTONIC, &t0);
    int status = 0;
    for (;;) {
        pid_t w = waitpid(pid, &status, WNOHANG);
        if (w == pid)
            break;
        ck_assert_msg(w == 0 || errno == EINTR, "waitpid: %s", strerror(errno));
        clock_gettime(CLOCK_MONOTONIC, &now);
        double dt = (double)(now.tv_sec - t0.tv_sec) + 1e-9 * (double)(now.tv_nsec - t0.tv_nsec);
        if (dt > RUN_TIMEOUT_S) {
            kill(pid, SIGKILL);
            waitpid(pid, &status, 0);
            r.timed_out = 1;
            break;
        }
        nanosleep(&nap, NULL);
    }
    if (WIFEXITED(status)) {
        r.exited = 1;
        r.code = WEXITSTATUS(status);
    } else if (WIFSIGNALED(status)) {
        r.signo = WTERMSIG(status);
    }
    r.err = slurp(errpath);
    return r;
}

static int table_index(const char *file)
{
    for (size_t k = 0; k < NBAD; k++)
        if (strcmp(bad_files[k].file, file) == 0)
            return (int)k;
    return -1;
}

START_TEST(every_bad_file_is_in_the_table)
{
    DIR *d = opendir(BAD_DIR);
    ck_assert_msg(d != NULL, "cannot open %s (run from the top directory)", BAD_DIR);
    struct dirent *e;
    size_t seen = 0;
    while ((e = readdir(d))) {
        size_t n = strlen(e->d_name);
        if (n < 5 || strcmp(e->d_name + n - 5, ".json") != 0)
            continue;
        ck_assert_msg(table_index(e->d_name) >= 0, "%s/%s has no expected message in test_run.c",
                      BAD_DIR, e->d_name);
        seen++;
    }
    closedir(d);
    ck_assert_uint_eq(seen, NBAD);
}
END_TEST

START_TEST(bad_file_fails_naming_the_field)
{
    const char *file = bad_files[_i].file, *expect = bad_files[_i].expect;
    char path[512], out[512];
    snprintf(path, sizeof path, "%s/%s", BAD_DIR, file);
    snprintf(out, sizeof out, "%s/out", tmpdir);
    const char *args[] = {"run", path, "--out", out, "--quiet", NULL};
    run_t r = run_esgd(args);
    ck_assert_msg(!r.timed_out, "%s: timed out", file);
    ck_assert_msg(r.exited, "%s: killed by signal %d; stderr:\n%s", file, r.signo, r.err);
    ck_assert_msg(r.code == 1, "%s: exit %d, want 1; stderr:\n%s", file, r.code, r.err);
    ck_assert_msg(strstr(r.err, expect) != NULL, "%s: stderr lacks '%s':\n%s", file, expect,
                  r.err);
    ck_assert_msg(strstr(r.err, "esgd run: ") != NULL, "%s: no program prefix:\n%s", file, r.err);
    ck_assert_msg(strstr(r.err, "Sanitizer") == NULL && strstr(r.err, "runtime error") == NULL,
                  "%s: sanitizer report:\n%s", file, r.err);
    free(r.err);
}
END_TEST

START_TEST(usage_errors_exit_2)
{
    char out[512];
    snprintf(out, sizeof out, "%s/out", tmpdir);
    const char *a0[] = {"run", NULL};
    const char *a1[] = {"run", "examples/t0.json", NULL};
    const char *a2[] = {"run", "examples/t0.json", "--out", NULL};
    const char *a3[] = {"run", "examples/t0.json", "--out", out, "--format", "hdf5", NULL};
    const char *a4[] = {"run", "examples/t0.json", "--out", out, "--frobnicate", NULL};
    const char *a5[] = {"run", "examples/t0.json", "examples/t0.json", "--out", out, NULL};
    const char *const *all[] = {a0, a1, a2, a3, a4, a5};
    for (size_t k = 0; k < sizeof all / sizeof all[0]; k++) {
        run_t r = run_esgd(all[k]);
        ck_assert_msg(r.exited && r.code == 2, "usage case %zu: exited %d code %d signal %d:\n%s",
                      k, r.exited, r.code, r.signo, r.err);
        ck_assert_msg(strstr(r.err, "esgd run") != NULL, "usage case %zu: %s", k, r.err);
        free(r.err);
    }
    struct stat sb;
    ck_assert_msg(stat(out, &sb) != 0, "a usage error created %s", out);
}
END_TEST

START_TEST(missing_case_file)
{
    char out[512];
    snprintf(out, sizeof out, "%s/out", tmpdir);
    const char *args[] = {"run", "tests/cases/no-such-case.json", "--out", out, NULL};
    run_t r = run_esgd(args);
    ck_assert_msg(r.exited && r.code == 1, "exit %d signal %d", r.code, r.signo);
    ck_assert_msg(strstr(r.err, "no-such-case.json") && strstr(r.err, "cannot open"), "%s", r.err);
    free(r.err);
}
END_TEST

static int exists(const char *dir, const char *name)
{
    char p[1024];
    snprintf(p, sizeof p, "%s/%s", dir, name);
    struct stat sb;
    return stat(p, &sb) == 0 && S_ISREG(sb.st_mode) && sb.st_size > 0;
}

/* T0 end to end: converges, and report.json holds the uniform Cartesian
   grid of [0,1]^2 (METHOD §8) to 1e-10, printed to round-trip. */
START_TEST(good_run_t0)
{
    char out[512];
    snprintf(out, sizeof out, "%s/nested/dir", tmpdir);   /* mkdir -p */
    const char *args[] = {"run", "examples/t0.json", "--out", out, NULL};
    run_t r = run_esgd(args);
    ck_assert_msg(r.exited && r.code == 0, "exit %d signal %d timeout %d; stderr:\n%s", r.code,
                  r.signo, r.timed_out, r.err);
    ck_assert_msg(strstr(r.err, "iter 1  residual") != NULL, "no progress lines:\n%s", r.err);
    free(r.err);
    ck_assert(exists(out, "report.json"));
    ck_assert(exists(out, "grid.xyz"));
    ck_assert(exists(out, "grid.vtm"));
    ck_assert(exists(out, "grid_plane.vts"));
    ck_assert(exists(out, "grid.cgns"));

    char path[1024];
    snprintf(path, sizeof path, "%s/report.json", out);
    char *text = slurp(path);
    esg_error_t err = {0};
    cJSON *rep = esg_json_parse(text, strlen(text), &err);
    free(text);
    ck_assert_msg(rep != NULL, "report.json: %s", err.msg);
    ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(rep, "converged")));
    long iters = 0;
    ck_assert_int_eq(esg_json_get_int(rep, "iterations", "", 1, 1, 50, &iters, &err), ESG_OK);
    const cJSON *hist = cJSON_GetObjectItemCaseSensitive(rep, "residual_history");
    ck_assert_int_eq(cJSON_GetArraySize(hist), (int)iters);
    double res = 1;
    ck_assert_int_eq(esg_json_get_double(rep, "residual", "", 1, &res, &err), ESG_OK);
    ck_assert(res < 1e-10);
    const cJSON *b = cJSON_GetArrayItem(cJSON_GetObjectItemCaseSensitive(rep, "blocks"), 0);
    long I = 0, J = 0;
    ck_assert_int_eq(esg_json_get_int(b, "I", "blocks[0]", 1, 3, 4096, &I, &err), ESG_OK);
    ck_assert_int_eq(esg_json_get_int(b, "J", "blocks[0]", 1, 3, 4096, &J, &err), ESG_OK);
    ck_assert(I == 21 && J == 17);
    double *xyz = malloc(3 * (size_t)(I * J) * sizeof *xyz);
    ck_assert_int_eq(esg_json_get_doubles(cJSON_GetObjectItemCaseSensitive(b, "xyz"),
                                          "blocks[0].xyz", xyz, 3 * (size_t)(I * J), &err),
                     ESG_OK);
    double emax = 0;
    for (long j = 0; j < J; j++)
        for (long i = 0; i < I; i++) {
            const double *x = xyz + 3 * (i + I * j);
            emax = fmax(emax, fabs(x[0] - (double)i / (double)(I - 1)));
            emax = fmax(emax, fabs(x[1] - (double)j / (double)(J - 1)));
            emax = fmax(emax, fabs(x[2]));
        }
    ck_assert_msg(emax < 1e-10, "T0 max node error %.3g", emax);
    free(xyz);
    const cJSON *t = cJSON_GetObjectItemCaseSensitive(rep, "timing");
    const char *tk[] = {"evaluation", "assembly", "factorization", "linear_solve", "total"};
    for (size_t k = 0; k < 5; k++) {
        double v = -1;
        ck_assert_msg(esg_json_get_double(t, tk[k], "timing", 1, &v, &err) == ESG_OK, "%s",
                      err.msg);
        ck_assert(v >= 0);
    }
    cJSON_Delete(rep);
}
END_TEST

START_TEST(quiet_and_ascii)
{
    char out[512];
    snprintf(out, sizeof out, "%s/q", tmpdir);
    const char *args[] = {"run", "examples/t0.json", "--out", out, "--format", "ascii", "--quiet",
                          NULL};
    run_t r = run_esgd(args);
    ck_assert_msg(r.exited && r.code == 0, "exit %d signal %d:\n%s", r.code, r.signo, r.err);
    ck_assert_msg(r.err[0] == '\0', "--quiet printed:\n%s", r.err);
    free(r.err);
    char path[1024];
    snprintf(path, sizeof path, "%s/grid.xyz", out);
    char *text = slurp(path);
    /* ASCII Plot3D: printable text only (the block count comes first) */
    ck_assert(text[0] != '\0');
    for (const char *c = text; *c; c++)
        ck_assert_msg(*c == '\n' || *c == ' ' || *c == '\t' || (*c > 0x20 && *c < 0x7f),
                      "byte 0x%02x in ASCII grid.xyz", (unsigned char)*c);
    free(text);
}
END_TEST

/* --out naming an existing file: a clear error, not a crash. */
START_TEST(out_is_a_file)
{
    char out[512];
    snprintf(out, sizeof out, "%s/file", tmpdir);
    FILE *fp = fopen(out, "w");
    ck_assert_ptr_nonnull(fp);
    fclose(fp);
    const char *args[] = {"run", "examples/t0.json", "--out", out, "--quiet", NULL};
    run_t r = run_esgd(args);
    ck_assert_msg(r.exited && r.code == 1, "exit %d signal %d:\n%s", r.code, r.signo, r.err);
    ck_assert_msg(strstr(r.err, "--out"), "%s", r.err);
    free(r.err);
}
END_TEST

static Suite *run_suite(void)
{
    Suite *s = suite_create("run");
    TCase *tc = tcase_create("run");
    tcase_add_checked_fixture(tc, setup, teardown);
    tcase_set_timeout(tc, 2 * RUN_TIMEOUT_S * 6 + 10);
    tcase_add_test(tc, every_bad_file_is_in_the_table);
    tcase_add_loop_test(tc, bad_file_fails_naming_the_field, 0, (int)NBAD);
    tcase_add_test(tc, usage_errors_exit_2);
    tcase_add_test(tc, missing_case_file);
    tcase_add_test(tc, good_run_t0);
    tcase_add_test(tc, quiet_and_ascii);
    tcase_add_test(tc, out_is_a_file);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(run_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
