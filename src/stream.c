/* stream.c - rs_stream_run: out-of-core resampling in a fixed memory budget (design in README.md).
 * 1. Spool the input (file or pipe) once into zstd chunks, gathering the bounding box and a sample.
 * 2. Cut the box into tiles from the sample (grid.c); re-read the spool into per-tile streams.
 * 3. Tiles with their halo through the core, unchanged, on libuv's thread pool. 4. Commit in tile
 *    order: border clusters re-split with the committed neighbours' open ones (the union stays whole
 *    where it meets the splitting criteria); splats written as soon as no open border holds them.
 *    Bands and pending clusters that wait for a commit more than PARK_AHEAD away are parked in the
 *    tile file, so the open front in memory does not grow with the cloud. */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <uv.h>

#include "stream.h"

#define MIN_TILE_POINTS 4096       /* smallest tile the budget may ask for */
#define SAMPLE_CAP ((size_t)1 << 18)
#define READ_BATCH ((size_t)1 << 16)
#define FLUSH_SLOTS 4              /* compress jobs in flight in the partition pass */
#define BIN_SLOTS 2                /* spool chunks read back and located at once */
#define HALO_FACTOR 1.2            /* planned core + halo points per core point */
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

/* ---- run state ---------------------------------------------------------------------------------- */
typedef struct pstream {       /* one stream of chunks in a spill file */
    rs__chunk *chunks;
    size_t chunk_count, chunk_cap;
    uint64_t points;
    double *xyz;               /* fill buffer, cap points */
    float *nrm;
    size_t fill;
} pstream;

typedef struct run run;

typedef struct fslot {         /* a compress-and-write job of the partition pass */
    uv_work_t req;
    run *R;
    rs__spill *spill;
    rs__coder coder;
    double *xyz;
    float *nrm;
    size_t count;
    pstream *dest;
    size_t chunk_index;
    rs__chunk chunk;
    int status, busy;
} fslot;

typedef struct bclus {         /* a cluster at an open tile border */
    uint32_t n;                /* members */
    uint32_t *tile, *bidx;     /* member i: point bidx[i] of the band of tile[i] */
    double *mpos;              /* 3n mode positions */
    float *mnrm;               /* 3n mode normals */
    uint32_t *touch, touch_n;  /* uncommitted tiles it touches, ascending */
    rs_splat tentative;        /* fitted in the tile with its halo; valid if has_tentative */
    int has_tentative;
    uint64_t seq;              /* order of entry into the pending list */
} bclus;

typedef struct tres {          /* a tile's result, kept from its job to its commit (band: longer) */
    int done, status;
    rs_splat *splats;          /* clusters touching no neighbour, final */
    size_t splat_count;
    bclus *border;
    size_t border_count;
    double *bxyz;              /* band: core points near neighbours and border cluster members */
    float *bnrm, *bh, *brk;    /* normals, bandwidths, kNN radii */
    size_t bn;
    rs__kdtree *bkd;
    rs__chunk bpark;           /* the band's copy in the tile file, valid if bstored */
    int bparked, bstored;      /* parked: arrays NULL, bn kept; stored: bpark holds the band */
    size_t near_stamp;         /* commit after which a near pending cluster holds members here */
    rs__chunk *parcels;        /* parked pending clusters whose first touched tile is this one */
    size_t parcel_count, parcel_cap;
    uint32_t *adj;             /* tiles within the band width, ascending */
    size_t adj_count;
    uint32_t refs;             /* members of pending clusters in this band */
    rs_stage_times times;
    uint64_t core, halo, reach_violations;
    double halo_width;
} tres;

typedef struct tjob {          /* a tile job on the thread pool */
    uv_work_t req;
    run *R;
    uint32_t tile;
    rs_ctx wctx;
    rs__coder coder;
    double *tmp_xyz;
    float *tmp_nrm;
    uint64_t narrowed;         /* halos read again narrower */
    int busy;
} tjob;

struct run {
    rs_ctx *ctx;
    rs_stream_opts o;
    rs_stream_stats st;
    rs__stream_diag dg;
    uv_loop_t loop;
    uv_timer_t timer;
    int loop_ok, timer_ok;
    int status;                /* first error, sticky */
    char tmp_dir[4096];
    int tmp_ok;
    rs_writer *w;
    int with_normals;
    unsigned threads, tile_threads;
    double tile_points, shell_width, last_progress;
    double seed[3];            /* the first point of largest x: its tile is tile 0, which orients all */
    uint64_t points;
    rs__box bbox;
    rs__sample sample;
    rs__spill *spool, *tiles_spill;
    pstream spool_stream;
    pstream *streams;          /* 2 per tile: interior, shell */
    size_t stream_cap;         /* points per fill buffer */
    fslot slots[FLUSH_SLOTS];
    unsigned slots_busy;
    rs__grid grid;
    rs__rmap *smaps;           /* per tile: kNN radii estimated from the sample */
    tres *res;
    tjob *jobs;
    unsigned jobs_busy;
    size_t next_sched, next_commit;
    size_t band_lo;            /* tiles below hold no band */
    bclus *pending;
    size_t pending_count, pending_cap;
    rs__hits hits;
    uint64_t next_seq;         /* of the pending clusters */
    rs__coder bcoder;          /* the loop thread's, for parked bands and clusters */
    unsigned char *park_buf;
    size_t park_cap;
};

/* Record the first failure of the run with its message. */
static int run_fail(run *R, int status, const char *msg)
{
    if (R->status == 0) {
        R->status = status;
        rs__ctx_fail(R->ctx, status, "%s", msg);
    }
    return status;
}

/* 1 (and the run failed with RS_EINTERRUPTED) once the caller's cancel flag is set. */
static int cancelled(run *R)
{
    if (R->status == RS_EINTERRUPTED) return 1;
    if (!R->o.cancel || !*R->o.cancel) return 0;
    run_fail(R, RS_EINTERRUPTED, "interrupted");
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

static void on_timer(uv_timer_t *t) { cancelled(t->data); }

/* Report progress at most every PROGRESS_SECONDS (always if force). */
static void progress(run *R, int force)
{
    if (!R->o.progress) return;
    double now = rs__now();
    if (!force && now - R->last_progress < PROGRESS_SECONDS) return;
    R->last_progress = now;
    R->o.progress(R->o.progress_user, R->points, R->next_commit, R->grid.tile_count);
}

/* ---- partition pass: buffered streams flushed by compress jobs on the thread pool ---------------- */
static void flush_work(uv_work_t *req)
{
    fslot *s = req->data;
    s->status = rs__spill_write(s->spill, &s->coder, s->xyz, s->nrm, s->count, &s->chunk);
}

static void flush_done(uv_work_t *req, int uv_status)
{
    fslot *s = req->data;
    run *R = s->R;
    s->busy = 0;
    R->slots_busy--;
    if (uv_status < 0 || s->status < 0) {
        run_fail(R, s->status < 0 ? s->status : RS_EIO, "cannot write the temporary spill file");
        return;
    }
    s->dest->chunks[s->chunk_index] = s->chunk;
}

/* Give the first count points of st's buffer to an idle compress job (waiting for one), and take
 * that job's empty buffer in exchange. The chunk's place in st is reserved now, so the order of the
 * chunks in a stream is the order of submission, whatever the order in which the jobs finish. */
static int flush_stream(run *R, rs__spill *spill, pstream *st)
{
    if (st->fill == 0) return 0;
    while (R->slots_busy == FLUSH_SLOTS && R->status == 0) uv_run(&R->loop, UV_RUN_ONCE);
    if (R->status < 0 || cancelled(R)) return R->status;
    fslot *s = NULL;
    for (unsigned i = 0; i < FLUSH_SLOTS && !s; i++)
        if (!R->slots[i].busy) s = &R->slots[i];
    if (rs__grow((void **)&st->chunks, &st->chunk_cap, st->chunk_count + 1, sizeof *st->chunks) < 0)
        return run_fail(R, RS_ENOMEM, "out of memory");
    double *x = s->xyz;
    float *n = s->nrm;
    s->xyz = st->xyz, s->nrm = st->nrm, s->count = st->fill;
    st->xyz = x, st->nrm = n;
    st->points += st->fill;
    st->fill = 0;
    s->spill = spill, s->dest = st, s->chunk_index = st->chunk_count++, s->busy = 1, s->R = R;
    s->req.data = s;
    R->slots_busy++;
    int rc = uv_queue_work(&R->loop, &s->req, flush_work, flush_done);
    if (rc < 0) {
        s->busy = 0, R->slots_busy--;
        return run_fail(R, RS_EIO, "cannot queue work on the libuv thread pool");
    }
    return 0;
}

/* Wait for every compress job. */
static int flush_wait(run *R)
{
    while (R->slots_busy) uv_run(&R->loop, UV_RUN_ONCE);
    return R->status;
}

/* Fill buffers of cap points for the flush slots and (lazily) the streams. */
static int alloc_buffer(run *R, double **xyz, float **nrm)
{
    if (*xyz) return 0;
    *xyz = rs__malloc_array(R->stream_cap, 3 * sizeof(double));
    *nrm = R->with_normals ? rs__malloc_array(R->stream_cap, 3 * sizeof(float)) : NULL;
    if (!*xyz || (R->with_normals && !*nrm)) return run_fail(R, RS_ENOMEM, "out of memory");
    return 0;
}

static void free_slot_buffers(run *R)
{
    for (unsigned i = 0; i < FLUSH_SLOTS; i++) {
        free(R->slots[i].xyz);
        free(R->slots[i].nrm);
        R->slots[i].xyz = NULL, R->slots[i].nrm = NULL;
    }
}

/* Size the fill buffers to cap points and allocate the slots' buffers. */
static int set_stream_cap(run *R, size_t cap)
{
    free_slot_buffers(R);
    R->stream_cap = cap;
    for (unsigned i = 0; i < FLUSH_SLOTS; i++) RS_TRY(alloc_buffer(R, &R->slots[i].xyz, &R->slots[i].nrm));
    return 0;
}

/* Append point i of (xyz, nrm) to stream st of spill, flushing a full buffer. */
static int stream_push(run *R, rs__spill *spill, pstream *st, const double *xyz, const float *nrm)
{
    RS_TRY(alloc_buffer(R, &st->xyz, &st->nrm));
    memcpy(&st->xyz[3 * st->fill], xyz, 3 * sizeof(double));
    if (R->with_normals) memcpy(&st->nrm[3 * st->fill], nrm, 3 * sizeof(float));
    if (++st->fill == R->stream_cap) return flush_stream(R, spill, st);
    return 0;
}

static void pstream_free(pstream *st)
{
    free(st->chunks);
    free(st->xyz);
    free(st->nrm);
    memset(st, 0, sizeof *st);
}

/* Pass 1: read the input once into the spool, gathering the bounding box and the sample. */
static int spool_input(run *R, const char *in_path)
{
    char err[512] = "";
    rs_reader *rd = NULL;
    int rc = rs_reader_open(&rd, in_path, err, sizeof err);
    if (rc < 0) return run_fail(R, rc, err);
    R->with_normals = rs_reader_has_normals(rd);
    double *xyz = rs__malloc_array(READ_BATCH, 3 * sizeof(double));
    float *nrm = rs__malloc_array(READ_BATCH, 3 * sizeof(float));
    rc = xyz && nrm ? 0 : run_fail(R, RS_ENOMEM, "out of memory");
    if (rc == 0) rc = rs__spill_open(&R->spool, &R->loop, R->tmp_dir, "spool.zst", R->o.zstd_level,
                                     R->with_normals, err, sizeof err);
    if (rc < 0 && R->status == 0) run_fail(R, rc, err);
    if (rc == 0) rc = set_stream_cap(R, RS__CHUNK_MAX);
    while (rc == 0) {
        size_t n = 0;
        rc = rs_reader_read(rd, xyz, R->with_normals ? nrm : NULL, READ_BATCH, &n);
        if (rc < 0) {
            run_fail(R, rc, rs_reader_error(rd));
            break;
        }
        if (n == 0) break;
        for (size_t i = 0; i < 3 * n; i++)
            if (!isfinite(xyz[i])) {
                snprintf(err, sizeof err, "%s: point %llu: coordinate is not finite", in_path,
                         (unsigned long long)(R->points + i / 3));
                rc = run_fail(R, RS_EFORMAT, err);
                break;
            }
        for (size_t i = 0; rc == 0 && i < n; i++)
            rc = stream_push(R, R->spool, &R->spool_stream, &xyz[3 * i], &nrm[3 * i]);
        rs__box_add(&R->bbox, xyz, n);
        for (size_t i = 0; i < n; i++)
            if (R->points + i == 0 || xyz[3 * i] > R->seed[0]) memcpy(R->seed, &xyz[3 * i], sizeof R->seed);
        rs__sample_add(&R->sample, xyz, n);
        R->points += n;
        progress(R, 0);
        if (cancelled(R)) rc = R->status;
    }
    if (rc == 0) rc = flush_stream(R, R->spool, &R->spool_stream);
    int wrc = flush_wait(R);
    rs_reader_close(rd);
    free(xyz);
    free(nrm);
    return rc < 0 ? rc : wrc;
}

/* Distance from p to the nearest face of box b that another tile lies behind (faces on the bounding
 * box have no neighbour): points within the shell width of such a face form the tile's shell. */
static double inner_face_dist(const rs__box *b, const rs__box *bbox, const double p[3])
{
    double d = INFINITY;
    for (int a = 0; a < 3; a++) {
        if (b->lo[a] > bbox->lo[a]) d = RS_MIN(d, p[a] - b->lo[a]);
        if (b->hi[a] < bbox->hi[a]) d = RS_MIN(d, b->hi[a] - p[a]);
    }
    return d;
}

/* kNN radii estimated from the sample, per tile (maps of SAMPLE_CELLS cells a side), and the shell
 * width: twice the halo width of their 99th percentile. The m-th neighbour distance in a sample of
 * 1/scale of a surface relates to the k-th in the whole as r_k = r_m sqrt(k / (m scale)). The shell
 * width only sets the cost (a tile whose halo is wider reads its neighbours' interiors too); the maps
 * bound the halo a tile takes from a denser neighbour. */
#define SAMPLE_CELLS 8
#define RADII_CAP ((size_t)1 << 16)
#define RADII_PER_TILE ((size_t)4096)   /* 8 per cell of a map */

static int cmp_float(const void *a, const void *b)
{
    float x = *(const float *)a, y = *(const float *)b;
    return (x > y) - (x < y);
}

typedef struct radii_job {      /* the sample's kNN, a range of leaves a call */
    const rs__kdtree *kd;
    size_t m;
    uint32_t *idx;
    double *d2;
} radii_job;

static void radii_range(void *user, size_t b, size_t e)
{
    const radii_job *j = user;
    rs__kd_knn_leaves(j->kd, j->m, b, e, j->idx, j->d2, NULL);
}

static int sample_radii(run *R)
{
    const rs_params *p = &R->ctx->params;
    size_t n = R->sample.count, tiles = R->grid.tile_count;
    R->smaps = rs__calloc_array(tiles, sizeof *R->smaps);
    if (!R->smaps) return RS_ENOMEM;
    for (size_t t = 0; t < tiles; t++) RS_TRY(rs__rmap_init(&R->smaps[t], rs__grid_box(&R->grid, (uint32_t)t), SAMPLE_CELLS));
    R->shell_width = 0;
    if (n < 2) return 0;
    /* The radii need far fewer points than the tiling: at most RADII_CAP of the sample, and at most
     * RADII_PER_TILE per tile, evenly spread over it (every stride-th), which keeps this fixed cost of
     * every run small. */
    size_t cap = RS_MIN(RADII_CAP, RS_MAX((size_t)1, tiles) * RADII_PER_TILE);
    size_t stride = (n + cap - 1) / cap;
    const double *sxyz = R->sample.xyz;
    double *sub = NULL;
    if (stride > 1) {
        size_t ns = (n + stride - 1) / stride;
        sub = rs__malloc_array(ns, 3 * sizeof *sub);
        if (!sub) return RS_ENOMEM;
        for (size_t i = 0; i < ns; i++) memcpy(&sub[3 * i], &sxyz[3 * i * stride], 3 * sizeof *sub);
        sxyz = sub, n = ns;
    }
    double scale = (double)R->points / (double)n;
    size_t m = scale > 1.5 ? RS_MIN((size_t)p->k, (size_t)8) : p->k;
    double f = scale > 1.5 ? sqrt((double)p->k / ((double)m * scale)) : 1.0;
    m = RS_MIN(m, n);
    rs__kdtree *kd = NULL;
    float *r = rs__malloc_array(n, sizeof *r);
    uint32_t *idx = rs__malloc_array(n, m * sizeof *idx);   /* the leaf-batched kNN's rows */
    double *d2 = rs__malloc_array(n, sizeof *d2);
    int rc = r && idx && d2 ? rs__kd_build(&kd, sxyz, n) : RS_ENOMEM;
    radii_job job = {kd, m, idx, d2};
    if (rc == 0) rc = rs__parallel_for(R->threads, rs__kd_leaf_count(kd), 64, radii_range, &job);
    for (size_t i = 0; rc == 0 && i < n; i++) {
        const double *q = &sxyz[3 * i];
        r[i] = (float)(f * sqrt(d2[i]));
        rs__rmap_add(&R->smaps[rs__grid_locate(&R->grid, q)], q, r[i]);
    }
    free(idx);
    free(d2);
    if (rc == 0) {
        qsort(r, n, sizeof *r, cmp_float);
        R->shell_width = 2.0 * rs__halo_width(r[(size_t)(0.99 * (double)(n - 1))], p);
    }
    rs__kd_free(kd);
    free(r);
    free(sub);
    return rc;
}

/* How far inside tile t a neighbour's halo may reach for the point q: read_stream takes q only within
 * the halo width of twice its sample radius (with a hair of margin for the rounding of box
 * distances), or, where the sample has no radius, within the reading tile's own halo width, which
 * is beyond the shell width only when the interiors are read too. Points closer to an inner face
 * than this and than the shell width form the shell, so a dense tile's shell is as thin as its own
 * spacing asks. */
static double shell_reach(const run *R, uint32_t t, const double q[3])
{
    double rn = rs__rmap_get(&R->smaps[t], q);
    return rn > 0 ? (1.0 + 1e-9) * rs__halo_width(2.0 * rn, &R->ctx->params) : R->shell_width;
}

/* A spool chunk being read back and located on the thread pool: its points and, per point, the
 * stream it goes to (2 * tile + shell). */
typedef struct bslot {
    uv_work_t req;
    run *R;
    size_t chunk;              /* index in the spool stream */
    rs__coder coder;
    double *xyz;
    float *nrm;
    uint32_t *dest;
    int status, busy;
} bslot;

static void locate_work(uv_work_t *req)
{
    bslot *b = req->data;
    run *R = b->R;
    const rs__chunk *ch = &R->spool_stream.chunks[b->chunk];
    b->status = rs__spill_read(R->spool, &b->coder, ch, b->xyz, R->with_normals ? b->nrm : NULL);
    for (size_t i = 0; b->status == 0 && i < ch->count; i++) {
        const double *q = &b->xyz[3 * i];
        uint32_t t = rs__grid_locate(&R->grid, q);
        double fd = inner_face_dist(rs__grid_box(&R->grid, t), &R->bbox, q);
        int shell = fd <= R->shell_width && fd <= shell_reach(R, t, q);   /* cheap test first */
        b->dest[i] = 2 * t + (uint32_t)shell;
    }
}

static void locate_done(uv_work_t *req, int uv_status)
{
    bslot *b = req->data;
    b->busy = 0;
    if (uv_status < 0 && b->status == 0) b->status = RS_EIO;
}

/* Queue the read-back of spool chunk c on slot b. */
static int locate_queue(run *R, bslot *b, size_t c)
{
    b->R = R, b->chunk = c, b->status = 0, b->busy = 1, b->req.data = b;
    if (uv_queue_work(&R->loop, &b->req, locate_work, locate_done) < 0) {
        b->busy = 0;
        return run_fail(R, RS_EIO, "cannot queue work on the libuv thread pool");
    }
    return 0;
}

/* Pass 2: cut the box into tiles from the sample, then re-read the spool into the tile streams. The
 * pool reads back and locates the chunks, BIN_SLOTS at a time; the loop thread appends them to the
 * streams in spool order, so the streams are the same whatever the timing. */
static int bin_points(run *R)
{
    char err[512] = "";
    double scale = R->sample.count ? (double)R->points / (double)R->sample.count : 1.0;
    RS_TRY(rs__grid_build(&R->grid, &R->bbox, R->sample.xyz, R->sample.count, scale, R->tile_points, R->seed) < 0
               ? run_fail(R, RS_ENOMEM, "out of memory")
               : 0);
    RS_TRY(sample_radii(R) < 0 ? run_fail(R, RS_ENOMEM, "out of memory") : 0);
    rs__sample_free(&R->sample);
    size_t tiles = R->grid.tile_count, ns = 2 * tiles, chunks = R->spool_stream.chunk_count;
    R->streams = rs__calloc_array(ns, sizeof *R->streams);
    if (!R->streams) return run_fail(R, RS_ENOMEM, "out of memory");
    size_t per = (size_t)((uint64_t)R->o.memory_bytes / 8 / (uint64_t)(ns + FLUSH_SLOTS) / 36);
    RS_TRY(set_stream_cap(R, RS_MAX((size_t)256, RS_MIN((size_t)RS__CHUNK_MAX, per))));
    int rc = rs__spill_open(&R->tiles_spill, &R->loop, R->tmp_dir, "tiles.zst", R->o.zstd_level,
                            R->with_normals, err, sizeof err);
    if (rc < 0) return run_fail(R, rc, err);
    bslot bs[BIN_SLOTS];
    memset(bs, 0, sizeof bs);
    for (unsigned i = 0; rc == 0 && i < BIN_SLOTS; i++) {
        bs[i].xyz = rs__malloc_array(RS__CHUNK_MAX, 3 * sizeof(double));
        bs[i].nrm = rs__malloc_array(RS__CHUNK_MAX, 3 * sizeof(float));
        bs[i].dest = rs__malloc_array(RS__CHUNK_MAX, sizeof(uint32_t));
        if (!bs[i].xyz || !bs[i].nrm || !bs[i].dest) rc = run_fail(R, RS_ENOMEM, "out of memory");
    }
    for (size_t c = 0; rc == 0 && c < RS_MIN(chunks, (size_t)BIN_SLOTS); c++) rc = locate_queue(R, &bs[c], c);
    for (size_t c = 0; rc == 0 && c < chunks; c++) {
        bslot *b = &bs[c % BIN_SLOTS];
        while (b->busy) uv_run(&R->loop, UV_RUN_ONCE);
        if (b->status < 0) rc = run_fail(R, b->status, "cannot read back the temporary spool");
        for (size_t i = 0; rc == 0 && i < R->spool_stream.chunks[c].count; i++)
            rc = stream_push(R, R->tiles_spill, &R->streams[b->dest[i]], &b->xyz[3 * i], &b->nrm[3 * i]);
        if (rc == 0 && cancelled(R)) rc = R->status;
        if (rc == 0 && c + BIN_SLOTS < chunks) rc = locate_queue(R, b, c + BIN_SLOTS);
    }
    for (unsigned i = 0; i < BIN_SLOTS; i++)
        while (bs[i].busy) uv_run(&R->loop, UV_RUN_ONCE);
    for (size_t s = 0; rc == 0 && s < ns; s++) rc = flush_stream(R, R->tiles_spill, &R->streams[s]);
    int wrc = flush_wait(R);
    for (size_t s = 0; s < ns; s++) {
        free(R->streams[s].xyz), free(R->streams[s].nrm);
        R->streams[s].xyz = NULL, R->streams[s].nrm = NULL;
    }
    free_slot_buffers(R);
    for (unsigned i = 0; i < FLUSH_SLOTS; i++) rs__coder_free(&R->slots[i].coder);
    for (unsigned i = 0; i < BIN_SLOTS; i++) {
        rs__coder_free(&bs[i].coder);
        free(bs[i].xyz), free(bs[i].nrm), free(bs[i].dest);
    }
    rs__spill_close(R->spool);
    R->spool = NULL;
    return rc < 0 ? rc : wrc;
}

/* ---- one tile on a worker thread ----------------------------------------------------------------- */
typedef struct pbuf {          /* growable points */
    double *xyz;
    float *nrm;
    size_t n, cap;
} pbuf;

/* Room for need points, growing by a quarter (not doubling: a tile's arrays are the budget). */
static int pbuf_reserve(pbuf *b, size_t need, int with_normals)
{
    if (need <= b->cap) return 0;
    size_t cap = RS_MAX(RS_MAX(need, b->cap + b->cap / 4), (size_t)256);
    double *x = rs__realloc_array(b->xyz, cap, 3 * sizeof(double));
    if (!x) return RS_ENOMEM;
    b->xyz = x;
    if (with_normals) {
        float *n = rs__realloc_array(b->nrm, cap, 3 * sizeof(float));
        if (!n) return RS_ENOMEM;
        b->nrm = n;
    }
    b->cap = cap;
    return 0;
}

static void pbuf_free(pbuf *b)
{
    free(b->xyz);
    free(b->nrm);
    memset(b, 0, sizeof *b);
}

/* Local kNN radii around a tile: the largest kNN radius of the probe points in each cell of a coarse
 * grid over the tile's box. Halo points lie outside the box, so only the cells along the inner faces
 * (those another tile lies behind) are ever read: the support is the core points within two cells of
 * an inner face, the probes the points of every stride-th leaf of its kd-tree (leaf-batched kNN).
 * A radius over a subset of the core is never smaller, so the halo is never narrower for it. A point
 * near the tile takes the radius of the cell it projects to; empty cells take the 99th percentile of
 * all probes. */
#define PROBE_CELLS 24
#define PROBE_STRIDE 8             /* one kd leaf in PROBE_STRIDE is probed ... */
#define PROBE_MIN 4096             /* ... while that leaves at least about this many probe points */

typedef struct probes {
    rs__rmap map;
    double r99;                /* 99th percentile of the probes' radii */
    double wmax;               /* the widest halo any cell asks for */
    double scale;              /* applied to every halo width (below 1 when the halo was too big) */
    size_t cap;                /* most core + halo points */
} probes;

/* The core points of b within two cells of an inner face of box into *sel (3 * *ns coordinates,
 * malloc'd, in b's order). */
static int probe_support(double **sel, size_t *ns, const rs__box *box, const rs__box *bbox, const pbuf *b,
                         double cell)
{
    size_t n = 0;
    for (size_t i = 0; i < b->n; i++) n += inner_face_dist(box, bbox, &b->xyz[3 * i]) <= 2 * cell;
    *sel = rs__malloc_array(n, 3 * sizeof(double));
    if (!*sel) return RS_ENOMEM;
    *ns = 0;
    for (size_t i = 0; i < b->n; i++)
        if (inner_face_dist(box, bbox, &b->xyz[3 * i]) <= 2 * cell)
            memcpy(&(*sel)[3 * (*ns)++], &b->xyz[3 * i], 3 * sizeof(double));
    return 0;
}

static int probes_build(probes *pr, const rs__box *box, const rs__box *bbox, const pbuf *core,
                        const rs_params *p)
{
    rs__kdtree *kd = NULL;
    double *sel = NULL, *d2 = NULL;
    float *all = NULL;
    size_t ns = 0, n = 0;
    int rc = rs__rmap_init(&pr->map, box, PROBE_CELLS);
    if (rc == 0) rc = probe_support(&sel, &ns, box, bbox, core, pr->map.cell);
    if (rc == 0 && ns) {
        d2 = rs__malloc_array(ns, sizeof *d2);
        all = rs__malloc_array(ns, sizeof *all);
        rc = d2 && all ? rs__kd_build(&kd, sel, ns) : RS_ENOMEM;
    }
    size_t leaves = kd ? rs__kd_leaf_count(kd) : 0, k = RS_MIN((size_t)p->k, ns);
    size_t stride = RS_MAX((size_t)1, RS_MIN((size_t)PROBE_STRIDE, ns / PROBE_MIN));
    const uint32_t *perm = kd ? rs__kd_order(kd) : NULL;
    for (size_t l = 0; rc == 0 && l < leaves; l += stride) {
        rs__kd_knn_leaves(kd, k, l, l + 1, NULL, d2, NULL);
        for (size_t t = rs__kd_leaf_first(kd, l); t < rs__kd_leaf_first(kd, l + 1); t++) {
            const double *q = &sel[3 * (size_t)perm[t]];
            all[n] = (float)sqrt(d2[perm[t]]);
            rs__rmap_add(&pr->map, q, all[n++]);
        }
    }
    if (rc == 0 && n) {
        qsort(all, n, sizeof *all, cmp_float);
        pr->r99 = all[(size_t)(0.99 * (double)(n - 1))];
        pr->wmax = rs__halo_width(RS_MAX(pr->r99, rs__rmap_max(&pr->map)), p);
    }
    rs__kd_free(kd);
    free(sel);
    free(d2);
    free(all);
    return rc;
}

/* kNN radius of the core near q. */
static double probes_radius(const probes *pr, const double q[3])
{
    double r = rs__rmap_get(&pr->map, q);
    return r > 0 ? r : pr->r99;
}

/* Append the points of stream st to b; with near != NULL only the halo of box near: points within the
 * halo width of the local kNN radius, the smaller of the tile's side (pr) and twice the sample's
 * estimate on the point's side (theirs). A single width for the tile would be set by its sparsest
 * part and drag a dense neighbour's points in by the million (a statue beside a sparse floor). */
static int read_stream(tjob *j, const pstream *st, pbuf *b, const rs__box *near, const probes *pr,
                       const rs__rmap *theirs)
{
    run *R = j->R;
    const rs_params *p = &R->ctx->params;
    int wn = R->with_normals;
    double wmax = pr ? pr->wmax : 0;
    for (size_t c = 0; c < st->chunk_count; c++) {
        const rs__chunk *ch = &st->chunks[c];
        RS_TRY(pbuf_reserve(b, b->n + ch->count, wn));
        if (!near) {
            RS_TRY(rs__spill_read(R->tiles_spill, &j->coder, ch, &b->xyz[3 * b->n], wn ? &b->nrm[3 * b->n] : NULL));
            b->n += ch->count;
            continue;
        }
        RS_TRY(rs__spill_read(R->tiles_spill, &j->coder, ch, j->tmp_xyz, wn ? j->tmp_nrm : NULL));
        for (size_t i = 0; i < ch->count; i++) {
            const double *q = &j->tmp_xyz[3 * i];
            double d = rs__box_dist(near, q);
            if (d > wmax) continue;
            double r = probes_radius(pr, q), rn = rs__rmap_get(theirs, q);
            if (rn > 0) r = RS_MIN(r, 2.0 * rn);
            if (d > pr->scale * rs__halo_width(r, p)) continue;
            if (b->n == pr->cap) return 1;   /* over the cap: the caller narrows the halo */
            memcpy(&b->xyz[3 * b->n], q, 3 * sizeof(double));
            if (wn) memcpy(&b->nrm[3 * b->n], &j->tmp_nrm[3 * i], 3 * sizeof(float));
            b->n++;
        }
    }
    return 0;
}

/* Core points of tile t, then the halo from the neighbours (tile order) within the largest halo
 * width: their shells, or everything if that width exceeds the shell width. */
static int load_tile(tjob *j, pbuf *b, double *w, uint32_t **adj, size_t *adj_count)
{
    run *R = j->R;
    uint32_t t = j->tile;
    RS_TRY(pbuf_reserve(b, R->streams[2 * t].points + R->streams[2 * t + 1].points, R->with_normals));
    RS_TRY(read_stream(j, &R->streams[2 * t], b, NULL, NULL, NULL));
    RS_TRY(read_stream(j, &R->streams[2 * t + 1], b, NULL, NULL, NULL));
    *w = 0, *adj = NULL, *adj_count = 0;
    if (R->grid.tile_count == 1 || b->n == 0) return 0;
    probes pr;
    memset(&pr, 0, sizeof pr);
    const rs__box *box = rs__grid_box(&R->grid, t);
    int rc = probes_build(&pr, box, &R->bbox, b, &R->ctx->params);
    *w = pr.wmax;
    if (rc == 0) rc = rs__grid_near(&R->grid, box, *w, t, adj, adj_count);
    /* The tile's memory was planned for tile_points * HALO_FACTOR points: where a denser neighbour
     * would exceed that, every halo width shrinks by 0.7 and the halo is read again. */
    size_t core = b->n;
    pr.cap = RS_MAX((size_t)(R->tile_points * HALO_FACTOR), core + core / 8);
    pr.scale = 1.0;
    /* The whole cap at once: growing by copies would fault every page twice (untouched pages cost
     * nothing, the array is mapped). */
    if (rc == 0) rc = pbuf_reserve(b, pr.cap, R->with_normals);
    for (rc = rc < 0 ? rc : 1; rc == 1;) {
        b->n = core;
        rc = 0;
        for (size_t i = 0; rc == 0 && i < *adj_count; i++) {
            uint32_t nb = (*adj)[i];
            if (*w > R->shell_width) rc = read_stream(j, &R->streams[2 * nb], b, box, &pr, &R->smaps[nb]);
            if (rc == 0) rc = read_stream(j, &R->streams[2 * nb + 1], b, box, &pr, &R->smaps[nb]);
        }
        if (rc == 1) pr.scale *= 0.7, j->narrowed++;
    }
    *w = pr.wmax * pr.scale;
    rs__rmap_free(&pr.map);
    return rc;
}

/* 1 if the box of a tile in adj lies within lim of p, a point of tile t. Another tile's box is
 * never nearer than the nearest inner face of t's own box, which settles most points at once. */
static int adj_within(const run *R, uint32_t t, const uint32_t *adj, size_t na, const double p[3], double lim)
{
    if (inner_face_dist(rs__grid_box(&R->grid, t), &R->bbox, p) > lim) return 0;
    for (size_t i = 0; i < na; i++)
        if (rs__box_dist(rs__grid_box(&R->grid, adj[i]), p) <= lim) return 1;
    return 0;
}

/* One block for the arrays of a border cluster of n members touching touch_n tiles. */
static int bclus_alloc(bclus *c, uint32_t n, uint32_t touch_n)
{
    memset(c, 0, sizeof *c);
    size_t bytes = (size_t)n * (3 * sizeof(double) + 3 * sizeof(float) + 2 * sizeof(uint32_t)) +
                   (size_t)touch_n * sizeof(uint32_t);
    unsigned char *m = malloc(bytes ? bytes : 1);
    if (!m) return RS_ENOMEM;
    c->mpos = (double *)m;
    c->mnrm = (float *)(m + (size_t)n * 3 * sizeof(double));
    c->tile = (uint32_t *)(m + (size_t)n * (3 * sizeof(double) + 3 * sizeof(float)));
    c->bidx = c->tile + n;
    c->touch = c->bidx + n;
    c->n = n, c->touch_n = touch_n;
    return 0;
}

static void bclus_free(bclus *c)
{
    free(c->mpos);
    memset(c, 0, sizeof *c);
}

static void tres_free_band(tres *r)
{
    rs__kd_free(r->bkd);
    free(r->bxyz);
    free(r->bnrm);
    free(r->bh);
    free(r->brk);
    r->bkd = NULL, r->bxyz = NULL, r->bnrm = NULL, r->bh = NULL, r->brk = NULL, r->bn = 0;
    r->bparked = r->bstored = 0;
}

static void tres_free(tres *r)
{
    free(r->splats);
    for (size_t i = 0; i < r->border_count; i++) bclus_free(&r->border[i]);
    free(r->border);
    tres_free_band(r);
    free(r->adj);
    free(r->parcels);
    memset(r, 0, sizeof *r);
}

/* Tiles of adj whose box lies within the kNN radius rk of some member of the cluster, into out
 * (ascending): the cluster touches them. */
static uint32_t touch_list(const run *R, const uint32_t *adj, size_t na, const float *rk, const double *xyz,
                           const uint32_t *mem, size_t m, uint32_t *out)
{
    uint32_t k = 0;
    for (size_t t = 0; t < na; t++) {
        const rs__box *box = rs__grid_box(&R->grid, adj[t]);
        for (size_t a = 0; a < m; a++)
            if (rs__box_dist(box, &xyz[3 * (size_t)mem[a]]) <= rk[mem[a]]) {
                out[k++] = adj[t];
                break;
            }
    }
    return k;
}

/* Scratch of a tile's classification. */
typedef struct tile_fit {
    const pbuf *b;
    const rs__analysis *a;
    const uint32_t *order, *starts;
    size_t count;
    rs_splat *splats;          /* one per cluster */
    uint8_t *border;           /* per cluster */
    uint32_t *band_of;         /* per core point: band index or UINT32_MAX */
    float *rk;                 /* per core point: kNN radius */
} tile_fit;

/* kNN radius of every core point: the farthest entry of its kNN row (the adaptive cut only reorders
 * the row). */
static void knn_radii(float *rk, const rs__analysis *a, const double *xyz)
{
    for (size_t i = 0; i < a->core; i++) {
        double m = 0;
        for (size_t e = 0; e < a->k; e++) {
            const double *q = &xyz[3 * (size_t)a->nbr[i * a->k + e]], *p = &xyz[3 * i];
            m = RS_MAX(m, (p[0] - q[0]) * (p[0] - q[0]) + (p[1] - q[1]) * (p[1] - q[1]) + (p[2] - q[2]) * (p[2] - q[2]));
        }
        rk[i] = (float)sqrt(m);
    }
}

/* Fit every cluster of the tile (rs__splat_fit with the tile's kd-tree and halo) and flag those with
 * a member within its kNN radius of a neighbour's box; count fits whose ball leaves the halo. The
 * clusters are independent: chunks of them run on the tile's threads, each with its own scratch and
 * counts, summed in chunk order. */
#define FIT_GRAIN 512

typedef struct fit_job {
    tjob *j;
    tres *r;
    tile_fit *f;
    uint64_t *violations;      /* per chunk */
    int *status;               /* per chunk */
} fit_job;

static void fit_range(void *user, size_t b, size_t e)
{
    fit_job *fj = user;
    tjob *j = fj->j;
    tres *r = fj->r;
    tile_fit *f = fj->f;
    run *R = j->R;
    const rs__box *box = rs__grid_box(&R->grid, j->tile);
    rs__hits hits = {0};
    size_t chunk = b / FIT_GRAIN;
    for (size_t c = b; c < e && fj->status[chunk] == 0; c++) {
        const uint32_t *mem = f->order + f->starts[c];
        size_t m = f->starts[c + 1] - f->starts[c];
        fj->status[chunk] = rs__splat_fit(&f->splats[c], f->a->kd, f->b->xyz, f->a->nrm, f->a->h, mem, m,
                                          &R->ctx->params, &hits);
        if (r->adj_count == 0) continue;
        double ctr[3], rho, rk = 0;
        rs__splat_ball(ctr, &rho, f->b->xyz, f->a->h, mem, m);
        for (size_t a = 0; a < m; a++) rk += f->rk[mem[a]] / (double)m;
        if (rho - inner_face_dist(box, &R->bbox, ctr) > rs__halo_width(rk, &R->ctx->params)) fj->violations[chunk]++;
        for (size_t a = 0; a < m && !f->border[c]; a++)
            f->border[c] = (uint8_t)adj_within(R, j->tile, r->adj, r->adj_count, &f->b->xyz[3 * (size_t)mem[a]],
                                               f->rk[mem[a]]);
    }
    rs__hits_free(&hits);
}

static int fit_clusters(tjob *j, tres *r, tile_fit *f)
{
    size_t chunks = f->count / FIT_GRAIN + 1;
    fit_job fj = {j, r, f, rs__calloc_array(chunks, sizeof(uint64_t)), rs__calloc_array(chunks, sizeof(int))};
    int rc = fj.violations && fj.status ? 0 : RS_ENOMEM;
    if (rc == 0) rc = rs__parallel_for(j->wctx.params.threads, f->count, FIT_GRAIN, fit_range, &fj);
    for (size_t c = 0; rc == 0 && c < chunks; c++) {
        rc = fj.status[c];
        r->reach_violations += fj.violations[c];
    }
    free(fj.violations);
    free(fj.status);
    return rc;
}

/* The band: core points within the halo width of a neighbour's box, and every member of a border
 * cluster, with their normals and bandwidths; and its kd-tree. */
static int build_band(tjob *j, tres *r, tile_fit *f)
{
    run *R = j->R;
    size_t core = r->core;
    for (size_t i = 0; i < core; i++)
        f->band_of[i] = (uint32_t)adj_within(R, j->tile, r->adj, r->adj_count, &f->b->xyz[3 * i],
                                             rs__halo_width(f->rk[i], &j->R->ctx->params));
    for (size_t c = 0; c < f->count; c++)
        for (uint32_t m = f->starts[c]; f->border[c] && m < f->starts[c + 1]; m++) f->band_of[f->order[m]] = 1;
    size_t bn = 0;
    for (size_t i = 0; i < core; i++) bn += f->band_of[i];
    r->bxyz = rs__malloc_array(bn, 3 * sizeof(double));
    r->bnrm = rs__malloc_array(bn, 3 * sizeof(float));
    r->bh = rs__malloc_array(bn, sizeof(float));
    r->brk = rs__malloc_array(bn, sizeof(float));
    if (!r->bxyz || !r->bnrm || !r->bh || !r->brk) return RS_ENOMEM;
    for (size_t i = 0; i < core; i++) {
        if (!f->band_of[i]) {
            f->band_of[i] = UINT32_MAX;
            continue;
        }
        memcpy(&r->bxyz[3 * r->bn], &f->b->xyz[3 * i], 3 * sizeof(double));
        memcpy(&r->bnrm[3 * r->bn], &f->a->nrm[3 * i], 3 * sizeof(float));
        r->bh[r->bn] = f->a->h[i];
        r->brk[r->bn] = f->rk[i];
        f->band_of[i] = (uint32_t)r->bn++;
    }
    return 0;
}

/* Border cluster records (members in band indices, their modes, the tentative splat) and the final
 * splats of the other clusters, in cluster order. */
static int split_results(tjob *j, tres *r, tile_fit *f)
{
    run *R = j->R;
    size_t nb = 0, ni = 0;
    for (size_t c = 0; c < f->count; c++) nb += f->border[c];
    r->splats = rs__malloc_array(f->count - nb, sizeof *r->splats);
    r->border = rs__calloc_array(nb, sizeof *r->border);
    uint32_t *touch = rs__malloc_array(r->adj_count, sizeof *touch);
    if (!r->splats || !r->border || !touch) {
        free(touch);
        return RS_ENOMEM;
    }
    for (size_t c = 0; c < f->count; c++) {
        if (!f->border[c]) {
            r->splats[ni++] = f->splats[c];
            continue;
        }
        const uint32_t *mem = f->order + f->starts[c];
        uint32_t m = f->starts[c + 1] - f->starts[c];
        uint32_t tn = touch_list(R, r->adj, r->adj_count, f->rk, f->b->xyz, mem, m, touch);
        bclus *bc = &r->border[r->border_count];
        if (bclus_alloc(bc, m, tn) < 0) {
            free(touch);
            return RS_ENOMEM;
        }
        r->border_count++;
        memcpy(bc->touch, touch, tn * sizeof *touch);
        for (uint32_t a = 0; a < m; a++) {
            bc->tile[a] = j->tile;
            bc->bidx[a] = f->band_of[mem[a]];
            memcpy(&bc->mpos[3 * a], &f->a->mode_pos[3 * (size_t)mem[a]], 3 * sizeof(double));
            memcpy(&bc->mnrm[3 * a], &f->a->mode_nrm[3 * (size_t)mem[a]], 3 * sizeof(float));
        }
        bc->tentative = f->splats[c];
        bc->has_tentative = 1;
    }
    r->splat_count = ni;
    free(touch);
    return 0;
}

/* Clusters of the analysed tile: fit, classify, band, records. */
static int finish_tile(tjob *j, tres *r, const pbuf *b, const rs__analysis *a)
{
    const rs_params *p = &j->R->ctx->params;
    size_t core = r->core, count = 0;
    uint32_t *order = rs__malloc_array(core, sizeof *order), *starts = NULL;
    if (!order) return RS_ENOMEM;
    for (size_t i = 0; i < core; i++) order[i] = (uint32_t)i;
    int rc = rs__cluster(order, core, &starts, &count, a->mode_pos, a->mode_nrm, p);
    tile_fit f = {b, a, order, starts, count, NULL, NULL, NULL, NULL};
    if (rc == 0) {
        f.splats = rs__malloc_array(count, sizeof *f.splats);
        f.border = rs__calloc_array(count, 1);
        f.band_of = rs__malloc_array(core, sizeof *f.band_of);
        f.rk = rs__malloc_array(core, sizeof *f.rk);
        rc = f.splats && f.border && f.band_of && f.rk ? 0 : RS_ENOMEM;
    }
    if (rc == 0) knn_radii(f.rk, a, b->xyz);
    if (rc == 0) rc = fit_clusters(j, r, &f);
    if (rc == 0 && r->adj_count) rc = build_band(j, r, &f);
    if (rc == 0) rc = split_results(j, r, &f);
    free(f.splats);
    free(f.border);
    free(f.band_of);
    free(f.rk);
    free(order);
    free(starts);
    return rc;
}

/* Reorder b's core [0, core) and halo [core, n) each along a Morton curve (order.c): the stages'
 * neighbour reads then hit the cache whatever order the input came in. */
static int sort_tile(pbuf *b, size_t core, int with_normals)
{
    size_t n = b->n;
    uint32_t *perm = rs__malloc_array(n, sizeof *perm);
    double *xyz = rs__malloc_array(b->cap, 3 * sizeof *xyz);
    float *nrm = with_normals ? rs__malloc_array(b->cap, 3 * sizeof *nrm) : NULL;
    int rc = perm && xyz && (nrm || !with_normals) ? 0 : RS_ENOMEM;
    if (rc == 0) rc = rs__spatial_order(perm, b->xyz, 0, core);
    if (rc == 0) rc = rs__spatial_order(perm + core, b->xyz, core, n);
    for (size_t t = 0; rc == 0 && t < n; t++) {
        memcpy(&xyz[3 * t], &b->xyz[3 * (size_t)perm[t]], 3 * sizeof *xyz);
        if (nrm) memcpy(&nrm[3 * t], &b->nrm[3 * (size_t)perm[t]], 3 * sizeof *nrm);
    }
    if (rc == 0) {
        free(b->xyz), b->xyz = xyz, xyz = NULL;
        if (nrm) free(b->nrm), b->nrm = nrm, nrm = NULL;
    }
    free(perm);
    free(xyz);
    free(nrm);
    return rc;
}

/* Load, analyse and cluster tile j->tile into its result slot. */
static int process_tile(tjob *j, tres *r)
{
    run *R = j->R;
    pbuf b = {0};
    rs__analysis a;
    memset(&a, 0, sizeof a);
    double w = 0;
    int rc = load_tile(j, &b, &w, &r->adj, &r->adj_count);
    r->core = R->streams[2 * j->tile].points + R->streams[2 * j->tile + 1].points;
    r->halo = b.n - r->core;
    r->halo_width = w;
    if (rc == 0 && r->core) rc = sort_tile(&b, r->core, R->with_normals);
    if (rc == 0 && r->core) {
        rs_tile tile = {{b.xyz, R->with_normals ? b.nrm : NULL, b.n}, r->core};
        rc = rs__analyze(&j->wctx, &tile, &a, &r->times);
        double t0 = rs__now();
        if (rc == 0) rc = finish_tile(j, r, &b, &a);
        r->times.clustering += rs__now() - t0;
    }
    rs__analysis_free(&a);
    pbuf_free(&b);
    return rc;
}

static void tile_work(uv_work_t *req)
{
    tjob *j = req->data;
    tres *r = &j->R->res[j->tile];
    r->status = process_tile(j, r);
}

/* ---- commit: border merge and output, in tile order on the loop thread --------------------------- */
/* Move c into the pending list (c is zeroed); its members pin their bands. */
static int pending_push(run *R, bclus *c)
{
    if (rs__grow((void **)&R->pending, &R->pending_cap, R->pending_count + 1, sizeof *R->pending) < 0)
        return RS_ENOMEM;
    for (uint32_t a = 0; a < c->n; a++) R->res[c->tile[a]].refs++;
    c->seq = R->next_seq++;
    R->pending[R->pending_count++] = *c;
    memset(c, 0, sizeof *c);
    return 0;
}

static int has_tile(const uint32_t *v, uint32_t n, uint32_t t)
{
    for (uint32_t i = 0; i < n; i++)
        if (v[i] == t) return 1;
    return 0;
}

typedef struct support {       /* points for fitting a splat across tiles */
    pbuf p;
    float *h;
    size_t hcap;
    uint32_t *iota;
    size_t iota_cap;
} support;

static int support_add(support *s, const tres *r, uint32_t i)
{
    RS_TRY(pbuf_reserve(&s->p, s->p.n + 1, 1));
    RS_TRY(rs__grow((void **)&s->h, &s->hcap, s->p.n + 1, sizeof *s->h));
    memcpy(&s->p.xyz[3 * s->p.n], &r->bxyz[3 * (size_t)i], 3 * sizeof(double));
    memcpy(&s->p.nrm[3 * s->p.n], &r->bnrm[3 * (size_t)i], 3 * sizeof(float));
    s->h[s->p.n++] = r->bh[i];
    return 0;
}

/* The kd-tree of tile x's band, built on first use in a commit (NULL if the band is empty or memory
 * is short). */
static const rs__kdtree *band_kd(run *R, uint32_t x)
{
    tres *r = &R->res[x];
    if (!r->bkd && r->bn && rs__kd_build(&r->bkd, r->bxyz, r->bn) < 0) r->bkd = NULL;
    return r->bkd;
}

/* Splat of the members (tile[a], bidx[a]) fitted over the bands of their tiles: the members, then the
 * other band points within 1.5 times the fit radius of their centroid. */
static int fit_merged(run *R, support *s, const uint32_t *tile, const uint32_t *bidx, uint32_t m,
                      rs_splat *out)
{
    s->p.n = 0;
    RS_TRY(rs__grow((void **)&s->iota, &s->iota_cap, m, sizeof *s->iota));
    for (uint32_t a = 0; a < m; a++) {
        s->iota[a] = a;
        RS_TRY(support_add(s, &R->res[tile[a]], bidx[a]));
    }
    double c[3], rho;
    rs__splat_ball(c, &rho, s->p.xyz, s->h, s->iota, m);
    for (uint32_t a = 1; a < m; a++) {   /* tiles may disagree on the sign of the normals */
        float *n = &s->p.nrm[3 * a], *n0 = s->p.nrm;
        if (n[0] * n0[0] + n[1] * n0[1] + n[2] * n0[2] < 0) n[0] = -n[0], n[1] = -n[1], n[2] = -n[2];
    }
    for (uint32_t a = 0; a < m; a++) {
        if (has_tile(tile, a, tile[a])) continue;   /* each tile's band once */
        const tres *r = &R->res[tile[a]];
        const rs__kdtree *bkd = band_kd(R, tile[a]);
        if (!bkd) continue;   /* out of memory: fit over the members alone */
        RS_TRY(rs__kd_radius(bkd, c, 1.5 * rho, &R->hits));
        for (size_t q = 0; q < R->hits.count; q++) {
            int member = 0;
            for (uint32_t b = 0; b < m && !member; b++) member = tile[b] == tile[a] && bidx[b] == R->hits.idx[q];
            if (!member) RS_TRY(support_add(s, r, R->hits.idx[q]));
        }
    }
    rs__kdtree *kd = NULL;
    rs__hits hits = {0};
    int rc = rs__kd_build(&kd, s->p.xyz, s->p.n);
    if (rc == 0) rc = rs__splat_fit(out, kd, s->p.xyz, s->p.nrm, s->h, s->iota, m, &R->ctx->params, &hits);
    rs__hits_free(&hits);
    rs__kd_free(kd);
    R->dg.merged_clusters++;
    return rc;
}

/* Uncommitted tiles (> t) that member (tile, bidx) touches, merged into the ascending set v[0..*n). */
static void add_touches(const run *R, uint32_t t, uint32_t tile, uint32_t bidx, uint32_t *v, uint32_t *n)
{
    const tres *r = &R->res[tile];
    const double *p = &r->bxyz[3 * (size_t)bidx];
    for (size_t i = 0; i < r->adj_count; i++) {
        uint32_t nb = r->adj[i];
        if (nb <= t || has_tile(v, *n, nb) || rs__box_dist(rs__grid_box(&R->grid, nb), p) > r->brk[bidx]) continue;
        uint32_t k = (*n)++;
        while (k > 0 && v[k - 1] > nb) v[k] = v[k - 1], k--;
        v[k] = nb;
    }
}

typedef struct group {         /* the border clusters re-split at one commit */
    bclus *src;
    size_t count, cap;
    double *pos;
    float *nrm;
    uint32_t *tile, *bidx, *origin, *order, *touch;
    size_t n;
} group;

static void group_free(group *g)
{
    for (size_t i = 0; i < g->count; i++) bclus_free(&g->src[i]);
    free(g->src);
    free(g->pos);
    free(g->nrm);
    free(g->tile);
    free(g->bidx);
    free(g->origin);
    free(g->order);
    free(g->touch);
    memset(g, 0, sizeof *g);
}

/* Sum of v[3 * (b..e)] into out. */
static void sum3(double out[3], const double *pv, const float *fv, size_t b, size_t e)
{
    out[0] = out[1] = out[2] = 0;
    for (size_t i = b; i < e; i++)
        for (int d = 0; d < 3; d++) out[d] += pv ? pv[3 * i + d] : (double)fv[3 * i + d];
}

/* Without input normals each tile orients its normals on its own, so two tiles may disagree in sign
 * and the union of their modes would look like a fold to the split criterion. Flip whole source
 * clusters to agree with the nearest (by mode centroid) earlier one, like the orientation of the
 * normals themselves along the kNN graph. O(count^2) on the clusters of one commit. */
static int orient_group(group *g)
{
    double *ctr = rs__malloc_array(g->count, 3 * sizeof(double));
    double *mn = rs__malloc_array(g->count, 3 * sizeof(double));
    if (!ctr || !mn) {
        free(ctr);
        free(mn);
        return RS_ENOMEM;
    }
    for (size_t i = 0, k = 0; i < g->count; k += g->src[i++].n) {
        sum3(&ctr[3 * i], g->pos, NULL, k, k + g->src[i].n);
        sum3(&mn[3 * i], NULL, g->nrm, k, k + g->src[i].n);
        for (int d = 0; d < 3; d++) ctr[3 * i + d] /= g->src[i].n;
        size_t best = i;
        double bd = INFINITY;
        for (size_t j = 0; j < i; j++) {
            double d2 = 0;
            for (int d = 0; d < 3; d++) d2 += (ctr[3 * i + d] - ctr[3 * j + d]) * (ctr[3 * i + d] - ctr[3 * j + d]);
            if (d2 < bd) bd = d2, best = j;
        }
        if (best == i || mn[3 * i] * mn[3 * best] + mn[3 * i + 1] * mn[3 * best + 1] + mn[3 * i + 2] * mn[3 * best + 2] >= 0)
            continue;
        for (int d = 0; d < 3; d++) mn[3 * i + d] = -mn[3 * i + d];
        for (size_t a = 3 * k; a < 3 * (k + g->src[i].n); a++) g->nrm[a] = -g->nrm[a];
    }
    free(ctr);
    free(mn);
    return 0;
}

/* Flatten the group's clusters into mode arrays for rs__cluster. */
static int group_flatten(const run *R, group *g)
{
    size_t touch_cap = 0;
    for (size_t i = 0; i < g->count; i++) g->n += g->src[i].n;
    g->pos = rs__malloc_array(g->n, 3 * sizeof(double));
    g->nrm = rs__malloc_array(g->n, 3 * sizeof(float));
    g->tile = rs__malloc_array(g->n, sizeof(uint32_t));
    g->bidx = rs__malloc_array(g->n, sizeof(uint32_t));
    g->origin = rs__malloc_array(g->n, sizeof(uint32_t));
    g->order = rs__malloc_array(g->n, sizeof(uint32_t));
    if (!g->pos || !g->nrm || !g->tile || !g->bidx || !g->origin || !g->order) return RS_ENOMEM;
    size_t k = 0;
    for (size_t i = 0; i < g->count; i++) {
        const bclus *c = &g->src[i];
        memcpy(&g->pos[3 * k], c->mpos, 3 * sizeof(double) * c->n);
        memcpy(&g->nrm[3 * k], c->mnrm, 3 * sizeof(float) * c->n);
        memcpy(&g->tile[k], c->tile, sizeof(uint32_t) * c->n);
        memcpy(&g->bidx[k], c->bidx, sizeof(uint32_t) * c->n);
        for (uint32_t a = 0; a < c->n; a++, k++) g->origin[k] = (uint32_t)i, g->order[k] = (uint32_t)k;
        for (uint32_t a = 0; a < c->n; a++) touch_cap += R->res[c->tile[a]].adj_count;
    }
    g->touch = rs__malloc_array(RS_MIN(touch_cap, R->grid.tile_count), sizeof(uint32_t));
    if (!g->touch) return RS_ENOMEM;
    return R->with_normals ? 0 : orient_group(g);
}

/* One cluster of the re-split: final (written to *out) if it touches no uncommitted tile, else
 * pending again. Unchanged clusters keep the splat fitted in their tile. */
static int settle_cluster(run *R, uint32_t t, group *g, const uint32_t *mem, uint32_t m, support *s,
                          rs_splat *out, int *final)
{
    uint32_t o = g->origin[mem[0]], tn = 0;
    int same = m == g->src[o].n;
    for (uint32_t a = 0; a < m; a++) {
        same = same && g->origin[mem[a]] == o;
        add_touches(R, t, g->tile[mem[a]], g->bidx[mem[a]], g->touch, &tn);
    }
    const bclus *src = &g->src[o];
    uint32_t *mt = rs__malloc_array(m, sizeof *mt), *mb = rs__malloc_array(m, sizeof *mb);
    int rc = mt && mb ? 0 : RS_ENOMEM;
    for (uint32_t a = 0; rc == 0 && a < m; a++) mt[a] = g->tile[mem[a]], mb[a] = g->bidx[mem[a]];
    *final = tn == 0;
    if (rc == 0 && tn == 0) {
        if (same && src->has_tentative) *out = src->tentative;
        else rc = fit_merged(R, s, mt, mb, m, out);
    } else if (rc == 0) {
        bclus c;
        rc = bclus_alloc(&c, m, tn);
        if (rc == 0) {
            memcpy(c.tile, mt, m * sizeof *mt);
            memcpy(c.bidx, mb, m * sizeof *mb);
            memcpy(c.touch, g->touch, tn * sizeof *c.touch);
            for (uint32_t a = 0; a < m; a++) {
                memcpy(&c.mpos[3 * a], &g->pos[3 * (size_t)mem[a]], 3 * sizeof(double));
                memcpy(&c.mnrm[3 * a], &g->nrm[3 * (size_t)mem[a]], 3 * sizeof(float));
            }
            c.tentative = src->tentative;
            c.has_tentative = same && src->has_tentative;
            rc = pending_push(R, &c);
            if (rc < 0) bclus_free(&c);
        }
    }
    free(mt);
    free(mb);
    return rc;
}

/* Re-split the group with the core's splitting criteria; write the clusters that are final. */
static int resplit_group(run *R, uint32_t t, group *g)
{
    uint32_t *starts = NULL;
    size_t count = 0, nout = 0;
    support s;
    memset(&s, 0, sizeof s);
    RS_TRY(group_flatten(R, g));
    RS_TRY(rs__cluster(g->order, g->n, &starts, &count, g->pos, g->nrm, &R->ctx->params));
    rs_splat *out = rs__malloc_array(count, sizeof *out);
    int rc = out ? 0 : RS_ENOMEM;
    for (size_t c = 0; rc == 0 && c < count; c++) {
        int final = 0;
        rc = settle_cluster(R, t, g, g->order + starts[c], starts[c + 1] - starts[c], &s, &out[nout], &final);
        nout += (size_t)final;
    }
    if (rc == 0 && nout && R->w) rc = rs_writer_splats(R->w, out, nout);
    R->st.splats_out += nout;
    free(out);
    free(starts);
    pbuf_free(&s.p);
    free(s.h);
    free(s.iota);
    return rc;
}

/* Move the pending clusters that touch t, and t's border clusters that touch a committed tile, into
 * the group; t's other border clusters become pending. */
static int gather_group(run *R, uint32_t t, group *g)
{
    tres *r = &R->res[t];
    size_t keep = 0, i = 0;
    int rc = 0;
    for (; i < R->pending_count; i++) {
        bclus *c = &R->pending[i];
        if (!has_tile(c->touch, c->touch_n, t)) {
            R->pending[keep++] = *c;
            continue;
        }
        if ((rc = rs__grow((void **)&g->src, &g->cap, g->count + 1, sizeof *g->src)) < 0) break;
        for (uint32_t a = 0; a < c->n; a++) R->res[c->tile[a]].refs--;
        g->src[g->count++] = *c;
    }
    for (; i < R->pending_count; i++) R->pending[keep++] = R->pending[i];   /* after a failure */
    R->pending_count = keep;
    RS_TRY(rc);
    for (size_t b = 0; b < r->border_count; b++) {
        bclus *c = &r->border[b];
        if (c->touch_n && c->touch[0] < t) {
            RS_TRY(rs__grow((void **)&g->src, &g->cap, g->count + 1, sizeof *g->src));
            g->src[g->count++] = *c;
            memset(c, 0, sizeof *c);
        } else {
            RS_TRY(pending_push(R, c));
        }
    }
    return 0;
}

/* After t's commit its band only serves the borders with uncommitted tiles: keep the members of
 * pending clusters and the points within the halo width of an uncommitted neighbour's box. */
static int shrink_band(run *R, uint32_t t)
{
    tres *r = &R->res[t];
    if (!r->bxyz) return 0;
    uint32_t *map = rs__calloc_array(r->bn, sizeof *map);
    if (!map) return RS_ENOMEM;
    for (size_t c = 0; c < R->pending_count; c++)
        for (uint32_t a = 0; a < R->pending[c].n; a++)
            if (R->pending[c].tile[a] == t) map[R->pending[c].bidx[a]] = 1;
    size_t k = 0;
    for (size_t i = 0; i < r->bn; i++) {
        for (size_t e = 0; !map[i] && e < r->adj_count; e++)
            map[i] = r->adj[e] > t && rs__box_dist(rs__grid_box(&R->grid, r->adj[e]), &r->bxyz[3 * i]) <=
                                          rs__halo_width(r->brk[i], &R->ctx->params);
        if (!map[i]) {
            map[i] = UINT32_MAX;
            continue;
        }
        memmove(&r->bxyz[3 * k], &r->bxyz[3 * i], 3 * sizeof(double));
        memmove(&r->bnrm[3 * k], &r->bnrm[3 * i], 3 * sizeof(float));
        r->bh[k] = r->bh[i], r->brk[k] = r->brk[i];
        map[i] = (uint32_t)k++;
    }
    for (size_t c = 0; c < R->pending_count; c++)
        for (uint32_t a = 0; a < R->pending[c].n; a++)
            if (R->pending[c].tile[a] == t) R->pending[c].bidx[a] = map[R->pending[c].bidx[a]];
    free(map);
    rs__kd_free(r->bkd);
    r->bkd = NULL;
    r->bn = k;
    if (k == 0) return 0;
    double *x = rs__realloc_array(r->bxyz, k, 3 * sizeof(double));
    float *n = rs__realloc_array(r->bnrm, k, 3 * sizeof(float));
    float *h = rs__realloc_array(r->bh, k, sizeof(float)), *q = rs__realloc_array(r->brk, k, sizeof(float));
    if (x) r->bxyz = x;
    if (n) r->bnrm = n;
    if (h) r->bh = h;
    if (q) r->brk = q;
    return 0;
}

/* Free the bands no open border needs any more: those of committed tiles holding no member of a
 * pending cluster. (A tile's border clusters stay pending until every neighbour they touch has
 * committed, so a neighbour still finds the band for its orientation vote.) */
static void sweep_bands(run *R)
{
    for (size_t x = R->band_lo; x < R->next_commit; x++) {
        tres *r = &R->res[x];
        if (!r->bxyz && !r->adj) {
            if (x == R->band_lo) R->band_lo++;
            continue;
        }
        if (r->refs) continue;
        tres_free_band(r);
        free(r->adj);
        r->adj = NULL, r->adj_count = 0;
    }
}

/* Turn a splat over: the normal flips, the curvatures change sign (and so their order). */
static void flip_splat(rs_splat *s)
{
    float k1 = s->k1;
    for (int d = 0; d < 3; d++) s->normal[d] = -s->normal[d];
    s->k1 = -s->k2, s->k2 = -k1;
}

/* Without input normals each tile orients its own (from its extreme point), so neighbouring tiles
 * may disagree in sign. Before its commit, tile t votes with its band against the bands of its
 * committed neighbours (nearest point within twice the kNN radius) and is turned over as a whole if
 * they disagree: the orientation of tile 0 spreads over every connected run of tiles, as the core's
 * own orientation spreads along the kNN graph of one tile. A band of more than VOTE_POINTS points
 * votes with every stride-th (a dense tile's band ran a second of nearest-point queries on the loop
 * thread, which holds up the commits). */
#define VOTE_POINTS 8192
static void orient_tile(run *R, uint32_t t)
{
    tres *r = &R->res[t];
    double vote = 0;
    size_t stride = RS_MAX((size_t)1, r->bn / VOTE_POINTS);
    for (size_t i = 0; i < r->adj_count; i++) {
        const tres *o = &R->res[r->adj[i]];
        const rs__kdtree *bkd = r->adj[i] < t && o->bxyz ? band_kd(R, r->adj[i]) : NULL;
        if (!bkd) continue;
        const rs__box *box = rs__grid_box(&R->grid, r->adj[i]);
        for (size_t p = 0; p < r->bn; p += stride) {
            const double *x = &r->bxyz[3 * p];
            double lim = 2.0 * r->brk[p], d2;
            uint32_t q;
            if (rs__box_dist(box, x) > lim || !rs__kd_knn(bkd, x, 1, &q, &d2) || d2 > lim * lim) continue;
            const float *a = &r->bnrm[3 * p], *b = &o->bnrm[3 * (size_t)q];
            vote += a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        }
    }
    if (vote >= 0) return;
    for (size_t i = 0; i < r->splat_count; i++) flip_splat(&r->splats[i]);
    for (size_t i = 0; i < 3 * r->bn; i++) r->bnrm[i] = -r->bnrm[i];
    for (size_t c = 0; c < r->border_count; c++) {
        bclus *b = &r->border[c];
        for (size_t i = 0; i < 3 * (size_t)b->n; i++) b->mnrm[i] = -b->mnrm[i];
        flip_splat(&b->tentative);
    }
}

/* ---- parked bands ------------------------------------------------------------------------------
 * A committed tile's band waits for the commits of its uncommitted neighbours, which in depth-first
 * order may be far off: the open front is a cut through the cloud and grows with it. Bands that no
 * commit within PARK_AHEAD needs wait in the tile file instead (zstd, written by the loop thread),
 * and come back when a commit may read them. Parking moves bytes only, so the output is the same. */
#define PARK_AHEAD 2               /* bands a commit this near may read stay in memory */
#define PARK_MIN 64                /* smaller bands are not worth a write */
#define BAND_POINT_BYTES (3 * sizeof(double) + 5 * sizeof(float))

/* Fail the run for a parking read or write that returned rc < 0 (the message names the tile file). */
static int park_fail(run *R, int rc, int writing)
{
    return run_fail(R, rc, rc == RS_ENOMEM ? "out of memory"
                           : writing       ? "cannot write the temporary tile file"
                                           : "cannot read back the temporary tile file");
}

/* Room for bytes in R's parking buffer. */
static int park_reserve(run *R, size_t bytes)
{
    return rs__grow((void **)&R->park_buf, &R->park_cap, bytes, 1);
}

/* Write the band of committed tile x to the tile file (once: a band does not change after its
 * tile's commit) and free its arrays. */
static int band_park(run *R, uint32_t x)
{
    tres *r = &R->res[x];
    size_t n = r->bn;
    if (!r->bstored) {
        RS_TRY(park_reserve(R, n * BAND_POINT_BYTES));
        unsigned char *m = R->park_buf;
        memcpy(m, r->bxyz, n * 3 * sizeof(double)), m += n * 3 * sizeof(double);
        memcpy(m, r->bnrm, n * 3 * sizeof(float)), m += n * 3 * sizeof(float);
        memcpy(m, r->bh, n * sizeof(float)), m += n * sizeof(float);
        memcpy(m, r->brk, n * sizeof(float));
        int rc = rs__spill_put(R->tiles_spill, &R->bcoder, R->park_buf, n * BAND_POINT_BYTES, &r->bpark);
        if (rc < 0) return park_fail(R, rc, 1);
        r->bstored = 1;
    }
    rs__kd_free(r->bkd);
    free(r->bxyz), free(r->bnrm), free(r->bh), free(r->brk);
    r->bkd = NULL, r->bxyz = NULL, r->bnrm = NULL, r->bh = NULL, r->brk = NULL, r->bparked = 1;
    R->dg.parked_bands++;
    return 0;
}

/* Bring the band of tile x back into memory if it is parked. */
static int band_load(run *R, uint32_t x)
{
    tres *r = &R->res[x];
    if (!r->bparked) return 0;
    size_t n = r->bn;
    RS_TRY(park_reserve(R, n * BAND_POINT_BYTES));
    int rc = rs__spill_get(R->tiles_spill, &R->bcoder, &r->bpark, R->park_buf);
    if (rc < 0) return park_fail(R, rc, 0);
    r->bxyz = rs__malloc_array(n, 3 * sizeof(double));
    r->bnrm = rs__malloc_array(n, 3 * sizeof(float));
    r->bh = rs__malloc_array(n, sizeof(float));
    r->brk = rs__malloc_array(n, sizeof(float));
    if (!r->bxyz || !r->bnrm || !r->bh || !r->brk) return RS_ENOMEM;   /* tres_free_band frees */
    const unsigned char *m = R->park_buf;
    memcpy(r->bxyz, m, n * 3 * sizeof(double)), m += n * 3 * sizeof(double);
    memcpy(r->bnrm, m, n * 3 * sizeof(float)), m += n * 3 * sizeof(float);
    memcpy(r->bh, m, n * sizeof(float)), m += n * sizeof(float);
    memcpy(r->brk, m, n * sizeof(float));
    r->bparked = 0;
    return 0;
}

static int load_parcels(run *R, uint32_t t);

/* Every band commit t may read: its committed neighbours' (orientation vote) and those of the member
 * tiles of the pending clusters that touch t (re-split, touches, fits). */
static int load_commit_bands(run *R, uint32_t t)
{
    RS_TRY(load_parcels(R, t));
    const tres *r = &R->res[t];
    for (size_t i = 0; i < r->adj_count && r->adj[i] < t; i++) RS_TRY(band_load(R, r->adj[i]));
    for (size_t c = 0; c < R->pending_count; c++) {
        const bclus *b = &R->pending[c];
        if (!has_tile(b->touch, b->touch_n, t)) continue;
        for (uint32_t a = 0; a < b->n; a++) RS_TRY(band_load(R, b->tile[a]));
    }
    return 0;
}

/* After a commit: park the bands whose nearest uncommitted neighbour is more than PARK_AHEAD commits
 * away and that no pending cluster gathered within PARK_AHEAD has members in. */
static int park_far_bands(run *R)
{
    size_t limit = R->next_commit + PARK_AHEAD;
    for (size_t c = 0; c < R->pending_count; c++) {
        const bclus *b = &R->pending[c];
        if (b->touch_n && b->touch[0] <= limit)
            for (uint32_t a = 0; a < b->n; a++) R->res[b->tile[a]].near_stamp = R->next_commit;
    }
    for (size_t x = R->band_lo; x < R->next_commit; x++) {
        const tres *r = &R->res[x];
        if (!r->bxyz || r->bn < PARK_MIN || r->near_stamp == R->next_commit) continue;
        size_t need = SIZE_MAX;
        for (size_t i = 0; i < r->adj_count && need == SIZE_MAX; i++)
            if (r->adj[i] >= R->next_commit) need = r->adj[i];
        if (need == SIZE_MAX || need > limit) RS_TRY(band_park(R, (uint32_t)x));
    }
    return 0;
}

/* Pending clusters wait the same way: those whose first touched tile (the commit that gathers them)
 * is more than PARK_AHEAD commits away go to the tile file in one parcel per destination tile and
 * per commit, out of the pending list, and come back at that tile's commit. Their members keep
 * pinning their bands. The pending list stays in entry order (seq), so the re-split sees the same
 * order as without parking. */
typedef struct park_head {     /* a parked cluster in a parcel, followed by its member block */
    uint32_t n, touch_n;
    int has_tentative;
    uint64_t seq;
    rs_splat tentative;
} park_head;

/* Bytes of the member block of c (bclus_alloc's layout). */
static size_t bclus_block_bytes(const bclus *c)
{
    return (size_t)c->n * (3 * sizeof(double) + 3 * sizeof(float) + 2 * sizeof(uint32_t)) +
           (size_t)c->touch_n * sizeof(uint32_t);
}

/* Write the pending clusters [b, e) of ids (indices into R->pending, all with first touch dest) as
 * one parcel of tile dest. */
static int parcel_write(run *R, const uint32_t *ids, size_t b, size_t e, uint32_t dest)
{
    size_t bytes = 0;
    for (size_t i = b; i < e; i++) bytes += sizeof(park_head) + bclus_block_bytes(&R->pending[ids[i]]);
    RS_TRY(park_reserve(R, bytes));
    unsigned char *m = R->park_buf;
    for (size_t i = b; i < e; i++) {
        const bclus *c = &R->pending[ids[i]];
        park_head h;
        memset(&h, 0, sizeof h);
        h.n = c->n, h.touch_n = c->touch_n, h.has_tentative = c->has_tentative, h.seq = c->seq;
        h.tentative = c->tentative;
        memcpy(m, &h, sizeof h), m += sizeof h;
        memcpy(m, c->mpos, bclus_block_bytes(c)), m += bclus_block_bytes(c);
    }
    tres *r = &R->res[dest];
    RS_TRY(rs__grow((void **)&r->parcels, &r->parcel_cap, r->parcel_count + 1, sizeof *r->parcels));
    int rc = rs__spill_put(R->tiles_spill, &R->bcoder, R->park_buf, bytes, &r->parcels[r->parcel_count]);
    if (rc < 0) return park_fail(R, rc, 1);
    r->parcel_count++;
    R->dg.parked_clusters += e - b;
    return 0;
}

typedef struct far_id {        /* a pending cluster to park: its index and destination tile */
    uint32_t dest, id;
} far_id;

static int cmp_far(const void *a, const void *b)
{
    const far_id *x = a, *y = b;
    if (x->dest != y->dest) return x->dest < y->dest ? -1 : 1;
    return (x->id > y->id) - (x->id < y->id);
}

#define PARCEL_MAX ((size_t)1 << 22)   /* bytes of one parcel, at most about (the parking buffer) */

/* After a commit: park the pending clusters that wait for a tile more than PARK_AHEAD commits away,
 * grouped by that tile in seq order (pending indices ascend with seq), PARCEL_MAX bytes a parcel. */
static int park_far_clusters(run *R)
{
    size_t far = 0, limit = R->next_commit + PARK_AHEAD;
    for (size_t i = 0; i < R->pending_count; i++) far += R->pending[i].touch_n && R->pending[i].touch[0] > limit;
    if (far < PARK_MIN) return 0;
    far_id *f = rs__malloc_array(far, sizeof *f);
    uint32_t *ids = rs__malloc_array(far, sizeof *ids);
    int rc = f && ids ? 0 : RS_ENOMEM;
    size_t k = 0;
    for (size_t i = 0; rc == 0 && i < R->pending_count; i++)
        if (R->pending[i].touch_n && R->pending[i].touch[0] > limit) f[k].dest = R->pending[i].touch[0], f[k++].id = (uint32_t)i;
    if (rc == 0) qsort(f, far, sizeof *f, cmp_far);
    for (size_t i = 0; rc == 0 && i < far; i++) ids[i] = f[i].id;
    for (size_t b = 0, e; rc == 0 && b < far; b = e) {
        size_t bytes = sizeof(park_head) + bclus_block_bytes(&R->pending[ids[b]]);
        for (e = b + 1; e < far && f[e].dest == f[b].dest && bytes < PARCEL_MAX; e++)
            bytes += sizeof(park_head) + bclus_block_bytes(&R->pending[ids[e]]);
        rc = parcel_write(R, ids, b, e, f[b].dest);
    }
    if (rc == 0) {   /* out of the list, order kept */
        for (size_t i = 0; i < far; i++) {
            bclus_free(&R->pending[ids[i]]);
            R->pending[ids[i]].n = UINT32_MAX;
        }
        size_t keep = 0;
        for (size_t i = 0; i < R->pending_count; i++)
            if (R->pending[i].n != UINT32_MAX) R->pending[keep++] = R->pending[i];
        R->pending_count = keep;
    }
    free(f);
    free(ids);
    return rc;
}

static int cmp_seq(const void *a, const void *b)
{
    uint64_t x = ((const bclus *)a)->seq, y = ((const bclus *)b)->seq;
    return (x > y) - (x < y);
}

/* Bring back the clusters parked for tile t, into the pending list in seq order. */
static int load_parcels(run *R, uint32_t t)
{
    tres *r = &R->res[t];
    for (size_t p = 0; p < r->parcel_count; p++) {
        const rs__chunk *ch = &r->parcels[p];
        RS_TRY(park_reserve(R, ch->count));
        int rc = rs__spill_get(R->tiles_spill, &R->bcoder, ch, R->park_buf);
        if (rc < 0) return park_fail(R, rc, 0);
        for (const unsigned char *m = R->park_buf, *end = m + ch->count; m < end;) {
            park_head h;
            if ((size_t)(end - m) < sizeof h) return park_fail(R, RS_EFORMAT, 0);
            memcpy(&h, m, sizeof h), m += sizeof h;
            bclus probe = {.n = h.n, .touch_n = h.touch_n};
            if (h.n == 0 || (size_t)(end - m) < bclus_block_bytes(&probe)) return park_fail(R, RS_EFORMAT, 0);
            RS_TRY(rs__grow((void **)&R->pending, &R->pending_cap, R->pending_count + 1, sizeof *R->pending));
            bclus *c = &R->pending[R->pending_count];
            RS_TRY(bclus_alloc(c, h.n, h.touch_n));
            memcpy(c->mpos, m, bclus_block_bytes(c)), m += bclus_block_bytes(c);
            c->has_tentative = h.has_tentative, c->seq = h.seq, c->tentative = h.tentative;
            R->pending_count++;
        }
    }
    if (r->parcel_count) qsort(R->pending, R->pending_count, sizeof *R->pending, cmp_seq);
    free(r->parcels);
    r->parcels = NULL, r->parcel_count = r->parcel_cap = 0;
    return 0;
}
/* Commit tile t: its final splats, then the border merge with the committed neighbours. */
static int commit_tile(run *R, uint32_t t)
{
    tres *r = &R->res[t];
    group g;
    memset(&g, 0, sizeof g);
    int rc = load_commit_bands(R, t);
    if (rc == 0 && !R->with_normals) orient_tile(R, t);
    if (rc == 0 && r->splat_count && R->w) rc = rs_writer_splats(R->w, r->splats, r->splat_count);
    R->st.splats_out += r->splat_count;
    free(r->splats);
    r->splats = NULL;
    if (rc == 0) rc = gather_group(R, t, &g);
    for (size_t i = 0; i < r->border_count; i++) bclus_free(&r->border[i]);   /* moved ones are zeroed */
    free(r->border);
    r->border = NULL, r->border_count = 0;
    if (rc == 0 && g.count) rc = resplit_group(R, t, &g);
    group_free(&g);
    R->next_commit = t + 1;
    if (rc == 0) rc = shrink_band(R, t);
    sweep_bands(R);
    if (rc == 0) rc = park_far_bands(R);
    if (rc == 0) rc = park_far_clusters(R);
    uint64_t open = 0;
    for (size_t x = R->band_lo; x < R->next_commit; x++) {   /* kd-trees of bands only per commit */
        rs__kd_free(R->res[x].bkd);
        R->res[x].bkd = NULL;
        open += R->res[x].bxyz ? R->res[x].bn : 0;
    }
    R->dg.max_band_points = RS_MAX(R->dg.max_band_points, open);
    return rc;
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
            run_fail(R, r->status, "tile failed");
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
        int rc = commit_tile(R, t);
        if (rc < 0) run_fail(R, rc, rc == RS_ENOMEM ? "out of memory" : rs_writer_error(R->w));
        progress(R, 0);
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
        run_fail(R, r->status, msg);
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
        if (uv_queue_work(&R->loop, &j->req, tile_work, tile_done) < 0) {
            j->busy = 0, R->jobs_busy--;
            run_fail(R, RS_EIO, "cannot queue work on the libuv thread pool");
        }
    }
}

/* Pass 3: every tile through the core on the thread pool, committed in order. */
static int run_tiles(run *R)
{
    size_t tiles = R->grid.tile_count;
    R->res = rs__calloc_array(tiles, sizeof *R->res);
    R->jobs = rs__calloc_array(R->threads, sizeof *R->jobs);
    if (!R->res || !R->jobs) return run_fail(R, RS_ENOMEM, "out of memory");
    /* Every tile may use every thread: when fewer tiles than slots remain (the last ones, or a small
     * input), the running tile still keeps all cores busy; the oversubscription otherwise is at most
     * TILE_SLOTS threads a core. */
    R->tile_threads = RS_MAX(1u, R->ctx->params.threads);
    for (unsigned i = 0; i < R->threads; i++) {
        tjob *j = &R->jobs[i];
        j->R = R;
        j->wctx = *R->ctx;
        j->wctx.params.threads = R->tile_threads;
        j->wctx.cancel = R->o.cancel;
        j->tmp_xyz = rs__malloc_array(RS__CHUNK_MAX, 3 * sizeof(double));
        j->tmp_nrm = rs__malloc_array(RS__CHUNK_MAX, 3 * sizeof(float));
        if (!j->tmp_xyz || !j->tmp_nrm) return run_fail(R, RS_ENOMEM, "out of memory");
    }
    progress(R, 1);
    for (;;) {
        schedule(R);
        if (R->jobs_busy == 0 && (R->status < 0 || R->next_commit == tiles)) break;
        uv_run(&R->loop, UV_RUN_ONCE);
    }
    progress(R, 1);
    for (unsigned i = 0; i < R->threads; i++) R->dg.halo_narrowed += R->jobs[i].narrowed;
    if (R->status == 0 && R->pending_count) return run_fail(R, RS_EIO, "internal: open border clusters left");
    return R->status;
}

/* ---- setup and teardown ------------------------------------------------------------------------ */
/* Check the options and derive the tile size; messages name the offending option. */
static int plan_run(run *R)
{
    const rs_params *p = &R->ctx->params;
    char msg[256];
    if (R->o.zstd_level < -50 || R->o.zstd_level > 22)
        return run_fail(R, RS_EPARAM, "zstd level must be in -50..22");
    double tp = budget_tile_points(R->o.memory_bytes, p);
    if (tp == 0) {
        snprintf(msg, sizeof msg, "memory budget of %llu bytes is below the minimum of %llu bytes",
                 (unsigned long long)R->o.memory_bytes, (unsigned long long)rs_estimate_memory(R->ctx));
        return run_fail(R, RS_EBUDGET, msg);
    }
    if (R->o.tile_points != 0 && !(R->o.tile_points >= 64)) return run_fail(R, RS_EPARAM, "tile points must be at least 64");
    if (R->o.tile_points > tp) {
        snprintf(msg, sizeof msg, "tiles of %.0f points do not fit the memory budget (at most %.0f)",
                 R->o.tile_points, tp);
        return run_fail(R, RS_EBUDGET, msg);
    }
    R->tile_points = R->o.tile_points > 0 ? R->o.tile_points : tp;
    R->threads = RS_MIN(TILE_SLOTS, RS_MAX(1u, p->threads));
    return 0;
}

/* The event loop, the cancel timer and the temporary directory. */
static int open_run(run *R)
{
    char msg[4200];
    if (uv_loop_init(&R->loop) < 0) return run_fail(R, RS_ENOMEM, "cannot create an event loop");
    R->loop_ok = 1;
    uv_timer_init(&R->loop, &R->timer);
    R->timer.data = R;
    R->timer_ok = 1;
    if (R->o.cancel) uv_timer_start(&R->timer, on_timer, CANCEL_POLL_MS, CANCEL_POLL_MS);
    const char *base = R->o.tmp_dir ? R->o.tmp_dir : getenv("TMPDIR");
    if (!base || !*base) base = "/tmp";
    char tpl[4096];
    if ((size_t)snprintf(tpl, sizeof tpl, "%s/resplat-XXXXXX", base) >= sizeof tpl)
        return run_fail(R, RS_EPARAM, "temporary directory path too long");
    uv_fs_t req;
    int rc = uv_fs_mkdtemp(&R->loop, &req, tpl, NULL);
    if (rc == 0) snprintf(R->tmp_dir, sizeof R->tmp_dir, "%s", req.path);
    uv_fs_req_cleanup(&req);
    if (rc < 0) {
        snprintf(msg, sizeof msg, "%s: cannot create a temporary directory: %s", base, uv_strerror(rc));
        return run_fail(R, RS_EIO, msg);
    }
    R->tmp_ok = 1;
    if (rs__sample_init(&R->sample, SAMPLE_CAP) < 0) return run_fail(R, RS_ENOMEM, "out of memory");
    return 0;
}

static void close_run(run *R)
{
    rs_writer_abort(R->w);
    R->w = NULL;
    for (size_t t = 0; R->res && t < R->grid.tile_count; t++) tres_free(&R->res[t]);
    free(R->res);
    for (size_t i = 0; i < R->pending_count; i++) bclus_free(&R->pending[i]);
    free(R->pending);
    for (unsigned i = 0; R->jobs && i < R->threads; i++) {
        rs__coder_free(&R->jobs[i].coder);
        free(R->jobs[i].tmp_xyz);
        free(R->jobs[i].tmp_nrm);
    }
    free(R->jobs);
    for (size_t s = 0; R->streams && s < 2 * R->grid.tile_count; s++) pstream_free(&R->streams[s]);
    free(R->streams);
    pstream_free(&R->spool_stream);
    free_slot_buffers(R);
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
    if (rc < 0) return run_fail(R, rc, err);
    RS_TRY(spool_input(R, in_path));
    if (R->points) RS_TRY(bin_points(R));
    R->st.partition_seconds = rs__now() - t0;
    if (R->points) RS_TRY(run_tiles(R));
    rs_writer *w = R->w;
    R->w = NULL;
    rc = rs_writer_finish(w, err, sizeof err);
    if (rc < 0) return run_fail(R, rc, err);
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
    if (rc == 0 && cancelled(R)) rc = RS_EINTERRUPTED;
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
