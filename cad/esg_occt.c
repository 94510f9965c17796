/* esg_occt.c: bin/esg-occt, the OpenCASCADE geometry engine. It reads a
   .step/.stp, .iges/.igs or .brep model (occt_model.h, the C++ boundary),
   optionally sews it, and
     list   prints its faces, edges and vertices with their ids (JSON),
     case   writes a case file from its topology (cad_case.h),
     serve  serves its faces' surfaces to a daemon session as remote or
            lattice surfaces (client/lib/esg_engine_serve.h), named F<id>,
     check  projects a solved grid's nodes onto the model's faces with
            OCCT's own projection and prints the largest distance. */
#include "cad_case.h"
#include "occt_model.h"

#include "esg_json.h"
#include "esg_rpc.h"
#include "esg_surface.h"
#include "lib/esg_engine_serve.h"

#include <errno.h>
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define PROG "esg-occt"
#define DEFAULT_SERVER "tcp://127.0.0.1:5570"
#define DEFAULT_SEW 1e-6

static volatile sig_atomic_t stop_signal;

/* LeakSanitizer (the SAN=1 build) reads this: OpenCASCADE's toolkits keep
   allocations (its memory manager's pools, the STEP/IGES readers' static
   editors and protocols) for the life of the process; they are not ours.
   Memory ESG allocates itself is still checked. Unused otherwise. */
const char *__lsan_default_suppressions(void);
const char *__lsan_default_suppressions(void)
{
    return "leak:libTKernel.so\nleak:libTKXSBase.so\nleak:libTKSTEP\nleak:libTKIGES.so\n"
           "leak:libTKShHealing.so\nleak:libTKBRep.so\nleak:libTKTopAlgo.so\n";
}

const char *__lsan_default_options(void);
const char *__lsan_default_options(void)
{
    return "print_suppressions=0";
}

static void on_signal(int sig)
{
    stop_signal = sig;
}

static void usage(FILE *fp)
{
    fprintf(fp,
            "usage: esg-occt COMMAND MODEL [options]\n"
            "  MODEL is a .step/.stp, .iges/.igs or .brep file. Faces, edges and vertices\n"
            "  are numbered F1.., E1.., V1.. (OpenCASCADE's order after sewing).\n"
            "commands:\n"
            "  list MODEL             faces (type, domain, orientation, wires, edges), edges\n"
            "                         (vertices, faces, kink angle), vertices, sewing: JSON\n"
            "  case MODEL [-o CASE.json] [--map FILE] [--faces F1,F3,...]\n"
            "       [--spacing H | --dims IxJ] [--control auto] [--joins lines|intersect|none]\n"
            "       [--no-periodic] [--no-collapsed] [--tangent DEG] [--flip F2,...] [--name NAME]\n"
            "                         a case file: one patch per four-sided face, shared\n"
            "                         edges from the B-rep adjacency (stdout without -o);\n"
            "                         the map (skipped faces with reasons, joins) to --map;\n"
            "                         --flip runs those faces' i index against u; periodic\n"
            "                         seams are O-grids and poles collapsed sides unless --no-...\n"
            "  serve MODEL [--server EP] [--as remote|lattice] [--case CASE.json | --faces ...]\n"
            "       [--session ID --token T] [--session-file FILE] [--lattice NUxNV]\n"
            "       [--chunk-rows N] [--transport binary|json] [--exit-after S]\n"
            "                         serve the faces' surfaces (named F<id>) to a session\n"
            "  check MODEL DIR [--tol T]   project every node of DIR/report.json onto its\n"
            "                         face (patch F<id>) with OCCT; exit 1 beyond T (1e-12)\n"
            "common options:\n"
            "  --sew TOL              sewing tolerance (default 1e-6); 0: no sewing\n"
            "  --timeout S            serve: seconds to wait for each daemon reply (30)\n"
            "  --quiet, -q            no log lines\n"
            "  --help, -h             this text\n");
}

/* ---- faces as esg surfaces (for serve) ---- */

typedef struct {
    const occt_model_t *m;
    int face;
} face_ctx_t;

static esg_status face_eval(void *ctx, size_t n, const double *uv, double *out, esg_error_t *err)
{
    face_ctx_t *fc = ctx;
    char msg[OCCT_MSG];
    if (occt_face_eval(fc->m, fc->face, n, uv, out, msg))
        return esg_error_set(err, ESG_EEVAL, "%s", msg);
    return ESG_OK;
}

static const esg_surface_ops_t face_ops = {face_eval, free};

/* "F1,F3" or "1,3" -> ids; returns the count or -1. */
static int parse_faces(const char *v, int *ids, int cap)
{
    int n = 0;
    const char *p = v;
    while (*p) {
        if (*p == 'F' || *p == 'f')
            p++;
        char *end;
        long x = strtol(p, &end, 10);
        if (end == p || x < 1 || x > 1000000 || n >= cap)
            return -1;
        ids[n++] = (int)x;
        p = end;
        if (*p == ',')
            p++;
        else if (*p)
            return -1;
    }
    return n;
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

static int print_json(FILE *fp, const cJSON *o)
{
    char *t = esg_json_print(o);
    int bad = !t || fprintf(fp, "%s\n", t) < 0;
    free(t);
    return bad ? -1 : 0;
}

static int write_json(const char *path, const cJSON *o)
{
    FILE *fp = fopen(path, "w");
    if (!fp)
        return -1;
    int bad = print_json(fp, o);
    bad |= fclose(fp) != 0;
    return bad ? -1 : 0;
}

/* ---- list ---- */

static int cmd_list(const occt_model_t *m)
{
    char err[OCCT_MSG];
    cJSON *o = cJSON_CreateObject();
    cJSON_AddStringToObject(o, "model", occt_model_path(m));
    cJSON_AddStringToObject(o, "format", occt_model_format(m));
    occt_sew_info_t sw;
    occt_model_sew_info(m, &sw);
    cJSON *sj = cJSON_AddObjectToObject(o, "sewing");
    cJSON_AddBoolToObject(sj, "sewn", sw.sewn);
    esg_json_add_number(sj, "tolerance", sw.tolerance);
    cJSON_AddNumberToObject(sj, "free_edges_before", sw.free_before);
    cJSON_AddNumberToObject(sj, "free_edges_after", sw.free_after);
    cJSON_AddNumberToObject(sj, "shared_edges", sw.shared_after);
    cJSON_AddNumberToObject(sj, "multiple_edges", sw.multiple);
    cJSON_AddNumberToObject(sj, "degenerated", sw.degenerated);
    cJSON *fa = cJSON_AddArrayToObject(o, "faces");
    int rc = 0;
    for (int f = 1; f <= occt_model_nfaces(m) && !rc; f++) {
        occt_face_info_t fi;
        occt_wire_edge_t w[256];
        size_t nw = 0;
        if (occt_face_info(m, f, &fi, err) || occt_face_wire(m, f, 256, w, &nw, err)) {
            fprintf(stderr, PROG ": %s\n", err);
            rc = 1;
            break;
        }
        cJSON *x = cJSON_CreateObject();
        char id[16];
        snprintf(id, sizeof id, "F%d", f);
        cJSON_AddStringToObject(x, "id", id);
        cJSON_AddStringToObject(x, "type", fi.type);
        cJSON_AddItemToObject(x, "domain", esg_json_array(fi.dom, 4));
        cJSON_AddBoolToObject(x, "reversed", fi.reversed);
        cJSON_AddBoolToObject(x, "uperiodic", fi.uperiodic);
        cJSON_AddBoolToObject(x, "vperiodic", fi.vperiodic);
        cJSON_AddNumberToObject(x, "wires", fi.nwires);
        esg_json_add_number(x, "area", fi.area);
        cJSON *el = cJSON_AddArrayToObject(x, "outer_wire");
        for (size_t k = 0; k < nw; k++) {
            char en[24];
            snprintf(en, sizeof en, "%sE%d%s", w[k].forward ? "+" : "-", w[k].edge,
                     w[k].degenerate ? "(collapsed)" : w[k].seam ? "(seam)" : "");
            cJSON_AddItemToArray(el, cJSON_CreateString(en));
        }
        cJSON_AddItemToArray(fa, x);
    }
    cJSON *ea = cJSON_AddArrayToObject(o, "edges");
    for (int e = 1; e <= occt_model_nedges(m) && !rc; e++) {
        occt_edge_info_t ei;
        if (occt_edge_info(m, e, &ei, err)) {
            fprintf(stderr, PROG ": %s\n", err);
            rc = 1;
            break;
        }
        cJSON *x = cJSON_CreateObject();
        char id[16];
        snprintf(id, sizeof id, "E%d", e);
        cJSON_AddStringToObject(x, "id", id);
        cJSON *vs = cJSON_AddArrayToObject(x, "vertices");
        for (int q = 0; q < 2; q++) {
            snprintf(id, sizeof id, "V%d", q ? ei.v1 : ei.v0);
            cJSON_AddItemToArray(vs, cJSON_CreateString(id));
        }
        cJSON *fs = cJSON_AddArrayToObject(x, "faces");
        for (int q = 0; q < ei.nfaces && q < 2; q++) {
            snprintf(id, sizeof id, "F%d", ei.faces[q]);
            cJSON_AddItemToArray(fs, cJSON_CreateString(id));
        }
        double r[2] = {ei.t0, ei.t1};
        cJSON_AddItemToObject(x, "range", esg_json_array(r, 2));
        if (ei.degenerate)
            cJSON_AddBoolToObject(x, "collapsed", 1);
        if (ei.kink >= 0)
            esg_json_add_number(x, "kink", ei.kink);
        cJSON_AddItemToArray(ea, x);
    }
    cJSON *va = cJSON_AddArrayToObject(o, "vertices");
    for (int v = 1; v <= occt_model_nvertices(m) && !rc; v++) {
        double p[3];
        if (occt_vertex_point(m, v, p, err)) {
            fprintf(stderr, PROG ": %s\n", err);
            rc = 1;
            break;
        }
        cJSON *x = cJSON_CreateObject();
        char id[16];
        snprintf(id, sizeof id, "V%d", v);
        cJSON_AddStringToObject(x, "id", id);
        cJSON_AddItemToObject(x, "xyz", esg_json_array(p, 3));
        cJSON_AddItemToArray(va, x);
    }
    if (!rc && print_json(stdout, o))
        rc = 1;
    cJSON_Delete(o);
    return rc;
}

/* ---- check ---- */

static cJSON *read_json_file(const char *path)
{
    FILE *fp = fopen(path, "rb");
    if (!fp)
        return NULL;
    size_t cap = 1 << 20, len = 0;
    char *buf = malloc(cap);
    while (buf) {
        if (len == cap) {
            char *nb = cap < ((size_t)1 << 30) ? realloc(buf, 2 * cap) : NULL;
            if (!nb) {
                free(buf);
                buf = NULL;
                break;
            }
            buf = nb;
            cap *= 2;
        }
        size_t got = fread(buf + len, 1, cap - len, fp);
        len += got;
        if (got == 0)
            break;
    }
    fclose(fp);
    if (!buf)
        return NULL;
    esg_error_t e = {0};
    cJSON *o = esg_json_parse(buf, len, &e);
    free(buf);
    return o;
}

static int cmd_check(const occt_model_t *m, const char *dir, double tol)
{
    char path[4096];
    snprintf(path, sizeof path, "%s/report.json", dir);
    cJSON *rep = read_json_file(path);
    if (!rep) {
        fprintf(stderr, PROG ": %s: cannot read or parse\n", path);
        return 1;
    }
    const cJSON *blocks = cJSON_GetObjectItemCaseSensitive(rep, "blocks");
    double worst = 0;
    int rc = 0, nb = 0;
    size_t nodes = 0;
    for (const cJSON *b = blocks ? blocks->child : NULL; b && !rc; b = b->next) {
        const cJSON *nm = cJSON_GetObjectItemCaseSensitive(b, "name");
        const cJSON *xyz = cJSON_GetObjectItemCaseSensitive(b, "xyz");
        int face = 0;
        if (!cJSON_IsString(nm) || sscanf(nm->valuestring, "F%d", &face) != 1 ||
            !cJSON_IsArray(xyz)) {
            fprintf(stderr, PROG ": %s: block without a face name F<id> or xyz\n", path);
            rc = 1;
            break;
        }
        size_t n = (size_t)cJSON_GetArraySize(xyz) / 3;
        double *p = malloc(3 * n * sizeof *p), *d = malloc(n * sizeof *d),
               *uv = malloc(2 * n * sizeof *uv);
        size_t k = 0;
        for (const cJSON *x = xyz->child; x && p && k < 3 * n; x = x->next)
            p[k++] = x->valuedouble;
        char err[OCCT_MSG];
        double bw = 0;
        if (!p || !d || !uv) {
            fprintf(stderr, PROG ": out of memory\n");
            rc = 1;
        } else if (occt_face_project(m, face, n, p, d, uv, err)) {
            fprintf(stderr, PROG ": %s\n", err);
            rc = 1;
        } else {
            for (k = 0; k < n; k++)
                bw = fmax(bw, d[k]);
            printf("%s: %zu nodes, largest distance to face F%d: %.3g\n", nm->valuestring, n, face,
                   bw);
            worst = fmax(worst, bw);
            nodes += n;
            nb++;
        }
        free(p);
        free(d);
        free(uv);
    }
    cJSON_Delete(rep);
    if (rc)
        return rc;
    printf("all: %d blocks, %zu nodes, largest distance %.3g (tolerance %.3g)\n", nb, nodes, worst,
           tol);
    return worst <= tol ? 0 : 1;
}

/* ---- main ---- */

int main(int argc, char **argv)
{
    if (argc >= 2 && (!strcmp(argv[1], "-h") || !strcmp(argv[1], "--help"))) {
        usage(stdout);
        return 0;
    }
    if (argc >= 2 && !strcmp(argv[1], "--version")) {
        printf("esg-occt %s (protocol %s)\n", ESG_VERSION, ESG_PROTO_NAME);
        return 0;
    }
    if (argc < 3) {
        usage(stderr);
        return 2;
    }
    const char *cmd = argv[1], *model = argv[2], *dir = NULL;
    if (strcmp(cmd, "list") && strcmp(cmd, "case") && strcmp(cmd, "serve") &&
        strcmp(cmd, "check")) {
        fprintf(stderr, PROG ": unknown command '%s' (esg-occt --help)\n", cmd);
        return 2;
    }
    double sew = DEFAULT_SEW, tol = 1e-12;
    const char *out = NULL, *map = NULL, *case_path = NULL;
    int faces[4096], nfaces = -1, flips[4096], nflips = 0;
    cad_case_opts_t co;
    cad_case_opts_default(&co);
    esg_engine_opts_t eo;
    esg_engine_opts_default(&eo, PROG, DEFAULT_SERVER);
    for (int k = 3; k < argc; k++) {
        const char *a = argv[k];
        if (!strcmp(a, "-h") || !strcmp(a, "--help")) {
            usage(stdout);
            return 0;
        }
        if (!strcmp(a, "-q") || !strcmp(a, "--quiet")) {
            eo.quiet = 1;
            continue;
        }
        if (!strcmp(a, "--periodic") || !strcmp(a, "--no-periodic")) {
            co.periodic = a[2] != 'n';
            continue;
        }
        if (!strcmp(a, "--collapsed") || !strcmp(a, "--no-collapsed")) {
            co.collapsed = a[2] != 'n';
            continue;
        }
        if (a[0] != '-' && !strcmp(cmd, "check") && !dir) {
            dir = a;
            continue;
        }
        if (k + 1 >= argc || a[0] != '-') {
            fprintf(stderr, PROG ": %s: unknown argument, or an option without its value "
                    "(esg-occt --help)\n", a);
            return 2;
        }
        const char *v = argv[++k];
        char *end = NULL;
        int bad = 0;
        if (!strcmp(a, "--sew")) {
            sew = strtod(v, &end);
            bad = end == v || *end || !(sew >= 0 && sew < 1e6);
        } else if (!strcmp(a, "-o") || !strcmp(a, "--out"))
            out = v;
        else if (!strcmp(a, "--map"))
            map = v;
        else if (!strcmp(a, "--faces"))
            bad = (nfaces = parse_faces(v, faces, 4096)) <= 0;
        else if (!strcmp(a, "--flip"))
            bad = (nflips = parse_faces(v, flips, 4096)) <= 0;
        else if (!strcmp(a, "--spacing")) {
            co.spacing = strtod(v, &end);
            bad = end == v || *end || !(co.spacing > 0 && isfinite(co.spacing));
        } else if (!strcmp(a, "--dims"))
            bad = sscanf(v, "%dx%d", &co.dims[0], &co.dims[1]) != 2 || co.dims[0] < 3 ||
                  co.dims[1] < 3 || co.dims[0] > 4096 || co.dims[1] > 4096;
        else if (!strcmp(a, "--control"))
            bad = strcmp(v, "auto") && strcmp(v, "none"), co.control_auto = !strcmp(v, "auto");
        else if (!strcmp(a, "--joins")) {
            bad = strcmp(v, "intersect") && strcmp(v, "lines") && strcmp(v, "none");
            co.joins = !strcmp(v, "intersect") ? CAD_JOINS_INTERSECT
                       : !strcmp(v, "none")    ? CAD_JOINS_NONE
                                               : CAD_JOINS_LINES;
        } else if (!strcmp(a, "--tangent")) {
            co.tangent_deg = strtod(v, &end);
            bad = end == v || *end || !(co.tangent_deg >= 0 && co.tangent_deg < 90);
        } else if (!strcmp(a, "--name"))
            co.name = v;
        else if (!strcmp(a, "--tol")) {
            tol = strtod(v, &end);
            bad = end == v || *end || !(tol > 0);
        } else if (!strcmp(a, "--server"))
            eo.server = v;
        else if (!strcmp(a, "--as")) {
            bad = strcmp(v, "remote") && strcmp(v, "lattice");
            eo.lattice = !strcmp(v, "lattice");
        } else if (!strcmp(a, "--case"))
            case_path = v;
        else if (!strcmp(a, "--session"))
            eo.session = v;
        else if (!strcmp(a, "--token"))
            eo.token = v;
        else if (!strcmp(a, "--session-file"))
            eo.session_file = v;
        else if (!strcmp(a, "--lattice"))
            bad = sscanf(v, "%zux%zu", &eo.nu, &eo.nv) != 2 || eo.nu < 2 || eo.nv < 2 ||
                  eo.nu > 100000 || eo.nv > 100000;
        else if (!strcmp(a, "--chunk-rows"))
            bad = sscanf(v, "%zu", &eo.chunk_rows) != 1 || eo.chunk_rows < 1;
        else if (!strcmp(a, "--transport")) {
            bad = strcmp(v, "binary") && strcmp(v, "json");
            eo.transport = v;
        } else if (!strcmp(a, "--timeout"))
            bad = parse_seconds(v, &eo.timeout);
        else if (!strcmp(a, "--exit-after"))
            bad = parse_seconds(v, &eo.exit_after);
        else {
            fprintf(stderr, PROG ": unknown option '%s' (esg-occt --help)\n", a);
            return 2;
        }
        if (bad) {
            fprintf(stderr, PROG ": bad value for %s: '%s'\n", a, v);
            return 2;
        }
    }
    if (!!eo.session != !!eo.token) {
        fprintf(stderr, PROG ": --session and --token go together\n");
        return 2;
    }
    if (!strcmp(cmd, "check") && !dir) {
        fprintf(stderr, PROG ": check needs MODEL and DIR\n");
        return 2;
    }
    if (co.spacing > 0 && co.dims[0] > 0) {
        fprintf(stderr, PROG ": --spacing and --dims exclude each other\n");
        return 2;
    }

    char err[OCCT_MSG];
    occt_model_t *m = occt_model_open(model, sew, err);
    if (!m) {
        fprintf(stderr, PROG ": %s\n", err);
        return 1;
    }
    int rc = 1;
    if (!strcmp(cmd, "list")) {
        rc = cmd_list(m);
    } else if (!strcmp(cmd, "check")) {
        rc = cmd_check(m, dir, tol);
    } else if (!strcmp(cmd, "case")) {
        cJSON *cs = NULL, *mp = NULL;
        co.faces = nfaces > 0 ? faces : NULL;
        co.nfaces = nfaces > 0 ? (size_t)nfaces : 0;
        co.flip = flips;
        co.nflip = (size_t)nflips;
        if (cad_case_build(m, &co, &cs, &mp, err)) {
            fprintf(stderr, PROG ": %s\n", err);
        } else if (out ? write_json(out, cs) : print_json(stdout, cs)) {
            fprintf(stderr, PROG ": %s: cannot write: %s\n", out ? out : "stdout", strerror(errno));
        } else if (map && write_json(map, mp)) {
            fprintf(stderr, PROG ": --map %s: cannot write: %s\n", map, strerror(errno));
        } else {
            rc = 0;
            if (!eo.quiet) {
                const cJSON *sk = cJSON_GetObjectItemCaseSensitive(mp, "skipped");
                const cJSON *jo = cJSON_GetObjectItemCaseSensitive(mp, "joins");
                fprintf(stderr, PROG ": %s: %d of %d faces gridded, %d skipped\n", model,
                        (int)cJSON_GetObjectItemCaseSensitive(mp, "faces_gridded")->valuedouble,
                        (int)cJSON_GetObjectItemCaseSensitive(mp, "faces_selected")->valuedouble, cJSON_GetArraySize(sk));
                for (const cJSON *x = sk ? sk->child : NULL; x; x = x->next)
                    fprintf(stderr, PROG ":   skipped %s (%s): %s\n",
                            cJSON_GetObjectItemCaseSensitive(x, "face")->valuestring,
                            cJSON_GetObjectItemCaseSensitive(x, "type")->valuestring,
                            cJSON_GetObjectItemCaseSensitive(x, "reason")->valuestring);
                for (const cJSON *x = jo ? jo->child : NULL; x; x = x->next) {
                    const cJSON *rs = cJSON_GetObjectItemCaseSensitive(x, "reason");
                    fprintf(stderr, PROG ":   join %s - %s (%s, %s, kink %.3g deg): %s%s\n",
                            cJSON_GetObjectItemCaseSensitive(x, "a")->valuestring,
                            cJSON_GetObjectItemCaseSensitive(x, "b")->valuestring,
                            cJSON_GetObjectItemCaseSensitive(x, "edges")->valuestring,
                            cJSON_GetObjectItemCaseSensitive(x, "class")->valuestring,
                            cJSON_GetObjectItemCaseSensitive(x, "kink")->valuedouble,
                            rs ? "not shared: " : "shared",
                            rs ? rs->valuestring : "");
                }
            }
        }
        cJSON_Delete(cs);
        cJSON_Delete(mp);
    } else { /* serve */
        struct sigaction sa;
        memset(&sa, 0, sizeof sa);
        sa.sa_handler = on_signal;
        sigemptyset(&sa.sa_mask);
        sigaction(SIGINT, &sa, NULL);
        sigaction(SIGTERM, &sa, NULL);
        if (case_path) {
            cJSON *c = read_json_file(case_path);
            const cJSON *ss = c ? cJSON_GetObjectItemCaseSensitive(c, "surfaces") : NULL;
            nfaces = 0;
            for (const cJSON *s = ss ? ss->child : NULL; s && nfaces < 4096; s = s->next) {
                const cJSON *nm = cJSON_GetObjectItemCaseSensitive(s, "name");
                int id;
                if (cJSON_IsString(nm) && sscanf(nm->valuestring, "F%d", &id) == 1)
                    faces[nfaces++] = id;
            }
            cJSON_Delete(c);
            if (nfaces == 0) {
                fprintf(stderr, PROG ": --case %s: no surface named F<id> in it\n", case_path);
                occt_model_destroy(&m);
                return 1;
            }
        }
        int nf = nfaces > 0 ? nfaces : occt_model_nfaces(m);
        esg_surface_t **surf = calloc((size_t)nf, sizeof *surf);
        int n = 0;
        for (int k = 0; surf && k < nf; k++) {
            int id = nfaces > 0 ? faces[k] : k + 1;
            occt_face_info_t fi;
            if (occt_face_info(m, id, &fi, err)) {
                fprintf(stderr, PROG ": %s\n", err);
                break;
            }
            face_ctx_t *fc = malloc(sizeof *fc);
            if (!fc)
                break;
            fc->m = m;
            fc->face = id;
            char name[16];
            snprintf(name, sizeof name, "F%d", id);
            esg_error_t e = {0};
            double dom[4];
            cad_served_domain(&fi, dom);
            surf[n] = esg_surface_new(name, &face_ops, fc, dom, &e);
            if (!surf[n]) {
                fprintf(stderr, PROG ": face F%d: %s\n", id, e.msg);
                break;
            }
            n++;
        }
        if (n == nf)
            rc = esg_engine_serve(surf, (size_t)n, &eo, &stop_signal);
        for (int k = 0; k < n; k++)
            esg_surface_destroy(&surf[k]);
        free(surf);
    }
    occt_model_destroy(&m);
    return rc;
}
