/* stream.c - rs_stream_run: out-of-core resampling in a fixed memory budget (design in README.md).
 * 1. Spool the input (file or pipe) once into zstd chunks, gathering the bounding box and a sample.
 * 2. Cut the box into tiles from the sample (grid.c); re-read the spool into per-tile streams.
 * 3. Tiles with their halo through the core, unchanged, on libuv's thread pool. 4. Commit in tile
 *    order: border clusters re-split with the committed neighbours' open ones (the union stays whole
 *    where it meets the splitting criteria); splats written as soon as no open border holds them.
 *    Bands and pending clusters that wait for a commit more than PARK_AHEAD away are parked in the
 *    tile file, so the open front in memory does not grow with the cloud.
 * This file: the budget, the scheduler (libuv's loop and work queue), setup and teardown. The passes:
 * stream_part.c (1, 2), stream_tile.c (3), stream_commit.c and stream_park.c (4); each owns its
 * state (stream_run.h), the run holds them. */
#include <stdio.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <uv.h>

#include "refine.h"
#include "stream/pool.h"
#include "stream/stream_run.h"

#define MIN_TILE_POINTS 4096       /* smallest tile the budget may ask for */
#define TILE_SLOTS 2u              /* tiles in memory at once; more threads work inside the tiles */
#define PROGRESS_SECONDS 0.1
#define CANCEL_POLL_MS 50

/* ---- budget -------------------------------------------------------------------------------------- */
/* Bytes per point of a tile in a worker: input copy, kd-tree, normals, kNN rows, bandwidths, modes,
 * the weights and their 2-ring, the splitting's scratch, the splats; with attribute rows of
 * attr_stride bytes, a row and the sort's permutation (4 bytes) besides. Measured with k = 16: 258
 * (peak RSS of one-tile runs of 0.5M and 1M `scene` points, -j1, the slope), so 200 + 4k. */
static uint64_t tile_point_bytes(const rs_params *p, size_t attr_stride)
{
    return 200 + 4 * (uint64_t)p->k + (attr_stride ? attr_stride + 4 : 0);
}

/* Bytes per band point of the open front (the border bands that wait in memory for their neighbours'
 * commits, stream_park.c): the band's rows (48), a pending border cluster's member (44), the band's
 * kd-tree at a commit (64), and the attribute row. FRONT_SHARE front points per planned core point
 * bound it: measured 0.41, 0.75 and 0.84 at 10M, 50M and 100M `scene` points with 285k-point tiles
 * (it grows with the input while the front, a cut through the cloud, widens, and is bounded by the
 * tiles a commit borders), and 164 bytes a front point (the peak RSS of those runs, less the larger
 * tiles' share). Without it the 100M run's peak went 0.1% over its budget. */
#define FRONT_SHARE 1.0
static uint64_t front_point_bytes(size_t attr_stride) { return 160 + attr_stride; }

/* Bytes of the tile phase per planned core point: TILE_SLOTS tiles with their halo, and the front. */
static double core_point_bytes(const rs_params *p, size_t attr_stride)
{
    return (double)TILE_SLOTS * RS__HALO_FACTOR * (double)tile_point_bytes(p, attr_stride) +
           FRONT_SHARE * (double)front_point_bytes(attr_stride);
}

/* Memory of the tile phase besides the tiles and the front: each slot's coder and chunk buffer, the
 * output, the parking buffer, allocator slack. */
static uint64_t fixed_bytes(size_t attr_stride)
{
    return ((uint64_t)16 << 20) +
           TILE_SLOTS * (rs__coder_bytes_attrs(1, attr_stride) + (uint64_t)RS__CHUNK_MAX * (36 + attr_stride));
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
    double tile = (double)MIN_TILE_POINTS * core_point_bytes(&p, 0);
    double need = RS_MAX((double)fixed_bytes(0) + tile, (double)rs__part_bytes(0));
    return (uint64_t)ceil(need / 0.8);
}

/* Target core points per tile for the budget (0 if the budget is too small): TILE_SLOTS tiles with
 * their halo in memory whatever the thread count, so the tiling, hence the output, depends only on
 * the input and the budget. */
static double budget_tile_points(uint64_t budget, const rs_params *p, size_t attr_stride)
{
    double usable = (double)budget * 0.8 - (double)fixed_bytes(attr_stride);
    double tp = usable / core_point_bytes(p, attr_stride);
    return tp >= MIN_TILE_POINTS && (double)budget * 0.8 >= (double)rs__part_bytes(attr_stride) ? tp : 0;
}

/* Points of band kd-trees a commit may keep for the next ones (stream_commit.c): half of what the
 * TILE_SLOTS planned tiles leave of the budget when the tiles are smaller than it allows (none at the
 * budget's own tile size), at KD_POINT_BYTES a point. */
#define KD_POINT_BYTES 64
static double band_kd_keep(double budget_tp, double tile_points, const rs_params *p, size_t attr_stride)
{
    double slack = RS_MAX(0.0, budget_tp - tile_points) * core_point_bytes(p, attr_stride);
    return slack / (2.0 * KD_POINT_BYTES);
}

/* Address space for a tile's scratch: the planned tile with its halo, twice (a tile may come out
 * larger than planned, and the arena then maps another block). */
static size_t tile_scratch_bytes(const rs__run *R)
{
    double b = 2.0 * R->tile_points * RS__HALO_FACTOR * (double)tile_point_bytes(&R->ctx->params, 0);
    return b < (double)((size_t)1 << 40) ? (size_t)b : (size_t)1 << 40;
}

/* ---- the run with this file's own state ------------------------------------------------------- */
typedef struct stream_run stream_run;

typedef struct tile_job {      /* a tile job on the run's workers */
    rs__task task;             /* first: the pool hands back &task */
    stream_run *S;
    rs__tile_worker *w;        /* its worker state (stream_tile.c) */
    uint32_t tile;
    int busy;
} tile_job;

struct stream_run {
    rs__run R;                 /* first: the stages get &S->R, and (stream_run *)R is S */
    uv_loop_t loop;
    uv_timer_t timer;
    uv_async_t async;          /* a worker finished a task: reap it on the loop thread */
    int loop_ok, timer_ok, async_ok;
    double last_progress;
    tile_job *jobs;            /* R.threads */
    unsigned jobs_busy;
    size_t next_sched;
};

/* Record the first failure of the run with its message. */
int rs__run_fail(rs__run *R, int status, const char *msg)
{
    if (R->status == 0) {
        R->status = status;
        size_t len = strnlen(msg, sizeof R->message - 1);   /* truncated like ctx's own */
        memcpy(R->message, msg, len);
        R->message[len] = 0;
        rs__ctx_fail(R->ctx, status, "%s", msg);
    }
    return status;
}

/* 1 (and the run failed with RS_EINTERRUPTED) once the caller's cancel flag is set. */
int rs__run_cancelled(rs__run *R)
{
    if (R->status == RS_EINTERRUPTED) return 1;
    if (!R->o.cancel || !*R->o.cancel) return 0;
    rs__run_fail(R, RS_EINTERRUPTED, "interrupted");
    /* Nothing may be left behind even while running tiles finish: the spill files have no name, so
     * drop the partial output now. */
    rs_writer_free(R->w);
    R->w = NULL;
    return 1;
}

static void on_timer(uv_timer_t *t) { rs__run_cancelled(t->data); }

/* On a worker: a task finished. */
static void notify_loop(void *user) { uv_async_send(&((stream_run *)user)->async); }

/* On the loop thread: the finished tasks' done callbacks. */
static void on_async(uv_async_t *a)
{
    rs__run *R = a->data;
    rs__pool_reap(R->pool);
}

/* Wait for something to happen (a task finished, the cancel timer) and handle it. */
void rs__run_wait(rs__run *R) { uv_run(R->loop, UV_RUN_ONCE); }

/* Report progress at most every PROGRESS_SECONDS (always if force). */
void rs__run_progress(rs__run *R, int force)
{
    stream_run *S = (stream_run *)R;
    if (!R->o.progress) return;
    double now = rs__now();
    if (!force && now - S->last_progress < PROGRESS_SECONDS) return;
    S->last_progress = now;
    R->o.progress(R->o.progress_user, R->part.points, R->commit.next, R->part.grid.tile_count);
}

/* ---- scheduler -------------------------------------------------------------------------------- */
static void schedule(stream_run *S);

/* Fold the statistics of tile t's result into the run's. */
void rs__run_fold(rs__run *R, const rs__tile_result *r)
{
    R->st.times.differential += r->times.differential;
    R->st.times.iteration += r->times.iteration;
    R->st.times.clustering += r->times.clustering;
    R->dg.max_tile_points = RS_MAX(R->dg.max_tile_points, r->core);
    R->dg.max_tile_total = RS_MAX(R->dg.max_tile_total, r->core + r->halo);
    R->dg.halo_points += r->halo;
    R->dg.border_clusters += r->border_count;
    R->dg.reach_violations += r->reach_violations;
    R->dg.halo_width_max = RS_MAX(R->dg.halo_width_max, r->halo_width);
}

/* Commit every finished tile in order; fold its statistics. */
static void commit_ready(rs__run *R)
{
    while (R->status == 0 && R->commit.next < R->part.grid.tile_count && R->tiles.res[R->commit.next].done) {
        uint32_t t = (uint32_t)R->commit.next;
        rs__tile_result *r = &R->tiles.res[t];
        if (r->status < 0) {
            rs__run_fail(R, r->status, "tile failed");
            return;
        }
        rs__run_fold(R, r);
        int rc = rs__commit_tile(R, t);
        if (rc < 0) rs__run_fail(R, rc, rc == RS_ENOMEM ? "out of memory" : rs_ctx_last_error(R->ctx));
        rs__run_progress(R, 0);
    }
}

static void tile_work(rs__task *t)
{
    tile_job *j = (tile_job *)t;
    rs__tile_run(&j->S->R, j->w, j->tile);
}

static void tile_done(rs__task *t)
{
    tile_job *j = (tile_job *)t;
    stream_run *S = j->S;
    rs__run *R = &S->R;
    rs__tile_result *r = &R->tiles.res[j->tile];
    if (r->status < 0 && R->status == 0) {
        const char *m = j->w->wctx.error[0] ? j->w->wctx.error : rs_strerror(r->status);
        char msg[600];
        snprintf(msg, sizeof msg, "tile %u: %s", j->tile, m);
        rs__run_fail(R, r->status, msg);
    }
    r->done = 1;
    j->busy = 0;
    S->jobs_busy--;
    schedule(S);   /* the next tile first: a commit can take a while, and the job would idle */
    commit_ready(R);
}

/* Start tiles while a job is free and the tile is within threads + 2 of the next to commit, so the
 * results waiting for their commit stay few. */
static void schedule(stream_run *S)
{
    rs__run *R = &S->R;
    size_t window = R->threads + 2;
    while (R->status == 0 && S->next_sched < R->part.grid.tile_count && S->next_sched < R->commit.next + window &&
           S->jobs_busy < R->threads) {
        tile_job *j = NULL;
        for (unsigned i = 0; i < R->threads && !j; i++)
            if (!S->jobs[i].busy) j = &S->jobs[i];
        j->tile = (uint32_t)S->next_sched++;
        j->busy = 1;
        j->task.run = tile_work, j->task.done = tile_done;
        S->jobs_busy++;
        rs__pool_submit(R->pool, &j->task);
    }
}

/* A size target spread over the tiles: tile t's share in proportion to its weight mass estimated
 * from the sample (a tile the sample missed, or a run whose sample was too small, by its point
 * count at the mean mass per point), rounded on the cumulative mass in tile order so that the
 * shares add up to the target. No quota (NULL) without a target or ratio. */
static int plan_quotas(rs__run *R, const rs_params *tile_params)
{
    size_t tiles = R->part.grid.tile_count;
    if (!rs__size_controlled(tile_params) || tile_params->target_ratio <= 0) return 0;
    R->tiles.quota = rs__calloc_array(tiles, sizeof *R->tiles.quota);
    if (!R->tiles.quota) return RS_ENOMEM;
    double mass = 0, target = floor(tile_params->target_ratio * (double)R->part.points + 0.5);
    for (size_t t = 0; t < tiles; t++) mass += R->part.tile_mass ? R->part.tile_mass[t] : 0;
    double per_point = mass > 0 ? mass / (double)R->part.points : 1, cum = 0, total = 0;
    double *m = rs__malloc_array(tiles, sizeof *m);
    if (!m) return RS_ENOMEM;
    for (size_t t = 0; t < tiles; t++) {
        uint64_t core = R->part.streams[2 * t].points + R->part.streams[2 * t + 1].points;
        double mt = R->part.tile_mass && mass > 0 ? R->part.tile_mass[t] : 0;
        m[t] = core == 0 ? 0 : mt > 0 ? mt : per_point * (double)core;
        total += m[t];
    }
    for (size_t t = 0; t < tiles && total > 0; t++) {
        double before = floor(target * cum / total + 0.5);
        cum += m[t];
        R->tiles.quota[t] = (uint64_t)(floor(target * cum / total + 0.5) - before);
    }
    free(m);
    return 0;
}

/* After the partition: results, workers, quotas, commit and parking state. */
int rs__run_tiles_init(rs__run *R)
{
    size_t tiles = R->part.grid.tile_count;
    /* Every tile may use every thread: when fewer tiles than slots remain (the last ones, or a small
     * input), the running tile still keeps all cores busy; the oversubscription otherwise is at most
     * TILE_SLOTS threads a core. */
    unsigned tile_threads = RS_MAX(1u, R->ctx->params.threads);
    if (rs__tiles_init(&R->tiles, tiles, R->threads, R->ctx, tile_threads, R->o.cancel, tile_scratch_bytes(R)) < 0 ||
        rs__commit_init(&R->commit, tiles) < 0 || rs__park_init(&R->park, tiles) < 0)
        return rs__run_fail(R, RS_ENOMEM, "out of memory");
    double d2 = 0;
    for (int d = 0; d < 3; d++) d2 += (R->part.bbox.hi[d] - R->part.bbox.lo[d]) * (R->part.bbox.hi[d] - R->part.bbox.lo[d]);
    R->diagonal = sqrt(d2);
    for (unsigned i = 0; i < R->threads; i++) {
        R->tiles.workers[i].wctx.pool = R->pool;
        /* A target count as a ratio of the input's, a relative error bound as input units; the
         * sample's curvedness floor for every tile. */
        rs__params_for_tiles(&R->tiles.workers[i].wctx.params, R->part.points, R->diagonal);
        R->tiles.workers[i].wctx.weight_floor = R->part.weight_floor;
    }
    if (R->threads && plan_quotas(R, &R->tiles.workers[0].wctx.params) < 0) return rs__run_fail(R, RS_ENOMEM, "out of memory");
    return 0;
}

/* Pass 3: every tile through the core on the thread pool, committed in order. */
static int run_tiles(stream_run *S)
{
    rs__run *R = &S->R;
    size_t tiles = R->part.grid.tile_count;
    S->jobs = rs__calloc_array(R->threads, sizeof *S->jobs);
    if (!S->jobs) return rs__run_fail(R, RS_ENOMEM, "out of memory");
    RS_TRY(rs__run_tiles_init(R));
    for (unsigned i = 0; i < R->threads; i++) S->jobs[i].S = S, S->jobs[i].w = &R->tiles.workers[i];
    rs__run_progress(R, 1);
    for (;;) {
        schedule(S);
        if (S->jobs_busy == 0 && (R->status < 0 || R->commit.next == tiles)) break;
        rs__run_wait(R);
    }
    rs__run_progress(R, 1);
    for (unsigned i = 0; i < R->threads; i++) R->dg.halo_narrowed += R->tiles.workers[i].narrowed;
    if (R->status == 0 && R->commit.pending_count) return rs__run_fail(R, RS_EIO, "internal: open border clusters left");
    return R->status;
}

/* ---- setup and teardown ------------------------------------------------------------------------ */
/* Check the options and derive the tile size; messages name the offending option. */
static int plan_run(rs__run *R)
{
    const rs_params *p = &R->ctx->params;
    char msg[256];
    if (R->o.zstd_level < -50 || R->o.zstd_level > 22)
        return rs__run_fail(R, RS_EPARAM, "zstd level must be in -50..22");
    double tp = budget_tile_points(R->o.memory_bytes, p, 0);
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
    R->kd_keep_points = band_kd_keep(tp, R->tile_points, p, 0);
    R->threads = RS_MIN(TILE_SLOTS, RS_MAX(1u, p->threads));
    return 0;
}

/* With attributes, known once the input is open, a tile holds its core points' rows and the sort's
 * permutation too: the tile size is derived from the budget again (a size given by the caller must
 * still fit), so that the budget holds whatever the input carries. */
int rs__run_plan_attrs(rs__run *R)
{
    size_t stride = R->part.attr.stride;
    if (stride == 0) return 0;
    /* A classification costs each core point two class keys more (loaded and sorted order). */
    size_t per_point = stride + (rs__attr_class_index(&R->part.attr) >= 0 ? 2 * sizeof(uint32_t) : 0);
    double tp = budget_tile_points(R->o.memory_bytes, &R->ctx->params, per_point);
    char msg[256];
    if (tp == 0 || R->o.tile_points > tp) {
        if (tp == 0)
            snprintf(msg, sizeof msg, "memory budget of %llu bytes is too small for the %u attributes carried (give more "
                     "memory or fewer attributes)", (unsigned long long)R->o.memory_bytes, R->part.attr.count);
        else
            snprintf(msg, sizeof msg, "tiles of %.0f points with %u attributes do not fit the memory budget (at most %.0f)",
                     R->o.tile_points, R->part.attr.count, tp);
        return rs__run_fail(R, RS_EBUDGET, msg);
    }
    if (R->o.tile_points == 0) R->tile_points = tp;
    R->kd_keep_points = band_kd_keep(tp, R->tile_points, &R->ctx->params, per_point);
    return 0;
}

/* The event loop, the cancel timer, the temporary directory and the partition state. */
static int open_run(stream_run *S)
{
    rs__run *R = &S->R;
    if (uv_loop_init(&S->loop) < 0) return rs__run_fail(R, RS_ENOMEM, "cannot create an event loop");
    S->loop_ok = 1;
    R->loop = &S->loop;
    uv_timer_init(&S->loop, &S->timer);
    S->timer.data = R;
    S->timer_ok = 1;
    if (R->o.cancel) uv_timer_start(&S->timer, on_timer, CANCEL_POLL_MS, CANCEL_POLL_MS);
    if (uv_async_init(&S->loop, &S->async, on_async) < 0) return rs__run_fail(R, RS_ENOMEM, "cannot create an event loop");
    S->async.data = R;
    S->async_ok = 1;
    /* The workers, started once for the run: tiles and the partition's jobs run on them, and the
     * loops inside a tile are helped by those idle. The loop thread only commits and waits. */
    if (rs__pool_create(&R->pool, RS_MAX(1u, R->ctx->params.threads), notify_loop, S) < 0)
        return rs__run_fail(R, RS_ENOMEM, "cannot start the worker threads");
    const char *base = R->o.tmp_dir ? R->o.tmp_dir : getenv("TMPDIR");
    if (!base || !*base) base = "/tmp";
    /* the spill files go straight into base, nameless: no directory of the run's own to leave behind */
    if ((size_t)snprintf(R->tmp_dir, sizeof R->tmp_dir, "%s", base) >= sizeof R->tmp_dir)
        return rs__run_fail(R, RS_EPARAM, "temporary directory path too long");
    if (rs__part_init(&R->part) < 0) return rs__run_fail(R, RS_ENOMEM, "out of memory");
    return 0;
}

/* Every stage's state freed by its own file (the spill files before the loop closes), then the
 * loop. */
static void close_run(stream_run *S)
{
    rs__run *R = &S->R;
    rs__pool_free(R->pool);   /* joins the workers: no task touches the stages' state after this */
    R->pool = NULL;
    rs_writer_free(R->w);
    R->w = NULL;
    rs__tiles_free(&R->tiles);
    rs__commit_free(&R->commit);
    rs__park_free(&R->park);
    free(S->jobs);
    rs__part_free(&R->part);
    if (S->timer_ok) uv_close((uv_handle_t *)&S->timer, NULL);
    if (S->async_ok) uv_close((uv_handle_t *)&S->async, NULL);
    if (S->loop_ok) {
        uv_run(&S->loop, UV_RUN_DEFAULT);
        uv_loop_close(&S->loop);
    }
}

/* A new run of ctx with opts (NULL: the defaults), planned and opened (the plan's or the opening's
 * failure in *rc); NULL if out of memory (ctx says so). Free with rs__run_free. */
static stream_run *run_new(rs_ctx *ctx, const rs_stream_opts *opts, int *rc)
{
    stream_run *S = calloc(1, sizeof *S);
    if (!S) {
        *rc = rs__ctx_fail(ctx, RS_ENOMEM, "out of memory");
        return NULL;
    }
    rs__run *R = &S->R;
    R->ctx = ctx;
    R->o = opts ? *opts : rs_stream_opts_default();
    R->part.bbox = rs__box_empty();
    *rc = plan_run(R);
    if (*rc == 0) *rc = open_run(S);
    return S;
}

int rs__run_create(rs__run **out, rs_ctx *ctx, const rs_stream_opts *opts)
{
    int rc;
    stream_run *S = run_new(ctx, opts, &rc);
    *out = S ? &S->R : NULL;
    return rc;
}

void rs__run_free(rs__run *R)
{
    if (!R) return;
    close_run((stream_run *)R);
    free(R);
}

/* Spool, bin, tiles, output; R->status holds the first failure. */
/* 1 if out_path names the file in_path names (the output would replace its own input). */
static int same_file(const char *in_path, const char *out_path)
{
    struct stat a, b;
    if (!strcmp(in_path, "-") || !strcmp(out_path, "-")) return 0;
    return stat(in_path, &a) == 0 && stat(out_path, &b) == 0 && a.st_dev == b.st_dev && a.st_ino == b.st_ino;
}

static int run_passes(stream_run *S, const char *in_path, const char *out_path)
{
    rs__run *R = &S->R;
    double t0 = rs__now();
    if (same_file(in_path, out_path)) {
        char msg[600];
        snprintf(msg, sizeof msg, "%.500s: the output is the input file (give another -o)", out_path);
        return rs__run_fail(R, RS_EPARAM, msg);
    }
    int rc = rs_writer_open(R->ctx, &R->w, out_path, R->o.format, RS_CONTENT_SPLATS, 0, R->o.tmp_dir);
    if (rc < 0) return rs__run_fail(R, rc, rs_ctx_last_error(R->ctx));
    if (R->w) rs_writer_set_warning(R->w, R->o.warning, R->o.warning_user);
    RS_TRY(rs__part_spool(R, in_path));
    RS_TRY(rs__run_plan_attrs(R));
    if (R->part.points) RS_TRY(rs__part_bin(R));
    R->st.partition_seconds = rs__now() - t0;
    if (R->part.points) RS_TRY(run_tiles(S));
    rs_writer *w = R->w;
    R->w = NULL;
    rc = rs_writer_finish(w);
    if (rc < 0) return rs__run_fail(R, rc, rs_ctx_last_error(R->ctx));
    return 0;
}

/* The run's figures, for the caller (diag: the boxes are malloc'd). */
static void collect_stats(rs__run *R, int with_boxes)
{
    R->dg.tiles = R->part.grid.tile_count;
    R->dg.tile_points = (uint64_t)R->tile_points;
    R->dg.spill_bytes = R->part.tiles_spill ? rs__spill_size(R->part.tiles_spill) : 0;
    R->st.points_in = R->part.points;
    R->st.tiles = R->part.grid.tile_count;
    R->st.tile_points = R->tile_points;
    R->dg.bbox = R->part.bbox;
    if (with_boxes && (R->dg.boxes = rs__malloc_array(R->part.grid.tile_count, sizeof(rs__box))))
        for (size_t t = 0; t < R->part.grid.tile_count; t++) R->dg.boxes[t] = *rs__grid_box(&R->part.grid, (uint32_t)t);
}

int rs__stream_run_diag(rs_ctx *ctx, const char *in_path, const char *out_path,
                        const rs_stream_opts *opts, rs_stream_stats *stats, rs__stream_diag *diag)
{
    if (!ctx) return RS_EPARAM;
    if (!in_path || !out_path) return rs__ctx_fail(ctx, RS_EPARAM, "rs_stream_run: NULL path");
    double t0 = rs__now();
    int rc;
    stream_run *S = run_new(ctx, opts, &rc);
    if (!S) return rc;
    rs__run *R = &S->R;
    if (rc == 0) rc = run_passes(S, in_path, out_path);
    if (rc == 0 && rs__run_cancelled(R)) rc = RS_EINTERRUPTED;
    rc = R->status < 0 ? R->status : rc;
    collect_stats(R, rc == 0 && diag);
    close_run(S);
    /* The first failure's message: a reader, writer or tile failing after it wrote its own to ctx. */
    if (R->status < 0) rs__ctx_fail(ctx, R->status, "%s", R->message);
    R->st.total_seconds = rs__now() - t0;
    if (rc == 0 && stats) *stats = R->st;
    if (rc == 0 && diag) *diag = R->dg;
    free(S);
    return rc;
}

int rs_stream_run(rs_ctx *ctx, const char *in_path, const char *out_path, const rs_stream_opts *opts,
                  rs_stream_stats *stats)
{
    return rs__stream_run_diag(ctx, in_path, out_path, opts, stats, NULL);
}
