/* esg_lattice.c: the C2 biquintic Hermite surface on a non-uniform (u,v)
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

/* The committed surface's evaluator context: a biquintic Hermite surface
   (C2). Each node holds the nine mixed derivatives d^(a+b) r / du^a dv^b,
   a, b in 0..2: r, ru, rv, ruv as streamed, the other five reconstructed
   from the streamed data of neighbouring nodes (lattice_extend). */
#define LAT_EXT 27              /* doubles per extended node (9 vectors)   */
#define EXT(a, b) (3 * (3 * (a) + (b)))   /* offset of d^(a+b)/du^a dv^b */
typedef struct {
    size_t nu, nv;        /* nodes along u and v                            */
    double *u, *v;        /* abscissae (owned)                              */
    double *data;         /* nu*nv*27: node (i,j) at 27*(j*nu + i) (owned)  */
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
    if (nu > SIZE_MAX / LAT_EXT / sizeof(double) / nv) {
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

/* Quintic Hermite basis on [x0, x0+h] in s = (x-x0)/h, scaled so that it
   takes the data in the original variable: b[a][d] is the d-th x-derivative
   of basis a = value, slope, second derivative at 0, then the same at 1. */
static void hermite5(double s, double h, double b[6][3])
{
    const double s2 = s * s, s3 = s2 * s, s4 = s3 * s, s5 = s4 * s;
    const double ih = 1 / h, ih2 = ih * ih, h2 = h * h;
    b[0][0] = 1 - 10 * s3 + 15 * s4 - 6 * s5;
    b[0][1] = (-30 * s2 + 60 * s3 - 30 * s4) * ih;
    b[0][2] = (-60 * s + 180 * s2 - 120 * s3) * ih2;
    b[1][0] = (s - 6 * s3 + 8 * s4 - 3 * s5) * h;
    b[1][1] = 1 - 18 * s2 + 32 * s3 - 15 * s4;
    b[1][2] = (-36 * s + 96 * s2 - 60 * s3) * ih;
    b[2][0] = 0.5 * (s2 - 3 * s3 + 3 * s4 - s5) * h2;
    b[2][1] = 0.5 * (2 * s - 9 * s2 + 12 * s3 - 5 * s4) * h;
    b[2][2] = 0.5 * (2 - 18 * s + 36 * s2 - 20 * s3);
    b[3][0] = 10 * s3 - 15 * s4 + 6 * s5;
    b[3][1] = (30 * s2 - 60 * s3 + 30 * s4) * ih;
    b[3][2] = (60 * s - 180 * s2 + 120 * s3) * ih2;
    b[4][0] = (-4 * s3 + 7 * s4 - 3 * s5) * h;
    b[4][1] = -12 * s2 + 28 * s3 - 15 * s4;
    b[4][2] = (-24 * s + 84 * s2 - 60 * s3) * ih;
    b[5][0] = 0.5 * (s3 - 2 * s4 + s5) * h2;
    b[5][1] = 0.5 * (3 * s2 - 8 * s3 + 5 * s4) * h;
    b[5][2] = 0.5 * (6 * s - 24 * s2 + 20 * s3);
}

/* r(u,v) = sum_{a,b} Bu_a(u) Bv_b(v) G_ab, G the corner data of the cell
   (the nine mixed derivatives at its four nodes); out = r and its u,v-
   derivatives up to the second. */
static esg_status lattice_eval(void *vctx, size_t n, const double *uv, double *out,
                               esg_error_t *err)
{
    (void)err;
    const lattice_ctx_t *L = vctx;
    size_t ci = 0, cj = 0;
    /* which node of the cell and which derivative order each basis index picks */
    static const int node_off[6] = {0, 0, 0, 1, 1, 1};
    static const int order[6] = {0, 1, 2, 0, 1, 2};
    for (size_t k = 0; k < n; k++) {
        double u = uv[2 * k], v = uv[2 * k + 1];
        ci = find_cell(L->u, L->nu, u, ci);
        cj = find_cell(L->v, L->nv, v, cj);
        double hu = L->u[ci + 1] - L->u[ci], hv = L->v[cj + 1] - L->v[cj];
        double bu[6][3], bv[6][3];
        hermite5((u - L->u[ci]) / hu, hu, bu);
        hermite5((v - L->v[cj]) / hv, hv, bv);

        /* c[a][e][x] = sum_b d^e/dv^e Bv_b * G_ab[x] */
        double c[6][3][3];
        for (int a = 0; a < 6; a++) {
            for (int e = 0; e < 3; e++)
                c[a][e][0] = c[a][e][1] = c[a][e][2] = 0;
            size_t i = ci + (size_t)node_off[a];
            for (int b = 0; b < 6; b++) {
                size_t j = cj + (size_t)node_off[b];
                const double *g = L->data + LAT_EXT * (j * L->nu + i) + EXT(order[a], order[b]);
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
                for (int a = 0; a < 6; a++)
                    acc += bu[a][du] * c[a][dv][x];
                o[3 * m + x] = acc;
            }
        }
    }
    return ESG_OK;
}

/* Weights of the second derivative at x[t] from values and slopes at three
   consecutive abscissae x[c-1], x[c], x[c+1] (c = t where it can be, one in
   from the ends): p''(x_t) ~ sum_k w[k] p(x_k) + s[k] p'(x_k), exact for
   quintics, so O(h^4). With two abscissae only (n = 2) the cubic Hermite's
   (O(h^2)). Solved as a 6x6 confluent Vandermonde system in offsets scaled
   by the stencil's width. */
static void d2_weights(const double *x, size_t n, size_t t, size_t first[1], double w[3],
                       double s[3])
{
    const int m = n >= 3 ? 3 : 2;
    size_t c0 = 0;
    if (m == 3)
        c0 = t == 0 ? 0 : t + 1 >= n ? n - 3 : t - 1;
    *first = c0;
    const double H = x[c0 + (size_t)m - 1] - x[c0];
    double tau[3];
    for (int k = 0; k < m; k++)
        tau[k] = (x[c0 + (size_t)k] - x[t]) / H;
    const int N = 2 * m;
    double A[6][7];
    /* row q: sum_k w_k tau_k^q + s_k q tau_k^(q-1) = d^2/dtau^2 tau^q at 0 */
    for (int q = 0; q < N; q++) {
        for (int k = 0; k < m; k++) {
            A[q][k] = pow(tau[k], q);
            A[q][m + k] = q > 0 ? q * pow(tau[k], q - 1) : 0.0;
        }
        A[q][N] = q == 2 ? 2.0 : 0.0;
    }
    for (int col = 0; col < N; col++) {   /* Gaussian elimination, partial pivoting */
        int piv = col;
        for (int r = col + 1; r < N; r++)
            if (fabs(A[r][col]) > fabs(A[piv][col]))
                piv = r;
        for (int c = 0; c <= N; c++) {
            double tmp = A[col][c];
            A[col][c] = A[piv][c];
            A[piv][c] = tmp;
        }
        for (int r = col + 1; r < N; r++) {
            const double f = A[r][col] / A[col][col];
            for (int c = col; c <= N; c++)
                A[r][c] -= f * A[col][c];
        }
    }
    double z[6];
    for (int r = N - 1; r >= 0; r--) {
        double v = A[r][N];
        for (int c = r + 1; c < N; c++)
            v -= A[r][c] * z[c];
        z[r] = v / A[r][r];
    }
    for (int k = 0; k < 3; k++)
        w[k] = s[k] = 0;
    for (int k = 0; k < m; k++) {
        w[k] = z[k] / (H * H);
        s[k] = z[m + k] / H;
    }
}

/* Reconstruct the second derivative `dst` of every node along one axis
   (axis 0: u, the node index i; 1: v, j) from the value slot `val` and the
   slope slot `slope` of the neighbouring nodes (d2_weights), so that the
   mixed data are consistent along both axes. */
static void extend_axis(lattice_ctx_t *L, int axis, int val, int slope, int dst)
{
    const size_t n = axis ? L->nv : L->nu, other = axis ? L->nu : L->nv;
    const double *x = axis ? L->v : L->u;
    const size_t step = axis ? L->nu : 1, ostep = axis ? 1 : L->nu;
    for (size_t t = 0; t < n; t++) {
        size_t c0;
        double w[3], s[3];
        d2_weights(x, n, t, &c0, w, s);
        for (size_t o = 0; o < other; o++) {
            double *d = L->data + LAT_EXT * (t * step + o * ostep) + dst;
            d[0] = d[1] = d[2] = 0;
            for (int k = 0; k < 3; k++) {
                if (c0 + (size_t)k >= n)
                    break;
                const double *e = L->data + LAT_EXT * ((c0 + (size_t)k) * step + o * ostep);
                for (int q = 0; q < 3; q++)
                    d[q] += w[k] * e[val + q] + s[k] * e[slope + q];
            }
        }
    }
}

/* The five derivatives the engine does not stream: ruu and ruuv along u,
   rvv and ruvv along v, each O(h^4); ruuvv as the mean of its two
   reconstructions (O(h^2), which enters ruu, ruv and rvv only times h^2).
   0 when out of memory. */
static int lattice_extend(lattice_ctx_t *L)
{
    extend_axis(L, 0, EXT(0, 0), EXT(1, 0), EXT(2, 0));   /* ruu   */
    extend_axis(L, 0, EXT(0, 1), EXT(1, 1), EXT(2, 1));   /* ruuv  */
    extend_axis(L, 1, EXT(0, 0), EXT(0, 1), EXT(0, 2));   /* rvv   */
    extend_axis(L, 1, EXT(1, 0), EXT(1, 1), EXT(1, 2));   /* ruvv  */
    const size_t nn = L->nu * L->nv;
    double *tmp = malloc(3 * nn * sizeof *tmp);
    if (!tmp)
        return 0;
    extend_axis(L, 1, EXT(2, 0), EXT(2, 1), EXT(2, 2));   /* ruuvv along v */
    {
        for (size_t k = 0; k < nn; k++)
            memcpy(tmp + 3 * k, L->data + LAT_EXT * k + EXT(2, 2), 3 * sizeof *tmp);
        extend_axis(L, 0, EXT(0, 2), EXT(1, 2), EXT(2, 2));   /* and along u */
        for (size_t k = 0; k < nn; k++)
            for (int q = 0; q < 3; q++)
                L->data[LAT_EXT * k + EXT(2, 2) + q] =
                    0.5 * (L->data[LAT_EXT * k + EXT(2, 2) + q] + tmp[3 * k + q]);
        free(tmp);
    }
    return 1;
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
    const size_t nn = self->nu * self->nv;
    L->data = malloc(nn * LAT_EXT * sizeof *L->data);
    if (!L->u || !L->v || !L->data) {
        lattice_free(L);
        return esg_error_set(err, ESG_ENOMEM, "lattice '%s': out of memory", name);
    }
    static const int streamed[4][2] = {{LAT_R, EXT(0, 0)}, {LAT_RU, EXT(1, 0)},
                                       {LAT_RV, EXT(0, 1)}, {LAT_RUV, EXT(1, 1)}};
    for (size_t k = 0; k < nn; k++)
        for (int w = 0; w < 4; w++)
            memcpy(L->data + LAT_EXT * k + streamed[w][1],
                   self->data + ESG_LATTICE_STRIDE * k + streamed[w][0], 3 * sizeof(double));
    if (!lattice_extend(L)) {
        lattice_free(L);
        return esg_error_set(err, ESG_ENOMEM, "lattice '%s': out of memory", name);
    }
    double dom[4] = {self->u[0], self->u[self->nu - 1], self->v[0], self->v[self->nv - 1]};
    *out = esg_surface_new(name, &lattice_ops, L, dom, err);
    return *out ? ESG_OK : (err ? err->status : ESG_ENOMEM);
}
