/* io_las.c - LAS 1.0-1.4 reader, point data formats 0-10 (uncompressed; LAZ is refused). Coordinates
 * are X_int * scale + offset; the point data start at the header's offset (the VLRs before it are read
 * through, never sought over) and each record is the header's record length, which must hold at least
 * the format's fields. The count is the legacy 32-bit field, or the 1.4 64-bit one when that is set.
 * Float extra bytes named nx ny nz (as resplat writes them) are the normals. The coordinate system
 * records (VLRs, and the 1.4 EVLRs after the points), scale, offset and system identifier are kept in
 * r->las_geo for a LAS output. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "io/io.h"

#define LAS_HEADER_MIN 227

/* A field of the point record carried as an attribute: the value at byte `at` of type `type` (the
 * extra-bytes numbering: 1 uchar, 2 char, 3 ushort, 4 short, 5 ulong, 6 long, 7 uint64, 8 int64,
 * 9 float, 10 double; BITS: (byte >> shift) & mask), times scale plus offset. */
#define BITS 11
#define FIELDS_MAX 48
typedef struct las_field {
    int attr;                  /* the reader's attribute index */
    unsigned char type, shift, mask;
    size_t at;
    double scale, offset;
} las_field;

typedef struct las {
    double scale[3], offset[3];
    size_t record_length;
    uint64_t count, done;
    uint64_t end;              /* the record to stop at (count, or a range's end) */
    rs__las_geo geo;           /* kept for a LAS output (r->las_geo) */
    uint64_t evlr_at;          /* LAS 1.4: offset of the first EVLR (0: none) */
    uint32_t evlr_count;
    int evlr_done;
    size_t nrm_at[3];          /* offsets of float extra bytes nx ny nz in a record, if has_normals */
    las_field field[FIELDS_MAX];   /* the attributes' sources */
    size_t field_count;
} las;

#define VLR_HEADER 54
#define EVLR_HEADER 60

static uint16_t le16(const unsigned char *s)
{
    return (uint16_t)(s[0] | s[1] << 8);
}

static uint32_t le32(const unsigned char *s)
{
    return (uint32_t)s[0] | (uint32_t)s[1] << 8 | (uint32_t)s[2] << 16 | (uint32_t)s[3] << 24;
}

static uint64_t le64(const unsigned char *s)
{
    return (uint64_t)le32(s) | (uint64_t)le32(s + 4) << 32;
}

static double led(const unsigned char *s)
{
    uint64_t u = le64(s);
    double d;
    memcpy(&d, &u, sizeof d);
    return d;
}

static int las_evlrs(rs_reader *r, las *l);

/* nx ny nz of the rows at s (extra bytes, float); a value that is not finite is an error. */
static int las_normals(rs_reader *r, const las *l, const unsigned char *s, size_t rows, float *nrm)
{
    for (size_t i = 0; i < rows; i++, s += l->record_length)
        for (int k = 0; k < 3; k++) {
            uint32_t u = le32(s + l->nrm_at[k]);
            float f;
            memcpy(&f, &u, sizeof f);
            if (!isfinite(f))
                return rs__reader_fail(r, RS_EFORMAT, "point %llu: normal not finite",
                                       (unsigned long long)(l->done + i));
            nrm[3 * i + k] = f;
        }
    return 0;
}

/* Value of field f in the record at s. */
static double field_value(const las_field *f, const unsigned char *s)
{
    const unsigned char *p = s + f->at;
    double v;
    switch (f->type) {
    case 1: v = p[0]; break;
    case 2: v = (int8_t)p[0]; break;
    case 3: v = le16(p); break;
    case 4: v = (int16_t)le16(p); break;
    case 5: v = le32(p); break;
    case 6: v = (int32_t)le32(p); break;
    case 7: v = (double)le64(p); break;
    case 8: v = (double)(int64_t)le64(p); break;
    case 9: {
        uint32_t u = le32(p);
        float f32;
        memcpy(&f32, &u, sizeof f32);
        v = f32;
        break;
    }
    case 10: v = led(p); break;
    default: v = (p[0] >> f->shift) & f->mask; break;
    }
    return v * f->scale + f->offset;
}

/* The attribute rows of the records at s. */
static void las_attrs(rs_reader *r, const las *l, const unsigned char *s, size_t rows, unsigned char *attr)
{
    for (size_t i = 0; i < rows; i++, s += l->record_length, attr += r->attr.stride)
        for (size_t k = 0; k < l->field_count; k++)
            rs__attr_put(r, attr, l->field[k].attr, field_value(&l->field[k], s));
}

static int las_read(rs_reader *r, double *xyz, float *nrm, unsigned char *attr, size_t cap, size_t *out)
{
    las *l = r->state;
    size_t n = 0, rl = l->record_length;
    while (n < cap && l->done < l->end) {
        int rc = rs__in_need(&r->in, rl);
        if (rc < 0)
            return rs__reader_fail(r, rc, "point %llu (byte %llu): %s", (unsigned long long)l->done,
                                   (unsigned long long)rs__in_tell(&r->in), r->in.why);
        if (rc == 0)
            return rs__reader_fail(r, RS_ETRUNCATED, "point %llu (byte %llu): record truncated (header declares %llu)",
                                   (unsigned long long)l->done, (unsigned long long)rs__in_tell(&r->in),
                                   (unsigned long long)l->count);
        size_t rows = RS_MIN((r->in.len - r->in.pos) / rl, cap - n);
        if ((uint64_t)rows > l->end - l->done) rows = (size_t)(l->end - l->done);
        const unsigned char *s = r->in.buf + r->in.pos;
        for (size_t i = 0; i < rows; i++, s += rl)
            for (int k = 0; k < 3; k++)
                xyz[3 * (n + i) + k] = (double)(int32_t)le32(s + 4 * k) * l->scale[k] + l->offset[k];
        if (nrm && r->has_normals) RS_TRY(las_normals(r, l, r->in.buf + r->in.pos, rows, nrm + 3 * n));
        if (attr) las_attrs(r, l, r->in.buf + r->in.pos, rows, attr + n * r->attr.stride);
        r->in.pos += rows * rl;
        l->done += rows;
        n += rows;
    }
    if (l->done == l->count && !l->evlr_done) RS_TRY(las_evlrs(r, l));
    *out = n;
    return 0;
}

/* Scale factor and offset of axis k (header bytes 131 + 8k, 155 + 8k): every coordinate X * scale +
 * offset that a 32-bit X can give must be finite and within RS_COORD_MAX (a scale of 1e300 once gave
 * infinite coordinates). */
static int las_axis(rs_reader *r, las *l, const unsigned char *s, int k)
{
    const char axis = (char)('X' + k);
    double sc = led(s + 131 + 8 * k), off = led(s + 155 + 8 * k);
    if (!isfinite(sc) || sc == 0)
        return rs__reader_fail(r, RS_EFORMAT, "header: %c scale factor (byte %d) is %g", axis, 131 + 8 * k, sc);
    if (!isfinite(off))
        return rs__reader_fail(r, RS_EFORMAT, "header: %c offset (byte %d) is %g", axis, 155 + 8 * k, off);
    if (fabs(sc) * 2147483648.0 + fabs(off) > RS_COORD_MAX)
        return rs__reader_fail(r, RS_ERANGE, "header: %c scale factor %g (byte %d) and %c offset %g (byte %d) give "
                               "coordinates beyond 1e18 in magnitude", axis, sc, 131 + 8 * k, axis, off, 155 + 8 * k);
    l->scale[k] = sc;
    l->offset[k] = off;
    return 0;
}

/* Field f of the record as attribute name, or nothing if the reader has no room for it. */
static void add_field(rs_reader *r, las *l, const char *name, rs_attr_type t, las_field f)
{
    if (l->field_count == FIELDS_MAX) {
        rs__reader_drop(r, name);
        return;
    }
    f.attr = rs__reader_attr(r, name, t);
    if (f.attr >= 0) l->field[l->field_count++] = f;
}

/* The fields of point format fmt as attributes (LAS 1.4 tables 7-17): colours on the 8-bit scale,
 * the 1.4 scan angle in degrees; the flag bits are named as dropped. */
static void las_base_fields(rs_reader *r, las *l, unsigned fmt)
{
    int legacy = fmt <= 5, gps = fmt == 1 || fmt >= 3;
    int rgb = fmt == 2 || fmt == 3 || fmt == 5 || fmt == 7 || fmt == 8 || fmt == 10, nir = fmt == 8 || fmt == 10;
    size_t gps_at = legacy ? 20 : 22, rgb_at = fmt == 2 ? 20 : legacy ? 28 : 30;
    snprintf(r->attr_where, sizeof r->attr_where, "header: point format %u: fields", fmt);
    add_field(r, l, "intensity", RS_ATTR_F32, (las_field){0, 3, 0, 0, 12, 1, 0});
    add_field(r, l, "return_number", RS_ATTR_F32, (las_field){0, BITS, 0, legacy ? 7 : 15, 14, 1, 0});
    add_field(r, l, "number_of_returns", RS_ATTR_F32, (las_field){0, BITS, legacy ? 3 : 4, legacy ? 7 : 15, 14, 1, 0});
    add_field(r, l, "classification", RS_ATTR_F32, legacy ? (las_field){0, BITS, 0, 31, 15, 1, 0} : (las_field){0, 1, 0, 0, 16, 1, 0});
    add_field(r, l, "scan_angle", RS_ATTR_F32, legacy ? (las_field){0, 2, 0, 0, 16, 1, 0} : (las_field){0, 4, 0, 0, 18, 0.006, 0});
    add_field(r, l, "user_data", RS_ATTR_F32, (las_field){0, 1, 0, 0, 17, 1, 0});
    add_field(r, l, "point_source_id", RS_ATTR_F32, (las_field){0, 3, 0, 0, legacy ? 18 : 20, 1, 0});
    if (gps) add_field(r, l, "gps_time", RS_ATTR_F64, (las_field){0, 10, 0, 0, gps_at, 1, 0});
    static const char *const colour[3] = {"red", "green", "blue"};
    for (int c = 0; rgb && c < 3; c++) add_field(r, l, colour[c], RS_ATTR_F32, (las_field){0, 3, 0, 0, rgb_at + 2 * (size_t)c, 1.0 / 257, 0});
    if (nir) add_field(r, l, "nir", RS_ATTR_F32, (las_field){0, 3, 0, 0, 36, 1.0 / 257, 0});
    rs__reader_drop(r, legacy ? "scan direction, edge of flight line, synthetic, key-point and withheld flags"
                              : "classification flags, scanner channel, scan direction, edge of flight line");
    if (fmt == 4 || fmt == 5 || fmt == 9 || fmt == 10) rs__reader_drop(r, "wave packets");
}

/* Header fields after the 227 common bytes have been read (s = header start). */
static int las_parse(rs_reader *r, las *l, const unsigned char *s, size_t *header_size, uint64_t *data_at)
{
    static const size_t min_len[11] = {20, 28, 26, 34, 57, 63, 30, 36, 38, 59, 67};
    unsigned major = s[24], minor = s[25], fmt = s[104];
    if (major != 1 || minor > 4)
        return rs__reader_fail(r, RS_EUNSUPPORTED, "header: LAS version %u.%u (byte 24) not supported", major, minor);
    if (fmt & 0xC0)
        return rs__reader_fail(r, RS_EUNSUPPORTED, "header: point data format %u (byte 104): compressed (LAZ) points "
                               "not supported", fmt);
    if (fmt > 10)
        return rs__reader_fail(r, RS_EUNSUPPORTED, "header: point data format %u (byte 104) not supported", fmt);
    *header_size = le16(s + 94);
    *data_at = le32(s + 96);
    l->record_length = le16(s + 105);
    l->count = le32(s + 107);
    if (*header_size < LAS_HEADER_MIN || *data_at < *header_size)
        return rs__reader_fail(r, RS_EFORMAT, "header: header size %zu (byte 94) or point data offset %llu "
                               "(byte 96) is bad", *header_size, (unsigned long long)*data_at);
    if (l->record_length < min_len[fmt])
        return rs__reader_fail(r, RS_EFORMAT, "header: point record length %zu (byte 105) too short for point "
                               "format %u", l->record_length, fmt);
    for (int k = 0; k < 3; k++) RS_TRY(las_axis(r, l, s, k));
    las_base_fields(r, l, fmt);
    return 0;
}

/* The 1.4 64-bit point count (bytes 247..255), used if the header has it and it is not zero. */
static int las_count14(rs_reader *r, las *l, size_t header_size)
{
    if (header_size < 255) return 0;
    int rc = rs__in_need(&r->in, 255);
    if (rc <= 0)
        return rs__reader_fail(r, rc < 0 ? rc : RS_ETRUNCATED, "header: truncated at byte %llu (255 bytes needed)",
                               (unsigned long long)(r->in.len - r->in.pos));
    uint64_t c = le64(r->in.buf + r->in.pos + 247);
    if (c) l->count = c;
    return 0;
}

static void las_free(void *state)
{
    las *l = state;
    if (!l) return;
    free(l->geo.vlr);
    free(l->geo.evlr);
    free(l);
}

int rs__las_crs_record(const unsigned char *uid, unsigned rid)
{
    static const char proj[16] = "LASF_Projection";
    return memcmp(uid, proj, 16) == 0 && (rid == 2111 || rid == 2112 || (rid >= 34735 && rid <= 34737));
}

/* Scale, offset, system identifier, source ID, date and (1.4) where the EVLRs are, for a LAS output. */
static int las_geo_header(rs_reader *r, las *l, size_t header_size)
{
    const unsigned char *s = r->in.buf + r->in.pos;
    rs__las_geo *g = &l->geo;
    memcpy(g->scale, l->scale, sizeof g->scale);
    memcpy(g->offset, l->offset, sizeof g->offset);
    memcpy(g->system_id, s + 26, 32);
    g->source_id = le16(s + 4);
    g->day = le16(s + 90);
    g->year = le16(s + 92);
    if (s[25] < 4 || header_size < 247) return 0;
    int rc = rs__in_need(&r->in, 247);
    if (rc <= 0) return rs__reader_fail(r, rc < 0 ? rc : RS_ETRUNCATED, "header truncated");
    s = r->in.buf + r->in.pos;
    l->evlr_at = le64(s + 235);
    l->evlr_count = le32(s + 243);
    return 0;
}

/* Append the n bytes at s to *buf (holding *len bytes). 0 or RS_ENOMEM. */
static int append_bytes(rs_reader *r, unsigned char **buf, size_t *len, const unsigned char *s, size_t n)
{
    unsigned char *b = realloc(*buf, *len + n);
    if (!b) return rs__reader_fail(r, RS_ENOMEM, "out of memory");
    memcpy(b + *len, s, n);
    *buf = b;
    *len += n;
    return 0;
}

/* Byte size of an extra-bytes data type (LAS 1.4 table 24; 0 = "undocumented", options bytes; 11-30
 * the deprecated 2- and 3-element arrays), or 0 if unknown. */
static size_t extra_size(unsigned type, unsigned options)
{
    static const unsigned char size[11] = {0, 1, 1, 2, 2, 4, 4, 8, 8, 4, 8};
    if (type == 0) return options;
    if (type <= 10) return size[type];
    if (type <= 30) return size[(type - 1) % 10 + 1] * ((type - 1) / 10 + 1);
    return 0;
}

/* A LASF_Spec 4 record (extra-bytes descriptors, 192 bytes each): float extra bytes named nx, ny and
 * nz (without scale or offset) are the points' normals; every other scalar one (with its scale and
 * offset) is an attribute, 64-bit ones as doubles; arrays and undocumented bytes are dropped. */
static void las_extra_bytes(rs_reader *r, las *l, const unsigned char *d, size_t len, unsigned fmt)
{
    static const size_t base[11] = {20, 28, 26, 34, 57, 63, 30, 36, 38, 59, 67};
    static const char *const names[3] = {"nx", "ny", "nz"};
    size_t at = base[fmt], found = 0;
    for (size_t i = 0; i + 192 <= len; i += 192) {
        unsigned type = d[i + 2], options = d[i + 3];
        size_t size = extra_size(type, options);
        if (size == 0) break;
        for (int k = 0; k < 3; k++)
            if (type == 9 && !(options & 0x18) && strncmp((const char *)d + i + 4, names[k], 32) == 0 &&
                at + 4 <= l->record_length)
                l->nrm_at[k] = at, found |= 1u << k;
        at += size;
    }
    r->has_normals = found == 7;
    at = base[fmt];
    for (size_t i = 0; i + 192 <= len; i += 192) {
        unsigned type = d[i + 2], options = d[i + 3];
        size_t size = extra_size(type, options);
        if (size == 0) break;
        char raw[33], name[RS_ATTR_NAME];
        memcpy(raw, d + i + 4, 32);
        raw[32] = 0;
        rs__attr_name(name, raw, strlen(raw));
        int normal = r->has_normals && (at == l->nrm_at[0] || at == l->nrm_at[1] || at == l->nrm_at[2]);
        if (!normal && (type == 0 || type > 10 || at + size > l->record_length || !name[0])) {
            rs__reader_drop(r, name[0] ? name : "unnamed extra bytes");
        } else if (!normal) {
            double scale = options & 0x08 ? led(d + i + 112) : 1, offset = options & 0x10 ? led(d + i + 136) : 0;
            if (!isfinite(scale) || !isfinite(offset)) scale = 1, offset = 0;
            add_field(r, l, name, type == 7 || type == 8 || type == 10 ? RS_ATTR_F64 : RS_ATTR_F32,
                      (las_field){0, (unsigned char)type, 0, 0, at, scale, offset});
        }
        at += size;
    }
}

/* The VLRs between the header and the point data: CRS records kept, extra bytes described. A VLR
 * that would run past the point data ends the list (the points are read all the same). */
static int las_vlrs(rs_reader *r, las *l, size_t header_size, uint64_t data_at)
{
    unsigned fmt = r->in.buf[r->in.pos + 104];
    uint32_t count = le32(r->in.buf + r->in.pos + 100);
    int rc = rs__in_skip(&r->in, header_size - rs__in_tell(&r->in));
    if (rc <= 0) return rs__reader_fail(r, rc < 0 ? rc : RS_ETRUNCATED, "header truncated");
    for (uint32_t i = 0; i < count && rs__in_tell(&r->in) + VLR_HEADER <= data_at; i++) {
        rc = rs__in_need(&r->in, VLR_HEADER);
        if (rc <= 0) break;
        const unsigned char *h = r->in.buf + r->in.pos;
        unsigned rid = le16(h + 18);
        size_t len = le16(h + 20);
        if (rs__in_tell(&r->in) + VLR_HEADER + len > data_at) break;
        rc = rs__in_need(&r->in, VLR_HEADER + len);
        if (rc <= 0) break;
        h = r->in.buf + r->in.pos;
        if (rs__las_crs_record(h + 2, rid)) {
            RS_TRY(append_bytes(r, &l->geo.vlr, &l->geo.vlr_bytes, h, VLR_HEADER + len));
            l->geo.vlr_count++;
        } else if (memcmp(h + 2, "LASF_Spec\0", 10) == 0 && rid == 4) {
            las_extra_bytes(r, l, h + VLR_HEADER, len, fmt);
        }
        r->in.pos += VLR_HEADER + len;
    }
    return 0;
}

/* After the last point: the CRS EVLRs of a LAS 1.4 file (at most RS__IN_CAP bytes each; larger ones
 * are skipped with a warning, and so are EVLRs said to lie before the end of the points). A file that
 * ends before its EVLRs do is truncated, as it is anywhere else. */
static int las_evlrs(rs_reader *r, las *l)
{
    l->evlr_done = 1;
    uint64_t at = rs__in_tell(&r->in);
    if (l->evlr_count == 0 || l->evlr_at == 0) return 0;
    if (l->evlr_at < at) {
        rs__reader_warn(r, "EVLRs: offset %llu lies inside the points; ignored", (unsigned long long)l->evlr_at);
        return 0;
    }
    int rc = rs__in_skip(&r->in, l->evlr_at - at);
    for (uint32_t i = 0; rc > 0 && i < l->evlr_count; i++) {
        if ((rc = rs__in_need(&r->in, EVLR_HEADER)) <= 0) break;
        const unsigned char *h = r->in.buf + r->in.pos;
        unsigned rid = le16(h + 18);
        uint64_t len = le64(h + 20);
        int keep = rs__las_crs_record(h + 2, rid);
        if (keep && len <= RS__IN_CAP - EVLR_HEADER) {
            if ((rc = rs__in_need(&r->in, EVLR_HEADER + (size_t)len)) <= 0) break;
            RS_TRY(append_bytes(r, &l->geo.evlr, &l->geo.evlr_bytes, r->in.buf + r->in.pos, EVLR_HEADER + (size_t)len));
            l->geo.evlr_count++;
            r->in.pos += EVLR_HEADER + (size_t)len;
            continue;
        }
        if (keep) rs__reader_warn(r, "EVLR %u: coordinate record of %llu bytes not kept", (unsigned)i,
                                  (unsigned long long)len);
        rc = len > UINT64_MAX - EVLR_HEADER ? 0 : rs__in_skip(&r->in, EVLR_HEADER + len);
    }
    if (rc < 0) return rs__reader_fail(r, rc, "EVLRs: %s", r->in.why);
    if (rc == 0) return rs__reader_fail(r, RS_ETRUNCATED, "EVLRs: truncated (header: %u from offset %llu)",
                                        (unsigned)l->evlr_count, (unsigned long long)l->evlr_at);
    return 0;
}

/* rs__reader_range: the records of the range; the EVLRs after the points only if it reaches the end. */
static int las_range(rs_reader *r, uint64_t begin, uint64_t end, uint64_t *first)
{
    las *l = r->state;
    uint64_t data = rs__in_tell(&r->in);
    uint64_t k0 = rs__row_at(begin, data, l->record_length, l->count);
    uint64_t k1 = end == UINT64_MAX ? l->count : rs__row_at(end, data, l->record_length, l->count);
    if (k0 > 0 && rs__in_seek(&r->in, data + k0 * l->record_length) < 0)
        return rs__reader_fail(r, RS_EIO, "byte %llu: cannot seek: %s", (unsigned long long)(data + k0 * l->record_length), r->in.why);
    l->done = k0;
    l->end = RS_MAX(k0, k1);
    if (end != UINT64_MAX) l->evlr_done = 1;   /* the EVLRs are the last range's */
    *first = k0;
    return 1;
}

int rs__las_open(rs_reader *r)
{
    las *l = calloc(1, sizeof *l);
    if (!l) return rs__reader_fail(r, RS_ENOMEM, "out of memory");
    r->state = l;
    r->free_state = las_free;
    r->read = las_read;
    r->range = las_range;
    r->format = "las";
    int rc = rs__in_need(&r->in, LAS_HEADER_MIN);
    if (rc <= 0)
        return rs__reader_fail(r, rc < 0 ? rc : RS_ETRUNCATED, "header: truncated at byte %llu (%d bytes needed)",
                               (unsigned long long)(r->in.len - r->in.pos), LAS_HEADER_MIN);
    size_t header_size = 0;
    uint64_t data_at = 0;
    RS_TRY(las_parse(r, l, r->in.buf + r->in.pos, &header_size, &data_at));
    if (r->in.buf[r->in.pos + 25] >= 4) RS_TRY(las_count14(r, l, header_size));
    if (l->count > ((uint64_t)1 << 48))
        return rs__reader_fail(r, RS_EFORMAT, "header: point count %llu (byte %d) is more than 2^48",
                               (unsigned long long)l->count, l->count > UINT32_MAX ? 247 : 107);
    if (r->in.size && (data_at > r->in.size || l->count > (r->in.size - data_at) / l->record_length))
        return rs__reader_fail(r, RS_ETRUNCATED, "header: %llu points of %zu bytes from byte %llu do not fit in the "
                               "file's %llu bytes (file truncated?)", (unsigned long long)l->count,
                               l->record_length, (unsigned long long)data_at, (unsigned long long)r->in.size);
    RS_TRY(las_geo_header(r, l, header_size));
    RS_TRY(las_vlrs(r, l, header_size, data_at));
    rc = rs__in_skip(&r->in, data_at - rs__in_tell(&r->in));
    if (rc <= 0)
        return rs__reader_fail(r, rc < 0 ? rc : RS_ETRUNCATED, "header: truncated at byte %llu, before the point "
                               "data at byte %llu", (unsigned long long)rs__in_tell(&r->in),
                               (unsigned long long)data_at);
    r->count_hint = l->count;
    l->end = l->count;
    r->las_geo = &l->geo;
    return 0;
}
