#!/bin/sh
# Runs every unit-test program given as arguments, then every CLI test script in tests/cli/.
# Prints one closing line "N passed, N failed" and exits non-zero if anything failed.
pass=0; fail=0
for t in "$@"; do
    if out=$("$t" 2>&1); then pass=$((pass + 1)); else fail=$((fail + 1)); echo "FAILED: $t"; fi
    echo "$out" | tail -n 30
done
for s in tests/cli/*.sh; do
    [ -f "$s" ] || continue
    if out=$(sh "$s" 2>&1); then pass=$((pass + 1)); echo "$s: ok"; else fail=$((fail + 1)); echo "FAILED: $s"; echo "$out" | tail -n 30; fi
done
echo "tests: $pass passed, $fail failed"
[ "$fail" -eq 0 ]
