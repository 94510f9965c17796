/* esg_surface.h: anything that can evaluate r and its first and second
   derivatives: builtin formulas, Hermite lattices, remote engines. */
#ifndef ESG_SURFACE_H
#define ESG_SURFACE_H

#include "esg_error.h"

#include <stddef.h>

/* Doubles per evaluated point: r, ru, rv, ruu, ruv, rvv (3 each), the order
   of EGADS' EG_evaluate and OpenCASCADE's D2. METHOD §1. */
#define ESG_EVAL_STRIDE 18

/* Offsets of each vector inside one 18-double record. */
enum { ESG_R = 0, ESG_RU = 3, ESG_RV = 6, ESG_RUU = 9, ESG_RUV = 12, ESG_RVV = 15 };

typedef struct {
    /* out[18*k ...] = r, ru, rv, ruu, ruv, rvv at (uv[2k], uv[2k+1]), k < n.
       Must be safe to call from one thread at a time per surface; returns
       ESG_OK or fills err. `ctx` is the pointer given to esg_surface_new. */
    esg_status (*eval)(void *ctx, size_t n, const double *uv, double *out,
                       esg_error_t *err);
    /* Frees ctx; may be NULL. */
    void (*destroy)(void *ctx);
} esg_surface_ops_t;

typedef struct esg_surface esg_surface_t;   /* opaque */

/* A new surface over the domain [dom[0],dom[1]] x [dom[2],dom[3]] (umin,
   umax, vmin, vmax). `name` is copied. The surface takes ownership of ctx
   (released through ops->destroy); `ops` must outlive the surface (normally
   a static table). Returns NULL and fills err on bad arguments or OOM; ctx
   is destroyed in that case too. */
esg_surface_t *esg_surface_new(const char *name, const esg_surface_ops_t *ops,
                               void *ctx, const double dom[4], esg_error_t *err);

/* Destroys *self_p and sets it to NULL; safe on NULL and twice. */
void esg_surface_destroy(esg_surface_t **self_p);

/* Evaluate n points. Checks that every uv lies in the domain (ESG_EDOMAIN,
   names the point) and that the output is finite (ESG_EEVAL). */
esg_status esg_surface_eval(const esg_surface_t *self, size_t n, const double *uv,
                            double *out, esg_error_t *err);

/* The parameter domain: umin, umax, vmin, vmax. */
void esg_surface_domain(const esg_surface_t *self, double dom[4]);

/* Borrowed name, valid while the surface lives. */
const char *esg_surface_name(const esg_surface_t *self);

/* Borrowed evaluator context (e.g. for the remote proxy to find its peer). */
void *esg_surface_ctx(const esg_surface_t *self);

/* Count of esg_surface_eval calls and points since creation (for reports
   and for the "one batch per iteration" promise). */
void esg_surface_counts(const esg_surface_t *self, size_t *calls, size_t *points);

#endif
