/* esg_intersect.c: closest points, intersection corners and intersection
   curves (METHOD §2), by small dense Newton solves. */
#include "esg_intersect.h"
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

esg_status esg_intersect_trace(const esg_surface_t *s1, const esg_surface_t *s2,
                               const double a[4], const double b[4], int n, double *out,
                               esg_error_t *err)
{
    esg_status st;
    double x[4], r[3], t[3], ra[3], rb[3], tb[3];
    double xb[4];
    memcpy(xb, b, sizeof xb);
    memcpy(x, a, sizeof x);
    if ((st = curve_tangent(s1, s2, xb, rb, tb, err)) != ESG_OK ||
        (st = curve_tangent(s1, s2, x, ra, t, err)) != ESG_OK)
        return st;
    double chord[3] = {rb[0] - ra[0], rb[1] - ra[1], rb[2] - ra[2]};
    const double L0 = sqrt(dot3(chord, chord));
    if (!(L0 > 0))
        return esg_error_set(err, ESG_EINVAL, "the curve's two ends are the same point");
    if (dot3(t, chord) < 0)
        for (int k = 0; k < 3; k++)
            t[k] = -t[k];
    const double ds0 = L0 / (8.0 * (n > 2 ? n - 1 : 1)) < L0 / 64 ? L0 / (8.0 * (n - 1))
                                                              : L0 / 64;
    size_t cap = 256, np = 0;
    double *pts = malloc(cap * 5 * sizeof *pts);   /* x[4], arc length */
    if (!pts)
        return esg_error_set(err, ESG_ENOMEM, "trace: out of memory");
#define PUSH(xx, ss)                                                      \
    do {                                                                  \
        if (np == cap) {                                                  \
            double *q_ = realloc(pts, 2 * cap * 5 * sizeof *pts);         \
            if (!q_) {                                                    \
                st = esg_error_set(err, ESG_ENOMEM, "trace: out of memory"); \
                goto done;                                                \
            }                                                             \
            pts = q_;                                                     \
            cap *= 2;                                                     \
        }                                                                 \
        memcpy(pts + 5 * np, (xx), 4 * sizeof(double));                   \
        pts[5 * np + 4] = (ss);                                           \
        np++;                                                             \
    } while (0)
    double s = 0, ds = ds0;
    PUSH(x, 0.0);
    const size_t max_steps = 400000;
    int arrived = 0;
    memcpy(r, ra, sizeof r);
    for (size_t step = 0; step < max_steps; step++) {
        double tob[3] = {rb[0] - r[0], rb[1] - r[1], rb[2] - r[2]};
        double db = sqrt(dot3(tob, tob));
        if (db <= 1.5 * ds && dot3(tob, t) > 0) {
            s += db;
            PUSH(b, s);
            arrived = 1;
            break;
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
        if (!ok) {
            st = esg_error_set(err, ESG_ENOCONV,
                               "the intersection curve could not be followed beyond "
                               "(%.6g, %.6g, %.6g)",
                               r[0], r[1], r[2]);
            goto done;
        }
        double dd[3] = {rn[0] - r[0], rn[1] - r[1], rn[2] - r[2]};
        s += sqrt(dot3(dd, dd));
        memcpy(x, xn, sizeof x);
        memcpy(r, rn, sizeof r);
        memcpy(t, tn, sizeof t);
        PUSH(x, s);
        if (ds < ds0)
            ds = fmin(ds0, 1.5 * ds);
        if (s > 1000 * L0)
            break;
    }
    if (!arrived) {
        st = esg_error_set(err, ESG_ENOCONV,
                           "the intersection curve traced from (%.6g, %.6g, %.6g) never "
                           "reaches (%.6g, %.6g, %.6g)",
                           ra[0], ra[1], ra[2], rb[0], rb[1], rb[2]);
        goto done;
    }
    /* equal arc length */
    memcpy(out, a, 4 * sizeof *out);
    memcpy(out + 4 * (n - 1), b, 4 * sizeof *out);
    size_t seg = 0;
    for (int m = 1; m < n - 1; m++) {
        double target = s * m / (n - 1);
        while (seg + 2 < np && pts[5 * (seg + 1) + 4] < target)
            seg++;
        const double *p0 = pts + 5 * seg, *p1 = pts + 5 * (seg + 1);
        double w = (target - p0[4]) / (p1[4] - p0[4]);
        double xm[4], e0[18], e1[18], q0[4], q1[4];
        for (int k = 0; k < 4; k++) {
            xm[k] = (1 - w) * p0[k] + w * p1[k];
            q0[k] = p0[k];
            q1[k] = p1[k];
        }
        if ((st = eval1(s1, q0, e0, err)) != ESG_OK || (st = eval1(s1, q1, e1, err)) != ESG_OK)
            goto done;
        double pm[3], tm[3];
        for (int k = 0; k < 3; k++) {
            pm[k] = (1 - w) * e0[k] + w * e1[k];
            tm[k] = e1[k] - e0[k];
        }
        double lt = sqrt(dot3(tm, tm));
        for (int k = 0; k < 3; k++)
            tm[k] /= lt;
        if ((st = esg_intersect_point(s1, s2, pm, tm, xm, err)) != ESG_OK)
            goto done;
        memcpy(out + 4 * m, xm, 4 * sizeof *out);
    }
    st = ESG_OK;
done:
#undef PUSH
    free(pts);
    return st;
}
