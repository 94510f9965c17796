/* bench_control.c: automatic control inside Newton (doc/METHOD.md §4)
   against the lagged control and against no control, side by side in one
   run: the T5 monkey saddle (C = 0.2, a = 0.5) at N x N on the default
   path (linear solver and sequencing auto), and warm re-solves after a 1%
   geometry change (the T3 swept wing 33x17, thickness 0.12 -> 0.1212, from
   the converged grid of the old wing). Each run is its own child process
   (bench_child.h: its peak RSS is its own); medians of 3 up to 257^2, one
   run above. Figures, not a test.

     bench_control [MAXN [ROWS]]   MAXN: largest N (129, 257 (default), 513,
                                   1025); ROWS: a comma list of newton,
                                   lagged, none (default all) */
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
    int ok, iters, coarse, levels, facs, frozen_level;
    long ctl_its;
    double frozen_at, t_total, residual;
    long maxrss_kb;
} sample_t;

enum { ROW_NEWTON, ROW_LAGGED, ROW_NONE };
static const char *const row_name[3] = {"newton", "lagged", "none"};

static void set_opts(esg_solve_opts_t *opt, int row)
{
    esg_solve_opts_default(opt);
    opt->control_coupled = row == ROW_NEWTON;
}

static void fill(sample_t *s, const esg_solve_result_t *res)
{
    s->ok = 1;
    s->iters = res->iterations;
    s->coarse = res->coarse_iterations;
    s->levels = res->levels;
    s->facs = res->factorizations;
    s->ctl_its = res->ctl_its;
    s->frozen_at = res->forced_freeze;
    s->frozen_level = res->forced_freeze_level;
    s->t_total = res->t_total;
    s->residual = res->residual;
}

static esg_patch_t *square(const esg_surface_t *s, int I, int J, double u0, double u1, double v0,
                           double v1, int row, esg_error_t *err)
{
    esg_patch_t *p = esg_patch_new("p", s, I, J, err);
    if (!p)
        return NULL;
    p->edge[ESG_IMIN] = (esg_edge_t){.kind = ESG_EDGE_ULINE, .value = u0};
    p->edge[ESG_IMAX] = (esg_edge_t){.kind = ESG_EDGE_ULINE, .value = u1};
    p->edge[ESG_JMIN] = (esg_edge_t){.kind = ESG_EDGE_VLINE, .value = v0};
    p->edge[ESG_JMAX] = (esg_edge_t){.kind = ESG_EDGE_VLINE, .value = v1};
    if (row != ROW_NONE)
        p->autoctl = (esg_autoctl_t){1, 0.2, 0.5, 0.2, 0.5};
    if (esg_patch_init_tfi(p, err) != ESG_OK)
        esg_patch_destroy(&p);
    return p;
}

typedef struct {
    int N, row, warm;
} arg_t;

static void t5_sample(const arg_t *a, sample_t *s)
{
    esg_error_t err = {0};
    esg_surface_t *surf = NULL;
    esg_patch_t *p = NULL;
    esg_solve_result_t res;
    esg_solve_opts_t opt;
    set_opts(&opt, a->row);
    if (esg_builtin_new("monkey_saddle", NULL, NULL, 0, &surf, &err) == ESG_OK &&
        (p = square(surf, a->N, a->N, -1, 1, -1, 1, a->row, &err)) &&
        esg_solve(&p, 1, NULL, 0, &opt, NULL, NULL, &res, &err) == ESG_OK) {
        fill(s, &res);
        esg_solve_result_free(&res);
    } else {
        fprintf(stderr, "bench_control T5 %dx%d %s: %s\n", a->N, a->N, row_name[a->row], err.msg);
    }
    esg_patch_destroy(&p);
    esg_surface_destroy(&surf);
}

/* T3 33x17 solved on the wing of thickness 0.12, then re-solved from that
   grid on the wing of thickness 0.1212: the second solve's figures. */
static void warm_sample(const arg_t *a, sample_t *s)
{
    esg_error_t err = {0};
    esg_param_t par[] = {{"sweep", 1}, {"p", 2}, {"t", 0.12}, {"span", 2}};
    esg_surface_t *w0 = NULL, *w1 = NULL;
    esg_patch_t *p = NULL, *q = NULL;
    esg_solve_result_t res;
    esg_solve_opts_t opt;
    set_opts(&opt, a->row);
    if (esg_builtin_new("wing_p1", NULL, par, 4, &w0, &err) != ESG_OK)
        goto out;
    par[2].value = 0.1212;
    if (esg_builtin_new("wing_p1", NULL, par, 4, &w1, &err) != ESG_OK ||
        !(p = square(w0, 33, 17, 0.1, 1, 0, 1, a->row, &err)) ||
        !(q = square(w1, 33, 17, 0.1, 1, 0, 1, a->row, &err)))
        goto out;
    if (esg_solve(&p, 1, NULL, 0, &opt, NULL, NULL, &res, &err) != ESG_OK)
        goto out;
    esg_solve_result_free(&res);
    memcpy(q->uv, p->uv, 2 * (size_t)p->I * (size_t)p->J * sizeof *q->uv);   /* warm start */
    if (esg_patch_evaluate(q, &err) != ESG_OK ||
        esg_solve(&q, 1, NULL, 0, &opt, NULL, NULL, &res, &err) != ESG_OK)
        goto out;
    fill(s, &res);
    esg_solve_result_free(&res);
out:
    if (!s->ok)
        fprintf(stderr, "bench_control warm T3 %s: %s\n", row_name[a->row], err.msg);
    esg_patch_destroy(&p);
    esg_patch_destroy(&q);
    esg_surface_destroy(&w0);
    esg_surface_destroy(&w1);
}

static void in_child(const void *arg, void *out)
{
    const arg_t *a = arg;
    sample_t *s = out;
    if (a->warm)
        warm_sample(a, s);
    else
        t5_sample(a, s);
    struct rusage ru;
    getrusage(RUSAGE_SELF, &ru);
    s->maxrss_kb = ru.ru_maxrss;
}

static int cmp_total(const void *a, const void *b)
{
    double x = ((const sample_t *)a)->t_total, y = ((const sample_t *)b)->t_total;
    return (x > y) - (x < y);
}

static sample_t median(int N, int row, int warm, int runs)
{
    sample_t s[3];
    for (int r = 0; r < runs; r++) {
        const arg_t a = {N, row, warm};
        bench_in_child(in_child, &a, &s[r], sizeof s[r]);
    }
    qsort(s, (size_t)runs, sizeof s[0], cmp_total);
    return s[runs / 2];
}

static void print_row(const char *what, int row, const sample_t *m, double t_none)
{
    if (!m->ok) {
        printf("%-16s %-7s failed\n", what, row_name[row]);
        return;
    }
    char frz[32] = "-";
    if (m->frozen_at > 0)
        snprintf(frz, sizeof frz, "%.2g@L%d", m->frozen_at, m->frozen_level);
    char ratio[16] = "";
    if (t_none > 0)
        snprintf(ratio, sizeof ratio, "%.2f", m->t_total / t_none);
    printf("%-16s %-7s %4d+%-3d %3d %5ld %10s %9.2e | %8.3f %6s %8.0f\n", what, row_name[row],
           m->iters, m->coarse, m->facs, m->ctl_its, frz, m->residual, m->t_total, ratio,
           m->maxrss_kb / 1024.0);
    fflush(stdout);
}

int main(int argc, char **argv)
{
    static const int sizes[] = {129, 257, 513, 1025};
    const int maxn = argc > 1 ? atoi(argv[1]) : 257;
    int want[3] = {1, 1, 1};
    if (argc > 2)
        for (int k = 0; k < 3; k++) {
            char buf[64], key[16];
            snprintf(buf, sizeof buf, ",%s,", argv[2]);
            snprintf(key, sizeof key, ",%s,", row_name[k]);
            want[k] = strstr(buf, key) != NULL;
        }
    printf("automatic control: newton (inside Newton) / lagged (recomputed, frozen) / none;\n"
           "its = finest+coarser Newton iterations, fac = factorizations (finest), gmres = "
           "control GMRES iterations (finest), frozen = control_frozen_at@level;\n"
           "ratio = total / the same case without control; medians of 3 up to 257^2\n");
    printf("%-16s %-7s %8s %3s %5s %10s %9s | %8s %6s %8s\n", "case", "control", "its", "fac",
           "gmres", "frozen", "residual", "total s", "ratio", "RSS MB");
    for (int z = 0; z < 4 && sizes[z] <= maxn; z++) {
        const int N = sizes[z], runs = N <= 257 ? 3 : 1;
        char what[32];
        snprintf(what, sizeof what, "T5 %dx%d", N, N);
        sample_t m[3] = {{0}};
        for (int row = 2; row >= 0; row--)   /* none first: the ratio's denominator */
            if (want[row])
                m[row] = median(N, row, 0, runs);
        for (int row = 0; row < 3; row++)
            if (want[row])
                print_row(what, row, &m[row], row == ROW_NONE ? 0 : m[ROW_NONE].t_total);
    }
    for (int row = 0; row < 3; row++)
        if (want[row]) {
            const sample_t m = median(0, row, 1, 3);
            print_row("T3 warm +1% t", row, &m, 0);
        }
    printf("targets (issue 15): T5 129^2 and 257^2 ratio <= 1.5, fine-level iterations <= 8, "
           "no frozen; warm re-solve <= 3 iterations; T5 1025^2 <= 90 s, <= 8 GB\n");
    return 0;
}
