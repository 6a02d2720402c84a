/* test_eval.c - the section 5.3 error measure on analytic cases: a plane against a subset of itself,
 * the O(h^2) error of a sampled sphere, a copy shifted along the normal, far queries, bad input. */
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

int main(int argc, char **argv)
{
    RUN_TEST(test_plane_subset_is_exact);
    RUN_TEST(test_sphere_error_is_quadratic);
    RUN_TEST(test_shifted_copy_distance_is_t);
    RUN_TEST(test_far_query);
    RUN_TEST(test_stats_summary);
    RUN_TEST(test_bad_input);
    RUN_TEST(test_threads_identical);
    return rs_test_finish(argv[0]);
}
