/* esg_linsolve_petsc.c: the distributed backend of esg_linsolve.h: PETSc's
   KSP on one MatMPIAIJ (block size 2, the system's own global numbering),
   rows split over the MPI ranks in contiguous node ranges.

   The Newton driver runs redundantly on every rank: each assembles the
   whole triplet list (the assembly is serial and deterministic), inserts
   only the rows it owns, and after the solve gathers the whole solution
   (VecScatterCreateToAll), so that every rank takes the identical Newton
   step. Only the linear solve is distributed. The communicator is
   PETSC_COMM_WORLD after esg_lin_dist_begin (`esgd run` under mpirun),
   else PETSC_COMM_SELF (a daemon worker: PETSc is then started on first
   use, and every PETSc call in the process is serialized by one mutex, as
   PETSc is not thread-safe).

   Solver: GMRES(50), right-preconditioned (its residual is the true one,
   so rtol is met in the norm Newton asks for), by default with additive
   Schwarz (one block per rank, overlap 1, ILU(0) inside); any KSP/PC from
   PETSc's options (-ksp_type, -pc_type, PETSC_OPTIONS), e.g. MUMPS LU with
   -pc_type lu -pc_factor_mat_solver_type mumps. A preconditioner that
   fails (ILU(0) meets a zero pivot on the constraint rows of examples/t1,
   even with the patched diagonal) or a solve that misses rtol switches
   that solver to MUMPS LU on the true operator for the rest of its life
   (pet_fallbacks): the caller may treat this backend as a
   direct solver, with no fallback of its own. Scalings as in the hypre
   backend: the operator is W A (W Newton's residual weights,
   esg_lin_set_scale) or, without weights, E A (E: each row divided by its
   largest entry); an incomplete-factorization or multigrid
   preconditioner is built from E A with 1 on the zero diagonals of the
   constraint rows (intersection and orthogonal edges), a complete
   factorization (lu, cholesky, redundant) from the operator itself.

   rtol: a caller that sets row weights is an inexact-Newton driver and its
   rtol is honoured; one that does not treats the backend as a direct
   solver (and passes no meaningful rtol): the solve then goes to
   DIRECT_RTOL. */
#include "esg_csr.h"
#include "esg_linsolve_impl.h"

#include <math.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <mpi.h>
#include <petscksp.h>

/* esg_csr_t's indices go to PETSc as they are */
_Static_assert(sizeof(PetscInt) == sizeof(int32_t), "PETSc built with 32-bit indices");

enum {
    KDIM = 50,          /* GMRES restart                                     */
    MAX_ITS = 1000,     /* iteration limit before the step fails             */
};
static const double DIRECT_RTOL = 1e-12;   /* rtol when used as a direct solver */

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static pthread_mutex_t petsc_lock = PTHREAD_MUTEX_INITIALIZER;
static int petsc_ours;       /* PETSc started on first use (finalized at exit) */
static int petsc_dist;       /* pet_begin: solves on PETSC_COMM_WORLD */

/* An error code from PETSc: to `fail` (single exit). */
#define TRY(call)                                                                          \
    do {                                                                                   \
        if ((call) != 0) {                                                                 \
            what = #call;                                                                  \
            goto fail;                                                                     \
        }                                                                                  \
    } while (0)

typedef struct {
    long n;                  /* order                                         */
    MPI_Comm comm;           /* PETSC_COMM_WORLD or PETSC_COMM_SELF           */
    PetscInt lo, hi;         /* owned rows [lo, hi)                           */
    esg_csr_t C;             /* the owned rows' CSR pattern (+ diagonals)     */
    double *va, *vp;         /* [nnz_loc] operator / preconditioner values     */
    double *rs;              /* [hi-lo] the scaling of the operator's rows     */
    size_t nnz;              /* global nonzeros (sum over ranks)               */
    const double *w;         /* [n] borrowed row weights, or NULL             */
    int exact;               /* the PC is a complete factorization: P = A     */
    int fallbacks;           /* switches to MUMPS LU after a failed PC/solve  */
    Mat A, P;                /* operator; preconditioner matrix (may be A)    */
    Vec b, x, xall;          /* rhs, solution (distributed); xall: whole x    */
    VecScatter toall;        /* x -> xall on every rank                       */
    KSP ksp;
} pet_t;

static void petsc_finish(void)
{
    pthread_mutex_lock(&petsc_lock);
    PetscBool fin = PETSC_FALSE;
    PetscFinalized(&fin);
    if (petsc_ours && !fin)
        PetscFinalize();
    petsc_ours = 0;
    pthread_mutex_unlock(&petsc_lock);
}

/* PETSc up (under petsc_lock): started here unless pet_begin or
   the program did it. MPI first, thread-serialized (hypre may share it). */
static int petsc_up(void)
{
    PetscBool init = PETSC_FALSE;
    PetscInitialized(&init);
    if (init)
        return 1;
    int mpi = 0, provided = 0;
    MPI_Initialized(&mpi);
    if (!mpi && MPI_Init_thread(NULL, NULL, MPI_THREAD_SERIALIZED, &provided) != MPI_SUCCESS)
        return 0;
    if (PetscInitializeNoArguments() != 0)
        return 0;
    if (!petsc_ours) {
        petsc_ours = 1;
        atexit(petsc_finish);
    }
    return 1;
}

static esg_status pet_begin(int argc, char **argv, int *rank, int *size, esg_error_t *err)
{
    pthread_mutex_lock(&petsc_lock);
    esg_status st = ESG_OK;
    PetscBool init = PETSC_FALSE;
    PetscInitialized(&init);
    if (!init) {
        int mpi = 0, provided = 0, *pc = argv ? &argc : NULL;
        char ***pv = argv ? &argv : NULL;
        MPI_Initialized(&mpi);
        if (!mpi && MPI_Init_thread(pc, pv, MPI_THREAD_SERIALIZED, &provided) != MPI_SUCCESS) {
            st = esg_error_set(err, ESG_EINVAL, "PETSc: MPI could not be initialized");
            goto done;
        }
        if (PetscInitialize(pc, pv, NULL, NULL) != 0) {
            st = esg_error_set(err, ESG_EINVAL, "PETSc could not be initialized");
            goto done;
        }
    }
    petsc_dist = 1;
    MPI_Comm_rank(PETSC_COMM_WORLD, rank);
    MPI_Comm_size(PETSC_COMM_WORLD, size);
done:
    pthread_mutex_unlock(&petsc_lock);
    return st;
}

static void pet_end(void)
{
    pthread_mutex_lock(&petsc_lock);
    PetscBool init = PETSC_FALSE, fin = PETSC_FALSE;
    PetscInitialized(&init);
    PetscFinalized(&fin);
    if (init && !fin)
        PetscFinalize();   /* and MPI, which PETSc finalizes when it started it */
    int mfin = 0, minit = 0;
    MPI_Initialized(&minit);
    MPI_Finalized(&mfin);
    if (minit && !mfin)
        MPI_Finalize();
    petsc_dist = 0;
    pthread_mutex_unlock(&petsc_lock);
}

static void *pet_new(long n, esg_error_t *err)
{
    if (n <= 0 || n > 0x7fffffffL) {
        esg_error_set(err, ESG_EINVAL, "solve: %ld unknowns is out of range for PETSc", n);
        return NULL;
    }
    pthread_mutex_lock(&petsc_lock);
    int up = petsc_up();
    pthread_mutex_unlock(&petsc_lock);
    if (!up) {
        esg_error_set(err, ESG_EINVAL, "solve: PETSc could not be initialized");
        return NULL;
    }
    pet_t *P = calloc(1, sizeof *P);
    if (!P) {
        esg_error_set(err, ESG_ENOMEM, "solve: out of memory");
        return NULL;
    }
    P->n = n;
    P->comm = petsc_dist ? PETSC_COMM_WORLD : PETSC_COMM_SELF;
    /* contiguous node ranges: blocks of 2 unknowns split evenly */
    int rank = 0, size = 1;
    MPI_Comm_rank(P->comm, &rank);
    MPI_Comm_size(P->comm, &size);
    const long bs = n % 2 == 0 ? 2 : 1, nb = n / bs;
    P->lo = (PetscInt)(bs * (nb * rank / size));
    P->hi = (PetscInt)(bs * (nb * (rank + 1) / size));
    return P;
}

static void pet_release(pet_t *P)
{
    if (P->ksp)
        KSPDestroy(&P->ksp);
    if (P->P && P->P != P->A)
        MatDestroy(&P->P);
    P->P = NULL;
    if (P->A)
        MatDestroy(&P->A);
    if (P->toall)
        VecScatterDestroy(&P->toall);
    if (P->xall)
        VecDestroy(&P->xall);
    if (P->b)
        VecDestroy(&P->b);
    if (P->x)
        VecDestroy(&P->x);
}

static void pet_free(void *state)
{
    pet_t *P = state;
    if (!P)
        return;
    pthread_mutex_lock(&petsc_lock);
    pet_release(P);
    pthread_mutex_unlock(&petsc_lock);
    esg_csr_free(&P->C);
    free(P->va);
    free(P->vp);
    free(P->rs);
    free(P);
}

/* The local CSR pattern of the owned rows (esg_csr.h) and the global
   nonzero count. */
static esg_status build_pattern(pet_t *P, const esg_triplets_t *T, esg_error_t *err)
{
    const size_t m = (size_t)(P->hi - P->lo);
    esg_status st = esg_csr_build(&P->C, T, P->n, P->lo, P->hi, NULL, 0, err);
    if (st != ESG_OK)
        return st;
    const size_t slots = esg_csr_nnz(&P->C);
    P->rs = malloc((m + 1) * sizeof *P->rs);
    P->va = malloc((slots + 1) * sizeof *P->va);
    P->vp = malloc((slots + 1) * sizeof *P->vp);
    if (!P->rs || !P->va || !P->vp)
        return esg_error_set(err, ESG_ENOMEM, "solve: out of memory for the matrix");
    unsigned long loc = slots, glob = 0;
    MPI_Allreduce(&loc, &glob, 1, MPI_UNSIGNED_LONG, MPI_SUM, P->comm);
    P->nnz = glob;
    return ESG_OK;
}

/* A MatMPIAIJ of block size 2 on the owned rows, preallocated exactly. */
static PetscErrorCode make_matrix(const pet_t *P, Mat *A, const double *val)
{
    const PetscInt m = P->hi - P->lo;
    PetscFunctionBeginUser;
    PetscCall(MatCreate(P->comm, A));
    PetscCall(MatSetSizes(*A, m, m, (PetscInt)P->n, (PetscInt)P->n));
    if (P->n % 2 == 0)
        PetscCall(MatSetBlockSize(*A, 2));
    PetscCall(MatSetType(*A, MATMPIAIJ));
    PetscCall(MatMPIAIJSetPreallocationCSR(*A, P->C.rowptr, P->C.colind, val));
    PetscCall(MatSetOption(*A, MAT_NO_OFF_PROC_ENTRIES, PETSC_TRUE));
    PetscCall(MatSetOption(*A, MAT_NEW_NONZERO_LOCATION_ERR, PETSC_TRUE));
    PetscFunctionReturn(0);
}

/* New values into an assembled matrix of the same pattern. */
static PetscErrorCode set_values(const pet_t *P, Mat A, const double *val)
{
    const PetscInt m = P->hi - P->lo;
    PetscFunctionBeginUser;
    for (PetscInt r = 0; r < m; r++) {
        PetscInt row = P->lo + r, a = P->C.rowptr[r];
        PetscCall(MatSetValues(A, 1, &row, P->C.rowptr[r + 1] - a, P->C.colind + a, val + a,
                               INSERT_VALUES));
    }
    PetscCall(MatAssemblyBegin(A, MAT_FINAL_ASSEMBLY));
    PetscCall(MatAssemblyEnd(A, MAT_FINAL_ASSEMBLY));
    PetscFunctionReturn(0);
}

/* The solver with its defaults, then PETSc's options over them. */
static PetscErrorCode make_ksp(pet_t *P)
{
    PC pc;
    PetscBool exact = PETSC_FALSE;
    PetscFunctionBeginUser;
    PetscCall(KSPCreate(P->comm, &P->ksp));
    PetscCall(KSPSetType(P->ksp, KSPGMRES));
    PetscCall(KSPGMRESSetRestart(P->ksp, KDIM));
    PetscCall(KSPSetPCSide(P->ksp, PC_RIGHT));
    PetscCall(KSPSetInitialGuessNonzero(P->ksp, PETSC_FALSE));
    PetscCall(KSPGetPC(P->ksp, &pc));
    PetscCall(PCSetType(pc, PCASM));
    PetscCall(PCASMSetOverlap(pc, 1));
    PetscCall(KSPSetFromOptions(P->ksp));
    PetscCall(PetscObjectTypeCompareAny((PetscObject)pc, &exact, PCLU, PCCHOLESKY, PCREDUNDANT,
                                        PCQR, ""));
    P->exact = exact == PETSC_TRUE;
    PetscFunctionReturn(0);
}

/* The robust preconditioner: LU (MUMPS, distributed) of the operator. */
static PetscErrorCode to_lu(pet_t *P)
{
    PC pc;
    PetscFunctionBeginUser;
    PetscCall(KSPGetPC(P->ksp, &pc));
    PetscCall(PCSetType(pc, PCLU));
#if defined(PETSC_HAVE_MUMPS)
    PetscCall(PCFactorSetMatSolverType(pc, MATSOLVERMUMPS));
#elif defined(PETSC_HAVE_SUPERLU_DIST)
    PetscCall(PCFactorSetMatSolverType(pc, MATSOLVERSUPERLU_DIST));
#endif
    if (P->P && P->P != P->A)
        PetscCall(MatDestroy(&P->P));
    P->P = P->A;
    P->exact = 1;
    P->fallbacks++;
    PetscCall(KSPSetOperators(P->ksp, P->A, P->P));
    PetscCall(KSPSetUp(P->ksp));
    PetscFunctionReturn(0);
}

static esg_status setup_locked(pet_t *P, const esg_triplets_t *T, double *t_sym, double *t_num,
                               esg_error_t *err)
{
    const PetscInt m = P->hi - P->lo;
    const char *what = NULL;
    double t0 = now();
    esg_status st;
    int first = !P->C.rowptr;
    *t_sym = 0;
    if (first) {
        if ((st = build_pattern(P, T, err)) != ESG_OK)
            return st;
    } else if (T->nz != P->C.nz) {
        return esg_error_set(err, ESG_EINVAL, "solve: matrix pattern changed");
    }
    /* values: duplicates summed, then the row scalings */
    esg_csr_values(&P->C, T, P->va);
    int bad = 0;   /* a zero or non-finite row anywhere stops every rank */
    for (PetscInt r = 0; r < m && !bad; r++) {
        double mx = 0;
        for (PetscInt s = P->C.rowptr[r]; s < P->C.rowptr[r + 1]; s++)
            mx = fmax(mx, fabs(P->va[s]));
        if (!(mx > 0) || !isfinite(mx)) {
            bad = mx > 0 ? 2 : 1;
            break;
        }
        const double e = 1.0 / mx, wr = P->w ? P->w[P->lo + r] : e;
        P->rs[r] = wr;
        for (PetscInt s = P->C.rowptr[r]; s < P->C.rowptr[r + 1]; s++) {
            P->vp[s] = P->va[s] * e;
            P->va[s] *= wr;
        }
        if (fabs(P->vp[P->C.diag[r]]) < 1e-8)
            P->vp[P->C.diag[r]] = 1.0;
    }
    int gbad = 0;
    MPI_Allreduce(&bad, &gbad, 1, MPI_INT, MPI_MAX, P->comm);
    if (gbad)
        return esg_error_set(err, gbad == 2 ? ESG_EINVAL : ESG_ESINGULAR,
                             "solve: a row of the Newton matrix is %s",
                             gbad == 2 ? "not finite" : "zero");
    if (first) {
        TRY(make_ksp(P));
        TRY(make_matrix(P, &P->A, P->va));
        if (P->exact)
            P->P = P->A;
        else
            TRY(make_matrix(P, &P->P, P->vp));
        TRY(MatCreateVecs(P->A, &P->x, &P->b));
        TRY(VecScatterCreateToAll(P->x, &P->toall, &P->xall));
        *t_sym = now() - t0;
        t0 = now();
    } else {
        TRY(set_values(P, P->A, P->va));
        if (!P->exact)
            TRY(set_values(P, P->P, P->vp));
    }
    TRY(KSPSetOperators(P->ksp, P->A, P->P));
    if (KSPSetUp(P->ksp) != 0 && !P->exact)
        TRY(to_lu(P));
    *t_num = now() - t0;
    return ESG_OK;
fail:
    return esg_error_set(err, ESG_ENOCONV, "solve: PETSc: %s failed", what);
}

static esg_status pet_setup(void *state, const esg_triplets_t *T, double *t_sym,
                               double *t_num, esg_error_t *err)
{
    pthread_mutex_lock(&petsc_lock);
    esg_status st = setup_locked(state, T, t_sym, t_num, err);
    pthread_mutex_unlock(&petsc_lock);
    return st;
}

static esg_status solve_locked(pet_t *P, double *x, const double *b, double rtol, int *its,
                               esg_error_t *err)
{
    const PetscInt m = P->hi - P->lo;
    const char *what = NULL;
    if (!P->ksp)
        return esg_error_set(err, ESG_EINVAL, "solve: PETSc solve before setup");
    if (!P->w || !(rtol > 0))
        rtol = DIRECT_RTOL;   /* a caller that treats this as a direct solver */
    PetscScalar *bv;
    TRY(VecGetArray(P->b, &bv));
    for (PetscInt r = 0; r < m; r++)
        bv[r] = b[P->lo + r] * P->rs[r];   /* W b (E b without weights) */
    TRY(VecRestoreArray(P->b, &bv));
    TRY(KSPSetTolerances(P->ksp, rtol, 0.0, PETSC_DEFAULT, MAX_ITS));
    KSPConvergedReason reason;
    PetscInt nit = 0, total = 0;
    PetscReal rnorm = 0;
    for (;;) {   /* the configured PC, then (once) LU if it failed */
        TRY(KSPSolve(P->ksp, P->b, P->x));
        TRY(KSPGetConvergedReason(P->ksp, &reason));
        TRY(KSPGetIterationNumber(P->ksp, &nit));
        TRY(KSPGetResidualNorm(P->ksp, &rnorm));
        total += nit;
        if (reason >= 0 || P->exact)
            break;
        TRY(to_lu(P));
    }
    if (its)
        *its = (int)total;
    if (reason < 0)
        return esg_error_set(err, ESG_ENOCONV,
                             "solve: PETSc KSP did not reach the relative residual %.2g in %d "
                             "iterations (%s, residual %.2g)",
                             rtol, (int)nit, KSPConvergedReasons[reason], (double)rnorm);
    TRY(VecScatterBegin(P->toall, P->x, P->xall, INSERT_VALUES, SCATTER_FORWARD));
    TRY(VecScatterEnd(P->toall, P->x, P->xall, INSERT_VALUES, SCATTER_FORWARD));
    const PetscScalar *xv;
    TRY(VecGetArrayRead(P->xall, &xv));
    int finite = 1;
    for (long r = 0; r < P->n; r++) {
        x[r] = xv[r];
        finite &= isfinite(x[r]) != 0;
    }
    TRY(VecRestoreArrayRead(P->xall, &xv));
    if (!finite)
        return esg_error_set(err, ESG_ENOCONV, "solve: PETSc KSP gave a non-finite step");
    return ESG_OK;
fail:
    return esg_error_set(err, ESG_ENOCONV, "solve: PETSc: %s failed", what);
}

static esg_status pet_solve(void *state, double *x, const double *b, double rtol, int *its,
                               esg_error_t *err)
{
    pthread_mutex_lock(&petsc_lock);
    esg_status st = solve_locked(state, x, b, rtol, its, err);
    pthread_mutex_unlock(&petsc_lock);
    return st;
}

static int pet_fallbacks(const void *state)
{
    return ((const pet_t *)state)->fallbacks;
}

static size_t pet_nnz(const void *state)
{
    return ((const pet_t *)state)->nnz;
}

static void pet_set_scale(void *state, const double *w)
{
    ((pet_t *)state)->w = w;
}

const esg_lin_ops_t esg_lin_petsc_ops = {
    .name = "petsc",
    .create = pet_new,
    .destroy = pet_free,
    .setup = pet_setup,
    .solve = pet_solve,
    .nnz = pet_nnz,
    .set_scale = pet_set_scale,
    .fallbacks = pet_fallbacks,
    .begin = pet_begin,
    .end = pet_end,
};
