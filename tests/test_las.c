/* test_las.c - LAS output: a LAS 1.4 file made here and autzen_trim.las resampled to LAS and to PLY;
 * the LAS read back by the project's reader (splat centres equal to the PLY's within the scale,
 * normals from the extra bytes), its header (scale, offset, system identifier, counts, bounds) and its
 * coordinate records (VLRs, EVLRs) byte for byte the input's, the extra-bytes descriptors present; a
 * non-LAS input gets the 0.0001 scale (coarser where the extent needs it); the writer to a pipe. */
#include <stdint.h>
#include <sys/stat.h>
#include <unistd.h>

#include "shapes.h"
#include "test.h"

static unsigned char *read_bytes(const char *path, size_t *n)
{
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    long len = ftell(f);
    fseek(f, 0, SEEK_SET);
    unsigned char *b = malloc((size_t)len + 1);
    *n = fread(b, 1, (size_t)len, f);
    fclose(f);
    return b;
}

static void write_bytes(const char *path, const void *data, size_t n)
{
    FILE *f = fopen(path, "wb");
    if (!f) abort();
    if (n) fwrite(data, 1, n, f);
    fclose(f);
}

static uint16_t le16(const unsigned char *s) { return (uint16_t)(s[0] | s[1] << 8); }
static uint32_t le32(const unsigned char *s)
{
    return (uint32_t)s[0] | (uint32_t)s[1] << 8 | (uint32_t)s[2] << 16 | (uint32_t)s[3] << 24;
}
static uint64_t le64(const unsigned char *s) { return (uint64_t)le32(s) | (uint64_t)le32(s + 4) << 32; }
static double led(const unsigned char *s)
{
    uint64_t u = le64(s);
    double d;
    memcpy(&d, &u, 8);
    return d;
}
static void put16(unsigned char *p, unsigned v) { p[0] = (unsigned char)v, p[1] = (unsigned char)(v >> 8); }
static void put32(unsigned char *p, uint32_t v) { for (int i = 0; i < 4; i++) p[i] = (unsigned char)(v >> (8 * i)); }
static void put64(unsigned char *p, uint64_t v) { for (int i = 0; i < 8; i++) p[i] = (unsigned char)(v >> (8 * i)); }
static void putd(unsigned char *p, double d) { uint64_t u; memcpy(&u, &d, 8); put64(p, u); }

/* A VLR (54-byte header) at p; returns its size. */
static size_t put_vlr(unsigned char *p, const char *uid, unsigned rid, const char *desc, const char *data, size_t n)
{
    memset(p, 0, 54);
    memcpy(p + 2, uid, strlen(uid));
    put16(p + 18, rid);
    put16(p + 20, (unsigned)n);
    memcpy(p + 22, desc, strlen(desc));
    memcpy(p + 54, data, n);
    return 54 + n;
}

#define WKT "PROJCS[\"test\",GEOGCS[\"WGS 84\"],UNIT[\"metre\",1]]"

/* A LAS 1.4 file, point format 6 (plus 2 extra bytes undescribed), n points of a wavy sheet at UTM-like
 * coordinates, with a WKT VLR, a GeoTIFF VLR, a VLR that is not a coordinate record, and a WKT EVLR.
 * *crs_vlr and *evlr locate the records that must come out unchanged. */
static unsigned char *make_las14(size_t n, size_t *size, size_t crs_vlr[2], size_t evlr[2])
{
    size_t rl = 32, cap = 375 + 3 * 200 + n * rl + 200;
    unsigned char *b = calloc(1, cap);
    double *xyz = shape_alloc(n);
    shape_wavy(xyz, n, 40.0, 1.5, 13.0, 7);
    memcpy(b, "LASF", 4);
    put16(b + 4, 4711);
    put16(b + 6, 0x10);
    b[24] = 1, b[25] = 4;
    memcpy(b + 26, "TEST SYSTEM", 11);
    put16(b + 90, 200), put16(b + 92, 2024);
    put16(b + 94, 375);
    size_t at = 375;
    crs_vlr[0] = at;
    at += put_vlr(b + at, "LASF_Projection", 2112, "OGC WKT", WKT, strlen(WKT));
    at += put_vlr(b + at, "LASF_Projection", 34735, "GeoKeyDirectoryTag", "\1\0\1\0\0\0\1\0\0\4\0\0\1\0\2\0", 16);
    crs_vlr[1] = at;
    at += put_vlr(b + at, "someone", 77, "not a CRS", "data that is dropped", 20);
    put32(b + 96, (uint32_t)at);
    put32(b + 100, 3);
    b[104] = 6;
    put16(b + 105, (unsigned)rl);
    const double scale[3] = {0.001, 0.001, 0.0025}, offset[3] = {500000, 5000000, 100};
    for (int k = 0; k < 3; k++) putd(b + 131 + 8 * k, scale[k]), putd(b + 155 + 8 * k, offset[k]);
    put64(b + 247, n);
    for (size_t i = 0; i < n; i++) {
        const double base[3] = {500000, 5000000, 100};
        for (int k = 0; k < 3; k++)
            put32(b + at + rl * i + 4 * k, (uint32_t)(int32_t)lround((xyz[3 * i + k] + base[k] - offset[k]) / scale[k]));
        b[at + rl * i + 14] = 0x11;
    }
    at += n * rl;
    put64(b + 235, at);
    put32(b + 243, 1);
    evlr[0] = at;
    memset(b + at, 0, 60);
    memcpy(b + at + 2, "LASF_Projection", 15);
    put16(b + at + 18, 2112);
    put64(b + at + 20, strlen(WKT));
    memcpy(b + at + 28, "EVLR WKT", 8);
    memcpy(b + at + 60, WKT, strlen(WKT));
    at += 60 + strlen(WKT);
    evlr[1] = at;
    free(xyz);
    *size = at;
    return b;
}

/* Resample in to out in format fmt with the default parameters, without attributes (the geometry
 * checks of check_las_output; test_las_attributes has them). */
static int run(const char *in, const char *out, rs_format fmt)
{
    rs_stream_opts o = rs_stream_opts_default();
    o.format = fmt;
    o.attributes = "none";
    o.memory_bytes = 256u << 20;
    return rs_stream_run(rs_test_ctx(), in, out, &o, NULL);
}

/* The points and normals of path through rs_reader; returns the count. */
static size_t read_all(const char *path, double **xyz, float **nrm, int *has_normals)
{
    rs_cloud c;
    if (rs_cloud_load(rs_test_ctx(), path, &c) < 0) {
        fprintf(stderr, "%s\n", rs_ctx_last_error(rs_test_ctx()));
        return 0;
    }
    *has_normals = c.normals != NULL;
    *xyz = c.xyz;
    *nrm = c.normals;
    return c.count;
}

/* The position of the n bytes at s in b[0, len), or 0 if absent. */
static size_t find(const unsigned char *b, size_t len, const unsigned char *s, size_t n)
{
    for (size_t i = 0; i + n <= len; i++)
        if (memcmp(b + i, s, n) == 0) return i;
    return 0;
}

/* The LAS at out against the PLY at ply (same run) and the input in: see the file's banner. */
static void check_las_output(const char *in, const char *out, const char *ply, const size_t crs_vlr[2],
                             const size_t evlr[2])
{
    size_t in_len = 0, len = 0;
    unsigned char *src = read_bytes(in, &in_len), *b = read_bytes(out, &len);
    ASSERT_TRUE(src && b && len >= 375);
    ASSERT_TRUE(memcmp(b, "LASF", 4) == 0 && b[24] == 1 && b[25] == 4 && b[104] == 6);
    ASSERT_EQ(le16(b + 94), 375);
    ASSERT_TRUE(memcmp(b + 131, src + 131, 48) == 0);                 /* scale and offset */
    ASSERT_TRUE(memcmp(b + 26, src + 26, 32) == 0);                   /* system identifier */
    ASSERT_EQ(le16(b + 4), le16(src + 4));                            /* file source ID */
    ASSERT_TRUE(le16(b + 6) & 0x10);                                  /* WKT, as formats 6-10 need */
    ASSERT_TRUE(find(b, le32(b + 96), src + crs_vlr[0], crs_vlr[1] - crs_vlr[0]) >= 375);
    ASSERT_TRUE(find(b, len, (const unsigned char *)"data that is dropped", 20) == 0);
    if (evlr[1] > evlr[0]) {
        ASSERT_EQ(le32(b + 243), 1);
        ASSERT_EQ(le64(b + 235), len - (evlr[1] - evlr[0]));
        ASSERT_TRUE(memcmp(b + len - (evlr[1] - evlr[0]), src + evlr[0], evlr[1] - evlr[0]) == 0);
    }
    size_t spec = find(b, le32(b + 96), (const unsigned char *)"LASF_Spec\0\0\0\0\0\0\0\4\0", 18);
    ASSERT_TRUE(spec > 0 && le16(b + spec + 18) == 12 * 192);
    ASSERT_TRUE(strcmp((const char *)b + spec + 52 + 4, "nx") == 0 && b[spec + 52 + 2] == 9);
    ASSERT_TRUE(strcmp((const char *)b + spec + 52 + 11 * 192 + 4, "point_count") == 0);
    ASSERT_EQ(le16(b + 105), 30 + 48);

    rs_splat *s = NULL;
    long ns = rs_test_read_splats(ply, &s);
    double *xyz = NULL;
    float *nrm = NULL;
    int has_normals = 0;
    size_t n = read_all(out, &xyz, &nrm, &has_normals);
    ASSERT_TRUE(ns > 100);
    ASSERT_EQ(n, ns);
    ASSERT_EQ(le64(b + 247), n);                                      /* 64-bit count */
    ASSERT_EQ(le64(b + 255), n);                                      /* all return 1 */
    ASSERT_EQ(le32(b + 107), 0);                                      /* legacy: 0 for format 6 */
    ASSERT_TRUE(has_normals);
    double lo[3] = {HUGE_VAL, HUGE_VAL, HUGE_VAL}, hi[3] = {-HUGE_VAL, -HUGE_VAL, -HUGE_VAL};
    for (size_t i = 0; i < n; i++)
        for (int k = 0; k < 3; k++) {
            double scale = led(src + 131 + 8 * k);
            ASSERT_NEAR(xyz[3 * i + k], s[i].center[k], 0.5 * scale + 1e-12 * fabs(s[i].center[k]));
            ASSERT_TRUE(nrm[3 * i + k] == s[i].normal[k]);
            lo[k] = fmin(lo[k], xyz[3 * i + k]);
            hi[k] = fmax(hi[k], xyz[3 * i + k]);
        }
    for (int k = 0; k < 3; k++) {
        ASSERT_TRUE(led(b + 179 + 16 * k) == hi[k]);
        ASSERT_TRUE(led(b + 187 + 16 * k) == lo[k]);
    }
    free(xyz);
    free(nrm);
    free(s);
    free(src);
    free(b);
}

static void test_las14_in_las_out(void)
{
    size_t size, crs_vlr[2], evlr[2];
    unsigned char *b = make_las14(20000, &size, crs_vlr, evlr);
    const char *in = rs_test_tmp("in14.las"), *out = rs_test_tmp("out14.las"), *ply = rs_test_tmp("out14.ply");
    write_bytes(in, b, size);
    free(b);
    ASSERT_EQ(run(in, out, RS_FMT_LAS), 0);
    ASSERT_EQ(run(in, ply, RS_FMT_PLY_BIN), 0);
    check_las_output(in, out, ply, crs_vlr, evlr);
    /* the output read as input keeps the records again (LAS 1.4 in: VLR, and EVLR after the points) */
    const char *again = rs_test_tmp("again.las");
    ASSERT_EQ(run(out, again, RS_FMT_LAS), 0);
    size_t n1 = 0, n2 = 0;
    unsigned char *a = read_bytes(out, &n1), *c = read_bytes(again, &n2);
    ASSERT_TRUE(a && c && memcmp(a + 131, c + 131, 48) == 0);
    ASSERT_TRUE(memcmp(a + n1 - (evlr[1] - evlr[0]), c + n2 - (evlr[1] - evlr[0]), evlr[1] - evlr[0]) == 0);
    free(a);
    free(c);
}

static void test_autzen_las_out(void)
{
    const char *in = rs_test_data("lidar/autzen_trim.las");
    if (!in) SKIP("autzen_trim.las absent");
    size_t len = 0;
    unsigned char *src = read_bytes(in, &len);
    ASSERT_TRUE(src && len > 375);
    /* its coordinate records: the LASF_Projection VLRs (GeoTIFF keys and WKT), which come first */
    size_t at = le16(src + 94), crs[2] = {at, at}, evlr[2] = {0, 0};
    for (uint32_t i = 0; i < le32(src + 100); i++) {
        size_t n = 54 + le16(src + at + 20);
        if (memcmp(src + at + 2, "LASF_Projection", 15) == 0 && crs[1] == at) crs[1] = at + n;
        at += n;
    }
    free(src);
    ASSERT_TRUE(crs[1] - crs[0] > 600);
    const char *out = rs_test_tmp("autzen.las"), *ply = rs_test_tmp("autzen.ply");
    ASSERT_EQ(run(in, out, RS_FMT_LAS), 0);
    ASSERT_EQ(run(in, ply, RS_FMT_PLY_BIN), 0);
    check_las_output(in, out, ply, crs, evlr);
}

/* The writer's warnings, kept for the checks. */
static char warned[600];
static int warn_count;
static void on_warning(void *user, const char *msg)
{
    (void)user;
    snprintf(warned, sizeof warned, "%s", msg);
    warn_count++;
}

/* Points from a non-LAS source: scale 0.0001 and whole-unit offsets; an extent beyond 2^32 * 0.0001
 * gets the finest power of ten that fits (0.001 for 1e6), with a warning naming it. */
static void test_las_scale_from_extent(void)
{
    const double spans[2] = {100.0, 1e6}, want[2] = {1e-4, 1e-3};
    for (int t = 0; t < 2; t++) {
        double xyz[3 * 50];
        float nrm[3 * 50];
        for (int i = 0; i < 50; i++)
            for (int k = 0; k < 3; k++) {
                xyz[3 * i + k] = 1234.56789 + spans[t] * sin(1.0 + i * 0.7 + k);
                nrm[3 * i + k] = (float)(k == 2);
            }
        const char *path = rs_test_tmp("pts.las");
        rs_writer *w;
        ASSERT_EQ(rs_writer_open(rs_test_ctx(), &w, path, RS_FMT_LAS, RS_CONTENT_POINTS, 0, NULL), 0);
        rs_writer_set_warning(w, on_warning, NULL);
        warn_count = 0;
        ASSERT_EQ(rs_writer_points(w, xyz, nrm, 50), 0);
        ASSERT_EQ(rs_writer_finish(w), 0);
        ASSERT_EQ(warn_count, t);
        if (t) ASSERT_TRUE(strstr(warned, "pts.las: LAS scale 0.001 used (the extent") != NULL);
        size_t len = 0;
        unsigned char *b = read_bytes(path, &len);
        ASSERT_TRUE(b && len == 375 + 54 + 3 * 192 + 50 * (30 + 12));
        for (int k = 0; k < 3; k++) {
            ASSERT_TRUE(led(b + 131 + 8 * k) == want[t]);
            ASSERT_TRUE(led(b + 155 + 8 * k) == floor(led(b + 155 + 8 * k)));
        }
        free(b);
        double *got = NULL;
        float *gn = NULL;
        int has_normals = 0;
        ASSERT_EQ(read_all(path, &got, &gn, &has_normals), 50);
        ASSERT_TRUE(has_normals);
        for (int i = 0; i < 150; i++) {
            ASSERT_NEAR(got[i], xyz[i], 0.5 * want[t] * (1 + 1e-6));
            ASSERT_TRUE(gn[i] == nrm[i]);
        }
        free(got);
        free(gn);
    }
}

/* Points with attributes: LAS names to their fields (format 8 for red green blue nir), the others to
 * extra bytes; read back as the same attributes; the by-return counts from return_number. */
static void test_las_attributes(void)
{
    static const char *const names[] = {"red", "green", "blue", "nir", "intensity", "classification", "return_number",
                                        "number_of_returns", "gps_time", "foo", "bar"};
    rs_attr_schema s;
    memset(&s, 0, sizeof s);
    for (int i = 0; i < 11; i++)
        ASSERT_EQ(rs_attr_add(&s, names[i], i == 5 || i == 6 || i == 7 ? RS_ATTR_MAJORITY : RS_ATTR_MEAN,
                              i == 8 || i == 10 ? RS_ATTR_F64 : RS_ATTR_F32), 0);
    double xyz[3 * 10];
    float nrm[3 * 10];
    unsigned char rows[10][64];
    ASSERT_TRUE(s.stride <= sizeof rows[0]);
    for (int p = 0; p < 10; p++) {
        for (int k = 0; k < 3; k++) xyz[3 * p + k] = p + 0.1 * k, nrm[3 * p + k] = (float)(k == 2);
        const double v[11] = {p * 20, 255 - p, 7, 100 + p, 1000 * p, p % 3 + 1, p % 4 + 1, 4, 4e8 + p * 0.125, p * 0.5, 1e10 + p};
        for (int i = 0; i < 11; i++) rs_attr_set(&s, rows[p], (unsigned)i, v[i]);
    }
    unsigned char packed[10 * 64];
    for (int p = 0; p < 10; p++) memcpy(packed + (size_t)p * s.stride, rows[p], s.stride);
    const char *path = rs_test_tmp("attrs.las");
    rs_writer *w;
    ASSERT_EQ(rs_writer_open(rs_test_ctx(), &w, path, RS_FMT_LAS, RS_CONTENT_POINTS, 10, NULL), 0);
    ASSERT_EQ(rs_writer_set_attributes(w, &s), 0);
    ASSERT_EQ(rs_writer_points_attrs(w, xyz, nrm, packed, 10), 0);
    ASSERT_EQ(rs_writer_finish(w), 0);
    size_t len = 0;
    unsigned char *b = read_bytes(path, &len);
    ASSERT_TRUE(b && b[104] == 8 && le16(b + 105) == 38 + 12 + 4 + 8);
    ASSERT_EQ(le64(b + 255), 3);   /* return numbers 1 2 3 4 1 2 3 4 1 2 */
    ASSERT_EQ(le64(b + 263), 3);
    ASSERT_EQ(le64(b + 271), 2);
    ASSERT_EQ(le64(b + 279), 2);
    free(b);
    rs_reader *r = NULL;
    ASSERT_EQ(rs_reader_open(rs_test_ctx(), &r, path), 0);
    const rs_attr_schema *g = rs_reader_attributes(r);
    double back[30];
    unsigned char got[10 * 128];
    size_t n = 0;
    ASSERT_TRUE(g->stride <= 128);
    ASSERT_EQ(rs_reader_read_attrs(r, back, NULL, got, 10, &n), 0);
    ASSERT_EQ(n, 10);
    for (int p = 0; p < 10; p++)
        for (int i = 0; i < 11; i++) {
            int j = rs_attr_find(g, names[i]);
            ASSERT_TRUE(j >= 0);
            ASSERT_TRUE(g->attr[j].kind == s.attr[i].kind);
            ASSERT_NEAR(rs_attr_get(g, got + (size_t)p * g->stride, (unsigned)j), rs_attr_get(&s, rows[p], (unsigned)i), 1e-9);
        }
    rs_reader_free(r);
}

/* Points without normals: format 6 records of 30 bytes, no extra-bytes record. */
static void test_las_points_plain(void)
{
    double xyz[9] = {1, 2, 3, 4, 5, 6, 7, 8, 9.00005};
    const char *path = rs_test_tmp("plain.las");
    rs_writer *w;
    ASSERT_EQ(rs_writer_open(rs_test_ctx(), &w, path, RS_FMT_LAS, RS_CONTENT_POINTS, 3, NULL), 0);
    rs_writer_set_normals(w, 0);
    ASSERT_EQ(rs_writer_points(w, xyz, NULL, 3), 0);
    ASSERT_EQ(rs_writer_finish(w), 0);
    size_t len = 0;
    unsigned char *b = read_bytes(path, &len);
    ASSERT_TRUE(b && len == 375 + 3 * 30 && le32(b + 100) == 0 && le16(b + 105) == 30 && le64(b + 247) == 3);
    free(b);
    double *got = NULL;
    float *gn = NULL;
    int has_normals = 1;
    ASSERT_EQ(read_all(path, &got, &gn, &has_normals), 3);
    ASSERT_TRUE(!has_normals && fabs(got[8] - 9.00005) <= 0.5e-4 + 1e-12);
    free(got);
    free(gn);
}

/* A span of 1e15 from a non-LAS source: the scale coarsens to the power of ten that fits (1e6). */
static void test_las_coarse_scale(void)
{
    double xyz[6] = {0, 0, 0, 1e15, 0, 0};
    const char *path = rs_test_tmp("far.las");
    rs_writer *w;
    ASSERT_EQ(rs_writer_open(rs_test_ctx(), &w, path, RS_FMT_LAS, RS_CONTENT_POINTS, 0, NULL), 0);
    ASSERT_EQ(rs_writer_points(w, xyz, NULL, 2), 0);
    ASSERT_EQ(rs_writer_finish(w), 0);     /* a coarser scale fits them: 1e15 / 2^31 -> 1e6 */
    size_t len = 0;
    unsigned char *b = read_bytes(path, &len);
    ASSERT_TRUE(b && led(b + 131) == 1e6);
    free(b);
    unlink(path);
}

/* Load path; 1 if it loaded with finite values, 0 if it failed with a message, -1 otherwise. */
static int load_checked(const char *path, int *status)
{
    rs_cloud c;
    *status = rs_cloud_load(rs_test_ctx(), path, &c);
    if (*status < 0) return rs_ctx_last_error(rs_test_ctx())[0] ? 0 : -1;
    int ok = 1;
    for (size_t i = 0; i < 3 * c.count; i++) ok &= isfinite(c.xyz[i]) && (!c.normals || isfinite(c.normals[i]));
    rs_cloud_free(&c);
    return ok ? 1 : -1;
}

/* The reader's VLR, extra-bytes and EVLR paths on broken files: every prefix of a LAS 1.4 file with
 * VLRs and an EVLR, and of a LAS output (extra-bytes normals), fails with a message; every byte of
 * their headers, VLRs, first record and EVLRs set to 0xff or flipped loads finite values or fails cleanly
 * (except the scale and offset bytes: a scale of 1e300 giving infinite coordinates is the header
 * validation's case, issue 12). */
static void test_las_reader_hostile(void)
{
    size_t size[2], crs[2], ev[2];
    unsigned char *seed[2];
    seed[0] = make_las14(40, &size[0], crs, ev);
    const char *path = rs_test_tmp("hostile.las");
    double xyz[3 * 40];
    float nrm[3 * 40];
    for (int i = 0; i < 120; i++) xyz[i] = 0.37 * i, nrm[i] = (float)(i % 3 == 2);
    rs_writer *w;
    ASSERT_EQ(rs_writer_open(rs_test_ctx(), &w, path, RS_FMT_LAS, RS_CONTENT_POINTS, 0, NULL), 0);
    ASSERT_EQ(rs_writer_points(w, xyz, nrm, 40), 0);
    ASSERT_EQ(rs_writer_finish(w), 0);
    seed[1] = read_bytes(path, &size[1]);
    for (int s = 0; s < 2; s++) {
        int st;
        write_bytes(path, seed[s], size[s]);
        ASSERT_EQ(load_checked(path, &st), 1);
        /* inside the point records after the first, every 5th prefix and no mutation: the same code */
        size_t data_at = le32(seed[s] + 96), rl = le16(seed[s] + 105), points_end = data_at + 40 * rl;
        for (size_t k = 0; k < size[s]; k += k > data_at + rl && k < points_end ? 5 : 1) {
            write_bytes(path, seed[s], k);
            ASSERT_EQ(load_checked(path, &st), 0);
            ASSERT_TRUE(st == RS_ETRUNCATED || st == RS_EFORMAT);
        }
        unsigned char *b = malloc(size[s]);
        for (size_t k = 0; k < size[s]; k = k + 1 == data_at + rl ? points_end : k + 1)
            for (int m = 0; m < 2 && (k < 131 || k >= 179); m++) {   /* scale, offset: issue 12's header checks */
                memcpy(b, seed[s], size[s]);
                b[k] = m == 0 ? 0xff : (unsigned char)(b[k] ^ 0x55);
                write_bytes(path, b, size[s]);
                ASSERT_TRUE(load_checked(path, &st) >= 0);
            }
        free(b);
        free(seed[s]);
    }
    unlink(path);
}

int main(int argc, char **argv)
{
    RUN_TEST(test_las14_in_las_out);
    RUN_TEST(test_autzen_las_out);
    RUN_TEST(test_las_scale_from_extent);
    RUN_TEST(test_las_points_plain);
    RUN_TEST(test_las_attributes);
    RUN_TEST(test_las_coarse_scale);
    RUN_TEST(test_las_reader_hostile);
    return rs_test_finish(argv[0]);
}
