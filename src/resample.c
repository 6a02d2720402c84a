/* resample.c - rs_resample: the tile copied in spatial order (order.c), its analysis (pipeline.c),
 * its clusters and their splats (refine.c); labels are mapped back to the caller's point order. */
#include <stdlib.h>
#include <string.h>

#include "refine.h"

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
    rc = rs__tile_clusters(ctx, tile, &a, order, &starts, &r.splats, &count);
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
