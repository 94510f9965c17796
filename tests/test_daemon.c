/* test_daemon.c: the real bin/esgd ($ESG_BIN) on an ipc:// endpoint in a
   temporary directory and on 127.0.0.1 with a port the kernel picks, driven
   through libesgclient and a raw DEALER: hello and version negotiation,
   every protocol error code that a request can provoke, notifications, the
   exact T0 grid, remote (bin/esg-engine) and in-process engines matching the
   builtin solve bit for bit, lattices within the Hermite interpolation
   error, 8 concurrent clients, a dead engine, faulty engines, cancel, warm
   re-solves, export confinement, the CLI, and clean shutdown. Every wait is
   bounded; every child is killed in teardown. */
#include "esg_case.h"
#include "esg_json.h"
#include "esg_quality.h"
#include "lib/esg_client.h"
#include "lib/esg_client_case.h"

#include <cairo.h>
#include <check.h>
#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <pthread.h>
#include <sched.h>
#include <signal.h>
#include <stdatomic.h>
#include <spawn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>
#include <zmq.h>

#include "proc_harness.h"   /* spawn, wait_exit, kill_child, wait_file, tmp_path, rm_rf */

#define EVAL_TIMEOUT 1.5   /* the test daemon's --eval-timeout, seconds */
#define CALL_TIMEOUT 30.0  /* longest silence a test call accepts        */
#define CLIENT_NAME "test_daemon"
#include "client_harness.h"   /* connect_to, call_ok, call_err, parse, open_session */

static char ep_ipc[512], ep_tcp[512];
static pid_t daemon_pid;

/* ---- the daemon fixture ---- */

static void start_daemon(void)
{
    char ready[512], bind_ipc[600], export_dir[512];
    tmp_path(ready, sizeof ready, "ready");
    tmp_path(export_dir, sizeof export_dir, "export");
    mkdir(export_dir, 0755);
    snprintf(bind_ipc, sizeof bind_ipc, "ipc://%s/esgd.sock", tmpdir);
    char eval_timeout[32];
    snprintf(eval_timeout, sizeof eval_timeout, "%g", EVAL_TIMEOUT);
    const char *args[] = {"--bind", bind_ipc, "--bind", "tcp://127.0.0.1:*", "--ready-file",
                          ready, "--threads", "2", "--eval-timeout", eval_timeout,
                          "--export-dir", export_dir, "--heartbeat-ms", "500", "--quiet", NULL};
    daemon_pid = spawn("esgd", args, "esgd.log");
    ck_assert_msg(wait_file(ready, 20) == 0, "esgd did not write its ready file");
    FILE *fp = fopen(ready, "r");
    ck_assert_ptr_nonnull(fp);
    ck_assert(fgets(ep_ipc, sizeof ep_ipc, fp));
    ck_assert(fgets(ep_tcp, sizeof ep_tcp, fp));
    fclose(fp);
    ep_ipc[strcspn(ep_ipc, "\n")] = '\0';
    ep_tcp[strcspn(ep_tcp, "\n")] = '\0';
    ck_assert_str_eq(ep_ipc, bind_ipc);
    ck_assert(strncmp(ep_tcp, "tcp://127.0.0.1:", 16) == 0);
}

/* SIGTERM and a clean exit (status 0) within 10 s. */
static int stop_daemon(void)
{
    if (daemon_pid <= 0)
        return 0;
    kill(daemon_pid, SIGTERM);
    int st = wait_exit(daemon_pid, 10);
    if (st == -1)
        kill_child(daemon_pid);
    daemon_pid = 0;
    return st;
}

static void setup(void)
{
    const char *b = getenv("ESG_BIN");
    snprintf(bin_dir, sizeof bin_dir, "%s", b && b[0] ? b : "./bin");
    snprintf(tmpdir, sizeof tmpdir, "/tmp/esg_test_daemon_XXXXXX");
    ck_assert_ptr_nonnull(mkdtemp(tmpdir));
    nchildren = 0;
    start_daemon();
}

static void teardown(void)
{
    for (int k = 0; k < nchildren; k++)
        if (children[k] && children[k] != daemon_pid)
            kill_child(children[k]);
    int st = stop_daemon();
    char log[512];
    tmp_path(log, sizeof log, "esgd.log");
    int clean = st != -1 && WIFEXITED(st) && WEXITSTATUS(st) == 0;
    if (!clean) {
        FILE *fp = fopen(log, "r");
        char line[512];
        while (fp && fgets(line, sizeof line, fp))
            fprintf(stderr, "esgd.log: %s", line);
        if (fp)
            fclose(fp);
    }
    rm_rf(tmpdir);
    ck_assert_msg(clean, "esgd did not exit cleanly on SIGTERM (status %d)", st);
}

/* ---- clients (more in client_harness.h) ---- */

static void resume_session(esg_client_t *cl, const char *sid, const char *tok)
{
    cJSON *p = cJSON_CreateObject();
    cJSON_AddStringToObject(p, "session", sid);
    cJSON_AddStringToObject(p, "token", tok);
    cJSON_Delete(call_ok(cl, "session.resume", p));
}

/* Fetch the xyz of a solved patch (binary frames, or JSON when !binary). */
static double *get_xyz(esg_client_t *cl, const char *patch, int binary, int *I, int *J)
{
    cJSON *p = cJSON_CreateObject();
    cJSON_AddStringToObject(p, "patch", patch);
    cJSON_AddItemToObject(p, "fields", parse("[\"xyz\"]"));
    cJSON_AddBoolToObject(p, "binary", binary);
    esg_rpc_fault_t f = {0};
    esg_msg_t rep;
    int rc = esg_client_call(cl, "grid.get", p, CALL_TIMEOUT, &rep, &f);
    ck_assert_msg(rc == 0, "grid.get: %s", f.msg);
    *I = (int)esg_client_num(rep.result, "I");
    *J = (int)esg_client_num(rep.result, "J");
    double *xyz = NULL;
    size_t cap = 0, n = 0;
    rc = esg_msg_get_array(&rep, cJSON_GetObjectItemCaseSensitive(rep.result, "xyz"),
                           "result.xyz", 3, (size_t)*I * (size_t)*J, &xyz, &cap, &n, &f);
    ck_assert_msg(rc == 0, "result.xyz: %s", f.msg);
    ck_assert_uint_eq(n, (size_t)*I * (size_t)*J);
    esg_msg_clear(&rep);
    return xyz;
}

/* ---- in-process references ---- */

typedef struct {
    int I, J, iterations;
    double *xyz;   /* owned [3 I J] */
} ref_t;

/* Solve a case file in process, as esgd run does (first patch only kept). */
static ref_t solve_local_root(const cJSON *root)
{
    esg_case_t *c = NULL;
    esg_error_t e = {0};
    ck_assert_msg(esg_case_from_json(root, &c, &e) == ESG_OK, "%s", e.msg);
    for (size_t k = 0; k < c->npatch; k++)
        ck_assert_msg(esg_patch_init_tfi(c->patch[k], &e) == ESG_OK, "%s", e.msg);
    esg_solve_result_t res;
    memset(&res, 0, sizeof res);
    ck_assert_msg(esg_solve(c->patch, c->npatch, c->shared, c->nshared, &c->opt, NULL, NULL,
                            &res, &e) == ESG_OK,
                  "%s", e.msg);
    ref_t r = {c->patch[0]->I, c->patch[0]->J, res.iterations, NULL};
    size_t n = 3 * (size_t)r.I * (size_t)r.J;
    r.xyz = malloc(n * sizeof *r.xyz);
    memcpy(r.xyz, c->patch[0]->xyz, n * sizeof *r.xyz);
    esg_solve_result_free(&res);
    esg_case_destroy(&c);
    return r;
}

static cJSON *read_case(const char *path)
{
    cJSON *root = NULL;
    esg_case_t *c = NULL;
    esg_error_t e = {0};
    ck_assert_msg(esg_case_read(path, &root, &c, &e) == ESG_OK, "%s: %s", path, e.msg);
    esg_case_destroy(&c);
    return root;
}

/* The case at `path` with patch 0's dims replaced. */
static cJSON *case_with_dims(const char *path, int I, int J)
{
    cJSON *root = read_case(path);
    cJSON *p0 = cJSON_GetArrayItem(cJSON_GetObjectItemCaseSensitive(root, "patches"), 0);
    int dims[2] = {I, J};
    cJSON_ReplaceItemInObjectCaseSensitive(p0, "dims", cJSON_CreateIntArray(dims, 2));
    return root;
}

static double max_diff(const double *a, const double *b, size_t n)
{
    double m = 0;
    for (size_t k = 0; k < n; k++)
        m = fmax(m, fabs(a[k] - b[k]));
    return m;
}

/* Send a case to the bound session and solve it; returns the solve result. */
static cJSON *solve_case(esg_client_t *cl, const cJSON *root)
{
    esg_rpc_fault_t f = {0};
    int rc = esg_client_send_case(cl, root, CALL_TIMEOUT, &f);
    ck_assert_msg(rc == 0, "send case: %d %s", rc, f.msg);
    cJSON *p = cJSON_CreateObject();
    const cJSON *solver = cJSON_GetObjectItemCaseSensitive(root, "solver");
    if (solver)
        cJSON_AddItemToObject(p, "solver", cJSON_Duplicate(solver, 1));
    return call_ok(cl, "solve", p);
}

/* ---- a raw DEALER for hand-written messages ---- */

typedef struct {
    void *ctx, *sock;
} raw_t;

static raw_t raw_open(const char *ep)
{
    raw_t r;
    r.ctx = zmq_ctx_new();
    r.sock = zmq_socket(r.ctx, ZMQ_DEALER);
    int linger = 0, tmo = 10000;
    zmq_setsockopt(r.sock, ZMQ_LINGER, &linger, sizeof linger);
    zmq_setsockopt(r.sock, ZMQ_RCVTIMEO, &tmo, sizeof tmo);
    ck_assert_int_eq(zmq_connect(r.sock, ep), 0);
    return r;
}

static void raw_close(raw_t *r)
{
    zmq_close(r->sock);
    zmq_ctx_term(r->ctx);
}

static void raw_send(raw_t *r, const char *text)
{
    ck_assert_int_ge(zmq_send(r->sock, text, strlen(text), 0), 0);
}

/* Receive one reply (10 s at most) and check its code (0: a result) and id
   ("null", a number or a string, as JSON text). Returns the decoded error
   message in msg. */
static void raw_expect(raw_t *r, int code, const char *id_json, char *msg, size_t n)
{
    char buf[65536];
    int len = zmq_recv(r->sock, buf, sizeof buf - 1, 0);
    ck_assert_msg(len >= 0, "no reply (expected code %d)", code);
    int more = 0;
    size_t sz = sizeof more;
    zmq_getsockopt(r->sock, ZMQ_RCVMORE, &more, &sz);
    while (more) {   /* bulk frames of a result */
        char junk[16];
        zmq_recv(r->sock, junk, sizeof junk, 0);
        zmq_getsockopt(r->sock, ZMQ_RCVMORE, &more, &sz);
    }
    buf[len < (int)sizeof buf - 1 ? len : (int)sizeof buf - 1] = '\0';
    esg_frame_t fr = {buf, (size_t)len};
    esg_msg_t m;
    esg_rpc_fault_t f = {0};
    ck_assert_msg(esg_msg_decode(&fr, 1, &m, &f) == 0, "reply does not decode: %s", buf);
    if (code == 0)
        ck_assert_msg(m.kind == ESG_MSG_RESULT, "expected a result: %s", buf);
    else
        ck_assert_msg(m.kind == ESG_MSG_ERROR && m.err_code == code, "expected error %d: %s",
                      code, buf);
    char *idt = cJSON_PrintUnformatted(cJSON_GetObjectItemCaseSensitive(m.root, "id"));
    ck_assert_msg(idt && strcmp(idt, id_json) == 0, "reply id %s, expected %s", idt, id_json);
    free(idt);
    if (msg)
        snprintf(msg, n, "%s", m.kind == ESG_MSG_ERROR ? m.err_message : "");
    esg_msg_clear(&m);
}

static void raw_expect_silence(raw_t *r, int ms)
{
    zmq_pollitem_t it = {r->sock, 0, ZMQ_POLLIN, 0};
    ck_assert_msg(zmq_poll(&it, 1, ms) == 0, "a message arrived where none was due");
}

#define RQ(ID, METHOD, PARAMS) \
    "{\"jsonrpc\":\"2.0\",\"id\":" ID ",\"method\":\"" METHOD "\",\"params\":" PARAMS "}"

/* ================================================================== */

START_TEST(hello_and_versions)
{
    esg_client_t *cl = connect_to(ep_ipc);
    const cJSON *h = esg_client_hello(cl);
    ck_assert_str_eq(esg_client_str(h, "protocol"), ESG_PROTO_NAME);
    ck_assert_ptr_nonnull(esg_client_str(h, "version"));
    const cJSON *lim = cJSON_GetObjectItemCaseSensitive(h, "limits");
    ck_assert(esg_client_num(lim, "max_frames") >= 2);
    ck_assert(esg_client_num(lim, "eval_timeout") == EVAL_TIMEOUT);
    ck_assert(cJSON_IsArray(cJSON_GetObjectItemCaseSensitive(h, "capabilities")));
    /* Any 1.x is accepted; another major is refused; garbage names the field. */
    cJSON_Delete(call_ok(cl, "hello", parse("{\"protocol\":\"esg/1.9\"}")));
    call_err(cl, "hello", parse("{\"protocol\":\"esg/2.0\"}"), ESG_RPC_VERSION, "esg/2.0");
    call_err(cl, "hello", parse("{\"protocol\":\"http/1.1\"}"), ESG_RPC_INVALID_PARAMS,
             "params.protocol");
    call_err(cl, "hello", parse("{}"), ESG_RPC_INVALID_PARAMS, "params.protocol");
    esg_client_destroy(&cl);
    /* Over tcp too. */
    cl = connect_to(ep_tcp);
    cJSON *st = call_ok(cl, "status", NULL);
    ck_assert_str_eq(esg_client_str(st, "server"), "esgd");
    cJSON_Delete(st);
    esg_client_destroy(&cl);
}
END_TEST

START_TEST(protocol_conformance)
{
    raw_t r = raw_open(ep_ipc);
    char msg[1024];
    /* Before hello only hello works. */
    raw_send(&r, RQ("1", "status", "{}"));
    raw_expect(&r, ESG_RPC_HELLO_FIRST, "1", msg, sizeof msg);
    raw_send(&r, "this is not json");
    raw_expect(&r, ESG_RPC_PARSE_ERROR, "null", msg, sizeof msg);
    raw_send(&r, "[]");
    raw_expect(&r, ESG_RPC_INVALID_REQUEST, "null", msg, sizeof msg);
    raw_send(&r, "{\"jsonrpc\":\"2.0\",\"id\":2,\"method\":\"hello\",\"params\":{\"protocol\":"
                 "\"esg/1.0\"}} garbage");
    raw_expect(&r, ESG_RPC_PARSE_ERROR, "null", msg, sizeof msg);
    raw_send(&r, RQ("3", "no.such.method", "{}"));
    raw_expect(&r, ESG_RPC_METHOD_NOT_FOUND, "3", msg, sizeof msg);
    ck_assert(strstr(msg, "no.such.method"));
    raw_send(&r, RQ("\"h\"", "hello", "{\"protocol\":\"esg/1.0\"}"));
    raw_expect(&r, 0, "\"h\"", NULL, 0);
    /* Needs a session. */
    raw_send(&r, RQ("4", "patch.delete", "{\"name\":\"x\"}"));
    raw_expect(&r, ESG_RPC_NO_SESSION, "4", msg, sizeof msg);
    raw_send(&r, RQ("5", "session.open", "{}"));
    raw_expect(&r, 0, "5", NULL, 0);
    /* Wrong params, each naming the field. */
    raw_send(&r, RQ("6", "surface.define", "{\"surface\":{\"name\":\"s\",\"kind\":\"builtin\","
                                           "\"builtin\":\"plane\"},\"extra\":1}"));
    raw_expect(&r, ESG_RPC_INVALID_PARAMS, "6", msg, sizeof msg);
    ck_assert(strstr(msg, "extra"));
    raw_send(&r, RQ("7", "surface.define", "{\"surface\":{\"name\":\"s\",\"kind\":\"builtin\","
                                           "\"builtin\":\"plane\"}}"));
    raw_expect(&r, 0, "7", NULL, 0);
    raw_send(&r, RQ("8", "surface.define", "{\"surface\":{\"name\":\"s\",\"kind\":\"builtin\","
                                           "\"builtin\":\"plane\"}}"));
    raw_expect(&r, ESG_RPC_EXISTS, "8", msg, sizeof msg);
    raw_send(&r, RQ("9", "patch.define",
                    "{\"patch\":{\"name\":\"p\",\"surface\":\"s\",\"dims\":[5,2],\"edges\":{"
                    "\"imin\":{\"u\":0},\"imax\":{\"u\":1},\"jmin\":{\"v\":0},\"jmax\":{\"v\":1}}}}"));
    raw_expect(&r, ESG_RPC_INVALID_PARAMS, "9", msg, sizeof msg);
    ck_assert_msg(strstr(msg, "params.patch.dims[1]"), "%s", msg);
    raw_send(&r, RQ("10", "patch.define",
                    "{\"patch\":{\"name\":\"p\",\"surface\":\"nope\",\"dims\":[5,5],\"edges\":{"
                    "\"imin\":{\"u\":0},\"imax\":{\"u\":1},\"jmin\":{\"v\":0},\"jmax\":{\"v\":1}}}}"));
    raw_expect(&r, ESG_RPC_NOT_FOUND, "10", msg, sizeof msg);
    ck_assert(strstr(msg, "params.patch.surface"));
    raw_send(&r, RQ("11", "solve", "{\"progress\":\"yes\"}"));
    raw_expect(&r, ESG_RPC_INVALID_PARAMS, "11", msg, sizeof msg);
    ck_assert(strstr(msg, "params.progress"));
    /* A bad frame reference. */
    raw_send(&r, RQ("12", "surface.define",
                    "{\"surface\":{\"name\":\"l\",\"kind\":\"lattice\",\"u\":{\"frame\":1,"
                    "\"dtype\":\"f8\",\"shape\":[3]},\"v\":[0,1]}}"));
    raw_expect(&r, ESG_RPC_BAD_FRAME, "12", msg, sizeof msg);
    ck_assert(strstr(msg, "params.surface.u"));
    /* A frame whose length does not match its shape. */
    ck_assert_int_ge(zmq_send(r.sock, RQ("13", "surface.define",
                                         "{\"surface\":{\"name\":\"l\",\"kind\":\"lattice\","
                                         "\"u\":{\"frame\":1,\"dtype\":\"f8\",\"shape\":[3]},"
                                         "\"v\":[0,1]}}"),
                              strlen(RQ("13", "surface.define",
                                        "{\"surface\":{\"name\":\"l\",\"kind\":\"lattice\","
                                        "\"u\":{\"frame\":1,\"dtype\":\"f8\",\"shape\":[3]},"
                                        "\"v\":[0,1]}}")),
                              ZMQ_SNDMORE),
                     0);
    ck_assert_int_ge(zmq_send(r.sock, "0123456789abcdef", 16, 0), 0);
    raw_expect(&r, ESG_RPC_BAD_FRAME, "13", msg, sizeof msg);
    ck_assert(strstr(msg, "bytes"));
    /* Notifications get no reply, not even when they are wrong. */
    raw_send(&r, "{\"jsonrpc\":\"2.0\",\"method\":\"status\"}");
    raw_send(&r, "{\"jsonrpc\":\"2.0\",\"method\":\"no.such.method\"}");
    raw_send(&r, "{\"jsonrpc\":\"2.0\",\"method\":\"patch.define\",\"params\":{}}");
    raw_expect_silence(&r, 300);
    /* Too many frames in one message. */
    for (int k = 0; k < 1100; k++) {
        const char *t = k == 0 ? RQ("14", "status", "{}") : "x";
        zmq_send(r.sock, t, strlen(t), k + 1 < 1100 ? ZMQ_SNDMORE : 0);
    }
    raw_expect(&r, ESG_RPC_LIMIT, "14", msg, sizeof msg);
    ck_assert(strstr(msg, "frames"));
    /* A wrong token is refused. */
    raw_send(&r, RQ("15", "session.resume", "{\"session\":\"s1\",\"token\":\"00\"}"));
    raw_expect(&r, ESG_RPC_NO_SESSION, "15", msg, sizeof msg);
    /* And a valid request still works afterwards. */
    raw_send(&r, RQ("16", "status", "{}"));
    raw_expect(&r, 0, "16", NULL, 0);
    raw_close(&r);
}
END_TEST

START_TEST(t0_exact_and_same_as_run)
{
    esg_client_t *cl = connect_to(ep_ipc);
    char sid[64], tok[64];
    open_session(cl, sid, tok);
    cJSON *root = read_case("examples/t0.json");
    cJSON *res = solve_case(cl, root);
    ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(res, "converged")));
    int I, J;
    double *xyz = get_xyz(cl, "plane", 1, &I, &J);
    /* f = g = 1 on a plane: the uniform grid in physical space (METHOD §8). */
    double worst = 0;
    for (int j = 0; j < J; j++)
        for (int i = 0; i < I; i++) {
            const double *x = xyz + 3 * ((size_t)i + (size_t)I * (size_t)j);
            worst = fmax(worst, fabs(x[0] - (double)i / (I - 1)));
            worst = fmax(worst, fabs(x[1] - (double)j / (J - 1)));
            worst = fmax(worst, fabs(x[2]));
        }
    ck_assert_msg(worst < 1e-12, "T0 grid is %g off the uniform grid", worst);
    /* The same numbers as in process, bit for bit, in as many iterations. */
    ref_t ref = solve_local_root(root);
    ck_assert_int_eq(ref.I, I);
    ck_assert_int_eq((int)esg_client_num(res, "iterations"), ref.iterations);
    ck_assert_int_eq(memcmp(ref.xyz, xyz, 3 * (size_t)I * (size_t)J * sizeof *xyz), 0);
    /* As JSON arrays (17 digits) too. */
    double *xj = get_xyz(cl, "plane", 0, &I, &J);
    ck_assert_int_eq(memcmp(ref.xyz, xj, 3 * (size_t)I * (size_t)J * sizeof *xyz), 0);
    free(xj);
    free(ref.xyz);
    free(xyz);
    cJSON_Delete(res);
    cJSON_Delete(root);
    esg_client_destroy(&cl);
}
END_TEST

/* Start esg-engine for `case_path` with extra args; wait for its session file. */
static pid_t start_engine(const char *case_path, const char *const *extra, const char *sfile,
                          const char *log)
{
    const char *args[32];
    int n = 0;
    args[n++] = case_path;
    args[n++] = "--server";
    args[n++] = ep_ipc;
    args[n++] = "--session-file";
    args[n++] = sfile;
    for (int k = 0; extra[k] && n < 30; k++)
        args[n++] = extra[k];
    args[n] = NULL;
    pid_t pid = spawn("esg-engine", args, log);
    ck_assert_msg(wait_file(sfile, 20) == 0, "esg-engine wrote no session file (%s)", log);
    return pid;
}

static void resume_from_file(esg_client_t *cl, const char *sfile)
{
    FILE *fp = fopen(sfile, "r");
    ck_assert_ptr_nonnull(fp);
    char buf[1024];
    size_t n = fread(buf, 1, sizeof buf - 1, fp);
    fclose(fp);
    buf[n] = '\0';
    cJSON *s = parse(buf);
    resume_session(cl, esg_client_str(s, "session"), esg_client_str(s, "token"));
    cJSON_Delete(s);
}

START_TEST(remote_matches_builtin)
{
    cJSON *root = read_case("examples/t2-p1.json");
    ref_t ref = solve_local_root(root);
    const char *transports[] = {"binary", "json"};
    for (int t = 0; t < 2; t++) {
        char sfile[512], log[32];
        snprintf(log, sizeof log, "engine-%s.log", transports[t]);
        tmp_path(sfile, sizeof sfile, transports[t]);
        const char *extra[] = {"--as", "remote", "--transport", transports[t], NULL};
        pid_t eng = start_engine("examples/t2-p1.json", extra, sfile, log);
        esg_client_t *cl = connect_to(ep_ipc);
        resume_from_file(cl, sfile);
        cJSON *st = call_ok(cl, "status", NULL);
        const cJSON *surf = cJSON_GetObjectItemCaseSensitive(
            cJSON_GetObjectItemCaseSensitive(st, "session"), "surfaces");
        ck_assert_str_eq(esg_client_str(cJSON_GetArrayItem(surf, 0), "kind"), "remote");
        cJSON_Delete(st);
        double t0 = esg_rpc_now();
        cJSON *res = solve_case(cl, root);
        double dt = esg_rpc_now() - t0;
        int iters = (int)esg_client_num(res, "iterations");
        double calls = esg_client_num(res, "engine_calls");
        ck_assert_int_eq(iters, ref.iterations);
        /* One batch per Newton iteration (plus the initial grid and line
           search steps), never one per point. */
        ck_assert_msg(calls >= iters && calls <= 3 * (iters + 1), "%g engine calls", calls);
        int I, J;
        double *xyz = get_xyz(cl, "wing", 1, &I, &J);
        ck_assert_int_eq(memcmp(ref.xyz, xyz, 3 * (size_t)I * (size_t)J * sizeof *xyz), 0);
        fprintf(stderr, "remote (%s): T2 %dx%d in %d iterations, %g engine calls, %.3f s "
                        "end to end, bit for bit equal to builtin\n",
                transports[t], I, J, iters, calls, dt);
        free(xyz);
        cJSON_Delete(res);
        esg_client_destroy(&cl);
        kill(eng, SIGTERM);
        int es = wait_exit(eng, 10);
        ck_assert_msg(es != -1 && WIFEXITED(es) && WEXITSTATUS(es) == 0,
                      "esg-engine did not stop cleanly");
    }
    free(ref.xyz);
    cJSON_Delete(root);
}
END_TEST

/* T2 through a lattice of nu x nv: the largest node distance to builtin. */
static double lattice_error(const cJSON *root, const ref_t *ref, int nu, int nv)
{
    char sfile[512], lat[32], log[64];
    snprintf(lat, sizeof lat, "%dx%d", nu, nv);
    snprintf(log, sizeof log, "engine-%s.log", lat);
    tmp_path(sfile, sizeof sfile, lat);
    const char *extra[] = {"--as", "lattice", "--lattice", lat, NULL};
    pid_t eng = start_engine("examples/t2-p1.json", extra, sfile, log);
    /* A lattice engine commits and leaves. */
    int es = wait_exit(eng, 20);
    ck_assert_msg(es != -1 && WIFEXITED(es) && WEXITSTATUS(es) == 0, "lattice engine failed");
    esg_client_t *cl = connect_to(ep_ipc);
    resume_from_file(cl, sfile);
    cJSON *res = solve_case(cl, root);
    ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(res, "converged")));
    int I, J;
    double *xyz = get_xyz(cl, "wing", 1, &I, &J);
    double err = max_diff(ref->xyz, xyz, 3 * (size_t)I * (size_t)J);
    fprintf(stderr, "lattice %s: T2 %dx%d in %g iterations, max node distance to builtin %.3e\n",
            lat, I, J, esg_client_num(res, "iterations"), err);
    free(xyz);
    cJSON_Delete(res);
    cJSON_Delete(call_ok(cl, "session.close", NULL));
    esg_client_destroy(&cl);
    return err;
}

START_TEST(lattice_close_to_builtin)
{
    cJSON *root = read_case("examples/t2-p1.json");
    ref_t ref = solve_local_root(root);
    double e1 = lattice_error(root, &ref, 51, 26);
    double e2 = lattice_error(root, &ref, 101, 51);
    double e3 = lattice_error(root, &ref, 201, 101);
    ck_assert_msg(e3 < 1e-6, "lattice 201x101 is %g from builtin", e3);
    /* Bicubic Hermite: the error falls by about 16 per halving of h; ask for 4. */
    ck_assert_msg(e2 < e1 / 4 && e3 < e2 / 4, "no convergence: %g %g %g", e1, e2, e3);
    free(ref.xyz);
    cJSON_Delete(root);
}
END_TEST

/* ---- concurrency ---- */

#define NCLIENTS 8

typedef struct {
    cJSON *root;          /* the case */
    ref_t ref;            /* in-process answer */
    int progress, foreign;  /* progress seen; progress naming another job */
    char job[32];
    int ok;
    char err[1024];
} worker_t;

static void count_progress(void *ctx, const esg_msg_t *m)
{
    worker_t *w = ctx;
    if (strcmp(m->method, "progress") != 0)
        return;
    const char *job = esg_client_str(m->params, "job");
    if (!w->job[0] && job)
        snprintf(w->job, sizeof w->job, "%s", job);
    if (!job || strcmp(job, w->job) != 0)
        w->foreign++;
    w->progress++;
}

static void *client_thread(void *arg)
{
    worker_t *w = arg;
    esg_rpc_fault_t f = {0};
    esg_msg_t rep;
    esg_client_t *cl = esg_client_connect(ep_tcp, "concurrent", 10, &f);
    if (!cl) {
        snprintf(w->err, sizeof w->err, "connect: %s", f.msg);
        return NULL;
    }
    esg_client_on_notify(cl, count_progress, w);
    if (esg_client_call(cl, "session.open", NULL, CALL_TIMEOUT, &rep, &f) ||
        (esg_msg_clear(&rep), esg_client_send_case(cl, w->root, CALL_TIMEOUT, &f))) {
        snprintf(w->err, sizeof w->err, "setup: %s", f.msg);
        goto done;
    }
    cJSON *p = cJSON_CreateObject();
    cJSON_AddItemToObject(p, "solver",
                          cJSON_Duplicate(cJSON_GetObjectItemCaseSensitive(w->root, "solver"), 1));
    if (esg_client_call(cl, "solve", p, CALL_TIMEOUT, &rep, &f)) {
        snprintf(w->err, sizeof w->err, "solve: %s", f.msg);
        goto done;
    }
    const char *job = esg_client_str(rep.result, "job");
    int iters = (int)esg_client_num(rep.result, "iterations");
    if (!job || (w->job[0] && strcmp(job, w->job) != 0) || iters != w->ref.iterations ||
        w->progress != iters) {
        snprintf(w->err, sizeof w->err, "job %s iterations %d (want %d) progress %d foreign %d",
                 job ? job : "?", iters, w->ref.iterations, w->progress, w->foreign);
        esg_msg_clear(&rep);
        goto done;
    }
    esg_msg_clear(&rep);
    const cJSON *p0 = cJSON_GetArrayItem(cJSON_GetObjectItemCaseSensitive(w->root, "patches"), 0);
    cJSON *gp = cJSON_CreateObject();
    cJSON_AddStringToObject(gp, "patch", esg_client_str(p0, "name"));
    if (esg_client_call(cl, "grid.get", gp, CALL_TIMEOUT, &rep, &f)) {
        snprintf(w->err, sizeof w->err, "grid.get: %s", f.msg);
        goto done;
    }
    size_t n = (size_t)w->ref.I * (size_t)w->ref.J, cap = 0, got = 0;
    double *xyz = NULL;
    if (esg_msg_get_array(&rep, cJSON_GetObjectItemCaseSensitive(rep.result, "xyz"), "xyz", 3, n,
                          &xyz, &cap, &got, &f) ||
        got != n || memcmp(xyz, w->ref.xyz, 3 * n * sizeof *xyz) != 0)
        snprintf(w->err, sizeof w->err, "grid differs from the in-process solve");
    else
        w->ok = w->foreign == 0;
    free(xyz);
    esg_msg_clear(&rep);
done:
    esg_client_destroy(&cl);
    return NULL;
}

START_TEST(eight_concurrent_clients)
{
    static const char *const cases[] = {"examples/t0.json", "examples/t2-p1.json",
                                        "examples/t2-p2.json", "examples/t5-manual.json"};
    worker_t w[NCLIENTS];
    memset(w, 0, sizeof w);
    for (int k = 0; k < NCLIENTS; k++) {
        /* Eight different problems: four cases at two sizes each. */
        int I = 17 + 4 * (k / 4) + 2 * (k % 4), J = 13 + 2 * (k / 4);
        if (k % 4 == 3)   /* t5's control boxes reach node 27; in process, the
                             core converges at 27 and 33 but not at 28..31 */
            I = J = 27 + 6 * (k / 4);
        w[k].root = case_with_dims(cases[k % 4], I, J);
        w[k].ref = solve_local_root(w[k].root);
    }
    pthread_t th[NCLIENTS];
    for (int k = 0; k < NCLIENTS; k++)
        ck_assert_int_eq(pthread_create(&th[k], NULL, client_thread, &w[k]), 0);
    for (int k = 0; k < NCLIENTS; k++)
        pthread_join(th[k], NULL);
    for (int k = 0; k < NCLIENTS; k++) {
        ck_assert_msg(w[k].ok, "client %d (%s): %s", k, cases[k % 4], w[k].err);
        free(w[k].ref.xyz);
        cJSON_Delete(w[k].root);
    }
}
END_TEST

/* ---- dead engine ---- */

typedef struct {
    pid_t engine;
    int stopped;
    double t_stop;
    double other_latency;   /* a status call of another client meanwhile */
    int other_ok;
} dead_t;

static void stop_engine_on_progress(void *ctx, const esg_msg_t *m)
{
    dead_t *d = ctx;
    if (d->stopped || strcmp(m->method, "progress") != 0)
        return;
    kill(d->engine, SIGSTOP);
    d->stopped = 1;
    d->t_stop = esg_rpc_now();
    /* While the solve waits for the frozen engine, others are served. */
    esg_rpc_fault_t f = {0};
    esg_client_t *other = esg_client_connect(ep_tcp, "other", 5, &f);
    if (!other)
        return;
    esg_msg_t rep;
    double t0 = esg_rpc_now();
    d->other_ok = esg_client_call(other, "status", NULL, 5, &rep, &f) == 0;
    d->other_latency = esg_rpc_now() - t0;
    if (d->other_ok)
        esg_msg_clear(&rep);
    esg_client_destroy(&other);
}

START_TEST(dead_engine)
{
    cJSON *root = case_with_dims("examples/t2-p1.json", 65, 33);
    ref_t ref = solve_local_root(root);
    char sfile[512];
    tmp_path(sfile, sizeof sfile, "dead");
    const char *extra[] = {"--as", "remote", NULL};
    dead_t d = {0};
    d.engine = start_engine("examples/t2-p1.json", extra, sfile, "engine-dead.log");
    esg_client_t *cl = connect_to(ep_ipc);
    resume_from_file(cl, sfile);
    esg_client_on_notify(cl, stop_engine_on_progress, &d);
    esg_rpc_fault_t f = {0};
    ck_assert_int_eq(esg_client_send_case(cl, root, CALL_TIMEOUT, &f), 0);
    esg_msg_t rep;
    int rc = esg_client_call(cl, "solve", NULL, CALL_TIMEOUT, &rep, &f);
    double waited = esg_rpc_now() - d.t_stop;
    ck_assert_msg(d.stopped, "no progress notification came");
    ck_assert_msg(rc == ESG_RPC_ENGINE, "solve with a frozen engine: %d %s", rc, f.msg);
    ck_assert_msg(strstr(f.msg, "did not answer"), "%s", f.msg);
    ck_assert_msg(waited < EVAL_TIMEOUT + 3.0, "the failure took %.2f s", waited);
    ck_assert_msg(d.other_ok && d.other_latency < 1.0, "another client waited %.2f s",
                  d.other_latency);
    fprintf(stderr, "dead engine: solve failed %.2f s after SIGSTOP (eval timeout %g s); "
                    "another client's status took %.4f s meanwhile\n",
            waited, EVAL_TIMEOUT, d.other_latency);
    esg_client_on_notify(cl, NULL, NULL);
    kill_child(d.engine);
    /* An engine that comes back re-registers the surface; solve again. */
    cJSON *st = call_ok(cl, "status", NULL);
    const cJSON *s = cJSON_GetObjectItemCaseSensitive(st, "session");
    char sid[64], tok[64];
    snprintf(sid, sizeof sid, "%s", esg_client_str(s, "id"));
    cJSON_Delete(st);
    FILE *fp = fopen(sfile, "r");
    char buf[512] = "";
    ck_assert(fp && fread(buf, 1, sizeof buf - 1, fp) > 0);
    fclose(fp);
    cJSON *sj = parse(buf);
    snprintf(tok, sizeof tok, "%s", esg_client_str(sj, "token"));
    cJSON_Delete(sj);
    char sfile2[512];
    tmp_path(sfile2, sizeof sfile2, "back");
    const char *extra2[] = {"--as", "remote", "--session", sid, "--token", tok, NULL};
    pid_t back = start_engine("examples/t2-p1.json", extra2, sfile2, "engine-back.log");
    cJSON *res = call_ok(cl, "solve", NULL);
    ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(res, "converged")));
    int I, J;
    double *xyz = get_xyz(cl, "wing", 1, &I, &J);
    ck_assert_int_eq(memcmp(xyz, ref.xyz, 3 * (size_t)I * (size_t)J * sizeof *xyz), 0);
    free(xyz);
    cJSON_Delete(res);
    kill_child(back);
    free(ref.xyz);
    cJSON_Delete(root);
    esg_client_destroy(&cl);
}
END_TEST

/* ---- engines inside the test: faults, cancel ---- */

typedef enum { E_OK, E_NAN, E_SHORT, E_ERROR, E_CANCEL } emode;

typedef struct {
    emode mode;
    esg_surface_t *surf;      /* the builtin evaluated for the daemon */
    int calls;
    esg_client_t *canceller;  /* E_CANCEL: cancels through this client */
    int cancel_sent;
    double *buf;
    size_t cap;
} test_engine_t;

static int test_eval(void *ctx, const esg_msg_t *req, esg_out_t *out, cJSON **result,
                     esg_rpc_fault_t *f)
{
    test_engine_t *e = ctx;
    e->calls++;
    double *uv = NULL;
    size_t cap = 0, n = 0;
    if (esg_msg_get_array(req, cJSON_GetObjectItemCaseSensitive(req->params, "uv"), "params.uv", 2,
                          (size_t)1 << 24, &uv, &cap, &n, f)) {
        free(uv);
        return f->code;
    }
    if (e->mode == E_ERROR) {
        free(uv);
        return esg_rpc_fault(f, ESG_RPC_INVALID_PARAMS, "the CAD kernel refuses");
    }
    double *o = calloc(n * 18 + 1, sizeof *o);
    esg_error_t err = {0};
    esg_surface_eval(e->surf, n, uv, o, &err);
    free(uv);
    if (e->mode == E_NAN)
        o[7] = NAN;
    if (e->mode == E_CANCEL && e->calls == 3 && !e->cancel_sent) {
        cJSON *r = call_ok(e->canceller, "cancel", NULL);
        e->cancel_sent = cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(r, "cancelled"));
        cJSON_Delete(r);
    }
    size_t nout = e->mode == E_SHORT ? n - 1 : n;
    cJSON *r = cJSON_CreateObject();
    /* Frames: the only way a NaN can travel (JSON has no NaN). */
    cJSON_AddItemToObject(r, "out", esg_out_array(out, o, nout, 18, 1));
    free(o);
    *result = r;
    return 0;
}

#define REMOTE_DEF \
    "{\"surface\":{\"name\":\"wing\",\"kind\":\"remote\",\"domain\":[%.17g,%.17g,%.17g,%.17g]}}"

/* A session served by an in-test engine (te) for t2-p1's wing: the client
   cl answers the daemon's evals; def is the remote surface.define text. */
typedef struct {
    esg_case_t *c;           /* t2-p1, for its builtin wing            */
    test_engine_t te;
    esg_client_t *cl;
    char sid[64], tok[64];
    char def[512];
    double dom[4];
} remote_fix_t;

static void remote_fix_open(remote_fix_t *x)
{
    cJSON *r2 = NULL;
    esg_error_t e = {0};
    memset(x, 0, sizeof *x);
    ck_assert(esg_case_read("examples/t2-p1.json", &r2, &x->c, &e) == ESG_OK);
    cJSON_Delete(r2);
    x->te.surf = x->c->surf[0];
    x->cl = connect_to(ep_ipc);
    esg_client_on_request(x->cl, test_eval, &x->te);
    open_session(x->cl, x->sid, x->tok);
    esg_surface_domain(x->te.surf, x->dom);
    snprintf(x->def, sizeof x->def, REMOTE_DEF, x->dom[0], x->dom[1], x->dom[2], x->dom[3]);
}

static void remote_fix_close(remote_fix_t *x)
{
    esg_client_destroy(&x->cl);
    esg_case_destroy(&x->c);
}

START_TEST(faulty_engines_and_cancel)
{
    cJSON *root = read_case("examples/t2-p1.json");
    ref_t ref = solve_local_root(root);
    remote_fix_t x;
    remote_fix_open(&x);
    test_engine_t *tep = &x.te;
    esg_client_t *cl = x.cl;
    const char *sid = x.sid, *tok = x.tok, *def = x.def;
    cJSON_Delete(call_ok(cl, "surface.define", parse(def)));
    esg_rpc_fault_t f = {0};
    ck_assert_int_eq(esg_client_send_case(cl, root, CALL_TIMEOUT, &f), 0);
    struct {
        emode mode;
        const char *needle;
    } faults[] = {{E_NAN, "not finite"}, {E_SHORT, "points"}, {E_ERROR, "CAD kernel refuses"}};
    for (size_t k = 0; k < 3; k++) {
        tep->mode = faults[k].mode;
        call_err(cl, "solve", NULL, ESG_RPC_ENGINE, faults[k].needle);
    }
    /* Cancel from a second connection of the same session, mid-solve. */
    esg_client_t *other = connect_to(ep_tcp);
    resume_session(other, sid, tok);
    tep->mode = E_CANCEL;
    tep->calls = 0;
    tep->canceller = other;
    call_err(cl, "solve", NULL, ESG_RPC_CANCELLED, NULL);
    ck_assert(tep->cancel_sent);
    cJSON *st = call_ok(cl, "status", NULL);
    ck_assert(cJSON_IsNull(cJSON_GetObjectItemCaseSensitive(
        cJSON_GetObjectItemCaseSensitive(st, "session"), "job")));
    cJSON_Delete(st);
    /* A good engine again: the same grid as builtin, bit for bit. */
    tep->mode = E_OK;
    cJSON *res = call_ok(cl, "solve", NULL);
    ck_assert_int_eq((int)esg_client_num(res, "iterations"), ref.iterations);
    int I, J;
    double *xyz = get_xyz(cl, "wing", 1, &I, &J);
    ck_assert_int_eq(memcmp(xyz, ref.xyz, 3 * (size_t)I * (size_t)J * sizeof *xyz), 0);
    free(xyz);
    cJSON_Delete(res);
    esg_client_destroy(&other);
    remote_fix_close(&x);
    free(ref.xyz);
    cJSON_Delete(root);
}
END_TEST

/* Patch "wing" of t2-p1 with its control box f changed to `f`. */
static cJSON *control_update(double fval)
{
    char text[256];
    snprintf(text, sizeof text,
             "{\"name\":\"wing\",\"patch\":{\"control\":{\"boxes\":[{\"i\":[1,11],\"j\":[1,17],"
             "\"f\":%.17g,\"g\":1.0}]}}}", fval);
    return parse(text);
}

static cJSON *patch_status(esg_client_t *cl, const char *name)
{
    cJSON *st = call_ok(cl, "status", NULL);
    const cJSON *ps = cJSON_GetObjectItemCaseSensitive(
        cJSON_GetObjectItemCaseSensitive(st, "session"), "patches");
    cJSON *out = NULL;
    for (const cJSON *x = ps ? ps->child : NULL; x && !out; x = x->next)
        if (strcmp(esg_client_str(x, "name"), name) == 0)
            out = cJSON_Duplicate(x, 1);
    cJSON_Delete(st);
    ck_assert_ptr_nonnull(out);
    return out;
}

START_TEST(cancel_keeps_last_grid)
{
    /* A design loop: solve, update the control, re-solve warm and cancel it
       (the request went stale). The last converged grid stays fetchable, and
       the next solve starts from the same warm start as if nothing had been
       cancelled: the grid equals an uncancelled session's bit for bit. */
    cJSON *root = read_case("examples/t2-p1.json");
    remote_fix_t x;
    remote_fix_open(&x);
    test_engine_t *tep = &x.te;
    esg_client_t *cl = x.cl, *other = connect_to(ep_tcp);
    resume_session(other, x.sid, x.tok);
    cJSON_Delete(call_ok(cl, "surface.define", parse(x.def)));
    esg_rpc_fault_t f = {0};
    ck_assert_int_eq(esg_client_send_case(cl, root, CALL_TIMEOUT, &f), 0);
    cJSON_Delete(call_ok(cl, "solve", NULL));
    int I, J;
    double *good = get_xyz(cl, "wing", 1, &I, &J);
    size_t bytes = 3 * (size_t)I * (size_t)J * sizeof *good;

    /* The reference: the same update solved without a cancel (builtin). */
    esg_client_t *ref = connect_to(ep_ipc);
    char rs[64], rt[64];
    open_session(ref, rs, rt);
    cJSON_Delete(solve_case(ref, root));
    double *again = get_xyz(ref, "wing", 1, &I, &J);
    ck_assert_int_eq(memcmp(again, good, bytes), 0);
    free(again);
    cJSON_Delete(call_ok(ref, "patch.update", control_update(2.02)));
    cJSON_Delete(call_ok(ref, "solve", NULL));
    double *want = get_xyz(ref, "wing", 1, &I, &J);

    cJSON_Delete(call_ok(cl, "patch.update", control_update(2.02)));
    tep->mode = E_CANCEL;
    tep->calls = 0;
    tep->canceller = other;
    call_err(cl, "solve", NULL, ESG_RPC_CANCELLED, NULL);
    ck_assert(tep->cancel_sent);
    /* grid.get still answers, with the last converged grid. */
    cJSON *p = parse("{\"patch\":\"wing\",\"fields\":[\"xyz\"],\"binary\":false}");
    cJSON *g = call_ok(cl, "grid.get", p);
    ck_assert(cJSON_IsFalse(cJSON_GetObjectItemCaseSensitive(g, "current")));
    cJSON_Delete(g);
    double *kept = get_xyz(cl, "wing", 1, &I, &J);
    ck_assert_msg(memcmp(kept, good, bytes) == 0, "grid.get after a cancel: not the last grid");
    free(kept);
    cJSON *ps = patch_status(cl, "wing");
    ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(ps, "warm")));
    ck_assert(cJSON_IsFalse(cJSON_GetObjectItemCaseSensitive(ps, "solved")));
    cJSON_Delete(ps);
    tep->mode = E_OK;
    cJSON *res = call_ok(cl, "solve", NULL);
    ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(res, "warm")));
    cJSON_Delete(res);
    double *got = get_xyz(cl, "wing", 1, &I, &J);
    ck_assert_msg(memcmp(got, want, bytes) == 0,
                  "the solve after a cancel did not start from the warm start");
    g = call_ok(cl, "grid.get", parse("{\"patch\":\"wing\",\"fields\":[\"uv\"]}"));
    ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(g, "current")));
    cJSON_Delete(g);

    /* keep_iterate: the cancelled iterate is the next start; the converged
       grid it replaced is still what grid.get serves. */
    cJSON_Delete(call_ok(cl, "patch.update", control_update(2.04)));
    tep->mode = E_CANCEL;
    tep->calls = 0;
    tep->cancel_sent = 0;
    call_err(cl, "solve", parse("{\"keep_iterate\":true}"), ESG_RPC_CANCELLED, NULL);
    ck_assert(tep->cancel_sent);
    kept = get_xyz(cl, "wing", 1, &I, &J);
    ck_assert_int_eq(memcmp(kept, got, bytes), 0);
    free(kept);
    tep->mode = E_OK;
    res = call_ok(cl, "solve", NULL);
    ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(res, "converged")));
    ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(res, "warm")));
    cJSON_Delete(res);
    call_err(cl, "solve", parse("{\"keep_iterate\":1}"), ESG_RPC_INVALID_PARAMS, "keep_iterate");

    free(got);
    free(want);
    free(good);
    esg_client_destroy(&ref);
    esg_client_destroy(&other);
    remote_fix_close(&x);
    cJSON_Delete(root);
}
END_TEST

typedef struct {
    int n;
    double level[256], levels[256], iteration[256], total[256], fraction[256];
    int has_frozen;
} prog_t;

static void on_progress(void *ctx, const esg_msg_t *m)
{
    prog_t *p = ctx;
    if (!m->method || strcmp(m->method, "progress") || p->n >= 256)
        return;
    p->level[p->n] = esg_client_num(m->params, "level");
    p->levels[p->n] = esg_client_num(m->params, "levels");
    p->iteration[p->n] = esg_client_num(m->params, "iteration");
    p->total[p->n] = esg_client_num(m->params, "iterations_total");
    p->fraction[p->n] = esg_client_num(m->params, "fraction");
    p->has_frozen |= cJSON_GetObjectItemCaseSensitive(m->params, "frozen") != NULL;
    p->n++;
}

START_TEST(progress_under_sequencing)
{
    /* T2 at 129x65 goes coarse to fine: every record names its level out of
       the level count, the iteration within the level and in all, and a
       fraction that never goes down and ends at 1. No automatic control:
       no `frozen`. */
    esg_client_t *cl = connect_to(ep_ipc);
    char sid[64], tok[64];
    open_session(cl, sid, tok);
    prog_t pr = {0};
    esg_client_on_notify(cl, on_progress, &pr);
    cJSON *root = case_with_dims("examples/t2-p1.json", 129, 65);
    cJSON *res = solve_case(cl, root);
    const cJSON *sv = cJSON_GetObjectItemCaseSensitive(res, "solver");
    int levels = (int)esg_client_num(sv, "levels");
    int iterations = (int)esg_client_num(res, "iterations");
    int coarse = (int)esg_client_num(sv, "coarse_iterations");
    ck_assert_int_ge(levels, 2);
    ck_assert_int_eq(pr.n, iterations + coarse);
    for (int k = 0; k < pr.n; k++) {
        ck_assert_int_eq((int)pr.levels[k], levels);
        ck_assert(pr.level[k] >= 1 && pr.level[k] <= levels);
        ck_assert_int_eq((int)pr.total[k], k + 1);
        ck_assert(pr.fraction[k] >= 0 && pr.fraction[k] <= 1);
        if (k) {
            ck_assert(pr.level[k] >= pr.level[k - 1]);
            ck_assert(pr.fraction[k] >= pr.fraction[k - 1]);
            ck_assert(pr.iteration[k] ==
                      (pr.level[k] == pr.level[k - 1] ? pr.iteration[k - 1] + 1 : 1));
        }
    }
    ck_assert_int_eq((int)pr.level[0], 1);
    ck_assert_int_eq((int)pr.level[pr.n - 1], levels);
    ck_assert_int_eq((int)pr.iteration[pr.n - 1], iterations);
    ck_assert_double_eq(pr.fraction[pr.n - 1], 1.0);
    ck_assert(pr.fraction[0] < 0.5);
    ck_assert(!pr.has_frozen);
    cJSON_Delete(res);
    cJSON_Delete(root);
    /* With automatic control (t3-p1), `frozen` is there. */
    pr = (prog_t){0};
    cJSON_Delete(call_ok(cl, "session.close", NULL));
    open_session(cl, sid, tok);
    root = read_case("examples/t3-p1.json");
    res = solve_case(cl, root);
    ck_assert(pr.n > 0 && pr.has_frozen);
    cJSON_Delete(res);
    cJSON_Delete(root);
    esg_client_destroy(&cl);
}
END_TEST

START_TEST(remote_dims_change_goes_warm)
{
    /* A dims change keeps the warm start on a remote surface, as on builtin
       and lattice ones: the interpolation is in (u, v), the worker evaluates. */
    cJSON *root = read_case("examples/t2-p1.json");
    remote_fix_t x;
    remote_fix_open(&x);
    esg_client_t *cl = x.cl;
    const char *def = x.def;
    esg_error_t e = {0};
    cJSON *d = call_ok(cl, "surface.define", parse(def));
    ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(d, "ready")));
    cJSON_Delete(d);
    /* Defining it again re-binds it; the reply is the documented one. */
    d = call_ok(cl, "surface.define", parse(def));
    ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(d, "rebound")));
    ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(d, "ready")));
    ck_assert_str_eq(esg_client_str(d, "kind"), "remote");
    double back[4];
    ck_assert_int_eq(esg_json_get_doubles(cJSON_GetObjectItemCaseSensitive(d, "domain"), "domain",
                                          back, 4, &e), ESG_OK);
    ck_assert_int_eq(memcmp(back, x.dom, sizeof x.dom), 0);
    cJSON_Delete(d);
    esg_rpc_fault_t f = {0};
    ck_assert_int_eq(esg_client_send_case(cl, root, CALL_TIMEOUT, &f), 0);
    cJSON_Delete(call_ok(cl, "solve", NULL));
    cJSON *u = call_ok(cl, "patch.update", parse("{\"name\":\"wing\",\"patch\":{\"dims\":[41,21]}}"));
    ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(u, "warm")));
    cJSON_Delete(u);
    cJSON *res = call_ok(cl, "solve", NULL);
    ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(res, "warm")));
    ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(res, "converged")));
    cJSON_Delete(res);
    remote_fix_close(&x);
    cJSON_Delete(root);
}
END_TEST

/* ---- isolation, warm starts, export ---- */

START_TEST(bad_requests_do_not_hurt_others)
{
    esg_client_t *a = connect_to(ep_ipc);
    char sid[64], tok[64];
    open_session(a, sid, tok);
    cJSON *root = read_case("examples/t2-p2.json");
    cJSON_Delete(solve_case(a, root));
    int I, J;
    double *before = get_xyz(a, "wing", 1, &I, &J);
    /* Another connection throws garbage, wrong tokens and bad objects. */
    raw_t r = raw_open(ep_tcp);
    raw_send(&r, "{{{{");
    raw_expect(&r, ESG_RPC_PARSE_ERROR, "null", NULL, 0);
    raw_send(&r, RQ("1", "hello", "{\"protocol\":\"esg/1.0\"}"));
    raw_expect(&r, 0, "1", NULL, 0);
    char q[512];
    snprintf(q, sizeof q, RQ("2", "session.resume", "{\"session\":\"%s\",\"token\":\"%s\"}"), sid,
             "0123456789abcdef0123456789abcdef");
    raw_send(&r, q);
    raw_expect(&r, ESG_RPC_NO_SESSION, "2", NULL, 0);
    raw_send(&r, RQ("3", "patch.delete", "{\"name\":\"wing\"}"));
    raw_expect(&r, ESG_RPC_NO_SESSION, "3", NULL, 0);
    raw_send(&r, RQ("4", "session.open", "{}"));
    raw_expect(&r, 0, "4", NULL, 0);
    raw_send(&r, RQ("5", "patch.delete", "{\"name\":\"wing\"}"));
    raw_expect(&r, ESG_RPC_NOT_FOUND, "5", NULL, 0);
    raw_send(&r, RQ("6", "solve", "{}"));
    raw_expect(&r, ESG_RPC_INVALID_PARAMS, "6", NULL, 0);
    raw_send(&r, RQ("7", "surface.define", "{\"surface\":{\"name\":\"../x\",\"kind\":\"builtin\"}}"));
    raw_expect(&r, ESG_RPC_INVALID_PARAMS, "7", NULL, 0);
    raw_send(&r, RQ("8", "surface.define", "{\"surface\":{\"name\":\"s\",\"kind\":\"builtin\","
                                           "\"builtin\":\"sphere\",\"params\":{\"R\":-1}}}"));
    raw_expect(&r, ESG_RPC_INVALID_PARAMS, "8", NULL, 0);
    raw_close(&r);
    /* A's state is untouched and it can solve again. */
    double *after = get_xyz(a, "wing", 1, &I, &J);
    ck_assert_int_eq(memcmp(before, after, 3 * (size_t)I * (size_t)J * sizeof *after), 0);
    cJSON *res = call_ok(a, "solve", NULL);
    ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(res, "converged")));
    cJSON_Delete(res);
    free(before);
    free(after);
    cJSON_Delete(root);
    esg_client_destroy(&a);
}
END_TEST

START_TEST(warm_resolve)
{
    esg_client_t *cl = connect_to(ep_ipc);
    char sid[64], tok[64];
    open_session(cl, sid, tok);
    cJSON *root = read_case("examples/t5-manual.json");
    cJSON *cold = solve_case(cl, root);
    int cold_it = (int)esg_client_num(cold, "iterations");
    ck_assert(!cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(cold, "warm")));
    cJSON_Delete(cold);
    /* A 1% change of a control parameter: warm start from the last grid. */
    cJSON *up = parse("{\"name\":\"saddle\",\"patch\":{\"control\":{\"boxes\":["
                      "{\"i\":[10,18],\"j\":[10,18],\"f\":1.717,\"g\":1.717},"
                      "{\"i\":[1,27],\"j\":[21,27],\"g\":0.6}]}}}");
    cJSON *ur = call_ok(cl, "patch.update", up);
    ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(ur, "warm")));
    cJSON_Delete(ur);
    cJSON *warm = call_ok(cl, "solve", NULL);
    int warm_it = (int)esg_client_num(warm, "iterations");
    ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(warm, "warm")));
    ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(warm, "converged")));
    ck_assert_msg(warm_it < cold_it && warm_it <= 4, "warm %d vs cold %d iterations", warm_it,
                  cold_it);
    fprintf(stderr, "warm re-solve after a 1%% control change: %d iterations (cold: %d)\n",
            warm_it, cold_it);
    cJSON_Delete(warm);
    /* Above the sequencing threshold the cold solve goes coarse to fine; the
       warm one starts from the fine grid and stays there. */
    cJSON_Delete(root);
    open_session(cl, sid, tok);
    root = case_with_dims("examples/t2-p1.json", 129, 65);
    cold = solve_case(cl, root);
    ck_assert_int_gt((int)esg_client_num(cJSON_GetObjectItemCaseSensitive(cold, "solver"), "levels"), 1);
    cJSON_Delete(cold);
    ur = call_ok(cl, "patch.update",
                 parse("{\"name\":\"wing\",\"patch\":{\"control\":{\"boxes\":["
                       "{\"i\":[40,90],\"j\":[20,45],\"f\":1.01,\"g\":1.01}]}}}"));
    ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(ur, "warm")));
    cJSON_Delete(ur);
    warm = call_ok(cl, "solve", NULL);
    ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(warm, "converged")));
    ck_assert_int_eq((int)esg_client_num(cJSON_GetObjectItemCaseSensitive(warm, "solver"), "levels"), 1);
    warm_it = (int)esg_client_num(warm, "iterations");
    fprintf(stderr, "warm re-solve of T2 129x65 after a 1%% control change: %d iterations, "
            "1 level\n", warm_it);
    ck_assert_int_le(warm_it, 4);
    cJSON_Delete(warm);
    /* A dims change interpolates the old grid (on T2: from the warm start
       of T5 at 33x33 the core's Newton does not converge, nor cold at
       28..31; reported to the core). */
    cJSON_Delete(root);
    open_session(cl, sid, tok);
    root = read_case("examples/t2-p1.json");
    cJSON_Delete(solve_case(cl, root));
    ur = call_ok(cl, "patch.update", parse("{\"name\":\"wing\",\"patch\":{\"dims\":[65,33]}}"));
    ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(ur, "warm")));
    cJSON_Delete(ur);
    warm = call_ok(cl, "solve", NULL);
    ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(warm, "converged")));
    ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(warm, "warm")));
    /* The same grid as a cold solve at the new dims, to the tolerance. */
    int I, J;
    double *xyz = get_xyz(cl, "wing", 1, &I, &J);
    cJSON *big = case_with_dims("examples/t2-p1.json", 65, 33);
    ref_t ref = solve_local_root(big);
    double d = max_diff(xyz, ref.xyz, 3 * (size_t)I * (size_t)J);
    ck_assert_msg(d < 1e-8, "warm and cold grids differ by %g", d);
    free(xyz);
    free(ref.xyz);
    cJSON_Delete(big);
    cJSON_Delete(warm);
    cJSON_Delete(root);
    esg_client_destroy(&cl);
}
END_TEST

START_TEST(export_confined)
{
    esg_client_t *cl = connect_to(ep_ipc);
    char sid[64], tok[64];
    open_session(cl, sid, tok);
    cJSON *root = read_case("examples/t0.json");
    cJSON_Delete(solve_case(cl, root));
    cJSON_Delete(call_ok(cl, "export", parse("{\"format\":\"plot3d\",\"path\":\"t0.xyz\"}")));
    cJSON_Delete(call_ok(cl, "export", parse("{\"format\":\"vtk\",\"path\":\"t0\"}")));
    char p[600];
    snprintf(p, sizeof p, "%s/export/t0.xyz", tmpdir);
    ck_assert_int_eq(access(p, R_OK), 0);
    snprintf(p, sizeof p, "%s/export/t0.vtm", tmpdir);
    ck_assert_int_eq(access(p, R_OK), 0);
    call_err(cl, "export", parse("{\"format\":\"plot3d\",\"path\":\"../evil.xyz\"}"), ESG_RPC_PATH,
             "params.path");
    call_err(cl, "export", parse("{\"format\":\"plot3d\",\"path\":\"/tmp/evil.xyz\"}"),
             ESG_RPC_PATH, "params.path");
    call_err(cl, "export", parse("{\"format\":\"plot3d\",\"path\":\"nodir/x.xyz\"}"), ESG_RPC_PATH,
             "params.path");
    /* Through a symlink that leaves the directory. */
    snprintf(p, sizeof p, "%s/export/link", tmpdir);
    ck_assert_int_eq(symlink("/tmp", p), 0);
    call_err(cl, "export", parse("{\"format\":\"plot3d\",\"path\":\"link/evil.xyz\"}"),
             ESG_RPC_PATH, "symlink");
    call_err(cl, "export", parse("{\"format\":\"gif\",\"path\":\"x\"}"), ESG_RPC_INVALID_PARAMS,
             "params.format");
    /* pictures: the size asked for, not blank; bad view options name the field */
    cJSON_Delete(call_ok(cl, "export", parse("{\"format\":\"png\",\"path\":\"t0.png\","
                                             "\"width\":320,\"height\":200,\"color\":\"quality\"}")));
    cJSON_Delete(call_ok(cl, "export", parse("{\"format\":\"svg\",\"path\":\"t0.svg\",\"uv\":true}")));
    snprintf(p, sizeof p, "%s/export/t0.png", tmpdir);
    cairo_surface_t *img = cairo_image_surface_create_from_png(p);
    ck_assert_int_eq(cairo_surface_status(img), CAIRO_STATUS_SUCCESS);
    ck_assert_int_eq(cairo_image_surface_get_width(img), 320);
    ck_assert_int_eq(cairo_image_surface_get_height(img), 200);
    {
        const unsigned char *px = cairo_image_surface_get_data(img);
        const int stride = cairo_image_surface_get_stride(img);
        size_t dark = 0;
        for (int y = 0; y < 200; y++)
            for (int x = 0; x < 320; x++) {
                const unsigned char *q = px + (size_t)y * (size_t)stride + 4 * (size_t)x;
                dark += q[0] < 64 && q[1] < 64 && q[2] < 64;
            }
        ck_assert_uint_gt(dark, 320 * 200 / 100);   /* >= 1% grid-line pixels */
    }
    cairo_surface_destroy(img);
    snprintf(p, sizeof p, "%s/export/t0.svg", tmpdir);
    ck_assert_int_eq(access(p, R_OK), 0);
    call_err(cl, "export", parse("{\"format\":\"png\",\"path\":\"a.png\",\"width\":3}"),
             ESG_RPC_INVALID_PARAMS, "params.width");
    call_err(cl, "export", parse("{\"format\":\"png\",\"path\":\"a.png\",\"color\":\"red\"}"),
             ESG_RPC_INVALID_PARAMS, "params.color");
    call_err(cl, "export", parse("{\"format\":\"vtk\",\"path\":\"a\",\"az\":10}"),
             ESG_RPC_INVALID_PARAMS, "params.az");
    cJSON_Delete(root);
    esg_client_destroy(&cl);
}
END_TEST

/* An outside file, its bytes, and whether they are still what they were. */
static void outside_file(const char *path)
{
    FILE *fp = fopen(path, "w");
    ck_assert_ptr_nonnull(fp);
    fputs("outside --export-dir: must never be written\n", fp);
    fclose(fp);
}

static int outside_intact(const char *path)
{
    char buf[128] = {0};
    FILE *fp = fopen(path, "r");
    if (!fp)
        return 0;
    size_t n = fread(buf, 1, sizeof buf - 1, fp);
    fclose(fp);
    return n > 0 && strcmp(buf, "outside --export-dir: must never be written\n") == 0;
}

typedef struct {
    char target[2][600], outside[600];
    atomic_int stop;
    long swaps;
} swapper_t;

/* Swap each target between a symlink to the outside file and nothing, as
   fast as it goes (bounded: 200000 swaps). */
static void *swap_main(void *arg)
{
    swapper_t *w = arg;
    while (!w->stop && w->swaps < 200000) {
        for (int k = 0; k < 2; k++) {
            unlink(w->target[k]);
            if (symlink(w->outside, w->target[k]) == 0)
                w->swaps++;
        }
        sched_yield();
    }
    return NULL;
}

/* Nothing outside --export-dir is written through the export directory: a
   planted symlink at a VTK sidecar (.vts) or at the .vtm, a hard link to an
   outside file, and targets swapped for symlinks in a loop while 40
   exports run. Before, only the path itself was checked (lstat, then
   fopen), and each of these wrote the outside file. */
START_TEST(export_stays_inside)
{
    esg_client_t *cl = connect_to(ep_ipc);
    char sid[64], tok[64];
    open_session(cl, sid, tok);
    cJSON *root = read_case("examples/t0.json");
    cJSON_Delete(solve_case(cl, root));
    char out[600], p[700];
    snprintf(out, sizeof out, "%s/outside.txt", tmpdir);
    outside_file(out);
    /* symlinked sidecar and symlinked .vtm */
    snprintf(p, sizeof p, "%s/export/v_plane.vts", tmpdir);
    ck_assert_int_eq(symlink(out, p), 0);
    call_err(cl, "export", parse("{\"format\":\"vtk\",\"path\":\"v\"}"), ESG_RPC_PATH,
             "symlink");
    ck_assert(outside_intact(out));
    snprintf(p, sizeof p, "%s/export/w.vtm", tmpdir);
    ck_assert_int_eq(symlink(out, p), 0);
    call_err(cl, "export", parse("{\"format\":\"vtk-ascii\",\"path\":\"w\"}"), ESG_RPC_PATH,
             "symlink");
    ck_assert(outside_intact(out));
    /* a hard link to the outside file */
    snprintf(p, sizeof p, "%s/export/h.xyz", tmpdir);
    ck_assert_int_eq(link(out, p), 0);
    call_err(cl, "export", parse("{\"format\":\"plot3d\",\"path\":\"h.xyz\"}"), ESG_RPC_PATH,
             "hard links");
    call_err(cl, "export", parse("{\"format\":\"cgns\",\"path\":\"h.xyz\"}"), ESG_RPC_PATH,
             "hard links");
    ck_assert(outside_intact(out));
    /* swapped in a loop during exports (plot3d, and VTK with its sidecar) */
    swapper_t *w = calloc(1, sizeof *w);
    snprintf(w->outside, sizeof w->outside, "%s", out);
    snprintf(w->target[0], sizeof w->target[0], "%s/export/r.xyz", tmpdir);
    snprintf(w->target[1], sizeof w->target[1], "%s/export/r_plane.vts", tmpdir);
    pthread_t th;
    ck_assert_int_eq(pthread_create(&th, NULL, swap_main, w), 0);
    int ok = 0, refused = 0;
    for (int k = 0; k < 40; k++) {
        esg_rpc_fault_t f = {0};
        esg_msg_t rep;
        const char *req = k % 2 ? "{\"format\":\"vtk\",\"path\":\"r\"}"
                                : "{\"format\":\"plot3d\",\"path\":\"r.xyz\"}";
        int rc = esg_client_call(cl, "export", parse(req), 30, &rep, &f);
        if (rc == 0) {
            ok++;
            esg_msg_clear(&rep);
        } else {
            ck_assert_msg(rc == ESG_RPC_PATH, "export under the swap: %d %s", rc, f.msg);
            refused++;
        }
    }
    w->stop = 1;
    pthread_join(th, NULL);
    ck_assert_msg(outside_intact(out), "the outside file was written through a swapped symlink");
    fprintf(stderr, "export: symlinked sidecar/.vtm and hard link refused; 40 exports against %ld "
                    "symlink swaps: %d written, %d refused, outside file intact\n",
            w->swaps, ok, refused);
    free(w);
    cJSON_Delete(root);
    esg_client_destroy(&cl);
}
END_TEST

/* ---- the programs ---- */

static int run_prog(const char *prog, const char *const *args, double timeout)
{
    pid_t pid = spawn(prog, args, "programs.log");
    int st = wait_exit(pid, timeout);
    if (st == -1) {
        kill_child(pid);
        return -1;
    }
    return WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
}

static long file_size(const char *path)
{
    struct stat sb;
    return stat(path, &sb) == 0 ? (long)sb.st_size : -1;
}

static int same_file(const char *a, const char *b)
{
    FILE *fa = fopen(a, "rb"), *fb = fopen(b, "rb");
    int same = fa && fb;
    while (same) {
        int ca = fgetc(fa), cb = fgetc(fb);
        same = ca == cb;
        if (ca == EOF || cb == EOF)
            break;
    }
    if (fa)
        fclose(fa);
    if (fb)
        fclose(fb);
    return same;
}

static cJSON *read_json_file(const char *path)
{
    FILE *fp = fopen(path, "rb");
    ck_assert_msg(fp != NULL, "%s: %s", path, strerror(errno));
    static char buf[1 << 20];
    size_t n = fread(buf, 1, sizeof buf, fp);
    fclose(fp);
    ck_assert_uint_lt(n, sizeof buf);
    esg_error_t e = {0};
    cJSON *x = esg_json_parse(buf, n, &e);
    ck_assert_msg(x != NULL, "%s: %s", path, e.msg);
    return x;
}

START_TEST(cli_and_engine_programs)
{
    const char *help[] = {"--help", NULL};
    ck_assert_int_eq(run_prog("esg", help, 10), 0);
    ck_assert_int_eq(run_prog("esg-engine", help, 10), 0);
    ck_assert_int_eq(run_prog("esgd", help, 10), 0);
    const char *version[] = {"--version", NULL};
    ck_assert_int_eq(run_prog("esgd", version, 10), 0);
    ck_assert_int_eq(run_prog("esg", version, 10), 0);
    ck_assert_int_eq(run_prog("esg-engine", version, 10), 0);
    const char *bogus[] = {"bogus", NULL};
    ck_assert_int_eq(run_prog("esg", bogus, 10), 2);
    const char *badopt[] = {"--threads", "0", NULL};
    ck_assert_int_eq(run_prog("esgd", badopt, 10), 2);
    const char *hello[] = {"--server", ep_ipc, "hello", NULL};
    ck_assert_int_eq(run_prog("esg", hello, 20), 0);
    /* esg solve writes what esgd run writes; the grid file is the same. */
    char out[512], run[512];
    tmp_path(out, sizeof out, "cli-t2");
    tmp_path(run, sizeof run, "run-t2");
    const char *solve[] = {"--server", ep_ipc, "solve", "examples/t2-p1.json", "--out", out, "-q",
                           NULL};
    ck_assert_int_eq(run_prog("esg", solve, 60), 0);
    const char *rr[] = {"run", "examples/t2-p1.json", "--out", run, "--quiet", NULL};
    ck_assert_int_eq(run_prog("esgd", rr, 60), 0);
    const char *const files[] = {"report.json", "grid.xyz", "grid.vtm", "grid_wing.vts"};
    for (int k = 0; k < 4; k++) {
        char a[600], b[600];
        snprintf(a, sizeof a, "%s/%s", out, files[k]);
        snprintf(b, sizeof b, "%s/%s", run, files[k]);
        ck_assert_msg(file_size(a) > 0, "esg solve did not write %s", a);
        if (k > 0)
            ck_assert_msg(same_file(a, b), "%s differs from esgd run's", files[k]);
    }
    /* The reports agree except for timings: same blocks, grids, control. */
    char ra[600], rb[600];
    snprintf(ra, sizeof ra, "%s/report.json", out);
    snprintf(rb, sizeof rb, "%s/report.json", run);
    cJSON *rep_a = read_json_file(ra), *rep_b = read_json_file(rb);
    const char *const same_keys[] = {"name", "converged", "iterations", "residual",
                                     "residual_history", "blocks"};
    for (int k = 0; k < 6; k++)
        ck_assert_msg(cJSON_Compare(cJSON_GetObjectItemCaseSensitive(rep_a, same_keys[k]),
                                    cJSON_GetObjectItemCaseSensitive(rep_b, same_keys[k]), 1),
                      "report.json: %s differs from esgd run's", same_keys[k]);
    cJSON_Delete(rep_a);
    cJSON_Delete(rep_b);
    /* A bad case file: exit 1, nothing written. */
    const char *bad[] = {"--server", ep_ipc, "solve", "tests/cases/bad/dims-too-small.json",
                         "--out", out, "-q", NULL};
    ck_assert_int_eq(run_prog("esg", bad, 30), 1);
    /* No daemon there: exit 1 within the timeout. */
    char nowhere[600];
    snprintf(nowhere, sizeof nowhere, "ipc://%s/nobody.sock", tmpdir);
    const char *dead[] = {"--server", nowhere, "--timeout", "1", "status", NULL};
    ck_assert_int_eq(run_prog("esg", dead, 20), 1);
}
END_TEST

static void write_text(const char *path, const char *text)
{
    FILE *fp = fopen(path, "w");
    ck_assert_msg(fp != NULL, "%s: %s", path, strerror(errno));
    fputs(text, fp);
    fclose(fp);
}

/* The wing whose u domain starts at 0.08280305893450601, a double that 15
   digits do not carry (0.082803058934506 is below it). */
#define UMIN_TEXT "0.08280305893450601"
#define EDGE_CASE(KIND_SURFACE) \
    "{\"name\":\"bound\",\"surfaces\":[" KIND_SURFACE "],\"patches\":[{\"name\":\"wing\"," \
    "\"surface\":\"wing\",\"dims\":[17,9],\"edges\":{\"imin\":{\"u\":" UMIN_TEXT "}," \
    "\"imax\":{\"u\":1},\"jmin\":{\"v\":0},\"jmax\":{\"v\":1}}}]}"

START_TEST(case_files_name_engine_surfaces)
{
    /* The engine serves a builtin wing whose domain starts at UMIN; the case
       given to esg solve declares that surface remote, with its domain, and
       puts imin exactly on the bound. Every double must cross the wire
       exactly for the edge to stay inside the domain. */
    char eng_case[512], rem_case[512], lat_case[512], bad_case[512], sfile[512], lfile[512];
    tmp_path(eng_case, sizeof eng_case, "engine.json");
    tmp_path(rem_case, sizeof rem_case, "remote.json");
    tmp_path(lat_case, sizeof lat_case, "lattice.json");
    tmp_path(bad_case, sizeof bad_case, "baddomain.json");
    tmp_path(sfile, sizeof sfile, "remote.session");
    tmp_path(lfile, sizeof lfile, "lattice.session");
    write_text(eng_case, EDGE_CASE("{\"name\":\"wing\",\"kind\":\"builtin\",\"builtin\":"
                                   "\"wing_p1\",\"params\":{\"umin\":" UMIN_TEXT "}}"));
    write_text(rem_case, EDGE_CASE("{\"name\":\"wing\",\"kind\":\"remote\",\"domain\":["
                                   UMIN_TEXT ",1,0,1]}"));
    write_text(lat_case, EDGE_CASE("{\"name\":\"wing\",\"kind\":\"lattice\",\"domain\":["
                                   UMIN_TEXT ",1,0,1]}"));
    write_text(bad_case, EDGE_CASE("{\"name\":\"wing\",\"kind\":\"remote\",\"domain\":["
                                   "0.082803058934506,1,0,1]}"));
    const char *eng[] = {eng_case, "--server", ep_ipc, "--as", "remote", "--session-file", sfile,
                         "-q", NULL};
    spawn("esg-engine", eng, "engine.log");
    ck_assert_msg(wait_file(sfile, 20) == 0, "esg-engine wrote no session file");

    char out[512], run[512], a[600], b[600];
    tmp_path(out, sizeof out, "declared-remote");
    tmp_path(run, sizeof run, "declared-run");
    const char *solve[] = {"--server", ep_ipc, "solve", rem_case, "--session-file", sfile,
                           "--out", out, "-q", NULL};
    ck_assert_int_eq(run_prog("esg", solve, 60), 0);
    /* The remote solve is the in-process builtin solve, bit for bit. */
    const char *rr[] = {"run", eng_case, "--out", run, "--quiet", NULL};
    ck_assert_int_eq(run_prog("esgd", rr, 60), 0);
    snprintf(a, sizeof a, "%s/grid.xyz", out);
    snprintf(b, sizeof b, "%s/grid.xyz", run);
    ck_assert_msg(same_file(a, b), "the remote grid differs from the builtin one");
    /* A declared domain that is not the engine's, to the last bit: refused. */
    const char *bad[] = {"--server", ep_ipc, "solve", bad_case, "--session-file", sfile,
                         "--out", out, "-q", NULL};
    ck_assert_int_eq(run_prog("esg", bad, 30), 1);
    /* No engine surface of that name in a fresh session: refused. */
    const char *none[] = {"--server", ep_ipc, "solve", rem_case, "--out", out, "-q", NULL};
    ck_assert_int_eq(run_prog("esg", none, 30), 1);
    /* esgd run cannot evaluate an engine's surface: exit 1, not a crash. */
    const char *rrem[] = {"run", rem_case, "--out", run, "--quiet", NULL};
    ck_assert_int_eq(run_prog("esgd", rrem, 30), 1);

    /* The same through a lattice: an engine streams it and exits. */
    const char *leng[] = {eng_case, "--server", ep_ipc, "--as", "lattice", "--lattice", "101x51",
                          "--session-file", lfile, "-q", NULL};
    ck_assert_int_eq(run_prog("esg-engine", leng, 60), 0);
    char lout[512];
    tmp_path(lout, sizeof lout, "declared-lattice");
    const char *lsolve[] = {"--server", ep_ipc, "solve", lat_case, "--session-file", lfile,
                            "--out", lout, "-q", NULL};
    ck_assert_int_eq(run_prog("esg", lsolve, 60), 0);
    snprintf(a, sizeof a, "%s/report.json", lout);
    cJSON *rep = read_json_file(a);
    ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(rep, "converged")));
    /* The first node sits on the bound itself. */
    const cJSON *uv = cJSON_GetObjectItemCaseSensitive(
        cJSON_GetArrayItem(cJSON_GetObjectItemCaseSensitive(rep, "blocks"), 0), "uv");
    ck_assert_double_eq(cJSON_GetArrayItem(uv, 0)->valuedouble, 0.08280305893450601);
    cJSON_Delete(rep);
}
END_TEST

START_TEST(clean_shutdown_mid_solve)
{
    /* A solve waiting on an engine that never answers, then SIGTERM: the
       client gets a reply, the daemon exits 0 well within its grace. */
    esg_client_t *cl = connect_to(ep_ipc);
    char sid[64], tok[64];
    open_session(cl, sid, tok);
    cJSON_Delete(call_ok(cl, "surface.define",
                         parse("{\"surface\":{\"name\":\"wing\",\"kind\":\"remote\","
                               "\"domain\":[0,1,0,1]}}")));
    cJSON *root = read_case("examples/t2-p1.json");
    esg_rpc_fault_t f = {0};
    ck_assert_int_eq(esg_client_send_case(cl, root, CALL_TIMEOUT, &f), 0);
    ck_assert_int_eq(esg_client_send(cl, "solve", NULL, &f), 0);
    usleep(200000);
    double t0 = esg_rpc_now();
    int st = stop_daemon();
    ck_assert_msg(st != -1 && WIFEXITED(st) && WEXITSTATUS(st) == 0, "status %d", st);
    ck_assert_msg(esg_rpc_now() - t0 < 6.0, "shutdown took %.2f s", esg_rpc_now() - t0);
    char ready[512], sock[512];
    tmp_path(ready, sizeof ready, "ready");
    ck_assert_int_eq(access(ready, F_OK), -1);
    /* the ipc:// socket file goes with the daemon */
    tmp_path(sock, sizeof sock, "esgd.sock");
    ck_assert_msg(access(sock, F_OK) == -1, "%s is still there after SIGTERM", sock);
    cJSON_Delete(root);
    esg_client_destroy(&cl);
}
END_TEST

/* ---- one name rule ---- */

/* The answer to method(params): 0 or the error code. */
static int call_code(esg_client_t *cl, const char *method, cJSON *params)
{
    esg_rpc_fault_t f = {0};
    esg_msg_t rep;
    int rc = esg_client_call(cl, method, params, CALL_TIMEOUT, &rep, &f);
    if (rc == 0)
        esg_msg_clear(&rep);
    return rc;
}

/* {key: {name: n, ...rest}} with rest a JSON object text. */
static cJSON *named(const char *key, const char *n, const char *rest)
{
    cJSON *o = parse(rest), *p = cJSON_CreateObject();
    cJSON_AddItemToObject(o, "name", cJSON_CreateString(n));
    cJSON_AddItemToObject(p, key, o);
    return p;
}

/* Replace o[key] by the string v. */
static void set_str(cJSON *o, const char *key, const char *v)
{
    cJSON_DeleteItemFromObjectCaseSensitive(o, key);
    cJSON_AddItemToObject(o, key, cJSON_CreateString(v));
}

/* Names of surfaces, patches and cases pass the same rule at every entry
   point: the validator itself, a case file (case, surface, patch and
   shared-edge names and references), and the daemon's definitions
   (builtin, lattice and remote surfaces, patches) and lookups (delete,
   grid.get, edge.share, solve), where a name that passes the rule but
   names nothing is "not found" and one that breaks it "invalid". */
START_TEST(one_name_rule_everywhere)
{
    char n63[64], n64[65];
    memset(n63, 'a', 63);
    n63[63] = '\0';
    memset(n64, 'b', 64);
    n64[64] = '\0';
    const struct {
        const char *name;
        int ok;
    } names[] = {{"x", 1},     {"A_1", 1},   {"a-b", 1},     {"a.b", 1}, {"t9-x.2", 1},
                 {n63, 1},     {"-x", 0},    {".x", 0},      {"", 0},    {"a b", 0},
                 {"a/b", 0},   {"\xc3\xa9", 0}, {"x;y", 0}, {n64, 0},   {"-", 0}};
    const size_t nn = sizeof names / sizeof names[0];
    esg_client_t *cl = connect_to(ep_ipc);
    char sid[64], tok[64];
    open_session(cl, sid, tok);
    cJSON_Delete(call_ok(cl, "surface.define",
                         parse("{\"surface\":{\"name\":\"s0\",\"kind\":\"builtin\","
                               "\"builtin\":\"plane\"}}")));
    const char *patch_rest =
        "{\"surface\":\"s0\",\"dims\":[5,5],\"edges\":{\"imin\":{\"u\":0},\"imax\":{\"u\":1},"
        "\"jmin\":{\"v\":0},\"jmax\":{\"v\":1}}}";
    cJSON *pdef = parse(patch_rest);
    cJSON_AddStringToObject(pdef, "name", "p0");
    cJSON *pp = cJSON_CreateObject();
    cJSON_AddItemToObject(pp, "patch", pdef);
    cJSON_Delete(call_ok(cl, "patch.define", pp));
    cJSON *t0 = read_case("examples/t0.json"), *split = read_case("examples/split-saddle.json");
    cJSON *curves = read_case("examples/t0-curves.json");
    int checked = 0;
    for (size_t k = 0; k < nn; k++) {
        const char *n = names[k].name;
        const int ok = names[k].ok;
        esg_error_t e = {0};
        ck_assert_msg((esg_name_check(n, "name", &e) == ESG_OK) == ok, "validator on '%s'", n);
        /* case files: the case, a surface (and the patch's reference), a
           patch (and the shared edges' references to it), a curve (and the
           sides on it) */
        for (int what = 0; what < 4; what++) {
            cJSON *root = cJSON_Duplicate(what == 2 ? split : what == 3 ? curves : t0, 1);
            cJSON *s0 = cJSON_GetArrayItem(cJSON_GetObjectItemCaseSensitive(root, "surfaces"), 0);
            cJSON *p0 = cJSON_GetArrayItem(cJSON_GetObjectItemCaseSensitive(root, "patches"), 0);
            if (what == 0)
                set_str(root, "name", n);
            if (what == 1) {
                set_str(s0, "name", n);
                set_str(p0, "surface", n);
            }
            if (what == 2) {
                const char *old = esg_client_str(p0, "name");
                char was[64];
                snprintf(was, sizeof was, "%s", old);
                const cJSON *x;
                cJSON_ArrayForEach(x, cJSON_GetObjectItemCaseSensitive(root, "shared_edges")) {
                    cJSON *ends[2] = {cJSON_GetObjectItemCaseSensitive(x, "a"),
                                      cJSON_GetObjectItemCaseSensitive(x, "b")};
                    for (int q = 0; q < 2; q++)
                        if (strcmp(esg_client_str(ends[q], "patch"), was) == 0)
                            set_str(ends[q], "patch", n);
                }
                set_str(p0, "name", n);
            }
            if (what == 3) {
                cJSON *c0 = cJSON_GetArrayItem(cJSON_GetObjectItemCaseSensitive(root, "curves"), 0);
                char was[64];
                snprintf(was, sizeof was, "%s", esg_client_str(c0, "name"));
                set_str(c0, "name", n);
                cJSON *x;
                cJSON_ArrayForEach(x, cJSON_GetObjectItemCaseSensitive(p0, "edges")) {
                    const char *cv = esg_client_str(x, "curve");
                    if (cv && strcmp(cv, was) == 0)
                        set_str(x, "curve", n);
                }
            }
            esg_case_t *c = NULL;
            esg_status st = esg_case_from_json(root, &c, &e);
            ck_assert_msg((st == ESG_OK) == ok, "case file, %s '%s': %s",
                          what == 0   ? "case name"
                          : what == 1 ? "surface"
                          : what == 2 ? "patch"
                                      : "curve",
                          n, e.msg);
            esg_case_destroy(&c);
            cJSON_Delete(root);
            checked++;
        }
        /* daemon definitions: ok iff the name is good (then removed again) */
        static const char *const surf_rest[] = {
            "{\"kind\":\"builtin\",\"builtin\":\"plane\"}",
            "{\"kind\":\"lattice\",\"u\":[0,0.5,1],\"v\":[0,0.5,1]}",
            "{\"kind\":\"remote\",\"domain\":[0,1,0,1]}"};
        for (int q = 0; q < 3; q++) {
            int rc = call_code(cl, "surface.define", named("surface", n, surf_rest[q]));
            ck_assert_msg(ok ? rc == 0 : rc == ESG_RPC_INVALID_PARAMS,
                          "surface.define (%s) '%s': %d", surf_rest[q], n, rc);
            if (rc == 0) {
                cJSON *d = cJSON_CreateObject();
                cJSON_AddStringToObject(d, "name", n);
                cJSON_Delete(call_ok(cl, "surface.delete", d));
            }
            checked++;
        }
        int rc = call_code(cl, "curve.define",
                           named("curve", n,
                                 "{\"kind\":\"builtin\",\"builtin\":\"line\",\"params\":"
                                 "{\"x0\":0,\"y0\":0,\"z0\":0,\"x1\":1,\"y1\":0,\"z1\":0}}"));
        ck_assert_msg(ok ? rc == 0 : rc == ESG_RPC_INVALID_PARAMS, "curve.define '%s': %d", n, rc);
        checked++;
        rc = call_code(cl, "patch.define", named("patch", n, patch_rest));
        ck_assert_msg(ok ? rc == 0 : rc == ESG_RPC_INVALID_PARAMS, "patch.define '%s': %d", n, rc);
        checked++;
        /* lookups: a good name that names nothing is not found */
        const int miss = ok ? ESG_RPC_NOT_FOUND : ESG_RPC_INVALID_PARAMS;
        cJSON *ref = parse(patch_rest);
        set_str(ref, "surface", n);
        cJSON_AddStringToObject(ref, "name", "p1");
        cJSON *rp = cJSON_CreateObject();
        cJSON_AddItemToObject(rp, "patch", ref);
        rc = call_code(cl, "patch.define", rp);
        ck_assert_msg(rc == miss || (!ok && rc != 0), "patch.define, surface '%s': %d", n, rc);
        if (rc == 0)
            cJSON_Delete(call_ok(cl, "patch.delete", parse("{\"name\":\"p1\"}")));
        const char *const lookups[] = {"patch.delete", "surface.delete", "grid.get",
                                       "edge.share", "solve"};
        for (size_t q = 0; q < sizeof lookups / sizeof *lookups; q++) {
            cJSON *lp = cJSON_CreateObject();
            if (q < 2) {
                cJSON_AddStringToObject(lp, "name", n);
            } else if (q == 2) {
                cJSON_AddStringToObject(lp, "patch", n);
            } else if (q == 3) {
                cJSON *a = cJSON_AddObjectToObject(lp, "a"), *b = cJSON_AddObjectToObject(lp, "b");
                cJSON_AddStringToObject(a, "patch", n);
                cJSON_AddStringToObject(a, "edge", "imax");
                cJSON_AddStringToObject(b, "patch", "p0");
                cJSON_AddStringToObject(b, "edge", "imin");
            } else {
                cJSON *arr = cJSON_AddArrayToObject(lp, "patches");
                cJSON_AddItemToArray(arr, cJSON_CreateString(n));
            }
            /* the patch just defined under a good name is found (and deleted) */
            const int expect = ok && q == 0 ? 0 : miss;
            rc = call_code(cl, lookups[q], lp);
            ck_assert_msg(rc == expect, "%s '%s': %d, expected %d", lookups[q], n, rc, expect);
            checked++;
        }
    }
    fprintf(stderr, "one name rule: %zu names, %d checks over the validator, case files, "
                    "definitions and lookups\n",
            nn, checked + (int)nn);
    cJSON_Delete(t0);
    cJSON_Delete(split);
    cJSON_Delete(curves);
    esg_client_destroy(&cl);
}
END_TEST

static Suite *daemon_suite(void)
{
    Suite *s = suite_create("daemon");
    TCase *tc = tcase_create("esgd");
    tcase_add_checked_fixture(tc, setup, teardown);
    tcase_set_timeout(tc, 60);
    tcase_add_test(tc, hello_and_versions);
    tcase_add_test(tc, protocol_conformance);
    tcase_add_test(tc, t0_exact_and_same_as_run);
    tcase_add_test(tc, remote_matches_builtin);
    tcase_add_test(tc, lattice_close_to_builtin);
    tcase_add_test(tc, eight_concurrent_clients);
    tcase_add_test(tc, dead_engine);
    tcase_add_test(tc, faulty_engines_and_cancel);
    tcase_add_test(tc, bad_requests_do_not_hurt_others);
    tcase_add_test(tc, warm_resolve);
    tcase_add_test(tc, export_confined);
    tcase_add_test(tc, export_stays_inside);
    tcase_add_test(tc, cli_and_engine_programs);
    tcase_add_test(tc, case_files_name_engine_surfaces);
    tcase_add_test(tc, cancel_keeps_last_grid);
    tcase_add_test(tc, progress_under_sequencing);
    tcase_add_test(tc, remote_dims_change_goes_warm);
    tcase_add_test(tc, clean_shutdown_mid_solve);
    tcase_add_test(tc, one_name_rule_everywhere);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    signal(SIGPIPE, SIG_IGN);
    SRunner *sr = srunner_create(daemon_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
