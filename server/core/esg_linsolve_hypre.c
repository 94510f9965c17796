/* esg_linsolve_hypre.c: the iterative backend of esg_linsolve.h: hypre's
   GMRES preconditioned by one V-cycle of BoomerAMG set up for the
   two-unknown system (2 functions, interleaved (u,v) columns, nodal
   coarsening), on one process (MPI_COMM_SELF).

   MPI and threads: hypre 2.26 as Debian builds it calls MPI even on one
   process, so MPI must be initialized. The first solver made initializes
   it (MPI_Init_thread, MPI_THREAD_MULTIPLE asked, SERIALIZED needed) unless
   the program already did (PETSc under mpirun), and finalizes it at exit
   if it did it. hypre itself keeps global state (its error flag, its
   handle), so every hypre call in the process is serialized by one mutex:
   the daemon's concurrent Krylov solves take turns in the linear solver;
   the rest of Newton (assembly, line search) still runs in parallel.

   Two row scalings. BoomerAMG is built on the row-equilibrated matrix
   E A (each row divided by its largest entry): the grid system mixes rows
   of very different sizes (interior and edge equations), which AMG's
   strength measure dislikes. GMRES runs on W A x = W b with W Newton's
   residual weights (esg_lin_set_scale), so that the forcing term is met
   in the norm of Newton's merit; measured in the equilibrated norm
   instead, inexact Newton stalls under automatic control (T5: residual
   1e-5 after 50 iterations at rtol 1e-3). The preconditioner of W A is
   the V-cycle for E A applied to E W^-1 r, exact when the V-cycle is.

   Point blocks (esg_lin_set_blocks). An intersection-edge node has four
   unknowns and four rows, three of them coincidence equations with nothing
   on the diagonal: BoomerAMG's smoothers cannot use those rows, and GMRES
   stalled (T1: relative residual 0.27 after 400 iterations). The matrix
   the V-cycle is built from therefore has each such node's rows multiplied
   by the inverse of the node's 4x4 block (identity there; the rows share
   one pattern, the union of their columns), and the preconditioner applies
   the same inverse to those rows of its input: M^-1 = V(E B^-1 A) E B^-1
   W^-1, GMRES still on W A. */
#include "esg_csr.h"
#include "esg_pblock.h"
#include "esg_linsolve_impl.h"
#include "esg_mem.h"

#include <math.h>
#include <pthread.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <mpi.h>
#include <HYPRE.h>
#include <HYPRE_IJ_mv.h>
#include <HYPRE_krylov.h>
#include <HYPRE_parcsr_ls.h>
#include <_hypre_parcsr_mv.h>   /* hypre_ParVectorLocalVector, hypre_VectorData */

/* esg_csr_t's indices go to hypre as they are */
_Static_assert(sizeof(HYPRE_Int) == sizeof(int32_t) && sizeof(HYPRE_BigInt) == sizeof(int32_t),
               "hypre built with 32-bit indices");

/* Krylov and AMG settings, measured (bench_scale; wing 513^2 and saddle
   257^2): HMIS + ext+i with one level of aggressive coarsening and l1-GS
   was the fastest of HMIS/PMIS/Falgout, relax 3/6/8, nodal 0/1/4, strong
   0.25/0.5 that never missed the forcing term. */
enum {
    KDIM = 30,          /* GMRES restart                                     */
    MAX_ITS = 400,      /* GMRES iteration limit before the step fails       */
                        /* (default of esg_lin_set_max_iter)                  */
    COARSEN = 10,       /* HMIS                                              */
    INTERP = 6,         /* extended+i                                        */
    PMAX = 4,           /* interpolation truncation: elements per row        */
    RELAX = 8,          /* l1-scaled hybrid symmetric Gauss-Seidel           */
    NODAL = 4,          /* nodal strength: row-sum norm of the 2x2 blocks    */
    AGG_LEVELS = 1,     /* aggressive-coarsening levels                      */
};
static const double STRONG = 0.5;   /* strength threshold                    */

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static pthread_mutex_t hypre_lock = PTHREAD_MUTEX_INITIALIZER;
static pthread_once_t hypre_once = PTHREAD_ONCE_INIT;
static int hypre_ready;      /* MPI and hypre initialized                  */
static int mpi_ours;         /* we called MPI_Init_thread                  */

static void hypre_finish(void)
{
    pthread_mutex_lock(&hypre_lock);
    HYPRE_Finalize();
    int fin = 0;
    MPI_Finalized(&fin);
    if (mpi_ours && !fin)
        MPI_Finalize();
    hypre_ready = 0;
    pthread_mutex_unlock(&hypre_lock);
}

static void hypre_start(void)
{
    int init = 0, provided = 0;
    MPI_Initialized(&init);
    if (!init) {
        if (MPI_Init_thread(NULL, NULL, MPI_THREAD_MULTIPLE, &provided) != MPI_SUCCESS)
            return;
        mpi_ours = 1;
    } else {
        MPI_Query_thread(&provided);
    }
    if (provided < MPI_THREAD_SERIALIZED && mpi_ours)
        return;   /* hypre would be called from several threads: refuse */
    if (HYPRE_Init() != 0)
        return;
    hypre_ready = 1;
    if (mpi_ours)
        atexit(hypre_finish);
}

/* The hypre state: the matrix pattern in CSR, built once from the triplets
   (the triplet sequence is the same every Newton iteration). */
typedef struct {
    long n;                  /* order                                       */
    esg_csr_t C;             /* the CSR pattern (+ diagonals, block entries) */
    HYPRE_Int *ncols;        /* [n] entries per row                         */
    HYPRE_BigInt *rows;      /* [n] 0..n-1                                  */
    double *val;             /* [nnz] values: only while the IJ matrices    */
    double *rs;              /* [n] equilibration E: 1 / max_j |a_ij|       */
    double *ew;              /* [n] E / W (1 without weights)               */
                             /* are built (they copy): A, then E B^-1 A     */
    double *work;            /* [n] scaled right-hand side                  */
    const double *w;         /* [n] borrowed row weights, or NULL           */
    int max_its;             /* GMRES iteration limit                       */
    const size_t *blk;       /* [2 nblk] borrowed point blocks (set_blocks)  */
    size_t nblk;
    esg_pblock_t B;          /* the blocks on the pattern (esg_pblock.h)     */
    HYPRE_IJMatrix A, WA;    /* E A (AMG); W A (GMRES), or NULL: E A        */
    HYPRE_IJVector b, x, t;  /* t: the preconditioner's scaled input        */
    HYPRE_Solver amg, gmres;
} hyp_t;

static void hyp_release(hyp_t *H)
{
    if (H->gmres)
        HYPRE_ParCSRGMRESDestroy(H->gmres);
    if (H->amg)
        HYPRE_BoomerAMGDestroy(H->amg);
    if (H->A)
        HYPRE_IJMatrixDestroy(H->A);
    if (H->WA)
        HYPRE_IJMatrixDestroy(H->WA);
    H->gmres = H->amg = NULL;
    H->A = H->WA = NULL;
}

static void *hyp_new(long n, esg_error_t *err)
{
    pthread_once(&hypre_once, hypre_start);
    if (!hypre_ready) {
        esg_error_set(err, ESG_EINVAL,
                      "solve: MPI/hypre could not be initialized (or MPI is not thread-safe "
                      "here) for the Krylov solver");
        return NULL;
    }
    if (n <= 0 || n > 0x7fffffffL) {
        esg_error_set(err, ESG_EINVAL, "solve: %ld unknowns is out of range for hypre", n);
        return NULL;
    }
    hyp_t *H = calloc(1, sizeof *H);
    if (!H) {
        esg_error_set(err, ESG_ENOMEM, "solve: out of memory");
        return NULL;
    }
    H->n = n;
    H->max_its = MAX_ITS;
    return H;
}

static void hyp_free(void *state)
{
    hyp_t *H = state;
    if (!H)
        return;
    pthread_mutex_lock(&hypre_lock);
    hyp_release(H);
    if (H->b)
        HYPRE_IJVectorDestroy(H->b);
    if (H->x)
        HYPRE_IJVectorDestroy(H->x);
    if (H->t)
        HYPRE_IJVectorDestroy(H->t);
    pthread_mutex_unlock(&hypre_lock);
    esg_csr_free(&H->C);
    free(H->ncols);
    free(H->rows);
    esg_mem_free(H->val);
    free(H->rs);
    free(H->ew);
    free(H->work);
    esg_pblock_free(&H->B);
    free(H);
}

/* The CSR pattern (esg_csr.h) of the triplets, every diagonal and the
   point blocks' extra entries. */
static esg_status build_pattern(hyp_t *H, const esg_triplets_t *T, esg_error_t *err)
{
    const long n = H->n;
    if (esg_pblock_pattern(&H->B, H->blk, H->nblk, T, 0, n) != ESG_OK)
        return esg_error_set(err, ESG_ENOMEM, "solve: out of memory for the matrix");
    esg_status st = esg_csr_build(&H->C, T, n, 0, n, H->B.xrc, H->B.nx, err);
    if (st != ESG_OK)
        return st;
    H->ncols = malloc((size_t)n * sizeof *H->ncols);
    H->rows = malloc((size_t)n * sizeof *H->rows);
    H->rs = malloc((size_t)n * sizeof *H->rs);
    H->ew = malloc((size_t)n * sizeof *H->ew);
    H->work = malloc((size_t)n * sizeof *H->work);
    if (!H->ncols || !H->rows || !H->rs || !H->ew || !H->work)
        return esg_error_set(err, ESG_ENOMEM, "solve: out of memory for the matrix");
    for (long r = 0; r < n; r++) {
        H->ncols[r] = H->C.rowptr[r + 1] - H->C.rowptr[r];
        H->rows[r] = (HYPRE_BigInt)r;
    }
    esg_pblock_check(&H->B, &H->C);   /* a block's four rows now have one pattern */
    return ESG_OK;
}

static esg_status make_vector(HYPRE_IJVector *v, long n)
{
    if (HYPRE_IJVectorCreate(MPI_COMM_SELF, 0, (HYPRE_BigInt)(n - 1), v) ||
        HYPRE_IJVectorSetObjectType(*v, HYPRE_PARCSR) || HYPRE_IJVectorInitialize(*v) ||
        HYPRE_IJVectorAssemble(*v))
        return ESG_ENOMEM;
    return ESG_OK;
}

/* An IJ matrix of the pattern with values val, each row r multiplied by
   w[r] when w is given: handed over in chunks of rows through a small
   buffer, so that W A never needs a values array of its own. */
static esg_status make_matrix(const hyp_t *H, HYPRE_IJMatrix *A, const double *val,
                              const double *w)
{
    enum { CHUNK = 1 << 16 };   /* values per hand-over, at least one row's */
    const long n = H->n;
    HYPRE_Int *offd = calloc((size_t)n, sizeof *offd);
    double *buf = w ? malloc(CHUNK * sizeof *buf) : NULL;
    if (!offd || (w && !buf)) {
        free(offd);
        free(buf);
        return ESG_ENOMEM;
    }
    int bad = HYPRE_IJMatrixCreate(MPI_COMM_SELF, 0, (HYPRE_BigInt)(n - 1), 0,
                                   (HYPRE_BigInt)(n - 1), A) ||
              HYPRE_IJMatrixSetObjectType(*A, HYPRE_PARCSR) ||
              HYPRE_IJMatrixSetDiagOffdSizes(*A, H->ncols, offd) ||
              HYPRE_IJMatrixInitialize(*A);
    if (!w && !bad)
        bad = HYPRE_IJMatrixSetValues(*A, (HYPRE_Int)n, H->ncols, H->rows, H->C.colind, val);
    for (long r0 = 0; w && !bad && r0 < n;) {
        long r1 = r0;
        while (r1 < n && H->C.rowptr[r1 + 1] - H->C.rowptr[r0] <= CHUNK)
            r1++;
        if (r1 == r0) {   /* a row longer than the buffer: cannot happen here */
            bad = 1;
            break;
        }
        for (long r = r0; r < r1; r++)
            for (HYPRE_Int k = H->C.rowptr[r]; k < H->C.rowptr[r + 1]; k++)
                buf[k - H->C.rowptr[r0]] = val[k] * w[r];
        bad = HYPRE_IJMatrixSetValues(*A, (HYPRE_Int)(r1 - r0), H->ncols + r0, H->rows + r0,
                                      H->C.colind + H->C.rowptr[r0], buf);
        r0 = r1;
    }
    bad = bad || HYPRE_IJMatrixAssemble(*A);
    free(offd);
    free(buf);
    return bad ? ESG_EINVAL : ESG_OK;
}

/* GMRES' preconditioner for W A: z = V-cycle(E A) applied to E W^-1 r.
   BoomerAMG is set up beforehand on E A, so the setup hook does nothing. */
static HYPRE_Int precond_setup(HYPRE_Solver s, HYPRE_ParCSRMatrix A, HYPRE_ParVector r,
                               HYPRE_ParVector z)
{
    (void)s, (void)A, (void)r, (void)z;
    return 0;
}

static HYPRE_Int precond_solve(HYPRE_Solver s, HYPRE_ParCSRMatrix A, HYPRE_ParVector r,
                               HYPRE_ParVector z)
{
    hyp_t *H = (hyp_t *)s;
    HYPRE_ParCSRMatrix pA;
    HYPRE_ParVector pt;
    (void)A;
    HYPRE_IJMatrixGetObject(H->A, (void **)&pA);
    HYPRE_IJVectorGetObject(H->t, (void **)&pt);
    const double *rv = hypre_VectorData(hypre_ParVectorLocalVector(r));
    double *tv = hypre_VectorData(hypre_ParVectorLocalVector(pt));
    for (long i = 0; i < H->n; i++)
        tv[i] = rv[i] * H->ew[i];   /* t = E W^-1 r */
    if (H->w)
        esg_pblock_apply(&H->B, rv, H->w, H->rs, tv);   /* their rows: E B^-1 W^-1 r */
    HYPRE_ParVectorSetConstantValues(z, 0.0);
    return HYPRE_BoomerAMGSolve(H->amg, pA, pt, z);
}

static void drop_values(hyp_t *H)
{
    esg_mem_free(H->val);
    H->val = NULL;
}

static esg_status setup_locked(hyp_t *H, const esg_triplets_t *T, double *t_sym, double *t_num,
                               esg_error_t *err)
{
    const long n = H->n;
    double t0 = now();
    esg_status st;
    *t_sym = 0;
    if (!H->C.rowptr) {
        if ((st = build_pattern(H, T, err)) != ESG_OK)
            return st;
        if (make_vector(&H->b, n) != ESG_OK || make_vector(&H->x, n) != ESG_OK ||
            make_vector(&H->t, n) != ESG_OK)
            return esg_error_set(err, ESG_ENOMEM, "solve: hypre could not make its vectors");
        *t_sym = now() - t0;
        t0 = now();
    } else if (T->nz != H->C.nz) {
        return esg_error_set(err, ESG_EINVAL, "solve: matrix pattern changed");
    }
    /* fresh IJ matrices, preconditioner and Krylov solver per Newton
       matrix: the last ones go first, so that they and the values below
       are never alive together (at 1025^2 that was the peak, 576 MiB more) */
    hyp_release(H);
    /* the values live only until hypre has copied them (at a million nodes
       they are 300 MB, and hypre's freed heap is not the system's again) */
    const size_t nnz = (size_t)H->C.rowptr[n];
    if (!(H->val = esg_mem_alloc(nnz * sizeof *H->val)))
        return esg_error_set(err, ESG_ENOMEM, "solve: out of memory for the matrix");
    /* values: duplicates summed; W A for GMRES straight from them; then the
       point blocks and each row divided by its largest entry, for AMG */
    esg_csr_values(&H->C, T, H->val);
    if (H->w && make_matrix(H, &H->WA, H->val, H->w) != ESG_OK) {
        drop_values(H);
        HYPRE_ClearAllErrors();
        return esg_error_set(err, ESG_EINVAL, "solve: hypre could not assemble the matrix");
    }
    esg_pblock_invert(&H->B, &H->C, H->val);
    for (long r = 0; r < n; r++) {
        double m = 0;
        for (HYPRE_Int s = H->C.rowptr[r]; s < H->C.rowptr[r + 1]; s++)
            m = fmax(m, fabs(H->val[s]));
        if (!(m > 0) || !isfinite(m)) {
            drop_values(H);
            return esg_error_set(err, m > 0 ? ESG_EINVAL : ESG_ESINGULAR,
                                 "solve: row %ld of the Newton matrix is %s", r,
                                 m > 0 ? "not finite" : "zero");
        }
        H->rs[r] = 1.0 / m;
        H->ew[r] = H->w ? H->rs[r] / H->w[r] : 1.0;
        for (HYPRE_Int s = H->C.rowptr[r]; s < H->C.rowptr[r + 1]; s++)
            H->val[s] *= H->rs[r];
        /* constraint rows (intersection and orthogonal edges) can have no
           diagonal, which BoomerAMG's smoothers cannot take: the matrix
           the preconditioner is built from gets 1 there (GMRES still solves
           the true system) */
        if (fabs(H->val[H->C.diag[r]]) < 1e-8)
            H->val[H->C.diag[r]] = 1.0;
    }
    HYPRE_ParCSRMatrix pA, pW;
    HYPRE_ParVector pb, px;
    int bad = make_matrix(H, &H->A, H->val, NULL) != ESG_OK;
    drop_values(H);
    if (bad) {
        HYPRE_ClearAllErrors();
        return esg_error_set(err, ESG_EINVAL, "solve: hypre could not assemble the matrix");
    }
    HYPRE_IJMatrixGetObject(H->A, (void **)&pA);
    HYPRE_IJMatrixGetObject(H->WA ? H->WA : H->A, (void **)&pW);
    HYPRE_IJVectorGetObject(H->b, (void **)&pb);
    HYPRE_IJVectorGetObject(H->x, (void **)&px);

    HYPRE_BoomerAMGCreate(&H->amg);
    HYPRE_BoomerAMGSetNumFunctions(H->amg, 2);   /* (u,v) interleaved: dof = column mod 2 */
    HYPRE_BoomerAMGSetNodal(H->amg, NODAL);
    HYPRE_BoomerAMGSetCoarsenType(H->amg, COARSEN);
    HYPRE_BoomerAMGSetInterpType(H->amg, INTERP);
    HYPRE_BoomerAMGSetPMaxElmts(H->amg, PMAX);
    HYPRE_BoomerAMGSetStrongThreshold(H->amg, STRONG);
    HYPRE_BoomerAMGSetRelaxType(H->amg, RELAX);
    HYPRE_BoomerAMGSetAggNumLevels(H->amg, AGG_LEVELS);
    HYPRE_BoomerAMGSetMaxIter(H->amg, 1);   /* a preconditioner: one V-cycle */
    HYPRE_BoomerAMGSetTol(H->amg, 0.0);
    HYPRE_BoomerAMGSetPrintLevel(H->amg, 0);

    HYPRE_ParCSRGMRESCreate(MPI_COMM_SELF, &H->gmres);
    HYPRE_GMRESSetKDim(H->gmres, KDIM);
    HYPRE_GMRESSetMaxIter(H->gmres, H->max_its);
    HYPRE_GMRESSetPrintLevel(H->gmres, 0);
    HYPRE_GMRESSetLogging(H->gmres, 0);
    HYPRE_GMRESSetPrecond(H->gmres, (HYPRE_PtrToSolverFcn)precond_solve,
                          (HYPRE_PtrToSolverFcn)precond_setup, (HYPRE_Solver)H);
    HYPRE_Int herr = HYPRE_BoomerAMGSetup(H->amg, pA, pb, px);
    if (!herr)
        herr = HYPRE_ParCSRGMRESSetup(H->gmres, pW, pb, px);
    HYPRE_ClearAllErrors();
    if (herr) {
        hyp_release(H);   /* no half-built preconditioner is ever used */
        return esg_error_set(err, ESG_ENOCONV,
                             "solve: GMRES-AMG: BoomerAMG setup failed (hypre error %d)",
                             (int)herr);
    }
    *t_num = now() - t0;
    return ESG_OK;
}

static esg_status hyp_setup(void *state, const esg_triplets_t *T, double *t_sym,
                               double *t_num, esg_error_t *err)
{
    hyp_t *H = state;
    pthread_mutex_lock(&hypre_lock);
    esg_status st = setup_locked(H, T, t_sym, t_num, err);
    pthread_mutex_unlock(&hypre_lock);
    return st;
}

static esg_status solve_locked(hyp_t *H, double *x, const double *b, double rtol, int *its,
                               esg_error_t *err)
{
    const long n = H->n;
    if (!H->gmres)
        return esg_error_set(err, ESG_EINVAL, "solve: Krylov solve before setup");
    for (long r = 0; r < n; r++)
        H->work[r] = b[r] * (H->w ? H->w[r] : H->rs[r]);   /* W b (E b without weights) */
    if (!H->w)
        esg_pblock_apply(&H->B, b, NULL, H->rs, H->work);   /* GMRES runs on the AMG matrix then */
    HYPRE_ParCSRMatrix pA;
    HYPRE_ParVector pb, px;
    HYPRE_IJVectorSetValues(H->b, (HYPRE_Int)n, H->rows, H->work);
    HYPRE_IJVectorSetValues(H->x, (HYPRE_Int)n, H->rows, x);   /* initial guess */
    HYPRE_IJMatrixGetObject(H->WA ? H->WA : H->A, (void **)&pA);
    HYPRE_IJVectorGetObject(H->b, (void **)&pb);
    HYPRE_IJVectorGetObject(H->x, (void **)&px);
    HYPRE_GMRESSetTol(H->gmres, rtol);
    HYPRE_GMRESSetAbsoluteTol(H->gmres, 0.0);
    HYPRE_ParCSRGMRESSolve(H->gmres, pA, pb, px);
    HYPRE_Int nit = 0;
    double rel = 0;
    HYPRE_GMRESGetNumIterations(H->gmres, &nit);
    HYPRE_GMRESGetFinalRelativeResidualNorm(H->gmres, &rel);
    HYPRE_ClearAllErrors();   /* a non-converged solve sets hypre's error flag */
    if (its)
        *its = (int)nit;
    if (!isfinite(rel) || rel > rtol)
        return esg_error_set(err, ESG_ENOCONV,
                             "solve: GMRES-AMG did not reach the relative residual %.2g in %d "
                             "iterations (%.2g)",
                             rtol, (int)nit, rel);
    HYPRE_IJVectorGetValues(H->x, (HYPRE_Int)n, H->rows, x);
    for (long r = 0; r < n; r++)
        if (!isfinite(x[r]))
            return esg_error_set(err, ESG_ENOCONV, "solve: GMRES-AMG gave a non-finite step");
    return ESG_OK;
}

static esg_status hyp_solve(void *state, double *x, const double *b, double rtol, int *its,
                               esg_error_t *err)
{
    hyp_t *H = state;
    pthread_mutex_lock(&hypre_lock);
    esg_status st = solve_locked(H, x, b, rtol, its, err);
    pthread_mutex_unlock(&hypre_lock);
    return st;
}

static size_t hyp_nnz(const void *state)
{
    const hyp_t *H = state;
    return H->C.rowptr ? (size_t)H->C.rowptr[H->n] : 0;
}

static void hyp_set_scale(void *state, const double *w)
{
    ((hyp_t *)state)->w = w;
}

static void hyp_set_blocks(void *state, const size_t *blk, size_t nblk)
{
    hyp_t *H = state;
    if (H->C.rowptr)
        return;   /* the pattern is built: too late (esg_linsolve.h) */
    H->blk = blk;
    H->nblk = blk ? nblk : 0;
}

static void hyp_set_max_iter(void *state, int max_iter)
{
    hyp_t *H = state;
    H->max_its = max_iter > 0 ? max_iter : MAX_ITS;
}

const esg_lin_ops_t esg_lin_hypre_ops = {
    .name = "krylov",
    .create = hyp_new,
    .destroy = hyp_free,
    .setup = hyp_setup,
    .solve = hyp_solve,
    .nnz = hyp_nnz,
    .set_scale = hyp_set_scale,
    .set_blocks = hyp_set_blocks,
    .set_max_iter = hyp_set_max_iter,
};
