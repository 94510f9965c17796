/* bench_untangle.c: the untangling stage on T4 (the wavy edge, whose
   elliptic grid folds) at growing sizes: the elliptic solve alone and with
   the stage, side by side (interleaved runs, each its own child process so
   that its peak RSS is its own); medians. Figures, not a test.
   Usage: bench_untangle [RUNS]   (default 3; the largest size runs once) */
#include "bench_child.h"
#include "esg_builtin.h"
#include "esg_patch.h"
#include "esg_quality.h"
#include "esg_solve.h"

#include <stdio.h>
#include <stdlib.h>
#include <sys/resource.h>

typedef struct {
    int ok, iters, untangle_its, converged;
    size_t folded_before, folded;
    double t_total, t_untangle, area_max, stretch_max;
    long maxrss_kb;
} sample_t;

static sample_t run_once(int I, int J, int untangle)
{
    sample_t s = {0};
    esg_error_t err = {0};
    esg_param_t dom[1] = {{"umax", 6}};
    esg_surface_t *saddle = NULL, *wavy = NULL;
    esg_patch_t *p = NULL;
    if (esg_builtin_new("saddle", NULL, dom, 1, &saddle, &err) != ESG_OK ||
        esg_builtin_new("wavy_plane", NULL, NULL, 0, &wavy, &err) != ESG_OK ||
        !(p = esg_patch_new("t4", saddle, I, J, &err)))
        goto out;
    p->edge[ESG_IMIN] = (esg_edge_t){.kind = ESG_EDGE_ULINE, .value = -3};
    p->edge[ESG_IMAX] = (esg_edge_t){.kind = ESG_EDGE_INTERSECT, .other = wavy};
    p->edge[ESG_JMIN] = (esg_edge_t){.kind = ESG_EDGE_VLINE, .value = -1};
    p->edge[ESG_JMAX] = (esg_edge_t){.kind = ESG_EDGE_VLINE, .value = 1};
    esg_solve_opts_t opt;
    esg_solve_opts_default(&opt);
    opt.untangle = untangle;
    esg_solve_result_t res;
    if (esg_patch_init_tfi(p, &err) == ESG_OK &&
        esg_solve(&p, 1, NULL, 0, &opt, NULL, NULL, &res, &err) == ESG_OK) {
        esg_quality_t q;
        esg_quality_compute(p, &q);
        s.ok = 1;
        s.iters = res.iterations;
        s.untangle_its = res.untangle_its;
        s.converged = res.untangle_converged;
        s.folded_before = untangle ? res.folded_elliptic : q.folded;
        s.folded = q.folded;
        s.t_total = res.t_total;
        s.t_untangle = res.t_untangle;
        s.area_max = q.area_max;
        s.stretch_max = q.stretch_max;
        esg_solve_result_free(&res);
    }
out:
    if (!s.ok)
        fprintf(stderr, "bench_untangle %dx%d: %s\n", I, J, err.msg);
    esg_patch_destroy(&p);
    esg_surface_destroy(&wavy);
    esg_surface_destroy(&saddle);
    struct rusage ru;
    getrusage(RUSAGE_SELF, &ru);
    s.maxrss_kb = ru.ru_maxrss;
    return s;
}

typedef struct {
    int I, J, untangle;
} sample_arg_t;

static void sample_in_child(const void *arg, void *out)
{
    const sample_arg_t *x = arg;
    *(sample_t *)out = run_once(x->I, x->J, x->untangle);
}

/* One run in a child process (bench_child.h): its peak RSS is its own. */
static sample_t run_child(int I, int J, int untangle)
{
    const sample_arg_t a = {I, J, untangle};
    sample_t s;
    bench_in_child(sample_in_child, &a, &s, sizeof s);
    return s;
}

static int by_total(const void *a, const void *b)
{
    const double x = ((const sample_t *)a)->t_total, y = ((const sample_t *)b)->t_total;
    return (x > y) - (x < y);
}

int main(int argc, char **argv)
{
    static const int sizes[][2] = {{21, 11}, {41, 21}, {81, 81}, {81, 161}};
    const int nsizes = (int)(sizeof sizes / sizeof sizes[0]);
    int runs = argc > 1 ? atoi(argv[1]) : 3;
    if (runs < 1 || runs > 15)
        runs = 3;
    printf("T4 wavy edge: the elliptic solve (untangle off) against the same with the "
           "untangling stage (default, size weight 1); medians of the runs\n");
    printf("%-8s %4s | %9s %8s | %9s %9s %7s %9s %5s | %9s %9s | %8s %8s\n", "grid", "runs",
           "elliptic", "RSS MB", "with", "stage s", "its", "folds", "conv", "area max",
           "stretch", "RSS MB", "ratio");
    for (int z = 0; z < nsizes; z++) {
        const int I = sizes[z][0], J = sizes[z][1], nr = z + 1 < nsizes ? runs : 1;
        sample_t s[2][15];
        for (int r = 0; r < nr; r++)
            for (int u = 0; u < 2; u++)
                s[u][r] = run_child(I, J, u);
        sample_t m[2];
        for (int u = 0; u < 2; u++) {
            qsort(s[u], (size_t)nr, sizeof s[u][0], by_total);
            m[u] = s[u][nr / 2];
        }
        if (!m[0].ok || !m[1].ok) {
            printf("%dx%d: failed\n", I, J);
            continue;
        }
        char folds[32];
        snprintf(folds, sizeof folds, "%zu->%zu", m[1].folded_before, m[1].folded);
        printf("%3dx%-4d %4d | %9.3f %8.1f | %9.3f %9.3f %7d %9s %5s | %9.4f %9.1f | %8.1f "
               "%8.1f\n",
               I, J, nr, m[0].t_total, m[0].maxrss_kb / 1024.0, m[1].t_total, m[1].t_untangle,
               m[1].untangle_its, folds, m[1].converged ? "yes" : "no", m[1].area_max,
               m[1].stretch_max, m[1].maxrss_kb / 1024.0, m[1].t_total / m[0].t_total);
    }
    printf("ratio = with / elliptic (total solve time); its = L-BFGS + Newton iterations of "
           "the stage; area and stretch: the untangled grid's largest\n");
    return 0;
}
