/* test_builtin.c: the builtin surfaces: analytic derivatives against finite
   differences (every builtin), known values, parameters and their errors. */
#include "esg_builtin.h"

#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define PI 3.14159265358979323846

static esg_surface_t *make(const char *name, const esg_param_t *p, size_t np)
{
    esg_error_t err = {0};
    esg_surface_t *s = NULL;
    esg_status st = esg_builtin_new(name, NULL, p, np, &s, &err);
    ck_assert_msg(st == ESG_OK, "%s: %s", name, err.msg);
    ck_assert_ptr_nonnull(s);
    return s;
}

static void eval1(const esg_surface_t *s, double u, double v, double o[ESG_EVAL_STRIDE])
{
    esg_error_t err = {0};
    double uv[2] = {u, v};
    esg_status st = esg_surface_eval(s, 1, uv, o, &err);
    ck_assert_msg(st == ESG_OK, "%s at (%g,%g): %s", esg_surface_name(s), u, v, err.msg);
}

static double norm3(const double *a) { return sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]); }

static double dist3(const double *a, const double *b)
{
    double d[3] = {a[0] - b[0], a[1] - b[1], a[2] - b[2]};
    return norm3(d);
}

/* Central differences with step h: of r for ru, rv and of ru, rv for the
   second derivatives; errors relative to the largest derivative at the point.
   Truncation ~ h^2 |r'''|, round-off ~ 1e-16 |r| / h: both well below 1e-6. */
static void check_fd(const esg_surface_t *s, double u, double v)
{
    const double h = 1e-6, tol = 1e-6;
    double o[ESG_EVAL_STRIDE], up[ESG_EVAL_STRIDE], um[ESG_EVAL_STRIDE],
        vp[ESG_EVAL_STRIDE], vm[ESG_EVAL_STRIDE];
    eval1(s, u, v, o);
    eval1(s, u + h, v, up);
    eval1(s, u - h, v, um);
    eval1(s, u, v + h, vp);
    eval1(s, u, v - h, vm);
    double scale = 0;
    for (int m = 1; m < 6; m++)
        scale = fmax(scale, norm3(o + 3 * m));
    ck_assert_msg(scale > 0, "%s: all derivatives vanish at (%g,%g)", esg_surface_name(s), u, v);

    /* {analytic offset, source offset, direction (0: u, 1: v), label} */
    static const struct { int at, of, dir; const char *what; } cases[] = {
        {ESG_RU, ESG_R, 0, "ru"},    {ESG_RV, ESG_R, 1, "rv"},
        {ESG_RUU, ESG_RU, 0, "ruu"}, {ESG_RUV, ESG_RU, 1, "ruv (d/dv ru)"},
        {ESG_RUV, ESG_RV, 0, "ruv (d/du rv)"}, {ESG_RVV, ESG_RV, 1, "rvv"},
    };
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
        const double *p = cases[c].dir ? vp : up, *q = cases[c].dir ? vm : um;
        double fd[3];
        for (int x = 0; x < 3; x++)
            fd[x] = (p[cases[c].of + x] - q[cases[c].of + x]) / (2 * h);
        double e = dist3(fd, o + cases[c].at) / scale;
        ck_assert_msg(e < tol,
                      "%s at (%g,%g): %s = (%.12g,%.12g,%.12g), finite difference "
                      "(%.12g,%.12g,%.12g), relative error %.3g",
                      esg_surface_name(s), u, v, cases[c].what, o[cases[c].at],
                      o[cases[c].at + 1], o[cases[c].at + 2], fd[0], fd[1], fd[2], e);
    }
}

/* Interior points at these fractions of the domain. */
static const double frac[][2] = {{0.13, 0.29}, {0.5, 0.5}, {0.71, 0.17}, {0.37, 0.83},
                                 {0.93, 0.61}, {0.05, 0.95}};

static void fd_all_points(const esg_surface_t *s)
{
    double dom[4];
    esg_surface_domain(s, dom);
    for (size_t k = 0; k < sizeof frac / sizeof frac[0]; k++)
        check_fd(s, dom[0] + frac[k][0] * (dom[1] - dom[0]),
                 dom[2] + frac[k][1] * (dom[3] - dom[2]));
}

START_TEST(test_fd_defaults)
{
    const esg_builtin_info_t *info = esg_builtin_info((size_t)_i);
    ck_assert_ptr_nonnull(info);
    esg_surface_t *s = make(info->name, NULL, 0);
    ck_assert_str_eq(esg_surface_name(s), info->name);
    double dom[4];
    esg_surface_domain(s, dom);
    for (int k = 0; k < 4; k++)
        ck_assert_double_eq(dom[k], info->domain[k]);
    fd_all_points(s);
    esg_surface_destroy(&s);
    ck_assert_ptr_null(s);
}
END_TEST

/* Each parameter moved off its default (by +7%, +0.3 when the default is 0,
   or to its other admissible value for the switches), scale 2.5: derivatives
   still match finite differences, so no formula ignores a parameter's
   derivative. */
START_TEST(test_fd_params)
{
    const esg_builtin_info_t *info = esg_builtin_info((size_t)_i);
    esg_param_t p[ESG_BUILTIN_MAX_PARAMS + 1];
    size_t np = 0;
    for (size_t k = 0; k < info->nparams; k++) {
        const char *key = info->param_names[k];
        double d = info->param_defaults[k], val = d == 0 ? 0.3 : 1.07 * d;
        if (strcmp(key, "sweep") == 0)
            val = d == 0 ? 1 : 0;
        else if (strcmp(key, "axis") == 0)
            val = 0;
        else if (strcmp(key, "amp") == 0)
            val = 0.1;
        else if (strcmp(key, "side") == 0)
            val = -1;
        p[np++] = (esg_param_t){key, val};
    }
    p[np++] = (esg_param_t){"scale", 2.5};
    esg_surface_t *s = make(info->name, p, np);
    fd_all_points(s);
    esg_surface_destroy(&s);
}
END_TEST

/* scale multiplies r and every derivative. */
START_TEST(test_scale)
{
    const esg_builtin_info_t *info = esg_builtin_info((size_t)_i);
    esg_param_t p = {"scale", 1000};
    esg_surface_t *a = make(info->name, NULL, 0), *b = make(info->name, &p, 1);
    double dom[4];
    esg_surface_domain(a, dom);
    double u = dom[0] + 0.3 * (dom[1] - dom[0]), v = dom[2] + 0.6 * (dom[3] - dom[2]);
    double oa[ESG_EVAL_STRIDE], ob[ESG_EVAL_STRIDE];
    eval1(a, u, v, oa);
    eval1(b, u, v, ob);
    for (int k = 0; k < ESG_EVAL_STRIDE; k++)
        ck_assert_msg(fabs(ob[k] - 1000 * oa[k]) <= 1e-12 * fabs(1000 * oa[k]),
                      "%s: component %d: %.17g vs 1000 * %.17g", info->name, k, ob[k], oa[k]);
    ck_assert_msg(norm3(ob) > 0 || norm3(oa) == 0, "%s: scaled r vanished", info->name);
    esg_surface_destroy(&a);
    esg_surface_destroy(&b);
}
END_TEST

/* A batch gives the same as one point at a time; out-of-domain points give
   ESG_EDOMAIN. */
START_TEST(test_batch_and_domain)
{
    const esg_builtin_info_t *info = esg_builtin_info((size_t)_i);
    esg_surface_t *s = make(info->name, NULL, 0);
    double dom[4];
    esg_surface_domain(s, dom);
    enum { N = 6 };
    double uv[2 * N], out[ESG_EVAL_STRIDE * N], one[ESG_EVAL_STRIDE];
    for (int k = 0; k < N; k++) {
        uv[2 * k] = dom[0] + frac[k][0] * (dom[1] - dom[0]);
        uv[2 * k + 1] = dom[2] + frac[k][1] * (dom[3] - dom[2]);
    }
    esg_error_t err = {0};
    ck_assert_int_eq(esg_surface_eval(s, N, uv, out, &err), ESG_OK);
    for (int k = 0; k < N; k++) {
        eval1(s, uv[2 * k], uv[2 * k + 1], one);
        for (int c = 0; c < ESG_EVAL_STRIDE; c++)
            ck_assert_double_eq(out[ESG_EVAL_STRIDE * k + c], one[c]);
    }
    double bad[4][2] = {{dom[0] - 0.01 * (dom[1] - dom[0]), dom[2]},
                        {dom[1] + 0.01 * (dom[1] - dom[0]), dom[3]},
                        {dom[0], dom[2] - 0.01 * (dom[3] - dom[2])},
                        {dom[1], dom[3] + 0.01 * (dom[3] - dom[2])}};
    for (int k = 0; k < 4; k++) {
        memset(&err, 0, sizeof err);
        ck_assert_int_eq(esg_surface_eval(s, 1, bad[k], one, &err), ESG_EDOMAIN);
        ck_assert_ptr_nonnull(strstr(err.msg, info->name));
    }
    /* the corners themselves are inside */
    double corner[2] = {dom[1], dom[3]};
    ck_assert_int_eq(esg_surface_eval(s, 1, corner, one, &err), ESG_OK);
    esg_surface_destroy(&s);
}
END_TEST

/* Unknown key, NaN, Inf and scale <= 0 are rejected, naming key and surface. */
START_TEST(test_bad_params)
{
    const esg_builtin_info_t *info = esg_builtin_info((size_t)_i);
    struct { esg_param_t p; const char *needle; } bad[] = {
        {{"no_such_key", 1}, "no_such_key"},
        {{"scale", NAN}, "scale"},
        {{"scale", INFINITY}, "scale"},
        {{"scale", 0}, "scale"},
        {{"scale", -2}, "scale"},
        {{"umin", NAN}, "umin"},
        {{"vmax", -INFINITY}, "vmax"},
        {{"umax", info->domain[0]}, "umax"},
        {{"vmin", info->domain[3]}, "vmin"},
    };
    for (size_t k = 0; k < sizeof bad / sizeof bad[0]; k++) {
        esg_error_t err = {0};
        esg_surface_t *s = (esg_surface_t *)&err;   /* must be reset to NULL */
        esg_status st = esg_builtin_new(info->name, NULL, &bad[k].p, 1, &s, &err);
        ck_assert_msg(st == ESG_EINVAL, "%s: %s = %g accepted", info->name, bad[k].p.key,
                      bad[k].p.value);
        ck_assert_int_eq(err.status, ESG_EINVAL);
        ck_assert_ptr_null(s);
        ck_assert_msg(strstr(err.msg, bad[k].needle) && strstr(err.msg, info->name),
                      "message '%s' should name '%s' and '%s'", err.msg, bad[k].needle,
                      info->name);
    }
    for (size_t k = 0; k < info->nparams; k++) {
        esg_param_t p = {info->param_names[k], NAN};
        esg_error_t err = {0};
        esg_surface_t *s = NULL;
        ck_assert_int_eq(esg_builtin_new(info->name, NULL, &p, 1, &s, &err), ESG_EINVAL);
        ck_assert_ptr_null(s);
        ck_assert_ptr_nonnull(strstr(err.msg, info->param_names[k]));
    }
    /* a key given twice */
    esg_param_t twice[2] = {{"scale", 2}, {"scale", 3}};
    esg_error_t err = {0};
    esg_surface_t *s = NULL;
    ck_assert_int_eq(esg_builtin_new(info->name, NULL, twice, 2, &s, &err), ESG_EINVAL);
    ck_assert_ptr_nonnull(strstr(err.msg, "twice"));
}
END_TEST

START_TEST(test_registry)
{
    const char *expect[] = {"plane", "distorted_plane", "polar_plane", "wing_p1", "wing_side",
                            "wing_p2",
                            "saddle", "wavy_plane", "monkey_saddle",
                            "monkey_saddle_reparam", "sphere", "sphere_warped", "hyperboloid",
                            "mobius",
                            "cylinder", "torus"};
    size_t n = sizeof expect / sizeof expect[0];
    ck_assert_uint_eq(esg_builtin_count(), n);
    for (size_t k = 0; k < n; k++) {
        const esg_builtin_info_t *info = esg_builtin_find(expect[k]);
        ck_assert_msg(info != NULL, "builtin '%s' missing", expect[k]);
        ck_assert_str_eq(info->name, expect[k]);
        ck_assert_ptr_nonnull(info->formula);
        ck_assert(info->nparams <= ESG_BUILTIN_MAX_PARAMS);
    }
    ck_assert_ptr_null(esg_builtin_info(n));
    ck_assert_ptr_null(esg_builtin_find("Plane"));
    ck_assert_ptr_null(esg_builtin_find("nope"));
    ck_assert_ptr_null(esg_builtin_find(NULL));

    esg_error_t err = {0};
    esg_surface_t *s = NULL;
    ck_assert_int_eq(esg_builtin_new("nope", NULL, NULL, 0, &s, &err), ESG_EINVAL);
    ck_assert_ptr_nonnull(strstr(err.msg, "nope"));
    ck_assert_ptr_null(s);

    ck_assert_int_eq(esg_builtin_new("sphere", "ball", NULL, 0, &s, &err), ESG_OK);
    ck_assert_str_eq(esg_surface_name(s), "ball");
    esg_surface_destroy(&s);
    esg_surface_destroy(&s);   /* twice is safe */
}
END_TEST

/* Values with known answers. */
static void expect_r(const char *name, const esg_param_t *p, size_t np, double u, double v,
                     double x, double y, double z)
{
    esg_surface_t *s = make(name, p, np);
    double o[ESG_EVAL_STRIDE], want[3] = {x, y, z};
    eval1(s, u, v, o);
    ck_assert_msg(dist3(o, want) < 1e-14 * (1 + norm3(want)),
                  "%s(%g,%g) = (%.17g,%.17g,%.17g), expected (%.17g,%.17g,%.17g)", name, u, v,
                  o[0], o[1], o[2], x, y, z);
    esg_surface_destroy(&s);
}

static double naca0012(double x)
{
    return 0.6 * (0.2969 * sqrt(x) - 0.126 * x - 0.3537 * x * x + 0.2843 * pow(x, 3) -
                  0.1015 * pow(x, 4));
}

START_TEST(test_known_values)
{
    expect_r("plane", NULL, 0, 0.25, 0.75, 0.25, 0.75, 0);
    expect_r("distorted_plane", NULL, 0, 1, 0.25, 1, 0.25 - 0.15, 0);
    expect_r("polar_plane", NULL, 0, 2, PI / 2, 2 * cos(PI / 2), 2, 0);
    expect_r("saddle", NULL, 0, 3, -1, 3, -1, 8);
    expect_r("wavy_plane", NULL, 0, 1, PI / 8, 3 + PI / 8 - 0.3, PI / 8 + 0.3, 3);
    expect_r("monkey_saddle", NULL, 0, 0.5, -1, 0.5, -1, 0.125 - 1.5);
    expect_r("monkey_saddle_reparam", NULL, 0, 1, 1, 1, 1, -2);
    expect_r("sphere", NULL, 0, PI / 2, 0.3, cos(PI / 2) * cos(0.3), cos(PI / 2) * sin(0.3), 1);
    expect_r("hyperboloid", NULL, 0, PI / 2, 0, cos(PI / 2), 1, 0);
    expect_r("mobius", NULL, 0, 1, 0, 1.5, 0, 0);
    expect_r("mobius", NULL, 0, 1, PI, -1, sin(PI), 0.5);
    esg_param_t tor[2] = {{"R", 3}, {"r", 0.5}};
    expect_r("torus", tor, 2, 0, PI / 2, 3 + 0.5 * cos(PI / 2), 0, 0.5);
    /* NACA 0012 as coded here, in x: the two parameterizations meet it at
       x = u^2 and x = u; these coefficients close the trailing edge, Y(1) = 0 */
    double x = 0.3, yx = naca0012(x), u1 = sqrt(x);
    expect_r("wing_p1", NULL, 0, u1, 0.5, x, yx, 1);
    expect_r("wing_p2", NULL, 0, x, 0.5, x, yx, 1);
    expect_r("wing_p2", NULL, 0, 1, 0, 1, 0, 0);
    ck_assert_double_eq_tol(naca0012(1), 0, 1e-16);
    /* swept at the root (v = 0, q = 1) is the unswept section; at the tip
       v = 1, q = 1/4: x = (1 + 3)/4 + 1 = 2 at the trailing edge */
    esg_param_t sw = {"sweep", 1};
    expect_r("wing_p1", &sw, 1, u1, 0, x, yx, 0);
    expect_r("wing_p2", &sw, 1, x, 1, 0.25 * x + 0.75 + 1, 0.25 * yx, 2);
    expect_r("wing_p1", &sw, 1, 1, 1, 2, 0, 2);
    /* cylinder: the three axes and the offset */
    esg_param_t c0[3] = {{"axis", 0}, {"R", 2}, {"x0", 5}};
    expect_r("cylinder", c0, 3, 0, 7, 12, 2, 0);
    esg_param_t c1[2] = {{"axis", 1}, {"y0", -1}};
    expect_r("cylinder", c1, 2, PI / 2, 3, 1, 2, cos(PI / 2));
    esg_param_t c2[2] = {{"axis", 2}, {"z0", 0.5}};
    expect_r("cylinder", c2, 2, 0, -3, 1, 0, -2.5);
}
END_TEST

/* Two parameterizations of one surface agree pointwise: wing_p1(u) =
   wing_p2(u^2) (swept and unswept), monkey_saddle_reparam(p,q) =
   monkey_saddle((p+p^3)/2, (3q+q^3)/4), and their chain rules hold. */
START_TEST(test_reparam_consistency)
{
    for (int sweep = 0; sweep <= 1; sweep++) {
        esg_param_t p = {"sweep", sweep};
        esg_surface_t *a = make("wing_p1", &p, 1), *b = make("wing_p2", &p, 1);
        for (double u = 0.15; u < 1; u += 0.17)
            for (double v = 0.05; v < 1; v += 0.3) {
                double oa[ESG_EVAL_STRIDE], ob[ESG_EVAL_STRIDE];
                eval1(a, u, v, oa);
                eval1(b, u * u, v, ob);
                ck_assert_msg(dist3(oa, ob) < 1e-14, "wing r differs at u=%g v=%g", u, v);
                /* r_u1 = r_u2 * 2u, r_v equal */
                double ru[3] = {2 * u * ob[ESG_RU], 2 * u * ob[ESG_RU + 1],
                                2 * u * ob[ESG_RU + 2]};
                ck_assert(dist3(oa + ESG_RU, ru) < 1e-13);
                ck_assert(dist3(oa + ESG_RV, ob + ESG_RV) < 1e-13);
            }
        esg_surface_destroy(&a);
        esg_surface_destroy(&b);
    }
    esg_surface_t *m = make("monkey_saddle", NULL, 0), *mr = make("monkey_saddle_reparam", NULL, 0);
    for (double pp = -0.9; pp < 1; pp += 0.3)
        for (double qq = -0.8; qq < 1; qq += 0.4) {
            double o1[ESG_EVAL_STRIDE], o2[ESG_EVAL_STRIDE];
            eval1(mr, pp, qq, o1);
            eval1(m, (pp + pp * pp * pp) / 2, (3 * qq + qq * qq * qq) / 4, o2);
            ck_assert(dist3(o1, o2) < 1e-15);
        }
    esg_surface_destroy(&m);
    esg_surface_destroy(&mr);
    /* sphere_warped(u, v) = sphere(u + a sin 4u, v + b sin 2v), a = 0.1, b = 0.2 */
    esg_surface_t *sp = make("sphere", NULL, 0), *sw = make("sphere_warped", NULL, 0);
    for (double u = -1.5; u < 1.6; u += 0.3)
        for (double v = -6; v < 6.2; v += 0.7) {
            double o1[ESG_EVAL_STRIDE], o2[ESG_EVAL_STRIDE];
            eval1(sw, u, v, o1);
            eval1(sp, u + 0.1 * sin(4 * u), v + 0.2 * sin(2 * v), o2);
            ck_assert(dist3(o1, o2) < 1e-15);
        }
    esg_surface_destroy(&sp);
    esg_surface_destroy(&sw);
}
END_TEST

/* Surface-specific ranges. */
static void expect_reject(const char *name, const esg_param_t *p, size_t np, const char *key)
{
    esg_error_t err = {0};
    esg_surface_t *s = NULL;
    esg_status st = esg_builtin_new(name, NULL, p, np, &s, &err);
    ck_assert_msg(st == ESG_EINVAL, "%s: %s = %g accepted", name, p[np - 1].key,
                  p[np - 1].value);
    ck_assert_ptr_null(s);
    ck_assert_msg(strstr(err.msg, key) && strstr(err.msg, name), "message '%s' lacks '%s'",
                  err.msg, key);
}

START_TEST(test_ranges)
{
    esg_param_t t1[2] = {{"R", 2}, {"r", 2}};
    expect_reject("torus", t1, 2, "'r'");
    esg_param_t t2[2] = {{"R", 1}, {"r", 1.5}};
    expect_reject("torus", t2, 2, "'r'");
    esg_param_t ws1[1] = {{"side", 0.5}};
    expect_reject("wing_side", ws1, 1, "'side'");
    esg_param_t sw1[1] = {{"a", 0.3}};
    expect_reject("sphere_warped", sw1, 1, "'a'");
    esg_param_t t3[1] = {{"r", 2}};   /* default R = 2 */
    expect_reject("torus", t3, 1, "'r'");
    esg_param_t t4[1] = {{"R", -1}};
    expect_reject("torus", t4, 1, "'R'");
    esg_param_t sp[1] = {{"R", 0}};
    expect_reject("sphere", sp, 1, "'R'");
    esg_param_t cy[1] = {{"axis", 3}};
    expect_reject("cylinder", cy, 1, "'axis'");
    esg_param_t cy2[1] = {{"axis", 0.5}};
    expect_reject("cylinder", cy2, 1, "'axis'");
    esg_param_t w1[1] = {{"sweep", 0.5}};
    expect_reject("wing_p1", w1, 1, "'sweep'");
    esg_param_t w2[1] = {{"t", 0}};
    expect_reject("wing_p2", w2, 1, "'t'");
    esg_param_t w3[1] = {{"span", -2}};
    expect_reject("wing_p1", w3, 1, "'span'");
    esg_param_t w4[1] = {{"umin", 0}};
    expect_reject("wing_p2", w4, 1, "'umin'");
    esg_param_t d1[1] = {{"amp", 0.16}};
    expect_reject("distorted_plane", d1, 1, "'amp'");
    /* just inside the limits is accepted */
    esg_param_t ok[2] = {{"R", 2}, {"r", 1.999}};
    esg_surface_t *s = make("torus", ok, 2);
    esg_surface_destroy(&s);
    esg_param_t ok2[1] = {{"umin", -1}};
    s = make("wing_p1", ok2, 1);
    fd_all_points(s);   /* through u = 0: the lower surface */
    esg_surface_destroy(&s);
}
END_TEST

/* Domain overrides take effect and are enforced by esg_surface_eval. */
START_TEST(test_domain_override)
{
    esg_param_t p[4] = {{"umin", -1}, {"umax", 1}, {"vmin", -0.5}, {"vmax", 0.5}};
    esg_surface_t *s = make("sphere", p, 4);
    double dom[4];
    esg_surface_domain(s, dom);
    ck_assert_double_eq(dom[0], -1);
    ck_assert_double_eq(dom[1], 1);
    ck_assert_double_eq(dom[2], -0.5);
    ck_assert_double_eq(dom[3], 0.5);
    double uv[2] = {0, 0.6}, o[ESG_EVAL_STRIDE];
    esg_error_t err = {0};
    ck_assert_int_eq(esg_surface_eval(s, 1, uv, o, &err), ESG_EDOMAIN);
    esg_surface_destroy(&s);
}
END_TEST

static Suite *builtin_suite(void)
{
    Suite *s = suite_create("builtin");
    int n = (int)esg_builtin_count();
    TCase *tc = tcase_create("every builtin");
    tcase_add_loop_test(tc, test_fd_defaults, 0, n);
    tcase_add_loop_test(tc, test_fd_params, 0, n);
    tcase_add_loop_test(tc, test_scale, 0, n);
    tcase_add_loop_test(tc, test_batch_and_domain, 0, n);
    tcase_add_loop_test(tc, test_bad_params, 0, n);
    suite_add_tcase(s, tc);
    TCase *tk = tcase_create("specific");
    tcase_add_test(tk, test_registry);
    tcase_add_test(tk, test_known_values);
    tcase_add_test(tk, test_reparam_consistency);
    tcase_add_test(tk, test_ranges);
    tcase_add_test(tk, test_domain_override);
    suite_add_tcase(s, tk);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(builtin_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
