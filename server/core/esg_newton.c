/* esg_newton.c: damped (inexact) Newton on the global system through the
   linear-solver interface (esg_linsolve.h), automatic control
   recomputed until the freeze threshold, and the solve driver (METHOD §5). */
#include "esg_control.h"
#include "esg_linsolve.h"
#include "esg_system_impl.h"
#include "esg_curveside.h"
#include "esg_untangle.h"
#include "esg_vec3.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* Sum of squares of the scaled residual: the line-search merit (over every
   process's rows in a distributed solve). */
static double merit(const esg_system_t *S, const esg_lin_t *L, const double *R)
{
    double s = esg_system_merit(S, R);
    esg_lin_allreduce(L, &s, 1, 0);
    return s;
}

/* The scaled residual (esg_system_scaled_norm) over every process's rows. */
static double snorm(const esg_system_t *S, const esg_lin_t *L, const double *R)
{
    double m = esg_system_scaled_norm(S, R);
    esg_lin_allreduce(L, &m, 1, 1);
    return m;
}

/* One outcome on every process of a distributed solve: a failure on any
   of them is a failure on all (the worst status code; the processes that
   had none say where it happened). */
static esg_status agree(const esg_lin_t *L, esg_status st, esg_error_t *err)
{
    double v = (double)st;
    esg_lin_allreduce(L, &v, 1, 1);
    if (v > 0 && st == ESG_OK)
        st = esg_error_set(err, (esg_status)(int)v, "solve: failed on another process");
    return st;
}

/* A distributed solve (the PETSc backend over its processes): this
   process's part of the system (esg_system_partition), its rows given to
   the solver; the part's sizes into res (finest level). */
static esg_status distribute(esg_system_t *S, esg_lin_t *L, const esg_solve_opts_t *opt,
                             esg_solve_result_t *res, esg_error_t *err)
{
    int rank, size;
    size_t rlo, rhi;
    esg_lin_comm(L, &rank, &size);
    esg_status st = esg_system_partition(S, rank, size, &rlo, &rhi, err);
    if (st != ESG_OK)
        return st;
    esg_lin_set_rows(L, (long)rlo, (long)rhi);
    esg_lin_set_pairs(L, esg_system_pairs(S));
    if (opt->seq_level == 0) {
        res->part_rank = rank;
        res->part_size = size;
        res->part_rows = rhi - rlo;
        esg_system_part_counts(S, &res->part_nodes, &res->part_geometry);
    }
    return ESG_OK;
}

/* The whole grid on every process again (after a distributed step, each
   holds its rows and ghosts): x gathered, every node's geometry. */
static esg_status regather(esg_system_t *S, const esg_lin_t *L, double *x, esg_error_t *err)
{
    esg_status st = esg_lin_allgather(L, x, err);
    if (st != ESG_OK)
        return st;
    esg_system_eval_all(S, 1);
    st = esg_system_set_x(S, x, err);
    esg_system_eval_all(S, 0);
    return agree(L, st, err);
}

static int any_auto(const esg_system_t *S)
{
    for (size_t q = 0; q < S->np; q++)
        if (S->patch[q]->autoctl.enabled)
            return 1;
    return 0;
}

static void update_control(esg_system_t *S)
{
    for (size_t q = 0; q < S->np; q++)
        esg_control_update(S->patch[q]);
}

/* Copy every patch's f and g into (to = 0) or out of (to = 1) buf[2 nnode]. */
static void control_copy(esg_system_t *S, double *buf, int to)
{
    size_t o = 0;
    for (size_t q = 0; q < S->np; q++) {
        esg_patch_t *p = S->patch[q];
        const size_t m = (size_t)p->I * (size_t)p->J;
        if (to) {
            memcpy(p->f, buf + o, m * sizeof *p->f);
            memcpy(p->g, buf + o + m, m * sizeof *p->g);
        } else {
            memcpy(buf + o, p->f, m * sizeof *p->f);
            memcpy(buf + o + m, p->g, m * sizeof *p->g);
        }
        o += 2 * m;
    }
}

/* Control updates with relaxation: the new control is old + omega (F(x) -
   old), F the control functions of the current grid. The fixed point, and
   so the frozen control, is F's whatever omega; omega < 1 only tames an
   update that would throw the grid off (METHOD §4: kappa enters as |kappa
   l|^a, whose slope is unbounded at 0). Returns the largest gap |F - new|
   left by the relaxation. */
static double relax_control(esg_system_t *S, const double *old, const double *Fx, double omega)
{
    double gap = 0;
    size_t o = 0;
    for (size_t q = 0; q < S->np; q++) {
        esg_patch_t *p = S->patch[q];
        const size_t m = (size_t)p->I * (size_t)p->J;
        for (size_t k = 0; k < 2 * m; k++) {
            const double v = old[o + k] + omega * (Fx[o + k] - old[o + k]);
            gap = fmax(gap, fabs(Fx[o + k] - v));
            if (k < m)
                p->f[k] = v;
            else
                p->g[k - m] = v;
        }
        o += 2 * m;
    }
    return gap;
}

/* Anderson acceleration of the control fixed point c = F(x(c)) (depth
   ESG_AA_DEPTH), switched on when plain updates throw the grid off: with
   a < 1, |kappa l|^a has an unbounded slope at 0 and the plain iteration
   can diverge (measured: T5 at 33x33 and 65x33). Only the path changes:
   the frozen control is still F of the final grid. */
#define ESG_AA_DEPTH 5
typedef struct {
    size_t n;                       /* control unknowns (2 nodes)          */
    int m;                          /* pairs stored                        */
    int head;                       /* next slot                           */
    double *dC[ESG_AA_DEPTH];       /* c_{j+1} - c_j                       */
    double *dG[ESG_AA_DEPTH];       /* g_{j+1} - g_j, g = F - c            */
    double *c_prev, *g_prev;        /* last input and its residual         */
    int have_prev;
} anderson_t;

static void anderson_free(anderson_t *A)
{
    for (int j = 0; j < ESG_AA_DEPTH; j++) {
        free(A->dC[j]);
        free(A->dG[j]);
    }
    free(A->c_prev);
    free(A->g_prev);
    memset(A, 0, sizeof *A);
}

static int anderson_init(anderson_t *A, size_t n)
{
    memset(A, 0, sizeof *A);
    A->n = n;
    int ok = (A->c_prev = malloc(n * sizeof(double))) && (A->g_prev = malloc(n * sizeof(double)));
    for (int j = 0; ok && j < ESG_AA_DEPTH; j++)
        ok = (A->dC[j] = malloc(n * sizeof(double))) && (A->dG[j] = malloc(n * sizeof(double)));
    if (!ok)
        anderson_free(A);
    return ok;
}

/* Given the current control c and F = F(x), write the accelerated control
   into out (which may alias F). */
static void anderson_step(anderson_t *A, const double *c, const double *F, double *out)
{
    const size_t n = A->n;
    if (A->have_prev) {   /* record the newest pair */
        double *dc = A->dC[A->head], *dg = A->dG[A->head];
        for (size_t k = 0; k < n; k++) {
            dc[k] = c[k] - A->c_prev[k];
            dg[k] = (F[k] - c[k]) - A->g_prev[k];
        }
        A->head = (A->head + 1) % ESG_AA_DEPTH;
        if (A->m < ESG_AA_DEPTH)
            A->m++;
    }
    for (size_t k = 0; k < n; k++) {
        A->c_prev[k] = c[k];
        A->g_prev[k] = F[k] - c[k];
    }
    A->have_prev = 1;
    const int m = A->m;
    double gamma[ESG_AA_DEPTH] = {0};
    if (m > 0) {
        /* least squares min |g - dG gamma| by the normal equations, with a
           tiny ridge against a rank-deficient history */
        double H[ESG_AA_DEPTH * ESG_AA_DEPTH] = {0}, b[ESG_AA_DEPTH] = {0}, tr = 0;
        for (int i = 0; i < m; i++) {
            for (int j = 0; j <= i; j++) {
                double sum = 0;
                for (size_t k = 0; k < n; k++)
                    sum += A->dG[i][k] * A->dG[j][k];
                H[i * m + j] = H[j * m + i] = sum;
            }
            for (size_t k = 0; k < n; k++)
                b[i] += A->dG[i][k] * A->g_prev[k];
            tr += H[i * m + i];
        }
        for (int i = 0; i < m; i++)
            H[i * m + i] += 1e-10 * tr + 1e-300;
        /* Cholesky */
        int ok = 1;
        for (int j = 0; j < m && ok; j++) {
            double d = H[j * m + j];
            for (int k = 0; k < j; k++)
                d -= H[j * m + k] * H[j * m + k];
            if (!(d > 0)) {
                ok = 0;
                break;
            }
            H[j * m + j] = sqrt(d);
            for (int i = j + 1; i < m; i++) {
                double v = H[i * m + j];
                for (int k = 0; k < j; k++)
                    v -= H[i * m + k] * H[j * m + k];
                H[i * m + j] = v / H[j * m + j];
            }
        }
        if (ok) {
            double y[ESG_AA_DEPTH];
            for (int i = 0; i < m; i++) {
                double v = b[i];
                for (int k = 0; k < i; k++)
                    v -= H[i * m + k] * y[k];
                y[i] = v / H[i * m + i];
            }
            for (int i = m - 1; i >= 0; i--) {
                double v = y[i];
                for (int k = i + 1; k < m; k++)
                    v -= H[k * m + i] * gamma[k];
                gamma[i] = v / H[i * m + i];
            }
        }
    }
    for (size_t k = 0; k < n; k++) {
        double v = c[k] + (F[k] - c[k]);
        for (int j = 0; j < m; j++)
            v -= gamma[j] * (A->dC[j][k] + A->dG[j][k]);
        out[k] = v > 1e-12 ? v : 1e-12;   /* control functions stay > 0 */
    }
}

/* ---- automatic control inside Newton (METHOD §4) ------------------------

   The grid with automatic control solves G(x) = R(x, F(x)) = 0, F the
   control functions of the grid x: the fixed point of METHOD §4. Newton on
   G needs G' = R_x + R_c F_x. R_x (the control held) is the assembled
   Jacobian J0; the control term couples each node to the chords and
   normals of its neighbours and to whole grid lines (the length), so it is
   applied, not assembled: F_x z by central differences of F over
   x +- eps z (two surface evaluations and two control updates), and R_c dc
   exactly, because every residual row is a polynomial of degree two in the
   control values (a central difference in c has no truncation error). The
   Newton step solves G' dx = -G by flexible GMRES preconditioned with J0's
   factors (or its Krylov solve), to a relative tolerance that falls with
   the residual, so the iteration keeps Newton's rate. */

#define CTL_KRYLOV_MAX 40     /* GMRES basis per cycle                       */
#define CTL_KRYLOV_CYCLES 3   /* restarts                                    */
#define CTL_D3_CHUNK 16384    /* nodes per evaluation request of coupled_prepare */

typedef struct {
    size_t n, nctl;           /* unknowns; control values (f, g of every node) */
    int m;                    /* basis size                                  */
    double *V, *Z;            /* [m+1][n] Arnoldi basis, [m][n] preconditioned */
    double *H;                /* [(m+1) m] Hessenberg, column-major           */
    double *cs, *sn, *gam;    /* Givens rotations, rotated residual [m+1]     */
    double *c0, *cp, *cm;     /* [nctl] control: current, at x + eps z, x - eps z */
    double *Rp, *Rm, *w;      /* [n] residuals, work                          */
    double *d18, *xyz;        /* per-patch scratch for the largest patch      */
    double *d3;               /* [12 nodes] ruuu, ruuv, ruvv, rvvv per node    */
                              /* (coupled_prepare), patch by patch            */
    double *ev;               /* [4 CTL_D3_CHUNK 18] their evaluations         */
    double *evuv;             /* [8 CTL_D3_CHUNK]                              */
    size_t nodes;             /* nodes over all patches                        */
    int its;                  /* GMRES iterations of the last solve           */
    int lin_its;              /* the inner (preconditioner) Krylov iterations */
} coupled_t;

static void coupled_free(coupled_t *C)
{
    free(C->V);
    free(C->Z);
    free(C->H);
    free(C->cs);
    free(C->sn);
    free(C->gam);
    free(C->c0);
    free(C->cp);
    free(C->cm);
    free(C->Rp);
    free(C->Rm);
    free(C->w);
    free(C->d18);
    free(C->xyz);
    free(C->d3);
    free(C->ev);
    free(C->evuv);
    memset(C, 0, sizeof *C);
}

static int coupled_init(coupled_t *C, const esg_system_t *S, size_t nctl)
{
    memset(C, 0, sizeof *C);
    const size_t n = S->n;
    size_t big = 0;
    for (size_t q = 0; q < S->np; q++) {
        const size_t m = (size_t)S->patch[q]->I * (size_t)S->patch[q]->J;
        if (m > big)
            big = m;
        C->nodes += m;
    }
    C->n = n;
    C->nctl = nctl;
    /* the basis is the memory: fewer vectors on large systems */
    C->m = n > 1000000 ? 12 : n > 200000 ? 20 : CTL_KRYLOV_MAX;
    const size_t m = (size_t)C->m;
    C->V = malloc((m + 1) * n * sizeof *C->V);
    C->Z = malloc(m * n * sizeof *C->Z);
    C->H = calloc((m + 1) * m, sizeof *C->H);
    C->cs = malloc(m * sizeof *C->cs);
    C->sn = malloc(m * sizeof *C->sn);
    C->gam = malloc((m + 1) * sizeof *C->gam);
    C->c0 = malloc(nctl * sizeof *C->c0);
    C->cp = malloc(nctl * sizeof *C->cp);
    C->cm = malloc(nctl * sizeof *C->cm);
    C->Rp = malloc(n * sizeof *C->Rp);
    C->Rm = malloc(n * sizeof *C->Rm);
    C->w = malloc(n * sizeof *C->w);
    C->d18 = malloc(18 * big * sizeof *C->d18);
    C->xyz = malloc(3 * big * sizeof *C->xyz);
    C->d3 = calloc(12 * C->nodes, sizeof *C->d3);
    C->ev = malloc(4 * CTL_D3_CHUNK * 18 * sizeof *C->ev);
    C->evuv = malloc(8 * CTL_D3_CHUNK * sizeof *C->evuv);
    if (!C->V || !C->Z || !C->H || !C->cs || !C->sn || !C->gam || !C->c0 || !C->cp || !C->cm ||
        !C->Rp || !C->Rm || !C->w || !C->d18 || !C->xyz || !C->d3 ||
        !C->ev || !C->evuv) {
        coupled_free(C);
        return 0;
    }
    return 1;
}

/* The third derivatives ruuu, ruuv, ruvv, rvvv of every node at the
   patches' current grid, into C->d3: central differences of the analytic
   second derivatives over 1e-4 of a cell (kept in the domain), in one
   evaluation request per CTL_D3_CHUNK nodes. They are what the curvature's
   dependence on its own node needs beyond the 18 doubles of a point. */
static esg_status coupled_prepare(esg_system_t *S, coupled_t *C, esg_error_t *err)
{
    size_t o = 0;
    for (size_t q = 0; q < S->np; q++) {
        const esg_patch_t *p = S->patch[q];
        const size_t m = (size_t)p->I * (size_t)p->J;
        double dom[4];
        esg_surface_domain(p->surf, dom);
        for (size_t k0 = 0; k0 < m; k0 += CTL_D3_CHUNK) {
            const size_t nk = m - k0 < CTL_D3_CHUNK ? m - k0 : CTL_D3_CHUNK;
            for (size_t t = 0; t < nk; t++) {
                const size_t k = k0 + t;
                const double *d = p->d18 + 18 * k, u = p->uv[2 * k], v = p->uv[2 * k + 1];
                const double du = 1e-4 * S->h / fmax(sqrt(dot3(d + ESG_RU, d + ESG_RU)), 1e-300);
                const double dv = 1e-4 * S->h / fmax(sqrt(dot3(d + ESG_RV, d + ESG_RV)), 1e-300);
                double *e = C->evuv + 8 * t;
                e[0] = fmin(u + du, dom[1]), e[1] = v;
                e[2] = fmax(u - du, dom[0]), e[3] = v;
                e[4] = u, e[5] = fmin(v + dv, dom[3]);
                e[6] = u, e[7] = fmax(v - dv, dom[2]);
            }
            esg_status st = esg_surface_eval(p->surf, 4 * nk, C->evuv, C->ev, err);
            if (st != ESG_OK)
                return st;
            for (size_t t = 0; t < nk; t++) {
                const double *e = C->evuv + 8 * t, *a = C->ev + 72 * t;
                const double hu = e[0] - e[2], hv = e[5] - e[7];
                double *d3 = C->d3 + 12 * (o + k0 + t);
                for (int x = 0; x < 3; x++) {
                    /* d/du of ruu, ruv; d/dv of ruv, rvv (ruuv, ruvv averaged) */
                    const double uuu = (a[ESG_RUU + x] - a[18 + ESG_RUU + x]) / hu;
                    const double uuv1 = (a[ESG_RUV + x] - a[18 + ESG_RUV + x]) / hu;
                    const double uvv1 = (a[36 + ESG_RUV + x] - a[54 + ESG_RUV + x]) / hv;
                    const double uuv2 = (a[36 + ESG_RUU + x] - a[54 + ESG_RUU + x]) / hv;
                    const double uvv2 = (a[ESG_RVV + x] - a[18 + ESG_RVV + x]) / hu;
                    const double vvv = (a[36 + ESG_RVV + x] - a[54 + ESG_RVV + x]) / hv;
                    d3[x] = uuu;
                    d3[3 + x] = 0.5 * (uuv1 + uuv2);
                    d3[6 + x] = 0.5 * (uvv1 + uvv2);
                    d3[9 + x] = vvv;
                }
            }
        }
        o += m;
    }
    return ESG_OK;
}

/* F at the grid x + t z, linearized: every node's r and its derivatives
   moved by t (D r) z from the patches' current data and C->d3, into
   c[nctl] (control_copy's layout). Exact to O(t^2) in the data, so a
   central difference in t is F_x z; no surface is evaluated. */
static void control_lin(esg_system_t *S, coupled_t *C, const double *z, double t, double *c)
{
    size_t o = 0, nb = 0;
    for (size_t q = 0; q < S->np; q++) {
        const esg_patch_t *p = S->patch[q];
        const size_t m = (size_t)p->I * (size_t)p->J;
        for (size_t k = 0; k < m; k++) {
            const size_t col = S->col[S->nbase[q] + k];
            const double a = t * z[col], b = t * z[col + 1];
            const double *d = p->d18 + 18 * k, *d3 = C->d3 + 12 * (nb + k);
            double *e = C->d18 + 18 * k;
            /* d/du of (r, ru, rv, ruu, ruv, rvv) and d/dv of the same */
            const double *du[6] = {d + ESG_RU, d + ESG_RUU, d + ESG_RUV, d3, d3 + 3, d3 + 6};
            const double *dv[6] = {d + ESG_RV, d + ESG_RUV, d + ESG_RVV, d3 + 3, d3 + 6, d3 + 9};
            for (int w = 0; w < 6; w++)
                for (int x = 0; x < 3; x++)
                    e[3 * w + x] = d[3 * w + x] + a * du[w][x] + b * dv[w][x];
            memcpy(C->xyz + 3 * k, e, 3 * sizeof(double));
        }
        esg_control_compute(p, C->xyz, C->d18, c + o, c + o + m);
        o += 2 * m;
        nb += m;
    }
}

/* y = G'(x) z: y = J0 z from the triplets T, plus R_c F_x z (above). The
   patches hold x and its control C->c0 on entry and on return. */
static esg_status coupled_apply(esg_system_t *S, coupled_t *C, const esg_triplets_t *T,
                                const double *x, const double *z, double *y, esg_error_t *err)
{
    const size_t n = S->n, nc = C->nctl;
    memset(y, 0, n * sizeof *y);
    for (size_t e = 0; e < T->nz; e++)
        y[T->row[e]] += T->val[e] * z[T->col[e]];   /* y = J0 z */
    double zmax = 0, xmax = 0;
    for (size_t r = 0; r < n; r++) {
        zmax = fmax(zmax, fabs(z[r]));
        xmax = fmax(xmax, fabs(x[r]));
    }
    if (!(zmax > 0))
        return ESG_OK;
    /* small: |kappa l|^a is steep where kappa is small, and a cbrt(eps)
       step (6e-6) missed 1e-2 of the derivative there (T5 33x33) */
    const double eps = 1e-7 * (1 + xmax) / zmax;
    esg_status st = ESG_OK;
    control_lin(S, C, z, eps, C->cp);
    control_lin(S, C, z, -eps, C->cm);
    double dmax = 0, cmax = 0;
    for (size_t k = 0; k < nc; k++) {
        C->cp[k] = (C->cp[k] - C->cm[k]) / (2 * eps);   /* dc = F_x z */
        dmax = fmax(dmax, fabs(C->cp[k]));
        cmax = fmax(cmax, fabs(C->c0[k]));
    }
    if (!(dmax > 0))
        return ESG_OK;
    const double s = 1e-2 * cmax / dmax;
    for (int sign = 1; sign >= -1; sign -= 2) {
        for (size_t k = 0; k < nc; k++)
            C->cm[k] = C->c0[k] + sign * s * C->cp[k];
        control_copy(S, C->cm, 1);
        if ((st = esg_system_eval(S, sign > 0 ? C->Rp : C->Rm, NULL, err)) != ESG_OK)
            break;
    }
    control_copy(S, C->c0, 1);
    if (st != ESG_OK)
        return st;
    for (size_t r = 0; r < n; r++)
        y[r] += (C->Rp[r] - C->Rm[r]) / (2 * s);   /* exact: R is quadratic in c */
    return ESG_OK;
}

/* Solve G'(x) dx = rhs to the relative tolerance eta in the scaled norm
   (rows times S->rscale) by restarted flexible GMRES, right-preconditioned
   by the linear solver L set up on J0 (inner tolerance inner_eta). dx
   starts at 0. Unconverged after every restart, dx is the best iterate
   (the line search judges it). */
static esg_status coupled_solve(esg_system_t *S, coupled_t *C, esg_lin_t *L,
                                const esg_triplets_t *T, const double *x, const double *rhs,
                                double eta, double inner_eta, double *dx, esg_error_t *err)
{
    const size_t n = S->n;
    const int m = C->m;
    const double *D = S->rscale;
    esg_status st = ESG_OK;
    C->its = 0;
    C->lin_its = 0;
    control_copy(S, C->c0, 0);
    memset(dx, 0, n * sizeof *dx);
    double beta0 = 0;
    for (int cycle = 0; cycle < CTL_KRYLOV_CYCLES; cycle++) {
        /* r = D (rhs - G' dx) */
        double *v0 = C->V;
        if (cycle == 0) {
            for (size_t r = 0; r < n; r++)
                v0[r] = D[r] * rhs[r];
        } else {
            if ((st = coupled_apply(S, C, T, x, dx, C->w, err)) != ESG_OK)
                return st;
            for (size_t r = 0; r < n; r++)
                v0[r] = D[r] * (rhs[r] - C->w[r]);
        }
        double beta = 0;
        for (size_t r = 0; r < n; r++)
            beta += v0[r] * v0[r];
        beta = sqrt(beta);
        if (cycle == 0)
            beta0 = beta;
        if (!(beta > eta * beta0) || beta == 0)
            break;
        for (size_t r = 0; r < n; r++)
            v0[r] /= beta;
        memset(C->gam, 0, (size_t)(m + 1) * sizeof *C->gam);
        C->gam[0] = beta;
        int k = 0;
        for (; k < m; k++) {
            double *vk = C->V + (size_t)k * n, *zk = C->Z + (size_t)k * n;
            double *w = C->V + (size_t)(k + 1) * n, *h = C->H + (size_t)k * (size_t)(m + 1);
            for (size_t r = 0; r < n; r++)
                C->w[r] = vk[r] / D[r];
            memset(zk, 0, n * sizeof *zk);
            int lits = 0;
            if ((st = esg_lin_solve(L, zk, C->w, inner_eta, &lits, err)) != ESG_OK)
                return st;
            C->lin_its += lits;
            if ((st = coupled_apply(S, C, T, x, zk, w, err)) != ESG_OK)
                return st;
            C->its++;
            for (size_t r = 0; r < n; r++)
                w[r] *= D[r];
            for (int i = 0; i <= k; i++) {   /* modified Gram-Schmidt */
                const double *vi = C->V + (size_t)i * n;
                double hv = 0;
                for (size_t r = 0; r < n; r++)
                    hv += w[r] * vi[r];
                h[i] = hv;
                for (size_t r = 0; r < n; r++)
                    w[r] -= hv * vi[r];
            }
            double hn = 0;
            for (size_t r = 0; r < n; r++)
                hn += w[r] * w[r];
            hn = sqrt(hn);
            h[k + 1] = hn;
            if (hn > 0)
                for (size_t r = 0; r < n; r++)
                    w[r] /= hn;
            for (int i = 0; i < k; i++) {   /* earlier rotations */
                const double a = C->cs[i] * h[i] + C->sn[i] * h[i + 1];
                h[i + 1] = -C->sn[i] * h[i] + C->cs[i] * h[i + 1];
                h[i] = a;
            }
            const double rr = hypot(h[k], h[k + 1]);
            C->cs[k] = rr > 0 ? h[k] / rr : 1;
            C->sn[k] = rr > 0 ? h[k + 1] / rr : 0;
            h[k] = rr;
            h[k + 1] = 0;
            C->gam[k + 1] = -C->sn[k] * C->gam[k];
            C->gam[k] *= C->cs[k];
            if (fabs(C->gam[k + 1]) <= eta * beta0 || hn == 0) {
                k++;
                break;
            }
        }
        /* y = H^-1 gam (upper triangular k x k), dx += Z y */
        double y[CTL_KRYLOV_MAX];
        for (int i = k - 1; i >= 0; i--) {
            double v = C->gam[i];
            for (int j = i + 1; j < k; j++)
                v -= C->H[(size_t)j * (size_t)(m + 1) + (size_t)i] * y[j];
            const double d = C->H[(size_t)i * (size_t)(m + 1) + (size_t)i];
            y[i] = d != 0 ? v / d : 0;
        }
        for (int j = 0; j < k; j++) {
            const double *zj = C->Z + (size_t)j * n;
            for (size_t r = 0; r < n; r++)
                dx[r] += y[j] * zj[r];
        }
        if (fabs(C->gam[k]) <= eta * beta0)
            break;
    }
    return st;
}

esg_status esg_system_coupled_apply(esg_system_t *S, const double *z, double *y,
                                    esg_error_t *err)
{
    size_t nctl = 0;
    for (size_t q = 0; q < S->np; q++)
        nctl += 2 * (size_t)S->patch[q]->I * (size_t)S->patch[q]->J;
    coupled_t C;
    double *x = malloc(S->n * sizeof *x), *R = malloc(S->n * sizeof *R);
    if (!x || !R || !coupled_init(&C, S, nctl)) {
        free(x);
        free(R);
        return esg_error_set(err, ESG_ENOMEM, "solve: out of memory");
    }
    esg_system_get_x(S, x);
    update_control(S);
    esg_triplets_t T;
    esg_status st = esg_system_eval(S, R, &T, err);
    if (st == ESG_OK)
        st = coupled_prepare(S, &C, err);
    if (st == ESG_OK) {
        control_copy(S, C.c0, 0);
        st = coupled_apply(S, &C, &T, x, z, y, err);
    }
    coupled_free(&C);
    free(x);
    free(R);
    return st;
}

/* Largest node displacement between two position sets, over the patches. */
static double max_move(const esg_system_t *S, const double *xyz_old)
{
    double m = 0;
    size_t o = 0;
    for (size_t q = 0; q < S->np; q++) {
        const esg_patch_t *p = S->patch[q];
        size_t n = (size_t)p->I * (size_t)p->J;
        for (size_t k = 0; k < n; k++) {
            const double *a = p->xyz + 3 * k, *b = xyz_old + o + 3 * k;
            double d = sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) +
                            (a[2] - b[2]) * (a[2] - b[2]));
            if (d > m)
                m = d;
        }
        o += 3 * n;
    }
    return m;
}

void esg_solve_result_free(esg_solve_result_t *res)
{
    if (!res)
        return;
    free(res->hist);
    memset(res, 0, sizeof *res);
}

static esg_status push_hist(esg_solve_result_t *res, const esg_iter_t *it, size_t *cap)
{
    if (res->nhist == *cap) {
        size_t nc = *cap ? 2 * *cap : 16;
        esg_iter_t *h = realloc(res->hist, nc * sizeof *h);
        if (!h)
            return ESG_ENOMEM;
        res->hist = h;
        *cap = nc;
    }
    res->hist[res->nhist++] = *it;
    return ESG_OK;
}

/* The Krylov backend could not set up its preconditioner or meet the
   forcing term: that step is never taken; the direct solver, set up on the
   same matrix T, replaces it for the rest of this level (counted in
   res->lin_fallbacks). */
static esg_status fallback_direct(esg_lin_t **L, size_t n, const esg_triplets_t *T,
                                  esg_iter_t *info, esg_solve_result_t *res, esg_error_t *err)
{
    esg_lin_destroy(L);
    res->lin_fallbacks++;
    if (!(*L = esg_lin_new(ESG_LINEAR_DIRECT, (long)n, err)))
        return err ? err->status : ESG_ENOMEM;
    double ts, tn;
    esg_status st = esg_lin_setup(*L, T, &ts, &tn, err);
    info->t_symbolic += ts;
    info->t_numeric += tn;
    info->forcing = 0;
    res->nnz = esg_lin_nnz(*L);
    return st;
}

/* One level of damped Newton from the patches' current grid. */
static esg_status newton(esg_patch_t *const *patches, size_t np, const esg_shared_t *shared,
                         size_t nshared, const esg_solve_opts_t *opt, esg_progress_fn progress,
                         void *progress_ctx, double t_start, esg_solve_result_t *res,
                         esg_error_t *err)
{
    esg_status st = ESG_OK;
    esg_lin_t *L = NULL;
    size_t hcap = res->nhist, nxyz = 0;
    double *x = NULL, *dx = NULL, *xt = NULL, *R = NULL, *Rt = NULL, *rhs = NULL, *xyz0 = NULL;
    double *c_old = NULL, *c_new = NULL;   /* control before / F(x) after a step */
    anderson_t aa = {0};
    coupled_t cpl = {0};
    int accel = 0;                          /* Anderson on (after an unstable update) */
    int dist = 0;                           /* rows split over processes (PETSc) */
    size_t nctl = 0;
    esg_system_t *S = esg_system_new(patches, np, shared, nshared, opt, err);
    if (!S)
        return err ? err->status : ESG_EINVAL;
    const size_t n = S->n;
    for (size_t q = 0; q < np; q++)
        nxyz += 3 * (size_t)patches[q]->I * (size_t)patches[q]->J;
    x = malloc(n * sizeof *x);
    dx = malloc(n * sizeof *dx);
    xt = malloc(n * sizeof *xt);
    R = malloc(n * sizeof *R);
    Rt = malloc(n * sizeof *Rt);
    rhs = malloc(n * sizeof *rhs);
    xyz0 = malloc(nxyz * sizeof *xyz0);
    if (!x || !dx || !xt || !R || !Rt || !rhs || !xyz0) {
        st = esg_error_set(err, ESG_ENOMEM, "solve: out of memory for %zu unknowns", n);
        goto done;
    }
    res->unknowns = n;
    const int autoctl = any_auto(S) && !opt->edges_only;
    /* control inside Newton; not in a distributed solve, whose processes
       hold only their rows of the Jacobian (the lagged updates then) */
    const int coupled = autoctl && opt->control_coupled && opt->linear != ESG_LINEAR_PETSC;
    esg_linear kind = opt->linear;
    if (kind == ESG_LINEAR_AUTO) {
        /* with automatic control every step is solved to 1e-9 while the
           control is recomputed (below), and GMRES lost to UMFPACK about 3x
           at every size measured (monkey saddle 129^2 to 513^2, make
           bench-petsc; at 1025^2 UMFPACK's peak was 8.1 GB): Krylov from
           16 times the threshold there, where the factors outgrow memory */
        const size_t from = opt->krylov_min_unknowns * (autoctl ? 16 : 1);
        kind = esg_lin_available(ESG_LINEAR_KRYLOV) && n >= from ? ESG_LINEAR_KRYLOV
                                                                 : ESG_LINEAR_DIRECT;
    }
    if (!(L = esg_lin_new(kind, (long)n, err))) {
        st = err ? err->status : ESG_EINVAL;
        goto done;
    }
    int krylov = kind == ESG_LINEAR_KRYLOV;
    /* PETSc: the rows split over its processes; exact Newton and chord
       steps as with the direct solver (each solve to 1e-12; the backend
       falls back to LU by itself), so that the iterates are the direct
       path's (T4 has several roots; inexact steps found another one) */
    dist = kind == ESG_LINEAR_PETSC;
    const int inexact = krylov;
    if (dist && (st = distribute(S, L, opt, res, err)) != ESG_OK)
        goto done;
    if (dist) {
        size_t nblk;
        const size_t *blk = esg_system_blocks(S, &nblk);
        esg_lin_set_blocks(L, blk, nblk);  /* intersection nodes (esg_linsolve.h) */
    }
    if (inexact) {
        size_t nblk;
        const size_t *blk = esg_system_blocks(S, &nblk);
        esg_lin_set_scale(L, S->rscale);   /* rtol in the merit's norm */
        esg_lin_set_blocks(L, blk, nblk);  /* intersection nodes (esg_linsolve.h) */
        esg_lin_set_max_iter(L, opt->krylov_max_iter);
    }
    if (opt->seq_level == 0)
        res->linear = kind;
    double eta = 0.1, merit_prev = 0;   /* Eisenstat-Walker forcing (choice 2) */
    esg_system_get_x(S, x);

    int frozen = !autoctl || coupled;   /* coupled: the control is F(x) throughout */
    double omega = 1.0, ctl_gap = 0, best_unfrozen = 0;
    int it_best_age = 0;
    if (autoctl) {
        size_t nn = 0;
        for (size_t q = 0; q < np; q++)
            nn += 2 * (size_t)patches[q]->I * (size_t)patches[q]->J;
        nctl = nn;
        c_old = malloc(nn * sizeof *c_old);
        c_new = malloc(nn * sizeof *c_new);
        if (!c_old || !c_new || (coupled && !coupled_init(&cpl, S, nn))) {
            st = esg_error_set(err, ESG_ENOMEM, "solve: out of memory for the control");
            goto done;
        }
    }
    if (autoctl)
        update_control(S);
    else
        for (size_t q = 0; q < np; q++) {
            esg_patch_t *p = patches[q];
            size_t m = (size_t)p->I * (size_t)p->J;
            memcpy(p->f, p->fman, m * sizeof *p->f);
            memcpy(p->g, p->gman, m * sizeof *p->g);
        }

    esg_triplets_t T;
    double t0 = now();
    if ((st = agree(L, esg_system_eval(S, R, NULL, err), err)) != ESG_OK)
        goto done;
    double t_res = now() - t0, t_eval = 0;
    double resid = snorm(S, L, R);
    if (opt->seq_level == 0)
        res->residual0 = resid;
    res->residual = resid;
    if (!frozen && resid < opt->freeze_tol)
        frozen = 1;   /* a start already within freeze_tol (a warm re-solve) */
    int have_factor = 0, force_factor = 0, it = 0, stalls = 0;

    for (;;) {
        if (esg_test_residual(resid, opt->tol) && frozen) {
            res->converged = 1;
            break;
        }
        if (it >= opt->max_iter) {
            st = esg_error_set(err, ESG_ENOCONV,
                               "solve: no convergence in %d iterations (scaled residual %.3g, "
                               "tolerance %.3g)",
                               opt->max_iter, resid, opt->tol);
            break;
        }
        /* frozen: the control was held for this step (never when coupled) */
        esg_iter_t info = {.iter = it + 1, .frozen = frozen && !coupled, .level = opt->seq_level};
        info.t_assemble = t_res;
        info.t_eval = t_eval;
        info.chord = opt->chord && !inexact && have_factor && !force_factor && frozen &&
                     resid < opt->chord_tol;
        if (!info.chord) {
            t0 = now();
            if ((st = agree(L, esg_system_eval(S, R, &T, err), err)) != ESG_OK)
                break;
            info.t_assemble += now() - t0;
            if (dist && opt->seq_level == 0)
                res->part_triplets = T.nz;
            st = esg_lin_setup(L, &T, &info.t_symbolic, &info.t_numeric, err);
            if (st == ESG_ENOCONV && krylov) {
                krylov = 0;
                st = fallback_direct(&L, n, &T, &info, res, err);
            }
            if (st == ESG_OK && coupled) {
                const double tp = now();
                st = coupled_prepare(S, &cpl, err);   /* third derivatives at x */
                info.t_eval += now() - tp;
            }
            if (st != ESG_OK)
                break;
            have_factor = 1;
            if (opt->seq_level == 0)
                res->factorizations++;
            res->nnz = esg_lin_nnz(L);
        }
        force_factor = 0;
        t0 = now();
        for (size_t r = 0; r < n; r++)
            rhs[r] = -R[r];
        if (inexact) {
            /* Eisenstat-Walker choice 2: eta = 0.9 (|F_k| / |F_k-1|)^2, with
               the safeguard 0.9 eta_prev^2 and bounds [1e-12, 0.01] (0.5
               stagnates on examples/t5-manual, strong manual control; 0.1
               converges there to another solution, 0.14 away); while
               automatic control is recomputed the step is solved to 1e-9:
               the control differentiates the grid twice, so the error an
               inexact step leaves comes back amplified (T5 129^2: eta
               1e-3 stalls at 1e-6, 1e-6 takes 23 iterations, 1e-9 19 as
               the direct solver) */
            const double m = sqrt(merit(S, L, R));
            if (merit_prev > 0) {
                double e = 0.9 * (m / merit_prev) * (m / merit_prev), sg = 0.9 * eta * eta;
                eta = sg > 0.1 && sg > e ? sg : e;
            }
            eta = fmin(0.01, fmax(1e-12, eta));
            if (!frozen)
                eta = fmin(eta, 1e-9);
            merit_prev = m;
            info.forcing = eta;
            memset(dx, 0, n * sizeof *dx);
        }
        /* coupled: G' dx = -G to a tolerance below the residual (Newton's rate) */
        const double eta_c = fmax(1e-12, fmin(1e-2, 0.05 * resid));
        if (coupled)
            st = coupled_solve(S, &cpl, L, &T, x, rhs, eta_c, krylov ? eta : 0, dx, err);
        else
            st = esg_lin_solve(L, dx, rhs, eta, &info.lin_its, err);
        if (st == ESG_ENOCONV && krylov) {
            krylov = 0;
            if ((st = fallback_direct(&L, n, &T, &info, res, err)) == ESG_OK)
                st = coupled ? coupled_solve(S, &cpl, L, &T, x, rhs, eta_c, 0, dx, err)
                             : esg_lin_solve(L, dx, rhs, 0, NULL, err);
        }
        if (coupled) {
            info.ctl_its = cpl.its;
            info.lin_its = cpl.lin_its;
            if (opt->seq_level == 0)
                res->ctl_its += cpl.its;
        }
        if (st != ESG_OK)
            break;
        if (opt->seq_level == 0)
            res->lin_its += info.lin_its;
        info.t_solve = now() - t0;

        size_t o = 0;
        for (size_t q = 0; q < np; q++) {
            size_t m = 3 * (size_t)patches[q]->I * (size_t)patches[q]->J;
            memcpy(xyz0 + o, patches[q]->xyz, m * sizeof *xyz0);
            o += m;
        }
        /* backtracking on the residual (control functions held fixed); a
           chord step gets one full trial and must contract 10x */
        const double phi0 = merit(S, L, R);
        double lambda = 1.0;
        int accepted = 0;
        t_eval = 0;
        const int maxbt = info.chord ? 0 : opt->max_backtrack;
        for (int bt = 0; bt <= maxbt; bt++, lambda *= 0.5) {
            for (size_t r = 0; r < n; r++)
                xt[r] = x[r] + lambda * dx[r];
            esg_system_clamp(S, xt);
            t0 = now();
            esg_status est = agree(L, esg_system_set_x(S, xt, err), err);
            t_eval += now() - t0;
            if (est == ESG_EDEGENERATE)
                continue;               /* a trial on a singular point: shorter step */
            if (est != ESG_OK) {
                st = est;
                goto done;
            }
            if (coupled)
                update_control(S);
            t0 = now();
            est = agree(L, esg_system_eval(S, Rt, NULL, err), err);
            info.t_assemble += now() - t0;
            if (est == ESG_EEVAL)
                continue;
            if (est != ESG_OK) {
                st = est;
                goto done;
            }
            double phi = merit(S, L, Rt);
            if (info.chord) {
                accepted = phi <= 1e-2 * phi0;
                break;
            }
            if (phi <= (1.0 - 1e-4 * lambda) * phi0 || phi == 0.0 || bt == maxbt) {
                accepted = 1;
                break;
            }
        }
        /* steps cut below 2^-10 of the Newton step, or taken without a
           decrease, eight times running: stagnation */
        stalls = accepted && !info.chord && lambda < 1.0 / 1024 ? stalls + 1 : 0;
        if (stalls >= 8) {
            /* a stationary point of the merit that is not a solution: going on
               cannot help, and saying so beats max_iter useless iterations */
            st = esg_error_set(err, ESG_ENOCONV,
                               "solve: Newton stagnated at a scaled residual of %.3g after %d "
                               "iterations (eight steps running cut below 1/1024 of the Newton "
                               "step): the equations may have no solution near this grid "
                               "(strong control functions, or edge curves too sharp for the "
                               "node count)",
                               resid, it);
            esg_error_t ignore = {0};
            if (esg_system_set_x(S, x, &ignore) == ESG_OK && coupled)   /* the last iterate */
                update_control(S);
            goto done;
        }
        if (!accepted && info.chord) {
            /* the old factorization no longer contracts: back, and refactor */
            t0 = now();
            if ((st = agree(L, esg_system_set_x(S, x, err), err)) != ESG_OK)
                break;
            if (coupled)
                update_control(S);
            t_eval += now() - t0;
            force_factor = 1;
            continue;
        }
        if (!accepted) {
            st = esg_error_set(err, ESG_ENOCONV,
                               "solve: line search found no valid step at iteration %d",
                               it + 1);
            goto done;
        }
        it++;
        info.t_eval += t_eval;
        memcpy(x, xt, n * sizeof *x);
        info.lambda = lambda;
        info.step = max_move(S, xyz0) / S->h;
        esg_lin_allreduce(L, &info.step, 1, 1);

        /* the next residual; control recomputed until frozen */
        t0 = now();
        if (!frozen) {
            /* F(x); relaxed while the full update would raise the residual
               above both the last one and this step's (old-control) one */
            const double r_step = snorm(S, L, Rt), r_last = resid;
            /* the control functions come from the whole grid (esg_control.h) */
            if (dist && (st = regather(S, L, x, err)) != ESG_OK)
                break;
            control_copy(S, c_old, 0);
            update_control(S);
            control_copy(S, c_new, 0);
            if (accel) {
                double *gap_ref = malloc(nctl * sizeof *gap_ref);
                if (!gap_ref) {
                    st = esg_error_set(err, ESG_ENOMEM, "solve: out of memory for the control");
                    break;
                }
                memcpy(gap_ref, c_new, nctl * sizeof *gap_ref);
                anderson_step(&aa, c_old, gap_ref, c_new);   /* c_new: accelerated */
                free(gap_ref);
            }
            omega = 1.0;
            for (;;) {
                ctl_gap = relax_control(S, c_old, c_new, omega);
                if ((st = agree(L, esg_system_eval(S, R, NULL, err), err)) != ESG_OK)
                    break;
                const double r = snorm(S, L, R);
                if (r <= fmax(r_last, 4 * r_step) || omega <= 1.0 / 64)
                    break;
                if (!accel && omega == 1.0) {
                    /* the plain update throws the grid off: accelerate from now on */
                    if (!anderson_init(&aa, nctl)) {
                        st = esg_error_set(err, ESG_ENOMEM, "solve: out of memory for the control");
                        break;
                    }
                    accel = 1;
                    res->control_accelerated = 1;
                }
                omega *= 0.5;
                res->control_relaxations++;
            }
            if (st != ESG_OK)
                break;
            if (accel) {   /* the gap to F(x), not to the accelerated value */
                double gap = 0;
                control_copy(S, c_old, 0);
                update_control(S);
                control_copy(S, c_new, 0);
                control_copy(S, c_old, 1);
                for (size_t k = 0; k < nctl; k++)
                    gap = fmax(gap, fabs(c_new[k] - c_old[k]));
                ctl_gap = gap;
            }
            info.omega = omega;
        } else {
            double *tmp = R;
            R = Rt;
            Rt = tmp;
        }
        t_res = now() - t0;
        t_eval = 0;
        resid = snorm(S, L, R);
        if (!frozen && resid < opt->freeze_tol && ctl_gap < opt->freeze_tol)
            frozen = 1;   /* METHOD §4: freeze on the residual, not an iteration count */
        if (!frozen) {
            /* the grid-control iteration can stall short of freeze_tol (|kappa
               l|^a is not smooth at 0): when the residual has not halved in
               ten iterations and is small, freeze there rather than fail, and
               say so in the result (parameterization independence then holds
               only to about that residual) */
            if (best_unfrozen == 0 || resid < 0.5 * best_unfrozen) {
                best_unfrozen = resid;
                it_best_age = 0;
            } else {
                it_best_age++;
            }
            if (it_best_age >= 10 && resid < 1e-4) {
                frozen = 1;
                res->forced_freeze = resid;
                res->forced_freeze_level = opt->seq_level;
            }
        }
        info.residual = resid;
        info.elapsed = now() - t_start;
        if (opt->seq_level == 0) {
            res->iterations = it;
            res->residual = resid;
        } else {
            res->coarse_iterations++;
        }
        res->t_eval += info.t_eval;
        res->t_assemble += info.t_assemble;
        res->t_symbolic += info.t_symbolic;
        res->t_numeric += info.t_numeric;
        res->t_solve += info.t_solve;
        if (push_hist(res, &info, &hcap) != ESG_OK) {
            st = esg_error_set(err, ESG_ENOMEM, "solve: out of memory for the history");
            break;
        }
        if (progress && progress(progress_ctx, &info)) {
            st = esg_error_set(err, ESG_ECANCEL, "solve: cancelled at iteration %d", it);
            break;
        }
    }
done:
    if (dist && S && x && L && (st == ESG_OK || st == ESG_ENOCONV)) {
        /* the whole grid in every process's patches (the caller's) */
        esg_error_t e2 = {0};
        esg_status sg = regather(S, L, x, st == ESG_OK ? err : &e2);
        if (st == ESG_OK)
            st = sg;
    }
    anderson_free(&aa);
    coupled_free(&cpl);
    free(c_old);
    free(c_new);
    if (L)
        res->lin_fallbacks += esg_lin_fallbacks(L);   /* PETSc's own switches to LU */
    esg_lin_destroy(&L);
    free(x);
    free(dx);
    free(xt);
    free(R);
    free(Rt);
    free(rhs);
    free(xyz0);
    esg_system_destroy(&S);
    return st;
}

#define ESG_COARSE_TOL 1e-6   /* scaled residual a coarse sequencing level stops at */

/* Grid sequencing: can every patch be halved (odd node counts, coarse dims
   >= 9), and is the system big enough to pay for it? */
static int can_coarsen(esg_patch_t *const *patches, size_t np, size_t nshared,
                       const esg_solve_opts_t *opt)
{
    size_t nodes = 0;
    (void)nshared;   /* halving keeps equal node counts on both sides of a shared edge */
    if (opt->edges_only)
        return 0;
    for (size_t q = 0; q < np; q++) {
        const esg_patch_t *p = patches[q];
        if ((p->I - 1) % 2 || (p->J - 1) % 2 || (p->I - 1) / 2 + 1 < 9 ||
            (p->J - 1) / 2 + 1 < 9 || !esg_curveside_can_coarsen(p))
            return 0;
        nodes += (size_t)p->I * (size_t)p->J;
    }
    if (opt->sequencing == 0)
        return 0;
    return opt->sequencing == 1 || nodes >= opt->seq_min_nodes;
}

/* The coarse copy of patch p: every other node, the same surface, edges and
   control settings, and every other node of the intersection edges' other
   parameters. */
static esg_patch_t *coarsen(const esg_patch_t *p, esg_error_t *err)
{
    const int I = (p->I - 1) / 2 + 1, J = (p->J - 1) / 2 + 1;
    esg_patch_t *c = esg_patch_new(p->name, p->surf, I, J, err);
    if (!c)
        return NULL;
    memcpy(c->edge, p->edge, sizeof c->edge);
    c->autoctl = p->autoctl;
    memcpy(c->corner_guess, p->corner_guess, sizeof c->corner_guess);
    for (int j = 0; j < J; j++)
        for (int i = 0; i < I; i++) {
            size_t kc = (size_t)i + (size_t)I * j, kf = (size_t)(2 * i) + (size_t)p->I * (2 * j);
            c->fman[kc] = c->f[kc] = p->fman[kf];
            c->gman[kc] = c->g[kc] = p->gman[kf];
            c->uv[2 * kc] = p->uv[2 * kf];
            c->uv[2 * kc + 1] = p->uv[2 * kf + 1];
        }
    for (int s = 0; s < 4; s++) {
        if (!p->uv2[s])
            continue;
        const int nc = esg_patch_side_nodes(c, s);
        c->uv2[s] = malloc(2 * (size_t)nc * sizeof(double));
        c->d2[s] = malloc(18 * (size_t)nc * sizeof(double));
        if (!c->uv2[s] || !c->d2[s]) {
            esg_error_set(err, ESG_ENOMEM, "solve: out of memory for a coarse level");
            esg_patch_destroy(&c);
            return NULL;
        }
        for (int t = 0; t < nc; t++) {
            c->uv2[s][2 * t] = p->uv2[s][4 * t];
            c->uv2[s][2 * t + 1] = p->uv2[s][4 * t + 1];
        }
    }
    memcpy(c->chain, p->chain, sizeof c->chain);
    if (esg_curveside_coarsen(c, p, err) != ESG_OK || esg_patch_evaluate(c, err) != ESG_OK)
        esg_patch_destroy(&c);
    return c;
}

/* Value at fine index t (0 .. 2(nc-1)) of data given at the nc coarse
   points v[0], v[stride], ...: copied at even t, 4-point cubic at odd t
   (quadratic next to the ends; linear when nc = 2). */
static double interp_mid(const double *v, size_t stride, int nc, int t)
{
    const int a = t / 2;
    if (!(t & 1))
        return v[(size_t)a * stride];
#define V(k) v[(size_t)(k) * stride]
    if (nc < 3)
        return 0.5 * (V(a) + V(a + 1));
    if (a == 0)
        return (3 * V(0) + 6 * V(1) - V(2)) / 8;
    if (a + 1 == nc - 1)
        return (3 * V(nc - 1) + 6 * V(nc - 2) - V(nc - 3)) / 8;
    return (-V(a - 1) + 9 * V(a) + 9 * V(a + 1) - V(a + 2)) / 16;
#undef V
}

static void clamp2(const esg_surface_t *s, double *uv, size_t n)
{
    double d[4];
    esg_surface_domain(s, d);
    for (size_t k = 0; k < n; k++) {
        uv[2 * k] = fmin(fmax(uv[2 * k], d[0]), d[1]);
        uv[2 * k + 1] = fmin(fmax(uv[2 * k + 1], d[2]), d[3]);
    }
}

/* Prolong a coarse solution onto the fine patch: coarse nodes are copied,
   the others interpolated in parameter space by tensor-product cubics in
   index space (so that the finest level starts within O(h^4) of its
   solution where the grid is smooth), clamped to the domains. */
static esg_status prolong(esg_patch_t *p, const esg_patch_t *c, esg_error_t *err)
{
    const int I = p->I, J = p->J, Ic = c->I, Jc = c->J;
    double *row = malloc(2 * (size_t)I * (size_t)Jc * sizeof *row);
    if (!row)
        return esg_error_set(err, ESG_ENOMEM, "solve: out of memory for prolongation");
    /* along i on every coarse row, then along j */
    for (int jc = 0; jc < Jc; jc++)
        for (int i = 0; i < I; i++)
            for (int q = 0; q < 2; q++)
                row[2 * ((size_t)i + (size_t)I * jc) + q] =
                    interp_mid(c->uv + 2 * (size_t)Ic * jc + q, 2, Ic, i);
    for (int j = 0; j < J; j++)
        for (int i = 0; i < I; i++)
            for (int q = 0; q < 2; q++)
                p->uv[2 * ((size_t)i + (size_t)I * j) + q] =
                    interp_mid(row + 2 * (size_t)i + q, 2 * (size_t)I, Jc, j);
    free(row);
    clamp2(p->surf, p->uv, (size_t)I * (size_t)J);
    for (int s = 0; s < 4; s++) {
        if (!p->uv2[s] || !c->uv2[s])
            continue;
        const int n = esg_patch_side_nodes(p, s), nc = esg_patch_side_nodes(c, s);
        for (int t = 0; t < n; t++)
            for (int q = 0; q < 2; q++)
                p->uv2[s][2 * t + q] = interp_mid(c->uv2[s] + q, 2, nc, t);
        clamp2(p->edge[s].other, p->uv2[s], (size_t)n);
    }
    esg_curveside_prolong(p, c);
    return esg_patch_evaluate(p, err);
}

static esg_status solve_level(esg_patch_t *const *patches, size_t np, const esg_shared_t *shared,
                              size_t nshared, const esg_solve_opts_t *opt,
                              esg_progress_fn progress, void *progress_ctx, double t_start,
                              esg_solve_result_t *res, esg_error_t *err)
{
    if (can_coarsen(patches, np, nshared, opt)) {
        esg_patch_t **coarse = calloc(np, sizeof *coarse);
        esg_status st = coarse ? ESG_OK : esg_error_set(err, ESG_ENOMEM, "solve: out of memory");
        for (size_t q = 0; st == ESG_OK && q < np; q++)
            if (!(coarse[q] = coarsen(patches[q], err)))
                st = err ? err->status : ESG_ENOMEM;
        if (st == ESG_OK) {
            esg_solve_opts_t copt = *opt;
            copt.seq_level = opt->seq_level + 1;
            copt.sequencing = 1;
            /* a coarse level is only the next level's start: its
               discretization differs from the finer one's by far more than
               1e-6, so it need not be solved further (the finest level
               decides the answer, to opt->tol) */
            copt.tol = fmax(opt->tol, ESG_COARSE_TOL);
            copt.freeze_tol = fmax(opt->freeze_tol, ESG_COARSE_TOL);
            st = solve_level(coarse, np, shared, nshared, &copt, progress, progress_ctx, t_start,
                             res, err);
            if (st == ESG_ENOCONV || st == ESG_ESINGULAR || st == ESG_EDEGENERATE) {
                /* a coarse level that cannot be solved does not doom the fine one:
                   start this level from its own initial grid instead */
                res->seq_abandoned++;
                if (res->abandoned_level == 0 || copt.seq_level < res->abandoned_level) {
                    /* say which level stopped, where, and why */
                    res->abandoned_level = copt.seq_level;
                    res->abandoned_residual = NAN;
                    for (size_t k = res->nhist; k-- > 0;)
                        if (res->hist[k].level == copt.seq_level) {
                            res->abandoned_residual = res->hist[k].residual;
                            break;
                        }
                    const char *why = err ? err->msg : esg_strerror(st);
                    const size_t l = strlen(why) < sizeof res->abandoned_why
                                         ? strlen(why)
                                         : sizeof res->abandoned_why - 1;
                    memcpy(res->abandoned_why, why, l);
                    res->abandoned_why[l] = 0;
                }
                st = ESG_OK;
                if (err)
                    memset(err, 0, sizeof *err);
            } else {
                for (size_t q = 0; st == ESG_OK && q < np; q++)
                    st = prolong(patches[q], coarse[q], err);
            }
        }
        for (size_t q = 0; coarse && q < np; q++)
            esg_patch_destroy(&coarse[q]);
        free(coarse);
        if (st != ESG_OK)
            return st;
        res->converged = 0;
    }
    if (opt->seq_level + 1 > res->levels)
        res->levels = opt->seq_level + 1;
    return newton(patches, np, shared, nshared, opt, progress, progress_ctx, t_start, res, err);
}

/* The untangling stage asks the caller's progress callback whether to go
   on, with the last iteration's record marked as a check-in. */
typedef struct {
    esg_progress_fn fn;
    void *ctx;
    esg_iter_t it;
    double t_start;
} checkin_t;

static int untangle_checkin(void *ctx)
{
    checkin_t *c = ctx;
    c->it.elapsed = now() - c->t_start;
    return c->fn(c->ctx, &c->it);
}

/* The untangling stage (esg_untangle.h) on every converged patch that
   still has folded cells; edge nodes, and so shared edges, stay put. */
static esg_status untangle_all(esg_patch_t *const *patches, size_t np,
                               const esg_solve_opts_t *opt, esg_progress_fn progress,
                               void *progress_ctx, double t_start, esg_solve_result_t *res,
                               esg_error_t *err)
{
    const double t0 = now();
    checkin_t chk = {progress, progress_ctx, {0}, t_start};
    if (res->nhist > 0)
        chk.it = res->hist[res->nhist - 1];
    chk.it.untangle = 1;
    esg_status st = ESG_OK;
    res->untangle_converged = 1;
    for (size_t q = 0; q < np && st == ESG_OK; q++) {
        esg_untangle_result_t u;
        st = esg_untangle(patches[q], opt->tol, opt->untangle_size,
                          progress ? untangle_checkin : NULL, &chk, &u, err);
        if (st != ESG_OK) {
            esg_error_prefix(err, "untangle patch '%s': ", patches[q]->name);
            break;
        }
        if (u.folded_before == 0)
            continue;
        res->untangled++;
        res->folded_elliptic += u.folded_before;
        res->folded_untangled += u.folded;
        res->untangle_its += u.lbfgs_its + u.newton_its;
        res->untangle_converged &= u.converged && u.folded == 0;
    }
    if (res->untangled == 0)
        res->untangle_converged = 0;
    res->t_untangle = now() - t0;
    return st;
}

esg_status esg_solve(esg_patch_t *const *patches, size_t np, const esg_shared_t *shared,
                     size_t nshared, const esg_solve_opts_t *opt_in, esg_progress_fn progress,
                     void *progress_ctx, esg_solve_result_t *res, esg_error_t *err)
{
    esg_solve_opts_t opt;
    if (opt_in)
        opt = *opt_in;
    else
        esg_solve_opts_default(&opt);
    opt.seq_level = 0;
    memset(res, 0, sizeof *res);
    if (!(opt.tol > 0) || opt.max_iter < 0 || opt.max_backtrack < 0 || !(opt.freeze_tol >= 0) ||
        !(opt.chord_tol >= 0) || opt.sequencing < -1 || opt.sequencing > 1 ||
        !(opt.untangle_size >= 0) || !isfinite(opt.untangle_size))
        return esg_error_set(err, ESG_EINVAL, "solve: bad solver options");
    const double t_start = now();
    esg_status st = ESG_OK;
    int elliptic = 0;
    for (size_t q = 0; q < np; q++)
        elliptic |= patches[q]->elliptic_edges;
    if (elliptic) {
        /* the thesis' robust start: edges by the 1-D elliptic equation in
           physical space with the interior held, then TFI inside them */
        esg_solve_opts_t eopt = opt;
        eopt.edges_only = 1;
        eopt.sequencing = 0;
        esg_solve_result_t eres;
        memset(&eres, 0, sizeof eres);
        st = newton(patches, np, shared, nshared, &eopt, NULL, NULL, t_start, &eres, err);
        esg_solve_result_free(&eres);
        for (size_t q = 0; st == ESG_OK && q < np; q++)
            if (patches[q]->elliptic_edges)
                st = esg_patch_fill_interior(patches[q], err);
        if (st != ESG_OK)
            esg_error_prefix(err, "elliptic edges: ");
    }
    if (st == ESG_OK)
        st = solve_level(patches, np, shared, nshared, &opt, progress, progress_ctx, t_start,
                         res, err);
    if (st == ESG_OK && res->converged && opt.untangle && opt.space == ESG_SPACE_PHYSICAL)
        st = untangle_all(patches, np, &opt, progress, progress_ctx, t_start, res, err);
    res->t_total = now() - t_start;
    return st;
}
