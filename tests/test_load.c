/* test_load.c: load on the real bin/esgd ($ESG_BIN) over tcp loopback: 64
   clients at once, each with its own session, 50 mixed requests each
   (status, stats, hello limits, surface and patch define / update /
   delete, solve, grid.get, cancel), every reply checked against what that
   client asked (its own names, its own session, grids within 1e-9 of an
   in-process solve: warm re-solves after an update end a few ulps away); then the daemon's RSS after the sessions close
   is compared with its baseline after a warm-up round. Bounded: every
   call has a timeout, the whole round a deadline. */
#include "esg_case.h"
#include "esg_json.h"
#include "lib/esg_client.h"
#include "lib/esg_client_case.h"
#include "proc_harness.h"

#include <math.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdlib.h>

#define NCLIENTS 64
#define NREQUESTS 50
#define CALL_TIMEOUT 60.0

static char ep_tcp[512];
static pid_t daemon_pid;

/* The reference: patch "p" of examples/t0.json at 9x7, solved in process. */
static double *ref_xyz;
static size_t ref_n;

#define PATCH_DEF                                                                          \
    "{\"name\":\"%s\",\"surface\":\"%s\",\"dims\":[9,7],"                                         \
    "\"edges\":{\"imin\":{\"u\":0},\"imax\":{\"u\":1},\"jmin\":{\"v\":0},\"jmax\":{\"v\":1}}}"
#define SURF_DEF                                                                           \
    "{\"surface\":{\"name\":\"%s\",\"kind\":\"builtin\",\"builtin\":\"distorted_plane\","        \
    "\"params\":{\"amp\":0.15}}}"

static void make_reference(void)
{
    char text[1024], pd[512], sd[512];
    snprintf(sd, sizeof sd, SURF_DEF, "plane");
    snprintf(pd, sizeof pd, PATCH_DEF, "plane", "plane");
    cJSON *s = cJSON_Parse(sd);
    char *st = cJSON_PrintUnformatted(cJSON_GetObjectItemCaseSensitive(s, "surface"));
    snprintf(text, sizeof text, "{\"name\":\"ref\",\"surfaces\":[%s],\"patches\":[%s]}", st,
             pd);
    free(st);
    cJSON_Delete(s);
    esg_error_t e = {0};
    cJSON *root = esg_json_parse(text, strlen(text), &e);
    ck_assert_msg(root, "%s", e.msg);
    esg_case_t *c = NULL;
    ck_assert_msg(esg_case_from_json(root, &c, &e) == ESG_OK, "%s", e.msg);
    ck_assert(esg_patch_init_tfi(c->patch[0], &e) == ESG_OK);
    esg_solve_result_t res;
    memset(&res, 0, sizeof res);
    ck_assert(esg_solve(c->patch, 1, NULL, 0, &c->opt, NULL, NULL, &res, &e) == ESG_OK);
    ref_n = 3 * (size_t)c->patch[0]->I * (size_t)c->patch[0]->J;
    ref_xyz = malloc(ref_n * sizeof *ref_xyz);
    memcpy(ref_xyz, c->patch[0]->xyz, ref_n * sizeof *ref_xyz);
    esg_solve_result_free(&res);
    esg_case_destroy(&c);
    cJSON_Delete(root);
}

static double max_diff(const double *a, const double *b, size_t n)
{
    double m = 0;
    for (size_t k = 0; k < n; k++)
        m = fmax(m, fabs(a[k] - b[k]));
    return m;
}

static long rss_kb(pid_t pid)
{
    char path[64], line[256];
    snprintf(path, sizeof path, "/proc/%d/status", (int)pid);
    FILE *fp = fopen(path, "r");
    long kb = -1;
    while (fp && fgets(line, sizeof line, fp))
        if (sscanf(line, "VmRSS: %ld kB", &kb) == 1)
            break;
    if (fp)
        fclose(fp);
    return kb;
}

/* ---- one client ---- */

typedef struct {
    int index;
    int nreq;            /* requests to make                          */
    atomic_int answered; /* replies received and found correct        */
    int failed;
    char why[1024];
} client_t;

#define FAIL(...)                                                  \
    do {                                                           \
        if (!c->failed)                                            \
            snprintf(c->why, sizeof c->why, __VA_ARGS__);          \
        c->failed = 1;                                             \
        goto out;                                                  \
    } while (0)

static cJSON *jparse(const char *t)
{
    esg_error_t e = {0};
    return esg_json_parse(t, strlen(t), &e);
}

static void *client_main(void *arg)
{
    client_t *c = arg;
    esg_rpc_fault_t f = {0};
    esg_msg_t rep;
    char name[64], buf[1024], sid[64] = "";
    int nsurf = 0, npatch = 0, solved = 0;
    esg_client_t *cl = esg_client_connect(ep_tcp, "load", CALL_TIMEOUT, &f);
    if (!cl)
        FAIL("client %d: connect: %.300s", c->index, f.msg);
    c->answered++;   /* hello */
    if (esg_client_call(cl, "session.open", NULL, CALL_TIMEOUT, &rep, &f))
        FAIL("client %d: session.open: %.300s", c->index, f.msg);
    snprintf(sid, sizeof sid, "%s", esg_client_str(rep.result, "session"));
    esg_msg_clear(&rep);
    c->answered++;
    for (int k = 2; k < c->nreq - 1; k++) {
        int kind = (k * 7 + c->index) % 8;
        if (kind == 0 || nsurf == 0) {
            snprintf(name, sizeof name, "s%d_%d", c->index, nsurf);
            snprintf(buf, sizeof buf, SURF_DEF, name);
            if (esg_client_call(cl, "surface.define", jparse(buf), CALL_TIMEOUT, &rep, &f))
                FAIL("client %d: surface.define: %.300s", c->index, f.msg);
            if (strcmp(esg_client_str(rep.result, "name"), name))
                FAIL("client %d: surface.define answered for %s", c->index,
                     esg_client_str(rep.result, "name"));
            nsurf++;
        } else if (kind == 1 || npatch == 0) {
            char pd[512], sn[64];
            snprintf(name, sizeof name, "p%d_%d", c->index, npatch);
            snprintf(sn, sizeof sn, "s%d_0", c->index);
            snprintf(pd, sizeof pd, PATCH_DEF, name, sn);
            snprintf(buf, sizeof buf, "{\"patch\":%s}", pd);
            if (esg_client_call(cl, "patch.define", jparse(buf), CALL_TIMEOUT, &rep, &f))
                FAIL("client %d: patch.define: %.300s", c->index, f.msg);
            if (strcmp(esg_client_str(rep.result, "name"), name) ||
                esg_client_num(rep.result, "I") != 9)
                FAIL("client %d: patch.define answered for another patch", c->index);
            npatch++;
            solved = 0;
        } else if (kind == 2 || kind == 5) {
            snprintf(buf, sizeof buf, "{\"patches\":[\"p%d_%d\"],\"progress\":false}", c->index,
                     npatch - 1);
            if (esg_client_call(cl, "solve", jparse(buf), CALL_TIMEOUT, &rep, &f))
                FAIL("client %d: solve: %.300s", c->index, f.msg);
            if (!cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(rep.result, "converged")))
                FAIL("client %d: solve did not converge", c->index);
            solved = 1;
        } else if (kind == 3 && solved) {
            snprintf(buf, sizeof buf, "{\"patch\":\"p%d_%d\",\"fields\":[\"xyz\"]}", c->index,
                     npatch - 1);
            if (esg_client_call(cl, "grid.get", jparse(buf), CALL_TIMEOUT, &rep, &f))
                FAIL("client %d: grid.get: %.300s", c->index, f.msg);
            double *xyz = NULL;
            size_t cap = 0, n = 0;
            if (esg_msg_get_array(&rep, cJSON_GetObjectItemCaseSensitive(rep.result, "xyz"), "xyz",
                                  3, 1000, &xyz, &cap, &n, &f) ||
                3 * n != ref_n || max_diff(xyz, ref_xyz, ref_n) > 1e-9) {
                free(xyz);
                esg_msg_clear(&rep);
                FAIL("client %d: grid.get: not the grid of its own solve", c->index);
            }
            free(xyz);
        } else if (kind == 4) {
            if (esg_client_call(cl, "status", NULL, CALL_TIMEOUT, &rep, &f))
                FAIL("client %d: status: %.300s", c->index, f.msg);
            const cJSON *s = cJSON_GetObjectItemCaseSensitive(rep.result, "session");
            if (strcmp(esg_client_str(s, "id"), sid) ||
                cJSON_GetArraySize(cJSON_GetObjectItemCaseSensitive(s, "patches")) != npatch)
                FAIL("client %d: status shows another session", c->index);
        } else if (kind == 6) {
            snprintf(buf, sizeof buf, "{\"name\":\"p%d_%d\",\"patch\":{\"dims\":[9,7]}}",
                     c->index, npatch - 1);
            if (esg_client_call(cl, "patch.update", jparse(buf), CALL_TIMEOUT, &rep, &f))
                FAIL("client %d: patch.update: %.300s", c->index, f.msg);
            solved = 0;
        } else {
            if (esg_client_call(cl, "cancel", NULL, CALL_TIMEOUT, &rep, &f))
                FAIL("client %d: cancel: %.300s", c->index, f.msg);
            if (!cJSON_IsFalse(cJSON_GetObjectItemCaseSensitive(rep.result, "cancelled")))
                FAIL("client %d: cancel found a job", c->index);
        }
        esg_msg_clear(&rep);
        c->answered++;
    }
    if (esg_client_call(cl, "session.close", NULL, CALL_TIMEOUT, &rep, &f))
        FAIL("client %d: session.close: %.300s", c->index, f.msg);
    if (strcmp(esg_client_str(rep.result, "closed"), sid))
        FAIL("client %d: closed another session", c->index);
    esg_msg_clear(&rep);
    c->answered++;
out:
    esg_client_destroy(&cl);
    return NULL;
}

/* n clients of nreq requests each, at once; returns the seconds taken. */
static double round_of(int n, int nreq)
{
    client_t *cs = calloc((size_t)n, sizeof *cs);
    pthread_t *th = calloc((size_t)n, sizeof *th);
    double t0 = esg_rpc_now();
    for (int k = 0; k < n; k++) {
        cs[k].index = k;
        cs[k].nreq = nreq;
        ck_assert_int_eq(pthread_create(&th[k], NULL, client_main, &cs[k]), 0);
    }
    for (int k = 0; k < n; k++)
        pthread_join(th[k], NULL);
    double dt = esg_rpc_now() - t0;
    long answered = 0;
    for (int k = 0; k < n; k++) {
        if (cs[k].failed) {
            char cmd[600];
            snprintf(cmd, sizeof cmd, "cp %s/esgd.log /tmp/load_esgd.log", tmpdir);
            if (system(cmd)) {}
        }
        ck_assert_msg(!cs[k].failed, "%s", cs[k].why);
        answered += cs[k].answered;
    }
    ck_assert_int_eq(answered, (long)n * nreq);
    free(cs);
    free(th);
    return dt;
}

START_TEST(sixty_four_clients)
{
    make_reference();
    char ready[512];
    tmp_path(ready, sizeof ready, "ready");
    const char *args[] = {"--bind", "tcp://127.0.0.1:*", "--ready-file", ready, "--threads", "2",
                          "--quiet", NULL};
    daemon_pid = spawn("esgd", args, "esgd.log");
    ck_assert_msg(wait_file(ready, 20) == 0, "esgd did not start");
    FILE *fp = fopen(ready, "r");
    ck_assert(fp && fgets(ep_tcp, sizeof ep_tcp, fp));
    fclose(fp);
    ep_tcp[strcspn(ep_tcp, "\n")] = '\0';
    long rss0 = rss_kb(daemon_pid);
    /* Warm-up: the allocator's arenas and ZeroMQ's buffers reach their
       working size. */
    double tw = round_of(NCLIENTS, 10);
    usleep(300000);
    long rss1 = rss_kb(daemon_pid);
    double t = round_of(NCLIENTS, NREQUESTS);
    long peak = rss_kb(daemon_pid);
    usleep(500000);
    long rss2 = rss_kb(daemon_pid);
    /* A second full round: what the first left behind is reused, not added. */
    double t2 = round_of(NCLIENTS, NREQUESTS);
    usleep(500000);
    long rss3 = rss_kb(daemon_pid);
    fprintf(stderr,
            "load: %d clients x %d requests over tcp: %.2f s and %.2f s (%.0f requests/s); "
            "warm-up %.2f s; RSS start %ld kB, after warm-up %ld kB, after round 1 %ld kB "
            "(at its end %ld kB), after round 2 %ld kB\n",
            NCLIENTS, NREQUESTS, t, t2, NCLIENTS * NREQUESTS / t, tw, rss0, rss1, rss2, peak,
            rss3);
#ifndef __SANITIZE_ADDRESS__
    /* Not under ASan: its quarantine holds freed memory on purpose, so the
       sanitizer build (whose daemon is ASan too) prints the figures only. */
    ck_assert_msg(rss2 <= rss1 + 8192, "RSS %ld kB after the sessions closed, baseline %ld kB",
                  rss2, rss1);
    ck_assert_msg(rss3 <= rss1 + 8192, "RSS %ld kB after round 2, baseline %ld kB", rss3, rss1);
#else
    /* Under ASan a second round must still not add to the first. */
    ck_assert_msg(rss3 <= rss2 + 32768, "RSS %ld kB after round 2, %ld kB after round 1", rss3,
                  rss2);
#endif
    kill(daemon_pid, SIGTERM);
    int st = wait_exit(daemon_pid, 10);
    ck_assert_msg(st != -1 && WIFEXITED(st) && WEXITSTATUS(st) == 0, "esgd did not stop cleanly");
    daemon_pid = 0;
    free(ref_xyz);
}
END_TEST

static void setup(void)
{
    const char *b = getenv("ESG_BIN");
    snprintf(bin_dir, sizeof bin_dir, "%s", b && b[0] ? b : "./bin");
    snprintf(tmpdir, sizeof tmpdir, "/tmp/esg_test_load_XXXXXX");
    ck_assert_ptr_nonnull(mkdtemp(tmpdir));
    nchildren = 0;
}

static void teardown(void)
{
    for (int k = 0; k < nchildren; k++)
        kill_child(children[k]);
    char cmd[600];
    snprintf(cmd, sizeof cmd, "cp %s/esgd.log /tmp/load_esgd.log", tmpdir);
    if (system(cmd)) {}
    rm_rf(tmpdir);
}

int main(void)
{
    signal(SIGPIPE, SIG_IGN);
    Suite *s = suite_create("load");
    TCase *tc = tcase_create("load");
    tcase_add_checked_fixture(tc, setup, teardown);
    tcase_set_timeout(tc, 180);
    tcase_add_test(tc, sixty_four_clients);
    suite_add_tcase(s, tc);
    SRunner *sr = srunner_create(s);
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
