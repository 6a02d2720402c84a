/* io_las_write.c - LAS 1.4 output, point data format 6, the splat properties (or a point's normal) as
 * extra bytes described by a LASF_Spec 4 record, so that PDAL, LAStools and CloudCompare show them.
 * The header needs the count and the bounds, known only at the end, so rows are spooled raw to an
 * unlinked file in tmp_dir and the whole file (header, VLRs, records, EVLRs) is written in one pass
 * at finish: a pipe gets the bytes a file gets, and the memory used is two 1 MiB buffers. A LAS input's
 * scale, offset, system identifier and coordinate records are kept byte for byte; otherwise the scale
 * is 0.0001 (0.1 mm in metres), or the finest power of ten that fits the extent in 32 bits. */
#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "io/io.h"

#define LAS_BUF ((size_t)1 << 20)
#define LAS_HEADER 375            /* LAS 1.4 header */
#define VLR_HEADER 54
#define EXTRA_DESC 192            /* one extra-bytes descriptor */
#define PF6_LEN 30                /* point data format 6 without extra bytes (7: 36, 8: 38) */
#define FINE_SCALE 1e-4
#define INT32_SPAN 2147483000.0   /* |X| allowed, a little inside the int32 range */

typedef struct extra_field {
    const char *name, *description;
    unsigned char type;           /* 6: int32, 9: float32 (LAS 1.4 table 24) */
} extra_field;

/* Extra bytes of a splat record, in rs_splat's order; a point record takes the first three. */
static const extra_field fields[12] = {
    {"nx", "unit normal x", 9},          {"ny", "unit normal y", 9},
    {"nz", "unit normal z", 9},          {"radius", "bounding radius", 9},
    {"major_x", "major axis direction x", 9}, {"major_y", "major axis direction y", 9},
    {"major_z", "major axis direction z", 9}, {"axis_major", "major semi-axis", 9},
    {"axis_minor", "minor semi-axis", 9}, {"k1", "principal curvature k1", 9},
    {"k2", "principal curvature k2", 9}, {"point_count", "input points in the splat", 6}};

/* The LAS fields that attributes of these names go to (else extra bytes). */
enum { LF_INTENSITY, LF_RETURN, LF_NRETURNS, LF_CLASS, LF_USER, LF_ANGLE, LF_SOURCE, LF_GPS, LF_RED, LF_GREEN,
       LF_BLUE, LF_NIR, LF_COUNT, LF_EXTRA = -1 };
static const char *const field_names[LF_COUNT] = {"intensity", "return_number", "number_of_returns",
    "classification", "user_data", "scan_angle", "point_source_id", "gps_time", "red", "green", "blue", "nir"};

struct rs__las_out {
    rs_ctx *ctx;                  /* borrowed: receives the messages */
    const char *name;             /* borrowed from the writer: the output's name for messages */
    int splats, with_normals;
    size_t entry;                 /* bytes of a spooled row: rs_splat, or 3 doubles + 3 floats */
    int spool;                    /* unlinked spool file */
    unsigned char *buf;           /* spool buffer while rows come, output buffer at finish */
    size_t len;
    uint64_t count;
    double lo[3], hi[3];          /* bounds of the rows' coordinates */
    int have_geo;
    rs__las_geo geo;              /* copied from a LAS input (its arrays owned here) */
    double scale[3], offset[3];   /* chosen at finish */
    rs_attr_schema attr;          /* the rows' attributes */
    int field_of[RS_ATTR_MAX];    /* per attribute: its LAS field (LF_*), or LF_EXTRA */
    int attr_of[LF_COUNT];        /* per LAS field: the attribute written there, or -1 */
    unsigned fmt;                 /* point data format: 6, 7 (RGB), 8 (RGB and NIR) */
    size_t base_entry;            /* bytes of a spooled row before its attribute row */
    uint64_t by_return[15];       /* records of return number 1..15 */
    void (*warning)(void *user, const char *message);
    void *warning_user;
};

static int lfail(rs__las_out *o, int status, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;

static int lfail(rs__las_out *o, int status, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    rs__ctx_vfail(o->ctx, status, o->name, fmt, ap);
    va_end(ap);
    return status;
}

/* write() all of s to fd, retrying on EINTR and short writes; what names the file in the message. */
static int write_all(rs__las_out *o, int fd, const void *s, size_t n, const char *what)
{
    const unsigned char *p = s;
    while (n > 0) {
        ssize_t k = write(fd, p, n);
        if (k < 0 && errno == EINTR) continue;
        if (k <= 0) return lfail(o, RS_EIO, "%s: %s", what, k < 0 ? strerror(errno) : "no progress");
        p += k;
        n -= (size_t)k;
    }
    return 0;
}

int rs__las_out_open(rs__las_out **out, rs_ctx *ctx, const char *name, int splats, const char *tmp_dir)
{
    rs__las_out *o = calloc(1, sizeof *o);
    if (!o || !(o->buf = malloc(LAS_BUF))) {
        free(o);
        return rs__ctx_fail(ctx, RS_ENOMEM, "%s: out of memory", name);
    }
    o->ctx = ctx;
    o->name = name;
    o->splats = splats;
    o->entry = o->base_entry = splats ? sizeof(rs_splat) : 3 * sizeof(double) + 3 * sizeof(float);
    o->fmt = 6;
    for (int f = 0; f < LF_COUNT; f++) o->attr_of[f] = -1;
    o->spool = rs__tmp_anon(tmp_dir, "resplat-las", 1);
    if (o->spool < 0) {
        int rc = lfail(o, RS_EIO, "spool file in %s: %s", tmp_dir, strerror(-o->spool));
        o->spool = -1;
        rs__las_out_free(o);
        return rc;
    }
    for (int k = 0; k < 3; k++) o->lo[k] = HUGE_VAL, o->hi[k] = -HUGE_VAL;
    *out = o;
    return 0;
}

void rs__las_out_free(rs__las_out *o)
{
    if (!o) return;
    if (o->spool >= 0) close(o->spool);
    free(o->geo.vlr);
    free(o->geo.evlr);
    free(o->buf);
    free(o);
}

/* Copy n bytes into a new array (NULL for n == 0). 0 or RS_ENOMEM. */
static int dup_bytes(unsigned char **dst, const unsigned char *src, size_t n)
{
    *dst = NULL;
    if (n == 0) return 0;
    if (!(*dst = malloc(n))) return RS_ENOMEM;
    memcpy(*dst, src, n);
    return 0;
}

int rs__las_out_geo(rs__las_out *o, const rs__las_geo *g)
{
    rs__las_geo c = *g;
    if (dup_bytes(&c.vlr, g->vlr, g->vlr_bytes) < 0 || dup_bytes(&c.evlr, g->evlr, g->evlr_bytes) < 0) {
        free(c.vlr);
        return lfail(o, RS_ENOMEM, "out of memory");
    }
    free(o->geo.vlr);
    free(o->geo.evlr);
    o->geo = c;
    o->have_geo = 1;
    return 0;
}

int rs__las_out_attrs(rs__las_out *o, const rs_attr_schema *s)
{
    if (o->count) return lfail(o, RS_EPARAM, "attributes set after the first row");
    o->attr = *s;
    o->entry = o->base_entry + s->stride;
    for (int f = 0; f < LF_COUNT; f++) o->attr_of[f] = -1;
    for (unsigned i = 0; i < s->count; i++) {
        o->field_of[i] = LF_EXTRA;
        for (int f = 0; f < LF_COUNT; f++)
            if (strcmp(s->attr[i].name, field_names[f]) == 0) o->field_of[i] = f, o->attr_of[f] = (int)i;
    }
    /* colours only as a whole (format 7), NIR only with them (format 8): else extra bytes */
    int rgb = o->attr_of[LF_RED] >= 0 && o->attr_of[LF_GREEN] >= 0 && o->attr_of[LF_BLUE] >= 0;
    for (int f = LF_RED; f <= LF_NIR; f++)
        if (!rgb && o->attr_of[f] >= 0) o->field_of[o->attr_of[f]] = LF_EXTRA, o->attr_of[f] = -1;
    o->fmt = !rgb ? 6 : o->attr_of[LF_NIR] >= 0 ? 8 : 7;
    return 0;
}

void rs__las_out_warning(rs__las_out *o, void (*warning)(void *user, const char *message), void *user)
{
    o->warning = warning, o->warning_user = user;
}

/* Value of LAS field f in attribute row a (def if no attribute goes there). */
static double field_value(const rs__las_out *o, const unsigned char *a, int f, double def)
{
    return o->attr_of[f] >= 0 && a ? rs_attr_get(&o->attr, a, (unsigned)o->attr_of[f]) : def;
}

/* v rounded and clamped to [lo, hi] (NaN: lo). */
static long long clampi(double v, double lo, double hi)
{
    v = round(v);
    return (long long)(v >= hi ? hi : v > lo ? v : lo);
}

/* Append one raw row (and its attribute row a, NULL for zeros) to the spool, widening the bounds by
 * its centre and counting its return number. */
static int spool_row(rs__las_out *o, const void *row, const double *xyz, const unsigned char *a)
{
    if (LAS_BUF - o->len < o->entry) {
        RS_TRY(write_all(o, o->spool, o->buf, o->len, "spool file"));
        o->len = 0;
    }
    memcpy(o->buf + o->len, row, o->base_entry);
    if (o->attr.stride && a) memcpy(o->buf + o->len + o->base_entry, a, o->attr.stride);
    else if (o->attr.stride) memset(o->buf + o->len + o->base_entry, 0, o->attr.stride);
    o->len += o->entry;
    long long rn = clampi(field_value(o, a, LF_RETURN, 1), 0, 15);
    if (rn >= 1) o->by_return[rn - 1]++;
    for (int k = 0; k < 3; k++) {
        if (xyz[k] < o->lo[k]) o->lo[k] = xyz[k];
        if (xyz[k] > o->hi[k]) o->hi[k] = xyz[k];
    }
    o->count++;
    return 0;
}

int rs__las_out_splats(rs__las_out *o, const rs_splat *s, const unsigned char *attr, size_t n)
{
    for (size_t i = 0; i < n; i++) RS_TRY(spool_row(o, &s[i], s[i].center, attr ? attr + i * o->attr.stride : NULL));
    return 0;
}

int rs__las_out_points(rs__las_out *o, const double *xyz, const float *nrm, const unsigned char *attr, size_t n)
{
    static const float zero[3] = {0, 0, 0};
    unsigned char row[3 * sizeof(double) + 3 * sizeof(float)];
    for (size_t i = 0; i < n; i++) {
        memcpy(row, xyz + 3 * i, 3 * sizeof(double));
        memcpy(row + 3 * sizeof(double), nrm ? nrm + 3 * i : zero, 3 * sizeof(float));
        RS_TRY(spool_row(o, row, xyz + 3 * i, attr ? attr + i * o->attr.stride : NULL));
    }
    return 0;
}

/* ---- finish ----------------------------------------------------------------------------------- */

static unsigned char *put16(unsigned char *d, unsigned v)
{
    d[0] = (unsigned char)v;
    d[1] = (unsigned char)(v >> 8);
    return d + 2;
}

static unsigned char *put32(unsigned char *d, uint32_t v)
{
    for (int i = 0; i < 4; i++) d[i] = (unsigned char)(v >> 8 * i);
    return d + 4;
}

static unsigned char *put64(unsigned char *d, uint64_t v)
{
    for (int i = 0; i < 8; i++) d[i] = (unsigned char)(v >> 8 * i);
    return d + 8;
}

static unsigned char *putd(unsigned char *d, double v)
{
    uint64_t u;
    memcpy(&u, &v, 8);
    return put64(d, u);
}

static size_t extra_count(const rs__las_out *o)
{
    return o->splats ? 12 : o->with_normals ? 3 : 0;
}

/* Attributes written as extra bytes, and their bytes in a record. */
static size_t attr_extra_count(const rs__las_out *o, size_t *bytes)
{
    size_t n = 0, b = 0;
    for (unsigned i = 0; i < o->attr.count; i++)
        if (o->field_of[i] == LF_EXTRA) n++, b += o->attr.attr[i].type == RS_ATTR_F64 ? 8 : 4;
    if (bytes) *bytes = b;
    return n;
}

/* Bytes of a record of the chosen format, its extra bytes included. */
static size_t record_bytes(const rs__las_out *o)
{
    size_t ab = 0;
    attr_extra_count(o, &ab);
    return (o->fmt == 8 ? 38 : o->fmt == 7 ? 36 : PF6_LEN) + 4 * extra_count(o) + ab;
}

/* The scale and offset: the input's, or FINE_SCALE (coarsened by tens until the extent fits 32 bits)
 * with whole-unit offsets at the middle of the bounds. */
static void choose_scale(rs__las_out *o)
{
    if (o->have_geo) {
        memcpy(o->scale, o->geo.scale, sizeof o->scale);
        memcpy(o->offset, o->geo.offset, sizeof o->offset);
        return;
    }
    double half = 0, s = FINE_SCALE;
    for (int k = 0; k < 3; k++) {
        o->offset[k] = o->count ? round(0.5 * o->lo[k] + 0.5 * o->hi[k]) : 0;
        if (o->count) half = RS_MAX(half, RS_MAX(o->hi[k] - o->offset[k], o->offset[k] - o->lo[k]));
    }
    while (half / s > INT32_SPAN) s *= 10;
    for (int k = 0; k < 3; k++) o->scale[k] = s;
    if (s > FINE_SCALE * 1.5 && o->warning) {
        char msg[600];
        snprintf(msg, sizeof msg, "%.300s: LAS scale %g used (the extent, %.6g from the middle, does not fit "
                 "32-bit coordinates at 0.0001)", o->name, s, half);
        o->warning(o->warning_user, msg);
    }
}

/* X for coordinate v of axis k, or an error if it does not fit 32 bits. The bounds are checked
 * first; rounding is monotonic, so no row inside them fails afterwards. */
static int quantize(rs__las_out *o, double v, int k, int32_t *out)
{
    double q = round((v - o->offset[k]) / o->scale[k]);
    if (!(q >= -2147483648.0 && q <= 2147483647.0))
        return lfail(o, RS_ERANGE, "%c = %.17g does not fit LAS's 32-bit coordinates at scale %g, offset %.17g",
                     'x' + k, v, o->scale[k], o->offset[k]);
    *out = (int32_t)q;
    return 0;
}

/* The 375-byte LAS 1.4 header. Legacy counts are 0: the 1.4 specification requires it for point
 * formats 6-10; the 64-bit fields hold the count and the by-return counts (every row is return 1 of 1). */
static int put_header(rs__las_out *o, unsigned char *h, uint32_t vlrs, uint64_t data_at, size_t record_length)
{
    static const char software[32] = "resplat " RS_VERSION_STRING;
    const rs__las_geo *g = o->have_geo ? &o->geo : NULL;
    int32_t qlo[3] = {0, 0, 0}, qhi[3] = {0, 0, 0};
    for (int k = 0; k < 3 && o->count; k++) {
        RS_TRY(quantize(o, o->lo[k], k, &qlo[k]));
        RS_TRY(quantize(o, o->hi[k], k, &qhi[k]));
    }
    memset(h, 0, LAS_HEADER);
    memcpy(h, "LASF", 4);
    put16(h + 4, g ? g->source_id : 0);
    put16(h + 6, 0x10);    /* WKT: formats 6-10 must use it (PDAL refuses them without the bit) */
    h[24] = 1, h[25] = 4;
    if (g) memcpy(h + 26, g->system_id, 32);
    else memcpy(h + 26, "RESAMPLING", 10);     /* "a string identifying the operation" */
    memcpy(h + 58, software, 32);
    put16(h + 90, g ? g->day : 0);
    put16(h + 92, g ? g->year : 0);
    put16(h + 94, LAS_HEADER);
    put32(h + 96, (uint32_t)data_at);
    put32(h + 100, vlrs);
    h[104] = (unsigned char)o->fmt;
    put16(h + 105, (unsigned)record_length);
    unsigned char *p = h + 131;
    for (int k = 0; k < 3; k++) p = putd(p, o->scale[k]);
    for (int k = 0; k < 3; k++) p = putd(p, o->offset[k]);
    for (int k = 0; k < 3; k++) {
        p = putd(p, (double)qhi[k] * o->scale[k] + o->offset[k]);
        p = putd(p, (double)qlo[k] * o->scale[k] + o->offset[k]);
    }
    uint64_t evlr_at = g && g->evlr_count ? data_at + o->count * record_length : 0;
    put64(h + 235, evlr_at);
    put32(h + 243, g ? g->evlr_count : 0);
    put64(h + 247, o->count);
    for (int r = 0; r < 15; r++) put64(h + 255 + 8 * (size_t)r, o->by_return[r]);
    return 0;
}

/* The LASF_Spec 4 record: one 192-byte descriptor per extra-bytes field. */
static size_t put_extra_vlr(const rs__las_out *o, unsigned char *d)
{
    size_t n = extra_count(o), na = attr_extra_count(o, NULL);
    memset(d, 0, VLR_HEADER + (n + na) * EXTRA_DESC);
    memcpy(d + 2, "LASF_Spec", 9);
    put16(d + 18, 4);
    put16(d + 20, (unsigned)((n + na) * EXTRA_DESC));
    memcpy(d + 22, "Extra Bytes", 11);
    for (size_t i = 0; i < n; i++) {
        unsigned char *e = d + VLR_HEADER + i * EXTRA_DESC;
        e[2] = fields[i].type;
        memcpy(e + 4, fields[i].name, strlen(fields[i].name));
        memcpy(e + 160, fields[i].description, strlen(fields[i].description));
    }
    unsigned char *e = d + VLR_HEADER + n * EXTRA_DESC;
    for (unsigned i = 0; i < o->attr.count; i++) {
        if (o->field_of[i] != LF_EXTRA) continue;
        const rs_attr *a = &o->attr.attr[i];
        const char *what = a->kind == RS_ATTR_MAJORITY ? "majority of the splat's points" : "mean of the splat's points";
        e[2] = a->type == RS_ATTR_F64 ? 10 : 9;
        memcpy(e + 4, a->name, RS_MIN(strlen(a->name), (size_t)32));
        memcpy(e + 160, what, strlen(what));
        e += EXTRA_DESC;
    }
    return VLR_HEADER + (n + na) * EXTRA_DESC;
}

/* The attributes of a record: its LAS fields (format 6-8 layout) at d, the extra ones at p. */
static void put_attrs(const rs__las_out *o, unsigned char *d, unsigned char *p, const unsigned char *a)
{
    long long rn = clampi(field_value(o, a, LF_RETURN, 1), 0, 15);
    long long nr = clampi(field_value(o, a, LF_NRETURNS, (double)RS_MAX(rn, 1)), 0, 15);
    put16(d + 12, (unsigned)clampi(field_value(o, a, LF_INTENSITY, 0), 0, 65535));
    d[14] = (unsigned char)(rn | nr << 4);
    d[16] = (unsigned char)clampi(field_value(o, a, LF_CLASS, 0), 0, 255);
    d[17] = (unsigned char)clampi(field_value(o, a, LF_USER, 0), 0, 255);
    put16(d + 18, (unsigned)(uint16_t)(int16_t)clampi(field_value(o, a, LF_ANGLE, 0) / 0.006, -30000, 30000));
    put16(d + 20, (unsigned)clampi(field_value(o, a, LF_SOURCE, 0), 0, 65535));
    putd(d + 22, field_value(o, a, LF_GPS, 0));
    for (int c = 0; o->fmt >= 7 && c < 3; c++)
        put16(d + 30 + 2 * c, (unsigned)clampi(257.0 * field_value(o, a, LF_RED + c, 0), 0, 65535));
    if (o->fmt == 8) put16(d + 36, (unsigned)clampi(257.0 * field_value(o, a, LF_NIR, 0), 0, 65535));
    for (unsigned i = 0; i < o->attr.count; i++) {
        if (o->field_of[i] != LF_EXTRA) continue;
        double v = rs_attr_get(&o->attr, a, i);
        if (o->attr.attr[i].type == RS_ATTR_F64) {
            p = putd(p, v);
        } else {
            float f = rs__attr_f32(v);
            uint32_t u;
            memcpy(&u, &f, 4);
            p = put32(p, u);
        }
    }
}

/* One point format 6 record with its extra bytes. */
static int put_record(rs__las_out *o, unsigned char *d, const unsigned char *row)
{
    double xyz[3];
    memcpy(xyz, row, sizeof xyz);
    size_t base = o->fmt == 8 ? 38 : o->fmt == 7 ? 36 : PF6_LEN;
    memset(d, 0, base);
    for (int k = 0; k < 3; k++) {
        int32_t q;
        RS_TRY(quantize(o, xyz[k], k, &q));
        put32(d + 4 * k, (uint32_t)q);
    }
    d[14] = 0x11;                                 /* return 1 of 1 */
    unsigned char *p = d + base;
    if (o->attr.count) put_attrs(o, d, p + 4 * extra_count(o), row + o->base_entry);
    if (o->splats) {
        rs_splat s;
        memcpy(&s, row, sizeof s);
        const float f[11] = {s.normal[0], s.normal[1], s.normal[2], s.radius, s.major[0], s.major[1],
                             s.major[2], s.axis_major, s.axis_minor, s.k1, s.k2};
        for (int i = 0; i < 11; i++) {
            uint32_t u;
            memcpy(&u, &f[i], 4);
            p = put32(p, u);
        }
        put32(p, s.point_count > INT32_MAX ? (uint32_t)INT32_MAX : s.point_count);
    } else if (o->with_normals) {
        for (int i = 0; i < 3; i++) {
            uint32_t u;
            memcpy(&u, row + 3 * sizeof(double) + 4 * i, 4);
            p = put32(p, u);
        }
    }
    return 0;
}

/* Re-read the spool and write the records to fd through buf. */
static int write_records(rs__las_out *o, int fd, size_t record_length)
{
    unsigned char *in = malloc(LAS_BUF);
    if (!in) return lfail(o, RS_ENOMEM, "out of memory");
    int rc = lseek(o->spool, 0, SEEK_SET) < 0 ? lfail(o, RS_EIO, "spool file: %s", strerror(errno)) : 0;
    size_t per = LAS_BUF / RS_MAX(o->entry, record_length);
    uint64_t index = 0;
    while (rc == 0 && index < o->count) {
        size_t want = (size_t)RS_MIN((uint64_t)per, o->count - index) * o->entry, got = 0;
        while (rc == 0 && got < want) {
            ssize_t k = read(o->spool, in + got, want - got);
            if (k < 0 && errno == EINTR) continue;
            if (k <= 0) rc = lfail(o, RS_EIO, "spool file: %s", k < 0 ? strerror(errno) : "short read");
            else got += (size_t)k;
        }
        size_t rows = want / o->entry;
        for (size_t i = 0; rc == 0 && i < rows; i++)
            rc = put_record(o, o->buf + i * record_length, in + i * o->entry);
        if (rc == 0) rc = write_all(o, fd, o->buf, rows * record_length, "write");
        index += rows;
    }
    free(in);
    return rc;
}

int rs__las_out_finish(rs__las_out *o, int fd, int with_normals)
{
    o->with_normals = with_normals;
    RS_TRY(write_all(o, o->spool, o->buf, o->len, "spool file"));
    o->len = 0;
    choose_scale(o);
    size_t record_length = record_bytes(o);
    size_t extra = extra_count(o) + attr_extra_count(o, NULL);
    size_t vlr_bytes = (o->have_geo ? o->geo.vlr_bytes : 0) + (extra ? VLR_HEADER + extra * EXTRA_DESC : 0);
    uint64_t data_at = LAS_HEADER + vlr_bytes;
    if (data_at > LAS_BUF) return lfail(o, RS_EUNSUPPORTED, "coordinate records too large (%zu bytes)", vlr_bytes);
    uint32_t vlrs = (o->have_geo ? o->geo.vlr_count : 0) + (extra > 0);
    RS_TRY(put_header(o, o->buf, vlrs, data_at, record_length));
    size_t at = LAS_HEADER;
    if (o->have_geo && o->geo.vlr_bytes) memcpy(o->buf + at, o->geo.vlr, o->geo.vlr_bytes), at += o->geo.vlr_bytes;
    if (extra) at += put_extra_vlr(o, o->buf + at);
    RS_TRY(write_all(o, fd, o->buf, at, "write"));
    RS_TRY(write_records(o, fd, record_length));
    if (o->have_geo && o->geo.evlr_bytes) RS_TRY(write_all(o, fd, o->geo.evlr, o->geo.evlr_bytes, "write"));
    return 0;
}
