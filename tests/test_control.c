/* test_control.c: normal and principal curvatures against known answers, and
   the automatic control functions on grids with hand-computed values. */
#include "esg_control.h"

#include <check.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

/* ---- surfaces coded here, independent of the builtin module ------------ */

static void set3(double *p, double x, double y, double z)
{
    p[0] = x;
    p[1] = y;
    p[2] = z;
}

/* r = R (cos u cos v, cos u sin v, sin u); ru x rv points inward. */
static void sphere(double R, double u, double v, double d[18])
{
    double cu = cos(u), su = sin(u), cv = cos(v), sv = sin(v);
    set3(d + 0, R * cu * cv, R * cu * sv, R * su);
    set3(d + 3, -R * su * cv, -R * su * sv, R * cu);
    set3(d + 6, -R * cu * sv, R * cu * cv, 0.0);
    set3(d + 9, -R * cu * cv, -R * cu * sv, -R * su);
    set3(d + 12, R * su * sv, -R * su * cv, 0.0);
    set3(d + 15, -R * cu * cv, -R * cu * sv, 0.0);
}

/* r = (R cos u, R sin u, v + h u): a helical (skewed, F != 0) parameterization
   of the cylinder of radius R; ru x rv points outward. */
static void cylinder(double R, double h, double u, double v, double d[18])
{
    double cu = cos(u), su = sin(u);
    set3(d + 0, R * cu, R * su, v + h * u);
    set3(d + 3, -R * su, R * cu, h);
    set3(d + 6, 0.0, 0.0, 1.0);
    set3(d + 9, -R * cu, -R * su, 0.0);
    set3(d + 12, 0.0, 0.0, 0.0);
    set3(d + 15, 0.0, 0.0, 0.0);
}

/* r = (u, v, u^2 - v^2) */
static void saddle(double u, double v, double d[18])
{
    set3(d + 0, u, v, u * u - v * v);
    set3(d + 3, 1.0, 0.0, 2.0 * u);
    set3(d + 6, 0.0, 1.0, -2.0 * v);
    set3(d + 9, 0.0, 0.0, 2.0);
    set3(d + 12, 0.0, 0.0, 0.0);
    set3(d + 15, 0.0, 0.0, -2.0);
}

/* r = (u, v, u^3 - 3 u v^2) */
static void monkey(double u, double v, double d[18])
{
    set3(d + 0, u, v, u * u * u - 3.0 * u * v * v);
    set3(d + 3, 1.0, 0.0, 3.0 * u * u - 3.0 * v * v);
    set3(d + 6, 0.0, 1.0, -6.0 * u * v);
    set3(d + 9, 0.0, 0.0, 6.0 * u);
    set3(d + 12, 0.0, 0.0, -6.0 * v);
    set3(d + 15, 0.0, 0.0, -6.0 * u);
}

/* A change of parameters (u,v) = phi(p,q) with its derivatives. */
typedef struct {
    double u, v;
    double up, uq, vp, vq;
    double upp, upq, uqq, vpp, vpq, vqq;
} reparam_t;

/* u = (p + p^3)/2, v = (3q + q^3)/4 */
static reparam_t reparam_cubic(double p, double q)
{
    reparam_t m = {0};
    m.u = 0.5 * (p + p * p * p);
    m.v = 0.25 * (3.0 * q + q * q * q);
    m.up = 0.5 * (1.0 + 3.0 * p * p);
    m.vq = 0.75 * (1.0 + q * q);
    m.upp = 3.0 * p;
    m.vqq = 1.5 * q;
    return m;
}

/* u = p + 0.3 q^2, v = q + 0.2 p^2: mixes the two parameters (F changes) */
static reparam_t reparam_mixed(double p, double q)
{
    reparam_t m = {0};
    m.u = p + 0.3 * q * q;
    m.v = q + 0.2 * p * p;
    m.up = 1.0;
    m.uq = 0.6 * q;
    m.vp = 0.4 * p;
    m.vq = 1.0;
    m.uqq = 0.6;
    m.vpp = 0.4;
    return m;
}

/* Chain rule: derivatives in (p,q) from derivatives d in (u,v). */
static void chain(const double d[18], const reparam_t *m, double o[18])
{
    const double *ru = d + 3, *rv = d + 6, *ruu = d + 9, *ruv = d + 12, *rvv = d + 15;
    for (int c = 0; c < 3; c++) {
        o[c] = d[c];
        o[3 + c] = ru[c] * m->up + rv[c] * m->vp;
        o[6 + c] = ru[c] * m->uq + rv[c] * m->vq;
        o[9 + c] = ruu[c] * m->up * m->up + 2.0 * ruv[c] * m->up * m->vp +
                   rvv[c] * m->vp * m->vp + ru[c] * m->upp + rv[c] * m->vpp;
        o[12 + c] = ruu[c] * m->up * m->uq + ruv[c] * (m->up * m->vq + m->uq * m->vp) +
                    rvv[c] * m->vp * m->vq + ru[c] * m->upq + rv[c] * m->vpq;
        o[15 + c] = ruu[c] * m->uq * m->uq + 2.0 * ruv[c] * m->uq * m->vq +
                    rvv[c] * m->vq * m->vq + ru[c] * m->uqq + rv[c] * m->vqq;
    }
}

/* ---- small vector helpers and a reference Weingarten decomposition ----- */

static double dot(const double *a, const double *b)
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

static void cross(const double *a, const double *b, double *c)
{
    c[0] = a[1] * b[2] - a[2] * b[1];
    c[1] = a[2] * b[0] - a[0] * b[2];
    c[2] = a[0] * b[1] - a[1] * b[0];
}

static void normalize(double *a)
{
    double s = sqrt(dot(a, a));
    a[0] /= s;
    a[1] /= s;
    a[2] /= s;
}

/* Unit normal n, principal curvatures k1 < k2 and unit principal tangents
   t1, t2 = n x t1, from the eigen-decomposition of W = I^-1 II computed
   directly in parameter space. Not for umbilics. */
static void weingarten(const double d[18], double n[3], double *k1, double *k2,
                       double t1[3], double t2[3])
{
    const double *ru = d + 3, *rv = d + 6;
    cross(ru, rv, n);
    normalize(n);
    double E = dot(ru, ru), F = dot(ru, rv), G = dot(rv, rv);
    double L = dot(d + 9, n), M = dot(d + 12, n), N = dot(d + 15, n);
    double det = E * G - F * F;
    double w11 = (G * L - F * M) / det, w12 = (G * M - F * N) / det;
    double w21 = (E * M - F * L) / det, w22 = (E * N - F * M) / det;
    double h = 0.5 * (w11 + w22);
    double disc = sqrt(0.25 * (w11 - w22) * (w11 - w22) + w12 * w21);
    *k1 = h - disc;
    *k2 = h + disc;
    /* (W - k1) e = 0: take the better-conditioned row */
    double a1 = w12, b1 = *k1 - w11, a2 = *k1 - w22, b2 = w21;
    double e1, e2;
    if (a1 * a1 + b1 * b1 >= a2 * a2 + b2 * b2) {
        e1 = a1;
        e2 = b1;
    } else {
        e1 = a2;
        e2 = b2;
    }
    for (int c = 0; c < 3; c++)
        t1[c] = ru[c] * e1 + rv[c] * e2;
    normalize(t1);
    cross(n, t1, t2);
}

/* Close to within tol relative to max(1, |want|). */
#define ck_close(got, want, tol)                                                      \
    do {                                                                              \
        double g_ = (got), w_ = (want);                                               \
        double s_ = fabs(w_) > 1.0 ? fabs(w_) : 1.0;                                  \
        ck_assert_msg(fabs(g_ - w_) <= (tol) * s_, "%s = %.17g, want %.17g (diff %.3g)", \
                      #got, g_, w_, g_ - w_);                                         \
    } while (0)

/* Euler's formula along T = 0.37 (cos t t1 + sin t t2) + w n at one point. */
static void check_euler(const double d[18], double k1, double k2, const double t1[3],
                        const double t2[3], const double n[3])
{
    static const double angles[] = {0.0, 0.3, M_PI / 4, 1.1, M_PI / 2, 2.0, 2.9, -0.7};
    static const double wn[] = {0.0, 0.5, -2.0};
    /* principal directions give the principal curvatures themselves */
    ck_close(esg_normal_curvature(d, t1), k1, 1e-12);
    ck_close(esg_normal_curvature(d, t2), k2, 1e-12);
    for (size_t a = 0; a < sizeof angles / sizeof angles[0]; a++)
        for (size_t w = 0; w < sizeof wn / sizeof wn[0]; w++) {
            double c = cos(angles[a]), s = sin(angles[a]), T[3];
            for (int q = 0; q < 3; q++)
                T[q] = 0.37 * (c * t1[q] + s * t2[q]) + wn[w] * n[q];
            double kap = esg_normal_curvature(d, T);
            ck_close(kap, k1 * c * c + k2 * s * s, 1e-12);
            ck_assert(kap >= k1 - 1e-12 && kap <= k2 + 1e-12);
        }
}

/* ---- curvature ----------------------------------------------------------- */

START_TEST(test_euler_sphere)
{
    /* umbilic: every tangent is principal, k1 = k2 = 1/R (inward normal) */
    static const double R[] = {1.0, 3.5};
    for (int r = 0; r < 2; r++)
        for (double u = -1.2; u < 1.3; u += 0.6)
            for (double v = -2.0; v < 3.0; v += 1.3) {
                double d[18], n[3], t1[3], t2[3], k1, k2;
                sphere(R[r], u, v, d);
                esg_principal_curvatures(d, &k1, &k2);
                ck_close(k1, 1.0 / R[r], 1e-12);
                ck_close(k2, 1.0 / R[r], 1e-12);
                cross(d + 3, d + 6, n);
                normalize(n);
                memcpy(t1, d + 3, sizeof t1);
                normalize(t1);
                cross(n, t1, t2);
                check_euler(d, 1.0 / R[r], 1.0 / R[r], t1, t2, n);
            }
}
END_TEST

START_TEST(test_euler_cylinder)
{
    /* helical parameterization; the physical principal directions are the
       circumference (k = -1/R, outward normal) and the axis (k = 0) */
    static const double R[] = {1.0, 3.5};
    for (int r = 0; r < 2; r++)
        for (double u = -2.5; u < 3.0; u += 0.9)
            for (double v = -1.0; v < 1.5; v += 0.8) {
                double d[18], n[3], t1[3], t2[3], k1, k2, K1, K2;
                cylinder(R[r], 0.7, u, v, d);
                esg_principal_curvatures(d, &k1, &k2);
                ck_close(k1, -1.0 / R[r], 1e-12);
                ck_assert(fabs(k2) <= 1e-15);
                weingarten(d, n, &K1, &K2, t1, t2);
                ck_close(K1, -1.0 / R[r], 1e-12);
                /* the test's eigenvector is the circumference direction */
                double circ[3] = {-sin(u), cos(u), 0.0};
                ck_close(fabs(dot(t1, circ)), 1.0, 1e-12);
                check_euler(d, -1.0 / R[r], 0.0, t1, t2, n);
                double axis[3] = {0.0, 0.0, 2.5};
                ck_assert(fabs(esg_normal_curvature(d, axis)) <= 1e-15);
                ck_close(esg_normal_curvature(d, circ), -1.0 / R[r], 1e-12);
            }
}
END_TEST

START_TEST(test_euler_saddle)
{
    /* Monge patch z = u^2 - v^2: H = 4(v^2 - u^2)/W^3, K = -4/W^4,
       W = sqrt(1 + 4u^2 + 4v^2) */
    for (double u = -1.0; u < 1.1; u += 0.4)
        for (double v = -0.9; v < 1.0; v += 0.45) {
            double d[18], n[3], t1[3], t2[3], k1, k2, K1, K2;
            saddle(u, v, d);
            double W = sqrt(1.0 + 4.0 * u * u + 4.0 * v * v);
            double H = 4.0 * (v * v - u * u) / (W * W * W), K = -4.0 / (W * W * W * W);
            double s = sqrt(H * H - K);
            esg_principal_curvatures(d, &k1, &k2);
            ck_close(k1, H - s, 1e-12);
            ck_close(k2, H + s, 1e-12);
            ck_close(k1 * k2, K, 1e-12);
            weingarten(d, n, &K1, &K2, t1, t2);
            ck_close(K1, H - s, 1e-12);
            ck_close(K2, H + s, 1e-12);
            check_euler(d, H - s, H + s, t1, t2, n);
        }
    /* at the saddle point: k = -2 along y, +2 along x */
    double d[18], k1, k2;
    saddle(0.0, 0.0, d);
    esg_principal_curvatures(d, &k1, &k2);
    ck_assert(k1 == -2.0 && k2 == 2.0);
    double ex[3] = {1, 0, 0}, ey[3] = {0, 1, 0}, diag[3] = {1, 1, 0};
    ck_assert(esg_normal_curvature(d, ex) == 2.0);
    ck_assert(esg_normal_curvature(d, ey) == -2.0);
    ck_assert(esg_normal_curvature(d, diag) == 0.0);
}
END_TEST

START_TEST(test_sphere_every_direction)
{
    static const double R[] = {1.0, 3.5};
    unsigned seed = 12345u;
    for (int r = 0; r < 2; r++)
        for (int pt = 0; pt < 40; pt++) {
            seed = seed * 1103515245u + 12345u;
            double u = -1.4 + 2.8 * (double)(seed >> 8) / 16777216.0;
            seed = seed * 1103515245u + 12345u;
            double v = -M_PI + 2 * M_PI * (double)(seed >> 8) / 16777216.0;
            double d[18];
            sphere(R[r], u, v, d);
            for (int t = 0; t < 10; t++) {
                double T[3];
                for (int c = 0; c < 3; c++) {
                    seed = seed * 1103515245u + 12345u;
                    T[c] = -1.0 + 2.0 * (double)(seed >> 8) / 16777216.0;
                }
                ck_close(fabs(esg_normal_curvature(d, T)), 1.0 / R[r], 1e-12);
            }
        }
}
END_TEST

START_TEST(test_zero_and_normal_chord)
{
    double d[18], zero[3] = {0, 0, 0}, n[3];
    monkey(0.3, -0.4, d);
    ck_assert(esg_normal_curvature(d, zero) == 0.0);
    cross(d + 3, d + 6, n);
    ck_assert(esg_normal_curvature(d, n) == 0.0);
    /* a degenerate point (ru = 0) has no curvature */
    memset(d + 3, 0, 3 * sizeof(double));
    double T[3] = {1, 2, 3}, k1 = 7, k2 = 7;
    ck_assert(esg_normal_curvature(d, T) == 0.0);
    esg_principal_curvatures(d, &k1, &k2);
    ck_assert(k1 == 0.0 && k2 == 0.0);
}
END_TEST

START_TEST(test_reparameterization_invariance)
{
    static const double T[][3] = {
        {1.0, 0.0, 0.0}, {0.0, 1.0, 0.0}, {0.3, -0.8, 0.1}, {-1.2, 0.5, 2.0}, {0.01, 0.02, -0.3}};
    for (int which = 0; which < 2; which++)
        for (double p = -1.0; p < 1.05; p += 0.25)
            for (double q = -1.0; q < 1.05; q += 0.4) {
                reparam_t m = which == 0 ? reparam_cubic(p, q) : reparam_mixed(p, q);
                double d[18], e[18], k1, k2, K1, K2;
                monkey(m.u, m.v, d);
                chain(d, &m, e);
                for (size_t t = 0; t < sizeof T / sizeof T[0]; t++)
                    ck_close(esg_normal_curvature(e, T[t]), esg_normal_curvature(d, T[t]), 1e-12);
                esg_principal_curvatures(d, &k1, &k2);
                esg_principal_curvatures(e, &K1, &K2);
                ck_close(K1, k1, 1e-12);
                ck_close(K2, k2, 1e-12);
            }
    /* and the reparameterization is not trivial: ru changed */
    reparam_t m = reparam_cubic(0.8, 0.6);
    double d[18], e[18];
    monkey(m.u, m.v, d);
    chain(d, &m, e);
    ck_assert(fabs(e[3] - d[3]) > 0.1);
}
END_TEST

/* ---- control functions --------------------------------------------------- */

/* A hand-made patch; the test owns the arrays. */
typedef struct {
    esg_patch_t p;
    double *buf;
} grid_t;

static void grid_init(grid_t *g, int I, int J)
{
    size_t n = (size_t)I * (size_t)J;
    memset(g, 0, sizeof *g);
    g->buf = calloc(n * (4 + 2 + 3 + 18), sizeof(double));
    ck_assert_ptr_nonnull(g->buf);
    g->p.I = I;
    g->p.J = J;
    g->p.fman = g->buf;
    g->p.gman = g->buf + n;
    g->p.f = g->buf + 2 * n;
    g->p.g = g->buf + 3 * n;
    g->p.uv = g->buf + 4 * n;
    g->p.xyz = g->buf + 6 * n;
    g->p.d18 = g->buf + 9 * n;
    for (size_t k = 0; k < n; k++) {
        g->p.fman[k] = g->p.gman[k] = 1.0;
        g->p.f[k] = g->p.g[k] = -1.0; /* must be overwritten */
    }
}

static void grid_set(grid_t *g, int i, int j, const double d[18])
{
    size_t k = (size_t)i + (size_t)g->p.I * (size_t)j;
    memcpy(g->p.d18 + 18 * k, d, 18 * sizeof(double));
    memcpy(g->p.xyz + 3 * k, d, 3 * sizeof(double));
}

static void grid_free(grid_t *g)
{
    free(g->buf);
    g->buf = NULL;
}

static void autoctl(grid_t *g, double C, double a)
{
    g->p.autoctl.enabled = 1;
    g->p.autoctl.C_xi = g->p.autoctl.C_eta = C;
    g->p.autoctl.a_xi = g->p.autoctl.a_eta = a;
}

START_TEST(test_update_plane_exact)
{
    /* a tilted plane in 3-D with the distorted parameterization of T0 */
    const int I = 21, J = 17;
    const double e1[3] = {0.6, 0.48, 0.64}, e2[3] = {-0.8, 0.36, 0.48}, o[3] = {0.1, -2, 3};
    static const double as[] = {0.5, 0.1};
    for (int ia = 0; ia < 2; ia++) {
        grid_t g;
        grid_init(&g, I, J);
        autoctl(&g, 0.2, as[ia]);
        for (int j = 0; j < J; j++)
            for (int i = 0; i < I; i++) {
                double u = (double)i / (I - 1), v = (double)j / (J - 1);
                double x = 0.5 * (u + u * u * u), y = v - 0.15 * sin(2 * M_PI * v);
                double xu = 0.5 * (1 + 3 * u * u), xuu = 3 * u;
                double yv = 1 - 0.3 * M_PI * cos(2 * M_PI * v);
                double yvv = 0.6 * M_PI * M_PI * sin(2 * M_PI * v);
                double d[18] = {0};
                for (int c = 0; c < 3; c++) {
                    d[c] = o[c] + x * e1[c] + y * e2[c];
                    d[3 + c] = xu * e1[c];
                    d[6 + c] = yv * e2[c];
                    d[9 + c] = xuu * e1[c];
                    d[15 + c] = yvv * e2[c];
                }
                grid_set(&g, i, j, d);
                size_t k = (size_t)i + (size_t)I * (size_t)j;
                g.p.fman[k] = 1.0 + 0.01 * (double)(k % 7);
                g.p.gman[k] = 0.5 + 0.02 * (double)(k % 5);
            }
        esg_control_update(&g.p);
        for (size_t k = 0; k < (size_t)I * J; k++) {
            ck_assert(g.p.f[k] == g.p.fman[k]);
            ck_assert(g.p.g[k] == g.p.gman[k]);
        }
        grid_free(&g);
    }
}
END_TEST

/* A sphere patch of radius R: xi along the longitude v (latitude circles),
   eta along the latitude u. */
static void sphere_grid(grid_t *g, double R, int I, int J, double v0, double v1, double u0,
                        double u1)
{
    grid_init(g, I, J);
    for (int j = 0; j < J; j++)
        for (int i = 0; i < I; i++) {
            double d[18];
            sphere(R, u0 + (u1 - u0) * j / (J - 1), v0 + (v1 - v0) * i / (I - 1), d);
            grid_set(g, i, j, d);
        }
}

START_TEST(test_update_C0_and_disabled)
{
    grid_t g;
    sphere_grid(&g, 2.0, 9, 7, 0.0, 2.0, -1.0, 1.0);
    size_t n = 9 * 7;
    for (size_t k = 0; k < n; k++) {
        g.p.fman[k] = 0.7 + 0.1 * (double)(k % 4);
        g.p.gman[k] = 1.3 - 0.05 * (double)(k % 3);
    }
    autoctl(&g, 0.0, 0.5);
    esg_control_update(&g.p);
    for (size_t k = 0; k < n; k++)
        ck_assert(g.p.f[k] == g.p.fman[k] && g.p.g[k] == g.p.gman[k]);
    /* C on in one direction only */
    g.p.autoctl.C_eta = 0.2;
    esg_control_update(&g.p);
    for (size_t k = 0; k < n; k++)
        ck_assert(g.p.f[k] == g.p.fman[k] && g.p.g[k] > g.p.gman[k] * 1.01);
    /* disabled: manual values, whatever C says */
    autoctl(&g, 0.2, 0.5);
    g.p.autoctl.enabled = 0;
    for (size_t k = 0; k < n; k++)
        g.p.f[k] = g.p.g[k] = -1.0;
    esg_control_update(&g.p);
    for (size_t k = 0; k < n; k++)
        ck_assert(g.p.f[k] == g.p.fman[k] && g.p.g[k] == g.p.gman[k]);
    grid_free(&g);
}
END_TEST

START_TEST(test_update_cylinder_known)
{
    /* xi: 5 nodes on half the circumference, h = pi/4; the chord, central or
       one-sided, projects onto the circumferential tangent, so |kappa| = 1/R
       at every node, and l = 8 R sin(pi/8): f = 1 + C (8 sin(pi/8))^a for
       every R. eta: straight generators, g = 1 exactly. */
    static const double R[] = {1.0, 3.5};
    const int I = 5, J = 4;
    for (int r = 0; r < 2; r++) {
        grid_t g;
        grid_init(&g, I, J);
        autoctl(&g, 0.2, 0.5);
        for (int j = 0; j < J; j++)
            for (int i = 0; i < I; i++) {
                double d[18];
                cylinder(R[r], 0.0, M_PI * i / (I - 1), 2.0 * j / (J - 1), d);
                grid_set(&g, i, j, d);
            }
        g.p.fman[2 + I * 1] = 2.0;
        esg_control_update(&g.p);
        for (int k = 0; k < I * J; k++) {
            double want = k == 2 + I * 1 ? 2.699881985357042 : 1.349940992678521;
            ck_close(g.p.f[k], want, 1e-14);
            ck_assert(g.p.g[k] == 1.0);
        }
        /* another C and a: 1 + 0.1 (8 sin(pi/8))^0.3 */
        autoctl(&g, 0.1, 0.3);
        g.p.fman[2 + I * 1] = 1.0;
        esg_control_update(&g.p);
        for (int k = 0; k < I * J; k++)
            ck_close(g.p.f[k], 1.1398874953374067, 1e-14);
        grid_free(&g);
    }
}
END_TEST

START_TEST(test_update_sphere_known)
{
    /* |kappa| = 1/R in every direction, so f and g follow from the line
       lengths alone: latitude row j has l = (I-1) 2 R cos(u_j) sin(dv/2),
       every meridian l = (J-1) 2 R sin(du/2). */
    const int I = 11, J = 6;
    const double R = 3.5, v0 = -1.0, v1 = 1.5, u0 = -1.2, u1 = 0.9, C = 0.15, a = 0.4;
    grid_t g;
    sphere_grid(&g, R, I, J, v0, v1, u0, u1);
    autoctl(&g, C, a);
    esg_control_update(&g.p);
    double dv = (v1 - v0) / (I - 1), du = (u1 - u0) / (J - 1);
    double geta = 1.0 + C * pow((J - 1) * 2.0 * sin(du / 2), a);
    for (int j = 0; j < J; j++) {
        double uj = u0 + (u1 - u0) * j / (J - 1);
        double fj = 1.0 + C * pow((I - 1) * 2.0 * cos(uj) * sin(dv / 2), a);
        for (int i = 0; i < I; i++) {
            ck_close(g.p.f[i + I * j], fj, 1e-13);
            ck_close(g.p.g[i + I * j], geta, 1e-13);
        }
    }
    grid_free(&g);
}
END_TEST

START_TEST(test_update_saddle_floor)
{
    /* xi lines through the saddle point of z = u^2 - v^2 at angles
       phi_j = j pi/8: z = s^2 cos(2 phi), so the line j = 2 is straight and
       its curvature is round-off only. With a = 0.1 that round-off would
       still give f - 1 ~ 0.2 (1e-16)^0.1 ~ 0.5e-2; the floor makes it 1. */
    const int I = 8, J = 5;
    grid_t g;
    grid_init(&g, I, J);
    autoctl(&g, 0.2, 0.1);
    for (int j = 0; j < J; j++)
        for (int i = 0; i < I; i++) {
            double s = -1.0 + 2.0 * i / (I - 1), phi = M_PI / 8 * j, d[18];
            saddle(s * cos(phi), s * sin(phi), d);
            grid_set(&g, i, j, d);
        }
    esg_control_update(&g.p);
    for (int j = 0; j < J; j++)
        for (int i = 0; i < I; i++) {
            int k = i + I * j;
            if (j == 2) {
                /* the raw curvature along the line's chord is round-off */
                const double *X = g.p.xyz;
                int ip = i < I - 1 ? i + 1 : i, im = i > 0 ? i - 1 : i;
                double T[3];
                for (int c = 0; c < 3; c++)
                    T[c] = X[3 * (ip + I * j) + c] - X[3 * (im + I * j) + c];
                ck_assert(fabs(esg_normal_curvature(g.p.d18 + 18 * k, T)) < 1e-14);
                ck_assert(g.p.f[k] == 1.0);
            } else {
                ck_assert(g.p.f[k] > 1.05);
            }
        }
    grid_free(&g);
}
END_TEST

START_TEST(test_update_monkey_indexing)
{
    /* non-square grid, non-uniform spacing: every f and g against a direct
       evaluation of the formula with its own chords and line lengths */
    const int I = 7, J = 4;
    const double C = 0.2, a = 0.5;
    grid_t g;
    grid_init(&g, I, J);
    autoctl(&g, C, a);
    g.p.autoctl.C_eta = 0.1;
    g.p.autoctl.a_eta = 0.3;
    for (int j = 0; j < J; j++)
        for (int i = 0; i < I; i++) {
            double s = -1.0 + 2.0 * i / (I - 1), t = -1.0 + 2.0 * j / (J - 1), d[18];
            reparam_t m = reparam_mixed(s, 0.8 * t);
            monkey(m.u, m.v, d);
            grid_set(&g, i, j, d);
        }
    esg_control_update(&g.p);
    const double *X = g.p.xyz;
    for (int j = 0; j < J; j++)
        for (int i = 0; i < I; i++) {
            int k = i + I * j;
            double lxi = 0, leta = 0, Tx[3], Te[3];
            for (int q = 0; q + 1 < I; q++) {
                double dd[3];
                for (int c = 0; c < 3; c++)
                    dd[c] = X[3 * (q + 1 + I * j) + c] - X[3 * (q + I * j) + c];
                lxi += sqrt(dot(dd, dd));
            }
            for (int q = 0; q + 1 < J; q++) {
                double dd[3];
                for (int c = 0; c < 3; c++)
                    dd[c] = X[3 * (i + I * (q + 1)) + c] - X[3 * (i + I * q) + c];
                leta += sqrt(dot(dd, dd));
            }
            int ip = i == I - 1 ? i : i + 1, im = i == 0 ? 0 : i - 1;
            int jp = j == J - 1 ? j : j + 1, jm = j == 0 ? 0 : j - 1;
            for (int c = 0; c < 3; c++) {
                Tx[c] = X[3 * (ip + I * j) + c] - X[3 * (im + I * j) + c];
                Te[c] = X[3 * (i + I * jp) + c] - X[3 * (i + I * jm) + c];
            }
            double kx = esg_normal_curvature(g.p.d18 + 18 * k, Tx);
            double ke = esg_normal_curvature(g.p.d18 + 18 * k, Te);
            ck_close(g.p.f[k], 1.0 + C * pow(fabs(kx * lxi), a), 1e-14);
            ck_close(g.p.g[k], 1.0 + 0.1 * pow(fabs(ke * leta), 0.3), 1e-14);
            ck_assert(g.p.f[k] > 1.0);
        }
    grid_free(&g);
}
END_TEST

static Suite *control_suite(void)
{
    Suite *s = suite_create("control");
    TCase *c = tcase_create("curvature");
    tcase_add_test(c, test_euler_sphere);
    tcase_add_test(c, test_euler_cylinder);
    tcase_add_test(c, test_euler_saddle);
    tcase_add_test(c, test_sphere_every_direction);
    tcase_add_test(c, test_zero_and_normal_chord);
    tcase_add_test(c, test_reparameterization_invariance);
    suite_add_tcase(s, c);
    TCase *u = tcase_create("update");
    tcase_add_test(u, test_update_plane_exact);
    tcase_add_test(u, test_update_C0_and_disabled);
    tcase_add_test(u, test_update_cylinder_known);
    tcase_add_test(u, test_update_sphere_known);
    tcase_add_test(u, test_update_saddle_floor);
    tcase_add_test(u, test_update_monkey_indexing);
    suite_add_tcase(s, u);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(control_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed == 0 ? EXIT_SUCCESS : EXIT_FAILURE;
}
