#!/bin/sh
# cancel.sh - SIGTERM stops a run within a second wherever it lands: a one-tile run in its kNN and in
# its later stages, many tiles on two threads, and a million identical points. Each exits 2 within
# LIMIT seconds of the signal and leaves nothing in the temporary or the output directory. (Before:
# a stage polled the flag once per pool chunk, and with one thread a chunk is the whole tile, so the
# signal waited for the stage to end: 1 to 10 s; the identical points never stopped.)
# Run from the repository root with $BIN = directory of the programs (default bin).
BIN=${BIN:-bin}
LIMIT=1.0
T=$(mktemp -d "${TMPDIR:-/tmp}/cancel.XXXXXX") || exit 1
trap 'rm -rf "$T"' EXIT
fails=0
fail() { echo "FAIL: $*"; fails=$((fails + 1)); }
mkdir "$T/tmp" "$T/out"
# Sized so that every run still works when its signal comes (2M points: 5 s on many tiles, 2.5 s
# identical, on the idle 2-core machine; 1M finished before the signal there).
"$BIN/resplat-gen" sphere -n 2000000 --seed 4 -o "$T/sphere.ply" || fail "resplat-gen"
yes '1 2 3' | head -n 2000000 >"$T/same.xyz"

# stop NAME DELAY IN ARGS...: run resplat on IN, SIGTERM after DELAY s; exit 2 within LIMIT s, clean.
stop() {
    name=$1 delay=$2 in=$3
    shift 3
    "$BIN/resplat" -q --tmp "$T/tmp" "$@" "$in" -o "$T/out/o.ply" 2>"$T/err" &
    pid=$!
    sleep "$delay"
    t0=$(date +%s.%N)
    kill -TERM "$pid" 2>/dev/null || fail "$name: the run ended before the signal (make the input larger)"
    wait "$pid"
    rc=$?
    t1=$(date +%s.%N)
    took=$(awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.2f", b - a }')
    [ "$rc" -eq 2 ] || fail "$name: exit $rc, expected 2"
    awk -v t="$took" -v l="$LIMIT" 'BEGIN { exit !(t <= l) }' || fail "$name: stopped $took s after SIGTERM (limit $LIMIT s)"
    [ -z "$(ls -A "$T/out")" ] && [ -z "$(ls -A "$T/tmp")" ] || fail "$name: left $(ls -A "$T/out" "$T/tmp")"
    rm -rf "$T/out" "$T/tmp" && mkdir "$T/out" "$T/tmp"   # a failed case does not fail the next
}

stop "one tile, kNN" 2 "$T/sphere.ply" --memory 2G
stop "one tile, later stages" 5 "$T/sphere.ply" --memory 2G
stop "many tiles, two threads" 2 "$T/sphere.ply" -j2 --tile-points 50000
stop "identical points" 1 "$T/same.xyz"
[ "$fails" -eq 0 ] && echo "cancel: ok"
[ "$fails" -eq 0 ]
