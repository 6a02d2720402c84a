#!/bin/sh
# CLI tests of write errors in the temporary spill files (src/stream/spill.c): the one-line message
# names the file and the system's reason, and nothing is left in the temporary directory (before:
# "cannot write the temporary spill file", no path, no reason).
#   - RLIMIT_FSIZE (ulimit -f, SIGXFSZ ignored): the write fails with EFBIG, "file too large";
#   - ENOSPC on a 1 MiB tmpfs, where this process may mount one (root on Linux); else that part is
#     skipped and the last line says so.
# Run from the repository root.
BIN=${BIN:-bin}
T=$(mktemp -d)
M="$T/mnt"
cleanup() { mountpoint -q "$M" 2>/dev/null && umount "$M"; rm -rf "$T"; }
trap cleanup EXIT
fail() { echo "FAIL: $*"; exit 1; }
"$BIN/resplat-gen" scene -n 200000 --seed 3 -o "$T/in.ply" || fail "gen"
mkdir "$T/tmp" "$M" || fail "mkdir"

# the file-size limit (2000 kB: the input is read, the spool of about 4 MB is not written)
(trap '' XFSZ; ulimit -f 2000 && exec "$BIN/resplat" "$T/in.ply" --tmp "$T/tmp" -o "$T/o.ply") 2>"$T/err"; st=$?
[ "$st" -eq 1 ] || fail "file-size limit: exit $st (want 1): $(cat "$T/err")"
grep -Eq "^resplat: $T/tmp/spool.zst \(temporary, unlinked\): write of [0-9]+ bytes at byte [0-9]+: file too large$" "$T/err" \
    || fail "file-size limit: message: $(cat "$T/err")"
[ "$(wc -l <"$T/err")" -eq 1 ] || fail "file-size limit: not one line"
[ -z "$(ls -A "$T/tmp")" ] || fail "file-size limit: left in the temporary directory: $(ls -A "$T/tmp")"
[ ! -e "$T/o.ply" ] || fail "file-size limit: output left"

# a full file system
if ! mount -t tmpfs -o size=1M tmpfs "$M" 2>/dev/null; then
    echo "spill errors: ok (the ENOSPC part skipped: cannot mount a tmpfs here)"
    exit 0
fi
"$BIN/resplat" "$T/in.ply" --tmp "$M" -o "$T/o.ply" 2>"$T/err"; st=$?
[ "$st" -eq 1 ] || fail "ENOSPC: exit $st (want 1): $(cat "$T/err")"
grep -Eq "^resplat: $M/(spool|tiles).zst \(temporary, unlinked\): write of [0-9]+ bytes at byte [0-9]+: no space left on device$" "$T/err" \
    || fail "ENOSPC: message: $(cat "$T/err")"
[ -z "$(ls -A "$M")" ] || fail "ENOSPC: left in the temporary directory: $(ls -A "$M")"
[ ! -e "$T/o.ply" ] || fail "ENOSPC: output left"
echo "spill errors: ok (file-size limit and ENOSPC on a 1 MiB tmpfs)"
