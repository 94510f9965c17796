/* esg_remote.c: the remote-surface proxy (esg_surface_ops_t over RPC). */
#include "esg_remote.h"

#include "esg_json.h"
#include "esg_pool.h"
#include "esg_rpc.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef struct {
    char name[64];                      /* engine-side surface name           */
    char session[24];                   /* session id, sent with every call   */
    unsigned char route[ESG_ADDR_MAX];  /* engine connection's address        */
    size_t route_len;
    int binary;                         /* frames (1) or JSON arrays (0)      */
    double *buf;                        /* reply buffer, reused                */
    size_t cap;
} remote_t;

static esg_status remote_eval_batch(remote_t *r, size_t n, const double *uv, double *out,
                                    esg_error_t *err)
{
    esg_out_t *o = esg_pool_call_begin();
    if (!o)
        return esg_error_set(err, ESG_EEVAL,
                             "remote surface '%s' evaluated outside a solve job", r->name);
    cJSON *params = cJSON_CreateObject();
    if (!params || !cJSON_AddStringToObject(params, "session", r->session) ||
        !cJSON_AddStringToObject(params, "surface", r->name)) {
        cJSON_Delete(params);
        return esg_error_set(err, ESG_ENOMEM, "remote surface '%s': out of memory", r->name);
    }
    cJSON *arr = esg_out_array(o, uv, n, 2, r->binary);
    if (!arr || !cJSON_AddItemToObject(params, "uv", arr)) {
        cJSON_Delete(arr);
        cJSON_Delete(params);
        return esg_error_set(err, ESG_ENOMEM, "remote surface '%s': out of memory", r->name);
    }
    esg_msg_t rep;
    esg_status st = esg_pool_call(r->route, r->route_len, "eval", params, &rep, err);
    if (st != ESG_OK) {
        esg_error_prefix(err, "remote surface '%s': ", r->name);
        return st;
    }
    if (rep.kind == ESG_MSG_ERROR) {
        st = esg_error_set(err, ESG_EEVAL, "remote surface '%s': the engine answered error %d: %s",
                           r->name, rep.err_code, rep.err_message);
        esg_msg_clear(&rep);
        return st;
    }
    const cJSON *res = rep.result;
    const cJSON *item = cJSON_IsObject(res) ? cJSON_GetObjectItemCaseSensitive(res, "out") : NULL;
    size_t got = 0;
    esg_rpc_fault_t f = {0};
    if (esg_msg_get_array(&rep, item, "result.out", ESG_EVAL_STRIDE, n, &r->buf, &r->cap, &got,
                          &f)) {
        st = esg_error_set(err, ESG_EEVAL, "remote surface '%s': bad eval reply: %s", r->name,
                           f.msg);
    } else if (got != n) {
        st = esg_error_set(err, ESG_EEVAL,
                           "remote surface '%s': the engine returned %zu points for %zu", r->name,
                           got, n);
    } else {
        memcpy(out, r->buf, n * ESG_EVAL_STRIDE * sizeof *out);
    }
    esg_msg_clear(&rep);
    return st;
}

static esg_status remote_eval(void *ctx, size_t n, const double *uv, double *out,
                              esg_error_t *err)
{
    remote_t *r = ctx;
    for (size_t k = 0; k < n; k += ESG_REMOTE_MAX_BATCH) {
        size_t m = n - k < ESG_REMOTE_MAX_BATCH ? n - k : ESG_REMOTE_MAX_BATCH;
        esg_status st = remote_eval_batch(r, m, uv + 2 * k, out + ESG_EVAL_STRIDE * k, err);
        if (st != ESG_OK)
            return st;
    }
    return ESG_OK;
}

static void remote_destroy(void *ctx)
{
    remote_t *r = ctx;
    free(r->buf);
    free(r);
}

static const esg_surface_ops_t remote_ops = {remote_eval, remote_destroy};

esg_surface_t *esg_remote_new(const char *name, const char *session, const double dom[4],
                              const void *route, size_t route_len, int binary, esg_error_t *err)
{
    if (strlen(name) >= sizeof((remote_t *)0)->name || route_len > ESG_ADDR_MAX) {
        esg_error_set(err, ESG_EINVAL, "remote surface: name or routing id too long");
        return NULL;
    }
    remote_t *r = calloc(1, sizeof *r);
    if (!r) {
        esg_error_set(err, ESG_ENOMEM, "remote surface '%s': out of memory", name);
        return NULL;
    }
    strcpy(r->name, name);
    snprintf(r->session, sizeof r->session, "%s", session);
    if (route_len)
        memcpy(r->route, route, route_len);
    r->route_len = route_len;
    r->binary = binary;
    return esg_surface_new(name, &remote_ops, r, dom, err);
}

void esg_remote_rebind(esg_surface_t *s, const void *route, size_t route_len, int binary)
{
    remote_t *r = esg_surface_ctx(s);
    if (!r || route_len > ESG_ADDR_MAX)
        return;
    if (route_len)
        memcpy(r->route, route, route_len);
    r->route_len = route_len;
    r->binary = binary;
}
