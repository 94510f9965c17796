/* bench_sweep_t5.c: the thesis' automatic-control sweeps on the T5 monkey
   saddle (METHOD §8, 27 x 27): C in {0, 0.05, 0.1, 0.2} with a = 0.5, and
   a in {0.1, 0.3, 0.5} with C = 0.2. One row per run: Newton iterations
   (and the first one with frozen control), the range of f + g, and the
   quality measures of METHOD §7. Figures, not a test. */
#include "esg_builtin.h"
#include "esg_patch.h"
#include "esg_quality.h"
#include "esg_solve.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>

/* One run; returns 0 and prints the row, or 1 after printing why not. */
static int run(const esg_surface_t *s, double C, double a)
{
    esg_error_t err = {0};
    esg_patch_t *p = esg_patch_new("saddle", s, 27, 27, &err);
    if (!p) {
        fprintf(stderr, "patch: %s\n", err.msg);
        return 1;
    }
    p->edge[ESG_IMIN] = (esg_edge_t){.kind = ESG_EDGE_ULINE, .value = -1.0};
    p->edge[ESG_IMAX] = (esg_edge_t){.kind = ESG_EDGE_ULINE, .value = 1.0};
    p->edge[ESG_JMIN] = (esg_edge_t){.kind = ESG_EDGE_VLINE, .value = -1.0};
    p->edge[ESG_JMAX] = (esg_edge_t){.kind = ESG_EDGE_VLINE, .value = 1.0};
    p->autoctl = (esg_autoctl_t){1, C, a, C, a};
    esg_solve_opts_t opt;
    esg_solve_opts_default(&opt);
    esg_solve_result_t res = {0};
    int rc = 1;
    if (esg_patch_init_tfi(p, &err) != ESG_OK ||
        esg_solve(&p, 1, NULL, 0, &opt, NULL, NULL, &res, &err) != ESG_OK || !res.converged) {
        printf("%5.2f %4.1f  failed: %s\n", C, a, err.msg);
        goto done;
    }
    int frozen = 0;
    for (size_t k = 0; k < res.nhist && !frozen; k++)
        if (res.hist[k].frozen)
            frozen = res.hist[k].iter;
    double lo = INFINITY, hi = -INFINITY;
    for (int k = 0; k < p->I * p->J; k++) {
        lo = fmin(lo, p->f[k] + p->g[k]);
        hi = fmax(hi, p->f[k] + p->g[k]);
    }
    esg_quality_t q;
    esg_quality_compute(p, &q);
    printf("%5.2f %4.1f %5d %6d %7.4f %7.4f %6zu %9.3e %9.3e %7.2f %7.2f %6.3f %6.2f %7.2f "
           "%7.3f\n",
           C, a, res.iterations, frozen, lo, hi, q.folded, q.area_min, q.area_max, q.orth_max,
           q.orth_rms, q.skew_max, q.aspect_max, q.stretch_max, res.t_total);
    rc = 0;
done:
    esg_solve_result_free(&res);
    esg_patch_destroy(&p);
    return rc;
}

int main(void)
{
    esg_error_t err = {0};
    esg_surface_t *s = NULL;
    if (esg_builtin_new("monkey_saddle", NULL, NULL, 0, &s, &err) != ESG_OK) {
        fprintf(stderr, "monkey_saddle: %s\n", err.msg);
        return 1;
    }
    static const double Cs[] = {0.0, 0.05, 0.1, 0.2}, as[] = {0.1, 0.3, 0.5};
    printf("T5 monkey saddle 27x27, automatic control (METHOD §4), solver defaults\n");
    printf("iters: Newton iterations; frozen: first iteration with frozen control (0: the\n"
           "residual fell from above freeze_tol to below tol in one step)\n");
    const char *head = "    C    a iters frozen  fg_min  fg_max folded  area_min  area_max "
                       "orthmax orthrms skewmx aspect stretch  time_s\n";
    int bad = 0;
    printf("\nsweep C, a = 0.5\n%s", head);
    for (size_t k = 0; k < sizeof Cs / sizeof Cs[0]; k++)
        bad |= run(s, Cs[k], 0.5);
    printf("\nsweep a, C = 0.2\n%s", head);
    for (size_t k = 0; k < sizeof as / sizeof as[0]; k++)
        bad |= run(s, 0.2, as[k]);
    esg_surface_destroy(&s);
    return bad;
}
