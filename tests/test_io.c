/* test_io.c - the I/O layer: writer -> reader round trips (PLY ascii / LE / BE, XYZ; points and splats),
 * truncation sweeps, lying headers, bad types and numbers, element order, list properties, XYZ and OBJ
 * variants, LAS, zstd input, stdin/stdout through pipes, temporary-file hygiene, and the shared data. */
#include <dirent.h>
#include <stdint.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>
#include <zstd.h>

#include "io/io.h"
#include "resplat_tools.h"
#include "test.h"

/* A new empty directory under the run's temporary directory, and a file name inside it. */
static const char *fresh_file(const char *dir, const char *name, char *out, int size)
{
    const char *d = rs_test_tmp(dir);
    mkdir(d, 0700);
    snprintf(out, (size_t)size, "%.400s/%.64s", d, name);
    return out;
}

static void write_bytes(const char *path, const void *data, size_t n)
{
    FILE *f = fopen(path, "wb");
    if (!f) abort();
    if (n) fwrite(data, 1, n, f);
    fclose(f);
}

/* Whole file into a malloc'd buffer (NUL-terminated); *n = length. */
static char *read_bytes(const char *path, size_t *n)
{
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    long len = ftell(f);
    fseek(f, 0, SEEK_SET);
    char *b = malloc((size_t)len + 1);
    *n = fread(b, 1, (size_t)len, f);
    b[*n] = '\0';
    fclose(f);
    return b;
}

/* Number of entries in dir other than . and .. */
static int dir_entries(const char *dir)
{
    DIR *d = opendir(dir);
    int n = 0;
    struct dirent *e;
    if (!d) return -1;
    while ((e = readdir(d)))
        if (strcmp(e->d_name, ".") && strcmp(e->d_name, "..")) n++;
    closedir(d);
    return n;
}

/* n random points with full-precision doubles and unit-ish float normals. */
static void make_points(double *xyz, float *nrm, size_t n, unsigned long long seed)
{
    for (size_t i = 0; i < 3 * n; i++) {
        xyz[i] = (rs_test_rand(&seed) - 0.5) * 1e6;
        nrm[i] = (float)(rs_test_rand(&seed) * 2 - 1);
    }
}

/* The context of every test here (made on first use, freed at the end of main). */
/* Load path into *c and return its point count, or the negative status (*c untouched). */
static long load(const char *path, rs_cloud *c)
{
    int rc = rs_cloud_load(rs_test_ctx(), path, c);
    return rc < 0 ? rc : (long)c->count;
}

/* Load and return only the status/count, freeing the arrays. */
static long load_count(const char *path)
{
    rs_cloud c;
    long n = load(path, &c);
    if (n >= 0) rs_cloud_free(&c);
    return n;
}

/* Load n bytes of data from stdin through a pipe (n below the pipe's 64 kB buffer: the input's size
 * is then unknown to the reader); the status in *rc and, on failure, the message in err. */
static void load_piped(const void *data, size_t n, int *rc, char *err, size_t size)
{
    int fds[2];
    if (pipe(fds) != 0 || write(fds[1], data, n) != (ssize_t)n) abort();
    close(fds[1]);
    int saved = dup(0);
    dup2(fds[0], 0);
    close(fds[0]);
    rs_cloud c;
    *rc = rs_cloud_load(rs_test_ctx(), "-", &c);
    if (*rc == 0) rs_cloud_free(&c);
    snprintf(err, size, "%s", *rc < 0 ? rs_ctx_last_error(rs_test_ctx()) : "");
    dup2(saved, 0);
    close(saved);
}

/* Load path; the status in *rc and, on failure, the message of the context in err. */
static void load_err(const char *path, int *rc, char *err, size_t size)
{
    rs_cloud c;
    *rc = rs_cloud_load(rs_test_ctx(), path, &c);
    if (*rc == 0) rs_cloud_free(&c);
    snprintf(err, size, "%s", *rc < 0 ? rs_ctx_last_error(rs_test_ctx()) : "");
}

/* rs_mesh_load with the message of a failure copied to err. */
static int mesh_load(const char *path, rs_mesh *m, char *err, size_t size)
{
    int rc = rs_mesh_load(rs_test_ctx(), path, m);
    snprintf(err, size, "%s", rc < 0 ? rs_ctx_last_error(rs_test_ctx()) : "");
    return rc;
}

/* ---- round trips ------------------------------------------------------------------------------ */

static void points_round_trip(rs_format fmt, uint64_t hint, int with_normals)
{
    enum { N = 3000 };
    static double xyz[3 * N];
    static float nrm[3 * N];
    make_points(xyz, nrm, N, 42 + fmt);
    char path[600], dir[600];
    snprintf(dir, sizeof dir, "rt%d", (int)fmt);
    fresh_file(dir, "rt.ply", path, (int)sizeof path);
    rs_writer *w;
    ASSERT_EQ(rs_writer_open(rs_test_ctx(), &w, path, fmt, RS_CONTENT_POINTS, hint ? N : 0, NULL), 0);
    rs_writer_set_normals(w, with_normals);
    ASSERT_EQ(rs_writer_points(w, xyz, nrm, 1000), 0);
    ASSERT_EQ(rs_writer_points(w, xyz + 3000, nrm + 3000, N - 1000), 0);
    ASSERT_EQ(rs_writer_finish(w), 0);
    rs_cloud back;
    ASSERT_EQ(load(path, &back), N);
    ASSERT_TRUE(memcmp(back.xyz, xyz, sizeof xyz) == 0);
    if (with_normals) ASSERT_TRUE(back.normals && memcmp(back.normals, nrm, sizeof nrm) == 0);
    else ASSERT_TRUE(back.normals == NULL);
    rs_cloud_free(&back);
    ASSERT_TRUE(back.xyz == NULL && back.normals == NULL && back.count == 0);   /* zeroed */
    ASSERT_EQ(dir_entries(rs_test_tmp(dir)), 1); /* no temporary left beside it */
    unlink(path);
}

static void test_points_ascii(void) { points_round_trip(RS_FMT_PLY_ASCII, 0, 1); points_round_trip(RS_FMT_PLY_ASCII, 1, 0); }
static void test_points_le(void) { points_round_trip(RS_FMT_PLY_BIN, 0, 1); points_round_trip(RS_FMT_PLY_BIN, 1, 0); }
static void test_points_be(void) { points_round_trip(RS_FMT_PLY_BE, 0, 1); points_round_trip(RS_FMT_PLY_BE, 1, 1); }
static void test_points_xyz(void) { points_round_trip(RS_FMT_XYZ, 0, 1); points_round_trip(RS_FMT_XYZ, 1, 0); }

static void make_splats(rs_splat *s, size_t n)
{
    unsigned long long seed = 7;
    for (size_t i = 0; i < n; i++) {
        memset(&s[i], 0, sizeof s[i]);
        for (int k = 0; k < 3; k++) {
            s[i].center[k] = rs_test_gauss(&seed) * 1e5;
            s[i].normal[k] = (float)rs_test_gauss(&seed);
            s[i].major[k] = (float)rs_test_gauss(&seed);
        }
        s[i].radius = s[i].axis_major = (float)rs_test_rand(&seed);
        s[i].axis_minor = s[i].radius / 2;
        s[i].k1 = 1.5f;
        s[i].k2 = -0.25f;
        s[i].point_count = (uint32_t)i * 1000003u;
    }
}

/* 1 if every field of a and b is equal (the struct's padding aside). */
static int same_splat(const rs_splat *a, const rs_splat *b)
{
    int same = a->radius == b->radius && a->axis_major == b->axis_major && a->axis_minor == b->axis_minor &&
               a->k1 == b->k1 && a->k2 == b->k2 && a->point_count == b->point_count;
    for (int k = 0; k < 3; k++)
        same &= a->center[k] == b->center[k] && a->normal[k] == b->normal[k] && a->major[k] == b->major[k];
    return same;
}

/* rs_splats_load gives back the n splats s written to path, every field exact; an XYZ file is not a
 * splat PLY (1, nothing allocated). */
static void splats_load_back(const char *path, rs_format fmt, const rs_splat *s, size_t n)
{
    rs_splat *back = NULL;
    size_t count = 0;
    int rc = rs_splats_load(rs_test_ctx(), path, &back, &count);
    if (fmt == RS_FMT_XYZ) {
        ASSERT_EQ(rc, 1);
        ASSERT_TRUE(back == NULL);
        return;
    }
    ASSERT_EQ(rc, 0);
    ASSERT_EQ(count, n);
    size_t same = 0;
    for (size_t i = 0; i < n; i++) same += (size_t)same_splat(&back[i], &s[i]);
    ASSERT_EQ(same, n);
    rs_splats_free(back);
}

static void splats_round_trip(rs_format fmt)
{
    enum { N = 500 };
    static rs_splat s[N];
    make_splats(s, N);
    const char *path = rs_test_tmp("splats.ply");
    rs_writer *w;
    ASSERT_EQ(rs_writer_open(rs_test_ctx(), &w, path, fmt, RS_CONTENT_SPLATS, 0, NULL), 0);
    ASSERT_EQ(rs_writer_splats(w, s, N), 0);
    ASSERT_EQ(rs_writer_finish(w), 0);
    rs_cloud c;
    ASSERT_EQ(load(path, &c), N);
    int same = c.normals != NULL;
    for (size_t i = 0; same && i < N; i++)
        for (int k = 0; k < 3; k++)
            same &= c.xyz[3 * i + k] == s[i].center[k] && c.normals[3 * i + k] == s[i].normal[k];
    rs_cloud_free(&c);
    ASSERT_TRUE(same);
    size_t len;
    char *text = read_bytes(path, &len);
    ASSERT_TRUE(text != NULL);
    if (fmt != RS_FMT_XYZ) {
        ASSERT_TRUE(strstr(text, "property double x\n") && strstr(text, "property float radius\n"));
        ASSERT_TRUE(strstr(text, "property float scalar_k2\n") && strstr(text, "property int scalar_count\n"));
        ASSERT_TRUE(strstr(text, "element vertex 500\n") != NULL);
    }
    if (fmt == RS_FMT_PLY_ASCII) ASSERT_TRUE(strstr(text, " 499001497\n") != NULL); /* last count */
    if (fmt == RS_FMT_PLY_BIN) ASSERT_EQ(len - (size_t)(strstr(text, "end_header\n") + 11 - text), 72 * N);
    free(text);
    splats_load_back(path, fmt, s, N);
    unlink(path);
}

static void test_splats_ascii(void) { splats_round_trip(RS_FMT_PLY_ASCII); }
static void test_splats_le(void) { splats_round_trip(RS_FMT_PLY_BIN); }
static void test_splats_be(void) { splats_round_trip(RS_FMT_PLY_BE); }
static void test_splats_xyz(void) { splats_round_trip(RS_FMT_XYZ); }

/* A count_hint that the writes do not match is an error and leaves nothing behind; so does abort. */
static void test_writer_hint_and_abort(void)
{
    char path[600];
    const char *dir = rs_test_tmp("hint");
    fresh_file("hint", "hint.ply", path, (int)sizeof path);
    double xyz[6] = {1, 2, 3, 4, 5, 6};
    rs_writer *w;
    const char *err = rs_ctx_last_error(rs_test_ctx());
    ASSERT_EQ(rs_writer_open(rs_test_ctx(), &w, path, RS_FMT_PLY_BIN, RS_CONTENT_POINTS, 3, NULL), 0);
    ASSERT_EQ(rs_writer_points(w, xyz, NULL, 2), 0);
    ASSERT_TRUE(rs_writer_finish(w) < 0);   /* the message is in the writer's ctx, w is freed */
    ASSERT_TRUE(strstr(err, path) && strstr(err, "count_hint"));
    ASSERT_EQ(dir_entries(dir), 0);
    ASSERT_EQ(rs_writer_open(rs_test_ctx(), &w, path, RS_FMT_PLY_BIN, RS_CONTENT_POINTS, 0, NULL), 0);
    ASSERT_EQ(rs_writer_points(w, xyz, NULL, 2), 0);
    rs__outfile probe;   /* is the file under construction anonymous here (O_TMPFILE)? */
    ASSERT_EQ(rs__out_create(&probe, path, 0644, 1), 0);
    int anon = probe.anon;
    rs__out_abandon(&probe);
    ASSERT_EQ(dir_entries(dir), anon ? 0 : 1); /* the temporary, if it has a name */
    ASSERT_TRUE(access(path, F_OK) != 0);
    rs_writer_free(w);
    ASSERT_EQ(dir_entries(dir), 0);
    ASSERT_EQ(rs_writer_open(rs_test_ctx(), &w, path, RS_FMT_PLY_BIN, RS_CONTENT_SPLATS, 0, NULL), 0);
    ASSERT_TRUE(rs_writer_points(w, xyz, NULL, 2) < 0); /* wrong content */
    ASSERT_TRUE(strstr(err, "writer opened for splats") != NULL);
    rs_writer_free(w);
    rs_writer_free(NULL);
    ASSERT_EQ(rs_writer_finish(NULL), RS_EPARAM);
    ASSERT_TRUE(rs_writer_open(rs_test_ctx(), &w, "/nonexistent-dir/x.ply", RS_FMT_PLY_BIN, RS_CONTENT_POINTS, 0,
                               NULL) < 0);
    ASSERT_TRUE(strstr(err, "/nonexistent-dir/x.ply: ") == err);
    ASSERT_EQ(rs_writer_open(NULL, &w, path, RS_FMT_PLY_BIN, RS_CONTENT_POINTS, 0, NULL), RS_EPARAM);
}

/* An empty cloud is a valid PLY with zero vertices. */
static void test_writer_empty(void)
{
    const char *path = rs_test_tmp("empty.ply");
    rs_writer *w;
    ASSERT_EQ(rs_writer_open(rs_test_ctx(), &w, path, RS_FMT_PLY_BIN, RS_CONTENT_SPLATS, 0, NULL), 0);
    ASSERT_EQ(rs_writer_finish(w), 0);
    ASSERT_EQ(load_count(path), 0);
    unlink(path);
}

/* ---- malformed PLY ---------------------------------------------------------------------------- */

static const char ascii_ply[] =
    "ply\nformat ascii 1.0\ncomment c\nelement vertex 3\nproperty float x\nproperty float y\n"
    "property float z\nproperty uchar red\nelement face 1\nproperty list uchar int vertex_indices\n"
    "end_header\n0.5 1.25 -2 7\n1e-3 2.5e+2 3 255\n-4 5.125 6.5 0\n3 0 1 2\n";

/* Binary LE: 3 vertices (float x y z), one face. */
static size_t binary_ply(unsigned char *buf)
{
    const char *h = "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n"
                    "property float y\nproperty float z\nelement face 1\n"
                    "property list uchar int vertex_indices\nend_header\n";
    size_t n = strlen(h);
    memcpy(buf, h, n);
    const float v[9] = {0.5f, 1.25f, -2, 1e-3f, 250, 3, -4, 5.125f, 6.5f};
    memcpy(buf + n, v, sizeof v);
    n += sizeof v;
    buf[n++] = 3;
    const int32_t f[3] = {0, 1, 2};
    memcpy(buf + n, f, sizeof f);
    return n + sizeof f;
}

/* Every proper prefix must fail with RS_ETRUNCATED or RS_EFORMAT; the whole file must succeed. */
static void truncation_sweep(const unsigned char *data, size_t len)
{
    const char *path = rs_test_tmp("trunc.ply");
    for (size_t k = 0; k < len; k++) {
        write_bytes(path, data, k);
        long rc = load_count(path);
        if (!(rc == RS_ETRUNCATED || rc == RS_EFORMAT)) fprintf(stderr, "prefix %zu: %ld\n", k, rc);
        ASSERT_TRUE(rc == RS_ETRUNCATED || rc == RS_EFORMAT);
    }
    write_bytes(path, data, len);
    ASSERT_EQ(load_count(path), 3);
    unlink(path);
}

static void test_truncation_ascii(void)
{
    truncation_sweep((const unsigned char *)ascii_ply, strlen(ascii_ply));
}

static void test_truncation_binary(void)
{
    unsigned char buf[512];
    truncation_sweep(buf, binary_ply(buf));
}

/* A truncated binary file is refused at its header when its size is known (a file), and reported at
 * the vertex where the data end when it is not (a pipe). */
static void test_truncated_message(void)
{
    unsigned char buf[512];
    size_t n = binary_ply(buf);
    const char *path = rs_test_tmp("short.ply");
    size_t cut = n - 13 - 12 + 5; /* inside vertex 2 */
    write_bytes(path, buf, cut);
    int rc;
    char err[512], want[600];
    load_err(path, &rc, err, sizeof err);
    ASSERT_EQ(rc, RS_ETRUNCATED);
    snprintf(want, sizeof want, "%s: header line 3: element vertex declares 3 rows of at least 12 bytes, more "
             "than the 29 bytes after the header (file truncated?)", path);
    ASSERT_TRUE(strcmp(err, want) == 0);
    load_piped(buf, cut, &rc, err, sizeof err);
    ASSERT_EQ(rc, RS_ETRUNCATED);
    ASSERT_TRUE(strcmp(err, "<stdin>: vertex 2: row truncated") == 0);
    unlink(path);
}

/* Write text to a file and return its load status / count. */
static long load_text(const char *text, char *err, size_t size)
{
    const char *path = rs_test_tmp("case.ply");
    write_bytes(path, text, strlen(text));
    rs_cloud c;
    int rc = rs_cloud_load(rs_test_ctx(), path, &c);
    snprintf(err, size, "%s", rc < 0 ? rs_ctx_last_error(rs_test_ctx()) : "");
    if (rc < 0) return rc;
    long n = (long)c.count;
    rs_cloud_free(&c);
    return n;
}

static void test_lying_header(void)
{
    char err[512];
    /* more vertices declared than present: at the header (a file) or at the first missing row (a pipe) */
    const char *four = "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
                       "property float z\nend_header\n1 2 3\n4 5 6\n";
    ASSERT_EQ(load_text(four, err, sizeof err), RS_ETRUNCATED);
    ASSERT_TRUE(strstr(err, "header line 3: element vertex declares 4 rows of at least 6 bytes, more than the "
                            "12 bytes after the header") != NULL);
    int rc;
    load_piped(four, strlen(four), &rc, err, sizeof err);
    ASSERT_EQ(rc, RS_ETRUNCATED);
    ASSERT_TRUE(strstr(err, "<stdin>: vertex 2 (line 10): row truncated") != NULL);
    /* a huge count must not allocate or loop */
    ASSERT_EQ(load_text("ply\nformat binary_little_endian 1.0\nelement vertex 281474976710656\n"
                        "property float x\nproperty float y\nproperty float z\nend_header\n0123456789ab",
                        err, sizeof err), RS_ETRUNCATED);
    ASSERT_EQ(load_text("ply\nformat ascii 1.0\nelement vertex 99999999999999999999999\nproperty float x\n"
                        "end_header\n", err, sizeof err), RS_EFORMAT);
    /* fewer values in a row than properties, and more */
    ASSERT_EQ(load_text("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
                        "property float z\nend_header\n1 2    \n", err, sizeof err), RS_EFORMAT);
    ASSERT_EQ(load_text("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
                        "property float z\nend_header\n1 2 3 4\n", err, sizeof err), RS_EFORMAT);
    /* a list longer than the row */
    ASSERT_EQ(load_text("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
                        "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
                        "1 2 3\n4 0 0 0\n", err, sizeof err), RS_EFORMAT);
    /* no x y z, no vertex element, no format line */
    ASSERT_EQ(load_text("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n1\n", err,
                        sizeof err), RS_EFORMAT);
    ASSERT_EQ(load_text("ply\nformat ascii 1.0\nelement face 0\nend_header\n", err, sizeof err), RS_EFORMAT);
    ASSERT_EQ(load_text("ply\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\n"
                        "end_header\n", err, sizeof err), RS_EFORMAT);
}

static void test_unknown_type(void)
{
    char err[512];
    ASSERT_EQ(load_text("ply\nformat binary_big_endian 1.0\nelement vertex 1\nproperty float16 x\n"
                        "end_header\n", err, sizeof err), RS_EFORMAT);
    ASSERT_TRUE(strstr(err, ": header line 4: unknown property type 'float16'") != NULL);
    ASSERT_TRUE(strchr(err, '\n') == NULL);
    ASSERT_EQ(load_text("ply\nformat ascii 1.0\nelement vertex 1\nproperty list float int x\nend_header\n",
                        err, sizeof err), RS_EFORMAT);
}

static void test_nan_inf(void)
{
    static const char *const bad[] = {"nan 0 0", "0 inf 0", "0 0 -inf", "1e999 0 0", "0x10 0 0", "1.5e 0 0", "- 0 0"};
    char err[512], text[512];
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        snprintf(text, sizeof text, "ply\nformat ascii 1.0\nelement vertex 1\nproperty double x\n"
                 "property double y\nproperty double z\nend_header\n%s\n", bad[i]);
        ASSERT_EQ(load_text(text, err, sizeof err), RS_EFORMAT);
    }
    ASSERT_TRUE(strstr(err, "vertex 0 (line 8): bad number '-'") != NULL);
    unsigned char buf[512];
    size_t n = binary_ply(buf);
    const float nan = NAN;
    memcpy(buf + n - 13 - 8, &nan, 4); /* y of vertex 2 */
    const char *path = rs_test_tmp("nan.ply");
    write_bytes(path, buf, n);
    int rc;
    load_err(path, &rc, err, sizeof err);
    ASSERT_EQ(rc, RS_EFORMAT);
    ASSERT_TRUE(strstr(err, "vertex 2: non-finite") != NULL);
    unlink(path);
}

static void test_unknown_keyword_warns(void)
{
    const char *path = rs_test_tmp("kw.ply");
    const char *text = "ply\nformat ascii 1.0\nobj_info x\nfrobnicate 3\nelement vertex 1\n"
                       "property int8 x\nproperty int16 y\nproperty uint32 z\nend_header\n-1 -300 4000000000\n";
    write_bytes(path, text, strlen(text));
    rs_reader *r;
    ASSERT_EQ(rs_reader_open(rs_test_ctx(), &r, path), 0);
    ASSERT_EQ(rs_reader_warning_count(r), 1);
    ASSERT_TRUE(strstr(rs_reader_warning(r, 0), "header line 4: unknown keyword 'frobnicate'") != NULL);
    double xyz[3];
    size_t n;
    ASSERT_EQ(rs_reader_read(r, xyz, NULL, 1, &n), 0);
    ASSERT_EQ(n, 1);
    ASSERT_TRUE(xyz[0] == -1 && xyz[1] == -300 && xyz[2] == 4e9);
    ASSERT_EQ(rs_reader_read(r, xyz, NULL, 1, &n), 0);
    ASSERT_EQ(n, 0);
    rs_reader_free(r);
    unlink(path);
}

/* A face element before the vertex element, a list property inside the vertex element. */
static void test_element_order_and_lists(void)
{
    const char *text = "ply\nformat ascii 1.0\nelement face 2\nproperty list uchar uint vertex_indices\n"
                       "element vertex 4\nproperty list ushort float extra\nproperty double x\n"
                       "property double y\nproperty double z\nproperty float nx\nproperty float ny\n"
                       "property float nz\nelement range_grid 2\nproperty list uchar int vertex_indices\n"
                       "end_header\n4 0 1 2 3\n3 3 2 1\n0 1 2 3 0 0 1\n2 9 9 4 5 6 0 1 0\n1 7 7 8 9 1 0 0\n"
                       "3 1 2 3 10 11 12 0 0 -1\n1 3\n0\n";
    const char *path = rs_test_tmp("order.ply");
    write_bytes(path, text, strlen(text));
    rs_cloud c;
    ASSERT_EQ(load(path, &c), 4);
    const double wx[12] = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12};
    const float wn[12] = {0, 0, 1, 0, 1, 0, 1, 0, 0, 0, 0, -1};
    ASSERT_TRUE(memcmp(c.xyz, wx, sizeof wx) == 0 && c.normals && memcmp(c.normals, wn, sizeof wn) == 0);
    rs_cloud_free(&c);
    rs_mesh m;
    char err[512];
    ASSERT_EQ(mesh_load(path, &m, err, sizeof err), 0);
    ASSERT_EQ(m.vertex_count, 4);
    ASSERT_EQ(m.tri_count, 3); /* quad fanned into 2, plus 1 */
    const uint32_t wt[9] = {0, 1, 2, 0, 2, 3, 3, 2, 1};
    ASSERT_TRUE(memcmp(m.tri, wt, sizeof wt) == 0);
    rs_mesh_free(&m);
    unlink(path);
}

/* Binary big-endian with a list in the vertex element, face index out of range for rs_mesh_load. */
static void test_binary_lists_and_range(void)
{
    unsigned char buf[512];
    const char *h = "ply\nformat binary_big_endian 1.0\nelement vertex 2\nproperty uint8 k\n"
                    "property list uint8 int16 junk\nproperty float64 x\nproperty float64 y\nproperty float64 z\n"
                    "element face 1\nproperty list uint8 int32 vertex_index\nend_header\n";
    size_t n = strlen(h);
    memcpy(buf, h, n);
    const double v[6] = {1.5, -2.25, 1e300, 3, 4, 5};
    for (int i = 0; i < 2; i++) {
        buf[n++] = 9;
        buf[n++] = (unsigned char)i;           /* i int16 items */
        for (int j = 0; j < 2 * i; j++) buf[n++] = 0xAB;
        for (int k = 0; k < 3; k++) {
            uint64_t u;
            memcpy(&u, &v[3 * i + k], 8);
            for (int b = 7; b >= 0; b--) buf[n++] = (unsigned char)(u >> (8 * b));
        }
    }
    buf[n++] = 3;
    const unsigned char idx[12] = {0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 2}; /* 0 1 2: 2 is out of range */
    memcpy(buf + n, idx, 12);
    n += 12;
    const char *path = rs_test_tmp("be.ply");
    write_bytes(path, buf, n);
    rs_cloud c;
    ASSERT_EQ(load(path, &c), 2);
    ASSERT_TRUE(memcmp(c.xyz, v, sizeof v) == 0);
    rs_cloud_free(&c);
    rs_mesh m;
    char err[512];
    ASSERT_EQ(mesh_load(path, &m, err, sizeof err), RS_EFORMAT);
    ASSERT_TRUE(strstr(err, "face 0: vertex index 2 out of range") != NULL);
    unlink(path);
}

/* Tristrips: -1 restarts, alternating orientation. */
static void test_tristrips(void)
{
    const char *text = "ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nproperty float y\n"
                       "property float z\nelement tristrips 1\nproperty list int int vertex_indices\nend_header\n"
                       "0 0 0\n1 0 0\n0 1 0\n1 1 0\n2 2 0\n9 0 1 2 3 4 -1 4 3 2\n";
    const char *path = rs_test_tmp("strip.ply");
    write_bytes(path, text, strlen(text));
    rs_mesh m;
    char err[512];
    ASSERT_EQ(mesh_load(path, &m, err, sizeof err), 0);
    ASSERT_EQ(m.tri_count, 4);
    const uint32_t wt[12] = {0, 1, 2, 2, 1, 3, 2, 3, 4, 4, 3, 2};
    ASSERT_TRUE(memcmp(m.tri, wt, sizeof wt) == 0);
    rs_mesh_free(&m);
    unlink(path);
}

/* ---- text formats ----------------------------------------------------------------------------- */

static void test_xyz_variants(void)
{
    char err[512];
    const char *path = rs_test_tmp("c.xyz");
    const char *t1 = "x,y,z\n# comment\n\n1,2,3,99\n 4\t5\t6\t7\n7 ; 8 ; 9\r\n-1e2 .5 5.\n";
    write_bytes(path, t1, strlen(t1));
    rs_cloud c;
    ASSERT_EQ(load(path, &c), 4);
    const double w1[12] = {1, 2, 3, 4, 5, 6, 7, 8, 9, -100, 0.5, 5};
    ASSERT_TRUE(memcmp(c.xyz, w1, sizeof w1) == 0 && c.normals == NULL);
    rs_cloud_free(&c);
    const char *t2 = "1 2 3 0 0 1\n4 5 6 0 1 0 extra\n";
    write_bytes(path, t2, strlen(t2));
    ASSERT_EQ(load(path, &c), 2);
    ASSERT_TRUE(c.normals && c.normals[2] == 1 && c.normals[4] == 1 && c.xyz[5] == 6);
    rs_cloud_free(&c);
    write_bytes(path, "1 2 3 0 0 1\n4 5 6\n", 18);
    int rc;
    load_err(path, &rc, err, sizeof err);
    ASSERT_EQ(rc, RS_EFORMAT);
    ASSERT_TRUE(strstr(err, ": line 2: expected 6 numbers") != NULL);
    write_bytes(path, "1 2\n", 4);
    load_err(path, &rc, err, sizeof err);
    ASSERT_EQ(rc, RS_EFORMAT);
    ASSERT_TRUE(strstr(err, ": line 1: 2 numbers fit no layout (tried: ") != NULL);
    write_bytes(path, "1 2 3\n1 2 zz\n", 13);
    load_err(path, &rc, err, sizeof err);
    ASSERT_TRUE(rc == RS_EFORMAT && strstr(err, "line 2: bad number 'zz'") != NULL);
    write_bytes(path, "", 0);
    ASSERT_EQ(load_count(path), RS_EFORMAT);
    write_bytes(path, "1 2 3", 5); /* no final newline: fine for XYZ */
    ASSERT_EQ(load_count(path), 1);
}

static void test_obj(void)
{
    const char *text = "# obj\nmtllib a.mtl\no thing\nv 0 0 0 1 0 0\nv 1 0 0\nvn 0 0 1\nvt 0 0\n"
                       "v 1 1 0\nv 0 1 0\ng grp\nf 1/1/1 2/2/1 3/3/1 4/4/1\nf -4//1 -2//1 -1//1\n";
    const char *path = rs_test_tmp("m.obj");
    write_bytes(path, text, strlen(text));
    rs_cloud c;
    rs_reader *r;
    char err[512];
    ASSERT_EQ(rs_reader_open(rs_test_ctx(), &r, path), 0);
    ASSERT_TRUE(strcmp(rs_reader_format(r), "obj") == 0);
    rs_reader_free(r);
    ASSERT_EQ(load(path, &c), 4);
    ASSERT_TRUE(c.xyz[3] == 1 && c.xyz[7] == 1 && c.xyz[10] == 1 && c.normals == NULL);
    rs_cloud_free(&c);
    rs_mesh m;
    ASSERT_EQ(mesh_load(path, &m, err, sizeof err), 0);
    ASSERT_EQ(m.tri_count, 3);
    const uint32_t wt[9] = {0, 1, 2, 0, 2, 3, 0, 2, 3};
    ASSERT_TRUE(memcmp(m.tri, wt, sizeof wt) == 0);
    rs_mesh_free(&m);
    write_bytes(path, "v 0 0 0\nf 1 2 3\n", 16);
    ASSERT_EQ(mesh_load(path, &m, err, sizeof err), RS_EFORMAT);
    write_bytes(path, "v 0 0 0\nf 1 -2 1\n", 17);
    ASSERT_EQ(mesh_load(path, &m, err, sizeof err), RS_EFORMAT);
    ASSERT_TRUE(strstr(err, "line 2: vertex index -2 out of range") != NULL);
}

/* ---- LAS -------------------------------------------------------------------------------------- */

static void put32(unsigned char *p, uint32_t v) { for (int i = 0; i < 4; i++) p[i] = (unsigned char)(v >> (8 * i)); }
static void putd(unsigned char *p, double d) { uint64_t u; memcpy(&u, &d, 8); for (int i = 0; i < 8; i++) p[i] = (unsigned char)(u >> (8 * i)); }

/* A LAS 1.4 file, point format 6 (30-byte records, padded to 32), 64-bit count, 10 junk VLR bytes. */
static size_t make_las(unsigned char *b)
{
    size_t hs = 375, at = hs + 10, rl = 32;
    memset(b, 0, at + 3 * rl);
    memcpy(b, "LASF", 4);
    b[24] = 1;
    b[25] = 4;
    b[94] = (unsigned char)hs;
    b[95] = (unsigned char)(hs >> 8);
    put32(b + 96, (uint32_t)at);
    b[104] = 6;
    b[105] = (unsigned char)rl;
    for (int k = 0; k < 3; k++) {
        putd(b + 131 + 8 * k, 0.001 * (k + 1));
        putd(b + 155 + 8 * k, 1000.0 * k);
    }
    b[247] = 3; /* 64-bit count; the legacy field stays 0 */
    for (int i = 0; i < 3; i++)
        for (int k = 0; k < 3; k++) put32(b + at + rl * i + 4 * k, (uint32_t)(int32_t)(i * 100 - k * 7 - 1));
    return at + 3 * rl;
}

static void test_las(void)
{
    unsigned char b[600];
    size_t n = make_las(b);
    const char *path = rs_test_tmp("t.las");
    write_bytes(path, b, n);
    rs_cloud c;
    ASSERT_EQ(load(path, &c), 3);
    for (int i = 0; i < 3; i++)
        for (int k = 0; k < 3; k++)
            ASSERT_TRUE(c.xyz[3 * i + k] == (double)(i * 100 - k * 7 - 1) * (0.001 * (k + 1)) + 1000.0 * k);
    rs_cloud_free(&c);
    for (size_t k = 0; k < n; k++) {
        write_bytes(path, b, k);
        long rc = load_count(path);
        ASSERT_TRUE(rc == RS_ETRUNCATED || rc == RS_EFORMAT);
    }
    b[104] = 0x83; /* LAZ */
    write_bytes(path, b, n);
    ASSERT_EQ(load_count(path), RS_EUNSUPPORTED);
    b[104] = 6;
    b[105] = 20; /* record shorter than format 6 */
    write_bytes(path, b, n);
    ASSERT_EQ(load_count(path), RS_EFORMAT);
    unlink(path);
}

/* ---- byte ranges (rs__reader_range, the parallel partition) ------------------------------------ */
/* The points of the records of path that start in [begin, end) into xyz (cap points); their count
 * (or the failure's status, its message in err), *first the index rs__reader_range gives. */
static long read_range(const char *path, uint64_t begin, uint64_t end, double *xyz, size_t cap, uint64_t *first,
                       char *err, size_t err_size)
{
    rs_reader *r = NULL;
    long rc = rs_reader_open(rs_test_ctx(), &r, path);
    if (rc == 0 && rs__reader_range(r, begin, end, first) != 1) rc = RS_EPARAM;
    size_t total = 0;
    for (size_t n = 1; rc == 0 && n && total < cap;) {
        rc = rs_reader_read(r, xyz + 3 * total, NULL, cap - total, &n);
        total += n;
    }
    if (rc < 0) snprintf(err, err_size, "%s", rs_ctx_last_error(rs_test_ctx()));
    rs_reader_free(r);
    return rc < 0 ? rc : (long)total;
}

/* For every byte b of the file: the ranges [0, b) and [b, end) read back to back give the whole
 * file's points in order (a record or line belongs to the range holding its first byte), and a
 * record format's second range starts at the first's count. Also three ranges at thirds. */
static void ranges_sweep(const char *path, int records)
{
    enum { CAP = 4096 };
    static double whole[3 * CAP], part[3 * CAP];
    char err[600];
    uint64_t first = 0;
    struct stat st;
    ASSERT_EQ(stat(path, &st), 0);
    long n = read_range(path, 0, UINT64_MAX, whole, CAP, &first, err, sizeof err);
    if (n <= 0) fprintf(stderr, "%s: %ld %s\n", path, n, err);
    ASSERT_TRUE(n > 0);
    ASSERT_EQ(first, 0);
    uint64_t size = (uint64_t)st.st_size;
    for (uint64_t b = 0; b <= size; b++) {
        uint64_t f0 = 0, f1 = 0;
        long a = read_range(path, 0, b, part, CAP, &f0, err, sizeof err);
        ASSERT_TRUE(a >= 0 && a <= n);
        long c = read_range(path, b, UINT64_MAX, part + 3 * a, CAP - (size_t)a, &f1, err, sizeof err);
        if (a + c != n) fprintf(stderr, "%s: split at %llu: %ld + %ld\n", path, (unsigned long long)b, a, c);
        ASSERT_EQ(a + c, n);
        ASSERT_TRUE(memcmp(part, whole, (size_t)n * 3 * sizeof(double)) == 0);
        ASSERT_TRUE(records || a == 0 ? f1 == (uint64_t)a : f1 == UINT64_MAX);
    }
    long got = 0;
    for (int r = 0; r < 3; r++) {
        uint64_t f = 0;
        long c = read_range(path, size * (uint64_t)r / 3, r == 2 ? UINT64_MAX : size * (uint64_t)(r + 1) / 3, part + 3 * got,
                            CAP - (size_t)got, &f, err, sizeof err);
        ASSERT_TRUE(c >= 0);
        got += c;
    }
    ASSERT_EQ(got, n);
    ASSERT_TRUE(memcmp(part, whole, (size_t)n * 3 * sizeof(double)) == 0);
}

static void test_reader_ranges(void)
{
    enum { N = 40 };
    static double xyz[3 * N];
    static float nrm[3 * N];
    make_points(xyz, nrm, N, 7);
    for (size_t i = 0; i < N; i++) {   /* unit normals: text with 6 columns checks them */
        float l = sqrtf(nrm[3 * i] * nrm[3 * i] + nrm[3 * i + 1] * nrm[3 * i + 1] + nrm[3 * i + 2] * nrm[3 * i + 2]);
        for (int k = 0; k < 3; k++) nrm[3 * i + k] = l > 0 ? nrm[3 * i + k] / l : (k == 2);
    }
    const rs_format fmts[] = {RS_FMT_PLY_BIN, RS_FMT_PLY_BE, RS_FMT_XYZ, RS_FMT_LAS};
    for (int f = 0; f < 4; f++) {
        char path[600];
        fresh_file("ranges", f == 3 ? "r.las" : "r.ply", path, (int)sizeof path);
        rs_writer *w;
        ASSERT_EQ(rs_writer_open(rs_test_ctx(), &w, path, fmts[f], RS_CONTENT_POINTS, N, NULL), 0);
        rs_writer_set_normals(w, f != 3);
        ASSERT_EQ(rs_writer_points(w, xyz, nrm, N), 0);
        ASSERT_EQ(rs_writer_finish(w), 0);
        ranges_sweep(path, fmts[f] != RS_FMT_XYZ);
        unlink(path);
    }
    /* hand-made: a PLY with a face element after the vertices, a LAS 1.4, text with a line of names,
     * comments, blank and CRLF lines */
    unsigned char b[600];
    const char *path = rs_test_tmp("r.ply");
    write_bytes(path, b, binary_ply(b));
    ranges_sweep(path, 1);
    write_bytes(path, b, make_las(b));
    ranges_sweep(path, 1);
    static const char text[] = "# a scan\nx y z\n1 2 3\n\n4 5 6\r\n# note\n7 8 9\n  10 11 12\n13 14 15";
    write_bytes(path, text, strlen(text));
    ranges_sweep(path, 0);
    unlink(path);
}

/* Formats without ranges decline (0), and a text range's messages give the whole file's line. */
static void test_reader_range_limits(void)
{
    const char *path = rs_test_tmp("rl.ply");
    rs_reader *r = NULL;
    uint64_t first;
    write_bytes(path, ascii_ply, strlen(ascii_ply));
    ASSERT_EQ(rs_reader_open(rs_test_ctx(), &r, path), 0);
    ASSERT_EQ(rs__reader_range(r, 0, UINT64_MAX, &first), 0);
    rs_reader_free(r);
    static const char pts[] = "2\n1 2 3\n4 5 6\n1\n7 8 9\n";
    write_bytes(path, pts, strlen(pts));
    ASSERT_EQ(rs_reader_open(rs_test_ctx(), &r, path), 0);
    ASSERT_EQ(rs__reader_range(r, 0, UINT64_MAX, &first), 0);
    rs_reader_free(r);
    static const char bad[] = "1 2 3\n4 5 6\n7 8 9\n10 11 12\n13 x 15\n16 17 18\n";
    write_bytes(path, bad, strlen(bad));
    double xyz[3 * 8];
    char err[600] = "";
    ASSERT_EQ(read_range(path, 0, 20, xyz, 8, &first, err, sizeof err), 4);   /* lines 1-4 start before byte 20 */
    ASSERT_EQ(read_range(path, 20, UINT64_MAX, xyz, 8, &first, err, sizeof err), RS_EFORMAT);
    ASSERT_TRUE(strstr(err, "line 5: bad number 'x") != NULL);
    unlink(path);
}

/* ---- zstd and pipes --------------------------------------------------------------------------- */

static void test_zstd(void)
{
    size_t len = strlen(ascii_ply);
    size_t cap = ZSTD_compressBound(len);
    unsigned char *z = malloc(cap);
    ZSTD_CCtx *cc = ZSTD_createCCtx();
    ZSTD_CCtx_setParameter(cc, ZSTD_c_checksumFlag, 1); /* so that corruption is always detected */
    size_t zn = ZSTD_compress2(cc, z, cap, ascii_ply, len);
    ZSTD_freeCCtx(cc);
    ASSERT_TRUE(!ZSTD_isError(zn));
    const char *path = rs_test_tmp("c.ply.zst");
    write_bytes(path, z, zn);
    rs_cloud c;
    ASSERT_EQ(load(path, &c), 3);
    ASSERT_TRUE(c.xyz[0] == 0.5 && c.xyz[4] == 250 && c.xyz[8] == 6.5);
    rs_cloud_free(&c);
    write_bytes(path, z, zn - 3);
    long rc = load_count(path);
    ASSERT_TRUE(rc == RS_ETRUNCATED || rc == RS_EFORMAT);
    z[zn / 2] ^= 0x55;
    write_bytes(path, z, zn);
    ASSERT_TRUE(load_count(path) < 0);
    free(z);
    unlink(path);
}

/* A zstd file whose compressed size is several times the input buffer: the reader's first read,
 * which sees the magic, must fit its compressed-input buffer too. */
static void test_zstd_large(void)
{
    enum { N = 100000 };
    static double xyz[3 * N];
    static float nrm[3 * N];
    make_points(xyz, nrm, N, 7);
    const char *plain = rs_test_tmp("big.ply"), *path = rs_test_tmp("big.ply.zst");
    rs_writer *w;
    ASSERT_EQ(rs_writer_open(rs_test_ctx(), &w, plain, RS_FMT_PLY_BIN, RS_CONTENT_POINTS, N, NULL), 0);
    ASSERT_EQ(rs_writer_points(w, xyz, nrm, N), 0);
    ASSERT_EQ(rs_writer_finish(w), 0);
    size_t len = 0;
    char *raw = read_bytes(plain, &len);
    ASSERT_TRUE(raw != NULL);
    size_t zcap = ZSTD_compressBound(len);
    unsigned char *z = malloc(zcap);
    size_t zn = ZSTD_compress(z, zcap, raw, len, 1);
    ASSERT_TRUE(!ZSTD_isError(zn) && zn > 2 * ((size_t)1 << 20));
    write_bytes(path, z, zn);
    rs_cloud c;
    ASSERT_EQ(load(path, &c), N);
    ASSERT_TRUE(memcmp(c.xyz, xyz, sizeof xyz) == 0 && memcmp(c.normals, nrm, sizeof nrm) == 0);
    rs_cloud_free(&c);
    free(raw), free(z);
    unlink(plain), unlink(path);
}

/* One zstd frame of len bytes of data at z, declaring its content size or not. Bytes written, 0 on error. */
static size_t zstd_frame(unsigned char *z, size_t cap, const char *data, size_t len, int with_size)
{
    ZSTD_CCtx *cc = ZSTD_createCCtx();
    ZSTD_CCtx_setParameter(cc, ZSTD_c_contentSizeFlag, with_size);
    size_t zn = ZSTD_compress2(cc, z, cap, data, len);
    ZSTD_freeCCtx(cc);
    return ZSTD_isError(zn) ? 0 : zn;
}

/* The memory reader decodes zstd from the caller's bytes into a buffer the first frame's content size
 * sizes, widened as more comes: a small first frame then a large one, a frame that declares no size,
 * a skippable frame first; every point as the file reader gives it. */
static void test_zstd_memory(void)
{
    enum { N = 40000 };
    static double xyz[3 * N];
    static float nrm[3 * N];
    make_points(xyz, nrm, N, 11);
    const char *plain = rs_test_tmp("zm.ply");
    rs_writer *w;
    ASSERT_EQ(rs_writer_open(rs_test_ctx(), &w, plain, RS_FMT_PLY_BIN, RS_CONTENT_POINTS, N, NULL), 0);
    ASSERT_EQ(rs_writer_points(w, xyz, nrm, N), 0);
    ASSERT_EQ(rs_writer_finish(w), 0);
    size_t len = 0;
    char *raw = read_bytes(plain, &len);
    ASSERT_TRUE(raw != NULL && len > ((size_t)1 << 20));   /* more than the reader's whole buffer */
    size_t cap = 2 * ZSTD_compressBound(len) + 64;
    unsigned char *z = malloc(cap);
    static const unsigned char skip[12] = {0x50, 0x2A, 0x4D, 0x18, 4, 0, 0, 0, 1, 2, 3, 4};
    for (int variant = 0; variant < 3; variant++) {
        size_t zn = 0;
        if (variant == 2) memcpy(z, skip, sizeof skip), zn = sizeof skip;
        size_t f1 = variant == 1 ? zstd_frame(z, cap, raw, len, 0)
                                 : zstd_frame(z + zn, cap - zn, raw, 100, 1);   /* 100 bytes: a 4 KiB guess */
        size_t f2 = variant == 1 ? 1 : zstd_frame(z + zn + f1, cap - zn - f1, raw + 100, len - 100, 1);
        ASSERT_TRUE(f1 > 0 && f2 > 0);
        zn += f1 + (variant == 1 ? 0 : f2);
        if (variant == 1) ASSERT_EQ(ZSTD_getFrameContentSize(z, zn), ZSTD_CONTENTSIZE_UNKNOWN);
        rs_reader *r;
        ASSERT_EQ(rs_reader_open_memory(rs_test_ctx(), z, zn, "mem", &r), 0);
        static double gx[3 * N];
        static float gn[3 * N];
        size_t got = 0, n = 1;
        int rc = 0;
        for (; rc == 0 && n > 0 && got < N; got += n) rc = rs_reader_read(r, gx + 3 * got, gn + 3 * got, N - got, &n);
        ASSERT_EQ(rc, 0);
        ASSERT_EQ(rs_reader_read(r, gx, gn, 1, &n), 0);
        ASSERT_EQ(n, 0);
        rs_reader_free(r);
        ASSERT_EQ(got, N);
        ASSERT_TRUE(memcmp(gx, xyz, sizeof xyz) == 0 && memcmp(gn, nrm, sizeof nrm) == 0);
        /* cut short: an error, not a short read */
        ASSERT_EQ(rs_reader_open_memory(rs_test_ctx(), z, zn - 7, "mem", &r), 0);
        for (n = 1; rc == 0 && n > 0;) rc = rs_reader_read(r, gx, gn, N, &n);
        rs_reader_free(r);
        ASSERT_TRUE(rc == RS_ETRUNCATED || rc == RS_EFORMAT);
    }
    free(z);
    free(raw);
    unlink(plain);
}

/* A child writes points to its stdout (unknown count: spooled); we read them from our stdin. */
static void test_pipe(void)
{
    enum { N = 50000 };
    static double xyz[3 * N];
    static float nrm[3 * N];
    make_points(xyz, nrm, N, 99);
    const char *spool = rs_test_tmp("spool");
    mkdir(spool, 0700);
    int fds[2];
    ASSERT_EQ(pipe(fds), 0);
    fflush(stdout);
    pid_t pid = fork();
    ASSERT_TRUE(pid >= 0);
    if (pid == 0) {
        dup2(fds[1], 1);
        close(fds[0]);
        close(fds[1]);
        rs_writer *w;
        int rc = rs_writer_open(rs_test_ctx(), &w, "-", RS_FMT_PLY_BE, RS_CONTENT_POINTS, 0, spool);
        if (rc == 0) rc = rs_writer_points(w, xyz, nrm, N);
        if (rc == 0) rc = rs_writer_finish(w);
        _exit(rc == 0 ? 0 : 1);
    }
    close(fds[1]);
    int saved = dup(0);
    dup2(fds[0], 0);
    close(fds[0]);
    rs_cloud c;
    long n = load("-", &c);
    dup2(saved, 0);
    close(saved);
    int status;
    waitpid(pid, &status, 0);
    ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0);
    ASSERT_EQ(n, N);
    ASSERT_TRUE(memcmp(c.xyz, xyz, sizeof xyz) == 0 && memcmp(c.normals, nrm, sizeof nrm) == 0);
    rs_cloud_free(&c);
    ASSERT_EQ(dir_entries(spool), 0);
    rmdir(spool);
}

/* ---- number parser and batching -------------------------------------------------------------- */

/* rs__parse_double agrees bit for bit with strtod, including halfway cases and 17-19 digit mantissas. */
static void test_number_parser(void)
{
    static const char *const cases[] = {
        "0", "-0", "1", "1.", ".5", "+3.25", "9007199254740993", "9007199254740992.5", "9007199254740995",
        "0.1", "0.30000000000000004", "1e22", "1e23", "4.9e-324", "2.2250738585072014e-308", "1.7976931348623157e308",
        "123456789012345678901234567890", "0.000000000000000000000000000001", "-637177.97999999998",
        "18446744073709551615", "18446744073709551616", "1.00000000000000011102230246251565404236316680908203125",
        "1.000000000000000111022302462515654042363166809082031249"};
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        const char *p = cases[i];
        double v, w = strtod(cases[i], NULL);
        ASSERT_EQ(rs__parse_double(&p, &v), 0);
        ASSERT_TRUE(*p == '\0' && memcmp(&v, &w, sizeof v) == 0);
    }
    unsigned long long seed = 5;
    char buf[64];
    for (int i = 0; i < 200000; i++) {
        double x = (rs_test_rand(&seed) - 0.5) * pow(10, (int)(rs_test_rand(&seed) * 40) - 20);
        snprintf(buf, sizeof buf, "%.*g", 1 + i % 19, x);
        const char *p = buf;
        double v, w = strtod(buf, NULL);
        ASSERT_EQ(rs__parse_double(&p, &v), 0);
        ASSERT_TRUE(memcmp(&v, &w, sizeof v) == 0);
    }
    static const char *const bad[] = {"", "-", ".", "e5", "nan", "inf", "1e", "1e+", "+.e1", "x1"};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        const char *p = bad[i];
        double v;
        ASSERT_EQ(rs__parse_double(&p, &v), -1);
        ASSERT_TRUE(p == bad[i]);
    }
}

/* Small batches give the same points as one big read; count_hint and format are reported. */
static void test_batches(void)
{
    enum { N = 3001 };
    static double xyz[3 * N], got[3 * N];
    static float nrm[3 * N];
    make_points(xyz, nrm, N, 3);
    const char *path = rs_test_tmp("batch.ply");
    rs_writer *w;
    ASSERT_EQ(rs_writer_open(rs_test_ctx(), &w, path, RS_FMT_PLY_BE, RS_CONTENT_POINTS, N, NULL), 0);
    rs_writer_set_normals(w, 0);
    ASSERT_EQ(rs_writer_points(w, xyz, NULL, N), 0);
    ASSERT_EQ(rs_writer_finish(w), 0);
    rs_reader *r;
    ASSERT_EQ(rs_reader_open(rs_test_ctx(), &r, path), 0);
    ASSERT_TRUE(strcmp(rs_reader_format(r), "ply-be") == 0);
    ASSERT_EQ(rs_reader_count_hint(r), N);
    ASSERT_EQ(rs_reader_has_normals(r), 0);
    size_t total = 0, n;
    float nb[3 * 7];
    do {
        ASSERT_EQ(rs_reader_read(r, got + 3 * total, nb, 7, &n), 0);
        ASSERT_TRUE(n <= 7 && total + n <= N);
        for (size_t i = 0; i < 3 * n; i++) ASSERT_TRUE(nb[i] == 0); /* zeros when the input has none */
        total += n;
    } while (n > 0);
    rs_reader_free(r);
    ASSERT_EQ(total, N);
    ASSERT_TRUE(memcmp(got, xyz, sizeof xyz) == 0);
    unlink(path);
}

/* Data after the last element is ignored with a warning; a missing file names the file. */
static void test_trailing_and_missing(void)
{
    const char *path = rs_test_tmp("trail.ply");
    const char *text = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
                       "property float z\nend_header\n1 2 3\n4 5 6\n";
    write_bytes(path, text, strlen(text));
    rs_reader *r;
    const char *err = rs_ctx_last_error(rs_test_ctx());
    ASSERT_EQ(rs_reader_open(rs_test_ctx(), &r, path), 0);
    double xyz[6];
    size_t n;
    ASSERT_EQ(rs_reader_read(r, xyz, NULL, 2, &n), 0);
    ASSERT_EQ(n, 1);
    ASSERT_EQ(rs_reader_read(r, xyz, NULL, 2, &n), 0);
    ASSERT_EQ(n, 0);
    ASSERT_EQ(rs_reader_warning_count(r), 1);
    ASSERT_TRUE(strstr(rs_reader_warning(r, 0), "data after the last element") != NULL);
    rs_reader_free(r);
    unlink(path);
    const char *gone = rs_test_tmp("does-not-exist.ply");
    ASSERT_EQ(rs_reader_open(rs_test_ctx(), &r, gone), RS_EIO);
    ASSERT_TRUE(strncmp(err, gone, strlen(gone)) == 0 && strchr(err, '\n') == NULL);
}

/* Errors on stdin name "<stdin>"; input arriving through a pipe is read without seeking. */
static void test_stdin_message(void)
{
    const char *text = "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
                       "property float z\nend_header\n1 2 3\n";
    int fds[2];
    ASSERT_EQ(pipe(fds), 0);
    ASSERT_EQ(write(fds[1], text, strlen(text)), (long)strlen(text));
    close(fds[1]);
    int saved = dup(0);
    dup2(fds[0], 0);
    close(fds[0]);
    int rc;
    char err[512];
    load_err("-", &rc, err, sizeof err);
    dup2(saved, 0);
    close(saved);
    ASSERT_EQ(rc, RS_ETRUNCATED);
    ASSERT_TRUE(strcmp(err, "<stdin>: vertex 1 (line 9): row truncated (end of file)") == 0);
}

/* A handle's failures go to the ctx it was opened with, and only there; a NULL ctx is RS_EPARAM. */
static void test_ctx_messages(void)
{
    rs_ctx *a, *b;
    ASSERT_EQ(rs_ctx_create(&a), 0);
    ASSERT_EQ(rs_ctx_create(&b), 0);
    const char *path = rs_test_tmp("short.ply");
    /* (a row long enough for two: the header's count passes the size check) */
    const char *text = "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
                       "property float z\nend_header\n1.000 2.000 3.000\n";
    write_bytes(path, text, strlen(text));
    rs_reader *r;
    ASSERT_EQ(rs_reader_open(a, &r, path), 0);
    double xyz[6];
    size_t n;
    int rc = 0;
    for (int i = 0; i < 3 && rc == 0; i++) rc = rs_reader_read(r, xyz, NULL, 1, &n);
    ASSERT_EQ(rc, RS_ETRUNCATED);
    ASSERT_TRUE(strncmp(rs_ctx_last_error(a), path, strlen(path)) == 0);
    ASSERT_TRUE(strstr(rs_ctx_last_error(a), "row truncated") != NULL);
    ASSERT_EQ(rs_reader_read(r, xyz, NULL, 1, &n), RS_ETRUNCATED);   /* sticky */
    ASSERT_TRUE(rs_ctx_last_error(b)[0] == '\0');
    rs_reader_free(r);
    rs_reader_free(NULL);
    ASSERT_EQ(rs_reader_open(NULL, &r, path), RS_EPARAM);
    rs_cloud c;
    ASSERT_EQ(rs_cloud_load(NULL, path, &c), RS_EPARAM);
    ASSERT_EQ(rs_cloud_load(b, path, &c), RS_ETRUNCATED);
    ASSERT_TRUE(strcmp(rs_ctx_last_error(a), rs_ctx_last_error(b)) == 0);
    rs_cloud_free(NULL);
    rs_mesh m;
    ASSERT_EQ(rs_mesh_load(NULL, path, &m), RS_EPARAM);
    rs_mesh_free(NULL);
    rs_ctx_free(a);
    rs_ctx_free(b);
    unlink(path);
}

/* ---- hostile headers and values (issue 12) ---------------------------------------------------- */

/* A binary element without properties: a few rows are skipped at no cost, 2^48 of them are refused
 * at the header (they were walked one by one: six days, deaf to signals). */
static void test_empty_element(void)
{
    static const char *const counts[] = {"5", "281474976710656"};
    char text[512], err[512];
    for (int i = 0; i < 2; i++) {
        int n = snprintf(text, sizeof text, "ply\nformat binary_little_endian 1.0\nelement junk %s\n"
                         "element vertex 1\nproperty float x\nproperty float y\nproperty float z\n"
                         "end_header\n", counts[i]);
        memset(text + n, 0, 12);
        const char *path = rs_test_tmp("empty.ply");
        write_bytes(path, text, (size_t)n + 12);
        int rc;
        load_err(path, &rc, err, sizeof err);
        if (i == 0) {
            ASSERT_EQ(rc, 0);
        } else {
            ASSERT_EQ(rc, RS_EFORMAT);
            ASSERT_TRUE(strstr(err, "empty.ply: header line 3: element junk has no properties but "
                                    "281474976710656 rows") != NULL);
        }
    }
    /* ascii: one empty line a row */
    ASSERT_EQ(load_text("ply\nformat ascii 1.0\nelement junk 2\nelement vertex 1\nproperty float x\n"
                        "property float y\nproperty float z\nend_header\n\n\n1 2 3\n", err, sizeof err), 1);
}

/* A reader stops with RS_EINTERRUPTED once its ctx's cancel flag is set (polled on every refill of
 * the input buffer, so every loop whose length depends on the input sees it). */
static void test_reader_cancel(void)
{
    enum { N = 200000 };   /* 4.8 MB: more than the 1 MiB buffer */
    static double xyz[3 * N];
    static float nrm[3 * N];
    make_points(xyz, nrm, N, 5);
    const char *path = rs_test_tmp("cancel.ply");
    rs_writer *w;
    ASSERT_EQ(rs_writer_open(rs_test_ctx(), &w, path, RS_FMT_PLY_BIN, RS_CONTENT_POINTS, N, NULL), 0);
    ASSERT_EQ(rs_writer_points(w, xyz, nrm, N), 0);
    ASSERT_EQ(rs_writer_finish(w), 0);
    rs_ctx *ctx;
    ASSERT_EQ(rs_ctx_create(&ctx), 0);
    volatile int stop = 1;
    ctx->cancel = &stop;
    rs_reader *r;
    ASSERT_EQ(rs_reader_open(ctx, &r, path), 0);
    size_t n = 0;
    int rc = rs_reader_read(r, xyz, nrm, N, &n);
    ASSERT_EQ(rc, RS_EINTERRUPTED);
    ASSERT_TRUE(strstr(rs_ctx_last_error(ctx), "cancel.ply: vertex ") != NULL);
    ASSERT_TRUE(strstr(rs_ctx_last_error(ctx), ": interrupted") != NULL);
    rs_reader_free(r);
    rs_ctx_free(ctx);
    unlink(path);
}

/* Normals beyond the float range (double in the file) are refused with the vertex, in ascii, in
 * binary and through the generic row decoder (before: they became inf in the caller's floats). */
static void test_normal_overflow(void)
{
    char err[512];
    const char *h = "ply\nformat ascii 1.0\nelement vertex 2\nproperty double x\nproperty double y\n"
                    "property double z\nproperty double nx\nproperty double ny\nproperty double nz\nend_header\n";
    char text[1024];
    snprintf(text, sizeof text, "%s0 0 0 0 0 1\n1 1 1 0 1e300 0\n", h);
    ASSERT_EQ(load_text(text, err, sizeof err), RS_EFORMAT);
    ASSERT_TRUE(strstr(err, "vertex 1 (line 12): normal component 1e+300 beyond the float range") != NULL);
    unsigned char buf[512];
    int n = snprintf((char *)buf, sizeof buf, "ply\nformat binary_big_endian 1.0\nelement vertex 2\n"
                     "property double x\nproperty double y\nproperty double z\nproperty double nx\n"
                     "property double ny\nproperty double nz\nend_header\n");
    for (int i = 0; i < 12; i++) {
        double v = i == 11 ? -1e300 : 0.5;
        unsigned char *d = buf + n + 8 * i;
        uint64_t u;
        memcpy(&u, &v, 8);
        for (int b = 0; b < 8; b++) d[b] = (unsigned char)(u >> (56 - 8 * b));
    }
    const char *path = rs_test_tmp("nrm.ply");
    write_bytes(path, buf, (size_t)n + 96);
    int rc;
    load_err(path, &rc, err, sizeof err);
    ASSERT_EQ(rc, RS_EFORMAT);
    ASSERT_TRUE(strstr(err, "nrm.ply: vertex 1: normal component -1e+300 beyond the float range") != NULL);
    /* a finite large normal that fits a float is taken */
    snprintf(text, sizeof text, "%s0 0 0 0 0 1\n1 1 1 0 1e38 0\n", h);
    ASSERT_EQ(load_text(text, err, sizeof err), 2);
}

/* Duplicate properties and a second element of a name are refused (before: accepted, the last x won,
 * and a second vertex element was read as another element). */
static void test_duplicates(void)
{
    char err[512];
    ASSERT_EQ(load_text("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
                        "property float x\nproperty float z\nend_header\n1 2 3 4\n", err, sizeof err), RS_EFORMAT);
    ASSERT_TRUE(strstr(err, "header line 6: property 'x' of element vertex declared twice") != NULL);
    ASSERT_EQ(load_text("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
                        "property float z\nelement vertex 1\nproperty float x\nproperty float y\n"
                        "property float z\nend_header\n1 2 3\n4 5 6\n", err, sizeof err), RS_EFORMAT);
    ASSERT_TRUE(strstr(err, "header line 7: a second element 'vertex' (the first at line 3)") != NULL);
}

/* Input bytes quoted in messages are escaped (control characters and non-ASCII as \xNN) and capped. */
static void test_quoted_bytes(void)
{
    char err[512], text[1024];
    snprintf(text, sizeof text, "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
             "property float z\nend_header\n1 2 \x1b[2J\xc3\xa9%s\n", "0123456789012345678901234567890123456789");
    ASSERT_EQ(load_text(text, err, sizeof err), RS_EFORMAT);
    ASSERT_TRUE(strstr(err, "bad number '\\x1b[2J\\xc3\\xa90123456789012345678901234567890123...'") != NULL);
    for (const char *c = err; *c; c++) ASSERT_TRUE(*c >= 0x20 && *c < 0x7F);
    ASSERT_EQ(load_text("ply\nformat ascii 1.0\nelement vert\x07x 1\nend_header\n", err, sizeof err), RS_EFORMAT);
    ASSERT_TRUE(strstr(err, "header line 3: element name 'vert\\x07x' is not printable ASCII") != NULL);
    char q[64];
    ASSERT_TRUE(strcmp(rs__quote(q, sizeof q, "a\\b\n", 4), "a\\x5cb\\x0a") == 0);
}

/* LAS scale factors and offsets must keep every coordinate a 32-bit integer can give finite and within
 * 1e18 (before: a scale of 1e300 gave infinite coordinates from rs_reader_read); a count that cannot
 * fit the file is refused at the header. */
static void test_las_scale(void)
{
    unsigned char b[600];
    size_t n = make_las(b);
    const char *path = rs_test_tmp("s.las");
    int rc;
    char err[512];
    putd(b + 139, 1e300);   /* Y scale factor */
    write_bytes(path, b, n);
    load_err(path, &rc, err, sizeof err);
    ASSERT_EQ(rc, RS_ERANGE);
    ASSERT_TRUE(strstr(err, "s.las: header: Y scale factor 1e+300 (byte 139) and Y offset 1000 (byte 163) give "
                            "coordinates beyond 1e18") != NULL);
    putd(b + 139, 0.002);
    putd(b + 171, 2e18);    /* Z offset */
    write_bytes(path, b, n);
    load_err(path, &rc, err, sizeof err);
    ASSERT_EQ(rc, RS_ERANGE);
    ASSERT_TRUE(strstr(err, "Z offset 2e+18 (byte 171)") != NULL);
    putd(b + 171, 2000.0);
    putd(b + 131, NAN);
    write_bytes(path, b, n);
    load_err(path, &rc, err, sizeof err);
    ASSERT_EQ(rc, RS_EFORMAT);
    ASSERT_TRUE(strstr(err, "header: X scale factor (byte 131) is nan") != NULL);
    putd(b + 131, 0.001);
    b[247] = 200;           /* 200 points in a file of 3 */
    write_bytes(path, b, n);
    load_err(path, &rc, err, sizeof err);
    ASSERT_EQ(rc, RS_ETRUNCATED);
    ASSERT_TRUE(strstr(err, "header: 200 points of 32 bytes from byte 385 do not fit") != NULL);
    unlink(path);
}

/* A leading zstd skippable frame (magic 0x184D2A50-5F, RFC 8878 3.1.2) is recognised and stepped over
 * (before: the input was taken for XYZ text). */
static void test_zstd_skippable(void)
{
    size_t len = strlen(ascii_ply), cap = 64 + ZSTD_compressBound(len);
    unsigned char *z = malloc(cap);
    const unsigned char skip[12] = {0x5A, 0x2A, 0x4D, 0x18, 4, 0, 0, 0, 'j', 'u', 'n', 'k'};
    memcpy(z, skip, sizeof skip);
    size_t zn = ZSTD_compress(z + sizeof skip, cap - sizeof skip, ascii_ply, len, 3);
    ASSERT_TRUE(!ZSTD_isError(zn));
    const char *path = rs_test_tmp("skip.ply.zst");
    write_bytes(path, z, sizeof skip + zn);
    rs_cloud c;
    ASSERT_EQ(load(path, &c), 3);
    ASSERT_TRUE(c.xyz[0] == 0.5 && c.xyz[8] == 6.5);
    rs_cloud_free(&c);
    free(z);
    unlink(path);
}

/* ---- shared data ------------------------------------------------------------------------------ */

/* Count of points in rel and its first point; skipped (returns 0) if the file is absent. */
static int check_data(const char *rel, long count, double x, double y, double z, double tol)
{
    const char *path = rs_test_data(rel);
    if (!path) return 0;
    rs_cloud c;
    long n = load(path, &c);
    if (n != count) {
        fprintf(stderr, "%s: %ld points, want %ld\n", rel, n, count);
        if (n >= 0) rs_cloud_free(&c);
        return 1;
    }
    int bad = fabs(c.xyz[0] - x) > tol || fabs(c.xyz[1] - y) > tol || fabs(c.xyz[2] - z) > tol;
    if (bad) fprintf(stderr, "%s: first point %.9g %.9g %.9g\n", rel, c.xyz[0], c.xyz[1], c.xyz[2]);
    rs_cloud_free(&c);
    return bad;
}

static void test_shared_clouds(void)
{
    ASSERT_EQ(check_data("bunny/reconstruction/bun_zipper.ply", 35947, -0.0378297, 0.12794, 0.00447467, 1e-9), 0);
    ASSERT_EQ(check_data("horse/horse.ply", 48485, -0.002022, -0.0401785, -0.000863, 1e-7), 0);
    ASSERT_EQ(check_data("igea/igea.ply", 134345, 0.008178, -0.049651, 0.014658, 1e-7), 0);
    ASSERT_EQ(check_data("bunny/scans/bun000.ply.zst", 40256, -0.06325, 0.0359793, 0.0420873, 1e-9), 0);
    ASSERT_EQ(check_data("armadillo/armadillo.obj", 43243, -0.354446, 0.351858, 0.219842, 1e-12), 0);
    ASSERT_EQ(check_data("lidar/autzen_trim.las", 110000, 637177.98, 849393.95, 411.19, 1e-6), 0);
}

/* Triangle count of a shared mesh, or -1 if absent. */
static long mesh_tris(const char *rel, size_t *verts)
{
    const char *path = rs_test_data(rel);
    if (!path) return -1;
    rs_mesh m;
    char err[512];
    int rc = mesh_load(path, &m, err, sizeof err);
    if (rc < 0) return rc;
    long n = (long)m.tri_count;
    *verts = m.vertex_count;
    rs_mesh_free(&m);
    return n;
}

static void test_shared_meshes(void)
{
    static const struct { const char *rel; long verts, tris; } t[] = {
        {"bunny/reconstruction/bun_zipper.ply", 35947, 69451}, {"horse/horse.ply", 48485, 96966},
        {"igea/igea.ply", 134345, 268686}, {"armadillo/armadillo.obj", 43243, 86482}};
    for (size_t i = 0; i < sizeof t / sizeof t[0]; i++) {
        size_t verts = 0;
        long n = mesh_tris(t[i].rel, &verts);
        if (n == -1) continue;
        ASSERT_EQ(n, t[i].tris);
        ASSERT_EQ(verts, t[i].verts);
    }
}

/* ---- files that leave nothing behind (tmpfile.c) ---------------------------------------------- */

/* 1 if dir has exactly one entry, copied to out; else 0. */
static int only_entry(const char *dir, char *out, size_t size)
{
    DIR *d = opendir(dir);
    int n = 0;
    if (!d) return 0;
    for (struct dirent *e; (e = readdir(d));)
        if (strcmp(e->d_name, ".") && strcmp(e->d_name, "..")) n++, snprintf(out, size, "%s", e->d_name);
    closedir(d);
    return n == 1;
}

/* One output through rs__out_create/commit in dir (anonymous or named by try_anon), over an old file. */
static void out_file_case(int try_anon)
{
    char dir[600], path[700], name[256], *back;
    size_t n;
    snprintf(dir, sizeof dir, "%s", rs_test_tmp(try_anon ? "out_anon" : "out_named"));
    mkdir(dir, 0700);
    snprintf(path, sizeof path, "%s/f.ply", dir);
    write_bytes(path, "old", 3);
    chmod(path, 0640);
    rs__outfile o;
    /* abandoned: the old file stays, nothing else */
    ASSERT_EQ(rs__out_create(&o, path, 0640, try_anon), 0);
    if (try_anon && !o.anon) {
        rs__out_abandon(&o);
        SKIP("no O_TMPFILE in the test's temporary directory");
    }
    ASSERT_TRUE(o.anon == try_anon && o.named == !try_anon);
    ASSERT_EQ(write(o.fd, "new", 3), 3);
    ASSERT_EQ(dir_entries(dir), try_anon ? 1 : 2);   /* the anonymous file has no name */
    if (!try_anon) ASSERT_TRUE(only_entry(dir, name, sizeof name) == 0);
    rs__out_abandon(&o);
    ASSERT_TRUE(only_entry(dir, name, sizeof name) && !strcmp(name, "f.ply"));
    ASSERT_TRUE((back = read_bytes(path, &n)) && n == 3 && !memcmp(back, "old", 3));
    free(back);
    /* committed: replaces the old file, mode as given, nothing else left */
    ASSERT_EQ(rs__out_create(&o, path, 0640, try_anon), 0);
    ASSERT_EQ(write(o.fd, "newer", 5), 5);
    ASSERT_EQ(rs__out_commit(&o, path), 0);
    rs__out_abandon(&o);
    ASSERT_TRUE(only_entry(dir, name, sizeof name) && !strcmp(name, "f.ply"));
    ASSERT_TRUE((back = read_bytes(path, &n)) && n == 5 && !memcmp(back, "newer", 5));
    free(back);
    struct stat st;
    ASSERT_TRUE(stat(path, &st) == 0 && (st.st_mode & 07777) == 0640);
    unlink(path);
    /* a commit that fails (the target is a non-empty directory): it is untouched, nothing left */
    char inner[800];
    mkdir(path, 0700);
    snprintf(inner, sizeof inner, "%s/keep", path);
    write_bytes(inner, "k", 1);
    ASSERT_EQ(rs__out_create(&o, path, 0644, try_anon), 0);
    ASSERT_TRUE(rs__out_commit(&o, path) < 0);
    rs__out_abandon(&o);
    ASSERT_TRUE(only_entry(dir, name, sizeof name) && !strcmp(name, "f.ply"));
    ASSERT_TRUE(only_entry(path, name, sizeof name) && !strcmp(name, "keep"));
    unlink(inner);
    rmdir(path);
    rmdir(dir);
}

static void test_out_named(void) { out_file_case(0); }   /* the fallback where O_TMPFILE is missing */
static void test_out_anon(void) { out_file_case(1); }

/* rs__tmp_anon leaves no name in dir in either mode, and the file reads back what was written. */
static void test_tmp_anon(void)
{
    const char *dir = rs_test_tmp("anon");
    mkdir(dir, 0700);
    for (int try_anon = 0; try_anon < 2; try_anon++) {
        int fd = rs__tmp_anon(dir, "spill", try_anon);
        ASSERT_TRUE(fd >= 0);
        ASSERT_EQ(dir_entries(dir), 0);
        char buf[4] = {0};
        ASSERT_EQ(pwrite(fd, "abc", 3, 0), 3);
        ASSERT_EQ(pread(fd, buf, 3, 0), 3);
        ASSERT_TRUE(!strcmp(buf, "abc"));
        close(fd);
    }
    ASSERT_TRUE(rs__tmp_anon(rs_test_tmp("no-such-dir"), "spill", 1) < 0);
    ASSERT_TRUE(rs__tmp_anon(rs_test_tmp("no-such-dir"), "spill", 0) < 0);
    rmdir(dir);
}

int main(int argc, char **argv)
{
    RUN_TEST(test_points_ascii);
    RUN_TEST(test_points_le);
    RUN_TEST(test_points_be);
    RUN_TEST(test_points_xyz);
    RUN_TEST(test_splats_ascii);
    RUN_TEST(test_splats_le);
    RUN_TEST(test_splats_be);
    RUN_TEST(test_splats_xyz);
    RUN_TEST(test_writer_hint_and_abort);
    RUN_TEST(test_writer_empty);
    RUN_TEST(test_truncation_ascii);
    RUN_TEST(test_truncation_binary);
    RUN_TEST(test_truncated_message);
    RUN_TEST(test_lying_header);
    RUN_TEST(test_unknown_type);
    RUN_TEST(test_nan_inf);
    RUN_TEST(test_unknown_keyword_warns);
    RUN_TEST(test_element_order_and_lists);
    RUN_TEST(test_binary_lists_and_range);
    RUN_TEST(test_tristrips);
    RUN_TEST(test_xyz_variants);
    RUN_TEST(test_obj);
    RUN_TEST(test_las);
    RUN_TEST(test_reader_ranges);
    RUN_TEST(test_reader_range_limits);
    RUN_TEST(test_zstd);
    RUN_TEST(test_zstd_large);
    RUN_TEST(test_pipe);
    RUN_TEST(test_number_parser);
    RUN_TEST(test_batches);
    RUN_TEST(test_trailing_and_missing);
    RUN_TEST(test_stdin_message);
    RUN_TEST(test_ctx_messages);
    RUN_TEST(test_empty_element);
    RUN_TEST(test_reader_cancel);
    RUN_TEST(test_normal_overflow);
    RUN_TEST(test_duplicates);
    RUN_TEST(test_quoted_bytes);
    RUN_TEST(test_las_scale);
    RUN_TEST(test_zstd_skippable);
    RUN_TEST(test_zstd_memory);
    RUN_TEST(test_shared_clouds);
    RUN_TEST(test_out_named);
    RUN_TEST(test_out_anon);
    RUN_TEST(test_tmp_anon);
    RUN_TEST(test_shared_meshes);
    return rs_test_finish(argv[0]);
}
