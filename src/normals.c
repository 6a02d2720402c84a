/* normals.c - normals by PCA of the k nearest neighbours where the input has none (Hoppe et al. 1992),
 * and their orientation: a minimum-spanning-tree style propagation over the kNN graph that crosses the
 * most parallel edges first, so signs stay consistent across creases. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "internal.h"

/* Unit normal of the covariance of the points idx[0..m). */
static void pca_normal(float out[3], const double *xyz, const uint32_t *idx, size_t m)
{
    double c[3] = {0, 0, 0}, cov[9] = {0}, w[3], v[9];
    const double *o = &xyz[3 * (size_t)idx[0]];   /* local origin keeps large coordinates exact */
    for (size_t j = 0; j < m; j++)
        for (int d = 0; d < 3; d++) c[d] += xyz[3 * (size_t)idx[j] + d] - o[d];
    for (int d = 0; d < 3; d++) c[d] /= (double)m;
    for (size_t j = 0; j < m; j++) {
        double p[3];
        for (int d = 0; d < 3; d++) p[d] = xyz[3 * (size_t)idx[j] + d] - o[d] - c[d];
        for (int r = 0; r < 3; r++)
            for (int s = 0; s < 3; s++) cov[r * 3 + s] += p[r] * p[s];
    }
    if (m < 3) {
        out[0] = 0, out[1] = 0, out[2] = 1;
        return;
    }
    double e[3];
    if (rs__eig3_min(cov, e) == 0) {
        for (int d = 0; d < 3; d++) out[d] = (float)e[d];
        return;
    }
    rs__eig3(cov, w, v);   /* degenerate spectrum: Jacobi picks a valid eigenvector */
    for (int d = 0; d < 3; d++) out[d] = (float)v[d];
}

void rs__normals_pca(float *out_nrm, const double *xyz, const uint32_t *nbr, size_t k,
                     const uint32_t *order, size_t begin, size_t end)
{
    for (size_t t = begin; t < end; t++) {
        size_t i = order ? order[t] : t;
        pca_normal(&out_nrm[3 * i], xyz, &nbr[i * k], k);
    }
}

/* Bucketed priority queue of propagation edges (to, from): bucket by sqrt(1 - |n_i . n_j|), so the
 * front crosses near-parallel edges first (Prim's order, to within a bucket) at O(1) per edge. */
#define BUCKETS 16

typedef struct edge {
    uint32_t to, from;
} edge;

typedef struct bucket_queue {
    edge *b[BUCKETS];
    size_t n[BUCKETS], cap[BUCKETS];
    size_t total;
    int status;
} bucket_queue;

static void queue_push(bucket_queue *q, float cost, uint32_t to, uint32_t from)
{
    int b = (int)(sqrtf(cost > 0 ? cost : 0) * BUCKETS);
    if (b >= BUCKETS) b = BUCKETS - 1;
    if (rs__grow((void **)&q->b[b], &q->cap[b], q->n[b] + 1, sizeof(edge)) < 0) {
        q->status = RS_ENOMEM;
        return;
    }
    q->b[b][q->n[b]++] = (edge){to, from};
    q->total++;
}

/* Pop from the cheapest non-empty bucket (LIFO inside a bucket). */
static edge queue_pop(bucket_queue *q)
{
    int b = 0;
    while (q->n[b] == 0) b++;
    q->total--;
    return q->b[b][--q->n[b]];
}

static int cmp_x_desc(const void *a, const void *b, const double *xyz)
{
    double xa = xyz[3 * (size_t)*(const uint32_t *)a], xb = xyz[3 * (size_t)*(const uint32_t *)b];
    if (xa != xb) return xa > xb ? -1 : 1;
    return *(const uint32_t *)a < *(const uint32_t *)b ? -1 : 1;
}

/* Points sorted by decreasing x (ties by index): merge sort, as qsort has no context argument. */
static void sort_by_x(uint32_t *a, uint32_t *tmp, size_t n, const double *xyz)
{
    if (n < 2) return;
    size_t h = n / 2;
    sort_by_x(a, tmp, h, xyz);
    sort_by_x(a + h, tmp, n - h, xyz);
    size_t i = 0, j = h, o = 0;
    while (i < h && j < n) tmp[o++] = cmp_x_desc(&a[j], &a[i], xyz) < 0 ? a[j++] : a[i++];
    while (i < h) tmp[o++] = a[i++];
    while (j < n) tmp[o++] = a[j++];
    memcpy(a, tmp, n * sizeof *a);
}

/* Flip n_to to agree with n_from. */
static void align_to(float *n_to, const float *n_from)
{
    if (n_to[0] * n_from[0] + n_to[1] * n_from[1] + n_to[2] * n_from[2] < 0)
        n_to[0] = -n_to[0], n_to[1] = -n_to[1], n_to[2] = -n_to[2];
}

/* Queue the unvisited kNN of point i with cost 1 - |n_i . n_j|. */
static void push_neighbours(bucket_queue *q, const float *nrm, const uint32_t *nbr, size_t k,
                            const uint8_t *seen, uint32_t i)
{
    const float *ni = &nrm[3 * (size_t)i];
    for (size_t a = 0; a < k; a++) {
        uint32_t j = nbr[(size_t)i * k + a];
        if (seen[j]) continue;
        const float *nj = &nrm[3 * (size_t)j];
        queue_push(q, 1.0f - fabsf(ni[0] * nj[0] + ni[1] * nj[1] + ni[2] * nj[2]), j, i);
    }
}

int rs__normals_orient(float *nrm, const double *xyz, const uint32_t *nbr, size_t k, size_t n)
{
    uint32_t *order = rs__malloc_array(n, sizeof *order), *tmp = rs__malloc_array(n, sizeof *tmp);
    uint8_t *seen = rs__calloc_array(n, 1);
    bucket_queue q;
    memset(&q, 0, sizeof q);
    int rc = RS_ENOMEM;
    if (!order || !tmp || !seen) goto done;
    for (size_t i = 0; i < n; i++) order[i] = (uint32_t)i;
    sort_by_x(order, tmp, n, xyz);
    for (size_t s = 0; s < n && q.status == 0; s++) {
        uint32_t seed = order[s];
        if (seen[seed]) continue;
        /* The point of largest x of a component has an outward normal with a positive x part. */
        float *ns = &nrm[3 * (size_t)seed];
        if (ns[0] < 0) ns[0] = -ns[0], ns[1] = -ns[1], ns[2] = -ns[2];
        seen[seed] = 1;
        push_neighbours(&q, nrm, nbr, k, seen, seed);
        while (q.total && q.status == 0) {
            edge e = queue_pop(&q);
            if (seen[e.to]) continue;
            seen[e.to] = 1;
            align_to(&nrm[3 * (size_t)e.to], &nrm[3 * (size_t)e.from]);
            push_neighbours(&q, nrm, nbr, k, seen, e.to);
        }
    }
    rc = q.status;
done:
    for (int b = 0; b < BUCKETS; b++) free(q.b[b]);
    free(order);
    free(tmp);
    free(seen);
    return rc;
}
