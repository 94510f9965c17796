/* esg_linsolve_petsc.c: the distributed backend of esg_linsolve.h: PETSc's
   KSP on one MatMPIAIJ (block size 2, the system's own global numbering),
   rows split over the MPI ranks in contiguous node ranges.

   Each rank owns rows [lo, hi) (esg_lin_set_rows: Newton's part of the
   system, esg_system_partition; else pairs of rows split evenly), is given
   the triplets of those rows only, and gets back the solution on its rows
   and at its ghost columns (the columns its rows touch outside them: one
   VecScatter, built once); without esg_lin_set_rows every rank gets the
   whole solution (VecScatterCreateToAll). The communicator is
   PETSC_COMM_WORLD after esg_lin_dist_begin (`esgd run` under mpirun),
   else PETSC_COMM_SELF (a daemon worker: PETSc is then started on first
   use, and every PETSc call in the process is serialized by one mutex, as
   PETSc is not thread-safe).

   Solver: GMRES(50), modified Gram-Schmidt, right-preconditioned (its
   residual is the true one,
   so rtol is met in the norm Newton asks for), by default with hypre's
   BoomerAMG through PCHYPRE, set up as the single-process hypre backend
   (esg_linsolve_hypre.c: HMIS, ext+i, P_max 4, strength 0.5, l1-Gauss-
   Seidel, nodal coarsening 4 (aggressive coarsening, which the single-
   process path uses, made GMRES break down on examples/t1 at -n 2), two
   functions from the block size), on the matrix E B^-1 A: the point blocks
   of the intersection nodes inverted (esg_pblock.h), each row divided by
   its largest entry, 1 on a zero diagonal. A shell preconditioner applies
   E B^-1 W^-1 to GMRES' vector and then that V-cycle, so that it is exact
   for the operator W A when the V-cycle is. Any KSP/PC from PETSc's
   options (-ksp_type, -pc_type, -pc_hypre_boomeramg_*, PETSC_OPTIONS)
   replaces these (the shell stays around any other PC; a complete
   factorization, -pc_type lu, works on the operator itself, e.g. MUMPS
   with -pc_factor_mat_solver_type mumps). A preconditioner that fails or a
   solve that misses rtol switches that solver to MUMPS LU on the true
   operator for the rest of its life (pet_fallbacks): the caller may treat
   this backend as a direct solver, with no fallback of its own. The
   operator is W A (W Newton's residual weights, esg_lin_set_scale) or,
   without weights, E A (E: each row divided by its largest entry).

   rtol: a caller that sets row weights is an inexact-Newton driver and its
   rtol is honoured; one that does not treats the backend as a direct
   solver (and passes no meaningful rtol): the solve then goes to
   DIRECT_RTOL. */
#include "esg_csr.h"
#include "esg_linsolve_impl.h"
#include "esg_pblock.h"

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
    int rows_set;            /* esg_lin_set_rows: ghosts only back from solve */
    int bs2;                 /* every rank's rows in pairs: block size 2      */
    int bs1;                 /* the caller's unknowns are not all in pairs    */
    esg_csr_t C;             /* the owned rows' CSR pattern (+ diagonals and  */
                             /* the point blocks' union entries)              */
    const size_t *blk;       /* [2 nblk] borrowed point blocks (set_blocks)   */
    size_t nblk;
    esg_pblock_t B;          /* those in the owned rows (esg_pblock.h)        */
    double *va, *vp;         /* [nnz_loc] operator / preconditioner values    */
    double *rs;              /* [hi-lo] the scaling of the operator's rows    */
    double *e2;              /* [hi-lo] the equilibration of B^-1 A's rows    */
    double *ew;              /* [hi-lo] e2 / rs                               */
    size_t nnz;              /* global nonzeros (sum over ranks)              */
    const double *w;         /* [n] borrowed row weights, or NULL             */
    int exact;               /* the PC is a complete factorization: P = A     */
    int fallbacks;           /* switches to MUMPS LU after a failed PC/solve  */
    Mat A, P;                /* operator; preconditioner matrix (may be A)    */
    Vec b, x, t;             /* rhs, solution, the shell's scaled input       */
    Vec xall;                /* whole x (no esg_lin_set_rows) or ghost values */
    VecScatter toall;        /* x -> xall                                     */
    PetscInt *ghost;         /* [nghost] ghost columns, ascending             */
    PetscInt nghost;
    PC inner;                /* the configured PC inside the shell, or NULL   */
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
    if (P->inner)
        PCDestroy(&P->inner);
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
    if (P->t)
        VecDestroy(&P->t);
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
    esg_pblock_free(&P->B);
    free(P->va);
    free(P->vp);
    free(P->rs);
    free(P->e2);
    free(P->ew);
    free(P->ghost);
    free(P);
}

/* The local CSR pattern of the owned rows (esg_csr.h) with the point
   blocks' union entries, the ghost columns, and the global nonzero count. */
static esg_status build_pattern(pet_t *P, const esg_triplets_t *T, esg_error_t *err)
{
    const size_t m = (size_t)(P->hi - P->lo);
    if (esg_pblock_pattern(&P->B, P->blk, P->nblk, T, P->lo, P->hi) != ESG_OK)
        return esg_error_set(err, ESG_ENOMEM, "solve: out of memory for the matrix");
    esg_status st = esg_csr_build(&P->C, T, P->n, P->lo, P->hi, P->B.xrc, P->B.nx, err);
    if (st != ESG_OK)
        return st;
    esg_pblock_check(&P->B, &P->C);
    const size_t slots = esg_csr_nnz(&P->C);
    P->rs = malloc((m + 1) * sizeof *P->rs);
    P->e2 = malloc((m + 1) * sizeof *P->e2);
    P->ew = malloc((m + 1) * sizeof *P->ew);
    P->va = malloc((slots + 1) * sizeof *P->va);
    P->vp = malloc((slots + 1) * sizeof *P->vp);
    if (!P->rs || !P->e2 || !P->ew || !P->va || !P->vp)
        return esg_error_set(err, ESG_ENOMEM, "solve: out of memory for the matrix");
    if (P->rows_set) {
        /* the ghost columns: every column of the owned rows outside them */
        unsigned char *mark = calloc((size_t)P->n + 1, 1);
        if (!mark)
            return esg_error_set(err, ESG_ENOMEM, "solve: out of memory for the matrix");
        PetscInt ng = 0;
        for (size_t k = 0; k < slots; k++) {
            const int32_t c = P->C.colind[k];
            if ((c < P->lo || c >= P->hi) && !mark[c]) {
                mark[c] = 1;
                ng++;
            }
        }
        P->ghost = malloc(((size_t)ng + 1) * sizeof *P->ghost);
        if (!P->ghost) {
            free(mark);
            return esg_error_set(err, ESG_ENOMEM, "solve: out of memory for the matrix");
        }
        P->nghost = 0;
        for (long c = 0; c < P->n; c++)
            if (mark[c])
                P->ghost[P->nghost++] = (PetscInt)c;
        free(mark);
    }
    unsigned long loc = slots, glob = 0;
    MPI_Allreduce(&loc, &glob, 1, MPI_UNSIGNED_LONG, MPI_SUM, P->comm);
    P->nnz = glob;
    /* block size 2 (BoomerAMG's two functions) when every rank's rows come
       in pairs (a curve side's parameter makes a node's count odd) */
    int odd = (m % 2) != 0 || (P->n % 2) != 0, godd = 0;
    MPI_Allreduce(&odd, &godd, 1, MPI_INT, MPI_MAX, P->comm);
    P->bs2 = !godd && !P->bs1;
    return ESG_OK;
}

/* A MatMPIAIJ of block size 2 on the owned rows, preallocated exactly. */
static PetscErrorCode make_matrix(const pet_t *P, Mat *A, const double *val)
{
    const PetscInt m = P->hi - P->lo;
    PetscFunctionBeginUser;
    PetscCall(MatCreate(P->comm, A));
    PetscCall(MatSetSizes(*A, m, m, (PetscInt)P->n, (PetscInt)P->n));
    if (P->bs2)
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

/* The shell preconditioner: z = PC_inner(E B^-1 D^-1 r), D the operator's
   row scaling (W, or E without weights). */
static PetscErrorCode shell_apply(PC pc, Vec r, Vec z)
{
    pet_t *P;
    const PetscScalar *rv;
    PetscScalar *tv;
    PetscFunctionBeginUser;
    PetscCall(PCShellGetContext(pc, &P));
    PetscCall(VecGetArrayRead(r, &rv));
    PetscCall(VecGetArray(P->t, &tv));
    for (PetscInt i = 0; i < P->hi - P->lo; i++)
        tv[i] = rv[i] * P->ew[i];
    esg_pblock_apply(&P->B, rv, P->rs, P->e2, tv);   /* their rows: E B^-1 D^-1 r */
    PetscCall(VecRestoreArray(P->t, &tv));
    PetscCall(VecRestoreArrayRead(r, &rv));
    PetscCall(PCApply(P->inner, P->t, z));
    PetscFunctionReturn(0);
}

/* An option into PETSc's database unless the user set it. */
static PetscErrorCode option_default(const char *name, const char *value)
{
    PetscBool set = PETSC_FALSE;
    PetscFunctionBeginUser;
    PetscCall(PetscOptionsHasName(NULL, NULL, name, &set));
    if (!set)
        PetscCall(PetscOptionsSetValue(NULL, name, value));
    PetscFunctionReturn(0);
}

/* The solver with its defaults, then PETSc's options over them; any PC
   but a complete factorization goes inside the shell. */
static PetscErrorCode make_ksp(pet_t *P)
{
    PC pc, shell;
    PetscBool exact = PETSC_FALSE;
    static const char *const amg[][2] = {
        {"-pc_hypre_type", "boomeramg"},
        {"-pc_hypre_boomeramg_coarsen_type", "HMIS"},
        {"-pc_hypre_boomeramg_interp_type", "ext+i"},
        {"-pc_hypre_boomeramg_P_max", "4"},
        {"-pc_hypre_boomeramg_strong_threshold", "0.5"},
        {"-pc_hypre_boomeramg_relax_type_all", "l1scaled-SOR/Jacobi"},
        {"-pc_hypre_boomeramg_agg_nl", "0"},
    };
    static int set_once, user_nodal;   /* under petsc_lock */
    PetscFunctionBeginUser;
    if (!set_once) {
        PetscBool un = PETSC_FALSE;
        PetscCall(PetscOptionsHasName(NULL, NULL, "-pc_hypre_boomeramg_nodal_coarsen", &un));
        user_nodal = un == PETSC_TRUE;
        for (size_t k = 0; k < sizeof amg / sizeof amg[0]; k++)
            PetscCall(option_default(amg[k][0], amg[k][1]));
        set_once = 1;
    }
    /* nodal coarsening needs the two functions of block size 2 */
    if (!user_nodal)
        PetscCall(PetscOptionsSetValue(NULL, "-pc_hypre_boomeramg_nodal_coarsen",
                                       P->bs2 ? "4" : "0"));
    PetscCall(KSPCreate(P->comm, &P->ksp));
    PetscCall(KSPSetType(P->ksp, KSPGMRES));
    PetscCall(KSPGMRESSetRestart(P->ksp, KDIM));
    /* modified Gram-Schmidt: with the classical one GMRES broke down on
       examples/t4 (150 iterations; 36 with this) */
    PetscCall(KSPGMRESSetOrthogonalization(P->ksp, KSPGMRESModifiedGramSchmidtOrthogonalization));
    PetscCall(KSPSetPCSide(P->ksp, PC_RIGHT));
    PetscCall(KSPSetInitialGuessNonzero(P->ksp, PETSC_FALSE));
    PetscCall(KSPGetPC(P->ksp, &pc));
    PetscCall(PCSetType(pc, PCHYPRE));
    PetscCall(KSPSetFromOptions(P->ksp));
    PetscCall(PetscObjectTypeCompareAny((PetscObject)pc, &exact, PCLU, PCCHOLESKY, PCREDUNDANT,
                                        PCQR, ""));
    P->exact = exact == PETSC_TRUE;
    if (!P->exact) {
        P->inner = pc;
        PetscCall(PetscObjectReference((PetscObject)pc));
        PetscCall(PCCreate(P->comm, &shell));
        PetscCall(PCSetType(shell, PCSHELL));
        PetscCall(PCShellSetContext(shell, P));
        PetscCall(PCShellSetApply(shell, shell_apply));
        PetscCall(PCShellSetName(shell, "esg point blocks + row scaling"));
        PetscCall(KSPSetPC(P->ksp, shell));
        PetscCall(PCDestroy(&shell));   /* the KSP holds it */
    }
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

/* Operator values W A (E A without weights) and preconditioner values
   E B^-1 A with 1 on zero diagonals; 1: a zero row, 2: a non-finite one. */
static int scale_values(pet_t *P)
{
    const PetscInt m = P->hi - P->lo;
    const int32_t *rp = P->C.rowptr;
    const size_t nnz = esg_csr_nnz(&P->C);
    memcpy(P->vp, P->va, nnz * sizeof *P->vp);
    esg_pblock_invert(&P->B, &P->C, P->vp);
    for (PetscInt r = 0; r < m; r++) {
        double mx = 0, m2 = 0;
        for (int32_t s = rp[r]; s < rp[r + 1]; s++) {
            mx = fmax(mx, fabs(P->va[s]));
            m2 = fmax(m2, fabs(P->vp[s]));
        }
        if (!(mx > 0) || !isfinite(mx) || !(m2 > 0) || !isfinite(m2))
            return mx > 0 && m2 > 0 ? 2 : 1;
        const double e = 1.0 / mx, e2 = 1.0 / m2, wr = P->w ? P->w[P->lo + r] : e;
        P->rs[r] = wr;
        P->e2[r] = e2;
        P->ew[r] = e2 / wr;
        for (int32_t s = rp[r]; s < rp[r + 1]; s++) {
            P->vp[s] *= e2;
            P->va[s] *= wr;
        }
        /* constraint rows (intersection and orthogonal edges) can have no
           diagonal, which smoothers and ILU cannot take */
        if (fabs(P->vp[P->C.diag[r]]) < 1e-8)
            P->vp[P->C.diag[r]] = 1.0;
    }
    return 0;
}

static esg_status setup_locked(pet_t *P, const esg_triplets_t *T, double *t_sym, double *t_num,
                               esg_error_t *err)
{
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
    esg_csr_values(&P->C, T, P->va);   /* duplicates summed, then the scalings */
    int bad = scale_values(P), gbad = 0;   /* a bad row anywhere stops every rank */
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
        TRY(VecDuplicate(P->x, &P->t));
        if (P->rows_set) {
            IS is;
            TRY(VecCreateSeq(PETSC_COMM_SELF, P->nghost, &P->xall));
            TRY(ISCreateGeneral(PETSC_COMM_SELF, P->nghost, P->ghost, PETSC_COPY_VALUES, &is));
            int sc = VecScatterCreate(P->x, is, P->xall, NULL, &P->toall);
            ISDestroy(&is);
            TRY(sc);
        } else {
            TRY(VecScatterCreateToAll(P->x, &P->toall, &P->xall));
        }
        *t_sym = now() - t0;
        t0 = now();
    } else {
        TRY(set_values(P, P->A, P->va));
        if (!P->exact)
            TRY(set_values(P, P->P, P->vp));
    }
    TRY(KSPSetOperators(P->ksp, P->A, P->A));
    int bad_pc = 0;
    /* a failed setup is answered by the switch to LU: PETSc's error
       handler is muted meanwhile */
    PetscPushErrorHandler(PetscIgnoreErrorHandler, NULL);
    if (P->inner && !P->exact) {
        bad_pc = PCSetOperators(P->inner, P->P, P->P) != 0;
        bad_pc = bad_pc || PCSetUp(P->inner) != 0;
    }
    if (!bad_pc)
        bad_pc = KSPSetUp(P->ksp) != 0;
    PetscPopErrorHandler();
    if (bad_pc && !P->exact)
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
    const PetscScalar *xv, *gv;
    int finite = 1;
    TRY(VecGetArrayRead(P->xall, &gv));
    if (P->rows_set) {
        TRY(VecGetArrayRead(P->x, &xv));
        for (PetscInt r = 0; r < m; r++) {
            x[P->lo + r] = xv[r];
            finite &= isfinite(xv[r]) != 0;
        }
        TRY(VecRestoreArrayRead(P->x, &xv));
        for (PetscInt g = 0; g < P->nghost; g++) {
            x[P->ghost[g]] = gv[g];
            finite &= isfinite(gv[g]) != 0;
        }
    } else {
        for (long r = 0; r < P->n; r++) {
            x[r] = gv[r];
            finite &= isfinite(x[r]) != 0;
        }
    }
    TRY(VecRestoreArrayRead(P->xall, &gv));
    int gfin = finite;
    MPI_Allreduce(&finite, &gfin, 1, MPI_INT, MPI_MIN, P->comm);
    if (!gfin)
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

static void pet_set_blocks(void *state, const size_t *blk, size_t nblk)
{
    pet_t *P = state;
    if (P->C.rowptr)
        return;   /* the pattern is built: too late (esg_linsolve.h) */
    P->blk = blk;
    P->nblk = blk ? nblk : 0;
}

static void pet_set_pairs(void *state, int pairs)
{
    ((pet_t *)state)->bs1 = !pairs;
}

static void pet_comm(const void *state, int *rank, int *size)
{
    const pet_t *P = state;
    MPI_Comm_rank(P->comm, rank);
    MPI_Comm_size(P->comm, size);
}

static void pet_set_rows(void *state, long lo, long hi)
{
    pet_t *P = state;
    if (P->C.rowptr || lo < 0 || hi < lo || hi > P->n)
        return;
    P->lo = (PetscInt)lo;
    P->hi = (PetscInt)hi;
    P->rows_set = 1;
}

/* Reduced on rank 0 and broadcast, so that every rank has the same bits
   (an all-reduce may add in different orders on different ranks). */
static void pet_allreduce(const void *state, double *v, int k, int max)
{
    const pet_t *P = state;
    int size = 1;
    MPI_Comm_size(P->comm, &size);
    if (size == 1 || k <= 0)
        return;
    double buf[16];
    for (int a = 0; a < k; a += 16) {
        const int c = k - a < 16 ? k - a : 16;
        MPI_Reduce(v + a, buf, c, MPI_DOUBLE, max ? MPI_MAX : MPI_SUM, 0, P->comm);
        int rank = 0;
        MPI_Comm_rank(P->comm, &rank);
        if (rank == 0)
            memcpy(v + a, buf, (size_t)c * sizeof *buf);
        MPI_Bcast(v + a, c, MPI_DOUBLE, 0, P->comm);
    }
}

static esg_status pet_allgather(const void *state, double *x, esg_error_t *err)
{
    const pet_t *P = state;
    int size = 1;
    MPI_Comm_size(P->comm, &size);
    if (size == 1)
        return ESG_OK;
    int *cnt = malloc(2 * (size_t)size * sizeof *cnt);
    if (!cnt)
        return esg_error_set(err, ESG_ENOMEM, "solve: out of memory");
    int mine[2] = {(int)P->lo, (int)(P->hi - P->lo)};
    MPI_Allgather(mine, 2, MPI_INT, cnt, 2, MPI_INT, P->comm);
    int *displ = malloc((size_t)size * sizeof *displ), *num = malloc((size_t)size * sizeof *num);
    if (!displ || !num) {
        free(cnt);
        free(displ);
        free(num);
        return esg_error_set(err, ESG_ENOMEM, "solve: out of memory");
    }
    for (int r = 0; r < size; r++) {
        displ[r] = cnt[2 * r];
        num[r] = cnt[2 * r + 1];
    }
    MPI_Allgatherv(MPI_IN_PLACE, 0, MPI_DATATYPE_NULL, x, num, displ, MPI_DOUBLE, P->comm);
    free(cnt);
    free(displ);
    free(num);
    return ESG_OK;
}

const esg_lin_ops_t esg_lin_petsc_ops = {
    .name = "petsc",
    .create = pet_new,
    .destroy = pet_free,
    .setup = pet_setup,
    .solve = pet_solve,
    .nnz = pet_nnz,
    .set_scale = pet_set_scale,
    .set_blocks = pet_set_blocks,
    .fallbacks = pet_fallbacks,
    .comm = pet_comm,
    .set_rows = pet_set_rows,
    .set_pairs = pet_set_pairs,
    .allreduce = pet_allreduce,
    .allgather = pet_allgather,
    .begin = pet_begin,
    .end = pet_end,
};
