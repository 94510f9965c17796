/* esg_engine.c: bin/esg-engine, the reference geometry engine. It serves
   the builtin surfaces of a case file to a daemon session, either as
   `remote` surfaces (it answers the daemon's eval requests with r, ru, rv,
   ruu, ruv, rvv over the same connection) or as `lattice` surfaces (it
   streams r, ru, rv, ruv on a (u,v) lattice in chunks of rows and commits).
   A CAD binding can copy it as a template: replace esg_surface_eval with
   the CAD kernel's evaluator. */
#include "esg_builtin.h"
#include "esg_json.h"
#include "esg_lattice.h"
#include "lib/esg_client.h"
#include "lib/esg_client_case.h"

#include <errno.h>
#include <limits.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#define PROG "esg-engine"
#define DEFAULT_SERVER "tcp://127.0.0.1:5570"

static volatile sig_atomic_t stop_signal;

static void on_signal(int sig)
{
    stop_signal = sig;
}

static void usage(FILE *fp)
{
    fprintf(fp,
            "usage: esg-engine CASE.json [--server EP] [--as remote|lattice] [options]\n"
            "  Serves the builtin surfaces of CASE.json to a daemon session.\n"
            "  remote:  defines each surface as kind \"remote\" and answers eval requests\n"
            "           until SIGINT/SIGTERM (or --exit-after S seconds of silence)\n"
            "  lattice: streams each surface as a Hermite lattice, commits, and exits\n"
            "options:\n"
            "  --server EP           daemon endpoint (default " DEFAULT_SERVER ")\n"
            "  --session ID --token T  join this session (default: open a new one)\n"
            "  --session-file FILE   write {\"session\",\"token\",\"server\"} once the surfaces\n"
            "                        are defined (read by esg solve --session-file)\n"
            "  --surface NAME        serve only this surface of the case (repeatable)\n"
            "  --lattice NUxNV       lattice nodes per surface (default 201x101)\n"
            "  --chunk-rows N        lattice rows per surface.stream call (default: ~1 MB)\n"
            "  --transport binary|json  remote: how eval batches travel (default binary)\n"
            "  --exit-after S        remote: exit after S seconds without a request\n"
            "  --timeout S           seconds to wait for each daemon reply (default 30)\n"
            "  --quiet, -q           no log lines\n"
            "  --help, -h            this text\n");
}

/* The surfaces served, looked up by name on every eval. */
typedef struct {
    esg_case_t *c;
    double *buf;           /* eval output, reused                   */
    size_t cap;
    double *uv;            /* eval input, reused                    */
    size_t uvcap;
    unsigned long evals, points;
    int quiet;
} engine_t;

static const esg_surface_t *find_surface(const engine_t *e, const char *name)
{
    for (size_t k = 0; k < e->c->nsurf; k++)
        if (strcmp(esg_surface_name(e->c->surf[k]), name) == 0)
            return e->c->surf[k];
    return NULL;
}

/* The daemon's eval request: params {session, surface, uv: [n, 2]};
   result {out: [n, 18]}, as frames when uv came as frames. */
static int on_request(void *ctx, const esg_msg_t *req, esg_out_t *out, cJSON **result,
                      esg_rpc_fault_t *f)
{
    engine_t *e = ctx;
    if (strcmp(req->method, "eval") != 0)
        return esg_rpc_fault(f, ESG_RPC_METHOD_NOT_FOUND, "esg-engine serves only eval, not %s",
                             req->method);
    const char *name = esg_client_str(req->params, "surface");
    const esg_surface_t *s = name ? find_surface(e, name) : NULL;
    if (!s)
        return esg_rpc_fault(f, ESG_RPC_NOT_FOUND, "params.surface: this engine has no surface '%s'",
                             name ? name : "");
    const cJSON *uvj = cJSON_GetObjectItemCaseSensitive(req->params, "uv");
    size_t n = 0;
    if (esg_msg_get_array(req, uvj, "params.uv", 2, (size_t)1 << 26, &e->uv, &e->uvcap, &n, f))
        return f->code;
    if (n * ESG_EVAL_STRIDE > e->cap) {
        double *p = realloc(e->buf, n * ESG_EVAL_STRIDE * sizeof *p);
        if (!p)
            return esg_rpc_fault(f, ESG_RPC_INTERNAL_ERROR, "out of memory for %zu points", n);
        e->buf = p;
        e->cap = n * ESG_EVAL_STRIDE;
    }
    esg_error_t err = {0};
    if (esg_surface_eval(s, n, e->uv, e->buf, &err) != ESG_OK)
        return esg_rpc_fault(f, ESG_RPC_INVALID_PARAMS, "params.uv: %s", err.msg);
    e->evals++;
    e->points += n;
    cJSON *r = cJSON_CreateObject();
    cJSON *arr = esg_out_array(out, e->buf, n, ESG_EVAL_STRIDE, cJSON_IsObject(uvj));
    if (!r || !arr || !cJSON_AddItemToObject(r, "out", arr)) {
        cJSON_Delete(r);
        cJSON_Delete(arr);
        return esg_rpc_fault(f, ESG_RPC_INTERNAL_ERROR, "out of memory");
    }
    *result = r;
    return 0;
}

static int call(esg_client_t *cl, const char *method, cJSON *params, double timeout,
                esg_msg_t *rep, const char *what)
{
    esg_rpc_fault_t f = {0};
    int rc = esg_client_call(cl, method, params, timeout, rep, &f);
    if (rc)
        fprintf(stderr, PROG ": %s: %s: %s (%d)\n", what, method, f.msg, rc);
    return rc;
}

/* Stream surface s as an nu x nv lattice over its whole domain. */
static int send_lattice(esg_client_t *cl, const esg_surface_t *s, size_t nu, size_t nv,
                        size_t chunk_rows, double timeout)
{
    const char *name = esg_surface_name(s);
    double dom[4];
    esg_surface_domain(s, dom);
    double *u = malloc(nu * sizeof *u), *v = malloc(nv * sizeof *v);
    double *uv = malloc(2 * nu * sizeof *uv), *d18 = malloc(ESG_EVAL_STRIDE * nu * sizeof *d18);
    double *rows = NULL;
    int rc = 1;
    if (!chunk_rows) {
        size_t row_bytes = nu * ESG_LATTICE_STRIDE * sizeof(double);
        chunk_rows = row_bytes >= ((size_t)1 << 20) ? 1 : ((size_t)1 << 20) / row_bytes;
    }
    if (chunk_rows > nv)
        chunk_rows = nv;
    rows = malloc(chunk_rows * nu * ESG_LATTICE_STRIDE * sizeof *rows);
    if (!u || !v || !uv || !d18 || !rows) {
        fprintf(stderr, PROG ": out of memory\n");
        goto done;
    }
    /* Nodes at uniform spacing; the last one exactly at the domain's end. */
    for (size_t i = 0; i < nu; i++)
        u[i] = i + 1 == nu ? dom[1] : dom[0] + (dom[1] - dom[0]) * (double)i / (double)(nu - 1);
    for (size_t j = 0; j < nv; j++)
        v[j] = j + 1 == nv ? dom[3] : dom[2] + (dom[3] - dom[2]) * (double)j / (double)(nv - 1);
    esg_out_t *o = esg_client_out(cl);
    cJSON *p = cJSON_CreateObject(), *sj = cJSON_CreateObject();
    cJSON_AddItemToObject(p, "surface", sj);
    cJSON_AddStringToObject(sj, "name", name);
    cJSON_AddStringToObject(sj, "kind", "lattice");
    cJSON_AddItemToObject(sj, "u", esg_out_array(o, u, nu, 1, 1));
    cJSON_AddItemToObject(sj, "v", esg_out_array(o, v, nv, 1, 1));
    esg_msg_t rep;
    if (call(cl, "surface.define", p, timeout, &rep, name))
        goto done;
    esg_msg_clear(&rep);
    for (size_t j0 = 0; j0 < nv; j0 += chunk_rows) {
        size_t nr = nv - j0 < chunk_rows ? nv - j0 : chunk_rows;
        for (size_t j = 0; j < nr; j++) {
            for (size_t i = 0; i < nu; i++) {
                uv[2 * i] = u[i];
                uv[2 * i + 1] = v[j0 + j];
            }
            esg_error_t err = {0};
            if (esg_surface_eval(s, nu, uv, d18, &err) != ESG_OK) {
                fprintf(stderr, PROG ": %s: row %zu: %s\n", name, j0 + j, err.msg);
                goto done;
            }
            /* 12 per node: r, ru, rv, ruv (ruu and rvv the daemon derives) */
            for (size_t i = 0; i < nu; i++) {
                double *dst = rows + (j * nu + i) * ESG_LATTICE_STRIDE;
                const double *src = d18 + i * ESG_EVAL_STRIDE;
                memcpy(dst, src + ESG_R, 9 * sizeof *dst);
                memcpy(dst + 9, src + ESG_RUV, 3 * sizeof *dst);
            }
        }
        p = cJSON_CreateObject();
        cJSON_AddStringToObject(p, "name", name);
        cJSON_AddNumberToObject(p, "j0", (double)j0);
        cJSON_AddItemToObject(p, "rows", esg_out_array(o, rows, nr * nu, ESG_LATTICE_STRIDE, 1));
        if (call(cl, "surface.stream", p, timeout, &rep, name))
            goto done;
        esg_msg_clear(&rep);
    }
    p = cJSON_CreateObject();
    cJSON_AddStringToObject(p, "name", name);
    if (call(cl, "surface.commit", p, timeout, &rep, name))
        goto done;
    esg_msg_clear(&rep);
    rc = 0;
done:
    free(u);
    free(v);
    free(uv);
    free(d18);
    free(rows);
    return rc;
}

static int define_remote(esg_client_t *cl, const esg_surface_t *s, const char *transport,
                         double timeout)
{
    double dom[4];
    esg_surface_domain(s, dom);
    cJSON *p = cJSON_CreateObject(), *sj = cJSON_CreateObject();
    cJSON_AddItemToObject(p, "surface", sj);
    cJSON_AddStringToObject(sj, "name", esg_surface_name(s));
    cJSON_AddStringToObject(sj, "kind", "remote");
    cJSON_AddItemToObject(sj, "domain", esg_json_array(dom, 4));
    cJSON_AddStringToObject(sj, "transport", transport);
    esg_msg_t rep;
    if (call(cl, "surface.define", p, timeout, &rep, esg_surface_name(s)))
        return 1;
    esg_msg_clear(&rep);
    return 0;
}

static int write_session_file(const char *path, const char *id, const char *token,
                              const char *server)
{
    char tmp[PATH_MAX];
    if (snprintf(tmp, sizeof tmp, "%s.tmp%ld", path, (long)getpid()) >= (int)sizeof tmp)
        return -1;
    FILE *fp = fopen(tmp, "w");
    if (!fp)
        return -1;
    cJSON *o = cJSON_CreateObject();
    cJSON_AddStringToObject(o, "session", id);
    cJSON_AddStringToObject(o, "token", token);
    cJSON_AddStringToObject(o, "server", server);
    char *text = esg_json_print(o);
    cJSON_Delete(o);
    int bad = !text || fprintf(fp, "%s\n", text) < 0;
    free(text);
    bad |= fclose(fp) != 0;
    if (bad || rename(tmp, path) != 0) {
        unlink(tmp);
        return -1;
    }
    return 0;
}

static int parse_seconds(const char *v, double *out)
{
    char *end;
    double x = strtod(v, &end);
    if (end == v || *end || !(x > 0 && x <= 86400))
        return -1;
    *out = x;
    return 0;
}

int main(int argc, char **argv)
{
    const char *server = DEFAULT_SERVER, *case_path = NULL, *as = "remote";
    const char *session = NULL, *token = NULL, *session_file = NULL, *transport = "binary";
    const char *only[64];
    size_t nonly = 0, nu = 201, nv = 101, chunk_rows = 0;
    double timeout = 30, exit_after = 0;
    int quiet = 0;
    for (int k = 1; k < argc; k++) {
        const char *a = argv[k];
        if (!strcmp(a, "-h") || !strcmp(a, "--help")) {
            usage(stdout);
            return 0;
        }
        if (!strcmp(a, "-q") || !strcmp(a, "--quiet")) {
            quiet = 1;
            continue;
        }
        if (a[0] != '-') {
            if (case_path) {
                fprintf(stderr, PROG ": more than one case file\n");
                return 2;
            }
            case_path = a;
            continue;
        }
        if (k + 1 >= argc) {
            fprintf(stderr, PROG ": %s needs a value (or unknown option; esg-engine --help)\n", a);
            return 2;
        }
        const char *v = argv[++k];
        int bad = 0;
        if (!strcmp(a, "--server"))
            server = v;
        else if (!strcmp(a, "--as")) {
            as = v;
            bad = strcmp(v, "remote") && strcmp(v, "lattice");
        }
        else if (!strcmp(a, "--session"))
            session = v;
        else if (!strcmp(a, "--token"))
            token = v;
        else if (!strcmp(a, "--session-file"))
            session_file = v;
        else if (!strcmp(a, "--transport")) {
            transport = v;
            bad = strcmp(v, "binary") && strcmp(v, "json");
        }
        else if (!strcmp(a, "--surface") && nonly < 64)
            only[nonly++] = v;
        else if (!strcmp(a, "--lattice"))
            bad = sscanf(v, "%zux%zu", &nu, &nv) != 2 || nu < 2 || nv < 2 || nu > 100000 ||
                  nv > 100000;
        else if (!strcmp(a, "--chunk-rows"))
            bad = sscanf(v, "%zu", &chunk_rows) != 1 || chunk_rows < 1;
        else if (!strcmp(a, "--timeout"))
            bad = parse_seconds(v, &timeout);
        else if (!strcmp(a, "--exit-after"))
            bad = parse_seconds(v, &exit_after);
        else {
            fprintf(stderr, PROG ": unknown option '%s' (esg-engine --help)\n", a);
            return 2;
        }
        if (bad) {
            fprintf(stderr, PROG ": bad value for %s: '%s'\n", a, v);
            return 2;
        }
    }
    if (!case_path || !!session != !!token) {
        fprintf(stderr, PROG ": %s\n", !case_path ? "no case file given"
                                                  : "--session and --token go together");
        usage(stderr);
        return 2;
    }

    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);

    engine_t e = {.quiet = quiet};
    cJSON *root = NULL;
    esg_error_t err = {0};
    int rc = 1;
    esg_client_t *cl = NULL;
    if (esg_case_read(case_path, &root, &e.c, &err) != ESG_OK) {
        fprintf(stderr, PROG ": %s: %s\n", case_path, err.msg);
        return 1;
    }
    cJSON_Delete(root);
    esg_rpc_fault_t f = {0};
    cl = esg_client_connect(server, PROG, timeout, &f);
    if (!cl) {
        fprintf(stderr, PROG ": %s: %s\n", server, f.msg);
        goto done;
    }
    esg_client_on_request(cl, on_request, &e);
    esg_msg_t rep;
    cJSON *p = NULL;
    if (session) {
        p = cJSON_CreateObject();
        cJSON_AddStringToObject(p, "session", session);
        cJSON_AddStringToObject(p, "token", token);
    }
    if (call(cl, session ? "session.resume" : "session.open", p, timeout, &rep, server))
        goto done;
    char sid[64], stok[64];
    snprintf(sid, sizeof sid, "%s", esg_client_str(rep.result, "session"));
    snprintf(stok, sizeof stok, "%s", esg_client_str(rep.result, "token"));
    esg_msg_clear(&rep);
    size_t served = 0;
    for (size_t k = 0; k < e.c->nsurf; k++) {
        const esg_surface_t *s = e.c->surf[k];
        int want = nonly == 0;
        for (size_t q = 0; q < nonly; q++)
            want |= strcmp(only[q], esg_surface_name(s)) == 0;
        if (!want)
            continue;
        if (strcmp(as, "lattice") == 0 ? send_lattice(cl, s, nu, nv, chunk_rows, timeout)
                                       : define_remote(cl, s, transport, timeout))
            goto done;
        served++;
        if (!quiet)
            fprintf(stderr, PROG ": session %s: surface '%s' served as %s%s\n", sid,
                    esg_surface_name(s), as,
                    strcmp(as, "lattice") == 0 ? " (committed)" : "");
    }
    if (served == 0) {
        fprintf(stderr, PROG ": no surface of %s matches --surface\n", case_path);
        goto done;
    }
    if (session_file && write_session_file(session_file, sid, stok, server)) {
        fprintf(stderr, PROG ": --session-file %s: %s\n", session_file, strerror(errno));
        goto done;
    }
    rc = 0;
    if (strcmp(as, "remote") != 0)
        goto done;
    double last = esg_rpc_now();
    while (!stop_signal) {
        int sr = esg_client_serve(cl, 0.25, &f);
        if (sr == 0) {
            last = esg_rpc_now();
        } else if (sr != ESG_CLIENT_ETIMEOUT) {
            fprintf(stderr, PROG ": %s\n", f.msg);
            rc = 1;
            break;
        } else if (exit_after > 0 && esg_rpc_now() - last > exit_after) {
            break;
        }
    }
    if (!quiet)
        fprintf(stderr, PROG ": %lu eval requests, %lu points; stopping\n", e.evals, e.points);
done:
    esg_client_destroy(&cl);
    esg_case_destroy(&e.c);
    free(e.buf);
    free(e.uv);
    return rc;
}
