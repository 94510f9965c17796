/* esg_run.c: `esgd run CASE.json --out DIR`: load a case, TFI, solve in
   process (every patch and shared edge in one system), write report.json,
   grid.xyz (Plot3D), grid.vtm/.vts and grid.cgns. With --solver petsc
   under mpirun, every process runs the same Newton iteration and shares
   the linear solves (esg_lin_dist_begin); only rank 0 prints and writes. */
#include "esg_run.h"

#include "esg_case.h"
#include "esg_report.h"
#include "esg_cgns.h"
#include "esg_file.h"
#include "esg_json.h"
#include "esg_linsolve.h"
#include "esg_writer.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define PROG "esgd run"

static void usage(FILE *fp)
{
    fprintf(fp,
            "usage: esgd run CASE.json --out DIR [--format binary|ascii|zlib] [--quiet]\n"
            "                [--solver auto|direct|krylov|petsc] [--part-stats]\n"
            "                [-- PETSC-OPTIONS...]\n"
            "  solves CASE.json in process and writes DIR/report.json, DIR/grid.xyz\n"
            "  (Plot3D; DIR/grid.p3d describes it), DIR/grid.vtm and its .vts files\n"
            "  (VTK XML: appended binary, text with --format ascii, compressed with\n"
            "  zlib), and DIR/grid.cgns (CGNS).\n"
            "  --solver overrides the case's solver.linear. With petsc (a PETSC=1\n"
            "  build), run it as `mpirun -n K esgd run ...`: each of the K processes\n"
            "  assembles its part of the rows and the linear solves are shared;\n"
            "  rank 0 prints and writes; --part-stats: every process prints the\n"
            "  sizes of its part; the arguments after -- are PETSc's (-ksp_type,\n"
            "  -pc_type, ...), as is PETSC_OPTIONS.\n"
            "  Exit 0 when converged, 1 on a bad case or a failed solve, 2 on a\n"
            "  usage error.\n");
}

/* One line per Newton iteration; ctx points to "some patch has automatic
   control" (only then is "frozen" news). */
static int progress(void *ctx, const esg_iter_t *it)
{
    const int *any_auto = ctx;
    if (it->untangle)
        return 0;
    fprintf(stderr, "iter %d  residual %.3e  step %.3e  lambda %.3g%s  elapsed %.3fs\n", it->iter,
            it->residual, it->step, it->lambda, *any_auto && it->frozen ? "  frozen" : "",
            it->elapsed);
    return 0;
}

static esg_status write_outputs(const char *dir, const esg_case_t *c,
                                const esg_solve_result_t *res, esg_p3d_format fmt,
                                esg_vtk_format vfmt,
                                esg_error_t *err)
{
    size_t n = strlen(dir) + 32;
    char *path = malloc(n);
    if (!path)
        return esg_error_set(err, ESG_ENOMEM, "out of memory");
    esg_status st = ESG_OK;
    cJSON *rep = esg_report_json(c->name, c->patch, c->npatch, c->shared, c->nshared, res);
    char *text = rep ? esg_json_print(rep) : NULL;
    cJSON_Delete(rep);
    if (!text) {
        st = esg_error_set(err, ESG_ENOMEM, "out of memory building report.json");
        goto done;
    }
    snprintf(path, n, "%s/report.json", dir);
    if ((st = esg_file_write_text(path, text, err)) != ESG_OK)
        goto done;
    snprintf(path, n, "%s/grid.xyz", dir);
    if ((st = esg_write_plot3d(path, (const esg_patch_t *const *)c->patch, c->npatch, fmt,
                               err)) != ESG_OK)
        goto done;
    snprintf(path, n, "%s/grid.p3d", dir);
    if ((st = esg_write_plot3d_meta(path, "grid.xyz", fmt, err)) != ESG_OK)
        goto done;
    if ((st = esg_write_vtk(dir, "grid", (const esg_patch_t *const *)c->patch, c->npatch, vfmt,
                            err)) != ESG_OK)
        goto done;
    /* CGNS: one zone per patch, 1-to-1 records from the shared edges */
    snprintf(path, n, "%s/grid.cgns", dir);
    st = esg_cgns_write_shared(path, (const esg_patch_t *const *)c->patch, c->npatch, c->shared,
                               c->nshared, err);
done:
    free(text);
    free(path);
    return st;
}

int esg_run_main(int argc, char **argv)
{
    const char *case_path = NULL, *out = NULL;
    esg_p3d_format fmt = ESG_P3D_BINARY;
    esg_vtk_format vfmt = ESG_VTK_BINARY;
    int quiet = 0, solver = 0;   /* solver: 0, or 1 + the esg_linear of --solver */
    int part_stats = 0;          /* --part-stats: each process prints its part's sizes */
    esg_linear linear = ESG_LINEAR_AUTO;
    int pargc = 1;               /* PETSc's options: argv[0] and those after -- */
    char **pargv = NULL;
    for (int k = 1; k < argc; k++) {
        const char *a = argv[k];
        if (strcmp(a, "-h") == 0 || strcmp(a, "--help") == 0) {
            usage(stdout);
            return 0;
        } else if (strcmp(a, "--") == 0) {
            pargv = argv + k;    /* pargv[0] stands for the program */
            pargc = argc - k;
            break;
        } else if (strcmp(a, "--quiet") == 0 || strcmp(a, "-q") == 0) {
            quiet = 1;
        } else if (strcmp(a, "--part-stats") == 0) {
            part_stats = 1;
        } else if (strcmp(a, "--solver") == 0) {
            static const char *const names[] = {"auto", "direct", "krylov", "petsc"};
            static const esg_linear kinds[] = {ESG_LINEAR_AUTO, ESG_LINEAR_DIRECT,
                                               ESG_LINEAR_KRYLOV, ESG_LINEAR_PETSC};
            const char *v = k + 1 < argc ? argv[++k] : "";
            for (size_t q = 0; q < sizeof names / sizeof *names && !solver; q++)
                if (strcmp(v, names[q]) == 0) {
                    linear = kinds[q];
                    solver = 1;
                }
            if (!solver) {
                fprintf(stderr, PROG ": --solver must be auto, direct, krylov or petsc, got '%s'\n",
                        v);
                return 2;
            }
        } else if (strcmp(a, "--out") == 0 || strcmp(a, "--format") == 0) {
            if (k + 1 >= argc) {
                fprintf(stderr, PROG ": %s needs a value\n", a);
                usage(stderr);
                return 2;
            }
            const char *v = argv[++k];
            if (strcmp(a, "--out") == 0) {
                out = v;
            } else if (esg_grid_format_parse(v, &fmt, &vfmt)) {
                fprintf(stderr, PROG ": --format must be ascii, binary or zlib, got '%s'\n", v);
                return 2;
            }
        } else if (a[0] == '-' && a[1] != '\0') {
            fprintf(stderr, PROG ": unknown option '%s'\n", a);
            usage(stderr);
            return 2;
        } else if (!case_path) {
            case_path = a;
        } else {
            fprintf(stderr, PROG ": more than one case file ('%s', '%s')\n", case_path, a);
            return 2;
        }
    }
    if (!case_path || !out || !out[0]) {
        fprintf(stderr, PROG ": %s\n", !case_path ? "no case file given" : "no --out DIR given");
        usage(stderr);
        return 2;
    }

    esg_error_t err = {0};
    esg_case_t *c = NULL;
    esg_solve_result_t res;
    memset(&res, 0, sizeof res);
    int rc = 1, rank = 0, nproc = 1, dist = 0;
    if (esg_case_load(case_path, &c, &err) != ESG_OK) {
        fprintf(stderr, PROG ": %s: %s\n", case_path, err.msg);
        goto done;
    }
    for (size_t k = 0; k < c->nsurf; k++)
        if (c->surf_kind[k] != ESG_CASE_BUILTIN) {
            fprintf(stderr, PROG ": %s: surfaces[%zu]: '%s' is a %s surface: its engine "
                    "evaluates it through the daemon (esg solve %s --session-file FILE)\n",
                    case_path, k, esg_surface_name(c->surf[k]),
                    c->surf_kind[k] == ESG_CASE_REMOTE ? "remote" : "lattice", case_path);
            goto done;
        }
    if (solver)
        c->opt.linear = linear;
    if (c->opt.linear == ESG_LINEAR_PETSC) {
        if (!esg_lin_available(ESG_LINEAR_PETSC)) {
            fprintf(stderr, PROG ": %s: the petsc solver is not built into this program "
                    "(build with make PETSC=1)\n", case_path);
            goto done;
        }
        if (esg_lin_dist_begin(pargc, pargv, &rank, &nproc, &err) != ESG_OK) {
            fprintf(stderr, PROG ": %s\n", err.msg);
            goto done;
        }
        dist = 1;
        quiet |= rank != 0;   /* rank 0 speaks for the job */
    }
    /* Before the solve, so that a bad --out fails fast. */
    if (esg_file_mkdirs(out, &err) != ESG_OK) {
        fprintf(stderr, PROG ": --out %s: cannot create the directory: %s\n", out, err.msg);
        goto done;
    }
    for (size_t k = 0; k < c->npatch; k++)
        if (esg_patch_init_tfi(c->patch[k], &err) != ESG_OK) {
            fprintf(stderr, PROG ": %s: patches[%zu]: %s\n", case_path, k, err.msg);
            goto done;
        }
    int any_auto = 0;
    for (size_t k = 0; k < c->npatch; k++)
        any_auto |= c->patch[k]->autoctl.enabled;
    esg_status st = esg_solve(c->patch, c->npatch, c->shared, c->nshared, &c->opt,
                              quiet ? NULL : progress, &any_auto, &res, &err);
    if (st != ESG_OK && st != ESG_ENOCONV) {
        if (rank == 0)
            fprintf(stderr, PROG ": %s: solve failed (%s): %s\n", case_path, esg_strerror(st),
                    err.msg);
        goto done;
    }
    if (part_stats)   /* every process, its own part (esg_solve_result_t part_*) */
        fprintf(stderr,
                PROG ": part %d of %d: %zu nodes, %zu with geometry, %zu rows, %zu triplets\n",
                res.part_rank, res.part_size, res.part_nodes, res.part_geometry, res.part_rows,
                res.part_triplets);
    if (st == ESG_OK && !res.converged) {
        st = ESG_ENOCONV;
        snprintf(err.msg, sizeof err.msg, "residual %.3e above solver.tol", res.residual);
    }
    esg_error_t werr = {0};
    if (rank == 0 && write_outputs(out, c, &res, fmt, vfmt, &werr) != ESG_OK) {
        fprintf(stderr, PROG ": %s: writing the results: %s\n", case_path, werr.msg);
        goto done;
    }
    if (st == ESG_ENOCONV && rank == 0) {
        if (res.iterations >= c->opt.max_iter)
            fprintf(stderr, PROG ": %s: did not converge in %d iterations (solver.max_iter): %s\n",
                    case_path, res.iterations, err.msg);
        else
            fprintf(stderr, PROG ": %s: did not converge after %d iterations: %s\n", case_path,
                    res.iterations, err.msg);
    }
    if (st == ESG_ENOCONV)
        goto done;
    rc = 0;
    if (res.forced_freeze > 0 && rank == 0)
        fprintf(stderr,
                PROG ": %s: warning: the automatic control stalled at a scaled residual of "
                "%.3g, above solver.freeze_tol, and was frozen there, on sequencing level %d "
                "(0 = finest; report.json: solver.control_frozen_at, control_frozen_level)\n",
                case_path, res.forced_freeze, res.forced_freeze_level);
    if (res.seq_abandoned > 0 && rank == 0 && !quiet)
        fprintf(stderr,
                PROG ": %s: %d coarse sequencing level%s abandoned; level %d stopped at a scaled "
                "residual of %.3g: %s (report.json: solver.abandoned)\n",
                case_path, res.seq_abandoned, res.seq_abandoned > 1 ? "s" : "",
                res.abandoned_level, res.abandoned_residual, res.abandoned_why);
    if (res.untangled > 0 && rank == 0 && (!quiet || res.folded_untangled > 0))
        fprintf(stderr,
                PROG ": %s: %s%zu folded cells of the elliptic grid on %d patch%s; untangled "
                "(barrier, %d iterations, %.3fs): %zu left%s\n",
                case_path, res.folded_untangled > 0 ? "warning: " : "", res.folded_elliptic,
                res.untangled, res.untangled > 1 ? "es" : "", res.untangle_its, res.t_untangle,
                res.folded_untangled,
                res.untangle_converged || res.folded_untangled ? "" : " (not converged to solver.tol)");
    char how[48] = "";
    if (dist)
        snprintf(how, sizeof how, " (PETSc, %d MPI process%s)", nproc, nproc > 1 ? "es" : "");
    if (!quiet)
        fprintf(stderr, PROG ": %s: converged in %d iterations, residual %.3e, %.3fs%s; wrote %s\n",
                case_path, res.iterations, res.residual, res.t_total, how, out);
done:
    esg_solve_result_free(&res);
    esg_case_destroy(&c);
    if (dist)
        esg_lin_dist_end();
    return rc;
}
