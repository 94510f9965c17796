/* test_case.c: case-file decoding: the shipped examples, a table of bad
   inputs that must fail naming their field, and the report object. */
#include "esg_case.h"
#include "esg_report.h"

#include "esg_json.h"

#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

static esg_status decode_text(const char *text, esg_case_t **c, esg_error_t *err)
{
    *c = NULL;
    cJSON *root = esg_json_parse(text, strlen(text), err);
    if (!root)
        return err->status;
    esg_status st = esg_case_from_json(root, c, err);
    cJSON_Delete(root);
    return st;
}

START_TEST(example_t0)
{
    esg_error_t err = {0};
    esg_case_t *c = NULL;
    ck_assert_msg(esg_case_load("examples/t0.json", &c, &err) == ESG_OK, "%s", err.msg);
    ck_assert_str_eq(c->name, "t0");
    ck_assert_uint_eq(c->nsurf, 1);
    ck_assert_uint_eq(c->npatch, 1);
    ck_assert_uint_eq(c->nshared, 0);
    const esg_patch_t *p = c->patch[0];
    ck_assert_int_eq(p->I, 21);
    ck_assert_int_eq(p->J, 17);
    ck_assert_ptr_eq(p->surf, c->surf[0]);
    ck_assert_int_eq(p->edge[ESG_IMIN].kind, ESG_EDGE_ULINE);
    ck_assert(p->edge[ESG_IMIN].value == 0 && p->edge[ESG_IMAX].value == 1);
    ck_assert_int_eq(p->edge[ESG_JMIN].kind, ESG_EDGE_VLINE);
    ck_assert(p->edge[ESG_JMIN].value == 0 && p->edge[ESG_JMAX].value == 1);
    ck_assert_int_eq(p->autoctl.enabled, 0);
    for (int k = 0; k < p->I * p->J; k++)
        ck_assert(p->fman[k] == 1 && p->gman[k] == 1 && p->f[k] == 1 && p->g[k] == 1);
    ck_assert_int_eq(c->opt.space, ESG_SPACE_PHYSICAL);
    ck_assert(c->opt.tol == 1e-10);
    ck_assert_int_eq(c->opt.max_iter, 50);
    esg_case_destroy(&c);
    ck_assert_ptr_null(c);
    esg_case_destroy(&c);
}
END_TEST

START_TEST(example_t2)
{
    const char *files[2] = {"examples/t2-p1.json", "examples/t2-p2.json"};
    const double u0[2] = {0.1, 0.01};
    const char *builtin[2] = {"wing_p1", "wing_p2"};
    for (int q = 0; q < 2; q++) {
        esg_error_t err = {0};
        esg_case_t *c = NULL;
        ck_assert_msg(esg_case_load(files[q], &c, &err) == ESG_OK, "%s: %s", files[q], err.msg);
        const esg_patch_t *p = c->patch[0];
        ck_assert_int_eq(p->I, 33);
        ck_assert_int_eq(p->J, 17);
        ck_assert(p->edge[ESG_IMIN].value == u0[q] && p->edge[ESG_IMAX].value == 1);
        double dom[4];
        esg_surface_domain(c->surf[0], dom);
        ck_assert_msg(dom[0] <= u0[q], "%s domain starts at %g", builtin[q], dom[0]);
        /* Same physical edges: x = u^2 at u = 0.1 equals x = u at 0.01. */
        double uv[2] = {u0[q], 0.5}, d[18];
        ck_assert_int_eq(esg_surface_eval(c->surf[0], 1, uv, d, &err), ESG_OK);
        ck_assert_msg(fabs(d[0] - 0.01) < 1e-15, "x at imin = %.17g", d[0]);
        esg_case_destroy(&c);
    }
}
END_TEST

START_TEST(example_t5_manual)
{
    esg_error_t err = {0};
    esg_case_t *c = NULL;
    ck_assert_msg(esg_case_load("examples/t5-manual.json", &c, &err) == ESG_OK, "%s", err.msg);
    const esg_patch_t *p = c->patch[0];
    ck_assert_int_eq(p->I, 27);
    ck_assert_int_eq(p->J, 27);
    ck_assert_int_eq(p->autoctl.enabled, 0);
    /* node (i, j) 1-based is k = (i-1) + I (j-1) */
#define K(i, j) ((size_t)((i) - 1) + (size_t)p->I * (size_t)((j) - 1))
    ck_assert(p->fman[K(14, 14)] == 1.7 && p->gman[K(14, 14)] == 1.7);
    ck_assert(p->fman[K(10, 10)] == 1.7 && p->fman[K(18, 18)] == 1.7);
    ck_assert(p->fman[K(9, 14)] == 1 && p->fman[K(19, 14)] == 1 && p->fman[K(14, 9)] == 1);
    ck_assert(p->gman[K(1, 21)] == 0.6 && p->gman[K(27, 27)] == 0.6);
    ck_assert(p->fman[K(1, 21)] == 1 && p->gman[K(1, 20)] == 1);
    ck_assert(p->f[K(14, 14)] == 1.7 && p->g[K(27, 27)] == 0.6);
#undef K
    esg_case_destroy(&c);
}
END_TEST

/* A valid case; the table below breaks one thing at a time. */
#define SURF "{\"name\": \"s\", \"kind\": \"builtin\", \"builtin\": \"distorted_plane\"}"
#define SURF_W2 SURF ", {\"name\": \"w\", \"kind\": \"builtin\", \"builtin\": \"plane\"}"
#define EDGES "{\"imin\": {\"u\": 0}, \"imax\": {\"u\": 1}, \"jmin\": {\"v\": 0}, \"jmax\": {\"v\": 1}}"
#define PATCH_(extra) \
    "{\"name\": \"p\", \"surface\": \"s\", \"dims\": [21, 17], \"edges\": " EDGES extra "}"
#define CASE_(surfs, patches, extra) \
    "{\"name\": \"c\", \"surfaces\": [" surfs "], \"patches\": [" patches "]" extra "}"
#define CASE_P(patch) CASE_(SURF, patch, "")
#define CTRL(c) PATCH_(", \"control\": " c)

START_TEST(good_variants)
{
    const char *good[] = {
        CASE_P(PATCH_("")),
        CASE_(SURF, PATCH_(""), ", \"shared_edges\": [], \"solver\": {}"),
        CASE_(SURF, PATCH_(""), ", \"solver\": {\"space\": \"parametric\", \"tol\": 1e-8, "
                                "\"max_iter\": 7, \"max_backtrack\": 3, \"freeze_tol\": 1e-6, "
                                "\"chord\": false, \"sequencing\": \"off\", \"linear\": \"krylov\", "
                                "\"untangle\": false, \"untangle_size\": 0.5}"),
        CASE_P(CTRL("{\"boxes\": [{\"i\": [1, 21], \"j\": [17, 17], \"f\": 2}], "
                    "\"auto\": {\"C\": 0.1, \"a_eta\": 0.3}}")),
        /* a patch rotated in parameter space: imin/imax are v-lines */
        CASE_P("{\"name\": \"p\", \"surface\": \"s\", \"dims\": [3, 3], \"edges\": "
               "{\"imin\": {\"v\": 1}, \"imax\": {\"v\": 0}, \"jmin\": {\"u\": 0.2, "
               "\"orthogonal\": true}, \"jmax\": {\"u\": 0.8}}}"),
        CASE_(SURF, PATCH_("") ", {\"name\": \"q\", \"surface\": \"s\", \"dims\": [21, 5], "
                               "\"edges\": " EDGES "}",
              ", \"shared_edges\": [{\"a\": {\"patch\": \"p\", \"edge\": \"jmax\"}, "
              "\"b\": {\"patch\": \"q\", \"edge\": \"jmin\"}, \"weights\": [0.2, 0.8], "
              "\"kind\": \"floating\", \"reversed\": true}]"),
        /* engine surfaces, declared with their domain */
        CASE_("{\"name\": \"s\", \"kind\": \"remote\", \"domain\": [0, 1, 0, 1], "
              "\"transport\": \"json\"}", PATCH_(""), ""),
        CASE_("{\"name\": \"s\", \"kind\": \"lattice\", \"domain\": [0, 1, 0, 1]}", PATCH_(""),
              ""),
    };
    for (size_t k = 0; k < sizeof good / sizeof good[0]; k++) {
        esg_error_t err = {0};
        esg_case_t *c = NULL;
        ck_assert_msg(decode_text(good[k], &c, &err) == ESG_OK, "good[%zu]: %s", k, err.msg);
        esg_case_destroy(&c);
    }
    esg_error_t err = {0};
    esg_case_t *c = NULL;
    /* A declared surface keeps its domain and refuses to be evaluated here. */
    size_t nd = sizeof good / sizeof good[0];
    ck_assert_int_eq(decode_text(good[nd - 1], &c, &err), ESG_OK);
    ck_assert_int_eq(c->surf_kind[0], ESG_CASE_LATTICE);
    double dom[4], uv[2] = {0.5, 0.5}, out[ESG_EVAL_STRIDE];
    esg_surface_domain(c->surf[0], dom);
    ck_assert(dom[0] == 0 && dom[1] == 1 && dom[2] == 0 && dom[3] == 1);
    ck_assert_int_eq(esg_surface_eval(c->surf[0], 1, uv, out, &err), ESG_EEVAL);
    ck_assert_msg(strstr(err.msg, "--session-file") != NULL, "%s", err.msg);
    esg_case_destroy(&c);
    ck_assert_int_eq(decode_text(good[nd - 2], &c, &err), ESG_OK);
    ck_assert_int_eq(c->surf_kind[0], ESG_CASE_REMOTE);
    esg_case_destroy(&c);
    ck_assert_int_eq(decode_text(good[0], &c, &err), ESG_OK);
    ck_assert_int_eq(c->surf_kind[0], ESG_CASE_BUILTIN);
    esg_case_destroy(&c);
    ck_assert_int_eq(decode_text(good[2], &c, &err), ESG_OK);
    ck_assert_int_eq(c->opt.space, ESG_SPACE_PARAMETRIC);
    ck_assert(c->opt.tol == 1e-8 && c->opt.freeze_tol == 1e-6);
    ck_assert_int_eq(c->opt.chord, 0);
    ck_assert_int_eq(c->opt.sequencing, 0);
    ck_assert_int_eq(c->opt.linear, ESG_LINEAR_KRYLOV);
    ck_assert_int_eq(c->opt.max_iter, 7);
    ck_assert_int_eq(c->opt.max_backtrack, 3);
    ck_assert(c->opt.untangle == 0 && c->opt.untangle_size == 0.5);
    esg_case_destroy(&c);
    ck_assert_int_eq(decode_text(good[3], &c, &err), ESG_OK);
    const esg_patch_t *p = c->patch[0];
    ck_assert(p->fman[20 + 21 * 16] == 2 && p->fman[20 + 21 * 15] == 1 && p->gman[20 + 21 * 16] == 1);
    ck_assert_int_eq(p->autoctl.enabled, 1);
    ck_assert(p->autoctl.C_xi == 0.1 && p->autoctl.C_eta == 0.1);
    ck_assert(p->autoctl.a_xi == 0.5 && p->autoctl.a_eta == 0.3);
    esg_case_destroy(&c);
    ck_assert_int_eq(decode_text(good[4], &c, &err), ESG_OK);
    ck_assert_int_eq(c->patch[0]->edge[ESG_IMIN].kind, ESG_EDGE_VLINE);
    ck_assert_int_eq(c->patch[0]->edge[ESG_JMIN].orthogonal, 1);
    ck_assert_int_eq(c->patch[0]->edge[ESG_JMAX].orthogonal, 0);
    esg_case_destroy(&c);
    ck_assert_int_eq(decode_text(good[5], &c, &err), ESG_OK);
    ck_assert_uint_eq(c->nshared, 1);
    const esg_shared_t *sh = &c->shared[0];
    ck_assert(sh->pa == 0 && sh->sa == ESG_JMAX && sh->pb == 1 && sh->sb == ESG_JMIN);
    ck_assert(sh->wa == 0.2 && sh->wb == 0.8 && sh->reversed == 1);
    ck_assert_int_eq(sh->kind, ESG_SHARE_FLOATING);
    esg_case_destroy(&c);
}
END_TEST

/* Intersection edges, corner guesses and init, decoded into the core's
   fields; the multi-block examples decode with their shared edges. */
#define SURF_W "{\"name\": \"w\", \"kind\": \"builtin\", \"builtin\": \"wavy_plane\"}"
START_TEST(intersection_fields)
{
    const char *text = CASE_(
        SURF ", " SURF_W,
        "{\"name\": \"p\", \"surface\": \"s\", \"dims\": [5, 4], \"init\": \"elliptic_edges\", "
        "\"corners\": {\"imax_jmin\": [0.9, 0], \"imax_jmax\": [0.8, 1]}, \"edges\": "
        "{\"imin\": {\"u\": 0}, \"imax\": {\"intersect\": \"w\", \"orthogonal\": true}, "
        "\"jmin\": {\"v\": 0}, \"jmax\": {\"intersect\": \"w\"}}}",
        "");
    esg_error_t err = {0};
    esg_case_t *c = NULL;
    ck_assert_msg(decode_text(text, &c, &err) == ESG_OK, "%s", err.msg);
    const esg_patch_t *p = c->patch[0];
    ck_assert_int_eq(p->edge[ESG_IMAX].kind, ESG_EDGE_INTERSECT);
    ck_assert_ptr_eq(p->edge[ESG_IMAX].other, c->surf[1]);
    ck_assert_int_eq(p->edge[ESG_IMAX].orthogonal, 1);
    ck_assert_int_eq(p->edge[ESG_JMAX].kind, ESG_EDGE_INTERSECT);
    ck_assert_int_eq(p->edge[ESG_JMAX].orthogonal, 0);
    ck_assert_int_eq(p->elliptic_edges, 1);
    ck_assert(isnan(p->corner_guess[0][0]) && isnan(p->corner_guess[2][1]));
    ck_assert(p->corner_guess[1][0] == 0.9 && p->corner_guess[1][1] == 0);
    ck_assert(p->corner_guess[3][0] == 0.8 && p->corner_guess[3][1] == 1);
    esg_case_destroy(&c);
    const char *files[] = {"examples/t1.json", "examples/t4.json", "examples/t9.json",
                           "examples/split-saddle.json", "examples/orthogonal.json"};
    const size_t nsh[] = {0, 0, 1, 4, 0};
    for (size_t k = 0; k < 5; k++) {
        ck_assert_msg(esg_case_load(files[k], &c, &err) == ESG_OK, "%s: %s", files[k], err.msg);
        ck_assert_uint_eq(c->nshared, nsh[k]);
        esg_case_destroy(&c);
    }
    ck_assert_int_eq(esg_case_load("examples/t9.json", &c, &err), ESG_OK);
    const esg_shared_t *sh = &c->shared[0];
    ck_assert(sh->pa == 0 && sh->sa == ESG_JMIN && sh->pb == 1 && sh->sb == ESG_JMIN);
    ck_assert(sh->wa == 0.2 && sh->wb == 0.8 && sh->reversed == 0 && sh->kind == ESG_SHARE_FIXED);
    ck_assert_ptr_eq(c->patch[0]->edge[ESG_JMIN].other, c->patch[1]->surf);
    ck_assert_ptr_eq(c->patch[1]->edge[ESG_JMIN].other, c->patch[0]->surf);
    esg_case_destroy(&c);
}
END_TEST

typedef struct {
    const char *what;
    const char *text;
    esg_status status;
    const char *expect;   /* substring of the message: the field path */
} bad_case_t;

static const bad_case_t bad[] = {
    {"missing dims", CASE_P("{\"name\": \"p\", \"surface\": \"s\", \"edges\": " EDGES "}"),
     ESG_EINVAL, "patches[0].dims: missing"},
    {"missing edge", CASE_P("{\"name\": \"p\", \"surface\": \"s\", \"dims\": [21, 17], \"edges\": "
                            "{\"imin\": {\"u\": 0}, \"imax\": {\"u\": 1}, \"jmin\": {\"v\": 0}}}"),
     ESG_EINVAL, "patches[0].edges.jmax: missing"},
    {"missing surfaces", "{\"name\": \"c\", \"patches\": []}", ESG_EINVAL, "surfaces: missing"},
    {"missing name", "{\"surfaces\": [" SURF "], \"patches\": [" PATCH_("") "]}", ESG_EINVAL,
     "name: missing"},
    {"empty patches", CASE_(SURF, "", ""), ESG_EINVAL, "patches: must not be empty"},
    {"dims wrong type", CASE_P("{\"name\": \"p\", \"surface\": \"s\", \"dims\": \"21x17\", "
                               "\"edges\": " EDGES "}"),
     ESG_EINVAL, "patches[0].dims: expected an array"},
    {"dims one entry", CASE_P("{\"name\": \"p\", \"surface\": \"s\", \"dims\": [21], "
                              "\"edges\": " EDGES "}"),
     ESG_EINVAL, "patches[0].dims"},
    {"dims < 3", CASE_P("{\"name\": \"p\", \"surface\": \"s\", \"dims\": [21, 2], "
                        "\"edges\": " EDGES "}"),
     ESG_EINVAL, "patches[0].dims[1]: must be >= 3, got 2"},
    {"dims not integer", CASE_P("{\"name\": \"p\", \"surface\": \"s\", \"dims\": [21.5, 17], "
                                "\"edges\": " EDGES "}"),
     ESG_EINVAL, "patches[0].dims[0]: expected an integer"},
    {"huge dims", CASE_P("{\"name\": \"p\", \"surface\": \"s\", \"dims\": [100000, 17], "
                         "\"edges\": " EDGES "}"),
     ESG_EINVAL, "patches[0].dims[0]: must be <= 4096"},
    {"huger dims", CASE_P("{\"name\": \"p\", \"surface\": \"s\", \"dims\": [1e300, 1e300], "
                          "\"edges\": " EDGES "}"),
     ESG_EINVAL, "patches[0].dims[0]"},
    {"Inf via 1e999",
     CASE_P("{\"name\": \"p\", \"surface\": \"s\", \"dims\": [21, 17], \"edges\": "
            "{\"imin\": {\"u\": 1e999}, \"imax\": {\"u\": 1}, \"jmin\": {\"v\": 0}, "
            "\"jmax\": {\"v\": 1}}}"),
     ESG_EINVAL, "patches[0].edges.imin.u: not a finite number"},
    {"NaN as a string",
     CASE_P("{\"name\": \"p\", \"surface\": \"s\", \"dims\": [21, 17], \"edges\": "
            "{\"imin\": {\"u\": \"NaN\"}, \"imax\": {\"u\": 1}, \"jmin\": {\"v\": 0}, "
            "\"jmax\": {\"v\": 1}}}"),
     ESG_EINVAL, "patches[0].edges.imin.u: expected a number, got a string"},
    {"-Inf in a box", CASE_P(CTRL("{\"boxes\": [{\"i\": [1, 2], \"j\": [1, 2], \"f\": -1e999}]}")),
     ESG_EINVAL, "patches[0].control.boxes[0].f: not a finite"},
    {"unknown surface name",
     CASE_P("{\"name\": \"p\", \"surface\": \"nope\", \"dims\": [21, 17], \"edges\": " EDGES "}"),
     ESG_EINVAL, "patches[0].surface: unknown surface 'nope'"},
    {"unknown builtin",
     CASE_("{\"name\": \"s\", \"kind\": \"builtin\", \"builtin\": \"klein_bottle\"}", PATCH_(""),
           ""),
     ESG_EINVAL, "surfaces[0].builtin: unknown builtin surface 'klein_bottle'"},
    {"unknown kind",
     CASE_("{\"name\": \"s\", \"kind\": \"nurbs\", \"builtin\": \"plane\"}", PATCH_(""), ""),
     ESG_EINVAL, "surfaces[0].kind"},
    {"lattice with a builtin",
     CASE_("{\"name\": \"s\", \"kind\": \"lattice\", \"builtin\": \"plane\"}", PATCH_(""), ""),
     ESG_EINVAL, "surfaces[0].builtin: unknown key"},
    {"remote without a domain", CASE_("{\"name\": \"s\", \"kind\": \"remote\"}", PATCH_(""), ""),
     ESG_EINVAL, "surfaces[0].domain: required"},
    {"remote, empty domain",
     CASE_("{\"name\": \"s\", \"kind\": \"remote\", \"domain\": [0, 1, 1, 1]}", PATCH_(""), ""),
     ESG_EINVAL, "surfaces[0].domain: [0, 1, 1, 1] is empty"},
    {"remote, short domain",
     CASE_("{\"name\": \"s\", \"kind\": \"remote\", \"domain\": [0, 1, 1]}", PATCH_(""), ""),
     ESG_EINVAL, "surfaces[0].domain"},
    {"remote, bad transport",
     CASE_("{\"name\": \"s\", \"kind\": \"remote\", \"domain\": [0, 1, 0, 1], "
           "\"transport\": \"smoke\"}", PATCH_(""), ""),
     ESG_EINVAL, "surfaces[0].transport"},
    {"edge outside a declared domain",
     CASE_("{\"name\": \"s\", \"kind\": \"lattice\", \"domain\": [0.08280305893450601, 1, 0, 1]}",
           PATCH_(""), ""),
     ESG_EDOMAIN, "patches[0].edges.imin.u: 0 is outside the domain u in [0.082803058934506013, 1]"},
    {"unknown builtin parameter",
     CASE_("{\"name\": \"s\", \"kind\": \"builtin\", \"builtin\": \"distorted_plane\", "
           "\"params\": {\"ampp\": 0.1}}",
           PATCH_(""), ""),
     ESG_EINVAL, "surfaces[0].params.ampp: unknown key"},
    {"bad builtin parameter value",
     CASE_("{\"name\": \"s\", \"kind\": \"builtin\", \"builtin\": \"distorted_plane\", "
           "\"params\": {\"scale\": -2}}",
           PATCH_(""), ""),
     ESG_EINVAL, "surfaces[0]"},
    {"parameter as a string",
     CASE_("{\"name\": \"s\", \"kind\": \"builtin\", \"builtin\": \"distorted_plane\", "
           "\"params\": {\"amp\": \"0.1\"}}",
           PATCH_(""), ""),
     ESG_EINVAL, "surfaces[0].params.amp: expected a number"},
    {"edge outside the domain",
     CASE_P("{\"name\": \"p\", \"surface\": \"s\", \"dims\": [21, 17], \"edges\": "
            "{\"imin\": {\"u\": 0}, \"imax\": {\"u\": 1.5}, \"jmin\": {\"v\": 0}, "
            "\"jmax\": {\"v\": 1}}}"),
     ESG_EDOMAIN, "patches[0].edges.imax.u: 1.5 is outside the domain"},
    {"edge below the domain",
     CASE_P("{\"name\": \"p\", \"surface\": \"s\", \"dims\": [21, 17], \"edges\": "
            "{\"imin\": {\"u\": 0}, \"imax\": {\"u\": 1}, \"jmin\": {\"v\": -0.01}, "
            "\"jmax\": {\"v\": 1}}}"),
     ESG_EDOMAIN, "patches[0].edges.jmin.v"},
    {"edge with u and v",
     CASE_P("{\"name\": \"p\", \"surface\": \"s\", \"dims\": [21, 17], \"edges\": "
            "{\"imin\": {\"u\": 0, \"v\": 0}, \"imax\": {\"u\": 1}, \"jmin\": {\"v\": 0}, "
            "\"jmax\": {\"v\": 1}}}"),
     ESG_EINVAL, "patches[0].edges.imin: needs exactly one"},
    {"edge kinds do not face",
     CASE_P("{\"name\": \"p\", \"surface\": \"s\", \"dims\": [21, 17], \"edges\": "
            "{\"imin\": {\"u\": 0}, \"imax\": {\"v\": 1}, \"jmin\": {\"v\": 0}, "
            "\"jmax\": {\"v\": 1}}}"),
     ESG_EINVAL, "patches[0].edges.imax"},
    {"empty patch",
     CASE_P("{\"name\": \"p\", \"surface\": \"s\", \"dims\": [21, 17], \"edges\": "
            "{\"imin\": {\"u\": 0.5}, \"imax\": {\"u\": 0.5}, \"jmin\": {\"v\": 0}, "
            "\"jmax\": {\"v\": 1}}}"),
     ESG_EINVAL, "patches[0].edges.imax.u"},
    {"intersection edge",
     CASE_P("{\"name\": \"p\", \"surface\": \"s\", \"dims\": [21, 17], \"edges\": "
            "{\"imin\": {\"intersect\": \"s\"}, \"imax\": {\"u\": 1}, \"jmin\": {\"v\": 0}, "
            "\"jmax\": {\"v\": 1}}}"),
     ESG_EINVAL, "patches[0].edges.imin.intersect: 's' is the patch's own surface"},
    {"intersection with an unknown surface",
     CASE_P("{\"name\": \"p\", \"surface\": \"s\", \"dims\": [21, 17], \"edges\": "
            "{\"imin\": {\"u\": 0}, \"imax\": {\"intersect\": \"zz\"}, \"jmin\": {\"v\": 0}, "
            "\"jmax\": {\"v\": 1}}}"),
     ESG_EINVAL, "patches[0].edges.imax.intersect: unknown surface 'zz'"},
    {"intersection not a name",
     CASE_P("{\"name\": \"p\", \"surface\": \"s\", \"dims\": [21, 17], \"edges\": "
            "{\"imin\": {\"u\": 0}, \"imax\": {\"intersect\": 3}, \"jmin\": {\"v\": 0}, "
            "\"jmax\": {\"v\": 1}}}"),
     ESG_EINVAL, "patches[0].edges.imax.intersect"},
    {"intersection and u",
     CASE_P("{\"name\": \"p\", \"surface\": \"s\", \"dims\": [21, 17], \"edges\": "
            "{\"imin\": {\"u\": 0}, \"imax\": {\"intersect\": \"s\", \"u\": 1}, "
            "\"jmin\": {\"v\": 0}, \"jmax\": {\"v\": 1}}}"),
     ESG_EINVAL, "patches[0].edges.imax: needs exactly one of"},
    {"neighbouring lines of one kind",
     CASE_(SURF ", " SURF_W,
           "{\"name\": \"p\", \"surface\": \"s\", \"dims\": [21, 17], \"edges\": "
           "{\"imin\": {\"u\": 0}, \"imax\": {\"intersect\": \"w\"}, \"jmin\": {\"u\": 1}, "
           "\"jmax\": {\"intersect\": \"w\"}}}", ""),
     ESG_EINVAL, "patches[0].edges.jmin: must be a v-line"},
    {"corner guess unknown key",
     CASE_(SURF ", " SURF_W,
           "{\"name\": \"p\", \"surface\": \"s\", \"dims\": [21, 17], \"corners\": "
           "{\"imax_jmid\": [1, 0]}, \"edges\": {\"imin\": {\"u\": 0}, \"imax\": {\"intersect\": "
           "\"w\"}, \"jmin\": {\"v\": 0}, \"jmax\": {\"v\": 1}}}", ""),
     ESG_EINVAL, "patches[0].corners.imax_jmid: unknown key"},
    {"corner guess of a parameter-line corner",
     CASE_P(PATCH_(", \"corners\": {\"imax_jmax\": [1, 1]}")),
     ESG_EINVAL, "patches[0].corners.imax_jmax: edges imax and jmax are parameter lines"},
    {"corner guess not a pair",
     CASE_(SURF ", " SURF_W,
           "{\"name\": \"p\", \"surface\": \"s\", \"dims\": [21, 17], \"corners\": "
           "{\"imax_jmin\": [1]}, \"edges\": {\"imin\": {\"u\": 0}, \"imax\": {\"intersect\": "
           "\"w\"}, \"jmin\": {\"v\": 0}, \"jmax\": {\"v\": 1}}}", ""),
     ESG_EINVAL, "patches[0].corners.imax_jmin: expected 2 numbers, got 1"},
    {"corner guess outside",
     CASE_(SURF ", " SURF_W,
           "{\"name\": \"p\", \"surface\": \"s\", \"dims\": [21, 17], \"corners\": "
           "{\"imax_jmin\": [1.5, 0]}, \"edges\": {\"imin\": {\"u\": 0}, \"imax\": {\"intersect\": "
           "\"w\"}, \"jmin\": {\"v\": 0}, \"jmax\": {\"v\": 1}}}", ""),
     ESG_EDOMAIN, "patches[0].corners.imax_jmin: (1.5, 0) is outside the domain"},
    {"init unknown", CASE_P(PATCH_(", \"init\": \"TFI\"")), ESG_EINVAL,
     "patches[0].init: must be \"tfi\" or \"elliptic_edges\", got 'TFI'"},
    {"orthogonal not a bool",
     CASE_P("{\"name\": \"p\", \"surface\": \"s\", \"dims\": [21, 17], \"edges\": "
            "{\"imin\": {\"u\": 0, \"orthogonal\": 1}, \"imax\": {\"u\": 1}, \"jmin\": {\"v\": 0}, "
            "\"jmax\": {\"v\": 1}}}"),
     ESG_EINVAL, "patches[0].edges.imin.orthogonal: expected a boolean"},
    {"duplicate surface names", CASE_(SURF ", " SURF, PATCH_(""), ""), ESG_EINVAL,
     "surfaces[1].name: duplicate surface name 's'"},
    {"duplicate patch names", CASE_(SURF, PATCH_("") ", " PATCH_(""), ""), ESG_EINVAL,
     "patches[1].name: duplicate patch name 'p'"},
    {"duplicate key", CASE_P("{\"name\": \"p\", \"name\": \"q\", \"surface\": \"s\", "
                             "\"dims\": [21, 17], \"edges\": " EDGES "}"),
     ESG_EINVAL, "patches[0].name: duplicate key"},
    {"unknown key in a patch", CASE_P(PATCH_(", \"Dims\": [3, 3]")), ESG_EINVAL,
     "patches[0].Dims: unknown key"},
    {"unknown top-level key", CASE_(SURF, PATCH_(""), ", \"solvr\": {}"), ESG_EINVAL,
     "solvr: unknown key"},
    {"unknown solver key", CASE_(SURF, PATCH_(""), ", \"solver\": {\"tolerance\": 1}"), ESG_EINVAL,
     "solver.tolerance: unknown key"},
    {"bad solver space", CASE_(SURF, PATCH_(""), ", \"solver\": {\"space\": \"Physical\"}"),
     ESG_EINVAL, "solver.space"},
    {"bad sequencing", CASE_(SURF, PATCH_(""), ", \"solver\": {\"sequencing\": \"yes\"}"),
     ESG_EINVAL, "solver.sequencing: must be \"auto\", \"on\" or \"off\", got 'yes'"},
    {"bad linear", CASE_(SURF, PATCH_(""), ", \"solver\": {\"linear\": \"umfpack\"}"),
     ESG_EINVAL, "solver.linear: must be \"auto\", \"direct\" or \"krylov\", got 'umfpack'"},
    {"chord not a boolean", CASE_(SURF, PATCH_(""), ", \"solver\": {\"chord\": 1}"),
     ESG_EINVAL, "solver.chord: expected a boolean"},
    {"solver tol 0", CASE_(SURF, PATCH_(""), ", \"solver\": {\"tol\": 0}"), ESG_EINVAL,
     "solver.tol: must be > 0"},
    {"solver untangle_size < 0", CASE_(SURF, PATCH_(""), ", \"solver\": {\"untangle_size\": -1}"),
     ESG_EINVAL, "solver.untangle_size: must be >= 0"},
    {"solver untangle not bool", CASE_(SURF, PATCH_(""), ", \"solver\": {\"untangle\": 1}"),
     ESG_EINVAL, "solver.untangle"},
    {"solver max_iter 0", CASE_(SURF, PATCH_(""), ", \"solver\": {\"max_iter\": 0}"), ESG_EINVAL,
     "solver.max_iter: must be >= 1"},
    {"box out of range", CASE_P(CTRL("{\"boxes\": [{\"i\": [1, 22], \"j\": [1, 17], \"f\": 2}]}")),
     ESG_EINVAL, "patches[0].control.boxes[0].i[1]: must be <= 21"},
    {"box index 0", CASE_P(CTRL("{\"boxes\": [{\"i\": [1, 2], \"j\": [0, 17], \"f\": 2}]}")),
     ESG_EINVAL, "patches[0].control.boxes[0].j[0]: must be >= 1"},
    {"box reversed", CASE_P(CTRL("{\"boxes\": [{\"i\": [5, 2], \"j\": [1, 17], \"f\": 2}]}")),
     ESG_EINVAL, "patches[0].control.boxes[0].i: empty range"},
    {"box without values", CASE_P(CTRL("{\"boxes\": [{\"i\": [1, 2], \"j\": [1, 17]}]}")),
     ESG_EINVAL, "patches[0].control.boxes[0]: needs"},
    {"negative f",
     CASE_P(CTRL("{\"boxes\": [{\"i\": [1, 2], \"j\": [1, 2], \"f\": 1}, "
                 "{\"i\": [1, 2], \"j\": [1, 2], \"f\": -1}]}")),
     ESG_EINVAL, "patches[0].control.boxes[1].f: must be > 0"},
    {"zero g", CASE_P(CTRL("{\"boxes\": [{\"i\": [1, 2], \"j\": [1, 2], \"g\": 0}]}")), ESG_EINVAL,
     "patches[0].control.boxes[0].g: must be > 0"},
    {"f_nodes wrong count", CASE_P(CTRL("{\"f_nodes\": [1, 2, 3]}")), ESG_EINVAL,
     "patches[0].control.f_nodes: expected I*J = 357 numbers, got 3"},
    {"g_nodes not an array", CASE_P(CTRL("{\"g_nodes\": 1}")), ESG_EINVAL,
     "patches[0].control.g_nodes: expected an array"},
    {"auto a = 0", CASE_P(CTRL("{\"auto\": {\"C\": 0.2, \"a\": 0}}")), ESG_EINVAL,
     "patches[0].control.auto.a: must be > 0"},
    {"auto negative C", CASE_P(CTRL("{\"auto\": {\"C_eta\": -0.2}}")), ESG_EINVAL,
     "patches[0].control.auto.C_eta"},
    {"unsafe patch name",
     CASE_P("{\"name\": \"../../etc/x\", \"surface\": \"s\", \"dims\": [21, 17], \"edges\": " EDGES
            "}"),
     ESG_EINVAL, "patches[0].name"},
    {"long name",
     CASE_P("{\"name\": \"p123456789012345678901234567890123456789012345678901234567890123\", "
            "\"surface\": \"s\", \"dims\": [21, 17], \"edges\": " EDGES "}"),
     ESG_EINVAL, "patches[0].name: longer than 63"},
    {"null patch", CASE_(SURF, "null", ""), ESG_EINVAL, "patches[0]: expected an object"},
    {"top level array", "[1, 2]", ESG_EINVAL, "expected an object"},
    {"shared edge unknown patch",
     CASE_(SURF, PATCH_(""), ", \"shared_edges\": [{\"a\": {\"patch\": \"p\", \"edge\": \"imin\"}, "
                             "\"b\": {\"patch\": \"zz\", \"edge\": \"imin\"}}]"),
     ESG_EINVAL, "shared_edges[0].b.patch: unknown patch 'zz'"},
    {"shared edge node counts",
     CASE_(SURF, PATCH_(""), ", \"shared_edges\": [{\"a\": {\"patch\": \"p\", \"edge\": \"imin\"}, "
                             "\"b\": {\"patch\": \"p\", \"edge\": \"jmin\"}}]"),
     ESG_EINVAL, "shared_edges[0]: edge a has 17 nodes but edge b has 21"},
    {"shared edge weights",
     CASE_(SURF, PATCH_(""), ", \"shared_edges\": [{\"a\": {\"patch\": \"p\", \"edge\": \"imin\"}, "
                             "\"b\": {\"patch\": \"p\", \"edge\": \"imax\"}, \"weights\": [0.5, 0.6]}]"),
     ESG_EINVAL, "shared_edges[0].weights"},
    {"shared edge twice",
     CASE_(SURF, PATCH_("") ", {\"name\": \"q\", \"surface\": \"s\", \"dims\": [21, 17], "
                            "\"edges\": " EDGES "}",
           ", \"shared_edges\": [{\"a\": {\"patch\": \"p\", \"edge\": \"imax\"}, "
           "\"b\": {\"patch\": \"q\", \"edge\": \"imin\"}}, {\"a\": {\"patch\": \"q\", \"edge\": "
           "\"imax\"}, \"b\": {\"patch\": \"p\", \"edge\": \"imax\"}}]"),
     ESG_EINVAL, "shared_edges[1].b: edge p.imax is shared twice (also by shared_edges[0])"},
    {"shared edge with itself",
     CASE_(SURF, "{\"name\": \"p\", \"surface\": \"s\", \"dims\": [21, 21], \"edges\": " EDGES "}",
           ", \"shared_edges\": [{\"a\": {\"patch\": \"p\", \"edge\": \"imin\"}, "
                             "\"b\": {\"patch\": \"p\", \"edge\": \"jmax\"}}]"),
     ESG_EINVAL, "shared_edges[0].b: patch 'p' can share an edge with itself only between "
                 "opposite sides (imin with imax, jmin with jmax: a periodic side), not imin "
                 "with jmax"},
    {"collapsed intersection",
     CASE_(SURF_W2, "{\"name\": \"p\", \"surface\": \"s\", \"dims\": [21, 17], \"edges\": "
                    "{\"imin\": {\"u\": 0}, \"imax\": {\"intersect\": \"w\", \"collapsed\": "
                    "true}, \"jmin\": {\"v\": 0}, \"jmax\": {\"v\": 1}}}", ""),
     ESG_EINVAL, "patches[0].edges.imax.collapsed: only a parameter line (\"u\" or \"v\") can be "
                 "collapsed"},
    {"collapsed orthogonal",
     CASE_(SURF, "{\"name\": \"p\", \"surface\": \"s\", \"dims\": [21, 17], \"edges\": "
                 "{\"imin\": {\"u\": 0}, \"imax\": {\"u\": 1}, \"jmin\": {\"v\": 0}, "
                 "\"jmax\": {\"v\": 1, \"collapsed\": true, \"orthogonal\": true}}}", ""),
     ESG_EINVAL, "patches[0].edges.jmax.collapsed: a collapsed side (one point) cannot be "
                 "orthogonal"},
    {"shared edge same edge",
     CASE_(SURF, PATCH_(""), ", \"shared_edges\": [{\"a\": {\"patch\": \"p\", \"edge\": \"imin\"}, "
                             "\"b\": {\"patch\": \"p\", \"edge\": \"imin\"}}]"),
     ESG_EINVAL, "shared_edges[0].b: is the same edge as a"},
    {"shared edge bad kind",
     CASE_(SURF, PATCH_("") ", {\"name\": \"q\", \"surface\": \"s\", \"dims\": [21, 17], "
                            "\"edges\": " EDGES "}",
           ", \"shared_edges\": [{\"a\": {\"patch\": \"p\", \"edge\": \"imax\"}, "
           "\"b\": {\"patch\": \"q\", \"edge\": \"imin\"}, \"kind\": \"glued\"}]"),
     ESG_EINVAL, "shared_edges[0].kind: must be \"fixed\" or \"floating\""},
    {"shared edge negative weight",
     CASE_(SURF, PATCH_("") ", {\"name\": \"q\", \"surface\": \"s\", \"dims\": [21, 17], "
                            "\"edges\": " EDGES "}",
           ", \"shared_edges\": [{\"a\": {\"patch\": \"p\", \"edge\": \"imax\"}, "
           "\"b\": {\"patch\": \"q\", \"edge\": \"imin\"}, \"weights\": [1.5, -0.5]}]"),
     ESG_EINVAL, "shared_edges[0].weights: must be two numbers >= 0 with sum 1"},
    {"shared edge bad side",
     CASE_(SURF, PATCH_(""), ", \"shared_edges\": [{\"a\": {\"patch\": \"p\", \"edge\": \"imid\"}, "
                             "\"b\": {\"patch\": \"p\", \"edge\": \"imin\"}}]"),
     ESG_EINVAL, "shared_edges[0].a.edge: must be"},
    {"shared edges not an array", CASE_(SURF, PATCH_(""), ", \"shared_edges\": {}"), ESG_EINVAL,
     "shared_edges: expected an array"},
    {"trailing garbage", CASE_P(PATCH_("")) " x", ESG_EINVAL, "offset"},
    {"empty text", "", ESG_EINVAL, "empty"},
    {"truncated", "{\"name\": \"c\", \"surfaces\": [", ESG_EINVAL, "syntax error"},
};

START_TEST(bad_inputs)
{
    int i = _i;
    const bad_case_t *b = &bad[i];
    esg_error_t err = {0};
    esg_case_t *c = NULL;
    esg_status st = decode_text(b->text, &c, &err);
    ck_assert_msg(st == b->status, "%s: status %d (%s), want %d; message '%s'", b->what, st,
                  esg_strerror(st), b->status, err.msg);
    ck_assert_ptr_null(c);
    ck_assert_int_eq(err.status, st);
    ck_assert_msg(strstr(err.msg, b->expect) != NULL, "%s: message '%s' lacks '%s'", b->what,
                  err.msg, b->expect);
}
END_TEST

static char *write_temp(const char *text, size_t n)
{
    char *path = strdup("/tmp/esg_test_case_XXXXXX");
    int fd = mkstemp(path);
    ck_assert_int_ge(fd, 0);
    ck_assert(write(fd, text, n) == (ssize_t)n);
    close(fd);
    return path;
}

START_TEST(load_errors)
{
    esg_error_t err = {0};
    esg_case_t *c = NULL;
    ck_assert_int_eq(esg_case_load("/nonexistent/case.json", &c, &err), ESG_EIO);
    ck_assert_ptr_null(c);
    ck_assert_int_eq(esg_case_load("examples", &c, &err), ESG_EIO);
    char *p = write_temp("", 0);
    ck_assert_int_eq(esg_case_load(p, &c, &err), ESG_EINVAL);
    ck_assert_msg(strstr(err.msg, "empty"), "%s", err.msg);
    unlink(p);
    free(p);
    const char *t = CASE_P(PATCH_("")) "\n\n}";
    p = write_temp(t, strlen(t));
    ck_assert_int_eq(esg_case_load(p, &c, &err), ESG_EINVAL);
    ck_assert_msg(strstr(err.msg, "trailing"), "%s", err.msg);
    unlink(p);
    free(p);
    t = CASE_P(PATCH_("")) "\n";
    p = write_temp(t, strlen(t));
    ck_assert_msg(esg_case_load(p, &c, &err) == ESG_OK, "%s", err.msg);
    esg_case_destroy(&c);
    unlink(p);
    free(p);
}
END_TEST

/* The report of a TFI grid with a made-up history: every array has the
   right length and the coordinates read back bit for bit. */
START_TEST(report_object)
{
    esg_error_t err = {0};
    esg_case_t *c = NULL;
    ck_assert_msg(esg_case_load("examples/t5-manual.json", &c, &err) == ESG_OK, "%s", err.msg);
    esg_patch_t *p = c->patch[0];
    ck_assert_msg(esg_patch_init_tfi(p, &err) == ESG_OK, "%s", err.msg);
    esg_iter_t hist[2] = {{.iter = 1, .residual = 1.0 / 3.0, .step = 0.5, .lambda = 1},
                          {.iter = 2, .residual = 1e-11, .step = 1e-6, .lambda = 1}};
    esg_solve_result_t res = {.converged = 1, .iterations = 2, .residual0 = 2.0, .residual = 1e-11,
                              .nhist = 2, .hist = hist, .unknowns = 1458, .nnz = 12345,
                              .t_symbolic = 0.25, .t_numeric = 0.5, .t_total = 1.0};
    cJSON *rep = esg_report_json(c->name, c->patch, c->npatch, c->shared, c->nshared, &res);
    ck_assert_ptr_nonnull(rep);
    char *text = esg_json_print(rep);
    cJSON_Delete(rep);
    cJSON *r = esg_json_parse(text, strlen(text), &err);
    free(text);
    ck_assert_msg(r != NULL, "%s", err.msg);
    ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(r, "converged")));
    ck_assert_str_eq(cJSON_GetObjectItemCaseSensitive(r, "name")->valuestring, "t5-manual");
    long it = 0;
    ck_assert_int_eq(esg_json_get_int(r, "iterations", "", 1, 0, 100, &it, &err), ESG_OK);
    ck_assert_int_eq(it, 2);
    double h[2];
    ck_assert_int_eq(esg_json_get_doubles(cJSON_GetObjectItemCaseSensitive(r, "residual_history"),
                                          "residual_history", h, 2, &err),
                     ESG_OK);
    ck_assert(h[0] == 1.0 / 3.0 && h[1] == 1e-11);
    const cJSON *tm = cJSON_GetObjectItemCaseSensitive(r, "timing");
    double fact = 0, tot = 0;
    ck_assert_int_eq(esg_json_get_double(tm, "factorization", "timing", 1, &fact, &err), ESG_OK);
    ck_assert(fact == 0.75);
    ck_assert_int_eq(esg_json_get_double(tm, "total", "timing", 1, &tot, &err), ESG_OK);
    ck_assert(tot == 1.0);
    const char *tkeys[] = {"evaluation", "assembly", "symbolic", "numeric", "linear_solve"};
    for (size_t k = 0; k < 5; k++)
        ck_assert_int_eq(esg_json_get_double(tm, tkeys[k], "timing", 1, &tot, &err), ESG_OK);
    const cJSON *blocks = cJSON_GetObjectItemCaseSensitive(r, "blocks");
    ck_assert_int_eq(cJSON_GetArraySize(blocks), 1);
    const cJSON *b = cJSON_GetArrayItem(blocks, 0);
    long I = 0, J = 0;
    ck_assert_int_eq(esg_json_get_int(b, "I", "blocks[0]", 1, 0, 4096, &I, &err), ESG_OK);
    ck_assert_int_eq(esg_json_get_int(b, "J", "blocks[0]", 1, 0, 4096, &J, &err), ESG_OK);
    ck_assert(I == 27 && J == 27);
    size_t n = (size_t)(I * J);
    double *xyz = malloc(3 * n * sizeof *xyz), *uv = malloc(2 * n * sizeof *uv);
    double *f = malloc(n * sizeof *f), *g = malloc(n * sizeof *g);
    ck_assert_int_eq(esg_json_get_doubles(cJSON_GetObjectItemCaseSensitive(b, "xyz"), "xyz", xyz,
                                          3 * n, &err),
                     ESG_OK);
    ck_assert_int_eq(esg_json_get_doubles(cJSON_GetObjectItemCaseSensitive(b, "uv"), "uv", uv,
                                          2 * n, &err),
                     ESG_OK);
    ck_assert_int_eq(esg_json_get_doubles(cJSON_GetObjectItemCaseSensitive(b, "f"), "f", f, n,
                                          &err),
                     ESG_OK);
    ck_assert_int_eq(esg_json_get_doubles(cJSON_GetObjectItemCaseSensitive(b, "g"), "g", g, n,
                                          &err),
                     ESG_OK);
    ck_assert(memcmp(xyz, p->xyz, 3 * n * sizeof *xyz) == 0);
    ck_assert(memcmp(uv, p->uv, 2 * n * sizeof *uv) == 0);
    ck_assert(memcmp(f, p->f, n * sizeof *f) == 0);
    ck_assert(memcmp(g, p->g, n * sizeof *g) == 0);
    const cJSON *q = cJSON_GetObjectItemCaseSensitive(b, "quality");
    long cells = 0, folded = -1;
    ck_assert_int_eq(esg_json_get_int(q, "cells", "quality", 1, 0, 1 << 30, &cells, &err), ESG_OK);
    ck_assert_int_eq(cells, 26 * 26);
    ck_assert_int_eq(esg_json_get_int(q, "folded", "quality", 1, 0, 1 << 30, &folded, &err),
                     ESG_OK);
    ck_assert_int_eq(folded, 0);
    free(xyz);
    free(uv);
    free(f);
    free(g);
    cJSON_Delete(r);
    /* no result at all (a solve that never started) */
    rep = esg_report_json(c->name, c->patch, c->npatch, NULL, 0, NULL);
    ck_assert_ptr_nonnull(rep);
    ck_assert(cJSON_IsFalse(cJSON_GetObjectItemCaseSensitive(rep, "converged")));
    cJSON_Delete(rep);
    esg_case_destroy(&c);
}
END_TEST

static char *slurp_text(const char *path, size_t *len)
{
    FILE *fp = fopen(path, "rb");
    ck_assert_msg(fp != NULL, "%s", path);
    static char buf[1 << 18];
    *len = fread(buf, 1, sizeof buf - 1, fp);
    fclose(fp);
    buf[*len] = '\0';
    return buf;
}

/* PROTOCOL.md's first case file is examples/t2-p1.json, as it says. */
START_TEST(protocol_sample_is_the_example)
{
    size_t n = 0;
    char *doc = slurp_text("proto/PROTOCOL.md", &n);
    char *a = strstr(doc, "A case file is one JSON object");
    ck_assert_ptr_nonnull(a);
    a = strstr(a, "```json\n");
    ck_assert_ptr_nonnull(a);
    a += 8;
    char *b = strstr(a, "```");
    ck_assert_ptr_nonnull(b);
    esg_error_t err = {0};
    cJSON *sample = esg_json_parse(a, (size_t)(b - a), &err);
    ck_assert_msg(sample, "PROTOCOL.md sample: %s", err.msg);
    char *ex = slurp_text("examples/t2-p1.json", &n);
    cJSON *file = esg_json_parse(ex, n, &err);
    ck_assert_msg(file, "examples/t2-p1.json: %s", err.msg);
    ck_assert_msg(cJSON_Compare(sample, file, 1), "PROTOCOL.md's sample is not examples/t2-p1.json");
    cJSON_Delete(sample);
    cJSON_Delete(file);
}
END_TEST

static Suite *case_suite(void)
{
    Suite *s = suite_create("case");
    TCase *tc = tcase_create("case");
    tcase_set_timeout(tc, 60);
    tcase_add_test(tc, example_t0);
    tcase_add_test(tc, example_t2);
    tcase_add_test(tc, example_t5_manual);
    tcase_add_test(tc, good_variants);
    tcase_add_test(tc, intersection_fields);
    tcase_add_loop_test(tc, bad_inputs, 0, (int)(sizeof bad / sizeof bad[0]));
    tcase_add_test(tc, load_errors);
    tcase_add_test(tc, report_object);
    tcase_add_test(tc, protocol_sample_is_the_example);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(case_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
