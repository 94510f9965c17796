/* esg_server.h: the daemon's state (options, limits, sessions, peers,
   counters) and its request dispatcher. Main thread only. The dispatcher
   takes the frames of one received message and sends the reply itself, so
   it can be driven without a socket loop (tests, fuzzing). */
#ifndef ESG_SERVER_H
#define ESG_SERVER_H

#include "esg_pool.h"
#include "esg_rpc.h"
#include "esg_session.h"

#include <limits.h>
#include <stddef.h>
#include <stdint.h>

#define ESG_SERVER_VERSION ESG_VERSION
#define ESG_MAX_BINDS 16

/* Options and limits; esg_server_opts_default fills the documented
   defaults (proto/PROTOCOL.md, "Limits"). */
typedef struct {
    const char *bind[ESG_MAX_BINDS]; /* endpoints (borrowed argv strings)          */
    size_t nbind;
    int threads;                     /* worker threads                             */
    double eval_timeout;             /* seconds an engine has to answer one eval   */
    const char *export_dir;          /* NULL: export refused                       */
    const char *ready_file;          /* written with the bound endpoints, or NULL  */
    size_t max_frame_bytes;          /* ZMQ_MAXMSGSIZE                             */
    size_t max_frames;               /* frames per message                         */
    size_t max_patch_nodes;          /* I*J of one patch                           */
    size_t max_session_nodes;        /* every patch of a session                   */
    size_t max_lattice_nodes;        /* nu*nv of one lattice                       */
    size_t max_sessions;             /* open sessions                              */
    size_t max_queue;                /* solves waiting for a worker                */
    size_t max_peers;                /* connections remembered                     */
    int heartbeat_ms;                /* ZMTP heartbeat interval (0: off)           */
    int handshake_ms;                /* ZMQ_HANDSHAKE_IVL                          */
    double solve_timeout;            /* seconds a solve may take, queue included   */
    double session_idle;             /* seconds without a request before a session */
                                     /* without a running solve is closed          */
    const char *state_dir;           /* NULL: no durable state                     */
    const char *curve_secret;        /* NULL: plain text; else the key file        */
    const char *allow_keys;          /* CURVE client allow-list file               */
    size_t curve_keys;               /* keys in the allow-list (set by the daemon) */
} esg_server_opts_t;

void esg_server_opts_default(esg_server_opts_t *opt);

/* A connection. Everything a connection has done (hello, its bound
   session, the remote surfaces and solves bound to it) belongs to that
   connection, not to its routing id: a later connection with the same
   routing id (chosen with ZMQ_ROUTING_ID) is a new peer with a new `conn`
   serial and starts from nothing. `pin` keeps libzmq's per-connection
   metadata alive, so that `meta` names this connection alone. */
typedef struct {
    unsigned char id[ESG_ROUTE_MAX];
    size_t len;
    uint64_t conn;                   /* serial, never reused by the daemon         */
    const void *meta;                /* esg_in_conn of its messages (NULL: inproc) */
    void *pin;                       /* owned esg_in_pin                           */
    int hello;                       /* said hello                                 */
    char session[24];                /* bound session id, "" when none             */
    char key[41];                    /* CURVE public key (ZAP User-Id), "" if none */
    double last;                     /* last message, esg_rpc_now()                */
    int fd;                          /* connection fd (ZMQ_SRCFD), -1 when unknown */
} esg_peer_t;

/* The outstanding engine call of one worker: a reply is passed to the
   worker only when it answers this call from this connection. */
typedef struct {
    char id[32];                     /* "ev:<worker>:<seq>", "" when none          */
    uint64_t conn;                   /* the engine connection it was sent to       */
} esg_pending_t;

typedef struct {
    unsigned long requests, notifications, replies, errors;
    unsigned long solves, solves_ok, solves_failed, cancels;
    unsigned long evals_forwarded, eval_replies, engine_unreachable;
    unsigned long dropped_replies, stray_replies;
    unsigned long disconnects, orphan_cancels, timeouts, sessions_expired;
    unsigned long state_writes, state_errors, sessions_restored;
    unsigned long connections_evicted;
    unsigned long long bytes_in, bytes_out;
} esg_counters_t;

typedef struct esg_server {
    esg_server_opts_t opt;
    int export_fd;                   /* opt.export_dir opened (O_DIRECTORY), or -1 */
    int state_lock;                  /* flock'ed opt.state_dir/.lock, or -1         */
    void *router;                    /* borrowed ROUTER (owned by esg_daemon.c)    */
    esg_pool_t *pool;                /* borrowed                                   */
    esg_out_t *out;                  /* reply builder, reused                      */
    esg_session_t **sess;            /* owned [nsess]                              */
    size_t nsess, capsess;
    unsigned long sess_serial, job_serial;
    esg_peer_t *peer;                /* [npeer]                                    */
    size_t npeer, cappeer;
    uint64_t conn_serial;            /* last connection serial given               */
    esg_pending_t *pending;          /* [pool size] owned                          */
    esg_counters_t n;
    double t_start;
    int stopping;                    /* shutting down: new solves refused           */
} esg_server_t;

/* Set up / tear down the state (not the sockets). Return 0 or -1. */
int esg_server_init(esg_server_t *srv, const esg_server_opts_t *opt, void *router,
                    esg_pool_t *pool);
void esg_server_fini(esg_server_t *srv);

/* Handle one message received on the ROUTER: frames[0] is the routing id.
   `too_many` says the message had more frames than the limit. */
void esg_server_handle(esg_server_t *srv, const esg_frame_t *frames, size_t nframes,
                       int too_many);

/* The same for the message last received into `in` from the ROUTER: its
   connection (esg_in_conn, esg_in_srcfd for esg_server_peer_gone) and its
   CURVE key (User-Id) come along. */
void esg_server_handle_in(esg_server_t *srv, const esg_in_t *in, int too_many);

/* The connection on fd closed (socket monitor): the solves it asked for
   are cancelled (their resources freed when the worker reports) and the
   peer is forgotten. Its session stays, for a resume. */
void esg_server_peer_gone(esg_server_t *srv, int fd);

/* 1 when a connection on fd has said hello (never evicted for room). */
int esg_server_fd_trusted(const esg_server_t *srv, int fd);

/* Periodic duties, called about every poll wake-up: cancel solves past
   --solve-timeout, close sessions idle longer than --session-idle. */
void esg_server_sweep(esg_server_t *srv);

/* Read the sessions of opt.state_dir back (at start-up). Returns the number
   restored, or -1 when the directory cannot be used. */
long esg_server_restore(esg_server_t *srv);

/* Handle one message from worker k's PAIR (progress, eval, done). */
void esg_server_worker_msg(esg_server_t *srv, int k, const esg_frame_t *frames,
                           size_t nframes);

/* Cancel every job (shutdown); jobs finish through the DONE path. */
void esg_server_cancel_all(esg_server_t *srv);

/* After the pool is joined: answer solves that never finished with
   ESG_RPC_SHUTDOWN and free their jobs. */
void esg_server_abort_jobs(esg_server_t *srv);

#endif
