/* test_attr.c - attributes carried per splat: the reduction (mean, majority with ties to the lowest),
 * rs_resample_attrs against the labels, the streaming engine over many tiles (border merges and
 * parking) against the clusters' centroids, the splat geometry unchanged by attributes other than a
 * classification, LAS and PLY output fields, and on the shared data: horse.ply's mean colour and
 * autzen's class histogram kept. */
#include <stdint.h>
#include <unistd.h>

#include "shapes.h"
#include "stream/stream.h"
#include "test.h"

/* ---- the reduction ---------------------------------------------------------------------------- */
static void test_reduce(void)
{
    rs_attr_schema s;
    memset(&s, 0, sizeof s);
    ASSERT_EQ(rs_attr_add(&s, "a", RS_ATTR_MEAN, RS_ATTR_F32), 0);
    ASSERT_EQ(rs_attr_add(&s, "gps_time", RS_ATTR_MEAN, RS_ATTR_F64), 0);
    ASSERT_EQ(rs_attr_add(&s, "classification", RS_ATTR_MAJORITY, RS_ATTR_F32), 0);
    ASSERT_EQ(rs_attr_add(&s, "a", RS_ATTR_MEAN, RS_ATTR_F32), RS_EPARAM);   /* taken */
    ASSERT_EQ(s.count, 3);
    ASSERT_EQ(s.attr[1].offset, 0);   /* doubles first, aligned */
    ASSERT_EQ(s.attr[0].offset, 8);
    ASSERT_EQ(s.stride, 16);
    ASSERT_EQ(rs_attr_find(&s, "classification"), 2);
    ASSERT_EQ(rs_attr_find(&s, "nosuch"), -1);
    /* 5 rows: a = 1..5, gps = 4e8 + i * 1e-6, class 3 1 3 1 2: the tie 3/1 goes to 1 */
    unsigned char rows[5][16], out[16];
    const unsigned char *p[5];
    const double cls[5] = {3, 1, 3, 1, 2};
    for (int i = 0; i < 5; i++) {
        rs_attr_set(&s, rows[i], 0, i + 1);
        rs_attr_set(&s, rows[i], 1, 4e8 + i * 1e-6);
        rs_attr_set(&s, rows[i], 2, cls[i]);
        p[i] = rows[i];
    }
    double scratch[5];
    rs__attr_reduce(&s, out, p, 5, scratch);
    ASSERT_TRUE(rs_attr_get(&s, out, 0) == 3.0f);
    ASSERT_NEAR(rs_attr_get(&s, out, 1), 4e8 + 2e-6, 1e-7);   /* microseconds kept */
    ASSERT_TRUE(rs_attr_get(&s, out, 2) == 1);
    rs__attr_reduce(&s, out, p + 4, 1, scratch);
    ASSERT_TRUE(rs_attr_get(&s, out, 2) == 2 && rs_attr_get(&s, out, 0) == 5);
    rs__attr_reduce(&s, out, p, 3, scratch);                   /* 3 1 3: the majority, not the lowest */
    ASSERT_TRUE(rs_attr_get(&s, out, 2) == 3);
}

/* ---- in memory: each splat's row from its cluster (the labels) ---------------------------------- */
static void test_resample_attrs(void)
{
    size_t n = 4000;
    double *xyz = shape_alloc(n);
    shape_sphere(xyz, n, 1.0, (const double[3]){0, 0, 0}, 5);
    rs_attr_schema s;
    memset(&s, 0, sizeof s);
    ASSERT_EQ(rs_attr_add(&s, "v", RS_ATTR_MEAN, RS_ATTR_F32), 0);
    /* a majority that is not a class: a classification would make the clusters class-pure
     * (test_refine's test_classes_pure) and change the geometry */
    ASSERT_EQ(rs_attr_add(&s, "return_number", RS_ATTR_MAJORITY, RS_ATTR_F32), 0);
    ASSERT_EQ(rs_attr_add(&s, "t", RS_ATTR_MEAN, RS_ATTR_F64), 0);
    unsigned char *rows = malloc(n * s.stride);
    for (size_t i = 0; i < n; i++) {
        rs_attr_set(&s, rows + i * s.stride, 0, (double)(i % 17) * 0.5);
        rs_attr_set(&s, rows + i * s.stride, 1, (double)((i * 7) % 4));
        rs_attr_set(&s, rows + i * s.stride, 2, 1e9 + (double)i);
    }
    rs_tile tile = {{xyz, NULL, n}, n};
    rs_result r, plain;
    memset(&r, 0, sizeof r);
    memset(&plain, 0, sizeof plain);
    ASSERT_EQ(rs_resample_attrs(rs_test_ctx(), &tile, &s, rows, &r), 0);
    ASSERT_EQ(rs_resample(rs_test_ctx(), &tile, &plain), 0);
    ASSERT_TRUE(r.attrs != NULL && plain.attrs == NULL && r.splat_count == plain.splat_count && r.splat_count > 50);
    ASSERT_TRUE(memcmp(r.splats, plain.splats, r.splat_count * sizeof *r.splats) == 0);   /* geometry unchanged */
    double *sum = calloc(r.splat_count, sizeof *sum), *tsum = calloc(r.splat_count, sizeof *tsum);
    unsigned *cnt = calloc(r.splat_count, sizeof *cnt), (*hist)[4] = calloc(r.splat_count, sizeof *hist);
    for (size_t i = 0; i < n; i++) {
        uint32_t c = r.labels[i];
        sum[c] += (double)(i % 17) * 0.5, tsum[c] += (double)i, cnt[c]++, hist[c][(i * 7) % 4]++;
    }
    for (size_t c = 0; c < r.splat_count; c++) {
        const unsigned char *row = (const unsigned char *)r.attrs + c * s.stride;
        ASSERT_EQ(cnt[c], r.splats[c].point_count);
        ASSERT_NEAR(rs_attr_get(&s, row, 0), sum[c] / cnt[c], 1e-6 * (1 + sum[c] / cnt[c]));
        ASSERT_NEAR(rs_attr_get(&s, row, 2), 1e9 + tsum[c] / cnt[c], 1e-6);
        unsigned best = 0;
        for (unsigned k = 1; k < 4; k++) best = hist[c][k] > hist[c][best] ? k : best;   /* ties: the lowest */
        ASSERT_EQ(rs_attr_get(&s, row, 1), best);
    }
    free(sum), free(tsum), free(cnt), free(hist);
    rs_result_free(&r);
    rs_result_free(&plain);
    free(rows);
    free(xyz);
}

/* ---- streaming -------------------------------------------------------------------------------- */
/* A wavy sheet of n points as binary PLY with attributes ax = x, ay = y (float), t = 1000 + z
 * (double) and classification 2 for x < 0.5, else 7. */
static const char *attr_cloud(size_t n)
{
    const char *path = rs_test_tmp("attr_in.ply");
    double *xyz = shape_alloc(n);
    shape_wavy(xyz, n, 1.0, 0.05, 0.25, 11);
    rs_attr_schema s;
    memset(&s, 0, sizeof s);
    rs_attr_add(&s, "ax", RS_ATTR_MEAN, RS_ATTR_F32);
    rs_attr_add(&s, "ay", RS_ATTR_MEAN, RS_ATTR_F32);
    rs_attr_add(&s, "t", RS_ATTR_MEAN, RS_ATTR_F64);
    rs_attr_add(&s, "classification", RS_ATTR_MAJORITY, RS_ATTR_F32);
    unsigned char *rows = malloc(n * s.stride);
    for (size_t i = 0; i < n; i++) {
        const double *p = &xyz[3 * i];
        unsigned char *row = rows + i * s.stride;
        rs_attr_set(&s, row, 0, p[0]), rs_attr_set(&s, row, 1, p[1]), rs_attr_set(&s, row, 2, 1000 + p[2]);
        rs_attr_set(&s, row, 3, p[0] < 0.5 ? 2 : 7);
    }
    rs_writer *w = NULL;
    int rc = rs_writer_open(rs_test_ctx(), &w, path, RS_FMT_PLY_BIN, RS_CONTENT_POINTS, n, NULL);
    if (rc == 0) rs_writer_set_normals(w, 0);
    if (rc == 0) rc = rs_writer_set_attributes(w, &s);
    if (rc == 0) rc = rs_writer_points_attrs(w, xyz, NULL, rows, n);
    if (rc == 0) rc = rs_writer_finish(w);
    else rs_writer_free(w);
    free(rows);
    free(xyz);
    return rc == 0 ? path : NULL;
}

/* Run in -> out (PLY) with the paper's rule and centroid centres (raw_centroid: a splat's centre is
 * its cluster's centroid), tile_points and attributes attrs. */
static int run_attrs(const char *in, const char *out, double tile_points, const char *attrs, int raw,
                     rs__stream_diag *dg)
{
    rs_params p = rs_params_default();
    p.target_ratio = raw ? 0 : p.target_ratio;
    p.raw_centroid = raw;
    p.threads = 2;
    rs_ctx *ctx = NULL;
    if (rs_ctx_create(&ctx) < 0 || rs_ctx_set_params(ctx, &p) < 0) return -100;
    rs_stream_opts o = rs_stream_opts_default();
    o.tile_points = tile_points;
    o.attributes = attrs;
    o.memory_bytes = 256u << 20;
    rs__stream_diag d;
    int rc = rs__stream_run_diag(ctx, in, out, &o, NULL, &d);
    if (rc < 0 && getenv("RS_TEST_VERBOSE")) fprintf(stderr, "stream run: %s\n", rs_ctx_last_error(ctx));
    if (rc == 0 && dg) *dg = d;
    if (rc == 0) free(d.boxes);
    rs_ctx_free(ctx);
    return rc;
}

/* Every point of path with its attribute rows (*schema = the reader's). Returns the count or -1. */
static long read_attrs(const char *path, double **xyz, unsigned char **rows, rs_attr_schema *schema)
{
    rs_reader *r = NULL;
    if (rs_reader_open(rs_test_ctx(), &r, path) < 0) return -1;
    *schema = *rs_reader_attributes(r);
    size_t cap = 1 << 16, n = 0, got = 0;
    *xyz = malloc(cap * 3 * sizeof **xyz);
    *rows = malloc(cap * (schema->stride ? schema->stride : 1));
    do {
        if (n + 4096 > cap) {
            cap *= 2;
            *xyz = realloc(*xyz, cap * 3 * sizeof **xyz);
            *rows = realloc(*rows, cap * (schema->stride ? schema->stride : 1));
        }
        if (rs_reader_read_attrs(r, *xyz + 3 * n, NULL, *rows + n * schema->stride, 4096, &got) < 0) {
            rs_reader_free(r);
            return -1;
        }
        n += got;
    } while (got);
    rs_reader_free(r);
    return (long)n;
}

/* Many tiles, border merges, parked bands: each splat's attributes are its cluster's mean (against
 * the centroid, its centre here) and class (no cluster crosses the class boundary at x = 0.5, so the
 * count-weighted class histogram is the input's exactly), the count-weighted sums are the input's,
 * and without the classification the splats are those of --attributes none. */
static void test_stream_attrs(void)
{
    size_t n = 60000;
    const char *in = attr_cloud(n);
    ASSERT_TRUE(in != NULL);
    const char *out = rs_test_tmp("attr_out.ply"), *bare = rs_test_tmp("attr_bare.ply");
    rs__stream_diag dg;
    ASSERT_EQ(run_attrs(in, out, 700, "all", 1, &dg), 0);
    ASSERT_TRUE(dg.tiles >= 64 && dg.merged_clusters > 0 && dg.parked_bands > 0);
    double *c = NULL;
    unsigned char *rows = NULL;
    rs_attr_schema s;
    long ns = read_attrs(out, &c, &rows, &s);
    ASSERT_TRUE(ns > 1000);
    int ax = rs_attr_find(&s, "ax"), ay = rs_attr_find(&s, "ay"), t = rs_attr_find(&s, "t");
    int cl = rs_attr_find(&s, "classification"), cnt = rs_attr_find(&s, "count"), rad = rs_attr_find(&s, "radius");
    ASSERT_TRUE(ax >= 0 && ay >= 0 && t >= 0 && cl >= 0 && cnt >= 0 && rad >= 0);
    ASSERT_TRUE(s.attr[t].type == RS_ATTR_F64);   /* written as double: 1000 + z keeps its digits */
    double wsum = 0, xsum = 0, one_side = 0, wlow = 0;
    for (long i = 0; i < ns; i++) {
        const unsigned char *row = rows + (size_t)i * s.stride;
        const double *p = &c[3 * i];
        ASSERT_NEAR(rs_attr_get(&s, row, (unsigned)ax), p[0], 2e-6);
        ASSERT_NEAR(rs_attr_get(&s, row, (unsigned)ay), p[1], 2e-6);
        ASSERT_NEAR(rs_attr_get(&s, row, (unsigned)t), 1000 + p[2], 1e-9);
        double k = rs_attr_get(&s, row, (unsigned)cnt), r = rs_attr_get(&s, row, (unsigned)rad);
        wsum += k, xsum += k * rs_attr_get(&s, row, (unsigned)ax);
        wlow += rs_attr_get(&s, row, (unsigned)cl) == 2 ? k : 0;
        if (fabs(p[0] - 0.5) > 1.01 * r) {   /* every member within the radius: all on one side */
            ASSERT_EQ(rs_attr_get(&s, row, (unsigned)cl), p[0] < 0.5 ? 2 : 7);
            one_side++;
        }
    }
    ASSERT_EQ(wsum, n);
    double *pin = NULL;
    unsigned char *rin = NULL;
    rs_attr_schema sin;
    ASSERT_EQ(read_attrs(in, &pin, &rin, &sin), (long)n);
    double xin = 0, low = 0;
    for (size_t i = 0; i < n; i++) xin += pin[3 * i], low += pin[3 * i] < 0.5;
    ASSERT_EQ(wlow, low);
    ASSERT_NEAR(xsum, xin, 1e-6 * xin);
    ASSERT_TRUE(one_side > 0.8 * (double)ns);
    free(pin), free(rin), free(c), free(rows);
    /* the geometry is the same without attributes as with those that are not classes, under either
     * size rule */
    for (int raw = 1; raw >= 0; raw--) {
        ASSERT_EQ(run_attrs(in, out, 700, "ax,ay,t", raw, NULL), 0);
        ASSERT_EQ(run_attrs(in, bare, 700, "none", raw, NULL), 0);
        rs_splat *a = NULL, *b = NULL;
        long na = rs_test_read_splats(out, &a), nb = rs_test_read_splats(bare, &b);
        ASSERT_TRUE(na > 1000 && na == nb);
        ASSERT_TRUE(memcmp(a, b, (size_t)na * sizeof *a) == 0);
        free(a), free(b);
    }
    /* a list: only those, in the input's order */
    ASSERT_EQ(run_attrs(in, out, 700, "classification,ax", 1, NULL), 0);
    ASSERT_TRUE(read_attrs(out, &c, &rows, &s) == ns);
    ASSERT_TRUE(rs_attr_find(&s, "ax") >= 0 && rs_attr_find(&s, "classification") >= 0 && rs_attr_find(&s, "ay") < 0 &&
                rs_attr_find(&s, "t") < 0);
    free(c), free(rows);
    ASSERT_EQ(run_attrs(in, out, 700, "ax,nosuch", 1, NULL), RS_EPARAM);
}

/* ---- the shared data -------------------------------------------------------------------------- */
/* Count-weighted mean of attribute name over the splats of out, and its plain mean over in. */
static int means(const char *in, const char *out, const char *name, double *m_in, double *m_out)
{
    double *x = NULL;
    unsigned char *rows = NULL;
    rs_attr_schema s;
    long n = read_attrs(in, &x, &rows, &s);
    int a = rs_attr_find(&s, name);
    double sum = 0, w = 0;
    for (long i = 0; a >= 0 && i < n; i++) sum += rs_attr_get(&s, rows + (size_t)i * s.stride, (unsigned)a);
    *m_in = sum / (double)n;
    free(x), free(rows);
    if (a < 0 || n <= 0) return -1;
    n = read_attrs(out, &x, &rows, &s);
    a = rs_attr_find(&s, name);
    int k = rs_attr_find(&s, "count") >= 0 ? rs_attr_find(&s, "count") : rs_attr_find(&s, "point_count");   /* PLY, LAS */
    sum = 0;
    for (long i = 0; a >= 0 && k >= 0 && i < n; i++) {
        const unsigned char *row = rows + (size_t)i * s.stride;
        sum += rs_attr_get(&s, row, (unsigned)k) * rs_attr_get(&s, row, (unsigned)a);
        w += rs_attr_get(&s, row, (unsigned)k);
    }
    *m_out = sum / w;
    free(x), free(rows);
    return a >= 0 && k >= 0 && n > 0 ? 0 : -1;
}

/* horse.ply (uchar red green blue): the count-weighted mean colour of the splats is the input's
 * within 1%, and the output has red green blue as uchar. */
static void test_horse_colour(void)
{
    const char *in = rs_test_data("horse/horse.ply");
    if (!in) SKIP("horse.ply absent");
    const char *out = rs_test_tmp("horse_attr.ply");
    ASSERT_EQ(run_attrs(in, out, 0, "all", 0, NULL), 0);
    static const char *const ch[3] = {"red", "green", "blue"};
    for (int k = 0; k < 3; k++) {
        double a = 0, b = 0;
        ASSERT_EQ(means(in, out, ch[k], &a, &b), 0);
        ASSERT_TRUE(a > 10);
        ASSERT_NEAR(b, a, 0.01 * a);
    }
    FILE *f = fopen(out, "rb");
    char head[4096];
    size_t len = f ? fread(head, 1, sizeof head - 1, f) : 0;
    if (f) fclose(f);
    head[len] = 0;
    ASSERT_TRUE(strstr(head, "property uchar red\nproperty uchar green\nproperty uchar blue\n") != NULL);
}

/* Share of each class 0..31 among the points of path (weighted by "count" or "point_count" if it has
 * one: a splat output). */
static int class_shares(const char *path, double share[32])
{
    double *x = NULL;
    unsigned char *rows = NULL;
    rs_attr_schema s;
    long n = read_attrs(path, &x, &rows, &s);
    int a = rs_attr_find(&s, "classification"), k = rs_attr_find(&s, "count");
    if (k < 0) k = rs_attr_find(&s, "point_count");   /* a LAS output's extra bytes */
    double w = 0;
    memset(share, 0, 32 * sizeof *share);
    for (long i = 0; a >= 0 && i < n; i++) {
        const unsigned char *row = rows + (size_t)i * s.stride;
        double c = rs_attr_get(&s, row, (unsigned)a), m = k >= 0 ? rs_attr_get(&s, row, (unsigned)k) : 1;
        if (c >= 0 && c < 32) share[(int)c] += m;
        w += m;
    }
    for (int c = 0; c < 32; c++) share[c] /= w;
    free(x), free(rows);
    return a >= 0 && n > 0 ? 0 : -1;
}

/* The count-weighted class shares of the splats of rs_resample_attrs on the whole of path (one tile,
 * the clusters' majorities from the labels' clusters) and the input's own shares. */
static int memory_shares(const char *path, double share[32], double input[32])
{
    double *x = NULL;
    unsigned char *rows = NULL;
    rs_attr_schema s;
    long n = read_attrs(path, &x, &rows, &s);
    int a = rs_attr_find(&s, "classification");
    rs_tile tile = {{x, NULL, (size_t)n}, (size_t)n};
    rs_result r;
    memset(&r, 0, sizeof r);
    int rc = a >= 0 && n > 0 ? rs_resample_attrs(rs_test_ctx(), &tile, &s, rows, &r) : -1;
    memset(share, 0, 32 * sizeof *share);
    memset(input, 0, 32 * sizeof *input);
    for (size_t i = 0; rc == 0 && i < r.splat_count; i++) {
        double c = rs_attr_get(&s, (const unsigned char *)r.attrs + i * s.stride, (unsigned)a);
        share[(int)c & 31] += (double)r.splats[i].point_count / (double)n;
    }
    for (long i = 0; rc == 0 && i < n; i++) input[(int)rs_attr_get(&s, rows + (size_t)i * s.stride, (unsigned)a) & 31] += 1.0 / (double)n;
    rs_result_free(&r);
    free(x), free(rows);
    return rc;
}

/* autzen_trim.las: the count-weighted class histogram of the streamed splats (PLY and LAS out) and of
 * the in-memory ones is the input's (the issue asks 2%; class-pure clusters keep it exactly, where a
 * majority over mixed clusters kept 7.8% of the points as ground against 23.7%). LAS out is point
 * format 7 with RGB, classification, intensity, return numbers and GPS time in their own fields, read
 * back by the reader as those attributes. */
static void test_autzen_attrs(void)
{
    const char *in = rs_test_data("lidar/autzen_trim.las");
    if (!in) SKIP("autzen_trim.las absent");
    const char *ply = rs_test_tmp("autzen_attr.ply"), *las = rs_test_tmp("autzen_attr.las");
    ASSERT_EQ(run_attrs(in, ply, 0, "all", 0, NULL), 0);
    rs_params p = rs_params_default();
    p.threads = 2;
    rs_ctx *ctx = NULL;
    ASSERT_TRUE(rs_ctx_create(&ctx) == 0 && rs_ctx_set_params(ctx, &p) == 0);
    rs_stream_opts o = rs_stream_opts_default();
    o.format = RS_FMT_LAS;
    o.memory_bytes = 256u << 20;
    int rc = rs_stream_run(ctx, in, las, &o, NULL);
    rs_ctx_free(ctx);
    ASSERT_EQ(rc, 0);
    double want[32], input[32], got[32], got_las[32], in_shares[32];
    ASSERT_EQ(memory_shares(in, want, input), 0);
    ASSERT_EQ(class_shares(in, in_shares), 0);
    ASSERT_EQ(class_shares(ply, got), 0);
    int classes = 0;
    for (int c = 0; c < 32; c++) {
        classes += got[c] > 0.01;
        ASSERT_NEAR(in_shares[c], input[c], 1e-9);
        ASSERT_NEAR(want[c], in_shares[c], 1e-9);
        ASSERT_NEAR(got[c], in_shares[c], 1e-9);
    }
    ASSERT_TRUE(classes >= 2);
    /* LAS: format 7, the fields read back as the input's attributes (classification by its field) */
    FILE *f = fopen(las, "rb");
    unsigned char h[375];
    ASSERT_TRUE(f && fread(h, 1, sizeof h, f) == sizeof h);
    fclose(f);
    ASSERT_EQ(h[104], 7);
    double *x = NULL;
    unsigned char *rows = NULL;
    rs_attr_schema s;
    long n = read_attrs(las, &x, &rows, &s);
    ASSERT_TRUE(n > 1000);
    static const char *const fields[] = {"intensity", "return_number", "number_of_returns", "classification",
                                         "scan_angle", "user_data", "point_source_id", "gps_time", "red", "green",
                                         "blue", "point_count"};
    for (size_t i = 0; i < sizeof fields / sizeof *fields; i++) ASSERT_TRUE(rs_attr_find(&s, fields[i]) >= 0);
    /* the splat properties are extra bytes; the attributes all went to LAS fields */
    ASSERT_TRUE(rs_attr_find(&s, "scalar_red") < 0 && rs_attr_find(&s, "radius") >= 0);
    int rn = rs_attr_find(&s, "return_number");
    for (long i = 0; i < n; i++) {
        double r = rs_attr_get(&s, rows + (size_t)i * s.stride, (unsigned)rn);
        ASSERT_TRUE(r >= 1 && r <= 7 && r == floor(r));
    }
    free(x), free(rows);
    ASSERT_EQ(class_shares(las, got_las), 0);
    for (int c = 0; c < 32; c++) ASSERT_NEAR(got_las[c], got[c], 1e-12);   /* the PLY's classes, exactly */
    double a = 0, b = 0;
    ASSERT_EQ(means(in, las, "intensity", &a, &b), 0);
    ASSERT_NEAR(b, a, 0.02 * a);
    ASSERT_EQ(means(in, las, "red", &a, &b), 0);
    ASSERT_NEAR(b, a, 0.02 * a);
}

/* PTS and named text columns are attributes: x y z intensity r g b gives intensity red green blue. */
static void test_text_attrs(void)
{
    const char *pts = rs_test_tmp("a.pts");
    FILE *f = fopen(pts, "w");
    ASSERT_TRUE(f != NULL);
    fprintf(f, "4\n0 0 0 10 1 2 3\n1 0 0 20 4 5 6\n0 1 0 30 7 8 9\n1 1 0 40 10 11 12\n");
    fclose(f);
    double *x = NULL;
    unsigned char *rows = NULL;
    rs_attr_schema s;
    ASSERT_EQ(read_attrs(pts, &x, &rows, &s), 4);
    ASSERT_EQ(s.count, 4);
    ASSERT_TRUE(!strcmp(s.attr[0].name, "intensity") && !strcmp(s.attr[1].name, "red") && !strcmp(s.attr[3].name, "blue"));
    ASSERT_TRUE(rs_attr_get(&s, rows + 3 * s.stride, 0) == 40 && rs_attr_get(&s, rows + 2 * s.stride, 2) == 8);
    free(x), free(rows);
    const char *named = rs_test_tmp("a.txt");
    f = fopen(named, "w");
    ASSERT_TRUE(f != NULL);
    fprintf(f, "//X,Y,Z,R,G,B,Classification,Foo\n0,0,0,1,2,3,5,0.25\n1,0,0,4,5,6,6,0.5\n");
    fclose(f);
    ASSERT_EQ(read_attrs(named, &x, &rows, &s), 2);
    ASSERT_TRUE(rs_attr_find(&s, "red") == 0 && rs_attr_find(&s, "classification") == 3 && rs_attr_find(&s, "foo") == 4);
    ASSERT_TRUE(s.attr[3].kind == RS_ATTR_MAJORITY && s.attr[4].kind == RS_ATTR_MEAN && s.attr[4].type == RS_ATTR_F64);
    ASSERT_TRUE(rs_attr_get(&s, rows + s.stride, 4) == 0.5 && rs_attr_get(&s, rows + s.stride, 3) == 6);
    free(x), free(rows);
}

int main(int argc, char **argv)
{
    RUN_TEST(test_reduce);
    RUN_TEST(test_resample_attrs);
    RUN_TEST(test_stream_attrs);
    RUN_TEST(test_horse_colour);
    RUN_TEST(test_autzen_attrs);
    RUN_TEST(test_text_attrs);
    return rs_test_finish(argv[0]);
}
