#!/bin/sh
# CLI tests of the output format: chosen from the output name when --format is absent (.las -> LAS,
# .ply -> PLY, .xyz -> text); --format las to a pipe gives the bytes of the file; .laz and an unknown
# extension fail before any work with one line, leaving nothing (before: both wrote a PLY, exit 0).
# Run from the repository root.
BIN=${BIN:-bin}
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
fail() { echo "FAIL: $*"; exit 1; }
"$BIN/resplat-gen" sphere -n 20000 --seed 5 -o "$T/in.ply" || fail "gen"
mkdir "$T/tmp" "$T/out" || fail "mkdir"
export TMPDIR="$T/tmp"

"$BIN/resplat" -q "$T/in.ply" -o "$T/x.las" || fail "-o x.las"
[ "$(head -c 4 "$T/x.las")" = LASF ] || fail "x.las is not LAS"
"$BIN/resplat" -q "$T/in.ply" --format las -o - >"$T/pipe.las" || fail "--format las -o -"
cmp -s "$T/x.las" "$T/pipe.las" || fail "LAS to a pipe differs from LAS to a file"
"$BIN/resplat" -q "$T/in.ply" --format las -o "$T/named.out" || fail "--format las -o named.out"
cmp -s "$T/x.las" "$T/named.out" || fail "--format las with another extension differs"
"$BIN/resplat" -q "$T/x.las" -o "$T/back.ply" || fail "LAS output read as input"
"$BIN/resplat" -q "$T/in.ply" -o "$T/x.ply" || fail "-o x.ply"
[ "$(head -c 4 "$T/x.ply")" = "$(printf 'ply\n')" ] || fail "x.ply is not PLY"
"$BIN/resplat" -q "$T/in.ply" -o "$T/x.xyz" || fail "-o x.xyz"
awk 'NF != 15 { exit 1 }' "$T/x.xyz" || fail "x.xyz is not 15-column text"
[ -z "$(ls -A "$T/tmp")" ] || fail "left in the temporary directory: $(ls -A "$T/tmp")"

for name in x.laz X.LAZ x.unknown x.ply.zst; do
    "$BIN/resplat" "$T/in.ply" -o "$T/out/$name" 2>"$T/err"; st=$?
    [ "$st" -eq 1 ] || fail "$name: exit $st (want 1)"
    [ "$(wc -l <"$T/err")" -eq 1 ] || fail "$name: not one line: $(cat "$T/err")"
    grep -q "$name: " "$T/err" || fail "$name: message does not name the file: $(cat "$T/err")"
    [ -z "$(ls -A "$T/out")" ] || fail "$name: left $(ls -A "$T/out")"
    [ -z "$(ls -A "$T/tmp")" ] || fail "$name: left in the temporary directory"
done
"$BIN/resplat" "$T/in.ply" -o "$T/out/y.laz" 2>"$T/err"
grep -q "LASzip" "$T/err" || fail ".laz: the message does not say why: $(cat "$T/err")"
"$BIN/resplat" "$T/in.ply" --format las -o "$T/out/z.laz" 2>/dev/null && fail "--format las -o z.laz accepted"
[ -z "$(ls -A "$T/out")" ] || fail "--format las -o z.laz: left $(ls -A "$T/out")"
# an extent that 32 bits at 0.1 mm cannot hold: a coarser scale, named in a warning
awk 'BEGIN { for (i = 0; i < 3000; i++) printf "%.3f %.3f 0\n", (i % 2) * 1e7 + (i % 50) * 0.1, int(i / 50) * 0.1 }' >"$T/far.xyz"
"$BIN/resplat" "$T/far.xyz" -o "$T/out/far.las" 2>"$T/err" || fail "far.las: $(cat "$T/err")"
grep -q "^resplat: warning: .*far.las: LAS scale 0.01 used (the extent" "$T/err" || fail "far.las: no scale warning: $(cat "$T/err")"
"$BIN/resplat" "$T/in.ply" -o "$T/out/near.las" 2>"$T/err" || fail "near.las: $(cat "$T/err")"
! grep -q "LAS scale" "$T/err" || fail "near.las: a scale warning at 0.0001: $(cat "$T/err")"
echo "las_out: ok"
