/* esg_report.c: the solve result, its iteration records, quality and the
   report object, encoded and decoded in one place (esg_report.h). */
#include "esg_report.h"

#include "esg_json.h"

#include <limits.h>
#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---- one table per struct: the member, its key, its type --------------- */

typedef enum {
    F_BOOL,   /* int, 0 or 1: true / false                              */
    F_INT,    /* int, >= 0                                              */
    F_LONG,   /* long, >= 0                                             */
    F_SIZE,   /* size_t, exact in a double (< 2^53)                     */
    F_NUM,    /* double; null when not finite                           */
    F_TIME,   /* double, seconds, finite and >= 0                       */
} ftype;

typedef struct {
    const char *group;   /* NULL: a member of the object itself, else of obj.group */
    const char *key;
    ftype type;
    size_t off;          /* offsetof the member                              */
} field_t;

#define R(g, k, t, m) {g, k, t, offsetof(esg_solve_result_t, m)}
static const field_t result_fields[] = {
    R(NULL, "converged", F_BOOL, converged),
    R(NULL, "iterations", F_INT, iterations),
    R(NULL, "residual0", F_NUM, residual0),
    R(NULL, "residual", F_NUM, residual),
    R(NULL, "unknowns", F_SIZE, unknowns),
    R(NULL, "nnz", F_SIZE, nnz),
    R("solver", "levels", F_INT, levels),
    R("solver", "coarse_iterations", F_INT, coarse_iterations),
    R("solver", "levels_abandoned", F_INT, seq_abandoned),
    R("solver", "factorizations", F_INT, factorizations),
    R("solver", "krylov_iterations", F_LONG, lin_its),
    R("solver", "krylov_fallbacks", F_INT, lin_fallbacks),
    R("solver", "control_relaxations", F_INT, control_relaxations),
    R("solver", "control_accelerated", F_BOOL, control_accelerated),
    R("solver", "control_krylov_iterations", F_LONG, ctl_its),
    R("solver", "control_frozen_level", F_INT, forced_freeze_level),
    R("timing", "evaluation", F_TIME, t_eval),
    R("timing", "assembly", F_TIME, t_assemble),
    R("timing", "symbolic", F_TIME, t_symbolic),
    R("timing", "numeric", F_TIME, t_numeric),
    R("timing", "linear_solve", F_TIME, t_solve),
    R("timing", "untangle", F_TIME, t_untangle),
    R("timing", "total", F_TIME, t_total),
};
/* solver.untangle, null when no patch was untangled (then all of these are 0) */
static const field_t untangle_fields[] = {
    R(NULL, "patches", F_INT, untangled),
    R(NULL, "folded_before", F_SIZE, folded_elliptic),
    R(NULL, "folded_after", F_SIZE, folded_untangled),
    R(NULL, "iterations", F_INT, untangle_its),
    R(NULL, "converged", F_BOOL, untangle_converged),
};
#undef R
#define I(k, t, m) {NULL, k, t, offsetof(esg_iter_t, m)}
static const field_t iter_fields[] = {
    I("iter", F_INT, iter),
    I("residual", F_NUM, residual),
    I("step", F_NUM, step),
    I("lambda", F_NUM, lambda),
    I("frozen", F_BOOL, frozen),
    I("chord", F_BOOL, chord),
    I("level", F_INT, level),
    I("krylov_iterations", F_INT, lin_its),
    I("control_krylov_iterations", F_INT, ctl_its),
    I("forcing", F_NUM, forcing),
    I("omega", F_NUM, omega),
    I("evaluation", F_TIME, t_eval),
    I("assembly", F_TIME, t_assemble),
    I("symbolic", F_TIME, t_symbolic),
    I("numeric", F_TIME, t_numeric),
    I("linear_solve", F_TIME, t_solve),
    I("elapsed", F_TIME, elapsed),
};
#undef I
#define NF(a) (sizeof a / sizeof a[0])

static const char *const linear_names[] = {"auto", "direct", "krylov", "petsc"};   /* esg_linear + 1 */

static esg_status oom(esg_error_t *err)
{
    return esg_error_set(err, ESG_ENOMEM, "report: out of memory");
}

/* A number, or null when it is not finite (a failed solve may leave one). */
static cJSON *num_or_null(double v)
{
    return isfinite(v) ? esg_json_number(v) : cJSON_CreateNull();
}

static int add_num(cJSON *obj, const char *key, double v) { return esg_json_add_item(obj, key, num_or_null(v)); }

/* Array of n values (null where not finite) under key. */
static int add_arr(cJSON *obj, const char *key, const double *v, size_t n)
{
    cJSON *arr = cJSON_CreateArray();
    if (!esg_json_add_item(obj, key, arr))
        return 0;
    for (size_t k = 0; k < n; k++) {
        cJSON *x = num_or_null(v[k]);
        if (!x || !cJSON_AddItemToArray(arr, x)) {
            cJSON_Delete(x);
            return 0;
        }
    }
    return 1;
}

static int encode_field(cJSON *obj, const field_t *f, const void *base)
{
    const char *p = (const char *)base + f->off;
    switch (f->type) {
    case F_BOOL: return esg_json_add_item(obj, f->key, cJSON_CreateBool(*(const int *)p != 0));
    case F_INT: return esg_json_add_item(obj, f->key, cJSON_CreateNumber(*(const int *)p));
    case F_LONG: return esg_json_add_item(obj, f->key, cJSON_CreateNumber((double)*(const long *)p));
    case F_SIZE: return esg_json_add_item(obj, f->key, cJSON_CreateNumber((double)*(const size_t *)p));
    case F_NUM:
    case F_TIME: return add_num(obj, f->key, *(const double *)p);
    }
    return 0;
}

/* The member f of obj into base, range-checked; `where` names obj. */
static esg_status decode_field(const cJSON *obj, const char *where, const field_t *f, void *base,
                               esg_error_t *err)
{
    char *p = (char *)base + f->off;
    const cJSON *x = cJSON_GetObjectItemCaseSensitive(obj, f->key);
    if (!x)
        return esg_error_set(err, ESG_EINVAL, "%s.%s: missing", where, f->key);
    if (f->type == F_BOOL) {
        if (!cJSON_IsBool(x))
            return esg_error_set(err, ESG_EINVAL, "%s.%s: must be a boolean", where, f->key);
        *(int *)p = cJSON_IsTrue(x);
        return ESG_OK;
    }
    if (f->type == F_NUM && cJSON_IsNull(x)) {
        *(double *)p = NAN;
        return ESG_OK;
    }
    if (!cJSON_IsNumber(x) || !isfinite(x->valuedouble))
        return esg_error_set(err, ESG_EINVAL, "%s.%s: must be a finite number", where, f->key);
    const double v = x->valuedouble;
    const double hi = f->type == F_INT ? INT_MAX : f->type == F_LONG ? (double)LONG_MAX
                                                                     : 9007199254740992.0;
    if (f->type == F_NUM) {
        *(double *)p = v;
        return ESG_OK;
    }
    if (f->type == F_TIME) {
        if (v < 0)
            return esg_error_set(err, ESG_EINVAL, "%s.%s: seconds must be >= 0", where, f->key);
        *(double *)p = v;
        return ESG_OK;
    }
    if (v < 0 || v > hi || v != floor(v))
        return esg_error_set(err, ESG_EINVAL, "%s.%s: must be an integer in [0, %.0f]", where,
                             f->key, hi);
    if (f->type == F_INT)
        *(int *)p = (int)v;
    else if (f->type == F_LONG)
        *(long *)p = (long)v;
    else
        *(size_t *)p = (size_t)v;
    return ESG_OK;
}

/* The object for group g of obj (created on first use when encoding). */
static cJSON *group_of(cJSON *obj, const char *g)
{
    if (!g)
        return obj;
    cJSON *o = cJSON_GetObjectItemCaseSensitive(obj, g);
    if (!o)
        o = cJSON_AddObjectToObject(obj, g);
    return o;
}

/* ---- iteration records and results --------------------------------- */

static cJSON *iter_json(const esg_iter_t *it)
{
    cJSON *o = cJSON_CreateObject();
    for (size_t k = 0; o && k < NF(iter_fields); k++)
        if (!encode_field(o, &iter_fields[k], it)) {
            cJSON_Delete(o);
            o = NULL;
        }
    return o;
}

esg_status esg_result_to_json(cJSON *obj, const esg_solve_result_t *res, esg_error_t *err)
{
    static const esg_solve_result_t none = {0};
    if (!res)
        res = &none;
    for (size_t k = 0; k < NF(result_fields); k++) {
        cJSON *o = group_of(obj, result_fields[k].group);
        if (!o || !encode_field(o, &result_fields[k], res))
            return oom(err);
    }
    cJSON *sv = group_of(obj, "solver"), *tm = group_of(obj, "timing");
    const int lin = res->linear + 1;
    if (!cJSON_AddStringToObject(sv, "linear", linear_names[lin >= 0 && lin < 4 ? lin : 1]) ||
        !(res->forced_freeze > 0 ? add_num(sv, "control_frozen_at", res->forced_freeze)
                                 : cJSON_AddNullToObject(sv, "control_frozen_at") != NULL) ||
        !add_num(tm, "factorization", res->t_symbolic + res->t_numeric))
        return oom(err);
    if (res->seq_abandoned > 0) {
        cJSON *ab = cJSON_AddObjectToObject(sv, "abandoned");
        if (!ab || !cJSON_AddNumberToObject(ab, "level", res->abandoned_level) ||
            !add_num(ab, "residual", res->abandoned_residual) ||
            !cJSON_AddStringToObject(ab, "reason", res->abandoned_why))
            return oom(err);
    } else if (!cJSON_AddNullToObject(sv, "abandoned")) {
        return oom(err);
    }
    if (res->untangled > 0) {
        cJSON *un = cJSON_AddObjectToObject(sv, "untangle");
        for (size_t k = 0; un && k < NF(untangle_fields); k++)
            if (!encode_field(un, &untangle_fields[k], res))
                un = NULL;
        if (!un)
            return oom(err);
    } else if (!cJSON_AddNullToObject(sv, "untangle")) {
        return oom(err);
    }
    cJSON *hist = cJSON_AddArrayToObject(obj, "residual_history");
    cJSON *iters = cJSON_AddArrayToObject(obj, "history");
    if (!hist || !iters)
        return oom(err);
    for (size_t k = 0; k < res->nhist; k++)
        if (!esg_json_append(hist, num_or_null(res->hist[k].residual)) ||
            !esg_json_append(iters, iter_json(&res->hist[k])))
            return oom(err);
    return ESG_OK;
}

#define ESG_REPORT_MAX_HISTORY 1000000   /* iteration records a decoded result may hold */

esg_status esg_result_from_json(const cJSON *obj, const char *path, esg_solve_result_t *res,
                                esg_error_t *err)
{
    memset(res, 0, sizeof *res);
    char where[96];
    esg_status st = ESG_OK;
    if (!cJSON_IsObject(obj))
        return esg_error_set(err, ESG_EINVAL, "%s: must be an object", path);
    for (size_t k = 0; st == ESG_OK && k < NF(result_fields); k++) {
        const field_t *f = &result_fields[k];
        const cJSON *o = f->group ? cJSON_GetObjectItemCaseSensitive(obj, f->group) : obj;
        snprintf(where, sizeof where, "%s%s%s", path, f->group ? "." : "", f->group ? f->group : "");
        if (!cJSON_IsObject(o))
            return esg_error_set(err, ESG_EINVAL, "%s: must be an object", where);
        st = decode_field(o, where, f, res, err);
    }
    if (st != ESG_OK)
        return st;
    const cJSON *sv = cJSON_GetObjectItemCaseSensitive(obj, "solver");
    snprintf(where, sizeof where, "%s.solver", path);
    const cJSON *lin = cJSON_GetObjectItemCaseSensitive(sv, "linear");
    int li = -1;
    for (int k = 0; cJSON_IsString(lin) && k < 4; k++)
        if (strcmp(lin->valuestring, linear_names[k]) == 0)
            li = k;
    if (li < 0)
        return esg_error_set(err, ESG_EINVAL, "%s.linear: must be auto, direct, krylov or petsc",
                             where);
    res->linear = (esg_linear)(li - 1);
    const cJSON *fz = cJSON_GetObjectItemCaseSensitive(sv, "control_frozen_at");
    if (cJSON_IsNumber(fz) && isfinite(fz->valuedouble) && fz->valuedouble > 0)
        res->forced_freeze = fz->valuedouble;
    else if (!cJSON_IsNull(fz))
        return esg_error_set(err, ESG_EINVAL, "%s.control_frozen_at: must be null or > 0", where);
    const cJSON *ab = cJSON_GetObjectItemCaseSensitive(sv, "abandoned");
    if (cJSON_IsObject(ab)) {
        const cJSON *lv = cJSON_GetObjectItemCaseSensitive(ab, "level");
        const cJSON *rs = cJSON_GetObjectItemCaseSensitive(ab, "residual");
        const cJSON *why = cJSON_GetObjectItemCaseSensitive(ab, "reason");
        if (!cJSON_IsNumber(lv) || !(lv->valuedouble >= 1 && lv->valuedouble <= 64) ||
            lv->valuedouble != floor(lv->valuedouble) || !(cJSON_IsNumber(rs) || cJSON_IsNull(rs)) ||
            !cJSON_IsString(why))
            return esg_error_set(err, ESG_EINVAL,
                                 "%s.abandoned: must be null or {level (1..64), residual, reason}",
                                 where);
        res->abandoned_level = (int)lv->valuedouble;
        res->abandoned_residual = cJSON_IsNumber(rs) ? rs->valuedouble : NAN;
        snprintf(res->abandoned_why, sizeof res->abandoned_why, "%s", why->valuestring);
    } else if (!cJSON_IsNull(ab)) {
        return esg_error_set(err, ESG_EINVAL, "%s.abandoned: must be null or an object", where);
    }
    const cJSON *un = cJSON_GetObjectItemCaseSensitive(sv, "untangle");
    if (cJSON_IsObject(un)) {
        snprintf(where, sizeof where, "%s.solver.untangle", path);
        for (size_t k = 0; st == ESG_OK && k < NF(untangle_fields); k++)
            st = decode_field(un, where, &untangle_fields[k], res, err);
        if (st != ESG_OK)
            return st;
        if (res->untangled < 1)
            return esg_error_set(err, ESG_EINVAL, "%s.patches: must be >= 1", where);
    } else if (!cJSON_IsNull(un)) {
        return esg_error_set(err, ESG_EINVAL, "%s.untangle: must be null or an object", where);
    }
    const cJSON *h = cJSON_GetObjectItemCaseSensitive(obj, "history");
    const cJSON *rh = cJSON_GetObjectItemCaseSensitive(obj, "residual_history");
    if (!cJSON_IsArray(h) || !cJSON_IsArray(rh))
        return esg_error_set(err, ESG_EINVAL, "%s.history, %s.residual_history: must be arrays",
                             path, path);
    const int nh = cJSON_GetArraySize(h);
    if (nh > ESG_REPORT_MAX_HISTORY || cJSON_GetArraySize(rh) != nh)
        return esg_error_set(err, ESG_EINVAL,
                             "%s.history: at most %d records, as many as residual_history", path,
                             ESG_REPORT_MAX_HISTORY);
    if (nh > 0 && !(res->hist = calloc((size_t)nh, sizeof *res->hist)))
        return oom(err);
    int k = 0;
    for (const cJSON *x = h->child; x; x = x->next, k++) {
        snprintf(where, sizeof where, "%s.history[%d]", path, k);
        if (!cJSON_IsObject(x))
            st = esg_error_set(err, ESG_EINVAL, "%s: must be an object", where);
        for (size_t q = 0; st == ESG_OK && q < NF(iter_fields); q++)
            st = decode_field(x, where, &iter_fields[q], &res->hist[k], err);
        if (st != ESG_OK) {
            esg_solve_result_free(res);
            return st;
        }
        res->nhist++;
    }
    return ESG_OK;
}

/* ---- quality, blocks, shared edges, the report ----------------------- */

cJSON *esg_quality_json(const esg_patch_t *p)
{
    esg_quality_t qs, *q = &qs;
    esg_quality_compute(p, q);
    cJSON *o = cJSON_CreateObject();
    int ok = o && esg_json_add_item(o, "cells", cJSON_CreateNumber((double)q->cells)) &&
             esg_json_add_item(o, "folded", cJSON_CreateNumber((double)q->folded)) &&
             add_num(o, "area_min", q->area_min) && add_num(o, "area_max", q->area_max) &&
             add_num(o, "orth_max", q->orth_max) && add_num(o, "orth_rms", q->orth_rms) &&
             add_num(o, "skew_max", q->skew_max) && add_num(o, "aspect_max", q->aspect_max) &&
             add_num(o, "stretch_max", q->stretch_max);
    if (!ok) {
        cJSON_Delete(o);
        return NULL;
    }
    return o;
}

/* The ranges of the effective control functions: "control": {f_min,
   f_max, g_min, g_max, fg_min, fg_max} (fg = f + g, the thesis' shading). */
static int add_control(cJSON *b, const esg_patch_t *p)
{
    size_t n = (size_t)p->I * (size_t)p->J;
    double lo[3] = {p->f[0], p->g[0], p->f[0] + p->g[0]}, hi[3] = {lo[0], lo[1], lo[2]};
    for (size_t k = 1; k < n; k++) {
        const double v[3] = {p->f[k], p->g[k], p->f[k] + p->g[k]};
        for (int c = 0; c < 3; c++) {
            lo[c] = fmin(lo[c], v[c]);
            hi[c] = fmax(hi[c], v[c]);
        }
    }
    cJSON *o = cJSON_AddObjectToObject(b, "control");
    return o && add_num(o, "f_min", lo[0]) && add_num(o, "f_max", hi[0]) &&
           add_num(o, "g_min", lo[1]) && add_num(o, "g_max", hi[1]) &&
           add_num(o, "fg_min", lo[2]) && add_num(o, "fg_max", hi[2]);
}

static cJSON *block_json(const esg_patch_t *p)
{
    cJSON *b = cJSON_CreateObject();
    if (!b)
        return NULL;
    size_t n = (size_t)p->I * (size_t)p->J;
    int ok = cJSON_AddStringToObject(b, "name", p->name) &&
             cJSON_AddStringToObject(b, "surface", esg_surface_name(p->surf)) &&
             cJSON_AddNumberToObject(b, "I", p->I) && cJSON_AddNumberToObject(b, "J", p->J) &&
             add_arr(b, "xyz", p->xyz, 3 * n) && add_arr(b, "uv", p->uv, 2 * n) &&
             add_arr(b, "f", p->f, n) && add_arr(b, "g", p->g, n) &&
             esg_json_add_item(b, "quality", esg_quality_json(p)) && add_control(b, p);
    if (!ok) {
        cJSON_Delete(b);
        return NULL;
    }
    return b;
}

/* One shared edge of the report: both sides by name, orientation,
   weights, kind, what joins them, node count, the largest kink of the grid lines crossing
   it (degrees, esg_quality_kink) and the largest distance between nodes
   that should coincide. */
static cJSON *shared_json(esg_patch_t *const *patches, size_t np, const esg_shared_t *sh)
{
    if (sh->pa < 0 || (size_t)sh->pa >= np || sh->pb < 0 || (size_t)sh->pb >= np ||
        sh->sa < 0 || sh->sa > 3 || sh->sb < 0 || sh->sb > 3)
        return cJSON_CreateNull();
    const esg_patch_t *a = patches[sh->pa], *b = patches[sh->pb];
    const int n = esg_patch_side_nodes(a, sh->sa);
    double kink = NAN, gap = NAN;
    if (n == esg_patch_side_nodes(b, sh->sb)) {
        kink = esg_quality_kink(a, sh->sa, b, sh->sb, sh->reversed);
        gap = 0;
        for (int t = 0; t < n; t++) {
            const double *x = a->xyz + 3 * esg_patch_side_node(a, sh->sa, t, 0);
            const double *y =
                b->xyz + 3 * esg_patch_side_node(b, sh->sb, sh->reversed ? n - 1 - t : t, 0);
            gap = fmax(gap, sqrt((x[0] - y[0]) * (x[0] - y[0]) + (x[1] - y[1]) * (x[1] - y[1]) +
                                 (x[2] - y[2]) * (x[2] - y[2])));
        }
    }
    /* what joins the sides (METHOD §9) */
    const esg_edge_t *xa = &a->edge[sh->sa], *xb = &b->edge[sh->sb];
    const char *join = sh->pa == sh->pb   ? "periodic"
                       : a->surf == b->surf ? "interface"
                       : xa->kind == ESG_EDGE_INTERSECT && xa->other == b->surf &&
                               xb->kind == ESG_EDGE_INTERSECT && xb->other == a->surf
                           ? "intersection"
                           : "seam";
    cJSON *o = cJSON_CreateObject(), *ea = NULL, *eb = NULL;
    const double w[2] = {sh->wa, sh->wb};
    int ok = o && (ea = cJSON_AddObjectToObject(o, "a")) &&
             cJSON_AddStringToObject(ea, "patch", a->name) &&
             cJSON_AddStringToObject(ea, "edge", esg_edge_side_name(sh->sa)) &&
             (eb = cJSON_AddObjectToObject(o, "b")) &&
             cJSON_AddStringToObject(eb, "patch", b->name) &&
             cJSON_AddStringToObject(eb, "edge", esg_edge_side_name(sh->sb)) &&
             cJSON_AddBoolToObject(o, "reversed", sh->reversed != 0) &&
             add_arr(o, "weights", w, 2) &&
             cJSON_AddStringToObject(o, "kind",
                                     sh->kind == ESG_SHARE_FLOATING ? "floating" : "fixed") &&
             cJSON_AddStringToObject(o, "join", join) &&
             cJSON_AddNumberToObject(o, "nodes", n) && add_num(o, "kink_max", kink) &&
             add_num(o, "gap_max", gap);
    if (!ok) {
        cJSON_Delete(o);
        return NULL;
    }
    return o;
}

cJSON *esg_report_json(const char *case_name, esg_patch_t *const *patches, size_t np,
                       const esg_shared_t *shared, size_t nshared,
                       const esg_solve_result_t *res)
{
    cJSON *r = cJSON_CreateObject();
    if (!r)
        return NULL;
    cJSON *blocks = NULL, *sharr = NULL;
    int ok = cJSON_AddStringToObject(r, "name", case_name ? case_name : "") &&
             esg_result_to_json(r, res, NULL) == ESG_OK &&
             (blocks = cJSON_AddArrayToObject(r, "blocks")) &&
             (sharr = cJSON_AddArrayToObject(r, "shared_edges"));
    for (size_t k = 0; ok && k < np; k++)
        ok = esg_json_append(blocks, block_json(patches[k]));
    for (size_t k = 0; ok && shared && k < nshared; k++)
        ok = esg_json_append(sharr, shared_json(patches, np, &shared[k]));
    if (!ok) {
        cJSON_Delete(r);
        return NULL;
    }
    return r;
}
