#!/bin/sh
# CLI tests of text input layouts: x y z intensity r g b (7 unnamed columns), the same with --columns,
# PTS and a named first line all give the bytes of the plain x y z file (before: intensity, r and g
# were read as normals); 6 unnamed columns x y z r g b fail with the layouts tried, and read with
# --columns; --columns on a PLY input fails with one line and writes nothing. Run from the repository root.
BIN=${BIN:-bin}
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
fail() { echo "FAIL: $*"; exit 1; }
awk 'BEGIN { srand(3); for (i = 0; i < 20000; i++) { z = 2 * rand() - 1; t = 6.2831853 * rand(); r = sqrt(1 - z * z);
             printf "%.17g %.17g %.17g %d %d %d %d\n", r * cos(t), r * sin(t), z, 1000 * rand(), 255 * rand(), 255 * rand(), 255 * rand() } }' >"$T/seven.xyz"
awk '{ print $1, $2, $3 }' "$T/seven.xyz" >"$T/three.xyz"
awk '{ print $1, $2, $3, $5, $6, $7 }' "$T/seven.xyz" >"$T/rgb.xyz"
{ echo 20000; cat "$T/seven.xyz"; } >"$T/seven.pts"
{ echo "//X,Y,Z,Intensity,R,G,B"; tr ' ' ',' <"$T/seven.xyz"; } >"$T/named.txt"
R="$BIN/resplat"
"$R" -q "$T/three.xyz" -o "$T/three.ply" || fail "three columns"
"$R" -q "$T/seven.xyz" -o "$T/seven.ply" || fail "seven columns"
cmp -s "$T/three.ply" "$T/seven.ply" || fail "x y z intensity r g b differs from x y z"
# named, declared and PTS columns are attributes: without them the bytes of x y z, with them its
# splats and intensity red green blue after them
"$R" -q --attributes none "$T/seven.xyz" --columns x,y,z,intensity,red,green,blue -o "$T/declared.ply" || fail "--columns"
cmp -s "$T/three.ply" "$T/declared.ply" || fail "--columns differs from x y z"
"$R" -q --attributes none "$T/seven.pts" -o "$T/pts.ply" || fail "PTS"
cmp -s "$T/three.ply" "$T/pts.ply" || fail "PTS differs from x y z"
"$R" -q --attributes none "$T/named.txt" -o "$T/named.ply" || fail "named columns"
cmp -s "$T/three.ply" "$T/named.ply" || fail "named columns differ from x y z"
for f in "seven.xyz --columns x,y,z,intensity,red,green,blue" seven.pts named.txt; do
    set -- $f
    "$R" -q "$T/$1" $2 $3 -o "$T/attr.ply" || fail "$1 with attributes"
    [ "$(sed -n '/^property/p; /^end_header/q' "$T/attr.ply" | tail -n 4 | tr '\n' ' ')" = \
      "property float intensity property uchar red property uchar green property uchar blue " ] ||
        fail "$1: intensity red green blue not in the output: $(sed -n '/^property/p; /^end_header/q' "$T/attr.ply" | tail -n 4)"
    [ "$(grep -c '^element vertex' "$T/attr.ply")" -eq 1 ] && [ "$(sed -n 's/^element vertex //p' "$T/attr.ply")" = "$(sed -n 's/^element vertex //p' "$T/three.ply")" ] ||
        fail "$1: another splat count with attributes"
done
"$R" "$T/rgb.xyz" -o "$T/rgb.ply" 2>"$T/err" && fail "x y z r g b read as normals"
grep -q "rgb.xyz: line 1: 6 numbers without column names .*(tried: " "$T/err" || fail "x y z r g b: message: $(cat "$T/err")"
[ "$(wc -l <"$T/err")" -eq 1 ] && [ ! -e "$T/rgb.ply" ] || fail "x y z r g b: not one line, or output left"
"$R" -q --attributes none "$T/rgb.xyz" --columns x,y,z,r,g,b -o "$T/rgb.ply" || fail "x y z r g b with --columns"
cmp -s "$T/three.ply" "$T/rgb.ply" || fail "x y z r g b with --columns differs from x y z"
"$R" "$T/three.ply" --columns x,y,z -o "$T/bad.ply" 2>"$T/err" && fail "--columns on a PLY accepted"
grep -q "three.ply: --columns given, but the input is ply" "$T/err" || fail "--columns on PLY: $(cat "$T/err")"
[ ! -e "$T/bad.ply" ] || fail "--columns on PLY: output left"
echo "text_in: ok"
