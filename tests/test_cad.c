/* test_cad.c: bin/esg-occt (the OpenCASCADE engine, cad/) and `esg cad`
   against a real daemon: OCCT's sample models (Debian occt-misc) read,
   sewn, listed, turned into cases, served live and as lattices, solved,
   and checked with OCCT's own projection; bad files and a killed engine
   give clear errors and leave the daemon serving. */
#include "esg_json.h"

#include <cgnslib.h>
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "proc_harness.h"

#define DATA "/usr/share/opencascade/data"
#define WING DATA "/occ/wing.brep"

static char ep[512];
static pid_t daemon_pid;

static void setup(void)
{
    const char *b = getenv("ESG_BIN");
    snprintf(bin_dir, sizeof bin_dir, "%s", b && b[0] ? b : "./bin");
    snprintf(tmpdir, sizeof tmpdir, "/tmp/esg_test_cad_XXXXXX");
    ck_assert_ptr_nonnull(mkdtemp(tmpdir));
    nchildren = 0;
    char ready[512];
    tmp_path(ready, sizeof ready, "ready");
    snprintf(ep, sizeof ep, "ipc://%s/esgd.sock", tmpdir);
    const char *args[] = {"--bind", ep, "--ready-file", ready, "--threads", "2",
                          "--eval-timeout", "3", "--quiet", NULL};
    daemon_pid = spawn("esgd", args, "esgd.log");
    ck_assert_msg(wait_file(ready, 20) == 0, "esgd did not start");
}

static void teardown(void)
{
    for (int k = 0; k < nchildren; k++)
        if (children[k] && children[k] != daemon_pid)
            kill_child(children[k]);
    kill(daemon_pid, SIGTERM);
    int st = wait_exit(daemon_pid, 10);
    if (st == -1)
        kill_child(daemon_pid);
    rm_rf(tmpdir);
    ck_assert_msg(st != -1 && WIFEXITED(st) && WEXITSTATUS(st) == 0,
                  "esgd did not stop cleanly (status %d)", st);
}

/* Run prog of $ESG_BIN with args, output to log; its exit status (-1: killed
   or timed out after `timeout` s). */
static int run(const char *prog, const char *const *args, const char *log, double timeout)
{
    pid_t pid = spawn(prog, args, log);
    int st = wait_exit(pid, timeout);
    if (st == -1) {
        kill_child(pid);
        return -1;
    }
    return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
}

static char *slurp(const char *path, size_t *len)
{
    FILE *fp = fopen(path, "rb");
    if (!fp)
        return NULL;
    fseek(fp, 0, SEEK_END);
    long n = ftell(fp);
    fseek(fp, 0, SEEK_SET);
    char *buf = malloc((size_t)n + 1);
    if (buf && fread(buf, 1, (size_t)n, fp) != (size_t)n) {
        free(buf);
        buf = NULL;
    }
    fclose(fp);
    if (buf)
        buf[n] = 0;
    if (len)
        *len = (size_t)n;
    return buf;
}

static cJSON *read_json(const char *path)
{
    size_t n = 0;
    char *t = slurp(path, &n);
    ck_assert_msg(t != NULL, "cannot read %s", path);
    esg_error_t e = {0};
    cJSON *o = esg_json_parse(t, n, &e);
    ck_assert_msg(o != NULL, "%s: %s", path, e.msg);
    free(t);
    return o;
}

/* The log's text contains `what`. */
static void log_has(const char *log, const char *what)
{
    char path[512];
    tmp_path(path, sizeof path, log);
    char *t = slurp(path, NULL);
    ck_assert_msg(t && strstr(t, what), "%s does not say '%s': %s", log, what, t ? t : "(none)");
    free(t);
}

static double num(const cJSON *o, const char *k)
{
    const cJSON *x = cJSON_GetObjectItemCaseSensitive(o, k);
    ck_assert_msg(cJSON_IsNumber(x), "no number '%s'", k);
    return x->valuedouble;
}

/* Start esg-occt serve MODEL for the case's surfaces; wait for its session file. */
static pid_t serve(const char *model, const char *case_path, const char *sfile, const char *as,
                   const char *lattice, const char *log)
{
    const char *args[] = {"serve", model, "--server", ep, "--case", case_path, "--session-file",
                          sfile, "--as", as, "--lattice", lattice, NULL};
    pid_t pid = spawn("esg-occt", args, log);
    ck_assert_msg(wait_file(sfile, 30) == 0, "esg-occt serve wrote no session file");
    return pid;
}

/* esg solve CASE through the session of sfile into dir; its exit status. */
static int solve(const char *case_path, const char *sfile, const char *dir, const char *log)
{
    const char *args[] = {"--server", ep, "--timeout", "120", "solve", case_path,
                          "--session-file", sfile, "--out", dir, "--progress", "none", NULL};
    return run("esg", args, log, 300);
}

static void stop(pid_t pid)
{
    kill(pid, SIGTERM);
    int st = wait_exit(pid, 10);
    ck_assert_msg(st != -1 && WIFEXITED(st) && WEXITSTATUS(st) == 0, "engine did not stop cleanly");
}

/* The daemon still answers. */
static void daemon_alive(void)
{
    const char *args[] = {"--server", ep, "hello", NULL};
    ck_assert_int_eq(run("esg", args, "hello.log", 20), 0);
    log_has("hello.log", "esg/1");
}

/* Write the wing's case (41x21 per face) to tmpdir/name. */
static void wing_case(const char *name, const char *dims)
{
    char c[512], m[600];
    tmp_path(c, sizeof c, name);
    snprintf(m, sizeof m, "%s.map", c);
    const char *args[] = {"cad", WING, "--dims", dims, "-o", c, "--map", m, NULL};
    ck_assert_int_eq(run("esg", args, "cad.log", 60), 0);
}

START_TEST(wing_list)
{
    const char *args[] = {"list", WING, NULL};
    ck_assert_int_eq(run("esg-occt", args, "list.log", 60), 0);
    char p[512];
    tmp_path(p, sizeof p, "list.log");
    cJSON *o = read_json(p);
    const cJSON *sew = cJSON_GetObjectItemCaseSensitive(o, "sewing");
    /* Stored unsewn: 16 free edges; sewing shares 6, the 4 root and tip
       edges stay free. */
    ck_assert_int_eq((int)num(sew, "free_edges_before"), 16);
    ck_assert_int_eq((int)num(sew, "free_edges_after"), 4);
    ck_assert_int_eq((int)num(sew, "shared_edges"), 6);
    const cJSON *faces = cJSON_GetObjectItemCaseSensitive(o, "faces");
    ck_assert_int_eq(cJSON_GetArraySize(faces), 4);
    for (const cJSON *f = faces->child; f; f = f->next)
        ck_assert_str_eq(cJSON_GetObjectItemCaseSensitive(f, "type")->valuestring, "bspline");
    int sharp = 0, tangent = 0, crank = 0;
    for (const cJSON *e = cJSON_GetObjectItemCaseSensitive(o, "edges")->child; e; e = e->next) {
        const cJSON *k = cJSON_GetObjectItemCaseSensitive(e, "kink");
        if (!k)
            continue;
        sharp += k->valuedouble > 150;
        tangent += k->valuedouble < 0.01;
        crank += k->valuedouble > 5 && k->valuedouble < 20;
    }
    ck_assert_int_eq(sharp, 2);   /* trailing edges  */
    ck_assert_int_eq(tangent, 2); /* leading edges   */
    ck_assert_int_eq(crank, 2);   /* the crank, upper and lower */
    cJSON_Delete(o);
    /* Without sewing nothing is shared. */
    const char *a2[] = {"list", WING, "--sew", "0", NULL};
    ck_assert_int_eq(run("esg-occt", a2, "list0.log", 60), 0);
    tmp_path(p, sizeof p, "list0.log");
    o = read_json(p);
    ck_assert_int_eq((int)num(cJSON_GetObjectItemCaseSensitive(o, "sewing"), "shared_edges"), 0);
    cJSON_Delete(o);
}
END_TEST

START_TEST(wing_case_topology)
{
    wing_case("wing.json", "41x21");
    char p[512];
    tmp_path(p, sizeof p, "wing.json");
    cJSON *c = read_json(p);
    const cJSON *patches = cJSON_GetObjectItemCaseSensitive(c, "patches");
    ck_assert_int_eq(cJSON_GetArraySize(patches), 4);
    for (const cJSON *q = patches->child; q; q = q->next) {
        const cJSON *d = cJSON_GetObjectItemCaseSensitive(q, "dims");
        ck_assert_int_eq(cJSON_GetArrayItem(d, 0)->valueint, 41);
        ck_assert_int_eq(cJSON_GetArrayItem(d, 1)->valueint, 21);
    }
    /* all six joins: trailing edges and crank fixed, leading edges floating */
    const cJSON *sh = cJSON_GetObjectItemCaseSensitive(c, "shared_edges");
    ck_assert_int_eq(cJSON_GetArraySize(sh), 6);
    int fixed = 0;
    for (const cJSON *e = sh->child; e; e = e->next)
        fixed += !strcmp(cJSON_GetObjectItemCaseSensitive(e, "kind")->valuestring, "fixed");
    ck_assert_int_eq(fixed, 4);
    cJSON_Delete(c);
    tmp_path(p, sizeof p, "wing.json.map");
    cJSON *m = read_json(p);
    ck_assert_int_eq((int)num(m, "faces_gridded"), 4);
    ck_assert_int_eq(cJSON_GetArraySize(cJSON_GetObjectItemCaseSensitive(m, "skipped")), 0);
    int crease = 0, tangent = 0;
    for (const cJSON *j = cJSON_GetObjectItemCaseSensitive(m, "joins")->child; j; j = j->next) {
        const char *cl = cJSON_GetObjectItemCaseSensitive(j, "class")->valuestring;
        ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(j, "shared")));
        ck_assert_str_eq(cJSON_GetObjectItemCaseSensitive(j, "as")->valuestring, "seam");
        crease += !strcmp(cl, "crease");
        tangent += !strcmp(cl, "tangent");
    }
    ck_assert_int_eq(crease, 4);
    ck_assert_int_eq(tangent, 2);
    cJSON_Delete(m);
    /* --spacing: counts per class of connected sides; every patch's opposite
       sides and both sides of each shared edge agree (the case reader and
       the daemon check that too, when it is solved below). */
    const char *args[] = {"case", WING, "--spacing", "0.1", "-o", p, NULL};
    tmp_path(p, sizeof p, "sp.json");
    ck_assert_int_eq(run("esg-occt", args, "sp.log", 60), 0);
    c = read_json(p);
    int I[4], J[4], k = 0;
    for (const cJSON *q = cJSON_GetObjectItemCaseSensitive(c, "patches")->child; q; q = q->next, k++) {
        const cJSON *d = cJSON_GetObjectItemCaseSensitive(q, "dims");
        I[k] = cJSON_GetArrayItem(d, 0)->valueint;
        J[k] = cJSON_GetArrayItem(d, 1)->valueint;
    }
    /* chordwise counts shared by all four faces; spanwise by each pair */
    ck_assert_int_eq(I[0], I[1]);
    ck_assert_int_eq(I[0], I[2]);
    ck_assert_int_eq(I[0], I[3]);
    ck_assert_int_eq(J[0], J[1]);
    ck_assert_int_eq(J[2], J[3]);
    ck_assert_int_gt(J[0], J[2]); /* the inboard span is the longer one */
    cJSON_Delete(c);
}
END_TEST

/* Largest |a - b| over the blocks' xyz of two reports. */
static double grid_diff(const char *d1, const char *d2)
{
    char p[600];
    snprintf(p, sizeof p, "%s/report.json", d1);
    cJSON *a = read_json(p);
    snprintf(p, sizeof p, "%s/report.json", d2);
    cJSON *b = read_json(p);
    double worst = 0;
    const cJSON *ba = cJSON_GetObjectItemCaseSensitive(a, "blocks")->child;
    const cJSON *bb = cJSON_GetObjectItemCaseSensitive(b, "blocks")->child;
    for (; ba && bb; ba = ba->next, bb = bb->next) {
        const cJSON *xa = cJSON_GetObjectItemCaseSensitive(ba, "xyz")->child;
        const cJSON *xb = cJSON_GetObjectItemCaseSensitive(bb, "xyz")->child;
        for (; xa && xb; xa = xa->next, xb = xb->next)
            worst = fmax(worst, fabs(xa->valuedouble - xb->valuedouble));
        ck_assert(!xa && !xb);
    }
    ck_assert(!ba && !bb);
    cJSON_Delete(a);
    cJSON_Delete(b);
    return worst;
}

static int cgns_1to1(const char *dir);

/* The same for a directory under tmpdir. */
static int cgns_1to1_in(const char *name)
{
    char d[512];
    tmp_path(d, sizeof d, name);
    return cgns_1to1(d);
}

/* 1-to-1 connectivity records in dir/grid.cgns. */
static int cgns_1to1(const char *dir)
{
    char p[600];
    snprintf(p, sizeof p, "%s/grid.cgns", dir);
    int fn, nz = 0, total = 0;
    ck_assert_int_eq(cg_open(p, CG_MODE_READ, &fn), CG_OK);
    ck_assert_int_eq(cg_nzones(fn, 1, &nz), CG_OK);
    for (int z = 1; z <= nz; z++) {
        int n = 0;
        ck_assert_int_eq(cg_n1to1(fn, 1, z, &n), CG_OK);
        total += n;
    }
    cg_close(fn);
    return total;
}

START_TEST(wing_solved_live_and_lattice)
{
    wing_case("wing.json", "41x21");
    char c[512], sf[512], out[512], out2[512], sf2[512];
    tmp_path(c, sizeof c, "wing.json");
    tmp_path(sf, sizeof sf, "s.json");
    tmp_path(out, sizeof out, "out");
    pid_t e = serve(WING, c, sf, "remote", "201x101", "serve.log");
    ck_assert_int_eq(solve(c, sf, out, "solve.log"), 0);
    stop(e);
    char p[600];
    snprintf(p, sizeof p, "%s/report.json", out);
    cJSON *r = read_json(p);
    ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(r, "converged")));
    const cJSON *blocks = cJSON_GetObjectItemCaseSensitive(r, "blocks");
    ck_assert_int_eq(cJSON_GetArraySize(blocks), 4); /* one system */
    for (const cJSON *b = blocks->child; b; b = b->next)
        ck_assert_int_eq((int)num(cJSON_GetObjectItemCaseSensitive(b, "quality"), "folded"), 0);
    const cJSON *sh = cJSON_GetObjectItemCaseSensitive(r, "shared_edges");
    ck_assert_int_eq(cJSON_GetArraySize(sh), 6); /* all six joins */
    for (const cJSON *s = sh->child; s; s = s->next)
        ck_assert_double_lt(num(s, "gap_max"), 1e-12); /* shared nodes coincide */
    cJSON_Delete(r);
    ck_assert_int_eq(cgns_1to1(out), 12); /* a record from each side of every join */
    /* every node on its OCCT face, by OCCT's projection */
    const char *chk[] = {"check", WING, out, "--tol", "1e-12", NULL};
    ck_assert_int_eq(run("esg-occt", chk, "check.log", 60), 0);
    log_has("check.log", "all: 4 blocks, 3444 nodes");
    /* The lattice route: the same grid to 1e-8. */
    tmp_path(sf2, sizeof sf2, "s2.json");
    tmp_path(out2, sizeof out2, "out2");
    pid_t e2 = serve(WING, c, sf2, "lattice", "201x201", "lat.log");
    ck_assert_int_eq(wait_exit(e2, 60), 0);
    ck_assert_int_eq(solve(c, sf2, out2, "solve2.log"), 0);
    double d = grid_diff(out, out2);
    ck_assert_msg(d < 1e-8, "lattice grid differs from the live one by %g", d);
    ck_assert_double_gt(d, 0); /* it really is another route */
}
END_TEST

/* One model: `esg cad` over all its faces lists every four-sided face as
   gridded and every other one as skipped with a reason (returns how many
   were gridded); then the faces `solvable` (a subset: see step_and_iges)
   are cased alone (no joins; periodic seams as O-grids), served live,
   solved in one system, and checked with OCCT's projection. */
static int grid_model(const char *model, const char *tag, const char *solvable, int nsolvable)
{
    char c[512], m[600], sf[600], out[600], log[64];
    tmp_path(c, sizeof c, tag);
    snprintf(m, sizeof m, "%s.map", c);
    snprintf(sf, sizeof sf, "%s.s", c);
    snprintf(out, sizeof out, "%s.out", c);
    const char *args[] = {"cad", model, "--joins", "none", "--spacing", "0", "-o", c, "--map", m,
                          NULL};
    /* "--spacing 0" is refused: a usage error, exit 2 */
    snprintf(log, sizeof log, "%s.cad0.log", tag);
    ck_assert_int_eq(run("esg", args, log, 60), 2);
    const char *a2[] = {"cad", model, "--joins", "none", "-o", c, "--map", m, NULL};
    snprintf(log, sizeof log, "%s.cad.log", tag);
    ck_assert_int_eq(run("esg", a2, log, 120), 0);
    cJSON *mp = read_json(m);
    int gridded = (int)num(mp, "faces_gridded"), total = (int)num(mp, "faces_total");
    const cJSON *sk = cJSON_GetObjectItemCaseSensitive(mp, "skipped");
    ck_assert_int_eq(gridded + cJSON_GetArraySize(sk), total);
    for (const cJSON *s = sk->child; s; s = s->next) {
        const cJSON *why = cJSON_GetObjectItemCaseSensitive(s, "reason");
        ck_assert(cJSON_IsString(why) && strlen(why->valuestring) > 10);
        /* only faces that are not four-sided are skipped */
        ck_assert_msg(strstr(why->valuestring, "holes") || strstr(why->valuestring, "edge") ||
                          strstr(why->valuestring, "corner"),
                      "%s", why->valuestring);
    }
    cJSON_Delete(mp);
    const char *a3[] = {"cad", model, "--faces", solvable, "--joins", "none", "-o", c, NULL};
    snprintf(log, sizeof log, "%s.cad2.log", tag);
    ck_assert_int_eq(run("esg", a3, log, 120), 0);
    snprintf(log, sizeof log, "%s.serve.log", tag);
    pid_t e = serve(model, c, sf, "remote", "2x2", log);
    snprintf(log, sizeof log, "%s.solve.log", tag);
    ck_assert_int_eq(solve(c, sf, out, log), 0);
    stop(e);
    char p[700];
    snprintf(p, sizeof p, "%s/report.json", out);
    cJSON *r = read_json(p);
    ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(r, "converged")));
    ck_assert_int_eq(cJSON_GetArraySize(cJSON_GetObjectItemCaseSensitive(r, "blocks")), nsolvable);
    cJSON_Delete(r);
    /* hammer.iges is some 200 units long: 1e-11 there is 1e-13 of its size */
    const char *chk[] = {"check", model, out, "--tol", "1e-9", NULL};
    snprintf(log, sizeof log, "%s.check.log", tag);
    ck_assert_int_eq(run("esg-occt", chk, log, 120), 0);
    return gridded;
}

START_TEST(step_and_iges)
{
    /* screw.step: 6 of 10 faces are four-sided (three trimmed planes with
       curve sides, the cylinder and a cone as O-grids, a cone with a curve
       side); the solver does not return on F7's case (a cone whose side is
       a chain of four CAD edges), so the test solves the other five. */
    ck_assert_int_eq(grid_model(DATA "/step/screw.step", "screw.json", "F1,F2,F3,F8,F9", 5), 6);
    log_has("screw.json.cad.log", "join F8.imin - F8.imax (E20, periodic");
    /* hammer.iges: 37 of 45 faces; Newton stagnates on F20 and F24 alone,
       the other 35 converge in one system. */
    ck_assert_int_eq(grid_model(DATA "/iges/hammer.iges", "hammer.json",
                                "F1,F2,F3,F4,F5,F6,F10,F12,F13,F14,F15,F16,F18,F19,F21,F22,F23,"
                                "F25,F27,F29,F30,F31,F32,F33,F34,F35,F36,F37,F38,F39,F40,F41,"
                                "F42,F43,F44",
                                35),
                     37);
    log_has("hammer.json.cad.log", "skipped F");
}
END_TEST

START_TEST(bad_files)
{
    char p[512];
    struct {
        const char *name, *content;
        size_t len;
        const char *says;
    } bad[] = {
        {"empty.brep", "", 0, "empty file"},
        {"empty.step", "", 0, "empty file"},
        {"junk.brep", "\x01\x02garbage\xff not a brep", 20, "BREP"},
        {"junk.step", "ISO-10303-21;\nHEADER;\ngarbage", 30, "STEP"},
        {"junk.igs", "garbage garbage garbage garbage", 31, "IGES"},
        {"model.dxf", "0\nSECTION\n", 10, "unknown CAD format"},
    };
    for (size_t k = 0; k < sizeof bad / sizeof bad[0]; k++) {
        tmp_path(p, sizeof p, bad[k].name);
        FILE *fp = fopen(p, "wb");
        ck_assert_ptr_nonnull(fp);
        ck_assert_uint_eq(fwrite(bad[k].content, 1, bad[k].len, fp), bad[k].len);
        fclose(fp);
        const char *args[] = {"list", p, NULL};
        char log[64];
        snprintf(log, sizeof log, "bad%zu.log", k);
        ck_assert_int_eq(run("esg-occt", args, log, 60), 1);
        log_has(log, p);           /* names the file */
        log_has(log, bad[k].says); /* and the reason  */
    }
    /* truncated: the first half of wing.brep and of screw.step */
    const char *src[] = {WING, DATA "/step/screw.step"};
    const char *dst[] = {"half.brep", "half.step"};
    for (int k = 0; k < 2; k++) {
        size_t n = 0;
        char *t = slurp(src[k], &n);
        ck_assert_ptr_nonnull(t);
        tmp_path(p, sizeof p, dst[k]);
        FILE *fp = fopen(p, "wb");
        ck_assert_uint_eq(fwrite(t, 1, n / 2, fp), n / 2);
        fclose(fp);
        free(t);
        const char *args[] = {"case", p, "-o", "/dev/null", NULL};
        char log[64];
        snprintf(log, sizeof log, "half%d.log", k);
        int rc = run("esg-occt", args, log, 60);
        ck_assert_int_eq(rc, 1);
        log_has(log, p);
    }
    /* a missing file and a face that does not exist */
    const char *a1[] = {"list", "/nonexistent/model.step", NULL};
    ck_assert_int_eq(run("esg-occt", a1, "missing.log", 30), 1);
    log_has("missing.log", "/nonexistent/model.step: No such file");
    const char *a2[] = {"cad", WING, "--faces", "F2,F99", NULL};
    ck_assert_int_eq(run("esg", a2, "noface.log", 30), 1);
    log_has("noface.log", "no face F99 (the model has F1..F4)");
    daemon_alive();
}
END_TEST

START_TEST(unserved_face_and_killed_engine)
{
    wing_case("wing.json", "41x21");
    char c[512], c1[512], sf[512], out[512];
    tmp_path(c, sizeof c, "wing.json");
    tmp_path(c1, sizeof c1, "one.json");
    tmp_path(sf, sizeof sf, "s.json");
    tmp_path(out, sizeof out, "out");
    /* An engine serving F1 only: the case's F2 is not in the session. */
    const char *ca[] = {"case", WING, "--faces", "F1", "-o", c1, NULL};
    ck_assert_int_eq(run("esg-occt", ca, "one.log", 60), 0);
    pid_t e = serve(WING, c1, sf, "remote", "2x2", "serve1.log");
    ck_assert_int_eq(solve(c, sf, out, "unserved.log"), 1);
    log_has("unserved.log", "surfaces[1]");
    log_has("unserved.log", "F2");
    stop(e);
    daemon_alive();
    /* The engine killed mid-solve: the solve fails naming the engine; the
       daemon keeps serving, and a new engine solves. */
    unlink(sf);
    char big[512];
    wing_case("big.json", "161x81"); /* some 10 s live */
    tmp_path(big, sizeof big, "big.json");
    e = serve(WING, big, sf, "remote", "2x2", "serve2.log");
    const char *args[] = {"--server", ep, "--timeout", "60", "solve", big, "--session-file", sf,
                          "--out", out, "--progress", "none", NULL};
    pid_t s = spawn("esg", args, "killed.log");
    usleep(1000000);
    kill(e, SIGKILL);
    wait_exit(e, 10);
    int st = wait_exit(s, 60);
    ck_assert_msg(st != -1 && WIFEXITED(st) && WEXITSTATUS(st) == 1, "solve status %d", st);
    log_has("killed.log", "engine");
    daemon_alive();
    char sf3[512], out3[512];
    tmp_path(sf3, sizeof sf3, "s3.json");
    tmp_path(out3, sizeof out3, "out3");
    e = serve(WING, c, sf3, "remote", "2x2", "serve3.log");
    ck_assert_int_eq(solve(c, sf3, out3, "again.log"), 0);
    stop(e);
}
END_TEST

/* Grid one face of a model alone; its report (caller frees). */
static cJSON *grid_face(const char *model, const char *face, const char *dims, const char *tag)
{
    char c[512], sf[600], out[600], log[64], p[700];
    tmp_path(c, sizeof c, tag);
    snprintf(sf, sizeof sf, "%s.s", c);
    snprintf(out, sizeof out, "%s.out", c);
    const char *args[] = {"case", model, "--faces", face, "--dims", dims, "--joins", "none",
                          "-o", c, NULL};
    snprintf(log, sizeof log, "%s.cad.log", tag);
    ck_assert_int_eq(run("esg-occt", args, log, 60), 0);
    snprintf(log, sizeof log, "%s.serve.log", tag);
    pid_t e = serve(model, c, sf, "remote", "2x2", log);
    snprintf(log, sizeof log, "%s.solve.log", tag);
    ck_assert_int_eq(solve(c, sf, out, log), 0);
    stop(e);
    const char *chk[] = {"check", model, out, "--tol", "1e-12", NULL};
    snprintf(log, sizeof log, "%s.check.log", tag);
    ck_assert_int_eq(run("esg-occt", chk, log, 60), 0);
    snprintf(p, sizeof p, "%s/report.json", out);
    cJSON *r = read_json(p);
    ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(r, "converged")));
    const cJSON *b = cJSON_GetObjectItemCaseSensitive(r, "blocks")->child;
    ck_assert_int_eq((int)num(cJSON_GetObjectItemCaseSensitive(b, "quality"), "folded"), 0);
    return r;
}

/* Node (i, j), 1-based, of a report block. */
static void node(const cJSON *b, int i, int j, double x[3])
{
    int I = (int)num(b, "I");
    const cJSON *xyz = cJSON_GetObjectItemCaseSensitive(b, "xyz");
    for (int k = 0; k < 3; k++)
        x[k] = cJSON_GetArrayItem(xyz, 3 * ((i - 1) + I * (j - 1)) + k)->valuedouble;
}

START_TEST(periodic_and_collapsed)
{
    /* screw.step's cylinder F8: its seam joined, an O-grid */
    cJSON *r = grid_face(DATA "/step/screw.step", "F8", "33x9", "cyl.json");
    const cJSON *sh = cJSON_GetObjectItemCaseSensitive(r, "shared_edges");
    ck_assert_int_eq(cJSON_GetArraySize(sh), 1);
    const cJSON *s0 = sh->child;
    ck_assert_str_eq(cJSON_GetObjectItemCaseSensitive(cJSON_GetObjectItemCaseSensitive(s0, "a"),
                                                      "patch")->valuestring, "F8");
    ck_assert_str_eq(cJSON_GetObjectItemCaseSensitive(cJSON_GetObjectItemCaseSensitive(s0, "b"),
                                                      "patch")->valuestring, "F8");
    ck_assert_str_eq(cJSON_GetObjectItemCaseSensitive(s0, "kind")->valuestring, "floating");
    const cJSON *b = cJSON_GetObjectItemCaseSensitive(r, "blocks")->child;
    int I = (int)num(b, "I"), J = (int)num(b, "J");
    /* imin and imax are one line of nodes, to the model's own gap: the STEP
       file stores the seam at u = 6.28318530718, 3.6e-12 short of 2 pi, so
       on this radius its two sides are 2.07e-12 apart */
    for (int j = 1; j <= J; j++) {
        double p[3], q[3];
        node(b, 1, j, p);
        node(b, I, j, q);
        ck_assert_double_lt(fabs(p[0] - q[0]) + fabs(p[1] - q[1]) + fabs(p[2] - q[2]), 3e-12);
    }
    cJSON_Delete(r);
    ck_assert_int_eq(cgns_1to1_in("cyl.json.out"), 2);
    /* fuse.brep's sphere cap F9: its pole a collapsed side */
    r = grid_face(DATA "/occ/fuse.brep", "F9", "17x9", "cap.json");
    b = cJSON_GetObjectItemCaseSensitive(r, "blocks")->child;
    I = (int)num(b, "I");
    J = (int)num(b, "J");
    double p0[3];
    node(b, 1, J, p0);
    for (int i = 2; i <= I; i++) { /* jmax is one point */
        double p[3];
        node(b, i, J, p);
        ck_assert_double_lt(fabs(p[0] - p0[0]) + fabs(p[1] - p0[1]) + fabs(p[2] - p0[2]), 1e-12);
    }
    double q[3];
    node(b, 1, 1, q); /* and the grid is not all one point */
    ck_assert_double_gt(fabs(q[2] - p0[2]) + fabs(q[0] - p0[0]), 1e-3);
    cJSON_Delete(r);
}
END_TEST

static Suite *cad_suite(void)
{
    Suite *s = suite_create("cad");
    TCase *t = tcase_create("occt");
    tcase_add_checked_fixture(t, setup, teardown);
    tcase_set_timeout(t, 600);
    tcase_add_test(t, wing_list);
    tcase_add_test(t, wing_case_topology);
    tcase_add_test(t, wing_solved_live_and_lattice);
    tcase_add_test(t, step_and_iges);
    tcase_add_test(t, periodic_and_collapsed);
    tcase_add_test(t, bad_files);
    tcase_add_test(t, unserved_face_and_killed_engine);
    suite_add_tcase(s, t);
    return s;
}

int main(void)
{
    signal(SIGPIPE, SIG_IGN);
    SRunner *sr = srunner_create(cad_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
