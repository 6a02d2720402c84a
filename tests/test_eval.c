/* test_eval.c - the section 5.3 error measure on analytic cases: a plane against a subset of itself,
 * the O(h^2) error of a sampled sphere, a copy shifted along the normal, far queries, bad input; the
 * reconstruction (plane) measure, the splat disc distance and coverage, centre-on-surface and the
 * curvature contrast on constructed inputs. */
#include "test.h"

#include "resplat_tools.h"

#define PI 3.14159265358979323846

/* n points uniform on the unit square of the plane z = 0 (normals +z if nrm). */
static void plane_points(double *xyz, float *nrm, size_t n, unsigned long long seed)
{
    for (size_t i = 0; i < n; i++) {
        xyz[3 * i] = rs_test_rand(&seed);
        xyz[3 * i + 1] = rs_test_rand(&seed);
        xyz[3 * i + 2] = 0;
        if (nrm) nrm[3 * i] = 0, nrm[3 * i + 1] = 0, nrm[3 * i + 2] = 1;
    }
}

/* n Fibonacci points on the sphere of radius r at the origin (outward normals if nrm). */
static void sphere_points(double *xyz, float *nrm, size_t n, double r)
{
    const double golden = PI * (3.0 - sqrt(5.0));
    for (size_t i = 0; i < n; i++) {
        double z = 1.0 - (2.0 * (double)i + 1.0) / (double)n, s = sqrt(1.0 - z * z), a = golden * (double)i;
        double u[3] = {s * cos(a), s * sin(a), z};
        for (int c = 0; c < 3; c++) {
            xyz[3 * i + c] = r * u[c];
            if (nrm) nrm[3 * i + c] = (float)u[c];
        }
    }
}

/* Delta summary of original (n points) against simplified (m points, normals optional). */
static rs_eval_summary measure(const double *orig, size_t n, const double *simp, const float *snrm, size_t m,
                               unsigned threads, int *rc)
{
    rs_eval_summary none;
    memset(&none, 0, sizeof none);
    rs_points s = {simp, snrm, m};
    rs_eval_opts o = rs_eval_opts_default();
    o.threads = threads;
    rs_eval *e = NULL;
    rs_ctx *ctx;
    if ((*rc = rs_ctx_create(&ctx)) < 0) return none;
    *rc = rs_eval_create(ctx, &e, &s, &o);
    if (*rc < 0) {
        rs_ctx_free(ctx);
        return none;
    }
    double *d = malloc(n * sizeof *d);
    rs_eval_stats st;
    memset(&st, 0, sizeof st);
    *rc = rs_eval_distances(e, orig, n, d);
    if (*rc == 0) rs_eval_stats_add(&st, orig, d, n);
    free(d);
    rs_eval_free(e);
    rs_ctx_free(ctx);
    return rs_eval_stats_summary(&st);
}

static void test_plane_subset_is_exact(void)
{
    size_t n = 20000, m = 0;
    double *xyz = malloc(3 * n * sizeof *xyz), *sub = malloc(3 * n * sizeof *sub);
    plane_points(xyz, NULL, n, 7);
    for (size_t i = 0; i < n; i += 25, m++) memcpy(sub + 3 * m, xyz + 3 * i, 3 * sizeof *xyz);
    int rc;
    rs_eval_summary r = measure(xyz, n, sub, NULL, m, 1, &rc);
    ASSERT_EQ(rc, 0);
    ASSERT_EQ(r.count, n);
    ASSERT_TRUE(r.delta_max < 1e-12);
    ASSERT_TRUE(r.delta_avg < 1e-13);
    free(xyz);
    free(sub);
}

/* Delta_avg of a dense sphere against a Fibonacci sampling of m points. */
static double sphere_error(size_t m, int with_normals)
{
    size_t n = 40000;
    double *orig = malloc(3 * n * sizeof *orig), *simp = malloc(3 * m * sizeof *simp);
    float *nrm = with_normals ? malloc(3 * m * sizeof *nrm) : NULL;
    sphere_points(orig, NULL, n, 1.0);
    sphere_points(simp, nrm, m, 1.0);
    int rc;
    rs_eval_summary r = measure(orig, n, simp, nrm, m, 1, &rc);
    free(orig);
    free(simp);
    free(nrm);
    return rc == 0 ? r.delta_avg : -1;
}

/* The MLS surface of a sampling with spacing h deviates O(h^2) from the sphere: quadrupling the sample
 * count halves the spacing and divides Delta_avg by 4. */
static void test_sphere_error_is_quadratic(void)
{
    for (int with_normals = 0; with_normals <= 1; with_normals++) {
        double e1 = sphere_error(1000, with_normals), e2 = sphere_error(4000, with_normals);
        double e3 = sphere_error(16000, with_normals);
        ASSERT_TRUE(e1 > 0 && e2 > 0 && e3 > 0);
        ASSERT_NEAR(e1 / e2, 4.0, 0.6);
        ASSERT_NEAR(e2 / e3, 4.0, 0.6);
        ASSERT_TRUE(e1 < 0.05);
    }
}

/* A copy of S' shifted by t along the normal of a tilted plane is at distance t everywhere. */
static void check_shift(double t, int with_normals, int flip_signs)
{
    size_t m = 5000;
    double *simp = malloc(3 * m * sizeof *simp), *orig = malloc(3 * m * sizeof *orig);
    float *nrm = malloc(3 * m * sizeof *nrm);
    plane_points(simp, nrm, m, 11);
    const double nz[3] = {0.0, 0.6, 0.8}, ex[3] = {1, 0, 0}, ey[3] = {0, 0.8, -0.6};
    unsigned long long seed = 5;
    for (size_t i = 0; i < m; i++) {
        double u = simp[3 * i], v = simp[3 * i + 1];
        float sg = flip_signs && rs_test_rand(&seed) < 0.5 ? -1.0f : 1.0f;
        for (int c = 0; c < 3; c++) {
            simp[3 * i + c] = 3.0 * (u * ex[c] + v * ey[c]);
            orig[3 * i + c] = simp[3 * i + c] + t * nz[c];
            nrm[3 * i + c] = sg * (float)nz[c];
        }
    }
    int rc;
    rs_eval_summary r = measure(orig, m, simp, with_normals ? nrm : NULL, m, 1, &rc);
    free(simp);
    free(orig);
    free(nrm);
    ASSERT_EQ(rc, 0);
    ASSERT_NEAR(r.delta_avg, t, 0.01 * t);
    ASSERT_NEAR(r.delta_max, t, 0.01 * t);
}

static void test_shifted_copy_distance_is_t(void)
{
    check_shift(0.004, 1, 0);
    check_shift(0.004, 0, 0);
    check_shift(0.004, 1, 1);   /* unoriented normals */
    check_shift(0.5, 1, 0);     /* far: t is ~10 times the spacing */
    check_shift(0.5, 0, 0);
}

/* A query 1e4 bandwidths away still projects onto the plane (the Gaussian weights would underflow). */
static void test_far_query(void)
{
    size_t m = 2000;
    double *simp = malloc(3 * m * sizeof *simp);
    plane_points(simp, NULL, m, 3);
    double q[6] = {0.5, 0.5, 250.0, 0.25, 0.75, -40.0}, d[2] = {0, 0};
    rs_points s = {simp, NULL, m};
    rs_eval *e = NULL;
    rs_ctx *ctx;
    ASSERT_EQ(rs_ctx_create(&ctx), 0);
    ASSERT_EQ(rs_eval_create(ctx, &e, &s, NULL), 0);
    ASSERT_EQ(rs_eval_distances(e, q, 2, d), 0);
    rs_eval_free(e);
    rs_ctx_free(ctx);
    free(simp);
    ASSERT_NEAR(d[0], 250.0, 1e-9);
    ASSERT_NEAR(d[1], 40.0, 1e-9);
}

static void test_stats_summary(void)
{
    const double xyz[9] = {0, 0, 0, 3, 0, 0, 0, 4, 12};
    const double d[3] = {0.1, 0.5, 0.3};
    rs_eval_stats st;
    memset(&st, 0, sizeof st);
    rs_eval_summary z = rs_eval_stats_summary(&st);
    ASSERT_EQ(z.count, 0);
    ASSERT_TRUE(z.delta_avg == 0 && z.delta_max == 0);
    rs_eval_stats_add(&st, xyz, d, 1);
    rs_eval_stats_add(&st, xyz + 3, d + 1, 2);
    rs_eval_summary r = rs_eval_stats_summary(&st);
    ASSERT_EQ(r.count, 3);
    ASSERT_NEAR(r.diagonal, 13.0, 1e-12);
    ASSERT_NEAR(r.delta_max, 0.5, 1e-15);
    ASSERT_NEAR(r.delta_avg, 0.3, 1e-15);
    ASSERT_NEAR(r.delta_max_norm, 0.5 / 13.0, 1e-15);
    ASSERT_NEAR(r.delta_avg_norm, 0.3 / 13.0, 1e-15);
}

static void test_bad_input(void)
{
    const double xyz[6] = {0, 0, 0, 1, 0, 0};
    rs_points s = {xyz, NULL, 2};
    rs_eval *e = NULL;
    rs_ctx *ctx;
    ASSERT_EQ(rs_ctx_create(&ctx), 0);
    ASSERT_EQ(rs_eval_create(ctx, &e, &s, NULL), RS_EPARAM);
    ASSERT_TRUE(e == NULL && strstr(rs_ctx_last_error(ctx), "3 points") != NULL);
    ASSERT_EQ(rs_eval_create(NULL, &e, &s, NULL), RS_EPARAM);
    double sq[12] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0};
    rs_points s4 = {sq, NULL, 4};
    rs_eval_opts o = rs_eval_opts_default();
    o.k = 1000;
    ASSERT_EQ(rs_eval_create(ctx, &e, &s4, &o), RS_EPARAM);
    ASSERT_TRUE(strstr(rs_ctx_last_error(ctx), "k must be") != NULL);
    o = rs_eval_opts_default();
    o.tolerance = 0;
    ASSERT_EQ(rs_eval_create(ctx, &e, &s4, &o), RS_EPARAM);
    ASSERT_TRUE(strstr(rs_ctx_last_error(ctx), "tolerance") != NULL);
    ASSERT_EQ(rs_eval_create(ctx, &e, &s4, NULL), 0);
    ASSERT_EQ(rs_eval_distances(e, NULL, 3, NULL), RS_EPARAM);
    ASSERT_TRUE(strstr(rs_ctx_last_error(ctx), "NULL") != NULL);   /* the evaluator keeps ctx */
    rs_eval_free(e);
    rs_eval_free(NULL);
    rs_ctx_free(ctx);
}

/* Workers split the queries only: 1 and 2 threads give identical distances. */
static void test_threads_identical(void)
{
    size_t n = 9000, m = 600;
    double *orig = malloc(3 * n * sizeof *orig), *simp = malloc(3 * m * sizeof *simp);
    sphere_points(orig, NULL, n, 2.0);
    sphere_points(simp, NULL, m, 2.0);
    int rc1, rc2;
    rs_eval_summary a = measure(orig, n, simp, NULL, m, 1, &rc1);
    rs_eval_summary b = measure(orig, n, simp, NULL, m, 2, &rc2);
    free(orig);
    free(simp);
    ASSERT_EQ(rc1, 0);
    ASSERT_EQ(rc2, 0);
    ASSERT_TRUE(a.delta_avg == b.delta_avg && a.delta_max == b.delta_max);
    ASSERT_TRUE(a.delta_avg > 0);
}


/* ---- reconstruction measure, coverage, centre-on-surface, curvature contrast (issue 10) --------- */
/* Plane measure of original against simplified (no normals used). */
static rs_eval_summary plane_measure(const double *orig, size_t n, const double *simp, size_t m, int *rc)
{
    rs_eval_summary none;
    memset(&none, 0, sizeof none);
    rs_points s = {simp, NULL, m};
    rs_eval *e = NULL;
    rs_ctx *ctx;
    if ((*rc = rs_ctx_create(&ctx)) < 0) return none;
    if ((*rc = rs_eval_create(ctx, &e, &s, NULL)) < 0) {
        rs_ctx_free(ctx);
        return none;
    }
    double *d = malloc(n * sizeof *d);
    rs_eval_stats st;
    memset(&st, 0, sizeof st);
    if ((*rc = rs_eval_plane_distances(e, orig, n, d)) == 0) rs_eval_stats_add(&st, orig, d, n);
    free(d);
    rs_eval_free(e);
    rs_ctx_free(ctx);
    return rs_eval_stats_summary(&st);
}

/* Points of a tilted plane against a sparse sampling of it: ~0; lifted by t off it: t. */
static void test_plane_measure(void)
{
    size_t n = 20000, m = 0;
    double *xyz = malloc(3 * n * sizeof *xyz), *sub = malloc(3 * n * sizeof *sub), *up = malloc(3 * n * sizeof *up);
    plane_points(xyz, NULL, n, 19);
    const double nz[3] = {0.0, 0.6, 0.8}, ey[3] = {0, 0.8, -0.6};
    for (size_t i = 0; i < n; i++) {
        double u = xyz[3 * i], v = xyz[3 * i + 1];
        for (int c = 0; c < 3; c++) {
            xyz[3 * i + c] = 2.0 * u * (c == 0) + 2.0 * v * ey[c];
            up[3 * i + c] = xyz[3 * i + c] + 0.01 * nz[c];
        }
    }
    for (size_t i = 0; i < n; i += 30, m++) memcpy(sub + 3 * m, xyz + 3 * i, 3 * sizeof *xyz);
    int rc;
    rs_eval_summary r = plane_measure(xyz, n, sub, m, &rc);
    ASSERT_EQ(rc, 0);
    ASSERT_EQ(r.count, n);
    ASSERT_TRUE(r.delta_max < 1e-12);
    r = plane_measure(up, n, sub, m, &rc);
    ASSERT_EQ(rc, 0);
    ASSERT_NEAR(r.delta_avg, 0.01, 1e-12);
    ASSERT_NEAR(r.delta_max, 0.01, 1e-12);
    /* On a sphere of radius 1 sampled with m points, the plane of the 8 nearest misses the surface by
     * about the sagitta of their spread, and halving the spacing divides it by about 4. */
    double *sph = malloc(3 * 20000 * sizeof *sph), *s1 = malloc(3 * 4000 * sizeof *s1);
    sphere_points(sph, NULL, 20000, 1.0);
    sphere_points(s1, NULL, 1000, 1.0);
    double e1 = plane_measure(sph, 20000, s1, 1000, &rc).delta_avg;
    sphere_points(s1, NULL, 4000, 1.0);
    double e2 = plane_measure(sph, 20000, s1, 4000, &rc).delta_avg;
    ASSERT_TRUE(e1 > 0 && e1 < 0.02);
    ASSERT_NEAR(e1 / e2, 4.0, 0.8);
    free(sph);
    free(s1);
    free(xyz);
    free(sub);
    free(up);
}

/* A splat at c with normal n, major direction u and semi-axes a, b. */
static rs_splat make_splat(const double c[3], const double n[3], const double u[3], double a, double b)
{
    rs_splat s;
    memset(&s, 0, sizeof s);
    for (int k = 0; k < 3; k++) s.center[k] = c[k], s.normal[k] = (float)n[k], s.major[k] = (float)u[k];
    s.axis_major = (float)a, s.axis_minor = (float)b, s.radius = (float)a;
    return s;
}

/* In-plane distance from (x, y) to the filled ellipse (a, b), by dense sampling of its boundary. */
static double ellipse_brute(double a, double b, double x, double y)
{
    if ((x / a) * (x / a) + (y / b) * (y / b) <= 1) return 0;
    double best = INFINITY;
    for (int i = 0; i < 200000; i++) {
        double t = 2 * PI * i / 200000.0, dx = x - a * cos(t), dy = y - b * sin(t);
        best = fmin(best, sqrt(dx * dx + dy * dy));
    }
    return best;
}

/* One disc in a rotated frame: known offsets along the normal, beyond the ends of the axes, inside,
 * and off the axes against a brute-force ellipse distance. */
static void test_disc_distance(void)
{
    const double c[3] = {1, 2, 3}, n[3] = {0, 0.6, 0.8}, u[3] = {1, 0, 0}, v[3] = {0, 0.8, -0.6};
    rs_splat s = make_splat(c, n, u, 2.0, 0.5);
    /* (x along u, y along v, z along n) -> expected distance */
    const double cases[][4] = {{0, 0, 0.5, 0.5}, {3, 0, 0, 1}, {-3, 0, 4, sqrt(17.0)}, {0, 2, 0, 1.5},
                               {1, 0.3, -0.25, 0.25}, {0, 0, 0, 0}};
    for (size_t k = 0; k < sizeof cases / sizeof cases[0]; k++) {
        double q[3];
        for (int d = 0; d < 3; d++) q[d] = c[d] + cases[k][0] * u[d] + cases[k][1] * v[d] + cases[k][2] * n[d];
        ASSERT_NEAR(rs_splat_disc_distance(&s, q), cases[k][3], 1e-6);
    }
    unsigned long long seed = 4;
    for (int k = 0; k < 50; k++) {
        double x = 6 * rs_test_rand(&seed) - 3, y = 3 * rs_test_rand(&seed) - 1.5, z = rs_test_rand(&seed) - 0.5, q[3];
        for (int d = 0; d < 3; d++) q[d] = c[d] + x * u[d] + y * v[d] + z * n[d];
        double g = ellipse_brute(2.0, 0.5, fabs(x), fabs(y));
        ASSERT_NEAR(rs_splat_disc_distance(&s, q), sqrt(g * g + z * z), 1e-7);
    }
}

/* rs_coverage_distances is the exact minimum over the splats, sizes spread over 3 orders of
 * magnitude (one huge stray among them), with 1 and 2 threads. */
static void test_coverage_exact(void)
{
    size_t m = 400, n = 3000;
    rs_splat *s = malloc(m * sizeof *s);
    unsigned long long seed = 8;
    for (size_t i = 0; i < m; i++) {
        double c[3] = {rs_test_rand(&seed), rs_test_rand(&seed), 0.1 * rs_test_rand(&seed)};
        double nn[3] = {0.2 * rs_test_gauss(&seed), 0.2 * rs_test_gauss(&seed), 1}, u[3] = {1, 0, 0};
        double l = sqrt(nn[0] * nn[0] + nn[1] * nn[1] + 1);
        for (int k = 0; k < 3; k++) nn[k] /= l;
        double a = 0.002 * pow(1000.0, rs_test_rand(&seed) * rs_test_rand(&seed));
        s[i] = make_splat(c, nn, u, i == 17 ? 3.0 : a, (i == 17 ? 3.0 : a) * (0.2 + 0.8 * rs_test_rand(&seed)));
    }
    double *q = malloc(3 * n * sizeof *q), *d1 = malloc(n * sizeof *d1), *d2 = malloc(n * sizeof *d2);
    for (size_t i = 0; i < 3 * n; i++) q[i] = 1.4 * rs_test_rand(&seed) - 0.2;
    rs_coverage *c1 = NULL, *c2 = NULL;
    rs_ctx *ctx;
    ASSERT_EQ(rs_ctx_create(&ctx), 0);
    ASSERT_EQ(rs_coverage_create(ctx, &c1, s, m, 1), 0);
    ASSERT_EQ(rs_coverage_create(ctx, &c2, s, m, 2), 0);
    ASSERT_EQ(rs_coverage_distances(c1, q, n, d1), 0);
    ASSERT_EQ(rs_coverage_distances(c2, q, n, d2), 0);
    for (size_t i = 0; i < n; i++) {
        double best = INFINITY;
        for (size_t j = 0; j < m; j++) best = fmin(best, rs_splat_disc_distance(&s[j], q + 3 * i));
        ASSERT_TRUE(d1[i] == best && d2[i] == best);
    }
    rs_coverage_free(c1);
    rs_coverage_free(c2);
    rs_coverage_free(NULL);
    ASSERT_EQ(rs_coverage_create(ctx, &c1, s, 0, 1), RS_EPARAM);
    ASSERT_TRUE(strstr(rs_ctx_last_error(ctx), "no splats") != NULL);
    ASSERT_EQ(rs_coverage_create(ctx, &c1, s, m, 0), RS_EPARAM);
    ASSERT_TRUE(strstr(rs_ctx_last_error(ctx), "threads") != NULL);
    ASSERT_EQ(rs_coverage_create(NULL, &c1, s, m, 1), RS_EPARAM);
    ASSERT_EQ(rs_coverage_create(ctx, &c1, s, m, 1), 0);
    ASSERT_EQ(rs_coverage_distances(c1, NULL, 3, d1), RS_EPARAM);
    ASSERT_TRUE(strstr(rs_ctx_last_error(ctx), "NULL") != NULL);   /* the index keeps ctx */
    rs_coverage_free(c1);
    rs_ctx_free(ctx);
    free(s);
    free(q);
    free(d1);
    free(d2);
}

/* Centre-on-surface on the plane z = 0 (grid, so the PCA plane is exact): a point lifted by h is at h. */
static void test_surface_distance(void)
{
    size_t side = 40, n = side * side;
    double *xyz = malloc(3 * n * sizeof *xyz);
    for (size_t i = 0; i < n; i++) xyz[3 * i] = (double)(i % side) / 39.0, xyz[3 * i + 1] = (double)(i / side) / 39.0, xyz[3 * i + 2] = 0;
    rs_points in = {xyz, NULL, n};
    rs_surface *sf = NULL;
    rs_ctx *ctx;
    ASSERT_EQ(rs_ctx_create(&ctx), 0);
    ASSERT_EQ(rs_surface_create(ctx, &sf, &in, 1), 0);
    const double q[9] = {0.5, 0.5, 0.3, 0.21, 0.77, -0.05, 0.9, 0.1, 0};
    double d[3];
    ASSERT_EQ(rs_surface_distances(sf, q, 3, d), 0);
    ASSERT_NEAR(d[0], 0.3, 1e-12);
    ASSERT_NEAR(d[1], 0.05, 1e-12);
    ASSERT_NEAR(d[2], 0.0, 1e-12);
    ASSERT_TRUE(rs_surface_variation(sf, 0) == 0);
    ASSERT_EQ(rs_surface_distances(sf, NULL, 3, d), RS_EPARAM);
    ASSERT_TRUE(strstr(rs_ctx_last_error(ctx), "NULL") != NULL);   /* s keeps ctx */
    /* 2 threads (a pool of 1 worker; 1600 points are two chunks) give the same variations */
    rs_surface *sf2 = NULL;
    ASSERT_EQ(rs_surface_create(ctx, &sf2, &in, 2), 0);
    double d2[3];
    ASSERT_EQ(rs_surface_distances(sf2, q, 3, d2), 0);
    ASSERT_TRUE(memcmp(d, d2, sizeof d) == 0);
    for (size_t i = 0; i < n; i++) ASSERT_TRUE(rs_surface_variation(sf, i) == rs_surface_variation(sf2, i));
    rs_surface_free(sf2);
    rs_surface_free(sf);
    rs_surface_free(NULL);
    rs_points few = {xyz, NULL, 15};
    ASSERT_EQ(rs_surface_create(ctx, &sf, &few, 1), RS_EPARAM);
    ASSERT_TRUE(strstr(rs_ctx_last_error(ctx), "16 points") != NULL);
    ASSERT_EQ(rs_surface_create(NULL, &sf, &in, 1), RS_EPARAM);
    rs_ctx_free(ctx);
    free(xyz);
}

/* S = 900 points of a flat grid (variation exactly 0) and, far from it, 100 points of a small sphere
 * (the top decile). Output: every sphere point, and every 4th grid point: the bottom decile (the first
 * 100 grid points by index, all tied at 0) gets 25 outputs, the top one 100: contrast 4. */
static void test_curvature_contrast(void)
{
    size_t n = 1000;
    double *xyz = malloc(3 * n * sizeof *xyz), *out = malloc(3 * n * sizeof *out);
    for (size_t i = 0; i < 900; i++) xyz[3 * i] = (double)(i % 30), xyz[3 * i + 1] = (double)(i / 30), xyz[3 * i + 2] = 0;
    sphere_points(xyz + 3 * 900, NULL, 100, 2.0);
    for (size_t i = 900; i < n; i++) xyz[3 * i] += 100;
    size_t m = 0;
    for (size_t i = 0; i < n; i++)
        if (i >= 900 || i % 4 == 0) memcpy(out + 3 * m++, xyz + 3 * i, 3 * sizeof *xyz);
    rs_points in = {xyz, NULL, n};
    rs_surface *sf = NULL;
    rs_ctx *ctx;
    ASSERT_EQ(rs_ctx_create(&ctx), 0);
    ASSERT_EQ(rs_surface_create(ctx, &sf, &in, 2), 0);
    rs_contrast c;
    ASSERT_EQ(rs_surface_contrast(sf, out, m, &c), 0);
    ASSERT_NEAR(c.rate_top, 1.0, 1e-15);
    ASSERT_NEAR(c.rate_bottom, 0.25, 1e-15);
    ASSERT_NEAR(c.contrast, 4.0, 1e-15);
    ASSERT_TRUE(c.variation_bottom == 0 && c.variation_top > 0.01);
    /* outputs on the grid alone: nothing in the top decile */
    ASSERT_EQ(rs_surface_contrast(sf, out, 225, &c), 0);
    ASSERT_TRUE(c.rate_top == 0 && c.contrast == 0);
    rs_surface_free(sf);
    rs_ctx_free(ctx);
    free(xyz);
    free(out);
}

/* The grid and sphere of test_curvature_contrast: grid point i (variation 0, ties by index) ranks i, so
 * lies in decile i / 100, the sphere in decile 9. Every 4th grid point with distance (decile + 1) and
 * every sphere point with distance 10: the per-decile means are 1..10, their mean 5.5 (the plain mean
 * is 2125 / 325); the grid points alone fill deciles 0..8: 5. */
static void test_surface_strata(void)
{
    size_t n = 1000;
    double *xyz = malloc(3 * n * sizeof *xyz), *out = malloc(3 * n * sizeof *out), dist[1000];
    for (size_t i = 0; i < 900; i++) xyz[3 * i] = (double)(i % 30), xyz[3 * i + 1] = (double)(i / 30), xyz[3 * i + 2] = 0;
    sphere_points(xyz + 3 * 900, NULL, 100, 2.0);
    for (size_t i = 900; i < n; i++) xyz[3 * i] += 100;
    size_t m = 0;
    for (size_t i = 0; i < n; i++)
        if (i >= 900 || i % 4 == 0) {
            memcpy(out + 3 * m, xyz + 3 * i, 3 * sizeof *xyz);
            dist[m++] = i >= 900 ? 10.0 : (double)(i / 100 + 1);
        }
    rs_points in = {xyz, NULL, n};
    rs_surface *sf = NULL;
    rs_ctx *ctx;
    ASSERT_EQ(rs_ctx_create(&ctx), 0);
    ASSERT_EQ(rs_surface_create(ctx, &sf, &in, 1), 0);
    double mean = -1;
    ASSERT_EQ(rs_surface_strata(sf, out, dist, m, &mean), 0);
    ASSERT_NEAR(mean, 5.5, 1e-12);
    ASSERT_EQ(rs_surface_strata(sf, out, dist, 225, &mean), 0);
    ASSERT_NEAR(mean, 5.0, 1e-12);
    ASSERT_EQ(rs_surface_strata(sf, out, dist, 0, &mean), 0);
    ASSERT_TRUE(mean == 0);
    ASSERT_EQ(rs_surface_strata(sf, out, NULL, m, &mean), RS_EPARAM);
    ASSERT_EQ(rs_surface_strata(NULL, out, dist, m, &mean), RS_EPARAM);
    rs_surface_free(sf);
    rs_ctx_free(ctx);
    free(xyz);
    free(out);
}

int main(int argc, char **argv)
{
    RUN_TEST(test_plane_subset_is_exact);
    RUN_TEST(test_sphere_error_is_quadratic);
    RUN_TEST(test_shifted_copy_distance_is_t);
    RUN_TEST(test_far_query);
    RUN_TEST(test_stats_summary);
    RUN_TEST(test_bad_input);
    RUN_TEST(test_threads_identical);
    RUN_TEST(test_plane_measure);
    RUN_TEST(test_disc_distance);
    RUN_TEST(test_coverage_exact);
    RUN_TEST(test_surface_distance);
    RUN_TEST(test_curvature_contrast);
    RUN_TEST(test_surface_strata);
    return rs_test_finish(argv[0]);
}
