/* esg_linsolve_impl.h: the backends behind esg_linsolve.h, private to its
   translation units (esg_linsolve.c and one esg_linsolve_<backend>.c per
   backend): one small ops table per backend, as esg_surface_ops_t is for
   surfaces. */
#ifndef ESG_LINSOLVE_IMPL_H
#define ESG_LINSOLVE_IMPL_H

#include "esg_linsolve.h"

/* A linear-solver backend. `state` is what create returned, owned by the
   esg_lin_t and ended by destroy. Optional members are NULL where the
   backend has no use for them (esg_linsolve.h says what each one does). */
typedef struct {
    const char *name;
    /* a solver of order n (NULL with err filled on failure) */
    void *(*create)(long n, esg_error_t *err);
    void (*destroy)(void *state);
    esg_status (*setup)(void *state, const esg_triplets_t *T, double *t_sym, double *t_num,
                        esg_error_t *err);
    esg_status (*solve)(void *state, double *x, const double *b, double rtol, int *its,
                        esg_error_t *err);
    size_t (*nnz)(const void *state);
    void (*set_scale)(void *state, const double *w);                       /* optional */
    void (*set_blocks)(void *state, const size_t *blk, size_t nblk);       /* optional */
    void (*set_max_iter)(void *state, int max_iter);                       /* optional */
    int (*fallbacks)(const void *state);                                   /* optional */
    /* distributed backends (optional: one process otherwise) */
    void (*comm)(const void *state, int *rank, int *size);
    void (*set_rows)(void *state, long lo, long hi);
    void (*set_pairs)(void *state, int pairs);
    void (*allreduce)(const void *state, double *v, int k, int max);
    esg_status (*allgather)(const void *state, double *x, esg_error_t *err);
    /* process-wide start and end of a distributed backend (optional) */
    esg_status (*begin)(int argc, char **argv, int *rank, int *size, esg_error_t *err);
    void (*end)(void);
} esg_lin_ops_t;

extern const esg_lin_ops_t esg_lin_direct_ops;   /* esg_linsolve.c (UMFPACK)        */
extern const esg_lin_ops_t esg_lin_hypre_ops;    /* esg_linsolve_hypre.c (HYPRE=1)  */
extern const esg_lin_ops_t esg_lin_petsc_ops;    /* esg_linsolve_petsc.c (PETSC=1)  */

#endif
