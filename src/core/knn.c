/* knn.c - exact k-nearest-neighbour and radius queries on a kd-tree.
 *
 * The tree splits at the median of the widest dimension down to leaves of LEAF_SIZE points and keeps
 * a copy of the coordinates in leaf order, so a leaf scan reads contiguous memory; the build permutes
 * that copy along with the indices, so the median selection reads contiguous memory too. Results are
 * sorted by (squared distance, index), which makes every query exact and deterministic, ties included.
 * The all-points kNN (rs__kd_knn_leaves) walks the tree once per leaf for all the leaf's points, pruning
 * with tight node boxes, from bounds that the previous leaf's finished lists give. Its distance and gap
 * tests run two lanes at a time where SSE2 is there (the x86-64 baseline), by the scalar code's own
 * operations in its order, so every value, hence every list, is the scalar code's to the bit. */
#include <assert.h>
#include <math.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include "core/core.h"

#define LEAF_SIZE 12
_Static_assert(LEAF_SIZE % 2 == 0 && LEAF_SIZE <= 32, "leaf masks are unsigned, queries go two at a time");
#define MAX_DEPTH 64
#define BUILD_POLL 65536   /* the build polls the cancel flag at nodes of this many points or more */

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
    double *box;           /* 6 per node: tight bounds of its points, lo[3] then hi[3] */
    uint32_t *min_idx;     /* per node: the smallest point index under it (the tie-aware pruning) */
    uint32_t *leaves;      /* leaf node indices in tree order */
    size_t leaf_count;
    rs__arena *arena;      /* of perm, pts, box and leaves (NULL: the heap) */
    volatile const int *cancel;   /* during the build: stop once set (NULL: never) */
};

/* Widest dimension of the points pts[b, e) (tree order). The bounds are locals, not arrays, so they
 * stay in registers (gcc kept the arrays in memory, a store and reload on each point). */
static int widest_dim(const double *pts, size_t b, size_t e)
{
    double l0 = INFINITY, l1 = INFINITY, l2 = INFINITY, h0 = -INFINITY, h1 = -INFINITY, h2 = -INFINITY;
    for (size_t i = b; i < e; i++) {
        double x = pts[3 * i], y = pts[3 * i + 1], z = pts[3 * i + 2];
        l0 = x < l0 ? x : l0, h0 = x > h0 ? x : h0;
        l1 = y < l1 ? y : l1, h1 = y > h1 ? y : h1;
        l2 = z < l2 ? z : l2, h2 = z > h2 ? z : h2;
    }
    double w[3] = {h0 - l0, h1 - l1, h2 - l2};
    int best = 0;
    for (int d = 1; d < 3; d++)
        if (w[d] > w[best]) best = d;
    return best;
}

/* Exchange entries i and j of perm and of the tree-order coordinates pts. */
static inline void swap_entry(uint32_t *perm, double *pts, size_t i, size_t j)
{
    uint32_t t = perm[i];
    perm[i] = perm[j], perm[j] = t;
    for (int d = 0; d < 3; d++) {
        double v = pts[3 * i + d];
        pts[3 * i + d] = pts[3 * j + d], pts[3 * j + d] = v;
    }
}

#define PART_BLOCK 64   /* the block partition's block, in entries (offsets fit an unsigned char) */

/* Block phase of one Hoare pass of select_median over [*pi, *pj] with this pivot (BlockQuicksort's
 * idea, Edelkamp and Weiss): record without branches the offsets of the left scan's stops (keys not
 * below the pivot) in a block from the left and of the right scan's stops (not above) in a block from
 * the right, then swap the t-th left stop with the t-th right stop, refilling whichever list runs
 * out, while the unscanned middle still holds a whole block. Hoare's loop swaps exactly these pairs in
 * this order (its scans read only entries no swap has touched until they cross, and the blocks never
 * overlap), so on return *pi, *pj are its i, j after the same swaps; returns 1 if it made any. */
static int block_pass(uint32_t *perm, double *pts, int dim, double pivot, ptrdiff_t *pi, ptrdiff_t *pj)
{
#define KEY(i) pts[3 * (size_t)(i) + (size_t)dim]
    unsigned char offl[PART_BLOCK], offr[PART_BLOCK];
    size_t nl = 0, nr = 0, sl = 0, sr = 0;
    ptrdiff_t lo = *pi, hi = *pj, basel = 0, baser = 0, lastl = 0, lastr = 0;
    int swapped = 0;
    for (;;) {
        if (sl == nl) {
            if (hi - lo + 1 < PART_BLOCK) break;
            nl = sl = 0;
            for (int t = 0; t < PART_BLOCK; t++) offl[nl] = (unsigned char)t, nl += !(KEY(lo + t) < pivot);
            basel = lo, lo += PART_BLOCK;
        }
        if (sr == nr) {
            if (hi - lo + 1 < PART_BLOCK) break;
            nr = sr = 0;
            for (int t = 0; t < PART_BLOCK; t++) offr[nr] = (unsigned char)t, nr += !(pivot < KEY(hi - t));
            baser = hi, hi -= PART_BLOCK;
        }
        size_t c = RS_MIN(nl - sl, nr - sr);
        for (size_t t = 0; t < c; t++)
            swap_entry(perm, pts, (size_t)(basel + offl[sl + t]), (size_t)(baser - offr[sr + t]));
        if (c) {
            lastl = basel + offl[sl + c - 1], lastr = baser - offr[sr + c - 1];
            swapped = 1;
        }
        sl += c, sr += c;
    }
    if (swapped) *pi = lastl + 1, *pj = lastr - 1;
    return swapped;
#undef KEY
}

/* Wirth's selection (Hoare partitions that stop on keys equal to the pivot, so many equal coordinates
 * still split evenly): reorder perm[b, e) and pts with it so entry m holds the median by coordinate
 * dim, with no larger value before it and no smaller after. Keys are read from pts, which always holds
 * the coordinates of perm, so every pass reads contiguous memory. Each pass starts with block_pass,
 * which makes the first of its swaps without the scans' mispredicted exits; the scalar loop goes on
 * from the same i, j, so the swaps, hence the order the tree is built in, are the plain loop's. */
static void select_median(uint32_t *perm, double *pts, size_t b, size_t e, size_t m, int dim)
{
#define KEY(i) pts[3 * (size_t)(i) + (size_t)dim]
    ptrdiff_t l = (ptrdiff_t)b, r = (ptrdiff_t)e - 1, k = (ptrdiff_t)m;   /* signed: j may pass l */
    while (l < r) {
        double x0 = KEY(l), x1 = KEY(k), x2 = KEY(r);
        double pivot = x0 < x1 ? (x1 < x2 ? x1 : (x0 < x2 ? x2 : x0)) : (x0 < x2 ? x0 : (x1 < x2 ? x2 : x1));
        ptrdiff_t i = l, j = r;
        if (!block_pass(perm, pts, dim, pivot, &i, &j) || i <= j) {
            do {
                while (KEY(i) < pivot) i++;
                while (pivot < KEY(j)) j--;
                if (i <= j) swap_entry(perm, pts, (size_t)i++, (size_t)j--);
            } while (i <= j);
        }
        if (j < k) l = i;
        if (k < i) r = j;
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
static int build_node(rs__kdtree *kd, size_t ni, size_t b, size_t e, const double lo[3],
                      const double hi[3], int depth)
{
    kd->nodes[ni].begin = (uint32_t)b;
    kd->nodes[ni].end = (uint32_t)e;
    if (e - b <= LEAF_SIZE) return 0;
    if (e - b >= BUILD_POLL && kd->cancel && *kd->cancel) return RS_EINTERRUPTED;
    int dim = 0;
    if (depth < 3) {
        dim = widest_dim(kd->pts, b, e);
    } else {
        for (int d = 1; d < 3; d++)
            if (hi[d] - lo[d] > hi[dim] - lo[dim]) dim = d;
    }
    size_t m = b + (e - b) / 2;
    select_median(kd->perm, kd->pts, b, e, m, dim);
    size_t l = add_node(kd);
    size_t r = add_node(kd);
    if (r == SIZE_MAX || l == SIZE_MAX) return RS_ENOMEM;
    kd->nodes[ni].child = (uint32_t)l;
    kd->nodes[ni].dim = (uint8_t)dim;
    double split = kd->pts[3 * m + (size_t)dim];
    kd->nodes[ni].split = split;
    double lhi[3] = {hi[0], hi[1], hi[2]}, rlo[3] = {lo[0], lo[1], lo[2]};
    lhi[dim] = split, rlo[dim] = split;
    RS_TRY(build_node(kd, l, b, m, lo, lhi, depth + 1));
    return build_node(kd, r, m, e, rlo, hi, depth + 1);
}

/* Append the leaves under node ni to kd->leaves, left to right. */
static void collect_leaves(rs__kdtree *kd, size_t ni)
{
    const kd_node *nd = &kd->nodes[ni];
    if (!nd->child) {
        kd->leaves[kd->leaf_count++] = (uint32_t)ni;
        return;
    }
    collect_leaves(kd, nd->child);
    collect_leaves(kd, nd->child + 1);
}

/* Tight boxes and smallest indices of every node (children have larger indices than their parent, so
 * a reverse pass sees them first) and the list of leaves in tree order. */
static int finish_boxes(rs__kdtree *kd)
{
    kd->box = rs__arena_array(kd->arena, kd->node_count, 6 * sizeof(double));
    kd->min_idx = rs__arena_array(kd->arena, kd->node_count, sizeof(uint32_t));
    kd->leaves = rs__arena_array(kd->arena, kd->node_count, sizeof(uint32_t));
    if (!kd->box || !kd->min_idx || !kd->leaves) return RS_ENOMEM;
    for (size_t ni = kd->node_count; ni-- > 0;) {
        const kd_node *nd = &kd->nodes[ni];
        double *bx = &kd->box[6 * ni];
        const double *l = &kd->box[6 * (size_t)nd->child], *r = l + 6;
        for (int d = 0; d < 3; d++) {
            bx[d] = nd->child ? RS_MIN(l[d], r[d]) : INFINITY;
            bx[3 + d] = nd->child ? RS_MAX(l[3 + d], r[3 + d]) : -INFINITY;
        }
        uint32_t mi = nd->child ? RS_MIN(kd->min_idx[nd->child], kd->min_idx[nd->child + 1]) : UINT32_MAX;
        for (uint32_t j = nd->child ? nd->end : nd->begin; j < nd->end; j++) {
            for (int d = 0; d < 3; d++)
                bx[d] = RS_MIN(bx[d], kd->pts[3 * j + d]), bx[3 + d] = RS_MAX(bx[3 + d], kd->pts[3 * j + d]);
            mi = RS_MIN(mi, kd->perm[j]);
        }
        kd->min_idx[ni] = mi;
    }
    collect_leaves(kd, 0);
    return 0;
}

int rs__kd_build(rs__kdtree **out, const double *xyz, size_t n) { return rs__kd_build_in(out, xyz, n, NULL, NULL); }

int rs__kd_build_in(rs__kdtree **out, const double *xyz, size_t n, rs__arena *arena, volatile const int *cancel)
{
    if (n >= UINT32_MAX) return RS_ERANGE;
    rs__kdtree *kd = calloc(1, sizeof *kd);
    if (!kd) return RS_ENOMEM;
    int rc = RS_ENOMEM;
    kd->n = n;
    kd->arena = arena;
    kd->cancel = cancel;
    kd->perm = rs__arena_array(arena, n, sizeof *kd->perm);
    kd->pts = rs__arena_array(arena, n, 3 * sizeof(double));
    if (!kd->perm || !kd->pts || add_node(kd) == SIZE_MAX) goto fail;
    for (size_t i = 0; i < n; i++) kd->perm[i] = (uint32_t)i;
    if (n) memcpy(kd->pts, xyz, n * 3 * sizeof(double));
    double l0 = INFINITY, l1 = INFINITY, l2 = INFINITY, h0 = -INFINITY, h1 = -INFINITY, h2 = -INFINITY;
    for (size_t i = 0; i < n; i++) {   /* locals, not arrays: in registers (see widest_dim) */
        l0 = RS_MIN(l0, xyz[3 * i]), h0 = RS_MAX(h0, xyz[3 * i]);
        l1 = RS_MIN(l1, xyz[3 * i + 1]), h1 = RS_MAX(h1, xyz[3 * i + 1]);
        l2 = RS_MIN(l2, xyz[3 * i + 2]), h2 = RS_MAX(h2, xyz[3 * i + 2]);
    }
    double lo[3] = {l0, l1, l2}, hi[3] = {h0, h1, h2};
    if ((rc = build_node(kd, 0, 0, n, lo, hi, 0)) < 0 || (rc = finish_boxes(kd)) < 0) goto fail;
    kd->cancel = NULL;
    *out = kd;
    return 0;
fail:
    rs__kd_free(kd);
    return rc;
}

const uint32_t *rs__kd_order(const rs__kdtree *kd) { return kd->perm; }

void rs__kd_free(rs__kdtree *kd)
{
    if (!kd) return;
    rs__arena_release(kd->arena, kd->perm);
    rs__arena_release(kd->arena, kd->pts);
    rs__arena_release(kd->arena, kd->box);
    rs__arena_release(kd->arena, kd->min_idx);
    rs__arena_release(kd->arena, kd->leaves);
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

/* out[j] = the squared distance from q to the point p[3j..] (point minus query, then (x + y) + z, as
 * knn_leaf), j < m; returns the mask of those at most worst (bit j). Two points at a time where SSE2
 * is there: packed operations round as the scalar ones. */
static inline unsigned leaf_dists(double *restrict out, const double *restrict p, size_t m, const double *q,
                                  double worst)
{
    unsigned mask = 0;
    size_t j = 0;
#if defined(__SSE2__)
    __m128d qx = _mm_set1_pd(q[0]), qy = _mm_set1_pd(q[1]), qz = _mm_set1_pd(q[2]), w = _mm_set1_pd(worst);
    for (; j + 1 < m; j += 2) {
        __m128d a = _mm_loadu_pd(&p[3 * j]), b = _mm_loadu_pd(&p[3 * j + 2]), c = _mm_loadu_pd(&p[3 * j + 4]);
        __m128d dx = _mm_sub_pd(_mm_shuffle_pd(a, b, 2), qx);   /* (x0, x1) from (x0, y0), (z0, x1) */
        __m128d dy = _mm_sub_pd(_mm_shuffle_pd(a, c, 1), qy);   /* (y0, y1) from (x0, y0), (y1, z1) */
        __m128d dz = _mm_sub_pd(_mm_shuffle_pd(b, c, 2), qz);   /* (z0, z1) from (z0, x1), (y1, z1) */
        __m128d dd = _mm_add_pd(_mm_add_pd(_mm_mul_pd(dx, dx), _mm_mul_pd(dy, dy)), _mm_mul_pd(dz, dz));
        _mm_storeu_pd(&out[j], dd);
        mask |= (unsigned)_mm_movemask_pd(_mm_cmple_pd(dd, w)) << j;
    }
#endif
    for (; j < m; j++) {
        double dx = p[3 * j] - q[0], dy = p[3 * j + 1] - q[1], dz = p[3 * j + 2] - q[2];
        out[j] = dx * dx + dy * dy + dz * dz;
        mask |= (unsigned)(out[j] <= worst) << j;
    }
    return mask;
}

/* Distances of a whole leaf first (leaf_dists), then only the candidates within the current k-th
 * distance go through the ordered insertion. */
static void knn_leaf(knn_state *s, const kd_node *nd)
{
    double d[LEAF_SIZE];
    uint32_t b = nd->begin, m = nd->end - nd->begin;
    (void)leaf_dists(d, &s->kd->pts[3 * (size_t)b], m, s->q, INFINITY);
    double worst = s->count == s->k ? s->d2[s->k - 1] : INFINITY;
    for (uint32_t j = 0; j < m; j++) {
        if (d[j] > worst) continue;
        knn_offer(s, d[j], s->kd->perm[b + j]);
        if (s->count == s->k) worst = s->d2[s->k - 1];
    }
}

/* 1 if node ni, whose cell is at squared distance rd, may hold a point that ranks among the k best:
 * the list is short, or the cell is nearer than the k-th, or as near and the node holds a smaller
 * index than the k-th's (a tie it would win). Without the last test, n coincident points cost n^2. */
static int knn_may_take(const knn_state *s, double rd, size_t ni)
{
    if (s->count < s->k) return 1;
    double worst = s->d2[s->k - 1];
    return rd < worst || (rd == worst && s->kd->min_idx[ni] < s->idx[s->k - 1]);
}

/* Descend near side first; visit the far side while its cell is within the k-th distance (or at it,
 * with a smaller index than the k-th's, so that equal distances with smaller indices are never missed). rd is the squared distance from q to the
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
    /* On the plane both sides are as near: the one with the smaller index first fills the list with
     * the winners of the ties, so that coincident points prune each other. */
    if (diff == 0) near = s->kd->min_idx[nd->child] < s->kd->min_idx[nd->child + 1] ? nd->child : nd->child + 1;
    size_t far = near == nd->child ? nd->child + 1 : nd->child;
    if (knn_may_take(s, rd, near)) knn_node(s, near, rd, off);
    double old = off[d], far_rd = rd - old * old + diff * diff;
    if (knn_may_take(s, far_rd, far)) {
        off[d] = diff;
        knn_node(s, far, far_rd, off);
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

size_t rs__kd_leaf_count(const rs__kdtree *kd) { return kd->leaf_count; }

size_t rs__kd_leaf_first(const rs__kdtree *kd, size_t leaf)
{
    return leaf < kd->leaf_count ? kd->nodes[kd->leaves[leaf]].begin : kd->n;
}

const double *rs__kd_points(const rs__kdtree *kd) { return kd->pts; }

/* A kNN list entry: squared distance and tree position. */
typedef struct knn_entry {
    double d2;
    uint32_t pos;
} knn_entry;

/* All-points kNN state for one query leaf: the leaf's points are the queries, each with a list sorted
 * by (squared distance, index) that holds tree positions (the index of position t is perm[t], needed
 * only to break ties); worst is a query's k-th distance once its list is full and an upper bound of it
 * before (seed_bounds, or INFINITY); bound is the largest worst of the queries, and tie the largest
 * index that a point at exactly bound would still beat (the k-th's index of the queries whose worst
 * is bound, UINT32_MAX if one of them is short). A list's entries are 1..count: entry 0 is a
 * sentinel below every distance, so the insertion's shift needs no test of the list's start. */
typedef struct batch_state {
    const rs__kdtree *kd;
    size_t m, k;
    double q[3 * LEAF_SIZE];           /* the queries: the leaf's slice of kd->pts */
    double qc[3][LEAF_SIZE];           /* the same by coordinate (0 past m), for the gap tests */
    double worst[LEAF_SIZE];           /* per query: its k-th distance, or a bound while short */
    size_t count[LEAF_SIZE];
    knn_entry list[LEAF_SIZE][RS__KNN_MAX + 1];
    double box[6];                     /* the query leaf's tight box */
    double bound;
    uint32_t tie;                      /* the largest index a point at exactly bound could beat */
    uint32_t qbegin;                   /* the query leaf's first tree position */
} batch_state;

/* Squared distance between the boxes a and b (lo[3] then hi[3]); 0 if they overlap. With SSE2, x and
 * y side by side: max(g, 0) squared is g > 0's g * g or 0, and 0 + x is x, so it rounds alike. */
static inline double box_gap2(const double *a, const double *b)
{
#if defined(__SSE2__)
    __m128d zero = _mm_setzero_pd();
    __m128d gxy = _mm_max_pd(_mm_sub_pd(_mm_loadu_pd(a), _mm_loadu_pd(b + 3)), _mm_sub_pd(_mm_loadu_pd(b), _mm_loadu_pd(a + 3)));
    __m128d gz = _mm_max_sd(_mm_sub_sd(_mm_load_sd(a + 2), _mm_load_sd(b + 5)), _mm_sub_sd(_mm_load_sd(b + 2), _mm_load_sd(a + 5)));
    gxy = _mm_max_pd(gxy, zero), gz = _mm_max_sd(gz, zero);
    gxy = _mm_mul_pd(gxy, gxy), gz = _mm_mul_sd(gz, gz);
    return _mm_cvtsd_f64(_mm_add_sd(_mm_add_sd(gxy, _mm_unpackhi_pd(gxy, gxy)), gz));
#else
    double g2 = 0;
    for (int d = 0; d < 3; d++) {
        double g = RS_MAX(a[d] - b[3 + d], b[d] - a[3 + d]);
        if (g > 0) g2 += g * g;
    }
    return g2;
#endif
}

/* Squared distance from the point q to the box b. */
static inline double point_gap2(const double *q, const double *b)
{
    double g2 = 0;
    for (int d = 0; d < 3; d++) {
        double g = RS_MAX(b[d] - q[d], q[d] - b[3 + d]);
        if (g > 0) g2 += g * g;
    }
    return g2;
}

/* Insert the point at tree position t, at squared distance d <= the k-th distance, into query qi's
 * list if it ranks among the k best. */
static void batch_insert(batch_state *s, size_t qi, double d, uint32_t t)
{
    const uint32_t *perm = s->kd->perm;
    knn_entry *restrict e = s->list[qi];
    uint32_t i = perm[t];
    size_t at = s->count[qi] + 1;
    if (at <= s->k) {
        s->count[qi]++;
    } else {
        at = s->k;
        if (d == e[at].d2 && i > perm[e[at].pos]) return;
    }
    /* Strictly farther entries first, then equal distances with larger indices (rare); the sentinel
     * (-INFINITY) ends both. */
    knn_entry *slot = &e[at];
    while (slot[-1].d2 > d) {
        slot[0] = slot[-1];
        slot--;
    }
    while (slot[-1].d2 == d && perm[slot[-1].pos] > i) {
        slot[0] = slot[-1];
        slot--;
    }
    *slot = (knn_entry){d, t};
    if (s->count[qi] == s->k) s->worst[qi] = e[s->k].d2;
}

/* The largest index that a point at exactly query qi's worst distance would beat: its k-th's, or
 * UINT32_MAX while its list is short. */
static inline uint32_t query_tie(const batch_state *s, size_t qi)
{
    return s->count[qi] < s->k ? UINT32_MAX : s->kd->perm[s->list[qi][s->k].pos];
}

/* s->bound and s->tie from the queries' lists (tie read for the queries at the bound alone: usually
 * one index lookup a leaf). The padding slots' worst is 0, at or below every query's, so the maximum
 * may run over all slots, two at a time where SSE2 is there (the worsts are never NaN). */
static void batch_bound(batch_state *s)
{
    double bound = 0;
    uint32_t tie = 0;
#if defined(__SSE2__)
    __m128d v = _mm_loadu_pd(&s->worst[0]);
    for (size_t qi = 2; qi < LEAF_SIZE; qi += 2) v = _mm_max_pd(v, _mm_loadu_pd(&s->worst[qi]));
    bound = _mm_cvtsd_f64(_mm_max_sd(v, _mm_unpackhi_pd(v, v)));
#else
    for (size_t qi = 0; qi < LEAF_SIZE; qi++) bound = RS_MAX(bound, s->worst[qi]);
#endif
    for (size_t qi = 0; qi < s->m; qi++)
        if (s->worst[qi] == bound) tie = RS_MAX(tie, query_tie(s, qi));
    s->bound = bound, s->tie = tie;
}

/* 1 if a node at squared box distance g with smallest index mi may hold a point that some query
 * takes: nearer than bound, or at it with an index that wins the tie. */
static inline int batch_may_take(const batch_state *s, double g, uint32_t mi)
{
    return g < s->bound || (g == s->bound && mi < s->tie);
}

/* The mask of the queries (bit qi) whose k-th distance reaches the box of node ni: its gap below
 * their worst, or equal and the node holding an index that wins the tie (rare: the k-th's index is
 * read only then). The gaps are point_gap2's, by the same operations two queries at a time where
 * SSE2 is there: max(g, 0) squared is g > 0's g * g or 0, and 0 + x is x, so the sums round alike. */
static unsigned query_takes(const batch_state *s, size_t ni)
{
    const double *b = &s->kd->box[6 * ni];
    unsigned take = 0, tie = 0;
#if defined(__SSE2__)
    __m128d zero = _mm_setzero_pd();
    for (size_t qi = 0; qi < LEAF_SIZE; qi += 2) {
        __m128d g2 = zero;
        for (int d = 0; d < 3; d++) {
            __m128d q = _mm_loadu_pd(&s->qc[d][qi]);
            __m128d g = _mm_max_pd(_mm_sub_pd(_mm_set1_pd(b[d]), q), _mm_sub_pd(q, _mm_set1_pd(b[3 + d])));
            g = _mm_max_pd(g, zero);
            g2 = _mm_add_pd(g2, _mm_mul_pd(g, g));
        }
        __m128d w = _mm_loadu_pd(&s->worst[qi]);
        take |= (unsigned)_mm_movemask_pd(_mm_cmplt_pd(g2, w)) << qi;
        tie |= (unsigned)_mm_movemask_pd(_mm_cmpeq_pd(g2, w)) << qi;
    }
#else
    for (size_t qi = 0; qi < LEAF_SIZE; qi++) {
        const double q[3] = {s->qc[0][qi], s->qc[1][qi], s->qc[2][qi]};
        double g2 = point_gap2(q, b);
        take |= (unsigned)(g2 < s->worst[qi]) << qi;
        tie |= (unsigned)(g2 == s->worst[qi]) << qi;
    }
#endif
    take &= (1u << s->m) - 1, tie &= (1u << s->m) - 1;
    for (; tie; tie &= tie - 1) {
        unsigned qi = (unsigned)__builtin_ctz(tie);
        take |= (unsigned)(s->kd->min_idx[ni] < query_tie(s, qi)) << qi;
    }
    return take;
}

/* Offer the points of leaf ni to the queries whose k-th distance reaches its box. Distances are
 * computed exactly as knn_leaf does (point minus query), so the lists equal those of rs__kd_knn. */
static void batch_leaf(batch_state *s, size_t ni)
{
    const kd_node *nd = &s->kd->nodes[ni];
    const double *p = &s->kd->pts[3 * (size_t)nd->begin];
    size_t m = nd->end - nd->begin;
    for (unsigned qs = query_takes(s, ni); qs; qs &= qs - 1) {
        size_t qi = (size_t)__builtin_ctz(qs);
        double d[LEAF_SIZE];
        /* The candidates within the k-th distance on entry (about a third pass, in no pattern a
         * predictor learns) as a bit mask; the test again at insertion drops those that the leaf's
         * earlier insertions put beyond it. */
        for (unsigned c = leaf_dists(d, p, m, &s->q[3 * qi], s->worst[qi]); c; c &= c - 1) {
            unsigned j = (unsigned)__builtin_ctz(c);
            if (d[j] <= s->worst[qi]) batch_insert(s, qi, d[j], nd->begin + j);
        }
    }
    batch_bound(s);
}

/* Visit the nodes whose box is within bound of the query box, nearer child first. A node at exactly
 * bound is visited if it holds an index below tie, so equal distances with smaller indices are never
 * missed, and coincident points (all at distance 0) do not each visit the whole tree. */
static void batch_node(batch_state *s, size_t ni)
{
    const rs__kdtree *kd = s->kd;
    const kd_node *nd = &kd->nodes[ni];
    if (!nd->child) {
        batch_leaf(s, ni);
        return;
    }
    size_t a = nd->child, b = nd->child + 1;
    double ga = box_gap2(&kd->box[6 * a], s->box), gb = box_gap2(&kd->box[6 * b], s->box);
    /* At a tie on the bound (coincident points: all at 0), the smaller index first, as in knn_node;
     * at another tie, the child that holds the query leaf if one does (both boxes then touch the
     * query leaf's, at 0): its points fill the lists with near candidates sooner. */
    int own_b = kd->nodes[b].begin <= s->qbegin && s->qbegin < kd->nodes[b].end;
    if (gb < ga || (gb == ga && (ga == s->bound ? kd->min_idx[b] < kd->min_idx[a] : own_b))) {
        size_t t = a;
        double tg = ga;
        a = b, b = t, ga = gb, gb = tg;
    }
    if (batch_may_take(s, ga, kd->min_idx[a])) batch_node(s, a);
    if (batch_may_take(s, gb, kd->min_idx[b])) batch_node(s, b);
}

/* Upper bounds of the k-th distances of the m queries q from the finished lists in s (the previous
 * leaf, its neighbour in tree order): the k neighbours of a finished point p lie within
 * sqrt(kth(p)) + |p - q| of q. The margin covers the rounding of the bound and of the distances. */
static void seed_bounds(const batch_state *s, const double *q, size_t m, double *out)
{
    double rk[LEAF_SIZE];
    for (size_t pi = 0; pi < s->m; pi++) rk[pi] = sqrt(s->worst[pi]);
    for (size_t qi = 0; qi < m; qi++) {
        double best = INFINITY;
        for (size_t pi = 0; pi < s->m; pi++) {
            const double *p = &s->q[3 * pi];
            double dx = p[0] - q[3 * qi], dy = p[1] - q[3 * qi + 1], dz = p[2] - q[3 * qi + 2];
            double r = rk[pi] + sqrt(dx * dx + dy * dy + dz * dz);
            best = RS_MIN(best, r * r);
        }
        out[qi] = best * (1 + 1e-9);
    }
}

/* The kNN lists of the points of leaf li, in s; seeded (s holds the finished lists of leaf li - 1)
 * starts each query's bound from seed_bounds instead of INFINITY. Returns 0 if a list is short, which
 * only a wrong seed could cause. */
static int batch_run(batch_state *s, const rs__kdtree *kd, size_t k, size_t li, int seeded)
{
    const kd_node *nd = &kd->nodes[kd->leaves[li]];
    size_t m = nd->end - nd->begin;
    const double *q = &kd->pts[3 * (size_t)nd->begin];
    double worst[LEAF_SIZE];
    if (seeded) seed_bounds(s, q, m, worst);
    s->kd = kd, s->k = k, s->m = m, s->qbegin = nd->begin;
    memcpy(s->box, &kd->box[6 * (size_t)kd->leaves[li]], sizeof s->box);
    memcpy(s->q, q, m * 3 * sizeof(double));
    memset(s->qc, 0, sizeof s->qc);
    for (size_t qi = m; qi < LEAF_SIZE; qi++) s->worst[qi] = 0;   /* padding: no query there */
    for (size_t qi = 0; qi < m; qi++) {
        for (int d = 0; d < 3; d++) s->qc[d][qi] = q[3 * qi + (size_t)d];
        s->worst[qi] = seeded ? worst[qi] : INFINITY, s->count[qi] = 0;
        s->list[qi][0] = (knn_entry){-INFINITY, 0};
    }
    batch_bound(s);
    batch_node(s, 0);
    for (size_t qi = 0; qi < m; qi++)
        if (s->count[qi] < k) return 0;
    return 1;
}

void rs__kd_knn_leaves(const rs__kdtree *kd, size_t k, size_t begin, size_t end, uint32_t *out_idx,
                       double *out_kth_d2, uint32_t *out_pos)
{
    assert(k >= 1 && k <= kd->n && k <= RS__KNN_MAX);
    batch_state st, *s = &st;   /* about 50 KB of stack for the largest k */
    size_t first = rs__kd_leaf_first(kd, begin);
    for (size_t li = begin; li < end; li++) {
        if (!batch_run(s, kd, k, li, li > begin)) batch_run(s, kd, k, li, 0);
        uint32_t t0 = kd->nodes[kd->leaves[li]].begin;
        for (size_t qi = 0; qi < s->m; qi++) {
            size_t i = kd->perm[t0 + qi];
            const knn_entry *e = &s->list[qi][1];
            if (out_idx) {
                uint32_t *row = &out_idx[i * k];
                for (size_t a = 0; a < k; a++) row[a] = kd->perm[e[a].pos];
            }
            if (out_pos) {
                uint32_t *row = &out_pos[(t0 + qi - first) * k];
                for (size_t a = 0; a < k; a++) row[a] = e[a].pos;
            }
            out_kth_d2[i] = e[k - 1].d2;
        }
    }
}

typedef struct count_state {
    const rs__kdtree *kd;
    double q[3], r2;
    size_t cap, count;
} count_state;

/* Count the points under node ni within r2 of q, nearer child first, until cap. A node whose box is
 * farther than r2 holds none: each of the box gap's rounded terms is at most the point's. */
static void count_node(count_state *s, size_t ni)
{
    if (s->count >= s->cap || point_gap2(s->q, &s->kd->box[6 * ni]) > s->r2) return;
    const kd_node *nd = &s->kd->nodes[ni];
    if (!nd->child) {
        double d[LEAF_SIZE];
        s->count += (size_t)__builtin_popcount(leaf_dists(d, &s->kd->pts[3 * (size_t)nd->begin], nd->end - nd->begin, s->q, s->r2));
        return;
    }
    size_t near = s->q[nd->dim] < nd->split ? nd->child : nd->child + 1;
    count_node(s, near);
    count_node(s, near == nd->child ? nd->child + 1 : nd->child);
}

size_t rs__kd_count_within(const rs__kdtree *kd, const double q[3], double r2, size_t cap)
{
    if (kd->n == 0 || cap == 0) return 0;
    count_state s = {kd, {q[0], q[1], q[2]}, r2, cap, 0};
    count_node(&s, 0);
    return RS_MIN(s.count, cap);
}

typedef struct radius_state {
    const rs__kdtree *kd;
    double q[3], r2;
    size_t at_q_max, at_q;  /* the cap of hits at distance 0 (0: none) and their count so far */
    rs__hits *out;
    int status;
} radius_state;

/* 1 if the box b is the single point q: every point under it is at distance 0. */
static int box_is_point(const double *b, const double *q)
{
    return b[0] == q[0] && b[3] == q[0] && b[1] == q[1] && b[4] == q[1] && b[2] == q[2] && b[5] == q[2];
}

/* Append the hits of the leaf nd (tree order); those at distance 0 only while under the cap. */
static void radius_leaf(radius_state *s, const kd_node *nd)
{
    double d[LEAF_SIZE];
    unsigned hits = leaf_dists(d, &s->kd->pts[3 * (size_t)nd->begin], nd->end - nd->begin, s->q, s->r2);
    for (; hits; hits &= hits - 1) {
        unsigned j = (unsigned)__builtin_ctz(hits);
        if (d[j] == 0 && s->at_q_max && s->at_q++ >= s->at_q_max) continue;
        rs__hits *h = s->out;
        if (h->count == h->cap) {
            size_t cap = h->cap;
            if (rs__grow((void **)&h->idx, &cap, h->count + 1, sizeof *h->idx) < 0 ||
                rs__grow((void **)&h->d2, &h->cap, h->count + 1, sizeof *h->d2) < 0) {
                s->status = RS_ENOMEM;
                return;
            }
        }
        h->idx[h->count] = s->kd->perm[nd->begin + j];
        h->d2[h->count++] = d[j];
    }
}

/* Left child before right: the leaves in tree order, so the capped hits at distance 0 are the first
 * ones in tree order, whatever the rest of the query finds. Once the cap is reached, a node whose
 * box is the point q itself holds nothing more to take. */
static void radius_node(radius_state *s, size_t ni)
{
    const kd_node *nd = &s->kd->nodes[ni];
    if (s->at_q_max && s->at_q >= s->at_q_max && box_is_point(&s->kd->box[6 * ni], s->q)) return;
    if (!nd->child) {
        radius_leaf(s, nd);
        return;
    }
    double diff = s->q[nd->dim] - nd->split;
    if (diff <= 0 || diff * diff <= s->r2) radius_node(s, nd->child);
    if (diff >= 0 || diff * diff <= s->r2) radius_node(s, nd->child + 1);
}

/* A radius hit, sorted as one record. */
typedef struct hit {
    double d2;
    uint32_t idx;
} hit;

/* Insertion sort of the hit arrays [b, e) by (d2, idx). */
static void insertion_sort_hits(double *d2, uint32_t *idx, size_t b, size_t e)
{
    for (size_t i = b + 1; i < e; i++) {
        double d = d2[i];
        uint32_t id = idx[i];
        size_t j = i;
        while (j > b && closer(d, id, d2[j - 1], idx[j - 1])) {
            d2[j] = d2[j - 1];
            idx[j] = idx[j - 1];
            j--;
        }
        d2[j] = d, idx[j] = id;
    }
}

/* Merge the sorted runs a[b, m) and a[m, e) into out[b, e). */
static void merge_hits(hit *restrict out, const hit *restrict a, size_t b, size_t m, size_t e)
{
    size_t i = b, j = m, o = b;
    while (i < m && j < e) {
        int right = closer(a[j].d2, a[j].idx, a[i].d2, a[i].idx);
        out[o++] = right ? a[j++] : a[i++];
    }
    while (i < m) out[o++] = a[i++];
    while (j < e) out[o++] = a[j++];
}

#define HIT_RUN 16   /* sort_hits' insertion-sorted runs */

/* Sort the hits by (squared distance, index): a strict total order, so any sort gives the same
 * result. Insertion sort for short lists; for long ones (a fit set of a large cluster holds tens of
 * thousands) runs of HIT_RUN insertion-sorted in place, then merged bottom-up through a scratch copy
 * (an inlined comparison, where qsort called one per comparison); insertion alone if the scratch
 * cannot be had. */
static void sort_hits(rs__hits *h)
{
    size_t n = h->count;
    hit *t = n > 4 * HIT_RUN ? rs__malloc_array(n, 2 * sizeof *t) : NULL;
    if (!t) {
        insertion_sort_hits(h->d2, h->idx, 0, n);
        return;
    }
    for (size_t b = 0; b < n; b += HIT_RUN) insertion_sort_hits(h->d2, h->idx, b, RS_MIN(n, b + HIT_RUN));
    hit *src = t, *dst = t + n;
    for (size_t i = 0; i < n; i++) src[i] = (hit){h->d2[i], h->idx[i]};
    for (size_t w = HIT_RUN; w < n; w *= 2) {
        for (size_t b = 0; b < n; b += 2 * w) merge_hits(dst, src, b, RS_MIN(n, b + w), RS_MIN(n, b + 2 * w));
        hit *x = src;
        src = dst, dst = x;
    }
    for (size_t i = 0; i < n; i++) h->d2[i] = src[i].d2, h->idx[i] = src[i].idx;
    free(t);
}

int rs__kd_radius(const rs__kdtree *kd, const double q[3], double r, rs__hits *out)
{
    return rs__kd_radius_capped(kd, q, r, 0, out);
}

int rs__kd_radius_capped(const rs__kdtree *kd, const double q[3], double r, size_t at_q_max, rs__hits *out)
{
    out->count = 0;
    if (kd->n == 0) return 0;
    radius_state s = {kd, {q[0], q[1], q[2]}, r * r, at_q_max, 0, out, 0};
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
