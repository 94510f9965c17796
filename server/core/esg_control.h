/* esg_control.h: automatic, parameterization-independent control functions
   from intrinsic curvature and grid-line length (METHOD §4). */
#ifndef ESG_CONTROL_H
#define ESG_CONTROL_H

#include "esg_patch.h"

/* |kappa l| below this is treated as 0 (METHOD §4 regularization: no bias
   elsewhere, and round-off in a vanishing curvature does not stall the
   fixed-point iteration of the control functions). */
#define ESG_CONTROL_KL_FLOOR 1e-10

/* Normal curvature of the surface in the direction of the physical vector T,
   at a point with derivatives d18 (r, ru, rv, ruu, ruv, rvv): T is converted
   to a parameter direction d = I^-1 (ru.T, rv.T) and kappa = II(d,d)/I(d,d).
   The sign follows the normal ru x rv. */
double esg_normal_curvature(const double d18[18], const double T[3]);

/* Principal curvatures k1 <= k2 from the Weingarten matrix I^-1 II (for
   tests: Euler's formula kappa = k1 cos^2 + k2 sin^2). */
void esg_principal_curvatures(const double d18[18], double *k1, double *k2);

/* Recompute self->f and self->g from the current xyz and d18:
   f = fman * (1 + C_xi |kappa_xi l_xi|^a_xi), g likewise, where kappa_xi is
   the normal curvature along the chord r_i+1 - r_i-1 (one-sided at edges)
   and l_xi the chord-length sum of the whole xi line through the node.
   With autoctl.enabled == 0, f = fman and g = gman. */
void esg_control_update(esg_patch_t *self);

/* The same control functions for positions X[3 I J] and derivatives
   d18[18 I J] other than the patch's own (a perturbed grid), into f, g
   [I J] (owned by the caller); the patch supplies sizes and settings. */
void esg_control_compute(const esg_patch_t *self, const double *X, const double *d18,
                         double *f, double *g);

#endif
