/* esg_builtin.c: the analytic surfaces of METHOD §8 with exact first and
   second derivatives, their parameters and their validation. */
#include "esg_builtin.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define PI 3.14159265358979323846

/* Fills o[18] = r, ru, rv, ruu, ruv, rvv at (u,v); p holds the surface's own
   parameters in the order of its info.param_names. */
typedef void (*builtin_fn)(const double *p, double u, double v, double *o);

/* Checks a surface's own parameters (p, as above) and its final domain;
   returns ESG_OK or fills err naming the parameter. */
typedef esg_status (*builtin_check)(const char *name, const double *p, const double dom[4],
                                    esg_error_t *err);

typedef struct {
    esg_builtin_info_t info;   /* public description                        */
    builtin_fn fn;             /* unscaled evaluator                        */
    builtin_check check;       /* own-parameter validation; NULL: any finite */
} builtin_t;

typedef struct {
    const builtin_t *b;                   /* borrowed, static            */
    double p[ESG_BUILTIN_MAX_PARAMS];     /* own parameters, final values */
    double scale;                         /* r and derivatives times this */
} builtin_ctx_t;

static void set3(double *o, double x, double y, double z)
{
    o[0] = x;
    o[1] = y;
    o[2] = z;
}

/* ---- evaluators ------------------------------------------------------- */

/* p: ox, oy, oz, ax, ay, az, bx, by, bz: r = o + u a + v b (defaults: the
   xy plane r = (u, v, 0)). */
static void ev_plane(const double *p, double u, double v, double *o)
{
    memset(o, 0, ESG_EVAL_STRIDE * sizeof *o);
    for (int k = 0; k < 3; k++) {
        o[ESG_R + k] = p[k] + u * p[3 + k] + v * p[6 + k];
        o[ESG_RU + k] = p[3 + k];
        o[ESG_RV + k] = p[6 + k];
    }
}

/* p: amp */
static void ev_distorted_plane(const double *p, double u, double v, double *o)
{
    double a = p[0], w = 2 * PI, sw = sin(w * v), cw = cos(w * v);
    memset(o, 0, ESG_EVAL_STRIDE * sizeof *o);
    set3(o + ESG_R, 0.5 * (u + u * u * u), v - a * sw, 0);
    o[ESG_RU] = 0.5 * (1 + 3 * u * u);
    o[ESG_RV + 1] = 1 - a * w * cw;
    o[ESG_RUU] = 3 * u;
    o[ESG_RVV + 1] = a * w * w * sw;
}

static void ev_polar_plane(const double *p, double u, double v, double *o)
{
    (void)p;
    double c = cos(v), s = sin(v);
    set3(o + ESG_R, u * c, u * s, 0);
    set3(o + ESG_RU, c, s, 0);
    set3(o + ESG_RV, -u * s, u * c, 0);
    set3(o + ESG_RUU, 0, 0, 0);
    set3(o + ESG_RUV, -s, c, 0);
    set3(o + ESG_RVV, -u * c, -u * s, 0);
}

/* NACA 00xx coefficients of sqrt(x), x, x^2, x^3, x^4. */
static const double naca[5] = {0.2969, -0.126, -0.3537, 0.2843, -0.1015};

/* Airfoil (X, Y) and its u-derivatives for the two parameterizations. */
static void airfoil_p1(double t, double u, double X[3], double Y[3])
{
    /* x = u^2, so sqrt(x) = u and Y is a polynomial in u */
    double c = t / 0.2, u2 = u * u, u3 = u2 * u, u4 = u2 * u2, u5 = u4 * u, u6 = u4 * u2,
           u7 = u6 * u, u8 = u4 * u4;
    X[0] = u2;
    X[1] = 2 * u;
    X[2] = 2;
    Y[0] = c * (naca[0] * u + naca[1] * u2 + naca[2] * u4 + naca[3] * u6 + naca[4] * u8);
    Y[1] = c * (naca[0] + 2 * naca[1] * u + 4 * naca[2] * u3 + 6 * naca[3] * u5 +
                8 * naca[4] * u7);
    Y[2] = c * (2 * naca[1] + 12 * naca[2] * u2 + 30 * naca[3] * u4 + 56 * naca[4] * u6);
}

static void airfoil_p2(double t, double u, double X[3], double Y[3])
{
    double c = t / 0.2, sq = sqrt(u), u2 = u * u, u3 = u2 * u, u4 = u2 * u2;
    X[0] = u;
    X[1] = 1;
    X[2] = 0;
    Y[0] = c * (naca[0] * sq + naca[1] * u + naca[2] * u2 + naca[3] * u3 + naca[4] * u4);
    Y[1] = c * (naca[0] / (2 * sq) + naca[1] + 2 * naca[2] * u + 3 * naca[3] * u2 +
                4 * naca[4] * u3);
    Y[2] = c * (-naca[0] / (4 * sq * u) + 2 * naca[2] + 6 * naca[3] * u + 12 * naca[4] * u2);
}

/* METHOD §8 T2/T3. p: t, span, sweep, p. Unswept r = (X, Y, b v); swept
   (s = v, q = (1+s)^-p) r = (q X + 1 - q + s, q Y, b s). */
static void wing(const double *p, const double X[3], const double Y[3], double v, double *o)
{
    double b = p[1];
    if (p[2] == 0) {
        set3(o + ESG_R, X[0], Y[0], b * v);
        set3(o + ESG_RU, X[1], Y[1], 0);
        set3(o + ESG_RV, 0, 0, b);
        set3(o + ESG_RUU, X[2], Y[2], 0);
        set3(o + ESG_RUV, 0, 0, 0);
        set3(o + ESG_RVV, 0, 0, 0);
        return;
    }
    double e = p[3], s1 = 1 + v;
    double q = pow(s1, -e), q1 = -e * q / s1, q2 = e * (e + 1) * q / (s1 * s1);
    set3(o + ESG_R, q * X[0] + (1 - q) + v, q * Y[0], b * v);
    set3(o + ESG_RU, q * X[1], q * Y[1], 0);
    set3(o + ESG_RV, q1 * (X[0] - 1) + 1, q1 * Y[0], b);
    set3(o + ESG_RUU, q * X[2], q * Y[2], 0);
    set3(o + ESG_RUV, q1 * X[1], q1 * Y[1], 0);
    set3(o + ESG_RVV, q2 * (X[0] - 1), q2 * Y[0], 0);
}

static void ev_wing_p1(const double *p, double u, double v, double *o)
{
    double X[3], Y[3];
    airfoil_p1(p[0], u, X, Y);
    wing(p, X, Y, v, o);
}

/* p: t, span, sweep, p, side. One side of the T2/T3 wing (its
   coefficients close the trailing edge, Y(1) = 0), x = u^2, Y times side:
   the sides +1 and -1 meet tangentially at the leading edge u = 0 and at
   an angle at u = 1. */
static void ev_wing_side(const double *p, double u, double v, double *o)
{
    double X[3], Y[3];
    airfoil_p1(p[0], u, X, Y);
    for (int k = 0; k < 3; k++)
        Y[k] *= p[4];
    wing(p, X, Y, v, o);
}

static void ev_wing_p2(const double *p, double u, double v, double *o)
{
    double X[3], Y[3];
    airfoil_p2(p[0], u, X, Y);
    wing(p, X, Y, v, o);
}

static void ev_saddle(const double *p, double u, double v, double *o)
{
    (void)p;
    set3(o + ESG_R, u, v, u * u - v * v);
    set3(o + ESG_RU, 1, 0, 2 * u);
    set3(o + ESG_RV, 0, 1, -2 * v);
    set3(o + ESG_RUU, 0, 0, 2);
    set3(o + ESG_RUV, 0, 0, 0);
    set3(o + ESG_RVV, 0, 0, -2);
}

/* p: h, k. (u,v) = (a,b). */
static void ev_wavy_plane(const double *p, double a, double b, double *o)
{
    double h = p[0], k = p[1], s = sin(k * b), c = cos(k * b);
    set3(o + ESG_R, 3 + b - h * s, b + h * s, 2 + a);
    set3(o + ESG_RU, 0, 0, 1);
    set3(o + ESG_RV, 1 - h * k * c, 1 + h * k * c, 0);
    set3(o + ESG_RUU, 0, 0, 0);
    set3(o + ESG_RUV, 0, 0, 0);
    set3(o + ESG_RVV, h * k * k * s, -h * k * k * s, 0);
}

static void ev_monkey_saddle(const double *p, double u, double v, double *o)
{
    (void)p;
    set3(o + ESG_R, u, v, u * u * u - 3 * u * v * v);
    set3(o + ESG_RU, 1, 0, 3 * u * u - 3 * v * v);
    set3(o + ESG_RV, 0, 1, -6 * u * v);
    set3(o + ESG_RUU, 0, 0, 6 * u);
    set3(o + ESG_RUV, 0, 0, -6 * v);
    set3(o + ESG_RVV, 0, 0, -6 * u);
}

/* o = b through a separable change of parameters u(p), v(q) with
   derivatives u1, u2 and v1, v2: r_pp = ruu u'^2 + ru u'', r_pq = ruv u' v'. */
static void separable(const double *b, double u1, double u2, double v1, double v2, double *o)
{
    for (int c = 0; c < 3; c++) {
        o[ESG_R + c] = b[ESG_R + c];
        o[ESG_RU + c] = b[ESG_RU + c] * u1;
        o[ESG_RV + c] = b[ESG_RV + c] * v1;
        o[ESG_RUU + c] = b[ESG_RUU + c] * u1 * u1 + b[ESG_RU + c] * u2;
        o[ESG_RUV + c] = b[ESG_RUV + c] * u1 * v1;
        o[ESG_RVV + c] = b[ESG_RVV + c] * v1 * v1 + b[ESG_RV + c] * v2;
    }
}

/* The monkey saddle through u = (p+p^3)/2, v = (3q+q^3)/4. */
static void ev_monkey_saddle_reparam(const double *p, double pp, double qq, double *o)
{
    double u = 0.5 * (pp + pp * pp * pp), u1 = 0.5 * (1 + 3 * pp * pp), u2 = 3 * pp;
    double v = 0.25 * (3 * qq + qq * qq * qq), v1 = 0.75 * (1 + qq * qq), v2 = 1.5 * qq;
    double b[ESG_EVAL_STRIDE];
    ev_monkey_saddle(p, u, v, b);
    separable(b, u1, u2, v1, v2, o);
}

static void ev_sphere(const double *p, double u, double v, double *o);

/* p: R, a, b. The sphere at latitude u + a sin 4u, longitude v + b sin 2v:
   the same lines u = 0, +-pi/4, +-pi/2 and v = k pi/2 as the usual angles,
   points in between moved. */
static void ev_sphere_warped(const double *p, double u, double v, double *o)
{
    const double a = p[1], bb = p[2];
    double b[ESG_EVAL_STRIDE];
    ev_sphere(p, u + a * sin(4 * u), v + bb * sin(2 * v), b);
    separable(b, 1 + 4 * a * cos(4 * u), -16 * a * sin(4 * u), 1 + 2 * bb * cos(2 * v),
              -4 * bb * sin(2 * v), o);
}

/* p: R. u latitude, v longitude. */
static void ev_sphere(const double *p, double u, double v, double *o)
{
    double R = p[0], cu = cos(u), su = sin(u), cv = cos(v), sv = sin(v);
    set3(o + ESG_R, R * cu * cv, R * cu * sv, R * su);
    set3(o + ESG_RU, -R * su * cv, -R * su * sv, R * cu);
    set3(o + ESG_RV, -R * cu * sv, R * cu * cv, 0);
    set3(o + ESG_RUU, -R * cu * cv, -R * cu * sv, -R * su);
    set3(o + ESG_RUV, R * su * sv, -R * su * cv, 0);
    set3(o + ESG_RVV, -R * cu * cv, -R * cu * sv, 0);
}

static void ev_hyperboloid(const double *p, double u, double v, double *o)
{
    (void)p;
    double cu = cos(u), su = sin(u), ch = cosh(v), sh = sinh(v);
    set3(o + ESG_R, ch * cu, ch * su, sh);
    set3(o + ESG_RU, -ch * su, ch * cu, 0);
    set3(o + ESG_RV, sh * cu, sh * su, ch);
    set3(o + ESG_RUU, -ch * cu, -ch * su, 0);
    set3(o + ESG_RUV, -sh * su, sh * cu, 0);
    set3(o + ESG_RVV, ch * cu, ch * su, sh);
}

/* w = 1 + (u/2) cos(v/2), r = (w cos v, w sin v, (u/2) sin(v/2)). */
static void ev_mobius(const double *p, double u, double v, double *o)
{
    (void)p;
    double c2 = cos(0.5 * v), s2 = sin(0.5 * v), c = cos(v), s = sin(v);
    double w = 1 + 0.5 * u * c2, wu = 0.5 * c2, wv = -0.25 * u * s2, wuv = -0.25 * s2,
           wvv = -0.125 * u * c2;
    set3(o + ESG_R, w * c, w * s, 0.5 * u * s2);
    set3(o + ESG_RU, wu * c, wu * s, 0.5 * s2);
    set3(o + ESG_RV, wv * c - w * s, wv * s + w * c, 0.25 * u * c2);
    set3(o + ESG_RUU, 0, 0, 0);
    set3(o + ESG_RUV, wuv * c - wu * s, wuv * s + wu * c, 0.25 * c2);
    set3(o + ESG_RVV, wvv * c - 2 * wv * s - w * c, wvv * s + 2 * wv * c - w * s,
         -0.125 * u * s2);
}

/* p: R, axis, x0, y0, z0. The local form (R cos u, R sin u, v) is rotated
   cyclically so that v runs along coordinate `axis`: axis 2 gives
   (R cos u, R sin u, v), 0 gives (v, R cos u, R sin u), 1 gives
   (R sin u, v, R cos u); then (x0, y0, z0) is added. */
static void ev_cylinder(const double *p, double u, double v, double *o)
{
    double R = p[0], c = cos(u), s = sin(u);
    int ax = (int)p[1], ic = (ax + 1) % 3, is = (ax + 2) % 3;
    memset(o, 0, ESG_EVAL_STRIDE * sizeof *o);
    o[ESG_R + ic] = R * c;
    o[ESG_R + is] = R * s;
    o[ESG_R + ax] = v;
    o[ESG_RU + ic] = -R * s;
    o[ESG_RU + is] = R * c;
    o[ESG_RV + ax] = 1;
    o[ESG_RUU + ic] = -R * c;
    o[ESG_RUU + is] = -R * s;
    for (int k = 0; k < 3; k++)
        o[ESG_R + k] += p[2 + k];
}

/* p: R, r. */
static void ev_torus(const double *p, double u, double v, double *o)
{
    double R = p[0], r = p[1], cu = cos(u), su = sin(u), cv = cos(v), sv = sin(v);
    double rho = R + r * cv;
    set3(o + ESG_R, rho * cu, rho * su, r * sv);
    set3(o + ESG_RU, -rho * su, rho * cu, 0);
    set3(o + ESG_RV, -r * sv * cu, -r * sv * su, r * cv);
    set3(o + ESG_RUU, -rho * cu, -rho * su, 0);
    set3(o + ESG_RUV, r * sv * su, -r * sv * cu, 0);
    set3(o + ESG_RVV, -r * cv * cu, -r * cv * su, -r * sv);
}

/* ---- parameter checks ------------------------------------------------- */

static esg_status ck_distorted_plane(const char *name, const double *p, const double dom[4],
                                     esg_error_t *err)
{
    (void)dom;
    /* y_v = 1 - 2 pi amp cos(2 pi v) must not vanish */
    if (!(fabs(p[0]) < 1 / (2 * PI)))
        return esg_error_set(err, ESG_EINVAL,
                             "builtin '%s': parameter 'amp' = %g must satisfy |amp| < 1/(2 pi)",
                             name, p[0]);
    return ESG_OK;
}

static esg_status ck_wing(const char *name, const double *p, const double dom[4],
                          esg_error_t *err)
{
    if (!(p[0] > 0 && p[0] <= 1))
        return esg_error_set(err, ESG_EINVAL,
                             "builtin '%s': parameter 't' = %g must lie in (0, 1]", name, p[0]);
    if (!(p[1] > 0))
        return esg_error_set(err, ESG_EINVAL,
                             "builtin '%s': parameter 'span' = %g must be > 0", name, p[1]);
    if (p[2] != 0 && p[2] != 1)
        return esg_error_set(err, ESG_EINVAL,
                             "builtin '%s': parameter 'sweep' = %g must be 0 or 1", name, p[2]);
    if (!(p[3] >= 0))
        return esg_error_set(err, ESG_EINVAL,
                             "builtin '%s': parameter 'p' = %g must be >= 0", name, p[3]);
    if (p[2] == 1 && !(dom[2] > -1))
        return esg_error_set(err, ESG_EINVAL,
                             "builtin '%s': parameter 'vmin' = %g must be > -1 when swept",
                             name, dom[2]);
    return ESG_OK;
}

static esg_status ck_wing_side(const char *name, const double *p, const double dom[4],
                               esg_error_t *err)
{
    esg_status st = ck_wing(name, p, dom, err);
    if (st == ESG_OK && p[4] != 1 && p[4] != -1)
        return esg_error_set(err, ESG_EINVAL,
                             "builtin '%s': parameter 'side' = %g must be 1 (upper) or -1 "
                             "(lower)",
                             name, p[4]);
    return st;
}

/* x = u^2 is smooth through u = 0 (u < 0 gives the lower surface), so
   wing_p1 takes any u; x = u has sqrt(u), so wing_p2 needs u > 0. */
static esg_status ck_wing_p2(const char *name, const double *p, const double dom[4],
                             esg_error_t *err)
{
    esg_status st = ck_wing(name, p, dom, err);
    if (st != ESG_OK)
        return st;
    if (!(dom[0] > 0))
        return esg_error_set(err, ESG_EINVAL,
                             "builtin '%s': parameter 'umin' = %g must be > 0 (x = u, sqrt(x))",
                             name, dom[0]);
    return ESG_OK;
}

static esg_status ck_radius(const char *name, const double *p, const double dom[4],
                            esg_error_t *err)
{
    (void)dom;
    if (!(p[0] > 0))
        return esg_error_set(err, ESG_EINVAL, "builtin '%s': parameter 'R' = %g must be > 0",
                             name, p[0]);
    return ESG_OK;
}

static esg_status ck_sphere_warped(const char *name, const double *p, const double dom[4],
                                   esg_error_t *err)
{
    esg_status st = ck_radius(name, p, dom, err);
    if (st == ESG_OK && !(fabs(p[1]) < 0.25 && fabs(p[2]) < 0.5))
        return esg_error_set(err, ESG_EINVAL,
                             "builtin '%s': parameters 'a' = %g and 'b' = %g must satisfy "
                             "|a| < 1/4 and |b| < 1/2 (a monotone map)",
                             name, p[1], p[2]);
    return st;
}

static esg_status ck_plane(const char *name, const double *p, const double dom[4],
                           esg_error_t *err)
{
    (void)dom;
    const double *a = p + 3, *b = p + 6;
    double c[3] = {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                   a[0] * b[1] - a[1] * b[0]};
    double la = sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
    double lb = sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2]);
    if (!(sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]) > 1e-12 * la * lb) || !(la > 0) ||
        !(lb > 0))
        return esg_error_set(err, ESG_EINVAL,
                             "builtin '%s': parameters (ax,ay,az) and (bx,by,bz) must be "
                             "nonzero and not parallel",
                             name);
    return ESG_OK;
}

static esg_status ck_cylinder(const char *name, const double *p, const double dom[4],
                              esg_error_t *err)
{
    esg_status st = ck_radius(name, p, dom, err);
    if (st != ESG_OK)
        return st;
    if (p[1] != 0 && p[1] != 1 && p[1] != 2)
        return esg_error_set(err, ESG_EINVAL,
                             "builtin '%s': parameter 'axis' = %g must be 0, 1 or 2", name,
                             p[1]);
    return ESG_OK;
}

static esg_status ck_torus(const char *name, const double *p, const double dom[4],
                           esg_error_t *err)
{
    esg_status st = ck_radius(name, p, dom, err);
    if (st != ESG_OK)
        return st;
    if (!(p[1] > 0 && p[1] < p[0]))
        return esg_error_set(err, ESG_EINVAL,
                             "builtin '%s': parameter 'r' = %g must satisfy 0 < r < R = %g",
                             name, p[1], p[0]);
    return ESG_OK;
}

/* ---- the table -------------------------------------------------------- */

static const builtin_t table[] = {
    {{"plane", "r = (ox,oy,oz) + u (ax,ay,az) + v (bx,by,bz)", {0, 1, 0, 1}, 9,
      {"ox", "oy", "oz", "ax", "ay", "az", "bx", "by", "bz"}, {0, 0, 0, 1, 0, 0, 0, 1, 0}},
     ev_plane, ck_plane},
    {{"distorted_plane", "r = ((u+u^3)/2, v - amp sin(2 pi v), 0)", {0, 1, 0, 1}, 1,
      {"amp"}, {0.15}},
     ev_distorted_plane, ck_distorted_plane},
    {{"polar_plane", "r = (u cos v, u sin v, 0)", {0.01, 2, 0, PI / 2}, 0, {0}, {0}},
     ev_polar_plane, NULL},
    {{"wing_p1",
      "NACA 00t, x = u^2; unswept r = (x, Y, span v); swept q = (1+v)^-p, "
      "r = (q x + 1 - q + v, q Y, span v)",
      {0.1, 1, 0, 1}, 4, {"t", "span", "sweep", "p"}, {0.12, 2, 0, 2}},
     ev_wing_p1, ck_wing},
    {{"wing_side",
      "wing_p1 with Y times side (1 upper, -1 lower; Y(1) = 0: they meet at u = 0 and 1)",
      {0, 1, 0, 1}, 5, {"t", "span", "sweep", "p", "side"}, {0.12, 2, 0, 2, 1}},
     ev_wing_side, ck_wing_side},
    {{"wing_p2",
      "NACA 00t, x = u; unswept r = (x, Y, span v); swept q = (1+v)^-p, "
      "r = (q x + 1 - q + v, q Y, span v)",
      {0.01, 1, 0, 1}, 4, {"t", "span", "sweep", "p"}, {0.12, 2, 0, 2}},
     ev_wing_p2, ck_wing_p2},
    {{"saddle", "r = (u, v, u^2 - v^2)", {-4, 4, -2, 2}, 0, {0}, {0}}, ev_saddle, NULL},
    {{"wavy_plane", "r = (3,0,2) + u (0,0,1) + v (1,1,0) + h sin(k v) (-1,1,0)",
      {-20, 20, -4, 4}, 2, {"h", "k"}, {0.3, 4}},
     ev_wavy_plane, NULL},
    {{"monkey_saddle", "r = (u, v, u^3 - 3 u v^2)", {-1, 1, -1, 1}, 0, {0}, {0}},
     ev_monkey_saddle, NULL},
    {{"monkey_saddle_reparam", "monkey saddle at u = (p+p^3)/2, v = (3q+q^3)/4; (p,q) = (u,v)",
      {-1, 1, -1, 1}, 0, {0}, {0}},
     ev_monkey_saddle_reparam, NULL},
    {{"sphere", "r = R (cos u cos v, cos u sin v, sin u)", {-PI / 2, PI / 2, -2 * PI, 2 * PI},
      1, {"R"}, {1}},
     ev_sphere, ck_radius},
    {{"sphere_warped",
      "the sphere at latitude u + a sin 4u, longitude v + b sin 2v (the lines u = k pi/4, "
      "v = k pi/2 as on sphere)",
      {-PI / 2, PI / 2, -2 * PI, 2 * PI}, 3, {"R", "a", "b"}, {1, 0.1, 0.2}},
     ev_sphere_warped, ck_sphere_warped},
    {{"hyperboloid", "r = (cosh v cos u, cosh v sin u, sinh v)", {-2 * PI, 2 * PI, -2, 2}, 0,
      {0}, {0}},
     ev_hyperboloid, NULL},
    {{"mobius", "w = 1 + (u/2) cos(v/2); r = (w cos v, w sin v, (u/2) sin(v/2))",
      {-1, 1, -2 * PI, 2 * PI}, 0, {0}, {0}},
     ev_mobius, NULL},
    {{"cylinder",
      "axis 2: (R cos u, R sin u, v); 0: (v, R cos u, R sin u); 1: (R sin u, v, R cos u); "
      "+ (x0, y0, z0)",
      {-2 * PI, 2 * PI, -10, 10}, 5, {"R", "axis", "x0", "y0", "z0"}, {1, 2, 0, 0, 0}},
     ev_cylinder, ck_cylinder},
    {{"torus", "r = ((R + r cos v) cos u, (R + r cos v) sin u, r sin v)",
      {-2 * PI, 2 * PI, -2 * PI, 2 * PI}, 2, {"R", "r"}, {2, 1}},
     ev_torus, ck_torus},
};

#define NBUILTIN (sizeof table / sizeof table[0])

size_t esg_builtin_count(void) { return NBUILTIN; }

const esg_builtin_info_t *esg_builtin_info(size_t k)
{
    return k < NBUILTIN ? &table[k].info : NULL;
}

static const builtin_t *find(const char *name)
{
    if (!name)
        return NULL;
    for (size_t k = 0; k < NBUILTIN; k++)
        if (strcmp(table[k].info.name, name) == 0)
            return &table[k];
    return NULL;
}

const esg_builtin_info_t *esg_builtin_find(const char *name)
{
    const builtin_t *b = find(name);
    return b ? &b->info : NULL;
}

/* ---- the surface ------------------------------------------------------ */

/* out = scale * (r, ru, rv, ruu, ruv, rvv): scale is a change of length
   unit, so it multiplies offsets (cylinder x0, y0, z0) too. */
static esg_status builtin_eval(void *vctx, size_t n, const double *uv, double *out,
                               esg_error_t *err)
{
    (void)err;
    const builtin_ctx_t *ctx = vctx;
    builtin_fn fn = ctx->b->fn;
    double sc = ctx->scale;
    for (size_t k = 0; k < n; k++) {
        double *o = out + ESG_EVAL_STRIDE * k;
        fn(ctx->p, uv[2 * k], uv[2 * k + 1], o);
        if (sc != 1)
            for (int c = 0; c < ESG_EVAL_STRIDE; c++)
                o[c] *= sc;
    }
    return ESG_OK;
}

static void builtin_free(void *ctx) { free(ctx); }

static const esg_surface_ops_t builtin_ops = {builtin_eval, builtin_free};

static const char *const common_keys[5] = {"scale", "umin", "umax", "vmin", "vmax"};

esg_status esg_builtin_new(const char *builtin, const char *surface_name,
                           const esg_param_t *params, size_t nparams, esg_surface_t **out,
                           esg_error_t *err)
{
    if (!out)
        return esg_error_set(err, ESG_EINVAL, "builtin: no output pointer");
    *out = NULL;
    const builtin_t *b = find(builtin);
    if (!b)
        return esg_error_set(err, ESG_EINVAL, "builtin: unknown surface '%s'",
                             builtin ? builtin : "(null)");
    if (nparams && !params)
        return esg_error_set(err, ESG_EINVAL, "builtin '%s': %zu parameters but no array",
                             b->info.name, nparams);
    const char *name = b->info.name;
    const size_t own = b->info.nparams;
    double p[ESG_BUILTIN_MAX_PARAMS];
    memcpy(p, b->info.param_defaults, sizeof p);
    double common[5] = {1, b->info.domain[0], b->info.domain[1], b->info.domain[2],
                        b->info.domain[3]};
    int seen[5 + ESG_BUILTIN_MAX_PARAMS] = {0};

    for (size_t k = 0; k < nparams; k++) {
        const char *key = params[k].key;
        double val = params[k].value;
        if (!key)
            return esg_error_set(err, ESG_EINVAL, "builtin '%s': parameter %zu has no key",
                                 name, k);
        size_t slot = 5 + own;
        for (size_t c = 0; c < 5 && slot == 5 + own; c++)
            if (strcmp(key, common_keys[c]) == 0)
                slot = c;
        for (size_t c = 0; c < own && slot == 5 + own; c++)
            if (strcmp(key, b->info.param_names[c]) == 0)
                slot = 5 + c;
        if (slot == 5 + own)
            return esg_error_set(err, ESG_EINVAL, "builtin '%s': unknown parameter '%s'", name,
                                 key);
        if (!isfinite(val))
            return esg_error_set(err, ESG_EINVAL,
                                 "builtin '%s': parameter '%s' is not finite", name, key);
        if (seen[slot])
            return esg_error_set(err, ESG_EINVAL, "builtin '%s': parameter '%s' given twice",
                                 name, key);
        seen[slot] = 1;
        if (slot < 5)
            common[slot] = val;
        else
            p[slot - 5] = val;
    }
    if (!(common[0] > 0))
        return esg_error_set(err, ESG_EINVAL,
                             "builtin '%s': parameter 'scale' = %g must be > 0", name,
                             common[0]);
    const double *dom = common + 1;
    if (!(dom[0] < dom[1]))
        return esg_error_set(err, ESG_EINVAL,
                             "builtin '%s': parameters 'umin' = %g, 'umax' = %g: need umin < umax",
                             name, dom[0], dom[1]);
    if (!(dom[2] < dom[3]))
        return esg_error_set(err, ESG_EINVAL,
                             "builtin '%s': parameters 'vmin' = %g, 'vmax' = %g: need vmin < vmax",
                             name, dom[2], dom[3]);
    if (b->check) {
        esg_status st = b->check(name, p, dom, err);
        if (st != ESG_OK)
            return st;
    }

    builtin_ctx_t *ctx = calloc(1, sizeof *ctx);
    if (!ctx)
        return esg_error_set(err, ESG_ENOMEM, "builtin '%s': out of memory", name);
    ctx->b = b;
    memcpy(ctx->p, p, sizeof ctx->p);
    ctx->scale = common[0];
    *out = esg_surface_new(surface_name ? surface_name : name, &builtin_ops, ctx, dom, err);
    return *out ? ESG_OK : (err ? err->status : ESG_ENOMEM);
}
