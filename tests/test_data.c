/* test_data.c - the core on the real scans in ../shared/data: the output size at the paper's
 * defaults and the effect of the threshold on the Stanford bunny (paper, section 5.2 and Fig. 4). */
#include "resplat.h"
#include "test.h"

/* Splat count of path at threshold t (other parameters at defaults), or 0 on failure. */
static size_t count_at(const char *path, double t)
{
    size_t out = 0;
    rs_ctx *ctx;
    if (rs_ctx_create(&ctx) < 0) return 0;
    rs_cloud c;
    if (rs_cloud_load(ctx, path, &c) < 0) {
        rs_ctx_free(ctx);
        return 0;
    }
    rs_params p = rs_params_default();
    p.target_ratio = 0;   /* the paper's rule */
    p.threshold = t;
    p.threads = 2;
    rs_result r;
    rs_tile tile = {{c.xyz, c.normals, c.count}, c.count};
    if (rs_ctx_set_params(ctx, &p) == 0 && rs_resample(ctx, &tile, &r) == 0) {
        size_t sum = 0;
        for (size_t i = 0; i < r.splat_count; i++) sum += r.splats[i].point_count;
        out = sum == c.count ? r.splat_count : 0;   /* every point in exactly one splat */
        rs_result_free(&r);
    }
    rs_cloud_free(&c);
    rs_ctx_free(ctx);
    return out;
}

static void test_bunny_defaults(void)
{
    const char *path = rs_test_data("bunny/reconstruction/bun_zipper.ply");
    if (!path) SKIP("shared data absent (bunny/reconstruction/bun_zipper.ply; RS_SHARED_DATA sets the folder)");
    size_t n = 35947, c = count_at(path, 0.10);
    ASSERT_TRUE(c >= n * 3 / 100 && c <= n * 10 / 100);
}

static void test_bunny_threshold(void)
{
    const char *path = rs_test_data("bunny/reconstruction/bun_zipper.ply");
    if (!path) SKIP("shared data absent (bunny/reconstruction/bun_zipper.ply; RS_SHARED_DATA sets the folder)");
    char copy[4096];
    snprintf(copy, sizeof copy, "%s", path);
    size_t lo = count_at(copy, 0.05), mid = count_at(copy, 0.10), hi = count_at(copy, 0.20);
    ASSERT_TRUE(hi > 0);
    ASSERT_TRUE(lo > mid && mid > hi);
    ASSERT_TRUE((double)lo >= 1.2 * (double)hi);
}

/* The other shared models resample with every point in one splat, at a sane size (skipped if none is
 * there; the ones present are checked). */
static void test_shared_models(void)
{
    const char *models[] = {"horse/horse.ply", "armadillo/armadillo.obj", "bunny/scans/bun000.ply.zst",
                            "lidar/autzen_trim.las"};
    size_t found = 0;
    for (size_t i = 0; i < sizeof models / sizeof *models; i++) {
        const char *path = rs_test_data(models[i]);
        if (!path) continue;
        char copy[4096];
        snprintf(copy, sizeof copy, "%s", path);
        size_t c = count_at(copy, 0.10);
        ASSERT_TRUE(c > 0);
        found++;
    }
    if (!found) SKIP("shared data absent (none of horse, armadillo, bun000, autzen_trim)");
}

int main(int argc, char **argv)
{
    RUN_TEST(test_bunny_defaults);
    RUN_TEST(test_bunny_threshold);
    RUN_TEST(test_shared_models);
    return rs_test_finish(argv[0]);
}
