#!/bin/sh
# stream_sigint.sh - SIGINT in the middle of a run (while tiles are processed, and while blocked
# reading a pipe) exits 2 and leaves no temporary file and nothing at the output path.
# Run from the repository root with $BIN = directory of the programs (default bin).
BIN=${BIN:-bin}
T=$(mktemp -d "${TMPDIR:-/tmp}/stream-int.XXXXXX") || exit 1
trap 'rm -rf "$T"' EXIT
fails=0
fail() { echo "FAIL: $*"; fails=$((fails + 1)); }
mkdir "$T/tmp" "$T/out"
"$BIN/resplat-gen" sphere -n 400000 --seed 2 -o "$T/in.ply" || fail "resplat-gen"

# check_clean NAME: nothing in the output directory or the temporary directory
check_clean() {
    [ -z "$(ls -A "$T/out")" ] && [ -z "$(ls -A "$T/tmp")" ] || fail "$1: left $(ls -A "$T/out" "$T/tmp")"
}

# during the tiles
"$BIN/resplat" -q -j2 --tile-points 4000 --tmp "$T/tmp" "$T/in.ply" -o "$T/out/a.ply" &
pid=$!
sleep 1
kill -INT "$pid"
wait "$pid"
rc=$?
[ "$rc" -eq 2 ] || fail "SIGINT during tiles: exit $rc, expected 2"
check_clean "SIGINT during tiles"

# blocked on a pipe that has delivered part of the cloud, also the output to a pipe
(head -c 1000000 "$T/in.ply"; sleep 3) | "$BIN/resplat" -q --tmp "$T/tmp" - -o - >"$T/pipe.out" &
pid=$!   # the last command of the pipeline
sleep 1
kill -INT "$pid"
wait "$pid"
rc=$?
[ "$rc" -eq 2 ] || fail "SIGINT on a pipe: exit $rc, expected 2"
wait
[ -s "$T/pipe.out" ] && fail "SIGINT on a pipe: something was written to stdout"
check_clean "SIGINT on a pipe"

# SIGTERM behaves the same
"$BIN/resplat" -q --tile-points 4000 --tmp "$T/tmp" "$T/in.ply" -o "$T/out/b.ply" &
pid=$!
sleep 1
kill -TERM "$pid"
wait "$pid"
rc=$?
[ "$rc" -eq 2 ] || fail "SIGTERM: exit $rc, expected 2"
check_clean "SIGTERM"
[ "$fails" -eq 0 ]
