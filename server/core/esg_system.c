/* esg_system.c: the global grid system: unknown layout over every patch,
   the residuals of METHOD §3 (interior Thomas-Middlecoff stencils projected
   on the tangent plane, sliding edge nodes with their spacing equation,
   fixed corners) and their analytic Jacobian (METHOD §5). */
#include "esg_system_impl.h"
#include "esg_seam.h"
#include "esg_vec3.h"
#include "esg_mem.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---- 3-vectors ------------------------------------------------------- */

/* ---- layout ---------------------------------------------------------- */

void esg_solve_opts_default(esg_solve_opts_t *opt)
{
    opt->space = ESG_SPACE_PHYSICAL;
    opt->tol = 1e-10;
    opt->max_iter = 50;
    opt->max_backtrack = 20;
    opt->control_coupled = 1;
    opt->freeze_tol = 1e-8;
    opt->chord = 1;
    opt->chord_tol = 1e-4;
    opt->sequencing = -1;
    opt->seq_min_nodes = 4096;
    opt->seq_level = 0;
    opt->linear = ESG_LINEAR_AUTO;
    opt->krylov_min_unknowns = 200000;
    opt->krylov_max_iter = 400;
    opt->untangle = 1;
    opt->untangle_size = 1;
    opt->edges_only = 0;
}

/* Fill the stencil data of patch q: the surface's derivatives (physical
   space), or the plane (u, v, 0) itself (the parametric baseline, METHOD §6),
   so that one kernel serves both methods. */
static void fill_stencil_data(esg_system_t *S, size_t q)
{
    const esg_patch_t *p = S->patch[q];
    size_t n = (size_t)p->I * (size_t)p->J;
    if (S->opt.space == ESG_SPACE_PHYSICAL) {
        S->dat[q] = p->d18;
        return;
    }
    double *d = S->own_dat[q];
    for (size_t k = 0; k < n; k++) {
        double *e = d + 18 * k;
        memset(e, 0, 18 * sizeof *e);
        e[ESG_R + 0] = p->uv[2 * k];
        e[ESG_R + 1] = p->uv[2 * k + 1];
        e[ESG_RU + 0] = 1.0;
        e[ESG_RV + 1] = 1.0;
    }
    S->dat[q] = d;
}

/* Mean length of the grid lines' segments, in the space being solved. */
static double mean_cell_size(const esg_system_t *S)
{
    double sum = 0;
    size_t cnt = 0;
    for (size_t q = 0; q < S->np; q++) {
        const esg_patch_t *p = S->patch[q];
        const double *d = S->dat[q];
        for (int j = 0; j < p->J; j++)
            for (int i = 0; i < p->I; i++) {
                size_t k = (size_t)i + (size_t)p->I * j;
                const double *r = d + 18 * k;
                if (i + 1 < p->I) {
                    const double *s = d + 18 * (k + 1);
                    double e[3] = {s[0] - r[0], s[1] - r[1], s[2] - r[2]};
                    sum += sqrt(dot3(e, e));
                    cnt++;
                }
                if (j + 1 < p->J) {
                    const double *s = d + 18 * (k + (size_t)p->I);
                    double e[3] = {s[0] - r[0], s[1] - r[1], s[2] - r[2]};
                    sum += sqrt(dot3(e, e));
                    cnt++;
                }
            }
    }
    return cnt ? sum / (double)cnt : 1.0;
}

static int is_iside(int s) { return s == ESG_IMIN || s == ESG_IMAX; }

/* Patch of node id. */
static size_t patch_of(const esg_system_t *S, size_t id)
{
    size_t lo = 0, hi = S->np;
    while (hi - lo > 1) {
        size_t mid = (lo + hi) / 2;
        if (S->nbase[mid] <= id)
            lo = mid;
        else
            hi = mid;
    }
    return lo;
}

/* Does node id carry the rows of a sliding node on an intersection side
   (four unknowns: its own u, v and the other surface's)? */
static int on_intersection(const esg_system_t *S, size_t id)
{
    unsigned c = S->cls[id];
    return c >= NODE_EDGE &&
           S->patch[patch_of(S, id)]->edge[c - NODE_EDGE].kind == ESG_EDGE_INTERSECT;
}

/* Does node id carry the rows of a sliding node on a curve side (three
   unknowns: u, v and the curve parameter t)? */
static int on_curve(const esg_system_t *S, size_t id)
{
    unsigned c = S->cls[id];
    return c >= NODE_EDGE &&
           S->patch[patch_of(S, id)]->edge[c - NODE_EDGE].kind == ESG_EDGE_CURVE;
}

/* Curve sides (METHOD §9): a chain's joints are held where they were
   placed (NODE_FROZEN at their initial (u, v)); every other sliding node
   gets a column for its curve parameter, which a node of one surface that
   another copy owns takes from its owner. */
static void curve_layout(esg_system_t *S, size_t *ncol)
{
    for (size_t id = 0; id < S->nnode; id++)
        S->scol[id] = SIZE_MAX;
    for (size_t q = 0; q < S->np; q++) {
        const esg_patch_t *p = S->patch[q];
        for (int s = 0; s < 4; s++) {
            if (p->edge[s].kind != ESG_EDGE_CURVE)
                continue;
            const int n = esg_patch_side_nodes(p, s);
            for (int t = 0; t < n; t++) {
                size_t id = S->nbase[q] + esg_patch_side_node(p, s, t, 0);
                if (S->cls[id] != NODE_EDGE + s)
                    continue;
                if (p->cpiece[s][t] < 0)
                    S->cls[id] = NODE_FROZEN;
                else
                    S->scol[id] = (*ncol)++;
            }
        }
    }
    for (size_t id = 0; id < S->nnode; id++)
        if (S->owner[id] != id && S->scol[S->owner[id]] != SIZE_MAX)
            S->scol[id] = S->scol[S->owner[id]];
}

/* Does node id carry the rows of a seam node between two surfaces (its own
   u, v and the partner's, METHOD §9)? */
static int on_seam(const esg_system_t *S, size_t id)
{
    unsigned c = S->cls[id];
    if (c < NODE_EDGE)
        return 0;
    const esg_link_t *L = &S->link[patch_of(S, id)][c - NODE_EDGE];
    return L->kind >= 0 && L->seam && L->owner;
}

/* The node at index (i,j) of patch q, where i may be -1 or I and j -1 or J:
   beyond a floating side, the partner's node one row in. Returns the id, or
   -1 when there is none; *swap says whether the partner's xi and eta are
   exchanged relative to patch q (its f and g trade places). */
static long nbr(const esg_system_t *S, size_t q, int i, int j, int *swap, int depth)
{
    const esg_patch_t *p = S->patch[q];
    const int I = p->I, J = p->J;
    const int iout = i < 0 || i >= I, jout = j < 0 || j >= J;
    *swap = 0;
    if (!iout && !jout)
        return (long)(S->nbase[q] + (size_t)i + (size_t)I * (size_t)j);
    if (depth > 2)
        return -1;
    for (int pass = 0; pass < 2; pass++) {
        /* cross the i-side (pass 0) or the j-side (pass 1) */
        const int cross_i = pass == 0;
        if (cross_i ? !iout : !jout)
            continue;
        int side, t, dstep;
        if (cross_i) {
            side = i < 0 ? ESG_IMIN : ESG_IMAX;
            int jj = j < 0 ? 0 : j >= J ? J - 1 : j;
            t = jj;
            dstep = j - jj;
        } else {
            side = j < 0 ? ESG_JMIN : ESG_JMAX;
            int ii = i < 0 ? 0 : i >= I ? I - 1 : i;
            t = ii;
            dstep = i - ii;
        }
        const esg_link_t *L = &S->link[q][side];
        if (L->kind != ESG_SHARE_FLOATING)
            continue;
        const esg_patch_t *b = S->patch[L->q];
        const int nb = esg_patch_side_nodes(b, L->s);
        int tb = L->rev ? nb - 1 - t : t;
        tb += L->rev ? -dstep : dstep;
        int ib, jb;
        if (is_iside(L->s)) {
            ib = L->s == ESG_IMIN ? 1 : b->I - 2;
            jb = tb;
        } else {
            ib = tb;
            jb = L->s == ESG_JMIN ? 1 : b->J - 2;
        }
        int sw2 = 0;
        long id = nbr(S, (size_t)L->q, ib, jb, &sw2, depth + 1);
        if (id < 0)
            continue;
        *swap = (is_iside(side) != is_iside(L->s)) ^ sw2;
        return id;
    }
    return -1;
}

/* The 3x3 stencil of node (i,j) of patch q, in q's index frame: c, e, w,
   n, s, ne, nw, se, sw. Beyond a floating side the partner's nodes stand
   in, with their f and g exchanged when their xi and eta are. Positions
   with no node get D = NULL. */
struct stencil {
    const double *D[9];  /* 18-double stencil data                          */
    size_t col[9];       /* first (u,v) column                               */
    double f[9], g[9];   /* control in q's frame                             */
    size_t id[9];        /* node ids                                         */
};
typedef struct stencil stencil_t;
static void gather(const esg_system_t *S, size_t q, int i, int j, stencil_t *st);

static size_t uf_find(size_t *uf, size_t x)
{
    while (uf[x] != x)
        x = uf[x] = uf[uf[x]];
    return x;
}

/* Build the node layout: aliases across shared edges of one surface,
   owners, classes, columns, extra columns of intersection edges. */
static esg_status build_layout(esg_system_t *S, const esg_shared_t *sh, size_t nsh,
                               esg_error_t *err)
{
    const size_t nn = S->nnode;
    size_t *uf = malloc(nn * sizeof *uf);
    if (!uf)
        return esg_error_set(err, ESG_ENOMEM, "solve: out of memory");
    for (size_t id = 0; id < nn; id++)
        uf[id] = id;
    for (size_t e = 0; e < nsh; e++) {
        const esg_shared_t *E = &sh[e];
        const esg_link_t *L = &S->link[E->pa][E->sa];
        if (L->cross)
            continue;
        const esg_patch_t *a = S->patch[E->pa], *b = S->patch[E->pb];
        const int n = esg_patch_side_nodes(a, E->sa);
        for (int t = 0; t < n; t++) {
            size_t ka = esg_patch_side_node(a, E->sa, t, 0);
            size_t kb = esg_patch_side_node(b, E->sb, E->reversed ? n - 1 - t : t, 0);
            size_t ra = uf_find(uf, S->nbase[E->pa] + ka), rb = uf_find(uf, S->nbase[E->pb] + kb);
            if (ra != rb)
                uf[ra > rb ? ra : rb] = ra < rb ? ra : rb;   /* root = smallest id */
        }
    }
    /* owners and columns */
    size_t ncol = 0;
    for (size_t id = 0; id < nn; id++) {
        size_t r = uf_find(uf, id);
        S->owner[id] = r;
        if (r == id) {
            S->col[id] = ncol;
            ncol += 2;
        } else {
            S->col[id] = S->col[r];
        }
    }
    free(uf);
    /* classes */
    for (size_t q = 0; q < S->np; q++) {
        const esg_patch_t *p = S->patch[q];
        for (int j = 0; j < p->J; j++)
            for (int i = 0; i < p->I; i++) {
                size_t id = S->nbase[q] + (size_t)i + (size_t)p->I * (size_t)j;
                S->x2col[id] = SIZE_MAX;
                if (S->owner[id] != id) {
                    S->cls[id] = NODE_SLAVE;
                    continue;
                }
                int si = i == 0 ? ESG_IMIN : i == p->I - 1 ? ESG_IMAX : -1;
                int sj = j == 0 ? ESG_JMIN : j == p->J - 1 ? ESG_JMAX : -1;
                /* a side floating across surfaces stays a side: its nodes
                   keep to the curve (METHOD §9) */
                int oi = si >= 0 && (S->link[q][si].kind != ESG_SHARE_FLOATING ||
                                     S->link[q][si].cross);
                int oj = sj >= 0 && (S->link[q][sj].kind != ESG_SHARE_FLOATING ||
                                     S->link[q][sj].cross);
                /* where a floating periodic side ends on another side the
                   node is held (else the whole ring could turn: METHOD §9);
                   on a patch periodic both ways, its first node */
                const int pi_ = si >= 0 && !oi && S->link[q][si].periodic;
                const int pj_ = sj >= 0 && !oj && S->link[q][sj].periodic;
                if (esg_patch_node_collapsed(p, (size_t)i + (size_t)p->I * (size_t)j))
                    S->cls[id] = NODE_FROZEN;   /* a collapsed side is held (METHOD §9) */
                else if ((pi_ && oj) || (pj_ && oi) || (pi_ && pj_))
                    S->cls[id] = NODE_CORNER;
                else if (oi && oj)
                    S->cls[id] = NODE_CORNER;
                else if (oi || oj) {
                    int s = oi ? si : sj;
                    const esg_link_t *L = &S->link[q][s];
                    int t = is_iside(s) ? j : i;
                    int n = esg_patch_side_nodes(p, s);
                    /* the non-owner side of a shared curve on another surface */
                    S->cls[id] = (L->kind >= 0 && L->cross && !L->owner && t > 0 && t < n - 1)
                                     ? NODE_SLAVE
                                     : (unsigned char)(NODE_EDGE + s);
                } else
                    S->cls[id] = S->opt.edges_only ? NODE_FROZEN : NODE_INTERIOR;
            }
    }
    /* the other surface's parameters on intersection edges */
    for (size_t q = 0; q < S->np; q++) {
        const esg_patch_t *p = S->patch[q];
        for (int s = 0; s < 4; s++) {
            if (p->edge[s].kind != ESG_EDGE_INTERSECT)
                continue;
            const esg_link_t *L = &S->link[q][s];
            const int n = esg_patch_side_nodes(p, s);
            for (int t = 0; t < n; t++) {
                size_t id = S->nbase[q] + esg_patch_side_node(p, s, t, 0);
                if (L->kind >= 0 && L->seam)
                    continue;   /* the partner's side is the curve */
                if (L->kind >= 0 && L->cross) {
                    const esg_patch_t *b = S->patch[L->q];
                    size_t kb = esg_patch_side_node(b, L->s, L->rev ? n - 1 - t : t, 0);
                    S->x2col[id] = S->col[S->nbase[L->q] + kb];
                } else if (S->cls[id] == NODE_EDGE + s) {
                    S->x2col[id] = ncol;
                    ncol += 2;
                }
            }
        }
    }
    /* seam nodes: the partner's (u, v) are their other two unknowns */
    for (size_t q = 0; q < S->np; q++) {
        const esg_patch_t *p = S->patch[q];
        for (int s = 0; s < 4; s++) {
            const esg_link_t *L = &S->link[q][s];
            if (L->kind < 0 || !L->seam || !L->owner)
                continue;
            const esg_patch_t *b = S->patch[L->q];
            const int n = esg_patch_side_nodes(p, s);
            for (int t = 0; t < n; t++) {
                size_t id = S->nbase[q] + esg_patch_side_node(p, s, t, 0);
                size_t kb = esg_patch_side_node(b, L->s, L->rev ? n - 1 - t : t, 0);
                S->x2col[id] = S->col[S->nbase[L->q] + kb];
            }
        }
    }
    /* slaves of one surface take their owner's extra columns */
    for (size_t q = 0; q < S->np; q++) {
        const esg_patch_t *p = S->patch[q];
        for (int s = 0; s < 4; s++) {
            if (p->edge[s].kind != ESG_EDGE_INTERSECT)
                continue;
            const int n = esg_patch_side_nodes(p, s);
            for (int t = 0; t < n; t++) {
                size_t id = S->nbase[q] + esg_patch_side_node(p, s, t, 0);
                if (S->x2col[id] == SIZE_MAX && S->owner[id] != id)
                    S->x2col[id] = S->x2col[S->owner[id]];
            }
        }
    }
    curve_layout(S, &ncol);
    S->n = ncol;
    /* rows must match columns one to one */
    size_t rows = 0;
    for (size_t id = 0; id < nn; id++) {
        unsigned c = S->cls[id];
        if (c == NODE_SLAVE)
            continue;
        rows += 2;
        if (on_intersection(S, id)) {
            if (S->x2col[id] == SIZE_MAX)
                return esg_error_set(err, ESG_EINVAL,
                                     "solve: patch '%s' edge %s: an intersection node "
                                     "without the other surface's parameters",
                                     S->patch[patch_of(S, id)]->name,
                                     esg_edge_side_name((int)(c - NODE_EDGE)));
            rows += 2;
        } else if (on_seam(S, id)) {
            rows += 2;
        }
        if (on_curve(S, id))
            rows += 1;
    }
    if (rows != S->n)
        return esg_error_set(err, ESG_EINVAL,
                             "solve: the edge and shared-edge definitions do not give one "
                             "equation per unknown (%zu equations, %zu unknowns)",
                             rows, S->n);
    /* every interior node must find all its neighbours */
    for (size_t q = 0; q < S->np; q++) {
        const esg_patch_t *p = S->patch[q];
        for (int j = 0; j < p->J; j++)
            for (int i = 0; i < p->I; i++) {
                size_t id = S->nbase[q] + (size_t)i + (size_t)p->I * (size_t)j;
                int sw;
                if (S->cls[id] == NODE_INTERIOR && (i == 0 || j == 0 || i == p->I - 1 ||
                                                    j == p->J - 1))
                    for (int dj = -1; dj <= 1; dj++)
                        for (int di = -1; di <= 1; di++)
                            if (nbr(S, q, i + di, j + dj, &sw, 0) < 0)
                                return esg_error_set(
                                    err, ESG_EINVAL,
                                    "solve: patch '%s' node (i=%d, j=%d) lies on floating "
                                    "interfaces but has no neighbour at (i=%d, j=%d)",
                                    p->name, i + 1, j + 1, i + di + 1, j + dj + 1);
            }
    }
    return ESG_OK;
}

/* Number the unknowns node by node (for a distributed solve only: the
   single-process Krylov path is tuned on the layout's own numbering, and
   T4 stagnated with this one): the rows each node's residual writes (its
   (u, v), an intersection's (u2, v2), a curve parameter, a seam's rows),
   found by one evaluation of the Jacobian, in their order, node after
   node, so that a contiguous range of nodes owns a contiguous range of
   rows (esg_system_partition) and a point block's four rows are
   consecutive. Rows and columns are renumbered alike; each (u, v) pair
   must stay adjacent: when it does not (S->by_node 0) the numbering is
   left as it was. */
static esg_status find_blocks(esg_system_t *S);

static esg_status order_by_node(esg_system_t *S, esg_error_t *err)
{
    const size_t n = S->n, nn = S->nnode;
    size_t *nw = malloc((n + 1) * sizeof *nw), *cnt = calloc(nn + 2, sizeof *cnt);
    double *tmp = malloc((n + 1) * sizeof *tmp);
    S->row_node = malloc((n + 1) * sizeof *S->row_node);
    S->nrow = calloc(nn + 1, 1);
    esg_status st = ESG_ENOMEM;
    if (!nw || !cnt || !tmp || !S->row_node || !S->nrow)
        goto done;
    for (size_t r = 0; r < n; r++)
        S->row_node[r] = SIZE_MAX;
    esg_triplets_t T;
    if ((st = esg_system_eval(S, tmp, &T, err)) != ESG_OK)
        goto done;
    int ok = 1;
    for (size_t r = 0; r < n && ok; r++) {
        ok = S->row_node[r] < nn;
        if (ok)
            cnt[S->row_node[r] + 2]++;
    }
    for (size_t id = 0; ok && id < nn; id++)
        ok = cnt[id + 2] < 256;
    if (ok) {
        for (size_t id = 0; id < nn; id++)
            S->nrow[id] = (unsigned char)cnt[id + 2];
        for (size_t id = 2; id < nn + 2; id++)
            cnt[id] += cnt[id - 1];
        for (size_t r = 0; r < n; r++)   /* rows in order within a node */
            nw[r] = cnt[S->row_node[r] + 1]++;
        for (size_t id = 0; id < nn && ok; id++) {
            ok = nw[S->col[id] + 1] == nw[S->col[id]] + 1;
            if (ok && S->x2col[id] != SIZE_MAX)
                ok = nw[S->x2col[id] + 1] == nw[S->x2col[id]] + 1;
        }
    }
    st = ESG_OK;
    if (ok) {
        for (size_t id = 0; id < nn; id++) {
            S->col[id] = nw[S->col[id]];
            if (S->x2col[id] != SIZE_MAX)
                S->x2col[id] = nw[S->x2col[id]];
            if (S->scol[id] != SIZE_MAX)
                S->scol[id] = nw[S->scol[id]];
        }
        double *arr[3] = {S->lo, S->hi, S->x0};   /* the arrays indexed by unknown */
        for (int a = 0; a < 3; a++) {
            for (size_t c = 0; c < n; c++)
                tmp[nw[c]] = arr[a][c];
            memcpy(arr[a], tmp, n * sizeof *tmp);
        }
        free(S->blk);
        S->blk = NULL;
        st = find_blocks(S);
    }
    S->by_node = ok && st == ESG_OK;
done:
    free(nw);
    free(cnt);
    free(tmp);
    free(S->row_node);
    S->row_node = NULL;
    if (st == ESG_ENOMEM)
        esg_error_set(err, ESG_ENOMEM, "solve: out of memory");
    return st;
}

static void need_mark(esg_system_t *S, size_t id)
{
    S->nneed += !S->need[id];
    S->need[id] = 1;
}

esg_status esg_system_partition(esg_system_t *S, int rank, int size, size_t *rlo, size_t *rhi,
                                esg_error_t *err)
{
    free(S->need);
    S->need = NULL;
    S->nneed = 0;
    S->part = 0;
    S->id_lo = 0;
    S->id_hi = S->nnode;
    S->rlo = 0;
    S->rhi = S->n;
    esg_status st;
    if (size > 1 && !S->by_node && (st = order_by_node(S, err)) != ESG_OK)
        return st;
    if (size > 1 && !S->by_node)
        return esg_error_set(err, ESG_EINVAL,
                             "solve: these edges and shared edges give unknowns that cannot "
                             "be split over processes node by node");
    if (size > 1 && rank >= 0 && rank < size) {
        /* the row-carrying nodes split evenly: part r gets those numbered
           [N r / size, N (r+1) / size) */
        size_t nrow = 0, seen = 0, rows = 0;
        for (size_t id = 0; id < S->nnode; id++)
            nrow += S->nrow[id] > 0;
        const size_t a = nrow * (size_t)rank / (size_t)size,
                     b = nrow * (size_t)(rank + 1) / (size_t)size;
        int in = 0;
        for (size_t id = 0; id < S->nnode; id++) {
            if (!S->nrow[id])
                continue;
            if (seen == a && !in) {
                S->id_lo = id;
                S->rlo = rows;
                in = 1;
            }
            if (seen == b) {
                S->id_hi = id;
                S->rhi = rows;
                break;
            }
            seen++;
            rows += S->nrow[id];
        }
        if (!in) {   /* an empty part at the end */
            S->id_lo = S->id_hi = S->nnode;
            S->rlo = S->rhi = S->n;
        } else if (b == nrow) {
            S->rhi = S->n;
            S->id_hi = S->nnode;
        }
        /* the nodes this part's rows read: every node whose (u, v) is a
           column of those rows (its geometry enters them), and its own */
        unsigned char *cm = calloc(S->n + 1, 1);
        double *R = malloc((S->n + 1) * sizeof *R);
        S->need = calloc(S->nnode + 1, 1);
        if (!cm || !R || !S->need) {
            free(cm);
            free(R);
            return esg_error_set(err, ESG_ENOMEM, "solve: out of memory");
        }
        esg_triplets_t T;
        st = esg_system_eval(S, R, &T, err);
        free(R);
        if (st != ESG_OK) {
            free(cm);
            return st;
        }
        for (size_t k = 0; k < T.nz; k++)
            cm[T.col[k]] = 1;
        for (size_t id = 0; id < S->nnode; id++)
            if (cm[S->col[id]] || cm[S->col[id] + 1] || (id >= S->id_lo && id < S->id_hi))
                need_mark(S, id);
        free(cm);
        S->part = 1;
    }
    *rlo = S->rlo;
    *rhi = S->rhi;
    return ESG_OK;
}

void esg_system_part_counts(const esg_system_t *S, size_t *owned, size_t *needed)
{
    size_t o = 0;
    for (size_t id = S->id_lo; id < S->id_hi; id++)
        o += S->nrow ? S->nrow[id] > 0 : S->cls[id] != NODE_SLAVE;
    *owned = o;
    *needed = S->need ? S->nneed : S->nnode;
}

int esg_system_pairs(const esg_system_t *S)
{
    for (size_t id = 0; id < S->nnode; id++)
        if (S->scol[id] != SIZE_MAX)
            return 0;
    return S->n % 2 == 0;
}

void esg_system_eval_all(esg_system_t *S, int all) { S->part = !all && S->need; }


/* Check the shared edges and fill the side links. */
static esg_status check_shared(esg_system_t *S, const esg_shared_t *sh, size_t nsh,
                               esg_error_t *err)
{
    for (size_t q = 0; q < S->np; q++)
        for (int s = 0; s < 4; s++)
            S->link[q][s].kind = -1;
    for (size_t e = 0; e < nsh; e++) {
        const esg_shared_t *E = &sh[e];
        if (E->pa < 0 || (size_t)E->pa >= S->np || E->pb < 0 || (size_t)E->pb >= S->np)
            return esg_error_set(err, ESG_EINVAL,
                                 "solve: shared edge %zu refers to a missing patch", e);
        if (E->sa < 0 || E->sa > 3 || E->sb < 0 || E->sb > 3)
            return esg_error_set(err, ESG_EINVAL, "solve: shared edge %zu: bad side", e);
        const esg_patch_t *a = S->patch[E->pa], *b = S->patch[E->pb];
        char tag[200];
        snprintf(tag, sizeof tag, "shared edge %zu (%s.%s - %s.%s)", e, a->name,
                 esg_edge_side_name(E->sa), b->name, esg_edge_side_name(E->sb));
        if (E->pa == E->pb && E->sa == E->sb)
            return esg_error_set(err, ESG_EINVAL, "solve: %s: an edge shared with itself", tag);
        const int periodic = E->pa == E->pb;
        if (periodic && (E->sa ^ 1) != E->sb)
            return esg_error_set(err, ESG_EINVAL,
                                 "solve: %s: a patch can share an edge with itself only "
                                 "between opposite sides (imin with imax, jmin with jmax): a "
                                 "periodic side",
                                 tag);
        const int na = esg_patch_side_nodes(a, E->sa), nb = esg_patch_side_nodes(b, E->sb);
        if (na != nb)
            return esg_error_set(err, ESG_EINVAL, "solve: %s: node counts differ (%d and %d)",
                                 tag, na, nb);
        if (!isfinite(E->wa) || !isfinite(E->wb) || E->wa < 0 || E->wb < 0 ||
            fabs(E->wa + E->wb - 1) > 1e-12)
            return esg_error_set(err, ESG_EINVAL,
                                 "solve: %s: weights must be >= 0 and sum to 1, got %g + %g",
                                 tag, E->wa, E->wb);
        if (E->kind != ESG_SHARE_FIXED && E->kind != ESG_SHARE_FLOATING)
            return esg_error_set(err, ESG_EINVAL, "solve: %s: unknown kind", tag);
        if (S->link[E->pa][E->sa].kind >= 0 || S->link[E->pb][E->sb].kind >= 0)
            return esg_error_set(err, ESG_EINVAL, "solve: %s: the edge %s.%s is shared twice",
                                 tag, S->link[E->pa][E->sa].kind >= 0 ? a->name : b->name,
                                 esg_edge_side_name(S->link[E->pa][E->sa].kind >= 0 ? E->sa
                                                                                    : E->sb));
        const int cross = a->surf != b->surf;
        /* across surfaces: their mutual intersection (T9: r1 = r2), or a
           seam whose curve is one side's parameter line (METHOD §9) */
        const int mutual = cross && a->edge[E->sa].kind == ESG_EDGE_INTERSECT &&
                           a->edge[E->sa].other == b->surf &&
                           b->edge[E->sb].kind == ESG_EDGE_INTERSECT &&
                           b->edge[E->sb].other == a->surf;
        const int seam = cross && !mutual;
        int own_a = 1;   /* which side carries the rows */
        if (seam) {
            /* the curve: a u or v line (a curve side is not yet a seam's curve) */
            const esg_edge_kind ka = a->edge[E->sa].kind, kb = b->edge[E->sb].kind;
            own_a = ka == ESG_EDGE_ULINE || ka == ESG_EDGE_VLINE;
            if (!own_a && kb != ESG_EDGE_ULINE && kb != ESG_EDGE_VLINE)
                return esg_error_set(err, ESG_EINVAL,
                                     "solve: %s: patches on different surfaces share a curve "
                                     "that one side defines: %s.%s or %s.%s must be a parameter "
                                     "line, or they must be each other's intersection (%s.%s the "
                                     "intersection with '%s' and %s.%s with '%s')",
                                     tag, a->name, esg_edge_side_name(E->sa), b->name,
                                     esg_edge_side_name(E->sb), a->name,
                                     esg_edge_side_name(E->sa), esg_surface_name(b->surf),
                                     b->name, esg_edge_side_name(E->sb),
                                     esg_surface_name(a->surf));
        }
        if (mutual && E->kind == ESG_SHARE_FLOATING)
            return esg_error_set(err, ESG_EINVAL,
                                 "solve: %s: a floating interface along the intersection of two "
                                 "surfaces ('%s' and '%s') is not supported: make it fixed, or "
                                 "a seam on a parameter line",
                                 tag, esg_surface_name(a->surf), esg_surface_name(b->surf));
        if (a->edge[E->sa].collapsed || b->edge[E->sb].collapsed)
            return esg_error_set(err, ESG_EINVAL,
                                 "solve: %s: a collapsed side (one point) cannot be shared", tag);
        if (seam && (a->edge[E->sa].orthogonal || b->edge[E->sb].orthogonal)) {
            /* one row places a seam node: orthogonality on the side that
               defines the curve, with fixed spacing, or nowhere */
            const esg_patch_t *o = own_a ? a : b, *x = own_a ? b : a;
            const int so = own_a ? E->sa : E->sb, sx = own_a ? E->sb : E->sa;
            if (x->edge[sx].orthogonal)
                return esg_error_set(err, ESG_EINVAL,
                                     "solve: %s: orthogonality cannot hold on %s.%s: the seam's "
                                     "nodes lie on %s.%s's curve, and only that side can ask "
                                     "for it",
                                     tag, x->name, esg_edge_side_name(sx), o->name,
                                     esg_edge_side_name(so));
            if (E->kind == ESG_SHARE_FLOATING)
                return esg_error_set(err, ESG_EINVAL,
                                     "solve: %s: orthogonality cannot hold on a floating seam "
                                     "(the interior equation places its nodes)",
                                     tag);
        } else if (E->kind == ESG_SHARE_FIXED &&
                   (a->edge[E->sa].orthogonal || b->edge[E->sb].orthogonal))
            return esg_error_set(err, ESG_EINVAL,
                                 "solve: %s: orthogonality cannot be asked of a shared edge",
                                 tag);
        if (S->opt.space == ESG_SPACE_PARAMETRIC && cross)
            return esg_error_set(err, ESG_EINVAL,
                                 "solve: %s: the parametric baseline cannot join surfaces", tag);
        /* the nodes must start together */
        const double hsc = 1e-9 * (1 + S->h);
        if (periodic && esg_seam_check_periodic(S, E, tag, err) != ESG_OK)
            return err ? err->status : ESG_EINVAL;
        for (int t = 0; t < na && !periodic; t++) {
            if (cross && t > 0 && t < na - 1)
                continue;
            size_t ka = esg_patch_side_node(a, E->sa, t, 0);
            size_t kb = esg_patch_side_node(b, E->sb, E->reversed ? na - 1 - t : t, 0);
            double d;
            if (cross) {
                const double *x = a->xyz + 3 * ka, *y = b->xyz + 3 * kb;
                d = sqrt((x[0] - y[0]) * (x[0] - y[0]) + (x[1] - y[1]) * (x[1] - y[1]) +
                         (x[2] - y[2]) * (x[2] - y[2]));
            } else {
                d = fabs(a->uv[2 * ka] - b->uv[2 * kb]) +
                    fabs(a->uv[2 * ka + 1] - b->uv[2 * kb + 1]);
            }
            if (!(d <= hsc))
                return esg_error_set(err, ESG_EINVAL,
                                     "solve: %s: node %d of %s.%s and node %d of %s.%s do not "
                                     "coincide (%s %.3g apart)",
                                     tag, t + 1, a->name, esg_edge_side_name(E->sa),
                                     (E->reversed ? na - 1 - t : t) + 1, b->name,
                                     esg_edge_side_name(E->sb),
                                     cross ? "corners" : "parameters", d);
        }
        esg_link_t *La = &S->link[E->pa][E->sa], *Lb = &S->link[E->pb][E->sb];
        *La = (esg_link_t){E->kind, E->pb,  E->sb,    E->reversed, E->wa,
                           E->wb,   cross, own_a, periodic,    seam};
        *Lb = (esg_link_t){E->kind, E->pa,  E->sa,     E->reversed, E->wb,
                           E->wa,   cross, !own_a, periodic,    seam};
    }
    return ESG_OK;
}

/* The nodes with four unknowns and four rows (intersection edges, after
   build_layout): rows and columns u1, v1 (the node's), u2, v2 (x2col);
   esg_system_blocks. */
static esg_status find_blocks(esg_system_t *S)
{
    for (int pass = 0; pass < 2; pass++) {
        S->nblk = 0;
        for (size_t id = 0; id < S->nnode; id++) {
            /* seam nodes' rows have their own diagonals: blocking them
               made GMRES fail on wing-seam */
            if (!on_intersection(S, id))
                continue;
            if (pass) {
                S->blk[2 * S->nblk] = S->col[id];
                S->blk[2 * S->nblk + 1] = S->x2col[id];
            }
            S->nblk++;
        }
        if (!pass && !(S->blk = malloc((2 * S->nblk + 1) * sizeof *S->blk)))
            return ESG_ENOMEM;
    }
    return ESG_OK;
}

esg_system_t *esg_system_new(esg_patch_t *const *patches, size_t np,
                             const esg_shared_t *shared, size_t nshared,
                             const esg_solve_opts_t *opt, esg_error_t *err)
{
    if (!patches || np == 0) {
        esg_error_set(err, ESG_EINVAL, "solve: no patches");
        return NULL;
    }
    if (nshared > 0 && !shared) {
        esg_error_set(err, ESG_EINVAL, "solve: %zu shared edges but no array", nshared);
        return NULL;
    }
    esg_system_t *S = calloc(1, sizeof *S);
    if (!S)
        goto oom;
    if (opt)
        S->opt = *opt;
    else
        esg_solve_opts_default(&S->opt);
    S->np = np;
    S->patch = calloc(np, sizeof *S->patch);
    S->nbase = calloc(np + 1, sizeof *S->nbase);
    S->dat = calloc(np, sizeof *S->dat);
    S->own_dat = calloc(np, sizeof *S->own_dat);
    S->corner = calloc(np, sizeof *S->corner);
    S->link = calloc(np, sizeof *S->link);
    if (!S->patch || !S->nbase || !S->dat || !S->own_dat || !S->corner || !S->link)
        goto oom;
    for (size_t q = 0; q < np; q++) {
        esg_patch_t *p = patches[q];
        for (size_t r = 0; r < q; r++)
            if (strcmp(S->patch[r]->name, p->name) == 0) {
                esg_error_set(err, ESG_EINVAL, "solve: two patches are named '%s'", p->name);
                goto fail;
            }
        S->patch[q] = p;
        size_t n = (size_t)p->I * (size_t)p->J;
        for (int s = 0; s < 4; s++) {
            if (p->edge[s].kind == ESG_EDGE_CURVE &&
                (S->opt.space == ESG_SPACE_PARAMETRIC || !p->cs[s])) {
                esg_error_set(err, ESG_EINVAL,
                              S->opt.space == ESG_SPACE_PARAMETRIC
                                  ? "solve: patch '%s' edge %s: a curve side needs the "
                                    "physical space (the parametric baseline has no curves)"
                                  : "solve: patch '%s' edge %s has no initial grid",
                              p->name, esg_edge_side_name(s));
                goto fail;
            }
            if (p->edge[s].kind != ESG_EDGE_INTERSECT)
                continue;
            if (!p->uv2[s] || !p->d2[s]) {
                esg_error_set(err, ESG_EINVAL, "solve: patch '%s' edge %s has no initial grid",
                              p->name, esg_edge_side_name(s));
                goto fail;
            }
        }
        const size_t ck[4] = {0, (size_t)p->I - 1, n - (size_t)p->I, n - 1};
        for (int c = 0; c < 4; c++) {
            S->corner[q][c][0] = p->uv[2 * ck[c]];
            S->corner[q][c][1] = p->uv[2 * ck[c] + 1];
        }
        S->nbase[q + 1] = S->nbase[q] + n;
        if (S->opt.space == ESG_SPACE_PARAMETRIC &&
            !(S->own_dat[q] = malloc(18 * n * sizeof(double))))
            goto oom;
    }
    S->nnode = S->nbase[np];
    const size_t nn = S->nnode;
    S->col = malloc(nn * sizeof *S->col);
    S->x2col = malloc(nn * sizeof *S->x2col);
    S->owner = malloc(nn * sizeof *S->owner);
    S->cls = malloc(nn * sizeof *S->cls);
    S->shift = malloc(2 * nn * sizeof *S->shift);
    S->scol = malloc(nn * sizeof *S->scol);
    S->cspace = calloc(nn, sizeof *S->cspace);
    if (!S->col || !S->x2col || !S->owner || !S->cls || !S->shift || !S->scol || !S->cspace)
        goto oom;
    for (size_t q = 0; q < np; q++)
        fill_stencil_data(S, q);
    S->h = mean_cell_size(S);
    if (!(S->h > 0) || !isfinite(S->h)) {
        esg_error_set(err, ESG_EINVAL, "solve: the initial grid has no extent (mean cell size %g)",
                      S->h);
        goto fail;
    }
    if (check_shared(S, shared, nshared, err) != ESG_OK ||
        esg_seam_project(S, shared, nshared, err) != ESG_OK ||
        build_layout(S, shared, nshared, err) != ESG_OK ||
        esg_seam_shifts(S, shared, nshared, err) != ESG_OK)
        goto fail;
    if (find_blocks(S) != ESG_OK)
        goto oom;
    S->id_hi = S->nnode;
    S->rhi = S->n;
    const size_t n = S->n;
    if (n >= (size_t)INT32_MAX) {
        esg_error_set(err, ESG_ELIMIT, "solve: %zu unknowns is more than one system holds (2^31)",
                      n);
        goto fail;
    }
    /* 36 entries per interior node; an intersection node has at most 20 */
    S->cap = 36 * nn + 8;
    /* the triplets are tens of MB on large grids: huge pages (esg_mem.h) */
    S->ti = esg_mem_alloc(S->cap * sizeof *S->ti);
    S->tj = esg_mem_alloc(S->cap * sizeof *S->tj);
    S->tx = esg_mem_alloc(S->cap * sizeof *S->tx);
    S->rscale = malloc(n * sizeof *S->rscale);
    S->lo = malloc(n * sizeof *S->lo);
    S->hi = malloc(n * sizeof *S->hi);
    S->x0 = malloc(n * sizeof *S->x0);
    if (!S->ti || !S->tj || !S->tx || !S->rscale || !S->lo || !S->hi || !S->x0)
        goto oom;
    for (size_t q = 0; q < np; q++) {
        const esg_patch_t *p = S->patch[q];
        double dom[4];
        esg_surface_domain(p->surf, dom);
        for (size_t k = 0; k < (size_t)p->I * (size_t)p->J; k++) {
            size_t id = S->nbase[q] + k, c = S->col[id];
            if (S->owner[id] != id)
                continue;
            S->lo[c] = dom[0];
            S->hi[c] = dom[1];
            S->lo[c + 1] = dom[2];
            S->hi[c + 1] = dom[3];
        }
    }
    /* every copy of a node must stay in its surface's domain: across a
       periodic side the owner's range shrinks by the period */
    for (size_t q = 0; q < np; q++) {
        const esg_patch_t *p = S->patch[q];
        double dom[4];
        esg_surface_domain(p->surf, dom);
        for (size_t k = 0; k < (size_t)p->I * (size_t)p->J; k++) {
            size_t id = S->nbase[q] + k, c = S->col[id];
            const double *sh = S->shift + 2 * id;
            S->lo[c] = fmax(S->lo[c], dom[0] - sh[0]);
            S->hi[c] = fmin(S->hi[c], dom[1] - sh[0]);
            S->lo[c + 1] = fmax(S->lo[c + 1], dom[2] - sh[1]);
            S->hi[c + 1] = fmin(S->hi[c + 1], dom[3] - sh[1]);
        }
    }
    for (size_t q = 0; q < np; q++) {
        const esg_patch_t *p = S->patch[q];
        double dom[4];
        for (int s = 0; s < 4; s++) {
            if (p->edge[s].kind != ESG_EDGE_INTERSECT)
                continue;
            esg_surface_domain(p->edge[s].other, dom);
            for (int t = 0; t < esg_patch_side_nodes(p, s); t++) {
                size_t c = S->x2col[S->nbase[q] + esg_patch_side_node(p, s, t, 0)];
                if (c == SIZE_MAX)
                    continue;
                S->lo[c] = dom[0];
                S->hi[c] = dom[1];
                S->lo[c + 1] = dom[2];
                S->hi[c + 1] = dom[3];
            }
        }
    }
    for (size_t q = 0; q < np; q++) {
        const esg_patch_t *p = S->patch[q];
        for (int s = 0; s < 4; s++) {
            if (p->edge[s].kind != ESG_EDGE_CURVE)
                continue;
            for (int t = 0; t < esg_patch_side_nodes(p, s); t++) {
                size_t c = S->scol[S->nbase[q] + esg_patch_side_node(p, s, t, 0)];
                int k = p->cpiece[s][t];
                if (c == SIZE_MAX || k < 0)
                    continue;
                double dom[2];
                esg_curve_domain(p->chain[s].curve[k], dom);
                S->lo[c] = dom[0];
                S->hi[c] = dom[1];
                /* the spacing row goes where the tangent moves the node most */
                const size_t kk = esg_patch_side_node(p, s, t, 0);
                const double *d = p->d18 + 18 * kk, *ct = p->c9[s] + 9 * (size_t)t + ESG_CT;
                S->cspace[S->nbase[q] + kk] = fabs(dot3(ct, d + ESG_RU)) / norm3(d + ESG_RU) <
                                              fabs(dot3(ct, d + ESG_RV)) / norm3(d + ESG_RV);
            }
        }
    }
    esg_system_get_x(S, S->x0);
    if (esg_system_set_x(S, S->x0, err) != ESG_OK)
        goto fail;
    return S;
oom:
    esg_error_set(err, ESG_ENOMEM, "solve: out of memory");
fail:
    esg_system_destroy(&S);
    return NULL;
}

void esg_system_destroy(esg_system_t **self_p)
{
    if (!self_p || !*self_p)
        return;
    esg_system_t *S = *self_p;
    if (S->own_dat)
        for (size_t q = 0; q < S->np; q++)
            free(S->own_dat[q]);
    free(S->own_dat);
    free(S->dat);
    free(S->corner);
    free(S->link);
    free(S->patch);
    free(S->nbase);
    free(S->col);
    free(S->x2col);
    free(S->scol);
    free(S->cspace);
    free(S->blk);
    free(S->need);
    free(S->nrow);
    free(S->row_node);
    free(S->owner);
    free(S->shift);
    free(S->cls);
    esg_mem_free(S->ti);
    esg_mem_free(S->tj);
    esg_mem_free(S->tx);
    free(S->rscale);
    free(S->lo);
    free(S->hi);
    free(S->x0);
    free(S);
    *self_p = NULL;
}

size_t esg_system_size(const esg_system_t *S) { return S->n; }

const size_t *esg_system_blocks(const esg_system_t *S, size_t *nblk)
{
    *nblk = S->nblk;
    return S->blk;
}

void esg_system_get_x(const esg_system_t *S, double *x)
{
    /* non-owners first, so that owners' values win */
    for (int pass = 0; pass < 2; pass++)
        for (size_t q = 0; q < S->np; q++) {
            const esg_patch_t *p = S->patch[q];
            const size_t n = (size_t)p->I * (size_t)p->J;
            for (size_t k = 0; k < n; k++) {
                size_t id = S->nbase[q] + k;
                if ((S->owner[id] == id) != pass)
                    continue;
                x[S->col[id]] = p->uv[2 * k] - S->shift[2 * id];
                x[S->col[id] + 1] = p->uv[2 * k + 1] - S->shift[2 * id + 1];
            }
            for (int s = 0; s < 4; s++) {
                if (p->edge[s].kind != ESG_EDGE_INTERSECT || !pass)
                    continue;
                for (int t = 0; t < esg_patch_side_nodes(p, s); t++) {
                    size_t id = S->nbase[q] + esg_patch_side_node(p, s, t, 0);
                    const esg_link_t *L = &S->link[q][s];
                    if (S->x2col[id] == SIZE_MAX || (L->kind >= 0 && L->cross) ||
                        S->owner[id] != id)
                        continue;
                    x[S->x2col[id]] = p->uv2[s][2 * t];
                    x[S->x2col[id] + 1] = p->uv2[s][2 * t + 1];
                }
            }
            for (int s = 0; s < 4 && pass; s++) {
                if (p->edge[s].kind != ESG_EDGE_CURVE)
                    continue;
                for (int t = 0; t < esg_patch_side_nodes(p, s); t++) {
                    size_t id = S->nbase[q] + esg_patch_side_node(p, s, t, 0);
                    if (S->scol[id] != SIZE_MAX && S->owner[id] == id)
                        x[S->scol[id]] = p->cs[s][t];
                }
            }
        }
}

void esg_system_patch_uv(const esg_system_t *S, size_t q, const double *x, double *uv)
{
    const esg_patch_t *p = S->patch[q];
    const size_t n = (size_t)p->I * (size_t)p->J;
    for (size_t k = 0; k < n; k++) {
        size_t id = S->nbase[q] + k, c = S->col[id];
        uv[2 * k] = x[c] + S->shift[2 * id];
        uv[2 * k + 1] = x[c + 1] + S->shift[2 * id + 1];
    }
}

/* The geometry of patch q's nodes that this part reads, run by run. */
static esg_status evaluate_needed(esg_system_t *S, size_t q, esg_error_t *err)
{
    esg_patch_t *p = S->patch[q];
    const size_t n = (size_t)p->I * (size_t)p->J;
    const unsigned char *nd = S->need + S->nbase[q];
    int any = 0;
    for (size_t k = 0; k < n;) {
        if (!nd[k]) {
            k++;
            continue;
        }
        size_t e = k;
        while (e < n && nd[e])
            e++;
        esg_status st = esg_patch_evaluate_nodes(p, k, e, !any, err);
        if (st != ESG_OK)
            return st;
        any = 1;
        k = e;
    }
    return ESG_OK;
}

esg_status esg_system_set_x(esg_system_t *S, const double *x, esg_error_t *err)
{
    for (size_t q = 0; q < S->np; q++) {
        esg_patch_t *p = S->patch[q];
        esg_system_patch_uv(S, q, x, p->uv);
        for (int s = 0; s < 4; s++) {
            if (p->edge[s].kind != ESG_EDGE_INTERSECT)
                continue;
            for (int t = 0; t < esg_patch_side_nodes(p, s); t++) {
                size_t c = S->x2col[S->nbase[q] + esg_patch_side_node(p, s, t, 0)];
                if (c == SIZE_MAX)
                    continue;
                p->uv2[s][2 * t] = x[c];
                p->uv2[s][2 * t + 1] = x[c + 1];
            }
        }
        for (int s = 0; s < 4; s++) {
            if (p->edge[s].kind != ESG_EDGE_CURVE)
                continue;
            for (int t = 0; t < esg_patch_side_nodes(p, s); t++) {
                size_t c = S->scol[S->nbase[q] + esg_patch_side_node(p, s, t, 0)];
                if (c != SIZE_MAX)
                    p->cs[s][t] = x[c];
            }
        }
        esg_status st = S->part ? evaluate_needed(S, q, err) : esg_patch_evaluate(p, err);
        if (st != ESG_OK)
            return st;
        fill_stencil_data(S, q);
    }
    return ESG_OK;
}

void esg_system_clamp(const esg_system_t *S, double *x)
{
    for (size_t r = 0; r < S->n; r++)
        x[r] = fmin(fmax(x[r], S->lo[r]), S->hi[r]);
}

/* ---- residual kernels ------------------------------------------------ */

#define TRIP(r, c, v)                                                         \
    do {                                                                      \
        S->ti[S->nz] = (int32_t)(r);                                          \
        S->tj[S->nz] = (int32_t)(c);                                          \
        S->tx[S->nz] = (v);                                                   \
        S->nz++;                                                              \
    } while (0)


static void gather(const esg_system_t *S, size_t q, int i, int j, stencil_t *st)
{
    static const int di[9] = {0, 1, -1, 0, 0, 1, -1, 1, -1};
    static const int dj[9] = {0, 0, 0, 1, -1, 1, 1, -1, -1};
    const esg_patch_t *p = S->patch[q];
    const int inner = i >= 1 && j >= 1 && i <= p->I - 2 && j <= p->J - 2;
    for (int m = 0; m < 9; m++) {
        int sw = 0;
        size_t qq = q, k;
        long id;
        if (inner) {
            k = (size_t)(i + di[m]) + (size_t)p->I * (size_t)(j + dj[m]);
            id = (long)(S->nbase[q] + k);
        } else {
            id = nbr(S, q, i + di[m], j + dj[m], &sw, 0);
            if (id < 0) {
                st->D[m] = NULL;
                continue;
            }
            qq = patch_of(S, (size_t)id);
            k = (size_t)id - S->nbase[qq];
        }
        const esg_patch_t *pp = S->patch[qq];
        st->D[m] = S->dat[qq] + 18 * k;
        st->col[m] = S->col[id];
        st->id[m] = (size_t)id;
        st->f[m] = sw ? pp->g[k] : pp->f[k];
        st->g[m] = sw ? pp->f[k] : pp->g[k];
    }
}

/* Interior node: Thomas-Middlecoff residual in the tangent frame at the
   node (METHOD §3). With difference vectors of node positions
     a = r_xi, b = r_eta, A = (f r_xi)_xi, B = g(f r_xi)_eta + f(g r_eta)_xi,
     C = (g r_eta)_eta,  P = I - n n^T,
   alpha = |P b|^2, beta = Pa.Pb, gamma = |P a|^2 and
     W = alpha g A - beta B + gamma f C,   R = (W.ex, W.ey).
   Each of a, b, A, B, C is sum_m c_m r_m over the 3x3 stencil. */
static void interior(esg_system_t *S, const stencil_t *st, double *R, int jac)
{
    const double *f = st->f, *g = st->g;
    const double fc = f[0], gc = g[0];
    const double fp = 0.5 * (fc + f[1]), fm = 0.5 * (fc + f[2]);
    const double gp = 0.5 * (gc + g[3]), gm = 0.5 * (gc + g[4]);
    const double fn = f[3], fs = f[4], ge = g[1], gw = g[2];
    const double ca[9] = {0, 0.5, -0.5, 0, 0, 0, 0, 0, 0};
    const double cb[9] = {0, 0, 0, 0.5, -0.5, 0, 0, 0, 0};
    const double cA[9] = {-(fp + fm), fp, fm, 0, 0, 0, 0, 0, 0};
    const double cC[9] = {-(gp + gm), 0, 0, gp, gm, 0, 0, 0, 0};
    const double cB[9] = {0, 0, 0, 0, 0, 0.25 * (gc * fn + fc * ge), -0.25 * (gc * fn + fc * gw),
                          -0.25 * (gc * fs + fc * ge), 0.25 * (gc * fs + fc * gw)};
    double a[3] = {0}, b[3] = {0}, A[3] = {0}, B[3] = {0}, C[3] = {0};
    const double *rc = st->D[0];
    for (int m = 0; m < 9; m++) {
        /* positions relative to the centre keep round-off independent of
           where the surface sits in space */
        const double *r = st->D[m];
        for (int x = 0; x < 3; x++) {
            double d = r[x] - rc[x];
            a[x] += ca[m] * d;
            b[x] += cb[m] * d;
            A[x] += cA[m] * d;
            B[x] += cB[m] * d;
            C[x] += cC[m] * d;
        }
    }
    const double *dc = rc;
    const double *ru = dc + ESG_RU, *rv = dc + ESG_RV;
    double N[3], n[3], ex[3], ey[3];
    cross3(ru, rv, N);
    const double Nl = sqrt(dot3(N, N)), rul = sqrt(dot3(ru, ru));
    for (int x = 0; x < 3; x++) {
        n[x] = N[x] / Nl;
        ex[x] = ru[x] / rul;
    }
    cross3(n, ex, ey);
    const double na = dot3(n, a), nb = dot3(n, b);
    double Pa[3], Pb[3];
    for (int x = 0; x < 3; x++) {
        Pa[x] = a[x] - na * n[x];
        Pb[x] = b[x] - nb * n[x];
    }
    const double alpha = dot3(Pb, b), beta = dot3(Pa, b), gamma = dot3(Pa, a);
    double W[3];
    for (int x = 0; x < 3; x++)
        W[x] = alpha * gc * A[x] - beta * B[x] + gamma * fc * C[x];
    const size_t row = st->col[0];
    R[row] = dot3(W, ex);
    R[row + 1] = dot3(W, ey);
    if (!jac)
        return;

    const double WA = dot3(A, ex) * gc, WAy = dot3(A, ey) * gc;
    const double WB = dot3(B, ex), WBy = dot3(B, ey);
    const double WC = dot3(C, ex) * fc, WCy = dot3(C, ey) * fc;
    for (int m = 0; m < 9; m++) {
        const double *dm = st->D[m];
        const size_t col = st->col[m];
        const double lin = alpha * gc * cA[m] - beta * cB[m] + gamma * fc * cC[m];
        for (int v = 0; v < 2; v++) {
            const double *t = dm + (v ? ESG_RV : ESG_RU);
            const double Pbt = dot3(Pb, t), Pat = dot3(Pa, t);
            const double dal = 2 * cb[m] * Pbt;
            const double dbe = ca[m] * Pbt + cb[m] * Pat;
            const double dga = 2 * ca[m] * Pat;
            /* dW = A g dalpha - B dbeta + C f dgamma + lin t, projected */
            double jx = WA * dal - WB * dbe + WC * dga + lin * dot3(t, ex);
            double jy = WAy * dal - WBy * dbe + WCy * dga + lin * dot3(t, ey);
            if (m == 0) {
                /* the frame moves with the centre node: n, ex, ey (METHOD §5) */
                const double *ruu = dc + ESG_RUU, *ruv = dc + ESG_RUV, *rvv = dc + ESG_RVV;
                const double *dru = v ? ruv : ruu;          /* d ru / d(u|v) */
                const double *drv = v ? rvv : ruv;          /* d rv / d(u|v) */
                double dN[3], t1[3], t2[3], dn[3], dex[3], dey[3], t3[3];
                cross3(dru, rv, t1);
                cross3(ru, drv, t2);
                for (int x = 0; x < 3; x++)
                    dN[x] = t1[x] + t2[x];
                const double ndN = dot3(n, dN), exdru = dot3(ex, dru);
                for (int x = 0; x < 3; x++) {
                    dn[x] = (dN[x] - n[x] * ndN) / Nl;
                    dex[x] = (dru[x] - ex[x] * exdru) / rul;
                }
                cross3(dn, ex, t1);
                cross3(n, dex, t3);
                for (int x = 0; x < 3; x++)
                    dey[x] = t1[x] + t3[x];
                const double dan = dot3(dn, a), dbn = dot3(dn, b);
                const double dal2 = -2 * nb * dbn;
                const double dbe2 = -(dan * nb + na * dbn);
                const double dga2 = -2 * na * dan;
                jx += WA * dal2 - WB * dbe2 + WC * dga2 + dot3(W, dex);
                jy += WAy * dal2 - WBy * dbe2 + WCy * dga2 + dot3(W, dey);
            }
            TRIP(row, col + v, jx);
            TRIP(row + 1, col + v, jy);
        }
    }
}

/* Unit normal of an 18-double record and its derivatives along u and v. */
static void normal_and_derivs(const double *d, double n[3], double dn[2][3])
{
    const double *ru = d + ESG_RU, *rv = d + ESG_RV;
    double N[3];
    cross3(ru, rv, N);
    const double Nl = sqrt(dot3(N, N));
    for (int x = 0; x < 3; x++)
        n[x] = N[x] / Nl;
    for (int v = 0; v < 2; v++) {
        const double *dru = d + (v ? ESG_RUV : ESG_RUU), *drv = d + (v ? ESG_RVV : ESG_RUV);
        double t1[3], t2[3], dN[3];
        cross3(dru, rv, t1);
        cross3(ru, drv, t2);
        for (int x = 0; x < 3; x++)
            dN[x] = t1[x] + t2[x];
        const double ndN = dot3(n, dN);
        for (int x = 0; x < 3; x++)
            dn[v][x] = (dN[x] - n[x] * ndN) / Nl;
    }
}

/* The along-edge control of the node at position t of side s of patch q:
   its own (f along xi, g along eta; from the stencil, which has it in q's
   frame), or on a fixed shared edge w_self own + w_other partner's. */
static double edge_control(const esg_system_t *S, size_t q, int s, int t, double own)
{
    const esg_link_t *L = &S->link[q][s];
    if (L->kind != ESG_SHARE_FIXED)
        return own;
    const esg_patch_t *p = S->patch[q], *b = S->patch[L->q];
    const int n = esg_patch_side_nodes(p, s);
    if (t < 0 || t >= n)
        return own;
    size_t kb = esg_patch_side_node(b, L->s, L->rev ? n - 1 - t : t, 0);
    const double wb = is_iside(L->s) ? b->g[kb] : b->f[kb];
    return L->w_self * own + L->w_other * wb;
}

/* The two edge equations of a sliding node on a curve side (METHOD §9),
   in its u and v rows (esg_system_impl.h, cspace), and the curve's unit
   tangent tv = c'/|c'| with its
   derivatives dt[0..2] along (u, v, t). Without a pcurve the node's point
   r(u,v) is the foot of c(t) on the surface:
     ru . (r - c(t)) = 0,   rv . (r - c(t)) = 0;
   with one, (u, v) = (u(t), v(t)). */
static void curve_rows(esg_system_t *S, const esg_patch_t *p, int s, int t, const stencil_t *st,
                       double *R, int jac, double tv[3], double dt[4][3], double *Tl)
{
    const size_t base = st->col[0], sc = S->scol[st->id[0]];
    const size_t ru_row = S->cspace[st->id[0]] ? base : sc;      /* the u row */
    const size_t rv_row = S->cspace[st->id[0]] ? sc : base + 1;  /* the v row */
    const double *dk = st->D[0], *c = p->c9[s] + 9 * (size_t)t;
    const int piece = p->cpiece[s][t];
    const size_t k = esg_patch_side_node(p, s, t, 0);
    if (p->chain[s].pcurve[piece]) {
        const double *pc = p->pc9[s] + 9 * (size_t)t;
        R[ru_row] = p->uv[2 * k] - pc[0];
        R[rv_row] = p->uv[2 * k + 1] - pc[1];
        if (jac) {
            TRIP(ru_row, base, 1.0);
            TRIP(ru_row, sc, -pc[ESG_CT]);
            TRIP(rv_row, base + 1, 1.0);
            TRIP(rv_row, sc, -pc[ESG_CT + 1]);
        }
    } else {
        const double *ru = dk + ESG_RU, *rv = dk + ESG_RV, *ct = c + ESG_CT;
        double d[3];
        sub3(dk, c, d);
        R[ru_row] = dot3(ru, d);
        R[rv_row] = dot3(rv, d);
        if (jac) {
            TRIP(ru_row, base, dot3(dk + ESG_RUU, d) + dot3(ru, ru));
            TRIP(ru_row, base + 1, dot3(dk + ESG_RUV, d) + dot3(ru, rv));
            TRIP(ru_row, sc, -dot3(ru, ct));
            TRIP(rv_row, base, dot3(dk + ESG_RUV, d) + dot3(rv, ru));
            TRIP(rv_row, base + 1, dot3(dk + ESG_RVV, d) + dot3(rv, rv));
            TRIP(rv_row, sc, -dot3(rv, ct));
        }
    }
    const double *T = c + ESG_CT, *Tt = c + ESG_CTT;
    *Tl = norm3(T);
    for (int x = 0; x < 3; x++)
        tv[x] = T[x] / *Tl;
    const double tdT = dot3(tv, Tt);
    for (int x = 0; x < 3; x++) {
        dt[0][x] = dt[1][x] = 0;
        dt[2][x] = (Tt[x] - tv[x] * tdT) / *Tl;
    }
}

/* Seam rows (METHOD §9) of a node whose (u1,v1) columns are c1 and whose
   partner on the other surface has (u2,v2) columns c2: the partner is the
   foot of the node on its surface,
     (r2 - r1) . r2u = 0,   (r2 - r1) . r2v = 0,
   rows c2 and c2+1, each scaled by 1 / (h |r2u|) (|r2v|), so that the test
   is a length. Well posed at any dihedral angle: the Jacobian in (u2,v2) is
   the partner's first fundamental form where the points meet. */
static void seam_projection(esg_system_t *S, const double *d1, size_t c1, const double *d2,
                            size_t c2, double *R, int jac)
{
    double g[3];
    for (int x = 0; x < 3; x++)
        g[x] = d2[x] - d1[x];
    for (int w = 0; w < 2; w++) {
        const double *t2 = d2 + (w ? ESG_RV : ESG_RU);
        const size_t row = c2 + (size_t)w;
        R[row] = dot3(g, t2);
        S->rscale[row] = 1.0 / (S->h * sqrt(dot3(t2, t2)));
        if (!jac)
            continue;
        TRIP(row, c1, -dot3(d1 + ESG_RU, t2));
        TRIP(row, c1 + 1, -dot3(d1 + ESG_RV, t2));
        TRIP(row, c2, dot3(d2 + ESG_RU, t2) + dot3(g, d2 + (w ? ESG_RUV : ESG_RUU)));
        TRIP(row, c2 + 1, dot3(d2 + ESG_RV, t2) + dot3(g, d2 + (w ? ESG_RVV : ESG_RUV)));
    }
}

/* A floating seam node's placement row srow (METHOD §9): the interior
   residual (W.ex, W.ey) of the stencil that reaches into both patches,
   taken along the curve's unit tangent tv (derivatives dt per u1, v1):
     R = (tv.ex) (W.ex) + (tv.ey) (W.ey) = tv . P W. */
static void seam_float_row(esg_system_t *S, const stencil_t *st, size_t srow, const double tv[3],
                           const double dt[2][3], double *R, int jac)
{
    const size_t base = st->col[0], nz0 = S->nz;
    interior(S, st, R, jac);
    const double Rx = R[base], Ry = R[base + 1];
    const double *d = st->D[0], *ru = d + ESG_RU;
    double n[3], dn[2][3], ex[3], ey[3];
    normal_and_derivs(d, n, dn);
    const double rul = sqrt(dot3(ru, ru));
    for (int x = 0; x < 3; x++)
        ex[x] = ru[x] / rul;
    cross3(n, ex, ey);
    const double cx = dot3(tv, ex), cy = dot3(tv, ey);
    R[srow] = cx * Rx + cy * Ry;
    if (!jac)
        return;
    for (size_t k = nz0; k < S->nz; k++) {
        if ((size_t)S->ti[k] == base) {
            S->ti[k] = (int32_t)srow;
            S->tx[k] *= cx;
        } else if ((size_t)S->ti[k] == base + 1) {
            S->ti[k] = (int32_t)srow;
            S->tx[k] *= cy;
        }
    }
    for (int v = 0; v < 2; v++) {
        const double *dru = d + (v ? ESG_RUV : ESG_RUU);
        double dex[3], dey[3], t1[3], t2[3];
        const double exdru = dot3(ex, dru);
        for (int x = 0; x < 3; x++)
            dex[x] = (dru[x] - ex[x] * exdru) / rul;
        cross3(dn[v], ex, t1);
        cross3(n, dex, t2);
        for (int x = 0; x < 3; x++)
            dey[x] = t1[x] + t2[x];
        const double dcx = dot3(dt[v], ex) + dot3(tv, dex);
        const double dcy = dot3(dt[v], ey) + dot3(tv, dey);
        TRIP(srow, base + (size_t)v, Rx * dcx + Ry * dcy);
    }
}

/* Sliding edge node at position t of side s of patch q (METHOD §3): the
   edge equation -- u - c or v - d, or r1 - r2 = 0 on an intersection,
   whose node then also carries the other surface's (u2,v2) -- and the 1-D
   spacing equation projected on the surface tangent t along the edge,
     t . [ f+ (r_next - r) - f- (r - r_prev) ] = 0,
   or, with the orthogonality option, t . (r_inward - r) = 0. The tangent is
   rv on u = c, ru on v = d, n1 x n2 on an intersection. */
static void edge_node(esg_system_t *S, size_t q, int s, int t, const stencil_t *st, double *R,
                      int jac)
{
    const esg_patch_t *p = S->patch[q];
    const esg_edge_t *e = &p->edge[s];
    const int along_i = !is_iside(s);   /* the edge runs along xi */
    const int mp = along_i ? 2 : 4, mn = along_i ? 1 : 3;
    const int mi = s == ESG_IMIN ? 1 : s == ESG_IMAX ? 2 : s == ESG_JMIN ? 3 : 4;
    const double *w = along_i ? st->f : st->g;
    const double wc = edge_control(S, q, s, t, w[0]);
    const double wn = edge_control(S, q, s, t + 1, w[mn]);
    const double wpv = edge_control(S, q, s, t - 1, w[mp]);
    const double wp = 0.5 * (wc + wn), wm = 0.5 * (wc + wpv);
    const size_t base = st->col[0];
    const double *dk = st->D[0];
    const double *rk = dk, *rn = st->D[mn], *rp = st->D[mp], *ri = st->D[mi];

    double tv[3], Tl = 1, dt[4][3];   /* unit tangent; its derivatives per unknown */
    size_t cols[4] = {base, base + 1, 0, 0};
    int nun = 2;
    size_t srow = 0;
    const double *d2 = NULL;
    if (e->kind == ESG_EDGE_INTERSECT) {
        const size_t c2 = S->x2col[st->id[0]];
        const esg_link_t *L = &S->link[q][s];
        if (L->kind >= 0 && L->cross) {
            const esg_patch_t *b = S->patch[L->q];
            const int n = esg_patch_side_nodes(p, s);
            d2 = S->dat[L->q] + 18 * esg_patch_side_node(b, L->s, L->rev ? n - 1 - t : t, 0);
        } else {
            d2 = p->d2[s] + 18 * (size_t)t;
        }
        cols[2] = c2;
        cols[3] = c2 + 1;
        nun = 4;
        /* coincidence, on the real surfaces (also in the parametric
           baseline, whose stencil data stand in for surface 1): rows base,
           base+1, c2 */
        const int param = S->opt.space == ESG_SPACE_PARAMETRIC;
        const double *d1 = param ? p->d18 + 18 * esg_patch_side_node(p, s, t, 0) : dk;
        const size_t crow[3] = {base, base + 1, c2};
        for (int x = 0; x < 3; x++) {
            R[crow[x]] = d1[x] - d2[x];
            if (jac) {
                TRIP(crow[x], base, d1[ESG_RU + x]);
                TRIP(crow[x], base + 1, d1[ESG_RV + x]);
                TRIP(crow[x], c2, -d2[ESG_RU + x]);
                TRIP(crow[x], c2 + 1, -d2[ESG_RV + x]);
            }
        }
        srow = c2 + 1;
        double T[3], dT[4][3];
        if (param) {
            /* the curve in surface 1's (u,v): N2 . dr = 0, so its direction
               is (-rv1.N2, ru1.N2) */
            double N2[3], dN2[2][3], t1[3], t2[3];
            const double *ru1 = d1 + ESG_RU, *rv1 = d1 + ESG_RV;
            cross3(d2 + ESG_RU, d2 + ESG_RV, N2);
            for (int v = 0; v < 2; v++) {
                cross3(d2 + (v ? ESG_RUV : ESG_RUU), d2 + ESG_RV, t1);
                cross3(d2 + ESG_RU, d2 + (v ? ESG_RVV : ESG_RUV), t2);
                for (int x = 0; x < 3; x++)
                    dN2[v][x] = t1[x] + t2[x];
            }
            T[0] = -dot3(rv1, N2);
            T[1] = dot3(ru1, N2);
            T[2] = 0;
            for (int v = 0; v < 2; v++) {
                const double *drv = d1 + (v ? ESG_RVV : ESG_RUV), *dru = d1 + (v ? ESG_RUV : ESG_RUU);
                dT[v][0] = -dot3(drv, N2);
                dT[v][1] = dot3(dru, N2);
                dT[v][2] = 0;
                dT[2 + v][0] = -dot3(rv1, dN2[v]);
                dT[2 + v][1] = dot3(ru1, dN2[v]);
                dT[2 + v][2] = 0;
            }
        } else {
            double n1[3], n2[3], dn1[2][3], dn2[2][3];
            normal_and_derivs(dk, n1, dn1);
            normal_and_derivs(d2, n2, dn2);
            cross3(n1, n2, T);
            for (int v = 0; v < 4; v++) {
                if (v < 2)
                    cross3(dn1[v], n2, dT[v]);
                else
                    cross3(n1, dn2[v - 2], dT[v]);
            }
        }
        Tl = sqrt(dot3(T, T));
        for (int x = 0; x < 3; x++)
            tv[x] = T[x] / Tl;
        for (int v = 0; v < 4; v++) {
            const double tdT = dot3(tv, dT[v]);
            for (int x = 0; x < 3; x++)
                dt[v][x] = (dT[v][x] - tv[x] * tdT) / Tl;
        }
    } else if (e->kind == ESG_EDGE_CURVE) {
        curve_rows(S, p, s, t, st, R, jac, tv, dt, &Tl);
        cols[2] = S->scol[st->id[0]];
        nun = 3;
        srow = base + S->cspace[st->id[0]];
    } else {
        const int fixed = e->kind == ESG_EDGE_ULINE ? 0 : 1;   /* which of u,v is fixed */
        const size_t crow = base + (size_t)fixed;
        srow = base + (size_t)(1 - fixed);
        const double *T = dk + (fixed == 0 ? ESG_RV : ESG_RU);
        Tl = sqrt(dot3(T, T));
        for (int x = 0; x < 3; x++)
            tv[x] = T[x] / Tl;
        for (int v = 0; v < 2; v++) {
            const double *dT = dk + (fixed == 0 ? (v ? ESG_RVV : ESG_RUV) : (v ? ESG_RUV : ESG_RUU));
            const double tdT = dot3(tv, dT);
            for (int x = 0; x < 3; x++)
                dt[v][x] = (dT[x] - tv[x] * tdT) / Tl;
        }
        R[crow] = p->uv[2 * esg_patch_side_node(p, s, t, 0) + (size_t)fixed] - e->value;
        if (jac)
            TRIP(crow, base + (size_t)fixed, 1.0);
    }
    /* a seam between two surfaces: this side's line is the curve, the
       partner's node its projection (METHOD §9) */
    const esg_link_t *Ls = &S->link[q][s];
    const int seam = Ls->kind >= 0 && Ls->seam && Ls->owner;
    if (seam && Ls->kind == ESG_SHARE_FLOATING) {
        const size_t crow = srow == base ? base + 1 : base;
        const double keep = R[crow];
        seam_float_row(S, st, srow, tv, (const double(*)[3])dt, R, jac);
        R[crow] = keep;
        S->rscale[srow] = 1.0 / (S->h * S->h * S->h);
    } else {
        double Dv[3];
        for (int x = 0; x < 3; x++)
            Dv[x] = e->orthogonal ? ri[x] - rk[x] : wp * (rn[x] - rk[x]) - wm * (rk[x] - rp[x]);
        R[srow] = dot3(tv, Dv);
        if (jac) {
            for (int v = 0; v < 2; v++) {
                const int d = v ? ESG_RV : ESG_RU;
                if (e->orthogonal) {
                    TRIP(srow, st->col[mi] + (size_t)v, dot3(tv, ri + d));
                } else {
                    TRIP(srow, st->col[mn] + (size_t)v, wp * dot3(tv, rn + d));
                    TRIP(srow, st->col[mp] + (size_t)v, wm * dot3(tv, rp + d));
                }
            }
            const double self = e->orthogonal ? -1.0 : -(wp + wm);
            for (int v = 0; v < nun; v++) {
                double val = dot3(Dv, dt[v]);
                if (v < 2)
                    val += self * dot3(tv, dk + (v ? ESG_RV : ESG_RU));
                TRIP(srow, cols[v], val);
            }
        }
    }
    if (seam) {
        const esg_patch_t *b = S->patch[Ls->q];
        const int n = esg_patch_side_nodes(p, s);
        const size_t kb = esg_patch_side_node(b, Ls->s, Ls->rev ? n - 1 - t : t, 0);
        seam_projection(S, dk, base, S->dat[Ls->q] + 18 * kb, S->x2col[st->id[0]], R, jac);
    }
}

esg_status esg_system_eval(esg_system_t *S, double *R, esg_triplets_t *trip, esg_error_t *err)
{
    const int jac = trip != NULL;
    S->nz = 0;
    const double h = S->h, h3 = h * h * h;
    stencil_t st;
    size_t mark = 0, last = SIZE_MAX;   /* row_node: triplets since mark are node last's */
    for (size_t q = 0; q < S->np; q++) {
        const esg_patch_t *p = S->patch[q];
        const int I = p->I, J = p->J;
        for (int j = 0; j < J; j++)
            for (int i = 0; i < I; i++) {
                const size_t k = (size_t)i + (size_t)I * (size_t)j;
                const size_t id = S->nbase[q] + k;
                const unsigned cls = S->cls[id];
                if (S->row_node && jac) {
                    for (size_t t = mark; t < S->nz; t++)
                        S->row_node[S->ti[t]] = last;
                    mark = S->nz;
                    last = id;
                }
                const size_t row = S->col[id];
                if (cls == NODE_SLAVE || id < S->id_lo || id >= S->id_hi)
                    continue;
                if (cls == NODE_CORNER || cls == NODE_FROZEN) {
                    const double *c =
                        cls == NODE_CORNER ? S->corner[q][(i == I - 1) + 2 * (j == J - 1)]
                                           : S->x0 + row;
                    R[row] = p->uv[2 * k] - c[0];
                    R[row + 1] = p->uv[2 * k + 1] - c[1];
                    S->rscale[row] = S->rscale[row + 1] = 1.0 / h;
                    if (jac) {
                        TRIP(row, row, 1.0);
                        TRIP(row + 1, row + 1, 1.0);
                    }
                    continue;
                }
                gather(S, q, i, j, &st);
                if (cls == NODE_INTERIOR) {
                    interior(S, &st, R, jac);
                    S->rscale[row] = S->rscale[row + 1] = 1.0 / h3;
                } else {
                    const int s = (int)(cls - NODE_EDGE);
                    /* before: seam rows set their own scales */
                    S->rscale[row] = S->rscale[row + 1] = 1.0 / h;
                    edge_node(S, q, s, is_iside(s) ? j : i, &st, R, jac);
                    if (p->edge[s].kind == ESG_EDGE_INTERSECT) {
                        size_t c2 = S->x2col[id];
                        S->rscale[c2] = S->rscale[c2 + 1] = 1.0 / h;
                    } else if (p->edge[s].kind == ESG_EDGE_CURVE) {
                        /* foot rows have units |r_u| x length, pcurve rows
                           parameter units: both scaled to lengths */
                        const double *d = st.D[0];
                        const double lu = norm3(d + ESG_RU), lv = norm3(d + ESG_RV);
                        const int pc = p->chain[s].pcurve[p->cpiece[s][is_iside(s) ? j : i]] != NULL;
                        const size_t sc = S->scol[id], sp = row + S->cspace[id];
                        S->rscale[S->cspace[id] ? row : sc] = pc ? lu / h : 1.0 / (h * lu);
                        S->rscale[S->cspace[id] ? sc : row + 1] = pc ? lv / h : 1.0 / (h * lv);
                        S->rscale[sp] = 1.0 / h;
                    }
                }
            }
    }
    for (size_t t = mark; S->row_node && jac && t < S->nz; t++)
        S->row_node[S->ti[t]] = last;
    for (size_t r = S->rlo; r < S->rhi; r++)
        if (!isfinite(R[r]))
            return esg_error_set(err, ESG_EEVAL, "solve: residual row %zu is not finite", r);
    if (jac) {
        trip->nz = S->nz;
        trip->row = S->ti;
        trip->col = S->tj;
        trip->val = S->tx;
    }
    return ESG_OK;
}

double esg_system_scaled_norm(const esg_system_t *S, const double *R)
{
    double m = 0;
    for (size_t r = S->rlo; r < S->rhi; r++) {
        double a = fabs(R[r]) * S->rscale[r];
        if (a > m)
            m = a;
    }
    return m;
}

double esg_system_merit(const esg_system_t *S, const double *R)
{
    double s = 0;
    for (size_t r = S->rlo; r < S->rhi; r++) {
        double a = R[r] * S->rscale[r];
        s += a * a;
    }
    return s;
}

int esg_test_residual(double residual, double tol) { return residual < tol; }
