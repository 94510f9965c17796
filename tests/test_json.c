/* test_json.c: the strict JSON helpers: parsing, 17-digit numbers, getters. */
#include "esg_json.h"

#include <check.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* Parse a string literal (without its NUL). */
static cJSON *parse_s(const char *s, esg_error_t *err)
{
    return esg_json_parse(s, strlen(s), err);
}

START_TEST(rejects_trailing_garbage)
{
    const char *bad[] = {"{} x", "{}{}", "[1] ]", "1 2", "{\"a\":1},", "true false", "\"s\"\"t\""};
    for (size_t k = 0; k < sizeof bad / sizeof bad[0]; k++) {
        esg_error_t err = {0};
        cJSON *j = parse_s(bad[k], &err);
        ck_assert_msg(j == NULL, "accepted '%s'", bad[k]);
        ck_assert_int_eq(err.status, ESG_EINVAL);
        ck_assert_msg(strstr(err.msg, "offset") != NULL, "message '%s'", err.msg);
    }
}
END_TEST

START_TEST(trailing_garbage_offset)
{
    esg_error_t err = {0};
    ck_assert_ptr_null(parse_s("{\"a\": 1}   z", &err));
    ck_assert_msg(strstr(err.msg, "offset 11") != NULL, "message '%s'", err.msg);
}
END_TEST

START_TEST(accepts_trailing_whitespace)
{
    esg_error_t err = {0};
    cJSON *j = parse_s("  {\"a\": [1, 2]} \n\t\r\n  ", &err);
    ck_assert_msg(j != NULL, "rejected: %s", err.msg);
    ck_assert(cJSON_IsObject(j));
    cJSON_Delete(j);
}
END_TEST

START_TEST(rejects_empty_and_nul)
{
    esg_error_t err = {0};
    ck_assert_ptr_null(esg_json_parse("", 0, &err));
    ck_assert_int_eq(err.status, ESG_EINVAL);
    ck_assert_ptr_null(parse_s("  \n ", &err));
    ck_assert_int_eq(err.status, ESG_EINVAL);
    const char withnul[] = "{\"a\":\"x\0y\"}";
    err.status = ESG_OK;
    ck_assert_ptr_null(esg_json_parse(withnul, sizeof withnul - 1, &err));
    ck_assert_int_eq(err.status, ESG_EINVAL);
    ck_assert_msg(strstr(err.msg, "NUL") != NULL, "message '%s'", err.msg);
    ck_assert_ptr_null(parse_s("{\"a\": NaN}", &err));
    ck_assert_ptr_null(parse_s("{\"a\": Infinity}", &err));
    ck_assert_ptr_null(parse_s("{\"a\": 1", &err));
}
END_TEST

START_TEST(rejects_deep_nesting)
{
    size_t depth = 5000;
    char *s = malloc(2 * depth);
    ck_assert_ptr_nonnull(s);
    memset(s, '[', depth);
    memset(s + depth, ']', depth);
    esg_error_t err = {0};
    ck_assert_ptr_null(esg_json_parse(s, 2 * depth, &err));
    ck_assert_int_eq(err.status, ESG_EINVAL);
    free(s);
}
END_TEST

/* cJSON alone would take these; RFC 8259 does not. */
START_TEST(rejects_what_cjson_lets_through)
{
    const char *bad[] = {"[01]", "[1.]", "[-01.5]", "{\"a\": 1.e5}", "[\"tab\there\"]",
                         "[\"a\\u0000b\"]", "{\"k\": [00]}"};
    for (size_t k = 0; k < sizeof bad / sizeof bad[0]; k++) {
        esg_error_t err = {0};
        cJSON *j = parse_s(bad[k], &err);
        ck_assert_msg(j == NULL, "accepted '%s'", bad[k]);
        ck_assert_msg(err.status == ESG_EINVAL && strstr(err.msg, "offset"), "'%s': %s", bad[k],
                      err.msg);
    }
    const char *good[] = {"[0, -0, 1.5e-3, 10, 0.0, 1E+5, -2e7, 123456789]",
                          "[\"a\\u0001\", \"\\\\u0000\", \"x\\ty\"]", "{\"e\": true, \"n\": null}"};
    for (size_t k = 0; k < sizeof good / sizeof good[0]; k++) {
        esg_error_t err = {0};
        cJSON *j = parse_s(good[k], &err);
        ck_assert_msg(j != NULL, "rejected '%s': %s", good[k], err.msg);
        cJSON_Delete(j);
    }
}
END_TEST

/* The exact-size heap copy lets ASan catch any read past len. */
START_TEST(not_nul_terminated)
{
    const char *texts[] = {"{\"a\":12345}", "[1,2,3]", "12.5e3", "true", "null", "\"abc\""};
    for (size_t k = 0; k < sizeof texts / sizeof texts[0]; k++) {
        size_t n = strlen(texts[k]);
        char *b = malloc(n);
        ck_assert_ptr_nonnull(b);
        memcpy(b, texts[k], n);
        esg_error_t err = {0};
        cJSON *j = esg_json_parse(b, n, &err);
        ck_assert_msg(j != NULL, "rejected '%s': %s", texts[k], err.msg);
        cJSON_Delete(j);
        /* A prefix is parsed as a prefix: "12.5e3" cut to "12" is 12. */
        free(b);
    }
    const char buf[] = "[7, 8]GARBAGE";
    esg_error_t err = {0};
    cJSON *j = esg_json_parse(buf, 6, &err);
    ck_assert_msg(j != NULL, "rejected the 6-byte prefix: %s", err.msg);
    ck_assert_int_eq(cJSON_GetArraySize(j), 2);
    cJSON_Delete(j);
    ck_assert_ptr_null(esg_json_parse(buf, 8, &err));
    const char num[] = "12345";
    j = esg_json_parse(num, 2, &err);
    ck_assert_ptr_nonnull(j);
    ck_assert(j->valuedouble == 12.0);
    cJSON_Delete(j);
}
END_TEST

/* xorshift64*: a fixed stream, so failures reproduce. */
static uint64_t rng_state = 0x9E3779B97F4A7C15ull;
static uint64_t rng(void)
{
    rng_state ^= rng_state >> 12;
    rng_state ^= rng_state << 25;
    rng_state ^= rng_state >> 27;
    return rng_state * 2685821657736338717ull;
}

static double random_double(size_t k)
{
    double v;
    if (k % 2 == 0) {
        /* any finite bit pattern: subnormals, huge, tiny, both signs */
        uint64_t bits;
        do {
            bits = rng();
            memcpy(&v, &bits, sizeof v);
        } while (!isfinite(v));
    } else {
        /* values of grid size: the 15-digit shortcut would lose these */
        v = (double)(rng() >> 11) / 9007199254740992.0 * 10.0 - 5.0;
    }
    return v;
}

START_TEST(numbers_round_trip_bit_for_bit)
{
    enum { N = 10000 };
    double *v = malloc(N * sizeof *v);
    ck_assert_ptr_nonnull(v);
    for (size_t k = 0; k < N; k++)
        v[k] = random_double(k);
    v[0] = 0.1;
    v[1] = -0.0;
    v[2] = 5e-324;
    v[3] = 1.7976931348623157e308;
    v[4] = 1.0 / 3.0;
    v[5] = 0.1 + 0.2;
    cJSON *root = cJSON_CreateObject();
    ck_assert(esg_json_add_array(root, "v", v, N));
    ck_assert(esg_json_add_number(root, "one", 1.0 / 3.0));
    char *text = esg_json_print(root);
    ck_assert_ptr_nonnull(text);
    esg_error_t err = {0};
    cJSON *back = esg_json_parse(text, strlen(text), &err);
    ck_assert_msg(back != NULL, "%s", err.msg);
    double *w = malloc(N * sizeof *w);
    ck_assert_ptr_nonnull(w);
    ck_assert_int_eq(esg_json_get_doubles(cJSON_GetObjectItemCaseSensitive(back, "v"), "v", w, N,
                                          &err),
                     ESG_OK);
    for (size_t k = 0; k < N; k++)
        ck_assert_msg(memcmp(&v[k], &w[k], sizeof v[k]) == 0, "v[%zu] = %.17g came back %.17g",
                      k, v[k], w[k]);
    double one = 0;
    ck_assert_int_eq(esg_json_get_double(back, "one", "", 1, &one, &err), ESG_OK);
    ck_assert(one == 1.0 / 3.0);
    /* The tree we built reads back in process too (Raw nodes). */
    ck_assert_int_eq(esg_json_get_doubles(cJSON_GetObjectItemCaseSensitive(root, "v"), "v", w, N,
                                          &err),
                     ESG_OK);
    ck_assert(memcmp(v, w, N * sizeof *v) == 0);
    free(text);
    free(v);
    free(w);
    cJSON_Delete(root);
    cJSON_Delete(back);
}
END_TEST

/* cJSON's own printer would print 0.1 + 0.2 with 15 digits: 0.3. */
START_TEST(number_prints_17_digits)
{
    cJSON *n = esg_json_number(0.1 + 0.2);
    ck_assert_ptr_nonnull(n);
    char *t = esg_json_print(n);
    ck_assert_str_eq(t, "0.30000000000000004");
    free(t);
    cJSON_Delete(n);
    ck_assert_ptr_null(esg_json_number(NAN));
    ck_assert_ptr_null(esg_json_number(INFINITY));
    double bad[2] = {1.0, -INFINITY};
    ck_assert_ptr_null(esg_json_array(bad, 2));
    cJSON *o = cJSON_CreateObject();
    ck_assert_int_eq(esg_json_add_number(o, "x", NAN), 0);
    ck_assert_ptr_null(o->child);
    cJSON_Delete(o);
}
END_TEST

static const char *DOC =
    "{\"patches\": [{\"name\": \"w\", \"dims\": [33, 17], \"tol\": 1e-10, \"big\": 1e999,"
    " \"s\": \"1.5\", \"frac\": 2.5, \"flag\": true, \"neg\": -4, \"Dims\": 5}]}";

/* Numbers that came from a parse (or from cJSON_CreateNumber) print with 17
   digits too, so that a document read and written again keeps every bit. */
START_TEST(parsed_numbers_print_17_digits)
{
    const char *in = "{\"a\":0.010000000000000002,\"b\":[0.30000000000000004,2,-1e-300],"
                     "\"c\":{\"d\":0.1}}";
    esg_error_t err = {0};
    cJSON *doc = esg_json_parse(in, strlen(in), &err);
    ck_assert_msg(doc, "%s", err.msg);
    cJSON_AddItemToObject(doc, "e", cJSON_CreateNumber(0.1 + 0.2));
    char *out = esg_json_print(doc);
    ck_assert_ptr_nonnull(out);
    ck_assert_str_eq(out, "{\"a\":0.010000000000000002,\"b\":[0.30000000000000004,2,"
                          "-1e-300],\"c\":{\"d\":0.10000000000000001},"
                          "\"e\":0.30000000000000004}");
    /* and the tree itself is left alone */
    ck_assert(cJSON_IsNumber(cJSON_GetObjectItemCaseSensitive(doc, "a")));
    cJSON *back = esg_json_parse(out, strlen(out), &err);
    ck_assert(back);
    ck_assert(cJSON_GetObjectItemCaseSensitive(back, "a")->valuedouble == 0.010000000000000002);
    cJSON_Delete(back);
    free(out);
    cJSON_Delete(doc);
}
END_TEST

START_TEST(getters_name_the_path)
{
    esg_error_t err = {0};
    cJSON *root = parse_s(DOC, &err);
    ck_assert_msg(root != NULL, "%s", err.msg);
    cJSON *p = cJSON_GetArrayItem(cJSON_GetObjectItemCaseSensitive(root, "patches"), 0);
    const char *path = "patches[0]";
    double d = -1;
    long l = -1;
    int b = -1;
    const char *s = NULL;

    ck_assert_int_eq(esg_json_get_double(p, "tol", path, 1, &d, &err), ESG_OK);
    ck_assert(d == 1e-10);
    /* Inf (1e999 overflows) */
    ck_assert_int_eq(esg_json_get_double(p, "big", path, 1, &d, &err), ESG_EINVAL);
    ck_assert_msg(strstr(err.msg, "patches[0].big") && strstr(err.msg, "finite"), "%s", err.msg);
    ck_assert(d == 1e-10);
    /* a string where a number is expected */
    ck_assert_int_eq(esg_json_get_double(p, "s", path, 1, &d, &err), ESG_EINVAL);
    ck_assert_msg(strstr(err.msg, "patches[0].s") && strstr(err.msg, "string"), "%s", err.msg);
    /* missing: required is an error, optional leaves the default */
    ck_assert_int_eq(esg_json_get_double(p, "nope", path, 1, &d, &err), ESG_EINVAL);
    ck_assert_msg(strstr(err.msg, "patches[0].nope") && strstr(err.msg, "missing"), "%s",
                  err.msg);
    d = 42;
    ck_assert_int_eq(esg_json_get_double(p, "nope", path, 0, &d, &err), ESG_OK);
    ck_assert(d == 42);

    ck_assert_int_eq(esg_json_get_int(p, "neg", path, 1, -10, 10, &l, &err), ESG_OK);
    ck_assert_int_eq(l, -4);
    ck_assert_int_eq(esg_json_get_int(p, "neg", path, 1, 3, 10, &l, &err), ESG_EINVAL);
    ck_assert_msg(strstr(err.msg, "patches[0].neg") && strstr(err.msg, ">= 3"), "%s", err.msg);
    ck_assert_int_eq(esg_json_get_int(p, "neg", path, 1, -10, -5, &l, &err), ESG_EINVAL);
    ck_assert_msg(strstr(err.msg, "<= -5"), "%s", err.msg);
    ck_assert_int_eq(esg_json_get_int(p, "frac", path, 1, 0, 10, &l, &err), ESG_EINVAL);
    ck_assert_msg(strstr(err.msg, "patches[0].frac") && strstr(err.msg, "integer"), "%s",
                  err.msg);
    ck_assert_int_eq(esg_json_get_int(p, "big", path, 1, 0, 10, &l, &err), ESG_EINVAL);
    ck_assert_int_eq(esg_json_get_int(p, "dims", path, 1, 0, 10, &l, &err), ESG_EINVAL);
    ck_assert_msg(strstr(err.msg, "patches[0].dims") && strstr(err.msg, "array"), "%s", err.msg);
    ck_assert_int_eq(l, -4);

    ck_assert_int_eq(esg_json_get_bool(p, "flag", path, 1, &b, &err), ESG_OK);
    ck_assert_int_eq(b, 1);
    ck_assert_int_eq(esg_json_get_bool(p, "neg", path, 1, &b, &err), ESG_EINVAL);
    ck_assert_msg(strstr(err.msg, "patches[0].neg"), "%s", err.msg);

    ck_assert_int_eq(esg_json_get_string(p, "name", path, 1, 63, &s, &err), ESG_OK);
    ck_assert_str_eq(s, "w");
    ck_assert_int_eq(esg_json_get_string(p, "s", path, 1, 2, &s, &err), ESG_EINVAL);
    ck_assert_msg(strstr(err.msg, "patches[0].s") && strstr(err.msg, "longer"), "%s", err.msg);
    ck_assert_int_eq(esg_json_get_string(p, "tol", path, 1, 63, &s, &err), ESG_EINVAL);
    ck_assert_msg(strstr(err.msg, "patches[0].tol"), "%s", err.msg);

    double dims[3];
    cJSON *dj = cJSON_GetObjectItemCaseSensitive(p, "dims");
    ck_assert_int_eq(esg_json_get_doubles(dj, "patches[0].dims", dims, 2, &err), ESG_OK);
    ck_assert(dims[0] == 33 && dims[1] == 17);
    ck_assert_int_eq(esg_json_get_doubles(dj, "patches[0].dims", dims, 3, &err), ESG_EINVAL);
    ck_assert_msg(strstr(err.msg, "patches[0].dims"), "%s", err.msg);
    ck_assert_int_eq(esg_json_get_doubles(dj, "patches[0].dims", dims, 1, &err), ESG_EINVAL);
    ck_assert_int_eq(esg_json_get_doubles(p, "patches[0]", dims, 1, &err), ESG_EINVAL);

    /* a getter on something that is not an object */
    ck_assert_int_eq(esg_json_get_double(dj, "x", "patches[0].dims", 1, &d, &err), ESG_EINVAL);
    ck_assert_msg(strstr(err.msg, "patches[0].dims") && strstr(err.msg, "object"), "%s",
                  err.msg);
    cJSON_Delete(root);
}
END_TEST

START_TEST(keys_are_case_sensitive)
{
    esg_error_t err = {0};
    cJSON *root = parse_s("{\"Dims\": 5, \"tol\": 1}", &err);
    ck_assert_ptr_nonnull(root);
    long l = 0;
    ck_assert_int_eq(esg_json_get_int(root, "dims", "", 1, 0, 10, &l, &err), ESG_EINVAL);
    ck_assert_msg(strstr(err.msg, "dims: missing"), "%s", err.msg);
    ck_assert_int_eq(esg_json_get_int(root, "Dims", "", 1, 0, 10, &l, &err), ESG_OK);
    ck_assert_int_eq(l, 5);
    const char *allowed[] = {"dims", "tol", NULL};
    ck_assert_int_eq(esg_json_check_keys(root, "patches[2]", allowed, &err), ESG_EINVAL);
    ck_assert_msg(strstr(err.msg, "patches[2].Dims") && strstr(err.msg, "unknown"), "%s",
                  err.msg);
    const char *allowed2[] = {"Dims", "tol", NULL};
    ck_assert_int_eq(esg_json_check_keys(root, "patches[2]", allowed2, &err), ESG_OK);
    cJSON_Delete(root);
}
END_TEST

START_TEST(check_keys_rejects_duplicates)
{
    esg_error_t err = {0};
    cJSON *root = parse_s("{\"tol\": 1, \"tol\": 2}", &err);
    ck_assert_ptr_nonnull(root);
    const char *allowed[] = {"tol", NULL};
    ck_assert_int_eq(esg_json_check_keys(root, "solver", allowed, &err), ESG_EINVAL);
    ck_assert_msg(strstr(err.msg, "solver.tol") && strstr(err.msg, "duplicate"), "%s", err.msg);
    cJSON_Delete(root);
    root = parse_s("[1]", &err);
    ck_assert_int_eq(esg_json_check_keys(root, "solver", allowed, &err), ESG_EINVAL);
    ck_assert_msg(strstr(err.msg, "solver") && strstr(err.msg, "object"), "%s", err.msg);
    cJSON_Delete(root);
}
END_TEST

static Suite *json_suite(void)
{
    Suite *s = suite_create("json");
    TCase *tc = tcase_create("json");
    tcase_set_timeout(tc, 60);
    tcase_add_test(tc, rejects_trailing_garbage);
    tcase_add_test(tc, trailing_garbage_offset);
    tcase_add_test(tc, accepts_trailing_whitespace);
    tcase_add_test(tc, rejects_empty_and_nul);
    tcase_add_test(tc, rejects_deep_nesting);
    tcase_add_test(tc, rejects_what_cjson_lets_through);
    tcase_add_test(tc, not_nul_terminated);
    tcase_add_test(tc, numbers_round_trip_bit_for_bit);
    tcase_add_test(tc, number_prints_17_digits);
    tcase_add_test(tc, parsed_numbers_print_17_digits);
    tcase_add_test(tc, getters_name_the_path);
    tcase_add_test(tc, keys_are_case_sensitive);
    tcase_add_test(tc, check_keys_rejects_duplicates);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(json_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
