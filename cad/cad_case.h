/* cad_case.h: a case file from a B-rep's topology (`esg-occt case`, `esg cad`).
   Every selected four-sided face becomes one patch on its own remote surface
   (both named after the face, "F3"); its sides are the face's CAD edges
   grouped at its four sharpest corners, and each side must be a parameter
   line of the face's served surface (occt_model.h). The other faces are
   skipped with a reason. Edges two gridded faces share become shared edges,
   with orientation; node counts are chosen per class of connected sides
   (opposite sides of a patch, both sides of a shared edge) from a target
   spacing or the given dims. */
#ifndef CAD_CASE_H
#define CAD_CASE_H

#include "occt_model.h"

#include <cjson/cJSON.h>

/* How joins between two faces go into the case. */
typedef enum {
    /* A seam (the default, METHOD §9): both sides stay parameter lines or
       curve sides; creases "fixed", tangent seams "floating". A join whose
       two sides are both curve sides (a seam needs a line on one side) is
       a crease's intersection, or left unshared when tangent. */
    CAD_JOINS_LINES = 0,
    /* Creases as fixed shared edges along the surfaces' intersection
       ({"intersect": other} on both sides; the tracer follows it); tangent
       seams unshared. */
    CAD_JOINS_INTERSECT = 1,
    /* No join between two faces (each patch alone; periodic seams still
       joined): every face gridded by itself. */
    CAD_JOINS_NONE = 2,
} cad_joins;

typedef struct {
    const int *faces;      /* face ids to grid (NULL: every face)                  */
    size_t nfaces;
    const int *flip;       /* face ids whose patch runs i against u (imin on the   */
    size_t nflip;          /* larger u): the index direction is the user's choice  */
    double spacing;        /* target cell size (model units); 0: see dims / default */
    int dims[2];           /* I x J for every patch (0: from spacing)              */
    int control_auto;      /* 1: "control": {"auto": {}} on every patch             */
    double tangent_deg;    /* a join whose normals differ less than this is a      */
                           /* tangent seam (default 2)                               */
    double corner_deg;     /* the four corners must turn by more than this (20)    */
    cad_joins joins;
    int periodic;          /* 1 (default): periodic seams as periodic shared edges */
                           /* (an O-grid), except on a face with a collapsed side; */
                           /* 0: the seam's two sides stay open                     */
    int collapsed;         /* 1 (default): collapsed sides as {"collapsed": true}; */
                           /* 0: faces with one are skipped                          */
    const char *name;      /* the case's name (default from the model's file name) */
} cad_case_opts_t;

void cad_case_opts_default(cad_case_opts_t *o);

/* The domain a face's surface is served on (the case's surface domains and
   esg-occt serve agree through this): the face's (u, v) bounds widened by
   CAD_EXTEND of their extent on each side, so that corner solves, point
   inversions and intersection tracing may step a little past a face's edge (OCCT evaluates its surfaces beyond the
   face: B-splines by their end spans' polynomials). The patches' edges are
   the face's own bounds. */
#define CAD_EXTEND 0.05
void cad_served_domain(const occt_face_info_t *fi, double dom[4]);

/* Build the case (*case_out) and its map (*map_out: model, sewing, faces with
   their patch, sides and CAD edges, skipped faces with reasons, joins with
   their kink, kind and whether they were shared). Both owned by the caller
   (cJSON_Delete). Returns 0, or -1 with err naming the model and the reason
   (no face gridded, inconsistent dims, a face id that does not exist). */
int cad_case_build(const occt_model_t *m, const cad_case_opts_t *o, cJSON **case_out,
                   cJSON **map_out, char err[OCCT_MSG]);

#endif
