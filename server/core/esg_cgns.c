/* esg_cgns.c: CGNS writer and reader (structured zones, 1-to-1 edges). */
#include "esg_cgns.h"

#include <cgnslib.h>
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

/* The CGNS mid-level library keeps its open files and last error in
   globals: every use goes through this lock. */
static pthread_mutex_t cgns_lock = PTHREAD_MUTEX_INITIALIZER;

#define DESCR_NAME "ESGPatchName"

/* ------------------------------------------------------------------ */
/* Edge geometry                                                       */

static int side_ok(int s) { return s >= ESG_IMIN && s <= ESG_JMAX; }
/* index axis normal to side s (0 = i, 1 = j), and the one along it */
static int normal_axis(int s) { return s == ESG_IMIN || s == ESG_IMAX ? 0 : 1; }
/* +1 when stepping +1 along the normal axis leaves the patch through s */
static int outward(int s) { return s == ESG_IMAX || s == ESG_JMAX ? 1 : -1; }
static int side_len(int s, int I, int J) { return normal_axis(s) == 0 ? J : I; }

/* 1-based CGNS range of side s in increasing order: {i0, j0, i1, j1}. */
static void side_range(int s, int I, int J, long r[4])
{
    r[0] = s == ESG_IMAX ? I : 1;
    r[1] = s == ESG_JMAX ? J : 1;
    r[2] = s == ESG_IMIN ? 1 : I;
    r[3] = s == ESG_JMIN ? 1 : J;
}

esg_status esg_cgns_1to1_encode(const esg_cgns_conn_t *c, int Ia, int Ja, int Ib, int Jb,
                                esg_cgns_1to1_t *r, esg_error_t *err)
{
    if (!side_ok(c->sa) || !side_ok(c->sb))
        return esg_error_set(err, ESG_EINVAL, "side must be 0..3 (imin..jmax), got %d and %d",
                             c->sa, c->sb);
    if (c->reversed != 0 && c->reversed != 1)
        return esg_error_set(err, ESG_EINVAL, "reversed must be 0 or 1, got %d", c->reversed);
    int na = side_len(c->sa, Ia, Ja), nb = side_len(c->sb, Ib, Jb);
    if (na != nb || na < 2)
        return esg_error_set(err, ESG_EINVAL, "%s has %d nodes but %s has %d",
                             esg_edge_side_name(c->sa), na, esg_edge_side_name(c->sb), nb);
    memset(r, 0, sizeof *r);
    r->zone = c->pa;
    r->donor = c->pb;
    side_range(c->sa, Ia, Ja, r->range);
    side_range(c->sb, Ib, Jb, r->donor_range);
    int ta = 1 - normal_axis(c->sa), tb = 1 - normal_axis(c->sb);
    if (c->reversed) { /* the donor range runs backwards along its edge */
        long t = r->donor_range[tb];
        r->donor_range[tb] = r->donor_range[2 + tb];
        r->donor_range[2 + tb] = t;
    }
    /* Along the edge: a's increasing index is b's, or its reverse. Across
       it: stepping out of a through sa is stepping into b through sb, so
       +1 on a's normal axis is -outward(sb) * outward(sa) on b's. */
    r->transform[ta] = (tb + 1) * (c->reversed ? -1 : 1);
    r->transform[normal_axis(c->sa)] =
        (normal_axis(c->sb) + 1) * -outward(c->sa) * outward(c->sb);
    return ESG_OK;
}

/* Which whole side of an I x J zone the range r is, and whether it runs
   backwards along that side; -1 if it is no whole side. */
static int range_side(const long r[4], int I, int J, int *backwards)
{
    for (int s = ESG_IMIN; s <= ESG_JMAX; s++) {
        long w[4];
        side_range(s, I, J, w);
        int t = 1 - normal_axis(s), n = normal_axis(s);
        if (r[n] != w[n] || r[2 + n] != w[2 + n])
            continue;
        if (r[t] == w[t] && r[2 + t] == w[2 + t]) {
            *backwards = 0;
            return s;
        }
        if (r[t] == w[2 + t] && r[2 + t] == w[t]) {
            *backwards = 1;
            return s;
        }
    }
    return -1;
}

esg_status esg_cgns_1to1_decode(const esg_cgns_1to1_t *r, const esg_cgns_grid_t *g,
                                esg_cgns_conn_t *c, esg_error_t *err)
{
    if (r->zone < 0 || (size_t)r->zone >= g->nzone || r->donor < 0 ||
        (size_t)r->donor >= g->nzone)
        return esg_error_set(err, ESG_EINVAL, "1to1 '%s': zone index out of range", r->name);
    const esg_cgns_zone_t *za = &g->zone[r->zone], *zb = &g->zone[r->donor];
    int back_a, back_b;
    int sa = range_side(r->range, za->I, za->J, &back_a);
    int sb = range_side(r->donor_range, zb->I, zb->J, &back_b);
    if (sa < 0 || back_a || sb < 0)
        return esg_error_set(err, ESG_EINVAL,
                             "1to1 '%s' in zone '%s': ranges are not two whole edges", r->name,
                             za->zone);
    esg_cgns_conn_t d = {r->zone, sa, r->donor, sb, back_b};
    esg_cgns_1to1_t want;
    if (esg_cgns_1to1_encode(&d, za->I, za->J, zb->I, zb->J, &want, err) != ESG_OK) {
        esg_error_prefix(err, "1to1 '%s' in zone '%s': ", r->name, za->zone);
        return err ? err->status : ESG_EINVAL;
    }
    if (want.transform[0] != r->transform[0] || want.transform[1] != r->transform[1])
        return esg_error_set(err, ESG_EINVAL,
                             "1to1 '%s' in zone '%s': transform [%d,%d], the ranges need [%d,%d]",
                             r->name, za->zone, r->transform[0], r->transform[1],
                             want.transform[0], want.transform[1]);
    *c = d;
    return ESG_OK;
}

/* ------------------------------------------------------------------ */
/* Writer                                                              */

/* Zone names: sanitized, <= 32 bytes, unique. names is [np][33]. */
static void zone_names(const esg_patch_t *const *patches, size_t np, char (*names)[33])
{
    for (size_t b = 0; b < np; b++) {
        char *z = names[b];
        size_t n = 0;
        for (const char *s = patches[b]->name; *s && n < 32; s++) {
            unsigned char ch = (unsigned char)*s;
            int ok = (ch >= 'A' && ch <= 'Z') || (ch >= 'a' && ch <= 'z') ||
                     (ch >= '0' && ch <= '9') || ch == '_' || ch == '-' || ch == '.';
            z[n++] = ok ? (char)ch : '_';
        }
        z[n] = '\0';
        /* "." and ".." are not node names HDF5 can use */
        int clash = n == 0 || strcmp(z, ".") == 0 || strcmp(z, "..") == 0;
        for (size_t o = 0; o < b && !clash; o++)
            clash = strcmp(names[o], z) == 0;
        for (unsigned t = 0; clash; t++) {
            char suffix[48];
            if (t == 0)
                snprintf(suffix, sizeof suffix, "_%zu", b);
            else
                snprintf(suffix, sizeof suffix, "_%zu_%u", b, t);
            size_t keep = strlen(z);
            if (keep + strlen(suffix) > 32)
                keep = 32 - strlen(suffix);
            z[keep] = '\0';
            strcat(z, suffix);
            clash = 0;
            for (size_t o = 0; o < b && !clash; o++)
                clash = strcmp(names[o], z) == 0;
        }
    }
}

static esg_status check_input(const char *path, const esg_patch_t *const *patches, size_t np,
                              const esg_cgns_conn_t *conn, size_t nconn, esg_error_t *err)
{
    if (!path || !path[0])
        return esg_error_set(err, ESG_EINVAL, "CGNS: no path given");
    if (np == 0 || !patches)
        return esg_error_set(err, ESG_EINVAL, "CGNS: no patches");
    if (np > INT_MAX / 2)
        return esg_error_set(err, ESG_ELIMIT, "CGNS: %zu patches", np);
    if (nconn && !conn)
        return esg_error_set(err, ESG_EINVAL, "CGNS: %zu connections but no array", nconn);
    for (size_t b = 0; b < np; b++) {
        const esg_patch_t *p = patches[b];
        if (!p || !p->xyz || p->I < 2 || p->J < 2)
            return esg_error_set(err, ESG_EINVAL, "CGNS: patch %zu: no grid or dims < 2", b);
        /* cgsize_t is int here */
        if ((long long)p->I * p->J > INT_MAX / 3)
            return esg_error_set(err, ESG_ELIMIT, "CGNS: patch '%s': %d x %d nodes", p->name,
                                 p->I, p->J);
        size_t n = (size_t)p->I * (size_t)p->J;
        for (size_t k = 0; k < 3 * n; k++)
            if (!isfinite(p->xyz[k]))
                return esg_error_set(err, ESG_EINVAL,
                                     "CGNS: patch '%s': node %zu has a non-finite coordinate",
                                     p->name, k / 3);
        if (!p->uv || !p->f || !p->g)   /* a grid without fields: no FlowSolution */
            continue;
        for (size_t k = 0; k < n; k++)
            if (!isfinite(p->uv[2 * k]) || !isfinite(p->uv[2 * k + 1]) || !isfinite(p->f[k]) ||
                !isfinite(p->g[k]))
                return esg_error_set(err, ESG_EINVAL,
                                     "CGNS: patch '%s': node %zu has a non-finite u, v, f or g",
                                     p->name, k);
    }
    for (size_t c = 0; c < nconn; c++) {
        const esg_cgns_conn_t *e = &conn[c];
        if (e->pa < 0 || (size_t)e->pa >= np || e->pb < 0 || (size_t)e->pb >= np)
            return esg_error_set(err, ESG_EINVAL, "CGNS: conn %zu: patch index out of range", c);
        if (e->pa == e->pb && e->sa == e->sb)
            return esg_error_set(err, ESG_EINVAL, "CGNS: conn %zu: a side joined to itself", c);
        esg_cgns_1to1_t r;
        const esg_patch_t *a = patches[e->pa], *b = patches[e->pb];
        if (esg_cgns_1to1_encode(e, a->I, a->J, b->I, b->J, &r, err) != ESG_OK) {
            esg_error_prefix(err, "CGNS: conn %zu ('%s' - '%s'): ", c, a->name, b->name);
            return err ? err->status : ESG_EINVAL;
        }
    }
    return ESG_OK;
}

/* cg_* returned nonzero: ESG_EIO with the library's message. */
static esg_status cg_fail(esg_error_t *err, const char *path, const char *what)
{
    return esg_error_set(err, ESG_EIO, "%s: CGNS %s: %s", path, what, cg_get_error());
}

static esg_status write_1to1(int fn, int B, int Z, const char *name, const char *donor,
                             const esg_cgns_1to1_t *r)
{
    cgsize_t range[4], drange[4];
    for (int k = 0; k < 4; k++) {
        range[k] = (cgsize_t)r->range[k];
        drange[k] = (cgsize_t)r->donor_range[k];
    }
    int id;
    return cg_1to1_write(fn, B, Z, name, donor, range, drange, r->transform, &id) ? ESG_EIO
                                                                                  : ESG_OK;
}

/* The family of zone b: "F_" + the zone name, cut to fit 32 bytes; zone
   names are unique, and so are these unless the cut makes two equal, when
   the zone's index decides ("F<b>_..."). */
static void family_name(char (*names)[33], size_t np, size_t b, char fam[33])
{
    snprintf(fam, 33, "F_%.30s", names[b]);
    if (strlen(names[b]) > 30) {
        char tail[16];
        int t = snprintf(tail, sizeof tail, "F%zu_", b);
        snprintf(fam, 33, "%s%.*s", tail, 32 - t, names[b]);
    }
    for (size_t z = 0; z < np; z++)   /* a zone already named so ("F_wing") */
        if (strcmp(names[z], fam) == 0) {
            snprintf(fam, 33, "Family.%zu", b + 1);
            return;
        }
}

static esg_status write_locked(const char *path, const esg_patch_t *const *patches, size_t np,
                               const esg_cgns_conn_t *conn, size_t nconn, char (*names)[33],
                               double *buf, esg_error_t *err)
{
    int fn, B;
    if (cg_open(path, CG_MODE_WRITE, &fn))
        return cg_fail(err, path, "cannot create the file");
    esg_status st = ESG_OK;
    /* "Base": the name meshio and others look for */
    if (cg_base_write(fn, "Base", 2, 3, &B)) {
        st = cg_fail(err, path, "base");
        goto done;
    }
    /* one Family per patch, so that readers can select and colour blocks by
       name; a family is a sibling of the zones, so its name must differ */
    for (size_t b = 0; b < np; b++) {
        char fam[33];
        family_name(names, np, b, fam);
        int F;
        if (cg_family_write(fn, B, fam, &F)) {
            st = cg_fail(err, path, "family");
            goto done;
        }
    }
    for (size_t b = 0; b < np; b++) {
        const esg_patch_t *p = patches[b];
        cgsize_t size[6] = {p->I, p->J, p->I - 1, p->J - 1, 0, 0};
        int Z, C;
        if (cg_zone_write(fn, B, names[b], size, CGNS_ENUMV(Structured), &Z)) {
            st = cg_fail(err, path, "zone");
            goto done;
        }
        size_t n = (size_t)p->I * (size_t)p->J;
        static const char *const coord[3] = {"CoordinateX", "CoordinateY", "CoordinateZ"};
        for (int d = 0; d < 3; d++) {
            for (size_t k = 0; k < n; k++)
                buf[k] = p->xyz[3 * k + (size_t)d];
            if (cg_coord_write(fn, B, Z, CGNS_ENUMV(RealDouble), coord[d], buf, &C)) {
                st = cg_fail(err, path, coord[d]);
                goto done;
            }
        }
        /* HDF5 gives zones back in name order: Ordinal keeps patch order */
        /* (CGNS cannot store an empty descriptor) */
        char fam[33];
        family_name(names, np, b, fam);
        if (cg_goto(fn, B, "Zone_t", Z, "end") ||
            (p->name[0] && cg_descriptor_write(DESCR_NAME, p->name)) ||
            cg_ordinal_write((int)b + 1) || cg_famname_write(fam)) {
            st = cg_fail(err, path, "descriptor");
            goto done;
        }
        /* FlowSolution at the vertices: the control functions f, g and the
           surface parameters u, v of every node */
        int S, Fd;
        if (!p->uv || !p->f || !p->g)
            continue;
        if (cg_sol_write(fn, B, Z, "FlowSolution", CGNS_ENUMV(Vertex), &S)) {
            st = cg_fail(err, path, "FlowSolution");
            goto done;
        }
        static const char *const field[4] = {"f", "g", "u", "v"};
        for (int q = 0; q < 4; q++) {
            for (size_t k = 0; k < n; k++)
                buf[k] = q == 0 ? p->f[k] : q == 1 ? p->g[k] : p->uv[2 * k + (size_t)(q - 2)];
            if (cg_field_write(fn, B, Z, S, CGNS_ENUMV(RealDouble), field[q], buf, &Fd)) {
                st = cg_fail(err, path, field[q]);
                goto done;
            }
        }
    }
    for (size_t c = 0; c < nconn; c++) {
        const esg_cgns_conn_t *e = &conn[c];
        const esg_patch_t *a = patches[e->pa], *b = patches[e->pb];
        esg_cgns_conn_t m = {e->pb, e->sb, e->pa, e->sa, e->reversed};
        esg_cgns_1to1_t ra, rb;
        esg_cgns_1to1_encode(e, a->I, a->J, b->I, b->J, &ra, NULL);
        esg_cgns_1to1_encode(&m, b->I, b->J, a->I, a->J, &rb, NULL);
        char na[48], nb[48];
        snprintf(na, sizeof na, "edge%zu_%s", c, esg_edge_side_name(e->sa));
        snprintf(nb, sizeof nb, "edge%zu_%s", c, esg_edge_side_name(e->sb));
        if (strlen(na) > 32 || strlen(nb) > 32) {
            st = esg_error_set(err, ESG_ELIMIT, "%s: CGNS: %zu connections", path, nconn);
            goto done;
        }
        if (write_1to1(fn, B, e->pa + 1, na, names[e->pb], &ra) != ESG_OK ||
            write_1to1(fn, B, e->pb + 1, nb, names[e->pa], &rb) != ESG_OK) {
            st = cg_fail(err, path, "1to1 connectivity");
            goto done;
        }
    }
done:
    if (cg_close(fn) && st == ESG_OK)
        st = cg_fail(err, path, "close");
    return st;
}

esg_status esg_cgns_write(const char *path, const esg_patch_t *const *patches, size_t np,
                          const esg_cgns_conn_t *conn, size_t nconn, esg_error_t *err)
{
    esg_status st = check_input(path, patches, np, conn, nconn, err);
    if (st != ESG_OK)
        return st;
    size_t nmax = 0;
    for (size_t b = 0; b < np; b++) {
        size_t n = (size_t)patches[b]->I * (size_t)patches[b]->J;
        nmax = n > nmax ? n : nmax;
    }
    char(*names)[33] = calloc(np, sizeof *names);
    double *buf = malloc(nmax * sizeof *buf);
    if (!names || !buf) {
        free(names);
        free(buf);
        return esg_error_set(err, ESG_ENOMEM, "%s: out of memory", path);
    }
    zone_names(patches, np, names);
    pthread_mutex_lock(&cgns_lock);
    st = write_locked(path, patches, np, conn, nconn, names, buf, err);
    pthread_mutex_unlock(&cgns_lock);
    if (st != ESG_OK)
        unlink(path);
    free(names);
    free(buf);
    return st;
}

/* ------------------------------------------------------------------ */
/* Reader                                                              */

void esg_cgns_grid_free(esg_cgns_grid_t *g)
{
    if (!g)
        return;
    for (size_t z = 0; z < g->nzone; z++)
        free(g->zone[z].xyz);
    free(g->zone);
    free(g->c);
    memset(g, 0, sizeof *g);
}

static esg_status read_locked(const char *path, long long fsize, esg_cgns_grid_t *g,
                              esg_error_t *err)
{
    int fn, nb, cell, phys, nz;
    char bname[33];
    if (cg_open(path, CG_MODE_READ, &fn))
        return esg_error_set(err, ESG_EIO, "%s: CGNS: cannot open: %s", path, cg_get_error());
    esg_status st = ESG_OK;
    int *slot = NULL;
    if (cg_nbases(fn, &nb) || nb < 1) {
        st = esg_error_set(err, ESG_EINVAL, "%s: CGNS: no base", path);
        goto done;
    }
    if (cg_base_read(fn, 1, bname, &cell, &phys) || cell != 2 || phys != 3) {
        st = esg_error_set(err, ESG_EINVAL,
                           "%s: CGNS base 1: need CellDimension 2, PhysicalDimension 3", path);
        goto done;
    }
    if (cg_nzones(fn, 1, &nz) || nz < 1) {
        st = esg_error_set(err, ESG_EINVAL, "%s: CGNS: no zones", path);
        goto done;
    }
    g->zone = calloc((size_t)nz, sizeof *g->zone);
    if (!g->zone) {
        st = esg_error_set(err, ESG_ENOMEM, "%s: out of memory", path);
        goto done;
    }
    g->nzone = (size_t)nz;
    /* slot[z-1]: where file zone z goes, by its Ordinal if every zone has a
       distinct one in 1..nz, else file order */
    slot = malloc((size_t)nz * sizeof *slot);
    if (!slot) {
        st = esg_error_set(err, ESG_ENOMEM, "%s: out of memory", path);
        goto done;
    }
    for (int z = 1; z <= nz; z++) {
        int ord;
        slot[z - 1] = -1;
        if (cg_goto(fn, 1, "Zone_t", z, "end") == 0 && cg_ordinal_read(&ord) == 0 && ord >= 1 &&
            ord <= nz)
            slot[z - 1] = ord - 1;
    }
    for (int z = 0; z < nz; z++) {
        int dup = slot[z] < 0;
        for (int o = 0; o < z && !dup; o++)
            dup = slot[o] == slot[z];
        if (dup) {
            for (int o = 0; o < nz; o++)
                slot[o] = o;
            break;
        }
    }
    long long total = 0;
    for (int z = 1; z <= nz; z++) {
        esg_cgns_zone_t *zo = &g->zone[slot[z - 1]];
        CGNS_ENUMT(ZoneType_t) type;
        int idim, ncoord;
        cgsize_t size[9] = {0};
        if (cg_zone_type(fn, 1, z, &type) || type != CGNS_ENUMV(Structured) ||
            cg_index_dim(fn, 1, z, &idim) || idim != 2 || cg_zone_read(fn, 1, z, zo->zone, size)) {
            st = esg_error_set(err, ESG_EINVAL, "%s: CGNS zone %d: not a 2-D structured zone",
                               path, z);
            goto done;
        }
        snprintf(zo->name, sizeof zo->name, "%s", zo->zone);
        if (size[0] < 2 || size[1] < 2 || size[0] > INT_MAX || size[1] > INT_MAX) {
            st = esg_error_set(err, ESG_EINVAL, "%s: zone '%s': bad size %ld x %ld", path,
                               zo->zone, (long)size[0], (long)size[1]);
            goto done;
        }
        /* each double in the file takes 8 bytes: no zone can be larger */
        total += 24LL * size[0] * size[1];
        if (total > fsize) {
            st = esg_error_set(err, ESG_EINVAL, "%s: zone '%s': %ld x %ld nodes cannot fit in "
                               "a file of %lld bytes", path, zo->zone, (long)size[0],
                               (long)size[1], fsize);
            goto done;
        }
        zo->I = (int)size[0];
        zo->J = (int)size[1];
        if (cg_ncoords(fn, 1, z, &ncoord) || ncoord < 3) {
            st = esg_error_set(err, ESG_EINVAL, "%s: zone '%s': fewer than 3 coordinates", path,
                               zo->zone);
            goto done;
        }
        size_t n = (size_t)zo->I * (size_t)zo->J;
        double *buf = malloc(n * sizeof *buf);
        zo->xyz = malloc(3 * n * sizeof *zo->xyz);
        if (!buf || !zo->xyz) {
            free(buf);
            st = esg_error_set(err, ESG_ENOMEM, "%s: out of memory", path);
            goto done;
        }
        static const char *const coord[3] = {"CoordinateX", "CoordinateY", "CoordinateZ"};
        cgsize_t rmin[2] = {1, 1}, rmax[2] = {zo->I, zo->J};
        for (int d = 0; d < 3; d++) {
            if (cg_coord_read(fn, 1, z, coord[d], CGNS_ENUMV(RealDouble), rmin, rmax, buf)) {
                free(buf);
                st = esg_error_set(err, ESG_EINVAL, "%s: zone '%s': %s: %s", path, zo->zone,
                                   coord[d], cg_get_error());
                goto done;
            }
            for (size_t k = 0; k < n; k++)
                zo->xyz[3 * k + (size_t)d] = buf[k];
        }
        free(buf);
        int nd;
        if (cg_goto(fn, 1, "Zone_t", z, "end") == 0 && cg_ndescriptors(&nd) == 0)
            for (int d = 1; d <= nd; d++) {
                char dname[33];
                char *text = NULL;
                if (cg_descriptor_read(d, dname, &text) == 0 && strcmp(dname, DESCR_NAME) == 0)
                    snprintf(zo->name, sizeof zo->name, "%s", text);
                if (text)
                    cg_free(text);
            }
    }
    size_t ncon = 0;
    int *rank = slot; /* from here: rank[k] = file zone of slot k, 1-based */
    {
        int *inv = malloc((size_t)nz * sizeof *inv);
        if (!inv) {
            st = esg_error_set(err, ESG_ENOMEM, "%s: out of memory", path);
            goto done;
        }
        for (int z = 0; z < nz; z++)
            inv[slot[z]] = z + 1;
        memcpy(rank, inv, (size_t)nz * sizeof *inv);
        free(inv);
    }
    for (int z = 1; z <= nz; z++) {
        int n1;
        if (cg_n1to1(fn, 1, z, &n1) || n1 < 0) {
            st = esg_error_set(err, ESG_EINVAL, "%s: zone %d: bad connectivity", path, z);
            goto done;
        }
        ncon += (size_t)n1;
    }
    if (ncon > (size_t)fsize) {
        st = esg_error_set(err, ESG_EINVAL, "%s: %zu connections", path, ncon);
        goto done;
    }
    g->c = calloc(ncon ? ncon : 1, sizeof *g->c);
    if (!g->c) {
        st = esg_error_set(err, ESG_ENOMEM, "%s: out of memory", path);
        goto done;
    }
    for (int zs = 0; zs < nz; zs++) {
        int n1, z = rank[zs];
        cg_n1to1(fn, 1, z, &n1);
        for (int k = 1; k <= n1; k++) {
            esg_cgns_1to1_t *r = &g->c[g->n1to1];
            char donor[33];
            cgsize_t range[4], drange[4];
            if (cg_1to1_read(fn, 1, z, k, r->name, donor, range, drange, r->transform)) {
                st = esg_error_set(err, ESG_EINVAL, "%s: zone '%s': 1to1 %d: %s", path,
                                   g->zone[zs].zone, k, cg_get_error());
                goto done;
            }
            r->zone = zs;
            r->donor = -1;
            for (int o = 0; o < nz; o++)
                if (strcmp(g->zone[o].zone, donor) == 0)
                    r->donor = o;
            if (r->donor < 0) {
                st = esg_error_set(err, ESG_EINVAL, "%s: zone '%s': 1to1 '%s': no zone '%s'",
                                   path, g->zone[zs].zone, r->name, donor);
                goto done;
            }
            for (int q = 0; q < 4; q++) {
                r->range[q] = (long)range[q];
                r->donor_range[q] = (long)drange[q];
            }
            g->n1to1++;
        }
    }
done:
    free(slot);
    cg_close(fn);
    return st;
}

esg_status esg_cgns_read(const char *path, esg_cgns_grid_t *out, esg_error_t *err)
{
    memset(out, 0, sizeof *out);
    struct stat sb;
    if (!path || stat(path, &sb) != 0)
        return esg_error_set(err, ESG_EIO, "%s: %s", path ? path : "(null)", strerror(errno));
    if (!S_ISREG(sb.st_mode))
        return esg_error_set(err, ESG_EIO, "%s: not a regular file", path);
    pthread_mutex_lock(&cgns_lock);
    esg_status st = read_locked(path, (long long)sb.st_size, out, err);
    pthread_mutex_unlock(&cgns_lock);
    if (st != ESG_OK)
        esg_cgns_grid_free(out);
    return st;
}

esg_status esg_cgns_conn_from_shared(const esg_shared_t *sh, size_t nsh, esg_cgns_conn_t **out,
                                     size_t *nconn, esg_error_t *err)
{
    *nconn = 0;
    if (!(*out = calloc(nsh ? nsh : 1, sizeof **out)))
        return esg_error_set(err, ESG_ENOMEM, "cgns: out of memory for %zu shared edges", nsh);
    for (size_t k = 0; k < nsh; k++)
        (*out)[(*nconn)++] = (esg_cgns_conn_t){sh[k].pa, sh[k].sa, sh[k].pb, sh[k].sb,
                                               sh[k].reversed};
    return ESG_OK;
}

esg_status esg_cgns_write_shared(const char *path, const esg_patch_t *const *patches, size_t np,
                                 const esg_shared_t *sh, size_t nsh, esg_error_t *err)
{
    esg_cgns_conn_t *conn = NULL;
    size_t nconn = 0;
    esg_status st = esg_cgns_conn_from_shared(sh, nsh, &conn, &nconn, err);
    if (st == ESG_OK)
        st = esg_cgns_write(path, patches, np, conn, nconn, err);
    free(conn);
    return st;
}
