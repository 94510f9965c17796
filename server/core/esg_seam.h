/* esg_seam.h: periodic and collapsed sides in the global system (METHOD §9),
   private to the solver's translation units (esg_system.c, esg_seam.c). */
#ifndef ESG_SEAM_H
#define ESG_SEAM_H

#include "esg_system_impl.h"

/* Check a periodic shared edge (E->pa == E->pb, opposite sides; `tag`
   names it in messages): nodes coinciding in space, parameters apart by
   one constant period. ESG_EINVAL naming the node otherwise. */
esg_status esg_seam_check_periodic(const esg_system_t *S, const esg_shared_t *E,
                                   const char *tag, esg_error_t *err);

/* Fill S->shift (after the owners are known): each copy's (u,v) minus
   its owner's. */
esg_status esg_seam_shifts(esg_system_t *S, const esg_shared_t *sh, size_t nsh,
                           esg_error_t *err);

/* Seams between two surfaces (after the links are set): the partner's
   side nodes onto the foot points of the owner's, ESG_EINVAL naming the
   node and the distance when the sides lie on different curves. */
esg_status esg_seam_project(esg_system_t *S, const esg_shared_t *sh, size_t nsh,
                            esg_error_t *err);

#endif
