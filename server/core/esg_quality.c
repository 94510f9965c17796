/* esg_quality.c: cell quality of one patch and the distance between two grids (METHOD §7). */
#include "esg_quality.h"
#include "esg_vec3.h"

#include <assert.h>
#include <math.h>
#include <string.h>

static const double RAD2DEG = 57.295779513082320876798154814105;

/* Angle between a and b in degrees, in [0, 180]; atan2 keeps it accurate
   near 0 and 180 where acos loses digits. A zero vector gives 0. */
static double angle_deg(const double *a, const double *b)
{
    double c[3];
    cross3(a, b, c);
    return atan2(norm3(c), dot3(a, b)) * RAD2DEG;
}

/* Ratio >= 1 of two lengths; infinite when exactly one is zero, 1 when both are. */
static double ratio_ge1(double a, double b)
{
    if (a == b)
        return 1.0;
    double lo = a < b ? a : b, hi = a < b ? b : a;
    return lo > 0.0 ? hi / lo : INFINITY;
}

/* n . (a x b) with n = ru x rv at node k (METHOD §7 corner Jacobian). */
static double corner_jacobian(const double *d18, size_t k, const double *a, const double *b)
{
    double n[3], c[3];
    cross3(d18 + 18 * k + 3, d18 + 18 * k + 6, n);
    cross3(a, b, c);
    return dot3(n, c);
}

/* Largest ratio of adjacent segment lengths along the line of `n` nodes
   starting at node k0 with stride s. */
static double line_stretch(const double *xyz, size_t k0, size_t s, size_t n)
{
    double worst = 1.0, prev = 0.0;
    for (size_t m = 0; m + 1 < n; m++) {
        double d[3];
        size_t k = k0 + m * s;
        sub3(xyz + 3 * (k + s), xyz + 3 * k, d);
        double len = norm3(d);
        if (m > 0) {
            double r = ratio_ge1(prev, len);
            if (r > worst)
                worst = r;
        }
        prev = len;
    }
    return worst;
}

void esg_quality_compute(const esg_patch_t *p, esg_quality_t *q)
{
    assert(p && q);
    memset(q, 0, sizeof *q);
    if (p->I < 2 || p->J < 2)
        return;
    assert(p->xyz && p->d18);
    const size_t I = (size_t)p->I, J = (size_t)p->J;
    const double *X = p->xyz;

    q->cells = (I - 1) * (J - 1);
    q->area_min = INFINITY;
    q->area_max = 0.0;
    q->aspect_max = 1.0;
    double orth_sq = 0.0;
    size_t orth_n = 0;

    /* orientation: a patch whose (xi, eta) runs clockwise about the normal
       is as good as one that runs counter-clockwise (blocks of a multi-block
       grid come both ways); folded cells are those against the majority */
    double sense = 0.0;
    for (size_t j = 0; j + 1 < J; j++)
        for (size_t i = 0; i + 1 < I; i++) {
            const size_t k00 = i + I * j;
            double xs[3], es[3];
            sub3(X + 3 * (k00 + 1), X + 3 * k00, xs);
            sub3(X + 3 * (k00 + I), X + 3 * k00, es);
            const double cj = corner_jacobian(p->d18, k00, xs, es);
            sense += cj > 0 ? 1.0 : cj < 0 ? -1.0 : 0.0;
        }
    const double sg = sense < 0 ? -1.0 : 1.0;

    for (size_t j = 0; j + 1 < J; j++) {
        for (size_t i = 0; i + 1 < I; i++) {
            /* corners counter-clockwise in (xi, eta): 00, 10, 11, 01 */
            const size_t k00 = i + I * j, k10 = k00 + 1, k01 = k00 + I, k11 = k01 + 1;
            const double *r00 = X + 3 * k00, *r10 = X + 3 * k10;
            const double *r11 = X + 3 * k11, *r01 = X + 3 * k01;
            double xs0[3], xs1[3], es0[3], es1[3]; /* xi sides j, j+1; eta sides i, i+1 */
            sub3(r10, r00, xs0);
            sub3(r11, r01, xs1);
            sub3(r01, r00, es0);
            sub3(r11, r10, es1);

            /* a corner on a collapsed side (a pole, a tip) is the apex of a
               triangle: zero Jacobian by construction, no angle (METHOD §9) */
            const int deg[4] = {esg_patch_node_collapsed(p, k00), esg_patch_node_collapsed(p, k10),
                                esg_patch_node_collapsed(p, k11), esg_patch_node_collapsed(p, k01)};
            /* folding: one-sided edge vectors, both pointing to increasing index */
            int folded = (!deg[0] && sg * corner_jacobian(p->d18, k00, xs0, es0) <= 0.0)
                      || (!deg[1] && sg * corner_jacobian(p->d18, k10, xs0, es1) <= 0.0)
                      || (!deg[2] && sg * corner_jacobian(p->d18, k11, xs1, es1) <= 0.0)
                      || (!deg[3] && sg * corner_jacobian(p->d18, k01, xs1, es0) <= 0.0);
            q->folded += (size_t)folded;

            /* area: triangles (00,10,11) + (00,11,01), split along the 00-11 diagonal */
            double dg[3], c1[3], c2[3];
            sub3(r11, r00, dg);
            cross3(xs0, dg, c1);
            cross3(dg, es0, c2);
            double area = 0.5 * (norm3(c1) + norm3(c2));
            if (area < q->area_min)
                q->area_min = area;
            if (area > q->area_max)
                q->area_max = area;

            /* orthogonality: angle between the xi and eta edges at each corner */
            const double orth[4] = {
                fabs(angle_deg(xs0, es0) - 90.0), fabs(angle_deg(xs0, es1) - 90.0),
                fabs(angle_deg(xs1, es1) - 90.0), fabs(angle_deg(xs1, es0) - 90.0),
            };
            for (int c = 0; c < 4; c++) {
                if (deg[c])
                    continue;
                if (orth[c] > q->orth_max)
                    q->orth_max = orth[c];
                orth_sq += orth[c] * orth[c];
                orth_n++;
            }

            /* equiangle skewness from the interior angles (edges leaving each corner) */
            double mxs0[3] = {-xs0[0], -xs0[1], -xs0[2]}, mxs1[3] = {-xs1[0], -xs1[1], -xs1[2]};
            double mes0[3] = {-es0[0], -es0[1], -es0[2]}, mes1[3] = {-es1[0], -es1[1], -es1[2]};
            const double ang[4] = {
                angle_deg(xs0, es0),   /* at 00: to 10 and to 01 */
                angle_deg(mxs0, es1),  /* at 10: to 00 and to 11 */
                angle_deg(mxs1, mes1), /* at 11: to 01 and to 10 */
                angle_deg(xs1, mes0),  /* at 01: to 11 and to 00 */
            };
            double amin = INFINITY, amax = -INFINITY;
            for (int c = 0; c < 4; c++) {
                if (deg[c])
                    continue;
                amin = ang[c] < amin ? ang[c] : amin;
                amax = ang[c] > amax ? ang[c] : amax;
            }
            double skew = amax >= amin ? fmax((amax - 90.0) / 90.0, (90.0 - amin) / 90.0) : 0.0;
            if (skew > q->skew_max)
                q->skew_max = skew;

            /* aspect: mean xi side over mean eta side, or its inverse */
            double lxi = 0.5 * (norm3(xs0) + norm3(xs1));
            double leta = 0.5 * (norm3(es0) + norm3(es1));
            double asp = ratio_ge1(lxi, leta);
            if (asp > q->aspect_max)
                q->aspect_max = asp;
        }
    }
    q->orth_rms = orth_n ? sqrt(orth_sq / (double)orth_n) : 0.0;

    /* stretching along every xi line (stride 1) and every eta line (stride I) */
    q->stretch_max = 1.0;
    for (size_t j = 0; j < J; j++) {
        double s = line_stretch(X, I * j, 1, I);
        if (s > q->stretch_max)
            q->stretch_max = s;
    }
    for (size_t i = 0; i < I; i++) {
        double s = line_stretch(X, i, I, J);
        if (s > q->stretch_max)
            q->stretch_max = s;
    }
}

double esg_grid_distance(const esg_patch_t *a, const esg_patch_t *b)
{
    assert(a && b);
    if (a->I != b->I || a->J != b->J)
        return -1.0;
    if (a->I <= 0 || a->J <= 0)
        return 0.0;
    size_t n = (size_t)a->I * (size_t)a->J;
    double worst = 0.0;
    for (size_t k = 0; k < n; k++) {
        double d[3];
        sub3(a->xyz + 3 * k, b->xyz + 3 * k, d);
        double len = norm3(d);
        if (len > worst || isnan(len))
            worst = len;
    }
    return worst;
}

double esg_quality_kink(const esg_patch_t *a, int sa, const esg_patch_t *b, int sb,
                        int reversed)
{
    const int n = esg_patch_side_nodes(a, sa);
    double worst = NAN;
    for (int t = 1; t < n - 1; t++) {
        const int tb = reversed ? n - 1 - t : t;
        const double *r0 = a->xyz + 3 * esg_patch_side_node(a, sa, t, 0);
        const double *ra = a->xyz + 3 * esg_patch_side_node(a, sa, t, 1);
        const double *r1 = b->xyz + 3 * esg_patch_side_node(b, sb, tb, 0);
        const double *rb = b->xyz + 3 * esg_patch_side_node(b, sb, tb, 1);
        double in[3], out[3];
        for (int x = 0; x < 3; x++) {
            in[x] = r0[x] - ra[x];
            out[x] = rb[x] - r1[x];
        }
        double li = sqrt(in[0] * in[0] + in[1] * in[1] + in[2] * in[2]);
        double lo = sqrt(out[0] * out[0] + out[1] * out[1] + out[2] * out[2]);
        if (!(li > 0 && lo > 0))
            continue;
        double c = (in[0] * out[0] + in[1] * out[1] + in[2] * out[2]) / (li * lo);
        double ang = acos(fmax(-1.0, fmin(1.0, c))) * 180.0 / M_PI;
        if (isnan(worst) || ang > worst)
            worst = ang;
    }
    return worst;
}
