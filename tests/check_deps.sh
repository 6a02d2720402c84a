#!/bin/sh
# Checks the layering of the library (src/README.md, "Layers") on the #include lines of every file:
#   core/    includes only internal.h and core/ headers; no <stdio.h>, <uv.h>, <zstd.h>, <png.h>
#   io/      no stream/, eval/ or pipeline.h; <zstd.h> only in io/io_read.c; no <uv.h>
#   stream/  no eval/; <zstd.h> only in stream/spill.c
#   eval/    no io/ or stream/ internals, no <uv.h> or <zstd.h>
#   src/*.c  (shared: params, errors, allocation, the tile pipeline) no io/, stream/ or eval/ headers
#            other than the pool's prototype in internal.h; no <uv.h>, <zstd.h>
#   <uv.h> only in stream/, <png.h> nowhere in src/.
#   tools/   the public headers only (resplat.h, resplat_tools.h); <png.h> only in resplat-render.c;
#            <mpi.h> only in resplat-mpi.c, which alone may include another tool, "resplat.c" (the CLI)
#   <mpi.h>  nowhere in src/
# Usage: check_deps.sh [SRC_DIR [TOOLS_DIR]]. Prints one line per broken rule; exits 1 if there is any.
src=${1:-src}
tools=${2:-$(dirname "$src")/tools}
bad=0
fail() { echo "check-deps: $1: includes $2 ($3)"; bad=1; }
for f in "$src"/*.[ch] "$src"/*/*.[ch]; do
    [ -f "$f" ] || continue
    rel=${f#"$src"/}
    layer=${rel%%/*}
    [ "$layer" = "$rel" ] && layer=shared
    incs=$(sed -n 's/^[[:space:]]*#[[:space:]]*include[[:space:]]*\([<"][^>"]*[>"]\).*/\1/p' "$f")
    for i in $incs; do
        case "$layer:$i" in
        core:'"internal.h"'|core:'"core/'*) ;;
        core:'"'*) fail "$rel" "$i" "core/ uses only internal.h and core/" ;;
        core:'<stdio.h>'|core:'<uv.h>'|core:'<zstd.h>'|core:'<png.h>') fail "$rel" "$i" "core/ does no I/O and no threading" ;;
        io:'"stream/'*|io:'"eval/'*|io:'"pipeline.h"') fail "$rel" "$i" "io/ uses only core/ and shared headers" ;;
        stream:'"eval/'*) fail "$rel" "$i" "stream/ does not use eval/" ;;
        eval:'"io/'*|eval:'"stream/'*) fail "$rel" "$i" "eval/ uses only core/ and shared headers" ;;
        shared:'"io/'*|shared:'"stream/'*|shared:'"eval/'*) fail "$rel" "$i" "the shared layer uses no layer above it" ;;
        esac
        case "$i" in
        '<uv.h>') [ "$layer" = stream ] || fail "$rel" "$i" "only stream/ uses libuv" ;;
        '<zstd.h>') [ "$rel" = stream/spill.c ] || [ "$rel" = io/io_read.c ] || fail "$rel" "$i" "only stream/spill.c and io/io_read.c use zstd" ;;
        '<png.h>') fail "$rel" "$i" "only tools/resplat-render.c uses libpng" ;;
        '<mpi.h>') fail "$rel" "$i" "only tools/resplat-mpi.c uses MPI" ;;
        esac
    done
done
for f in "$tools"/*.c; do
    [ -f "$f" ] || continue
    rel=tools/${f##*/}
    for i in $(sed -n 's/^[[:space:]]*#[[:space:]]*include[[:space:]]*\([<"][^>"]*[>"]\).*/\1/p' "$f"); do
        case "$i" in
        '"resplat.h"'|'"resplat_tools.h"') ;;
        '"resplat.c"') [ "$rel" = tools/resplat-mpi.c ] || fail "$rel" "$i" "only tools/resplat-mpi.c builds on the CLI's source" ;;
        '"'*) fail "$rel" "$i" "tools/ use the public headers only" ;;
        '<mpi.h>') [ "$rel" = tools/resplat-mpi.c ] || fail "$rel" "$i" "only tools/resplat-mpi.c uses MPI" ;;
        '<png.h>') [ "$rel" = tools/resplat-render.c ] || fail "$rel" "$i" "only tools/resplat-render.c uses libpng" ;;
        esac
    done
done
[ "$bad" -eq 0 ] && echo "check-deps: ok"
exit $bad
