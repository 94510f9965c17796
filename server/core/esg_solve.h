/* esg_solve.h: the global nonlinear grid system over every patch and the
   damped Newton solver that drives it (METHOD §3, §5). GSL multiroots shape:
   a system (residual + Jacobian), a solver with iterate, separate
   convergence tests, and a driver on top that the caller can watch/cancel. */
#ifndef ESG_SOLVE_H
#define ESG_SOLVE_H

#include "esg_patch.h"

#include <stdint.h>

typedef enum {
    ESG_SPACE_PHYSICAL = 0,   /* stencils projected on the tangent plane (METHOD §3) */
    ESG_SPACE_PARAMETRIC = 1, /* the classic baseline on (u,v) directly (METHOD §6)  */
} esg_space;

/* The linear solver inside Newton (esg_linsolve.h). */
typedef enum {
    ESG_LINEAR_AUTO = -1,  /* Krylov-AMG when built in and the system has >= */
                           /* krylov_min_unknowns unknowns, else direct       */
    ESG_LINEAR_DIRECT = 0, /* UMFPACK                                          */
    ESG_LINEAR_KRYLOV = 1, /* GMRES + algebraic multigrid (inexact Newton)      */
    ESG_LINEAR_PETSC = 2,  /* PETSc KSP on a MatMPIAIJ over the MPI ranks      */
                           /* (esg_lin_dist_begin; never chosen by auto)        */
} esg_linear;

/* Solver options; esg_solve_opts_default fills the documented defaults. */
typedef struct {
    esg_space space;     /* physical (default) or parametric                    */
    double tol;          /* stop when the scaled residual is below (1e-10)      */
    int max_iter;        /* Newton iteration limit (50)                         */
    int max_backtrack;   /* step halvings per iteration (20)                    */
    int control_coupled; /* 1: automatic control inside Newton, converged with  */
                         /* the grid at Newton's rate (default); 0: lagged,     */
                         /* recomputed after every step until freeze_tol        */
    double freeze_tol;   /* lagged control is recomputed every iteration       */
                         /* until the scaled residual is below this, then       */
                         /* frozen for the exact-Newton end game (1e-8)         */
    int chord;           /* 1: below chord_tol, reuse the last factorization    */
                         /* while it contracts the residual >= 10x per step      */
                         /* (modified Newton); 0: a factorization per iteration  */
    double chord_tol;    /* scaled residual below which chord steps are tried   */
    int sequencing;      /* grid sequencing: 1 on, 0 off, -1 auto (on when the  */
                         /* system has >= seq_min_nodes nodes)                   */
    size_t seq_min_nodes; /* auto threshold (4096)                               */
    int seq_level;       /* set by the driver: 0 on the finest level             */
    esg_linear linear;   /* linear solver (ESG_LINEAR_AUTO)                      */
    size_t krylov_min_unknowns; /* auto threshold for Krylov (200000; 16 times  */
                                /* that with automatic control)                 */
    int krylov_max_iter; /* GMRES iterations before a Krylov step counts as     */
                         /* failed and is redone by the direct solver (400)     */
    int untangle;        /* 1: a converged physical-space patch that still has  */
                         /* folded cells is untangled (esg_untangle.h; its     */
                         /* interior becomes the barrier minimizer); 0: off    */
    double untangle_size; /* weight of the stage's size term (1; 0: shape only) */
    int edges_only;      /* set by the driver: interior nodes held fixed (the    */
                         /* elliptic-edges initial grid, esg_patch_t)            */
} esg_solve_opts_t;

void esg_solve_opts_default(esg_solve_opts_t *opt);

/* One Newton iteration, as reported to progress callbacks and in results. */
typedef struct {
    int iter;            /* 1-based                                             */
    double residual;     /* scaled residual after the step                      */
    double step;         /* max node displacement of the step / mean cell size  */
    double lambda;       /* damping factor taken (1 = full Newton step)          */
    int frozen;          /* control functions were frozen for this iteration     */
    int chord;           /* the step reused an earlier factorization             */
    int level;           /* grid-sequencing level (0 = finest)                   */
    int lin_its;         /* Krylov iterations of the step (0: direct)            */
    int ctl_its;         /* GMRES iterations of the coupled control step (0: none) */
    double forcing;      /* Krylov relative tolerance used (0: direct)           */
    double omega;        /* relaxation of the control update after this step     */
                         /* (1: the full update; 0 once frozen)                  */
    double t_eval;       /* seconds: surface evaluation                          */
    double t_assemble;   /* seconds: residual + Jacobian assembly                */
    double t_symbolic;   /* seconds: symbolic analysis (first iteration only)    */
    double t_numeric;    /* seconds: numeric factorization                       */
    double t_solve;      /* seconds: triangular solves                           */
    double elapsed;      /* seconds since the solve began                        */
    int untangle;        /* 1: a check-in from the untangling stage, after the   */
                         /* last iteration (whose record this repeats): only the */
                         /* callback's answer (cancel or not) counts             */
} esg_iter_t;

/* Called after every iteration; return nonzero to cancel the solve. */
typedef int (*esg_progress_fn)(void *ctx, const esg_iter_t *it);

/* The outcome of a solve; owned by the caller, released with
   esg_solve_result_free. */
typedef struct {
    int converged;       /* scaled residual reached opt.tol                     */
    int iterations;      /* Newton iterations taken                             */
    double residual0;    /* scaled residual of the initial grid                 */
    double residual;     /* final scaled residual                               */
    size_t nhist;        /* entries in hist (== iterations)                     */
    esg_iter_t *hist;    /* owned: per-iteration history                        */
    size_t unknowns;     /* size of the global system                           */
    size_t nnz;          /* nonzeros of its matrix                              */
    int factorizations;  /* numeric factorizations on the finest level          */
    int levels;          /* grid-sequencing levels used (1 = none)              */
    int coarse_iterations; /* Newton iterations on all coarser levels           */
    esg_linear linear;   /* linear solver of the finest level's first step      */
    long lin_its;        /* Krylov iterations, finest level (0: direct)         */
    int lin_fallbacks;   /* Krylov solves that failed (no convergence) and were */
                         /* redone by the direct solver, which then kept the    */
                         /* rest of that level, plus PETSc solvers that switched */
                         /* to MUMPS LU; every level counts (0: none)           */
    long ctl_its;        /* GMRES iterations of the coupled control steps,      */
                         /* finest level (0: no automatic control, or lagged)   */
    int control_relaxations; /* halvings of the control-update relaxation     */
    int control_accelerated; /* Anderson acceleration of the control was used */
    int forced_freeze_level; /* the sequencing level it froze on (0 = finest)  */
    double forced_freeze;    /* > 0: the automatic control could not reach     */
                             /* freeze_tol and was frozen at this residual       */
    int seq_abandoned;   /* coarse levels that did not converge, after which   */
                         /* the next finer level started from its own grid     */
    int abandoned_level; /* the finest of them (0: none)                        */
    double abandoned_residual; /* its last scaled residual                     */
    char abandoned_why[160]; /* and why it stopped (the solver's message)      */
    int untangled;       /* patches that the untangling stage ran on           */
    size_t folded_elliptic; /* their folded cells after the elliptic solve      */
    size_t folded_untangled; /* and after the stage (0: all untangled)          */
    int untangle_its;    /* L-BFGS + Newton iterations of the stage             */
    int untangle_converged; /* every stage's Newton met opt.tol                 */
    double t_untangle;   /* seconds in the stage                                */
    double t_eval, t_assemble, t_symbolic, t_numeric, t_solve, t_total; /* sums */
    /* this process's part of a distributed solve (finest level; 0, 1 and
       the whole system otherwise; esg_system_partition) */
    int part_rank, part_size;
    size_t part_nodes;       /* row-carrying nodes it owns                      */
    size_t part_geometry;    /* nodes whose geometry it evaluates (+ ghosts)    */
    size_t part_rows;        /* rows it owns                                    */
    size_t part_triplets;    /* Jacobian triplets it assembles                  */
} esg_solve_result_t;

void esg_solve_result_free(esg_solve_result_t *res);

/* A shared edge between two patches (multi-block issue). */
typedef enum { ESG_SHARE_FIXED = 0, ESG_SHARE_FLOATING = 1 } esg_share_kind;
typedef struct {
    int pa, sa;          /* patch index and side (ESG_IMIN..) of the first edge  */
    int pb, sb;          /* the second edge                                      */
    int reversed;        /* node k of a is node n-1-k of b                       */
    double wa, wb;       /* weights, wa + wb = 1                                 */
    esg_share_kind kind; /* fixed curve or floating interface                    */
} esg_shared_t;

/* The global system: every node of every patch, one unknown block per node
   (2 or 4 unknowns), shared nodes counted once. Shared edges are checked
   here: indices, equal node counts, weights (finite, >= 0, sum 1), no side
   shared twice, floating only on one surface,
   patches on different surfaces sharing their intersection curve (each
   side the intersection with the other's surface), coinciding nodes, periodic sides
   (one patch's opposite sides, apart by a constant period). Borrows the patches, which
   must have an initial grid (esg_patch_init_tfi) and outlive the system. */
typedef struct esg_system esg_system_t;

esg_system_t *esg_system_new(esg_patch_t *const *patches, size_t np,
                             const esg_shared_t *shared, size_t nshared,
                             const esg_solve_opts_t *opt, esg_error_t *err);
void esg_system_destroy(esg_system_t **self_p);

/* Number of unknowns. */
size_t esg_system_size(const esg_system_t *self);

/* The nodes with four unknowns (u1, v1 on their patch's surface, u2, v2 on
   the other surface: intersection edges) and four rows (three coincidence
   equations and the spacing equation): *nblk pairs (first column of u1, v1;
   first column of u2, v2), which are also the rows' indices. Owned by the
   system; the Krylov backend's point blocks (esg_lin_set_blocks). */
const size_t *esg_system_blocks(const esg_system_t *self, size_t *nblk);
/* Gather every patch's uv into x[esg_system_size], or scatter x back into
   the patches and re-evaluate their surfaces. */
void esg_system_get_x(const esg_system_t *self, double *x);
esg_status esg_system_set_x(esg_system_t *self, const double *x, esg_error_t *err);

/* One process's part of the system (a distributed solve, esg_newton.c):
   the row-carrying nodes split into `size` contiguous ranges of node ids
   balanced by node count; part `rank` evaluates only its nodes' rows
   (esg_system_eval: residual rows [*rlo, *rhi), triplets of those rows
   only; the other rows of R are left as they were) and esg_system_set_x
   evaluates geometry only at the nodes those rows read (its own and a
   ghost layer). With size > 1 the unknowns are first renumbered node by
   node (the rows of a node range are then contiguous; call this before
   reading x or the blocks). size 1 restores the whole system. ESG_EINVAL
   when the unknowns cannot be numbered node by node. */
esg_status esg_system_partition(esg_system_t *self, int rank, int size, size_t *rlo,
                                size_t *rhi, esg_error_t *err);
/* With a part set: evaluate the geometry of every node at the next
   esg_system_set_x calls (all = 1), or only the part's again (all = 0). */
void esg_system_eval_all(esg_system_t *self, int all);
/* 1 when every node's unknowns are (u, v) pairs at even columns (no curve
   parameters), else 0. */
int esg_system_pairs(const esg_system_t *self);
/* Row-carrying nodes of this part, and nodes whose geometry it evaluates. */
void esg_system_part_counts(const esg_system_t *self, size_t *owned, size_t *needed);

/* Clamp x[esg_system_size] into the parameter domains of its unknowns. */
void esg_system_clamp(const esg_system_t *self, double *x);

/* Residual at the patches' current state (after esg_system_set_x), and,
   when `trip` is non-NULL, the analytic Jacobian as triplets (row, col,
   value), duplicates summed. The triplet arrays stay owned by the system
   and are valid until the next call. */
typedef struct {
    size_t nz;            /* entries                                            */
    const int32_t *row, *col; /* 32-bit: the system has < 2^31 unknowns (checked) */
    const double *val;
} esg_triplets_t;
esg_status esg_system_eval(esg_system_t *self, double *R, esg_triplets_t *trip,
                           esg_error_t *err);

/* y = G'(x) z, G(x) = R(x, F(x)) the residual with the automatic control
   F of the grid x (METHOD §4): the analytic Jacobian with the control held,
   plus the control's dependence on the nodes (esg_newton.c). Recomputes
   every patch's control from the current grid first. y, z [esg_system_size]. */
esg_status esg_system_coupled_apply(esg_system_t *self, const double *z, double *y,
                                    esg_error_t *err);

/* Scaled residual (scale-free: interior rows / h^3, edge rows / h, with h
   the mean cell size; the max over rows) of a residual vector. */
double esg_system_scaled_norm(const esg_system_t *self, const double *R);
/* Sum of squares of the scaled residual over this part's rows. */
double esg_system_merit(const esg_system_t *self, const double *R);

/* Convergence test: 1 when residual < tol, else 0. Separate, GSL style. */
int esg_test_residual(double residual, double tol);

/* Driver: TFI must already be done. Solves in place (the patches hold the
   grid afterwards), calling `progress` after each iteration (may be NULL). */
esg_status esg_solve(esg_patch_t *const *patches, size_t np, const esg_shared_t *shared,
                     size_t nshared, const esg_solve_opts_t *opt, esg_progress_fn progress,
                     void *progress_ctx, esg_solve_result_t *res, esg_error_t *err);

#endif
