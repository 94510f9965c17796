/* test_rpc.c: the wire codec (proto/esg_rpc.h) without a daemon: envelope
   decoding and its error codes, notifications, bulk frames (shape and length
   checks, splitting into 1 MB frames, bit-exact round trips), JSON arrays
   with 17-digit doubles, error replies, and multipart send/receive with the
   frame limit over an inproc pair. */
#include "esg_json.h"
#include "esg_rpc.h"

#include <check.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <zmq.h>

/* Decode a text message (no NUL counted, as a ZeroMQ frame). */
static int decode_text(const char *text, esg_msg_t *m, esg_rpc_fault_t *f)
{
    esg_frame_t fr = {text, strlen(text)};
    memset(f, 0, sizeof *f);
    return esg_msg_decode(&fr, 1, m, f);
}

static int code_of(const char *text)
{
    esg_msg_t m;
    esg_rpc_fault_t f;
    int rc = decode_text(text, &m, &f);
    esg_msg_clear(&m);
    return rc;
}

/* A reproducible stream of doubles covering the awkward ones. */
static uint64_t rng_state = 0x9e3779b97f4a7c15ull;
static double awkward_double(size_t k)
{
    static const double special[] = {0.0, -0.0, 1.0, -1.0, 0.1, 1e308, -1e-308, 4.9e-324,
                                     2.2250738585072014e-308, 1.7976931348623157e308};
    if (k < sizeof special / sizeof special[0])
        return special[k];
    for (;;) {
        rng_state ^= rng_state << 13;
        rng_state ^= rng_state >> 7;
        rng_state ^= rng_state << 17;
        double d;
        memcpy(&d, &rng_state, sizeof d);
        if (isfinite(d))
            return d;
    }
}

START_TEST(request_and_notification)
{
    esg_msg_t m;
    esg_rpc_fault_t f;
    ck_assert_int_eq(decode_text("{\"jsonrpc\":\"2.0\",\"id\":7,\"method\":\"hello\","
                                 "\"params\":{\"protocol\":\"esg/1.0\"}}",
                                 &m, &f),
                     0);
    ck_assert_int_eq(m.kind, ESG_MSG_REQUEST);
    ck_assert_str_eq(m.method, "hello");
    ck_assert((cJSON_IsNumber(m.id) || cJSON_IsRaw(m.id)) && m.id->valuedouble == 7);
    ck_assert_ptr_nonnull(m.params);
    esg_msg_clear(&m);
    esg_msg_clear(&m); /* safe twice */

    ck_assert_int_eq(decode_text("{\"jsonrpc\":\"2.0\",\"method\":\"progress\"}", &m, &f), 0);
    ck_assert_int_eq(m.kind, ESG_MSG_NOTIFICATION);
    ck_assert_ptr_null(m.id);
    ck_assert_ptr_null(m.params);
    esg_msg_clear(&m);

    /* A string id and explicit null params. */
    ck_assert_int_eq(decode_text("{\"jsonrpc\":\"2.0\",\"id\":\"a\",\"method\":\"status\","
                                 "\"params\":null}",
                                 &m, &f),
                     0);
    ck_assert(cJSON_IsString(m.id));
    ck_assert_ptr_null(m.params);
    esg_msg_clear(&m);
}
END_TEST

START_TEST(replies)
{
    esg_msg_t m;
    esg_rpc_fault_t f;
    ck_assert_int_eq(decode_text("{\"jsonrpc\":\"2.0\",\"id\":\"c1\",\"result\":{\"x\":1}}", &m, &f),
                     0);
    ck_assert_int_eq(m.kind, ESG_MSG_RESULT);
    ck_assert_ptr_nonnull(m.result);
    esg_msg_clear(&m);
    ck_assert_int_eq(decode_text("{\"jsonrpc\":\"2.0\",\"id\":null,\"error\":{\"code\":-32700,"
                                 "\"message\":\"bad\"}}",
                                 &m, &f),
                     0);
    ck_assert_int_eq(m.kind, ESG_MSG_ERROR);
    ck_assert_int_eq(m.err_code, -32700);
    ck_assert_str_eq(m.err_message, "bad");
    esg_msg_clear(&m);
    /* A reply carries exactly one of result and error. */
    ck_assert_int_eq(code_of("{\"jsonrpc\":\"2.0\",\"id\":1,\"result\":1,\"error\":{\"code\":1}}"),
                     ESG_RPC_INVALID_REQUEST);
    ck_assert_int_eq(code_of("{\"jsonrpc\":\"2.0\",\"id\":1}"), ESG_RPC_INVALID_REQUEST);
    ck_assert_int_eq(code_of("{\"jsonrpc\":\"2.0\",\"id\":1,\"error\":{\"message\":\"x\"}}"),
                     ESG_RPC_INVALID_REQUEST);
}
END_TEST

START_TEST(bad_envelopes)
{
    /* Not JSON at all, truncated, trailing bytes: parse errors. */
    ck_assert_int_eq(code_of("hello"), ESG_RPC_PARSE_ERROR);
    ck_assert_int_eq(code_of("{\"jsonrpc\":\"2.0\",\"id\":1,"), ESG_RPC_PARSE_ERROR);
    ck_assert_int_eq(code_of("{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":\"x\"} trailing"),
                     ESG_RPC_PARSE_ERROR);
    ck_assert_int_eq(code_of(""), ESG_RPC_PARSE_ERROR);
    /* JSON, but not a request. */
    ck_assert_int_eq(code_of("[]"), ESG_RPC_INVALID_REQUEST);
    ck_assert_int_eq(code_of("[{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":\"x\"}]"),
                     ESG_RPC_INVALID_REQUEST);
    ck_assert_int_eq(code_of("\"text\""), ESG_RPC_INVALID_REQUEST);
    ck_assert_int_eq(code_of("{\"id\":1,\"method\":\"x\"}"), ESG_RPC_INVALID_REQUEST);
    ck_assert_int_eq(code_of("{\"jsonrpc\":\"1.0\",\"id\":1,\"method\":\"x\"}"),
                     ESG_RPC_INVALID_REQUEST);
    ck_assert_int_eq(code_of("{\"jsonrpc\":\"2.0\",\"id\":{},\"method\":\"x\"}"),
                     ESG_RPC_INVALID_REQUEST);
    ck_assert_int_eq(code_of("{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":5}"),
                     ESG_RPC_INVALID_REQUEST);
    ck_assert_int_eq(code_of("{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":\"\"}"),
                     ESG_RPC_INVALID_REQUEST);
    ck_assert_int_eq(code_of("{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":\"x\",\"extra\":1}"),
                     ESG_RPC_INVALID_REQUEST);
    ck_assert_int_eq(code_of("{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":\"x\",\"params\":3}"),
                     ESG_RPC_INVALID_REQUEST);
    /* By-position params are not supported: invalid params. */
    ck_assert_int_eq(code_of("{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":\"x\",\"params\":[1]}"),
                     ESG_RPC_INVALID_PARAMS);
    /* Keys are case-sensitive. */
    ck_assert_int_eq(code_of("{\"JSONRPC\":\"2.0\",\"id\":1,\"method\":\"x\"}"),
                     ESG_RPC_INVALID_REQUEST);
}
END_TEST

START_TEST(id_kept_on_error)
{
    /* The error reply can echo the id even when the request is invalid. */
    esg_msg_t m;
    esg_rpc_fault_t f;
    ck_assert_int_eq(decode_text("{\"jsonrpc\":\"2.0\",\"id\":42,\"method\":\"x\",\"params\":[]}",
                                 &m, &f),
                     ESG_RPC_INVALID_PARAMS);
    ck_assert((cJSON_IsNumber(m.id) || cJSON_IsRaw(m.id)) && m.id->valuedouble == 42);
    ck_assert(strstr(f.msg, "params") != NULL);
    esg_msg_clear(&m);
}
END_TEST

static int has_bytes(const void *hay, size_t n, const char *needle)
{
    size_t m = strlen(needle);
    for (size_t k = 0; k + m <= n; k++)
        if (memcmp((const char *)hay + k, needle, m) == 0)
            return 1;
    return 0;
}

/* Ids are echoed byte for byte as sent, numbers included (1e999 is no
   double, 2^64 + 1 is no exact one), and a reply is UTF-8 even when the
   request quoted in its message was not (the request is a parse error). */
START_TEST(ids_echoed_as_sent)
{
    static const char *const ids[] = {"1e999", "-1e309", "18446744073709551617", "1.0",
                                      "-0", "1E+2", "0.30000000000000004", "\"ab c\""};
    for (size_t k = 0; k < sizeof ids / sizeof ids[0]; k++) {
        char req[256], want[64];
        snprintf(req, sizeof req, "{\"jsonrpc\":\"2.0\",\"id\": %s ,\"method\":\"m\"}", ids[k]);
        esg_msg_t m;
        esg_rpc_fault_t f = {0};
        ck_assert_int_eq(decode_text(req, &m, &f), 0);
        esg_out_t *o = esg_out_new();
        ck_assert_int_eq(esg_out_result(o, m.id, cJSON_CreateObject()), 0);
        esg_frame_t fr = esg_out_frame(o, 0);
        snprintf(want, sizeof want, "\"id\":%s", ids[k]);
        ck_assert_msg(has_bytes(fr.data, fr.size, want),
                      "id %s came back as %.*s", ids[k], (int)fr.size, (const char *)fr.data);
        esg_rpc_fault_t e = {.code = ESG_RPC_METHOD_NOT_FOUND};
        snprintf(e.msg, sizeof e.msg, "x");
        ck_assert_int_eq(esg_out_error(o, m.id, &e), 0);
        fr = esg_out_frame(o, 0);
        ck_assert(has_bytes(fr.data, fr.size, want));
        esg_out_destroy(&o);
        esg_msg_clear(&m);
    }
    /* Invalid UTF-8 (a lone continuation byte, an overlong '/', a surrogate)
       is a parse error, and an error message quoting such bytes is mended. */
    static const char *const bad[] = {"\x80", "\xc0\xaf", "\xed\xa0\x80", "\xf4\x90\x80\x80"};
    for (size_t k = 0; k < sizeof bad / sizeof bad[0]; k++) {
        char req[128];
        snprintf(req, sizeof req, "{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":\"a%sb\"}", bad[k]);
        esg_msg_t m;
        esg_rpc_fault_t f = {0};
        ck_assert_int_eq(decode_text(req, &m, &f), ESG_RPC_PARSE_ERROR);
        esg_msg_clear(&m);
        esg_rpc_fault_t e = {.code = ESG_RPC_METHOD_NOT_FOUND};
        snprintf(e.msg, sizeof e.msg, "no method \"a%sb\"", bad[k]);
        esg_out_t *o = esg_out_new();
        ck_assert_int_eq(esg_out_error(o, NULL, &e), 0);
        esg_frame_t fr = esg_out_frame(o, 0);
        ck_assert_uint_eq(esg_utf8_check(fr.data, fr.size), fr.size);
        esg_out_destroy(&o);
    }
    const char *good = "caf\xc3\xa9 \xe2\x82\xac \xf0\x9f\x98\x80";
    ck_assert_uint_eq(esg_utf8_check(good, strlen(good)), strlen(good));
}
END_TEST

START_TEST(not_nul_terminated)
{
    /* A frame is bytes, not a C string: parse exactly its length. */
    char buf[64];
    const char *t = "{\"jsonrpc\":\"2.0\",\"method\":\"n\"}";
    size_t n = strlen(t);
    memcpy(buf, t, n);
    memset(buf + n, 'x', sizeof buf - n);
    esg_frame_t fr = {buf, n};
    esg_msg_t m;
    esg_rpc_fault_t f = {0};
    ck_assert_int_eq(esg_msg_decode(&fr, 1, &m, &f), 0);
    esg_msg_clear(&m);
    fr.size = n + 1;
    ck_assert_int_eq(esg_msg_decode(&fr, 1, &m, &f), ESG_RPC_PARSE_ERROR);
    esg_msg_clear(&m);
}
END_TEST

/* Build a request whose params.a is an n x cols array made by esg_out_array,
   print it, and decode it back from the builder's frames. */
static void roundtrip(size_t n, size_t cols, int binary, double *in, double **out, size_t *nout,
                      size_t *nframes)
{
    esg_out_t *o = esg_out_new();
    ck_assert_ptr_nonnull(o);
    cJSON *ref = esg_out_array(o, in, n, cols, binary);
    ck_assert_ptr_nonnull(ref);
    cJSON *p = cJSON_CreateObject();
    cJSON_AddItemToObject(p, "a", ref);
    cJSON *id = cJSON_CreateNumber(1);
    ck_assert_int_eq(esg_out_request(o, id, "m", p), 0);
    cJSON_Delete(id);
    size_t nf = esg_out_nframes(o);
    esg_frame_t *fr = calloc(nf, sizeof *fr);
    for (size_t k = 0; k < nf; k++)
        fr[k] = esg_out_frame(o, k);
    esg_msg_t m;
    esg_rpc_fault_t f = {0};
    ck_assert_int_eq(esg_msg_decode(fr, nf, &m, &f), 0);
    size_t cap = 0;
    *out = NULL;
    ck_assert_msg(esg_msg_get_array(&m, cJSON_GetObjectItemCaseSensitive(m.params, "a"),
                                    "params.a", cols, n, out, &cap, nout, &f) == 0,
                  "%s", f.msg);
    esg_msg_clear(&m);
    free(fr);
    *nframes = nf;
    esg_out_destroy(&o);
    esg_out_destroy(&o);
}

START_TEST(frames_bit_exact)
{
    size_t n = 100000, cols = 18; /* 14.4 MB: 14 frames of 1 MB */
    double *in = malloc(n * cols * sizeof *in);
    for (size_t k = 0; k < n * cols; k++)
        in[k] = awkward_double(k);
    double *out;
    size_t got, nf;
    roundtrip(n, cols, 1, in, &out, &got, &nf);
    ck_assert_uint_eq(got, n);
    ck_assert_uint_eq(nf, 1 + (n * cols * 8 + ESG_RPC_CHUNK - 1) / ESG_RPC_CHUNK);
    ck_assert_int_eq(memcmp(in, out, n * cols * sizeof *in), 0);
    free(out);
    /* An empty array is one empty frame. */
    roundtrip(0, 2, 1, in, &out, &got, &nf);
    ck_assert_uint_eq(got, 0);
    ck_assert_uint_eq(nf, 2);
    free(out);
    free(in);
}
END_TEST

START_TEST(json_17_digits)
{
    /* Every double survives the JSON text path bit for bit (17 digits). */
    size_t n = 5000;
    double *in = malloc(n * 2 * sizeof *in);
    for (size_t k = 0; k < 2 * n; k++)
        in[k] = awkward_double(k);
    double *out;
    size_t got, nf;
    roundtrip(n, 2, 0, in, &out, &got, &nf);
    ck_assert_uint_eq(nf, 1);
    ck_assert_uint_eq(got, n);
    for (size_t k = 0; k < 2 * n; k++)
        ck_assert_msg(memcmp(&in[k], &out[k], sizeof in[k]) == 0, "value %zu: %.17g became %.17g",
                      k, in[k], out[k]);
    free(out);
    /* Flat (cols == 1) too. */
    roundtrip(n, 1, 0, in, &out, &got, &nf);
    ck_assert_int_eq(memcmp(in, out, n * sizeof *in), 0);
    free(out);
    free(in);
}
END_TEST

/* get_array on params.a of a hand-written message with extra frames. */
static int get_with(const char *json, const esg_frame_t *bulk, size_t nbulk, size_t cols,
                    size_t max_rows, esg_rpc_fault_t *f, size_t *n)
{
    esg_frame_t fr[8];
    fr[0] = (esg_frame_t){json, strlen(json)};
    for (size_t k = 0; k < nbulk; k++)
        fr[k + 1] = bulk[k];
    esg_msg_t m;
    memset(f, 0, sizeof *f);
    ck_assert_int_eq(esg_msg_decode(fr, 1 + nbulk, &m, f), 0);
    double *buf = NULL;
    size_t cap = 0;
    *n = 0;
    int rc = esg_msg_get_array(&m, cJSON_GetObjectItemCaseSensitive(m.params, "a"), "params.a",
                               cols, max_rows, &buf, &cap, n, f);
    free(buf);
    esg_msg_clear(&m);
    return rc;
}

#define REQ(A) "{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":\"m\",\"params\":{\"a\":" A "}}"

START_TEST(frame_checks)
{
    double v[36];
    for (int k = 0; k < 36; k++)
        v[k] = k;
    esg_frame_t b1 = {v, 18 * 8}, b2 = {v, 18 * 8};
    esg_frame_t pair[2] = {b1, b2};
    esg_rpc_fault_t f;
    size_t n;
    ck_assert_int_eq(get_with(REQ("{\"frame\":1,\"dtype\":\"f8\",\"shape\":[1,18]}"), &b1, 1, 18,
                              10, &f, &n),
                     0);
    ck_assert_uint_eq(n, 1);
    /* Two frames, one array. */
    ck_assert_int_eq(get_with(REQ("{\"frame\":1,\"frames\":2,\"dtype\":\"f8\",\"shape\":[2,18]}"),
                              pair, 2, 18, 10, &f, &n),
                     0);
    ck_assert_uint_eq(n, 2);
    /* Length differs from the shape. */
    ck_assert_int_eq(get_with(REQ("{\"frame\":1,\"dtype\":\"f8\",\"shape\":[2,18]}"), &b1, 1, 18,
                              10, &f, &n),
                     ESG_RPC_BAD_FRAME);
    ck_assert(strstr(f.msg, "params.a") && strstr(f.msg, "bytes"));
    /* Wrong columns. */
    ck_assert_int_eq(get_with(REQ("{\"frame\":1,\"dtype\":\"f8\",\"shape\":[9,2]}"), &b1, 1, 18,
                              10, &f, &n),
                     ESG_RPC_BAD_FRAME);
    ck_assert(strstr(f.msg, "params.a.shape"));
    /* Frame that does not exist, frame 0 (the JSON), bad dtype, unknown key. */
    ck_assert_int_eq(get_with(REQ("{\"frame\":2,\"dtype\":\"f8\",\"shape\":[1,18]}"), &b1, 1, 18,
                              10, &f, &n),
                     ESG_RPC_BAD_FRAME);
    ck_assert_int_eq(get_with(REQ("{\"frame\":0,\"dtype\":\"f8\",\"shape\":[1,18]}"), &b1, 1, 18,
                              10, &f, &n),
                     ESG_RPC_BAD_FRAME);
    ck_assert_int_eq(get_with(REQ("{\"frame\":1,\"dtype\":\"f4\",\"shape\":[1,18]}"), &b1, 1, 18,
                              10, &f, &n),
                     ESG_RPC_BAD_FRAME);
    ck_assert_int_eq(get_with(REQ("{\"frame\":1,\"dtype\":\"f8\",\"shape\":[1,18],\"x\":1}"), &b1,
                              1, 18, 10, &f, &n),
                     ESG_RPC_BAD_FRAME);
    ck_assert_int_eq(get_with(REQ("{\"frame\":1.5,\"dtype\":\"f8\",\"shape\":[1,18]}"), &b1, 1,
                              18, 10, &f, &n),
                     ESG_RPC_BAD_FRAME);
    ck_assert_int_eq(get_with(REQ("{\"frame\":1,\"dtype\":\"f8\",\"shape\":[-1,18]}"), &b1, 1, 18,
                              10, &f, &n),
                     ESG_RPC_BAD_FRAME);
    /* Over the row limit: refused before any copy. */
    ck_assert_int_eq(get_with(REQ("{\"frame\":1,\"dtype\":\"f8\",\"shape\":[1,18]}"), &b1, 1, 18,
                              0, &f, &n),
                     ESG_RPC_BAD_FRAME);
    /* A huge shape with a tiny frame must not allocate or overflow. */
    ck_assert_int_eq(get_with(REQ("{\"frame\":1,\"dtype\":\"f8\",\"shape\":[1e15,18]}"), &b1, 1,
                              18, (size_t)1 << 40, &f, &n),
                     ESG_RPC_BAD_FRAME);
    /* NaN inside a frame. */
    double bad[18] = {0};
    bad[5] = NAN;
    esg_frame_t bn = {bad, sizeof bad};
    ck_assert_int_eq(get_with(REQ("{\"frame\":1,\"dtype\":\"f8\",\"shape\":[1,18]}"), &bn, 1, 18,
                              10, &f, &n),
                     ESG_RPC_INVALID_PARAMS);
    ck_assert(strstr(f.msg, "not finite"));
}
END_TEST

START_TEST(json_array_checks)
{
    esg_rpc_fault_t f;
    size_t n;
    ck_assert_int_eq(get_with(REQ("[[1,2],[3,4]]"), NULL, 0, 2, 10, &f, &n), 0);
    ck_assert_uint_eq(n, 2);
    ck_assert_int_eq(get_with(REQ("[1,2,3,4]"), NULL, 0, 2, 10, &f, &n), 0);
    ck_assert_uint_eq(n, 2);
    ck_assert_int_eq(get_with(REQ("[1,2,3]"), NULL, 0, 2, 10, &f, &n), ESG_RPC_INVALID_PARAMS);
    ck_assert_int_eq(get_with(REQ("[[1,2],[3]]"), NULL, 0, 2, 10, &f, &n), ESG_RPC_INVALID_PARAMS);
    ck_assert(strstr(f.msg, "params.a[1]"));
    ck_assert_int_eq(get_with(REQ("[[1,2],[3,\"x\"]]"), NULL, 0, 2, 10, &f, &n),
                     ESG_RPC_INVALID_PARAMS);
    ck_assert_int_eq(get_with(REQ("[1,2,[3],4]"), NULL, 0, 2, 10, &f, &n), ESG_RPC_INVALID_PARAMS);
    ck_assert_int_eq(get_with(REQ("[1,2,3,4]"), NULL, 0, 2, 1, &f, &n), ESG_RPC_INVALID_PARAMS);
    ck_assert_int_eq(get_with(REQ("1e999"), NULL, 0, 2, 1, &f, &n) != 0, 1);
    ck_assert_int_eq(get_with(REQ("\"x\""), NULL, 0, 2, 1, &f, &n), ESG_RPC_INVALID_PARAMS);
}
END_TEST

START_TEST(error_reply)
{
    esg_out_t *o = esg_out_new();
    /* Bulk frames added before the error are dropped. */
    double v[4] = {1, 2, 3, 4};
    cJSON_Delete(esg_out_array(o, v, 2, 2, 1));
    esg_rpc_fault_t f = {0};
    esg_rpc_fault(&f, ESG_RPC_INVALID_PARAMS, "params.patch.dims[1]: must be >= 3");
    f.reason = "EINVAL";
    ck_assert_int_eq(esg_out_error(o, NULL, &f), 0);
    ck_assert_uint_eq(esg_out_nframes(o), 1);
    esg_frame_t fr = esg_out_frame(o, 0);
    esg_msg_t m;
    esg_rpc_fault_t df = {0};
    ck_assert_int_eq(esg_msg_decode(&fr, 1, &m, &df), 0);
    ck_assert_int_eq(m.kind, ESG_MSG_ERROR);
    ck_assert_int_eq(m.err_code, ESG_RPC_INVALID_PARAMS);
    ck_assert_str_eq(m.err_message, "params.patch.dims[1]: must be >= 3");
    const cJSON *id = cJSON_GetObjectItemCaseSensitive(m.root, "id");
    ck_assert(cJSON_IsNull(id));
    ck_assert_str_eq(cJSON_GetObjectItemCaseSensitive(m.err_data, "reason")->valuestring, "EINVAL");
    ck_assert_str_eq(cJSON_GetObjectItemCaseSensitive(m.err_data, "name")->valuestring,
                     "invalid params");
    esg_msg_clear(&m);
    esg_out_destroy(&o);
    /* Every project code has a name. */
    for (int c = -32016; c <= -32001; c++)
        ck_assert_str_ne(esg_rpc_code_name(c), "unknown error");
}
END_TEST

START_TEST(helpers)
{
    cJSON *p = cJSON_Parse("{\"name\":\"w\",\"Name\":\"x\"}");
    esg_rpc_fault_t f = {0};
    static const char *const keys[] = {"name", NULL};
    ck_assert_int_eq(esg_rpc_check_keys(p, keys, &f), ESG_RPC_INVALID_PARAMS);
    ck_assert(strstr(f.msg, "\"Name\""));
    memset(&f, 0, sizeof f);
    ck_assert_str_eq(esg_rpc_get_string(p, "name", 1, 8, &f), "w");
    ck_assert_ptr_null(esg_rpc_get_string(p, "missing", 0, 8, &f));
    ck_assert_int_eq(f.code, 0);
    ck_assert_ptr_null(esg_rpc_get_string(p, "missing", 1, 8, &f));
    ck_assert_int_eq(f.code, ESG_RPC_INVALID_PARAMS);
    ck_assert(strstr(f.msg, "params.missing"));
    cJSON *a = cJSON_CreateString("x"), *b = cJSON_CreateString("x"), *c = cJSON_CreateNumber(1);
    ck_assert(esg_rpc_id_equal(a, b));
    ck_assert(!esg_rpc_id_equal(a, c));
    cJSON_Delete(a);
    cJSON_Delete(b);
    cJSON_Delete(c);
    cJSON_Delete(p);
}
END_TEST

START_TEST(send_receive_limit)
{
    void *ctx = zmq_ctx_new();
    void *a = zmq_socket(ctx, ZMQ_PAIR), *b = zmq_socket(ctx, ZMQ_PAIR);
    ck_assert_int_eq(zmq_bind(a, "inproc://rpc-test"), 0);
    ck_assert_int_eq(zmq_connect(b, "inproc://rpc-test"), 0);
    int tmo = 5000;
    zmq_setsockopt(b, ZMQ_RCVTIMEO, &tmo, sizeof tmo);
    esg_out_t *o = esg_out_new();
    double v[6] = {1, 2, 3, 4, 5, 6};
    cJSON *p = cJSON_CreateObject();
    cJSON_AddItemToObject(p, "a", esg_out_array(o, v, 3, 2, 1));
    ck_assert_int_eq(esg_out_notification(o, "n", p), 0);
    esg_frame_t pre = {"tag", 3};
    ck_assert_int_eq(esg_out_send(o, a, &pre, 1, 0), 0);
    esg_in_t *in = esg_in_new(3);
    ck_assert_int_eq(esg_in_recv(in, b, 0), 3);
    const esg_frame_t *fr = esg_in_frames(in);
    ck_assert_uint_eq(fr[0].size, 3);
    ck_assert_uint_eq(fr[2].size, sizeof v);
    ck_assert_int_eq(memcmp(fr[2].data, v, sizeof v), 0);
    /* Five frames against a limit of three: drained and reported. */
    for (int k = 0; k < 5; k++)
        zmq_send(a, "x", 1, k < 4 ? ZMQ_SNDMORE : 0);
    ck_assert_int_eq(esg_in_recv(in, b, 0), -2);
    ck_assert_uint_eq(esg_in_count(in), 3);
    /* The next message is whole. */
    ck_assert_int_eq(esg_out_send(o, a, NULL, 0, 0), 0);
    ck_assert_int_eq(esg_in_recv(in, b, 0), 2);
    /* Nothing waiting. */
    ck_assert_int_eq(esg_in_recv(in, b, ZMQ_DONTWAIT), 0);
    esg_in_destroy(&in);
    esg_in_destroy(&in);
    esg_out_destroy(&o);
    zmq_close(a);
    zmq_close(b);
    zmq_ctx_term(ctx);
}
END_TEST

/* A request built from a parsed case (cJSON number nodes) carries every
   double exactly: cJSON's own printer would send 0.082803058934506, a
   different double, below the domain bound it came from. */
START_TEST(request_numbers_exact)
{
    const char *in = "{\"patch\":{\"edges\":{\"imin\":{\"u\":0.08280305893450601}}},\"w\":[0.1,"
                     "0.30000000000000004,-2.5e-310]}";
    esg_error_t err = {0};
    cJSON *params = esg_json_parse(in, strlen(in), &err);
    ck_assert_msg(params, "%s", err.msg);
    esg_out_t *o = esg_out_new();
    cJSON *id = cJSON_CreateNumber(7);
    ck_assert_int_eq(esg_out_request(o, id, "patch.define", params), 0);
    esg_frame_t fr = esg_out_frame(o, 0);
    esg_msg_t m;
    esg_rpc_fault_t f = {0};
    ck_assert_msg(esg_msg_decode(&fr, 1, &m, &f) == 0, "%s", f.msg);
    const cJSON *p = cJSON_GetObjectItemCaseSensitive(m.root, "params");
    const cJSON *u = cJSON_GetObjectItemCaseSensitive(
        cJSON_GetObjectItemCaseSensitive(
            cJSON_GetObjectItemCaseSensitive(cJSON_GetObjectItemCaseSensitive(p, "patch"), "edges"),
            "imin"),
        "u");
    ck_assert(u && u->valuedouble == 0.08280305893450601);
    const cJSON *w = cJSON_GetObjectItemCaseSensitive(p, "w");
    ck_assert(cJSON_GetArrayItem(w, 1)->valuedouble == 0.30000000000000004);
    ck_assert(cJSON_GetArrayItem(w, 2)->valuedouble == -2.5e-310);
    esg_msg_clear(&m);
    cJSON_Delete(id);
    esg_out_destroy(&o);
}
END_TEST

static Suite *rpc_suite(void)
{
    Suite *s = suite_create("rpc");
    TCase *tc = tcase_create("codec");
    tcase_set_timeout(tc, 30);
    tcase_add_test(tc, request_and_notification);
    tcase_add_test(tc, ids_echoed_as_sent);
    tcase_add_test(tc, replies);
    tcase_add_test(tc, bad_envelopes);
    tcase_add_test(tc, id_kept_on_error);
    tcase_add_test(tc, not_nul_terminated);
    tcase_add_test(tc, frames_bit_exact);
    tcase_add_test(tc, json_17_digits);
    tcase_add_test(tc, frame_checks);
    tcase_add_test(tc, json_array_checks);
    tcase_add_test(tc, error_reply);
    tcase_add_test(tc, helpers);
    tcase_add_test(tc, send_receive_limit);
    tcase_add_test(tc, request_numbers_exact);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(rpc_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
