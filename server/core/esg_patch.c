/* esg_patch.c: patches, their control boxes, TFI initial grids (METHOD §2)
   and node evaluation with the regularity check. */
#include "esg_patch.h"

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

/* The corner where edges a (an imin/imax side) and b (a jmin/jmax side)
   meet, for parameter-line edges: one fixes u, the other v. */
static esg_status corner_uv(const esg_patch_t *p, int a, int b, double uv[2], esg_error_t *err)
{
    const esg_edge_t *ea = &p->edge[a], *eb = &p->edge[b];
    if (ea->kind == ESG_EDGE_ULINE && eb->kind == ESG_EDGE_VLINE) {
        uv[0] = ea->value;
        uv[1] = eb->value;
    } else if (ea->kind == ESG_EDGE_VLINE && eb->kind == ESG_EDGE_ULINE) {
        uv[0] = eb->value;
        uv[1] = ea->value;
    } else {
        return esg_error_set(err, ESG_EINVAL,
                             "patch '%s': edges %s and %s are both %s-lines, so they "
                             "do not meet in a corner",
                             p->name, esg_edge_side_name(a), esg_edge_side_name(b),
                             ea->kind == ESG_EDGE_ULINE ? "u" : "v");
    }
    return ESG_OK;
}

esg_status esg_patch_init_tfi(esg_patch_t *p, esg_error_t *err)
{
    double dom[4];
    esg_surface_domain(p->surf, dom);
    for (int s = 0; s < 4; s++) {
        const esg_edge_t *e = &p->edge[s];
        if (e->kind != ESG_EDGE_ULINE && e->kind != ESG_EDGE_VLINE)
            return esg_error_set(err, ESG_EINVAL,
                                 "patch '%s': edge %s: intersection edges are not "
                                 "supported by this engine yet",
                                 p->name, esg_edge_side_name(s));
        const double *lim = e->kind == ESG_EDGE_ULINE ? dom : dom + 2;
        if (!isfinite(e->value) || e->value < lim[0] || e->value > lim[1])
            return esg_error_set(err, ESG_EDOMAIN,
                                 "patch '%s': edge %s: %s = %.17g is outside the surface "
                                 "'%s' domain [%g, %g]",
                                 p->name, esg_edge_side_name(s),
                                 e->kind == ESG_EDGE_ULINE ? "u" : "v", e->value,
                                 esg_surface_name(p->surf), lim[0], lim[1]);
    }
    /* corners c[0]=(0,0), c[1]=(I-1,0), c[2]=(0,J-1), c[3]=(I-1,J-1) */
    double c[4][2];
    esg_status st;
    if ((st = corner_uv(p, ESG_IMIN, ESG_JMIN, c[0], err)) ||
        (st = corner_uv(p, ESG_IMAX, ESG_JMIN, c[1], err)) ||
        (st = corner_uv(p, ESG_IMIN, ESG_JMAX, c[2], err)) ||
        (st = corner_uv(p, ESG_IMAX, ESG_JMAX, c[3], err)))
        return st;
    if (p->edge[ESG_IMIN].value == p->edge[ESG_IMAX].value ||
        p->edge[ESG_JMIN].value == p->edge[ESG_JMAX].value)
        return esg_error_set(err, ESG_EINVAL,
                             "patch '%s': opposite edges lie on the same parameter line",
                             p->name);

    const int I = p->I, J = p->J;
    double *uv = p->uv;
#define UV(i, j, q) uv[2 * ((size_t)(i) + (size_t)I * (size_t)(j)) + (q)]
    /* Edges: the free parameter linear between the corners (METHOD §2). */
    for (int i = 0; i < I; i++) {
        double r = (double)i / (I - 1);
        for (int q = 0; q < 2; q++) {
            UV(i, 0, q) = (1 - r) * c[0][q] + r * c[1][q];
            UV(i, J - 1, q) = (1 - r) * c[2][q] + r * c[3][q];
        }
    }
    for (int j = 0; j < J; j++) {
        double s = (double)j / (J - 1);
        for (int q = 0; q < 2; q++) {
            UV(0, j, q) = (1 - s) * c[0][q] + s * c[2][q];
            UV(I - 1, j, q) = (1 - s) * c[1][q] + s * c[3][q];
        }
    }
    /* Interior: transfinite interpolation in parameter space. */
    for (int j = 1; j < J - 1; j++) {
        double s = (double)j / (J - 1);
        for (int i = 1; i < I - 1; i++) {
            double r = (double)i / (I - 1);
            for (int q = 0; q < 2; q++)
                UV(i, j, q) = (1 - r) * UV(0, j, q) + r * UV(I - 1, j, q) +
                              (1 - s) * UV(i, 0, q) + s * UV(i, J - 1, q) -
                              (1 - r) * (1 - s) * c[0][q] - r * (1 - s) * c[1][q] -
                              (1 - r) * s * c[2][q] - r * s * c[3][q];
        }
    }
#undef UV
    return esg_patch_evaluate(p, err);
}

esg_status esg_patch_evaluate(esg_patch_t *p, esg_error_t *err)
{
    size_t n = (size_t)p->I * (size_t)p->J;
    esg_status st = esg_surface_eval(p->surf, n, p->uv, p->d18, err);
    if (st != ESG_OK) {
        esg_error_prefix(err, "patch '%s': ", p->name);
        return st;
    }
    for (size_t k = 0; k < n; k++) {
        const double *d = p->d18 + 18 * k;
        const double *ru = d + ESG_RU, *rv = d + ESG_RV;
        double nx = ru[1] * rv[2] - ru[2] * rv[1];
        double ny = ru[2] * rv[0] - ru[0] * rv[2];
        double nz = ru[0] * rv[1] - ru[1] * rv[0];
        double a = sqrt(ru[0] * ru[0] + ru[1] * ru[1] + ru[2] * ru[2]);
        double b = sqrt(rv[0] * rv[0] + rv[1] * rv[1] + rv[2] * rv[2]);
        double c = sqrt(nx * nx + ny * ny + nz * nz);
        if (!(c > 1e-12 * fmax(a, b) * fmax(a, b)))
            return esg_error_set(err, ESG_EDEGENERATE,
                                 "patch '%s': node (i=%zu, j=%zu) at (u=%.17g, v=%.17g): "
                                 "the surface '%s' is degenerate there (|ru x rv| = %.3g)",
                                 p->name, k % (size_t)p->I + 1, k / (size_t)p->I + 1,
                                 p->uv[2 * k], p->uv[2 * k + 1], esg_surface_name(p->surf), c);
        memcpy(p->xyz + 3 * k, d, 3 * sizeof(double));
    }
    return ESG_OK;
}

esg_status esg_patch_resample(esg_patch_t *self, const esg_patch_t *from, esg_error_t *err)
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
    return esg_patch_evaluate(self, err);
}
