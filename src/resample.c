/* resample.c - rs_resample: a tile's analysis (pipeline.c), the hierarchical splitting of its core
 * modes, and one splat per cluster, fitted in parallel over clusters. */
#include <stdlib.h>
#include <string.h>

#include "internal.h"

typedef struct fit_job {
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
    int rc = 0;
    for (size_t c = b; c < e && rc == 0; c++)
        rc = rs__splat_fit(&j->splats[c], j->a->kd, j->tile->points.xyz, j->a->nrm, j->a->h,
                           j->order + j->starts[c], j->starts[c + 1] - j->starts[c], j->p, &hits);
    rs__hits_free(&hits);
    if (rc < 0) j->status[b / FIT_GRAIN] = rc;
}

/* Splats for every cluster of the permuted core indices order with offsets starts. */
static int fit_all(rs_splat *splats, const rs__analysis *a, const rs_tile *tile, const rs_params *p,
                   const uint32_t *order, const uint32_t *starts, size_t count)
{
    int *status = rs__calloc_array(count / FIT_GRAIN + 1, sizeof *status);
    if (!status) return RS_ENOMEM;
    fit_job j = {a, tile, p, order, starts, splats, status, FIT_GRAIN};
    int rc = rs__parallel_for(p->threads, count, FIT_GRAIN, fit_range, &j);
    for (size_t c = 0; rc == 0 && c <= count / FIT_GRAIN; c++) rc = status[c];
    free(status);
    return rc;
}

int rs_resample(rs_ctx *ctx, const rs_tile *tile, rs_result *out)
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
    rc = fit_all(r.splats, &a, tile, &ctx->params, order, starts, count);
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

void rs_result_free(rs_result *r)
{
    if (!r) return;
    free(r->splats);
    free(r->labels);
    memset(r, 0, sizeof *r);
}
