/* esg_plot.h: pictures of a grid with cairo: an orthographic view from an
   azimuth and elevation, or the (u,v) parameter plane, cells shaded by a
   per-node scalar with a colour bar, grid lines on top; PNG and SVG. */
#ifndef ESG_PLOT_H
#define ESG_PLOT_H

#include "esg_error.h"

#include <stddef.h>

/* What colours the cells. */
typedef enum {
    ESG_PLOT_COLOR_NONE = 0, /* plain light grey cells, no colour bar          */
    ESG_PLOT_COLOR_FG,       /* f + g (METHOD §4) at the nodes                  */
    ESG_PLOT_COLOR_QUALITY,  /* |angle between xi and eta lines - 90| in       */
                             /* degrees at each node (METHOD §7's orthogonality) */
    ESG_PLOT_COLOR_BLOCK,    /* one colour per block, a legend of their names  */
} esg_plot_color;

/* Options of one picture. esg_plot_opts_default fills the defaults. */
typedef struct {
    int width, height;    /* pixels (PNG) or points (SVG), 16..16384           */
    double az, el;        /* view direction in degrees: the eye is at          */
                          /* (cos el cos az, cos el sin az, sin el) x infinity  */
    esg_plot_color color; /* cell shading; f + g that is the same everywhere   */
                          /* is shaded by block (several blocks) or quality,   */
                          /* and the legend says so                            */
    int uv;               /* 1: draw the (u,v) parameter plane instead of xyz  */
    int auto_view;        /* 1: az, el chosen by esg_plot_auto_view            */
    const char *title;    /* drawn on top; NULL: none (borrowed)               */
    int axes;             /* 1: an x, y, z triad (u, v ticks in uv mode)        */
} esg_plot_opts_t;

/* width 1200, height 900, az -60, el 30, auto_view 1, color FG, uv 0,
   title NULL, axes 1. */
void esg_plot_opts_default(esg_plot_opts_t *o);

/* One block (patch) to draw; every array is borrowed, node (i,j) at
   k = i + I*j. */
typedef struct {
    const char *name;     /* for messages; may be NULL                         */
    int I, J;             /* node counts, >= 2                                 */
    const double *xyz;    /* [3*I*J] positions                                 */
    const double *uv;     /* [2*I*J] parameters, or NULL                       */
    const double *f, *g;  /* [I*J] control functions, or NULL                  */
} esg_plot_block_t;

/* Draw blocks b[0..nb-1] into `png` and/or `svg` (either may be NULL, not
   both). Checks everything first: ESG_EINVAL names the option or block at
   fault (bad size, non-finite angle or coordinate, uv mode without uv,
   f + g without f or g); ESG_EIO names a file cairo could not write;
   ESG_ENOMEM. Cells are painted far to near (painter's algorithm) with
   their outlines, so nearer cells hide the lines behind them. When cells
   would be smaller than about 4 pixels only every k-th grid line is drawn
   (the boundary always is). Grid lines are black; cell colours (a
   cool-to-warm map) and the background (white) never are. */
esg_status esg_plot_render(const esg_plot_block_t *b, size_t nb, const esg_plot_opts_t *o,
                           const char *png, const char *svg, esg_error_t *err);

/* How much of each block a view shows: the blocks are rasterized (depth
   buffered, 160 x 120) and frac[q] (when not NULL) is the share of block q's
   pixels in front, over `ref[q]` pixels (NULL: its own unoccluded pixels in
   this view). Returns the smallest share, 0 when a block hides entirely. */
double esg_plot_visible(const esg_plot_block_t *b, size_t nb, double az, double el,
                        const double *ref, double *frac);

/* The view that shows every block best: over azimuths every 30 degrees and
   elevations -60..75, the one whose least visible block shows the largest
   share of its largest footprint over all views (ties: nearest to -60, 30).
   *min_share gets that share. ESG_EINVAL for no block; ESG_ENOMEM. */
esg_status esg_plot_auto_view(const esg_plot_block_t *b, size_t nb, double *az, double *el,
                              double *min_share, esg_error_t *err);

/* The shading actually used for `o` (f + g that is the same at every node
   becomes BLOCK for several blocks, QUALITY for one). */
esg_plot_color esg_plot_effective_color(const esg_plot_block_t *b, size_t nb,
                                        const esg_plot_opts_t *o);

/* The grid of an `esgd run --out DIR` folder; owns its arrays. */
typedef struct {
    size_t nb;              /* blocks                                          */
    esg_plot_block_t *b;    /* [nb]; arrays point into the storage below        */
    int *dims;              /* [2*nb] (I,J) as read from grid.xyz               */
    double *xyz;            /* all blocks' positions, block after block         */
    double *extra;          /* u,v,f,g storage (NULL if no .vts was usable)     */
    char (*names)[64];      /* [nb] block names from grid.vtm (or "block<b>")   */
} esg_plot_grid_t;

/* Read DIR/grid.xyz (Plot3D, binary or ASCII, via esg_read_plot3d) and, if
   DIR/grid.vtm lists one .vts per block with the same dims, the u, v, f, g
   point arrays of those files. A missing or unusable .vtm is no error:
   those arrays are then NULL. ESG_EIO / ESG_EINVAL name the file at fault.
   On failure *g is zeroed. Free with esg_plot_grid_free. */
esg_status esg_plot_load_dir(const char *dir, esg_plot_grid_t *g, esg_error_t *err);

/* Frees what esg_plot_load_dir allocated and zeroes *g; safe twice. */
void esg_plot_grid_free(esg_plot_grid_t *g);

/* `esg plot OUTDIR --png F.png [--svg F.svg] [--az A] [--el E]
   [--color f+g|quality|none] [--uv] [--size WxH]`; argv[0] is the command
   name. Returns 0 on success, 1 when the folder cannot be read or the
   picture not written, 2 on a usage error (message on stderr). */
int esg_plot_main(int argc, char **argv);

#endif
