#!/bin/sh
# scaling.sh [POINTS] - the scaling model of resplat-mpi (bench/scaling.md): runs a generated scene of
# POINTS points (default 20M) from a file with each rank count of $RANKS (default "1 2 3"; it must hold
# 1 and 2) on this machine (-j 1 each, --memory 256M), checks that the outputs are byte-identical, and
# measures from the -v lines:
#   - the per-tile work (worker seconds summed over tiles, per point; from the run of 2 ranks),
#   - the partition: with 1 rank read by rank 0 alone, with P ranks each reading its byte range; its
#     serial part s (the grid from the merged sample, on every rank, and rank 0's record: its -v line
#     of the run with most ranks) and the part p = partition(1 rank) - s that divides over the ranks
#     (the reads, the spools, the binning), partition(P) = s + p / P,
#   - the commits on rank 0 (reading the results, the border merge, the output), serial,
#   - the message volume (two MPI messages a tile) and the result files' bytes a tile,
#   - every rank's peak RSS against the budget.
# From them, the projected wall time T(N, P) = s + p / P + max(work / (P - 1), commits) for 10^9 and
# 10^11 points on 16, 64 and 256 ranks of this machine's speed, and the Amdahl bound (P -> infinity:
# T = s + commits). Appends the figures to bench/scaling.md's log and prints them.
# Run from the repository root after make; needs mpirun (bin/resplat-mpi).
set -u
N=${1:-20000000}
RANKS=${RANKS:-1 2 3}
BIN=${BIN:-bin}
[ -x "$BIN/resplat-mpi" ] || { echo "scaling.sh: no $BIN/resplat-mpi (needs mpicc)"; exit 1; }
T=$(mktemp -d "${TMPDIR:-/tmp}/scaling.XXXXXX") || exit 1
trap 'rm -rf "$T"' EXIT
export OMPI_MCA_btl=self,vader OMPI_MCA_btl_vader_single_copy_mechanism=none OMPI_MCA_rmaps_base_oversubscribe=1
now() { date +%s.%N; }
"$BIN/resplat-gen" scene -n "$N" --seed 1 -o "$T/in.ply" || exit 1
for np in $RANKS; do
    t0=$(now)
    mpirun --allow-run-as-root --oversubscribe -np $np "$BIN/resplat-mpi" "$T/in.ply" --memory 256M -j 1 -v \
        -o "$T/out$np.ply" --work-dir "$T/w$np" </dev/null 2>"$T/err$np" || { cat "$T/err$np"; exit 1; }
    t1=$(now)
    echo "$t0 $t1" >"$T/wall$np"
    du -cb "$T/w$np"/tile-*.res | tail -n 1 | cut -f1 >"$T/res$np"
    [ $np -eq 1 ] || cmp -s "$T/out1.ply" "$T/out$np.ply" || { echo "scaling.sh: $np ranks: output differs"; exit 1; }
done
CPU=$(sed -n 's/^model name[[:space:]]*: //p' /proc/cpuinfo | head -n 1)
COMMIT=$(git rev-parse --short HEAD 2>/dev/null || echo unknown)
LOAD=$(cut -d' ' -f1-3 /proc/loadavg)
# One awk over the runs' stderr, walls and result sizes (in $RANKS order): the figures, the model, the
# table (markdown).
files=""
for np in $RANKS; do files="$files $T/err$np"; done
for np in $RANKS; do files="$files $T/wall$np"; done
for np in $RANKS; do files="$files $T/res$np"; done
awk -v N="$N" -v ranks="$RANKS" -v cpu="$CPU" -v commit="$COMMIT" -v load="$LOAD" -v date="$(date -u '+%Y-%m-%d %H:%M UTC')" '
BEGIN { nr = split(ranks, R, " ") }
FNR == 1 { f++; np = R[(f - 1) % nr + 1] }
f <= nr && /^resplat-mpi: rank [0-9]* \(pid/ { for (i = 1; i <= NF; i++) if ($i == "in") { work[np] += $(i + 1); tiles_run[np]++ } }
f <= nr && /^resplat-mpi: rank 0: partition [0-9.]* s/ { part[np] = $5; commits[np] = $8; rss0[np] = $12 }
f <= nr && /^resplat-mpi: rank 0: partition: / { for (i = 1; i <= NF; i++) { if ($i == "grid") grid[np] = $(i + 1); if ($i == "record") rec[np] = $(i + 1) } }
f <= nr && /^resplat-mpi: rank [1-9][0-9]*: [0-9]* tiles in/ { if ($(NF - 1) + 0 > rssw[np]) rssw[np] = $(NF - 1) }
f <= nr && /^resplat-mpi: [0-9]* tiles on/ { tiles[np] = $2 }
f > nr && f <= 2 * nr { wall[np] = $2 - $1 }
f > 2 * nr { resb[np] = $1 }
END {
    top = R[nr]
    wpp = work[2] / N; cpp = commits[top] / N
    # partition(P) = s + p / P: s measured (grid + record), p = partition(1) - s
    spp = (grid[top] + rec[top]) / N
    pp = part[1] / N - spp; if (pp < 0) pp = 0
    msg = 2 * (616 + 8)   # a report (struct msg) and a tile number per tile
    printf "\n## %s, commit %s, %s, load average %s (the machine shared)\n\n", date, commit, cpu, load
    printf "`RANKS=\"%s\" sh bench/scaling.sh %d`: scene from a file, %d points, --memory 256M, -j 1 per rank, %d tiles.\n\n", ranks, N, N, tiles[top]
    printf "| ranks | tiles run | wall s | partition s | commits s | worker s (sum) | peak RSS rank 0 / workers MiB |\n|---:|---:|---:|---:|---:|---:|---:|\n"
    for (i = 1; i <= nr; i++) {
        q = R[i]
        printf "| %d | %d | %.1f | %.1f | %.1f | %.1f | %.0f / %s |\n", q, tiles_run[q], wall[q], part[q], commits[q], work[q],
               rss0[q], q == 1 ? "-" : sprintf("%.0f", rssw[q])
    }
    printf "\nPartition of %d ranks against 1: %.2f times as fast (rank 0: grid %.1f s, record %.2f s serial).\n", top, part[1] / part[top], grid[top], rec[top]
    printf "Per point: tile work %.3g s, partition %.3g s serial + %.3g s parallel (over the ranks), commits %.3g s\n", wpp, spp, pp, cpp
    printf "(serial share of one rank: %.1f%%).\n", 100 * (spp + cpp) / (wpp + spp + pp + cpp)
    printf "Per tile: %.0f bytes of MPI messages, %.0f bytes of result file (%.2f bytes a point).\n\n",
           msg, resb[top] / tiles[top], resb[top] / N
    printf "Model T(N, P) = s + p / P + max(work / (P - 1), commits), P ranks (P - 1 workers):\n\n"
    printf "| points | 1 rank | 16 ranks | 64 ranks | 256 ranks | bound (P -> inf) |\n|---:|---:|---:|---:|---:|---:|\n"
    split("1e9 1e11", sizes, " ")
    for (k = 1; k <= 2; k++) {
        n = sizes[k] + 0
        printf "| %.0e | %s", n, hms(n * (wpp + spp + pp + cpp))
        split("16 64 256", ps, " ")
        for (q = 1; q <= 3; q++) {
            p = ps[q] + 0; t = n * wpp / (p - 1); if (t < n * cpp) t = n * cpp
            printf " | %s", hms(n * (spp + pp / p) + t)
        }
        printf " | %s |\n", hms(n * (spp + cpp))
    }
    printf "\nAmdahl bound on the speedup over one rank: (work + partition + commits) / (serial partition + commits) = %.1f.\n",
           (wpp + spp + pp + cpp) / (spp + cpp)
}
function hms(x) { return x >= 3600 ? sprintf("%.1f h", x / 3600) : x >= 60 ? sprintf("%.1f min", x / 60) : sprintf("%.0f s", x) }
' $files | tee -a bench/scaling.md
