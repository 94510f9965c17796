#!/bin/sh
# make demo: start esgd on an ipc:// endpoint, solve every example case
# (examples/*.json, so new cases join by themselves) through it with builtin
# geometry, the T2 and T5 cases again with their surface served live by
# esg-engine (remote) and the T2 wings as streamed Hermite lattices, T2 once
# more from the Python engine (client/python), write each run's grid files
# and report into out/demo/, draw a picture of every example's grid into
# doc/gallery/<case>.png (f+g shading), plus one (u,v) plane and one
# quality-shaded picture, grid OpenCASCADE's wing.brep through esg cad
# and esg-occt into out/demo/wing-brep/ (doc/gallery/wing-brep.png), print
# a summary table, stop everything.
#
# Exit status: 0 when every run wrote its grid files and every picture was
# drawn, even if some case did not converge (its row says "no" and the
# demo names it at the end: an unconverged grid is a result worth looking
# at); 1 on a real failure: the daemon or an engine did not start or stop,
# a case was refused or failed otherwise (singular, degenerate, engine
# error), files or pictures missing. A failing case does not stop the
# others: the table is always complete.
set -eu
cd "$(dirname "$0")/.."

BIN=${ESG_BIN:-bin}
OUT=${ESG_DEMO_OUT:-out/demo}
GALLERY=${ESG_GALLERY:-doc/gallery}
PYTHON=${ESG_PYTHON:-/usr/bin/python3}
EXAMPLES=${ESG_EXAMPLES:-examples}   # the cases solved and drawn: $EXAMPLES/*.json
SIZE=800x600     # gallery pictures; SMALL when that is 200 kB or more
SMALL=640x480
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

# fatal MESSAGE: the demo cannot go on (the daemon is gone, say).
fatal() {
    echo "demo: $*" >&2
    [ -f "$OUT/esgd.log" ] && sed 's/^/demo: esgd: /' "$OUT/esgd.log" >&2
    exit 1
}

FAILED=""
UNCONVERGED=""
# failed WHAT MESSAGE: a real failure of one run; the demo goes on.
failed() {
    echo "demo: $1: $2" >&2
    FAILED="$FAILED $1"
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

# stop_engine WHAT: SIGTERM the remote engine, which must exit 0.
stop_engine() {
    if [ -n "$EPID" ]; then
        kill "$EPID" 2>/dev/null || true
        wait "$EPID" || failed "$1" "the engine did not stop cleanly (see $OUT/engine.log)"
        EPID=""
    fi
}

rm -rf "$OUT"
mkdir -p "$OUT" "$GALLERY"
"$BIN/esgd" --bind "$EP" --ready-file "$RUN/ready" --threads 2 --quiet 2>"$OUT/esgd.log" &
DPID=$!
wait_for "$RUN/ready" 10 || fatal "esgd did not start"
echo "demo: esgd $("$BIN/esgd" --version | cut -d' ' -f2-) listening on $EP"

ROWS="$RUN/rows"
: >"$ROWS"

# solve CASE GEOMETRY [engine args]: one run into out/demo/NAME-GEOMETRY.
# GEOMETRY: builtin, remote and lattice (bin/esg-engine), python (the
# Python engine, remote), brep (bin/esg-occt serving $CAD_MODEL, remote).
# Adds a row to the table; never exits.
solve() {
    case_file=$1
    geom=$2
    shift 2
    name=$(basename "$case_file" .json)
    what="$name ($geom)"
    dir="$OUT/$name-$geom"
    sfile="$RUN/$name-$geom.session"
    session=""
    case "$geom" in
    builtin) ;;
    remote | python | brep)
        if [ "$geom" = brep ]; then
            # a CAD model's faces, served live by bin/esg-occt
            "$BIN/esg-occt" serve "$CAD_MODEL" --server "$EP" --case "$case_file" --quiet \
                --session-file "$sfile" 2>>"$OUT/engine.log" &
        elif [ "$geom" = python ]; then
            "$PYTHON" client/python/esg_engine.py "$case_file" --server "$EP" --as remote \
                --quiet --session-file "$sfile" "$@" 2>>"$OUT/engine.log" &
        else
            "$BIN/esg-engine" "$case_file" --server "$EP" --as remote --quiet \
                --session-file "$sfile" "$@" 2>>"$OUT/engine.log" &
        fi
        EPID=$!
        if ! wait_for "$sfile" 10; then
            stop_engine "$what"
            failed "$what" "the engine did not start (see $OUT/engine.log)"
            echo "$geom $name FAIL - - - - - -" >>"$ROWS"
            return 0
        fi
        session="--session-file $sfile"
        ;;
    lattice)
        if ! "$BIN/esg-engine" "$case_file" --server "$EP" --as lattice --quiet \
            --session-file "$sfile" "$@" 2>>"$OUT/engine.log"; then
            failed "$what" "esg-engine (lattice) failed (see $OUT/engine.log)"
            echo "$geom $name FAIL - - - - - -" >>"$ROWS"
            return 0
        fi
        session="--session-file $sfile"
        ;;
    esac
    rc=0
    # shellcheck disable=SC2086
    row=$("$BIN/esg" --server "$EP" solve "$case_file" --out "$dir" --quiet --summary \
        $session 2>"$RUN/esg.err") || rc=$?
    stop_engine "$what"
    if [ "$rc" -eq 0 ] && [ -s "$dir/grid.xyz" ] && [ -s "$dir/grid.vtm" ]; then
        echo "$geom $row" >>"$ROWS"
    elif [ "$rc" -eq 1 ] && [ -s "$dir/grid.xyz" ] && grep -q '"converged":false' "$dir/report.json"; then
        # Not converged: esg solve still wrote the grid and the report.
        iters=$(sed -n 's/.*"iterations":\([0-9]*\).*/\1/p' "$dir/report.json")
        echo "$geom $name no ${iters:-?} - - - - -" >>"$ROWS"
        UNCONVERGED="$UNCONVERGED $what"
        sed 's/^/demo: /' "$RUN/esg.err" >&2
    else
        sed 's/^/demo: /' "$RUN/esg.err" >&2
        failed "$what" "esg solve failed (exit $rc)"
        echo "$geom $name FAIL - - - - - -" >>"$ROWS"
    fi
}

# picture NAME DIR [esg plot options]: doc/gallery/NAME.png from a run.
PICTURES=""
picture() {
    png="$GALLERY/$1.png"
    dir=$2
    shift 2
    if [ ! -s "$dir/grid.xyz" ]; then
        return 0   # the run failed, and said so
    fi
    if "$BIN/esg" plot "$dir" --png "$png" --size "$SIZE" "$@" 2>"$RUN/plot.err"; then
        # Pictures are committed: a dense grid draws again smaller.
        if [ "$(wc -c <"$png")" -ge 200000 ]; then
            "$BIN/esg" plot "$dir" --png "$png" --size "$SMALL" "$@" 2>"$RUN/plot.err" ||
                failed "$1.png" "esg plot failed"
        fi
        PICTURES="$PICTURES $png"
    else
        sed 's/^/demo: /' "$RUN/plot.err" >&2
        failed "$1.png" "esg plot failed"
    fi
}

for c in "$EXAMPLES"/*.json; do
    solve "$c" builtin
    picture "$(basename "$c" .json)" "$OUT/$(basename "$c" .json)-builtin"
done
solve examples/t2-p1.json remote
solve examples/t2-p2.json remote
solve examples/t5-manual.json remote --transport json
solve examples/t2-p1.json lattice --lattice 201x101
solve examples/t2-p2.json lattice --lattice 201x101
if "$PYTHON" -c 'import zmq' 2>/dev/null; then
    solve examples/t2-p1.json python
else
    echo "demo: note: $PYTHON has no zmq (apt-get install python3-zmq): Python engine skipped" >&2
fi
# A CAD model end to end: OpenCASCADE's sample wing.brep (four unsewn
# B-spline faces), sewn and turned into a case by esg cad, its faces served
# live by esg-occt, solved, checked against OCCT's surfaces, drawn.
WING=/usr/share/opencascade/data/occ/wing.brep
if [ -f "$WING" ]; then
    if "$BIN/esg" cad "$WING" --dims 41x21 -o "$RUN/wing.json" \
        --map "$RUN/wing.map.json" 2>"$OUT/cad.log"; then
        CAD_MODEL=$WING solve "$RUN/wing.json" brep
        if [ -s "$OUT/wing-brep/report.json" ]; then
            cp "$RUN/wing.json" "$RUN/wing.map.json" "$OUT/wing-brep/"
            cp "$OUT/cad.log" "$OUT/wing-brep/cad.log"
            "$BIN/esg-occt" check "$WING" "$OUT/wing-brep" >"$OUT/wing-brep/check.log" 2>&1 ||
                failed "wing (brep)" "nodes off the OCCT surfaces (see $OUT/wing-brep/check.log)"
            picture wing-brep "$OUT/wing-brep" --az -130 --el 35
        fi
    else
        failed "wing (brep)" "esg cad failed (see $OUT/cad.log)"
    fi
else
    echo "demo: note: $WING missing (apt-get install occt-misc): CAD demo skipped" >&2
fi
# The thesis compares the parameters before and after; and grid quality.
[ -f examples/t5.json ] && picture t5-uv "$OUT/t5-builtin" --uv
[ -f examples/t5.json ] && picture t5-quality "$OUT/t5-builtin" --color quality
# T4 in the parameter plane: the slot and the untangled cells in it.
[ -f examples/t4.json ] && picture t4-uv "$OUT/t4-builtin" --uv --color quality

kill -TERM "$DPID"
wait "$DPID" || fatal "esgd did not exit cleanly on SIGTERM"
DPID=""

echo
printf '%-13s %-8s %-4s %5s %9s %9s %9s %8s %6s\n' case geometry conv iters "solve s" "total s" \
    "orth max" "skew max" folded
while read -r geom name conv iters tsolve twall orth skew folded; do
    printf '%-13s %-8s %-4s %5s %9s %9s %9s %8s %6s\n' "$name" "$geom" "$conv" "$iters" \
        "$tsolve" "$twall" "$orth" "$skew" "$folded"
done <"$ROWS"
echo
echo "demo: grids and reports in $OUT/ (grid.xyz Plot3D, grid.vtm VTK, report.json); esgd stopped"
echo "demo: $(echo "$PICTURES" | wc -w) pictures in $GALLERY/ (PNG, 800x600 or 640x480): $(ls "$GALLERY" | tr '\n' ' ')"
[ -z "$UNCONVERGED" ] || echo "demo: did not converge (grids written, exit status 0):$UNCONVERGED"
if [ -n "$FAILED" ]; then
    echo "demo: FAILED:$FAILED" >&2
    exit 1
fi
