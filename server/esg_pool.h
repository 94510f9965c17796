/* esg_pool.h: solve jobs and the worker threads that run them. Workers
   talk to the main thread only through one inproc PAIR each: progress
   notifications and engine `eval` requests go up, engine replies come down,
   and "job done" goes up last. The main thread owns every socket to the
   outside world. */
#ifndef ESG_POOL_H
#define ESG_POOL_H

#include "esg_rpc.h"
#include "esg_solve.h"

#include <stdatomic.h>

#define ESG_ROUTE_MAX 255   /* longest ZeroMQ routing id */

/* A connection's address, as jobs and remote surfaces hold it and as the
   [route] frames below carry it: the daemon's 8-byte connection serial
   (little-endian) then the routing id. The pool treats it as opaque bytes;
   the main thread delivers to it only while that very connection lives
   (esg_server.c), so a routing id taken over later reaches nobody. */
#define ESG_ADDR_MAX (8 + ESG_ROUTE_MAX)

/* Tags of the first frame on a worker PAIR. */
enum {
    ESG_POOL_NOTIFY = 'N', /* up:   [route] [message...]  deliver to a client      */
    ESG_POOL_EVAL = 'E',   /* up:   [route] [id] [message...] request to an engine */
    ESG_POOL_DONE = 'D',   /* up:   [esg_job_t *]          the job has finished     */
    ESG_POOL_REPLY = 'R',  /* down: [route] [message...]  an engine's reply        */
    ESG_POOL_GONE = 'X',   /* down: [id text]              the engine is unreachable */
};

struct esg_session;

/* One solve. Made and freed by the main thread; between submit and the
   DONE message the worker owns the outcome fields and the patches. */
typedef struct esg_job {
    char id[24];                     /* "j<serial>"                               */
    struct esg_session *sess;        /* borrowed; busy while the job lives         */
    esg_patch_t **patches;           /* owned array of borrowed patches [np]       */
    int *tfi;                        /* owned [np]: 1 = start from TFI, 0 = warm    */
    size_t np;
    esg_shared_t *shared;            /* owned [nshared]                            */
    size_t nshared;
    esg_solve_opts_t opt;            /* solver options                             */
    int progress;                    /* send progress notifications                */
    int keep_iterate;                /* a cancel keeps the iterate as warm start    */
    esg_patch_t **backup;            /* owned [np]: each patch's grid before the    */
                                     /* solve (NULL: it had none), put back when    */
                                     /* the solve fails or is cancelled             */
    int *was;                        /* owned [np]: solved | warm << 1 before       */
    int any_auto;                    /* some patch has automatic control            */
    /* progress state, worker only */
    int p_levels;                    /* sequencing levels (from the first record)   */
    int p_level;                     /* seq level of the last record (0 = finest)   */
    int p_total;                     /* iterations over every level so far           */
    double p_r1;                     /* residual after the level's first iteration   */
    double p_fraction;               /* overall fraction reported last (monotone)    */
    unsigned char route[ESG_ADDR_MAX];  /* the requesting connection's address     */
    size_t route_len;
    cJSON *req_id;                   /* owned copy of the request id; NULL: notif. */
    atomic_int cancel;               /* main sets it; the solve stops soon after    */
    double eval_timeout;             /* seconds per engine call                    */
    int timed_out;                   /* main: cancelled by --solve-timeout          */
    int orphaned;                    /* main: the requesting connection has gone    */
    /* outcome, written by the worker */
    esg_status status;               /* of the whole job                           */
    esg_error_t err;                 /* details                                    */
    esg_solve_result_t res;          /* owned when status is OK or ENOCONV...      */
    int has_res;                     /* res must be freed                          */
    int engine_failed;               /* the failure came from a remote engine      */
    unsigned long evals;             /* engine calls made                          */
    double t_submit, t_start, t_end; /* esg_rpc_now() stamps                       */
    int worker;                      /* -1 while queued                            */
    struct esg_job *next;            /* queue link                                 */
} esg_job_t;

/* Free a job that is not queued or running; safe on NULL. */
void esg_job_free(esg_job_t *job);

typedef struct esg_pool esg_pool_t;

/* n workers (>= 1) on ZeroMQ context zctx, at most max_queue waiting jobs.
   Binds inproc://esg-worker-<k> for k < n. NULL on failure (err filled). */
esg_pool_t *esg_pool_new(void *zctx, int n, size_t max_queue, esg_error_t *err);

/* Cancels every job, wakes and joins the workers, closes the sockets. Jobs
   still queued are left to the caller (esg_pool_take_queued first). */
void esg_pool_destroy(esg_pool_t **self_p);

int esg_pool_size(const esg_pool_t *self);

/* Main side of worker k's PAIR (poll it; read with esg_in_recv). */
void *esg_pool_socket(const esg_pool_t *self, int k);

/* Queue a job. 0, or -1 when the queue is full. */
int esg_pool_submit(esg_pool_t *self, esg_job_t *job);

/* Remove a job that is still queued: 1 if it was (the caller now owns it
   again), 0 if a worker already has it. */
int esg_pool_unqueue(esg_pool_t *self, esg_job_t *job);

/* Jobs queued / running now. */
void esg_pool_counts(esg_pool_t *self, size_t *queued, size_t *running);

/* ---- for evaluators running inside a job (worker threads only) ---- */

/* The builder of the current worker, reset; NULL when the calling thread is
   not running a job. */
esg_out_t *esg_pool_call_begin(void);

/* Send the request that the caller has put in esg_pool_call_begin()'s
   builder (method `method`, params `params`, owned) to the engine at
   `route` and wait for its reply for at most `timeout` seconds. On ESG_OK,
   *reply holds the decoded reply (result or error); its frames are borrowed
   until the next call; the caller clears it. ESG_EEVAL when the engine
   does not answer in time or is unreachable, ESG_ECANCEL on cancel. */
esg_status esg_pool_call(const void *route, size_t route_len, const char *method,
                         cJSON *params, esg_msg_t *reply, esg_error_t *err);

/* Extra frames in one message at most (replies and requests on the PAIRs). */
#define ESG_POOL_MAX_FRAMES 4096

#endif
