/* esg_writer.c: grid files: Plot3D multi-block whole grids (ASCII and Fortran
   unformatted binary, read and write) and VTK XML (.vts per patch + .vtm).
   Byte layouts: proto/GRIDFILES.md. */
#include "esg_writer.h"

#include "esg_file.h"

#include <errno.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <zlib.h>

/* Values per line in ASCII output. */
#define P3D_PER_LINE 4
#define VTK_PER_LINE 6

/* ------------------------------------------------------------------ */
/* Checks shared by the writers                                        */

static int all_finite(const double *a, size_t n, size_t *bad)
{
    for (size_t k = 0; k < n; k++)
        if (!isfinite(a[k])) {
            *bad = k;
            return 0;
        }
    return 1;
}

/* A patch must have sizes >= 1 and finite positions; with `fields`, also
   finite uv, f and g (written as VTK point data). */
static esg_status check_patch(const esg_patch_t *p, size_t b, int fields, esg_error_t *err)
{
    if (!p)
        return esg_error_set(err, ESG_EINVAL, "patch %zu is NULL", b);
    if (p->I < 1 || p->J < 1)
        return esg_error_set(err, ESG_EINVAL, "patch %zu: bad dims %d x %d", b, p->I, p->J);
    size_t n = (size_t)p->I * (size_t)p->J, bad;
    if (!p->xyz)
        return esg_error_set(err, ESG_EINVAL, "patch %zu: no node positions", b);
    if (!all_finite(p->xyz, 3 * n, &bad))
        return esg_error_set(err, ESG_EINVAL, "patch %zu: position of node %zu is not finite", b,
                             bad / 3);
    if (!fields)
        return ESG_OK;
    const double *arr[3] = {p->uv, p->f, p->g};
    const size_t len[3] = {2 * n, n, n};
    const char *what[3] = {"uv", "f", "g"};
    for (int a = 0; a < 3; a++) {
        if (!arr[a])
            return esg_error_set(err, ESG_EINVAL, "patch %zu: no %s array", b, what[a]);
        if (!all_finite(arr[a], len[a], &bad))
            return esg_error_set(err, ESG_EINVAL, "patch %zu: %s[%zu] is not finite", b, what[a],
                                 bad);
    }
    return ESG_OK;
}

static esg_status check_patches(const esg_patch_t *const *patches, size_t np, int fields,
                                esg_error_t *err)
{
    if (!patches || np == 0)
        return esg_error_set(err, ESG_EINVAL, "no patches to write");
    for (size_t b = 0; b < np; b++) {
        esg_status st = check_patch(patches[b], b, fields, err);
        if (st != ESG_OK)
            return st;
    }
    return ESG_OK;
}

static FILE *open_out(const char *path, esg_error_t *err)
{
    FILE *f = fopen(path, "wb");
    if (!f)
        esg_error_set(err, ESG_EIO, "cannot open '%s' for writing: %s", path, strerror(errno));
    return f;
}

/* Close f; any earlier write error or a failing fclose is ESG_EIO. A partial
   file is left in place (the path may be a device; we never unlink). */
static esg_status close_out(FILE *f, const char *path, esg_error_t *err)
{
    int bad = ferror(f) || fflush(f) != 0;
    int e = errno;
    if (fclose(f) != 0 && !bad) {
        bad = 1;
        e = errno;
    }
    if (bad)
        return esg_error_set(err, ESG_EIO, "cannot write '%s': %s", path, strerror(e));
    return ESG_OK;
}

/* ------------------------------------------------------------------ */
/* Plot3D writers                                                      */

/* Little-endian byte sink over a FILE, independent of the host's order. */
typedef struct {
    FILE *f;
    size_t n;                /* bytes pending in buf               */
    unsigned char buf[8192]; /* pending bytes                      */
} bsink_t;

static void bs_flush(bsink_t *s)
{
    if (s->n)
        fwrite(s->buf, 1, s->n, s->f); /* a short write sets ferror(f) */
    s->n = 0;
}

static void bs_u32(bsink_t *s, uint32_t v)
{
    if (s->n + 4 > sizeof s->buf)
        bs_flush(s);
    for (int b = 0; b < 4; b++)
        s->buf[s->n++] = (unsigned char)(v >> (8 * b));
}

static void bs_f64(bsink_t *s, double x)
{
    uint64_t v;
    memcpy(&v, &x, sizeof v);
    if (s->n + 8 > sizeof s->buf)
        bs_flush(s);
    for (int b = 0; b < 8; b++)
        s->buf[s->n++] = (unsigned char)(v >> (8 * b));
}

static void p3d_write_ascii(FILE *f, const esg_patch_t *const *patches, size_t np)
{
    fprintf(f, "%zu\n", np);
    for (size_t b = 0; b < np; b++)
        fprintf(f, "%d %d 1\n", patches[b]->I, patches[b]->J);
    for (size_t b = 0; b < np; b++) {
        const esg_patch_t *p = patches[b];
        size_t n = (size_t)p->I * (size_t)p->J;
        for (int c = 0; c < 3; c++)
            for (size_t k = 0; k < n; k++)
                fprintf(f, "%.17g%c", p->xyz[3 * k + c],
                        (k + 1) % P3D_PER_LINE == 0 || k + 1 == n ? '\n' : ' ');
    }
}

/* Write errors surface through ferror() in close_out. */
static void p3d_write_binary(FILE *f, const esg_patch_t *const *patches, size_t np)
{
    bsink_t s = {.f = f, .n = 0};
    /* record 1: nblocks */
    bs_u32(&s, 4);
    bs_u32(&s, (uint32_t)np);
    bs_u32(&s, 4);
    /* record 2: (I, J, 1) per block */
    bs_u32(&s, (uint32_t)(12 * np));
    for (size_t b = 0; b < np; b++) {
        bs_u32(&s, (uint32_t)patches[b]->I);
        bs_u32(&s, (uint32_t)patches[b]->J);
        bs_u32(&s, 1);
    }
    bs_u32(&s, (uint32_t)(12 * np));
    /* one record per block: x[], y[], z[] */
    for (size_t b = 0; b < np; b++) {
        const esg_patch_t *p = patches[b];
        size_t n = (size_t)p->I * (size_t)p->J;
        bs_u32(&s, (uint32_t)(24 * n));
        for (int c = 0; c < 3; c++)
            for (size_t k = 0; k < n; k++)
                bs_f64(&s, p->xyz[3 * k + c]);
        bs_u32(&s, (uint32_t)(24 * n));
    }
    bs_flush(&s);
}

esg_status esg_write_plot3d(const char *path, const esg_patch_t *const *patches, size_t np,
                            esg_p3d_format fmt, esg_error_t *err)
{
    if (!path || !*path)
        return esg_error_set(err, ESG_EINVAL, "no Plot3D file name");
    if (fmt != ESG_P3D_ASCII && fmt != ESG_P3D_BINARY)
        return esg_error_set(err, ESG_EINVAL, "unknown Plot3D format %d", (int)fmt);
    esg_status st = check_patches(patches, np, 0, err);
    if (st != ESG_OK)
        return st;
    if (fmt == ESG_P3D_BINARY) {
        /* every record length must fit its int32 marker */
        if (np > INT32_MAX / 12)
            return esg_error_set(err, ESG_ELIMIT, "%zu blocks: too many for a Plot3D record", np);
        for (size_t b = 0; b < np; b++) {
            size_t n = (size_t)patches[b]->I * (size_t)patches[b]->J;
            if (n > INT32_MAX / 24)
                return esg_error_set(err, ESG_ELIMIT,
                                     "patch %zu: %zu nodes exceed one 2 GiB Plot3D record", b, n);
        }
    }
    FILE *f = open_out(path, err);
    if (!f)
        return ESG_EIO;
    if (fmt == ESG_P3D_ASCII)
        p3d_write_ascii(f, patches, np);
    else
        p3d_write_binary(f, patches, np);
    return close_out(f, path, err);
}

/* ------------------------------------------------------------------ */
/* Plot3D reader                                                       */

typedef struct {
    FILE *f;
    const char *path;
    uint64_t size; /* bytes in the file                  */
    uint64_t pos;  /* bytes consumed (binary)            */
    long line;     /* current line (ASCII), from 1       */
} src_t;

static esg_status src_open(src_t *s, const char *path, esg_error_t *err)
{
    memset(s, 0, sizeof *s);
    s->path = path;
    s->line = 1;
    s->f = fopen(path, "rb");
    if (!s->f)
        return esg_error_set(err, ESG_EIO, "cannot open '%s': %s", path, strerror(errno));
    struct stat sb;
    if (fstat(fileno(s->f), &sb) != 0 || !S_ISREG(sb.st_mode) || sb.st_size < 0) {
        fclose(s->f);
        s->f = NULL;
        return esg_error_set(err, ESG_EIO, "'%s' is not a readable regular file", path);
    }
    s->size = (uint64_t)sb.st_size;
    return ESG_OK;
}

/* Exactly n bytes or ESG_EIO (read error, or the file ends early). */
static esg_status src_read(src_t *s, void *buf, size_t n, esg_error_t *err)
{
    size_t got = fread(buf, 1, n, s->f);
    s->pos += got;
    if (got == n)
        return ESG_OK;
    if (ferror(s->f))
        return esg_error_set(err, ESG_EIO, "'%s': read error: %s", s->path, strerror(errno));
    return esg_error_set(err, ESG_EIO, "'%s': truncated at byte %llu", s->path,
                         (unsigned long long)s->pos);
}

static int32_t le_i32(const unsigned char *b)
{
    uint32_t v = (uint32_t)b[0] | (uint32_t)b[1] << 8 | (uint32_t)b[2] << 16 | (uint32_t)b[3] << 24;
    int32_t r;
    memcpy(&r, &v, sizeof r);
    return r;
}

static double le_f64(const unsigned char *b)
{
    uint64_t v = 0;
    for (int k = 7; k >= 0; k--)
        v = v << 8 | b[k];
    double x;
    memcpy(&x, &v, sizeof x);
    return x;
}

/* Read a record marker and compare it with the expected record length. */
static esg_status src_marker(src_t *s, uint64_t expect, const char *what, esg_error_t *err)
{
    unsigned char b[4];
    uint64_t at = s->pos;
    esg_status st = src_read(s, b, 4, err);
    if (st != ESG_OK)
        return st;
    int32_t m = le_i32(b);
    if (m < 0 || (uint64_t)m != expect)
        return esg_error_set(err, ESG_EINVAL,
                             "'%s': %s record marker at byte %llu is %ld, expected %llu", s->path,
                             what, (unsigned long long)at, (long)m, (unsigned long long)expect);
    return ESG_OK;
}

/* Validates one block's header (I, J, K). */
static esg_status check_dims(const src_t *s, size_t b, long I, long J, long K, esg_error_t *err)
{
    if (I < 1 || J < 1 || I > INT32_MAX || J > INT32_MAX)
        return esg_error_set(err, ESG_EINVAL, "'%s': block %zu has bad dims %ld x %ld", s->path,
                             b, I, J);
    if (K != 1)
        return esg_error_set(err, ESG_EINVAL, "'%s': block %zu has K = %ld, expected 1", s->path,
                             b, K);
    return ESG_OK;
}

static esg_status p3d_read_binary(src_t *s, size_t *nb_out, int **dims_out, double **xyz_out,
                                  esg_error_t *err)
{
    unsigned char hdr[4];
    int *dims = NULL;
    double *xyz = NULL;
    unsigned char *buf = NULL;
    esg_status st;

    if ((st = src_marker(s, 4, "first", err)) != ESG_OK)
        return st;
    if ((st = src_read(s, hdr, 4, err)) != ESG_OK)
        return st;
    int32_t nb32 = le_i32(hdr);
    if ((st = src_marker(s, 4, "first", err)) != ESG_OK)
        return st;
    if (nb32 < 1)
        return esg_error_set(err, ESG_EINVAL, "'%s': block count %ld", s->path, (long)nb32);
    size_t nb = (size_t)nb32;
    /* the smallest file with nb blocks: every block 1 x 1 */
    uint64_t least = 12 + 8 + 12 * (uint64_t)nb + (8 + 24) * (uint64_t)nb;
    if (least > s->size)
        return esg_error_set(err, ESG_EIO, "'%s': %llu bytes cannot hold %zu blocks (truncated?)",
                             s->path, (unsigned long long)s->size, nb);
    if ((st = src_marker(s, 12 * (uint64_t)nb, "dims", err)) != ESG_OK)
        return st;
    dims = malloc(2 * nb * sizeof *dims);
    if (!dims)
        return esg_error_set(err, ESG_ENOMEM, "'%s': no memory for %zu blocks", s->path, nb);
    uint64_t total = 12 + 8 + 12 * (uint64_t)nb, nodes = 0;
    for (size_t b = 0; b < nb; b++) {
        unsigned char d[12];
        if ((st = src_read(s, d, 12, err)) != ESG_OK)
            goto fail;
        long I = le_i32(d), J = le_i32(d + 4), K = le_i32(d + 8);
        if ((st = check_dims(s, b, I, J, K, err)) != ESG_OK)
            goto fail;
        uint64_t n = (uint64_t)I * (uint64_t)J;
        if (n > INT32_MAX / 24) {
            st = esg_error_set(err, ESG_EINVAL, "'%s': block %zu (%ld x %ld) exceeds one record",
                               s->path, b, I, J);
            goto fail;
        }
        dims[2 * b] = (int)I;
        dims[2 * b + 1] = (int)J;
        total += 8 + 24 * n;
        nodes += n;
    }
    if ((st = src_marker(s, 12 * (uint64_t)nb, "dims", err)) != ESG_OK)
        goto fail;
    if (total > s->size) {
        st = esg_error_set(err, ESG_EIO, "'%s': truncated: %llu bytes, the header declares %llu",
                           s->path, (unsigned long long)s->size, (unsigned long long)total);
        goto fail;
    }
    if (total < s->size) {
        st = esg_error_set(err, ESG_EINVAL, "'%s': %llu bytes after the last block", s->path,
                           (unsigned long long)(s->size - total));
        goto fail;
    }
    /* nodes <= size / 24 now, so this allocation is bounded by the file */
    xyz = malloc((size_t)nodes * 3 * sizeof *xyz);
    buf = malloc(8 * 1024);
    if (!xyz || !buf) {
        st = esg_error_set(err, ESG_ENOMEM, "'%s': no memory for %llu nodes", s->path,
                           (unsigned long long)nodes);
        goto fail;
    }
    size_t off = 0; /* first node of block b */
    for (size_t b = 0; b < nb; b++) {
        size_t n = (size_t)dims[2 * b] * (size_t)dims[2 * b + 1];
        if ((st = src_marker(s, 24 * (uint64_t)n, "block", err)) != ESG_OK)
            goto fail;
        for (int c = 0; c < 3; c++) {
            for (size_t k = 0; k < n;) {
                size_t m = n - k < 1024 ? n - k : 1024;
                if ((st = src_read(s, buf, 8 * m, err)) != ESG_OK)
                    goto fail;
                for (size_t t = 0; t < m; t++, k++) {
                    double x = le_f64(buf + 8 * t);
                    if (!isfinite(x)) {
                        st = esg_error_set(err, ESG_EINVAL,
                                           "'%s': block %zu: %c of node %zu is not finite",
                                           s->path, b, "xyz"[c], k);
                        goto fail;
                    }
                    xyz[3 * (off + k) + (size_t)c] = x;
                }
            }
        }
        if ((st = src_marker(s, 24 * (uint64_t)n, "block", err)) != ESG_OK)
            goto fail;
        off += n;
    }
    free(buf);
    *nb_out = nb;
    *dims_out = dims;
    *xyz_out = xyz;
    return ESG_OK;
fail:
    free(buf);
    free(xyz);
    free(dims);
    return st;
}

/* Next whitespace-separated token (at most cap-1 chars) into tok. Returns 1,
   0 at end of file, or -1 for a token that does not fit. */
static int src_token(src_t *s, char *tok, size_t cap)
{
    int c;
    while ((c = getc(s->f)) != EOF && (c == ' ' || c == '\t' || c == '\n' || c == '\r' ||
                                       c == '\f' || c == '\v'))
        if (c == '\n')
            s->line++;
    if (c == EOF)
        return 0;
    size_t n = 0;
    do {
        if (n + 1 >= cap)
            return -1;
        tok[n++] = (char)c;
    } while ((c = getc(s->f)) != EOF && !(c == ' ' || c == '\t' || c == '\n' || c == '\r' ||
                                          c == '\f' || c == '\v'));
    if (c == '\n')
        ungetc(c, s->f);
    tok[n] = '\0';
    return 1;
}

/* The next token, which must exist: ESG_EIO at end of file or read error,
   ESG_EINVAL for an oversized token. */
static esg_status src_need(src_t *s, char *tok, size_t cap, const char *what, esg_error_t *err)
{
    int r = src_token(s, tok, cap);
    if (r > 0)
        return ESG_OK;
    if (ferror(s->f))
        return esg_error_set(err, ESG_EIO, "'%s': read error: %s", s->path, strerror(errno));
    if (r == 0)
        return esg_error_set(err, ESG_EIO, "'%s': file ends at line %ld before %s", s->path,
                             s->line, what);
    return esg_error_set(err, ESG_EINVAL, "'%s' line %ld: %s is not a number", s->path, s->line,
                         what);
}

static esg_status src_long(src_t *s, long *v, const char *what, esg_error_t *err)
{
    char tok[64], *end;
    esg_status st = src_need(s, tok, sizeof tok, what, err);
    if (st != ESG_OK)
        return st;
    errno = 0;
    *v = strtol(tok, &end, 10);
    if (end == tok || *end || errno)
        return esg_error_set(err, ESG_EINVAL, "'%s' line %ld: %s '%s' is not an integer", s->path,
                             s->line, what, tok);
    return ESG_OK;
}

static esg_status src_double(src_t *s, double *v, const char *what, esg_error_t *err)
{
    char tok[64], *end;
    esg_status st = src_need(s, tok, sizeof tok, what, err);
    if (st != ESG_OK)
        return st;
    *v = strtod(tok, &end);
    if (end == tok || *end || !isfinite(*v))
        return esg_error_set(err, ESG_EINVAL, "'%s' line %ld: %s '%s' is not a finite number",
                             s->path, s->line, what, tok);
    return ESG_OK;
}

static esg_status p3d_read_ascii(src_t *s, size_t *nb_out, int **dims_out, double **xyz_out,
                                 esg_error_t *err)
{
    /* A file of S bytes holds at most (S+1)/2 tokens (one character and one
       separator each): every count is checked against that before allocating. */
    const uint64_t max_tokens = (s->size + 1) / 2;
    int *dims = NULL;
    double *xyz = NULL;
    long nbl;
    esg_status st = src_long(s, &nbl, "the block count", err);
    if (st != ESG_OK)
        return st;
    if (nbl < 1 || nbl > INT32_MAX)
        return esg_error_set(err, ESG_EINVAL, "'%s': block count %ld", s->path, nbl);
    size_t nb = (size_t)nbl;
    if (1 + 3 * (uint64_t)nb > max_tokens)
        return esg_error_set(err, ESG_EIO, "'%s': %llu bytes cannot hold %zu blocks (truncated?)",
                             s->path, (unsigned long long)s->size, nb);
    dims = malloc(2 * nb * sizeof *dims);
    if (!dims)
        return esg_error_set(err, ESG_ENOMEM, "'%s': no memory for %zu blocks", s->path, nb);
    uint64_t tokens = 1 + 3 * (uint64_t)nb, nodes = 0;
    for (size_t b = 0; b < nb; b++) {
        long d[3];
        for (int c = 0; c < 3; c++)
            if ((st = src_long(s, &d[c], "a block dimension", err)) != ESG_OK)
                goto fail;
        if ((st = check_dims(s, b, d[0], d[1], d[2], err)) != ESG_OK)
            goto fail;
        dims[2 * b] = (int)d[0];
        dims[2 * b + 1] = (int)d[1];
        nodes += (uint64_t)d[0] * (uint64_t)d[1];
        tokens += 3 * (uint64_t)d[0] * (uint64_t)d[1];
        if (tokens > max_tokens) {
            st = esg_error_set(err, ESG_EIO,
                               "'%s': %llu bytes cannot hold the %llu values declared by block "
                               "%zu (truncated?)",
                               s->path, (unsigned long long)s->size,
                               (unsigned long long)(tokens - 1 - 3 * nb), b);
            goto fail;
        }
    }
    xyz = malloc((size_t)nodes * 3 * sizeof *xyz);
    if (!xyz) {
        st = esg_error_set(err, ESG_ENOMEM, "'%s': no memory for %llu nodes", s->path,
                           (unsigned long long)nodes);
        goto fail;
    }
    size_t off = 0;
    for (size_t b = 0; b < nb; b++) {
        size_t n = (size_t)dims[2 * b] * (size_t)dims[2 * b + 1];
        for (int c = 0; c < 3; c++)
            for (size_t k = 0; k < n; k++)
                if ((st = src_double(s, &xyz[3 * (off + k) + (size_t)c], "a coordinate", err)) !=
                    ESG_OK) {
                    esg_error_prefix(err, "block %zu, %c[%zu]: ", b, "xyz"[c], k);
                    goto fail;
                }
        off += n;
    }
    char tok[64];
    int r = src_token(s, tok, sizeof tok);
    if (r != 0 || ferror(s->f)) {
        st = ferror(s->f) ? esg_error_set(err, ESG_EIO, "'%s': read error", s->path)
                          : esg_error_set(err, ESG_EINVAL, "'%s' line %ld: text after the end",
                                          s->path, s->line);
        goto fail;
    }
    *nb_out = nb;
    *dims_out = dims;
    *xyz_out = xyz;
    return ESG_OK;
fail:
    free(xyz);
    free(dims);
    return st;
}

esg_status esg_read_plot3d(const char *path, esg_p3d_format fmt, size_t *nb, int **dims,
                           double **xyz, esg_error_t *err)
{
    if (!nb || !dims || !xyz)
        return esg_error_set(err, ESG_EINVAL, "esg_read_plot3d: NULL output");
    *nb = 0;
    *dims = NULL;
    *xyz = NULL;
    if (!path || !*path)
        return esg_error_set(err, ESG_EINVAL, "no Plot3D file name");
    if (fmt != ESG_P3D_ASCII && fmt != ESG_P3D_BINARY)
        return esg_error_set(err, ESG_EINVAL, "unknown Plot3D format %d", (int)fmt);
    src_t s;
    esg_status st = src_open(&s, path, err);
    if (st != ESG_OK)
        return st;
    st = fmt == ESG_P3D_BINARY ? p3d_read_binary(&s, nb, dims, xyz, err)
                               : p3d_read_ascii(&s, nb, dims, xyz, err);
    fclose(s.f);
    return st;
}

/* ------------------------------------------------------------------ */
/* VTK XML                                                             */

/* Length of the valid UTF-8 sequence at s (n bytes left), 0 if invalid. */
static size_t utf8_len(const unsigned char *s, size_t n)
{
    unsigned char c = s[0];
    if (c < 0x80)
        return 1;
    size_t len;
    unsigned char lo = 0x80, hi = 0xBF;
    if (c >= 0xC2 && c <= 0xDF)
        len = 2;
    else if (c >= 0xE0 && c <= 0xEF) {
        len = 3;
        if (c == 0xE0)
            lo = 0xA0;
        if (c == 0xED)
            hi = 0x9F; /* no surrogates */
    } else if (c >= 0xF0 && c <= 0xF4) {
        len = 4;
        if (c == 0xF0)
            lo = 0x90;
        if (c == 0xF4)
            hi = 0x8F;
    } else
        return 0;
    if (n < len || s[1] < lo || s[1] > hi)
        return 0;
    for (size_t k = 2; k < len; k++)
        if (s[k] < 0x80 || s[k] > 0xBF)
            return 0;
    return len;
}

/* Write n bytes of s as XML attribute text: markup characters escaped,
   characters XML 1.0 cannot carry (controls, invalid UTF-8) as '?'. */
static void xml_attr(FILE *f, const char *str, size_t n)
{
    const unsigned char *s = (const unsigned char *)str;
    for (size_t k = 0; k < n;) {
        unsigned char c = s[k];
        switch (c) {
        case '&': fputs("&amp;", f); break;
        case '<': fputs("&lt;", f); break;
        case '>': fputs("&gt;", f); break;
        case '"': fputs("&quot;", f); break;
        case '\'': fputs("&apos;", f); break;
        case '\t': fputs("&#9;", f); break;
        case '\n': fputs("&#10;", f); break;
        case '\r': fputs("&#13;", f); break;
        default:
            if (c < 0x20) {
                fputc('?', f);
            } else {
                size_t len = utf8_len(s + k, n - k);
                if (len == 0) {
                    fputc('?', f);
                } else {
                    fwrite(s + k, 1, len, f);
                    k += len;
                    continue;
                }
            }
        }
        k++;
    }
}

/* Longest file-name part made from a patch name: 63 name bytes, '_', index. */
#define VTK_STEM 96

/* stem: the patch name with every byte outside [A-Za-z0-9_-] replaced by '_'. */
static void sanitize(const char *name, size_t cap, char *stem)
{
    size_t n = strnlen(name, cap), k;
    for (k = 0; k < n && k + 1 < VTK_STEM; k++) {
        char c = name[k];
        int ok = (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') ||
                 c == '_' || c == '-';
        stem[k] = ok ? c : '_';
    }
    stem[k] = '\0';
}

/* 1 if `stem` is the sanitized name of a patch other than b (with
   final_before: for c < b, the final stem instead). */
static int stem_taken(const esg_patch_t *const *patches, size_t np, const char *stems, size_t b,
                      const char *stem, int final_before)
{
    for (size_t c = 0; c < np; c++) {
        char tmp[VTK_STEM];
        if (c == b)
            continue;
        const char *other = tmp;
        if (c < b && final_before)
            other = stems + VTK_STEM * c;
        else
            sanitize(patches[c]->name, sizeof patches[c]->name, tmp);
        if (strcmp(other, stem) == 0)
            return 1;
    }
    return 0;
}

/* File stems for every patch, stems[VTK_STEM * b]: the sanitized name, or,
   when it is empty or another patch's name sanitizes to it too,
   "<name>_<b>" (then "<name>_<b>_<t>", t = 1, 2, ..., until no other patch
   has or may take it). The stems are distinct. */
static void vtk_stems(const esg_patch_t *const *patches, size_t np, char *stems)
{
    for (size_t b = 0; b < np; b++) {
        char base[VTK_STEM], *sb = stems + VTK_STEM * b;
        sanitize(patches[b]->name, sizeof patches[b]->name, base);
        snprintf(sb, VTK_STEM, "%s", base);
        if (base[0] && !stem_taken(patches, np, stems, b, sb, 0))
            continue;
        snprintf(sb, VTK_STEM, "%.63s_%zu", base, b);
        for (unsigned t = 1; stem_taken(patches, np, stems, b, sb, 1); t++)
            snprintf(sb, VTK_STEM, "%.63s_%zu_%u", base, b, t);
    }
}

static void vtk_array(FILE *f, const char *name, const double *a, size_t stride, size_t n)
{
    fprintf(f, "        <DataArray type=\"Float64\" Name=\"%s\" format=\"ascii\">\n", name);
    for (size_t k = 0; k < n; k++)
        fprintf(f, "%s%.17g%s", k % VTK_PER_LINE ? " " : "          ", a[stride * k],
                (k + 1) % VTK_PER_LINE == 0 || k + 1 == n ? "\n" : "");
    fputs("        </DataArray>\n", f);
}

#define VTK_ZBLOCK ((size_t)1 << 20)   /* uncompressed bytes per zlib block */

/* Bytes [off, off + len) of the little-endian float64 stream of n records
   of `comps` doubles taken `stride` apart from a, into raw. */
static void vtk_pack(const double *a, size_t stride, size_t comps, size_t off, size_t len,
                     unsigned char *raw)
{
    for (size_t e = 0; e < len / 8; e++) {
        size_t x = off / 8 + e, k = x / comps, c = x % comps;
        uint64_t v;
        memcpy(&v, &a[stride * k + c], 8);
        for (int t = 0; t < 8; t++)
            raw[8 * e + (size_t)t] = (unsigned char)(v >> (8 * t));
    }
}

/* Block b of an array of `bytes` bytes, zlib-compressed into zbuf; its
   compressed size, or 0 when zlib fails. */
static size_t vtk_zblock(const double *a, size_t stride, size_t comps, size_t bytes, size_t b,
                         unsigned char *raw, unsigned char *zbuf)
{
    size_t off = b * VTK_ZBLOCK, len = bytes - off < VTK_ZBLOCK ? bytes - off : VTK_ZBLOCK;
    vtk_pack(a, stride, comps, off, len, raw);
    uLongf zl = compressBound(VTK_ZBLOCK);
    return compress2(zbuf, &zl, raw, (uLong)len, Z_DEFAULT_COMPRESSION) == Z_OK ? (size_t)zl : 0;
}

static void bs_u64(bsink_t *s, uint64_t v)
{
    bs_u32(s, (uint32_t)v);
    bs_u32(s, (uint32_t)(v >> 32));
}

/* One array of the appended section: n records of `comps` doubles taken
   `stride` apart from a. Raw: [uint64 bytes][float64 LE...]; zlib: the
   vtkZLibDataCompressor header [uint64 nblocks, block size, last block
   size, compressed size of each block (`sizes`)] then the blocks. */
static esg_status vtk_appended(bsink_t *s, const double *a, size_t stride, size_t comps,
                               size_t n, int zlib, unsigned char *raw, unsigned char *zbuf,
                               const uint64_t *sizes)
{
    const size_t bytes = 8 * comps * n;
    if (!zlib) {
        bs_u64(s, bytes);
        for (size_t k = 0; k < n; k++)
            for (size_t c = 0; c < comps; c++)
                bs_f64(s, a[stride * k + c]);
        return ESG_OK;
    }
    const size_t nblk = (bytes + VTK_ZBLOCK - 1) / VTK_ZBLOCK;
    bs_u64(s, nblk);
    bs_u64(s, VTK_ZBLOCK);
    bs_u64(s, nblk ? bytes - (nblk - 1) * VTK_ZBLOCK : 0);
    for (size_t b = 0; b < nblk; b++)
        bs_u64(s, sizes[b]);
    bs_flush(s);
    for (size_t b = 0; b < nblk; b++) {
        size_t zl = vtk_zblock(a, stride, comps, bytes, b, raw, zbuf);
        if (zl != sizes[b])
            return ESG_ENOMEM;
        fwrite(zbuf, 1, zl, s->f);
    }
    return ESG_OK;
}

/* Bytes the appended record of an array takes (offsets in the XML). */
static size_t vtk_record_bytes(size_t bytes, int zlib, const uint64_t *sizes)
{
    if (!zlib)
        return 8 + bytes;
    size_t nblk = bytes ? (bytes + VTK_ZBLOCK - 1) / VTK_ZBLOCK : 0, t = 8 * (3 + nblk);
    for (size_t b = 0; b < nblk; b++)
        t += sizes[b];
    return t;
}

static esg_status vtk_write_vts(const char *path, const esg_patch_t *p, esg_vtk_format fmt,
                                esg_error_t *err)
{
    size_t n = (size_t)p->I * (size_t)p->J;
    const int zlib = fmt == ESG_VTK_ZLIB;
    /* the arrays in file order: u, v, f, g (point data), then the points */
    const struct {
        const char *name;
        const double *a;
        size_t stride, comps;
    } arr[5] = {{"u", p->uv, 2, 1}, {"v", p->uv + 1, 2, 1}, {"f", p->f, 1, 1},
                {"g", p->g, 1, 1}, {NULL, p->xyz, 3, 3}};
    unsigned char *raw = NULL, *zbuf = NULL;
    uint64_t *sizes[5] = {NULL};
    size_t offset[5] = {0};
    esg_status st = ESG_OK;
    if (zlib) {
        raw = malloc(VTK_ZBLOCK);
        zbuf = malloc(compressBound(VTK_ZBLOCK));
        if (!raw || !zbuf)
            st = esg_error_set(err, ESG_ENOMEM, "VTK: out of memory");
        /* the compressed sizes, for the offsets: one dry compression pass */
        for (int q = 0; st == ESG_OK && q < 5; q++) {
            size_t bytes = 8 * arr[q].comps * n, nblk = (bytes + VTK_ZBLOCK - 1) / VTK_ZBLOCK;
            sizes[q] = calloc(nblk ? nblk : 1, sizeof *sizes[q]);
            if (!sizes[q]) {
                st = esg_error_set(err, ESG_ENOMEM, "VTK: out of memory");
                break;
            }
            for (size_t b = 0; b < nblk; b++)
                if (!(sizes[q][b] = vtk_zblock(arr[q].a, arr[q].stride, arr[q].comps, bytes, b,
                                               raw, zbuf))) {
                    st = esg_error_set(err, ESG_ENOMEM, "VTK: zlib failed");
                    break;
                }
        }
    }
    for (int q = 1; st == ESG_OK && q < 5; q++)
        offset[q] = offset[q - 1] + vtk_record_bytes(8 * arr[q - 1].comps * n, zlib, sizes[q - 1]);
    FILE *f = st == ESG_OK ? open_out(path, err) : NULL;
    if (!f) {
        st = st == ESG_OK ? ESG_EIO : st;
        goto done;
    }
    fprintf(f, "<?xml version=\"1.0\"?>\n"
               "<VTKFile type=\"StructuredGrid\" version=\"%s\" byte_order=\"LittleEndian\"%s%s>\n",
            fmt == ESG_VTK_ASCII ? "0.1" : "1.0",
            fmt == ESG_VTK_ASCII ? "" : " header_type=\"UInt64\"",
            zlib ? " compressor=\"vtkZLibDataCompressor\"" : "");
    fprintf(f, "  <StructuredGrid WholeExtent=\"0 %d 0 %d 0 0\">\n", p->I - 1, p->J - 1);
    fprintf(f, "    <Piece Extent=\"0 %d 0 %d 0 0\">\n", p->I - 1, p->J - 1);
    fputs("      <PointData Scalars=\"f\">\n", f);
    if (fmt == ESG_VTK_ASCII) {
        for (int q = 0; q < 4; q++)
            vtk_array(f, arr[q].name, arr[q].a, arr[q].stride, n);
        fputs("      </PointData>\n"
              "      <Points>\n"
              "        <DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"ascii\">\n",
              f);
        for (size_t k = 0; k < n; k++)
            fprintf(f, "          %.17g %.17g %.17g\n", p->xyz[3 * k], p->xyz[3 * k + 1],
                    p->xyz[3 * k + 2]);
        fputs("        </DataArray>\n"
              "      </Points>\n"
              "    </Piece>\n"
              "  </StructuredGrid>\n"
              "</VTKFile>\n",
              f);
    } else {
        for (int q = 0; q < 4; q++)
            fprintf(f, "        <DataArray type=\"Float64\" Name=\"%s\" format=\"appended\" "
                       "offset=\"%zu\"/>\n", arr[q].name, offset[q]);
        fprintf(f, "      </PointData>\n"
                   "      <Points>\n"
                   "        <DataArray type=\"Float64\" NumberOfComponents=\"3\" "
                   "format=\"appended\" offset=\"%zu\"/>\n"
                   "      </Points>\n"
                   "    </Piece>\n"
                   "  </StructuredGrid>\n"
                   "  <AppendedData encoding=\"raw\">\n   _",
                offset[4]);
        bsink_t s = {.f = f};
        for (int q = 0; q < 5 && st == ESG_OK; q++)
            if (vtk_appended(&s, arr[q].a, arr[q].stride, arr[q].comps, n, zlib, raw, zbuf,
                             sizes[q]) != ESG_OK)
                st = esg_error_set(err, ESG_ENOMEM, "VTK: zlib failed");
        bs_flush(&s);
        fputs("\n  </AppendedData>\n</VTKFile>\n", f);
    }
    if (st == ESG_OK)
        st = close_out(f, path, err);
    else
        fclose(f);
done:
    for (int q = 0; q < 5; q++)
        free(sizes[q]);
    free(raw);
    free(zbuf);
    return st;
}

static esg_status vtk_write_vtm(const char *path, const char *base,
                                const esg_patch_t *const *patches, size_t np, const char *stems,
                                esg_error_t *err)
{
    FILE *f = open_out(path, err);
    if (!f)
        return ESG_EIO;
    fputs("<?xml version=\"1.0\"?>\n"
          "<VTKFile type=\"vtkMultiBlockDataSet\" version=\"1.0\" byte_order=\"LittleEndian\">\n"
          "  <vtkMultiBlockDataSet>\n",
          f);
    for (size_t b = 0; b < np; b++) {
        const esg_patch_t *p = patches[b];
        fprintf(f, "    <DataSet index=\"%zu\" name=\"", b);
        xml_attr(f, p->name, strnlen(p->name, sizeof p->name));
        fputs("\" file=\"", f);
        xml_attr(f, base, strlen(base));
        fputc('_', f);
        fputs(stems + VTK_STEM * b, f);
        fputs(".vts\"/>\n", f);
    }
    fputs("  </vtkMultiBlockDataSet>\n"
          "</VTKFile>\n",
          f);
    return close_out(f, path, err);
}

esg_status esg_write_vtk(const char *dir, const char *base, const esg_patch_t *const *patches,
                         size_t np, esg_vtk_format fmt, esg_error_t *err)
{
    if (!dir || !*dir)
        return esg_error_set(err, ESG_EINVAL, "no VTK output directory");
    if (!base || !*base || strchr(base, '/'))
        return esg_error_set(err, ESG_EINVAL, "VTK base name '%s' must be non-empty, without '/'",
                             base ? base : "");
    esg_status st = check_patches(patches, np, 1, err);
    if (st != ESG_OK)
        return st;
    size_t cap = strlen(dir) + strlen(base) + VTK_STEM + 16;
    char *stems = malloc(np * VTK_STEM);
    char *path = malloc(cap);
    if (!stems || !path) {
        st = esg_error_set(err, ESG_ENOMEM, "VTK: out of memory");
        goto done;
    }
    vtk_stems(patches, np, stems);
    for (size_t b = 0; b < np; b++) {
        snprintf(path, cap, "%s/%s_%s.vts", dir, base, stems + VTK_STEM * b);
        if ((st = vtk_write_vts(path, patches[b], fmt, err)) != ESG_OK)
            goto done;
    }
    snprintf(path, cap, "%s/%s.vtm", dir, base);
    st = vtk_write_vtm(path, base, patches, np, stems, err);
done:
    free(stems);
    free(path);
    return st;
}

/* ------------------------------------------------------------------ */
/* VTK reader (our own .vts files)                                     */

static uint64_t le_u64(const unsigned char *b)
{
    uint64_t v = 0;
    for (int k = 7; k >= 0; k--)
        v = v << 8 | b[k];
    return v;
}

/* The DataArray tag `tag` (pointing at "<DataArray") of a .vts: its values
   (cnt doubles) into out[stride * (k / comps) + k % comps]. */
static esg_status vts_values(const char *text, size_t len, const char *tag, const char *path,
                             const char *what, size_t cnt, size_t comps, double *out,
                             size_t stride, esg_error_t *err)
{
    const char *end = strchr(tag, '>');
    if (!end)
        return esg_error_set(err, ESG_EINVAL, "%s: %s: unterminated DataArray", path, what);
    size_t taglen = (size_t)(end - tag);
    char head[512];
    snprintf(head, sizeof head, "%.*s", (int)(taglen < sizeof head ? taglen : sizeof head - 1),
             tag);
    if (!strstr(head, "type=\"Float64\""))
        return esg_error_set(err, ESG_EINVAL, "%s: %s: not Float64", path, what);
    if (strstr(head, "format=\"ascii\"")) {
        const char *q = end + 1;
        for (size_t k = 0; k < cnt; k++) {
            char *e;
            errno = 0;
            double v = strtod(q, &e);
            if (e == q || !isfinite(v))   /* ERANGE alone: a subnormal, read exactly */
                return esg_error_set(err, ESG_EINVAL, "%s: %s: value %zu is not a finite number",
                                     path, what, k);
            out[stride * (k / comps) + k % comps] = v;
            q = e;
        }
        return ESG_OK;
    }
    const char *o = strstr(head, "offset=\"");
    if (!strstr(head, "format=\"appended\"") || !o)
        return esg_error_set(err, ESG_EINVAL, "%s: %s: neither ascii nor appended", path, what);
    char *oe;
    unsigned long long off = strtoull(o + 8, &oe, 10);
    const char *ad = strstr(text, "<AppendedData encoding=\"raw\">");
    const char *us = ad ? strchr(ad, '_') : NULL;
    if (!us)
        return esg_error_set(err, ESG_EINVAL, "%s: no raw AppendedData", path);
    const unsigned char *base = (const unsigned char *)us + 1;
    size_t avail = len - (size_t)(base - (const unsigned char *)text);
    const size_t bytes = 8 * cnt;
    unsigned char *data = NULL;
    int zlib = strstr(text, "compressor=\"vtkZLibDataCompressor\"") != NULL;
    if (off > avail || avail - off < (zlib ? 24 : 8))
        return esg_error_set(err, ESG_EINVAL, "%s: %s: offset %llu past the data", path, what, off);
    const unsigned char *rec = base + off;
    size_t left = avail - (size_t)off;
    if (!zlib) {
        if (le_u64(rec) != bytes || left - 8 < bytes)
            return esg_error_set(err, ESG_EINVAL, "%s: %s: %llu bytes, expected %zu", path, what,
                                 (unsigned long long)le_u64(rec), bytes);
        for (size_t k = 0; k < cnt; k++) {
            uint64_t v = le_u64(rec + 8 + 8 * k);
            double x;
            memcpy(&x, &v, 8);
            out[stride * (k / comps) + k % comps] = x;
        }
        return ESG_OK;
    }
    uint64_t nblk = le_u64(rec), bsz = le_u64(rec + 8), last = le_u64(rec + 16);
    if (nblk > left / 8 || 24 + 8 * nblk > left || bsz == 0 || bsz > ((uint64_t)1 << 30) ||
        (nblk ? (nblk - 1) * bsz + last : 0) != bytes)
        return esg_error_set(err, ESG_EINVAL, "%s: %s: bad zlib header", path, what);
    data = malloc(bytes ? bytes : 1);
    if (!data)
        return esg_error_set(err, ESG_ENOMEM, "%s: out of memory", path);
    size_t at = 24 + 8 * (size_t)nblk, got = 0;
    esg_status st = ESG_OK;
    for (uint64_t b = 0; b < nblk && st == ESG_OK; b++) {
        uint64_t cz = le_u64(rec + 24 + 8 * b);
        uLongf want = (uLongf)(b + 1 == nblk ? last : bsz);
        if (cz > left - at || uncompress(data + got, &want, rec + at, (uLong)cz) != Z_OK ||
            want != (b + 1 == nblk ? last : bsz))
            st = esg_error_set(err, ESG_EINVAL, "%s: %s: zlib block %llu is corrupt", path, what,
                               (unsigned long long)b);
        at += (size_t)cz;
        got += want;
    }
    for (size_t k = 0; st == ESG_OK && k < cnt; k++) {
        uint64_t v = le_u64(data + 8 * k);
        double x;
        memcpy(&x, &v, 8);
        out[stride * (k / comps) + k % comps] = x;
    }
    free(data);
    return st;
}

esg_status esg_read_vts(const char *path, int I, int J, double *xyz, double *uv, double *f,
                        double *g, esg_error_t *err)
{
    char *text = NULL;
    size_t len = 0;
    esg_status st = esg_file_read(path, (size_t)1 << 36, &text, &len, err);
    if (st != ESG_OK) {
        esg_error_prefix(err, "'%s': ", path);
        return st;
    }
    char ext[96];
    snprintf(ext, sizeof ext, "WholeExtent=\"0 %d 0 %d 0 0\"", I - 1, J - 1);
    const size_t n = (size_t)I * (size_t)J;
    /* only the XML part is searched for tags: it ends where the data begin */
    const char *ad = strstr(text, "<AppendedData");
    size_t xml_end = ad ? (size_t)(ad - text) : len;
    char saved = text[xml_end];
    text[xml_end] = '\0';
    if (!strstr(text, ext))
        st = esg_error_set(err, ESG_EINVAL, "%s: not a %d x %d StructuredGrid", path, I, J);
    const char *tags[5] = {NULL};
    static const char *const names[4] = {"u", "v", "f", "g"};
    for (int q = 0; st == ESG_OK && q < 4; q++) {
        char key[32];
        snprintf(key, sizeof key, "Name=\"%s\"", names[q]);
        const char *k = strstr(text, key);
        const char *t = k ? k : NULL;
        while (t && t > text && strncmp(t, "<DataArray", 10) != 0)
            t--;
        if (!t || t == text)
            st = esg_error_set(err, ESG_EINVAL, "%s: no point array '%s'", path, names[q]);
        tags[q] = t;
    }
    const char *pts = st == ESG_OK ? strstr(text, "<Points>") : NULL;
    if (st == ESG_OK && (!pts || !(tags[4] = strstr(pts, "<DataArray"))))
        st = esg_error_set(err, ESG_EINVAL, "%s: no Points", path);
    text[xml_end] = saved;
    double *outs[5] = {uv, uv ? uv + 1 : NULL, f, g, xyz};
    const size_t stride[5] = {2, 2, 1, 1, 1}, comps[5] = {1, 1, 1, 1, 1};
    for (int q = 0; st == ESG_OK && q < 5; q++)
        if (outs[q])
            st = vts_values(text, len, tags[q], path, q < 4 ? names[q] : "Points",
                            q < 4 ? n : 3 * n, comps[q], outs[q], stride[q], err);
    free(text);
    return st;
}

int esg_grid_format_parse(const char *s, esg_p3d_format *p3d, esg_vtk_format *vtk)
{
    if (!s)
        return -1;
    if (strcmp(s, "ascii") == 0) {
        *p3d = ESG_P3D_ASCII;
        *vtk = ESG_VTK_ASCII;
    } else if (strcmp(s, "binary") == 0 || strcmp(s, "zlib") == 0) {
        *p3d = ESG_P3D_BINARY;
        *vtk = s[0] == 'z' ? ESG_VTK_ZLIB : ESG_VTK_BINARY;
    } else {
        return -1;
    }
    return 0;
}

esg_status esg_write_plot3d_meta(const char *path, const char *xyz_name, esg_p3d_format fmt,
                                 esg_error_t *err)
{
    if (strpbrk(xyz_name, "\"\\") || strlen(xyz_name) > 255)
        return esg_error_set(err, ESG_EINVAL, "Plot3D meta file: bad grid file name");
    FILE *f = open_out(path, err);
    if (!f)
        return ESG_EIO;
    fprintf(f,
            "{\n"
            "  \"auto-detect-format\": false,\n"
            "  \"format\": \"%s\",\n"
            "  \"byte-order\": \"little\",\n"
            "  \"precision\": 64,\n"
            "  \"multi-grid\": true,\n"
            "  \"language\": \"%s\",\n"
            "  \"blanking\": false,\n"
            "  \"2D\": false,\n"
            "  \"filenames\": [{\"time\": 0, \"xyz\": \"%s\"}]\n"
            "}\n",
            fmt == ESG_P3D_ASCII ? "ascii" : "binary",
            fmt == ESG_P3D_ASCII ? "C" : "fortran", xyz_name);
    return close_out(f, path, err);
}

