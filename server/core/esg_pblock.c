/* esg_pblock.c: the point blocks of esg_pblock.h: the union pattern of a
   block's rows, the 4x4 inverses (Gauss-Jordan, partial pivoting), and
   their application to a vector. */
#include "esg_pblock.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* Row `a` (0..3) of point block g: a, a+1, b, b+1 for the pair (a, b);
   the block's columns are the same indices. */
static long block_row(const esg_pblock_t *B, size_t g, int a)
{
    return (long)B->blk[2 * g + (size_t)(a >> 1)] + (a & 1);
}

enum { BLOCK_COLS = 48 };   /* most columns the four rows of a block may have */

void esg_pblock_free(esg_pblock_t *B)
{
    if (!B)
        return;
    free(B->xrc);
    free(B->on);
    free(B->act);
    free(B->inv);
    memset(B, 0, sizeof *B);
}

esg_status esg_pblock_pattern(esg_pblock_t *B, const size_t *blk, size_t nblk,
                              const esg_triplets_t *T, long lo, long hi)
{
    memset(B, 0, sizeof *B);
    B->blk = blk;
    B->nblk = blk ? nblk : 0;
    B->lo = lo;
    B->hi = hi;
    const size_t nb = B->nblk, m = (size_t)(hi - lo);
    if (!nb)
        return ESG_OK;
    int32_t *rg = malloc((m + 1) * sizeof *rg);   /* local row -> block, or -1 */
    long *uc = malloc(nb * BLOCK_COLS * sizeof *uc);
    int *nu = calloc(nb, sizeof *nu);
    B->on = calloc(nb, 1);
    B->act = calloc(nb, 1);
    B->inv = malloc(16 * nb * sizeof *B->inv);
    esg_status st = ESG_ENOMEM;
    if (!rg || !uc || !nu || !B->on || !B->act || !B->inv)
        goto done;
    for (size_t r = 0; r < m; r++)
        rg[r] = -1;
    for (size_t g = 0; g < nb; g++) {
        int ok = nb < INT32_MAX;
        for (int a = 0; a < 4 && ok; a++) {
            long r = block_row(B, g, a);
            ok = r >= lo && r < hi && rg[r - lo] < 0;
        }
        for (int a = 0; a < 4 && ok; a++)
            rg[block_row(B, g, a) - lo] = (int32_t)g;
        B->on[g] = (unsigned char)ok;
    }
    /* the union of each block's columns: its own four first, then the rest */
    for (size_t g = 0; g < nb; g++)
        for (int b = 0; b < 4 && B->on[g]; b++)
            uc[g * BLOCK_COLS + (size_t)nu[g]++] = block_row(B, g, b);
    for (size_t k = 0; k < T->nz; k++) {
        if (T->row[k] < lo || T->row[k] >= hi)
            continue;
        int32_t g = rg[T->row[k] - lo];
        if (g < 0 || !B->on[g])
            continue;
        long c = T->col[k], *u = uc + (size_t)g * BLOCK_COLS;
        int i = 0;
        while (i < nu[g] && u[i] != c)
            i++;
        if (i < nu[g])
            continue;
        if (nu[g] == BLOCK_COLS)
            B->on[g] = 0;
        else
            u[nu[g]++] = c;
    }
    size_t nx = 0;
    for (size_t g = 0; g < nb; g++)
        if (B->on[g])
            nx += 4 * (size_t)nu[g];
    if (!(B->xrc = malloc((2 * nx + 1) * sizeof *B->xrc)))
        goto done;
    for (size_t g = 0; g < nb; g++)
        for (int a = 0; a < 4 && B->on[g]; a++)
            for (int i = 0; i < nu[g]; i++) {
                B->xrc[2 * B->nx] = block_row(B, g, a);
                B->xrc[2 * B->nx + 1] = uc[g * BLOCK_COLS + (size_t)i];
                B->nx++;
            }
    st = ESG_OK;
done:
    free(rg);
    free(uc);
    free(nu);
    return st;
}

void esg_pblock_check(esg_pblock_t *B, const esg_csr_t *C)
{
    for (size_t g = 0; g < B->nblk; g++) {
        const long r0 = block_row(B, g, 0) - C->lo;
        for (int a = 1; a < 4 && B->on[g]; a++) {
            const long r = block_row(B, g, a) - C->lo;
            if (C->rowptr[r + 1] - C->rowptr[r] != C->rowptr[r0 + 1] - C->rowptr[r0])
                B->on[g] = 0;
        }
    }
}

/* In place, A^-1 of a 4x4 row-major matrix by Gauss-Jordan elimination
   with partial pivoting; 0 when a pivot is below 1e-13 of the largest
   entry (numerically singular). */
static int invert4(double A[16])
{
    double M[4][8], big = 0;
    for (int i = 0; i < 4; i++)
        for (int j = 0; j < 4; j++) {
            M[i][j] = A[4 * i + j];
            M[i][4 + j] = i == j;
            big = fmax(big, fabs(M[i][j]));
        }
    if (!(big > 0) || !isfinite(big))
        return 0;
    for (int c = 0; c < 4; c++) {
        int p = c;
        for (int i = c + 1; i < 4; i++)
            if (fabs(M[i][c]) > fabs(M[p][c]))
                p = i;
        if (fabs(M[p][c]) < 1e-13 * big)
            return 0;
        for (int j = 0; j < 8; j++) {
            double t = M[c][j];
            M[c][j] = M[p][j];
            M[p][j] = t;
        }
        const double d = 1.0 / M[c][c];
        for (int j = 0; j < 8; j++)
            M[c][j] *= d;
        for (int i = 0; i < 4; i++)
            if (i != c && M[i][c] != 0) {
                const double f = M[i][c];
                for (int j = 0; j < 8; j++)
                    M[i][j] -= f * M[c][j];
            }
    }
    for (int i = 0; i < 4; i++)
        for (int j = 0; j < 4; j++)
            A[4 * i + j] = M[i][4 + j];
    return 1;
}

void esg_pblock_invert(esg_pblock_t *B, const esg_csr_t *C, double *val)
{
    for (size_t g = 0; g < B->nblk; g++) {
        B->act[g] = 0;
        if (!B->on[g])
            continue;
        const long r0 = block_row(B, g, 0) - C->lo;
        int32_t s[4], m = C->rowptr[r0 + 1] - C->rowptr[r0], pos[4];
        for (int a = 0; a < 4; a++)
            s[a] = C->rowptr[block_row(B, g, a) - C->lo];
        int found = 1;
        for (int b = 0; b < 4 && found; b++) {   /* the block's columns in the rows */
            const int32_t c = (int32_t)block_row(B, g, b);
            int32_t lo = 0, hi = m - 1;
            while (lo < hi) {
                int32_t mid = (lo + hi) / 2;
                if (C->colind[s[0] + mid] < c)
                    lo = mid + 1;
                else
                    hi = mid;
            }
            pos[b] = lo;
            found = m > 0 && C->colind[s[0] + lo] == c;
        }
        double *Bi = B->inv + 16 * g;
        for (int a = 0; a < 4 && found; a++)
            for (int b = 0; b < 4; b++)
                Bi[4 * a + b] = val[s[a] + pos[b]];
        if (!found || !invert4(Bi))
            continue;
        for (int32_t u = 0; u < m; u++) {   /* rows <- B^-1 rows */
            double o[4];
            for (int a = 0; a < 4; a++)
                o[a] = val[s[a] + u];
            for (int a = 0; a < 4; a++)
                val[s[a] + u] = Bi[4 * a] * o[0] + Bi[4 * a + 1] * o[1] +
                                Bi[4 * a + 2] * o[2] + Bi[4 * a + 3] * o[3];
        }
        B->act[g] = 1;
    }
}

void esg_pblock_apply(const esg_pblock_t *B, const double *x, const double *d,
                      const double *rs, double *y)
{
    for (size_t g = 0; g < B->nblk; g++) {
        if (!B->act[g])
            continue;
        const double *Bi = B->inv + 16 * g;
        long r[4];
        double o[4];
        for (int a = 0; a < 4; a++) {
            r[a] = block_row(B, g, a) - B->lo;
            o[a] = d ? x[r[a]] / d[r[a]] : x[r[a]];
        }
        for (int a = 0; a < 4; a++)   /* y = E B^-1 (x ./ d) */
            y[r[a]] = rs[r[a]] * (Bi[4 * a] * o[0] + Bi[4 * a + 1] * o[1] +
                                  Bi[4 * a + 2] * o[2] + Bi[4 * a + 3] * o[3]);
    }
}
