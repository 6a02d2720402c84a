/* nbhd.c - the adaptive neighbourhood of the paper's section 3: the k nearest neighbours cut to those
 * whose normal lies in a cone around the point's normal, and the adaptive bandwidth h(p), the largest
 * distance from p to a neighbour in that neighbourhood. */
#include <math.h>

#include "core/core.h"

#define PREFETCH_AHEAD 8   /* points ahead whose kNN row is prefetched (rows are read in tree order) */

static RS__INLINE_ALWAYS double dist2(const double *a, const double *b)
{
    double dx = a[0] - b[0], dy = a[1] - b[1], dz = a[2] - b[2];
    return dx * dx + dy * dy + dz * dz;
}

/* Cut row of point i in place; returns the kept count and sets *h. The maxima are taken over squared
 * distances and rooted once: sqrt is correctly rounded, so monotone, and sqrt(max) = max(sqrt), and
 * sqrt(d2) = 0 only for d2 = 0. */
static RS__INLINE_ALWAYS size_t cut_one(uint32_t *row, float *h, const double *xyz, const float *nrm, int signed_normals,
                      size_t k, double cos_cone, size_t i)
{
    const float *ni = &nrm[3 * i];
    const double *pi = &xyz[3 * i];
    size_t kept = 0;
    double hmax2 = 0, nearest2 = 0, farthest2 = 0;
    for (size_t a = 0; a < k; a++) {
        uint32_t j = row[a];
        const float *nj = &nrm[3 * (size_t)j];
        double dot = (double)ni[0] * nj[0] + (double)ni[1] * nj[1] + (double)ni[2] * nj[2];
        double d2 = dist2(pi, &xyz[3 * (size_t)j]);
        if (j != i && nearest2 == 0) nearest2 = d2;
        if (d2 > farthest2) farthest2 = d2;
        if (j != i && (signed_normals ? dot : fabs(dot)) < cos_cone) continue;
        row[kept++] = j;
        if (d2 > hmax2) hmax2 = d2;
    }
    /* A point alone in its cone, or among duplicates, still needs a positive bandwidth. */
    if (hmax2 == 0) hmax2 = nearest2;
    if (hmax2 == 0) hmax2 = farthest2;
    double hmax = sqrt(hmax2);
    *h = hmax > 0 ? (float)hmax : 1e-30f;
    return kept;
}

RS__CLONES_AVX void rs__nbhd_cut(uint32_t *nbr, uint8_t *out_count, float *out_h, const double *xyz,
                  const float *nrm, int signed_normals, size_t k, double cos_cone,
                  const uint32_t *order, size_t begin, size_t end)
{
    for (size_t t = begin; t < end; t++) {
        size_t i = order ? order[t] : t;
        uint32_t *row = &nbr[i * k];
        size_t ahead = t + PREFETCH_AHEAD;
        if (ahead < end) __builtin_prefetch(&nbr[(order ? order[ahead] : ahead) * k]);
        /* Make sure the point itself is in its own neighbourhood even among duplicates. */
        size_t self = k;
        for (size_t a = 0; a < k; a++)
            if (row[a] == i) self = a;
        if (self == k) row[k - 1] = (uint32_t)i, self = k - 1;
        for (; self > 0; self--) {
            uint32_t swap = row[self];
            row[self] = row[self - 1];
            row[self - 1] = swap;
        }
        out_count[i] = (uint8_t)cut_one(row, &out_h[i], xyz, nrm, signed_normals, k, cos_cone, i);
    }
}
