/* esg_linsolve.c: the linear solvers inside Newton. The direct backend:
   UMFPACK's 64-bit dl API, the CSC pattern built once from the triplets
   (the triplet sequence is the same every iteration), the symbolic analysis
   once, AMD ordering, no iterative refinement (Newton does not need it). */
#include "esg_linsolve_impl.h"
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
    const esg_lin_ops_t *ops;   /* backend                                  */
    void *state;                /* its state                                */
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


static void *direct_create(long n, esg_error_t *err)
{
    lin_t *L = calloc(1, sizeof *L);
    if (!L)
        esg_error_set(err, ESG_ENOMEM, "solve: out of memory");
    else
        L->n = n;
    return L;
}

static void direct_destroy(void *state)
{
    lin_free(state);
    free(state);
}

static esg_status direct_setup(void *state, const esg_triplets_t *T, double *t_sym,
                               double *t_num, esg_error_t *err)
{
    lin_t *L = state;
    return lin_factor(L, L->n, T, t_sym, t_num, err);
}

/* the direct solve ignores rtol and reports no iterations */
static esg_status direct_solve(void *state, double *x, const double *b, double rtol, int *its,
                               esg_error_t *err)
{
    (void)rtol;
    if (its)
        *its = 0;
    return lin_solve(state, x, b, err);
}

static size_t direct_nnz(const void *state)
{
    const lin_t *L = state;
    return L->Ap ? (size_t)L->Ap[L->n] : 0;
}

const esg_lin_ops_t esg_lin_direct_ops = {
    .name = "direct",
    .create = direct_create,
    .destroy = direct_destroy,
    .setup = direct_setup,
    .solve = direct_solve,
    .nnz = direct_nnz,
};

/* The backends by esg_linear; NULL where not built in. */
static const esg_lin_ops_t *backend(esg_linear kind)
{
    switch (kind) {
    case ESG_LINEAR_DIRECT:
        return &esg_lin_direct_ops;
#ifdef ESG_WITH_HYPRE
    case ESG_LINEAR_KRYLOV:
        return &esg_lin_hypre_ops;
#endif
#ifdef ESG_WITH_PETSC
    case ESG_LINEAR_PETSC:
        return &esg_lin_petsc_ops;
#endif
    default:
        return NULL;
    }
}

int esg_lin_available(esg_linear kind) { return backend(kind) != NULL; }

esg_status esg_lin_dist_begin(int argc, char **argv, int *rank, int *size, esg_error_t *err)
{
    const esg_lin_ops_t *ops = backend(ESG_LINEAR_PETSC);
    *rank = 0;
    *size = 1;
    if (!ops || !ops->begin)
        return esg_error_set(err, ESG_EINVAL,
                             "PETSc is not built into this program (make PETSC=1)");
    return ops->begin(argc, argv, rank, size, err);
}

void esg_lin_dist_end(void)
{
    const esg_lin_ops_t *ops = backend(ESG_LINEAR_PETSC);
    if (ops && ops->end)
        ops->end();
}

esg_lin_t *esg_lin_new(esg_linear kind, long n, esg_error_t *err)
{
    const esg_lin_ops_t *ops = backend(kind);
    if (!ops) {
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
    L->ops = ops;
    if (!(L->state = ops->create(n, err))) {
        free(L);
        return NULL;
    }
    return L;
}

void esg_lin_destroy(esg_lin_t **self_p)
{
    if (!self_p || !*self_p)
        return;
    esg_lin_t *L = *self_p;
    L->ops->destroy(L->state);
    free(L);
    *self_p = NULL;
}

esg_status esg_lin_setup(esg_lin_t *L, const esg_triplets_t *T, double *t_sym, double *t_num,
                         esg_error_t *err)
{
    return L->ops->setup(L->state, T, t_sym, t_num, err);
}

esg_status esg_lin_solve(esg_lin_t *L, double *x, const double *b, double rtol, int *its,
                         esg_error_t *err)
{
    return L->ops->solve(L->state, x, b, rtol, its, err);
}

size_t esg_lin_nnz(const esg_lin_t *L) { return L->ops->nnz(L->state); }

void esg_lin_set_scale(esg_lin_t *L, const double *w)
{
    if (L->ops->set_scale)
        L->ops->set_scale(L->state, w);
}

void esg_lin_set_blocks(esg_lin_t *L, const size_t *blk, size_t nblk)
{
    if (L->ops->set_blocks)
        L->ops->set_blocks(L->state, blk, nblk);
}

void esg_lin_set_max_iter(esg_lin_t *L, int max_iter)
{
    if (L->ops->set_max_iter)
        L->ops->set_max_iter(L->state, max_iter);
}

int esg_lin_fallbacks(const esg_lin_t *L)
{
    return L && L->ops->fallbacks ? L->ops->fallbacks(L->state) : 0;
}

void esg_lin_comm(const esg_lin_t *L, int *rank, int *size)
{
    *rank = 0;
    *size = 1;
    if (L->ops->comm)
        L->ops->comm(L->state, rank, size);
}

void esg_lin_set_rows(esg_lin_t *L, long lo, long hi)
{
    if (L->ops->set_rows)
        L->ops->set_rows(L->state, lo, hi);
}

void esg_lin_allreduce(const esg_lin_t *L, double *v, int k, int max)
{
    if (L->ops->allreduce)
        L->ops->allreduce(L->state, v, k, max);
}

esg_status esg_lin_allgather(const esg_lin_t *L, double *x, esg_error_t *err)
{
    return L->ops->allgather ? L->ops->allgather(L->state, x, err) : ESG_OK;
}

void esg_lin_set_pairs(esg_lin_t *L, int pairs)
{
    if (L->ops->set_pairs)
        L->ops->set_pairs(L->state, pairs);
}
