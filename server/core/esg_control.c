/* esg_control.c: normal and principal curvatures, and the automatic control
   functions f, g built from them (METHOD §4). */
#include "esg_control.h"
#include "esg_vec3.h"

#include <assert.h>
#include <math.h>

/* The second fundamental form written in an orthonormal tangent frame
   (e1, e2) with e1 = ru/|ru| and e2 = n x e1, n = (ru x rv)/|ru x rv|.
   If A maps parameter increments to frame coordinates (A^T A = I, the first
   fundamental form), then S = A^-T II A^-1 is symmetric and similar to the
   Weingarten matrix I^-1 II. Working in the frame avoids forming EG - F^2
   (which cancels on skewed parameterizations) and makes the eigenvalue
   problem a symmetric one. */
typedef struct {
    double e1[3], e2[3];    /* orthonormal tangent frame                    */
    double s11, s12, s22;   /* II in the frame, sign following ru x rv      */
} frame_t;

/* a*b - c*d without cancellation (Kahan's fma trick). */
static double diff_of_products(double a, double b, double c, double d)
{
    double w = c * d;
    double e = fma(-c, d, w);
    double f = fma(a, b, -w);
    return f + e;
}

/* Build the frame and S at one point; 0 when the point is degenerate
   (ru = 0 or ru x rv = 0), in which case every curvature is taken as 0. */
static int frame_build(const double d18[18], frame_t *fr)
{
    const double *ru = d18 + 3, *rv = d18 + 6;
    const double *ruu = d18 + 9, *ruv = d18 + 12, *rvv = d18 + 15;
    double cr[3], n[3];
    cross3(ru, rv, cr);
    double nn = sqrt(dot3(cr, cr));
    double a = sqrt(dot3(ru, ru));
    if (!(nn > 0.0) || !(a > 0.0))
        return 0;
    for (int k = 0; k < 3; k++) {
        n[k] = cr[k] / nn;
        fr->e1[k] = ru[k] / a;
    }
    cross3(n, fr->e1, fr->e2);
    /* A = [[a, b], [0, c]]: ru = a e1, rv = b e1 + c e2, c = |ru x rv|/|ru| */
    double b = dot3(rv, fr->e1);
    double c = nn / a;
    double L = dot3(ruu, n), M = dot3(ruv, n), N = dot3(rvv, n);
    double t = b / a;
    /* columns of A^-1: p1 = (1/a, 0), p2 = (-t/c, 1/c) */
    fr->s11 = L / (a * a);
    fr->s12 = (M - L * t) / (a * c);
    fr->s22 = ((L * t - 2.0 * M) * t + N) / (c * c);
    return 1;
}

/* II(d,d)/I(d,d) for the tangent part of T: with (x,y) the frame components
   of T, d = A^-1 (x,y) is exactly I^-1 (ru.T, rv.T), I(d,d) = x^2 + y^2. */
static double frame_kappa(const frame_t *fr, const double T[3])
{
    double x = dot3(T, fr->e1), y = dot3(T, fr->e2);
    double q = x * x + y * y;
    if (!(q > 0.0))
        return 0.0;
    return (fr->s11 * x * x + 2.0 * fr->s12 * x * y + fr->s22 * y * y) / q;
}

double esg_normal_curvature(const double d18[18], const double T[3])
{
    assert(d18 && T);
    frame_t fr;
    if (T[0] == 0.0 && T[1] == 0.0 && T[2] == 0.0)
        return 0.0;
    if (!frame_build(d18, &fr))
        return 0.0;
    return frame_kappa(&fr, T);
}

void esg_principal_curvatures(const double d18[18], double *k1, double *k2)
{
    assert(d18 && k1 && k2);
    frame_t fr;
    if (!frame_build(d18, &fr)) {
        *k1 = *k2 = 0.0;
        return;
    }
    /* eigenvalues of the symmetric S: H -+ sqrt(((s11-s22)/2)^2 + s12^2);
       the root of larger magnitude directly, the other as K / it, so that
       neither suffers cancellation. */
    double H = 0.5 * (fr.s11 + fr.s22);
    double r = hypot(0.5 * (fr.s11 - fr.s22), fr.s12);
    double K = diff_of_products(fr.s11, fr.s22, fr.s12, fr.s12);
    double lo, hi;
    if (H >= 0.0) {
        hi = H + r;
        lo = hi != 0.0 ? K / hi : 0.0;
    } else {
        lo = H - r;
        hi = K / lo;
    }
    if (lo > hi) { /* only possible by rounding at an umbilic */
        double s = lo;
        lo = hi;
        hi = s;
    }
    *k1 = lo;
    *k2 = hi;
}

/* fman * (1 + C |kl|^a), exactly fman where C = 0 or |kl| is below the floor. */
static double control_factor(double fman, double C, double a, double kl)
{
    if (C == 0.0 || kl < ESG_CONTROL_KL_FLOOR)
        return fman;
    return fman * (1.0 + C * pow(kl, a));
}

static double chord_length(const double *p, const double *q)
{
    double d0 = q[0] - p[0], d1 = q[1] - p[1], d2 = q[2] - p[2];
    return sqrt(d0 * d0 + d1 * d1 + d2 * d2);
}

void esg_control_update(esg_patch_t *self)
{
    assert(self && self->f && self->g && self->fman && self->gman);
    assert(self->f != self->fman && self->g != self->gman);
    esg_control_compute(self, self->xyz, self->d18, self->f, self->g);
}

void esg_control_compute(const esg_patch_t *self, const double *X, const double *d18,
                         double *f, double *g)
{
    assert(self && f && g && self->fman && self->gman);
    const int I = self->I, J = self->J;
    const size_t n = (size_t)I * (size_t)J;
    const esg_autoctl_t *ac = &self->autoctl;
    if (!ac->enabled || (ac->C_xi == 0.0 && ac->C_eta == 0.0)) {
        for (size_t k = 0; k < n; k++) {
            f[k] = self->fman[k];
            g[k] = self->gman[k];
        }
        return;
    }
    assert(I >= 2 && J >= 2 && X && d18);

    /* Pass 1: |kappa_xi| into f and |kappa_eta| into g, one frame per node;
       chords are central, one-sided on the first and last node of a line. */
    for (int j = 0; j < J; j++) {
        int jm = j > 0 ? j - 1 : 0, jp = j < J - 1 ? j + 1 : J - 1;
        for (int i = 0; i < I; i++) {
            int im = i > 0 ? i - 1 : 0, ip = i < I - 1 ? i + 1 : I - 1;
            size_t k = (size_t)i + (size_t)I * (size_t)j;
            const double *a = X + 3 * ((size_t)im + (size_t)I * (size_t)j);
            const double *b = X + 3 * ((size_t)ip + (size_t)I * (size_t)j);
            const double *c = X + 3 * ((size_t)i + (size_t)I * (size_t)jm);
            const double *d = X + 3 * ((size_t)i + (size_t)I * (size_t)jp);
            double Txi[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
            double Teta[3] = {d[0] - c[0], d[1] - c[1], d[2] - c[2]};
            frame_t fr;
            /* at a collapsed side (a pole) the frame of the parameterization
               is degenerate: no curvature is taken there */
            if (!esg_patch_node_collapsed(self, k) && frame_build(d18 + 18 * k, &fr)) {
                f[k] = fabs(frame_kappa(&fr, Txi));
                g[k] = fabs(frame_kappa(&fr, Teta));
            } else {
                f[k] = g[k] = 0.0;
            }
        }
    }

    /* Pass 2: each xi line (row j): its chord-length sum, then f. */
    for (int j = 0; j < J; j++) {
        const double *row = X + 3 * (size_t)I * (size_t)j;
        double l = 0.0;
        for (int i = 0; i + 1 < I; i++)
            l += chord_length(row + 3 * i, row + 3 * (i + 1));
        for (int i = 0; i < I; i++) {
            size_t k = (size_t)i + (size_t)I * (size_t)j;
            f[k] = control_factor(self->fman[k], ac->C_xi, ac->a_xi, f[k] * l);
        }
    }

    /* Pass 3: each eta line (column i): its chord-length sum, then g. */
    for (int i = 0; i < I; i++) {
        double l = 0.0;
        for (int j = 0; j + 1 < J; j++)
            l += chord_length(X + 3 * ((size_t)i + (size_t)I * (size_t)j),
                              X + 3 * ((size_t)i + (size_t)I * (size_t)(j + 1)));
        for (int j = 0; j < J; j++) {
            size_t k = (size_t)i + (size_t)I * (size_t)j;
            g[k] = control_factor(self->gman[k], ac->C_eta, ac->a_eta, g[k] * l);
        }
    }
}
