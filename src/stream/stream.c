/* stream.c - rs_stream_run: out-of-core resampling in a fixed memory budget (design in README.md).
 * 1. Spool the input (file or pipe) once into zstd chunks, gathering the bounding box and a sample.
 * 2. Cut the box into tiles from the sample (grid.c); re-read the spool into per-tile streams.
 * 3. Tiles with their halo through the core, unchanged, on libuv's thread pool. 4. Commit in tile
 *    order: border clusters re-split with the committed neighbours' open ones (the union stays whole
 *    where it meets the splitting criteria); splats written as soon as no open border holds them.
 *    Bands and pending clusters that wait for a commit more than PARK_AHEAD away are parked in the
 *    tile file, so the open front in memory does not grow with the cloud.
 * This file: the budget, the scheduler, setup and teardown. The passes: stream_part.c (1, 2),
 * stream_tile.c (3), stream_commit.c (4); their shared state: stream_run.h. */
#include <stdio.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "refine.h"
#include "stream/stream_run.h"

#define MIN_TILE_POINTS 4096       /* smallest tile the budget may ask for */
#define SAMPLE_CAP ((size_t)1 << 18)
#define TILE_SLOTS 2u              /* tiles in memory at once; more threads work inside the tiles */
#define PROGRESS_SECONDS 0.1
#define CANCEL_POLL_MS 50

/* ---- budget -------------------------------------------------------------------------------------- */
/* Bytes per point of a tile in a worker, measured (about 200 with k = 16): input copy, kd-tree,
 * normals, kNN rows, bandwidths, modes, the splitting's scratch, the splats, with a margin. */
static uint64_t tile_point_bytes(const rs_params *p) { return 160 + 4 * (uint64_t)p->k; }

/* Memory of the tile phase besides the tiles: each slot's coder and chunk buffer, the output, the
 * border state (bands and pending clusters of the next commits, the parking buffer), allocator slack. */
static uint64_t fixed_bytes(void)
{
    return ((uint64_t)16 << 20) + TILE_SLOTS * (rs__coder_bytes(1) + (uint64_t)RS__CHUNK_MAX * 36);
}

/* Memory of the partition pass at its smallest: the compress and read-back jobs' coders and buffers, the sample
 * (with its kNN rows of at most 8 neighbours), the read batch, 4 MiB of fill buffers. */
static uint64_t partition_bytes(void)
{
    return (uint64_t)(FLUSH_SLOTS + BIN_SLOTS) * (rs__coder_bytes(1) + 2 * (uint64_t)RS__CHUNK_MAX * 36) +
           SAMPLE_CAP * (28 + 8 * 4 + 8) + READ_BATCH * 36 + ((uint64_t)4 << 20);
}

rs_stream_opts rs_stream_opts_default(void)
{
    rs_stream_opts o;
    memset(&o, 0, sizeof o);
    o.memory_bytes = (uint64_t)512 << 20;
    o.zstd_level = 1;
    o.format = RS_FMT_PLY_BIN;
    return o;
}

uint64_t rs_estimate_memory(const rs_ctx *ctx)
{
    rs_params p = ctx ? ctx->params : rs_params_default();
    double tile = (double)MIN_TILE_POINTS * HALO_FACTOR * (double)tile_point_bytes(&p) * TILE_SLOTS;
    double need = RS_MAX((double)fixed_bytes() + tile, (double)partition_bytes());
    return (uint64_t)ceil(need / 0.8);
}

/* Target core points per tile for the budget (0 if the budget is too small): TILE_SLOTS tiles with
 * their halo in memory whatever the thread count, so the tiling, hence the output, depends only on
 * the input and the budget. */
static double budget_tile_points(uint64_t budget, const rs_params *p)
{
    double usable = (double)budget * 0.8 - (double)fixed_bytes();
    double tp = usable / ((double)TILE_SLOTS * HALO_FACTOR * (double)tile_point_bytes(p));
    return tp >= MIN_TILE_POINTS && (double)budget * 0.8 >= (double)partition_bytes() ? tp : 0;
}

/* Record the first failure of the run with its message. */
int rs__run_fail(run *R, int status, const char *msg)
{
    if (R->status == 0) {
        R->status = status;
        rs__ctx_fail(R->ctx, status, "%s", msg);
    }
    return status;
}

/* 1 (and the run failed with RS_EINTERRUPTED) once the caller's cancel flag is set. */
int rs__run_cancelled(run *R)
{
    if (R->status == RS_EINTERRUPTED) return 1;
    if (!R->o.cancel || !*R->o.cancel) return 0;
    rs__run_fail(R, RS_EINTERRUPTED, "interrupted");
    /* Nothing may be left behind even while running tiles finish: the spill files are already
     * unlinked, so remove the partial output and the directory now. */
    rs_writer_abort(R->w);
    R->w = NULL;
    if (R->tmp_ok) {
        uv_fs_t req;
        uv_fs_rmdir(&R->loop, &req, R->tmp_dir, NULL);
        uv_fs_req_cleanup(&req);
        R->tmp_ok = 0;
    }
    return 1;
}

static void on_timer(uv_timer_t *t) { rs__run_cancelled(t->data); }

/* Report progress at most every PROGRESS_SECONDS (always if force). */
void rs__run_progress(run *R, int force)
{
    if (!R->o.progress) return;
    double now = rs__now();
    if (!force && now - R->last_progress < PROGRESS_SECONDS) return;
    R->last_progress = now;
    R->o.progress(R->o.progress_user, R->points, R->next_commit, R->grid.tile_count);
}

/* ---- scheduler -------------------------------------------------------------------------------- */
static void schedule(run *R);

/* Commit every finished tile in order; fold its statistics. */
static void commit_ready(run *R)
{
    while (R->status == 0 && R->next_commit < R->grid.tile_count && R->res[R->next_commit].done) {
        uint32_t t = (uint32_t)R->next_commit;
        tres *r = &R->res[t];
        if (r->status < 0) {
            rs__run_fail(R, r->status, "tile failed");
            return;
        }
        R->st.times.differential += r->times.differential;
        R->st.times.iteration += r->times.iteration;
        R->st.times.clustering += r->times.clustering;
        R->dg.max_tile_points = RS_MAX(R->dg.max_tile_points, r->core);
        R->dg.max_tile_total = RS_MAX(R->dg.max_tile_total, r->core + r->halo);
        R->dg.halo_points += r->halo;
        R->dg.border_clusters += r->border_count;
        R->dg.reach_violations += r->reach_violations;
        R->dg.halo_width_max = RS_MAX(R->dg.halo_width_max, r->halo_width);
        int rc = rs__commit_tile(R, t);
        if (rc < 0) rs__run_fail(R, rc, rc == RS_ENOMEM ? "out of memory" : rs_writer_error(R->w));
        rs__run_progress(R, 0);
    }
}

static void tile_done(uv_work_t *req, int uv_status)
{
    tjob *j = req->data;
    run *R = j->R;
    tres *r = &R->res[j->tile];
    if (uv_status < 0 && r->status == 0) r->status = RS_EIO;
    if (r->status < 0 && R->status == 0) {
        const char *m = j->wctx.error[0] ? j->wctx.error : rs_strerror(r->status);
        char msg[600];
        snprintf(msg, sizeof msg, "tile %u: %s", j->tile, m);
        rs__run_fail(R, r->status, msg);
    }
    r->done = 1;
    j->busy = 0;
    R->jobs_busy--;
    schedule(R);   /* the next tile first: a commit can take a while, and the job would idle */
    commit_ready(R);
}

/* Start tiles while a job is free and the tile is within threads + 2 of the next to commit, so the
 * results waiting for their commit stay few. */
static void schedule(run *R)
{
    size_t window = R->threads + 2;
    while (R->status == 0 && R->next_sched < R->grid.tile_count && R->next_sched < R->next_commit + window &&
           R->jobs_busy < R->threads) {
        tjob *j = NULL;
        for (unsigned i = 0; i < R->threads && !j; i++)
            if (!R->jobs[i].busy) j = &R->jobs[i];
        j->tile = (uint32_t)R->next_sched++;
        j->busy = 1;
        j->req.data = j;
        j->wctx.error[0] = 0;
        R->jobs_busy++;
        if (uv_queue_work(&R->loop, &j->req, rs__tile_work, tile_done) < 0) {
            j->busy = 0, R->jobs_busy--;
            rs__run_fail(R, RS_EIO, "cannot queue work on the libuv thread pool");
        }
    }
}

double rs__run_diagonal(const run *R)
{
    double d2 = 0;
    for (int d = 0; R->points && d < 3; d++) d2 += (R->bbox.hi[d] - R->bbox.lo[d]) * (R->bbox.hi[d] - R->bbox.lo[d]);
    return sqrt(d2);
}

/* Pass 3: every tile through the core on the thread pool, committed in order. */
static int run_tiles(run *R)
{
    size_t tiles = R->grid.tile_count;
    R->res = rs__calloc_array(tiles, sizeof *R->res);
    R->jobs = rs__calloc_array(R->threads, sizeof *R->jobs);
    if (!R->res || !R->jobs) return rs__run_fail(R, RS_ENOMEM, "out of memory");
    /* Every tile may use every thread: when fewer tiles than slots remain (the last ones, or a small
     * input), the running tile still keeps all cores busy; the oversubscription otherwise is at most
     * TILE_SLOTS threads a core. */
    R->tile_threads = RS_MAX(1u, R->ctx->params.threads);
    for (unsigned i = 0; i < R->threads; i++) {
        tjob *j = &R->jobs[i];
        j->R = R;
        j->wctx = *R->ctx;
        j->wctx.params.threads = R->tile_threads;
        rs__params_for_tiles(&j->wctx.params, R->points, rs__run_diagonal(R));
        j->wctx.cancel = R->o.cancel;
        j->tmp_xyz = rs__malloc_array(RS__CHUNK_MAX, 3 * sizeof(double));
        j->tmp_nrm = rs__malloc_array(RS__CHUNK_MAX, 3 * sizeof(float));
        if (!j->tmp_xyz || !j->tmp_nrm) return rs__run_fail(R, RS_ENOMEM, "out of memory");
    }
    rs__run_progress(R, 1);
    for (;;) {
        schedule(R);
        if (R->jobs_busy == 0 && (R->status < 0 || R->next_commit == tiles)) break;
        uv_run(&R->loop, UV_RUN_ONCE);
    }
    rs__run_progress(R, 1);
    for (unsigned i = 0; i < R->threads; i++) R->dg.halo_narrowed += R->jobs[i].narrowed;
    if (R->status == 0 && R->pending_count) return rs__run_fail(R, RS_EIO, "internal: open border clusters left");
    return R->status;
}

/* ---- setup and teardown ------------------------------------------------------------------------ */
/* Check the options and derive the tile size; messages name the offending option. */
static int plan_run(run *R)
{
    const rs_params *p = &R->ctx->params;
    char msg[256];
    if (R->o.zstd_level < -50 || R->o.zstd_level > 22)
        return rs__run_fail(R, RS_EPARAM, "zstd level must be in -50..22");
    double tp = budget_tile_points(R->o.memory_bytes, p);
    if (tp == 0) {
        snprintf(msg, sizeof msg, "memory budget of %llu bytes is below the minimum of %llu bytes",
                 (unsigned long long)R->o.memory_bytes, (unsigned long long)rs_estimate_memory(R->ctx));
        return rs__run_fail(R, RS_EBUDGET, msg);
    }
    if (R->o.tile_points != 0 && !(R->o.tile_points >= 64)) return rs__run_fail(R, RS_EPARAM, "tile points must be at least 64");
    if (R->o.tile_points > tp) {
        snprintf(msg, sizeof msg, "tiles of %.0f points do not fit the memory budget (at most %.0f)",
                 R->o.tile_points, tp);
        return rs__run_fail(R, RS_EBUDGET, msg);
    }
    R->tile_points = R->o.tile_points > 0 ? R->o.tile_points : tp;
    R->threads = RS_MIN(TILE_SLOTS, RS_MAX(1u, p->threads));
    return 0;
}

/* The event loop, the cancel timer and the temporary directory. */
static int open_run(run *R)
{
    char msg[4200];
    if (uv_loop_init(&R->loop) < 0) return rs__run_fail(R, RS_ENOMEM, "cannot create an event loop");
    R->loop_ok = 1;
    uv_timer_init(&R->loop, &R->timer);
    R->timer.data = R;
    R->timer_ok = 1;
    if (R->o.cancel) uv_timer_start(&R->timer, on_timer, CANCEL_POLL_MS, CANCEL_POLL_MS);
    const char *base = R->o.tmp_dir ? R->o.tmp_dir : getenv("TMPDIR");
    if (!base || !*base) base = "/tmp";
    char tpl[4096];
    if ((size_t)snprintf(tpl, sizeof tpl, "%s/resplat-XXXXXX", base) >= sizeof tpl)
        return rs__run_fail(R, RS_EPARAM, "temporary directory path too long");
    uv_fs_t req;
    int rc = uv_fs_mkdtemp(&R->loop, &req, tpl, NULL);
    if (rc == 0) snprintf(R->tmp_dir, sizeof R->tmp_dir, "%s", req.path);
    uv_fs_req_cleanup(&req);
    if (rc < 0) {
        snprintf(msg, sizeof msg, "%s: cannot create a temporary directory: %s", base, uv_strerror(rc));
        return rs__run_fail(R, RS_EIO, msg);
    }
    R->tmp_ok = 1;
    if (rs__sample_init(&R->sample, SAMPLE_CAP) < 0) return rs__run_fail(R, RS_ENOMEM, "out of memory");
    return 0;
}

static void close_run(run *R)
{
    rs_writer_abort(R->w);
    R->w = NULL;
    for (size_t t = 0; R->res && t < R->grid.tile_count; t++) rs__tres_free(&R->res[t]);
    free(R->res);
    for (size_t i = 0; i < R->pending_count; i++) rs__bclus_free(&R->pending[i]);
    free(R->pending);
    for (unsigned i = 0; R->jobs && i < R->threads; i++) {
        rs__coder_free(&R->jobs[i].coder);
        free(R->jobs[i].tmp_xyz);
        free(R->jobs[i].tmp_nrm);
    }
    free(R->jobs);
    for (size_t s = 0; R->streams && s < 2 * R->grid.tile_count; s++) rs__pstream_free(&R->streams[s]);
    free(R->streams);
    rs__pstream_free(&R->spool_stream);
    rs__free_slot_buffers(R);
    for (unsigned i = 0; i < FLUSH_SLOTS; i++) rs__coder_free(&R->slots[i].coder);
    rs__spill_close(R->spool);
    rs__spill_close(R->tiles_spill);
    rs__coder_free(&R->bcoder);
    free(R->park_buf);
    for (size_t t = 0; R->smaps && t < R->grid.tile_count; t++) rs__rmap_free(&R->smaps[t]);
    free(R->smaps);
    rs__grid_free(&R->grid);
    rs__sample_free(&R->sample);
    rs__hits_free(&R->hits);
    uv_fs_t req;
    if (R->tmp_ok) uv_fs_rmdir(R->loop_ok ? &R->loop : NULL, &req, R->tmp_dir, NULL), uv_fs_req_cleanup(&req);
    if (R->timer_ok) uv_close((uv_handle_t *)&R->timer, NULL);
    if (R->loop_ok) {
        uv_run(&R->loop, UV_RUN_DEFAULT);
        uv_loop_close(&R->loop);
    }
}

/* Spool, bin, tiles, output; R->status holds the first failure. */
static int run_passes(run *R, const char *in_path, const char *out_path)
{
    char err[512] = "";
    double t0 = rs__now();
    int rc = rs_writer_open(&R->w, out_path, R->o.format, RS_CONTENT_SPLATS, 0, R->o.tmp_dir, err, sizeof err);
    if (rc < 0) return rs__run_fail(R, rc, err);
    RS_TRY(rs__spool_input(R, in_path));
    if (R->points) RS_TRY(rs__bin_points(R));
    R->st.partition_seconds = rs__now() - t0;
    if (R->points) RS_TRY(run_tiles(R));
    rs_writer *w = R->w;
    R->w = NULL;
    rc = rs_writer_finish(w, err, sizeof err);
    if (rc < 0) return rs__run_fail(R, rc, err);
    return 0;
}

int rs__stream_run_diag(rs_ctx *ctx, const char *in_path, const char *out_path,
                        const rs_stream_opts *opts, rs_stream_stats *stats, rs__stream_diag *diag)
{
    if (!ctx) return RS_EPARAM;
    if (!in_path || !out_path) return rs__ctx_fail(ctx, RS_EPARAM, "rs_stream_run: NULL path");
    run *R = calloc(1, sizeof *R);
    if (!R) return rs__ctx_fail(ctx, RS_ENOMEM, "out of memory");
    R->ctx = ctx;
    R->o = opts ? *opts : rs_stream_opts_default();
    R->bbox = rs__box_empty();
    double t0 = rs__now();
    int rc = plan_run(R);
    if (rc == 0) rc = open_run(R);
    if (rc == 0) rc = run_passes(R, in_path, out_path);
    if (rc == 0 && rs__run_cancelled(R)) rc = RS_EINTERRUPTED;
    rc = R->status < 0 ? R->status : rc;
    R->dg.tiles = R->grid.tile_count;
    R->dg.tile_points = (uint64_t)R->tile_points;
    R->dg.spill_bytes = R->tiles_spill ? rs__spill_size(R->tiles_spill) : 0;
    R->st.points_in = R->points;
    R->st.tiles = R->grid.tile_count;
    R->dg.bbox = R->bbox;
    if (rc == 0 && diag && (R->dg.boxes = rs__malloc_array(R->grid.tile_count, sizeof(rs__box))))
        for (size_t t = 0; t < R->grid.tile_count; t++) R->dg.boxes[t] = *rs__grid_box(&R->grid, (uint32_t)t);
    close_run(R);
    R->st.total_seconds = rs__now() - t0;
    if (rc == 0 && stats) *stats = R->st;
    if (rc == 0 && diag) *diag = R->dg;
    free(R);
    return rc;
}

int rs_stream_run(rs_ctx *ctx, const char *in_path, const char *out_path, const rs_stream_opts *opts,
                  rs_stream_stats *stats)
{
    return rs__stream_run_diag(ctx, in_path, out_path, opts, stats, NULL);
}
