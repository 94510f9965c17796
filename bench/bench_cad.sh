#!/bin/sh
# bench_cad.sh [RUNS [DIMS...]]: OpenCASCADE's wing.brep through the whole
# chain (esg cad: read, sew, case; esg-occt serve: read, sew, serve; esg
# solve), with the faces served live (remote) and streamed as lattices,
# side by side, RUNS times each (default 3; medians) at each DIMS per face
# (default 41x21 161x81); then the Gmsh comparison (bench_cad_quality.py:
# Gmsh's transfinite mesh of the same faces at the same counts, default
# smoothing and 100 passes, beside ESG's grid). Figures only, never
# pass/fail. ESG_BIN: the programs (default bin). make bench-cad runs it.
set -eu
cd "$(dirname "$0")/.."
BIN=${ESG_BIN:-bin}
RUNS=${1:-3}
[ $# -gt 0 ] && shift
DIMS=${*:-41x21 161x81}
WING=/usr/share/opencascade/data/occ/wing.brep
LATTICE=401x401
GMSH=1 sh scripts/deps.sh
RUN=$(mktemp -d "${TMPDIR:-/tmp}/esg-bench-cad.XXXXXX")
EP="ipc://$RUN/esgd.sock"
DPID=""
EPID=""
cleanup() {
    [ -n "$EPID" ] && kill "$EPID" 2>/dev/null || true
    [ -n "$DPID" ] && kill "$DPID" 2>/dev/null || true
    rm -rf "$RUN"
}
trap cleanup EXIT
trap 'exit 1' INT TERM

now() { date +%s.%N; }
wait_for() {
    n=0
    while [ ! -s "$1" ]; do
        n=$((n + 1))
        [ "$n" -gt 600 ] && return 1
        sleep 0.05
    done
}
median() { sort -g | awk '{a[NR]=$1} END {print (NR % 2) ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2}'; }

"$BIN/esgd" --bind "$EP" --ready-file "$RUN/ready" --threads 2 --quiet 2>"$RUN/esgd.log" &
DPID=$!
wait_for "$RUN/ready" || { echo "bench_cad: esgd did not start" >&2; exit 1; }

# chain DIMS ROUTE OUT: one whole chain; prints "wall solve iterations".
chain() {
    rm -f "$RUN/s.json"
    t0=$(now)
    "$BIN/esg" cad "$WING" --dims "$1" -o "$RUN/case.json" -q
    if [ "$2" = remote ]; then
        "$BIN/esg-occt" serve "$WING" --server "$EP" --case "$RUN/case.json" --quiet \
            --session-file "$RUN/s.json" &
        EPID=$!
        wait_for "$RUN/s.json"
    else
        "$BIN/esg-occt" serve "$WING" --server "$EP" --case "$RUN/case.json" --quiet \
            --as lattice --lattice "$LATTICE" --session-file "$RUN/s.json"
    fi
    "$BIN/esg" --server "$EP" --timeout 600 solve "$RUN/case.json" --session-file "$RUN/s.json" \
        --out "$3" --progress none 2>"$RUN/solve.err" || { cat "$RUN/solve.err" >&2; exit 1; }
    t1=$(now)
    if [ -n "$EPID" ]; then
        kill "$EPID"
        wait "$EPID" || true
        EPID=""
    fi
    solve=$(sed -n 's/.*"timing":{[^}]*"total":\([0-9.e+-]*\).*/\1/p' "$3/report.json")
    iters=$(sed -n 's/.*"iterations":\([0-9]*\).*/\1/p' "$3/report.json" | head -1)
    echo "$(awk -v a="$t0" -v b="$t1" 'BEGIN {print b - a}') $solve $iters"
}

echo "wing.brep (4 faces, all 6 joins), whole chain: esg cad + esg-occt serve + esg solve;"
echo "lattice route: $LATTICE lattice per face; medians of $RUNS runs"
printf '%-8s %-8s %10s %10s %6s %12s\n' "per face" route "chain s" "newton s" iters "max |d xyz|"
for d in $DIMS; do
    for route in remote lattice; do
        : >"$RUN/t.$route"
        k=0
        while [ "$k" -lt "$RUNS" ]; do
            chain "$d" "$route" "$RUN/out-$d-$route" >>"$RUN/t.$route"
            k=$((k + 1))
        done
    done
    diff=$(/usr/bin/python3 - "$RUN/out-$d-remote" "$RUN/out-$d-lattice" <<'PY'
import json, sys
a, b = (json.load(open(p + "/report.json")) for p in sys.argv[1:3])
print("%.2g" % max(abs(x - y) for ba, bb in zip(a["blocks"], b["blocks"])
                   for x, y in zip(ba["xyz"], bb["xyz"])))
PY
)
    for route in remote lattice; do
        w=$(cut -d' ' -f1 "$RUN/t.$route" | median)
        s=$(cut -d' ' -f2 "$RUN/t.$route" | median)
        i=$(cut -d' ' -f3 "$RUN/t.$route" | median)
        printf '%-8s %-8s %10.3f %10.3f %6s %12s\n' "$d" "$route" "$w" "$s" "$i" \
            "$([ "$route" = lattice ] && echo "$diff" || echo -)"
    done
done
echo
# Quality: the default case (leading edges floating) and the same with every
# join fixed (--tangent 0), beside Gmsh.
for d in $DIMS; do
    mv "$RUN/out-$d-remote" "$RUN/le-floating"
    "$BIN/esg" cad "$WING" --dims "$d" --tangent 0 -o "$RUN/case.json" -q
    "$BIN/esg-occt" serve "$WING" --server "$EP" --case "$RUN/case.json" --quiet \
        --session-file "$RUN/s2.json" &
    EPID=$!
    wait_for "$RUN/s2.json"
    "$BIN/esg" --server "$EP" --timeout 600 solve "$RUN/case.json" --session-file "$RUN/s2.json" \
        --out "$RUN/le-fixed" --progress none 2>"$RUN/solve.err" || cat "$RUN/solve.err" >&2
    kill "$EPID"
    wait "$EPID" || true
    EPID=""
    rm -f "$RUN/s2.json"
    /usr/bin/python3 bench/bench_cad_quality.py "$WING" "$d" "$RUN/le-floating" "$RUN/le-fixed"
    rm -rf "$RUN/le-floating" "$RUN/le-fixed"
    echo
done
kill -TERM "$DPID"
wait "$DPID" || true
DPID=""
