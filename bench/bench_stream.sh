#!/bin/sh
# bench_stream.sh - the out-of-core engine on generated clouds piped in:
#   resplat-gen scene -n N | resplat - -o out.ply --memory 256M -j2
# wall seconds, seconds per million points, partition share and peak RSS (/usr/bin/time -v, resplat
# alone) per size, then the issue's targets checked, as markdown in bench/out/bench_stream.md.
# Every size runs BENCH_STREAM_RUNS times (3), in rounds over the sizes so that a slow spell of the
# machine does not fall on one size; the targets take each size's fastest wall time and its largest
# peak RSS. The sizes of BENCH_STREAM_COLOUR_SIZES (50M) run again with colour and intensity
# (resplat-gen --colour: red green blue intensity carried per splat), checked against the same size
# without them (throughput within 15%) and the budget (peak RSS at most 300 MiB).
# Environment: BIN (programs), BENCH_STREAM_SIZES (point counts), BENCH_STREAM_COLOUR_SIZES ("" for
# none), BENCH_STREAM_SHAPE (scene), BENCH_STREAM_RUNS.
BIN=${BIN:-bin}
SIZES=${BENCH_STREAM_SIZES:-1000000 5000000 10000000 50000000}
COLOUR_SIZES=${BENCH_STREAM_COLOUR_SIZES-50000000}
SHAPE=${BENCH_STREAM_SHAPE:-scene}
RUNS=${BENCH_STREAM_RUNS:-3}
OUT=bench/out/bench_stream.md
T=$(mktemp -d "${TMPDIR:-/tmp}/bench-stream.XXXXXX") || exit 1
trap 'rm -rf "$T"' EXIT
mkdir -p bench/out || exit 1

# seconds FILE: wall seconds from /usr/bin/time -v output ("Elapsed ...: [h:]m:ss.ss").
seconds() {
    awk -F': ' '/Elapsed \(wall clock\)/ { n = split($2, p, ":"); s = 0;
        for (i = 1; i <= n; i++) s = s * 60 + p[i]; print s }' "$1"
}

: >"$T/rows"
round=1
while [ "$round" -le "$RUNS" ]; do
for case in $(for n in $SIZES; do echo "$n:0"; done; for n in $COLOUR_SIZES; do echo "$n:1"; done); do
    n=${case%:*} colour=${case#*:}
    gen_colour=
    [ "$colour" -eq 1 ] && gen_colour=--colour
    echo "bench_stream: $SHAPE -n $n $gen_colour (run $round of $RUNS)" >&2
    # shellcheck disable=SC2086 # gen_colour is empty or one word
    "$BIN/resplat-gen" "$SHAPE" -n "$n" --seed 1 $gen_colour |
        /usr/bin/time -v -o "$T/time" "$BIN/resplat" - -o "$T/out.ply" --memory 256M -j2 -v -v --tmp "$T" 2>"$T/err"
    if ! grep -q "points in" "$T/err"; then
        echo "bench_stream: -n $n $gen_colour failed: $(tail -n 1 "$T/err")" >&2
        echo "$n failed $colour" >>"$T/rows"
        continue
    fi
    wall=$(seconds "$T/time")
    rss=$(awk -F': ' '/Maximum resident set size/ { print $2 }' "$T/time")
    cpu=$(awk -F': ' '/User time|System time/ { s += $2 } END { print s }' "$T/time")
    part=$(awk '/partition/ { for (i = 1; i <= NF; i++) if ($i == "partition") print $(i + 1) }' "$T/err")
    tiles=$(awk '/tiles, partition/ { print $2 }' "$T/err")
    splats=$(awk '/points in,/ { for (i = 1; i <= NF; i++) if ($(i + 1) == "splats") print $i }' "$T/err")
    echo "$n $wall $rss $part $tiles $splats $cpu $round $colour" >>"$T/rows"
    rm -f "$T/out.ply"
done
round=$((round + 1))
done

{
    echo "## Streaming engine (bench_stream.sh)"
    echo
    echo "\`resplat-gen $SHAPE -n N --seed 1 | resplat - -o out.ply --memory 256M -j2\` on $(date -u '+%Y-%m-%d');"
    echo "the generator runs at the same time on the same 2 cores. Peak RSS is resplat's alone."
    echo
    echo "| points | attributes | run | tiles | splats | wall s | s per M points | points/s | CPU s per M points | partition s | partition share | peak RSS MiB |"
    echo "|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
    sort -n -k1,1 -k9,9 -k8,8 "$T/rows" | awk '$2 == "failed" { printf "| %d | %s | | failed | | | | | | | | |\n", $1, $3 ? "rgb, intensity" : "-"; next }
        { printf "| %d | %s | %d | %d | %d | %.1f | %.2f | %.0f | %.2f | %.1f | %.1f%% | %.0f |\n",
          $1, $9 ? "rgb, intensity" : "-", $8, $5, $6, $2, $2 / ($1 / 1e6), $1 / $2, $7 / ($1 / 1e6), $4, 100 * $4 / $2, $3 / 1024 }'
    echo
    echo "CPU s per M points: resplat's user + system time (both cores), which shows how fast the"
    echo "machine was during the run when wall times of different runs are compared."
    echo
    echo "Targets (per size: the fastest run's wall time, the largest peak RSS, the largest partition share):"
    echo
    awk '$2 != "failed" && $9 == 1 { if (!($1 in cn) || $2 < cw[$1]) cw[$1] = $2
                          if ($3 / 1024 > cr[$1]) cr[$1] = $3 / 1024
                          cn[$1] = 1; next }
        $2 != "failed" { if (!($1 in n) || $2 < w[$1]) w[$1] = $2
                          if ($3 / 1024 > r[$1]) r[$1] = $3 / 1024
                          if (!($1 in n) || $4 / $2 > sh1[$1]) sh1[$1] = $4 / $2
                          n[$1] = 1 }
        function check(ok, what) { printf "- %s: %s\n", ok ? "met" : "NOT met", what }
        END {
            if (50000000 in n) check(r[50000000] <= 300, sprintf("peak RSS at 50M points <= 300 MiB (%.0f MiB)", r[50000000]))
            if ((5000000 in n) && (50000000 in n)) {
                d = r[50000000] / r[5000000] - 1; if (d < 0) d = -d
                check(d < 0.2, sprintf("peak RSS at 5M and 50M within 20%% (%.0f and %.0f MiB)", r[5000000], r[50000000]))
            }
            lo = 1e30; hi = 0; k = 0
            split("1000000 10000000 50000000", s, " ")
            for (i = 1; i <= 3; i++) if (s[i] in n) { v = w[s[i]] / (s[i] / 1e6); lo = v < lo ? v : lo; hi = v > hi ? v : hi; k++ }
            if (k >= 2) check(hi <= 1.2 * lo, sprintf("seconds per million points at 1M, 10M, 50M within 20%% (%.2f .. %.2f)", lo, hi))
            best = 0; worst = 0
            for (x in n) { rate = x / w[x]; if (rate > best) best = rate; if (sh1[x] > worst) worst = sh1[x] }
            check(best >= 500000, sprintf("at least 500,000 points/s end to end with -j2 (best %.0f)", best))
            check(worst <= 0.2, sprintf("partition pass at most 20%% of the total (worst %.1f%%)", 100 * worst))
            for (x in cn) {
                check(cr[x] <= 300, sprintf("with colour and intensity at %d points: peak RSS <= 300 MiB (%.0f MiB)", x, cr[x]))
                if (x in n) check(cw[x] <= 1.15 * w[x], sprintf("with colour and intensity at %d points: wall time within 15%% of the run without (%.1f s against %.1f s)", x, cw[x], w[x]))
            }
        }' "$T/rows"
} >"$OUT"
cat "$OUT"
