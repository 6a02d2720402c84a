#!/bin/sh
# make install / uninstall into a scratch prefix: a small C program built with `pkg-config --cflags
# --libs resplat` resamples an in-memory cloud against the shared library (soname libresplat.so.MAJOR)
# and, linked with `pkg-config --static`, against the static one; libpng reaches resplat-render alone;
# each man page renders (if man(1) is here); DESTDIR stages under another root; uninstall removes every
# file install put. Reuses the objects already built (the nested make links and copies only).
# Run from the repository root; BUILD and BIN as tests/run.sh sets them (a `make asan` run passes its
# config to the nested make through MAKEFLAGS).
BUILD=${BUILD:-build/release}
BIN=${BIN:-bin}
CC=${CC:-cc}
MAKE=${MAKE:-make}
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
fail() { echo "FAIL: $*"; exit 1; }
command -v pkg-config >/dev/null 2>&1 || { echo "install.sh: skipped (no pkg-config)"; exit 77; }
command -v readelf >/dev/null 2>&1 || { echo "install.sh: skipped (no readelf: binutils)"; exit 77; }

P="$T/prefix"
"$MAKE" --no-print-directory -s install PREFIX="$P" BUILD="$BUILD" BIN="$BIN" >"$T/make.out" 2>&1 ||
    fail "make install: $(tail -n 20 "$T/make.out")"
ver=$(sed -n 's/^#define RS_VERSION_STRING "\([0-9.]*\)"/\1/p' include/resplat.h)
major=${ver%%.*}
minor=${ver#*.}; minor=${minor%%.*}
for f in bin/resplat bin/resplat-eval bin/resplat-baseline lib/libresplat.a "lib/libresplat.so.$major.$minor" \
    "lib/libresplat.so.$major" lib/libresplat.so lib/pkgconfig/resplat.pc include/resplat.h include/resplat_tools.h \
    share/man/man1/resplat.1 share/man/man1/resplat-eval.1 share/man/man1/resplat-baseline.1; do
    [ -e "$P/$f" ] || fail "make install did not put $f"
done
readelf -d "$P/lib/libresplat.so.$major.$minor" | grep -q "SONAME.*\[libresplat\.so\.$major\]" ||
    fail "soname: $(readelf -d "$P/lib/libresplat.so.$major.$minor" | grep SONAME)"
[ "$(readlink "$P/lib/libresplat.so")" = "libresplat.so.$major" ] &&
    [ "$(readlink "$P/lib/libresplat.so.$major")" = "libresplat.so.$major.$minor" ] || fail "library symlinks"
# libpng: resplat-render's alone
for f in "$P"/bin/* "$P/lib/libresplat.so.$major.$minor"; do
    case "$f" in */resplat-render) want=1 ;; *) want=0 ;; esac
    got=$(readelf -d "$f" | grep -c 'NEEDED.*libpng')
    [ "$got" -eq "$want" ] || fail "$f: libpng NEEDED $got times (want $want)"
done
grep -q png "$P/lib/pkgconfig/resplat.pc" && fail "resplat.pc names libpng"

# The program: a noisy 60x60 grid on a paraboloid, resampled in memory to 5%.
cat >"$T/prog.c" <<'EOF'
#include <stdio.h>
#include <stdlib.h>
#include "resplat.h"
int main(void)
{
    enum { SIDE = 60, N = SIDE * SIDE };
    double *xyz = malloc(3 * N * sizeof *xyz);
    for (int i = 0; xyz && i < N; i++) {
        double x = (i % SIDE) / (double)SIDE, y = (i / SIDE) / (double)SIDE;
        xyz[3 * i] = x, xyz[3 * i + 1] = y, xyz[3 * i + 2] = x * x + 0.5 * y * y;
    }
    rs_ctx *ctx = NULL;
    rs_result res = {0};
    rs_tile tile = {{xyz, NULL, N}, N};
    int rc = xyz ? rs_ctx_create(&ctx) : RS_ENOMEM;
    if (rc == 0) rc = rs_resample(ctx, &tile, &res);
    size_t n = res.splat_count;
    printf("%s %zu\n", rc ? rs_ctx_last_error(ctx) : "splats", n);
    rs_result_free(&res);
    rs_ctx_free(ctx);
    free(xyz);
    return rc != 0 || n == 0;
}
EOF
# The asan build's library needs the sanitizers' runtime at link time.
san=   # a sanitizer build's library needs its runtime at link time (make ubsan exports its checks)
if [ -n "${RS_SANITIZE:-}" ]; then san="-fsanitize=$RS_SANITIZE"
elif nm "$P/lib/libresplat.a" 2>/dev/null | grep -q '__asan_'; then san="-fsanitize=address,undefined"; fi
export PKG_CONFIG_PATH="$P/lib/pkgconfig"
pkg-config --exists resplat || fail "pkg-config does not find resplat.pc: $(pkg-config --print-errors --exists resplat 2>&1)"
[ "$(pkg-config --modversion resplat)" = "$ver" ] || fail "resplat.pc version $(pkg-config --modversion resplat)"
# shellcheck disable=SC2046,SC2086
"$CC" -std=c99 -Wall -Wextra -Werror $san "$T/prog.c" $(pkg-config --cflags --libs resplat) -o "$T/shared" 2>"$T/cc.err" ||
    fail "build against the shared library: $(cat "$T/cc.err")"
readelf -d "$T/shared" | grep -q "NEEDED.*\[libresplat\.so\.$major\]" || fail "the program does not need libresplat.so.$major"
out=$(LD_LIBRARY_PATH="$P/lib" "$T/shared") || fail "shared run: $out"
want=$(echo "$out" | sed -n 's/^splats \([0-9][0-9]*\)$/\1/p')
[ "$want" -ge 150 ] && [ "$want" -le 210 ] || fail "shared run: '$out' (about 180 splats expected)"
LD_LIBRARY_PATH="$P/lib" ldd "$T/shared" 2>/dev/null | grep -q "libresplat.so.$major => $P/lib/" ||
    fail "the installed library was not the one loaded: $(LD_LIBRARY_PATH="$P/lib" ldd "$T/shared")"
# static: the archive by name, the private requirements from --static
libs=$(pkg-config --static --libs resplat | sed 's/-lresplat\b/-l:libresplat.a/')
# shellcheck disable=SC2046,SC2086
"$CC" -std=c99 -Wall -Wextra -Werror $san "$T/prog.c" $(pkg-config --cflags resplat) $libs -o "$T/static" 2>"$T/cc.err" ||
    fail "static build with pkg-config --static: $(cat "$T/cc.err")"
readelf -d "$T/static" | grep -q 'NEEDED.*libresplat' && fail "the static program needs libresplat.so"
[ "$("$T/static")" = "$out" ] || fail "static and shared programs differ: $("$T/static") / $out"

# man pages: of this version, rendered without a warning
for m in resplat resplat-eval resplat-baseline; do
    grep -q "^\.TH .* \"resplat $ver\" " "man/$m.1" || fail "man/$m.1: .TH does not give resplat $ver"
done
if command -v man >/dev/null 2>&1; then
    for m in resplat resplat-eval resplat-baseline; do
        MANWIDTH=80 man -l "$P/share/man/man1/$m.1" >"$T/man.txt" 2>"$T/man.err" || fail "man -l $m.1: $(cat "$T/man.err")"
        grep -q "^NAME" "$T/man.txt" && grep -q "^SYNOPSIS" "$T/man.txt" || fail "$m.1 renders without NAME/SYNOPSIS"
        [ ! -s "$T/man.err" ] || fail "man -l $m.1 warns: $(cat "$T/man.err")"
    done
    # the options of resplat -h are all in resplat(1)
    MANWIDTH=200 man -l "$P/share/man/man1/resplat.1" >"$T/man.txt" 2>/dev/null
    for o in $("$BIN/resplat" -h | grep -o -- '--[a-z][a-z-]*' | sort -u); do
        grep -q -- "$o" "$T/man.txt" || fail "resplat.1 lacks $o"
    done
else
    echo "install.sh: no man(1) here; the pages' rendering not checked"
fi

# uninstall leaves no file of ours; DESTDIR stages under another root with the prefix in resplat.pc
"$MAKE" --no-print-directory -s uninstall PREFIX="$P" BUILD="$BUILD" BIN="$BIN" >"$T/make.out" 2>&1 ||
    fail "make uninstall: $(tail -n 20 "$T/make.out")"
[ -z "$(find "$P" ! -type d)" ] || fail "make uninstall left: $(find "$P" ! -type d)"
"$MAKE" --no-print-directory -s install PREFIX=/opt/rs DESTDIR="$T/stage" BUILD="$BUILD" BIN="$BIN" >"$T/make.out" 2>&1 ||
    fail "make install DESTDIR: $(tail -n 20 "$T/make.out")"
grep -qx 'prefix=/opt/rs' "$T/stage/opt/rs/lib/pkgconfig/resplat.pc" || fail "DESTDIR: resplat.pc prefix"
[ -e "$T/stage/opt/rs/bin/resplat" ] || fail "DESTDIR: no bin/resplat"
"$MAKE" --no-print-directory -s uninstall PREFIX=/opt/rs DESTDIR="$T/stage" BUILD="$BUILD" BIN="$BIN" >"$T/make.out" 2>&1 ||
    fail "make uninstall DESTDIR: $(tail -n 20 "$T/make.out")"
[ -z "$(find "$T/stage" ! -type d)" ] || fail "make uninstall DESTDIR left: $(find "$T/stage" ! -type d)"
echo "install.sh: ok"
