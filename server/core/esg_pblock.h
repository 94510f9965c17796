/* esg_pblock.h: the point blocks of the iterative solvers' preconditioners
   (esg_linsolve.h, esg_lin_set_blocks): an intersection-edge node has four
   unknowns and four rows, three of them coincidence equations with nothing
   on the diagonal, which AMG smoothers cannot use. The matrix a multigrid
   hierarchy is built from therefore has each such node's rows multiplied
   by the inverse of the node's 4x4 block (identity there; the four rows
   share one pattern, the union of their columns), and the preconditioner
   applies the same inverse to those rows of its input. Shared by the hypre
   and PETSc backends, on a range of rows (all of them, or one MPI rank's). */
#ifndef ESG_PBLOCK_H
#define ESG_PBLOCK_H

#include "esg_csr.h"

/* The blocks of rows [lo, hi): a transparent container. */
typedef struct {
    const size_t *blk;   /* [2 nblk] borrowed pairs (a, b): rows and columns   */
    size_t nblk;         /* a, a+1, b, b+1 of each block                       */
    long lo, hi;         /* the rows held; blocks with a row outside are off   */
    long *xrc;           /* [2 nx] extra pattern entries (row, col)            */
    size_t nx;
    unsigned char *on;   /* [nblk] block has its union pattern                 */
    unsigned char *act;  /* [nblk] and an inverse for the current matrix       */
    double *inv;         /* [16 nblk] those inverses, row-major                */
} esg_pblock_t;

/* The extra pattern entries (B->xrc) that give every row of a block the
   union of its four rows' columns, from T (borrowed); blk borrowed, must
   outlive B. Blocks that overlap, leave [lo, hi) or touch more than 48
   columns are left off. ESG_ENOMEM. B owns its arrays (esg_pblock_free). */
esg_status esg_pblock_pattern(esg_pblock_t *B, const size_t *blk, size_t nblk,
                              const esg_triplets_t *T, long lo, long hi);

/* After the CSR pattern is built with B->xrc: switch off blocks whose four
   rows did not get one pattern. */
void esg_pblock_check(esg_pblock_t *B, const esg_csr_t *C);

/* In place on C's values val: each active block's rows multiplied by the
   inverse of its 4x4 block (blocks numerically singular stay inactive). */
void esg_pblock_invert(esg_pblock_t *B, const esg_csr_t *C, double *val);

/* y[r] = rs[r] (B^-1 (x ./ d))[r] on every active block's rows (d NULL:
   1); arrays indexed from row lo (x[r - lo]). */
void esg_pblock_apply(const esg_pblock_t *B, const double *x, const double *d,
                      const double *rs, double *y);

void esg_pblock_free(esg_pblock_t *B);

#endif
