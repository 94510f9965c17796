/* esg_file.c: whole-file reading, mkdir -p, text files (esg_file.h). */
#include "esg_file.h"

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

esg_status esg_file_read(const char *path, size_t max, char **out, size_t *len,
                         esg_error_t *err)
{
    *out = NULL;
    if (len)
        *len = 0;
    FILE *fp = fopen(path, "rb");
    if (!fp)
        return esg_error_set(err, ESG_EIO, "cannot open: %s", strerror(errno));
    size_t cap = 0, n = 0;   /* buf holds cap bytes of data and the NUL */
    char *buf = NULL;
    esg_status st = ESG_OK;
    for (;;) {
        if (n == cap) {
            if (cap > max) {
                st = esg_error_set(err, ESG_ELIMIT, "file is larger than %zu bytes", max);
                break;
            }
            /* grow by doubling, to one byte past max at most (which says
               "too large" without reading the rest) */
            size_t nc = cap ? 2 * cap : (size_t)1 << 16;
            if (nc > max)
                nc = max + 1;
            char *nb = realloc(buf, nc + 1);
            if (!nb) {
                st = esg_error_set(err, ESG_ENOMEM, "out of memory reading the file");
                break;
            }
            buf = nb;
            cap = nc;
        }
        size_t got = fread(buf + n, 1, cap - n, fp);
        n += got;
        if (got == 0) {
            if (ferror(fp))
                st = esg_error_set(err, ESG_EIO, "cannot read: %s", strerror(errno));
            break;
        }
    }
    fclose(fp);
    if (st != ESG_OK) {
        free(buf);
        return st;
    }
    buf[n] = '\0';
    *out = buf;
    if (len)
        *len = n;
    return ESG_OK;
}

esg_status esg_file_mkdirs(const char *dir, esg_error_t *err)
{
    size_t n = strlen(dir);
    char *p = malloc(n + 1);
    if (!p)
        return esg_error_set(err, ESG_ENOMEM, "%s: out of memory", dir);
    memcpy(p, dir, n + 1);
    for (size_t k = 1; k <= n; k++) {
        if (p[k] != '/' && p[k] != '\0')
            continue;
        char c = p[k];
        p[k] = '\0';
        if (mkdir(p, 0777) != 0 && errno != EEXIST) {
            esg_status st = esg_error_set(err, ESG_EIO, "%s: cannot create %s: %s", dir, p,
                                          strerror(errno));
            free(p);
            return st;
        }
        p[k] = c;
    }
    free(p);
    struct stat sb;
    if (stat(dir, &sb) != 0)
        return esg_error_set(err, ESG_EIO, "%s: %s", dir, strerror(errno));
    if (!S_ISDIR(sb.st_mode))
        return esg_error_set(err, ESG_EIO, "%s: %s", dir, strerror(ENOTDIR));
    return ESG_OK;
}

esg_status esg_file_write_text(const char *path, const char *text, esg_error_t *err)
{
    FILE *fp = fopen(path, "wb");
    if (!fp)
        return esg_error_set(err, ESG_EIO, "%s: %s", path, strerror(errno));
    size_t n = strlen(text);
    int bad = fwrite(text, 1, n, fp) != n || fputc('\n', fp) == EOF;
    if (fclose(fp) != 0)
        bad = 1;
    if (bad)
        return esg_error_set(err, ESG_EIO, "%s: write failed: %s", path, strerror(errno));
    return ESG_OK;
}
