/* surface.c - where output points sit on the input's surface (issue 10): the distance of an output
 * point to the PCA plane of its 16 nearest input points (centre-on-surface), and the curvature
 * contrast, the sampling rate of the input's most curved tenth over its flattest tenth, curvature
 * being the surface variation l0 / (l0 + l1 + l2) of the same neighbourhood (Pauly et al. 2002), and
 * the centre-on-surface figure averaged per decile of that curvature. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "core/core.h"
#include "resplat_tools.h"

#define SURF_GRAIN 1024      /* points per parallel chunk */

struct rs_surface {
    rs_ctx *ctx;             /* borrowed: receives the messages of failures */
    size_t n;
    double *xyz;             /* 3n: copy of S */
    double *variation;       /* n: surface variation of each point of S */
    rs__kdtree *kd;
    unsigned threads;
    rs__pool *pool;          /* threads - 1 workers, started once (NULL for one thread) */
};

/* PCA of q's RS_SURFACE_K nearest points of S: centroid c, eigenvalues w ascending, unit eigenvectors
 * as rows of v (v[0..2] the normal). */
static void local_pca(const rs_surface *s, const double q[3], double c[3], double w[3], double v[9])
{
    uint32_t idx[RS_SURFACE_K];
    double d2[RS_SURFACE_K], cov[9] = {0};
    size_t m = rs__kd_knn(s->kd, q, RS_SURFACE_K, idx, d2);
    c[0] = c[1] = c[2] = 0;
    for (size_t j = 0; j < m; j++)
        for (int d = 0; d < 3; d++) c[d] += s->xyz[3 * (size_t)idx[j] + d] / (double)m;
    for (size_t j = 0; j < m; j++) {
        const double *p = s->xyz + 3 * (size_t)idx[j];
        double e[3] = {p[0] - c[0], p[1] - c[1], p[2] - c[2]};
        for (int r = 0; r < 3; r++)
            for (int t = 0; t < 3; t++) cov[3 * r + t] += e[r] * e[t];
    }
    rs__eig3(cov, w, v);
}

typedef struct surf_job {
    const rs_surface *s;
    const double *xyz;       /* queries (NULL: the points of S, for their variation) */
    double *out;
} surf_job;

static void variation_range(void *user, size_t begin, size_t end)
{
    const surf_job *j = user;
    for (size_t i = begin; i < end; i++) {
        double c[3], w[3], v[9];
        local_pca(j->s, j->s->xyz + 3 * i, c, w, v);
        double l0 = RS_MAX(w[0], 0.0), tr = l0 + RS_MAX(w[1], 0.0) + RS_MAX(w[2], 0.0);
        j->out[i] = tr > 0 ? l0 / tr : 0;
    }
}

static void distance_range(void *user, size_t begin, size_t end)
{
    const surf_job *j = user;
    for (size_t i = begin; i < end; i++) {
        const double *q = j->xyz + 3 * i;
        double c[3], w[3], v[9];
        local_pca(j->s, q, c, w, v);
        j->out[i] = fabs((q[0] - c[0]) * v[0] + (q[1] - c[1]) * v[1] + (q[2] - c[2]) * v[2]);
    }
}

/* fn over [0, n) on s->threads workers. */
static int run(const rs_surface *s, size_t n, rs__range_fn fn, surf_job *j)
{
    return rs__pool_for(s->pool, s->threads, n, SURF_GRAIN, fn, j);
}

int rs_surface_create(rs_ctx *ctx, rs_surface **out, const rs_points *original, unsigned threads)
{
    if (!ctx) return RS_EPARAM;
    if (!out || !original || !original->xyz || original->count < RS_SURFACE_K)
        return rs__ctx_fail(ctx, RS_EPARAM, "surface: the original needs 16 points or more");
    if (original->count >= UINT32_MAX) return rs__ctx_fail(ctx, RS_ERANGE, "surface: the original is too large");
    if (threads < 1 || threads > 256) return rs__ctx_fail(ctx, RS_EPARAM, "surface: threads must be in [1, 256]");
    rs_surface *s = calloc(1, sizeof *s);
    int rc = RS_ENOMEM;
    if (s) {
        s->ctx = ctx;
        s->n = original->count;
        s->threads = threads;
        s->xyz = rs__malloc_array(3 * s->n, sizeof *s->xyz);
        s->variation = rs__malloc_array(s->n, sizeof *s->variation);
    }
    if (s && s->xyz && s->variation) {
        memcpy(s->xyz, original->xyz, 3 * s->n * sizeof *s->xyz);
        rc = rs__kd_build(&s->kd, s->xyz, s->n);
        if (rc == 0 && threads > 1) rc = rs__pool_create(&s->pool, threads - 1, NULL, NULL);
        surf_job j = {s, NULL, s->variation};
        if (rc == 0) rc = run(s, s->n, variation_range, &j);
    }
    if (rc < 0) {
        rs_surface_free(s);
        return rs__ctx_fail(ctx, rc, "surface: %zu points: %s", original->count, rs_strerror(rc));
    }
    *out = s;
    return 0;
}

void rs_surface_free(rs_surface *s)
{
    if (!s) return;
    rs__pool_free(s->pool);
    rs__kd_free(s->kd);
    free(s->variation);
    free(s->xyz);
    free(s);
}

double rs_surface_variation(const rs_surface *s, size_t i)
{
    return s && i < s->n ? s->variation[i] : 0;
}

int rs_surface_distances(const rs_surface *s, const double *xyz, size_t n, double *out_dist)
{
    if (!s) return RS_EPARAM;
    if (n && (!xyz || !out_dist)) return rs__ctx_fail(s->ctx, RS_EPARAM, "surface: NULL points or distances");
    surf_job j = {s, xyz, out_dist};
    int rc = run(s, n, distance_range, &j);
    return rc < 0 ? rs__ctx_fail(s->ctx, rc, "surface: %zu distances: %s", n, rs_strerror(rc)) : 0;
}

/* Rank of the points of S by (variation, index), by a bottom-up merge sort (qsort's comparator could
 * reach the variations only through global state). */
static void rank_by_variation(uint32_t *idx, uint32_t *tmp, const double *var, size_t n)
{
    for (size_t i = 0; i < n; i++) idx[i] = (uint32_t)i;
    for (size_t w = 1; w < n; w *= 2) {
        for (size_t lo = 0; lo < n; lo += 2 * w) {
            size_t mid = RS_MIN(lo + w, n), hi = RS_MIN(lo + 2 * w, n), i = lo, j = mid, k = lo;
            while (i < mid && j < hi) tmp[k++] = var[idx[j]] < var[idx[i]] ? idx[j++] : idx[i++];
            while (i < mid) tmp[k++] = idx[i++];
            while (j < hi) tmp[k++] = idx[j++];
        }
        memcpy(idx, tmp, n * sizeof *idx);
    }
}

int rs_surface_contrast(const rs_surface *s, const double *xyz, size_t n, rs_contrast *out)
{
    if (!s) return RS_EPARAM;
    if (!out || (n && !xyz)) return rs__ctx_fail(s->ctx, RS_EPARAM, "surface: NULL points or result");
    uint32_t *cnt = rs__calloc_array(s->n, sizeof *cnt), *idx = rs__malloc_array(s->n, sizeof *idx);
    uint32_t *tmp = rs__malloc_array(s->n, sizeof *tmp);
    if (!cnt || !idx || !tmp) {
        free(cnt), free(idx), free(tmp);
        return rs__ctx_fail(s->ctx, RS_ENOMEM, "surface: contrast: out of memory");
    }
    for (size_t i = 0; i < n; i++) {   /* each output point at its nearest point of S */
        uint32_t j;
        double d2;
        rs__kd_knn(s->kd, xyz + 3 * i, 1, &j, &d2);
        cnt[j]++;
    }
    rank_by_variation(idx, tmp, s->variation, s->n);
    size_t dec = (s->n + 9) / 10;
    double top = 0, bottom = 0;
    for (size_t r = 0; r < dec; r++) {
        bottom += cnt[idx[r]];
        top += cnt[idx[s->n - 1 - r]];
    }
    rs_contrast c;
    c.rate_top = top / (double)dec;
    c.rate_bottom = bottom / (double)dec;
    c.contrast = c.rate_bottom > 0 ? c.rate_top / c.rate_bottom : c.rate_top > 0 ? INFINITY : 0;
    c.variation_top = s->variation[idx[s->n - dec]];
    c.variation_bottom = s->variation[idx[dec - 1]];
    free(tmp);
    free(idx);
    free(cnt);
    *out = c;
    return 0;
}

int rs_surface_strata(const rs_surface *s, const double *xyz, const double *dist, size_t n, double *out_mean)
{
    if (!s) return RS_EPARAM;
    if (!out_mean || (n && (!xyz || !dist))) return rs__ctx_fail(s->ctx, RS_EPARAM, "surface: NULL points or result");
    uint32_t *idx = rs__malloc_array(s->n, sizeof *idx), *tmp = rs__malloc_array(s->n, sizeof *tmp);
    if (!idx || !tmp) {
        free(idx), free(tmp);
        return rs__ctx_fail(s->ctx, RS_ENOMEM, "surface: strata: out of memory");
    }
    rank_by_variation(idx, tmp, s->variation, s->n);
    for (size_t r = 0; r < s->n; r++) tmp[idx[r]] = (uint32_t)r;   /* tmp: rank of each point of S */
    size_t dec = (s->n + 9) / 10;
    double sum[10] = {0}, cnt[10] = {0};
    for (size_t i = 0; i < n; i++) {
        uint32_t j;
        double d2;
        rs__kd_knn(s->kd, xyz + 3 * i, 1, &j, &d2);
        size_t d = RS_MIN(tmp[j] / dec, (size_t)9);
        sum[d] += dist[i], cnt[d] += 1;
    }
    double mean = 0;
    int used = 0;
    for (int d = 0; d < 10; d++)
        if (cnt[d] > 0) mean += sum[d] / cnt[d], used++;
    free(tmp);
    free(idx);
    *out_mean = used ? mean / used : 0;
    return 0;
}
