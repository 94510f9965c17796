/* test_lattice.c: the biquintic Hermite lattice surface: node reproduction,
   exactness on bicubics, r ~ h^6 and r'' ~ h^4, T3 with automatic control
   through a lattice at fourth order, batches, and its errors. */
#include "esg_builtin.h"
#include "esg_lattice.h"
#include "esg_quality.h"
#include "esg_solve.h"

#include <check.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define PI 3.14159265358979323846

/* An exact surface given as a function filling the 18-double record. */
typedef void (*exact_fn)(const void *ctx, double u, double v, double *o);

static double norm3(const double *a) { return sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]); }

static double dist3(const double *a, const double *b)
{
    double d[3] = {a[0] - b[0], a[1] - b[1], a[2] - b[2]};
    return norm3(d);
}

/* Exact values from a builtin surface. */
static void from_surface(const void *ctx, double u, double v, double *o)
{
    esg_error_t err = {0};
    double uv[2] = {u, v};
    esg_status st = esg_surface_eval(ctx, 1, uv, o, &err);
    ck_assert_msg(st == ESG_OK, "%s", err.msg);
}

/* A bicubic polynomial r_x = sum_{a,b<=3} C[x][a][b] u^a v^b. */
static double C[3][4][4];

static void init_bicubic(void)
{
    for (int x = 0; x < 3; x++)
        for (int a = 0; a < 4; a++)
            for (int b = 0; b < 4; b++)
                C[x][a][b] = sin(1.0 + 3.7 * x + 1.3 * a + 0.7 * b + 0.11 * a * b);
}

/* d^k/dt^k t^n */
static double dpow(int n, int k, double t)
{
    if (k > n)
        return 0;
    double c = 1;
    for (int m = 0; m < k; m++)
        c *= n - m;
    return c * pow(t, n - k);
}

static void bicubic(const void *ctx, double u, double v, double *o)
{
    (void)ctx;
    static const int ord[6][2] = {{0, 0}, {1, 0}, {0, 1}, {2, 0}, {1, 1}, {0, 2}};
    for (int m = 0; m < 6; m++)
        for (int x = 0; x < 3; x++) {
            double s = 0;
            for (int a = 0; a < 4; a++)
                for (int b = 0; b < 4; b++)
                    s += C[x][a][b] * dpow(a, ord[m][0], u) * dpow(b, ord[m][1], v);
            o[3 * m + x] = s;
        }
}

/* Lattice data r, ru, rv, ruv of f at the nodes u[nu] x v[nv], sent in
   chunks of up to 3 rows from the top down (any order is allowed). */
static esg_surface_t *build(size_t nu, size_t nv, const double *u, const double *v,
                            exact_fn f, const void *ctx)
{
    esg_error_t err = {0};
    esg_lattice_t *lat = esg_lattice_new(nu, nv, u, v, &err);
    ck_assert_msg(lat != NULL, "%s", err.msg);
    double *rows = malloc(3 * nu * ESG_LATTICE_STRIDE * sizeof *rows);
    ck_assert_ptr_nonnull(rows);
    size_t j1 = nv;
    while (j1 > 0) {
        size_t j0 = j1 >= 3 ? j1 - 3 : 0;
        for (size_t j = j0; j < j1; j++)
            for (size_t i = 0; i < nu; i++) {
                double o[ESG_EVAL_STRIDE];
                f(ctx, u[i], v[j], o);
                double *d = rows + ESG_LATTICE_STRIDE * ((j - j0) * nu + i);
                memcpy(d, o + ESG_R, 3 * sizeof *d);
                memcpy(d + 3, o + ESG_RU, 3 * sizeof *d);
                memcpy(d + 6, o + ESG_RV, 3 * sizeof *d);
                memcpy(d + 9, o + ESG_RUV, 3 * sizeof *d);
            }
        ck_assert_int_eq(esg_lattice_put_rows(lat, j0, j1 - j0, rows, &err), ESG_OK);
        j1 = j0;
    }
    free(rows);
    ck_assert_uint_eq(esg_lattice_rows_received(lat), nv);
    esg_surface_t *s = NULL;
    ck_assert_msg(esg_lattice_commit(lat, "lat", &s, &err) == ESG_OK, "%s", err.msg);
    esg_lattice_destroy(&lat);   /* the surface owns its own copy */
    esg_lattice_destroy(&lat);
    ck_assert_ptr_null(lat);
    return s;
}

/* x_k = a + (b-a) g(k/n), g(t) = t + 0.6 sin(2 pi t)/(2 pi): a smooth,
   non-uniform spacing whose cell sizes vary by a factor 4; refining n -> 2n
   halves every cell (asymptotically). */
static double *knots(double a, double b, size_t n)
{
    double *x = malloc((n + 1) * sizeof *x);
    ck_assert_ptr_nonnull(x);
    for (size_t k = 0; k <= n; k++) {
        double t = (double)k / (double)n;
        x[k] = a + (b - a) * (t + 0.6 * sin(2 * PI * t) / (2 * PI));
    }
    x[0] = a;
    x[n] = b;
    return x;
}

static esg_surface_t *builtin(const char *name, const esg_param_t *p, size_t np)
{
    esg_error_t err = {0};
    esg_surface_t *s = NULL;
    ck_assert_msg(esg_builtin_new(name, NULL, p, np, &s, &err) == ESG_OK, "%s", err.msg);
    return s;
}

/* (a) At the nodes the interpolant reproduces r, ru, rv, ruv. */
START_TEST(test_nodes)
{
    esg_param_t sw = {"sweep", 1};
    esg_surface_t *wing = builtin("wing_p1", &sw, 1);
    size_t nu = 13, nv = 7;
    double *u = knots(0.1, 1, nu - 1), *v = knots(0, 1, nv - 1);
    esg_surface_t *s = build(nu, nv, u, v, from_surface, wing);
    double dom[4];
    esg_surface_domain(s, dom);
    ck_assert_double_eq(dom[0], 0.1);
    ck_assert_double_eq(dom[1], 1);
    ck_assert_double_eq(dom[2], 0);
    ck_assert_double_eq(dom[3], 1);

    size_t n = nu * nv;
    double *uv = malloc(2 * n * sizeof *uv), *out = malloc(ESG_EVAL_STRIDE * n * sizeof *out);
    for (size_t j = 0; j < nv; j++)
        for (size_t i = 0; i < nu; i++) {
            uv[2 * (j * nu + i)] = u[i];
            uv[2 * (j * nu + i) + 1] = v[j];
        }
    esg_error_t err = {0};
    ck_assert_int_eq(esg_surface_eval(s, n, uv, out, &err), ESG_OK);
    static const int which[4] = {ESG_R, ESG_RU, ESG_RV, ESG_RUV};
    double worst = 0;
    for (size_t k = 0; k < n; k++) {
        double o[ESG_EVAL_STRIDE];
        from_surface(wing, uv[2 * k], uv[2 * k + 1], o);
        for (int w = 0; w < 4; w++) {
            double e = dist3(out + ESG_EVAL_STRIDE * k + which[w], o + which[w]) /
                       fmax(norm3(o + which[w]), 1e-300);
            if (norm3(o + which[w]) == 0)
                e = norm3(out + ESG_EVAL_STRIDE * k + which[w]);
            worst = fmax(worst, e);
            ck_assert_msg(e <= 1e-14, "node %zu, datum %d: relative error %.3g", k, w, e);
        }
    }
    fprintf(stderr, "lattice nodes: worst relative error %.3g\n", worst);
    free(uv);
    free(out);
    free(u);
    free(v);
    esg_surface_destroy(&s);
    esg_surface_destroy(&wing);
}
END_TEST

/* (b) A bicubic polynomial is reproduced exactly, with all its derivatives,
   on an irregular lattice, anywhere (nodes, cell edges, the upper bound). */
START_TEST(test_bicubic_exact)
{
    init_bicubic();
    double u[] = {-1, -0.3, 0.2, 1.1, 1.5}, v[] = {0, 0.1, 0.45, 1};
    size_t nu = 5, nv = 4;
    esg_surface_t *s = build(nu, nv, u, v, bicubic, NULL);
    enum { N = 400 };
    double uv[2 * N], out[ESG_EVAL_STRIDE * N];
    srand(12345);
    for (int k = 0; k < N; k++) {
        uv[2 * k] = -1 + 2.5 * rand() / (double)RAND_MAX;
        uv[2 * k + 1] = rand() / (double)RAND_MAX;
        if (k % 7 == 0)
            uv[2 * k] = u[(size_t)k / 7 % nu];
        if (k % 5 == 0)
            uv[2 * k + 1] = v[(size_t)k / 5 % nv];
    }
    uv[0] = 1.5;   /* the upper corner */
    uv[1] = 1;
    esg_error_t err = {0};
    ck_assert_int_eq(esg_surface_eval(s, N, uv, out, &err), ESG_OK);
    /* round-off in the d-th derivative grows like 1/h^d; the smallest cell
       here is 0.1 wide */
    static const double tol[6] = {1e-14, 1e-13, 1e-13, 1e-12, 1e-12, 1e-12};
    double worst[6] = {0};
    for (int k = 0; k < N; k++) {
        double o[ESG_EVAL_STRIDE];
        bicubic(NULL, uv[2 * k], uv[2 * k + 1], o);
        for (int m = 0; m < 6; m++) {
            double e = dist3(out + ESG_EVAL_STRIDE * k + 3 * m, o + 3 * m) /
                       (1 + norm3(o + 3 * m));
            worst[m] = fmax(worst[m], e);
            ck_assert_msg(e < tol[m], "point (%g,%g), vector %d: relative error %.3g",
                          uv[2 * k], uv[2 * k + 1], m, e);
        }
    }
    fprintf(stderr,
            "lattice bicubic: worst relative errors r %.2g, ru %.2g, rv %.2g, ruu %.2g, "
            "ruv %.2g, rvv %.2g\n",
            worst[0], worst[1], worst[2], worst[3], worst[4], worst[5]);
    esg_surface_destroy(&s);
}
END_TEST

/* Max errors of r, ru, ruu (over the six vectors: max over first and second
   derivatives separately) at a dense set of points off the lattice. */
static void errors(const esg_surface_t *s, exact_fn f, const void *ctx, const double dom[4],
                   double e[3])
{
    enum { M = 151 };
    e[0] = e[1] = e[2] = 0;
    double *uv = malloc(2 * M * M * sizeof *uv), *out = malloc(ESG_EVAL_STRIDE * M * M * sizeof *out);
    ck_assert_ptr_nonnull(uv);
    ck_assert_ptr_nonnull(out);
    for (int j = 0; j < M; j++)
        for (int i = 0; i < M; i++) {
            uv[2 * (j * M + i)] = dom[0] + (dom[1] - dom[0]) * (i + 0.5) / M;
            uv[2 * (j * M + i) + 1] = dom[2] + (dom[3] - dom[2]) * (j + 0.5) / M;
        }
    esg_error_t err = {0};
    ck_assert_int_eq(esg_surface_eval(s, M * M, uv, out, &err), ESG_OK);
    for (int k = 0; k < M * M; k++) {
        double o[ESG_EVAL_STRIDE];
        f(ctx, uv[2 * k], uv[2 * k + 1], o);
        const double *l = out + ESG_EVAL_STRIDE * k;
        e[0] = fmax(e[0], dist3(l + ESG_R, o + ESG_R));
        e[1] = fmax(e[1], fmax(dist3(l + ESG_RU, o + ESG_RU), dist3(l + ESG_RV, o + ESG_RV)));
        e[2] = fmax(e[2], fmax(dist3(l + ESG_RUU, o + ESG_RUU),
                               fmax(dist3(l + ESG_RUV, o + ESG_RUV),
                                    dist3(l + ESG_RVV, o + ESG_RVV))));
    }
    free(uv);
    free(out);
}

/* (c) Observed orders on 2x refinements. */
static void convergence(const char *name, const esg_param_t *p, size_t np, size_t n0u,
                        size_t n0v)
{
    esg_surface_t *ex = builtin(name, p, np);
    double dom[4];
    esg_surface_domain(ex, dom);
    double prev[3] = {0, 0, 0};
    for (int level = 0; level < 3; level++) {
        size_t cu = n0u << level, cv = n0v << level;
        double *u = knots(dom[0], dom[1], cu), *v = knots(dom[2], dom[3], cv);
        esg_surface_t *s = build(cu + 1, cv + 1, u, v, from_surface, ex);
        double e[3];
        errors(s, from_surface, ex, dom, e);
        if (level == 0) {
            fprintf(stderr, "lattice %s %zux%zu cells: max error r %.3e, r' %.3e, r'' %.3e\n",
                    name, cu, cv, e[0], e[1], e[2]);
        } else {
            double o[3];
            for (int d = 0; d < 3; d++)
                o[d] = log2(prev[d] / e[d]);
            fprintf(stderr,
                    "lattice %s %zux%zu cells: max error r %.3e, r' %.3e, r'' %.3e; "
                    "observed orders %.3f %.3f %.3f\n",
                    name, cu, cv, e[0], e[1], e[2], o[0], o[1], o[2]);
            /* biquintic Hermite on reconstructed second derivatives:
               r ~ h^6, r' ~ h^5, r'' ~ h^4 (the coarsest pair is short of
               the asymptote on the torus) */
            ck_assert_msg(o[0] > 4.5, "%s: order of r %.3f", name, o[0]);
            ck_assert_msg(o[1] > 3.5, "%s: order of r' %.3f", name, o[1]);
            ck_assert_msg(o[2] > (level == 2 ? 3.8 : 3.2), "%s: order of r'' %.3f", name, o[2]);
        }
        memcpy(prev, e, sizeof prev);
        free(u);
        free(v);
        esg_surface_destroy(&s);
    }
    esg_surface_destroy(&ex);
}

START_TEST(test_order_wing)
{
    esg_param_t sw = {"sweep", 1};
    convergence("wing_p1", &sw, 1, 16, 16);
}
END_TEST

START_TEST(test_order_torus)
{
    esg_param_t dom[4] = {{"umin", 0}, {"umax", 3}, {"vmin", -1}, {"vmax", 2}};
    convergence("torus", dom, 4, 6, 6);
}
END_TEST

/* T3 (the swept wing, METHOD §8) 33x17 with automatic control, C = 0.2,
   a = 0.5, solved on surface s with the edges of parameterization 1. */
static esg_patch_t *t3_solved(const esg_surface_t *s)
{
    esg_error_t err = {0};
    esg_patch_t *p = esg_patch_new("p", s, 33, 17, &err);
    ck_assert_msg(p, "%s", err.msg);
    p->edge[ESG_IMIN] = (esg_edge_t){.kind = ESG_EDGE_ULINE, .value = 0.1};
    p->edge[ESG_IMAX] = (esg_edge_t){.kind = ESG_EDGE_ULINE, .value = 1};
    p->edge[ESG_JMIN] = (esg_edge_t){.kind = ESG_EDGE_VLINE, .value = 0};
    p->edge[ESG_JMAX] = (esg_edge_t){.kind = ESG_EDGE_VLINE, .value = 1};
    p->autoctl = (esg_autoctl_t){1, 0.2, 0.5, 0.2, 0.5};
    ck_assert_msg(esg_patch_init_tfi(p, &err) == ESG_OK, "%s", err.msg);
    esg_solve_opts_t opt;
    esg_solve_opts_default(&opt);
    opt.tol = 1e-11;   /* solver error well below the lattice's (1e-12 is this */
                       /* residual's round-off floor) */
    esg_solve_result_t res;
    esg_status st = esg_solve(&p, 1, NULL, 0, &opt, NULL, NULL, &res, &err);
    ck_assert_msg(st == ESG_OK && res.converged, "T3 on %s: %s", esg_surface_name(s), err.msg);
    esg_solve_result_free(&res);
    return p;
}

/* (d) Through the lattice route, T3 with automatic control converges to the
   builtin surface's grid at order >= 3.5 in the lattice spacing: the
   curvature comes from reconstructed second derivatives, O(h^4). */
START_TEST(test_order_t3_auto)
{
    esg_param_t par[] = {{"sweep", 1}, {"p", 2}, {"t", 0.12}, {"span", 2}};
    esg_surface_t *ex = builtin("wing_p1", par, 4);
    esg_patch_t *ref = t3_solved(ex);
    static const size_t nu[3] = {81, 161, 321}, nv[3] = {41, 81, 161};
    double e[3];
    for (int l = 0; l < 3; l++) {
        double *u = malloc(nu[l] * sizeof *u), *v = malloc(nv[l] * sizeof *v);
        ck_assert(u && v);
        for (size_t i = 0; i < nu[l]; i++)
            u[i] = 0.1 + 0.9 * (double)i / (double)(nu[l] - 1);
        for (size_t j = 0; j < nv[l]; j++)
            v[j] = (double)j / (double)(nv[l] - 1);
        esg_surface_t *s = build(nu[l], nv[l], u, v, from_surface, ex);
        esg_patch_t *p = t3_solved(s);
        e[l] = esg_grid_distance(p, ref);
        fprintf(stderr, "lattice T3 auto, lattice %zux%zu: max node distance to builtin %.3e%s",
                nu[l], nv[l], e[l], l ? "" : "\n");
        if (l)
            fprintf(stderr, ", order %.2f\n", log2(e[l - 1] / e[l]));
        esg_patch_destroy(&p);
        esg_surface_destroy(&s);
        free(u);
        free(v);
    }
    ck_assert_msg(e[2] < e[1] && log2(e[0] / e[1]) >= 3.5 && log2(e[1] / e[2]) >= 3.5,
                  "orders %.2f %.2f", log2(e[0] / e[1]), log2(e[1] / e[2]));
    esg_patch_destroy(&ref);
    esg_surface_destroy(&ex);
}
END_TEST

/* Batches: any order gives the same values as one point at a time; a point
   exactly on an interior knot is C1 with its left neighbourhood. */
START_TEST(test_batch_order_and_c1)
{
    esg_surface_t *ex = builtin("sphere", NULL, 0);
    double dom[4] = {-1.2, 1.2, -3, 3};
    size_t nu = 9, nv = 11;
    double *u = knots(dom[0], dom[1], nu - 1), *v = knots(dom[2], dom[3], nv - 1);
    esg_surface_t *s = build(nu, nv, u, v, from_surface, ex);
    enum { N = 300 };
    double uv[2 * N], out[ESG_EVAL_STRIDE * N];
    srand(777);
    for (int k = 0; k < N; k++) {
        uv[2 * k] = dom[0] + (dom[1] - dom[0]) * rand() / (double)RAND_MAX;
        uv[2 * k + 1] = dom[2] + (dom[3] - dom[2]) * rand() / (double)RAND_MAX;
        /* some exactly on knots, where ruu and rvv jump: the cell chosen
           (the one above the knot) must not depend on the previous point */
        if (k % 3 == 0)
            uv[2 * k] = u[(size_t)rand() % nu];
        if (k % 4 == 0)
            uv[2 * k + 1] = v[(size_t)rand() % nv];
    }
    esg_error_t err = {0};
    ck_assert_int_eq(esg_surface_eval(s, N, uv, out, &err), ESG_OK);
    for (int k = 0; k < N; k++) {
        double one[ESG_EVAL_STRIDE];
        ck_assert_int_eq(esg_surface_eval(s, 1, uv + 2 * k, one, &err), ESG_OK);
        for (int c = 0; c < ESG_EVAL_STRIDE; c++)
            ck_assert_double_eq(out[ESG_EVAL_STRIDE * k + c], one[c]);
    }
    /* r and ru continuous across u = u[4]; r and rv across v = v[5] */
    double at[2] = {u[4], 0.3}, left[2] = {u[4] - 1e-9, 0.3};
    double oa[ESG_EVAL_STRIDE], ol[ESG_EVAL_STRIDE];
    ck_assert_int_eq(esg_surface_eval(s, 1, at, oa, &err), ESG_OK);
    ck_assert_int_eq(esg_surface_eval(s, 1, left, ol, &err), ESG_OK);
    ck_assert(dist3(oa + ESG_R, ol + ESG_R) < 1e-8);
    ck_assert(dist3(oa + ESG_RU, ol + ESG_RU) < 1e-7);
    double at2[2] = {0.2, v[5]}, below[2] = {0.2, v[5] - 1e-9};
    ck_assert_int_eq(esg_surface_eval(s, 1, at2, oa, &err), ESG_OK);
    ck_assert_int_eq(esg_surface_eval(s, 1, below, ol, &err), ESG_OK);
    ck_assert(dist3(oa + ESG_R, ol + ESG_R) < 1e-8);
    ck_assert(dist3(oa + ESG_RV, ol + ESG_RV) < 1e-7);
    /* outside the lattice: ESG_EDOMAIN */
    double outside[2] = {1.3, 0};
    ck_assert_int_eq(esg_surface_eval(s, 1, outside, oa, &err), ESG_EDOMAIN);
    free(u);
    free(v);
    esg_surface_destroy(&s);
    esg_surface_destroy(&ex);
}
END_TEST

/* (d) Missing rows, bad abscissae, NaN data, rows out of range. */
START_TEST(test_errors)
{
    double u[4] = {0, 0.5, 0.7, 2}, v[5] = {-1, 0, 1, 2, 3};
    esg_error_t err = {0};

    double bad_u1[3] = {0, 1, 1}, bad_u2[3] = {0, 2, 1}, bad_u3[3] = {0, NAN, 1};
    const double *bad[3] = {bad_u1, bad_u2, bad_u3};
    for (int k = 0; k < 3; k++) {
        memset(&err, 0, sizeof err);
        ck_assert_ptr_null(esg_lattice_new(3, 5, bad[k], v, &err));
        ck_assert_int_eq(err.status, ESG_EINVAL);
        ck_assert_msg(strstr(err.msg, "u[") != NULL, "%s", err.msg);
        memset(&err, 0, sizeof err);
        ck_assert_ptr_null(esg_lattice_new(4, 3, u, bad[k], &err));
        ck_assert_int_eq(err.status, ESG_EINVAL);
        ck_assert_msg(strstr(err.msg, "v[") != NULL, "%s", err.msg);
    }
    ck_assert_ptr_null(esg_lattice_new(1, 5, u, v, &err));
    ck_assert_int_eq(err.status, ESG_EINVAL);
    ck_assert_ptr_null(esg_lattice_new(4, 5, NULL, v, &err));
    ck_assert_int_eq(err.status, ESG_EINVAL);

    esg_lattice_t *lat = esg_lattice_new(4, 5, u, v, &err);
    ck_assert_ptr_nonnull(lat);
    double row[4 * ESG_LATTICE_STRIDE];
    for (int k = 0; k < 4 * ESG_LATTICE_STRIDE; k++)
        row[k] = 0.1 * k;
    for (size_t j = 0; j < 5; j++)
        if (j != 2)
            ck_assert_int_eq(esg_lattice_put_rows(lat, j, 1, row, &err), ESG_OK);
    ck_assert_int_eq(esg_lattice_put_rows(lat, 0, 1, row, &err), ESG_OK);   /* resent */
    ck_assert_uint_eq(esg_lattice_rows_received(lat), 4);
    esg_surface_t *s = (esg_surface_t *)&err;
    ck_assert_int_eq(esg_lattice_commit(lat, "w", &s, &err), ESG_EINVAL);
    ck_assert_ptr_null(s);
    ck_assert_msg(strstr(err.msg, "row 2") != NULL, "%s", err.msg);

    /* NaN and Inf anywhere in a chunk: refused, nothing stored */
    row[4 * ESG_LATTICE_STRIDE - 1] = NAN;
    ck_assert_int_eq(esg_lattice_put_rows(lat, 2, 1, row, &err), ESG_EINVAL);
    ck_assert_msg(strstr(err.msg, "row 2") != NULL, "%s", err.msg);
    row[4 * ESG_LATTICE_STRIDE - 1] = 0;
    row[5] = INFINITY;
    ck_assert_int_eq(esg_lattice_put_rows(lat, 2, 1, row, &err), ESG_EINVAL);
    row[5] = 0.5;
    ck_assert_uint_eq(esg_lattice_rows_received(lat), 4);
    ck_assert_int_eq(esg_lattice_commit(lat, "w", &s, &err), ESG_EINVAL);

    /* rows out of range */
    ck_assert_int_eq(esg_lattice_put_rows(lat, 5, 1, row, &err), ESG_EINVAL);
    ck_assert_int_eq(esg_lattice_put_rows(lat, 4, 2, row, &err), ESG_EINVAL);
    ck_assert_int_eq(esg_lattice_put_rows(lat, 1, SIZE_MAX, row, &err), ESG_EINVAL);
    ck_assert_int_eq(esg_lattice_put_rows(lat, 2, 1, NULL, &err), ESG_EINVAL);
    ck_assert_uint_eq(esg_lattice_rows_received(lat), 4);

    /* the last row completes it */
    ck_assert_int_eq(esg_lattice_put_rows(lat, 2, 1, row, &err), ESG_OK);
    ck_assert_int_eq(esg_lattice_commit(lat, "w", &s, &err), ESG_OK);
    ck_assert_str_eq(esg_surface_name(s), "w");
    double uv[2] = {0.7, 1}, o[ESG_EVAL_STRIDE];   /* node (2,2) */
    ck_assert_int_eq(esg_surface_eval(s, 1, uv, o, &err), ESG_OK);
    for (int c = 0; c < 3; c++) {
        ck_assert_double_eq(o[ESG_R + c], row[2 * ESG_LATTICE_STRIDE + c]);
        ck_assert_double_eq(o[ESG_RUV + c], row[2 * ESG_LATTICE_STRIDE + 9 + c]);
    }
    esg_surface_destroy(&s);
    esg_lattice_destroy(&lat);
    ck_assert_ptr_null(lat);
}
END_TEST

static Suite *lattice_suite(void)
{
    Suite *s = suite_create("lattice");
    TCase *tc = tcase_create("core");
    tcase_set_timeout(tc, 60);
    tcase_add_test(tc, test_nodes);
    tcase_add_test(tc, test_bicubic_exact);
    tcase_add_test(tc, test_order_wing);
    tcase_add_test(tc, test_order_torus);
    tcase_add_test(tc, test_order_t3_auto);
    tcase_add_test(tc, test_batch_order_and_c1);
    tcase_add_test(tc, test_errors);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(lattice_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
