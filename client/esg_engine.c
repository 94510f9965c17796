/* esg_engine.c: bin/esg-engine, the reference geometry engine. It serves
   the builtin surfaces of a case file to a daemon session, either as
   `remote` surfaces (it answers the daemon's eval requests with r, ru, rv,
   ruu, ruv, rvv over the same connection) or as `lattice` surfaces (it
   streams r, ru, rv, ruv on a (u,v) lattice in chunks of rows and commits).
   The serving itself is client/lib/esg_engine_serve.c, shared with
   bin/esg-occt (cad/): a CAD binding wraps its evaluator as an
   esg_surface_t and calls esg_engine_serve. */
#include "lib/esg_client_case.h"
#include "lib/esg_engine_serve.h"

#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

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
            "  --help, -h            this text\n"
            "  --version             the program's version and protocol\n");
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
        if (!strcmp(a, "--version")) {
            printf("esg-engine %s (protocol %s)\n", ESG_VERSION, ESG_PROTO_NAME);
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
    esg_engine_opts_t o;
    esg_engine_opts_default(&o, PROG, server);
    o.session = session;
    o.token = token;
    o.session_file = session_file;
    o.lattice = strcmp(as, "lattice") == 0;
    o.nu = nu;
    o.nv = nv;
    o.chunk_rows = chunk_rows;
    o.transport = transport;
    o.timeout = timeout;
    o.exit_after = exit_after;
    o.quiet = quiet;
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

    cJSON *root = NULL;
    esg_case_t *c = NULL;
    esg_error_t err = {0};
    if (esg_case_read(case_path, &root, &c, &err) != ESG_OK) {
        fprintf(stderr, PROG ": %s: %s\n", case_path, err.msg);
        return 1;
    }
    cJSON_Delete(root);
    esg_surface_t **surf = calloc(c->nsurf ? c->nsurf : 1, sizeof *surf);
    size_t served = 0;
    for (size_t k = 0; surf && k < c->nsurf; k++) {
        int want = nonly == 0;
        for (size_t q = 0; q < nonly; q++)
            want |= strcmp(only[q], esg_surface_name(c->surf[k])) == 0;
        if (want)
            surf[served++] = c->surf[k];
    }
    int rc = 1;
    if (!surf)
        fprintf(stderr, PROG ": out of memory\n");
    else if (served == 0)
        fprintf(stderr, PROG ": no surface of %s matches --surface\n", case_path);
    else {
        if (nonly == 0) {   /* the case's curves too, unless --surface picks */
            o.curves = c->curve;
            o.ncurves = c->ncurve;
        }
        rc = esg_engine_serve(surf, served, &o, &stop_signal);
    }
    free(surf);
    esg_case_destroy(&c);
    return rc;
}
