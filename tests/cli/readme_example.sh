#!/bin/sh
# README.md's library example (the C block after "<!-- example: quickstart.c -->"): it compiles without
# a warning against include/ and the built library, streams a generated cloud to the same bytes as the
# CLI with the same settings (from a file and from stdin), resamples it in memory to the same number of
# splats, and reports a missing input in one line naming the file, leaving no output.
# Run from the repository root; BUILD and BIN as tests/run.sh sets them.
BUILD=${BUILD:-build/release}
BIN=${BIN:-bin}
CC=${CC:-cc}
LIB="$BUILD/libresplat.a"
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
fail() { echo "FAIL: $*"; exit 1; }

# vertex_count FILE: the count of a PLY's vertex element (empty if FILE has no PLY header).
vertex_count() {
    [ "$(head -c 4 "$1")" = ply ] || return 0   # "ply\n" (the newline is cut by $(...))
    sed -n '/^end_header/q; s/^element vertex \([0-9][0-9]*\)$/\1/p' "$1"
}

[ -f "$LIB" ] || fail "no $LIB (build first: make -j2 all)"
awk '/^<!-- example: quickstart\.c -->$/ { m = 1; next }
     m == 1 && /^```c$/ { m = 2; next }
     m == 1 { exit }
     m == 2 && /^```$/ { exit }
     m == 2 { print }' README.md >"$T/quickstart.c"
[ -s "$T/quickstart.c" ] || fail "README.md has no \`\`\`c block right after <!-- example: quickstart.c -->"

# The sanitizer builds' library needs their runtime at link time (make ubsan exports CC and its checks).
san=
if [ -n "${RS_SANITIZE:-}" ]; then san="-fsanitize=$RS_SANITIZE"
elif nm "$LIB" 2>/dev/null | grep -q '__asan_'; then san="-fsanitize=address,undefined"; fi
# shellcheck disable=SC2046,SC2086
"$CC" -std=c11 -Wall -Wextra -Wpedantic -Werror $san -Iinclude "$T/quickstart.c" "$LIB" \
    $(pkg-config --libs libzstd libuv) -lm -lpthread -o "$T/quickstart" 2>"$T/cc.err" ||
    fail "README example does not compile: $(head -n 20 "$T/cc.err")"
Q="$T/quickstart"

"$BIN/resplat-gen" bump -n 30000 -o "$T/in.ply" || fail "resplat-gen"

# streaming, file to file: a PLY of splats, the summary on stderr, the CLI's bytes
"$Q" "$T/in.ply" "$T/out.ply" 2>"$T/err" || fail "example exits $?: $(cat "$T/err")"
[ -f "$T/out.ply" ] || fail "no output file"
n=$(vertex_count "$T/out.ply")
[ -n "$n" ] || fail "output has no PLY header: $(head -c 200 "$T/out.ply" | od -c | head -n 4)"
[ "$n" -gt 0 ] || fail "output holds no splat"
grep -qx "30000 points in, $n splats out" "$T/err" || fail "summary line: $(cat "$T/err")"
"$BIN/resplat" -q "$T/in.ply" -o "$T/cli.ply" --ratio 3% -j2 --memory 256M || fail "CLI run"
cmp -s "$T/out.ply" "$T/cli.ply" || fail "example and CLI (--ratio 3% -j2 --memory 256M) outputs differ"

# streaming from stdin ("-") gives the same bytes
"$Q" - "$T/stdin.ply" <"$T/in.ply" 2>"$T/err" || fail "example on stdin exits $?: $(cat "$T/err")"
cmp -s "$T/out.ply" "$T/stdin.ply" || fail "example: stdin and file outputs differ"

# in memory (-m): rs_cloud_load, rs_resample, rs_writer_*: a PLY with as many splats (one tile either way)
"$Q" -m "$T/in.ply" "$T/mem.ply" 2>"$T/err" || fail "example -m exits $?: $(cat "$T/err")"
m=$(vertex_count "$T/mem.ply")
[ "$m" = "$n" ] || fail "example -m: '$m' splats, streaming gave $n"

# errors: exit 1, one line naming the file (rs_ctx_last_error), no output left
for mode in "" -m; do
    # shellcheck disable=SC2086
    "$Q" $mode "$T/missing.ply" "$T/none.ply" 2>"$T/err"
    rc=$?
    mode=${mode:-(streaming)}
    [ "$rc" -eq 1 ] || fail "example $mode on a missing file exits $rc (want 1)"
    grep -q "^quickstart: .*missing\.ply" "$T/err" || fail "example $mode: error does not name the file: $(cat "$T/err")"
    [ "$(wc -l <"$T/err")" -eq 1 ] || fail "example $mode: error is not one line: $(cat "$T/err")"
    [ ! -e "$T/none.ply" ] || fail "example $mode: output left behind on error"
done
echo "README example: ok"
