/* cluster.c - top-down binary splitting of the mean-shift modes (paper, section 4.1).
 *
 * A set is split while it holds more than max_cluster modes or its variation
 * w_pos * D_pos + w_normal * D_nrm exceeds the threshold. Both come from covariance analysis of the
 * modes: D_pos = 3 l0 / (l0 + l1 + l2), the variance across the surface relative to the mean variance
 * per axis (l0 <= l1 <= l2 eigenvalues of the position covariance; 0 flat, 1 isotropic clump);
 * D_nrm = sqrt(tr C_n / 2) = sqrt((1 - |mean normal|^2) / 2), the RMS tilt of the unit normals per
 * tangent axis in radians (0 parallel, 1/sqrt 2 cancelling). README.md gives the measurements behind
 * these scales. A set is cut by the plane through its centroid normal to its major axis. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "core/core.h"

/* Mean and covariance of the mode positions idx[0..n), relative to the first one. */
static void position_moments(const double *pos, const uint32_t *idx, size_t n, double mean[3],
                             double cov[9])
{
    const double *o = &pos[3 * (size_t)idx[0]];
    double s[3] = {0, 0, 0}, ss[9] = {0};
    for (size_t a = 0; a < n; a++) {
        const double *p = &pos[3 * (size_t)idx[a]];
        double d[3] = {p[0] - o[0], p[1] - o[1], p[2] - o[2]};
        for (int r = 0; r < 3; r++) {
            s[r] += d[r];
            for (int c = r; c < 3; c++) ss[r * 3 + c] += d[r] * d[c];   /* upper triangle */
        }
    }
    for (int r = 1; r < 3; r++)
        for (int c = 0; c < r; c++) ss[r * 3 + c] = ss[c * 3 + r];
    for (int r = 0; r < 3; r++) mean[r] = s[r] / (double)n;
    for (int r = 0; r < 3; r++)
        for (int c = 0; c < 3; c++) cov[r * 3 + c] = ss[r * 3 + c] / (double)n - mean[r] * mean[c];
    for (int r = 0; r < 3; r++) mean[r] += o[r];
}

double rs__variation(const double *pos, const float *nrm, const uint32_t *idx, size_t n,
                     double w_pos, double w_normal, double *out_dpos, double *out_dnrm)
{
    double dpos = 0, dnrm = 0;
    if (n > 1) {
        double mean[3], cov[9], w[3], v[9];
        position_moments(pos, idx, n, mean, cov);
        rs__eig3(cov, w, v);
        double sum = RS_MAX(w[0], 0) + RS_MAX(w[1], 0) + RS_MAX(w[2], 0);
        dpos = sum > 0 ? 3.0 * RS_MAX(w[0], 0) / sum : 0;
        double m[3] = {0, 0, 0};
        for (size_t a = 0; a < n; a++)
            for (int d = 0; d < 3; d++) m[d] += nrm[3 * (size_t)idx[a] + d];
        double len2 = (m[0] * m[0] + m[1] * m[1] + m[2] * m[2]) / ((double)n * (double)n);
        dnrm = sqrt(RS_MAX(0.0, 1.0 - len2) / 2);
    }
    if (out_dpos) *out_dpos = dpos;
    if (out_dnrm) *out_dnrm = dnrm;
    return w_pos * dpos + w_normal * dnrm;
}

/* Stable partition of idx[0..n) by the side of the plane (c, axis); returns the left count.
 * Falls back to the median projection, then to halves, so both sides are never empty. */
static size_t split_set(uint32_t *idx, uint32_t *tmp, double *proj, size_t n, const double *pos)
{
    double mean[3], cov[9], w[3], v[9];
    position_moments(pos, idx, n, mean, cov);
    rs__eig3(cov, w, v);
    const double *axis = &v[6];
    for (size_t a = 0; a < n; a++) {
        const double *p = &pos[3 * (size_t)idx[a]];
        proj[a] = (p[0] - mean[0]) * axis[0] + (p[1] - mean[1]) * axis[1] + (p[2] - mean[2]) * axis[2];
    }
    double cut = 0;
    size_t left = 0;
    for (size_t a = 0; a < n; a++) left += proj[a] < cut;
    if (left == 0 || left == n) {
        /* Degenerate spread: cut at the median projection value. */
        memcpy(tmp, idx, n * sizeof *idx);
        size_t below = 0;
        double lo = proj[0], hi = proj[0];
        for (size_t a = 1; a < n; a++) lo = RS_MIN(lo, proj[a]), hi = RS_MAX(hi, proj[a]);
        cut = 0.5 * (lo + hi);
        for (size_t a = 0; a < n; a++) below += proj[a] < cut;
        if (below == 0 || below == n) return n / 2;   /* all equal: split by order */
        left = below;
    }
    size_t l = 0, r = left;
    for (size_t a = 0; a < n; a++) tmp[proj[a] < cut ? l++ : r++] = idx[a];
    memcpy(idx, tmp, n * sizeof *idx);
    return left;
}

typedef struct span {
    size_t b, e;
} span;

int rs__cluster(uint32_t *order, size_t n, uint32_t **out_starts, size_t *out_count,
                const double *pos, const float *nrm, const rs_params *p)
{
    uint32_t *tmp = rs__malloc_array(n, sizeof *tmp);
    double *proj = rs__malloc_array(n, sizeof *proj);
    span *stack = rs__malloc_array(n + 1, sizeof *stack);
    uint32_t *starts = NULL;
    size_t starts_cap = 0, count = 0, top = 0;
    int rc = RS_ENOMEM;
    if (!tmp || !proj || !stack) goto done;
    if (n) stack[top++] = (span){0, n};
    while (top) {
        span s = stack[--top];
        size_t m = s.e - s.b;
        int split = m > p->max_cluster ||
                    (m > 1 && rs__variation(pos, nrm, order + s.b, m, p->w_pos, p->w_normal, NULL, NULL) >
                                  p->threshold);
        if (split) {
            size_t left = split_set(order + s.b, tmp, proj, m, pos);
            stack[top++] = (span){s.b + left, s.e};  /* right first: the left half is emitted first */
            stack[top++] = (span){s.b, s.b + left};
            continue;
        }
        if (rs__grow((void **)&starts, &starts_cap, count + 2, sizeof *starts) < 0) goto done;
        starts[count++] = (uint32_t)s.b;
    }
    if (rs__grow((void **)&starts, &starts_cap, count + 1, sizeof *starts) < 0) goto done;
    starts[count] = (uint32_t)n;
    *out_starts = starts;
    *out_count = count;
    starts = NULL;
    rc = 0;
done:
    free(tmp);
    free(proj);
    free(stack);
    free(starts);
    return rc;
}
