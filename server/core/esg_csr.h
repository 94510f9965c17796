/* esg_csr.h: the one triplet-to-CSR conversion of the iterative linear
   solvers (esg_linsolve_hypre.c, esg_linsolve_petsc.c): the pattern of a
   range of rows of a triplet matrix, built once (the triplet sequence is the
   same every Newton iteration), then values summed into it per iteration. */
#ifndef ESG_CSR_H
#define ESG_CSR_H

#include "esg_solve.h"

#include <stdint.h>

#define ESG_CSR_NONE UINT32_MAX   /* map: a triplet outside the rows */

/* Rows lo .. lo+m-1 of an n x n matrix (a transparent numerical container,
   as CSparse's cs). Entries: the triplets in those rows, every diagonal
   a_rr, and nx extra (row, col) pairs, duplicates merged, columns sorted
   within a row. */
typedef struct {
    long n;              /* order of the whole matrix                        */
    long lo, m;          /* first row, rows                                  */
    int32_t *rowptr;     /* [m+1] first slot of each row                     */
    int32_t *colind;     /* [nnz] global column of each slot                 */
    int32_t *diag;       /* [m] slot of a_rr                                 */
    uint32_t *map;       /* [nz + m + nx] slot of triplet k (ESG_CSR_NONE when */
                         /* outside the rows), then of diagonal r, then of     */
                         /* extra pair e                                       */
    size_t nz;           /* triplets of the pattern                          */
    size_t nx;           /* extra pairs                                      */
} esg_csr_t;

/* Build C's pattern from T (borrowed) for rows [lo, hi) of an n x n
   matrix, with nx extra (row, col) pairs xrc[2 nx] (rows in [lo, hi);
   may be NULL when nx = 0). ESG_EINVAL on an entry out of range or more
   than 2^31 - 1 slots, ESG_ENOMEM. C owns its arrays (esg_csr_free). */
esg_status esg_csr_build(esg_csr_t *C, const esg_triplets_t *T, long n, long lo, long hi,
                         const long *xrc, size_t nx, esg_error_t *err);
void esg_csr_free(esg_csr_t *C);

/* val[nnz] = sum of T's duplicate triplets in C's rows (0 elsewhere, the
   diagonals and extra pairs included). T must have C's triplet sequence. */
void esg_csr_values(const esg_csr_t *C, const esg_triplets_t *T, double *val);

/* Slots of the pattern. */
static inline size_t esg_csr_nnz(const esg_csr_t *C)
{
    return C->rowptr ? (size_t)C->rowptr[C->m] : 0;
}

#endif
