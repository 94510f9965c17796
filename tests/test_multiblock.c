/* test_multiblock.c: intersection edges, shared edges and one global Newton
   system over several patches (issue 4), against known answers. */
#include "esg_builtin.h"
#include "esg_intersect.h"
#include "esg_patch.h"
#include "esg_quality.h"
#include "esg_solve.h"
#include "esg_untangle.h"

#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static esg_surface_t *builtin(const char *name, const char *as, const esg_param_t *par,
                              size_t np)
{
    esg_error_t err = {0};
    esg_surface_t *s = NULL;
    ck_assert_msg(esg_builtin_new(name, as, par, np, &s, &err) == ESG_OK, "%s", err.msg);
    return s;
}

/* The plane through o spanned by a and b, parameters in [lo,hi]^2. */
static esg_surface_t *plane(const char *as, const double o[3], const double a[3],
                            const double b[3], double lo, double hi)
{
    esg_param_t par[13] = {{"ox", o[0]}, {"oy", o[1]}, {"oz", o[2]}, {"ax", a[0]},
                           {"ay", a[1]}, {"az", a[2]}, {"bx", b[0]}, {"by", b[1]},
                           {"bz", b[2]}, {"umin", lo}, {"umax", hi}, {"vmin", lo},
                           {"vmax", hi}};
    return builtin("plane", as, par, 13);
}

static esg_edge_t uline(double c) { return (esg_edge_t){.kind = ESG_EDGE_ULINE, .value = c}; }
static esg_edge_t vline(double d) { return (esg_edge_t){.kind = ESG_EDGE_VLINE, .value = d}; }
static esg_edge_t cut(const esg_surface_t *o) { return (esg_edge_t){.kind = ESG_EDGE_INTERSECT, .other = o}; }

static esg_solve_result_t solve_n(esg_patch_t **p, size_t np, const esg_shared_t *sh,
                                  size_t nsh)
{
    esg_solve_result_t res;
    esg_error_t err = {0};
    esg_status st = esg_solve(p, np, sh, nsh, NULL, NULL, NULL, &res, &err);
    ck_assert_msg(st == ESG_OK, "solve: %s", err.msg);
    ck_assert(res.converged);
    return res;
}

static double dist3(const double *a, const double *b)
{
    return sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) +
                (a[2] - b[2]) * (a[2] - b[2]));
}

/* T1's patch: the polar parameterization of the plane, its four edges the
   intersections with the planes x = 0.1, x = 1, y = 0.1, y = 1. */
typedef struct {
    esg_surface_t *polar, *cut[4];
    esg_patch_t *p;
} t1_t;

static t1_t t1_make(int I, int J, int elliptic_edges)
{
    t1_t t;
    const double ey[3] = {0, 1, 0}, ez[3] = {0, 0, 1}, ex[3] = {1, 0, 0};
    t.polar = builtin("polar_plane", NULL, NULL, 0);
    t.cut[0] = plane("x0", (double[3]){0.1, 0, 0}, ey, ez, -3, 3);
    t.cut[1] = plane("x1", (double[3]){1, 0, 0}, ey, ez, -3, 3);
    t.cut[2] = plane("y0", (double[3]){0, 0.1, 0}, ex, ez, -3, 3);
    t.cut[3] = plane("y1", (double[3]){0, 1, 0}, ex, ez, -3, 3);
    esg_error_t err = {0};
    t.p = esg_patch_new("t1", t.polar, I, J, &err);
    ck_assert_msg(t.p, "%s", err.msg);
    for (int s = 0; s < 4; s++)
        t.p->edge[s] = cut(t.cut[s]);
    t.p->elliptic_edges = elliptic_edges;
    ck_assert_msg(esg_patch_init_tfi(t.p, &err) == ESG_OK, "%s", err.msg);
    return t;
}

static void t1_free(t1_t *t)
{
    esg_patch_destroy(&t->p);
    for (int s = 0; s < 4; s++)
        esg_surface_destroy(&t->cut[s]);
    esg_surface_destroy(&t->polar);
}

/* Largest distance of T1's nodes from the uniform grid of [0.1, 1]^2. */
static double t1_error(const esg_patch_t *p)
{
    double e = 0;
    for (int j = 0; j < p->J; j++)
        for (int i = 0; i < p->I; i++) {
            const double *r = p->xyz + 3 * (i + p->I * j);
            e = fmax(e, fmax(fabs(r[0] - (0.1 + 0.9 * i / (p->I - 1))),
                             fabs(r[1] - (0.1 + 0.9 * j / (p->J - 1)))));
        }
    return e;
}

/* T1: the polar parameterization of the plane with four intersection edges
   (the planes x = 0.1, x = 1, y = 0.1, y = 1) converges to the uniform grid
   of [0.1, 1]^2. */
START_TEST(t1_polar_plane)
{
    t1_t t = t1_make(21, 17, 0);
    const double e0 = t1_error(t.p);
    esg_solve_result_t res = solve_n(&t.p, 1, NULL, 0);
    const double e = t1_error(t.p);
    printf("T1: %d iterations, max node error %.3g (TFI %.3g)\n", res.iterations, e, e0);
    ck_assert_double_gt(e0, 1e-2);
    ck_assert_double_lt(e, 1e-10);
    esg_solve_result_free(&res);
    t1_free(&t);
}
END_TEST


#include "jacobian_harness.h"

static double jacobian_error(esg_patch_t **p, size_t np, const esg_shared_t *sh, size_t nsh)
{
    return jacobian_error_in(p, np, sh, nsh, ESG_SPACE_PHYSICAL);
}

/* ---- T4: the wavy intersection edge ----------------------------------- */

typedef struct {
    esg_surface_t *saddle, *wavy;
    esg_patch_t *p;
} t4_t;

static t4_t t4_make(int I, int J, int orthogonal)
{
    t4_t t;
    esg_param_t dom[1] = {{"umax", 6}};   /* the curve reaches u = 4.6 */
    t.saddle = builtin("saddle", NULL, dom, 1);
    t.wavy = builtin("wavy_plane", NULL, NULL, 0);
    esg_error_t err = {0};
    t.p = esg_patch_new("t4", t.saddle, I, J, &err);
    ck_assert_msg(t.p, "%s", err.msg);
    t.p->edge[ESG_IMIN] = uline(-3);
    t.p->edge[ESG_IMAX] = cut(t.wavy);
    t.p->edge[ESG_JMIN] = vline(-1);
    t.p->edge[ESG_JMAX] = vline(1);
    t.p->edge[ESG_IMAX].orthogonal = orthogonal;
    ck_assert_msg(esg_patch_init_tfi(t.p, &err) == ESG_OK, "%s", err.msg);
    return t;
}

static void t4_free(t4_t *t)
{
    esg_patch_destroy(&t->p);
    esg_surface_destroy(&t->wavy);
    esg_surface_destroy(&t->saddle);
}

/* Largest |r1 - r2| over T4's imax nodes: on both surfaces. */
static double t4_edge_gap(const esg_patch_t *p)
{
    double worst = 0;
    for (int j = 0; j < p->J; j++)
        worst = fmax(worst, dist3(p->xyz + 3 * esg_patch_side_node(p, ESG_IMAX, j, 0),
                                  p->d2[ESG_IMAX] + 18 * (size_t)j));
    return worst;
}

/* T4: the TFI grid folds; the solve converges with every edge node on both
   surfaces, and the converged grid has no folded cell. The finite-
   difference elliptic grid itself still folds here (README, known
   limits): with untangling off it does, and the untangling stage
   (esg_untangle.h) is what removes the folds, holding every edge node. */
START_TEST(t4_wavy_edge)
{
    t4_t t = t4_make(41, 21, 0), raw = t4_make(41, 21, 0);
    esg_quality_t q0, q1, qr;
    esg_quality_compute(t.p, &q0);
    esg_solve_result_t res = solve_n(&t.p, 1, NULL, 0);
    esg_quality_compute(t.p, &q1);
    esg_solve_opts_t opt;
    esg_solve_opts_default(&opt);
    opt.untangle = 0;
    esg_solve_result_t rr;
    esg_error_t err = {0};
    ck_assert_msg(esg_solve(&raw.p, 1, NULL, 0, &opt, NULL, NULL, &rr, &err) == ESG_OK, "%s",
                  err.msg);
    esg_quality_compute(raw.p, &qr);
    /* the same without the size term: fold-free too, but a fan of large
       cells spans the valley (README, known limits) */
    t4_t shape = t4_make(41, 21, 0);
    opt.untangle = 1;
    opt.untangle_size = 0;
    esg_solve_result_t rs;
    ck_assert_msg(esg_solve(&shape.p, 1, NULL, 0, &opt, NULL, NULL, &rs, &err) == ESG_OK, "%s",
                  err.msg);
    esg_quality_t qs;
    esg_quality_compute(shape.p, &qs);
    /* the edges are the elliptic solve's: untangling moved no edge node */
    double moved = 0;
    for (int s = 0; s < 4; s++)
        for (int k = 0; k < esg_patch_side_nodes(t.p, s); k++) {
            const size_t n = esg_patch_side_node(t.p, s, k, 0);
            moved = fmax(moved, dist3(t.p->xyz + 3 * n, raw.p->xyz + 3 * n));
        }
    const double worst = t4_edge_gap(t.p);
    printf("T4: TFI %zu folded cells; elliptic grid %zu folded in %d iterations; untangled "
           "%zu -> %zu in %d iterations (%.3f s, converged %d); edge nodes |r1 - r2| <= %.3g, "
           "moved by the stage <= %.3g\n",
           q0.folded, qr.folded, res.iterations, res.folded_elliptic, q1.folded,
           res.untangle_its, res.t_untangle, res.untangle_converged, worst, moved);
    ck_assert_uint_gt(q0.folded, 0);
    ck_assert_uint_eq(q1.folded, 0);
    ck_assert_int_eq(res.untangled, 1);
    ck_assert_uint_eq(res.folded_elliptic, qr.folded);
    ck_assert_uint_gt(qr.folded, 0);
    ck_assert_uint_eq(res.folded_untangled, 0);
    ck_assert(res.untangle_converged);
    ck_assert_int_eq(rr.untangled, 0);
    ck_assert_double_lt(worst, 1e-12);
    ck_assert_double_eq(moved, 0);
    printf("T4 largest cell area: untangled %.3g, elliptic (folded) %.3g, untangled without "
           "the size term %.3g (%zu folded)\n",
           q1.area_max, qr.area_max, qs.area_max, qs.folded);
    ck_assert_uint_eq(qs.folded, 0);
    ck_assert_double_le(q1.area_max, qr.area_max);
    ck_assert_double_lt(4 * q1.area_max, qs.area_max);
    esg_solve_result_free(&res);
    esg_solve_result_free(&rr);
    esg_solve_result_free(&rs);
    t4_free(&t);
    t4_free(&raw);
    t4_free(&shape);
}
END_TEST

/* Worst relative difference between the barrier energy's analytic
   gradient and central differences (step h in u and v) at four interior
   nodes across p. */
static double barrier_gradient_error(esg_patch_t *p, double tau, double target, double h)
{
    esg_error_t err = {0};
    const size_t n = 2 * (size_t)p->I * (size_t)p->J, nc = 4 * (size_t)(p->I - 1) * (p->J - 1);
    double *g = malloc(n * sizeof *g), *J0 = malloc(nc * sizeof *J0);
    for (size_t c = 0; c < nc; c++)
        J0[c] = target * (1 + 0.5 * sin((double)c)); /* a varied size target */
    const double *T = target > 0 ? J0 : NULL, th = target > 0 ? 1 : 0;
    ck_assert(isfinite(esg_barrier_energy(p, 1, 0.05, tau, T, th, g, NULL)));
    /* edge nodes carry no gradient */
    ck_assert(g[0] == 0 && g[2 * (size_t)(p->I - 1) + 1] == 0);
    const double at[4][2] = {{0.15, 0.25}, {0.5, 0.5}, {0.8, 0.7}, {0.95, 0.9}};
    double worst = 0;
    for (int m = 0; m < 4; m++)
        for (int c = 0; c < 2; c++) {
            const int i = 1 + (int)(at[m][0] * (p->I - 3)), j = 1 + (int)(at[m][1] * (p->J - 3));
            const size_t k = (size_t)(i + p->I * j);
            const double x0 = p->uv[2 * k + c];
            p->uv[2 * k + c] = x0 + h;
            ck_assert_msg(esg_patch_evaluate(p, &err) == ESG_OK, "%s", err.msg);
            const double Ep = esg_barrier_energy(p, 1, 0.05, tau, T, th, NULL, NULL);
            p->uv[2 * k + c] = x0 - h;
            ck_assert_msg(esg_patch_evaluate(p, &err) == ESG_OK, "%s", err.msg);
            const double Em = esg_barrier_energy(p, 1, 0.05, tau, T, th, NULL, NULL);
            p->uv[2 * k + c] = x0;
            ck_assert_msg(esg_patch_evaluate(p, &err) == ESG_OK, "%s", err.msg);
            const double fd = (Ep - Em) / (2 * h);
            worst = fmax(worst, fabs(fd - g[2 * k + c]) / fmax(1, fabs(fd)));
        }
    free(g);
    free(J0);
    return worst;
}

/* The barrier energy's analytic gradient against central differences: on
   T4's folded TFI grid with the regularization (tau > 0; the saddle's
   normals vary, so their derivatives count) and the size term, and with
   the pure barrier, with and without the size term, on T1's converged grid
   moved off its minimum by a smooth displacement. */
START_TEST(barrier_gradient)
{
    t4_t t = t4_make(41, 21, 0);
    const double e4 = barrier_gradient_error(t.p, 0.1, 0.5, 1e-5);
    t1_t p = t1_make(21, 17, 0);
    esg_solve_result_t res = solve_n(&p.p, 1, NULL, 0);
    for (int j = 1; j + 1 < p.p->J; j++)
        for (int i = 1; i + 1 < p.p->I; i++) {
            const size_t k = (size_t)(i + p.p->I * j);
            p.p->uv[2 * k] += 0.01 * sin(0.3 * i + 0.7 * j);
            p.p->uv[2 * k + 1] += 0.005 * cos(0.5 * i - 0.2 * j);
        }
    esg_error_t err = {0};
    ck_assert_msg(esg_patch_evaluate(p.p, &err) == ESG_OK, "%s", err.msg);
    const double e1 = barrier_gradient_error(p.p, 0, 0, 1e-6),
                 e1s = barrier_gradient_error(p.p, 0, 0.7, 1e-6);
    printf("barrier gradient against central differences: T4 TFI (tau = 0.1, size term) "
           "%.3g; T1 moved (tau = 0) %.3g, with the size term %.3g\n",
           e4, e1, e1s);
    ck_assert_double_lt(e4, 1e-5);
    ck_assert_double_lt(e1, 1e-6);
    ck_assert_double_lt(e1s, 1e-6);
    esg_solve_result_free(&res);
    t1_free(&p);
    t4_free(&t);
}
END_TEST

/* Worst difference between the analytic Hessian (esg_barrier_hessian) and
   central differences of the analytic gradient, relative to the largest
   entry, over the columns of four interior nodes. */
static double barrier_hessian_error(esg_patch_t *p, double tau, double target, double h)
{
    esg_error_t err = {0};
    const size_t n = 2 * (size_t)p->I * (size_t)p->J, nc = 4 * (size_t)(p->I - 1) * (p->J - 1);
    double *H = malloc(n * n * sizeof *H), *gp = malloc(n * sizeof *gp), *gm = malloc(n * sizeof *gm),
           *J0 = malloc(nc * sizeof *J0);
    ck_assert(H && gp && gm && J0);
    for (size_t c = 0; c < nc; c++)
        J0[c] = target * (1 + 0.5 * sin((double)c));
    const double *T = target > 0 ? J0 : NULL, th = target > 0 ? 1 : 0;
    ck_assert_msg(esg_barrier_hessian(p, 1, 0.05, tau, T, th, H, &err) == ESG_OK, "%s", err.msg);
    double big = 0;
    for (size_t q = 0; q < n * n; q++)
        big = fmax(big, fabs(H[q]));
    const double at[4][2] = {{0.15, 0.25}, {0.5, 0.5}, {0.8, 0.7}, {0.95, 0.9}};
    double worst = 0;
    for (int m = 0; m < 4; m++)
        for (int c = 0; c < 2; c++) {
            const int i = 1 + (int)(at[m][0] * (p->I - 3)), j = 1 + (int)(at[m][1] * (p->J - 3));
            const size_t k = (size_t)(i + p->I * j), col = 2 * k + (size_t)c;
            const double x0 = p->uv[col];
            p->uv[col] = x0 + h;
            ck_assert_msg(esg_patch_evaluate(p, &err) == ESG_OK, "%s", err.msg);
            esg_barrier_energy(p, 1, 0.05, tau, T, th, gp, NULL);
            p->uv[col] = x0 - h;
            ck_assert_msg(esg_patch_evaluate(p, &err) == ESG_OK, "%s", err.msg);
            esg_barrier_energy(p, 1, 0.05, tau, T, th, gm, NULL);
            p->uv[col] = x0;
            ck_assert_msg(esg_patch_evaluate(p, &err) == ESG_OK, "%s", err.msg);
            for (size_t r = 0; r < n; r++)
                worst = fmax(worst, fabs((gp[r] - gm[r]) / (2 * h) - H[r * n + col]) / big);
        }
    free(H);
    free(gp);
    free(gm);
    free(J0);
    return worst;
}

/* The analytic Hessian of the stage's Newton against central differences
   of the analytic gradient: T4's folded TFI grid, regularized, with the
   size term (curved normals), and the pure barrier on T1's moved grid. */
START_TEST(barrier_hessian)
{
    t4_t t = t4_make(13, 9, 0);
    const double e4 = barrier_hessian_error(t.p, 0.1, 0.5, 1e-6);
    t1_t p = t1_make(11, 9, 0);
    esg_solve_result_t res = solve_n(&p.p, 1, NULL, 0);
    for (int j = 1; j + 1 < p.p->J; j++)
        for (int i = 1; i + 1 < p.p->I; i++) {
            const size_t k = (size_t)(i + p.p->I * j);
            p.p->uv[2 * k] += 0.01 * sin(0.3 * i + 0.7 * j);
            p.p->uv[2 * k + 1] += 0.005 * cos(0.5 * i - 0.2 * j);
        }
    esg_error_t err = {0};
    ck_assert_msg(esg_patch_evaluate(p.p, &err) == ESG_OK, "%s", err.msg);
    const double e1 = barrier_hessian_error(p.p, 0, 0.7, 1e-7);
    printf("barrier Hessian against central differences of the gradient: T4 TFI (tau = 0.1, "
           "size term) %.3g; T1 moved (tau = 0, size term) %.3g\n",
           e4, e1);
    ck_assert_double_lt(e4, 1e-6);
    ck_assert_double_lt(e1, 1e-6);
    esg_solve_result_free(&res);
    t1_free(&p);
    t4_free(&t);
}
END_TEST

/* Fold T1's converged grid by hand: interior nodes pushed across their
   neighbours (polar (u, v) = (radius, angle): three outwards past the
   next ring, one past its angular neighbour). */
static void t1_fold(esg_patch_t *p)
{
    const int pushed[4][2] = {{5, 5}, {10, 8}, {15, 12}, {7, 12}};
    for (int m = 0; m < 4; m++) {
        const size_t k = (size_t)(pushed[m][0] + p->I * pushed[m][1]);
        p->uv[2 * k + (m < 3 ? 0 : 1)] += m < 3 ? 0.12 : 0.08;
    }
    esg_error_t err = {0};
    ck_assert_msg(esg_patch_evaluate(p, &err) == ESG_OK, "%s", err.msg);
}

/* The untangling stage has an exact answer where the grid equations have
   one, without the size term: T1's uniform grid of [0.1, 1]^2 (polar
   parameterization, edges on the cutting planes) is the minimizer of
   Ivanenko's functional too, every corner a right angle. Folded by hand
   and untangled, the uniform grid must come back. With the size term
   (targets from the folded grid) the fold is undone too, and no edge node
   moves either way. */
START_TEST(untangle_exact)
{
    t1_t t = t1_make(21, 17, 0);
    esg_solve_result_t res = solve_n(&t.p, 1, NULL, 0);
    ck_assert_int_eq(res.untangled, 0); /* no fold: the stage did not run */
    esg_solve_result_free(&res);
    const size_t n = 2 * (size_t)t.p->I * (size_t)t.p->J;
    double *uv = malloc(n * sizeof *uv);
    memcpy(uv, t.p->uv, n * sizeof *uv);
    for (int pass = 0; pass < 2; pass++) {
        memcpy(t.p->uv, uv, n * sizeof *uv);
        t1_fold(t.p);
        esg_quality_t q;
        esg_quality_compute(t.p, &q);
        esg_untangle_result_t u;
        esg_error_t err = {0};
        ck_assert_msg(esg_untangle(t.p, 1e-10, pass, NULL, NULL, &u, &err) == ESG_OK, "%s",
                      err.msg);
        double moved = 0;
        for (int s = 0; s < 4; s++)
            for (int k = 0; k < esg_patch_side_nodes(t.p, s); k++) {
                const size_t m = esg_patch_side_node(t.p, s, k, 0);
                moved = fmax(moved, fabs(t.p->uv[2 * m] - uv[2 * m]) +
                                        fabs(t.p->uv[2 * m + 1] - uv[2 * m + 1]));
            }
        const double e = t1_error(t.p);
        printf("untangle T1 (size weight %d): %zu folded -> %zu, %d rounds, %d L-BFGS + %d "
               "Newton iterations, step %.3g; max node error %.3g, edge nodes moved %.3g\n",
               pass, u.folded_before, u.folded, u.rounds, u.lbfgs_its, u.newton_its, u.step, e,
               moved);
        ck_assert_uint_gt(q.folded, 0);
        ck_assert_uint_eq(u.folded_before, q.folded);
        ck_assert_uint_eq(u.folded, 0);
        ck_assert(u.converged);
        ck_assert_double_eq(moved, 0);
        if (pass == 0)
            ck_assert_double_lt(e, 1e-10);
    }
    free(uv);
    t1_free(&t);
}
END_TEST

/* Progress callback: counts Newton iterations and untangling check-ins,
   and cancels at check-in number *ctx (0: never). */
typedef struct {
    int iters, checkins, cancel_at;
} checkins_t;

static int count_checkins(void *ctx, const esg_iter_t *it)
{
    checkins_t *c = ctx;
    if (!it->untangle) {
        c->iters++;
        return 0;
    }
    ck_assert_int_eq(it->iter, c->iters); /* the check-in repeats the last iteration */
    c->checkins++;
    return c->cancel_at > 0 && c->checkins >= c->cancel_at;
}

/* The untangling stage asks the progress callback whether to go on (so a
   daemon's solve timeout and cancel reach it): cancelled at its third
   check-in, the solve returns ESG_ECANCEL with the elliptic grid, folds
   and all; left alone, it checks in and finishes. */
START_TEST(untangle_cancel)
{
    esg_solve_opts_t opt;
    esg_solve_opts_default(&opt);
    for (int pass = 0; pass < 2; pass++) {
        t4_t t = t4_make(41, 21, 0);
        checkins_t c = {0, 0, pass == 0 ? 3 : 0};
        esg_solve_result_t res;
        esg_error_t err = {0};
        const esg_status st = esg_solve(&t.p, 1, NULL, 0, &opt, count_checkins, &c, &res, &err);
        esg_quality_t q;
        esg_quality_compute(t.p, &q);
        printf("untangle %s: %d iterations, %d check-ins, status %s, %zu folded (%s)\n",
               pass == 0 ? "cancelled" : "left alone", c.iters, c.checkins,
               esg_strerror(st), q.folded, err.msg);
        ck_assert_int_eq(c.iters, res.iterations);
        if (pass == 0) {
            ck_assert_int_eq(st, ESG_ECANCEL);
            ck_assert_int_eq(c.checkins, 3);
            ck_assert_uint_eq(q.folded, 28);
            ck_assert_ptr_nonnull(strstr(err.msg, "untangle"));
        } else {
            ck_assert_int_eq(st, ESG_OK);
            ck_assert_int_gt(c.checkins, 3);
            ck_assert_uint_eq(q.folded, 0);
        }
        esg_solve_result_free(&res);
        t4_free(&t);
    }
}
END_TEST

/* The untangled grid does not depend on the parameterization where the
   minimum is unique: the monkey saddle in (u, v) and through
   u = (p+p^3)/2, v = (3q+q^3)/4, each converged (f = g = 1), then folded
   by hand at different nodes, in its own parameters. Untangled with
   Ivanenko's functional alone (no size targets, which would come from
   the two different folded grids), both must reach the same grid. */
START_TEST(untangle_parameterization)
{
    const char *names[2] = {"monkey_saddle", "monkey_saddle_reparam"};
    esg_surface_t *surf[2];
    esg_patch_t *p[2];
    esg_error_t err = {0};
    size_t folded[2];
    esg_untangle_result_t u[2];
    for (int m = 0; m < 2; m++) {
        surf[m] = builtin(names[m], NULL, NULL, 0);
        p[m] = esg_patch_new("saddle", surf[m], 21, 21, &err);
        ck_assert_msg(p[m], "%s", err.msg);
        p[m]->edge[ESG_IMIN] = uline(-1);
        p[m]->edge[ESG_IMAX] = uline(1);
        p[m]->edge[ESG_JMIN] = vline(-1);
        p[m]->edge[ESG_JMAX] = vline(1);
        ck_assert_msg(esg_patch_init_tfi(p[m], &err) == ESG_OK, "%s", err.msg);
        esg_solve_result_t res = solve_n(&p[m], 1, NULL, 0);
        esg_solve_result_free(&res);
        /* fold: push nodes past a neighbour, different ones in each */
        const int at[2][3][2] = {{{4, 4}, {10, 12}, {15, 6}}, {{6, 14}, {12, 9}, {16, 16}}};
        for (int k = 0; k < 3; k++) {
            const size_t n = (size_t)(at[m][k][0] + 21 * at[m][k][1]);
            p[m]->uv[2 * n + (k & 1)] += 0.15;
        }
        ck_assert_msg(esg_patch_evaluate(p[m], &err) == ESG_OK, "%s", err.msg);
        esg_quality_t q;
        esg_quality_compute(p[m], &q);
        folded[m] = q.folded;
        ck_assert_msg(esg_untangle(p[m], 1e-12, 0, NULL, NULL, &u[m], &err) == ESG_OK, "%s",
                      err.msg);
    }
    const double d = esg_grid_distance(p[0], p[1]);
    printf("untangle, two parameterizations of the monkey saddle: %zu and %zu folded -> %zu "
           "and %zu (%d and %d Newton iterations); grids %.3g apart\n",
           folded[0], folded[1], u[0].folded, u[1].folded, u[0].newton_its, u[1].newton_its, d);
    ck_assert(folded[0] > 0 && folded[1] > 0);
    ck_assert(u[0].folded == 0 && u[1].folded == 0);
    ck_assert(u[0].converged && u[1].converged);
    ck_assert_double_lt(d, 1e-9);
    for (int m = 0; m < 2; m++) {
        esg_patch_destroy(&p[m]);
        esg_surface_destroy(&surf[m]);
    }
}
END_TEST

/* A fold that no interior node can undo (an edge node pulled inside, so
   that its cell's corner there is reflex whatever the interior does):
   the stage fails softly, restoring the input grid. */
START_TEST(untangle_impossible)
{
    const double o[3] = {0, 0, 0}, ex[3] = {1, 0, 0}, ey[3] = {0, 1, 0};
    esg_surface_t *pl = plane("pl", o, ex, ey, -1, 2);
    esg_error_t err = {0};
    esg_patch_t *p = esg_patch_new("p", pl, 5, 5, &err);
    ck_assert_msg(p, "%s", err.msg);
    p->edge[ESG_IMIN] = uline(0);
    p->edge[ESG_IMAX] = uline(1);
    p->edge[ESG_JMIN] = vline(0);
    p->edge[ESG_JMAX] = vline(1);
    ck_assert_msg(esg_patch_init_tfi(p, &err) == ESG_OK, "%s", err.msg);
    p->uv[0] = p->uv[1] = 0.3; /* corner (0,0) inside the (0.25, 0.25) node's cell */
    ck_assert_msg(esg_patch_evaluate(p, &err) == ESG_OK, "%s", err.msg);
    const size_t n = 2 * 25;
    double before[2 * 25];
    memcpy(before, p->uv, n * sizeof *before);
    esg_untangle_result_t u;
    ck_assert_msg(esg_untangle(p, 1e-10, 1, NULL, NULL, &u, &err) == ESG_OK, "%s", err.msg);
    printf("untangle, impossible: %zu folded -> %zu after %d rounds\n", u.folded_before,
           u.folded, u.rounds);
    ck_assert_uint_gt(u.folded_before, 0);
    ck_assert_uint_eq(u.folded, u.folded_before);
    ck_assert_int_eq(memcmp(before, p->uv, sizeof before), 0);
    esg_patch_destroy(&p);
    esg_surface_destroy(&pl);
}
END_TEST

/* The parametric baseline with intersection edges (T1): it converges, its
   edge nodes lie on the cutting planes, and its grid is not the physical
   one (the baseline really is the other method). */
START_TEST(parametric_intersections)
{
    t1_t a = t1_make(21, 17, 0), b = t1_make(21, 17, 0);
    esg_solve_opts_t opt;
    esg_solve_opts_default(&opt);
    opt.space = ESG_SPACE_PARAMETRIC;
    esg_solve_result_t ra, rb = solve_n(&b.p, 1, NULL, 0);
    esg_error_t err = {0};
    ck_assert_msg(esg_solve(&a.p, 1, NULL, 0, &opt, NULL, NULL, &ra, &err) == ESG_OK, "%s",
                  err.msg);
    ck_assert(ra.converged);
    double worst = 0;
    for (int s = 0; s < 4; s++)
        for (int t = 0; t < esg_patch_side_nodes(a.p, s); t++)
            worst = fmax(worst, dist3(a.p->xyz + 3 * esg_patch_side_node(a.p, s, t, 0),
                                      a.p->d2[s] + 18 * (size_t)t));
    const double d = esg_grid_distance(a.p, b.p);
    printf("T1 parametric baseline: %d iterations, edge |r1 - r2| <= %.3g, distance to the "
           "physical grid %.3g\n",
           ra.iterations, worst, d);
    ck_assert_double_lt(worst, 1e-12);
    ck_assert_double_gt(d, 1e-2);
    esg_solve_result_free(&ra);
    esg_solve_result_free(&rb);
    t1_free(&a);
    t1_free(&b);
}
END_TEST

/* The thesis' robust fallback: edges first by the 1-D elliptic equation,
   then TFI. On T1 the answer is known, so the fallback must reach it; on
   T4 it must converge with the edge on the curve. */
START_TEST(elliptic_edges_start)
{
    t1_t t1 = t1_make(21, 17, 1);
    esg_solve_result_t res = solve_n(&t1.p, 1, NULL, 0);
    const double e = t1_error(t1.p);
    t4_t t = t4_make(41, 21, 0);
    t.p->elliptic_edges = 1;
    esg_solve_result_t r4 = solve_n(&t.p, 1, NULL, 0);
    double worst = 0;
    for (int j = 0; j < t.p->J; j++)
        worst = fmax(worst, dist3(t.p->xyz + 3 * esg_patch_side_node(t.p, ESG_IMAX, j, 0),
                                  t.p->d2[ESG_IMAX] + 18 * (size_t)j));
    printf("elliptic edges: T1 %d iterations, max node error %.3g; T4 %d iterations, edge "
           "|r1 - r2| <= %.3g\n",
           res.iterations, e, r4.iterations, worst);
    ck_assert_double_lt(e, 1e-10);
    ck_assert_double_lt(worst, 1e-12);
    esg_solve_result_free(&res);
    esg_solve_result_free(&r4);
    t4_free(&t);
    t1_free(&t1);
}
END_TEST

START_TEST(jacobian_intersections)
{
    t4_t t = t4_make(9, 7, 0);
    double e = jacobian_error(&t.p, 1, NULL, 0);
    double ep = jacobian_error_in(&t.p, 1, NULL, 0, ESG_SPACE_PARAMETRIC);
    t.p->edge[ESG_IMAX].orthogonal = 1;
    double eo = jacobian_error(&t.p, 1, NULL, 0);
    double epo = jacobian_error_in(&t.p, 1, NULL, 0, ESG_SPACE_PARAMETRIC);
    printf("Jacobian vs FD, T4 intersection edge: %.2e, orthogonal %.2e; parametric baseline "
           "%.2e, orthogonal %.2e\n",
           e, eo, ep, epo);
    ck_assert_double_lt(e, 1e-6);
    ck_assert_double_lt(eo, 1e-6);
    ck_assert_double_lt(ep, 1e-6);
    ck_assert_double_lt(epo, 1e-6);
    t4_free(&t);
}
END_TEST

/* ---- split monkey saddle: 2x2 floating blocks ------------------------- */

/* Blocks on [-1,0]x[-1,0] (A), [0,1]x[-1,0] (B, i and j both reversed),
   [-1,0]x[0,1] (C), [0,1]x[0,1] (D, xi along v): every kind of pairing. */
static void split_saddle(const esg_surface_t *s, int n, esg_patch_t *b[4], esg_shared_t sh[4])
{
    esg_error_t err = {0};
    const char *names[4] = {"A", "B", "C", "D"};
    for (int q = 0; q < 4; q++) {
        b[q] = esg_patch_new(names[q], s, n, n, &err);
        ck_assert_msg(b[q], "%s", err.msg);
    }
    b[0]->edge[ESG_IMIN] = uline(-1), b[0]->edge[ESG_IMAX] = uline(0);
    b[0]->edge[ESG_JMIN] = vline(-1), b[0]->edge[ESG_JMAX] = vline(0);
    b[1]->edge[ESG_IMIN] = uline(1), b[1]->edge[ESG_IMAX] = uline(0);
    b[1]->edge[ESG_JMIN] = vline(0), b[1]->edge[ESG_JMAX] = vline(-1);
    b[2]->edge[ESG_IMIN] = uline(-1), b[2]->edge[ESG_IMAX] = uline(0);
    b[2]->edge[ESG_JMIN] = vline(0), b[2]->edge[ESG_JMAX] = vline(1);
    b[3]->edge[ESG_IMIN] = vline(0), b[3]->edge[ESG_IMAX] = vline(1);
    b[3]->edge[ESG_JMIN] = uline(0), b[3]->edge[ESG_JMAX] = uline(1);
    for (int q = 0; q < 4; q++)
        ck_assert_msg(esg_patch_init_tfi(b[q], &err) == ESG_OK, "%s", err.msg);
    /* A.imax (u=0, v -1..0) ~ B.imax (u=0, v 0..-1): reversed
       C.imax (u=0, v 0..1)  ~ D.jmin (u=0, v 0..1)
       A.jmax (v=0, u -1..0) ~ C.jmin (v=0, u -1..0)
       B.jmin (v=0, u 1..0)  ~ D.imin (v=0, u 0..1): reversed */
    sh[0] = (esg_shared_t){0, ESG_IMAX, 1, ESG_IMAX, 1, 0.5, 0.5, ESG_SHARE_FLOATING};
    sh[1] = (esg_shared_t){2, ESG_IMAX, 3, ESG_JMIN, 0, 0.5, 0.5, ESG_SHARE_FLOATING};
    sh[2] = (esg_shared_t){0, ESG_JMAX, 2, ESG_JMIN, 0, 0.5, 0.5, ESG_SHARE_FLOATING};
    sh[3] = (esg_shared_t){1, ESG_JMIN, 3, ESG_IMIN, 1, 0.5, 0.5, ESG_SHARE_FLOATING};
}

START_TEST(split_saddle_matches_single_block)
{
    esg_surface_t *s = builtin("monkey_saddle", NULL, NULL, 0);
    esg_error_t err = {0};
    const int N = 27, n = 14;
    esg_patch_t *one = esg_patch_new("one", s, N, N, &err);
    one->edge[ESG_IMIN] = uline(-1), one->edge[ESG_IMAX] = uline(1);
    one->edge[ESG_JMIN] = vline(-1), one->edge[ESG_JMAX] = vline(1);
    ck_assert_msg(esg_patch_init_tfi(one, &err) == ESG_OK, "%s", err.msg);
    esg_solve_result_t r1 = solve_n(&one, 1, NULL, 0);
    esg_patch_t *b[4];
    esg_shared_t sh[4];
    split_saddle(s, n, b, sh);
    esg_solve_result_t r4 = solve_n(b, 4, sh, 4);
    /* every block node against the single-block node at the same place */
    double worst = 0;
    size_t matched = 0;
    for (int q = 0; q < 4; q++)
        for (size_t k = 0; k < (size_t)n * n; k++) {
            double best = INFINITY;
            for (size_t m = 0; m < (size_t)N * N; m++)
                best = fmin(best, dist3(b[q]->xyz + 3 * k, one->xyz + 3 * m));
            worst = fmax(worst, best);
            matched++;
        }
    printf("split saddle: 1 block %d iterations, 2x2 floating %d iterations (%zu unknowns), "
           "max node distance %.3g over %zu nodes\n",
           r1.iterations, r4.iterations, r4.unknowns, worst, matched);
    ck_assert_uint_eq(r4.unknowns, 2 * (size_t)N * N);   /* shared nodes counted once */
    ck_assert_double_lt(worst, 1e-10);
    esg_solve_result_free(&r1);
    esg_solve_result_free(&r4);
    for (int q = 0; q < 4; q++)
        esg_patch_destroy(&b[q]);
    esg_patch_destroy(&one);
    esg_surface_destroy(&s);
}
END_TEST

START_TEST(jacobian_floating)
{
    esg_surface_t *s = builtin("monkey_saddle", NULL, NULL, 0);
    esg_patch_t *b[4];
    esg_shared_t sh[4];
    split_saddle(s, 5, b, sh);
    for (int q = 0; q < 4; q++)   /* unequal control, to see f and g trade places */
        for (size_t k = 0; k < 25; k++) {
            b[q]->fman[k] = 1 + 0.1 * q + 0.01 * (double)k;
            b[q]->gman[k] = 1.5 - 0.05 * q;
            b[q]->f[k] = b[q]->fman[k];
            b[q]->g[k] = b[q]->gman[k];
        }
    double e = jacobian_error(b, 4, sh, 4);
    printf("Jacobian vs FD, 2x2 floating blocks: %.2e\n", e);
    ck_assert_double_lt(e, 1e-6);
    for (int q = 0; q < 4; q++)
        esg_patch_destroy(&b[q]);
    esg_surface_destroy(&s);
}
END_TEST

/* ---- T9: wing and fuselage -------------------------------------------- */

typedef struct {
    esg_surface_t *wing, *body;
    esg_patch_t *p[2];
    esg_shared_t sh;
} t9_t;

static t9_t t9_make(int I, int J, double w_wing, int autoctl)
{
    t9_t t;
    t.wing = builtin("wing_p1", "wing", NULL, 0);
    esg_param_t cp[6] = {{"R", 0.5}, {"axis", 0}, {"z0", -0.3}, {"umin", 0}, {"umax", M_PI},
                         {"vmin", -1}};
    t.body = builtin("cylinder", "body", cp, 6);
    esg_error_t err = {0};
    esg_patch_t *w = esg_patch_new("wing", t.wing, I, J, &err);
    esg_patch_t *b = esg_patch_new("body", t.body, I, J, &err);
    ck_assert(w && b);
    w->edge[ESG_IMIN] = uline(0.1), w->edge[ESG_IMAX] = uline(1);
    w->edge[ESG_JMIN] = cut(t.body), w->edge[ESG_JMAX] = vline(1);
    b->edge[ESG_IMIN] = vline(0.01), b->edge[ESG_IMAX] = vline(1);
    b->edge[ESG_JMIN] = cut(t.wing), b->edge[ESG_JMAX] = uline(M_PI / 4);
    for (int q = 0; q < 2 && autoctl; q++) {
        esg_patch_t *p = q ? b : w;
        p->autoctl = (esg_autoctl_t){1, 0.2, 0.5, 0.2, 0.5};
    }
    ck_assert_msg(esg_patch_init_tfi(w, &err) == ESG_OK, "%s", err.msg);
    ck_assert_msg(esg_patch_init_tfi(b, &err) == ESG_OK, "%s", err.msg);
    t.p[0] = w;
    t.p[1] = b;
    t.sh = (esg_shared_t){0, ESG_JMIN, 1, ESG_JMIN, 0, w_wing, 1 - w_wing, ESG_SHARE_FIXED};
    return t;
}

static void t9_free(t9_t *t)
{
    esg_patch_destroy(&t->p[0]);
    esg_patch_destroy(&t->p[1]);
    esg_surface_destroy(&t->wing);
    esg_surface_destroy(&t->body);
}

/* Length of the first and the largest segment along the shared edge. */
static void edge_spacing(const esg_patch_t *p, int s, double *first, double *ratio)
{
    int n = esg_patch_side_nodes(p, s);
    double mn = INFINITY, mx = 0;
    for (int t = 0; t + 1 < n; t++) {
        double d = dist3(p->xyz + 3 * esg_patch_side_node(p, s, t, 0),
                         p->xyz + 3 * esg_patch_side_node(p, s, t + 1, 0));
        if (t == 0)
            *first = d;
        mn = fmin(mn, d);
        mx = fmax(mx, d);
    }
    *ratio = mx / mn;
}

START_TEST(t9_wing_fuselage)
{
    t9_t t = t9_make(33, 17, 0.2, 1);
    esg_solve_result_t res = solve_n(t.p, 2, &t.sh, 1);
    double worst = 0;
    for (int k = 0; k < t.p[0]->I; k++)
        worst = fmax(worst, dist3(t.p[0]->xyz + 3 * esg_patch_side_node(t.p[0], ESG_JMIN, k, 0),
                                  t.p[1]->xyz + 3 * esg_patch_side_node(t.p[1], ESG_JMIN, k, 0)));
    esg_quality_t qw, qb;
    esg_quality_compute(t.p[0], &qw);
    esg_quality_compute(t.p[1], &qb);
    double kink = esg_quality_kink(t.p[0], ESG_JMIN, t.p[1], ESG_JMIN, 0);
    printf("T9: %d iterations, %zu unknowns, shared nodes apart <= %.3g, folded %zu + %zu, "
           "kink max %.2f deg\n",
           res.iterations, res.unknowns, worst, qw.folded, qb.folded, kink);
    ck_assert_double_lt(worst, 1e-12);
    ck_assert_uint_eq(qw.folded + qb.folded, 0);
    ck_assert(isfinite(kink) && kink >= 0 && kink <= 180);
    esg_solve_result_free(&res);
    t9_free(&t);
}
END_TEST

/* Moving w1 (the wing's weight) towards 1 makes the shared edge follow the
   wing's control: more bunching at the leading edge, where the wing curves. */
START_TEST(t9_weights_follow_wing)
{
    const double w[3] = {0.0, 0.5, 1.0};
    double first[3], ratio[3];
    for (int c = 0; c < 3; c++) {
        t9_t t = t9_make(33, 9, w[c], 1);
        esg_solve_result_t res = solve_n(t.p, 2, &t.sh, 1);
        edge_spacing(t.p[0], ESG_JMIN, &first[c], &ratio[c]);
        printf("T9 w_wing = %.1f: leading-edge segment %.5f, max/min segment %.3f\n", w[c],
               first[c], ratio[c]);
        esg_solve_result_free(&res);
        t9_free(&t);
    }
    ck_assert_double_lt(first[1], first[0]);
    ck_assert_double_lt(first[2], first[1]);
    ck_assert_double_gt(ratio[2], ratio[0]);
}
END_TEST

START_TEST(jacobian_shared_curve)
{
    t9_t t = t9_make(7, 5, 0.3, 0);
    for (int q = 0; q < 2; q++)
        for (size_t k = 0; k < 35; k++) {
            t.p[q]->f[k] = t.p[q]->fman[k] = 1 + 0.03 * (double)k + 0.2 * q;
            t.p[q]->g[k] = t.p[q]->gman[k] = 1.2 - 0.01 * (double)k;
        }
    double e = jacobian_error(t.p, 2, &t.sh, 1);
    printf("Jacobian vs FD, T9 shared intersection curve: %.2e\n", e);
    ck_assert_double_lt(e, 1e-6);
    t9_free(&t);
}
END_TEST

/* ---- orthogonality along a curved edge -------------------------------- */

/* The plane z = 0; jmin the line y = 0, the curved jmax the circle of
   radius 3 about (0,-1.5) (a cylinder), the sides the lines x = -1 and a
   plane through (1,0) leaning outwards. Orthogonality on jmax. Returns the
   worst |angle - 90| at the inner nodes of jmax. */
static double orthogonal_case(int orth, int *iters)
{
    esg_param_t pp[4] = {{"umin", -3}, {"umax", 3}, {"vmin", -3}, {"vmax", 3}};
    esg_surface_t *s = builtin("plane", "ground", pp, 4);
    esg_param_t cp[5] = {{"R", 3}, {"axis", 2}, {"y0", -1.5}, {"vmin", -1}, {"vmax", 1}};
    esg_surface_t *cyl = builtin("cylinder", "arc", cp, 5);
    const double phi = 15 * M_PI / 180, ez[3] = {0, 0, 1};
    esg_surface_t *right = plane("right", (double[3]){1, 0, 0},
                                 (double[3]){sin(phi), cos(phi), 0}, ez, -1, 6);
    esg_error_t err = {0};
    const int I = 25, J = 13;
    esg_patch_t *p = esg_patch_new("orth", s, I, J, &err);
    p->edge[ESG_IMIN] = uline(-1), p->edge[ESG_IMAX] = cut(right);
    p->edge[ESG_JMIN] = vline(0), p->edge[ESG_JMAX] = cut(cyl);
    p->edge[ESG_JMAX].orthogonal = orth;
    ck_assert_msg(esg_patch_init_tfi(p, &err) == ESG_OK, "%s", err.msg);
    esg_solve_result_t res = solve_n(&p, 1, NULL, 0);
    *iters = res.iterations;
    double worst = 0;
    for (int i = 1; i < I - 1; i++) {
        /* the arc's tangent, exactly: perpendicular to the radius */
        const double *r = p->xyz + 3 * esg_patch_side_node(p, ESG_JMAX, i, 0);
        const double *r2 = p->xyz + 3 * esg_patch_side_node(p, ESG_JMAX, i, 1);
        double rad[3] = {r[0], r[1] + 1.5, 0}, tan[3] = {-rad[1], rad[0], 0};
        double d[3] = {r2[0] - r[0], r2[1] - r[1], r2[2] - r[2]};
        double c = (tan[0] * d[0] + tan[1] * d[1]) /
                   (sqrt(tan[0] * tan[0] + tan[1] * tan[1]) * sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]));
        worst = fmax(worst, fabs(acos(c) * 180 / M_PI - 90));
    }
    esg_solve_result_free(&res);
    esg_patch_destroy(&p);
    esg_surface_destroy(&s);
    esg_surface_destroy(&cyl);
    esg_surface_destroy(&right);
    return worst;
}

START_TEST(orthogonal_curved_edge)
{
    int it0, it1;
    double off = orthogonal_case(0, &it0), on = orthogonal_case(1, &it1);
    printf("orthogonality on a curved edge: max |angle - 90| %.3g deg with the option (%d "
           "iterations), %.3g deg without (%d)\n",
           on, it1, off, it0);
    ck_assert_double_lt(on, 0.5);
    ck_assert_double_gt(off, 0.5);   /* the option is what makes it so */
}
END_TEST

/* ---- grid sequencing keeps edges and shared edges --------------------- */

static double max_patch_distance(esg_patch_t **a, esg_patch_t **b, size_t np)
{
    double d = 0;
    for (size_t q = 0; q < np; q++)
        d = fmax(d, esg_grid_distance(a[q], b[q]));
    return d;
}

static esg_solve_result_t solve_seq(esg_patch_t **p, size_t np, const esg_shared_t *sh,
                                    size_t nsh, int sequencing)
{
    esg_solve_opts_t opt;
    esg_solve_opts_default(&opt);
    opt.sequencing = sequencing;
    esg_solve_result_t res;
    esg_error_t err = {0};
    ck_assert_msg(esg_solve(p, np, sh, nsh, &opt, NULL, NULL, &res, &err) == ESG_OK, "%s",
                  err.msg);
    return res;
}

START_TEST(sequencing_multiblock)
{
    /* T1 (four intersection edges), the split saddle (floating), T9 (a
       shared curve between surfaces): sequencing on against off */
    t1_t t1[2] = {t1_make(33, 33, 0), t1_make(33, 33, 0)};
    esg_solve_result_t ra = solve_seq(&t1[0].p, 1, NULL, 0, 0);
    esg_solve_result_t rb = solve_seq(&t1[1].p, 1, NULL, 0, 1);
    double d1 = esg_grid_distance(t1[0].p, t1[1].p);
    printf("sequencing T1 33x33: %d levels, %d+%d iterations; distance to direct %.3g\n",
           rb.levels, rb.iterations, rb.coarse_iterations, d1);
    ck_assert_int_ge(rb.levels, 2);
    ck_assert_double_lt(d1, 1e-9);
    esg_solve_result_free(&ra);
    esg_solve_result_free(&rb);
    t1_free(&t1[0]);
    t1_free(&t1[1]);

    esg_surface_t *s = builtin("monkey_saddle", NULL, NULL, 0);
    esg_patch_t *p0[4], *p1[4];
    esg_shared_t sh[4];
    split_saddle(s, 17, p0, sh);
    split_saddle(s, 17, p1, sh);
    ra = solve_seq(p0, 4, sh, 4, 0);
    rb = solve_seq(p1, 4, sh, 4, 1);
    double ds = max_patch_distance(p0, p1, 4);
    printf("sequencing split saddle 4 x 17x17: %d levels, %d+%d iterations; distance %.3g\n",
           rb.levels, rb.iterations, rb.coarse_iterations, ds);
    ck_assert_int_ge(rb.levels, 2);
    ck_assert_double_lt(ds, 1e-9);
    esg_solve_result_free(&ra);
    esg_solve_result_free(&rb);
    for (int q = 0; q < 4; q++) {
        esg_patch_destroy(&p0[q]);
        esg_patch_destroy(&p1[q]);
    }
    esg_surface_destroy(&s);

    /* T4's coarse level does not converge: the fine level starts over */
    t4_t a = t4_make(33, 17, 0), b = t4_make(33, 17, 0);
    ra = solve_seq(&a.p, 1, NULL, 0, 0);
    rb = solve_seq(&b.p, 1, NULL, 0, 1);
    double d4 = esg_grid_distance(a.p, b.p);
    printf("sequencing T4 33x17: %d abandoned coarse level(s); distance to direct %.3g\n",
           rb.seq_abandoned, d4);
    ck_assert_int_ge(rb.seq_abandoned, 1);
    ck_assert_double_lt(d4, 1e-9);
    esg_solve_result_free(&ra);
    esg_solve_result_free(&rb);
    t4_free(&a);
    t4_free(&b);

    t9_t c = t9_make(33, 17, 0.2, 1), e = t9_make(33, 17, 0.2, 1);
    ra = solve_seq(c.p, 2, &c.sh, 1, 0);
    rb = solve_seq(e.p, 2, &e.sh, 1, 1);
    double d9 = max_patch_distance(c.p, e.p, 2);
    printf("sequencing T9 2 x 33x17: %d levels, %d+%d iterations; distance %.3g\n", rb.levels,
           rb.iterations, rb.coarse_iterations, d9);
    ck_assert_int_ge(rb.levels, 2);
    ck_assert_double_lt(d9, 1e-9);
    esg_solve_result_free(&ra);
    esg_solve_result_free(&rb);
    t9_free(&c);
    t9_free(&e);
}
END_TEST

/* ---- bad definitions -------------------------------------------------- */

static void expect_system_error(esg_patch_t **p, size_t np, const esg_shared_t *sh, size_t nsh,
                                const char *needle)
{
    esg_error_t err = {0};
    esg_solve_result_t res;
    esg_status st = esg_solve(p, np, sh, nsh, NULL, NULL, NULL, &res, &err);
    esg_solve_result_free(&res);
    ck_assert_int_eq(st, ESG_EINVAL);
    ck_assert_msg(strstr(err.msg, needle), "message '%s' lacks '%s'", err.msg, needle);
    printf("bad definition: %s\n", err.msg);
}

START_TEST(bad_definitions)
{
    esg_surface_t *s = builtin("monkey_saddle", NULL, NULL, 0);
    esg_patch_t *b[4];
    esg_shared_t sh[4];
    split_saddle(s, 6, b, sh);
    esg_shared_t e = sh[0];
    e.wa = 0.7;   /* 0.7 + 0.5 */
    expect_system_error(b, 4, &e, 1, "sum to 1");
    e = sh[0];
    e.pb = 9;
    expect_system_error(b, 4, &e, 1, "missing patch");
    esg_shared_t twice[2] = {sh[0], sh[0]};
    twice[1].pb = 2;
    twice[1].sb = ESG_IMAX;
    expect_system_error(b, 4, twice, 2, "shared twice");
    e = sh[0];
    e.pb = 0;
    e.sb = ESG_JMIN;
    expect_system_error(b, 4, &e, 1, "itself only between opposite sides");
    for (int q = 0; q < 4; q++)
        esg_patch_destroy(&b[q]);
    /* node counts */
    esg_error_t err = {0};
    esg_patch_t *a = esg_patch_new("a", s, 6, 6, &err), *c = esg_patch_new("c", s, 6, 7, &err);
    a->edge[ESG_IMIN] = uline(-1), a->edge[ESG_IMAX] = uline(0);
    a->edge[ESG_JMIN] = vline(-1), a->edge[ESG_JMAX] = vline(1);
    c->edge[ESG_IMIN] = uline(0), c->edge[ESG_IMAX] = uline(1);
    c->edge[ESG_JMIN] = vline(-1), c->edge[ESG_JMAX] = vline(1);
    ck_assert(esg_patch_init_tfi(a, &err) == ESG_OK && esg_patch_init_tfi(c, &err) == ESG_OK);
    esg_patch_t *ac[2] = {a, c};
    esg_shared_t m = {0, ESG_IMAX, 1, ESG_IMIN, 0, 0.5, 0.5, ESG_SHARE_FLOATING};
    expect_system_error(ac, 2, &m, 1, "node counts differ (6 and 7)");
    esg_patch_destroy(&a);
    esg_patch_destroy(&c);
    /* an assisting surface that never meets the patch */
    esg_surface_t *far = plane("far", (double[3]){0, 0, 50}, (double[3]){1, 0, 0},
                               (double[3]){0, 1, 0}, -5, 5);
    esg_patch_t *p = esg_patch_new("lost", s, 6, 6, &err);
    p->edge[ESG_IMIN] = uline(-1), p->edge[ESG_IMAX] = cut(far);
    p->edge[ESG_JMIN] = vline(-1), p->edge[ESG_JMAX] = vline(1);
    esg_status st = esg_patch_init_tfi(p, &err);
    printf("bad definition: %s\n", err.msg);
    ck_assert_int_eq(st, ESG_ENOCONV);
    ck_assert_msg(strstr(err.msg, "corner (i=I, j=1)") && strstr(err.msg, "'far'"), "%s",
                  err.msg);
    esg_patch_destroy(&p);
    esg_surface_destroy(&far);
    esg_surface_destroy(&s);
}
END_TEST

/* ---- periodic sides (METHOD §9) ------------------------------------- */

/* A full cylinder (radius 1, height 2) as one patch whose imin (u = -pi)
   and imax (u = pi) are one periodic side; the exact grid is uniform in
   angle and height. Its nodes are moved off it (the seam's too, both
   copies alike) so that the solve has work to do. */
static esg_patch_t *cylinder_ogrid(const esg_surface_t *cyl, int I, int J, esg_shared_t *sh,
                                   esg_share_kind kind)
{
    esg_error_t err = {0};
    esg_patch_t *p = esg_patch_new("barrel", cyl, I, J, &err);
    ck_assert_msg(p, "%s", err.msg);
    p->edge[ESG_IMIN] = uline(-M_PI), p->edge[ESG_IMAX] = uline(M_PI);
    p->edge[ESG_JMIN] = vline(0), p->edge[ESG_JMAX] = vline(2);
    ck_assert_msg(esg_patch_init_tfi(p, &err) == ESG_OK, "%s", err.msg);
    for (int j = 0; j < J; j++)
        for (int i = 0; i < I - 1; i++) {
            if ((i == 0 && (j == 0 || j == J - 1)))
                continue;   /* the seam's ends are held */
            double *uv = p->uv + 2 * (i + I * j);
            double du = 0.05 * sin(1.3 * i + 0.7 * j), dv = 0.04 * cos(0.9 * i - 1.1 * j);
            if (j == 0 || j == J - 1)
                dv = 0;     /* on the v-lines */
            if (i == 0 && kind == ESG_SHARE_FIXED)
                du = 0;     /* on u = -pi */
            uv[0] += du;
            uv[1] += dv;
            if (i == 0) {   /* the other copy */
                p->uv[2 * (I - 1 + I * j)] = uv[0] + 2 * M_PI;
                p->uv[2 * (I - 1 + I * j) + 1] = uv[1];
            }
        }
    ck_assert_msg(esg_patch_evaluate(p, &err) == ESG_OK, "%s", err.msg);
    *sh = (esg_shared_t){0, ESG_IMIN, 0, ESG_IMAX, 0, 0.5, 0.5, kind};
    return p;
}

/* Largest distance of the cylinder grid's nodes from the uniform one. */
static double cylinder_error(const esg_patch_t *p)
{
    double e = 0;
    for (int j = 0; j < p->J; j++)
        for (int i = 0; i < p->I; i++) {
            const double a = -M_PI + 2 * M_PI * i / (p->I - 1), z = 2.0 * j / (p->J - 1);
            const double x[3] = {cos(a), sin(a), z};
            e = fmax(e, dist3(p->xyz + 3 * (i + p->I * j), x));
        }
    return e;
}

START_TEST(periodic_cylinder)
{
    esg_surface_t *cyl = builtin("cylinder", NULL, NULL, 0);
    for (int kind = 0; kind < 2; kind++) {
        esg_shared_t sh;
        esg_patch_t *p = cylinder_ogrid(cyl, 33, 9, &sh, (esg_share_kind)kind);
        const double e0 = cylinder_error(p);
        esg_solve_result_t res = solve_n(&p, 1, &sh, 1);
        const double e = cylinder_error(p);
        printf("periodic cylinder 33x9 (%s): %d iterations, %zu unknowns, max distance from "
               "the uniform grid %.3g (start %.3g)\n",
               kind ? "floating" : "fixed", res.iterations, res.unknowns, e, e0);
        ck_assert_uint_eq(res.unknowns, 2 * (size_t)32 * 9);   /* the seam once */
        ck_assert_double_gt(e0, 1e-2);
        ck_assert_double_lt(e, 1e-10);
        esg_solve_result_free(&res);
        esg_patch_destroy(&p);
    }
    esg_surface_destroy(&cyl);
}
END_TEST

START_TEST(jacobian_periodic)
{
    /* unequal control and a torus patch (periodic one way), so that every
       term of the seam nodes' stencils counts */
    esg_surface_t *tor = builtin("torus", NULL, NULL, 0);
    esg_error_t err = {0};
    esg_patch_t *p = esg_patch_new("ring", tor, 7, 5, &err);
    p->edge[ESG_IMIN] = uline(-M_PI), p->edge[ESG_IMAX] = uline(M_PI);
    p->edge[ESG_JMIN] = vline(-1), p->edge[ESG_JMAX] = vline(1);
    ck_assert_msg(esg_patch_init_tfi(p, &err) == ESG_OK, "%s", err.msg);
    for (size_t k = 0; k < 35; k++) {
        p->f[k] = p->fman[k] = 1 + 0.02 * (double)k;
        p->g[k] = p->gman[k] = 1.3 - 0.01 * (double)k;
    }
    for (int kind = 0; kind < 2; kind++) {
        esg_shared_t sh = {0, ESG_IMIN, 0, ESG_IMAX, 0, 0.5, 0.5, (esg_share_kind)kind};
        double e = jacobian_error(&p, 1, &sh, 1);
        printf("Jacobian vs FD, periodic torus patch (%s): %.2e\n", kind ? "floating" : "fixed",
               e);
        ck_assert_double_lt(e, 1e-6);
    }
    esg_patch_destroy(&p);
    esg_surface_destroy(&tor);
}
END_TEST

START_TEST(periodic_errors)
{
    esg_surface_t *cyl = builtin("cylinder", NULL, NULL, 0);
    esg_shared_t sh;
    esg_patch_t *p = cylinder_ogrid(cyl, 9, 5, &sh, ESG_SHARE_FLOATING);
    /* not opposite sides */
    esg_shared_t e = sh;
    e.sb = ESG_JMIN;
    expect_system_error(&p, 1, &e, 1, "only between opposite sides");
    /* halves apart: a patch over three quarters of the cylinder */
    esg_error_t err = {0};
    esg_patch_t *q = esg_patch_new("part", cyl, 9, 5, &err);
    q->edge[ESG_IMIN] = uline(0), q->edge[ESG_IMAX] = uline(1.5 * M_PI);
    q->edge[ESG_JMIN] = vline(0), q->edge[ESG_JMAX] = vline(2);
    ck_assert_msg(esg_patch_init_tfi(q, &err) == ESG_OK, "%s", err.msg);
    expect_system_error(&q, 1, &sh, 1,
                        "shared edge 0 (part.imin - part.imax): the two halves of the periodic "
                        "side do not coincide: node 1 of part.imin and node 1 of part.imax are "
                        "1.41 apart");
    esg_patch_destroy(&q);
    esg_patch_destroy(&p);
    esg_surface_destroy(&cyl);
}
END_TEST

/* ---- collapsed sides (METHOD §9) ------------------------------------ */

/* A quarter of the spherical cap above 45 degrees: meridians v = 0 and
   v = pi/2, the 45-degree circle, and the pole u = pi/2 as a collapsed jmax,
   on `s` (the usual angles or sphere_warped, which has the same lines). */
static esg_patch_t *cap_sector(const esg_surface_t *s, int I, int J, double pole)
{
    esg_error_t err = {0};
    esg_patch_t *p = esg_patch_new("cap", s, I, J, &err);
    ck_assert_msg(p, "%s", err.msg);
    p->edge[ESG_IMIN] = vline(0), p->edge[ESG_IMAX] = vline(M_PI / 2);
    p->edge[ESG_JMIN] = uline(M_PI / 4), p->edge[ESG_JMAX] = uline(pole);
    p->edge[ESG_JMAX].collapsed = 1;
    esg_status st = esg_patch_init_tfi(p, &err);
    if (st != ESG_OK) {
        printf("bad definition: %s\n", err.msg);
        ck_assert_msg(strstr(err.msg, "patch 'cap': edge jmax is collapsed but its nodes are not "
                                      "one point: node 2 is 0.00694 from node 1"),
                      "%s", err.msg);
        esg_patch_destroy(&p);
    }
    return p;
}

/* A triangle of the plane z = 0 with its tip at (0,1) a collapsed jmax: the
   tip is a regular point of `s` (the plane or T0's distorted plane), where
   jmax (v = 1) meets imin (u = 0) and imax (the line x + y = 1). */
static esg_patch_t *triangle(const esg_surface_t *s, const esg_surface_t *cutter, int n)
{
    esg_error_t err = {0};
    esg_patch_t *p = esg_patch_new("tri", s, n, n, &err);
    ck_assert_msg(p, "%s", err.msg);
    p->edge[ESG_IMIN] = uline(0), p->edge[ESG_IMAX] = cut(cutter);
    p->edge[ESG_JMIN] = vline(0), p->edge[ESG_JMAX] = vline(1);
    p->edge[ESG_JMAX].collapsed = 1;
    p->corner_guess[1][0] = 0.9, p->corner_guess[1][1] = 0;    /* (1,0) */
    p->corner_guess[3][0] = 0.0, p->corner_guess[3][1] = 1;    /* (0,1) */
    ck_assert_msg(esg_patch_init_tfi(p, &err) == ESG_OK, "%s", err.msg);
    return p;
}

START_TEST(collapsed_sides)
{
    /* the pole, in two parameterizations singular there */
    esg_surface_t *sp = builtin("sphere", NULL, NULL, 0), *sw = builtin("sphere_warped", NULL, NULL, 0);
    esg_patch_t *a = cap_sector(sp, 17, 13, M_PI / 2), *b = cap_sector(sw, 17, 13, M_PI / 2);
    const double d0 = esg_grid_distance(a, b);
    esg_solve_result_t ra = solve_n(&a, 1, NULL, 0), rb = solve_n(&b, 1, NULL, 0);
    esg_quality_t qa, qb;
    esg_quality_compute(a, &qa);
    esg_quality_compute(b, &qb);
    const double d = esg_grid_distance(a, b);
    double pole = 0;
    for (int i = 0; i < a->I; i++)
        pole = fmax(pole, dist3(a->xyz + 3 * (i + a->I * (a->J - 1)), (double[3]){0, 0, 1}));
    printf("cap with a collapsed pole, 17x13, two parameterizations: %d and %d iterations, "
           "folded %zu and %zu, grids %.3g apart (TFI %.3g), pole nodes within %.3g of it\n",
           ra.iterations, rb.iterations, qa.folded, qb.folded, d, d0, pole);
    ck_assert_double_gt(d0, 1e-2);
    ck_assert_double_lt(d, 1e-9);
    ck_assert(qa.folded == 0 && qb.folded == 0);
    ck_assert_double_lt(pole, 1e-15);
    esg_solve_result_free(&ra);
    esg_solve_result_free(&rb);
    esg_patch_destroy(&a);
    esg_patch_destroy(&b);
    /* a side that is not one point */
    ck_assert_ptr_null(cap_sector(sp, 17, 13, 1.5));
    esg_surface_destroy(&sp);
    esg_surface_destroy(&sw);

    /* a tip where the surface is regular */
    esg_surface_t *pl = plane("pl", (double[3]){0, 0, 0}, (double[3]){1, 0, 0},
                              (double[3]){0, 1, 0}, -1, 2);
    esg_surface_t *dp = builtin("distorted_plane", NULL, NULL, 0);
    esg_surface_t *cutter = plane("x+y=1", (double[3]){1, 0, 0}, (double[3]){-1, 1, 0},
                                  (double[3]){0, 0, 1}, -3, 3);
    esg_patch_t *t1 = triangle(pl, cutter, 13), *t2 = triangle(dp, cutter, 13);
    const double e0 = esg_grid_distance(t1, t2);
    esg_solve_result_t r1 = solve_n(&t1, 1, NULL, 0), r2 = solve_n(&t2, 1, NULL, 0);
    esg_quality_compute(t1, &qa);
    esg_quality_compute(t2, &qb);
    const double e = esg_grid_distance(t1, t2);
    printf("triangle with a collapsed tip, 13x13, plane and distorted plane: %d and %d "
           "iterations, folded %zu and %zu, grids %.3g apart (TFI %.3g)\n",
           r1.iterations, r2.iterations, qa.folded, qb.folded, e, e0);
    ck_assert_double_gt(e0, 1e-2);
    ck_assert_double_lt(e, 1e-9);
    ck_assert(qa.folded == 0 && qb.folded == 0);
    esg_solve_result_free(&r1);
    esg_solve_result_free(&r2);
    esg_patch_destroy(&t1);
    esg_patch_destroy(&t2);
    esg_surface_destroy(&pl);
    esg_surface_destroy(&dp);
    esg_surface_destroy(&cutter);
}
END_TEST

START_TEST(jacobian_collapsed)
{
    esg_surface_t *sw = builtin("sphere_warped", NULL, NULL, 0);
    esg_patch_t *a = cap_sector(sw, 6, 5, M_PI / 2);
    for (size_t k = 0; k < 30; k++) {
        a->f[k] = a->fman[k] = 1 + 0.03 * (double)k;
        a->g[k] = a->gman[k] = 1.2 - 0.01 * (double)k;
    }
    double e = jacobian_error(&a, 1, NULL, 0);
    printf("Jacobian vs FD, cap with a collapsed pole: %.2e\n", e);
    ck_assert_double_lt(e, 1e-6);
    esg_patch_destroy(&a);
    esg_surface_destroy(&sw);
}
END_TEST

/* ---- seams between two surfaces (METHOD §9) ------------------------- */

/* The monkey saddle's u <= 0 half on the saddle itself (A) and its u >= 0
   half on monkey_saddle_reparam (B, (p+p^3)/2, (3q+q^3)/4: another
   parameterization), sharing the line u = 0 = p. layout 0: B's imin is the
   seam; layout 1: B's xi runs along v and its jmin is the seam, reversed. */
static void saddle_seam(const esg_surface_t *s, const esg_surface_t *r, int n, int J, int layout,
                        esg_share_kind kind, esg_patch_t *b[2], esg_shared_t *sh)
{
    esg_error_t err = {0};
    b[0] = esg_patch_new("A", s, n, J, &err);
    b[1] = layout ? esg_patch_new("B", r, J, n, &err) : esg_patch_new("B", r, n, J, &err);
    ck_assert_msg(b[0] && b[1], "%s", err.msg);
    b[0]->edge[ESG_IMIN] = uline(-1), b[0]->edge[ESG_IMAX] = uline(0);
    b[0]->edge[ESG_JMIN] = vline(-1), b[0]->edge[ESG_JMAX] = vline(1);
    if (layout) {
        b[1]->edge[ESG_IMIN] = vline(1), b[1]->edge[ESG_IMAX] = vline(-1);
        b[1]->edge[ESG_JMIN] = uline(0), b[1]->edge[ESG_JMAX] = uline(1);
    } else {
        b[1]->edge[ESG_IMIN] = uline(0), b[1]->edge[ESG_IMAX] = uline(1);
        b[1]->edge[ESG_JMIN] = vline(-1), b[1]->edge[ESG_JMAX] = vline(1);
    }
    for (int q = 0; q < 2; q++)
        ck_assert_msg(esg_patch_init_tfi(b[q], &err) == ESG_OK, "%s", err.msg);
    *sh = (esg_shared_t){0, ESG_IMAX, 1, layout ? ESG_JMIN : ESG_IMIN, layout, 0.5, 0.5, kind};
}

START_TEST(seam_floating_matches_single_block)
{
    esg_surface_t *s = builtin("monkey_saddle", NULL, NULL, 0);
    esg_surface_t *r = builtin("monkey_saddle_reparam", NULL, NULL, 0);
    esg_error_t err = {0};
    const int N = 27, n = 14;
    esg_patch_t *one = esg_patch_new("one", s, N, N, &err);
    one->edge[ESG_IMIN] = uline(-1), one->edge[ESG_IMAX] = uline(1);
    one->edge[ESG_JMIN] = vline(-1), one->edge[ESG_JMAX] = vline(1);
    ck_assert_msg(esg_patch_init_tfi(one, &err) == ESG_OK, "%s", err.msg);
    esg_solve_result_t r1 = solve_n(&one, 1, NULL, 0);
    for (int layout = 0; layout < 2; layout++) {
        esg_patch_t *b[2];
        esg_shared_t sh;
        saddle_seam(s, r, n, N, layout, ESG_SHARE_FLOATING, b, &sh);
        esg_solve_result_t r2 = solve_n(b, 2, &sh, 1);
        double worst = 0, gap = 0;
        for (int q = 0; q < 2; q++)
            for (size_t k = 0; k < (size_t)n * N; k++) {
                double best = INFINITY;
                for (size_t m = 0; m < (size_t)N * N; m++)
                    best = fmin(best, dist3(b[q]->xyz + 3 * k, one->xyz + 3 * m));
                worst = fmax(worst, best);
            }
        for (int t = 0; t < N; t++)
            gap = fmax(gap, dist3(b[0]->xyz + 3 * esg_patch_side_node(b[0], sh.sa, t, 0),
                                  b[1]->xyz + 3 * esg_patch_side_node(b[1], sh.sb,
                                                                      layout ? N - 1 - t : t, 0)));
        printf("floating seam between two parameterizations (layout %d): %d iterations, %zu "
               "unknowns, max node distance to the single block %.3g, seam gap %.3g\n",
               layout, r2.iterations, r2.unknowns, worst, gap);
        ck_assert_uint_eq(r2.unknowns, 2 * (size_t)N * N + 2 * (size_t)N);   /* + (u2,v2) */
        ck_assert_double_lt(worst, 1e-10);
        ck_assert_double_lt(gap, 1e-12);
        esg_solve_result_free(&r2);
        esg_patch_destroy(&b[0]);
        esg_patch_destroy(&b[1]);
    }
    esg_solve_result_free(&r1);
    esg_patch_destroy(&one);
    esg_surface_destroy(&s);
    esg_surface_destroy(&r);
}
END_TEST

START_TEST(jacobian_seams)
{
    esg_surface_t *s = builtin("monkey_saddle", NULL, NULL, 0);
    esg_surface_t *r = builtin("monkey_saddle_reparam", NULL, NULL, 0);
    static const char *const what[3] = {"fixed", "floating", "fixed, orthogonal"};
    for (int layout = 0; layout < 2; layout++)
        for (int kind = 0; kind < 3; kind++) {
            esg_patch_t *b[2];
            esg_shared_t sh;
            saddle_seam(s, r, 5, 6, layout, kind == 1 ? ESG_SHARE_FLOATING : ESG_SHARE_FIXED, b,
                        &sh);
            sh.wa = 0.3, sh.wb = 0.7;
            b[0]->edge[ESG_IMAX].orthogonal = kind == 2;
            for (int q = 0; q < 2; q++)   /* unequal control: f and g trade places */
                for (size_t k = 0; k < 30; k++) {
                    b[q]->f[k] = b[q]->fman[k] = 1 + 0.1 * q + 0.01 * (double)k;
                    b[q]->g[k] = b[q]->gman[k] = 1.5 - 0.05 * q - 0.005 * (double)k;
                }
            double e = jacobian_error(b, 2, &sh, 1);
            printf("Jacobian vs FD, seam between two surfaces (%s, layout %d): %.2e\n",
                   what[kind], layout, e);
            ck_assert_double_lt(e, 1e-6);
            esg_patch_destroy(&b[0]);
            esg_patch_destroy(&b[1]);
        }
    esg_surface_destroy(&s);
    esg_surface_destroy(&r);
}
END_TEST

START_TEST(seam_errors)
{
    esg_surface_t *s = builtin("monkey_saddle", NULL, NULL, 0);
    esg_surface_t *r = builtin("monkey_saddle_reparam", NULL, NULL, 0);
    esg_patch_t *b[2];
    esg_shared_t sh;
    saddle_seam(s, r, 6, 6, 0, ESG_SHARE_FIXED, b, &sh);
    b[1]->edge[ESG_IMIN].orthogonal = 1;
    expect_system_error(b, 2, &sh, 1,
                        "shared edge 0 (A.imax - B.imin): orthogonality cannot hold on B.imin: "
                        "the seam's nodes lie on A.imax's curve, and only that side can ask for "
                        "it");
    b[1]->edge[ESG_IMIN].orthogonal = 0;
    b[0]->edge[ESG_IMAX].orthogonal = 1;
    sh.kind = ESG_SHARE_FLOATING;
    expect_system_error(b, 2, &sh, 1, "orthogonality cannot hold on a floating seam");
    esg_patch_destroy(&b[0]);
    esg_patch_destroy(&b[1]);
    /* B's side a curve through the same corners, not the line u = 0: the
       intersection with the cylinder about (-2, 0) through (0, +-1) */
    esg_param_t cp[2] = {{"R", sqrt(5.0)}, {"x0", -2}};
    esg_surface_t *cyl = builtin("cylinder", "bulge", cp, 2);
    saddle_seam(s, r, 6, 6, 0, ESG_SHARE_FIXED, b, &sh);
    b[1]->edge[ESG_IMIN] = cut(cyl);
    esg_error_t err = {0};
    ck_assert_msg(esg_patch_init_tfi(b[1], &err) == ESG_OK, "%s", err.msg);
    expect_system_error(b, 2, &sh, 1,
                        "shared edge 0 (A.imax - B.imin): the sides lie on different curves: "
                        "node 2 of A.imax is 0.148 from B.imin");
    esg_patch_destroy(&b[0]);
    esg_patch_destroy(&b[1]);
    esg_surface_destroy(&cyl);
    esg_surface_destroy(&s);
    esg_surface_destroy(&r);
}
END_TEST

static Suite *suite(void)
{
    Suite *su = suite_create("multiblock");
    TCase *tc = tcase_create("core");
    tcase_set_timeout(tc, 120);
    tcase_add_test(tc, t1_polar_plane);
    tcase_add_test(tc, jacobian_intersections);
    tcase_add_test(tc, t4_wavy_edge);
    tcase_add_test(tc, barrier_gradient);
    tcase_add_test(tc, barrier_hessian);
    tcase_add_test(tc, untangle_exact);
    tcase_add_test(tc, untangle_impossible);
    tcase_add_test(tc, untangle_cancel);
    tcase_add_test(tc, untangle_parameterization);
    tcase_add_test(tc, parametric_intersections);
    tcase_add_test(tc, elliptic_edges_start);
    tcase_add_test(tc, jacobian_floating);
    tcase_add_test(tc, split_saddle_matches_single_block);
    tcase_add_test(tc, jacobian_shared_curve);
    tcase_add_test(tc, t9_wing_fuselage);
    tcase_add_test(tc, t9_weights_follow_wing);
    tcase_add_test(tc, orthogonal_curved_edge);
    tcase_add_test(tc, sequencing_multiblock);
    tcase_add_test(tc, bad_definitions);
    tcase_add_test(tc, periodic_cylinder);
    tcase_add_test(tc, jacobian_periodic);
    tcase_add_test(tc, periodic_errors);
    tcase_add_test(tc, collapsed_sides);
    tcase_add_test(tc, jacobian_collapsed);
    tcase_add_test(tc, seam_floating_matches_single_block);
    tcase_add_test(tc, jacobian_seams);
    tcase_add_test(tc, seam_errors);
    suite_add_tcase(su, tc);
    return su;
}

int main(void)
{
    SRunner *sr = srunner_create(suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
