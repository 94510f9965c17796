/* bench_scale.c: how the solver paths scale (issue 7): a T2-type wing
   (wing_p1, u in [0.1, 1], f = g = 1) and the monkey saddle with automatic
   control (C = 0.2, a = 0.5) at N x N nodes, N = 129, 257, 513 (1025 on
   request), for each linear-solver path:
     direct      UMFPACK, no grid sequencing (chord steps as by default);
     direct+seq  UMFPACK with grid sequencing;
     krylov      GMRES + BoomerAMG (inexact Newton), no sequencing;
     krylov+seq  GMRES + BoomerAMG with grid sequencing.
   Per run: Newton iterations (finest + coarser levels), Krylov iterations
   (finest level), time per phase (summed over the run), total, peak RSS,
   fallbacks to direct; then the fitted exponent of total time against node
   count per path. Each run is its own child process (its peak RSS is its
   own); times are medians of 3 runs up to 257^2, single runs above.
   Figures, not a test.

     bench_scale [MAXN [PATHS [CASES]]]
                                  MAXN: largest N (default 513; 1025 for the
                                  million-node figure); PATHS: a comma list
                                  of the path names above (default all; the
                                  direct paths are skipped above 513);
                                  CASES: wing, saddle or wing,saddle (the
                                  default)
   The exponent is fitted over every size, and again from 257^2 up (the
   issue's range). */
#include "bench_child.h"
#include "esg_builtin.h"
#include "esg_linsolve.h"
#include "esg_patch.h"
#include "esg_solve.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>

typedef struct {
    int iters, coarse, levels, facs, fallbacks;
    long lin_its;
    double t_eval, t_asm, t_sym, t_num, t_solve, t_total, residual;
    long maxrss_kb;
    int ok;
} sample_t;

static const char *const path_name[4] = {"direct", "direct+seq", "krylov", "krylov+seq"};

static sample_t run_once(int wing, int N, int path)
{
    sample_t s = {0};
    esg_error_t err = {0};
    esg_surface_t *surf = NULL;
    if (esg_builtin_new(wing ? "wing_p1" : "monkey_saddle", NULL, NULL, 0, &surf, &err) !=
        ESG_OK)
        return s;
    esg_patch_t *p = esg_patch_new("p", surf, N, N, &err);
    const double u0 = wing ? 0.1 : -1, v0 = wing ? 0 : -1;
    p->edge[ESG_IMIN] = (esg_edge_t){.kind = ESG_EDGE_ULINE, .value = u0};
    p->edge[ESG_IMAX] = (esg_edge_t){.kind = ESG_EDGE_ULINE, .value = 1.0};
    p->edge[ESG_JMIN] = (esg_edge_t){.kind = ESG_EDGE_VLINE, .value = v0};
    p->edge[ESG_JMAX] = (esg_edge_t){.kind = ESG_EDGE_VLINE, .value = 1.0};
    if (!wing)
        p->autoctl = (esg_autoctl_t){1, 0.2, 0.5, 0.2, 0.5};
    esg_solve_result_t res;
    esg_solve_opts_t opt;
    esg_solve_opts_default(&opt);
    opt.sequencing = path & 1;
    opt.linear = path & 2 ? ESG_LINEAR_KRYLOV : ESG_LINEAR_DIRECT;
    if (esg_patch_init_tfi(p, &err) == ESG_OK &&
        esg_solve(&p, 1, NULL, 0, &opt, NULL, NULL, &res, &err) == ESG_OK) {
        s.ok = 1;
        s.iters = res.iterations;
        s.coarse = res.coarse_iterations;
        s.levels = res.levels;
        s.facs = res.factorizations;
        s.fallbacks = res.lin_fallbacks;
        s.lin_its = res.lin_its;
        s.t_eval = res.t_eval;
        s.t_asm = res.t_assemble;
        s.t_sym = res.t_symbolic;
        s.t_num = res.t_numeric;
        s.t_solve = res.t_solve;
        s.t_total = res.t_total;
        s.residual = res.residual;
        esg_solve_result_free(&res);
    } else {
        fprintf(stderr, "bench_scale %s %dx%d %s: %s\n", wing ? "wing" : "saddle", N, N,
                path_name[path], err.msg);
    }
    esg_patch_destroy(&p);
    esg_surface_destroy(&surf);
    struct rusage ru;
    getrusage(RUSAGE_SELF, &ru);
    s.maxrss_kb = ru.ru_maxrss;
    return s;
}

typedef struct {
    int wing, N, path;
} sample_arg_t;

static void sample_in_child(const void *arg, void *out)
{
    const sample_arg_t *x = arg;
    *(sample_t *)out = run_once(x->wing, x->N, x->path);
}

/* One run in a child process (bench_child.h): its peak RSS is its own. */
static sample_t run_child(int wing, int N, int path)
{
    const sample_arg_t a = {wing, N, path};
    sample_t s;
    bench_in_child(sample_in_child, &a, &s, sizeof s);
    return s;
}

static int cmp_total(const void *a, const void *b)
{
    double x = ((const sample_t *)a)->t_total, y = ((const sample_t *)b)->t_total;
    return (x > y) - (x < y);
}

int main(int argc, char **argv)
{
    static const int sizes[] = {129, 257, 513, 1025};
    const int maxn = argc > 1 ? atoi(argv[1]) : 513;
    int want[4] = {1, 1, 1, 1};
    if (argc > 2)
        for (int k = 0; k < 4; k++) {
            char buf[64];
            snprintf(buf, sizeof buf, ",%s,", argv[2]);
            char key[32];
            snprintf(key, sizeof key, ",%s,", path_name[k]);
            want[k] = strstr(buf, key) != NULL;
        }
    const char *cases = argc > 3 ? argv[3] : "wing,saddle";
    const int krylov = esg_lin_available(ESG_LINEAR_KRYLOV);
    printf("scaling of the solver paths; tol 1e-10 (scaled residual); times in s summed over "
           "the run; medians of 3 up to 257^2, 1 run above\n");
    printf("its = Newton iterations finest+coarser; kits = Krylov iterations (finest); fb = "
           "fallbacks to direct; setup = factorization or AMG setup\n");
    printf("%-6s %-9s %-10s %6s %6s %3s | %6s %6s %6s %7s %7s | %7s %8s\n", "case", "grid",
           "path", "its", "kits", "fb", "eval", "assem", "symb", "setup", "solve", "total",
           "RSS MB");
    for (int wing = 1; wing >= 0; wing--) {
        if (!strstr(cases, wing ? "wing" : "saddle"))
            continue;
        double lx[4][4], ly[4][4];
        int nfit[4] = {0};
        for (int z = 0; z < 4 && sizes[z] <= maxn; z++) {
            const int N = sizes[z], runs = N <= 257 ? 3 : 1;
            for (int path = 0; path < 4; path++) {
                if (!want[path] || ((path & 2) && !krylov) || (!(path & 2) && N > 513))
                    continue;
                sample_t s[3];
                for (int r = 0; r < runs; r++)
                    s[r] = run_child(wing, N, path);
                qsort(s, (size_t)runs, sizeof s[0], cmp_total);
                const sample_t *m = &s[runs / 2];
                if (!m->ok) {
                    printf("%-6s %4dx%-4d %-10s failed\n", wing ? "wing" : "saddle", N, N,
                           path_name[path]);
                    continue;
                }
                printf("%-6s %4dx%-4d %-10s %3d+%-2d %6ld %3d | %6.2f %6.2f %6.2f %7.2f %7.2f "
                       "| %7.2f %8.0f\n",
                       wing ? "wing" : "saddle", N, N, path_name[path], m->iters, m->coarse,
                       m->lin_its, m->fallbacks, m->t_eval, m->t_asm, m->t_sym, m->t_num,
                       m->t_solve, m->t_total, m->maxrss_kb / 1024.0);
                fflush(stdout);
                lx[path][nfit[path]] = log((double)N * N);
                ly[path][nfit[path]] = log(m->t_total);
                nfit[path]++;
            }
        }
        for (int path = 0; path < 4; path++)
            for (int from = 0; from < 2; from++) {
                /* from 0: every size; 1: from 257^2 (the first size dropped) */
                const int k = nfit[path] - from;
                const double *X = lx[path] + from, *Y = ly[path] + from;
                if (k < 2 || (from && lx[path][0] > log(129.0 * 129.0) + 1e-9))
                    continue;
                double mx = 0, my = 0, sxx = 0, sxy = 0;
                for (int i = 0; i < k; i++) {
                    mx += X[i] / k;
                    my += Y[i] / k;
                }
                for (int i = 0; i < k; i++) {
                    sxx += (X[i] - mx) * (X[i] - mx);
                    sxy += (X[i] - mx) * (Y[i] - my);
                }
                printf("%-6s %-10s fitted exponent of total time vs nodes (%d sizes%s): %.2f\n",
                       wing ? "wing" : "saddle", path_name[path], k,
                       from ? ", from 257^2" : "", sxy / sxx);
            }
    }
    printf("targets: 1025x1025 <= 60 s and <= 4 GB; best path N^1.15 or better from 257^2\n");
    return 0;
}
