#!/bin/sh
# demo.sh - `make demo`: generates a 1-million-point scene (dense objects on a sparse ground plane),
# resamples it with resplat on all cores and reports points in, splats out, timings and where the
# output is. Temporary files are removed; the splats stay in $DEMO_OUT (default build/demo).
BIN=${BIN:-bin}
OUT_DIR=${DEMO_OUT:-build/demo}
N=${DEMO_POINTS:-1000000}
T=$(mktemp -d "${TMPDIR:-/tmp}/resplat-demo.XXXXXX") || exit 1
trap 'rm -rf "$T"' EXIT
mkdir -p "$OUT_DIR" || exit 1
jobs=$(getconf _NPROCESSORS_ONLN 2>/dev/null || echo 1)
out=$OUT_DIR/scene-splats.ply

# timed CMD...: run CMD, leaving its wall seconds in $T/secs (if /usr/bin/time is there).
timed() {
    if [ -x /usr/bin/time ]; then /usr/bin/time -f %e -o "$T/secs" "$@"; else echo "?" >"$T/secs"; "$@"; fi
}

echo "demo: generating $N points of the 'scene' shape (box, sphere and cylinder on a sparse ground)"
timed "$BIN/resplat-gen" scene -n "$N" --normals -o "$T/scene.ply" || { echo "demo: resplat-gen failed" >&2; exit 1; }
echo "demo:   $(tail -n 1 "$T/secs") s, $(wc -c <"$T/scene.ply" | tr -d ' ') bytes"
echo "demo: resampling into splats: $BIN/resplat IN -o $out -j $jobs"
if ! timed "$BIN/resplat" "$T/scene.ply" -o "$out" -j "$jobs" 2>"$T/log"; then
    cat "$T/log" >&2
    echo "demo: resplat failed" >&2
    exit 1
fi
summary=$(grep 'points in,' "$T/log" | tail -n 1)
echo "demo:   ${summary:-no summary line from resplat}"
echo "demo:   wall time $(tail -n 1 "$T/secs") s"
echo "demo: splats written to $out ($(wc -c <"$out" | tr -d ' ') bytes)"
