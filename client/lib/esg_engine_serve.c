/* esg_engine_serve.c: serve surfaces to a daemon session as remote or
   lattice surfaces (esg_engine_serve.h). */
#include "esg_engine_serve.h"

#include "esg_client.h"
#include "esg_json.h"
#include "esg_lattice.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

void esg_engine_opts_default(esg_engine_opts_t *o, const char *prog, const char *server)
{
    memset(o, 0, sizeof *o);
    o->prog = prog;
    o->server = server;
    o->nu = 201;
    o->nv = 101;
    o->transport = "binary";
    o->timeout = 30;
}

/* The surfaces served, looked up by name on every eval. */
typedef struct {
    esg_surface_t *const *surf;
    size_t nsurf;
    const char *prog;
    double *buf;           /* eval output, reused                   */
    size_t cap;
    double *uv;            /* eval input, reused                    */
    size_t uvcap;
    unsigned long evals, points;
    esg_curve_t *const *curve; /* curves served (curve.eval)            */
    size_t ncurve;
} engine_t;

/* The daemon's curve.eval request: params {session, curve, t: [n]};
   result {out: [n, 9]} (c, c', c''), as frames when t came as frames. */
static int on_curve_eval(engine_t *e, const esg_msg_t *req, esg_out_t *out, cJSON **result,
                         esg_rpc_fault_t *f)
{
    const char *name = esg_client_str(req->params, "curve");
    const esg_curve_t *c = NULL;
    for (size_t k = 0; name && k < e->ncurve; k++)
        if (strcmp(esg_curve_name(e->curve[k]), name) == 0)
            c = e->curve[k];
    if (!c)
        return esg_rpc_fault(f, ESG_RPC_NOT_FOUND, "params.curve: this engine has no curve '%s'",
                             name ? name : "");
    const cJSON *tj = cJSON_GetObjectItemCaseSensitive(req->params, "t");
    size_t n = 0;
    if (esg_msg_get_array(req, tj, "params.t", 1, (size_t)1 << 26, &e->uv, &e->uvcap, &n, f))
        return f->code;
    if (n * ESG_CURVE_STRIDE > e->cap) {
        double *p = realloc(e->buf, n * ESG_CURVE_STRIDE * sizeof *p);
        if (!p)
            return esg_rpc_fault(f, ESG_RPC_INTERNAL_ERROR, "out of memory for %zu points", n);
        e->buf = p;
        e->cap = n * ESG_CURVE_STRIDE;
    }
    esg_error_t err = {0};
    if (esg_curve_eval(c, n, e->uv, e->buf, &err) != ESG_OK)
        return esg_rpc_fault(f, ESG_RPC_INVALID_PARAMS, "params.t: %s", err.msg);
    e->evals++;
    e->points += n;
    cJSON *r = cJSON_CreateObject();
    cJSON *arr = esg_out_array(out, e->buf, n, ESG_CURVE_STRIDE, cJSON_IsObject(tj));
    if (!r || !arr || !cJSON_AddItemToObject(r, "out", arr)) {
        cJSON_Delete(r);
        cJSON_Delete(arr);
        return esg_rpc_fault(f, ESG_RPC_INTERNAL_ERROR, "out of memory");
    }
    *result = r;
    return 0;
}

static const esg_surface_t *find_surface(const engine_t *e, const char *name)
{
    for (size_t k = 0; k < e->nsurf; k++)
        if (strcmp(esg_surface_name(e->surf[k]), name) == 0)
            return e->surf[k];
    return NULL;
}

/* The daemon's eval request: params {session, surface, uv: [n, 2]};
   result {out: [n, 18]}, as frames when uv came as frames. */
static int on_request(void *ctx, const esg_msg_t *req, esg_out_t *out, cJSON **result,
                      esg_rpc_fault_t *f)
{
    engine_t *e = ctx;
    if (strcmp(req->method, "curve.eval") == 0)
        return on_curve_eval(e, req, out, result, f);
    if (strcmp(req->method, "eval") != 0)
        return esg_rpc_fault(f, ESG_RPC_METHOD_NOT_FOUND, "%s serves only eval and curve.eval, "
                             "not %s", e->prog, req->method);
    const char *name = esg_client_str(req->params, "surface");
    const esg_surface_t *s = name ? find_surface(e, name) : NULL;
    if (!s)
        return esg_rpc_fault(f, ESG_RPC_NOT_FOUND, "params.surface: this engine has no surface '%s'",
                             name ? name : "");
    const cJSON *uvj = cJSON_GetObjectItemCaseSensitive(req->params, "uv");
    size_t n = 0;
    if (esg_msg_get_array(req, uvj, "params.uv", 2, (size_t)1 << 26, &e->uv, &e->uvcap, &n, f))
        return f->code;
    if (n * ESG_EVAL_STRIDE > e->cap) {
        double *p = realloc(e->buf, n * ESG_EVAL_STRIDE * sizeof *p);
        if (!p)
            return esg_rpc_fault(f, ESG_RPC_INTERNAL_ERROR, "out of memory for %zu points", n);
        e->buf = p;
        e->cap = n * ESG_EVAL_STRIDE;
    }
    esg_error_t err = {0};
    if (esg_surface_eval(s, n, e->uv, e->buf, &err) != ESG_OK)
        return esg_rpc_fault(f, ESG_RPC_INVALID_PARAMS, "params.uv: %s", err.msg);
    e->evals++;
    e->points += n;
    cJSON *r = cJSON_CreateObject();
    cJSON *arr = esg_out_array(out, e->buf, n, ESG_EVAL_STRIDE, cJSON_IsObject(uvj));
    if (!r || !arr || !cJSON_AddItemToObject(r, "out", arr)) {
        cJSON_Delete(r);
        cJSON_Delete(arr);
        return esg_rpc_fault(f, ESG_RPC_INTERNAL_ERROR, "out of memory");
    }
    *result = r;
    return 0;
}

static int call(esg_client_t *cl, const char *prog, const char *method, cJSON *params,
                double timeout, esg_msg_t *rep, const char *what)
{
    esg_rpc_fault_t f = {0};
    int rc = esg_client_call(cl, method, params, timeout, rep, &f);
    if (rc)
        fprintf(stderr, "%s: %s: %s: %s (%d)\n", prog, what, method, f.msg, rc);
    return rc;
}

/* Stream surface s as an nu x nv lattice over its whole domain. */
static int send_lattice(esg_client_t *cl, const esg_surface_t *s, const esg_engine_opts_t *o)
{
    const char *name = esg_surface_name(s);
    size_t nu = o->nu, nv = o->nv, chunk_rows = o->chunk_rows;
    double dom[4];
    esg_surface_domain(s, dom);
    double *u = malloc(nu * sizeof *u), *v = malloc(nv * sizeof *v);
    double *uv = malloc(2 * nu * sizeof *uv), *d18 = malloc(ESG_EVAL_STRIDE * nu * sizeof *d18);
    double *rows = NULL;
    int rc = 1;
    if (!chunk_rows) {
        size_t row_bytes = nu * ESG_LATTICE_STRIDE * sizeof(double);
        chunk_rows = row_bytes >= ((size_t)1 << 20) ? 1 : ((size_t)1 << 20) / row_bytes;
    }
    if (chunk_rows > nv)
        chunk_rows = nv;
    rows = malloc(chunk_rows * nu * ESG_LATTICE_STRIDE * sizeof *rows);
    if (!u || !v || !uv || !d18 || !rows) {
        fprintf(stderr, "%s: out of memory\n", o->prog);
        goto done;
    }
    /* Nodes at uniform spacing; the last one exactly at the domain's end. */
    for (size_t i = 0; i < nu; i++)
        u[i] = i + 1 == nu ? dom[1] : dom[0] + (dom[1] - dom[0]) * (double)i / (double)(nu - 1);
    for (size_t j = 0; j < nv; j++)
        v[j] = j + 1 == nv ? dom[3] : dom[2] + (dom[3] - dom[2]) * (double)j / (double)(nv - 1);
    esg_out_t *out = esg_client_out(cl);
    cJSON *p = cJSON_CreateObject(), *sj = cJSON_CreateObject();
    cJSON_AddItemToObject(p, "surface", sj);
    cJSON_AddStringToObject(sj, "name", name);
    cJSON_AddStringToObject(sj, "kind", "lattice");
    cJSON_AddItemToObject(sj, "u", esg_out_array(out, u, nu, 1, 1));
    cJSON_AddItemToObject(sj, "v", esg_out_array(out, v, nv, 1, 1));
    esg_msg_t rep;
    if (call(cl, o->prog, "surface.define", p, o->timeout, &rep, name))
        goto done;
    esg_msg_clear(&rep);
    for (size_t j0 = 0; j0 < nv; j0 += chunk_rows) {
        size_t nr = nv - j0 < chunk_rows ? nv - j0 : chunk_rows;
        for (size_t j = 0; j < nr; j++) {
            for (size_t i = 0; i < nu; i++) {
                uv[2 * i] = u[i];
                uv[2 * i + 1] = v[j0 + j];
            }
            esg_error_t err = {0};
            if (esg_surface_eval(s, nu, uv, d18, &err) != ESG_OK) {
                fprintf(stderr, "%s: %s: row %zu: %s\n", o->prog, name, j0 + j, err.msg);
                goto done;
            }
            /* 12 per node: r, ru, rv, ruv (ruu and rvv the daemon derives) */
            for (size_t i = 0; i < nu; i++) {
                double *dst = rows + (j * nu + i) * ESG_LATTICE_STRIDE;
                const double *src = d18 + i * ESG_EVAL_STRIDE;
                memcpy(dst, src + ESG_R, 9 * sizeof *dst);
                memcpy(dst + 9, src + ESG_RUV, 3 * sizeof *dst);
            }
        }
        p = cJSON_CreateObject();
        cJSON_AddStringToObject(p, "name", name);
        cJSON_AddNumberToObject(p, "j0", (double)j0);
        cJSON_AddItemToObject(p, "rows", esg_out_array(out, rows, nr * nu, ESG_LATTICE_STRIDE, 1));
        if (call(cl, o->prog, "surface.stream", p, o->timeout, &rep, name))
            goto done;
        esg_msg_clear(&rep);
    }
    p = cJSON_CreateObject();
    cJSON_AddStringToObject(p, "name", name);
    if (call(cl, o->prog, "surface.commit", p, o->timeout, &rep, name))
        goto done;
    esg_msg_clear(&rep);
    rc = 0;
done:
    free(u);
    free(v);
    free(uv);
    free(d18);
    free(rows);
    return rc;
}

static int define_remote(esg_client_t *cl, const esg_surface_t *s, const esg_engine_opts_t *o)
{
    double dom[4];
    esg_surface_domain(s, dom);
    cJSON *p = cJSON_CreateObject(), *sj = cJSON_CreateObject();
    cJSON_AddItemToObject(p, "surface", sj);
    cJSON_AddStringToObject(sj, "name", esg_surface_name(s));
    cJSON_AddStringToObject(sj, "kind", "remote");
    cJSON_AddItemToObject(sj, "domain", esg_json_array(dom, 4));
    cJSON_AddStringToObject(sj, "transport", o->transport);
    esg_msg_t rep;
    if (call(cl, o->prog, "surface.define", p, o->timeout, &rep, esg_surface_name(s)))
        return 1;
    esg_msg_clear(&rep);
    return 0;
}

/* Define curve c in the session: remote (answered by curve.eval), or a
   lattice of n samples of c, c', c'' over its domain. */
static int define_curve(esg_client_t *cl, const esg_curve_t *c, const esg_engine_opts_t *o)
{
    double dom[2];
    esg_curve_domain(c, dom);
    cJSON *p = cJSON_CreateObject(), *cj = cJSON_CreateObject();
    cJSON_AddItemToObject(p, "curve", cj);
    cJSON_AddStringToObject(cj, "name", esg_curve_name(c));
    if (o->lattice) {
        const size_t n = o->nu > 2 ? o->nu : 2;
        double *t = malloc(n * sizeof *t), *v = malloc(9 * n * sizeof *v);
        esg_error_t err = {0};
        int bad = !t || !v;
        for (size_t k = 0; !bad && k < n; k++)
            t[k] = k + 1 == n ? dom[1] : dom[0] + (dom[1] - dom[0]) * (double)k / (double)(n - 1);
        if (!bad && esg_curve_eval(c, n, t, v, &err) != ESG_OK) {
            fprintf(stderr, "%s: curve '%s': %s\n", o->prog, esg_curve_name(c), err.msg);
            bad = 1;
        }
        cJSON *pts = bad ? NULL : cJSON_CreateArray();
        for (size_t k = 0; pts && k < n; k++)
            cJSON_AddItemToArray(pts, esg_json_array(v + 9 * k, 9));
        if (!bad) {
            cJSON_AddStringToObject(cj, "kind", "lattice");
            cJSON_AddItemToObject(cj, "t", esg_json_array(t, n));
            cJSON_AddItemToObject(cj, "points", pts);
        }
        free(t);
        free(v);
        if (bad) {
            cJSON_Delete(p);
            return 1;
        }
    } else {
        cJSON_AddStringToObject(cj, "kind", "remote");
        cJSON_AddItemToObject(cj, "domain", esg_json_array(dom, 2));
        cJSON_AddStringToObject(cj, "transport", o->transport);
    }
    esg_msg_t rep;
    if (call(cl, o->prog, "curve.define", p, o->timeout, &rep, esg_curve_name(c)))
        return 1;
    esg_msg_clear(&rep);
    return 0;
}

int esg_engine_serve(esg_surface_t *const *surf, size_t n, const esg_engine_opts_t *o,
                     volatile sig_atomic_t *stop)
{
    engine_t e = {.surf = surf, .nsurf = n, .prog = o->prog, .curve = o->curves,
                  .ncurve = o->ncurves};
    int rc = 1;
    esg_rpc_fault_t f = {0};
    esg_client_t *cl = esg_client_connect(o->server, o->prog, o->timeout, &f);
    if (!cl) {
        fprintf(stderr, "%s: %s: %s\n", o->prog, o->server, f.msg);
        return 1;
    }
    esg_client_on_request(cl, on_request, &e);
    esg_msg_t rep;
    cJSON *p = NULL;
    if (o->session) {
        p = cJSON_CreateObject();
        cJSON_AddStringToObject(p, "session", o->session);
        cJSON_AddStringToObject(p, "token", o->token);
    }
    if (call(cl, o->prog, o->session ? "session.resume" : "session.open", p, o->timeout, &rep,
             o->server))
        goto done;
    char sid[64], stok[64];
    snprintf(sid, sizeof sid, "%s", esg_client_str(rep.result, "session"));
    snprintf(stok, sizeof stok, "%s", esg_client_str(rep.result, "token"));
    esg_msg_clear(&rep);
    for (size_t k = 0; k < n; k++) {
        if (o->lattice ? send_lattice(cl, surf[k], o) : define_remote(cl, surf[k], o))
            goto done;
        if (!o->quiet)
            fprintf(stderr, "%s: session %s: surface '%s' served as %s\n", o->prog, sid,
                    esg_surface_name(surf[k]), o->lattice ? "lattice (committed)" : "remote");
    }
    for (size_t k = 0; k < o->ncurves; k++) {
        if (define_curve(cl, o->curves[k], o))
            goto done;
        if (!o->quiet)
            fprintf(stderr, "%s: session %s: curve '%s' served as %s\n", o->prog, sid,
                    esg_curve_name(o->curves[k]), o->lattice ? "lattice" : "remote");
    }
    esg_error_t we = {0};
    if (o->session_file &&
        esg_client_session_file_write(o->session_file, sid, stok, o->server, &we) != ESG_OK) {
        fprintf(stderr, "%s: --session-file %s: %s\n", o->prog, o->session_file, we.msg);
        goto done;
    }
    rc = 0;
    if (o->lattice)
        goto done;
    double last = esg_rpc_now();
    while (!*stop) {
        int sr = esg_client_serve(cl, 0.25, &f);
        if (sr == 0) {
            last = esg_rpc_now();
        } else if (sr != ESG_CLIENT_ETIMEOUT) {
            fprintf(stderr, "%s: %s\n", o->prog, f.msg);
            rc = 1;
            break;
        } else if (o->exit_after > 0 && esg_rpc_now() - last > o->exit_after) {
            break;
        }
    }
    if (!o->quiet)
        fprintf(stderr, "%s: %lu eval requests, %lu points; stopping\n", o->prog, e.evals,
                e.points);
done:
    esg_client_destroy(&cl);
    free(e.buf);
    free(e.uv);
    return rc;
}
