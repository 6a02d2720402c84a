#!/bin/sh
# bench_quality.sh - the quality half of `make bench`: the paper's Table 1 layout with the section 5.3
# error (resplat-eval) for every shared model and dense samplings of the bunny mesh, then resplat
# against the three baselines at equal output size (6% and 2% of the input), then figures of the
# bunny (bench/fig_*.png). Writes bench/out/bench_quality.md. POSIX sh + awk.
# Environment: BIN (programs), RS_SHARED_DATA (../shared/data), BENCH_SIZES (generated counts),
# BENCH_MODELS (paths under the data directory), J (worker threads, 2).
BIN=${BIN:-bin}
DATA=${RS_SHARED_DATA:-../shared/data}
SIZES=${BENCH_SIZES:-1000000 10000000}
J=${J:-2}
LIMIT=${BENCH_TIMEOUT:-900}
OUT=bench/out/bench_quality.md
MODELS=${BENCH_MODELS:-"bunny/reconstruction/bun_zipper.ply horse/horse.ply igea/igea.ply armadillo/armadillo.obj
lidar/autzen_trim.las bunny/scans/bun000.ply.zst"}
T=$(mktemp -d "${TMPDIR:-/tmp}/bench-quality.XXXXXX") || exit 1
trap 'rm -rf "$T"' EXIT
mkdir -p bench/out || exit 1
command -v timeout >/dev/null 2>&1 && TO="timeout $LIMIT" || TO=""

# timed TAG CMD...: run CMD under /usr/bin/time -v, stderr to $T/TAG.err, times to $T/TAG.time.
timed() {
    tag=$1
    shift
    $TO /usr/bin/time -v -o "$T/$tag.time" "$@" 2>"$T/$tag.err"
}

# wall TAG / rss TAG: wall seconds and peak RSS (MiB) of the last `timed TAG`.
wall() {
    awk -F': ' '/Elapsed \(wall clock\)/ { n = split($2, p, ":"); s = 0;
        for (i = 1; i <= n; i++) s = s * 60 + p[i]; print s }' "$T/$1.time"
}
rss() {
    awk -F': ' '/Maximum resident set size/ { printf "%.0f", $2 / 1024 }' "$T/$1.time"
}

# summary TAG FIELD: a field of resplat's summary line (points, splats, differential, iteration,
# clustering, total).
summary() {
    awk -v f="$2" '/points in,/ && /splats out/ {
        for (i = 1; i <= NF; i++) {
            if ($(i + 1) == "points") v["points"] = $i
            if ($(i + 1) == "splats") v["splats"] = $i
            if ($(i + 1) == "s:") v["total"] = $i
            if ($i == "differential" || $i == "iteration" || $i == "clustering") v[$i] = $(i + 1)
        }
        print v[f]; exit }' "$T/$1.err"
}

# evaluate ORIGINAL SIMPLIFIED [per-point file]: prints "avg_norm max_norm" (or "failed failed").
evaluate() {
    if [ -n "$3" ]; then pp="--per-point $3"; else pp=""; fi
    # shellcheck disable=SC2086
    if $TO "$BIN/resplat-eval" -j "$J" $pp "$1" "$2" >"$T/eval.out" 2>"$T/eval.err"; then
        awk '$1 == "delta_avg_norm" { a = $2 } $1 == "delta_max_norm" { m = $2 } END { print a, m }' "$T/eval.out"
    else
        echo "bench_quality: resplat-eval $1 $2: $(tail -n 1 "$T/eval.err")" >&2
        echo "failed failed"
    fi
}

# sci X: X in the tables' scientific notation ("failed" stays).
sci() { awk -v x="$1" 'BEGIN { if (x == "failed" || x == "") print "failed"; else printf "%.2e", x }'; }

# table1_row LABEL FILE: default resplat run, timed, then its error.
table1_row() {
    if ! timed t1 "$BIN/resplat" "$2" -o "$T/t1.ply" -j "$J"; then
        echo "bench_quality: resplat $1 failed: $(tail -n 1 "$T/t1.err")" >&2
        echo "| $1 | failed | | | | | | | | |"
        return
    fi
    set -- "$1" "$2" "$(evaluate "$2" "$T/t1.ply")"
    pts=$(summary t1 points) w=$(wall t1)
    echo "$3" | awk -v l="$1" -v p="$pts" -v d="$(summary t1 differential)" -v it="$(summary t1 iteration)" \
        -v cl="$(summary t1 clustering)" -v s="$(summary t1 splats)" -v w="$w" -v r="$(rss t1)" '{
        printf "| %s | %d | %s | %s | %s | %d | %.2e | %.2e | %.0f | %s |\n", l, p, d, it, cl, s, $1, $2,
            (w > 0 ? p / w : 0), r }'
    rm -f "$T/t1.ply"
}

# resplat_search FILE TARGET MAXC: bisect --threshold (geometric, in [0.001, 1]) with --max-cluster
# MAXC until resplat's count is within 1% of TARGET (at most 14 runs); the best run's output is left
# in $T/rs.ply and its times in $T/rs.*; prints "count threshold maxc runs".
resplat_search() {
    file=$1 target=$2 maxc=$3 lo=0.001 hi=1 best=-1 bestc=0 bestt=0 runs=0
    while [ $runs -lt 14 ]; do
        t=$(awk -v a="$lo" -v b="$hi" 'BEGIN { printf "%.6g", sqrt(a * b) }')
        runs=$((runs + 1))
        timed try "$BIN/resplat" "$file" -o "$T/try.ply" -j "$J" --threshold "$t" --max-cluster "$maxc" || break
        c=$(summary try splats)
        e=$(awk -v c="$c" -v n="$target" 'BEGIN { d = c - n; print (d < 0 ? -d : d) }')
        if [ "$best" = -1 ] || awk -v e="$e" -v b="$best" 'BEGIN { exit !(e < b) }'; then
            best=$e bestc=$c bestt=$t
            mv "$T/try.ply" "$T/rs.ply"
            cp "$T/try.time" "$T/rs.time"
            cp "$T/try.err" "$T/rs.err"
        fi
        awk -v e="$e" -v n="$target" 'BEGIN { exit !(e <= n / 100) }' && break
        if [ "$c" -gt "$target" ]; then lo=$t; else hi=$t; fi
    done
    echo "$bestc $bestt $maxc $runs"
}

# compare_model FILE LABEL: rows of the equal-size comparison for FILE; losses appended to $T/losses.
compare_model() {
    file=$1 label=$2
    timed base "$BIN/resplat" "$file" -o "$T/base.ply" -j "$J" || { echo "| $label | failed | | | | | | | |"; return; }
    n=$(summary base points)
    for frac in 0.06 0.02; do
        target=$(awk -v n="$n" -v f="$frac" 'BEGIN { printf "%d", n * f + 0.5 }')
        pct=$(awk -v f="$frac" 'BEGIN { printf "%d%%", f * 100 }')
        maxc=30
        [ "$frac" = 0.02 ] && maxc=120
        set -- $(resplat_search "$file" "$target" "$maxc")
        cnt=$1 thr=$2 mc=$3 runs=$4
        # too far off (the max-cluster floor): raise --max-cluster once and search again
        if awk -v c="$cnt" -v n="$target" 'BEGIN { exit !(c > 1.02 * n) }'; then
            set -- $(resplat_search "$file" "$target" $((maxc * 4)))
            cnt=$1 thr=$2 mc=$3 runs=$((runs + $4))
        fi
        set -- $(evaluate "$file" "$T/rs.ply")
        ra=$1
        echo "| $label | $pct ($target) | resplat | --threshold $thr --max-cluster $mc ($runs runs searched) | $cnt | $(sci "$1") | $(sci "$2") | $(wall rs) | $(rss rs) |"
        for m in incremental hierarchical voxel; do
            if ! timed bl "$BIN/resplat-baseline" "$m" --target "$target" "$file" -o "$T/bl.ply"; then
                echo "| $label | $pct ($target) | $m | failed: $(tail -n 1 "$T/bl.err") | | | | | |"
                continue
            fi
            par=$(awk '{ for (i = 1; i <= NF; i++) if ($i == "radius" || $i == "cell" || $i == "variation") print $i, $(i + 1) }' "$T/bl.err")
            bc=$(awk '{ for (i = 1; i <= NF; i++) if ($(i + 1) == "points" && $(i + 2) == "out") print $i }' "$T/bl.err")
            set -- $(evaluate "$file" "$T/bl.ply")
            echo "| $label | $pct ($target) | $m | $par | $bc | $(sci "$1") | $(sci "$2") | $(wall bl) | $(rss bl) |"
            if awk -v r="$ra" -v b="$1" 'BEGIN { exit !(r == "failed" || b == "failed" || r + 0 >= b + 0) }'; then
                echo "- $label at $pct: resplat Δ*avg $(sci "$ra") is not below $m's $(sci "$1")" >>"$T/losses"
            fi
        done
    done
    rm -f "$T/base.ply" "$T/rs.ply" "$T/bl.ply"
}

# figures: the bunny's points, resplat's clusters (Fig. 2), and per-point error at 6% for resplat and
# each baseline on one colour scale (Fig. 6), written to bench/fig_*.png.
figures() {
    file=$DATA/bunny/reconstruction/bun_zipper.ply
    [ -r "$file" ] || return
    R="$BIN/resplat-render --view 30,15 --size 640x640"
    $R "$file" -o bench/fig_bunny_points.png 2>/dev/null
    timed f "$BIN/resplat" "$file" -o "$T/f.ply" -j "$J" && $R "$T/f.ply" --color count -o bench/fig_bunny_clusters.png
    target=$(awk -v n="$(summary f points)" 'BEGIN { printf "%d", n * 0.06 + 0.5 }')
    set -- $(resplat_search "$file" "$target" 30)
    $R "$T/rs.ply" -o bench/fig_bunny_splats_6pct.png
    evaluate "$file" "$T/rs.ply" "$T/err_resplat.txt" >/dev/null
    emax=$(sort -g "$T/err_resplat.txt" | awk '{ v[NR] = $1 } END { print v[int(NR * 0.99)] }')
    $R "$file" --color error --error "$T/err_resplat.txt" --error-max "$emax" -o bench/fig_bunny_error_resplat.png 2>/dev/null
    for m in incremental hierarchical voxel; do
        "$BIN/resplat-baseline" "$m" -q --target "$target" "$file" -o "$T/bl.ply" &&
            evaluate "$file" "$T/bl.ply" "$T/err_$m.txt" >/dev/null &&
            $R "$file" --color error --error "$T/err_$m.txt" --error-max "$emax" -o "bench/fig_bunny_error_$m.png" 2>/dev/null
    done
    echo "$emax"
}

{
    echo "## Quality: Table 1 layout with the section 5.3 error"
    echo
    echo "\`/usr/bin/time -v resplat FILE -o OUT.ply -j $J\` at the paper's defaults, then"
    echo "\`resplat-eval -j $J FILE OUT.ply\`: Δ* = error of the original's points against the MLS surface of the"
    echo "splat centres (with their normals), divided by the original's bounding-box diagonal. Stage seconds"
    echo "are from resplat's summary line, points/s and peak RSS from \`time -v\` (whole run, I/O included)."
    echo
    echo "| model | #points | differential s | mean-shift iteration s | mean-shift clustering s | #splats | Δ*avg | Δ*max | points/s | peak RSS MiB |"
    echo "|---|---|---|---|---|---|---|---|---|---|"
    for m in $MODELS; do
        if [ -r "$DATA/$m" ]; then table1_row "$(basename "$m")" "$DATA/$m"; else echo "| $(basename "$m") | missing | | | | | | | | |"; fi
    done
    for n in $SIZES; do
        label="bun_zipper mesh, $(awk -v n="$n" 'BEGIN { print (n >= 1e6 ? n / 1e6 "M" : n / 1e3 "k") }') samples"
        if "$BIN/resplat-gen" "mesh:$DATA/bunny/reconstruction/bun_zipper.ply" -n "$n" -o "$T/gen.ply" 2>"$T/gen.err"; then
            table1_row "$label" "$T/gen.ply"
        else
            echo "| $label | failed (resplat-gen: $(tail -n 1 "$T/gen.err")) | | | | | | | | |"
        fi
        rm -f "$T/gen.ply"
    done
    echo
    echo "## Quality: resplat against the baselines at equal output size"
    echo
    echo "Targets are 6% and 2% of the input. resplat is driven to the target by bisecting \`--threshold\`"
    echo "(geometric, in [0.001, 1]) at \`--max-cluster\` 30 (6%) or 120 (2%; raised 4x if the count stays"
    echo "above the target), stopping within 1%; the row gives the parameters of the run reported and the"
    echo "number of runs the search took (seconds and RSS are those of the reported run alone). The"
    echo "baselines (\`resplat-baseline METHOD --target N\`, Pauly, Gross, Kobbelt 2002) search their own"
    echo "size parameter internally; their seconds include that search and reading the input. Every output"
    echo "is scored by the same \`resplat-eval\` against the full original."
    echo
    echo "| model | target | method | parameters | #out | Δ*avg | Δ*max | seconds | peak RSS MiB |"
    echo "|---|---|---|---|---|---|---|---|---|"
    : >"$T/losses"
    for m in $MODELS; do
        [ -r "$DATA/$m" ] && compare_model "$DATA/$m" "$(basename "$m")"
    done
    echo
    if [ -s "$T/losses" ]; then
        echo "**resplat's Δ*avg is not below every baseline's on every model.** Cases where it is not:"
        echo
        cat "$T/losses"
    else
        echo "resplat's Δ*avg is below each baseline's on every model at both sizes."
    fi
    echo
    emax=$(figures)
    echo "## Quality: figures (bun_zipper.ply)"
    echo
    echo "- \`fig_bunny_points.png\`: the 35,947 input points."
    echo "- \`fig_bunny_clusters.png\`: resplat's splats at the defaults, coloured by cluster size (paper Fig. 2:"
    echo "  pink = few points, blue = many)."
    echo "- \`fig_bunny_splats_6pct.png\`: resplat's splats at 6% of the input, shaded ellipses."
    echo "- \`fig_bunny_error_resplat.png\`, \`fig_bunny_error_incremental.png\`, \`fig_bunny_error_hierarchical.png\`,"
    echo "  \`fig_bunny_error_voxel.png\`: per-point error of the input points at 6% (paper Fig. 6), one colour"
    echo "  scale for all four: blue = 0 to red = ${emax:-?} model units (99th percentile of resplat's errors)."
    echo
    echo "![clusters](fig_bunny_clusters.png) ![error](fig_bunny_error_resplat.png)"
} >"$OUT.tmp" && mv "$OUT.tmp" "$OUT"
