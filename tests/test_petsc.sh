#!/bin/sh
# test_petsc.sh: the PETSc backend (a PETSC=1 build; `make test-petsc`):
# `esgd run --solver petsc` under mpirun -n 1, -n 2 and -n 3 (each process
# assembling its own part of the rows, the solution exchanged at the ghost
# nodes) gives the grid of the direct solver to 1e-12 (max coordinate
# difference) on every example case, with the default KSP (GMRES + BoomerAMG
# through PCHYPRE, point blocks) and no switch to LU; with MUMPS LU too; a
# preconditioner that cannot meet the tolerance switches to LU and the
# report counts it; and the parts' sizes (--part-stats: owned nodes,
# geometry nodes, rows, triplets) add up to the whole and fall with the
# number of processes (the split saddle, whose blocks and shared edges
# cross the rank boundaries, and T2).
# ESG_BIN: the directory holding that build's esgd.
set -eu

ESGD="${ESG_BIN:?ESG_BIN must name the PETSC=1 build's bin directory}/esgd"
TOL=1e-12
OUT=$(mktemp -d "${TMPDIR:-/tmp}/esg-petsc.XXXXXX")
trap 'rm -rf "$OUT"' EXIT INT TERM

# Open MPI refuses root without these; --oversubscribe: 3 ranks on any machine.
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
export OMPI_MCA_rmaps_base_oversubscribe=1
# One BLAS thread per rank.
export OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1
unset PETSC_OPTIONS 2>/dev/null || true

# compare A B: max |a - b| over every token of two ASCII Plot3D files.
compare() {
    /usr/bin/python3 - "$1" "$2" "$TOL" <<'EOF'
import sys
a = open(sys.argv[1]).read().split()
b = open(sys.argv[2]).read().split()
if len(a) != len(b) or a[0] != b[0]:
    print("layout differs (%d vs %d tokens)" % (len(a), len(b)))
    sys.exit(1)
nb = int(a[0])
if a[1:1 + 3 * nb] != b[1:1 + 3 * nb]:
    print("block dimensions differ")
    sys.exit(1)
d = max(abs(float(x) - float(y)) for x, y in zip(a[1 + 3 * nb:], b[1 + 3 * nb:]))
print("%.2e" % d)
sys.exit(0 if d <= float(sys.argv[3]) else 1)
EOF
}

fails=0
# fallbacks NAME MIN MAX: report.json's solver.krylov_fallbacks of run NAME in [MIN, MAX]
fallbacks() {
    if n=$(/usr/bin/python3 -c 'import json, sys; print(json.load(open(sys.argv[1]))["solver"]["krylov_fallbacks"])' \
            "$OUT/$1/report.json") && [ "$n" -ge "$2" ] && [ "$n" -le "$3" ]; then
        return 0
    fi
    echo "FAIL $1: the report counts ${n:-no} switch(es) to MUMPS LU, expected $2..$3"
    fails=$((fails + 1))
    return 1
}

run() {   # run NAME CASE NPROC MAXFB [PETSC-OPTIONS...]: one PETSc run against the direct grid
    name=$1 case=$2 np=$3 maxfb=$4
    shift 4
    dir="$OUT/$name"
    t0=$(date +%s.%N)
    if ! mpirun -n "$np" "$ESGD" run "$case" --out "$dir" --format ascii --quiet \
            --solver petsc --part-stats -- "$@" 2>"$dir.err"; then
        echo "FAIL $name: esgd run exited non-zero:"
        sed 's/^/    /' "$dir.err"
        fails=$((fails + 1))
        return 0
    fi
    t1=$(date +%s.%N)
    base=$(basename "$case" .json)
    fallbacks "$name" 0 "$maxfb" || return 0
    if d=$(compare "$OUT/direct-$base/grid.xyz" "$dir/grid.xyz"); then
        printf 'ok   %-28s max |xyz - direct| %s  (%.2fs)\n' "$name" "$d" \
            "$(awk "BEGIN { print $t1 - $t0 }")"
    else
        echo "FAIL $name: max |xyz - direct| $d > $TOL"
        fails=$((fails + 1))
    fi
}

# parts NAME1 NAME2 NAME3: the --part-stats lines of one case's runs at -n
# 1, 2, 3: at each count the owned nodes, rows and triplets add up to the
# -n 1 run's; the largest part's nodes, geometry nodes and triplets fall
# strictly from -n 1 to -n 2 to -n 3.
parts() {
    if msg=$(/usr/bin/python3 - "$OUT/$1.err" "$OUT/$2.err" "$OUT/$3.err" <<'EOF'
import re, sys
pat = re.compile(r"part (\d+) of (\d+): (\d+) nodes, (\d+) with geometry, (\d+) rows, "
                 r"(\d+) triplets")
runs = []
for k, fn in enumerate(sys.argv[1:]):
    parts = {}
    for line in open(fn):
        m = pat.search(line)
        if m:
            v = [int(x) for x in m.groups()]
            parts[v[0]] = v
    if sorted(parts) != list(range(k + 1)) or any(p[1] != k + 1 for p in parts.values()):
        sys.exit("-n %d: part lines %s" % (k + 1, sorted(parts)))
    runs.append(list(parts.values()))
whole = runs[0][0]
out = []
for k, r in enumerate(runs):
    for col, what in ((2, "nodes"), (4, "rows"), (5, "triplets")):
        if sum(p[col] for p in r) != whole[col]:
            sys.exit("-n %d: %s add up to %d, not %d"
                     % (k + 1, what, sum(p[col] for p in r), whole[col]))
    out.append("-n %d: max %d nodes, %d geometry, %d triplets"
               % (k + 1, max(p[2] for p in r), max(p[3] for p in r), max(p[5] for p in r)))
for col, what in ((2, "nodes"), (3, "geometry nodes"), (5, "triplets")):
    m = [max(p[col] for p in r) for r in runs]
    if not (m[0] > m[1] > m[2]):
        sys.exit("the largest part's %s do not fall: %s" % (what, m))
print("; ".join(out))
EOF
    ); then
        echo "ok   parts of $1..$3: $msg"
    else
        echo "FAIL parts of $1..$3: $msg"
        fails=$((fails + 1))
    fi
}

# Every example case under -n 1, 2 and 3 against the direct grid, both with
# "control": "lagged" (a distributed solve updates automatic control
# between Newton steps; inside Newton, the default, the direct solve stops
# at another point within solver.tol). T4 also with untangling off: the
# untangling stage (the same UMFPACK code on every rank, not the PETSc
# backend) is a non-convex minimization with several minima; with the
# default size term both reach the same one.
mkdir "$OUT/cases"
/usr/bin/python3 - "$OUT/cases" examples/*.json <<'EOF'
import json, os, sys
for fn in sys.argv[2:]:
    c = json.load(open(fn))
    c.setdefault("solver", {})["control"] = "lagged"
    name = os.path.basename(fn)
    json.dump(c, open(os.path.join(sys.argv[1], name), "w"))
    if name == "t4.json":
        c["solver"]["untangle"] = False
        json.dump(c, open(os.path.join(sys.argv[1], "t4-elliptic.json"), "w"))
EOF
[ -f "$OUT/cases/t4-elliptic.json" ] || { echo "FAIL: no t4-elliptic case"; exit 1; }
for case in "$OUT"/cases/*.json; do
    base=$(basename "$case" .json)
    "$ESGD" run "$case" --out "$OUT/direct-$base" --format ascii --quiet --solver direct
    for np in 1 2 3; do
        run "$base-n$np" "$case" "$np" 0
    done
done
parts split-saddle-n1 split-saddle-n2 split-saddle-n3
parts t2-p1-n1 t2-p1-n2 t2-p1-n3
# MUMPS LU instead of the default preconditioner
run "t2-p1-n2-mumps" "$OUT/cases/t2-p1.json" 2 0 -pc_type lu -pc_factor_mat_solver_type mumps
run "t5-n3-mumps" "$OUT/cases/t5.json" 3 0 -pc_type lu -pc_factor_mat_solver_type mumps
# no preconditioner and GMRES(2): the tolerance is out of reach, the
# backend switches to MUMPS LU, and the report counts it
run "t1-n2-lu-switch" "$OUT/cases/t1.json" 2 99 -pc_type none -ksp_gmres_restart 2
fallbacks t1-n2-lu-switch 1 99 && echo "ok   t1-n2-lu-switch: the report counts the switch to MUMPS LU"

if [ "$fails" -ne 0 ]; then
    echo "test_petsc: $fails failed"
    exit 1
fi
echo "test_petsc: all passed"
