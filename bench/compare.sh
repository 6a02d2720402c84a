#!/bin/sh
# compare.sh - behaviour unchanged: byte-identical output of this tree and of a given commit.
# Builds COMMIT in a temporary git worktree (make -j2 all there; removed at the end) and this tree
# (make -j2 all here, uncommitted changes included), then runs both bin/resplat on every shared model
# of $RS_SHARED_DATA (default ../shared/data) and on the generated bench clouds
# (resplat-gen scene -n 1M and 10M --seed 1), each with -j1 and -j2, read from the file and through
# stdin, at the default tiling and with --tile-points 20000 (many tiles), and cmp's each pair of
# outputs; the generated clouds themselves are compared as well. One line per case, then a summary.
# Usage: sh bench/compare.sh [--quick] [--new-args ARGS] COMMIT
#   --quick leaves out the 10M cloud; --new-args gives this tree's resplat extra arguments (split on
#   spaces), e.g. --new-args "--attributes none" against a commit from before attributes existed.
# Exits 0 if every case is identical, 1 if any differs or fails, 2 on bad usage.
usage() { echo "usage: sh bench/compare.sh [--quick] [--new-args ARGS] COMMIT" >&2; exit 2; }
quick=0
commit=
new_args=
while [ $# -gt 0 ]; do
    case $1 in
    --quick) quick=1 ;;
    --new-args) [ $# -ge 2 ] || usage; new_args=$2; shift ;;
    -h | --help) sed -n '2,12s/^# \{0,1\}//p' "$0"; exit 0 ;;
    -*) usage ;;
    *) [ -z "$commit" ] || usage; commit=$1 ;;
    esac
    shift
done
[ -n "$commit" ] || usage
root=$(cd "$(dirname "$0")/.." && pwd) || exit 2
cd "$root" || exit 2
data=$(cd "${RS_SHARED_DATA:-../shared/data}" 2>/dev/null && pwd)
rev=$(git rev-parse --verify -q "$commit^{commit}") || { echo "compare: '$commit' is not a commit" >&2; exit 2; }

W=$(mktemp -d "${TMPDIR:-/tmp}/rs-compare.XXXXXX") || exit 1
cleanup() {
    if [ -d "$W/ref" ] && ! git worktree remove --force "$W/ref" 2>/dev/null; then
        rm -rf "$W/ref"
        git worktree prune
    fi
    rm -rf "$W"
}
trap cleanup EXIT
trap 'exit 130' INT TERM
mkdir "$W/tmp" || exit 1

# build DIR LABEL: make -j2 all in DIR, its log in $W/build-LABEL.log.
build() {
    echo "compare: building $2 ($1)" >&2
    make -C "$1" -j2 all >"$W/build-$2.log" 2>&1 && return 0
    echo "compare: the build of $2 failed:" >&2
    tail -n 20 "$W/build-$2.log" >&2
    exit 1
}
git worktree add -q --detach "$W/ref" "$rev" || exit 1
build "$W/ref" "$commit"
build "$root" "this tree"
OLD=$W/ref/bin
NEW=$root/bin
same=0; differ=0; failed=0

# outcome LABEL A B: compares files A and B and prints the case's line.
outcome() {
    if cmp -s "$2" "$3"; then
        same=$((same + 1)); echo "identical  $1 ($(wc -c <"$2") bytes)"
    else
        differ=$((differ + 1)); echo "DIFFERENT  $1: $(cmp "$2" "$3" 2>&1 | head -n 1)"
    fi
}

# run BIN OUT MODE IN ARGS...: BIN/resplat ARGS on IN (MODE file or stdin) into OUT; its status.
run() {
    r_bin=$1 r_out=$2 r_mode=$3 r_in=$4
    shift 4
    if [ "$r_mode" = file ]; then
        "$r_bin/resplat" -q --tmp "$W/tmp" "$@" "$r_in" -o "$r_out" 2>"$r_out.err"
    else
        "$r_bin/resplat" -q --tmp "$W/tmp" "$@" - -o "$r_out" <"$r_in" 2>"$r_out.err"
    fi
}

# cases NAME IN: every -j, input mode and tiling on IN, both builds, one line each.
cases() {
    for j in 1 2; do
        for mode in file stdin; do
            for tiling in default 20000; do
                set -- "-j$j"
                [ "$tiling" = default ] || set -- "$@" --tile-points "$tiling"
                label="$(printf '%-40s' "$name") -j$j $mode tiles=$tiling"
                run "$OLD" "$W/old.ply" "$mode" "$in" "$@"; rc_old=$?
                # shellcheck disable=SC2086 # new_args split on spaces on purpose
                run "$NEW" "$W/new.ply" "$mode" "$in" "$@" $new_args; rc_new=$?
                if [ "$rc_old" -ne 0 ] || [ "$rc_new" -ne 0 ]; then
                    failed=$((failed + 1))
                    echo "FAILED     $label: exit $rc_old (reference), $rc_new (this tree): $(cat "$W/old.ply.err" "$W/new.ply.err" | head -n 1)"
                else
                    outcome "$label" "$W/old.ply" "$W/new.ply"
                fi
                rm -f "$W/old.ply" "$W/new.ply" "$W/old.ply.err" "$W/new.ply.err"
            done
        done
    done
}

echo "compare: $commit ($(git rev-parse --short "$rev")) against this tree ($(git rev-parse --short HEAD)$(git diff --quiet HEAD 2>/dev/null || echo ' + uncommitted changes'))${new_args:+, this tree with $new_args}"
if [ -z "$data" ]; then
    failed=$((failed + 1)); echo "FAILED     shared data: no folder ${RS_SHARED_DATA:-../shared/data}"
fi
for rel in bunny/reconstruction/bun_zipper.ply bunny/scans/bun000.ply.zst horse/horse.ply igea/igea.ply \
    armadillo/armadillo.obj lidar/autzen_trim.las; do
    [ -n "$data" ] || break
    name=$rel in=$data/$rel
    if [ ! -r "$in" ]; then
        failed=$((failed + 1)); echo "FAILED     $rel: not in $data"
        continue
    fi
    cases
done
sizes=1000000
[ "$quick" -eq 1 ] || sizes="$sizes 10000000"
for n in $sizes; do
    name="scene -n $n --seed 1" in=$W/scene.ply
    "$NEW/resplat-gen" scene -n "$n" --seed 1 -o "$in" || { failed=$((failed + 1)); echo "FAILED     resplat-gen $name"; continue; }
    "$OLD/resplat-gen" scene -n "$n" --seed 1 -o "$W/scene-old.ply" || { failed=$((failed + 1)); echo "FAILED     reference resplat-gen $name"; continue; }
    outcome "$(printf '%-40s' "resplat-gen $name")" "$W/scene-old.ply" "$in"
    rm -f "$W/scene-old.ply"
    cases
    rm -f "$in"
done
[ "$quick" -eq 1 ] && echo "(--quick: the 10M cloud left out)"
echo "compare: $((same + differ + failed)) cases: $same identical, $differ different, $failed failed"
[ "$differ" -eq 0 ] && [ "$failed" -eq 0 ]
