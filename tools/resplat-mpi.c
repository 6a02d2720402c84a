/* resplat-mpi.c - resplat on many machines: the same tiles run by MPI ranks (mpirun, srun), the output
 * byte-identical to resplat's, resumable from --work-dir (design: src/README.md, "Distributed runs").
 *
 * Every rank partitions its own byte range of a file input into the work directory, rank 0 alone a
 * pipe (rs_dist_begin_ranks, the ranks' counts and samples exchanged by MPI gathers); rank 0 then
 * hands out tiles one at a time to the ranks that ask (dynamic: a rank asks again when its tile's result is written) and
 * commits the results in tile order; every other rank attaches to the partition and runs the tiles
 * it is given with -j threads. A tile failing on any rank stops the run: rank 0 prints one line
 * naming the rank and the tile, and no output is left. The options are resplat's (this file includes
 * resplat.c for its parser, messages and --stats), plus --work-dir. Only this file includes <mpi.h>. */
#define RESPLAT_CLI_NO_MAIN
#include "resplat.c"

#include <mpi.h>

#include "resplat_tools.h"

enum { TAG_READY = 1, TAG_ASSIGN = 2 };

typedef struct msg {           /* a worker's report: the tile it finished (-1: none yet), its status */
    int64_t tile;
    int32_t status;            /* 0, or the failure's status (text: its message) */
    char text[600];
} msg;

/* Wait for r to complete, sleeping between tests: a rank waiting for work (or rank 0 for a report)
 * leaves the cores to the ranks that compute (MPI's own waits spin). */
static void wait_for(MPI_Request *r)
{
    struct timespec nap = {0, 2000000};
    for (int done = 0;;) {
        MPI_Test(r, &done, MPI_STATUS_IGNORE);
        if (done) return;
        nanosleep(&nap, NULL);
    }
}

/* rs_dist_gather_fn over MPI_COMM_WORLD: the sizes, then the bytes (MPI_Iallgatherv, or MPI_Igatherv to
 * rank 0), waiting politely. Counts are ints: a rank's bytes and their sum stay below 2 GiB (the
 * partition's pieces are its chunk lists; the sample is at most 6 MiB in all). */
static int gather_mpi(void *user, int to_all, const void *mine, size_t size, unsigned char **all, size_t **sizes)
{
    (void)user;
    int rank = 0, ranks = 1;
    MPI_Comm_rank(MPI_COMM_WORLD, &rank);
    MPI_Comm_size(MPI_COMM_WORLD, &ranks);
    int n = size > INT_MAX ? -1 : (int)size, *counts = calloc((size_t)ranks, sizeof *counts),
        *displs = calloc((size_t)ranks, sizeof *displs);
    MPI_Request r;
    if (to_all) MPI_Iallgather(&n, 1, MPI_INT, counts, 1, MPI_INT, MPI_COMM_WORLD, &r);
    else MPI_Igather(&n, 1, MPI_INT, counts, 1, MPI_INT, 0, MPI_COMM_WORLD, &r);
    wait_for(&r);
    int receiving = to_all || rank == 0;
    long long total = 0;
    for (int i = 0; receiving && i < ranks; i++) {
        displs[i] = (int)(total < INT_MAX ? total : INT_MAX);
        total += counts[i] < 0 ? (long long)INT_MAX + 1 : counts[i];
    }
    unsigned char *buf = receiving ? malloc((size_t)(total < INT_MAX ? total : INT_MAX) + 1) : NULL;
    int bad = n < 0 || total > INT_MAX || (receiving && !buf);   /* then no bytes move, and the run fails */
    int any_bad = 0;
    MPI_Iallreduce(&bad, &any_bad, 1, MPI_INT, MPI_MAX, MPI_COMM_WORLD, &r);
    wait_for(&r);
    if (!any_bad) {
        if (to_all) MPI_Iallgatherv(mine, n, MPI_BYTE, buf, counts, displs, MPI_BYTE, MPI_COMM_WORLD, &r);
        else MPI_Igatherv(mine, n, MPI_BYTE, buf, counts, displs, MPI_BYTE, 0, MPI_COMM_WORLD, &r);
        wait_for(&r);
    }
    size_t *len = receiving && !any_bad ? malloc((size_t)ranks * sizeof *len) : NULL;
    for (int i = 0; len && i < ranks; i++) len[i] = (size_t)counts[i];
    free(counts), free(displs);
    if (any_bad || (receiving && !len)) {
        free(buf), free(len);
        return any_bad ? RS_EPARAM : RS_ENOMEM;
    }
    *all = buf, *sizes = len;
    return 0;
}

/* Peak resident memory of this process, MiB. */
static double peak_rss_mib(void)
{
    struct rusage ru;
    memset(&ru, 0, sizeof ru);
    getrusage(RUSAGE_SELF, &ru);
    return (double)ru.ru_maxrss / 1024.0;
}

/* ---- the other ranks: ask for a tile, run it, report, until told to stop ------------------------- */
static int worker(cli *c, rs_ctx *ctx, rs_dist *d, int rank)
{
    msg m;
    memset(&m, 0, sizeof m);
    m.tile = -1;
    double busy = 0;
    for (uint64_t count = 0;; count++) {
        MPI_Request r;
        int64_t t = -1;
        MPI_Send(&m, (int)sizeof m, MPI_BYTE, 0, TAG_READY, MPI_COMM_WORLD);
        MPI_Irecv(&t, 1, MPI_INT64_T, 0, TAG_ASSIGN, MPI_COMM_WORLD, &r);
        wait_for(&r);
        if (t < 0) {   /* stop: rank 0 tells the user why, if anything failed */
            if (c->verbosity >= 3)
                fprintf(stderr, "%s: rank %d: %llu tiles in %.3f s, peak RSS %.1f MiB\n", c->prog, rank,
                        (unsigned long long)count, busy, peak_rss_mib());
            return 0;
        }
        double t0 = now_seconds();
        m.tile = t;
        m.status = rs_dist_tile_run(d, (size_t)t);
        m.text[0] = 0;
        if (m.status < 0) snprintf(m.text, sizeof m.text, "%s", rs_ctx_last_error(ctx));
        busy += now_seconds() - t0;
        if (m.status == 0 && c->verbosity >= 3)
            fprintf(stderr, "%s: rank %d (pid %ld): tile %lld done in %.3f s\n", c->prog, rank, (long)getpid(),
                    (long long)t, now_seconds() - t0);
    }
}

/* ---- rank 0: hand out tiles, commit, write the output --------------------------------------------- */
typedef struct coord {
    cli *c;
    rs_dist *d;
    size_t tiles, next;        /* next tile to hand out */
    uint64_t run_now, reused;  /* tiles run in this run, results found from an earlier one */
    double commit_seconds;     /* rank 0's commits (reading the results, merging, writing) */
    char failure[800];         /* the first failure: "rank R: tile T: message" */
} coord;

/* The next tile with no result yet (tiles past the end: none). */
static int64_t next_tile(coord *k)
{
    while (k->next < k->tiles && rs_dist_tile_done(k->d, k->next)) k->next++, k->reused++;
    return k->next < k->tiles ? (int64_t)k->next++ : -1;
}

/* Commit what is ready; a failure becomes the run's. */
static void commit(coord *k, rs_ctx *ctx)
{
    double t0 = now_seconds();
    int rc = k->failure[0] ? 0 : rs_dist_commit_ready(k->d, NULL);
    k->commit_seconds += now_seconds() - t0;
    if (rc == 0) return;
    snprintf(k->failure, sizeof k->failure, "rank 0: %s", rs_ctx_last_error(ctx));
}

/* One rank, rank 0: every tile in order, committed as it goes. */
static void alone(coord *k, rs_ctx *ctx)
{
    for (int64_t t; !k->failure[0] && (t = next_tile(k)) >= 0; k->run_now++) {
        double t0 = now_seconds();
        if (rs_dist_tile_run(k->d, (size_t)t) < 0) {
            snprintf(k->failure, sizeof k->failure, "rank 0: %s", rs_ctx_last_error(ctx));
            return;
        }
        if (k->c->verbosity >= 3)
            fprintf(stderr, "%s: rank 0 (pid %ld): tile %lld done in %.3f s\n", k->c->prog, (long)getpid(),
                    (long long)t, now_seconds() - t0);
        commit(k, ctx);
    }
}

/* Serve the workers' reports until each has been told to stop: a tile to whoever asks while there
 * are tiles and nothing failed, the commits after each answer. */
static void serve(coord *k, rs_ctx *ctx, int ranks)
{
    for (int active = ranks - 1; active > 0;) {
        msg m;
        MPI_Status st;
        MPI_Request r;
        MPI_Irecv(&m, (int)sizeof m, MPI_BYTE, MPI_ANY_SOURCE, TAG_READY, MPI_COMM_WORLD, &r);
        for (int done = 0; !done;) {
            struct timespec nap = {0, 2000000};
            MPI_Test(&r, &done, &st);
            if (!done) nanosleep(&nap, NULL);
        }
        if (m.status < 0 && !k->failure[0]) {
            m.text[sizeof m.text - 1] = 0;
            snprintf(k->failure, sizeof k->failure, "rank %d: %s", st.MPI_SOURCE, m.text);
        }
        int64_t t = k->failure[0] ? -1 : next_tile(k);
        MPI_Send(&t, 1, MPI_INT64_T, st.MPI_SOURCE, TAG_ASSIGN, MPI_COMM_WORLD);
        active -= t < 0;
        if (m.tile >= 0 && m.status == 0) k->run_now++, commit(k, ctx);
    }
}

static int coordinator(cli *c, rs_ctx *ctx, rs_dist *d, int ranks)
{
    coord k;
    memset(&k, 0, sizeof k);
    k.c = c, k.d = d, k.tiles = rs_dist_tile_count(d);
    if (ranks == 1) alone(&k, ctx);
    else serve(&k, ctx, ranks);
    commit(&k, ctx);
    if (g_cancel) {
        if (c->verbosity >= 1) fprintf(stderr, "%s: interrupted; partial output removed\n", c->prog);
        return 2;
    }
    if (k.failure[0]) return fail(c, "%s; no output written", k.failure);
    rs_stream_stats st;
    if (rs_dist_finish(d, &st) < 0) return fail(c, "%s", rs_ctx_last_error(ctx));
    if (c->verbosity >= 2) {
        summary(c, &st);
        fprintf(stderr, "%s: %llu tiles on %d rank%s: %llu run now, %llu done by an earlier run in %s%s\n", c->prog,
                (unsigned long long)k.tiles, ranks, ranks == 1 ? "" : "s", (unsigned long long)k.run_now, (unsigned long long)k.reused,
                c->work_dir, rs_dist_resumed(d) ? " (partition reused)" : "");
    }
    if (c->verbosity >= 3)
        fprintf(stderr, "%s: rank 0: partition %.3f s, commits %.3f s, peak RSS %.1f MiB\n", c->prog,
                st.partition_seconds, k.commit_seconds, peak_rss_mib());
    int status = 0;
    if (c->stats_late && stats_temp(c) < 0) status = fail(c, "--stats: %s: %s", c->stats_path, strerror(errno));
    if (c->stats) stats_write(c, rs_ctx_params(ctx), &st);
    return status;
}

/* Check the parameters and the budget (every rank the same), then the rank's part; the exit status. */
static int run_rank(cli *c, rs_ctx *ctx, int rank, int ranks)
{
    if (rs_ctx_set_params(ctx, &c->params) < 0) return fail(c, "%s", rs_ctx_last_error(ctx));
    uint64_t min_memory = rs_estimate_memory(ctx);
    if (c->stream.memory_bytes < min_memory)
        return fail(c, "--memory: at least %lluM is needed", (unsigned long long)((min_memory + (1 << 20) - 1) >> 20));
    if (rank == 0 && c->stream.format != RS_FMT_XYZ && c->stream.format != RS_FMT_PLY_ASCII && !c->force &&
        !strcmp(c->out, "-") && isatty(STDOUT_FILENO))
        return fail(c, "refusing to write binary output to a terminal (use -o FILE, or -f)");
    if (rank == 0 && c->stats_path && stats_open(c)) return 1;
    c->stream.cancel = &g_cancel;
    c->stream.warning = on_warning, c->stream.warning_user = c;
    install_signals();
    rs_dist *d = NULL;
    int status, rc = rs_dist_create(ctx, &d, c->work_dir, &c->stream);
    /* a failure of the partition on any rank fails every rank: rank 0 says which, the others are quiet */
    if (rc == 0) rc = rs_dist_begin_ranks(d, c->in, rank == 0 ? c->out : NULL, rank, ranks, gather_mpi, NULL);
    rs_dist_range_stats rs;
    if (rc == 0 && rs_dist_ranged(d, &rs) && c->verbosity >= 3)
        fprintf(stderr, "%s: rank %d: partition: %llu points of its byte range of %s (read %.3f s, grid %.3f s, bin %.3f s, "
                "record %.3f s)\n", c->prog, rank, (unsigned long long)rs.points, c->in, rs.read_seconds, rs.grid_seconds,
                rs.bin_seconds, rs.record_seconds);
    /* a rank's message that names a rank came through a collective: rank 0 prints that one */
    if (rc < 0 && rank > 0) status = strncmp(rs_ctx_last_error(ctx), "rank ", 5) ? fail(c, "rank %d: %s", rank, rs_ctx_last_error(ctx)) : 1;
    else if (rc < 0) status = rc == RS_EINTERRUPTED ? 2 : fail(c, "%s", rs_ctx_last_error(ctx));
    else if (rank == 0) status = coordinator(c, ctx, d, ranks);
    else status = worker(c, ctx, d, rank);
    rs_dist_free(d);
    if (rank == 0) {
        int srs = stats_close(c, status == 0);
        status = status ? status : srs;
    }
    return status;
}

int main(int argc, char **argv)
{
    int rank = 0, ranks = 1;
    MPI_Init(&argc, &argv);
    MPI_Comm_rank(MPI_COMM_WORLD, &rank);
    MPI_Comm_size(MPI_COMM_WORLD, &ranks);
    cli c;
    memset(&c, 0, sizeof c);
    c.prog = "resplat-mpi";
    c.mpi = 1;
    c.params = rs_params_default();
    c.stream = rs_stream_opts_default();
    c.verbosity = 2;
    c.progress = 0;
    c.silent = rank != 0;   /* usage errors and help once, from rank 0 */
    int prc = parse_args(&c, argc, argv);
    c.silent = 0;
    int status = prc < 0 ? 0 : prc ? 1 : 0;
    if (prc == 0) {
        rs_ctx *ctx = NULL;
        status = rs_ctx_create(&ctx) < 0 ? fail(&c, "out of memory") : run_rank(&c, ctx, rank, ranks);
        rs_ctx_free(ctx);
    }
    cli_free(&c);
    MPI_Finalize();
    return status;
}
