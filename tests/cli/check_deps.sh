#!/bin/sh
# check_deps.sh - `make check-deps` (tests/check_deps.sh) catches a broken layering rule: on a copy of
# src/, an include of <stdio.h>, and separately of "io/io.h" and of <mpi.h>, planted in a core/ file makes it fail
# with a line naming that file; the pristine copy passes. Run from the repository root.
T=$(mktemp -d "${TMPDIR:-/tmp}/check-deps.XXXXXX") || exit 1
trap 'rm -rf "$T"' EXIT
fails=0
fail() { echo "FAIL: $*"; fails=$((fails + 1)); }

cp -R src "$T/pristine" || exit 1
victim=$(cd "$T/pristine" && ls core/*.c | head -n 1)
[ -n "$victim" ] || { echo "FAIL: no core/*.c in src/"; exit 1; }

sh tests/check_deps.sh "$T/pristine" >"$T/out" 2>&1 || fail "the pristine copy fails: $(cat "$T/out")"

# plant INCLUDE: a copy of src/ with INCLUDE at the end of $victim must fail, naming $victim.
plant() {
    rm -rf "$T/planted"
    cp -R src "$T/planted" || exit 1
    printf '#include %s\n' "$1" >>"$T/planted/$victim"
    if sh tests/check_deps.sh "$T/planted" >"$T/out" 2>&1; then
        fail "#include $1 in $victim passes check_deps.sh"
    else
        grep -qF "$victim" "$T/out" || fail "#include $1 in $victim: the message does not name the file: $(cat "$T/out")"
        grep -qF "$1" "$T/out" || fail "#include $1 in $victim: the message does not name the include: $(cat "$T/out")"
    fi
}
plant '<stdio.h>'
plant '"io/io.h"'
plant '<mpi.h>'

[ "$fails" -eq 0 ] || { echo "check_deps.sh: $fails failures"; exit 1; }
echo "check_deps.sh: ok"
