/* test_kd.c - the kd-tree's exact queries (core/knn.c) against brute force where its lists are long:
 * radius hit lists of hundreds of points with many equal distances (the merge sort of long lists),
 * and the leaf-batched kNN at the largest k, with rows as tree positions (out_pos) and no index rows;
 * and the tree order itself, which the output follows, against the plain Wirth-Hoare build. */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "core/core.h"
#include "test.h"

/* Squared distance from q to point j of xyz, as the tree computes it (point minus query). */
static double dist2(const double *xyz, size_t j, const double *q)
{
    double dx = xyz[3 * j] - q[0], dy = xyz[3 * j + 1] - q[1], dz = xyz[3 * j + 2] - q[2];
    return dx * dx + dy * dy + dz * dz;
}

/* 1 if (da, ia) comes before (db, ib). */
static int before(double da, uint32_t ia, double db, uint32_t ib)
{
    return da < db || (da == db && ia < ib);
}

/* The points of xyz within r of q into idx/d2 (room for n), sorted by (d2, index); returns the count. */
static size_t brute_radius(const double *xyz, size_t n, const double *q, double r, uint32_t *idx, double *d2)
{
    size_t c = 0;
    for (size_t j = 0; j < n; j++) {
        double d = dist2(xyz, j, q);
        if (d > r * r) continue;
        size_t at = c++;
        while (at > 0 && before(d, (uint32_t)j, d2[at - 1], idx[at - 1])) d2[at] = d2[at - 1], idx[at] = idx[at - 1], at--;
        d2[at] = d, idx[at] = (uint32_t)j;
    }
    return c;
}

/* The k nearest of q by (d2, index) into idx/d2 (k entries), by a full sorted list. */
static void brute_knn(const double *xyz, size_t n, const double *q, size_t k, uint32_t *idx, double *d2,
                      uint32_t *scratch_idx, double *scratch_d2)
{
    size_t c = brute_radius(xyz, n, q, INFINITY, scratch_idx, scratch_d2);
    ASSERT_TRUE(c >= k);
    memcpy(idx, scratch_idx, k * sizeof *idx);
    memcpy(d2, scratch_d2, k * sizeof *d2);
}

/* An integer lattice of side^3 points, every point of the first `doubled` repeated once at the end:
 * distances tie everywhere, and some at 0. Returns the point count. */
static size_t lattice(double *xyz, size_t side, size_t doubled)
{
    size_t n = 0;
    for (size_t i = 0; i < side * side * side; i++, n++) {
        xyz[3 * n] = (double)(i % side), xyz[3 * n + 1] = (double)(i / side % side), xyz[3 * n + 2] = (double)(i / side / side);
    }
    for (size_t i = 0; i < doubled; i++, n++) memcpy(&xyz[3 * n], &xyz[3 * i], 3 * sizeof *xyz);
    return n;
}

/* Radius queries whose hits run to hundreds (long lists are merge-sorted), with ties of distance at
 * every radius and duplicated points: the same hits in the same (d2, index) order as brute force. */
static void test_kd_radius_long_lists(void)
{
    size_t side = 14, extra = 500, cap = side * side * side + extra;
    double *xyz = malloc(cap * 3 * sizeof *xyz), *d2 = malloc(cap * sizeof *d2);
    uint32_t *idx = malloc(cap * sizeof *idx);
    ASSERT_TRUE(xyz && d2 && idx);
    size_t n = lattice(xyz, side, extra);
    rs__kdtree *kd;
    ASSERT_EQ(rs__kd_build(&kd, xyz, n), 0);
    rs__hits h = {0};
    const double qs[4][3] = {{6, 6, 6}, {0, 0, 0}, {3.5, 7.25, 2}, {13, 0.5, 6.5}};
    const double rs[4] = {2, 3, 4.5, 6};
    size_t longest = 0;
    for (size_t a = 0; a < 4; a++)
        for (size_t b = 0; b < 4; b++) {
            size_t c = brute_radius(xyz, n, qs[a], rs[b], idx, d2);
            ASSERT_EQ(rs__kd_radius(kd, qs[a], rs[b], &h), 0);
            ASSERT_EQ(h.count, c);
            for (size_t j = 0; j < c; j++) {
                ASSERT_EQ(h.idx[j], idx[j]);
                ASSERT_TRUE(h.d2[j] == d2[j]);
            }
            longest = c > longest ? c : longest;
        }
    ASSERT_TRUE(longest > 500);   /* the lists go far beyond the insertion sort's 64 */
    rs__hits_free(&h);
    rs__kd_free(kd);
    free(xyz), free(d2), free(idx);
}

/* The leaf-batched kNN at k = RS__KNN_MAX and at 40 on a lattice with duplicates and on random points,
 * rows as tree positions only (out_idx NULL), over two leaf ranges: each row's points, mapped through
 * rs__kd_order, and its k-th distance equal brute force. */
static int leaf_rows_match(const double *xyz, size_t n, size_t k)
{
    rs__kdtree *kd;
    if (rs__kd_build(&kd, xyz, n) < 0) return -1;
    const uint32_t *order = rs__kd_order(kd);
    size_t leaves = rs__kd_leaf_count(kd), cut = leaves / 2;
    uint32_t *pos = malloc(n * k * sizeof *pos), *si = malloc(n * sizeof *si), ib[RS__KNN_MAX];
    double *kth = malloc(n * sizeof *kth), *sd = malloc(n * sizeof *sd), db[RS__KNN_MAX];
    int bad = !pos || !si || !kth || !sd;
    if (!bad) {
        rs__kd_knn_leaves(kd, k, 0, cut, NULL, kth, pos);
        rs__kd_knn_leaves(kd, k, cut, leaves, NULL, kth, pos + (rs__kd_leaf_first(kd, cut) * k));
    }
    for (size_t t = 0; t < n && !bad; t++) {
        size_t i = order[t];
        brute_knn(xyz, n, &xyz[3 * i], k, ib, db, si, sd);
        bad = kth[i] != db[k - 1];
        for (size_t a = 0; a < k && !bad; a++) bad = order[pos[t * k + a]] != ib[a];
    }
    free(pos), free(si), free(kth), free(sd);
    rs__kd_free(kd);
    return bad;
}

static void test_kd_knn_leaves_long_rows(void)
{
    size_t side = 9, extra = 100, n = side * side * side + extra;
    double *xyz = malloc(n * 3 * sizeof *xyz);
    ASSERT_TRUE(xyz != NULL);
    ASSERT_EQ(lattice(xyz, side, extra), n);
    ASSERT_EQ(leaf_rows_match(xyz, n, RS__KNN_MAX), 0);
    ASSERT_EQ(leaf_rows_match(xyz, n, 40), 0);
    unsigned long long s = 21;
    for (size_t i = 0; i < 3 * n; i++) xyz[i] = rs_test_rand(&s) * 4 - 2;
    ASSERT_EQ(leaf_rows_match(xyz, n, RS__KNN_MAX), 0);
    ASSERT_EQ(leaf_rows_match(xyz, n, 7), 0);
    free(xyz);
}

/* The reference build: knn.c's tree order as the plain loops give it (widest dimension measured from
 * the points at depth < 3, else from the box; Wirth's selection with Hoare passes stopping on equal
 * keys; leaves of 12), on perm and the tree-order coordinates pts. */
static void ref_swap(uint32_t *perm, double *pts, ptrdiff_t i, ptrdiff_t j)
{
    uint32_t t = perm[i];
    perm[i] = perm[j], perm[j] = t;
    for (int d = 0; d < 3; d++) {
        double v = pts[3 * i + d];
        pts[3 * i + d] = pts[3 * j + d], pts[3 * j + d] = v;
    }
}

static void ref_build(uint32_t *perm, double *pts, size_t b, size_t e, const double lo[3], const double hi[3], int depth)
{
    if (e - b <= 12) return;
    int dim = 0;
    double l3[3] = {INFINITY, INFINITY, INFINITY}, h3[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (size_t i = b; depth < 3 && i < e; i++)
        for (int d = 0; d < 3; d++) l3[d] = fmin(l3[d], pts[3 * i + d]), h3[d] = fmax(h3[d], pts[3 * i + d]);
    const double *bl = depth < 3 ? l3 : lo, *bh = depth < 3 ? h3 : hi;
    for (int d = 1; d < 3; d++)
        if (bh[d] - bl[d] > bh[dim] - bl[dim]) dim = d;
    ptrdiff_t l = (ptrdiff_t)b, r = (ptrdiff_t)e - 1, k = (ptrdiff_t)(b + (e - b) / 2);
#define RKEY(i) pts[3 * (i) + dim]
    while (l < r) {
        double x0 = RKEY(l), x1 = RKEY(k), x2 = RKEY(r);
        double pivot = x0 < x1 ? (x1 < x2 ? x1 : (x0 < x2 ? x2 : x0)) : (x0 < x2 ? x0 : (x1 < x2 ? x2 : x1));
        ptrdiff_t i = l, j = r;
        do {
            while (RKEY(i) < pivot) i++;
            while (pivot < RKEY(j)) j--;
            if (i <= j) ref_swap(perm, pts, i++, j--);
        } while (i <= j);
        if (j < k) l = i;
        if (k < i) r = j;
    }
    double split = RKEY(k);
#undef RKEY
    double lhi[3] = {hi[0], hi[1], hi[2]}, rlo[3] = {lo[0], lo[1], lo[2]};
    lhi[dim] = split, rlo[dim] = split;
    ref_build(perm, pts, b, (size_t)k, lo, lhi, depth + 1);
    ref_build(perm, pts, (size_t)k, e, rlo, hi, depth + 1);
}

/* 0 if rs__kd_order of xyz is the reference build's order; -1 if not or out of memory. */
static int order_matches(const double *xyz, size_t n)
{
    uint32_t *perm = malloc(n * sizeof *perm);
    double *pts = malloc(n * 3 * sizeof *pts);
    rs__kdtree *kd = NULL;
    int rc = -1;
    if (!perm || !pts) goto out;
    double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (size_t i = 0; i < n; i++) {
        perm[i] = (uint32_t)i;
        for (int d = 0; d < 3; d++) lo[d] = fmin(lo[d], xyz[3 * i + d]), hi[d] = fmax(hi[d], xyz[3 * i + d]);
    }
    memcpy(pts, xyz, n * 3 * sizeof *pts);
    ref_build(perm, pts, 0, n, lo, hi, 0);
    if (rs__kd_build(&kd, xyz, n) < 0) goto out;
    rc = memcmp(rs__kd_order(kd), perm, n * sizeof *perm) ? -1 : 0;
out:
    rs__kd_free(kd);
    free(perm);
    free(pts);
    return rc;
}

/* The tree order is the plain Wirth-Hoare build's, entry for entry (the block partition makes the same
 * swaps): on random points, on few distinct coordinates (long runs of keys equal to the pivot), on
 * sorted and reversed input, and on a plane (one dimension constant). */
static void test_kd_order_is_wirths(void)
{
    size_t n = 60000;
    double *xyz = malloc(n * 3 * sizeof *xyz);
    ASSERT_TRUE(xyz != NULL);
    unsigned long long s = 5;
    for (size_t i = 0; i < 3 * n; i++) xyz[i] = rs_test_rand(&s);
    ASSERT_EQ(order_matches(xyz, n), 0);
    for (size_t i = 0; i < 3 * n; i++) xyz[i] = floor(rs_test_rand(&s) * 5);
    ASSERT_EQ(order_matches(xyz, n), 0);
    for (size_t i = 0; i < n; i++) xyz[3 * i] = (double)i, xyz[3 * i + 1] = (double)(i % 977), xyz[3 * i + 2] = 0.5;
    ASSERT_EQ(order_matches(xyz, n), 0);
    for (size_t i = 0; i < n; i++) xyz[3 * i] = (double)(n - i), xyz[3 * i + 1] = floor(rs_test_rand(&s) * 300);
    ASSERT_EQ(order_matches(xyz, n), 0);
    for (size_t i = 0; i < 3 * n; i++) xyz[i] = 1.0;
    ASSERT_EQ(order_matches(xyz, 1000), 0);
    free(xyz);
}

int main(int argc, char **argv)
{
    RUN_TEST(test_kd_radius_long_lists);
    RUN_TEST(test_kd_knn_leaves_long_rows);
    RUN_TEST(test_kd_order_is_wirths);
    return rs_test_finish(argv[0]);
}
