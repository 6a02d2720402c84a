/* meanshift.c - adaptive-bandwidth mean-shift in joint position/normal space (paper, section 3).
 *
 * The window of point i is its adaptive neighbourhood N(i) with bandwidth h(i); each sample j weighs
 * g1(|p - p_j|^2 / h^2) * g2(|q - q_j|^2 / h_n^2) with Gaussian profiles g(x) = exp(-x / sigma), and
 * (p, q) moves to the weighted mean until a step is below tolerance or the iteration cap is reached. */
#include <math.h>

#include "internal.h"

#define MAX_K 255

typedef struct window {
    float off[MAX_K][3];   /* sample positions relative to the start point */
    float nrm[MAX_K][3];
    size_t m;
} window;

/* Gather the samples of point i, positions relative to p_i so float keeps full precision. */
static void gather(window *w, const double *xyz, const float *nrm, const uint32_t *row, size_t m,
                   size_t i)
{
    const double *pi = &xyz[3 * i];
    for (size_t a = 0; a < m; a++) {
        size_t j = row[a];
        for (int d = 0; d < 3; d++) {
            w->off[a][d] = (float)(xyz[3 * j + d] - pi[d]);
            w->nrm[a][d] = nrm[3 * j + d];
        }
    }
    w->m = m;
}

/* One mean-shift step from (p, q); writes the new estimate. Returns 0 if all weights vanished. */
static int shift_step(float np[3], float nq[3], const window *w, const float p[3], const float q[3],
                      float inv_pos, float inv_nrm, int signed_normals)
{
    float sw = 0, sp[3] = {0, 0, 0}, sq[3] = {0, 0, 0};
    for (size_t a = 0; a < w->m; a++) {
        const float *o = w->off[a], *n = w->nrm[a];
        float s = 1.0f;
        if (!signed_normals && n[0] * q[0] + n[1] * q[1] + n[2] * q[2] < 0) s = -1.0f;
        float dx = o[0] - p[0], dy = o[1] - p[1], dz = o[2] - p[2];
        float ex = s * n[0] - q[0], ey = s * n[1] - q[1], ez = s * n[2] - q[2];
        float wt = expf(-(dx * dx + dy * dy + dz * dz) * inv_pos - (ex * ex + ey * ey + ez * ez) * inv_nrm);
        sw += wt;
        for (int d = 0; d < 3; d++) {
            sp[d] += wt * o[d];
            sq[d] += wt * s * n[d];
        }
    }
    if (!(sw > 0)) return 0;
    float len = sqrtf(sq[0] * sq[0] + sq[1] * sq[1] + sq[2] * sq[2]);
    for (int d = 0; d < 3; d++) {
        np[d] = sp[d] / sw;
        nq[d] = len > 0 ? sq[d] / len : q[d];
    }
    return 1;
}

/* Iterate point i to its mode; returns the iterations used. */
static unsigned shift_point(double *out_pos, float *out_nrm, const window *w, const double *pi,
                            const float *ni, double h, const rs__ms_params *mp)
{
    float p[3] = {0, 0, 0}, q[3] = {ni[0], ni[1], ni[2]};
    float inv_pos = (float)(1.0 / (h * h * mp->sigma_pos));
    float inv_nrm = (float)(1.0 / (mp->h_normal * mp->h_normal * mp->sigma_normal));
    float tol_p = (float)(mp->tolerance * h), tol_q = (float)mp->tolerance;
    unsigned it = 0;
    while (it < mp->max_iter) {
        float np[3], nq[3];
        if (!shift_step(np, nq, w, p, q, inv_pos, inv_nrm, mp->signed_normals)) break;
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

uint64_t rs__meanshift(double *out_pos, float *out_nrm, const double *xyz, const float *nrm,
                       const uint32_t *nbr, const uint8_t *nbr_count, const float *h, size_t k,
                       const rs__ms_params *mp, const uint32_t *order, size_t begin, size_t end)
{
    window w;
    uint64_t iters = 0;
    for (size_t t = begin; t < end; t++) {
        size_t i = order ? order[t] : t;
        gather(&w, xyz, nrm, &nbr[i * k], nbr_count[i], i);
        iters += shift_point(&out_pos[3 * i], &out_nrm[3 * i], &w, &xyz[3 * i], &nrm[3 * i], h[i], mp);
    }
    return iters;
}
