/* test_writer.c: Plot3D round trips, hostile Plot3D files, VTK XML structure. */
#include "esg_writer.h"

#include <check.h>
#include <dirent.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <unistd.h>

/* ------------------------------------------------------------------ */
/* Fixtures                                                            */

/* A hand-built patch (no esg_patch_new) whose values use the whole mantissa. */
static esg_patch_t *patch_new(const char *name, int I, int J, double seed)
{
    esg_patch_t *p = calloc(1, sizeof *p);
    ck_assert_ptr_nonnull(p);
    snprintf(p->name, sizeof p->name, "%s", name);
    p->I = I;
    p->J = J;
    size_t n = (size_t)I * (size_t)J;
    p->xyz = malloc(3 * n * sizeof(double));
    p->uv = malloc(2 * n * sizeof(double));
    p->f = malloc(n * sizeof(double));
    p->g = malloc(n * sizeof(double));
    ck_assert(p->xyz && p->uv && p->f && p->g);
    for (size_t k = 0; k < n; k++) {
        double t = (double)k + seed;
        p->xyz[3 * k] = sin(t) / 3.0;
        p->xyz[3 * k + 1] = -exp(t / 7.0) * 1e-7;
        p->xyz[3 * k + 2] = 1e5 * cos(t * t) + 1.0 / 7.0;
        p->uv[2 * k] = t / 11.0;
        p->uv[2 * k + 1] = sqrt(t + 1.0);
        p->f[k] = 1.0 + 0.1 * sin(3.0 * t);
        p->g[k] = 1.0 / (1.0 + t);
    }
    return p;
}

static void patch_free(esg_patch_t *p)
{
    free(p->xyz);
    free(p->uv);
    free(p->f);
    free(p->g);
    free(p);
}

static char tmpdir[64];

static void setup(void)
{
    snprintf(tmpdir, sizeof tmpdir, "/tmp/esg_test_writer_XXXXXX");
    ck_assert_ptr_nonnull(mkdtemp(tmpdir));
}

static void teardown(void)
{
    DIR *d = opendir(tmpdir);
    if (!d)
        return;
    struct dirent *e;
    char path[512];
    while ((e = readdir(d)) != NULL) {
        if (strcmp(e->d_name, ".") == 0 || strcmp(e->d_name, "..") == 0)
            continue;
        snprintf(path, sizeof path, "%s/%s", tmpdir, e->d_name);
        unlink(path);
    }
    closedir(d);
    rmdir(tmpdir);
}

static void tpath(char *out, size_t cap, const char *name)
{
    snprintf(out, cap, "%s/%s", tmpdir, name);
}

/* Whole file into a NUL-terminated buffer; caller frees. */
static char *slurp(const char *path, size_t *len)
{
    FILE *f = fopen(path, "rb");
    ck_assert_msg(f != NULL, "cannot open %s", path);
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    ck_assert(n >= 0);
    rewind(f);
    char *buf = malloc((size_t)n + 1);
    ck_assert_ptr_nonnull(buf);
    ck_assert_uint_eq(fread(buf, 1, (size_t)n, f), (size_t)n);
    buf[n] = '\0';
    fclose(f);
    if (len)
        *len = (size_t)n;
    return buf;
}

static void spit(const char *path, const void *buf, size_t len)
{
    FILE *f = fopen(path, "wb");
    ck_assert_ptr_nonnull(f);
    ck_assert_uint_eq(fwrite(buf, 1, len, f), len);
    ck_assert_int_eq(fclose(f), 0);
}

static uint32_t get_u32(const unsigned char *b)
{
    return (uint32_t)b[0] | (uint32_t)b[1] << 8 | (uint32_t)b[2] << 16 | (uint32_t)b[3] << 24;
}

static void put_u32(unsigned char *b, uint32_t v)
{
    for (int k = 0; k < 4; k++)
        b[k] = (unsigned char)(v >> (8 * k));
}

/* Reads `path` and expects status `want` (ESG_STATUS_COUNT: ESG_EIO or
   ESG_EINVAL), with the outputs left empty. */
static void expect_reject(const char *path, esg_p3d_format fmt, esg_status want, const char *why)
{
    size_t nb = 99;
    int *dims = (int *)&nb;
    double *xyz = (double *)&nb;
    esg_error_t err = {0};
    esg_status st = esg_read_plot3d(path, fmt, &nb, &dims, &xyz, &err);
    int match = want == ESG_STATUS_COUNT ? st == ESG_EIO || st == ESG_EINVAL : st == want;
    ck_assert_msg(match, "%s: status %s (%s), expected %s", why, esg_strerror(st), err.msg,
                  want == ESG_STATUS_COUNT ? "EIO or EINVAL" : esg_strerror(want));
    ck_assert_int_eq(err.status, st);
    ck_assert_msg(strlen(err.msg) > 0, "%s: empty message", why);
    ck_assert_uint_eq(nb, 0);
    ck_assert_ptr_null(dims);
    ck_assert_ptr_null(xyz);
}

/* Hostile-file tests run with 1 GiB of address space, so that an
   allocation sized by a forged count fails the test (ESG_ENOMEM instead of
   the expected status). ASan reserves terabytes of shadow, so not there. */
static void limit_memory(void)
{
#ifndef __SANITIZE_ADDRESS__
    struct rlimit rl = {.rlim_cur = (rlim_t)1 << 30, .rlim_max = (rlim_t)1 << 30};
    struct rlimit cur;
    if (getrlimit(RLIMIT_AS, &cur) == 0 && cur.rlim_cur > rl.rlim_cur)
        ck_assert_int_eq(setrlimit(RLIMIT_AS, &rl), 0);
#endif
}

/* Two blocks of different dims: 4 x 3 and 5 x 6. */
static esg_patch_t *two[2];
static const esg_patch_t *const *two_c = (const esg_patch_t *const *)two;

static void two_new(void)
{
    two[0] = patch_new("a", 4, 3, 0.25);
    two[1] = patch_new("b", 5, 6, 100.5);
}

static void two_free(void)
{
    patch_free(two[0]);
    patch_free(two[1]);
}

/* Size of the binary file of `two`: 12 + (8 + 24 nb) ... see GRIDFILES.md */
#define TWO_BIN_SIZE (12 + (8 + 12 * 2) + (8 + 24 * 12) + (8 + 24 * 30))

/* ------------------------------------------------------------------ */
/* Plot3D                                                              */

START_TEST(p3d_binary_roundtrip)
{
    two_new();
    char path[256];
    tpath(path, sizeof path, "g.xyz");
    esg_error_t err = {0};
    ck_assert_int_eq(esg_write_plot3d(path, two_c, 2, ESG_P3D_BINARY, &err), ESG_OK);

    size_t nb = 0;
    int *dims = NULL;
    double *xyz = NULL;
    ck_assert_int_eq(esg_read_plot3d(path, ESG_P3D_BINARY, &nb, &dims, &xyz, &err), ESG_OK);
    ck_assert_uint_eq(nb, 2);
    ck_assert_int_eq(dims[0], 4);
    ck_assert_int_eq(dims[1], 3);
    ck_assert_int_eq(dims[2], 5);
    ck_assert_int_eq(dims[3], 6);
    ck_assert_int_eq(memcmp(xyz, two[0]->xyz, 3 * 12 * sizeof(double)), 0);
    ck_assert_int_eq(memcmp(xyz + 3 * 12, two[1]->xyz, 3 * 30 * sizeof(double)), 0);
    free(dims);
    free(xyz);

    /* the byte layout of proto/GRIDFILES.md, decoded independently */
    size_t len;
    unsigned char *b = (unsigned char *)slurp(path, &len);
    ck_assert_uint_eq(len, TWO_BIN_SIZE);
    const uint32_t head[] = {4, 2, 4, 24, 4, 3, 1, 5, 6, 1, 24, 288};
    for (size_t k = 0; k < sizeof head / sizeof head[0]; k++)
        ck_assert_uint_eq(get_u32(b + 4 * k), head[k]);
    /* block 0 record: x of all nodes, then y, then z, little-endian float64 */
    for (int c = 0; c < 3; c++)
        for (size_t k = 0; k < 12; k++) {
            uint64_t v = 0, w;
            for (int t = 7; t >= 0; t--)
                v = v << 8 | b[48 + 8 * (12 * (size_t)c + k) + (size_t)t];
            memcpy(&w, &two[0]->xyz[3 * k + (size_t)c], 8);
            ck_assert_uint_eq(v, w);
        }
    ck_assert_uint_eq(get_u32(b + 48 + 288), 288);
    ck_assert_uint_eq(get_u32(b + 340), 720);
    ck_assert_uint_eq(get_u32(b + len - 4), 720);
    free(b);
    two_free();
}
END_TEST

START_TEST(p3d_ascii_roundtrip)
{
    two_new();
    char path[256];
    tpath(path, sizeof path, "g.p3d");
    esg_error_t err = {0};
    ck_assert_int_eq(esg_write_plot3d(path, two_c, 2, ESG_P3D_ASCII, &err), ESG_OK);
    char *text = slurp(path, NULL);
    ck_assert_msg(strncmp(text, "2\n4 3 1\n5 6 1\n", 14) == 0, "header: %.20s", text);
    free(text);

    size_t nb = 0;
    int *dims = NULL;
    double *xyz = NULL;
    ck_assert_int_eq(esg_read_plot3d(path, ESG_P3D_ASCII, &nb, &dims, &xyz, &err), ESG_OK);
    ck_assert_uint_eq(nb, 2);
    ck_assert_int_eq(dims[0], 4);
    ck_assert_int_eq(dims[1], 3);
    ck_assert_int_eq(dims[2], 5);
    ck_assert_int_eq(dims[3], 6);
    size_t exact = 0;
    for (int b = 0; b < 2; b++) {
        const double *ref = two[b]->xyz, *got = xyz + (b ? 3 * 12 : 0);
        size_t n = b ? 90 : 36;
        for (size_t k = 0; k < n; k++) {
            ck_assert_double_le(fabs(got[k] - ref[k]), 1e-15 * fabs(ref[k]));
            exact += got[k] == ref[k];
        }
    }
    ck_assert_uint_eq(exact, 126); /* %.17g round-trips every double */
    free(dims);
    free(xyz);
    two_free();
}
END_TEST

START_TEST(p3d_binary_truncated)
{
    two_new();
    char path[256], cut[256];
    tpath(path, sizeof path, "g.xyz");
    tpath(cut, sizeof cut, "cut.xyz");
    esg_error_t err = {0};
    ck_assert_int_eq(esg_write_plot3d(path, two_c, 2, ESG_P3D_BINARY, &err), ESG_OK);
    size_t len;
    char *b = slurp(path, &len);
    /* every proper prefix: the file ends before its declared content */
    for (size_t L = 0; L < len; L++) {
        char why[64];
        snprintf(why, sizeof why, "prefix of %zu bytes", L);
        spit(cut, b, L);
        expect_reject(cut, ESG_P3D_BINARY, ESG_EIO, why);
    }
    free(b);
    two_free();
}
END_TEST

START_TEST(p3d_binary_corrupt)
{
    two_new();
    char path[256], bad[256];
    tpath(path, sizeof path, "g.xyz");
    tpath(bad, sizeof bad, "bad.xyz");
    esg_error_t err = {0};
    ck_assert_int_eq(esg_write_plot3d(path, two_c, 2, ESG_P3D_BINARY, &err), ESG_OK);
    size_t len;
    unsigned char *orig = (unsigned char *)slurp(path, &len);
    unsigned char *b = malloc(len + 8);
    ck_assert_ptr_nonnull(b);
    limit_memory();

    /* byte offset, new int32 value, expected status */
    static const struct {
        size_t at;
        uint32_t v;
        esg_status want;
        const char *why;
    } cases[] = {
        {0, 8, ESG_EINVAL, "first marker"},
        {0, 0x04000000, ESG_EINVAL, "big-endian marker"},
        {4, 0, ESG_EINVAL, "zero blocks"},
        {4, 0xffffffff, ESG_EINVAL, "negative block count"},
        {4, 0x7fffffff, ESG_EIO, "huge block count"},
        {4, 3, ESG_EINVAL, "block count disagrees with record 2"},
        {8, 5, ESG_EINVAL, "trailing marker of record 1"},
        {12, 36, ESG_EINVAL, "leading marker of record 2"},
        {16, 0, ESG_EINVAL, "I = 0"},
        {16, 0xfffffffc, ESG_EINVAL, "I = -4"},
        {16, 0x7fffffff, ESG_EINVAL, "I = 2^31-1 (record too long)"},
        {16, 100000, ESG_EIO, "I = 100000: declares more than the file holds"},
        {16, 2, ESG_EINVAL, "I = 2: file longer than declared"},
        {24, 2, ESG_EINVAL, "K = 2"},
        {40, 23, ESG_EINVAL, "trailing marker of record 2"},
        {44, 287, ESG_EINVAL, "leading marker of block 0"},
        {44 + 4 + 288, 0, ESG_EINVAL, "trailing marker of block 0"},
        {340, 0x80000000, ESG_EINVAL, "negative marker of block 1"},
        {TWO_BIN_SIZE - 4, 721, ESG_EINVAL, "trailing marker of block 1"},
    };
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
        memcpy(b, orig, len);
        put_u32(b + cases[c].at, cases[c].v);
        spit(bad, b, len);
        expect_reject(bad, ESG_P3D_BINARY, cases[c].want, cases[c].why);
    }

    /* a NaN coordinate (y of block 1, node 3) */
    memcpy(b, orig, len);
    put_u32(b + 344 + 8 * (30 + 3), 0);
    put_u32(b + 344 + 8 * (30 + 3) + 4, 0x7ff80000);
    spit(bad, b, len);
    expect_reject(bad, ESG_P3D_BINARY, ESG_EINVAL, "NaN coordinate");

    /* trailing bytes after a valid file */
    memcpy(b, orig, len);
    memset(b + len, 0, 8);
    spit(bad, b, len + 8);
    expect_reject(bad, ESG_P3D_BINARY, ESG_EINVAL, "trailing bytes");

    /* an ASCII file read as binary, and the binary one read as ASCII */
    tpath(bad, sizeof bad, "g.p3d");
    ck_assert_int_eq(esg_write_plot3d(bad, two_c, 2, ESG_P3D_ASCII, &err), ESG_OK);
    expect_reject(bad, ESG_P3D_BINARY, ESG_EINVAL, "ASCII as binary");
    expect_reject(path, ESG_P3D_ASCII, ESG_EINVAL, "binary as ASCII");

    /* every single-byte corruption: caught, unless it is a data byte and the
       changed double is still finite (then the grid is valid) */
    tpath(bad, sizeof bad, "bad.xyz");
    size_t ok = 0;
    for (size_t k = 0; k < len; k++) {
        memcpy(b, orig, len);
        b[k] ^= 0xA5;
        spit(bad, b, len);
        size_t d0 = 0;
        int data = 0;
        if (k >= 48 && k < 48 + 288)
            data = 1, d0 = 48;
        if (k >= 344 && k < 344 + 720)
            data = 1, d0 = 344;
        int valid = 0;
        if (data) {
            size_t at = d0 + (k - d0) / 8 * 8;
            uint64_t v = 0;
            double x;
            for (int t = 7; t >= 0; t--)
                v = v << 8 | b[at + (size_t)t];
            memcpy(&x, &v, 8);
            valid = isfinite(x);
        }
        size_t nb = 0;
        int *dims = NULL;
        double *xyz = NULL;
        esg_status st = esg_read_plot3d(bad, ESG_P3D_BINARY, &nb, &dims, &xyz, &err);
        ck_assert_msg(valid ? st == ESG_OK : st == ESG_EIO || st == ESG_EINVAL,
                      "byte %zu: %s (%s)", k, esg_strerror(st), err.msg);
        if (st == ESG_OK) {
            ok++;
            ck_assert_uint_eq(nb, 2);
        }
        free(dims);
        free(xyz);
    }
    ck_assert_uint_ge(ok, 900); /* most flips of data bytes leave a finite value */
    free(b);
    free(orig);
    two_free();
}
END_TEST

START_TEST(p3d_ascii_hostile)
{
    static const struct {
        const char *text;
        esg_status want;
        const char *why;
    } cases[] = {
        {"", ESG_EIO, "empty file"},
        {"  \n\n", ESG_EIO, "blank file"},
        {"abc\n", ESG_EINVAL, "not a number"},
        {"0\n", ESG_EINVAL, "zero blocks"},
        {"-1\n1 1 1\n0 0 0\n", ESG_EINVAL, "negative block count"},
        {"999999999\n1 1 1\n", ESG_EIO, "block count larger than the file"},
        {"99999999999999999999999\n", ESG_EINVAL, "block count overflows"},
        {"1\n100000 100000 1\n1 2 3\n", ESG_EIO, "dims larger than the file"},
        {"1\n2147483647 2147483647 1\n", ESG_EIO, "dims of 2^62 nodes"},
        {"1\n2147483648 1 1\n0 0 0\n", ESG_EINVAL, "I beyond int32"},
        {"1\n2 1 2\n1 2 3 4 5 6\n", ESG_EINVAL, "K = 2"},
        {"1\n0 1 1\n", ESG_EINVAL, "I = 0"},
        {"1\n-2 1 1\n1 2 3 4 5 6\n", ESG_EINVAL, "I = -2"},
        {"1\n2.5 1 1\n1 2 3 4 5 6\n", ESG_EINVAL, "fractional I"},
        {"1\n2 1\n", ESG_EIO, "header cut short"},
        {"1\n2 1 1\n1 2 3 4 5\n", ESG_EIO, "one value missing"},
        {"1\n2 1 1\n1 2 3 4 5          \n\n\n\n", ESG_EIO, "one value missing, padded"},
        {"1\n2 1 1\n1 2 3 4 5 6 7\n", ESG_EINVAL, "one value too many"},
        {"1\n2 1 1\n1 2 3 4 5 nan\n", ESG_EINVAL, "NaN"},
        {"1\n2 1 1\n1 2 3 4 5 1e999\n", ESG_EINVAL, "overflowing value"},
        {"1\n2 1 1\n1 2 3 4 5 6x\n", ESG_EINVAL, "junk after a number"},
        {"1\n2 1 1\n1 2 3 4 5 "
         "1000000000000000000000000000000000000000000000000000000000000000000000000\n",
         ESG_EINVAL, "token too long"},
    };
    char path[256];
    tpath(path, sizeof path, "h.p3d");
    limit_memory();
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
        spit(path, cases[c].text, strlen(cases[c].text));
        expect_reject(path, ESG_P3D_ASCII, cases[c].want, cases[c].why);
    }

    /* a minimal valid file: one 2 x 1 block */
    const char *good = "1\n2 1 1\n1 2\n-3.5 4\n5e-3 6\n";
    spit(path, good, strlen(good));
    size_t nb = 0;
    int *dims = NULL;
    double *xyz = NULL;
    esg_error_t err = {0};
    ck_assert_int_eq(esg_read_plot3d(path, ESG_P3D_ASCII, &nb, &dims, &xyz, &err), ESG_OK);
    ck_assert_uint_eq(nb, 1);
    ck_assert_int_eq(dims[0], 2);
    ck_assert_int_eq(dims[1], 1);
    const double want[6] = {1, -3.5, 5e-3, 2, 4, 6}; /* interleaved per node */
    for (int k = 0; k < 6; k++)
        ck_assert_double_eq(xyz[k], want[k]);
    free(dims);
    free(xyz);

    /* every prefix of a written file that cuts before the last number fails */
    esg_patch_t *p = patch_new("p", 3, 3, 1.0);
    const esg_patch_t *pp[1] = {p};
    char full[256];
    tpath(full, sizeof full, "full.p3d");
    ck_assert_int_eq(esg_write_plot3d(full, pp, 1, ESG_P3D_ASCII, &err), ESG_OK);
    size_t len;
    char *text = slurp(full, &len);
    size_t last = len - 1;
    while (last > 0 && text[last - 1] != ' ' && text[last - 1] != '\n')
        last--;
    for (size_t L = 0; L < last; L++) {
        char why[64];
        snprintf(why, sizeof why, "prefix of %zu bytes", L);
        spit(path, text, L);
        /* cut between numbers: the file ends early; inside one: a part
           like "-" or "1e" may also be rejected as not a number */
        int boundary = L == 0 || text[L - 1] == ' ' || text[L - 1] == '\n';
        expect_reject(path, ESG_P3D_ASCII, boundary ? ESG_EIO : ESG_STATUS_COUNT, why);
    }
    free(text);
    patch_free(p);
}
END_TEST

START_TEST(p3d_io_errors)
{
    two_new();
    esg_error_t err = {0};
    char path[256];
    /* missing file, a directory */
    tpath(path, sizeof path, "none.xyz");
    expect_reject(path, ESG_P3D_BINARY, ESG_EIO, "missing file");
    size_t nb;
    int *dims;
    double *xyz;
    ck_assert_int_eq(esg_read_plot3d(path, ESG_P3D_ASCII, &nb, &dims, &xyz, &err), ESG_EIO);
    ck_assert_ptr_nonnull(strstr(err.msg, path));
    expect_reject(tmpdir, ESG_P3D_BINARY, ESG_EIO, "directory");

    /* cannot create: the message names the path */
    tpath(path, sizeof path, "no/such/dir/g.xyz");
    ck_assert_int_eq(esg_write_plot3d(path, two_c, 2, ESG_P3D_BINARY, &err), ESG_EIO);
    ck_assert_ptr_nonnull(strstr(err.msg, path));
    /* write failure at flush or close */
    if (access("/dev/full", W_OK) == 0) {
        for (int fmt = 0; fmt < 2; fmt++) {
            memset(&err, 0, sizeof err);
            ck_assert_int_eq(esg_write_plot3d("/dev/full", two_c, 2, (esg_p3d_format)fmt, &err),
                             ESG_EIO);
            ck_assert_ptr_nonnull(strstr(err.msg, "/dev/full"));
        }
    }
    /* invalid input never reaches the file */
    tpath(path, sizeof path, "nan.xyz");
    ck_assert_int_eq(esg_write_plot3d(path, two_c, 0, ESG_P3D_BINARY, &err), ESG_EINVAL);
    two[1]->xyz[7] = NAN;
    ck_assert_int_eq(esg_write_plot3d(path, two_c, 2, ESG_P3D_ASCII, &err), ESG_EINVAL);
    ck_assert_ptr_nonnull(strstr(err.msg, "patch 1"));
    ck_assert_int_eq(access(path, F_OK), -1);
    two_free();
}
END_TEST

/* ------------------------------------------------------------------ */
/* Minimal XML checks                                                   */

/* 1 if `s` is well-formed for the subset VTK files use: one root element,
   balanced tags, quoted attributes, only known entities in text. */
static int xml_wellformed(const char *s, char *why, size_t cap)
{
    char stack[32][64];
    int depth = 0, roots = 0;
    const char *p = s;
    while (*p) {
        if (*p == '&') {
            static const char *ents[] = {"&amp;", "&lt;", "&gt;", "&quot;", "&apos;"};
            int ok = 0;
            for (int e = 0; e < 5; e++)
                ok |= strncmp(p, ents[e], strlen(ents[e])) == 0;
            ok |= p[1] == '#';
            if (!ok) {
                snprintf(why, cap, "bad entity at %.10s", p);
                return 0;
            }
            p++;
            continue;
        }
        if (*p == '>') {
            snprintf(why, cap, "stray '>'");
            return 0;
        }
        if (*p != '<') {
            p++;
            continue;
        }
        if (p[1] == '?') {
            const char *e = strstr(p, "?>");
            if (!e || p != s) {
                snprintf(why, cap, "bad declaration");
                return 0;
            }
            p = e + 2;
            continue;
        }
        int closing = p[1] == '/';
        const char *n = p + 1 + closing;
        size_t nl = strcspn(n, " \t\n/>");
        if (nl == 0 || nl >= 64) {
            snprintf(why, cap, "bad tag name");
            return 0;
        }
        /* to the end of the tag, skipping quoted attribute values */
        const char *q = n + nl;
        while (*q && *q != '>') {
            if (*q == '"') {
                const char *e = strchr(q + 1, '"');
                if (!e || memchr(q + 1, '<', (size_t)(e - q - 1))) {
                    snprintf(why, cap, "bad attribute");
                    return 0;
                }
                q = e;
            } else if (*q == '<' || *q == '\'' || *q == '&') {
                snprintf(why, cap, "bad character in tag");
                return 0;
            }
            q++;
        }
        if (!*q) {
            snprintf(why, cap, "unterminated tag");
            return 0;
        }
        if (closing) {
            if (depth == 0 || strlen(stack[depth - 1]) != nl ||
                strncmp(stack[depth - 1], n, nl) != 0) {
                snprintf(why, cap, "mismatched </%.*s>", (int)nl, n);
                return 0;
            }
            depth--;
        } else {
            if (depth == 0)
                roots++;
            if (q[-1] != '/') {
                if (depth == 32)
                    return 0;
                memcpy(stack[depth], n, nl);
                stack[depth][nl] = '\0';
                depth++;
            }
        }
        p = q + 1;
    }
    if (depth != 0 || roots != 1) {
        snprintf(why, cap, "depth %d, %d roots at the end", depth, roots);
        return 0;
    }
    return 1;
}

/* The numbers between the '>' ending the tag at `tag` and the next '<'. */
static size_t numbers_after(const char *tag, double *out, size_t cap)
{
    const char *p = strchr(tag, '>');
    ck_assert_ptr_nonnull(p);
    p++;
    const char *end = strchr(p, '<');
    ck_assert_ptr_nonnull(end);
    size_t n = 0;
    for (;;) {
        while (p < end && strchr(" \t\n", *p))
            p++;
        if (p >= end)
            break;
        char *e;
        double x = strtod(p, &e);
        ck_assert_msg(e > p && e <= end, "not a number at %.10s", p);
        if (n < cap)
            out[n] = x;
        n++;
        p = e;
    }
    return n;
}

static void check_vts(const char *path, const esg_patch_t *p)
{
    char *x = slurp(path, NULL), why[128] = "";
    ck_assert_msg(xml_wellformed(x, why, sizeof why), "%s: %s", path, why);
    char ext[64];
    snprintf(ext, sizeof ext, "WholeExtent=\"0 %d 0 %d 0 0\"", p->I - 1, p->J - 1);
    ck_assert_ptr_nonnull(strstr(x, ext));
    ck_assert_ptr_nonnull(strstr(x, "<VTKFile type=\"StructuredGrid\""));
    size_t n = (size_t)p->I * (size_t)p->J;
    double *v = malloc(3 * n * sizeof(double));
    ck_assert_ptr_nonnull(v);

    const char *pts = strstr(x, "<Points>");
    ck_assert_ptr_nonnull(pts);
    const char *da = strstr(pts, "<DataArray");
    ck_assert_ptr_nonnull(da);
    ck_assert_ptr_nonnull(strstr(da, "NumberOfComponents=\"3\""));
    ck_assert_uint_eq(numbers_after(da, v, 3 * n), 3 * n);
    ck_assert_int_eq(memcmp(v, p->xyz, 3 * n * sizeof(double)), 0);

    const char *names[4] = {"u", "v", "f", "g"};
    for (int a = 0; a < 4; a++) {
        char key[64];
        snprintf(key, sizeof key, "Name=\"%s\"", names[a]);
        const char *t = strstr(x, key);
        ck_assert_msg(t != NULL, "%s: no array %s", path, names[a]);
        const char *open = t;
        while (open > x && *open != '<')
            open--;
        const char *head = "<DataArray type=\"Float64\" ";
        ck_assert_int_eq(strncmp(open, head, strlen(head)), 0);
        ck_assert_uint_eq(numbers_after(t, v, n), n);
        for (size_t k = 0; k < n; k++) {
            double want = a < 2 ? p->uv[2 * k + (size_t)a] : a == 2 ? p->f[k] : p->g[k];
            ck_assert_double_eq(v[k], want);
        }
    }
    free(v);
    free(x);
}

static void maybe_xmllint(const char *path)
{
    if (access("/usr/bin/xmllint", X_OK) != 0)
        return;
    char cmd[512];
    snprintf(cmd, sizeof cmd, "/usr/bin/xmllint --noout '%s' 2>/dev/null", path);
    ck_assert_msg(system(cmd) == 0, "xmllint rejects %s", path);
}

START_TEST(vtk_files)
{
    esg_patch_t *p[4] = {
        patch_new("wing", 4, 3, 0.5),
        patch_new("fuse lage<&>\"'", 3, 5, 7.0),
        patch_new("caf\xc3\xa9\xff", 3, 3, 2.0), /* UTF-8 e-acute, then an invalid byte */
        /* bad continuation, overlong, surrogate, 4-byte U+1F600, control */
        patch_new("x\xe2\x28\xa1y\xe0\x80\xaf\xed\xa0\x80\xf0\x9f\x98\x80\x01", 3, 3, 3.0),
    };
    const esg_patch_t *const *pc = (const esg_patch_t *const *)p;
    esg_error_t err = {0};
    ck_assert_int_eq(esg_write_vtk(tmpdir, "grid", pc, 4, ESG_VTK_ASCII, &err), ESG_OK);

    const char *files[4] = {"grid_wing.vts", "grid_fuse_lage_____.vts", "grid_caf___.vts",
                            "grid_x___y___________.vts"};
    char path[256];
    for (int b = 0; b < 4; b++) {
        tpath(path, sizeof path, files[b]);
        check_vts(path, p[b]);
        maybe_xmllint(path);
    }

    tpath(path, sizeof path, "grid.vtm");
    char *x = slurp(path, NULL), why[128] = "";
    ck_assert_msg(xml_wellformed(x, why, sizeof why), "vtm: %s", why);
    ck_assert_ptr_nonnull(strstr(x, "<VTKFile type=\"vtkMultiBlockDataSet\""));
    ck_assert_ptr_nonnull(strstr(x, "<DataSet index=\"0\" name=\"wing\" file=\"grid_wing.vts\"/>"));
    ck_assert_ptr_nonnull(strstr(x, "<DataSet index=\"1\" name=\"fuse lage&lt;&amp;&gt;&quot;"
                                    "&apos;\" file=\"grid_fuse_lage_____.vts\"/>"));
    ck_assert_ptr_nonnull(
        strstr(x, "<DataSet index=\"2\" name=\"caf\xc3\xa9?\" file=\"grid_caf___.vts\"/>"));
    ck_assert_ptr_nonnull(strstr(x, "<DataSet index=\"3\" name=\"x?(?y??????\xf0\x9f\x98\x80?\" "
                                    "file=\"grid_x___y___________.vts\"/>"));
    /* exactly 4 data sets */
    size_t count = 0;
    for (const char *q = x; (q = strstr(q, "<DataSet ")) != NULL; q++)
        count++;
    ck_assert_uint_eq(count, 4);
    free(x);
    maybe_xmllint(path);
    for (int b = 0; b < 4; b++)
        patch_free(p[b]);
}
END_TEST

START_TEST(vtk_name_collisions)
{
    /* "a b" and "a_b" sanitize alike; "a_b_1" is taken by a real name */
    esg_patch_t *p[4] = {
        patch_new("a b", 3, 3, 0.0),
        patch_new("a_b", 3, 3, 1.0),
        patch_new("a_b_1", 3, 3, 2.0),
        patch_new("", 3, 3, 3.0),
    };
    const esg_patch_t *const *pc = (const esg_patch_t *const *)p;
    esg_error_t err = {0};
    ck_assert_int_eq(esg_write_vtk(tmpdir, "m", pc, 4, ESG_VTK_ASCII, &err), ESG_OK);
    const char *files[4] = {"m_a_b_0.vts", "m_a_b_1_1.vts", "m_a_b_1.vts", "m__3.vts"};
    char path[256];
    for (int b = 0; b < 4; b++) {
        tpath(path, sizeof path, files[b]);
        check_vts(path, p[b]);
    }
    tpath(path, sizeof path, "m.vtm");
    char *x = slurp(path, NULL);
    for (int b = 0; b < 4; b++) {
        char ref[128];
        snprintf(ref, sizeof ref, "index=\"%d\" name=\"%s\" file=\"%s\"/>", b, p[b]->name,
                 files[b]);
        ck_assert_msg(strstr(x, ref) != NULL, "vtm lacks %s", ref);
    }
    free(x);
    for (int b = 0; b < 4; b++)
        patch_free(p[b]);
}
END_TEST

START_TEST(vtk_errors)
{
    esg_patch_t *p = patch_new("w", 3, 3, 0.0);
    const esg_patch_t *pc[1] = {p};
    esg_error_t err = {0};
    char dir[256];
    tpath(dir, sizeof dir, "missing");
    ck_assert_int_eq(esg_write_vtk(dir, "grid", pc, 1, ESG_VTK_ASCII, &err), ESG_EIO);
    ck_assert_ptr_nonnull(strstr(err.msg, "missing/grid_w.vts"));
    ck_assert_int_eq(esg_write_vtk(tmpdir, "a/b", pc, 1, ESG_VTK_ASCII, &err), ESG_EINVAL);
    ck_assert_int_eq(esg_write_vtk(tmpdir, "", pc, 1, ESG_VTK_ASCII, &err), ESG_EINVAL);
    ck_assert_int_eq(esg_write_vtk(tmpdir, "grid", pc, 0, ESG_VTK_ASCII, &err), ESG_EINVAL);
    p->f[4] = INFINITY;
    ck_assert_int_eq(esg_write_vtk(tmpdir, "grid", pc, 1, ESG_VTK_ASCII, &err), ESG_EINVAL);
    ck_assert_ptr_nonnull(strstr(err.msg, "f[4]"));
    double *g = p->g;
    p->f[4] = 1.0;
    p->g = NULL;
    ck_assert_int_eq(esg_write_vtk(tmpdir, "grid", pc, 1, ESG_VTK_ASCII, &err), ESG_EINVAL);
    p->g = g;
    patch_free(p);
}
END_TEST

/* Every VTK format reads back bit for bit (esg_read_vts); the binary ones
   are smaller than text, and zlib arrays span several 1 MiB blocks. */
START_TEST(vtk_binary_round_trip)
{
    esg_patch_t *p = patch_new("wing", 301, 200, 0.25);   /* xyz: 1.4 MB, 2 zlib blocks */
    size_t n = (size_t)p->I * (size_t)p->J;
    for (size_t k = 0; k < n; k++)   /* patch_new's exp(k / 7) overflows this far */
        p->xyz[3 * k + 1] = -exp(fmod((double)k, 50.0) / 7.0) * 1e-7;
    p->xyz[0] = -0.0;
    p->xyz[1] = 4.9e-324;            /* subnormal */
    p->uv[3] = 1.7976931348623157e308;
    const esg_patch_t *const *pc = (const esg_patch_t *const *)&p;
    static const esg_vtk_format fmts[3] = {ESG_VTK_ASCII, ESG_VTK_BINARY, ESG_VTK_ZLIB};
    static const char *const names[3] = {"ascii", "raw", "zlib"};
    long size[3];
    double *xyz = malloc(3 * n * sizeof *xyz), *uv = malloc(2 * n * sizeof *uv);
    double *f = malloc(n * sizeof *f), *g = malloc(n * sizeof *g);
    ck_assert(xyz && uv && f && g);
    for (int q = 0; q < 3; q++) {
        esg_error_t err = {0};
        ck_assert_int_eq(esg_write_vtk(tmpdir, names[q], pc, 1, fmts[q], &err), ESG_OK);
        char path[256];
        snprintf(path, sizeof path, "%s/%s_wing.vts", tmpdir, names[q]);
        struct stat sb;
        ck_assert_int_eq(stat(path, &sb), 0);
        size[q] = (long)sb.st_size;
        memset(xyz, 0, 3 * n * sizeof *xyz);
        ck_assert_msg(esg_read_vts(path, p->I, p->J, xyz, uv, f, g, &err) == ESG_OK, "%s: %s",
                      names[q], err.msg);
        ck_assert_msg(memcmp(xyz, p->xyz, 3 * n * sizeof *xyz) == 0, "%s: xyz", names[q]);
        ck_assert_msg(memcmp(uv, p->uv, 2 * n * sizeof *uv) == 0, "%s: uv", names[q]);
        ck_assert_msg(memcmp(f, p->f, n * sizeof *f) == 0, "%s: f", names[q]);
        ck_assert_msg(memcmp(g, p->g, n * sizeof *g) == 0, "%s: g", names[q]);
        /* the wrong dims are refused */
        ck_assert_int_eq(esg_read_vts(path, p->I + 1, p->J, xyz, NULL, NULL, NULL, &err),
                         ESG_EINVAL);
        if (q > 0) {
            /* a cut file is an error, not a crash */
            char cut[256];
            snprintf(cut, sizeof cut, "%s/cut_%s.vts", tmpdir, names[q]);
            FILE *in = fopen(path, "rb"), *out = fopen(cut, "wb");
            ck_assert(in && out);
            for (long k = 0; k < size[q] / 2; k++)
                fputc(fgetc(in), out);
            fclose(in);
            fclose(out);
            ck_assert_int_eq(esg_read_vts(cut, p->I, p->J, xyz, uv, f, g, &err), ESG_EINVAL);
        }
    }
    /* raw: 7 doubles a node + headers; text is more than twice that */
    ck_assert_int_lt(size[1], (long)(7 * 8 * n + 2048));
    ck_assert_int_gt(size[0], 2 * size[1]);
    ck_assert_int_lt(size[2], size[1]);
    fprintf(stderr, "vts 301x200: ascii %ld bytes (%.1f a node), raw %ld (%.1f), zlib %ld (%.1f)\n",
            size[0], (double)size[0] / n, size[1], (double)size[1] / n, size[2],
            (double)size[2] / n);
    free(xyz);
    free(uv);
    free(f);
    free(g);
    patch_free(p);
}
END_TEST

static Suite *writer_suite(void)
{
    Suite *s = suite_create("writer");
    TCase *tc = tcase_create("plot3d");
    tcase_add_checked_fixture(tc, setup, teardown);
    tcase_add_test(tc, p3d_binary_roundtrip);
    tcase_add_test(tc, p3d_ascii_roundtrip);
    tcase_add_test(tc, p3d_binary_truncated);
    tcase_add_test(tc, p3d_binary_corrupt);
    tcase_add_test(tc, p3d_ascii_hostile);
    tcase_add_test(tc, p3d_io_errors);
    tcase_set_timeout(tc, 60);
    suite_add_tcase(s, tc);
    tc = tcase_create("vtk");
    tcase_add_checked_fixture(tc, setup, teardown);
    tcase_add_test(tc, vtk_files);
    tcase_add_test(tc, vtk_name_collisions);
    tcase_add_test(tc, vtk_errors);
    tcase_add_test(tc, vtk_binary_round_trip);
    tcase_set_timeout(tc, 120);   /* 60000 nodes in three encodings, under ASan too */
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(writer_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
