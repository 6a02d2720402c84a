/* refine.c - clusters and splats of one analysed tile: the paper's splitting rule, or the size-
 * controlled one (issue 10): the core modes are split by weight mass until the tile holds its quota,
 * the clusters are fitted, and, under a maximum error, any cluster with a member farther than the
 * bound from its own splat's disc is split and refitted, round after round. Every per-point and
 * per-cluster result is written in place, so the output does not depend on the thread count. */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "refine.h"

#define GRAIN 2048
#define FIT_GRAIN 256

size_t rs__tile_quota(const rs_params *p, size_t core)
{
    double q = 1;
    if (p->target_count > 0) q = (double)p->target_count;
    else if (p->target_ratio > 0) q = floor(p->target_ratio * (double)core + 0.5);
    if (q > (double)core) q = (double)core;
    return q < 1 ? 1 : (size_t)q;
}

/* The weight stage runs over kd leaves with the batched kNN (rs__kd_knn_leaves, rows as tree
 * positions): first the squared curvedness of every point of a leaf that holds an active point,
 * then, for the leaves holding core points, its median over each core point's k nearest. */
#define LEAF_GRAIN 256

typedef struct weight_job {
    const rs_ctx *ctx;
    const rs__analysis *a;
    const uint32_t *leaves;  /* leaves of the pass */
    float *c2t;              /* n, by tree position */
    float *r, *curv;         /* n, by point index */
    double *kth;             /* n: the leaf kNN's k-th distances (unused) */
    int median;              /* 0: c2 pass, 1: median pass */
    int *status;             /* per chunk */
} weight_job;

static void weight_range(void *user, size_t b, size_t e)
{
    weight_job *j = user;
    const rs__analysis *a = j->a;
    if (rs__cancelled(j->ctx)) return;
    const uint32_t *order = rs__kd_order(a->kd);
    const double *pts = rs__kd_points(a->kd);
    while (b < e) {   /* runs of consecutive leaves */
        size_t l = b + 1;
        while (l < e && j->leaves[l] == j->leaves[l - 1] + 1) l++;
        size_t lb = j->leaves[b], le = j->leaves[l - 1] + 1;
        size_t first = rs__kd_leaf_first(a->kd, lb), m = rs__kd_leaf_first(a->kd, le) - first;
        uint32_t *rows = rs__malloc_array(m, a->k * sizeof *rows);
        float *o1 = rs__malloc_array(m, sizeof *o1), *o2 = rs__malloc_array(m, sizeof *o2);
        if (!rows || !o1 || !o2) {
            j->status[b / LEAF_GRAIN] = RS_ENOMEM;
        } else {
            rs__kd_knn_leaves(a->kd, a->k, lb, le, NULL, j->kth, rows);
            if (!j->median) {
                rs__weight_c2(o1, o2, pts, rows, a->k, m);
                for (size_t t = 0; t < m; t++) j->c2t[first + t] = o1[t], j->r[order[first + t]] = o2[t];
            } else {
                rs__weight_median(o1, j->c2t, rows, a->k, m);
                for (size_t t = 0; t < m; t++)
                    if (order[first + t] < a->core) j->curv[order[first + t]] = o1[t];
            }
        }
        free(rows);
        free(o1);
        free(o2);
        b = l;
    }
}

/* The ascending list of leaves holding a point i with want(i): active (pass 0) or core (pass 1). */
static size_t pass_leaves(uint32_t *out, const rs__analysis *a, int core_only)
{
    const uint32_t *order = rs__kd_order(a->kd);
    size_t count = 0, leaves = rs__kd_leaf_count(a->kd);
    for (size_t l = 0; l < leaves; l++) {
        size_t t = rs__kd_leaf_first(a->kd, l), e = rs__kd_leaf_first(a->kd, l + 1);
        for (; t < e; t++)
            if (core_only ? order[t] < a->core : order[t] < a->core || a->active[order[t]]) break;
        if (t < e) out[count++] = (uint32_t)l;
    }
    return count;
}

static int weight_pass(weight_job *j, uint32_t *leaves, int median)
{
    size_t count = pass_leaves(leaves, j->a, median);
    j->leaves = leaves;
    j->median = median;
    j->status = rs__calloc_array(count / LEAF_GRAIN + 1, sizeof *j->status);
    int rc = j->status ? 0 : RS_ENOMEM;
    if (rc == 0 && count) rc = rs__pool_for(j->ctx->pool, j->ctx->params.threads, count, LEAF_GRAIN, weight_range, j);
    for (size_t c = 0; rc == 0 && c <= count / LEAF_GRAIN; c++) rc = j->status[c];
    if (rc == 0 && rs__cancelled(j->ctx)) rc = RS_EINTERRUPTED;
    free(j->status);
    return rc;
}

int rs__tile_weights(const rs_ctx *ctx, const rs__analysis *a, double *out_w, float *out_r)
{
    size_t core = a->core, n = a->n;
    if (!core) return 0;
    uint32_t *leaves = rs__malloc_array(rs__kd_leaf_count(a->kd), sizeof *leaves);
    weight_job j = {ctx, a, NULL, rs__calloc_array(n, sizeof(float)), rs__calloc_array(n, sizeof(float)),
                    rs__malloc_array(core, sizeof(float)), rs__malloc_array(n, sizeof(double)), 0, NULL};
    int rc = leaves && j.c2t && j.r && j.curv && j.kth ? 0 : RS_ENOMEM;
    if (rc == 0) rc = weight_pass(&j, leaves, 0);
    if (rc == 0) rc = weight_pass(&j, leaves, 1);
    if (rc == 0) {
        memcpy(out_r, j.r, core * sizeof *out_r);
        /* A streaming run's tiles share the floor estimated from its sample; one tile alone uses its own. */
        double floor_c = ctx->weight_floor > 0 ? ctx->weight_floor : rs__weight_floor(j.curv, j.r, core);
        rs__weight_finish(out_w, j.curv, j.r, core, floor_c);
    }
    free(leaves);
    free(j.c2t);
    free(j.r);
    free(j.curv);
    free(j.kth);
    return rc;
}

typedef struct fit_job {
    const rs_ctx *ctx;
    const rs__analysis *a;
    const rs_tile *tile;
    const uint32_t *order, *starts;
    const uint32_t *which;   /* clusters to fit (NULL: all, c = index) */
    rs_splat *splats;
    int *status;             /* per chunk */
} fit_job;

static void fit_range(void *user, size_t b, size_t e)
{
    fit_job *j = user;
    rs__hits hits = {0};
    int rc = rs__cancelled(j->ctx) ? RS_EINTERRUPTED : 0;
    for (size_t t = b; t < e && rc == 0; t++) {
        size_t c = j->which ? j->which[t] : t;
        rc = rs__splat_fit(&j->splats[c], j->a->kd, j->tile->points.xyz, j->a->nrm, j->a->h,
                           j->order + j->starts[c], j->starts[c + 1] - j->starts[c], &j->ctx->params, &hits);
    }
    rs__hits_free(&hits);
    if (rc < 0) j->status[b / FIT_GRAIN] = rc;
}

/* Fit the clusters which[0..n) (which NULL: clusters 0..n-1) into splats. */
static int fit_some(const rs_ctx *ctx, const rs__analysis *a, const rs_tile *tile, const uint32_t *order,
                    const uint32_t *starts, const uint32_t *which, size_t n, rs_splat *splats)
{
    int *status = rs__calloc_array(n / FIT_GRAIN + 1, sizeof *status);
    if (!status) return RS_ENOMEM;
    fit_job j = {ctx, a, tile, order, starts, which, splats, status};
    int rc = rs__pool_for(ctx->pool, ctx->params.threads, n, FIT_GRAIN, fit_range, &j);
    for (size_t c = 0; rc == 0 && c <= n / FIT_GRAIN; c++) rc = status[c];
    free(status);
    return rc;
}

/* A splat is split again when its major semi-axis exceeds STRAY_AXIS times the distance from its
 * centre to the STRAY_K-th nearest point of the tile (it would stand out of the surface's sampling
 * there; the bound is 4 times the 16th). */
#define STRAY_AXIS 3.9
#define STRAY_K 16
#define STRAY_BUDGET 100   /* with a target: at most count / STRAY_BUDGET such splits */

typedef struct check_job {
    const rs_tile *tile;
    const rs__analysis *a;
    const uint32_t *order, *starts;
    const rs_splat *splats;
    double bound;            /* 0: no error bound */
    const uint8_t *fresh;    /* per cluster: fitted since the last check (the others passed it) */
    uint8_t *over;           /* per cluster: 1 a member is farther than bound from the disc, 2 stray */
} check_job;

/* 1 if splat s is too large for the sampling around its centre. */
static int stray(const rs__kdtree *kd, const rs_splat *s)
{
    uint32_t idx[STRAY_K];
    double d2[STRAY_K];
    size_t m = rs__kd_knn(kd, s->center, STRAY_K, idx, d2);
    return m == STRAY_K && s->axis_major > STRAY_AXIS * sqrt(d2[m - 1]);
}

static void check_range(void *user, size_t b, size_t e)
{
    check_job *j = user;
    for (size_t c = b; c < e; c++) {
        uint8_t over = 0;
        if (!j->fresh[c]) {
            j->over[c] = 0;
            continue;
        }
        for (uint32_t m = j->starts[c]; j->bound > 0 && !over && m < j->starts[c + 1]; m++)
            over = rs__splat_disc_dist(&j->splats[c], &j->tile->points.xyz[3 * (size_t)j->order[m]]) > j->bound;
        if (!over && stray(j->a->kd, &j->splats[c])) over = 2;
        j->over[c] = j->starts[c + 1] - j->starts[c] > 1 ? over : 0;
    }
}

/* The error bound in model units: max_error, or times the diagonal of the core points' box. */
static double error_bound(const rs_params *p, const rs_tile *tile)
{
    if (!p->max_error_relative) return p->max_error;
    double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY}, d2 = 0;
    for (size_t i = 0; i < tile->core_count; i++)
        for (int d = 0; d < 3; d++) {
            lo[d] = RS_MIN(lo[d], tile->points.xyz[3 * i + d]);
            hi[d] = RS_MAX(hi[d], tile->points.xyz[3 * i + d]);
        }
    for (int d = 0; tile->core_count && d < 3; d++) d2 += (hi[d] - lo[d]) * (hi[d] - lo[d]);
    return p->max_error * sqrt(d2);
}

/* One round of the refinement: split the clusters with a member farther than bound from their disc
 * (bound > 0) or a stray splat, refit their halves. *done is set when there was none. */
static int refine_round(const rs_ctx *ctx, const rs_tile *tile, const rs__analysis *a, uint32_t *order,
                        uint32_t **starts, rs_splat **splats, size_t *count, double bound, size_t *stray_budget,
                        uint8_t **fresh, int *done)
{
    size_t old = *count, nover = 0;
    uint8_t *over = rs__malloc_array(old, 1), *nf = NULL;
    if (!over) return RS_ENOMEM;
    check_job cj = {tile, a, order, *starts, *splats, bound, *fresh, over};
    int rc = rs__pool_for(ctx->pool, ctx->params.threads, old, FIT_GRAIN, check_range, &cj);
    for (size_t c = 0; c < old; c++) {
        if (over[c] == 2 && *stray_budget == 0) over[c] = 0;
        else if (over[c] == 2) --*stray_budget;
        nover += over[c] != 0;
    }
    *done = nover == 0;
    rs_splat *ns = NULL;
    uint32_t *which = NULL;
    if (rc == 0 && nover) rc = rs__cluster_split(order, starts, count, over, a->mode_pos);
    if (rc == 0 && nover) {
        ns = rs__malloc_array(*count, sizeof *ns);
        nf = rs__calloc_array(*count, 1);
        which = rs__malloc_array(2 * nover, sizeof *which);
        rc = ns && nf && which ? 0 : RS_ENOMEM;
    }
    size_t w = 0;
    for (size_t c = 0, k = 0; rc == 0 && nover && c < old; c++) {
        if (!over[c]) {
            ns[k++] = (*splats)[c];
            continue;
        }
        nf[k] = nf[k + 1] = 1;
        which[w++] = (uint32_t)k++;
        which[w++] = (uint32_t)k++;
    }
    if (rc == 0 && nover) rc = fit_some(ctx, a, tile, order, *starts, which, w, ns);
    if (rc == 0 && nover) {
        free(*splats);
        *splats = ns;
        ns = NULL;
        free(*fresh);
        *fresh = nf;
        nf = NULL;
    }
    free(ns);
    free(nf);
    free(which);
    free(over);
    return rc;
}

void rs__params_for_tiles(rs_params *p, uint64_t points, double diagonal)
{
    if (p->target_count > 0 && points > 0)
        p->target_ratio = RS_MIN(1.0, (double)p->target_count / (double)points), p->target_count = 0;
    if (p->max_error > 0 && p->max_error_relative) p->max_error *= diagonal, p->max_error_relative = 0;
}

int rs__tile_cluster(const rs_ctx *ctx, const rs_tile *tile, const rs__analysis *a, uint32_t *order,
                     uint32_t **out_starts, size_t *out_count)
{
    const rs_params *p = &ctx->params;
    if (!rs__size_controlled(p))
        return rs__split_modes(order, a->core, a->mode_pos, a->mode_nrm, p, 0, NULL, out_starts, out_count);
    double *w = rs__malloc_array(a->core, sizeof *w);
    float *r = rs__malloc_array(a->core, sizeof *r);
    int rc = w && r ? rs__tile_weights(ctx, a, w, r) : RS_ENOMEM;
    rs__quota_in in = {w, tile->points.xyz, r, a->k};
    if (rc == 0)
        rc = rs__split_modes(order, a->core, a->mode_pos, a->mode_nrm, p, rs__tile_quota(p, a->core), &in,
                             out_starts, out_count);
    free(w);
    free(r);
    return rc;
}

int rs__tile_clusters(const rs_ctx *ctx, const rs_tile *tile, const rs__analysis *a, uint32_t *order,
                      uint32_t **out_starts, rs_splat **out_splats, size_t *out_count)
{
    const rs_params *p = &ctx->params;
    size_t count = 0;
    uint32_t *starts = NULL;
    rs_splat *splats = NULL;
    int rc = rs__tile_cluster(ctx, tile, a, order, &starts, &count);
    if (rc == 0) rc = (splats = rs__malloc_array(count, sizeof *splats)) ? 0 : RS_ENOMEM;
    if (rc == 0) rc = fit_some(ctx, a, tile, order, starts, NULL, count, splats);
    double bound = p->max_error > 0 ? error_bound(p, tile) : 0;
    /* Stray splats left by the quota (rare: oversize sets are split first) are split again within 1%
     * of the count, so a target still holds; under a maximum error alone, all of them. */
    size_t stray_budget = p->target_count > 0 || p->target_ratio > 0 ? count / STRAY_BUDGET : SIZE_MAX;
    uint8_t *fresh = NULL;
    int done = !rs__size_controlled(p);
    if (rc == 0 && !done) rc = (fresh = rs__malloc_array(count, 1)) ? 0 : RS_ENOMEM;
    if (fresh) memset(fresh, 1, count);
    while (rc == 0 && !done)
        rc = refine_round(ctx, tile, a, order, &starts, &splats, &count, bound, &stray_budget, &fresh, &done);
    free(fresh);
    if (rc < 0) {
        free(starts);
        free(splats);
        return rc;
    }
    *out_starts = starts;
    *out_splats = splats;
    *out_count = count;
    return 0;
}
