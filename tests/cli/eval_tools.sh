#!/bin/sh
# eval_tools.sh - CLI tests of resplat-baseline and resplat-eval: exit codes and one-line messages,
# exact counts and seed determinism of fps and random, the measures printed for points and for
# splats (--measure, --json), 1 and 2 threads identical, coverage refused without splats.
# Run from the repository root with $BIN = directory of the programs (default bin).
BIN=${BIN:-bin}
BL=$BIN/resplat-baseline
EV=$BIN/resplat-eval
T=$(mktemp -d "${TMPDIR:-/tmp}/eval-tools-test.XXXXXX") || exit 1
trap 'rm -rf "$T"' EXIT
fails=0

. tests/cli/lib.sh   # fail, expect_error, header_count

# value NAME FILE: the value of line `NAME value` of resplat-eval's output.
value() { awk -v k="$1" '$1 == k { print $2 }' "$2"; }

"$BIN/resplat-gen" torus -n 6000 --seed 3 --normals -o "$T/in.ply" || { echo "resplat-gen failed"; exit 1; }

# resplat-baseline: usage errors, the methods listed, exact counts of fps and random
"$BL" -h >"$T/help" || fail "resplat-baseline -h exited non-zero"
for m in incremental hierarchical voxel fps random --seed; do grep -q -- "$m" "$T/help" || fail "-h does not list $m"; done
expect_error "$BL" nosuch --target 10 "$T/in.ply"
grep -q "fps, random" "$T/err" || fail "unknown method message: $(cat "$T/err")"
expect_error "$BL" random --target 10 --seed -3 "$T/in.ply"
expect_error "$BL" random --target 10 --seed 12x "$T/in.ply"
expect_error "$BL" fps --target 6001 "$T/in.ply" -o "$T/x.ply"
[ -e "$T/x.ply" ] && fail "a failed run left its output behind"
for m in fps random; do
    "$BL" $m --target 500 -q "$T/in.ply" -o "$T/$m.ply" 2>"$T/err" || fail "$m: $(cat "$T/err")"
    [ "$(header_count "$T/$m.ply")" = 500 ] || fail "$m: $(header_count "$T/$m.ply") points, not exactly 500"
done
"$BL" random --target 500 -q "$T/in.ply" -o "$T/r1.ply" || fail "random, default seed"
"$BL" random --target 500 -q --seed 1 "$T/in.ply" -o "$T/r2.ply" || fail "random --seed 1"
"$BL" random --target 500 -q --seed 2 "$T/in.ply" -o "$T/r3.ply" || fail "random --seed 2"
cmp -s "$T/r1.ply" "$T/r2.ply" || fail "random: the default seed is not 1"
cmp -s "$T/r1.ply" "$T/random.ply" || fail "random: same seed gave different output"
cmp -s "$T/r1.ply" "$T/r3.ply" && fail "random: different seeds gave identical output"
"$BL" fps --fraction 0.1 "$T/in.ply" -o "$T/f.ply" 2>"$T/err" || fail "fps --fraction"
grep -q "fps: 6000 points in, 600 points out" "$T/err" || fail "fps summary: $(cat "$T/err")"
grep -q "covering radius" "$T/err" || fail "fps summary names no covering radius: $(cat "$T/err")"

# resplat-eval on points: every measure but coverage, 1 and 2 threads identical
"$EV" "$T/in.ply" "$T/fps.ply" >"$T/e1" 2>"$T/err" || fail "resplat-eval on points: $(cat "$T/err")"
"$EV" -j 2 "$T/in.ply" "$T/fps.ply" >"$T/e2" || fail "resplat-eval -j 2"
cmp -s "$T/e1" "$T/e2" || fail "resplat-eval: 1 and 2 threads differ"
for k in delta_avg_norm plane_delta_avg_norm surface_mean curvature_contrast; do
    [ -n "$(value $k "$T/e1")" ] || fail "resplat-eval on points prints no $k"
done
[ -n "$(value coverage_max "$T/e1")" ] && fail "resplat-eval printed coverage for points"
[ "$(value original_points "$T/e1")" = 6000 ] && [ "$(value simplified_points "$T/e1")" = 500 ] ||
    fail "resplat-eval counts: $(head -n 2 "$T/e1" | tr '\n' ' ')"
awk '$1 == "delta_avg_norm" { exit !($2 > 0 && $2 < 0.05) }' "$T/e1" || fail "fps delta_avg_norm out of (0, 0.05)"
expect_error "$EV" --measure coverage "$T/in.ply" "$T/fps.ply"
grep -q "needs splats" "$T/err" || fail "coverage without splats: $(cat "$T/err")"
expect_error "$EV" --measure mls,bogus "$T/in.ply" "$T/fps.ply"
expect_error "$EV" "$T/does-not-exist.ply" "$T/fps.ply"

# resplat-eval on splats: coverage too; --measure picks, --json is one object
"$BIN/resplat" -q "$T/in.ply" -o "$T/s.ply" || fail "resplat"
"$EV" -j 2 --measure mls,coverage "$T/in.ply" "$T/s.ply" >"$T/es" || fail "resplat-eval on splats"
[ "$(value splats "$T/es")" = 1 ] || fail "splats not recognised"
[ -n "$(value coverage_mean "$T/es")" ] && [ -n "$(value delta_max "$T/es")" ] || fail "mls or coverage missing"
[ -n "$(value plane_delta_max "$T/es")" ] && fail "--measure mls,coverage printed the plane measure"
"$EV" --json --measure coverage "$T/in.ply" "$T/s.ply" >"$T/ej" || fail "resplat-eval --json"
[ "$(wc -l <"$T/ej")" -eq 1 ] && grep -q '^{"original_points": 6000, .*"coverage_max_norm": [0-9.e-]*, "coverage_mean_norm": [0-9.e-]*, .*"peak_rss_bytes": [0-9]*}$' "$T/ej" ||
    fail "--json output: $(cat "$T/ej")"

[ "$fails" -eq 0 ] || { echo "eval_tools.sh: $fails failures"; exit 1; }
echo "eval_tools.sh: ok"
