/* esg_curve.h: anything that can evaluate a 3-D curve c(t) and its first
   and second derivatives: builtin formulas, quintic Hermite lattices,
   remote engines (the shape of esg_surface.h; METHOD §9). */
#ifndef ESG_CURVE_H
#define ESG_CURVE_H

#include "esg_builtin.h"
#include "esg_error.h"

#include <stddef.h>

/* Doubles per evaluated point: c, c', c'' (3 each). */
#define ESG_CURVE_STRIDE 9

/* Offsets of each vector inside one 9-double record. */
enum { ESG_C = 0, ESG_CT = 3, ESG_CTT = 6 };

typedef struct {
    /* out[9*k ...] = c, c', c'' at t[k], k < n. One thread at a time per
       curve; returns ESG_OK or fills err. `ctx` is esg_curve_new's. */
    esg_status (*eval)(void *ctx, size_t n, const double *t, double *out, esg_error_t *err);
    /* Frees ctx; may be NULL. */
    void (*destroy)(void *ctx);
} esg_curve_ops_t;

typedef struct esg_curve esg_curve_t;   /* opaque */

/* A new curve over t in [dom[0], dom[1]]. `name` is copied; the curve takes
   ownership of ctx (released through ops->destroy, also on failure); `ops`
   must outlive the curve (normally a static table). NULL and err on bad
   arguments or OOM. Caller owns the result (esg_curve_destroy). */
esg_curve_t *esg_curve_new(const char *name, const esg_curve_ops_t *ops, void *ctx,
                           const double dom[2], esg_error_t *err);

/* Destroys *self_p and sets it to NULL; safe on NULL and twice. */
void esg_curve_destroy(esg_curve_t **self_p);

/* Evaluate n points; checks that every t lies in the domain (ESG_EDOMAIN)
   and that the output is finite (ESG_EEVAL), naming the curve. */
esg_status esg_curve_eval(const esg_curve_t *self, size_t n, const double *t, double *out,
                          esg_error_t *err);

/* The parameter domain tmin, tmax. */
void esg_curve_domain(const esg_curve_t *self, double dom[2]);

/* Borrowed name, valid while the curve lives. */
const char *esg_curve_name(const esg_curve_t *self);

/* Borrowed evaluator context (the remote proxy finds its peer in it). */
void *esg_curve_ctx(const esg_curve_t *self);

/* esg_curve_eval calls and points since creation. */
void esg_curve_counts(const esg_curve_t *self, size_t *calls, size_t *points);

/* Builtin curves, t in [0, 1] (PROTOCOL.md, "Curve objects"):
   - "line":  c = p0 + t (p1 - p0); params x0 y0 z0 x1 y1 z1;
   - "arc":   c = o + R (cos a e1 + sin a e2), a = a0 + t (a1 - a0); params
              ox oy oz R a0 a1 and the frame e1 = (e1x, e1y, e1z) [1,0,0],
              e2 = (e2x, e2y, e2z) [0,1,0];
   - "cubic": c = p0 + t d0 + t^2 d1 + t^3 d2 (polynomial); params
              x0 y0 z0 and the coefficients ax ay az (t), bx by bz (t^2),
              cx cy cz (t^3), all default 0.
   Every builtin also takes "distort" d in [0, 1) (the formula is evaluated
   at tau = (1 - d) t + d t^3: d = 0.5 gives tau = (t + t^3)/2, a distorted
   parameter of the same point set) and "reverse" 0 or 1 (tau -> 1 - tau).
   Unknown names and keys and bad values are ESG_EINVAL naming them. The
   caller owns *out. */
esg_status esg_curve_builtin_new(const char *builtin, const char *name,
                                 const esg_param_t *params, size_t nparams, esg_curve_t **out,
                                 esg_error_t *err);

/* Names of the builtin curves, NULL-terminated, static. */
const char *const *esg_curve_builtin_names(void);

/* A C2 quintic Hermite curve through n >= 2 nodes at the strictly
   increasing t[n], data[9*k ...] = c, c', c'' at t[k] (both copied; values
   finite). The caller owns *out. */
esg_status esg_curve_lattice_new(const char *name, size_t n, const double *t,
                                 const double *data, esg_curve_t **out, esg_error_t *err);

#endif
