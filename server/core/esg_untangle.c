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
} energy_t;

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

/* Newton on the barrier: the Hessian by central differences of the
   analytic gradient, nine colors (i mod 3, j mod 3) times two parameters,
   solved by UMFPACK. A Levenberg shift mu |H_qq| on the diagonal makes the
   step a descent step where the Hessian is indefinite (raised tenfold on a
   failed step, lowered tenfold after a good one); backtracking keeps every
   corner positive. Converged: a full, unshifted step that moves no node
   more than tol cell sizes. */
static esg_status newton(stage_t *S, double *x, double tol, int max_iter,
                         esg_untangle_result_t *res, esg_error_t *err)
{
    esg_patch_t *p = S->p;
    const size_t I = (size_t)p->I, J = (size_t)p->J, nn = I * J, n = S->n;
    const size_t nu = 2 * (I - 2) * (J - 2), cap = nu * 18 + nu;
    long *col = malloc(nn * sizeof *col); /* first unknown of each interior node */
    int32_t *ti = malloc(cap * sizeof *ti), *tj = malloc(cap * sizeof *tj);
    double *tv = malloc(cap * sizeof *tv), *gp = malloc(n * sizeof *gp),
           *gm = malloc(n * sizeof *gm), *rhs = malloc(nu * sizeof *rhs),
           *dx = malloc(nu * sizeof *dx), *del = malloc(n * sizeof *del),
           *hd = malloc(nu * sizeof *hd);
    esg_status st = ESG_OK;
    esg_lin_t *L = NULL;
    if (!col || !ti || !tj || !tv || !gp || !gm || !rhs || !dx || !del || !hd) {
        st = esg_error_set(err, ESG_ENOMEM, "untangle: out of memory (%zu unknowns)", nu);
        goto done;
    }
    for (size_t k = 0, c = 0; k < nn; k++)
        col[k] = on_edge(p, k) ? -1 : (long)(2 * c++);
    if (!(L = esg_lin_new(ESG_LINEAR_DIRECT, (long)nu, err))) {
        st = err ? err->status : ESG_ENOMEM;
        goto done;
    }
    double E = eval_at(S, x, S->g, &st, err), mu = 0;
    for (int it = 0; it < max_iter && st == ESG_OK; it++) {
        /* perturbation per node and parameter: 1e-5 cell sizes in space */
        for (size_t k = 0; k < nn; k++) {
            const double *d = p->d18 + ESG_EVAL_STRIDE * k;
            del[2 * k] = 1e-5 * S->h / sqrt(dot3(d + ESG_RU, d + ESG_RU));
            del[2 * k + 1] = 1e-5 * S->h / sqrt(dot3(d + ESG_RV, d + ESG_RV));
        }
        size_t nz = 0;
        memset(hd, 0, nu * sizeof *hd);
        for (int color = 0; color < 9 && st == ESG_OK; color++)
            for (int c = 0; c < 2 && st == ESG_OK; c++) {
                const size_t ci = (size_t)(color % 3), cj = (size_t)(color / 3);
                memcpy(S->xt, x, n * sizeof *x);
                for (size_t j = 1 + cj; j + 1 < J; j += 3)
                    for (size_t i = 1 + ci; i + 1 < I; i += 3)
                        S->xt[2 * (i + I * j) + c] += del[2 * (i + I * j) + c];
                const double Ep = eval_at(S, S->xt, gp, &st, err);
                for (size_t j = 1 + cj; j + 1 < J; j += 3)
                    for (size_t i = 1 + ci; i + 1 < I; i += 3)
                        S->xt[2 * (i + I * j) + c] -= 2 * del[2 * (i + I * j) + c];
                const double Em = eval_at(S, S->xt, gm, &st, err);
                if (st != ESG_OK || !isfinite(Ep) || !isfinite(Em))
                    goto done; /* a perturbation reaches the barrier: L-BFGS's turn */
                /* node q of this color changes the gradient of the nodes
                   sharing a cell with it, q + (-1..1, -1..1) */
                for (size_t j = 1 + cj; j + 1 < J; j += 3)
                    for (size_t i = 1 + ci; i + 1 < I; i += 3) {
                        const size_t q = i + I * j;
                        for (int dj = -1; dj <= 1; dj++)
                            for (int di = -1; di <= 1; di++) {
                                const size_t k = (size_t)((long)q + di + (long)I * dj);
                                if (col[k] < 0)
                                    continue;
                                for (int r = 0; r < 2; r++) {
                                    ti[nz] = (int32_t)(col[k] + r);
                                    tj[nz] = (int32_t)(col[q] + c);
                                    tv[nz] = (gp[2 * k + r] - gm[2 * k + r]) /
                                             (2 * del[2 * q + c]);
                                    if (ti[nz] == tj[nz])
                                        hd[ti[nz]] = fabs(tv[nz]);
                                    nz++;
                                }
                            }
                    }
            }
        assert(nz + nu <= cap);
        E = eval_at(S, x, S->g, &st, err);
        if (st != ESG_OK)
            break;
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
    free(col);
    free(ti);
    free(tj);
    free(tv);
    free(gp);
    free(gm);
    free(rhs);
    free(dx);
    free(del);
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
        st = newton(&S, x, tol, 200, res, err); /* 81x161 T4: 68 iterations */
    if (st == ESG_OK && !res->converged) {
        /* Newton stopped early (indefinite or singular Hessian): more
           L-BFGS, then Newton once more */
        (void)lbfgs(&S, x, 20000, 0, &st, err);
        if (st == ESG_OK)
            st = newton(&S, x, tol, 50, res, err);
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
