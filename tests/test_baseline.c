/* test_baseline.c - invariants of the Pauly et al. 2002 baselines and the voxel grid: every point in
 * exactly one non-empty cluster, centroids and unit normals, the target count met within 2%, each
 * method's own bound (growth radius, size bound, cell size), and bad input; farthest-point sampling
 * against the O(n m) greedy algorithm, and the seeded random subset. */
#include "test.h"

#include "resplat_tools.h"

#define PI 3.14159265358979323846

/* n noisy points on a torus (R = 1, r = 0.35), a surface with both signs of curvature. */
static double *torus_points(size_t n, float **out_nrm, unsigned long long seed)
{
    double *xyz = malloc(3 * n * sizeof *xyz);
    float *nrm = malloc(3 * n * sizeof *nrm);
    for (size_t i = 0; i < n; i++) {
        double u = 2 * PI * rs_test_rand(&seed), v = 2 * PI * rs_test_rand(&seed);
        double nx = cos(v) * cos(u), ny = cos(v) * sin(u), nz = sin(v), rr = 0.35 + 0.001 * rs_test_gauss(&seed);
        xyz[3 * i] = cos(u) + rr * nx;
        xyz[3 * i + 1] = sin(u) + rr * ny;
        xyz[3 * i + 2] = rr * nz;
        nrm[3 * i] = (float)nx, nrm[3 * i + 1] = (float)ny, nrm[3 * i + 2] = (float)nz;
    }
    *out_nrm = nrm;
    return xyz;
}

/* Every label in range, every cluster non-empty, each representative the centroid of its members,
 * each normal of unit length. Returns the largest cluster size through max_size (0 on failure). */
static void check_partition(const rs_points *in, const rs_baseline_result *r, size_t *max_size)
{
    *max_size = 0;
    size_t *cnt = calloc(r->count, sizeof *cnt);
    double *sum = calloc(3 * r->count, sizeof *sum);
    for (size_t i = 0; i < in->count; i++) {
        ASSERT_TRUE(r->labels[i] < r->count);
        cnt[r->labels[i]]++;
        for (int c = 0; c < 3; c++) sum[3 * r->labels[i] + c] += in->xyz[3 * i + c];
    }
    size_t mx = 0;
    for (size_t k = 0; k < r->count; k++) {
        ASSERT_TRUE(cnt[k] > 0);
        mx = cnt[k] > mx ? cnt[k] : mx;
        for (int c = 0; c < 3; c++) ASSERT_NEAR(r->xyz[3 * k + c], sum[3 * k + c] / (double)cnt[k], 1e-9);
        const float *n = r->normals + 3 * k;
        ASSERT_NEAR(sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]), 1.0, 1e-5);
    }
    free(cnt);
    free(sum);
    *max_size = mx;
}

/* Largest distance of a member to its cluster's representative. */
static double max_spread(const rs_points *in, const rs_baseline_result *r)
{
    double mx = 0;
    for (size_t i = 0; i < in->count; i++) {
        const double *p = in->xyz + 3 * i, *c = r->xyz + 3 * (size_t)r->labels[i];
        double d = sqrt((p[0] - c[0]) * (p[0] - c[0]) + (p[1] - c[1]) * (p[1] - c[1]) + (p[2] - c[2]) * (p[2] - c[2]));
        mx = d > mx ? d : mx;
    }
    return mx;
}

/* rs_baseline_run on a context of its own, with the default options. */
static int run_baseline(rs_baseline_method m, const rs_points *in, size_t target, rs_baseline_result *r)
{
    rs_ctx *ctx;
    int rc = rs_ctx_create(&ctx);
    if (rc == 0) rc = rs_baseline_run(ctx, m, in, target, NULL, r);
    rs_ctx_free(ctx);
    return rc;
}

/* The random subset of in with seed, on a context of its own. */
static int run_random(const rs_points *in, size_t target, uint64_t seed, rs_baseline_result *r)
{
    rs_baseline_opts o = rs_baseline_opts_default();
    o.seed = seed;
    rs_ctx *ctx;
    int rc = rs_ctx_create(&ctx);
    if (rc == 0) rc = rs_baseline_run(ctx, RS_BASELINE_RANDOM, in, target, &o, r);
    rs_ctx_free(ctx);
    return rc;
}

/* Run method m at target on in; check the partition and the count within 2%. */
static void check_method(rs_baseline_method m, const rs_points *in, size_t target)
{
    rs_baseline_result r;
    ASSERT_EQ(run_baseline(m, in, target, &r), 0);
    size_t mx = 0;
    check_partition(in, &r, &mx);
    ASSERT_TRUE(mx > 0);
    ASSERT_NEAR((double)r.count, (double)target, 0.02 * (double)target);
    ASSERT_TRUE(r.parameter > 0);
    if (m == RS_BASELINE_VOXEL) {
        ASSERT_TRUE(max_spread(in, &r) <= sqrt(3.0) * r.parameter);   /* members share one cube */
    } else if (m == RS_BASELINE_HIERARCHICAL) {
        ASSERT_TRUE(mx <= (size_t)ceil(3.0 * (double)in->count / (double)target));
        ASSERT_TRUE(r.parameter <= 1.0 / 3.0);
    }
    rs_baseline_result_free(&r);
    ASSERT_TRUE(r.xyz == NULL && r.labels == NULL && r.count == 0);
}

static void test_every_method_meets_target(void)
{
    float *nrm;
    size_t n = 30000;
    double *xyz = torus_points(n, &nrm, 42);
    rs_points with = {xyz, nrm, n}, without = {xyz, NULL, n};
    for (int m = RS_BASELINE_INCREMENTAL; m <= RS_BASELINE_VOXEL; m++) {
        check_method((rs_baseline_method)m, &with, n * 6 / 100);
        check_method((rs_baseline_method)m, &without, n * 2 / 100);
        check_method((rs_baseline_method)m, &without, 3000);
    }
    free(xyz);
    free(nrm);
}

/* On a plane sampled on a regular grid, incremental clusters stay within the growth radius of their
 * seed (so within twice the radius of the centroid) once no stray had to be merged. */
static void test_incremental_radius_bound(void)
{
    size_t side = 120, n = side * side;
    double *xyz = malloc(3 * n * sizeof *xyz);
    for (size_t i = 0; i < n; i++) {
        xyz[3 * i] = (double)(i % side);
        xyz[3 * i + 1] = (double)(i / side);
        xyz[3 * i + 2] = 0;
    }
    rs_points in = {xyz, NULL, n};
    rs_baseline_result r;
    ASSERT_EQ(run_baseline(RS_BASELINE_INCREMENTAL, &in, 400, &r), 0);
    size_t mx;
    check_partition(&in, &r, &mx);
    ASSERT_NEAR((double)r.count, 400.0, 8.0);
    ASSERT_TRUE(mx < 4 * n / 400);
    /* Strays are at most a quarter of the mean size: a merged cluster spans < 2r + the stray's 2r. */
    ASSERT_TRUE(max_spread(&in, &r) <= 4.0 * r.parameter);
    /* The normals of a plane without input normals come from PCA: +-z. */
    for (size_t k = 0; k < r.count; k++) ASSERT_NEAR(fabs(r.normals[3 * k + 2]), 1.0, 1e-5);
    rs_baseline_result_free(&r);
    free(xyz);
}

/* Hierarchical splits put the budget where the surface bends: on a half-flat, half-curved sheet the
 * curved half gets more clusters. */
static void test_hierarchical_adapts(void)
{
    size_t n = 20000;
    unsigned long long seed = 9;
    double *xyz = malloc(3 * n * sizeof *xyz);
    for (size_t i = 0; i < n; i++) {
        double x = 2 * rs_test_rand(&seed) - 1, y = rs_test_rand(&seed);
        xyz[3 * i] = x, xyz[3 * i + 1] = y;
        xyz[3 * i + 2] = x > 0 ? 0.3 * sin(12 * x) * sin(12 * y) : 0;
    }
    rs_points in = {xyz, NULL, n};
    rs_baseline_result r;
    ASSERT_EQ(run_baseline(RS_BASELINE_HIERARCHICAL, &in, 600, &r), 0);
    ASSERT_EQ(r.count, 600);
    size_t curved = 0;
    for (size_t k = 0; k < r.count; k++) curved += r.xyz[3 * k] > 0;
    ASSERT_TRUE(curved > 2 * (r.count - curved));
    rs_baseline_result_free(&r);
    free(xyz);
}

static void test_names_and_bad_input(void)
{
    rs_baseline_method m;
    for (int i = RS_BASELINE_INCREMENTAL; i <= RS_BASELINE_RANDOM; i++) {
        ASSERT_EQ(rs_baseline_from_name(rs_baseline_name((rs_baseline_method)i), &m), 0);
        ASSERT_EQ(m, i);
    }
    ASSERT_TRUE(strcmp(rs_baseline_name(RS_BASELINE_FPS), "fps") == 0);
    ASSERT_TRUE(strcmp(rs_baseline_name(RS_BASELINE_RANDOM), "random") == 0);
    ASSERT_TRUE(rs_baseline_name((rs_baseline_method)(RS_BASELINE_RANDOM + 1)) == NULL);
    ASSERT_TRUE(rs_baseline_opts_default().seed == 1);
    ASSERT_EQ(rs_baseline_from_name("pauly", &m), RS_EPARAM);
    ASSERT_EQ(rs_baseline_from_name(NULL, &m), RS_EPARAM);
    ASSERT_TRUE(rs_baseline_name((rs_baseline_method)7) == NULL);
    const double xyz[12] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0};
    rs_points in = {xyz, NULL, 4};
    rs_baseline_result r;
    rs_ctx *ctx;
    ASSERT_EQ(rs_ctx_create(&ctx), 0);
    ASSERT_EQ(rs_baseline_run(ctx, RS_BASELINE_VOXEL, &in, 0, NULL, &r), RS_EPARAM);
    ASSERT_TRUE(strstr(rs_ctx_last_error(ctx), "target") != NULL);
    ASSERT_EQ(rs_baseline_run(ctx, RS_BASELINE_VOXEL, &in, 5, NULL, &r), RS_EPARAM);
    ASSERT_EQ(rs_baseline_run(ctx, (rs_baseline_method)9, &in, 2, NULL, &r), RS_EPARAM);
    ASSERT_TRUE(strstr(rs_ctx_last_error(ctx), "bad argument") != NULL);
    ASSERT_EQ(rs_baseline_run(NULL, RS_BASELINE_VOXEL, &in, 2, NULL, &r), RS_EPARAM);
    /* target = n: every point its own cluster. */
    for (int i = RS_BASELINE_INCREMENTAL; i <= RS_BASELINE_RANDOM; i++) {
        ASSERT_EQ(rs_baseline_run(ctx, (rs_baseline_method)i, &in, 4, NULL, &r), 0);
        ASSERT_EQ(r.count, 4);
        rs_baseline_result_free(&r);
        ASSERT_TRUE(r.xyz == NULL && r.count == 0);   /* zeroed */
    }
    rs_baseline_result_free(NULL);
    rs_ctx_free(ctx);
}


/* ---- farthest-point sampling and the random subset ---------------------------------------------- */
/* Greedy FPS the slow way, O(n m): the reference for the grid + heap version. */
static void fps_reference(const double *xyz, size_t n, size_t m, uint32_t *chosen)
{
    double *d2 = malloc(n * sizeof *d2), c[3] = {0, 0, 0}, best = -1;
    for (size_t i = 0; i < n; i++)
        for (int k = 0; k < 3; k++) c[k] += xyz[3 * i + k] / (double)n;
    for (size_t i = 0; i < n; i++) {
        double d = 0;
        for (int k = 0; k < 3; k++) d += (xyz[3 * i + k] - c[k]) * (xyz[3 * i + k] - c[k]);
        if (d > best) best = d, chosen[0] = (uint32_t)i;
    }
    for (size_t i = 0; i < n; i++) d2[i] = INFINITY;
    for (size_t j = 0; j < m; j++) {
        const double *s = xyz + 3 * (size_t)chosen[j];
        double far = -1;
        for (size_t i = 0; i < n; i++) {
            double d = 0;
            for (int k = 0; k < 3; k++) d += (xyz[3 * i + k] - s[k]) * (xyz[3 * i + k] - s[k]);
            if (d < d2[i]) d2[i] = d;
            if (j + 1 < m && d2[i] > far) far = d2[i], chosen[j + 1] = (uint32_t)i;
        }
    }
    free(d2);
}

/* On 11 points of a line, FPS takes the two ends, then the middle, then the first of the tied
 * quarter points; labels point to the nearest choice and the covering radius is left. */
static void test_fps_line(void)
{
    double xyz[33];
    for (int i = 0; i < 11; i++) xyz[3 * i] = 0.5 * i, xyz[3 * i + 1] = -0.25 * i, xyz[3 * i + 2] = 1;
    rs_points in = {xyz, NULL, 11};
    rs_baseline_result r;
    ASSERT_EQ(run_baseline(RS_BASELINE_FPS, &in, 5, &r), 0);
    ASSERT_EQ(r.count, 5);
    const int want[5] = {0, 10, 5, 2, 7};
    for (int c = 0; c < 5; c++) {
        ASSERT_TRUE(memcmp(r.xyz + 3 * c, xyz + 3 * want[c], 3 * sizeof *xyz) == 0);
        ASSERT_NEAR(r.normals[3 * c] * 0.5 - r.normals[3 * c + 1] * 0.25, 0.0, 1e-5);   /* across the line */
    }
    const uint32_t labels[11] = {0, 0, 3, 3, 2, 2, 2, 4, 4, 1, 1};   /* ties to the earlier choice */
    for (int i = 0; i < 11; i++) ASSERT_EQ(r.labels[i], labels[i]);
    ASSERT_NEAR(r.parameter, sqrt(0.5 * 0.5 + 0.25 * 0.25), 1e-12);
    rs_baseline_result_free(&r);
    ASSERT_EQ(run_baseline(RS_BASELINE_FPS, &in, 3, &r), 0);
    ASSERT_TRUE(r.xyz[0] == 0 && r.xyz[3] == 5 && r.xyz[6] == 2.5);
    ASSERT_NEAR(r.parameter, 2 * sqrt(0.5 * 0.5 + 0.25 * 0.25), 1e-12);
    rs_baseline_result_free(&r);
}

/* On a noisy torus and on a sheet with a dense patch, the choices are those of the O(n m) greedy
 * algorithm, in the same order, and every label is a nearest choice. */
static void test_fps_matches_greedy(void)
{
    float *nrm;
    size_t n = 6000, m = 400;
    double *xyz = torus_points(n, &nrm, 17);
    unsigned long long seed = 3;
    for (size_t i = 0; i < n / 3; i++) {   /* a third squeezed into a small patch: uneven density */
        xyz[3 * i] = 3 + 0.05 * rs_test_rand(&seed);
        xyz[3 * i + 1] = 0.05 * rs_test_rand(&seed);
        xyz[3 * i + 2] = 0;
    }
    uint32_t *ref = malloc(m * sizeof *ref);
    fps_reference(xyz, n, m, ref);
    rs_points in = {xyz, nrm, n};
    rs_baseline_result r;
    ASSERT_EQ(run_baseline(RS_BASELINE_FPS, &in, m, &r), 0);
    ASSERT_EQ(r.count, m);
    double cover = 0;
    for (size_t c = 0; c < m; c++) {
        ASSERT_TRUE(memcmp(r.xyz + 3 * c, xyz + 3 * (size_t)ref[c], 3 * sizeof *xyz) == 0);
        ASSERT_TRUE(memcmp(r.normals + 3 * c, nrm + 3 * (size_t)ref[c], 3 * sizeof *nrm) == 0);
    }
    for (size_t i = 0; i < n; i++) {
        double best = INFINITY, mine = 0;
        for (size_t c = 0; c < m; c++) {
            double d = 0;
            for (int k = 0; k < 3; k++) d += (xyz[3 * i + k] - r.xyz[3 * c + k]) * (xyz[3 * i + k] - r.xyz[3 * c + k]);
            if (d < best) best = d;
            if (c == r.labels[i]) mine = d;
        }
        ASSERT_TRUE(mine == best);
        cover = best > cover ? best : cover;
    }
    ASSERT_NEAR(r.parameter, sqrt(cover), 1e-12);
    rs_baseline_result_free(&r);
    free(ref);
    free(xyz);
    free(nrm);
}

/* The random subset: exactly target distinct input points in input order, the same for the same
 * seed, another for another seed; unit PCA normals; labels at a nearest chosen point. */
static void test_random_subset(void)
{
    float *nrm;
    size_t n = 5000, m = 300;
    double *xyz = torus_points(n, &nrm, 23);
    rs_points in = {xyz, NULL, n};
    rs_baseline_result a, b, c;
    ASSERT_EQ(run_random(&in, m, 7, &a), 0);
    ASSERT_EQ(run_random(&in, m, 7, &b), 0);
    ASSERT_EQ(run_random(&in, m, 8, &c), 0);
    ASSERT_EQ(a.count, m);
    ASSERT_EQ(c.count, m);
    ASSERT_TRUE(memcmp(a.xyz, b.xyz, 3 * m * sizeof *a.xyz) == 0);
    ASSERT_TRUE(memcmp(a.normals, b.normals, 3 * m * sizeof *a.normals) == 0);
    ASSERT_TRUE(memcmp(a.labels, b.labels, n * sizeof *a.labels) == 0);
    ASSERT_TRUE(memcmp(a.xyz, c.xyz, 3 * m * sizeof *a.xyz) != 0);
    ASSERT_TRUE(a.parameter == 7);
    size_t at = 0, prev = 0;
    for (size_t k = 0; k < m; k++) {   /* each a distinct input point, in input order */
        while (at < n && memcmp(xyz + 3 * at, a.xyz + 3 * k, 3 * sizeof *xyz) != 0) at++;
        ASSERT_TRUE(at < n && (k == 0 || at > prev));
        prev = at;
        const float *q = a.normals + 3 * k;
        ASSERT_NEAR(sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]), 1.0, 1e-5);
        ASSERT_TRUE(fabs(q[0] * nrm[3 * at] + q[1] * nrm[3 * at + 1] + q[2] * nrm[3 * at + 2]) > 0.95);
    }
    for (size_t i = 0; i < n; i += 7) {
        const double *p = xyz + 3 * i, *l = a.xyz + 3 * (size_t)a.labels[i];
        double dl = (p[0] - l[0]) * (p[0] - l[0]) + (p[1] - l[1]) * (p[1] - l[1]) + (p[2] - l[2]) * (p[2] - l[2]);
        for (size_t k = 0; k < m; k++) {
            const double *q = a.xyz + 3 * k;
            ASSERT_TRUE(dl <= (p[0] - q[0]) * (p[0] - q[0]) + (p[1] - q[1]) * (p[1] - q[1]) + (p[2] - q[2]) * (p[2] - q[2]));
        }
    }
    rs_baseline_result_free(&a);
    rs_baseline_result_free(&b);
    rs_baseline_result_free(&c);
    /* all of it, and bad targets */
    ASSERT_EQ(run_random(&in, n, 1, &a), 0);
    ASSERT_TRUE(memcmp(a.xyz, xyz, 3 * n * sizeof *xyz) == 0);
    rs_baseline_result_free(&a);
    rs_ctx *ctx;
    ASSERT_EQ(rs_ctx_create(&ctx), 0);
    rs_baseline_opts o = {1};
    ASSERT_EQ(rs_baseline_run(ctx, RS_BASELINE_RANDOM, &in, 0, &o, &a), RS_EPARAM);
    ASSERT_TRUE(strstr(rs_ctx_last_error(ctx), "target") != NULL);
    rs_ctx_free(ctx);
    ASSERT_EQ(run_random(&in, n + 1, 1, &a), RS_EPARAM);
    ASSERT_EQ(run_baseline(RS_BASELINE_FPS, &in, 0, &a), RS_EPARAM);
    ASSERT_EQ(run_baseline(RS_BASELINE_FPS, &in, n + 1, &a), RS_EPARAM);
    ASSERT_EQ(run_baseline(RS_BASELINE_FPS, &in, n, &a), 0);   /* every point, each once */
    ASSERT_EQ(a.count, n);
    ASSERT_TRUE(a.parameter == 0);
    for (size_t i = 0; i < n; i++) ASSERT_TRUE(memcmp(a.xyz + 3 * (size_t)a.labels[i], xyz + 3 * i, 3 * sizeof *xyz) == 0);
    rs_baseline_result_free(&a);
    free(xyz);
    free(nrm);
}

int main(int argc, char **argv)
{
    RUN_TEST(test_every_method_meets_target);
    RUN_TEST(test_incremental_radius_bound);
    RUN_TEST(test_hierarchical_adapts);
    RUN_TEST(test_names_and_bad_input);
    RUN_TEST(test_fps_line);
    RUN_TEST(test_fps_matches_greedy);
    RUN_TEST(test_random_subset);
    return rs_test_finish(argv[0]);
}
