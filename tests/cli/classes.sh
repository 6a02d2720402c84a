#!/bin/sh
# CLI test of class-pure splats (issue 11): on autzen_trim.las the count-weighted class histogram of the
# splats (weights: each splat's scalar_count) equals the input's within 2% for each class, at the
# default ratio and with --target, one tile and many (before: ground, class 2, was 23.7% of the input
# and 7.8% of the splats' points). The input's histogram is read from the LAS records themselves (od),
# the splats' from an ascii PLY. Skipped (77) without the shared data. Run from the repository root.
BIN=${BIN:-bin}
IN=${RS_SHARED_DATA:-../shared/data}/lidar/autzen_trim.las
[ -r "$IN" ] || { echo "skipped: $IN absent"; exit 77; }
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
fail() { echo "FAIL: $*"; exit 1; }

# uint FILE OFFSET BYTES: the little-endian unsigned integer of BYTES bytes at OFFSET of the LAS header.
uint() { od -An -v -t"u$3" -j "$2" -N "$3" "$1" | tr -d ' '; }
off=$(uint "$IN" 96 4)
fmt=$(uint "$IN" 104 1)
len=$(uint "$IN" 105 2)
count=$(uint "$IN" 107 4)
[ "$fmt" -le 5 ] || fail "autzen_trim.las: point format $fmt, expected 0-5"
# classification: byte 15 of a format 0-5 record, its low 5 bits
od -An -v -tu1 -j "$off" -N $((count * len)) -w"$len" "$IN" |
    awk '{ c[$16 % 32]++; n++ } END { for (k in c) printf "%d %.10f\n", k, c[k] / n }' | sort -n >"$T/in.hist"
[ "$(wc -l <"$T/in.hist")" -ge 2 ] || fail "the input holds fewer than 2 classes: $(cat "$T/in.hist")"

# hist PLY: "class share" lines, the shares weighted by scalar_count.
hist() {
    awk '/^property/ { p[$3] = ++np } /^end_header/ { body = 1; next }
         body && NF == np { w = $(p["scalar_count"]); c[$(p["classification"])] += w; n += w }
         END { if (!p["classification"] || !p["scalar_count"]) exit 1
               for (k in c) printf "%d %.10f\n", k, c[k] / n }' "$1" | sort -n
}

for args in "" "--target 2200" "--tile-points 20000"; do
    # shellcheck disable=SC2086
    "$BIN/resplat" -q -j2 $args --format ply-ascii "$IN" -o "$T/out.ply" || fail "resplat $args"
    hist "$T/out.ply" >"$T/out.hist" || fail "$args: no classification or scalar_count in the output"
    # every class of either side, its shares in the input and the splats within 0.02
    awk -v args="$args" 'FNR == NR { a[$1] = $2; k[$1] = 1; next } { b[$1] = $2; k[$1] = 1 }
        END { for (c in k) if (a[c] - b[c] > 0.02 || b[c] - a[c] > 0.02) {
                  printf "class %d: %.4f of the input, %.4f of the splats (%s)\n", c, a[c], b[c], args; bad = 1 }
              exit bad }' "$T/in.hist" "$T/out.hist" || fail "class histogram not kept"
done
exit 0
