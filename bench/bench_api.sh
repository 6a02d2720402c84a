#!/bin/sh
# bench_api.sh - the library against the CLI on one input: bench/api_stream.c (a plain program
# calling rs_stream_run) and bin/resplat, alternating, BENCH_API_RUNS times each (3), on a generated
# cloud of BENCH_API_POINTS points (10M) in a file, at --memory 512M -j2. Fastest wall time and
# largest peak RSS of each, and their ratio, as markdown in bench/out/bench_api.md.
BIN=${BIN:-bin}
BUILD=${BUILD:-build/release}
N=${BENCH_API_POINTS:-10000000}
RUNS=${BENCH_API_RUNS:-3}
OUT=bench/out/bench_api.md
T=$(mktemp -d "${TMPDIR:-/tmp}/bench-api.XXXXXX") || exit 1
trap 'rm -rf "$T"' EXIT
mkdir -p bench/out || exit 1
API="$BUILD/bench/api_stream"
[ -x "$API" ] || { echo "bench_api: $API not built (make bench builds it)" >&2; exit 1; }

seconds() {
    awk -F': ' '/Elapsed \(wall clock\)/ { n = split($2, p, ":"); s = 0;
        for (i = 1; i <= n; i++) s = s * 60 + p[i]; print s }' "$1"
}

"$BIN/resplat-gen" scene -n "$N" --seed 1 >"$T/in.ply" || exit 1
: >"$T/rows"
r=1
while [ "$r" -le "$RUNS" ]; do
    for who in cli api; do
        echo "bench_api: $who, run $r of $RUNS" >&2
        if [ "$who" = cli ]; then
            /usr/bin/time -v -o "$T/time" "$BIN/resplat" "$T/in.ply" -o "$T/out.ply" --memory 512M -j2 -q || exit 1
        else
            /usr/bin/time -v -o "$T/time" "$API" "$T/in.ply" "$T/out.ply" 512 2 2>/dev/null || exit 1
        fi
        echo "$who $(seconds "$T/time") $(awk -F': ' '/Maximum resident set size/ { print $2 }' "$T/time")" >>"$T/rows"
    done
    r=$((r + 1))
done
{
    echo "## The library against the CLI (bench_api.sh)"
    echo
    echo "\`resplat IN -o OUT --memory 512M -j2\` and \`api_stream IN OUT 512 2\` (bench/api_stream.c, a program"
    echo "that only calls rs_stream_run) on \`resplat-gen scene -n $N --seed 1\` in a file, $RUNS runs each, alternating."
    echo
    echo "| program | fastest wall s | largest peak RSS MiB |"
    echo "|---|---:|---:|"
    awk '{ if (!($1 in w) || $2 < w[$1]) w[$1] = $2; if ($3 > m[$1]) m[$1] = $3 }
         END { printf "| resplat (CLI) | %.2f | %.0f |\n| api_stream | %.2f | %.0f |\n", w["cli"], m["cli"] / 1024, w["api"], m["api"] / 1024
               printf "\nThe library program against the CLI: wall time %+.1f%%, peak RSS %+.1f%%.\n",
                      100 * (w["api"] / w["cli"] - 1), 100 * (m["api"] / m["cli"] - 1) }' "$T/rows"
} >"$OUT"
cat "$OUT"
