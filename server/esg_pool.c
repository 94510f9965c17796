/* esg_pool.c: the job queue, the worker threads, and the call path from a
   worker to a remote engine through the main thread. */
#include "esg_pool.h"

#include "esg_log.h"
#include "esg_json.h"

#include <errno.h>
#include <math.h>
#include <pthread.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <zmq.h>

typedef struct esg_worker {
    int index;
    esg_pool_t *pool;
    pthread_t thread;
    int started;
    void *sock;                  /* worker side of the PAIR, made in the thread */
    esg_out_t *out;              /* outgoing builder (progress, eval)          */
    esg_in_t *in;                /* incoming replies                           */
    unsigned long seq;           /* eval ids "ev:<index>:<seq>"                */
    esg_job_t *job;              /* running job, or NULL                       */
} esg_worker_t;

struct esg_pool {
    void *zctx;
    int n;
    esg_worker_t *w;             /* [n] */
    void **main_sock;            /* [n] main side of each PAIR                 */
    pthread_mutex_t mu;
    pthread_cond_t cv;
    esg_job_t *head, *tail;      /* queue                                      */
    size_t queued, running, max_queue;
    int quit;
};

static _Thread_local esg_worker_t *current;

void esg_job_free(esg_job_t *job)
{
    if (!job)
        return;
    free(job->patches);
    free(job->tfi);
    for (size_t k = 0; job->backup && k < job->np; k++)
        esg_patch_destroy(&job->backup[k]);
    free(job->backup);
    free(job->was);
    free(job->shared);
    cJSON_Delete(job->req_id);
    if (job->has_res)
        esg_solve_result_free(&job->res);
    free(job);
}

/* ------------------------------------------------------------------ */
/* Worker side                                                         */

/* [tag] [route] ([id]) [message...] up to the main loop. */
static int send_up(esg_worker_t *w, char tag, const void *route, size_t route_len,
                   const char *id)
{
    esg_frame_t pre[3] = {{&tag, 1}, {route, route_len}, {id, id ? strlen(id) : 0}};
    return esg_out_send(w->out, w->sock, pre, id ? 3 : 2, 0);
}

/* The overall fraction done: the levels weighted by their nodes (each
   coarser level a quarter of the next), the current level by how far its
   residual has come down, in decades, from its first iteration's toward
   its tolerance; never below the last one sent. */
static double progress_fraction(esg_job_t *job, const esg_iter_t *it)
{
    if (job->p_levels == 0)   /* the first record comes from the coarsest level */
        job->p_levels = it->level + 1;
    if (job->p_total == 0 || it->level != job->p_level || it->iter == 1) {
        job->p_level = it->level;
        job->p_r1 = it->residual;
    }
    job->p_total++;
    const double tol = it->level ? fmax(job->opt.tol, 1e-6) : job->opt.tol;
    double in = 0;
    if (it->residual <= tol)
        in = 1;
    else if (job->p_r1 > tol && it->residual < job->p_r1)
        in = log(job->p_r1 / it->residual) / log(job->p_r1 / tol);
    double total = 0, done = 0;
    for (int l = 0; l < job->p_levels; l++) {
        double wl = ldexp(1.0, -2 * l);
        total += wl;
        if (l > it->level)
            done += wl;
        else if (l == it->level)
            done += wl * fmin(fmax(in, 0), 1);
    }
    double fr = done / total;
    if (fr < job->p_fraction)
        fr = job->p_fraction;
    job->p_fraction = fr;
    return fr;
}

static int progress_cb(void *ctx, const esg_iter_t *it)
{
    esg_worker_t *w = ctx;
    esg_job_t *job = w->job;
    if (!it->untangle) {
        double fr = progress_fraction(job, it);
        if (!job->progress || !job->req_id)
            return atomic_load(&job->cancel);
        esg_out_reset(w->out);
        cJSON *p = cJSON_CreateObject();
        /* level counts from 1 (the coarsest) up to levels (the grid asked for) */
        if (p && cJSON_AddStringToObject(p, "job", job->id) &&
            cJSON_AddNumberToObject(p, "iteration", it->iter) &&
            cJSON_AddNumberToObject(p, "level", job->p_levels - it->level) &&
            cJSON_AddNumberToObject(p, "levels", job->p_levels) &&
            cJSON_AddNumberToObject(p, "iterations_total", job->p_total) &&
            esg_json_add_number(p, "fraction", fr) &&
            esg_json_add_number(p, "residual", it->residual) &&
            esg_json_add_number(p, "step", it->step) &&
            esg_json_add_number(p, "lambda", it->lambda) &&
            (!job->any_auto || cJSON_AddBoolToObject(p, "frozen", it->frozen)) &&
            esg_json_add_number(p, "elapsed", it->elapsed)) {
            if (esg_out_notification(w->out, "progress", p) == 0)
                send_up(w, ESG_POOL_NOTIFY, job->route, job->route_len, NULL);
        } else {
            cJSON_Delete(p);
        }
    }
    return atomic_load(&job->cancel);
}

static void run_job(esg_worker_t *w, esg_job_t *job)
{
    w->job = job;
    job->t_start = esg_rpc_now();
    esg_status st = ESG_OK;
    for (size_t k = 0; k < job->np && st == ESG_OK; k++) {
        st = job->tfi[k] ? esg_patch_init_tfi(job->patches[k], &job->err)
                         : esg_patch_evaluate(job->patches[k], &job->err);
        if (st != ESG_OK)
            esg_error_prefix(&job->err, "patch '%s': %s: ", job->patches[k]->name,
                             job->tfi[k] ? "initial grid" : "warm start");
    }
    if (st == ESG_OK && atomic_load(&job->cancel))
        st = esg_error_set(&job->err, ESG_ECANCEL, "cancelled before the first iteration");
    if (st == ESG_OK) {
        /* A warm start is already near its solution: grid sequencing would
           restrict it to a coarse level and throw that away, and the
           elliptic-edges start would refill its interior by TFI. */
        esg_solve_opts_t opt = job->opt;
        int warm = 0;
        for (size_t k = 0; k < job->np; k++)
            warm |= !job->tfi[k];
        if (warm && opt.sequencing == -1)
            opt.sequencing = 0;
        int *ell = calloc(job->np ? job->np : 1, sizeof *ell);
        for (size_t k = 0; ell && k < job->np; k++) {
            ell[k] = job->patches[k]->elliptic_edges;
            if (!job->tfi[k])
                job->patches[k]->elliptic_edges = 0;
        }
        memset(&job->res, 0, sizeof job->res);
        st = esg_solve(job->patches, job->np, job->shared, job->nshared, &opt, progress_cb, w,
                       &job->res, &job->err);
        for (size_t k = 0; ell && k < job->np; k++)
            job->patches[k]->elliptic_edges = ell[k];
        free(ell);
        job->has_res = 1;
    }
    job->status = st;
    if (st != ESG_OK && job->err.status != st)
        job->err.status = st;
    job->t_end = esg_rpc_now();
    w->job = NULL;
}

static void *worker_main(void *arg)
{
    esg_worker_t *w = arg;
    current = w;
    char ep[64];
    snprintf(ep, sizeof ep, "inproc://esg-worker-%d", w->index);
    w->sock = zmq_socket(w->pool->zctx, ZMQ_PAIR);
    /* A send never blocks a worker for long: at shutdown the main thread
       stops reading, and a worker stuck on a full pipe could not be joined. */
    int linger = 0, sndtimeo = 5000;
    if (w->sock) {
        zmq_setsockopt(w->sock, ZMQ_LINGER, &linger, sizeof linger);
        zmq_setsockopt(w->sock, ZMQ_SNDTIMEO, &sndtimeo, sizeof sndtimeo);
    }
    if (!w->sock || zmq_connect(w->sock, ep)) {
        esg_log(ESG_LOG_ERROR, "worker %d: cannot connect %s: %s", w->index, ep,
                zmq_strerror(errno));
        if (w->sock)
            zmq_close(w->sock);
        w->sock = NULL;
        return NULL;
    }
    esg_pool_t *pool = w->pool;
    for (;;) {
        pthread_mutex_lock(&pool->mu);
        while (!pool->quit && !pool->head)
            pthread_cond_wait(&pool->cv, &pool->mu);
        if (pool->quit) {
            pthread_mutex_unlock(&pool->mu);
            break;
        }
        esg_job_t *job = pool->head;
        pool->head = job->next;
        if (!pool->head)
            pool->tail = NULL;
        job->next = NULL;
        job->worker = w->index;
        pool->queued--;
        pool->running++;
        pthread_mutex_unlock(&pool->mu);

        run_job(w, job);

        pthread_mutex_lock(&pool->mu);
        pool->running--;
        pthread_mutex_unlock(&pool->mu);
        char tag = ESG_POOL_DONE;
        if (zmq_send(w->sock, &tag, 1, ZMQ_SNDMORE) < 0 ||
            zmq_send(w->sock, &job, sizeof job, 0) < 0)
            esg_log(ESG_LOG_ERROR, "worker %d: lost the done message of %s", w->index, job->id);
    }
    zmq_close(w->sock);
    w->sock = NULL;
    return NULL;
}

esg_out_t *esg_pool_call_begin(void)
{
    if (!current || !current->job)
        return NULL;
    esg_out_reset(current->out);
    return current->out;
}

esg_status esg_pool_call(const void *route, size_t route_len, const char *method,
                         cJSON *params, esg_msg_t *reply, esg_error_t *err)
{
    esg_worker_t *w = current;
    memset(reply, 0, sizeof *reply);
    if (!w || !w->job) {
        cJSON_Delete(params);
        return esg_error_set(err, ESG_EEVAL, "remote evaluation outside a solve job");
    }
    esg_job_t *job = w->job;
    char idtext[48];
    snprintf(idtext, sizeof idtext, "ev:%d:%lu", w->index, ++w->seq);
    cJSON *id = cJSON_CreateString(idtext);
    if (!id || esg_out_request(w->out, id, method, params)) {
        cJSON_Delete(id);
        return esg_error_set(err, ESG_ENOMEM, "out of memory building an %s request", method);
    }
    cJSON_Delete(id);
    job->evals++;
    if (send_up(w, ESG_POOL_EVAL, route, route_len, idtext))
        return esg_error_set(err, ESG_EEVAL, "cannot reach the main loop: %s",
                             zmq_strerror(errno));
    double deadline = esg_rpc_now() + job->eval_timeout;
    for (;;) {
        if (atomic_load(&job->cancel))
            return esg_error_set(err, ESG_ECANCEL, "cancelled while waiting for the engine");
        double left = deadline - esg_rpc_now();
        if (left <= 0) {
            job->engine_failed = 1;
            return esg_error_set(err, ESG_EEVAL,
                                 "the engine did not answer %s %s within %g s (--eval-timeout)",
                                 method, idtext, job->eval_timeout);
        }
        zmq_pollitem_t it = {w->sock, 0, ZMQ_POLLIN, 0};
        long ms = (long)(left * 1000.0) + 1;
        if (ms > 100)
            ms = 100;   /* wake up for cancels */
        int rc = zmq_poll(&it, 1, ms);
        if (rc <= 0)
            continue;
        int nf = esg_in_recv(w->in, w->sock, ZMQ_DONTWAIT);
        if (nf == 0)
            continue;
        const esg_frame_t *fr = esg_in_frames(w->in);
        size_t n = esg_in_count(w->in);
        if (nf < 0 || n < 2 || fr[0].size != 1)
            continue;
        char tag = *(const char *)fr[0].data;
        if (tag == ESG_POOL_GONE) {
            if (fr[1].size == strlen(idtext) && memcmp(fr[1].data, idtext, fr[1].size) == 0) {
                job->engine_failed = 1;
                return esg_error_set(err, ESG_EEVAL,
                                     "no engine connection serves it (gone, or not registered "
                                     "again since it went: an engine resumes the session and "
                                     "defines the surface)");
            }
            continue;
        }
        if (tag != ESG_POOL_REPLY || n < 3)
            continue;
        /* A reply from another connection, or a late one, is not ours. */
        if (fr[1].size != route_len || memcmp(fr[1].data, route, route_len) != 0)
            continue;
        esg_rpc_fault_t f = {0};
        if (esg_msg_decode(fr + 2, n - 2, reply, &f)) {
            esg_msg_clear(reply);
            continue;
        }
        if (!cJSON_IsString(reply->id) || strcmp(reply->id->valuestring, idtext) != 0) {
            esg_msg_clear(reply);
            continue;
        }
        return ESG_OK;
    }
}

/* ------------------------------------------------------------------ */
/* Main side                                                           */

esg_pool_t *esg_pool_new(void *zctx, int n, size_t max_queue, esg_error_t *err)
{
    if (n < 1)
        n = 1;
    esg_pool_t *self = calloc(1, sizeof *self);
    if (!self) {
        esg_error_set(err, ESG_ENOMEM, "pool: out of memory");
        return NULL;
    }
    self->zctx = zctx;
    self->n = n;
    self->max_queue = max_queue;
    pthread_mutex_init(&self->mu, NULL);
    pthread_cond_init(&self->cv, NULL);
    self->w = calloc((size_t)n, sizeof *self->w);
    self->main_sock = calloc((size_t)n, sizeof *self->main_sock);
    if (!self->w || !self->main_sock) {
        esg_error_set(err, ESG_ENOMEM, "pool: out of memory");
        goto fail;
    }
    for (int k = 0; k < n; k++) {
        char ep[64];
        snprintf(ep, sizeof ep, "inproc://esg-worker-%d", k);
        self->main_sock[k] = zmq_socket(zctx, ZMQ_PAIR);
        int linger = 0;
        if (!self->main_sock[k] ||
            zmq_setsockopt(self->main_sock[k], ZMQ_LINGER, &linger, sizeof linger) ||
            zmq_bind(self->main_sock[k], ep)) {
            esg_error_set(err, ESG_EIO, "pool: cannot bind %s: %s", ep, zmq_strerror(errno));
            goto fail;
        }
        esg_worker_t *w = &self->w[k];
        w->index = k;
        w->pool = self;
        w->out = esg_out_new();
        w->in = esg_in_new(ESG_POOL_MAX_FRAMES);
        if (!w->out || !w->in) {
            esg_error_set(err, ESG_ENOMEM, "pool: out of memory");
            goto fail;
        }
    }
    for (int k = 0; k < n; k++) {
        if (pthread_create(&self->w[k].thread, NULL, worker_main, &self->w[k])) {
            esg_error_set(err, ESG_ENOMEM, "pool: cannot start worker %d", k);
            goto fail;
        }
        self->w[k].started = 1;
    }
    return self;
fail:
    esg_pool_destroy(&self);
    return NULL;
}

void esg_pool_destroy(esg_pool_t **self_p)
{
    if (!self_p || !*self_p)
        return;
    esg_pool_t *self = *self_p;
    pthread_mutex_lock(&self->mu);
    self->quit = 1;
    for (int k = 0; self->w && k < self->n; k++)
        if (self->w[k].job)
            atomic_store(&self->w[k].job->cancel, 1);
    pthread_cond_broadcast(&self->cv);
    pthread_mutex_unlock(&self->mu);
    for (int k = 0; self->w && k < self->n; k++)
        if (self->w[k].started)
            pthread_join(self->w[k].thread, NULL);
    for (int k = 0; k < self->n; k++) {
        if (self->main_sock && self->main_sock[k])
            zmq_close(self->main_sock[k]);
        if (self->w) {
            esg_out_destroy(&self->w[k].out);
            esg_in_destroy(&self->w[k].in);
        }
    }
    pthread_mutex_destroy(&self->mu);
    pthread_cond_destroy(&self->cv);
    free(self->w);
    free(self->main_sock);
    free(self);
    *self_p = NULL;
}

int esg_pool_size(const esg_pool_t *self)
{
    return self->n;
}

void *esg_pool_socket(const esg_pool_t *self, int k)
{
    return k >= 0 && k < self->n ? self->main_sock[k] : NULL;
}

int esg_pool_submit(esg_pool_t *self, esg_job_t *job)
{
    pthread_mutex_lock(&self->mu);
    if (self->queued >= self->max_queue || self->quit) {
        pthread_mutex_unlock(&self->mu);
        return -1;
    }
    job->next = NULL;
    job->worker = -1;
    job->t_submit = esg_rpc_now();
    if (self->tail)
        self->tail->next = job;
    else
        self->head = job;
    self->tail = job;
    self->queued++;
    pthread_cond_signal(&self->cv);
    pthread_mutex_unlock(&self->mu);
    return 0;
}

int esg_pool_unqueue(esg_pool_t *self, esg_job_t *job)
{
    int found = 0;
    pthread_mutex_lock(&self->mu);
    esg_job_t **pp = &self->head, *prev = NULL;
    while (*pp) {
        if (*pp == job) {
            *pp = job->next;
            if (self->tail == job)
                self->tail = prev;
            job->next = NULL;
            self->queued--;
            found = 1;
            break;
        }
        prev = *pp;
        pp = &(*pp)->next;
    }
    pthread_mutex_unlock(&self->mu);
    return found;
}

void esg_pool_counts(esg_pool_t *self, size_t *queued, size_t *running)
{
    pthread_mutex_lock(&self->mu);
    *queued = self->queued;
    *running = self->running;
    pthread_mutex_unlock(&self->mu);
}
