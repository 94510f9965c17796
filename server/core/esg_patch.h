/* esg_patch.h: a structured I x J grid on one surface, its edges, its
   control functions, and its transfinite initial grid (METHOD §1, §2). */
#ifndef ESG_PATCH_H
#define ESG_PATCH_H

#include "esg_curve.h"
#include "esg_surface.h"

/* The four sides of a patch, in METHOD §1 order. */
enum { ESG_IMIN = 0, ESG_IMAX = 1, ESG_JMIN = 2, ESG_JMAX = 3 };

typedef enum {
    ESG_EDGE_ULINE = 0,  /* u = value                                         */
    ESG_EDGE_VLINE = 1,  /* v = value                                         */
    ESG_EDGE_INTERSECT,  /* where the surface meets another (multi-block issue) */
    ESG_EDGE_CURVE,      /* on a curve or a chain of curves (METHOD §9)     */
} esg_edge_kind;

/* Most curves in one chain (a side made of several CAD edges). */
#define ESG_CHAIN_MAX 16

/* One side of a patch. */
typedef struct {
    esg_edge_kind kind;           /* parameter line or intersection            */
    double value;                 /* c of u = c, or d of v = d                 */
    int orthogonal;               /* 1: t.(r_2 - r_1) = 0 replaces spacing     */
    const esg_surface_t *other;   /* ESG_EDGE_INTERSECT: the other surface     */
    int collapsed;                /* 1: all the side's nodes are one point (a  */
                                  /* pole, a tip), held (METHOD §9)            */
} esg_edge_t;

/* The curves of an ESG_EDGE_CURVE side (METHOD §9). */
typedef struct {
    int ncurve;                   /* pieces of the chain, in order along the    */
                                  /* side (1..ESG_CHAIN_MAX)                    */
    const esg_curve_t *curve[ESG_CHAIN_MAX];  /* borrowed; must outlive it    */
    const esg_curve_t *pcurve[ESG_CHAIN_MAX]; /* borrowed, or NULL: (u, v) =   */
                                  /* the first two components of pcurve(t)      */
    int joint[ESG_CHAIN_MAX];     /* the 1-based node index along the side of   */
                                  /* each joint (ncurve - 1 of them), or 0 in   */
                                  /* joint[0]: placed by arc length             */
} esg_chain_t;

/* Automatic control (METHOD §4): f = 1 + C |kappa l|^a per direction. */
typedef struct {
    int enabled;         /* 0: automatic factor is 1                          */
    double C_xi, a_xi;   /* xi direction (f)                                   */
    double C_eta, a_eta; /* eta direction (g)                                  */
} esg_autoctl_t;

/* A patch: a transparent numerical container. Node (i,j), 0-based, is at
   k = i + I*j (i fastest). Arrays are owned by the patch. */
typedef struct {
    char name[64];               /* unique within a system                     */
    const esg_surface_t *surf;   /* borrowed; must outlive the patch           */
    int I, J;                    /* node counts along xi and eta (>= 3)         */
    esg_edge_t edge[4];          /* imin, imax, jmin, jmax                      */
    esg_autoctl_t autoctl;       /* automatic control settings                  */
    double *fman, *gman;         /* [I*J] manual control factors (default 1)    */
    double *f, *g;               /* [I*J] effective control = manual x auto     */
    double *uv;                  /* [2*I*J] node parameters (u,v)               */
    double *xyz;                 /* [3*I*J] node positions r(u,v)               */
    double *d18;                 /* [18*I*J] last evaluation at uv (r..rvv)     */
    double corner_guess[4][2];   /* (u,v) guesses for intersection corners:     */
                                 /* (0,0), (I-1,0), (0,J-1), (I-1,J-1); NAN (the */
                                 /* default) searches the edge or the surface    */
    int elliptic_edges;          /* initial grid: edge nodes distributed by the  */
                                 /* 1-D elliptic equation first (the thesis'     */
                                 /* robust fallback), then TFI (esg_solve does   */
                                 /* it); 0: edges straight from the corners      */
    double *uv2[4];              /* per intersection side s: [2*nodes(s)] the    */
                                 /* other surface's (u,v) at each edge node;     */
                                 /* NULL for parameter-line sides. Owned.        */
    double *d2[4];               /* [18*nodes(s)] the other surface there. Owned. */
    esg_chain_t chain[4];        /* curve sides: their curves (set with the     */
                                 /* edge kind ESG_EDGE_CURVE)                    */
    double *cs[4];               /* per curve side s: [nodes(s)] each node's    */
                                 /* curve parameter t; NULL otherwise. Owned.   */
    int *cpiece[4];              /* [nodes(s)] the chain piece holding the node */
                                 /* (-1 - k at the joint where piece k ends)     */
    double *c9[4];               /* [9*nodes(s)] the curve there (c, c', c'')    */
    double *pc9[4];              /* [9*nodes(s)] the pcurve there (or unused)    */
    double crange[4][ESG_CHAIN_MAX][2]; /* curve sides: each piece's curve      */
                                 /* parameter where the side enters and leaves it */
} esg_patch_t;

/* A new patch of I x J nodes on `surf` with all edges unset (ULINE at 0) and
   f = g = 1. Returns NULL and fills err on bad sizes or OOM. Caller owns it. */
esg_patch_t *esg_patch_new(const char *name, const esg_surface_t *surf, int I, int J,
                           esg_error_t *err);

/* Destroys *self_p and sets it to NULL; safe on NULL and twice. */
void esg_patch_destroy(esg_patch_t **self_p);

/* Set manual control in the index box [i0,i1] x [j0,j1] (0-based,
   inclusive) to `f` and `g` (later boxes override earlier ones). Values
   must be finite and > 0; the box must lie in the patch. */
esg_status esg_patch_set_control_box(esg_patch_t *self, int i0, int i1, int j0, int j1,
                                     double f, double g, esg_error_t *err);

/* Check that the edges are consistent (parameter lines: two u-lines and two
   v-lines facing each other, values inside the domain; intersection sides:
   the other surface set), find the corners (a parameter line meeting an
   intersection: 3x3 Newton; two intersections: 6x6; from corner_guess),
   place the edge nodes (parameter lines: linear in the free parameter;
   intersections: the traced curve at equal arc length) and fill the
   interior by TFI (METHOD §2). A corner that cannot be found gives
   ESG_ENOCONV naming the corner and the edges.
   Then evaluates the surface at every node (fills xyz, d18) and checks that
   no node is degenerate (|ru x rv| tiny): ESG_EDEGENERATE names the node. */
esg_status esg_patch_init_tfi(esg_patch_t *self, esg_error_t *err);

/* Re-evaluate xyz and d18 at the current uv, with the degeneracy check. */
esg_status esg_patch_evaluate(esg_patch_t *self, esg_error_t *err);
/* The same for nodes k0 .. k1-1 only (row-major index), and, when sides is
   nonzero, the other surfaces along the intersection sides: a distributed
   solve evaluates the nodes its rows read (esg_system_partition). */
esg_status esg_patch_evaluate_nodes(esg_patch_t *self, size_t k0, size_t k1, int sides,
                                    esg_error_t *err);

/* Interpolate the grid of `from` (same surface, any dims) onto `self`'s
   dims bilinearly in index space; used for warm starts after a dims change. */
esg_status esg_patch_resample(esg_patch_t *self, const esg_patch_t *from, esg_error_t *err);
/* The same without evaluating the surface (uv only; xyz and d18 are stale
   until esg_patch_evaluate): the daemon's main thread cannot call a remote
   engine, the solve's worker evaluates the warm start. */
esg_status esg_patch_resample_uv(esg_patch_t *self, const esg_patch_t *from, esg_error_t *err);

/* Nodes along side s (J for imin/imax, I for jmin/jmax), and the node
   index k of position t along side s (t increasing with j on imin/imax and
   with i on jmin/jmax), `depth` nodes in from the side. */
int esg_patch_side_nodes(const esg_patch_t *self, int s);
size_t esg_patch_side_node(const esg_patch_t *self, int s, int t, int depth);

/* Refill the interior nodes by TFI from the current edge nodes, and
   re-evaluate. */
esg_status esg_patch_fill_interior(esg_patch_t *self, esg_error_t *err);

/* Does node k lie on a collapsed side (esg_edge_t.collapsed)? */
int esg_patch_node_collapsed(const esg_patch_t *self, size_t k);

/* "imin (u = 0.1)", "jmin (the intersection with 'body')", "imax (the
   curve 'A')" into buf (n bytes); returns buf. */
const char *esg_patch_edge_desc(const esg_patch_t *p, int s, char *buf, size_t n);

/* Name of edge side s (0..3): "imin", "imax", "jmin", "jmax". */
const char *esg_edge_side_name(int s);

#endif
