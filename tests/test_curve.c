/* test_curve.c: curve objects and sides on curves and chains (METHOD §9):
   the builtin and lattice curves against their formulas, T0 on four curve
   sides, the analytic Jacobian of the curve rows, grid sequencing across
   curve sides, and every error a curve side can give. */
#include "esg_builtin.h"
#include "esg_case.h"
#include "esg_curve.h"
#include "esg_curveside.h"
#include "esg_intersect.h"
#include "esg_json.h"
#include "esg_patch.h"
#include "esg_solve.h"

#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "jacobian_harness.h"

/* ---- curves ------------------------------------------------------------ */

/* c' and c'' of every builtin (distorted, reversed) against central
   differences of c and c'. */
START_TEST(builtin_derivatives)
{
    const char *names[3] = {"line", "arc", "cubic"};
    esg_param_t par[3][5] = {
        {{"x1", 2}, {"y1", -1}, {"z1", 0.5}, {"distort", 0.5}, {"reverse", 1}},
        {{"R", 2}, {"a0", 0.3}, {"a1", 2.5}, {"e2z", 0.4}, {"distort", 0.3}},
        {{"ax", 1}, {"by", 2}, {"cz", -1}, {"cx", 0.5}, {"distort", 0.9}},
    };
    for (int b = 0; b < 3; b++) {
        esg_error_t err = {0};
        esg_curve_t *c = NULL;
        ck_assert_msg(esg_curve_builtin_new(names[b], NULL, par[b], 5, &c, &err) == ESG_OK, "%s",
                      err.msg);
        const double h = 1e-5;
        for (int k = 1; k < 10; k++) {
            double t[3] = {k / 10.0 - h, k / 10.0, k / 10.0 + h}, o[27];
            ck_assert(esg_curve_eval(c, 3, t, o, &err) == ESG_OK);
            for (int x = 0; x < 3; x++) {
                const double d1 = (o[18 + x] - o[x]) / (2 * h);
                const double d2 = (o[18 + 3 + x] - o[3 + x]) / (2 * h);
                ck_assert_msg(fabs(d1 - o[9 + 3 + x]) < 1e-8 * (1 + fabs(d1)),
                              "%s c' at %g: %g vs fd %g", names[b], t[1], o[12 + x], d1);
                ck_assert_msg(fabs(d2 - o[9 + 6 + x]) < 1e-7 * (1 + fabs(d2)),
                              "%s c'' at %g: %g vs fd %g", names[b], t[1], o[15 + x], d2);
            }
        }
        esg_curve_destroy(&c);
        esg_curve_destroy(&c);   /* twice is safe */
    }
}
END_TEST

/* A quintic Hermite lattice reproduces a quintic polynomial exactly (c, c',
   c'' between its nodes), and is refused with bad abscissae. */
START_TEST(lattice_quintic)
{
    double t[4] = {0, 0.3, 0.5, 1}, d[36];
#define P(x) (1 - 2 * (x) + 3 * (x) * (x) * (x) - (x) * (x) * (x) * (x) * (x))
#define P1(x) (-2 + 9 * (x) * (x) - 5 * (x) * (x) * (x) * (x))
#define P2(x) (18 * (x) - 20 * (x) * (x) * (x))
    for (int k = 0; k < 4; k++) {
        const double x = t[k];
        const double row[9] = {x, P(x), 0, 1, P1(x), 0, 0, P2(x), 0};
        memcpy(d + 9 * k, row, sizeof row);
    }
    esg_error_t err = {0};
    esg_curve_t *c = NULL;
    ck_assert_msg(esg_curve_lattice_new("q", 4, t, d, &c, &err) == ESG_OK, "%s", err.msg);
    for (int k = 0; k <= 50; k++) {
        double x = k / 50.0, o[9];
        ck_assert(esg_curve_eval(c, 1, &x, o, &err) == ESG_OK);
        ck_assert_double_lt(fabs(o[1] - P(x)), 1e-13);
        ck_assert_double_lt(fabs(o[4] - P1(x)), 1e-12);
        ck_assert_double_lt(fabs(o[7] - P2(x)), 1e-10);
        ck_assert_double_lt(fabs(o[0] - x), 1e-14);
    }
    double x = 1.5, o[9];
    ck_assert_int_eq(esg_curve_eval(c, 1, &x, o, &err), ESG_EDOMAIN);
    ck_assert_ptr_nonnull(strstr(err.msg, "curve 'q'"));
    esg_curve_destroy(&c);
    t[2] = 0.2;
    ck_assert_int_eq(esg_curve_lattice_new("q", 4, t, d, &c, &err), ESG_EINVAL);
    ck_assert_ptr_nonnull(strstr(err.msg, "t[2]: must be finite and strictly increasing"));
#undef P
#undef P1
#undef P2
}
END_TEST

/* ---- cases ------------------------------------------------------------- */

static esg_status load_text(const char *text, esg_case_t **c, esg_error_t *err)
{
    cJSON *root = esg_json_parse(text, strlen(text), err);
    ck_assert_msg(root, "%s", err->msg);
    esg_status st = esg_case_from_json(root, c, err);
    cJSON_Delete(root);
    return st;
}

static double uniform_error(const esg_patch_t *p)
{
    double e = 0;
    for (int j = 0; j < p->J; j++)
        for (int i = 0; i < p->I; i++) {
            const double *r = p->xyz + 3 * (i + p->I * j);
            e = fmax(e, fmax(fabs(r[0] - (double)i / (p->I - 1)),
                             fmax(fabs(r[1] - (double)j / (p->J - 1)), fabs(r[2]))));
        }
    return e;
}

/* T0's distorted plane with its four sides given as curves whose
   parameters are distorted (t -> (t + t^3)/2, reversed, a quintic lattice,
   a cubic; one side with its pcurve): from a start perturbed along every
   curve and inside, the uniform grid of [0,1]^2. */
START_TEST(t0_curves)
{
    esg_case_t *c = NULL;
    esg_error_t err = {0};
    ck_assert_msg(esg_case_load("examples/t0-curves.json", &c, &err) == ESG_OK, "%s", err.msg);
    ck_assert_int_eq((int)c->ncurve, 5);
    esg_patch_t *p = c->patch[0];
    for (int s = 0; s < 4; s++)
        ck_assert_int_eq(p->edge[s].kind, ESG_EDGE_CURVE);
    ck_assert_msg(esg_patch_init_tfi(p, &err) == ESG_OK, "%s", err.msg);
    const double e_edges = uniform_error(p);
    /* the edges start at equal arc length: already the answer there */
    ck_assert_double_lt(e_edges, 1e-4);
    /* move the inner nodes of every side along their curve (and off it, in
       (u, v)) and the interior, so that every row has work to do */
    srand(3);
    for (int s = 0; s < 4; s++) {
        const int n = esg_patch_side_nodes(p, s);
        for (int t = 1; t < n - 1; t++) {
            p->cs[s][t] += 0.3 / n * ((double)rand() / RAND_MAX - 0.5);
            const size_t k = esg_patch_side_node(p, s, t, 0);
            p->uv[2 * k] += 0.01 * ((double)rand() / RAND_MAX - 0.5);
            p->uv[2 * k + 1] += 0.01 * ((double)rand() / RAND_MAX - 0.5);
        }
    }
    for (int j = 1; j < p->J - 1; j++)
        for (int i = 1; i < p->I - 1; i++)
            p->uv[2 * (i + p->I * j)] += 0.02 * ((double)rand() / RAND_MAX - 0.5);
    for (int s = 0; s < 4; s++)
        for (int t = 0; t < esg_patch_side_nodes(p, s); t++) {
            const size_t k = esg_patch_side_node(p, s, t, 0);
            p->uv[2 * k] = fmin(fmax(p->uv[2 * k], 0), 1);
            p->uv[2 * k + 1] = fmin(fmax(p->uv[2 * k + 1], 0), 1);
            p->cs[s][t] = fmin(fmax(p->cs[s][t], 0), 1);
        }
    ck_assert(esg_patch_evaluate(p, &err) == ESG_OK);
    const double e0 = uniform_error(p);
    esg_solve_result_t res;
    ck_assert_msg(esg_solve(c->patch, 1, NULL, 0, &c->opt, NULL, NULL, &res, &err) == ESG_OK,
                  "%s", err.msg);
    const double e = uniform_error(p);
    printf("t0-curves: %d iterations, max node error %.3g (perturbed start %.3g)\n",
           res.iterations, e, e0);
    ck_assert(res.converged);
    ck_assert_double_gt(e0, 1e-3);
    ck_assert_double_lt(e, 1e-10);
    esg_solve_result_free(&res);
    esg_case_destroy(&c);
}
END_TEST

/* The saddle r = (u, v, u^2 - v^2) with four curve sides lying on it: two
   parameter lines given as curves (one with its pcurve), one x = -1 line,
   and a chain of two pieces through (1.2, 0) on imax. */
#define SADDLE_CASE_FMT \
    "{\"name\": \"sc\", \"surfaces\": [{\"name\": \"s\", \"kind\": \"builtin\", \"builtin\": " \
    "\"saddle\"}]," \
    " \"curves\": [" \
    "  {\"name\": \"lo\", \"kind\": \"builtin\", \"builtin\": \"cubic\", \"params\": {\"x0\": -1, " \
    "\"y0\": %s, \"z0\": 0, \"ax\": 2, \"bz\": 4, \"az\": -4, \"distort\": 0.5}}," \
    "  {\"name\": \"lo-uv\", \"kind\": \"builtin\", \"builtin\": \"line\", \"params\": {\"x0\": -1, " \
    "\"y0\": %s, \"x1\": 1, \"y1\": -1, \"distort\": 0.5}}," \
    "  {\"name\": \"hi\", \"kind\": \"builtin\", \"builtin\": \"cubic\", \"params\": {\"x0\": -1, " \
    "\"y0\": 1, \"z0\": 0, \"ax\": 2, \"bz\": 4, \"az\": -4, \"reverse\": 1}}," \
    "  {\"name\": \"left\", \"kind\": \"builtin\", \"builtin\": \"cubic\", \"params\": {\"x0\": -1, " \
    "\"y0\": -1, \"z0\": 0, \"ay\": 2, \"az\": 4, \"bz\": -4}}," \
    "  {\"name\": \"A\", \"kind\": \"builtin\", \"builtin\": \"cubic\", \"params\": {\"x0\": 1, " \
    "\"y0\": -1, \"z0\": 0, \"ax\": 0.2, \"ay\": 1, \"az\": 2.4, \"bx\": %s, \"bz\": -0.96}}," \
    "  {\"name\": \"B\", \"kind\": \"builtin\", \"builtin\": \"cubic\", \"params\": {\"x0\": 1.2, " \
    "\"y0\": 0, \"z0\": 1.44, \"ax\": -0.2, \"ay\": 1, \"az\": -0.48, \"bz\": -0.96, \"reverse\": " \
    "1}}]," \
    " \"patches\": [{\"name\": \"p\", \"surface\": \"s\", \"dims\": [%d, %d], \"edges\": {" \
    "  \"imin\": {\"curve\": \"left\"}, \"imax\": {\"curve\": [\"A\", \"B\"]%s}," \
    "  \"jmin\": {\"curve\": \"lo\", \"pcurve\": \"lo-uv\"}, \"jmax\": {\"curve\": \"hi\"}}}]," \
    " \"solver\": {\"sequencing\": \"%s\"}}"

static esg_case_t *saddle_case(int I, int J, const char *seq, esg_error_t *err, esg_status *st)
{
    char buf[4096];
    snprintf(buf, sizeof buf, SADDLE_CASE_FMT, "-1", "-1", "0", I, J, "", seq);
    esg_case_t *c = NULL;
    *st = load_text(buf, &c, err);
    return c;
}

/* The analytic Jacobian of every row (foot-point rows, pcurve rows, the
   spacing rows along c', a chain's joint) against central differences. */
START_TEST(jacobian_curve_rows)
{
    esg_error_t err = {0};
    esg_status st;
    esg_case_t *c = saddle_case(7, 6, "off", &err, &st);
    ck_assert_msg(st == ESG_OK, "%s", err.msg);
    ck_assert_msg(esg_patch_init_tfi(c->patch[0], &err) == ESG_OK, "%s", err.msg);
    /* the chain's joint is a node at (1.2, 0) */
    const esg_patch_t *p = c->patch[0];
    int joints = 0;
    for (int t = 0; t < p->J; t++)
        if (p->cpiece[ESG_IMAX][t] < 0) {
            const double *r = p->xyz + 3 * esg_patch_side_node(p, ESG_IMAX, t, 0);
            ck_assert_double_lt(fabs(r[0] - 1.2) + fabs(r[1]), 1e-12);
            joints++;
        }
    ck_assert_int_eq(joints, 1);
    const double e = jacobian_error_in(c->patch, 1, NULL, 0, ESG_SPACE_PHYSICAL);
    printf("curve rows: analytic Jacobian vs central differences: %.3g\n", e);
    ck_assert_double_lt(e, 1e-6);
    esg_case_destroy(&c);
}
END_TEST

/* The saddle with curve sides and a chain converges (the nodes on the
   curves, to 1e-12), and grid sequencing (33 x 33 -> 17 x 17 -> 9 x 9,
   joints on even nodes) gives the same grid as the single level. */
START_TEST(saddle_curves_sequencing)
{
    esg_patch_t *grids[2];
    esg_case_t *cases[2];
    const char *seq[2] = {"off", "on"};
    for (int run = 0; run < 2; run++) {
        esg_error_t err = {0};
        esg_status st;
        cases[run] = saddle_case(33, 33, seq[run], &err, &st);
        ck_assert_msg(st == ESG_OK, "%s", err.msg);
        esg_patch_t *p = grids[run] = cases[run]->patch[0];
        ck_assert_msg(esg_patch_init_tfi(p, &err) == ESG_OK, "%s", err.msg);
        ck_assert_int_lt(p->cpiece[ESG_IMAX][16], 0);   /* the joint, by arc length */
        esg_solve_result_t res;
        ck_assert_msg(esg_solve(&p, 1, NULL, 0, &cases[run]->opt, NULL, NULL, &res, &err) == ESG_OK,
                      "%s", err.msg);
        ck_assert(res.converged);
        printf("saddle on curves, sequencing %s: %d levels, %d + %d iterations, %d abandoned\n",
               seq[run], res.levels, res.coarse_iterations, res.iterations, res.seq_abandoned);
        ck_assert_int_eq(res.levels, run ? 3 : 1);
        ck_assert_int_eq(res.seq_abandoned, 0);
        /* every side node lies on its curve */
        for (int s = 0; s < 4; s++)
            for (int t = 0; t < esg_patch_side_nodes(p, s); t++) {
                const double *r = p->xyz + 3 * esg_patch_side_node(p, s, t, 0);
                const double *cc = p->c9[s] + 9 * t;
                ck_assert_double_lt(fabs(r[0] - cc[0]) + fabs(r[1] - cc[1]) + fabs(r[2] - cc[2]),
                                    1e-12);
            }
        esg_solve_result_free(&res);
    }
    double d = 0;
    for (int k = 0; k < 3 * 33 * 33; k++)
        d = fmax(d, fabs(grids[0]->xyz[k] - grids[1]->xyz[k]));
    printf("saddle on curves: sequenced and single-level grids %.3g apart\n", d);
    ck_assert_double_lt(d, 1e-9);
    esg_case_destroy(&cases[0]);
    esg_case_destroy(&cases[1]);
}
END_TEST

#define OK_PATCH \
    "{\"name\": \"p\", \"surface\": \"s\", \"dims\": [3, 3], \"edges\": {\"imin\": {\"u\": 0}, " \
    "\"imax\": {\"u\": 1}, \"jmin\": {\"v\": 0}, \"jmax\": {\"v\": 1}}}"

/* Every error of a curve side names the patch, the side, the curve and the
   reason. */
START_TEST(curve_errors)
{
    struct {
        const char *y0, *y0uv, *bx, *joints;
        int I, J;
        const char *want[3];
    } bad[] = {
        /* jmin's curve runs along y = -0.9: it misses imin's corner */
        {"-0.9", "-1", "0", "", 7, 6,
         {"patch 'p': corner (i=1, j=1): edge imin (the curve 'left') does not meet edge jmin "
          "(the curve 'lo'): their closest points are",
          NULL, NULL}},
        /* the pcurve says v = -0.8 where the curve has y = -1 */
        {"-1", "-0.8", "0", "", 7, 6,
         {"edge jmin (the curve 'lo'): the pcurve 'lo-uv' is inconsistent with the curve 'lo': "
          "r(u(t), v(t)) is",
          NULL, NULL}},
        /* piece A bends away and ends at (1.5, 0): the chain does not join */
        {"-1", "-1", "0.3", "", 7, 6,
         {"edge imax (the chain 'A', 'B'): the pieces 'A' and 'B' do not join: their nearest "
          "ends are",
          NULL, NULL}},
        /* joints must lie inside the side */
        {"-1", "-1", "0", ", \"joints\": [9]", 7, 6,
         {"patches[0].edges.imax.joints[0]: must be a node index between 1 and 6", NULL, NULL}},
    };
    for (size_t k = 0; k < sizeof bad / sizeof bad[0]; k++) {
        char buf[4096];
        snprintf(buf, sizeof buf, SADDLE_CASE_FMT, bad[k].y0, bad[k].y0uv, bad[k].bx, bad[k].I,
                 bad[k].J, bad[k].joints, "off");
        esg_case_t *c = NULL;
        esg_error_t err = {0};
        esg_status st = load_text(buf, &c, &err);
        if (st == ESG_OK)
            st = esg_patch_init_tfi(c->patch[0], &err);
        printf("curve error %zu: %s\n", k, err.msg);
        ck_assert_int_ne(st, ESG_OK);
        for (int w = 0; w < 3 && bad[k].want[w]; w++)
            ck_assert_msg(strstr(err.msg, bad[k].want[w]), "case %zu: '%s' lacks '%s'", k,
                          err.msg, bad[k].want[w]);
        esg_case_destroy(&c);
    }
    /* a curve through the corners but off the surface between them: 'lo'
       with z = 5 t^2 - 5 t instead of 4 t^2 - 4 t, and no pcurve */
    char buf[4096];
    snprintf(buf, sizeof buf, SADDLE_CASE_FMT, "-1", "-1", "0", 7, 6, "", "off");
    char *z = strstr(buf, "\"bz\": 4, \"az\": -4, \"distort\"");
    ck_assert_ptr_nonnull(z);
    memcpy(z, "\"bz\": 5, \"az\": -5", 17);
    char *pc = strstr(buf, ", \"pcurve\": \"lo-uv\"");
    memmove(pc, pc + strlen(", \"pcurve\": \"lo-uv\""), strlen(pc + strlen(", \"pcurve\": \"lo-uv\"")) + 1);
    esg_case_t *c = NULL;
    esg_error_t err = {0};
    ck_assert_msg(load_text(buf, &c, &err) == ESG_OK, "%s", err.msg);
    ck_assert_int_ne(esg_patch_init_tfi(c->patch[0], &err), ESG_OK);
    printf("curve error (off the surface): %s\n", err.msg);
    ck_assert_ptr_nonnull(strstr(err.msg, "edge jmin (the curve 'lo'): the curve 'lo' does not lie "
                                          "on the surface 's': c(t) at t ="));
    esg_case_destroy(&c);
    /* decoding errors */
    const char *dec[][2] = {
        {"{\"name\": \"x\", \"surfaces\": [{\"name\": \"s\", \"kind\": \"builtin\", \"builtin\": "
         "\"plane\"}], \"patches\": [{\"name\": \"p\", \"surface\": \"s\", \"dims\": [3, 3], "
         "\"edges\": {\"imin\": {\"curve\": \"nope\"}, \"imax\": {\"u\": 1}, \"jmin\": {\"v\": 0}, "
         "\"jmax\": {\"v\": 1}}}]}",
         "patches[0].edges.imin.curve: unknown curve 'nope'"},
        {"{\"name\": \"x\", \"surfaces\": [{\"name\": \"s\", \"kind\": \"builtin\", \"builtin\": "
         "\"plane\"}], \"curves\": [{\"name\": \"a\", \"kind\": \"builtin\", \"builtin\": "
         "\"line\"}], \"patches\": [{\"name\": \"p\", \"surface\": \"s\", \"dims\": [3, 3], "
         "\"edges\": {\"imin\": {\"curve\": [\"a\", \"a\"], \"pcurve\": [\"a\"]}, \"imax\": "
         "{\"u\": 1}, \"jmin\": {\"v\": 0}, \"jmax\": {\"v\": 1}}}]}",
         "patches[0].edges.imin.pcurve: one pcurve per curve of the chain (2), got 1"},
        {"{\"name\": \"x\", \"surfaces\": [{\"name\": \"s\", \"kind\": \"builtin\", \"builtin\": "
         "\"plane\"}], \"curves\": [{\"name\": \"a\", \"kind\": \"builtin\", \"builtin\": "
         "\"spiral\"}], \"patches\": [" OK_PATCH "]}",
         "curves[0].builtin: unknown builtin curve 'spiral'"},
        {"{\"name\": \"x\", \"surfaces\": [{\"name\": \"s\", \"kind\": \"builtin\", \"builtin\": "
         "\"plane\"}], \"curves\": [{\"name\": \"a\", \"kind\": \"builtin\", \"builtin\": "
         "\"arc\", \"params\": {\"distort\": 1}}], \"patches\": [" OK_PATCH "]}",
         "curves[0].params.distort: must be in [0, 1)"},
        {"{\"name\": \"x\", \"surfaces\": [{\"name\": \"s\", \"kind\": \"builtin\", \"builtin\": "
         "\"plane\"}], \"curves\": [{\"name\": \"a\", \"kind\": \"lattice\", \"t\": [0, 1], "
         "\"points\": [[0, 0, 0, 1, 0, 0, 0, 0, 0]]}], \"patches\": [" OK_PATCH "]}",
         "curves[0].points: must have one entry per t (2), got 1"},
        {"{\"name\": \"x\", \"surfaces\": [{\"name\": \"s\", \"kind\": \"builtin\", \"builtin\": "
         "\"plane\"}], \"curves\": [{\"name\": \"a\", \"kind\": \"builtin\", \"builtin\": "
         "\"line\"}, {\"name\": \"a\", \"kind\": \"builtin\", \"builtin\": \"line\"}], "
         "\"patches\": [" OK_PATCH "]}",
         "curves[1].name: duplicate curve name 'a' (also curves[0])"},
        {"{\"name\": \"x\", \"surfaces\": [{\"name\": \"s\", \"kind\": \"builtin\", \"builtin\": "
         "\"plane\"}], \"curves\": [{\"name\": \"a\", \"kind\": \"remote\"}], \"patches\": [" OK_PATCH "]}",
         "curves[0].kind: 'remote' is not supported here"},
    };
    for (size_t k = 0; k < sizeof dec / sizeof dec[0]; k++) {
        esg_case_t *cc = NULL;
        esg_error_t e2 = {0};
        cJSON *root = esg_json_parse(dec[k][0], strlen(dec[k][0]), &e2);
        ck_assert_msg(root, "%zu: %s", k, e2.msg);
        ck_assert_int_ne(esg_case_from_json(root, &cc, &e2), ESG_OK);
        cJSON_Delete(root);
        ck_assert_msg(strstr(e2.msg, dec[k][1]), "decode %zu: '%s' lacks '%s'", k, e2.msg,
                      dec[k][1]);
    }
}
END_TEST

/* Two patches on one surface sharing a curve side: the node counts must
   agree, and the shared side solves as one (the plane [0,2] x [0,1] split
   at x = 1 along a distorted line). */
START_TEST(shared_curve_side)
{
#define SHARED_FMT \
        "{\"name\": \"x\", \"surfaces\": [{\"name\": \"s\", \"kind\": \"builtin\", \"builtin\": " \
        "\"distorted_plane\", \"params\": {\"umax\": 1.6}}]," \
        " \"curves\": [{\"name\": \"mid\", \"kind\": \"builtin\", \"builtin\": \"line\", " \
        "\"params\": {\"x0\": 1, \"x1\": 1, \"y1\": 1, \"distort\": 0.5}}]," \
        " \"patches\": [{\"name\": \"a\", \"surface\": \"s\", \"dims\": [9, %d], \"edges\": " \
        "{\"imin\": {\"u\": 0}, \"imax\": {\"curve\": \"mid\"}, \"jmin\": {\"v\": 0}, \"jmax\": " \
        "{\"v\": 1}}}," \
        " {\"name\": \"b\", \"surface\": \"s\", \"dims\": [9, 9], \"edges\": {\"imin\": " \
        "{\"curve\": \"mid\"}, \"imax\": {\"u\": 1.378796700129551}, \"jmin\": {\"v\": 0}, " \
        "\"jmax\": {\"v\": 1}}}]," \
        " \"shared_edges\": [{\"a\": {\"patch\": \"a\", \"edge\": \"imax\"}, \"b\": {\"patch\": " \
        "\"b\", \"edge\": \"imin\"}, \"kind\": \"%s\"}]}"
    char buf[4096];
    esg_case_t *c = NULL;
    esg_error_t err = {0};
    snprintf(buf, sizeof buf, SHARED_FMT, 8, "fixed");
    ck_assert_int_ne(load_text(buf, &c, &err), ESG_OK);
    ck_assert_ptr_nonnull(strstr(err.msg, "shared_edges[0]: edge a has 8 nodes but edge b has 9"));
    for (int kind = 0; kind < 2; kind++) {
    snprintf(buf, sizeof buf, SHARED_FMT, 9, kind ? "floating" : "fixed");
    ck_assert_msg(load_text(buf, &c, &err) == ESG_OK, "%s", err.msg);
    for (size_t q = 0; q < 2; q++)
        ck_assert_msg(esg_patch_init_tfi(c->patch[q], &err) == ESG_OK, "%s", err.msg);
    esg_solve_result_t res;
    ck_assert_msg(esg_solve(c->patch, 2, c->shared, 1, &c->opt, NULL, NULL, &res, &err) == ESG_OK,
                  "%s", err.msg);
    ck_assert(res.converged);
    /* x = (u + u^3)/2 reaches 2 at u = 1.5616: a floating split of the
       uniform grid of [0,2] x [0,1] is that grid */
    double e = 0;
    for (size_t q = 0; q < 2; q++) {
        const esg_patch_t *p = c->patch[q];
        for (int j = 0; j < p->J; j++)
            for (int i = 0; i < p->I; i++) {
                const double *r = p->xyz + 3 * (i + p->I * j);
                e = fmax(e, fabs(r[0] - (q + (double)i / (p->I - 1))));
                e = fmax(e, fabs(r[1] - (double)j / (p->J - 1)));
            }
    }
    printf("%s split along a curve side: %d iterations, max error %.3g\n",
           kind ? "floating" : "fixed", res.iterations, e);
    ck_assert_double_lt(e, 1e-9);
    esg_solve_result_free(&res);
    esg_case_destroy(&c);
    }
}
END_TEST

/* T1 (the polar plane cut by x = 0.1, x = 1, y = 0.1, y = 1) with imin
   given instead as a distorted line from (0.1, 0) to (0.1, 1.3), longer
   than the side: its corners are where the curve meets the planes y = 0.1
   and y = 1 (curve-surface corners). The uniform grid of [0.1, 1]^2. */
START_TEST(t1_curve_meets_intersections)
{
    esg_error_t err = {0};
    FILE *fp = fopen("examples/t1.json", "rb");
    ck_assert_ptr_nonnull(fp);
    char text[16384];
    size_t n = fread(text, 1, sizeof text - 1, fp);
    fclose(fp);
    cJSON *root = esg_json_parse(text, n, &err);
    ck_assert_msg(root, "%s", err.msg);
    cJSON_AddItemToObject(root, "curves",
                          cJSON_Parse("[{\"name\": \"x0c\", \"kind\": \"builtin\", "
                                      "\"builtin\": \"line\", \"params\": {\"x0\": 0.1, "
                                      "\"x1\": 0.1, \"y1\": 1.3, \"distort\": 0.5}}]"));
    cJSON *edges = cJSON_GetObjectItemCaseSensitive(
        cJSON_GetArrayItem(cJSON_GetObjectItemCaseSensitive(root, "patches"), 0), "edges");
    cJSON_ReplaceItemInObjectCaseSensitive(edges, "imin", cJSON_Parse("{\"curve\": \"x0c\"}"));
    esg_case_t *c = NULL;
    ck_assert_msg(esg_case_from_json(root, &c, &err) == ESG_OK, "%s", err.msg);
    cJSON_Delete(root);
    esg_patch_t *p = c->patch[0];
    ck_assert_msg(esg_patch_init_tfi(p, &err) == ESG_OK, "%s", err.msg);
    esg_solve_result_t res;
    ck_assert_msg(esg_solve(c->patch, 1, NULL, 0, &c->opt, NULL, NULL, &res, &err) == ESG_OK,
                  "%s", err.msg);
    ck_assert(res.converged);
    double e = 0;
    for (int j = 0; j < p->J; j++)
        for (int i = 0; i < p->I; i++) {
            const double *r = p->xyz + 3 * (i + p->I * j);
            e = fmax(e, fmax(fabs(r[0] - (0.1 + 0.9 * i / (p->I - 1))),
                             fabs(r[1] - (0.1 + 0.9 * j / (p->J - 1)))));
        }
    printf("T1 with imin on a curve: %d iterations, max node error %.3g\n", res.iterations, e);
    ck_assert_double_lt(e, 1e-10);
    esg_solve_result_free(&res);
    esg_case_destroy(&c);
}
END_TEST

/* ---- the tracer -------------------------------------------------------- */

/* The unit circle where the cylinder x^2 + y^2 = 1 cuts the plane z = 0,
   whose domain keeps y >= -0.3: from angle 0 to angle pi + 0.05 the curve
   leaves nearly perpendicular to its chord, on the side away from it, and
   only the arc through (0, 1) stays in the domain.
   Traced either way (the patch's index direction), and with the surfaces
   either way round (the normals' order decides the tangent's sign), it is
   found, nodes on the upper half at equal arc length. */
START_TEST(trace_perpendicular_to_chord)
{
    esg_error_t err = {0};
    esg_surface_t *pl = NULL, *cyl = NULL;
    const esg_param_t pp[13] = {{"ox", 0},    {"oy", 0},    {"oz", 0},   {"ax", 1},   {"ay", 0},
                                {"az", 0},    {"bx", 0},    {"by", 1},   {"bz", 0},   {"umin", -2},
                                {"umax", 2},  {"vmin", -0.3}, {"vmax", 2}};
    const esg_param_t cp[2] = {{"R", 1}, {"axis", 2}};
    ck_assert_msg(esg_builtin_new("plane", "pl", pp, 13, &pl, &err) == ESG_OK, "%s", err.msg);
    ck_assert_msg(esg_builtin_new("cylinder", "cyl", cp, 2, &cyl, &err) == ESG_OK, "%s", err.msg);
    enum { N = 9 };
    const double pi = 3.141592653589793;
    for (int order = 0; order < 2; order++)
        for (int dir = 0; dir < 2; dir++) {
            const esg_surface_t *s1 = order ? cyl : pl, *s2 = order ? pl : cyl;
            /* (plane u, v) and (cylinder angle, height) of both ends */
            const double th = pi + 0.05;
            double A[4] = {1, 0, 0, 0}, B[4] = {cos(th), sin(th), th, 0};
            if (order) {
                double t[4] = {A[2], A[3], A[0], A[1]}, q[4] = {B[2], B[3], B[0], B[1]};
                memcpy(A, t, sizeof A);
                memcpy(B, q, sizeof B);
            }
            double out[4 * N];
            esg_status st = esg_intersect_trace(s1, s2, dir ? B : A, dir ? A : B, N, out, &err);
            ck_assert_msg(st == ESG_OK, "order %d dir %d: %s", order, dir, err.msg);
            for (int k = 0; k < N; k++) {
                double e[18];
                ck_assert(esg_surface_eval(pl, 1, out + 4 * k + (order ? 2 : 0), e, &err) ==
                          ESG_OK);
                double ang = atan2(e[1], e[0]);
                if (ang < -0.5)
                    ang += 2 * pi;
                const double want = th * (dir ? N - 1 - k : k) / (N - 1);
                ck_assert_msg(fabs(hypot(e[0], e[1]) - 1) < 1e-12, "node %d off the circle", k);
                ck_assert_msg(e[1] > sin(th) - 1e-12,
                              "order %d dir %d: node %d on the lower half (y = %g)", order, dir,
                              k, e[1]);
                ck_assert_msg(fabs(ang - want) < 1e-4,
                              "order %d dir %d: node %d at angle %g, not %g", order, dir, k, ang,
                              want);
            }
        }
    esg_surface_destroy(&pl);
    esg_surface_destroy(&cyl);
}
END_TEST

static Suite *suite(void)
{
    Suite *su = suite_create("curve");
    TCase *tc = tcase_create("core");
    tcase_set_timeout(tc, 120);
    tcase_add_test(tc, builtin_derivatives);
    tcase_add_test(tc, lattice_quintic);
    tcase_add_test(tc, t0_curves);
    tcase_add_test(tc, jacobian_curve_rows);
    tcase_add_test(tc, saddle_curves_sequencing);
    tcase_add_test(tc, curve_errors);
    tcase_add_test(tc, shared_curve_side);
    tcase_add_test(tc, trace_perpendicular_to_chord);
    tcase_add_test(tc, t1_curve_meets_intersections);
    suite_add_tcase(su, tc);
    return su;
}

int main(void)
{
    SRunner *sr = srunner_create(suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
