/* esg_remote.c: the remote-surface proxy (esg_surface_ops_t over RPC). */
#include "esg_remote.h"

#include "esg_case.h"
#include "esg_session.h"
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

/* One request `method` {session, <what>: name, <in_key>: in[n, m_in]}
   answered by {out: [n, m_out]}: surfaces (eval, uv, 18), curves
   (curve.eval, t, 9). */
static esg_status remote_call(remote_t *r, const char *method, const char *what,
                              const char *in_key, size_t m_in, size_t m_out, size_t n,
                              const double *in, double *out, esg_error_t *err)
{
    esg_out_t *o = esg_pool_call_begin();
    if (!o)
        return esg_error_set(err, ESG_EEVAL,
                             "remote %s '%s' evaluated outside a solve job", what, r->name);
    cJSON *params = cJSON_CreateObject();
    if (!params || !cJSON_AddStringToObject(params, "session", r->session) ||
        !cJSON_AddStringToObject(params, what, r->name)) {
        cJSON_Delete(params);
        return esg_error_set(err, ESG_ENOMEM, "remote %s '%s': out of memory", what, r->name);
    }
    cJSON *arr = esg_out_array(o, in, n, m_in, r->binary);
    if (!arr || !cJSON_AddItemToObject(params, in_key, arr)) {
        cJSON_Delete(arr);
        cJSON_Delete(params);
        return esg_error_set(err, ESG_ENOMEM, "remote %s '%s': out of memory", what, r->name);
    }
    esg_msg_t rep;
    esg_status st = esg_pool_call(r->route, r->route_len, method, params, &rep, err);
    if (st != ESG_OK) {
        esg_error_prefix(err, "remote %s '%s': ", what, r->name);
        return st;
    }
    if (rep.kind == ESG_MSG_ERROR) {
        st = esg_error_set(err, ESG_EEVAL, "remote %s '%s': the engine answered error %d: %s",
                           what, r->name, rep.err_code, rep.err_message);
        esg_msg_clear(&rep);
        return st;
    }
    const cJSON *res = rep.result;
    const cJSON *item = cJSON_IsObject(res) ? cJSON_GetObjectItemCaseSensitive(res, "out") : NULL;
    size_t got = 0;
    esg_rpc_fault_t f = {0};
    if (esg_msg_get_array(&rep, item, "result.out", m_out, n, &r->buf, &r->cap, &got, &f)) {
        st = esg_error_set(err, ESG_EEVAL, "remote %s '%s': bad %s reply: %s", what, r->name,
                           method, f.msg);
    } else if (got != n) {
        st = esg_error_set(err, ESG_EEVAL, "remote %s '%s': the engine returned %zu points for %zu",
                           what, r->name, got, n);
    } else {
        memcpy(out, r->buf, n * m_out * sizeof *out);
    }
    esg_msg_clear(&rep);
    return st;
}

static esg_status remote_curve_eval(void *ctx, size_t n, const double *t, double *out,
                                    esg_error_t *err)
{
    remote_t *r = ctx;
    for (size_t k = 0; k < n; k += ESG_REMOTE_MAX_BATCH) {
        size_t m = n - k < ESG_REMOTE_MAX_BATCH ? n - k : ESG_REMOTE_MAX_BATCH;
        esg_status st = remote_call(r, "curve.eval", "curve", "t", 1, ESG_CURVE_STRIDE, m, t + k,
                                    out + ESG_CURVE_STRIDE * k, err);
        if (st != ESG_OK)
            return st;
    }
    return ESG_OK;
}

static esg_status remote_eval(void *ctx, size_t n, const double *uv, double *out,
                              esg_error_t *err)
{
    remote_t *r = ctx;
    for (size_t k = 0; k < n; k += ESG_REMOTE_MAX_BATCH) {
        size_t m = n - k < ESG_REMOTE_MAX_BATCH ? n - k : ESG_REMOTE_MAX_BATCH;
        esg_status st = remote_call(r, "eval", "surface", "uv", 2, ESG_EVAL_STRIDE, m, uv + 2 * k,
                                    out + ESG_EVAL_STRIDE * k, err);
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

static remote_t *remote_ctx(const char *name, const char *session, const void *route,
                            size_t route_len, int binary, esg_error_t *err)
{
    if (strlen(name) >= sizeof((remote_t *)0)->name || route_len > ESG_ADDR_MAX) {
        esg_error_set(err, ESG_EINVAL, "remote: name or routing id too long");
        return NULL;
    }
    remote_t *r = calloc(1, sizeof *r);
    if (!r) {
        esg_error_set(err, ESG_ENOMEM, "remote '%s': out of memory", name);
        return NULL;
    }
    strcpy(r->name, name);
    snprintf(r->session, sizeof r->session, "%s", session);
    if (route_len)
        memcpy(r->route, route, route_len);
    r->route_len = route_len;
    r->binary = binary;
    return r;
}

static const esg_curve_ops_t remote_curve_ops = {remote_curve_eval, remote_destroy};

esg_curve_t *esg_remote_curve_new(const char *name, const char *session, const double dom[2],
                                  const void *route, size_t route_len, int binary,
                                  esg_error_t *err)
{
    remote_t *r = remote_ctx(name, session, route, route_len, binary, err);
    return r ? esg_curve_new(name, &remote_curve_ops, r, dom, err) : NULL;
}

void esg_remote_curve_rebind(esg_curve_t *c, const void *route, size_t route_len, int binary)
{
    remote_t *r = esg_curve_ctx(c);
    if (!r || route_len > ESG_ADDR_MAX)
        return;
    memcpy(r->route, route, route_len);
    r->route_len = route_len;
    r->binary = binary;
}

esg_surface_t *esg_remote_new(const char *name, const char *session, const double dom[4],
                              const void *route, size_t route_len, int binary, esg_error_t *err)
{
    remote_t *r = remote_ctx(name, session, route, route_len, binary, err);
    return r ? esg_surface_new(name, &remote_ops, r, dom, err) : NULL;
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

esg_status esg_remote_curve_from_json(const cJSON *def, const char *path, const char *session,
                                      const void *route, size_t route_len, int *remote,
                                      int *binary, esg_curve_t **out, esg_error_t *err)
{
    *out = NULL;
    const cJSON *kd = cJSON_GetObjectItemCaseSensitive(def, "kind");
    const int is_remote = cJSON_IsString(kd) && strcmp(kd->valuestring, "remote") == 0;
    if (remote)
        *remote = is_remote;
    if (!is_remote)
        return esg_curve_from_json(def, path, out, err);
    static const char *const keys[] = {"name", "kind", "domain", "transport", NULL};
    esg_status st = esg_json_check_keys(def, path, keys, err);
    if (st != ESG_OK)
        return st;
    const cJSON *nm = cJSON_GetObjectItemCaseSensitive(def, "name");
    char field[300];
    snprintf(field, sizeof field, "%s.name", path);
    if (!cJSON_IsString(nm))
        return esg_error_set(err, ESG_EINVAL, "%s: required (a name)", field);
    if ((st = esg_name_check(nm->valuestring, field, err)) != ESG_OK)
        return st;
    const cJSON *d = cJSON_GetObjectItemCaseSensitive(def, "domain");
    char dpath[256];
    snprintf(dpath, sizeof dpath, "%s.domain", path);
    double dom[2];
    if (!d)
        return esg_error_set(err, ESG_EINVAL, "%s: required ([tmin, tmax])", dpath);
    if ((st = esg_json_get_doubles(d, dpath, dom, 2, err)) != ESG_OK)
        return st;
    const char *tr = "binary";
    if ((st = esg_json_get_string(def, "transport", path, 0, 16, &tr, err)) != ESG_OK)
        return st;
    if (strcmp(tr, "binary") && strcmp(tr, "json"))
        return esg_error_set(err, ESG_EINVAL, "%s.transport: must be \"binary\" or \"json\"",
                             path);
    if (binary)
        *binary = strcmp(tr, "binary") == 0;
    *out = esg_remote_curve_new(nm->valuestring, session, dom, route, route_len,
                                strcmp(tr, "binary") == 0, err);
    if (!*out) {
        esg_error_prefix(err, "%s: ", path);
        return err && err->status ? err->status : ESG_ENOMEM;
    }
    return ESG_OK;
}
