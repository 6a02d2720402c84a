/* params.c - the default parameters (the paper's, with a 5% size target), their range checks, and the context that holds them. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "internal.h"

rs_params rs_params_default(void)
{
    rs_params p;
    memset(&p, 0, sizeof p);
    p.k = 16;
    p.cone_deg = 15.0;
    p.sigma_pos = 3.0;
    p.sigma_normal = 10.0;
    p.threshold = 0.10;
    p.w_pos = 0.2;
    p.w_normal = 0.8;
    p.max_cluster = 30;
    p.max_iter = 30;
    p.tolerance = 1e-3;
    p.raw_centroid = 0;
    p.threads = 1;
    p.target_ratio = 0.05;
    return p;
}

/* Range check of one field; on failure ctx's message names it and RS_EPARAM is returned. */
static int check_range(rs_ctx *ctx, double v, double lo, double hi, const char *name)
{
    if (isfinite(v) && v >= lo && v <= hi) return 0;
    return rs__ctx_fail(ctx, RS_EPARAM, "%s must be in [%g, %g], got %g", name, lo, hi, v);
}

/* 0 if every field of p is in range, else RS_EPARAM with ctx's message naming the first one that is not. */
static int check_params(rs_ctx *ctx, const rs_params *p)
{
    RS_TRY(check_range(ctx, p->k, 3, 255, "k"));
    RS_TRY(check_range(ctx, p->cone_deg, 0.1, 180, "cone"));
    RS_TRY(check_range(ctx, p->sigma_pos, 1e-3, 1e6, "sigma-pos"));
    RS_TRY(check_range(ctx, p->sigma_normal, 1e-3, 1e6, "sigma-normal"));
    RS_TRY(check_range(ctx, p->threshold, 0, 1e6, "threshold"));
    RS_TRY(check_range(ctx, p->w_pos, 0, 1e6, "w_pos"));
    RS_TRY(check_range(ctx, p->w_normal, 0, 1e6, "w_normal"));
    RS_TRY(check_range(ctx, p->max_cluster, 1, 1e7, "max-cluster"));
    RS_TRY(check_range(ctx, p->max_iter, 1, 1e5, "max-iter"));
    RS_TRY(check_range(ctx, p->tolerance, 1e-12, 1, "tolerance"));
    RS_TRY(check_range(ctx, p->threads, 1, 256, "threads"));
    RS_TRY(check_range(ctx, (double)p->target_count, 0, 4294967295.0, "target"));
    RS_TRY(check_range(ctx, p->target_ratio, 0, 1, "ratio"));
    RS_TRY(check_range(ctx, p->max_error, 0, p->max_error_relative ? 1 : 1e300, "max-error"));
    return 0;
}

int rs_ctx_create(rs_ctx **out)
{
    if (!out) return RS_EPARAM;
    rs_ctx *ctx = calloc(1, sizeof *ctx);
    if (!ctx) return RS_ENOMEM;
    ctx->params = rs_params_default();
    *out = ctx;
    return 0;
}

int rs_ctx_set_params(rs_ctx *ctx, const rs_params *p)
{
    if (!ctx) return RS_EPARAM;
    if (!p) return rs__ctx_fail(ctx, RS_EPARAM, "rs_ctx_set_params: NULL parameters");
    RS_TRY(check_params(ctx, p));
    ctx->params = *p;
    return 0;
}

void rs_ctx_free(rs_ctx *ctx) { free(ctx); }

const char *rs_ctx_last_error(const rs_ctx *ctx) { return ctx ? ctx->error : ""; }

const rs_params *rs_ctx_params(const rs_ctx *ctx) { return &ctx->params; }
