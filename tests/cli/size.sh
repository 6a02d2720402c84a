#!/bin/sh
# CLI tests of the size options: --target, --ratio (F or F%), --max-error (E or E%), the default
# ratio, the paper's options selecting the paper's rule, bad values named. Run from the repository root.
BIN=${BIN:-bin}
R="$BIN/resplat"
G="$BIN/resplat-gen"
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
fail() { echo "FAIL: $*"; exit 1; }
splats() { sed -n 's/^resplat: [0-9]* points in, \([0-9]*\) splats out.*/\1/p' "$T/err"; }
run() { "$R" "$@" -o "$T/o.ply" 2>"$T/err" || fail "exit $?: $* :: $(cat "$T/err")"; }
within() { [ "$1" -ge $(($2 - $2 * $3 / 100)) ] && [ "$1" -le $(($2 + $2 * $3 / 100)) ]; }

"$G" bump -n 30000 -o "$T/b.ply" || fail "gen bump"
run "$T/b.ply"; n=$(splats); within "$n" 1500 3 || fail "default is not 5%: $n"
run "$T/b.ply" --ratio 2%; n=$(splats); within "$n" 600 3 || fail "--ratio 2%: $n"
run "$T/b.ply" --ratio 0.02; m=$(splats); [ "$m" -eq "$n" ] || fail "--ratio 0.02 != 2%: $m $n"
run "$T/b.ply" --target 1000 --ratio 10%; n=$(splats); within "$n" 1000 3 || fail "--target wins: $n"
run "$T/b.ply" --target 700 --tile-points 1500; n=$(splats); within "$n" 700 3 || fail "--target, tiles: $n"
run "$T/b.ply" --max-error 0.5%; a=$(splats)
run "$T/b.ply" --max-error 2%; b=$(splats)
[ "$b" -lt "$a" ] && [ "$b" -gt 0 ] || fail "larger --max-error, fewer splats: $a $b"
run "$T/b.ply" --max-cluster 30; p=$(splats)
run "$T/b.ply" --threshold 0.1; q=$(splats); [ "$p" -eq "$q" ] || fail "paper options alone: paper rule ($p $q)"
"$R" "$T/b.ply" --ratio 0 -o "$T/o.ply" 2>"$T/err" && fail "--ratio 0 accepted"
grep -q -- "--ratio" "$T/err" || fail "bad ratio not named"
"$R" "$T/b.ply" --max-error 150% -o "$T/o.ply" 2>"$T/err" && fail "--max-error 150% accepted"
"$R" "$T/b.ply" --target 1.5 -o "$T/o.ply" 2>"$T/err" && fail "--target 1.5 accepted"
grep -q -- "--target" "$T/err" || fail "bad target not named"
exit 0
