/* fuzz_resample.c - the resampling core (rs_resample: kNN, normals, neighbourhoods, mean-shift,
 * clustering, splat fit) on tiny clouds decoded from the input: a 5-byte header (flags, k, scale,
 * offset, halo) then up to 32 points of three int16 coordinates (and three int8 normal components
 * when flag 1 is set). Duplicates, collinear and coplanar sets, spans from 2^-60 to 2^60 and far
 * offsets all come from the bytes. Every splat must be finite, every core point in one splat.
 * Cheap per execution (a fuzzer's depth is executions): 32 points reach every stage's cases (k up to
 * 16 neighbours, clusters of up to 30 modes: a split or none), and the mean-shift runs 1 to 8
 * iterations (flag bits 4-6) instead of 30, the later ones repeating the first's arithmetic. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fuzz/fuzz.h"

#define MAX_POINTS 32
#define HEADER 5

/* Parameters from the header's flag and k bytes. */
static rs_params params_of(const uint8_t *h)
{
    rs_params p = rs_params_default();
    p.k = 3 + h[1] % 14u;
    p.raw_centroid = (h[0] >> 1) & 1;
    p.max_iter = 1 + ((h[0] >> 4) & 7u);
    switch ((h[0] >> 2) & 3) {
    case 0: break;                                        /* default ratio */
    case 1: p.target_count = 1 + h[1] % 16u; break;
    case 2: p.target_ratio = 0; break;                    /* the paper's threshold rule */
    default: p.max_error = 0.01 + (h[1] >> 4) * 0.02, p.max_error_relative = 1; break;
    }
    return p;
}

/* Every splat finite, its normal unit, every core point labelled with a splat that counts it. */
static void check_result(const rs_result *r, size_t core)
{
    RS_FUZZ_CHECK(r->splat_count <= core, "more splats than core points");
    uint64_t total = 0;
    for (size_t i = 0; i < r->splat_count; i++) {
        const rs_splat *s = &r->splats[i];
        for (int k = 0; k < 3; k++)
            RS_FUZZ_CHECK(isfinite(s->center[k]) && isfinite(s->normal[k]) && isfinite(s->major[k]),
                          "a splat's centre, normal or axis is not finite");
        RS_FUZZ_CHECK(isfinite(s->radius) && isfinite(s->axis_major) && isfinite(s->axis_minor) &&
                          isfinite(s->k1) && isfinite(s->k2),
                      "a splat's radius, axes or curvatures are not finite");
        RS_FUZZ_CHECK(s->radius >= 0 && s->axis_major >= 0 && s->axis_minor >= 0, "a negative splat axis");
        double len = sqrt((double)s->normal[0] * s->normal[0] + (double)s->normal[1] * s->normal[1] +
                          (double)s->normal[2] * s->normal[2]);
        RS_FUZZ_CHECK(fabs(len - 1) < 1e-3, "a splat normal is not of unit length");
        RS_FUZZ_CHECK(s->point_count >= 1, "an empty splat");
        total += s->point_count;
    }
    RS_FUZZ_CHECK(total == core, "the splats do not count every core point once");
    for (size_t i = 0; i < core; i++) RS_FUZZ_CHECK(r->labels[i] < r->splat_count, "a label out of range");
}

RS_FUZZ_TARGET(resample)
{
    if (size < HEADER) return -1;
    int with_normals = data[0] & 1;
    size_t stride = with_normals ? 9 : 6, n = (size - HEADER) / stride;
    if (n > MAX_POINTS) n = MAX_POINTS;
    double xyz[3 * MAX_POINTS];
    float nrm[3 * MAX_POINTS];
    double scale = ldexp(1.0, (int)(int8_t)data[2] % 61), offset = ldexp((double)(int8_t)data[3], 40);
    for (size_t i = 0; i < n; i++) {
        const uint8_t *b = data + HEADER + i * stride;
        for (int k = 0; k < 3; k++) {
            xyz[3 * i + k] = (double)(int16_t)(b[2 * k] | b[2 * k + 1] << 8) * scale + offset;
            if (with_normals) nrm[3 * i + k] = (float)(int8_t)b[6 + k] / 127.0f;
        }
    }
    rs_ctx *ctx;
    if (rs_ctx_create(&ctx) < 0) return 0;
    rs_params p = params_of(data);
    if (rs_ctx_set_params(ctx, &p) == 0) {
        const rs_tile tile = {{xyz, with_normals ? nrm : NULL, n}, n - data[4] % (n + 1)};
        rs_result r;
        int rc = rs_resample(ctx, &tile, &r);
        if (rc == 0) check_result(&r, tile.core_count);
        else RS_FUZZ_CHECK(rs_ctx_last_error(ctx)[0] != '\0', "rs_resample failed without a message");
        if (rc == 0) rs_result_free(&r);
    }
    rs_ctx_free(ctx);
    return 0;
}
