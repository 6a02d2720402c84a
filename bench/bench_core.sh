#!/bin/sh
# bench_core.sh - end-to-end resplat runs on the shared scans and on dense samplings of the bunny mesh
# (1M and 10M points): seconds per stage, splats out, throughput per core and peak RSS, as a markdown
# table in bench/out/bench_core.md. A failing model is recorded as "failed". POSIX sh + awk.
# Environment: BIN (programs), RS_SHARED_DATA (../shared/data), BENCH_SIZES (generated counts).
BIN=${BIN:-bin}
DATA=${RS_SHARED_DATA:-../shared/data}
SIZES=${BENCH_SIZES:-1000000 10000000}
LIMIT=${BENCH_TIMEOUT:-600}
OUT=bench/out/bench_core.md
T=$(mktemp -d "${TMPDIR:-/tmp}/bench-core.XXXXXX") || exit 1
trap 'rm -rf "$T"' EXIT
mkdir -p bench/out || exit 1
command -v timeout >/dev/null 2>&1 && TO="timeout $LIMIT" || TO=""

# seconds FILE: wall seconds from /usr/bin/time -v output ("Elapsed ...: [h:]m:ss.ss").
seconds() {
    awk -F': ' '/Elapsed \(wall clock\)/ { n = split($2, p, ":"); s = 0;
        for (i = 1; i <= n; i++) s = s * 60 + p[i]; print s }' "$1"
}

# row LABEL FILE THREADS: run resplat on FILE and print one table row.
row() {
    label=$1 file=$2 j=$3
    if ! $TO /usr/bin/time -v -o "$T/time" "$BIN/resplat" "$file" -o "$T/x.ply" -j "$j" 2>"$T/err"; then
        echo "bench_core: $label -j$j failed: $(tail -n 1 "$T/err")" >&2
        echo "| $label | $j | failed | | | | | | | | |"
        return
    fi
    wall=$(seconds "$T/time")
    rss=$(awk -F': ' '/Maximum resident set size/ { print $2 }' "$T/time")
    awk -v label="$label" -v j="$j" -v wall="$wall" -v rss="$rss" '
        /points in,/ && /splats out/ {
            for (i = 1; i <= NF; i++) {
                if ($(i + 1) == "points") pts = $i
                if ($(i + 1) == "splats") spl = $i
                if ($(i + 1) == "s:") tot = $i
                if ($i == "differential") d = $(i + 1)
                if ($i == "iteration") it = $(i + 1)
                if ($i == "clustering") cl = $(i + 1)
            }
            found = 1
        }
        END {
            if (!found) { printf "| %s | %s | no summary line | | | | | | | | |\n", label, j; exit }
            pct = pts > 0 ? 100 * spl / pts : 0
            rate = wall > 0 ? pts / wall / j : 0
            printf "| %s | %d | %d | %s | %s | %s | %s | %d | %.2f | %.0f | %.0f |\n",
                label, j, pts, d, it, cl, tot, spl, pct, rate, rss / 1024
        }' "$T/err"
}

{
    echo "## Core: end-to-end runs"
    echo
    echo "\`/usr/bin/time -v resplat FILE -o OUT.ply -j N\` with default parameters; stage seconds from the"
    echo "summary line (summed CPU seconds of the workers), total and points/s per core from wall time"
    echo "(reading and writing included), peak RSS from time -v."
    echo
    echo "| model | -j | points | differential s | iteration s | clustering s | total s | splats | splats % | points/s/core | peak RSS MiB |"
    echo "|---|---|---|---|---|---|---|---|---|---|---|"
    for m in bunny/reconstruction/bun_zipper.ply horse/horse.ply igea/igea.ply armadillo/armadillo.obj \
             lidar/autzen_trim.las bunny/scans/bun000.ply.zst; do
        if [ -r "$DATA/$m" ]; then
            row "$(basename "$m")" "$DATA/$m" 1
        else
            echo "| $(basename "$m") | 1 | failed (missing) | | | | | | | | |"
        fi
    done
    gens=""
    for n in $SIZES; do
        label="bun_zipper mesh, $(awk -v n="$n" 'BEGIN { print (n >= 1e6 ? n / 1e6 "M" : n / 1e3 "k") }') samples"
        src="mesh:$DATA/bunny/reconstruction/bun_zipper.ply"
        if ! /usr/bin/time -f %e -o "$T/gtime" "$BIN/resplat-gen" "$src" -n "$n" -o "$T/gen.ply" 2>"$T/gerr"; then
            echo "bench_core: $(tail -n 1 "$T/gerr")" >&2
            echo "| $label | | failed (resplat-gen) | | | | | | | | |"
            continue
        fi
        gens="$gens $n:$(tail -n 1 "$T/gtime")"
        row "$label" "$T/gen.ply" 1
        row "$label" "$T/gen.ply" 2
        rm -f "$T/gen.ply"
    done
    for g in $gens; do
        echo
        awk -v g="$g" 'BEGIN { split(g, a, ":"); rate = a[2] > 0 ? a[1] / a[2] / 1e6 : 0
            printf "Generating the input: `resplat-gen mesh:bun_zipper.ply -n %d -o FILE` took %s s (%.1f M points/s, binary PLY to a file).\n", a[1], a[2], rate }'
    done
} >"$OUT.tmp" && mv "$OUT.tmp" "$OUT"
