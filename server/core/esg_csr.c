/* esg_csr.c: the triplet-to-CSR conversion of esg_csr.h: entries bucketed
   by row (counting sort), insertion-sorted by column within each row (rows
   hold a few dozen entries), duplicates merged into one slot. */
#include "esg_csr.h"

#include <stdlib.h>
#include <string.h>

/* Entry k of the combined list: triplet, then diagonal, then extra pair. */
static void entry(const esg_csr_t *C, const esg_triplets_t *T, const long *xrc, size_t k,
                  long *r, long *c)
{
    if (k < T->nz) {
        *r = T->row[k];
        *c = T->col[k];
    } else if (k < T->nz + (size_t)C->m) {
        *r = *c = C->lo + (long)(k - T->nz);
    } else {
        *r = xrc[2 * (k - T->nz - (size_t)C->m)];
        *c = xrc[2 * (k - T->nz - (size_t)C->m) + 1];
    }
}

void esg_csr_free(esg_csr_t *C)
{
    if (!C)
        return;
    free(C->rowptr);
    free(C->colind);
    free(C->diag);
    free(C->map);
    memset(C, 0, sizeof *C);
}

esg_status esg_csr_build(esg_csr_t *C, const esg_triplets_t *T, long n, long lo, long hi,
                         const long *xrc, size_t nx, esg_error_t *err)
{
    memset(C, 0, sizeof *C);
    if (n > INT32_MAX || lo < 0 || hi < lo || hi > n)
        return esg_error_set(err, ESG_EINVAL, "solve: bad row range [%ld, %ld) of %ld", lo, hi,
                             n);
    C->n = n;
    C->lo = lo;
    C->m = hi - lo;
    C->nz = T->nz;
    C->nx = nx;
    const size_t m = (size_t)C->m, ne = T->nz + m + nx;
    if (ne >= UINT32_MAX)
        return esg_error_set(err, ESG_EINVAL, "solve: too many matrix entries (%zu)", ne);
    esg_status st = ESG_OK;
    size_t *cnt = calloc(m + 2, sizeof *cnt);
    uint32_t *perm = malloc((ne + 1) * sizeof *perm);
    C->map = malloc((ne + 1) * sizeof *C->map);
    C->rowptr = malloc((m + 1) * sizeof *C->rowptr);
    C->diag = malloc((m + 1) * sizeof *C->diag);
    if (!cnt || !perm || !C->map || !C->rowptr || !C->diag) {
        st = esg_error_set(err, ESG_ENOMEM, "solve: out of memory for the matrix");
        goto done;
    }
    /* count the entries of each row (cnt[r + 2], so that the prefix sum
       below leaves cnt[r + 1] = the next free position of row r) */
    for (size_t k = 0; k < ne; k++) {
        long r, c;
        entry(C, T, xrc, k, &r, &c);
        if (r < 0 || r >= n || c < 0 || c >= n) {
            st = esg_error_set(err, ESG_EINVAL, "solve: matrix entry (%ld, %ld) out of range",
                               r, c);
            goto done;
        }
        C->map[k] = ESG_CSR_NONE;
        if (r >= lo && r < hi)
            cnt[r - lo + 2]++;
    }
    for (size_t r = 2; r < m + 2; r++)
        cnt[r] += cnt[r - 1];
    for (size_t k = 0; k < ne; k++) {
        long r, c;
        entry(C, T, xrc, k, &r, &c);
        if (r >= lo && r < hi)
            perm[cnt[r - lo + 1]++] = (uint32_t)k;
    }
    /* cnt[r] .. cnt[r + 1]: row r's entries; sort each by column, merge */
    size_t slots = 0;
    for (size_t r = 0; r < m; r++) {
        const size_t a = cnt[r], e = cnt[r + 1];
        long cr, ck;
        for (size_t i = a + 1; i < e; i++) {
            uint32_t k = perm[i];
            size_t j = i;
            entry(C, T, xrc, k, &cr, &ck);
            for (; j > a; j--) {
                long cp;
                entry(C, T, xrc, perm[j - 1], &cr, &cp);
                if (cp <= ck)
                    break;
                perm[j] = perm[j - 1];
            }
            perm[j] = k;
        }
        C->rowptr[r] = (int32_t)slots;
        long prev = -1;
        for (size_t i = a; i < e; i++) {
            entry(C, T, xrc, perm[i], &cr, &ck);
            if (i == a || ck != prev)
                slots++;
            prev = ck;
            C->map[perm[i]] = (uint32_t)(slots - 1);
        }
        if (slots > INT32_MAX) {
            st = esg_error_set(err, ESG_EINVAL, "solve: too many nonzeros (over 2^31)");
            goto done;
        }
    }
    C->rowptr[m] = (int32_t)slots;
    if (!(C->colind = malloc((slots + 1) * sizeof *C->colind))) {
        st = esg_error_set(err, ESG_ENOMEM, "solve: out of memory for the matrix");
        goto done;
    }
    for (size_t k = 0; k < ne; k++) {
        if (C->map[k] == ESG_CSR_NONE)
            continue;
        long r, c;
        entry(C, T, xrc, k, &r, &c);
        C->colind[C->map[k]] = (int32_t)c;
    }
    for (size_t r = 0; r < m; r++)
        C->diag[r] = (int32_t)C->map[T->nz + r];
done:
    free(cnt);
    free(perm);
    if (st != ESG_OK)
        esg_csr_free(C);
    return st;
}

void esg_csr_values(const esg_csr_t *C, const esg_triplets_t *T, double *val)
{
    memset(val, 0, esg_csr_nnz(C) * sizeof *val);
    for (size_t k = 0; k < T->nz; k++)
        if (C->map[k] != ESG_CSR_NONE)
            val[C->map[k]] += T->val[k];   /* a_ij = sum of duplicate triplets */
}
