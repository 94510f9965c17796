#!/bin/sh
# bench_petsc.sh: the PETSc rows of issue 7's scaling table (`make
# bench-petsc`): the cases of bench_scale.c, a T2-type wing (wing_p1, u in
# [0.1, 1], v in [0, 1], f = g = 1) and the monkey saddle with automatic
# control (C = 0.2, a = 0.5, u and v in [-1, 1]), at N x N nodes,
# N = 129, 257, 513 (1025 on request), tol 1e-10, each run one
# `esgd run CASE.json --out DIR --quiet` process tree, for the paths
#   petsc-n1    mpirun -n 1 (PETSC=1 build) --solver petsc, sequencing on;
#   petsc-n2    mpirun -n 2, the same;
# both with the backend's default KSP/PC (GMRES(50), right-preconditioned,
# BoomerAMG through PCHYPRE on the point-block-scaled matrix; a failed PC
# or solve switches to MUMPS LU; each rank assembles its own rows), and
# side by side, measured the same way (the
# release build's `esgd run` on case files written the same way), the
# comparison paths of bench_scale:
#   direct      --solver direct (UMFPACK), sequencing off;
#   direct+seq  --solver direct, sequencing on;
#   krylov      --solver krylov (GMRES + BoomerAMG), sequencing off;
#   krylov+seq  --solver krylov, sequencing on.
# ("sequencing on" is what the case default, auto, gives at these sizes.)
# bench_scale itself is not run beside them: it times in process (no
# start-up, no case file, no output files) and with the BLAS threads it
# likes; here every row is one `esgd run` process tree on the same kind of
# case file, one BLAS thread per process, timed and measured alike.
# Per run: Newton iterations (finest + coarser levels), Krylov iterations
# (finest level), fallbacks (report.json's krylov_fallbacks: krylov, steps
# redone by UMFPACK; petsc, solvers that switched to MUMPS LU after a failed
# preconditioner or KSP solve), time per phase summed over the run and the
# solver's total (report.json "timing"), the wall time of the whole process
# tree measured here (mpirun start-up, PETSc/MPI initialization, case read,
# solve, writing the grid files), and peak RSS: the maximum RSS of each
# esgd process, by GNU time's %M (or, without GNU time, by a python
# wrapper's getrusage(RUSAGE_CHILDREN)), summed over the ranks, and the
# largest rank's (shared
# library pages count once per rank; mpirun and its daemons are not
# counted); load: the 1-minute load average when that run ended (our own
# 1 or 2 processes included: on a shared machine, a sign of contention).
# Times are medians (by wall time) of 3 runs up to 257^2, single runs above;
# then the fitted exponent of wall and solver time against the node count,
# per path, over every size and again from 257^2 up (as bench_scale).
# Figures, not a test.
#
#   bench_petsc.sh [MAXN [PATHS [CASES]]]
#                  MAXN: largest N, 129, 257, 513 (default), 1025 or 2049;
#                  BENCH_SIZES (environment): only these N (e.g. "1025" or
#                  "2049"), a space list;
#                  PATHS: a comma list of the path names above (default
#                  direct,krylov+seq,petsc-n1,petsc-n2; the direct paths are
#                  skipped above 513); CASES: wing, saddle or wing,saddle
#                  (the default)
# ESG_BIN: the PETSC=1 build's bin directory (default build/petsc/bin);
# ESG_RELEASE_BIN: the release build's (default bin; the comparison rows are
# left out when its esgd is missing); BENCH_TIMEOUT: seconds allowed per
# run (default 900; 1800 at 1025).
set -eu

cd "$(dirname "$0")/.."
MAXN=${1:-513}
PATHS=${2:-direct,krylov+seq,petsc-n1,petsc-n2}
CASES=${3:-wing,saddle}
case $MAXN in
129 | 257 | 513 | 1025 | 2049) ;;
*)
    echo "usage: bench_petsc.sh [129|257|513|1025|2049 [PATHS [CASES]]]" >&2
    exit 2
    ;;
esac
PETSC_BIN=${ESG_BIN:-build/petsc/bin}
RELEASE_BIN=${ESG_RELEASE_BIN:-bin}
if [ "$MAXN" -gt 513 ]; then
    TIMEOUT=${BENCH_TIMEOUT:-1800}
else
    TIMEOUT=${BENCH_TIMEOUT:-900}
fi

# as tests/test_petsc.sh: Open MPI as root, 2 ranks on any machine, one BLAS
# thread per process (for the release runs too, so that no row gets threads
# the others do not)
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
export OMPI_MCA_rmaps_base_oversubscribe=1
export OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1
unset PETSC_OPTIONS 2>/dev/null || true   # the default KSP/PC

TMP=$(mktemp -d "${TMPDIR:-/tmp}/esg-bench-petsc.XXXXXX")
trap 'rm -rf "$TMP"' EXIT
trap 'exit 130' INT TERM

# peak RSS of one process: GNU time if installed, else a getrusage wrapper
if /usr/bin/time --version 2>&1 | grep -q 'GNU'; then
    RSS_TOOL=gnu-time
else
    RSS_TOOL=python
fi
STALE=""
if [ -x "$RELEASE_BIN/esgd" ]; then
    STALE=$(find server proto client -name '*.[ch]' -newer "$RELEASE_BIN/esgd" 2>/dev/null |
        head -5 | tr '\n' ' ')
fi

/usr/bin/python3 - "$MAXN" "$PATHS" "$PETSC_BIN" "$RELEASE_BIN" "$TMP" "$TIMEOUT" \
    "$RSS_TOOL" "$STALE" "$CASES" "${BENCH_SIZES:-}" <<'EOF'
import json, math, os, shutil, subprocess, sys, time

maxn, paths_arg, petsc_bin, release_bin, tmp, timeout, rss_tool, stale, cases, only = \
    sys.argv[1:11]
only = [int(x) for x in only.split()]
cases = [w for w, c in ((1, "wing"), (0, "saddle")) if c in cases.split(",")]
if not cases:
    sys.exit("bench_petsc: CASES must be wing, saddle or wing,saddle")
maxn, timeout = int(maxn), int(timeout)
ALL = ["direct", "direct+seq", "krylov", "krylov+seq", "petsc-n1", "petsc-n2"]
want = [p for p in ALL if p in paths_arg.split(",")]
unknown = [p for p in paths_arg.split(",") if p not in ALL]
if unknown or not want:
    sys.exit("bench_petsc: unknown path(s) %s; known: %s" % (",".join(unknown), ",".join(ALL)))
petsc_esgd = os.path.abspath(os.path.join(petsc_bin, "esgd"))
release_esgd = os.path.abspath(os.path.join(release_bin, "esgd"))
if not os.access(petsc_esgd, os.X_OK):
    sys.exit("bench_petsc: %s missing (make PETSC=1 BUILD=build/petsc OUT=build/petsc)"
             % petsc_esgd)
if not os.access(release_esgd, os.X_OK):
    dropped = [p for p in want if not p.startswith("petsc")]
    want = [p for p in want if p.startswith("petsc")]
    if dropped:
        print("note: %s missing: no %s rows" % (release_esgd, ",".join(dropped)))

# the python peak-RSS wrapper: runs argv[2:], writes its max RSS (kB) to argv[1]
wrap = os.path.join(tmp, "rss.py")
with open(wrap, "w") as f:
    f.write("import os, resource, subprocess, sys\n"
            "rc = subprocess.call(sys.argv[2:])\n"
            "open(sys.argv[1], 'w').write('%d\\n' % "
            "resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)\n"
            "sys.exit(rc if rc >= 0 else 128 - rc)\n")
if rss_tool == "gnu-time":
    measure = "exec /usr/bin/time -f %M -o \"$0\" \"$@\""
    rss_how = "GNU time %M of each esgd process"
else:
    measure = "exec /usr/bin/python3 " + wrap + " \"$0\" \"$@\""
    rss_how = "getrusage(RUSAGE_CHILDREN) of a python wrapper around each esgd process"
# under mpirun each rank writes its own file: PREFIX.<rank>
rank_measure = measure.replace("\"$0\"", "\"$0.${OMPI_COMM_WORLD_RANK:-${PMI_RANK:-$$}}\"")

def case_file(wing, N, seq):
    name = "%s-%d-%s" % ("wing" if wing else "saddle", N, "seq" if seq else "noseq")
    path = os.path.join(tmp, name + ".json")
    if not os.path.exists(path):
        if wing:
            surf = {"name": "wing", "kind": "builtin", "builtin": "wing_p1"}
            edges = {"imin": {"u": 0.1}, "imax": {"u": 1}, "jmin": {"v": 0}, "jmax": {"v": 1}}
        else:
            surf = {"name": "saddle", "kind": "builtin", "builtin": "monkey_saddle"}
            edges = {"imin": {"u": -1}, "imax": {"u": 1}, "jmin": {"v": -1}, "jmax": {"v": 1}}
        patch = {"name": surf["name"], "surface": surf["name"], "dims": [N, N], "edges": edges}
        if not wing:
            patch["control"] = {"auto": {"C": 0.2, "a": 0.5}}
        case = {"name": name, "surfaces": [surf], "patches": [patch],
                "solver": {"space": "physical", "tol": 1e-10, "max_iter": 50,
                           "freeze_tol": 1e-8, "sequencing": "on" if seq else "off"}}
        with open(path, "w") as f:
            json.dump(case, f, indent=1)
    return path

def read_rss(prefix):
    """Sum and max of the last integer line of PREFIX and PREFIX.* (kB), files found."""
    d, base = os.path.split(prefix)
    total, n, big = 0, 0, 0
    for fn in sorted(os.listdir(d)):
        if fn == base or fn.startswith(base + "."):
            lines = [l.strip() for l in open(os.path.join(d, fn)) if l.strip().isdigit()]
            if lines:
                total += int(lines[-1])
                big = max(big, int(lines[-1]))
                n += 1
    return total, n, big

serial = [0]
def run_once(wing, N, path):
    serial[0] += 1
    tag = "r%d" % serial[0]
    out = os.path.join(tmp, tag)
    rssf = os.path.join(tmp, tag + ".rss")
    seq = path.endswith("+seq") or path.startswith("petsc")
    case = case_file(wing, N, seq)
    if path.startswith("petsc"):
        np_ = int(path.split("-n")[1])
        cmd = ["mpirun", "-n", str(np_), "sh", "-c", rank_measure, rssf, petsc_esgd, "run",
               case, "--out", out, "--quiet", "--solver", "petsc", "--",
               "-ksp_converged_reason"]
    else:
        np_ = 1
        cmd = ["sh", "-c", measure, rssf, release_esgd, "run", case, "--out", out, "--quiet",
               "--solver", path.split("+")[0]]
    cmd = ["timeout", "-k", "30", str(timeout)] + cmd
    t0 = time.monotonic()
    p = subprocess.run(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                       stderr=subprocess.PIPE, universal_newlines=True)
    wall = time.monotonic() - t0
    s = {"ok": False, "wall": wall, "rc": p.returncode, "err": "", "load": os.getloadavg()[0]}
    rss, nfiles, big = read_rss(rssf)
    s["rss_kb"], s["rss_files"], s["rss_max_kb"] = rss, nfiles, big
    errlines = [l for l in p.stderr.splitlines() if l.strip()]
    if p.returncode == 124:
        s["err"] = "timed out after %d s" % timeout
    elif p.returncode != 0:
        s["err"] = "exit %d: %s" % (p.returncode, " | ".join(errlines[-3:]) or "(no stderr)")
    try:
        r = json.load(open(os.path.join(out, "report.json")))
    except (OSError, ValueError) as e:
        r = None
        if not s["err"]:
            s["err"] = "no report.json (%s)" % e
    if r is not None:
        sv, tm = r["solver"], r["timing"]
        s.update(iters=r["iterations"], coarse=sv["coarse_iterations"],
                 levels=sv["levels"], kits=sv["krylov_iterations"],
                 linear=sv["linear"], converged=r["converged"], residual=r["residual"],
                 t_eval=tm["evaluation"], t_asm=tm["assembly"], t_sym=tm["symbolic"],
                 t_num=tm["numeric"], t_solve=tm["linear_solve"], t_total=tm["total"])
        s["fb"] = sv["krylov_fallbacks"]
        if path.startswith("petsc") and any("PETSC ERROR" in l for l in errlines):
            s["fb_note"] = "PETSc errors on stderr"
        want_linear = path.split("+")[0].split("-")[0]
        if not r["converged"]:
            s["err"] = s["err"] or "not converged (residual %.3g)" % r["residual"]
        elif sv["linear"] != want_linear:
            s["err"] = "report says linear %s" % sv["linear"]
        elif p.returncode == 0:
            s["ok"] = nfiles == np_
            if not s["ok"]:
                s["err"] = "RSS of %d of %d processes" % (nfiles, np_)
    shutil.rmtree(out, ignore_errors=True)
    return s

print("scaling of the solver paths, PETSc rows (issue 7); tol 1e-10 (scaled residual); "
      "times in s summed over the run; medians of 3 up to 257^2, 1 run above")
print("its = Newton iterations finest+coarser; kits = Krylov iterations (finest); fb = "
      "fallbacks (krylov: steps redone by UMFPACK; petsc: solvers switched to MUMPS LU); "
      "setup = numeric factorization or PC setup")
print("total = the solver's time (report.json); wall = the whole process tree, measured "
      "here; RSS = peak RSS of each esgd process (%s), summed over the ranks" % rss_how)
print("petsc: %s under mpirun -n K, default KSP/PC (GMRES(50) + BoomerAMG through PCHYPRE), "
      "sequencing on; others: %s (release build), one process" % (petsc_esgd, release_esgd))
if stale and any(not p.startswith("petsc") for p in want):
    print("note: sources newer than the release esgd (not rebuilt here): %s" % stale)
mpi = subprocess.run(["mpirun", "--version"], stdout=subprocess.PIPE,
                     stderr=subprocess.DEVNULL, universal_newlines=True).stdout.splitlines()
print("host: %d cores, load average %s at start; %s; OPENBLAS_NUM_THREADS=1; timeout %d s "
      "per run" % (os.cpu_count(), " ".join("%.2f" % x for x in os.getloadavg()),
                   mpi[0] if mpi else "mpirun ?", timeout))
print("%-6s %-9s %-10s %6s %6s %3s | %6s %6s %6s %7s %7s | %7s %7s | %8s %8s %5s"
      % ("case", "grid", "path", "its", "kits", "fb", "eval", "assem", "symb", "setup",
         "solve", "total", "wall", "RSS MB", "rank max", "load"))
sys.stdout.flush()

def fit(xs, ys):
    k = len(xs)
    mx, my = sum(xs) / k, sum(ys) / k
    sxx = sum((x - mx) ** 2 for x in xs)
    sxy = sum((x - mx) * (y - my) for x, y in zip(xs, ys))
    return sxy / sxx

failures = []
t_begin = time.monotonic()
for wing in cases:
    cname = "wing" if wing else "saddle"
    pts = {p: [] for p in want}
    for N in (129, 257, 513, 1025, 2049):
        if N > maxn:
            break
        if only and N not in only:
            continue
        runs = 3 if N <= 257 else 1
        for path in want:
            if path.startswith("direct") and N > 513:
                continue
            samples = [run_once(wing, N, path) for _ in range(runs)]
            good = sorted((s for s in samples if s["ok"]), key=lambda s: s["wall"])
            bad = [s for s in samples if not s["ok"]]
            grid = "%4dx%-4d" % (N, N)
            for s in bad:
                failures.append("%s %s %s: %s" % (cname, grid.strip(), path, s["err"]))
            if not good:
                print("%-6s %s %-10s failed (%d of %d runs): %s"
                      % (cname, grid, path, len(bad), runs, bad[0]["err"]))
                sys.stdout.flush()
                continue
            m = good[len(good) // 2] if len(good) % 2 else good[len(good) // 2 - 1]
            note = "" if not bad else "  (%d of %d runs failed)" % (len(bad), runs)
            if m.get("fb_note"):
                note += "  (" + m["fb_note"] + ")"
            print("%-6s %s %-10s %3d+%-2d %6d %3d | %6.2f %6.2f %6.2f %7.2f %7.2f | %7.2f %7.2f "
                  "| %8.0f %8.0f %5.2f%s"
                  % (cname, grid, path, m["iters"], m["coarse"], m["kits"], m["fb"],
                     m["t_eval"], m["t_asm"], m["t_sym"], m["t_num"], m["t_solve"],
                     m["t_total"], m["wall"], m["rss_kb"] / 1024.0, m["rss_max_kb"] / 1024.0,
                     m["load"], note))
            sys.stdout.flush()
            pts[path].append((N, math.log(N * N), math.log(m["wall"]), math.log(m["t_total"])))
    for path in want:
        for start in (129, 257):   # every size; then from 257^2 (the issue's range)
            q = [t for t in pts[path] if t[0] >= start]
            if len(q) < 2 or (start == 257 and pts[path][0][0] != 129):
                continue
            xs = [t[1] for t in q]
            print("%-6s %-10s fitted exponent vs nodes (%d sizes%s): wall %.2f, total %.2f"
                  % (cname, path, len(q), ", from 257^2" if start == 257 else "",
                     fit(xs, [t[2] for t in q]), fit(xs, [t[3] for t in q])))
    sys.stdout.flush()
print("targets (bench_scale's): 1025x1025 <= 60 s and <= 4 GB; best path N^1.15 or better "
      "from 257^2")
print("failures: %s" % ("none" if not failures else "%d" % len(failures)))
for f in failures:
    print("  " + f)
print("bench_petsc: %.0f s" % (time.monotonic() - t_begin))
EOF
