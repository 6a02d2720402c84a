/* resample.c - rs_resample, the public API of one tile: the tile through rs__tile_resample
 * (pipeline.c), its splats, and each core point's cluster label in the caller's point order. */
#include <stdlib.h>
#include <string.h>

#include "pipeline.h"

int rs_resample(rs_ctx *ctx, const rs_tile *tile, rs_result *out)
{
    rs__tile_out t;
    rs_result r;
    memset(&r, 0, sizeof r);
    const rs__tile_opts opts = {1, NULL, NULL, NULL, NULL};
    RS_TRY(rs__tile_resample(ctx, tile, &opts, &t, &r.times));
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
