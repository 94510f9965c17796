/* esg_session.h: a client session of the daemon and the objects named in
   it: surfaces (builtin, lattice, remote), patches, shared edges, and the
   last solve. Owned and touched by the daemon's main thread only; while a
   solve job runs, the job borrows the session's patches and surfaces and the
   session is `busy` (mutating requests are refused). */
#ifndef ESG_SESSION_H
#define ESG_SESSION_H

#include "esg_case.h"
#include "esg_lattice.h"
#include "esg_pool.h"
#include "esg_solve.h"

#include <cjson/cJSON.h>

typedef enum { ESG_KIND_BUILTIN = 0, ESG_KIND_LATTICE, ESG_KIND_REMOTE } esg_surf_kind;

/* A named surface. */
typedef struct {
    char name[ESG_NAME_MAX + 1];
    esg_surf_kind kind;
    esg_surface_t *surf;        /* owned; NULL while a lattice is uncommitted   */
    esg_lattice_t *lat;         /* owned lattice builder until commit            */
    size_t nu, nv;              /* lattice nodes along u and v                   */
    cJSON *def;                 /* owned: the definition as accepted (builtin,   */
                                /* remote; lattice: name, kind), for --state-dir */
    unsigned char route[ESG_ADDR_MAX]; /* remote: the engine connection's address */
    size_t route_len;
} esg_surf_obj_t;

/* A named curve (builtin or lattice; METHOD §9). */
typedef struct {
    char name[ESG_NAME_MAX + 1];
    esg_curve_t *curve;         /* owned                                         */
    cJSON *def;                 /* owned: the definition as accepted             */
    int remote;                 /* evaluated by an engine (curve.eval)           */
} esg_curve_obj_t;

/* A named patch. */
typedef struct {
    char name[ESG_NAME_MAX + 1];
    esg_patch_t *patch;         /* owned                                         */
    cJSON *def;                 /* owned: the definition (for patch.update)      */
    int warm;                   /* uv holds a grid to start from instead of TFI  */
    int solved;                 /* the grid is the result of a converged solve   */
    esg_patch_t *prev;          /* owned or NULL: the last converged grid, kept  */
                                /* while `patch` is updated but not solved yet   */
                                /* (same surface and edges; grid.get serves it)  */
} esg_patch_obj_t;

/* A shared edge, by patch name. */
typedef struct {
    char a[ESG_NAME_MAX + 1], b[ESG_NAME_MAX + 1];
    int sa, sb;                 /* sides ESG_IMIN..ESG_JMAX                      */
    int reversed;               /* node k of a is node n-1-k of b                */
    double wa, wb;              /* weights, wa + wb = 1                          */
    esg_share_kind kind;        /* fixed or floating                             */
} esg_edge_obj_t;

struct esg_job;

typedef struct esg_session {
    char id[24];                /* "s<number>"                                   */
    char token[40];             /* 32 hex digits from /dev/urandom               */
    char owner[41];             /* CURVE key that opened it ("" without CURVE):  */
                                /* only that key may resume it                   */
    esg_surf_obj_t *surf;       /* [nsurf] owned                                 */
    size_t nsurf, capsurf;
    esg_curve_obj_t *curve;     /* [ncurve] owned                                */
    size_t ncurve, capcurve;
    esg_patch_obj_t *patch;     /* [npatch] owned                                */
    size_t npatch, cappatch;
    esg_edge_obj_t *edge;       /* [nedge] owned                                 */
    size_t nedge, capedge;
    struct esg_job *job;        /* the queued or running solve, or NULL          */
    esg_solve_result_t last;    /* owned: the last finished solve                */
    int has_last;               /* `last` is set                                 */
    double t_created, t_used;   /* esg_rpc_now() stamps                          */
    unsigned long solves;       /* solves finished                               */
    unsigned long serial;       /* the number in id                              */
} esg_session_t;

/* A session with a given id serial and token (restored from --state-dir);
   NULL on OOM or a token that is not 32 hex digits. Caller owns it. */
esg_session_t *esg_session_restore(unsigned long serial, const char *token);

/* A new empty session with id "s<serial>" and a fresh random token. NULL
   on OOM or when no randomness is available. Caller owns it. */
esg_session_t *esg_session_new(unsigned long serial);
void esg_session_destroy(esg_session_t **self_p);

/* A deep copy of p (grid, control, intersection parameters), on the same
   borrowed surfaces. NULL on OOM. Caller owns it. */
esg_patch_t *esg_patch_clone(const esg_patch_t *p);

/* Index of the named object, or -1. */
long esg_session_find_surface(const esg_session_t *self, const char *name);
long esg_session_find_patch(const esg_session_t *self, const char *name);
long esg_session_find_curve(const esg_session_t *self, const char *name);

/* Append an object (copied; the session takes ownership of its pointers).
   Return 0, or -1 on OOM (nothing taken). */
int esg_session_add_surface(esg_session_t *self, const esg_surf_obj_t *obj);
int esg_session_add_patch(esg_session_t *self, const esg_patch_obj_t *obj);
int esg_session_add_curve(esg_session_t *self, const esg_curve_obj_t *obj);

/* The session's curve `name` (for esg_patch_from_json_curves), or NULL;
   ctx is the session. */
const esg_curve_t *esg_session_lookup_curve(void *ctx, const char *name);
int esg_session_add_edge(esg_session_t *self, const esg_edge_obj_t *obj);

/* Remove and free object k. */
void esg_session_remove_surface(esg_session_t *self, size_t k);
void esg_session_remove_patch(esg_session_t *self, size_t k);

/* Name of a patch that uses surface `s` (as its surface or an intersection
   edge's), or NULL. */
const char *esg_session_surface_user(const esg_session_t *self, const esg_surface_t *s);

/* Nodes in every patch. */
size_t esg_session_nodes(const esg_session_t *self);

/* Constant-time token comparison: 1 when equal. */
int esg_session_token_ok(const esg_session_t *self, const char *token);


#endif
