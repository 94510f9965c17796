/* esg_curveside.h: patch sides on curves and chains of curves (METHOD §9):
   their corners, the initial placement of their nodes (equal arc length,
   (u, v) from the pcurve or by point inversion), their evaluation, and
   their copies on grid-sequencing levels. Used by esg_patch.c and the
   solver; the patch owns every array these fill (cs, cpiece, c9, pc9). */
#ifndef ESG_CURVESIDE_H
#define ESG_CURVESIDE_H

#include "esg_patch.h"

/* Distance below which two points are one (a curve meets a corner, chain
   pieces join, a curve lies on its surface): relative to 1 + |point|. */
#define ESG_CURVE_TOL 1e-7

/* Check side s's chain (1..ESG_CHAIN_MAX pieces, pcurves, joints, enough
   nodes) and allocate its arrays. ESG_EINVAL names the side. */
esg_status esg_curveside_alloc(esg_patch_t *p, int s, esg_error_t *err);

/* Corner c (0..3, esg_patch order) where side a (imin/imax) meets side b
   (jmin/jmax), at least one of them a curve side: uv = the corner's (u, v);
   the curve parameters of curve sides go into p->cs; the other surface's
   (u, v) of an intersection side into oa / ob. A curve that does not come
   within ESG_CURVE_TOL of the other side is ESG_EINVAL, naming the curve,
   the sides and the distance. */
esg_status esg_curveside_corner(esg_patch_t *p, int c, int a, int b, double uv[2],
                                double oa[2], double ob[2], esg_error_t *err);

/* Place the nodes of curve side s between its corners (p->uv of both ends
   and p->cs[s] at both ends already set): joints of a chain at the pieces'
   common ends, the nodes of each piece at equal arc length, (u, v) from
   the pcurve or by point inversion. Errors name the side and the curve:
   pieces that do not join, a pcurve or a curve off the surface. */
esg_status esg_curveside_place(esg_patch_t *p, int s, esg_error_t *err);

/* Evaluate every curve side's curves (and pcurves) at p->cs: one batch per
   piece. */
esg_status esg_curveside_evaluate(esg_patch_t *p, esg_error_t *err);

/* Free the curve-side arrays of p. */
void esg_curveside_free(esg_patch_t *p);

/* Grid sequencing: can the joints of p's chains be kept on every other
   node (joints at even node indices)? */
int esg_curveside_can_coarsen(const esg_patch_t *p);

/* The coarse copy c of p (every other node) gets every other node's curve
   parameters and pieces; prolong copies them back at even nodes and
   interpolates them (within their piece) at odd ones. */
esg_status esg_curveside_coarsen(esg_patch_t *c, const esg_patch_t *p, esg_error_t *err);
void esg_curveside_prolong(esg_patch_t *p, const esg_patch_t *c);

/* Copy src's chains and curve-side arrays into dst (same dims; for
   esg_patch_clone). */
esg_status esg_curveside_copy(esg_patch_t *dst, const esg_patch_t *src, esg_error_t *err);

/* "edge imin (the curve 'A')" or "(the chain 'A', 'B')" into buf. */
const char *esg_curveside_desc(const esg_patch_t *p, int s, char *buf, size_t n);

#endif
