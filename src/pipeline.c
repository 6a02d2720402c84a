/* pipeline.c - one tile through every stage: a copy in Morton order, kNN, normals, adaptive
 * neighbourhoods (differential estimation), mean-shift (iteration), hierarchical splitting and splat
 * fitting (clustering). The per-point stages run in parallel over point ranges (kNN and PCA normals
 * together, over kd-tree leaf ranges), the fit over clusters; every result is written per point or
 * per cluster, so the output does not depend on the thread count. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "refine.h"

#define GRAIN 2048
#define LEAF_GRAIN 256   /* kd leaves (about 8 points each) per chunk of the kNN stage */

/* ---- stages over ranges, the cancel flag polled ------------------------------------------------ */
/* The pool hands a thread its whole share at once (with one thread, the whole range), so a stage
 * polls the flag itself, every grain items: a few milliseconds of work. */
typedef struct polled_job {
    const rs_ctx *ctx;
    rs__range_fn fn;
    void *user;
    size_t grain;
} polled_job;

static void polled_range(void *user, size_t b, size_t e)
{
    const polled_job *p = user;
    for (size_t s = b; s < e && !rs__cancelled(p->ctx); s += p->grain) p->fn(p->user, s, RS_MIN(e, s + p->grain));
}

/* fn over [0, n) on the ctx's pool in pieces of grain items, polling the cancel flag before each:
 * 0, or RS_EINTERRUPTED once it is set (pieces skipped). fn's results must not depend on the pieces. */
static int pool_for_polled(const rs_ctx *ctx, unsigned threads, size_t n, size_t grain, rs__range_fn fn, void *user)
{
    polled_job p = {ctx, fn, user, grain};
    int rc = rs__pool_for(ctx->pool, threads, n, grain, polled_range, &p);
    return rc == 0 && rs__cancelled(ctx) ? RS_EINTERRUPTED : rc;
}

typedef struct stage_job {
    const rs_ctx *ctx;          /* for the cancel flag */
    rs__analysis *a;
    const rs_tile *tile;
    const rs_params *p;
    rs__ms_params mp;
    const uint32_t *order;      /* all points in tree order */
    uint32_t *core_order;       /* core points in tree order */
    uint64_t *chunk_iters;      /* mean-shift iterations per chunk (no shared counter) */
    double *kth_d2;             /* n: squared distance to the k-th neighbour, during the kNN stage */
    uint32_t *leaves;           /* kd leaves whose points get kNN rows, during the kNN stage */
} stage_job;

/* kNN rows and k-th squared distances for the points of kd leaves [b, e); where the input has no
 * normals, their PCA normals too, right away and from the tree-order coordinates: the neighbours of
 * neighbouring points are then in cache, where input-order coordinates are scattered. */
static void knn_leaves(stage_job *j, size_t b, size_t e)
{
    rs__analysis *a = j->a;
    if (j->tile->points.normals) {
        rs__kd_knn_leaves(a->kd, a->k, b, e, a->nbr, j->kth_d2, NULL);
        return;
    }
    size_t first = rs__kd_leaf_first(a->kd, b), m = rs__kd_leaf_first(a->kd, e) - first;
    uint32_t *pos = rs__malloc_array(m, a->k * sizeof *pos);
    float *nrm = rs__malloc_array(m, 3 * sizeof *nrm);
    rs__kd_knn_leaves(a->kd, a->k, b, e, a->nbr, j->kth_d2, pos && nrm ? pos : NULL);
    if (pos && nrm) {
        rs__normals_pca(nrm, rs__kd_points(a->kd), pos, a->k, NULL, 0, m);
        for (size_t t = 0; t < m; t++) memcpy(&a->nrm[3 * (size_t)j->order[first + t]], &nrm[3 * t], 3 * sizeof *nrm);
    } else {   /* no scratch: the same normals from the input-order rows */
        rs__normals_pca(a->nrm, j->tile->points.xyz, a->nbr, a->k, j->order, first, first + m);
    }
    free(nrm);
    free(pos);
}

/* knn_leaves for the entries [b, e) of the ascending leaf list, one call per run of consecutive
 * leaves. */
static void knn_range(void *user, size_t b, size_t e)
{
    stage_job *j = user;
    while (b < e) {
        size_t r = b + 1;
        while (r < e && j->leaves[r] == j->leaves[r - 1] + 1) r++;
        knn_leaves(j, j->leaves[b], j->leaves[r - 1] + 1);
        b = r;
    }
}

/* Leaves not yet listed (done[leaf] == 0) holding a point with want[i] set, appended to j->leaves
 * (ascending) and marked done; their points become active. */
static void list_leaves(stage_job *j, const uint8_t *want, uint8_t *done, size_t *count)
{
    rs__analysis *a = j->a;
    size_t start = *count, leaves = rs__kd_leaf_count(a->kd);
    for (size_t l = 0; l < leaves; l++) {
        size_t b = rs__kd_leaf_first(a->kd, l), e = rs__kd_leaf_first(a->kd, l + 1);
        for (size_t t = b; !done[l] && t < e; t++)
            if (want[j->order[t]]) j->leaves[(*count)++] = (uint32_t)l, done[l] = 1;
    }
    for (size_t c = start; c < *count; c++)
        for (size_t t = rs__kd_leaf_first(a->kd, j->leaves[c]); t < rs__kd_leaf_first(a->kd, j->leaves[c] + 1); t++)
            a->active[j->order[t]] = 1;
}

/* kNN (and PCA normals) of the points that need them: the leaves holding core points first, then
 * those holding a halo point of some core point's kNN row. Halo points farther out are only fit
 * support (positions): inactive, with h = 0, a zero normal and a row of their own index. A point's
 * row does not depend on which leaves are listed, so neither does the result. h = the kNN radius
 * (kept for halo points, nbhd_range replaces it for core points). k <= n here, so rows are full. */
static int tile_knn(stage_job *j, unsigned threads)
{
    rs__analysis *a = j->a;
    size_t leaves = rs__kd_leaf_count(a->kd), count = 0, listed = 0;
    rs__arena *ar = a->arena;
    j->kth_d2 = rs__arena_array(ar, a->n, sizeof *j->kth_d2);
    j->leaves = rs__arena_array(ar, leaves, sizeof *j->leaves);
    uint8_t *want = rs__arena_calloc(ar, a->n, 1), *done = rs__arena_calloc(ar, leaves, 1);
    int rc = j->kth_d2 && j->leaves && want && done ? 0 : RS_ENOMEM;
    for (size_t i = 0; rc == 0 && i < a->core; i++) want[i] = 1;
    if (rc == 0) list_leaves(j, want, done, &count);
    if (rc == 0) rc = pool_for_polled(j->ctx, threads, count, LEAF_GRAIN, knn_range, j);   /* rows unset if cancelled */
    for (size_t i = 0; rc == 0 && i < a->core; i++)
        for (size_t e = 0; e < a->k; e++) want[a->nbr[i * a->k + e]] = 1;
    listed = count;
    if (rc == 0) list_leaves(j, want, done, &count);
    if (rc == 0 && count > listed) {
        j->leaves += listed;
        rc = pool_for_polled(j->ctx, threads, count - listed, LEAF_GRAIN, knn_range, j);
        j->leaves -= listed;
    }
    for (size_t i = 0; rc == 0 && i < a->n; i++) {
        if (a->active[i]) {
            a->h[i] = (float)sqrt(j->kth_d2[i]);
            continue;
        }
        a->h[i] = 0.0f;
        for (size_t e = 0; e < a->k; e++) a->nbr[i * a->k + e] = (uint32_t)i;
        if (!j->tile->points.normals) a->nrm[3 * i] = a->nrm[3 * i + 1] = a->nrm[3 * i + 2] = 0.0f;
    }
    rs__arena_release(ar, j->kth_d2);
    rs__arena_release(ar, j->leaves);
    rs__arena_release(ar, want);
    rs__arena_release(ar, done);
    j->kth_d2 = NULL, j->leaves = NULL;
    return rc;
}

/* The bend, residual variance and kNN radius of the core points [b, e), each over its 2-ring
 * (rs__weight_ring: its kNN row and those of its active neighbours, on the input-order coordinates). */
static void bend_range(void *user, size_t b, size_t e)
{
    stage_job *j = user;
    rs__analysis *a = j->a;
    const double *xyz = j->tile->points.xyz;
    uint32_t ring[RS__WEIGHT_RING];
    for (size_t i = b; i < e; i++) {
        size_t m = rs__weight_ring(ring, a->nbr, a->k, i, a->active, RS__WEIGHT_RING);
        float c2, s2;
        rs__weight_c2_set(&c2, &s2, xyz, ring, m);
        a->curv[i] = sqrtf(RS_MAX(0.0f, c2));
        a->noise[i] = s2;
        a->radius[i] = a->h[i];   /* still the kNN radius: nbhd_range has not run */
    }
}

/* The weights' inputs (a->curv, a->noise, a->radius) from the kNN rows, before nbhd_range cuts them. */
static int tile_curvedness(stage_job *j, unsigned threads)
{
    rs__analysis *a = j->a;
    a->curv = rs__arena_array(a->arena, a->core, sizeof *a->curv);
    a->radius = rs__arena_array(a->arena, a->core, sizeof *a->radius);
    a->noise = rs__arena_array(a->arena, a->core, sizeof *a->noise);
    int rc = a->curv && a->radius && a->noise ? 0 : RS_ENOMEM;
    if (rc == 0) rc = pool_for_polled(j->ctx, threads, a->core, GRAIN, bend_range, j);
    return rc;
}

static void nbhd_range(void *user, size_t b, size_t e)
{
    stage_job *j = user;
    rs__analysis *a = j->a;
    double cos_cone = cos(j->p->cone_deg * 3.14159265358979323846 / 180.0);
    rs__nbhd_cut(a->nbr, a->nbr_count, a->h, j->tile->points.xyz, a->nrm, j->mp.signed_normals, a->k,
                 cos_cone, j->core_order, b, e);
}

/* The modes of the core points [b, e) of a pool chunk, polling the cancel flag every GRAIN points
 * (not through pool_for_polled: the chunk's iteration count has one slot, chunk_iters[b / GRAIN]). */
static void meanshift_range(void *user, size_t b, size_t e)
{
    stage_job *j = user;
    rs__analysis *a = j->a;
    uint64_t it = 0;
    for (size_t s = b; s < e && !rs__cancelled(j->ctx); s += GRAIN)
        it += rs__meanshift(a->mode_pos, a->mode_nrm, j->tile->points.xyz, a->nrm, a->nbr, a->nbr_count, a->h,
                            a->k, &j->mp, j->core_order, s, RS_MIN(e, s + GRAIN));
    j->chunk_iters[b / GRAIN] += it;
}

/* Allocate the analysis arrays for n points of which core are core points, from arena (NULL: the
 * heap). */
static int analysis_alloc(rs__analysis *a, size_t n, size_t core, size_t k, rs__arena *arena)
{
    memset(a, 0, sizeof *a);
    a->n = n, a->core = core, a->k = k, a->arena = arena;
    a->nrm = rs__arena_array(arena, n, 3 * sizeof(float));
    a->nbr = rs__arena_array(arena, n, k * sizeof(uint32_t));
    a->nbr_count = rs__arena_array(arena, core, 1);
    a->h = rs__arena_array(arena, n, sizeof(float));
    a->active = rs__arena_calloc(arena, n, 1);
    a->mode_pos = rs__arena_array(arena, core, 3 * sizeof(double));
    a->mode_nrm = rs__arena_array(arena, core, 3 * sizeof(float));
    if (!a->nrm || !a->nbr || !a->nbr_count || !a->h || !a->active || !a->mode_pos || !a->mode_nrm)
        return RS_ENOMEM;
    return 0;
}

void rs__analysis_free(rs__analysis *a)
{
    if (!a) return;
    rs__arena *ar = a->arena;
    rs__kd_free(a->kd);
    rs__arena_release(ar, a->nrm), rs__arena_release(ar, a->nbr), rs__arena_release(ar, a->nbr_count);
    rs__arena_release(ar, a->h), rs__arena_release(ar, a->active);
    rs__arena_release(ar, a->mode_pos), rs__arena_release(ar, a->mode_nrm);
    rs__arena_release(ar, a->curv), rs__arena_release(ar, a->radius), rs__arena_release(ar, a->noise);
    memset(a, 0, sizeof *a);
}

/* The mean-shift parameters derived from the user's: the normal bandwidth is the chord of the cone. */
static rs__ms_params ms_params(const rs_params *p, int signed_normals)
{
    rs__ms_params mp;
    mp.sigma_pos = p->sigma_pos;
    mp.sigma_normal = p->sigma_normal;
    mp.h_normal = 2.0 * sin(0.5 * p->cone_deg * 3.14159265358979323846 / 180.0);
    mp.tolerance = p->tolerance;
    mp.max_iter = p->max_iter;
    mp.signed_normals = signed_normals;
    return mp;
}

/* Tree orders of all points and of the core points. */
static int core_order(stage_job *j, size_t n, size_t core)
{
    j->order = rs__kd_order(j->a->kd);
    j->core_order = rs__arena_array(j->a->arena, core, sizeof *j->core_order);
    if (!j->core_order) return RS_ENOMEM;
    size_t c = 0;
    for (size_t t = 0; t < n; t++)
        if (j->order[t] < core) j->core_order[c++] = j->order[t];
    return 0;
}

/* Normals: the input's where given (renormalised), else orientation of the PCA normals of tile_knn. */
static int tile_normals(stage_job *j)
{
    rs__analysis *a = j->a;
    const rs_points *pts = &j->tile->points;
    if (pts->normals) {
        for (size_t i = 0; i < a->n; i++) {
            const float *s = &pts->normals[3 * i];
            float l = sqrtf(s[0] * s[0] + s[1] * s[1] + s[2] * s[2]);
            for (int d = 0; d < 3; d++) a->nrm[3 * i + d] = l > 0 ? s[d] / l : (d == 2);
        }
        return 0;
    }
    return rs__normals_orient(a->nrm, pts->xyz, a->nbr, a->k, a->n, a->active, j->ctx->cancel);
}

int rs__analyze(rs_ctx *ctx, const rs_tile *tile, rs__analysis *a, rs_stage_times *times)
{
    const rs_params *p = &ctx->params;
    size_t n = tile->points.count, core = tile->core_count;
    if (core > n || n >= UINT32_MAX) return rs__ctx_fail(ctx, RS_EPARAM, "tile: bad point counts");
    size_t k = RS_MIN((size_t)p->k, n ? n : 1);
    double t0 = rs__now();
    stage_job j = {ctx, a, tile, p, ms_params(p, tile->points.normals != NULL), NULL, NULL, NULL, NULL, NULL};
    int rc = analysis_alloc(a, n, core, k, ctx->arena);
    if (rc == 0 && n) rc = rs__kd_build_in(&a->kd, tile->points.xyz, n, ctx->arena, ctx->cancel);
    if (rc == 0 && n) rc = core_order(&j, n, core);
    if (rc == 0 && n) rc = tile_knn(&j, p->threads);
    if (rc == 0 && rs__cancelled(ctx)) rc = RS_EINTERRUPTED;
    if (rc == 0 && n) rc = tile_normals(&j);
    double tw = rs__now();   /* the weights' curvedness counts as clustering, where they are used */
    if (rc == 0 && core && rs__size_controlled(p)) rc = tile_curvedness(&j, p->threads);
    tw = rs__now() - tw;
    if (rc == 0 && core) rc = pool_for_polled(ctx, p->threads, core, GRAIN, nbhd_range, &j);   /* rows incomplete if cancelled */
    double t1 = rs__now();
    if (rc == 0 && core) {
        j.chunk_iters = rs__calloc_array(core / GRAIN + 1, sizeof *j.chunk_iters);
        rc = j.chunk_iters ? rs__pool_for(ctx->pool, p->threads, core, GRAIN, meanshift_range, &j) : RS_ENOMEM;
        for (size_t c = 0; rc == 0 && c <= core / GRAIN; c++) a->iterations += j.chunk_iters[c];
        free(j.chunk_iters);
    }
    rs__arena_release(ctx->arena, j.core_order);
    if (rc == 0 && rs__cancelled(ctx)) rc = RS_EINTERRUPTED;
    double t2 = rs__now();
    if (times) times->differential += t1 - t0 - tw, times->iteration += t2 - t1, times->clustering += tw;
    if (rc < 0) {
        rs__analysis_free(a);
        return rs__ctx_fail(ctx, rc, "tile of %zu points: %s", n, rs_strerror(rc));
    }
    return 0;
}

/* ---- the whole tile: sorted copy, analysis, clustering, fit ------------------------------------ */
/* 1 if (x - o) + o gives back every coordinate x of axis d of the n points. */
static int round_trips(const double *xyz, size_t n, int d, double o)
{
    for (size_t i = 0; i < n; i++)
        if ((xyz[3 * i + d] - o) + o != xyz[3 * i + d]) return 0;
    return 1;
}

/* The origin o of the n points' coordinates in the stages: per axis, the centre of their box rounded
 * to a multiple m u of u, the power of two in (2 s, 4 s] for the box's largest side s. A translation
 * by a multiple of u then moves o by as much and leaves x - o as it was (the same real number, so the
 * same double), and the points moved back (+ o) are the input's: where |m| >= 2, |o| >= 2u and
 * |x - o| <= u/2 + s/2 < 3u/4, so x lies within a factor 2 of o and x - o is exact (Sterbenz); where
 * |m| = 1 a point below u/2 in magnitude may lose its last bit, so o = u is kept only if every point
 * comes back (always for coordinates of fewer than 52 significant bits, as float or LAS-integer
 * data), else o = 0 on that axis (which only a cloud near 0 meets, and there it computes as before
 * the origin). m = 0 gives o = 0. */
static void tile_origin(double o[3], const double *xyz, size_t n)
{
    double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY}, side = 0;
    for (size_t i = 0; i < n; i++)
        for (int d = 0; d < 3; d++) lo[d] = RS_MIN(lo[d], xyz[3 * i + d]), hi[d] = RS_MAX(hi[d], xyz[3 * i + d]);
    for (int d = 0; n && d < 3; d++) side = RS_MAX(side, hi[d] - lo[d]);
    int e;
    (void)frexp(side, &e);   /* 2^(e-1) <= side < 2^e */
    double u = ldexp(1.0, e + 1);
    for (int d = 0; d < 3; d++) {
        double m = side > 0 ? nearbyint((lo[d] + 0.5 * (hi[d] - lo[d])) / u) : 0;
        o[d] = m == 0 || (fabs(m) == 1 && !round_trips(xyz, n, d, m * u)) ? 0 : m * u;
    }
}

/* Move the tile's results by o: its points, the core's modes and the splat centres (back to the
 * input's coordinates; exact for the points, see tile_origin). */
static void tile_shift(rs__tile_out *t, const double o[3])
{
    if (o[0] == 0 && o[1] == 0 && o[2] == 0) return;
    for (size_t i = 0; i < t->tile.points.count; i++)
        for (int d = 0; d < 3; d++) t->xyz[3 * i + d] += o[d];
    for (size_t i = 0; i < t->tile.core_count; i++)
        for (int d = 0; d < 3; d++) t->a.mode_pos[3 * i + d] += o[d];
    for (size_t c = 0; c < t->count; c++)
        for (int d = 0; d < 3; d++) t->splats[c].center[d] += o[d];
}

/* t's copy of in with its core and its halo each in Morton order (order.c), relative to the tile's
 * origin (t->origin): the stages' neighbour reads then hit the cache whatever order the points came
 * in, and their arithmetic does not depend on where the tile lies. */
static int sorted_copy(rs__tile_out *t, const rs_tile *in, const uint32_t *classes, volatile const int *cancel)
{
    size_t n = in->points.count, core = in->core_count;
    const float *sn = in->points.normals;
    t->xyz = rs__arena_array(t->arena, n, 3 * sizeof *t->xyz);
    t->nrm = sn ? rs__arena_array(t->arena, n, 3 * sizeof *t->nrm) : NULL;
    t->perm = rs__arena_array(t->arena, n, sizeof *t->perm);
    t->cls = classes ? rs__arena_array(t->arena, RS_MAX(core, (size_t)1), sizeof *t->cls) : NULL;
    if (!t->xyz || (sn && !t->nrm) || !t->perm || (classes && !t->cls)) return RS_ENOMEM;
    RS_TRY(rs__spatial_order(t->perm, in->points.xyz, 0, core, cancel));
    RS_TRY(rs__spatial_order(t->perm + core, in->points.xyz, core, n, cancel));
    tile_origin(t->origin, in->points.xyz, n);
    for (size_t i = 0; i < n; i++) {
        for (int d = 0; d < 3; d++) t->xyz[3 * i + d] = in->points.xyz[3 * (size_t)t->perm[i] + d] - t->origin[d];
        if (sn) memcpy(&t->nrm[3 * i], &sn[3 * (size_t)t->perm[i]], 3 * sizeof *t->nrm);
    }
    for (size_t i = 0; classes && i < core; i++) t->cls[i] = classes[t->perm[i]];
    t->tile.points.xyz = t->xyz;
    t->tile.points.normals = t->nrm;
    t->tile.points.count = n;
    t->tile.core_count = core;
    return 0;
}

int rs__split_modes(uint32_t *order, size_t n, const double *pos, const float *nrm, const rs_params *p,
                    size_t quota, const rs__quota_in *qin, uint32_t **out_starts, size_t *out_count)
{
    if (!rs__size_controlled(p))
        return rs__cluster(order, n, out_starts, out_count, pos, nrm, p, qin ? qin->cls : NULL, qin ? qin->cancel : NULL);
    return rs__cluster_quota(order, n, quota, out_starts, out_count, pos, qin);
}

/* The core modes split into clusters and their splats (refine.c): t->order, t->starts, t->count,
 * t->splats; then everything back in the input's coordinates, and the caller's hook on every
 * cluster, in parallel. */
typedef struct hook_job {
    rs__tile_out *t;
    const rs__tile_opts *opts;
} hook_job;

static void hook_range(void *user, size_t b, size_t e)
{
    hook_job *j = user;
    rs__tile_out *t = j->t;
    for (size_t c = b; c < e; c++)
        t->flags[c] = j->opts->fitted(j->opts->user, t, c, t->order + t->starts[c], t->starts[c + 1] - t->starts[c],
                                      &t->splats[c]);
}

#define HOOK_GRAIN 256   /* clusters per chunk of the hook */

static int tile_clusters(rs_ctx *ctx, rs__tile_out *t, const rs__tile_opts *opts)
{
    size_t core = t->tile.core_count;
    t->order = rs__arena_array(t->arena, core, sizeof *t->order);
    if (!t->order) return RS_ENOMEM;
    for (size_t i = 0; i < core; i++) t->order[i] = (uint32_t)i;
    RS_TRY(rs__tile_clusters(ctx, &t->tile, &t->a, t->cls, t->order, &t->starts, &t->splats, &t->count,
                             opts && opts->keep_weights ? &t->w : NULL));
    tile_shift(t, t->origin);
    t->flags = rs__arena_calloc(t->arena, t->count, 1);
    if (!t->flags) return RS_ENOMEM;
    if (!opts || !opts->fitted) return 0;
    hook_job j = {t, opts};
    return pool_for_polled(ctx, ctx->params.threads, t->count, HOOK_GRAIN, hook_range, &j);
}

int rs__tile_resample(rs_ctx *ctx, const rs_tile *in, const rs__tile_opts *opts, rs__tile_out *out,
                      rs_stage_times *times)
{
    size_t n = in->points.count, core = in->core_count;
    memset(out, 0, sizeof *out);
    out->arena = ctx->arena;
    if (core > n || n >= UINT32_MAX) return rs__ctx_fail(ctx, RS_EPARAM, "tile: bad point counts");
    int rc = sorted_copy(out, in, opts ? opts->classes : NULL, ctx->cancel);
    if (rc < 0) {
        rs__tile_out_free(out);
        return rs__ctx_fail(ctx, rc, "tile of %zu points: %s", n, rs_strerror(rc));
    }
    if (!opts || !opts->keep_perm) rs__arena_release(out->arena, out->perm), out->perm = NULL;   /* n indices less in memory */
    if (opts && opts->sorted) opts->sorted(opts->user);
    rc = rs__analyze(ctx, &out->tile, &out->a, times);
    if (rc < 0) {   /* the message is set */
        rs__tile_out_free(out);
        return rc;
    }
    double t0 = rs__now();
    rc = opts && opts->analysed ? opts->analysed(opts->user, out) : 0;
    if (rc == 0) rc = tile_clusters(ctx, out, opts);
    if (times) times->clustering += rs__now() - t0;
    if (rc < 0) {
        rs__tile_out_free(out);
        return rs__ctx_fail(ctx, rc, "clustering %zu points: %s", core, rs_strerror(rc));
    }
    return 0;
}

void rs__tile_out_free(rs__tile_out *t)
{
    if (!t) return;
    rs__arena *ar = t->arena;
    rs__arena_release(ar, t->xyz), rs__arena_release(ar, t->nrm), rs__arena_release(ar, t->perm);
    rs__arena_release(ar, t->cls);
    rs__analysis_free(&t->a);
    rs__arena_release(ar, t->order), free(t->starts);
    free(t->splats), rs__arena_release(ar, t->flags);
    free(t->w);
    memset(t, 0, sizeof *t);
}
