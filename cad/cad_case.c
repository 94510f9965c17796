/* cad_case.c: a case file from a B-rep's topology (cad_case.h). */
#include "cad_case.h"

#include "esg_json.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define MAXW 256     /* edges of one outer wire                    */
#define NSAMP 17     /* samples per edge for lengths and iso tests */

enum { S_IMIN = 0, S_IMAX = 1, S_JMIN = 2, S_JMAX = 3 };
static const char *const slot_name[4] = {"imin", "imax", "jmin", "jmax"};

typedef struct {
    int first, count;    /* wire edges first .. first+count-1 (cyclic)      */
    int kind;            /* 0: u = value, 1: v = value, 2: on its CAD edges' */
                         /* curves (a chain when several), with pcurves      */
    int forward;         /* the wire runs along the side from its node 1     */
    double value;
    int collapsed;       /* every edge degenerate: one point in 3-D          */
    int slot;            /* S_IMIN ..                                         */
    double len;          /* 3-D length                                       */
    int joined;          /* already in a join                                 */
    int intersect;       /* patch index of the surface it intersects, or -1   */
} side_t;

typedef struct {
    int face;
    int ok;
    char reason[320];
    occt_face_info_t info;
    occt_wire_edge_t w[MAXW];
    size_t nw;
    double elen[MAXW];       /* 3-D length of each wire edge        */
    side_t side[4];
    int by_slot[4];          /* side index of each slot             */
    double uv[4][2];         /* patch corners (imin,jmin), (imax,jmin), (imin,jmax), (imax,jmax) */
    double xyz[4][3];
    int patch;               /* index among the gridded faces        */
    int dims[2];
} fdata_t;

void cad_case_opts_default(cad_case_opts_t *o)
{
    memset(o, 0, sizeof *o);
    o->joins = CAD_JOINS_LINES;
    o->periodic = 1;
    o->collapsed = 1;
    o->tangent_deg = 2;
    o->corner_deg = 20;
}

void cad_served_domain(const occt_face_info_t *fi, double dom[4])
{
    double du = fi->dom[1] - fi->dom[0], dv = fi->dom[3] - fi->dom[2];
    double eu = CAD_EXTEND * du, ev = CAD_EXTEND * dv;
    dom[0] = fi->dom[0] - eu;
    dom[1] = fi->dom[1] + eu;
    dom[2] = fi->dom[2] - ev;
    dom[3] = fi->dom[3] + ev;
}

static void skip(fdata_t *F, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(F->reason, sizeof F->reason, fmt, ap);
    va_end(ap);
    F->ok = 0;
}

static double dot3(const double *a, const double *b)
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

/* Edge list of a side as text ("E3, E4"). */
static void side_edges(const fdata_t *F, const side_t *s, char *buf, size_t cap)
{
    size_t used = 0;
    buf[0] = 0;
    for (int k = 0; k < s->count && used < cap; k++) {
        int w = snprintf(buf + used, cap - used, "%sE%d", k ? ", " : "",
                         F->w[(size_t)(s->first + k) % F->nw].edge);
        if (w < 0)
            break;
        used += (size_t)w;
    }
}

/* The angle in degrees between uv directions a and b at served (u, v),
   measured with the surface's first fundamental form (so it is the 3-D angle
   between the curves); in the plain (u, v) plane where the metric
   degenerates (a pole). */
static double turn_angle(const occt_model_t *m, int face, const double uv[2], const double a[2],
                         const double b[2])
{
    double o[18];
    char err[OCCT_MSG];
    double G[3] = {1, 0, 1};
    if (occt_face_eval(m, face, 1, uv, o, err) == 0) {
        double E = dot3(o + 3, o + 3), Fm = dot3(o + 3, o + 6), Gm = dot3(o + 6, o + 6);
        double aa = E * a[0] * a[0] + 2 * Fm * a[0] * a[1] + Gm * a[1] * a[1];
        double bb = E * b[0] * b[0] + 2 * Fm * b[0] * b[1] + Gm * b[1] * b[1];
        double ea = a[0] * a[0] + a[1] * a[1], eb = b[0] * b[0] + b[1] * b[1];
        double scale = E + Gm;
        if (aa > 1e-12 * scale * ea && bb > 1e-12 * scale * eb) {
            G[0] = E;
            G[1] = Fm;
            G[2] = Gm;
        }
    }
    double ab = G[0] * a[0] * b[0] + G[1] * (a[0] * b[1] + a[1] * b[0]) + G[2] * a[1] * b[1];
    double aa = G[0] * a[0] * a[0] + 2 * G[1] * a[0] * a[1] + G[2] * a[1] * a[1];
    double bb = G[0] * b[0] * b[0] + 2 * G[1] * b[0] * b[1] + G[2] * b[1] * b[1];
    if (!(aa > 0 && bb > 0))
        return 0;
    double c = ab / sqrt(aa * bb);
    c = c > 1 ? 1 : c < -1 ? -1 : c;
    return acos(c) * 180.0 / M_PI;
}

/* Samples of wire edge k's pcurve in the wire's direction: uv[2 i], i < NSAMP,
   and the start and end directions. */
static int edge_samples(const occt_model_t *m, fdata_t *F, size_t k, double uv[2 * NSAMP],
                        double d0[2], double d1[2], char *err)
{
    const occt_wire_edge_t *w = &F->w[k];
    double t[NSAMP], out[6 * NSAMP];
    for (int i = 0; i < NSAMP; i++) {
        double s = (double)i / (NSAMP - 1);
        if (!w->forward)
            s = 1 - s;
        t[i] = w->t0 + (w->t1 - w->t0) * s;
    }
    if (occt_wire_pcurve_eval(m, F->face, k, NSAMP, t, out, err))
        return -1;
    double sg = w->forward ? 1 : -1;
    for (int i = 0; i < NSAMP; i++) {
        uv[2 * i] = out[6 * i];
        uv[2 * i + 1] = out[6 * i + 1];
    }
    d0[0] = sg * out[2];
    d0[1] = sg * out[3];
    d1[0] = sg * out[6 * (NSAMP - 1) + 2];
    d1[1] = sg * out[6 * (NSAMP - 1) + 3];
    /* 3-D length by chords of the surface points. */
    double xyz[18 * NSAMP];
    if (occt_face_eval(m, F->face, NSAMP, uv, xyz, err))
        return -1;
    double len = 0;
    for (int i = 1; i < NSAMP; i++) {
        double dx = xyz[18 * i] - xyz[18 * (i - 1)], dy = xyz[18 * i + 1] - xyz[18 * (i - 1) + 1],
               dz = xyz[18 * i + 2] - xyz[18 * (i - 1) + 2];
        len += sqrt(dx * dx + dy * dy + dz * dz);
    }
    F->elen[k] = len;
    return 0;
}

static double snap(double v, double lo, double hi)
{
    double tol = 1e-9 * (hi - lo);
    if (fabs(v - lo) <= tol)
        return lo;
    if (fabs(v - hi) <= tol)
        return hi;
    return v;
}

/* Nodes 0 and n-1 of a slot: corner indices into F->xyz. */
static void slot_ends(int slot, int *c0, int *c1)
{
    static const int ends[4][2] = {{0, 2}, {1, 3}, {0, 1}, {2, 3}};
    *c0 = ends[slot][0];
    *c1 = ends[slot][1];
}

/* Analyse one face: corners, sides, slots. Sets F->ok or F->reason. */
static int analyse_face(const occt_model_t *m, const cad_case_opts_t *o, fdata_t *F, char *err)
{
    F->ok = 1;
    if (occt_face_info(m, F->face, &F->info, err))
        return -1;
    if (F->info.nwires > 1) {
        skip(F, "it has %d inner wires (holes); only faces bounded by one wire are gridded",
             F->info.nwires - 1);
        return 0;
    }
    if (occt_face_wire(m, F->face, MAXW, F->w, &F->nw, err))
        return -1;
    if (F->nw < 4) {
        skip(F, "its outer wire has %zu edge%s; a patch needs four sides", F->nw,
             F->nw == 1 ? "" : "s");
        return 0;
    }
    static double S[MAXW][2 * NSAMP], D0[MAXW][2], D1[MAXW][2];
    for (size_t k = 0; k < F->nw; k++)
        if (edge_samples(m, F, k, S[k], D0[k], D1[k], err))
            return -1;
    /* Turning angle at the start of each wire edge. */
    double turn[MAXW];
    for (size_t k = 0; k < F->nw; k++) {
        size_t p = (k + F->nw - 1) % F->nw;
        turn[k] = turn_angle(m, F->face, S[k], D1[p], D0[k]);
    }
    int corner[4];
    int used[MAXW] = {0};
    for (int c = 0; c < 4; c++) {
        int best = -1;
        for (size_t k = 0; k < F->nw; k++)
            if (!used[k] && (best < 0 || turn[k] > turn[best]))
                best = (int)k;
        used[best] = 1;
        corner[c] = best;
    }
    for (int a = 0; a < 4; a++) /* ascending */
        for (int b = a + 1; b < 4; b++)
            if (corner[b] < corner[a]) {
                int t = corner[a];
                corner[a] = corner[b];
                corner[b] = t;
            }
    double weakest = 180;
    for (int c = 0; c < 4; c++)
        weakest = fmin(weakest, turn[corner[c]]);
    if (weakest <= o->corner_deg) {
        int sharp = 0;
        for (size_t k = 0; k < F->nw; k++)
            sharp += turn[k] > o->corner_deg;
        skip(F, "only %d corner%s turn by more than %g degrees (%zu edges); a patch needs four",
             sharp, sharp == 1 ? "" : "s", o->corner_deg, F->nw);
        return 0;
    }
    double dom[4];
    memcpy(dom, F->info.dom, sizeof dom);
    for (int s = 0; s < 4; s++) {
        side_t *sd = &F->side[s];
        sd->first = corner[s];
        sd->count = (corner[(s + 1) % 4] - corner[s] + (int)F->nw) % (int)F->nw;
        if (sd->count == 0)
            sd->count = (int)F->nw;
        sd->intersect = -1;
        double u0 = S[sd->first][0], v0 = S[sd->first][1], du = 0, dv = 0;
        sd->collapsed = 1;
        sd->len = 0;
        for (int k = 0; k < sd->count; k++) {
            size_t e = (size_t)(sd->first + k) % F->nw;
            sd->collapsed &= F->w[e].degenerate;
            sd->len += F->elen[e];
            for (int i = 0; i < NSAMP; i++) {
                du = fmax(du, fabs(S[e][2 * i] - u0));
                dv = fmax(dv, fabs(S[e][2 * i + 1] - v0));
            }
        }
        char names[200];
        side_edges(F, sd, names, sizeof names);
        double tu = 1e-9 * (dom[1] - dom[0]), tv = 1e-9 * (dom[3] - dom[2]);
        if (du <= tu && dv > tv) {
            sd->kind = 0;
            sd->value = snap(u0, dom[0], dom[1]);
        } else if (dv <= tv && du > tu) {
            sd->kind = 1;
            sd->value = snap(v0, dom[2], dom[3]);
        } else {
            sd->kind = 2;
            if (sd->collapsed) {
                skip(F, "side %d (%s) is collapsed but not a parameter line", s + 1, names);
                return 0;
            }
        }
        if (sd->collapsed && !o->collapsed) {
            skip(F, "side %d (%s) is collapsed to a point (a pole), and --no-collapsed "
                 "was given", s + 1, names);
            return 0;
        }
    }
    /* Slots in the wire's order: counter-clockwise in served (u, v) a patch
       runs jmin, imax, jmax, imin; clockwise jmin, imin, jmax, imax. Of the
       four rotations take one that puts u lines on imin/imax and v lines on
       jmin/jmax, preferring imin below imax (and jmin below jmax) in value. */
    double area = 0;
    for (size_t k = 0; k < F->nw; k++)
        for (int i = 0; i + 1 < NSAMP; i++)
            area += S[k][2 * i] * S[k][2 * i + 3] - S[k][2 * i + 2] * S[k][2 * i + 1];
    static const int ccw[4] = {S_JMIN, S_IMAX, S_JMAX, S_IMIN}, cw[4] = {S_JMIN, S_IMIN, S_JMAX, S_IMAX};
    const int *seq = area > 0 ? ccw : cw;
    int best = -1, best_score = -1;
    for (int shift = 0; shift < 4; shift++) {
        int score = 0, ok = 1;
        for (int q = 0; q < 4 && ok; q++) {
            const side_t *sd = &F->side[q], *op = &F->side[(q + 2) % 4];
            int slot = seq[(q + shift) % 4];
            int islot = slot <= S_IMAX;
            if (sd->kind != 2 && sd->kind != (islot ? 0 : 1))
                ok = 0;
            else if (sd->kind != 2 && op->kind == sd->kind)
                score += (sd->value < op->value) == (slot == S_IMIN || slot == S_JMIN);
        }
        if (ok && score > best_score) {
            best = shift;
            best_score = score;
        }
    }
    if (best < 0) {
        skip(F, "its parameter-line sides do not face each other (u lines facing v lines)");
        return 0;
    }
    int flip = 0;
    for (size_t q = 0; q < o->nflip; q++)
        flip |= o->flip[q] == F->face;
    for (int q = 0; q < 4; q++) {
        side_t *sd = &F->side[q], *op = &F->side[(q + 2) % 4];
        int slot = seq[(q + best) % 4];
        if (flip && slot <= S_IMAX)
            slot = slot == S_IMIN ? S_IMAX : S_IMIN;
        if (sd->kind != 2 && op->kind == sd->kind && sd->value == op->value) {
            skip(F, "two opposite sides lie on the same %c = %.17g line", sd->kind ? 'v' : 'u',
                 sd->value);
            return 0;
        }
        sd->slot = slot;
        F->by_slot[slot] = q;
    }
    /* Patch corners: where side q-1 ends and side q begins. */
    int junction[4];
    for (int q = 0; q < 4; q++) {
        int a = F->side[(q + 3) % 4].slot, b = F->side[q].slot;
        int is = a <= S_IMAX ? a : b, js = a <= S_IMAX ? b : a;
        int c = (is == S_IMAX) + 2 * (js == S_JMAX);
        junction[q] = c;
        double uv[2] = {S[F->side[q].first][0], S[F->side[q].first][1]}, out[18];
        /* on parameter lines, the lines' own values */
        for (int t = 0; t < 2; t++) {
            const side_t *sd = &F->side[t ? q : (q + 3) % 4];
            if (sd->kind == 0)
                uv[0] = sd->value;
            else if (sd->kind == 1)
                uv[1] = sd->value;
        }
        F->uv[c][0] = uv[0];
        F->uv[c][1] = uv[1];
        if (occt_face_eval(m, F->face, 1, uv, out, err))
            return -1;
        memcpy(F->xyz[c], out, 3 * sizeof(double));
    }
    for (int q = 0; q < 4; q++) {
        int c0, c1;
        slot_ends(F->side[q].slot, &c0, &c1);
        F->side[q].forward = junction[q] == c0;
    }
    return 0;
}

static int same_edges(const fdata_t *A, const side_t *a, const fdata_t *B, const side_t *b)
{
    if (a->count != b->count)
        return 0;
    for (int k = 0; k < a->count; k++) {
        int e = A->w[(size_t)(a->first + k) % A->nw].edge, found = 0;
        for (int q = 0; q < b->count && !found; q++)
            found = B->w[(size_t)(b->first + q) % B->nw].edge == e;
        if (!found)
            return 0;
    }
    return 1;
}

static double dist3(const double *a, const double *b)
{
    double d[3] = {a[0] - b[0], a[1] - b[1], a[2] - b[2]};
    return sqrt(dot3(d, d));
}

typedef struct {
    int fa, sa, fb, sb;   /* face data indices and side indices */
    int reversed;
    double kink;
    int floating;
    int shared;
    int as_intersect;     /* shared along the surfaces' intersection   */
    char reason[200];
} join_t;

static int find(int *par, int x)
{
    while (par[x] != x)
        x = par[x] = par[par[x]];
    return x;
}

#define NCURVE 65   /* lattice points per CAD edge curve and pcurve */

/* A lattice curve object of n points of 9 numbers. */
static cJSON *lattice_curve(const char *name, const double *t, const double *pts, size_t n)
{
    cJSON *c = cJSON_CreateObject();
    cJSON_AddStringToObject(c, "name", name);
    cJSON_AddStringToObject(c, "kind", "lattice");
    cJSON_AddItemToObject(c, "t", esg_json_array(t, n));
    cJSON *p = cJSON_AddArrayToObject(c, "points");
    for (size_t i = 0; i < n; i++)
        cJSON_AddItemToArray(p, esg_json_array(pts + 9 * i, 9));
    return c;
}

/* A curve side: for each of its CAD edges, the face's own boundary
   curve r(u(t), v(t)) (its pcurve on its surface: on the surface by
   construction, even where a file's 3-D curve strays from it by the edge's
   tolerance) as a lattice F<face>_E<id>_<k> of c, c', c'' by the chain
   rule, and the pcurve F<face>_E<id>_<k>_uv ((u, v, 0) and derivatives),
   chained in the order of the side's nodes. */
static int add_curve_side(const occt_model_t *m, const fdata_t *F, const side_t *sd,
                          cJSON *curves, cJSON *e, char *err)
{
    cJSON *cn = cJSON_CreateArray(), *pn = cJSON_CreateArray();
    for (int q = 0; q < sd->count; q++) {
        int qq = sd->forward ? q : sd->count - 1 - q;
        size_t k = (size_t)(sd->first + qq) % F->nw;
        const occt_wire_edge_t *w = &F->w[k];
        double t[NCURVE], p6[6 * NCURVE], p9[9 * NCURVE], c9[9 * NCURVE];
        double uv[2 * NCURVE], r[18 * NCURVE];
        for (int i = 0; i < NCURVE; i++)
            t[i] = i + 1 == NCURVE ? w->t1 : w->t0 + (w->t1 - w->t0) * i / (NCURVE - 1.0);
        if (occt_wire_pcurve_eval(m, F->face, k, NCURVE, t, p6, err))
            goto fail;
        for (int i = 0; i < NCURVE; i++) {
            uv[2 * i] = p6[6 * i];
            uv[2 * i + 1] = p6[6 * i + 1];
        }
        if (occt_face_eval(m, F->face, NCURVE, uv, r, err))
            goto fail;
        for (int i = 0; i < NCURVE; i++) {
            const double *o = r + 18 * i, *d = p6 + 6 * i;
            double u1 = d[2], v1 = d[3], u2 = d[4], v2 = d[5];
            for (int x = 0; x < 3; x++) {
                c9[9 * i + x] = o[x];
                c9[9 * i + 3 + x] = o[3 + x] * u1 + o[6 + x] * v1;
                c9[9 * i + 6 + x] = o[9 + x] * u1 * u1 + 2 * o[12 + x] * u1 * v1 +
                                    o[15 + x] * v1 * v1 + o[3 + x] * u2 + o[6 + x] * v2;
                p9[9 * i + 3 * x] = d[2 * x];
                p9[9 * i + 3 * x + 1] = d[2 * x + 1];
                p9[9 * i + 3 * x + 2] = 0;
            }
        }
        char name[48], pname[56];
        snprintf(name, sizeof name, "F%d_E%d_%zu", F->face, w->edge, k);
        snprintf(pname, sizeof pname, "%s_uv", name);
        cJSON_AddItemToArray(curves, lattice_curve(name, t, c9, NCURVE));
        cJSON_AddItemToArray(curves, lattice_curve(pname, t, p9, NCURVE));
        cJSON_AddItemToArray(cn, cJSON_CreateString(name));
        cJSON_AddItemToArray(pn, cJSON_CreateString(pname));
    }
    if (sd->count == 1) {
        cJSON_AddItemToObject(e, "curve", cJSON_Duplicate(cn->child, 1));
        cJSON_AddItemToObject(e, "pcurve", cJSON_Duplicate(pn->child, 1));
        cJSON_Delete(cn);
        cJSON_Delete(pn);
    } else {
        cJSON_AddItemToObject(e, "curve", cn);
        cJSON_AddItemToObject(e, "pcurve", pn);
    }
    return 0;
fail:
    cJSON_Delete(cn);
    cJSON_Delete(pn);
    return -1;
}

int cad_case_build(const occt_model_t *m, const cad_case_opts_t *o, cJSON **case_out,
                   cJSON **map_out, char err[OCCT_MSG])
{
    *case_out = *map_out = NULL;
    int nf = occt_model_nfaces(m);
    size_t nsel = o->faces ? o->nfaces : (size_t)nf;
    for (size_t k = 0; o->faces && k < o->nfaces; k++)
        if (o->faces[k] < 1 || o->faces[k] > nf) {
            snprintf(err, OCCT_MSG, "%s: --faces: no face F%d (the model has F1..F%d)",
                     occt_model_path(m), o->faces[k], nf);
            return -1;
        }
    fdata_t *F = calloc(nsel ? nsel : 1, sizeof *F);
    join_t *J = calloc(4 * (nsel ? nsel : 1), sizeof *J);
    int *par = calloc(2 * (nsel ? nsel : 1), sizeof *par);
    double *clen = calloc(2 * (nsel ? nsel : 1), sizeof *clen);
    int *ccount = calloc(2 * (nsel ? nsel : 1), sizeof *ccount);
    int rc = -1;
    size_t nj = 0;
    cJSON *cs = NULL, *map = NULL;
    if (!F || !J || !par || !clen || !ccount) {
        snprintf(err, OCCT_MSG, "out of memory");
        goto done;
    }
    int ngrid = 0;
    for (size_t k = 0; k < nsel; k++) {
        F[k].face = o->faces ? o->faces[k] : (int)k + 1;
        if (analyse_face(m, o, &F[k], err))
            goto done;
        F[k].patch = F[k].ok ? ngrid++ : -1;
    }
    if (ngrid == 0) {
        size_t used = (size_t)snprintf(err, OCCT_MSG, "%s: no face could be gridded",
                                       occt_model_path(m));
        for (size_t k = 0; k < nsel && k < 3 && used < OCCT_MSG; k++)
            used += (size_t)snprintf(err + used, OCCT_MSG - used, "%s F%d: %s", k ? ";" : ":",
                                     F[k].face, F[k].reason);
        goto done;
    }
    /* Joins: sides of gridded faces made of the same CAD edges. */
    for (size_t a = 0; a < nsel; a++) {
        if (!F[a].ok)
            continue;
        for (int sa = 0; sa < 4; sa++) {
            side_t *A = &F[a].side[sa];
            if (A->joined || A->collapsed)
                continue;
            for (size_t b = a; b < nsel && !A->joined; b++) {
                if (!F[b].ok)
                    continue;
                for (int sb = b == a ? sa + 1 : 0; sb < 4 && !A->joined; sb++) {
                    side_t *B = &F[b].side[sb];
                    if (B->joined || B->collapsed || !same_edges(&F[a], A, &F[b], B))
                        continue;
                    join_t *j = &J[nj++];
                    j->fa = (int)a;
                    j->sa = sa;
                    j->fb = (int)b;
                    j->sb = sb;
                    A->joined = B->joined = 1;
                    int a0, a1, b0, b1;
                    slot_ends(A->slot, &a0, &a1);
                    slot_ends(B->slot, &b0, &b1);
                    j->reversed = dist3(F[a].xyz[a0], F[b].xyz[b0]) > dist3(F[a].xyz[a0], F[b].xyz[b1]);
                    j->kink = 0;
                    for (int q = 0; q < A->count; q++) {
                        occt_edge_info_t ei;
                        if (occt_edge_info(m, F[a].w[(size_t)(A->first + q) % F[a].nw].edge, &ei, err))
                            goto done;
                        j->kink = fmax(j->kink, ei.kink);
                    }
                    j->floating = a == b || j->kink < o->tangent_deg;
                    j->shared = 1;
                    int pole = 0;
                    for (int q = 0; q < 4; q++)
                        pole |= F[a].side[q].collapsed;
                    if (a == b && !o->periodic) {
                        j->shared = 0;
                        snprintf(j->reason, sizeof j->reason, "a periodic seam: left open "
                                 "(--no-periodic)");
                    } else if (a == b && pole) {
                        /* Seen on fuse.brep's F9 (a sphere cap): with both the
                           solver stagnates at 1e-2..1e-6; open, it converges. */
                        j->shared = 0;
                        snprintf(j->reason, sizeof j->reason,
                                 "a periodic seam on a face with a collapsed side: left open "
                                 "(the solver does not converge with both)");
                    } else if (a != b && o->joins == CAD_JOINS_NONE) {
                        j->shared = 0;
                        snprintf(j->reason, sizeof j->reason, "--joins none");
                    } else if (a != b && (o->joins == CAD_JOINS_INTERSECT ||
                                          (A->kind == 2 && B->kind == 2))) {
                        /* a seam needs a parameter line on one side: without
                           one (or asked to), a crease is the intersection */
                        if (j->floating) {
                            j->shared = 0;
                            snprintf(j->reason, sizeof j->reason,
                                     "a tangent seam between two surfaces (kink %.3g deg) %s",
                                     j->kink, o->joins == CAD_JOINS_INTERSECT
                                                  ? "cannot be an intersection (--joins lines "
                                                    "shares it as a seam)"
                                                  : "with curve sides on both: a seam needs a "
                                                    "parameter line on one side");
                        } else {
                            A->intersect = F[b].patch;
                            B->intersect = F[a].patch;
                            j->as_intersect = 1;
                        }
                    }
                }
            }
        }
    }
    /* Node counts per class of connected sides: class 2p (along i: jmin/jmax
       sides) and 2p+1 (along j: imin/imax). */
    for (int k = 0; k < 2 * ngrid; k++)
        par[k] = k;
#define DIRCLASS(fi, s) (2 * F[fi].patch + (F[fi].side[s].slot <= S_IMAX ? 1 : 0))
    for (size_t q = 0; q < nj; q++)
        if (J[q].shared) {
            int x = find(par, DIRCLASS(J[q].fa, J[q].sa)), y = find(par, DIRCLASS(J[q].fb, J[q].sb));
            if (x != y)
                par[x] = y;
        }
    double total = 0;
    int nsides = 0;
    for (size_t k = 0; k < nsel; k++)
        for (int s = 0; F[k].ok && s < 4; s++) {
            int c = find(par, DIRCLASS(k, s));
            clen[c] = fmax(clen[c], F[k].side[s].len);
            total += F[k].side[s].len;
            nsides++;
        }
    double h = o->spacing > 0 ? o->spacing : total / nsides / 20.0;
    for (size_t k = 0; k < nsel; k++) {
        if (!F[k].ok)
            continue;
        for (int d = 0; d < 2; d++) {
            int c = find(par, 2 * F[k].patch + d);
            if (o->dims[0] > 0) {
                if (!ccount[c])
                    ccount[c] = o->dims[d];
            } else if (!ccount[c]) {
                double n = ceil(clen[c] / h - 1e-9) + 1;
                ccount[c] = n < 3 ? 3 : n > 4096 ? 4096 : (int)n;
            }
            F[k].dims[d] = ccount[c];
        }
    }
    /* The case. */
    cs = cJSON_CreateObject();
    char name[64];
    if (o->name)
        snprintf(name, sizeof name, "%s", o->name);
    else {
        const char *p = strrchr(occt_model_path(m), '/');
        p = p ? p + 1 : occt_model_path(m);
        size_t n = 0;
        for (; p[n] && p[n] != '.' && n < 40; n++)
            name[n] = (char)((p[n] >= 'A' && p[n] <= 'Z') || (p[n] >= 'a' && p[n] <= 'z') ||
                                     (p[n] >= '0' && p[n] <= '9') || p[n] == '_' || p[n] == '-'
                                 ? p[n]
                                 : '_');
        snprintf(name + n, sizeof name - n, "%s", n ? "" : "cad");
    }
    cJSON_AddStringToObject(cs, "name", name);
    cJSON *surfs = cJSON_AddArrayToObject(cs, "surfaces");
    cJSON *patches = cJSON_AddArrayToObject(cs, "patches");
    cJSON *shared = cJSON_AddArrayToObject(cs, "shared_edges");
    cJSON *curves = cJSON_CreateArray();
    char fname[16];
    for (size_t k = 0; k < nsel; k++) {
        if (!F[k].ok)
            continue;
        snprintf(fname, sizeof fname, "F%d", F[k].face);
        cJSON *s = cJSON_CreateObject();
        cJSON_AddStringToObject(s, "name", fname);
        cJSON_AddStringToObject(s, "kind", "remote");
        double sdom[4];
        cad_served_domain(&F[k].info, sdom);
        cJSON_AddItemToObject(s, "domain", esg_json_array(sdom, 4));
        cJSON_AddItemToArray(surfs, s);
        cJSON *p = cJSON_CreateObject();
        cJSON_AddStringToObject(p, "name", fname);
        cJSON_AddStringToObject(p, "surface", fname);
        cJSON *dims = cJSON_AddArrayToObject(p, "dims");
        cJSON_AddItemToArray(dims, cJSON_CreateNumber(F[k].dims[0]));
        cJSON_AddItemToArray(dims, cJSON_CreateNumber(F[k].dims[1]));
        cJSON *edges = cJSON_AddObjectToObject(p, "edges");
        int any_intersect = 0;
        for (int sl = 0; sl < 4; sl++) {
            const side_t *sd = &F[k].side[F[k].by_slot[sl]];
            cJSON *e = cJSON_CreateObject();
            if (sd->intersect >= 0) {
                char other[16];
                for (size_t q = 0; q < nsel; q++)
                    if (F[q].patch == sd->intersect)
                        snprintf(other, sizeof other, "F%d", F[q].face);
                cJSON_AddStringToObject(e, "intersect", other);
                any_intersect = 1;
            } else if (sd->kind == 2) {
                if (add_curve_side(m, &F[k], sd, curves, e, err))
                    goto done;
            } else {
                cJSON_AddItemToObject(e, sd->kind ? "v" : "u", esg_json_number(sd->value));
                if (sd->collapsed)
                    cJSON_AddBoolToObject(e, "collapsed", 1);
            }
            cJSON_AddItemToObject(edges, slot_name[sl], e);
        }
        if (o->control_auto) {
            cJSON *c = cJSON_AddObjectToObject(p, "control");
            cJSON_AddObjectToObject(c, "auto");
        }
        if (any_intersect) {
            /* The exact corners as guesses for the corner solves. */
            static const char *const cn[4] = {"imin_jmin", "imax_jmin", "imin_jmax", "imax_jmax"};
            static const int cs_slots[4][2] = {{S_IMIN, S_JMIN}, {S_IMAX, S_JMIN}, {S_IMIN, S_JMAX},
                                               {S_IMAX, S_JMAX}};
            cJSON *co = cJSON_AddObjectToObject(p, "corners");
            for (int c = 0; c < 4; c++)
                if (F[k].side[F[k].by_slot[cs_slots[c][0]]].intersect >= 0 ||
                    F[k].side[F[k].by_slot[cs_slots[c][1]]].intersect >= 0)
                    cJSON_AddItemToObject(co, cn[c], esg_json_array(F[k].uv[c], 2));
        }
        cJSON_AddItemToArray(patches, p);
    }
    for (size_t q = 0; q < nj; q++) {
        if (!J[q].shared)
            continue;
        cJSON *e = cJSON_CreateObject(), *a = cJSON_CreateObject(), *b = cJSON_CreateObject();
        snprintf(fname, sizeof fname, "F%d", F[J[q].fa].face);
        cJSON_AddStringToObject(a, "patch", fname);
        cJSON_AddStringToObject(a, "edge", slot_name[F[J[q].fa].side[J[q].sa].slot]);
        snprintf(fname, sizeof fname, "F%d", F[J[q].fb].face);
        cJSON_AddStringToObject(b, "patch", fname);
        cJSON_AddStringToObject(b, "edge", slot_name[F[J[q].fb].side[J[q].sb].slot]);
        cJSON_AddItemToObject(e, "a", a);
        cJSON_AddItemToObject(e, "b", b);
        cJSON_AddBoolToObject(e, "reversed", J[q].reversed);
        cJSON_AddStringToObject(e, "kind", J[q].floating ? "floating" : "fixed");
        cJSON_AddItemToArray(shared, e);
    }
    if (cJSON_GetArraySize(curves) > 0)
        cJSON_AddItemToObject(cs, "curves", curves);
    else
        cJSON_Delete(curves);
    curves = NULL;
    cJSON_AddObjectToObject(cs, "solver");

    /* The map. */
    map = cJSON_CreateObject();
    cJSON_AddStringToObject(map, "model", occt_model_path(m));
    cJSON_AddStringToObject(map, "format", occt_model_format(m));
    occt_sew_info_t sw;
    occt_model_sew_info(m, &sw);
    cJSON *sj = cJSON_AddObjectToObject(map, "sewing");
    cJSON_AddBoolToObject(sj, "sewn", sw.sewn);
    esg_json_add_number(sj, "tolerance", sw.tolerance);
    cJSON_AddNumberToObject(sj, "free_edges_before", sw.free_before);
    cJSON_AddNumberToObject(sj, "free_edges_after", sw.free_after);
    cJSON_AddNumberToObject(sj, "shared_edges", sw.shared_after);
    cJSON_AddNumberToObject(map, "faces_total", nf);
    cJSON_AddNumberToObject(map, "faces_selected", (double)nsel);
    cJSON_AddNumberToObject(map, "faces_gridded", ngrid);
    esg_json_add_number(map, "spacing", o->dims[0] > 0 ? 0 : h);
    cJSON *fa = cJSON_AddArrayToObject(map, "gridded");
    cJSON *sk = cJSON_AddArrayToObject(map, "skipped");
    for (size_t k = 0; k < nsel; k++) {
        cJSON *x = cJSON_CreateObject();
        snprintf(fname, sizeof fname, "F%d", F[k].face);
        cJSON_AddStringToObject(x, "face", fname);
        cJSON_AddStringToObject(x, "type", F[k].info.type);
        if (!F[k].ok) {
            cJSON_AddStringToObject(x, "reason", F[k].reason);
            cJSON_AddItemToArray(sk, x);
            continue;
        }
        cJSON_AddStringToObject(x, "patch", fname);
        cJSON_AddBoolToObject(x, "reversed", F[k].info.reversed);
        cJSON *dims = cJSON_AddArrayToObject(x, "dims");
        cJSON_AddItemToArray(dims, cJSON_CreateNumber(F[k].dims[0]));
        cJSON_AddItemToArray(dims, cJSON_CreateNumber(F[k].dims[1]));
        cJSON *sides = cJSON_AddObjectToObject(x, "sides");
        for (int sl = 0; sl < 4; sl++) {
            const side_t *sd = &F[k].side[F[k].by_slot[sl]];
            cJSON *so = cJSON_CreateObject(), *el = cJSON_AddArrayToObject(so, "edges");
            for (int q = 0; q < sd->count; q++) {
                char en[16];
                snprintf(en, sizeof en, "E%d", F[k].w[(size_t)(sd->first + q) % F[k].nw].edge);
                cJSON_AddItemToArray(el, cJSON_CreateString(en));
            }
            cJSON_AddStringToObject(so, "line", sd->kind == 2 ? "curve" : sd->kind ? "v" : "u");
            if (sd->kind != 2)
                esg_json_add_number(so, "value", sd->value);
            esg_json_add_number(so, "length", sd->len);
            if (sd->collapsed)
                cJSON_AddBoolToObject(so, "collapsed", 1);
            cJSON_AddItemToObject(sides, slot_name[sl], so);
        }
        cJSON_AddItemToArray(fa, x);
    }
    cJSON *jo = cJSON_AddArrayToObject(map, "joins");
    for (size_t q = 0; q < nj; q++) {
        cJSON *x = cJSON_CreateObject();
        const side_t *A = &F[J[q].fa].side[J[q].sa], *B = &F[J[q].fb].side[J[q].sb];
        char en[200], side[40];
        side_edges(&F[J[q].fa], A, en, sizeof en);
        cJSON_AddStringToObject(x, "edges", en);
        snprintf(side, sizeof side, "F%d.%s", F[J[q].fa].face, slot_name[A->slot]);
        cJSON_AddStringToObject(x, "a", side);
        snprintf(side, sizeof side, "F%d.%s", F[J[q].fb].face, slot_name[B->slot]);
        cJSON_AddStringToObject(x, "b", side);
        cJSON_AddStringToObject(x, "class", J[q].fa == J[q].fb ? "periodic"
                                             : J[q].floating   ? "tangent"
                                                               : "crease");
        esg_json_add_number(x, "kink", J[q].kink);
        cJSON_AddBoolToObject(x, "shared", J[q].shared);
        if (J[q].shared)
            cJSON_AddStringToObject(x, "as", J[q].as_intersect ? "intersect"
                                             : J[q].fa == J[q].fb ? "periodic"
                                                                  : "seam");
        else
            cJSON_AddStringToObject(x, "reason", J[q].reason);
        cJSON_AddItemToArray(jo, x);
    }
    *case_out = cs;
    *map_out = map;
    cs = map = NULL;
    rc = 0;
done:
    cJSON_Delete(cs);
    cJSON_Delete(map);
    free(F);
    free(J);
    free(par);
    free(clen);
    free(ccount);
    return rc;
}
