/* test_solve.c: the core engine against known answers (issue 2): exact
   uniform grids on distorted planes, parameterization independence, the
   analytic Jacobian against finite differences, quadratic convergence,
   scale invariance and manual control. */
#include "esg_builtin.h"
#include "esg_patch.h"
#include "esg_solve.h"

#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "jacobian_harness.h"

/* A patch with parameter-line edges u = u0, u1 and v = v0, v1, TFI done. */
static esg_patch_t *make_patch(const esg_surface_t *s, int I, int J, double u0, double u1,
                               double v0, double v1)
{
    esg_error_t err = {0};
    esg_patch_t *p = esg_patch_new("p", s, I, J, &err);
    ck_assert_msg(p, "%s", err.msg);
    p->edge[ESG_IMIN] = (esg_edge_t){.kind = ESG_EDGE_ULINE, .value = u0};
    p->edge[ESG_IMAX] = (esg_edge_t){.kind = ESG_EDGE_ULINE, .value = u1};
    p->edge[ESG_JMIN] = (esg_edge_t){.kind = ESG_EDGE_VLINE, .value = v0};
    p->edge[ESG_JMAX] = (esg_edge_t){.kind = ESG_EDGE_VLINE, .value = v1};
    ck_assert_msg(esg_patch_init_tfi(p, &err) == ESG_OK, "%s", err.msg);
    return p;
}

static esg_surface_t *builtin(const char *name, const esg_param_t *par, size_t np)
{
    esg_error_t err = {0};
    esg_surface_t *s = NULL;
    ck_assert_msg(esg_builtin_new(name, NULL, par, np, &s, &err) == ESG_OK, "%s", err.msg);
    return s;
}

static esg_solve_result_t solve_opts(esg_patch_t *p, const esg_solve_opts_t *opt);

static esg_solve_result_t solve1(esg_patch_t *p, esg_space space)
{
    esg_solve_opts_t opt;
    esg_solve_opts_default(&opt);
    opt.space = space;
    return solve_opts(p, &opt);
}

/* Exact Newton: one factorization per iteration, no sequencing. */
static esg_solve_result_t solve_exact(esg_patch_t *p)
{
    esg_solve_opts_t opt;
    esg_solve_opts_default(&opt);
    opt.chord = 0;
    opt.sequencing = 0;
    return solve_opts(p, &opt);
}

static esg_solve_result_t solve_opts(esg_patch_t *p, const esg_solve_opts_t *opt_in)
{
    esg_solve_opts_t o = *opt_in, *opt = &o;
    esg_solve_result_t res;
    esg_error_t err = {0};
    esg_status st = esg_solve(&p, 1, NULL, 0, opt, NULL, NULL, &res, &err);
    ck_assert_msg(st == ESG_OK, "solve: %s", err.msg);
    ck_assert(res.converged);
    return res;
}

/* T0: the converged grid of the distorted plane is the uniform grid. */
START_TEST(t0_exact_uniform)
{
    esg_surface_t *s = builtin("distorted_plane", NULL, 0);
    esg_patch_t *p = make_patch(s, 21, 17, 0, 1, 0, 1);
    /* the TFI start is far from uniform */
    double e0 = 0;
    for (int j = 0; j < 17; j++)
        for (int i = 0; i < 21; i++) {
            const double *r = p->xyz + 3 * (i + 21 * j);
            e0 = fmax(e0, hypot(r[0] - i / 20.0, r[1] - j / 16.0));
        }
    ck_assert_double_gt(e0, 0.05);
    esg_solve_result_t res = solve1(p, ESG_SPACE_PHYSICAL);
    double e = 0;
    for (int j = 0; j < 17; j++)
        for (int i = 0; i < 21; i++) {
            const double *r = p->xyz + 3 * (i + 21 * j);
            e = fmax(e, fmax(fabs(r[0] - i / 20.0), fabs(r[1] - j / 16.0)));
            ck_assert_double_eq(r[2], 0.0);
        }
    printf("T0: %d iterations, max node error %.3g (TFI %.3g)\n", res.iterations, e, e0);
    ck_assert_double_lt(e, 1e-10);
    ck_assert_int_le(res.iterations, 10);
    esg_solve_result_free(&res);
    esg_patch_destroy(&p);
    esg_surface_destroy(&s);
}
END_TEST

static double grid_dist(const esg_patch_t *a, const esg_patch_t *b)
{
    double m = 0;
    for (int k = 0; k < a->I * a->J; k++) {
        const double *x = a->xyz + 3 * k, *y = b->xyz + 3 * k;
        m = fmax(m, sqrt((x[0] - y[0]) * (x[0] - y[0]) + (x[1] - y[1]) * (x[1] - y[1]) +
                         (x[2] - y[2]) * (x[2] - y[2])));
    }
    return m;
}

/* T2: both wing parameterizations give one grid; the baseline does not. */
START_TEST(t2_param_independence)
{
    esg_surface_t *s1 = builtin("wing_p1", NULL, 0), *s2 = builtin("wing_p2", NULL, 0);
    esg_patch_t *p1 = make_patch(s1, 33, 17, 0.1, 1, 0, 1);
    esg_patch_t *p2 = make_patch(s2, 33, 17, 0.01, 1, 0, 1);
    ck_assert_double_gt(grid_dist(p1, p2), 1e-2);   /* the TFI grids differ */
    esg_solve_result_t r1 = solve1(p1, ESG_SPACE_PHYSICAL), r2 = solve1(p2, ESG_SPACE_PHYSICAL);
    double d = grid_dist(p1, p2);
    printf("T2 physical: iterations %d / %d, max distance %.3g\n", r1.iterations, r2.iterations,
           d);
    ck_assert_double_lt(d, 1e-9);
    esg_solve_result_free(&r1);
    esg_solve_result_free(&r2);

    esg_patch_t *q1 = make_patch(s1, 33, 17, 0.1, 1, 0, 1);
    esg_patch_t *q2 = make_patch(s2, 33, 17, 0.01, 1, 0, 1);
    r1 = solve1(q1, ESG_SPACE_PARAMETRIC);
    r2 = solve1(q2, ESG_SPACE_PARAMETRIC);
    double dp = grid_dist(q1, q2);
    printf("T2 parametric baseline: max distance %.3g\n", dp);
    ck_assert_double_gt(dp, 1e-2);
    esg_solve_result_free(&r1);
    esg_solve_result_free(&r2);
    esg_patch_destroy(&p1);
    esg_patch_destroy(&p2);
    esg_patch_destroy(&q1);
    esg_patch_destroy(&q2);
    esg_surface_destroy(&s1);
    esg_surface_destroy(&s2);
}
END_TEST

/* Quadratic convergence from TFI, to 1e-10 in at most 10 iterations. */
static void check_quadratic(const char *label, const esg_solve_result_t *res)
{
    double prev = res->residual0;
    printf("%s residuals: %.3g", label, prev);
    for (size_t k = 0; k < res->nhist; k++)
        printf(" %.3g", res->hist[k].residual);
    printf("\n");
    for (size_t k = 0; k < res->nhist; k++) {
        double r = res->hist[k].residual;
        if (prev < 1e-3)
            ck_assert_msg(r <= prev * prev || r < 1e-13,
                          "%s: iteration %zu: residual %.3g after %.3g is not squared", label,
                          k + 1, r, prev);
        prev = r;
    }
    ck_assert_int_le(res->iterations, 10);
    ck_assert_double_lt(res->residual, 1e-10);
}

START_TEST(convergence_quadratic)
{
    esg_surface_t *s0 = builtin("distorted_plane", NULL, 0);
    esg_patch_t *p0 = make_patch(s0, 21, 17, 0, 1, 0, 1);
    esg_solve_result_t r0 = solve_exact(p0);
    ck_assert_int_eq(r0.factorizations, r0.iterations);
    check_quadratic("T0", &r0);
    esg_surface_t *s2 = builtin("wing_p1", NULL, 0);
    esg_patch_t *p2 = make_patch(s2, 33, 17, 0.1, 1, 0, 1);
    esg_solve_result_t r2 = solve_exact(p2);
    check_quadratic("T2", &r2);
    esg_solve_result_free(&r0);
    esg_solve_result_free(&r2);
    esg_patch_destroy(&p0);
    esg_patch_destroy(&p2);
    esg_surface_destroy(&s0);
    esg_surface_destroy(&s2);
}
END_TEST

/* Scaling the surface by 1000 changes neither the iterations nor the grid. */
START_TEST(scale_invariance)
{
    const char *names[2] = {"distorted_plane", "wing_p1"};
    const double u0[2] = {0, 0.1};
    for (int c = 0; c < 2; c++) {
        esg_param_t sc = {"scale", 1000.0};
        esg_surface_t *a = builtin(names[c], NULL, 0), *b = builtin(names[c], &sc, 1);
        esg_patch_t *pa = make_patch(a, 33, 17, u0[c], 1, 0, 1);
        esg_patch_t *pb = make_patch(b, 33, 17, u0[c], 1, 0, 1);
        esg_solve_result_t ra = solve1(pa, ESG_SPACE_PHYSICAL);
        esg_solve_result_t rb = solve1(pb, ESG_SPACE_PHYSICAL);
        ck_assert_int_eq(ra.iterations, rb.iterations);
        double m = 0;
        for (int k = 0; k < 3 * 33 * 17; k++)
            m = fmax(m, fabs(pb->xyz[k] / 1000.0 - pa->xyz[k]));
        printf("%s x1000: iterations %d / %d, grid difference %.3g\n", names[c], ra.iterations,
               rb.iterations, m);
        ck_assert_double_lt(m, 1e-12);
        esg_solve_result_free(&ra);
        esg_solve_result_free(&rb);
        esg_patch_destroy(&pa);
        esg_patch_destroy(&pb);
        esg_surface_destroy(&a);
        esg_surface_destroy(&b);
    }
}
END_TEST

/* f = 2 on the left half attracts: spacing there is half the right's. */
START_TEST(manual_control_attracts)
{
    esg_surface_t *s = builtin("distorted_plane", NULL, 0);
    const int I = 41, J = 17;
    esg_patch_t *p = make_patch(s, I, J, 0, 1, 0, 1);
    esg_error_t err = {0};
    ck_assert(esg_patch_set_control_box(p, 0, I / 2 - 1, 0, J - 1, 2.0, 1.0, &err) == ESG_OK);
    esg_solve_result_t res = solve1(p, ESG_SPACE_PHYSICAL);
    for (int j = 0; j < J; j += 4) {
        /* mean spacing over the outer quarter on each side, away from the switch */
        const double *r = p->xyz + 3 * (size_t)(I * j);
        double left = (r[3 * (I / 4)] - r[0]) / (I / 4);
        double right = (r[3 * (I - 1)] - r[3 * (I - 1 - I / 4)]) / (I / 4);
        double ratio = left / right;
        printf("row %d: left %.5f right %.5f ratio %.4f\n", j + 1, left, right, ratio);
        ck_assert_double_lt(fabs(ratio - 0.5), 0.025);
    }
    esg_solve_result_free(&res);
    esg_patch_destroy(&p);
    esg_surface_destroy(&s);
}
END_TEST

/* Analytic Jacobian against central differences, on every builtin
   (tests/jacobian_harness.h, at a slightly perturbed state). */
static double jacobian_error(esg_patch_t *p, esg_space space)
{
    return jacobian_error_in(&p, 1, NULL, 0, space);
}

START_TEST(jacobian_fd_every_builtin)
{
    srand(12345);
    for (size_t b = 0; b < esg_builtin_count(); b++) {
        const esg_builtin_info_t *info = esg_builtin_info(b);
        esg_surface_t *s = builtin(info->name, NULL, 0);
        double dom[4];
        esg_surface_domain(s, dom);
        /* a patch well inside the domain, away from poles and seams */
        double u0 = dom[0] + 0.30 * (dom[1] - dom[0]), u1 = dom[0] + 0.55 * (dom[1] - dom[0]);
        double v0 = dom[2] + 0.35 * (dom[3] - dom[2]), v1 = dom[2] + 0.60 * (dom[3] - dom[2]);
        for (int orth = 0; orth < 2; orth++) {
            esg_patch_t *p = make_patch(s, 6, 5, u0, u1, v0, v1);
            p->edge[ESG_JMIN].orthogonal = orth;
            p->edge[ESG_IMAX].orthogonal = orth;
            /* perturb free parameters and control so no term vanishes by symmetry */
            for (int j = 0; j < p->J; j++)
                for (int i = 0; i < p->I; i++) {
                    size_t k = (size_t)i + (size_t)p->I * j;
                    double du = (u1 - u0) / (p->I - 1), dv = (v1 - v0) / (p->J - 1);
                    if (i > 0 && i < p->I - 1)
                        p->uv[2 * k] += 0.2 * du * (rand() / (double)RAND_MAX - 0.5);
                    if (j > 0 && j < p->J - 1)
                        p->uv[2 * k + 1] += 0.2 * dv * (rand() / (double)RAND_MAX - 0.5);
                    p->f[k] = 0.7 + rand() / (double)RAND_MAX;
                    p->g[k] = 0.7 + rand() / (double)RAND_MAX;
                }
            esg_error_t err = {0};
            ck_assert(esg_patch_evaluate(p, &err) == ESG_OK);
            double e = jacobian_error(p, ESG_SPACE_PHYSICAL);
            double ep = jacobian_error(p, ESG_SPACE_PARAMETRIC);
            printf("Jacobian vs FD: %-22s orth=%d  physical %.2e  parametric %.2e\n", info->name,
                   orth, e, ep);
            ck_assert_msg(e < 1e-6, "%s: Jacobian relative error %.3g", info->name, e);
            ck_assert_msg(ep < 1e-6, "%s: parametric Jacobian error %.3g", info->name, ep);
            esg_patch_destroy(&p);
        }
        esg_surface_destroy(&s);
    }
}
END_TEST

/* Bad definitions give errors naming the field, node or edge. */
START_TEST(bad_definitions)
{
    esg_error_t err = {0};
    esg_surface_t *s = builtin("plane", NULL, 0);
    ck_assert_ptr_null(esg_patch_new("p", s, 2, 5, &err));
    ck_assert_ptr_nonnull(strstr(err.msg, "dims"));
    esg_patch_t *p = esg_patch_new("p", s, 5, 5, &err);
    p->edge[ESG_IMIN] = (esg_edge_t){.kind = ESG_EDGE_ULINE, .value = 0};
    p->edge[ESG_IMAX] = (esg_edge_t){.kind = ESG_EDGE_ULINE, .value = 1.5};
    p->edge[ESG_JMIN] = (esg_edge_t){.kind = ESG_EDGE_VLINE, .value = 0};
    p->edge[ESG_JMAX] = (esg_edge_t){.kind = ESG_EDGE_VLINE, .value = 1};
    ck_assert_int_eq(esg_patch_init_tfi(p, &err), ESG_EDOMAIN);
    ck_assert_ptr_nonnull(strstr(err.msg, "imax"));
    p->edge[ESG_IMAX] = (esg_edge_t){.kind = ESG_EDGE_VLINE, .value = 1};
    ck_assert_int_eq(esg_patch_init_tfi(p, &err), ESG_EINVAL);
    ck_assert_int_eq(esg_patch_set_control_box(p, 0, 9, 0, 1, 2, 1, &err), ESG_EINVAL);
    ck_assert_int_eq(esg_patch_set_control_box(p, 0, 1, 0, 1, NAN, 1, &err), ESG_EINVAL);
    esg_patch_destroy(&p);
    esg_patch_destroy(&p);
    esg_surface_destroy(&s);

    /* a pole of the sphere is a degenerate point: named node */
    esg_surface_t *sp = builtin("sphere", NULL, 0);
    p = esg_patch_new("cap", sp, 5, 5, &err);
    p->edge[ESG_IMIN] = (esg_edge_t){.kind = ESG_EDGE_ULINE, .value = 1.0};
    p->edge[ESG_IMAX] = (esg_edge_t){.kind = ESG_EDGE_ULINE, .value = M_PI / 2};
    p->edge[ESG_JMIN] = (esg_edge_t){.kind = ESG_EDGE_VLINE, .value = 0};
    p->edge[ESG_JMAX] = (esg_edge_t){.kind = ESG_EDGE_VLINE, .value = 1};
    ck_assert_int_eq(esg_patch_init_tfi(p, &err), ESG_EDEGENERATE);
    ck_assert_ptr_nonnull(strstr(err.msg, "node (i=5"));
    esg_patch_destroy(&p);
    esg_surface_destroy(&sp);
}
END_TEST

/* Every solver path gives the same grid: exact Newton, chord steps, grid
   sequencing, both together (T2 and the monkey saddle with manual control). */
START_TEST(solver_paths_agree)
{
    const char *names[2] = {"wing_p1", "monkey_saddle"};
    const double lim[2][4] = {{0.1, 1, 0, 1}, {-1, 1, -1, 1}};
    for (int c = 0; c < 2; c++) {
        esg_surface_t *s = builtin(names[c], NULL, 0);
        esg_patch_t *ref = NULL;
        for (int path = 0; path < 4; path++) {
            esg_patch_t *p = make_patch(s, 65, 33, lim[c][0], lim[c][1], lim[c][2], lim[c][3]);
            esg_error_t err = {0};
            ck_assert(esg_patch_set_control_box(p, 10, 30, 5, 20, 1.5, 0.8, &err) == ESG_OK);
            esg_solve_opts_t opt;
            esg_solve_opts_default(&opt);
            opt.chord = path & 1;
            opt.sequencing = (path & 2) ? 1 : 0;
            esg_solve_result_t r = solve_opts(p, &opt);
            printf("%s 65x33 chord=%d sequencing=%d: %d iterations (+%d coarse, %d levels), "
                   "%d factorizations, residual %.2e",
                   names[c], opt.chord, opt.sequencing, r.iterations, r.coarse_iterations,
                   r.levels, r.factorizations, r.residual);
            if (!ref) {
                ref = p;
                printf("\n");
            } else {
                double d = grid_dist(ref, p);
                printf(", distance to exact Newton %.2e\n", d);
                ck_assert_double_lt(d, 1e-9);
                if (opt.sequencing)
                    ck_assert_int_gt(r.levels, 1);
                esg_patch_destroy(&p);
            }
            esg_solve_result_free(&r);
        }
        esg_patch_destroy(&ref);
        esg_surface_destroy(&s);
    }
}
END_TEST

int main(void)
{
    Suite *s = suite_create("solve");
    TCase *tc = tcase_create("core");
    tcase_set_timeout(tc, 120);
    tcase_add_test(tc, t0_exact_uniform);
    tcase_add_test(tc, t2_param_independence);
    tcase_add_test(tc, convergence_quadratic);
    tcase_add_test(tc, scale_invariance);
    tcase_add_test(tc, manual_control_attracts);
    tcase_add_test(tc, jacobian_fd_every_builtin);
    tcase_add_test(tc, bad_definitions);
    tcase_add_test(tc, solver_paths_agree);
    suite_add_tcase(s, tc);
    SRunner *sr = srunner_create(s);
    srunner_run_all(sr, CK_NORMAL);
    int nf = srunner_ntests_failed(sr);
    srunner_free(sr);
    return nf ? EXIT_FAILURE : EXIT_SUCCESS;
}
