#!/bin/sh
# esgd under valgrind (memcheck, full leak check) on a short daemon session:
# builtin solves through `esg solve`, a lattice streamed by esg-engine and a
# solve on it, status, a session that expires idle, --state-dir writes, a
# restart that restores them, then SIGTERM. Prints valgrind's leak and error
# summaries; exits non-zero on any error or definite/indirect/possible leak.
# Usage: scripts/valgrind-daemon.sh [BIN_DIR]   (default ./bin)
set -eu
BIN=${1:-./bin}
T=$(mktemp -d /tmp/esg_valgrind_XXXXXX)
EPID=
DPID=
# Only the children this script started, by pid.
trap '[ -n "$EPID" ] && kill $EPID 2>/dev/null; [ -n "$DPID" ] && kill $DPID 2>/dev/null; rm -rf "$T"' EXIT
EP="ipc://$T/esgd.sock"
VG="valgrind --tool=memcheck --leak-check=full --show-leak-kinds=definite,indirect,possible \
    --errors-for-leak-kinds=definite,indirect,possible --error-exitcode=3 --track-fds=no"

start() {   # $1: log
    rm -f "$T/ready"
    $VG --log-file="$T/$1" "$BIN/esgd" --bind "$EP" --ready-file "$T/ready" --threads 2 \
        --state-dir "$T/state" --session-idle 3 --quiet &
    DPID=$!
    i=0
    while [ ! -f "$T/ready" ]; do
        i=$((i + 1)); [ $i -lt 600 ] || { echo "esgd did not start"; exit 1; }
        sleep 0.1
    done
}
stop() {   # $1: log
    kill -TERM $DPID
    wait $DPID || { echo "esgd under valgrind exited $?"; cat "$T/$1"; exit 1; }
    DPID=
    grep -E "definitely lost|indirectly lost|possibly lost|still reachable|ERROR SUMMARY|All heap" "$T/$1"
}

start vg1.log
"$BIN/esg" --server "$EP" --timeout 120 solve examples/t0.json --out "$T/t0" > /dev/null
"$BIN/esg-engine" examples/t2-p1.json --server "$EP" --as lattice --lattice 41x21 \
    --session-file "$T/lat.json" --quiet > "$T/engine.log" 2>&1 &
EPID=$!
i=0
while [ ! -f "$T/lat.json" ]; do
    i=$((i + 1)); [ $i -lt 1200 ] || { echo "esg-engine did not start"; exit 1; }
    sleep 0.1
done
"$BIN/esg" --server "$EP" --timeout 300 --session-file "$T/lat.json" status > /dev/null
kill $EPID 2>/dev/null || true
wait $EPID 2>/dev/null || true
EPID=
# The t0 session of esg solve expires (--session-idle 3); the lattice
# session is kept alive by its status calls.
for i in 1 2 3 4 5; do
    "$BIN/esg" --server "$EP" --timeout 60 --session-file "$T/lat.json" status > /dev/null
    sleep 1
done
echo "== first daemon (solves, lattice, expiry, state writes)"
stop vg1.log
start vg2.log    # restores the lattice session from --state-dir
"$BIN/esg" --server "$EP" --timeout 60 --session-file "$T/lat.json" status > /dev/null
echo "== second daemon (restore from --state-dir)"
stop vg2.log

# T4 in process (esgd run): its elliptic grid folds, so the untangling
# stage runs too. Not through the daemon: under memcheck a 20 s T4 solve
# through the daemon went unanswered in 2 of 5 runs here. Afterwards every
# worker was idle and the client still waited. The likely cause: memcheck
# runs one thread at a time, so ZeroMQ's heartbeats (6 s) lapse and the
# connection drops with the answer. Natively the same solve takes 0.5 s.
$VG --log-file="$T/run-t4.log" "$BIN/esgd" run examples/t4.json --out "$T/t4" --quiet ||
    { echo "esgd run t4 under valgrind exited $?"; cat "$T/run-t4.log"; exit 1; }
echo "== esgd run examples/t4.json (untangled)"
grep -E "definitely lost|indirectly lost|possibly lost|still reachable|ERROR SUMMARY|All heap" "$T/run-t4.log"
