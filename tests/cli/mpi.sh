#!/bin/sh
# mpi.sh - resplat-mpi under mpirun (3 ranks, oversubscribed) on a 1M-point cloud of 40 tiles:
#   - output byte-identical to resplat's with the same --tile-points, from a file and from stdin;
#   - from a file every rank reads its own byte range (its -v line counts its points: each rank has
#     about a third, together all; its tile file is in the work directory), for binary PLY, LAS (to a
#     LAS output) and XYZ text (120k points, 32 tiles and more); a partition of 3 ranks resumed by 2;
#   - a bad line in rank 2's range of a text file: one line naming rank 2, the file and the line's
#     number in the whole file; no output;
#   - a rerun with the same --work-dir reuses the partition and every tile result;
#   - a worker rank killed with SIGKILL mid-run: mpirun fails, no output; the rerun runs only the
#     tiles without a result (counted: the results on disk = the tiles it reports as done before),
#     and its output is byte-identical;
#   - a truncated input: one line from resplat-mpi naming the file, exit non-zero, no output, no
#     finished partition; a damaged tile file: one line naming the rank and the tile, no output;
#   - other arguments against a used work directory: refused with one line.
# Skipped (exit 77) where bin/resplat-mpi was not built (no mpicc) or mpirun is missing.
# Run from the repository root with $BIN = directory of the programs (default bin).
BIN=${BIN:-bin}
[ -x "$BIN/resplat-mpi" ] || { echo "mpi: skipped: no mpicc (bin/resplat-mpi not built)"; exit 77; }
command -v mpirun >/dev/null 2>&1 || { echo "mpi: skipped: no mpirun"; exit 77; }
T=$(mktemp -d "${TMPDIR:-/tmp}/mpi.XXXXXX") || exit 1
bg=
trap '[ -n "$bg" ] && kill -KILL "$bg" 2>/dev/null; rm -rf "$T"' EXIT
fails=0
fail() { echo "FAIL: $*"; fails=$((fails + 1)); }
# Open MPI in a container: shared memory and loopback only, no single-copy mechanism (no CMA across
# namespaces), no warnings about a missing network or about being root.
OMPI_MCA_btl=self,vader
OMPI_MCA_btl_vader_single_copy_mechanism=none
OMPI_MCA_rmaps_base_oversubscribe=1
OMPI_MCA_btl_base_warn_component_unused=0
export OMPI_MCA_btl OMPI_MCA_btl_vader_single_copy_mechanism OMPI_MCA_rmaps_base_oversubscribe \
       OMPI_MCA_btl_base_warn_component_unused
# Under make asan: Open MPI's own allocations (MPI_Init's, its plugins') are still held at exit and
# LeakSanitizer would fail every rank; the library's part is leak-checked by test_wire and
# test_stream, the rest of AddressSanitizer's checks stay on here.
ASAN_OPTIONS=${ASAN_OPTIONS:+$ASAN_OPTIONS:}detect_leaks=0
export ASAN_OPTIONS
mpi() { mpirun --allow-run-as-root --oversubscribe -np "$@"; }
TP=25000   # 1M points of the scene: 40 tiles or more

"$BIN/resplat-gen" scene -n 1000000 --seed 5 -o "$T/in.ply" || fail "resplat-gen"
"$BIN/resplat" "$T/in.ply" --tile-points $TP -o "$T/ref.ply" -v -v 2>"$T/ref.err" || fail "resplat: $(cat "$T/ref.err")"
tiles=$(sed -n 's/^resplat: \([0-9]*\) tiles, partition.*/\1/p' "$T/ref.err")
[ "${tiles:-0}" -ge 32 ] || fail "the reference run has ${tiles:-no} tiles (want 32 or more)"

# from stdin, -j 2: the whole run in one go
mpi 3 "$BIN/resplat-mpi" - --tile-points $TP -j 2 -o "$T/b.ply" --work-dir "$T/w2" <"$T/in.ply" 2>"$T/err" ||
    fail "stdin: mpirun failed: $(cat "$T/err")"
cmp -s "$T/ref.ply" "$T/b.ply" || fail "stdin: output differs from resplat's"

# from a file: a worker killed with SIGKILL after a few of its tiles (its -v lines give its pid)
mpi 3 "$BIN/resplat-mpi" "$T/in.ply" --tile-points $TP -v -o "$T/c.ply" --work-dir "$T/w3" </dev/null 2>"$T/kill.err" &
bg=$!
victim=
for i in $(seq 600); do
    victim=$(sed -n 's/^resplat-mpi: rank 1 (pid \([0-9]*\)): tile .* done.*/\1/p' "$T/kill.err" | sed -n 3p)
    [ -n "$victim" ] && break
    kill -0 "$bg" 2>/dev/null || break
    sleep 0.1
done
[ -n "$victim" ] && kill -KILL "$victim"
wait "$bg"; st=$?
bg=
[ -n "$victim" ] || fail "kill: no rank 1 finished 3 tiles: $(cat "$T/kill.err")"
# each rank read its own range: a third of the points each (not 0, not all), all of them together
ranges() {   # FILE.err: the points of ranks 0, 1, 2 (their -v lines)
    for r in 0 1 2; do sed -n "s/^resplat-mpi: rank $r: partition: \([0-9]*\) points of its byte range.*/\1/p" "$1"; done
}
check_ranges() {   # WHAT FILE.err TOTAL WORKDIR
    set -- "$1" "$2" "$3" "$4" $(ranges "$2")
    [ $# -eq 7 ] || { fail "$1: not 3 ranks reading ranges: $(cat "$2")"; return; }
    [ $(($5 + $6 + $7)) -eq "$3" ] || fail "$1: the ranges hold $5 + $6 + $7 points, not $3"
    for p in $5 $6 $7; do
        [ "$p" -gt $(($3 / 4)) ] && [ "$p" -lt $(($3 / 2)) ] || fail "$1: a rank read $p of $3 points (want about a third)"
    done
    for r in 0000 0001 0002; do [ -s "$4/tiles.zst.$r" ] || fail "$1: no tile file tiles.zst.$r of rank ${r#000}"; done
}
check_ranges "file" "$T/kill.err" 1000000 "$T/w3"
[ "$st" -ne 0 ] || fail "kill: mpirun exited 0 after a rank was killed"
[ -e "$T/c.ply" ] && fail "kill: output left after the killed run"
ls -A "$T" | grep -q '^\.c\.ply' && fail "kill: temporary output left: $(ls -A "$T")"
done_before=$(ls "$T/w3" | grep -c '^tile-[0-9]*\.res$')
[ "$done_before" -gt 0 ] && [ "$done_before" -lt "$tiles" ] || fail "kill: $done_before of $tiles tiles done before the kill"
mpi 3 "$BIN/resplat-mpi" "$T/in.ply" --tile-points $TP -o "$T/c.ply" --work-dir "$T/w3" </dev/null 2>"$T/err" ||
    fail "resume: mpirun failed: $(cat "$T/err")"
cmp -s "$T/ref.ply" "$T/c.ply" || fail "resume: output differs from resplat's"
grep -q "$tiles tiles on 3 ranks: $((tiles - done_before)) run now, $done_before done by an earlier run in .* (partition reused)" "$T/err" ||
    fail "resume: counts (want $((tiles - done_before)) run now, $done_before reused): $(cat "$T/err")"
ls "$T/w3" | grep -q '\.tmp' && fail "resume: temporaries left in the work directory: $(ls "$T/w3")"

# the same again: the partition and every result reused
rm -f "$T/c.ply"
mpi 3 "$BIN/resplat-mpi" "$T/in.ply" --tile-points $TP -o "$T/c.ply" --work-dir "$T/w3" </dev/null 2>"$T/err" ||
    fail "rerun: mpirun failed: $(cat "$T/err")"
cmp -s "$T/ref.ply" "$T/c.ply" || fail "rerun: output differs from resplat's"
grep -q "0 run now, $tiles done by an earlier run in .* (partition reused)" "$T/err" || fail "rerun: counts: $(cat "$T/err")"

# other arguments against that work directory: refused, nothing written
mpi 2 "$BIN/resplat-mpi" "$T/in.ply" --tile-points 30000 -o "$T/other.ply" --work-dir "$T/w3" </dev/null 2>"$T/err" &&
    fail "other arguments: accepted"
[ "$(grep -c '^resplat-mpi:' "$T/err")" -eq 1 ] && grep -q "holds another run" "$T/err" ||
    fail "other arguments: message: $(cat "$T/err")"
[ -e "$T/other.ply" ] && fail "other arguments: output written"

# a truncated input, read by rank 0: one line naming the file, no output, no finished partition
head -c 6000000 "$T/in.ply" >"$T/cut.ply"
mpi 3 "$BIN/resplat-mpi" "$T/cut.ply" --tile-points $TP -o "$T/d.ply" --work-dir "$T/w4" </dev/null 2>"$T/err" &&
    fail "truncated input: mpirun exited 0"
[ "$(grep -c '^resplat-mpi:' "$T/err")" -eq 1 ] && grep -q '^resplat-mpi: .*cut.ply' "$T/err" ||
    fail "truncated input: not one line naming the file: $(cat "$T/err")"
[ -e "$T/d.ply" ] && fail "truncated input: output written"
[ -e "$T/w4/manifest" ] && fail "truncated input: the partition is marked finished"

# a damaged tile file (cut in half) under a finished partition with no results: the ranks that read
# past its end fail; one line names the rank, the tile and the file; no output
rm -f "$T/w3"/tile-*.res
size=$(wc -c <"$T/w3/tiles.zst.0001")
truncate -s $((size / 2)) "$T/w3/tiles.zst.0001"
mpi 3 "$BIN/resplat-mpi" "$T/in.ply" --tile-points $TP -o "$T/e.ply" --work-dir "$T/w3" </dev/null 2>"$T/err" &&
    fail "damaged tile file: mpirun exited 0"
[ "$(grep -c '^resplat-mpi:' "$T/err")" -eq 1 ] && grep -q '^resplat-mpi: rank [12]: tile [0-9]*: .*tiles.zst.0001' "$T/err" ||
    fail "damaged tile file: not one line naming the rank, the tile and the file: $(cat "$T/err")"
[ -e "$T/e.ply" ] && fail "damaged tile file: output written"

# attributes (colour and intensity): carried through the tile results, fresh and resumed
"$BIN/resplat-gen" scene -n 200000 --seed 3 --colour -o "$T/col.ply" || fail "resplat-gen --colour"
"$BIN/resplat" "$T/col.ply" --tile-points 10000 -o "$T/col-ref.ply" 2>"$T/err" || fail "resplat colour: $(cat "$T/err")"
grep -aq '^property uchar red' "$T/col-ref.ply" || fail "colour: the reference has no red"
mpi 3 "$BIN/resplat-mpi" "$T/col.ply" --tile-points 10000 -o "$T/col-mpi.ply" --work-dir "$T/w5" </dev/null 2>"$T/err" ||
    fail "colour: mpirun failed: $(cat "$T/err")"
cmp -s "$T/col-ref.ply" "$T/col-mpi.ply" || fail "colour: output differs from resplat's"
rm -f "$T/col-mpi.ply" "$T/w5"/tile-00000[0-4].res
mpi 2 "$BIN/resplat-mpi" "$T/col.ply" --tile-points 10000 -o "$T/col-mpi.ply" --work-dir "$T/w5" </dev/null 2>"$T/err" ||
    fail "colour resumed: mpirun failed: $(cat "$T/err")"
cmp -s "$T/col-ref.ply" "$T/col-mpi.ply" || fail "colour resumed: output differs from resplat's"
grep -q " 5 run now, .* (partition reused)" "$T/err" || fail "colour resumed: counts: $(cat "$T/err")"

# LAS (with its colour) to LAS, and XYZ text, each rank on its range: resplat's output byte for byte
for f in las xyz; do
    "$BIN/resplat-gen" scene -n 120000 --seed 7 --colour --format $f -o "$T/r.$f" || fail "resplat-gen --format $f"
    o=ply && [ $f = las ] && o=las
    "$BIN/resplat" "$T/r.$f" --tile-points 3000 -o "$T/r-ref.$o" -v -v 2>"$T/err" || fail "resplat $f: $(cat "$T/err")"
    n=$(sed -n 's/^resplat: \([0-9]*\) tiles, partition.*/\1/p' "$T/err")
    [ "${n:-0}" -ge 32 ] || fail "$f: the reference run has ${n:-no} tiles (want 32 or more)"
    mpi 3 "$BIN/resplat-mpi" "$T/r.$f" --tile-points 3000 -v -o "$T/r-mpi.$o" --work-dir "$T/w-$f" </dev/null 2>"$T/$f.err" ||
        fail "$f: mpirun failed: $(cat "$T/$f.err")"
    cmp -s "$T/r-ref.$o" "$T/r-mpi.$o" || fail "$f: output differs from resplat's"
    check_ranges "$f" "$T/$f.err" 120000 "$T/w-$f"
done
# the text partition of 3 ranges resumed by 2 ranks, 6 results deleted
rm -f "$T/r-mpi.ply" "$T/w-xyz"/tile-00001[0-5].res
mpi 2 "$BIN/resplat-mpi" "$T/r.xyz" --tile-points 3000 -o "$T/r-mpi.ply" --work-dir "$T/w-xyz" </dev/null 2>"$T/err" ||
    fail "xyz resumed: mpirun failed: $(cat "$T/err")"
cmp -s "$T/r-ref.ply" "$T/r-mpi.ply" || fail "xyz resumed: output differs from resplat's"
grep -q " 6 run now, .* (partition reused)" "$T/err" || fail "xyz resumed: counts: $(cat "$T/err")"

# a bad number on line 110001 of 120001 (a header line, then the points): in rank 2's range
awk 'NR == 110001 { print "0.5 0.25 1e x 1 2 3"; next } { print }' "$T/r.xyz" >"$T/bad.xyz"
mpi 3 "$BIN/resplat-mpi" "$T/bad.xyz" --tile-points 3000 -o "$T/bad.ply" --work-dir "$T/w-bad" </dev/null 2>"$T/err" &&
    fail "bad line: mpirun exited 0"
[ "$(grep -c '^resplat-mpi:' "$T/err")" -eq 1 ] && grep -q "^resplat-mpi: rank 2: .*bad.xyz: line 110001: bad number" "$T/err" ||
    fail "bad line: not one line naming rank 2, the file and line 110001: $(cat "$T/err")"
[ -e "$T/bad.ply" ] && fail "bad line: output written"
[ -e "$T/w-bad/manifest" ] && fail "bad line: the partition is marked finished"

[ "$fails" -eq 0 ] || exit 1
echo "mpi: ok ($tiles tiles; the resumed run reused $done_before)"
