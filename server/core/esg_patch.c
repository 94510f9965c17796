/* esg_patch.c: patches, their control boxes, TFI initial grids (METHOD §2)
   and node evaluation with the regularity check. */
#include "esg_patch.h"

#include "esg_curveside.h"
#include "esg_intersect.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

const char *esg_edge_side_name(int s)
{
    static const char *const names[4] = {"imin", "imax", "jmin", "jmax"};
    return (s >= 0 && s < 4) ? names[s] : "?";
}

esg_patch_t *esg_patch_new(const char *name, const esg_surface_t *surf, int I, int J,
                           esg_error_t *err)
{
    if (!name || !surf) {
        esg_error_set(err, ESG_EINVAL, "patch: missing name or surface");
        return NULL;
    }
    if (strlen(name) >= sizeof ((esg_patch_t *)0)->name) {
        esg_error_set(err, ESG_EINVAL, "patch '%.32s...': name longer than 63 bytes", name);
        return NULL;
    }
    if (I < 3 || J < 3) {
        esg_error_set(err, ESG_EINVAL, "patch '%s': dims must be >= 3, got %d x %d", name, I, J);
        return NULL;
    }
    if ((uint64_t)I * (uint64_t)J > (uint64_t)SIZE_MAX / (18 * sizeof(double))) {
        esg_error_set(err, ESG_ELIMIT, "patch '%s': %d x %d nodes is too many", name, I, J);
        return NULL;
    }
    size_t n = (size_t)I * (size_t)J;
    esg_patch_t *p = calloc(1, sizeof *p);
    if (!p)
        goto oom;
    memcpy(p->name, name, strlen(name) + 1);
    p->surf = surf;
    p->I = I;
    p->J = J;
    p->edge[ESG_IMIN].kind = p->edge[ESG_IMAX].kind = ESG_EDGE_ULINE;
    p->edge[ESG_JMIN].kind = p->edge[ESG_JMAX].kind = ESG_EDGE_VLINE;
    p->fman = malloc(n * sizeof *p->fman);
    p->gman = malloc(n * sizeof *p->gman);
    p->f = malloc(n * sizeof *p->f);
    p->g = malloc(n * sizeof *p->g);
    p->uv = calloc(2 * n, sizeof *p->uv);
    p->xyz = calloc(3 * n, sizeof *p->xyz);
    p->d18 = calloc(18 * n, sizeof *p->d18);
    if (!p->fman || !p->gman || !p->f || !p->g || !p->uv || !p->xyz || !p->d18)
        goto oom;
    for (size_t k = 0; k < n; k++)
        p->fman[k] = p->gman[k] = p->f[k] = p->g[k] = 1.0;
    for (int c = 0; c < 4; c++)
        p->corner_guess[c][0] = p->corner_guess[c][1] = NAN;
    return p;
oom:
    esg_patch_destroy(&p);
    esg_error_set(err, ESG_ENOMEM, "patch '%s': out of memory for %d x %d nodes", name, I, J);
    return NULL;
}

void esg_patch_destroy(esg_patch_t **self_p)
{
    if (!self_p || !*self_p)
        return;
    esg_patch_t *p = *self_p;
    free(p->fman);
    free(p->gman);
    free(p->f);
    free(p->g);
    free(p->uv);
    free(p->xyz);
    free(p->d18);
    for (int s = 0; s < 4; s++) {
        free(p->uv2[s]);
        free(p->d2[s]);
    }
    esg_curveside_free(p);
    free(p);
    *self_p = NULL;
}

esg_status esg_patch_set_control_box(esg_patch_t *p, int i0, int i1, int j0, int j1, double f,
                                     double g, esg_error_t *err)
{
    if (i0 < 0 || i1 >= p->I || i0 > i1 || j0 < 0 || j1 >= p->J || j0 > j1)
        return esg_error_set(err, ESG_EINVAL,
                             "patch '%s': control box i=[%d,%d] j=[%d,%d] (1-based) is "
                             "outside 1..%d x 1..%d",
                             p->name, i0 + 1, i1 + 1, j0 + 1, j1 + 1, p->I, p->J);
    if (!isfinite(f) || !isfinite(g) || f <= 0 || g <= 0)
        return esg_error_set(err, ESG_EINVAL,
                             "patch '%s': control box values must be finite and > 0, "
                             "got f=%g g=%g",
                             p->name, f, g);
    for (int j = j0; j <= j1; j++)
        for (int i = i0; i <= i1; i++) {
            size_t k = (size_t)i + (size_t)p->I * (size_t)j;
            p->fman[k] = p->f[k] = f;
            p->gman[k] = p->g[k] = g;
        }
    return ESG_OK;
}

int esg_patch_node_collapsed(const esg_patch_t *p, size_t k)
{
    const size_t I = (size_t)p->I, i = k % I, j = k / I;
    return (p->edge[ESG_IMIN].collapsed && i == 0) ||
           (p->edge[ESG_IMAX].collapsed && i == I - 1) ||
           (p->edge[ESG_JMIN].collapsed && j == 0) ||
           (p->edge[ESG_JMAX].collapsed && j == (size_t)p->J - 1);
}

/* A collapsed side's nodes, placed between its corners, must be one point
   (to 1e-9 of the patch's extent): a pole of the parameterization, or two
   corners that coincide. */
static esg_status check_collapsed(const esg_patch_t *p, esg_error_t *err)
{
    double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    const size_t n = (size_t)p->I * (size_t)p->J;
    for (size_t k = 0; k < n; k++)
        for (int x = 0; x < 3; x++) {
            lo[x] = fmin(lo[x], p->xyz[3 * k + x]);
            hi[x] = fmax(hi[x], p->xyz[3 * k + x]);
        }
    const double ext = fmax(hi[0] - lo[0], fmax(hi[1] - lo[1], hi[2] - lo[2]));
    for (int s = 0; s < 4; s++) {
        if (!p->edge[s].collapsed)
            continue;
        const double *x0 = p->xyz + 3 * esg_patch_side_node(p, s, 0, 0);
        const int m = esg_patch_side_nodes(p, s);
        for (int t = 1; t < m; t++) {
            const double *x = p->xyz + 3 * esg_patch_side_node(p, s, t, 0);
            const double d = sqrt((x[0] - x0[0]) * (x[0] - x0[0]) + (x[1] - x0[1]) * (x[1] - x0[1]) +
                                  (x[2] - x0[2]) * (x[2] - x0[2]));
            if (!(d <= 1e-9 * ext))
                return esg_error_set(err, ESG_EINVAL,
                                     "patch '%s': edge %s is collapsed but its nodes are not one "
                                     "point: node %d is %.3g from node 1",
                                     p->name, esg_edge_side_name(s), t + 1, d);
        }
    }
    return ESG_OK;
}

int esg_patch_side_nodes(const esg_patch_t *p, int s)
{
    return s == ESG_IMIN || s == ESG_IMAX ? p->J : p->I;
}

size_t esg_patch_side_node(const esg_patch_t *p, int s, int t, int depth)
{
    const size_t I = (size_t)p->I, J = (size_t)p->J;
    switch (s) {
    case ESG_IMIN: return (size_t)depth + I * (size_t)t;
    case ESG_IMAX: return I - 1 - (size_t)depth + I * (size_t)t;
    case ESG_JMIN: return (size_t)t + I * (size_t)depth;
    default: return (size_t)t + I * (J - 1 - (size_t)depth);
    }
}

const char *esg_patch_edge_desc(const esg_patch_t *p, int s, char *buf, size_t n)
{
    const esg_edge_t *e = &p->edge[s];
    if (e->kind == ESG_EDGE_CURVE) {
        char d[300];
        esg_curveside_desc(p, s, d, sizeof d);
        snprintf(buf, n, "%s", d + 5);   /* without "edge " */
    }
    else if (e->kind == ESG_EDGE_INTERSECT)
        snprintf(buf, n, "%s (the intersection with '%s')", esg_edge_side_name(s),
                 e->other ? esg_surface_name(e->other) : "?");
    else
        snprintf(buf, n, "%s (%s = %.10g)", esg_edge_side_name(s),
                 e->kind == ESG_EDGE_ULINE ? "u" : "v", e->value);
    return buf;
}

/* A guess for the parameter-line-meets-intersection corner when none was
   given: the point of the line nearest to the other surface (65 samples of
   the line, inverted onto it in one batch). */
static esg_status guess_on_line(const esg_patch_t *p, const esg_edge_t *line,
                                const esg_surface_t *other, double x[4], esg_error_t *err)
{
    enum { NS = 65 };
    double dom[4], uv[2 * NS], e[18 * NS], pts[3 * NS], uv2[2 * NS], d[NS];
    esg_surface_domain(p->surf, dom);
    const int fixu = line->kind == ESG_EDGE_ULINE;
    const double lo = fixu ? dom[2] : dom[0], hi = fixu ? dom[3] : dom[1];
    for (int k = 0; k < NS; k++) {
        uv[2 * k + (fixu ? 0 : 1)] = line->value;
        uv[2 * k + (fixu ? 1 : 0)] = lo + (hi - lo) * k / (NS - 1);
        uv2[2 * k] = uv2[2 * k + 1] = NAN;
    }
    esg_status st = esg_surface_eval(p->surf, NS, uv, e, err);
    for (int k = 0; st == ESG_OK && k < NS; k++)
        memcpy(pts + 3 * k, e + 18 * k, 3 * sizeof *pts);
    if (st == ESG_OK)
        st = esg_surface_invert(other, NS, pts, uv2, d, err);
    if (st != ESG_OK)
        return st;
    int best = 0;
    for (int k = 1; k < NS; k++)
        if (d[k] < d[best])
            best = k;
    x[0] = uv[2 * best];
    x[1] = uv[2 * best + 1];
    x[2] = uv2[2 * best];
    x[3] = uv2[2 * best + 1];
    return ESG_OK;
}

/* A guess for the corner of two intersections when none was given: the
   point of a 17 x 17 sample of the patch's surface nearest to both other
   surfaces (inverted onto each in one batch). */
static esg_status guess_two_cuts(const esg_patch_t *p, const esg_surface_t *o1,
                                 const esg_surface_t *o2, double x[2], esg_error_t *err)
{
    enum { NS = 17, M = NS * NS };
    double dom[4];
    esg_surface_domain(p->surf, dom);
    double *uv = malloc(2 * M * sizeof *uv), *e = malloc(18 * M * sizeof *e);
    double *pts = malloc(3 * M * sizeof *pts), *w = malloc(4 * M * sizeof *w);
    double *d = malloc(2 * M * sizeof *d);
    esg_status st = ESG_OK;
    if (!uv || !e || !pts || !w || !d) {
        st = esg_error_set(err, ESG_ENOMEM, "patch '%s': out of memory", p->name);
        goto done;
    }
    for (int j = 0; j < NS; j++)
        for (int i = 0; i < NS; i++) {
            uv[2 * (i + NS * j)] = dom[0] + (dom[1] - dom[0]) * i / (NS - 1);
            uv[2 * (i + NS * j) + 1] = dom[2] + (dom[3] - dom[2]) * j / (NS - 1);
        }
    for (int k = 0; k < 4 * M; k++)
        w[k] = NAN;
    if ((st = esg_surface_eval(p->surf, M, uv, e, err)) != ESG_OK)
        goto done;
    for (int k = 0; k < M; k++)
        memcpy(pts + 3 * k, e + 18 * k, 3 * sizeof *pts);
    if ((st = esg_surface_invert(o1, M, pts, w, d, err)) != ESG_OK ||
        (st = esg_surface_invert(o2, M, pts, w + 2 * M, d + M, err)) != ESG_OK)
        goto done;
    int best = 0;
    for (int k = 1; k < M; k++)
        if (d[k] + d[M + k] < d[best] + d[M + best])
            best = k;
    x[0] = uv[2 * best];
    x[1] = uv[2 * best + 1];
done:
    free(uv);
    free(e);
    free(pts);
    free(w);
    free(d);
    return st;
}

/* Corner c (0..3) where side a (imin/imax) meets side b (jmin/jmax): its
   (u,v), and the other surfaces' parameters for intersection sides. */
static esg_status find_corner(esg_patch_t *p, int c, int a, int b, double uv[2],
                              double other_a[2], double other_b[2], esg_error_t *err)
{
    const esg_edge_t *ea = &p->edge[a], *eb = &p->edge[b];
    if (ea->kind == ESG_EDGE_CURVE || eb->kind == ESG_EDGE_CURVE)
        return esg_curveside_corner(p, c, a, b, uv, other_a, other_b, err);
    const int ia = ea->kind == ESG_EDGE_INTERSECT, ib = eb->kind == ESG_EDGE_INTERSECT;
    char da[300], db[300];
    static const char *const cname[4] = {"(i=1, j=1)", "(i=I, j=1)", "(i=1, j=J)",
                                         "(i=I, j=J)"};
    if (!ia && !ib) {
        if (ea->kind == eb->kind)
            return esg_error_set(err, ESG_EINVAL,
                                 "patch '%s': edges %s and %s are both %s-lines, so they "
                                 "do not meet in a corner",
                                 p->name, esg_edge_side_name(a), esg_edge_side_name(b),
                                 ea->kind == ESG_EDGE_ULINE ? "u" : "v");
        uv[0] = ea->kind == ESG_EDGE_ULINE ? ea->value : eb->value;
        uv[1] = ea->kind == ESG_EDGE_VLINE ? ea->value : eb->value;
        return ESG_OK;
    }
    double x[6];
    const double *g = p->corner_guess[c];
    const int have_guess = !isnan(g[0]) && !isnan(g[1]);
    esg_status st = ESG_OK;
    if (ia != ib) {
        const esg_edge_t *line = ia ? eb : ea, *cut = ia ? ea : eb;
        const int fix = line->kind == ESG_EDGE_ULINE ? 0 : 1;
        if (have_guess) {
            double e[18], d;
            x[0] = g[0];
            x[1] = g[1];
            x[fix] = line->value;
            x[2] = x[3] = NAN;
            if ((st = esg_surface_eval(p->surf, 1, x, e, err)) == ESG_OK)
                st = esg_surface_project(cut->other, e, x + 2, &d, err);
        } else {
            st = guess_on_line(p, line, cut->other, x, err);
        }
        if (st == ESG_OK)
            st = esg_intersect_corner(p->surf, cut->other, NULL, fix, x, err);
        if (st == ESG_OK) {
            double *o = ia ? other_a : other_b;
            o[0] = x[2];
            o[1] = x[3];
        }
    } else {
        if (have_guess) {
            x[0] = g[0];
            x[1] = g[1];
        } else {
            x[0] = x[1] = NAN;
        }
        double e[18], d;
        if (isnan(x[0]))   /* sample the surface for the point nearest both */
            st = guess_two_cuts(p, ea->other, eb->other, x, err);
        x[2] = x[3] = x[4] = x[5] = NAN;
        if (st == ESG_OK && (st = esg_surface_eval(p->surf, 1, x, e, err)) == ESG_OK &&
            (st = esg_surface_project(ea->other, e, x + 2, &d, err)) == ESG_OK)
            st = esg_surface_project(eb->other, e, x + 4, &d, err);
        if (st == ESG_OK)
            st = esg_intersect_corner(p->surf, ea->other, eb->other, -1, x, err);
        if (st == ESG_OK) {
            other_a[0] = x[2];
            other_a[1] = x[3];
            other_b[0] = x[4];
            other_b[1] = x[5];
        }
    }
    if (st != ESG_OK) {
        char why[512];
        snprintf(why, sizeof why, "%s", err ? err->msg : "");
        return esg_error_set(err, st == ESG_ENOMEM ? ESG_ENOMEM : ESG_ENOCONV,
                             "patch '%s': corner %s, where %s meets %s, could not be found%s: "
                             "%s",
                             p->name, cname[c], esg_patch_edge_desc(p, a, da, sizeof da),
                             esg_patch_edge_desc(p, b, db, sizeof db),
                             have_guess ? " from the given guess" : " (no guess given)", why);
    }
    uv[0] = x[0];
    uv[1] = x[1];
    return ESG_OK;
}

esg_status esg_patch_fill_interior(esg_patch_t *p, esg_error_t *err)
{
    const int I = p->I, J = p->J;
    double *uv = p->uv;
#define UV(i, j, q) uv[2 * ((size_t)(i) + (size_t)I * (size_t)(j)) + (q)]
    for (int j = 1; j < J - 1; j++) {
        double s = (double)j / (J - 1);
        for (int i = 1; i < I - 1; i++) {
            double r = (double)i / (I - 1);
            for (int q = 0; q < 2; q++)
                UV(i, j, q) = (1 - r) * UV(0, j, q) + r * UV(I - 1, j, q) +
                              (1 - s) * UV(i, 0, q) + s * UV(i, J - 1, q) -
                              (1 - r) * (1 - s) * UV(0, 0, q) - r * (1 - s) * UV(I - 1, 0, q) -
                              (1 - r) * s * UV(0, J - 1, q) - r * s * UV(I - 1, J - 1, q);
        }
    }
#undef UV
    return esg_patch_evaluate(p, err);
}

esg_status esg_patch_init_tfi(esg_patch_t *p, esg_error_t *err)
{
    double dom[4];
    esg_surface_domain(p->surf, dom);
    for (int s = 0; s < 4; s++) {
        const esg_edge_t *e = &p->edge[s];
        if (e->kind == ESG_EDGE_INTERSECT) {
            if (!e->other)
                return esg_error_set(err, ESG_EINVAL,
                                     "patch '%s': edge %s: an intersection needs the other "
                                     "surface",
                                     p->name, esg_edge_side_name(s));
            if (e->collapsed)
                return esg_error_set(err, ESG_EINVAL,
                                     "patch '%s': edge %s: only a parameter line can be "
                                     "collapsed",
                                     p->name, esg_edge_side_name(s));
            const int n = esg_patch_side_nodes(p, s);
            if (!p->uv2[s] && !(p->uv2[s] = calloc(2 * (size_t)n, sizeof(double))))
                return esg_error_set(err, ESG_ENOMEM, "patch '%s': out of memory", p->name);
            if (!p->d2[s] && !(p->d2[s] = calloc(18 * (size_t)n, sizeof(double))))
                return esg_error_set(err, ESG_ENOMEM, "patch '%s': out of memory", p->name);
            continue;
        }
        if (e->kind == ESG_EDGE_CURVE) {
            esg_status st = esg_curveside_alloc(p, s, err);
            if (st != ESG_OK)
                return st;
            continue;
        }
        if (e->kind != ESG_EDGE_ULINE && e->kind != ESG_EDGE_VLINE)
            return esg_error_set(err, ESG_EINVAL, "patch '%s': edge %s: unknown edge kind",
                                 p->name, esg_edge_side_name(s));
        if (e->collapsed && (p->edge[s ^ 1].collapsed || e->orthogonal))
            return esg_error_set(err, ESG_EINVAL,
                                 "patch '%s': edge %s: a collapsed side %s", p->name,
                                 esg_edge_side_name(s),
                                 e->orthogonal ? "has no direction to be orthogonal to"
                                               : "cannot face another collapsed side");
        const double *lim = e->kind == ESG_EDGE_ULINE ? dom : dom + 2;
        if (!isfinite(e->value) || e->value < lim[0] || e->value > lim[1])
            return esg_error_set(err, ESG_EDOMAIN,
                                 "patch '%s': edge %s: %s = %.17g is outside the surface "
                                 "'%s' domain [%g, %g]",
                                 p->name, esg_edge_side_name(s),
                                 e->kind == ESG_EDGE_ULINE ? "u" : "v", e->value,
                                 esg_surface_name(p->surf), lim[0], lim[1]);
    }
    for (int a = 0; a < 4; a += 2) {   /* facing parameter lines must differ */
        const esg_edge_t *e0 = &p->edge[a], *e1 = &p->edge[a + 1];
        if (e0->kind != ESG_EDGE_INTERSECT && e0->kind != ESG_EDGE_CURVE && e0->kind == e1->kind &&
            e0->value == e1->value)
            return esg_error_set(err, ESG_EINVAL,
                                 "patch '%s': opposite edges %s and %s lie on the same "
                                 "parameter line",
                                 p->name, esg_edge_side_name(a), esg_edge_side_name(a + 1));
    }
    /* corners c[0]=(0,0), c[1]=(I-1,0), c[2]=(0,J-1), c[3]=(I-1,J-1) */
    static const int cside[4][2] = {{ESG_IMIN, ESG_JMIN},
                                    {ESG_IMAX, ESG_JMIN},
                                    {ESG_IMIN, ESG_JMAX},
                                    {ESG_IMAX, ESG_JMAX}};
    double c[4][2], oa[4][2], ob[4][2];
    for (int k = 0; k < 4; k++) {
        esg_status st = find_corner(p, k, cside[k][0], cside[k][1], c[k], oa[k], ob[k], err);
        if (st != ESG_OK)
            return st;
    }
    const int I = p->I, J = p->J;
    /* the other surface's parameters at the corners, per side */
    for (int k = 0; k < 4; k++) {
        const int a = cside[k][0], b = cside[k][1];
        if (p->uv2[a]) {
            int t = (b == ESG_JMIN) ? 0 : J - 1;
            p->uv2[a][2 * t] = oa[k][0];
            p->uv2[a][2 * t + 1] = oa[k][1];
        }
        if (p->uv2[b]) {
            int t = (a == ESG_IMIN) ? 0 : I - 1;
            p->uv2[b][2 * t] = ob[k][0];
            p->uv2[b][2 * t + 1] = ob[k][1];
        }
    }
    /* edges */
    static const int ends[4][2] = {{0, 2}, {1, 3}, {0, 1}, {2, 3}};   /* corners of side s */
    for (int s = 0; s < 4; s++) {
        const int n = esg_patch_side_nodes(p, s);
        const double *c0 = c[ends[s][0]], *c1 = c[ends[s][1]];
        if (p->edge[s].kind == ESG_EDGE_CURVE) {
            size_t k0 = esg_patch_side_node(p, s, 0, 0), k1 = esg_patch_side_node(p, s, n - 1, 0);
            memcpy(p->uv + 2 * k0, c0, 2 * sizeof *c0);
            memcpy(p->uv + 2 * k1, c1, 2 * sizeof *c1);
            esg_status st = esg_curveside_place(p, s, err);
            if (st != ESG_OK)
                return st;
            continue;
        }
        if (p->edge[s].kind != ESG_EDGE_INTERSECT) {
            for (int t = 0; t < n; t++) {
                double r = (double)t / (n - 1);
                size_t k = esg_patch_side_node(p, s, t, 0);
                p->uv[2 * k] = (1 - r) * c0[0] + r * c1[0];
                p->uv[2 * k + 1] = (1 - r) * c0[1] + r * c1[1];
            }
            continue;
        }
        double a4[4] = {c0[0], c0[1], p->uv2[s][0], p->uv2[s][1]};
        double b4[4] = {c1[0], c1[1], p->uv2[s][2 * (n - 1)], p->uv2[s][2 * (n - 1) + 1]};
        double *tmp = malloc(4 * (size_t)n * sizeof *tmp);
        if (!tmp)
            return esg_error_set(err, ESG_ENOMEM, "patch '%s': out of memory", p->name);
        esg_status st = esg_intersect_trace(p->surf, p->edge[s].other, a4, b4, n, tmp, err);
        if (st != ESG_OK) {
            free(tmp);
            char d[160];
            char why[512];
            snprintf(why, sizeof why, "%s", err ? err->msg : "");
            return esg_error_set(err, st, "patch '%s': edge %s: %s", p->name,
                                 esg_patch_edge_desc(p, s, d, sizeof d), why);
        }
        for (int t = 0; t < n; t++) {
            size_t k = esg_patch_side_node(p, s, t, 0);
            p->uv[2 * k] = tmp[4 * t];
            p->uv[2 * k + 1] = tmp[4 * t + 1];
            p->uv2[s][2 * t] = tmp[4 * t + 2];
            p->uv2[s][2 * t + 1] = tmp[4 * t + 3];
        }
        free(tmp);
    }
    esg_status st = esg_patch_fill_interior(p, err);
    return st == ESG_OK ? check_collapsed(p, err) : st;
}

esg_status esg_patch_evaluate(esg_patch_t *p, esg_error_t *err)
{
    return esg_patch_evaluate_nodes(p, 0, (size_t)p->I * (size_t)p->J, 1, err);
}

esg_status esg_patch_evaluate_nodes(esg_patch_t *p, size_t k0, size_t k1, int sides,
                                    esg_error_t *err)
{
    esg_status st = k1 > k0 ? esg_surface_eval(p->surf, k1 - k0, p->uv + 2 * k0,
                                               p->d18 + 18 * k0, err)
                            : ESG_OK;
    if (st != ESG_OK) {
        esg_error_prefix(err, "patch '%s': ", p->name);
        return st;
    }
    for (size_t k = k0; k < k1; k++) {
        const double *d = p->d18 + 18 * k;
        const double *ru = d + ESG_RU, *rv = d + ESG_RV;
        double nx = ru[1] * rv[2] - ru[2] * rv[1];
        double ny = ru[2] * rv[0] - ru[0] * rv[2];
        double nz = ru[0] * rv[1] - ru[1] * rv[0];
        double a = sqrt(ru[0] * ru[0] + ru[1] * ru[1] + ru[2] * ru[2]);
        double b = sqrt(rv[0] * rv[0] + rv[1] * rv[1] + rv[2] * rv[2]);
        double c = sqrt(nx * nx + ny * ny + nz * nz);
        /* a collapsed side may be a pole of the parameterization */
        if (!(c > 1e-12 * fmax(a, b) * fmax(a, b)) && !esg_patch_node_collapsed(p, k))
            return esg_error_set(err, ESG_EDEGENERATE,
                                 "patch '%s': node (i=%zu, j=%zu) at (u=%.17g, v=%.17g): "
                                 "the surface '%s' is degenerate there (|ru x rv| = %.3g)",
                                 p->name, k % (size_t)p->I + 1, k / (size_t)p->I + 1,
                                 p->uv[2 * k], p->uv[2 * k + 1], esg_surface_name(p->surf), c);
        memcpy(p->xyz + 3 * k, d, 3 * sizeof(double));
    }
    for (int s = 0; s < 4 && sides; s++) {
        if (!p->uv2[s] || p->edge[s].kind != ESG_EDGE_INTERSECT || !p->edge[s].other)
            continue;
        st = esg_surface_eval(p->edge[s].other, (size_t)esg_patch_side_nodes(p, s), p->uv2[s],
                              p->d2[s], err);
        if (st != ESG_OK) {
            esg_error_prefix(err, "patch '%s': edge %s: ", p->name, esg_edge_side_name(s));
            return st;
        }
    }
    return esg_curveside_evaluate(p, err);
}

esg_status esg_patch_resample(esg_patch_t *self, const esg_patch_t *from, esg_error_t *err)
{
    esg_status st = esg_patch_resample_uv(self, from, err);
    return st == ESG_OK ? esg_patch_evaluate(self, err) : st;
}

esg_status esg_patch_resample_uv(esg_patch_t *self, const esg_patch_t *from, esg_error_t *err)
{
    if (self->surf != from->surf)
        return esg_error_set(err, ESG_EINVAL, "patch '%s': resample needs the same surface",
                             self->name);
    const int I = self->I, J = self->J;
    for (int j = 0; j < J; j++) {
        double y = (double)j * (from->J - 1) / (J - 1);
        int j0 = (int)y < from->J - 1 ? (int)y : from->J - 2;
        double t = y - j0;
        for (int i = 0; i < I; i++) {
            double x = (double)i * (from->I - 1) / (I - 1);
            int i0 = (int)x < from->I - 1 ? (int)x : from->I - 2;
            double s = x - i0;
            for (int q = 0; q < 2; q++) {
#define FUV(a, b) from->uv[2 * ((size_t)(a) + (size_t)from->I * (size_t)(b)) + q]
                self->uv[2 * ((size_t)i + (size_t)I * j) + q] =
                    (1 - s) * (1 - t) * FUV(i0, j0) + s * (1 - t) * FUV(i0 + 1, j0) +
                    (1 - s) * t * FUV(i0, j0 + 1) + s * t * FUV(i0 + 1, j0 + 1);
#undef FUV
            }
        }
    }
    return ESG_OK;
}
