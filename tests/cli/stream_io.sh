#!/bin/sh
# stream_io.sh - CLI tests of the streaming engine: a file and the same bytes on stdin (plain and
# zstd-compressed) give byte-identical output, so do -j1 and -j2; stdout gets the same splats; files
# are gone afterwards; a budget below the minimum fails with one line and no output.
# Run from the repository root with $BIN = directory of the programs (default bin).
BIN=${BIN:-bin}
T=$(mktemp -d "${TMPDIR:-/tmp}/stream-io.XXXXXX") || exit 1
trap 'rm -rf "$T"' EXIT
fails=0
fail() { echo "FAIL: $*"; fails=$((fails + 1)); }
mkdir "$T/tmp"
R="$BIN/resplat --tile-points 2000 -q --tmp $T/tmp"

"$BIN/resplat-gen" bump -n 60000 --seed 4 -o "$T/in.ply" || fail "resplat-gen"
$R -j1 "$T/in.ply" -o "$T/a.ply" || fail "file input exited $?"
$R -j2 - -o "$T/b.ply" <"$T/in.ply" || fail "stdin input exited $?"
$R -j2 -f "$T/in.ply" -o - >"$T/c.ply" || fail "stdout output exited $?"
cmp -s "$T/a.ply" "$T/b.ply" || fail "stdin -j2 output differs from file -j1 output"
# a pipe gets the header without the padding comment of a seekable file: compare the bodies
n=$(head -c 4096 "$T/a.ply" | awk '/^element vertex /{print $3; exit}')
tail -c $((n * 72)) "$T/a.ply" >"$T/a.body"
tail -c $((n * 72)) "$T/c.ply" | cmp -s - "$T/a.body" || fail "stdout output differs from file output"
if command -v zstd >/dev/null 2>&1; then
    zstd -q -c "$T/in.ply" | $R -j2 - -o "$T/d.ply" || fail "zstd stdin exited $?"
    cmp -s "$T/a.ply" "$T/d.ply" || fail "zstd stdin output differs"
fi
head -c 4096 "$T/a.ply" | grep -q "^element vertex [1-9]" || fail "no splats in the output header"
[ -z "$(ls -A "$T/tmp")" ] || fail "temporary files left: $(ls -A "$T/tmp")"

# a budget below the minimum: exit 1, one line on stderr, no output
$BIN/resplat -q --memory 1M --tmp "$T/tmp" "$T/in.ply" -o "$T/small.ply" 2>"$T/err"
rc=$?
[ "$rc" -eq 1 ] || fail "--memory 1M exited $rc, expected 1"
[ "$(wc -l <"$T/err")" -eq 1 ] || fail "--memory 1M: stderr is not one line: $(cat "$T/err")"
[ -e "$T/small.ply" ] && fail "--memory 1M left an output file"
[ -z "$(ls -A "$T/tmp")" ] || fail "temporary files left after the failure"
[ "$fails" -eq 0 ]
