/* esg_system_impl.h: the global system's layout, private to the solver's
   translation units (esg_system.c, esg_newton.c). */
#ifndef ESG_SYSTEM_IMPL_H
#define ESG_SYSTEM_IMPL_H

#include "esg_solve.h"

struct esg_system {
    esg_solve_opts_t opt;     /* copy of the options                               */
    size_t np;                /* patches                                           */
    esg_patch_t **patch;      /* [np], borrowed                                    */
    size_t *off;              /* [np+1] first unknown of each patch; off[np] = n   */
    size_t n;                 /* unknowns (= equations)                            */
    const double **dat;       /* [np] per-node 18-double stencil data in use       */
    double **own_dat;         /* [np] parametric-space substitutes, owned (or NULL) */
    double (*corner)[4][2];   /* [np] fixed corner parameters (0,0),(I-1,0),(0,J-1),(I-1,J-1) */
    double h;                 /* mean cell size of the initial grid                */
    double *rscale;           /* [n] row scale of the scaled residual              */
    long *ti, *tj;            /* triplet rows and columns, owned                   */
    double *tx;               /* triplet values                                    */
    size_t nz, cap;           /* triplets used and allocated                       */
};

#endif
