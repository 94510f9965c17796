/* esg_plot.c: grid pictures with cairo (view, shading, colour bar) and the
   loader of an `esgd run` output folder. */
#include "esg_plot.h"

#include "esg_file.h"
#include "esg_writer.h"

#include <cairo-svg.h>
#include <cairo.h>
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#define ESG_PLOT_VTM_MAX ((size_t)64 << 20) /* bytes of a grid.vtm (a list of files) */

#define DEG (3.14159265358979323846 / 180.0)

void esg_plot_opts_default(esg_plot_opts_t *o)
{
    o->width = 1200;
    o->height = 900;
    o->az = -60.0;
    o->el = 30.0;
    o->color = ESG_PLOT_COLOR_FG;
    o->uv = 0;
    o->auto_view = 1;
    o->title = NULL;
    o->axes = 1;
}

/* ------------------------------------------------------------------ */
/* Colours                                                             */

/* Moreland's cool-to-warm map: every stop has a channel >= 180/255, so no
   cell colour is mistaken for a grid line (black). */
static const double cmap[9][3] = {
    {59, 76, 192},   {98, 130, 234}, {141, 176, 254}, {184, 208, 249}, {221, 221, 221},
    {245, 196, 173}, {244, 154, 123}, {222, 96, 77},   {180, 4, 38},
};

/* rgb of t in [0,1] */
static void colour_of(double t, double rgb[3])
{
    t = t < 0 ? 0 : t > 1 ? 1 : t;
    double x = t * 8.0;
    int k = (int)x;
    if (k >= 8)
        k = 7;
    double w = x - k;
    for (int c = 0; c < 3; c++)
        rgb[c] = ((1 - w) * cmap[k][c] + w * cmap[k + 1][c]) / 255.0;
}

/* Block colours (ColorBrewer's Set3): light, so that grid lines stay the
   darkest thing drawn, and told apart side by side. */
static const double block_rgb[12][3] = {
    {141, 211, 199}, {255, 237, 111}, {190, 186, 218}, {251, 128, 114},
    {128, 177, 211}, {253, 180, 98},  {179, 222, 105}, {252, 205, 229},
    {217, 217, 217}, {188, 128, 189}, {204, 235, 197}, {255, 255, 179},
};

static void block_colour(size_t q, double rgb[3])
{
    for (int c = 0; c < 3; c++)
        rgb[c] = block_rgb[q % 12][c] / 255.0;
}

/* ------------------------------------------------------------------ */
/* Scalars                                                             */

/* |angle(r_xi, r_eta) - 90| in degrees at node (i,j), differences central
   inside and one-sided on the boundary. */
static double ortho_dev(const double *xyz, int I, int J, int i, int j)
{
    int i0 = i > 0 ? i - 1 : i, i1 = i < I - 1 ? i + 1 : i;
    int j0 = j > 0 ? j - 1 : j, j1 = j < J - 1 ? j + 1 : j;
    double a[3], b[3];
    for (int c = 0; c < 3; c++) {
        a[c] = xyz[3 * (size_t)(i1 + I * j) + c] - xyz[3 * (size_t)(i0 + I * j) + c];
        b[c] = xyz[3 * (size_t)(i + I * j1) + c] - xyz[3 * (size_t)(i + I * j0) + c];
    }
    double ab = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    double na = sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
    double nb = sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2]);
    if (na == 0 || nb == 0)
        return 90.0;
    double c = ab / (na * nb);
    c = c > 1 ? 1 : c < -1 ? -1 : c;
    return fabs(acos(c) / DEG - 90.0);
}

static double node_scalar(const esg_plot_block_t *b, esg_plot_color col, int i, int j)
{
    size_t k = (size_t)i + (size_t)b->I * (size_t)j;
    if (col == ESG_PLOT_COLOR_FG)
        return b->f[k] + b->g[k];
    if (col == ESG_PLOT_COLOR_QUALITY)
        return ortho_dev(b->xyz, b->I, b->J, i, j);
    return 0.0;
}

/* ------------------------------------------------------------------ */
/* Drawing                                                             */

typedef struct {
    float depth;   /* mean depth of the 4 corners (larger is nearer)      */
    int block, i, j;
} cell_t;

static int cell_cmp(const void *pa, const void *pb)
{
    const cell_t *a = pa, *b = pb;
    return (a->depth > b->depth) - (a->depth < b->depth);
}

typedef struct {
    const esg_plot_block_t *b;
    size_t nb;
    const esg_plot_opts_t *o;
    double *sx, *sy;    /* per block offset: screen x, y of every node      */
    double *s;          /* per node scalar                                  */
    size_t *off;        /* [nb] node offset of each block                   */
    cell_t *cells;      /* painter's order                                  */
    size_t ncell;
    double smin, smax;  /* colour range                                     */
    int stride;         /* draw every stride-th grid line                    */
    double lw;          /* line width                                       */
    double cx, cy, scale;   /* screen = (data - centre) * scale (y flipped)  */
    double d0[2], d1[2];    /* data extent in screen axes (uv: u, v)          */
    const char *note;   /* why the shading is not the one asked, or NULL     */
} scene_t;

static void scene_free(scene_t *sc)
{
    free(sc->sx);
    free(sc->sy);
    free(sc->s);
    free(sc->off);
    free(sc->cells);
}

static esg_status check_args(const esg_plot_block_t *b, size_t nb, const esg_plot_opts_t *o,
                             const char *png, const char *svg, esg_error_t *err)
{
    if (!png && !svg)
        return esg_error_set(err, ESG_EINVAL, "plot: no output file (png or svg)");
    if (o->width < 16 || o->width > 16384 || o->height < 16 || o->height > 16384)
        return esg_error_set(err, ESG_EINVAL, "plot: size %d x %d outside 16..16384", o->width,
                             o->height);
    if (!isfinite(o->az) || !isfinite(o->el))
        return esg_error_set(err, ESG_EINVAL, "plot: azimuth and elevation must be finite");
    if (o->color < ESG_PLOT_COLOR_NONE || o->color > ESG_PLOT_COLOR_BLOCK)
        return esg_error_set(err, ESG_EINVAL, "plot: unknown colour mode %d", (int)o->color);
    if (nb == 0 || !b)
        return esg_error_set(err, ESG_EINVAL, "plot: no blocks");
    for (size_t q = 0; q < nb; q++) {
        const char *nm = b[q].name ? b[q].name : "";
        if (b[q].I < 2 || b[q].J < 2 || !b[q].xyz)
            return esg_error_set(err, ESG_EINVAL, "plot: block %zu '%s': no grid or dims < 2", q,
                                 nm);
        if ((double)b[q].I * b[q].J > 1e8)
            return esg_error_set(err, ESG_ELIMIT, "plot: block %zu '%s': %d x %d nodes", q, nm,
                                 b[q].I, b[q].J);
        if (o->uv && !b[q].uv)
            return esg_error_set(err, ESG_EINVAL, "plot: block %zu '%s': no (u,v) to plot", q,
                                 nm);
        if (o->color == ESG_PLOT_COLOR_FG && (!b[q].f || !b[q].g))
            return esg_error_set(err, ESG_EINVAL, "plot: block %zu '%s': no f, g to colour by",
                                 q, nm);
        size_t n = (size_t)b[q].I * (size_t)b[q].J;
        for (size_t k = 0; k < n; k++) {
            int bad = !isfinite(b[q].xyz[3 * k]) || !isfinite(b[q].xyz[3 * k + 1]) ||
                      !isfinite(b[q].xyz[3 * k + 2]);
            if (o->uv)
                bad |= !isfinite(b[q].uv[2 * k]) || !isfinite(b[q].uv[2 * k + 1]);
            if (o->color == ESG_PLOT_COLOR_FG)
                bad |= !isfinite(b[q].f[k]) || !isfinite(b[q].g[k]);
            if (bad)
                return esg_error_set(err, ESG_EINVAL, "plot: block %zu '%s': node %zu is not "
                                     "finite", q, nm, k);
        }
    }
    return ESG_OK;
}

/* Project every node, work out the scalar range and the painter's order. */
static esg_status scene_build(scene_t *sc, double plot_w, double plot_h, esg_error_t *err)
{
    const esg_plot_opts_t *o = sc->o;
    size_t nn = 0, nc = 0;
    sc->off = malloc(sc->nb * sizeof *sc->off);
    if (!sc->off)
        return esg_error_set(err, ESG_ENOMEM, "plot: out of memory");
    for (size_t q = 0; q < sc->nb; q++) {
        sc->off[q] = nn;
        nn += (size_t)sc->b[q].I * (size_t)sc->b[q].J;
        nc += (size_t)(sc->b[q].I - 1) * (size_t)(sc->b[q].J - 1);
    }
    sc->sx = malloc(nn * sizeof *sc->sx);
    sc->sy = malloc(nn * sizeof *sc->sy);
    sc->s = malloc(nn * sizeof *sc->s);
    sc->cells = malloc(nc * sizeof *sc->cells);
    double *depth = malloc(nn * sizeof *depth);
    if (!sc->sx || !sc->sy || !sc->s || !sc->cells || !depth) {
        free(depth);
        return esg_error_set(err, ESG_ENOMEM, "plot: out of memory");
    }
    double ca = cos(o->az * DEG), sa = sin(o->az * DEG), ce = cos(o->el * DEG),
           se = sin(o->el * DEG);
    /* eye direction d, screen right = z x d / |.|, up = d x right */
    double d[3] = {ce * ca, ce * sa, se}, rt[3] = {-sa, ca, 0}, up[3] = {-se * ca, -se * sa, ce};
    sc->smin = INFINITY;
    sc->smax = -INFINITY;
    for (size_t q = 0; q < sc->nb; q++) {
        const esg_plot_block_t *b = &sc->b[q];
        for (int j = 0; j < b->J; j++)
            for (int i = 0; i < b->I; i++) {
                size_t k = (size_t)i + (size_t)b->I * (size_t)j, m = sc->off[q] + k;
                const double *p = &b->xyz[3 * k];
                if (o->uv) {
                    sc->sx[m] = b->uv[2 * k];
                    sc->sy[m] = b->uv[2 * k + 1];
                    depth[m] = 0;
                } else {
                    sc->sx[m] = p[0] * rt[0] + p[1] * rt[1] + p[2] * rt[2];
                    sc->sy[m] = p[0] * up[0] + p[1] * up[1] + p[2] * up[2];
                    depth[m] = p[0] * d[0] + p[1] * d[1] + p[2] * d[2];
                }
                sc->s[m] = node_scalar(b, o->color, i, j);
                sc->smin = fmin(sc->smin, sc->s[m]);
                sc->smax = fmax(sc->smax, sc->s[m]);
            }
    }
    /* fit the picture into plot_w x plot_h, aspect kept, y up */
    double x0 = INFINITY, x1 = -INFINITY, y0 = INFINITY, y1 = -INFINITY;
    for (size_t m = 0; m < nn; m++) {
        x0 = fmin(x0, sc->sx[m]);
        x1 = fmax(x1, sc->sx[m]);
        y0 = fmin(y0, sc->sy[m]);
        y1 = fmax(y1, sc->sy[m]);
    }
    double ext = fmax(x1 - x0, y1 - y0);
    if (!(ext > 0) || !isfinite(ext))
        ext = 1.0;
    double scale = fmin(plot_w / fmax(x1 - x0, ext * 1e-9), plot_h / fmax(y1 - y0, ext * 1e-9));
    if (!isfinite(scale) || scale <= 0)
        scale = 1.0;
    double cx = 0.5 * (x0 + x1), cy = 0.5 * (y0 + y1);
    sc->cx = cx, sc->cy = cy, sc->scale = scale;
    sc->d0[0] = x0, sc->d0[1] = y0, sc->d1[0] = x1, sc->d1[1] = y1;
    for (size_t m = 0; m < nn; m++) {
        sc->sx[m] = (sc->sx[m] - cx) * scale;
        sc->sy[m] = -(sc->sy[m] - cy) * scale;
    }
    /* cells far to near; mean projected cell size decides the line stride */
    double size_sum = 0;
    sc->ncell = 0;
    for (size_t q = 0; q < sc->nb; q++) {
        const esg_plot_block_t *b = &sc->b[q];
        for (int j = 0; j + 1 < b->J; j++)
            for (int i = 0; i + 1 < b->I; i++) {
                size_t m = sc->off[q] + (size_t)i + (size_t)b->I * (size_t)j;
                size_t m1 = m + 1, m2 = m + (size_t)b->I, m3 = m2 + 1;
                cell_t *c = &sc->cells[sc->ncell++];
                c->depth = (float)(0.25 * (depth[m] + depth[m1] + depth[m2] + depth[m3]));
                c->block = (int)q;
                c->i = i;
                c->j = j;
                size_sum += sqrt(fabs((sc->sx[m3] - sc->sx[m]) * (sc->sy[m2] - sc->sy[m1]) -
                                      (sc->sy[m3] - sc->sy[m]) * (sc->sx[m2] - sc->sx[m1])) /
                                 2.0);
            }
    }
    free(depth);
    if (!o->uv)
        qsort(sc->cells, sc->ncell, sizeof *sc->cells, cell_cmp);
    double mean = sc->ncell ? size_sum / (double)sc->ncell : 0;
    sc->lw = fmax(1.0, fmin(plot_w, plot_h) / 700.0);
    sc->stride = 1;
    while (sc->stride < 1024 && mean * sc->stride < 4.0 * sc->lw)
        sc->stride *= 2;
    if (!(sc->smax > sc->smin)) { /* a constant: put it mid-map */
        double c = isfinite(sc->smin) ? sc->smin : 0.0;
        double h = fmax(fabs(c) * 0.05, 0.5);
        sc->smin = c - h;
        sc->smax = c + h;
    }
    return ESG_OK;
}

static void draw_text(cairo_t *cr, double x, double y, const char *s, double size, int right)
{
    cairo_set_font_size(cr, size);
    cairo_text_extents_t te;
    cairo_text_extents(cr, s, &te);
    cairo_move_to(cr, right ? x - te.x_advance : x, y);
    cairo_show_text(cr, s);
}

static void view_axes(double az, double el, double rt[3], double up[3], double d[3]);

/* The axes: in 3-D a triad of x (red), y (green), z (blue) as the view
   turns them, bottom left; in the (u,v) plane the u and v ranges along the
   bottom and left of the data. */
static void draw_axes(cairo_t *cr, const scene_t *sc, double W, double H, double plot_w,
                      double plot_h, double margin, double font)
{
    const esg_plot_opts_t *o = sc->o;
    char buf[64];
    cairo_set_line_width(cr, fmax(3.0, sc->lw * 2.5));
    if (o->uv) {
        double ox = margin + 0.5 * plot_w, oy = margin + 0.5 * plot_h;
        double xl = ox + (sc->d0[0] - sc->cx) * sc->scale, xr = ox + (sc->d1[0] - sc->cx) * sc->scale;
        double yb = oy - (sc->d0[1] - sc->cy) * sc->scale, yt = oy - (sc->d1[1] - sc->cy) * sc->scale;
        cairo_set_source_rgb(cr, 0, 0, 0);
        cairo_move_to(cr, xl, yb + 0.4 * font);
        cairo_line_to(cr, xr, yb + 0.4 * font);
        cairo_move_to(cr, xl - 0.4 * font, yb);
        cairo_line_to(cr, xl - 0.4 * font, yt);
        cairo_stroke(cr);
        snprintf(buf, sizeof buf, "u = %.4g", sc->d0[0]);
        draw_text(cr, xl, yb + 1.25 * font, buf, 0.75 * font, 0);
        snprintf(buf, sizeof buf, "%.4g", sc->d1[0]);
        draw_text(cr, xr, yb + 1.25 * font, buf, 0.75 * font, 1);
        snprintf(buf, sizeof buf, "v = %.4g", sc->d0[1]);
        draw_text(cr, xl - 0.6 * font, yb, buf, 0.8 * font, 1);
        snprintf(buf, sizeof buf, "%.4g", sc->d1[1]);
        draw_text(cr, xl - 0.6 * font, yt + 0.8 * font, buf, 0.8 * font, 1);
        return;
    }
    double rt[3], up[3], d[3];
    view_axes(o->az, o->el, rt, up, d);
    double L = 0.07 * fmin(W, H), ox = margin + 0.6 * L, oy = H - margin - 0.6 * L;
    static const double col[3][3] = {{0.85, 0, 0}, {0, 0.6, 0}, {0, 0, 0.85}};
    static const char *const name[3] = {"x", "y", "z"};
    (void)plot_w;
    /* a light backing, so that the triad reads over the cells */
    cairo_set_source_rgba(cr, 1, 1, 1, 0.75);
    cairo_arc(cr, ox, oy, 1.35 * L, 0, 2 * 3.14159265358979323846);
    cairo_fill(cr);
    for (int a = 0; a < 3; a++) {
        double dx = rt[a] * L, dy = -up[a] * L;
        cairo_set_source_rgb(cr, col[a][0], col[a][1], col[a][2]);
        cairo_move_to(cr, ox, oy);
        cairo_line_to(cr, ox + dx, oy + dy);
        cairo_stroke(cr);
        draw_text(cr, ox + 1.2 * dx - 0.3 * font, oy + 1.2 * dy + 0.3 * font, name[a], font, 0);
    }
}

static void draw(cairo_t *cr, const scene_t *sc, double W, double H, double plot_w,
                 double plot_h, double margin)
{
    const esg_plot_opts_t *o = sc->o;
    cairo_set_source_rgb(cr, 1, 1, 1);
    cairo_paint(cr);
    cairo_select_font_face(cr, "sans-serif", CAIRO_FONT_SLANT_NORMAL, CAIRO_FONT_WEIGHT_NORMAL);
    double font = fmax(9.0, fmin(W, H) / 45.0);
    double ox = margin + 0.5 * plot_w, oy = margin + 0.5 * plot_h;
    cairo_set_line_join(cr, CAIRO_LINE_JOIN_ROUND);
    cairo_set_line_cap(cr, CAIRO_LINE_CAP_ROUND);
    cairo_set_line_width(cr, sc->lw);
    int k = sc->stride;
    for (size_t c = 0; c < sc->ncell; c++) {
        const cell_t *ce = &sc->cells[c];
        const esg_plot_block_t *b = &sc->b[ce->block];
        size_t m0 = sc->off[ce->block] + (size_t)ce->i + (size_t)b->I * (size_t)ce->j;
        size_t m[4] = {m0, m0 + 1, m0 + 1 + (size_t)b->I, m0 + (size_t)b->I};
        double rgb[3] = {0.86, 0.86, 0.86};
        if (o->color == ESG_PLOT_COLOR_BLOCK) {
            block_colour((size_t)ce->block, rgb);
        } else if (o->color != ESG_PLOT_COLOR_NONE) {
            double v = 0.25 * (sc->s[m[0]] + sc->s[m[1]] + sc->s[m[2]] + sc->s[m[3]]);
            colour_of((v - sc->smin) / (sc->smax - sc->smin), rgb);
        }
        cairo_move_to(cr, ox + sc->sx[m[0]], oy + sc->sy[m[0]]);
        for (int v = 1; v < 4; v++)
            cairo_line_to(cr, ox + sc->sx[m[v]], oy + sc->sy[m[v]]);
        cairo_close_path(cr);
        cairo_set_source_rgb(cr, rgb[0], rgb[1], rgb[2]);
        cairo_fill(cr);
        /* outline edges that lie on drawn grid lines: bottom, right, top, left */
        int i = ce->i, j = ce->j;
        int on[4] = {j % k == 0, (i + 1) % k == 0 || i + 2 == b->I,
                     (j + 1) % k == 0 || j + 2 == b->J, i % k == 0};
        cairo_set_source_rgb(cr, 0, 0, 0);
        for (int e = 0; e < 4; e++)
            if (on[e]) {
                cairo_move_to(cr, ox + sc->sx[m[e]], oy + sc->sy[m[e]]);
                cairo_line_to(cr, ox + sc->sx[m[(e + 1) % 4]], oy + sc->sy[m[(e + 1) % 4]]);
            }
        cairo_stroke(cr);
    }
    char buf[160];
    if (o->axes)
        draw_axes(cr, sc, W, H, plot_w, plot_h, margin, font);
    cairo_set_source_rgb(cr, 0, 0, 0);
    if (o->uv)   /* below the u labels */
        draw_text(cr, margin, H - 0.12 * margin, "(u, v) parameter plane: u right, v up",
                  0.8 * font, 0);
    else {
        snprintf(buf, sizeof buf, "az %g, el %g", o->az, o->el);
        draw_text(cr, margin, H - 0.35 * margin, buf, font, 0);
    }
    if (o->title) {
        cairo_set_font_size(cr, 1.25 * font);
        cairo_text_extents_t te;
        cairo_text_extents(cr, o->title, &te);
        cairo_move_to(cr, margin + 0.5 * plot_w - 0.5 * te.x_advance, 0.7 * margin);
        cairo_show_text(cr, o->title);
    }
    if (o->color == ESG_PLOT_COLOR_NONE)
        return;
    if (o->color == ESG_PLOT_COLOR_BLOCK) {
        /* legend: a swatch and the name of each block */
        double bx = margin + plot_w + 0.5 * margin, sw = 0.9 * font, step = 1.5 * font;
        size_t shown = sc->nb, room = (size_t)fmax(1.0, floor(plot_h / step) - 1);
        if (shown > room)
            shown = room;
        for (size_t q = 0; q < shown; q++) {
            double rgb[3], y = margin + step * (double)q;
            block_colour(q, rgb);
            cairo_rectangle(cr, bx, y, sw, sw);
            cairo_set_source_rgb(cr, rgb[0], rgb[1], rgb[2]);
            cairo_fill_preserve(cr);
            cairo_set_source_rgb(cr, 0, 0, 0);
            cairo_set_line_width(cr, 1.0);
            cairo_stroke(cr);
            const char *nm = sc->b[q].name && sc->b[q].name[0] ? sc->b[q].name : "block";
            snprintf(buf, sizeof buf, "%.40s", nm);
            draw_text(cr, bx + 1.4 * sw, y + 0.85 * sw, buf, 0.8 * font, 0);
        }
        if (shown < sc->nb) {
            snprintf(buf, sizeof buf, "... %zu more", sc->nb - shown);
            draw_text(cr, bx, margin + step * (double)shown + 0.85 * sw, buf, 0.8 * font, 0);
        }
        draw_text(cr, W - 0.3 * margin, margin - 0.35 * margin,
                  sc->note ? sc->note : "blocks", 0.8 * font, 1);
        return;
    }
    /* colour bar: right of the plot, min at the bottom */
    double bx = margin + plot_w + 0.5 * margin, bw = fmax(8.0, 0.025 * W);
    double by = margin, bh = plot_h;
    cairo_pattern_t *pat = cairo_pattern_create_linear(0, by + bh, 0, by);
    for (int s = 0; s <= 8; s++)
        cairo_pattern_add_color_stop_rgb(pat, s / 8.0, cmap[s][0] / 255, cmap[s][1] / 255,
                                         cmap[s][2] / 255);
    cairo_rectangle(cr, bx, by, bw, bh);
    cairo_set_source(cr, pat);
    cairo_fill_preserve(cr);
    cairo_pattern_destroy(pat);
    cairo_set_source_rgb(cr, 0, 0, 0);
    cairo_set_line_width(cr, 1.0);
    cairo_stroke(cr);
    for (int t = 0; t <= 4; t++) {
        double v = sc->smin + (sc->smax - sc->smin) * t / 4.0, y = by + bh * (1 - t / 4.0);
        cairo_move_to(cr, bx + bw, y);
        cairo_line_to(cr, bx + bw + 0.3 * font, y);
        cairo_stroke(cr);
        snprintf(buf, sizeof buf, "%.4g", v);
        draw_text(cr, bx + bw + 0.45 * font, y + 0.35 * font, buf, 0.8 * font, 0);
    }
    draw_text(cr, sc->note ? W - 0.3 * margin : bx + bw, by - 0.35 * margin,
              sc->note                         ? sc->note
              : o->color == ESG_PLOT_COLOR_FG ? "f + g"
                                               : "|angle - 90| (deg)",
              sc->note ? 0.8 * font : font, 1);
}

/* ------------------------------------------------------------------ */
/* Choosing the view                                                   */

#define VIS_W 160
#define VIS_H 120
#define VIS_CELLS 40000   /* cells rasterized per view at most (a stride beyond) */

/* the screen axes of a view: right, up, and the direction to the eye */
static void view_axes(double az, double el, double rt[3], double up[3], double d[3])
{
    double ca = cos(az * DEG), sa = sin(az * DEG), ce = cos(el * DEG), se = sin(el * DEG);
    d[0] = ce * ca, d[1] = ce * sa, d[2] = se;
    rt[0] = -sa, rt[1] = ca, rt[2] = 0;
    up[0] = -se * ca, up[1] = -se * sa, up[2] = ce;
}

/* z-buffered triangle (x, y in raster pixels, depth z: larger is nearer) */
static void vis_tri(const double *x, const double *y, float z, int q, float *zb, int *own,
                    unsigned char *mine)
{
    double x0 = fmin(x[0], fmin(x[1], x[2])), x1 = fmax(x[0], fmax(x[1], x[2]));
    double y0 = fmin(y[0], fmin(y[1], y[2])), y1 = fmax(y[0], fmax(y[1], y[2]));
    int i0 = (int)fmax(0, ceil(x0 - 0.5)), i1 = (int)fmin(VIS_W - 1, floor(x1 - 0.5));
    int j0 = (int)fmax(0, ceil(y0 - 0.5)), j1 = (int)fmin(VIS_H - 1, floor(y1 - 0.5));
    double den = (y[1] - y[2]) * (x[0] - x[2]) + (x[2] - x[1]) * (y[0] - y[2]);
    if (fabs(den) < 1e-12)
        return;
    for (int j = j0; j <= j1; j++)
        for (int i = i0; i <= i1; i++) {
            double px = i + 0.5, py = j + 0.5;
            double a = ((y[1] - y[2]) * (px - x[2]) + (x[2] - x[1]) * (py - y[2])) / den;
            double b = ((y[2] - y[0]) * (px - x[2]) + (x[0] - x[2]) * (py - y[2])) / den;
            if (a < 0 || b < 0 || a + b > 1)
                continue;
            int k = i + VIS_W * j;
            mine[k] = 1;
            if (z > zb[k]) {
                zb[k] = z;
                own[k] = q;
            }
        }
}

/* Rasterize the blocks in one view: foot[q] = pixels block q covers (as if
   alone), owned[q] = pixels where it is in front. -1 on OOM. */
static int vis_counts(const esg_plot_block_t *b, size_t nb, double az, double el, double *foot,
                      double *owned)
{
    double rt[3], up[3], d[3];
    view_axes(az, el, rt, up, d);
    size_t nn = 0, nc = 0;
    for (size_t q = 0; q < nb; q++) {
        nn += (size_t)b[q].I * (size_t)b[q].J;
        nc += (size_t)(b[q].I - 1) * (size_t)(b[q].J - 1);
    }
    int stride = 1;
    while ((double)nc / ((double)stride * stride) > VIS_CELLS)
        stride++;
    double *sx = malloc(nn * sizeof *sx), *sy = malloc(nn * sizeof *sy);
    float *sz = malloc(nn * sizeof *sz), *zb = malloc(VIS_W * VIS_H * sizeof *zb);
    int *own = malloc(VIS_W * VIS_H * sizeof *own);
    unsigned char *mine = malloc(VIS_W * VIS_H);
    int rc = -1;
    if (!sx || !sy || !sz || !zb || !own || !mine)
        goto done;
    double x0 = INFINITY, x1 = -INFINITY, y0 = INFINITY, y1 = -INFINITY;
    size_t m = 0;
    for (size_t q = 0; q < nb; q++)
        for (size_t k = 0; k < (size_t)b[q].I * (size_t)b[q].J; k++, m++) {
            const double *p = &b[q].xyz[3 * k];
            sx[m] = p[0] * rt[0] + p[1] * rt[1] + p[2] * rt[2];
            sy[m] = -(p[0] * up[0] + p[1] * up[1] + p[2] * up[2]);
            sz[m] = (float)(p[0] * d[0] + p[1] * d[1] + p[2] * d[2]);
            x0 = fmin(x0, sx[m]), x1 = fmax(x1, sx[m]);
            y0 = fmin(y0, sy[m]), y1 = fmax(y1, sy[m]);
        }
    /* the same scale for every view would favour none: fit each */
    double scale = fmin((VIS_W - 2) / fmax(x1 - x0, 1e-300), (VIS_H - 2) / fmax(y1 - y0, 1e-300));
    for (size_t k = 0; k < nn; k++) {
        sx[k] = 1 + (sx[k] - x0) * scale;
        sy[k] = 1 + (sy[k] - y0) * scale;
    }
    for (int k = 0; k < VIS_W * VIS_H; k++) {
        zb[k] = -INFINITY;
        own[k] = -1;
    }
    size_t off = 0;
    for (size_t q = 0; q < nb; q++) {
        const int I = b[q].I, J = b[q].J;
        memset(mine, 0, VIS_W * VIS_H);
        for (int j = 0; j + 1 < J; j += stride)
            for (int i = 0; i + 1 < I; i += stride) {
                int i2 = i + stride < I ? i + stride : I - 1;
                int j2 = j + stride < J ? j + stride : J - 1;
                size_t c[4] = {off + (size_t)i + (size_t)I * j, off + (size_t)i2 + (size_t)I * j,
                               off + (size_t)i2 + (size_t)I * j2,
                               off + (size_t)i + (size_t)I * j2};
                float z = 0.25f * (sz[c[0]] + sz[c[1]] + sz[c[2]] + sz[c[3]]);
                double tx[3] = {sx[c[0]], sx[c[1]], sx[c[2]]};
                double ty[3] = {sy[c[0]], sy[c[1]], sy[c[2]]};
                vis_tri(tx, ty, z, (int)q, zb, own, mine);
                double ux[3] = {sx[c[0]], sx[c[2]], sx[c[3]]};
                double uy[3] = {sy[c[0]], sy[c[2]], sy[c[3]]};
                vis_tri(ux, uy, z, (int)q, zb, own, mine);
            }
        foot[q] = 0;
        for (int k = 0; k < VIS_W * VIS_H; k++)
            foot[q] += mine[k];
        owned[q] = 0;
        off += (size_t)I * (size_t)J;
    }
    for (int k = 0; k < VIS_W * VIS_H; k++)
        if (own[k] >= 0)
            owned[own[k]]++;
    rc = 0;
done:
    free(sx);
    free(sy);
    free(sz);
    free(zb);
    free(own);
    free(mine);
    return rc;
}

double esg_plot_visible(const esg_plot_block_t *b, size_t nb, double az, double el,
                        const double *ref, double *frac)
{
    double *foot = calloc(nb ? nb : 1, sizeof *foot), *owned = calloc(nb ? nb : 1, sizeof *owned);
    double worst = 0;
    if (foot && owned && nb && vis_counts(b, nb, az, el, foot, owned) == 0) {
        worst = INFINITY;
        for (size_t q = 0; q < nb; q++) {
            double base = ref ? ref[q] : foot[q];
            double f = base > 0 ? owned[q] / base : 0;
            if (frac)
                frac[q] = f;
            worst = fmin(worst, f);
        }
    }
    free(foot);
    free(owned);
    return isfinite(worst) ? worst : 0;
}

esg_status esg_plot_auto_view(const esg_plot_block_t *b, size_t nb, double *az, double *el,
                              double *min_share, esg_error_t *err)
{
    if (!b || nb == 0)
        return esg_error_set(err, ESG_EINVAL, "plot: no blocks");
    static const double els[] = {30, 45, 15, 60, 75, -15, -30, -45, -60};
    const size_t nel = sizeof els / sizeof els[0], naz = 12, nv = nel * naz;
    double *best_fp = calloc(nb, sizeof *best_fp), *fp = calloc(nb, sizeof *fp);
    double *owned = calloc(nb, sizeof *owned);
    esg_status st = ESG_OK;
    if (!best_fp || !fp || !owned)
        st = esg_error_set(err, ESG_ENOMEM, "plot: out of memory");
    /* each block's largest footprint over all views: what "shows" is measured against */
    for (size_t v = 0; st == ESG_OK && v < nv; v++) {
        if (vis_counts(b, nb, -60 + 30.0 * (double)(v % naz), els[v / naz], fp, owned))
            st = esg_error_set(err, ESG_ENOMEM, "plot: out of memory");
        for (size_t q = 0; q < nb; q++)
            best_fp[q] = fmax(best_fp[q], fp[q]);
    }
    double best = -1, baz = -60, bel = 30;
    for (size_t v = 0; st == ESG_OK && v < nv; v++) {
        double a = -60 + 30.0 * (double)(v % naz), e = els[v / naz];
        double w = esg_plot_visible(b, nb, a, e, best_fp, NULL);
        /* ties (to 2%) keep the earlier view: -60, 30 first, then near it */
        if (w > best + 0.02) {
            best = w;
            baz = a > 180 ? a - 360 : a;
            bel = e;
        }
    }
    free(best_fp);
    free(fp);
    free(owned);
    if (st != ESG_OK)
        return st;
    *az = baz;
    *el = bel;
    if (min_share)
        *min_share = best;
    return ESG_OK;
}

esg_plot_color esg_plot_effective_color(const esg_plot_block_t *b, size_t nb,
                                        const esg_plot_opts_t *o)
{
    if (o->color != ESG_PLOT_COLOR_FG)
        return o->color;
    double lo = INFINITY, hi = -INFINITY;
    for (size_t q = 0; q < nb; q++)
        for (size_t k = 0; b[q].f && b[q].g && k < (size_t)b[q].I * (size_t)b[q].J; k++) {
            lo = fmin(lo, b[q].f[k] + b[q].g[k]);
            hi = fmax(hi, b[q].f[k] + b[q].g[k]);
        }
    if (hi - lo > 1e-12 * fmax(1.0, fabs(hi)))
        return ESG_PLOT_COLOR_FG;
    if (nb > 1)
        return ESG_PLOT_COLOR_BLOCK;
    /* one block: its orthogonality, unless that too is flat (round-off) */
    double qmax = 0;
    for (int j = 0; j < b[0].J; j++)
        for (int i = 0; i < b[0].I; i++)
            qmax = fmax(qmax, ortho_dev(b[0].xyz, b[0].I, b[0].J, i, j));
    return qmax > 1e-3 ? ESG_PLOT_COLOR_QUALITY : ESG_PLOT_COLOR_BLOCK;
}

esg_status esg_plot_render(const esg_plot_block_t *b, size_t nb, const esg_plot_opts_t *o,
                           const char *png, const char *svg, esg_error_t *err)
{
    esg_status st = check_args(b, nb, o, png, svg, err);
    if (st != ESG_OK)
        return st;
    /* the shading and the view actually drawn */
    esg_plot_opts_t eo = *o;
    eo.color = esg_plot_effective_color(b, nb, o);
    char note[96] = "";
    if (eo.color != o->color)
        snprintf(note, sizeof note, "f + g = %.4g everywhere: shaded by %s",
                 b[0].f[0] + b[0].g[0],
                 eo.color == ESG_PLOT_COLOR_BLOCK ? (nb > 1 ? "block" : "block (orthogonal grid)")
                                                  : "|angle - 90| (deg)");
    if (o->auto_view && !o->uv && (st = esg_plot_auto_view(b, nb, &eo.az, &eo.el, NULL, err)))
        return st;
    o = &eo;
    double W = o->width, H = o->height;
    double margin = 0.06 * fmin(W, H);
    double bar = o->color == ESG_PLOT_COLOR_NONE ? 0 : fmax(0.14 * W, 80.0);
    double plot_w = fmax(W - 2 * margin - bar, 8.0), plot_h = fmax(H - 2 * margin, 8.0);
    scene_t sc = {.b = b, .nb = nb, .o = o, .note = note[0] ? note : NULL};
    if ((st = scene_build(&sc, plot_w, plot_h, err)) != ESG_OK) {
        scene_free(&sc);
        return st;
    }
    if (png) {
        cairo_surface_t *surf = cairo_image_surface_create(CAIRO_FORMAT_RGB24, o->width,
                                                           o->height);
        cairo_t *cr = cairo_create(surf);
        draw(cr, &sc, W, H, plot_w, plot_h, margin);
        cairo_status_t cs = cairo_status(cr);
        cairo_destroy(cr);
        if (cs == CAIRO_STATUS_SUCCESS)
            cs = cairo_surface_write_to_png(surf, png);
        cairo_surface_destroy(surf);
        if (cs == CAIRO_STATUS_NO_MEMORY)
            st = esg_error_set(err, ESG_ENOMEM, "plot: out of memory");
        else if (cs != CAIRO_STATUS_SUCCESS)
            st = esg_error_set(err, ESG_EIO, "%s: cannot write the PNG: %s", png,
                               cairo_status_to_string(cs));
    }
    if (svg && st == ESG_OK) {
        /* cairo opens the file at once: a bad path shows in the status */
        cairo_surface_t *surf = cairo_svg_surface_create(svg, W, H);
        cairo_status_t cs = cairo_surface_status(surf);
        if (cs == CAIRO_STATUS_SUCCESS) {
            cairo_t *cr = cairo_create(surf);
            draw(cr, &sc, W, H, plot_w, plot_h, margin);
            cs = cairo_status(cr);
            cairo_destroy(cr);
            cairo_surface_finish(surf);
            if (cs == CAIRO_STATUS_SUCCESS)
                cs = cairo_surface_status(surf);
        }
        cairo_surface_destroy(surf);
        if (cs != CAIRO_STATUS_SUCCESS)
            st = esg_error_set(err, ESG_EIO, "%s: cannot write the SVG: %s", svg,
                               cairo_status_to_string(cs));
    }
    scene_free(&sc);
    return st;
}

/* ------------------------------------------------------------------ */
/* Loading an output folder                                            */

void esg_plot_grid_free(esg_plot_grid_t *g)
{
    if (!g)
        return;
    free(g->b);
    free(g->dims);
    free(g->xyz);
    free(g->extra);
    free(g->names);
    memset(g, 0, sizeof *g);
}

/* Whole file into a NUL-terminated buffer; NULL if it cannot be read or
   is larger than `max` bytes. Caller frees. */
static char *slurp(const char *path, size_t max)
{
    char *buf = NULL;
    return esg_file_read(path, max, &buf, NULL, NULL) == ESG_OK ? buf : NULL;
}

/* u,v,f,g of every block from DIR/grid.vtm; 0 if all were read. */
static int load_vtk(const char *dir, esg_plot_grid_t *g)
{
    size_t n = strlen(dir) + 16;
    char *path = malloc(n);
    if (!path)
        return -1;
    snprintf(path, n, "%s/grid.vtm", dir);
    char *vtm = slurp(path, ESG_PLOT_VTM_MAX);
    free(path);
    if (!vtm)
        return -1;
    size_t total = 0;
    for (size_t q = 0; q < g->nb; q++)
        total += (size_t)g->dims[2 * q] * (size_t)g->dims[2 * q + 1];
    g->extra = malloc(4 * total * sizeof *g->extra);
    int rc = g->extra ? 0 : -1;
    const char *p = vtm;
    double *dst = g->extra;
    for (size_t q = 0; q < g->nb && rc == 0; q++) {
        const char *ds = strstr(p, "<DataSet ");
        const char *nm = ds ? strstr(ds, "name=\"") : NULL;
        const char *fi = ds ? strstr(ds, "file=\"") : NULL;
        const char *fe = fi ? strchr(fi + 6, '"') : NULL;
        if (!fe || (size_t)(fe - fi - 6) > 4096) {
            rc = -1;
            break;
        }
        if (nm && nm < fi) {
            const char *ne = strchr(nm + 6, '"');
            size_t len = ne ? (size_t)(ne - nm - 6) : 0;
            if (ne && len < sizeof g->names[q] && len > 0 && !memchr(nm + 6, '&', len)) {
                memcpy(g->names[q], nm + 6, len);
                g->names[q][len] = '\0';
            }
        }
        size_t fl = (size_t)(fe - fi - 6);
        char *vts_path = malloc(strlen(dir) + fl + 2);
        if (!vts_path) {
            rc = -1;
            break;
        }
        sprintf(vts_path, "%s/%.*s", dir, (int)fl, fi + 6);
        char *vts = strstr(vts_path + strlen(dir) + 1, "..") ? NULL : vts_path;
        int I = g->dims[2 * q], J = g->dims[2 * q + 1];
        size_t nn = (size_t)I * (size_t)J;
        if (!vts) {
            rc = -1;
        } else {
            esg_error_t ve = {0};
            double *uvb = dst, *fb = dst + 2 * nn, *gb = dst + 3 * nn;
            if (esg_read_vts(vts, I, J, NULL, uvb, fb, gb, &ve) != ESG_OK)
                rc = -1;
        }
        free(vts_path);
        dst += 4 * nn;
        p = fe;
    }
    free(vtm);
    if (rc != 0) {
        free(g->extra);
        g->extra = NULL;
    }
    return rc;
}

esg_status esg_plot_load_dir(const char *dir, esg_plot_grid_t *g, esg_error_t *err)
{
    memset(g, 0, sizeof *g);
    size_t n = strlen(dir) + 16;
    char *path = malloc(n);
    if (!path)
        return esg_error_set(err, ESG_ENOMEM, "out of memory");
    snprintf(path, n, "%s/grid.xyz", dir);
    esg_error_t e1 = {0}, e2 = {0};
    esg_status st = esg_read_plot3d(path, ESG_P3D_BINARY, &g->nb, &g->dims, &g->xyz, &e1);
    if (st == ESG_EINVAL)
        st = esg_read_plot3d(path, ESG_P3D_ASCII, &g->nb, &g->dims, &g->xyz, &e2);
    free(path);
    if (st != ESG_OK) {
        *g = (esg_plot_grid_t){0};
        if (e2.msg[0])
            return esg_error_set(err, st, "neither binary (%s) nor ASCII (%s) Plot3D", e1.msg,
                                 e2.msg);
        return esg_error_set(err, st, "%s", e1.msg);
    }
    g->b = calloc(g->nb, sizeof *g->b);
    g->names = calloc(g->nb, sizeof *g->names);
    if (!g->b || !g->names) {
        esg_plot_grid_free(g);
        return esg_error_set(err, ESG_ENOMEM, "out of memory");
    }
    for (size_t q = 0; q < g->nb; q++)
        snprintf(g->names[q], sizeof g->names[q], "block%zu", q);
    load_vtk(dir, g); /* optional */
    size_t off = 0;
    for (size_t q = 0; q < g->nb; q++) {
        esg_plot_block_t *b = &g->b[q];
        b->I = g->dims[2 * q];
        b->J = g->dims[2 * q + 1];
        size_t nn = (size_t)b->I * (size_t)b->J;
        b->name = g->names[q];
        b->xyz = g->xyz + 3 * off;
        if (g->extra) {
            b->uv = g->extra + 4 * off;
            b->f = g->extra + 4 * off + 2 * nn;
            b->g = g->extra + 4 * off + 3 * nn;
        }
        off += nn;
    }
    return ESG_OK;
}
