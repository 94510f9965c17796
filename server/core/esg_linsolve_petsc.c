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
   (esg_lin_petsc_fallbacks): the caller may treat this backend as a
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
#include "esg_linsolve.h"

#include <math.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <mpi.h>
#include <petscksp.h>

/* The declarations esg_linsolve.c calls (not a public header: only it). */
void *esg_lin_petsc_new(long n, esg_error_t *err);
void esg_lin_petsc_free(void *state);
esg_status esg_lin_petsc_setup(void *state, const esg_triplets_t *T, double *t_sym,
                               double *t_num, esg_error_t *err);
esg_status esg_lin_petsc_solve(void *state, double *x, const double *b, double rtol, int *its,
                               esg_error_t *err);
size_t esg_lin_petsc_nnz(const void *state);
int esg_lin_petsc_fallbacks(const void *state);
void esg_lin_petsc_set_scale(void *state, const double *w);
esg_status esg_lin_petsc_begin(int argc, char **argv, int *rank, int *size, esg_error_t *err);
void esg_lin_petsc_end(void);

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
static int petsc_dist;       /* esg_lin_petsc_begin: solves on PETSC_COMM_WORLD */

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
    size_t nz;               /* triplets in the pattern                       */
    PetscInt *rowptr;        /* [hi-lo+1] local CSR row pointers              */
    PetscInt *colind;        /* [nnz_loc] global columns, sorted within rows  */
    size_t *own;             /* [nown] triplets (then owned diagonals) in rows */
    size_t *map;             /* [nown] -> CSR slot                             */
    size_t nown;             /* owned triplets + hi - lo diagonals             */
    size_t *diag;            /* [hi-lo] CSR slot of a_rr                       */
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

/* PETSc up (under petsc_lock): started here unless esg_lin_petsc_begin or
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

esg_status esg_lin_petsc_begin(int argc, char **argv, int *rank, int *size, esg_error_t *err)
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

void esg_lin_petsc_end(void)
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

void *esg_lin_petsc_new(long n, esg_error_t *err)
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

void esg_lin_petsc_free(void *state)
{
    pet_t *P = state;
    if (!P)
        return;
    pthread_mutex_lock(&petsc_lock);
    pet_release(P);
    pthread_mutex_unlock(&petsc_lock);
    free(P->rowptr);
    free(P->colind);
    free(P->own);
    free(P->map);
    free(P->diag);
    free(P->va);
    free(P->vp);
    free(P->rs);
    free(P);
}

/* The local CSR pattern of the owned rows: the owned triplets plus every
   owned diagonal, columns sorted within rows, duplicates merged. */
static esg_status build_pattern(pet_t *P, const esg_triplets_t *T, esg_error_t *err)
{
    const long n = P->n;
    const PetscInt lo = P->lo, m = P->hi - P->lo;
    esg_status st = ESG_OK;
    size_t nown = (size_t)m, *cnt = NULL, *perm = NULL;
    for (size_t k = 0; k < T->nz; k++) {
        if (T->row[k] < 0 || T->row[k] >= n || T->col[k] < 0 || T->col[k] >= n)
            return esg_error_set(err, ESG_EINVAL, "solve: matrix entry out of range");
        nown += T->row[k] >= lo && T->row[k] < P->hi;
    }
    P->own = malloc(nown * sizeof *P->own);
    P->map = malloc(nown * sizeof *P->map);
    P->diag = malloc(((size_t)m + 1) * sizeof *P->diag);
    P->rowptr = malloc(((size_t)m + 1) * sizeof *P->rowptr);
    P->rs = malloc(((size_t)m + 1) * sizeof *P->rs);
    cnt = calloc((size_t)m + 1, sizeof *cnt);
    perm = malloc(nown * sizeof *perm);
    if (!P->own || !P->map || !P->diag || !P->rowptr || !P->rs || !cnt || !perm) {
        st = esg_error_set(err, ESG_ENOMEM, "solve: out of memory for the matrix");
        goto done;
    }
    /* own[i]: a triplet index (< nz) or nz + local row (its diagonal) */
    size_t q = 0;
    for (size_t k = 0; k < T->nz; k++)
        if (T->row[k] >= lo && T->row[k] < P->hi)
            P->own[q++] = k;
    for (PetscInt r = 0; r < m; r++)
        P->own[q++] = T->nz + (size_t)r;
#define LROW(i) (P->own[i] < T->nz ? T->row[P->own[i]] - lo : (long)(P->own[i] - T->nz))
#define GCOL(i) (P->own[i] < T->nz ? T->col[P->own[i]] : (long)(P->own[i] - T->nz) + lo)
    for (size_t i = 0; i < nown; i++)
        cnt[LROW(i) + 1]++;
    for (PetscInt r = 0; r < m; r++)
        cnt[r + 1] += cnt[r];
    {
        size_t *next = malloc(((size_t)m + 1) * sizeof *next);
        if (!next) {
            st = esg_error_set(err, ESG_ENOMEM, "solve: out of memory for the matrix");
            goto done;
        }
        memcpy(next, cnt, ((size_t)m + 1) * sizeof *next);
        for (size_t i = 0; i < nown; i++)
            perm[next[LROW(i)]++] = i;
        free(next);
    }
    size_t slots = 0;
    for (PetscInt r = 0; r < m; r++) {
        size_t a = cnt[r], e = cnt[r + 1];
        for (size_t i = a + 1; i < e; i++) {   /* insertion sort by column */
            size_t k = perm[i], j = i;
            for (; j > a && GCOL(perm[j - 1]) > GCOL(k); j--)
                perm[j] = perm[j - 1];
            perm[j] = k;
        }
        P->rowptr[r] = (PetscInt)slots;
        for (size_t i = a; i < e; i++) {
            if (i == a || GCOL(perm[i]) != GCOL(perm[i - 1]))
                slots++;
            P->map[perm[i]] = slots - 1;
        }
        if (slots > 0x7fffffff) {
            st = esg_error_set(err, ESG_EINVAL, "solve: too many nonzeros for PETSc");
            goto done;
        }
    }
    P->rowptr[m] = (PetscInt)slots;
    P->colind = malloc((slots + 1) * sizeof *P->colind);
    P->va = malloc((slots + 1) * sizeof *P->va);
    P->vp = malloc((slots + 1) * sizeof *P->vp);
    if (!P->colind || !P->va || !P->vp) {
        st = esg_error_set(err, ESG_ENOMEM, "solve: out of memory for the matrix");
        goto done;
    }
    for (size_t i = 0; i < nown; i++)
        P->colind[P->map[i]] = (PetscInt)GCOL(i);
    for (PetscInt r = 0; r < m; r++)
        P->diag[r] = P->map[nown - (size_t)m + (size_t)r];
#undef LROW
#undef GCOL
    P->nown = nown;
    P->nz = T->nz;
    unsigned long loc = slots, glob = 0;
    MPI_Allreduce(&loc, &glob, 1, MPI_UNSIGNED_LONG, MPI_SUM, P->comm);
    P->nnz = glob;
done:
    free(cnt);
    free(perm);
    return st;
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
    PetscCall(MatMPIAIJSetPreallocationCSR(*A, P->rowptr, P->colind, val));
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
        PetscInt row = P->lo + r, a = P->rowptr[r];
        PetscCall(MatSetValues(A, 1, &row, P->rowptr[r + 1] - a, P->colind + a, val + a,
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
    int first = !P->map;
    *t_sym = 0;
    if (first) {
        if ((st = build_pattern(P, T, err)) != ESG_OK)
            return st;
    } else if (T->nz != P->nz) {
        return esg_error_set(err, ESG_EINVAL, "solve: matrix pattern changed");
    }
    /* values: duplicates summed, then the row scalings */
    const size_t nnz = (size_t)P->rowptr[m];
    memset(P->va, 0, nnz * sizeof *P->va);
    for (size_t i = 0; i < P->nown; i++)
        if (P->own[i] < T->nz)
            P->va[P->map[i]] += T->val[P->own[i]];
    int bad = 0;   /* a zero or non-finite row anywhere stops every rank */
    for (PetscInt r = 0; r < m && !bad; r++) {
        double mx = 0;
        for (PetscInt s = P->rowptr[r]; s < P->rowptr[r + 1]; s++)
            mx = fmax(mx, fabs(P->va[s]));
        if (!(mx > 0) || !isfinite(mx)) {
            bad = mx > 0 ? 2 : 1;
            break;
        }
        const double e = 1.0 / mx, wr = P->w ? P->w[P->lo + r] : e;
        P->rs[r] = wr;
        for (PetscInt s = P->rowptr[r]; s < P->rowptr[r + 1]; s++) {
            P->vp[s] = P->va[s] * e;
            P->va[s] *= wr;
        }
        if (fabs(P->vp[P->diag[r]]) < 1e-8)
            P->vp[P->diag[r]] = 1.0;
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

esg_status esg_lin_petsc_setup(void *state, const esg_triplets_t *T, double *t_sym,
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

esg_status esg_lin_petsc_solve(void *state, double *x, const double *b, double rtol, int *its,
                               esg_error_t *err)
{
    pthread_mutex_lock(&petsc_lock);
    esg_status st = solve_locked(state, x, b, rtol, its, err);
    pthread_mutex_unlock(&petsc_lock);
    return st;
}

int esg_lin_petsc_fallbacks(const void *state)
{
    return ((const pet_t *)state)->fallbacks;
}

size_t esg_lin_petsc_nnz(const void *state)
{
    return ((const pet_t *)state)->nnz;
}

void esg_lin_petsc_set_scale(void *state, const double *w)
{
    ((pet_t *)state)->w = w;
}
