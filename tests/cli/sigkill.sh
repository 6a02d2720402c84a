#!/bin/sh
# sigkill.sh - SIGKILL in the partition pass and in the tile pass leaves nothing: no .NAME.tmp.*
# beside the output, no spill file and no directory in the temporary directory (before: both, the
# first up to the output's size). While the run goes on, both directories already look empty and
# the process holds its files open with no name (O_TMPFILE); Linux only (skipped elsewhere). Then
# the fallback with /proc/PID/fd hidden (root only, else that part is skipped and the last line
# says so): the output's temporary name is used and is what SIGKILL leaves; a completed run gives
# the same bytes.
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

# in the partition pass: blocked reading a FIFO that has delivered part of the cloud (spool open);
# this shell holds the FIFO open, so the run waits for more however slow the machine is
mkfifo "$T/fifo" || fail "mkfifo"
"$BIN/resplat" -q --tmp "$T/tmp" "$T/fifo" -o "$T/out/a.ply" &
pid=$!
exec 3>"$T/fifo"
head -c 20000000 "$T/in.ply" >&3
i=0
while ! { open_in "$T/tmp" && open_in "$T/out"; } && [ $i -lt 100 ]; do sleep 0.05; i=$((i + 1)); done
open_in "$T/tmp" || fail "partition: no spill file open in the temporary directory"
open_in "$T/out" || fail "partition: no output under construction"
check_empty "partition, running"
kill_run "partition"
exec 3>&-
rm -f "$T/fifo"

# in the tile pass: once a tile is committed (TMPDIR, not --tmp, names the temporary directory;
# the --stats file is written only after the run)
TMPDIR="$T/tmp" "$BIN/resplat" --progress -j2 "$T/in.ply" -o "$T/out/b.ply" --stats "$T/out/b.json" 2>"$T/progress" &
pid=$!
i=0
while ! grep -q "tiles [1-9]" "$T/progress" && [ $i -lt 400 ]; do sleep 0.05; i=$((i + 1)); done
grep -q "tiles [1-9]" "$T/progress" || fail "tiles: no tile committed after 20 s"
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

# the fallback, where the anonymous output cannot be linked: the process's /proc/PID/fd hidden by a
# tmpfs in a private mount namespace (root with unshare(1); hiding all of /proc would stop
# LeakSanitizer). The output has its temporary name beside it while running, which is what SIGKILL
# leaves there (documented), the spill files still none; a completed run leaves nothing.
mv "$T/out/c.ply" "$T/c.ply" && rm -f "$T/out"/*
noproc() { unshare -m sh -c 'mount -t tmpfs none /proc/$$/fd && exec "$0" "$@"' "$@"; }
fallback="fallback without /proc/PID/fd"
if ! noproc true 2>/dev/null; then
    fallback="the fallback part skipped: cannot hide /proc/PID/fd here (needs root and unshare)"
else
    # not through noproc: $! is then resplat itself (unshare and sh exec it)
    unshare -m sh -c 'mount -t tmpfs none /proc/$$/fd && exec "$0" "$@"' \
        "$BIN/resplat" -q --tmp "$T/tmp" "$T/in.ply" -o "$T/out/d.ply" &
    pid=$!
    i=0
    while [ -z "$(ls -A "$T/out")" ] && [ $i -lt 100 ]; do sleep 0.05; i=$((i + 1)); done
    case $(ls -A "$T/out") in .d.ply.tmp.??????) ;; *) fail "fallback: while running: $(ls -A "$T/out")" ;; esac
    kill -KILL "$pid"
    wait "$pid"
    rc=$?
    [ "$rc" -eq 137 ] || fail "fallback: exit $rc, expected 137 (SIGKILL)"
    [ "$(readlink /proc/$pid/exe 2>/dev/null)" = "" ] || fail "fallback: resplat still running"
    pid=
    case $(ls -A "$T/out") in .d.ply.tmp.??????) ;; *) fail "fallback: after SIGKILL: $(ls -A "$T/out")" ;; esac
    [ -z "$(ls -A "$T/tmp")" ] || fail "fallback: left in the temporary directory: $(ls -A "$T/tmp")"
    rm -f "$T/out"/.d.ply.tmp.*
    "$BIN/resplat-gen" sphere -n 20000 --seed 1 | noproc "$BIN/resplat" -q --tmp "$T/tmp" - -o "$T/out/e.ply" \
        || fail "fallback: complete run failed"
    [ "$(ls -A "$T/out")" = e.ply ] && [ -z "$(ls -A "$T/tmp")" ] || fail "fallback: left $(ls -A "$T/out" "$T/tmp")"
    cmp -s "$T/c.ply" "$T/out/e.ply" || fail "fallback: not the bytes of the nameless file's run"
fi
[ "$fails" -eq 0 ] && echo "sigkill: ok (partition and tile passes; $fallback)"
