/* esg_intersect.h: points where surfaces meet (METHOD §2): the closest point
   of a surface to a point in space, corners where a parameter line or a
   second intersection meets an intersection curve (3x3 and 6x6 Newton), and
   the initial nodes of an intersection edge (the curve traced from corner to
   corner and sampled at equal arc length). */
#ifndef ESG_INTERSECT_H
#define ESG_INTERSECT_H

#include "esg_surface.h"

/* The point of `s` closest to p. uv holds a guess on entry, or NAN in uv[0]
   to start from the best of a coarse sample of the whole domain; on return
   the foot point (inside the domain). *dist (may be NULL) is |r(uv) - p|. */
esg_status esg_surface_project(const esg_surface_t *s, const double p[3], double uv[2],
                               double *dist, esg_error_t *err);

/* Solve the dense m x m system A y = b (row-major, m <= 6; A and b are
   overwritten) by Gaussian elimination with partial pivoting; 0 on
   success, -1 if singular or the solution is not finite. */
int esg_dense_solve(int m, double *A, double *b, double *y);

/* Point inversion of n points at once (METHOD §9): uv[2k..] becomes the
   foot point of p[3k..] on `s` (Newton on the squared distance, every point
   in lockstep, so that each iteration is one batched evaluation). uv holds
   guesses on entry, or NAN in uv[2k] to start from the nearest sample of a
   33 x 33 lattice of the domain. dist[k] (dist may be NULL) is
   |r(uv_k) - p_k|. Converges to 1e-12 relative. */
esg_status esg_surface_invert(const esg_surface_t *s, size_t n, const double *p, double *uv,
                              double *dist, esg_error_t *err);

/* A corner. x = (u1, v1, u2, v2[, u3, v3]) holds the guess on entry and the
   solution on return.
   - s3 == NULL: r1(u1,v1) = r2(u2,v2) with x[fix] held (fix = 0: u1 known,
     1: v1 known): 3 equations, 3 unknowns.
   - s3 != NULL: r1 = r2 and r1 = r3, fix ignored: 6 x 6.
   ESG_ENOCONV (with the remaining distance in the message) when Newton does
   not reach |r1 - r2| (+ |r1 - r3|) <= 1e-12 (1 + |r1|). */
esg_status esg_intersect_corner(const esg_surface_t *s1, const esg_surface_t *s2,
                                const esg_surface_t *s3, int fix, double x[6],
                                esg_error_t *err);

/* Put one point x = (u1,v1,u2,v2) on the intersection curve of s1 and s2,
   in the plane through p with normal t. */
esg_status esg_intersect_point(const esg_surface_t *s1, const esg_surface_t *s2,
                               const double p[3], const double t[3], double x[4],
                               esg_error_t *err);

/* n >= 2 nodes of the intersection curve of s1 and s2 from a to b (each
   (u1,v1,u2,v2), on the curve), at equal arc length: out[4n], out[0..3] = a,
   out[4(n-1)..] = b. ESG_ENOCONV when the curve cannot be followed from a to
   b (it leaves a domain, turns away, or never arrives). */
esg_status esg_intersect_trace(const esg_surface_t *s1, const esg_surface_t *s2,
                               const double a[4], const double b[4], int n, double *out,
                               esg_error_t *err);

#endif
