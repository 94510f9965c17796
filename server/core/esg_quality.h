/* esg_quality.h: grid quality measures of one patch (METHOD §7). */
#ifndef ESG_QUALITY_H
#define ESG_QUALITY_H

#include "esg_patch.h"

/* Quality of one patch's cells; angles in degrees. */
typedef struct {
    size_t cells;            /* (I-1)(J-1)                                      */
    size_t folded;           /* cells with a corner where n.(r_xi x r_eta) has   */
                             /* the sign opposite to most cells' (or is 0): a    */
                             /* patch may run either way about the normal        */
    double area_min;         /* smallest cell area (two-triangle split)          */
    double area_max;         /* largest cell area                                */
    double orth_max;         /* max |angle between xi and eta lines - 90|        */
    double orth_rms;         /* RMS of the same over every node-cell corner      */
    double skew_max;         /* max equiangle skewness, 0 (square) .. 1          */
    double aspect_max;       /* max cell aspect ratio (longer/shorter mean side) */
    double stretch_max;      /* max ratio of adjacent cell lengths along a line  */
} esg_quality_t;

/* Measures of `p` from its xyz and the surface normals in d18. */
void esg_quality_compute(const esg_patch_t *p, esg_quality_t *q);

/* Largest node distance between two grids of the same dims; -1 when the
   dims differ. */
double esg_grid_distance(const esg_patch_t *a, const esg_patch_t *b);

/* The largest kink, in degrees, of the grid lines that cross the edge
   shared by side sa of a and side sb of b (node t of a's side is node
   n-1-t of b's when reversed): at every shared node but the two ends, the
   angle between the line arriving from a's first row in and the line
   leaving into b's (0 = a straight crossing). NAN when the edge has no
   inner node. */
double esg_quality_kink(const esg_patch_t *a, int sa, const esg_patch_t *b, int sb,
                        int reversed);

#endif
