/* test_python.c: the Python geometry engine (client/python/esg_engine.py,
   run by Debian's /usr/bin/python3 with python3-zmq) against the real
   bin/esgd ($ESG_BIN) on an ipc:// endpoint in a temporary directory. The
   T2 wing and the monkey saddle, computed in Python, served as `remote`
   (to another connection through a session file, to bin/esg solve, and to
   the engine's own solve on the same connection) give the builtin
   in-process grid bit for bit in the same iterations; served as a
   `lattice` they give the same grid as bin/esg-engine's lattice bit for
   bit, within the Hermite interpolation error of the builtin one. Every
   wait is bounded; every child is killed in teardown. */
#include "esg_case.h"
#include "esg_json.h"
#include "lib/esg_client.h"
#include "lib/esg_client_case.h"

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
#include <unistd.h>

#include "proc_harness.h"   /* spawn, spawn_path, wait_exit, kill_child, wait_file, tmp_path, rm_rf */

#define CALL_TIMEOUT 30.0           /* longest silence a test call accepts */
#define ENGINE "client/python/esg_engine.py"
/* Debian's interpreter, where python3-zmq lives (scripts/deps.sh): a
   python3 found on PATH (pyenv, a venv) may lack zmq. ESG_PYTHON overrides. */
#define DEFAULT_PYTHON "/usr/bin/python3"

/* Measured here: the T2 grid (33x17) from a 201x101 lattice is 4.35e-11
   from the builtin one, as the largest coordinate difference of a node
   (51x26: 7.96e-09, 101x51: 6.31e-10: factors 12.6 and 14.5 per halving of
   h, the O(h^4) of bicubic Hermite). The bound leaves a factor 4.6. */
#define LATTICE_201_BOUND 2e-10

static char python[2048];
static char ep[512];
static pid_t daemon_pid;

/* ---- processes ---- */

/* python3 client/python/esg_engine.py args... */
static pid_t spawn_python(const char *const *args, const char *log)
{
    const char *argv[64];
    int n = 0;
    argv[n++] = ENGINE;
    for (int k = 0; args[k] && n < 63; k++)
        argv[n++] = args[k];
    argv[n] = NULL;
    return spawn_path(python, argv, log);
}

/* The exit code of pid within `timeout` s (killed and -1 if it overruns). */
static int exit_code(pid_t pid, double timeout)
{
    int st = wait_exit(pid, timeout);
    if (st == -1) {
        kill_child(pid);
        return -1;
    }
    return WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
}

/* Copy tmpdir/log to stderr (a failing child says why there). */
static void dump_log(const char *log)
{
    char path[512], line[1024];
    tmp_path(path, sizeof path, log);
    FILE *fp = fopen(path, "r");
    while (fp && fgets(line, sizeof line, fp))
        fprintf(stderr, "%s: %s", log, line);
    if (fp)
        fclose(fp);
}

/* Whole file into a malloc'ed buffer (caller frees); *n its size. */
static char *slurp(const char *path, size_t *n)
{
    FILE *fp = fopen(path, "rb");
    ck_assert_msg(fp != NULL, "%s: %s", path, strerror(errno));
    fseek(fp, 0, SEEK_END);
    long len = ftell(fp);
    fseek(fp, 0, SEEK_SET);
    ck_assert_int_ge(len, 0);
    char *buf = malloc((size_t)len + 1);
    ck_assert_ptr_nonnull(buf);
    *n = fread(buf, 1, (size_t)len, fp);
    fclose(fp);
    buf[*n] = '\0';
    return buf;
}

/* ---- the daemon fixture ---- */

static void setup(void)
{
    const char *b = getenv("ESG_BIN"), *py = getenv("ESG_PYTHON");
    snprintf(bin_dir, sizeof bin_dir, "%s", b && b[0] ? b : "./bin");
    snprintf(python, sizeof python, "%s", py && py[0] ? py : DEFAULT_PYTHON);
    snprintf(tmpdir, sizeof tmpdir, "/tmp/esg_test_python_XXXXXX");
    ck_assert_ptr_nonnull(mkdtemp(tmpdir));
    nchildren = 0;
    char ready[512];
    tmp_path(ready, sizeof ready, "ready");
    snprintf(ep, sizeof ep, "ipc://%s/esgd.sock", tmpdir);
    const char *args[] = {"--bind", ep, "--ready-file", ready, "--threads", "2",
                          "--eval-timeout", "10", "--quiet", NULL};
    daemon_pid = spawn("esgd", args, "esgd.log");
    ck_assert_msg(wait_file(ready, 20) == 0, "esgd did not write its ready file");
}

static void teardown(void)
{
    for (int k = 0; k < nchildren; k++)
        if (children[k] && children[k] != daemon_pid)
            kill_child(children[k]);
    int st = -1;
    if (daemon_pid > 0) {
        kill(daemon_pid, SIGTERM);
        st = wait_exit(daemon_pid, 10);
        if (st == -1)
            kill_child(daemon_pid);
    }
    int clean = st != -1 && WIFEXITED(st) && WEXITSTATUS(st) == 0;
    if (!clean)
        dump_log("esgd.log");
    rm_rf(tmpdir);
    ck_assert_msg(clean, "esgd did not exit cleanly on SIGTERM (status %d)", st);
}

/* ---- clients and references ---- */

static esg_client_t *connect_to(void)
{
    esg_rpc_fault_t f = {0};
    esg_client_t *cl = esg_client_connect(ep, "test_python", 10, &f);
    ck_assert_msg(cl != NULL, "connect %s: %s", ep, f.msg);
    return cl;
}

static cJSON *call_ok(esg_client_t *cl, const char *method, cJSON *params)
{
    esg_rpc_fault_t f = {0};
    esg_msg_t rep;
    int rc = esg_client_call(cl, method, params, CALL_TIMEOUT, &rep, &f);
    ck_assert_msg(rc == 0, "%s failed: %d %s", method, rc, f.msg);
    cJSON *r = cJSON_Duplicate(rep.result, 1);
    esg_msg_clear(&rep);
    return r;
}

static cJSON *parse(const char *text, size_t n)
{
    esg_error_t e = {0};
    cJSON *x = esg_json_parse(text, n, &e);
    ck_assert_msg(x != NULL, "bad JSON: %s: %.200s", e.msg, text);
    return x;
}

static cJSON *read_json(const char *path)
{
    size_t n;
    char *buf = slurp(path, &n);
    cJSON *x = parse(buf, n);
    free(buf);
    return x;
}

/* Bind cl to the session named in an engine's session file. */
static void resume_from_file(esg_client_t *cl, const char *sfile)
{
    cJSON *s = read_json(sfile);
    cJSON *p = cJSON_CreateObject();
    cJSON_AddStringToObject(p, "session", esg_client_str(s, "session"));
    cJSON_AddStringToObject(p, "token", esg_client_str(s, "token"));
    cJSON_Delete(call_ok(cl, "session.resume", p));
    cJSON_Delete(s);
}

typedef struct {
    int I, J, iterations;
    double *xyz;   /* owned [3 I J] */
} grid_t;

/* The case solved in process with its builtin surfaces (patch 0). */
static grid_t solve_builtin(const char *path)
{
    cJSON *root = NULL;
    esg_case_t *c = NULL;
    esg_error_t e = {0};
    ck_assert_msg(esg_case_read(path, &root, &c, &e) == ESG_OK, "%s: %s", path, e.msg);
    for (size_t k = 0; k < c->npatch; k++)
        ck_assert_msg(esg_patch_init_tfi(c->patch[k], &e) == ESG_OK, "%s", e.msg);
    esg_solve_result_t res;
    memset(&res, 0, sizeof res);
    ck_assert_msg(esg_solve(c->patch, c->npatch, c->shared, c->nshared, &c->opt, NULL, NULL,
                            &res, &e) == ESG_OK,
                  "%s", e.msg);
    grid_t g = {c->patch[0]->I, c->patch[0]->J, res.iterations, NULL};
    size_t n = 3 * (size_t)g.I * (size_t)g.J;
    g.xyz = malloc(n * sizeof *g.xyz);
    memcpy(g.xyz, c->patch[0]->xyz, n * sizeof *g.xyz);
    esg_solve_result_free(&res);
    esg_case_destroy(&c);
    cJSON_Delete(root);
    return g;
}

/* Send the case to cl's session (the engine's surface of the same name is
   used as it is), solve, fetch patch 0's xyz. */
static grid_t solve_in_session(esg_client_t *cl, const char *path)
{
    cJSON *root = NULL;
    esg_case_t *c = NULL;
    esg_error_t e = {0};
    ck_assert_msg(esg_case_read(path, &root, &c, &e) == ESG_OK, "%s: %s", path, e.msg);
    esg_rpc_fault_t f = {0};
    ck_assert_msg(esg_client_send_case(cl, root, CALL_TIMEOUT, &f) == 0, "send case: %s", f.msg);
    cJSON *sp = cJSON_CreateObject();
    cJSON_AddItemToObject(sp, "solver",
                          cJSON_Duplicate(cJSON_GetObjectItemCaseSensitive(root, "solver"), 1));
    cJSON *res = call_ok(cl, "solve", sp);
    ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(res, "converged")));
    grid_t g = {c->patch[0]->I, c->patch[0]->J, (int)esg_client_num(res, "iterations"), NULL};
    cJSON_Delete(res);
    cJSON *gp = cJSON_CreateObject();
    cJSON_AddStringToObject(gp, "patch", c->patch[0]->name);
    esg_msg_t rep;
    int rc = esg_client_call(cl, "grid.get", gp, CALL_TIMEOUT, &rep, &f);
    ck_assert_msg(rc == 0, "grid.get: %s", f.msg);
    size_t n = (size_t)g.I * (size_t)g.J, cap = 0, got = 0;
    rc = esg_msg_get_array(&rep, cJSON_GetObjectItemCaseSensitive(rep.result, "xyz"),
                           "result.xyz", 3, n, &g.xyz, &cap, &got, &f);
    ck_assert_msg(rc == 0 && got == n, "result.xyz: %s", f.msg);
    esg_msg_clear(&rep);
    esg_case_destroy(&c);
    cJSON_Delete(root);
    return g;
}

static double max_diff(const double *a, const double *b, size_t n)
{
    double m = 0;
    for (size_t k = 0; k < n; k++)
        m = fmax(m, fabs(a[k] - b[k]));
    return m;
}

static int same_bits(const grid_t *a, const grid_t *b)
{
    return a->I == b->I && a->J == b->J &&
           memcmp(a->xyz, b->xyz, 3 * (size_t)a->I * (size_t)a->J * sizeof *a->xyz) == 0;
}

/* Start the Python engine on `case_path` with extra args; it writes its
   session file tmpdir/sname once its surfaces are defined. */
static pid_t start_python(const char *case_path, const char *const *extra, const char *sname,
                          const char *log, char *sfile, size_t n)
{
    tmp_path(sfile, n, sname);
    const char *args[32] = {case_path, "--server", ep, "--session-file", sfile, "--quiet"};
    int k = 6;
    for (int q = 0; extra[q] && k < 31; q++)
        args[k++] = extra[q];
    args[k] = NULL;
    pid_t pid = spawn_python(args, log);
    if (wait_file(sfile, 30) != 0) {
        dump_log(log);
        ck_abort_msg("%s wrote no session file (is python3-zmq installed for %s?)", ENGINE,
                     python);
    }
    return pid;
}

static void stop_engine(pid_t pid, const char *log)
{
    kill(pid, SIGTERM);
    int rc = exit_code(pid, 10);
    if (rc != 0)
        dump_log(log);
    ck_assert_msg(rc == 0, "%s did not stop cleanly on SIGTERM (%d)", ENGINE, rc);
}

/* ================================================================== */

/* Remote, evaluated in Python for another connection of the session, over
   binary frames and over JSON arrays: the builtin grid bit for bit. */
START_TEST(remote_matches_builtin)
{
    static const char *const cases[] = {"examples/t2-p1.json", "examples/t2-p2.json",
                                        "examples/t5.json"};
    static const char *const transports[] = {"binary", "json"};
    for (int c = 0; c < 3; c++) {
        grid_t ref = solve_builtin(cases[c]);
        for (int t = 0; t < 2; t++) {
            if (c > 0 && t > 0)
                continue;   /* JSON transport once is enough */
            char sfile[512], sname[64], log[64];
            snprintf(sname, sizeof sname, "remote-%d-%d.session", c, t);
            snprintf(log, sizeof log, "python-remote-%d-%d.log", c, t);
            const char *extra[] = {"--as", "remote", "--transport", transports[t], NULL};
            pid_t eng = start_python(cases[c], extra, sname, log, sfile, sizeof sfile);
            esg_client_t *cl = connect_to();
            resume_from_file(cl, sfile);
            cJSON *st = call_ok(cl, "status", NULL);
            const cJSON *surf = cJSON_GetObjectItemCaseSensitive(
                cJSON_GetObjectItemCaseSensitive(st, "session"), "surfaces");
            ck_assert_str_eq(esg_client_str(cJSON_GetArrayItem(surf, 0), "kind"), "remote");
            cJSON_Delete(st);
            double t0 = esg_rpc_now();
            grid_t g = solve_in_session(cl, cases[c]);
            double dt = esg_rpc_now() - t0;
            ck_assert_int_eq(g.iterations, ref.iterations);
            ck_assert_msg(same_bits(&g, &ref), "%s (%s): Python remote differs from builtin by %g",
                          cases[c], transports[t],
                          max_diff(g.xyz, ref.xyz, 3 * (size_t)g.I * (size_t)g.J));
            fprintf(stderr, "python remote (%s): %s %dx%d in %d iterations, %.3f s, "
                            "bit for bit equal to builtin\n",
                    transports[t], cases[c], g.I, g.J, g.iterations, dt);
            free(g.xyz);
            esg_client_destroy(&cl);
            stop_engine(eng, log);
        }
        free(ref.xyz);
    }
}
END_TEST

/* The engine solves itself: it defines the patch, calls solve and answers
   the daemon's eval requests on that same connection while the solve is
   open, then fetches the grid (DIR/<patch>.xyz.f8). */
START_TEST(engine_solves_on_its_connection)
{
    static const char *const cases[] = {"examples/t2-p1.json", "examples/t5.json"};
    static const char *const patches[] = {"wing", "saddle"};
    for (int c = 0; c < 2; c++) {
        grid_t ref = solve_builtin(cases[c]);
        char out[512], log[64], path[600];
        snprintf(log, sizeof log, "python-solve-%d.log", c);
        tmp_path(out, sizeof out, log);   /* a directory named after the log */
        strcat(out, ".d");
        const char *args[] = {cases[c], "--server", ep, "--solve", out, "--progress", NULL};
        int rc = exit_code(spawn_python(args, log), 60);
        if (rc != 0)
            dump_log(log);
        ck_assert_msg(rc == 0, "%s --solve %s: exit %d", ENGINE, cases[c], rc);
        snprintf(path, sizeof path, "%s/%s.xyz.f8", out, patches[c]);
        size_t n;
        char *bytes = slurp(path, &n);
        ck_assert_uint_eq(n, 3 * (size_t)ref.I * (size_t)ref.J * sizeof(double));
        ck_assert_msg(memcmp(bytes, ref.xyz, n) == 0, "%s: the engine's grid differs", cases[c]);
        free(bytes);
        snprintf(path, sizeof path, "%s/result.json", out);
        cJSON *res = read_json(path);
        ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(res, "converged")));
        ck_assert_int_eq((int)esg_client_num(res, "iterations"), ref.iterations);
        double calls = esg_client_num(res, "engine_calls");
        ck_assert_msg(calls >= ref.iterations && calls <= 3 * (ref.iterations + 1),
                      "%g engine calls for %d iterations", calls, ref.iterations);
        ck_assert_double_eq(esg_client_num(res, "engine_evals"), calls);
        /* A progress line per Newton iteration reached the engine. */
        snprintf(path, sizeof path, "%s/%s", tmpdir, log);
        char *text = slurp(path, &n);
        int lines = 0;
        for (const char *s = text; (s = strstr(s, "iteration ")); s++)
            lines++;
        ck_assert_int_eq(lines, ref.iterations);
        free(text);
        fprintf(stderr, "python --solve: %s in %d iterations, %g eval requests on the solving "
                        "connection, bit for bit equal to builtin\n",
                cases[c], ref.iterations, calls);
        cJSON_Delete(res);
        free(ref.xyz);
    }
}
END_TEST

/* bin/esg solve --session-file with the Python engine's session writes the
   same grid files as esgd run, byte for byte; its progress lines (plain to
   a file, one live line with --progress live). */
/* tmpdir/log holds `iterations` progress lines of esg solve, each ended by
   a newline (lines) or each started by a carriage return (live). */
static void check_progress(const char *log, int iterations, int live)
{
    char path[512];
    size_t n;
    tmp_path(path, sizeof path, log);
    char *text = slurp(path, &n);
    int iter = 0, cr = 0, nl = 0;
    for (const char *s = text; (s = strstr(s, "iter ")); s++)
        iter++;
    for (size_t k = 0; k < n; k++) {
        cr += text[k] == '\r';
        nl += text[k] == '\n';
    }
    ck_assert_msg(iter == iterations, "%s: %d progress lines for %d iterations:\n%s", log, iter,
                  iterations, text);
    /* live: the iterations share one line, then the final message's line */
    ck_assert_msg(live ? cr == iterations && nl == 2 : cr == 0 && nl == iterations + 1,
                  "%s: %d CR, %d LF for %d iterations (%s)", log, cr, nl, iterations,
                  live ? "live" : "lines");
    ck_assert_msg(strstr(text, "converged in"), "%s", text);
    free(text);
}

START_TEST(cli_with_python_session)
{
    char sfile[512], out[512], run[512];
    const char *extra[] = {"--as", "remote", NULL};
    pid_t eng = start_python("examples/t2-p2.json", extra, "cli.session", "python-cli.log", sfile,
                             sizeof sfile);
    tmp_path(out, sizeof out, "cli");
    tmp_path(run, sizeof run, "run");
    const char *solve[] = {"--server", ep, "solve", "examples/t2-p2.json", "--out", out,
                           "--session-file", sfile, NULL};
    ck_assert_int_eq(exit_code(spawn("esg", solve, "esg.log"), 60), 0);
    /* Not a terminal: one plain progress line per Newton iteration. */
    char rpath[600];
    snprintf(rpath, sizeof rpath, "%s/report.json", out);
    cJSON *report = read_json(rpath);
    int iters = (int)esg_client_num(report, "iterations");
    cJSON_Delete(report);
    ck_assert_int_ge(iters, 1);
    check_progress("esg.log", iters, 0);
    const char *rr[] = {"run", "examples/t2-p2.json", "--out", run, "--quiet", NULL};
    ck_assert_int_eq(exit_code(spawn("esgd", rr, "run.log"), 60), 0);
    const char *const files[] = {"grid.xyz", "grid.vtm", "grid_wing.vts"};
    for (int k = 0; k < 3; k++) {
        char a[600], b[600];
        size_t na, nb;
        snprintf(a, sizeof a, "%s/%s", out, files[k]);
        snprintf(b, sizeof b, "%s/%s", run, files[k]);
        char *ta = slurp(a, &na), *tb = slurp(b, &nb);
        ck_assert_msg(na == nb && memcmp(ta, tb, na) == 0, "%s differs from esgd run's", files[k]);
        free(ta);
        free(tb);
    }
    stop_engine(eng, "python-cli.log");
    /* --progress live (a terminal's default): one line rewritten with CR. */
    tmp_path(out, sizeof out, "cli-live");
    const char *live[] = {"--server", ep, "solve", "examples/t5.json", "--out", out,
                          "--progress", "live", NULL};
    ck_assert_int_eq(exit_code(spawn("esg", live, "esg-live.log"), 60), 0);
    grid_t t5 = solve_builtin("examples/t5.json");
    check_progress("esg-live.log", t5.iterations, 1);
    free(t5.xyz);
    const char *badp[] = {"--server", ep, "solve", "examples/t5.json", "--out", out,
                          "--progress", "sometimes", NULL};
    ck_assert_int_eq(exit_code(spawn("esg", badp, "esg-bad.log"), 30), 2);
}
END_TEST

/* T2 through a Python lattice of nu x nv (streamed, committed, engine
   gone) solved by another connection; also the same lattice from
   bin/esg-engine. Returns the distance to builtin. */
static double lattice_run(const grid_t *ref, int nu, int nv, int compare_c)
{
    char lat[32], sname[64], log[64], sfile[512];
    snprintf(lat, sizeof lat, "%dx%d", nu, nv);
    snprintf(sname, sizeof sname, "lattice-%s.session", lat);
    snprintf(log, sizeof log, "python-lattice-%s.log", lat);
    const char *extra[] = {"--as", "lattice", "--lattice", lat, NULL};
    double t0 = esg_rpc_now();
    pid_t eng = start_python("examples/t2-p1.json", extra, sname, log, sfile, sizeof sfile);
    int rc = exit_code(eng, 60);   /* a lattice engine commits and leaves */
    double t_stream = esg_rpc_now() - t0;
    if (rc != 0)
        dump_log(log);
    ck_assert_msg(rc == 0, "python lattice engine: exit %d", rc);
    esg_client_t *cl = connect_to();
    resume_from_file(cl, sfile);
    grid_t g = solve_in_session(cl, "examples/t2-p1.json");
    esg_client_destroy(&cl);
    double err = max_diff(g.xyz, ref->xyz, 3 * (size_t)g.I * (size_t)g.J);
    fprintf(stderr, "python lattice %s: streamed in %.2f s, T2 in %d iterations, max node "
                    "distance to builtin %.3e\n",
            lat, t_stream, g.iterations, err);
    if (compare_c) {
        char csfile[512];
        tmp_path(csfile, sizeof csfile, "c-lattice.session");
        const char *args[] = {"examples/t2-p1.json", "--server", ep, "--as", "lattice",
                              "--lattice", lat, "--session-file", csfile, "--quiet", NULL};
        ck_assert_int_eq(exit_code(spawn("esg-engine", args, "c-engine.log"), 60), 0);
        esg_client_t *c2 = connect_to();
        resume_from_file(c2, csfile);
        grid_t gc = solve_in_session(c2, "examples/t2-p1.json");
        esg_client_destroy(&c2);
        ck_assert_msg(same_bits(&g, &gc), "python and C lattices give different grids (%g)",
                      max_diff(g.xyz, gc.xyz, 3 * (size_t)g.I * (size_t)g.J));
        fprintf(stderr, "python lattice %s: bit for bit the grid of bin/esg-engine's lattice\n",
                lat);
        free(gc.xyz);
    }
    free(g.xyz);
    return err;
}

START_TEST(lattice_close_to_builtin)
{
    grid_t ref = solve_builtin("examples/t2-p1.json");
    double e1 = lattice_run(&ref, 51, 26, 0);
    double e2 = lattice_run(&ref, 101, 51, 0);
    double e3 = lattice_run(&ref, 201, 101, 1);
    ck_assert_msg(e3 < LATTICE_201_BOUND, "lattice 201x101 is %g from builtin", e3);
    /* Bicubic Hermite: about 16 per halving of h; ask for 4. */
    ck_assert_msg(e2 < e1 / 4 && e3 < e2 / 4, "no O(h^4) convergence: %g %g %g", e1, e2, e3);
    free(ref.xyz);
}
END_TEST

/* What the engine refuses: a surface it has no formula for, a daemon that
   is not there (bounded by --timeout), a bad option. */
START_TEST(engine_refusals)
{
    const char *sphere[] = {"examples/t6.json", "--server", ep, NULL};
    ck_assert_int_eq(exit_code(spawn_python(sphere, "refuse.log"), 30), 1);
    char nowhere[600];
    snprintf(nowhere, sizeof nowhere, "ipc://%s/nobody.sock", tmpdir);
    const char *dead[] = {"examples/t2-p1.json", "--server", nowhere, "--timeout", "1", NULL};
    double t0 = esg_rpc_now();
    ck_assert_int_eq(exit_code(spawn_python(dead, "refuse.log"), 30), 1);
    ck_assert_msg(esg_rpc_now() - t0 < 10, "no daemon: took %.1f s", esg_rpc_now() - t0);
    const char *bad[] = {"examples/t2-p1.json", "--as", "bogus", NULL};
    ck_assert_int_eq(exit_code(spawn_python(bad, "refuse.log"), 30), 2);
    size_t n;
    char path[512];
    tmp_path(path, sizeof path, "refuse.log");
    char *text = slurp(path, &n);
    ck_assert_msg(strstr(text, "builtin 'sphere' has no Python formula"), "%s", text);
    ck_assert_msg(strstr(text, "no message from the daemon"), "%s", text);
    free(text);
}
END_TEST

static Suite *python_suite(void)
{
    Suite *s = suite_create("python");
    TCase *tc = tcase_create("esg_engine.py");
    tcase_add_checked_fixture(tc, setup, teardown);
    tcase_set_timeout(tc, 120);
    tcase_add_test(tc, remote_matches_builtin);
    tcase_add_test(tc, engine_solves_on_its_connection);
    tcase_add_test(tc, cli_with_python_session);
    tcase_add_test(tc, lattice_close_to_builtin);
    tcase_add_test(tc, engine_refusals);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    signal(SIGPIPE, SIG_IGN);
    SRunner *sr = srunner_create(python_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
