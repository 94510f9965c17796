/* esg_daemon.c: the esgd daemon: options, the ROUTER socket, the poll loop
   over the ROUTER and the workers' PAIRs, and a clean shutdown on SIGINT or
   SIGTERM. Requests are handled by esg_server.c; solves run in esg_pool.c. */
#include "esg_daemon.h"

#include "esg_accept.h"
#include "esg_log.h"
#include "esg_pool.h"
#include "esg_rpc.h"
#include "esg_server.h"
#include "esg_zap.h"

#include <errno.h>
#include <limits.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zmq.h>

#ifndef ZMQ_ZAP_ENFORCE_DOMAIN
#define ZMQ_ZAP_ENFORCE_DOMAIN 93   /* draft API in Debian's zmq.h; the library has it */
#endif

#define PROG "esgd"
#define DEFAULT_BIND "tcp://127.0.0.1:5570"

/* Messages taken from the ROUTER per poll wake-up before the workers get a
   turn, so that a flood of requests cannot starve engine traffic. */
#define ROUTER_BATCH 64

/* Seconds running solves get to notice a shutdown cancel and report. */
#define SHUTDOWN_GRACE 5.0

static volatile sig_atomic_t stop_signal;

static void on_signal(int sig)
{
    stop_signal = sig;
}

static void usage(FILE *fp)
{
    fprintf(fp,
            "usage: esgd [options]            serve JSON-RPC over ZeroMQ\n"
            "       esgd run CASE.json --out DIR   solve a case in process (esgd run --help)\n"
            "       esgd keygen PREFIX         write a CURVE key pair PREFIX.key, PREFIX.pub\n"
            "options:\n"
            "  --bind EP               tcp://HOST:PORT or ipc://PATH; repeatable\n"
            "                          (default " DEFAULT_BIND ")\n"
            "  --threads N             solver worker threads (default: the number of cores)\n"
            "  --export-dir DIR        the only directory `export` writes into (default: off)\n"
            "  --ready-file FILE       written with the bound endpoints once listening\n"
            "  --eval-timeout S        seconds an engine has to answer one eval (10)\n"
            "  --max-frame-bytes N     largest frame accepted, ZMQ_MAXMSGSIZE (67108864)\n"
            "  --max-frames N          frames per message (1024)\n"
            "  --max-patch-nodes N     I*J of one patch (1048576)\n"
            "  --max-session-nodes N   nodes of every patch of a session (4194304)\n"
            "  --max-lattice-nodes N   nodes of one lattice surface (4194304)\n"
            "  --max-sessions N        open sessions (256)\n"
            "  --max-queue N           solves waiting for a worker (64)\n"
            "  --max-connections N     open connections (4096; lower when RLIMIT_NOFILE\n"
            "                          is: idle ones that never said hello are closed first)\n"
            "  --heartbeat-ms N        ZMTP heartbeat interval, 0 = off (2000); a peer\n"
            "                          silent for 3 intervals is dropped\n"
            "  --handshake-ms N        ZMTP handshake deadline, ZMQ_HANDSHAKE_IVL (10000)\n"
            "  --solve-timeout S       seconds a solve may take, queue included (3600)\n"
            "  --session-idle S        seconds without a request before an idle session\n"
            "                          is closed (3600)\n"
            "  --state-dir DIR         keep sessions, definitions and finished grids in DIR,\n"
            "                          durably, and restore them at start-up\n"
            "  --curve-secret FILE     CURVE: encrypt, with this server secret key\n"
            "  --allow-keys FILE       CURVE: the client public keys let in (required\n"
            "                          with --curve-secret)\n"
            "  --quiet, -q             log errors and warnings only\n"
            "  --verbose, -v           log debug messages too\n"
            "  --version               print the version and exit\n"
            "  --help, -h              this text\n"
            "Stops cleanly on SIGINT or SIGTERM. Protocol: proto/PROTOCOL.md.\n");
}

/* A positive integer option value no larger than max. */
static int parse_size(const char *opt, const char *v, size_t min, size_t max, size_t *out)
{
    char *end;
    errno = 0;
    unsigned long long x = strtoull(v, &end, 10);
    if (errno || end == v || *end || v[0] == '-' || x < min || x > max) {
        fprintf(stderr, PROG ": %s must be an integer in %zu..%zu, got '%s'\n", opt, min, max,
                v);
        return -1;
    }
    *out = (size_t)x;
    return 0;
}

static int parse_seconds(const char *opt, const char *v, double *out)
{
    char *end;
    errno = 0;
    double x = strtod(v, &end);
    if (errno || end == v || *end || !(x > 0 && x <= 86400)) {
        fprintf(stderr, PROG ": %s must be a number of seconds in (0, 86400], got '%s'\n", opt, v);
        return -1;
    }
    *out = x;
    return 0;
}

/* Returns 0 to run, 1 to exit 0 (help, version), 2 on a usage error. */
static int parse_args(int argc, char **argv, esg_server_opts_t *o, esg_log_level *level)
{
    for (int k = 1; k < argc; k++) {
        const char *a = argv[k];
        if (!strcmp(a, "-h") || !strcmp(a, "--help")) {
            usage(stdout);
            return 1;
        }
        if (!strcmp(a, "--version")) {
            printf("esgd %s (protocol %s)\n", ESG_SERVER_VERSION, ESG_PROTO_NAME);
            return 1;
        }
        if (!strcmp(a, "-q") || !strcmp(a, "--quiet")) {
            *level = ESG_LOG_WARN;
            continue;
        }
        if (!strcmp(a, "-v") || !strcmp(a, "--verbose")) {
            *level = ESG_LOG_DEBUG;
            continue;
        }
        if (strncmp(a, "--", 2) != 0) {
            fprintf(stderr, PROG ": unexpected argument '%s'\n", a);
            return 2;
        }
        if (k + 1 >= argc) {
            fprintf(stderr, PROG ": %s needs a value (or unknown option)\n", a);
            return 2;
        }
        const char *v = argv[++k];
        size_t z = 0;
        int bad = 0;
        if (!strcmp(a, "--bind")) {
            if (strncmp(v, "tcp://", 6) && strncmp(v, "ipc://", 6)) {
                fprintf(stderr, PROG ": --bind takes tcp://... or ipc://..., got '%s'\n", v);
                return 2;
            }
            if (o->nbind >= ESG_MAX_BINDS) {
                fprintf(stderr, PROG ": at most %d --bind endpoints\n", ESG_MAX_BINDS);
                return 2;
            }
            o->bind[o->nbind++] = v;
        } else if (!strcmp(a, "--threads")) {
            bad = parse_size(a, v, 1, 256, &z);
            o->threads = (int)z;
        } else if (!strcmp(a, "--export-dir")) {
            o->export_dir = v;
        } else if (!strcmp(a, "--ready-file")) {
            o->ready_file = v;
        } else if (!strcmp(a, "--eval-timeout")) {
            bad = parse_seconds(a, v, &o->eval_timeout);
        } else if (!strcmp(a, "--max-frame-bytes")) {
            bad = parse_size(a, v, 4096, (size_t)1 << 31, &o->max_frame_bytes);
        } else if (!strcmp(a, "--max-frames")) {
            bad = parse_size(a, v, 2, 65536, &o->max_frames);
        } else if (!strcmp(a, "--max-patch-nodes")) {
            bad = parse_size(a, v, 9, (size_t)1 << 26, &o->max_patch_nodes);
        } else if (!strcmp(a, "--max-session-nodes")) {
            bad = parse_size(a, v, 9, (size_t)1 << 28, &o->max_session_nodes);
        } else if (!strcmp(a, "--max-lattice-nodes")) {
            bad = parse_size(a, v, 4, (size_t)1 << 26, &o->max_lattice_nodes);
        } else if (!strcmp(a, "--max-sessions")) {
            bad = parse_size(a, v, 1, 1 << 20, &o->max_sessions);
        } else if (!strcmp(a, "--max-queue")) {
            bad = parse_size(a, v, 1, 1 << 20, &o->max_queue);
        } else if (!strcmp(a, "--max-connections")) {
            bad = parse_size(a, v, 16, 1 << 20, &o->max_peers);
        } else if (!strcmp(a, "--heartbeat-ms")) {
            bad = parse_size(a, v, 0, 3600000, &z);
            o->heartbeat_ms = (int)z;
        } else if (!strcmp(a, "--handshake-ms")) {
            bad = parse_size(a, v, 100, 3600000, &z);
            o->handshake_ms = (int)z;
        } else if (!strcmp(a, "--solve-timeout")) {
            bad = parse_seconds(a, v, &o->solve_timeout);
        } else if (!strcmp(a, "--session-idle")) {
            bad = parse_seconds(a, v, &o->session_idle);
        } else if (!strcmp(a, "--state-dir")) {
            o->state_dir = v;
        } else if (!strcmp(a, "--curve-secret")) {
            o->curve_secret = v;
        } else if (!strcmp(a, "--allow-keys")) {
            o->allow_keys = v;
        } else {
            fprintf(stderr, PROG ": unknown option '%s' (esgd --help)\n", a);
            return 2;
        }
        if (bad)
            return 2;
    }
    if (o->nbind == 0)
        o->bind[o->nbind++] = DEFAULT_BIND;
    if (!o->curve_secret != !o->allow_keys) {
        fprintf(stderr, PROG ": --curve-secret and --allow-keys go together\n");
        return 2;
    }
    return 0;
}

static int set_int(void *sock, int opt, int v)
{
    return zmq_setsockopt(sock, opt, &v, sizeof v);
}

/* The ROUTER, with every option set before the first bind. ROUTER_HANDOVER
   off: a connection that presents the routing id of a live one is ignored
   by libzmq, never given the other's traffic; what a connection did stays
   with it (esg_server.c), and an engine that comes back re-registers its
   surfaces in a session it resumed with the token. */
static void *make_router(void *ctx, const esg_server_opts_t *o, const char *secret)
{
    void *r = zmq_socket(ctx, ZMQ_ROUTER);
    if (!r)
        return NULL;
    int64_t maxmsg = (int64_t)o->max_frame_bytes;
    int hb = o->heartbeat_ms;
    if (set_int(r, ZMQ_ROUTER_MANDATORY, 1) || set_int(r, ZMQ_ROUTER_HANDOVER, 0) ||
        set_int(r, ZMQ_LINGER, 0) || zmq_setsockopt(r, ZMQ_MAXMSGSIZE, &maxmsg, sizeof maxmsg) ||
        set_int(r, ZMQ_HANDSHAKE_IVL, o->handshake_ms) ||
        (hb > 0 && (set_int(r, ZMQ_HEARTBEAT_IVL, hb) || set_int(r, ZMQ_HEARTBEAT_TIMEOUT, 3 * hb) ||
                    set_int(r, ZMQ_HEARTBEAT_TTL, 3 * hb)))) {
        zmq_close(r);
        return NULL;
    }
    /* CURVE with a ZAP domain; ZAP_ENFORCE_DOMAIN (a draft option that the
       library accepts) makes a missing handler refuse everyone. */
    if (secret && (set_int(r, ZMQ_CURVE_SERVER, 1) ||
                   zmq_setsockopt(r, ZMQ_CURVE_SECRETKEY, secret, 40) ||
                   zmq_setsockopt(r, ZMQ_ZAP_DOMAIN, ESG_ZAP_DOMAIN, strlen(ESG_ZAP_DOMAIN)) ||
                   set_int(r, ZMQ_ZAP_ENFORCE_DOMAIN, 1))) {
        zmq_close(r);
        return NULL;
    }
    return r;
}

/* The endpoints actually bound (ports resolved), one a line, written to a
   temporary file and renamed so that a reader never sees half of it. */
/* An ipc:// endpoint's socket file, as bound: removed at exit if it is
   still the file this daemon made (another daemon may have taken the path). */
typedef struct {
    char path[512];
    dev_t dev;
    ino_t ino;
} ipc_file_t;

static void ipc_remember(const char *endpoint, ipc_file_t *f)
{
    struct stat sb;
    f->path[0] = '\0';
    /* "ipc://@name" is Linux's abstract namespace: no file */
    if (strncmp(endpoint, "ipc://", 6) != 0 || endpoint[6] == '@' || endpoint[6] == '\0' ||
        strlen(endpoint + 6) >= sizeof f->path || lstat(endpoint + 6, &sb) != 0 ||
        !S_ISSOCK(sb.st_mode))
        return;
    snprintf(f->path, sizeof f->path, "%s", endpoint + 6);
    f->dev = sb.st_dev;
    f->ino = sb.st_ino;
}

static void ipc_forget(const ipc_file_t *f)
{
    struct stat sb;
    if (f->path[0] && lstat(f->path, &sb) == 0 && S_ISSOCK(sb.st_mode) && sb.st_dev == f->dev &&
        sb.st_ino == f->ino)
        unlink(f->path);
}

static int write_ready(const char *path, char ep[][256], size_t n)
{
    char tmp[PATH_MAX];
    if (snprintf(tmp, sizeof tmp, "%s.tmp%ld", path, (long)getpid()) >= (int)sizeof tmp)
        return -1;
    FILE *fp = fopen(tmp, "w");
    if (!fp)
        return -1;
    int bad = 0;
    for (size_t k = 0; k < n; k++)
        bad |= fprintf(fp, "%s\n", ep[k]) < 0;
    bad |= fclose(fp) != 0;
    if (bad || rename(tmp, path) != 0) {
        unlink(tmp);
        return -1;
    }
    return 0;
}

/* The open connections by fd, from the monitor's ACCEPTED and DISCONNECTED
   events (the monitor's queue is unbounded on our side, so none is lost),
   and the pressure rule: at 7/8 of the connection slots the oldest
   connections that have not said hello are shut down until 3/4 are in use.
   A flood of idle connections so costs its sender, and a new client that
   says hello is served. */
typedef struct {
    double *t;       /* [cap] accept time of the connection on fd, 0: none */
    int cap;         /* fds below cap are connections' (esg_accept cap)    */
    int base;        /* the lowest fd a connection can have                */
    int slots;       /* connections allowed: cap - base                    */
    int open;        /* connections open now                               */
} conns_t;

static conns_t conns;

static void evict_idle(esg_server_t *srv)
{
    /* the cap follows RLIMIT_NOFILE if it is lowered under us (prlimit) */
    int slots = esg_accept_cap() - conns.base;
    if (slots > conns.slots)
        slots = conns.slots;
    int high = slots - slots / 8, low = slots - slots / 4;
    if (conns.open < high)
        return;
    while (conns.open > low) {
        int old = -1;
        for (int fd = conns.base; fd < conns.cap; fd++)
            if (conns.t[fd] > 0 && (old < 0 || conns.t[fd] < conns.t[old]) &&
                !esg_server_fd_trusted(srv, fd))
                old = fd;
        if (old < 0)
            return;   /* every connection has said hello */
        shutdown(old, SHUT_RDWR);   /* libzmq sees the end and closes it */
        conns.t[old] = 0;
        conns.open--;
        srv->n.connections_evicted++;
    }
}

/* Socket-monitor events: connections accepted and closed, by fd. */
static void serve_monitor(esg_server_t *srv, void *mon)
{
    for (int k = 0; k < ROUTER_BATCH; k++) {
        zmq_msg_t ev, addr;
        zmq_msg_init(&ev);
        if (zmq_msg_recv(&ev, mon, ZMQ_DONTWAIT) < 0) {
            zmq_msg_close(&ev);
            return;
        }
        uint16_t id = 0;
        int32_t value = -1;
        if (zmq_msg_size(&ev) >= 6) {
            memcpy(&id, zmq_msg_data(&ev), 2);
            memcpy(&value, (char *)zmq_msg_data(&ev) + 2, 4);
        }
        int more = zmq_msg_more(&ev);
        zmq_msg_close(&ev);
        while (more) {
            zmq_msg_init(&addr);
            if (zmq_msg_recv(&addr, mon, 0) < 0) {
                zmq_msg_close(&addr);
                break;
            }
            more = zmq_msg_more(&addr);
            zmq_msg_close(&addr);
        }
        if (id == ZMQ_EVENT_ACCEPTED && value >= 0 && value < conns.cap) {
            if (conns.t[value] == 0)
                conns.open++;
            conns.t[value] = esg_rpc_now();
            evict_idle(srv);
        } else if (id == ZMQ_EVENT_DISCONNECTED) {
            esg_log(ESG_LOG_DEBUG, "connection on fd %d closed", (int)value);
            if (value >= 0 && value < conns.cap && conns.t[value] > 0) {
                conns.t[value] = 0;
                conns.open--;
            }
            esg_server_peer_gone(srv, value);
        } else if (id == ZMQ_EVENT_HANDSHAKE_FAILED_AUTH ||
                   id == ZMQ_EVENT_HANDSHAKE_FAILED_PROTOCOL ||
                   id == ZMQ_EVENT_HANDSHAKE_FAILED_NO_DETAIL) {
            esg_log(ESG_LOG_INFO, "a handshake failed (event 0x%x, %d)", id, (int)value);
        }
    }
}

/* Drain up to ROUTER_BATCH messages of the ROUTER into the server. Before
   each message the monitor is drained: a connection's DISCONNECTED event is
   queued before its fd is closed, so before any message of a new connection
   that reuses the fd; handling the events first keeps fds and peers
   matched. */
static void serve_router(esg_server_t *srv, void *router, void *mon, esg_in_t *in)
{
    for (int k = 0; k < ROUTER_BATCH; k++) {
        int n = esg_in_recv(in, router, ZMQ_DONTWAIT);
        if (n == 0)
            return;
        if (n == -1) {
            esg_log(ESG_LOG_WARN, "receive failed: %s", zmq_strerror(errno));
            return;
        }
        serve_monitor(srv, mon);
        esg_server_handle_in(srv, in, n == -2);
    }
}

static void serve_worker(esg_server_t *srv, int k, void *sock, esg_in_t *in)
{
    for (;;) {
        int n = esg_in_recv(in, sock, ZMQ_DONTWAIT);
        if (n == 0)
            return;
        if (n < 0) {
            esg_log(ESG_LOG_ERROR, "worker %d: receive failed: %s", k, zmq_strerror(errno));
            return;
        }
        esg_server_worker_msg(srv, k, esg_in_frames(in), esg_in_count(in));
    }
}

/* Jobs still queued or running, according to the pool. */
static size_t jobs_active(esg_pool_t *pool)
{
    size_t q = 0, r = 0;
    esg_pool_counts(pool, &q, &r);
    return q + r;
}

int esg_daemon_main(int argc, char **argv)
{
    if (argc >= 2 && strcmp(argv[1], "keygen") == 0)
        return esg_zap_keygen_main(argc - 1, argv + 1);
    esg_server_opts_t opt;
    esg_server_opts_default(&opt);
    esg_log_level level = ESG_LOG_INFO;
    int pr = parse_args(argc, argv, &opt, &level);
    if (pr == 1)
        return 0;
    if (pr == 2) {
        fprintf(stderr, "usage: esgd [--bind EP]... [options]; esgd --help\n");
        return 2;
    }
    esg_log_setup(PROG, level);
    long fd_limit = esg_fd_raise_limit();

    int rc = 1;
    void *ctx = zmq_ctx_new();
    void *router = NULL, *mon = NULL;
    esg_zap_t *zap = NULL;
    esg_pool_t *pool = NULL;
    char secret[41], server_pub[41] = "";
    esg_in_t *in = NULL, *win = NULL;
    zmq_pollitem_t *items = NULL;
    esg_server_t srv;
    int srv_ok = 0;
    char bound[ESG_MAX_BINDS][256];
    ipc_file_t ipc[ESG_MAX_BINDS];
    size_t nipc = 0;

    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
    signal(SIGPIPE, SIG_IGN);

    esg_error_t err = {0};
    if (opt.curve_secret) {
        if (!zmq_has("curve")) {
            esg_log(ESG_LOG_ERROR, "--curve-secret: this libzmq has no CURVE support");
            goto done;
        }
        if (esg_zap_read_secret(opt.curve_secret, secret, &err) != ESG_OK) {
            esg_log(ESG_LOG_ERROR, "--curve-secret %s", err.msg);
            goto done;
        }
        /* The handler is bound before the ROUTER exists: no handshake can
           find it missing. */
        if (!ctx || !(zap = esg_zap_new(ctx, opt.allow_keys, &err)) ||
            esg_zap_check_secret(zap, secret, server_pub, &err) != ESG_OK) {
            esg_log(ESG_LOG_ERROR, "%s", err.msg);
            goto done;
        }
        opt.curve_keys = esg_zap_keys(zap);
    }
    if (!ctx || !(router = make_router(ctx, &opt, opt.curve_secret ? secret : NULL))) {
        esg_log(ESG_LOG_ERROR, "cannot make the ROUTER socket: %s", zmq_strerror(errno));
        goto done;
    }
    if (zmq_socket_monitor(router, "inproc://esgd-monitor",
                           ZMQ_EVENT_ACCEPTED | ZMQ_EVENT_DISCONNECTED |
                               ZMQ_EVENT_HANDSHAKE_FAILED_AUTH |
                               ZMQ_EVENT_HANDSHAKE_FAILED_PROTOCOL |
                               ZMQ_EVENT_HANDSHAKE_FAILED_NO_DETAIL) ||
        !(mon = zmq_socket(ctx, ZMQ_PAIR)) || set_int(mon, ZMQ_LINGER, 0) ||
        set_int(mon, ZMQ_RCVHWM, 0) || zmq_connect(mon, "inproc://esgd-monitor")) {
        esg_log(ESG_LOG_ERROR, "cannot monitor the ROUTER: %s", zmq_strerror(errno));
        goto done;
    }
    for (size_t k = 0; k < opt.nbind; k++) {
        if (zmq_bind(router, opt.bind[k]) != 0) {
            esg_log(ESG_LOG_ERROR, "--bind %s: %s", opt.bind[k], zmq_strerror(errno));
            goto done;
        }
        size_t len = sizeof bound[k];
        if (zmq_getsockopt(router, ZMQ_LAST_ENDPOINT, bound[k], &len) != 0)
            snprintf(bound[k], sizeof bound[k], "%s", opt.bind[k]);
        ipc_remember(bound[k], &ipc[nipc]);
        nipc += ipc[nipc].path[0] != '\0';
    }
    if (!(pool = esg_pool_new(ctx, opt.threads, opt.max_queue, &err))) {
        esg_log(ESG_LOG_ERROR, "%s", err.msg);
        goto done;
    }
    /* The descriptor budget: connections get fds from here to the cap. */
    conns.base = esg_fd_lowest_free();
    long room = fd_limit - ESG_FD_RESERVE - conns.base;
    if (conns.base < 0 || room < 16) {
        esg_log(ESG_LOG_ERROR, "RLIMIT_NOFILE %ld leaves no room for connections (need %d more)",
                fd_limit, (int)(16 - room));
        goto done;
    }
    conns.slots = room < (long)opt.max_peers ? (int)room : (int)opt.max_peers;
    conns.cap = conns.base + conns.slots;
    if (!(conns.t = calloc((size_t)conns.cap, sizeof *conns.t))) {
        esg_log(ESG_LOG_ERROR, "out of memory");
        goto done;
    }
    opt.max_peers = (size_t)conns.slots;
    esg_accept_set_cap(conns.cap);
    if (esg_server_init(&srv, &opt, router, pool) != 0)
        goto done;
    srv_ok = 1;
    if (esg_server_restore(&srv) < 0)
        goto done;
    int nw = esg_pool_size(pool);
    int nextra = 1 + (zap != NULL);   /* the monitor, the ZAP handler */
    in = esg_in_new(opt.max_frames + 1);   /* + the routing id */
    win = esg_in_new(ESG_POOL_MAX_FRAMES + 3);
    items = calloc((size_t)(nw + 1 + nextra), sizeof *items);
    if (!in || !win || !items) {
        esg_log(ESG_LOG_ERROR, "out of memory");
        goto done;
    }
    items[0] = (zmq_pollitem_t){router, 0, ZMQ_POLLIN, 0};
    for (int k = 0; k < nw; k++)
        items[k + 1] = (zmq_pollitem_t){esg_pool_socket(pool, k), 0, ZMQ_POLLIN, 0};
    items[nw + 1] = (zmq_pollitem_t){mon, 0, ZMQ_POLLIN, 0};
    if (zap)
        items[nw + 2] = (zmq_pollitem_t){esg_zap_socket(zap), 0, ZMQ_POLLIN, 0};
    if (opt.ready_file && write_ready(opt.ready_file, bound, opt.nbind) != 0) {
        esg_log(ESG_LOG_ERROR, "--ready-file %s: %s", opt.ready_file, strerror(errno));
        goto done;
    }
    for (size_t k = 0; k < opt.nbind; k++)
        esg_log(ESG_LOG_INFO, "listening on %s", bound[k]);
    esg_log(ESG_LOG_INFO, "esgd %s, protocol %s, %d worker threads%s%s", ESG_SERVER_VERSION,
            ESG_PROTO_NAME, nw, opt.export_dir ? ", export into " : "",
            opt.export_dir ? opt.export_dir : "");
    if (zap)
        esg_log(ESG_LOG_INFO, "CURVE on: %zu client keys allowed; the server's public key is %s",
                opt.curve_keys, server_pub);
    esg_log(ESG_LOG_INFO, "%d connections at most (RLIMIT_NOFILE %ld)", conns.slots, fd_limit);

    double stop_deadline = 0, next_sweep = 0;
    for (;;) {
        if (stop_signal && !srv.stopping) {
            esg_log(ESG_LOG_INFO, "signal %d: shutting down", (int)stop_signal);
            esg_server_cancel_all(&srv);
            stop_deadline = esg_rpc_now() + SHUTDOWN_GRACE;
        }
        if (srv.stopping && (jobs_active(pool) == 0 || esg_rpc_now() > stop_deadline))
            break;
        int n = zmq_poll(items, nw + 1 + nextra, srv.stopping ? 50 : 500);
        if (n < 0) {
            if (errno == EINTR)
                continue;
            esg_log(ESG_LOG_ERROR, "poll failed: %s", zmq_strerror(errno));
            break;
        }
        /* Workers first: their engine calls and progress are waited for. */
        for (int k = 0; k < nw; k++)
            if (items[k + 1].revents & ZMQ_POLLIN)
                serve_worker(&srv, k, items[k + 1].socket, win);
        if (zap && (items[nw + 2].revents & ZMQ_POLLIN))
            esg_zap_serve(zap);
        if (items[nw + 1].revents & ZMQ_POLLIN)
            serve_monitor(&srv, mon);
        if (items[0].revents & ZMQ_POLLIN)
            serve_router(&srv, router, mon, in);
        double now = esg_rpc_now();
        if (now >= next_sweep) {
            esg_server_sweep(&srv);
            next_sweep = now + 0.25;
        }
    }
    /* DONE messages of the jobs that finished in the grace period. */
    for (int k = 0; k < nw; k++)
        serve_worker(&srv, k, esg_pool_socket(pool, k), win);
    rc = stop_signal ? 0 : 1;
done:
    if (pool) {
        if (srv_ok)
            esg_server_cancel_all(&srv);
        esg_pool_destroy(&pool);
    }
    if (srv_ok) {
        esg_server_abort_jobs(&srv);
        esg_log(ESG_LOG_INFO, "stopped: %lu requests, %lu solves", srv.n.requests, srv.n.solves);
        esg_server_fini(&srv);
    }
    esg_accept_set_cap(0);
    free(conns.t);
    free(items);
    esg_in_destroy(&in);
    esg_in_destroy(&win);
    if (router) {
        zmq_socket_monitor(router, NULL, 0);
        zmq_close(router);
    }
    if (mon)
        zmq_close(mon);
    esg_zap_destroy(&zap);
    if (ctx)
        zmq_ctx_term(ctx);
    if (opt.ready_file && rc == 0)
        unlink(opt.ready_file);
    for (size_t k = 0; k < nipc; k++)
        ipc_forget(&ipc[k]);
    return rc;
}
