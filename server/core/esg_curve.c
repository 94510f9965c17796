/* esg_curve.c: the curve evaluator wrapper (domain and output checks), the
   builtin curves and quintic Hermite lattice curves. */
#include "esg_curve.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

struct esg_curve {
    char *name;                  /* owned copy                         */
    const esg_curve_ops_t *ops;  /* borrowed, static                   */
    void *ctx;                   /* owned through ops->destroy         */
    double dom[2];               /* tmin, tmax                         */
    size_t calls, points;        /* evaluation counters                */
};

esg_curve_t *esg_curve_new(const char *name, const esg_curve_ops_t *ops, void *ctx,
                           const double dom[2], esg_error_t *err)
{
    esg_curve_t *self = NULL;
    if (!name || !ops || !ops->eval || !dom) {
        esg_error_set(err, ESG_EINVAL, "curve: missing name, evaluator or domain");
        goto fail;
    }
    if (!isfinite(dom[0]) || !isfinite(dom[1]) || !(dom[0] < dom[1])) {
        esg_error_set(err, ESG_EINVAL, "curve '%s': the domain [%g, %g] is empty or not finite",
                      name, dom[0], dom[1]);
        goto fail;
    }
    self = calloc(1, sizeof *self);
    if (!self || !(self->name = strdup(name))) {
        esg_error_set(err, ESG_ENOMEM, "curve '%s': out of memory", name);
        free(self);
        self = NULL;
        goto fail;
    }
    self->ops = ops;
    self->ctx = ctx;
    self->dom[0] = dom[0];
    self->dom[1] = dom[1];
    return self;
fail:
    if (ops && ops->destroy && ctx)
        ops->destroy(ctx);
    return NULL;
}

void esg_curve_destroy(esg_curve_t **self_p)
{
    if (!self_p || !*self_p)
        return;
    esg_curve_t *self = *self_p;
    if (self->ops->destroy && self->ctx)
        self->ops->destroy(self->ctx);
    free(self->name);
    free(self);
    *self_p = NULL;
}

esg_status esg_curve_eval(const esg_curve_t *self, size_t n, const double *t, double *out,
                          esg_error_t *err)
{
    const double slack = 1e-12 * (fabs(self->dom[0]) + fabs(self->dom[1]) + 1.0);
    for (size_t k = 0; k < n; k++)
        if (!isfinite(t[k]) || t[k] < self->dom[0] - slack || t[k] > self->dom[1] + slack)
            return esg_error_set(err, ESG_EDOMAIN,
                                 "curve '%s': point %zu (t=%.17g) is outside the domain "
                                 "[%g, %g]",
                                 self->name, k, t[k], self->dom[0], self->dom[1]);
    esg_curve_t *mut = (esg_curve_t *)self;   /* counters only */
    mut->calls++;
    mut->points += n;
    esg_status st = self->ops->eval(self->ctx, n, t, out, err);
    if (st != ESG_OK)
        return st;
    for (size_t k = 0; k < n * ESG_CURVE_STRIDE; k++)
        if (!isfinite(out[k]))
            return esg_error_set(err, ESG_EEVAL,
                                 "curve '%s': evaluation gave a non-finite value at point %zu "
                                 "(t=%.17g)",
                                 self->name, k / ESG_CURVE_STRIDE, t[k / ESG_CURVE_STRIDE]);
    return ESG_OK;
}

void esg_curve_domain(const esg_curve_t *self, double dom[2])
{
    dom[0] = self->dom[0];
    dom[1] = self->dom[1];
}

const char *esg_curve_name(const esg_curve_t *self) { return self->name; }

void *esg_curve_ctx(const esg_curve_t *self) { return self->ctx; }

void esg_curve_counts(const esg_curve_t *self, size_t *calls, size_t *points)
{
    if (calls)
        *calls = self->calls;
    if (points)
        *points = self->points;
}

/* ---- builtin curves ---------------------------------------------------- */

enum { B_LINE, B_ARC, B_CUBIC };

typedef struct {
    int kind;
    double p[18];       /* the formula's parameters, in the key order below */
    double distort;     /* tau = (1-d) t + d t^3                           */
    int reverse;        /* tau -> 1 - tau                                   */
} builtin_t;

static const char *const bnames[] = {"line", "arc", "cubic", NULL};
static const char *const bkeys[3][18] = {
    {"x0", "y0", "z0", "x1", "y1", "z1"},
    {"ox", "oy", "oz", "R", "a0", "a1", "e1x", "e1y", "e1z", "e2x", "e2y", "e2z"},
    {"x0", "y0", "z0", "ax", "ay", "az", "bx", "by", "bz", "cx", "cy", "cz"},
};
static const int bnkeys[3] = {6, 12, 12};
static const double bdefault[3][18] = {
    {0, 0, 0, 1, 0, 0},
    {0, 0, 0, 1, 0, 1.5707963267948966, 1, 0, 0, 0, 1, 0},
    {0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0},
};

const char *const *esg_curve_builtin_names(void) { return bnames; }

/* g(tau), g', g'' of the undistorted formula. */
static void builtin_formula(const builtin_t *b, double s, double o[9])
{
    const double *p = b->p;
    switch (b->kind) {
    case B_LINE:
        for (int x = 0; x < 3; x++) {
            o[x] = p[x] + s * (p[3 + x] - p[x]);
            o[3 + x] = p[3 + x] - p[x];
            o[6 + x] = 0;
        }
        break;
    case B_ARC: {
        const double R = p[3], da = p[5] - p[4], a = p[4] + s * da;
        const double ca = cos(a), sa = sin(a);
        for (int x = 0; x < 3; x++) {
            const double e1 = p[6 + x], e2 = p[9 + x];
            o[x] = p[x] + R * (ca * e1 + sa * e2);
            o[3 + x] = R * da * (-sa * e1 + ca * e2);
            o[6 + x] = -R * da * da * (ca * e1 + sa * e2);
        }
        break;
    }
    default:
        for (int x = 0; x < 3; x++) {
            const double a = p[3 + x], bb = p[6 + x], c = p[9 + x];
            o[x] = p[x] + s * (a + s * (bb + s * c));
            o[3 + x] = a + s * (2 * bb + 3 * s * c);
            o[6 + x] = 2 * bb + 6 * s * c;
        }
        break;
    }
}

/* c(t) = g(tau(t)): c' = g' tau', c'' = g'' tau'^2 + g' tau''. */
static esg_status builtin_eval(void *ctx, size_t n, const double *t, double *out,
                               esg_error_t *err)
{
    const builtin_t *b = ctx;
    const double d = b->distort;
    for (size_t k = 0; k < n; k++) {
        const double x = t[k];
        double tau = (1 - d) * x + d * x * x * x, t1 = (1 - d) + 3 * d * x * x, t2 = 6 * d * x;
        if (b->reverse) {
            tau = 1 - tau;
            t1 = -t1;
            t2 = -t2;
        }
        double g[9], *o = out + ESG_CURVE_STRIDE * k;
        builtin_formula(b, tau, g);
        for (int c = 0; c < 3; c++) {
            o[c] = g[c];
            o[3 + c] = g[3 + c] * t1;
            o[6 + c] = g[6 + c] * t1 * t1 + g[3 + c] * t2;
        }
    }
    return ESG_OK;
}

static const esg_curve_ops_t builtin_ops = {builtin_eval, free};

esg_status esg_curve_builtin_new(const char *builtin, const char *name,
                                 const esg_param_t *params, size_t nparams, esg_curve_t **out,
                                 esg_error_t *err)
{
    *out = NULL;
    int kind = -1;
    for (int k = 0; bnames[k]; k++)
        if (builtin && strcmp(builtin, bnames[k]) == 0)
            kind = k;
    if (kind < 0)
        return esg_error_set(err, ESG_EINVAL,
                             "builtin: unknown builtin curve '%s' (known: line, arc, cubic)",
                             builtin ? builtin : "");
    builtin_t *b = calloc(1, sizeof *b);
    if (!b)
        return esg_error_set(err, ESG_ENOMEM, "curve: out of memory");
    b->kind = kind;
    memcpy(b->p, bdefault[kind], sizeof b->p);
    for (size_t q = 0; q < nparams; q++) {
        const char *key = params[q].key;
        const double v = params[q].value;
        int found = 0;
        if (!isfinite(v)) {
            free(b);
            return esg_error_set(err, ESG_EINVAL, "params.%s: must be finite", key);
        }
        for (int k = 0; k < bnkeys[kind]; k++)
            if (strcmp(key, bkeys[kind][k]) == 0) {
                b->p[k] = v;
                found = 1;
            }
        if (strcmp(key, "distort") == 0) {
            if (!(v >= 0 && v < 1)) {
                free(b);
                return esg_error_set(err, ESG_EINVAL,
                                     "params.distort: must be in [0, 1) (a monotonic "
                                     "parameter), got %g",
                                     v);
            }
            b->distort = v;
            found = 1;
        } else if (strcmp(key, "reverse") == 0) {
            if (v != 0 && v != 1) {
                free(b);
                return esg_error_set(err, ESG_EINVAL, "params.reverse: must be 0 or 1, got %g",
                                     v);
            }
            b->reverse = v == 1;
            found = 1;
        }
        if (!found) {
            free(b);
            return esg_error_set(err, ESG_EINVAL,
                                 "params.%s: not a parameter of the builtin curve '%s'", key,
                                 builtin);
        }
    }
    if (kind == B_ARC && (!(b->p[3] > 0) || b->p[4] == b->p[5])) {
        const double R = b->p[3], a0 = b->p[4], a1 = b->p[5];
        free(b);
        return esg_error_set(err, ESG_EINVAL,
                             "params: an arc needs R > 0 and a0 != a1, got R = %g, a0 = %g, "
                             "a1 = %g",
                             R, a0, a1);
    }
    const double dom[2] = {0, 1};
    *out = esg_curve_new(name ? name : builtin, &builtin_ops, b, dom, err);
    return *out ? ESG_OK : (err ? err->status : ESG_ENOMEM);
}

/* ---- quintic Hermite lattices ------------------------------------------ */

typedef struct {
    size_t n;       /* nodes                      */
    double *t;      /* [n] abscissae              */
    double *d;      /* [9n] c, c', c'' per node   */
} lattice_t;

static void lattice_free(void *ctx)
{
    lattice_t *L = ctx;
    free(L->t);
    free(L->d);
    free(L);
}

/* c on [t_i, t_i+1] with x = (t - t_i)/h: the six quintic Hermite basis
   functions of value, h * slope and h^2 * curvature at both ends. */
static esg_status lattice_eval(void *ctx, size_t n, const double *t, double *out,
                               esg_error_t *err)
{
    const lattice_t *L = ctx;
    for (size_t k = 0; k < n; k++) {
        size_t lo = 0, hi = L->n - 1;
        while (hi - lo > 1) {
            size_t mid = (lo + hi) / 2;
            if (L->t[mid] <= t[k])
                lo = mid;
            else
                hi = mid;
        }
        const double h = L->t[lo + 1] - L->t[lo];
        const double x = fmin(fmax((t[k] - L->t[lo]) / h, 0), 1);
        const double x2 = x * x, x3 = x2 * x, x4 = x3 * x, x5 = x4 * x;
        /* basis [value/d1/d2 of x][function] */
        const double H[3][6] = {
            {1 - 10 * x3 + 15 * x4 - 6 * x5, x - 6 * x3 + 8 * x4 - 3 * x5,
             0.5 * (x2 - 3 * x3 + 3 * x4 - x5), 10 * x3 - 15 * x4 + 6 * x5,
             -4 * x3 + 7 * x4 - 3 * x5, 0.5 * (x3 - 2 * x4 + x5)},
            {-30 * x2 + 60 * x3 - 30 * x4, 1 - 18 * x2 + 32 * x3 - 15 * x4,
             0.5 * (2 * x - 9 * x2 + 12 * x3 - 5 * x4), 30 * x2 - 60 * x3 + 30 * x4,
             -12 * x2 + 28 * x3 - 15 * x4, 0.5 * (3 * x2 - 8 * x3 + 5 * x4)},
            {-60 * x + 180 * x2 - 120 * x3, -36 * x + 96 * x2 - 60 * x3,
             0.5 * (2 - 18 * x + 36 * x2 - 20 * x3), 60 * x - 180 * x2 + 120 * x3,
             -24 * x + 84 * x2 - 60 * x3, 0.5 * (6 * x - 24 * x2 + 20 * x3)},
        };
        const double *a = L->d + 9 * lo, *b = L->d + 9 * (lo + 1);
        const double sc[3] = {1, 1 / h, 1 / (h * h)};
        double *o = out + ESG_CURVE_STRIDE * k;
        for (int q = 0; q < 3; q++)
            for (int c = 0; c < 3; c++)
                o[3 * q + c] = sc[q] * (H[q][0] * a[c] + h * H[q][1] * a[3 + c] +
                                        h * h * H[q][2] * a[6 + c] + H[q][3] * b[c] +
                                        h * H[q][4] * b[3 + c] + h * h * H[q][5] * b[6 + c]);
    }
    (void)err;
    return ESG_OK;
}

static const esg_curve_ops_t lattice_ops = {lattice_eval, lattice_free};

esg_status esg_curve_lattice_new(const char *name, size_t n, const double *t,
                                 const double *data, esg_curve_t **out, esg_error_t *err)
{
    *out = NULL;
    if (n < 2)
        return esg_error_set(err, ESG_EINVAL, "t: a lattice curve needs at least 2 nodes, got %zu",
                             n);
    for (size_t k = 0; k < n; k++) {
        if (!isfinite(t[k]) || (k > 0 && !(t[k] > t[k - 1])))
            return esg_error_set(err, ESG_EINVAL,
                                 "t[%zu]: must be finite and strictly increasing, got %.17g", k,
                                 t[k]);
        for (int c = 0; c < 9; c++)
            if (!isfinite(data[9 * k + (size_t)c]))
                return esg_error_set(err, ESG_EINVAL, "points[%zu][%d]: must be finite", k, c);
    }
    lattice_t *L = calloc(1, sizeof *L);
    if (!L || !(L->t = malloc(n * sizeof *L->t)) || !(L->d = malloc(9 * n * sizeof *L->d))) {
        if (L)
            lattice_free(L);
        return esg_error_set(err, ESG_ENOMEM, "curve: out of memory");
    }
    L->n = n;
    memcpy(L->t, t, n * sizeof *t);
    memcpy(L->d, data, 9 * n * sizeof *data);
    const double dom[2] = {t[0], t[n - 1]};
    *out = esg_curve_new(name, &lattice_ops, L, dom, err);
    return *out ? ESG_OK : (err ? err->status : ESG_ENOMEM);
}
