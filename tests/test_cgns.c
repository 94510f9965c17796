/* test_cgns.c: CGNS round trips (coordinates bitwise, 1-to-1 connectivity
   for every edge pairing), cgnscheck on every file, hostile files. */
#include "esg_cgns.h"

#include <cgnslib.h>
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

/* ------------------------------------------------------------------ */
/* Fixtures                                                            */

/* A hand-built patch whose coordinates use the whole mantissa. */
static esg_patch_t *patch_new(const char *name, int I, int J, double seed)
{
    esg_patch_t *p = calloc(1, sizeof *p);
    ck_assert_ptr_nonnull(p);
    snprintf(p->name, sizeof p->name, "%s", name);
    p->I = I;
    p->J = J;
    size_t n = (size_t)I * (size_t)J;
    p->xyz = malloc(3 * n * sizeof(double));
    ck_assert_ptr_nonnull(p->xyz);
    for (size_t k = 0; k < n; k++) {
        double t = (double)k + seed;
        p->xyz[3 * k] = sin(t) / 3.0;
        p->xyz[3 * k + 1] = -exp(t / 7.0) * 1e-7;
        p->xyz[3 * k + 2] = 1e5 * cos(t * t) + 1.0 / 7.0;
    }
    return p;
}

static void patch_free(esg_patch_t *p)
{
    if (!p)
        return;
    free(p->xyz);
    free(p);
}

static char tmpdir[64];
static char path[256];

static void setup(void)
{
    snprintf(tmpdir, sizeof tmpdir, "/tmp/esg_test_cgns_XXXXXX");
    ck_assert_ptr_nonnull(mkdtemp(tmpdir));
    snprintf(path, sizeof path, "%s/grid.cgns", tmpdir);
}

static void teardown(void)
{
    char cmd[128];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", tmpdir);
    ck_assert_int_eq(system(cmd), 0);
}

/* Node index along side s of an I x J patch: node k of the side (k in
   increasing index order) -> (i, j), 0-based. */
static void side_node(int s, int I, int J, int k, int *i, int *j)
{
    switch (s) {
    case ESG_IMIN: *i = 0; *j = k; break;
    case ESG_IMAX: *i = I - 1; *j = k; break;
    case ESG_JMIN: *i = k; *j = 0; break;
    default: *i = k; *j = J - 1; break;
    }
}

/* Make patch b's side sb hold exactly patch a's side sa nodes, as the
   connection says (so the files describe a grid that really is joined). */
static void glue(const esg_patch_t *a, esg_patch_t *b, const esg_cgns_conn_t *c)
{
    int n = c->sa <= ESG_IMAX ? a->J : a->I;
    for (int k = 0; k < n; k++) {
        int ia, ja, ib, jb;
        side_node(c->sa, a->I, a->J, k, &ia, &ja);
        side_node(c->sb, b->I, b->J, c->reversed ? n - 1 - k : k, &ib, &jb);
        memcpy(&b->xyz[3 * (size_t)(ib + b->I * jb)], &a->xyz[3 * (size_t)(ia + a->I * ja)],
               3 * sizeof(double));
    }
}

/* Runs cgnscheck on `file`; fails the test if it is missing, exits
   nonzero, or reports an error (warnings, such as "dataclass not given", are
   allowed). cgnscheck does not check the transform against the geometry:
   check_geometry does. Returns the
   number of output lines, to show that it ran. */
static int run_cgnscheck(const char *file)
{
    ck_assert_msg(access("/usr/bin/cgnscheck", X_OK) == 0,
                  "cgnscheck not installed: scripts/deps.sh installs cgns-convert");
    char cmd[1200], out[300];
    snprintf(out, sizeof out, "%s.check", file);
    snprintf(cmd, sizeof cmd, "/usr/bin/cgnscheck -w3 '%s' > '%s' 2>&1", file, out);
    int rc = system(cmd);
    ck_assert_msg(rc != -1 && WIFEXITED(rc), "cgnscheck did not run");
    FILE *fp = fopen(out, "r");
    ck_assert_ptr_nonnull(fp);
    char line[1024];
    int lines = 0, errors = 0;
    char first_error[1024] = "";
    while (fgets(line, sizeof line, fp)) {
        lines++;
        /* cgnscheck says "ERROR:..." per fault and "N errors" at the end */
        if (strstr(line, "ERROR") || strstr(line, " errors") || strstr(line, " error\n"))
            if (!errors++)
                snprintf(first_error, sizeof first_error, "%s", line);
    }
    fclose(fp);
    ck_assert_msg(WEXITSTATUS(rc) == 0, "cgnscheck %s exited %d: %s", file, WEXITSTATUS(rc),
                  first_error);
    ck_assert_msg(errors == 0, "cgnscheck %s: %d error lines, first: %s", file, errors,
                  first_error);
    ck_assert_int_gt(lines, 0);
    return lines;
}

/* ------------------------------------------------------------------ */
/* Coordinates                                                         */

START_TEST(coords_bitwise)
{
    esg_patch_t *p[3] = {patch_new("wing", 7, 5, 0.25), patch_new("a/b c", 4, 9, 3.5),
                         patch_new("an-extremely-long-patch-name-of-more-than-32-bytes", 3, 3,
                                   -2.0)};
    esg_error_t err = {0};
    ck_assert_int_eq(esg_cgns_write(path, (const esg_patch_t *const *)p, 3, NULL, 0, &err),
                     ESG_OK);
    esg_cgns_grid_t g;
    ck_assert_msg(esg_cgns_read(path, &g, &err) == ESG_OK, "%s", err.msg);
    ck_assert_uint_eq(g.nzone, 3);
    ck_assert_uint_eq(g.n1to1, 0);
    for (int b = 0; b < 3; b++) {
        ck_assert_int_eq(g.zone[b].I, p[b]->I);
        ck_assert_int_eq(g.zone[b].J, p[b]->J);
        size_t n = 3 * (size_t)p[b]->I * (size_t)p[b]->J;
        ck_assert_int_eq(memcmp(g.zone[b].xyz, p[b]->xyz, n * sizeof(double)), 0);
        ck_assert_str_eq(g.zone[b].name, p[b]->name);
        ck_assert_uint_le(strlen(g.zone[b].zone), 32);
    }
    ck_assert_str_eq(g.zone[0].zone, "wing");
    ck_assert_str_eq(g.zone[1].zone, "a_b_c");
    run_cgnscheck(path);
    esg_cgns_grid_free(&g);
    esg_cgns_grid_free(&g); /* twice is safe */
    for (int b = 0; b < 3; b++)
        patch_free(p[b]);
}
END_TEST

START_TEST(zone_names_unique)
{
    /* three names that sanitize to the same string, one empty */
    esg_patch_t *p[4] = {patch_new("x y", 3, 3, 0), patch_new("x_y", 3, 3, 1),
                         patch_new("x/y", 3, 3, 2), patch_new("", 3, 3, 3)};
    esg_error_t err = {0};
    ck_assert_msg(esg_cgns_write(path, (const esg_patch_t *const *)p, 4, NULL, 0, &err) == ESG_OK,
                  "%s", err.msg);
    esg_cgns_grid_t g;
    ck_assert_int_eq(esg_cgns_read(path, &g, &err), ESG_OK);
    ck_assert_uint_eq(g.nzone, 4);
    for (int a = 0; a < 4; a++) {
        ck_assert_int_ne(g.zone[a].zone[0], '\0');
        for (int b = 0; b < a; b++)
            ck_assert_str_ne(g.zone[a].zone, g.zone[b].zone);
    }
    ck_assert_str_eq(g.zone[1].name, "x_y");
    ck_assert_str_eq(g.zone[2].name, "x/y");
    run_cgnscheck(path);
    esg_cgns_grid_free(&g);
    for (int b = 0; b < 4; b++)
        patch_free(p[b]);
}
END_TEST

/* ------------------------------------------------------------------ */
/* Connectivity                                                        */

/* Transforms worked out by hand, not by esg_cgns_1to1_encode: SIDS
   "donor = T (index - begin) + donor_begin". */
START_TEST(transform_by_hand)
{
    static const struct {
        esg_cgns_conn_t c;
        int t[2];
        long dr[4];
    } k[] = {
        /* a.imax = b.imin, same direction: the classic [1,2] */
        {{0, ESG_IMAX, 1, ESG_IMIN, 0}, {1, 2}, {1, 1, 1, 5}},
        /* a.imax = b.imax, reversed: both axes flip */
        {{0, ESG_IMAX, 1, ESG_IMAX, 1}, {-1, -2}, {5, 5, 5, 1}},
        /* a.imax = b.jmin: a's j runs along b's i, a's +i is b's +j */
        {{0, ESG_IMAX, 1, ESG_JMIN, 0}, {2, 1}, {1, 1, 5, 1}},
        /* a.jmin = b.imin: a's i runs along b's j, a's +j is b's -i */
        {{0, ESG_JMIN, 1, ESG_IMIN, 0}, {2, -1}, {1, 1, 1, 5}},
        /* a.jmax = b.jmin reversed: a's +i is b's -i, a's +j is b's +j */
        {{0, ESG_JMAX, 1, ESG_JMIN, 1}, {-1, 2}, {5, 1, 1, 1}},
    };
    for (size_t q = 0; q < sizeof k / sizeof k[0]; q++) {
        esg_cgns_1to1_t r;
        esg_error_t err = {0};
        ck_assert_int_eq(esg_cgns_1to1_encode(&k[q].c, 5, 5, 5, 5, &r, &err), ESG_OK);
        ck_assert_msg(r.transform[0] == k[q].t[0] && r.transform[1] == k[q].t[1],
                      "case %zu: transform [%d,%d], want [%d,%d]", q, r.transform[0],
                      r.transform[1], k[q].t[0], k[q].t[1]);
        for (int m = 0; m < 4; m++)
            ck_assert_int_eq(r.donor_range[m], k[q].dr[m]);
    }
}
END_TEST

/* For each record: every node of the range, mapped by the transform, lands
   on the donor node with bitwise the same coordinates and inside the donor
   range; one step into the receiving zone maps one step out of the donor
   (the zones abut, they do not overlap). coords = 0 skips the coordinate
   comparison. */
static void check_geometry(const esg_cgns_grid_t *g, int coords)
{
    for (size_t q = 0; q < g->n1to1; q++) {
        const esg_cgns_1to1_t *r = &g->c[q];
        const esg_cgns_zone_t *za = &g->zone[r->zone], *zb = &g->zone[r->donor];
        long T[2][2] = {{0, 0}, {0, 0}}; /* T[row = donor axis][col = own axis] */
        for (int c = 0; c < 2; c++) {
            int t = r->transform[c];
            ck_assert(t != 0 && abs(t) <= 2);
            T[abs(t) - 1][c] = t > 0 ? 1 : -1;
        }
        long lo[2], hi[2];
        for (int d = 0; d < 2; d++) {
            lo[d] = r->range[d] < r->range[2 + d] ? r->range[d] : r->range[2 + d];
            hi[d] = r->range[d] < r->range[2 + d] ? r->range[2 + d] : r->range[d];
        }
        int nax = lo[0] == hi[0] ? 0 : 1; /* own normal axis */
        long inward = r->range[nax] == 1 ? 1 : -1;
        int count = 0;
        for (long j = lo[1]; j <= hi[1]; j++)
            for (long i = lo[0]; i <= hi[0]; i++) {
                long d[2] = {i - r->range[0], j - r->range[1]}, e[2];
                for (int row = 0; row < 2; row++)
                    e[row] = T[row][0] * d[0] + T[row][1] * d[1] + r->donor_range[row];
                ck_assert(e[0] >= 1 && e[0] <= zb->I && e[1] >= 1 && e[1] <= zb->J);
                const double *xa = &za->xyz[3 * (size_t)((i - 1) + za->I * (j - 1))];
                const double *xb = &zb->xyz[3 * (size_t)((e[0] - 1) + zb->I * (e[1] - 1))];
                ck_assert_msg(!coords || memcmp(xa, xb, 3 * sizeof(double)) == 0,
                              "record %s: node (%ld,%ld) -> (%ld,%ld) differs", r->name, i, j,
                              e[0], e[1]);
                /* one step inside a maps to one step outside b */
                d[nax] += inward;
                for (int row = 0; row < 2; row++)
                    e[row] = T[row][0] * d[0] + T[row][1] * d[1] + r->donor_range[row];
                ck_assert_msg(e[0] < 1 || e[0] > zb->I || e[1] < 1 || e[1] > zb->J,
                              "record %s: the zones overlap", r->name);
                count++;
            }
        ck_assert_int_ge(count, 2);
    }
}

/* The records read back are exactly the conns written, once from each
   side, and decode to them. */
static void check_records(const esg_cgns_grid_t *g, const esg_cgns_conn_t *conn, size_t n)
{
    ck_assert_uint_eq(g->n1to1, 2 * n);
    int *seen = calloc(2 * n, sizeof *seen);
    ck_assert_ptr_nonnull(seen);
    for (size_t q = 0; q < g->n1to1; q++) {
        esg_cgns_conn_t d;
        esg_error_t err = {0};
        ck_assert_msg(esg_cgns_1to1_decode(&g->c[q], g, &d, &err) == ESG_OK, "%s", err.msg);
        int hit = 0;
        for (size_t c = 0; c < n && !hit; c++) {
            const esg_cgns_conn_t *w = &conn[c];
            if (d.pa == w->pa && d.sa == w->sa && d.pb == w->pb && d.sb == w->sb &&
                d.reversed == w->reversed && !seen[2 * c])
                hit = 1, seen[2 * c] = 1;
            else if (d.pa == w->pb && d.sa == w->sb && d.pb == w->pa && d.sb == w->sa &&
                     d.reversed == w->reversed && !seen[2 * c + 1])
                hit = 1, seen[2 * c + 1] = 1;
        }
        ck_assert_msg(hit, "record %s (%d.%s - %d.%s rev %d) was not written", g->c[q].name,
                      d.pa, esg_edge_side_name(d.sa), d.pb, esg_edge_side_name(d.sb),
                      d.reversed);
    }
    for (size_t c = 0; c < 2 * n; c++)
        ck_assert(seen[c]);
    free(seen);
}

/* Every side of a against every side of b, both directions: 32 files. */
START_TEST(every_pairing)
{
    int files = 0, checklines = 0;
    for (int sa = 0; sa < 4; sa++)
        for (int sb = 0; sb < 4; sb++)
            for (int rev = 0; rev < 2; rev++) {
                /* a is 6 x 4, b is sized so that side sb has as many nodes as sa */
                int n = sa <= ESG_IMAX ? 4 : 6;
                int Ib = sb <= ESG_IMAX ? 5 : n, Jb = sb <= ESG_IMAX ? n : 5;
                esg_patch_t *p[2] = {patch_new("a", 6, 4, 0.5), patch_new("b", Ib, Jb, 9.5)};
                esg_cgns_conn_t c = {0, sa, 1, sb, rev};
                glue(p[0], p[1], &c);
                esg_error_t err = {0};
                ck_assert_msg(esg_cgns_write(path, (const esg_patch_t *const *)p, 2, &c, 1,
                                             &err) == ESG_OK,
                              "%s", err.msg);
                esg_cgns_grid_t g;
                ck_assert_int_eq(esg_cgns_read(path, &g, &err), ESG_OK);
                check_records(&g, &c, 1);
                check_geometry(&g, 1);
                for (int b = 0; b < 2; b++)
                    ck_assert_int_eq(memcmp(g.zone[b].xyz, p[b]->xyz,
                                            3 * sizeof(double) * (size_t)p[b]->I *
                                                (size_t)p[b]->J),
                                     0);
                checklines += run_cgnscheck(path);
                files++;
                esg_cgns_grid_free(&g);
                patch_free(p[0]);
                patch_free(p[1]);
            }
    ck_assert_int_eq(files, 32);
    ck_assert_int_gt(checklines, 32);
}
END_TEST

/* A 2 x 2 arrangement of patches with mixed orientations plus a periodic
   seam of one patch onto itself: 5 edges, 10 records in one file. */
START_TEST(multi_block_set)
{
    esg_patch_t *p[4] = {patch_new("p0", 5, 4, 0), patch_new("p1", 4, 5, 100),
                         patch_new("p2", 5, 6, 200), patch_new("p3", 6, 4, 300)};
    esg_cgns_conn_t c[5] = {
        {0, ESG_IMAX, 1, ESG_JMIN, 0}, /* p0's 4-node imax is p1's 4-node jmin */
        {0, ESG_JMAX, 2, ESG_JMIN, 1}, /* 5 nodes, reversed */
        {1, ESG_JMAX, 3, ESG_IMIN, 1}, /* 4 nodes, reversed */
        {2, ESG_IMAX, 3, ESG_JMAX, 0}, /* 6 nodes */
        {3, ESG_IMIN, 3, ESG_IMAX, 0}, /* periodic seam */
    };
    esg_error_t err = {0};
    ck_assert_msg(esg_cgns_write(path, (const esg_patch_t *const *)p, 4, c, 5, &err) == ESG_OK,
                  "%s", err.msg);
    esg_cgns_grid_t g;
    ck_assert_int_eq(esg_cgns_read(path, &g, &err), ESG_OK);
    check_records(&g, c, 5);
    esg_cgns_grid_free(&g);
    /* the same edges as the solver's shared edges (fixed, floating, the
       periodic seam) give the same records through the one builder */
    esg_shared_t sh[5];
    for (int k = 0; k < 5; k++)
        sh[k] = (esg_shared_t){c[k].pa, c[k].sa, c[k].pb, c[k].sb, c[k].reversed, 0.5, 0.5,
                               k % 2 ? ESG_SHARE_FLOATING : ESG_SHARE_FIXED};
    ck_assert_msg(esg_cgns_write_shared(path, (const esg_patch_t *const *)p, 4, sh, 5, &err) ==
                      ESG_OK,
                  "%s", err.msg);
    ck_assert_int_eq(esg_cgns_read(path, &g, &err), ESG_OK);
    check_records(&g, c, 5);
    /* the coordinates are not glued here (every_pairing checks them); the
       index mapping of all 10 records still lands inside and abuts */
    check_geometry(&g, 0);
    run_cgnscheck(path);
    esg_cgns_grid_free(&g);
    for (int b = 0; b < 4; b++)
        patch_free(p[b]);
}
END_TEST

/* A record with a transform that does not fit its ranges is refused. */
START_TEST(decode_rejects_bad_transform)
{
    esg_patch_t *p[2] = {patch_new("a", 5, 5, 0), patch_new("b", 5, 5, 1)};
    esg_cgns_conn_t c = {0, ESG_IMAX, 1, ESG_IMIN, 0};
    esg_error_t err = {0};
    ck_assert_int_eq(esg_cgns_write(path, (const esg_patch_t *const *)p, 2, &c, 1, &err), ESG_OK);
    esg_cgns_grid_t g;
    ck_assert_int_eq(esg_cgns_read(path, &g, &err), ESG_OK);
    esg_cgns_1to1_t r = g.c[0];
    esg_cgns_conn_t d;
    r.transform[0] = -1;
    ck_assert_int_eq(esg_cgns_1to1_decode(&r, &g, &d, &err), ESG_EINVAL);
    ck_assert_ptr_nonnull(strstr(err.msg, "transform"));
    r = g.c[0];
    r.range[3] = 3; /* part of an edge */
    ck_assert_int_eq(esg_cgns_1to1_decode(&r, &g, &d, &err), ESG_EINVAL);
    r = g.c[0];
    r.donor = 7;
    ck_assert_int_eq(esg_cgns_1to1_decode(&r, &g, &d, &err), ESG_EINVAL);
    esg_cgns_grid_free(&g);
    patch_free(p[0]);
    patch_free(p[1]);
}
END_TEST

/* ------------------------------------------------------------------ */
/* Hostile input                                                       */

START_TEST(bad_paths)
{
    esg_patch_t *p = patch_new("a", 3, 3, 0);
    esg_error_t err = {0};
    const char *bad = "/nonexistent-dir/esg/grid.cgns";
    ck_assert_int_eq(esg_cgns_write(bad, (const esg_patch_t *const *)&p, 1, NULL, 0, &err),
                     ESG_EIO);
    ck_assert_ptr_nonnull(strstr(err.msg, bad));
    ck_assert_int_ne(access(bad, F_OK), 0);
    /* a directory as the file */
    ck_assert_int_eq(esg_cgns_write(tmpdir, (const esg_patch_t *const *)&p, 1, NULL, 0, &err),
                     ESG_EIO);
    ck_assert_int_eq(esg_cgns_write("", (const esg_patch_t *const *)&p, 1, NULL, 0, &err),
                     ESG_EINVAL);
    esg_cgns_grid_t g;
    ck_assert_int_eq(esg_cgns_read(bad, &g, &err), ESG_EIO);
    ck_assert_uint_eq(g.nzone, 0);
    ck_assert_ptr_null(g.zone);
    ck_assert_int_eq(esg_cgns_read(tmpdir, &g, &err), ESG_EIO);
    patch_free(p);
}
END_TEST

START_TEST(bad_arguments)
{
    esg_patch_t *p[2] = {patch_new("a", 4, 5, 0), patch_new("b", 4, 4, 1)};
    const esg_patch_t *const *pp = (const esg_patch_t *const *)p;
    esg_error_t err = {0};
    esg_cgns_conn_t c;
    c = (esg_cgns_conn_t){0, ESG_IMAX, 1, ESG_IMIN, 0}; /* 5 nodes vs 4 */
    ck_assert_int_eq(esg_cgns_write(path, pp, 2, &c, 1, &err), ESG_EINVAL);
    ck_assert_ptr_nonnull(strstr(err.msg, "conn 0"));
    c = (esg_cgns_conn_t){0, ESG_JMAX, 2, ESG_IMIN, 0};
    ck_assert_int_eq(esg_cgns_write(path, pp, 2, &c, 1, &err), ESG_EINVAL);
    c = (esg_cgns_conn_t){0, 4, 1, ESG_IMIN, 0};
    ck_assert_int_eq(esg_cgns_write(path, pp, 2, &c, 1, &err), ESG_EINVAL);
    c = (esg_cgns_conn_t){1, ESG_IMIN, 1, ESG_IMIN, 0};
    ck_assert_int_eq(esg_cgns_write(path, pp, 2, &c, 1, &err), ESG_EINVAL);
    c = (esg_cgns_conn_t){0, ESG_JMAX, 1, ESG_JMIN, 2};
    ck_assert_int_eq(esg_cgns_write(path, pp, 2, &c, 1, &err), ESG_EINVAL);
    ck_assert_int_eq(esg_cgns_write(path, pp, 2, NULL, 1, &err), ESG_EINVAL);
    ck_assert_int_eq(esg_cgns_write(path, pp, 0, NULL, 0, &err), ESG_EINVAL);
    p[1]->xyz[7] = NAN;
    ck_assert_int_eq(esg_cgns_write(path, pp, 2, NULL, 0, &err), ESG_EINVAL);
    ck_assert_ptr_nonnull(strstr(err.msg, "non-finite"));
    ck_assert_int_ne(access(path, F_OK), 0); /* nothing written */
    patch_free(p[0]);
    patch_free(p[1]);
}
END_TEST

static void write_bytes(const char *file, const void *b, size_t n)
{
    FILE *fp = fopen(file, "wb");
    ck_assert_ptr_nonnull(fp);
    ck_assert_uint_eq(fwrite(b, 1, n, fp), n);
    ck_assert_int_eq(fclose(fp), 0);
}

START_TEST(hostile_files)
{
    esg_cgns_grid_t g;
    esg_error_t err = {0};
    /* empty, text, and an HDF5-looking header with nothing behind it */
    write_bytes(path, "", 0);
    ck_assert_int_ne(esg_cgns_read(path, &g, &err), ESG_OK);
    write_bytes(path, "not a CGNS file at all\n", 23);
    ck_assert_int_ne(esg_cgns_read(path, &g, &err), ESG_OK);
    ck_assert_ptr_null(g.zone);
    static const unsigned char hdf5[16] = {0x89, 'H', 'D', 'F', '\r', '\n', 0x1a, '\n'};
    write_bytes(path, hdf5, sizeof hdf5);
    ck_assert_int_ne(esg_cgns_read(path, &g, &err), ESG_OK);

    /* a real file cut in half */
    esg_patch_t *p[2] = {patch_new("a", 30, 20, 0), patch_new("b", 30, 20, 1)};
    esg_cgns_conn_t c = {0, ESG_IMAX, 1, ESG_IMIN, 0};
    ck_assert_int_eq(esg_cgns_write(path, (const esg_patch_t *const *)p, 2, &c, 1, &err), ESG_OK);
    struct stat sb;
    ck_assert_int_eq(stat(path, &sb), 0);
    ck_assert_int_eq(truncate(path, sb.st_size / 2), 0);
    ck_assert_int_ne(esg_cgns_read(path, &g, &err), ESG_OK);
    ck_assert_uint_eq(g.nzone, 0);
    patch_free(p[0]);
    patch_free(p[1]);

    /* a valid CGNS file that is a 3-D volume grid, not ours */
    int fn, B, Z;
    ck_assert_int_eq(cg_open(path, CG_MODE_WRITE, &fn), 0);
    ck_assert_int_eq(cg_base_write(fn, "vol", 3, 3, &B), 0);
    cgsize_t size[9] = {2, 2, 2, 1, 1, 1, 0, 0, 0};
    ck_assert_int_eq(cg_zone_write(fn, B, "z", size, CGNS_ENUMV(Structured), &Z), 0);
    ck_assert_int_eq(cg_close(fn), 0);
    ck_assert_int_eq(esg_cgns_read(path, &g, &err), ESG_EINVAL);
    ck_assert_ptr_nonnull(strstr(err.msg, "CellDimension 2"));

    /* a 2-D zone that claims more nodes than the file could hold */
    ck_assert_int_eq(cg_open(path, CG_MODE_WRITE, &fn), 0);
    ck_assert_int_eq(cg_base_write(fn, "ESG", 2, 3, &B), 0);
    cgsize_t big[6] = {40000, 40000, 39999, 39999, 0, 0};
    ck_assert_int_eq(cg_zone_write(fn, B, "big", big, CGNS_ENUMV(Structured), &Z), 0);
    ck_assert_int_eq(cg_close(fn), 0);
    ck_assert_int_eq(esg_cgns_read(path, &g, &err), ESG_EINVAL);
    ck_assert_ptr_nonnull(strstr(err.msg, "cannot fit"));

    /* a zone without coordinates */
    ck_assert_int_eq(cg_open(path, CG_MODE_WRITE, &fn), 0);
    ck_assert_int_eq(cg_base_write(fn, "ESG", 2, 3, &B), 0);
    cgsize_t small[6] = {3, 3, 2, 2, 0, 0};
    ck_assert_int_eq(cg_zone_write(fn, B, "bare", small, CGNS_ENUMV(Structured), &Z), 0);
    ck_assert_int_eq(cg_close(fn), 0);
    ck_assert_int_eq(esg_cgns_read(path, &g, &err), ESG_EINVAL);
}
END_TEST

/* What every reader opens: base "Base", a FlowSolution at the vertices with
   f, g, u, v (the patch's doubles, bit for bit), one Family per zone named
   by the zone's FamilyName; cgnscheck finds no error. */
START_TEST(flow_solution_and_families)
{
    esg_patch_t *p[2] = {patch_new("wing", 5, 4, 0.5), patch_new("F_wing", 3, 4, 2.0)};
    for (int b = 0; b < 2; b++) {
        size_t n = (size_t)p[b]->I * (size_t)p[b]->J;
        p[b]->uv = malloc(2 * n * sizeof(double));
        p[b]->f = malloc(n * sizeof(double));
        p[b]->g = malloc(n * sizeof(double));
        for (size_t k = 0; k < n; k++) {
            p[b]->uv[2 * k] = 0.1 * (double)k + b;
            p[b]->uv[2 * k + 1] = 1.0 / (3.0 + (double)k);
            p[b]->f[k] = 1.0 + sin((double)k) / 7;
            p[b]->g[k] = 2.0 - cos((double)k) / 9;
        }
    }
    esg_error_t err = {0};
    ck_assert_int_eq(esg_cgns_write(path, (const esg_patch_t *const *)p, 2, NULL, 0, &err), ESG_OK);
    int fn, nb, nz, nf;
    ck_assert_int_eq(cg_open(path, CG_MODE_READ, &fn), 0);
    ck_assert_int_eq(cg_nbases(fn, &nb), 0);
    ck_assert_int_eq(nb, 1);
    char bname[33];
    int cell, phys;
    ck_assert_int_eq(cg_base_read(fn, 1, bname, &cell, &phys), 0);
    ck_assert_str_eq(bname, "Base");
    ck_assert_int_eq(cg_nfamilies(fn, 1, &nf), 0);
    ck_assert_int_eq(nf, 2);
    ck_assert_int_eq(cg_nzones(fn, 1, &nz), 0);
    ck_assert_int_eq(nz, 2);
    int seen = 0;
    for (int z = 1; z <= nz; z++) {
        char zname[33];
        cgsize_t size[6];
        ck_assert_int_eq(cg_zone_read(fn, 1, z, zname, size), 0);
        int b = strcmp(zname, "wing") == 0 ? 0 : 1;
        seen |= 1 << b;
        const esg_patch_t *q = p[b];
        size_t n = (size_t)q->I * (size_t)q->J;
        char fam[33], want[33];
        ck_assert_int_eq(cg_goto(fn, 1, "Zone_t", z, "end"), 0);
        ck_assert_int_eq(cg_famname_read(fam), 0);
        /* zone "F_wing" exists, so patch "wing"'s family cannot be "F_wing" */
        snprintf(want, sizeof want, "%s", b == 0 ? "Family.1" : "F_F_wing");
        ck_assert_str_eq(fam, want);
        int ns;
        ck_assert_int_eq(cg_nsols(fn, 1, z, &ns), 0);
        ck_assert_int_eq(ns, 1);
        char sname[33];
        CGNS_ENUMT(GridLocation_t) loc;
        ck_assert_int_eq(cg_sol_info(fn, 1, z, 1, sname, &loc), 0);
        ck_assert_str_eq(sname, "FlowSolution");
        ck_assert_int_eq(loc, CGNS_ENUMV(Vertex));
        static const char *const field[4] = {"f", "g", "u", "v"};
        double *buf = malloc(n * sizeof *buf);
        cgsize_t rmin[2] = {1, 1}, rmax[2] = {q->I, q->J};
        for (int k = 0; k < 4; k++) {
            ck_assert_int_eq(cg_field_read(fn, 1, z, 1, field[k], CGNS_ENUMV(RealDouble), rmin,
                                           rmax, buf), 0);
            for (size_t t = 0; t < n; t++) {
                double w = k == 0 ? q->f[t] : k == 1 ? q->g[t] : q->uv[2 * t + (size_t)(k - 2)];
                ck_assert_msg(memcmp(&buf[t], &w, sizeof w) == 0, "%s[%zu] of %s", field[k], t,
                              zname);
            }
        }
        free(buf);
    }
    ck_assert_int_eq(seen, 3);
    ck_assert_int_eq(cg_close(fn), 0);
    run_cgnscheck(path);
    for (int b = 0; b < 2; b++) {
        free(p[b]->uv);
        free(p[b]->f);
        free(p[b]->g);
        patch_free(p[b]);
    }
}
END_TEST

static Suite *cgns_suite(void)
{
    Suite *s = suite_create("cgns");
    TCase *tc = tcase_create("cgns");
    tcase_add_checked_fixture(tc, setup, teardown);
    tcase_set_timeout(tc, 120);
    tcase_add_test(tc, coords_bitwise);
    tcase_add_test(tc, zone_names_unique);
    tcase_add_test(tc, transform_by_hand);
    tcase_add_test(tc, every_pairing);
    tcase_add_test(tc, multi_block_set);
    tcase_add_test(tc, decode_rejects_bad_transform);
    tcase_add_test(tc, bad_paths);
    tcase_add_test(tc, bad_arguments);
    tcase_add_test(tc, hostile_files);
    tcase_add_test(tc, flow_solution_and_families);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(cgns_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
