#!/bin/sh
# scaling.sh [POINTS] - the scaling model of resplat-mpi (bench/scaling.md): runs a generated scene of
# POINTS points (default 20M) with 1, 2 and 3 ranks on this machine (-j 1 each, --memory 256M),
# checks that the outputs are byte-identical, and measures from the -v lines:
#   - the per-tile work (worker seconds summed over tiles, per point),
#   - the serial parts on rank 0: the partition (reading the file; a pipe is the same pass) and the
#     commits (reading the results, the border merge, the output),
#   - the message volume (two MPI messages a tile) and the result files' bytes a tile,
#   - every rank's peak RSS against the budget.
# From them, the projected wall time T(N, P) = partition + max(work / (P - 1), commits) for 10^9 and
# 10^11 points on 16, 64 and 256 ranks of this machine's speed, and the Amdahl bound (P -> infinity:
# T = partition + commits). Appends the figures to bench/scaling.md's log and prints them.
# Run from the repository root after make; needs mpirun (bin/resplat-mpi).
set -u
N=${1:-20000000}
BIN=${BIN:-bin}
[ -x "$BIN/resplat-mpi" ] || { echo "scaling.sh: no $BIN/resplat-mpi (needs mpicc)"; exit 1; }
T=$(mktemp -d "${TMPDIR:-/tmp}/scaling.XXXXXX") || exit 1
trap 'rm -rf "$T"' EXIT
export OMPI_MCA_btl=self,vader OMPI_MCA_btl_vader_single_copy_mechanism=none OMPI_MCA_rmaps_base_oversubscribe=1
now() { date +%s.%N; }
"$BIN/resplat-gen" scene -n "$N" --seed 1 -o "$T/in.ply" || exit 1
for np in 1 2 3; do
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
# One awk over the three runs' stderr: the figures, the model, the table (markdown).
awk -v N="$N" -v cpu="$CPU" -v commit="$COMMIT" -v load="$LOAD" -v date="$(date -u '+%Y-%m-%d %H:%M UTC')" '
FNR == 1 { np++ }
np <= 3 && /^resplat-mpi: rank [0-9]* \(pid/ { for (i = 1; i <= NF; i++) if ($i == "in") { work[np] += $(i + 1); tiles_run[np]++ } }
/^resplat-mpi: rank 0: partition/ { part[np] = $5; commits[np] = $8; rss0[np] = $12 }
/^resplat-mpi: rank [1-9][0-9]*: [0-9]* tiles in/ { if ($(NF - 1) + 0 > rssw[np]) rssw[np] = $(NF - 1) }
/^resplat-mpi: [0-9]* tiles on/ { tiles[np] = $2 }
np >= 4 && np <= 6 { wall[np - 3] = $2 - $1 }
np >= 7 { resb[np - 6] = $1 }
END {
    # the tile work from the run with one worker (no other worker on its cores)
    wpp = work[2] / N; ppp = part[3] / N; cpp = commits[3] / N
    msg = 2 * (616 + 8)   # a report (struct msg) and a tile number per tile
    printf "\n## %s, commit %s, %s, load average %s (the machine shared)\n\n", date, commit, cpu, load
    printf "`sh bench/scaling.sh %d`: scene, %d points, --memory 256M, -j 1 per rank, %d tiles.\n\n", N, N, tiles[3]
    printf "| ranks | tiles run | wall s | partition s | commits s | worker s (sum) | peak RSS rank 0 / workers MiB |\n|---:|---:|---:|---:|---:|---:|---:|\n"
    for (i = 1; i <= 3; i++)
        printf "| %d | %d | %.1f | %.1f | %.1f | %.1f | %.0f / %s |\n", i, tiles_run[i], wall[i], part[i], commits[i], work[i],
               rss0[i], i == 1 ? "-" : sprintf("%.0f", rssw[i])
    printf "\nPer point: tile work %.3g s, partition %.3g s, commits %.3g s (serial share of one rank: %.1f%%).\n",
           wpp, ppp, cpp, 100 * (ppp + cpp) / (wpp + ppp + cpp)
    printf "Per tile: %.0f bytes of MPI messages, %.0f bytes of result file (%.2f bytes a point).\n",
           msg, resb[3] / tiles[3], resb[3] / N
    printf "Speedup of 2 workers over 1 (3 ranks against 2): %.2f.\n\n", wall[2] / wall[3]
    printf "Model T(N, P) = partition + max(work / (P - 1), commits), P ranks (P - 1 workers):\n\n"
    printf "| points | 1 rank | 16 ranks | 64 ranks | 256 ranks | bound (P -> inf) |\n|---:|---:|---:|---:|---:|---:|\n"
    split("1e9 1e11", sizes, " ")
    for (s = 1; s <= 2; s++) {
        n = sizes[s] + 0
        printf "| %.0e | %s", n, hms(n * (wpp + ppp + cpp))
        split("16 64 256", ps, " ")
        for (q = 1; q <= 3; q++) {
            p = ps[q] + 0; t = n * wpp / (p - 1); if (t < n * cpp) t = n * cpp
            printf " | %s", hms(n * ppp + t)
        }
        printf " | %s |\n", hms(n * (ppp + cpp))
    }
    printf "\nAmdahl bound on the speedup over one rank: (work + serial) / serial = %.1f.\n",
           (wpp + ppp + cpp) / (ppp + cpp)
}
function hms(x) { return x >= 3600 ? sprintf("%.1f h", x / 3600) : x >= 60 ? sprintf("%.1f min", x / 60) : sprintf("%.0f s", x) }
' "$T/err1" "$T/err2" "$T/err3" "$T/wall1" "$T/wall2" "$T/wall3" "$T/res1" "$T/res2" "$T/res3" | tee -a bench/scaling.md
