/* test_core.c - the compute stages: exact kNN, analytic normals and curvatures, mean-shift modes,
 * clustering invariants, curvature-aware density and the paper's controls, splat placement. */
#include <stdint.h>

#include "pipeline.h"
#include "shapes.h"

/* ---- helpers ---- */

static rs_ctx *ctx_with(double threshold, double w_pos, unsigned threads)
{
    rs_params p = rs_params_default();
    p.target_ratio = 0;   /* the paper's rule */
    p.threshold = threshold;
    p.w_pos = w_pos;
    p.w_normal = 1.0 - w_pos;
    p.threads = threads;
    rs_ctx *ctx = NULL;
    if (rs_ctx_create(&ctx) < 0) return NULL;
    if (rs_ctx_set_params(ctx, &p) == 0) return ctx;
    rs_ctx_free(ctx);
    return NULL;
}

static int resample(rs_result *r, const double *xyz, const float *nrm, size_t n, size_t core,
                    double threshold, double w_pos)
{
    rs_ctx *ctx = ctx_with(threshold, w_pos, 2);
    rs_tile t = {{xyz, nrm, n}, core};
    int rc = ctx ? rs_resample(ctx, &t, r) : -1;
    rs_ctx_free(ctx);
    return rc;
}

/* Brute-force k nearest by (d2, index). */
static void brute_knn(const double *xyz, size_t n, const double *q, size_t k, uint32_t *idx, double *d2)
{
    for (size_t a = 0; a < k; a++) d2[a] = INFINITY, idx[a] = UINT32_MAX;
    for (size_t i = 0; i < n; i++) {
        double dx = xyz[3 * i] - q[0], dy = xyz[3 * i + 1] - q[1], dz = xyz[3 * i + 2] - q[2];
        double d = dx * dx + dy * dy + dz * dz;
        size_t pos = k;
        while (pos > 0 && (d < d2[pos - 1] || (d == d2[pos - 1] && i < idx[pos - 1]))) pos--;
        if (pos == k) continue;
        for (size_t a = k - 1; a > pos; a--) d2[a] = d2[a - 1], idx[a] = idx[a - 1];
        d2[pos] = d, idx[pos] = (uint32_t)i;
    }
}

static int leaf_knn_matches(const rs__kdtree *kd, const double *xyz, size_t n, size_t k);

/* 0 if kd-tree kNN, radius and leaf-batched kNN queries equal brute force for every point. */
static int knn_matches(const double *xyz, size_t n, size_t k)
{
    rs__kdtree *kd;
    if (rs__kd_build(&kd, xyz, n) < 0) return -1;
    uint32_t ia[64], ib[64];
    double da[64], db[64];
    rs__hits hits = {0};
    int bad = 0;
    for (size_t i = 0; i < n && !bad; i++) {
        size_t got = rs__kd_knn(kd, &xyz[3 * i], k, ia, da);
        brute_knn(xyz, n, &xyz[3 * i], k, ib, db);
        if (got != RS_MIN(k, n)) bad = 1;
        for (size_t a = 0; a < got && !bad; a++) bad = ia[a] != ib[a] || da[a] != db[a];
        /* radius = the k-th distance: exactly the points at most that far */
        double r = sqrt(db[got - 1]);
        if (!bad && rs__kd_radius(kd, &xyz[3 * i], r, &hits) == 0) {
            size_t expect = 0;
            for (size_t j = 0; j < n; j++) {
                double dx = xyz[3 * j] - xyz[3 * i], dy = xyz[3 * j + 1] - xyz[3 * i + 1],
                       dz = xyz[3 * j + 2] - xyz[3 * i + 2];
                expect += dx * dx + dy * dy + dz * dz <= r * r;
            }
            bad = hits.count != expect;
            for (size_t a = 1; a < hits.count && !bad; a++) bad = hits.d2[a] < hits.d2[a - 1];
        }
        /* the capped count at the k-th squared distance (ties included) and one ulp below it */
        for (int below = 0; below < 2 && !bad; below++) {
            double r2 = below ? nextafter(db[got - 1], 0) : db[got - 1];
            size_t expect = 0, cap = k / 2 + 1;
            for (size_t j = 0; j < n; j++) {
                double dx = xyz[3 * j] - xyz[3 * i], dy = xyz[3 * j + 1] - xyz[3 * i + 1],
                       dz = xyz[3 * j + 2] - xyz[3 * i + 2];
                expect += dx * dx + dy * dy + dz * dz <= r2;
            }
            bad = rs__kd_count_within(kd, &xyz[3 * i], r2, n) != expect ||
                  rs__kd_count_within(kd, &xyz[3 * i], r2, cap) != RS_MIN(expect, cap);
        }
    }
    rs__hits_free(&hits);
    if (!bad && k <= n) bad = leaf_knn_matches(kd, xyz, n, k);
    rs__kd_free(kd);
    return bad;
}

/* 0 if the leaf-batched kNN equals brute force for every point, run over the leaves in two ranges
 * (each range's first leaf starts unbounded, the others from the previous leaf's lists). */
static int leaf_knn_matches(const rs__kdtree *kd, const double *xyz, size_t n, size_t k)
{
    uint32_t *nbr = malloc(n * k * sizeof *nbr), ib[64];
    double *kth = malloc(n * sizeof *kth), db[64];
    size_t leaves = rs__kd_leaf_count(kd), cut = leaves / 3;
    int bad = !nbr || !kth;
    if (!bad) {
        rs__kd_knn_leaves(kd, k, 0, cut, nbr, kth, NULL);
        rs__kd_knn_leaves(kd, k, cut, leaves, nbr, kth, NULL);
    }
    for (size_t i = 0; i < n && !bad; i++) {
        brute_knn(xyz, n, &xyz[3 * i], k, ib, db);
        bad = kth[i] != db[k - 1] || memcmp(&nbr[i * k], ib, k * sizeof *ib) != 0;
    }
    free(nbr), free(kth);
    return bad;
}

/* ---- kNN ---- */

static void test_knn_random(void)
{
    size_t n = 3000;
    double *xyz = shape_alloc(n);
    unsigned long long s = 11;
    for (size_t i = 0; i < 3 * n; i++) xyz[i] = rs_test_rand(&s) * 10 - 5;
    ASSERT_EQ(knn_matches(xyz, n, 16), 0);
    ASSERT_EQ(knn_matches(xyz, 5, 16), 0);   /* fewer points than k */
    /* k = 1 and 3 shrink a query's k-th distance inside a leaf scan (the candidates gathered on
     * entry must be tested again at insertion); k = 40 fills lists from several leaves */
    ASSERT_EQ(knn_matches(xyz, n, 1), 0);
    ASSERT_EQ(knn_matches(xyz, n, 3), 0);
    ASSERT_EQ(knn_matches(xyz, n, 40), 0);
    free(xyz);
}

static void test_knn_degenerate(void)
{
    size_t n = 1200;
    double *xyz = shape_alloc(n);
    /* duplicates: 200 distinct points, each 6 times */
    unsigned long long s = 5;
    for (size_t i = 0; i < 200; i++) {
        double p[3] = {rs_test_rand(&s), rs_test_rand(&s), rs_test_rand(&s)};
        for (size_t c = 0; c < 6; c++) memcpy(&xyz[3 * (i * 6 + c)], p, sizeof p);
    }
    ASSERT_EQ(knn_matches(xyz, n, 16), 0);
    ASSERT_EQ(knn_matches(xyz, n, 1), 0);   /* ties at distance 0 decided by index inside a leaf */
    ASSERT_EQ(knn_matches(xyz, n, 3), 0);
    /* coplanar integer grid: many exact distance ties */
    for (size_t i = 0; i < n; i++) xyz[3 * i] = (double)(i % 40), xyz[3 * i + 1] = (double)(i / 40), xyz[3 * i + 2] = 0;
    ASSERT_EQ(knn_matches(xyz, n, 16), 0);
    /* collinear, evenly spaced, and all points identical */
    for (size_t i = 0; i < n; i++) xyz[3 * i] = 0.5 * (double)i, xyz[3 * i + 1] = 2 * 0.5 * (double)i, xyz[3 * i + 2] = -1;
    ASSERT_EQ(knn_matches(xyz, n, 16), 0);
    for (size_t i = 0; i < 3 * n; i++) xyz[i] = 3.25;
    ASSERT_EQ(knn_matches(xyz, 100, 16), 0);
    free(xyz);
}

/* The capped radius query: of the copies at the query point only the first at_q_max, every other
 * point within the radius, sorted; and the kNN of a large set of identical points: the k smallest
 * indices (the tie-aware pruning keeps the tie-break). */
static void test_knn_coincident(void)
{
    size_t n = 5000, copies = 4000;
    double *xyz = shape_alloc(n);
    unsigned long long s = 9;
    for (size_t i = 0; i < n; i++)
        for (int d = 0; d < 3; d++) xyz[3 * i + d] = i < copies ? 0.5 : rs_test_rand(&s);
    rs__kdtree *kd;
    ASSERT_EQ(rs__kd_build(&kd, xyz, n), 0);
    const double q[3] = {0.5, 0.5, 0.5};
    double r = 0.2;
    size_t within = 0;
    for (size_t i = copies; i < n; i++) {
        double dx = xyz[3 * i] - q[0], dy = xyz[3 * i + 1] - q[1], dz = xyz[3 * i + 2] - q[2];
        within += dx * dx + dy * dy + dz * dz <= r * r;
    }
    rs__hits h = {0};
    ASSERT_EQ(rs__kd_radius_capped(kd, q, r, 32, &h), 0);
    ASSERT_EQ(h.count, 32 + within);
    size_t zeros = 0;
    for (size_t a = 0; a < h.count; a++) zeros += h.d2[a] == 0;
    ASSERT_EQ(zeros, 32);
    for (size_t a = 1; a < h.count; a++)
        ASSERT_TRUE(h.d2[a] > h.d2[a - 1] || (h.d2[a] == h.d2[a - 1] && h.idx[a] > h.idx[a - 1]));
    ASSERT_EQ(rs__kd_radius(kd, q, r, &h), 0);   /* uncapped: every copy */
    ASSERT_EQ(h.count, copies + within);
    rs__hits_free(&h);
    uint32_t idx[16];
    double d2[16];
    ASSERT_EQ(rs__kd_knn(kd, q, 16, idx, d2), 16);
    for (uint32_t a = 0; a < 16; a++) ASSERT_EQ(idx[a], a);
    rs__kd_free(kd);
    ASSERT_EQ(knn_matches(xyz, 1500, 16), 0);   /* 1500 copies: batched and single queries exact */
    free(xyz);
}

/* ---- analytic geometry ---- */

static void test_sphere_normals_curvature(void)
{
    size_t n = 60000;
    double R = 2.0, c[3] = {10, -5, 3};
    double *xyz = shape_alloc(n);
    shape_sphere(xyz, n, R, c, 42);
    rs_result r;
    ASSERT_EQ(resample(&r, xyz, NULL, n, n, 0.10, 0.2), 0);
    double worst_angle = 0, worst_k = 0, worst_off = 0;
    for (size_t i = 0; i < r.splat_count; i++) {
        const rs_splat *sp = &r.splats[i];
        double d[3] = {sp->center[0] - c[0], sp->center[1] - c[1], sp->center[2] - c[2]};
        double l = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        double cosang = (d[0] * sp->normal[0] + d[1] * sp->normal[1] + d[2] * sp->normal[2]) / l;
        worst_angle = fmax(worst_angle, acos(fmin(1.0, cosang)) * 180 / 3.141592653589793);
        worst_k = fmax(worst_k, fmax(fabs(sp->k1 * R - 1), fabs(sp->k2 * R - 1)));
        worst_off = fmax(worst_off, fabs(l - R));
    }
    /* outward (cosang > 0 is included in the angle bound), radial within 1 degree */
    ASSERT_TRUE(worst_angle < 1.0);
    ASSERT_TRUE(worst_k < 0.05);
    ASSERT_TRUE(worst_off < 1e-3 * R);
    rs_result_free(&r);
    free(xyz);
}

static void test_raw_centroid_inside(void)
{
    size_t n = 40000;
    double R = 1.0, c[3] = {0, 0, 0};
    double *xyz = shape_alloc(n);
    shape_sphere(xyz, n, R, c, 3);
    rs_params p = rs_params_default();
    p.raw_centroid = 1;
    rs_ctx *ctx;
    ASSERT_EQ(rs_ctx_create(&ctx), 0);
    ASSERT_EQ(rs_ctx_set_params(ctx, &p), 0);
    rs_tile t = {{xyz, NULL, n}, n};
    rs_result r;
    ASSERT_EQ(rs_resample(ctx, &t, &r), 0);
    double mean_off = 0;
    for (size_t i = 0; i < r.splat_count; i++) {
        const double *q = r.splats[i].center;
        mean_off += sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]) - R;
    }
    mean_off /= (double)r.splat_count;
    /* the centroid of a cap of radius a sits about a^2 / 4R inside (a^2 / 2R at its rim) */
    ASSERT_TRUE(mean_off < -1e-4 * R);
    rs_result_free(&r);
    rs_ctx_free(ctx);
    free(xyz);
}

static void test_plane_flat(void)
{
    size_t n = 20000;
    double *xyz = shape_alloc(n);
    shape_plane(xyz, n, 1.0, 8);
    rs_result r;
    ASSERT_EQ(resample(&r, xyz, NULL, n, n, 0.10, 0.2), 0);
    ASSERT_TRUE(r.splat_count > 0);
    for (size_t i = 0; i < r.splat_count; i++) {
        ASSERT_TRUE(fabs(r.splats[i].k1) < 1e-6 && fabs(r.splats[i].k2) < 1e-6);
        ASSERT_TRUE(fabs(fabs(r.splats[i].normal[2]) - 1) < 1e-6);
        ASSERT_TRUE(fabs(r.splats[i].center[2]) < 1e-9);
    }
    rs_result_free(&r);
    free(xyz);
}

static void test_cylinder(void)
{
    size_t n = 60000;
    double R = 0.5, H = 2.0;
    double *xyz = shape_alloc(n);
    shape_cylinder(xyz, n, R, H, 9);
    rs_result r;
    ASSERT_EQ(resample(&r, xyz, NULL, n, n, 0.10, 0.2), 0);
    size_t checked = 0;
    for (size_t i = 0; i < r.splat_count; i++) {
        const rs_splat *sp = &r.splats[i];
        if (sp->center[2] < 0.1 * H || sp->center[2] > 0.9 * H) continue;   /* away from open rims */
        checked++;
        ASSERT_NEAR(sp->k1 * R, 1.0, 0.05);
        ASSERT_TRUE(fabs(sp->k2 * R) < 0.05);
        ASSERT_TRUE(fabs(sp->major[2]) > cos(5 * 3.141592653589793 / 180));   /* along the axis */
        ASSERT_TRUE(sp->axis_major > sp->axis_minor);
    }
    ASSERT_TRUE(checked > r.splat_count / 2);
    rs_result_free(&r);
    free(xyz);
}

/* ---- mean-shift ---- */

/* Joint position/normal distance between the modes of points i and j. */
static double mode_dist(const rs__analysis *a, size_t i, size_t j)
{
    double d = 0;
    for (int c = 0; c < 3; c++)
        d += pow(a->mode_pos[3 * i + c] - a->mode_pos[3 * j + c], 2) +
             pow(a->mode_nrm[3 * i + c] - a->mode_nrm[3 * j + c], 2);
    return sqrt(d);
}

/* Two groups of 24 points (0..23, 24..47): the modes form two tight groups, far apart. */
static void check_two_modes(const double *xyz, const float *nrm, size_t n)
{
    rs_ctx *ctx = ctx_with(0.1, 0.2, 1);
    rs_tile t = {{xyz, nrm, n}, n};
    rs__analysis a;
    ASSERT_EQ(rs__analyze(ctx, &t, &a, NULL), 0);
    double intra = 0, inter = INFINITY;
    for (size_t i = 0; i < n; i++)
        for (size_t j = i + 1; j < n; j++) {
            double d = mode_dist(&a, i, j);
            if ((i < 24) == (j < 24)) intra = fmax(intra, d);
            else inter = fmin(inter, d);
        }
    ASSERT_TRUE(intra * 10 < inter);
    rs__analysis_free(&a);
    rs_ctx_free(ctx);
}

static void test_meanshift_two_groups(void)
{
    double xyz[3 * 48];
    float nrm[3 * 48];
    unsigned long long s = 2;
    /* apart in position, same normal */
    for (size_t i = 0; i < 48; i++) {
        xyz[3 * i] = (i < 24 ? 0 : 100) + 0.1 * rs_test_rand(&s);
        xyz[3 * i + 1] = 0.1 * rs_test_rand(&s);
        xyz[3 * i + 2] = 0;
        nrm[3 * i] = 0, nrm[3 * i + 1] = 0, nrm[3 * i + 2] = 1;
    }
    check_two_modes(xyz, nrm, 48);
    /* interleaved in position, apart in normal only (+z and +x) */
    for (size_t i = 0; i < 48; i++) {
        xyz[3 * i] = 0.1 * rs_test_rand(&s), xyz[3 * i + 1] = 0.1 * rs_test_rand(&s), xyz[3 * i + 2] = 0;
        nrm[3 * i] = i < 24 ? 0.0f : 1.0f, nrm[3 * i + 1] = 0, nrm[3 * i + 2] = i < 24 ? 1.0f : 0.0f;
    }
    check_two_modes(xyz, nrm, 48);
}

static void test_meanshift_plane_still(void)
{
    size_t side = 60, n = side * side;
    double sp = 0.01, *xyz = shape_alloc(n);
    for (size_t i = 0; i < n; i++) {
        xyz[3 * i] = sp * (double)(i % side), xyz[3 * i + 1] = sp * (double)(i / side), xyz[3 * i + 2] = 0;
    }
    rs_ctx *ctx = ctx_with(0.1, 0.2, 2);
    rs_tile t = {{xyz, NULL, n}, n};
    rs__analysis a;
    ASSERT_EQ(rs__analyze(ctx, &t, &a, NULL), 0);
    double worst = 0;
    for (size_t i = 0; i < n; i++) {
        double d = 0;
        size_t gx = i % side, gy = i / side, edge = RS_MIN(RS_MIN(gx, gy), RS_MIN(side - 1 - gx, side - 1 - gy));
        for (int c = 0; c < 3; c++) d += pow(a.mode_pos[3 * i + c] - xyz[3 * i + c], 2);
        ASSERT_TRUE(fabs(a.mode_pos[3 * i + 2]) < 1e-9);   /* stays on the plane */
        if (edge >= 3) worst = fmax(worst, sqrt(d));       /* the rim moves inwards: density falls off */
    }
    ASSERT_TRUE(worst < sp);
    rs__analysis_free(&a);
    rs_ctx_free(ctx);
    free(xyz);
}

/* ---- clustering ---- */

static void test_variation_terms(void)
{
    double pos[3 * 40];
    float nrm[3 * 40];
    uint32_t idx[40];
    unsigned long long s = 4;
    double dpos, dnrm;
    rs_params p = rs_params_default();
    for (uint32_t i = 0; i < 40; i++) idx[i] = i;
    /* flat, parallel: no variation */
    for (size_t i = 0; i < 40; i++) {
        pos[3 * i] = rs_test_rand(&s), pos[3 * i + 1] = rs_test_rand(&s), pos[3 * i + 2] = 0;
        nrm[3 * i] = 0, nrm[3 * i + 1] = 0, nrm[3 * i + 2] = 1;
    }
    ASSERT_NEAR(rs__variation(pos, nrm, idx, 40, p.w_pos, p.w_normal, &dpos, &dnrm), 0, 1e-9);
    /* position term alone splits at the defaults: a 3D clump with parallel normals */
    for (size_t i = 0; i < 40; i++) pos[3 * i + 2] = rs_test_rand(&s);
    ASSERT_TRUE(rs__variation(pos, nrm, idx, 40, p.w_pos, p.w_normal, &dpos, &dnrm) > p.threshold);
    ASSERT_TRUE(dnrm < 1e-6 && dpos > 0.5);
    /* normal term alone splits at the defaults: flat positions, normals spread by +-30 degrees */
    for (size_t i = 0; i < 40; i++) {
        double a = (rs_test_rand(&s) - 0.5) * 60 * 3.141592653589793 / 180;
        pos[3 * i + 2] = 0;
        nrm[3 * i] = (float)sin(a), nrm[3 * i + 1] = 0, nrm[3 * i + 2] = (float)cos(a);
    }
    ASSERT_TRUE(rs__variation(pos, nrm, idx, 40, p.w_pos, p.w_normal, &dpos, &dnrm) > p.threshold);
    ASSERT_TRUE(dpos < 1e-6 && dnrm > 0.125);
}

static void test_cluster_invariants(void)
{
    size_t n = 30000, core = 21000;
    double *xyz = shape_alloc(n);
    shape_wavy(xyz, n, 1.0, 0.02, 0.08, 13);
    rs_result r;
    ASSERT_EQ(resample(&r, xyz, NULL, n, core, 0.10, 0.2), 0);
    uint32_t *count = calloc(r.splat_count, sizeof *count);
    for (size_t i = 0; i < core; i++) {
        ASSERT_TRUE(r.labels[i] < r.splat_count);
        count[r.labels[i]]++;
    }
    size_t sum = 0;
    for (size_t c = 0; c < r.splat_count; c++) {
        ASSERT_EQ(count[c], r.splats[c].point_count);
        ASSERT_TRUE(count[c] >= 1 && count[c] <= 30);
        sum += r.splats[c].point_count;
    }
    ASSERT_EQ(sum, core);   /* halo points are in no cluster */
    free(count);
    rs_result_free(&r);
    free(xyz);
}

/* Halo points beyond the core's kNN rows are position-only support: they get no row and no normal,
 * and dropping them leaves the core's rows, bandwidths and modes exactly as they were. */
static void test_halo_inactive(void)
{
    size_t n = 30000, core = 0, k = 16;
    double *src = shape_alloc(n), *xyz = shape_alloc(n), *red = shape_alloc(n);
    shape_wavy(src, n, 1.0, 0.02, 0.08, 17);
    for (int pass = 0; pass < 2; pass++)   /* core: x < 0.2 first, then the halo, order kept */
        for (size_t i = 0, o = pass ? core : 0; i < n; i++)
            if ((src[3 * i] < 0.2) == !pass) memcpy(&xyz[3 * (pass ? o++ : core++)], &src[3 * i], 3 * sizeof *xyz);
    rs_ctx *ctx = ctx_with(0.1, 0.2, 2);
    rs_tile t = {{xyz, NULL, n}, core};
    rs__analysis a, b;
    ASSERT_EQ(rs__analyze(ctx, &t, &a, NULL), 0);
    uint32_t *map = malloc(n * sizeof *map);
    size_t m = 0;
    for (size_t i = 0; i < n; i++) {
        map[i] = a.active[i] ? (uint32_t)m : UINT32_MAX;
        if (a.active[i]) memcpy(&red[3 * m++], &xyz[3 * i], 3 * sizeof *red);
        if (i < core) ASSERT_TRUE(a.active[i]);
        for (size_t e = 0; i < core && e < k; e++) ASSERT_TRUE(a.active[a.nbr[i * k + e]]);
        if (!a.active[i]) ASSERT_TRUE(a.h[i] == 0 && a.nbr[i * k] == i && a.nrm[3 * i + 2] == 0);
    }
    ASSERT_TRUE(m > core && m < n - (n - core) / 2);   /* most of the halo is inactive */
    rs_tile tr = {{red, NULL, m}, core};
    ASSERT_EQ(rs__analyze(ctx, &tr, &b, NULL), 0);
    for (size_t i = 0; i < core; i++) {
        ASSERT_TRUE(a.h[i] == b.h[i] && a.nbr_count[i] == b.nbr_count[i]);
        for (size_t e = 0; e < k; e++) ASSERT_EQ(map[a.nbr[i * k + e]], b.nbr[i * k + e]);
        int sign = a.mode_nrm[3 * i] == b.mode_nrm[3 * i] ? 1 : -1;   /* orientation may differ */
        for (int d = 0; d < 3; d++) {
            ASSERT_TRUE(a.mode_pos[3 * i + d] == b.mode_pos[3 * i + d]);
            ASSERT_TRUE(a.mode_nrm[3 * i + d] == sign * b.mode_nrm[3 * i + d]);
        }
    }
    rs__analysis_free(&a);
    rs__analysis_free(&b);
    rs_ctx_free(ctx);
    free(map), free(src), free(xyz), free(red);
}

static void test_threads_identical(void)
{
    size_t n = 20000;
    double *xyz = shape_alloc(n);
    shape_wavy(xyz, n, 1.0, 0.02, 0.08, 21);
    rs_result a, b;
    rs_ctx *c1 = ctx_with(0.1, 0.2, 1), *c2 = ctx_with(0.1, 0.2, 2);
    rs_tile t = {{xyz, NULL, n}, n};
    ASSERT_EQ(rs_resample(c1, &t, &a), 0);
    ASSERT_EQ(rs_resample(c2, &t, &b), 0);
    ASSERT_EQ(a.splat_count, b.splat_count);
    ASSERT_TRUE(memcmp(a.splats, b.splats, a.splat_count * sizeof *a.splats) == 0);
    ASSERT_TRUE(memcmp(a.labels, b.labels, n * sizeof *a.labels) == 0);
    rs_result_free(&a);
    rs_result_free(&b);
    rs_ctx_free(c1);
    rs_ctx_free(c2);
    free(xyz);
}

/* Translation: a wavy sheet and a sphere (coordinates on a 2^-24 grid, so that the translated cloud
 * is exactly the cloud moved) at the origin and moved by T = (500000, 5000000, 100) give the same
 * splats moved: the same count, the same normals, axes, curvatures and members, centres within the
 * rounding of the final addition (far inside the 1e-9 of the coordinates asked for). Before, the
 * stages computed on the absolute coordinates and the two runs differed in every field. */
static void translation_matches(rs_ctx *ctx, const double *xyz, size_t n)
{
    const double T[3] = {500000, 5000000, 100};
    double *moved = shape_alloc(n);
    for (size_t i = 0; i < 3 * n; i++) moved[i] = xyz[i] + T[i % 3];
    rs_result a, b;
    rs_tile ta = {{xyz, NULL, n}, n}, tb = {{moved, NULL, n}, n};
    ASSERT_EQ(rs_resample(ctx, &ta, &a), 0);
    ASSERT_EQ(rs_resample(ctx, &tb, &b), 0);
    ASSERT_EQ(a.splat_count, b.splat_count);
    double worst = 0;
    for (size_t c = 0; c < a.splat_count && c < b.splat_count; c++) {
        rs_splat sa = a.splats[c], sb = b.splats[c];
        for (int d = 0; d < 3; d++) {
            double e = fabs(sb.center[d] - (sa.center[d] + T[d]));
            ASSERT_TRUE(e <= 1e-9 * fabs(sb.center[d]));
            worst = RS_MAX(worst, e / fabs(sb.center[d]));
            sa.center[d] = sb.center[d] = 0;
        }
        ASSERT_TRUE(memcmp(&sa, &sb, sizeof sa) == 0);
    }
    ASSERT_TRUE(worst <= 1e-15);   /* the rounding of c + T alone */
    ASSERT_TRUE(memcmp(a.labels, b.labels, n * sizeof *a.labels) == 0);
    rs_result_free(&a);
    rs_result_free(&b);
    free(moved);
}

static void test_translation(void)
{
    size_t n = 20000;
    double *xyz = shape_alloc(n);
    const double c[3] = {0.1, -0.2, 0.05};
    rs_ctx *paper = ctx_with(0.1, 0.2, 2), *sized = NULL;
    rs_params p = rs_params_default();   /* the size-controlled default, 5% */
    ASSERT_EQ(rs_ctx_create(&sized), 0);
    ASSERT_EQ(rs_ctx_set_params(sized, &p), 0);
    for (int shape = 0; shape < 2; shape++) {
        if (shape == 0) shape_wavy(xyz, n, 1.0, 0.02, 0.08, 23);
        else shape_sphere(xyz, n, 0.5, c, 29);
        for (size_t i = 0; i < 3 * n; i++) xyz[i] = ldexp(nearbyint(ldexp(xyz[i], 24)), -24);
        translation_matches(paper, xyz, n);
        translation_matches(sized, xyz, n);
    }
    rs_ctx_free(paper);
    rs_ctx_free(sized);
    free(xyz);
}

/* ---- curvature awareness and the paper's controls ---- */

/* A flat unit square and, beside it, nine spheres of radius 6 point spacings: flat and curved parts
 * sampled at the same density (spacing S_SPACING). */
#define S_SPACING 0.005
#define S_RADIUS (6 * S_SPACING)
#define S_SPHERES 9

typedef struct density {
    size_t splats;
    double ratio;   /* splats per unit area, curved part / flat part */
    double cv;      /* coefficient of variation of the cluster sizes */
} density;

static double *flat_and_curved(size_t *out_n, size_t *out_plane)
{
    size_t np = (size_t)(1.0 / (S_SPACING * S_SPACING));
    size_t ns = (size_t)(4 * 3.141592653589793 * S_RADIUS * S_RADIUS / (S_SPACING * S_SPACING));
    double *xyz = shape_alloc(np + S_SPHERES * ns);
    shape_plane(xyz, np, 1.0, 3);
    for (size_t k = 0; k < S_SPHERES; k++) {
        double c[3] = {0.2 + 0.3 * (double)(k % 3), 0.2 + 0.3 * (double)(k / 3), 2.0};
        shape_sphere(xyz + 3 * (np + k * ns), ns, S_RADIUS, c, 100 + k);
    }
    *out_n = np + S_SPHERES * ns;
    *out_plane = np;
    return xyz;
}

static density measure_density(const double *xyz, size_t n, double threshold, double w_pos)
{
    density d = {0, 0, 0};
    rs_result r;
    if (resample(&r, xyz, NULL, n, n, threshold, w_pos) < 0) return d;
    size_t flat = 0, curved = 0;
    double s1 = 0, s2 = 0;
    for (size_t i = 0; i < r.splat_count; i++) {
        const double *c = r.splats[i].center;
        double m = r.splats[i].point_count;
        if (c[2] > 1) curved++;
        else if (c[0] > 0.05 && c[0] < 0.95 && c[1] > 0.05 && c[1] < 0.95) flat++;   /* away from the rim */
        s1 += m, s2 += m * m;
    }
    double area_curved = S_SPHERES * 4 * 3.141592653589793 * S_RADIUS * S_RADIUS, area_flat = 0.9 * 0.9;
    double mean = s1 / (double)r.splat_count;
    d.splats = r.splat_count;
    d.ratio = ((double)curved / area_curved) / ((double)flat / area_flat);
    d.cv = sqrt(s2 / (double)r.splat_count - mean * mean) / mean;
    rs_result_free(&r);
    return d;
}

static void test_curvature_aware_controls(void)
{
    size_t n, np;
    double *xyz = flat_and_curved(&n, &np);
    density def = measure_density(xyz, n, 0.10, 0.2);
    ASSERT_TRUE(def.ratio >= 3.0);
    density lo = measure_density(xyz, n, 0.05, 0.2), hi = measure_density(xyz, n, 0.20, 0.2);
    ASSERT_TRUE(lo.splats > def.splats && def.splats > hi.splats);
    density wp = measure_density(xyz, n, 0.10, 0.8);
    ASSERT_TRUE(wp.splats < def.splats);   /* fewer */
    ASSERT_TRUE(wp.cv < def.cv);           /* more even cluster sizes */
    ASSERT_TRUE(wp.ratio < def.ratio);     /* and a more uniform density */
    free(xyz);
}

static void test_bad_params(void)
{
    rs_params p = rs_params_default();
    rs_ctx *ctx = NULL;
    ASSERT_EQ(rs_ctx_create(&ctx), 0);
    ASSERT_TRUE(strcmp(rs_ctx_last_error(ctx), "") == 0);
    ASSERT_EQ(rs_ctx_params(ctx)->k, rs_params_default().k);   /* a new context has the defaults */
    p.k = 1;
    ASSERT_EQ(rs_ctx_set_params(ctx, &p), RS_EPARAM);
    ASSERT_TRUE(strcmp(rs_ctx_last_error(ctx), "k must be in [3, 255], got 1") == 0);
    ASSERT_EQ(rs_ctx_params(ctx)->k, 16);                        /* refused: unchanged */
    p = rs_params_default();
    p.threshold = NAN;
    ASSERT_EQ(rs_ctx_set_params(ctx, &p), RS_EPARAM);
    ASSERT_TRUE(strstr(rs_ctx_last_error(ctx), "threshold") != NULL);
    ASSERT_EQ(rs_ctx_set_params(ctx, NULL), RS_EPARAM);
    p = rs_params_default();
    p.k = 12;
    ASSERT_EQ(rs_ctx_set_params(ctx, &p), 0);
    ASSERT_EQ(rs_ctx_params(ctx)->k, 12);
    rs_ctx_free(ctx);
    rs_ctx_free(NULL);
    ASSERT_EQ(rs_ctx_create(NULL), RS_EPARAM);
    ASSERT_TRUE(strcmp(rs_ctx_last_error(NULL), "") == 0);
    ASSERT_TRUE(strcmp(rs_strerror(RS_ETRUNCATED), "input truncated") == 0);
}

static void test_tiny_inputs(void)
{
    double xyz[9] = {0, 0, 0, 1, 0, 0, 0, 1, 0};
    rs_result r;
    for (size_t n = 0; n <= 3; n++) {
        ASSERT_EQ(resample(&r, xyz, NULL, n, n, 0.10, 0.2), 0);
        size_t sum = 0;
        for (size_t i = 0; i < r.splat_count; i++) sum += r.splats[i].point_count;
        ASSERT_EQ(sum, n);
        rs_result_free(&r);
    }
}

/* Coordinates beyond 1e18 in magnitude, or not finite, are refused with RS_ERANGE and a message
 * naming the point (a sphere scaled by 1e300 gave NaN splats before). */
static void test_coordinate_range(void)
{
    double xyz[12] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0};
    rs_ctx *ctx = NULL;
    ASSERT_EQ(rs_ctx_create(&ctx), 0);
    rs_tile t = {{xyz, NULL, 4}, 4};
    rs_result r;
    const double bad[3] = {1e300, -2e18, NAN};
    for (int b = 0; b < 3; b++) {
        xyz[7] = bad[b];
        int rc = rs_resample(ctx, &t, &r);
        ASSERT_EQ(rc, RS_ERANGE);
        ASSERT_TRUE(strstr(rs_ctx_last_error(ctx), "point 2") != NULL);
    }
    xyz[7] = 9e17;   /* within the range */
    ASSERT_EQ(rs_resample(ctx, &t, &r), 0);
    rs_result_free(&r);
    rs_ctx_free(ctx);
}

int main(int argc, char **argv)
{
    RUN_TEST(test_knn_random);
    RUN_TEST(test_coordinate_range);
    RUN_TEST(test_knn_degenerate);
    RUN_TEST(test_knn_coincident);
    RUN_TEST(test_sphere_normals_curvature);
    RUN_TEST(test_raw_centroid_inside);
    RUN_TEST(test_plane_flat);
    RUN_TEST(test_cylinder);
    RUN_TEST(test_meanshift_two_groups);
    RUN_TEST(test_meanshift_plane_still);
    RUN_TEST(test_variation_terms);
    RUN_TEST(test_cluster_invariants);
    RUN_TEST(test_halo_inactive);
    RUN_TEST(test_threads_identical);
    RUN_TEST(test_translation);
    RUN_TEST(test_curvature_aware_controls);
    RUN_TEST(test_bad_params);
    RUN_TEST(test_tiny_inputs);
    return rs_test_finish(argv[0]);
}
