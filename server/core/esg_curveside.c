/* esg_curveside.c: sides on curves and chains (METHOD §9): corners by
   closest points (small Gauss-Newton solves), nodes at equal arc length,
   (u, v) from pcurves or by batched point inversion. */
#include "esg_curveside.h"

#include "esg_intersect.h"
#include "esg_vec3.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const char *const cname[4] = {"(i=1, j=1)", "(i=I, j=1)", "(i=1, j=J)", "(i=I, j=J)"};

const char *esg_curveside_desc(const esg_patch_t *p, int s, char *buf, size_t n)
{
    const esg_chain_t *e = &p->chain[s];
    size_t used = (size_t)snprintf(buf, n, "edge %s (the %s ", esg_edge_side_name(s),
                                   e->ncurve > 1 ? "chain" : "curve");
    for (int k = 0; k < e->ncurve && used < n; k++)
        used += (size_t)snprintf(buf + used, n - used, "%s'%s'", k ? ", " : "",
                                 e->curve[k] ? esg_curve_name(e->curve[k]) : "?");
    if (used < n)
        snprintf(buf + used, n - used, ")");
    return buf;
}

static double tol_at(const double *x) { return ESG_CURVE_TOL * (1 + norm3(x)); }

esg_status esg_curveside_alloc(esg_patch_t *p, int s, esg_error_t *err)
{
    const esg_chain_t *e = &p->chain[s];
    const int n = esg_patch_side_nodes(p, s), K = e->ncurve;
    if (K < 1 || K > ESG_CHAIN_MAX)
        return esg_error_set(err, ESG_EINVAL,
                             "patch '%s': edge %s: a curve side takes 1 to %d curves, got %d",
                             p->name, esg_edge_side_name(s), ESG_CHAIN_MAX, K);
    for (int k = 0; k < K; k++)
        if (!e->curve[k])
            return esg_error_set(err, ESG_EINVAL, "patch '%s': edge %s: curve %d is missing",
                                 p->name, esg_edge_side_name(s), k);
    if (n - 1 < K)
        return esg_error_set(err, ESG_EINVAL,
                             "patch '%s': edge %s has %d nodes, too few for a chain of %d "
                             "curves (at least %d)",
                             p->name, esg_edge_side_name(s), n, K, K + 1);
    if (e->joint[0] != 0) {
        for (int k = 0; k + 1 < K; k++)
            if (e->joint[k] <= (k ? e->joint[k - 1] : 1) || e->joint[k] >= n)
                return esg_error_set(err, ESG_EINVAL,
                                     "patch '%s': edge %s: joint %d at node %d must lie "
                                     "strictly between node %d and node %d",
                                     p->name, esg_edge_side_name(s), k + 1, e->joint[k],
                                     k ? e->joint[k - 1] : 1, n);
    }
    const size_t m = (size_t)n;
    if ((!p->cs[s] && !(p->cs[s] = calloc(m, sizeof(double)))) ||
        (!p->cpiece[s] && !(p->cpiece[s] = calloc(m, sizeof(int)))) ||
        (!p->c9[s] && !(p->c9[s] = calloc(9 * m, sizeof(double)))) ||
        (!p->pc9[s] && !(p->pc9[s] = calloc(9 * m, sizeof(double)))))
        return esg_error_set(err, ESG_ENOMEM, "patch '%s': out of memory", p->name);
    for (int t = 0; t < n; t++)
        p->cpiece[s][t] = t == n - 1 ? K - 1 : 0;
    return ESG_OK;
}

void esg_curveside_free(esg_patch_t *p)
{
    for (int s = 0; s < 4; s++) {
        free(p->cs[s]);
        free(p->cpiece[s]);
        free(p->c9[s]);
        free(p->pc9[s]);
        p->cs[s] = p->c9[s] = p->pc9[s] = NULL;
        p->cpiece[s] = NULL;
    }
}

/* ---- closest points between two point sources ------------------------- */

/* A source of points: a curve (1 parameter), a surface (2), or one of its
   parameter lines (fix = 0: u = value, 1: v = value; 1 parameter). */
typedef struct {
    const esg_curve_t *curve;
    const esg_surface_t *surf;
    int fix;             /* -1: the whole surface                            */
    double value;
    int m;               /* parameters                                       */
    double lo[2], hi[2]; /* their ranges                                     */
} src_t;

static src_t src_curve(const esg_curve_t *c)
{
    src_t S = {c, NULL, -1, 0, 1, {0, 0}, {0, 0}};
    esg_curve_domain(c, S.lo);
    S.hi[0] = S.lo[1];
    return S;
}

static src_t src_surface(const esg_surface_t *s, int fix, double value)
{
    double d[4];
    esg_surface_domain(s, d);
    src_t S = {NULL, s, fix, value, fix < 0 ? 2 : 1, {d[0], d[2]}, {d[1], d[3]}};
    if (fix == 0) {
        S.lo[0] = d[2];
        S.hi[0] = d[3];
    }
    return S;
}

/* P[3k] and the columns J[6k + 3q] = dP/dx_q at the points x[m k ...]. */
static esg_status src_eval(const src_t *S, size_t n, const double *x, double *P, double *J,
                           esg_error_t *err)
{
    double *buf = malloc(n * (S->curve ? 9 : 20) * sizeof *buf);
    if (!buf)
        return esg_error_set(err, ESG_ENOMEM, "corner: out of memory");
    esg_status st;
    if (S->curve) {
        st = esg_curve_eval(S->curve, n, x, buf, err);
        for (size_t k = 0; st == ESG_OK && k < n; k++) {
            memcpy(P + 3 * k, buf + 9 * k, 3 * sizeof *P);
            if (J)
                memcpy(J + 6 * k, buf + 9 * k + ESG_CT, 3 * sizeof *J);
        }
    } else {
        double *uv = buf + 18 * n;
        memset(uv, 0, 2 * n * sizeof *uv);
        for (size_t k = 0; k < n; k++) {
            if (S->fix < 0) {
                uv[2 * k] = x[2 * k];
                uv[2 * k + 1] = x[2 * k + 1];
            } else {
                uv[2 * k + (size_t)S->fix] = S->value;
                uv[2 * k + 1 - (size_t)S->fix] = x[k];
            }
        }
        st = esg_surface_eval(S->surf, n, uv, buf, err);
        for (size_t k = 0; st == ESG_OK && k < n; k++) {
            const double *e = buf + 18 * k;
            memcpy(P + 3 * k, e, 3 * sizeof *P);
            if (!J)
                continue;
            if (S->fix < 0) {
                memcpy(J + 6 * k, e + ESG_RU, 3 * sizeof *J);
                memcpy(J + 6 * k + 3, e + ESG_RV, 3 * sizeof *J);
            } else {
                memcpy(J + 6 * k, e + (S->fix == 0 ? ESG_RV : ESG_RU), 3 * sizeof *J);
            }
        }
    }
    free(buf);
    return st;
}

/* Samples of a source: 129 along a curve or line, 33 x 33 on a surface. */
static size_t src_samples(const src_t *S, double *x)
{
    if (S->m == 1) {
        for (int k = 0; k <= 128; k++)
            x[k] = S->lo[0] + (S->hi[0] - S->lo[0]) * k / 128;
        return 129;
    }
    for (int j = 0; j < 33; j++)
        for (int i = 0; i < 33; i++) {
            x[2 * (i + 33 * j)] = S->lo[0] + (S->hi[0] - S->lo[0]) * i / 32;
            x[2 * (i + 33 * j) + 1] = S->lo[1] + (S->hi[1] - S->lo[1]) * j / 32;
        }
    return 33 * 33;
}

static void src_clamp(const src_t *S, double *x)
{
    for (int q = 0; q < S->m; q++)
        x[q] = fmin(fmax(x[q], S->lo[q]), S->hi[q]);
}

/* The closest points of sources A and B: xa, xb (their parameters) and the
   distance. Starts from the closest pair of samples, or (anchor non-NULL)
   from each source's sample nearest the anchor; then Gauss-Newton on
   |A(xa) - B(xb)|^2 (one evaluation of each source per iteration). */
static esg_status closest(const src_t *A, const src_t *B, const double *anchor, double xa[2],
                          double xb[2], double *dist, esg_error_t *err)
{
    esg_status st = ESG_OK;
    double *sa = malloc(2 * 1089 * sizeof *sa), *sb = malloc(2 * 1089 * sizeof *sb);
    double *pa = malloc(3 * 1089 * sizeof *pa), *pb = malloc(3 * 1089 * sizeof *pb);
    if (!sa || !sb || !pa || !pb) {
        st = esg_error_set(err, ESG_ENOMEM, "corner: out of memory");
        goto done;
    }
    const size_t na = src_samples(A, sa), nb = src_samples(B, sb);
    if ((st = src_eval(A, na, sa, pa, NULL, err)) != ESG_OK ||
        (st = src_eval(B, nb, sb, pb, NULL, err)) != ESG_OK)
        goto done;
    size_t ba = 0, bb = 0;
    double best = INFINITY;
    if (anchor) {
        for (size_t a = 0; a < na; a++) {
            double d[3];
            sub3(pa + 3 * a, anchor, d);
            if (dot3(d, d) < best) {
                best = dot3(d, d);
                ba = a;
            }
        }
        best = INFINITY;
        for (size_t b = 0; b < nb; b++) {
            double d[3];
            sub3(pb + 3 * b, anchor, d);
            if (dot3(d, d) < best) {
                best = dot3(d, d);
                bb = b;
            }
        }
    } else {
        for (size_t a = 0; a < na; a++)
            for (size_t b = 0; b < nb; b++) {
                double d[3];
                sub3(pa + 3 * a, pb + 3 * b, d);
                if (dot3(d, d) < best) {
                    best = dot3(d, d);
                    ba = a;
                    bb = b;
                }
            }
    }
    const int ma = A->m, mb = B->m, m = ma + mb;
    double x[4], P[3], Q[3], JA[6], JB[6];
    memcpy(x, sa + (size_t)ma * ba, (size_t)ma * sizeof *x);
    memcpy(x + ma, sb + (size_t)mb * bb, (size_t)mb * sizeof *x);
    if ((st = src_eval(A, 1, x, P, JA, err)) != ESG_OK ||
        (st = src_eval(B, 1, x + ma, Q, JB, err)) != ESG_OK)
        goto done;
    double F[3];
    sub3(P, Q, F);
    double phi = dot3(F, F);
    for (int it = 0; it < 100 && phi > 0; it++) {
        double Jc[4][3], N[16], g[4], y[4];
        for (int q = 0; q < ma; q++)
            memcpy(Jc[q], JA + 3 * q, sizeof Jc[q]);
        for (int q = 0; q < mb; q++)
            for (int c = 0; c < 3; c++)
                Jc[ma + q][c] = -JB[3 * q + c];
        double tr = 0;
        for (int r = 0; r < m; r++) {
            for (int c = 0; c < m; c++)
                N[r * m + c] = dot3(Jc[r], Jc[c]);
            g[r] = -dot3(Jc[r], F);
            tr += N[r * m + r];
        }
        for (int r = 0; r < m; r++)
            N[r * m + r] += 1e-14 * tr;   /* where the sources run parallel */
        if (esg_dense_solve(m, N, g, y) != 0)
            break;
        double lam = 1, xt[4], Pt[3], Qt[3], JAt[6], JBt[6], Ft[3];
        int ok = 0;
        for (int bt = 0; bt < 40 && !ok; bt++, lam *= 0.5) {
            for (int q = 0; q < m; q++)
                xt[q] = x[q] + lam * y[q];
            src_clamp(A, xt);
            src_clamp(B, xt + ma);
            if ((st = src_eval(A, 1, xt, Pt, JAt, err)) != ESG_OK ||
                (st = src_eval(B, 1, xt + ma, Qt, JBt, err)) != ESG_OK)
                goto done;
            sub3(Pt, Qt, Ft);
            ok = dot3(Ft, Ft) < phi;
        }
        if (!ok)
            break;
        double moved = 0;
        for (int q = 0; q < m; q++)
            moved = fmax(moved, fabs(xt[q] - x[q]) / (1 + fabs(x[q])));
        memcpy(x, xt, sizeof x);
        memcpy(JA, JAt, sizeof JA);
        memcpy(JB, JBt, sizeof JB);
        memcpy(P, Pt, sizeof P);
        memcpy(F, Ft, sizeof F);
        phi = dot3(F, F);
        if (moved < 1e-15)
            break;
    }
    memcpy(xa, x, (size_t)ma * sizeof *x);
    memcpy(xb, x + ma, (size_t)mb * sizeof *x);
    *dist = sqrt(phi);
done:
    free(sa);
    free(sb);
    free(pa);
    free(pb);
    return st;
}

/* ---- corners ----------------------------------------------------------- */

static const char *side_desc(const esg_patch_t *p, int s, char *buf, size_t n)
{
    char d[300];
    snprintf(buf, n, "edge %s", esg_patch_edge_desc(p, s, d, sizeof d));
    return buf;
}

/* The curve of side s that ends at position t (0 or n-1) of the side. */
static const esg_curve_t *end_curve(const esg_patch_t *p, int s, int t)
{
    const esg_chain_t *e = &p->chain[s];
    return e->curve[t == 0 ? 0 : e->ncurve - 1];
}

esg_status esg_curveside_corner(esg_patch_t *p, int c, int a, int b, double uv[2],
                                double oa[2], double ob[2], esg_error_t *err)
{
    const esg_edge_t *ea = &p->edge[a];
    const int ta = c >= 2 ? p->J - 1 : 0, tb = (c & 1) ? p->I - 1 : 0;
    /* x is the curve side, y the other one */
    const int xs = ea->kind == ESG_EDGE_CURVE ? a : b, ys = xs == a ? b : a;
    const int tx = xs == a ? ta : tb, ty = xs == a ? tb : ta;
    const esg_edge_t *ey = &p->edge[ys];
    double *oy = ys == a ? oa : ob;
    char dx[300], dy[300];
    esg_status st;
    double anchor[3], *anc = NULL, e18[18];
    const double *g = p->corner_guess[c];
    if (!isnan(g[0]) && !isnan(g[1])) {
        double gg[2] = {g[0], g[1]};
        if ((st = esg_surface_eval(p->surf, 1, gg, e18, err)) != ESG_OK)
            return st;
        memcpy(anchor, e18, sizeof anchor);
        anc = anchor;
    }
    const src_t X = src_curve(end_curve(p, xs, tx));
    src_t Y;
    if (ey->kind == ESG_EDGE_CURVE)
        Y = src_curve(end_curve(p, ys, ty));
    else if (ey->kind == ESG_EDGE_INTERSECT)
        Y = src_surface(ey->other, -1, 0);
    else
        Y = src_surface(p->surf, ey->kind == ESG_EDGE_ULINE ? 0 : 1, ey->value);
    double xx[2], xy[2], d;
    if ((st = closest(&X, &Y, anc, xx, xy, &d, err)) != ESG_OK)
        return st;
    double P[3];
    if ((st = src_eval(&X, 1, xx, P, NULL, err)) != ESG_OK)
        return st;
    if (!(d <= tol_at(P)))
        return esg_error_set(err, ESG_EINVAL,
                             "patch '%s': corner %s: %s does not meet %s: their closest "
                             "points are %.3g apart",
                             p->name, cname[c], side_desc(p, xs, dx, sizeof dx),
                             side_desc(p, ys, dy, sizeof dy), d);
    p->cs[xs][tx] = xx[0];
    if (ey->kind == ESG_EDGE_CURVE) {
        p->cs[ys][ty] = xy[0];
    } else if (ey->kind == ESG_EDGE_INTERSECT) {
        oy[0] = xy[0];
        oy[1] = xy[1];
    } else {
        /* the corner lies on the line: its (u, v) */
        uv[ey->kind == ESG_EDGE_ULINE ? 0 : 1] = ey->value;
        uv[ey->kind == ESG_EDGE_ULINE ? 1 : 0] = xy[0];
        return ESG_OK;
    }
    uv[0] = anc ? g[0] : NAN;
    uv[1] = anc ? g[1] : NAN;
    if ((st = esg_surface_invert(p->surf, 1, P, uv, &d, err)) != ESG_OK)
        return st;
    if (!(d <= tol_at(P)))
        return esg_error_set(err, ESG_EINVAL,
                             "patch '%s': corner %s, where %s meets %s, is %.3g from the "
                             "surface '%s'",
                             p->name, cname[c], side_desc(p, xs, dx, sizeof dx),
                             side_desc(p, ys, dy, sizeof dy), d, esg_surface_name(p->surf));
    return ESG_OK;
}

/* ---- node placement ---------------------------------------------------- */

#define ARC_INTERVALS 256

/* Cumulative arc length of curve c from t0 to t1 at ARC_INTERVALS + 1
   equally spaced parameters (trapezoid rule on |c'|): tt[], cum[]. */
static esg_status arc_table(const esg_curve_t *c, double t0, double t1, double *tt, double *cum,
                            esg_error_t *err)
{
    double *buf = malloc(9 * (ARC_INTERVALS + 1) * sizeof *buf);
    if (!buf)
        return esg_error_set(err, ESG_ENOMEM, "curve: out of memory");
    for (int k = 0; k <= ARC_INTERVALS; k++)
        tt[k] = t0 + (t1 - t0) * k / ARC_INTERVALS;
    esg_status st = esg_curve_eval(c, ARC_INTERVALS + 1, tt, buf, err);
    cum[0] = 0;
    for (int k = 1; st == ESG_OK && k <= ARC_INTERVALS; k++)
        cum[k] = cum[k - 1] + 0.5 * fabs(tt[k] - tt[k - 1]) *
                                  (norm3(buf + 9 * (k - 1) + ESG_CT) + norm3(buf + 9 * k + ESG_CT));
    free(buf);
    return st;
}

/* The parameter at arc length L along the table. */
static double arc_param(const double *tt, const double *cum, double L)
{
    int k = 1;
    while (k < ARC_INTERVALS && cum[k] < L)
        k++;
    const double w = cum[k] > cum[k - 1] ? (L - cum[k - 1]) / (cum[k] - cum[k - 1]) : 0;
    return tt[k - 1] + fmin(fmax(w, 0), 1) * (tt[k] - tt[k - 1]);
}

/* Evaluate the curves (and pcurves) of side s at p->cs[s]: one batch per
   piece. */
static esg_status eval_side(esg_patch_t *p, int s, esg_error_t *err)
{
    const esg_chain_t *e = &p->chain[s];
    const int n = esg_patch_side_nodes(p, s);
    double *t = malloc((size_t)n * sizeof *t), *o = malloc(9 * (size_t)n * sizeof *o);
    int *idx = malloc((size_t)n * sizeof *idx);
    esg_status st = (t && o && idx) ? ESG_OK : esg_error_set(err, ESG_ENOMEM, "out of memory");
    for (int k = 0; st == ESG_OK && k < e->ncurve; k++) {
        size_t m = 0;
        for (int i = 0; i < n; i++)
            if (p->cpiece[s][i] == k || p->cpiece[s][i] == -1 - k) {
                idx[m] = i;
                t[m++] = p->cs[s][i];
            }
        if (m == 0)
            continue;
        for (int pass = 0; pass < 2 && st == ESG_OK; pass++) {
            const esg_curve_t *c = pass ? e->pcurve[k] : e->curve[k];
            if (!c)
                continue;
            double *dst = pass ? p->pc9[s] : p->c9[s];
            if ((st = esg_curve_eval(c, m, t, o, err)) == ESG_OK)
                for (size_t q = 0; q < m; q++)
                    memcpy(dst + 9 * (size_t)idx[q], o + 9 * q, 9 * sizeof *o);
        }
    }
    free(t);
    free(o);
    free(idx);
    return st;
}

esg_status esg_curveside_evaluate(esg_patch_t *p, esg_error_t *err)
{
    for (int s = 0; s < 4; s++) {
        if (p->edge[s].kind != ESG_EDGE_CURVE || !p->cs[s])
            continue;
        esg_status st = eval_side(p, s, err);
        if (st != ESG_OK) {
            esg_error_prefix(err, "patch '%s': edge %s: ", p->name, esg_edge_side_name(s));
            return st;
        }
    }
    return ESG_OK;
}

esg_status esg_curveside_place(esg_patch_t *p, int s, esg_error_t *err)
{
    const esg_chain_t *e = &p->chain[s];
    const int n = esg_patch_side_nodes(p, s), K = e->ncurve;
    char desc[300];
    esg_curveside_desc(p, s, desc, sizeof desc);
    double (*rg)[2] = p->crange[s];
    rg[0][0] = p->cs[s][0];
    rg[K - 1][1] = p->cs[s][n - 1];
    esg_status st = ESG_OK;
    /* joints: the nearest ends of neighbouring pieces */
    for (int k = 0; k + 1 < K; k++) {
        double da[2], db[2], ends[4], pts[12];
        esg_curve_domain(e->curve[k], da);
        esg_curve_domain(e->curve[k + 1], db);
        ends[0] = da[0];
        ends[1] = da[1];
        ends[2] = db[0];
        ends[3] = db[1];
        double o[18];
        if ((st = esg_curve_eval(e->curve[k], 2, ends, o, err)) != ESG_OK)
            return st;
        memcpy(pts, o, 3 * sizeof *pts);
        memcpy(pts + 3, o + 9, 3 * sizeof *pts);
        if ((st = esg_curve_eval(e->curve[k + 1], 2, ends + 2, o, err)) != ESG_OK)
            return st;
        memcpy(pts + 6, o, 3 * sizeof *pts);
        memcpy(pts + 9, o + 9, 3 * sizeof *pts);
        double best = INFINITY;
        int bi = 0, bj = 0;
        for (int i = 0; i < 2; i++)
            for (int j = 0; j < 2; j++) {
                if (fabs(ends[i] - rg[k][0]) < 1e-14 * (1 + fabs(ends[i])))
                    continue;   /* the piece cannot leave where it starts */
                if (k + 2 == K && fabs(ends[2 + j] - rg[K - 1][1]) < 1e-14 * (1 + fabs(ends[2 + j])))
                    continue;
                double d[3];
                sub3(pts + 3 * i, pts + 6 + 3 * j, d);
                if (norm3(d) < best) {
                    best = norm3(d);
                    bi = i;
                    bj = j;
                }
            }
        if (!(best <= tol_at(pts + 3 * bi)))
            return esg_error_set(err, ESG_EINVAL,
                                 "patch '%s': %s: the pieces '%s' and '%s' do not join: their "
                                 "nearest ends are %.3g apart",
                                 p->name, desc, esg_curve_name(e->curve[k]),
                                 esg_curve_name(e->curve[k + 1]), best);
        rg[k][1] = ends[bi];
        rg[k + 1][0] = ends[2 + bj];
    }
    /* arc lengths and joint nodes */
    double *tt = malloc((size_t)K * (ARC_INTERVALS + 1) * sizeof *tt);
    double *cum = malloc((size_t)K * (ARC_INTERVALS + 1) * sizeof *cum);
    double *pt = malloc(3 * (size_t)n * sizeof *pt), *dist = malloc((size_t)n * sizeof *dist);
    double *uv = malloc(2 * (size_t)n * sizeof *uv), *ev = malloc(18 * (size_t)n * sizeof *ev);
    if (!tt || !cum || !pt || !dist || !uv || !ev) {
        st = esg_error_set(err, ESG_ENOMEM, "patch '%s': out of memory", p->name);
        goto done;
    }
    double Ltot = 0, Lk[ESG_CHAIN_MAX];
    for (int k = 0; k < K; k++) {
        double *T = tt + (size_t)k * (ARC_INTERVALS + 1), *C = cum + (size_t)k * (ARC_INTERVALS + 1);
        if ((st = arc_table(e->curve[k], rg[k][0], rg[k][1], T, C, err)) != ESG_OK)
            goto done;
        Lk[k] = C[ARC_INTERVALS];
        Ltot += Lk[k];
        if (!(Lk[k] > 0)) {
            st = esg_error_set(err, ESG_EINVAL,
                               "patch '%s': %s: the side has no length on '%s' (it enters and "
                               "leaves it at t = %.17g)",
                               p->name, desc, esg_curve_name(e->curve[k]), rg[k][0]);
            goto done;
        }
    }
    int jt[ESG_CHAIN_MAX + 1];
    jt[0] = 0;
    jt[K] = n - 1;
    double acc = 0;
    for (int k = 0; k + 1 < K; k++) {
        acc += Lk[k];
        int j = e->joint[0] ? e->joint[k] - 1 : (int)lround((n - 1) * acc / Ltot);
        if (j < jt[k] + 1)
            j = jt[k] + 1;
        if (j > n - 1 - (K - 1 - k))
            j = n - 1 - (K - 1 - k);
        jt[k + 1] = j;
    }
    for (int k = 0; k < K; k++) {
        const double *T = tt + (size_t)k * (ARC_INTERVALS + 1), *C = cum + (size_t)k * (ARC_INTERVALS + 1);
        for (int i = jt[k] + 1; i < jt[k + 1]; i++) {
            p->cs[s][i] = arc_param(T, C, Lk[k] * (i - jt[k]) / (jt[k + 1] - jt[k]));
            p->cpiece[s][i] = k;
        }
        if (k + 1 < K) {
            p->cs[s][jt[k + 1]] = rg[k][1];
            p->cpiece[s][jt[k + 1]] = -1 - k;
        }
    }
    p->cpiece[s][0] = 0;
    p->cpiece[s][n - 1] = K - 1;
    if ((st = eval_side(p, s, err)) != ESG_OK)
        goto done;
    /* (u, v) of the inner nodes: the pcurve, or point inversion */
    const size_t m = (size_t)n - 2;
    for (size_t i = 0; i < m; i++) {
        const int t = (int)i + 1, k = p->cpiece[s][t] >= 0 ? p->cpiece[s][t] : -1 - p->cpiece[s][t];
        memcpy(pt + 3 * i, p->c9[s] + 9 * (size_t)t, 3 * sizeof *pt);
        if (e->pcurve[k]) {
            uv[2 * i] = p->pc9[s][9 * (size_t)t];
            uv[2 * i + 1] = p->pc9[s][9 * (size_t)t + 1];
        } else {
            uv[2 * i] = uv[2 * i + 1] = NAN;
        }
    }
    int any_pc = 0, any_inv = 0;
    for (int k = 0; k < K; k++) {
        any_pc |= e->pcurve[k] != NULL;
        any_inv |= e->pcurve[k] == NULL;
    }
    if (any_pc) {
        /* the pcurve's (u, v) must map onto the curve */
        size_t q = 0;
        double *pu = malloc(2 * m * sizeof *pu);
        size_t *at = malloc(m * sizeof *at);
        if (!pu || !at) {
            free(pu);
            free(at);
            st = esg_error_set(err, ESG_ENOMEM, "patch '%s': out of memory", p->name);
            goto done;
        }
        for (size_t i = 0; i < m; i++)
            if (!isnan(uv[2 * i])) {
                pu[2 * q] = uv[2 * i];
                pu[2 * q + 1] = uv[2 * i + 1];
                at[q++] = i;
            }
        st = esg_surface_eval(p->surf, q, pu, ev, err);
        for (size_t a = 0; st == ESG_OK && a < q; a++) {
            const size_t i = at[a];
            const int t = (int)i + 1;
            const int k = p->cpiece[s][t] >= 0 ? p->cpiece[s][t] : -1 - p->cpiece[s][t];
            double d[3];
            sub3(ev + 18 * a, pt + 3 * i, d);
            if (!(norm3(d) <= tol_at(pt + 3 * i)))
                st = esg_error_set(err, ESG_EINVAL,
                                   "patch '%s': %s: the pcurve '%s' is inconsistent with the "
                                   "curve '%s': r(u(t), v(t)) is %.3g from c(t) at t = %.17g "
                                   "(node %d of the side)",
                                   p->name, desc, esg_curve_name(e->pcurve[k]),
                                   esg_curve_name(e->curve[k]), norm3(d), p->cs[s][t], t + 1);
        }
        free(pu);
        free(at);
        if (st != ESG_OK) {
            if (st == ESG_EDOMAIN)
                esg_error_prefix(err, "patch '%s': %s: pcurve: ", p->name, desc);
            goto done;
        }
    }
    if (any_inv) {
        if ((st = esg_surface_invert(p->surf, m, pt, uv, dist, err)) != ESG_OK)
            goto done;
        for (size_t i = 0; i < m; i++) {
            const int t = (int)i + 1;
            const int k = p->cpiece[s][t] >= 0 ? p->cpiece[s][t] : -1 - p->cpiece[s][t];
            if (!e->pcurve[k] && !(dist[i] <= tol_at(pt + 3 * i))) {
                st = esg_error_set(err, ESG_EINVAL,
                                   "patch '%s': %s: the curve '%s' does not lie on the surface "
                                   "'%s': c(t) at t = %.17g (node %d of the side) is %.3g from it",
                                   p->name, desc, esg_curve_name(e->curve[k]),
                                   esg_surface_name(p->surf), p->cs[s][t], t + 1, dist[i]);
                goto done;
            }
        }
    }
    for (size_t i = 0; i < m; i++) {
        const size_t kk = esg_patch_side_node(p, s, (int)i + 1, 0);
        p->uv[2 * kk] = uv[2 * i];
        p->uv[2 * kk + 1] = uv[2 * i + 1];
    }
done:
    free(tt);
    free(cum);
    free(pt);
    free(dist);
    free(uv);
    free(ev);
    return st;
}

esg_status esg_curveside_copy(esg_patch_t *dst, const esg_patch_t *src, esg_error_t *err)
{
    memcpy(dst->chain, src->chain, sizeof dst->chain);
    memcpy(dst->crange, src->crange, sizeof dst->crange);
    for (int s = 0; s < 4; s++) {
        if (!src->cs[s])
            continue;
        esg_status st = esg_curveside_alloc(dst, s, err);
        if (st != ESG_OK)
            return st;
        const size_t m = (size_t)esg_patch_side_nodes(src, s);
        memcpy(dst->cs[s], src->cs[s], m * sizeof *dst->cs[s]);
        memcpy(dst->cpiece[s], src->cpiece[s], m * sizeof *dst->cpiece[s]);
        memcpy(dst->c9[s], src->c9[s], 9 * m * sizeof *dst->c9[s]);
        memcpy(dst->pc9[s], src->pc9[s], 9 * m * sizeof *dst->pc9[s]);
    }
    return ESG_OK;
}

/* ---- grid sequencing --------------------------------------------------- */

int esg_curveside_can_coarsen(const esg_patch_t *p)
{
    for (int s = 0; s < 4; s++) {
        if (p->edge[s].kind != ESG_EDGE_CURVE || !p->cpiece[s])
            continue;
        const int n = esg_patch_side_nodes(p, s);
        for (int t = 1; t < n - 1; t++)
            if (p->cpiece[s][t] < 0 && (t & 1))
                return 0;
    }
    return 1;
}

esg_status esg_curveside_coarsen(esg_patch_t *c, const esg_patch_t *p, esg_error_t *err)
{
    for (int s = 0; s < 4; s++) {
        if (p->edge[s].kind != ESG_EDGE_CURVE || !p->cs[s])
            continue;
        c->chain[s] = p->chain[s];
        /* joints of the coarse side: placed already, not by index */
        c->chain[s].joint[0] = 0;
        esg_status st = esg_curveside_alloc(c, s, err);
        if (st != ESG_OK)
            return st;
        const int nc = esg_patch_side_nodes(c, s);
        for (int t = 0; t < nc; t++) {
            c->cs[s][t] = p->cs[s][2 * t];
            c->cpiece[s][t] = p->cpiece[s][2 * t];
        }
        memcpy(c->crange[s], p->crange[s], sizeof c->crange[s]);
    }
    return ESG_OK;
}

void esg_curveside_prolong(esg_patch_t *p, const esg_patch_t *c)
{
    for (int s = 0; s < 4; s++) {
        if (p->edge[s].kind != ESG_EDGE_CURVE || !p->cs[s] || !c->cs[s])
            continue;
        const int n = esg_patch_side_nodes(p, s);
        for (int t = 0; t < n; t += 2)
            p->cs[s][t] = c->cs[s][t / 2];
        for (int t = 1; t < n; t += 2) {
            /* the midpoint in the node's own piece (a joint before it is
               that piece's entry) */
            const int k = p->cpiece[s][t];
            double a = p->cs[s][t - 1], b = p->cs[s][t + 1];
            if (k > 0 && p->cpiece[s][t - 1] == -k)
                a = p->crange[s][k][0];
            p->cs[s][t] = 0.5 * (a + b);
        }

    }
}
