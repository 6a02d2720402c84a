#!/bin/sh
# run.sh - `make bench`: runs every bench/bench_*.sh in sorted order (each writes its markdown
# fragment to bench/out/<name>.md), then assembles bench/results.md: title, date, machine, fragments.
# Run from the repository root with $BIN = directory of the programs (default bin).
# `sh bench/run.sh bench_core` reruns only bench_core.sh and reassembles with the other fragments.
BIN=${BIN:-bin}
export BIN
LC_ALL=C
export LC_ALL
mkdir -p bench/out || exit 1
status=0
names=""
for b in bench/bench_*.sh; do
    [ -f "$b" ] || continue
    name=$(basename "$b" .sh)
    names="$names $name"
    # with arguments, run only the benches named (bench_core ...) and reuse the others' fragments
    if [ $# -gt 0 ] && ! echo " $* " | grep -q " $name "; then continue; fi
    rm -f "bench/out/$name.md"
    echo "bench: running $b" >&2
    if ! sh "$b"; then
        echo "bench: $b failed" >&2
        status=1
    fi
    [ -s "bench/out/$name.md" ] ||
        printf '## %s\n\nfailed: %s wrote no results.\n' "$name" "$b" >"bench/out/$name.md"
done

# machine: CPU model, cores, memory; build: compiler and commit
cpu=$(awk -F': *' '/^model name/ { print $2; exit }' /proc/cpuinfo 2>/dev/null)
cores=$(getconf _NPROCESSORS_ONLN 2>/dev/null || grep -c '^processor' /proc/cpuinfo)
mem=$(awk '/^MemTotal:/ { printf "%.1f GiB", $2 / 1048576 }' /proc/meminfo 2>/dev/null)
cc_version=$(${CC:-cc} --version 2>/dev/null | head -n 1)
commit=$(git rev-parse --short HEAD 2>/dev/null || echo unknown)
{
    echo "# resplat benchmarks"
    echo
    echo "- date: $(date -u '+%Y-%m-%d %H:%M UTC')"
    echo "- machine: ${cpu:-unknown CPU}, $cores cores, ${mem:-unknown} memory"
    echo "- build: ${cc_version:-unknown compiler}, release (-O2), commit $commit (plus uncommitted changes, if any)"
    echo "- command: \`make bench\` (bench/run.sh runs bench/bench_*.sh in order)"
    for name in $names; do
        echo
        if [ -f "bench/out/$name.md" ]; then cat "bench/out/$name.md"; else printf '## %s\n\nnot run.\n' "$name"; fi
    done
} >bench/results.md.tmp && mv bench/results.md.tmp bench/results.md || status=1
echo "bench: wrote bench/results.md" >&2
exit $status
