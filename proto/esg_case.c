/* esg_case.c: decoding of surface, patch, shared-edge and solver objects
   and of whole case files (schema: proto/PROTOCOL.md, "Case files"), and
   the report object of a solve ("Reports"). Everything decoded here comes
   from outside: every field is checked and every message names its path. */
#include "esg_case.h"

#include "esg_builtin.h"
#include "esg_file.h"
#include "esg_json.h"

#include <errno.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* Limits on hostile input; override at build time with -D. */
#ifndef ESG_CASE_DIM_MAX
#define ESG_CASE_DIM_MAX 4096L            /* nodes per direction of a patch     */
#endif
#ifndef ESG_CASE_NODES_MAX
#define ESG_CASE_NODES_MAX (1L << 24)     /* nodes of one case, all patches      */
#endif
#ifndef ESG_CASE_OBJECTS_MAX
#define ESG_CASE_OBJECTS_MAX 1024L        /* surfaces, patches, shared edges     */
#endif

/* Defaults of an "auto" control object (METHOD §8, T3 and T5). */
#define AUTO_C_DEFAULT 0.2
#define AUTO_A_DEFAULT 0.5
#define AUTO_C_MAX 100.0
#define AUTO_A_MAX 10.0

#define PATH_MAX_LEN 192

static esg_status oom(esg_error_t *err, const char *path)
{
    return esg_error_set(err, ESG_ENOMEM, "%s: out of memory", path && path[0] ? path : "case");
}

esg_status esg_name_check(const char *s, const char *field, esg_error_t *err)
{
    if (!s || !s[0])
        return esg_error_set(err, ESG_EINVAL, "%s: must not be empty", field);
    size_t n = strlen(s);
    if (n > ESG_NAME_MAX)
        return esg_error_set(err, ESG_EINVAL, "%s: longer than %d bytes", field, ESG_NAME_MAX);
    if (s[0] == '.' || s[0] == '-')
        return esg_error_set(err, ESG_EINVAL, "%s: '%s' must not start with '%c'", field, s,
                             s[0]);
    for (const char *c = s; *c; c++) {
        int ok = (*c >= 'a' && *c <= 'z') || (*c >= 'A' && *c <= 'Z') || (*c >= '0' && *c <= '9') ||
                 *c == '_' || *c == '-' || *c == '.';
        if (!ok)
            return esg_error_set(err, ESG_EINVAL,
                                 "%s: '%.*s' may hold only letters, digits, '_', '-' and '.'",
                                 field, ESG_NAME_MAX, s);
    }
    return ESG_OK;
}

/* A name field: a required string that passes esg_name_check. */
static esg_status get_name(const cJSON *obj, const char *key, const char *path,
                           const char **out, esg_error_t *err)
{
    esg_status st = esg_json_get_string(obj, key, path, 1, 4 * ESG_NAME_MAX, out, err);
    if (st != ESG_OK)
        return st;
    char field[PATH_MAX_LEN + 16];
    snprintf(field, sizeof field, "%s%s%s", path && path[0] ? path : "", path && path[0] ? "." : "",
             key);
    return esg_name_check(*out, field, err);
}

static const char *kind_of(const cJSON *x)
{
    if (cJSON_IsNumber(x) || cJSON_IsRaw(x))
        return "a number";
    if (cJSON_IsString(x))
        return "a string";
    if (cJSON_IsBool(x))
        return "a boolean";
    if (cJSON_IsNull(x))
        return "null";
    if (cJSON_IsArray(x))
        return "an array";
    return "an object";
}

/* An array of exactly n integers in [lo, hi], named `field`. */
static esg_status get_int_pair(const cJSON *obj, const char *key, const char *path, long lo,
                               long hi, long out[2], esg_error_t *err)
{
    char field[PATH_MAX_LEN + 16];
    snprintf(field, sizeof field, "%s.%s", path, key);
    const cJSON *arr = cJSON_GetObjectItemCaseSensitive(obj, key);
    if (!arr)
        return esg_error_set(err, ESG_EINVAL, "%s: missing (required)", field);
    if (!cJSON_IsArray(arr))
        return esg_error_set(err, ESG_EINVAL, "%s: expected an array of 2 integers, got %s",
                             field, kind_of(arr));
    if (cJSON_GetArraySize(arr) != 2)
        return esg_error_set(err, ESG_EINVAL, "%s: expected 2 integers, got %d entries", field,
                             cJSON_GetArraySize(arr));
    int k = 0;
    for (const cJSON *x = arr->child; x; x = x->next, k++) {
        double v = x->valuedouble;
        if (!cJSON_IsNumber(x))
            return esg_error_set(err, ESG_EINVAL, "%s[%d]: expected an integer, got %s", field, k,
                                 kind_of(x));
        if (!isfinite(v))
            return esg_error_set(err, ESG_EINVAL, "%s[%d]: not a finite number", field, k);
        if (v != floor(v))
            return esg_error_set(err, ESG_EINVAL, "%s[%d]: expected an integer, got %.17g", field,
                                 k, v);
        if (v < (double)lo)
            return esg_error_set(err, ESG_EINVAL, "%s[%d]: must be >= %ld, got %.17g", field, k,
                                 lo, v);
        if (v > (double)hi)
            return esg_error_set(err, ESG_EINVAL, "%s[%d]: must be <= %ld, got %.17g", field, k,
                                 hi, v);
        out[k] = (long)v;
    }
    return ESG_OK;
}

/* A double in (0, inf) or [0, inf) etc.: get it, then check lo < v (open)
   or lo <= v, and v <= hi. */
static esg_status get_ranged(const cJSON *obj, const char *key, const char *path, int required,
                             double lo, int lo_open, double hi, double *out, esg_error_t *err)
{
    double v = *out;
    int present = cJSON_GetObjectItemCaseSensitive(obj, key) != NULL;
    esg_status st = esg_json_get_double(obj, key, path, required, &v, err);
    if (st != ESG_OK || !present)
        return st;
    if (!(lo_open ? v > lo : v >= lo) || !(v <= hi)) {
        char upper[48] = "";
        if (hi < INFINITY)
            snprintf(upper, sizeof upper, " and <= %g", hi);
        return esg_error_set(err, ESG_EINVAL, "%s.%s: must be %s %g%s, got %.17g", path, key,
                             lo_open ? ">" : ">=", lo, upper, v);
    }
    *out = v;
    return ESG_OK;
}

/* ---- surfaces ---------------------------------------------------------- */

static const char *const common_params[] = {"scale", "umin", "umax", "vmin", "vmax"};
#define NCOMMON (sizeof common_params / sizeof common_params[0])

esg_status esg_surface_from_json(const cJSON *obj, const char *path, esg_surface_t **out,
                                 esg_error_t *err)
{
    static const char *const keys[] = {"name", "kind", "builtin", "params", NULL};
    if (!out)
        return esg_error_set(err, ESG_EINVAL, "%s: no output pointer", path);
    *out = NULL;
    esg_status st = esg_json_check_keys(obj, path, keys, err);
    if (st != ESG_OK)
        return st;
    const char *name = NULL, *kind = NULL, *builtin = NULL;
    if ((st = get_name(obj, "name", path, &name, err)) != ESG_OK ||
        (st = esg_json_get_string(obj, "kind", path, 1, ESG_NAME_MAX, &kind, err)) != ESG_OK)
        return st;
    if (strcmp(kind, "builtin") != 0)
        return esg_error_set(err, ESG_EINVAL,
                             "%s.kind: '%s' is not supported here (\"builtin\", \"remote\" or "
                             "\"lattice\")",
                             path, kind);
    if ((st = esg_json_get_string(obj, "builtin", path, 1, ESG_NAME_MAX, &builtin, err)) != ESG_OK)
        return st;
    const esg_builtin_info_t *info = esg_builtin_find(builtin);
    if (!info) {
        char list[400] = "";
        size_t used = 0;
        for (size_t k = 0; k < esg_builtin_count() && used < sizeof list; k++) {
            int w = snprintf(list + used, sizeof list - used, "%s%s", k ? ", " : "",
                             esg_builtin_info(k)->name);
            if (w < 0)
                break;
            used += (size_t)w;
        }
        return esg_error_set(err, ESG_EINVAL, "%s.builtin: unknown builtin surface '%s' (known: %s)",
                             path, builtin, list);
    }

    esg_param_t params[NCOMMON + ESG_BUILTIN_MAX_PARAMS];
    size_t np = 0;
    const cJSON *pj = cJSON_GetObjectItemCaseSensitive(obj, "params");
    if (pj) {
        char ppath[PATH_MAX_LEN + 16];
        snprintf(ppath, sizeof ppath, "%s.params", path);
        const char *allowed[NCOMMON + ESG_BUILTIN_MAX_PARAMS + 1];
        size_t na = 0;
        for (size_t k = 0; k < info->nparams && k < ESG_BUILTIN_MAX_PARAMS; k++)
            allowed[na++] = info->param_names[k];
        for (size_t k = 0; k < NCOMMON; k++)
            allowed[na++] = common_params[k];
        allowed[na] = NULL;
        if ((st = esg_json_check_keys(pj, ppath, allowed, err)) != ESG_OK)
            return st;
        /* check_keys admits each allowed key once, so np <= na. */
        for (const cJSON *x = pj->child; x && np < na; x = x->next) {
            double v = 0;
            if ((st = esg_json_get_double(pj, x->string, ppath, 1, &v, err)) != ESG_OK)
                return st;
            params[np].key = x->string;
            params[np].value = v;
            np++;
        }
    }
    st = esg_builtin_new(builtin, name, params, np, out, err);
    if (st != ESG_OK) {
        esg_error_prefix(err, "%s: ", path);
        *out = NULL;
    }
    return st;
}

/* ---- surfaces an engine evaluates (remote, lattice) ----------------------- */

/* A case file may declare a surface that an engine defines in the daemon
   session ("remote" or "lattice"): the case gives its name and domain, so
   that edges are checked against it; evaluating it here is an error. */
static esg_status declared_eval(void *ctx, size_t n, const double *uv, double *out,
                                esg_error_t *err)
{
    (void)n, (void)uv, (void)out;
    const char *what = ctx;
    return esg_error_set(err, ESG_EEVAL,
                         "a %s surface is evaluated by its engine through the daemon "
                         "(esg solve CASE --session-file FILE), not in process",
                         what);
}

static const esg_surface_ops_t declared_ops = {declared_eval, NULL};

static esg_status declared_from_json(const cJSON *obj, const char *path, const char *name,
                                     int lattice, esg_surface_t **out, esg_error_t *err)
{
    static const char *const rkeys[] = {"name", "kind", "domain", "transport", NULL};
    static const char *const lkeys[] = {"name", "kind", "domain", NULL};
    esg_status st = esg_json_check_keys(obj, path, lattice ? lkeys : rkeys, err);
    if (st != ESG_OK)
        return st;
    const cJSON *d = cJSON_GetObjectItemCaseSensitive(obj, "domain");
    char dpath[PATH_MAX_LEN + 16];
    snprintf(dpath, sizeof dpath, "%s.domain", path);
    if (!d)
        return esg_error_set(err, ESG_EINVAL, "%s: required (umin, umax, vmin, vmax)", dpath);
    double dom[4];
    if ((st = esg_json_get_doubles(d, dpath, dom, 4, err)) != ESG_OK)
        return st;
    if (!(dom[0] < dom[1]) || !(dom[2] < dom[3]))
        return esg_error_set(err, ESG_EINVAL,
                             "%s: [%.17g, %.17g, %.17g, %.17g] is empty (need umin < umax, "
                             "vmin < vmax)", dpath, dom[0], dom[1], dom[2], dom[3]);
    if (!lattice) {
        const char *tr = "binary";
        if ((st = esg_json_get_string(obj, "transport", path, 0, 16, &tr, err)) != ESG_OK)
            return st;
        if (strcmp(tr, "binary") && strcmp(tr, "json"))
            return esg_error_set(err, ESG_EINVAL, "%s.transport: must be \"binary\" or \"json\"",
                                 path);
    }
    /* ctx is a static string: no destroy. */
    *out = esg_surface_new(name, &declared_ops, (void *)(lattice ? "lattice" : "remote"), dom,
                           err);
    if (!*out) {
        esg_error_prefix(err, "%s: ", path);
        return err && err->status ? err->status : ESG_ENOMEM;
    }
    return ESG_OK;
}

esg_status esg_case_surface_from_json(const cJSON *obj, const char *path, esg_surface_t **out,
                                      esg_case_kind *kind, esg_error_t *err)
{
    *kind = ESG_CASE_BUILTIN;
    const cJSON *kj = cJSON_GetObjectItemCaseSensitive(obj, "kind");
    const char *k = cJSON_IsString(kj) ? kj->valuestring : "";
    int remote = strcmp(k, "remote") == 0, lattice = strcmp(k, "lattice") == 0;
    if (!remote && !lattice)
        return esg_surface_from_json(obj, path, out, err);
    *out = NULL;
    const char *name = NULL;
    esg_status st = get_name(obj, "name", path, &name, err);
    if (st != ESG_OK)
        return st;
    *kind = lattice ? ESG_CASE_LATTICE : ESG_CASE_REMOTE;
    return declared_from_json(obj, path, name, lattice, out, err);
}

/* ---- curves ------------------------------------------------------------ */

/* "params": {key: number} of a builtin curve into pars[] (keys borrowed). */
static esg_status curve_params(const cJSON *pj, const char *path, esg_param_t *pars, size_t *np,
                               esg_error_t *err)
{
    *np = 0;
    if (!pj)
        return ESG_OK;
    if (!cJSON_IsObject(pj))
        return esg_error_set(err, ESG_EINVAL, "%s.params: expected an object, got %s", path,
                             kind_of(pj));
    char ppath[PATH_MAX_LEN + 16];
    snprintf(ppath, sizeof ppath, "%s.params", path);
    for (const cJSON *x = pj->child; x; x = x->next) {
        if (*np >= 20)
            return esg_error_set(err, ESG_EINVAL, "%s: more than 20 parameters", ppath);
        for (size_t q = 0; q < *np; q++)
            if (strcmp(pars[q].key, x->string) == 0)
                return esg_error_set(err, ESG_EINVAL, "%s.%s: given twice", ppath, x->string);
        double v = 0;
        esg_status st = esg_json_get_double(pj, x->string, ppath, 1, &v, err);
        if (st != ESG_OK)
            return st;
        pars[*np].key = x->string;
        pars[(*np)++].value = v;
    }
    return ESG_OK;
}

esg_status esg_curve_from_json(const cJSON *obj, const char *path, esg_curve_t **out,
                               esg_error_t *err)
{
    static const char *const keys[] = {"name", "kind", "builtin", "params", "t", "points", NULL};
    if (!out)
        return esg_error_set(err, ESG_EINVAL, "%s: no output pointer", path);
    *out = NULL;
    esg_status st = esg_json_check_keys(obj, path, keys, err);
    if (st != ESG_OK)
        return st;
    const char *name = NULL, *kind = NULL;
    if ((st = get_name(obj, "name", path, &name, err)) != ESG_OK ||
        (st = esg_json_get_string(obj, "kind", path, 1, ESG_NAME_MAX, &kind, err)) != ESG_OK)
        return st;
    if (strcmp(kind, "builtin") == 0) {
        const char *builtin = NULL;
        esg_param_t pars[20];
        size_t np = 0;
        if ((st = esg_json_get_string(obj, "builtin", path, 1, ESG_NAME_MAX, &builtin, err)) !=
                ESG_OK ||
            (st = curve_params(cJSON_GetObjectItemCaseSensitive(obj, "params"), path, pars, &np,
                               err)) != ESG_OK)
            return st;
        if (cJSON_GetObjectItemCaseSensitive(obj, "t") ||
            cJSON_GetObjectItemCaseSensitive(obj, "points"))
            return esg_error_set(err, ESG_EINVAL,
                                 "%s: \"t\" and \"points\" belong to lattice curves", path);
        st = esg_curve_builtin_new(builtin, name, pars, np, out, err);
        if (st != ESG_OK)
            esg_error_prefix(err, "%s.", path);
        return st;
    }
    if (strcmp(kind, "lattice") != 0)
        return esg_error_set(err, ESG_EINVAL,
                             "%s.kind: '%s' is not supported here (case files take \"builtin\" "
                             "or \"lattice\"; the daemon also \"remote\")",
                             path, kind);
    if (cJSON_GetObjectItemCaseSensitive(obj, "builtin") ||
        cJSON_GetObjectItemCaseSensitive(obj, "params"))
        return esg_error_set(err, ESG_EINVAL,
                             "%s: \"builtin\" and \"params\" belong to builtin curves", path);
    const cJSON *tj = cJSON_GetObjectItemCaseSensitive(obj, "t");
    const cJSON *pj = cJSON_GetObjectItemCaseSensitive(obj, "points");
    if (!cJSON_IsArray(tj) || !cJSON_IsArray(pj))
        return esg_error_set(err, ESG_EINVAL, "%s.%s: missing or not an array (required)", path,
                             cJSON_IsArray(tj) ? "points" : "t");
    const int n = cJSON_GetArraySize(tj);
    if (n < 2 || n > (1 << 20))
        return esg_error_set(err, ESG_EINVAL, "%s.t: must have 2 to %d entries, got %d", path,
                             1 << 20, n);
    if (cJSON_GetArraySize(pj) != n)
        return esg_error_set(err, ESG_EINVAL,
                             "%s.points: must have one entry per t (%d), got %d", path, n,
                             cJSON_GetArraySize(pj));
    double *t = malloc((size_t)n * sizeof *t), *d = malloc(9 * (size_t)n * sizeof *d);
    if (!t || !d) {
        free(t);
        free(d);
        return oom(err, path);
    }
    char sub[PATH_MAX_LEN + 32];
    snprintf(sub, sizeof sub, "%s.t", path);
    st = esg_json_get_doubles(tj, sub, t, (size_t)n, err);
    int k = 0;
    for (const cJSON *x = pj->child; st == ESG_OK && x; x = x->next, k++) {
        snprintf(sub, sizeof sub, "%s.points[%d]", path, k);
        st = esg_json_get_doubles(x, sub, d + 9 * k, 9, err);
    }
    if (st == ESG_OK && (st = esg_curve_lattice_new(name, (size_t)n, t, d, out, err)) != ESG_OK)
        esg_error_prefix(err, "%s.", path);
    free(t);
    free(d);
    return st;
}

/* ---- patches ----------------------------------------------------------- */

/* Resolves an intersection's other surface and a curve side's curves by
   name. */
typedef struct {
    esg_surface_lookup_fn fn;
    void *ctx;
    esg_curve_lookup_fn cfn;
    void *cctx;
} lookup_t;

/* A curve side's "curve" (a name or a chain of names), "pcurve" (the same
   shape) and "joints" into p->chain[s]. */
static esg_status decode_chain(const cJSON *obj, const char *path, const lookup_t *lk,
                               esg_patch_t *p, int s, esg_error_t *err)
{
    esg_chain_t *ch = &p->chain[s];
    memset(ch, 0, sizeof *ch);
    static const char *const fields[2] = {"curve", "pcurve"};
    for (int f = 0; f < 2; f++) {
        const cJSON *x = cJSON_GetObjectItemCaseSensitive(obj, fields[f]);
        if (!x)
            continue;
        const int chain = cJSON_IsArray(x);
        const int n = chain ? cJSON_GetArraySize(x) : 1;
        if (!chain && !cJSON_IsString(x))
            return esg_error_set(err, ESG_EINVAL,
                                 "%s.%s: expected a curve name or an array of them, got %s", path,
                                 fields[f], kind_of(x));
        if (n < 1 || n > ESG_CHAIN_MAX)
            return esg_error_set(err, ESG_EINVAL, "%s.%s: a chain of 1 to %d curves, got %d",
                                 path, fields[f], ESG_CHAIN_MAX, n);
        if (f == 1 && n != ch->ncurve)
            return esg_error_set(err, ESG_EINVAL,
                                 "%s.pcurve: one pcurve per curve of the chain (%d), got %d", path,
                                 ch->ncurve, n);
        for (int k = 0; k < n; k++) {
            const cJSON *e = chain ? cJSON_GetArrayItem(x, k) : x;
            char sub[PATH_MAX_LEN + 40];
            if (chain)
                snprintf(sub, sizeof sub, "%s.%s[%d]", path, fields[f], k);
            else
                snprintf(sub, sizeof sub, "%s.%s", path, fields[f]);
            if (!cJSON_IsString(e))
                return esg_error_set(err, ESG_EINVAL, "%s: expected a curve name, got %s", sub,
                                     kind_of(e));
            esg_status nst = esg_name_check(e->valuestring, sub, err);
            if (nst != ESG_OK)
                return nst;
            const esg_curve_t *c = lk->cfn ? lk->cfn(lk->cctx, e->valuestring) : NULL;
            if (!c)
                return esg_error_set(err, ESG_EINVAL, "%s: unknown curve '%s'", sub,
                                     e->valuestring);
            if (f == 0)
                ch->curve[k] = c;
            else
                ch->pcurve[k] = c;
        }
        if (f == 0)
            ch->ncurve = n;
    }
    const cJSON *jj = cJSON_GetObjectItemCaseSensitive(obj, "joints");
    if (jj) {
        char sub[PATH_MAX_LEN + 40];
        snprintf(sub, sizeof sub, "%s.joints", path);
        if (!cJSON_IsArray(jj) || cJSON_GetArraySize(jj) != ch->ncurve - 1)
            return esg_error_set(err, ESG_EINVAL,
                                 "%s: a chain of %d curves takes %d joint node indices", sub,
                                 ch->ncurve, ch->ncurve - 1);
        const int n = esg_patch_side_nodes(p, s);
        int k = 0;
        for (const cJSON *x = jj->child; x; x = x->next, k++) {
            const double v = cJSON_IsNumber(x) ? x->valuedouble : NAN;
            if (!(v == floor(v)) || v <= (k ? ch->joint[k - 1] : 1) || v >= n)
                return esg_error_set(err, ESG_EINVAL,
                                     "%s[%d]: must be a node index between %d and %d "
                                     "(exclusive, increasing)",
                                     sub, k, k ? ch->joint[k - 1] : 1, n);
            ch->joint[k] = (int)v;
        }
    }
    return ESG_OK;
}

static esg_status decode_edge(const cJSON *obj, const char *path, const double dom[4],
                              const esg_surface_t *own, const lookup_t *lk, esg_patch_t *p,
                              int side, esg_error_t *err)
{
    static const char *const keys[] = {"u",     "v",      "orthogonal", "intersect", "collapsed",
                                       "curve", "pcurve", "joints",     NULL};
    esg_edge_t *e = &p->edge[side];
    esg_status st = esg_json_check_keys(obj, path, keys, err);
    if (st != ESG_OK)
        return st;
    int has_u = cJSON_GetObjectItemCaseSensitive(obj, "u") != NULL;
    int has_v = cJSON_GetObjectItemCaseSensitive(obj, "v") != NULL;
    int has_x = cJSON_GetObjectItemCaseSensitive(obj, "intersect") != NULL;
    int has_c = cJSON_GetObjectItemCaseSensitive(obj, "curve") != NULL;
    if (has_u + has_v + has_x + has_c != 1)
        return esg_error_set(err, ESG_EINVAL,
                             "%s: needs exactly one of \"u\" (a u = c line), \"v\" (a v = d "
                             "line), \"intersect\" (where the surface meets another) or "
                             "\"curve\" (a curve or a chain of curves)%s",
                             path, has_u + has_v + has_x + has_c ? ", got more" : "");
    if (!has_c && (cJSON_GetObjectItemCaseSensitive(obj, "pcurve") ||
                   cJSON_GetObjectItemCaseSensitive(obj, "joints")))
        return esg_error_set(err, ESG_EINVAL,
                             "%s: \"pcurve\" and \"joints\" belong to curve sides", path);
    int orth = 0, coll = 0;
    if ((st = esg_json_get_bool(obj, "orthogonal", path, 0, &orth, err)) != ESG_OK ||
        (st = esg_json_get_bool(obj, "collapsed", path, 0, &coll, err)) != ESG_OK)
        return st;
    if (coll && (has_x || has_c || orth))
        return esg_error_set(err, ESG_EINVAL,
                             "%s.collapsed: %s", path,
                             has_x || has_c
                                 ? "only a parameter line (\"u\" or \"v\") can be collapsed"
                                 : "a collapsed side (one point) cannot be orthogonal");
    if (has_c) {
        if ((st = decode_chain(obj, path, lk, p, side, err)) != ESG_OK)
            return st;
        *e = (esg_edge_t){.kind = ESG_EDGE_CURVE, .orthogonal = orth};
        return ESG_OK;
    }
    if (has_x) {
        const char *on = NULL;
        if ((st = get_name(obj, "intersect", path, &on, err)) != ESG_OK)
            return st;
        const esg_surface_t *other = lk->fn(lk->ctx, on);
        if (!other)
            return esg_error_set(err, ESG_EINVAL, "%s.intersect: unknown surface '%s'", path, on);
        if (other == own)
            return esg_error_set(err, ESG_EINVAL,
                                 "%s.intersect: '%s' is the patch's own surface (an edge lies "
                                 "where it meets another one)",
                                 path, on);
        *e = (esg_edge_t){.kind = ESG_EDGE_INTERSECT, .orthogonal = orth, .other = other};
        return ESG_OK;
    }
    const char *key = has_u ? "u" : "v";
    double v = 0;
    if ((st = esg_json_get_double(obj, key, path, 1, &v, err)) != ESG_OK)
        return st;
    const double *lim = has_u ? dom : dom + 2;
    if (v < lim[0] || v > lim[1])
        return esg_error_set(err, ESG_EDOMAIN,
                             "%s.%s: %.17g is outside the domain %s in [%.17g, %.17g] of "
                             "surface '%s'",
                             path, key, v, key, lim[0], lim[1], esg_surface_name(own));
    *e = (esg_edge_t){.kind = has_u ? ESG_EDGE_ULINE : ESG_EDGE_VLINE, .value = v, .orthogonal = orth, .collapsed = coll};
    return ESG_OK;
}

static esg_status decode_edges(const cJSON *obj, const char *path, const lookup_t *lk,
                               esg_patch_t *p, esg_error_t *err)
{
    static const char *const keys[] = {"imin", "imax", "jmin", "jmax", NULL};
    char epath[PATH_MAX_LEN + 16];
    snprintf(epath, sizeof epath, "%s.edges", path);
    if (!obj)
        return esg_error_set(err, ESG_EINVAL, "%s: missing (required)", epath);
    esg_status st = esg_json_check_keys(obj, epath, keys, err);
    if (st != ESG_OK)
        return st;
    double dom[4];
    esg_surface_domain(p->surf, dom);
    for (int s = 0; s < 4; s++) {
        char spath[PATH_MAX_LEN + 24];
        snprintf(spath, sizeof spath, "%s.%s", epath, keys[s]);
        const cJSON *ej = cJSON_GetObjectItemCaseSensitive(obj, keys[s]);
        if (!ej)
            return esg_error_set(err, ESG_EINVAL, "%s: missing (required)", spath);
        if ((st = decode_edge(ej, spath, dom, p->surf, lk, p, s, err)) != ESG_OK)
            return st;
    }
    /* Parameter-line sides: opposite ones are lines of the same kind with
       different values, neighbours lines of different kinds, so that the
       corners exist. An intersection side meets anything (its corners are
       found by Newton, METHOD §2). */
    const esg_edge_t *e = p->edge;
    const char *kn[2] = {"u", "v"};
#define LINE(s) (e[s].kind == ESG_EDGE_ULINE || e[s].kind == ESG_EDGE_VLINE)
    for (int a = 0; a < 4; a += 2) {
        if (!LINE(a) || !LINE(a + 1))
            continue;
        if (e[a + 1].kind != e[a].kind)
            return esg_error_set(err, ESG_EINVAL,
                                 "%s.%s: must be a %s-line like %s (opposite edges face each "
                                 "other)",
                                 epath, keys[a + 1], kn[e[a].kind], keys[a]);
        if (e[a + 1].value == e[a].value)
            return esg_error_set(err, ESG_EINVAL, "%s.%s.%s: equals %s.%s (an empty patch)",
                                 epath, keys[a + 1], kn[e[a].kind], keys[a], kn[e[a].kind]);
    }
    for (int a = 0; a < 2; a++)
        for (int b = 2; b < 4; b++)
            if (LINE(a) && LINE(b) && e[a].kind == e[b].kind)
                return esg_error_set(err, ESG_EINVAL,
                                     "%s.%s: must be a %s-line (%s is a %s-line: neighbouring "
                                     "edges meet in a corner)",
                                     epath, keys[b], kn[1 - e[a].kind], keys[a], kn[e[a].kind]);
#undef LINE
    return ESG_OK;
}

/* "corners": {"imin_jmin": [u, v], ...}: guesses for corners on an
   intersection side (METHOD §2), in the core's corner order. */
static esg_status decode_corners(const cJSON *obj, const char *path, esg_patch_t *p,
                                 esg_error_t *err)
{
    static const char *const keys[] = {"imin_jmin", "imax_jmin", "imin_jmax", "imax_jmax", NULL};
    static const int sides[4][2] = {{ESG_IMIN, ESG_JMIN}, {ESG_IMAX, ESG_JMIN},
                                    {ESG_IMIN, ESG_JMAX}, {ESG_IMAX, ESG_JMAX}};
    char cpath[PATH_MAX_LEN + 16];
    snprintf(cpath, sizeof cpath, "%s.corners", path);
    if (!cJSON_IsObject(obj))
        return esg_error_set(err, ESG_EINVAL, "%s: expected an object, got %s", cpath,
                             kind_of(obj));
    esg_status st = esg_json_check_keys(obj, cpath, keys, err);
    if (st != ESG_OK)
        return st;
    double dom[4];
    esg_surface_domain(p->surf, dom);
    for (int c = 0; c < 4; c++) {
        const cJSON *x = cJSON_GetObjectItemCaseSensitive(obj, keys[c]);
        if (!x)
            continue;
        char sub[PATH_MAX_LEN + 32];
        snprintf(sub, sizeof sub, "%s.%s", cpath, keys[c]);
        const int a = sides[c][0], b = sides[c][1];
        if (p->edge[a].kind != ESG_EDGE_INTERSECT && p->edge[b].kind != ESG_EDGE_INTERSECT &&
            p->edge[a].kind != ESG_EDGE_CURVE && p->edge[b].kind != ESG_EDGE_CURVE)
            return esg_error_set(err, ESG_EINVAL,
                                 "%s: edges %s and %s are parameter lines, so this corner is "
                                 "known and takes no guess",
                                 sub, esg_edge_side_name(a), esg_edge_side_name(b));
        double g[2];
        if ((st = esg_json_get_doubles(x, sub, g, 2, err)) != ESG_OK)
            return st;
        if (g[0] < dom[0] || g[0] > dom[1] || g[1] < dom[2] || g[1] > dom[3])
            return esg_error_set(err, ESG_EDOMAIN,
                                 "%s: (%.17g, %.17g) is outside the domain [%.17g, %.17g] x "
                                 "[%.17g, %.17g] of surface '%s'",
                                 sub, g[0], g[1], dom[0], dom[1], dom[2], dom[3],
                                 esg_surface_name(p->surf));
        p->corner_guess[c][0] = g[0];
        p->corner_guess[c][1] = g[1];
    }
    return ESG_OK;
}

/* Multiply man[k] by the I*J node values in arr (i fastest). */
static esg_status apply_nodes(const cJSON *arr, const char *field, double *man, size_t n,
                              esg_error_t *err)
{
    if (!cJSON_IsArray(arr))
        return esg_error_set(err, ESG_EINVAL, "%s: expected an array of %zu numbers, got %s",
                             field, n, kind_of(arr));
    size_t k = 0;
    for (const cJSON *x = arr->child; x; x = x->next, k++) {
        if (k >= n)
            return esg_error_set(err, ESG_EINVAL, "%s: expected I*J = %zu numbers, got more",
                                 field, n);
        if (!cJSON_IsNumber(x))
            return esg_error_set(err, ESG_EINVAL, "%s[%zu]: expected a number, got %s", field, k,
                                 kind_of(x));
        double v = x->valuedouble;
        if (!isfinite(v) || !(v > 0))
            return esg_error_set(err, ESG_EINVAL, "%s[%zu]: must be finite and > 0, got %.17g",
                                 field, k, v);
        double m = man[k] * v;
        if (!isfinite(m) || !(m > 0))
            return esg_error_set(err, ESG_EINVAL,
                                 "%s[%zu]: %.17g times the box value %.17g is not a positive "
                                 "finite number",
                                 field, k, v, man[k]);
        man[k] = m;
    }
    if (k != n)
        return esg_error_set(err, ESG_EINVAL, "%s: expected I*J = %zu numbers, got %zu", field, n,
                             k);
    return ESG_OK;
}

static esg_status decode_box(const cJSON *bj, const char *bpath, esg_patch_t *p,
                             esg_error_t *err)
{
    static const char *const keys[] = {"i", "j", "f", "g", NULL};
    esg_status st = esg_json_check_keys(bj, bpath, keys, err);
    if (st != ESG_OK)
        return st;
    long ir[2], jr[2];
    if ((st = get_int_pair(bj, "i", bpath, 1, p->I, ir, err)) != ESG_OK ||
        (st = get_int_pair(bj, "j", bpath, 1, p->J, jr, err)) != ESG_OK)
        return st;
    if (ir[0] > ir[1])
        return esg_error_set(err, ESG_EINVAL, "%s.i: empty range [%ld, %ld]", bpath, ir[0], ir[1]);
    if (jr[0] > jr[1])
        return esg_error_set(err, ESG_EINVAL, "%s.j: empty range [%ld, %ld]", bpath, jr[0], jr[1]);
    int has_f = cJSON_GetObjectItemCaseSensitive(bj, "f") != NULL;
    int has_g = cJSON_GetObjectItemCaseSensitive(bj, "g") != NULL;
    if (!has_f && !has_g)
        return esg_error_set(err, ESG_EINVAL, "%s: needs \"f\" or \"g\" (or both)", bpath);
    double f = 1, g = 1;
    if ((st = get_ranged(bj, "f", bpath, 0, 0, 1, INFINITY, &f, err)) != ESG_OK ||
        (st = get_ranged(bj, "g", bpath, 0, 0, 1, INFINITY, &g, err)) != ESG_OK)
        return st;
    for (long j = jr[0] - 1; j < jr[1]; j++)
        for (long i = ir[0] - 1; i < ir[1]; i++) {
            size_t k = (size_t)i + (size_t)p->I * (size_t)j;
            if (has_f)
                p->fman[k] = f;
            if (has_g)
                p->gman[k] = g;
        }
    return ESG_OK;
}

static esg_status decode_auto(const cJSON *aj, const char *apath, esg_autoctl_t *a,
                              esg_error_t *err)
{
    static const char *const keys[] = {"C", "a", "C_xi", "a_xi", "C_eta", "a_eta", NULL};
    esg_status st = esg_json_check_keys(aj, apath, keys, err);
    if (st != ESG_OK)
        return st;
    double C = AUTO_C_DEFAULT, e = AUTO_A_DEFAULT;
    if ((st = get_ranged(aj, "C", apath, 0, 0, 0, AUTO_C_MAX, &C, err)) != ESG_OK ||
        (st = get_ranged(aj, "a", apath, 0, 0, 1, AUTO_A_MAX, &e, err)) != ESG_OK)
        return st;
    a->enabled = 1;
    a->C_xi = a->C_eta = C;
    a->a_xi = a->a_eta = e;
    if ((st = get_ranged(aj, "C_xi", apath, 0, 0, 0, AUTO_C_MAX, &a->C_xi, err)) != ESG_OK ||
        (st = get_ranged(aj, "a_xi", apath, 0, 0, 1, AUTO_A_MAX, &a->a_xi, err)) != ESG_OK ||
        (st = get_ranged(aj, "C_eta", apath, 0, 0, 0, AUTO_C_MAX, &a->C_eta, err)) != ESG_OK ||
        (st = get_ranged(aj, "a_eta", apath, 0, 0, 1, AUTO_A_MAX, &a->a_eta, err)) != ESG_OK)
        return st;
    return ESG_OK;
}

static esg_status decode_control(const cJSON *obj, const char *path, esg_patch_t *p,
                                 esg_error_t *err)
{
    static const char *const keys[] = {"boxes", "f_nodes", "g_nodes", "auto", NULL};
    char cpath[PATH_MAX_LEN + 16];
    snprintf(cpath, sizeof cpath, "%s.control", path);
    esg_status st = esg_json_check_keys(obj, cpath, keys, err);
    if (st != ESG_OK)
        return st;
    char sub[PATH_MAX_LEN + 48];
    const cJSON *boxes = cJSON_GetObjectItemCaseSensitive(obj, "boxes");
    if (boxes) {
        snprintf(sub, sizeof sub, "%s.boxes", cpath);
        if (!cJSON_IsArray(boxes))
            return esg_error_set(err, ESG_EINVAL, "%s: expected an array, got %s", sub,
                                 kind_of(boxes));
        size_t k = 0;
        for (const cJSON *bj = boxes->child; bj; bj = bj->next, k++) {
            snprintf(sub, sizeof sub, "%s.boxes[%zu]", cpath, k);
            if ((st = decode_box(bj, sub, p, err)) != ESG_OK)
                return st;
        }
    }
    size_t n = (size_t)p->I * (size_t)p->J;
    const cJSON *fn = cJSON_GetObjectItemCaseSensitive(obj, "f_nodes");
    if (fn) {
        snprintf(sub, sizeof sub, "%s.f_nodes", cpath);
        if ((st = apply_nodes(fn, sub, p->fman, n, err)) != ESG_OK)
            return st;
    }
    const cJSON *gn = cJSON_GetObjectItemCaseSensitive(obj, "g_nodes");
    if (gn) {
        snprintf(sub, sizeof sub, "%s.g_nodes", cpath);
        if ((st = apply_nodes(gn, sub, p->gman, n, err)) != ESG_OK)
            return st;
    }
    const cJSON *aj = cJSON_GetObjectItemCaseSensitive(obj, "auto");
    if (aj) {
        snprintf(sub, sizeof sub, "%s.auto", cpath);
        if ((st = decode_auto(aj, sub, &p->autoctl, err)) != ESG_OK)
            return st;
    }
    return ESG_OK;
}

esg_status esg_patch_from_json(const cJSON *obj, const char *path, esg_surface_lookup_fn lookup,
                               void *lookup_ctx, esg_patch_t **out, esg_error_t *err)
{
    return esg_patch_from_json_curves(obj, path, lookup, lookup_ctx, NULL, NULL, out, err);
}

esg_status esg_patch_from_json_curves(const cJSON *obj, const char *path,
                                      esg_surface_lookup_fn lookup, void *lookup_ctx,
                                      esg_curve_lookup_fn clookup, void *clookup_ctx,
                                      esg_patch_t **out, esg_error_t *err)
{
    static const char *const keys[] = {"name",    "surface", "dims", "edges",
                                       "control", "corners", "init", NULL};
    if (!out || !lookup)
        return esg_error_set(err, ESG_EINVAL, "%s: no output pointer or surface lookup", path);
    *out = NULL;
    esg_status st = esg_json_check_keys(obj, path, keys, err);
    if (st != ESG_OK)
        return st;
    const char *name = NULL, *sname = NULL;
    if ((st = get_name(obj, "name", path, &name, err)) != ESG_OK ||
        (st = get_name(obj, "surface", path, &sname, err)) != ESG_OK)
        return st;
    const esg_surface_t *surf = lookup(lookup_ctx, sname);
    if (!surf)
        return esg_error_set(err, ESG_EINVAL, "%s.surface: unknown surface '%s'", path, sname);
    long dims[2];
    if ((st = get_int_pair(obj, "dims", path, 3, ESG_CASE_DIM_MAX, dims, err)) != ESG_OK)
        return st;
    if (dims[0] * dims[1] > ESG_CASE_NODES_MAX)
        return esg_error_set(err, ESG_ELIMIT, "%s.dims: %ld x %ld nodes exceeds the limit of %ld",
                             path, dims[0], dims[1], (long)ESG_CASE_NODES_MAX);
    esg_patch_t *p = esg_patch_new(name, surf, (int)dims[0], (int)dims[1], err);
    if (!p) {
        esg_error_prefix(err, "%s: ", path);
        return err ? err->status : ESG_ENOMEM;
    }
    const lookup_t lk = {lookup, lookup_ctx, clookup, clookup_ctx};
    if ((st = decode_edges(cJSON_GetObjectItemCaseSensitive(obj, "edges"), path, &lk, p, err)) !=
        ESG_OK)
        goto fail;
    const cJSON *gj = cJSON_GetObjectItemCaseSensitive(obj, "corners");
    if (gj && (st = decode_corners(gj, path, p, err)) != ESG_OK)
        goto fail;
    const char *init = NULL;
    if ((st = esg_json_get_string(obj, "init", path, 0, 32, &init, err)) != ESG_OK)
        goto fail;
    if (init && strcmp(init, "elliptic_edges") == 0) {
        p->elliptic_edges = 1;
    } else if (init && strcmp(init, "tfi") != 0) {
        st = esg_error_set(err, ESG_EINVAL,
                           "%s.init: must be \"tfi\" or \"elliptic_edges\", got '%s'", path, init);
        goto fail;
    }
    const cJSON *cj = cJSON_GetObjectItemCaseSensitive(obj, "control");
    if (cj && (st = decode_control(cj, path, p, err)) != ESG_OK)
        goto fail;
    /* Effective control starts as the manual one; automatic control (if
       any) is applied by the solver from the grid. */
    size_t n = (size_t)p->I * (size_t)p->J;
    memcpy(p->f, p->fman, n * sizeof *p->f);
    memcpy(p->g, p->gman, n * sizeof *p->g);
    *out = p;
    return ESG_OK;
fail:
    esg_patch_destroy(&p);
    return st;
}

/* ---- solver options ---------------------------------------------------- */

esg_status esg_solve_opts_from_json(const cJSON *obj, const char *path, esg_solve_opts_t *opt,
                                    esg_error_t *err)
{
    static const char *const keys[] = {"space",    "tol",        "max_iter", "max_backtrack",
                                       "freeze_tol", "chord", "sequencing", "linear",
                                       "untangle",   "untangle_size", "control", NULL};
    esg_solve_opts_default(opt);
    if (!obj)
        return ESG_OK;
    esg_status st = esg_json_check_keys(obj, path, keys, err);
    if (st != ESG_OK)
        return st;
    const char *space = NULL;
    if ((st = esg_json_get_string(obj, "space", path, 0, 32, &space, err)) != ESG_OK)
        return st;
    if (space) {
        if (strcmp(space, "physical") == 0)
            opt->space = ESG_SPACE_PHYSICAL;
        else if (strcmp(space, "parametric") == 0)
            opt->space = ESG_SPACE_PARAMETRIC;
        else
            return esg_error_set(err, ESG_EINVAL,
                                 "%s.space: must be \"physical\" or \"parametric\", got '%s'",
                                 path, space);
    }
    long mi = opt->max_iter, mb = opt->max_backtrack;
    if ((st = get_ranged(obj, "tol", path, 0, 0, 1, 1, &opt->tol, err)) != ESG_OK ||
        (st = get_ranged(obj, "freeze_tol", path, 0, 0, 0, 1, &opt->freeze_tol, err)) != ESG_OK ||
        (st = esg_json_get_int(obj, "max_iter", path, 0, 1, 1000, &mi, err)) != ESG_OK ||
        (st = esg_json_get_int(obj, "max_backtrack", path, 0, 0, 100, &mb, err)) != ESG_OK ||
        (st = get_ranged(obj, "untangle_size", path, 0, 0, 0, 100, &opt->untangle_size, err)) !=
            ESG_OK)
        return st;
    opt->max_iter = (int)mi;
    opt->max_backtrack = (int)mb;
    int chord = opt->chord;
    if ((st = esg_json_get_bool(obj, "chord", path, 0, &chord, err)) != ESG_OK)
        return st;
    opt->chord = chord;
    int untangle = opt->untangle;
    if ((st = esg_json_get_bool(obj, "untangle", path, 0, &untangle, err)) != ESG_OK)
        return st;
    opt->untangle = untangle;
    const char *seq = NULL;
    if ((st = esg_json_get_string(obj, "sequencing", path, 0, 32, &seq, err)) != ESG_OK)
        return st;
    if (seq) {
        if (strcmp(seq, "auto") == 0)
            opt->sequencing = -1;
        else if (strcmp(seq, "on") == 0)
            opt->sequencing = 1;
        else if (strcmp(seq, "off") == 0)
            opt->sequencing = 0;
        else
            return esg_error_set(err, ESG_EINVAL,
                                 "%s.sequencing: must be \"auto\", \"on\" or \"off\", got '%s'",
                                 path, seq);
    }
    const char *ctl = NULL;
    if ((st = esg_json_get_string(obj, "control", path, 0, 32, &ctl, err)) != ESG_OK)
        return st;
    if (ctl) {
        if (strcmp(ctl, "newton") == 0)
            opt->control_coupled = 1;
        else if (strcmp(ctl, "lagged") == 0)
            opt->control_coupled = 0;
        else
            return esg_error_set(err, ESG_EINVAL,
                                 "%s.control: must be \"newton\" or \"lagged\", got '%s'", path,
                                 ctl);
    }
    const char *lin = NULL;
    if ((st = esg_json_get_string(obj, "linear", path, 0, 32, &lin, err)) != ESG_OK)
        return st;
    if (lin) {
        if (strcmp(lin, "auto") == 0)
            opt->linear = ESG_LINEAR_AUTO;
        else if (strcmp(lin, "direct") == 0)
            opt->linear = ESG_LINEAR_DIRECT;
        else if (strcmp(lin, "krylov") == 0)
            opt->linear = ESG_LINEAR_KRYLOV;
        else if (strcmp(lin, "petsc") == 0)
            opt->linear = ESG_LINEAR_PETSC;
        else
            return esg_error_set(err, ESG_EINVAL,
                                 "%s.linear: must be \"auto\", \"direct\" or \"krylov\", got "
                                 "'%s' (or \"petsc\" in a PETSC=1 build)",
                                 path, lin);
    }
    return ESG_OK;
}

/* ---- whole cases ------------------------------------------------------- */

typedef struct {
    esg_surface_t **surf;
    size_t n;
} surf_list_t;

typedef struct {
    esg_curve_t **curve;
    size_t n;
} curve_list_t;

static const esg_curve_t *case_curve_lookup(void *ctx, const char *name)
{
    const curve_list_t *l = ctx;
    for (size_t k = 0; k < l->n; k++)
        if (strcmp(esg_curve_name(l->curve[k]), name) == 0)
            return l->curve[k];
    return NULL;
}

static const esg_surface_t *case_lookup(void *ctx, const char *name)
{
    const surf_list_t *l = ctx;
    for (size_t k = 0; k < l->n; k++)
        if (strcmp(esg_surface_name(l->surf[k]), name) == 0)
            return l->surf[k];
    return NULL;
}

static int side_of(const char *s)
{
    for (int k = 0; k < 4; k++)
        if (strcmp(s, esg_edge_side_name(k)) == 0)
            return k;
    return -1;
}

/* {"patch": "p", "edge": "imax"} -> patch index and side. */
static esg_status decode_edge_ref(const cJSON *obj, const char *path, const esg_case_t *c,
                                  int *pi, int *side, esg_error_t *err)
{
    static const char *const keys[] = {"patch", "edge", NULL};
    if (!obj)
        return esg_error_set(err, ESG_EINVAL, "%s: missing (required)", path);
    esg_status st = esg_json_check_keys(obj, path, keys, err);
    if (st != ESG_OK)
        return st;
    const char *pn = NULL, *en = NULL;
    if ((st = get_name(obj, "patch", path, &pn, err)) != ESG_OK ||
        (st = esg_json_get_string(obj, "edge", path, 1, 8, &en, err)) != ESG_OK)
        return st;
    *pi = -1;
    for (size_t k = 0; k < c->npatch; k++)
        if (strcmp(c->patch[k]->name, pn) == 0)
            *pi = (int)k;
    if (*pi < 0)
        return esg_error_set(err, ESG_EINVAL, "%s.patch: unknown patch '%s'", path, pn);
    if ((*side = side_of(en)) < 0)
        return esg_error_set(err, ESG_EINVAL,
                             "%s.edge: must be \"imin\", \"imax\", \"jmin\" or \"jmax\", got '%s'",
                             path, en);
    return ESG_OK;
}

static int edge_nodes(const esg_patch_t *p, int side)
{
    return side == ESG_IMIN || side == ESG_IMAX ? p->J : p->I;
}

static esg_status decode_shared(const cJSON *obj, const char *path, const esg_case_t *c,
                                esg_shared_t *sh, esg_error_t *err)
{
    static const char *const keys[] = {"a", "b", "reversed", "weights", "kind", NULL};
    esg_status st = esg_json_check_keys(obj, path, keys, err);
    if (st != ESG_OK)
        return st;
    char sub[PATH_MAX_LEN + 16];
    snprintf(sub, sizeof sub, "%s.a", path);
    if ((st = decode_edge_ref(cJSON_GetObjectItemCaseSensitive(obj, "a"), sub, c, &sh->pa, &sh->sa,
                              err)) != ESG_OK)
        return st;
    snprintf(sub, sizeof sub, "%s.b", path);
    if ((st = decode_edge_ref(cJSON_GetObjectItemCaseSensitive(obj, "b"), sub, c, &sh->pb, &sh->sb,
                              err)) != ESG_OK)
        return st;
    if (sh->pa == sh->pb && sh->sa == sh->sb)
        return esg_error_set(err, ESG_EINVAL, "%s.b: is the same edge as a", path);
    const esg_patch_t *pa = c->patch[sh->pa], *pb = c->patch[sh->pb];
    int na = edge_nodes(pa, sh->sa), nb = edge_nodes(pb, sh->sb);
    if (na != nb)
        return esg_error_set(err, ESG_EINVAL, "%s: edge a has %d nodes but edge b has %d", path, na,
                             nb);
    /* a patch's edge shared with its opposite side: a periodic side (an
       O-grid, METHOD §9) */
    if (sh->pa == sh->pb && (sh->sa ^ 1) != sh->sb)
        return esg_error_set(err, ESG_EINVAL,
                             "%s.b: patch '%s' can share an edge with itself only between "
                             "opposite sides (imin with imax, jmin with jmax: a periodic side), "
                             "not %s with %s",
                             path, pa->name, esg_edge_side_name(sh->sa),
                             esg_edge_side_name(sh->sb));
    for (size_t q = 0; q < c->nshared; q++) {
        const esg_shared_t *o = &c->shared[q];
        for (int end = 0; end < 2; end++) {
            const int p = end ? sh->pb : sh->pa, s = end ? sh->sb : sh->sa;
            if ((o->pa == p && o->sa == s) || (o->pb == p && o->sb == s))
                return esg_error_set(err, ESG_EINVAL,
                                     "%s.%s: edge %s.%s is shared twice (also by "
                                     "shared_edges[%zu])",
                                     path, end ? "b" : "a", c->patch[p]->name,
                                     esg_edge_side_name(s), q);
        }
    }
    sh->reversed = 0;
    if ((st = esg_json_get_bool(obj, "reversed", path, 0, &sh->reversed, err)) != ESG_OK)
        return st;
    double w[2] = {0.5, 0.5};
    const cJSON *wj = cJSON_GetObjectItemCaseSensitive(obj, "weights");
    if (wj) {
        snprintf(sub, sizeof sub, "%s.weights", path);
        if ((st = esg_json_get_doubles(wj, sub, w, 2, err)) != ESG_OK)
            return st;
        if (!(w[0] >= 0) || !(w[1] >= 0) || fabs(w[0] + w[1] - 1) > 1e-12)
            return esg_error_set(err, ESG_EINVAL,
                                 "%s: must be two numbers >= 0 with sum 1, got [%.15g, %.15g] "
                                 "(sum %.15g)",
                                 sub, w[0], w[1], w[0] + w[1]);
    }
    sh->wa = w[0];
    sh->wb = w[1];
    const char *kind = NULL;
    if ((st = esg_json_get_string(obj, "kind", path, 0, 16, &kind, err)) != ESG_OK)
        return st;
    sh->kind = ESG_SHARE_FIXED;
    if (kind) {
        if (strcmp(kind, "floating") == 0)
            sh->kind = ESG_SHARE_FLOATING;
        else if (strcmp(kind, "fixed") != 0)
            return esg_error_set(err, ESG_EINVAL,
                                 "%s.kind: must be \"fixed\" or \"floating\", got '%s'", path,
                                 kind);
    }
    /* Patches on different surfaces share the curve where the surfaces
       meet (each side the intersection with the other's surface, fixed:
       T9), or a seam: a curve that one side defines as a parameter line,
       fixed or floating, at any angle (METHOD §9). */
    if (pa->surf != pb->surf) {
        const esg_edge_t *ea = &pa->edge[sh->sa], *eb = &pb->edge[sh->sb];
        const int mutual = ea->kind == ESG_EDGE_INTERSECT && ea->other == pb->surf &&
                           eb->kind == ESG_EDGE_INTERSECT && eb->other == pa->surf;
        if (mutual && sh->kind == ESG_SHARE_FLOATING)
            return esg_error_set(err, ESG_EINVAL,
                                 "%s.kind: a floating interface along the intersection of "
                                 "'%s' and '%s' is not supported (fixed, or a seam on a "
                                 "parameter line)",
                                 path, esg_surface_name(pa->surf), esg_surface_name(pb->surf));
        const int la = ea->kind == ESG_EDGE_ULINE || ea->kind == ESG_EDGE_VLINE;
        const int lb = eb->kind == ESG_EDGE_ULINE || eb->kind == ESG_EDGE_VLINE;
        if (!mutual && !la && !lb)
            return esg_error_set(err, ESG_EINVAL,
                                 "%s: patches '%s' and '%s' lie on different surfaces, so %s.%s "
                                 "or %s.%s must be a parameter line (the seam's curve), or "
                                 "%s.%s must be {\"intersect\": \"%s\"} and %s.%s "
                                 "{\"intersect\": \"%s\"}",
                                 path, pa->name, pb->name, pa->name, esg_edge_side_name(sh->sa),
                                 pb->name, esg_edge_side_name(sh->sb), pa->name,
                                 esg_edge_side_name(sh->sa), esg_surface_name(pb->surf),
                                 pb->name, esg_edge_side_name(sh->sb),
                                 esg_surface_name(pa->surf));
    }
    return ESG_OK;
}

/* A top-level array field of 1..ESG_CASE_OBJECTS_MAX (or 0.. when optional)
   entries; *n is its length. */
static esg_status get_array(const cJSON *root, const char *key, int required, const cJSON **arr,
                            size_t *n, esg_error_t *err)
{
    *arr = cJSON_GetObjectItemCaseSensitive(root, key);
    *n = 0;
    if (!*arr) {
        if (required)
            return esg_error_set(err, ESG_EINVAL, "%s: missing (required)", key);
        return ESG_OK;
    }
    if (!cJSON_IsArray(*arr))
        return esg_error_set(err, ESG_EINVAL, "%s: expected an array, got %s", key,
                             kind_of(*arr));
    for (const cJSON *x = (*arr)->child; x; x = x->next)
        if (++*n > (size_t)ESG_CASE_OBJECTS_MAX)
            return esg_error_set(err, ESG_ELIMIT, "%s: more than %ld entries", key,
                                 (long)ESG_CASE_OBJECTS_MAX);
    if (required && *n == 0)
        return esg_error_set(err, ESG_EINVAL, "%s: must not be empty", key);
    return ESG_OK;
}

esg_status esg_case_from_json(const cJSON *root, esg_case_t **out, esg_error_t *err)
{
    static const char *const keys[] = {"name",         "surfaces", "curves", "patches",
                                       "shared_edges", "solver",   NULL};
    if (!out)
        return esg_error_set(err, ESG_EINVAL, "case: no output pointer");
    *out = NULL;
    esg_status st = esg_json_check_keys(root, "", keys, err);
    if (st != ESG_OK)
        return st;
    const char *name = NULL;
    if ((st = get_name(root, "name", "", &name, err)) != ESG_OK)
        return st;
    const cJSON *sarr, *parr, *sharr, *carr;
    size_t ns, np, nsh, nc;
    if ((st = get_array(root, "surfaces", 1, &sarr, &ns, err)) != ESG_OK ||
        (st = get_array(root, "curves", 0, &carr, &nc, err)) != ESG_OK ||
        (st = get_array(root, "patches", 1, &parr, &np, err)) != ESG_OK ||
        (st = get_array(root, "shared_edges", 0, &sharr, &nsh, err)) != ESG_OK)
        return st;

    esg_case_t *c = calloc(1, sizeof *c);
    if (!c)
        return oom(err, "case");
    memcpy(c->name, name, strlen(name) + 1);
    c->surf = calloc(ns, sizeof *c->surf);
    c->surf_kind = calloc(ns, sizeof *c->surf_kind);
    c->patch = calloc(np, sizeof *c->patch);
    c->shared = calloc(nsh ? nsh : 1, sizeof *c->shared);
    c->curve = calloc(nc ? nc : 1, sizeof *c->curve);
    if (!c->surf || !c->surf_kind || !c->patch || !c->shared || !c->curve) {
        st = oom(err, "case");
        goto fail;
    }
    char path[PATH_MAX_LEN];
    size_t k = 0;
    for (const cJSON *x = sarr->child; x; x = x->next, k++) {
        snprintf(path, sizeof path, "surfaces[%zu]", k);
        if ((st = esg_case_surface_from_json(x, path, &c->surf[k], &c->surf_kind[k], err)) !=
            ESG_OK)
            goto fail;
        c->nsurf++;
        for (size_t q = 0; q < k; q++)
            if (strcmp(esg_surface_name(c->surf[q]), esg_surface_name(c->surf[k])) == 0) {
                st = esg_error_set(err, ESG_EINVAL,
                                   "%s.name: duplicate surface name '%s' (also surfaces[%zu])",
                                   path, esg_surface_name(c->surf[k]), q);
                goto fail;
            }
    }
    surf_list_t list = {c->surf, c->nsurf};
    k = 0;
    if (carr)
        for (const cJSON *x = carr->child; x; x = x->next, k++) {
            snprintf(path, sizeof path, "curves[%zu]", k);
            if ((st = esg_curve_from_json(x, path, &c->curve[k], err)) != ESG_OK)
                goto fail;
            c->ncurve++;
            for (size_t q = 0; q < k; q++)
                if (strcmp(esg_curve_name(c->curve[q]), esg_curve_name(c->curve[k])) == 0) {
                    st = esg_error_set(err, ESG_EINVAL,
                                       "%s.name: duplicate curve name '%s' (also curves[%zu])",
                                       path, esg_curve_name(c->curve[k]), q);
                    goto fail;
                }
        }
    curve_list_t clist = {c->curve, c->ncurve};
    long nodes = 0;
    k = 0;
    for (const cJSON *x = parr->child; x; x = x->next, k++) {
        snprintf(path, sizeof path, "patches[%zu]", k);
        if ((st = esg_patch_from_json_curves(x, path, case_lookup, &list, case_curve_lookup,
                                             &clist, &c->patch[k], err)) != ESG_OK)
            goto fail;
        c->npatch++;
        for (size_t q = 0; q < k; q++)
            if (strcmp(c->patch[q]->name, c->patch[k]->name) == 0) {
                st = esg_error_set(err, ESG_EINVAL,
                                   "%s.name: duplicate patch name '%s' (also patches[%zu])", path,
                                   c->patch[k]->name, q);
                goto fail;
            }
        nodes += (long)c->patch[k]->I * c->patch[k]->J;
        if (nodes > ESG_CASE_NODES_MAX) {
            st = esg_error_set(err, ESG_ELIMIT,
                               "%s.dims: the case's patches exceed %ld nodes in all", path,
                               (long)ESG_CASE_NODES_MAX);
            goto fail;
        }
    }
    k = 0;
    if (sharr)
        for (const cJSON *x = sharr->child; x; x = x->next, k++) {
            snprintf(path, sizeof path, "shared_edges[%zu]", k);
            if ((st = decode_shared(x, path, c, &c->shared[k], err)) != ESG_OK)
                goto fail;
            c->nshared++;
        }
    if ((st = esg_solve_opts_from_json(cJSON_GetObjectItemCaseSensitive(root, "solver"), "solver",
                                       &c->opt, err)) != ESG_OK)
        goto fail;
    *out = c;
    return ESG_OK;
fail:
    esg_case_destroy(&c);
    return st;
}

esg_status esg_case_read(const char *path, cJSON **root, esg_case_t **out, esg_error_t *err)
{
    if (!out || !root)
        return esg_error_set(err, ESG_EINVAL, "case: no output pointer");
    *out = NULL;
    *root = NULL;
    char *buf = NULL;
    size_t len = 0;
    esg_status st = esg_file_read(path, ESG_CASE_FILE_MAX, &buf, &len, err);
    if (st != ESG_OK)
        return st;
    *root = esg_json_parse(buf, len, err);
    free(buf);
    if (!*root)
        return err && err->status ? err->status : ESG_EINVAL;
    st = esg_case_from_json(*root, out, err);
    if (st != ESG_OK) {
        cJSON_Delete(*root);
        *root = NULL;
    }
    return st;
}

esg_status esg_case_load(const char *path, esg_case_t **out, esg_error_t *err)
{
    cJSON *root = NULL;
    esg_status st = esg_case_read(path, &root, out, err);
    cJSON_Delete(root);
    return st;
}

void esg_case_destroy(esg_case_t **self_p)
{
    if (!self_p || !*self_p)
        return;
    esg_case_t *c = *self_p;
    /* Patches borrow surfaces: patches first. */
    for (size_t k = 0; c->patch && k < c->npatch; k++)
        esg_patch_destroy(&c->patch[k]);
    for (size_t k = 0; c->surf && k < c->nsurf; k++)
        esg_surface_destroy(&c->surf[k]);
    for (size_t k = 0; c->curve && k < c->ncurve; k++)
        esg_curve_destroy(&c->curve[k]);
    free(c->curve);
    free(c->patch);
    free(c->surf);
    free(c->surf_kind);
    free(c->shared);
    free(c);
    *self_p = NULL;
}
