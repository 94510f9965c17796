/* test_krylov.c: the linear-solver paths inside Newton (issue 7): direct,
   direct with grid sequencing, Krylov-AMG (hypre GMRES + BoomerAMG) with and
   without sequencing give the same grid to 1e-9 on T2, T3, T5 and the split
   saddle; every example case converges with each backend to the same grid
   (T4, which has several solutions, excepted) and without falling back to
   direct; a Krylov step that fails is redone directly and counted; GMRES
   that cannot meet its tolerance says so instead of returning a bad step. */
#include "esg_builtin.h"
#include "esg_case.h"
#include "esg_csr.h"
#include "esg_linsolve.h"
#include "esg_patch.h"
#include "esg_quality.h"
#include "esg_solve.h"

#include <check.h>
#include <glob.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* OpenMPI (under hypre) keeps allocations past MPI_Finalize and is built
   without frame pointers: LeakSanitizer needs the slow unwinder to see
   whose they are, and these suppressions (this binary only). */
const char *__asan_default_options(void);
const char *__lsan_default_suppressions(void);
const char *__asan_default_options(void) { return "fast_unwind_on_malloc=0"; }
const char *__lsan_default_suppressions(void)
{
    return "leak:libopen-pal\nleak:libopen-rte\nleak:libmpi\nleak:libpmix\nleak:libhwloc\n"
           "leak:libevent\nleak:mca_\nleak:libHYPRE\n";
}

enum { DIRECT, DIRECT_SEQ, KRYLOV, KRYLOV_SEQ, NPATH };
static const char *const path_name[NPATH] = {"direct", "direct+seq", "krylov", "krylov+seq"};

static void set_path(esg_solve_opts_t *opt, int path)
{
    opt->chord = 0;
    opt->sequencing = path == DIRECT_SEQ || path == KRYLOV_SEQ;
    opt->linear = path >= KRYLOV ? ESG_LINEAR_KRYLOV : ESG_LINEAR_DIRECT;
}

static esg_surface_t *builtin(const char *name, const esg_param_t *par, size_t np)
{
    esg_error_t err = {0};
    esg_surface_t *s = NULL;
    ck_assert_msg(esg_builtin_new(name, NULL, par, np, &s, &err) == ESG_OK, "%s", err.msg);
    return s;
}

static esg_edge_t uline(double c) { return (esg_edge_t){.kind = ESG_EDGE_ULINE, .value = c}; }
static esg_edge_t vline(double d) { return (esg_edge_t){.kind = ESG_EDGE_VLINE, .value = d}; }

/* A parameter-line patch; automatic control when C > 0. TFI not done. */
static esg_patch_t *make_patch(const char *name, const esg_surface_t *s, int I, int J, double u0,
                               double u1, double v0, double v1, double C, double a)
{
    esg_error_t err = {0};
    esg_patch_t *p = esg_patch_new(name, s, I, J, &err);
    ck_assert_msg(p, "%s", err.msg);
    p->edge[ESG_IMIN] = uline(u0), p->edge[ESG_IMAX] = uline(u1);
    p->edge[ESG_JMIN] = vline(v0), p->edge[ESG_JMAX] = vline(v1);
    if (C > 0)
        p->autoctl = (esg_autoctl_t){1, C, a, C, a};
    return p;
}

/* One test problem: its blocks and shared edges, rebuilt for every path. */
typedef struct {
    esg_patch_t *b[4];
    esg_shared_t sh[4];
    size_t np, nsh;
} problem_t;

static void make_problem(int which, const esg_surface_t *s, problem_t *P)
{
    memset(P, 0, sizeof *P);
    P->np = 1;
    switch (which) {
    case 0: /* T2: unswept wing, f = g = 1 */
        P->b[0] = make_patch("t2", s, 65, 33, 0.1, 1, 0, 1, 0, 0);
        break;
    case 1: /* T3: swept wing, automatic control C = 0.2, a = 0.5 */
        P->b[0] = make_patch("t3", s, 33, 17, 0.1, 1, 0, 1, 0.2, 0.5);
        break;
    case 2: /* T5: monkey saddle 27x27, automatic control */
        P->b[0] = make_patch("t5", s, 27, 27, -1, 1, -1, 1, 0.2, 0.5);
        break;
    default: /* the split saddle: 2x2 floating blocks (test_multiblock) */
        P->np = P->nsh = 4;
        P->b[0] = make_patch("A", s, 14, 14, -1, 0, -1, 0, 0, 0);
        P->b[1] = make_patch("B", s, 14, 14, 1, 0, 0, -1, 0, 0);
        P->b[2] = make_patch("C", s, 14, 14, -1, 0, 0, 1, 0, 0);
        P->b[3] = make_patch("D", s, 14, 14, 0, 0, 0, 0, 0, 0);
        P->b[3]->edge[ESG_IMIN] = vline(0), P->b[3]->edge[ESG_IMAX] = vline(1);
        P->b[3]->edge[ESG_JMIN] = uline(0), P->b[3]->edge[ESG_JMAX] = uline(1);
        P->sh[0] = (esg_shared_t){0, ESG_IMAX, 1, ESG_IMAX, 1, 0.5, 0.5, ESG_SHARE_FLOATING};
        P->sh[1] = (esg_shared_t){2, ESG_IMAX, 3, ESG_JMIN, 0, 0.5, 0.5, ESG_SHARE_FLOATING};
        P->sh[2] = (esg_shared_t){0, ESG_JMAX, 2, ESG_JMIN, 0, 0.5, 0.5, ESG_SHARE_FLOATING};
        P->sh[3] = (esg_shared_t){1, ESG_JMIN, 3, ESG_IMIN, 1, 0.5, 0.5, ESG_SHARE_FLOATING};
        break;
    }
    esg_error_t err = {0};
    for (size_t q = 0; q < P->np; q++)
        ck_assert_msg(esg_patch_init_tfi(P->b[q], &err) == ESG_OK, "%s", err.msg);
}

static void free_problem(problem_t *P)
{
    for (size_t q = 0; q < P->np; q++)
        esg_patch_destroy(&P->b[q]);
}

/* Every path gives the exact-Newton grid to 1e-9; the Krylov paths use
   Krylov (iterations counted, no fallback), the sequencing paths more than
   one level where the problem can be coarsened. */
START_TEST(paths_agree)
{
    static const char *const label[4] = {"T2 wing 65x33", "T3 swept wing 33x17 auto",
                                         "T5 monkey saddle 27x27 auto", "split saddle 4x14x14"};
    esg_param_t t3par[] = {{"sweep", 1}, {"p", 2}, {"t", 0.12}, {"span", 2}};
    ck_assert(esg_lin_available(ESG_LINEAR_KRYLOV));
    for (int c = 0; c < 4; c++) {
        esg_surface_t *s = c == 0   ? builtin("wing_p1", NULL, 0)
                           : c == 1 ? builtin("wing_p1", t3par, 4)
                                    : builtin("monkey_saddle", NULL, 0);
        problem_t ref;
        for (int path = 0; path < NPATH; path++) {
            problem_t P;
            make_problem(c, s, &P);
            esg_solve_opts_t opt;
            esg_solve_opts_default(&opt);
            set_path(&opt, path);
            esg_solve_result_t r;
            esg_error_t err = {0};
            esg_status st = esg_solve(P.b, P.np, P.nsh ? P.sh : NULL, P.nsh, &opt, NULL, NULL,
                                      &r, &err);
            ck_assert_msg(st == ESG_OK && r.converged, "%s %s: %s", label[c], path_name[path],
                          err.msg);
            double d = 0;
            if (path > 0)
                for (size_t q = 0; q < P.np; q++)
                    d = fmax(d, esg_grid_distance(ref.b[q], P.b[q]));
            printf("%-28s %-10s: %2d iterations (+%d coarse, %d levels), %4ld Krylov "
                   "iterations, %d fallbacks, residual %.2e, distance %.2e\n",
                   label[c], path_name[path], r.iterations, r.coarse_iterations, r.levels,
                   r.lin_its, r.lin_fallbacks, r.residual, d);
            ck_assert_double_lt(d, 1e-9);
            ck_assert_int_eq(r.lin_fallbacks, 0);
            if (path >= KRYLOV) {
                ck_assert_int_eq(r.linear, ESG_LINEAR_KRYLOV);
                ck_assert_int_gt(r.lin_its, r.iterations);
                for (size_t k = 0; k < r.nhist; k++)
                    if (r.hist[k].level == 0)
                        ck_assert(r.hist[k].forcing > 0 && r.hist[k].lin_its > 0);
            } else {
                ck_assert_int_eq(r.linear, ESG_LINEAR_DIRECT);
                ck_assert_int_eq(r.lin_its, 0);
            }
            if (opt.sequencing && P.nsh == 0)
                ck_assert_int_gt(r.levels, 1);
            esg_solve_result_free(&r);
            if (path == 0)
                ref = P;
            else
                free_problem(&P);
        }
        free_problem(&ref);
        esg_surface_destroy(&s);
    }
}
END_TEST

/* One case solved through the case loader: its own options with `linear`,
   and krylov_max_iter / krylov_min_unknowns when nonzero; it must converge.
   *msg (may be NULL) gets the last error text, which a fallback leaves. */
static esg_case_t *solve_case(const char *path, esg_linear linear, int krylov_max_iter,
                              size_t krylov_min_unknowns, esg_solve_result_t *r, char *msg,
                              size_t msg_len)
{
    esg_case_t *c = NULL;
    esg_error_t err = {0};
    ck_assert_msg(esg_case_load(path, &c, &err) == ESG_OK, "%s: %s", path, err.msg);
    for (size_t q = 0; q < c->npatch; q++)
        ck_assert_msg(esg_patch_init_tfi(c->patch[q], &err) == ESG_OK, "%s: %s", path, err.msg);
    esg_solve_opts_t opt = c->opt;
    opt.linear = linear;
    if (krylov_max_iter)
        opt.krylov_max_iter = krylov_max_iter;
    if (krylov_min_unknowns)
        opt.krylov_min_unknowns = krylov_min_unknowns;
    esg_status st = esg_solve(c->patch, c->npatch, c->shared, c->nshared, &opt, NULL, NULL, r,
                              &err);
    ck_assert_msg(st == ESG_OK && r->converged, "%s (%s): %s", path,
                  linear == ESG_LINEAR_KRYLOV ? "krylov" : "direct", err.msg);
    if (msg)
        snprintf(msg, msg_len, "%s", err.msg);
    return c;
}

/* A Krylov step that fails (here: GMRES allowed 2 iterations) is redone by
   the direct solver, which keeps the level; the report counts it, and the
   grid is the direct solver's (T1, intersection edges). */
START_TEST(krylov_fallback_counted)
{
    esg_solve_result_t rd, rk;
    esg_case_t *d = solve_case("examples/t1.json", ESG_LINEAR_DIRECT, 0, 0, &rd, NULL, 0);
    esg_case_t *k = solve_case("examples/t1.json", ESG_LINEAR_KRYLOV, 2, 0, &rk, NULL, 0);
    double dist = esg_grid_distance(d->patch[0], k->patch[0]);
    printf("fallback: T1 with GMRES capped at 2 iterations: %d fallbacks, %d iterations "
           "(direct %d), distance %.2e\n",
           rk.lin_fallbacks, rk.iterations, rd.iterations, dist);
    ck_assert_int_ge(rk.lin_fallbacks, 1);
    ck_assert_int_eq(rk.linear, ESG_LINEAR_KRYLOV);
    ck_assert_double_lt(dist, 1e-9);
    esg_solve_result_free(&rd);
    esg_solve_result_free(&rk);
    esg_case_destroy(&d);
    esg_case_destroy(&k);
}
END_TEST

/* The automatic choice: Krylov from krylov_min_unknowns, but from 16 times
   that with automatic control (where GMRES was slower than UMFPACK). */
START_TEST(auto_choice)
{
    const char *path[2] = {"examples/t2-p1.json", "examples/t5.json"};
    const esg_linear want[2] = {ESG_LINEAR_KRYLOV, ESG_LINEAR_DIRECT};
    for (int k = 0; k < 2; k++) {
        /* T2 33x17: 1122 unknowns; T5 27x27: 1458, below 16 x 100 */
        esg_solve_result_t r;
        esg_case_t *c = solve_case(path[k], ESG_LINEAR_AUTO, 0, 100, &r, NULL, 0);
        printf("auto: %s, %zu unknowns: %s\n", path[k], r.unknowns,
               r.linear == ESG_LINEAR_KRYLOV ? "krylov" : "direct");
        ck_assert_int_eq(r.linear, want[k]);
        esg_solve_result_free(&r);
        esg_case_destroy(&c);
    }
}
END_TEST

/* Every example case converges with the direct and the Krylov backend, to
   the same grid; only cases with intersection edges may fall back. */
START_TEST(examples_each_backend)
{
    glob_t g;
    ck_assert_int_eq(glob("examples/*.json", 0, NULL, &g), 0);
    ck_assert_uint_ge(g.gl_pathc, 10);
    for (size_t e = 0; e < g.gl_pathc; e++) {
        esg_case_t *c[2] = {NULL, NULL};
        int its[2] = {0, 0};
        long lits = 0;
        int fb = 0;
        for (int k = 0; k < 2; k++) {
            esg_solve_result_t r;
            char msg[512];
            c[k] = solve_case(g.gl_pathv[e], k ? ESG_LINEAR_KRYLOV : ESG_LINEAR_DIRECT, 0, 0, &r,
                              msg, sizeof msg);
            /* intersection nodes' coincidence rows have no diagonal: the
               preconditioner multiplies each such node's rows by the
               inverse of its 4x4 block (esg_lin_set_blocks); no example
               needs the fallback to direct */
            fb = r.lin_fallbacks;
            if (fb)
                printf("example %s: fell back to direct: %s\n", g.gl_pathv[e], msg);
            ck_assert_int_eq(fb, 0);
            its[k] = r.iterations;
            if (k)
                lits = r.lin_its;
            esg_solve_result_free(&r);
        }
        double d = 0;
        for (size_t q = 0; q < c[0]->npatch; q++)
            d = fmax(d, esg_grid_distance(c[0]->patch[q], c[1]->patch[q]));
        printf("example %-28s direct %2d iterations, krylov %2d (%4ld GMRES, %d fallbacks), "
               "distance %.2e\n",
               g.gl_pathv[e], its[0], its[1], lits, fb, d);
        /* T4 has several solutions (README, known limits): from its folded
           TFI start the inexact and the exact Newton path reach different
           ones, both converged (asserted above) */
        if (!strstr(g.gl_pathv[e], "t4.json"))
            ck_assert_double_lt(d, 1e-9);
        esg_case_destroy(&c[0]);
        esg_case_destroy(&c[1]);
    }
    globfree(&g);
}
END_TEST

/* The backend alone: a 2-D Laplacian system (two decoupled unknowns per
   node) solved to the tolerance asked, in few iterations; a cyclic shift
   (GMRES(50) stagnates on it) is reported as no convergence, not solved. */
START_TEST(backend_direct_checks)
{
    const long m = 40, n = 2 * m * m;
    int32_t *row = malloc(10 * (size_t)n * sizeof *row), *col = malloc(10 * (size_t)n * sizeof *col);
    double *val = malloc(10 * (size_t)n * sizeof *val), *b = malloc((size_t)n * sizeof *b),
           *x = calloc((size_t)n, sizeof *x), *y = malloc((size_t)n * sizeof *y);
    size_t nz = 0;
    for (long j = 0; j < m; j++)
        for (long i = 0; i < m; i++)
            for (int c = 0; c < 2; c++) {
                long r = 2 * (i + m * j) + c;
                row[nz] = r, col[nz] = r, val[nz++] = 4.0 * (c ? 10 : 1);
                const long di[4] = {-1, 1, 0, 0}, dj[4] = {0, 0, -1, 1};
                for (int k = 0; k < 4; k++) {
                    long a = i + di[k], bb = j + dj[k];
                    if (a < 0 || a >= m || bb < 0 || bb >= m)
                        continue;
                    row[nz] = r, col[nz] = 2 * (a + m * bb) + c, val[nz++] = -1.0 * (c ? 10 : 1);
                }
                b[r] = 1.0;
            }
    esg_triplets_t T = {nz, row, col, val};
    esg_error_t err = {0};
    esg_lin_t *L = esg_lin_new(ESG_LINEAR_KRYLOV, n, &err);
    ck_assert_msg(L, "%s", err.msg);
    double ts, tn;
    int its = 0;
    ck_assert_msg(esg_lin_setup(L, &T, &ts, &tn, &err) == ESG_OK, "%s", err.msg);
    ck_assert_msg(esg_lin_solve(L, x, b, 1e-10, &its, &err) == ESG_OK, "%s", err.msg);
    /* |A x - b| / |b| */
    double rr = 0, bb = 0;
    memset(y, 0, (size_t)n * sizeof *y);
    for (size_t k = 0; k < nz; k++)
        y[row[k]] += val[k] * x[col[k]];
    for (long r = 0; r < n; r++) {
        rr += (y[r] - b[r]) * (y[r] - b[r]);
        bb += b[r] * b[r];
    }
    printf("backend: Laplacian %ld unknowns, %zu nonzeros: %d GMRES-AMG iterations, relative "
           "residual %.2e\n",
           n, esg_lin_nnz(L), its, sqrt(rr / bb));
    ck_assert_uint_eq(esg_lin_nnz(L), nz);
    ck_assert_int_le(its, 30);
    ck_assert_double_lt(sqrt(rr / bb), 1e-9);
    esg_lin_destroy(&L);
    esg_lin_destroy(&L);   /* safe twice */

    /* x_{r+1} = b_r, cyclically: GMRES(50) makes no progress in 400 its */
    for (long r = 0; r < n; r++)
        row[r] = r, col[r] = (r + 1) % n, val[r] = 1.0;
    T.nz = (size_t)n;
    ck_assert(L = esg_lin_new(ESG_LINEAR_KRYLOV, n, &err));
    memset(x, 0, (size_t)n * sizeof *x);
    memset(b, 0, (size_t)n * sizeof *b);
    b[0] = 1;
    its = -1;
    esg_status st = esg_lin_setup(L, &T, &ts, &tn, &err);   /* zero diagonal: AMG may refuse */
    if (st == ESG_OK)
        st = esg_lin_solve(L, x, b, 1e-8, &its, &err);
    printf("backend: cyclic shift: status %d (%d iterations): %s\n", (int)st, its, err.msg);
    ck_assert_int_eq(st, ESG_ENOCONV);
    ck_assert(strstr(err.msg, "GMRES"));
    esg_lin_destroy(&L);
    free(row);
    free(col);
    free(val);
    free(b);
    free(x);
    free(y);
}
END_TEST

/* The one triplet-to-CSR (esg_csr.h): a row range of a random triplet
   matrix with duplicates, plus diagonals and extra pairs, against a dense
   sum: every slot sorted and unique, every diagonal and extra pair found,
   every value the sum of its duplicates; rows outside the range unmapped;
   a column out of range refused. */
START_TEST(csr_pattern)
{
    enum { N = 37, NZ = 400 };
    int32_t row[NZ], col[NZ];
    double val[NZ];
    unsigned s = 12345;
    for (int k = 0; k < NZ; k++) {
        s = s * 1103515245u + 12345u;
        row[k] = (int32_t)((s >> 8) % N);
        s = s * 1103515245u + 12345u;
        col[k] = (int32_t)((s >> 8) % N);
        val[k] = (double)(k % 7) - 3.0;
    }
    esg_triplets_t T = {NZ, row, col, val};
    const long lo = 5, hi = 30, xrc[4] = {7, 36, 29, 0};
    esg_csr_t C;
    esg_error_t err = {0};
    ck_assert_msg(esg_csr_build(&C, &T, N, lo, hi, xrc, 2, &err) == ESG_OK, "%s", err.msg);
    static double dense[N][N];
    static int present[N][N];
    memset(dense, 0, sizeof dense);
    memset(present, 0, sizeof present);
    for (int k = 0; k < NZ; k++) {
        dense[row[k]][col[k]] += val[k];
        present[row[k]][col[k]] = 1;
    }
    for (long r = lo; r < hi; r++)
        present[r][r] = 1;
    present[7][36] = present[29][0] = 1;
    double *v = malloc((esg_csr_nnz(&C) + 1) * sizeof *v);
    esg_csr_values(&C, &T, v);
    size_t want = 0;
    for (long r = lo; r < hi; r++) {
        int32_t a = C.rowptr[r - lo], e = C.rowptr[r - lo + 1];
        for (int32_t q = a + 1; q < e; q++)
            ck_assert_int_lt(C.colind[q - 1], C.colind[q]);   /* sorted, unique */
        for (int c = 0; c < N; c++)
            want += present[r][c];
        for (int32_t q = a; q < e; q++) {
            ck_assert(present[r][C.colind[q]]);
            ck_assert_double_eq_tol(v[q], dense[r][C.colind[q]], 1e-15);
        }
        ck_assert_int_eq(C.colind[C.diag[r - lo]], r);
    }
    ck_assert_uint_eq(esg_csr_nnz(&C), want);
    for (int k = 0; k < NZ; k++)
        ck_assert((row[k] >= lo && row[k] < hi) == (C.map[k] != ESG_CSR_NONE));
    ck_assert_int_eq(C.colind[C.map[NZ + (hi - lo)]], 36);
    ck_assert_int_eq(C.colind[C.map[NZ + (hi - lo) + 1]], 0);
    esg_csr_free(&C);
    esg_csr_free(&C);   /* safe twice */
    free(v);
    col[3] = N;   /* out of range */
    ck_assert_int_eq(esg_csr_build(&C, &T, N, 0, N, NULL, 0, &err), ESG_EINVAL);
    ck_assert(strstr(err.msg, "out of range"));
}
END_TEST

int main(void)
{
    Suite *s = suite_create("krylov");
    TCase *tc = tcase_create("core");
    tcase_set_timeout(tc, 300);
    tcase_add_test(tc, csr_pattern);
    tcase_add_test(tc, backend_direct_checks);
    tcase_add_test(tc, paths_agree);
    tcase_add_test(tc, examples_each_backend);
    tcase_add_test(tc, krylov_fallback_counted);
    tcase_add_test(tc, auto_choice);
    suite_add_tcase(s, tc);
    SRunner *sr = srunner_create(s);
    srunner_run_all(sr, CK_NORMAL);
    int nf = srunner_ntests_failed(sr);
    srunner_free(sr);
    return nf ? EXIT_FAILURE : EXIT_SUCCESS;
}
