/* esg_plot_cli.c: `esg plot OUTDIR --png F.png ...`, the command-line face
   of esg_plot (client/esg.c dispatches to esg_plot_main). */
#include "esg_plot.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define PROG "esg plot"

static void usage(FILE *fp)
{
    fprintf(fp,
            "usage: esg plot OUTDIR [--png FILE.png] [--svg FILE.svg] [--az DEG] [--el DEG]\n"
            "                [--color f+g|quality|block|none] [--uv] [--size WxH]\n"
            "                [--title TEXT] [--no-axes]\n"
            "  draws the grid of an `esgd run --out OUTDIR` folder (grid.xyz, and u, v, f, g\n"
            "  from grid.vtm when present); at least one of --png, --svg.\n"
            "  --az, --el   view direction in degrees (default: chosen from the grid so\n"
            "               that every block shows; -60, 30 when that does)\n"
            "  --color      cell shading: f+g (default when OUTDIR has f, g; by block, or\n"
            "               quality for one block, when f + g is the same everywhere),\n"
            "               quality (|angle between grid lines - 90| in degrees), block\n"
            "               (a colour and a legend entry per block), none\n"
            "  --title      the title (default: the case name in OUTDIR/report.json)\n"
            "  --no-axes    no x, y, z triad (u, v ranges with --uv)\n"
            "  --uv         draw the (u,v) parameter plane instead of the surface\n"
            "  --size       picture size in pixels (PNG) or points (SVG), default 1200x900\n"
            "  exit 0 on success, 1 when OUTDIR cannot be read or a file not written,\n"
            "  2 on a usage error.\n");
}

/* a finite number, all of s */
static int parse_num(const char *s, double *v)
{
    char *end;
    *v = strtod(s, &end);
    return end != s && *end == '\0' && isfinite(*v);
}

/* The "name" of DIR/report.json (its first 64 KiB), or NULL. */
static const char *case_name(const char *dir, char *out, size_t n)
{
    char path[4096];
    snprintf(path, sizeof path, "%s/report.json", dir);
    FILE *fp = fopen(path, "rb");
    if (!fp)
        return NULL;
    static char buf[65536];
    size_t len = fread(buf, 1, sizeof buf - 1, fp);
    fclose(fp);
    buf[len] = '\0';
    const char *k = strstr(buf, "\"name\":");
    if (!k)
        k = strstr(buf, "\"name\": ");
    const char *q = k ? strchr(k + 6, '"') : NULL;
    const char *e = q ? strchr(q + 1, '"') : NULL;
    if (!e || e - q - 1 <= 0 || (size_t)(e - q - 1) >= n || memchr(q + 1, '\\', (size_t)(e - q - 1)))
        return NULL;
    memcpy(out, q + 1, (size_t)(e - q - 1));
    out[e - q - 1] = '\0';
    return out;
}

int esg_plot_main(int argc, char **argv)
{
    const char *dir = NULL, *png = NULL, *svg = NULL, *title = NULL;
    esg_plot_opts_t o;
    esg_plot_opts_default(&o);
    int color_given = 0;
    for (int k = 1; k < argc; k++) {
        const char *a = argv[k];
        if (strcmp(a, "-h") == 0 || strcmp(a, "--help") == 0) {
            usage(stdout);
            return 0;
        } else if (strcmp(a, "--uv") == 0) {
            o.uv = 1;
        } else if (strcmp(a, "--no-axes") == 0) {
            o.axes = 0;
        } else if (strcmp(a, "--png") == 0 || strcmp(a, "--svg") == 0 ||
                   strcmp(a, "--az") == 0 || strcmp(a, "--el") == 0 ||
                   strcmp(a, "--color") == 0 || strcmp(a, "--size") == 0 ||
                   strcmp(a, "--title") == 0) {
            if (k + 1 >= argc) {
                fprintf(stderr, PROG ": %s needs a value\n", a);
                usage(stderr);
                return 2;
            }
            const char *v = argv[++k];
            double x;
            if (strcmp(a, "--png") == 0) {
                png = v;
            } else if (strcmp(a, "--svg") == 0) {
                svg = v;
            } else if (strcmp(a, "--title") == 0) {
                title = v;
            } else if (strcmp(a, "--az") == 0 || strcmp(a, "--el") == 0) {
                if (!parse_num(v, &x)) {
                    fprintf(stderr, PROG ": %s needs a number of degrees, got '%s'\n", a, v);
                    return 2;
                }
                *(a[2] == 'a' ? &o.az : &o.el) = x;
                o.auto_view = 0;
            } else if (strcmp(a, "--color") == 0) {
                color_given = 1;
                if (strcmp(v, "f+g") == 0)
                    o.color = ESG_PLOT_COLOR_FG;
                else if (strcmp(v, "quality") == 0)
                    o.color = ESG_PLOT_COLOR_QUALITY;
                else if (strcmp(v, "none") == 0)
                    o.color = ESG_PLOT_COLOR_NONE;
                else if (strcmp(v, "block") == 0)
                    o.color = ESG_PLOT_COLOR_BLOCK;
                else {
                    fprintf(stderr, PROG ": --color must be f+g, quality, block or none, got '%s'\n",
                            v);
                    return 2;
                }
            } else {
                int w, h;
                char tail;
                if (sscanf(v, "%dx%d%c", &w, &h, &tail) != 2 || w < 16 || h < 16 || w > 16384 ||
                    h > 16384) {
                    fprintf(stderr, PROG ": --size must be WxH, 16..16384 each, got '%s'\n", v);
                    return 2;
                }
                o.width = w;
                o.height = h;
            }
        } else if (a[0] == '-' && a[1] != '\0') {
            fprintf(stderr, PROG ": unknown option '%s'\n", a);
            usage(stderr);
            return 2;
        } else if (!dir) {
            dir = a;
        } else {
            fprintf(stderr, PROG ": more than one folder ('%s', '%s')\n", dir, a);
            return 2;
        }
    }
    if (!dir || (!png && !svg)) {
        fprintf(stderr, PROG ": %s\n", !dir ? "no OUTDIR given" : "no --png or --svg given");
        usage(stderr);
        return 2;
    }
    esg_error_t err = {0};
    esg_plot_grid_t g;
    if (esg_plot_load_dir(dir, &g, &err) != ESG_OK) {
        fprintf(stderr, PROG ": %s: %s\n", dir, err.msg);
        return 1;
    }
    if (!g.extra && o.uv) {
        fprintf(stderr, PROG ": %s: --uv needs grid.vtm with u, v (none usable)\n", dir);
        esg_plot_grid_free(&g);
        return 1;
    }
    if (!g.extra && o.color == ESG_PLOT_COLOR_FG) {
        if (color_given) {
            fprintf(stderr, PROG ": %s: --color f+g needs grid.vtm with f, g (none usable)\n",
                    dir);
            esg_plot_grid_free(&g);
            return 1;
        }
        o.color = ESG_PLOT_COLOR_QUALITY;
    }
    char name[96];
    o.title = title ? title : case_name(dir, name, sizeof name);
    int rc = esg_plot_render(g.b, g.nb, &o, png, svg, &err) == ESG_OK ? 0 : 1;
    if (rc)
        fprintf(stderr, PROG ": %s\n", err.msg);
    esg_plot_grid_free(&g);
    return rc;
}
