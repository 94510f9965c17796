/* esg_intersect.c: closest points, intersection corners and intersection
   curves (METHOD §2), by small dense Newton solves. */
#include "esg_intersect.h"
#include "esg_lattice.h"
#include "esg_vec3.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

static void clamp_uv(const esg_surface_t *s, double *uv)
{
    double d[4];
    esg_surface_domain(s, d);
    uv[0] = fmin(fmax(uv[0], d[0]), d[1]);
    uv[1] = fmin(fmax(uv[1], d[2]), d[3]);
}

/* Evaluate one point (clamped into the domain first). */
static esg_status eval1(const esg_surface_t *s, double *uv, double out[18], esg_error_t *err)
{
    clamp_uv(s, uv);
    return esg_surface_eval(s, 1, uv, out, err);
}

int esg_dense_solve(int m, double *A, double *b, double *y)
{
    for (int c = 0; c < m; c++) {
        int piv = c;
        for (int r = c + 1; r < m; r++)
            if (fabs(A[r * m + c]) > fabs(A[piv * m + c]))
                piv = r;
        if (!(fabs(A[piv * m + c]) > 0))
            return -1;
        if (piv != c) {
            for (int k = 0; k < m; k++) {
                double t = A[c * m + k];
                A[c * m + k] = A[piv * m + k];
                A[piv * m + k] = t;
            }
            double t = b[c];
            b[c] = b[piv];
            b[piv] = t;
        }
        for (int r = c + 1; r < m; r++) {
            double l = A[r * m + c] / A[c * m + c];
            for (int k = c; k < m; k++)
                A[r * m + k] -= l * A[c * m + k];
            b[r] -= l * b[c];
        }
    }
    for (int r = m - 1; r >= 0; r--) {
        double s = b[r];
        for (int k = r + 1; k < m; k++)
            s -= A[r * m + k] * y[k];
        y[r] = s / A[r * m + r];
    }
    for (int r = 0; r < m; r++)
        if (!isfinite(y[r]))
            return -1;
    return 0;
}

/* ---- closest point ---------------------------------------------------- */

static esg_status project_newton(const esg_surface_t *s, const double p[3], double uv[2],
                                 double *dist, esg_error_t *err)
{
    double e[18], d[3];
    esg_status st = eval1(s, uv, e, err);
    if (st != ESG_OK)
        return st;
    for (int k = 0; k < 3; k++)
        d[k] = e[k] - p[k];
    double phi = dot3(d, d);
    for (int it = 0; it < 60; it++) {
        const double *ru = e + ESG_RU, *rv = e + ESG_RV;
        double g[2] = {dot3(ru, d), dot3(rv, d)};
        double H[4] = {dot3(ru, ru) + dot3(e + ESG_RUU, d), dot3(ru, rv) + dot3(e + ESG_RUV, d),
                       0, dot3(rv, rv) + dot3(e + ESG_RVV, d)};
        H[2] = H[1];
        if (!(H[0] > 0 && H[0] * H[3] - H[1] * H[2] > 0)) {   /* Gauss-Newton */
            H[0] = dot3(ru, ru);
            H[1] = H[2] = dot3(ru, rv);
            H[3] = dot3(rv, rv);
        }
        double b[2] = {-g[0], -g[1]}, step[2];
        if (esg_dense_solve(2, H, b, step) != 0)
            break;
        double lam = 1, trial[2], et[18];
        int ok = 0;
        for (int bt = 0; bt < 30; bt++, lam *= 0.5) {
            trial[0] = uv[0] + lam * step[0];
            trial[1] = uv[1] + lam * step[1];
            if ((st = eval1(s, trial, et, err)) != ESG_OK)
                return st;
            double dt[3] = {et[0] - p[0], et[1] - p[1], et[2] - p[2]};
            double pt = dot3(dt, dt);
            if (pt <= phi) {
                memcpy(d, dt, sizeof d);
                ok = pt < phi || pt == 0;
                phi = pt;
                break;
            }
        }
        double moved = fabs(trial[0] - uv[0]) + fabs(trial[1] - uv[1]);
        if (ok) {
            uv[0] = trial[0];
            uv[1] = trial[1];
            memcpy(e, et, sizeof e);
        }
        if (!ok || moved < 1e-15 * (1 + fabs(uv[0]) + fabs(uv[1])))
            break;
    }
    if (dist)
        *dist = sqrt(phi);
    return ESG_OK;
}

esg_status esg_surface_project(const esg_surface_t *s, const double p[3], double uv[2],
                               double *dist, esg_error_t *err)
{
    if (!isfinite(p[0]) || !isfinite(p[1]) || !isfinite(p[2]))
        return esg_error_set(err, ESG_EINVAL, "project: the point is not finite");
    if (isnan(uv[0]) || isnan(uv[1])) {
        enum { NS = 33 };
        double dom[4], best = INFINITY;
        esg_surface_domain(s, dom);
        double *sm = malloc(2 * NS * NS * sizeof *sm), *ev = malloc(18 * NS * NS * sizeof *ev);
        if (!sm || !ev) {
            free(sm);
            free(ev);
            return esg_error_set(err, ESG_ENOMEM, "project: out of memory");
        }
        for (int j = 0; j < NS; j++)
            for (int i = 0; i < NS; i++) {
                sm[2 * (i + NS * j)] = dom[0] + (dom[1] - dom[0]) * i / (NS - 1);
                sm[2 * (i + NS * j) + 1] = dom[2] + (dom[3] - dom[2]) * j / (NS - 1);
            }
        esg_status st = esg_surface_eval(s, NS * NS, sm, ev, err);
        for (int k = 0; st == ESG_OK && k < NS * NS; k++) {
            const double *r = ev + 18 * k;
            double d[3] = {r[0] - p[0], r[1] - p[1], r[2] - p[2]};
            if (dot3(d, d) < best) {
                best = dot3(d, d);
                uv[0] = sm[2 * k];
                uv[1] = sm[2 * k + 1];
            }
        }
        free(sm);
        free(ev);
        if (st != ESG_OK)
            return st;
    }
    return project_newton(s, p, uv, dist, err);
}

esg_status esg_surface_invert(const esg_surface_t *s, size_t n, const double *p, double *uv,
                              double *dist, esg_error_t *err)
{
    enum { NS = 33, MAX_ROUNDS = 200 };
    if (n == 0)
        return ESG_OK;
    for (size_t k = 0; k < 3 * n; k++)
        if (!isfinite(p[k]))
            return esg_error_set(err, ESG_EINVAL, "invert: point %zu is not finite", k / 3);
    double dom[4];
    esg_surface_domain(s, dom);
    esg_status st = ESG_OK;
    const size_t nbuf = n > NS * NS ? n : NS * NS;
    double *e = malloc(18 * n * sizeof *e), *et = malloc(18 * nbuf * sizeof *et);
    double *tr = malloc(2 * nbuf * sizeof *tr), *step = malloc(2 * n * sizeof *step);
    double *lam = malloc(n * sizeof *lam), *phi = malloc(n * sizeof *phi);
    size_t *act = malloc(n * sizeof *act);
    if (!e || !et || !tr || !step || !lam || !phi || !act) {
        st = esg_error_set(err, ESG_ENOMEM, "invert: out of memory");
        goto done;
    }
    int need_sample = 0;
    for (size_t k = 0; k < n; k++)
        need_sample |= isnan(uv[2 * k]) || isnan(uv[2 * k + 1]);
    if (need_sample) {
        for (int j = 0; j < NS; j++)
            for (int i = 0; i < NS; i++) {
                tr[2 * (i + NS * j)] = dom[0] + (dom[1] - dom[0]) * i / (NS - 1);
                tr[2 * (i + NS * j) + 1] = dom[2] + (dom[3] - dom[2]) * j / (NS - 1);
            }
        if ((st = esg_surface_eval(s, NS * NS, tr, et, err)) != ESG_OK)
            goto done;
        for (size_t k = 0; k < n; k++) {
            if (!isnan(uv[2 * k]) && !isnan(uv[2 * k + 1]))
                continue;
            double best = INFINITY;
            for (size_t m = 0; m < NS * NS; m++) {
                double d[3];
                sub3(et + 18 * m, p + 3 * k, d);
                if (dot3(d, d) < best) {
                    best = dot3(d, d);
                    uv[2 * k] = tr[2 * m];
                    uv[2 * k + 1] = tr[2 * m + 1];
                }
            }
        }
    }
    for (size_t k = 0; k < n; k++)
        clamp_uv(s, uv + 2 * k);
    if ((st = esg_surface_eval(s, n, uv, e, err)) != ESG_OK)
        goto done;
    size_t na = 0;
    for (size_t k = 0; k < n; k++) {
        double d[3];
        sub3(e + 18 * k, p + 3 * k, d);
        phi[k] = dot3(d, d);
        lam[k] = 1;
        step[2 * k] = step[2 * k + 1] = NAN;   /* a new Newton step is due */
        act[na++] = k;
    }
    for (int round = 0; round < MAX_ROUNDS && na > 0; round++) {
        /* a Newton step on |r - p|^2 for each active point that needs one
           (Gauss-Newton where the Hessian is not positive) */
        size_t keep = 0;
        for (size_t a = 0; a < na; a++) {
            const size_t k = act[a];
            const double *ek = e + 18 * k, *ru = ek + ESG_RU, *rv = ek + ESG_RV;
            if (isnan(step[2 * k])) {
                double d[3];
                sub3(ek, p + 3 * k, d);
                double g[2] = {dot3(ru, d), dot3(rv, d)};
                double H[4] = {dot3(ru, ru) + dot3(ek + ESG_RUU, d),
                               dot3(ru, rv) + dot3(ek + ESG_RUV, d), 0,
                               dot3(rv, rv) + dot3(ek + ESG_RVV, d)};
                H[2] = H[1];
                if (!(H[0] > 0 && H[0] * H[3] - H[1] * H[2] > 0)) {
                    H[0] = dot3(ru, ru);
                    H[1] = H[2] = dot3(ru, rv);
                    H[3] = dot3(rv, rv);
                }
                double b[2] = {-g[0], -g[1]}, y[2];
                if (esg_dense_solve(2, H, b, y) != 0)
                    continue;   /* singular: leave it where it is */
                step[2 * k] = y[0];
                step[2 * k + 1] = y[1];
                lam[k] = 1;
                /* converged: the step moves the point by less than 1e-12
                   relative (METHOD §9) */
                double dr[3];
                for (int x = 0; x < 3; x++)
                    dr[x] = ru[x] * y[0] + rv[x] * y[1];
                if (norm3(dr) <= 1e-13 * (1 + norm3(p + 3 * k)) || phi[k] == 0)
                    continue;
            }
            tr[2 * keep] = uv[2 * k] + lam[k] * step[2 * k];
            tr[2 * keep + 1] = uv[2 * k + 1] + lam[k] * step[2 * k + 1];
            clamp_uv(s, tr + 2 * keep);
            act[keep++] = k;
        }
        na = keep;
        if (na == 0)
            break;
        if ((st = esg_surface_eval(s, na, tr, et, err)) != ESG_OK)
            goto done;
        keep = 0;
        for (size_t a = 0; a < na; a++) {
            const size_t k = act[a];
            double d[3];
            sub3(et + 18 * a, p + 3 * k, d);
            const double pt = dot3(d, d);
            const double moved = fabs(tr[2 * a] - uv[2 * k]) + fabs(tr[2 * a + 1] - uv[2 * k + 1]);
            if (pt <= phi[k]) {
                uv[2 * k] = tr[2 * a];
                uv[2 * k + 1] = tr[2 * a + 1];
                memcpy(e + 18 * k, et + 18 * a, 18 * sizeof *e);
                phi[k] = pt;
                step[2 * k] = step[2 * k + 1] = NAN;
                if (moved <= 1e-15 * (1 + fabs(uv[2 * k]) + fabs(uv[2 * k + 1])))
                    continue;   /* stalled on the domain's border, or converged */
            } else {
                lam[k] *= 0.5;
                if (lam[k] < 1e-10)
                    continue;   /* no descent left: the foot point */
            }
            act[keep++] = k;
        }
        na = keep;
    }
    if (dist)
        for (size_t k = 0; k < n; k++)
            dist[k] = sqrt(phi[k]);
done:
    free(e);
    free(et);
    free(tr);
    free(step);
    free(lam);
    free(phi);
    free(act);
    return st;
}

/* ---- corners ---------------------------------------------------------- */

esg_status esg_intersect_corner(const esg_surface_t *s1, const esg_surface_t *s2,
                                const esg_surface_t *s3, int fix, double x[6],
                                esg_error_t *err)
{
    const int six = s3 != NULL, m = six ? 6 : 3, neq = m;
    double e1[18], e2[18], e3[18], F[6], phi = 0, scale = 1;
    esg_status st;
#define EVAL_ALL(xx)                                                                      \
    (((st = eval1(s1, (xx), e1, err)) != ESG_OK || (st = eval1(s2, (xx) + 2, e2, err)) != \
                                                      ESG_OK ||                          \
      (six && (st = eval1(s3, (xx) + 4, e3, err)) != ESG_OK)))
    if (EVAL_ALL(x))
        return st;
    for (int it = 0; it < 100; it++) {
        phi = 0;
        for (int k = 0; k < 3; k++) {
            F[k] = e1[k] - e2[k];
            if (six)
                F[3 + k] = e1[k] - e3[k];
        }
        for (int k = 0; k < neq; k++)
            phi += F[k] * F[k];
        scale = 1 + sqrt(dot3(e1, e1));
        if (sqrt(phi) <= 1e-12 * scale)
            return ESG_OK;
        double A[36] = {0}, b[6], y[6];
        for (int k = 0; k < 3; k++) {
            if (six) {
                const double row1[6] = {e1[ESG_RU + k], e1[ESG_RV + k], -e2[ESG_RU + k],
                                        -e2[ESG_RV + k], 0, 0};
                const double row2[6] = {e1[ESG_RU + k], e1[ESG_RV + k], 0, 0, -e3[ESG_RU + k],
                                        -e3[ESG_RV + k]};
                memcpy(A + 6 * k, row1, sizeof row1);
                memcpy(A + 6 * (3 + k), row2, sizeof row2);
            } else {
                A[3 * k] = e1[(fix == 0 ? ESG_RV : ESG_RU) + k];
                A[3 * k + 1] = -e2[ESG_RU + k];
                A[3 * k + 2] = -e2[ESG_RV + k];
            }
        }
        for (int k = 0; k < neq; k++)
            b[k] = -F[k];
        if (esg_dense_solve(m, A, b, y) != 0)
            break;
        double dx[6] = {0};
        if (six)
            memcpy(dx, y, sizeof dx);
        else {
            dx[1 - fix] = y[0];
            dx[2] = y[1];
            dx[3] = y[2];
        }
        double lam = 1, xt[6];
        int ok = 0;
        for (int bt = 0; bt < 30 && !ok; bt++, lam *= 0.5) {
            for (int k = 0; k < 6; k++)
                xt[k] = x[k] + lam * dx[k];
            if (EVAL_ALL(xt))
                return st;
            double pt = 0;
            for (int k = 0; k < 3; k++) {
                double a = e1[k] - e2[k], c = six ? e1[k] - e3[k] : 0;
                pt += a * a + c * c;
            }
            ok = pt < phi;
        }
        if (!ok)
            break;
        memcpy(x, xt, sizeof xt);
    }
#undef EVAL_ALL
    return esg_error_set(err, ESG_ENOCONV,
                         "Newton did not reach the intersection (distance %.3g left at "
                         "u1=%.6g v1=%.6g)",
                         sqrt(phi), x[0], x[1]);
}

/* ---- curve points ----------------------------------------------------- */

esg_status esg_intersect_point(const esg_surface_t *s1, const esg_surface_t *s2,
                               const double p[3], const double t[3], double x[4],
                               esg_error_t *err)
{
    double e1[18], e2[18], phi = INFINITY;
    esg_status st;
    if ((st = eval1(s1, x, e1, err)) != ESG_OK || (st = eval1(s2, x + 2, e2, err)) != ESG_OK)
        return st;
    const double scale = 1 + sqrt(dot3(p, p));
    for (int it = 0; it < 60; it++) {
        double F[4], dp[3];
        for (int k = 0; k < 3; k++) {
            F[k] = e1[k] - e2[k];
            dp[k] = e1[k] - p[k];
        }
        F[3] = dot3(t, dp);
        phi = F[0] * F[0] + F[1] * F[1] + F[2] * F[2] + F[3] * F[3];
        if (sqrt(phi) <= 1e-13 * scale)
            return ESG_OK;
        double A[16], b[4], y[4];
        for (int k = 0; k < 3; k++) {
            A[4 * k] = e1[ESG_RU + k];
            A[4 * k + 1] = e1[ESG_RV + k];
            A[4 * k + 2] = -e2[ESG_RU + k];
            A[4 * k + 3] = -e2[ESG_RV + k];
        }
        A[12] = dot3(t, e1 + ESG_RU);
        A[13] = dot3(t, e1 + ESG_RV);
        A[14] = A[15] = 0;
        for (int k = 0; k < 4; k++)
            b[k] = -F[k];
        if (esg_dense_solve(4, A, b, y) != 0)
            break;
        double lam = 1, xt[4];
        int ok = 0;
        for (int bt = 0; bt < 30 && !ok; bt++, lam *= 0.5) {
            for (int k = 0; k < 4; k++)
                xt[k] = x[k] + lam * y[k];
            if ((st = eval1(s1, xt, e1, err)) != ESG_OK ||
                (st = eval1(s2, xt + 2, e2, err)) != ESG_OK)
                return st;
            double pt = 0, d1[3];
            for (int k = 0; k < 3; k++) {
                double a = e1[k] - e2[k];
                pt += a * a;
                d1[k] = e1[k] - p[k];
            }
            double c = dot3(t, d1);
            ok = pt + c * c < phi;
        }
        if (!ok)
            break;
        memcpy(x, xt, sizeof xt);
    }
    return esg_error_set(err, ESG_ENOCONV,
                         "no point of the intersection curve near (%.6g, %.6g, %.6g) (distance "
                         "%.3g)",
                         p[0], p[1], p[2], sqrt(phi));
}

/* Unit tangent n1 x n2 of the curve at x, and r1 there. */
static esg_status curve_tangent(const esg_surface_t *s1, const esg_surface_t *s2, double x[4],
                                double r[3], double t[3], esg_error_t *err)
{
    double e1[18], e2[18], n1[3], n2[3];
    esg_status st;
    if ((st = eval1(s1, x, e1, err)) != ESG_OK || (st = eval1(s2, x + 2, e2, err)) != ESG_OK)
        return st;
    cross3(e1 + ESG_RU, e1 + ESG_RV, n1);
    cross3(e2 + ESG_RU, e2 + ESG_RV, n2);
    double l1 = sqrt(dot3(n1, n1)), l2 = sqrt(dot3(n2, n2));
    for (int k = 0; k < 3; k++) {
        n1[k] /= l1;
        n2[k] /= l2;
    }
    cross3(n1, n2, t);
    double lt = sqrt(dot3(t, t));
    if (!(lt > 1e-8))
        return esg_error_set(err, ESG_EDEGENERATE,
                             "the surfaces touch tangentially at (%.6g, %.6g, %.6g)", e1[0],
                             e1[1], e1[2]);
    for (int k = 0; k < 3; k++) {
        t[k] /= lt;
        r[k] = e1[k];
    }
    return ESG_OK;
}

/* Parameter change of surface s for a small physical displacement dr
   (least squares: I^-1 (ru.dr, rv.dr)). */
static void param_step(const esg_surface_t *s, const double uv[2], const double dr[3],
                       double duv[2])
{
    double e[18], tmp[2] = {uv[0], uv[1]};
    esg_error_t ignore = {0};
    duv[0] = duv[1] = 0;
    if (eval1(s, tmp, e, &ignore) != ESG_OK)
        return;
    const double *ru = e + ESG_RU, *rv = e + ESG_RV;
    double E = dot3(ru, ru), F = dot3(ru, rv), G = dot3(rv, rv), det = E * G - F * F;
    double a = dot3(ru, dr), b = dot3(rv, dr);
    duv[0] = (G * a - F * b) / det;
    duv[1] = (E * b - F * a) / det;
}

/* ---- batched curve points ------------------------------------------- */

/* Put m points x[4k..] = (u1, v1, u2, v2) on the intersection curve of s1
   and s2, each in the plane through p[3k] normal to t[3k]: Newton on every
   point in lockstep, so that each round is one evaluation of each surface
   (METHOD §9, batched evaluation). ESG_ENOCONV names the first point that
   does not reach |r1 - r2| + |t.(r1 - p)| <= 1e-13 (1 + |p|). */
static esg_status points_batch(const esg_surface_t *s1, const esg_surface_t *s2, size_t m,
                               const double *p, const double *t, double *x, esg_error_t *err)
{
    enum { MAX_ROUNDS = 120 };
    esg_status st = ESG_OK;
    double *e1 = malloc(18 * m * sizeof *e1), *e2 = malloc(18 * m * sizeof *e2);
    double *uv1 = malloc(2 * m * sizeof *uv1), *uv2 = malloc(2 * m * sizeof *uv2);
    double *xt = malloc(4 * m * sizeof *xt), *step = malloc(4 * m * sizeof *step);
    double *phi = malloc(m * sizeof *phi), *lam = malloc(m * sizeof *lam);
    size_t *act = malloc(m * sizeof *act);
    unsigned char *done = calloc(m, 1);
    if (!e1 || !e2 || !uv1 || !uv2 || !xt || !step || !phi || !lam || !act || !done) {
        st = esg_error_set(err, ESG_ENOMEM, "trace: out of memory");
        goto out;
    }
#define RESID(k, a, b, out_phi)                                                   \
    do {                                                                          \
        double F_[4], dp_[3];                                                     \
        for (int c_ = 0; c_ < 3; c_++) {                                          \
            F_[c_] = (a)[c_] - (b)[c_];                                           \
            dp_[c_] = (a)[c_] - p[3 * (k) + c_];                                  \
        }                                                                         \
        F_[3] = dot3(t + 3 * (k), dp_);                                           \
        (out_phi) = F_[0] * F_[0] + F_[1] * F_[1] + F_[2] * F_[2] + F_[3] * F_[3]; \
    } while (0)
    for (size_t k = 0; k < m; k++) {
        clamp_uv(s1, x + 4 * k);
        clamp_uv(s2, x + 4 * k + 2);
        memcpy(uv1 + 2 * k, x + 4 * k, 2 * sizeof *x);
        memcpy(uv2 + 2 * k, x + 4 * k + 2, 2 * sizeof *x);
    }
    if ((st = esg_surface_eval(s1, m, uv1, e1, err)) != ESG_OK ||
        (st = esg_surface_eval(s2, m, uv2, e2, err)) != ESG_OK)
        goto out;
    for (size_t k = 0; k < m; k++) {
        RESID(k, e1 + 18 * k, e2 + 18 * k, phi[k]);
        lam[k] = 1;
        step[4 * k] = NAN;
    }
    for (int round = 0; round < MAX_ROUNDS; round++) {
        size_t na = 0;
        for (size_t k = 0; k < m; k++) {
            if (done[k])
                continue;
            const double tol = 1e-13 * (1 + sqrt(dot3(p + 3 * k, p + 3 * k)));
            if (sqrt(phi[k]) <= tol) {
                done[k] = 1;
                continue;
            }
            if (isnan(step[4 * k])) {
                const double *a1 = e1 + 18 * k, *a2 = e2 + 18 * k;
                double A[16], b[4], y[4], dp[3];
                for (int c = 0; c < 3; c++) {
                    A[4 * c] = a1[ESG_RU + c];
                    A[4 * c + 1] = a1[ESG_RV + c];
                    A[4 * c + 2] = -a2[ESG_RU + c];
                    A[4 * c + 3] = -a2[ESG_RV + c];
                    b[c] = -(a1[c] - a2[c]);
                    dp[c] = a1[c] - p[3 * k + c];
                }
                A[12] = dot3(t + 3 * k, a1 + ESG_RU);
                A[13] = dot3(t + 3 * k, a1 + ESG_RV);
                A[14] = A[15] = 0;
                b[3] = -dot3(t + 3 * k, dp);
                if (esg_dense_solve(4, A, b, y) != 0) {
                    st = esg_error_set(err, ESG_ENOCONV,
                                       "the curve point near (%.6g, %.6g, %.6g) is singular (the "
                                       "surfaces touch tangentially there?)",
                                       p[3 * k], p[3 * k + 1], p[3 * k + 2]);
                    goto out;
                }
                memcpy(step + 4 * k, y, sizeof y);
                lam[k] = 1;
            }
            for (int c = 0; c < 4; c++)
                xt[4 * na + c] = x[4 * k + c] + lam[k] * step[4 * k + c];
            clamp_uv(s1, xt + 4 * na);
            clamp_uv(s2, xt + 4 * na + 2);
            memcpy(uv1 + 2 * na, xt + 4 * na, 2 * sizeof *x);
            memcpy(uv2 + 2 * na, xt + 4 * na + 2, 2 * sizeof *x);
            act[na++] = k;
        }
        if (na == 0)
            break;
        double *f1 = malloc(18 * na * sizeof *f1), *f2 = malloc(18 * na * sizeof *f2);
        if (!f1 || !f2) {
            free(f1);
            free(f2);
            st = esg_error_set(err, ESG_ENOMEM, "trace: out of memory");
            goto out;
        }
        if ((st = esg_surface_eval(s1, na, uv1, f1, err)) != ESG_OK ||
            (st = esg_surface_eval(s2, na, uv2, f2, err)) != ESG_OK) {
            free(f1);
            free(f2);
            goto out;
        }
        for (size_t a = 0; a < na; a++) {
            const size_t k = act[a];
            double pt;
            RESID(k, f1 + 18 * a, f2 + 18 * a, pt);
            if (pt < phi[k]) {
                memcpy(x + 4 * k, xt + 4 * a, 4 * sizeof *x);
                memcpy(e1 + 18 * k, f1 + 18 * a, 18 * sizeof *e1);
                memcpy(e2 + 18 * k, f2 + 18 * a, 18 * sizeof *e2);
                phi[k] = pt;
                step[4 * k] = NAN;
            } else if ((lam[k] *= 0.5) < 1e-9) {
                done[k] = 2;   /* no descent left */
            }
        }
        free(f1);
        free(f2);
    }
#undef RESID
    for (size_t k = 0; k < m; k++)
        if (!(sqrt(phi[k]) <= 1e-11 * (1 + sqrt(dot3(p + 3 * k, p + 3 * k))))) {
            st = esg_error_set(err, ESG_ENOCONV,
                               "no point of the intersection curve near (%.6g, %.6g, %.6g) "
                               "(distance %.3g)",
                               p[3 * k], p[3 * k + 1], p[3 * k + 2], sqrt(phi[k]));
            break;
        }
out:
    free(e1);
    free(e2);
    free(uv1);
    free(uv2);
    free(xt);
    free(step);
    free(phi);
    free(lam);
    free(act);
    free(done);
    return st;
}

/* ---- surrogates ------------------------------------------------------- */

/* Samples per direction of a tracing surrogate. */
#define SURROGATE_N 129

/* A C1 bicubic Hermite stand-in for s over its whole domain, built from one
   batched evaluation of SURROGATE_N^2 points (r, ru, rv, ruv): the tracer
   marches on it, so that a remote engine is asked once per surface, and
   the curve's nodes are then put on the real surfaces (points_batch).
   Caller owns *out. */
static esg_status surrogate(const esg_surface_t *s, esg_surface_t **out, esg_error_t *err)
{
    enum { NS = SURROGATE_N };
    double dom[4], u[NS], v[NS];
    esg_surface_domain(s, dom);
    for (int k = 0; k < NS; k++) {
        u[k] = k == NS - 1 ? dom[1] : dom[0] + (dom[1] - dom[0]) * k / (NS - 1);
        v[k] = k == NS - 1 ? dom[3] : dom[2] + (dom[3] - dom[2]) * k / (NS - 1);
    }
    double *uv = malloc(2 * NS * NS * sizeof *uv), *ev = malloc(18 * NS * NS * sizeof *ev);
    double *rows = malloc(12 * NS * NS * sizeof *rows);
    esg_status st = ESG_OK;
    esg_lattice_t *lat = NULL;
    if (!uv || !ev || !rows) {
        st = esg_error_set(err, ESG_ENOMEM, "trace: out of memory");
        goto done;
    }
    for (int j = 0; j < NS; j++)
        for (int i = 0; i < NS; i++) {
            uv[2 * (i + NS * j)] = u[i];
            uv[2 * (i + NS * j) + 1] = v[j];
        }
    if ((st = esg_surface_eval(s, NS * NS, uv, ev, err)) != ESG_OK)
        goto done;
    for (size_t k = 0; k < (size_t)NS * NS; k++) {
        memcpy(rows + 12 * k, ev + 18 * k, 9 * sizeof *rows);            /* r, ru, rv */
        memcpy(rows + 12 * k + 9, ev + 18 * k + ESG_RUV, 3 * sizeof *rows); /* ruv */
    }
    if (!(lat = esg_lattice_new(NS, NS, u, v, err)) ||
        (st = esg_lattice_put_rows(lat, 0, NS, rows, err)) != ESG_OK ||
        (st = esg_lattice_commit(lat, esg_surface_name(s), out, err)) != ESG_OK) {
        if (st == ESG_OK)
            st = err && err->status ? err->status : ESG_ENOMEM;
    }
done:
    esg_lattice_destroy(&lat);
    free(uv);
    free(ev);
    free(rows);
    return st;
}

/* ---- marching --------------------------------------------------------- */

/* A traced polyline: per point x (u1, v1, u2, v2), r1 and the arc length. */
#define PSTRIDE 8
typedef struct {
    double *p;           /* [PSTRIDE np]                                     */
    size_t np, cap;
    double len;          /* arc length to the last point                     */
} poly_t;

static int poly_push(poly_t *P, const double x[4], const double r[3], double s)
{
    if (P->np == P->cap) {
        size_t cap = P->cap ? 2 * P->cap : 256;
        double *q = realloc(P->p, cap * PSTRIDE * sizeof *q);
        if (!q)
            return -1;
        P->p = q;
        P->cap = cap;
    }
    double *o = P->p + PSTRIDE * P->np++;
    memcpy(o, x, 4 * sizeof *o);
    memcpy(o + 4, r, 3 * sizeof *o);
    o[7] = s;
    P->len = s;
    return 0;
}

/* March along the curve of s1 and s2 from a towards b, leaving a along
   sign * (the tangent turned towards the chord), with steps of at most ds0,
   for at most max_len (and 1000 chords).
   *P receives the points (also when b is not reached: the tracer may join
   two partial traces). ESG_OK when b is reached. */
static esg_status march(const esg_surface_t *s1, const esg_surface_t *s2, const double a[4],
                        const double b[4], double sign, double ds0, double L0, double max_len,
                        poly_t *P, esg_error_t *err)
{
    esg_status st;
    double x[4], r[3], t[3], ra[3], rb[3], tb[3], xb[4];
    memcpy(xb, b, sizeof xb);
    memcpy(x, a, sizeof x);
    if ((st = curve_tangent(s1, s2, xb, rb, tb, err)) != ESG_OK ||
        (st = curve_tangent(s1, s2, x, ra, t, err)) != ESG_OK)
        return st;
    double chord[3] = {rb[0] - ra[0], rb[1] - ra[1], rb[2] - ra[2]};
    const double flip = (dot3(t, chord) < 0 ? -1 : 1) * sign;
    for (int k = 0; k < 3; k++)
        t[k] *= flip;
    double s = 0, ds = ds0;
    if (poly_push(P, x, ra, 0))
        return esg_error_set(err, ESG_ENOMEM, "trace: out of memory");
    memcpy(r, ra, sizeof r);
    for (size_t step = 0; step < 400000; step++) {
        double tob[3] = {rb[0] - r[0], rb[1] - r[1], rb[2] - r[2]};
        double db = sqrt(dot3(tob, tob));
        if (db <= 1.5 * ds && dot3(tob, t) > 0) {
            if (poly_push(P, b, rb, s + db))
                return esg_error_set(err, ESG_ENOMEM, "trace: out of memory");
            return ESG_OK;
        }
        double xn[4], rn[3], tn[3];
        int ok = 0;
        for (int tries = 0; tries < 12 && !ok; tries++) {
            double p[3] = {r[0] + ds * t[0], r[1] + ds * t[1], r[2] + ds * t[2]};
            double dr[3] = {ds * t[0], ds * t[1], ds * t[2]}, d1[2], d2[2];
            param_step(s1, x, dr, d1);
            param_step(s2, x + 2, dr, d2);
            xn[0] = x[0] + d1[0];
            xn[1] = x[1] + d1[1];
            xn[2] = x[2] + d2[0];
            xn[3] = x[3] + d2[1];
            esg_error_t e2 = {0};
            if (esg_intersect_point(s1, s2, p, t, xn, &e2) == ESG_OK &&
                curve_tangent(s1, s2, xn, rn, tn, &e2) == ESG_OK) {
                if (dot3(tn, t) < 0)
                    for (int k = 0; k < 3; k++)
                        tn[k] = -tn[k];
                double dd[3] = {rn[0] - r[0], rn[1] - r[1], rn[2] - r[2]};
                double len = sqrt(dot3(dd, dd));
                /* accept small turns only, and real progress */
                ok = dot3(tn, t) > cos(0.15) && len > 0.5 * ds && len < 1.5 * ds;
            }
            if (!ok)
                ds *= 0.5;
        }
        if (!ok)
            return esg_error_set(err, ESG_ENOCONV,
                                 "the intersection curve could not be followed beyond "
                                 "(%.6g, %.6g, %.6g)",
                                 r[0], r[1], r[2]);
        double dd[3] = {rn[0] - r[0], rn[1] - r[1], rn[2] - r[2]};
        s += sqrt(dot3(dd, dd));
        memcpy(x, xn, sizeof x);
        memcpy(r, rn, sizeof r);
        memcpy(t, tn, sizeof t);
        if (poly_push(P, x, r, s))
            return esg_error_set(err, ESG_ENOMEM, "trace: out of memory");
        if (ds < ds0)
            ds = fmin(ds0, 1.5 * ds);
        if (s > fmin(1000 * L0, max_len))
            break;
    }
    return esg_error_set(err, ESG_ENOCONV,
                         "the intersection curve traced from (%.6g, %.6g, %.6g) never "
                         "reaches (%.6g, %.6g, %.6g)",
                         ra[0], ra[1], ra[2], rb[0], rb[1], rb[2]);
}

/* Reverse a polyline in place (arc length measured from the other end). */
static void poly_reverse(poly_t *P)
{
    for (size_t i = 0, j = P->np ? P->np - 1 : 0; i < j; i++, j--)
        for (int c = 0; c < PSTRIDE; c++) {
            double t = P->p[PSTRIDE * i + c];
            P->p[PSTRIDE * i + c] = P->p[PSTRIDE * j + c];
            P->p[PSTRIDE * j + c] = t;
        }
    for (size_t i = 0; i < P->np; i++)
        P->p[PSTRIDE * i + 7] = P->len - P->p[PSTRIDE * i + 7];
}

/* Two partial traces, A from a and B from b, that stopped where the curve
   could not be followed (a kink): join A's first points with B's, reversed,
   where they come within tol of each other. 0 when joined into *A. */
static int poly_join(poly_t *A, poly_t *B, double tol)
{
    size_t bi = 0, bj = 0;
    double best = INFINITY;
    for (size_t i = 0; i < A->np; i++)
        for (size_t j = 0; j < B->np; j++) {
            double d[3];
            sub3(A->p + PSTRIDE * i + 4, B->p + PSTRIDE * j + 4, d);
            if (norm3(d) < best) {
                best = norm3(d);
                bi = i;
                bj = j;
            }
        }
    if (!(best <= tol) || bi == 0 || bj == 0)
        return -1;
    A->np = bi + 1;
    double s = A->p[PSTRIDE * bi + 7];
    for (size_t j = bj; j-- > 0;) {
        double d[3];
        sub3(B->p + PSTRIDE * j + 4, A->p + PSTRIDE * (A->np - 1) + 4, d);
        s += norm3(d);
        if (poly_push(A, B->p + PSTRIDE * j, B->p + PSTRIDE * j + 4, s))
            return -1;
    }
    return 0;
}

esg_status esg_intersect_trace(const esg_surface_t *s1, const esg_surface_t *s2,
                               const double a[4], const double b[4], int n, double *out,
                               esg_error_t *err)
{
    if (n < 2)
        return esg_error_set(err, ESG_EINVAL, "trace: needs at least 2 nodes, got %d", n);
    esg_surface_t *S1 = NULL, *S2 = NULL;
    poly_t cand[4] = {{0}}, *best = NULL;
    double *P = NULL, *T = NULL;
    esg_status st;
    if ((st = surrogate(s1, &S1, err)) != ESG_OK || (st = surrogate(s2, &S2, err)) != ESG_OK)
        goto done;
    {
        double ea[18], eb[18], x[4];
        memcpy(x, a, sizeof x);
        if ((st = eval1(S1, x, ea, err)) != ESG_OK)
            goto done;
        memcpy(x, b, sizeof x);
        if ((st = eval1(S1, x, eb, err)) != ESG_OK)
            goto done;
        double chord[3];
        sub3(eb, ea, chord);
        const double L0 = norm3(chord);
        if (!(L0 > 0)) {
            st = esg_error_set(err, ESG_EINVAL, "the curve's two ends are the same point");
            goto done;
        }
        const double ds0 = fmin(L0 / (8.0 * (n > 2 ? n - 1 : 1)), L0 / 64);
        /* Whether the curve is found must not depend on its direction at
           the ends or on which end the side starts at: march from a both
           ways, then from b both ways; among the traces that arrive the
           shortest wins; failing all, two partial traces that meet. */
        esg_error_t first = {0};
        for (int c = 0; c < 4; c++) {
            esg_error_t e = {0};
            const int from_b = c >= 2;
            st = march(S1, S2, from_b ? b : a, from_b ? a : b, (c & 1) ? -1.0 : 1.0, ds0, L0,
                       best ? best->len : INFINITY, &cand[c], &e);
            if (st == ESG_ENOMEM) {
                if (err)
                    *err = e;
                goto done;
            }
            if (c == 0)
                first = e;
            if (st == ESG_OK) {
                if (from_b)
                    poly_reverse(&cand[c]);
                if (!best || cand[c].len < best->len)
                    best = &cand[c];
            }
            if (c == 1 && best)
                break;
        }
        for (int ca = 0; !best && ca < 2; ca++)
            for (int cb = 2; !best && cb < 4; cb++)
                if (poly_join(&cand[ca], &cand[cb], 2 * ds0) == 0)
                    best = &cand[ca];
        if (!best) {
            st = first.status ? first.status : ESG_ENOCONV;
            if (err)
                *err = first;
            goto done;
        }
    }
    /* the nodes at equal arc length, put on the real surfaces together */
    P = malloc(3 * (size_t)n * sizeof *P);
    T = malloc(3 * (size_t)n * sizeof *T);
    if (!P || !T) {
        st = esg_error_set(err, ESG_ENOMEM, "trace: out of memory");
        goto done;
    }
    const double *pts = best->p;
    const size_t np = best->np;
    const double s = best->len;
    memcpy(out, a, 4 * sizeof *out);
    memcpy(out + 4 * (n - 1), b, 4 * sizeof *out);
    size_t seg = 0;
    for (int m = 1; m < n - 1; m++) {
        double target = s * m / (n - 1);
        while (seg + 2 < np && pts[PSTRIDE * (seg + 1) + 7] < target)
            seg++;
        const double *p0 = pts + PSTRIDE * seg, *p1 = pts + PSTRIDE * (seg + 1);
        const double w = (target - p0[7]) / (p1[7] - p0[7]);
        double *pm = P + 3 * (m - 1), *tm = T + 3 * (m - 1);
        for (int k = 0; k < 4; k++)
            out[4 * m + k] = (1 - w) * p0[k] + w * p1[k];
        for (int k = 0; k < 3; k++) {
            pm[k] = (1 - w) * p0[4 + k] + w * p1[4 + k];
            tm[k] = p1[4 + k] - p0[4 + k];
        }
        const double lt = norm3(tm);
        for (int k = 0; k < 3; k++)
            tm[k] /= lt;
    }
    if (n > 2)
        st = points_batch(s1, s2, (size_t)n - 2, P, T, out + 4, err);
    else
        st = ESG_OK;
done:
    for (int c = 0; c < 4; c++)
        free(cand[c].p);
    free(P);
    free(T);
    esg_surface_destroy(&S1);
    esg_surface_destroy(&S2);
    return st;
}
