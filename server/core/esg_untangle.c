/* esg_untangle.c: the barrier form of the grid equations, minimized over a
   folded patch's interior nodes (esg_untangle.h). */
#include "esg_untangle.h"
#include "esg_vec3.h"

#include "esg_linsolve.h"
#include "esg_quality.h"
#include "esg_solve.h"

#include <assert.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

/* Unit normal n = N/|N|, N = ru x rv, and its derivatives along u and v:
   dn = (I - n n^T) dN / |N|, dN/du = ruu x rv + ru x ruv. */
static void normal(const double *d, double *n, double *nu, double *nv)
{
    double N[3], a[3], b[3], Nu[3], Nv[3];
    cross3(d + ESG_RU, d + ESG_RV, N);
    const double l = sqrt(dot3(N, N));
    for (int t = 0; t < 3; t++)
        n[t] = N[t] / l;
    cross3(d + ESG_RUU, d + ESG_RV, a);
    cross3(d + ESG_RU, d + ESG_RUV, b);
    for (int t = 0; t < 3; t++)
        Nu[t] = a[t] + b[t];
    cross3(d + ESG_RUV, d + ESG_RV, a);
    cross3(d + ESG_RU, d + ESG_RVV, b);
    for (int t = 0; t < 3; t++)
        Nv[t] = a[t] + b[t];
    const double pu = dot3(n, Nu), pv = dot3(n, Nv);
    for (int t = 0; t < 3; t++) {
        nu[t] = (Nu[t] - pu * n[t]) / l;
        nv[t] = (Nv[t] - pv * n[t]) / l;
    }
}

/* The Hessian being assembled: triplets over the interior nodes' (u, v)
   (col[k] the first unknown of node k, -1 for an edge node). */
typedef struct {
    long *col;         /* [I J]                                             */
    int32_t *ti, *tj;  /* triplets, cap entries                             */
    double *tv;
    size_t nz, cap;
    double *n2;        /* [9 I J] n_uu, n_uv, n_vv per node (normal_second) */
    double *buf, *uvs; /* [72 I J], [8 I J]: normal_second's evaluations    */
} hess_t;

static void hess_free(hess_t *H)
{
    free(H->col);
    free(H->ti);
    free(H->tj);
    free(H->tv);
    free(H->n2);
    free(H->buf);
    free(H->uvs);
    memset(H, 0, sizeof *H);
}

/* Scratch for the Hessian of an I x J patch; col[k] = -1 on edge nodes,
   else the first unknown of node k: 2k (every node numbered) or, with
   packed, consecutive over the interior. 0 when out of memory. */
static int hess_alloc(hess_t *H, size_t I, size_t J, int packed)
{
    const size_t nn = I * J;
    memset(H, 0, sizeof *H);
    H->cap = 144 * (I - 1) * (J - 1) + 4 * nn + 2 * nn;   /* + a shift per unknown */
    H->col = malloc(nn * sizeof *H->col);
    H->ti = malloc(H->cap * sizeof *H->ti);
    H->tj = malloc(H->cap * sizeof *H->tj);
    H->tv = malloc(H->cap * sizeof *H->tv);
    H->n2 = malloc(9 * nn * sizeof *H->n2);
    H->buf = malloc(4 * ESG_EVAL_STRIDE * nn * sizeof *H->buf);
    H->uvs = malloc(8 * nn * sizeof *H->uvs);
    if (!H->col || !H->ti || !H->tj || !H->tv || !H->n2 || !H->buf || !H->uvs) {
        hess_free(H);
        return 0;
    }
    for (size_t k = 0, c = 0; k < nn; k++) {
        const size_t i = k % I, j = k / I;
        const int edge = i == 0 || j == 0 || i + 1 == I || j + 1 == J;
        H->col[k] = edge ? -1 : (long)(packed ? 2 * c++ : 2 * k);
    }
    return 1;
}

/* Scratch of one energy evaluation: dE/dr and dE/dn per node. */
typedef struct {
    const esg_patch_t *p;
    double sense, area, tau;
    double *gr, *gn; /* [3 I J] each: dE/dr, dE/dn                 */
    double *nrm;     /* [9 I J] per node n, dn/du, dn/dv (energy())  */
    int want;        /* this evaluation accumulates gr, gn           */
    double jmin;
    const double *J0; /* [4 (I-1)(J-1)] target corner areas (scaled), or NULL */
    double theta;     /* weight of the size term                             */
    double *rec;      /* non-NULL: record every corner's J here              */
    size_t tc;        /* corner counter of the current evaluation            */
    hess_t *H;        /* non-NULL: this evaluation assembles the Hessian     */
    const double *n2; /* [9 I J] per node n_uu, n_uv, n_vv (with H; NULL: 0) */
} energy_t;

/* Levi-Civita symbol eps_ijk, i, j, k in 0..2. */
static double levi(int i, int j, int k)
{
    return (double)((i - j) * (j - k) * (k - i)) / 2.0;
}

/* The corner term's Hessian with respect to the (u, v) of its nodes (the
   Gauss-Newton part C^T H_z C, z = (a, b, n); the terms of dE/dr . r'' and
   dE/dn . n'' are added per node by node_hessian), into w->H. With
   F(S, J) = S / chi(J) + theta (J / T + T / chi(J)),
     H_z = F_S S'' + F_J J'' + F_SJ (S' J'^T + J' S'^T) + F_JJ J' J'^T,
   S = (|a|^2 + |b|^2) / area and J = s det(a, b, n) / area trilinear. */
static void corner_hessian(energy_t *w, size_t c, size_t A, size_t B, size_t C, size_t D,
                           const double *a, const double *b, const double *n, double S,
                           double chi, double dchi, double ddchi, double j0, double th)
{
    const double ar = w->area, sg = w->sense / ar, ic2 = 1 / (chi * chi);
    const double FS = 1 / chi, FJ = -S * dchi * ic2 + th * (1 / j0 - j0 * dchi * ic2);
    const double FSJ = -dchi * ic2, FJJ = (S + th * j0) * (2 * dchi * dchi * ic2 / chi - ddchi * ic2);
    double gS[9] = {0}, gJ[9], bn[3], na[3], ab[3];
    cross3(b, n, bn);
    cross3(n, a, na);
    cross3(a, b, ab);
    for (int t = 0; t < 3; t++) {
        gS[t] = 2 * a[t] / ar;
        gS[3 + t] = 2 * b[t] / ar;
        gJ[t] = sg * bn[t];
        gJ[3 + t] = sg * na[t];
        gJ[6 + t] = sg * ab[t];
    }
    double Hz[9][9];
    for (int r = 0; r < 9; r++)
        for (int q = 0; q < 9; q++)
            Hz[r][q] = FSJ * (gS[r] * gJ[q] + gJ[r] * gS[q]) + FJJ * gJ[r] * gJ[q];
    for (int t = 0; t < 6; t++)
        Hz[t][t] += FS * 2 / ar;
    /* J'': d2 det / da_j db_k = eps_jki n_i, / da_j dn_i = eps_jki b_k, / db_k dn_i = eps_jki a_j */
    for (int j = 0; j < 3; j++)
        for (int k = 0; k < 3; k++) {
            double vab = 0, van = 0, vbn = 0;
            for (int i = 0; i < 3; i++) {
                vab += levi(j, k, i) * n[i];
                van += levi(j, i, k) * b[i];   /* eps_j i' k with i' over b, k = n index */
                vbn += levi(i, j, k) * a[i];
            }
            Hz[j][3 + k] += FJ * sg * vab;
            Hz[3 + k][j] += FJ * sg * vab;
            Hz[j][6 + k] += FJ * sg * van;
            Hz[6 + k][j] += FJ * sg * van;
            Hz[3 + j][6 + k] += FJ * sg * vbn;
            Hz[6 + k][3 + j] += FJ * sg * vbn;
        }
    /* C: z by the (u, v) of the distinct nodes among A, B, C, D, c */
    const double *X = w->p->d18;
    size_t node[5];
    int nn = 0;
    const size_t all[5] = {A, B, C, D, c};
    for (int m = 0; m < 5; m++) {
        int seen = 0;
        for (int q = 0; q < nn; q++)
            seen |= node[q] == all[m];
        if (!seen)
            node[nn++] = all[m];
    }
    double Cm[9][10] = {{0}};
    for (int q = 0; q < nn; q++) {
        const size_t k = node[q];
        const double *d = X + ESG_EVAL_STRIDE * k;
        const double sa = (k == A) - (double)(k == B), sb = (k == C) - (double)(k == D);
        for (int v = 0; v < 2; v++) {
            const double *t = d + (v ? ESG_RV : ESG_RU);
            for (int x = 0; x < 3; x++) {
                Cm[x][2 * q + v] = sa * t[x];
                Cm[3 + x][2 * q + v] = sb * t[x];
                Cm[6 + x][2 * q + v] = k == c ? w->nrm[9 * c + 3 * (1 + v) + x] : 0.0;
            }
        }
    }
    hess_t *H = w->H;
    for (int q = 0; q < 2 * nn; q++) {
        const long cq = H->col[node[q / 2]];
        if (cq < 0)
            continue;
        double HC[9];
        for (int r = 0; r < 9; r++) {
            double v = 0;
            for (int m = 0; m < 9; m++)
                v += Hz[r][m] * Cm[m][q];
            HC[r] = v;
        }
        for (int r = 0; r < 2 * nn; r++) {
            const long cr = H->col[node[r / 2]];
            if (cr < 0)
                continue;
            double v = 0;
            for (int m = 0; m < 9; m++)
                v += Cm[m][r] * HC[m];
            assert(H->nz < H->cap);
            H->ti[H->nz] = (int32_t)(cr + r % 2);
            H->tj[H->nz] = (int32_t)(cq + q % 2);
            H->tv[H->nz] = v;
            H->nz++;
        }
    }
}

/* The term of corner node c, sides a = rA - rB and b = rC - rD. */
static double corner(energy_t *w, size_t c, size_t A, size_t B, size_t C, size_t D)
{
    const double *X = w->p->xyz;
    const double *n = w->nrm + 9 * c;
    double a[3], b[3], ab[3];
    sub3(X + 3 * A, X + 3 * B, a);
    sub3(X + 3 * C, X + 3 * D, b);
    cross3(a, b, ab);
    const double J = w->sense * dot3(n, ab) / w->area;
    if (J < w->jmin)
        w->jmin = J;
    if (w->rec)
        w->rec[w->tc] = J;
    const double j0 = w->J0 ? w->J0[w->tc] : 1, th = w->J0 ? w->theta : 0;
    w->tc++;
    const double S = (dot3(a, a) + dot3(b, b)) / w->area;
    double chi, dchi;
    if (w->tau > 0) {
        /* chi = (J + q)/2 written without cancellation for J << 0 */
        const double q = sqrt(J * J + 4 * w->tau * w->tau);
        chi = J >= 0 ? 0.5 * (J + q) : 2 * w->tau * w->tau / (q - J);
        dchi = 0.5 * (1 + J / q);
    } else {
        if (!(J > 0))
            return INFINITY;
        chi = J;
        dchi = 1;
    }
    if (w->H) {
        const double ddchi = w->tau > 0 ? 2 * w->tau * w->tau / pow(J * J + 4 * w->tau * w->tau, 1.5)
                                        : 0.0;
        corner_hessian(w, c, A, B, C, D, a, b, n, S, chi, dchi, ddchi, j0, th);
    }
    if (w->want) {
        /* dJ/da = s (b x n) / area, dJ/db = s (n x a) / area, dJ/dn = s (a x b) / area */
        /* dF/dJ = -S chi'/chi^2 + theta (1/T - T chi'/chi^2) */
        const double dFdJ = -S / (chi * chi) * dchi + th * (1 / j0 - j0 * dchi / (chi * chi));
        const double cS = 2 / (chi * w->area), cJ = dFdJ * w->sense / w->area;
        double bn[3], na[3];
        cross3(b, n, bn);
        cross3(n, a, na);
        for (int t = 0; t < 3; t++) {
            const double ga = cS * a[t] + cJ * bn[t], gb = cS * b[t] + cJ * na[t];
            w->gr[3 * A + t] += ga;
            w->gr[3 * B + t] -= ga;
            w->gr[3 * C + t] += gb;
            w->gr[3 * D + t] -= gb;
            w->gn[3 * c + t] += cJ * ab[t];
        }
    }
    return S / chi + th * (J / j0 + j0 / chi);
}

static int on_edge(const esg_patch_t *p, size_t k)
{
    const size_t I = (size_t)p->I, i = k % I, j = k / I;
    return i == 0 || j == 0 || i + 1 == I || j + 1 == (size_t)p->J;
}

/* The second-derivative terms of the chain rule, per interior node:
   dE/dr . r_uu + dE/dn . n_uu, and likewise uv and vv (after the corners
   have accumulated dE/dr and dE/dn). */
static void node_hessian(energy_t *w)
{
    const esg_patch_t *p = w->p;
    const size_t n = (size_t)p->I * (size_t)p->J;
    hess_t *H = w->H;
    for (size_t k = 0; k < n; k++) {
        const long c = H->col[k];
        if (c < 0)
            continue;
        const double *d = p->d18 + ESG_EVAL_STRIDE * k, *gr = w->gr + 3 * k, *gn = w->gn + 3 * k;
        double h[3];
        static const int off[3] = {ESG_RUU, ESG_RUV, ESG_RVV};
        for (int m = 0; m < 3; m++)
            h[m] = dot3(gr, d + off[m]) + (w->n2 ? dot3(gn, w->n2 + 9 * k + 3 * m) : 0.0);
        const int rr[4] = {0, 0, 1, 1}, cc[4] = {0, 1, 0, 1}, hm[4] = {0, 1, 1, 2};
        for (int e = 0; e < 4; e++) {
            assert(H->nz < H->cap);
            H->ti[H->nz] = (int32_t)(c + rr[e]);
            H->tj[H->nz] = (int32_t)(c + cc[e]);
            H->tv[H->nz] = h[hm[e]];
            H->nz++;
        }
    }
}

static double energy(energy_t *w, double *grad)
{
    const esg_patch_t *p = w->p;
    const size_t I = (size_t)p->I, J = (size_t)p->J, n = I * J;
    if (grad) {
        memset(w->gr, 0, 3 * n * sizeof *w->gr);
        memset(w->gn, 0, 3 * n * sizeof *w->gn);
    }
    for (size_t k = 0; k < n; k++) {
        double *m = w->nrm + 9 * k;
        normal(p->d18 + ESG_EVAL_STRIDE * k, m, m + 3, m + 6);
    }
    double E = 0;
    w->jmin = INFINITY;
    w->want = grad != NULL;
    w->tc = 0;
    for (size_t j = 0; j + 1 < J; j++)
        for (size_t i = 0; i + 1 < I; i++) {
            const size_t k00 = i + I * j, k10 = k00 + 1, k01 = k00 + I, k11 = k01 + 1;
            E += corner(w, k00, k10, k00, k01, k00) + corner(w, k10, k10, k00, k11, k10) +
                 corner(w, k11, k11, k01, k11, k10) + corner(w, k01, k11, k01, k01, k00);
        }
    if (w->H)
        node_hessian(w);
    if (grad)
        for (size_t k = 0; k < n; k++) {
            if (on_edge(p, k)) {
                grad[2 * k] = grad[2 * k + 1] = 0;
                continue;
            }
            const double *d = p->d18 + ESG_EVAL_STRIDE * k, *m = w->nrm + 9 * k;
            grad[2 * k] = dot3(w->gr + 3 * k, d + ESG_RU) + dot3(w->gn + 3 * k, m + 3);
            grad[2 * k + 1] = dot3(w->gr + 3 * k, d + ESG_RV) + dot3(w->gn + 3 * k, m + 6);
        }
    return E;
}

double esg_barrier_energy(const esg_patch_t *p, double sense, double area, double tau,
                          const double *J0, double size_weight, double *grad, double *jmin)
{
    assert(p && p->xyz && p->d18 && area > 0);
    const size_t n = (size_t)p->I * (size_t)p->J;
    energy_t w = {.p = p, .sense = sense, .area = area, .tau = tau, .jmin = INFINITY,
                  .J0 = J0, .theta = size_weight};
    w.nrm = malloc(9 * n * sizeof *w.nrm);
    if (grad) {
        w.gr = malloc(3 * n * sizeof *w.gr);
        w.gn = malloc(3 * n * sizeof *w.gn);
    }
    const double E = w.nrm && (!grad || (w.gr && w.gn)) ? energy(&w, grad) : NAN;
    if (jmin)
        *jmin = w.jmin;
    free(w.gr);
    free(w.gn);
    free(w.nrm);
    return E;
}

static esg_status normal_second(const esg_patch_t *p, const double *uv, double h, double *n2,
                                double *buf, double *uvs, esg_error_t *err);

esg_status esg_barrier_hessian(const esg_patch_t *p, double sense, double area, double tau,
                               const double *J0, double size_weight, double *Hd,
                               esg_error_t *err)
{
    assert(p && p->xyz && p->d18 && area > 0 && Hd);
    const size_t I = (size_t)p->I, J = (size_t)p->J, nn = I * J;
    energy_t w = {.p = p, .sense = sense, .area = area, .tau = tau, .jmin = INFINITY,
                  .J0 = J0, .theta = size_weight};
    hess_t H;
    double *g = malloc(2 * nn * sizeof *g);
    w.nrm = malloc(9 * nn * sizeof *w.nrm);
    w.gr = malloc(3 * nn * sizeof *w.gr);
    w.gn = malloc(3 * nn * sizeof *w.gn);
    esg_status st = ESG_OK;
    if (!hess_alloc(&H, I, J, 0)) {
        st = esg_error_set(err, ESG_ENOMEM, "untangle: out of memory");
    } else if (!g || !w.nrm || !w.gr || !w.gn) {
        st = esg_error_set(err, ESG_ENOMEM, "untangle: out of memory");
    } else if ((st = normal_second(p, p->uv, sqrt(area), H.n2, H.buf, H.uvs, err)) == ESG_OK) {
        w.H = &H;
        w.n2 = H.n2;
        (void)energy(&w, g);
        memset(Hd, 0, 4 * nn * nn * sizeof *Hd);
        for (size_t e = 0; e < H.nz; e++)
            Hd[(size_t)H.ti[e] * 2 * nn + (size_t)H.tj[e]] += H.tv[e];
    }
    hess_free(&H);
    free(g);
    free(w.nrm);
    free(w.gr);
    free(w.gn);
    return st;
}

/* ---- the stage ----------------------------------------------------------- */

#define LBFGS_M 12

typedef struct {
    esg_patch_t *p;
    energy_t w;
    size_t n;          /* 2 I J: the variables are every node's (u,v); edge */
                       /* entries never move (their gradient is 0)          */
    double *s, *y, *rho; /* L-BFGS pairs [LBFGS_M][n]                       */
    double *g, *d, *xt, *gt; /* gradient, direction, trial point and gradient */
    double h;          /* mean cell size sqrt(area)                         */
    int lbfgs_its;
    int (*cancel)(void *ctx); /* asked every 64 evaluations; nonzero: stop   */
    void *cancel_ctx;
    unsigned evals;
} stage_t;

/* E at x (every node's uv), with the gradient into g when non-NULL.
   +inf when a trial node leaves the surface's domain; other evaluation
   failures set *st. */
static double eval_at(stage_t *S, const double *x, double *g, esg_status *st, esg_error_t *err)
{
    if (S->cancel && (++S->evals & 63) == 0 && S->cancel(S->cancel_ctx)) {
        *st = esg_error_set(err, ESG_ECANCEL, "cancelled");
        return INFINITY;
    }
    memcpy(S->p->uv, x, S->n * sizeof *x);
    esg_error_t e2 = {0};
    const esg_status s = esg_patch_evaluate(S->p, &e2);
    if (s == ESG_EDOMAIN || s == ESG_EDEGENERATE)
        return INFINITY;
    if (s != ESG_OK) {
        *st = s;
        if (err)
            *err = e2;
        return INFINITY;
    }
    return energy(&S->w, g);
}

static double dotn(const double *a, const double *b, size_t n)
{
    double s = 0;
    for (size_t q = 0; q < n; q++)
        s += a[q] * b[q];
    return s;
}

/* Largest physical node move of the parameter step dx, over the mean cell
   size (first-order: |ru du + rv dv|). */
static double step_measure(const stage_t *S, const double *dx)
{
    double worst = 0;
    for (size_t k = 0; 2 * k < S->n; k++) {
        const double *d = S->p->d18 + ESG_EVAL_STRIDE * k;
        double m[3];
        for (int t = 0; t < 3; t++)
            m[t] = d[ESG_RU + t] * dx[2 * k] + d[ESG_RV + t] * dx[2 * k + 1];
        worst = fmax(worst, sqrt(dot3(m, m)));
    }
    return worst / S->h;
}

/* L-BFGS with backtracking (Armijo) from x, at most maxit iterations;
   stops early when untangled (stop_positive) or when no step decreases
   E any more. Returns E at the final x (S->g holds its gradient). */
static double lbfgs(stage_t *S, double *x, int maxit, int stop_positive, esg_status *st,
                    esg_error_t *err)
{
    const size_t n = S->n;
    double alpha[LBFGS_M];
    double E = eval_at(S, x, S->g, st, err);
    int m = 0, head = 0;
    for (int it = 0; it < maxit && *st == ESG_OK && isfinite(E); it++) {
        if (stop_positive && S->w.jmin > 0)
            break;
        const double gg = dotn(S->g, S->g, n);
        if (!(gg > 0))
            break;
        for (size_t q = 0; q < n; q++)
            S->d[q] = -S->g[q];
        for (int l = 0; l < m; l++) {
            const int s = (head - 1 - l + LBFGS_M) % LBFGS_M;
            alpha[s] = S->rho[s] * dotn(S->s + (size_t)s * n, S->d, n);
            for (size_t q = 0; q < n; q++)
                S->d[q] -= alpha[s] * S->y[(size_t)s * n + q];
        }
        double scale;
        if (m > 0) {
            const int s = (head - 1 + LBFGS_M) % LBFGS_M;
            const double *ys = S->y + (size_t)s * n;
            scale = 1 / (S->rho[s] * dotn(ys, ys, n));
        } else {
            scale = 1e-3 * S->h / sqrt(gg); /* a first step of ~1e-3 cell sizes */
        }
        for (size_t q = 0; q < n; q++)
            S->d[q] *= scale;
        for (int l = m - 1; l >= 0; l--) {
            const int s = (head - 1 - l + LBFGS_M) % LBFGS_M;
            const double beta = S->rho[s] * dotn(S->y + (size_t)s * n, S->d, n);
            for (size_t q = 0; q < n; q++)
                S->d[q] += S->s[(size_t)s * n + q] * (alpha[s] - beta);
        }
        double gd = dotn(S->g, S->d, n);
        if (!(gd < 0)) { /* not a descent direction: restart from steepest descent */
            m = 0;
            const double c = 1e-3 * S->h / sqrt(gg);
            for (size_t q = 0; q < n; q++)
                S->d[q] = -c * S->g[q];
            gd = -c * gg;
        }
        double t = 1, Et = INFINITY;
        int ok = 0;
        for (int ls = 0; ls < 40 && *st == ESG_OK; ls++, t *= 0.5) {
            for (size_t q = 0; q < n; q++)
                S->xt[q] = x[q] + t * S->d[q];
            Et = eval_at(S, S->xt, S->gt, st, err);
            if (isfinite(Et) && Et <= E + 1e-4 * t * gd) {
                ok = 1;
                break;
            }
        }
        if (!ok) {
            if (m == 0)
                break; /* no decrease along steepest descent: done */
            m = 0;
            E = eval_at(S, x, S->g, st, err);
            continue;
        }
        const int s = head;
        for (size_t q = 0; q < n; q++) {
            S->s[(size_t)s * n + q] = S->xt[q] - x[q];
            S->y[(size_t)s * n + q] = S->gt[q] - S->g[q];
        }
        const double sy = dotn(S->s + (size_t)s * n, S->y + (size_t)s * n, n);
        if (sy > 0) {
            S->rho[s] = 1 / sy;
            head = (head + 1) % LBFGS_M;
            if (m < LBFGS_M)
                m++;
        }
        memcpy(x, S->xt, n * sizeof *x);
        memcpy(S->g, S->gt, n * sizeof *x);
        E = Et;
        S->lbfgs_its++;
    }
    /* leave the patch (and jmin) at x */
    if (*st == ESG_OK)
        E = eval_at(S, x, S->g, st, err);
    return E;
}

/* n_uu, n_uv, n_vv of every node at the parameters uv[2 nn] into n2[9 nn]:
   central differences of the analytic n_u, n_v (which need only second
   derivatives of r) over steps of 1e-4 cell sizes, kept in the domain;
   buf holds 4 nn evaluations (72 nn doubles). */
static esg_status normal_second(const esg_patch_t *p, const double *uv, double h, double *n2,
                                double *buf, double *uvs, esg_error_t *err)
{
    const size_t nn = (size_t)p->I * (size_t)p->J;
    double dom[4];
    esg_surface_domain(p->surf, dom);
    for (size_t k = 0; k < nn; k++) {
        const double *d = p->d18 + ESG_EVAL_STRIDE * k;
        const double du = 1e-4 * h / sqrt(dot3(d + ESG_RU, d + ESG_RU));
        const double dv = 1e-4 * h / sqrt(dot3(d + ESG_RV, d + ESG_RV));
        double *q = uvs + 8 * k;
        q[0] = fmin(uv[2 * k] + du, dom[1]);
        q[1] = uv[2 * k + 1];
        q[2] = fmax(uv[2 * k] - du, dom[0]);
        q[3] = uv[2 * k + 1];
        q[4] = uv[2 * k];
        q[5] = fmin(uv[2 * k + 1] + dv, dom[3]);
        q[6] = uv[2 * k];
        q[7] = fmax(uv[2 * k + 1] - dv, dom[2]);
    }
    const esg_status st = esg_surface_eval(p->surf, 4 * nn, uvs, buf, err);
    if (st != ESG_OK)
        return st;
    for (size_t k = 0; k < nn; k++) {
        const double *q = uvs + 8 * k;
        double n[4][3], nu[4][3], nv[4][3];
        for (int m = 0; m < 4; m++)
            normal(buf + ESG_EVAL_STRIDE * (4 * k + (size_t)m), n[m], nu[m], nv[m]);
        const double hu = q[0] - q[2], hv = q[5] - q[7];
        double *o = n2 + 9 * k;
        for (int t = 0; t < 3; t++) {
            o[t] = (nu[0][t] - nu[1][t]) / hu;
            o[3 + t] = 0.5 * ((nv[0][t] - nv[1][t]) / hu + (nu[2][t] - nu[3][t]) / hv);
            o[6 + t] = (nv[2][t] - nv[3][t]) / hv;
        }
    }
    return ESG_OK;
}

/* Newton on the barrier: the analytic Hessian (corner_hessian,
   node_hessian), solved by UMFPACK. A Levenberg shift mu |H_qq| on the
   diagonal makes the step a descent step where the Hessian is indefinite
   (raised tenfold on a failed step, lowered tenfold after a good one);
   backtracking keeps every corner positive. Converged: a full, unshifted
   step that moves no node more than tol cell sizes. Stops early, with the
   patch at x, once every corner is positive when stop_positive. */
static esg_status newton(stage_t *S, double *x, double tol, int max_iter, int stop_positive,
                         esg_untangle_result_t *res, esg_error_t *err)
{
    esg_patch_t *p = S->p;
    const size_t I = (size_t)p->I, J = (size_t)p->J, nn = I * J, n = S->n;
    const size_t nu = 2 * (I - 2) * (J - 2);
    hess_t H;
    const int have = hess_alloc(&H, I, J, 1);
    const long *col = H.col;   /* first unknown of each interior node */
    int32_t *ti = H.ti, *tj = H.tj;
    double *tv = H.tv, *n2 = H.n2;
    double *rhs = malloc(nu * sizeof *rhs), *dx = malloc(nu * sizeof *dx),
           *hd = malloc(nu * sizeof *hd);
    esg_status st = ESG_OK;
    esg_lin_t *L = NULL;
    if (!have || !rhs || !dx || !hd) {
        st = esg_error_set(err, ESG_ENOMEM, "untangle: out of memory (%zu unknowns)", nu);
        goto done;
    }
    if (!(L = esg_lin_new(ESG_LINEAR_DIRECT, (long)nu, err))) {
        st = err ? err->status : ESG_ENOMEM;
        goto done;
    }
    double E = eval_at(S, x, S->g, &st, err), mu = 0;
    for (int it = 0; it < max_iter && st == ESG_OK && isfinite(E); it++) {
        if (stop_positive && S->w.jmin > 0)
            break;
        if (normal_second(p, x, S->h, n2, H.buf, H.uvs, err) != ESG_OK) {
            st = err ? err->status : ESG_EEVAL;
            break;
        }
        H.nz = 0;
        S->w.H = &H;
        S->w.n2 = n2;
        E = eval_at(S, x, S->g, &st, err);
        S->w.H = NULL;
        S->w.n2 = NULL;
        if (st != ESG_OK || !isfinite(E))
            break;
        const size_t nz = H.nz;
        memset(hd, 0, nu * sizeof *hd);
        for (size_t e = 0; e < nz; e++)
            if (ti[e] == tj[e])
                hd[ti[e]] += tv[e];
        for (size_t q = 0; q < nu; q++)
            hd[q] = fabs(hd[q]);
        for (size_t k = 0; k < nn; k++)
            if (col[k] >= 0) {
                rhs[col[k]] = -S->g[2 * k];
                rhs[col[k] + 1] = -S->g[2 * k + 1];
            }
        const double g0 = sqrt(dotn(S->g, S->g, n));
        int ok = 0;
        double t = 1;
        for (int tries = 0; tries < 12 && !ok && st == ESG_OK; tries++) {
            for (size_t q = 0; q < nu; q++) {
                ti[nz + q] = tj[nz + q] = (int32_t)q;
                tv[nz + q] = mu * (hd[q] > 0 ? hd[q] : 1);
            }
            esg_triplets_t T = {nz + nu, ti, tj, tv};
            double ts, tn;
            esg_error_t e2 = {0};
            double gd = 0;
            if (esg_lin_setup(L, &T, &ts, &tn, &e2) == ESG_OK &&
                esg_lin_solve(L, dx, rhs, 0, NULL, &e2) == ESG_OK)
                for (size_t q = 0; q < nu; q++)
                    gd -= rhs[q] * dx[q];
            if (gd < 0) {
                memset(S->d, 0, n * sizeof *S->d);
                for (size_t k = 0; k < nn; k++)
                    if (col[k] >= 0) {
                        S->d[2 * k] = dx[col[k]];
                        S->d[2 * k + 1] = dx[col[k] + 1];
                    }
                t = 1;
                if (mu == 0 && step_measure(S, S->d) < tol) {
                    /* converged: a full step this small is below what E
                       and its gradient resolve, so no test could accept it */
                    for (size_t q = 0; q < n; q++)
                        S->xt[q] = x[q] + S->d[q];
                    E = eval_at(S, S->xt, S->gt, &st, err);
                    ok = isfinite(E);
                    break;
                }
                for (int ls = 0; ls < 8 && st == ESG_OK; ls++, t *= 0.5) {
                    for (size_t q = 0; q < n; q++)
                        S->xt[q] = x[q] + t * S->d[q];
                    const double Et = eval_at(S, S->xt, S->gt, &st, err);
                    if (!isfinite(Et))
                        continue;
                    /* Armijo, or (near the minimum, where E no longer
                       resolves the decrease) a smaller gradient */
                    if (Et <= E + 1e-4 * t * gd ||
                        (fabs(Et - E) <= 1e-12 * fabs(E) && sqrt(dotn(S->gt, S->gt, n)) < g0)) {
                        ok = 1;
                        E = Et;
                        break;
                    }
                }
            }
            if (!ok)
                mu = mu > 0 ? 10 * mu : 1e-4;
        }
        if (!ok || st != ESG_OK)
            break;
        res->newton_its++;
        res->step = t * step_measure(S, S->d);
        memcpy(x, S->xt, n * sizeof *x);
        memcpy(S->g, S->gt, n * sizeof *x);
        if (t == 1 && mu == 0 && res->step < tol) {
            res->converged = 1;
            break;
        }
        mu = mu > 1e-6 ? mu / 10 : 0;
    }
done:
    if (st == ESG_OK)
        (void)eval_at(S, x, S->g, &st, err);
    esg_lin_destroy(&L);
    hess_free(&H);
    free(rhs);
    free(dx);
    free(hd);
    return st;
}

esg_status esg_untangle(esg_patch_t *p, double tol, double size_weight,
                        int (*cancel)(void *ctx), void *cancel_ctx, esg_untangle_result_t *res,
                        esg_error_t *err)
{
    assert(p && res && p->xyz && p->d18 && size_weight >= 0);
    memset(res, 0, sizeof *res);
    esg_quality_t q;
    esg_quality_compute(p, &q);
    res->folded_before = res->folded = q.folded;
    if (q.folded == 0 || p->I < 3 || p->J < 3)
        return ESG_OK;
    /* the barrier is infinite at a collapsed side's zero-Jacobian corners:
       such a patch keeps its elliptic grid (README, known limits) */
    for (int s = 0; s < 4; s++)
        if (p->edge[s].collapsed)
            return ESG_OK;

    const size_t I = (size_t)p->I, J = (size_t)p->J, nn = I * J, n = 2 * nn;
    stage_t S = {.p = p, .n = n, .cancel = cancel, .cancel_ctx = cancel_ctx,
                 .w = {.p = p, .jmin = INFINITY}};
    S.s = malloc(LBFGS_M * n * sizeof *S.s);
    S.y = malloc(LBFGS_M * n * sizeof *S.y);
    S.rho = malloc(LBFGS_M * sizeof *S.rho);
    S.g = malloc(n * sizeof *S.g);
    S.d = malloc(n * sizeof *S.d);
    S.xt = malloc(n * sizeof *S.xt);
    S.gt = malloc(n * sizeof *S.gt);
    S.w.gr = malloc(3 * nn * sizeof *S.w.gr);
    S.w.gn = malloc(3 * nn * sizeof *S.w.gn);
    S.w.nrm = malloc(9 * nn * sizeof *S.w.nrm);
    const size_t ncorner = 4 * (I - 1) * (J - 1);
    double *x = malloc(n * sizeof *x), *x0 = malloc(n * sizeof *x0),
           *J0 = malloc(ncorner * sizeof *J0);
    esg_status st = ESG_OK;
    if (!S.s || !S.y || !S.rho || !S.g || !S.d || !S.xt || !S.gt || !S.w.gr || !S.w.gn || !S.w.nrm || !x ||
        !x0 || !J0) {
        st = esg_error_set(err, ESG_ENOMEM, "untangle: out of memory (%zu nodes)", nn);
        goto done;
    }
    memcpy(x0, p->uv, n * sizeof *x);
    memcpy(x, p->uv, n * sizeof *x);

    /* orientation (the majority, as the folded count has it) and scale */
    double sense = 0, area = 0;
    for (size_t j = 0; j + 1 < J; j++)
        for (size_t i = 0; i + 1 < I; i++) {
            const size_t k = i + I * j;
            double a[3], b[3], ab[3], nrm[3], nu[3], nv[3];
            sub3(p->xyz + 3 * (k + 1), p->xyz + 3 * k, a);
            sub3(p->xyz + 3 * (k + I), p->xyz + 3 * k, b);
            cross3(a, b, ab);
            normal(p->d18 + ESG_EVAL_STRIDE * k, nrm, nu, nv);
            const double c = dot3(nrm, ab);
            sense += c > 0 ? 1 : c < 0 ? -1 : 0;
            area += sqrt(dot3(ab, ab));
        }
    area /= (double)((I - 1) * (J - 1));
    if (!(area > 0))
        goto done; /* a collapsed grid: nothing to scale by */
    S.w.sense = sense < 0 ? -1.0 : 1.0;
    S.w.area = area;
    S.h = sqrt(area);
    /* size targets from the input grid (used from phase 2) */
    if (size_weight > 0) {
        S.w.rec = J0;
        S.w.tau = 1;
        (void)eval_at(&S, x, NULL, &st, err);
        S.w.rec = NULL;
        if (st != ESG_OK)
            goto done;
        /* one target per cell, the mean of its corners' |J|: per-corner
           targets, which a fold makes erratic, stretched T4 41x21 28x
           between neighbours against 12.8x */
        for (size_t c = 0; c < ncorner; c += 4) {
            const double m = 0.25 * (fabs(J0[c]) + fabs(J0[c + 1]) + fabs(J0[c + 2]) +
                                     fabs(J0[c + 3]));
            J0[c] = J0[c + 1] = J0[c + 2] = J0[c + 3] = fmax(m, ESG_UNTANGLE_MIN_TARGET);
        }
        S.w.theta = size_weight;
    }

    /* phase 1: regularized rounds, tau following the worst corner */
    for (int round = 0; round < 200 && st == ESG_OK; round++) {
        S.w.tau = 0;
        (void)eval_at(&S, x, NULL, &st, err);
        if (st != ESG_OK || S.w.jmin > 0)
            break;
        S.w.tau = sqrt(1e-8 + 0.0025 * S.w.jmin * S.w.jmin);
        (void)lbfgs(&S, x, 500, 1, &st, err);
        res->rounds++;
    }
    if (st != ESG_OK)
        goto done;
    S.w.tau = 0;
    (void)eval_at(&S, x, NULL, &st, err);
    if (st != ESG_OK || !(S.w.jmin > 0))
        goto done; /* not untangled: restore below */

    /* phase 2: the barrier, with the size term (untangling without it is
       more robust: measured on T4, a weight of 3 in phase 1 kept every
       fold), L-BFGS towards the minimum, Newton to finish */
    if (size_weight > 0)
        S.w.J0 = J0;
    (void)lbfgs(&S, x, 500, 0, &st, err);
    if (st == ESG_OK)
        st = newton(&S, x, tol, 200, 0, res, err); /* 81x161 T4: 68 iterations */
    if (st == ESG_OK && !res->converged) {
        /* Newton stopped early (indefinite or singular Hessian): more
           L-BFGS, then Newton once more */
        (void)lbfgs(&S, x, 20000, 0, &st, err);
        if (st == ESG_OK)
            st = newton(&S, x, tol, 50, 0, res, err);
    }
    if (st == ESG_OK) {
        (void)eval_at(&S, x, NULL, &st, err);
        res->jmin = S.w.jmin;
    }

done:
    res->lbfgs_its = S.lbfgs_its;
    if (x0) {
        esg_error_t e2 = {0};
        esg_quality_compute(p, &q);
        if (st != ESG_OK || q.folded > 0) {
            /* failed: the input grid back */
            memcpy(p->uv, x0, n * sizeof *x0);
            esg_status s2 = esg_patch_evaluate(p, &e2);
            if (st == ESG_OK && s2 != ESG_OK) {
                st = s2;
                if (err)
                    *err = e2;
            }
            res->folded = res->folded_before;
        } else {
            res->folded = 0;
        }
    }
    free(S.s);
    free(S.y);
    free(S.rho);
    free(S.g);
    free(S.d);
    free(S.xt);
    free(S.gt);
    free(S.w.gr);
    free(S.w.gn);
    free(S.w.nrm);
    free(x);
    free(x0);
    free(J0);
    return st;
}
