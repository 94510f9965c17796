/* esg_client.c: libesgclient: a DEALER connection to esgd, calls with bulk
   frames, notifications, and requests served while waiting. */
#include "esg_client.h"

#include "esg_file.h"
#include "esg_json.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include <zmq.h>

/* Frames kept per incoming message; more are drained and the message is
   dropped (an eval batch of 4M points is 576 frames of 1 MB). */
#define CLIENT_MAX_FRAMES 8192

struct esg_client {
    void *ctx;                   /* owned ZeroMQ context                     */
    void *sock;                  /* DEALER                                   */
    esg_out_t *out;              /* requests                                 */
    esg_out_t *sout;             /* replies to the daemon's requests          */
    esg_in_t *in;                /* received messages                        */
    unsigned long seq;           /* request ids "c<seq>"                      */
    cJSON *hello;                /* owned hello result                        */
    esg_client_notify_fn on_notify;
    void *notify_ctx;
    esg_client_request_fn on_request;
    void *request_ctx;
    unsigned long dropped;
};

static int transport(esg_rpc_fault_t *f, const char *what)
{
    return esg_rpc_fault(f, ESG_CLIENT_ETRANSPORT, "%s: %s", what, zmq_strerror(errno));
}

esg_out_t *esg_client_out(esg_client_t *self)
{
    return self->out;
}

const cJSON *esg_client_hello(const esg_client_t *self)
{
    return self->hello;
}

void esg_client_on_notify(esg_client_t *self, esg_client_notify_fn fn, void *ctx)
{
    self->on_notify = fn;
    self->notify_ctx = ctx;
}

void esg_client_on_request(esg_client_t *self, esg_client_request_fn fn, void *ctx)
{
    self->on_request = fn;
    self->request_ctx = ctx;
}

unsigned long esg_client_dropped(const esg_client_t *self)
{
    return self->dropped;
}

const char *esg_client_str(const cJSON *obj, const char *key)
{
    const cJSON *x = cJSON_GetObjectItemCaseSensitive(obj, key);
    return cJSON_IsString(x) ? x->valuestring : NULL;
}

double esg_client_num(const cJSON *obj, const char *key)
{
    const cJSON *x = cJSON_GetObjectItemCaseSensitive(obj, key);
    return cJSON_IsNumber(x) ? x->valuedouble : NAN;
}

void esg_client_destroy(esg_client_t **self_p)
{
    if (!self_p || !*self_p)
        return;
    esg_client_t *self = *self_p;
    if (self->sock)
        zmq_close(self->sock);
    if (self->ctx)
        zmq_ctx_term(self->ctx);
    esg_out_destroy(&self->out);
    esg_out_destroy(&self->sout);
    esg_in_destroy(&self->in);
    cJSON_Delete(self->hello);
    free(self);
    *self_p = NULL;
}

/* Frame 0 of self->out is set: send it with the bulk frames, then forget
   them. */
static int send_out(esg_client_t *self, esg_out_t *out, esg_rpc_fault_t *f)
{
    int rc = esg_out_send(out, self->sock, NULL, 0, 0);
    esg_out_reset(out);
    return rc ? transport(f, "send") : 0;
}

static int send_request(esg_client_t *self, const char *method, cJSON *params, cJSON **id_out,
                        esg_rpc_fault_t *f)
{
    char idtext[32];
    snprintf(idtext, sizeof idtext, "c%lu", ++self->seq);
    cJSON *id = cJSON_CreateString(idtext);
    if (!id) {
        cJSON_Delete(params);
        esg_out_reset(self->out);
        return esg_rpc_fault(f, ESG_CLIENT_ENOMEM, "out of memory");
    }
    if (esg_out_request(self->out, id, method, params)) {
        cJSON_Delete(id);
        esg_out_reset(self->out);
        return esg_rpc_fault(f, ESG_CLIENT_ENOMEM, "out of memory building %s", method);
    }
    int rc = send_out(self, self->out, f);
    if (rc || !id_out)
        cJSON_Delete(id);
    else
        *id_out = id;
    return rc;
}

int esg_client_send(esg_client_t *self, const char *method, cJSON *params, esg_rpc_fault_t *f)
{
    return send_request(self, method, params, NULL, f);
}

int esg_client_notify(esg_client_t *self, const char *method, cJSON *params,
                      esg_rpc_fault_t *f)
{
    if (esg_out_notification(self->out, method, params)) {
        esg_out_reset(self->out);
        return esg_rpc_fault(f, ESG_CLIENT_ENOMEM, "out of memory building %s", method);
    }
    return send_out(self, self->out, f);
}

/* Answer one request of the daemon's through the request callback. */
static void serve_request(esg_client_t *self, const esg_msg_t *m)
{
    esg_rpc_fault_t rf = {0};
    cJSON *result = NULL;
    esg_out_reset(self->sout);
    int rc;
    if (!self->on_request)
        rc = esg_rpc_fault(&rf, ESG_RPC_METHOD_NOT_FOUND, "this client serves no \"%s\"",
                           m->method);
    else
        rc = self->on_request(self->request_ctx, m, self->sout, &result, &rf);
    if (rc) {
        cJSON_Delete(result);
        if (!rf.code)
            rf.code = rc;
        if (esg_out_error(self->sout, m->id, &rf) == 0)
            send_out(self, self->sout, NULL);
    } else if (esg_out_result(self->sout, m->id, result) == 0) {
        send_out(self, self->sout, NULL);
    }
    esg_out_reset(self->sout);
}

/* Wait up to ms for one message and decode it into *m (0), or return
   ESG_CLIENT_ETIMEOUT / ESG_CLIENT_ETRANSPORT. Malformed messages are
   dropped and waited past. */
static int receive(esg_client_t *self, long ms, esg_msg_t *m, esg_rpc_fault_t *f)
{
    zmq_pollitem_t it = {self->sock, 0, ZMQ_POLLIN, 0};
    int n = zmq_poll(&it, 1, ms < 0 ? 0 : ms);
    if (n < 0)
        return errno == EINTR ? ESG_CLIENT_ETIMEOUT : transport(f, "poll");
    if (n == 0)
        return ESG_CLIENT_ETIMEOUT;
    int nf = esg_in_recv(self->in, self->sock, ZMQ_DONTWAIT);
    if (nf == 0)
        return ESG_CLIENT_ETIMEOUT;
    if (nf == -1)
        return transport(f, "receive");
    if (nf == -2) {
        self->dropped++;
        return ESG_CLIENT_ETIMEOUT;
    }
    esg_rpc_fault_t df = {0};
    if (esg_msg_decode(esg_in_frames(self->in), esg_in_count(self->in), m, &df)) {
        esg_msg_clear(m);
        self->dropped++;
        return ESG_CLIENT_ETIMEOUT;
    }
    return 0;
}

/* Handle a message that is not the reply being waited for. */
static void dispatch(esg_client_t *self, esg_msg_t *m)
{
    if (m->kind == ESG_MSG_REQUEST)
        serve_request(self, m);
    else if (m->kind == ESG_MSG_NOTIFICATION && self->on_notify)
        self->on_notify(self->notify_ctx, m);
    else if (m->kind == ESG_MSG_RESULT || m->kind == ESG_MSG_ERROR)
        self->dropped++;   /* a reply to a request sent without waiting */
    esg_msg_clear(m);
}

static long ms_left(double deadline)
{
    double left = deadline - esg_rpc_now();
    return left <= 0 ? 0 : (long)(left * 1000.0) + 1;
}

int esg_client_call(esg_client_t *self, const char *method, cJSON *params, double timeout,
                    esg_msg_t *reply, esg_rpc_fault_t *f)
{
    memset(reply, 0, sizeof *reply);
    cJSON *id = NULL;
    int rc = send_request(self, method, params, &id, f);
    if (rc)
        return rc;
    double deadline = esg_rpc_now() + timeout;
    for (;;) {
        long ms = ms_left(deadline);
        if (ms == 0) {
            rc = esg_rpc_fault(f, ESG_CLIENT_ETIMEOUT, "%s: no answer from the daemon in %g s",
                               method, timeout);
            break;
        }
        esg_msg_t m;
        rc = receive(self, ms, &m, f);
        if (rc == ESG_CLIENT_ETIMEOUT)
            continue;
        if (rc)
            break;
        if ((m.kind == ESG_MSG_RESULT || m.kind == ESG_MSG_ERROR) &&
            esg_rpc_id_equal(m.id, id)) {
            if (m.kind == ESG_MSG_RESULT) {
                *reply = m;
                rc = 0;
            } else {
                rc = m.err_code ? m.err_code : ESG_RPC_INTERNAL_ERROR;
                esg_rpc_fault(f, rc, "%s", m.err_message);
                esg_msg_clear(&m);
            }
            break;
        }
        dispatch(self, &m);
        deadline = esg_rpc_now() + timeout;   /* the daemon is alive */
    }
    cJSON_Delete(id);
    return rc;
}

int esg_client_serve(esg_client_t *self, double timeout, esg_rpc_fault_t *f)
{
    double deadline = esg_rpc_now() + timeout;
    for (;;) {
        esg_msg_t m;
        int rc = receive(self, ms_left(deadline), &m, f);
        if (rc == 0) {
            dispatch(self, &m);
            return 0;
        }
        if (rc != ESG_CLIENT_ETIMEOUT || ms_left(deadline) == 0)
            return rc == ESG_CLIENT_ETIMEOUT
                       ? esg_rpc_fault(f, rc, "no message in %g s", timeout)
                       : rc;
    }
}

/* A Z85 key: `spec` itself when it is one, else the first non-comment line
   of the file it names. 0, or -1 with f filled. */
static int read_key(const char *spec, const char *what, char out[41], esg_rpc_fault_t *f)
{
    unsigned char bin[32];
    if (strlen(spec) == 40 && zmq_z85_decode(bin, spec)) {
        memcpy(out, spec, 41);
        return 0;
    }
    FILE *fp = fopen(spec, "r");
    if (!fp)
        return esg_rpc_fault(f, ESG_CLIENT_ETRANSPORT, "%s %s: %s", what, spec, strerror(errno)),
               -1;
    char line[512];
    int rc = -1;
    while (fgets(line, sizeof line, fp)) {
        char *k = line + strspn(line, " \t");
        k[strcspn(k, " \t\r\n")] = '\0';
        if (!k[0] || k[0] == '#')
            continue;
        if (strlen(k) == 40 && zmq_z85_decode(bin, k)) {
            memcpy(out, k, 41);
            rc = 0;
        }
        break;
    }
    fclose(fp);
    if (rc)
        esg_rpc_fault(f, ESG_CLIENT_ETRANSPORT, "%s %s: no 40-character Z85 key", what, spec);
    return rc;
}

/* CURVE client options on the DEALER, from opts or the environment. */
static int set_curve(void *sock, const esg_client_opts_t *o, esg_rpc_fault_t *f)
{
    char server[41], pub[41], sec[41];
    const char *sk = o && o->curve_server_key ? o->curve_server_key : getenv("ESG_CURVE_SERVER_KEY");
    if (!sk || !sk[0])
        return 0;
    if (read_key(sk, "the daemon's public key", server, f))
        return -1;
    if (o && o->curve_public && o->curve_secret) {
        if (read_key(o->curve_public, "client public key", pub, f) ||
            read_key(o->curve_secret, "client secret key", sec, f))
            return -1;
    } else if (getenv("ESG_CURVE_KEY") && getenv("ESG_CURVE_KEY")[0]) {
        if (read_key(getenv("ESG_CURVE_KEY"), "ESG_CURVE_KEY", sec, f))
            return -1;
        if (zmq_curve_public(pub, sec))
            return transport(f, "CURVE public key"), -1;
    } else if (zmq_curve_keypair(pub, sec)) {
        return transport(f, "CURVE key pair"), -1;
    }
    if (zmq_setsockopt(sock, ZMQ_CURVE_SERVERKEY, server, 40) ||
        zmq_setsockopt(sock, ZMQ_CURVE_PUBLICKEY, pub, 40) ||
        zmq_setsockopt(sock, ZMQ_CURVE_SECRETKEY, sec, 40))
        return transport(f, "CURVE options"), -1;
    return 0;
}

esg_client_t *esg_client_connect(const char *endpoint, const char *name, double timeout,
                                 esg_rpc_fault_t *f)
{
    return esg_client_connect_opts(endpoint, name, timeout, NULL, f);
}

esg_client_t *esg_client_connect_opts(const char *endpoint, const char *name, double timeout,
                                      const esg_client_opts_t *opts, esg_rpc_fault_t *f)
{
    esg_client_t *self = calloc(1, sizeof *self);
    if (!self) {
        esg_rpc_fault(f, ESG_CLIENT_ENOMEM, "out of memory");
        return NULL;
    }
    self->ctx = zmq_ctx_new();
    self->out = esg_out_new();
    self->sout = esg_out_new();
    self->in = esg_in_new(CLIENT_MAX_FRAMES);
    if (!self->ctx || !self->out || !self->sout || !self->in) {
        esg_rpc_fault(f, ESG_CLIENT_ENOMEM, "out of memory");
        goto fail;
    }
    self->sock = zmq_socket(self->ctx, ZMQ_DEALER);
    int linger = 200, sndtimeo = 10000;
    if (!self->sock || zmq_setsockopt(self->sock, ZMQ_LINGER, &linger, sizeof linger) ||
        zmq_setsockopt(self->sock, ZMQ_SNDTIMEO, &sndtimeo, sizeof sndtimeo)) {
        transport(f, "socket");
        goto fail;
    }
    if (set_curve(self->sock, opts, f))
        goto fail;
    if (opts && opts->routing_id &&
        (opts->routing_id_len < 1 || opts->routing_id_len > 255 ||
         zmq_setsockopt(self->sock, ZMQ_ROUTING_ID, opts->routing_id, opts->routing_id_len))) {
        esg_rpc_fault(f, ESG_CLIENT_ETRANSPORT, "routing id: %s", zmq_strerror(errno));
        goto fail;
    }
    if (zmq_connect(self->sock, endpoint)) {
        esg_rpc_fault(f, ESG_CLIENT_ETRANSPORT, "connect %s: %s", endpoint, zmq_strerror(errno));
        goto fail;
    }
    cJSON *p = cJSON_CreateObject();
    if (!p || !cJSON_AddStringToObject(p, "protocol", ESG_PROTO_NAME) ||
        (name && !cJSON_AddStringToObject(p, "client", name))) {
        cJSON_Delete(p);
        esg_rpc_fault(f, ESG_CLIENT_ENOMEM, "out of memory");
        goto fail;
    }
    esg_msg_t rep;
    if (esg_client_call(self, "hello", p, timeout, &rep, f))
        goto fail;
    const char *proto = esg_client_str(rep.result, "protocol");
    int major = -1;
    if (!proto || sscanf(proto, "esg/%d.", &major) != 1 || major != ESG_PROTO_MAJOR) {
        esg_rpc_fault(f, ESG_CLIENT_EPROTO, "hello: the daemon speaks %s, not %s",
                      proto ? proto : "(nothing)", ESG_PROTO_NAME);
        esg_msg_clear(&rep);
        goto fail;
    }
    self->hello = cJSON_Duplicate(rep.result, 1);
    esg_msg_clear(&rep);
    if (!self->hello) {
        esg_rpc_fault(f, ESG_CLIENT_ENOMEM, "out of memory");
        goto fail;
    }
    return self;
fail:
    esg_client_destroy(&self);
    return NULL;
}

esg_status esg_client_session_file_write(const char *path, const char *id, const char *token,
                                         const char *server, esg_error_t *err)
{
    char *tmp = malloc(strlen(path) + 32);
    cJSON *o = cJSON_CreateObject();
    char *text = tmp && o && cJSON_AddStringToObject(o, "session", id) &&
                         cJSON_AddStringToObject(o, "token", token) &&
                         cJSON_AddStringToObject(o, "server", server)
                     ? esg_json_print(o)
                     : NULL;
    cJSON_Delete(o);
    esg_status st = ESG_OK;
    if (!text) {
        st = esg_error_set(err, ESG_ENOMEM, "out of memory");
    } else {
        sprintf(tmp, "%s.tmp%ld", path, (long)getpid());
        st = esg_file_write_text(tmp, text, err);
        if (st == ESG_OK && rename(tmp, path) != 0)
            st = esg_error_set(err, ESG_EIO, "%s: %s", path, strerror(errno));
        if (st != ESG_OK)
            unlink(tmp);
    }
    free(text);
    free(tmp);
    return st;
}
