/* order.c - spatially coherent order of a tile's points (Morton / Z-order curve over the bounding
 * box, 21 bits per axis, stable LSD radix sort). Every per-point stage reads its neighbours' data;
 * in scan or random file order those reads miss the cache, in Z-order they mostly hit. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "core/core.h"

/* Spread the low 21 bits of v so two zero bits separate each. */
static uint64_t spread3(uint64_t v)
{
    v &= 0x1fffff;
    v = (v | v << 32) & 0x1f00000000ffffULL;
    v = (v | v << 16) & 0x1f0000ff0000ffULL;
    v = (v | v << 8) & 0x100f00f00f00f00fULL;
    v = (v | v << 4) & 0x10c30c30c30c30c3ULL;
    v = (v | v << 2) & 0x1249249249249249ULL;
    return v;
}

/* Morton keys of points [b, e) of xyz within the box lo + [0, 1/scale). */
static void morton_keys(uint64_t *key, const double *xyz, size_t b, size_t e, const double lo[3],
                        const double scale[3])
{
    for (size_t i = b; i < e; i++) {
        uint64_t c[3];
        for (int d = 0; d < 3; d++) {
            double q = (xyz[3 * i + d] - lo[d]) * scale[d];
            c[d] = q <= 0 ? 0 : (q >= 2097151.0 ? 2097151 : (uint64_t)q);
        }
        key[i - b] = spread3(c[0]) | spread3(c[1]) << 1 | spread3(c[2]) << 2;
    }
}

/* Stable LSD radix sort of idx[0..n) by key (8 passes of 8 bits, skipping constant bytes); stops
 * with RS_EINTERRUPTED before a pass once *cancel is set. */
static int radix_sort(uint32_t *idx, uint64_t *key, uint32_t *tmp_idx, uint64_t *tmp_key, size_t n,
                      volatile const int *cancel)
{
    for (int pass = 0; pass < 8; pass++) {
        if (cancel && *cancel) return RS_EINTERRUPTED;
        size_t count[257] = {0};
        int shift = pass * 8;
        for (size_t i = 0; i < n; i++) count[((key[i] >> shift) & 0xff) + 1]++;
        if (count[((key[0] >> shift) & 0xff) + 1] == n) continue;   /* this byte is the same everywhere */
        for (int c = 0; c < 256; c++) count[c + 1] += count[c];
        for (size_t i = 0; i < n; i++) {
            size_t at = count[(key[i] >> shift) & 0xff]++;
            tmp_idx[at] = idx[i];
            tmp_key[at] = key[i];
        }
        memcpy(idx, tmp_idx, n * sizeof *idx);
        memcpy(key, tmp_key, n * sizeof *key);
    }
    return 0;
}

int rs__spatial_order(uint32_t *perm, const double *xyz, size_t b, size_t e, volatile const int *cancel)
{
    size_t n = e - b;
    if (n == 0) return 0;
    double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY}, scale[3];
    for (size_t i = b; i < e; i++)
        for (int d = 0; d < 3; d++) lo[d] = RS_MIN(lo[d], xyz[3 * i + d]), hi[d] = RS_MAX(hi[d], xyz[3 * i + d]);
    double ext = RS_MAX(hi[0] - lo[0], RS_MAX(hi[1] - lo[1], hi[2] - lo[2]));
    for (int d = 0; d < 3; d++) scale[d] = ext > 0 ? 2097151.0 / ext : 0;   /* cubic cells */
    uint64_t *key = rs__malloc_array(n, sizeof *key), *tkey = rs__malloc_array(n, sizeof *tkey);
    uint32_t *tidx = rs__malloc_array(n, sizeof *tidx);
    int rc = RS_ENOMEM;
    if (key && tkey && tidx) {
        morton_keys(key, xyz, b, e, lo, scale);
        for (size_t i = 0; i < n; i++) perm[i] = (uint32_t)(b + i);
        rc = radix_sort(perm, key, tidx, tkey, n, cancel);
    }
    free(key);
    free(tkey);
    free(tidx);
    return rc;
}
