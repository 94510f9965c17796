/* test_plot.c: pictures decode at the requested size and are not blank (pixel
   variance, grid-line pixels), SVG structure, loading an esgd run folder,
   the `esg plot` entry point, hostile input. */
#include "lib/esg_plot.h"
#include "esg_writer.h"

#include <cairo.h>
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

/* Under LeakSanitizer: fontconfig (loaded by cairo's text) keeps its
   configuration cache for the life of the process; that is not ours. */
const char *__lsan_default_suppressions(void);
const char *__lsan_default_suppressions(void) { return "leak:libfontconfig.so\n"; }
const char *__lsan_default_options(void);
const char *__lsan_default_options(void) { return "print_suppressions=0"; }

/* ------------------------------------------------------------------ */
/* Fixtures                                                            */

/* A saddle z = x^2 - y^2 over [-1,1]^2 with (u,v) = (x,y) and a control
   bump f, g: a known grid whose every node is a smooth function. */
static esg_patch_t *saddle(const char *name, int I, int J, double shift)
{
    esg_patch_t *p = calloc(1, sizeof *p);
    ck_assert_ptr_nonnull(p);
    snprintf(p->name, sizeof p->name, "%s", name);
    p->I = I;
    p->J = J;
    size_t n = (size_t)I * (size_t)J;
    p->xyz = malloc(3 * n * sizeof(double));
    p->uv = malloc(2 * n * sizeof(double));
    p->f = malloc(n * sizeof(double));
    p->g = malloc(n * sizeof(double));
    ck_assert(p->xyz && p->uv && p->f && p->g);
    for (int j = 0; j < J; j++)
        for (int i = 0; i < I; i++) {
            size_t k = (size_t)i + (size_t)I * (size_t)j;
            double u = -1 + 2.0 * i / (I - 1), v = -1 + 2.0 * j / (J - 1);
            /* a slight shear, so that the quality measure is not constant */
            double x = u + 0.2 * v * v + shift, y = v;
            p->uv[2 * k] = u + shift;
            p->uv[2 * k + 1] = v;
            p->xyz[3 * k] = x;
            p->xyz[3 * k + 1] = y;
            p->xyz[3 * k + 2] = x * x - y * y;
            p->f[k] = 1.0 + exp(-4 * (u * u + v * v));
            p->g[k] = 1.0 + 0.5 * u;
        }
    return p;
}

static void patch_free(esg_patch_t *p)
{
    free(p->xyz);
    free(p->uv);
    free(p->f);
    free(p->g);
    free(p);
}

static esg_plot_block_t block_of(const esg_patch_t *p)
{
    return (esg_plot_block_t){p->name, p->I, p->J, p->xyz, p->uv, p->f, p->g};
}

static char tmpdir[64];
static char file[256];

static void setup(void)
{
    snprintf(tmpdir, sizeof tmpdir, "/tmp/esg_test_plot_XXXXXX");
    ck_assert_ptr_nonnull(mkdtemp(tmpdir));
    snprintf(file, sizeof file, "%s/pic.png", tmpdir);
}

static void teardown(void)
{
    char cmd[128];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", tmpdir);
    ck_assert_int_eq(system(cmd), 0);
}

/* What a PNG holds: size, luminance variance, share of grid-line pixels
   (every channel <= 60: black lines and their anti-aliased cores; no cell
   colour or the white background comes near), share of white pixels. */
typedef struct {
    int w, h;
    double variance, line_frac, white_frac;
} png_stats_t;

static png_stats_t png_stats(const char *path)
{
    cairo_surface_t *s = cairo_image_surface_create_from_png(path);
    ck_assert_msg(cairo_surface_status(s) == CAIRO_STATUS_SUCCESS, "%s: %s", path,
                  cairo_status_to_string(cairo_surface_status(s)));
    cairo_surface_flush(s);
    png_stats_t st = {cairo_image_surface_get_width(s), cairo_image_surface_get_height(s), 0, 0,
                      0};
    int stride = cairo_image_surface_get_stride(s);
    const unsigned char *data = cairo_image_surface_get_data(s);
    ck_assert_ptr_nonnull(data);
    ck_assert(cairo_image_surface_get_format(s) == CAIRO_FORMAT_RGB24 ||
              cairo_image_surface_get_format(s) == CAIRO_FORMAT_ARGB32);
    double sum = 0, sum2 = 0;
    size_t lines = 0, white = 0, n = (size_t)st.w * (size_t)st.h;
    for (int y = 0; y < st.h; y++)
        for (int x = 0; x < st.w; x++) {
            uint32_t px;
            memcpy(&px, data + (size_t)y * (size_t)stride + 4 * (size_t)x, 4);
            int r = (px >> 16) & 255, g = (px >> 8) & 255, b = px & 255;
            double lum = 0.2126 * r + 0.7152 * g + 0.0722 * b;
            sum += lum;
            sum2 += lum * lum;
            lines += r <= 60 && g <= 60 && b <= 60;
            white += r == 255 && g == 255 && b == 255;
        }
    st.variance = sum2 / (double)n - (sum / (double)n) * (sum / (double)n);
    st.line_frac = (double)lines / (double)n;
    st.white_frac = (double)white / (double)n;
    cairo_surface_destroy(s);
    return st;
}

static void assert_not_blank(const char *path, int w, int h, const char *what)
{
    png_stats_t st = png_stats(path);
    printf("test_plot: %-22s %dx%d  variance %.1f  grid-line pixels %.2f%%  white %.1f%%\n", what,
           st.w, st.h, st.variance, 100 * st.line_frac, 100 * st.white_frac);
    ck_assert_int_eq(st.w, w);
    ck_assert_int_eq(st.h, h);
    ck_assert_double_gt(st.variance, 0.0);
    ck_assert_double_ge(st.line_frac, 0.01);
    /* the grid fills a good part of the picture, and does not fill all of it */
    ck_assert_double_lt(st.white_frac, 0.95);
    ck_assert_double_gt(st.white_frac, 0.02);
}

/* ------------------------------------------------------------------ */
/* Pictures                                                            */

START_TEST(png_every_mode)
{
    esg_patch_t *p = saddle("saddle", 21, 17, 0);
    esg_plot_block_t b = block_of(p);
    static const struct {
        esg_plot_color c;
        int uv;
        double az, el;
        const char *what;
    } m[] = {
        {ESG_PLOT_COLOR_FG, 0, -60, 30, "f+g, az -60 el 30"},
        {ESG_PLOT_COLOR_QUALITY, 0, 45, 60, "quality, az 45 el 60"},
        {ESG_PLOT_COLOR_NONE, 0, 0, 90, "plain, top view"},
        {ESG_PLOT_COLOR_FG, 1, 0, 0, "f+g, (u,v) plane"},
        {ESG_PLOT_COLOR_QUALITY, 0, 10, -80, "quality, from below"},
    };
    for (size_t q = 0; q < sizeof m / sizeof m[0]; q++) {
        esg_plot_opts_t o;
        esg_plot_opts_default(&o);
        o.width = 640;
        o.height = 480;
        o.color = m[q].c;
        o.uv = m[q].uv;
        o.az = m[q].az;
        o.el = m[q].el;
        esg_error_t err = {0};
        ck_assert_msg(esg_plot_render(&b, 1, &o, file, NULL, &err) == ESG_OK, "%s", err.msg);
        assert_not_blank(file, 640, 480, m[q].what);
    }
    patch_free(p);
}
END_TEST

/* Sizes are honoured exactly, including odd and very wide ones. */
START_TEST(png_sizes)
{
    esg_patch_t *p[2] = {saddle("a", 21, 17, 0), saddle("b", 17, 17, 2.0)};
    esg_plot_block_t b[2] = {block_of(p[0]), block_of(p[1])};
    static const int sz[][2] = {{300, 200}, {257, 511}, {1000, 500}};
    for (size_t q = 0; q < 3; q++) {
        esg_plot_opts_t o;
        esg_plot_opts_default(&o);
        o.width = sz[q][0];
        o.height = sz[q][1];
        esg_error_t err = {0};
        ck_assert_int_eq(esg_plot_render(b, 2, &o, file, NULL, &err), ESG_OK);
        char what[32];
        snprintf(what, sizeof what, "two blocks %dx%d", sz[q][0], sz[q][1]);
        assert_not_blank(file, sz[q][0], sz[q][1], what);
    }
    patch_free(p[0]);
    patch_free(p[1]);
}
END_TEST

/* A grid too dense for its picture still shows lines and cells (every k-th
   line is drawn), rather than a black blob. */
START_TEST(png_dense_grid)
{
    esg_patch_t *p = saddle("dense", 401, 301, 0);
    esg_plot_block_t b = block_of(p);
    esg_plot_opts_t o;
    esg_plot_opts_default(&o);
    o.width = 320;
    o.height = 240;
    o.el = 90;
    esg_error_t err = {0};
    ck_assert_int_eq(esg_plot_render(&b, 1, &o, file, NULL, &err), ESG_OK);
    png_stats_t st = png_stats(file);
    printf("test_plot: dense 401x301 in 320x240: grid-line pixels %.2f%%\n", 100 * st.line_frac);
    ck_assert_double_ge(st.line_frac, 0.01);
    ck_assert_double_lt(st.line_frac, 0.5);
    patch_free(p);
}
END_TEST

START_TEST(svg_structure)
{
    esg_patch_t *p = saddle("s", 7, 6, 0);
    esg_plot_block_t b = block_of(p);
    esg_plot_opts_t o;
    esg_plot_opts_default(&o);
    o.width = 400;
    o.height = 300;
    char svg[300];
    snprintf(svg, sizeof svg, "%s/pic.svg", tmpdir);
    esg_error_t err = {0};
    ck_assert_int_eq(esg_plot_render(&b, 1, &o, file, svg, &err), ESG_OK);
    FILE *fp = fopen(svg, "rb");
    ck_assert_ptr_nonnull(fp);
    static char text[1 << 20];
    size_t n = fread(text, 1, sizeof text - 1, fp);
    fclose(fp);
    text[n] = '\0';
    ck_assert_uint_gt(n, 100);
    ck_assert_int_eq(strncmp(text, "<?xml", 5), 0);
    char *svgtag = strstr(text, "<svg");
    ck_assert_ptr_nonnull(svgtag);
    ck_assert_ptr_nonnull(strstr(svgtag, "width=\"400"));
    ck_assert_ptr_nonnull(strstr(svgtag, "height=\"300"));
    ck_assert_ptr_nonnull(strstr(text, "</svg>"));
    /* 30 cells: at least 30 filled paths */
    int paths = 0;
    for (const char *q = text; (q = strstr(q, "<path")); q++)
        paths++;
    ck_assert_int_ge(paths, 30);
    assert_not_blank(file, 400, 300, "png beside the svg");
    patch_free(p);
}
END_TEST

/* ------------------------------------------------------------------ */
/* An esgd run folder                                                  */

static void write_run_dir(esg_patch_t **p, size_t np, esg_p3d_format fmt, int vtk)
{
    char path[300];
    esg_error_t err = {0};
    snprintf(path, sizeof path, "%s/grid.xyz", tmpdir);
    ck_assert_int_eq(esg_write_plot3d(path, (const esg_patch_t *const *)p, np, fmt, &err),
                     ESG_OK);
    if (vtk)
        ck_assert_int_eq(esg_write_vtk(tmpdir, "grid", (const esg_patch_t *const *)p, np, ESG_VTK_BINARY, &err),
                         ESG_OK);
}

START_TEST(load_run_dir)
{
    for (int fmt = 0; fmt < 2; fmt++) {
        esg_patch_t *p[2] = {saddle("left wing", 8, 5, 0), saddle("right", 6, 7, 2.5)};
        write_run_dir(p, 2, fmt ? ESG_P3D_BINARY : ESG_P3D_ASCII, 1);
        esg_plot_grid_t g;
        esg_error_t err = {0};
        ck_assert_msg(esg_plot_load_dir(tmpdir, &g, &err) == ESG_OK, "%s", err.msg);
        ck_assert_uint_eq(g.nb, 2);
        ck_assert_ptr_nonnull(g.extra);
        for (int q = 0; q < 2; q++) {
            size_t n = (size_t)p[q]->I * (size_t)p[q]->J;
            ck_assert_int_eq(g.b[q].I, p[q]->I);
            ck_assert_int_eq(g.b[q].J, p[q]->J);
            ck_assert_str_eq(g.b[q].name, p[q]->name);
            ck_assert_int_eq(memcmp(g.b[q].xyz, p[q]->xyz, 3 * n * sizeof(double)), 0);
            ck_assert_int_eq(memcmp(g.b[q].uv, p[q]->uv, 2 * n * sizeof(double)), 0);
            ck_assert_int_eq(memcmp(g.b[q].f, p[q]->f, n * sizeof(double)), 0);
            ck_assert_int_eq(memcmp(g.b[q].g, p[q]->g, n * sizeof(double)), 0);
        }
        esg_plot_grid_free(&g);
        esg_plot_grid_free(&g);
        patch_free(p[0]);
        patch_free(p[1]);
    }
}
END_TEST

START_TEST(load_without_vtk)
{
    esg_patch_t *p = saddle("only", 9, 9, 0);
    write_run_dir(&p, 1, ESG_P3D_BINARY, 0);
    esg_plot_grid_t g;
    esg_error_t err = {0};
    ck_assert_int_eq(esg_plot_load_dir(tmpdir, &g, &err), ESG_OK);
    ck_assert_ptr_null(g.extra);
    ck_assert_ptr_null(g.b[0].f);
    esg_plot_opts_t o;
    esg_plot_opts_default(&o);
    ck_assert_int_eq(esg_plot_render(g.b, g.nb, &o, file, NULL, &err), ESG_EINVAL);
    ck_assert_ptr_nonnull(strstr(err.msg, "no f, g"));
    o.color = ESG_PLOT_COLOR_QUALITY;
    o.width = 500;
    o.height = 400;
    ck_assert_int_eq(esg_plot_render(g.b, g.nb, &o, file, NULL, &err), ESG_OK);
    assert_not_blank(file, 500, 400, "plot3d only, quality");
    o.uv = 1;
    ck_assert_int_eq(esg_plot_render(g.b, g.nb, &o, file, NULL, &err), ESG_EINVAL);
    esg_plot_grid_free(&g);
    patch_free(p);
}
END_TEST

/* A .vts whose dims disagree with grid.xyz is ignored, not trusted. */
START_TEST(load_mismatched_vtk)
{
    esg_patch_t *p = saddle("m", 9, 9, 0), *q = saddle("m", 9, 8, 0);
    esg_error_t err = {0};
    ck_assert_int_eq(esg_write_vtk(tmpdir, "grid", (const esg_patch_t *const *)&q, 1, ESG_VTK_BINARY, &err),
                     ESG_OK);
    write_run_dir(&p, 1, ESG_P3D_BINARY, 0);
    esg_plot_grid_t g;
    ck_assert_int_eq(esg_plot_load_dir(tmpdir, &g, &err), ESG_OK);
    ck_assert_ptr_null(g.extra);
    esg_plot_grid_free(&g);
    patch_free(p);
    patch_free(q);
}
END_TEST

/* ------------------------------------------------------------------ */
/* esg plot                                                            */

/* esg_plot_main on a NULL-terminated argument list ("plot" first) */
static int run_argv(const char **v)
{
    int argc = 0;
    while (v[argc])
        argc++;
    /* keep stderr quiet: messages are checked by exit status */
    fflush(stderr);
    FILE *saved = stderr;
    stderr = fopen("/dev/null", "w");
    ck_assert_ptr_nonnull(stderr);
    int rc = esg_plot_main(argc, (char **)v);
    fclose(stderr);
    stderr = saved;
    return rc;
}
#define run_cli(...) run_argv((const char *[]){"plot", __VA_ARGS__, NULL})

START_TEST(cli)
{
    esg_patch_t *p = saddle("cli", 13, 11, 0);
    write_run_dir(&p, 1, ESG_P3D_BINARY, 1);
    char svg[300], nodir[300];
    snprintf(svg, sizeof svg, "%s/pic.svg", tmpdir);
    snprintf(nodir, sizeof nodir, "%s/missing/pic.png", tmpdir);

    ck_assert_int_eq(run_cli(tmpdir, "--png", file, "--size", "320x240"), 0);
    assert_not_blank(file, 320, 240, "esg plot defaults");
    ck_assert_int_eq(run_cli(tmpdir, "--png", file, "--svg", svg, "--uv"), 0);
    assert_not_blank(file, 1200, 900, "esg plot --uv");
    ck_assert_int_eq(access(svg, R_OK), 0);
    ck_assert_int_eq(run_cli(tmpdir, "--png", file, "--az", "120", "--el", "-15"), 0);
    ck_assert_int_eq(run_cli(tmpdir, "--png", file, "--color", "quality", "--size", "200x100"),
                     0);
    assert_not_blank(file, 200, 100, "esg plot --color quality");

    /* usage errors: 2 */
    ck_assert_int_eq(run_cli(tmpdir), 2);
    ck_assert_int_eq(run_cli("--png", file), 2);
    ck_assert_int_eq(run_cli(tmpdir, "--png"), 2);
    ck_assert_int_eq(run_cli(tmpdir, "--png", file, "--color", "red"), 2);
    ck_assert_int_eq(run_cli(tmpdir, "--png", file, "--az", "north"), 2);
    ck_assert_int_eq(run_cli(tmpdir, "--png", file, "--el", "nan"), 2);
    ck_assert_int_eq(run_cli(tmpdir, "--png", file, "--size", "10x10"), 2);
    ck_assert_int_eq(run_cli(tmpdir, "--png", file, "--size", "300x200x"), 2);
    ck_assert_int_eq(run_cli(tmpdir, "--png", file, "--bogus"), 2);
    ck_assert_int_eq(run_cli(tmpdir, tmpdir, "--png", file), 2);
    ck_assert_int_eq(run_cli("--help"), 0);

    /* failures: 1 */
    ck_assert_int_eq(run_cli("/nonexistent-esg-dir", "--png", file), 1);
    ck_assert_int_eq(run_cli(tmpdir, "--png", nodir), 1);
    ck_assert_int_eq(access(nodir, F_OK), -1);
    patch_free(p);
}
END_TEST

/* ------------------------------------------------------------------ */
/* Hostile input                                                       */

START_TEST(bad_input)
{
    esg_patch_t *p = saddle("h", 5, 5, 0);
    esg_plot_block_t b = block_of(p);
    esg_plot_opts_t o;
    esg_plot_opts_default(&o);
    esg_error_t err = {0};
    ck_assert_int_eq(esg_plot_render(&b, 1, &o, NULL, NULL, &err), ESG_EINVAL);
    o.width = 8;
    ck_assert_int_eq(esg_plot_render(&b, 1, &o, file, NULL, &err), ESG_EINVAL);
    esg_plot_opts_default(&o);
    o.az = INFINITY;
    ck_assert_int_eq(esg_plot_render(&b, 1, &o, file, NULL, &err), ESG_EINVAL);
    esg_plot_opts_default(&o);
    ck_assert_int_eq(esg_plot_render(&b, 0, &o, file, NULL, &err), ESG_EINVAL);
    p->xyz[4] = NAN;
    ck_assert_int_eq(esg_plot_render(&b, 1, &o, file, NULL, &err), ESG_EINVAL);
    ck_assert_ptr_nonnull(strstr(err.msg, "not finite"));
    p->xyz[4] = 0;
    b.I = 1;
    ck_assert_int_eq(esg_plot_render(&b, 1, &o, file, NULL, &err), ESG_EINVAL);
    b.I = 5;
    ck_assert_int_eq(esg_plot_render(&b, 1, &o, "/nonexistent-esg-dir/x.png", NULL, &err),
                     ESG_EIO);
    ck_assert_ptr_nonnull(strstr(err.msg, "/nonexistent-esg-dir/x.png"));
    ck_assert_int_eq(esg_plot_render(&b, 1, &o, NULL, "/nonexistent-esg-dir/x.svg", &err),
                     ESG_EIO);
    /* every node at one point: no crash, a picture */
    for (int k = 0; k < 75; k++)
        p->xyz[k] = 1.0;
    ck_assert_int_eq(esg_plot_render(&b, 1, &o, file, NULL, &err), ESG_OK);
    ck_assert_int_eq(png_stats(file).w, o.width);

    /* folders that are not run outputs */
    esg_plot_grid_t g;
    ck_assert_int_eq(esg_plot_load_dir("/nonexistent-esg-dir", &g, &err), ESG_EIO);
    ck_assert_uint_eq(g.nb, 0);
    char path[300];
    snprintf(path, sizeof path, "%s/grid.xyz", tmpdir);
    FILE *fp = fopen(path, "wb");
    ck_assert_ptr_nonnull(fp);
    fputs("2\n3 3 1\n", fp);
    fclose(fp);
    ck_assert_int_ne(esg_plot_load_dir(tmpdir, &g, &err), ESG_OK);
    ck_assert_ptr_null(g.b);
    patch_free(p);
}
END_TEST

/* Pixels of `path` equal to rgb (to +-2 a channel) within the box x0..x1,
   y0..y1 (pixels; -1: the whole picture). */
static long count_rgb(const char *path, int r0, int g0, int b0, int x0, int x1, int y0, int y1)
{
    cairo_surface_t *s = cairo_image_surface_create_from_png(path);
    ck_assert(cairo_surface_status(s) == CAIRO_STATUS_SUCCESS);
    cairo_surface_flush(s);
    int w = cairo_image_surface_get_width(s), h = cairo_image_surface_get_height(s);
    int stride = cairo_image_surface_get_stride(s);
    const unsigned char *data = cairo_image_surface_get_data(s);
    if (x0 < 0)
        x0 = 0, x1 = w - 1, y0 = 0, y1 = h - 1;
    long n = 0;
    for (int y = y0; y <= y1 && y < h; y++)
        for (int x = x0; x <= x1 && x < w; x++) {
            uint32_t px;
            memcpy(&px, data + (size_t)y * (size_t)stride + 4 * (size_t)x, 4);
            int r = (px >> 16) & 255, g = (px >> 8) & 255, b = px & 255;
            n += abs(r - r0) <= 2 && abs(g - g0) <= 2 && abs(b - b0) <= 2;
        }
    cairo_surface_destroy(s);
    return n;
}

/* Pixels darker than mid-grey (every channel < 128) in the box. */
static long count_dark(const char *path, int x0, int x1, int y0, int y1)
{
    cairo_surface_t *s = cairo_image_surface_create_from_png(path);
    ck_assert(cairo_surface_status(s) == CAIRO_STATUS_SUCCESS);
    cairo_surface_flush(s);
    int stride = cairo_image_surface_get_stride(s);
    const unsigned char *data = cairo_image_surface_get_data(s);
    long n = 0;
    for (int y = y0; y <= y1; y++)
        for (int x = x0; x <= x1; x++) {
            uint32_t px;
            memcpy(&px, data + (size_t)y * (size_t)stride + 4 * (size_t)x, 4);
            n += ((px >> 16) & 255) < 128 && ((px >> 8) & 255) < 128 && (px & 255) < 128;
        }
    cairo_surface_destroy(s);
    return n;
}

/* A plane patch: nodes o + s a + t b for s, t in [0,1]; f = g = 1. */
static esg_patch_t *plate(const char *name, int I, int J, const double o[3], const double a[3],
                          const double b[3])
{
    esg_patch_t *p = saddle(name, I, J, 0);
    for (int j = 0; j < J; j++)
        for (int i = 0; i < I; i++) {
            size_t k = (size_t)i + (size_t)I * (size_t)j;
            double si = (double)i / (I - 1), tj = (double)j / (J - 1);
            for (int c = 0; c < 3; c++)
                p->xyz[3 * k + c] = o[c] + si * a[c] + tj * b[c];
            p->f[k] = p->g[k] = 1.0;
        }
    return p;
}

/* A tall plate (the wing) in front of a small flat one (the fuselage) as
   the default view (-60, 30) sees them: the fixed view hides the second
   block, the chosen one shows both. */
START_TEST(auto_view_shows_every_block)
{
    const double o1[3] = {0, 0, 0}, a1[3] = {1, 0, 0}, b1[3] = {0, 0, 2};
    const double o2[3] = {0.3, 0.05, 0.5}, a2[3] = {0.4, 0, 0}, b2[3] = {0, 0.3, 0};
    esg_patch_t *p[2] = {plate("wing", 11, 21, o1, a1, b1), plate("body", 9, 9, o2, a2, b2)};
    esg_plot_block_t b[2] = {block_of(p[0]), block_of(p[1])};
    double frac[2];
    double fixed = esg_plot_visible(b, 2, -60, 30, NULL, frac);
    ck_assert_msg(fixed < 0.05, "the default view shows %.2f of the hidden block", fixed);
    double az, el, share;
    esg_error_t err = {0};
    ck_assert_int_eq(esg_plot_auto_view(b, 2, &az, &el, &share, &err), ESG_OK);
    double chosen = esg_plot_visible(b, 2, az, el, NULL, frac);
    printf("test_plot: auto view az %g el %g: least visible block %.2f of its best footprint, "
           "%.2f of its own (fixed view -60, 30: %.2f)\n", az, el, share, chosen, fixed);
    ck_assert_double_gt(share, 0.3);
    ck_assert_double_gt(chosen, 0.5);
    /* in the pictures, block 1's colour (Set3's second, 255 237 111) */
    esg_plot_opts_t o;
    esg_plot_opts_default(&o);
    o.width = 400;
    o.height = 300;
    o.axes = 0;
    esg_error_t e2 = {0};
    ck_assert_int_eq(esg_plot_render(b, 2, &o, file, NULL, &e2), ESG_OK);
    long seen = count_rgb(file, 255, 237, 111, -1, 0, 0, 0);
    o.auto_view = 0;
    ck_assert_int_eq(esg_plot_render(b, 2, &o, file, NULL, &e2), ESG_OK);
    long hidden = count_rgb(file, 255, 237, 111, -1, 0, 0, 0);
    printf("test_plot: the second block's pixels: %ld chosen view, %ld fixed view\n", seen,
           hidden);
    ck_assert_int_gt(seen, 500);
    ck_assert_int_lt(hidden, 50);
    patch_free(p[0]);
    patch_free(p[1]);
}
END_TEST

/* f + g = 2 everywhere: several blocks are told apart by colour, one block
   is shaded by its orthogonality, an orthogonal one by its block colour. */
START_TEST(constant_control_shading)
{
    esg_patch_t *p[4];
    esg_plot_block_t b[4];
    for (int q = 0; q < 4; q++) {
        char nm[16];
        snprintf(nm, sizeof nm, "B%d", q);
        p[q] = saddle(nm, 9, 9, 2.2 * q);
        size_t n = 81;
        for (size_t k = 0; k < n; k++)
            p[q]->f[k] = p[q]->g[k] = 1.0;
        b[q] = block_of(p[q]);
    }
    esg_plot_opts_t o;
    esg_plot_opts_default(&o);
    o.width = 600;
    o.height = 400;
    ck_assert_int_eq(esg_plot_effective_color(b, 4, &o), ESG_PLOT_COLOR_BLOCK);
    ck_assert_int_eq(esg_plot_effective_color(b, 1, &o), ESG_PLOT_COLOR_QUALITY);
    const double o1[3] = {0, 0, 0}, a1[3] = {1, 0, 0}, b1[3] = {0, 1, 0};
    esg_patch_t *flat = plate("flat", 5, 5, o1, a1, b1);
    esg_plot_block_t fb = block_of(flat);
    ck_assert_int_eq(esg_plot_effective_color(&fb, 1, &o), ESG_PLOT_COLOR_BLOCK);
    esg_error_t err = {0};
    ck_assert_int_eq(esg_plot_render(b, 4, &o, file, NULL, &err), ESG_OK);
    static const int set3[4][3] = {{141, 211, 199}, {255, 237, 111}, {190, 186, 218},
                                   {251, 128, 114}};
    for (int q = 0; q < 4; q++) {
        long n = count_rgb(file, set3[q][0], set3[q][1], set3[q][2], -1, 0, 0, 0);
        ck_assert_msg(n > 100, "block %d's colour covers %ld pixels", q, n);
    }
    /* a varying f + g keeps its shading */
    p[0]->f[40] = 1.5;
    ck_assert_int_eq(esg_plot_effective_color(b, 4, &o), ESG_PLOT_COLOR_FG);
    for (int q = 0; q < 4; q++)
        patch_free(p[q]);
    patch_free(flat);
}
END_TEST

/* A title on top, the x, y, z triad bottom left; neither when turned off. */
START_TEST(axes_and_title)
{
    esg_patch_t *p = saddle("s", 11, 11, 0);
    esg_plot_block_t b = block_of(p);
    esg_plot_opts_t o;
    esg_plot_opts_default(&o);
    o.width = 600;
    o.height = 450;
    o.title = "a title";
    esg_error_t err = {0};
    ck_assert_int_eq(esg_plot_render(&b, 1, &o, file, NULL, &err), ESG_OK);
    int band = (int)(0.06 * 450);
    long red = count_rgb(file, 217, 0, 0, 0, 200, 250, 449);   /* x axis, 0.85 red */
    long blue = count_rgb(file, 0, 0, 217, 0, 200, 250, 449);
    long dark_top = count_dark(file, 100, 420, 0, band - 1);
    ck_assert_int_gt(red, 10);
    ck_assert_int_gt(blue, 10);
    ck_assert_int_gt(dark_top, 5);
    o.title = NULL;
    o.axes = 0;
    ck_assert_int_eq(esg_plot_render(&b, 1, &o, file, NULL, &err), ESG_OK);
    ck_assert_int_eq(count_rgb(file, 217, 0, 0, 0, 200, 250, 449), 0);
    ck_assert_int_eq(count_dark(file, 100, 420, 0, band - 1), 0);
    patch_free(p);
}
END_TEST

static Suite *plot_suite(void)
{
    Suite *s = suite_create("plot");
    TCase *tc = tcase_create("plot");
    tcase_add_checked_fixture(tc, setup, teardown);
    tcase_set_timeout(tc, 120);
    tcase_add_test(tc, png_every_mode);
    tcase_add_test(tc, png_sizes);
    tcase_add_test(tc, png_dense_grid);
    tcase_add_test(tc, svg_structure);
    tcase_add_test(tc, load_run_dir);
    tcase_add_test(tc, load_without_vtk);
    tcase_add_test(tc, load_mismatched_vtk);
    tcase_add_test(tc, cli);
    tcase_add_test(tc, bad_input);
    tcase_add_test(tc, auto_view_shows_every_block);
    tcase_add_test(tc, constant_control_shading);
    tcase_add_test(tc, axes_and_title);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(plot_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
