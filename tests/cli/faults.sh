#!/bin/sh
# CLI tests of faults around the run: a reader that closes the output pipe early gets exit 1, one
# line naming the broken pipe, and nothing left in the temporary directory (before: SIGPIPE killed
# resplat and left an empty resplat-XXXXXX directory); an output path naming the input is refused
# with one line and the input stays intact. Run from the repository root.
BIN=${BIN:-bin}
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
fail() { echo "FAIL: $*"; exit 1; }
"$BIN/resplat-gen" scene -n 200000 --seed 3 -o "$T/in.ply" || fail "gen"
mkdir "$T/tmp" || fail "mkdir"

# closed output pipe
# 50% of 200k points is about 7 MB of splats, more than any pipe buffer holds (1 MiB), so the write
# fails whatever the timing
{ TMPDIR="$T/tmp" "$BIN/resplat" "$T/in.ply" --ratio 50% -o - 2>"$T/err"; echo $? >"$T/status"; } | head -c 100 >/dev/null
[ "$(cat "$T/status")" -eq 1 ] || fail "closed pipe: exit $(cat "$T/status") (want 1): $(cat "$T/err")"
grep -q "Broken pipe" "$T/err" || fail "closed pipe: message does not say so: $(cat "$T/err")"
[ "$(wc -l <"$T/err")" -eq 1 ] || fail "closed pipe: not one line: $(cat "$T/err")"
[ -z "$(ls -A "$T/tmp")" ] || fail "closed pipe: left in the temporary directory: $(ls -A "$T/tmp")"

# output = input
cp "$T/in.ply" "$T/keep.ply" || fail "cp"
"$BIN/resplat" "$T/in.ply" -o "$T/in.ply" 2>"$T/err"; st=$?
[ "$st" -eq 1 ] || fail "output = input: exit $st (want 1)"
grep -q "in.ply: the output is the input file" "$T/err" || fail "output = input: message: $(cat "$T/err")"
cmp -s "$T/in.ply" "$T/keep.ply" || fail "output = input: the input was changed"
ln "$T/in.ply" "$T/link.ply" 2>/dev/null && {
    "$BIN/resplat" "$T/in.ply" -o "$T/link.ply" 2>"$T/err" && fail "output = input through a hard link accepted"
    cmp -s "$T/in.ply" "$T/keep.ply" || fail "hard link: the input was changed"
}
# coordinates beyond the range: one line naming the file and the point, nothing written (before: a
# span beyond the double range crashed the grid with SIGSEGV; a sphere scaled by 1e300 gave NaN splats)
printf '1e308 0 0\n-1e308 1 1\n' >"$T/huge.xyz"
awk 'BEGIN { srand(1); for (i = 0; i < 500; i++) { z = 2 * rand() - 1; t = 6.2831853 * rand(); r = sqrt(1 - z * z);
             printf "%.17g %.17g %.17g\n", 1e300 * r * cos(t), 1e300 * r * sin(t), 1e300 * z } }' >"$T/big.xyz"
for f in huge big; do
    TMPDIR="$T/tmp" "$BIN/resplat" "$T/$f.xyz" -o "$T/$f.ply" 2>"$T/err"; st=$?
    [ "$st" -eq 1 ] || fail "$f.xyz: exit $st (want 1)"
    grep -q "$f.xyz: point 0: coordinate .* out of range" "$T/err" || fail "$f.xyz: message: $(cat "$T/err")"
    [ ! -e "$T/$f.ply" ] || fail "$f.xyz: output written"
    [ -z "$(ls -A "$T/tmp")" ] || fail "$f.xyz: left in the temporary directory"
done
# coincident points: 200k copies of one point finish in a few seconds and give finite splats (before:
# the kNN, the fit sets' radius queries and their sorting took time quadratic in the copies, 10k
# copies 16 s, 200k never finished); the limit leaves a margin of about ten over a release build
yes '1 2 3' | head -n 200000 >"$T/same.xyz"
t0=$(date +%s.%N)
limit=; command -v timeout >/dev/null 2>&1 && limit="timeout -k 1 30"
$limit "$BIN/resplat" -q --format xyz "$T/same.xyz" -o "$T/same.out"; st=$?
t1=$(date +%s.%N)
[ "$st" -eq 0 ] || fail "200k identical points: exit $st"
awk -v a="$t0" -v b="$t1" 'BEGIN { exit !(b - a < 10) }' || fail "200k identical points: $(awk -v a="$t0" -v b="$t1" 'BEGIN { print b - a }') s"
grep -qi "nan\|inf" "$T/same.out" && fail "200k identical points: non-finite splats"
[ -s "$T/same.out" ] || fail "200k identical points: no splats"
echo "faults: ok"
