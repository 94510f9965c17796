/* esg_linsolve.c: the linear solvers inside Newton. The direct backend:
   UMFPACK's 64-bit dl API, the CSC pattern built once from the triplets
   (the triplet sequence is the same every iteration), the symbolic analysis
   once, AMD ordering, no iterative refinement (Newton does not need it). */
#include "esg_linsolve.h"
#include "esg_mem.h"

#include <pthread.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <umfpack.h>

/* OpenBLAS (linked explicitly, see the Makefile). */
void openblas_set_num_threads(int num_threads);

/* One BLAS thread unless OPENBLAS_NUM_THREADS says otherwise: the daemon
   runs solves side by side in its workers, and on T2 129x65 two BLAS threads
   gained nothing measurable on this 2-core machine (bench_t2, side by side). */
static pthread_once_t blas_once = PTHREAD_ONCE_INIT;
static void blas_threads(void)
{
    if (!getenv("OPENBLAS_NUM_THREADS"))
        openblas_set_num_threads(1);
}

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* The sparse direct solver: CSC pattern built once from the triplets (the
   triplet sequence is the same every iteration), symbolic analysis once. */
typedef struct {
    long n;              /* order                                       */
    long *Ap, *Ai;       /* [n+1], [nnz] column pointers, row indices    */
    double *Ax;          /* [nnz] values                                 */
    long *Map;           /* [nz] triplet -> CSC slot                     */
    size_t nz;           /* triplets in the pattern                      */
    void *Symbolic, *Numeric;
    double Control[UMFPACK_CONTROL], Info[UMFPACK_INFO];
} lin_t;

struct esg_lin {
    esg_linear kind;     /* backend                                      */
    lin_t direct;        /* ESG_LINEAR_DIRECT                            */
    void *iter;          /* an iterative backend's state (esg_lin_*_iter) */
};

static void lin_free(lin_t *L)
{
    if (L->Symbolic)
        umfpack_dl_free_symbolic(&L->Symbolic);
    if (L->Numeric)
        umfpack_dl_free_numeric(&L->Numeric);
    esg_mem_free(L->Ap);
    esg_mem_free(L->Ai);
    esg_mem_free(L->Ax);
    esg_mem_free(L->Map);
    memset(L, 0, sizeof *L);
}

/* Factor the Jacobian given as triplets; the first call builds the pattern
   and runs the symbolic analysis (timed separately). */
static esg_status lin_factor(lin_t *L, long n, const esg_triplets_t *T, double *t_sym,
                             double *t_num, esg_error_t *err)
{
    double t0 = now();
    *t_sym = 0;
    if (!L->Ap) {
        L->n = n;
        L->nz = T->nz;
        L->Ap = esg_mem_calloc((size_t)n + 1, sizeof *L->Ap);
        L->Ai = esg_mem_calloc(T->nz, sizeof *L->Ai);
        L->Ax = esg_mem_calloc(T->nz, sizeof *L->Ax);
        L->Map = esg_mem_calloc(T->nz, sizeof *L->Map);
        if (!L->Ap || !L->Ai || !L->Ax || !L->Map)
            return esg_error_set(err, ESG_ENOMEM, "solve: out of memory for the matrix");
        /* UMFPACK's dl API takes 64-bit triplet indices: widened once,
           for the pattern (the system keeps 32-bit ones, to save memory) */
        long *ti = esg_mem_calloc(T->nz, sizeof *ti), *tj = esg_mem_calloc(T->nz, sizeof *tj);
        if (!ti || !tj) {
            esg_mem_free(ti);
            esg_mem_free(tj);
            return esg_error_set(err, ESG_ENOMEM, "solve: out of memory for the matrix");
        }
        for (size_t k = 0; k < T->nz; k++) {
            ti[k] = T->row[k];
            tj[k] = T->col[k];
        }
        long st = umfpack_dl_triplet_to_col(n, n, (long)T->nz, ti, tj, T->val, L->Ap, L->Ai,
                                            L->Ax, L->Map);
        esg_mem_free(ti);
        esg_mem_free(tj);
        if (st != UMFPACK_OK)
            return esg_error_set(err, ESG_EINVAL, "solve: matrix assembly failed (UMFPACK %ld)",
                                 st);
        umfpack_dl_defaults(L->Control);
        L->Control[UMFPACK_IRSTEP] = 0;   /* Newton needs no iterative refinement */
        L->Control[UMFPACK_ORDERING] = UMFPACK_ORDERING_AMD;
        st = umfpack_dl_symbolic(n, n, L->Ap, L->Ai, L->Ax, &L->Symbolic, L->Control, L->Info);
        if (st != UMFPACK_OK)
            return esg_error_set(err, st == UMFPACK_ERROR_out_of_memory ? ESG_ENOMEM : ESG_EINVAL,
                                 "solve: symbolic analysis failed (UMFPACK %ld)", st);
        *t_sym = now() - t0;
        t0 = now();
    } else {
        if (T->nz != L->nz)
            return esg_error_set(err, ESG_EINVAL, "solve: matrix pattern changed");
        long nnz = L->Ap[L->n];
        memset(L->Ax, 0, (size_t)nnz * sizeof *L->Ax);
        for (size_t k = 0; k < T->nz; k++)
            L->Ax[L->Map[k]] += T->val[k];   /* Ax = sum of duplicate triplets */
    }
    if (L->Numeric)
        umfpack_dl_free_numeric(&L->Numeric);
    long st = umfpack_dl_numeric(L->Ap, L->Ai, L->Ax, L->Symbolic, &L->Numeric, L->Control,
                                 L->Info);
    *t_num = now() - t0;
    if (st == UMFPACK_WARNING_singular_matrix)
        return esg_error_set(err, ESG_ESINGULAR,
                             "solve: the Newton matrix is singular (a degenerate or folded "
                             "grid, or an edge that does not constrain its nodes)");
    if (st != UMFPACK_OK)
        return esg_error_set(err, st == UMFPACK_ERROR_out_of_memory ? ESG_ENOMEM : ESG_EINVAL,
                             "solve: numeric factorization failed (UMFPACK %ld)", st);
    return ESG_OK;
}

/* x = A \ b */
static esg_status lin_solve(lin_t *L, double *x, const double *b, esg_error_t *err)
{
    long st = umfpack_dl_solve(UMFPACK_A, L->Ap, L->Ai, L->Ax, x, b, L->Numeric, L->Control,
                               L->Info);
    if (st != UMFPACK_OK)
        return esg_error_set(err, ESG_ESINGULAR, "solve: triangular solve failed (UMFPACK %ld)",
                             st);
    return ESG_OK;
}


#ifdef ESG_WITH_HYPRE
/* The iterative backend (esg_linsolve_hypre.c). */
void *esg_lin_hypre_new(long n, esg_error_t *err);
void esg_lin_hypre_free(void *state);
esg_status esg_lin_hypre_setup(void *state, const esg_triplets_t *T, double *t_sym,
                               double *t_num, esg_error_t *err);
esg_status esg_lin_hypre_solve(void *state, double *x, const double *b, double rtol, int *its,
                               esg_error_t *err);
size_t esg_lin_hypre_nnz(const void *state);
void esg_lin_hypre_set_scale(void *state, const double *w);
void esg_lin_hypre_set_blocks(void *state, const size_t *blk, size_t nblk);
void esg_lin_hypre_set_max_iter(void *state, int max_iter);
#endif

#ifdef ESG_WITH_PETSC
/* The distributed backend (esg_linsolve_petsc.c). */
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
#endif

int esg_lin_available(esg_linear kind)
{
    if (kind == ESG_LINEAR_DIRECT)
        return 1;
#ifdef ESG_WITH_HYPRE
    if (kind == ESG_LINEAR_KRYLOV)
        return 1;
#endif
#ifdef ESG_WITH_PETSC
    if (kind == ESG_LINEAR_PETSC)
        return 1;
#endif
    return 0;
}

esg_status esg_lin_dist_begin(int argc, char **argv, int *rank, int *size, esg_error_t *err)
{
#ifdef ESG_WITH_PETSC
    return esg_lin_petsc_begin(argc, argv, rank, size, err);
#else
    (void)argc, (void)argv;
    *rank = 0;
    *size = 1;
    return esg_error_set(err, ESG_EINVAL, "PETSc is not built into this program (make PETSC=1)");
#endif
}

void esg_lin_dist_end(void)
{
#ifdef ESG_WITH_PETSC
    esg_lin_petsc_end();
#endif
}

esg_lin_t *esg_lin_new(esg_linear kind, long n, esg_error_t *err)
{
    if (!esg_lin_available(kind)) {
        esg_error_set(err, ESG_EINVAL,
                      "solve: linear solver %d is not built into this program", (int)kind);
        return NULL;
    }
    pthread_once(&blas_once, blas_threads);
    esg_mem_use_for_suitesparse(); /* the factors on huge pages (esg_mem.h) */
    esg_lin_t *L = calloc(1, sizeof *L);
    if (!L) {
        esg_error_set(err, ESG_ENOMEM, "solve: out of memory");
        return NULL;
    }
    L->kind = kind;
    L->direct.n = n;
#ifdef ESG_WITH_HYPRE
    if (kind == ESG_LINEAR_KRYLOV && !(L->iter = esg_lin_hypre_new(n, err))) {
        free(L);
        return NULL;
    }
#endif
#ifdef ESG_WITH_PETSC
    if (kind == ESG_LINEAR_PETSC && !(L->iter = esg_lin_petsc_new(n, err))) {
        free(L);
        return NULL;
    }
#endif
    return L;
}

void esg_lin_destroy(esg_lin_t **self_p)
{
    if (!self_p || !*self_p)
        return;
    esg_lin_t *L = *self_p;
    lin_free(&L->direct);
#ifdef ESG_WITH_HYPRE
    if (L->iter && L->kind == ESG_LINEAR_KRYLOV)
        esg_lin_hypre_free(L->iter);
#endif
#ifdef ESG_WITH_PETSC
    if (L->iter && L->kind == ESG_LINEAR_PETSC)
        esg_lin_petsc_free(L->iter);
#endif
    free(L);
    *self_p = NULL;
}

esg_status esg_lin_setup(esg_lin_t *L, const esg_triplets_t *T, double *t_sym, double *t_num,
                         esg_error_t *err)
{
#ifdef ESG_WITH_HYPRE
    if (L->kind == ESG_LINEAR_KRYLOV)
        return esg_lin_hypre_setup(L->iter, T, t_sym, t_num, err);
#endif
#ifdef ESG_WITH_PETSC
    if (L->kind == ESG_LINEAR_PETSC)
        return esg_lin_petsc_setup(L->iter, T, t_sym, t_num, err);
#endif
    return lin_factor(&L->direct, L->direct.n, T, t_sym, t_num, err);
}

esg_status esg_lin_solve(esg_lin_t *L, double *x, const double *b, double rtol, int *its,
                         esg_error_t *err)
{
#ifdef ESG_WITH_HYPRE
    if (L->kind == ESG_LINEAR_KRYLOV)
        return esg_lin_hypre_solve(L->iter, x, b, rtol, its, err);
#endif
#ifdef ESG_WITH_PETSC
    if (L->kind == ESG_LINEAR_PETSC)
        return esg_lin_petsc_solve(L->iter, x, b, rtol, its, err);
#endif
    (void)rtol;
    if (its)
        *its = 0;
    return lin_solve(&L->direct, x, b, err);
}

size_t esg_lin_nnz(const esg_lin_t *L)
{
#ifdef ESG_WITH_HYPRE
    if (L->kind == ESG_LINEAR_KRYLOV)
        return esg_lin_hypre_nnz(L->iter);
#endif
#ifdef ESG_WITH_PETSC
    if (L->kind == ESG_LINEAR_PETSC)
        return esg_lin_petsc_nnz(L->iter);
#endif
    return L->direct.Ap ? (size_t)L->direct.Ap[L->direct.n] : 0;
}

void esg_lin_set_scale(esg_lin_t *L, const double *w)
{
#ifdef ESG_WITH_HYPRE
    if (L->kind == ESG_LINEAR_KRYLOV)
        esg_lin_hypre_set_scale(L->iter, w);
#endif
#ifdef ESG_WITH_PETSC
    if (L->kind == ESG_LINEAR_PETSC)
        esg_lin_petsc_set_scale(L->iter, w);
#endif
    (void)L;
    (void)w;
}

void esg_lin_set_blocks(esg_lin_t *L, const size_t *blk, size_t nblk)
{
#ifdef ESG_WITH_HYPRE
    if (L->kind == ESG_LINEAR_KRYLOV)
        esg_lin_hypre_set_blocks(L->iter, blk, nblk);
#endif
    (void)L;
    (void)blk;
    (void)nblk;
}

void esg_lin_set_max_iter(esg_lin_t *L, int max_iter)
{
#ifdef ESG_WITH_HYPRE
    if (L->kind == ESG_LINEAR_KRYLOV)
        esg_lin_hypre_set_max_iter(L->iter, max_iter);
#endif
    (void)L;
    (void)max_iter;
}

int esg_lin_fallbacks(const esg_lin_t *L)
{
#ifdef ESG_WITH_PETSC
    if (L && L->kind == ESG_LINEAR_PETSC)
        return esg_lin_petsc_fallbacks(L->iter);
#endif
    (void)L;
    return 0;
}
