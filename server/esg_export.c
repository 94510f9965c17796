/* esg_export.c: staged, fd-relative exports (esg_export.h). */
#include "esg_export.h"

#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#define MAX_FILES 4096   /* files one export may make (VTK: one per patch) */

int esg_export_open_root(const char *dir, esg_error_t *err)
{
    int fd = open(dir, O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    if (fd < 0)
        esg_error_set(err, ESG_EIO, "--export-dir %s: %s", dir, strerror(errno));
    return fd;
}

int esg_export_dir(int root, const char *rel, const char **base, esg_error_t *err)
{
    int fd = dup(root);
    if (fd < 0) {
        esg_error_set(err, ESG_EIO, "export: %s", strerror(errno));
        return -1;
    }
    const char *p = rel;
    for (const char *slash; (slash = strchr(p, '/'));) {
        char comp[256];
        size_t len = (size_t)(slash - p);
        if (len == 0 || len >= sizeof comp) {
            close(fd);
            esg_error_set(err, ESG_EINVAL, "params.path: bad component");
            return -1;
        }
        memcpy(comp, p, len);
        comp[len] = '\0';
        int sub = openat(fd, comp, O_RDONLY | O_DIRECTORY | O_NOFOLLOW | O_CLOEXEC);
        int e = errno;
        close(fd);
        if (sub < 0) {
            esg_error_set(err, e == ENOENT ? ESG_EIO : ESG_EINVAL,
                          e == ENOENT ? "params.path: directory '%s' does not exist in "
                                        "--export-dir"
                                      : "params.path: '%s' is a symlink or not a directory "
                                        "(export paths follow no symlink)",
                          comp);
            return -1;
        }
        fd = sub;
        p = slash + 1;
    }
    *base = p;
    return fd;
}

esg_status esg_export_stage(char *out, size_t n, esg_error_t *err)
{
    const char *tmp = getenv("TMPDIR");
    if (!tmp || tmp[0] != '/')
        tmp = "/tmp";
    if (snprintf(out, n, "%s/esgd-export-XXXXXX", tmp) >= (int)n)
        return esg_error_set(err, ESG_EIO, "export: TMPDIR is too long");
    if (!mkdtemp(out))   /* mode 0700 */
        return esg_error_set(err, ESG_EIO, "export: cannot make a staging directory in %s: %s",
                             tmp, strerror(errno));
    return ESG_OK;
}

void esg_export_unstage(const char *stage)
{
    DIR *d = opendir(stage);
    if (d) {
        int dfd = dirfd(d);
        for (struct dirent *e; (e = readdir(d));)
            if (strcmp(e->d_name, ".") && strcmp(e->d_name, ".."))
                unlinkat(dfd, e->d_name, 0);
        closedir(d);
    }
    rmdir(stage);
}

/* name in `into` may be replaced: absent, or a regular file with no other
   hard link (which would be another name of the same bytes, maybe outside). */
static esg_status replaceable(int into, const char *name, esg_error_t *err)
{
    struct stat st;
    if (fstatat(into, name, &st, AT_SYMLINK_NOFOLLOW) != 0)
        return errno == ENOENT ? ESG_OK
                               : esg_error_set(err, ESG_EIO, "export: %s: %s", name, strerror(errno));
    if (S_ISLNK(st.st_mode))
        return esg_error_set(err, ESG_EINVAL, "export: '%s' exists and is a symlink", name);
    if (!S_ISREG(st.st_mode))
        return esg_error_set(err, ESG_EINVAL, "export: '%s' exists and is not a regular file",
                             name);
    if (st.st_nlink > 1)
        return esg_error_set(err, ESG_EINVAL,
                             "export: '%s' has %lu hard links (another name of it may be "
                             "outside --export-dir)", name, (unsigned long)st.st_nlink);
    return ESG_OK;
}

/* src (a staged file) -> into/name through a fresh temporary name. */
static esg_status publish_one(int sfd, const char *name, int into, esg_error_t *err)
{
    int in = openat(sfd, name, O_RDONLY | O_NOFOLLOW | O_CLOEXEC);
    if (in < 0)
        return esg_error_set(err, ESG_EIO, "export: staged %s: %s", name, strerror(errno));
    char tmp[NAME_MAX + 1];
    int out = -1;
    for (int tries = 0; tries < 16 && out < 0; tries++) {
        unsigned r = (unsigned)rand() ^ (unsigned)getpid() ^ ((unsigned)tries << 20);
        snprintf(tmp, sizeof tmp, ".esgd-%08x.tmp", r);
        out = openat(into, tmp, O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, 0644);
        if (out < 0 && errno != EEXIST)
            break;
    }
    if (out < 0) {
        int e = errno;
        close(in);
        return esg_error_set(err, ESG_EIO, "export: cannot create a file for %s: %s", name,
                             strerror(e));
    }
    char buf[1 << 16];
    esg_status st = ESG_OK;
    for (;;) {
        ssize_t n = read(in, buf, sizeof buf);
        if (n < 0 && errno == EINTR)
            continue;
        if (n < 0) {
            st = esg_error_set(err, ESG_EIO, "export: reading staged %s: %s", name,
                               strerror(errno));
            break;
        }
        if (n == 0)
            break;
        for (ssize_t done = 0; done < n;) {
            ssize_t w = write(out, buf + done, (size_t)(n - done));
            if (w < 0 && errno == EINTR)
                continue;
            if (w <= 0) {
                st = esg_error_set(err, ESG_EIO, "export: writing %s: %s", name,
                                   w < 0 ? strerror(errno) : "short write");
                break;
            }
            done += w;
        }
        if (st != ESG_OK)
            break;
    }
    close(in);
    if (close(out) != 0 && st == ESG_OK)
        st = esg_error_set(err, ESG_EIO, "export: writing %s: %s", name, strerror(errno));
    if (st == ESG_OK && renameat(into, tmp, into, name) != 0)
        st = esg_error_set(err, ESG_EIO, "export: cannot rename into %s: %s", name,
                           strerror(errno));
    if (st != ESG_OK)
        unlinkat(into, tmp, 0);
    return st;
}

esg_status esg_export_publish(const char *stage, int into, esg_error_t *err)
{
    DIR *d = opendir(stage);
    if (!d) {
        esg_error_set(err, ESG_EIO, "export: staging %s: %s", stage, strerror(errno));
        esg_export_unstage(stage);
        return ESG_EIO;
    }
    int sfd = dirfd(d);
    char **names = calloc(MAX_FILES, sizeof *names);
    size_t n = 0;
    esg_status st = names ? ESG_OK : esg_error_set(err, ESG_ENOMEM, "export: out of memory");
    for (struct dirent *e; st == ESG_OK && (e = readdir(d));) {
        if (!strcmp(e->d_name, ".") || !strcmp(e->d_name, ".."))
            continue;
        if (n == MAX_FILES || !(names[n] = strdup(e->d_name)))
            st = esg_error_set(err, ESG_ENOMEM, "export: too many files");
        else
            n++;
    }
    /* Every target is checked before any is replaced; renameat keeps the
       check honest should one be swapped meanwhile. */
    for (size_t k = 0; st == ESG_OK && k < n; k++)
        st = replaceable(into, names[k], err);
    for (size_t k = 0; st == ESG_OK && k < n; k++)
        st = publish_one(sfd, names[k], into, err);
    for (size_t k = 0; names && k < n; k++)
        free(names[k]);
    free(names);
    closedir(d);
    esg_export_unstage(stage);
    return st;
}
