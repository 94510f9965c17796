/* test_auto.c: automatic control functions through the whole solve (issue 5,
   METHOD §4): parameterization independence with curvature control (T3 swept
   wing, a reparameterized monkey saddle), the T5 monkey saddle against the
   independent reference, C = 0, the chord curvature on solved grids against
   Euler's formula, the T6-T8 surfaces converging without folds, and the
   shipped examples of automatic control. */
#include "esg_builtin.h"
#include "esg_case.h"
#include "esg_control.h"
#include "esg_patch.h"
#include "esg_quality.h"
#include "esg_solve.h"

#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

/* ---- setup ------------------------------------------------------------- */

static esg_surface_t *builtin(const char *name, const esg_param_t *par, size_t np)
{
    esg_error_t err = {0};
    esg_surface_t *s = NULL;
    ck_assert_msg(esg_builtin_new(name, NULL, par, np, &s, &err) == ESG_OK, "%s", err.msg);
    return s;
}

/* A patch with edges u = u0 (imin), u1 (imax), v = v0 (jmin), v1 (jmax),
   automatic control C, a in both directions, TFI done. */
static esg_patch_t *make_patch(const esg_surface_t *s, int I, int J, double u0, double u1,
                               double v0, double v1, double C, double a)
{
    esg_error_t err = {0};
    esg_patch_t *p = esg_patch_new("p", s, I, J, &err);
    ck_assert_msg(p, "%s", err.msg);
    p->edge[ESG_IMIN] = (esg_edge_t){.kind = ESG_EDGE_ULINE, .value = u0};
    p->edge[ESG_IMAX] = (esg_edge_t){.kind = ESG_EDGE_ULINE, .value = u1};
    p->edge[ESG_JMIN] = (esg_edge_t){.kind = ESG_EDGE_VLINE, .value = v0};
    p->edge[ESG_JMAX] = (esg_edge_t){.kind = ESG_EDGE_VLINE, .value = v1};
    p->autoctl = (esg_autoctl_t){1, C, a, C, a};
    ck_assert_msg(esg_patch_init_tfi(p, &err) == ESG_OK, "%s", err.msg);
    return p;
}

/* Solve with the defaults (the control inside Newton, METHOD §4), or, when
   freeze_tol > 0, with the lagged control frozen below freeze_tol; must
   converge. */
static esg_solve_result_t solve(esg_patch_t *p, double freeze_tol)
{
    esg_solve_opts_t opt;
    esg_solve_opts_default(&opt);
    if (freeze_tol > 0) {
        opt.control_coupled = 0;
        opt.freeze_tol = freeze_tol;
    }
    esg_solve_result_t res;
    esg_error_t err = {0};
    esg_status st = esg_solve(&p, 1, NULL, 0, &opt, NULL, NULL, &res, &err);
    ck_assert_msg(st == ESG_OK, "solve: %s", err.msg);
    ck_assert(res.converged);
    return res;
}

/* Index of the first iteration run with frozen control functions
   (1-based); 0 if none (the residual went from above freeze_tol to below
   tol in one step, so the last control update was on the final grid). */
static int first_frozen(const esg_solve_result_t *res)
{
    for (size_t k = 0; k < res->nhist; k++)
        if (res->hist[k].frozen)
            return res->hist[k].iter;
    return 0;
}

static void fg_range(const esg_patch_t *p, double *lo, double *hi)
{
    *lo = INFINITY;
    *hi = -INFINITY;
    for (int k = 0; k < p->I * p->J; k++) {
        double s = p->f[k] + p->g[k];
        *lo = fmin(*lo, s);
        *hi = fmax(*hi, s);
    }
}

static esg_quality_t quality(const char *label, const esg_patch_t *p)
{
    esg_quality_t q;
    esg_quality_compute(p, &q);
    printf("%s quality: folded %zu of %zu, area [%.4g, %.4g], orth max %.3g rms %.3g deg, "
           "skew max %.3g, aspect max %.3g, stretch max %.3g\n",
           label, q.folded, q.cells, q.area_min, q.area_max, q.orth_max, q.orth_rms, q.skew_max,
           q.aspect_max, q.stretch_max);
    return q;
}

/* The T3 swept wing (METHOD §8): sweep on, p = 2, t = 0.12, span 2. */
static esg_surface_t *t3_wing(const char *which)
{
    esg_param_t par[] = {{"sweep", 1}, {"p", 2}, {"t", 0.12}, {"span", 2}};
    return builtin(which, par, 4);
}

/* ---- T3: swept wing, two parameterizations --------------------------- */

START_TEST(t3_swept_wing)
{
    esg_surface_t *s1 = t3_wing("wing_p1"), *s2 = t3_wing("wing_p2");
    esg_patch_t *p1 = make_patch(s1, 33, 17, 0.1, 1, 0, 1, 0.2, 0.5);
    esg_patch_t *p2 = make_patch(s2, 33, 17, 0.01, 1, 0, 1, 0.2, 0.5);
    double d0 = esg_grid_distance(p1, p2);
    ck_assert_double_gt(d0, 1e-2); /* the TFI grids differ */
    esg_solve_result_t r1 = solve(p1, 0), r2 = solve(p2, 0);
    double d = esg_grid_distance(p1, p2), lo1, hi1, lo2, hi2;
    fg_range(p1, &lo1, &hi1);
    fg_range(p2, &lo2, &hi2);
    printf("T3 swept wing 33x17 C=0.2 a=0.5: iterations %d / %d (frozen from %d / %d), "
           "max distance %.3g (TFI %.3g), f+g [%.6f, %.6f] / [%.6f, %.6f]\n",
           r1.iterations, r2.iterations, first_frozen(&r1), first_frozen(&r2), d, d0, lo1, hi1,
           lo2, hi2);
    ck_assert_double_lt(d, 1e-9);
    ck_assert_double_gt(hi1, 2.1); /* the control is really on */
    esg_quality_t q1 = quality("T3 p1", p1), q2 = quality("T3 p2", p2);
    ck_assert_uint_eq(q1.folded, 0);
    ck_assert_uint_eq(q2.folded, 0);
    esg_solve_result_free(&r1);
    esg_solve_result_free(&r2);
    esg_patch_destroy(&p1);
    esg_patch_destroy(&p2);
    esg_surface_destroy(&s1);
    esg_surface_destroy(&s2);
}
END_TEST

/* With the lagged control, freezing early (here: as soon as the residual
   is below 1e-2) makes the grid depend on the parameterization: the reason
   for freeze_tol, and for solving the control inside Newton. The T3 check
   above would catch a driver that froze too soon. */
START_TEST(t3_early_freeze_differs)
{
    esg_surface_t *s1 = t3_wing("wing_p1"), *s2 = t3_wing("wing_p2");
    esg_patch_t *p1 = make_patch(s1, 33, 17, 0.1, 1, 0, 1, 0.2, 0.5);
    esg_patch_t *p2 = make_patch(s2, 33, 17, 0.01, 1, 0, 1, 0.2, 0.5);
    esg_solve_result_t r1 = solve(p1, 1e-2), r2 = solve(p2, 1e-2);
    double d = esg_grid_distance(p1, p2);
    printf("T3 frozen below 1e-2 (from iteration %d / %d): max distance %.3g\n",
           first_frozen(&r1), first_frozen(&r2), d);
    ck_assert_double_gt(d, 1e-6);
    esg_solve_result_free(&r1);
    esg_solve_result_free(&r2);
    esg_patch_destroy(&p1);
    esg_patch_destroy(&p2);
    esg_surface_destroy(&s1);
    esg_surface_destroy(&s2);
}
END_TEST

/* ---- T5: monkey saddle --------------------------------------------------- */

START_TEST(t5_monkey_saddle)
{
    esg_surface_t *s = builtin("monkey_saddle", NULL, 0);
    esg_patch_t *p = make_patch(s, 27, 27, -1, 1, -1, 1, 0.2, 0.5);
    esg_solve_result_t r = solve(p, 0);
    double lo, hi;
    fg_range(p, &lo, &hi);
    printf("T5 monkey saddle 27x27 C=0.2 a=0.5: %d iterations (frozen from %d), residual "
           "%.3g, f+g [%.6f, %.6f] (reference [2.000, 3.031])\n",
           r.iterations, first_frozen(&r), r.residual, lo, hi);
    ck_assert_double_lt(fabs(lo - 2.000), 0.01);
    ck_assert_double_lt(fabs(hi - 3.031), 0.01);
    esg_quality_t q = quality("T5", p);
    ck_assert_uint_eq(q.folded, 0);
    ck_assert_double_gt(q.area_min, 0.0);
    /* the frozen f, g are the ones of the final grid: recomputing them
       from it changes nothing beyond the freeze threshold's reach */
    size_t n = (size_t)p->I * (size_t)p->J;
    double *f0 = malloc(2 * n * sizeof *f0);
    ck_assert_ptr_nonnull(f0);
    memcpy(f0, p->f, n * sizeof *f0);
    memcpy(f0 + n, p->g, n * sizeof *f0);
    esg_control_update(p);
    double dfg = 0;
    for (size_t k = 0; k < n; k++)
        dfg = fmax(dfg, fmax(fabs(p->f[k] - f0[k]), fabs(p->g[k] - f0[n + k])));
    printf("T5 frozen f, g vs recomputed on the final grid: max diff %.3g\n", dfg);
    ck_assert_double_lt(dfg, 1e-6);
    free(f0);
    esg_solve_result_free(&r);
    esg_patch_destroy(&p);
    esg_surface_destroy(&s);
}
END_TEST

/* T5 at other sizes: 33x33 and 65x33 made the plain grid-control iteration
   diverge (measured before the safeguards); now it converges, unfolded,
   with the same f+g range. Where the control cannot reach freeze_tol it is
   frozen where it stalled, and the result says so. */
START_TEST(t5_other_sizes)
{
    static const int dims[][2] = {{33, 33}, {65, 33}};
    esg_surface_t *s = builtin("monkey_saddle", NULL, 0);
    for (int c = 0; c < 2; c++) {
        esg_patch_t *p = make_patch(s, dims[c][0], dims[c][1], -1, 1, -1, 1, 0.2, 0.5);
        esg_solve_result_t r = solve(p, 0);
        double lo, hi;
        fg_range(p, &lo, &hi);
        printf("T5 %dx%d: %d iterations, control relaxations %d, accelerated %d, frozen at "
               "%.3g, f+g [%.6f, %.6f]\n",
               dims[c][0], dims[c][1], r.iterations, r.control_relaxations,
               r.control_accelerated, r.forced_freeze, lo, hi);
        ck_assert_double_lt(fabs(lo - 2.000), 0.01);
        ck_assert_double_lt(fabs(hi - 3.031), 0.01);
        ck_assert_double_lt(r.forced_freeze, 1e-4);
        esg_quality_t q = quality("T5", p);
        ck_assert_uint_eq(q.folded, 0);
        esg_solve_result_free(&r);
        esg_patch_destroy(&p);
    }
    esg_surface_destroy(&s);
}
END_TEST

START_TEST(t5_small_a)
{
    /* the sweep's a = 0.1 and 0.3: |kappa l|^a is steep at 0, and the
       straight lines through the saddle point carry round-off curvature;
       without the |kappa l| < 1e-10 floor (esg_control.h) these runs stall
       (measured: scaled residual 6e-4 and 7e-7 after 50 iterations). With
       it they converge, and the straight-line nodes get f + g = 2 exactly. */
    static const double as[] = {0.1, 0.3};
    esg_surface_t *s = builtin("monkey_saddle", NULL, 0);
    for (int k = 0; k < 2; k++) {
        esg_patch_t *p = make_patch(s, 27, 27, -1, 1, -1, 1, 0.2, as[k]);
        esg_solve_result_t r = solve(p, 0);
        double lo, hi;
        fg_range(p, &lo, &hi);
        printf("T5 C=0.2 a=%g: %d iterations (frozen from %d), f+g [%.17g, %.6f]\n", as[k],
               r.iterations, first_frozen(&r), lo, hi);
        ck_assert_double_eq(lo, 2.0);
        ck_assert_double_gt(hi, 2.4);
        esg_quality_t q;
        esg_quality_compute(p, &q);
        ck_assert_uint_eq(q.folded, 0);
        esg_solve_result_free(&r);
        esg_patch_destroy(&p);
    }
    esg_surface_destroy(&s);
}
END_TEST

START_TEST(t5_C0_is_uncontrolled)
{
    /* automatic control on with C = 0: f = g = 1 exactly, and the grid is
       the one without control */
    esg_surface_t *s = builtin("monkey_saddle", NULL, 0);
    esg_patch_t *p = make_patch(s, 27, 27, -1, 1, -1, 1, 0.0, 0.5);
    esg_patch_t *q = make_patch(s, 27, 27, -1, 1, -1, 1, 0.0, 0.5);
    q->autoctl.enabled = 0;
    esg_solve_result_t r = solve(p, 0), rq = solve(q, 0);
    size_t ne = 0;
    for (int k = 0; k < p->I * p->J; k++)
        ne += p->f[k] != 1.0 || p->g[k] != 1.0;
    double d = esg_grid_distance(p, q);
    printf("T5 C=0: %d iterations, %zu nodes with f or g != 1, distance to the uncontrolled "
           "grid %.3g\n",
           r.iterations, ne, d);
    ck_assert_uint_eq(ne, 0);
    /* the two runs differ only in when they stop (the controlled one must
       also pass the freeze), so they agree to the solver tolerance */
    ck_assert_double_lt(d, 1e-10);
    esg_solve_result_free(&r);
    esg_solve_result_free(&rq);
    esg_patch_destroy(&p);
    esg_patch_destroy(&q);
    esg_surface_destroy(&s);
}
END_TEST

START_TEST(t5_reparameterized)
{
    /* u = (p+p^3)/2, v = (3q+q^3)/4 map [-1,1] onto [-1,1]: same surface,
       same edges, so the same grid */
    esg_surface_t *s = builtin("monkey_saddle", NULL, 0);
    esg_surface_t *t = builtin("monkey_saddle_reparam", NULL, 0);
    esg_patch_t *p = make_patch(s, 27, 27, -1, 1, -1, 1, 0.2, 0.5);
    esg_patch_t *q = make_patch(t, 27, 27, -1, 1, -1, 1, 0.2, 0.5);
    double d0 = esg_grid_distance(p, q);
    esg_solve_result_t r = solve(p, 0), rq = solve(q, 0);
    double d = esg_grid_distance(p, q);
    printf("T5 reparameterized: iterations %d / %d, max distance %.3g (TFI %.3g)\n",
           r.iterations, rq.iterations, d, d0);
    ck_assert_double_gt(d0, 1e-2);
    ck_assert_double_lt(d, 1e-9);
    esg_solve_result_free(&r);
    esg_solve_result_free(&rq);
    esg_patch_destroy(&p);
    esg_patch_destroy(&q);
    esg_surface_destroy(&s);
    esg_surface_destroy(&t);
}
END_TEST

/* ---- the control inside Newton (METHOD §4) ------------------------------- */

/* The coupled Jacobian G'(x) z (the control's dependence on the nodes
   included: curvature through chords and normals, length through the line
   sums) against central differences of G(x) = R(x, F(x)), on T5 32x32 and
   the T3 wing moved off their solutions. z moves every node, edge nodes
   along their edges only (so that the differences stay on the surface). */
static double coupled_jacobian_error(esg_patch_t *p, double h)
{
    esg_error_t err = {0};
    esg_solve_opts_t opt;
    esg_solve_opts_default(&opt);
    esg_system_t *S = esg_system_new(&p, 1, NULL, 0, &opt, &err);
    ck_assert_msg(S, "%s", err.msg);
    const size_t n = esg_system_size(S);
    ck_assert_uint_eq(n, 2 * (size_t)p->I * (size_t)p->J);
    double *x = malloc(n * sizeof *x), *z = malloc(n * sizeof *z), *y = malloc(n * sizeof *y),
           *Rp = malloc(n * sizeof *Rp), *Rm = malloc(n * sizeof *Rm), *xt = malloc(n * sizeof *xt);
    ck_assert(x && z && y && Rp && Rm && xt);
    esg_system_get_x(S, x);
    for (size_t r = 0; r < n; r++) {
        const int i = (int)(r / 2) % p->I, j = (int)(r / 2) / p->I, c = (int)(r % 2);
        const int across = c == 0 ? (i == 0 || i == p->I - 1) : (j == 0 || j == p->J - 1);
        z[r] = across ? 0.0 : sin(1.3 * (double)r + 0.2);
    }
    ck_assert_msg(esg_system_coupled_apply(S, z, y, &err) == ESG_OK, "%s", err.msg);
    /* J0 z, the control held: the control's share of G'z is y - J0 z, so
       that the check cannot pass without it */
    esg_triplets_t T;
    esg_control_update(p);
    ck_assert_msg(esg_system_eval(S, Rp, &T, &err) == ESG_OK, "%s", err.msg);
    double *j0z = calloc(n, sizeof *j0z);
    ck_assert_ptr_nonnull(j0z);
    for (size_t e = 0; e < T.nz; e++)
        j0z[T.row[e]] += T.val[e] * z[T.col[e]];
    double *R[2] = {Rp, Rm};
    for (int sg = 0; sg < 2; sg++) {
        for (size_t r = 0; r < n; r++)
            xt[r] = x[r] + (sg ? -h : h) * z[r];
        ck_assert_msg(esg_system_set_x(S, xt, &err) == ESG_OK, "%s", err.msg);
        esg_control_update(p);
        ck_assert_msg(esg_system_eval(S, R[sg], NULL, &err) == ESG_OK, "%s", err.msg);
    }
    double worst = 0, big = 0, ctl = 0;
    for (size_t r = 0; r < n; r++)
        big = fmax(big, fabs((Rp[r] - Rm[r]) / (2 * h)));
    for (size_t r = 0; r < n; r++) {
        worst = fmax(worst, fabs((Rp[r] - Rm[r]) / (2 * h) - y[r]) / big);
        ctl = fmax(ctl, fabs(y[r] - j0z[r]) / big);
    }
    free(j0z);
    printf("coupled Jacobian %s %dx%d: max |G'z - central difference| / max |G'z| %.3g; the "
           "control's share of G'z %.3g\n",
           esg_surface_name(p->surf), p->I, p->J, worst, ctl);
    ck_assert_double_gt(ctl, 1e-3);
    esg_system_destroy(&S);
    free(x);
    free(z);
    free(y);
    free(Rp);
    free(Rm);
    free(xt);
    return worst;
}

/* Move the interior of a solved patch smoothly off its solution. */
static void disturb(esg_patch_t *p, double a)
{
    for (int j = 1; j + 1 < p->J; j++)
        for (int i = 1; i + 1 < p->I; i++) {
            const size_t k = (size_t)(i + p->I * j);
            p->uv[2 * k] += a * sin(0.7 * i + 0.3 * j);
            p->uv[2 * k + 1] += a * cos(0.4 * i - 0.9 * j);
        }
    esg_error_t err = {0};
    ck_assert_msg(esg_patch_evaluate(p, &err) == ESG_OK, "%s", err.msg);
}

START_TEST(coupled_jacobian)
{
    esg_surface_t *s = builtin("monkey_saddle", NULL, 0);
    esg_patch_t *p = make_patch(s, 32, 32, -1, 1, -1, 1, 0.2, 0.5);
    esg_solve_result_t r = solve(p, 0);
    disturb(p, 1e-3);
    const double e5 = coupled_jacobian_error(p, 1e-7);
    esg_surface_t *w = t3_wing("wing_p2");
    esg_patch_t *q = make_patch(w, 33, 17, 0.01, 1, 0, 1, 0.2, 0.5);
    esg_solve_result_t rq = solve(q, 0);
    disturb(q, 1e-4);
    const double e3 = coupled_jacobian_error(q, 1e-7);
    ck_assert_double_lt(e5, 1e-6);
    ck_assert_double_lt(e3, 1e-6);
    esg_solve_result_free(&r);
    esg_solve_result_free(&rq);
    esg_patch_destroy(&p);
    esg_patch_destroy(&q);
    esg_surface_destroy(&s);
    esg_surface_destroy(&w);
}
END_TEST

/* The coupled iteration converges quadratically: from a scaled residual
   below 1e-3 each one at most the square of the last (the plain solve's
   test, test_solve), exact Newton (no chord steps), on T5 32x32 and T3;
   and a sequenced solve converges its control on every level. */
START_TEST(coupled_quadratic)
{
    esg_surface_t *s = builtin("monkey_saddle", NULL, 0), *w = t3_wing("wing_p1");
    esg_patch_t *p[2] = {make_patch(s, 32, 32, -1, 1, -1, 1, 0.2, 0.5),
                         make_patch(w, 33, 17, 0.1, 1, 0, 1, 0.2, 0.5)};
    for (int c = 0; c < 2; c++) {
        esg_solve_opts_t opt;
        esg_solve_opts_default(&opt);
        opt.chord = 0;
        esg_solve_result_t res;
        esg_error_t err = {0};
        ck_assert_msg(esg_solve(&p[c], 1, NULL, 0, &opt, NULL, NULL, &res, &err) == ESG_OK,
                      "%s", err.msg);
        double prev = res.residual0;
        printf("coupled %s residuals: %.3g", c ? "T3" : "T5 32x32", prev);
        for (size_t k = 0; k < res.nhist; k++)
            printf(" %.3g (%d GMRES)", res.hist[k].residual, res.hist[k].ctl_its);
        printf("\n");
        for (size_t k = 0; k < res.nhist; k++) {
            const double r = res.hist[k].residual;
            /* 1e-12: these residuals' round-off floor (T5 32x32 ends at
               1.3e-13 from 1.6e-8) */
            if (prev < 1e-3)
                ck_assert_msg(r <= prev * prev || r < 1e-12,
                              "iteration %zu: residual %.3g after %.3g is not squared", k + 1, r,
                              prev);
            ck_assert_int_gt(res.hist[k].ctl_its, 0);
            prev = r;
        }
        ck_assert(res.converged);
        ck_assert_int_le(res.iterations, 8);
        ck_assert_double_eq(res.forced_freeze, 0);
        esg_solve_result_free(&res);
    }
    /* sequenced: every level ends below its tolerance with its control */
    esg_patch_t *q = make_patch(s, 65, 65, -1, 1, -1, 1, 0.2, 0.5);
    esg_solve_result_t res = solve(q, 0);
    ck_assert_int_ge(res.levels, 3);
    ck_assert_int_eq(res.seq_abandoned, 0);
    ck_assert_double_eq(res.forced_freeze, 0);
    for (size_t k = 0; k < res.nhist; k++) {
        const int last = k + 1 == res.nhist || res.hist[k + 1].level != res.hist[k].level;
        if (last) {
            printf("T5 65x65 level %d: last residual %.3g\n", res.hist[k].level,
                   res.hist[k].residual);
            ck_assert_double_lt(res.hist[k].residual, res.hist[k].level ? 1e-6 : 1e-10);
        }
    }
    esg_solve_result_free(&res);
    esg_patch_destroy(&q);
    esg_patch_destroy(&p[0]);
    esg_patch_destroy(&p[1]);
    esg_surface_destroy(&s);
    esg_surface_destroy(&w);
}
END_TEST

/* Parameterization independence at the sizes the benchmarks use, with the
   defaults: T3 p1 against p2 at 129x65 and T5 against its reparameterized
   surface at 33x17 and 129x129, each <= 1e-9. */
START_TEST(coupled_independence_large)
{
    esg_surface_t *s1 = t3_wing("wing_p1"), *s2 = t3_wing("wing_p2");
    esg_patch_t *a = make_patch(s1, 129, 65, 0.1, 1, 0, 1, 0.2, 0.5);
    esg_patch_t *b = make_patch(s2, 129, 65, 0.01, 1, 0, 1, 0.2, 0.5);
    esg_solve_result_t ra = solve(a, 0), rb = solve(b, 0);
    const double d3 = esg_grid_distance(a, b);
    printf("T3 129x65: iterations %d / %d (levels %d), p1 against p2 %.3g\n", ra.iterations,
           rb.iterations, ra.levels, d3);
    ck_assert_double_lt(d3, 1e-9);
    esg_solve_result_free(&ra);
    esg_solve_result_free(&rb);
    esg_patch_destroy(&a);
    esg_patch_destroy(&b);
    esg_surface_t *t = builtin("monkey_saddle", NULL, 0), *u = builtin("monkey_saddle_reparam", NULL, 0);
    static const int dims[2][2] = {{33, 17}, {129, 129}};
    for (int c = 0; c < 2; c++) {
        esg_patch_t *p = make_patch(t, dims[c][0], dims[c][1], -1, 1, -1, 1, 0.2, 0.5);
        esg_patch_t *q = make_patch(u, dims[c][0], dims[c][1], -1, 1, -1, 1, 0.2, 0.5);
        esg_solve_result_t rp = solve(p, 0), rq = solve(q, 0);
        const double d5 = esg_grid_distance(p, q);
        printf("T5 %dx%d: iterations %d / %d (levels %d), against the reparameterized surface "
               "%.3g\n",
               dims[c][0], dims[c][1], rp.iterations, rq.iterations, rp.levels, d5);
        ck_assert_double_lt(d5, 1e-9);
        ck_assert_double_eq(rp.forced_freeze, 0);
        esg_solve_result_free(&rp);
        esg_solve_result_free(&rq);
        esg_patch_destroy(&p);
        esg_patch_destroy(&q);
    }
    esg_surface_destroy(&s1);
    esg_surface_destroy(&s2);
    esg_surface_destroy(&t);
    esg_surface_destroy(&u);
}
END_TEST

/* ---- curvature from solved grids ------------------------------------------ */

static double dot3(const double *a, const double *b)
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

static void cross3(const double *a, const double *b, double *c)
{
    c[0] = a[1] * b[2] - a[2] * b[1];
    c[1] = a[2] * b[0] - a[0] * b[2];
    c[2] = a[0] * b[1] - a[1] * b[0];
}

/* Euler's formula, computed independently in parameter space: Weingarten
   W = I^-1 II, its eigenvalues k1, k2 and eigenvectors; the chord T is
   projected on the tangent plane and split along the principal tangents,
   kappa = k1 cos^2 t + k2 sin^2 t. At an umbilic (k1 = k2) kappa = k1. */
static double euler_kappa(const double d[18], const double T[3])
{
    const double *ru = d + 3, *rv = d + 6;
    double n[3];
    cross3(ru, rv, n);
    double nn = sqrt(dot3(n, n));
    for (int c = 0; c < 3; c++)
        n[c] /= nn;
    double E = dot3(ru, ru), F = dot3(ru, rv), G = dot3(rv, rv);
    double L = dot3(d + 9, n), M = dot3(d + 12, n), N = dot3(d + 15, n);
    double det = E * G - F * F;
    double w11 = (G * L - F * M) / det, w12 = (G * M - F * N) / det;
    double w21 = (E * M - F * L) / det, w22 = (E * N - F * M) / det;
    double h = 0.5 * (w11 + w22);
    double disc = sqrt(fmax(0.0, 0.25 * (w11 - w22) * (w11 - w22) + w12 * w21));
    double k1 = h - disc, k2 = h + disc;
    if (disc <= 1e-14 * (fabs(h) + 1e-300))
        return h;
    double a1 = w12, b1 = k1 - w11, a2 = k1 - w22, b2 = w21, e1, e2;
    if (a1 * a1 + b1 * b1 >= a2 * a2 + b2 * b2) {
        e1 = a1;
        e2 = b1;
    } else {
        e1 = a2;
        e2 = b2;
    }
    double t1[3], t2[3];
    for (int c = 0; c < 3; c++)
        t1[c] = ru[c] * e1 + rv[c] * e2;
    double s = sqrt(dot3(t1, t1));
    for (int c = 0; c < 3; c++)
        t1[c] /= s;
    cross3(n, t1, t2);
    double x = dot3(T, t1), y = dot3(T, t2), q = x * x + y * y;
    return (k1 * x * x + k2 * y * y) / q;
}

/* On a solved grid with automatic control: at every node and in both
   directions, the chord curvature the control uses (esg_normal_curvature
   on the chord r_i+1 - r_i-1, one-sided at the ends) against Euler's
   formula; returns the largest relative difference. */
static double chord_vs_euler(const esg_patch_t *p, double *kmax)
{
    const int I = p->I, J = p->J;
    double worst = 0;
    *kmax = 0;
    for (int j = 0; j < J; j++)
        for (int i = 0; i < I; i++) {
            int k = i + I * j;
            int ip = i < I - 1 ? i + 1 : i, im = i > 0 ? i - 1 : i;
            int jp = j < J - 1 ? j + 1 : j, jm = j > 0 ? j - 1 : j;
            double T[2][3];
            for (int c = 0; c < 3; c++) {
                T[0][c] = p->xyz[3 * (ip + I * j) + c] - p->xyz[3 * (im + I * j) + c];
                T[1][c] = p->xyz[3 * (i + I * jp) + c] - p->xyz[3 * (i + I * jm) + c];
            }
            for (int dir = 0; dir < 2; dir++) {
                double kc = esg_normal_curvature(p->d18 + 18 * k, T[dir]);
                double ke = euler_kappa(p->d18 + 18 * k, T[dir]);
                double sc = fmax(1.0, fabs(ke));
                worst = fmax(worst, fabs(kc - ke) / sc);
                *kmax = fmax(*kmax, fabs(ke));
            }
        }
    return worst;
}

START_TEST(curvature_on_solved_grids)
{
    /* the builtin evaluators (not the test's own formulas, test_control.c
       has those) at the nodes of converged controlled grids, with chords
       that are secants (a normal component) in arbitrary directions */
    struct {
        const char *name;
        esg_param_t par[2];
        size_t np;
        double dom[4];
    } cs[] = {
        {"sphere", {{"R", 2.5}}, 1, {-1.0, 1.2, 0.3, 2.5}},
        {"cylinder", {{"R", 0.7}, {"axis", 0}}, 2, {-2.0, 1.0, -1.0, 2.0}},
        {"saddle", {{0}}, 0, {-1.5, 1.0, -1.0, 1.3}},
    };
    for (size_t c = 0; c < sizeof cs / sizeof cs[0]; c++) {
        esg_surface_t *s = builtin(cs[c].name, cs[c].par, cs[c].np);
        esg_patch_t *p = make_patch(s, 17, 13, cs[c].dom[0], cs[c].dom[1], cs[c].dom[2],
                                    cs[c].dom[3], 0.2, 0.5);
        esg_solve_result_t r = solve(p, 0);
        double kmax, e = chord_vs_euler(p, &kmax);
        printf("curvature on the solved %s grid: chord vs Euler max rel diff %.3g "
               "(max |kappa| %.3g)\n",
               cs[c].name, e, kmax);
        ck_assert_double_lt(e, 1e-12);
        ck_assert_double_gt(kmax, 0.1);
        esg_solve_result_free(&r);
        esg_patch_destroy(&p);
        esg_surface_destroy(&s);
    }
}
END_TEST

START_TEST(sphere_kappa_is_1_over_R)
{
    /* |kappa| = 1/R along every chord, so the control on a solved sphere
       grid is f = 1 + C (l_xi / R)^a: recover kappa from f and the line
       lengths, at several radii (kappa l is scale-free, f is not changed
       by R, the grid scales with it) */
    static const double Rs[] = {1.0, 2.5, 0.3};
    const double C = 0.2, a = 0.5;
    double fref[2] = {0};
    for (int ir = 0; ir < 3; ir++) {
        esg_param_t par[] = {{"R", Rs[ir]}};
        esg_surface_t *s = builtin("sphere", par, 1);
        esg_patch_t *p = make_patch(s, 15, 13, -1.0, 1.0, 0.0, 2.0, C, a);
        esg_solve_result_t r = solve(p, 0);
        const int I = p->I, J = p->J;
        double worst = 0;
        for (int j = 0; j < J; j++)
            for (int i = 0; i < I; i++) {
                int k = i + I * j;
                double lxi = 0, leta = 0;
                for (int q = 0; q + 1 < I; q++) {
                    const double *x = p->xyz + 3 * (q + I * j), *y = x + 3;
                    lxi += sqrt((y[0] - x[0]) * (y[0] - x[0]) + (y[1] - x[1]) * (y[1] - x[1]) +
                                (y[2] - x[2]) * (y[2] - x[2]));
                }
                for (int q = 0; q + 1 < J; q++) {
                    const double *x = p->xyz + 3 * (i + I * q), *y = x + 3 * I;
                    leta += sqrt((y[0] - x[0]) * (y[0] - x[0]) + (y[1] - x[1]) * (y[1] - x[1]) +
                                 (y[2] - x[2]) * (y[2] - x[2]));
                }
                double kf = pow((p->f[k] - 1.0) / C, 1.0 / a) / lxi;
                double kg = pow((p->g[k] - 1.0) / C, 1.0 / a) / leta;
                worst = fmax(worst, fmax(fabs(kf * Rs[ir] - 1), fabs(kg * Rs[ir] - 1)));
            }
        double dref = 0;
        if (ir == 0) {
            fref[0] = p->f[7 + I * 6];
            fref[1] = p->g[7 + I * 6];
        } else {
            dref = fmax(fabs(p->f[7 + I * 6] - fref[0]), fabs(p->g[7 + I * 6] - fref[1]));
        }
        printf("sphere R = %g: |kappa| R - 1 from f, g at most %.3g; centre f, g %.15f %.15f "
               "(vs R = 1: %.3g)\n",
               Rs[ir], worst, p->f[7 + I * 6], p->g[7 + I * 6], dref);
        ck_assert_double_lt(worst, 1e-12);
        ck_assert_double_lt(dref, 1e-9);
        esg_solve_result_free(&r);
        esg_patch_destroy(&p);
        esg_surface_destroy(&s);
    }
}
END_TEST

/* ---- T6-T8 ----------------------------------------------------------------- */

static void converges_unfolded(const char *label, const char *name, int I, int J, double u0,
                               double u1, double v0, double v1)
{
    esg_surface_t *s = builtin(name, NULL, 0);
    esg_patch_t *p = make_patch(s, I, J, u0, u1, v0, v1, 0.2, 0.5);
    esg_solve_result_t r = solve(p, 0);
    double lo, hi;
    fg_range(p, &lo, &hi);
    printf("%s %s %dx%d u [%g, %g] v [%g, %g] C=0.2 a=0.5: %d iterations (frozen from %d), "
           "residual %.3g, f+g [%.4f, %.4f]\n",
           label, name, I, J, u0, u1, v0, v1, r.iterations, first_frozen(&r), r.residual, lo,
           hi);
    esg_quality_t q = quality(label, p);
    ck_assert_uint_eq(q.folded, 0);
    ck_assert_double_gt(q.area_min, 0.0);
    ck_assert_double_gt(hi, 2.05);
    esg_solve_result_free(&r);
    esg_patch_destroy(&p);
    esg_surface_destroy(&s);
}

START_TEST(t6_sphere)
{
    converges_unfolded("T6", "sphere", 25, 25, -1.2, 1.2, 0.0, M_PI);
}
END_TEST

START_TEST(t7_hyperboloid)
{
    converges_unfolded("T7", "hyperboloid", 25, 25, 0.0, M_PI, -1.5, 1.5);
}
END_TEST

START_TEST(t8_mobius)
{
    /* u across the band, v along it; v in [0.1, 2 pi - 0.1] stays clear of
       the seam at v = 0 = 2 pi */
    converges_unfolded("T8", "mobius", 13, 49, -1.0, 1.0, 0.1, 2 * M_PI - 0.1);
}
END_TEST

/* ---- the shipped examples ------------------------------------------------ */

/* Load examples/NAME.json, TFI, solve with its own solver options; must
   converge without folds. Caller destroys the case. */
static esg_case_t *run_example(const char *name)
{
    char path[128];
    snprintf(path, sizeof path, "examples/%s.json", name);
    esg_case_t *c = NULL;
    esg_error_t err = {0};
    ck_assert_msg(esg_case_load(path, &c, &err) == ESG_OK, "%s: %s", path, err.msg);
    for (size_t k = 0; k < c->npatch; k++) {
        ck_assert_msg(c->patch[k]->autoctl.enabled, "%s: no automatic control", path);
        ck_assert_msg(esg_patch_init_tfi(c->patch[k], &err) == ESG_OK, "%s: %s", path, err.msg);
    }
    esg_solve_result_t res;
    esg_status st = esg_solve(c->patch, c->npatch, c->shared, c->nshared, &c->opt, NULL, NULL,
                              &res, &err);
    ck_assert_msg(st == ESG_OK && res.converged, "%s: %s", path, err.msg);
    for (size_t k = 0; k < c->npatch; k++) {
        esg_quality_t q;
        esg_quality_compute(c->patch[k], &q);
        double lo, hi;
        fg_range(c->patch[k], &lo, &hi);
        printf("example %s: %d iterations, block %s f+g [%.4f, %.4f], folded %zu\n", name,
               res.iterations, c->patch[k]->name, lo, hi, q.folded);
        ck_assert_uint_eq(q.folded, 0);
    }
    esg_solve_result_free(&res);
    return c;
}

START_TEST(examples_run)
{
    static const char *const names[] = {"t6", "t7", "t8"};
    for (size_t k = 0; k < sizeof names / sizeof names[0]; k++) {
        esg_case_t *c = run_example(names[k]);
        esg_case_destroy(&c);
    }
    /* t3-p1 and t3-p2 give one grid; t5 has the reference range */
    esg_case_t *a = run_example("t3-p1"), *b = run_example("t3-p2");
    double d = esg_grid_distance(a->patch[0], b->patch[0]);
    printf("examples t3-p1 / t3-p2: max distance %.3g\n", d);
    ck_assert_double_lt(d, 1e-8);
    esg_case_destroy(&a);
    esg_case_destroy(&b);
    esg_case_t *c = run_example("t5");
    double lo, hi;
    fg_range(c->patch[0], &lo, &hi);
    ck_assert_double_lt(fabs(lo - 2.000), 0.01);
    ck_assert_double_lt(fabs(hi - 3.031), 0.01);
    esg_case_destroy(&c);
}
END_TEST

static Suite *auto_suite(void)
{
    Suite *s = suite_create("auto");
    TCase *c = tcase_create("auto");
    tcase_set_timeout(c, 60);
    tcase_add_test(c, t3_swept_wing);
    tcase_add_test(c, t3_early_freeze_differs);
    tcase_add_test(c, t5_monkey_saddle);
    tcase_add_test(c, t5_other_sizes);
    tcase_add_test(c, t5_small_a);
    tcase_add_test(c, t5_C0_is_uncontrolled);
    tcase_add_test(c, t5_reparameterized);
    tcase_add_test(c, coupled_jacobian);
    tcase_add_test(c, coupled_quadratic);
    tcase_add_test(c, curvature_on_solved_grids);
    tcase_add_test(c, sphere_kappa_is_1_over_R);
    tcase_add_test(c, t6_sphere);
    tcase_add_test(c, t7_hyperboloid);
    tcase_add_test(c, t8_mobius);
    suite_add_tcase(s, c);
    TCase *big = tcase_create("large");
    tcase_set_timeout(big, 300);   /* 129x129 twice, on a shared machine */
    tcase_add_test(big, coupled_independence_large);
    suite_add_tcase(s, big);
    TCase *e = tcase_create("examples");
    tcase_set_timeout(e, 60);
    tcase_add_test(e, examples_run);
    suite_add_tcase(s, e);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(auto_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed == 0 ? EXIT_SUCCESS : EXIT_FAILURE;
}
