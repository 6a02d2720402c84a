#!/bin/sh
# bench_throughput.sh - issue 13's figures: end-to-end throughput and CPU per point, as markdown in
# bench/out/bench_throughput.md, each "must show" line checked.
#   piped:  resplat-gen scene -n N --seed 1 | resplat - -o out.ply --memory 256M -j2   (N in SIZES)
#   mesh:   resplat-gen mesh:bun_zipper.ply -n 20M --seed 1 | resplat - ... (the same options)
#   -j1:    resplat FILE -o out.ply --memory 256M -j1, FILE the 10M scene written once
#   small:  the same FILE at -j2 with the default tiles and with --tile-points giving >= 200 tiles
# Every case runs RUNS times in rounds (a slow spell of the machine then does not fall on one case);
# a check takes the case's fastest run (wall and CPU) and its largest peak RSS (resplat alone,
# /usr/bin/time -v). CPU s per M points = resplat's user + system seconds over the points.
# Environment: BIN (programs), RS_SHARED_DATA (../shared/data), BENCH_TP_SIZES (1M 10M 50M 100M),
# BENCH_TP_RUNS (3), BENCH_TP_MESH_POINTS (20000000), BENCH_TP_FILE_POINTS (10000000).
BIN=${BIN:-bin}
DATA=${RS_SHARED_DATA:-../shared/data}
SIZES=${BENCH_TP_SIZES:-1000000 10000000 50000000 100000000}
RUNS=${BENCH_TP_RUNS:-3}
MESH_N=${BENCH_TP_MESH_POINTS:-20000000}
FILE_N=${BENCH_TP_FILE_POINTS:-10000000}
MESH=$DATA/bunny/reconstruction/bun_zipper.ply
OUT=bench/out/bench_throughput.md
T=$(mktemp -d "${TMPDIR:-/tmp}/bench-tp.XXXXXX") || exit 1
trap 'rm -rf "$T"' EXIT INT TERM
mkdir -p bench/out || exit 1

# record CASE POINTS RUN: a row "case points run wall cpu rss_kib tiles" from $T/time and $T/err.
record() {
    if ! grep -q "points in" "$T/err"; then
        echo "bench_throughput: $1 failed: $(tail -n 1 "$T/err")" >&2
        echo "$1 $2 $3 failed" >>"$T/rows"
        return
    fi
    awk -F': ' -v c="$1" -v n="$2" -v r="$3" -v tiles="$(awk '/tiles, partition/ { print $2 }' "$T/err")" '
        /Elapsed \(wall clock\)/ { k = split($2, p, ":"); for (i = 1; i <= k; i++) w = w * 60 + p[i] }
        /User time|System time/ { cpu += $2 }
        /Maximum resident set size/ { rss = $2 }
        END { printf "%s %d %d %.2f %.2f %d %d\n", c, n, r, w, cpu, rss, tiles + 0 }' "$T/time" >>"$T/rows"
    rm -f "$T/out.ply"
}

# piped CASE POINTS RUN SOURCE...: SOURCE's output piped into resplat.
piped() {
    c=$1 n=$2 r=$3
    shift 3
    echo "bench_throughput: $c, $n points (run $r of $RUNS)" >&2
    "$@" | /usr/bin/time -v -o "$T/time" "$BIN/resplat" - -o "$T/out.ply" --memory 256M -j2 -v -v --tmp "$T" 2>"$T/err"
    record "$c" "$n" "$r"
}

# filed CASE POINTS RUN ARGS...: resplat on the 10M file with ARGS.
filed() {
    c=$1 n=$2 r=$3
    shift 3
    echo "bench_throughput: $c, $n points (run $r of $RUNS)" >&2
    /usr/bin/time -v -o "$T/time" "$BIN/resplat" "$T/file.ply" -o "$T/out.ply" --memory 256M -v -v --tmp "$T" "$@" 2>"$T/err"
    record "$c" "$n" "$r"
}

"$BIN/resplat-gen" scene -n "$FILE_N" --seed 1 -o "$T/file.ply" || exit 1
small_tp=$((FILE_N / 250))
: >"$T/rows"
r=1
while [ "$r" -le "$RUNS" ]; do
    for n in $SIZES; do piped scene "$n" "$r" "$BIN/resplat-gen" scene -n "$n" --seed 1; done
    [ -r "$MESH" ] && piped mesh "$MESH_N" "$r" "$BIN/resplat-gen" "mesh:$MESH" -n "$MESH_N" --seed 1
    filed j1 "$FILE_N" "$r" -j1
    filed default_tiles "$FILE_N" "$r" -j2
    filed small_tiles "$FILE_N" "$r" -j2 --tile-points "$small_tp"
    r=$((r + 1))
done

{
    echo "## Throughput (bench_throughput.sh, issue 13)"
    echo
    echo "On $(date -u '+%Y-%m-%d %H:%M UTC'), commit $(git rev-parse --short HEAD 2>/dev/null || echo unknown), $RUNS runs a case."
    echo "scene: \`resplat-gen scene -n N --seed 1 | resplat - -o out.ply --memory 256M -j2\`; mesh: the same"
    echo "from \`resplat-gen mesh:bun_zipper.ply -n $MESH_N --seed 1\`; j1, default_tiles, small_tiles:"
    echo "\`resplat FILE -o out.ply --memory 256M\` on \`resplat-gen scene -n $FILE_N --seed 1\` in a file"
    echo "with -j1, -j2, and -j2 --tile-points $small_tp. The generator runs on the same 2 cores as resplat."
    echo
    echo "| case | points | run | tiles | wall s | points/s | CPU s | CPU s per M points | peak RSS MiB |"
    echo "|---|---:|---:|---:|---:|---:|---:|---:|---:|"
    awk '$4 == "failed" { printf "| %s | %d | %d | failed | | | | | |\n", $1, $2, $3; next }
        { printf "| %s | %d | %d | %d | %.1f | %.0f | %.1f | %.2f | %.0f |\n", $1, $2, $3, $7, $4, $2 / $4, $5, $5 / ($2 / 1e6), $6 / 1024 }' "$T/rows"
    echo
    echo "Checks (each case's fastest run, largest peak RSS):"
    echo
    awk '$4 != "failed" { k = $1 ":" $2
            if (!(k in w) || $4 < w[k]) w[k] = $4
            if (!(k in c) || $5 < c[k]) c[k] = $5
            if ($6 / 1024 > m[k]) m[k] = $6 / 1024
            tl[k] = $7 }
        function check(ok, what) { printf "- %s: %s\n", ok ? "met" : "NOT met", what }
        function fast(k, what, n) {
            if (!(k in w)) return
            n = k; sub(/^[^:]*:/, "", n)
            check((n / w[k] >= 1e6 || c[k] / (n / 1e6) <= 2.0) && m[k] <= 256,
                  sprintf("%s: at least 1,000,000 points/s or at most 2.0 CPU s per M points, peak RSS at most 256 MiB (%.0f points/s, %.2f CPU s per M, %.0f MiB)",
                          what, n / w[k], c[k] / (n / 1e6), m[k]))
        }
        END {
            fast("scene:50000000", "50M scene piped")
            for (k in w) if (k ~ /^mesh:/) fast(k, "bunny mesh piped")
            for (k in w) if (k ~ /^j1:/) { n = k; sub(/^j1:/, "", n)
                check(n / w[k] >= 5e5, sprintf("one core: at least 500,000 points/s at -j1 on the file (%.0f)", n / w[k])) }
            for (k in w) if (k ~ /^small_tiles:/) { n = k; sub(/^small_tiles:/, "", n); d = "default_tiles:" n
                if (d in c) check(tl[k] >= 200 && c[k] <= 1.15 * c[d],
                    sprintf("small tiles: %d tiles cost at most 15%% more CPU than %d (%.1f against %.1f CPU s, %+.1f%%)",
                            tl[k], tl[d], c[k], c[d], 100 * (c[k] / c[d] - 1))) }
            lo = 1e30; hi = 0; s = ""
            for (k in w) if (k ~ /^scene:/) { n = k; sub(/^scene:/, "", n); v = w[k] / (n / 1e6)
                lo = v < lo ? v : lo; hi = v > hi ? v : hi; s = s sprintf(" %gM %.2f", n / 1e6, v) }
            if (hi > 0) check(hi <= 1.15 * lo, sprintf("seconds per million points within 15%% of each other (%s)", substr(s, 2)))
        }' "$T/rows"
} >"$OUT"
cat "$OUT"
