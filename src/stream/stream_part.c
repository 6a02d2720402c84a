/* stream_part.c - the partition passes of a streaming run: spool the input once, then bin it into
 * the tile streams (zstd chunks written by compress jobs on the thread pool). The partition state
 * (rs__part) is this file's: what the passes leave for the tiles, and their own buffers and jobs. */
#include <stdio.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "stream/pool.h"
#include "stream/stream_run.h"

#define READ_BATCH ((size_t)1 << 16)
#define FLUSH_SLOTS 4              /* compress jobs in flight in the partition pass */
#define BIN_SLOTS 2                /* spool chunks read back and located at once */
#define SAMPLE_CAP ((size_t)1 << 18)

typedef struct fslot {         /* a compress-and-write job of the partition pass */
    rs__task task;             /* first: the pool hands back &task */
    rs__run *R;
    rs__spill *spill;
    rs__coder coder;
    double *xyz;
    float *nrm;
    unsigned char *attr;       /* the points' attribute rows (R->part.attr), or NULL */
    size_t count;
    rs__pstream *dest;
    size_t chunk_index;
    rs__chunk chunk;
    int status, busy;
} fslot;

struct rs__part_work {
    double seed[3];            /* the first point of largest x: its tile is tile 0, which orients all */
    rs__sample sample;
    rs__spill *spool;
    rs__pstream spool_stream;
    size_t stream_cap;         /* points per fill buffer */
    fslot slots[FLUSH_SLOTS];
    unsigned slots_busy;
};

/* Memory of the partition pass at its smallest: the compress and read-back jobs' coders and buffers,
 * the sample (with its kNN rows of at most 8 neighbours), the read batch, 4 MiB of fill buffers. */
uint64_t rs__part_bytes(size_t attr_stride)
{
    uint64_t point = 36 + (uint64_t)attr_stride;
    return (uint64_t)(FLUSH_SLOTS + BIN_SLOTS) * (rs__coder_bytes_attrs(1, attr_stride) + 2 * (uint64_t)RS__CHUNK_MAX * point) +
           SAMPLE_CAP * (28 + 8 * 4 + 8) + READ_BATCH * point + ((uint64_t)4 << 20);
}

int rs__part_init(rs__part *p)
{
    memset(p, 0, sizeof *p);
    p->bbox = rs__box_empty();
    p->work = calloc(1, sizeof *p->work);
    if (!p->work) return RS_ENOMEM;
    return rs__sample_init(&p->work->sample, SAMPLE_CAP);
}

static void free_slot_buffers(rs__part_work *W);
static void pstream_free(rs__pstream *st);

void rs__part_free(rs__part *p)
{
    rs__part_work *W = p->work;
    if (W) {
        pstream_free(&W->spool_stream);
        free_slot_buffers(W);
        for (unsigned i = 0; i < FLUSH_SLOTS; i++) rs__coder_free(&W->slots[i].coder);
        rs__spill_close(W->spool);
        rs__sample_free(&W->sample);
        free(W);
    }
    for (size_t s = 0; p->streams && s < 2 * p->grid.tile_count; s++) pstream_free(&p->streams[s]);
    free(p->streams);
    free(p->file_sizes);
    rs__spill_close(p->tiles_spill);
    for (size_t t = 0; p->smaps && t < p->grid.tile_count; t++) rs__rmap_free(&p->smaps[t]);
    free(p->smaps);
    free(p->tile_mass);
    rs__grid_free(&p->grid);
    memset(p, 0, sizeof *p);
}

/* ---- partition pass: buffered streams flushed by compress jobs on the thread pool ---------------- */
static void flush_work(rs__task *t)
{
    fslot *s = (fslot *)t;
    s->status = rs__spill_write_attrs(s->spill, &s->coder, s->xyz, s->nrm, s->attr, s->count, &s->chunk);
}

static void flush_done(rs__task *t)
{
    fslot *s = (fslot *)t;
    rs__run *R = s->R;
    s->busy = 0;
    R->part.work->slots_busy--;
    if (s->status < 0) {
        rs__run_fail(R, s->status, s->status == RS_EIO ? rs__spill_error(s->spill) : "cannot write the temporary spill file");
        return;
    }
    s->dest->chunks[s->chunk_index] = s->chunk;
}

/* Give the first count points of st's buffer to an idle compress job (waiting for one), and take
 * that job's empty buffer in exchange. The chunk's place in st is reserved now, so the order of the
 * chunks in a stream is the order of submission, whatever the order in which the jobs finish. */
static int flush_stream(rs__run *R, rs__spill *spill, rs__pstream *st)
{
    rs__part_work *W = R->part.work;
    if (st->fill == 0) return 0;
    while (W->slots_busy == FLUSH_SLOTS && R->status == 0) rs__run_wait(R);
    if (R->status < 0 || rs__run_cancelled(R)) return R->status;
    fslot *s = NULL;
    for (unsigned i = 0; i < FLUSH_SLOTS && !s; i++)
        if (!W->slots[i].busy) s = &W->slots[i];
    if (rs__grow((void **)&st->chunks, &st->chunk_cap, st->chunk_count + 1, sizeof *st->chunks) < 0)
        return rs__run_fail(R, RS_ENOMEM, "out of memory");
    double *x = s->xyz;
    float *n = s->nrm;
    unsigned char *a = s->attr;
    s->xyz = st->xyz, s->nrm = st->nrm, s->attr = st->attr, s->count = st->fill;
    st->xyz = x, st->nrm = n, st->attr = a;
    st->points += st->fill;
    st->fill = 0;
    s->spill = spill, s->dest = st, s->chunk_index = st->chunk_count++, s->busy = 1, s->R = R;
    s->task.run = flush_work, s->task.done = flush_done;
    W->slots_busy++;
    rs__pool_submit(R->pool, &s->task);
    return 0;
}

/* Wait for every compress job. */
static int flush_wait(rs__run *R)
{
    while (R->part.work->slots_busy) rs__run_wait(R);
    return R->status;
}

/* Fill buffers of cap points for the flush slots and (lazily) the streams. */
static int alloc_buffer(rs__run *R, double **xyz, float **nrm, unsigned char **attr)
{
    rs__part_work *W = R->part.work;
    size_t stride = R->part.attr.stride;
    if (*xyz) return 0;
    *xyz = rs__malloc_array(W->stream_cap, 3 * sizeof(double));
    *nrm = R->part.with_normals ? rs__malloc_array(W->stream_cap, 3 * sizeof(float)) : NULL;
    *attr = stride ? rs__malloc_array(W->stream_cap, stride) : NULL;
    if (!*xyz || (R->part.with_normals && !*nrm) || (stride && !*attr)) return rs__run_fail(R, RS_ENOMEM, "out of memory");
    return 0;
}

static void free_slot_buffers(rs__part_work *W)
{
    for (unsigned i = 0; i < FLUSH_SLOTS; i++) {
        free(W->slots[i].xyz), free(W->slots[i].nrm), free(W->slots[i].attr);
        W->slots[i].xyz = NULL, W->slots[i].nrm = NULL, W->slots[i].attr = NULL;
    }
}

/* Size the fill buffers to cap points and allocate the slots' buffers. */
static int set_stream_cap(rs__run *R, size_t cap)
{
    rs__part_work *W = R->part.work;
    free_slot_buffers(W);
    W->stream_cap = cap;
    for (unsigned i = 0; i < FLUSH_SLOTS; i++) RS_TRY(alloc_buffer(R, &W->slots[i].xyz, &W->slots[i].nrm, &W->slots[i].attr));
    return 0;
}

/* Append the point (xyz, nrm, attribute row attr) to stream st of spill, flushing a full buffer. */
static int stream_push(rs__run *R, rs__spill *spill, rs__pstream *st, const double *xyz, const float *nrm,
                       const unsigned char *attr)
{
    RS_TRY(alloc_buffer(R, &st->xyz, &st->nrm, &st->attr));
    memcpy(&st->xyz[3 * st->fill], xyz, 3 * sizeof(double));
    if (R->part.with_normals) memcpy(&st->nrm[3 * st->fill], nrm, 3 * sizeof(float));
    if (st->attr) memcpy(&st->attr[st->fill * R->part.attr.stride], attr, R->part.attr.stride);
    if (++st->fill == R->part.work->stream_cap) return flush_stream(R, spill, st);
    return 0;
}

static void pstream_free(rs__pstream *st)
{
    free(st->chunks);
    free(st->xyz);
    free(st->nrm);
    free(st->attr);
    memset(st, 0, sizeof *st);
}

/* Hand the reader's warnings to the caller's callback (each once), count them into the stats. */
static void pass_warnings(rs__run *R, const rs_reader *rd)
{
    size_t n = rs_reader_warning_count(rd), kept = 0;
    R->st.warnings = n;
    for (; R->o.warning && kept < n && rs_reader_warning(rd, kept)[0]; kept++)
        R->o.warning(R->o.warning_user, rs_reader_warning(rd, kept));
    if (R->o.warning && kept < n) {
        char msg[96];
        snprintf(msg, sizeof msg, "%llu more warnings not shown", (unsigned long long)(n - kept));
        R->o.warning(R->o.warning_user, msg);
    }
}

/* The coordinate check's message: "point N" of the whole input where the range's first index is known
 * (first), else counted from the range's first byte. */
static void coord_message(char *err, size_t size, const char *in_path, const rs__spool_range *g, uint64_t i, double v)
{
    const char *why = isfinite(v) ? "out of range (at most 1e18 in magnitude)" : "not finite";
    if (!g || g->first != UINT64_MAX)
        snprintf(err, size, "%.300s: point %llu: coordinate %g is %s", in_path, (unsigned long long)(i + (g ? g->first : 0)), v, why);
    else
        snprintf(err, size, "%.300s: point %llu of the lines from byte %llu: coordinate %g is %s", in_path,
                 (unsigned long long)(i + 1), (unsigned long long)g->begin, v, why);
}

/* Pass 1: read the input once into the spool, gathering the bounding box and the sample. */
int rs__part_spool(rs__run *R, const char *in_path)
{
    return rs__part_spool_range(R, in_path, NULL);
}

int rs__part_can_range(rs__run *R, const char *in_path)
{
    rs_reader *rd = NULL;
    uint64_t first;
    int rc = rs_reader_open_columns(R->ctx, &rd, in_path, R->o.columns);
    if (rc < 0) return rs__run_fail(R, rc, rs_ctx_last_error(R->ctx));
    rc = rs__reader_range(rd, 0, UINT64_MAX, &first);
    if (rc < 0) rs__run_fail(R, rc, rs_ctx_last_error(R->ctx));
    rs_reader_free(rd);
    return rc;
}

int rs__part_spool_range(rs__run *R, const char *in_path, rs__spool_range *g)
{
    rs__part_work *W = R->part.work;
    char err[512] = "";
    rs_reader *rd = NULL;
    volatile const int *cancel = R->ctx->cancel;
    R->ctx->cancel = R->o.cancel;   /* the reader polls it inside a read (issue 12: a loop over input) */
    int rc = rs_reader_open_columns(R->ctx, &rd, in_path, R->o.columns);
    if (rc < 0) {
        R->ctx->cancel = cancel;
        return rs__run_fail(R, rc, rs_ctx_last_error(R->ctx));
    }
    if (g && (rc = rs__reader_range(rd, g->begin, g->end, &g->first)) <= 0) {
        if (rc == 0) rc = rs__ctx_fail(R->ctx, RS_EPARAM, "%.300s: cannot be read in ranges", in_path);
        rs_reader_free(rd);
        R->ctx->cancel = cancel;
        return rs__run_fail(R, rc, rs_ctx_last_error(R->ctx));
    }
    int sampled = !g || g->first != UINT64_MAX;   /* else rs__part_sample_spool once the index is known */
    if (g && sampled) W->sample.seen = g->first;
    R->part.with_normals = rs_reader_has_normals(rd);
    R->st.input_format = rs_reader_format(rd);
    R->st.input_normals = R->part.with_normals;
    rc = rs_reader_select_attributes(rd, R->o.attributes ? R->o.attributes : "all");
    if (rc < 0) rs__run_fail(R, rc, rs_ctx_last_error(R->ctx));
    R->part.attr = *rs_reader_attributes(rd);
    R->st.attributes = R->part.attr;
    size_t stride = R->part.attr.stride;
    if (rc == 0 && rs__part_bytes(stride) > R->o.memory_bytes / 10 * 8) {
        snprintf(err, sizeof err, "memory budget of %llu bytes is too small for the %u attributes of %.200s (the "
                 "partition needs %llu bytes; give more memory or fewer attributes)",
                 (unsigned long long)R->o.memory_bytes, R->part.attr.count, in_path,
                 (unsigned long long)(rs__part_bytes(stride) / 8 * 10));
        rc = rs__run_fail(R, RS_EBUDGET, err);
    }
    if (rc == 0 && R->w && (rc = rs_writer_set_attributes(R->w, &R->part.attr)) < 0) rs__run_fail(R, rc, rs_ctx_last_error(R->ctx));
    double *xyz = rs__malloc_array(READ_BATCH, 3 * sizeof(double));
    float *nrm = rs__malloc_array(READ_BATCH, 3 * sizeof(float));
    unsigned char *attr = stride ? rs__malloc_array(READ_BATCH, stride) : NULL;
    if (rc == 0) rc = xyz && nrm && (attr || !stride) ? 0 : rs__run_fail(R, RS_ENOMEM, "out of memory");
    if (rc == 0) rc = rs__spill_open(&W->spool, R->loop, R->tmp_dir, "spool.zst", R->o.zstd_level,
                                     R->part.with_normals, err, sizeof err);
    if (rc < 0 && R->status == 0) rs__run_fail(R, rc, err);
    if (rc == 0) rs__spill_set_attrs(W->spool, stride);
    if (rc == 0) rc = set_stream_cap(R, RS__CHUNK_MAX);
    while (rc == 0) {
        size_t n = 0;
        rc = rs_reader_read_attrs(rd, xyz, R->part.with_normals ? nrm : NULL, attr, READ_BATCH, &n);
        if (rc < 0) {
            rs__run_fail(R, rc, rs_ctx_last_error(R->ctx));
            break;
        }
        if (n == 0) break;
        for (size_t i = 0; i < 3 * n; i++)
            if (!(fabs(xyz[i]) <= RS_COORD_MAX)) {   /* NaN too */
                coord_message(err, sizeof err, in_path, g, R->part.points + i / 3, xyz[i]);
                rc = rs__run_fail(R, isfinite(xyz[i]) ? RS_ERANGE : RS_EFORMAT, err);
                break;
            }
        for (size_t i = 0; rc == 0 && i < n; i++)
            rc = stream_push(R, W->spool, &W->spool_stream, &xyz[3 * i], &nrm[3 * i], attr ? attr + i * stride : NULL);
        rs__box_add(&R->part.bbox, xyz, n);
        for (size_t i = 0; i < n; i++)
            if (R->part.points + i == 0 || xyz[3 * i] > W->seed[0]) memcpy(W->seed, &xyz[3 * i], sizeof W->seed);
        if (sampled) rs__sample_add(&W->sample, xyz, n);
        R->part.points += n;
        rs__run_progress(R, 0);
        if (rs__run_cancelled(R)) rc = R->status;
    }
    if (rc == 0) rc = flush_stream(R, W->spool, &W->spool_stream);
    int wrc = flush_wait(R);
    pass_warnings(R, rd);
    if (rc == 0 && R->w && rs_writer_copy_georef(R->w, rd) < 0) rc = rs__run_fail(R, RS_ENOMEM, rs_ctx_last_error(R->ctx));
    rs_reader_free(rd);
    R->ctx->cancel = cancel;
    free(xyz);
    free(nrm);
    free(attr);
    return rc < 0 ? rc : wrc;
}

int rs__part_sample_spool(rs__run *R, uint64_t first)
{
    rs__part_work *W = R->part.work;
    rs__coder c;
    memset(&c, 0, sizeof c);
    double *xyz = rs__malloc_array(RS__CHUNK_MAX, 3 * sizeof(double));
    int rc = xyz ? 0 : rs__run_fail(R, RS_ENOMEM, "out of memory");
    W->sample.seen = first;
    for (size_t k = 0; rc == 0 && k < W->spool_stream.chunk_count; k++) {
        const rs__chunk *ch = &W->spool_stream.chunks[k];
        rc = rs__spill_read_attrs(W->spool, &c, ch, xyz, NULL, NULL);
        if (rc < 0) rs__run_fail(R, rc, rc == RS_EIO ? rs__spill_error(W->spool) : "cannot read back the temporary spool");
        else rs__sample_add(&W->sample, xyz, ch->count);
    }
    rs__coder_free(&c);
    free(xyz);
    return rc;
}

void rs__part_levels(const rs__run *R, uint64_t counts[RS__LEVELS])
{
    const rs__sample *s = &R->part.work->sample;
    for (unsigned l = 0; l < RS__LEVELS; l++) {
        uint32_t mask = (uint32_t)((1ull << l) - 1);
        counts[l] = l < s->level ? SAMPLE_CAP + 1 : 0;
        for (size_t i = 0; l >= s->level && i < s->count; i++) counts[l] += (s->hash[i] & mask) == 0;
    }
}

unsigned rs__part_level_of(const uint64_t sums[RS__LEVELS])
{
    unsigned l = 0;
    while (l + 1 < RS__LEVELS && sums[l] > SAMPLE_CAP) l++;
    return l;
}

size_t rs__part_sample_at(const rs__run *R, unsigned level, double *xyz)
{
    const rs__sample *s = &R->part.work->sample;
    uint32_t mask = (uint32_t)((1ull << level) - 1);
    size_t k = 0;
    for (size_t i = 0; i < s->count; i++)
        if ((s->hash[i] & mask) == 0) {
            if (xyz) memcpy(&xyz[3 * k], &s->xyz[3 * i], 3 * sizeof(double));
            k++;
        }
    return k;
}

int rs__part_set_whole(rs__run *R, const rs__part_whole *w)
{
    rs__part_work *W = R->part.work;
    if (w->sample_count > W->sample.cap) return rs__run_fail(R, RS_EFORMAT, "internal: the merged sample exceeds its cap");
    memcpy(W->sample.xyz, w->sample_xyz, w->sample_count * 3 * sizeof(double));
    W->sample.count = w->sample_count;
    W->sample.level = w->level;
    memcpy(W->seed, w->seed, sizeof W->seed);
    R->part.points = w->points;
    R->part.bbox = w->bbox;
    return 0;
}

void rs__part_seed(const rs__run *R, double seed[3]) { memcpy(seed, R->part.work->seed, sizeof R->part.work->seed); }

/* kNN radii estimated from the sample, per tile (maps of SAMPLE_CELLS cells a side), and the shell
 * width: twice the halo width of their 99th percentile. The m-th neighbour distance in a sample of
 * 1/scale of a surface relates to the k-th in the whole as r_k = r_m sqrt(k / (m scale)). The shell
 * width only sets the cost (a tile whose halo is wider reads its neighbours' interiors too); the maps
 * bound the halo a tile takes from a denser neighbour. */
#define SAMPLE_CELLS 8
#define RADII_CAP ((size_t)1 << 16)
#define RADII_PER_TILE ((size_t)4096)   /* 8 per cell of a map */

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

static int sample_radii(rs__run *R)
{
    rs__part_work *W = R->part.work;
    const rs_params *p = &R->ctx->params;
    size_t n = W->sample.count, tiles = R->part.grid.tile_count;
    R->part.smaps = rs__calloc_array(tiles, sizeof *R->part.smaps);
    if (!R->part.smaps) return RS_ENOMEM;
    for (size_t t = 0; t < tiles; t++) RS_TRY(rs__rmap_init(&R->part.smaps[t], rs__grid_box(&R->part.grid, (uint32_t)t), SAMPLE_CELLS));
    R->part.shell_width = 0;
    if (n < 2) return 0;
    /* The radii need far fewer points than the tiling: at most RADII_CAP of the sample, and at most
     * RADII_PER_TILE per tile, evenly spread over it (every stride-th), which keeps this fixed cost of
     * every run small. */
    size_t cap = RS_MIN(RADII_CAP, RS_MAX((size_t)1, tiles) * RADII_PER_TILE);
    size_t stride = (n + cap - 1) / cap;
    const double *sxyz = W->sample.xyz;
    double *sub = NULL;
    if (stride > 1) {
        size_t ns = (n + stride - 1) / stride;
        sub = rs__malloc_array(ns, 3 * sizeof *sub);
        if (!sub) return RS_ENOMEM;
        for (size_t i = 0; i < ns; i++) memcpy(&sub[3 * i], &sxyz[3 * i * stride], 3 * sizeof *sub);
        sxyz = sub, n = ns;
    }
    double scale = (double)R->part.points / (double)n;
    size_t m = scale > 1.5 ? RS_MIN((size_t)p->k, (size_t)8) : p->k;
    double f = scale > 1.5 ? sqrt((double)p->k / ((double)m * scale)) : 1.0;
    m = RS_MIN(m, n);
    rs__kdtree *kd = NULL;
    float *r = rs__malloc_array(n, sizeof *r);
    uint32_t *idx = rs__malloc_array(n, m * sizeof *idx);   /* the leaf-batched kNN's rows */
    double *d2 = rs__malloc_array(n, sizeof *d2);
    int rc = r && idx && d2 ? rs__kd_build(&kd, sxyz, n) : RS_ENOMEM;
    radii_job job = {kd, m, idx, d2};
    if (rc == 0) rc = rs__pool_for(R->pool, R->threads, rs__kd_leaf_count(kd), 64, radii_range, &job);
    for (size_t i = 0; rc == 0 && i < n; i++) {
        const double *q = &sxyz[3 * i];
        r[i] = (float)(f * sqrt(d2[i]));
        rs__rmap_add(&R->part.smaps[rs__grid_locate(&R->part.grid, q)], q, r[i]);
    }
    free(idx);
    free(d2);
    if (rc == 0) {
        qsort(r, n, sizeof *r, rs__cmp_float);
        R->part.shell_width = 2.0 * rs__halo_width(r[(size_t)(0.99 * (double)(n - 1))], p);
    }
    rs__kd_free(kd);
    free(r);
    free(sub);
    return rc;
}

/* ---- the sample's sampling weights: how the splats of a size target are spread over the tiles ---- */
/* Size control spreads a target over the tiles in proportion to their weight mass (refine.c: a
 * tile's clusters end at equal weight mass when its quota is proportional to its mass), estimated
 * from the sample before any tile runs: at most WEIGHTS_CAP evenly strided sample points, their kNN
 * (k), the same noise-discounted curvedness and floored weight as the tiles' (core/weight.c), each
 * sample point's weight summed into the tile holding it. The sample's curvedness floor is the one
 * every tile then uses, so the tiles weigh their points alike. */
#define WEIGHTS_CAP ((size_t)1 << 16)

typedef struct weights_job {    /* the sample's kNN rows (tree positions) and squared curvedness */
    const rs__kdtree *kd;
    size_t k;
    uint32_t *rows;
    double *d2;
    float *c2, *r, *curv, *s2, *noise;
    int median;
} weights_job;

static void weights_range(void *user, size_t b, size_t e)
{
    const weights_job *j = user;
    size_t first = rs__kd_leaf_first(j->kd, b), m = rs__kd_leaf_first(j->kd, e) - first;
    if (!j->median) {
        rs__kd_knn_leaves(j->kd, j->k, b, e, NULL, j->d2, j->rows + first * j->k);
        rs__weight_c2(j->c2 + first, j->r + first, j->s2 + first, rs__kd_points(j->kd), j->rows + first * j->k, j->k, m);
    } else {
        rs__weight_median(j->curv + first, j->c2, j->rows + first * j->k, j->k, m);
        rs__weight_median(j->noise + first, j->s2, j->rows + first * j->k, j->k, m);
        for (size_t t = first; t < first + m; t++) j->noise[t] *= j->noise[t];   /* as the tiles' (pipeline.c) */
    }
}

/* part.tile_mass[t] = the weight mass of tile t estimated from the sample (by tree position of the
 * strided sample), part.weight_floor the sample's curvedness floor. */
static int sample_weights(rs__run *R)
{
    rs__part_work *W = R->part.work;
    size_t n = W->sample.count, tiles = R->part.grid.tile_count, k = R->ctx->params.k;
    R->part.tile_mass = rs__calloc_array(tiles, sizeof *R->part.tile_mass);
    if (!R->part.tile_mass) return RS_ENOMEM;
    size_t stride = (n + WEIGHTS_CAP - 1) / WEIGHTS_CAP;
    size_t ns = stride ? (n + stride - 1) / stride : 0;
    if (ns <= k) return 0;   /* too few: the tiles are weighed by their point counts */
    double *sub = rs__malloc_array(ns, 3 * sizeof *sub);
    rs__kdtree *kd = NULL;
    weights_job j = {NULL, k, rs__malloc_array(ns, k * sizeof(uint32_t)), rs__malloc_array(ns, sizeof(double)),
                     rs__malloc_array(ns, sizeof(float)), rs__malloc_array(ns, sizeof(float)),
                     rs__malloc_array(ns, sizeof(float)), rs__malloc_array(ns, sizeof(float)),
                     rs__malloc_array(ns, sizeof(float)), 0};
    double *w = rs__malloc_array(ns, sizeof *w);
    int rc = sub && j.rows && j.d2 && j.c2 && j.r && j.curv && j.s2 && j.noise && w ? 0 : RS_ENOMEM;
    for (size_t i = 0; rc == 0 && i < ns; i++) memcpy(&sub[3 * i], &W->sample.xyz[3 * i * stride], 3 * sizeof *sub);
    if (rc == 0) rc = rs__kd_build(&kd, sub, ns);
    j.kd = kd;
    if (rc == 0) rc = rs__pool_for(R->pool, R->threads, rs__kd_leaf_count(kd), 64, weights_range, &j);
    j.median = 1;
    if (rc == 0) rc = rs__pool_for(R->pool, R->threads, rs__kd_leaf_count(kd), 64, weights_range, &j);
    if (rc == 0) {
        R->part.weight_floor = rs__weight_floor(j.curv, j.r, ns);
        /* the sample's kNN radii are sqrt(stride) times the cloud's: its ratio is stride times the run's */
        const rs_params *p = &R->ctx->params;
        double ratio = p->target_count > 0 && R->part.points > 0 ? RS_MIN(1.0, (double)p->target_count / (double)R->part.points)
                                                                 : p->target_ratio;
        rs__weight_finish(w, j.curv, j.r, j.noise, ns, R->part.weight_floor, ratio * (double)stride, j.k);
        const double *pts = rs__kd_points(kd);
        for (size_t t = 0; t < ns; t++) R->part.tile_mass[rs__grid_locate(&R->part.grid, &pts[3 * t])] += w[t];
    }
    rs__kd_free(kd);
    free(sub), free(j.rows), free(j.d2), free(j.c2), free(j.r), free(j.curv), free(j.s2), free(j.noise), free(w);
    return rc;
}

/* How far inside tile t a neighbour's halo may reach for the point q: read_stream takes q only within
 * the halo width of twice its sample radius (with a hair of margin for the rounding of box
 * distances), or, where the sample has no radius, within the reading tile's own halo width, which
 * is beyond the shell width only when the interiors are read too. Points closer to an inner face
 * than this and than the shell width form the shell, so a dense tile's shell is as thin as its own
 * spacing asks. */
static double shell_reach(const rs__run *R, uint32_t t, const double q[3])
{
    double rn = rs__rmap_get(&R->part.smaps[t], q);
    return rn > 0 ? (1.0 + 1e-9) * rs__halo_width(2.0 * rn, &R->ctx->params) : R->part.shell_width;
}

/* A spool chunk being read back and located on the thread pool: its points and, per point, the
 * stream it goes to (2 * tile + shell). */
typedef struct bslot {
    rs__task task;             /* first: the pool hands back &task */
    rs__run *R;
    size_t chunk;              /* index in the spool stream */
    rs__coder coder;
    double *xyz;
    float *nrm;
    unsigned char *attr;
    uint32_t *dest;
    int status, busy;
} bslot;

static void locate_work(rs__task *task)
{
    bslot *b = (bslot *)task;
    rs__run *R = b->R;
    rs__part_work *W = R->part.work;
    const rs__chunk *ch = &W->spool_stream.chunks[b->chunk];
    b->status = rs__spill_read_attrs(W->spool, &b->coder, ch, b->xyz, R->part.with_normals ? b->nrm : NULL, b->attr);
    for (size_t i = 0; b->status == 0 && i < ch->count; i++) {
        const double *q = &b->xyz[3 * i];
        uint32_t t = rs__grid_locate(&R->part.grid, q);
        double fd = rs__inner_face_dist(rs__grid_box(&R->part.grid, t), &R->part.bbox, q);
        int shell = fd <= R->part.shell_width && fd <= shell_reach(R, t, q);   /* cheap test first */
        b->dest[i] = 2 * t + (uint32_t)shell;
    }
}

static void locate_done(rs__task *t) { ((bslot *)t)->busy = 0; }

/* Queue the read-back of spool chunk c on slot b. */
static int locate_queue(rs__run *R, bslot *b, size_t c)
{
    b->R = R, b->chunk = c, b->status = 0, b->busy = 1;
    b->task.run = locate_work, b->task.done = locate_done;
    rs__pool_submit(R->pool, &b->task);
    return 0;
}

/* Pass 2: cut the box into tiles from the sample, then re-read the spool into the tile streams. The
 * pool reads back and locates the chunks, BIN_SLOTS at a time; the loop thread appends them to the
 * streams in spool order, so the streams are the same whatever the timing. */
int rs__part_bin(rs__run *R)
{
    RS_TRY(rs__part_plan(R));
    return rs__part_bin_spool(R);
}

int rs__part_plan(rs__run *R)
{
    rs__part_work *W = R->part.work;
    double scale = W->sample.count ? (double)R->part.points / (double)W->sample.count : 1.0;
    RS_TRY(rs__grid_build(&R->part.grid, &R->part.bbox, W->sample.xyz, W->sample.count, scale, R->tile_points, W->seed) < 0
               ? rs__run_fail(R, RS_ENOMEM, "out of memory")
               : 0);
    RS_TRY(sample_radii(R) < 0 ? rs__run_fail(R, RS_ENOMEM, "out of memory") : 0);
    if (rs__size_controlled(&R->ctx->params))
        RS_TRY(sample_weights(R) < 0 ? rs__run_fail(R, RS_ENOMEM, "out of memory") : 0);
    rs__sample_free(&W->sample);
    return 0;
}

int rs__part_bin_spool(rs__run *R)
{
    rs__part_work *W = R->part.work;
    char err[512] = "";
    size_t tiles = R->part.grid.tile_count, ns = 2 * tiles, chunks = W->spool_stream.chunk_count;
    R->part.streams = rs__calloc_array(ns, sizeof *R->part.streams);
    if (!R->part.streams) return rs__run_fail(R, RS_ENOMEM, "out of memory");
    size_t stride = R->part.attr.stride;
    size_t per = (size_t)((uint64_t)R->o.memory_bytes / 8 / (uint64_t)(ns + FLUSH_SLOTS) / (36 + stride));
    RS_TRY(set_stream_cap(R, RS_MAX((size_t)256, RS_MIN((size_t)RS__CHUNK_MAX, per))));
    int rc = R->tiles_path ? rs__spill_create_file(&R->part.tiles_spill, R->loop, R->tiles_path, R->o.zstd_level,
                                                   R->part.with_normals, err, sizeof err)
                           : rs__spill_open(&R->part.tiles_spill, R->loop, R->tmp_dir, "tiles.zst", R->o.zstd_level,
                                            R->part.with_normals, err, sizeof err);
    if (rc < 0) return rs__run_fail(R, rc, err);
    rs__spill_set_attrs(R->part.tiles_spill, stride);
    bslot bs[BIN_SLOTS];
    memset(bs, 0, sizeof bs);
    for (unsigned i = 0; rc == 0 && i < BIN_SLOTS; i++) {
        bs[i].xyz = rs__malloc_array(RS__CHUNK_MAX, 3 * sizeof(double));
        bs[i].nrm = rs__malloc_array(RS__CHUNK_MAX, 3 * sizeof(float));
        bs[i].dest = rs__malloc_array(RS__CHUNK_MAX, sizeof(uint32_t));
        bs[i].attr = stride ? rs__malloc_array(RS__CHUNK_MAX, stride) : NULL;
        if (!bs[i].xyz || !bs[i].nrm || !bs[i].dest || (stride && !bs[i].attr)) rc = rs__run_fail(R, RS_ENOMEM, "out of memory");
    }
    for (size_t c = 0; rc == 0 && c < RS_MIN(chunks, (size_t)BIN_SLOTS); c++) rc = locate_queue(R, &bs[c], c);
    for (size_t c = 0; rc == 0 && c < chunks; c++) {
        bslot *b = &bs[c % BIN_SLOTS];
        while (b->busy) rs__run_wait(R);
        if (b->status < 0)
            rc = rs__run_fail(R, b->status, b->status == RS_EIO ? rs__spill_error(W->spool) : "cannot read back the temporary spool");
        for (size_t i = 0; rc == 0 && i < W->spool_stream.chunks[c].count; i++)
            rc = stream_push(R, R->part.tiles_spill, &R->part.streams[b->dest[i]], &b->xyz[3 * i], &b->nrm[3 * i],
                             b->attr ? b->attr + i * stride : NULL);
        if (rc == 0 && rs__run_cancelled(R)) rc = R->status;
        if (rc == 0 && c + BIN_SLOTS < chunks) rc = locate_queue(R, b, c + BIN_SLOTS);
    }
    for (unsigned i = 0; i < BIN_SLOTS; i++)
        while (bs[i].busy) rs__run_wait(R);
    for (size_t s = 0; rc == 0 && s < ns; s++) rc = flush_stream(R, R->part.tiles_spill, &R->part.streams[s]);
    int wrc = flush_wait(R);
    for (size_t s = 0; s < ns; s++) {
        free(R->part.streams[s].xyz), free(R->part.streams[s].nrm), free(R->part.streams[s].attr);
        R->part.streams[s].xyz = NULL, R->part.streams[s].nrm = NULL, R->part.streams[s].attr = NULL;
    }
    free_slot_buffers(W);
    for (unsigned i = 0; i < FLUSH_SLOTS; i++) rs__coder_free(&W->slots[i].coder);
    for (unsigned i = 0; i < BIN_SLOTS; i++) {
        rs__coder_free(&bs[i].coder);
        free(bs[i].xyz), free(bs[i].nrm), free(bs[i].dest), free(bs[i].attr);
    }
    rs__spill_close(W->spool);
    W->spool = NULL;
    return rc < 0 ? rc : wrc;
}
