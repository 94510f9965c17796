/* occt_model.h: the narrow C boundary around OpenCASCADE (occt_model.cpp,
   the only C++ in ESG). A model is a B-rep read from a .step/.stp,
   .iges/.igs or .brep file, optionally sewn, with its faces, edges and
   vertices numbered 1.. in OCCT's indexed-map order (TopExp::MapShapes of
   the sewn shape: the same file and tolerance give the same ids).

   Surfaces are served in "served" parameters: the face's own (u, v), except
   that on a face whose orientation is reversed u is negated (u' = -u, exact
   in floating point), so that r_u' x r_v is always the face's outward normal.
   Domains, pcurves and evaluations below are all in served parameters.

   Every function returns 0 on success, or -1 with `err` (OCCT_MSG bytes)
   holding a message that names the file, the face/edge and the reason.
   Nothing here throws or aborts: OCCT exceptions are caught at the
   boundary. A model is used by one thread at a time. */
#ifndef OCCT_MODEL_H
#define OCCT_MODEL_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

#define OCCT_MSG 512

typedef struct occt_model occt_model_t; /* opaque */

/* What sewing did (occt_model_open with sew_tol > 0). */
typedef struct {
    int sewn;              /* 1: BRepBuilderAPI_Sewing ran                  */
    double tolerance;      /* its tolerance (model units)                   */
    int free_before;       /* edges on exactly one face, before sewing      */
    int free_after;        /* the same after sewing (open boundaries)       */
    int shared_after;      /* edges on two faces after sewing               */
    int multiple;          /* edges on more than two faces after sewing     */
    int degenerated;       /* shapes sewing dropped as degenerated          */
} occt_sew_info_t;

/* Read the model at `path` (format from the extension, case-insensitive).
   sew_tol > 0: sew all its faces with that tolerance; 0: as read. Returns
   the model (caller owns it: occt_model_destroy) or NULL with err filled
   (missing, empty, corrupt or truncated file; no face). */
occt_model_t *occt_model_open(const char *path, double sew_tol, char err[OCCT_MSG]);

/* Frees *m and sets it to NULL; safe on NULL and twice. */
void occt_model_destroy(occt_model_t **m);

/* "step", "iges" or "brep"; the path as given (borrowed). */
const char *occt_model_format(const occt_model_t *m);
const char *occt_model_path(const occt_model_t *m);
void occt_model_sew_info(const occt_model_t *m, occt_sew_info_t *out);

/* Counts; ids run 1..count. */
int occt_model_nfaces(const occt_model_t *m);
int occt_model_nedges(const occt_model_t *m);
int occt_model_nvertices(const occt_model_t *m);

typedef struct {
    char type[32];   /* "bspline", "bezier", "plane", "cylinder", "cone", "sphere",
                        "torus", "revolution", "extrusion", "offset", "other"  */
    double dom[4];   /* served domain: the face's (u, v) bounds (umin, umax, vmin, vmax) */
    int reversed;    /* 1: the face is reversed; served u = -u                 */
    int uperiodic, vperiodic; /* the surface is periodic in served u / v       */
    int nwires;      /* wires of the face (1 + holes)                          */
    int nedges;      /* edges of the outer wire, seams counted twice           */
    double area;     /* of the face                                            */
} occt_face_info_t;

int occt_face_info(const occt_model_t *m, int face, occt_face_info_t *out, char err[OCCT_MSG]);

/* One edge of a face's outer wire, in the wire's order (BRepTools_WireExplorer:
   each edge starts where the previous one ends). */
typedef struct {
    int edge;        /* edge id                                                 */
    int forward;     /* 1: the wire runs along the edge's curve (t0 -> t1)      */
    int v0, v1;      /* vertex ids where it starts and ends, in the wire's direction */
    double t0, t1;   /* the edge's curve parameter range, t0 < t1                */
    int degenerate;  /* a collapsed edge (a pole: one point in 3-D)            */
    int seam;        /* a seam of this face (it appears twice in the wire)     */
} occt_wire_edge_t;

/* The face's outer wire: *n edges written to out (at most cap). */
int occt_face_wire(const occt_model_t *m, int face, size_t cap, occt_wire_edge_t *out,
                   size_t *n, char err[OCCT_MSG]);

typedef struct {
    int v0, v1;      /* vertex ids at the curve's start and end                 */
    double t0, t1;   /* curve parameter range                                   */
    int degenerate;  /* no 3-D curve: a collapsed edge                          */
    int nfaces;      /* faces the edge bounds (a seam counts its face once)    */
    int faces[2];    /* the first two of them                                   */
    double kink;     /* between faces[0] and faces[1]: the largest angle in degrees
                        between their outward normals at 9 points along the edge
                        (0: a tangent seam; 180: a sharp trailing edge); -1 when
                        the edge does not bound two faces                        */
} occt_edge_info_t;

int occt_edge_info(const occt_model_t *m, int edge, occt_edge_info_t *out, char err[OCCT_MSG]);
int occt_vertex_point(const occt_model_t *m, int vertex, double xyz[3], char err[OCCT_MSG]);

/* out[18 k ...] = r, ru, rv, ruu, ruv, rvv at served (uv[2k], uv[2k+1]), k < n
   (Geom_Surface::D2 with the face's location). */
int occt_face_eval(const occt_model_t *m, int face, size_t n, const double *uv, double *out,
                   char err[OCCT_MSG]);

/* out[9 k ...] = c, c', c'' of the edge's 3-D curve at t[k]. */
int occt_edge_eval(const occt_model_t *m, int edge, size_t n, const double *t, double *out,
                   char err[OCCT_MSG]);

/* The pcurve of the k-th edge of the face's outer wire (k 0-based: a seam has
   two, one per occurrence) at the edge's curve parameters t[i]:
   out[6 i ...] = (u, v), (u', v'), (u'', v'') in served parameters. */
int occt_wire_pcurve_eval(const occt_model_t *m, int face, size_t k, size_t n, const double *t,
                          double *out, char err[OCCT_MSG]);

/* OCCT's own projection (GeomAPI_ProjectPointOnSurf on the face's surface,
   polished by Newton on the same surface): for each xyz[3 i ...], dist[i] is
   the distance to the nearest point and uv[2 i ...] its served parameters. */
int occt_face_project(const occt_model_t *m, int face, size_t n, const double *xyz,
                      double *dist, double *uv, char err[OCCT_MSG]);

#ifdef __cplusplus
}
#endif

#endif
