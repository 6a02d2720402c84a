/* resample.c - rs_resample, the public API of one tile: the tile through rs__tile_resample
 * (pipeline.c), its splats, each core point's cluster label in the caller's point order, and with
 * rs_resample_attrs each splat's attribute row (class-pure clusters where a classification is given). */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "pipeline.h"

/* The tile through the pipeline on ctx's threads: workers started for this call (the caller works
 * too), or the pool ctx already has. */
static int resample_pooled(rs_ctx *ctx, const rs_tile *tile, const uint32_t *classes, rs__tile_out *t,
                           rs_stage_times *times)
{
    const rs__tile_opts opts = {1, NULL, NULL, NULL, NULL, classes, 0};
    if (ctx->pool || ctx->params.threads <= 1) return rs__tile_resample(ctx, tile, &opts, t, times);
    if (rs__pool_create(&ctx->pool, ctx->params.threads - 1, NULL, NULL) < 0)
        return rs__ctx_fail(ctx, RS_ENOMEM, "cannot start %u threads", ctx->params.threads);
    int rc = rs__tile_resample(ctx, tile, &opts, t, times);
    rs__pool_free(ctx->pool);
    ctx->pool = NULL;
    return rc;
}

/* Each splat's attribute row from its cluster's core points' rows (in the caller's order: perm). */
static int splat_attrs(const rs__tile_out *t, const rs_attr_schema *schema, const unsigned char *attrs, void **out)
{
    size_t most = 0;
    for (size_t c = 0; c < t->count; c++) most = RS_MAX(most, (size_t)(t->starts[c + 1] - t->starts[c]));
    unsigned char *rows = rs__malloc_array(RS_MAX(t->count, (size_t)1), schema->stride);
    const unsigned char **mem = rs__malloc_array(RS_MAX(most, (size_t)1), sizeof *mem);
    double *scratch = rs__malloc_array(RS_MAX(most, (size_t)1), sizeof *scratch);
    int rc = rows && mem && scratch ? 0 : RS_ENOMEM;
    for (size_t c = 0; rc == 0 && c < t->count; c++) {
        size_t m = 0;
        for (uint32_t k = t->starts[c]; k < t->starts[c + 1]; k++) mem[m++] = attrs + (size_t)t->perm[t->order[k]] * schema->stride;
        rs__attr_reduce(schema, rows + c * schema->stride, mem, m, scratch);
    }
    free(mem);
    free(scratch);
    if (rc < 0) free(rows);
    else *out = rows;
    return rc;
}

int rs_resample(rs_ctx *ctx, const rs_tile *tile, rs_result *out)
{
    return rs_resample_attrs(ctx, tile, NULL, NULL, out);
}

int rs_resample_attrs(rs_ctx *ctx, const rs_tile *tile, const rs_attr_schema *schema, const void *attrs,
                      rs_result *out)
{
    if (!ctx) return RS_EPARAM;
    if (!tile || !out) return rs__ctx_fail(ctx, RS_EPARAM, "rs_resample: NULL argument");
    int with_attrs = schema && schema->count;
    if (with_attrs && (!attrs || schema->count > RS_ATTR_MAX))
        return rs__ctx_fail(ctx, RS_EPARAM, "rs_resample_attrs: attribute rows missing or schema too large");
    rs__tile_out t;
    rs_result r;
    memset(&r, 0, sizeof r);
    /* The caller's coordinates are checked where they enter, as the streaming partition checks its
     * input's: beyond the range, distances overflow and the splats come out NaN. */
    for (size_t i = 0; i < 3 * tile->points.count; i++)
        if (!(fabs(tile->points.xyz[i]) <= RS_COORD_MAX))   /* NaN too */
            return rs__ctx_fail(ctx, RS_ERANGE, "tile: point %zu: coordinate %g is not finite or beyond 1e18",
                                i / 3, tile->points.xyz[i]);
    /* A classification among the attributes keeps the clusters class-pure (pipeline.h). */
    uint32_t *classes = NULL;
    if (with_attrs && rs__attr_class_keys(schema, attrs, tile->core_count, &classes) < 0)
        return rs__ctx_fail(ctx, RS_ENOMEM, "tile of %zu points: %s", tile->points.count, rs_strerror(RS_ENOMEM));
    int rc = resample_pooled(ctx, tile, classes, &t, &r.times);
    free(classes);
    RS_TRY(rc);
    r.labels = rs__malloc_array(tile->core_count, sizeof *r.labels);
    if (!r.labels) {
        rs__tile_out_free(&t);
        return rs__ctx_fail(ctx, RS_ENOMEM, "tile of %zu points: %s", tile->points.count, rs_strerror(RS_ENOMEM));
    }
    for (size_t c = 0; c < t.count; c++)
        for (uint32_t m = t.starts[c]; m < t.starts[c + 1]; m++) r.labels[t.perm[t.order[m]]] = (uint32_t)c;
    if (with_attrs && splat_attrs(&t, schema, attrs, &r.attrs) < 0) {
        free(r.labels);
        rs__tile_out_free(&t);
        return rs__ctx_fail(ctx, RS_ENOMEM, "tile of %zu points: %s", tile->points.count, rs_strerror(RS_ENOMEM));
    }
    r.splats = t.splats, r.splat_count = t.count;
    t.splats = NULL;
    rs__tile_out_free(&t);
    *out = r;
    return 0;
}

void rs_result_free(rs_result *r)
{
    if (!r) return;
    free(r->splats), free(r->labels), free(r->attrs);
    memset(r, 0, sizeof *r);
}
