#!/bin/sh
# test_petsc.sh: the PETSc backend (a PETSC=1 build; `make test-petsc`):
# `esgd run --solver petsc` under mpirun -n 1 and -n 2 gives the grid of the
# direct solver to 1e-9 (max coordinate difference) on T2, T3, T5 and the
# split saddle, with the default KSP (GMRES + ASM/ILU) and with MUMPS LU, and
# on T1, whose constraint rows defeat ILU(0) (the backend's switch to LU,
# which the report counts);
# and every other example case under -n 2.
# ESG_BIN: the directory holding that build's esgd.
set -eu

ESGD="${ESG_BIN:?ESG_BIN must name the PETSC=1 build's bin directory}/esgd"
TOL=1e-9
OUT=$(mktemp -d "${TMPDIR:-/tmp}/esg-petsc.XXXXXX")
trap 'rm -rf "$OUT"' EXIT INT TERM

# Open MPI refuses root without these; --oversubscribe: 2 ranks on any machine.
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
export OMPI_MCA_rmaps_base_oversubscribe=1
# One BLAS thread per rank.
export OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1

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
run() {   # run NAME CASE NPROC [PETSC-OPTIONS...]: one PETSc run against the direct grid
    name=$1 case=$2 np=$3
    shift 3
    dir="$OUT/$name"
    t0=$(date +%s.%N)
    if ! mpirun -n "$np" "$ESGD" run "$case" --out "$dir" --format ascii --quiet \
            --solver petsc -- "$@" 2>"$dir.err"; then
        echo "FAIL $name: esgd run exited non-zero:"
        sed 's/^/    /' "$dir.err"
        fails=$((fails + 1))
        return
    fi
    t1=$(date +%s.%N)
    base=$(basename "$case" .json)
    if d=$(compare "$OUT/direct-$base/grid.xyz" "$dir/grid.xyz"); then
        printf 'ok   %-28s max |xyz - direct| %s  (%.2fs)\n' "$name" "$d" \
            "$(awk "BEGIN { print $t1 - $t0 }")"
    else
        echo "FAIL $name: max |xyz - direct| $d > $TOL"
        fails=$((fails + 1))
    fi
}

for case in examples/t2-p1.json examples/t3-p1.json examples/t5.json examples/split-saddle.json; do
    base=$(basename "$case" .json)
    "$ESGD" run "$case" --out "$OUT/direct-$base" --format ascii --quiet --solver direct
    run "$base-n1" "$case" 1
    run "$base-n2" "$case" 2
done
"$ESGD" run examples/t1.json --out "$OUT/direct-t1" --format ascii --quiet --solver direct
run "t1-n2-ilu-fails" examples/t1.json 2
# fallbacks FROM NAME MIN MAX: report.json's solver.krylov_fallbacks of run NAME
fallbacks() {
    if n=$(/usr/bin/python3 -c 'import json, sys; print(json.load(open(sys.argv[1]))["solver"]["krylov_fallbacks"])' \
            "$OUT/$1/report.json") && [ "$n" -ge "$2" ] && [ "$n" -le "$3" ]; then
        echo "ok   $1: the report counts $n switch(es) to MUMPS LU"
    else
        echo "FAIL $1: the report counts ${n:-no} switch(es) to MUMPS LU, expected $2..$3"
        fails=$((fails + 1))
    fi
}
fallbacks t1-n2-ilu-fails 1 99   # ILU(0) fails on T1's constraint rows: reported
fallbacks t2-p1-n2 0 0
run "t2-p1-n2-mumps" examples/t2-p1.json 2 -pc_type lu -pc_factor_mat_solver_type mumps
run "t5-n2-mumps" examples/t5.json 2 -pc_type lu -pc_factor_mat_solver_type mumps
# Every other example case converges under -n 2 to the direct grid too.
# T4 also with untangling off: the untangling stage (the same UMFPACK code
# on every rank, not the PETSc backend) is a non-convex minimization with
# several minima. With the default size term both runs reach the same one
# (7e-15); without it (untangle_size 0) they ended 6.6 apart.
sed 's/"solver": {/"solver": {"untangle": false, /' examples/t4.json >"$OUT/t4-elliptic.json"
grep -q '"untangle": false' "$OUT/t4-elliptic.json" || { echo "FAIL t4-elliptic: no solver object"; exit 1; }
for case in examples/*.json "$OUT/t4-elliptic.json"; do
    base=$(basename "$case" .json)
    [ -d "$OUT/direct-$base" ] && continue
    "$ESGD" run "$case" --out "$OUT/direct-$base" --format ascii --quiet --solver direct
    run "$base-n2" "$case" 2
done

if [ "$fails" -ne 0 ]; then
    echo "test_petsc: $fails failed"
    exit 1
fi
echo "test_petsc: all passed"
