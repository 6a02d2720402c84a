#!/bin/sh
# bench_quality.sh - the quality half of `make bench`: the paper's Table 1 layout with the section 5.3
# error (resplat-eval) for every shared model and a dense sampling of the bunny mesh, then resplat
# against five baselines (incremental, hierarchical, voxel, farthest-point sampling, random) at equal
# output size (6% and 2% of the input) under every measure of resplat-eval (MLS projection,
# reconstruction plane, centre-on-surface, coverage, curvature contrast), with issue 10's "must show"
# checks, then figures of the bunny (bench/fig_*.png). Writes bench/out/bench_quality.md and puts it
# in place of the quality sections of bench/results.md. POSIX sh + awk (+ zstd to merge the scans).
# Environment: BIN (programs), RS_SHARED_DATA (../shared/data), BENCH_SIZES (generated counts for
# Table 1; 1000000), BENCH_MODELS (paths under the data directory; bunny/scans/merged = the 10 raw
# scans registered by bun.conf), J (worker threads, 2).
BIN=${BIN:-bin}
DATA=${RS_SHARED_DATA:-../shared/data}
SIZES=${BENCH_SIZES:-1000000}
J=${J:-2}
LIMIT=${BENCH_TIMEOUT:-900}
OUT=bench/out/bench_quality.md
MODELS=${BENCH_MODELS:-"bunny/reconstruction/bun_zipper.ply bunny/scans/merged horse/horse.ply igea/igea.ply
armadillo/armadillo.obj lidar/autzen_trim.las"}
BASELINES="incremental hierarchical voxel fps random"
T=$(mktemp -d "${TMPDIR:-/tmp}/bench-quality.XXXXXX") || exit 1
trap 'rm -rf "$T"' EXIT
HAS_TARGET=$("$BIN/resplat" -h 2>/dev/null | grep -c -- '--target')
mkdir -p bench/out || exit 1
command -v timeout >/dev/null 2>&1 && TO="timeout $LIMIT" || TO=""

# timed TAG CMD...: run CMD under /usr/bin/time -v, stderr to $T/TAG.err, times to $T/TAG.time.
timed() {
    tag=$1
    shift
    $TO /usr/bin/time -v -o "$T/$tag.time" "$@" 2>"$T/$tag.err"
}

# wall TAG / rss TAG: wall seconds and peak RSS (MiB) of the last `timed TAG`.
wall() {
    awk -F': ' '/Elapsed \(wall clock\)/ { n = split($2, p, ":"); s = 0;
        for (i = 1; i <= n; i++) s = s * 60 + p[i]; print s }' "$T/$1.time"
}
rss() {
    awk -F': ' '/Maximum resident set size/ { printf "%.0f", $2 / 1024 }' "$T/$1.time"
}

# summary TAG FIELD: a field of resplat's summary line (points, splats, differential, iteration,
# clustering, total).
summary() {
    awk -v f="$2" '/points in,/ && /splats out/ {
        for (i = 1; i <= NF; i++) {
            if ($(i + 1) == "points") v["points"] = $i
            if ($(i + 1) == "splats") v["splats"] = $i
            if ($(i + 1) == "s:") v["total"] = $i
            if ($i == "differential" || $i == "iteration" || $i == "clustering") v[$i] = $(i + 1)
        }
        print v[f]; exit }' "$T/$1.err"
}

# evaluate ORIGINAL SIMPLIFIED [per-point file]: prints "avg_norm max_norm" (or "failed failed").
evaluate() {
    if [ -n "$3" ]; then pp="--per-point $3"; else pp=""; fi
    # shellcheck disable=SC2086
    if $TO "$BIN/resplat-eval" --measure mls -j "$J" $pp "$1" "$2" >"$T/eval.out" 2>"$T/eval.err"; then
        awk '$1 == "delta_avg_norm" { a = $2 } $1 == "delta_max_norm" { m = $2 } END { print a, m }' "$T/eval.out"
    else
        echo "bench_quality: resplat-eval $1 $2: $(tail -n 1 "$T/eval.err")" >&2
        echo "failed failed"
    fi
}

# sci X: X in the tables' scientific notation ("failed" stays).
sci() { awk -v x="$1" 'BEGIN { if (x == "failed" || x == "") print "failed"; else printf "%.2e", x }'; }

# table1_row LABEL FILE: default resplat run, timed, then its error.
table1_row() {
    if ! timed t1 "$BIN/resplat" "$2" -o "$T/t1.ply" -j "$J"; then
        echo "bench_quality: resplat $1 failed: $(tail -n 1 "$T/t1.err")" >&2
        echo "| $1 | failed | | | | | | | | |"
        return
    fi
    set -- "$1" "$2" "$(evaluate "$2" "$T/t1.ply")"
    pts=$(summary t1 points) w=$(wall t1)
    echo "$3" | awk -v l="$1" -v p="$pts" -v d="$(summary t1 differential)" -v it="$(summary t1 iteration)" \
        -v cl="$(summary t1 clustering)" -v s="$(summary t1 splats)" -v w="$w" -v r="$(rss t1)" '{
        printf "| %s | %d | %s | %s | %s | %d | %.2e | %.2e | %.0f | %s |\n", l, p, d, it, cl, s, $1, $2,
            (w > 0 ? p / w : 0), r }'
    rm -f "$T/t1.ply"
}

# resplat_search FILE TARGET MAXC: bisect --threshold (geometric, in [0.001, 1]) with --max-cluster
# MAXC until resplat's count is within 2% of TARGET (at most 14 runs); the best run's output is left
# in $T/rs.ply and its times in $T/rs.*; prints "count threshold maxc runs".
resplat_search() {
    file=$1 target=$2 maxc=$3 lo=0.001 hi=1 best=-1 bestc=0 bestt=0 runs=0
    while [ $runs -lt 14 ]; do
        t=$(awk -v a="$lo" -v b="$hi" 'BEGIN { printf "%.6g", sqrt(a * b) }')
        runs=$((runs + 1))
        timed try "$BIN/resplat" "$file" -o "$T/try.ply" -j "$J" --threshold "$t" --max-cluster "$maxc" || break
        c=$(summary try splats)
        e=$(awk -v c="$c" -v n="$target" 'BEGIN { d = c - n; print (d < 0 ? -d : d) }')
        if [ "$best" = -1 ] || awk -v e="$e" -v b="$best" 'BEGIN { exit !(e < b) }'; then
            best=$e bestc=$c bestt=$t
            mv "$T/try.ply" "$T/rs.ply"
            cp "$T/try.time" "$T/rs.time"
            cp "$T/try.err" "$T/rs.err"
        fi
        awk -v e="$e" -v n="$target" 'BEGIN { exit !(e <= n / 50) }' && break
        if [ "$c" -gt "$target" ]; then lo=$t; else hi=$t; fi
    done
    echo "$bestc $bestt $maxc $runs"
}

# resplat_sized FILE TARGET MAXC: resplat's output at TARGET splats in $T/rs.ply (times in $T/rs.*):
# `--target` when resplat has it, else the --threshold bisection (--max-cluster raised 4x once if the
# count stays 2% above the target). Prints "count"; the parameters used go to $T/rs.params.
resplat_sized() {
    if [ "$HAS_TARGET" -gt 0 ]; then
        if timed rs "$BIN/resplat" "$1" -o "$T/rs.ply" -j "$J" --target "$2"; then
            echo "--target $2" >"$T/rs.params"
            summary rs splats
        else
            echo "failed: $(tail -n 1 "$T/rs.err")" >"$T/rs.params"
            echo 0
        fi
        return
    fi
    set -- "$1" "$2" "$3" $(resplat_search "$1" "$2" "$3")
    cnt=$4 thr=$5 mc=$6 runs=$7
    if awk -v c="$cnt" -v n="$2" 'BEGIN { exit !(c > 1.02 * n) }'; then
        set -- "$1" "$2" "$3" $(resplat_search "$1" "$2" $(($3 * 4)))
        cnt=$4 thr=$5 mc=$6 runs=$((runs + $7))
    fi
    echo "--threshold $thr --max-cluster $mc ($runs runs searched)" >"$T/rs.params"
    echo "$cnt"
}

# measure_all ORIGINAL SIMPLIFIED: every measure resplat-eval applies, as tab-separated
# "mls_avg mls_max plane_avg plane_max surface_mean coverage_max coverage_mean contrast surface_strata" (normalised;
# "-" where a measure does not apply or failed).
measure_all() {
    if $TO "$BIN/resplat-eval" -j "$J" "$1" "$2" >"$T/all.out" 2>"$T/all.err"; then
        awk '{ v[$1] = $2 } END {
            n = split("delta_avg_norm delta_max_norm plane_delta_avg_norm plane_delta_max_norm surface_mean_norm coverage_max_norm coverage_mean_norm curvature_contrast surface_strata_mean_norm", k, " ")
            for (i = 1; i <= n; i++) printf "%s%s", (k[i] in v ? v[k[i]] : "-"), (i < n ? "\t" : "\n") }' "$T/all.out"
    else
        echo "bench_quality: resplat-eval $1 $2: $(tail -n 1 "$T/all.err")" >&2
        printf -- '-\t-\t-\t-\t-\t-\t-\t-\t-\n'
    fi
}

# merge_scans OUT: the 10 raw bunny scans in world coordinates (bun.conf: p = R(q)^T p + t, README
# gotcha 2) as XYZ text in OUT. 0 or 1.
merge_scans() {
    conf=$DATA/bunny/scans/bun.conf
    [ -r "$conf" ] && command -v zstd >/dev/null 2>&1 || return 1
    : >"$1" || return 1
    while read -r kw f tx ty tz qx qy qz qw; do
        [ "$kw" = bmesh ] || continue
        zstd -dc "$DATA/bunny/scans/$f.zst" 2>/dev/null | awk -v tx="$tx" -v ty="$ty" -v tz="$tz" \
            -v x="$qx" -v y="$qy" -v z="$qz" -v w="$qw" '
            BEGIN { r11 = 1 - 2 * (y * y + z * z); r12 = 2 * (x * y - z * w); r13 = 2 * (x * z + y * w)
                    r21 = 2 * (x * y + z * w); r22 = 1 - 2 * (x * x + z * z); r23 = 2 * (y * z - x * w)
                    r31 = 2 * (x * z - y * w); r32 = 2 * (y * z + x * w); r33 = 1 - 2 * (x * x + y * y) }
            left > 0 { printf "%.9g %.9g %.9g\n", r11 * $1 + r21 * $2 + r31 * $3 + tx,
                       r12 * $1 + r22 * $2 + r32 * $3 + ty, r13 * $1 + r23 * $2 + r33 * $3 + tz; left--; next }
            /^element vertex/ { nv = $3 }
            /^end_header/ { left = nv }' >>"$1" || return 1
    done <"$conf"
    [ -s "$1" ]
}

# model_file PATH: the file to run for a model path ("" if missing); the merged scans are made once.
model_file() {
    if [ "$1" = bunny/scans/merged ]; then
        [ -s "$T/bunny_scans_merged.xyz" ] || merge_scans "$T/bunny_scans_merged.xyz" || rm -f "$T/bunny_scans_merged.xyz"
        [ -s "$T/bunny_scans_merged.xyz" ] && echo "$T/bunny_scans_merged.xyz"
    elif [ -r "$DATA/$1" ]; then
        echo "$DATA/$1"
    fi
}

model_label() { [ "$1" = bunny/scans/merged ] && echo "bunny scans merged (10)" || basename "$1"; }

# compare_model FILE LABEL: one row a method and size into $T/rows.tsv: label, size, target, method,
# parameters, count, seconds, peak RSS, then the measures of measure_all.
compare_model() {
    file=$1 label=$2
    timed base "$BIN/resplat" "$file" -o "$T/base.ply" -j "$J" || { echo "bench_quality: resplat $file failed" >&2; return; }
    n=$(summary base points)
    rm -f "$T/base.ply"
    for frac in 0.06 0.02; do
        target=$(awk -v n="$n" -v f="$frac" 'BEGIN { printf "%d", n * f + 0.5 }')
        pct=$(awk -v f="$frac" 'BEGIN { printf "%d%%", f * 100 }')
        maxc=30
        [ "$frac" = 0.02 ] && maxc=90
        cnt=$(resplat_sized "$file" "$target" "$maxc")
        printf '%s\t%s\t%s\tresplat\t%s\t%s\t%s\t%s\t%s\n' "$label" "$pct" "$target" "$(cat "$T/rs.params")" "$cnt" \
            "$(wall rs)" "$(rss rs)" "$(measure_all "$file" "$T/rs.ply")" >>"$T/rows.tsv"
        for m in $BASELINES; do
            if ! timed bl "$BIN/resplat-baseline" "$m" --target "$target" "$file" -o "$T/bl.ply"; then
                printf '%s\t%s\t%s\t%s\tfailed: %s\t0\t-\t-\t-\t-\t-\t-\t-\t-\t-\t-\t-\n' "$label" "$pct" "$target" "$m" \
                    "$(tail -n 1 "$T/bl.err")" >>"$T/rows.tsv"
                continue
            fi
            par=$(awk '{ for (i = 1; i <= NF; i++) {
                if ($i == "covering") { print "covering radius", $(i + 2); exit }
                if ($i == "radius" || $i == "cell" || $i == "variation" || $i == "seed") { print $i, $(i + 1); exit } } }' "$T/bl.err")
            bc=$(awk '{ for (i = 1; i <= NF; i++) if ($(i + 1) == "points" && $(i + 2) == "out") print $i }' "$T/bl.err")
            printf '%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\n' "$label" "$pct" "$target" "$m" "$par" "$bc" "$(wall bl)" \
                "$(rss bl)" "$(measure_all "$file" "$T/bl.ply")" >>"$T/rows.tsv"
        done
    done
    rm -f "$T/rs.ply" "$T/bl.ply" "$T/try.ply"
}

# tables: the markdown tables and checks of $T/rows.tsv.
tables() {
    awk -F'\t' -v methods="resplat $BASELINES" '
    function sci(x) { return (x == "-" || x == "") ? "–" : sprintf("%.2e", x) }
    function key(r, m) { return r SUBSEP m }
    {
        r = $1 " | " $2 " (" $3 ")"
        if (!(r in seen)) { seen[r] = 1; rows[++nr] = r; pct[r] = $2 }
        par[key(r, $4)] = $5; cnt[key(r, $4)] = $6; sec[key(r, $4)] = $7; mem[key(r, $4)] = $8
        for (i = 9; i <= 17; i++) val[key(r, $4), i - 8] = $i
    }
    # best baseline of measure column c for row r: its name; the value in bestv
    function best(r, c,    j, m, b, v) {
        b = ""; bestv = ""
        for (j = 2; j <= nm; j++) { m = meth[j]; v = val[key(r, m), c]
            if (v != "-" && v != "" && (bestv == "" || v + 0 < bestv + 0)) { bestv = v; b = m } }
        return b
    }
    function ratio(a, b) { return (a == "-" || a == "" || b == "" || b == "-" || b + 0 == 0) ? "–" : sprintf("%.3f", a / b) }
    # table_measure TITLE AVGCOL MAXCOL
    function table_measure(title, ca, cx,    i, j, r, ba, bx, va, vx, line, hdr, sep) {
        print "### " title
        print ""
        hdr = "| model | size |"; sep = "|---|---|"
        for (j = 1; j <= nm; j++) { hdr = hdr " " meth[j] " Δ*avg |"; sep = sep "---|" }
        print hdr " resplat / best baseline (avg) | resplat Δ*max | best baseline Δ*max |"
        print sep "---|---|---|"
        for (i = 1; i <= nr; i++) { r = rows[i]; line = "| " r " |"
            for (j = 1; j <= nm; j++) line = line " " sci(val[key(r, meth[j]), ca]) " |"
            ba = best(r, ca); va = bestv; bx = best(r, cx); vx = bestv
            line = line " " ratio(val[key(r, "resplat"), ca], va) " (" ba ") | " sci(val[key(r, "resplat"), cx]) " | " sci(vx) " (" bx ") |"
            print line
            ra = val[key(r, "resplat"), ca]; rx = val[key(r, "resplat"), cx]
            if (ra == "-" || va == "" || ra + 0 > 0.95 * va) fails[++nf] = "- " r ", " title ": resplat Δ*avg " sci(ra) " is not at most 0.95 x " ba "'"'"'s " sci(va) " (ratio " ratio(ra, va) ")"
            if (rx == "-" || vx == "" || rx + 0 > vx + 0) fails[++nf] = "- " r ", " title ": resplat Δ*max " sci(rx) " is above " bx "'"'"'s " sci(vx)
            checks += 2
        }
        print ""
    }
    END {
        nm = split(methods, meth, " ")
        print "### Sizes and parameters"
        print ""
        print "| model | size | method | parameters | #out | seconds | peak RSS MiB |"
        print "|---|---|---|---|---|---|---|"
        for (i = 1; i <= nr; i++) for (j = 1; j <= nm; j++) { r = rows[i]; m = meth[j]
            if (key(r, m) in cnt) print "| " r " | " m " | " par[key(r, m)] " | " cnt[key(r, m)] " | " sec[key(r, m)] " | " mem[key(r, m)] " |" }
        print ""
        table_measure("MLS projection (paper section 5.3)", 1, 2)
        table_measure("Reconstruction: plane of the 8 nearest output points", 3, 4)
        print "### Centre-on-surface: mean distance of the output points to the input'"'"'s local plane (16 nearest), /diagonal"
        print ""
        print "Per curvature decile: the mean over the input'"'"'s deciles of surface variation of each decile'"'"'s mean"
        print "distance (resplat-eval surface_strata_mean). A sampler denser where the surface bends has a larger"
        print "plain mean at the same distance within each decile (a curved place lies farther from its"
        print "neighbours'"'"' plane); the per-decile figure compares the distances alone."
        print ""
        hdr = "| model | size |"; sep = "|---|---|"
        for (j = 1; j <= nm; j++) { hdr = hdr " " meth[j] " |"; sep = sep "---|" }
        print hdr " resplat / fps | per curvature decile: resplat / fps |"; print sep "---|---|"
        for (i = 1; i <= nr; i++) { r = rows[i]; line = "| " r " |"
            for (j = 1; j <= nm; j++) line = line " " sci(val[key(r, meth[j]), 5]) " |"
            q = ratio(val[key(r, "resplat"), 5], val[key(r, "fps"), 5])
            print line " " q " | " ratio(val[key(r, "resplat"), 9], val[key(r, "fps"), 9]) " |"
            checks++
            if (q == "–" || q + 0 > 1.1) fails[++nf] = "- " r ", centre-on-surface: resplat / fps = " q " (at most 1.1 asked, 0.85 the goal)" }
        print ""
        print "### Coverage (resplat'"'"'s splat discs) and curvature contrast"
        print ""
        print "Coverage: distance of each input point to the nearest splat disc, /diagonal. Contrast: output points per"
        print "input point in the top decile of curvature (surface variation, 16 nearest) over the bottom decile."
        print ""
        hdr = "| model | size | resplat coverage max | resplat coverage mean |"; sep = "|---|---|---|---|"
        for (j = 1; j <= nm; j++) { hdr = hdr " " meth[j] " contrast |"; sep = sep "---|" }
        print hdr; print sep
        for (i = 1; i <= nr; i++) { r = rows[i]
            line = "| " r " | " sci(val[key(r, "resplat"), 6]) " | " sci(val[key(r, "resplat"), 7]) " |"
            for (j = 1; j <= nm; j++) { v = val[key(r, meth[j]), 8]; line = line " " (v == "-" || v == "" ? "–" : sprintf("%.2f", v)) " |" }
            print line
            if (pct[r] == "6%") { checks++; v = val[key(r, "resplat"), 8]
                if (v == "-" || v + 0 < 2.5) fails[++nf] = "- " r ", curvature contrast: resplat " (v == "-" ? v : sprintf("%.2f", v)) " (at least 2.5 asked)" } }
        print ""
        print "### Issue 10 checks on these tables"
        print ""
        if (nf == 0) print "All " checks " checks met (Δ*avg at most 0.95 x the best baseline and Δ*max no worse, both measures; centres at most 1.1 x fps'"'"'s distance to the surface; contrast at least 2.5 at 6%)."
        else { print nf " of " checks " checks not met:"; print ""; for (i = 1; i <= nf; i++) print fails[i] }
    }' "$T/rows.tsv"
}

# splice: put $OUT in place of the quality sections of bench/results.md (or append it).
splice() {
    res=bench/results.md
    [ -f "$res" ] || return 0
    awk -v frag="$OUT" '
        function emit(   l) { while ((getline l < frag) > 0) print l; print ""; done = 1 }
        /^## / { inq = ($0 ~ /^## Quality/); if (inq && !done) emit() }
        !inq { print }
        END { if (!done) { print ""; emit() } }' "$res" >"$res.tmp" && mv "$res.tmp" "$res"
}

# figures: the bunny's points, resplat's clusters (Fig. 2), and per-point error at 6% for resplat and
# each baseline on one colour scale (Fig. 6), written to bench/fig_*.png.
figures() {
    file=$DATA/bunny/reconstruction/bun_zipper.ply
    [ -r "$file" ] || return
    R="$BIN/resplat-render --view 30,15 --size 640x640"
    $R "$file" -o bench/fig_bunny_points.png 2>/dev/null
    timed f "$BIN/resplat" "$file" -o "$T/f.ply" -j "$J" && $R "$T/f.ply" --color count -o bench/fig_bunny_clusters.png
    target=$(awk -v n="$(summary f points)" 'BEGIN { printf "%d", n * 0.06 + 0.5 }')
    set -- $(resplat_search "$file" "$target" 30)
    $R "$T/rs.ply" -o bench/fig_bunny_splats_6pct.png
    evaluate "$file" "$T/rs.ply" "$T/err_resplat.txt" >/dev/null
    emax=$(sort -g "$T/err_resplat.txt" | awk '{ v[NR] = $1 } END { print v[int(NR * 0.99)] }')
    $R "$file" --color error --error "$T/err_resplat.txt" --error-max "$emax" -o bench/fig_bunny_error_resplat.png 2>/dev/null
    for m in incremental hierarchical voxel; do
        "$BIN/resplat-baseline" "$m" -q --target "$target" "$file" -o "$T/bl.ply" &&
            evaluate "$file" "$T/bl.ply" "$T/err_$m.txt" >/dev/null &&
            $R "$file" --color error --error "$T/err_$m.txt" --error-max "$emax" -o "bench/fig_bunny_error_$m.png" 2>/dev/null
    done
    echo "$emax"
}

{
    echo "## Quality: Table 1 layout with the section 5.3 error"
    echo
    echo "\`/usr/bin/time -v resplat FILE -o OUT.ply -j $J\` at the paper's defaults, then"
    echo "\`resplat-eval -j $J FILE OUT.ply\`: Δ* = error of the original's points against the MLS surface of the"
    echo "splat centres (with their normals), divided by the original's bounding-box diagonal. Stage seconds"
    echo "are from resplat's summary line, points/s and peak RSS from \`time -v\` (whole run, I/O included)."
    echo
    echo "| model | #points | differential s | mean-shift iteration s | mean-shift clustering s | #splats | Δ*avg | Δ*max | points/s | peak RSS MiB |"
    echo "|---|---|---|---|---|---|---|---|---|---|"
    for m in $MODELS; do
        f=$(model_file "$m")
        if [ -n "$f" ]; then table1_row "$(model_label "$m")" "$f"; else echo "| $(model_label "$m") | missing | | | | | | | | |"; fi
    done
    for n in $SIZES; do
        label="bun_zipper mesh, $(awk -v n="$n" 'BEGIN { print (n >= 1e6 ? n / 1e6 "M" : n / 1e3 "k") }') samples"
        if "$BIN/resplat-gen" "mesh:$DATA/bunny/reconstruction/bun_zipper.ply" -n "$n" -o "$T/gen.ply" 2>"$T/gen.err"; then
            table1_row "$label" "$T/gen.ply"
        else
            echo "| $label | failed (resplat-gen: $(tail -n 1 "$T/gen.err")) | | | | | | | | |"
        fi
        rm -f "$T/gen.ply"
    done
    echo
    echo "## Quality: resplat against the baselines at equal output size"
    echo
    echo "Targets are 6% and 2% of the input. resplat is driven to the target with \`--target N\` where"
    echo "\`resplat -h\` lists it; otherwise by bisecting \`--threshold\` (geometric, in [0.001, 1]) at"
    echo "\`--max-cluster\` 30 (6%) or 90 (2%; raised 4x once if the count stays 2% above the target), stopping"
    echo "within 2% (the parameters column says which, with the run count). The baselines"
    echo "(\`resplat-baseline METHOD --target N\`): incremental, hierarchical (Pauly, Gross, Kobbelt 2002),"
    echo "voxel (grid centroids) search their size parameter; fps (exact farthest-point sampling, input points)"
    echo "and random (seeded uniform subset, seed 1) meet the target exactly. Seconds and peak RSS are those"
    echo "of the reported run (baselines: search and reading included). Every output is scored by"
    echo "\`resplat-eval -j $J ORIGINAL OUTPUT\` against the full original; values are divided by the original's"
    echo "bounding-box diagonal. The merged bunny scans are the 10 raw scans of bunny/scans registered by"
    echo "bun.conf (362,272 points). Check thresholds are those of issue 10's \"Must show\"."
    echo
    echo "Run $(date -u '+%Y-%m-%d %H:%M UTC') on commit $(git rev-parse --short HEAD 2>/dev/null || echo unknown) (plus uncommitted changes, if any); this"
    echo "section and the one above are rewritten by \`sh bench/bench_quality.sh\` (or \`make bench\`)."
    echo
    : >"$T/rows.tsv"
    for m in $MODELS; do
        f=$(model_file "$m")
        [ -n "$f" ] && compare_model "$f" "$(model_label "$m")"
    done
    tables
    echo
    emax=$(figures)
    echo "## Quality: figures (bun_zipper.ply)"
    echo
    echo "- \`fig_bunny_points.png\`: the 35,947 input points."
    echo "- \`fig_bunny_clusters.png\`: resplat's splats at the defaults, coloured by cluster size (paper Fig. 2:"
    echo "  pink = few points, blue = many)."
    echo "- \`fig_bunny_splats_6pct.png\`: resplat's splats at 6% of the input, shaded ellipses."
    echo "- \`fig_bunny_error_resplat.png\`, \`fig_bunny_error_incremental.png\`, \`fig_bunny_error_hierarchical.png\`,"
    echo "  \`fig_bunny_error_voxel.png\`: per-point error of the input points at 6% (paper Fig. 6), one colour"
    echo "  scale for all four: blue = 0 to red = ${emax:-?} model units (99th percentile of resplat's errors)."
    echo
    echo "![clusters](fig_bunny_clusters.png) ![error](fig_bunny_error_resplat.png)"
} >"$OUT.tmp" && mv "$OUT.tmp" "$OUT" && splice
