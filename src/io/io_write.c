/* io_write.c - writers for splats and points: PLY binary LE (default), ascii (%.17g doubles, %.9g floats:
 * values round-trip exactly), binary BE, XYZ text, and LAS (rows handed to io_las_write.c). Output goes through a 1 MiB buffer to an anonymous
 * file in the target's directory (tmpfile.c: O_TMPFILE, else a temporary name beside it), put into
 * place by rs_writer_finish (rs_writer_free drops it). With an
 * unknown count the PLY header carries a padding comment and is rewritten in place (same length) at
 * finish; on a pipe the body is spooled to an already-unlinked file in tmp_dir and copied after the
 * header. Failures are sticky and their messages go to the writer's ctx. */
#include <stdio.h>
#include <errno.h>
#include <fcntl.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "io/io.h"

#define OUT_CAP ((size_t)1 << 20)
#define ROW_MAX 4096 /* longest text row (the splat and 32 attributes of 26 characters at most) */
#define PAD_MAX 21   /* header padding characters when the count is 0 (20 digits max) */

struct rs_writer {
    rs_ctx *ctx;               /* borrowed: receives the messages of failures */
    rs_format fmt;
    rs_content content;
    int with_normals, started, swap;
    int status;                /* sticky error */
    uint64_t hint, count;
    int fd, own_fd;            /* the output: temporary file, a named non-regular file, or stdout */
    int spool;                 /* unlinked spool file for the body (pipe, unknown count), or -1 */
    int patch;                 /* header is rewritten in place at close */
    size_t header_len;
    char *path;                /* target (NULL for stdout) */
    rs__outfile out;           /* the file under construction (out.tmp NULL when writing directly) */
    char tmp_dir[512];
    unsigned char *buf;
    size_t len;
    rs__las_out *las;          /* LAS output (io_las_write.c), which spools its rows itself */
    rs_attr_schema attr;       /* the rows' attributes (rs_writer_set_attributes) */
    void (*warning)(void *user, const char *message);
    void *warning_user;
};

/* How an attribute is written to PLY: 'u' uchar (colours, classification), 'f' float, 'd' double. */
static char ply_attr_type(const rs_attr *a)
{
    static const char *const uchar_names[] = {"red", "green", "blue", "alpha", "classification"};
    for (size_t i = 0; i < sizeof uchar_names / sizeof *uchar_names; i++)
        if (strcmp(a->name, uchar_names[i]) == 0) return 'u';
    return a->type == RS_ATTR_F64 ? 'd' : 'f';
}

/* The PLY (and XYZ) name of an attribute: the viewers' own for colours, intensity and classification,
 * else scalar_NAME (CloudCompare's scalar fields). */
static void ply_attr_name(char *out, size_t size, const rs_attr *a)
{
    int own = ply_attr_type(a) == 'u' || strcmp(a->name, "intensity") == 0;
    snprintf(out, size, "%s%s", own ? "" : "scalar_", a->name);
}

/* An attribute value as a uchar: rounded, clamped to 0-255 (NaN: 0). */
static unsigned char to_uchar(double v)
{
    return v >= 255 ? 255 : v > 0 ? (unsigned char)(v + 0.5) : 0;
}

static int wfail(rs_writer *w, int status, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;

/* Set w's ctx message to "path: " + fmt and make status sticky. */
static int wfail(rs_writer *w, int status, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    rs__ctx_vfail(w->ctx, status, w->path ? w->path : "<stdout>", fmt, ap);
    va_end(ap);
    w->status = status;
    return status;
}

static int host_le(void)
{
    const uint16_t one = 1;
    unsigned char c;
    memcpy(&c, &one, 1);
    return c == 1;
}

/* write() all of s, retrying on EINTR and short writes. */
static int write_all(rs_writer *w, int fd, const void *s, size_t n)
{
    const unsigned char *p = s;
    while (n > 0) {
        ssize_t k = write(fd, p, n);
        if (k < 0 && errno == EINTR) continue;
        if (k <= 0) return wfail(w, RS_EIO, "write: %s", k < 0 ? strerror(errno) : "no progress");
        p += k;
        n -= (size_t)k;
    }
    return 0;
}

static int flush(rs_writer *w)
{
    int fd = w->spool >= 0 ? w->spool : w->fd;
    int rc = write_all(w, fd, w->buf, w->len);
    w->len = 0;
    return rc;
}

/* ---- header ----------------------------------------------------------------------------------- */

static int digits(uint64_t v)
{
    int d = 1;
    while (v >= 10) v /= 10, d++;
    return d;
}

/* Append s to the header being built. */
static void hput(char *out, size_t *len, const char *s)
{
    size_t n = strlen(s);
    memcpy(out + *len, s, n);
    *len += n;
}

/* PLY header for count elements; if pad, a padding comment keeps the length independent of count. */
static size_t make_header(const rs_writer *w, uint64_t count, int pad, char *out)
{
    static const char *const fmts[] = {"binary_little_endian", "ascii", "binary_big_endian"};
    /* scalar_count is `int`, not `uint`: Open3D's tensor reader skips uint properties (a cluster never
     * nears 2^31 points: a tile that large exceeds any memory budget). */
    static const char *const splat_props[] = {
        "double x", "double y", "double z", "float nx", "float ny", "float nz", "float radius",
        "float scalar_major_x", "float scalar_major_y", "float scalar_major_z", "float scalar_axis_major",
        "float scalar_axis_minor", "float scalar_k1", "float scalar_k2", "int scalar_count"};
    char line[128];
    size_t len = 0;
    snprintf(line, sizeof line, "ply\nformat %s 1.0\ncomment resplat %s\n", fmts[w->fmt], RS_VERSION_STRING);
    hput(out, &len, line);
    if (pad) {
        int n = PAD_MAX - digits(count);
        memcpy(line, "comment ", 8);
        memset(line + 8, '-', (size_t)n);
        line[8 + n] = '\n';
        line[9 + n] = '\0';
        hput(out, &len, line);
    }
    snprintf(line, sizeof line, "element vertex %llu\n", (unsigned long long)count);
    hput(out, &len, line);
    size_t np = w->content == RS_CONTENT_SPLATS ? 15 : w->with_normals ? 6 : 3;
    for (size_t i = 0; i < np; i++) {
        snprintf(line, sizeof line, "property %s\n", splat_props[i]);
        hput(out, &len, line);
    }
    for (unsigned i = 0; i < w->attr.count; i++) {
        char t = ply_attr_type(&w->attr.attr[i]), name[RS_ATTR_NAME + 8];
        ply_attr_name(name, sizeof name, &w->attr.attr[i]);
        snprintf(line, sizeof line, "property %s %s\n", t == 'u' ? "uchar" : t == 'd' ? "double" : "float", name);
        hput(out, &len, line);
    }
    hput(out, &len, "end_header\n");
    return len;
}

/* The first line of an XYZ output naming its columns (splats, or points with attributes). */
static void xyz_names(rs_writer *w)
{
    static const char splat_names[] = "x y z nx ny nz radius scalar_major_x scalar_major_y scalar_major_z "
                                      "scalar_axis_major scalar_axis_minor scalar_k1 scalar_k2 scalar_count";
    const char *base = w->content == RS_CONTENT_SPLATS ? splat_names : w->with_normals ? "x y z nx ny nz" : "x y z";
    size_t n = strlen(base);
    memcpy(w->buf, base, n);
    for (unsigned i = 0; i < w->attr.count; i++) {
        char name[RS_ATTR_NAME + 8];
        ply_attr_name(name, sizeof name, &w->attr.attr[i]);
        n += (size_t)snprintf((char *)w->buf + n, OUT_CAP - n, " %s", name);
    }
    w->buf[n++] = '\n';
    w->len = n;
}

/* Write the header (or decide to spool) before the first row. */
static int start(rs_writer *w)
{
    w->started = 1;
    /* a first line naming the columns, so that readers (ours, PDAL, CloudCompare) take the normals */
    if (w->fmt == RS_FMT_XYZ && (w->content == RS_CONTENT_SPLATS || w->attr.count)) xyz_names(w);
    if (w->fmt == RS_FMT_XYZ || w->fmt == RS_FMT_LAS) return 0;
    if (w->hint == 0 && !w->out.tmp) {
        w->spool = rs__tmp_anon(w->tmp_dir, "resplat-spool", 1);
        if (w->spool < 0) return wfail(w, RS_EIO, "spool file in %s: %s", w->tmp_dir, strerror(-w->spool));
        return 0;
    }
    w->patch = w->hint == 0;
    w->header_len = make_header(w, w->hint, w->patch, (char *)w->buf);
    w->len = w->header_len;
    return 0;
}

/* ---- rows ------------------------------------------------------------------------------------- */

static uint32_t bswap32(uint32_t v)
{
    return (v >> 24) | ((v >> 8) & 0xff00u) | ((v << 8) & 0xff0000u) | (v << 24);
}

/* Copy n 4-byte values (floats or uint32) to d, byte-swapped if swap. */
static unsigned char *put4(unsigned char *d, const void *v, size_t n, int swap)
{
    if (!swap) {
        memcpy(d, v, 4 * n);
        return d + 4 * n;
    }
    for (size_t i = 0; i < n; i++, d += 4) {
        uint32_t u;
        memcpy(&u, (const unsigned char *)v + 4 * i, 4);
        u = bswap32(u);
        memcpy(d, &u, 4);
    }
    return d;
}

/* Copy n doubles to d, byte-swapped if swap. */
static unsigned char *put8(unsigned char *d, const double *v, size_t n, int swap)
{
    if (!swap) {
        memcpy(d, v, 8 * n);
        return d + 8 * n;
    }
    for (size_t i = 0; i < n; i++, d += 8) {
        uint64_t u;
        memcpy(&u, &v[i], 8);
        u = (uint64_t)bswap32((uint32_t)u) << 32 | bswap32((uint32_t)(u >> 32));
        memcpy(d, &u, 8);
    }
    return d;
}

/* One splat as a binary row (72 bytes). */
static size_t splat_bin(unsigned char *d, const rs_splat *s, int swap)
{
    const float f[11] = {s->normal[0], s->normal[1], s->normal[2], s->radius, s->major[0], s->major[1],
                         s->major[2], s->axis_major, s->axis_minor, s->k1, s->k2};
    unsigned char *p = put8(d, s->center, 3, swap);
    p = put4(p, f, 11, swap);
    p = put4(p, &s->point_count, 1, swap);
    return (size_t)(p - d);
}

static size_t splat_text(char *d, const rs_splat *s)
{
    int n = snprintf(d, ROW_MAX, "%.17g %.17g %.17g %.9g %.9g %.9g %.9g %.9g %.9g %.9g %.9g %.9g %.9g %.9g %u\n",
                     s->center[0], s->center[1], s->center[2], s->normal[0], s->normal[1], s->normal[2],
                     s->radius, s->major[0], s->major[1], s->major[2], s->axis_major, s->axis_minor,
                     s->k1, s->k2, (unsigned)s->point_count);
    return n > 0 ? (size_t)n : 0;
}

static size_t point_bin(unsigned char *d, const double *x, const float *nrm, int with_normals, int swap)
{
    static const float zero[3] = {0, 0, 0};
    unsigned char *p = put8(d, x, 3, swap);
    if (with_normals) p = put4(p, nrm ? nrm : zero, 3, swap);
    return (size_t)(p - d);
}

static size_t point_text(char *d, const double *x, const float *nrm, int with_normals)
{
    int n;
    if (!with_normals) n = snprintf(d, ROW_MAX, "%.17g %.17g %.17g\n", x[0], x[1], x[2]);
    else if (!nrm) n = snprintf(d, ROW_MAX, "%.17g %.17g %.17g 0 0 0\n", x[0], x[1], x[2]);
    else n = snprintf(d, ROW_MAX, "%.17g %.17g %.17g %.9g %.9g %.9g\n", x[0], x[1], x[2], nrm[0], nrm[1], nrm[2]);
    return n > 0 ? (size_t)n : 0;
}

/* The attribute values of one row (row: NULL for zeros) after a binary row at d; bytes written. */
static size_t attr_bin(const rs_writer *w, unsigned char *d, const unsigned char *row)
{
    unsigned char *p = d;
    for (unsigned i = 0; i < w->attr.count; i++) {
        double v = row ? rs_attr_get(&w->attr, row, i) : 0;
        char t = ply_attr_type(&w->attr.attr[i]);
        if (t == 'u') {
            *p++ = to_uchar(v);
        } else if (t == 'd') {
            p = put8(p, &v, 1, w->swap);
        } else {
            float f = rs__attr_f32(v);
            p = put4(p, &f, 1, w->swap);
        }
    }
    return (size_t)(p - d);
}

/* The same as text, replacing the '\n' that ends the row at d[-1]; bytes added. */
static size_t attr_text(const rs_writer *w, char *d, const unsigned char *row)
{
    char *p = d - 1;
    for (unsigned i = 0; i < w->attr.count; i++) {
        double v = row ? rs_attr_get(&w->attr, row, i) : 0;
        char t = ply_attr_type(&w->attr.attr[i]);
        int k = t == 'u' ? snprintf(p, 8, " %u", (unsigned)to_uchar(v))
                : t == 'd' ? snprintf(p, 32, " %.17g", v) : snprintf(p, 32, " %.9g", (double)rs__attr_f32(v));
        p += k > 0 ? k : 0;
    }
    *p++ = '\n';
    return (size_t)(p - d);
}

/* The LAS module's result, made sticky. */
static int las_status(rs_writer *w, int rc)
{
    if (rc < 0) w->status = rc;
    return rc;
}

/* Common entry checks of the row writers. */
static int begin_rows(rs_writer *w, rs_content want)
{
    if (w->status < 0) return w->status;
    if (w->content != want) return wfail(w, RS_EPARAM, "writer opened for %s", want ? "splats" : "points");
    return w->started ? 0 : start(w);
}

int rs_writer_splats(rs_writer *w, const rs_splat *s, size_t n)
{
    return rs_writer_splats_attrs(w, s, NULL, n);
}

int rs_writer_splats_attrs(rs_writer *w, const rs_splat *s, const void *attrs, size_t n)
{
    if (!w) return RS_EPARAM;
    if (!s && n) return rs__ctx_fail(w->ctx, RS_EPARAM, "rs_writer_splats: NULL splats");
    RS_TRY(begin_rows(w, RS_CONTENT_SPLATS));
    const unsigned char *a = w->attr.count ? attrs : NULL;
    if (w->las) {
        RS_TRY(las_status(w, rs__las_out_splats(w->las, s, a, n)));
        w->count += n;
        return 0;
    }
    int text = w->fmt == RS_FMT_PLY_ASCII || w->fmt == RS_FMT_XYZ;
    for (size_t i = 0; i < n; i++) {
        if (OUT_CAP - w->len < ROW_MAX) RS_TRY(flush(w));
        const unsigned char *row = a ? a + i * w->attr.stride : NULL;
        if (text) {
            w->len += splat_text((char *)w->buf + w->len, &s[i]);
            if (w->attr.count) w->len += attr_text(w, (char *)w->buf + w->len, row);
        } else {
            w->len += splat_bin(w->buf + w->len, &s[i], w->swap);
            if (w->attr.count) w->len += attr_bin(w, w->buf + w->len, row);
        }
    }
    w->count += n;
    return 0;
}

int rs_writer_points(rs_writer *w, const double *xyz, const float *normals, size_t n)
{
    return rs_writer_points_attrs(w, xyz, normals, NULL, n);
}

int rs_writer_points_attrs(rs_writer *w, const double *xyz, const float *normals, const void *attrs, size_t n)
{
    if (!w) return RS_EPARAM;
    if (!xyz && n) return rs__ctx_fail(w->ctx, RS_EPARAM, "rs_writer_points: NULL points");
    RS_TRY(begin_rows(w, RS_CONTENT_POINTS));
    const unsigned char *a = w->attr.count ? attrs : NULL;
    if (w->las) {
        RS_TRY(las_status(w, rs__las_out_points(w->las, xyz, normals, a, n)));
        w->count += n;
        return 0;
    }
    int text = w->fmt == RS_FMT_PLY_ASCII || w->fmt == RS_FMT_XYZ;
    for (size_t i = 0; i < n; i++) {
        if (OUT_CAP - w->len < ROW_MAX) RS_TRY(flush(w));
        const float *nr = normals ? normals + 3 * i : NULL;
        const unsigned char *row = a ? a + i * w->attr.stride : NULL;
        if (text) {
            w->len += point_text((char *)w->buf + w->len, xyz + 3 * i, nr, w->with_normals);
            if (w->attr.count) w->len += attr_text(w, (char *)w->buf + w->len, row);
        } else {
            w->len += point_bin(w->buf + w->len, xyz + 3 * i, nr, w->with_normals, w->swap);
            if (w->attr.count) w->len += attr_bin(w, w->buf + w->len, row);
        }
    }
    w->count += n;
    return 0;
}

int rs_writer_set_attributes(rs_writer *w, const rs_attr_schema *schema)
{
    if (!w) return RS_EPARAM;
    if (w->status < 0) return w->status;
    if (w->started) return wfail(w, RS_EPARAM, "rs_writer_set_attributes: after the first write");
    if (!schema || schema->count > RS_ATTR_MAX) return wfail(w, RS_EPARAM, "rs_writer_set_attributes: bad schema");
    w->attr = *schema;
    if (w->las) RS_TRY(las_status(w, rs__las_out_attrs(w->las, &w->attr)));
    return 0;
}

void rs_writer_set_warning(rs_writer *w, void (*warning)(void *user, const char *message), void *user)
{
    if (!w) return;
    w->warning = warning, w->warning_user = user;
    if (w->las) rs__las_out_warning(w->las, warning, user);
}

void rs_writer_set_normals(rs_writer *w, int with_normals)
{
    if (w && !w->started && w->content == RS_CONTENT_POINTS) w->with_normals = with_normals != 0;
}

/* ---- open and close --------------------------------------------------------------------------- */

/* Create the file under construction (anonymous, or ".NAME.tmp.XXXXXX" beside path), with the
 * target's mode (or 0644). */
static int open_temp(rs_writer *w, const struct stat *old)
{
    int rc = rs__out_create(&w->out, w->path, old ? (old->st_mode & 07777) : 0644, 1);
    if (rc < 0) return wfail(w, RS_EIO, "cannot create a temporary file beside it: %s", strerror(-rc));
    w->fd = w->out.fd;
    return 0;
}

/* Choose the output descriptor: stdout, an existing non-regular file, or a temporary file. */
static int open_output(rs_writer *w, const char *path)
{
    if (strcmp(path, "-") == 0) {
        w->fd = 1;
        rs__pipe_widen(w->fd);
        return 0;
    }
    w->path = malloc(strlen(path) + 1);
    if (!w->path) return wfail(w, RS_ENOMEM, "out of memory");
    strcpy(w->path, path);
    struct stat st;
    int exists = stat(path, &st) == 0;
    if (exists && !S_ISREG(st.st_mode)) {
        do w->fd = open(path, O_WRONLY);
        while (w->fd < 0 && errno == EINTR);
        if (w->fd < 0) return wfail(w, RS_EIO, "open: %s", strerror(errno));
        w->own_fd = 1;
        rs__pipe_widen(w->fd);
        return 0;
    }
    return open_temp(w, exists ? &st : NULL);
}

static void writer_free(rs_writer *w)
{
    rs__las_out_free(w->las);
    if (w->spool >= 0) close(w->spool);
    if (w->own_fd && w->fd >= 0) close(w->fd);
    rs__out_abandon(&w->out);
    free(w->path);
    free(w->buf);
    free(w);
}

int rs_writer_open(rs_ctx *ctx, rs_writer **out, const char *path, rs_format fmt, rs_content content,
                   uint64_t count_hint, const char *tmp_dir)
{
    if (!ctx) return RS_EPARAM;
    if (!out || !path || (unsigned)fmt > RS_FMT_LAS || (unsigned)content > RS_CONTENT_POINTS)
        return rs__ctx_fail(ctx, RS_EPARAM, "rs_writer_open: bad argument");
    rs_writer *w = calloc(1, sizeof *w);
    if (!w || !(w->buf = malloc(OUT_CAP))) {
        free(w);
        return rs__ctx_fail(ctx, RS_ENOMEM, "%s: out of memory", strcmp(path, "-") ? path : "<stdout>");
    }
    w->ctx = ctx;
    w->fmt = fmt;
    w->content = content;
    w->with_normals = 1;
    w->hint = count_hint;
    w->fd = w->spool = -1;
    w->swap = fmt == RS_FMT_PLY_BE ? host_le() : fmt == RS_FMT_PLY_BIN ? !host_le() : 0;
    const char *td = tmp_dir ? tmp_dir : getenv("TMPDIR");
    snprintf(w->tmp_dir, sizeof w->tmp_dir, "%s", td && *td ? td : "/tmp");
    int rc = open_output(w, path);
    if (rc == 0 && fmt == RS_FMT_LAS)
        rc = rs__las_out_open(&w->las, ctx, w->path ? w->path : "<stdout>", content == RS_CONTENT_SPLATS, w->tmp_dir);
    if (rc < 0) {
        writer_free(w);
        return rc;
    }
    *out = w;
    return 0;
}

/* Copy the spooled body after the header, which is written now that the count is known. */
static int copy_spool(rs_writer *w)
{
    size_t n = make_header(w, w->count, 0, (char *)w->buf);
    RS_TRY(write_all(w, w->fd, w->buf, n));
    if (lseek(w->spool, 0, SEEK_SET) < 0) return wfail(w, RS_EIO, "spool: %s", strerror(errno));
    for (;;) {
        ssize_t k = read(w->spool, w->buf, OUT_CAP);
        if (k < 0 && errno == EINTR) continue;
        if (k < 0) return wfail(w, RS_EIO, "spool: %s", strerror(errno));
        if (k == 0) return 0;
        RS_TRY(write_all(w, w->fd, w->buf, (size_t)k));
    }
}

/* Rewrite the padded header in place with the true count. */
static int patch_header(rs_writer *w)
{
    char *h = (char *)w->buf;
    size_t n = make_header(w, w->count, 1, h);
    if (n != w->header_len) return wfail(w, RS_EIO, "header length changed");
    for (size_t done = 0; done < n;) {
        ssize_t k = pwrite(w->fd, h + done, n - done, (off_t)done);
        if (k < 0 && errno == EINTR) continue;
        if (k <= 0) return wfail(w, RS_EIO, "rewriting the header: %s", k < 0 ? strerror(errno) : "no progress");
        done += (size_t)k;
    }
    return 0;
}

static int finish(rs_writer *w)
{
    if (w->status < 0) return w->status;
    if (!w->started) RS_TRY(start(w));
    if (w->hint && w->count != w->hint)
        return wfail(w, RS_EPARAM, "wrote %llu elements but count_hint was %llu", (unsigned long long)w->count,
                     (unsigned long long)w->hint);
    if (w->las) RS_TRY(las_status(w, rs__las_out_finish(w->las, w->fd, w->with_normals)));
    RS_TRY(flush(w));
    if (w->spool >= 0) RS_TRY(copy_spool(w));
    if (w->patch) RS_TRY(patch_header(w));
    if (w->out.tmp) {
        w->fd = -1;   /* closed by rs__out_commit */
        int rc = rs__out_commit(&w->out, w->path);
        if (rc < 0) return wfail(w, RS_EIO, "putting it in place: %s", strerror(-rc));
        return 0;
    }
    if (w->own_fd) {
        int fd = w->fd;
        w->fd = -1;
        if (close(fd) < 0) return wfail(w, RS_EIO, "close: %s", strerror(errno));
    }
    return 0;
}

int rs_writer_finish(rs_writer *w)
{
    if (!w) return RS_EPARAM;
    int rc = finish(w);
    writer_free(w);
    return rc;
}

void rs_writer_free(rs_writer *w)
{
    if (w) writer_free(w);
}

int rs_writer_copy_georef(rs_writer *w, const rs_reader *r)
{
    if (!w) return RS_EPARAM;
    if (w->status < 0) return w->status;
    if (!w->las || !r || !r->las_geo) return 0;
    return las_status(w, rs__las_out_geo(w->las, r->las_geo));
}
