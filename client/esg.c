/* esg.c: bin/esg, the command-line client of esgd: hello, status, stats,
   solve (a case file through the daemon, writing what `esgd run` writes),
   get (a solved grid as JSON) and export (grid files into the daemon's
   --export-dir). */
#include "esg_cgns.h"
#include "esg_file.h"
#include "esg_json.h"
#include "esg_writer.h"
#include "lib/esg_client.h"
#include "lib/esg_client_case.h"
#include "lib/esg_plot.h"

#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

/* Under LeakSanitizer: fontconfig (loaded by cairo's text, for pictures)
   keeps a process-lifetime cache by design; it is not a leak of ours. */
const char *__lsan_default_suppressions(void);
const char *__lsan_default_suppressions(void) { return "leak:libfontconfig.so\n"; }

#define PROG "esg"
#define DEFAULT_SERVER "tcp://127.0.0.1:5570"

static void usage(FILE *fp)
{
    fprintf(fp,
            "usage: esg [--server EP] [--timeout S] COMMAND [args]\n"
            "commands:\n"
            "  hello                    protocol, version, capabilities and limits (JSON)\n"
            "  status                   the daemon's state, and the session's with --session-file\n"
            "  stats                    the daemon's counters\n"
            "  solve CASE.json --out DIR  solve through the daemon; writes DIR/report.json,\n"
            "                           DIR/grid.xyz, DIR/grid.vtm and .vts, DIR/grid.cgns as\n"
            "                           `esgd run` does\n"
            "  get --patch NAME         a solved grid as JSON (needs --session-file)\n"
            "  export --format F --path REL  write grid files into the daemon's --export-dir\n"
            "                           (F: plot3d, plot3d-ascii, vtk, cgns; needs --session-file)\n"
            "  plot OUTDIR --png F.png  draw a run's grid, no daemon needed (esg plot --help)\n"
            "  cad MODEL [-o CASE.json] [--faces ...] [--spacing h | --dims IxJ] [--control auto]\n"
            "                           a case file from a STEP/IGES/BREP model's faces (runs\n"
            "                           esg-occt case; esg-occt --help), no daemon needed\n"
            "options:\n"
            "  --server EP              daemon endpoint (default " DEFAULT_SERVER ")\n"
            "  --timeout S              longest silence from the daemon, seconds (default 60)\n"
            "  --session-file FILE      join the session named in FILE (esg-engine writes one)\n"
            "  --keep-session FILE      solve: keep the session open and write its FILE\n"
            "  --format binary|ascii|zlib  solve: grid files binary (default: Plot3D, VTK\n"
            "                           appended raw), text, or VTK arrays zlib-compressed\n"
            "  --json                   solve: fetch the grids as JSON arrays, not binary frames\n"
            "  --fields a,b,...         get: among xyz, uv, f, g, quality (default all)\n"
            "  --summary                solve: print one summary line on stdout\n"
            "  --progress auto|live|lines|none  solve: one line per Newton iteration on\n"
            "                           stderr, rewritten in place (live) or not (lines);\n"
            "                           auto (default): live when stderr is a terminal\n"
            "  --quiet, -q              no progress lines (--progress none)\n"
            "  --help, -h               this text\n"
            "  --version                the program's version and protocol\n"
            "Exit status: 0 success; 1 failure (message on stderr); 2 usage error.\n");
}

typedef struct {
    const char *server, *command, *case_path, *out, *session_file, *keep_session;
    const char *patch, *fields, *format, *path, *progress;
    double timeout;
    int quiet, json, summary;
    esg_p3d_format p3d;
    esg_vtk_format vtk;
} args_t;

/* ---- small helpers ---- */

static int fail(const char *what, const esg_rpc_fault_t *f, int rc)
{
    fprintf(stderr, PROG ": %s: %s (%s %d)\n", what, f->msg,
            rc > 0 ? "client" : esg_rpc_code_name(rc), rc);
    return 1;
}

static void print_json(const cJSON *x)
{
    char *t = esg_json_print_fmt(x, 1);
    if (t)
        printf("%s\n", t);
    free(t);
}

/* Join the session of a session file, or open a new one. *opened says
   which. */
static int bind_session(esg_client_t *cl, const args_t *a, int *opened, char *sid, char *tok,
                        size_t n)
{
    esg_rpc_fault_t f = {0};
    esg_msg_t rep;
    cJSON *p = NULL;
    *opened = !a->session_file;
    if (a->session_file) {
        char *buf = NULL;
        size_t len = 0;
        esg_error_t e = {0};
        cJSON *sf = esg_file_read(a->session_file, 4096, &buf, &len, &e) == ESG_OK
                        ? esg_json_parse(buf, len, &e)
                        : NULL;
        free(buf);
        const char *id = esg_client_str(sf, "session"), *t = esg_client_str(sf, "token");
        if (!id || !t) {
            fprintf(stderr, PROG ": --session-file %s: not a session file (%s)\n",
                    a->session_file, e.msg[0] ? e.msg : "no session and token");
            cJSON_Delete(sf);
            return 1;
        }
        p = cJSON_CreateObject();
        cJSON_AddStringToObject(p, "session", id);
        cJSON_AddStringToObject(p, "token", t);
        cJSON_Delete(sf);
    }
    int rc = esg_client_call(cl, a->session_file ? "session.resume" : "session.open", p,
                             a->timeout, &rep, &f);
    if (rc)
        return fail(a->session_file ? "session.resume" : "session.open", &f, rc);
    snprintf(sid, n, "%s", esg_client_str(rep.result, "session"));
    snprintf(tok, n, "%s", esg_client_str(rep.result, "token"));
    esg_msg_clear(&rep);
    return 0;
}

/* ---- progress ---- */

/* The daemon's progress notifications (one per Newton iteration), shown
   as esgd run shows its iterations: as lines, or as one line rewritten in
   place with a carriage return (live, for a terminal). */
typedef enum { PROGRESS_NONE, PROGRESS_LINES, PROGRESS_LIVE } progress_mode;

typedef struct {
    progress_mode mode;
    int any_auto;   /* some patch has automatic control: "frozen" is news */
    int lines;      /* notifications shown                                */
    size_t width;   /* length of the live line last written               */
} progress_t;

/* The mode for --progress (NULL: auto), or -1 for a bad value. */
static int progress_mode_of(const char *v, int quiet)
{
    if (quiet || (v && !strcmp(v, "none")))
        return PROGRESS_NONE;
    if (!v || !strcmp(v, "auto"))
        return isatty(STDERR_FILENO) ? PROGRESS_LIVE : PROGRESS_LINES;
    if (!strcmp(v, "live"))
        return PROGRESS_LIVE;
    if (!strcmp(v, "lines"))
        return PROGRESS_LINES;
    return -1;
}

static int case_has_auto(const cJSON *root)
{
    const cJSON *ps = cJSON_GetObjectItemCaseSensitive(root, "patches");
    for (const cJSON *p = ps ? ps->child : NULL; p; p = p->next)
        if (cJSON_GetObjectItemCaseSensitive(cJSON_GetObjectItemCaseSensitive(p, "control"),
                                             "auto"))
            return 1;
    return 0;
}

static void on_progress(void *ctx, const esg_msg_t *m)
{
    progress_t *p = ctx;
    if (strcmp(m->method, "progress") != 0 || p->mode == PROGRESS_NONE)
        return;
    char line[200], lev[48] = "";
    double levels = esg_client_num(m->params, "levels");
    if (levels > 1)
        snprintf(lev, sizeof lev, "level %.0f/%.0f  ", esg_client_num(m->params, "level"),
                 levels);
    int n = snprintf(line, sizeof line, "%3.0f%%  %siter %.0f  residual %.3e  step %.3e  "
                                        "lambda %.3g%s  elapsed %.3fs",
                     100 * esg_client_num(m->params, "fraction"), lev,
                     esg_client_num(m->params, "iteration"),
                     esg_client_num(m->params, "residual"), esg_client_num(m->params, "step"),
                     esg_client_num(m->params, "lambda"),
                     p->any_auto && cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(m->params,
                                                                                  "frozen"))
                         ? "  frozen"
                         : "",
                     esg_client_num(m->params, "elapsed"));
    size_t len = n < 0 ? 0 : (size_t)n < sizeof line ? (size_t)n : sizeof line - 1;
    if (p->mode == PROGRESS_LIVE) {
        /* blanks over the rest of a longer previous line */
        fprintf(stderr, "\r%s%*s", line, p->width > len ? (int)(p->width - len) : 0, "");
        p->width = len;
    } else {
        fprintf(stderr, "%s\n", line);
    }
    fflush(stderr);
    p->lines++;
}

/* End the live line, so that what follows starts on its own line. */
static void progress_end(progress_t *p)
{
    if (p->mode == PROGRESS_LIVE && p->lines)
        fputc('\n', stderr);
    p->lines = 0;
}

/* ---- solve ---- */

/* Fetch one patch's grid (binary frames or JSON) into the local patch, so
   that the core's writers produce the files. */
static int fetch_patch(esg_client_t *cl, const args_t *a, esg_patch_t *p)
{
    cJSON *params = cJSON_CreateObject(), *fields = cJSON_CreateArray();
    cJSON_AddStringToObject(params, "patch", p->name);
    const char *const want[] = {"xyz", "uv", "f", "g"};
    for (size_t k = 0; k < 4; k++)
        cJSON_AddItemToArray(fields, cJSON_CreateString(want[k]));
    cJSON_AddItemToObject(params, "fields", fields);
    cJSON_AddBoolToObject(params, "binary", !a->json);
    esg_rpc_fault_t f = {0};
    esg_msg_t rep;
    int rc = esg_client_call(cl, "grid.get", params, a->timeout, &rep, &f);
    if (rc)
        return fail(p->name, &f, rc);
    size_t n = (size_t)p->I * (size_t)p->J;
    struct {
        const char *key;
        double *dst;
        size_t cols;
    } arr[] = {{"xyz", p->xyz, 3}, {"uv", p->uv, 2}, {"f", p->f, 1}, {"g", p->g, 1}};
    double *buf = NULL;
    size_t cap = 0, got = 0;
    rc = 0;
    if (esg_client_num(rep.result, "I") != p->I || esg_client_num(rep.result, "J") != p->J) {
        fprintf(stderr, PROG ": grid.get %s: dims differ from the case\n", p->name);
        rc = 1;
    }
    for (size_t k = 0; !rc && k < 4; k++) {
        char path[32];
        snprintf(path, sizeof path, "result.%s", arr[k].key);
        if (esg_msg_get_array(&rep, cJSON_GetObjectItemCaseSensitive(rep.result, arr[k].key),
                              path, arr[k].cols, n, &buf, &cap, &got, &f) ||
            got != n) {
            fprintf(stderr, PROG ": grid.get %s: %s\n", p->name, f.msg[0] ? f.msg : "short");
            rc = 1;
        } else {
            memcpy(arr[k].dst, buf, n * arr[k].cols * sizeof *buf);
        }
    }
    free(buf);
    esg_msg_clear(&rep);
    return rc;
}

/* The worst of each quality measure over the report's blocks. */
static void summary_quality(const cJSON *report, double *orth, double *skew, double *folded)
{
    *orth = *skew = *folded = 0;
    const cJSON *blocks = cJSON_GetObjectItemCaseSensitive(report, "blocks");
    for (const cJSON *b = blocks ? blocks->child : NULL; b; b = b->next) {
        const cJSON *q = cJSON_GetObjectItemCaseSensitive(b, "quality");
        *orth = fmax(*orth, esg_client_num(q, "orth_max"));
        *skew = fmax(*skew, esg_client_num(q, "skew_max"));
        *folded += esg_client_num(q, "folded");
    }
}

static int cmd_solve(esg_client_t *cl, const args_t *a)
{
    if (!a->case_path || !a->out) {
        fprintf(stderr, PROG ": solve needs CASE.json and --out DIR\n");
        return 2;
    }
    double t0 = esg_rpc_now();
    cJSON *root = NULL, *report = NULL;
    esg_case_t *c = NULL;
    esg_error_t e = {0};
    int rc = 1, opened = 0, converged = 0;
    char sid[64] = "", tok[64] = "", path[PATH_MAX + 32];
    esg_rpc_fault_t f = {0};
    esg_msg_t rep;
    if (esg_case_read(a->case_path, &root, &c, &e) != ESG_OK) {
        fprintf(stderr, PROG ": %s: %s\n", a->case_path, e.msg);
        return 1;
    }
    if (esg_file_mkdirs(a->out, &e) != ESG_OK) {
        fprintf(stderr, PROG ": --out %s: cannot create the directory: %s\n", a->out, e.msg);
        goto done;
    }
    if (bind_session(cl, a, &opened, sid, tok, sizeof sid))
        goto done;
    int crc = esg_client_send_case(cl, root, a->timeout, &f);
    if (crc) {
        fail(a->case_path, &f, crc);
        goto done;
    }
    progress_t prog = {.mode = (progress_mode)progress_mode_of(a->progress, a->quiet),
                       .any_auto = case_has_auto(root)};
    esg_client_on_notify(cl, on_progress, &prog);
    cJSON *sp = cJSON_CreateObject();
    const cJSON *solver = cJSON_GetObjectItemCaseSensitive(root, "solver");
    if (solver)
        cJSON_AddItemToObject(sp, "solver", cJSON_Duplicate(solver, 1));
    cJSON_AddBoolToObject(sp, "progress", prog.mode != PROGRESS_NONE);
    int src = esg_client_call(cl, "solve", sp, a->timeout, &rep, &f);
    progress_end(&prog);
    esg_client_on_notify(cl, NULL, NULL);
    int iterations = -1;
    double t_solve = NAN;
    if (src == 0) {
        converged = cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(rep.result, "converged"));
        iterations = (int)esg_client_num(rep.result, "iterations");
        t_solve = esg_client_num(cJSON_GetObjectItemCaseSensitive(rep.result, "timing"), "job");
        esg_msg_clear(&rep);
    } else if (src != ESG_RPC_SOLVE_FAILED || !strstr(f.msg, "converge")) {
        fail("solve", &f, src);
        goto done;
    }
    /* The report and the grids, even of an unconverged solve (as esgd run). */
    cJSON *gp = cJSON_CreateObject();
    cJSON_AddStringToObject(gp, "format", "report");
    cJSON_AddStringToObject(gp, "case", c->name);
    int grc = esg_client_call(cl, "grid.get", gp, a->timeout, &rep, &f);
    if (grc) {
        fail("grid.get report", &f, grc);
        goto done;
    }
    report = cJSON_Duplicate(rep.result, 1);
    esg_msg_clear(&rep);
    char *text = report ? esg_json_print(report) : NULL;
    snprintf(path, sizeof path, "%s/report.json", a->out);
    if (!text || esg_file_write_text(path, text, &e) != ESG_OK) {
        fprintf(stderr, PROG ": %s: cannot write: %s\n", path, text ? e.msg : "out of memory");
        free(text);
        goto done;
    }
    free(text);
    for (size_t k = 0; k < c->npatch; k++)
        if (fetch_patch(cl, a, c->patch[k]))
            goto done;
    snprintf(path, sizeof path, "%s/grid.xyz", a->out);
    char meta[PATH_MAX];
    snprintf(meta, sizeof meta, "%s/grid.p3d", a->out);
    if (esg_write_plot3d(path, (const esg_patch_t *const *)c->patch, c->npatch, a->p3d, &e) ||
        esg_write_plot3d_meta(meta, "grid.xyz", a->p3d, &e) ||
        esg_write_vtk(a->out, "grid", (const esg_patch_t *const *)c->patch, c->npatch, a->vtk,
                      &e)) {
        fprintf(stderr, PROG ": writing the grids: %s\n", e.msg);
        goto done;
    }
    /* grid.cgns, connectivity from the case's shared edges (as esgd run) */
    snprintf(path, sizeof path, "%s/grid.cgns", a->out);
    if (esg_cgns_write_shared(path, (const esg_patch_t *const *)c->patch, c->npatch, c->shared,
                              c->nshared, &e) != ESG_OK) {
        fprintf(stderr, PROG ": writing the grids: %s\n", e.msg);
        goto done;
    }
    if (src) {
        fprintf(stderr, PROG ": %s: %s; wrote %s\n", a->case_path, f.msg, a->out);
        goto done;
    }
    rc = 0;
    double wall = esg_rpc_now() - t0;
    if (!a->quiet)
        fprintf(stderr, PROG ": %s: converged in %d iterations (solve %.3fs, %.3fs end to end); "
                        "wrote %s\n",
                a->case_path, iterations, t_solve, wall, a->out);
    if (a->summary) {
        double orth, skew, folded;
        summary_quality(report, &orth, &skew, &folded);
        printf("%s %s %d %.4f %.4f %.3f %.4f %.0f\n", c->name, converged ? "yes" : "no",
               iterations, t_solve, wall, orth, skew, folded);
    }
done:
    if (opened && sid[0]) {
        if (a->keep_session) {
            esg_error_t we = {0};
            if (esg_client_session_file_write(a->keep_session, sid, tok, a->server, &we) !=
                ESG_OK) {
                fprintf(stderr, PROG ": --keep-session %s: %s\n", a->keep_session, we.msg);
                rc = 1;
            }
        } else if (esg_client_call(cl, "session.close", NULL, a->timeout, &rep, &f) == 0) {
            esg_msg_clear(&rep);
        }
    }
    cJSON_Delete(report);
    cJSON_Delete(root);
    esg_case_destroy(&c);
    return rc;
}

/* ---- the other commands ---- */

static int cmd_simple(esg_client_t *cl, const args_t *a, const char *method, cJSON *params)
{
    esg_rpc_fault_t f = {0};
    esg_msg_t rep;
    int rc = esg_client_call(cl, method, params, a->timeout, &rep, &f);
    if (rc)
        return fail(method, &f, rc);
    print_json(rep.result);
    esg_msg_clear(&rep);
    return 0;
}

static int cmd_session(esg_client_t *cl, const args_t *a, const char *method, cJSON *params)
{
    if (!a->session_file) {
        cJSON_Delete(params);
        fprintf(stderr, PROG ": %s needs --session-file FILE\n", a->command);
        return 2;
    }
    int opened;
    char sid[64], tok[64];
    if (bind_session(cl, a, &opened, sid, tok, sizeof sid)) {
        cJSON_Delete(params);
        return 1;
    }
    return cmd_simple(cl, a, method, params);
}

static cJSON *get_params(const args_t *a)
{
    cJSON *p = cJSON_CreateObject();
    cJSON_AddStringToObject(p, "patch", a->patch ? a->patch : "");
    cJSON_AddBoolToObject(p, "binary", 0);
    if (a->fields) {
        cJSON *arr = cJSON_AddArrayToObject(p, "fields");
        char buf[256];
        snprintf(buf, sizeof buf, "%s", a->fields);
        for (char *save = NULL, *t = strtok_r(buf, ",", &save); t; t = strtok_r(NULL, ",", &save))
            cJSON_AddItemToArray(arr, cJSON_CreateString(t));
    }
    return p;
}

static int parse_args(int argc, char **argv, args_t *a)
{
    for (int k = 1; k < argc; k++) {
        const char *s = argv[k];
        if (!strcmp(s, "-h") || !strcmp(s, "--help")) {
            usage(stdout);
            return 1;
        }
        if (!strcmp(s, "--version")) {
            printf("esg %s (protocol %s)\n", ESG_VERSION, ESG_PROTO_NAME);
            return 1;
        }
        if (!strcmp(s, "-q") || !strcmp(s, "--quiet")) {
            a->quiet = 1;
            continue;
        }
        if (!strcmp(s, "--json")) {
            a->json = 1;
            continue;
        }
        if (!strcmp(s, "--summary")) {
            a->summary = 1;
            continue;
        }
        if (s[0] != '-') {
            if (!a->command)
                a->command = s;
            else if (!a->case_path)
                a->case_path = s;
            else {
                fprintf(stderr, PROG ": unexpected argument '%s'\n", s);
                return 2;
            }
            continue;
        }
        if (k + 1 >= argc) {
            fprintf(stderr, PROG ": %s needs a value (or unknown option; esg --help)\n", s);
            return 2;
        }
        const char *v = argv[++k];
        if (!strcmp(s, "--server")) {
            a->server = v;
        } else if (!strcmp(s, "--timeout")) {
            char *end;
            a->timeout = strtod(v, &end);
            if (end == v || *end || !(a->timeout > 0 && a->timeout <= 86400)) {
                fprintf(stderr, PROG ": --timeout must be seconds in (0, 86400]\n");
                return 2;
            }
        } else if (!strcmp(s, "--out")) {
            a->out = v;
        } else if (!strcmp(s, "--session-file")) {
            a->session_file = v;
        } else if (!strcmp(s, "--keep-session")) {
            a->keep_session = v;
        } else if (!strcmp(s, "--patch")) {
            a->patch = v;
        } else if (!strcmp(s, "--fields")) {
            a->fields = v;
        } else if (!strcmp(s, "--path")) {
            a->path = v;
        } else if (!strcmp(s, "--format")) {
            a->format = v;
        } else if (!strcmp(s, "--progress")) {
            a->progress = v;
            if (progress_mode_of(v, 0) < 0) {
                fprintf(stderr, PROG ": --progress must be auto, live, lines or none\n");
                return 2;
            }
        } else {
            fprintf(stderr, PROG ": unknown option '%s' (esg --help)\n", s);
            return 2;
        }
    }
    if (!a->command) {
        fprintf(stderr, PROG ": no command given\n");
        usage(stderr);
        return 2;
    }
    return 0;
}

/* `esg cad MODEL ...` is `esg-occt case MODEL ...`: the esg-occt beside
   this program (the build's bin/, or the install's), else the one on PATH. */
static int cad_main(int argc, char **argv)
{
    char self[PATH_MAX], occt[PATH_MAX + 16];
    ssize_t n = readlink("/proc/self/exe", self, sizeof self - 1);
    const char *prog = "esg-occt";
    if (n > 0) {
        self[n] = 0;
        char *slash = strrchr(self, '/');
        if (slash) {
            *slash = 0;
            snprintf(occt, sizeof occt, "%s/esg-occt", self);
            if (access(occt, X_OK) == 0)
                prog = occt;
        }
    }
    char **av = calloc((size_t)argc + 2, sizeof *av);
    if (!av)
        return 1;
    av[0] = (char *)prog;
    av[1] = (char *)"case";
    for (int k = 1; k < argc; k++)
        av[k + 1] = argv[k];
    if (strchr(prog, '/'))
        execv(prog, av);
    else
        execvp(prog, av);
    fprintf(stderr, PROG ": cad: cannot run %s: %s (build it with make, or install it)\n", prog,
            strerror(errno));
    free(av);
    return 1;
}

int main(int argc, char **argv)
{
    /* Pictures are drawn locally from an output folder. */
    if (argc >= 2 && strcmp(argv[1], "plot") == 0)
        return esg_plot_main(argc - 1, argv + 1);
    if (argc >= 2 && strcmp(argv[1], "cad") == 0)
        return cad_main(argc - 1, argv + 1);
    args_t a = {.server = DEFAULT_SERVER, .timeout = 60, .p3d = ESG_P3D_BINARY};
    int pr = parse_args(argc, argv, &a);
    if (pr)
        return pr == 1 ? 0 : 2;
    const char *cmd = a.command;
    static const char *const known[] = {"hello", "status", "stats", "solve", "get", "export",
                                        NULL};
    int ok = 0;
    for (size_t k = 0; known[k]; k++)
        ok |= strcmp(cmd, known[k]) == 0;
    if (!ok) {
        fprintf(stderr, PROG ": unknown command '%s' (esg --help)\n", cmd);
        return 2;
    }
    if (!strcmp(cmd, "solve") && a.format && esg_grid_format_parse(a.format, &a.p3d, &a.vtk)) {
        fprintf(stderr, PROG ": solve --format must be ascii, binary or zlib\n");
        return 2;
    }
    if (!strcmp(cmd, "export") && (!a.format || !a.path)) {
        fprintf(stderr, PROG ": export needs --format F and --path REL\n");
        return 2;
    }
    if (!strcmp(cmd, "get") && !a.patch) {
        fprintf(stderr, PROG ": get needs --patch NAME\n");
        return 2;
    }
    esg_rpc_fault_t f = {0};
    esg_client_t *cl = esg_client_connect(a.server, PROG, a.timeout, &f);
    if (!cl) {
        fprintf(stderr, PROG ": %s: %s\n", a.server, f.msg);
        return 1;
    }
    int rc;
    if (!strcmp(cmd, "hello")) {
        print_json(esg_client_hello(cl));
        rc = 0;
    } else if (!strcmp(cmd, "status")) {
        rc = a.session_file ? cmd_session(cl, &a, "status", NULL) : cmd_simple(cl, &a, "status", NULL);
    } else if (!strcmp(cmd, "stats")) {
        rc = cmd_simple(cl, &a, "stats", NULL);
    } else if (!strcmp(cmd, "solve")) {
        rc = cmd_solve(cl, &a);
    } else if (!strcmp(cmd, "get")) {
        rc = cmd_session(cl, &a, "grid.get", get_params(&a));
    } else {
        cJSON *p = cJSON_CreateObject();
        cJSON_AddStringToObject(p, "format", a.format);
        cJSON_AddStringToObject(p, "path", a.path);
        rc = cmd_session(cl, &a, "export", p);
    }
    esg_client_destroy(&cl);
    return rc;
}
