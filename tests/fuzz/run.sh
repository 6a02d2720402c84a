#!/bin/sh
# run.sh SECONDS BUILD TARGET... - `make fuzz`: each libFuzzer target of BUILD/fuzz/ for SECONDS seconds
# on one core, reading its seeds from tests/fuzz/corpus/TARGET/ and keeping what it finds new in
# BUILD/fuzz-work/TARGET/ (the committed corpus is never written). A finding (crash, leak, timeout of
# 10 s, out of memory) is left as BUILD/fuzz-findings/TARGET-*; minimise it with
#   BUILD/fuzz/TARGET -minimize_crash=1 -runs=10000 FILE
# and add it to the corpus (tests/fuzz/README.md). One line a target: executions, executions/s,
# corpus size, findings; every run's figures are appended to BUILD/fuzz-runs.tsv, whose sums are the
# executions so far. RS_FUZZ_FLAGS adds libFuzzer options (make fuzz FUZZ_FLAGS=...; e.g.
# "-fork=1 -ignore_crashes=1" keeps going past a finding). Exits 1 if anything was found.
seconds=$1 build=$2
shift 2
case $seconds in '' | *[!0-9]* | 0) echo "run.sh: SECONDS must be a positive number, not '$seconds'" >&2; exit 2 ;; esac
work=$build/fuzz-work findings=$build/fuzz-findings log=$build/fuzz-runs.tsv
mkdir -p "$work" "$findings"
[ -f "$log" ] || printf 'date\ttarget\tseconds\texecutions\texec_per_s\tcorpus\tfindings\n' > "$log"
status=0
printf '%-10s %12s %10s %8s %s\n' target executions exec/s corpus findings
for t in "$@"; do
    mkdir -p "$work/$t"
    out=$work/$t.log
    before=$(ls "$findings" | grep -c "^$t-" || true)
    # shellcheck disable=SC2086
    "$build/fuzz/$t" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -max_len=65536 \
        -print_final_stats=1 ${RS_FUZZ_FLAGS:-} -artifact_prefix="$findings/$t-" "$work/$t" "tests/fuzz/corpus/$t" > "$out" 2>&1
    rc=$?
    execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$out" | tail -n 1)
    rate=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$out" | tail -n 1)
    corpus=$(ls "$work/$t" | wc -l)
    after=$(ls "$findings" | grep -c "^$t-" || true)
    found=$((after - before))
    [ "$rc" -ne 0 ] && [ "$found" -eq 0 ] && found=1   # a failure libFuzzer left no file for
    printf '%-10s %12s %10s %8s %s\n' "$t" "${execs:-?}" "${rate:-?}" "$corpus" "$found"
    printf '%s\t%s\t%s\t%s\t%s\t%s\t%s\n' "$(date -u +%Y-%m-%dT%H:%M:%SZ)" "$t" "$seconds" "${execs:-0}" \
        "${rate:-0}" "$corpus" "$found" >> "$log"
    if [ "$found" -gt 0 ]; then
        status=1
        grep -m 3 -E '^(==[0-9]+==ERROR|SUMMARY|fuzz:|.*runtime error)' "$out" | sed 's/^/    /'
        echo "    log: $out"
    fi
done
echo "executions so far (all runs in $log):"
awk -F '\t' 'NR > 1 { n[$2] += $4 } END { for (t in n) printf "  %-10s %d\n", t, n[t] }' "$log" | sort
exit $status
