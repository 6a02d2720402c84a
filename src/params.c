/* params.c - the default parameters (the paper's, with a 5% size target), their range checks, and the context that holds them. */
#include <math.h>
#include <stdio.h>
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

/* Range check of one double field; writes the message and returns RS_EPARAM when out of range. */
static int check_range(double v, double lo, double hi, const char *name, char *msg, size_t size)
{
    if (isfinite(v) && v >= lo && v <= hi) return 0;
    if (msg && size) snprintf(msg, size, "%s must be in [%g, %g], got %g", name, lo, hi, v);
    return RS_EPARAM;
}

int rs_params_check(const rs_params *p, char *msg, size_t size)
{
    RS_TRY(check_range(p->k, 3, 255, "k", msg, size));
    RS_TRY(check_range(p->cone_deg, 0.1, 180, "cone", msg, size));
    RS_TRY(check_range(p->sigma_pos, 1e-3, 1e6, "sigma-pos", msg, size));
    RS_TRY(check_range(p->sigma_normal, 1e-3, 1e6, "sigma-normal", msg, size));
    RS_TRY(check_range(p->threshold, 0, 1e6, "threshold", msg, size));
    RS_TRY(check_range(p->w_pos, 0, 1e6, "w_pos", msg, size));
    RS_TRY(check_range(p->w_normal, 0, 1e6, "w_normal", msg, size));
    RS_TRY(check_range(p->max_cluster, 1, 1e7, "max-cluster", msg, size));
    RS_TRY(check_range(p->max_iter, 1, 1e5, "max-iter", msg, size));
    RS_TRY(check_range(p->tolerance, 1e-12, 1, "tolerance", msg, size));
    RS_TRY(check_range(p->threads, 1, 256, "threads", msg, size));
    RS_TRY(check_range((double)p->target_count, 0, 4294967295.0, "target", msg, size));
    RS_TRY(check_range(p->target_ratio, 0, 1, "ratio", msg, size));
    RS_TRY(check_range(p->max_error, 0, p->max_error_relative ? 1 : 1e300, "max-error", msg, size));
    return 0;
}

int rs_ctx_create(rs_ctx **out, const rs_params *p)
{
    char msg[200];
    if (rs_params_check(p, msg, sizeof msg) < 0) return RS_EPARAM;
    rs_ctx *ctx = calloc(1, sizeof *ctx);
    if (!ctx) return RS_ENOMEM;
    ctx->params = *p;
    *out = ctx;
    return 0;
}

void rs_ctx_free(rs_ctx *ctx) { free(ctx); }

const char *rs_ctx_last_error(const rs_ctx *ctx) { return ctx ? ctx->error : ""; }

const rs_params *rs_ctx_params(const rs_ctx *ctx) { return &ctx->params; }
