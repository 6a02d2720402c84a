/* io_las.c - LAS 1.0-1.4 reader, point data formats 0-10 (uncompressed; LAZ is refused). Coordinates
 * are X_int * scale + offset; the point data start at the header's offset (the VLRs before it are read
 * through, never sought over) and each record is the header's record length, which must hold at least
 * the format's fields. The count is the legacy 32-bit field, or the 1.4 64-bit one when that is set. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "io/io.h"

#define LAS_HEADER_MIN 227

typedef struct las {
    double scale[3], offset[3];
    size_t record_length;
    uint64_t count, done;
} las;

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

static int las_read(rs_reader *r, double *xyz, float *nrm, size_t cap, size_t *out)
{
    (void)nrm;
    las *l = r->state;
    size_t n = 0, rl = l->record_length;
    while (n < cap && l->done < l->count) {
        int rc = rs__in_need(&r->in, rl);
        if (rc < 0)
            return rs__reader_fail(r, rc, "point %llu (byte %llu): %s", (unsigned long long)l->done,
                                   (unsigned long long)rs__in_tell(&r->in), r->in.why);
        if (rc == 0)
            return rs__reader_fail(r, RS_ETRUNCATED, "point %llu (byte %llu): record truncated (header declares %llu)",
                                   (unsigned long long)l->done, (unsigned long long)rs__in_tell(&r->in),
                                   (unsigned long long)l->count);
        size_t rows = RS_MIN((r->in.len - r->in.pos) / rl, cap - n);
        if ((uint64_t)rows > l->count - l->done) rows = (size_t)(l->count - l->done);
        const unsigned char *s = r->in.buf + r->in.pos;
        for (size_t i = 0; i < rows; i++, s += rl)
            for (int k = 0; k < 3; k++)
                xyz[3 * (n + i) + k] = (double)(int32_t)le32(s + 4 * k) * l->scale[k] + l->offset[k];
        r->in.pos += rows * rl;
        l->done += rows;
        n += rows;
    }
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

int rs__las_open(rs_reader *r)
{
    las *l = calloc(1, sizeof *l);
    if (!l) return rs__reader_fail(r, RS_ENOMEM, "out of memory");
    r->state = l;
    r->free_state = free;
    r->read = las_read;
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
    rc = rs__in_skip(&r->in, data_at - rs__in_tell(&r->in));
    if (rc <= 0)
        return rs__reader_fail(r, rc < 0 ? rc : RS_ETRUNCATED, "header: truncated at byte %llu, before the point "
                               "data at byte %llu", (unsigned long long)rs__in_tell(&r->in),
                               (unsigned long long)data_at);
    r->count_hint = l->count;
    return 0;
}
