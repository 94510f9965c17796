/* esg_system_impl.h: the global system's layout, private to the solver's
   translation units (esg_system.c, esg_newton.c). */
#ifndef ESG_SYSTEM_IMPL_H
#define ESG_SYSTEM_IMPL_H

#include "esg_solve.h"

/* What a node contributes to the system. Every node of every patch has an
   id (nbase[q] + k); nodes that coincide on a shared edge of one surface
   share their (u,v) columns, and one copy, the owner, carries the rows. */
enum {
    NODE_SLAVE = 0,     /* another copy carries the rows                     */
    NODE_INTERIOR = 1,  /* Thomas-Middlecoff stencil (maybe across floating   */
                        /* interfaces)                                        */
    NODE_CORNER = 2,    /* fixed                                              */
    NODE_FROZEN = 3,    /* held at its start: an interior node of the         */
                        /* edges-only solve, a node of a collapsed side       */
    NODE_EDGE = 4,      /* NODE_EDGE + s: sliding on side s                   */
};

/* How one side of a patch is shared. */
typedef struct {
    int kind;           /* -1 not shared, else esg_share_kind                 */
    int q, s, rev;      /* partner patch, side, reversed                      */
    double w_self, w_other; /* weights of this side's and the partner's control */
    int cross;          /* the partner lies on another surface                */
    int owner;          /* this side carries the rows of the shared nodes     */
    int periodic;       /* the partner is this patch's opposite side (O-grid)  */
    int seam;           /* across surfaces, not their mutual intersection: the */
                        /* owner's side (a parameter line) is the curve, the   */
                        /* partner's node its projection (METHOD §9)          */
} esg_link_t;

struct esg_system {
    esg_solve_opts_t opt;     /* copy of the options                               */
    size_t np;                /* patches                                           */
    esg_patch_t **patch;      /* [np], borrowed                                    */
    size_t *nbase;            /* [np+1] first node id of each patch                 */
    size_t nnode;             /* node ids                                          */
    size_t *col;              /* [nnode] first of the node's (u,v) columns         */
    size_t *x2col;            /* [nnode] first column of the other surface's (u,v) */
                              /* on an intersection edge, or SIZE_MAX             */
    size_t *scol;             /* [nnode] the curve parameter column of a sliding   */
                              /* node on a curve side (METHOD §9), or SIZE_MAX      */
    unsigned char *cspace;    /* [nnode] curve nodes: the spacing equation is row   */
                              /* u (0) or v (1), the (u|v) edge row then row t, so  */
                              /* that every row has a diagonal (Krylov, ILU)        */
    size_t *owner;            /* [nnode] id of the copy that carries the rows      */
    double *shift;            /* [2 nnode] a copy's (u,v) minus its owner's: the   */
                              /* period across a periodic side, else 0 (esg_seam.c) */
    unsigned char *cls;       /* [nnode] NODE_*                                    */
    esg_link_t (*link)[4];    /* [np][4] shared sides                              */
    size_t n;                 /* unknowns (= equations)                            */
    double *lo, *hi;          /* [n] parameter domain of each unknown              */
    double *x0;               /* [n] initial unknowns (frozen nodes keep them)     */
    const double **dat;       /* [np] per-node 18-double stencil data in use       */
    double **own_dat;         /* [np] parametric-space substitutes, owned (or NULL) */
    double (*corner)[4][2];   /* [np] fixed corner parameters (0,0),(I-1,0),(0,J-1),(I-1,J-1) */
    double h;                 /* mean cell size of the initial grid                */
    double *rscale;           /* [n] row scale of the scaled residual              */
    int32_t *ti, *tj;         /* triplet rows and columns, owned                   */
    double *tx;               /* triplet values                                    */
    size_t nz, cap;           /* triplets used and allocated                       */
    size_t *blk;              /* [2 nblk] (u1 column, u2 column) of every node with */
    size_t nblk;              /* four unknowns: esg_system_blocks                  */
    /* one process's part (esg_system_partition; the whole system by default) */
    size_t id_lo, id_hi;      /* node ids whose rows this process evaluates         */
    size_t rlo, rhi;          /* their rows (contiguous: unknowns are numbered by   */
                              /* node, order_by_node)                               */
    int by_node;              /* the unknowns are numbered node by node             */
    int part;                 /* a proper part: geometry only where `need` says     */
    unsigned char *need;      /* [nnode] node read by this part's rows (owned or    */
                              /* ghost): its geometry is evaluated                  */
    size_t nneed;             /* nodes marked in need                               */
    unsigned char *nrow;      /* [nnode] rows each node's residual writes (by_node) */
    size_t *row_node;         /* [n] while numbering: the node writing each row     */
};

/* Patch q's node parameters (u, v) [2 I J] for the unknowns x (as
   esg_system_set_x writes them, without evaluating anything). */
void esg_system_patch_uv(const esg_system_t *S, size_t q, const double *x, double *uv);

#endif
