#!/bin/sh
# gen.sh - CLI tests of resplat-gen: exit codes and messages, determinism per seed, exact counts,
# unit normals, points exactly on the sphere, noise of the requested size, mesh sampling.
# Run from the repository root with $BIN = directory of the programs (default bin).
BIN=${BIN:-bin}
GEN=$BIN/resplat-gen
DATA=${RS_SHARED_DATA:-../shared/data}
T=$(mktemp -d "${TMPDIR:-/tmp}/gen-test.XXXXXX") || exit 1
trap 'rm -rf "$T"' EXIT
fails=0

. tests/cli/lib.sh   # fail, expect_error, header_count

# --help and usage errors
"$GEN" --help >"$T/help" 2>&1 || fail "--help exited non-zero"
for s in sphere cylinder plane torus cube bump scene strips mesh:FILE; do
    grep -q "$s" "$T/help" || fail "--help does not list $s"
done
expect_error "$GEN"
expect_error "$GEN" nosuchshape -o "$T/x.ply"
grep -q "unknown shape" "$T/err" || fail "bad shape message: $(cat "$T/err")"
expect_error "$GEN" sphere -n -5 -o "$T/x.ply"
expect_error "$GEN" sphere -n 10x -o "$T/x.ply"
expect_error "$GEN" sphere --noise -1 -o "$T/x.ply"
expect_error "$GEN" sphere --format pdf -o "$T/x.ply"
expect_error "$GEN" sphere --bogus -o "$T/x.ply"
expect_error "$GEN" sphere -n
expect_error "$GEN" sphere cube -o "$T/x.ply"
expect_error "$GEN" mesh:"$T/does-not-exist.ply" -o "$T/x.ply"
[ -e "$T/x.ply" ] && fail "a failed run left its output behind"

# determinism: same seed -> byte-identical, other seed -> different
for s in sphere scene strips; do
    "$GEN" $s -n 5000 --seed 7 --normals -o "$T/a.ply" || fail "$s seed 7"
    "$GEN" $s -n 5000 --seed 7 --normals -o "$T/b.ply" || fail "$s seed 7 again"
    "$GEN" $s -n 5000 --seed 8 --normals -o "$T/c.ply" || fail "$s seed 8"
    cmp -s "$T/a.ply" "$T/b.ply" || fail "$s: same seed gave different output"
    cmp -s "$T/a.ply" "$T/c.ply" && fail "$s: different seeds gave identical output"
done
"$GEN" sphere -n 5000 --seed 7 --normals -o "$T/a.ply" || fail "sphere to a file"
"$GEN" sphere -n 5000 --seed 7 --normals >"$T/d.ply" || fail "sphere to stdout"
cmp -s "$T/a.ply" "$T/d.ply" || fail "stdout output differs from file output"

# exact counts, in the PLY header (binary LE and BE, ascii) and in xyz lines
for s in sphere cylinder plane torus cube bump scene strips; do
    for n in 1 12345; do
        "$GEN" $s -n $n -o "$T/p.ply" || fail "$s -n $n"
        [ "$(header_count "$T/p.ply")" = "$n" ] || fail "$s -n $n: header says $(header_count "$T/p.ply")"
    done
    "$GEN" $s -n 777 --format xyz -o "$T/p.xyz" || fail "$s xyz"
    [ "$(grep -c '[0-9]' "$T/p.xyz")" -eq 777 ] || fail "$s: xyz has $(grep -c '[0-9]' "$T/p.xyz") points, not 777"
done
for f in ply-be ply-ascii; do
    "$GEN" torus -n 4321 --format $f -o "$T/p.ply" || fail "torus --format $f"
    [ "$(header_count "$T/p.ply")" = 4321 ] || fail "--format $f: wrong header count"
done
"$GEN" bump -n 10k -o "$T/p.ply" && [ "$(header_count "$T/p.ply")" = 10000 ] || fail "-n 10k is not 10000"
# LAS: the same points (to its scale) with their colour, read back by resplat
"$GEN" torus -n 4321 --colour --format las -o "$T/p.las" || fail "torus --format las"
[ "$(head -c 4 "$T/p.las")" = LASF ] || fail "--format las: not LAS"
"$BIN/resplat" "$T/p.las" -o "$T/p-las.ply" 2>"$T/las.err" || fail "--format las: resplat: $(cat "$T/las.err")"
grep -q '^resplat: 4321 points in' "$T/las.err" || fail "--format las: not 4321 points: $(cat "$T/las.err")"
grep -aq '^property uchar red' "$T/p-las.ply" || fail "--format las: no colour carried"

# normals: unit length, six per line with --normals; sphere points exactly at distance 1
for s in sphere cylinder plane torus cube bump scene strips; do
    "$GEN" $s -n 20000 --normals --format xyz -o "$T/n.xyz" || fail "$s --normals"
    bad=$(awk 'NF > 0 && $1 !~ /^#/ { if (NF < 6) { b++; next } l = sqrt($4*$4 + $5*$5 + $6*$6);
               if (l < 1 - 1e-6 || l > 1 + 1e-6) b++ } END { print b + 0 }' "$T/n.xyz")
    [ "$bad" -eq 0 ] || fail "$s: $bad normals not of unit length"
done
"$GEN" sphere -n 50000 --normals --format xyz -o "$T/s.xyz" || fail "sphere xyz"
awk 'NF > 0 && $1 !~ /^#/ { d = sqrt($1*$1 + $2*$2 + $3*$3); if (d < 1 - 1e-6 || d > 1 + 1e-6) b++;
     if ($1*$4 + $2*$5 + $3*$6 < 0.999999) o++ }
     END { exit (b + o > 0) }' "$T/s.xyz" || fail "sphere: points off the unit sphere or normals not outward"

# noise: distances from the sphere have the requested standard deviation (5000 samples: +-3%)
"$GEN" sphere -n 5000 --noise 0.01 --format xyz -o "$T/z.xyz" || fail "sphere --noise"
awk 'NF > 0 && $1 !~ /^#/ { e = sqrt($1*$1 + $2*$2 + $3*$3) - 1; s += e * e; n++ }
     END { sd = sqrt(s / n); exit !(sd > 0.0093 && sd < 0.0107) }' "$T/z.xyz" || fail "sphere --noise 0.01: wrong spread"

# area weighting: the cap of bump holds 1.25 pi / (16 - pi + 1.25 pi) = 0.2340 of the points
"$GEN" bump -n 40000 --format xyz -o "$T/b.xyz" || fail "bump xyz"
awk 'NF > 0 && $1 !~ /^#/ { c += ($3 > 1e-9); n++ } END { f = c / n; exit !(f > 0.2275 && f < 0.2405) }' \
    "$T/b.xyz" || fail "bump: cap share is not its area share"

# mesh sampling is exact by area: triangles of area 1 and 3 get 1/4 and 3/4 (40000 samples, 3 sigma),
# a degenerate triangle nothing, and every point lies inside its triangle with the winding's normal
printf 'v 0 0 0\nv 1 0 0\nv 0 2 0\nv 10 0 0\nv 13 0 0\nv 10 2 0\nv 20 0 0\nv 21 0 0\nv 22 0 0\nf 1 2 3\nf 4 5 6\nf 7 8 9\n' >"$T/two.obj"
"$GEN" "mesh:$T/two.obj" -n 40000 --normals --format xyz -o "$T/two.xyz" || fail "mesh:two.obj"
awk 'NF > 0 && $1 !~ /^#/ { n++; if ($3 != 0 || $4 != 0 || $5 != 0 || $6 != 1) bad++
         if ($1 < 5) { a++; if ($1 < 0 || $2 < 0 || $1 + $2 / 2 > 1 + 1e-12) bad++ }
         else if ($1 < 15) { if ($1 < 10 || $2 < 0 || ($1 - 10) / 3 + $2 / 2 > 1 + 1e-12) bad++ }
         else bad++ }
     END { f = a / n; exit !(n == 40000 && bad == 0 && f > 0.2435 && f < 0.2565) }' "$T/two.xyz" ||
    fail "mesh: triangle shares not proportional to area, or points off their triangles"

# mesh sampling of a real scan (if the shared data is present): exact count, points inside the mesh's bounding box
bunny=$DATA/bunny/reconstruction/bun_zipper.ply
if [ -r "$bunny" ]; then
    "$GEN" "mesh:$bunny" -n 3000 --normals --format xyz -o "$T/m.xyz" || fail "mesh sampling"
    awk 'NF > 0 && $1 !~ /^#/ { n++; if ($1 < -0.095 || $1 > 0.062 || $2 < 0.032 || $2 > 0.188 ||
         $3 < -0.063 || $3 > 0.059) b++ } END { exit !(n == 3000 && b == 0) }' "$T/m.xyz" ||
        fail "mesh: wrong count or points outside the bunny's bounding box"
fi

[ "$fails" -eq 0 ] || { echo "gen.sh: $fails failures"; exit 1; }
echo "gen.sh: ok"
