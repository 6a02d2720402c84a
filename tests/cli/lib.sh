# lib.sh - helpers shared by the CLI test scripts, sourced (`. tests/cli/lib.sh`), never run alone
# (tests/run.sh skips it). The sourcing script sets T (its scratch directory) and fails=0 first.

# fail MESSAGE: count a failure and say what it was.
fail() { echo "FAIL: $*"; fails=$((fails + 1)); }

# expect_error CMD...: CMD exits 1 with exactly one line on stderr and nothing on stdout.
expect_error() {
    "$@" >"$T/out" 2>"$T/err"
    rc=$?
    [ "$rc" -eq 1 ] || fail "$* exited $rc, expected 1"
    [ "$(wc -l <"$T/err")" -eq 1 ] || fail "$*: stderr is not one line: $(cat "$T/err")"
    [ -s "$T/out" ] && fail "$*: wrote to stdout"
}

# header_count FILE: the count of "element vertex N" in a PLY header.
header_count() { head -c 4096 "$1" | tr -d '\r' | awk '/^element vertex /{print $3; exit} /^end_header/{exit}'; }
