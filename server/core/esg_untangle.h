/* esg_untangle.h: untangling a grid that the elliptic solve left folded.

   The finite-difference grid equations (METHOD §3) do not guarantee
   positive cells: on strongly non-convex patches (T4, the wavy edge) their
   converged solution can fold. This stage moves the interior nodes of such
   a patch, every edge node held where the elliptic solve put it, to the
   minimizer of

       E = sum over cells, over the cell's four corners c:
             (|a|^2 + |b|^2) / J_c  +  theta (J_c / T_c + T_c / J_c)
       J_c = s n_c . (a x b)

   a, b the cell's two sides at corner c (along xi and eta), n_c the surface
   normal at the corner's node and s = +-1 the patch's orientation. These
   are the corner Jacobians of the folded-cell count (METHOD §7), so E is
   finite exactly on the grids with no folded cell. The first term is
   Ivanenko's harmonic functional, whose Euler-Lagrange equations are
   Winslow's (the grid equations with f = g = 1); it measures shape only,
   and on its own lets a few very large cells balance many small ones. The
   second, weighted by theta (`size_weight`), holds each corner's area near
   T_c, the mean |J| over the four corners of its cell in the input
   (elliptic) grid (at least ESG_UNTANGLE_MIN_TARGET): the result keeps the
   elliptic grid's size distribution, unfolded. Both depend only on node positions and normals,
   so the minima are the same for every parameterization of the surface;
   which one is reached where there are several (T4 has) depends on the
   start and on the path, which runs in (u, v).

   From a folded grid, J is first replaced by the regularized
   chi(J) = (J + sqrt(J^2 + 4 tau^2)) / 2 > 0 and tau lowered with the
   worst corner (Garanzha and Kudryavtseva's untangling), until every
   corner is positive; then the barrier (tau = 0) is minimized: L-BFGS,
   then Newton on the analytic Hessian (esg_barrier_hessian) solved by
   UMFPACK. */
#ifndef ESG_UNTANGLE_H
#define ESG_UNTANGLE_H

#include "esg_patch.h"

/* Smallest size target, as a fraction of the mean cell area (a folded or
   collapsed corner of the input still gets a usable target). */
#define ESG_UNTANGLE_MIN_TARGET 1e-2

/* What the stage did to one patch. */
typedef struct {
    size_t folded_before;  /* folded cells of the elliptic grid                 */
    size_t folded;         /* after (folded_before when untangling failed)      */
    int rounds;            /* regularized rounds until every corner was > 0     */
    int lbfgs_its;         /* L-BFGS iterations, both phases                    */
    int newton_its;        /* Newton iterations of the barrier phase            */
    int converged;         /* the last Newton step moved no node more than      */
                           /* tol x the mean cell size                          */
    double step;           /* that step's largest node move / mean cell size    */
    double jmin;           /* smallest corner Jacobian / mean cell area         */
} esg_untangle_result_t;

/* Untangle patch p in place if it has folded cells (else only fills res).
   size_weight is theta above (>= 0; 0: Ivanenko's functional alone).
   cancel (may be NULL) is asked every 64 energy evaluations; nonzero
   stops the stage with ESG_ECANCEL and the input grid restored.
   Every edge node stays; interior nodes move. On success p holds a grid
   with no folded cell; when no untangled grid is found, p is restored to
   its input grid and res->folded == res->folded_before (not an error). A
   failing surface evaluation (other than a trial point outside the
   domain, which is only rejected) returns its error. */
esg_status esg_untangle(esg_patch_t *p, double tol, double size_weight,
                        int (*cancel)(void *ctx), void *cancel_ctx, esg_untangle_result_t *res,
                        esg_error_t *err);

/* The barrier energy of p's current grid with regularization tau (0: the
   pure barrier, +inf when a corner is <= 0), lengths scaled by the mean
   cell area `area` and orientation `sense` (+-1), and the size term
   weighted by size_weight towards the scaled corner areas J0[4 (I-1)(J-1)]
   (cell by cell, i fastest; corners 00, 10, 11, 01; NULL: no size term);
   the gradient with respect
   to every node's (u, v) into grad[2 I J] when non-NULL (edge nodes get
   0), the smallest scaled corner Jacobian into *jmin when non-NULL. For
   tests and the stage itself. */
double esg_barrier_energy(const esg_patch_t *p, double sense, double area, double tau,
                          const double *J0, double size_weight, double *grad, double *jmin);

/* The Hessian of esg_barrier_energy (same arguments) with respect to every
   node's (u, v), dense, into Hd[(2 I J)^2] (row-major; edge nodes' rows
   and columns 0): the analytic second derivatives the stage's Newton uses,
   with n_uu, n_uv, n_vv by central differences of the analytic n_u, n_v.
   For tests (small patches). */
esg_status esg_barrier_hessian(const esg_patch_t *p, double sense, double area, double tau,
                               const double *J0, double size_weight, double *Hd,
                               esg_error_t *err);

#endif
