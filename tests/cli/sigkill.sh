#!/bin/sh
# sigkill.sh - SIGKILL in the partition pass and in the tile pass leaves nothing: no .NAME.tmp.*
# beside the output, no spill file and no directory in the temporary directory (before: both, the
# first up to the output's size). While the run goes on, both directories already look empty and
# the process holds its files open with no name (O_TMPFILE); Linux only (skipped elsewhere).
# Run from the repository root with $BIN = directory of the programs (default bin).
BIN=${BIN:-bin}
[ -d /proc/self/fd ] || { echo "sigkill: skipped (no /proc: the anonymous files are Linux's)"; exit 77; }
T=$(mktemp -d "${TMPDIR:-/tmp}/sigkill.XXXXXX") || exit 1
pid=
trap '[ -n "$pid" ] && kill -KILL "$pid" 2>/dev/null; rm -rf "$T"' EXIT
fails=0
fail() { echo "FAIL: $*"; fails=$((fails + 1)); }
mkdir "$T/tmp" "$T/out"
"$BIN/resplat-gen" scene -n 2000000 --seed 1 -o "$T/in.ply" || fail "resplat-gen"

# open_in DIR: true if $pid holds open a file that was in DIR (shown as "DIR/... (deleted)")
open_in() {
    for f in /proc/"$pid"/fd/*; do
        case $(readlink "$f" 2>/dev/null) in "$1"/*) return 0 ;; esac
    done
    return 1
}
# out_bytes: size of the output under construction (the open file of $pid in $T/out), or 0
out_bytes() {
    for f in /proc/"$pid"/fd/*; do
        case $(readlink "$f" 2>/dev/null) in "$T/out"/*) stat -L -c %s "$f" 2>/dev/null && return ;; esac
    done
    echo 0
}
# check_empty NAME: nothing in the output directory or the temporary directory
check_empty() {
    [ -z "$(ls -A "$T/out")" ] && [ -z "$(ls -A "$T/tmp")" ] || fail "$1: left $(ls -A "$T/out" "$T/tmp")"
}
# kill_run NAME: SIGKILL $pid, reap it, then nothing may be left
kill_run() {
    kill -KILL "$pid"
    wait "$pid"
    rc=$?
    pid=
    [ "$rc" -eq 137 ] || fail "$1: exit $rc, expected 137 (SIGKILL)"
    check_empty "$1 after SIGKILL"
}

# in the partition pass: blocked reading a pipe that has delivered part of the cloud (spool open)
{ head -c 20000000 "$T/in.ply"; sleep 2; } | "$BIN/resplat" -q --tmp "$T/tmp" - -o "$T/out/a.ply" &
pid=$!
i=0
while ! { open_in "$T/tmp" && open_in "$T/out"; } && [ $i -lt 100 ]; do sleep 0.05; i=$((i + 1)); done
open_in "$T/tmp" || fail "partition: no spill file open in the temporary directory"
open_in "$T/out" || fail "partition: no output under construction"
check_empty "partition, running"
kill_run "partition"
wait

# in the tile pass: once splats reach the output (TMPDIR, not --tmp, names the temporary directory;
# the --stats file is written only after the run)
TMPDIR="$T/tmp" "$BIN/resplat" -q -j2 "$T/in.ply" -o "$T/out/b.ply" --stats "$T/out/b.json" &
pid=$!
i=0
while [ "$(out_bytes)" -eq 0 ] && [ $i -lt 300 ]; do sleep 0.05; i=$((i + 1)); done
[ "$(out_bytes)" -gt 0 ] || fail "tiles: no splats written after 15 s"
open_in "$T/tmp" || fail "tiles: no spill file open in the temporary directory"
check_empty "tiles, running"
kill_run "tiles"

# a completed run still puts the file in place, with the old file's mode kept on replacement
printf 'old\n' >"$T/out/c.ply" && chmod 600 "$T/out/c.ply"
"$BIN/resplat-gen" sphere -n 20000 --seed 1 | "$BIN/resplat" -q --tmp "$T/tmp" - -o "$T/out/c.ply" --stats "$T/out/c.json" \
    || fail "complete run failed"
[ "$(head -c 3 "$T/out/c.ply")" = ply ] || fail "complete run: output not in place"
[ "$(stat -c %a "$T/out/c.ply")" = 600 ] || fail "complete run: mode $(stat -c %a "$T/out/c.ply"), expected 600"
grep -q '"splats"' "$T/out/c.json" || fail "complete run: no stats"
[ "$(ls -A "$T/out" | tr '\n' ' ')" = "c.json c.ply " ] && [ -z "$(ls -A "$T/tmp")" ] || fail "complete run: left $(ls -A "$T/out" "$T/tmp")"
[ "$fails" -eq 0 ] && echo "sigkill: ok (partition and tile passes)"
