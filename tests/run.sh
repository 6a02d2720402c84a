#!/bin/sh
# run.sh - `make test`: runs every unit-test program given as arguments, then every CLI test script in
# tests/cli/ (but lib.sh, the helpers they source), each under coreutils `timeout` (RS_TEST_TIMEOUT
# seconds each, default 300; one killed by it is a failure naming it). Counts are of test cases:
#   - a unit-test program prints "NAME: N passed, N failed, N skipped" as a line of stdout (test.h,
#     rs_test_finish) and exits 0 when nothing failed; the runner adds up the three numbers. A program
#     that exits non-zero counts at least one failure; one that prints no such line (a crash) counts one.
#   - a CLI script is one case: exit 0 passed, exit 77 skipped (automake's convention; its last line of
#     output says why), any other exit failed.
# Closing line "tests: N passed, N failed, N skipped"; exits non-zero if anything failed.
# Each runs with TMPDIR set to a fresh directory, removed after it, so that a program stopped by the
# timeout leaves nothing behind. Run from the repository root; $BIN (the programs, default bin) is
# passed on to the scripts.
limit=${RS_TEST_TIMEOUT:-300}
case $limit in
'' | *[!0-9]* | 0) echo "run.sh: RS_TEST_TIMEOUT must be a positive number of seconds, not '$limit'" >&2; exit 2 ;;
esac
if command -v timeout >/dev/null 2>&1; then
    limited() { timeout -k 10 "$limit" "$@"; }
else
    echo "run.sh: no timeout(1) here (coreutils); running without a time limit" >&2
    limited() { "$@"; }
fi
# under_timeout CMD...: CMD under the limit, in a scratch TMPDIR; its status.
under_timeout() {
    scratch=$(mktemp -d "${TMPDIR:-/tmp}/rs-run.XXXXXX") || return 125
    (TMPDIR=$scratch; export TMPDIR; limited "$@")
    st=$?
    rm -rf "$scratch"
    return $st
}
pass=0; fail=0; skip=0

# timed_out RC: true if RC is timeout's status for a command it stopped (124 TERM, 137 KILL after -k).
timed_out() { [ "$1" -eq 124 ] || [ "$1" -eq 137 ]; }

for t in "$@"; do
    out=$(under_timeout "$t" 2>&1)
    rc=$?
    name=$(basename "$t")
    [ -n "$out" ] && printf '%s\n' "$out" | tail -n 30
    # the program's own count line, the last one if it printed several
    counts=$(printf '%s\n' "$out" | sed -n "s/^$name: \([0-9]*\) passed, \([0-9]*\) failed, \([0-9]*\) skipped\$/\1 \2 \3/p" | tail -n 1)
    if timed_out "$rc"; then
        fail=$((fail + 1)); echo "FAILED: $t (timed out after $limit s; RS_TEST_TIMEOUT sets the limit)"
        continue
    fi
    if [ -z "$counts" ]; then
        fail=$((fail + 1)); echo "FAILED: $t (exit $rc, no count line)"
        continue
    fi
    np=${counts%% *} rest=${counts#* }
    nf=${rest%% *} ns=${rest#* }
    if [ "$rc" -ne 0 ] && [ "$nf" -eq 0 ]; then nf=1; fi
    pass=$((pass + np)); fail=$((fail + nf)); skip=$((skip + ns))
    [ "$rc" -eq 0 ] && [ "$nf" -eq 0 ] || echo "FAILED: $t (exit $rc)"
done

for s in tests/cli/*.sh; do
    [ -f "$s" ] || continue
    [ "$s" = tests/cli/lib.sh ] && continue   # the scripts' shared helpers, sourced by them
    out=$(under_timeout sh "$s" 2>&1)
    rc=$?
    if [ "$rc" -eq 0 ]; then
        # a script that counts cases of its own ends with a line saying "N passed": shown
        counts=$(printf '%s\n' "$out" | tail -n 1 | grep -E '[0-9]+ passed')
        pass=$((pass + 1)); echo "$s: ok${counts:+ ($counts)}"
    elif [ "$rc" -eq 77 ]; then
        skip=$((skip + 1)); echo "SKIP $s: $(printf '%s\n' "$out" | tail -n 1)"
    elif timed_out "$rc"; then
        fail=$((fail + 1)); echo "FAILED: $s (timed out after $limit s; RS_TEST_TIMEOUT sets the limit)"
        printf '%s\n' "$out" | tail -n 30
    else
        fail=$((fail + 1)); echo "FAILED: $s (exit $rc)"; printf '%s\n' "$out" | tail -n 30
    fi
done
echo "tests: $pass passed, $fail failed, $skip skipped"
[ "$fail" -eq 0 ]
