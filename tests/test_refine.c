/* test_refine.c - size control (issue 10): quotas met exactly, the maximum-error guarantee checked
 * point by point, curvature still right, thread-count independence, noise not turned into splits,
 * no stray splats on the shared models at the defaults, the streaming engine's per-tile ratio, and
 * class-pure clusters where a classification is given (in memory and over many tiles). */
#include <unistd.h>

#include "core/core.h"
#include "shapes.h"
#include "stream/stream.h"
#include "test.h"

#define PI 3.14159265358979323846

/* ---- helpers ----------------------------------------------------------------------------------- */

/* Size-controlled parameters: the defaults with the size fields replaced. */
static rs_params sized(uint64_t target, double ratio, double max_error, int relative, unsigned threads)
{
    rs_params p = rs_params_default();
    p.target_count = target;
    p.target_ratio = ratio;
    p.max_error = max_error;
    p.max_error_relative = relative;
    p.threads = threads;
    return p;
}

/* A context with p (NULL if p is refused). */
static rs_ctx *ctx_of(const rs_params *p)
{
    rs_ctx *ctx = NULL;
    if (rs_ctx_create(&ctx) < 0) return NULL;
    if (rs_ctx_set_params(ctx, p) == 0) return ctx;
    rs_ctx_free(ctx);
    return NULL;
}

/* The cloud at path, whole (owned by the caller: rs_cloud_free). */
static int load(const char *path, rs_cloud *out)
{
    rs_ctx *ctx = NULL;
    int rc = rs_ctx_create(&ctx);
    if (rc == 0) rc = rs_cloud_load(ctx, path, out);
    if (rc < 0 && ctx) fprintf(stderr, "%s\n", rs_ctx_last_error(ctx));
    rs_ctx_free(ctx);
    return rc;
}

static int run(const rs_params *p, const double *xyz, const float *nrm, size_t n, size_t core, rs_result *r)
{
    rs_ctx *ctx = ctx_of(p);
    int rc = ctx ? 0 : RS_EPARAM;
    rs_tile t = {{xyz, nrm, n}, core};
    if (rc == 0) rc = rs_resample(ctx, &t, r);
    rs_ctx_free(ctx);
    return rc;
}

/* Every core point in exactly one splat: labels in range, counts agree, sum = core. */
static int partition_ok(const rs_result *r, size_t core)
{
    uint32_t *count = calloc(r->splat_count + 1, sizeof *count);
    int ok = count != NULL;
    for (size_t i = 0; ok && i < core; i++) {
        ok = r->labels[i] < r->splat_count;
        if (ok) count[r->labels[i]]++;
    }
    for (size_t c = 0; ok && c < r->splat_count; c++) ok = count[c] == r->splats[c].point_count && count[c] > 0;
    free(count);
    return ok;
}

/* Distance from p to the splat's elliptical disc, written independently of the library: the in-plane
 * offset to the nearest of rim_samples points of the ellipse's rim (and the radial one) when p lies
 * outside it, combined with the offset along the normal. */
static double disc_distance_rim(const rs_splat *s, const double *p, int rim_samples)
{
    double n[3] = {s->normal[0], s->normal[1], s->normal[2]}, u[3] = {s->major[0], s->major[1], s->major[2]};
    double ln = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    for (int k = 0; k < 3; k++) n[k] /= ln;
    double un = u[0] * n[0] + u[1] * n[1] + u[2] * n[2];
    for (int k = 0; k < 3; k++) u[k] -= un * n[k];
    double lu = sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
    for (int k = 0; k < 3; k++) u[k] /= lu;
    double v[3] = {n[1] * u[2] - n[2] * u[1], n[2] * u[0] - n[0] * u[2], n[0] * u[1] - n[1] * u[0]};
    double d[3] = {p[0] - s->center[0], p[1] - s->center[1], p[2] - s->center[2]};
    double x = d[0] * u[0] + d[1] * u[1] + d[2] * u[2], y = d[0] * v[0] + d[1] * v[1] + d[2] * v[2];
    double z = d[0] * n[0] + d[1] * n[1] + d[2] * n[2], A = s->axis_major, B = s->axis_minor;
    double t = (x / A) * (x / A) + (y / B) * (y / B), in = 0;
    if (t > 1) {
        double sc = 1 / sqrt(t);
        in = hypot(x - x * sc, y - y * sc);
        for (int k = 0; k < rim_samples; k++) {
            double a = 2 * PI * k / (double)rim_samples;
            in = fmin(in, hypot(x - A * cos(a), y - B * sin(a)));
        }
    }
    return hypot(in, z);
}

static double disc_distance(const rs_splat *s, const double *p) { return disc_distance_rim(s, p, 4096); }

/* Largest distance from a core point to its own splat's disc. */
static double worst_own_disc(const rs_result *r, const double *xyz, size_t core)
{
    double worst = 0;
    for (size_t i = 0; i < core; i++) worst = fmax(worst, disc_distance(&r->splats[r->labels[i]], &xyz[3 * i]));
    return worst;
}

static double diagonal(const double *xyz, size_t n)
{
    double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (size_t i = 0; i < n; i++)
        for (int d = 0; d < 3; d++) lo[d] = fmin(lo[d], xyz[3 * i + d]), hi[d] = fmax(hi[d], xyz[3 * i + d]);
    return sqrt(pow(hi[0] - lo[0], 2) + pow(hi[1] - lo[1], 2) + pow(hi[2] - lo[2], 2));
}

/* ---- quotas ------------------------------------------------------------------------------------ */

/* The quota splitting gives exactly the quota (clamped to [1, n]), every set contiguous and non-empty,
 * with weights, stretch terms and without them. */
static void test_quota_split_exact(void)
{
    size_t n = 20000;
    double *xyz = shape_alloc(n), *w = malloc(n * sizeof *w);
    float *r = malloc(n * sizeof *r);
    uint32_t *order = malloc(n * sizeof *order);
    shape_wavy(xyz, n, 1.0, 0.05, 0.25, 17);
    for (size_t i = 0; i < n; i++) {
        w[i] = 1 + 10 * xyz[3 * i] * xyz[3 * i];   /* ten times the weight at one end */
        r[i] = 0.01f;
    }
    rs__quota_in ins[3] = {{NULL, NULL, NULL, 16, NULL, NULL}, {w, NULL, NULL, 16, NULL, NULL}, {w, xyz, r, 16, NULL, NULL}};
    size_t quotas[6] = {0, 1, 2, 777, n, n + 5}, want[6] = {1, 1, 2, 777, n, n};
    for (int v = 0; v < 3; v++)
        for (int q = 0; q < 6; q++) {
            for (size_t i = 0; i < n; i++) order[i] = (uint32_t)i;
            uint32_t *starts = NULL;
            size_t count = 0;
            ASSERT_EQ(rs__cluster_quota(order, n, quotas[q], &starts, &count, xyz, &ins[v]), 0);
            ASSERT_EQ(count, want[q]);
            int ok = starts && starts[0] == 0 && starts[count] == n;
            for (size_t c = 0; ok && c < count; c++) ok = starts[c + 1] > starts[c];
            ASSERT_TRUE(ok);
            free(starts);
        }
    /* the heavier end gets the smaller sets */
    for (size_t i = 0; i < n; i++) order[i] = (uint32_t)i;
    uint32_t *starts = NULL;
    size_t count = 0;
    ASSERT_EQ(rs__cluster_quota(order, n, 500, &starts, &count, xyz, &ins[1]), 0);
    size_t sets[2] = {0, 0}, pts[2] = {0, 0};
    for (size_t c = 0; c < count; c++) {
        double x = xyz[3 * (size_t)order[starts[c]]];
        int side = x > 0.8 ? 1 : x < 0.2 ? 0 : -1;
        if (side < 0) continue;
        sets[side]++;
        pts[side] += starts[c + 1] - starts[c];
    }
    ASSERT_TRUE(sets[0] > 0 && sets[1] > 0);
    ASSERT_TRUE((double)pts[1] / (double)sets[1] < 0.5 * (double)pts[0] / (double)sets[0]);
    free(starts);
    free(order);
    free(r);
    free(w);
    free(xyz);
}

/* Coincident modes (every projection 0, no side below the centroid) still split to the quota, and
 * every split leaves order a permutation: the in-place partition puts the set back before it cuts
 * by order. */
static void test_quota_coincident(void)
{
    enum { N = 300 };
    double *xyz = shape_alloc(N);
    uint32_t order[N];
    for (size_t i = 0; i < N; i++) xyz[3 * i] = 0.25, xyz[3 * i + 1] = -3, xyz[3 * i + 2] = 7;
    rs__quota_in in = {NULL, NULL, NULL, 16, NULL, NULL};
    size_t quotas[3] = {2, 37, N};
    for (int q = 0; q < 3; q++) {
        for (size_t i = 0; i < N; i++) order[i] = (uint32_t)i;
        uint32_t *starts = NULL;
        size_t count = 0;
        ASSERT_EQ(rs__cluster_quota(order, N, quotas[q], &starts, &count, xyz, &in), 0);
        ASSERT_EQ(count, quotas[q]);
        unsigned char seen[N] = {0};
        for (size_t a = 0; a < N; a++) seen[order[a]]++;
        for (size_t i = 0; i < N; i++) ASSERT_EQ(seen[i], 1);
        for (size_t c = 0; c < count; c++) ASSERT_TRUE(starts[c + 1] > starts[c]);
        free(starts);
    }
    free(xyz);
}

/* A target or a ratio gives that many splats, with a halo and without, on a wavy sheet and on
 * spheres beside a plane (strongly varying weights): exactly, or up to 1% more where splats too large
 * for the sampling around them were split again. */
static void test_quota_exact(void)
{
    size_t n = 30000, core = 21000;
    double *xyz = shape_alloc(n);
    shape_wavy(xyz, n, 1.0, 0.05, 0.25, 13);
    size_t targets[3] = {1, 777, 4321};
    for (int k = 0; k < 3; k++) {
        rs_params p = sized(targets[k], 0, 0, 0, 2);
        rs_result r;
        ASSERT_EQ(run(&p, xyz, NULL, n, core, &r), 0);
        ASSERT_TRUE(r.splat_count >= targets[k] && r.splat_count <= targets[k] + targets[k] / 100);
        ASSERT_TRUE(partition_ok(&r, core));
        rs_result_free(&r);
    }
    /* waves of the point spacing's size: the quadric is not trusted there */
    shape_wavy(xyz, n, 1.0, 0.02, 0.08, 13);
    rs_params pw = sized(777, 0, 0, 0, 2);
    rs_result rw;
    ASSERT_EQ(run(&pw, xyz, NULL, n, core, &rw), 0);
    ASSERT_TRUE(rw.splat_count >= 777 && rw.splat_count <= 777 + 7);
    ASSERT_TRUE(partition_ok(&rw, core));
    rs_result_free(&rw);
    shape_wavy(xyz, n, 1.0, 0.05, 0.25, 13);
    rs_params p = sized(0, 0.03, 0, 0, 1);
    rs_result r;
    ASSERT_EQ(run(&p, xyz, NULL, n, n, &r), 0);
    ASSERT_TRUE(r.splat_count >= 900 && r.splat_count <= 909);
    ASSERT_TRUE(partition_ok(&r, n));
    rs_result_free(&r);
    /* a plane with four small spheres above it */
    size_t np = 20000, ns = 2500, m = np + 4 * ns;
    double *mix = shape_alloc(m);
    shape_plane(mix, np, 1.0, 5);
    for (size_t s = 0; s < 4; s++) {
        double c[3] = {0.25 + 0.5 * (double)(s % 2), 0.25 + 0.5 * (double)(s / 2), 1.0};
        shape_sphere(mix + 3 * (np + s * ns), ns, 0.05, c, 50 + s);
    }
    p = sized(1500, 0.5, 0, 0, 2);   /* the target wins over the ratio */
    ASSERT_EQ(run(&p, mix, NULL, m, m, &r), 0);
    ASSERT_TRUE(r.splat_count >= 1500 && r.splat_count <= 1515);
    ASSERT_TRUE(partition_ok(&r, m));
    /* curvature-aware: per unit area, the spheres get more than 3 times the splats of the plane
     * (the sqrt(k) density over the floor predicts about 4) */
    size_t on_spheres = 0;
    for (size_t i = 0; i < r.splat_count; i++) on_spheres += r.splats[i].center[2] > 0.5;
    double sphere_area = 4 * 4 * PI * 0.05 * 0.05;
    ASSERT_TRUE((double)on_spheres / sphere_area > 3.0 * (double)(r.splat_count - on_spheres) / 1.0);
    rs_result_free(&r);
    free(mix);
    free(xyz);
}

/* The output does not depend on the thread count, with a target and with a maximum error. */
static void test_threads_identical_sized(void)
{
    size_t n = 20000;
    double *xyz = shape_alloc(n);
    shape_wavy(xyz, n, 1.0, 0.02, 0.08, 21);
    for (int mode = 0; mode < 2; mode++) {
        rs_params p1 = mode ? sized(0, 0, 0.002, 0, 1) : sized(0, 0.04, 0, 0, 1), p2 = p1;
        p2.threads = 2;
        rs_result a, b;
        ASSERT_EQ(run(&p1, xyz, NULL, n, n, &a), 0);
        ASSERT_EQ(run(&p2, xyz, NULL, n, n, &b), 0);
        ASSERT_EQ(a.splat_count, b.splat_count);
        ASSERT_TRUE(memcmp(a.splats, b.splats, a.splat_count * sizeof *a.splats) == 0);
        ASSERT_TRUE(memcmp(a.labels, b.labels, n * sizeof *a.labels) == 0);
        rs_result_free(&a);
        rs_result_free(&b);
    }
    free(xyz);
}

/* ---- maximum error ----------------------------------------------------------------------------- */

/* Every point within E of its own splat's disc, for two E; the larger E gives fewer splats. */
static void check_max_error(const double *xyz, const float *nrm, size_t n, double e_small, double e_large,
                            int relative)
{
    size_t counts[2];
    double scale = relative ? diagonal(xyz, n) : 1;
    for (int k = 0; k < 2; k++) {
        double e = k ? e_large : e_small;
        rs_params p = sized(0, 0, e, relative, 2);
        rs_result r;
        ASSERT_EQ(run(&p, xyz, nrm, n, n, &r), 0);
        ASSERT_TRUE(partition_ok(&r, n));
        ASSERT_TRUE(worst_own_disc(&r, xyz, n) <= e * scale);
        counts[k] = r.splat_count;
        rs_result_free(&r);
    }
    ASSERT_TRUE(counts[1] < counts[0]);
}

static void test_max_error_shapes(void)
{
    size_t n = 30000;
    double *xyz = shape_alloc(n);
    shape_wavy(xyz, n, 1.0, 0.05, 0.25, 3);
    check_max_error(xyz, NULL, n, 0.001, 0.004, 0);
    double c[3] = {0, 0, 0};
    shape_sphere(xyz, n, 1.0, c, 4);
    check_max_error(xyz, NULL, n, 0.002, 0.01, 1);
    free(xyz);
}

static void test_max_error_shared(void)
{
    const char *models[] = {"bunny/reconstruction/bun_zipper.ply", "horse/horse.ply", "armadillo/armadillo.obj"};
    for (size_t m = 0; m < 3; m++) {
        const char *path = rs_test_data(models[m]);
        if (!path) {
            fprintf(stderr, "test_max_error_shared: %s missing, skipped\n", models[m]);
            continue;
        }
        rs_cloud cl;
        ASSERT_EQ(load(path, &cl), 0);
        check_max_error(cl.xyz, NULL, cl.count, 0.002, 0.005, 1);
        rs_cloud_free(&cl);
    }
}

/* ---- geometry ---------------------------------------------------------------------------------- */

/* A sphere of radius R at 5%: every splat's curvatures within 5% of 1/R, centres on the sphere. */
static void test_sphere_curvature_sized(void)
{
    size_t n = 60000;
    double R = 2.0, c[3] = {10, -5, 3};
    double *xyz = shape_alloc(n);
    shape_sphere(xyz, n, R, c, 42);
    rs_params p = sized(0, 0.05, 0, 0, 2);
    rs_result r;
    ASSERT_EQ(run(&p, xyz, NULL, n, n, &r), 0);
    ASSERT_TRUE(r.splat_count >= 3000 && r.splat_count <= 3030);   /* stray splits: at most 1% more */
    double worst_k = 0, worst_off = 0;
    for (size_t i = 0; i < r.splat_count; i++) {
        const rs_splat *sp = &r.splats[i];
        double l = sqrt(pow(sp->center[0] - c[0], 2) + pow(sp->center[1] - c[1], 2) + pow(sp->center[2] - c[2], 2));
        worst_k = fmax(worst_k, fmax(fabs(sp->k1 * R - 1), fabs(sp->k2 * R - 1)));
        worst_off = fmax(worst_off, fabs(l - R));
    }
    if (getenv("RS_TEST_VERBOSE")) fprintf(stderr, "sphere: worst k %.4f off %.2e\n", worst_k, worst_off);
    ASSERT_TRUE(worst_k < 0.05);
    ASSERT_TRUE(worst_off < 1e-3 * R);
    rs_result_free(&r);
    free(xyz);
}

/* Noise moves splats, it does not strand the rest: a plane whose left half carries Gaussian noise of
 * half the point spacing along its normal keeps the target count, gives the rough half more splats
 * than the clean one (weight.c's noise term), and every splat on the clean half stays within the
 * stray bound (major semi-axis at most 4 times the distance from its centre to its 16th nearest
 * input point) with its centre on the plane. */
static void test_noise_moves_splats(void)
{
    size_t n = 40000;
    double *xyz = shape_alloc(n);
    shape_plane(xyz, n, 1.0, 8);
    unsigned long long seed = 99;
    double spacing = 1.0 / sqrt((double)n);
    for (size_t i = 0; i < n; i++)
        if (xyz[3 * i] < 0.5) xyz[3 * i + 2] += 0.5 * spacing * rs_test_gauss(&seed);
    rs_params p = sized(0, 0.05, 0, 0, 2);
    rs_result r;
    ASSERT_EQ(run(&p, xyz, NULL, n, n, &r), 0);
    ASSERT_TRUE(r.splat_count >= 2000 && r.splat_count <= 2020);
    rs__kdtree *kd = NULL;
    ASSERT_EQ(rs__kd_build(&kd, xyz, n), 0);
    size_t noisy = 0, clean = 0, large = 0, off = 0;
    for (size_t i = 0; kd && i < r.splat_count; i++) {
        const rs_splat *s = &r.splats[i];
        double x = s->center[0];
        if (x > 0.05 && x < 0.45) noisy++;
        if (x <= 0.55) continue;
        uint32_t idx[16];
        double d2[16];
        ASSERT_EQ(rs__kd_knn(kd, s->center, 16, idx, d2), 16);
        clean += x < 0.95;
        large += s->axis_major > 4 * sqrt(d2[15]);
        off += fabs(s->center[2]) > 1e-9;
    }
    if (getenv("RS_TEST_VERBOSE"))
        fprintf(stderr, "noise: %zu splats on the noisy half, %zu on the clean, %zu large\n", noisy, clean, large);
    ASSERT_TRUE(clean > 0 && noisy > clean);
    ASSERT_EQ(large, 0);
    ASSERT_EQ(off, 0);
    rs__kd_free(kd);
    rs_result_free(&r);
    free(xyz);
}

/* ---- compact clusters (relax.c) ---------------------------------------------------------------- */

/* Largest member distance from its cluster's centroid, averaged over the clusters order/starts. */
static double mean_reach(const double *xyz, const uint32_t *order, const uint32_t *starts, size_t count)
{
    double sum = 0;
    for (size_t c = 0; c < count; c++) {
        double m[3] = {0, 0, 0}, far = 0;
        size_t b = starts[c], e = starts[c + 1];
        for (size_t a = b; a < e; a++)
            for (int d = 0; d < 3; d++) m[d] += xyz[3 * (size_t)order[a] + d] / (double)(e - b);
        for (size_t a = b; a < e; a++) {
            const double *p = &xyz[3 * (size_t)order[a]];
            far = fmax(far, sqrt(pow(p[0] - m[0], 2) + pow(p[1] - m[1], 2) + pow(p[2] - m[2], 2)));
        }
        sum += far;
    }
    return sum / (double)count;
}

/* Slivers turn round: a 48x48 grid cut into 24 stripes of 2 x 48 points. Four rounds keep every point
 * in exactly one of the 24 clusters, each with at least 4 members, cut the mean reach by a fifth or
 * more (23.5 to 17.2: a point moves one cluster a round), and give the
 * same labels whether a round's points are assigned in one range or in two. */
/* Relaxes clusters of a G x G grid (unit spacing, flat, equal weights) given as column stripes of
 * the widths width[0..C), each cut into rows of height band, for rounds rounds, checking the
 * invariants and that the labels do not depend on how the points are split; the members per cluster
 * into out_members, the mean reach before and after into out_reach[0], [1]. */
enum { RG = 48, RN = RG * RG, RK = 16, RC_MAX = RG };
static void relax_stripes(const int *width, int stripes, int band, int rounds, double *out_reach, int *out_members)
{
    int C = stripes * (RG / band);
    double *xyz = malloc(3 * RN * sizeof *xyz), *w = malloc(RN * sizeof *w);
    float *r = malloc(RN * sizeof *r), *nrm = malloc(3 * RN * sizeof *nrm);
    uint32_t *nbr = malloc((size_t)RN * RK * sizeof *nbr), *order = malloc(RN * sizeof *order);
    uint32_t starts[RC_MAX + 1], label[RN], next[RN], next2[RN], anchor[RC_MAX], col_of[RG];
    double cell[RS__RELAX_CELL * RC_MAX], mass[2 * RC_MAX], d2[RK];
    out_reach[0] = out_reach[1] = 0;
    float cnrm[3 * RC_MAX];
    ASSERT_TRUE(xyz && w && r && nrm && nbr && order);
    if (!xyz || !w || !r || !nrm || !nbr || !order) goto out;
    for (int i = 0; i < RN; i++) {
        xyz[3 * i] = i % RG, xyz[3 * i + 1] = i / RG, xyz[3 * i + 2] = 0;
        nrm[3 * i] = 0, nrm[3 * i + 1] = 0, nrm[3 * i + 2] = 1;
        w[i] = 1;
    }
    rs__kdtree *kd = NULL;
    ASSERT_EQ(rs__kd_build(&kd, xyz, RN), 0);
    for (int i = 0; kd && i < RN; i++) {
        ASSERT_EQ(rs__kd_knn(kd, &xyz[3 * i], RK, &nbr[(size_t)i * RK], d2), RK);
        r[i] = (float)sqrt(d2[RK - 1]);
    }
    for (int c = 0, x = 0; c < stripes; c++)
        for (int t = 0; t < width[c]; t++) col_of[x++] = (uint32_t)c;
    for (int c = 0, m = 0; c < C; c++) {
        starts[c] = (uint32_t)m;
        for (int i = 0; i < RN; i++)
            if (col_of[i % RG] + (uint32_t)(stripes * (i / RG / band)) == (uint32_t)c) order[m++] = (uint32_t)i;
    }
    starts[C] = RN;
    out_reach[0] = mean_reach(xyz, order, starts, (size_t)C);
    rs__relax R = {RN, RK, (size_t)C, xyz, nrm, nbr, r, w, label, next, cell, cnrm, mass, anchor, NULL};
    rs__relax_init(&R, order, starts);
    for (int t = 0; t < rounds; t++) {
        rs__relax_centres(&R);
        rs__relax_assign(&R, 0, RN);
        memcpy(next2, next, sizeof next);
        rs__relax_assign(&R, 0, RN / 3), rs__relax_assign(&R, RN / 3, RN);
        ASSERT_TRUE(memcmp(next, next2, sizeof next) == 0);
        rs__relax_keep(&R);
        memcpy(label, next, sizeof next);
    }
    rs__relax_order(&R, order, starts);
    uint8_t seen[RN] = {0};
    for (int c = 0; c < C; c++) {
        ASSERT_TRUE(starts[c + 1] - starts[c] >= 4);
        out_members[c] = (int)(starts[c + 1] - starts[c]);
        for (uint32_t a = starts[c]; a < starts[c + 1]; a++) {
            ASSERT_EQ(label[order[a]], (uint32_t)c);
            seen[order[a]]++;
        }
    }
    ASSERT_EQ(starts[C], RN);
    for (int i = 0; i < RN; i++) ASSERT_EQ(seen[i], 1);
    out_reach[1] = mean_reach(xyz, order, starts, (size_t)C);
    rs__kd_free(kd);
out:
    free(xyz), free(w), free(r), free(nrm), free(nbr), free(order);
}

/* The reference of one relaxation round, computed the plain way (one pass a sum, every row entry
 * costed): the cost D(i, c) of point i and cluster c from the cluster sums, the anchors as each
 * cluster's member of least cost, and each other point's cluster of least cost among its own and its
 * row's core neighbours of its class (ties: the lower cluster). */
typedef struct relax_ref {
    double centre[3 * RC_MAX], size2[RC_MAX], nrm[3 * RC_MAX];
} relax_ref;

static double ref_cost(const relax_ref *f, const double *xyz, const float *nrm, uint32_t i, uint32_t c)
{
    const double *x = &xyz[3 * (size_t)i], *o = &f->centre[3 * (size_t)c];
    double d2 = (x[0] - o[0]) * (x[0] - o[0]) + (x[1] - o[1]) * (x[1] - o[1]) + (x[2] - o[2]) * (x[2] - o[2]);
    double s = f->size2[c] > 0 ? d2 / f->size2[c] : d2 > 0 ? INFINITY : 0;
    if (nrm)
        s += 1.0 - ((double)nrm[3 * i] * f->nrm[3 * c] + (double)nrm[3 * i + 1] * f->nrm[3 * c + 1] +
                    (double)nrm[3 * i + 2] * f->nrm[3 * c + 2]);
    return s;
}

static void ref_round(uint32_t *next, const rs__relax *R)
{
    static relax_ref f;
    size_t nc = R->count;
    double mass[RC_MAX] = {0}, area[RC_MAX] = {0}, total = 0, least[RC_MAX];
    float ns[3 * RC_MAX] = {0};
    uint32_t first[RC_MAX], anchor[RC_MAX];
    size_t filled = 0;
    memset(&f, 0, sizeof f);
    for (size_t c = 0; c < nc; c++) first[c] = UINT32_MAX, least[c] = INFINITY;
    for (size_t i = 0; i < R->core; i++) {
        uint32_t c = R->label[i];
        f.size2[c] += (double)R->r[i] * R->r[i] / (double)R->k;
        mass[c] += R->w[i];
        total += R->w[i];
    }
    for (size_t c = 0; c < nc; c++) filled += mass[c] > 0;
    for (size_t c = 0; c < nc; c++)
        if (mass[c] > 0) f.size2[c] *= pow(total / (double)filled / mass[c], 2.0);
    for (size_t i = 0; i < R->core; i++) {
        uint32_t c = R->label[i];
        if (first[c] == UINT32_MAX) first[c] = (uint32_t)i;
        double a = (double)R->r[i] * R->r[i];
        a = a > 0 ? a : 1e-300;
        for (int d = 0; d < 3; d++) f.centre[3 * c + d] += a * (R->xyz[3 * i + d] - R->xyz[3 * (size_t)first[c] + d]);
        area[c] += a;
        for (int d = 0; R->nrm && d < 3; d++) ns[3 * c + d] += R->nrm[3 * i + d];
    }
    for (size_t c = 0; c < nc; c++) {
        if (first[c] == UINT32_MAX) continue;
        for (int d = 0; d < 3; d++) f.centre[3 * c + d] = R->xyz[3 * (size_t)first[c] + d] + f.centre[3 * c + d] / area[c];
        double len = sqrt((double)ns[3 * c] * ns[3 * c] + (double)ns[3 * c + 1] * ns[3 * c + 1] +
                          (double)ns[3 * c + 2] * ns[3 * c + 2]);
        for (int d = 0; d < 3; d++) f.nrm[3 * c + d] = len > 0 ? (float)(ns[3 * c + d] / len) : ns[3 * c + d];
    }
    for (size_t i = 0; i < R->core; i++) {
        uint32_t c = R->label[i];
        double s = ref_cost(&f, R->xyz, R->nrm, (uint32_t)i, c);
        if (s < least[c]) least[c] = s, anchor[c] = (uint32_t)i;
    }
    for (size_t i = 0; i < R->core; i++) {
        uint32_t own = R->label[i], best = own;
        double bc = ref_cost(&f, R->xyz, R->nrm, (uint32_t)i, own);
        for (size_t a = 1; anchor[own] != i && a < R->k; a++) {
            uint32_t j = R->nbr[i * R->k + a];
            if (j >= R->core || (R->cls && R->cls[j] != R->cls[i])) continue;
            double s = ref_cost(&f, R->xyz, R->nrm, (uint32_t)i, R->label[j]);
            if (s < bc || (s == bc && R->label[j] < best)) bc = s, best = R->label[j];
        }
        next[i] = best;
    }
}

/* rs__relax_centres + rs__relax_assign give the reference's labels exactly, round after round: on a
 * jittered, bent sheet with a halo (a quarter of the points outside the core, in the kNN rows),
 * random cluster cuts (a cluster's members scattered), with normals and without, with two classes
 * and without. */
static void test_relax_reference(void)
{
    enum { G = 40, N = G * G, CORE = N - N / 4, C = 40 };
    double *xyz = malloc(3 * N * sizeof *xyz), *w = malloc(N * sizeof *w), d2[RK];
    float *r = malloc(N * sizeof *r), *nrm = malloc(3 * N * sizeof *nrm);
    uint32_t *nbr = malloc((size_t)N * RK * sizeof *nbr), *cls = malloc(N * sizeof *cls);
    uint32_t label[N], next[N], want[N], anchor[C];
    double cell[RS__RELAX_CELL * C], mass[2 * C];
    float cnrm[3 * C];
    ASSERT_TRUE(xyz && w && r && nrm && nbr && cls);
    unsigned long long seed = 12345;
    for (int i = 0; i < N; i++) {
        double jit[2];
        for (int d = 0; d < 2; d++) {
            seed = seed * 6364136223846793005ULL + 1442695040888963407ULL;
            jit[d] = (double)(seed >> 11) / 9007199254740992.0 - 0.5;
        }
        double x = i % G + 0.4 * jit[0], y = i / G + 0.4 * jit[1], z = 0.02 * x * x;
        xyz[3 * i] = x, xyz[3 * i + 1] = y, xyz[3 * i + 2] = z;
        double nl = sqrt(1 + 0.0016 * x * x);
        nrm[3 * i] = (float)(-0.04 * x / nl), nrm[3 * i + 1] = 0, nrm[3 * i + 2] = (float)(1 / nl);
        w[i] = 1 + (double)(i % 7);
        cls[i] = (uint32_t)(y < G / 2);
    }
    rs__kdtree *kd = NULL;
    ASSERT_EQ(rs__kd_build(&kd, xyz, N), 0);
    for (int i = 0; i < N; i++) {
        ASSERT_EQ(rs__kd_knn(kd, &xyz[3 * i], RK, &nbr[(size_t)i * RK], d2), RK);
        r[i] = (float)sqrt(d2[RK - 1]);
    }
    rs__kd_free(kd);
    for (int v = 0; v < 4; v++) {
        const uint32_t *vc = v & 1 ? cls : NULL;
        /* Labels: blocks of 8 x 8 (split by class where classes are on: pure), every 11th point
         * sent to the next block, so that the rounds have far members to move. */
        for (int i = 0; i < CORE; i++) {
            int bx = (i % G) / 8, by = (i / G) / 8, b = by * 5 + bx;
            if (i % 11 == 0) b = (b + 1) % 20;
            label[i] = (uint32_t)(b + (vc ? 20 * (int)cls[i] : 0));
        }
        rs__relax R = {CORE, RK, C, xyz, v & 2 ? NULL : nrm, nbr, r, w, label, next, cell, cnrm, mass, anchor, vc};
        int moved = 0;
        for (int t = 0; t < 4; t++) {
            ref_round(want, &R);
            rs__relax_centres(&R);
            rs__relax_assign(&R, 0, CORE);
            for (int i = 0; i < CORE; i++) ASSERT_EQ(next[i], want[i]);
            for (int i = 0; i < CORE; i++) moved += next[i] != label[i];
            memcpy(label, next, sizeof label);
        }
        ASSERT_TRUE(moved > 0);
    }
    free(xyz), free(w), free(r), free(nrm), free(nbr), free(cls);
}

/* Slivers (stripes two columns wide) turn compact: the mean reach falls by a fifth or more. */
static void test_relax_compact(void)
{
    int width[RG / 2], members[RG / 2];
    for (int c = 0; c < RG / 2; c++) width[c] = 2;
    double reach[2];
    relax_stripes(width, RG / 2, RG, 8, reach, members);
    if (getenv("RS_TEST_VERBOSE")) fprintf(stderr, "relax: mean reach %.2f -> %.2f\n", reach[0], reach[1]);
    ASSERT_TRUE(reach[1] < 0.8 * reach[0]);
}

/* Unequal masses even out: blocks of 4 x 8 and 12 x 8 points (members 1:3) on equal weights end
 * within 1:2, and the spread of the member counts halves. */
static void test_relax_balances(void)
{
    enum { S = 6, C = S * (RG / 8) };
    int width[S] = {4, 12, 4, 12, 4, 12}, members[C];
    double reach[2];
    relax_stripes(width, S, 8, 8, reach, members);
    int lo = RN, hi = 0;
    double sd = 0, mean = (double)RN / C;
    for (int c = 0; c < C; c++) {
        lo = members[c] < lo ? members[c] : lo, hi = members[c] > hi ? members[c] : hi;
        sd += (members[c] - mean) * (members[c] - mean) / C;
    }
    sd = sqrt(sd);
    if (getenv("RS_TEST_VERBOSE")) fprintf(stderr, "relax: members %d..%d, sd %.1f (was 32..96, sd 32)\n", lo, hi, sd);
    ASSERT_TRUE(hi <= 2 * lo);
    ASSERT_TRUE(sd < 16);
}

/* ---- the shared models at the defaults --------------------------------------------------------- */

/* Defaults: 3-10% of the input, fewer than 10% single-point splats, every centre within its own major
 * semi-axis of an input point, no major semi-axis over 4 times the distance from the centre to its
 * 16th nearest input point. */
static void test_defaults_shared(void)
{
    const char *models[] = {"bunny/reconstruction/bun_zipper.ply", "bunny/scans/bun000.ply.zst", "horse/horse.ply",
                            "igea/igea.ply", "armadillo/armadillo.obj", "lidar/autzen_trim.las"};
    for (size_t m = 0; m < sizeof models / sizeof *models; m++) {
        const char *path = rs_test_data(models[m]);
        if (!path) {
            fprintf(stderr, "test_defaults_shared: %s missing, skipped\n", models[m]);
            continue;
        }
        rs_cloud cl;
        ASSERT_EQ(load(path, &cl), 0);
        const double *xyz = cl.xyz;
        size_t n = cl.count;
        rs_params p = rs_params_default();
        p.threads = 2;
        rs_result r;
        ASSERT_EQ(run(&p, xyz, NULL, n, n, &r), 0);
        ASSERT_TRUE(partition_ok(&r, n));
        ASSERT_TRUE(r.splat_count >= n * 3 / 100 && r.splat_count <= n / 10);
        rs__kdtree *kd = NULL;
        ASSERT_EQ(rs__kd_build(&kd, xyz, n), 0);
        size_t single = 0, far_centre = 0, large = 0;
        for (size_t i = 0; kd && i < r.splat_count; i++) {
            const rs_splat *s = &r.splats[i];
            uint32_t idx[16];
            double d2[16];
            ASSERT_EQ(rs__kd_knn(kd, s->center, 16, idx, d2), 16);
            single += s->point_count == 1;
            far_centre += sqrt(d2[0]) > s->axis_major;
            large += s->axis_major > 4 * sqrt(d2[15]);
        }
        if (far_centre || large) fprintf(stderr, "%s: %zu centres off, %zu large splats\n", models[m], far_centre, large);
        ASSERT_EQ(far_centre, 0);
        ASSERT_EQ(large, 0);
        ASSERT_TRUE(single * 10 < r.splat_count);
        rs__kd_free(kd);
        rs_result_free(&r);
        rs_cloud_free(&cl);
    }
}

/* ---- streaming --------------------------------------------------------------------------------- */

/* The engine meets a ratio and a target within 3% with one tile and with many; -j1 and -j2 write the
 * same bytes. */
static int stream_once(const char *in, const char *out, const rs_params *p, double tile_points, uint64_t *splats)
{
    rs_ctx *ctx = ctx_of(p);
    int rc = ctx ? 0 : RS_EPARAM;
    rs_stream_opts o = rs_stream_opts_default();
    o.tile_points = tile_points;
    rs_stream_stats st;
    if (rc == 0) rc = rs_stream_run(ctx, in, out, &o, &st);
    if (rc == 0) *splats = st.splats_out;
    rs_ctx_free(ctx);
    return rc;
}

static int same_file(const char *a, const char *b)
{
    FILE *fa = fopen(a, "rb"), *fb = fopen(b, "rb");
    int same = fa && fb, ca, cb;
    while (same && (ca = fgetc(fa), cb = fgetc(fb), ca == cb) && ca != EOF) {}
    if (same) same = ca == cb;
    if (fa) fclose(fa);
    if (fb) fclose(fb);
    return same;
}

/* Largest distance from a point to the nearest disc among the splats of its 64 nearest centres (the
 * radial offset to the rim: an upper bound of the exact distance, enough to show a bound holds). */
static double coverage(const double *xyz, size_t n, const rs_splat *s, long m)
{
    double *c = malloc((size_t)m * 3 * sizeof *c), worst = 0;
    for (long i = 0; i < m; i++) memcpy(&c[3 * i], s[i].center, sizeof s[i].center);
    rs__kdtree *kd = NULL;
    if (!c || rs__kd_build(&kd, c, (size_t)m) < 0) worst = INFINITY;
    for (size_t i = 0; kd && i < n; i++) {
        uint32_t idx[64];
        double d2[64], best = INFINITY;
        size_t k = rs__kd_knn(kd, &xyz[3 * i], 64, idx, d2);
        for (size_t a = 0; a < k; a++) best = fmin(best, disc_distance_rim(&s[idx[a]], &xyz[3 * i], 0));
        worst = fmax(worst, best);
    }
    rs__kd_free(kd);
    free(c);
    return worst;
}

static void test_stream_sized(void)
{
    const char *base = getenv("TMPDIR");
    char dir[256], in[300], o1[300], o2[300];
    snprintf(dir, sizeof dir, "%s/rs-test-refine-XXXXXX", base && *base ? base : "/tmp");
    ASSERT_TRUE(mkdtemp(dir) != NULL);
    snprintf(in, sizeof in, "%s/in.ply", dir);
    snprintf(o1, sizeof o1, "%s/o1.ply", dir);
    snprintf(o2, sizeof o2, "%s/o2.ply", dir);
    size_t n = 30000;
    double *xyz = shape_alloc(n);
    shape_wavy(xyz, n, 1.0, 0.05, 0.25, 7);
    rs_writer *w = NULL;
    rs_ctx *wctx = NULL;
    ASSERT_EQ(rs_ctx_create(&wctx), 0);
    ASSERT_EQ(rs_writer_open(wctx, &w, in, RS_FMT_PLY_BIN, RS_CONTENT_POINTS, n, dir), 0);
    rs_writer_set_normals(w, 0);
    ASSERT_EQ(rs_writer_points(w, xyz, NULL, n), 0);
    ASSERT_EQ(rs_writer_finish(w), 0);
    rs_ctx_free(wctx);
    rs_params pr = sized(0, 0.05, 0, 0, 1), pt = sized(600, 0, 0, 0, 2);
    double tps[2] = {200000, 450};
    for (int k = 0; k < 2; k++) {
        uint64_t a = 0, b = 0, c = 0;
        ASSERT_EQ(stream_once(in, o1, &pr, tps[k], &a), 0);
        pr.threads = 2;
        ASSERT_EQ(stream_once(in, o2, &pr, tps[k], &b), 0);
        pr.threads = 1;
        ASSERT_EQ(a, b);
        ASSERT_TRUE(same_file(o1, o2));
        ASSERT_TRUE(fabs((double)a - 1500) <= 0.03 * 1500);
        ASSERT_EQ(stream_once(in, o1, &pt, tps[k], &c), 0);
        ASSERT_TRUE(fabs((double)c - 600) <= 0.03 * 600);
        /* the maximum error holds across tile borders: every point within E of some disc */
        rs_params pe = sized(0, 0, 0.002, 0, 2);
        rs_splat *sp = NULL;
        ASSERT_EQ(stream_once(in, o1, &pe, tps[k], &c), 0);
        long ns = rs_test_read_splats(o1, &sp);
        ASSERT_EQ(ns, (long)c);
        if (ns > 0) ASSERT_TRUE(coverage(xyz, n, sp, ns) <= 0.002);
        free(sp);
    }
    unlink(in);
    unlink(o1);
    unlink(o2);
    rmdir(dir);
    free(xyz);
}

/* Tiny and degenerate inputs under every size rule: every point in one splat, the disc bound holds. */
static void test_tiny_sized(void)
{
    double xyz[3 * 60];
    for (size_t i = 0; i < 60; i++) {   /* 0..3: a triangle; then 56 copies of one point */
        xyz[3 * i] = i == 1 ? 1 : 0.5;
        xyz[3 * i + 1] = i == 2 ? 1 : 0.5;
        xyz[3 * i + 2] = i == 3 ? 1 : 0;
    }
    rs_params ps[3] = {sized(5, 0, 0, 0, 2), sized(0, 0.5, 0, 0, 1), sized(0, 0, 0.01, 0, 2)};
    size_t ns[6] = {0, 1, 2, 3, 4, 60};
    for (int k = 0; k < 3; k++)
        for (int c = 0; c < 6; c++) {
            rs_result r;
            ASSERT_EQ(run(&ps[k], xyz, NULL, ns[c], ns[c], &r), 0);
            ASSERT_TRUE(partition_ok(&r, ns[c]));
            if (k == 2) ASSERT_TRUE(worst_own_disc(&r, xyz, ns[c]) <= 0.01);
            rs_result_free(&r);
        }
}


/* ---- class-pure clusters ------------------------------------------------------------------------ */

/* The class of point i of a plane of side 1 at x: ground (2) interleaved with unclassified (1), one
 * point in four by a hash of i, where x < 0.5, a building (6) beyond: two interleaved classes and a
 * class boundary. */
static int plane_class(size_t i, double x)
{
    uint64_t h = (uint64_t)i * 0x9E3779B97F4A7C15ull;
    return x >= 0.5 ? 6 : (h >> 61) < 2 ? 2 : 1;
}

/* A plane of n points with plane_class's classes as a "classification" attribute (rows of *s). */
static unsigned char *class_plane(double *xyz, size_t n, rs_attr_schema *s)
{
    shape_plane(xyz, n, 1.0, 21);
    memset(s, 0, sizeof *s);
    rs_attr_add(s, "classification", RS_ATTR_MAJORITY, RS_ATTR_F32);
    unsigned char *rows = malloc(n * s->stride);
    for (size_t i = 0; rows && i < n; i++) rs_attr_set(s, rows + i * s->stride, 0, plane_class(i, xyz[3 * i]));
    return rows;
}

/* Clusters holding two classes among r's (labels of the n points, classes from rows), or -1 if a
 * splat's classification is not its members'. */
static long mixed_clusters(const rs_result *r, const rs_attr_schema *s, const unsigned char *rows, size_t n)
{
    int *cls = malloc(r->splat_count * sizeof *cls);
    long mixed = 0;
    for (size_t c = 0; c < r->splat_count; c++) cls[c] = -1;
    for (size_t i = 0; i < n; i++) {
        int k = (int)rs_attr_get(s, rows + i * s->stride, 0), *c = &cls[r->labels[i]];
        if (*c >= 0 && *c != k && *c != 99) mixed++, *c = 99;
        if (*c < 0) *c = k;
    }
    for (size_t c = 0; r->attrs && c < r->splat_count; c++)
        if (cls[c] != 99 && rs_attr_get(s, (const unsigned char *)r->attrs + c * s->stride, 0) != cls[c]) mixed = -1;
    free(cls);
    return mixed;
}

/* In memory: with a classification every cluster is class-pure (through the labels) under every size
 * rule, the target and the ratio within 3%, the maximum error still holds, -j1 = -j2; without it
 * (rs_resample) the same cloud has mixed clusters, which is what the classes change. */
static void test_classes_pure(void)
{
    size_t n = 8000;
    double *xyz = shape_alloc(n);
    rs_attr_schema s;
    unsigned char *rows = class_plane(xyz, n, &s);
    ASSERT_TRUE(rows != NULL);
    rs_params ps[4] = {sized(0, 0.05, 0, 0, 2), sized(250, 0, 0, 0, 2), sized(0, 0.05, 0.004, 0, 2), rs_params_default()};
    ps[3].target_ratio = 0, ps[3].threads = 2;   /* the paper's rule */
    const double want[4] = {400, 250, 0, 0};
    for (int k = 0; k < 4; k++) {
        rs_ctx *ctx = ctx_of(&ps[k]);
        ASSERT_TRUE(ctx != NULL);
        rs_tile t = {{xyz, NULL, n}, n};
        rs_result r, plain, one;
        ASSERT_EQ(rs_resample_attrs(ctx, &t, &s, rows, &r), 0);
        ASSERT_EQ(rs_resample(ctx, &t, &plain), 0);
        ASSERT_TRUE(partition_ok(&r, n));
        ASSERT_EQ(mixed_clusters(&r, &s, rows, n), 0);
        ASSERT_TRUE(mixed_clusters(&plain, &s, rows, n) > 0);
        if (want[k] > 0) ASSERT_TRUE(fabs((double)r.splat_count - want[k]) <= 0.03 * want[k]);
        if (k == 2) ASSERT_TRUE(worst_own_disc(&r, xyz, n) <= 0.004);
        rs_ctx_free(ctx);
        ps[k].threads = 1;
        ctx = ctx_of(&ps[k]);
        ASSERT_EQ(rs_resample_attrs(ctx, &t, &s, rows, &one), 0);
        ASSERT_TRUE(one.splat_count == r.splat_count && memcmp(one.splats, r.splats, r.splat_count * sizeof *r.splats) == 0);
        rs_ctx_free(ctx);
        rs_result_free(&r), rs_result_free(&plain), rs_result_free(&one);
    }
    free(rows);
    free(xyz);
}

/* Count-weighted points of each class 0..7 among the splats of path (weights: "count"), or among its
 * points when it has no count; the total into *total. 0, or -1 without a classification. */
static int class_counts(const char *path, double counts[8], double *total)
{
    rs_reader *r = NULL;
    if (rs_reader_open(rs_test_ctx(), &r, path) < 0) return -1;
    const rs_attr_schema *s = rs_reader_attributes(r);
    int a = rs_attr_find(s, "classification"), k = rs_attr_find(s, "count");
    size_t cap = 4096, got = 0;
    double *xyz = malloc(cap * 3 * sizeof *xyz);
    unsigned char *rows = malloc(cap * (s->stride ? s->stride : 1));
    int rc = a >= 0 && xyz && rows ? 0 : -1;
    memset(counts, 0, 8 * sizeof *counts);
    *total = 0;
    while (rc == 0 && (rc = rs_reader_read_attrs(r, xyz, NULL, rows, cap, &got)) == 0 && got)
        for (size_t i = 0; i < got; i++) {
            double c = rs_attr_get(s, rows + i * s->stride, (unsigned)a), m = k >= 0 ? rs_attr_get(s, rows + i * s->stride, (unsigned)k) : 1;
            counts[(int)c & 7] += m;
            *total += m;
        }
    free(xyz), free(rows);
    rs_reader_free(r);
    return rc < 0 ? -1 : 0;
}

/* Streamed over 64+ tiles with border merges and parked bands: the count-weighted class histogram of
 * the splats is the input's exactly (no splat mixes classes) under the ratio, a target, a maximum
 * error and the paper's rule; the target within 3%; -j1 = -j2; and attributes without the
 * classification give the geometry of none. */
static void test_classes_stream(void)
{
    size_t n = 40000;
    double *xyz = shape_alloc(n);
    rs_attr_schema s;
    unsigned char *rows = class_plane(xyz, n, &s);
    ASSERT_TRUE(rows != NULL);
    rs_attr_add(&s, "ax", RS_ATTR_MEAN, RS_ATTR_F32);   /* an attribute that is not a class */
    unsigned char *rows2 = malloc(n * s.stride);
    for (size_t i = 0; i < n; i++) {
        rs_attr_set(&s, rows2 + i * s.stride, (unsigned)rs_attr_find(&s, "classification"), plane_class(i, xyz[3 * i]));
        rs_attr_set(&s, rows2 + i * s.stride, (unsigned)rs_attr_find(&s, "ax"), xyz[3 * i]);
    }
    const char *in = rs_test_tmp("classes_in.ply"), *o1 = rs_test_tmp("classes_1.ply"), *o2 = rs_test_tmp("classes_2.ply");
    rs_writer *w = NULL;
    ASSERT_EQ(rs_writer_open(rs_test_ctx(), &w, in, RS_FMT_PLY_BIN, RS_CONTENT_POINTS, n, NULL), 0);
    rs_writer_set_normals(w, 0);
    ASSERT_EQ(rs_writer_set_attributes(w, &s), 0);
    ASSERT_EQ(rs_writer_points_attrs(w, xyz, NULL, rows2, n), 0);
    ASSERT_EQ(rs_writer_finish(w), 0);
    double want[8], total = 0;
    ASSERT_EQ(class_counts(in, want, &total), 0);
    ASSERT_TRUE(total == (double)n && want[2] > 0.1 * (double)n && want[1] > 0.3 * (double)n && want[6] > 0.3 * (double)n);
    rs_params ps[4] = {sized(0, 0.05, 0, 0, 2), sized(1500, 0, 0, 0, 2), sized(0, 0, 0.004, 0, 2), rs_params_default()};
    ps[3].target_ratio = 0, ps[3].threads = 2;
    for (int k = 0; k < 4; k++) {
        rs_ctx *ctx = ctx_of(&ps[k]);
        ASSERT_TRUE(ctx != NULL);
        rs_stream_opts o = rs_stream_opts_default();
        o.tile_points = 600;
        rs__stream_diag dg;
        rs_stream_stats st;
        ASSERT_EQ(rs__stream_run_diag(ctx, in, o1, &o, &st, &dg), 0);
        free(dg.boxes);
        rs_ctx_free(ctx);
        ASSERT_TRUE(dg.tiles >= 40 && dg.merged_clusters > 0 && dg.parked_bands > 0);
        double got[8];
        ASSERT_EQ(class_counts(o1, got, &total), 0);
        ASSERT_EQ(total, (double)n);
        for (int c = 0; c < 8; c++) ASSERT_EQ(got[c], want[c]);
        if (k == 0) ASSERT_TRUE(fabs((double)st.splats_out - 2000) <= 0.03 * 2000);
        if (k == 1) ASSERT_TRUE(fabs((double)st.splats_out - 1500) <= 0.03 * 1500);
        if (k == 2) {
            rs_splat *sp = NULL;
            long ns = rs_test_read_splats(o1, &sp);
            ASSERT_TRUE(ns > 0 && coverage(xyz, n, sp, ns) <= 0.004);
            free(sp);
        }
        if (k != 1) continue;
        uint64_t c1 = 0;   /* -j1 writes the same bytes */
        ps[k].threads = 1;
        ctx = ctx_of(&ps[k]);
        rs_stream_opts o1j = rs_stream_opts_default();
        o1j.tile_points = 600;
        rs_stream_stats st1;
        ASSERT_EQ(rs_stream_run(ctx, in, o2, &o1j, &st1), 0);
        rs_ctx_free(ctx);
        c1 = st1.splats_out;
        ASSERT_EQ(c1, st.splats_out);
        ASSERT_TRUE(same_file(o1, o2));
    }
    /* attributes without the classification: the splats of --attributes none */
    const char *specs[2] = {"ax", "none"};
    rs_splat *sp[2] = {NULL, NULL};
    long ns[2];
    for (int k = 0; k < 2; k++) {
        rs_ctx *ctx = ctx_of(&ps[0]);
        rs_stream_opts o = rs_stream_opts_default();
        o.tile_points = 600;
        o.attributes = specs[k];
        ASSERT_EQ(rs_stream_run(ctx, in, o1, &o, NULL), 0);
        rs_ctx_free(ctx);
        ns[k] = rs_test_read_splats(o1, &sp[k]);
    }
    ASSERT_TRUE(ns[0] > 1000 && ns[0] == ns[1] && memcmp(sp[0], sp[1], (size_t)ns[0] * sizeof *sp[0]) == 0);
    free(sp[0]), free(sp[1]);
    unlink(in), unlink(o1), unlink(o2);
    free(rows), free(rows2), free(xyz);
}

int main(int argc, char **argv)
{
    RUN_TEST(test_quota_split_exact);
    RUN_TEST(test_quota_exact);
    RUN_TEST(test_quota_coincident);
    RUN_TEST(test_threads_identical_sized);
    RUN_TEST(test_max_error_shapes);
    RUN_TEST(test_max_error_shared);
    RUN_TEST(test_relax_compact);
    RUN_TEST(test_relax_balances);
    RUN_TEST(test_relax_reference);
    RUN_TEST(test_sphere_curvature_sized);
    RUN_TEST(test_noise_moves_splats);
    RUN_TEST(test_defaults_shared);
    RUN_TEST(test_stream_sized);
    RUN_TEST(test_tiny_sized);
    RUN_TEST(test_classes_pure);
    RUN_TEST(test_classes_stream);
    return rs_test_finish(argv[0]);
}
