/* meanshift.c - adaptive-bandwidth mean-shift in joint position/normal space (paper, section 3).
 *
 * The window of point i is its adaptive neighbourhood N(i) with bandwidth h(i); each sample j weighs
 * g1(|p - p_j|^2 / h^2) * g2(|q - q_j|^2 / h_n^2) with Gaussian profiles g(x) = exp(-x / sigma), and
 * (p, q) moves to the weighted mean until a step is below tolerance or the iteration cap is reached. */
#include <math.h>
#include <string.h>

#include "core/core.h"

#define MAX_K 255
#define PREFETCH_AHEAD 4   /* points ahead whose kNN row is prefetched */

/* Four floats in one SSE register (GCC and Clang vectors: element-wise IEEE operations, a scalar
 * operand broadcast). */
typedef float v4f __attribute__((vector_size(16)));

/* Samples of one window in structure-of-arrays form, so the weight loop vectorises, and again one
 * sample a vector, so the weighted sums are two vector sums: lane by lane the scalar sums, term for
 * term (1 * w = w exactly, and the zero lane sums zeros that nothing reads). */
typedef struct window {
    float ox[MAX_K], oy[MAX_K], oz[MAX_K];   /* positions relative to the start point */
    float nx[MAX_K], ny[MAX_K], nz[MAX_K];
    float w[MAX_K];
    v4f pos1[MAX_K];                         /* (1, ox, oy, oz) */
    v4f nrm0[MAX_K];                         /* (nx, ny, nz, 0) (-0 once flipped: never read) */
    size_t m;
} window;

/* exp(-x) for x >= 0 to about 2e-7 relative: 2^-n times a degree-7 polynomial of 2^-f. Branch-free
 * (the caller's loop vectorises) and the same on every machine, unlike libm's expf across versions. */
static RS__INLINE_ALWAYS float exp_neg(float x)
{
    float y = x * 1.44269504f;
    /* y = min(y, 126) on the bits: x is a sum of squares times positive factors, so y >= 0 or NaN.
     * For y >= 0 the order of the unsigned bit patterns is the order of the values, and every NaN
     * (either sign) compares above 126 and goes to 126, as a float y < 126 ? y : 126 does. The
     * integer select keeps the loop free of branches, which a float compare is not without
     * -ffinite-math-only, so the loop vectorises. */
    uint32_t yb;
    memcpy(&yb, &y, sizeof yb);
    yb = yb < 0x42fc0000u ? yb : 0x42fc0000u;   /* 126.0f */
    memcpy(&y, &yb, sizeof y);
    int n = (int)y;
    float f = (y - (float)n) * -0.693147181f;   /* exp(f), f in (-ln 2, 0] */
    float p = 1.0f + f * (1.0f + f * (0.5f + f * (0.166666667f + f * (0.0416666667f +
              f * (0.00833333333f + f * (0.00138888889f + f * 0.000198412698f))))));
    union { float f; int32_t i; } scale;
    scale.i = (127 - n) << 23;
    return p * scale.f;
}

/* Gather the samples of point i, positions relative to p_i so float keeps full precision. */
static RS__INLINE_ALWAYS void gather(window *w, const double *xyz, const float *nrm, const uint32_t *row, size_t m,
                   size_t i)
{
    const double *pi = &xyz[3 * i];
    for (size_t a = 0; a < m; a++) {
        size_t j = row[a];
        w->ox[a] = (float)(xyz[3 * j] - pi[0]);
        w->oy[a] = (float)(xyz[3 * j + 1] - pi[1]);
        w->oz[a] = (float)(xyz[3 * j + 2] - pi[2]);
        w->nx[a] = nrm[3 * j], w->ny[a] = nrm[3 * j + 1], w->nz[a] = nrm[3 * j + 2];
        w->pos1[a] = (v4f){1.0f, w->ox[a], w->oy[a], w->oz[a]};
        w->nrm0[a] = (v4f){w->nx[a], w->ny[a], w->nz[a], 0.0f};
    }
    w->m = m;
}

/* With unsigned normals, flip the samples whose normal opposes q (done once per window: the sign
 * relative to the start normal is the sign relative to every later estimate in the cone). */
static RS__INLINE_ALWAYS void align_window(window *w, const float q[3])
{
    for (size_t a = 0; a < w->m; a++)
        if (w->nx[a] * q[0] + w->ny[a] * q[1] + w->nz[a] * q[2] < 0)
            w->nx[a] = -w->nx[a], w->ny[a] = -w->ny[a], w->nz[a] = -w->nz[a], w->nrm0[a] = -w->nrm0[a];
}

/* One mean-shift step from (p, q); writes the new estimate. Returns 0 if all weights vanished. */
static RS__INLINE_ALWAYS int shift_step(float np[3], float nq[3], window *w, const float p[3], const float q[3],
                      float inv_pos, float inv_nrm)
{
    size_t m = w->m;
    for (size_t a = 0; a < m; a++) {
        float dx = w->ox[a] - p[0], dy = w->oy[a] - p[1], dz = w->oz[a] - p[2];
        float ex = w->nx[a] - q[0], ey = w->ny[a] - q[1], ez = w->nz[a] - q[2];
        w->w[a] = exp_neg((dx * dx + dy * dy + dz * dz) * inv_pos + (ex * ex + ey * ey + ez * ez) * inv_nrm);
    }
    v4f s_wp = {0, 0, 0, 0}, s_q = {0, 0, 0, 0};   /* (sw, sp[0..3)) and (sq[0..3), 0) */
    _Pragma("GCC unroll 4") for (size_t a = 0; a < m; a++) {
        float wt = w->w[a];
        s_wp += wt * w->pos1[a];
        s_q += wt * w->nrm0[a];
    }
    float sw = s_wp[0], sp[3] = {s_wp[1], s_wp[2], s_wp[3]}, sq[3] = {s_q[0], s_q[1], s_q[2]};
    if (!(sw > 0)) return 0;
    float len = sqrtf(sq[0] * sq[0] + sq[1] * sq[1] + sq[2] * sq[2]);
    for (int d = 0; d < 3; d++) {
        np[d] = sp[d] / sw;
        nq[d] = len > 0 ? sq[d] / len : q[d];
    }
    return 1;
}

/* Iterate point i to its mode; returns the iterations used. */
static RS__INLINE_ALWAYS unsigned shift_point(double *out_pos, float *out_nrm, window *w, const double *pi,
                            const float *ni, double h, const rs__ms_params *mp)
{
    float p[3] = {0, 0, 0}, q[3] = {ni[0], ni[1], ni[2]};
    float inv_pos = (float)(1.0 / (h * h * mp->sigma_pos));
    float inv_nrm = (float)(1.0 / (mp->h_normal * mp->h_normal * mp->sigma_normal));
    float tol_p = (float)(mp->tolerance * h), tol_q = (float)mp->tolerance;
    unsigned it = 0;
    if (!mp->signed_normals) align_window(w, q);
    while (it < mp->max_iter) {
        float np[3], nq[3];
        if (!shift_step(np, nq, w, p, q, inv_pos, inv_nrm)) break;
        it++;
        float dp = 0, dq = 0;
        for (int d = 0; d < 3; d++) {
            dp += (np[d] - p[d]) * (np[d] - p[d]);
            dq += (nq[d] - q[d]) * (nq[d] - q[d]);
            p[d] = np[d];
            q[d] = nq[d];
        }
        if (dp <= tol_p * tol_p && dq <= tol_q * tol_q) break;
    }
    for (int d = 0; d < 3; d++) {
        out_pos[d] = pi[d] + p[d];
        out_nrm[d] = q[d];
    }
    return it;
}

RS__CLONES_AVX uint64_t rs__meanshift(double *out_pos, float *out_nrm, const double *xyz, const float *nrm,
                       const uint32_t *nbr, const uint8_t *nbr_count, const float *h, size_t k,
                       const rs__ms_params *mp, const uint32_t *order, size_t begin, size_t end)
{
    window w;
    uint64_t iters = 0;
    for (size_t t = begin; t < end; t++) {
        size_t i = order ? order[t] : t;
        /* The rows are read in tree order, scattered over the row array: fetch a later one now. */
        size_t ahead = t + PREFETCH_AHEAD;
        if (ahead < end) __builtin_prefetch(&nbr[(order ? order[ahead] : ahead) * k]);
        gather(&w, xyz, nrm, &nbr[i * k], nbr_count[i], i);
        iters += shift_point(&out_pos[3 * i], &out_nrm[3 * i], &w, &xyz[3 * i], &nrm[3 * i], h[i], mp);
    }
    return iters;
}
