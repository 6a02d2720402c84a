#!/bin/sh
# --stats (the run's summary as JSON) and the reader's warnings on stderr: the document parses, holds
# the input, output, parameters, times and memory, and its numbers agree with the files; a warning is
# printed once, kept quiet by -q, and listed in the JSON either way; --stats - with the splats on stdout
# is refused; a failed run leaves no stats file. resplat-eval --json likewise. The JSON is read by
# python3's json module, else perl's JSON::PP (Debian's perl, which build-essential pulls in).
BIN=${BIN:-bin}
R="$BIN/resplat"
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
fail() { echo "FAIL: $*"; exit 1; }

# jget FILE PATH: the value at PATH (keys and list indices joined by '.'), lists joined by ',';
# "MISSING" if absent; nothing (and status 1) if FILE is not JSON.
if command -v python3 >/dev/null 2>&1 && python3 -c 'import json' 2>/dev/null; then
    jget() {
        python3 - "$1" "$2" <<'EOF'
import json, sys
d = json.load(open(sys.argv[1], encoding="utf-8"))
for k in sys.argv[2].split("."):
    if isinstance(d, list): d = d[int(k)] if int(k) < len(d) else None
    else: d = d.get(k)
    if d is None: print("MISSING"); sys.exit(0)
if isinstance(d, bool): print("true" if d else "false")
elif isinstance(d, list): print(",".join(str(x) for x in d))
else: print(d)
EOF
    }
elif command -v perl >/dev/null 2>&1 && perl -MJSON::PP -e 1 2>/dev/null; then
    jget() {
        perl -MJSON::PP -e '
            local $/; open my $f, "<", $ARGV[0] or exit 1; my $d = eval { JSON::PP->new->decode(<$f>) };
            exit 1 unless defined $d;
            for my $k (split /\./, $ARGV[1]) {
                $d = ref $d eq "ARRAY" ? $d->[$k] : $d->{$k};
                if (!defined $d) { print "MISSING\n"; exit 0 }
            }
            if (JSON::PP::is_bool($d)) { print $d ? "true\n" : "false\n" }
            elsif (ref $d eq "ARRAY") { print join(",", @$d), "\n" }
            else { print "$d\n" }' "$1" "$2"
    }
else
    echo "stats.sh: skipped (neither python3 nor perl's JSON::PP to read JSON)"
    exit 77
fi
# near A B: A and B agree to 1e-9 relative
near() { awk -v a="$1" -v b="$2" 'BEGIN { d = a - b; if (d < 0) d = -d; m = b < 0 ? -b : b; exit !(d <= 1e-9 * m + 1e-12) }'; }
vertex_count() { sed -n '/^element vertex /{s///p;q;}' "$1"; }

"$BIN/resplat-gen" bump -n 20000 -o "$T/in.ply" || fail "resplat-gen"

# --stats - with the splats in a file: the JSON on stdout, the summary line still on stderr
"$R" "$T/in.ply" -o "$T/out.ply" -j2 --tile-points 8000 --memory 300M --stats - >"$T/s.json" 2>"$T/err" ||
    fail "run exits $?: $(cat "$T/err")"
jget "$T/s.json" program >/dev/null || fail "--stats - is not JSON: $(head -c 400 "$T/s.json")"
grep -q "splats out" "$T/err" || fail "no summary line on stderr with --stats -"
n=$(vertex_count "$T/out.ply")
for f in input.path input.format input.points input.attributes output.path output.format output.splats \
    output.ratio parameters.size_rule parameters.target parameters.ratio parameters.max_error \
    parameters.threshold parameters.weights parameters.max_cluster parameters.k parameters.cone_deg \
    parameters.sigma_pos parameters.sigma_normal parameters.max_iter parameters.tolerance \
    parameters.raw_centroid parameters.threads parameters.memory_bytes parameters.tile_points \
    parameters.zstd_level parameters.tmp_dir tiles wall_seconds.partition wall_seconds.tiles_and_output \
    wall_seconds.total cpu_seconds.differential cpu_seconds.iteration cpu_seconds.clustering \
    cpu_seconds.process peak_rss_bytes warnings; do
    [ "$(jget "$T/s.json" $f)" != MISSING ] || fail "--stats: no $f: $(cat "$T/s.json")"
done
[ "$(jget "$T/s.json" input.path)" = "$T/in.ply" ] || fail "input.path"
[ "$(jget "$T/s.json" input.format)" = ply-le ] || fail "input.format: $(jget "$T/s.json" input.format)"
[ "$(jget "$T/s.json" input.points)" = 20000 ] || fail "input.points"
[ "$(jget "$T/s.json" input.attributes)" = position ] || fail "input.attributes: $(jget "$T/s.json" input.attributes)"
[ "$(jget "$T/s.json" output.splats)" = "$n" ] || fail "output.splats $(jget "$T/s.json" output.splats), file holds $n"
near "$(jget "$T/s.json" output.ratio)" "$(awk -v n="$n" 'BEGIN { printf "%.17g", n / 20000 }')" || fail "output.ratio"
grep -q "^resplat: 20000 points in, $n splats out" "$T/err" || fail "summary and --stats disagree: $(cat "$T/err")"
[ "$(jget "$T/s.json" parameters.threads)" = 2 ] || fail "parameters.threads"
near "$(jget "$T/s.json" parameters.tile_points)" 8000 || fail "parameters.tile_points: $(jget "$T/s.json" parameters.tile_points)"
[ "$(jget "$T/s.json" parameters.memory_bytes)" = 314572800 ] || fail "parameters.memory_bytes"
[ "$(jget "$T/s.json" parameters.size_rule)" = ratio ] || fail "parameters.size_rule"
[ "$(jget "$T/s.json" parameters.weights)" = "0.2,0.8" ] || fail "parameters.weights: $(jget "$T/s.json" parameters.weights)"
[ "$(jget "$T/s.json" tiles)" -gt 1 ] || fail "tiles: $(jget "$T/s.json" tiles) with --tile-points 8000"
[ "$(jget "$T/s.json" peak_rss_bytes)" -gt 1000000 ] || fail "peak_rss_bytes"
[ "$(jget "$T/s.json" warnings)" = "" ] || fail "warnings on a clean input: $(jget "$T/s.json" warnings)"
awk -v p="$(jget "$T/s.json" wall_seconds.partition)" -v t="$(jget "$T/s.json" wall_seconds.total)" \
    'BEGIN { exit !(p > 0 && t >= p) }' || fail "wall_seconds"

# --stats FILE: written under a temporary name and renamed, the same document; nothing else left
"$R" -q "$T/in.ply" -o "$T/out2.ply" -j2 --tile-points 8000 --memory 300M --stats "$T/s2.json" || fail "--stats FILE"
[ "$(jget "$T/s2.json" output.splats)" = "$n" ] || fail "--stats FILE: output.splats"
[ -z "$(ls -A "$T" | grep '\.tmp\.')" ] || fail "temporary files left: $(ls -A "$T")"

# refused: --stats - with the splats on stdout (exit 1, nothing written); an unwritable place fails first
"$R" "$T/in.ply" --stats - >"$T/o" 2>"$T/err" && fail "--stats - with -o - accepted"
grep -q -- "--stats" "$T/err" && [ ! -s "$T/o" ] || fail "--stats - refusal: $(cat "$T/err")"
"$R" "$T/in.ply" -o "$T/o3.ply" --stats "$T/nodir/s.json" 2>"$T/err" && fail "unwritable --stats accepted"
grep -q "nodir/s.json" "$T/err" && [ ! -e "$T/o3.ply" ] || fail "unwritable --stats: $(cat "$T/err")"
"$R" "$T/in.ply" -o "$T/o5.ply" --stats "$T/o5.ply" 2>"$T/err" && fail "--stats onto the output accepted"
grep -q "same file as the output" "$T/err" && [ ! -e "$T/o5.ply" ] || fail "--stats onto the output: $(cat "$T/err")"
# a failed run leaves no stats file
printf '1 2 3\n4 5 nan\n' >"$T/nan.xyz"
"$R" "$T/nan.xyz" -o "$T/o4.ply" --stats "$T/s4.json" 2>/dev/null && fail "nan input accepted"
[ ! -e "$T/s4.json" ] && [ -z "$(ls -A "$T" | grep '\.tmp\.')" ] || fail "failed run left a stats file: $(ls -A "$T")"

# reader warnings: an unknown PLY header keyword ('bye', as some range scans have) printed once, with
# the file named; -q keeps it quiet; the JSON lists it either way
"$BIN/resplat-gen" sphere -n 3000 --format ply-ascii -o "$T/a.ply" || fail "resplat-gen ascii"
sed '2a bye' "$T/a.ply" >"$T/bye.ply"
"$R" "$T/bye.ply" -o "$T/b.ply" --stats "$T/b.json" 2>"$T/err" || fail "bye.ply: $(cat "$T/err")"
[ "$(grep -c "^resplat: warning: .*bye.ply: header line 3: unknown keyword 'bye' skipped$" "$T/err")" -eq 1 ] ||
    fail "warning not printed once: $(cat "$T/err")"
case "$(jget "$T/b.json" warnings.0)" in *"unknown keyword 'bye'"*) ;; *) fail "warning not in --stats: $(cat "$T/b.json")" ;; esac
[ "$(jget "$T/b.json" warnings.1)" = MISSING ] || fail "warning listed twice"
"$R" -q "$T/bye.ply" -o "$T/b.ply" --stats "$T/b.json" 2>"$T/err" || fail "bye.ply -q"
[ ! -s "$T/err" ] || fail "-q printed: $(cat "$T/err")"
case "$(jget "$T/b.json" warnings.0)" in *"unknown keyword 'bye'"*) ;; *) fail "-q dropped the warning from --stats" ;; esac

# past the reader's first 100 warnings, one line says how many more
awk 'NR == 2 { for (i = 1; i <= 105; i++) print "bye" i } { print }' "$T/a.ply" >"$T/bye105.ply"
"$R" "$T/bye105.ply" -o "$T/b.ply" 2>"$T/err" || fail "bye105.ply: $(cat "$T/err")"
[ "$(grep -c "^resplat: warning: .*unknown keyword 'bye[0-9]*' skipped$" "$T/err")" -eq 100 ] &&
    grep -q "^resplat: warning: 5 more warnings not shown$" "$T/err" || fail "105 warnings: $(tail -n 3 "$T/err")"

# attributes the splats do not carry are named once, and only those: what --attributes leaves out,
# unnamed text columns, LAS flag bits; the others reach the output
awk '/^property [a-z0-9]* z$/ { print; print "property uchar red"; print "property list uchar int idx"; next }
     /^end_header$/ { print; body = 1; next } body { print $0, 7, 1, 3; next } { print }' "$T/a.ply" >"$T/red.ply"
"$R" "$T/red.ply" -o "$T/b.ply" 2>"$T/err" || fail "red.ply: $(cat "$T/err")"
[ "$(grep -c "^resplat: warning: .*red.ply: header line [0-9]*: vertex properties idx not carried per splat$" "$T/err")" -eq 1 ] &&
    grep -q "^property uchar red$" "$T/b.ply" || fail "PLY list property not named, or red not carried: $(cat "$T/err")"
"$R" --attributes none "$T/red.ply" -o "$T/b.ply" 2>"$T/err" || fail "red.ply --attributes none: $(cat "$T/err")"
[ "$(grep -c "^resplat: warning: .*red.ply: header line [0-9]*: vertex properties red, idx not carried per splat$" "$T/err")" -eq 1 ] &&
    ! grep -q "^property uchar red$" "$T/b.ply" || fail "--attributes none: red not named as dropped: $(cat "$T/err")"
printf '0 0 0 5\n1 0 0 5\n0 1 0 5\n' >"$T/four.xyz"
"$R" "$T/four.xyz" -o "$T/b.ply" 2>"$T/err" && grep -q "^resplat: warning: .*four.xyz: line 1: columns 4 not carried per splat" "$T/err" ||
    fail "unnamed text column not named: $(cat "$T/err")"
if [ -r "${RS_SHARED_DATA:-../shared/data}/lidar/autzen_trim.las" ]; then
    "$R" "${RS_SHARED_DATA:-../shared/data}/lidar/autzen_trim.las" -o "$T/b.ply" 2>"$T/err" &&
        grep -q "^resplat: warning: .*autzen_trim.las: header: point format 3: fields scan direction, edge of flight line, synthetic, key-point and withheld flags not carried per splat$" "$T/err" ||
        fail "dropped LAS flags not named: $(cat "$T/err")"
    "$R" --attributes rgb,classification "${RS_SHARED_DATA:-../shared/data}/lidar/autzen_trim.las" -o "$T/b.ply" 2>"$T/err" &&
        grep -q "^resplat: warning: .*point format 3: fields intensity, return_number, number_of_returns, scan_angle, user_data, point_source_id, gps_time, scan direction" "$T/err" ||
        fail "LAS fields left out by --attributes not named: $(cat "$T/err")"
    "$R" --attributes red,nosuch "${RS_SHARED_DATA:-../shared/data}/lidar/autzen_trim.las" -o "$T/b.ply" 2>"$T/err" &&
        fail "--attributes nosuch accepted"
    [ "$(wc -l <"$T/err")" -eq 1 ] && grep -q "'nosuch' is not an attribute of the input (it has: intensity" "$T/err" ||
        fail "--attributes nosuch: $(cat "$T/err")"
fi

# resplat-eval --json: one document with the inputs, the settings, the measures and the costs
"$BIN/resplat-eval" --json -j 2 --measure mls,coverage "$T/in.ply" "$T/out.ply" >"$T/e.json" 2>"$T/err" ||
    fail "resplat-eval --json: $(cat "$T/err")"
for f in original simplified original_points simplified_points splats diagonal delta_max delta_avg_norm \
    coverage_max coverage_mean_norm parameters.measures parameters.k parameters.bandwidth_k \
    parameters.threads wall_seconds cpu_seconds peak_rss_bytes; do
    [ "$(jget "$T/e.json" $f)" != MISSING ] || fail "resplat-eval --json: no $f: $(cat "$T/e.json")"
done
[ "$(jget "$T/e.json" original_points)" = 20000 ] && [ "$(jget "$T/e.json" simplified_points)" = "$n" ] ||
    fail "resplat-eval --json counts: $(cat "$T/e.json")"
[ "$(jget "$T/e.json" parameters.measures)" = "mls,coverage" ] || fail "parameters.measures: $(jget "$T/e.json" parameters.measures)"
[ "$(jget "$T/e.json" parameters.threads)" = 2 ] || fail "resplat-eval parameters.threads"
echo "stats.sh: ok"
