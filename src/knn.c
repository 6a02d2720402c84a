/* knn.c - exact k-nearest-neighbour and radius queries on a kd-tree.
 *
 * The tree splits at the median of the widest dimension down to leaves of LEAF_SIZE points and keeps
 * a copy of the coordinates in leaf order, so a leaf scan reads contiguous memory. Results are sorted
 * by (squared distance, index), which makes every query exact and deterministic, ties included. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "internal.h"

#define LEAF_SIZE 12
#define MAX_DEPTH 64

typedef struct kd_node {
    double split;
    uint32_t begin, end;   /* range in perm / pts */
    uint32_t child;        /* left child index; right = child + 1; 0 for a leaf */
    uint8_t dim;
} kd_node;

struct rs__kdtree {
    size_t n;
    uint32_t *perm;        /* tree order -> point index */
    double *pts;           /* 3n coordinates in tree order */
    kd_node *nodes;
    size_t node_count, node_cap;
};

/* Widest dimension of the points perm[b, e). */
static int widest_dim(const double *xyz, const uint32_t *perm, size_t b, size_t e)
{
    double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (size_t i = b; i < e; i++)
        for (int d = 0; d < 3; d++) {
            double v = xyz[3 * (size_t)perm[i] + d];
            if (v < lo[d]) lo[d] = v;
            if (v > hi[d]) hi[d] = v;
        }
    int best = 0;
    for (int d = 1; d < 3; d++)
        if (hi[d] - lo[d] > hi[best] - lo[best]) best = d;
    return best;
}

/* Quickselect with a three-way partition (robust to many equal coordinates): reorder perm[b, e) so
 * perm[m] holds the median by coordinate dim, with no larger value before it and no smaller after. */
static void select_median(const double *xyz, uint32_t *perm, size_t b, size_t e, size_t m, int dim)
{
#define KEY(i) xyz[3 * (size_t)perm[i] + dim]
    while (e - b > 1) {
        double x0 = KEY(b), x1 = KEY(b + (e - b) / 2), x2 = KEY(e - 1);
        double pivot = x0 < x1 ? (x1 < x2 ? x1 : (x0 < x2 ? x2 : x0)) : (x0 < x2 ? x0 : (x1 < x2 ? x2 : x1));
        size_t lt = b, i = b, gt = e;
        while (i < gt) {
            double v = KEY(i);
            uint32_t t = perm[i];
            if (v < pivot) {
                perm[i++] = perm[lt];
                perm[lt++] = t;
            } else if (v > pivot) {
                perm[i] = perm[--gt];
                perm[gt] = t;
            } else {
                i++;
            }
        }
        if (m < lt) e = lt;
        else if (m >= gt) b = gt;
        else return;
    }
#undef KEY
}

/* Append a node; returns its index or SIZE_MAX on allocation failure. */
static size_t add_node(rs__kdtree *kd)
{
    if (rs__grow((void **)&kd->nodes, &kd->node_cap, kd->node_count + 1, sizeof(kd_node)) < 0)
        return SIZE_MAX;
    memset(&kd->nodes[kd->node_count], 0, sizeof(kd_node));
    return kd->node_count++;
}

/* Build the subtree of node ni over perm[b, e) whose points lie in the box [lo, hi]. The split
 * dimension is the box's widest, so no pass over the points is needed to choose it; the box is
 * re-measured from the points only near the root, where it matters most. Depth <= log2(n). */
static int build_node(rs__kdtree *kd, const double *xyz, size_t ni, size_t b, size_t e, const double lo[3],
                      const double hi[3], int depth)
{
    kd->nodes[ni].begin = (uint32_t)b;
    kd->nodes[ni].end = (uint32_t)e;
    if (e - b <= LEAF_SIZE) return 0;
    int dim = 0;
    if (depth < 3) {
        dim = widest_dim(xyz, kd->perm, b, e);
    } else {
        for (int d = 1; d < 3; d++)
            if (hi[d] - lo[d] > hi[dim] - lo[dim]) dim = d;
    }
    size_t m = b + (e - b) / 2;
    select_median(xyz, kd->perm, b, e, m, dim);
    size_t l = add_node(kd);
    size_t r = add_node(kd);
    if (r == SIZE_MAX || l == SIZE_MAX) return RS_ENOMEM;
    kd->nodes[ni].child = (uint32_t)l;
    kd->nodes[ni].dim = (uint8_t)dim;
    double split = xyz[3 * (size_t)kd->perm[m] + dim];
    kd->nodes[ni].split = split;
    double lhi[3] = {hi[0], hi[1], hi[2]}, rlo[3] = {lo[0], lo[1], lo[2]};
    lhi[dim] = split, rlo[dim] = split;
    RS_TRY(build_node(kd, xyz, l, b, m, lo, lhi, depth + 1));
    return build_node(kd, xyz, r, m, e, rlo, hi, depth + 1);
}

int rs__kd_build(rs__kdtree **out, const double *xyz, size_t n)
{
    if (n >= UINT32_MAX) return RS_ERANGE;
    rs__kdtree *kd = calloc(1, sizeof *kd);
    if (!kd) return RS_ENOMEM;
    kd->n = n;
    kd->perm = rs__malloc_array(n, sizeof *kd->perm);
    kd->pts = rs__malloc_array(n, 3 * sizeof(double));
    if (!kd->perm || !kd->pts || add_node(kd) == SIZE_MAX) goto fail;
    for (size_t i = 0; i < n; i++) kd->perm[i] = (uint32_t)i;
    double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (size_t i = 0; i < n; i++)
        for (int d = 0; d < 3; d++) lo[d] = RS_MIN(lo[d], xyz[3 * i + d]), hi[d] = RS_MAX(hi[d], xyz[3 * i + d]);
    if (build_node(kd, xyz, 0, 0, n, lo, hi, 0) < 0) goto fail;
    for (size_t i = 0; i < n; i++) memcpy(&kd->pts[3 * i], &xyz[3 * (size_t)kd->perm[i]], 3 * sizeof(double));
    *out = kd;
    return 0;
fail:
    rs__kd_free(kd);
    return RS_ENOMEM;
}

const uint32_t *rs__kd_order(const rs__kdtree *kd) { return kd->perm; }

void rs__kd_free(rs__kdtree *kd)
{
    if (!kd) return;
    free(kd->perm);
    free(kd->pts);
    free(kd->nodes);
    free(kd);
}

/* (d2, idx) lexicographic order. */
static int closer(double da, uint32_t ia, double db, uint32_t ib)
{
    return da < db || (da == db && ia < ib);
}

typedef struct knn_state {
    const rs__kdtree *kd;
    double q[3];
    size_t k, count;
    uint32_t *idx;
    double *d2;
} knn_state;

/* Insert candidate (d, i) into the sorted result list if it ranks among the k best. */
static void knn_offer(knn_state *s, double d, uint32_t i)
{
    size_t pos = s->count;
    if (pos == s->k) {
        if (!closer(d, i, s->d2[pos - 1], s->idx[pos - 1])) return;
        pos--;
    } else {
        s->count++;
    }
    while (pos > 0 && closer(d, i, s->d2[pos - 1], s->idx[pos - 1])) {
        s->d2[pos] = s->d2[pos - 1];
        s->idx[pos] = s->idx[pos - 1];
        pos--;
    }
    s->d2[pos] = d;
    s->idx[pos] = i;
}

/* Distances of a whole leaf first (a tight loop), then only the candidates within the current k-th
 * distance go through the ordered insertion. */
static void knn_leaf(knn_state *s, const kd_node *nd)
{
    const double *p = s->kd->pts;
    double d[LEAF_SIZE + 1], qx = s->q[0], qy = s->q[1], qz = s->q[2];
    uint32_t b = nd->begin, m = nd->end - nd->begin;
    for (uint32_t j = 0; j < m; j++) {
        const double *pj = &p[3 * (size_t)(b + j)];
        double dx = pj[0] - qx, dy = pj[1] - qy, dz = pj[2] - qz;
        d[j] = dx * dx + dy * dy + dz * dz;
    }
    double worst = s->count == s->k ? s->d2[s->k - 1] : INFINITY;
    for (uint32_t j = 0; j < m; j++) {
        if (d[j] > worst) continue;
        knn_offer(s, d[j], s->kd->perm[b + j]);
        if (s->count == s->k) worst = s->d2[s->k - 1];
    }
}

/* Descend near side first; visit the far side while its cell is within the k-th distance (<=, so that
 * equal distances with smaller indices are never missed). rd is the squared distance from q to the
 * node's cell, off[d] its per-dimension parts (the incremental bound of Arya and Mount). */
static void knn_node(knn_state *s, size_t ni, double rd, double off[3])
{
    const kd_node *nd = &s->kd->nodes[ni];
    if (!nd->child) {
        knn_leaf(s, nd);
        return;
    }
    int d = nd->dim;
    double diff = s->q[d] - nd->split;
    size_t near = diff < 0 ? nd->child : nd->child + 1;
    knn_node(s, near, rd, off);
    double old = off[d], far_rd = rd - old * old + diff * diff;
    if (s->count < s->k || far_rd <= s->d2[s->count - 1]) {
        off[d] = diff;
        knn_node(s, near == nd->child ? nd->child + 1 : nd->child, far_rd, off);
        off[d] = old;
    }
}

size_t rs__kd_knn(const rs__kdtree *kd, const double q[3], size_t k, uint32_t *out_idx, double *out_d2)
{
    if (k == 0 || kd->n == 0) return 0;
    knn_state s = {kd, {q[0], q[1], q[2]}, RS_MIN(k, kd->n), 0, out_idx, out_d2};
    double off[3] = {0, 0, 0};
    knn_node(&s, 0, 0.0, off);
    return s.count;
}

typedef struct radius_state {
    const rs__kdtree *kd;
    double q[3], r2;
    rs__hits *out;
    int status;
} radius_state;

static void radius_node(radius_state *s, size_t ni)
{
    const kd_node *nd = &s->kd->nodes[ni];
    if (!nd->child) {
        const double *p = s->kd->pts;
        for (uint32_t j = nd->begin; j < nd->end; j++) {
            double dx = p[3 * j] - s->q[0], dy = p[3 * j + 1] - s->q[1], dz = p[3 * j + 2] - s->q[2];
            double d = dx * dx + dy * dy + dz * dz;
            if (d > s->r2) continue;
            rs__hits *h = s->out;
            if (h->count == h->cap) {
                size_t cap = h->cap;
                if (rs__grow((void **)&h->idx, &cap, h->count + 1, sizeof *h->idx) < 0 ||
                    rs__grow((void **)&h->d2, &h->cap, h->count + 1, sizeof *h->d2) < 0) {
                    s->status = RS_ENOMEM;
                    return;
                }
            }
            h->idx[h->count] = s->kd->perm[j];
            h->d2[h->count++] = d;
        }
        return;
    }
    double diff = s->q[nd->dim] - nd->split;
    if (diff <= 0 || diff * diff <= s->r2) radius_node(s, nd->child);
    if (diff >= 0 || diff * diff <= s->r2) radius_node(s, nd->child + 1);
}

/* Insertion sort of hits by (d2, idx): hit lists are short (tens of points). */
static void sort_hits(rs__hits *h)
{
    for (size_t i = 1; i < h->count; i++) {
        double d = h->d2[i];
        uint32_t id = h->idx[i];
        size_t j = i;
        while (j > 0 && closer(d, id, h->d2[j - 1], h->idx[j - 1])) {
            h->d2[j] = h->d2[j - 1];
            h->idx[j] = h->idx[j - 1];
            j--;
        }
        h->d2[j] = d;
        h->idx[j] = id;
    }
}

int rs__kd_radius(const rs__kdtree *kd, const double q[3], double r, rs__hits *out)
{
    out->count = 0;
    if (kd->n == 0) return 0;
    radius_state s = {kd, {q[0], q[1], q[2]}, r * r, out, 0};
    radius_node(&s, 0);
    if (s.status < 0) return s.status;
    sort_hits(out);
    return 0;
}

void rs__hits_free(rs__hits *h)
{
    if (!h) return;
    free(h->idx);
    free(h->d2);
    memset(h, 0, sizeof *h);
}
