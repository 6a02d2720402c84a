/* resample.c - rs_resample, the public API of one tile: the tile through rs__tile_resample
 * (pipeline.c), its splats, and each core point's cluster label in the caller's point order. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "pipeline.h"

/* The tile through the pipeline on ctx's threads: workers started for this call (the caller works
 * too), or the pool ctx already has. */
static int resample_pooled(rs_ctx *ctx, const rs_tile *tile, rs__tile_out *t, rs_stage_times *times)
{
    const rs__tile_opts opts = {1, NULL, NULL, NULL, NULL};
    if (ctx->pool || ctx->params.threads <= 1) return rs__tile_resample(ctx, tile, &opts, t, times);
    if (rs__pool_create(&ctx->pool, ctx->params.threads - 1, NULL, NULL) < 0)
        return rs__ctx_fail(ctx, RS_ENOMEM, "cannot start %u threads", ctx->params.threads);
    int rc = rs__tile_resample(ctx, tile, &opts, t, times);
    rs__pool_free(ctx->pool);
    ctx->pool = NULL;
    return rc;
}

int rs_resample(rs_ctx *ctx, const rs_tile *tile, rs_result *out)
{
    rs__tile_out t;
    rs_result r;
    memset(&r, 0, sizeof r);
    /* The caller's coordinates are checked where they enter, as the streaming partition checks its
     * input's: beyond the range, distances overflow and the splats come out NaN. */
    for (size_t i = 0; i < 3 * tile->points.count; i++)
        if (!(fabs(tile->points.xyz[i]) <= RS_COORD_MAX))   /* NaN too */
            return rs__ctx_fail(ctx, RS_ERANGE, "tile: point %zu: coordinate %g is not finite or beyond 1e18",
                                i / 3, tile->points.xyz[i]);
    RS_TRY(resample_pooled(ctx, tile, &t, &r.times));
    r.labels = rs__malloc_array(tile->core_count, sizeof *r.labels);
    if (!r.labels) {
        rs__tile_out_free(&t);
        return rs__ctx_fail(ctx, RS_ENOMEM, "tile of %zu points: %s", tile->points.count, rs_strerror(RS_ENOMEM));
    }
    for (size_t c = 0; c < t.count; c++)
        for (uint32_t m = t.starts[c]; m < t.starts[c + 1]; m++) r.labels[t.perm[t.order[m]]] = (uint32_t)c;
    r.splats = t.splats, r.splat_count = t.count;
    t.splats = NULL;
    rs__tile_out_free(&t);
    *out = r;
    return 0;
}

void rs_result_free(rs_result *r)
{
    if (!r) return;
    free(r->splats), free(r->labels);
    memset(r, 0, sizeof *r);
}
