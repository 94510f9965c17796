/* esg_lattice.c: the C1 bicubic Hermite surface on a non-uniform (u,v)
   lattice, its row-by-row builder and its evaluator. */
#include "esg_lattice.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* Offsets inside one 12-double lattice node. */
enum { LAT_R = 0, LAT_RU = 3, LAT_RV = 6, LAT_RUV = 9 };

struct esg_lattice {
    size_t nu, nv;        /* nodes along u and v                            */
    double *u, *v;        /* abscissae, strictly increasing (owned)         */
    double *data;         /* nu*nv*12: node (i,j) at 12*(j*nu + i) (owned)  */
    unsigned char *have;  /* nv flags: row j received (owned)               */
    size_t nhave;         /* distinct rows received                         */
};

/* The committed surface's evaluator context: a private copy of the data. */
typedef struct {
    size_t nu, nv;        /* nodes along u and v                            */
    double *u, *v;        /* abscissae (owned)                              */
    double *data;         /* as in esg_lattice (owned)                      */
} lattice_ctx_t;

static esg_status check_axis(const char *axis, size_t n, const double *x, esg_error_t *err)
{
    if (n < 2)
        return esg_error_set(err, ESG_EINVAL, "lattice: n%s = %zu, need at least 2", axis, n);
    if (!x)
        return esg_error_set(err, ESG_EINVAL, "lattice: no %s abscissae", axis);
    for (size_t k = 0; k < n; k++) {
        if (!isfinite(x[k]))
            return esg_error_set(err, ESG_EINVAL, "lattice: %s[%zu] is not finite", axis, k);
        if (k > 0 && !(x[k] > x[k - 1]))
            return esg_error_set(err, ESG_EINVAL,
                                 "lattice: %s abscissae not strictly increasing at %s[%zu] = "
                                 "%.17g <= %s[%zu] = %.17g",
                                 axis, axis, k, x[k], axis, k - 1, x[k - 1]);
    }
    return ESG_OK;
}

static double *dup_doubles(const double *x, size_t n)
{
    double *y = malloc(n * sizeof *y);
    if (y)
        memcpy(y, x, n * sizeof *y);
    return y;
}

esg_lattice_t *esg_lattice_new(size_t nu, size_t nv, const double *u, const double *v,
                               esg_error_t *err)
{
    if (check_axis("u", nu, u, err) != ESG_OK || check_axis("v", nv, v, err) != ESG_OK)
        return NULL;
    if (nu > SIZE_MAX / ESG_LATTICE_STRIDE / sizeof(double) / nv) {
        esg_error_set(err, ESG_ELIMIT, "lattice: %zu x %zu nodes is too large", nu, nv);
        return NULL;
    }
    esg_lattice_t *self = calloc(1, sizeof *self);
    if (!self)
        goto oom;
    self->nu = nu;
    self->nv = nv;
    self->u = dup_doubles(u, nu);
    self->v = dup_doubles(v, nv);
    self->data = calloc(nu * nv * ESG_LATTICE_STRIDE, sizeof *self->data);
    self->have = calloc(nv, 1);
    if (!self->u || !self->v || !self->data || !self->have)
        goto oom;
    return self;
oom:
    esg_lattice_destroy(&self);
    esg_error_set(err, ESG_ENOMEM, "lattice: out of memory for %zu x %zu nodes", nu, nv);
    return NULL;
}

void esg_lattice_destroy(esg_lattice_t **self_p)
{
    if (!self_p || !*self_p)
        return;
    esg_lattice_t *self = *self_p;
    free(self->u);
    free(self->v);
    free(self->data);
    free(self->have);
    free(self);
    *self_p = NULL;
}

esg_status esg_lattice_put_rows(esg_lattice_t *self, size_t j0, size_t nrows,
                                const double *data, esg_error_t *err)
{
    if (!self)
        return esg_error_set(err, ESG_EINVAL, "lattice: no lattice");
    if (j0 >= self->nv || nrows > self->nv - j0)
        return esg_error_set(err, ESG_EINVAL,
                             "lattice: rows %zu..%zu are outside 0..%zu", j0,
                             j0 + nrows - 1, self->nv - 1);
    if (nrows == 0)
        return ESG_OK;
    if (!data)
        return esg_error_set(err, ESG_EINVAL, "lattice: no data for rows %zu..%zu", j0,
                             j0 + nrows - 1);
    /* Check everything before storing anything: a bad chunk changes nothing. */
    size_t per_row = self->nu * ESG_LATTICE_STRIDE;
    for (size_t k = 0; k < nrows * per_row; k++)
        if (!isfinite(data[k])) {
            size_t j = j0 + k / per_row, i = (k % per_row) / ESG_LATTICE_STRIDE;
            return esg_error_set(err, ESG_EINVAL,
                                 "lattice: row %zu, node %zu, value %zu is not finite", j, i,
                                 k % ESG_LATTICE_STRIDE);
        }
    memcpy(self->data + j0 * per_row, data, nrows * per_row * sizeof *data);
    for (size_t j = j0; j < j0 + nrows; j++)
        if (!self->have[j]) {
            self->have[j] = 1;
            self->nhave++;
        }
    return ESG_OK;
}

size_t esg_lattice_rows_received(const esg_lattice_t *self)
{
    return self ? self->nhave : 0;
}

/* Cell index c with x[c] <= t < x[c+1], c in [0, n-2]; t at or beyond the
   ends goes to the end cells. `hint` is tried first (batches are usually
   ordered), then bisection. */
static size_t find_cell(const double *x, size_t n, double t, size_t hint)
{
    if (hint + 1 < n && x[hint] <= t && (t < x[hint + 1] || (hint + 2 == n)))
        return hint;
    size_t lo = 0, hi = n - 1;   /* invariant: answer in [lo, hi-1] */
    while (hi - lo > 1) {
        size_t mid = lo + (hi - lo) / 2;
        if (t < x[mid])
            hi = mid;
        else
            lo = mid;
    }
    return lo;
}

/* Cubic Hermite basis on [x0, x0+h] in s = (x-x0)/h, scaled so that it takes
   the derivative data in the original variable: b[a][d] is the d-th
   x-derivative of basis a = value at 0, slope at 0, value at 1, slope at 1. */
static void hermite(double s, double h, double b[4][3])
{
    double s2 = s * s, s3 = s2 * s, ih = 1 / h;
    b[0][0] = 2 * s3 - 3 * s2 + 1;
    b[0][1] = (6 * s2 - 6 * s) * ih;
    b[0][2] = (12 * s - 6) * ih * ih;
    b[1][0] = (s3 - 2 * s2 + s) * h;
    b[1][1] = 3 * s2 - 4 * s + 1;
    b[1][2] = (6 * s - 4) * ih;
    b[2][0] = -2 * s3 + 3 * s2;
    b[2][1] = (-6 * s2 + 6 * s) * ih;
    b[2][2] = (-12 * s + 6) * ih * ih;
    b[3][0] = (s3 - s2) * h;
    b[3][1] = 3 * s2 - 2 * s;
    b[3][2] = (6 * s - 2) * ih;
}

/* r(u,v) = sum_{a,b} Bu_a(u) Bv_b(v) G_ab, G the corner data of the cell
   (r, ru, rv, ruv at its four nodes); out = r and its u,v-derivatives. */
static esg_status lattice_eval(void *vctx, size_t n, const double *uv, double *out,
                               esg_error_t *err)
{
    (void)err;
    const lattice_ctx_t *L = vctx;
    size_t ci = 0, cj = 0;
    /* which node of the cell and which datum each basis index picks */
    static const int node_off[4] = {0, 0, 1, 1};
    static const int is_slope[4] = {0, 1, 0, 1};
    for (size_t k = 0; k < n; k++) {
        double u = uv[2 * k], v = uv[2 * k + 1];
        ci = find_cell(L->u, L->nu, u, ci);
        cj = find_cell(L->v, L->nv, v, cj);
        double hu = L->u[ci + 1] - L->u[ci], hv = L->v[cj + 1] - L->v[cj];
        double bu[4][3], bv[4][3];
        hermite((u - L->u[ci]) / hu, hu, bu);
        hermite((v - L->v[cj]) / hv, hv, bv);

        /* c[a][e][x] = sum_b d^e/dv^e Bv_b * G_ab[x] */
        double c[4][3][3];
        for (int a = 0; a < 4; a++) {
            for (int e = 0; e < 3; e++)
                c[a][e][0] = c[a][e][1] = c[a][e][2] = 0;
            size_t i = ci + (size_t)node_off[a];
            for (int b = 0; b < 4; b++) {
                size_t j = cj + (size_t)node_off[b];
                const double *nd = L->data + ESG_LATTICE_STRIDE * (j * L->nu + i);
                const double *g = nd + (is_slope[a] ? (is_slope[b] ? LAT_RUV : LAT_RU)
                                                    : (is_slope[b] ? LAT_RV : LAT_R));
                for (int e = 0; e < 3; e++)
                    for (int x = 0; x < 3; x++)
                        c[a][e][x] += bv[b][e] * g[x];
            }
        }
        /* (u-order, v-order) of each output vector, in ESG_R.. ESG_RVV order */
        static const int ord[6][2] = {{0, 0}, {1, 0}, {0, 1}, {2, 0}, {1, 1}, {0, 2}};
        double *o = out + ESG_EVAL_STRIDE * k;
        for (int m = 0; m < 6; m++) {
            int du = ord[m][0], dv = ord[m][1];
            for (int x = 0; x < 3; x++) {
                double acc = 0;
                for (int a = 0; a < 4; a++)
                    acc += bu[a][du] * c[a][dv][x];
                o[3 * m + x] = acc;
            }
        }
    }
    return ESG_OK;
}

static void lattice_free(void *vctx)
{
    lattice_ctx_t *L = vctx;
    if (!L)
        return;
    free(L->u);
    free(L->v);
    free(L->data);
    free(L);
}

static const esg_surface_ops_t lattice_ops = {lattice_eval, lattice_free};

esg_status esg_lattice_commit(const esg_lattice_t *self, const char *name,
                              esg_surface_t **out, esg_error_t *err)
{
    if (!out)
        return esg_error_set(err, ESG_EINVAL, "lattice: no output pointer");
    *out = NULL;
    if (!self)
        return esg_error_set(err, ESG_EINVAL, "lattice: no lattice");
    if (!name)
        return esg_error_set(err, ESG_EINVAL, "lattice: no surface name");
    for (size_t j = 0; j < self->nv; j++)
        if (!self->have[j])
            return esg_error_set(err, ESG_EINVAL,
                                 "lattice '%s': row %zu missing (%zu of %zu rows received)",
                                 name, j, self->nhave, self->nv);
    lattice_ctx_t *L = calloc(1, sizeof *L);
    if (!L)
        return esg_error_set(err, ESG_ENOMEM, "lattice '%s': out of memory", name);
    L->nu = self->nu;
    L->nv = self->nv;
    L->u = dup_doubles(self->u, self->nu);
    L->v = dup_doubles(self->v, self->nv);
    L->data = dup_doubles(self->data, self->nu * self->nv * ESG_LATTICE_STRIDE);
    if (!L->u || !L->v || !L->data) {
        lattice_free(L);
        return esg_error_set(err, ESG_ENOMEM, "lattice '%s': out of memory", name);
    }
    double dom[4] = {self->u[0], self->u[self->nu - 1], self->v[0], self->v[self->nv - 1]};
    *out = esg_surface_new(name, &lattice_ops, L, dom, err);
    return *out ? ESG_OK : (err ? err->status : ESG_ENOMEM);
}
