/* test_text.c - text layouts of the XYZ reader: a first line naming the columns (plain, CloudCompare's
 * "//X,Y,Z", PDAL's quoted names, any order), PTS (count lines, several sections), declared columns
 * (rs_reader_open_columns), 7 columns without names read as x y z + ignored attributes (never as
 * normals), 6 without names as x y z nx ny nz (a unit normal checked), lines fitting no layout, a
 * UTF-8 BOM, normals beyond the float range; and autzen_trim.las exported as 7-column, PTS and named
 * text gives the splats of the LAS. */
#include <stdint.h>
#include <sys/stat.h>
#include <unistd.h>

#include "test.h"

static const char *write_text(const char *name, const char *text)
{
    const char *path = rs_test_tmp(name);
    FILE *f = fopen(path, "wb");
    if (!f) abort();
    fputs(text, f);
    fclose(f);
    return path;
}

/* Load text (columns declared if not NULL) into c; returns the count or the status, err = message. */
static long load_text(const char *text, const char *columns, rs_cloud *c, char *err, size_t size)
{
    const char *path = write_text("t.xyz", text);
    rs_reader *r;
    memset(c, 0, sizeof *c);
    err[0] = 0;
    int rc = rs_reader_open_columns(rs_test_ctx(), &r, path, columns);
    if (rc == 0) {
        size_t cap = 64, n = 0, got = 0;
        c->xyz = calloc(3 * cap, sizeof(double));
        c->normals = calloc(3 * cap, sizeof(float));
        while ((rc = rs_reader_read(r, c->xyz + 3 * n, c->normals + 3 * n, cap - n, &got)) == 0 && got) n += got;
        c->count = n;
        if (!rs_reader_has_normals(r)) free(c->normals), c->normals = NULL;
        rs_reader_free(r);
    }
    if (rc < 0) {
        snprintf(err, size, "%s", rs_ctx_last_error(rs_test_ctx()));
        rs_cloud_free(c);
        return rc;
    }
    return (long)c->count;
}

static int xyz_is(const rs_cloud *c, const double *want, size_t n)
{
    if (c->count != n) return 0;
    for (size_t i = 0; i < 3 * n; i++)
        if (c->xyz[i] != want[i]) return 0;
    return 1;
}

static void test_named_columns(void)
{
    char err[512];
    rs_cloud c;
    const double p2[6] = {1, 2, 3, 4, 5, 6};
    ASSERT_EQ(load_text("x y z nx ny nz red green blue intensity\n1 2 3 0 0 1 9 9 9 7\n4 5 6 0 1 0 9 9 9 7\n",
                        NULL, &c, err, sizeof err), 2);
    ASSERT_TRUE(xyz_is(&c, p2, 2) && c.normals && c.normals[2] == 1 && c.normals[4] == 1);
    rs_cloud_free(&c);
    /* CloudCompare: "//" and commas, colour before the normals */
    ASSERT_EQ(load_text("//X,Y,Z,R,G,B,Nx,Ny,Nz\n1,2,3,255,0,0,0,0,1\n4,5,6,0,255,0,1,0,0\n", NULL, &c, err, sizeof err), 2);
    ASSERT_TRUE(xyz_is(&c, p2, 2) && c.normals && c.normals[2] == 1 && c.normals[3] == 1);
    rs_cloud_free(&c);
    ASSERT_EQ(load_text("// X Y Z Nx Ny Nz\n1 2 3 0 0 1\n4 5 6 1 0 0\n", NULL, &c, err, sizeof err), 2);
    ASSERT_TRUE(xyz_is(&c, p2, 2) && c.normals && c.normals[2] == 1 && c.normals[3] == 1);
    rs_cloud_free(&c);
    /* PDAL: quoted names, no normals: columns 4-6 are not read as normals */
    ASSERT_EQ(load_text("\"X\",\"Y\",\"Z\",\"Intensity\",\"ReturnNumber\",\"Classification\"\n1,2,3,50,1,2\n4,5,6,60,1,2\n",
                        NULL, &c, err, sizeof err), 2);
    ASSERT_TRUE(xyz_is(&c, p2, 2) && c.normals == NULL);
    rs_cloud_free(&c);
    /* any order */
    ASSERT_EQ(load_text("intensity z y x\n7 3 2 1\n7 6 5 4\n", NULL, &c, err, sizeof err), 2);
    ASSERT_TRUE(xyz_is(&c, p2, 2) && c.normals == NULL);
    rs_cloud_free(&c);
    /* a named layout needs its columns on every line; a line of names without x y z is skipped */
    ASSERT_EQ(load_text("intensity x y z\n7 1 2 3\n7 4 5\n", NULL, &c, err, sizeof err), RS_EFORMAT);
    ASSERT_TRUE(strstr(err, "line 3: expected 4 numbers") != NULL);
    ASSERT_EQ(load_text("x y nz\n1 2 3\n", NULL, &c, err, sizeof err), RS_EFORMAT);
    ASSERT_TRUE(strstr(err, "line 1: names ") != NULL);
    ASSERT_EQ(load_text("Easting Northing Height\n1 2 3\n4 5 6\n", NULL, &c, err, sizeof err), 2);
    rs_cloud_free(&c);
}

static void test_pts(void)
{
    char err[512];
    rs_cloud c;
    const double p3[9] = {1, 2, 3, 4, 5, 6, 7, 8, 9};
    ASSERT_EQ(load_text("3\n1 2 3 -120 255 0 0\n4 5 6 30 0 255 0\n7 8 9 0 0 0 255\n", NULL, &c, err, sizeof err), 3);
    ASSERT_TRUE(xyz_is(&c, p3, 3) && c.normals == NULL);
    rs_cloud_free(&c);
    /* two sections (several scans in one file); x y z intensity only */
    ASSERT_EQ(load_text("2\n1 2 3 5\n4 5 6 5\n1\n7 8 9 5\n", NULL, &c, err, sizeof err), 3);
    ASSERT_TRUE(xyz_is(&c, p3, 3) && c.normals == NULL);
    rs_cloud_free(&c);
    /* a count that lies */
    ASSERT_EQ(load_text("4\n1 2 3 5 1 1 1\n4 5 6 5 1 1 1\n", NULL, &c, err, sizeof err), RS_EFORMAT);
    ASSERT_TRUE(strstr(err, "the PTS count on line 1 says 4 points, the section holds 2") != NULL);
    ASSERT_EQ(load_text("1\n1 2 3 5 1 1 1\n4 5 6 5 1 1 1\n", NULL, &c, err, sizeof err), RS_EFORMAT);
}

static void test_declared_columns(void)
{
    char err[512];
    rs_cloud c;
    const double p2[6] = {1, 2, 3, 4, 5, 6};
    ASSERT_EQ(load_text("1 2 3 0 0 1 9\n4 5 6 0 1 0 9\n", "x,y,z,nx,ny,nz,intensity", &c, err, sizeof err), 2);
    ASSERT_TRUE(xyz_is(&c, p2, 2) && c.normals && c.normals[2] == 1);
    rs_cloud_free(&c);
    /* declared without normals: 6 numbers are not normals; a first line of names is skipped */
    ASSERT_EQ(load_text("a b c d e f\n1 2 3 0 0 1\n4 5 6 0 1 0\n", "x,y,z,red,green,blue", &c, err, sizeof err), 2);
    ASSERT_TRUE(xyz_is(&c, p2, 2) && c.normals == NULL);
    rs_cloud_free(&c);
    ASSERT_EQ(load_text("3 9 2 1\n6 9 5 4\n", "z,intensity,y,x", &c, err, sizeof err), 2);
    ASSERT_TRUE(xyz_is(&c, p2, 2));
    rs_cloud_free(&c);
    /* with a PTS count line */
    ASSERT_EQ(load_text("2\n1 2 3 10 1 1 1\n4 5 6 10 1 1 1\n", "x,y,z,intensity,red,green,blue", &c, err, sizeof err), 2);
    rs_cloud_free(&c);
    ASSERT_EQ(load_text("1 2 3\n", "x,y,intensity", &c, err, sizeof err), RS_EFORMAT);
    ASSERT_TRUE(strstr(err, "--columns: names some of x y z") != NULL);
    ASSERT_EQ(load_text("1 2 3 4\n", "x,y,z,nx", &c, err, sizeof err), RS_EFORMAT);
    ASSERT_EQ(load_text("1 2 3\n", "x,y,z,z", &c, err, sizeof err), RS_EFORMAT);
    ASSERT_TRUE(strstr(err, "column 'z' named twice") != NULL);
    ASSERT_EQ(load_text("1 2 3\n", "x,y,z,intensity", &c, err, sizeof err), RS_EFORMAT);
    ASSERT_TRUE(strstr(err, "line 1: expected 4 numbers") != NULL);
    ASSERT_EQ(load_text("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n", "x,y,z", &c, err,
                        sizeof err), RS_EPARAM);
    ASSERT_TRUE(strstr(err, "--columns given, but the input is ply") != NULL);
}

static void test_unnamed_layouts(void)
{
    char err[512];
    rs_cloud c;
    const double p2[6] = {1, 2, 3, 4, 5, 6};
    /* 7 columns, the usual LiDAR export x y z intensity r g b: never normals */
    ASSERT_EQ(load_text("1 2 3 250 255 128 0\n4 5 6 17 3 2 1\n", NULL, &c, err, sizeof err), 2);
    ASSERT_TRUE(xyz_is(&c, p2, 2) && c.normals == NULL);
    rs_cloud_free(&c);
    ASSERT_EQ(load_text("1 2 3 0 0 1 5 5 5\n4 5 6 0 0 1 5 5 5\n", NULL, &c, err, sizeof err), 2);
    ASSERT_TRUE(c.normals == NULL);
    rs_cloud_free(&c);
    /* 6 columns: x y z nx ny nz, as always; columns 4-6 that are no unit normal fit no layout */
    ASSERT_EQ(load_text("1 2 3 0 0.6 0.8\n4 5 6 1 0 0\n", NULL, &c, err, sizeof err), 2);
    ASSERT_TRUE(c.normals && c.normals[1] == 0.6f && c.normals[3] == 1);
    rs_cloud_free(&c);
    ASSERT_EQ(load_text("1 2 3 255 0 0\n4 5 6 0 255 0\n", NULL, &c, err, sizeof err), RS_EFORMAT);
    ASSERT_TRUE(strstr(err, "line 1: 6 numbers without column names") && strstr(err, "(tried: ") && strstr(err, "PTS"));
    ASSERT_EQ(load_text("# two\n1 2\n", NULL, &c, err, sizeof err), RS_EFORMAT);
    ASSERT_TRUE(strstr(err, "line 2: 2 numbers fit no layout (tried: a first line naming x y z") != NULL);
}

static void test_bom_and_float_range(void)
{
    char err[512];
    rs_cloud c;
    const double p2[6] = {1, 2, 3, 4, 5, 6};
    /* before: the BOM made line 1 a "header" and its point was lost */
    ASSERT_EQ(load_text("\xEF\xBB\xBF" "1 2 3\n4 5 6\n", NULL, &c, err, sizeof err), 2);
    ASSERT_TRUE(xyz_is(&c, p2, 2));
    rs_cloud_free(&c);
    ASSERT_EQ(load_text("\xEF\xBB\xBF" "x,y,z,nx,ny,nz\n1,2,3,0,0,1\n4,5,6,0,0,1\n", NULL, &c, err, sizeof err), 2);
    ASSERT_TRUE(xyz_is(&c, p2, 2) && c.normals != NULL);
    rs_cloud_free(&c);
    /* before: the normal became inf */
    ASSERT_EQ(load_text("1 2 3 0 0 1\n4 5 6 1e300 0 0\n", NULL, &c, err, sizeof err), RS_ERANGE);
    ASSERT_TRUE(strstr(err, "line 2: normal component 1e+300 beyond the float range") != NULL);
    ASSERT_EQ(load_text("x y z nx ny nz\n1 2 3 0 -1e39 0\n", NULL, &c, err, sizeof err), RS_ERANGE);
    ASSERT_TRUE(strstr(err, "line 2: normal") != NULL);
}

/* ---- autzen exported as text ------------------------------------------------------------------- */

static uint32_t le32(const unsigned char *s)
{
    return (uint32_t)s[0] | (uint32_t)s[1] << 8 | (uint32_t)s[2] << 16 | (uint32_t)s[3] << 24;
}
static unsigned le16(const unsigned char *s) { return (unsigned)(s[0] | s[1] << 8); }

/* autzen_trim.las (point format 3) as text: coordinates through rs_reader, intensity and RGB from the
 * records; style 0: 7 columns, 1: PTS, 2: named columns (CloudCompare). Returns the point count. */
static size_t export_text(const char *las, const char *out, int style)
{
    FILE *f = fopen(las, "rb");
    if (!f) return 0;
    unsigned char h[227];
    if (fread(h, 1, sizeof h, f) != sizeof h || h[104] != 3) return fclose(f), 0;
    size_t rl = le16(h + 105), n = le32(h + 107);
    unsigned char *rec = malloc(rl * n);
    fseek(f, (long)le32(h + 96), SEEK_SET);
    size_t got = fread(rec, rl, n, f);
    fclose(f);
    rs_cloud c;
    FILE *o = fopen(out, "w");
    if (got != n || !o || rs_cloud_load(rs_test_ctx(), las, &c) < 0 || c.count != n) abort();
    if (style == 1) fprintf(o, "%zu\n", n);
    if (style == 2) fprintf(o, "//X,Y,Z,Intensity,R,G,B\n");
    for (size_t i = 0; i < n; i++) {
        const unsigned char *r = rec + i * rl;
        fprintf(o, style == 2 ? "%.17g,%.17g,%.17g,%u,%u,%u,%u\n" : "%.17g %.17g %.17g %u %u %u %u\n",
                c.xyz[3 * i], c.xyz[3 * i + 1], c.xyz[3 * i + 2], le16(r + 12), le16(r + 28) >> 8,
                le16(r + 30) >> 8, le16(r + 32) >> 8);
    }
    fclose(o);
    rs_cloud_free(&c);
    free(rec);
    return n;
}

/* in -> out at the defaults, carrying the attributes attrs (NULL: all). */
static int resample(const char *in, const char *out, const char *attrs)
{
    rs_stream_opts o = rs_stream_opts_default();
    o.memory_bytes = 256u << 20;
    o.attributes = attrs;
    int rc = rs_stream_run(rs_test_ctx(), in, out, &o, NULL);
    if (rc < 0) fprintf(stderr, "%s\n", rs_ctx_last_error(rs_test_ctx()));
    return rc;
}

/* Splats of b that have no centre of a within tol (brute force, small sets). */
static size_t unmatched(const rs_splat *a, size_t na, const rs_splat *b, size_t nb, double tol)
{
    size_t miss = 0;
    for (size_t j = 0; j < nb; j++) {
        int hit = j < na && fabs(a[j].center[0] - b[j].center[0]) <= tol &&
                  fabs(a[j].center[1] - b[j].center[1]) <= tol && fabs(a[j].center[2] - b[j].center[2]) <= tol;
        for (size_t i = 0; !hit && i < na; i++)
            hit = fabs(a[i].center[0] - b[j].center[0]) <= tol && fabs(a[i].center[1] - b[j].center[1]) <= tol &&
                  fabs(a[i].center[2] - b[j].center[2]) <= tol;
        miss += !hit;
    }
    return miss;
}

static void test_autzen_text_export(void)
{
    const char *las = rs_test_data("lidar/autzen_trim.las");
    if (!las) SKIP("autzen_trim.las absent");
    const char *ref = rs_test_tmp("autzen_las.ply");
    /* the LAS with what the text carries: its classification would keep the splats class-pure */
    ASSERT_EQ(resample(las, ref, "intensity,rgb"), 0);
    rs_splat *a = NULL;
    long na = rs_test_read_splats(ref, &a);
    ASSERT_TRUE(na > 1000);
    rs_cloud c;
    ASSERT_TRUE(rs_cloud_load(rs_test_ctx(), las, &c) == 0);
    double lo[3] = {HUGE_VAL, HUGE_VAL, HUGE_VAL}, hi[3] = {-HUGE_VAL, -HUGE_VAL, -HUGE_VAL};
    for (size_t i = 0; i < 3 * c.count; i++) lo[i % 3] = fmin(lo[i % 3], c.xyz[i]), hi[i % 3] = fmax(hi[i % 3], c.xyz[i]);
    rs_cloud_free(&c);
    double diag = sqrt((hi[0] - lo[0]) * (hi[0] - lo[0]) + (hi[1] - lo[1]) * (hi[1] - lo[1]) + (hi[2] - lo[2]) * (hi[2] - lo[2]));
    const char *names[3] = {"autzen7.xyz", "autzen.pts", "autzen_cc.txt"};
    for (int style = 0; style < 3; style++) {
        const char *txt = rs_test_tmp(names[style]), *out = rs_test_tmp("autzen_txt.ply");
        ASSERT_EQ(export_text(las, txt, style), 110000);
        ASSERT_EQ(resample(txt, out, NULL), 0);
        rs_splat *b = NULL;
        long nb = rs_test_read_splats(out, &b);
        ASSERT_TRUE(fabs((double)(nb - na)) <= 0.005 * (double)na);
        ASSERT_EQ(unmatched(a, (size_t)na, b, (size_t)nb, 1e-6 * diag), 0);
        free(b);
        unlink(txt);
    }
    free(a);
}

int main(int argc, char **argv)
{
    RUN_TEST(test_named_columns);
    RUN_TEST(test_pts);
    RUN_TEST(test_declared_columns);
    RUN_TEST(test_unnamed_layouts);
    RUN_TEST(test_bom_and_float_range);
    RUN_TEST(test_autzen_text_export);
    return rs_test_finish(argv[0]);
}
