/* bench_rpc.c: the daemon's figures, measured through the real bin/esgd and
   bin/esg-engine ($ESG_BIN) on 127.0.0.1 and ipc:// in a temporary
   directory. Figures, not a test: nothing here fails on time.
     1. hello round trips (libesgclient and a raw DEALER, tcp and ipc), next
        to a bare ZeroMQ DEALER/ROUTER echo in this process that answers
        with as many bytes as esgd's hello reply: median, p99;
     2. the T2 wing at 129x65 and 257x129 solved through one daemon with its
        surface builtin, remote (binary frames, JSON arrays) and a streamed
        201x101 lattice: wall time of the solve call, interleaved runs,
        medians and ratios to builtin;
     3. warm re-solves at 65x33 after a 1% change of a control parameter
        (automatic control C of the swept wing T3, a manual box of T5):
        iterations and latency, cold vs warm;
     4. multi-surface cases (T9; examples/wing-seam.json when present)
        served by esg-engine as remote and as lattice, against builtin: the
        whole route from the engine's start to the converged grid (corners,
        tracing and point inversions included), eval requests, and the
        distance of the grids to builtin's.
   `bench_rpc RUNS CALLS brep` runs section 4 only.
   Machines are shared and noisy: every comparison is measured side by side
   in one run, rounds interleaved, and quoted as medians. Every child
   process is killed and reaped on every exit path; every wait is bounded. */
#include "esg_json.h"
#include "lib/esg_client.h"
#include "lib/esg_client_case.h"

#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <pthread.h>
#include <signal.h>
#include <spawn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>
#include <zmq.h>

extern char **environ;

#define CALL_TIMEOUT 120.0   /* longest silence a bench call accepts, s */
#define MAX_CHILDREN 8
#define MAX_FILES 32

static char bin_dir[2048], ex_dir[2100];
static char tmpdir[256];
static char ep_ipc[600], ep_tcp[600];
static volatile pid_t children[MAX_CHILDREN];
static char files[MAX_FILES][600];   /* created in tmpdir, removed at exit */
static volatile int nfiles;

/* ---- processes and clean-up ---- */

static void add_file(const char *path)
{
    if (nfiles < MAX_FILES) {
        snprintf(files[nfiles], sizeof files[0], "%s", path);
        nfiles++;
    }
}

static void tmp_path(char *buf, size_t n, const char *name)
{
    snprintf(buf, n, "%s/%s", tmpdir, name);
    add_file(buf);
}

/* Only async-signal-safe calls: also the signal handler's clean-up. */
static void kill_all(void)
{
    for (int k = 0; k < MAX_CHILDREN; k++) {
        pid_t p = children[k];
        if (p > 0) {
            kill(p, SIGKILL);
            waitpid(p, NULL, 0);
            children[k] = 0;
        }
    }
    for (int k = 0; k < nfiles; k++)
        unlink(files[k]);
    if (tmpdir[0])
        rmdir(tmpdir);
}

static void on_signal(int sig)
{
    kill_all();
    _exit(128 + sig);
}

static pid_t spawn(const char *prog, const char *const *args, const char *log)
{
    char path[4096], logpath[600];
    snprintf(path, sizeof path, "%s/%s", bin_dir, prog);
    const char *argv[40];
    int n = 0;
    argv[n++] = path;
    for (int k = 0; args[k] && n < 39; k++)
        argv[n++] = args[k];
    argv[n] = NULL;
    tmp_path(logpath, sizeof logpath, log);
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_addopen(&fa, 1, logpath, O_WRONLY | O_CREAT | O_APPEND, 0644);
    posix_spawn_file_actions_addopen(&fa, 2, logpath, O_WRONLY | O_CREAT | O_APPEND, 0644);
    int slot = -1;
    for (int k = 0; k < MAX_CHILDREN && slot < 0; k++)
        if (children[k] == 0)
            slot = k;
    pid_t pid = -1;
    int rc = slot < 0 ? EAGAIN
                      : posix_spawn(&pid, path, &fa, NULL, (char *const *)argv, environ);
    posix_spawn_file_actions_destroy(&fa);
    if (rc) {
        fprintf(stderr, "bench_rpc: cannot start %s: %s\n", path, strerror(rc));
        return -1;
    }
    children[slot] = pid;
    return pid;
}

static void forget_child(pid_t pid)
{
    for (int k = 0; k < MAX_CHILDREN; k++)
        if (children[k] == pid)
            children[k] = 0;
}

/* Wait up to `timeout` s for pid to exit; its wait status, or -1. */
static int wait_exit(pid_t pid, double timeout)
{
    double end = esg_rpc_now() + timeout;
    for (;;) {
        int st;
        pid_t r = waitpid(pid, &st, WNOHANG);
        if (r == pid) {
            forget_child(pid);
            return st;
        }
        if (r < 0 || esg_rpc_now() > end)
            return -1;
        usleep(5000);
    }
}

/* SIGTERM, `grace` s to exit, then SIGKILL; always reaped. */
static void stop_child(pid_t pid, double grace)
{
    if (pid <= 0)
        return;
    kill(pid, SIGTERM);
    if (wait_exit(pid, grace) == -1) {
        kill(pid, SIGKILL);
        waitpid(pid, NULL, 0);
        forget_child(pid);
    }
}

static int wait_file(const char *path, pid_t pid, double timeout)
{
    double end = esg_rpc_now() + timeout;
    while (esg_rpc_now() < end) {
        if (access(path, R_OK) == 0)
            return 0;
        if (pid > 0 && waitpid(pid, NULL, WNOHANG) == pid) {
            forget_child(pid);
            return -1;   /* it died first */
        }
        usleep(5000);
    }
    return -1;
}

/* Give up: the tail of every log, then the clean-up. */
static void die(const char *what)
{
    fprintf(stderr, "bench_rpc: %s\n", what);
    for (int k = 0; k < nfiles; k++) {
        size_t n = strlen(files[k]);
        FILE *fp = n > 4 && !strcmp(files[k] + n - 4, ".log") ? fopen(files[k], "r") : NULL;
        if (!fp)
            continue;
        char buf[2048];
        fseek(fp, 0, SEEK_END);
        long sz = ftell(fp);
        fseek(fp, sz > (long)sizeof buf - 1 ? sz - (long)sizeof buf + 1 : 0, SEEK_SET);
        size_t got = fread(buf, 1, sizeof buf - 1, fp);
        buf[got] = '\0';
        fclose(fp);
        if (got)
            fprintf(stderr, "---- %s (tail)\n%s\n", files[k], buf);
    }
    kill_all();
    exit(1);
}

/* ---- the daemon ---- */

static pid_t start_daemon(void)
{
    char ready[600], bind_ipc[700], sock[600];
    tmp_path(ready, sizeof ready, "ready");
    tmp_path(sock, sizeof sock, "esgd.sock");
    snprintf(bind_ipc, sizeof bind_ipc, "ipc://%s", sock);
    /* one worker: the solves here run one at a time; the main thread
       forwards evals meanwhile */
    const char *args[] = {"--bind", bind_ipc, "--bind", "tcp://127.0.0.1:*", "--ready-file",
                          ready, "--threads", "1", "--quiet", NULL};
    pid_t pid = spawn("esgd", args, "esgd.log");
    if (pid < 0 || wait_file(ready, pid, 20) != 0)
        die("esgd did not write its ready file");
    FILE *fp = fopen(ready, "r");
    if (!fp || !fgets(ep_ipc, sizeof ep_ipc, fp) || !fgets(ep_tcp, sizeof ep_tcp, fp))
        die("esgd's ready file lacks two endpoints");
    fclose(fp);
    ep_ipc[strcspn(ep_ipc, "\n")] = '\0';
    ep_tcp[strcspn(ep_tcp, "\n")] = '\0';
    return pid;
}

/* ---- clients ---- */

static esg_client_t *connect_to(const char *ep)
{
    esg_rpc_fault_t f = {0};
    esg_client_t *cl = esg_client_connect(ep, "bench_rpc", 10, &f);
    if (!cl) {
        fprintf(stderr, "bench_rpc: connect %s: %s\n", ep, f.msg);
        die("no connection");
    }
    return cl;
}

/* A call that must succeed; the duplicated result (caller frees). */
static cJSON *call_ok(esg_client_t *cl, const char *method, cJSON *params)
{
    esg_rpc_fault_t f = {0};
    esg_msg_t rep;
    if (esg_client_call(cl, method, params, CALL_TIMEOUT, &rep, &f) != 0) {
        fprintf(stderr, "bench_rpc: %s: %s\n", method, f.msg);
        die("a call failed");
    }
    cJSON *r = cJSON_Duplicate(rep.result, 1);
    esg_msg_clear(&rep);
    return r;
}

static cJSON *parse(const char *text)
{
    esg_error_t e = {0};
    cJSON *x = esg_json_parse(text, strlen(text), &e);
    if (!x) {
        fprintf(stderr, "bench_rpc: bad JSON: %s: %s\n", e.msg, text);
        die("bad bench JSON");
    }
    return x;
}

static void resume_from_file(esg_client_t *cl, const char *sfile)
{
    char buf[1024];
    FILE *fp = fopen(sfile, "r");
    size_t n = fp ? fread(buf, 1, sizeof buf - 1, fp) : 0;
    if (fp)
        fclose(fp);
    buf[n] = '\0';
    cJSON *s = parse(buf);
    cJSON *p = cJSON_CreateObject();
    cJSON_AddStringToObject(p, "session", esg_client_str(s, "session"));
    cJSON_AddStringToObject(p, "token", esg_client_str(s, "token"));
    cJSON_Delete(call_ok(cl, "session.resume", p));
    cJSON_Delete(s);
}

/* ---- statistics ---- */

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* The q-quantile (nearest rank) of v[n]; sorts v. */
static double quantile(double *v, size_t n, double q)
{
    qsort(v, n, sizeof *v, cmp_double);
    size_t k = (size_t)ceil(q * (double)n);
    return v[k ? k - 1 : 0];
}

static double median(const double *v, size_t n)
{
    double tmp[64];
    memcpy(tmp, v, n * sizeof *v);
    qsort(tmp, n, sizeof *tmp, cmp_double);
    return n & 1 ? tmp[n / 2] : 0.5 * (tmp[n / 2 - 1] + tmp[n / 2]);
}

/* ================================================================== */
/* 1. hello round trips                                                */

#define HELLO_TEXT "{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":\"hello\",\"params\":{\"protocol\":\"esg/1.0\"}}"

typedef struct {
    void *ctx, *router;
    char ep_tcp[256], ep_ipc[700];
    size_t reply_bytes;   /* the echo answers with this many bytes */
    volatile int stop;
} echo_t;

/* The bare ZeroMQ reference: a ROUTER that answers every message with a
   buffer as long as esgd's hello reply. */
static void *echo_main(void *arg)
{
    echo_t *e = arg;
    char *reply = calloc(e->reply_bytes ? e->reply_bytes : 1, 1);
    zmq_msg_t id, body;
    zmq_msg_init(&id);
    zmq_msg_init(&body);
    while (!e->stop && reply) {
        zmq_pollitem_t it = {e->router, 0, ZMQ_POLLIN, 0};
        if (zmq_poll(&it, 1, 100) <= 0)
            continue;
        if (zmq_msg_recv(&id, e->router, 0) < 0 || zmq_msg_recv(&body, e->router, 0) < 0)
            continue;
        zmq_msg_send(&id, e->router, ZMQ_SNDMORE);
        zmq_send(e->router, reply, e->reply_bytes, 0);
    }
    zmq_msg_close(&id);
    zmq_msg_close(&body);
    free(reply);
    return NULL;
}

typedef struct {
    void *ctx, *sock;
} raw_t;

static raw_t raw_open(const char *ep)
{
    raw_t r = {zmq_ctx_new(), NULL};
    r.sock = zmq_socket(r.ctx, ZMQ_DEALER);
    int linger = 0, tmo = 5000;
    zmq_setsockopt(r.sock, ZMQ_LINGER, &linger, sizeof linger);
    zmq_setsockopt(r.sock, ZMQ_RCVTIMEO, &tmo, sizeof tmo);
    zmq_setsockopt(r.sock, ZMQ_SNDTIMEO, &tmo, sizeof tmo);
    if (zmq_connect(r.sock, ep) != 0)
        die("raw DEALER: connect failed");
    return r;
}

static void raw_close(raw_t *r)
{
    zmq_close(r->sock);
    zmq_ctx_term(r->ctx);
}

/* One request, one reply (of any number of frames); its size in bytes. */
static long raw_roundtrip(raw_t *r)
{
    if (zmq_send(r->sock, HELLO_TEXT, sizeof HELLO_TEXT - 1, 0) < 0)
        die("raw DEALER: send failed");
    long bytes = 0;
    int more = 1;
    while (more) {
        zmq_msg_t m;
        zmq_msg_init(&m);
        if (zmq_msg_recv(&m, r->sock, 0) < 0)
            die("raw DEALER: no reply within 5 s");
        bytes += (long)zmq_msg_size(&m);
        more = zmq_msg_more(&m);
        zmq_msg_close(&m);
    }
    return bytes;
}

enum { L_CL_TCP, L_CL_IPC, L_RAW_TCP, L_RAW_IPC, L_ECHO_TCP, L_ECHO_IPC, L_MODES };

static void bench_hello(int calls)
{
    static const char *const names[L_MODES] = {
        "esgd hello, libesgclient, tcp", "esgd hello, libesgclient, ipc",
        "esgd hello, raw DEALER, tcp",   "esgd hello, raw DEALER, ipc",
        "ZeroMQ echo in process, tcp",   "ZeroMQ echo in process, ipc"};
    const int rounds = 10, per = calls / rounds, warm = 200;
    esg_client_t *cl[2] = {connect_to(ep_tcp), connect_to(ep_ipc)};
    raw_t raw[2] = {raw_open(ep_tcp), raw_open(ep_ipc)};
    long reply_bytes = raw_roundtrip(&raw[0]);

    echo_t e = {.reply_bytes = (size_t)reply_bytes};
    e.ctx = zmq_ctx_new();
    e.router = zmq_socket(e.ctx, ZMQ_ROUTER);
    int linger = 0;
    zmq_setsockopt(e.router, ZMQ_LINGER, &linger, sizeof linger);
    char sock[600];
    tmp_path(sock, sizeof sock, "echo.sock");
    snprintf(e.ep_ipc, sizeof e.ep_ipc, "ipc://%s", sock);
    size_t len = sizeof e.ep_tcp;
    if (zmq_bind(e.router, "tcp://127.0.0.1:*") ||
        zmq_getsockopt(e.router, ZMQ_LAST_ENDPOINT, e.ep_tcp, &len) ||
        zmq_bind(e.router, e.ep_ipc))
        die("echo ROUTER: bind failed");
    pthread_t th;
    if (pthread_create(&th, NULL, echo_main, &e))
        die("echo thread");
    raw_t echo[2] = {raw_open(e.ep_tcp), raw_open(e.ep_ipc)};

    double *t[L_MODES];
    for (int m = 0; m < L_MODES; m++)
        if (!(t[m] = malloc((size_t)calls * sizeof *t[m])))
            die("out of memory");
    esg_rpc_fault_t f = {0};
    /* warm-up, then rounds of `per` calls of each mode in turn */
    for (int r = -1; r < rounds; r++)
        for (int m = 0; m < L_MODES; m++) {
            int n = r < 0 ? warm : per;
            for (int k = 0; k < n; k++) {
                double t0 = esg_rpc_now();
                if (m <= L_CL_IPC) {
                    esg_msg_t rep;
                    cJSON *p = cJSON_CreateObject();
                    cJSON_AddStringToObject(p, "protocol", "esg/1.0");
                    if (esg_client_call(cl[m], "hello", p, 5, &rep, &f) != 0) {
                        fprintf(stderr, "bench_rpc: hello: %s\n", f.msg);
                        die("hello failed");
                    }
                    esg_msg_clear(&rep);
                } else if (m <= L_RAW_IPC) {
                    raw_roundtrip(&raw[m - L_RAW_TCP]);
                } else {
                    raw_roundtrip(&echo[m - L_ECHO_TCP]);
                }
                if (r >= 0)
                    t[m][r * per + k] = esg_rpc_now() - t0;
            }
        }
    printf("1. round trips: %d calls per row after %d of warm-up, %d interleaved rounds; "
           "hello reply %ld bytes, the echo answers as many\n",
           rounds * per, warm, rounds, reply_bytes);
    printf("   %-33s %10s %10s %10s\n", "", "median us", "p99 us", "min us");
    double med[L_MODES];
    for (int m = 0; m < L_MODES; m++) {
        size_t n = (size_t)(rounds * per);
        double mn = quantile(t[m], n, 0);
        med[m] = quantile(t[m], n, 0.5);
        printf("   %-33s %10.1f %10.1f %10.1f\n", names[m], 1e6 * med[m],
               1e6 * quantile(t[m], n, 0.99), 1e6 * mn);
    }
    printf("   esgd hello over the bare ZeroMQ echo (medians): tcp %.2fx (client) %.2fx (raw), "
           "ipc %.2fx (client) %.2fx (raw)\n",
           med[L_CL_TCP] / med[L_ECHO_TCP], med[L_RAW_TCP] / med[L_ECHO_TCP],
           med[L_CL_IPC] / med[L_ECHO_IPC], med[L_RAW_IPC] / med[L_ECHO_IPC]);
    for (int m = 0; m < L_MODES; m++)
        free(t[m]);
    e.stop = 1;
    pthread_join(th, NULL);
    for (int k = 0; k < 2; k++) {
        raw_close(&echo[k]);
        raw_close(&raw[k]);
        esg_client_destroy(&cl[k]);
    }
    zmq_close(e.router);
    zmq_ctx_term(e.ctx);
}

/* ================================================================== */
/* 2. T2 through the daemon: builtin, remote (binary, JSON), lattice   */

static cJSON *read_case(const char *name)
{
    char path[2200];
    snprintf(path, sizeof path, "%s/%s", ex_dir, name);
    cJSON *root = NULL;
    esg_case_t *c = NULL;
    esg_error_t e = {0};
    if (esg_case_read(path, &root, &c, &e) != ESG_OK) {
        fprintf(stderr, "bench_rpc: %s: %s\n", path, e.msg);
        die("cannot read an example case");
    }
    esg_case_destroy(&c);
    return root;
}

static cJSON *patch0(const cJSON *root)
{
    return cJSON_GetArrayItem(cJSON_GetObjectItemCaseSensitive(root, "patches"), 0);
}

static void set_dims(cJSON *root, int I, int J)
{
    int dims[2] = {I, J};
    cJSON_ReplaceItemInObjectCaseSensitive(patch0(root), "dims", cJSON_CreateIntArray(dims, 2));
}

/* The solve call's params: the case's solver options (and `extra` merged). */
static cJSON *solve_params(const cJSON *root, const char *extra)
{
    cJSON *p = cJSON_CreateObject();
    const cJSON *s = cJSON_GetObjectItemCaseSensitive(root, "solver");
    cJSON *sv = s ? cJSON_Duplicate(s, 1) : cJSON_CreateObject();
    if (extra) {
        cJSON *x = parse(extra);
        for (cJSON *m = x->child; m; m = m->next)
            cJSON_DeleteItemFromObjectCaseSensitive(sv, m->string);
        for (cJSON *m = x->child; m; m = m->next)
            cJSON_AddItemToObject(sv, m->string, cJSON_Duplicate(m, 1));
        cJSON_Delete(x);
    }
    cJSON_AddItemToObject(p, "solver", sv);
    return p;
}

typedef struct {
    double wall;      /* the solve call, client side, s        */
    double total;     /* the daemon's timing.job, s            */
    double eval;      /* the daemon's timing.evaluation, s */
    int iters, calls; /* Newton iterations, engine calls       */
} solve_t;

static solve_t solve_result(const cJSON *r, double wall)
{
    if (!cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(r, "converged")))
        die("a solve did not converge");
    const cJSON *t = cJSON_GetObjectItemCaseSensitive(r, "timing");
    return (solve_t){wall, esg_client_num(t, "job"), esg_client_num(t, "evaluation"),
                     (int)esg_client_num(r, "iterations"), (int)esg_client_num(r, "engine_calls")};
}

/* Define the case's patch afresh in the bound session (cold: the patch of
   the last run is deleted first), solve it, and time the solve call. */
static solve_t cold_solve(esg_client_t *cl, const cJSON *root, int first)
{
    esg_rpc_fault_t f = {0};
    if (!first)
        cJSON_Delete(call_ok(cl, "patch.delete", parse("{\"name\":\"wing\"}")));
    if (esg_client_send_case(cl, root, CALL_TIMEOUT, &f) != 0) {
        fprintf(stderr, "bench_rpc: send case: %s\n", f.msg);
        die("cannot send the case");
    }
    cJSON *p = solve_params(root, NULL);
    double t0 = esg_rpc_now();
    cJSON *r = call_ok(cl, "solve", p);
    solve_t s = solve_result(r, esg_rpc_now() - t0);
    cJSON_Delete(r);
    return s;
}

static double *get_xyz(esg_client_t *cl, const char *patch, size_t *n)
{
    cJSON *p = cJSON_CreateObject();
    cJSON_AddStringToObject(p, "patch", patch);
    cJSON_AddItemToObject(p, "fields", parse("[\"xyz\"]"));
    esg_rpc_fault_t f = {0};
    esg_msg_t rep;
    if (esg_client_call(cl, "grid.get", p, CALL_TIMEOUT, &rep, &f) != 0)
        die("grid.get failed");
    double *xyz = NULL;
    size_t cap = 0;
    if (esg_msg_get_array(&rep, cJSON_GetObjectItemCaseSensitive(rep.result, "xyz"),
                          "result.xyz", 3, (size_t)1 << 24, &xyz, &cap, n, &f))
        die("grid.get: bad xyz");
    esg_msg_clear(&rep);
    return xyz;
}

/* An engine serving examples/t2-p1.json's surface to a new session; its
   session file is `sfile`. Lattice engines stream, commit and exit. */
static pid_t start_engine(const char *const *extra, const char *tag, char *sfile, size_t n,
                          double *t_ready)
{
    char case_path[2200], log[64];
    snprintf(case_path, sizeof case_path, "%s/t2-p1.json", ex_dir);
    snprintf(log, sizeof log, "engine-%s.log", tag);
    char name[64];
    snprintf(name, sizeof name, "session-%s.json", tag);
    tmp_path(sfile, n, name);
    const char *args[24];
    int k = 0;
    args[k++] = case_path;
    args[k++] = "--server";
    args[k++] = ep_tcp;
    args[k++] = "--session-file";
    args[k++] = sfile;
    args[k++] = "--quiet";
    for (int q = 0; extra[q] && k < 22; q++)
        args[k++] = extra[q];
    args[k] = NULL;
    double t0 = esg_rpc_now();
    pid_t pid = spawn("esg-engine", args, log);
    if (pid < 0 || wait_file(sfile, pid, 60) != 0)
        die("esg-engine wrote no session file");
    *t_ready = esg_rpc_now() - t0;
    return pid;
}

enum { M_BUILTIN, M_BINARY, M_JSON, M_LATTICE, M_MODES };

static void bench_t2(int runs)
{
    static const char *const names[M_MODES] = {"builtin", "remote binary", "remote json",
                                               "lattice 201x101"};
    static const int sizes[][2] = {{129, 65}, {257, 129}};
    char sfile[M_MODES][600];
    pid_t eng[M_MODES] = {0};
    double t_ready[M_MODES] = {0};
    const char *a_bin[] = {"--as", "remote", "--transport", "binary", NULL};
    const char *a_json[] = {"--as", "remote", "--transport", "json", NULL};
    const char *a_lat[] = {"--as", "lattice", "--lattice", "201x101", NULL};
    eng[M_BINARY] = start_engine(a_bin, "binary", sfile[M_BINARY], sizeof sfile[0],
                                 &t_ready[M_BINARY]);
    eng[M_JSON] = start_engine(a_json, "json", sfile[M_JSON], sizeof sfile[0], &t_ready[M_JSON]);
    eng[M_LATTICE] = start_engine(a_lat, "lattice", sfile[M_LATTICE], sizeof sfile[0],
                                  &t_ready[M_LATTICE]);
    /* the lattice engine streams, commits, writes its session file, exits */
    int es = wait_exit(eng[M_LATTICE], 30);
    if (es == -1 || !WIFEXITED(es) || WEXITSTATUS(es) != 0)
        die("the lattice engine failed");
    esg_client_t *cl[M_MODES];
    for (int m = 0; m < M_MODES; m++) {
        cl[m] = connect_to(ep_tcp);
        if (m == M_BUILTIN)
            cJSON_Delete(call_ok(cl[m], "session.open", NULL));
        else
            resume_from_file(cl[m], sfile[m]);
    }
    printf("\n2. T2 wing (examples/t2-p1.json, physical, tol 1e-10) through one daemon "
           "(--threads 1), client and engines on tcp 127.0.0.1;\n"
           "   each run defines the patch afresh (cold, TFI) and times the solve call; %d "
           "rounds at 129x65, %d at 257x129, the four modes in turn (rotated) in each round;\n"
           "   lattice: streamed once at 201x101 and committed in %.3f s (engine start to "
           "commit)\n",
           runs + 2, runs, t_ready[M_LATTICE]);
    printf("   %-9s %-16s %5s %6s | %8s %8s %8s | %7s %7s | %9s\n", "grid", "surface", "its",
           "evals", "wall s", "daemon s", "eval s", "ratio", "paired", "max|dxyz|");
    int first = 1;
    for (size_t z = 0; z < sizeof sizes / sizeof sizes[0]; z++) {
        int I = sizes[z][0], J = sizes[z][1];
        cJSON *root = read_case("t2-p1.json");
        set_dims(root, I, J);
        solve_t s[M_MODES][16];
        double ratio[M_MODES][16];
        const int nr = z == 0 ? runs + 2 : runs;   /* the small size is cheap: 2 more */
        for (int r = 0; r < nr; r++) {
            for (int q = 0; q < M_MODES; q++) {
                int m = (q + r) % M_MODES;
                s[m][r] = cold_solve(cl[m], root, first && r == 0);
            }
            for (int m = 0; m < M_MODES; m++)
                ratio[m][r] = s[m][r].wall / s[M_BUILTIN][r].wall;
        }
        first = 0;
        size_t nref = 0, n = 0;
        double *ref = get_xyz(cl[M_BUILTIN], "wing", &nref);
        double med_b = 0;
        for (int m = 0; m < M_MODES; m++) {
            double w[16], tt[16], ev[16];
            for (int r = 0; r < nr; r++) {
                w[r] = s[m][r].wall;
                tt[r] = s[m][r].total;
                ev[r] = s[m][r].eval;
            }
            double mw = median(w, (size_t)nr);
            if (m == M_BUILTIN)
                med_b = mw;
            double *xyz = get_xyz(cl[m], "wing", &n);
            double d = 0;
            for (size_t k = 0; k < 3 * n && n == nref; k++)
                d = fmax(d, fabs(xyz[k] - ref[k]));
            free(xyz);
            printf("   %4dx%-4d %-16s %5d %6d | %8.3f %8.3f %8.3f | %6.2fx %6.2fx | %9.2e\n", I,
                   J, names[m], s[m][0].iters, s[m][0].calls, mw, median(tt, (size_t)nr),
                   median(ev, (size_t)nr), mw / med_b, median(ratio[m], (size_t)nr), d);
        }
        free(ref);
        cJSON_Delete(root);
    }
    printf("   wall = the solve call (client side, medians); daemon = its timing.job; eval = "
           "its timing.evaluation (surface evaluation in the Newton steps and line searches,\n"
           "   with the engine round trips for remote; not the evaluations of TFI, "
           "coarsening and prolongation, which timing.job has); evals = engine calls;\n"
           "   ratio = median wall / median builtin wall; paired = median over rounds of "
           "wall / that round's builtin wall; max|dxyz| = largest node distance to builtin\n"
           "   target: remote binary <= 1.3x builtin at 257x129\n");
    for (int m = 0; m < M_MODES; m++)
        esg_client_destroy(&cl[m]);
    stop_child(eng[M_BINARY], 5);
    stop_child(eng[M_JSON], 5);
}

/* ================================================================== */
/* 4. multi-surface cases through engines: remote and lattice          */

/* stats.evals_forwarded of the daemon. */
static double evals_forwarded(esg_client_t *cl)
{
    cJSON *r = call_ok(cl, "stats", NULL);
    double v = esg_client_num(r, "evals_forwarded");
    cJSON_Delete(r);
    return v;
}

/* One whole route for `file`: builtin (a new session), remote or lattice
   (an esg-engine started now, serving the case's surfaces): from the
   engine's start to the solve's reply. *xyz gets every patch's nodes, in
   case order. */
static double brep_route(const char *file, int mode, double **xyz, size_t *nxyz, double *evals)
{
    char case_path[2200], sfile[600], log[64], name[64];
    snprintf(case_path, sizeof case_path, "%s/%s", ex_dir, file);
    snprintf(name, sizeof name, "session-brep-%d.json", mode);
    snprintf(log, sizeof log, "engine-brep-%d.log", mode);
    tmp_path(sfile, sizeof sfile, name);
    unlink(sfile);
    cJSON *root = read_case(file);
    esg_client_t *st = connect_to(ep_tcp);
    const double e0 = evals_forwarded(st);
    const double t0 = esg_rpc_now();
    pid_t eng = 0;
    esg_client_t *cl = connect_to(ep_tcp);
    if (mode == 0) {
        cJSON_Delete(call_ok(cl, "session.open", NULL));
    } else {
        const char *args[] = {case_path, "--server", ep_tcp, "--session-file", sfile, "--quiet",
                              "--as", mode == 1 ? "remote" : "lattice", NULL};
        eng = spawn("esg-engine", args, log);
        if (eng < 0 || wait_file(sfile, eng, 60) != 0)
            die("esg-engine wrote no session file");
        if (mode == 2) {
            int es = wait_exit(eng, 60);
            if (es == -1 || !WIFEXITED(es) || WEXITSTATUS(es) != 0)
                die("the lattice engine failed");
            eng = 0;
        }
        resume_from_file(cl, sfile);
    }
    esg_rpc_fault_t f = {0};
    if (esg_client_send_case(cl, root, CALL_TIMEOUT, &f) != 0) {
        fprintf(stderr, "bench_rpc: send case: %s\n", f.msg);
        die("cannot send the case");
    }
    cJSON *r = call_ok(cl, "solve", solve_params(root, NULL));
    const double wall = esg_rpc_now() - t0;
    if (!cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(r, "converged")))
        die("a solve did not converge");
    cJSON_Delete(r);
    *evals = evals_forwarded(st) - e0;
    *nxyz = 0;
    *xyz = NULL;
    const cJSON *pa = cJSON_GetObjectItemCaseSensitive(root, "patches");
    for (const cJSON *x = pa ? pa->child : NULL; x; x = x->next) {
        size_t n = 0;
        double *g = get_xyz(cl, esg_client_str(x, "name"), &n);
        double *all = realloc(*xyz, 3 * (*nxyz + n) * sizeof *all);
        if (!all)
            die("out of memory");
        memcpy(all + 3 * *nxyz, g, 3 * n * sizeof *g);
        *xyz = all;
        *nxyz += n;
        free(g);
    }
    cJSON_Delete(call_ok(cl, "session.close", NULL));
    esg_client_destroy(&cl);
    esg_client_destroy(&st);
    if (eng > 0)
        stop_child(eng, 5);
    cJSON_Delete(root);
    return wall;
}

static void bench_brep(int runs)
{
    static const char *const cases[] = {"t9.json", "wing-seam.json"};
    static const char *const names[3] = {"builtin", "remote", "lattice 201x101"};
    printf("\n4. multi-surface cases through one daemon, engines on tcp 127.0.0.1: the whole "
           "route from the engine's start (define, TFI with corners, tracing and inversions,\n"
           "   solve) to the converged grid; %d rounds, the three routes in turn in each\n",
           runs);
    printf("   %-15s %-16s | %8s %8s | %8s | %9s\n", "case", "surfaces", "wall s", "ratio",
           "evals", "max|dxyz|");
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
        char path[2200];
        snprintf(path, sizeof path, "%s/%s", ex_dir, cases[c]);
        if (access(path, R_OK) != 0) {
            printf("   %-15s (not in %s)\n", cases[c], ex_dir);
            continue;
        }
        double w[3][16], ev[3] = {0}, d[3] = {0};
        double *ref = NULL;
        size_t nref = 0;
        for (int r = 0; r < runs && r < 16; r++)
            for (int q = 0; q < 3; q++) {
                int m = (q + r) % 3;
                double *xyz = NULL;
                size_t n = 0;
                w[m][r] = brep_route(cases[c], m, &xyz, &n, &ev[m]);
                if (m == 0 && !ref) {
                    ref = xyz;
                    nref = n;
                    continue;
                }
                if (m != 0 && ref && n == nref)
                    for (size_t k = 0; k < 3 * n; k++)
                        d[m] = fmax(d[m], fabs(xyz[k] - ref[k]));
                free(xyz);
            }
        const int nr = runs < 16 ? runs : 16;
        const double lat = median(w[2], (size_t)nr);
        for (int m = 0; m < 3; m++)
            printf("   %-15s %-16s | %8.3f %7.2fx | %8.0f | %9.2e\n", cases[c], names[m],
                   median(w[m], (size_t)nr), median(w[m], (size_t)nr) / lat, ev[m], d[m]);
        free(ref);
    }
    printf("   wall = engine start to the solve's reply (client side, medians); ratio = to the "
           "lattice route; evals = eval requests the daemon sent the engine (last round);\n"
           "   max|dxyz| = largest node distance to builtin's grid. Target (issue 13): remote "
           "<= 1.5x lattice, grids equal to 1e-12\n");
}

/* ================================================================== */
/* 3. warm re-solves at 65x33                                          */

#define MAX_VARIANTS 4

typedef struct {
    const char *label;   /* what changes                                 */
    const char *file;    /* example case                                 */
    const char *patch;   /* its patch                                    */
    const char *c0, *c1; /* the control object before and after (1%)     */
    const char *variant[MAX_VARIANTS]; /* solver options: NULL = defaults */
} warm_case_t;

static void send_case_or_die(esg_client_t *cl, const cJSON *root)
{
    esg_rpc_fault_t f = {0};
    if (esg_client_send_case(cl, root, CALL_TIMEOUT, &f) != 0) {
        fprintf(stderr, "bench_rpc: send case: %s\n", f.msg);
        die("cannot send the case");
    }
}

static void delete_patch(esg_client_t *cl, const char *name)
{
    char buf[128];
    snprintf(buf, sizeof buf, "{\"name\":\"%s\"}", name);
    cJSON_Delete(call_ok(cl, "patch.delete", parse(buf)));
}

/* One cold solve (patch defined afresh with control c0), then a warm one
   after patch.update to c1; wall times of define+solve and update+solve. */
static void warm_round(esg_client_t *cl, const warm_case_t *wc, const cJSON *root,
                       const char *extra, int first, solve_t *cold, solve_t *warm)
{
    char buf[1024];
    if (!first)
        delete_patch(cl, wc->patch);
    double t0 = esg_rpc_now();
    send_case_or_die(cl, root);
    cJSON *r = call_ok(cl, "solve", solve_params(root, extra));
    *cold = solve_result(r, esg_rpc_now() - t0);
    cJSON_Delete(r);
    snprintf(buf, sizeof buf, "{\"name\":\"%s\",\"patch\":{\"control\":%s}}", wc->patch, wc->c1);
    t0 = esg_rpc_now();
    cJSON *u = call_ok(cl, "patch.update", parse(buf));
    int is_warm = cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(u, "warm"));
    cJSON_Delete(u);
    r = call_ok(cl, "solve", solve_params(root, extra));
    *warm = solve_result(r, esg_rpc_now() - t0);
    if (!is_warm || !cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(r, "warm")))
        die("patch.update did not keep the warm start");
    cJSON_Delete(r);
}

/* The last solve's history: residual per iteration, and whether it reused
   the factorization (numeric time 0), ran with the automatic control still
   recomputed, or was damped. */
static void print_history(const cJSON *report)
{
    const cJSON *h = cJSON_GetObjectItemCaseSensitive(report, "history");
    printf("      r0 %.1e", esg_client_num(report, "residual0"));
    const cJSON *it;
    cJSON_ArrayForEach(it, h)
    {
        printf(" > %.1e%s%s%s", esg_client_num(it, "residual"),
               esg_client_num(it, "numeric") > 0 ? "" : " c",
               cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(it, "frozen")) ? "" : " u",
               esg_client_num(it, "lambda") < 1 ? " d" : "");
    }
    printf("\n");
}

static void bench_warm(int runs)
{
    static const warm_case_t cases[] = {
        {"T3-p1 wing, auto C 0.2 -> 0.202", "t3-p1.json", "wing",
         "{\"auto\":{\"C\":0.2,\"a\":0.5}}", "{\"auto\":{\"C\":0.202,\"a\":0.5}}",
         {NULL, "{\"chord\":false}", "{\"freeze_tol\":1e-4}",
          "{\"freeze_tol\":1e-4,\"chord\":false}"}},
        {"T5 manual, box f,g 1.7 -> 1.717", "t5-manual.json", "saddle",
         "{\"boxes\":[{\"i\":[23,42],\"j\":[12,22],\"f\":1.7,\"g\":1.7},"
         "{\"i\":[1,65],\"j\":[26,33],\"g\":0.6}]}",
         "{\"boxes\":[{\"i\":[23,42],\"j\":[12,22],\"f\":1.717,\"g\":1.717},"
         "{\"i\":[1,65],\"j\":[26,33],\"g\":0.6}]}",
         {NULL, "{\"chord\":false}", NULL, NULL}},
    };
    printf("\n3. warm re-solve at 65x33 after a 1%% change of a control parameter (ipc); "
           "%d rounds of cold (patch.define + solve) then warm\n"
           "   (patch.update + solve from the converged grid); wall = client side, medians; "
           "T5's boxes scaled from 27x27 to 65x33;\n"
           "   dxyz = largest node distance of the warm grid to a cold solve at the new value "
           "with the default solver\n",
           runs);
    printf("   %-32s %-33s | %4s %4s | %8s %8s | %9s | %s\n", "case", "solver", "cold", "warm",
           "cold ms", "warm ms", "dxyz", "warm history (c chord, u control unfrozen, d damped)");
    esg_client_t *cl = connect_to(ep_ipc);
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
        const warm_case_t *wc = &cases[c];
        cJSON *root = read_case(wc->file), *root1 = NULL;
        set_dims(root, 65, 33);
        root1 = cJSON_Duplicate(root, 1);
        cJSON_ReplaceItemInObjectCaseSensitive(patch0(root), "control", parse(wc->c0));
        cJSON_ReplaceItemInObjectCaseSensitive(patch0(root1), "control", parse(wc->c1));
        /* the reference: a cold solve at the new value, default solver */
        cJSON_Delete(call_ok(cl, "session.open", NULL));
        send_case_or_die(cl, root1);
        cJSON_Delete(call_ok(cl, "solve", solve_params(root1, NULL)));
        size_t nref = 0, n = 0;
        double *ref = get_xyz(cl, wc->patch, &nref);
        cJSON_Delete(call_ok(cl, "session.close", NULL));
        for (int v = 0; v < MAX_VARIANTS && (v == 0 || wc->variant[v]); v++) {
            const char *extra = wc->variant[v];
            /* a session per case and variant */
            cJSON_Delete(call_ok(cl, "session.open", NULL));
            solve_t cold[16], warm[16];
            for (int r = 0; r < runs && r < 16; r++)
                warm_round(cl, wc, root, extra, r == 0, &cold[r], &warm[r]);
            double ci[16], wi[16], cw[16], ww[16];
            for (int r = 0; r < runs; r++) {
                ci[r] = cold[r].iters;
                wi[r] = warm[r].iters;
                cw[r] = cold[r].wall;
                ww[r] = warm[r].wall;
            }
            double *xyz = get_xyz(cl, wc->patch, &n), d = 0;
            for (size_t k = 0; k < 3 * n && n == nref; k++)
                d = fmax(d, fabs(xyz[k] - ref[k]));
            free(xyz);
            cJSON *rep = call_ok(cl, "grid.get", parse("{\"format\":\"report\"}"));
            printf("   %-32s %-33s | %4.0f %4.0f | %8.1f %8.1f | %9.1e |", wc->label,
                   extra ? extra : "defaults", median(ci, (size_t)runs),
                   median(wi, (size_t)runs), 1e3 * median(cw, (size_t)runs),
                   1e3 * median(ww, (size_t)runs), d);
            print_history(rep);
            cJSON_Delete(rep);
            cJSON_Delete(call_ok(cl, "session.close", NULL));
        }
        free(ref);
        cJSON_Delete(root);
        cJSON_Delete(root1);
    }
    printf("   cold, warm = Newton iterations (medians); target: warm re-solve <= 3 "
           "iterations\n");
    esg_client_destroy(&cl);
}

/* ================================================================== */

int main(int argc, char **argv)
{
    const char *b = getenv("ESG_BIN");
    snprintf(bin_dir, sizeof bin_dir, "%s", b && b[0] ? b : "./bin");
    const char *x = getenv("ESG_EXAMPLES");
    if (x && x[0])
        snprintf(ex_dir, sizeof ex_dir, "%s", x);
    else if (access("examples/t2-p1.json", R_OK) == 0)
        snprintf(ex_dir, sizeof ex_dir, "examples");
    else
        snprintf(ex_dir, sizeof ex_dir, "%s/../examples", bin_dir);
    const int runs = argc > 1 && atoi(argv[1]) > 0 ? atoi(argv[1]) : 5;
    const int calls = argc > 2 && atoi(argv[2]) >= 10 ? atoi(argv[2]) : 2000;

    snprintf(tmpdir, sizeof tmpdir, "/tmp/esg_bench_rpc_XXXXXX");
    if (!mkdtemp(tmpdir)) {
        perror("bench_rpc: mkdtemp");
        return 1;
    }
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
    sigaction(SIGHUP, &sa, NULL);
    signal(SIGPIPE, SIG_IGN);

    setvbuf(stdout, NULL, _IOLBF, 0);   /* each figure as it comes, also into a pipe */
    double t0 = esg_rpc_now();
    pid_t d = start_daemon();
    printf("bench_rpc: esgd %s and esg-engine from %s; figures, not a test\n", ep_tcp, bin_dir);
    if (argc > 3 && strcmp(argv[3], "brep") == 0) {
        bench_brep(runs);
    } else {
        bench_hello(calls);
        bench_t2(runs);
        bench_warm(runs);
        bench_brep(runs);
    }
    stop_child(d, 10);
    kill_all();
    printf("\nbench_rpc: %.1f s\n", esg_rpc_now() - t0);
    return 0;
}
