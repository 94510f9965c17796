/* test_mem.c: the huge-page allocator for large working arrays (esg_mem.h):
   the C library's contracts on both sides of ESG_MEM_BIG, and UMFPACK
   running on it. */
#include "esg_mem.h"

#include <check.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <umfpack.h>

static const size_t sizes[] = {1, 100, 4096, ESG_MEM_BIG - 1, ESG_MEM_BIG, ESG_MEM_BIG + 1,
                               (size_t)5 << 20, (size_t)9 << 20};
#define NSIZES (sizeof sizes / sizeof sizes[0])

static unsigned char pattern(size_t k) { return (unsigned char)(k * 131u + 7u); }

START_TEST(alloc_is_usable_and_aligned)
{
    for (size_t s = 0; s < NSIZES; s++) {
        unsigned char *p = esg_mem_alloc(sizes[s]);
        ck_assert_ptr_nonnull(p);
        ck_assert_uint_eq((uintptr_t)p % 16, 0);
        for (size_t k = 0; k < sizes[s]; k++)
            p[k] = pattern(k);
        size_t bad = 0;
        for (size_t k = 0; k < sizes[s]; k++)
            bad += p[k] != pattern(k);
        ck_assert_msg(bad == 0, "%zu of %zu bytes changed", bad, sizes[s]);
        esg_mem_free(p);
    }
    esg_mem_free(NULL);
}
END_TEST

START_TEST(calloc_zeroes_and_checks_overflow)
{
    for (size_t s = 0; s < NSIZES; s++) {
        /* dirty the memory first, so a reused block would show */
        unsigned char *d = esg_mem_alloc(sizes[s]);
        ck_assert_ptr_nonnull(d);
        memset(d, 0xAB, sizes[s]);
        esg_mem_free(d);
        unsigned char *p = esg_mem_calloc(sizes[s], 1);
        ck_assert_ptr_nonnull(p);
        size_t nonzero = 0;
        for (size_t k = 0; k < sizes[s]; k++)
            nonzero += p[k] != 0;
        ck_assert_msg(nonzero == 0, "%zu of %zu bytes not zero", nonzero, sizes[s]);
        esg_mem_free(p);
    }
    ck_assert_ptr_null(esg_mem_calloc(SIZE_MAX / 2, 4));
    ck_assert_ptr_null(esg_mem_alloc(SIZE_MAX - 8));
}
END_TEST

/* realloc keeps the common prefix growing and shrinking across the small /
   mapped boundary, and realloc(NULL, n) allocates */
START_TEST(realloc_keeps_contents)
{
    unsigned char *p = esg_mem_realloc(NULL, 10);
    ck_assert_ptr_nonnull(p);
    size_t have = 10;
    for (size_t k = 0; k < have; k++)
        p[k] = pattern(k);
    const size_t steps[] = {3000, ESG_MEM_BIG + 5, (size_t)7 << 20, (size_t)6 << 20, 200000,
                            ESG_MEM_BIG * 3, 50};
    for (size_t s = 0; s < sizeof steps / sizeof steps[0]; s++) {
        size_t n = steps[s];
        p = esg_mem_realloc(p, n);
        ck_assert_ptr_nonnull(p);
        size_t keep = have < n ? have : n, lost = 0;
        for (size_t k = 0; k < keep; k++)
            lost += p[k] != pattern(k);
        ck_assert_msg(lost == 0, "%zu of %zu bytes lost going from %zu to %zu bytes", lost, keep,
                      have, n);
        for (size_t k = keep; k < n; k++)
            p[k] = pattern(k);
        have = n;
    }
    esg_mem_free(p);
}
END_TEST

/* UMFPACK on the allocator: a 1-D Laplacian big enough for mapped blocks,
   solved to round-off */
START_TEST(umfpack_on_huge_pages)
{
    esg_mem_use_for_suitesparse();
    esg_mem_use_for_suitesparse(); /* idempotent */
    const long n = 200000;
    long *Ap = malloc((size_t)(n + 1) * sizeof *Ap), *Ai = malloc((size_t)(3 * n) * sizeof *Ai);
    double *Ax = malloc((size_t)(3 * n) * sizeof *Ax), *b = malloc((size_t)n * sizeof *b),
           *x = malloc((size_t)n * sizeof *x);
    ck_assert(Ap && Ai && Ax && b && x);
    long nz = 0;
    for (long j = 0; j < n; j++) {
        Ap[j] = nz;
        if (j > 0) {
            Ai[nz] = j - 1;
            Ax[nz++] = -1;
        }
        Ai[nz] = j;
        Ax[nz++] = 2.5;
        if (j < n - 1) {
            Ai[nz] = j + 1;
            Ax[nz++] = -1;
        }
    }
    Ap[n] = nz;
    for (long i = 0; i < n; i++) /* b = A * 1 */
        b[i] = 2.5 - (i > 0) - (i < n - 1);
    void *Sym = NULL, *Num = NULL;
    ck_assert_int_eq(umfpack_dl_symbolic(n, n, Ap, Ai, Ax, &Sym, NULL, NULL), UMFPACK_OK);
    ck_assert_int_eq(umfpack_dl_numeric(Ap, Ai, Ax, Sym, &Num, NULL, NULL), UMFPACK_OK);
    ck_assert_int_eq(umfpack_dl_solve(UMFPACK_A, Ap, Ai, Ax, x, b, Num, NULL, NULL), UMFPACK_OK);
    double worst = 0;
    for (long i = 0; i < n; i++)
        worst = worst > fabs(x[i] - 1) ? worst : fabs(x[i] - 1);
    ck_assert_double_lt(worst, 1e-12);
    umfpack_dl_free_numeric(&Num);
    umfpack_dl_free_symbolic(&Sym);
    free(Ap);
    free(Ai);
    free(Ax);
    free(b);
    free(x);
}
END_TEST

static Suite *mem_suite(void)
{
    Suite *s = suite_create("mem");
    TCase *tc = tcase_create("core");
    tcase_add_test(tc, alloc_is_usable_and_aligned);
    tcase_add_test(tc, calloc_zeroes_and_checks_overflow);
    tcase_add_test(tc, realloc_keeps_contents);
    tcase_add_test(tc, umfpack_on_huge_pages);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(mem_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
