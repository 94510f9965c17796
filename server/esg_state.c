/* esg_state.c: durable session state for --state-dir (esg_state.h). */
#include "esg_state.h"

#include "esg_case.h"
#include "esg_json.h"
#include "esg_file.h"
#include "esg_log.h"
#include "esg_remote.h"
#include "esg_report.h"

#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <stdarg.h>
#include <limits.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#define STATE_FORMAT "esg-state/2"   /* "last": the result as esg_report.h encodes it */
#define STATE_FORMAT_1 "esg-state/1" /* "last": positional arrays (read, never written) */
#define GRID_MAGIC "ESGGRID1"
#define LAT_MAGIC "ESGLAT01"
#define ROWS_MAGIC 0x31574f52u /* "ROW1" little-endian (read, never written) */
#define ROWS_MAGIC2 0x32574f52u /* "ROW2": a record followed by its FNV-1a 64 */

/* Every whole file ends with this line and the FNV-1a 64 of what precedes
   it; a file without it (written before) is read as it is. */
#define SUM_TAG "\n#esg-fnv1a64 "
#define SUM_LEN (sizeof SUM_TAG - 1 + 16 + 1)

/* FNV-1a, 64 bits, continued from h (start with FNV_START). */
#define FNV_START 0xcbf29ce484222325ull
static uint64_t fnv1a(uint64_t h, const void *p, size_t n)
{
    const unsigned char *c = p;
    for (size_t k = 0; k < n; k++)
        h = (h ^ c[k]) * 0x100000001b3ull;
    return h;
}

/* ------------------------------------------------------------------ */
/* Files                                                               */

/* snprintf for paths: -1 when the result would not fit. */
static int pjoin(char *out, size_t n, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
static int pjoin(char *out, size_t n, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    int r = vsnprintf(out, n, fmt, ap);
    va_end(ap);
    return r < 0 || (size_t)r >= n ? -1 : 0;
}

typedef struct {
    const void *p;
    size_t n;
} chunk_t;

static esg_status io_fail(esg_error_t *err, const char *what, const char *path)
{
    return esg_error_set(err, ESG_EIO, "state: %s %s: %s", what, path, strerror(errno));
}

static int write_all(int fd, const void *p, size_t n)
{
    const char *c = p;
    while (n) {
        ssize_t w = write(fd, c, n);
        if (w < 0 && errno == EINTR)
            continue;
        if (w <= 0)
            return -1;
        c += w;
        n -= (size_t)w;
    }
    return 0;
}

static int fsync_dir(const char *dir)
{
    int fd = open(dir, O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    if (fd < 0)
        return -1;
    int rc = fsync(fd);
    close(fd);
    return rc;
}

/* dir/name <- chunks (and the checksum line), through dir/name.tmp, fsync,
   rename, fsync(dir). */
static esg_status write_atomic_sum(const char *dir, const char *name, const chunk_t *c,
                                   size_t nc, int sum, esg_error_t *err)
{
    char path[PATH_MAX], tmp[PATH_MAX + 8];
    if (pjoin(path, sizeof path, "%s/%s", dir, name) >= (int)sizeof path)
        return esg_error_set(err, ESG_EIO, "state: path too long");
    pjoin(tmp, sizeof tmp, "%s.tmp", path);
    int fd = open(tmp, O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
    if (fd < 0)
        return io_fail(err, "cannot create", tmp);
    uint64_t h = FNV_START;
    for (size_t k = 0; k < nc; k++) {
        if (c[k].n && write_all(fd, c[k].p, c[k].n)) {
            close(fd);
            unlink(tmp);
            return io_fail(err, "cannot write", tmp);
        }
        h = fnv1a(h, c[k].p, c[k].n);
    }
    char line[SUM_LEN + 1];
    snprintf(line, sizeof line, SUM_TAG "%016llx\n", (unsigned long long)h);
    if (sum && write_all(fd, line, SUM_LEN)) {
        close(fd);
        unlink(tmp);
        return io_fail(err, "cannot write", tmp);
    }
    if (fsync(fd) || close(fd)) {
        unlink(tmp);
        return io_fail(err, "cannot sync", tmp);
    }
    if (rename(tmp, path)) {
        unlink(tmp);
        return io_fail(err, "cannot rename", tmp);
    }
    if (fsync_dir(dir))
        return io_fail(err, "cannot sync", dir);
    return ESG_OK;
}

static esg_status write_atomic(const char *dir, const char *name, const chunk_t *c, size_t nc,
                               esg_error_t *err)
{
    return write_atomic_sum(dir, name, c, nc, 1, err);
}

/* The whole file in a malloc'ed buffer (NUL-terminated); NULL on error.
   The daemon's own files: bounded by memory only. */
static char *read_raw(const char *path, size_t *len)
{
    char *buf = NULL;
    return esg_file_read(path, SIZE_MAX / 2, &buf, len, NULL) == ESG_OK ? buf : NULL;
}

/* A bad file is set aside as <path>.bad (kept for a post-mortem) with a
   warning. */
static void set_aside(const char *path, const char *why)
{
    char bad[PATH_MAX + 8];
    pjoin(bad, sizeof bad, "%s.bad", path);
    rename(path, bad);
    esg_log(ESG_LOG_WARN, "state: %s %s: set aside as %s", path, why, bad);
}

/* read_raw, the checksum line verified and taken off. NULL when missing or
   unreadable; NULL with *damaged = 1 (and the file set aside) when the
   checksum does not match. */
static char *read_file_checked(const char *path, size_t *len, int *damaged)
{
    *damaged = 0;
    char *buf = read_raw(path, len);
    if (!buf)
        return NULL;
    size_t n = *len;
    if (n >= SUM_LEN && memcmp(buf + n - SUM_LEN, SUM_TAG, sizeof SUM_TAG - 1) == 0) {
        unsigned long long want = 0;
        int ok = sscanf(buf + n - 17, "%16llx", &want) == 1 && buf[n - 1] == '\n';
        if (!ok || fnv1a(FNV_START, buf, n - SUM_LEN) != want) {
            free(buf);
            set_aside(path, "fails its checksum");
            *damaged = 1;
            return NULL;
        }
        *len = n - SUM_LEN;
        buf[*len] = '\0';
    }
    return buf;
}

static char *read_file(const char *path, size_t *len)
{
    int damaged;
    return read_file_checked(path, len, &damaged);
}

static esg_status session_dir(const char *dir, const char *sid, char *out, size_t n,
                              esg_error_t *err)
{
    if (pjoin(out, n, "%s/%s", dir, sid))
        return esg_error_set(err, ESG_EIO, "state: path too long");
    if (mkdir(out, 0700) && errno != EEXIST)
        return io_fail(err, "cannot create", out);
    return ESG_OK;
}

esg_status esg_state_init(const char *dir, int *lock_fd, esg_error_t *err)
{
    *lock_fd = -1;
    if (mkdir(dir, 0700) && errno != EEXIST)
        return io_fail(err, "cannot create", dir);
    struct stat st;
    if (stat(dir, &st) || !S_ISDIR(st.st_mode))
        return esg_error_set(err, ESG_EIO, "state: %s is not a directory", dir);
    if (access(dir, W_OK | X_OK))
        return io_fail(err, "cannot write into", dir);
    char lp[PATH_MAX];
    if (pjoin(lp, sizeof lp, "%s/.lock", dir))
        return esg_error_set(err, ESG_EIO, "state: path too long");
    int fd = open(lp, O_RDWR | O_CREAT | O_CLOEXEC, 0600);
    if (fd < 0)
        return io_fail(err, "cannot open", lp);
    if (flock(fd, LOCK_EX | LOCK_NB)) {
        int e = errno;
        close(fd);
        errno = e;
        return e == EWOULDBLOCK
                   ? esg_error_set(err, ESG_EIO, "state: %s is in use by another esgd (%s is "
                                                 "locked)", dir, lp)
                   : io_fail(err, "cannot lock", lp);
    }
    *lock_fd = fd;
    return ESG_OK;
}

/* ------------------------------------------------------------------ */
/* session.json                                                        */

esg_status esg_state_save_session(const char *dir, const esg_session_t *s, esg_error_t *err)
{
    char sd[PATH_MAX];
    esg_status st = session_dir(dir, s->id, sd, sizeof sd, err);
    if (st != ESG_OK)
        return st;
    /* every addition is checked: a state file that silently lacks an
       object would lose acknowledged state at the next restart */
    cJSON *root = cJSON_CreateObject(), *cv = NULL, *sf = NULL, *pt = NULL, *ed = NULL, *x = NULL;
    int ok = root && cJSON_AddStringToObject(root, "format", STATE_FORMAT) &&
             cJSON_AddStringToObject(root, "id", s->id) &&
             cJSON_AddNumberToObject(root, "serial", (double)s->serial) &&
             cJSON_AddStringToObject(root, "token", s->token) &&
             (!s->owner[0] || cJSON_AddStringToObject(root, "owner", s->owner)) &&
             cJSON_AddNumberToObject(root, "solves", (double)s->solves) &&
             (cv = cJSON_AddArrayToObject(root, "curves")) &&
             (sf = cJSON_AddArrayToObject(root, "surfaces")) &&
             (pt = cJSON_AddArrayToObject(root, "patches")) &&
             (ed = cJSON_AddArrayToObject(root, "edges"));
    for (size_t k = 0; ok && k < s->ncurve; k++)
        ok = esg_json_append(cv, cJSON_Duplicate(s->curve[k].def, 1));
    for (size_t k = 0; ok && k < s->nsurf; k++) {
        const esg_surf_obj_t *o = &s->surf[k];
        ok = esg_json_append(sf, x = cJSON_CreateObject()) &&
             esg_json_add_item(x, "def", o->def ? cJSON_Duplicate(o->def, 1) : cJSON_CreateNull()) &&
             cJSON_AddBoolToObject(x, "ready", o->surf != NULL);
    }
    for (size_t k = 0; ok && k < s->npatch; k++) {
        const esg_patch_obj_t *o = &s->patch[k];
        ok = esg_json_append(pt, x = cJSON_CreateObject()) &&
             esg_json_add_item(x, "def", cJSON_Duplicate(o->def, 1)) &&
             cJSON_AddBoolToObject(x, "solved", o->solved);
    }
    for (size_t k = 0; ok && k < s->nedge; k++) {
        const esg_edge_obj_t *e = &s->edge[k];
        ok = esg_json_append(ed, x = cJSON_CreateObject()) &&
             cJSON_AddStringToObject(x, "a", e->a) && cJSON_AddStringToObject(x, "b", e->b) &&
             cJSON_AddNumberToObject(x, "sa", e->sa) && cJSON_AddNumberToObject(x, "sb", e->sb) &&
             cJSON_AddNumberToObject(x, "reversed", e->reversed) &&
             cJSON_AddNumberToObject(x, "kind", e->kind) && esg_json_add_number(x, "wa", e->wa) &&
             esg_json_add_number(x, "wb", e->wb);
    }
    cJSON *last = NULL;
    ok = ok && (!s->has_last || ((last = cJSON_AddObjectToObject(root, "last")) &&
                                 esg_result_to_json(last, &s->last, NULL) == ESG_OK));
    if (!ok) {
        cJSON_Delete(root);
        return esg_error_set(err, ESG_ENOMEM, "state: out of memory writing session %s", s->id);
    }
    char *text = esg_json_print(root);
    cJSON_Delete(root);
    if (!text)
        return esg_error_set(err, ESG_ENOMEM, "state: out of memory");
    chunk_t c = {text, strlen(text)};
    st = write_atomic(sd, "session.json", &c, 1, err);
    free(text);
    return st;
}

/* ------------------------------------------------------------------ */
/* Grids and lattices                                                  */

esg_status esg_state_save_grid(const char *dir, const esg_session_t *s,
                               const esg_patch_obj_t *o, esg_error_t *err)
{
    char sd[PATH_MAX], name[ESG_NAME_MAX + 16];
    esg_status st = session_dir(dir, s->id, sd, sizeof sd, err);
    if (st != ESG_OK)
        return st;
    const esg_patch_t *p = o->patch;
    size_t n = (size_t)p->I * (size_t)p->J;
    int32_t dims[2] = {p->I, p->J};
    chunk_t c[] = {{GRID_MAGIC, 8},          {dims, sizeof dims},
                   {p->uv, 2 * n * 8},       {p->xyz, 3 * n * 8},
                   {p->f, n * 8},            {p->g, n * 8},
                   {p->d18, 18 * n * 8}};
    snprintf(name, sizeof name, "grid-%s.bin", o->name);
    return write_atomic(sd, name, c, sizeof c / sizeof c[0], err);
}

esg_status esg_state_save_lattice(const char *dir, const esg_session_t *s, const char *name,
                                  size_t nu, size_t nv, const double *u, const double *v,
                                  esg_error_t *err)
{
    char sd[PATH_MAX], fn[ESG_NAME_MAX + 16];
    esg_status st = session_dir(dir, s->id, sd, sizeof sd, err);
    if (st != ESG_OK)
        return st;
    uint64_t dims[2] = {nu, nv};
    chunk_t c[] = {{LAT_MAGIC, 8}, {dims, sizeof dims}, {u, nu * 8}, {v, nv * 8}};
    snprintf(fn, sizeof fn, "lat-%s.rows", name);
    if ((st = write_atomic_sum(sd, fn, NULL, 0, 0, err)) != ESG_OK)   /* a log: no trailer */
        return st;
    snprintf(fn, sizeof fn, "lat-%s.bin", name);
    return write_atomic(sd, fn, c, sizeof c / sizeof c[0], err);
}

esg_status esg_state_append_rows(const char *dir, const esg_session_t *s, const char *name,
                                 size_t j0, size_t nrows, size_t nu, const double *rows,
                                 long long *end_p, esg_error_t *err)
{
    char path[PATH_MAX];
    if (pjoin(path, sizeof path, "%s/%s/lat-%s.rows", dir, s->id, name))
        return esg_error_set(err, ESG_EIO, "state: path too long");
    int fd = open(path, O_WRONLY | O_APPEND | O_CREAT | O_CLOEXEC, 0600);
    if (fd < 0)
        return io_fail(err, "cannot open", path);
    uint64_t head[4] = {ROWS_MAGIC2, j0, nrows, nu};
    size_t bytes = nrows * nu * ESG_LATTICE_STRIDE * 8;
    uint64_t h = fnv1a(fnv1a(FNV_START, head, sizeof head), rows, bytes);
    off_t end = lseek(fd, 0, SEEK_END);
    if (end < 0 || write_all(fd, head, sizeof head) || write_all(fd, rows, bytes) ||
        write_all(fd, &h, sizeof h) || fdatasync(fd)) {
        /* Nothing of a refused record stays in the log (a full disk): the
           next record starts where this one did. */
        esg_status st = io_fail(err, "cannot append to", path);
        if (end < 0 || ftruncate(fd, end) || fdatasync(fd))
            esg_error_prefix(err, "(and cannot cut the log back: rows after this one are "
                                  "not kept until it is redefined) ");
        close(fd);
        return st;
    }
    if (close(fd))
        return io_fail(err, "cannot close", path);
    if (end_p)
        *end_p = (long long)end;
    return ESG_OK;
}

void esg_state_rows_cut(const char *dir, const esg_session_t *s, const char *name,
                        long long end)
{
    char path[PATH_MAX];
    if (end < 0 || pjoin(path, sizeof path, "%s/%s/lat-%s.rows", dir, s->id, name))
        return;
    int fd = open(path, O_WRONLY | O_CLOEXEC);
    if (fd < 0)
        return;
    if (ftruncate(fd, (off_t)end) == 0)
        fdatasync(fd);
    close(fd);
}

static void remove_tree(const char *path)
{
    DIR *d = opendir(path);
    if (!d)
        return;
    struct dirent *e;
    char p[PATH_MAX];
    while ((e = readdir(d))) {
        if (!strcmp(e->d_name, ".") || !strcmp(e->d_name, ".."))
            continue;
        pjoin(p, sizeof p, "%s/%s", path, e->d_name);
        unlink(p);
    }
    closedir(d);
    rmdir(path);
}

void esg_state_remove_session(const char *dir, const char *sid)
{
    char p[PATH_MAX];
    pjoin(p, sizeof p, "%s/%s", dir, sid);
    remove_tree(p);
    fsync_dir(dir);
}

void esg_state_remove_object(const char *dir, const char *sid, const char *kind,
                             const char *name)
{
    char p[PATH_MAX];
    pjoin(p, sizeof p, "%s/%s/%s-%s.bin", dir, sid, kind, name);
    unlink(p);
    if (!strcmp(kind, "lat")) {
        pjoin(p, sizeof p, "%s/%s/lat-%s.rows", dir, sid, name);
        unlink(p);
    }
}

/* ------------------------------------------------------------------ */
/* Loading                                                             */

static const esg_surface_t *lookup(void *ctx, const char *name)
{
    esg_session_t *s = ctx;
    long k = esg_session_find_surface(s, name);
    return k < 0 ? NULL : s->surf[k].surf;
}

static int load_grid(const char *sd, esg_patch_obj_t *o)
{
    char path[PATH_MAX];
    pjoin(path, sizeof path, "%s/grid-%s.bin", sd, o->name);
    size_t len = 0;
    char *buf = read_file(path, &len);
    if (!buf)
        return -1;
    esg_patch_t *p = o->patch;
    size_t n = (size_t)p->I * (size_t)p->J;
    int32_t dims[2];
    int ok = len == 16 + 25 * n * 8 && memcmp(buf, GRID_MAGIC, 8) == 0;
    if (ok) {
        memcpy(dims, buf + 8, sizeof dims);
        ok = dims[0] == p->I && dims[1] == p->J;
    }
    if (ok) {
        const char *q = buf + 16;
        memcpy(p->uv, q, 2 * n * 8);
        memcpy(p->xyz, q + 2 * n * 8, 3 * n * 8);
        memcpy(p->f, q + 5 * n * 8, n * 8);
        memcpy(p->g, q + 6 * n * 8, n * 8);
        memcpy(p->d18, q + 7 * n * 8, 18 * n * 8);
    }
    free(buf);
    return ok ? 0 : -1;
}

static esg_lattice_t *load_lattice(const char *sd, const char *name, size_t *nu, size_t *nv,
                                   esg_error_t *err)
{
    char path[PATH_MAX];
    pjoin(path, sizeof path, "%s/lat-%s.bin", sd, name);
    size_t len = 0;
    char *buf = read_file(path, &len);
    if (!buf) {
        io_fail(err, "cannot read", path);
        return NULL;
    }
    uint64_t dims[2] = {0, 0};
    if (len >= 24)
        memcpy(dims, buf + 8, sizeof dims);
    if (len < 24 || memcmp(buf, LAT_MAGIC, 8) || dims[0] > (1u << 26) || dims[1] > (1u << 26) ||
        len != 24 + 8 * (dims[0] + dims[1])) {
        free(buf);
        esg_error_set(err, ESG_EIO, "state: %s is damaged", path);
        return NULL;
    }
    *nu = dims[0];
    *nv = dims[1];
    double *u = malloc(8 * (*nu + *nv));
    esg_lattice_t *lat = NULL;
    if (u) {
        memcpy(u, buf + 24, 8 * (*nu + *nv));
        lat = esg_lattice_new(*nu, *nv, u, u + *nu, err);
    }
    free(u);
    free(buf);
    if (!lat)
        return NULL;
    pjoin(path, sizeof path, "%s/lat-%s.rows", sd, name);
    buf = read_raw(path, &len);
    size_t at = 0;
    while (buf && at + 32 <= len) {
        uint64_t h[4];
        memcpy(h, buf + at, sizeof h);
        if ((h[0] != ROWS_MAGIC && h[0] != ROWS_MAGIC2) || h[3] != *nu || h[2] == 0 ||
            h[2] > *nv)
            break;
        size_t bytes = h[2] * h[3] * ESG_LATTICE_STRIDE * 8;
        size_t tail = h[0] == ROWS_MAGIC2 ? 8 : 0;
        if (at + 32 + bytes + tail > len)
            break;   /* a torn last record: never acknowledged */
        if (tail) {
            uint64_t want;
            memcpy(&want, buf + at + 32 + bytes, 8);
            if (fnv1a(FNV_START, buf + at, 32 + bytes) != want) {
                esg_log(ESG_LOG_WARN, "state: %s: a record of rows %llu.. fails its checksum; "
                                      "the rows from there on are not restored",
                        path, (unsigned long long)h[1]);
                break;
            }
        }
        double *rows = malloc(bytes);
        if (!rows)
            break;
        memcpy(rows, buf + at + 32, bytes);
        esg_error_t e = {0};
        esg_lattice_put_rows(lat, h[1], h[2], rows, &e);
        free(rows);
        at += 32 + bytes + tail;
    }
    free(buf);
    return lat;
}

static esg_status restore_surface(esg_session_t *s, const char *sd, const cJSON *x,
                                  esg_error_t *err)
{
    const cJSON *def = cJSON_GetObjectItemCaseSensitive(x, "def");
    const cJSON *nm = cJSON_GetObjectItemCaseSensitive(def, "name");
    const cJSON *kd = cJSON_GetObjectItemCaseSensitive(def, "kind");
    if (!cJSON_IsString(nm) || esg_name_check(nm->valuestring, "surface", err) ||
        !cJSON_IsString(kd))
        return esg_error_set(err, ESG_EINVAL, "a surface without a valid name or kind");
    esg_surf_obj_t o = {0};
    snprintf(o.name, sizeof o.name, "%s", nm->valuestring);
    int ready = cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(x, "ready"));
    esg_status st = ESG_OK;
    if (!strcmp(kd->valuestring, "builtin")) {
        o.kind = ESG_KIND_BUILTIN;
        st = esg_surface_from_json(def, "state.surface", &o.surf, err);
    } else if (!strcmp(kd->valuestring, "lattice")) {
        o.kind = ESG_KIND_LATTICE;
        o.lat = load_lattice(sd, o.name, &o.nu, &o.nv, err);
        if (!o.lat)
            return err->status ? err->status : ESG_EIO;
        if (ready) {
            st = esg_lattice_commit(o.lat, o.name, &o.surf, err);
            esg_lattice_destroy(&o.lat);
        }
    } else if (!strcmp(kd->valuestring, "remote")) {
        o.kind = ESG_KIND_REMOTE;
        double dom[4];
        /* No engine is bound after a restart: the engine resumes the session
           with its token and defines the surface again (the connection that
           defined it is gone; its routing id proves nothing). */
        const cJSON *tr = cJSON_GetObjectItemCaseSensitive(def, "transport");
        int binary = !cJSON_IsString(tr) || strcmp(tr->valuestring, "json") != 0;
        st = esg_json_get_doubles(cJSON_GetObjectItemCaseSensitive(def, "domain"),
                                  "state.domain", dom, 4, err);
        if (st == ESG_OK && !(o.surf = esg_remote_new(o.name, s->id, dom, NULL, 0, binary, err)))
            st = err->status ? err->status : ESG_EINVAL;
    } else {
        return esg_error_set(err, ESG_EINVAL, "surface '%s': unknown kind", o.name);
    }
    if (st == ESG_OK && !(o.def = cJSON_Duplicate(def, 1)))
        st = esg_error_set(err, ESG_ENOMEM, "state: out of memory");
    if (st == ESG_OK && esg_session_add_surface(s, &o))
        st = esg_error_set(err, ESG_ENOMEM, "state: out of memory");
    if (st != ESG_OK) {
        esg_surface_destroy(&o.surf);
        esg_lattice_destroy(&o.lat);
        cJSON_Delete(o.def);
    }
    return st;
}

static esg_status restore_patch(esg_session_t *s, const char *sd, const cJSON *x,
                                esg_error_t *err)
{
    const cJSON *def = cJSON_GetObjectItemCaseSensitive(x, "def");
    const cJSON *nm = cJSON_GetObjectItemCaseSensitive(def, "name");
    if (!cJSON_IsString(nm) || esg_name_check(nm->valuestring, "patch", err))
        return esg_error_set(err, ESG_EINVAL, "a patch without a valid name");
    esg_patch_obj_t o = {0};
    snprintf(o.name, sizeof o.name, "%s", nm->valuestring);
    esg_status st = esg_patch_from_json_curves(def, "state.patch", lookup, s,
                                               esg_session_lookup_curve, s, &o.patch, err);
    if (st != ESG_OK)
        return st;
    if (cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(x, "solved"))) {
        int curves = 0;   /* curve sides start cold (their curve parameters are not kept) */
        for (int e = 0; e < 4; e++)
            curves |= o.patch->edge[e].kind == ESG_EDGE_CURVE;
        if (load_grid(sd, &o) == 0)
            o.solved = 1, o.warm = !curves;
        else
            esg_log(ESG_LOG_WARN, "state: session %s: the grid of patch '%s' is missing",
                    s->id, o.name);
    }
    if (!(o.def = cJSON_Duplicate(def, 1)) || esg_session_add_patch(s, &o)) {
        esg_patch_destroy(&o.patch);
        cJSON_Delete(o.def);
        return esg_error_set(err, ESG_ENOMEM, "state: out of memory");
    }
    return ESG_OK;
}

/* "last" of an esg-state/1 file: positional arrays holding part of the
   result (no linear solver, Krylov or control counts); what is missing
   restores as 0. */
static void restore_last_v1(esg_session_t *s, const cJSON *l)
{
    const cJSON *v = cJSON_GetObjectItemCaseSensitive(l, "v");
    double d[8];
    esg_error_t e = {0};
    if (!cJSON_IsObject(l) || esg_json_get_doubles(v, "last.v", d, 8, &e) != ESG_OK)
        return;
    esg_solve_result_t *r = &s->last;
    memset(r, 0, sizeof *r);
#define NUM(k) cJSON_GetNumberValue(cJSON_GetObjectItemCaseSensitive(l, k))
    r->converged = (int)NUM("converged");
    r->iterations = (int)NUM("iterations");
    r->unknowns = (size_t)NUM("unknowns");
    r->nnz = (size_t)NUM("nnz");
    r->factorizations = (int)NUM("factorizations");
    r->levels = (int)NUM("levels");
    r->coarse_iterations = (int)NUM("coarse_iterations");
#undef NUM
    r->residual0 = d[0];
    r->residual = d[1];
    r->t_eval = d[2];
    r->t_assemble = d[3];
    r->t_symbolic = d[4];
    r->t_numeric = d[5];
    r->t_solve = d[6];
    r->t_total = d[7];
    /* the untangling stage's counts (absent: it did not run, or an older
       state file); a state file is input, so each value is range-checked */
    double u[6];
    const cJSON *uj = cJSON_GetObjectItemCaseSensitive(l, "untangle");
    if (uj && esg_json_get_doubles(uj, "last.untangle", u, 6, &e) == ESG_OK) {
        int ok = 1;
        for (int k = 0; k < 6; k++)
            ok &= u[k] >= 0 && u[k] <= 1e12;
        if (ok && u[0] >= 1 && u[4] <= 1) {
            r->untangled = (int)u[0];
            r->folded_elliptic = (size_t)u[1];
            r->folded_untangled = (size_t)u[2];
            r->untangle_its = (int)u[3];
            r->untangle_converged = (int)u[4];
            r->t_untangle = u[5];
        }
    }
    const cJSON *h = cJSON_GetObjectItemCaseSensitive(l, "hist");
    int nh = cJSON_IsArray(h) ? cJSON_GetArraySize(h) : 0;
    if (nh > 0 && nh < 100000 && (r->hist = calloc((size_t)nh, sizeof *r->hist))) {
        for (const cJSON *x = h->child; x; x = x->next) {
            double w[10];
            if (esg_json_get_doubles(cJSON_GetObjectItemCaseSensitive(x, "v"), "v", w, 10, &e))
                break;
            esg_iter_t *it = &r->hist[r->nhist++];
#define INT(k) (int)cJSON_GetNumberValue(cJSON_GetObjectItemCaseSensitive(x, k))
            it->iter = INT("iter");
            it->frozen = INT("frozen");
            it->chord = INT("chord");
            it->level = INT("level");
            it->lin_its = INT("lin_its");
#undef INT
            it->residual = w[0];
            it->step = w[1];
            it->lambda = w[2];
            it->forcing = w[3];
            it->t_eval = w[4];
            it->t_assemble = w[5];
            it->t_symbolic = w[6];
            it->t_numeric = w[7];
            it->t_solve = w[8];
            it->elapsed = w[9];
        }
    }
    s->has_last = 1;
}

static esg_session_t *load_session(const char *sd, esg_error_t *err)
{
    char path[PATH_MAX];
    pjoin(path, sizeof path, "%s/session.json", sd);
    size_t len = 0;
    char *text = read_file(path, &len);
    if (!text) {
        io_fail(err, "cannot read", path);
        return NULL;
    }
    cJSON *root = esg_json_parse(text, len, err);
    free(text);
    if (!root)
        return NULL;
    esg_session_t *s = NULL;
    const cJSON *fmt = cJSON_GetObjectItemCaseSensitive(root, "format");
    const cJSON *tok = cJSON_GetObjectItemCaseSensitive(root, "token");
    const cJSON *ser = cJSON_GetObjectItemCaseSensitive(root, "serial");
    const int v1 = cJSON_IsString(fmt) && strcmp(fmt->valuestring, STATE_FORMAT_1) == 0;
    if (!cJSON_IsString(fmt) || (strcmp(fmt->valuestring, STATE_FORMAT) && !v1) ||
        !cJSON_IsString(tok) ||
        !cJSON_IsNumber(ser) || ser->valuedouble < 1 || ser->valuedouble > 1e15 ||
        !(s = esg_session_restore((unsigned long)ser->valuedouble, tok->valuestring))) {
        esg_error_set(err, ESG_EINVAL, "%s: not an %s file", path, STATE_FORMAT);
        cJSON_Delete(root);
        return NULL;
    }
    s->solves = (unsigned long)cJSON_GetNumberValue(cJSON_GetObjectItemCaseSensitive(root, "solves"));
    const cJSON *own = cJSON_GetObjectItemCaseSensitive(root, "owner");
    if (cJSON_IsString(own) && strlen(own->valuestring) < sizeof s->owner)
        snprintf(s->owner, sizeof s->owner, "%s", own->valuestring);
    esg_status st = ESG_OK;
    const cJSON *x;
    /* An object that cannot be restored (its file damaged and set aside,
       or what it needs gone with it) costs that object, with a warning, not
       the session: only running out of memory gives the session up. */
    cJSON_ArrayForEach(x, cJSON_GetObjectItemCaseSensitive(root, "surfaces")) {
        esg_error_t oe = {0};
        if ((st = restore_surface(s, sd, x, &oe)) == ESG_ENOMEM) {
            *err = oe;
            break;
        }
        if (st != ESG_OK)
            esg_log(ESG_LOG_WARN, "state: %s: a surface is not restored: %s", path, oe.msg);
        st = ESG_OK;
    }
    cJSON_ArrayForEach(x, cJSON_GetObjectItemCaseSensitive(root, "curves")) {
        esg_curve_obj_t o = {0};
        /* a remote curve comes back unbound: its engine defines it again */
        if (st != ESG_OK || (st = esg_remote_curve_from_json(x, "state.curve", s->id, NULL, 0,
                                                             &o.remote, NULL, &o.curve, err)) !=
                                ESG_OK)
            break;
        snprintf(o.name, sizeof o.name, "%s", esg_curve_name(o.curve));
        if (!(o.def = cJSON_Duplicate(x, 1)) || esg_session_add_curve(s, &o)) {
            esg_curve_destroy(&o.curve);
            cJSON_Delete(o.def);
            st = esg_error_set(err, ESG_ENOMEM, "state: out of memory");
            break;
        }
    }
    if (st == ESG_OK)
        cJSON_ArrayForEach(x, cJSON_GetObjectItemCaseSensitive(root, "patches")) {
            esg_error_t oe = {0};
            if ((st = restore_patch(s, sd, x, &oe)) == ESG_ENOMEM) {
                *err = oe;
                break;
            }
            if (st != ESG_OK)
                esg_log(ESG_LOG_WARN, "state: %s: a patch is not restored: %s", path, oe.msg);
            st = ESG_OK;
        }
    if (st == ESG_OK)
        cJSON_ArrayForEach(x, cJSON_GetObjectItemCaseSensitive(root, "edges")) {
            esg_edge_obj_t e = {0};
            const cJSON *a = cJSON_GetObjectItemCaseSensitive(x, "a");
            const cJSON *b = cJSON_GetObjectItemCaseSensitive(x, "b");
            if (!cJSON_IsString(a) || !cJSON_IsString(b) ||
                esg_session_find_patch(s, a->valuestring) < 0 ||
                esg_session_find_patch(s, b->valuestring) < 0) {
                esg_log(ESG_LOG_WARN, "state: %s: a shared edge names a patch not restored", path);
                continue;
            }
            snprintf(e.a, sizeof e.a, "%s", a->valuestring);
            snprintf(e.b, sizeof e.b, "%s", b->valuestring);
#define NUM(k) cJSON_GetNumberValue(cJSON_GetObjectItemCaseSensitive(x, k))
            e.sa = (int)NUM("sa");
            e.sb = (int)NUM("sb");
            e.reversed = (int)NUM("reversed");
            e.kind = (esg_share_kind)(int)NUM("kind");
            e.wa = NUM("wa");
            e.wb = NUM("wb");
#undef NUM
            if (e.sa < 0 || e.sa > 3 || e.sb < 0 || e.sb > 3 || esg_session_add_edge(s, &e)) {
                st = esg_error_set(err, ESG_EINVAL, "a shared edge is damaged");
                break;
            }
        }
    const cJSON *last = cJSON_GetObjectItemCaseSensitive(root, "last");
    if (st == ESG_OK && last && !v1) {
        /* a damaged result costs the report, not the session's objects */
        esg_error_t le = {0};
        if (esg_result_from_json(last, "last", &s->last, &le) == ESG_OK)
            s->has_last = 1;
        else
            esg_log(ESG_LOG_WARN, "state: %s: the last solve's result is not restored: %s", path,
                    le.msg);
    } else if (st == ESG_OK && last) {
        restore_last_v1(s, last);
    }
    cJSON_Delete(root);
    if (st != ESG_OK) {
        esg_error_prefix(err, "%s: ", path);
        esg_session_destroy(&s);
    }
    return s;
}

size_t esg_state_load(const char *dir, int (*add)(void *ctx, esg_session_t *s), void *ctx,
                      size_t *err_count)
{
    size_t n = 0, bad = 0;
    DIR *d = opendir(dir);
    if (!d) {
        if (err_count)
            *err_count = 1;
        return 0;
    }
    struct dirent *e;
    while ((e = readdir(d))) {
        const char *nm = e->d_name;
        if (nm[0] != 's' || !nm[1] || strspn(nm + 1, "0123456789") != strlen(nm + 1))
            continue;
        char sd[PATH_MAX];
        pjoin(sd, sizeof sd, "%s/%s", dir, nm);
        esg_error_t err = {0};
        esg_session_t *s = load_session(sd, &err);
        if (!s) {
            bad++;
            esg_log(ESG_LOG_WARN, "state: session %s not restored: %s", nm, err.msg);
            continue;
        }
        if (strcmp(s->id, nm) || add(ctx, s)) {
            bad++;
            esg_log(ESG_LOG_WARN, "state: session %s refused", nm);
            esg_session_destroy(&s);
            continue;
        }
        n++;
    }
    closedir(d);
    if (err_count)
        *err_count = bad;
    return n;
}
