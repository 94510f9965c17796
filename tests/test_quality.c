/* test_quality.c: quality measures on hand-built grids with known answers (METHOD §7). */
#include "esg_quality.h"

#include <check.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

/* A patch built by hand (no esg_patch_new): nodes at x = xs[i] + shear*ys[j],
   y = ys[j], z = 0, normal +z (ru = x, rv = y). */
static esg_patch_t *grid_new(int I, int J, const double *xs, const double *ys, double shear)
{
    esg_patch_t *p = calloc(1, sizeof *p);
    ck_assert_ptr_nonnull(p);
    strcpy(p->name, "test");
    p->I = I;
    p->J = J;
    size_t n = (size_t)I * (size_t)J;
    p->xyz = calloc(3 * n, sizeof(double));
    p->d18 = calloc(18 * n, sizeof(double));
    p->uv = calloc(2 * n, sizeof(double));
    ck_assert(p->xyz && p->d18 && p->uv);
    for (int j = 0; j < J; j++)
        for (int i = 0; i < I; i++) {
            size_t k = (size_t)i + (size_t)I * (size_t)j;
            p->xyz[3 * k + 0] = xs[i] + shear * ys[j];
            p->xyz[3 * k + 1] = ys[j];
            p->xyz[3 * k + 2] = 0.0;
            memcpy(p->d18 + 18 * k, p->xyz + 3 * k, 3 * sizeof(double));
            p->d18[18 * k + ESG_RU + 0] = 1.0;
            p->d18[18 * k + ESG_RV + 1] = 1.0;
            p->uv[2 * k] = xs[i];
            p->uv[2 * k + 1] = ys[j];
        }
    return p;
}

static esg_patch_t *uniform_new(int I, int J, double dx, double dy, double shear)
{
    double xs[64], ys[64];
    ck_assert(I <= 64 && J <= 64);
    for (int i = 0; i < I; i++)
        xs[i] = i * dx;
    for (int j = 0; j < J; j++)
        ys[j] = j * dy;
    return grid_new(I, J, xs, ys, shear);
}

static void grid_free(esg_patch_t *p)
{
    free(p->xyz);
    free(p->d18);
    free(p->uv);
    free(p);
}

START_TEST(cartesian_uniform)
{
    /* 5 x 4 nodes, dx = 0.5, dy = 0.25: every measure is exact in binary */
    esg_patch_t *p = uniform_new(5, 4, 0.5, 0.25, 0.0);
    esg_quality_t q;
    esg_quality_compute(p, &q);
    ck_assert_uint_eq(q.cells, 12);
    ck_assert_uint_eq(q.folded, 0);
    ck_assert_double_eq(q.area_min, 0.125);
    ck_assert_double_eq(q.area_max, 0.125);
    ck_assert_double_eq(q.orth_max, 0.0);
    ck_assert_double_eq(q.orth_rms, 0.0);
    ck_assert_double_eq(q.skew_max, 0.0);
    ck_assert_double_eq(q.aspect_max, 2.0);
    ck_assert_double_eq(q.stretch_max, 1.0);
    grid_free(p);

    /* dy > dx: the aspect ratio is still >= 1 */
    p = uniform_new(3, 3, 0.25, 1.0, 0.0);
    esg_quality_compute(p, &q);
    ck_assert_double_eq(q.aspect_max, 4.0);
    ck_assert_double_eq(q.area_min, 0.25);
    grid_free(p);
}
END_TEST

START_TEST(cartesian_rotated_3d)
{
    /* the same uniform grid rotated out of the xy plane: measures are geometric */
    esg_patch_t *p = uniform_new(6, 5, 0.5, 0.25, 0.0);
    const double c = cos(0.7), s = sin(0.7), ca = cos(0.3), sa = sin(0.3);
    /* R = Rx(0.3) * Rz(0.7), applied to positions and to ru, rv */
    size_t n = (size_t)p->I * (size_t)p->J;
    for (size_t k = 0; k < n; k++) {
        double *vecs[3] = {p->xyz + 3 * k, p->d18 + 18 * k + ESG_RU, p->d18 + 18 * k + ESG_RV};
        for (int v = 0; v < 3; v++) {
            double x = vecs[v][0], y = vecs[v][1], z = vecs[v][2];
            double x1 = c * x - s * y, y1 = s * x + c * y, z1 = z;
            vecs[v][0] = x1;
            vecs[v][1] = ca * y1 - sa * z1;
            vecs[v][2] = sa * y1 + ca * z1;
        }
    }
    esg_quality_t q;
    esg_quality_compute(p, &q);
    ck_assert_uint_eq(q.cells, 20);
    ck_assert_uint_eq(q.folded, 0);
    ck_assert_double_eq_tol(q.area_min, 0.125, 1e-15);
    ck_assert_double_eq_tol(q.area_max, 0.125, 1e-15);
    ck_assert_double_le(q.orth_max, 1e-13);
    ck_assert_double_le(q.skew_max, 1e-14);
    ck_assert_double_eq_tol(q.aspect_max, 2.0, 1e-14);
    ck_assert_double_eq_tol(q.stretch_max, 1.0, 1e-14);
    grid_free(p);
}
END_TEST

START_TEST(sheared)
{
    /* x = i + s j, y = j: every cell is a parallelogram whose xi and eta
       edges meet at 90 - phi degrees, phi = atan(s); interior angles are
       90 -+ phi, so skewness = phi / 90. */
    const double s = 1.0 / sqrt(3.0); /* phi = 30 degrees */
    esg_patch_t *p = uniform_new(5, 5, 1.0, 1.0, s);
    esg_quality_t q;
    esg_quality_compute(p, &q);
    ck_assert_uint_eq(q.cells, 16);
    ck_assert_uint_eq(q.folded, 0);
    ck_assert_double_eq_tol(q.orth_max, 30.0, 1e-12);
    ck_assert_double_eq_tol(q.orth_rms, 30.0, 1e-12);
    ck_assert_double_eq_tol(q.skew_max, 1.0 / 3.0, 1e-14);
    ck_assert_double_eq_tol(q.area_min, 1.0, 1e-15);
    ck_assert_double_eq_tol(q.area_max, 1.0, 1e-15);
    /* eta sides have length sqrt(1 + s^2) = 2/sqrt(3) */
    ck_assert_double_eq_tol(q.aspect_max, 2.0 / sqrt(3.0), 1e-15);
    ck_assert_double_eq_tol(q.stretch_max, 1.0, 1e-15);
    grid_free(p);

    /* 45 degrees of shear: deviation 45, skewness 1/2 */
    p = uniform_new(4, 3, 1.0, 1.0, 1.0);
    esg_quality_compute(p, &q);
    ck_assert_double_eq_tol(q.orth_max, 45.0, 1e-12);
    ck_assert_double_eq_tol(q.skew_max, 0.5, 1e-14);
    grid_free(p);
}
END_TEST

START_TEST(partial_shear_rms)
{
    /* 3 x 2 unit grid with node (0,1) moved to x = 0.5: only cell 0 is
       distorted (a trapezoid), so RMS and max of the deviation differ. */
    esg_patch_t *p = uniform_new(3, 2, 1.0, 1.0, 0.0);
    p->xyz[3 * 3 + 0] = 0.5;
    esg_quality_t q;
    esg_quality_compute(p, &q);
    /* cell 0: corner 00: xi (1,0), eta (0.5,1): angle atan2(1,0.5)
               corner 10: xi (1,0), eta (0,1): 90
               corner 11: xi (0.5,0), eta (0,1): 90
               corner 01: xi (0.5,0), eta (0.5,1): atan2(1,0.5)
       cell 1: Cartesian, all 90 */
    const double dev = 90.0 - atan2(1.0, 0.5) * 57.295779513082320876798154814105;
    ck_assert_uint_eq(q.folded, 0);
    ck_assert_double_eq_tol(q.orth_max, dev, 1e-12);
    ck_assert_double_eq_tol(q.orth_rms, sqrt(2.0 * dev * dev / 8.0), 1e-12);
    /* area of cell 0: trapezoid with parallel sides 1 and 0.5, height 1 */
    ck_assert_double_eq_tol(q.area_min, 0.75, 1e-15);
    ck_assert_double_eq_tol(q.area_max, 1.0, 1e-15);
    /* xi line j = 1: segments 0.5 and 1 -> stretch 2 */
    ck_assert_double_eq_tol(q.stretch_max, 2.0, 1e-15);
    grid_free(p);
}
END_TEST

START_TEST(folded_node_pushed)
{
    /* unit 5 x 5 grid; node (2,2) moved from x = 2 past its neighbour
       (3,2) to x = 3.5. Of the four cells around it, the two between it and
       its neighbour, cells (2,1) and (2,2), get a corner with
       n.(r_xi x r_eta) = -0.5; cells (1,1) and (1,2) stay convex. */
    esg_patch_t *p = uniform_new(5, 5, 1.0, 1.0, 0.0);
    p->xyz[3 * (2 + 5 * 2)] = 3.5;
    esg_quality_t q;
    esg_quality_compute(p, &q);
    ck_assert_uint_eq(q.cells, 16);
    ck_assert_uint_eq(q.folded, 2);
    grid_free(p);

    /* exactly onto the neighbour: the corner Jacobian is 0, which counts */
    p = uniform_new(5, 5, 1.0, 1.0, 0.0);
    p->xyz[3 * (2 + 5 * 2)] = 3.0;
    esg_quality_compute(p, &q);
    ck_assert_uint_eq(q.folded, 2);
    grid_free(p);

    /* a mirrored patch (xi runs along -x: clockwise about the normal) is
       not folded; pushing its node past its neighbour folds two cells */
    p = uniform_new(5, 5, -1.0, 1.0, 0.0);
    esg_quality_compute(p, &q);
    ck_assert_uint_eq(q.folded, 0);
    p->xyz[3 * (2 + 5 * 2)] = -3.5;
    esg_quality_compute(p, &q);
    ck_assert_uint_eq(q.folded, 2);
    grid_free(p);

    /* pushed past the node above it instead, to y = 3.5: the transposed
       case, folding cells (1,2) and (2,2) */
    p = uniform_new(5, 5, 1.0, 1.0, 0.0);
    p->xyz[3 * (2 + 5 * 2) + 1] = 3.5;
    esg_quality_compute(p, &q);
    ck_assert_uint_eq(q.folded, 2);
    grid_free(p);
}
END_TEST

START_TEST(folded_degenerate_corner)
{
    /* a single cell with one corner moved to the midpoint of its two
       neighbours: that corner's angle is 180 degrees, its Jacobian exactly
       0 (folded: "<= 0"), and the other three stay positive. */
    for (int c = 0; c < 4; c++) {
        esg_patch_t *p = uniform_new(2, 2, 1.0, 1.0, 0.0);
        p->xyz[3 * c] = 0.5;
        p->xyz[3 * c + 1] = 0.5;
        esg_quality_t q;
        esg_quality_compute(p, &q);
        ck_assert_msg(q.folded == 1, "corner %d: folded %zu", c, q.folded);
        ck_assert_double_eq_tol(q.orth_max, 90.0, 1e-12);
        ck_assert_double_eq_tol(q.skew_max, 1.0, 1e-14);
        grid_free(p);
    }
}
END_TEST

START_TEST(general_quad)
{
    /* one cell (0,0), (1,0), (0.2,1), (0,1): interior angles 90, atan2(1,-0.8),
       atan2(1,0.8), 90; the xi-eta angle at each corner is the interior angle
       or its supplement, so skew_max = orth_max / 90 for quads. */
    esg_patch_t *p = uniform_new(2, 2, 1.0, 1.0, 0.0);
    p->xyz[3 * 3] = 0.2;
    esg_quality_t q;
    esg_quality_compute(p, &q);
    const double deg = 57.295779513082320876798154814105;
    const double a10 = atan2(1.0, 0.8) * deg; /* at (1,0): 51.34 */
    const double dev = 90.0 - a10;
    ck_assert_uint_eq(q.folded, 0);
    ck_assert_double_eq_tol(q.skew_max, dev / 90.0, 1e-14);
    ck_assert_double_eq_tol(q.orth_max, dev, 1e-12);
    ck_assert_double_eq_tol(q.orth_rms, sqrt(2.0 * dev * dev / 4.0), 1e-12);
    /* trapezoid of parallel sides 1 and 0.2, height 1 */
    ck_assert_double_eq_tol(q.area_min, 0.6, 1e-15);
    /* xi sides 1 and 0.2, eta sides 1 and |(-0.8, 1)| */
    ck_assert_double_eq_tol(q.aspect_max, (1.0 + sqrt(1.64)) / 1.2, 1e-14);
    grid_free(p);
}
END_TEST

START_TEST(reversed_normal)
{
    /* flip ru at every node: n = -z, every corner Jacobian is negative; the
       patch runs clockwise about its normal, consistently, so nothing is
       folded (a multi-block grid has blocks both ways) */
    esg_patch_t *p = uniform_new(6, 4, 1.0, 1.0, 0.0);
    for (int k = 0; k < 6 * 4; k++)
        p->d18[18 * k + ESG_RU] = -1.0;
    esg_quality_t q;
    esg_quality_compute(p, &q);
    ck_assert_uint_eq(q.cells, 15);
    ck_assert_uint_eq(q.folded, 0);
    grid_free(p);

    /* flip one node's normal only: the cells that have it as a corner fold */
    p = uniform_new(6, 4, 1.0, 1.0, 0.0);
    p->d18[18 * (3 + 6 * 2) + ESG_RU] = -1.0; /* interior node: 4 cells */
    p->d18[18 * 0 + ESG_RU] = -1.0;           /* corner node: 1 cell     */
    esg_quality_compute(p, &q);
    ck_assert_uint_eq(q.folded, 5);
    grid_free(p);
}
END_TEST

START_TEST(geometric_stretch)
{
    /* x spacing grows by 1.2 per cell, y uniform 0.5 */
    double xs[8], ys[4] = {0.0, 0.5, 1.0, 1.5};
    double h = 1.0;
    xs[0] = 0.0;
    for (int i = 1; i < 8; i++) {
        xs[i] = xs[i - 1] + h;
        h *= 1.2;
    }
    esg_patch_t *p = grid_new(8, 4, xs, ys, 0.0);
    esg_quality_t q;
    esg_quality_compute(p, &q);
    ck_assert_uint_eq(q.folded, 0);
    ck_assert_double_eq_tol(q.stretch_max, 1.2, 1e-13);
    ck_assert_double_eq_tol(q.area_min, 0.5, 1e-15);
    ck_assert_double_eq_tol(q.area_max, 0.5 * pow(1.2, 6), 1e-13);
    ck_assert_double_eq_tol(q.aspect_max, pow(1.2, 6) / 0.5, 1e-12);
    ck_assert_double_le(q.orth_max, 1e-12);
    grid_free(p);

    /* the same law along eta, decreasing: the ratio is still reported >= 1 */
    double xs2[3] = {0.0, 1.0, 2.0}, ys2[6];
    h = 1.0;
    ys2[0] = 0.0;
    for (int j = 1; j < 6; j++) {
        ys2[j] = ys2[j - 1] + h;
        h /= 1.5;
    }
    p = grid_new(3, 6, xs2, ys2, 0.0);
    esg_quality_compute(p, &q);
    ck_assert_double_eq_tol(q.stretch_max, 1.5, 1e-13);
    grid_free(p);
}
END_TEST

START_TEST(area_diagonal)
{
    /* a non-planar 2 x 2 cell (0,0,0), (1,0,0), (1,1,1), (0,1,0): split along
       00-11 the area is sqrt(2); along 10-01 it would be (1 + sqrt 3)/2. */
    esg_patch_t *p = uniform_new(2, 2, 1.0, 1.0, 0.0);
    p->xyz[3 * 3 + 2] = 1.0;
    esg_quality_t q;
    esg_quality_compute(p, &q);
    ck_assert_uint_eq(q.cells, 1);
    ck_assert_double_eq_tol(q.area_min, sqrt(2.0), 1e-15);
    ck_assert_double_eq_tol(q.area_max, sqrt(2.0), 1e-15);
    grid_free(p);
}
END_TEST

START_TEST(distance)
{
    esg_patch_t *a = uniform_new(4, 3, 1.0, 1.0, 0.0);
    esg_patch_t *b = uniform_new(4, 3, 1.0, 1.0, 0.0);
    ck_assert_double_eq(esg_grid_distance(a, b), 0.0);
    /* move one node by (0.3, 0.4, 0) and another by (0, 0, 0.2) */
    b->xyz[3 * 5 + 0] += 0.3;
    b->xyz[3 * 5 + 1] += 0.4;
    b->xyz[3 * 7 + 2] += 0.2;
    ck_assert_double_eq_tol(esg_grid_distance(a, b), 0.5, 1e-15);
    ck_assert_double_eq_tol(esg_grid_distance(b, a), 0.5, 1e-15);
    /* translation of the whole grid by (1, 2, 2): distance 3 */
    esg_patch_t *c = uniform_new(4, 3, 1.0, 1.0, 0.0);
    for (int k = 0; k < 12; k++) {
        c->xyz[3 * k] += 1.0;
        c->xyz[3 * k + 1] += 2.0;
        c->xyz[3 * k + 2] += 2.0;
    }
    ck_assert_double_eq(esg_grid_distance(a, c), 3.0);
    esg_patch_t *d = uniform_new(3, 4, 1.0, 1.0, 0.0);
    ck_assert_double_eq(esg_grid_distance(a, d), -1.0);
    grid_free(a);
    grid_free(b);
    grid_free(c);
    grid_free(d);
}
END_TEST

static Suite *quality_suite(void)
{
    Suite *s = suite_create("quality");
    TCase *tc = tcase_create("core");
    tcase_add_test(tc, cartesian_uniform);
    tcase_add_test(tc, cartesian_rotated_3d);
    tcase_add_test(tc, sheared);
    tcase_add_test(tc, partial_shear_rms);
    tcase_add_test(tc, folded_node_pushed);
    tcase_add_test(tc, folded_degenerate_corner);
    tcase_add_test(tc, general_quad);
    tcase_add_test(tc, reversed_normal);
    tcase_add_test(tc, geometric_stretch);
    tcase_add_test(tc, area_diagonal);
    tcase_add_test(tc, distance);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(quality_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
