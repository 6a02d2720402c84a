#!/bin/sh
# run.sh - the bad-input suite (issue 12): generates every case at run time (nothing stored), runs
# bin/resplat on each and checks its exit status, its one-line message and that nothing is left in
# the output directory or in TMPDIR. The cases: every reader (PLY ascii, binary LE and BE, LAS 1.2
# and 1.4, XYZ, OBJ, zstd-compressed and stdin), every header field that sizes an allocation or a
# loop, truncation at many offsets, compression bombs, non-finite and extreme values, numeric
# options (of resplat and of the other tools), splat PLYs with lying counts or bad values read back by
# resplat-eval and resplat-render, and degenerate geometry (1, 2, 3 points, collinear,
# coplanar, identical, huge and tiny spans), which must succeed. Prints "bad inputs: N passed, N
# failed, N skipped"; exits 1 if any failed.
# Usage (from the repository root): BIN=bin sh tests/bad/run.sh [NAME_PATTERN]  (a grep -E pattern
# selecting cases by name). Run by make test through tests/cli/bad_inputs.sh.
BIN=${BIN:-bin}
R=$BIN/resplat
G=$BIN/resplat-gen
ONLY=${1:-}
LIMIT=${RS_BAD_TIMEOUT:-20}
W=$(mktemp -d "${TMPDIR:-/tmp}/rs-bad.XXXXXX") || exit 2
trap 'rm -rf "$W"' EXIT
D=$W/in O=$W/out TD=$W/tmp
mkdir "$D" || exit 2
pass=0 fail=0 skip=0
who=resplat   # the program whose messages judge reads

# ---- the checks --------------------------------------------------------------------------------

selected() { [ -z "$ONLY" ] || printf '%s\n' "$1" | grep -Eq -- "$ONLY"; }
bad() {
    fail=$((fail + 1))
    echo "FAIL $name: $*"
    [ -s "$W/err" ] && head -n 3 "$W/err" | sed 's/^/    /'
    return 0
}
# entries DIR: e = the names in DIR (hidden ones too), found without starting a process or a
# subshell (the suite runs about 180 cases: processes are most of its time).
entries() {
    e=
    for f in "$1"/* "$1"/.[!.]* "$1"/..?*; do
        if [ -e "$f" ] || [ -L "$f" ]; then e="$e ${f##*/}"; fi
    done
    e=${e# }
}
# leftovers WANT_OUTPUT: 0 if TMPDIR is empty and the output directory holds o.ply alone (WANT_OUTPUT
# 1) or nothing (0).
leftovers() {
    entries "$TD"
    [ -z "$e" ] || { bad "left in TMPDIR: $e"; return 1; }
    entries "$O"
    if [ "$1" -eq 1 ]; then
        [ "$e" = o.ply ] || { bad "output directory holds '$e', not o.ply alone"; return 1; }
    else
        [ -z "$e" ] || { bad "left in the output directory: $e"; return 1; }
    fi
    return 0
}
# fresh: an empty output directory and TMPDIR (made again only if a case left something).
fresh() {
    if [ -d "$O" ] && [ -d "$TD" ]; then
        entries "$O"
        o=$e
        entries "$TD"
        [ -z "$o$e" ] && return 0
    fi
    rm -rf "$O" "$TD"
    mkdir "$O" "$TD"
}
# run ARGS...: resplat ARGS in an empty output directory and TMPDIR; st, $W/err.
run() {
    fresh
    TMPDIR=$TD timeout -k 2 "$LIMIT" "$R" "$@" >"$W/stdout" 2>"$W/err"
    st=$?
}
# lines FILE: k = its number of lines, counted by the shell.
lines() {
    k=0
    while IFS= read -r l || [ -n "$l" ]; do k=$((k + 1)); done <"$1"
}
# judge WANT PREFIX PATTERN: the status, then a failure's one line "resplat: PREFIX: PATTERN" (ERE)
# or a success's summary line "resplat: PATTERN" and its output file.
judge() {
    want=$1 prefix=$2 pat=$3
    [ "$st" -eq "$want" ] || { bad "exit $st, want $want"; return; }
    if [ "$want" -eq 0 ]; then
        grep -Eq -- "^resplat: $pat" "$W/err" || { bad "summary does not match '$pat'"; return; }
        [ -s "$O/o.ply" ] || { bad "no output"; return; }
        leftovers 1 || return
        rm -f "$O/o.ply"
    else
        lines "$W/err"
        [ "$k" -eq 1 ] || { bad "message is not one line"; return; }
        grep -Eq -- "^$who: $prefix$pat\$" "$W/err" || { bad "message does not match '$who: $prefix$pat'"; return; }
        LC_ALL=C grep -q '[^ -~]' "$W/err" && { bad "message holds unprintable bytes"; return; }
        leftovers 0 || return
    fi
    pass=$((pass + 1))
}
# expect NAME WANT PATTERN FILE [OPTIONS...]: resplat OPTIONS FILE -o OUT/o.ply; the message of a
# failure must be "resplat: FILE: PATTERN".
expect() {
    name=$1
    selected "$name" || return 0
    want=$2 pat=$3 file=$4
    shift 4
    if [ "$want" -eq 0 ]; then
        run "$@" -o "$O/o.ply" "$file"      # the summary line is checked
    else
        run -q "$@" -o "$O/o.ply" "$file"   # errors only: warnings do not count as lines
    fi
    judge "$want" "$file: " "$pat"
}
# expect_stdin NAME WANT PATTERN FILE: the same with FILE through a pipe on stdin ("-", named <stdin>;
# its size unknown, so that a lying count is found where the data end).
expect_stdin() {
    name=$1
    selected "$name" || return 0
    fresh
    q=-q
    [ "$2" -eq 0 ] && q=
    cat "$4" | TMPDIR=$TD timeout -k 2 "$LIMIT" "$R" $q -o "$O/o.ply" - >"$W/stdout" 2>"$W/err"
    st=$?
    judge "$2" "<stdin>: " "$3"
}
# expect_opt NAME PATTERN OPTIONS...: bad usage, exit 1 and "resplat: PATTERN", before any reading.
expect_opt() {
    name=$1 pat=$2
    selected "$name" || return 0
    shift 2
    run -q "$@" -o "$O/o.ply" "$D/ok3.xyz"
    judge 1 "" "$pat"
}
# expect_tool NAME PATTERN PROGRAM ARGS...: another tool's bad option value: exit 1, one line
# matching PATTERN, nothing written.
expect_tool() {
    name=$1 pat=$2 prog=$3
    selected "$name" || return 0
    shift 3
    fresh
    TMPDIR=$TD timeout -k 2 "$LIMIT" "$BIN/$prog" "$@" >"$W/stdout" 2>"$W/err"
    st=$?
    who=$prog
    judge 1 "" "$pat"
    who=resplat
}
skip_case() {
    selected "$1" || return 0
    skip=$((skip + 1))
    echo "SKIP $1: $2"
}

# ---- generators --------------------------------------------------------------------------------

# Octal escapes for printf of little-endian integers (two's complement for negative ones).
le16() { printf '\\%03o\\%03o' $(($1 & 255)) $((($1 >> 8) & 255)); }
le32() { printf '\\%03o\\%03o\\%03o\\%03o' $(($1 & 255)) $((($1 >> 8) & 255)) $((($1 >> 16) & 255)) $((($1 >> 24) & 255)); }
le64() { printf '%s%s' "$(le32 $(($1 & 4294967295)))" "$(le32 $((($1 >> 32) & 4294967295)))"; }
# Doubles as octal escapes (little endian; be_ for big endian).
D_NAN='\000\000\000\000\000\000\370\177'
D_INF='\000\000\000\000\000\000\360\177'
D_1E300='\234\165\000\210\074\344\067\176'
D_0_01='\173\024\256\107\341\172\204\077'
D_2E18='\000\310\116\147\155\301\273\103'
BE_1E300='\176\067\344\074\210\000\165\234'
BE_HALF='\077\340\000\000\000\000\000\000'
# poke FILE OFFSET BYTES: overwrite bytes (printf escapes) at OFFSET.
poke() { printf "$3" | dd of="$1" bs=1 seek="$2" conv=notrunc 2>/dev/null; }
# body_at FILE: offset of the first byte after "end_header\n".
body_at() { echo $(($(grep -abo end_header "$1" | head -n 1 | cut -d: -f1) + 11)); }
# cut FILE BYTES OUT: the first BYTES bytes of FILE.
cut_to() { head -c "$2" "$1" >"$3"; }
# txt NAME TEXT: D/NAME from printf TEXT.
txt() { printf "$2" >"$D/$1"; }
PLY_A='ply\nformat ascii 1.0\nelement vertex %s\nproperty float x\nproperty float y\nproperty float z\n'
# ascii_ply NAME COUNT EXTRA_HEADER BODY
ascii_ply() { printf "$PLY_A$3end_header\n$4" "$2" >"$D/$1"; }

# las NAME MINOR FORMAT HEADER_SIZE RECORD_LENGTH COUNT: a LAS 1.MINOR file of COUNT points on a
# 7-wide grid (X = 100 (i mod 7), Y = 100 (i div 7), Z = 3i, scale 0.01, offset 0), data right after
# the header; the 1.4 64-bit count at byte 247 when HEADER_SIZE >= 255.
las() {
    f=$D/$1
    head -c "$4" /dev/zero >"$f"
    poke "$f" 0 'LASF'
    poke "$f" 24 "\\001$(printf '\\%03o' "$2")"
    poke "$f" 94 "$(le16 "$4")$(le32 "$4")"
    poke "$f" 104 "$(printf '\\%03o' "$3")$(le16 "$5")$(le32 "$6")"
    for k in 0 1 2; do poke "$f" $((131 + 8 * k)) "$D_0_01"; done
    [ "$4" -ge 255 ] && poke "$f" 247 "$(le64 "$6")"
    pad=$(printf '%*s' $(($5 - 12)) '' | sed 's/ /\\000/g')
    i=0 recs=
    while [ "$i" -lt "$6" ]; do
        recs=$recs$(le32 $((100 * (i % 7))))$(le32 $((100 * (i / 7))))$(le32 $((3 * i)))$pad
        i=$((i + 1))
    done
    printf "$recs" >>"$f"
}

# ---- inputs ------------------------------------------------------------------------------------

"$G" sphere -n 200 --seed 1 -o "$D/le.ply" || { echo "bad inputs: resplat-gen failed"; exit 1; }
"$G" sphere -n 200 --seed 1 --format ply-be -o "$D/be.ply" || exit 1
"$G" sphere -n 200 --seed 1 --normals -o "$D/len.ply" || exit 1
"$G" sphere -n 200 --seed 1 --format ply-ascii -o "$D/a.ply" || exit 1
LE_AT=$(body_at "$D/le.ply") BE_AT=$(body_at "$D/be.ply") A_AT=$(body_at "$D/a.ply")
txt ok3.xyz '0 0 0\n1 0 0\n0 1 0\n'

# ---- PLY ascii -----------------------------------------------------------------------------------
F=$D/a.ply
expect a_ok 0 "200 points in, [1-9][0-9]* splats out" "$F"
for n in 5 20 $((A_AT - 5)); do
    cut_to "$F" $n "$D/a_cut$n.ply"
    expect a_cut$n 1 "header line [0-9]+ \(byte [0-9]+\): no end_header \(file truncated\?\)" "$D/a_cut$n.ply"
done
for n in $A_AT $((A_AT + 1)) $((A_AT + 1100)); do
    cut_to "$F" $n "$D/a_cut$n.ply"
    expect a_cut$n 1 "header line [0-9]+: element vertex declares 200 rows of at least 6 bytes, more than the [0-9]+ bytes after the header \(file truncated\?\)" "$D/a_cut$n.ply"
done
cut_to "$F" $((A_AT + 3000)) "$D/a_cutrow.ply"
expect a_cut_in_row 1 "vertex [0-9]+ \(line [0-9]+\): row truncated \(no end of line\)" "$D/a_cutrow.ply"
cut_to "$F" $(($(wc -c <"$F") - 3)) "$D/a_cutend.ply"
expect_stdin a_cutend_stdin 1 "vertex 199 \(line [0-9]+\): (bad number|row truncated|too few values).*" "$D/a_cutend.ply"
ascii_ply a_crlf.ply 3 '' '0 0 0\r\n1 0 0\r\n0 1 0\r\n'
expect a_crlf 0 "3 points in, 1 splats out" "$D/a_crlf.ply"
printf 'ply\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n' >"$D/a_nofmt.ply"
expect a_no_format 1 "header \(lines 1-6\): no format line" "$D/a_nofmt.ply"
txt a_badfmt.ply 'ply\nformat ebcdic 1.0\nend_header\n'
expect a_bad_format 1 "header line 2: bad format line" "$D/a_badfmt.ply"
txt a_novert.ply 'ply\nformat ascii 1.0\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n'
expect a_no_vertex 1 "header \(lines 1-5\): no vertex element" "$D/a_novert.ply"
txt a_noxyz.ply 'ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n1 2\n'
expect a_no_xyz 1 "header line 3: element vertex has no x y z properties" "$D/a_noxyz.ply"
for c in -1 1.5 0x10 99999999999999999999 281474976710657; do
    ascii_ply "a_count$c.ply" "$c" '' '1 2 3\n'
    expect "a_count$c" 1 "header line 3: bad element count '$c'" "$D/a_count$c.ply"
done
ascii_ply a_lie.ply 1000000 '' '0 0 0\n1 0 0\n'
expect a_count_lie 1 "header line 3: element vertex declares 1000000 rows of at least 6 bytes, more than the 12 bytes after the header \(file truncated\?\)" "$D/a_lie.ply"
expect_stdin a_count_lie_stdin 1 "vertex 2 \(line 10\): row truncated \(end of file\)" "$D/a_lie.ply"
ascii_ply a_few.ply 1 '' '1 2    \n'
expect a_too_few 1 "vertex 0 \(line 8\): too few values" "$D/a_few.ply"
ascii_ply a_many.ply 1 '' '1 2 3 4\n'
expect a_too_many 1 "vertex 0 \(line 8\): more values than the header declares" "$D/a_many.ply"
for v in x nan inf -inf 1e999 0x10 1.5e -; do
    ascii_ply "a_num$v.ply" 1 '' "1 $v 3\n"
    expect "a_number$v" 1 "vertex 0 \(line 8\): bad number '$v'" "$D/a_num$v.ply"
done
ascii_ply a_ctrl.ply 1 '' '1 2 \033[31m\303\251\n'
expect a_control_bytes 1 "vertex 0 \(line 8\): bad number '\\\\x1b\[31m\\\\xc3\\\\xa9'" "$D/a_ctrl.ply"
ascii_ply a_long.ply 1 '' "1 2 $(printf '%0200d' 7)x\n"
expect a_long_number 1 "vertex 0 \(line 8\): bad number '0{40}\.\.\.'" "$D/a_long.ply"
ascii_ply a_huge.ply 3 '' '1e300 0 0\n0 1 0\n0 0 1\n'
expect a_coordinate_1e300 1 "point 0: coordinate 1e\+300 is out of range \(at most 1e18 in magnitude\)" "$D/a_huge.ply"
ascii_ply a_dup.ply 1 'property float x\n' '1 2 3 4\n'
expect a_duplicate_property 1 "header line 7: property 'x' of element vertex declared twice" "$D/a_dup.ply"
ascii_ply a_vv.ply 1 'element vertex 1\nproperty float x\nproperty float y\nproperty float z\n' '1 2 3\n4 5 6\n'
expect a_second_vertex 1 "header line 7: a second element 'vertex' \(the first at line 3\)" "$D/a_vv.ply"
ascii_ply a_type.ply 1 'property float16 w\n' '1 2 3 4\n'
expect a_unknown_type 1 "header line 7: unknown property type 'float16'" "$D/a_type.ply"
ascii_ply a_listf.ply 1 'element face 1\nproperty list float int vertex_indices\n' '1 2 3\n0\n'
expect a_list_count_float 1 "header line 8: list count type 'float' is not an integer" "$D/a_listf.ply"
ascii_ply a_listn.ply 3 'element face 1\nproperty list uint int vertex_indices\n' '0 0 0\n1 0 0\n0 1 0\n4294967295 0 1 2\n'
expect a_list_count_huge 1 "face 0 \(line 13\): bad list count" "$D/a_listn.ply"
printf 'ply\nformat ascii 1.0\nelement ve\001rtex 1\nend_header\n' >"$D/a_ename.ply"
expect a_element_name_control 1 "header line 3: element name 've\\\\x01rtex' is not printable ASCII" "$D/a_ename.ply"
printf 'ply\nformat ascii 1.0\nelement junk 281474976710656\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n' >"$D/a_empty.ply"
expect a_empty_element_huge 1 "header line 3: element junk has no properties but 281474976710656 rows \(at most 1048576\)" "$D/a_empty.ply"
{ printf 'ply\nformat ascii 1.0\nelement vertex 1\n'; i=0; while [ $i -lt 257 ]; do echo "property float p$i"; i=$((i + 1)); done; } >"$D/a_props.ply"
expect a_too_many_properties 1 "header line 260: more than 256 properties" "$D/a_props.ply"
{ printf 'ply\nformat ascii 1.0\n'; i=0; while [ $i -lt 65 ]; do echo "element e$i 0"; i=$((i + 1)); done; } >"$D/a_elems.ply"
expect a_too_many_elements 1 "header line 67: more than 64 elements" "$D/a_elems.ply"
{ printf 'ply\nformat ascii 1.0\n'; head -c 1100000 /dev/zero | tr '\0' 'c' | fold -w 100 | sed 's/^/comment /'; } >"$D/a_longhdr.ply"
expect a_header_over_1MiB 1 "header line [0-9]+: header longer than 1 MiB" "$D/a_longhdr.ply"
{ printf "$PLY_A" 1; printf 'end_header\n'; head -c 1100000 /dev/zero | tr '\0' '1'; echo; } >"$D/a_longline.ply"
expect a_line_over_1MiB 1 "vertex 0 \(line 8\): line longer than 1 MiB" "$D/a_longline.ply"
printf 'ply\nformat ascii 1.0\nelement vertex 2\nproperty double x\nproperty double y\nproperty double z\nproperty double nx\nproperty double ny\nproperty double nz\nend_header\n0 0 0 0 0 1\n1 1 1 0 1e300 0\n' >"$D/a_nrm.ply"
expect a_normal_1e300 1 "vertex 1 \(line 12\): normal component 1e\+300 beyond the float range" "$D/a_nrm.ply"

# ---- PLY binary little and big endian ------------------------------------------------------------
expect le_ok 0 "200 points in, [1-9][0-9]* splats out" "$D/le.ply"
expect be_ok 0 "200 points in, [1-9][0-9]* splats out" "$D/be.ply"
expect len_ok 0 "200 points in, [1-9][0-9]* splats out" "$D/len.ply"
for n in 3 4 30 $((LE_AT - 1)); do
    cut_to "$D/le.ply" $n "$D/le_cut$n.ply"
    expect le_cut$n 1 "header line [0-9]+ \(byte [0-9]+\): no end_header \(file truncated\?\)" "$D/le_cut$n.ply"
done
for n in $LE_AT $((LE_AT + 1)) $((LE_AT + 23)) $((LE_AT + 24)) $((LE_AT + 2405)) $((LE_AT + 4799)); do
    cut_to "$D/le.ply" $n "$D/le_cut$n.ply"
    expect le_cut$n 1 "header line 4: element vertex declares 200 rows of at least 24 bytes, more than the $((n - LE_AT)) bytes after the header \(file truncated\?\)" "$D/le_cut$n.ply"
done
for n in $((BE_AT + 7)) $((BE_AT + 1000)); do
    cut_to "$D/be.ply" $n "$D/be_cut$n.ply"
    expect be_cut$n 1 "header line 4: element vertex declares 200 rows of at least 24 bytes, more than the $((n - BE_AT)) bytes after the header \(file truncated\?\)" "$D/be_cut$n.ply"
done
cut_to "$D/le.ply" $((LE_AT + 2405)) "$D/le_cutp.ply"
expect_stdin le_cut_stdin 1 "vertex 100: row truncated" "$D/le_cutp.ply"
cut_to "$D/len.ply" $(($(wc -c <"$D/len.ply") - 1)) "$D/len_cutp.ply"
expect_stdin len_cut_stdin 1 "vertex 199: row truncated" "$D/len_cutp.ply"
for v in NAN INF; do
    cp "$D/le.ply" "$D/le_$v.ply"
    eval "poke \"\$D/le_$v.ply\" $((LE_AT + 5 * 24 + 8)) \"\$D_$v\""
    expect le_coordinate_$v 1 "vertex 5: non-finite coordinate" "$D/le_$v.ply"
done
cp "$D/le.ply" "$D/le_big.ply"
poke "$D/le_big.ply" $((LE_AT + 7 * 24 + 16)) "$D_1E300"
expect le_coordinate_1e300 1 "point 7: coordinate 1e\+300 is out of range \(at most 1e18 in magnitude\)" "$D/le_big.ply"
cp "$D/be.ply" "$D/be_big.ply"
poke "$D/be_big.ply" $((BE_AT + 9 * 24)) "$BE_1E300"
expect be_coordinate_1e300 1 "point 9: coordinate 1e\+300 is out of range \(at most 1e18 in magnitude\)" "$D/be_big.ply"
{ printf 'ply\nformat binary_big_endian 1.0\nelement vertex 2\nproperty double x\nproperty double y\nproperty double z\nproperty double nx\nproperty double ny\nproperty double nz\nend_header\n'
  i=0; while [ $i -lt 11 ]; do printf "$BE_HALF"; i=$((i + 1)); done; printf "$BE_1E300"; } >"$D/be_nrm.ply"
expect be_normal_1e300 1 "vertex 1: normal component 1e\+300 beyond the float range" "$D/be_nrm.ply"
for c in 5 281474976710656; do
    { printf 'ply\nformat binary_little_endian 1.0\nelement junk %s\n' $c; sed -n '3,/end_header/p' "$D/le.ply"; tail -c +$((LE_AT + 1)) "$D/le.ply"; } >"$D/le_empty$c.ply"
done
expect le_empty_element_5 0 "200 points in" "$D/le_empty5.ply"
expect le_empty_element_2^48 1 "header line 3: element junk has no properties but 281474976710656 rows \(at most 1048576\)" "$D/le_empty281474976710656.ply"
sed "s/^element vertex 200\$/element vertex 1099511627776/" "$D/le.ply" >"$D/le_lie.ply"
expect le_count_2^40 1 "header line 4: element vertex declares 1099511627776 rows of at least 24 bytes, more than the 4800 bytes after the header \(file truncated\?\)" "$D/le_lie.ply"
{ sed -n '1,/^property double z$/p' "$D/le.ply"; printf 'element face 1\nproperty list uint int vertex_indices\nend_header\n'; tail -c +$((LE_AT + 1)) "$D/le.ply"; printf '\377\377\377\377'; } >"$D/le_list.ply"
expect le_list_count_huge 1 "face 0: bad list count" "$D/le_list.ply"
{ cat "$D/le.ply"; printf 'junk'; } >"$D/le_trail.ply"
expect le_trailing_data 0 "200 points in" "$D/le_trail.ply"

# ---- LAS 1.2 and 1.4 -----------------------------------------------------------------------------
las l12.las 2 1 227 28 50
las l14.las 4 6 375 30 50
expect las12_ok 0 "50 points in, [1-9][0-9]* splats out" "$D/l12.las"
expect las14_ok 0 "50 points in, [1-9][0-9]* splats out" "$D/l14.las"
expect_stdin las12_stdin_ok 0 "50 points in" "$D/l12.las"
for n in 4 100 226; do
    cut_to "$D/l12.las" $n "$D/l12_cut$n.las"
    expect las12_cut$n 1 "header: truncated at byte $n \(227 bytes needed\)" "$D/l12_cut$n.las"
done
cut_to "$D/l14.las" 250 "$D/l14_cut250.las"
expect las14_cut250 1 "header: truncated at byte 250 \(255 bytes needed\)" "$D/l14_cut250.las"
for n in 227 228 $((227 + 28 * 25 + 3)) $((227 + 28 * 50 - 1)); do
    cut_to "$D/l12.las" $n "$D/l12_cut$n.las"
    expect las12_cut$n 1 "header: 50 points of 28 bytes from byte 227 do not fit in the file's $n bytes \(file truncated\?\)" "$D/l12_cut$n.las"
done
cut_to "$D/l12.las" $((227 + 28 * 25 + 3)) "$D/l12_cutp.las"
expect_stdin las12_cut_stdin 1 "point 25 \(byte 927\): record truncated \(header declares 50\)" "$D/l12_cutp.las"
cp "$D/l12.las" "$D/l_v2.las"; poke "$D/l_v2.las" 24 '\002\000'
expect las_version_2.0 1 "header: LAS version 2.0 \(byte 24\) not supported" "$D/l_v2.las"
cp "$D/l12.las" "$D/l_laz.las"; poke "$D/l_laz.las" 104 '\201'
expect las_laz 1 "header: point data format 129 \(byte 104\): compressed \(LAZ\) points not supported" "$D/l_laz.las"
cp "$D/l12.las" "$D/l_f11.las"; poke "$D/l_f11.las" 104 '\013'
expect las_format_11 1 "header: point data format 11 \(byte 104\) not supported" "$D/l_f11.las"
cp "$D/l12.las" "$D/l_hs.las"; poke "$D/l_hs.las" 94 "$(le16 100)"
expect las_header_size 1 "header: header size 100 \(byte 94\) or point data offset 227 \(byte 96\) is bad" "$D/l_hs.las"
cp "$D/l12.las" "$D/l_at.las"; poke "$D/l_at.las" 96 "$(le32 4000000000)"
expect las_data_offset_4e9 1 "header: 50 points of 28 bytes from byte 4000000000 do not fit in the file's 1627 bytes \(file truncated\?\)" "$D/l_at.las"
cp "$D/l12.las" "$D/l_rl.las"; poke "$D/l_rl.las" 105 "$(le16 10)"
expect las_record_short 1 "header: point record length 10 \(byte 105\) too short for point format 1" "$D/l_rl.las"
cp "$D/l12.las" "$D/l_rl0.las"; poke "$D/l_rl0.las" 105 "$(le16 0)"
expect las_record_0 1 "header: point record length 0 \(byte 105\) too short for point format 1" "$D/l_rl0.las"
cp "$D/l12.las" "$D/l_n.las"; poke "$D/l_n.las" 107 "$(le32 4294967295)"
expect las12_count_2^32 1 "header: 4294967295 points of 28 bytes from byte 227 do not fit in the file's 1627 bytes \(file truncated\?\)" "$D/l_n.las"
cp "$D/l14.las" "$D/l_n14.las"; poke "$D/l_n14.las" 247 "$(le64 1125899906842624)"
expect las14_count_2^50 1 "header: point count 1125899906842624 \(byte 247\) is more than 2\^48" "$D/l_n14.las"
cp "$D/l12.las" "$D/l_sc.las"; poke "$D/l_sc.las" 131 "$D_1E300"
expect las_scale_1e300 1 "header: X scale factor 1e\+300 \(byte 131\) and X offset 0 \(byte 155\) give coordinates beyond 1e18 in magnitude" "$D/l_sc.las"
cp "$D/l12.las" "$D/l_sc0.las"; poke "$D/l_sc0.las" 139 '\000\000\000\000\000\000\000\000'
expect las_scale_0 1 "header: Y scale factor \(byte 139\) is 0" "$D/l_sc0.las"
cp "$D/l14.las" "$D/l_scn.las"; poke "$D/l_scn.las" 147 "$D_NAN"
expect las_scale_nan 1 "header: Z scale factor \(byte 147\) is -?nan" "$D/l_scn.las"
cp "$D/l12.las" "$D/l_oi.las"; poke "$D/l_oi.las" 163 "$D_INF"
expect las_offset_inf 1 "header: Y offset \(byte 163\) is inf" "$D/l_oi.las"
cp "$D/l12.las" "$D/l_ob.las"; poke "$D/l_ob.las" 171 "$D_2E18"
expect las_offset_2e18 1 "header: Z scale factor 0.01 \(byte 147\) and Z offset 2e\+18 \(byte 171\) give coordinates beyond 1e18 in magnitude" "$D/l_ob.las"

# ---- XYZ and OBJ ---------------------------------------------------------------------------------
expect xyz_ok 0 "3 points in, 1 splats out" "$D/ok3.xyz"
txt x_comma.xyz '0,0,0\n1,0,0\n0,1,0\n'
expect xyz_commas 0 "3 points in" "$D/x_comma.xyz"
txt x_bad.xyz '1 2 3\n4 5 x\n'
expect xyz_bad_number 1 "line 2: bad number 'x'" "$D/x_bad.xyz"
txt x_nan.xyz '1 2 3\n4 5 nan\n'
expect xyz_nan 1 "line 2: bad number 'nan'" "$D/x_nan.xyz"
txt x_e999.xyz '1 2 1e999\n'
expect xyz_1e999 1 "line 1: bad number '1e999'" "$D/x_e999.xyz"
txt x_two.xyz '1 2\n'
expect xyz_two_numbers 1 "line 1: 2 numbers fit no layout \\(tried: .*\\)" "$D/x_two.xyz"
txt x_bom.xyz '\357\273\2770 0 0\n1 0 0\n0 1 0\n'
expect xyz_utf8_bom 0 "3 points in, 1 splats out" "$D/x_bom.xyz"
txt x_nrm.xyz '0 0 0 0 0 1\n1 0 0 0 1e300 0\n0 1 0 0 0 1\n'
expect xyz_normal_1e300 1 "line 2: normal component 1e\+300 beyond the float range" "$D/x_nrm.xyz"
txt x_huge.xyz '1e308 0 0\n-1e308 1 1\n'
expect xyz_span_beyond_double 1 "point 0: coordinate 1e\+308 is out of range \(at most 1e18 in magnitude\)" "$D/x_huge.xyz"
head -c 2000000 /dev/zero | tr '\0' '1' >"$D/x_long.xyz"
expect xyz_line_over_1MiB 1 "line 1: line longer than 1 MiB" "$D/x_long.xyz"
txt o_ok.obj '# c\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1 2 3\n'
expect obj_ok 0 "3 points in, 1 splats out" "$D/o_ok.obj"
txt o_bad.obj 'v 0 0 x\n'
expect obj_bad_number 1 "line 1: bad number 'x'" "$D/o_bad.obj"
txt o_short.obj 'v 1 2\n'
expect obj_short_vertex 1 "line 1: expected 3 numbers after 'v'" "$D/o_short.obj"

# ---- zstd-compressed input and compression bombs -------------------------------------------------
if command -v zstd >/dev/null 2>&1; then
    zstd -q -c "$D/a.ply" >"$D/z.ply.zst"
    expect zstd_ok 0 "200 points in" "$D/z.ply.zst"
    expect_stdin zstd_stdin_ok 0 "200 points in" "$D/z.ply.zst"
    { printf '\132\052\115\030\004\000\000\000junk'; cat "$D/z.ply.zst"; } >"$D/z_skip.ply.zst"
    expect zstd_skippable_frame 0 "200 points in" "$D/z_skip.ply.zst"
    cut_to "$D/z.ply.zst" $(($(wc -c <"$D/z.ply.zst") - 5)) "$D/z_cut.ply.zst"
    expect zstd_truncated_frame 1 "byte [0-9]+ of the decompressed data: zstd frame truncated" "$D/z_cut.ply.zst"
    zstd -q -c "$D/le_cutp.ply" >"$D/z_le_cut.ply.zst"
    expect zstd_truncated_data 1 "vertex 100: row truncated" "$D/z_le_cut.ply.zst"
    { head -c 100 "$D/z.ply.zst"; head -c 2000 /dev/zero; } >"$D/z_bad.ply.zst"
    expect zstd_corrupt 1 "byte [0-9]+ of the decompressed data: [A-Za-z].+" "$D/z_bad.ply.zst"
    # a line of 4 MiB decompressed from a few hundred bytes: refused at 1 MiB
    head -c 4194304 /dev/zero | tr '\0' '7' | zstd -q >"$D/z_line.xyz.zst"
    expect zstd_bomb_long_line 1 "line 1: line longer than 1 MiB" "$D/z_line.xyz.zst"
    # 16 GiB of face rows after three vertices, from a 1.6 MB file: SIGTERM stops the reader at once
    name=zstd_bomb_sigterm
    if selected "$name"; then
        printf "${PLY_A}element face 2147483648\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n" 3 | zstd -q >"$D/bomb.zst"
        printf '3 0 1 2\n' >"$D/rows"
        i=0; while [ $i -lt 21 ]; do cat "$D/rows" "$D/rows" >"$D/rows2"; mv "$D/rows2" "$D/rows"; i=$((i + 1)); done
        zstd -q -c "$D/rows" >"$D/rows.zst"
        i=0; while [ $i -lt 10 ]; do cat "$D/rows.zst" "$D/rows.zst" >"$D/rows2"; mv "$D/rows2" "$D/rows.zst"; i=$((i + 1)); done
        cat "$D/rows.zst" >>"$D/bomb.zst"
        rm -f "$D/rows" "$D/rows.zst"
        fresh
        TMPDIR=$TD "$R" -o "$O/o.ply" "$D/bomb.zst" >"$W/stdout" 2>"$W/err" &
        pid=$!
        sleep 1
        kill -TERM $pid 2>/dev/null
        t=0
        while kill -0 $pid 2>/dev/null && [ $t -lt 10 ]; do sleep 0.1; t=$((t + 1)); done
        if kill -0 $pid 2>/dev/null; then
            kill -KILL $pid
            wait $pid
            bad "still running 1 s after SIGTERM"
        else
            wait $pid
            st=$?
            if [ "$st" -ne 2 ]; then bad "exit $st, want 2"
            elif ! grep -q "^resplat: interrupted; partial output removed$" "$W/err"; then bad "message"
            elif leftovers 0; then pass=$((pass + 1))
            fi
        fi
    fi
else
    for c in zstd_ok zstd_stdin_ok zstd_skippable_frame zstd_truncated_frame zstd_truncated_data zstd_corrupt \
             zstd_bomb_long_line zstd_bomb_sigterm; do
        skip_case $c "no zstd program here"
    done
fi

# ---- splat PLYs read back by resplat-eval and resplat-render (rs_splats_load) ----------------------
# A count the data cannot hold is refused before it sizes anything (the tools once allocated what
# the header said and reported "cannot read the splats", no place); rows, values and the header are
# checked with the place named.
"$R" -q -o "$D/s.ply" "$D/le.ply" && "$R" -q --format ply-ascii -o "$D/sa.ply" "$D/le.ply" || { echo "bad inputs: resplat failed"; exit 1; }
S_AT=$(body_at "$D/s.ply") SA_AT=$(body_at "$D/sa.ply")
S_N=$(head -c "$S_AT" "$D/s.ply" | sed -n 's/^element vertex //p')
S_LINE=$(head -c "$S_AT" "$D/s.ply" | grep -n '^element vertex' | cut -d: -f1)
# splat_count FROM TO COUNT: TO = FROM with the vertex count COUNT (the rows unchanged).
splat_count() {
    at=$(body_at "$D/$1")
    { head -c "$at" "$D/$1" | sed "s/^element vertex .*/element vertex $3/"; tail -c +$((at + 1)) "$D/$1"; } >"$D/$2"
}
# expect_splats NAME PATTERN FILE: resplat-eval and resplat-render refuse FILE with "FILE: PATTERN".
expect_splats() {
    expect_tool "$1_eval" "$3: $2" resplat-eval "$D/le.ply" "$3"
    expect_tool "$1_render" "$3: $2" resplat-render -o "$O/o.png" "$3"
}
S_FIT="header line $S_LINE: %s splats do not fit in the $(($(wc -c <"$D/s.ply") - S_AT)) bytes after the header \(binary rows of 72 bytes: $S_N at most\)"
for c in $((S_N + 1)) $((10 * S_N)) 2147483648 281474976710656; do
    splat_count s.ply "s_count$c.ply" "$c"
    expect_splats "splat_count_lie_$c" "$(printf "$S_FIT" "$c")" "$D/s_count$c.ply"
done
for c in -1 1.5 0x10 281474976710657; do
    splat_count s.ply "s_count$c.ply" "$c"
    expect_splats "splat_count_bad_$c" "header line $S_LINE: bad element count '$c'" "$D/s_count$c.ply"
done
splat_count sa.ply sa_lie1.ply $((S_N + 1))
expect_splats splat_ascii_count_lie_1 "line $((S_LINE + 17 + S_N)): input ends after $S_N of the header's $((S_N + 1)) splats" "$D/sa_lie1.ply"
splat_count sa.ply sa_lie.ply 1000000
expect_splats splat_ascii_count_lie "header line $S_LINE: 1000000 splats do not fit in the [0-9]+ bytes after the header \(ascii rows of 30 or more bytes: [0-9]+ at most\)" "$D/sa_lie.ply"
if command -v zstd >/dev/null 2>&1; then
    zstd -q -f "$D/s_count$((S_N + 1)).ply" -o "$D/s_lie.ply.zst"
    expect_splats splat_count_lie_zstd "byte $(wc -c <"$D/s.ply") of the decompressed data: input ends after $S_N of the header's $((S_N + 1)) splats" "$D/s_lie.ply.zst"
else
    skip_case splat_count_lie_zstd "no zstd program here"
fi
cp "$D/s.ply" "$D/s_nan.ply"
poke "$D/s_nan.ply" $((S_AT + 72 * 3 + 8)) "$D_NAN"
expect_splats splat_centre_nan "byte $((S_AT + 72 * 3)) \(splat 3\): property 'y' = -?nan is out of range" "$D/s_nan.ply"
cp "$D/s.ply" "$D/s_big.ply"
poke "$D/s_big.ply" $((S_AT + 72 * 2 + 24)) '\377\377\177\177'   # nx = FLT_MAX: in range
poke "$D/s_big.ply" $((S_AT + 72 * 4 + 68)) '\377\377\377\377'   # scalar_count -1
expect_splats splat_count_negative "byte $((S_AT + 72 * 4)) \(splat 4\): property 'scalar_count' = -1 is out of range" "$D/s_big.ply"
{ head -c "$SA_AT" "$D/sa.ply" | sed "s/^element vertex .*/element vertex 1/"; printf '0 0 0 1e300 0 1 1 1 0 0 1 1 0 0 5\n'; } >"$D/sa_nx.ply"
expect_splats splat_normal_1e300 "line $((S_LINE + 17)) \(splat 0\): property 'nx' = 1e\+300 is out of range" "$D/sa_nx.ply"
{ head -c "$SA_AT" "$D/sa.ply" | sed "s/^element vertex .*/element vertex 1/"; printf '0.25 0.25 0.25 0 0 1 1 1 0 0 1 1 0 0\n'; } >"$D/sa_few.ply"
expect_splats splat_ascii_too_few "line $((S_LINE + 17)) \(splat 0\): property 'scalar_count' is not a finite number" "$D/sa_few.ply"
{ head -c "$SA_AT" "$D/sa.ply" | sed "s/^element vertex .*/element vertex 1/; s/^property float nz\$/property float nz\nproperty float nx/"; printf '0 0 0 0 0 1 0 1 1 0 0 1 1 0 0 5\n'; } >"$D/sa_dup.ply"
expect_splats splat_duplicate_property "header line $((S_LINE + 7)): property 'nx' of element vertex declared twice" "$D/sa_dup.ply"

# ---- numeric options -----------------------------------------------------------------------------
expect_opt opt_zstd_level_1.5 "--zstd-level: expected a whole number, got '1.5'" --zstd-level 1.5
expect_opt opt_zstd_level_hex "--zstd-level: expected a decimal number in \[-7, 22\], got '0x3'" --zstd-level 0x3
expect_opt opt_k_hex "--k: expected a decimal number in \[3, 255\], got '0x10'" --k 0x10
expect_opt opt_threshold_hexfloat "--threshold: expected a decimal number in \[0, 1e\+06\], got '0x1p-3'" --threshold 0x1p-3
expect_opt opt_threshold_inf "--threshold: expected a decimal number in \[0, 1e\+06\], got 'inf'" --threshold inf
expect_opt opt_cone_nan "--cone: expected a decimal number in \[0.1, 180\], got 'nan'" --cone nan
expect_opt opt_j_space "-j: expected a decimal number in \[1, 256\], got ' 2'" -j ' 2'
expect_opt opt_j_garbage "-j: expected a decimal number in \[1, 256\], got '2abc'" -j 2abc
expect_opt opt_target_fraction "--target: expected a whole number, got '1.5'" --target 1.5
expect_opt opt_memory_hex "--memory: expected a size like 256M, got '0x10M'" --memory 0x10M
expect_opt opt_memory_suffix "--memory: expected a size like 256M, got '12Q'" --memory 12Q
expect_opt opt_max_error_exponent "--max-error: expected a decimal number in \(0, 1e\+300\] or a percentage, got '1.5e'" --max-error 1.5e
expect_opt opt_ratio_hex_percent "--ratio: expected a decimal number in \(0, 1\] or a percentage, got '0x1%'" --ratio 0x1%

# the other tools' numeric options (hex, signs and fractions were taken by strtod, strtoul and atoi)
expect_tool opt_gen_noise_hex "bad value '0x1' for --noise \(see --help\)" resplat-gen sphere --noise 0x1 -o "$O/o.ply"
expect_tool opt_baseline_target_hex "bad option or value: --target 0x10 \(try -h\)" resplat-baseline random --target 0x10 -o "$O/o.ply" "$D/ok3.xyz"
expect_tool opt_eval_k_sign "-k needs an integer in \[3, 64\]" resplat-eval -k +5 "$D/ok3.xyz" "$D/ok3.xyz"
expect_tool opt_render_ss_fraction "bad value for --ss \(try -h\)" resplat-render --ss 1.5 -o "$O/o.png" "$D/ok3.xyz"
expect_tool opt_render_radius_hex "bad value for --radius \(try -h\)" resplat-render --radius 0x1 -o "$O/o.png" "$D/ok3.xyz"

# ---- degenerate geometry: must succeed -----------------------------------------------------------
txt g1.xyz '1 2 3\n'
expect geom_1_point 0 "1 points in, 1 splats out" "$D/g1.xyz"
txt g2.xyz '1 2 3\n4 5 6\n'
expect geom_2_points 0 "2 points in, 1 splats out" "$D/g2.xyz"
txt g2s.xyz '1 2 3\n1 2 3\n'
expect geom_2_identical 0 "2 points in, 1 splats out" "$D/g2s.xyz"
expect geom_3_points 0 "3 points in, 1 splats out" "$D/ok3.xyz"
awk 'BEGIN { for (i = 0; i < 100; i++) print i, 2 * i, 3 * i }' >"$D/gcol.xyz"
expect geom_collinear 0 "100 points in, [1-9][0-9]* splats out" "$D/gcol.xyz"
awk 'BEGIN { for (i = 0; i < 30; i++) for (j = 0; j < 30; j++) print i, j, 0 }' >"$D/gplane.xyz"
expect geom_coplanar 0 "900 points in, [1-9][0-9]* splats out" "$D/gplane.xyz"
awk 'BEGIN { for (i = 0; i < 1000; i++) print 1, 1, 1 }' >"$D/gsame.xyz"
expect geom_identical_1000 0 "1000 points in, [1-9][0-9]* splats out" "$D/gsame.xyz"
awk 'BEGIN { for (i = 0; i < 30; i++) for (j = 0; j < 30; j++) printf "%.17g %.17g 0\n", i * 3e16, j * 3e16 }' >"$D/ghuge.xyz"
expect geom_span_1e18 0 "900 points in, [1-9][0-9]* splats out" "$D/ghuge.xyz"
awk 'BEGIN { for (i = 0; i < 30; i++) for (j = 0; j < 30; j++) printf "%.17g %.17g 0\n", i * 1e-12, j * 1e-12 }' >"$D/gtiny.xyz"
expect geom_span_3e-11 0 "900 points in, [1-9][0-9]* splats out" "$D/gtiny.xyz"
ascii_ply g0.ply 0 '' ''
expect geom_0_points 0 "0 points in, 0 splats out" "$D/g0.ply"

echo "bad inputs: $pass passed, $fail failed, $skip skipped"
[ "$fail" -eq 0 ]
