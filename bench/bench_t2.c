/* bench_t2.c: the T2 wing (physical space, f = g = 1) at growing sizes:
   Newton iterations, time per phase per iteration, total, peak RSS, and the
   fitted exponent of total time against node count. Figures, not a test.
   Both paths use the direct solver (UMFPACK); bench_scale compares it with
   Krylov-AMG. Two solver paths run side by side at every size:
     exact    one factorization per Newton iteration, no grid sequencing;
     default  the solver's defaults: chord steps near convergence and grid
              sequencing above esg_solve_opts_t.seq_min_nodes.
   Each run is its own child process so that its peak RSS is its own; the
   time is the median of several runs, the two paths interleaved. */
#include "bench_child.h"
#include "esg_builtin.h"
#include "esg_patch.h"
#include "esg_solve.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>

typedef struct {
    int iters, coarse, levels, facs;
    double t_eval, t_asm, t_sym, t_num, t_solve, t_total;
    long maxrss_kb;
    int ok;
} sample_t;

static sample_t run_once(int I, int J, int exact)
{
    sample_t s = {0};
    esg_error_t err = {0};
    esg_surface_t *surf = NULL;
    if (esg_builtin_new("wing_p1", NULL, NULL, 0, &surf, &err) != ESG_OK)
        return s;
    esg_patch_t *p = esg_patch_new("wing", surf, I, J, &err);
    p->edge[ESG_IMIN] = (esg_edge_t){.kind = ESG_EDGE_ULINE, .value = 0.1};
    p->edge[ESG_IMAX] = (esg_edge_t){.kind = ESG_EDGE_ULINE, .value = 1.0};
    p->edge[ESG_JMIN] = (esg_edge_t){.kind = ESG_EDGE_VLINE, .value = 0.0};
    p->edge[ESG_JMAX] = (esg_edge_t){.kind = ESG_EDGE_VLINE, .value = 1.0};
    esg_solve_result_t res;
    esg_solve_opts_t opt;
    esg_solve_opts_default(&opt);
    opt.linear = ESG_LINEAR_DIRECT;   /* this table is the direct solver's (bench_scale: Krylov) */
    if (exact) {
        opt.chord = 0;
        opt.sequencing = 0;
    }
    if (esg_patch_init_tfi(p, &err) == ESG_OK &&
        esg_solve(&p, 1, NULL, 0, &opt, NULL, NULL, &res, &err) == ESG_OK) {
        s.ok = 1;
        s.iters = res.iterations;
        s.coarse = res.coarse_iterations;
        s.levels = res.levels;
        s.facs = res.factorizations;
        s.t_eval = res.t_eval;
        s.t_asm = res.t_assemble;
        s.t_sym = res.t_symbolic;
        s.t_num = res.t_numeric;
        s.t_solve = res.t_solve;
        s.t_total = res.t_total;
        esg_solve_result_free(&res);
    } else {
        fprintf(stderr, "bench_t2 %dx%d: %s\n", I, J, err.msg);
    }
    esg_patch_destroy(&p);
    esg_surface_destroy(&surf);
    struct rusage ru;
    getrusage(RUSAGE_SELF, &ru);
    s.maxrss_kb = ru.ru_maxrss;
    return s;
}

typedef struct {
    int I, J, exact;
} sample_arg_t;

static void sample_in_child(const void *arg, void *out)
{
    const sample_arg_t *x = arg;
    *(sample_t *)out = run_once(x->I, x->J, x->exact);
}

/* One run in a child process (bench_child.h): its peak RSS is its own. */
static sample_t run_child(int I, int J, int exact)
{
    const sample_arg_t a = {I, J, exact};
    sample_t s;
    bench_in_child(sample_in_child, &a, &s, sizeof s);
    return s;
}

static int cmp_total(const void *a, const void *b)
{
    double x = ((const sample_t *)a)->t_total, y = ((const sample_t *)b)->t_total;
    return (x > y) - (x < y);
}

static void print_row(const char *mode, int I, int J, int runs, const sample_t *m,
                      double one_fac)
{
    double f = m->facs > 0 ? m->facs : 1;
    printf("%4dx%-4d %-7s %4d %4d+%-3d %3d %2d | %7.3f %7.3f %7.3f %7.3f | %8.2f %8.3f %6.2f %8.1f\n",
           I, J, mode, runs, m->iters, m->coarse, m->facs, m->levels, 1e3 * m->t_eval / f,
           1e3 * m->t_asm / f, 1e3 * m->t_num / f, 1e3 * m->t_solve / f, 1e3 * m->t_sym,
           m->t_total, m->t_total / (m->iters * one_fac), m->maxrss_kb / 1024.0);
}

int main(int argc, char **argv)
{
    static const int sizes[][2] = {{33, 17}, {65, 33}, {129, 65}, {257, 129}, {513, 257}};
    const int nsizes = argc > 1 ? atoi(argv[1]) : 5;
    double lx[5], ly[2][5];
    int nfit = 0;
    printf("T2 wing, physical space, f = g = 1, UMFPACK dl (AMD ordering, no iterative "
           "refinement), OpenBLAS; medians\n");
    printf("its = Newton iterations on the finest level + on coarser levels; fac = numeric "
           "factorizations on the finest level; lv = sequencing levels\n");
    printf("phase columns (ms) are phase times summed over all levels / fac; ratio = total / "
           "(finest iterations x one finest factorization of the exact path)\n");
    printf("%-9s %-7s %4s %8s %3s %2s | %7s %7s %7s %7s | %8s %8s %6s %8s\n", "grid", "path",
           "runs", "its", "fac", "lv", "eval", "assem", "numfac", "solve", "symb ms",
           "total s", "ratio", "RSS MB");
    for (int z = 0; z < nsizes && z < 5; z++) {
        int I = sizes[z][0], J = sizes[z][1];
        int runs = z < 3 ? 7 : z < 4 ? 5 : 3;
        sample_t s[2][7];
        for (int r = 0; r < runs; r++)
            for (int e = 0; e < 2; e++)
                s[e][r] = run_child(I, J, !e);
        sample_t m[2];
        for (int e = 0; e < 2; e++) {
            qsort(s[e], (size_t)runs, sizeof s[e][0], cmp_total);
            m[e] = s[e][runs / 2];
            if (!m[e].ok) {
                printf("%dx%d: failed\n", I, J);
                return 1;
            }
        }
        double one_fac = m[0].t_num / m[0].facs;
        print_row("exact", I, J, runs, &m[0], one_fac);
        print_row("default", I, J, runs, &m[1], one_fac);
        lx[nfit] = log((double)I * J);
        for (int e = 0; e < 2; e++)
            ly[e][nfit] = log(m[e].t_total);
        nfit++;
    }
    for (int e = 0; e < 2 && nfit >= 2; e++) {
        double mx = 0, my = 0, sxx = 0, sxy = 0;
        for (int k = 0; k < nfit; k++) {
            mx += lx[k] / nfit;
            my += ly[e][k] / nfit;
        }
        for (int k = 0; k < nfit; k++) {
            sxx += (lx[k] - mx) * (lx[k] - mx);
            sxy += (lx[k] - mx) * (ly[e][k] - my);
        }
        printf("%-7s fitted exponent of total time vs nodes: %.2f\n", e ? "default" : "exact",
               sxy / sxx);
    }
    printf("targets: 129x65 total <= 0.5 s; 513x257 ratio <= 1.3\n");
    return 0;
}
