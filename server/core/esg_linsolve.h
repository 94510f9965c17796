/* esg_linsolve.h: the linear solver inside Newton, behind one interface so
   that backends can be swapped: the sparse direct solver (UMFPACK, symbolic
   analysis once, numeric factorization per setup) and, when built in,
   iterative Krylov solvers with an algebraic-multigrid preconditioner, and
   PETSc's KSP distributed over MPI ranks. */
#ifndef ESG_LINSOLVE_H
#define ESG_LINSOLVE_H

#include "esg_solve.h"

typedef struct esg_lin esg_lin_t;   /* opaque */

/* Is backend `kind` (esg_linear) compiled in? */
int esg_lin_available(esg_linear kind);

/* A solver of order n for the backend `kind` (not ESG_LINEAR_AUTO). NULL
   and err filled when the backend is not built in or on OOM. Caller owns
   it (esg_lin_destroy). */
esg_lin_t *esg_lin_new(esg_linear kind, long n, esg_error_t *err);
void esg_lin_destroy(esg_lin_t **self_p);

/* Take the matrix, as triplets (duplicates summed; the triplet sequence must
   be the same on every call), and prepare it: a factorization, or a
   preconditioner. *t_sym gets the one-off analysis time of the first call
   (0 afterwards), *t_num the rest. */
esg_status esg_lin_setup(esg_lin_t *self, const esg_triplets_t *T, double *t_sym,
                         double *t_num, esg_error_t *err);

/* Solve A x = b with the last matrix set up. Iterative backends stop at a
   residual below rtol |b| (Newton's forcing term) and report their
   iterations in *its (may be NULL); the direct backend ignores rtol and
   reports 0. An iterative backend that cannot meet rtol (or, in setup,
   cannot build its preconditioner) returns ESG_ENOCONV: Newton then redoes
   the step with the direct solver (esg_solve_result_t.lin_fallbacks). */
esg_status esg_lin_solve(esg_lin_t *self, double *x, const double *b, double rtol, int *its,
                         esg_error_t *err);

/* Row weights w[n] (borrowed; must outlive the solver; NULL: the backend's
   own row equilibration): iterative backends solve diag(w) A x = diag(w) b,
   so that rtol is measured in the weighted norm of Newton's merit. */
void esg_lin_set_scale(esg_lin_t *self, const double *w);

/* Point blocks (borrowed; must outlive the solver; set before the first
   setup): nblk pairs (a, b) naming four unknowns a, a+1, b, b+1 whose four
   rows (the same indices) form a nonsingular block coupled to the rest only
   through the rows' other entries (esg_system_blocks: intersection-edge
   nodes, where three of the rows are constraints with no useful diagonal).
   The Krylov backend's preconditioner multiplies those rows by the block's
   inverse before building its multigrid hierarchy; other backends ignore
   them. */
void esg_lin_set_blocks(esg_lin_t *self, const size_t *blk, size_t nblk);

/* GMRES iterations before a solve fails (Krylov backend; default 400; set
   before the first setup). */
void esg_lin_set_max_iter(esg_lin_t *self, int max_iter);

/* Switches this solver made on its own to an exact factorization after a
   failed preconditioner or solve (the PETSc backend, which then stays on
   MUMPS LU; others 0). Newton adds them to esg_solve_result_t.lin_fallbacks. */
int esg_lin_fallbacks(const esg_lin_t *self);

/* Nonzeros of the matrix (after the first setup). */
size_t esg_lin_nnz(const esg_lin_t *self);

/* A distributed solver's processes (ESG_LINEAR_PETSC under mpirun): this
   one's rank and their number; 0 and 1 for every other backend. */
void esg_lin_comm(const esg_lin_t *self, int *rank, int *size);

/* The rows [lo, hi) this process owns (before the first setup; every
   process gives its range, the ranges in rank order covering 0 .. n-1;
   default: pairs of rows split evenly). Then setup needs only the
   triplets of these rows, solve reads only b[lo .. hi) and writes only
   x[lo .. hi) and x at the ghost columns (those of the owned rows' entries
   outside them), leaving the rest of x as it was. Ignored by one-process
   backends. */
void esg_lin_set_rows(esg_lin_t *self, long lo, long hi);

/* Whether every node's unknowns come in (u, v) pairs at even indices
   (default 1; 0 with curve sides, whose nodes have a third): the PETSc
   backend's multigrid then treats (u, v) as one node (block size 2). Set
   before the first setup. */
void esg_lin_set_pairs(esg_lin_t *self, int pairs);

/* v[0 .. k) summed (max = 0) or maximized (max = 1) over the processes,
   the identical result on every one; nothing on one process. */
void esg_lin_allreduce(const esg_lin_t *self, double *v, int k, int max);

/* The whole x on every process, from each one's rows (esg_lin_set_rows);
   nothing on one process. */
esg_status esg_lin_allgather(const esg_lin_t *self, double *x, esg_error_t *err);

/* The distributed backend (ESG_LINEAR_PETSC) across the processes of an
   MPI job: start MPI and PETSc once, before the first solver, with
   PETSc's options from argv (argv[0] the program; may be NULL) and the
   PETSC_OPTIONS environment variable; *rank and *size get this process's
   place in the job. Every process must then run the same solve (Newton
   assembles each process's rows there, esg_lin_set_rows).
   esg_lin_dist_end finalizes PETSc and MPI. Without it,
   a PETSc solver runs on one process (PETSc started on first use).
   ESG_EINVAL when PETSc is not built in. */
esg_status esg_lin_dist_begin(int argc, char **argv, int *rank, int *size, esg_error_t *err);
void esg_lin_dist_end(void);

#endif
