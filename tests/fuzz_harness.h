/* fuzz_harness.h: an in-process esgd for fuzzing and bad-input tables: the
   real dispatcher (esg_server_handle) and worker pool over an inproc ROUTER,
   fed frames directly (no socket on the way in), its replies read back from
   a DEALER and checked to be proper JSON-RPC replies. Shared by
   tests/test_fuzz.c and the libFuzzer target tests/fuzz/fuzz_rpc.c. */
#ifndef FUZZ_HARNESS_H
#define FUZZ_HARNESS_H

#include "esg_json.h"
#include "esg_log.h"
#include "esg_rpc.h"
#include "esg_server.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <zmq.h>

#define FH_ROUTE "fuzz-peer"
#define FH_MAX_FRAMES 64

typedef struct {
    void *ctx, *router, *dealer;
    esg_pool_t *pool;
    esg_server_t srv;
    esg_in_t *win, *din;                  /* worker and DEALER receive buffers */
    unsigned long replies, errors, bad;   /* replies seen; errors among them; malformed */
    char last_bad[256];
    int last_code;                        /* code of the last error reply (0: result) */
    char last_id[64];                     /* id of the last reply, as JSON text */
    char want[64];                        /* a probe's id, as JSON text */
    int want_got, want_code;              /* its reply came; its code */
} fh_t;

static int fh_open(fh_t *h, int threads)
{
    memset(h, 0, sizeof *h);
    esg_log_setup("esgd-fuzz", getenv("ESG_FUZZ_VERBOSE") ? ESG_LOG_DEBUG : ESG_LOG_ERROR);
    h->ctx = zmq_ctx_new();
    h->router = zmq_socket(h->ctx, ZMQ_ROUTER);
    h->dealer = zmq_socket(h->ctx, ZMQ_DEALER);
    int one = 1, zero = 0;
    zmq_setsockopt(h->router, ZMQ_ROUTER_MANDATORY, &one, sizeof one);
    zmq_setsockopt(h->router, ZMQ_LINGER, &zero, sizeof zero);
    zmq_setsockopt(h->dealer, ZMQ_LINGER, &zero, sizeof zero);
    zmq_setsockopt(h->dealer, ZMQ_ROUTING_ID, FH_ROUTE, strlen(FH_ROUTE));
    if (zmq_bind(h->router, "inproc://fuzz-router") || zmq_connect(h->dealer, "inproc://fuzz-router"))
        return -1;
    /* One message through, so that the ROUTER knows the DEALER's id. */
    char buf[16];
    zmq_send(h->dealer, "x", 1, 0);
    if (zmq_recv(h->router, buf, sizeof buf, 0) < 0 || zmq_recv(h->router, buf, sizeof buf, 0) < 0)
        return -1;
    esg_error_t e = {0};
    h->pool = esg_pool_new(h->ctx, threads, 4, &e);
    if (!h->pool)
        return -1;
    esg_server_opts_t o;
    esg_server_opts_default(&o);
    o.threads = threads;
    o.max_frames = FH_MAX_FRAMES;
    o.max_patch_nodes = 40000;
    o.max_session_nodes = 80000;
    o.max_lattice_nodes = 40000;
    o.max_sessions = (size_t)1 << 20;
    o.eval_timeout = 0.5;
    if (esg_server_init(&h->srv, &o, h->router, h->pool))
        return -1;
    h->win = esg_in_new(ESG_POOL_MAX_FRAMES + 3);
    h->din = esg_in_new(8192);
    return h->win && h->din ? 0 : -1;
}

static void fh_close(fh_t *h)
{
    esg_server_cancel_all(&h->srv);
    esg_pool_destroy(&h->pool);
    esg_server_abort_jobs(&h->srv);
    esg_server_fini(&h->srv);
    esg_in_destroy(&h->win);
    esg_in_destroy(&h->din);
    zmq_close(h->dealer);
    zmq_close(h->router);
    zmq_ctx_term(h->ctx);
}

/* Check one message the DEALER got: a JSON-RPC 2.0 reply (result or error
   with a standard or project code) or a progress notification. */
static void fh_check(fh_t *h, const esg_frame_t *fr, size_t n)
{
    esg_msg_t m;
    esg_rpc_fault_t f = {0};
    if (esg_msg_decode(fr, n, &m, &f)) {
        h->bad++;
        snprintf(h->last_bad, sizeof h->last_bad, "undecodable reply: %.200s", f.msg);
        esg_msg_clear(&m);
        return;
    }
    if (m.kind == ESG_MSG_NOTIFICATION && strcmp(m.method, "progress") == 0) {
        esg_msg_clear(&m);
        return;
    }
    if (m.kind != ESG_MSG_RESULT && m.kind != ESG_MSG_ERROR) {
        h->bad++;
        snprintf(h->last_bad, sizeof h->last_bad, "not a reply");
    } else if (m.kind == ESG_MSG_ERROR) {
        int c = m.err_code;
        int known = c == -32700 || (c <= -32600 && c >= -32603) || (c <= -32000 && c >= -32099);
        if (!known || !m.err_message[0]) {
            h->bad++;
            snprintf(h->last_bad, sizeof h->last_bad, "error code %d, message %.200s", c,
                     m.err_message);
        }
        h->errors++;
        h->last_code = c;
    } else {
        h->last_code = 0;
    }
    h->replies++;
    char *id = cJSON_PrintUnformatted(cJSON_GetObjectItemCaseSensitive(m.root, "id"));
    snprintf(h->last_id, sizeof h->last_id, "%s", id ? id : "");
    free(id);
    if (h->want[0] && strcmp(h->last_id, h->want) == 0) {
        h->want_got = 1;
        h->want_code = h->last_code;
    }
    esg_msg_clear(&m);
}

/* Serve the workers and read every reply that is there, for up to ms. */
static void fh_pump(fh_t *h, int ms)
{
    esg_in_t *in = h->din;
    int nw = esg_pool_size(h->pool);
    zmq_pollitem_t it[17];
    int ni = 0;
    it[ni++] = (zmq_pollitem_t){h->dealer, 0, ZMQ_POLLIN, 0};
    for (int k = 0; k < nw && ni < 17; k++)
        it[ni++] = (zmq_pollitem_t){esg_pool_socket(h->pool, k), 0, ZMQ_POLLIN, 0};
    double end = esg_rpc_now() + ms / 1000.0;
    for (;;) {
        double left = end - esg_rpc_now();
        if (zmq_poll(it, ni, left > 0 ? (long)(left * 1000) : 0) <= 0)
            break;
        for (int k = 1; k < ni; k++)
            while ((it[k].revents & ZMQ_POLLIN) && esg_in_recv(h->win, it[k].socket, ZMQ_DONTWAIT) > 0)
                esg_server_worker_msg(&h->srv, k - 1, esg_in_frames(h->win), esg_in_count(h->win));
        int got;
        while ((got = esg_in_recv(in, h->dealer, ZMQ_DONTWAIT)) != 0) {
            if (got > 0)
                fh_check(h, esg_in_frames(in), esg_in_count(in));
            else
                h->bad++;
        }
        if (left <= 0)
            break;
    }
}

/* Feed one message (frames without the routing id) to the dispatcher. */
static void fh_feed(fh_t *h, const esg_frame_t *fr, size_t n, int too_many)
{
    esg_frame_t all[FH_MAX_FRAMES + 1];
    all[0] = (esg_frame_t){FH_ROUTE, strlen(FH_ROUTE)};
    size_t m = n < FH_MAX_FRAMES ? n : FH_MAX_FRAMES;
    for (size_t k = 0; k < m; k++)
        all[k + 1] = fr[k];
    esg_server_handle(&h->srv, all, m + 1, too_many || n > FH_MAX_FRAMES);
}

static void fh_feed_text(fh_t *h, const char *text)
{
    esg_frame_t f = {text, strlen(text)};
    fh_feed(h, &f, 1, 0);
}

/* A valid request with a fresh id, answered at once: 1 when its reply came
   and had the expected code (0 = a result). */
static int fh_probe(fh_t *h, const char *method, const char *params, int code)
{
    static unsigned long seq;
    char text[4096];
    snprintf(text, sizeof text, "{\"jsonrpc\":\"2.0\",\"id\":\"probe-%lu\",\"method\":\"%s\"%s%s}",
             ++seq, method, params ? ",\"params\":" : "", params ? params : "");
    snprintf(h->want, sizeof h->want, "\"probe-%lu\"", seq);
    h->want_got = 0;
    fh_feed_text(h, text);
    fh_pump(h, 0);
    h->want[0] = '\0';
    return h->want_got && h->want_code == code;
}

/* A fuzz input as frames: frame texts separated by FH_SEP. */
#define FH_SEP "\0FRAME\0"
#define FH_SEP_LEN 7

static void fh_feed_blob(fh_t *h, const unsigned char *data, size_t len)
{
    esg_frame_t fr[FH_MAX_FRAMES + 1];
    size_t n = 0, start = 0;
    for (size_t k = 0; k + FH_SEP_LEN <= len && n < FH_MAX_FRAMES; k++)
        if (memcmp(data + k, FH_SEP, FH_SEP_LEN) == 0) {
            fr[n++] = (esg_frame_t){data + start, k - start};
            start = k + FH_SEP_LEN;
            k += FH_SEP_LEN - 1;
        }
    fr[n++] = (esg_frame_t){data + start, len - start};
    fh_feed(h, fr, n, 0);
    fh_pump(h, 0);
}

#endif
