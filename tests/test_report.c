/* test_report.c: the solve-result codec (proto/esg_report.h): every field
   of a result and of its iteration records survives encode + print +
   parse + decode bit for bit; a non-finite value travels as null; bad
   input is refused with the member's path; the report object carries the
   result's members beside its blocks. */
#include "esg_builtin.h"
#include "esg_json.h"
#include "esg_report.h"

#include <check.h>
#include <math.h>
#include <stdlib.h>
#include <stdio.h>
#include <string.h>

/* A result with every field set, each to a value no other field has. */
static void full_result(esg_solve_result_t *r)
{
    memset(r, 0, sizeof *r);
    r->converged = 1;
    r->iterations = 7;
    r->residual0 = 0.1 + 1e-17;
    r->residual = 3.3e-11;
    r->unknowns = 123456;
    r->nnz = 9876543;
    r->factorizations = 4;
    r->levels = 3;
    r->coarse_iterations = 11;
    r->linear = ESG_LINEAR_KRYLOV;
    r->lin_its = 4800000000L;
    r->lin_fallbacks = 2;
    r->control_relaxations = 5;
    r->control_accelerated = 1;
    r->forced_freeze = 2.5e-7;
    r->seq_abandoned = 1;
    r->abandoned_level = 2;
    r->abandoned_residual = 4.5e-5;
    snprintf(r->abandoned_why, sizeof r->abandoned_why, "solve: Newton stagnated");
    r->ctl_its = 123;
    r->forced_freeze_level = 3;
    r->untangled = 2;
    r->folded_elliptic = 28;
    r->folded_untangled = 1;
    r->untangle_its = 77;
    r->untangle_converged = 1;
    r->t_untangle = 0.3;
    r->t_eval = 0.01;
    r->t_assemble = 0.02;
    r->t_symbolic = 0.03;
    r->t_numeric = 0.04;
    r->t_solve = 0.05;
    r->t_total = 1.0 / 3.0;
    r->nhist = 2;
    r->hist = calloc(2, sizeof *r->hist);
    ck_assert_ptr_nonnull(r->hist);
    for (int k = 0; k < 2; k++) {
        esg_iter_t *it = &r->hist[k];
        it->iter = k + 1;
        it->residual = k ? 3.3e-11 : 1.0 / 7.0;
        it->step = 0.25 + k;
        it->lambda = k ? 1 : 0.5;
        it->frozen = k;
        it->chord = 1 - k;
        it->level = 1 - k;
        it->lin_its = 24 + k;
        it->ctl_its = 5 + k;
        it->forcing = k ? 1e-9 : 0.01;
        it->omega = k ? 0 : 0.5;
        it->t_eval = 0.001 * (k + 1);
        it->t_assemble = 0.002 * (k + 1);
        it->t_symbolic = 0.003 * (k + 1);
        it->t_numeric = 0.004 * (k + 1);
        it->t_solve = 0.005 * (k + 1);
        it->elapsed = 0.1 * (k + 1);
    }
}

/* o printed and parsed back (esg_json_number makes raw %.17g nodes, which
   only a parse turns into numbers); o is deleted. */
static cJSON *reparse(cJSON *o)
{
    char *text = esg_json_print(o);
    cJSON_Delete(o);
    ck_assert_ptr_nonnull(text);
    esg_error_t err = {0};
    cJSON *back = esg_json_parse(text, strlen(text), &err);
    free(text);
    ck_assert_msg(back != NULL, "%s", err.msg);
    return back;
}

/* encode, print, parse, decode */
static esg_status round_trip(const esg_solve_result_t *in, esg_solve_result_t *out,
                             esg_error_t *err)
{
    cJSON *o = cJSON_CreateObject();
    ck_assert_int_eq(esg_result_to_json(o, in, err), ESG_OK);
    char *text = esg_json_print(o);
    cJSON_Delete(o);
    ck_assert_ptr_nonnull(text);
    cJSON *back = esg_json_parse(text, strlen(text), err);
    free(text);
    ck_assert_ptr_nonnull(back);
    esg_status st = esg_result_from_json(back, "last", out, err);
    cJSON_Delete(back);
    return st;
}

#define SAME(f) ck_assert_msg(memcmp(&a->f, &b->f, sizeof a->f) == 0, "field " #f " differs")
static void same_result(const esg_solve_result_t *a, const esg_solve_result_t *b)
{
    SAME(converged); SAME(iterations); SAME(residual0); SAME(residual); SAME(unknowns);
    SAME(nnz); SAME(factorizations); SAME(levels); SAME(coarse_iterations); SAME(linear);
    SAME(lin_its); SAME(lin_fallbacks); SAME(control_relaxations); SAME(control_accelerated);
    SAME(forced_freeze); SAME(seq_abandoned); SAME(untangled); SAME(folded_elliptic);
    SAME(folded_untangled); SAME(untangle_its); SAME(untangle_converged); SAME(t_untangle);
    SAME(t_eval); SAME(t_assemble); SAME(t_symbolic); SAME(t_numeric); SAME(t_solve);
    SAME(t_total); SAME(nhist); SAME(abandoned_level); SAME(abandoned_residual);
    SAME(abandoned_why); SAME(ctl_its); SAME(forced_freeze_level);
    for (size_t k = 0; k < a->nhist; k++) {
        const esg_iter_t *x = &a->hist[k], *y = &b->hist[k];
        ck_assert_msg(memcmp(x, y, sizeof *x) == 0, "history[%zu] differs", k);
    }
}
#undef SAME

START_TEST(every_field_round_trips)
{
    esg_solve_result_t a, b;
    esg_error_t err = {0};
    full_result(&a);
    ck_assert_msg(round_trip(&a, &b, &err) == ESG_OK, "%s", err.msg);
    same_result(&a, &b);
    esg_solve_result_free(&b);
    /* the other enum values, no freeze, no untangling, no history */
    static const esg_linear kinds[] = {ESG_LINEAR_AUTO, ESG_LINEAR_DIRECT, ESG_LINEAR_PETSC};
    esg_solve_result_free(&a);
    for (int k = 0; k < 3; k++) {
        memset(&a, 0, sizeof a);
        a.linear = kinds[k];
        ck_assert_msg(round_trip(&a, &b, &err) == ESG_OK, "%s", err.msg);
        same_result(&a, &b);
        esg_solve_result_free(&b);
    }
}
END_TEST

START_TEST(not_finite_travels_as_null)
{
    esg_solve_result_t a, b;
    esg_error_t err = {0};
    full_result(&a);
    a.residual = NAN;
    a.hist[0].step = INFINITY;
    cJSON *o = cJSON_CreateObject();
    ck_assert_int_eq(esg_result_to_json(o, &a, &err), ESG_OK);
    ck_assert(cJSON_IsNull(cJSON_GetObjectItemCaseSensitive(o, "residual")));
    cJSON_Delete(o);
    ck_assert_msg(round_trip(&a, &b, &err) == ESG_OK, "%s", err.msg);
    ck_assert(isnan(b.residual) && isnan(b.hist[0].step));
    ck_assert(b.hist[1].step == a.hist[1].step);
    esg_solve_result_free(&a);
    esg_solve_result_free(&b);
}
END_TEST

/* Change one member of an encoded result (path "a.b" or "history[0].x"),
   decode, expect ESG_EINVAL naming `needle`. */
static void refused(const char *group, const char *key, cJSON *value, const char *needle)
{
    esg_solve_result_t a, b;
    esg_error_t err = {0};
    full_result(&a);
    cJSON *o = cJSON_CreateObject();
    ck_assert_int_eq(esg_result_to_json(o, &a, &err), ESG_OK);
    esg_solve_result_free(&a);
    o = reparse(o);
    cJSON *parent = o;
    if (group && strcmp(group, "history[0]") == 0)
        parent = cJSON_GetArrayItem(cJSON_GetObjectItemCaseSensitive(o, "history"), 0);
    else if (group)
        parent = cJSON_GetObjectItemCaseSensitive(o, group);
    cJSON_DeleteItemFromObjectCaseSensitive(parent, key);
    if (value)
        cJSON_AddItemToObject(parent, key, value);
    esg_status st = esg_result_from_json(o, "last", &b, &err);
    cJSON_Delete(o);
    ck_assert_int_eq(st, ESG_EINVAL);
    ck_assert_msg(strstr(err.msg, needle), "'%s' lacks '%s'", err.msg, needle);
    ck_assert_ptr_null(b.hist);
}

START_TEST(bad_input_refused_by_name)
{
    refused(NULL, "iterations", cJSON_CreateNumber(-1), "last.iterations");
    refused(NULL, "iterations", cJSON_CreateNumber(2.5), "last.iterations");
    refused(NULL, "iterations", NULL, "last.iterations: missing");
    refused(NULL, "converged", cJSON_CreateNumber(1), "last.converged");
    refused(NULL, "unknowns", cJSON_CreateNumber(1e300), "last.unknowns");
    refused("solver", "linear", cJSON_CreateString("lu"), "last.solver.linear");
    refused("solver", "control_frozen_at", cJSON_CreateNumber(-1), "control_frozen_at");
    refused("solver", "untangle", cJSON_CreateString("x"), "last.solver.untangle");
    refused("timing", "total", cJSON_CreateNumber(-0.5), "last.timing.total");
    refused("history[0]", "omega", cJSON_CreateString("x"), "last.history[0].omega");
    refused("history[0]", "level", cJSON_CreateNumber(3e9), "last.history[0].level");
    refused(NULL, "history", cJSON_CreateObject(), "last.history");
    refused(NULL, "residual_history", cJSON_CreateArray(), "residual_history");
    esg_solve_result_t b;
    esg_error_t err = {0};
    ck_assert_int_eq(esg_result_from_json(NULL, "last", &b, &err), ESG_EINVAL);
}
END_TEST

/* The report: the result's members (the same encoding), one block per
   patch with its arrays and quality, and the shared edges. */
START_TEST(report_carries_result_and_blocks)
{
    esg_error_t err = {0};
    esg_surface_t *s = NULL;
    ck_assert_int_eq(esg_builtin_new("plane", "p", NULL, 0, &s, &err), ESG_OK);
    esg_patch_t *p = esg_patch_new("blk", s, 5, 4, &err);
    ck_assert_ptr_nonnull(p);
    p->edge[ESG_IMIN] = (esg_edge_t){.kind = ESG_EDGE_ULINE, .value = 0};
    p->edge[ESG_IMAX] = (esg_edge_t){.kind = ESG_EDGE_ULINE, .value = 1};
    p->edge[ESG_JMIN] = (esg_edge_t){.kind = ESG_EDGE_VLINE, .value = 0};
    p->edge[ESG_JMAX] = (esg_edge_t){.kind = ESG_EDGE_VLINE, .value = 1};
    ck_assert_int_eq(esg_patch_init_tfi(p, &err), ESG_OK);
    esg_solve_result_t a;
    full_result(&a);
    cJSON *r = esg_report_json("case", &p, 1, NULL, 0, &a);
    ck_assert_ptr_nonnull(r);
    r = reparse(r);
    cJSON *only = cJSON_CreateObject();
    ck_assert_int_eq(esg_result_to_json(only, &a, &err), ESG_OK);
    only = reparse(only);
    for (const cJSON *x = only->child; x; x = x->next)
        ck_assert_msg(cJSON_Compare(x, cJSON_GetObjectItemCaseSensitive(r, x->string), 1),
                      "report.%s is not the result's encoding", x->string);
    const cJSON *b = cJSON_GetArrayItem(cJSON_GetObjectItemCaseSensitive(r, "blocks"), 0);
    ck_assert_int_eq(cJSON_GetArraySize(cJSON_GetObjectItemCaseSensitive(b, "xyz")), 60);
    const cJSON *q = cJSON_GetObjectItemCaseSensitive(b, "quality");
    ck_assert_int_eq((int)cJSON_GetNumberValue(cJSON_GetObjectItemCaseSensitive(q, "cells")), 12);
    ck_assert_int_eq((int)cJSON_GetNumberValue(cJSON_GetObjectItemCaseSensitive(q, "folded")), 0);
    ck_assert_int_eq(cJSON_GetArraySize(cJSON_GetObjectItemCaseSensitive(r, "shared_edges")), 0);
    const cJSON *tm = cJSON_GetObjectItemCaseSensitive(r, "timing");
    ck_assert(cJSON_GetNumberValue(cJSON_GetObjectItemCaseSensitive(tm, "factorization")) ==
              a.t_symbolic + a.t_numeric);
    cJSON_Delete(only);
    cJSON_Delete(r);
    esg_solve_result_free(&a);
    esg_patch_destroy(&p);
    esg_surface_destroy(&s);
}
END_TEST

int main(void)
{
    Suite *s = suite_create("report");
    TCase *tc = tcase_create("codec");
    tcase_add_test(tc, every_field_round_trips);
    tcase_add_test(tc, not_finite_travels_as_null);
    tcase_add_test(tc, bad_input_refused_by_name);
    tcase_add_test(tc, report_carries_result_and_blocks);
    suite_add_tcase(s, tc);
    SRunner *sr = srunner_create(s);
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
