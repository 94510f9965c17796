/* jacobian_harness.h: the analytic Jacobian of a whole grid system against
   central differences, shared by the Check suites (test_solve,
   test_multiblock, test_curve). Include once, after check.h and esg_solve.h. */
#ifndef JACOBIAN_HARNESS_H
#define JACOBIAN_HARNESS_H

#include <math.h>
#include <stdio.h>
#include <stdlib.h>

/* Analytic Jacobian of the whole system against central differences, at a
   perturbed state (so that no equation is trivially satisfied). */
static double jacobian_error_in(esg_patch_t **p, size_t np, const esg_shared_t *sh, size_t nsh,
                                esg_space space)
{
    esg_error_t err = {0};
    esg_solve_opts_t opt;
    esg_solve_opts_default(&opt);
    opt.space = space;
    esg_system_t *S = esg_system_new(p, np, sh, nsh, &opt, &err);
    ck_assert_msg(S, "%s", err.msg);
    size_t n = esg_system_size(S);
    double *x = malloc(n * sizeof *x), *R = malloc(n * sizeof *R);
    double *Rp = malloc(n * sizeof *Rp), *Rm = malloc(n * sizeof *Rm);
    double *Ja = calloc(n * n, sizeof *Ja), *Jf = calloc(n * n, sizeof *Jf);
    esg_system_get_x(S, x);
    srand(7);
    for (size_t c = 0; c < n; c++)
        x[c] += 1e-3 * ((double)rand() / RAND_MAX - 0.5);
    esg_system_clamp(S, x);
    /* and away from the domain's border, for the central differences */
    double *y = malloc(n * sizeof *y);
    for (size_t c = 0; c < n; c++)
        y[c] = x[c] + 1e-5;
    esg_system_clamp(S, y);
    for (size_t c = 0; c < n; c++)
        if (y[c] < x[c] + 1e-5)
            x[c] -= 1e-5;
    for (size_t c = 0; c < n; c++)
        y[c] = x[c] - 1e-5;
    esg_system_clamp(S, y);
    for (size_t c = 0; c < n; c++)
        if (y[c] > x[c] - 1e-5)
            x[c] += 1e-5;
    free(y);
    esg_triplets_t T;
    ck_assert_msg(esg_system_set_x(S, x, &err) == ESG_OK, "%s", err.msg);
    ck_assert_msg(esg_system_eval(S, R, &T, &err) == ESG_OK, "%s", err.msg);
    for (size_t k = 0; k < T.nz; k++)
        Ja[(size_t)T.row[k] * n + (size_t)T.col[k]] += T.val[k];
    for (size_t c = 0; c < n; c++) {
        double x0 = x[c], hstep = 1e-6 * fmax(1.0, fabs(x0));
        x[c] = x0 + hstep;
        ck_assert(esg_system_set_x(S, x, &err) == ESG_OK);
        ck_assert(esg_system_eval(S, Rp, NULL, &err) == ESG_OK);
        x[c] = x0 - hstep;
        ck_assert(esg_system_set_x(S, x, &err) == ESG_OK);
        ck_assert(esg_system_eval(S, Rm, NULL, &err) == ESG_OK);
        x[c] = x0;
        for (size_t r = 0; r < n; r++)
            Jf[r * n + c] = (Rp[r] - Rm[r]) / (2 * hstep);
    }
    double worst = 0;
    for (size_t r = 0; r < n; r++) {
        double scale = 0, diff = 0;
        for (size_t c = 0; c < n; c++) {
            scale = fmax(scale, fabs(Ja[r * n + c]));
            diff = fmax(diff, fabs(Ja[r * n + c] - Jf[r * n + c]));
        }
        ck_assert_msg(scale > 0, "row %zu of the Jacobian is empty", r);
        worst = fmax(worst, diff / scale);
        if (getenv("JDEBUG") && diff > 1e-6 * scale)
            for (size_t c = 0; c < n; c++)
                if (fabs(Ja[r * n + c] - Jf[r * n + c]) > 1e-6 * scale)
                    printf("  row %zu col %zu: analytic %.6g fd %.6g\n", r, c, Ja[r * n + c],
                           Jf[r * n + c]);
    }
    free(x);
    free(R);
    free(Rp);
    free(Rm);
    free(Ja);
    free(Jf);
    esg_system_destroy(&S);
    return worst;
}

#endif
