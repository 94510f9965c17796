/* esg_seam.c: the B-rep edge kinds of the global system (METHOD §9):
   periodic sides (a patch whose opposite sides are one seam) and the
   initial projection of seams between two surfaces. The layout code in
   esg_system.c calls these; their rows are in esg_system.c's kernels. */
#include "esg_seam.h"

#include "esg_intersect.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static double dist3(const double *x, const double *y)
{
    return sqrt((x[0] - y[0]) * (x[0] - y[0]) + (x[1] - y[1]) * (x[1] - y[1]) +
                (x[2] - y[2]) * (x[2] - y[2]));
}

/* A periodic shared edge E (pa == pb, opposite sides): a patch whose
   nodes coincide in space and whose parameters differ by one constant
   vector, the period (u + 2 pi on a periodic surface, or 0 when the two
   sides are the same parameter values). */
esg_status esg_seam_check_periodic(const esg_system_t *S, const esg_shared_t *E,
                                   const char *tag, esg_error_t *err)
{
    const esg_patch_t *p = S->patch[E->pa];
    const int n = esg_patch_side_nodes(p, E->sa);
    const double tol = 1e-9 * (1 + S->h);
    double P[2] = {0, 0};
    for (int t = 0; t < n; t++) {
        const int tb = E->reversed ? n - 1 - t : t;
        const size_t ka = esg_patch_side_node(p, E->sa, t, 0);
        const size_t kb = esg_patch_side_node(p, E->sb, tb, 0);
        const double d = dist3(p->xyz + 3 * ka, p->xyz + 3 * kb);
        if (!(d <= tol))
            return esg_error_set(err, ESG_EINVAL,
                                 "solve: %s: the two halves of the periodic side do not "
                                 "coincide: node %d of %s.%s and node %d of %s.%s are %.3g "
                                 "apart",
                                 tag, t + 1, p->name, esg_edge_side_name(E->sa), tb + 1,
                                 p->name, esg_edge_side_name(E->sb), d);
        const double du = p->uv[2 * kb] - p->uv[2 * ka], dv = p->uv[2 * kb + 1] - p->uv[2 * ka + 1];
        if (t == 0) {
            P[0] = du;
            P[1] = dv;
        } else if (!(fabs(du - P[0]) + fabs(dv - P[1]) <= 1e-9 * (1 + fabs(P[0]) + fabs(P[1]))))
            return esg_error_set(err, ESG_EINVAL,
                                 "solve: %s: the parameters of the periodic side's two halves "
                                 "differ by (%.6g, %.6g) at node 1 but by (%.6g, %.6g) at node "
                                 "%d: only a constant period is supported",
                                 tag, P[0], P[1], du, dv, t + 1);
    }
    return ESG_OK;
}

/* The parameter offset of every node copy from its owner: 0 along shared
   edges of one surface, the period across a periodic side, summed along
   chains of aliases (a corner on a periodic side and a floating interface).
   Relaxation over the alias links from the owners outwards. */
esg_status esg_seam_shifts(esg_system_t *S, const esg_shared_t *sh, size_t nsh, esg_error_t *err)
{
    const size_t nn = S->nnode;
    unsigned char *known = calloc(nn ? nn : 1, 1);
    if (!known)
        return esg_error_set(err, ESG_ENOMEM, "solve: out of memory");
    for (size_t id = 0; id < nn; id++) {
        S->shift[2 * id] = S->shift[2 * id + 1] = 0;
        known[id] = S->owner[id] == id;
    }
    for (size_t pass = 0, changed = 1; changed && pass < nn + 1; pass++) {
        changed = 0;
        for (size_t e = 0; e < nsh; e++) {
            const esg_shared_t *E = &sh[e];
            if (S->link[E->pa][E->sa].cross)
                continue;
            const esg_patch_t *a = S->patch[E->pa], *b = S->patch[E->pb];
            const int n = esg_patch_side_nodes(a, E->sa);
            for (int t = 0; t < n; t++) {
                const size_t ka = esg_patch_side_node(a, E->sa, t, 0);
                const size_t kb = esg_patch_side_node(b, E->sb, E->reversed ? n - 1 - t : t, 0);
                const size_t ia = S->nbase[E->pa] + ka, ib = S->nbase[E->pb] + kb;
                if (known[ia] == known[ib])
                    continue;
                /* P = uv_b - uv_a: zero within round-off off periodic sides */
                double P[2] = {0, 0};
                if (E->pa == E->pb) {
                    P[0] = b->uv[2 * kb] - a->uv[2 * ka];
                    P[1] = b->uv[2 * kb + 1] - a->uv[2 * ka + 1];
                }
                const size_t from = known[ia] ? ia : ib, to = known[ia] ? ib : ia;
                const double sg = known[ia] ? 1.0 : -1.0;
                S->shift[2 * to] = S->shift[2 * from] + sg * P[0];
                S->shift[2 * to + 1] = S->shift[2 * from + 1] + sg * P[1];
                known[to] = 1;
                changed = 1;
            }
        }
    }
    free(known);
    return ESG_OK;
}

/* Put the partner's nodes of every seam between two surfaces on the foot
   points of the owner's (the owner's side is the curve; METHOD §9), refill
   by TFI the interior of a patch whose seam nodes moved by more than 1e-2
   of the mean cell size (a fresh TFI grid; a warm start stays), and refuse
   a seam whose sides lie on different curves, with the distance. */
esg_status esg_seam_project(esg_system_t *S, const esg_shared_t *sh, size_t nsh,
                            esg_error_t *err)
{
    unsigned char *moved = calloc(S->np, 1);
    if (!moved)
        return esg_error_set(err, ESG_ENOMEM, "solve: out of memory");
    esg_status st = ESG_OK;
    const double tol = 1e-8 * (1 + S->h);
    for (size_t e = 0; e < nsh && st == ESG_OK; e++) {
        const esg_shared_t *E = &sh[e];
        const esg_link_t *La = &S->link[E->pa][E->sa];
        if (!La->seam)
            continue;
        const int q = La->owner ? E->pa : E->pb, s = La->owner ? E->sa : E->sb;
        const esg_link_t *L = &S->link[q][s];
        const esg_patch_t *o = S->patch[q];
        esg_patch_t *b = S->patch[L->q];
        const esg_edge_t *eb = &b->edge[L->s];
        const int n = esg_patch_side_nodes(o, s);
        for (int t = 1; t < n - 1 && st == ESG_OK; t++) {
            const size_t ko = esg_patch_side_node(o, s, t, 0);
            const int tb = L->rev ? n - 1 - t : t;
            const size_t kb = esg_patch_side_node(b, L->s, tb, 0);
            double uv2[2] = {b->uv[2 * kb], b->uv[2 * kb + 1]}, d = 0, rb[18];
            const double *x = o->xyz + 3 * ko;
            if ((st = esg_surface_project(b->surf, x, uv2, &d, err)) != ESG_OK)
                break;
            double gap = d;
            if (eb->kind != ESG_EDGE_INTERSECT) {
                /* and on the partner's own line */
                double on[2] = {uv2[0], uv2[1]};
                on[eb->kind == ESG_EDGE_ULINE ? 0 : 1] = eb->value;
                if ((st = esg_surface_eval(b->surf, 1, on, rb, err)) != ESG_OK)
                    break;
                gap = fmax(gap, dist3(rb, x));
            } else {
                /* and on the partner's other surface */
                double w[2] = {NAN, NAN}, d3 = 0;
                if ((st = esg_surface_project(eb->other, x, w, &d3, err)) != ESG_OK)
                    break;
                gap = fmax(gap, d3);
            }
            if (!(gap <= tol)) {
                st = esg_error_set(err, ESG_EINVAL,
                                   "solve: shared edge %zu (%s.%s - %s.%s): the sides lie on "
                                   "different curves: node %d of %s.%s is %.3g from %s.%s",
                                   e, S->patch[E->pa]->name, esg_edge_side_name(E->sa),
                                   S->patch[E->pb]->name, esg_edge_side_name(E->sb), t + 1,
                                   o->name, esg_edge_side_name(s), gap, b->name,
                                   esg_edge_side_name(L->s));
                break;
            }
            if (dist3(b->xyz + 3 * kb, x) > 1e-2 * S->h)
                moved[L->q] = 1;
            b->uv[2 * kb] = uv2[0];
            b->uv[2 * kb + 1] = uv2[1];
            memcpy(b->xyz + 3 * kb, x, 3 * sizeof(double));
        }
    }
    for (size_t q = 0; q < S->np && st == ESG_OK; q++)
        if (moved[q])
            st = esg_patch_fill_interior(S->patch[q], err);
    free(moved);
    return st;
}
