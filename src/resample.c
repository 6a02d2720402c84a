/* resample.c - rs_resample: the tile copied in spatial order (order.c), its analysis (pipeline.c),
 * the hierarchical splitting of its core modes, and one splat per cluster, fitted in parallel over
 * clusters; labels are mapped back to the caller's point order. */
#include <stdlib.h>
#include <string.h>

#include "pipeline.h"

typedef struct fit_job {
    const rs_ctx *ctx;
    const rs__analysis *a;
    const rs_tile *tile;
    const rs_params *p;
    const uint32_t *order, *starts;
    rs_splat *splats;
    int *status;           /* per chunk of clusters */
    size_t chunk;
} fit_job;

#define FIT_GRAIN 256

static void fit_range(void *user, size_t b, size_t e)
{
    fit_job *j = user;
    rs__hits hits = {0};
    int rc = rs__cancelled(j->ctx) ? RS_EINTERRUPTED : 0;
    for (size_t c = b; c < e && rc == 0; c++)
        rc = rs__splat_fit(&j->splats[c], j->a->kd, j->tile->points.xyz, j->a->nrm, j->a->h,
                           j->order + j->starts[c], j->starts[c + 1] - j->starts[c], j->p, &hits);
    rs__hits_free(&hits);
    if (rc < 0) j->status[b / FIT_GRAIN] = rc;
}

/* Splats for every cluster of the permuted core indices order with offsets starts. */
static int fit_all(const rs_ctx *ctx, rs_splat *splats, const rs__analysis *a, const rs_tile *tile,
                   const rs_params *p, const uint32_t *order, const uint32_t *starts, size_t count)
{
    int *status = rs__calloc_array(count / FIT_GRAIN + 1, sizeof *status);
    if (!status) return RS_ENOMEM;
    fit_job j = {ctx, a, tile, p, order, starts, splats, status, FIT_GRAIN};
    int rc = rs__parallel_for(p->threads, count, FIT_GRAIN, fit_range, &j);
    for (size_t c = 0; rc == 0 && c <= count / FIT_GRAIN; c++) rc = status[c];
    free(status);
    return rc;
}

/* Resample a tile whose points are already in a coherent order. */
static int resample_ordered(rs_ctx *ctx, const rs_tile *tile, rs_result *out)
{
    rs__analysis a;
    rs_result r;
    uint32_t *order = NULL, *starts = NULL;
    size_t count = 0, core = tile->core_count;
    memset(&r, 0, sizeof r);
    RS_TRY(rs__analyze(ctx, tile, &a, &r.times));
    double t0 = rs__now();
    int rc = RS_ENOMEM;
    order = rs__malloc_array(core, sizeof *order);
    r.labels = rs__malloc_array(core, sizeof *r.labels);
    if (!order || !r.labels) goto fail;
    for (size_t i = 0; i < core; i++) order[i] = (uint32_t)i;
    rc = rs__cluster(order, core, &starts, &count, a.mode_pos, a.mode_nrm, &ctx->params);
    if (rc < 0) goto fail;
    rc = RS_ENOMEM;
    r.splats = rs__malloc_array(count, sizeof *r.splats);
    if (!r.splats) goto fail;
    rc = fit_all(ctx, r.splats, &a, tile, &ctx->params, order, starts, count);
    if (rc < 0) goto fail;
    for (size_t c = 0; c < count; c++)
        for (uint32_t m = starts[c]; m < starts[c + 1]; m++) r.labels[order[m]] = (uint32_t)c;
    r.splat_count = count;
    r.times.clustering += rs__now() - t0;
    free(order);
    free(starts);
    rs__analysis_free(&a);
    *out = r;
    return 0;
fail:
    free(order);
    free(starts);
    rs__analysis_free(&a);
    rs_result_free(&r);
    return rs__ctx_fail(ctx, rc, "clustering %zu points: %s", core, rs_strerror(rc));
}

/* Copy of tile with its core and its halo each in Morton order; perm[t] = tile index of copy index t. */
static int sorted_copy(const rs_tile *tile, rs_tile *out, double **xyz, float **nrm, uint32_t **perm)
{
    size_t n = tile->points.count, core = tile->core_count;
    const float *sn = tile->points.normals;
    *xyz = rs__malloc_array(n, 3 * sizeof **xyz);
    *nrm = sn ? rs__malloc_array(n, 3 * sizeof **nrm) : NULL;
    *perm = rs__malloc_array(n, sizeof **perm);
    if (!*xyz || (sn && !*nrm) || !*perm) return RS_ENOMEM;
    RS_TRY(rs__spatial_order(*perm, tile->points.xyz, 0, core));
    RS_TRY(rs__spatial_order(*perm + core, tile->points.xyz, core, n));
    for (size_t t = 0; t < n; t++) {
        memcpy(&(*xyz)[3 * t], &tile->points.xyz[3 * (size_t)(*perm)[t]], 3 * sizeof **xyz);
        if (sn) memcpy(&(*nrm)[3 * t], &sn[3 * (size_t)(*perm)[t]], 3 * sizeof **nrm);
    }
    out->points.xyz = *xyz;
    out->points.normals = *nrm;
    out->points.count = n;
    out->core_count = core;
    return 0;
}

int rs_resample(rs_ctx *ctx, const rs_tile *tile, rs_result *out)
{
    double *xyz = NULL;
    float *nrm = NULL;
    uint32_t *perm = NULL, *labels = NULL;
    rs_tile sorted;
    rs_result r;
    if (tile->core_count > tile->points.count || tile->points.count >= UINT32_MAX)
        return rs__ctx_fail(ctx, RS_EPARAM, "tile: bad point counts");
    int rc = sorted_copy(tile, &sorted, &xyz, &nrm, &perm);
    if (rc == 0) rc = resample_ordered(ctx, &sorted, &r);
    else rs__ctx_fail(ctx, rc, "tile of %zu points: %s", tile->points.count, rs_strerror(rc));
    if (rc == 0) {
        labels = rs__malloc_array(tile->core_count, sizeof *labels);
        if (labels) {
            for (size_t t = 0; t < tile->core_count; t++) labels[perm[t]] = r.labels[t];
            free(r.labels);
            r.labels = labels;
            *out = r;
        } else {
            rs_result_free(&r);
            rc = rs__ctx_fail(ctx, RS_ENOMEM, "tile of %zu points: %s", tile->points.count, rs_strerror(RS_ENOMEM));
        }
    }
    free(xyz);
    free(nrm);
    free(perm);
    return rc;
}

void rs_result_free(rs_result *r)
{
    if (!r) return;
    free(r->splats);
    free(r->labels);
    memset(r, 0, sizeof *r);
}
