#!/bin/sh
# seeds.sh - writes the hand-made seeds of tests/fuzz/corpus/TARGET/seed-* (a few hundred bytes each;
# the corpus's other files, crash-* and slow-*, are minimised findings and stay). Run from the
# repository root after changing a seed; the output is committed, so `make test` needs neither this
# script nor zstd(1). Binary fields are written by le N VALUE (N bytes, little endian) and be N VALUE.
set -eu
command -v zstd >/dev/null || { echo "seeds.sh: needs zstd(1) for the zstd seeds" >&2; exit 1; }
root=tests/fuzz/corpus
for t in ply las text obj zstd options resample; do
    mkdir -p "$root/$t"
    rm -f "$root/$t"/seed-*
done

# le N V / be N V: the low N bytes of the integer V (64-bit shell arithmetic; doubles as bit patterns).
le() { n=$1 v=$2; while [ "$n" -gt 0 ]; do printf "\\$(printf %03o $((v & 255)))"; v=$((v >> 8)); n=$((n - 1)); done; }
be() { n=$1 v=$2; while [ "$n" -gt 0 ]; do n=$((n - 1)); printf "\\$(printf %03o $(((v >> (8 * n)) & 255)))"; done; }
zeros() { head -c "$1" /dev/zero; }
F1=0x3F800000 FH=0x3F000000 FM1=0xBF800000                      # float 1, 0.5, -1
D1=0x3FF0000000000000 DM=0x3F50624DD2F1A9FC DC=0x4059000000000000 # double 1, 0.001, 100

# ---- PLY ----
p=$root/ply
printf 'ply\nformat ascii 1.0\ncomment normals\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nproperty float nx\nproperty float ny\nproperty float nz\nend_header\n0 0 0 0 0 1\n1 0 0 0 0 1\n0 1 0 0 0 1\n' > "$p/seed-ascii-normals.ply"
printf 'ply\nformat ascii 1.0\nelement vertex 4\nproperty double x\nproperty double y\nproperty double z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n3 0 1 2\n4 0 1 2 3\n' > "$p/seed-ascii-faces.ply"
printf 'ply\r\nformat ascii 1.0\r\nobj_info crlf\r\nelement face 1\r\nproperty list uint8 int32 vertex_index\r\nelement vertex 3\r\nproperty float32 x\r\nproperty float32 y\r\nproperty float32 z\r\nproperty uchar red\r\nend_header\r\n3 2 1 0\r\n-1.5e3 2.25 .5 255\r\n1e-3 -0 7 0\r\n3 4 5 9\r\n' > "$p/seed-face-first-crlf.ply"
{ printf 'ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nelement tristrips 1\nproperty list int int vertex_indices\nend_header\n'
  le 4 0; le 4 0; le 4 0;  le 4 $F1; le 4 0; le 4 0;  le 4 0; le 4 $F1; le 4 0;  le 4 $F1; le 4 $F1; le 4 0
  le 4 6; le 4 0; le 4 1; le 4 2; le 4 -1; le 4 3; le 4 2; } > "$p/seed-le-strips.ply"
{ printf 'ply\nformat binary_big_endian 1.0\ncomment big endian, normals, a colour\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nproperty float nx\nproperty float ny\nproperty float nz\nproperty uchar alpha\nend_header\n'
  for i in 0 1 2; do be 4 $((i == 1 ? F1 : 0)); be 4 $((i == 2 ? FM1 : 0)); be 4 $FH; be 4 0; be 4 0; be 4 $F1; be 1 200; done; } > "$p/seed-be-normals.ply"
{ printf 'ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty char a\nproperty uchar b\nproperty short c\nproperty ushort d\nproperty int e\nproperty uint f\nproperty double x\nproperty double y\nproperty double z\nproperty int8 g\nproperty uint16 h\nelement extra 2\nproperty list ushort uint ids\nproperty float w\nend_header\n'
  for i in 0 1; do le 1 -1; le 1 255; le 2 -300; le 2 65535; le 4 -7; le 4 7; le 8 $DC; le 8 $((i ? D1 : 0)); le 8 $DM; le 1 1; le 2 2; done
  le 2 2; le 4 5; le 4 6; le 4 $FH; le 2 0; le 4 $F1; } > "$p/seed-all-types.ply"

# ---- LAS ---- las V MINOR FORMAT RECORD_LENGTH HEADER_SIZE VLR_BYTES COUNT: a header, junk VLR bytes, 3 points.
las() {
    minor=$1 fmt=$2 rl=$3 hs=$4 vlr=$5
    printf 'LASF'; zeros 20; le 1 1; le 1 "$minor"; zeros 68   # to byte 94
    le 2 "$hs"; le 4 $((hs + vlr)); le 4 0; le 1 "$fmt"; le 2 "$rl"; le 4 $((minor >= 4 ? 0 : 3)); zeros 20
    le 8 $DM; le 8 $DM; le 8 $DM; le 8 0; le 8 $DC; le 8 0; zeros 48   # scales, offsets, extents: to 227
    if [ "$hs" -gt 227 ]; then zeros 20; le 8 3; zeros $((hs - 255)); fi  # 1.3/1.4 fields, 64-bit count
    zeros "$vlr"
    for i in 0 1 2; do le 4 $((i * 1000)); le 4 $((-i * 7)); le 4 $((i * i)); zeros $((rl - 12)); done
}
las 2 0 20 227 0 > "$root/las/seed-12-format0.las"
las 2 3 36 227 54 > "$root/las/seed-12-format3-vlr.las"
las 4 6 32 375 10 > "$root/las/seed-14-format6.las"

# ---- XYZ / PTS text ----
t=$root/text
printf '0 0 0\n1 0 0\n0 1 0\n1 1 0.5\n' > "$t/seed-xyz3.xyz"
printf 'x,y,z,nx,ny,nz\n# comment\n1.5,2.5,3.5,0,0,1\n\n-1e2;2E-2;3.25 ;0;1;0\n4\t5\t6\t1\t0\t0\n' > "$t/seed-xyz6-separators.xyz"
printf '3\n0.1 0.2 0.3 -1024 255 0 0\n1.1 1.2 1.3 12 0 255 0\n2.1 2.2 2.3 800 0 0 255\n' > "$t/seed-pts.pts"
printf '0.30000000000000004 1.7976931348623157e308 2.2250738585072014e-308\n4.9e-324 -0.0 123456789012345678901234567890\n9007199254740993 0.1e-22 1e22\n' > "$t/seed-numbers.xyz"
printf '  \t 1 2 3 4 5\r\n7 8 9 10 11\r\n' > "$t/seed-five-columns-crlf.xyz"

# ---- OBJ ----
o=$root/obj
printf '# cube corner\nmtllib m.mtl\no thing\nv 0 0 0\nv 1 0 0 0.5 0.5 0.5\nv 1 1 0\nv 0 1 0\nvn 0 0 1\nvt 0 0\ng side\nusemtl red\ns off\nf 1 2 3\nf 1/1 3/1 4/1\nf 1//1 2//1 3//1 4//1\nf -4/1/1 -3/1/1 -2/1/1\n' > "$o/seed-quads.obj"
printf 'f 1 2 3\nv 0 0 0\nv 0 0 1\nv 0 1 0\nl 1 2\np 3\n' > "$o/seed-face-first.obj"

# ---- zstd ---- (framing of the inputs above)
z=$root/zstd
zstd -q -c -3 "$p/seed-ascii-faces.ply" > "$z/seed-ply.zst"
zstd -q -c -1 "$t/seed-xyz6-separators.xyz" > "$z/seed-xyz.zst"
{ zstd -q -c "$t/seed-xyz3.xyz"; zstd -q -c "$t/seed-xyz3.xyz"; } > "$z/seed-two-frames.zst"
zstd -q -c --no-check "$root/las/seed-12-format0.las" > "$z/seed-las-nocheck.zst"
{ le 4 0x184D2A50; le 4 5; printf 'skip!'; zstd -q -c "$o/seed-quads.obj"; } > "$z/seed-skippable-first.zst"
# 80 kB of rows, more than the 64 KiB buffer of a frame without a content size (widened, compacted,
# refilled mid-line) and fewer than the target's 4096 points and 128 KiB; a 32 KiB window (zstd then needs 96 KiB of buffer)
rows() { awk 'BEGIN { for (i = 0; i < 2000; i++) print "1.000000000000 2.000000000000 3.000000000000" }'; }
rows | zstd -q -c -3 --no-content-size --zstd=wlog=15 > "$z/seed-refill-no-size.zst"
# a first frame of a few rows (a 4 KiB buffer at first) and the 80 kB after it: widened, doubling
{ zstd -q -c "$t/seed-xyz3.xyz"; rows | zstd -q -c -3 --no-content-size --zstd=wlog=15; } > "$z/seed-widen-two-frames.zst"

# ---- options (NUL or newline between arguments) ----
a=$root/options
printf 'in.ply\n-o\nout.ply\n--memory\n256M\n--ratio\n5%%\n' > "$a/seed-memory-ratio"
printf -- '--target=1000\n-j2\nx.xyz\n--format=ply-be\n--memory=64kB\n' > "$a/seed-target-eq"
printf -- '--max-error\n1%%\n--weights\n0.2,0.8\n--threshold\n0.1\n--k\n16\n--max-cluster\n30\nin\n' > "$a/seed-paper"
printf -- '--zstd-level\n3\n--tile-points\n5000\n--cone\n15\n--sigma-pos\n3\n--sigma-normal\n10\n--max-iter\n30\n--tolerance\n1e-3\n--\n-in\n' > "$a/seed-engine"
printf -- '1.5T\000-q\000--raw-centroid\000--no-progress\000-f\000--tmp\000/tmp\000-\000' > "$a/seed-nul-flags"

# ---- resample: flags k scale offset halo, then int16 x y z [int8 nx ny nz] per point ----
r=$root/resample
grid() {   # grid FLAGS K SCALE OFFSET HALO N Z: an N x N plane (z = Z * x * y, a saddle if Z != 0)
    le 1 "$1"; le 1 "$2"; le 1 "$3"; le 1 "$4"; le 1 "$5"
    for i in $(seq 0 $(($6 - 1))); do for j in $(seq 0 $(($6 - 1))); do
        le 2 $((i * 100)); le 2 $((j * 100)); le 2 $(($7 * i * j))
        if [ $(($1 & 1)) -eq 1 ]; then le 1 0; le 1 0; le 1 127; fi
    done; done
}
grid 0 16 0 0 0 8 0 > "$r/seed-plane"
grid 1 8 246 0 12 8 20 > "$r/seed-saddle-normals-halo"
grid 4 5 60 100 0 5 3 > "$r/seed-target-huge"
grid 8 12 196 200 0 6 0 > "$r/seed-paper-tiny"
grid 12 3 0 0 0 4 0 > "$r/seed-max-error"
{ le 1 0; le 1 4; le 1 0; le 1 0; le 1 0; for i in $(seq 1 40); do le 2 7; le 2 7; le 2 7; done; } > "$r/seed-identical"
{ le 1 0; le 1 4; le 1 0; le 1 0; le 1 0; for i in $(seq 1 30); do le 2 $((i * 10)); le 2 $((i * 20)); le 2 $((i * 30)); done; } > "$r/seed-collinear"
{ le 1 0; le 1 4; le 1 0; le 1 0; le 1 0; le 2 0; le 2 0; le 2 0; le 2 100; le 2 0; le 2 0; le 2 0; le 2 100; le 2 0; } > "$r/seed-three"
ls "$root"/*/seed-* | wc -l | sed 's/$/ seeds written/'
