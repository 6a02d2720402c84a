/* normals.c - normals by PCA of the k nearest neighbours where the input has none (Hoppe et al. 1992),
 * and their orientation: a minimum-spanning-tree style propagation over the kNN graph that crosses the
 * most parallel edges first, so signs stay consistent across creases. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "core/core.h"

/* Two doubles, for sums that the compiler keeps in one SSE2 register (GCC and Clang vectors:
 * element-wise IEEE operations, a scalar operand broadcast). */
typedef double v2d __attribute__((vector_size(16)));

/* Covariance (row-major 9) of the points idx[0..m), 1 <= m <= RS__KNN_MAX, about their centroid,
 * relative to the first point (a local origin keeps large coordinates exact). The offsets are gathered
 * once and the six distinct sums kept in registers, two to a register where their terms pair up (a
 * lane is its scalar sum, term for term; a product's factors commute exactly); each sum adds the same
 * terms in the same order as the plain triple loop, so the matrix is bit-identical to it. */
static RS__INLINE_ALWAYS void covariance(double cov[9], const double *xyz, const uint32_t *idx, size_t m)
{
    v2d q01[RS__KNN_MAX], c01 = {0, 0};
    double q2[RS__KNN_MAX], c2 = 0;
    const double *o = &xyz[3 * (size_t)idx[0]];
    const v2d o01 = {o[0], o[1]};
    for (size_t j = 0; j < m; j++) {
        const double *x = &xyz[3 * (size_t)idx[j]];
        q01[j] = (v2d){x[0], x[1]} - o01, q2[j] = x[2] - o[2];
        c01 += q01[j], c2 += q2[j];
    }
    c01 /= (double)m, c2 /= (double)m;
    v2d s00_01 = {0, 0}, s02_12 = {0, 0}, s11_22 = {0, 0};
    for (size_t j = 0; j < m; j++) {
        v2d p01 = q01[j] - c01;
        double p2 = q2[j] - c2;
        v2d p12 = {p01[1], p2};
        s00_01 += p01[0] * p01, s02_12 += p2 * p01, s11_22 += p12 * p12;
    }
    cov[0] = s00_01[0], cov[1] = s00_01[1], cov[2] = s02_12[0];
    cov[3] = s00_01[1], cov[4] = s11_22[0], cov[5] = s02_12[1];
    cov[6] = s02_12[0], cov[7] = s02_12[1], cov[8] = s11_22[1];
}

/* Unit normal of the covariance of the points idx[0..m). */
static RS__INLINE_ALWAYS void pca_normal(float out[3], const double *xyz, const uint32_t *idx, size_t m)
{
    double cov[9], w[3], v[9];
    if (m < 3) {
        out[0] = 0, out[1] = 0, out[2] = 1;
        return;
    }
    covariance(cov, xyz, idx, m);
    double e[3];
    if (rs__eig3_min(cov, e) == 0) {
        for (int d = 0; d < 3; d++) out[d] = (float)e[d];
        return;
    }
    rs__eig3(cov, w, v);   /* degenerate spectrum: Jacobi picks a valid eigenvector */
    for (int d = 0; d < 3; d++) out[d] = (float)v[d];
}

RS__CLONES_AVX void rs__normals_pca(float *out_nrm, const double *xyz, const uint32_t *nbr, size_t k,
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
    int status;                   /* RS_ENOMEM, or RS_EINTERRUPTED once *cancel is set */
    volatile const int *cancel;   /* polled every POLL_MASK + 1 points visited (NULL: never) */
} bucket_queue;

#define POLL_MASK 0xffff

static void queue_push(bucket_queue *q, float cost, uint32_t to, uint32_t from)
{
    int b = (int)(sqrtf(cost > 0 ? cost : 0) * BUCKETS);
    if (b >= BUCKETS) b = BUCKETS - 1;
    if (q->n[b] == q->cap[b] && rs__grow((void **)&q->b[b], &q->cap[b], q->n[b] + 1, sizeof(edge)) < 0) {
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

/* Seed key: decreasing x, ties by increasing index. */
typedef struct seed_key {
    double x;
    uint32_t i;
} seed_key;

static int seed_before(seed_key a, seed_key b) { return a.x > b.x || (a.x == b.x && a.i < b.i); }

/* Sort keys into seed order: merge sort (stable, no context argument needed). */
static void sort_seeds(seed_key *a, seed_key *tmp, size_t n)
{
    if (n < 2) return;
    size_t h = n / 2;
    sort_seeds(a, tmp, h);
    sort_seeds(a + h, tmp, n - h);
    size_t i = 0, j = h, o = 0;
    while (i < h && j < n) tmp[o++] = seed_before(a[j], a[i]) ? a[j++] : a[i++];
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
        __builtin_prefetch(&nbr[(size_t)j * k]);   /* j's row is read when its edge is popped, often soon */
    }
}

/* Orient the component reached from seed (unvisited): its normal to +x, then the bucketed
 * propagation. Returns the number of points visited. */
static size_t orient_from(bucket_queue *q, float *nrm, const uint32_t *nbr, size_t k, uint8_t *seen,
                          uint32_t seed)
{
    /* The point of largest x of a component has an outward normal with a positive x part. */
    float *ns = &nrm[3 * (size_t)seed];
    if (ns[0] < 0) ns[0] = -ns[0], ns[1] = -ns[1], ns[2] = -ns[2];
    seen[seed] = 1;
    size_t visited = 1;
    push_neighbours(q, nrm, nbr, k, seen, seed);
    while (q->total && q->status == 0) {
        edge e = queue_pop(q);
        if (seen[e.to]) continue;
        seen[e.to] = 1;
        if ((++visited & POLL_MASK) == 0 && q->cancel && *q->cancel) q->status = RS_EINTERRUPTED;
        align_to(&nrm[3 * (size_t)e.to], &nrm[3 * (size_t)e.from]);
        push_neighbours(q, nrm, nbr, k, seen, e.to);
    }
    return visited;
}

/* Seeds are taken in decreasing x (ties by index), skipping visited points. The first is the point of
 * largest x; the order of the others matters only among the points it leaves unvisited, so only
 * those are sorted (usually few: a full sort of all points cost as much as the propagation). Points
 * with active[i] == 0 are marked visited from the start: never seeds, never reached. */
int rs__normals_orient(float *nrm, const double *xyz, const uint32_t *nbr, size_t k, size_t n,
                       const uint8_t *active, volatile const int *cancel)
{
    uint8_t *seen = rs__calloc_array(n, 1);
    seed_key *rest = NULL, *tmp = NULL;
    bucket_queue q;
    memset(&q, 0, sizeof q);
    q.cancel = cancel;
    int rc = RS_ENOMEM;
    if (!seen) goto done;
    size_t first = n, visited = 0, m = 0, live = n;
    if (active)
        for (size_t i = 0; i < n; i++) seen[i] = !active[i], live -= seen[i];
    for (size_t i = 0; i < n; i++)
        if (!seen[i] && (first == n || xyz[3 * i] > xyz[3 * first])) first = i;
    if (first < n) visited = orient_from(&q, nrm, nbr, k, seen, (uint32_t)first);
    if (visited < live && q.status == 0) {
        rest = rs__malloc_array(live - visited, sizeof *rest);
        tmp = rs__malloc_array(live - visited, sizeof *tmp);
        if (!rest || !tmp) goto done;
        for (size_t i = 0; i < n; i++)
            if (!seen[i]) rest[m++] = (seed_key){xyz[3 * i], (uint32_t)i};
        sort_seeds(rest, tmp, m);
    }
    for (size_t s = 0; s < m && q.status == 0; s++) {
        if ((s & POLL_MASK) == 0 && cancel && *cancel) q.status = RS_EINTERRUPTED;
        else if (!seen[rest[s].i]) orient_from(&q, nrm, nbr, k, seen, rest[s].i);
    }
    rc = q.status;
done:
    for (int b = 0; b < BUCKETS; b++) free(q.b[b]);
    free(rest);
    free(tmp);
    free(seen);
    return rc;
}
