/* esg_lattice.h: a C2 biquintic Hermite surface built from r, ru, rv, ruv
   given on a (u,v) lattice of any spacing. The other five mixed derivatives
   a biquintic needs at a node (ruu, rvv, ruuv, ruvv, ruuvv) are
   reconstructed from the streamed data of the neighbouring nodes, so that
   r is O(h^6), ru, rv O(h^5) and ruu, ruv, rvv (the curvature) O(h^4). */
#ifndef ESG_LATTICE_H
#define ESG_LATTICE_H

#include "esg_surface.h"

/* Doubles per lattice node: r, ru, rv, ruv (3 each). */
#define ESG_LATTICE_STRIDE 12

/* A builder that receives the lattice in chunks of rows, then commits. */
typedef struct esg_lattice esg_lattice_t;   /* opaque */

/* nu x nv nodes at the strictly increasing abscissae u[nu], v[nv] (copied);
   nu, nv >= 2. NULL and err on bad input or OOM. Caller owns it. */
esg_lattice_t *esg_lattice_new(size_t nu, size_t nv, const double *u, const double *v,
                               esg_error_t *err);
void esg_lattice_destroy(esg_lattice_t **self_p);

/* Rows j0 .. j0+nrows-1 (v index), each nu nodes, u index fastest, 12
   doubles per node. Values must be finite; rows may come in any order and
   may be resent. */
esg_status esg_lattice_put_rows(esg_lattice_t *self, size_t j0, size_t nrows,
                                const double *data, esg_error_t *err);

/* Rows received so far (distinct). */
size_t esg_lattice_rows_received(const esg_lattice_t *self);

/* When every row is present: a new surface named `name` over
   [u0,u_nu-1] x [v0,v_nv-1] that owns a copy of the data. *self stays valid
   (the caller still destroys it). ESG_EINVAL names the first missing row. */
esg_status esg_lattice_commit(const esg_lattice_t *self, const char *name,
                              esg_surface_t **out, esg_error_t *err);

#endif
