#!/bin/sh
# make demo: start esgd on an ipc:// endpoint, solve every example case
# through it with builtin geometry, the T2 and T5 cases again with their
# surface served live by esg-engine (remote) and the T2 wings as streamed
# Hermite lattices, write each run's grid files and report into out/demo/,
# print a summary table, stop everything. Exits non-zero on any failure.
set -eu
cd "$(dirname "$0")/.."

BIN=${ESG_BIN:-bin}
OUT=${ESG_DEMO_OUT:-out/demo}
RUN=$(mktemp -d "${TMPDIR:-/tmp}/esg-demo.XXXXXX")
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

fail() {
    echo "demo: $*" >&2
    [ -f "$OUT/esgd.log" ] && sed 's/^/demo: esgd: /' "$OUT/esgd.log" >&2
    exit 1
}

# wait_for FILE SECONDS
wait_for() {
    n=0
    while [ ! -s "$1" ]; do
        n=$((n + 1))
        [ "$n" -gt $(($2 * 10)) ] && return 1
        sleep 0.1
    done
    return 0
}

rm -rf "$OUT"
mkdir -p "$OUT"
"$BIN/esgd" --bind "$EP" --ready-file "$RUN/ready" --threads 2 --quiet 2>"$OUT/esgd.log" &
DPID=$!
wait_for "$RUN/ready" 10 || fail "esgd did not start"
echo "demo: esgd $("$BIN/esgd" --version | cut -d' ' -f2-) listening on $EP"

ROWS="$RUN/rows"
: >"$ROWS"

# solve CASE GEOMETRY [esg-engine args]: one run into out/demo/NAME-GEOMETRY.
solve() {
    case_file=$1
    geom=$2
    shift 2
    name=$(basename "$case_file" .json)
    dir="$OUT/$name-$geom"
    session=""
    case "$geom" in
    builtin) ;;
    remote)
        "$BIN/esg-engine" "$case_file" --server "$EP" --as remote --quiet \
            --session-file "$RUN/$name-$geom.session" "$@" 2>>"$OUT/engine.log" &
        EPID=$!
        wait_for "$RUN/$name-$geom.session" 10 || fail "$name: esg-engine (remote) did not start"
        session="--session-file $RUN/$name-$geom.session"
        ;;
    lattice*)
        "$BIN/esg-engine" "$case_file" --server "$EP" --as lattice --quiet \
            --session-file "$RUN/$name-$geom.session" "$@" 2>>"$OUT/engine.log" ||
            fail "$name: esg-engine (lattice) failed"
        session="--session-file $RUN/$name-$geom.session"
        ;;
    esac
    # shellcheck disable=SC2086
    row=$("$BIN/esg" --server "$EP" solve "$case_file" --out "$dir" --quiet --summary $session) ||
        fail "$name ($geom): esg solve failed"
    if [ -n "$EPID" ]; then
        kill "$EPID"
        wait "$EPID" || fail "$name: esg-engine did not stop cleanly"
        EPID=""
    fi
    [ -s "$dir/report.json" ] && [ -s "$dir/grid.xyz" ] && [ -s "$dir/grid.vtm" ] ||
        fail "$name ($geom): missing output files in $dir"
    echo "$geom $row" >>"$ROWS"
}

for c in examples/*.json; do
    solve "$c" builtin
done
solve examples/t2-p1.json remote
solve examples/t2-p2.json remote
solve examples/t5-manual.json remote --transport json
solve examples/t2-p1.json lattice --lattice 201x101
solve examples/t2-p2.json lattice --lattice 201x101

kill -TERM "$DPID"
wait "$DPID" || fail "esgd did not exit cleanly on SIGTERM"
DPID=""

echo
printf '%-10s %-8s %-4s %5s %9s %9s %9s %8s %6s\n' case geometry conv iters "solve s" "total s" \
    "orth max" "skew max" folded
while read -r geom name conv iters tsolve twall orth skew folded; do
    printf '%-10s %-8s %-4s %5s %9s %9s %9s %8s %6s\n' "$name" "$geom" "$conv" "$iters" "$tsolve" \
        "$twall" "$orth" "$skew" "$folded"
done <"$ROWS"
echo
echo "demo: grids and reports in $OUT/ (grid.xyz Plot3D, grid.vtm VTK, report.json); esgd stopped"
