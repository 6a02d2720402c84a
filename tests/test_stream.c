/* test_stream.c - the out-of-core engine: spill round trips, the tile grid, and whole streaming runs
 * (seams, determinism across -j and input paths, cancellation, budgets, bad input). */
#include <dirent.h>
#include <unistd.h>

#include "resplat_tools.h"
#include "shapes.h"
#include "stream/stream.h"
#include "test.h"

/* ---- helpers ----------------------------------------------------------------------------------- */
static char tmp_root[256];

/* A fresh directory for the test's files (removed by rm_tree at the end). */
static const char *test_dir(void)
{
    if (!tmp_root[0]) {
        const char *base = getenv("TMPDIR");
        snprintf(tmp_root, sizeof tmp_root, "%s/rs-test-stream-XXXXXX", base && *base ? base : "/tmp");
        if (!mkdtemp(tmp_root)) tmp_root[0] = 0;
    }
    return tmp_root;
}

static void rm_tree(const char *dir)
{
    DIR *d = opendir(dir);
    if (!d) return;
    struct dirent *e;
    char p[512];
    while ((e = readdir(d)))
        if (strcmp(e->d_name, ".") && strcmp(e->d_name, "..")) {
            snprintf(p, sizeof p, "%s/%s", dir, e->d_name);
            rm_tree(p);
            unlink(p);
        }
    closedir(d);
    rmdir(dir);
}

/* Entries in dir (0 if empty or missing). */
static int dir_entries(const char *dir)
{
    DIR *d = opendir(dir);
    if (!d) return 0;
    int n = 0;
    struct dirent *e;
    while ((e = readdir(d))) n += strcmp(e->d_name, ".") && strcmp(e->d_name, "..");
    closedir(d);
    return n;
}

static const char *path_in(const char *name)
{
    static char p[8][512];
    static int k;
    k = (k + 1) % 8;
    snprintf(p[k], sizeof p[k], "%s/%s", test_dir(), name);
    return p[k];
}

/* Write n points (normals may be NULL) as binary PLY. */
static int write_points(const char *path, const double *xyz, const float *nrm, size_t n)
{
    rs_writer *w = NULL;
    rs_ctx *ctx;
    if (rs_ctx_create(&ctx) < 0) return -1;
    int rc = rs_writer_open(ctx, &w, path, RS_FMT_PLY_BIN, RS_CONTENT_POINTS, n, NULL);
    if (rc == 0) {
        rs_writer_set_normals(w, nrm != NULL);
        if ((rc = rs_writer_points(w, xyz, nrm, n)) < 0) rs_writer_free(w);
        else rc = rs_writer_finish(w);
    }
    rs_ctx_free(ctx);
    return rc;
}

static uint64_t count_sum(const rs_splat *s, long n)
{
    uint64_t t = 0;
    for (long i = 0; i < n; i++) t += s[i].point_count;
    return t;
}

/* Whole-file equality. */
static int same_file(const char *a, const char *b)
{
    FILE *fa = fopen(a, "rb"), *fb = fopen(b, "rb");
    int same = fa && fb;
    while (same) {
        int ca = fgetc(fa), cb = fgetc(fb);
        if (ca != cb) same = 0;
        if (ca == EOF || cb == EOF) break;
    }
    if (fa) fclose(fa);
    if (fb) fclose(fb);
    return same;
}

static rs_ctx *make_ctx(unsigned threads)
{
    rs_params p = rs_params_default();
    p.target_ratio = 0;   /* the paper's rule: these tests were written for it (size control: test_refine.c) */
    p.threads = threads;
    rs_ctx *ctx = NULL;
    if (rs_ctx_create(&ctx) < 0) return NULL;
    if (rs_ctx_set_params(ctx, &p) == 0) return ctx;
    rs_ctx_free(ctx);
    return NULL;
}

/* Run in -> out with tile_points (0 = budget) and threads; diag may be NULL. */
static int run_stream(const char *in, const char *out, double tile_points, unsigned threads,
                      rs_stream_stats *st, rs__stream_diag *dg)
{
    rs_ctx *ctx = make_ctx(threads);
    if (!ctx) return -100;
    rs_stream_opts o = rs_stream_opts_default();
    o.tile_points = tile_points;
    o.tmp_dir = test_dir();
    int rc = rs__stream_run_diag(ctx, in, out, &o, st, dg);
    if (rc < 0 && getenv("RS_TEST_VERBOSE")) fprintf(stderr, "stream run: %s\n", rs_ctx_last_error(ctx));
    rs_ctx_free(ctx);
    return rc;
}

/* A wavy square sheet of n points: curvature everywhere, so splat sizes vary. */
static const char *wavy_cloud(size_t n, unsigned long long seed)
{
    static char made[512];
    const char *p = path_in("wavy.ply");
    if (strcmp(made, p) == 0) return p;
    double *xyz = shape_alloc(n);
    shape_wavy(xyz, n, 1.0, 0.05, 0.25, seed);
    int rc = write_points(p, xyz, NULL, n);
    free(xyz);
    if (rc == 0) snprintf(made, sizeof made, "%s", p);
    return rc == 0 ? p : NULL;
}

/* Distance from p to the nearest face of b that is shared with another tile. */
static double face_dist(const rs__box *b, const rs__box *bbox, const double p[3])
{
    double d = INFINITY;
    for (int a = 0; a < 3; a++) {
        if (b->lo[a] > bbox->lo[a]) d = fmin(d, p[a] - b->lo[a]);
        if (b->hi[a] < bbox->hi[a]) d = fmin(d, b->hi[a] - p[a]);
    }
    return d;
}

/* Distance from p to the nearest tile border (tile found by search: the boxes partition the bbox). */
static double border_dist(const rs__stream_diag *dg, const double p[3])
{
    double best = INFINITY;
    for (uint64_t t = 0; t < dg->tiles; t++) {
        const rs__box *b = &dg->boxes[t];
        int in = 1;
        for (int a = 0; a < 3; a++) in = in && p[a] >= b->lo[a] - 1e-12 && p[a] <= b->hi[a] + 1e-12;
        if (in) best = fmin(best, face_dist(b, &dg->bbox, p));
    }
    return best;
}

/* Splats per input point within delta of a tile border, over the same away from borders. */
static double band_density(const rs__stream_diag *dg, const double *xyz, size_t n, const rs_splat *s,
                           long ns, double delta)
{
    double pb = 0, pi = 0, sb = 0, si = 0;
    for (size_t i = 0; i < n; i++) *(border_dist(dg, &xyz[3 * i]) < delta ? &pb : &pi) += 1;
    for (long i = 0; i < ns; i++) *(border_dist(dg, s[i].center) < delta ? &sb : &si) += 1;
    return pb > 0 && pi > 0 && si > 0 ? (sb / pb) / (si / pi) : -1;
}

/* Mean geometric error of the splats against the points, over the bounding-box diagonal. */
static double mean_error(const double *xyz, size_t n, const rs_splat *s, long ns)
{
    double *c = malloc((size_t)ns * 3 * sizeof *c);
    float *nr = malloc((size_t)ns * 3 * sizeof *nr);
    for (long i = 0; i < ns; i++)
        for (int d = 0; d < 3; d++) c[3 * i + d] = s[i].center[d], nr[3 * i + d] = s[i].normal[d];
    rs_points sp = {c, nr, (size_t)ns};
    rs_eval_opts eo = rs_eval_opts_default();
    eo.threads = 2;
    rs_eval *e = NULL;
    double out = -1;
    double *dist = malloc(n * sizeof *dist);
    rs_ctx *ctx = NULL;
    if (rs_ctx_create(&ctx) == 0 && rs_eval_create(ctx, &e, &sp, &eo) == 0 && rs_eval_distances(e, xyz, n, dist) == 0) {
        rs_eval_stats st;
        memset(&st, 0, sizeof st);
        rs_eval_stats_add(&st, xyz, dist, n);
        out = rs_eval_stats_summary(&st).delta_avg_norm;
    }
    rs_eval_free(e);
    rs_ctx_free(ctx);
    free(dist);
    free(c);
    free(nr);
    return out;
}

/* ---- spill files ------------------------------------------------------------------------------ */
/* Chunks written with and without normals, at a fast and a normal level, read back bit for bit. */
static void test_spill_round_trip(void)
{
    for (int wn = 0; wn < 2; wn++) {
        rs__spill *sp = NULL;
        char err[256];
        ASSERT_EQ(rs__spill_open(&sp, NULL, test_dir(), "t.zst", wn ? -3 : 1, wn, err, sizeof err), 0);
        size_t n = 5000;
        double *xyz = malloc(n * 3 * sizeof *xyz), *back = malloc(n * 3 * sizeof *back);
        float *nrm = malloc(n * 3 * sizeof *nrm), *nback = malloc(n * 3 * sizeof *nback);
        unsigned long long seed = 5;
        for (size_t i = 0; i < 3 * n; i++) xyz[i] = 100 + rs_test_gauss(&seed), nrm[i] = (float)rs_test_rand(&seed);
        rs__coder c = {0};
        rs__chunk ch[3];
        ASSERT_EQ(rs__spill_write(sp, &c, xyz, nrm, n, &ch[0]), 0);
        ASSERT_EQ(rs__spill_write(sp, &c, xyz + 3, nrm + 3, 1, &ch[1]), 0);
        ASSERT_EQ(rs__spill_write(sp, &c, xyz, nrm, 0, &ch[2]), RS_EPARAM);
        ASSERT_EQ(ch[1].offset, ch[0].bytes);
        ASSERT_EQ(rs__spill_size(sp), ch[0].bytes + ch[1].bytes);
        ASSERT_EQ(rs__spill_read(sp, &c, &ch[0], back, nback), 0);
        ASSERT_TRUE(memcmp(back, xyz, n * 3 * sizeof *xyz) == 0);
        if (wn) ASSERT_TRUE(memcmp(nback, nrm, n * 3 * sizeof *nrm) == 0);
        for (size_t i = 0; !wn && i < 3 * n; i++) ASSERT_TRUE(nback[i] == 0);
        ASSERT_EQ(rs__spill_read(sp, &c, &ch[1], back, NULL), 0);
        ASSERT_TRUE(memcmp(back, xyz + 3, 3 * sizeof *xyz) == 0);
        rs__chunk bad = ch[0];
        bad.offset += 1;   /* not the start of a frame */
        ASSERT_TRUE(rs__spill_read(sp, &c, &bad, back, nback) < 0);
        bad = ch[0];
        bad.count = 4999;  /* frame size does not match */
        ASSERT_TRUE(rs__spill_read(sp, &c, &bad, back, nback) < 0);
        rs__coder_free(&c);
        rs__spill_close(sp);
        free(xyz), free(back), free(nrm), free(nback);
        ASSERT_EQ(dir_entries(test_dir()), 0);   /* unlinked at creation */
    }
}

/* Shuffled coordinates of a tile compress: the byte planes of nearby doubles are nearly constant. */
static void test_spill_compresses(void)
{
    rs__spill *sp = NULL;
    ASSERT_EQ(rs__spill_open(&sp, NULL, test_dir(), "c.zst", 1, 0, NULL, 0), 0);
    size_t n = 20000;
    double *xyz = malloc(n * 3 * sizeof *xyz);
    unsigned long long seed = 9;
    for (size_t i = 0; i < 3 * n; i++) xyz[i] = 1000.0 + rs_test_rand(&seed);
    rs__coder c = {0};
    rs__chunk ch;
    ASSERT_EQ(rs__spill_write(sp, &c, xyz, NULL, n, &ch), 0);
    ASSERT_TRUE(ch.bytes < n * 24 * 9 / 10);
    rs__coder_free(&c);
    rs__spill_close(sp);
    free(xyz);
}

static void test_spill_bad_dir(void)
{
    rs__spill *sp = NULL;
    char err[256] = "";
    ASSERT_EQ(rs__spill_open(&sp, NULL, "/nonexistent/dir", "x", 1, 0, err, sizeof err), RS_EIO);
    ASSERT_TRUE(strstr(err, "/nonexistent/dir") != NULL);
}

/* ---- sample and grid ------------------------------------------------------------------------- */
static void test_sample_deterministic(void)
{
    rs__sample a, b;
    ASSERT_EQ(rs__sample_init(&a, 1000), 0);
    ASSERT_EQ(rs__sample_init(&b, 1000), 0);
    size_t n = 100000;
    double *xyz = malloc(n * 3 * sizeof *xyz);
    for (size_t i = 0; i < 3 * n; i++) xyz[i] = (double)i;
    rs__sample_add(&a, xyz, n);
    for (size_t i = 0; i < n; i += 777) rs__sample_add(&b, xyz + 3 * i, RS_MIN((size_t)777, n - i));
    ASSERT_EQ(a.count, b.count);
    ASSERT_TRUE(memcmp(a.xyz, b.xyz, a.count * 3 * sizeof(double)) == 0);
    ASSERT_TRUE(a.count <= 1000 && a.count >= 250);   /* level chosen so the sample fills 1/4..1 */
    ASSERT_EQ(a.seen, n);
    rs__sample_free(&a);
    rs__sample_add(&b, xyz, 0);
    rs__sample_free(&b);
    ASSERT_EQ(rs__sample_init(&a, 1000), 0);
    rs__sample_add(&a, xyz, 999);
    ASSERT_EQ(a.count, 999);   /* below the cap: every point */
    rs__sample_free(&a);
    free(xyz);
}

/* A dense statue beside a sparse room: every tile holds about tile_points or fewer, boxes partition
 * the bounding box, locate agrees with the boxes, near is symmetric. */
static void test_grid_adaptive(void)
{
    size_t n = 60000, dense = 40000;
    double *xyz = malloc(n * 3 * sizeof *xyz);
    unsigned long long seed = 3;
    for (size_t i = 0; i < n; i++)
        for (int d = 0; d < 3; d++)
            xyz[3 * i + d] = i < dense ? 5.0 + 0.01 * rs_test_rand(&seed) : 10.0 * rs_test_rand(&seed);
    rs__box bb = rs__box_empty();
    rs__box_add(&bb, xyz, n);
    double *copy = malloc(n * 3 * sizeof *copy);
    memcpy(copy, xyz, n * 3 * sizeof *copy);
    rs__grid g;
    ASSERT_EQ(rs__grid_build(&g, &bb, copy, n, 1.0, 2000, NULL), 0);
    ASSERT_TRUE(g.tile_count >= 30);
    size_t *cnt = calloc(g.tile_count, sizeof *cnt);
    for (size_t i = 0; i < n; i++) {
        uint32_t t = rs__grid_locate(&g, &xyz[3 * i]);
        ASSERT_TRUE(t < g.tile_count);
        ASSERT_TRUE(rs__box_dist(rs__grid_box(&g, t), &xyz[3 * i]) == 0);
        cnt[t]++;
    }
    double vol = 0;
    for (size_t t = 0; t < g.tile_count; t++) {
        ASSERT_TRUE(cnt[t] <= 2000);
        const rs__box *b = rs__grid_box(&g, (uint32_t)t);
        vol += (b->hi[0] - b->lo[0]) * (b->hi[1] - b->lo[1]) * (b->hi[2] - b->lo[2]);
        uint32_t *nb = NULL;
        size_t nn = 0;
        ASSERT_EQ(rs__grid_near(&g, b, 0.1, (uint32_t)t, &nb, &nn), 0);
        for (size_t k = 0; k < nn; k++) {
            ASSERT_TRUE(nb[k] != t && (k == 0 || nb[k] > nb[k - 1]));
            ASSERT_TRUE(rs__box_gap(b, rs__grid_box(&g, nb[k])) <= 0.1);
        }
        free(nb);
    }
    double bvol = (bb.hi[0] - bb.lo[0]) * (bb.hi[1] - bb.lo[1]) * (bb.hi[2] - bb.lo[2]);
    ASSERT_NEAR(vol, bvol, 1e-9 * bvol);
    free(cnt);
    rs__grid_free(&g);
    free(copy);
    free(xyz);
}

/* Identical points cannot be separated: one tile, no endless splitting. */
/* With a first point, its tile is tile 0, and every later tile touches one numbered before it (the
 * orientation vote needs a committed neighbour); the partition itself is the one without it. */
static void test_grid_first_tile(void)
{
    size_t n = 20000;
    double *xyz = malloc(n * 3 * sizeof *xyz), *c1 = malloc(n * 3 * sizeof *c1), *c2 = malloc(n * 3 * sizeof *c2);
    unsigned long long seed = 5;
    for (size_t i = 0; i < 3 * n; i++) xyz[i] = rs_test_rand(&seed);
    memcpy(c1, xyz, n * 3 * sizeof *c1);
    memcpy(c2, xyz, n * 3 * sizeof *c2);
    rs__box bb = rs__box_empty();
    rs__box_add(&bb, xyz, n);
    double first[3] = {0.9, 0.8, 0.7};   /* deep in the high corner: every split sends it right */
    rs__grid g, h;
    ASSERT_EQ(rs__grid_build(&g, &bb, c1, n, 1.0, 300, first), 0);
    ASSERT_EQ(rs__grid_build(&h, &bb, c2, n, 1.0, 300, NULL), 0);
    ASSERT_TRUE(g.tile_count >= 64 && g.tile_count == h.tile_count);
    ASSERT_EQ(rs__grid_locate(&g, first), 0);
    ASSERT_TRUE(rs__grid_locate(&h, first) != 0);
    for (size_t i = 0; i < n; i++)   /* the same boxes, numbered differently */
        for (int d = 0; d < 3; d++) {
            ASSERT_TRUE(rs__grid_box(&g, rs__grid_locate(&g, &xyz[3 * i]))->lo[d] ==
                        rs__grid_box(&h, rs__grid_locate(&h, &xyz[3 * i]))->lo[d]);
        }
    for (const rs__grid *x = &g; x; x = x == &g ? &h : NULL)
        for (uint32_t t = 1; t < x->tile_count; t++) {
            uint32_t *nb = NULL;
            size_t nn = 0;
            ASSERT_EQ(rs__grid_near(x, rs__grid_box(x, t), 0.0, t, &nb, &nn), 0);
            ASSERT_TRUE(nn > 0 && nb[0] < t);
            for (size_t k = 1; k < nn; k++) ASSERT_TRUE(nb[k] > nb[k - 1]);   /* ascending, as documented */
            free(nb);
        }
    rs__grid_free(&g);
    rs__grid_free(&h);
    free(xyz), free(c1), free(c2);
}

static void test_grid_degenerate(void)
{
    double xyz[3 * 100];
    for (int i = 0; i < 300; i++) xyz[i] = 1.0;
    rs__box bb = rs__box_empty();
    rs__box_add(&bb, xyz, 100);
    rs__grid g;
    ASSERT_EQ(rs__grid_build(&g, &bb, xyz, 100, 1.0, 10, NULL), 0);
    ASSERT_EQ(g.tile_count, 1);
    rs__grid_free(&g);
}

static void test_box_geometry(void)
{
    rs__box a = {{0, 0, 0}, {1, 1, 1}}, b = {{2, 0, 0}, {3, 1, 1}}, c = {{1, 1, 1}, {2, 2, 2}};
    double p[3] = {1.5, 2, 0.5}, q[3] = {0.5, 0.5, 0.5};
    ASSERT_NEAR(rs__box_gap(&a, &b), 1.0, 1e-15);
    ASSERT_NEAR(rs__box_gap(&a, &c), 0.0, 1e-15);
    ASSERT_NEAR(rs__box_dist(&a, p), sqrt(0.25 + 1.0), 1e-15);
    ASSERT_NEAR(rs__box_dist(&a, q), 0.0, 0);
    rs_params pr = rs_params_default();
    ASSERT_TRUE(rs__halo_width(1.0, &pr) >= 2.0);   /* covers the normals of the kNN neighbours */
    ASSERT_NEAR(rs__halo_width(1.0, &pr), 1.25 * (1 + 2 * sqrt(30.0 / 16.0)), 1e-12);
}

/* A region's bound holds every radius rs__rmap_get gives a point of it (clamped into the map), and
 * flags the empty cells: the halo read skips neighbours by it. It is local (below the map's largest
 * for regions away from that cell), else the skipping would never skip. */
static void test_rmap_region_max(void)
{
    rs__box box = {{0, 0, 0}, {1, 2, 0.5}};
    rs__rmap m;
    ASSERT_EQ(rs__rmap_init(&m, &box, 8), 0);
    uint64_t z = 42;
    for (int i = 0; i < 150; i++) {   /* about half the cells hold a radius */
        double p[3];
        for (int d = 0; d < 3; d++) p[d] = box.lo[d] + (box.hi[d] - box.lo[d]) * ((double)((z = z * 6364136223846793005ull + 1) >> 11) / 9007199254740992.0);
        rs__rmap_add(&m, p, (float)(0.01 + p[0] * p[1] + 0.1 * p[2]));
    }
    int local = 0, empties = 0;
    for (int r = 0; r < 400; r++) {
        rs__box g;
        for (int d = 0; d < 3; d++) {   /* regions partly outside the map too */
            double a = -0.3 + 1.6 * (box.hi[d] - box.lo[d]) * ((double)((z = z * 6364136223846793005ull + 1) >> 11) / 9007199254740992.0);
            double w = 0.2 * (box.hi[d] - box.lo[d]) * ((double)((z = z * 6364136223846793005ull + 1) >> 11) / 9007199254740992.0);
            g.lo[d] = a, g.hi[d] = a + w;
        }
        int empty = 0;
        double bound = rs__rmap_region_max(&m, &g, &empty);
        ASSERT_TRUE(bound <= rs__rmap_max(&m));
        local += bound < rs__rmap_max(&m);
        empties += empty;
        for (int i = 0; i < 50; i++) {
            double p[3];
            for (int d = 0; d < 3; d++) p[d] = g.lo[d] + (g.hi[d] - g.lo[d]) * ((double)((z = z * 6364136223846793005ull + 1) >> 11) / 9007199254740992.0);
            double v = rs__rmap_get(&m, p);
            ASSERT_TRUE(v <= bound);
            ASSERT_TRUE(v > 0 || empty);
        }
    }
    ASSERT_TRUE(local > 100 && empties > 0 && empties < 400);
    rs__rmap_free(&m);
}

/* ---- whole runs ------------------------------------------------------------------------------ */
/* Every input point ends in exactly one splat, with one tile and with many; the fits stay in the halo. */
static void test_counts_sum(void)
{
    const char *in = wavy_cloud(100000, 7);
    ASSERT_TRUE(in != NULL);
    double tps[2] = {200000, 800};
    for (int k = 0; k < 2; k++) {
        rs_stream_stats st;
        rs__stream_diag dg;
        ASSERT_EQ(run_stream(in, path_in("sum.ply"), tps[k], 1, &st, &dg), 0);
        rs_splat *s = NULL;
        long n = rs_test_read_splats(path_in("sum.ply"), &s);
        ASSERT_EQ(n, (long)st.splats_out);
        ASSERT_EQ(count_sum(s, n), 100000);
        ASSERT_EQ(st.points_in, 100000);
        ASSERT_EQ(dg.reach_violations, 0);
        ASSERT_TRUE(dg.max_tile_points <= tps[k]);
        if (k == 1) ASSERT_TRUE(st.tiles >= 64 && dg.border_clusters > 0 && dg.merged_clusters > 0);
        /* bands and pending clusters went to the tile file and came back */
        if (k == 1) ASSERT_TRUE(dg.parked_bands > 0 && dg.parked_clusters > 0);
        /* halos over their plan taken narrower (stream_tile.c, halo_read) */
        if (k == 1) ASSERT_TRUE(dg.halo_narrowed > 0);
        free(s);
        free(dg.boxes);
    }
}

/* Seams are invisible: one tile against 64 tiles. */
static void test_seams(void)
{
    size_t n = 100000;
    const char *in = wavy_cloud(n, 7);
    ASSERT_TRUE(in != NULL);
    rs_stream_stats s1, s2;
    rs__stream_diag d1, d2;
    ASSERT_EQ(run_stream(in, path_in("one.ply"), 200000, 2, &s1, &d1), 0);
    ASSERT_EQ(run_stream(in, path_in("many.ply"), 3000, 2, &s2, &d2), 0);
    ASSERT_EQ(s1.tiles, 1);
    ASSERT_TRUE(s2.tiles >= 64);
    rs_splat *a = NULL, *b = NULL;
    long na = rs_test_read_splats(path_in("one.ply"), &a), nb = rs_test_read_splats(path_in("many.ply"), &b);
    ASSERT_TRUE(na > 1000 && nb > 1000);
    ASSERT_TRUE(fabs((double)nb - (double)na) <= 0.02 * (double)na);
    double *xyz = shape_alloc(n);
    shape_wavy(xyz, n, 1.0, 0.05, 0.25, 7);
    double e1 = mean_error(xyz, n, a, na), e2 = mean_error(xyz, n, b, nb);
    ASSERT_TRUE(e1 > 0 && e2 > 0);
    ASSERT_TRUE(fabs(e2 - e1) <= 0.05 * e1);
    /* Band of one splat diameter on each side of every tile border, against the rest. */
    double rsum = 0;
    for (long i = 0; i < na; i++) rsum += a[i].radius;
    double ratio = band_density(&d2, xyz, n, b, nb, 2 * rsum / (double)na);
    ASSERT_TRUE(ratio > 0.9 && ratio < 1.1);
    free(xyz), free(a), free(b), free(d1.boxes), free(d2.boxes);
}

/* -j1 and -j2 (tiles finishing in any order) give the same bytes; so does a second run. */
static void test_threads_identical(void)
{
    const char *in = wavy_cloud(100000, 7);
    ASSERT_TRUE(in != NULL);
    ASSERT_EQ(run_stream(in, path_in("j1.ply"), 1500, 1, NULL, NULL), 0);
    ASSERT_EQ(run_stream(in, path_in("j2.ply"), 1500, 2, NULL, NULL), 0);
    ASSERT_EQ(run_stream(in, path_in("j3.ply"), 1500, 3, NULL, NULL), 0);
    ASSERT_TRUE(same_file(path_in("j1.ply"), path_in("j2.ply")));
    ASSERT_TRUE(same_file(path_in("j1.ply"), path_in("j3.ply")));
}

/* in -> out in tiles of tile_points, two threads, with the paper's rule (sized 0) or the default
 * size control (5%). */
static int run_sized(const char *in, const char *out, double tile_points, int sized, rs_stream_stats *st)
{
    rs_ctx *ctx = make_ctx(2);
    rs_params p = rs_params_default();
    p.threads = 2;
    if (!ctx || (sized && rs_ctx_set_params(ctx, &p) < 0)) return -100;
    rs_stream_opts o = rs_stream_opts_default();
    o.tile_points = tile_points;
    o.tmp_dir = test_dir();
    int rc = rs__stream_run_diag(ctx, in, out, &o, st, NULL);
    rs_ctx_free(ctx);
    return rc;
}

/* Splats of a[0..n) whose centre lies within r of the z axis. */
static long splats_near_axis(const rs_splat *a, long n, double r)
{
    long c = 0;
    for (long i = 0; i < n; i++) c += hypot(a[i].center[0], a[i].center[1]) < r;
    return c;
}

/* Under the size control a tile places more splats where the surface bends; the commit's re-split of
 * the clusters at tile borders must follow the same weights. A flat square [-1, 1]^2 with a narrow
 * Gaussian bump (height 0.15, width 0.2) at its centre, 60,000 points, 1 tile against 64 or more:
 * same count within 1%, and the splats on the bump (within 0.15 of its axis) within 5% of the one-tile
 * run's (re-split by point count, the tiled run had 16% fewer there). */
static void test_seams_sized(void)
{
    enum { N = 60000 };
    double *xyz = shape_alloc(N);
    unsigned long long seed = 3;
    for (size_t i = 0; i < N; i++) {
        double x = 2 * rs_test_rand(&seed) - 1, y = 2 * rs_test_rand(&seed) - 1;
        xyz[3 * i] = x, xyz[3 * i + 1] = y, xyz[3 * i + 2] = 0.15 * exp(-(x * x + y * y) / 0.04);
    }
    ASSERT_EQ(write_points(path_in("bump.ply"), xyz, NULL, N), 0);
    free(xyz);
    rs_stream_stats s1, s2;
    ASSERT_EQ(run_sized(path_in("bump.ply"), path_in("bump1.ply"), 200000, 1, &s1), 0);
    ASSERT_EQ(run_sized(path_in("bump.ply"), path_in("bump64.ply"), 1000, 1, &s2), 0);
    ASSERT_EQ(s1.tiles, 1);
    ASSERT_TRUE(s2.tiles >= 64);
    rs_splat *a = NULL, *b = NULL;
    long na = rs_test_read_splats(path_in("bump1.ply"), &a), nb = rs_test_read_splats(path_in("bump64.ply"), &b);
    ASSERT_TRUE(na > 2900 && na < 3100);
    ASSERT_TRUE(fabs((double)nb - (double)na) <= 0.01 * (double)na);
    long ca = splats_near_axis(a, na, 0.15), cb = splats_near_axis(b, nb, 0.15);
    if (getenv("RS_TEST_VERBOSE")) fprintf(stderr, "bump: %ld / %ld splats, %ld / %ld on the bump, %zu tiles\n", na, nb, ca, cb, (size_t)s2.tiles);
    ASSERT_TRUE(ca > 300);
    ASSERT_TRUE(fabs((double)cb - (double)ca) <= 0.05 * (double)ca);
    free(a), free(b);
}

/* How many of the n splats b[i] equal a[i] moved by T in every field but the centre (bit for bit);
 * *worst: the largest relative difference of a centre from a[i]'s plus T. */
static long moved_splats(const rs_splat *a, const rs_splat *b, long n, const double T[3], double *worst)
{
    long same = 0;
    for (long i = 0; i < n; i++) {
        rs_splat x = a[i], y = b[i];
        for (int d = 0; d < 3; d++) {
            *worst = RS_MAX(*worst, fabs(y.center[d] - (x.center[d] + T[d])) / fabs(y.center[d]));
            x.center[d] = y.center[d] = 0;
        }
        same += memcmp(&x, &y, sizeof x) == 0;
    }
    return same;
}

/* A cloud moved by T = (500000, 5000000, 100), whose coordinates (multiples of 2^-24) stay exact
 * there, gives the same splats moved by T in a run of many tiles, with the paper's rule and with size
 * control: the partition grid and the border re-splits and refits work relative to the grid's origin
 * (rs__grid_origin), the tiles relative to theirs (pipeline.c), and both move by T with the cloud.
 * Same count, every field but the centre bit for bit, centres within the rounding of c + T (the 1e-9
 * of the coordinates asked for is far looser). Before, about 30% of the splats differed (in 1e-4 of
 * their normals, 1% of their curvatures) and some clusters took other points. */
static void test_translation_tiles(void)
{
    enum { N = 30000 };
    const double T[3] = {500000, 5000000, 100};
    double *xyz = shape_alloc(N), *moved = shape_alloc(N);
    shape_wavy(xyz, N, 1.0, 0.05, 0.25, 5);
    for (size_t i = 0; i < 3 * (size_t)N; i++) {
        xyz[i] = ldexp(nearbyint(ldexp(xyz[i], 24)), -24);
        moved[i] = xyz[i] + T[i % 3];
    }
    ASSERT_EQ(write_points(path_in("here.ply"), xyz, NULL, N), 0);
    ASSERT_EQ(write_points(path_in("there.ply"), moved, NULL, N), 0);
    for (int sized = 0; sized < 2; sized++) {
        rs_stream_stats sa, sb;
        ASSERT_EQ(run_sized(path_in("here.ply"), path_in("here_s.ply"), 1000, sized, &sa), 0);
        ASSERT_EQ(run_sized(path_in("there.ply"), path_in("there_s.ply"), 1000, sized, &sb), 0);
        ASSERT_TRUE(sa.tiles >= 16);
        ASSERT_EQ(sa.tiles, sb.tiles);
        rs_splat *a = NULL, *b = NULL;
        long na = rs_test_read_splats(path_in("here_s.ply"), &a), nb = rs_test_read_splats(path_in("there_s.ply"), &b);
        ASSERT_TRUE(na > 100);
        ASSERT_EQ(na, nb);
        double worst = 0;
        long same = moved_splats(a, b, RS_MIN(na, nb), T, &worst);
        free(a), free(b);
        ASSERT_EQ(same, na);
        ASSERT_TRUE(worst <= 1e-15);
    }
    free(xyz), free(moved);
}

/* Issue 12's plane: 1 m sampled every 5 mm (201 x 201 points) at the origin and at UTM coordinates
 * (500000, 5000000, 100). Built as i * 0.005 + 5e6 the lattice is rounded to the 2^-30 m steps of
 * doubles near 5e6, a different input from the one at 0 in its last bits (the two once gave 1981 and
 * 1973 splats). Here both are the same input: coordinates rounded to multiples of 2^-20 m (0.95 um:
 * the spacing stays 5 mm within 0.5 um, and x + T is exact up to 2^33 m), so the run at UTM is the
 * run at 0 moved: the same count and fields, centres within the rounding of c + T; in one tile and
 * in many. */
static void test_translation_utm_plane(void)
{
    enum { SIDE = 201, N = SIDE * SIDE };
    const double T[3] = {500000, 5000000, 100};
    double *xyz = shape_alloc(N), *moved = shape_alloc(N);
    for (size_t i = 0; i < SIDE; i++)
        for (size_t j = 0; j < SIDE; j++) {
            double *p = &xyz[3 * (i * SIDE + j)];
            p[0] = ldexp(nearbyint(ldexp(0.005 * (double)i, 20)), -20);
            p[1] = ldexp(nearbyint(ldexp(0.005 * (double)j, 20)), -20);
            p[2] = 0;
        }
    for (size_t i = 0; i < 3 * (size_t)N; i++) moved[i] = xyz[i] + T[i % 3];
    ASSERT_EQ(write_points(path_in("plane0.ply"), xyz, NULL, N), 0);
    ASSERT_EQ(write_points(path_in("plane_utm.ply"), moved, NULL, N), 0);
    const double tilings[2] = {0, 4000};   /* the budget's (one tile), and about 10 tiles */
    for (int k = 0; k < 4; k++) {          /* the paper's rule (before: 2062 and 2058 splats in tiles), 5% */
        rs_stream_stats sa, sb;
        ASSERT_EQ(run_sized(path_in("plane0.ply"), path_in("plane0_s.ply"), tilings[k % 2], k / 2, &sa), 0);
        ASSERT_EQ(run_sized(path_in("plane_utm.ply"), path_in("plane_utm_s.ply"), tilings[k % 2], k / 2, &sb), 0);
        ASSERT_TRUE(k % 2 == 0 ? sa.tiles == 1 : sa.tiles >= 8);
        rs_splat *a = NULL, *b = NULL;
        long na = rs_test_read_splats(path_in("plane0_s.ply"), &a), nb = rs_test_read_splats(path_in("plane_utm_s.ply"), &b);
        ASSERT_TRUE(na > 1000);
        ASSERT_EQ(na, nb);
        double worst = 0;
        long same = moved_splats(a, b, RS_MIN(na, nb), T, &worst);
        free(a), free(b);
        ASSERT_EQ(same, na);
        ASSERT_TRUE(worst <= 1e-9);
    }
    free(xyz), free(moved);
}

/* Input normals are carried through the spill and used. */
static void test_with_normals(void)
{
    size_t n = 30000;
    double *xyz = shape_alloc(n);
    float *nrm = malloc(n * 3 * sizeof *nrm);
    double c[3] = {0, 0, 0};
    shape_sphere(xyz, n, 1.0, c, 11);
    for (size_t i = 0; i < 3 * n; i++) nrm[i] = (float)xyz[i];
    ASSERT_EQ(write_points(path_in("nsphere.ply"), xyz, nrm, n), 0);
    rs_stream_stats st;
    ASSERT_EQ(run_stream(path_in("nsphere.ply"), path_in("nout.ply"), 1000, 2, &st, NULL), 0);
    rs_splat *s = NULL;
    long ns = rs_test_read_splats(path_in("nout.ply"), &s);
    ASSERT_EQ(count_sum(s, ns), n);
    for (long i = 0; i < ns; i++) {   /* outward like the given normals, in every tile */
        const double *p = s[i].center;
        ASSERT_TRUE(p[0] * s[i].normal[0] + p[1] * s[i].normal[1] + p[2] * s[i].normal[2] > 0.5);
    }
    free(s), free(xyz), free(nrm);
}

/* Without input normals every tile orients its own; the engine turns whole tiles over so that all
 * splats of a closed surface face the same way as the tile holding the point of largest x, whose
 * normal there points to +x: outwards, as in one tile. */
static void test_orientation_consistent(void)
{
    size_t n = 40000;
    double *xyz = shape_alloc(n);
    double c[3] = {1, 2, 3};
    shape_sphere(xyz, n, 1.0, c, 21);
    ASSERT_EQ(write_points(path_in("sphere.ply"), xyz, NULL, n), 0);
    rs_stream_stats st;
    ASSERT_EQ(run_stream(path_in("sphere.ply"), path_in("sout.ply"), 700, 2, &st, NULL), 0);
    ASSERT_TRUE(st.tiles >= 32);
    rs_splat *s = NULL;
    long ns = rs_test_read_splats(path_in("sout.ply"), &s), out = 0;
    for (long i = 0; i < ns; i++) {
        double d = 0;
        for (int a = 0; a < 3; a++) d += (s[i].center[a] - c[a]) * s[i].normal[a];
        out += d > 0;
    }
    ASSERT_TRUE(ns > 0 && out == ns);
    free(s), free(xyz);
}

typedef struct cancel_state {
    volatile int flag;
    uint64_t calls;
} cancel_state;

static void cancel_after_tile(void *user, uint64_t points, uint64_t done, uint64_t total)
{
    cancel_state *c = user;
    c->calls++;
    (void)points;
    if (total && done >= 2) c->flag = 1;
}

/* Cancelled in the middle: RS_EINTERRUPTED, no output, no temporary file left. */
static void test_cancel(void)
{
    const char *in = wavy_cloud(100000, 7);
    ASSERT_TRUE(in != NULL);
    int before = dir_entries(test_dir());
    rs_ctx *ctx = make_ctx(1);
    cancel_state cs = {0, 0};
    rs_stream_opts o = rs_stream_opts_default();
    o.tile_points = 1500;
    o.tmp_dir = test_dir();
    o.cancel = &cs.flag;
    o.progress = cancel_after_tile;
    o.progress_user = &cs;
    const char *out = path_in("cancelled.ply");
    ASSERT_EQ(rs_stream_run(ctx, in, out, &o, NULL), RS_EINTERRUPTED);
    ASSERT_TRUE(strstr(rs_ctx_last_error(ctx), "interrupt") != NULL);
    ASSERT_TRUE(cs.calls > 0);
    ASSERT_TRUE(access(out, F_OK) != 0);
    ASSERT_EQ(dir_entries(test_dir()), before);
    rs_ctx_free(ctx);
}

/* Budgets: too small, tiles too big for it; bad options; bad input leaves nothing behind. */
static void test_bad_options(void)
{
    const char *in = wavy_cloud(100000, 7);
    ASSERT_TRUE(in != NULL);
    rs_ctx *ctx = make_ctx(2);
    rs_stream_opts o = rs_stream_opts_default();
    o.tmp_dir = test_dir();
    int before = dir_entries(test_dir());
    const char *out = path_in("bad.ply");
    o.memory_bytes = rs_estimate_memory(ctx) - 1;
    ASSERT_EQ(rs_stream_run(ctx, in, out, &o, NULL), RS_EBUDGET);
    ASSERT_TRUE(strstr(rs_ctx_last_error(ctx), "budget") != NULL);
    o.memory_bytes = rs_estimate_memory(ctx);
    o.tile_points = 1e9;
    ASSERT_EQ(rs_stream_run(ctx, in, out, &o, NULL), RS_EBUDGET);
    o = rs_stream_opts_default();
    o.tmp_dir = test_dir();
    o.zstd_level = 99;
    ASSERT_EQ(rs_stream_run(ctx, in, out, &o, NULL), RS_EPARAM);
    o.zstd_level = 1;
    o.tile_points = 10;
    ASSERT_EQ(rs_stream_run(ctx, in, out, &o, NULL), RS_EPARAM);
    o.tile_points = 0;
    ASSERT_TRUE(rs_stream_run(ctx, path_in("missing.ply"), out, &o, NULL) < 0);
    ASSERT_TRUE(strstr(rs_ctx_last_error(ctx), "missing.ply") != NULL);
    o.tmp_dir = "/nonexistent/dir";
    ASSERT_EQ(rs_stream_run(ctx, in, out, &o, NULL), RS_EIO);
    ASSERT_TRUE(strstr(rs_ctx_last_error(ctx), "/nonexistent/dir") != NULL);
    ASSERT_EQ(rs_stream_run(ctx, in, NULL, &o, NULL), RS_EPARAM);
    ASSERT_TRUE(access(out, F_OK) != 0);
    ASSERT_EQ(dir_entries(test_dir()), before);
    ASSERT_EQ(rs_estimate_memory(ctx), rs_estimate_memory(NULL));   /* the tiling ignores -j */
    rs_ctx_free(ctx);
}

/* An empty or a truncated cloud: an error naming the file, and no output. */
static void test_empty_and_truncated(void)
{
    FILE *f = fopen(path_in("empty.xyz"), "w");
    ASSERT_TRUE(f != NULL);
    fputs("# nothing\n", f);
    fclose(f);
    ASSERT_TRUE(run_stream(path_in("empty.xyz"), path_in("empty.ply"), 0, 1, NULL, NULL) < 0);
    ASSERT_TRUE(access(path_in("empty.ply"), F_OK) != 0);
    const char *in = wavy_cloud(100000, 7);
    ASSERT_TRUE(in != NULL);
    FILE *src = fopen(in, "rb"), *dst = fopen(path_in("trunc.ply"), "wb");
    char buf[4096];
    size_t got, total = 0;
    while ((got = fread(buf, 1, sizeof buf, src)) > 0 && total < 1000000) fwrite(buf, 1, got, dst), total += got;
    fclose(src);
    fclose(dst);
    unlink(path_in("trunc_out.ply"));
    ASSERT_TRUE(run_stream(path_in("trunc.ply"), path_in("trunc_out.ply"), 0, 1, NULL, NULL) < 0);
    ASSERT_TRUE(access(path_in("trunc_out.ply"), F_OK) != 0);
}

int main(int argc, char **argv)
{
    RUN_TEST(test_spill_round_trip);
    RUN_TEST(test_spill_compresses);
    RUN_TEST(test_spill_bad_dir);
    RUN_TEST(test_sample_deterministic);
    RUN_TEST(test_grid_adaptive);
    RUN_TEST(test_grid_first_tile);
    RUN_TEST(test_grid_degenerate);
    RUN_TEST(test_box_geometry);
    RUN_TEST(test_rmap_region_max);
    RUN_TEST(test_counts_sum);
    RUN_TEST(test_seams);
    RUN_TEST(test_seams_sized);
    RUN_TEST(test_threads_identical);
    RUN_TEST(test_translation_tiles);
    RUN_TEST(test_translation_utm_plane);
    RUN_TEST(test_with_normals);
    RUN_TEST(test_orientation_consistent);
    RUN_TEST(test_cancel);
    RUN_TEST(test_bad_options);
    RUN_TEST(test_empty_and_truncated);
    rm_tree(test_dir());
    return rs_test_finish(argv[0]);
}
