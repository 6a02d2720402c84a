#!/bin/sh
# bench_seams.sh - tile seams measured (bench/seams.c): the wavy sheet of the tests (100,000 points)
# streamed as one tile and as tiles of 1400 points; splat density near the tile borders over the density
# away from them, mean error, the tiled run's diagnostics; markdown in bench/out/bench_seams.md.
# Environment: BUILD (the build holding bench/seams, default build/release), BENCH_SEAMS_CLOUD (another
# cloud), BENCH_SEAMS_TILE_POINTS (1400).
BUILD=${BUILD:-build/release}
OUT=bench/out/bench_seams.md
TP=${BENCH_SEAMS_TILE_POINTS:-1400}
mkdir -p bench/out || exit 1
T=$(mktemp "${TMPDIR:-/tmp}/bench-seams.XXXXXX") || exit 1
trap 'rm -f "$T"' EXIT
echo "bench_seams: ${BENCH_SEAMS_CLOUD:-wavy sheet}, $TP points a tile" >&2
"$BUILD/bench/seams" "$TP" ${BENCH_SEAMS_CLOUD:+"$BENCH_SEAMS_CLOUD"} >"$T" || exit 1
{
    echo "## Tile seams (bench_seams.sh)"
    echo
    echo "\`$BUILD/bench/seams $TP${BENCH_SEAMS_CLOUD:+ $BENCH_SEAMS_CLOUD}\`: ${BENCH_SEAMS_CLOUD:-the wavy sheet of tests/test_stream.c (100,000 points, seed 7)}"
    echo "streamed as one tile and as tiles of $TP points, one thread. Splats per input point in a band"
    echo "of the given half-width around the tile borders of the tiled run, over the same away from the"
    echo "borders: 1 means the seams leave no trace in the density (the one-tile output is the control)."
    echo
    cat "$T"
} >"$OUT"
