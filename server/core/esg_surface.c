/* esg_surface.c: the evaluator wrapper that checks domains and outputs. */
#include "esg_surface.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

struct esg_surface {
    char *name;                    /* owned copy                          */
    const esg_surface_ops_t *ops;  /* borrowed, static                    */
    void *ctx;                     /* owned through ops->destroy          */
    double dom[4];                 /* umin, umax, vmin, vmax              */
    size_t calls, points;          /* evaluation counters                 */
};

esg_surface_t *esg_surface_new(const char *name, const esg_surface_ops_t *ops,
                               void *ctx, const double dom[4], esg_error_t *err)
{
    esg_surface_t *self = NULL;
    if (!name || !ops || !ops->eval || !dom) {
        esg_error_set(err, ESG_EINVAL, "surface: missing name, evaluator or domain");
        goto fail;
    }
    for (int k = 0; k < 4; k++)
        if (!isfinite(dom[k])) {
            esg_error_set(err, ESG_EINVAL, "surface '%s': domain is not finite", name);
            goto fail;
        }
    if (!(dom[0] < dom[1]) || !(dom[2] < dom[3])) {
        esg_error_set(err, ESG_EINVAL, "surface '%s': empty domain [%g,%g]x[%g,%g]",
                      name, dom[0], dom[1], dom[2], dom[3]);
        goto fail;
    }
    self = calloc(1, sizeof *self);
    if (!self || !(self->name = strdup(name))) {
        esg_error_set(err, ESG_ENOMEM, "surface '%s': out of memory", name);
        free(self);
        self = NULL;
        goto fail;
    }
    self->ops = ops;
    self->ctx = ctx;
    memcpy(self->dom, dom, sizeof self->dom);
    return self;
fail:
    if (ops && ops->destroy && ctx)
        ops->destroy(ctx);
    return NULL;
}

void esg_surface_destroy(esg_surface_t **self_p)
{
    if (!self_p || !*self_p)
        return;
    esg_surface_t *self = *self_p;
    if (self->ops->destroy && self->ctx)
        self->ops->destroy(self->ctx);
    free(self->name);
    free(self);
    *self_p = NULL;
}

esg_status esg_surface_eval(const esg_surface_t *self, size_t n, const double *uv,
                            double *out, esg_error_t *err)
{
    /* Round-off slack: nodes are clipped to the domain, so only tiny excursions. */
    double su = 1e-12 * (fabs(self->dom[0]) + fabs(self->dom[1]) + 1.0);
    double sv = 1e-12 * (fabs(self->dom[2]) + fabs(self->dom[3]) + 1.0);
    for (size_t k = 0; k < n; k++) {
        double u = uv[2 * k], v = uv[2 * k + 1];
        if (!isfinite(u) || !isfinite(v))
            return esg_error_set(err, ESG_EDOMAIN, "surface '%s': point %zu is not finite",
                                 self->name, k);
        if (u < self->dom[0] - su || u > self->dom[1] + su || v < self->dom[2] - sv ||
            v > self->dom[3] + sv)
            return esg_error_set(err, ESG_EDOMAIN,
                                 "surface '%s': point %zu (u=%.17g, v=%.17g) is outside "
                                 "the domain [%g,%g]x[%g,%g]",
                                 self->name, k, u, v, self->dom[0], self->dom[1],
                                 self->dom[2], self->dom[3]);
    }
    esg_surface_t *mut = (esg_surface_t *)self;   /* counters only */
    mut->calls++;
    mut->points += n;
    esg_status st = self->ops->eval(self->ctx, n, uv, out, err);
    if (st != ESG_OK)
        return st;
    for (size_t k = 0; k < n * ESG_EVAL_STRIDE; k++)
        if (!isfinite(out[k]))
            return esg_error_set(err, ESG_EEVAL,
                                 "surface '%s': evaluation gave a non-finite value at "
                                 "point %zu (u=%.17g, v=%.17g)",
                                 self->name, k / ESG_EVAL_STRIDE, uv[2 * (k / ESG_EVAL_STRIDE)],
                                 uv[2 * (k / ESG_EVAL_STRIDE) + 1]);
    return ESG_OK;
}

void esg_surface_domain(const esg_surface_t *self, double dom[4])
{
    memcpy(dom, self->dom, sizeof self->dom);
}

const char *esg_surface_name(const esg_surface_t *self) { return self->name; }

void *esg_surface_ctx(const esg_surface_t *self) { return self->ctx; }

void esg_surface_counts(const esg_surface_t *self, size_t *calls, size_t *points)
{
    if (calls)
        *calls = self->calls;
    if (points)
        *points = self->points;
}
