/* esg_client_case.c: send a case file's objects to a session. */
#include "esg_client_case.h"

#include "esg_json.h"

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* Names of the surfaces and patches the bound session holds (status). */
static int session_names(esg_client_t *cl, double timeout, cJSON **surfaces, cJSON **patches,
                         esg_rpc_fault_t *f)
{
    esg_msg_t rep;
    int rc = esg_client_call(cl, "status", NULL, timeout, &rep, f);
    if (rc)
        return rc;
    const cJSON *s = cJSON_GetObjectItemCaseSensitive(rep.result, "session");
    *surfaces = cJSON_Duplicate(cJSON_GetObjectItemCaseSensitive(s, "surfaces"), 1);
    *patches = cJSON_Duplicate(cJSON_GetObjectItemCaseSensitive(s, "patches"), 1);
    esg_msg_clear(&rep);
    if (!*surfaces || !*patches) {
        cJSON_Delete(*surfaces);
        cJSON_Delete(*patches);
        return esg_rpc_fault(f, ESG_CLIENT_EPROTO, "status: no session bound to this client");
    }
    return 0;
}

static const cJSON *find_name(const cJSON *list, const char *name)
{
    for (const cJSON *x = list ? list->child : NULL; x; x = x->next) {
        const char *n = esg_client_str(x, "name");
        if (n && strcmp(n, name) == 0)
            return x;
    }
    return NULL;
}

static int has_name(const cJSON *list, const char *name)
{
    return find_name(list, name) != NULL;
}

/* A case's remote or lattice surface is the engine's: the session must hold
   an engine surface (remote or lattice) of that name, with the same domain
   to the last bit. */
static int check_declared(const cJSON *s, const char *name, const cJSON *have, const char *what,
                          esg_rpc_fault_t *f)
{
    const cJSON *h = find_name(have, name);
    const char *kind = esg_client_str(s, "kind");
    if (!h)
        return esg_rpc_fault(f, ESG_CLIENT_ECASE,
                             "%s: the case declares %s surface '%s', which the session does not "
                             "hold: start its engine first and pass its --session-file",
                             what, kind, name);
    const char *hk = esg_client_str(h, "kind");
    if (!hk || strcmp(hk, "builtin") == 0)
        return esg_rpc_fault(f, ESG_CLIENT_ECASE,
                             "%s.kind: the case declares '%s' %s, but the session's is %s", what,
                             name, kind, hk ? hk : "unknown");
    double a[4], b[4];
    esg_error_t e = {0};
    if (esg_json_get_doubles(cJSON_GetObjectItemCaseSensitive(s, "domain"), what, a, 4, &e))
        return esg_rpc_fault(f, ESG_CLIENT_ECASE, "%s", e.msg);
    const cJSON *hd = cJSON_GetObjectItemCaseSensitive(h, "domain");
    if (!hd)   /* a lattice not committed yet: patch.define says so */
        return 0;
    if (esg_json_get_doubles(hd, "status.session.surfaces.domain", b, 4, &e))
        return esg_rpc_fault(f, ESG_CLIENT_ECASE, "%s", e.msg);
    for (int k = 0; k < 4; k++)
        if (a[k] != b[k])
            return esg_rpc_fault(f, ESG_CLIENT_ECASE,
                                 "%s.domain[%d]: the case says %.17g, the session's %s surface "
                                 "'%s' has %.17g", what, k, a[k], hk, name, b[k]);
    return 0;
}

/* Call and forget the result; on failure prefix f with `what`. */
static int call_simple(esg_client_t *cl, const char *method, cJSON *params, double timeout,
                       const char *what, esg_rpc_fault_t *f)
{
    esg_msg_t rep;
    int rc = esg_client_call(cl, method, params, timeout, &rep, f);
    if (rc) {
        char msg[sizeof f->msg + 128];
        int n = snprintf(msg, sizeof msg, "%s: %s", what, f->msg);
        size_t len = n < 0 ? 0 : (size_t)n < sizeof f->msg ? (size_t)n : sizeof f->msg - 1;
        memcpy(f->msg, msg, len);
        f->msg[len] = '\0';
        return rc;
    }
    esg_msg_clear(&rep);
    return 0;
}

static cJSON *wrap(const char *key, const cJSON *obj)
{
    cJSON *p = cJSON_CreateObject();
    cJSON *d = cJSON_Duplicate(obj, 1);
    if (!p || !d || !cJSON_AddItemToObject(p, key, d)) {
        cJSON_Delete(p);
        cJSON_Delete(d);
        return NULL;
    }
    return p;
}

int esg_client_send_case(esg_client_t *cl, const cJSON *root, double timeout,
                         esg_rpc_fault_t *f)
{
    cJSON *have_s = NULL, *have_p = NULL;
    int rc = session_names(cl, timeout, &have_s, &have_p, f);
    if (rc)
        return rc;
    char what[96];
    size_t k = 0;
    const cJSON *arr = cJSON_GetObjectItemCaseSensitive(root, "surfaces");
    for (const cJSON *s = arr ? arr->child : NULL; !rc && s; s = s->next, k++) {
        const char *name = esg_client_str(s, "name");
        const char *kind = esg_client_str(s, "kind");
        snprintf(what, sizeof what, "surfaces[%zu]", k);
        if (name && kind && (strcmp(kind, "remote") == 0 || strcmp(kind, "lattice") == 0)) {
            rc = check_declared(s, name, have_s, what, f);
            continue;
        }
        if (name && has_name(have_s, name))
            continue;
        cJSON *p = wrap("surface", s);
        rc = p ? call_simple(cl, "surface.define", p, timeout, what, f)
               : esg_rpc_fault(f, ESG_CLIENT_ENOMEM, "out of memory");
    }
    k = 0;
    arr = cJSON_GetObjectItemCaseSensitive(root, "curves");
    for (const cJSON *cv = arr ? arr->child : NULL; !rc && cv; cv = cv->next, k++) {
        snprintf(what, sizeof what, "curves[%zu]", k);
        cJSON *p = wrap("curve", cv);
        rc = p ? call_simple(cl, "curve.define", p, timeout, what, f)
               : esg_rpc_fault(f, ESG_CLIENT_ENOMEM, "out of memory");
        if (rc && f->code == ESG_RPC_EXISTS)
            rc = 0;   /* the session holds it from an earlier send of this case */
    }
    k = 0;
    arr = cJSON_GetObjectItemCaseSensitive(root, "patches");
    for (const cJSON *pt = arr ? arr->child : NULL; !rc && pt; pt = pt->next, k++) {
        const char *name = esg_client_str(pt, "name");
        snprintf(what, sizeof what, "patches[%zu]", k);
        cJSON *p = wrap("patch", pt);
        if (!p) {
            rc = esg_rpc_fault(f, ESG_CLIENT_ENOMEM, "out of memory");
        } else if (name && has_name(have_p, name)) {
            cJSON_AddStringToObject(p, "name", name);
            rc = call_simple(cl, "patch.update", p, timeout, what, f);
        } else {
            rc = call_simple(cl, "patch.define", p, timeout, what, f);
        }
    }
    k = 0;
    arr = cJSON_GetObjectItemCaseSensitive(root, "shared_edges");
    for (const cJSON *e = arr ? arr->child : NULL; !rc && e; e = e->next, k++) {
        /* Edges between patches the session held before were shared then. */
        const char *pa = esg_client_str(cJSON_GetObjectItemCaseSensitive(e, "a"), "patch");
        const char *pb = esg_client_str(cJSON_GetObjectItemCaseSensitive(e, "b"), "patch");
        if (pa && pb && has_name(have_p, pa) && has_name(have_p, pb))
            continue;
        snprintf(what, sizeof what, "shared_edges[%zu]", k);
        cJSON *p = cJSON_Duplicate(e, 1);
        rc = p ? call_simple(cl, "edge.share", p, timeout, what, f)
               : esg_rpc_fault(f, ESG_CLIENT_ENOMEM, "out of memory");
    }
    cJSON_Delete(have_s);
    cJSON_Delete(have_p);
    return rc;
}
