/* client_harness.h: client calls for the integration tests that talk to a
   real esgd: connect, a call that must succeed, a call that must fail with a
   given code and message, JSON from text, a new session. The including
   program defines CALL_TIMEOUT (seconds of silence a call accepts) and
   CLIENT_NAME (its hello client name). */
#ifndef CLIENT_HARNESS_H
#define CLIENT_HARNESS_H

#include "esg_json.h"
#include "lib/esg_client.h"

#include <check.h>
#include <stdio.h>
#include <string.h>

#define HARNESS_UNUSED __attribute__((unused))

static HARNESS_UNUSED esg_client_t *connect_to(const char *ep)
{
    esg_rpc_fault_t f = {0};
    esg_client_t *cl = esg_client_connect(ep, CLIENT_NAME, 10, &f);
    ck_assert_msg(cl != NULL, "connect %s: %s", ep, f.msg);
    return cl;
}

/* A call that must succeed; returns the duplicated result (caller frees). */
static HARNESS_UNUSED cJSON *call_ok(esg_client_t *cl, const char *method, cJSON *params)
{
    esg_rpc_fault_t f = {0};
    esg_msg_t rep;
    int rc = esg_client_call(cl, method, params, CALL_TIMEOUT, &rep, &f);
    ck_assert_msg(rc == 0, "%s failed: %d %s", method, rc, f.msg);
    cJSON *r = cJSON_Duplicate(rep.result, 1);
    esg_msg_clear(&rep);
    return r;
}

/* A call that must fail with `code`, its message containing `needle`. */
static HARNESS_UNUSED void call_err(esg_client_t *cl, const char *method, cJSON *params,
                                    int code, const char *needle)
{
    esg_rpc_fault_t f = {0};
    esg_msg_t rep;
    int rc = esg_client_call(cl, method, params, CALL_TIMEOUT, &rep, &f);
    if (rc == 0)
        esg_msg_clear(&rep);
    ck_assert_msg(rc == code, "%s: expected error %d, got %d (%s)", method, code, rc, f.msg);
    ck_assert_msg(!needle || strstr(f.msg, needle), "%s: message '%s' lacks '%s'", method, f.msg,
                  needle);
}

static HARNESS_UNUSED cJSON *parse(const char *text)
{
    esg_error_t e = {0};
    cJSON *x = esg_json_parse(text, strlen(text), &e);
    ck_assert_msg(x != NULL, "bad test JSON: %s: %s", e.msg, text);
    return x;
}

/* session.open; the id and token into sid[64], tok[64]. */
static HARNESS_UNUSED void open_session(esg_client_t *cl, char *sid, char *tok)
{
    cJSON *r = call_ok(cl, "session.open", NULL);
    snprintf(sid, 64, "%s", esg_client_str(r, "session"));
    snprintf(tok, 64, "%s", esg_client_str(r, "token"));
    cJSON_Delete(r);
}

#endif
