/* stream_part.c - the partition pass of a streaming run: spool the input once, then bin it into
 * the tile streams (zstd chunks written by compress jobs on the thread pool). */
#include <stdio.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "stream/stream_run.h"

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
        rs__run_fail(R, s->status < 0 ? s->status : RS_EIO, "cannot write the temporary spill file");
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
    if (R->status < 0 || rs__run_cancelled(R)) return R->status;
    fslot *s = NULL;
    for (unsigned i = 0; i < FLUSH_SLOTS && !s; i++)
        if (!R->slots[i].busy) s = &R->slots[i];
    if (rs__grow((void **)&st->chunks, &st->chunk_cap, st->chunk_count + 1, sizeof *st->chunks) < 0)
        return rs__run_fail(R, RS_ENOMEM, "out of memory");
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
        return rs__run_fail(R, RS_EIO, "cannot queue work on the libuv thread pool");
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
    if (!*xyz || (R->with_normals && !*nrm)) return rs__run_fail(R, RS_ENOMEM, "out of memory");
    return 0;
}

void rs__free_slot_buffers(run *R)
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
    rs__free_slot_buffers(R);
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

void rs__pstream_free(pstream *st)
{
    free(st->chunks);
    free(st->xyz);
    free(st->nrm);
    memset(st, 0, sizeof *st);
}

/* Pass 1: read the input once into the spool, gathering the bounding box and the sample. */
int rs__spool_input(run *R, const char *in_path)
{
    char err[512] = "";
    rs_reader *rd = NULL;
    int rc = rs_reader_open(R->ctx, &rd, in_path);
    if (rc < 0) return rs__run_fail(R, rc, rs_ctx_last_error(R->ctx));
    R->with_normals = rs_reader_has_normals(rd);
    double *xyz = rs__malloc_array(READ_BATCH, 3 * sizeof(double));
    float *nrm = rs__malloc_array(READ_BATCH, 3 * sizeof(float));
    rc = xyz && nrm ? 0 : rs__run_fail(R, RS_ENOMEM, "out of memory");
    if (rc == 0) rc = rs__spill_open(&R->spool, &R->loop, R->tmp_dir, "spool.zst", R->o.zstd_level,
                                     R->with_normals, err, sizeof err);
    if (rc < 0 && R->status == 0) rs__run_fail(R, rc, err);
    if (rc == 0) rc = set_stream_cap(R, RS__CHUNK_MAX);
    while (rc == 0) {
        size_t n = 0;
        rc = rs_reader_read(rd, xyz, R->with_normals ? nrm : NULL, READ_BATCH, &n);
        if (rc < 0) {
            rs__run_fail(R, rc, rs_ctx_last_error(R->ctx));
            break;
        }
        if (n == 0) break;
        for (size_t i = 0; i < 3 * n; i++)
            if (!isfinite(xyz[i])) {
                snprintf(err, sizeof err, "%s: point %llu: coordinate is not finite", in_path,
                         (unsigned long long)(R->points + i / 3));
                rc = rs__run_fail(R, RS_EFORMAT, err);
                break;
            }
        for (size_t i = 0; rc == 0 && i < n; i++)
            rc = stream_push(R, R->spool, &R->spool_stream, &xyz[3 * i], &nrm[3 * i]);
        rs__box_add(&R->bbox, xyz, n);
        for (size_t i = 0; i < n; i++)
            if (R->points + i == 0 || xyz[3 * i] > R->seed[0]) memcpy(R->seed, &xyz[3 * i], sizeof R->seed);
        rs__sample_add(&R->sample, xyz, n);
        R->points += n;
        rs__run_progress(R, 0);
        if (rs__run_cancelled(R)) rc = R->status;
    }
    if (rc == 0) rc = flush_stream(R, R->spool, &R->spool_stream);
    int wrc = flush_wait(R);
    rs_reader_free(rd);
    free(xyz);
    free(nrm);
    return rc < 0 ? rc : wrc;
}

/* Distance from p to the nearest face of box b that another tile lies behind (faces on the bounding
 * box have no neighbour): points within the shell width of such a face form the tile's shell. */
double rs__inner_face_dist(const rs__box *b, const rs__box *bbox, const double p[3])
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

int rs__cmp_float(const void *a, const void *b)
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
        qsort(r, n, sizeof *r, rs__cmp_float);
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
        double fd = rs__inner_face_dist(rs__grid_box(&R->grid, t), &R->bbox, q);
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
        return rs__run_fail(R, RS_EIO, "cannot queue work on the libuv thread pool");
    }
    return 0;
}

/* Pass 2: cut the box into tiles from the sample, then re-read the spool into the tile streams. The
 * pool reads back and locates the chunks, BIN_SLOTS at a time; the loop thread appends them to the
 * streams in spool order, so the streams are the same whatever the timing. */
int rs__bin_points(run *R)
{
    char err[512] = "";
    double scale = R->sample.count ? (double)R->points / (double)R->sample.count : 1.0;
    RS_TRY(rs__grid_build(&R->grid, &R->bbox, R->sample.xyz, R->sample.count, scale, R->tile_points, R->seed) < 0
               ? rs__run_fail(R, RS_ENOMEM, "out of memory")
               : 0);
    RS_TRY(sample_radii(R) < 0 ? rs__run_fail(R, RS_ENOMEM, "out of memory") : 0);
    rs__sample_free(&R->sample);
    size_t tiles = R->grid.tile_count, ns = 2 * tiles, chunks = R->spool_stream.chunk_count;
    R->streams = rs__calloc_array(ns, sizeof *R->streams);
    if (!R->streams) return rs__run_fail(R, RS_ENOMEM, "out of memory");
    size_t per = (size_t)((uint64_t)R->o.memory_bytes / 8 / (uint64_t)(ns + FLUSH_SLOTS) / 36);
    RS_TRY(set_stream_cap(R, RS_MAX((size_t)256, RS_MIN((size_t)RS__CHUNK_MAX, per))));
    int rc = rs__spill_open(&R->tiles_spill, &R->loop, R->tmp_dir, "tiles.zst", R->o.zstd_level,
                            R->with_normals, err, sizeof err);
    if (rc < 0) return rs__run_fail(R, rc, err);
    bslot bs[BIN_SLOTS];
    memset(bs, 0, sizeof bs);
    for (unsigned i = 0; rc == 0 && i < BIN_SLOTS; i++) {
        bs[i].xyz = rs__malloc_array(RS__CHUNK_MAX, 3 * sizeof(double));
        bs[i].nrm = rs__malloc_array(RS__CHUNK_MAX, 3 * sizeof(float));
        bs[i].dest = rs__malloc_array(RS__CHUNK_MAX, sizeof(uint32_t));
        if (!bs[i].xyz || !bs[i].nrm || !bs[i].dest) rc = rs__run_fail(R, RS_ENOMEM, "out of memory");
    }
    for (size_t c = 0; rc == 0 && c < RS_MIN(chunks, (size_t)BIN_SLOTS); c++) rc = locate_queue(R, &bs[c], c);
    for (size_t c = 0; rc == 0 && c < chunks; c++) {
        bslot *b = &bs[c % BIN_SLOTS];
        while (b->busy) uv_run(&R->loop, UV_RUN_ONCE);
        if (b->status < 0) rc = rs__run_fail(R, b->status, "cannot read back the temporary spool");
        for (size_t i = 0; rc == 0 && i < R->spool_stream.chunks[c].count; i++)
            rc = stream_push(R, R->tiles_spill, &R->streams[b->dest[i]], &b->xyz[3 * i], &b->nrm[3 * i]);
        if (rc == 0 && rs__run_cancelled(R)) rc = R->status;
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
    rs__free_slot_buffers(R);
    for (unsigned i = 0; i < FLUSH_SLOTS; i++) rs__coder_free(&R->slots[i].coder);
    for (unsigned i = 0; i < BIN_SLOTS; i++) {
        rs__coder_free(&bs[i].coder);
        free(bs[i].xyz), free(bs[i].nrm), free(bs[i].dest);
    }
    rs__spill_close(R->spool);
    R->spool = NULL;
    return rc < 0 ? rc : wrc;
}
