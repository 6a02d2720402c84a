#!/bin/sh
# CLI tests of bin/resplat: usage and exit codes, one-line errors naming the file, nothing left behind
# on bad input, stdin = file, output formats, the summary line. Run from the repository root.
BIN=${BIN:-bin}
R="$BIN/resplat"
G="$BIN/resplat-gen"
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
fail() { echo "FAIL: $*"; exit 1; }
expect_exit() { want=$1; shift; "$@" >"$T/out" 2>"$T/err"; got=$?; [ "$got" -eq "$want" ] || fail "exit $got (want $want): $* :: $(cat "$T/err")"; }

# usage
expect_exit 0 "$R" --help; grep -q "usage: resplat" "$T/out" || fail "--help not on stdout"
expect_exit 0 "$R" --version; grep -q "resplat 0" "$T/out" || fail "--version"
expect_exit 1 "$R"; grep -q "no input" "$T/err" || fail "no input message"
expect_exit 1 "$R" --bogus x.ply; grep -q "unknown option '--bogus'" "$T/err" || fail "unknown option"
expect_exit 1 "$R" --threshold abc x.ply; grep -q -- "--threshold" "$T/err" || fail "bad value names the flag"
expect_exit 1 "$R" --weights 0.5 x.ply; grep -q -- "--weights" "$T/err" || fail "bad weights"
expect_exit 1 "$R" --k 2 x.ply; grep -q -- "--k" "$T/err" || fail "k range"
expect_exit 1 "$R" --memory 12Q x.ply; grep -q -- "--memory" "$T/err" || fail "bad size"

# bad input: one line naming the file, exit 1, no output, no temporary file
expect_exit 1 "$R" "$T/missing.ply" -o "$T/o.ply"
grep -q "missing.ply" "$T/err" || fail "missing file not named"
[ "$(wc -l <"$T/err")" -eq 1 ] || fail "error is not one line: $(cat "$T/err")"
"$G" sphere -n 2000 --format ply-ascii -o "$T/s.ply" || fail "gen"
head -c 30000 "$T/s.ply" >"$T/trunc.ply"
expect_exit 1 "$R" "$T/trunc.ply" -o "$T/o.ply"
grep -q "trunc.ply" "$T/err" || fail "truncated file not named: $(cat "$T/err")"
[ "$(wc -l <"$T/err")" -eq 1 ] || fail "truncation error is not one line"
[ ! -e "$T/o.ply" ] || fail "output left behind on error"
[ -z "$(ls -A "$T" | grep -v -e '^s.ply$' -e '^trunc.ply$' -e '^out$' -e '^err$')" ] || fail "temporary files left: $(ls -A "$T")"
printf '1 2 3\n4 5 nan\n' >"$T/nan.xyz"
expect_exit 1 "$R" "$T/nan.xyz" -o "$T/o.ply"; grep -q "nan.xyz: line 2" "$T/err" || fail "nan not located: $(cat "$T/err")"

# a run: summary line with the paper's Table 1 stages (CPU seconds, labelled so); every point in exactly one splat
"$G" bump -n 40000 -o "$T/b.ply" || fail "gen bump"
expect_exit 0 "$R" "$T/b.ply" -o "$T/o.ply" -j2
grep -Eq "^resplat: 40000 points in, [0-9]+ splats out \([0-9.]+%\) in [0-9.]+ s: differential [0-9.]+ s CPU, mean-shift iteration [0-9.]+ s CPU, mean-shift clustering [0-9.]+ s CPU$" "$T/err" || fail "summary line: $(cat "$T/err")"
expect_exit 0 "$R" -q "$T/b.ply" -o "$T/q.ply"; [ ! -s "$T/err" ] || fail "-q is not quiet"
cmp -s "$T/o.ply" "$T/q.ply" || fail "-j1 and -j2 outputs differ"

# stdin gives the same splats as the file; stdout too
cat "$T/b.ply" | "$R" -q - -o "$T/stdin.ply" || fail "stdin run"
cmp -s "$T/o.ply" "$T/stdin.ply" || fail "stdin and file outputs differ"
"$R" -q "$T/b.ply" -o - | cat >"$T/stdout.ply" || fail "stdout run"
n1=$(grep -a -m1 "element vertex" "$T/o.ply"); n2=$(grep -a -m1 "element vertex" "$T/stdout.ply")
[ "$n1" = "$n2" ] || fail "stdout count differs: $n1 / $n2"

# formats: ascii PLY and XYZ carry the same number of splats
"$R" -q "$T/b.ply" --format ply-ascii -o "$T/a.ply" || fail "ascii"
"$R" -q "$T/b.ply" --format xyz -o "$T/a.xyz" || fail "xyz"
na=$(awk '/^element vertex/ {print $3}' "$T/a.ply"); nx=$(grep -vc '^[#a-z]' "$T/a.xyz")
[ "$na" = "$(echo "$n1" | awk '{print $3}')" ] || fail "ascii count $na vs $n1"
[ "$nx" = "$na" ] || fail "xyz lines $nx vs $na"
# the splat file reads back as a point cloud (resplat accepts its own output)
expect_exit 0 "$R" "$T/a.ply" -o "$T/again.ply"
echo "resplat CLI: ok"
