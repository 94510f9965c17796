/* test_fault.c: the real bin/esgd ($ESG_BIN) under faults, each its own
   test: an engine stopped (SIGSTOP), killed (SIGKILL) or closing its socket
   mid-solve (the solve fails within the eval deadline with a clear error;
   an engine that comes back serves the next solve, by re-registering or by
   ROUTER_HANDOVER of its routing id); a client that vanishes mid-solve (its
   job is cancelled and freed, with and without progress notifications);
   sessions resumed across reconnects, isolated without their token, expired
   when idle; kill -9 and a restart with --state-dir (nothing acknowledged
   lost: status and grids compared bit for bit); CURVE (allowed key in,
   unknown key and plain text out, payload unreadable on the wire, checked
   through a recording TCP relay). Every wait is bounded; every child is
   killed in teardown. */
#include "esg_case.h"
#include "esg_json.h"
#include "lib/esg_client.h"
#include "lib/esg_client_case.h"

#include <arpa/inet.h>
#include <check.h>
#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <poll.h>
#include <pthread.h>
#include <signal.h>
#include <spawn.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mount.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/syscall.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>
#include <zmq.h>

#include "proc_harness.h"

#define EVAL_TIMEOUT 1.5   /* the test daemons' --eval-timeout, seconds */
#define CALL_TIMEOUT 30.0
#define CLIENT_NAME "test_fault"
#include "client_harness.h"   /* connect_to, call_ok, call_err, parse, open_session */

static char ep_ipc[512], ep_tcp[512];
static pid_t daemon_pid;

static int run_prog(const char *prog, const char *const *args, double timeout)
{
    pid_t pid = spawn(prog, args, "prog.log");
    int st = wait_exit(pid, timeout);
    if (st == -1) {
        kill_child(pid);
        return -1;
    }
    return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
}

/* ---- the daemon ---- */

/* esgd on ipc:// in tmpdir and tcp 127.0.0.1 (a port the kernel picks),
   with the common options and `extra` (NULL-terminated). */
static void start_daemon(const char *const *extra)
{
    char ready[512], bind_ipc[600], eval_timeout[32];
    tmp_path(ready, sizeof ready, "ready");
    unlink(ready);
    snprintf(bind_ipc, sizeof bind_ipc, "ipc://%s/esgd.sock", tmpdir);
    snprintf(eval_timeout, sizeof eval_timeout, "%g", EVAL_TIMEOUT);
    const char *args[48] = {"--bind",  bind_ipc,         "--bind",      "tcp://127.0.0.1:*",
                            "--ready-file", ready,       "--threads",   "2",
                            "--eval-timeout", eval_timeout, "--heartbeat-ms", "500"};
    int n = 12;
    for (int k = 0; extra && extra[k] && n < 46; k++)
        args[n++] = extra[k];
    args[n] = NULL;
    daemon_pid = spawn("esgd", args, "esgd.log");
    ck_assert_msg(wait_file(ready, 20) == 0, "esgd did not write its ready file");
    FILE *fp = fopen(ready, "r");
    ck_assert_ptr_nonnull(fp);
    ck_assert(fgets(ep_ipc, sizeof ep_ipc, fp));
    ck_assert(fgets(ep_tcp, sizeof ep_tcp, fp));
    fclose(fp);
    ep_ipc[strcspn(ep_ipc, "\n")] = '\0';
    ep_tcp[strcspn(ep_tcp, "\n")] = '\0';
}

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
    snprintf(tmpdir, sizeof tmpdir, "/tmp/esg_test_fault_XXXXXX");
    ck_assert_ptr_nonnull(mkdtemp(tmpdir));
    nchildren = 0;
    daemon_pid = 0;
}

static void teardown(void)
{
    for (int k = 0; k < nchildren; k++)
        if (children[k] && children[k] != daemon_pid)
            kill_child(children[k]);
    int st = stop_daemon();
    int clean = st != -1 && WIFEXITED(st) && WEXITSTATUS(st) == 0;
    if (!clean) {
        char log[512];
        tmp_path(log, sizeof log, "esgd.log");
        FILE *fp = fopen(log, "r");
        char line[512];
        while (fp && fgets(line, sizeof line, fp))
            fprintf(stderr, "esgd.log: %s", line);
        if (fp)
            fclose(fp);
    }
    char sdir[512];
    tmp_path(sdir, sizeof sdir, "state");
    umount2(sdir, MNT_DETACH);   /* the full-disk tests' tmpfs, if mounted */
    rm_rf(tmpdir);
    ck_assert_msg(clean, "esgd did not exit cleanly on SIGTERM (status %d)", st);
}

/* ---- clients (more in client_harness.h) ---- */

static cJSON *resume_params(const char *sid, const char *tok)
{
    cJSON *p = cJSON_CreateObject();
    cJSON_AddStringToObject(p, "session", sid);
    cJSON_AddStringToObject(p, "token", tok);
    return p;
}

static void resume_session(esg_client_t *cl, const char *sid, const char *tok)
{
    cJSON_Delete(call_ok(cl, "session.resume", resume_params(sid, tok)));
}

static void resume_from_file(esg_client_t *cl, const char *sfile, char *sid, char *tok)
{
    FILE *fp = fopen(sfile, "r");
    ck_assert_ptr_nonnull(fp);
    char buf[1024];
    size_t n = fread(buf, 1, sizeof buf - 1, fp);
    fclose(fp);
    buf[n] = '\0';
    cJSON *s = parse(buf);
    snprintf(sid, 64, "%s", esg_client_str(s, "session"));
    snprintf(tok, 64, "%s", esg_client_str(s, "token"));
    cJSON_Delete(s);
    resume_session(cl, sid, tok);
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

static cJSON *case_with_dims(const char *path, int I, int J)
{
    cJSON *root = read_case(path);
    cJSON *p0 = cJSON_GetArrayItem(cJSON_GetObjectItemCaseSensitive(root, "patches"), 0);
    int dims[2] = {I, J};
    cJSON_ReplaceItemInObjectCaseSensitive(p0, "dims", cJSON_CreateIntArray(dims, 2));
    return root;
}

static void send_case(esg_client_t *cl, const cJSON *root)
{
    esg_rpc_fault_t f = {0};
    int rc = esg_client_send_case(cl, root, CALL_TIMEOUT, &f);
    ck_assert_msg(rc == 0, "send case: %d %s", rc, f.msg);
}

/* A new client on endpoint ep with its own session (id and token into
   sid, tok), the case sent and solved. */
static esg_client_t *solved_session(const char *ep, const cJSON *root, char sid[64],
                                    char tok[64])
{
    esg_client_t *cl = connect_to(ep);
    open_session(cl, sid, tok);
    send_case(cl, root);
    cJSON_Delete(call_ok(cl, "solve", NULL));
    return cl;
}

/* The session object of status, duplicated. */
static cJSON *session_status(esg_client_t *cl)
{
    cJSON *st = call_ok(cl, "status", NULL);
    cJSON *s = cJSON_DetachItemFromObjectCaseSensitive(st, "session");
    cJSON_Delete(st);
    ck_assert_ptr_nonnull(s);
    return s;
}

static double stat_of(esg_client_t *cl, const char *key)
{
    cJSON *st = call_ok(cl, "stats", NULL);
    double v = esg_client_num(st, key);
    cJSON_Delete(st);
    return v;
}

/* All of uv, xyz, f, g of a solved patch, as binary frames, in one buffer. */
static double *get_grid(esg_client_t *cl, const char *patch, size_t *len)
{
    cJSON *p = cJSON_CreateObject();
    cJSON_AddStringToObject(p, "patch", patch);
    esg_rpc_fault_t f = {0};
    esg_msg_t rep;
    int rc = esg_client_call(cl, "grid.get", p, CALL_TIMEOUT, &rep, &f);
    ck_assert_msg(rc == 0, "grid.get %s: %s", patch, f.msg);
    size_t n = (size_t)esg_client_num(rep.result, "I") * (size_t)esg_client_num(rep.result, "J");
    static const char *const key[] = {"uv", "xyz", "f", "g"};
    static const size_t cols[] = {2, 3, 1, 1};
    double *all = malloc(7 * n * sizeof *all);
    size_t at = 0;
    for (int k = 0; k < 4; k++) {
        double *buf = NULL;
        size_t cap = 0, got = 0;
        rc = esg_msg_get_array(&rep, cJSON_GetObjectItemCaseSensitive(rep.result, key[k]), key[k],
                               cols[k], n, &buf, &cap, &got, &f);
        ck_assert_msg(rc == 0 && got == n, "grid.get %s.%s: %s", patch, key[k], f.msg);
        memcpy(all + at, buf, got * cols[k] * sizeof *buf);
        at += got * cols[k];
        free(buf);
    }
    esg_msg_clear(&rep);
    *len = at;
    return all;
}

/* ---- an engine inside the test, on its own thread ---- */

#define REMOTE_DEF \
    "{\"surface\":{\"name\":\"wing\",\"kind\":\"remote\",\"domain\":[%.17g,%.17g,%.17g,%.17g]}}"

typedef struct {
    char ep[512], sid[64], tok[64];
    esg_surface_t *surf;   /* borrowed builtin evaluated for the daemon */
    int delay_ms;          /* per eval                                  */
    int close_after;       /* close the socket after this many evals    */
    const char *rid;       /* routing id, or NULL                        */
    esg_client_opts_t keys; /* CURVE keys (routing id set from rid)       */
    int define;            /* define the remote surface after resuming   */
    atomic_int calls, ready, stop, closed, failed;
    pthread_t th;
} eng_t;

static int eng_eval(void *ctx, const esg_msg_t *req, esg_out_t *out, cJSON **result,
                    esg_rpc_fault_t *f)
{
    eng_t *e = ctx;
    double *uv = NULL;
    size_t cap = 0, n = 0;
    if (esg_msg_get_array(req, cJSON_GetObjectItemCaseSensitive(req->params, "uv"), "params.uv", 2,
                          (size_t)1 << 24, &uv, &cap, &n, f)) {
        free(uv);
        return f->code;
    }
    if (e->delay_ms)
        usleep((useconds_t)e->delay_ms * 1000);
    double *o = calloc(n * 18 + 1, sizeof *o);
    esg_error_t err = {0};
    esg_surface_eval(e->surf, n, uv, o, &err);
    free(uv);
    cJSON *r = cJSON_CreateObject();
    cJSON_AddItemToObject(r, "out", esg_out_array(out, o, n, 18, 1));
    free(o);
    *result = r;
    atomic_fetch_add(&e->calls, 1);
    return 0;
}

static void *eng_main(void *arg)
{
    eng_t *e = arg;
    esg_rpc_fault_t f = {0};
    esg_client_opts_t o = e->keys;
    o.routing_id = e->rid;
    o.routing_id_len = e->rid ? strlen(e->rid) : 0;
    esg_client_t *cl = esg_client_connect_opts(e->ep, "engine", 10, &o, &f);
    if (!cl) {
        e->failed = 1;
        e->ready = 1;
        return NULL;
    }
    esg_client_on_request(cl, eng_eval, e);
    esg_msg_t rep;
    if (e->sid[0]) {
        if (esg_client_call(cl, "session.resume", resume_params(e->sid, e->tok), 10, &rep, &f))
            e->failed = 1;
        else
            esg_msg_clear(&rep);
    }
    if (e->define && !e->failed) {
        double dom[4];
        esg_surface_domain(e->surf, dom);
        char def[512];
        snprintf(def, sizeof def, REMOTE_DEF, dom[0], dom[1], dom[2], dom[3]);
        esg_error_t je = {0};
        if (esg_client_call(cl, "surface.define", esg_json_parse(def, strlen(def), &je), 10, &rep,
                            &f))
            e->failed = 1;
        else
            esg_msg_clear(&rep);
    }
    e->ready = 1;
    while (!e->stop && !(e->close_after && e->calls >= e->close_after))
        esg_client_serve(cl, 0.05, &f);
    esg_client_destroy(&cl);
    e->closed = 1;
    return NULL;
}

static void eng_start(eng_t *e, const char *ep, const char *sid, const char *tok,
                      esg_surface_t *surf)
{
    snprintf(e->ep, sizeof e->ep, "%s", ep);
    snprintf(e->sid, sizeof e->sid, "%s", sid ? sid : "");
    snprintf(e->tok, sizeof e->tok, "%s", tok ? tok : "");
    e->surf = surf;
    ck_assert_int_eq(pthread_create(&e->th, NULL, eng_main, e), 0);
    double end = esg_rpc_now() + 15;
    while (!e->ready && esg_rpc_now() < end)
        usleep(5000);
    ck_assert_msg(e->ready && !e->failed, "the test engine did not start");
}

static void eng_stop(eng_t *e)
{
    e->stop = 1;
    pthread_join(e->th, NULL);
}

/* The builtin T2 surface of examples/t2-p1.json (caller destroys the case). */
static esg_surface_t *t2_surface(esg_case_t **c)
{
    cJSON *r = NULL;
    esg_error_t e = {0};
    ck_assert(esg_case_read("examples/t2-p1.json", &r, c, &e) == ESG_OK);
    cJSON_Delete(r);
    return (*c)->surf[0];
}

/* Start esg-engine for a case; wait for its session file. */
static pid_t start_engine(const char *const *extra, const char *sfile, const char *log)
{
    const char *args[32];
    int n = 0;
    args[n++] = "examples/t2-p1.json";
    args[n++] = "--server";
    args[n++] = ep_ipc;
    args[n++] = "--session-file";
    args[n++] = sfile;
    for (int k = 0; extra[k] && n < 30; k++)
        args[n++] = extra[k];
    args[n] = NULL;
    unlink(sfile);
    pid_t pid = spawn("esg-engine", args, log);
    ck_assert_msg(wait_file(sfile, 20) == 0, "esg-engine wrote no session file (%s)", log);
    return pid;
}

/* ================================================================== */
/* Engines that fail mid-solve                                         */

typedef struct {
    pid_t engine;
    int sig;
    int done;
    double t;
} signal_on_progress_t;

static void signal_engine(void *ctx, const esg_msg_t *m)
{
    signal_on_progress_t *s = ctx;
    if (s->done || strcmp(m->method, "progress") != 0)
        return;
    kill(s->engine, s->sig);
    s->done = 1;
    s->t = esg_rpc_now();
}

/* An esg-engine serving the T2 wing is sent `sig` at the first progress
   notification: the solve fails within the eval deadline with a clear
   error; a new engine re-registers and the next solve converges. */
static void engine_signal_case(int sig, const char *needle)
{
    start_daemon(NULL);
    cJSON *root = case_with_dims("examples/t2-p1.json", 65, 33);
    char sfile[512], sid[64], tok[64];
    tmp_path(sfile, sizeof sfile, "engine.session");
    const char *extra[] = {"--as", "remote", NULL};
    signal_on_progress_t s = {.sig = sig};
    s.engine = start_engine(extra, sfile, "engine.log");
    esg_client_t *cl = connect_to(ep_ipc);
    resume_from_file(cl, sfile, sid, tok);
    send_case(cl, root);
    esg_client_on_notify(cl, signal_engine, &s);
    esg_rpc_fault_t f = {0};
    esg_msg_t rep;
    int rc = esg_client_call(cl, "solve", NULL, CALL_TIMEOUT, &rep, &f);
    double waited = esg_rpc_now() - s.t;
    if (rc == 0)
        esg_msg_clear(&rep);
    ck_assert_msg(s.done, "no progress notification came");
    ck_assert_msg(rc == ESG_RPC_ENGINE, "solve with a dead engine: %d %s", rc, f.msg);
    ck_assert_msg(strstr(f.msg, "remote surface 'wing'") && strstr(f.msg, needle),
                  "unclear error: %s", f.msg);
    ck_assert_msg(waited < EVAL_TIMEOUT + 2.0, "the failure took %.2f s", waited);
    fprintf(stderr, "engine %s mid-solve: solve failed after %.2f s: %s\n",
            sig == SIGSTOP ? "SIGSTOP" : "SIGKILL", waited, f.msg);
    esg_client_on_notify(cl, NULL, NULL);
    kill_child(s.engine);
    /* Another client is served meanwhile, and the session solves again once
       an engine is back (re-registering the surface). */
    char sfile2[512];
    tmp_path(sfile2, sizeof sfile2, "back.session");
    const char *extra2[] = {"--as", "remote", "--session", sid, "--token", tok, NULL};
    pid_t back = start_engine(extra2, sfile2, "engine-back.log");
    cJSON *res = call_ok(cl, "solve", NULL);
    ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(res, "converged")));
    cJSON_Delete(res);
    kill_child(back);
    esg_client_destroy(&cl);
    cJSON_Delete(root);
}

START_TEST(engine_sigstop_mid_solve)
{
    engine_signal_case(SIGSTOP, "did not answer");
}
END_TEST

START_TEST(engine_sigkill_mid_solve)
{
    /* Killed: either the ROUTER finds it gone at once, or the call in
       flight times out. */
    engine_signal_case(SIGKILL, "");
}
END_TEST

/* An engine closes its socket after answering 3 evals, mid-solve; the solve
   fails within the deadline. A peer that comes with the engine's routing id
   but no proof is no engine of the session: it gets no eval and the next
   solve fails at once (before, ROUTER_HANDOVER gave it the surface and the
   solve converged on its geometry). An engine that resumes the session with
   the token and defines the surface again serves the next solve. */
START_TEST(engine_closes_mid_solve)
{
    start_daemon(NULL);
    esg_case_t *c = NULL;
    esg_surface_t *surf = t2_surface(&c);
    cJSON *root = case_with_dims("examples/t2-p1.json", 65, 33);
    esg_client_t *cl = connect_to(ep_ipc);
    char sid[64], tok[64];
    open_session(cl, sid, tok);
    eng_t *e = calloc(1, sizeof *e);
    e->rid = "cad-engine-1";
    e->define = 1;
    e->close_after = 3;
    eng_start(e, ep_tcp, sid, tok, surf);
    send_case(cl, root);
    double t0 = esg_rpc_now();
    call_err(cl, "solve", NULL, ESG_RPC_ENGINE, "remote surface 'wing'");
    double dt = esg_rpc_now() - t0;
    ck_assert_msg(e->closed, "the engine did not close");
    ck_assert_msg(dt < EVAL_TIMEOUT + 3.0, "the failure took %.2f s", dt);
    pthread_join(e->th, NULL);
    /* The same routing id, without the token: not the session's engine. */
    eng_t *imp = calloc(1, sizeof *imp);
    imp->rid = "cad-engine-1";
    eng_start(imp, ep_tcp, NULL, NULL, surf);
    call_err(cl, "solve", NULL, ESG_RPC_ENGINE, "no engine connection serves it");
    ck_assert_int_eq(imp->calls, 0);
    eng_stop(imp);
    /* Back with the proof: resume with the token, define the surface again. */
    eng_t *back = calloc(1, sizeof *back);
    back->rid = "cad-engine-2";
    back->define = 1;
    eng_start(back, ep_tcp, sid, tok, surf);
    cJSON *res = call_ok(cl, "solve", NULL);
    ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(res, "converged")));
    ck_assert_int_gt(back->calls, 0);
    fprintf(stderr, "engine closed mid-solve: failed after %.2f s; impostor with its routing id: "
                    "%d evals; back with the token: %d evals\n",
            dt, (int)imp->calls, (int)back->calls);
    cJSON_Delete(res);
    eng_stop(back);
    free(back);
    free(imp);
    free(e);
    esg_client_destroy(&cl);
    cJSON_Delete(root);
    esg_case_destroy(&c);
}
END_TEST

/* ================================================================== */
/* A client that vanishes mid-solve                                    */

static void vanish_case(int progress)
{
    start_daemon(NULL);
    esg_case_t *c = NULL;
    esg_surface_t *surf = t2_surface(&c);
    cJSON *root = case_with_dims("examples/t2-p1.json", 65, 33);
    esg_client_t *cl = connect_to(ep_ipc);
    char sid[64], tok[64];
    open_session(cl, sid, tok);
    eng_t *e = calloc(1, sizeof *e);
    e->define = 1;
    e->delay_ms = 150;   /* a slow CAD kernel: the solve takes seconds */
    eng_start(e, ep_tcp, sid, tok, surf);
    send_case(cl, root);
    double before = stat_of(cl, "orphan_cancels");
    /* The vanishing client: a raw DEALER of its own, on tcp. */
    void *ctx = zmq_ctx_new();
    void *d = zmq_socket(ctx, ZMQ_DEALER);
    int linger = 0, tmo = 10000;
    zmq_setsockopt(d, ZMQ_LINGER, &linger, sizeof linger);
    zmq_setsockopt(d, ZMQ_RCVTIMEO, &tmo, sizeof tmo);
    ck_assert_int_eq(zmq_connect(d, ep_tcp), 0);
    char msg[512], buf[4096];
    const char *hello = "{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":\"hello\","
                        "\"params\":{\"protocol\":\"esg/1.0\"}}";
    ck_assert_int_ge(zmq_send(d, hello, strlen(hello), 0), 0);
    ck_assert_int_ge(zmq_recv(d, buf, sizeof buf, 0), 0);
    snprintf(msg, sizeof msg,
             "{\"jsonrpc\":\"2.0\",\"id\":2,\"method\":\"session.resume\","
             "\"params\":{\"session\":\"%s\",\"token\":\"%s\"}}",
             sid, tok);
    ck_assert_int_ge(zmq_send(d, msg, strlen(msg), 0), 0);
    ck_assert_int_ge(zmq_recv(d, buf, sizeof buf, 0), 0);
    snprintf(msg, sizeof msg,
             "{\"jsonrpc\":\"2.0\",\"id\":3,\"method\":\"solve\",\"params\":{\"progress\":%s}}",
             progress ? "true" : "false");
    ck_assert_int_ge(zmq_send(d, msg, strlen(msg), 0), 0);
    double end = esg_rpc_now() + 20;
    if (progress) {
        int len = zmq_recv(d, buf, sizeof buf - 1, 0);
        ck_assert_msg(len > 0, "no progress notification");
        buf[len] = '\0';
        ck_assert_msg(strstr(buf, "\"progress\""), "not progress: %s", buf);
    } else {
        while (e->calls < 3 && esg_rpc_now() < end)
            usleep(10000);
        ck_assert_int_ge(e->calls, 3);
    }
    /* Vanish: the socket closes without a word. */
    zmq_close(d);
    zmq_ctx_term(ctx);
    double t_gone = esg_rpc_now();
    /* The job is cancelled and freed: status shows no job, nothing runs. */
    cJSON *s = NULL;
    int freed = 0;
    while (!freed && esg_rpc_now() < end) {
        cJSON *st = call_ok(cl, "status", NULL);
        s = cJSON_GetObjectItemCaseSensitive(st, "session");
        freed = cJSON_IsNull(cJSON_GetObjectItemCaseSensitive(s, "job")) &&
                esg_client_num(st, "jobs_running") == 0 && esg_client_num(st, "jobs_queued") == 0;
        cJSON_Delete(st);
        if (!freed)
            usleep(50000);
    }
    double dt = esg_rpc_now() - t_gone;
    ck_assert_msg(freed, "the vanished client's job still runs");
    ck_assert_double_eq(stat_of(cl, "orphan_cancels"), before + 1);
    /* A solve at 150 ms per eval takes far longer than this: it was cut. */
    int calls = e->calls;
    usleep(600000);
    ck_assert_int_le(e->calls, calls + 1);
    ck_assert_double_ge(stat_of(cl, "solves_failed"), 1);
    fprintf(stderr, "client vanished (progress %s): job cancelled and freed %.2f s later, "
                    "after %d evals\n",
            progress ? "on" : "off", dt, calls);
    /* The session is intact and solves again. */
    e->delay_ms = 0;
    cJSON *res = call_ok(cl, "solve", NULL);
    ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(res, "converged")));
    cJSON_Delete(res);
    eng_stop(e);
    free(e);
    esg_client_destroy(&cl);
    cJSON_Delete(root);
    esg_case_destroy(&c);
}

START_TEST(client_vanishes_mid_solve)
{
    vanish_case(1);
}
END_TEST

START_TEST(client_vanishes_mid_solve_no_progress)
{
    /* No progress to fail on: the socket monitor's disconnect does it. */
    vanish_case(0);
}
END_TEST

/* ================================================================== */
/* Sessions                                                            */

START_TEST(session_resume_after_reconnect)
{
    start_daemon(NULL);
    cJSON *root = read_case("examples/t0.json");
    char sid[64], tok[64];
    esg_client_t *a = solved_session(ep_ipc, root, sid, tok);
    size_t n1 = 0;
    double *g1 = get_grid(a, "plane", &n1);
    cJSON *s1 = session_status(a);
    esg_client_destroy(&a);
    /* A new connection, on the other transport, resumes with id + token. */
    esg_client_t *b = connect_to(ep_tcp);
    call_err(b, "grid.get", parse("{\"patch\":\"plane\"}"), ESG_RPC_NO_SESSION, NULL);
    cJSON *r = call_ok(b, "session.resume", resume_params(sid, tok));
    ck_assert_str_eq(esg_client_str(r, "session"), sid);
    ck_assert(cJSON_IsFalse(cJSON_GetObjectItemCaseSensitive(r, "busy")));
    cJSON_Delete(r);
    cJSON *s2 = session_status(b);
    ck_assert(cJSON_Compare(s1, s2, 1));
    size_t n2 = 0;
    double *g2 = get_grid(b, "plane", &n2);
    ck_assert_uint_eq(n1, n2);
    ck_assert_int_eq(memcmp(g1, g2, n1 * sizeof *g1), 0);
    /* And it can change the session's objects: a warm re-solve. */
    cJSON *res = call_ok(b, "solve", NULL);
    ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(res, "warm")));
    cJSON_Delete(res);
    free(g1);
    free(g2);
    cJSON_Delete(s1);
    cJSON_Delete(s2);
    esg_client_destroy(&b);
    cJSON_Delete(root);
}
END_TEST

START_TEST(session_isolation_without_token)
{
    start_daemon(NULL);
    cJSON *root = read_case("examples/t0.json");
    char sid[64], tok[64];
    esg_client_t *a = solved_session(ep_ipc, root, sid, tok);
    esg_client_t *b = connect_to(ep_tcp);
    /* No session: nothing of a's can be read or changed. */
    call_err(b, "grid.get", parse("{\"patch\":\"plane\"}"), ESG_RPC_NO_SESSION, NULL);
    call_err(b, "patch.delete", parse("{\"name\":\"plane\"}"), ESG_RPC_NO_SESSION, NULL);
    call_err(b, "cancel", NULL, ESG_RPC_NO_SESSION, NULL);
    /* Wrong, truncated, case-changed or empty tokens; an unknown id. */
    char bad[64];
    snprintf(bad, sizeof bad, "%s", tok);
    bad[0] = bad[0] == 'a' ? 'b' : 'a';
    const char *toks[] = {bad, "00", "x"};
    for (size_t k = 0; k < 3; k++)
        call_err(b, "session.resume", resume_params(sid, toks[k]), ESG_RPC_NO_SESSION, NULL);
    char upper[64];
    snprintf(upper, sizeof upper, "%s", tok);
    for (char *p = upper; *p; p++)
        if (*p >= 'a' && *p <= 'f')
            *p = (char)(*p - 'a' + 'A');
    if (strcmp(upper, tok))
        call_err(b, "session.resume", resume_params(sid, upper), ESG_RPC_NO_SESSION, NULL);
    call_err(b, "session.resume", resume_params("s999", tok), ESG_RPC_NO_SESSION, NULL);
    call_err(b, "session.resume", parse("{\"session\":\"s1\"}"), ESG_RPC_INVALID_PARAMS, NULL);
    /* Its own session sees none of a's objects, even by name. */
    char sid2[64], tok2[64];
    open_session(b, sid2, tok2);
    ck_assert_str_ne(sid, sid2);
    call_err(b, "grid.get", parse("{\"patch\":\"plane\"}"), ESG_RPC_NOT_FOUND, NULL);
    call_err(b, "patch.delete", parse("{\"name\":\"plane\"}"), ESG_RPC_NOT_FOUND, NULL);
    call_err(b, "surface.delete", parse("{\"name\":\"plane\"}"), ESG_RPC_NOT_FOUND, NULL);
    cJSON *sb = session_status(b);
    ck_assert_int_eq(cJSON_GetArraySize(cJSON_GetObjectItemCaseSensitive(sb, "patches")), 0);
    cJSON_Delete(sb);
    /* a's objects are untouched. */
    cJSON *sa = session_status(a);
    ck_assert_int_eq(cJSON_GetArraySize(cJSON_GetObjectItemCaseSensitive(sa, "patches")), 1);
    cJSON_Delete(sa);
    size_t n = 0;
    free(get_grid(a, "plane", &n));
    ck_assert_uint_gt(n, 0);
    esg_client_destroy(&a);
    esg_client_destroy(&b);
    cJSON_Delete(root);
}
END_TEST

START_TEST(session_idle_expiry)
{
    const char *extra[] = {"--session-idle", "1", NULL};
    start_daemon(extra);
    esg_client_t *a = connect_to(ep_ipc);
    const cJSON *lim = cJSON_GetObjectItemCaseSensitive(esg_client_hello(a), "limits");
    ck_assert_double_eq(esg_client_num(lim, "session_idle"), 1);
    char s1[64], t1[64], s2[64], t2[64];
    open_session(a, s1, t1);
    esg_client_t *b = connect_to(ep_ipc);
    open_session(b, s2, t2);
    cJSON_Delete(call_ok(b, "surface.define", parse("{\"surface\":{\"name\":\"p\",\"kind\":"
                                                    "\"builtin\",\"builtin\":\"plane\"}}")));
    /* b stays busy with requests; a's session is left idle. */
    double end = esg_rpc_now() + 2.5;
    while (esg_rpc_now() < end) {
        cJSON_Delete(call_ok(b, "status", NULL));
        usleep(200000);
    }
    call_err(a, "status", NULL, 0, NULL);   /* a still connected; status needs no session */
    esg_client_t *c = connect_to(ep_tcp);
    call_err(c, "session.resume", resume_params(s1, t1), ESG_RPC_NO_SESSION, NULL);
    resume_session(c, s2, t2);
    cJSON *st = session_status(c);
    ck_assert_int_eq(cJSON_GetArraySize(cJSON_GetObjectItemCaseSensitive(st, "surfaces")), 1);
    cJSON_Delete(st);
    ck_assert_double_ge(stat_of(c, "sessions_expired"), 1);
    /* The expired session's connection gets NO_SESSION, not a crash. */
    call_err(a, "surface.delete", parse("{\"name\":\"p\"}"), ESG_RPC_NO_SESSION, NULL);
    esg_client_destroy(&a);
    esg_client_destroy(&b);
    esg_client_destroy(&c);
}
END_TEST

/* ================================================================== */
/* Per-call timeouts and the limits hello reports                      */

START_TEST(solve_timeout_and_limits)
{
    const char *extra[] = {"--solve-timeout", "1", "--max-frames", "77", "--max-patch-nodes",
                           "5000", "--max-session-nodes", "9000", "--max-lattice-nodes", "4000",
                           "--max-sessions", "12", "--max-queue", "5", "--session-idle", "600",
                           "--handshake-ms", "3000", "--max-frame-bytes", "1048576", NULL};
    start_daemon(extra);
    esg_client_t *cl = connect_to(ep_ipc);
    const cJSON *lim = cJSON_GetObjectItemCaseSensitive(esg_client_hello(cl), "limits");
    struct {
        const char *key;
        double v;
    } want[] = {{"max_frame_bytes", 1048576}, {"max_frames", 77},       {"max_patch_nodes", 5000},
                {"max_session_nodes", 9000},  {"max_lattice_nodes", 4000}, {"max_sessions", 12},
                {"max_queue", 5},             {"threads", 2},           {"max_concurrent_solves", 2},
                {"eval_timeout", EVAL_TIMEOUT}, {"solve_timeout", 1},   {"session_idle", 600},
                {"handshake_ms", 3000},       {"heartbeat_ms", 500},    {"heartbeat_timeout_ms", 1500}};
    for (size_t k = 0; k < sizeof want / sizeof want[0]; k++)
        ck_assert_msg(esg_client_num(lim, want[k].key) == want[k].v, "limits.%s = %g, not %g",
                      want[k].key, esg_client_num(lim, want[k].key), want[k].v);
    ck_assert(cJSON_IsNumber(cJSON_GetObjectItemCaseSensitive(lim, "eval_batch_max")));
    ck_assert(cJSON_IsNumber(cJSON_GetObjectItemCaseSensitive(lim, "max_connections")));
    ck_assert_str_eq(esg_client_str(esg_client_hello(cl), "security"), "none");
    /* A solve that would take far longer is cut at --solve-timeout. */
    esg_case_t *c = NULL;
    esg_surface_t *surf = t2_surface(&c);
    char sid[64], tok[64];
    open_session(cl, sid, tok);
    eng_t *e = calloc(1, sizeof *e);
    e->define = 1;
    e->delay_ms = 250;
    eng_start(e, ep_tcp, sid, tok, surf);
    cJSON *root = case_with_dims("examples/t2-p1.json", 33, 17);
    send_case(cl, root);
    double t0 = esg_rpc_now();
    call_err(cl, "solve", NULL, ESG_RPC_TIMEOUT, "--solve-timeout");
    double dt = esg_rpc_now() - t0;
    ck_assert_msg(dt < 1.0 + 0.25 * 3 + 1.0, "the timeout took %.2f s", dt);
    ck_assert_double_ge(stat_of(cl, "timeouts"), 1);
    fprintf(stderr, "solve timeout 1 s: answered -32017 after %.2f s\n", dt);
    eng_stop(e);
    free(e);
    cJSON_Delete(root);
    esg_case_destroy(&c);
    esg_client_destroy(&cl);
}
END_TEST

/* ================================================================== */
/* kill -9 and restart with --state-dir                                */

START_TEST(kill9_restart_restores_state)
{
    char sdir[512], arg[600];
    tmp_path(sdir, sizeof sdir, "state");
    snprintf(arg, sizeof arg, "%s", sdir);
    const char *extra[] = {"--state-dir", arg, NULL};
    start_daemon(extra);
    /* Session 1: a lattice streamed by esg-engine, the T2 wing on it, solved. */
    char sfile[512], sid1[64], tok1[64];
    tmp_path(sfile, sizeof sfile, "lat.session");
    const char *lx[] = {"--as", "lattice", "--lattice", "41x21", NULL};
    pid_t eng = start_engine(lx, sfile, "engine-lat.log");
    cJSON *t2 = case_with_dims("examples/t2-p1.json", 33, 17);
    esg_client_t *a = connect_to(ep_ipc);
    resume_from_file(a, sfile, sid1, tok1);
    send_case(a, t2);
    cJSON_Delete(call_ok(a, "solve", NULL));
    /* Session 2: builtin, two patches, a shared edge (accepted after the
       solve), and a lattice still being streamed (two rows of three). */
    cJSON *t0 = read_case("examples/t0.json");
    char sid2[64], tok2[64];
    esg_client_t *b = solved_session(ep_tcp, t0, sid2, tok2);
    cJSON *p2 = cJSON_Duplicate(
        cJSON_GetArrayItem(cJSON_GetObjectItemCaseSensitive(t0, "patches"), 0), 1);
    cJSON_ReplaceItemInObjectCaseSensitive(p2, "name", cJSON_CreateString("plane2"));
    cJSON *pp = cJSON_CreateObject();
    cJSON_AddItemToObject(pp, "patch", p2);
    cJSON_Delete(call_ok(b, "patch.define", pp));
    cJSON_Delete(call_ok(b, "edge.share",
                         parse("{\"a\":{\"patch\":\"plane\",\"edge\":\"imax\"},"
                               "\"b\":{\"patch\":\"plane2\",\"edge\":\"imin\"},"
                               "\"weights\":[0.25,0.75]}")));
    cJSON_Delete(call_ok(b, "surface.define",
                         parse("{\"surface\":{\"name\":\"lat\",\"kind\":\"lattice\","
                               "\"u\":[0,0.5,1],\"v\":[0,0.5,1]}}")));
    char rows[4096] = "{\"name\":\"lat\",\"j0\":0,\"rows\":[";
    for (int k = 0; k < 6; k++) {
        int i = k % 3, j = k / 3;
        char node[256];
        snprintf(node, sizeof node, "%s[%g,%g,0, 1,0,0, 0,1,0, 0,0,0]", k ? "," : "", 0.5 * i,
                 0.5 * j);
        strcat(rows, node);
    }
    strcat(rows, "]}");
    cJSON_Delete(call_ok(b, "surface.stream", parse(rows)));
    /* Session 3: T4, whose folds the untangling stage removed (the report's
       solver.untangle block must survive the restart too). */
    cJSON *t4 = read_case("examples/t4.json");
    char sid4[64], tok4[64];
    esg_client_t *f = solved_session(ep_ipc, t4, sid4, tok4);
    cJSON *rep4 = call_ok(f, "grid.get", parse("{\"format\":\"report\"}"));
    ck_assert(cJSON_IsObject(cJSON_GetObjectItemCaseSensitive(
        cJSON_GetObjectItemCaseSensitive(rep4, "solver"), "untangle")));
    /* What was acknowledged. */
    cJSON *st1 = session_status(a), *st2 = session_status(b);
    size_t na = 0, nb = 0;
    double *ga = get_grid(a, "wing", &na), *gb = get_grid(b, "plane", &nb);
    cJSON *rep1 = call_ok(a, "grid.get", parse("{\"format\":\"report\"}"));
    /* kill -9: no chance to flush anything. */
    kill(daemon_pid, SIGKILL);
    ck_assert_int_ne(wait_exit(daemon_pid, 10), -1);
    daemon_pid = 0;
    kill_child(eng);
    esg_client_destroy(&a);
    esg_client_destroy(&b);
    esg_client_destroy(&f);
    start_daemon(extra);
    esg_client_t *c = connect_to(ep_ipc);
    ck_assert_double_eq(stat_of(c, "sessions_restored"), 3);
    resume_session(c, sid1, tok1);
    cJSON *r1 = session_status(c);
    ck_assert_msg(cJSON_Compare(st1, r1, 1), "session 1 differs after the restart");
    size_t n = 0;
    double *g = get_grid(c, "wing", &n);
    ck_assert_uint_eq(n, na);
    ck_assert_int_eq(memcmp(g, ga, n * sizeof *g), 0);
    free(g);
    cJSON *rep2 = call_ok(c, "grid.get", parse("{\"format\":\"report\"}"));
    for (const cJSON *x = rep1->child; x; x = x->next) {
        const cJSON *y = cJSON_GetObjectItemCaseSensitive(rep2, x->string);
        if (!cJSON_Compare(x, y, 1)) {
            char *x1 = cJSON_PrintUnformatted(x), *x2 = cJSON_PrintUnformatted(y);
            fprintf(stderr, "report.%s differs: %.300s\n  vs %.300s\n", x->string, x1, x2);
            free(x1);
            free(x2);
        }
    }
    ck_assert_msg(cJSON_Compare(rep1, rep2, 1), "the report differs after the restart");
    /* The restored lattice still serves a solve (warm, from the grid). */
    cJSON *res = call_ok(c, "solve", NULL);
    ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(res, "converged")));
    ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(res, "warm")));
    ck_assert_int_le((int)esg_client_num(res, "iterations"), 1);
    cJSON_Delete(res);
    esg_client_t *d = connect_to(ep_tcp);
    resume_session(d, sid2, tok2);
    cJSON *r2 = session_status(d);
    ck_assert_msg(cJSON_Compare(st2, r2, 1), "session 2 differs after the restart");
    g = get_grid(d, "plane", &n);
    ck_assert_uint_eq(n, nb);
    ck_assert_int_eq(memcmp(g, gb, n * sizeof *g), 0);
    free(g);
    esg_client_t *h = connect_to(ep_ipc);
    resume_session(h, sid4, tok4);
    cJSON *rep4b = call_ok(h, "grid.get", parse("{\"format\":\"report\"}"));
    ck_assert_msg(cJSON_Compare(rep4, rep4b, 1), "T4's report differs after the restart");
    cJSON_Delete(rep4);
    cJSON_Delete(rep4b);
    cJSON_Delete(t4);
    esg_client_destroy(&h);
    /* The half-streamed lattice: the third row completes it. */
    cJSON_Delete(call_ok(d, "surface.stream",
                         parse("{\"name\":\"lat\",\"j0\":2,\"rows\":["
                               "[0,1,0, 1,0,0, 0,1,0, 0,0,0],[0.5,1,0, 1,0,0, 0,1,0, 0,0,0],"
                               "[1,1,0, 1,0,0, 0,1,0, 0,0,0]]}")));
    cJSON_Delete(call_ok(d, "surface.commit", parse("{\"name\":\"lat\"}")));
    /* A new session gets a fresh id. */
    esg_client_t *e = connect_to(ep_tcp);
    char sid3[64], tok3[64];
    open_session(e, sid3, tok3);
    ck_assert_str_ne(sid3, sid1);
    ck_assert_str_ne(sid3, sid2);
    /* A closed session's state goes away with it. */
    cJSON_Delete(call_ok(e, "session.close", NULL));
    char gone[700];
    snprintf(gone, sizeof gone, "%s/%s", sdir, sid3);
    ck_assert_int_ne(access(gone, F_OK), 0);
    fprintf(stderr, "kill -9 + restart: 3 sessions, %zu + %zu grid values, reports (T4's "
                    "untangle block too) and statuses identical\n",
            na, nb);
    free(ga);
    free(gb);
    cJSON_Delete(st1);
    cJSON_Delete(st2);
    cJSON_Delete(r1);
    cJSON_Delete(r2);
    cJSON_Delete(rep1);
    cJSON_Delete(rep2);
    cJSON_Delete(t0);
    cJSON_Delete(t2);
    esg_client_destroy(&c);
    esg_client_destroy(&d);
    esg_client_destroy(&e);
}
END_TEST

/* Every difference between two JSON values, by path ("solver.linear",
   "history[3].omega"), printed (the first 20); returns their number. */
static int json_diff(const cJSON *a, const cJSON *b, const char *path)
{
    static int printed;
    if (!path[0])
        printed = 0;
    char sub[512];
    if (cJSON_IsObject(a) && cJSON_IsObject(b)) {
        int n = 0;
        for (const cJSON *x = a->child; x; x = x->next) {
            snprintf(sub, sizeof sub, "%s%s%s", path, path[0] ? "." : "", x->string);
            n += json_diff(x, cJSON_GetObjectItemCaseSensitive(b, x->string), sub);
        }
        for (const cJSON *y = b->child; y; y = y->next)
            if (!cJSON_GetObjectItemCaseSensitive(a, y->string)) {
                snprintf(sub, sizeof sub, "%s%s%s", path, path[0] ? "." : "", y->string);
                n += json_diff(NULL, y, sub);
            }
        return n;
    }
    if (cJSON_IsArray(a) && cJSON_IsArray(b) && cJSON_GetArraySize(a) == cJSON_GetArraySize(b)) {
        int n = 0, k = 0;
        for (const cJSON *x = a->child, *y = b->child; x; x = x->next, y = y->next, k++) {
            snprintf(sub, sizeof sub, "%s[%d]", path, k);
            n += json_diff(x, y, sub);
        }
        return n;
    }
    if (a && b && cJSON_Compare(a, b, 1))
        return 0;
    if (printed++ < 20) {
        char *x1 = a ? cJSON_PrintUnformatted(a) : NULL, *x2 = b ? cJSON_PrintUnformatted(b) : NULL;
        fprintf(stderr, "  %s: %.120s before, %.120s after\n", path, x1 ? x1 : "(absent)",
                x2 ? x2 : "(absent)");
        free(x1);
        free(x2);
    }
    return 1;
}

/* The acceptance test: T0 solved with the Krylov solver and T5
   with automatic control, through a daemon with --state-dir; SIGKILL; a
   restart; the WHOLE grid.get report of each compared field by field. */
START_TEST(kill9_restart_keeps_every_report_field)
{
    char sdir[512];
    tmp_path(sdir, sizeof sdir, "state");
    const char *extra[] = {"--state-dir", sdir, NULL};
    start_daemon(extra);
    cJSON *t0 = read_case("examples/t0.json");
    cJSON *solver0 = cJSON_GetObjectItemCaseSensitive(t0, "solver");
    cJSON_DeleteItemFromObjectCaseSensitive(solver0, "linear");
    ck_assert_ptr_nonnull(cJSON_AddStringToObject(solver0, "linear", "krylov"));
    cJSON *t5 = read_case("examples/t5.json");
    char sid[2][64], tok[2][64];
    esg_client_t *cl[2] = {connect_to(ep_ipc), connect_to(ep_tcp)};
    const cJSON *cases[2] = {t0, t5};
    for (int k = 0; k < 2; k++) {
        open_session(cl[k], sid[k], tok[k]);
        send_case(cl[k], cases[k]);
        cJSON *sp = cJSON_CreateObject();
        cJSON_AddItemToObject(sp, "solver",
                              cJSON_Duplicate(cJSON_GetObjectItemCaseSensitive(cases[k], "solver"), 1));
        cJSON *res = call_ok(cl[k], "solve", sp);
        ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(res, "converged")));
        cJSON_Delete(res);
    }
    esg_client_t *a = cl[0], *b = cl[1];
    cJSON *before[2] = {call_ok(a, "grid.get", parse("{\"format\":\"report\"}")),
                        call_ok(b, "grid.get", parse("{\"format\":\"report\"}"))};
    /* The fields a restart used to lose are there to lose. */
    const cJSON *sv0 = cJSON_GetObjectItemCaseSensitive(before[0], "solver");
    ck_assert_str_eq(esg_client_str(sv0, "linear"), "krylov");
    ck_assert_double_gt(esg_client_num(sv0, "krylov_iterations"), 0);
    const cJSON *h5 = cJSON_GetObjectItemCaseSensitive(before[1], "history");
    int unfrozen = 0;
    for (const cJSON *x = h5 ? h5->child : NULL; x; x = x->next)
        unfrozen += !cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(x, "frozen"));
    ck_assert_int_gt(unfrozen, 0);
    kill(daemon_pid, SIGKILL);
    ck_assert_int_ne(wait_exit(daemon_pid, 10), -1);
    daemon_pid = 0;
    esg_client_destroy(&a);
    esg_client_destroy(&b);
    start_daemon(extra);
    esg_client_t *c = connect_to(ep_ipc);
    ck_assert_double_eq(stat_of(c, "sessions_restored"), 2);
    int ndiff = 0;
    for (int k = 0; k < 2; k++) {
        resume_session(c, sid[k], tok[k]);
        cJSON *after = call_ok(c, "grid.get", parse("{\"format\":\"report\"}"));
        fprintf(stderr, "%s report after the restart:\n", k ? "T5 (automatic control)" : "T0 (krylov)");
        int nd = json_diff(before[k], after, "");
        fprintf(stderr, "  %d fields differ\n", nd);
        ndiff += nd;
        cJSON_Delete(after);
        cJSON_Delete(before[k]);
    }
    ck_assert_int_eq(ndiff, 0);
    cJSON_Delete(t0);
    cJSON_Delete(t5);
    esg_client_destroy(&c);
}
END_TEST

/* Write text to dir/name, creating dir. */
static void write_state_file(const char *dir, const char *name, const char *text)
{
    char path[700];
    mkdir(dir, 0700);
    snprintf(path, sizeof path, "%s/%s", dir, name);
    FILE *fp = fopen(path, "w");
    ck_assert_ptr_nonnull(fp);
    ck_assert_int_eq(fputs(text, fp) >= 0, 1);
    ck_assert_int_eq(fclose(fp), 0);
}

/* A state directory from before the one report codec (esg-state/1, the
   result in positional arrays) still restores, with what it held; a
   current one whose result is damaged restores the session without it. */
START_TEST(restart_reads_older_and_damaged_state)
{
    char sdir[512], s7[600], s8[600];
    tmp_path(sdir, sizeof sdir, "state");
    mkdir(sdir, 0700);
    snprintf(s7, sizeof s7, "%s/s7", sdir);
    snprintf(s8, sizeof s8, "%s/s8", sdir);
    write_state_file(s7, "session.json",
                     "{\"format\":\"esg-state/1\",\"id\":\"s7\",\"serial\":7,"
                     "\"token\":\"0123456789abcdef0123456789abcdef\",\"solves\":1,"
                     "\"surfaces\":[],\"patches\":[],\"edges\":[],"
                     "\"last\":{\"converged\":1,\"iterations\":3,\"unknowns\":10,\"nnz\":50,"
                     "\"factorizations\":2,\"levels\":1,\"coarse_iterations\":0,"
                     "\"v\":[0.5,1e-11,0.125,0.25,0.375,0.0625,0.5,1.5],"
                     "\"untangle\":[1,28,0,40,1,0.3],"
                     "\"hist\":[{\"iter\":1,\"frozen\":1,\"chord\":0,\"level\":0,\"lin_its\":0,"
                     "\"v\":[1e-11,0.01,1,0,0.1,0.2,0.3,0.4,0.5,1.4]}]}}");
    write_state_file(s8, "session.json",
                     "{\"format\":\"esg-state/2\",\"id\":\"s8\",\"serial\":8,"
                     "\"token\":\"fedcba9876543210fedcba9876543210\",\"solves\":1,"
                     "\"surfaces\":[],\"patches\":[],\"edges\":[],"
                     "\"last\":{\"converged\":true,\"iterations\":-3}}");
    const char *extra[] = {"--state-dir", sdir, NULL};
    start_daemon(extra);
    esg_client_t *c = connect_to(ep_ipc);
    ck_assert_double_eq(stat_of(c, "sessions_restored"), 2);
    resume_session(c, "s7", "0123456789abcdef0123456789abcdef");
    cJSON *r = call_ok(c, "grid.get", parse("{\"format\":\"report\"}"));
    ck_assert_int_eq((int)esg_client_num(r, "iterations"), 3);
    ck_assert(esg_client_num(r, "residual") == 1e-11);
    const cJSON *tm = cJSON_GetObjectItemCaseSensitive(r, "timing");
    ck_assert(esg_client_num(tm, "linear_solve") == 0.5 && esg_client_num(tm, "total") == 1.5);
    ck_assert(esg_client_num(tm, "factorization") == 0.375 + 0.0625);
    const cJSON *un = cJSON_GetObjectItemCaseSensitive(cJSON_GetObjectItemCaseSensitive(r, "solver"),
                                                       "untangle");
    ck_assert_int_eq((int)esg_client_num(un, "folded_before"), 28);
    ck_assert(esg_client_num(tm, "untangle") == 0.3);
    const cJSON *h = cJSON_GetObjectItemCaseSensitive(r, "history");
    ck_assert_int_eq(cJSON_GetArraySize(h), 1);
    ck_assert(esg_client_num(cJSON_GetArrayItem(h, 0), "elapsed") == 1.4);
    cJSON_Delete(r);
    esg_client_t *d = connect_to(ep_ipc);
    resume_session(d, "s8", "fedcba9876543210fedcba9876543210");
    call_err(d, "grid.get", parse("{\"format\":\"report\"}"), ESG_RPC_NOT_READY, NULL);
    esg_client_destroy(&c);
    esg_client_destroy(&d);
}
END_TEST

/* ================================================================== */
/* CURVE                                                               */

/* A TCP relay on 127.0.0.1 that records every byte it passes. */
typedef struct {
    int lfd;
    int port;
    int target;
    char *rec;
    size_t nrec, caprec;
    atomic_int stop;
    pthread_t th;
} relay_t;

static void *relay_main(void *arg)
{
    relay_t *r = arg;
    struct pollfd lp = {r->lfd, POLLIN, 0};
    while (!r->stop) {
        if (poll(&lp, 1, 50) <= 0)
            continue;
        int a = accept(r->lfd, NULL, NULL);
        if (a < 0)
            continue;
        int b = socket(AF_INET, SOCK_STREAM, 0);
        struct sockaddr_in sa = {.sin_family = AF_INET, .sin_port = htons((uint16_t)r->target)};
        sa.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
        if (connect(b, (struct sockaddr *)&sa, sizeof sa)) {
            close(a);
            close(b);
            continue;
        }
        struct pollfd p[2] = {{a, POLLIN, 0}, {b, POLLIN, 0}};
        int open_ = 1;
        while (open_ && !r->stop) {
            if (poll(p, 2, 50) <= 0)
                continue;
            for (int k = 0; k < 2 && open_; k++) {
                if (!(p[k].revents & (POLLIN | POLLHUP | POLLERR)))
                    continue;
                char buf[65536];
                ssize_t n = read(p[k].fd, buf, sizeof buf);
                if (n <= 0) {
                    open_ = 0;
                    break;
                }
                if (r->nrec + (size_t)n <= r->caprec) {
                    memcpy(r->rec + r->nrec, buf, (size_t)n);
                    r->nrec += (size_t)n;
                }
                if (write(p[1 - k].fd, buf, (size_t)n) != n)
                    open_ = 0;
            }
        }
        close(a);
        close(b);
    }
    return NULL;
}

static void relay_start(relay_t *r, int target)
{
    memset(r, 0, sizeof *r);
    r->target = target;
    r->caprec = (size_t)4 << 20;
    r->rec = malloc(r->caprec);
    r->lfd = socket(AF_INET, SOCK_STREAM, 0);
    struct sockaddr_in sa = {.sin_family = AF_INET, .sin_port = 0};
    sa.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    ck_assert_int_eq(bind(r->lfd, (struct sockaddr *)&sa, sizeof sa), 0);
    ck_assert_int_eq(listen(r->lfd, 4), 0);
    socklen_t len = sizeof sa;
    getsockname(r->lfd, (struct sockaddr *)&sa, &len);
    r->port = ntohs(sa.sin_port);
    ck_assert_int_eq(pthread_create(&r->th, NULL, relay_main, r), 0);
}

static int contains(const char *hay, size_t n, const char *needle)
{
    size_t m = strlen(needle);
    for (size_t k = 0; k + m <= n; k++)
        if (memcmp(hay + k, needle, m) == 0)
            return 1;
    return 0;
}

static void read_key_file(const char *path, char out[41])
{
    FILE *fp = fopen(path, "r");
    ck_assert_ptr_nonnull(fp);
    char line[256];
    out[0] = '\0';
    while (fgets(line, sizeof line, fp))
        if (line[0] != '#' && strlen(line) >= 40) {
            memcpy(out, line, 40);
            out[40] = '\0';
            break;
        }
    fclose(fp);
    ck_assert_uint_eq(strlen(out), 40);
}

#define MARKER "PLAINTEXT-MARKER-7f3a9"

/* Connect through the relay, say hello as MARKER, open a session with a
   surface named MARKER; 1 when the marker showed on the wire. */
static int marker_on_wire(const esg_client_opts_t *o, int port)
{
    relay_t r;
    relay_start(&r, port);
    char ep[64];
    snprintf(ep, sizeof ep, "tcp://127.0.0.1:%d", r.port);
    esg_rpc_fault_t f = {0};
    esg_client_t *cl = esg_client_connect_opts(ep, MARKER, 10, o, &f);
    ck_assert_msg(cl != NULL, "through the relay: %s", f.msg);
    cJSON_Delete(call_ok(cl, "session.open", NULL));
    cJSON_Delete(call_ok(cl, "surface.define",
                         parse("{\"surface\":{\"name\":\"" MARKER "\",\"kind\":\"builtin\","
                               "\"builtin\":\"plane\"}}")));
    cJSON_Delete(call_ok(cl, "status", NULL));
    esg_client_destroy(&cl);
    r.stop = 1;
    pthread_join(r.th, NULL);
    int found = contains(r.rec, r.nrec, MARKER) + (r.nrec > 0 ? 0 : 100);
    close(r.lfd);
    free(r.rec);
    return found;
}

static int tcp_port(const char *ep)
{
    const char *c = strrchr(ep, ':');
    return c ? atoi(c + 1) : -1;
}

START_TEST(curve_allow_list)
{
    /* Keys from esgd keygen: the server's, an allowed client's, a stranger's. */
    char srv[512], good[512], bad[512], allow[512];
    tmp_path(srv, sizeof srv, "server");
    tmp_path(good, sizeof good, "good");
    tmp_path(bad, sizeof bad, "bad");
    tmp_path(allow, sizeof allow, "allow");
    const char *names[] = {srv, good, bad};
    for (int k = 0; k < 3; k++) {
        const char *args[] = {"keygen", names[k], NULL};
        ck_assert_int_eq(run_prog("esgd", args, 10), 0);
    }
    char skey[41], gpub[41], gsec[41], bpub[41], bsec[41], path[600];
    snprintf(path, sizeof path, "%s.pub", srv);
    read_key_file(path, skey);
    snprintf(path, sizeof path, "%s.pub", good);
    read_key_file(path, gpub);
    snprintf(path, sizeof path, "%s.key", good);
    read_key_file(path, gsec);
    snprintf(path, sizeof path, "%s.pub", bad);
    read_key_file(path, bpub);
    snprintf(path, sizeof path, "%s.key", bad);
    read_key_file(path, bsec);
    struct stat sb;
    ck_assert_int_eq(stat(path, &sb), 0);
    ck_assert_int_eq(sb.st_mode & 077, 0);   /* secret keys are private */
    FILE *fp = fopen(allow, "w");
    fprintf(fp, "# clients let in\n\n%s\n", gpub);
    fclose(fp);
    /* Plain text first, as the control of the wire check: the marker shows. */
    start_daemon(NULL);
    ck_assert_int_eq(marker_on_wire(NULL, tcp_port(ep_tcp)), 1);
    ck_assert_int_eq(stop_daemon(), 0);

    char secret[600];
    snprintf(secret, sizeof secret, "%s.key", srv);
    const char *extra[] = {"--curve-secret", secret, "--allow-keys", allow, NULL};
    start_daemon(extra);
    esg_client_opts_t ok = {.curve_server_key = skey, .curve_public = gpub, .curve_secret = gsec};
    esg_rpc_fault_t f = {0};
    esg_client_t *cl = esg_client_connect_opts(ep_tcp, "good", 10, &ok, &f);
    ck_assert_msg(cl != NULL, "the allowed key was refused: %s", f.msg);
    ck_assert_str_eq(esg_client_str(esg_client_hello(cl), "security"), "curve");
    cJSON_Delete(call_ok(cl, "status", NULL));
    /* An unknown key and a plain-text client get nothing. */
    esg_client_opts_t stranger = {.curve_server_key = skey, .curve_public = bpub,
                                  .curve_secret = bsec};
    esg_client_t *x = esg_client_connect_opts(ep_tcp, "bad", 2, &stranger, &f);
    ck_assert_msg(x == NULL, "an unknown key was let in");
    ck_assert_int_eq(f.code, ESG_CLIENT_ETIMEOUT);
    esg_client_opts_t ephemeral = {.curve_server_key = skey};
    x = esg_client_connect_opts(ep_tcp, "ephemeral", 2, &ephemeral, &f);
    ck_assert_msg(x == NULL, "an ephemeral key was let in");
    x = esg_client_connect_opts(ep_tcp, "plain", 2, NULL, &f);
    ck_assert_msg(x == NULL, "a plain-text client was let in");
    x = esg_client_connect_opts(ep_ipc, "plain-ipc", 2, NULL, &f);
    ck_assert_msg(x == NULL, "a plain-text client was let in over ipc");
    /* The allowed client is still served; the payload is unreadable. */
    cJSON_Delete(call_ok(cl, "status", NULL));
    ck_assert_int_eq(marker_on_wire(&ok, tcp_port(ep_tcp)), 0);
    /* The environment route of esg_client_connect (and so of esg, esg-engine). */
    snprintf(path, sizeof path, "%s.pub", srv);
    setenv("ESG_CURVE_SERVER_KEY", path, 1);
    snprintf(path, sizeof path, "%s.key", good);
    setenv("ESG_CURVE_KEY", path, 1);
    esg_client_t *y = esg_client_connect(ep_tcp, "env", 10, &f);
    unsetenv("ESG_CURVE_SERVER_KEY");
    unsetenv("ESG_CURVE_KEY");
    ck_assert_msg(y != NULL, "connect with ESG_CURVE_* failed: %s", f.msg);
    esg_client_destroy(&y);
    fprintf(stderr, "CURVE: allowed key served; unknown key, ephemeral key and plain text "
                    "refused; marker absent on the wire (present without CURVE)\n");
    esg_client_destroy(&cl);
}
END_TEST

START_TEST(curve_options_checked)
{
    char allow[512], secret[512];
    tmp_path(allow, sizeof allow, "allow");
    tmp_path(secret, sizeof secret, "secret");
    FILE *fp = fopen(allow, "w");
    fprintf(fp, "not-a-key\n");
    fclose(fp);
    fp = fopen(secret, "w");
    fprintf(fp, "# empty\n");
    fclose(fp);
    char ready[512];
    tmp_path(ready, sizeof ready, "r");
    const char *a1[] = {"--curve-secret", secret, "--bind", "tcp://127.0.0.1:*", NULL};
    ck_assert_int_eq(run_prog("esgd", a1, 10), 2);   /* --allow-keys missing */
    const char *a2[] = {"--curve-secret", secret, "--allow-keys", allow,
                        "--bind", "tcp://127.0.0.1:*", NULL};
    ck_assert_int_eq(run_prog("esgd", a2, 10), 1);   /* no key in the secret file */
    const char *a3[] = {"keygen", NULL};
    ck_assert_int_eq(run_prog("esgd", a3, 10), 2);
    /* A public key given as the secret refuses to start, saying so: the
       .pub of a pair, and an allowed client's public key. */
    char pair[512], pub[600], log[600], text[65536];
    tmp_path(pair, sizeof pair, "pair");
    const char *kg[] = {"keygen", pair, NULL};
    ck_assert_int_eq(run_prog("esgd", kg, 10), 0);
    snprintf(pub, sizeof pub, "%s.pub", pair);
    fp = fopen(allow, "w");
    char key[41];
    read_key_file(pub, key);
    fprintf(fp, "%s\n", key);
    fclose(fp);
    const char *a4[] = {"--curve-secret", pub, "--allow-keys", allow,
                        "--bind", "tcp://127.0.0.1:*", NULL};
    ck_assert_int_eq(run_prog("esgd", a4, 10), 1);
    fp = fopen(secret, "w");   /* the bare key, without keygen's comment */
    fprintf(fp, "%s\n", key);
    fclose(fp);
    const char *a5[] = {"--curve-secret", secret, "--allow-keys", allow,
                        "--bind", "tcp://127.0.0.1:*", NULL};
    ck_assert_int_eq(run_prog("esgd", a5, 10), 1);
    tmp_path(log, sizeof log, "prog.log");
    fp = fopen(log, "r");
    ck_assert_ptr_nonnull(fp);
    text[fread(text, 1, sizeof text - 1, fp)] = '\0';
    fclose(fp);
    ck_assert_msg(strstr(text, "is a public key") && strstr(text, "given as the server's secret"),
                  "no clear message: %s", text);
}
END_TEST

/* ================================================================== */
/* Identity: what a connection did belongs to that connection          */

typedef struct {
    char skey[41], pub[2][41], sec[2][41];   /* server public; clients A, B */
} keys_t;

/* esgd keygen for the server and clients A and B, both allowed; the daemon
   started with them. */
static void start_curve_daemon(keys_t *k)
{
    char srv[512], cli[2][512], allow[512], path[1100], secret[1100];
    tmp_path(srv, sizeof srv, "server");
    tmp_path(cli[0], sizeof cli[0], "client-a");
    tmp_path(cli[1], sizeof cli[1], "client-b");
    tmp_path(allow, sizeof allow, "allow");
    const char *names[] = {srv, cli[0], cli[1]};
    for (int q = 0; q < 3; q++) {
        const char *args[] = {"keygen", names[q], NULL};
        ck_assert_int_eq(run_prog("esgd", args, 10), 0);
    }
    snprintf(path, sizeof path, "%s.pub", srv);
    read_key_file(path, k->skey);
    for (int q = 0; q < 2; q++) {
        snprintf(path, sizeof path, "%s.pub", cli[q]);
        read_key_file(path, k->pub[q]);
        snprintf(path, sizeof path, "%s.key", cli[q]);
        read_key_file(path, k->sec[q]);
    }
    FILE *fp = fopen(allow, "w");
    fprintf(fp, "%s\n%s\n", k->pub[0], k->pub[1]);
    fclose(fp);
    snprintf(secret, sizeof secret, "%s.key", srv);
    const char *extra[] = {"--curve-secret", secret, "--allow-keys", allow, NULL};
    start_daemon(extra);
}

static esg_client_opts_t peer_opts(const keys_t *k, int who, const char *rid)
{
    esg_client_opts_t o = {.routing_id = rid, .routing_id_len = rid ? strlen(rid) : 0};
    if (k) {
        o.curve_server_key = k->skey;
        o.curve_public = k->pub[who];
        o.curve_secret = k->sec[who];
    }
    return o;
}

/* A connection with routing id rid (and key `who` under CURVE), retried a
   few times: libzmq refuses an id while the connection that had it is
   still being torn down. */
static esg_client_t *connect_as(const char *ep, const keys_t *k, int who, const char *rid)
{
    esg_client_opts_t o = peer_opts(k, who, rid);
    esg_rpc_fault_t f = {0};
    for (int tries = 0; tries < 10; tries++) {
        esg_client_t *cl = esg_client_connect_opts(ep, "test-identity", 2, &o, &f);
        if (cl)
            return cl;
        usleep(100000);
    }
    ck_abort_msg("connect as %s: %s", rid ? rid : "(any)", f.msg);
    return NULL;
}

/* A client's session cannot be taken by another connection presenting its
   routing id: not while it is connected (libzmq ignores the second one:
   ROUTER_HANDOVER is off), not after it left (a new connection starts from
   nothing), and under CURVE not by another allowed key even with the token.
   A chosen routing id with a zero byte first is refused (-32018). */
static void session_takeover_case(int curve)
{
    keys_t keys, *k = curve ? &keys : NULL;
    if (curve)
        start_curve_daemon(&keys);
    else
        start_daemon(NULL);
    const char *ep = curve ? ep_tcp : ep_ipc;
    esg_client_t *victim = connect_as(ep, k, 0, "victim-1");
    char sid[64], tok[64];
    open_session(victim, sid, tok);
    cJSON_Delete(call_ok(victim, "surface.define",
                         parse("{\"surface\":{\"name\":\"s\",\"kind\":\"builtin\","
                               "\"builtin\":\"distorted_plane\"}}")));
    /* While the victim is connected: the impostor is not even answered. */
    esg_client_opts_t o = peer_opts(k, 1, "victim-1");
    esg_rpc_fault_t f = {0};
    esg_client_t *imp = esg_client_connect_opts(ep, "impostor", 2, &o, &f);
    ck_assert_msg(imp == NULL, "a second connection with a live routing id was served");
    cJSON *st = call_ok(victim, "status", NULL);
    ck_assert_ptr_nonnull(cJSON_GetObjectItemCaseSensitive(st, "session"));
    cJSON_Delete(st);
    esg_client_destroy(&victim);
    /* After it left: the routing id brings nothing with it. */
    imp = connect_as(ep, k, curve ? 1 : 0, "victim-1");
    st = call_ok(imp, "status", NULL);
    ck_assert_msg(!cJSON_GetObjectItemCaseSensitive(st, "session"),
                  "a new connection inherited the session of its routing id");
    cJSON_Delete(st);
    call_err(imp, "session.close", NULL, ESG_RPC_NO_SESSION, NULL);
    call_err(imp, "surface.delete", parse("{\"name\":\"s\"}"), ESG_RPC_NO_SESSION, NULL);
    if (curve)   /* another allowed key, with the token: still not its session */
        call_err(imp, "session.resume", resume_params(sid, tok), ESG_RPC_NO_SESSION,
                 "for this key");
    esg_client_destroy(&imp);
    /* The owner comes back with its token: the session is whole. */
    esg_client_t *back = connect_as(ep, k, 0, NULL);
    cJSON_Delete(call_ok(back, "session.resume", resume_params(sid, tok)));
    st = call_ok(back, "status", NULL);
    const cJSON *ss = cJSON_GetObjectItemCaseSensitive(st, "session");
    ck_assert_int_eq(cJSON_GetArraySize(cJSON_GetObjectItemCaseSensitive(ss, "surfaces")), 1);
    cJSON_Delete(st);
    esg_client_destroy(&back);
    /* A chosen routing id with a zero byte first. */
    o = peer_opts(k, 0, NULL);
    o.routing_id = "\0evil";
    o.routing_id_len = 5 + 1;
    esg_client_t *z = esg_client_connect_opts(ep, "zero-id", 5, &o, &f);
    ck_assert_msg(z == NULL && f.code == ESG_RPC_IDENTITY, "a zero-led routing id: %d %s",
                  f.code, f.msg);
    fprintf(stderr, "session takeover (%s): refused while live, nothing inherited after, "
                    "zero-led id refused (%d)\n", curve ? "CURVE" : "plain", f.code);
}

START_TEST(session_takeover_plain)
{
    session_takeover_case(0);
}
END_TEST

START_TEST(session_takeover_curve)
{
    session_takeover_case(1);
}
END_TEST

/* Under CURVE an engine of another allowed key cannot stand in for the
   session's engine: not with its routing id, not with the token. */
START_TEST(engine_takeover_curve)
{
    keys_t k;
    start_curve_daemon(&k);
    esg_case_t *c = NULL;
    esg_surface_t *surf = t2_surface(&c);
    cJSON *root = case_with_dims("examples/t2-p1.json", 33, 17);
    esg_client_t *cl = connect_as(ep_tcp, &k, 0, NULL);
    char sid[64], tok[64];
    open_session(cl, sid, tok);
    eng_t *e = calloc(1, sizeof *e);
    e->rid = "cad-a";
    e->define = 1;
    e->close_after = 3;
    e->keys = peer_opts(&k, 0, NULL);
    eng_start(e, ep_tcp, sid, tok, surf);
    send_case(cl, root);
    call_err(cl, "solve", NULL, ESG_RPC_ENGINE, "remote surface 'wing'");
    pthread_join(e->th, NULL);
    /* Key B with the engine's routing id, and with the token. */
    eng_t *imp = calloc(1, sizeof *imp);
    imp->rid = "cad-a";
    imp->keys = peer_opts(&k, 1, NULL);
    eng_start(imp, ep_tcp, NULL, NULL, surf);
    esg_client_t *b = connect_as(ep_tcp, &k, 1, NULL);
    call_err(b, "session.resume", resume_params(sid, tok), ESG_RPC_NO_SESSION, "for this key");
    call_err(cl, "solve", NULL, ESG_RPC_ENGINE, "no engine connection serves it");
    ck_assert_int_eq(imp->calls, 0);
    eng_stop(imp);
    esg_client_destroy(&b);
    /* Key A's engine back with the token serves it. */
    eng_t *back = calloc(1, sizeof *back);
    back->define = 1;
    back->keys = peer_opts(&k, 0, NULL);
    eng_start(back, ep_tcp, sid, tok, surf);
    cJSON *res = call_ok(cl, "solve", NULL);
    ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(res, "converged")));
    ck_assert_int_gt(back->calls, 0);
    cJSON_Delete(res);
    eng_stop(back);
    fprintf(stderr, "engine takeover (CURVE): key B with the routing id and the token got %d "
                    "evals; key A back: %d\n", (int)imp->calls, (int)back->calls);
    free(back);
    free(imp);
    free(e);
    esg_client_destroy(&cl);
    cJSON_Delete(root);
    esg_case_destroy(&c);
}
END_TEST

/* ================================================================== */
/* Floods                                                              */

static long rss_kb(pid_t pid)
{
    char path[64], line[256];
    snprintf(path, sizeof path, "/proc/%d/status", (int)pid);
    FILE *fp = fopen(path, "r");
    long kb = -1;
    while (fp && fgets(line, sizeof line, fp))
        if (sscanf(line, "VmRSS: %ld kB", &kb) == 1)
            break;
    if (fp)
        fclose(fp);
    return kb;
}

/* 1,100 idle connections on ipc:// against a daemon held to 1024 open
   files (prlimit on its pid, soft and hard): libzmq aborted on EMFILE
   (ipc_listener.cpp) before; now the cap refuses the excess at accept and
   the oldest connections that never said hello are closed, so the daemon
   lives and a new client is served. The idle ones never finish a ZMTP
   handshake (--handshake-ms 60000 keeps them). */
START_TEST(connection_flood)
{
    struct rlimit own;
    ck_assert_int_eq(getrlimit(RLIMIT_NOFILE, &own), 0);
    ck_assert_msg(own.rlim_max >= 1400, "this test needs 1400 open files (hard limit %ld)",
                  (long)own.rlim_max);
    struct rlimit mine = {own.rlim_max, own.rlim_max};
    ck_assert_int_eq(setrlimit(RLIMIT_NOFILE, &mine), 0);
    const char *extra[] = {"--handshake-ms", "60000", NULL};
    start_daemon(extra);
    struct rlimit lim = {1024, 1024};
    ck_assert_int_eq(syscall(SYS_prlimit64, daemon_pid, RLIMIT_NOFILE, &lim, NULL), 0);
    struct sockaddr_un sa = {.sun_family = AF_UNIX};
    ck_assert_uint_lt(strlen(ep_ipc + 6), sizeof sa.sun_path);
    memcpy(sa.sun_path, ep_ipc + 6, strlen(ep_ipc + 6) + 1);
    enum { FLOOD = 1100 };
    int *fd = malloc(FLOOD * sizeof *fd);
    int connected = 0;
    for (int k = 0; k < FLOOD; k++) {
        fd[k] = socket(AF_UNIX, SOCK_STREAM | SOCK_NONBLOCK, 0);
        ck_assert_int_ge(fd[k], 0);
        int ok = 0;
        for (int tries = 0; tries < 200 && !ok; tries++) {   /* a full backlog: EAGAIN */
            ok = connect(fd[k], (struct sockaddr *)&sa, sizeof sa) == 0;
            if (!ok && errno != EAGAIN)
                break;
            if (!ok)
                usleep(2000);
        }
        connected += ok;
    }
    usleep(500000);
    ck_assert_msg(waitpid(daemon_pid, NULL, WNOHANG) == 0, "esgd died under the flood");
    esg_client_t *cl = connect_to(ep_ipc);
    char sid[64], tok[64];
    open_session(cl, sid, tok);
    cJSON *st = call_ok(cl, "stats", NULL);
    double evicted = cJSON_GetNumberValue(cJSON_GetObjectItemCaseSensitive(st, "connections_evicted"));
    double refused = cJSON_GetNumberValue(cJSON_GetObjectItemCaseSensitive(st, "connections_refused"));
    ck_assert_msg(evicted + refused > 0, "1100 connections fit in 1024 files?");
    cJSON_Delete(st);
    char fdir[64];
    snprintf(fdir, sizeof fdir, "/proc/%d/fd", (int)daemon_pid);
    int nfd = 0;
    DIR *d = opendir(fdir);
    for (struct dirent *e; d && (e = readdir(d));)
        nfd += e->d_name[0] != '.';
    if (d)
        closedir(d);
    ck_assert_int_lt(nfd, 1024);
    fprintf(stderr, "flood: %d of %d idle connections connected, %.0f refused at the cap, %.0f "
                    "idle ones closed; esgd alive with %d fds (limit 1024), new client served\n",
            connected, FLOOD, refused, evicted, nfd);
    for (int k = 0; k < FLOOD; k++)
        close(fd[k]);
    free(fd);
    esg_client_destroy(&cl);
    setrlimit(RLIMIT_NOFILE, &own);
}
END_TEST

/* Engine replies (ids "ev:...") from a peer that never said hello and has
   no call outstanding: 100 of 2 MB each. They were passed into a worker's
   inproc pipe and held there (RSS grew by their size, and stayed); now
   they are dropped on arrival. */
START_TEST(replies_before_hello_not_held)
{
    /* Under ASan the daemon's freed memory would sit in the quarantine and
       count in its RSS: none for this daemon (ignored without ASan). */
    const char *asan = getenv("ASAN_OPTIONS");
    char *saved = asan ? strdup(asan) : NULL, opts[1024];
    snprintf(opts, sizeof opts, "%s%squarantine_size_mb=0", asan ? asan : "", asan ? ":" : "");
    setenv("ASAN_OPTIONS", opts, 1);
    start_daemon(NULL);
    if (saved)
        setenv("ASAN_OPTIONS", saved, 1);
    else
        unsetenv("ASAN_OPTIONS");
    free(saved);
    long before = rss_kb(daemon_pid);
    void *ctx = zmq_ctx_new();
    void *d = zmq_socket(ctx, ZMQ_DEALER);
    int linger = 0, hwm = 0;
    zmq_setsockopt(d, ZMQ_LINGER, &linger, sizeof linger);
    zmq_setsockopt(d, ZMQ_SNDHWM, &hwm, sizeof hwm);
    ck_assert_int_eq(zmq_connect(d, ep_ipc), 0);
    enum { N = 100, BYTES = 2 << 20 };
    char *bulk = calloc(1, BYTES);
    for (int k = 0; k < N; k++) {
        char msg[256];
        snprintf(msg, sizeof msg,
                 "{\"jsonrpc\":\"2.0\",\"id\":\"ev:%d:%d\",\"result\":{\"out\":"
                 "{\"frame\":1,\"shape\":[%d,18]}}}",
                 k % 2, k + 1, BYTES / 8 / 18);
        ck_assert_int_ge(zmq_send(d, msg, strlen(msg), ZMQ_SNDMORE), 0);
        ck_assert_int_ge(zmq_send(d, bulk, BYTES, 0), 0);
    }
    /* Then a hello: its answer means every reply before it was read. */
    const char *hello = "{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":\"hello\","
                        "\"params\":{\"protocol\":\"esg/1.0\"}}";
    int tmo = 20000;
    zmq_setsockopt(d, ZMQ_RCVTIMEO, &tmo, sizeof tmo);
    ck_assert_int_ge(zmq_send(d, hello, strlen(hello), 0), 0);
    char buf[4096];
    ck_assert_int_ge(zmq_recv(d, buf, sizeof buf, 0), 0);
    long after = rss_kb(daemon_pid);
    fprintf(stderr, "replies before hello: %d x %d MB sent; esgd RSS %ld -> %ld kB\n", N,
            BYTES >> 20, before, after);
    ck_assert_msg(after - before < 60 * 1024, "esgd RSS grew by %ld kB", after - before);
    esg_client_t *cl = connect_to(ep_ipc);
    cJSON *st = call_ok(cl, "stats", NULL);
    ck_assert_int_eq((int)cJSON_GetNumberValue(cJSON_GetObjectItemCaseSensitive(st, "stray_replies")), N);
    cJSON_Delete(st);
    esg_client_destroy(&cl);
    free(bulk);
    zmq_close(d);
    zmq_ctx_term(ctx);
}
END_TEST

/* ================================================================== */
/* Durability: full disks, damaged files, two daemons                  */

/* A small tmpfs mounted at tmpdir/state (root only); 0 when mounted. The
   tests that need it are only registered when the probe in main mounts
   one (else they are reported as not run, never as passed). */
static int mount_state(char *sdir, size_t n, const char *size)
{
    tmp_path(sdir, n, "state");
    mkdir(sdir, 0700);
    char opt[64];
    snprintf(opt, sizeof opt, "size=%s,mode=0700", size);
    return mount("tmpfs", sdir, "tmpfs", 0, opt);
}

/* Fill the file system of dir: a file written until ENOSPC (bounded by
   the tmpfs size). */
static void fill_disk(const char *dir, char *filler, size_t n)
{
    snprintf(filler, n, "%s/filler", dir);
    int fd = open(filler, O_WRONLY | O_CREAT | O_TRUNC, 0600);
    ck_assert_int_ge(fd, 0);
    static char block[65536];
    for (size_t chunk = sizeof block; chunk >= 1; chunk /= 2)
        for (int k = 0; k < 4096; k++)
            if (write(fd, block, chunk) != (ssize_t)chunk)
                break;
    close(fd);
}

static void restart_daemon(const char *const *extra)
{
    kill(daemon_pid, SIGKILL);
    wait_exit(daemon_pid, 10);
    daemon_pid = 0;
    start_daemon(extra);
}

/* patch.delete on a full disk is answered -32013 and its grid file stays:
   after kill -9 and a restart the patch has its grid, bit for bit (before,
   the file was unlinked first and the grid was gone). */
START_TEST(full_disk_patch_delete)
{
    char sdir[512], filler[600];
    ck_assert_int_eq(mount_state(sdir, sizeof sdir, "4m"), 0);
    const char *extra[] = {"--state-dir", sdir, NULL};
    start_daemon(extra);
    cJSON *t0 = read_case("examples/t0.json");
    char sid[64], tok[64];
    esg_client_t *cl = solved_session(ep_ipc, t0, sid, tok);
    size_t n0 = 0;
    double *g0 = get_grid(cl, "plane", &n0);
    fill_disk(sdir, filler, sizeof filler);
    call_err(cl, "patch.delete", parse("{\"name\":\"plane\"}"), ESG_RPC_IO, NULL);
    esg_client_destroy(&cl);
    restart_daemon(extra);
    unlink(filler);
    cl = connect_to(ep_ipc);
    cJSON_Delete(call_ok(cl, "session.resume", resume_params(sid, tok)));
    size_t n1 = 0;
    double *g1 = get_grid(cl, "plane", &n1);
    ck_assert_uint_eq(n0, n1);
    ck_assert_msg(memcmp(g0, g1, n0 * sizeof *g0) == 0, "the restored grid differs");
    /* With room again the delete is acknowledged, and lasts. */
    cJSON_Delete(call_ok(cl, "patch.delete", parse("{\"name\":\"plane\"}")));
    esg_client_destroy(&cl);
    restart_daemon(extra);
    cl = connect_to(ep_ipc);
    cJSON_Delete(call_ok(cl, "session.resume", resume_params(sid, tok)));
    call_err(cl, "grid.get", parse("{\"patch\":\"plane\"}"), ESG_RPC_NOT_FOUND, NULL);
    fprintf(stderr, "full disk: patch.delete -32013, grid kept (%zu values bit for bit) "
                    "across kill -9\n", n0);
    esg_client_destroy(&cl);
    free(g0);
    free(g1);
    cJSON_Delete(t0);
}
END_TEST

/* One row of the 40 x 3 lattice "lat" (a record of 3.9 kB: more than the
   rest of a tmpfs page). */
static void stream_row(esg_client_t *cl, int j, int expect)
{
    char req[8192];
    int at = snprintf(req, sizeof req, "{\"name\":\"lat\",\"j0\":%d,\"rows\":[", j);
    for (int i = 0; i < 40; i++)
        at += snprintf(req + at, sizeof req - (size_t)at,
                       "%s[%g,%g,0, 1,0,0, 0,1,0, 0,0,0]", i ? "," : "", i / 39.0, 0.5 * j);
    snprintf(req + at, sizeof req - (size_t)at, "]}");
    if (expect)
        call_err(cl, "surface.stream", parse(req), expect, NULL);
    else
        cJSON_Delete(call_ok(cl, "surface.stream", parse(req)));
}

static double lattice_rows(esg_client_t *cl)
{
    cJSON *ss = session_status(cl);
    const cJSON *sf = cJSON_GetArrayItem(cJSON_GetObjectItemCaseSensitive(ss, "surfaces"), 0);
    ck_assert_msg(sf && !strcmp(esg_client_str(sf, "name"), "lat"), "the lattice is gone");
    double r = esg_client_num(sf, "rows_received");
    cJSON_Delete(ss);
    return r;
}

/* A lattice streamed and deleted on a full disk: the refused row does not
   count and leaves no torn record, the refused delete keeps the session
   whole; after kill -9 and a restart the acknowledged row is there, the
   refused one is not, and the lattice completes and commits. Before, the
   refused row counted as received, and the restarted daemon dropped the
   whole session (its lattice files were unlinked first). */
START_TEST(full_disk_lattice)
{
    char sdir[512], filler[600];
    ck_assert_int_eq(mount_state(sdir, sizeof sdir, "2m"), 0);
    const char *extra[] = {"--state-dir", sdir, NULL};
    start_daemon(extra);
    esg_client_t *cl = connect_to(ep_ipc);
    char sid[64], tok[64];
    open_session(cl, sid, tok);
    char def[1024];
    int at = snprintf(def, sizeof def, "{\"surface\":{\"name\":\"lat\",\"kind\":\"lattice\","
                                       "\"v\":[0,0.5,1],\"u\":[");
    for (int i = 0; i < 40; i++)
        at += snprintf(def + at, sizeof def - (size_t)at, "%s%.17g", i ? "," : "", i / 39.0);
    snprintf(def + at, sizeof def - (size_t)at, "]}}");
    cJSON_Delete(call_ok(cl, "surface.define", parse(def)));
    stream_row(cl, 0, 0);
    fill_disk(sdir, filler, sizeof filler);
    stream_row(cl, 1, ESG_RPC_IO);
    ck_assert_int_eq((int)lattice_rows(cl), 1);
    call_err(cl, "surface.delete", parse("{\"name\":\"lat\"}"), ESG_RPC_IO, NULL);
    esg_client_destroy(&cl);
    restart_daemon(extra);
    unlink(filler);
    cl = connect_to(ep_ipc);
    cJSON_Delete(call_ok(cl, "session.resume", resume_params(sid, tok)));
    ck_assert_int_eq((int)lattice_rows(cl), 1);
    stream_row(cl, 1, 0);
    stream_row(cl, 2, 0);
    cJSON_Delete(call_ok(cl, "surface.commit", parse("{\"name\":\"lat\"}")));
    fprintf(stderr, "full disk: lattice row refused (not counted), delete refused; after kill -9 "
                    "the session and its acknowledged row are back, and it commits\n");
    esg_client_destroy(&cl);
}
END_TEST

/* A flipped byte in a stored grid: the file fails its checksum on restore,
   is set aside (.bad) with a warning, and the rest of the session comes
   back (before, the grid was served as it was). A second daemon on the
   same --state-dir refuses to start. */
START_TEST(state_checksums_and_lock)
{
    char sdir[512], arg[600];
    tmp_path(sdir, sizeof sdir, "state");
    snprintf(arg, sizeof arg, "%s", sdir);
    const char *extra[] = {"--state-dir", arg, NULL};
    start_daemon(extra);
    const char *second[] = {"--state-dir", arg, "--bind", "tcp://127.0.0.1:*", NULL};
    ck_assert_int_eq(run_prog("esgd", second, 10), 1);
    char log[600], text[65536] = "";
    tmp_path(log, sizeof log, "prog.log");
    FILE *fp = fopen(log, "r");
    ck_assert_ptr_nonnull(fp);
    text[fread(text, 1, sizeof text - 1, fp)] = '\0';
    fclose(fp);
    ck_assert_msg(strstr(text, "in use by another esgd"), "no message: %s", text);
    cJSON *t0 = read_case("examples/t0.json");
    char sid[64], tok[64];
    esg_client_t *cl = solved_session(ep_ipc, t0, sid, tok);
    esg_client_destroy(&cl);
    ck_assert_int_eq(stop_daemon(), 0);
    char grid[700], bad[720];
    snprintf(grid, sizeof grid, "%s/%s/grid-plane.bin", sdir, sid);
    int fd = open(grid, O_RDWR);
    ck_assert_int_ge(fd, 0);
    unsigned char byte;
    ck_assert_int_eq(pread(fd, &byte, 1, 100), 1);
    byte ^= 0x10;
    ck_assert_int_eq(pwrite(fd, &byte, 1, 100), 1);
    close(fd);
    start_daemon(extra);
    cl = connect_to(ep_ipc);
    cJSON_Delete(call_ok(cl, "session.resume", resume_params(sid, tok)));
    call_err(cl, "grid.get", parse("{\"patch\":\"plane\"}"), ESG_RPC_NOT_READY, NULL);
    cJSON *ss = session_status(cl);
    ck_assert_int_eq(cJSON_GetArraySize(cJSON_GetObjectItemCaseSensitive(ss, "surfaces")), 1);
    ck_assert_int_eq(cJSON_GetArraySize(cJSON_GetObjectItemCaseSensitive(ss, "patches")), 1);
    cJSON_Delete(ss);
    snprintf(bad, sizeof bad, "%s.bad", grid);
    ck_assert_int_eq(access(bad, R_OK), 0);
    cJSON_Delete(call_ok(cl, "solve", NULL));   /* and it solves again */
    fprintf(stderr, "state: second daemon refused; a flipped grid byte set aside, the session "
                    "kept and solved again\n");
    esg_client_destroy(&cl);
    cJSON_Delete(t0);
}
END_TEST

static int tmpfs_ok;   /* main's probe: this machine mounts a tmpfs */

static Suite *fault_suite(void)
{
    Suite *s = suite_create("fault");
    TCase *tc = tcase_create("fault");
    tcase_add_checked_fixture(tc, setup, teardown);
    tcase_set_timeout(tc, 120);
    tcase_add_test(tc, engine_sigstop_mid_solve);
    tcase_add_test(tc, engine_sigkill_mid_solve);
    tcase_add_test(tc, engine_closes_mid_solve);
    tcase_add_test(tc, client_vanishes_mid_solve);
    tcase_add_test(tc, client_vanishes_mid_solve_no_progress);
    tcase_add_test(tc, session_resume_after_reconnect);
    tcase_add_test(tc, session_isolation_without_token);
    tcase_add_test(tc, session_idle_expiry);
    tcase_add_test(tc, solve_timeout_and_limits);
    tcase_add_test(tc, kill9_restart_restores_state);
    tcase_add_test(tc, kill9_restart_keeps_every_report_field);
    tcase_add_test(tc, restart_reads_older_and_damaged_state);
    tcase_add_test(tc, curve_allow_list);
    tcase_add_test(tc, curve_options_checked);
    tcase_add_test(tc, session_takeover_plain);
    tcase_add_test(tc, session_takeover_curve);
    tcase_add_test(tc, engine_takeover_curve);
    tcase_add_test(tc, connection_flood);
    tcase_add_test(tc, replies_before_hello_not_held);
    tcase_add_test(tc, state_checksums_and_lock);
    if (tmpfs_ok) {
        tcase_add_test(tc, full_disk_patch_delete);
        tcase_add_test(tc, full_disk_lattice);
    }
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    signal(SIGPIPE, SIG_IGN);
    /* The full-disk tests need a small tmpfs (mount(2), as root). */
    char probe[] = "/tmp/esg_tmpfs_probe_XXXXXX";
    if (mkdtemp(probe)) {
        tmpfs_ok = mount("tmpfs", probe, "tmpfs", 0, "size=64k") == 0;
        if (tmpfs_ok)
            umount(probe);
        rmdir(probe);
    }
    if (!tmpfs_ok)
        fprintf(stderr, "\n*** SKIPPED, NOT PASSED: full_disk_patch_delete, full_disk_lattice: "
                        "this machine cannot mount a tmpfs (needs root) ***\n\n");
    SRunner *sr = srunner_create(fault_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
