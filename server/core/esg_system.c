/* esg_system.c: the global grid system: unknown layout over every patch,
   the residuals of METHOD §3 (interior Thomas-Middlecoff stencils projected
   on the tangent plane, sliding edge nodes with their spacing equation,
   fixed corners) and their analytic Jacobian (METHOD §5). */
#include "esg_system_impl.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* ---- 3-vectors ------------------------------------------------------- */

static inline double dot3(const double *a, const double *b)
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

static inline void cross3(const double *a, const double *b, double *c)
{
    c[0] = a[1] * b[2] - a[2] * b[1];
    c[1] = a[2] * b[0] - a[0] * b[2];
    c[2] = a[0] * b[1] - a[1] * b[0];
}

/* ---- layout ---------------------------------------------------------- */

void esg_solve_opts_default(esg_solve_opts_t *opt)
{
    opt->space = ESG_SPACE_PHYSICAL;
    opt->tol = 1e-10;
    opt->max_iter = 50;
    opt->max_backtrack = 20;
    opt->freeze_tol = 1e-8;
    opt->chord = 1;
    opt->chord_tol = 1e-4;
    opt->sequencing = -1;
    opt->seq_min_nodes = 4096;
    opt->seq_level = 0;
}

/* Fill the stencil data of patch q: the surface's derivatives (physical
   space), or the plane (u, v, 0) itself (the parametric baseline, METHOD §6),
   so that one kernel serves both methods. */
static void fill_stencil_data(esg_system_t *S, size_t q)
{
    const esg_patch_t *p = S->patch[q];
    size_t n = (size_t)p->I * (size_t)p->J;
    if (S->opt.space == ESG_SPACE_PHYSICAL) {
        S->dat[q] = p->d18;
        return;
    }
    double *d = S->own_dat[q];
    for (size_t k = 0; k < n; k++) {
        double *e = d + 18 * k;
        memset(e, 0, 18 * sizeof *e);
        e[ESG_R + 0] = p->uv[2 * k];
        e[ESG_R + 1] = p->uv[2 * k + 1];
        e[ESG_RU + 0] = 1.0;
        e[ESG_RV + 1] = 1.0;
    }
    S->dat[q] = d;
}

/* Mean length of the grid lines' segments, in the space being solved. */
static double mean_cell_size(const esg_system_t *S)
{
    double sum = 0;
    size_t cnt = 0;
    for (size_t q = 0; q < S->np; q++) {
        const esg_patch_t *p = S->patch[q];
        const double *d = S->dat[q];
        for (int j = 0; j < p->J; j++)
            for (int i = 0; i < p->I; i++) {
                size_t k = (size_t)i + (size_t)p->I * j;
                const double *r = d + 18 * k;
                if (i + 1 < p->I) {
                    const double *s = d + 18 * (k + 1);
                    double e[3] = {s[0] - r[0], s[1] - r[1], s[2] - r[2]};
                    sum += sqrt(dot3(e, e));
                    cnt++;
                }
                if (j + 1 < p->J) {
                    const double *s = d + 18 * (k + (size_t)p->I);
                    double e[3] = {s[0] - r[0], s[1] - r[1], s[2] - r[2]};
                    sum += sqrt(dot3(e, e));
                    cnt++;
                }
            }
    }
    return cnt ? sum / (double)cnt : 1.0;
}

esg_system_t *esg_system_new(esg_patch_t *const *patches, size_t np,
                             const esg_shared_t *shared, size_t nshared,
                             const esg_solve_opts_t *opt, esg_error_t *err)
{
    if (!patches || np == 0) {
        esg_error_set(err, ESG_EINVAL, "solve: no patches");
        return NULL;
    }
    if (nshared > 0) {
        esg_error_set(err, ESG_EINVAL,
                      "solve: shared edges are not supported by this engine yet");
        return NULL;
    }
    (void)shared;
    esg_system_t *S = calloc(1, sizeof *S);
    if (!S)
        goto oom;
    if (opt)
        S->opt = *opt;
    else
        esg_solve_opts_default(&S->opt);
    S->np = np;
    S->patch = calloc(np, sizeof *S->patch);
    S->off = calloc(np + 1, sizeof *S->off);
    S->dat = calloc(np, sizeof *S->dat);
    S->own_dat = calloc(np, sizeof *S->own_dat);
    S->corner = calloc(np, sizeof *S->corner);
    if (!S->patch || !S->off || !S->dat || !S->own_dat || !S->corner)
        goto oom;
    size_t nz = 0;
    for (size_t q = 0; q < np; q++) {
        esg_patch_t *p = patches[q];
        for (size_t r = 0; r < q; r++)
            if (strcmp(S->patch[r]->name, p->name) == 0) {
                esg_error_set(err, ESG_EINVAL, "solve: two patches are named '%s'", p->name);
                goto fail;
            }
        S->patch[q] = p;
        size_t n = (size_t)p->I * (size_t)p->J;
        const size_t ck[4] = {0, (size_t)p->I - 1, n - (size_t)p->I, n - 1};
        for (int c = 0; c < 4; c++) {
            S->corner[q][c][0] = p->uv[2 * ck[c]];
            S->corner[q][c][1] = p->uv[2 * ck[c] + 1];
        }
        S->off[q + 1] = S->off[q] + 2 * n;
        /* 36 entries per interior node, at most 7 per edge node, 2 per corner */
        nz += 36 * n;
        if (S->opt.space == ESG_SPACE_PARAMETRIC &&
            !(S->own_dat[q] = malloc(18 * n * sizeof(double))))
            goto oom;
    }
    S->n = S->off[np];
    S->cap = nz;
    S->ti = malloc(nz * sizeof *S->ti);
    S->tj = malloc(nz * sizeof *S->tj);
    S->tx = malloc(nz * sizeof *S->tx);
    S->rscale = malloc(S->n * sizeof *S->rscale);
    if (!S->ti || !S->tj || !S->tx || !S->rscale)
        goto oom;
    for (size_t q = 0; q < np; q++)
        fill_stencil_data(S, q);
    S->h = mean_cell_size(S);
    if (!(S->h > 0) || !isfinite(S->h)) {
        esg_error_set(err, ESG_EINVAL, "solve: the initial grid has no extent (mean cell size %g)",
                      S->h);
        goto fail;
    }
    return S;
oom:
    esg_error_set(err, ESG_ENOMEM, "solve: out of memory");
fail:
    esg_system_destroy(&S);
    return NULL;
}

void esg_system_destroy(esg_system_t **self_p)
{
    if (!self_p || !*self_p)
        return;
    esg_system_t *S = *self_p;
    if (S->own_dat)
        for (size_t q = 0; q < S->np; q++)
            free(S->own_dat[q]);
    free(S->own_dat);
    free(S->dat);
    free(S->corner);
    free(S->patch);
    free(S->off);
    free(S->ti);
    free(S->tj);
    free(S->tx);
    free(S->rscale);
    free(S);
    *self_p = NULL;
}

size_t esg_system_size(const esg_system_t *S) { return S->n; }

void esg_system_get_x(const esg_system_t *S, double *x)
{
    for (size_t q = 0; q < S->np; q++) {
        const esg_patch_t *p = S->patch[q];
        memcpy(x + S->off[q], p->uv, 2 * (size_t)p->I * (size_t)p->J * sizeof(double));
    }
}

esg_status esg_system_set_x(esg_system_t *S, const double *x, esg_error_t *err)
{
    for (size_t q = 0; q < S->np; q++) {
        esg_patch_t *p = S->patch[q];
        memcpy(p->uv, x + S->off[q], 2 * (size_t)p->I * (size_t)p->J * sizeof(double));
        esg_status st = esg_patch_evaluate(p, err);
        if (st != ESG_OK)
            return st;
        fill_stencil_data(S, q);
    }
    return ESG_OK;
}

/* ---- residual kernels ------------------------------------------------ */

#define TRIP(r, c, v)                                                         \
    do {                                                                      \
        S->ti[S->nz] = (long)(r);                                             \
        S->tj[S->nz] = (long)(c);                                             \
        S->tx[S->nz] = (v);                                                   \
        S->nz++;                                                              \
    } while (0)

/* Interior node (i,j): Thomas-Middlecoff residual in the tangent frame at
   the node (METHOD §3). With difference vectors of node positions
     a = r_xi, b = r_eta, A = (f r_xi)_xi, B = g(f r_xi)_eta + f(g r_eta)_xi,
     C = (g r_eta)_eta,  P = I - n n^T,
   alpha = |P b|^2, beta = Pa.Pb, gamma = |P a|^2 and
     W = alpha g A - beta B + gamma f C,   R = (W.ex, W.ey).
   Each of a, b, A, B, C is sum_m c_m r_m over the 3x3 stencil. */
static void interior(esg_system_t *S, size_t q, int i, int j, double *R, int jac)
{
    const esg_patch_t *p = S->patch[q];
    const double *D = S->dat[q];
    const size_t I = (size_t)p->I;
    const size_t k0 = (size_t)i + I * (size_t)j;
    /* c, e, w, n, s, ne, nw, se, sw */
    const size_t k[9] = {k0, k0 + 1, k0 - 1, k0 + I, k0 - I, k0 + I + 1, k0 + I - 1, k0 - I + 1,
                         k0 - I - 1};
    const double *f = p->f, *g = p->g;
    const double fc = f[k0], gc = g[k0];
    const double fp = 0.5 * (fc + f[k[1]]), fm = 0.5 * (fc + f[k[2]]);
    const double gp = 0.5 * (gc + g[k[3]]), gm = 0.5 * (gc + g[k[4]]);
    const double fn = f[k[3]], fs = f[k[4]], ge = g[k[1]], gw = g[k[2]];
    const double ca[9] = {0, 0.5, -0.5, 0, 0, 0, 0, 0, 0};
    const double cb[9] = {0, 0, 0, 0.5, -0.5, 0, 0, 0, 0};
    const double cA[9] = {-(fp + fm), fp, fm, 0, 0, 0, 0, 0, 0};
    const double cC[9] = {-(gp + gm), 0, 0, gp, gm, 0, 0, 0, 0};
    const double cB[9] = {0, 0, 0, 0, 0, 0.25 * (gc * fn + fc * ge), -0.25 * (gc * fn + fc * gw),
                          -0.25 * (gc * fs + fc * ge), 0.25 * (gc * fs + fc * gw)};
    double a[3] = {0}, b[3] = {0}, A[3] = {0}, B[3] = {0}, C[3] = {0};
    for (int m = 0; m < 9; m++) {
        /* positions relative to the centre keep round-off independent of
           where the surface sits in space */
        const double *r = D + 18 * k[m], *rc = D + 18 * k0;
        for (int x = 0; x < 3; x++) {
            double d = r[x] - rc[x];
            a[x] += ca[m] * d;
            b[x] += cb[m] * d;
            A[x] += cA[m] * d;
            B[x] += cB[m] * d;
            C[x] += cC[m] * d;
        }
    }
    const double *dc = D + 18 * k0;
    const double *ru = dc + ESG_RU, *rv = dc + ESG_RV;
    double N[3], n[3], ex[3], ey[3];
    cross3(ru, rv, N);
    const double Nl = sqrt(dot3(N, N)), rul = sqrt(dot3(ru, ru));
    for (int x = 0; x < 3; x++) {
        n[x] = N[x] / Nl;
        ex[x] = ru[x] / rul;
    }
    cross3(n, ex, ey);
    const double na = dot3(n, a), nb = dot3(n, b);
    double Pa[3], Pb[3];
    for (int x = 0; x < 3; x++) {
        Pa[x] = a[x] - na * n[x];
        Pb[x] = b[x] - nb * n[x];
    }
    const double alpha = dot3(Pb, b), beta = dot3(Pa, b), gamma = dot3(Pa, a);
    double W[3];
    for (int x = 0; x < 3; x++)
        W[x] = alpha * gc * A[x] - beta * B[x] + gamma * fc * C[x];
    const size_t row = S->off[q] + 2 * k0;
    R[row] = dot3(W, ex);
    R[row + 1] = dot3(W, ey);
    if (!jac)
        return;

    const double WA = dot3(A, ex) * gc, WAy = dot3(A, ey) * gc;
    const double WB = dot3(B, ex), WBy = dot3(B, ey);
    const double WC = dot3(C, ex) * fc, WCy = dot3(C, ey) * fc;
    for (int m = 0; m < 9; m++) {
        const double *dm = D + 18 * k[m];
        const size_t col = S->off[q] + 2 * k[m];
        const double lin = alpha * gc * cA[m] - beta * cB[m] + gamma * fc * cC[m];
        for (int v = 0; v < 2; v++) {
            const double *t = dm + (v ? ESG_RV : ESG_RU);
            const double Pbt = dot3(Pb, t), Pat = dot3(Pa, t);
            const double dal = 2 * cb[m] * Pbt;
            const double dbe = ca[m] * Pbt + cb[m] * Pat;
            const double dga = 2 * ca[m] * Pat;
            /* dW = A g dalpha - B dbeta + C f dgamma + lin t, projected */
            double jx = WA * dal - WB * dbe + WC * dga + lin * dot3(t, ex);
            double jy = WAy * dal - WBy * dbe + WCy * dga + lin * dot3(t, ey);
            if (m == 0) {
                /* the frame moves with the centre node: n, ex, ey (METHOD §5) */
                const double *ruu = dc + ESG_RUU, *ruv = dc + ESG_RUV, *rvv = dc + ESG_RVV;
                const double *dru = v ? ruv : ruu;          /* d ru / d(u|v) */
                const double *drv = v ? rvv : ruv;          /* d rv / d(u|v) */
                double dN[3], t1[3], t2[3], dn[3], dex[3], dey[3], t3[3];
                cross3(dru, rv, t1);
                cross3(ru, drv, t2);
                for (int x = 0; x < 3; x++)
                    dN[x] = t1[x] + t2[x];
                const double ndN = dot3(n, dN), exdru = dot3(ex, dru);
                for (int x = 0; x < 3; x++) {
                    dn[x] = (dN[x] - n[x] * ndN) / Nl;
                    dex[x] = (dru[x] - ex[x] * exdru) / rul;
                }
                cross3(dn, ex, t1);
                cross3(n, dex, t3);
                for (int x = 0; x < 3; x++)
                    dey[x] = t1[x] + t3[x];
                const double dan = dot3(dn, a), dbn = dot3(dn, b);
                const double dal2 = -2 * nb * dbn;
                const double dbe2 = -(dan * nb + na * dbn);
                const double dga2 = -2 * na * dan;
                jx += WA * dal2 - WB * dbe2 + WC * dga2 + dot3(W, dex);
                jy += WAy * dal2 - WBy * dbe2 + WCy * dga2 + dot3(W, dey);
            }
            TRIP(row, col + v, jx);
            TRIP(row + 1, col + v, jy);
        }
    }
}

/* Sliding edge node k on side s: the edge equation (u - c or v - d) and the
   1-D spacing equation projected on the surface tangent t along the edge,
     t . [ f+ (r_next - r) - f- (r - r_prev) ] = 0,
   or, with the orthogonality option, t . (r_inward - r) = 0 (METHOD §3). */
static void edge_node(esg_system_t *S, size_t q, int s, size_t k, double *R, int jac)
{
    const esg_patch_t *p = S->patch[q];
    const esg_edge_t *e = &p->edge[s];
    const double *D = S->dat[q];
    const size_t I = (size_t)p->I;
    const int along_i = (s == ESG_JMIN || s == ESG_JMAX);   /* edge runs along xi */
    const size_t step = along_i ? 1 : I;
    const size_t prev = k - step, next = k + step;
    size_t inward;
    switch (s) {
    case ESG_IMIN: inward = k + 1; break;
    case ESG_IMAX: inward = k - 1; break;
    case ESG_JMIN: inward = k + I; break;
    default: inward = k - I; break;
    }
    const double *w = along_i ? p->f : p->g;
    const double wp = 0.5 * (w[k] + w[next]), wm = 0.5 * (w[k] + w[prev]);

    const int fixed = e->kind == ESG_EDGE_ULINE ? 0 : 1;   /* which of u,v is fixed */
    const size_t base = S->off[q] + 2 * k;
    const size_t crow = base + (size_t)fixed, srow = base + (size_t)(1 - fixed);
    R[crow] = p->uv[2 * k + fixed] - e->value;
    if (jac)
        TRIP(crow, base + (size_t)fixed, 1.0);

    /* tangent along the edge: rv on u = c, ru on v = d */
    const double *dk = D + 18 * k;
    const double *T = dk + (fixed == 0 ? ESG_RV : ESG_RU);
    const double Tl = sqrt(dot3(T, T));
    double t[3] = {T[0] / Tl, T[1] / Tl, T[2] / Tl};
    const double *rk = dk, *rn = D + 18 * next, *rp = D + 18 * prev, *ri = D + 18 * inward;
    double Dv[3];
    for (int x = 0; x < 3; x++)
        Dv[x] = e->orthogonal ? ri[x] - rk[x] : wp * (rn[x] - rk[x]) - wm * (rk[x] - rp[x]);
    R[srow] = dot3(t, Dv);
    if (!jac)
        return;
    for (int v = 0; v < 2; v++) {
        const int d = v ? ESG_RV : ESG_RU;
        if (e->orthogonal) {
            TRIP(srow, S->off[q] + 2 * inward + v, dot3(t, ri + d));
        } else {
            TRIP(srow, S->off[q] + 2 * next + v, wp * dot3(t, rn + d));
            TRIP(srow, S->off[q] + 2 * prev + v, wm * dot3(t, rp + d));
        }
        /* centre: its own position and the tangent's turn */
        const double *dT = dk + (fixed == 0 ? (v ? ESG_RVV : ESG_RUV) : (v ? ESG_RUV : ESG_RUU));
        const double tdT = dot3(t, dT);
        double dt[3];
        for (int x = 0; x < 3; x++)
            dt[x] = (dT[x] - t[x] * tdT) / Tl;
        const double self = e->orthogonal ? -1.0 : -(wp + wm);
        TRIP(srow, base + v, self * dot3(t, dk + d) + dot3(Dv, dt));
    }
}

esg_status esg_system_eval(esg_system_t *S, double *R, esg_triplets_t *trip, esg_error_t *err)
{
    const int jac = trip != NULL;
    S->nz = 0;
    const double h = S->h, h3 = h * h * h;
    for (size_t q = 0; q < S->np; q++) {
        const esg_patch_t *p = S->patch[q];
        const int I = p->I, J = p->J;
        for (int j = 0; j < J; j++)
            for (int i = 0; i < I; i++) {
                const size_t k = (size_t)i + (size_t)I * (size_t)j;
                const size_t row = S->off[q] + 2 * k;
                const int bi = (i == 0) ? ESG_IMIN : (i == I - 1) ? ESG_IMAX : -1;
                const int bj = (j == 0) ? ESG_JMIN : (j == J - 1) ? ESG_JMAX : -1;
                if (bi >= 0 && bj >= 0) {           /* corner: fixed */
                    const double *c = S->corner[q][(bi == ESG_IMAX) + 2 * (bj == ESG_JMAX)];
                    R[row] = p->uv[2 * k] - c[0];
                    R[row + 1] = p->uv[2 * k + 1] - c[1];
                    S->rscale[row] = S->rscale[row + 1] = 1.0 / h;
                    if (jac) {
                        TRIP(row, row, 1.0);
                        TRIP(row + 1, row + 1, 1.0);
                    }
                } else if (bi >= 0 || bj >= 0) {
                    edge_node(S, q, bi >= 0 ? bi : bj, k, R, jac);
                    S->rscale[row] = S->rscale[row + 1] = 1.0 / h;
                } else {
                    interior(S, q, i, j, R, jac);
                    S->rscale[row] = S->rscale[row + 1] = 1.0 / h3;
                }
            }
    }
    for (size_t r = 0; r < S->n; r++)
        if (!isfinite(R[r]))
            return esg_error_set(err, ESG_EEVAL, "solve: residual row %zu is not finite", r);
    if (jac) {
        trip->nz = S->nz;
        trip->row = S->ti;
        trip->col = S->tj;
        trip->val = S->tx;
    }
    return ESG_OK;
}

double esg_system_scaled_norm(const esg_system_t *S, const double *R)
{
    double m = 0;
    for (size_t r = 0; r < S->n; r++) {
        double a = fabs(R[r]) * S->rscale[r];
        if (a > m)
            m = a;
    }
    return m;
}

int esg_test_residual(double residual, double tol) { return residual < tol; }
