/* esg_seam.c: the B-rep edge kinds of the global system (METHOD §9):
   periodic sides (a patch whose opposite sides are one seam) and collapsed
   sides (all nodes of a side one point). The layout code in esg_system.c
   calls these; the unknowns stay one (u,v) block per owner node. */
#include "esg_seam.h"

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
