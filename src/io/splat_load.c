/* splat_load.c - rs_splats_load: the splats of a splat PLY read back whole, for the tools
 * (resplat-eval, resplat-render). A splat PLY is resplat's own output or any PLY whose first element
 * is `vertex` with scalar properties only, scalar_axis_major among them. The header's vertex count is
 * checked against the bytes the file holds before it sizes anything, every row against the count and
 * every value against its field's range; a failure names the file and the place (header line, splat,
 * byte or line). Input through the reader's buffered stream (rs__in): plain or zstd-compressed. */
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "io/io.h"
#include "resplat_tools.h"

#define MAX_PROPS 256
#define MAX_WORDS 4
#define MAX_COUNT ((uint64_t)1 << 48)  /* as the PLY reader: a larger count is not a count */
#define PRESIZE ((size_t)1 << 16)      /* splats allocated before the rows when the data's size is unknown */

enum { FMT_ASCII, FMT_LE, FMT_BE };
/* The rs_splat field a property fills, in the order of the names below; F_NONE: skipped. */
enum { F_X, F_Y, F_Z, F_NX, F_NY, F_NZ, F_RADIUS, F_MAJOR_X, F_MAJOR_Y, F_MAJOR_Z, F_AXIS_MAJOR,
       F_AXIS_MINOR, F_K1, F_K2, F_COUNT, F_FIELDS, F_NONE = -1 };
static const char *const field_names[F_FIELDS] = {
    "x", "y", "z", "nx", "ny", "nz", "radius", "scalar_major_x", "scalar_major_y", "scalar_major_z",
    "scalar_axis_major", "scalar_axis_minor", "scalar_k1", "scalar_k2", "scalar_count"};

typedef struct sprop {
    char name[64];
    unsigned size;             /* bytes in a binary row */
    int is_float, is_signed;
    int field;                 /* F_* */
} sprop;

typedef struct shead {
    int fmt;
    uint64_t count;            /* the header's vertex count */
    uint64_t count_line;       /* header line of `element vertex` */
    uint64_t lines;            /* header lines read */
    size_t prop_count, row_size;
    sprop props[MAX_PROPS];
} shead;

/* Split line into at most MAX_WORDS blank-separated words, in place. Returns the word count. */
static int split_words(char *s, char **w)
{
    int n = 0;
    for (;;) {
        while (*s == ' ' || *s == '\t') s++;
        if (!*s || n == MAX_WORDS) return n;
        w[n++] = s;
        while (*s && *s != ' ' && *s != '\t') s++;
        if (*s) *s++ = '\0';
    }
}

/* Size of a PLY scalar type name (both spellings) and its kind; 0 if it is not one. */
static unsigned type_info(const char *t, int *is_float, int *is_signed)
{
    static const char *const names[16] = {"char", "int8", "uchar", "uint8", "short", "int16", "ushort",
                                          "uint16", "int", "int32", "uint", "uint32", "float", "float32",
                                          "double", "float64"};
    static const unsigned sizes[16] = {1, 1, 1, 1, 2, 2, 2, 2, 4, 4, 4, 4, 4, 4, 8, 8};
    for (int i = 0; i < 16; i++) {
        if (strcmp(t, names[i]) != 0) continue;
        *is_float = i >= 12;
        *is_signed = i < 12 && (i / 2) % 2 == 0;
        return sizes[i];
    }
    return 0;
}

static int field_of(const char *name)
{
    for (int f = 0; f < F_FIELDS; f++)
        if (strcmp(name, field_names[f]) == 0) return f;
    return F_NONE;
}

/* Decimal count of at most MAX_COUNT; -1 if s is not one. */
static int parse_count(const char *s, uint64_t *out)
{
    uint64_t v = 0;
    if (!*s) return -1;
    for (; *s; s++) {
        if (*s < '0' || *s > '9' || v > MAX_COUNT) return -1;
        v = v * 10 + (uint64_t)(*s - '0');
    }
    if (v > MAX_COUNT) return -1;
    *out = v;
    return 0;
}

/* Add the scalar property (type, name) of the vertex element; 0, or -1 if the header is not a splat
 * PLY's (a list, an unknown type, too many); the first duplicate name sets *dup_line (and *dup). */
static int add_prop(shead *h, char *const *w, int n, uint64_t *dup_line, const sprop **dup)
{
    if (n != 3 || h->prop_count == MAX_PROPS) return -1;
    sprop *p = &h->props[h->prop_count];
    if (!(p->size = type_info(w[1], &p->is_float, &p->is_signed))) return -1;
    snprintf(p->name, sizeof p->name, "%s", w[2]);
    for (size_t i = 0; i < h->prop_count; i++)
        if (strcmp(h->props[i].name, p->name) == 0 && !*dup_line) *dup_line = h->lines, *dup = p;
    p->field = field_of(p->name);
    h->row_size += p->size;
    h->prop_count++;
    return 0;
}

/* Read the header. 1: a splat PLY's, 0: not one (nothing reported: the caller reads the file as
 * points, and the point reader names what is wrong with it), <0: a splat PLY header with a bad count
 * or a duplicate property (message set). */
static int header_read(rs_ctx *ctx, const char *name, rs__in *in, shead *h)
{
    char *line, *w[MAX_WORDS], count_text[64] = "", quoted[200];
    size_t len;
    int elements = 0, in_vertex = 0, splat = 0, fmt_seen = 0, count_ok = 0;
    uint64_t dup_line = 0;
    const sprop *dup = NULL;
    if (rs__in_line(in, &line, &len) != 1 || strcmp(line, "ply") != 0) return 0;
    h->lines = 1;
    while (rs__in_line(in, &line, &len) == 1 && rs__in_tell(in) <= RS__HEADER_CAP) {
        h->lines++;
        int n = split_words(line, w);
        if (n == 0 || strcmp(w[0], "comment") == 0 || strcmp(w[0], "obj_info") == 0) continue;
        if (strcmp(w[0], "end_header") == 0) {
            if (!splat || !fmt_seen) return 0;
            if (!count_ok)
                return rs__ctx_fail(ctx, RS_EFORMAT, "%s: header line %llu: bad element count '%s'", name,
                                    (unsigned long long)h->count_line, rs__quote_str(quoted, sizeof quoted, count_text));
            if (dup_line)
                return rs__ctx_fail(ctx, RS_EFORMAT, "%s: header line %llu: property '%s' of element vertex declared twice",
                                    name, (unsigned long long)dup_line, rs__quote_str(quoted, sizeof quoted, dup->name));
            return 1;
        }
        if (strcmp(w[0], "format") == 0 && n >= 2) {
            static const char *const fmts[3] = {"ascii", "binary_little_endian", "binary_big_endian"};
            for (h->fmt = 0; h->fmt < 3 && strcmp(w[1], fmts[h->fmt]) != 0; h->fmt++) continue;
            if (h->fmt == 3) return 0;
            fmt_seen = 1;
        } else if (strcmp(w[0], "element") == 0) {
            in_vertex = elements++ == 0 && n == 3 && strcmp(w[1], "vertex") == 0;
            if (elements == 1 && !in_vertex) return 0;
            if (in_vertex) {
                h->count_line = h->lines;
                count_ok = parse_count(w[2], &h->count) == 0;
                snprintf(count_text, sizeof count_text, "%s", w[2]);
            }
        } else if (strcmp(w[0], "property") == 0 && in_vertex) {
            if (add_prop(h, w, n, &dup_line, &dup) < 0) return 0;
            splat |= h->props[h->prop_count - 1].field == F_AXIS_MAJOR;
        }
    }
    return 0;   /* no end_header: the point reader says where it stops */
}

/* The count against the bytes after the header, when the data's size is known: a binary row takes
 * row_size bytes, an ascii row at least two a property (a digit and a blank or the line's end; the
 * last line may lack its '\n'). 0 or RS_ETRUNCATED before anything is allocated. */
static int count_check(rs_ctx *ctx, const char *name, const rs__in *in, const shead *h)
{
    if (in->size == 0 || in->zds || h->count == 0) return 0;
    uint64_t left = in->size - RS_MIN(in->size, rs__in_tell(in));
    uint64_t row = h->fmt == FMT_ASCII ? 2 * (uint64_t)h->prop_count : h->row_size;
    uint64_t fit = h->fmt == FMT_ASCII ? (left + 1) / row : left / row;
    if (h->count <= fit) return 0;
    return rs__ctx_fail(ctx, RS_ETRUNCATED,
                        "%s: header line %llu: %llu splats do not fit in the %llu bytes after the header "
                        "(%s rows of %llu%s bytes: %llu at most)",
                        name, (unsigned long long)h->count_line, (unsigned long long)h->count,
                        (unsigned long long)left, h->fmt == FMT_ASCII ? "ascii" : "binary",
                        (unsigned long long)row, h->fmt == FMT_ASCII ? " or more" : "", (unsigned long long)fit);
}

/* One binary value of p at b, in the file's byte order. */
static double decode(const unsigned char *b, const sprop *p, int big_endian)
{
    unsigned char t[8];
    for (unsigned i = 0; i < p->size; i++) t[i] = big_endian ? b[p->size - 1 - i] : b[i];
    if (p->is_float && p->size == 4) {
        float f;
        memcpy(&f, t, 4);
        return f;
    }
    if (p->is_float) {
        double d;
        memcpy(&d, t, 8);
        return d;
    }
    uint64_t u = 0;
    for (unsigned i = p->size; i-- > 0;) u = (u << 8) | t[i];
    if (p->is_signed && (u >> (8 * p->size - 1))) return (double)(int64_t)(u | (~0ULL << (8 * p->size - 1)));
    return (double)u;
}

/* Store v into the field of s that p fills. 0, or -1 if v is out of that field's range (a centre
 * must be finite, a float field within the float range, scalar_count a count of 32 bits). */
static int assign(rs_splat *s, const sprop *p, double v)
{
    if (p->field == F_NONE) return 0;
    if (p->field <= F_Z) {
        if (!isfinite(v)) return -1;
        s->center[p->field] = v;
        return 0;
    }
    if (p->field == F_COUNT) {
        if (!(v >= 0 && v <= UINT32_MAX && v == floor(v))) return -1;
        s->point_count = (uint32_t)v;
        return 0;
    }
    if (!(fabs(v) <= FLT_MAX)) return -1;   /* also NaN */
    float *const slot[F_COUNT - F_NX] = {&s->normal[0], &s->normal[1], &s->normal[2], &s->radius,
                                         &s->major[0], &s->major[1], &s->major[2], &s->axis_major,
                                         &s->axis_minor, &s->k1, &s->k2};
    *slot[p->field - F_NX] = (float)v;
    return 0;
}

typedef struct sload {
    rs_ctx *ctx;
    const char *name;
    rs__in *in;
    const shead *h;
    rs_splat *s;               /* the splats so far */
    size_t count, cap;
} sload;

static int bad_value(const sload *l, const char *place, const sprop *p, double v)
{
    char q[200];
    return rs__ctx_fail(l->ctx, RS_EFORMAT, "%s: %s (splat %zu): property '%s' = %g is out of range",
                        l->name, place, l->count, rs__quote_str(q, sizeof q, p->name), v);
}

/* Failure of the row of splat l->count that input ended (rc 0) or failed (rc < 0) before. */
static int row_fail(const sload *l, int rc, const char *place)
{
    if (rc < 0)
        return rs__ctx_fail(l->ctx, rc, "%s: %s (splat %zu): %s", l->name, place, l->count,
                            l->in->why ? l->in->why : rs_strerror(rc));
    return rs__ctx_fail(l->ctx, RS_ETRUNCATED, "%s: %s: input ends after %zu of the header's %llu splats",
                        l->name, place, l->count, (unsigned long long)l->h->count);
}

/* One binary row into *s. 0 or <0 with the message set. */
static int row_binary(sload *l, rs_splat *s)
{
    char place[64];
    snprintf(place, sizeof place, "byte %llu%s", (unsigned long long)rs__in_tell(l->in),
             l->in->zds ? " of the decompressed data" : "");
    int rc = rs__in_need(l->in, l->h->row_size);
    if (rc <= 0) return row_fail(l, rc, place);
    const unsigned char *b = l->in->buf + l->in->pos;
    for (size_t i = 0; i < l->h->prop_count; b += l->h->props[i].size, i++) {
        const sprop *p = &l->h->props[i];
        double v = decode(b, p, l->h->fmt == FMT_BE);
        if (assign(s, p, v) < 0) return bad_value(l, place, p, v);
    }
    l->in->pos += l->h->row_size;
    return 0;
}

/* One ascii row (a line of prop_count numbers) into *s. 0 or <0 with the message set. */
static int row_ascii(sload *l, rs_splat *s)
{
    char place[48], qn[200], *line;
    size_t len;
    snprintf(place, sizeof place, "line %llu", (unsigned long long)(l->h->lines + l->count + 1));
    int rc = rs__in_line(l->in, &line, &len);
    if (rc <= 0) return row_fail(l, rc, place);
    const char *q = line;
    for (size_t i = 0; i < l->h->prop_count; i++) {
        double v;
        while (*q == ' ' || *q == '\t') q++;
        if (rs__parse_double(&q, &v) < 0 || (*q && *q != ' ' && *q != '\t'))
            return rs__ctx_fail(l->ctx, RS_EFORMAT, "%s: %s (splat %zu): property '%s' is not a finite number",
                                l->name, place, l->count, rs__quote_str(qn, sizeof qn, l->h->props[i].name));
        if (assign(s, &l->h->props[i], v) < 0) return bad_value(l, place, &l->h->props[i], v);
    }
    while (*q == ' ' || *q == '\t') q++;
    if (*q)
        return rs__ctx_fail(l->ctx, RS_EFORMAT, "%s: %s (splat %zu): more than the header's %zu values",
                            l->name, place, l->count, l->h->prop_count);
    return 0;
}

/* Every row, the array grown as they come (a count that passed count_check sizes it at once). */
static int rows_read(sload *l)
{
    uint64_t want = l->in->size && !l->in->zds ? l->h->count : RS_MIN(l->h->count, PRESIZE);
    if (want > SIZE_MAX / sizeof *l->s) return rs__ctx_fail(l->ctx, RS_ENOMEM, "%s: out of memory", l->name);
    if (!(l->s = rs__malloc_array((size_t)RS_MAX(want, 1), sizeof *l->s)))
        return rs__ctx_fail(l->ctx, RS_ENOMEM, "%s: out of memory", l->name);
    l->cap = (size_t)RS_MAX(want, 1);
    while (l->count < l->h->count) {
        if (l->count == l->cap && rs__grow((void **)&l->s, &l->cap, l->count + 1, sizeof *l->s) < 0)
            return rs__ctx_fail(l->ctx, RS_ENOMEM, "%s: out of memory", l->name);
        rs_splat *s = &l->s[l->count];
        memset(s, 0, sizeof *s);
        RS_TRY(l->h->fmt == FMT_ASCII ? row_ascii(l, s) : row_binary(l, s));
        l->count++;
    }
    return 0;
}

int rs_splats_load(rs_ctx *ctx, const char *path, rs_splat **out, size_t *out_count)
{
    if (!ctx) return RS_EPARAM;
    if (!path || !out || !out_count) return rs__ctx_fail(ctx, RS_EPARAM, "rs_splats_load: NULL argument");
    if (strcmp(path, "-") == 0) return 1;   /* read once: as points */
    rs__in in = {0};
    in.cancel = ctx->cancel;
    shead *h = calloc(1, sizeof *h);
    int rc = h ? rs__in_open(&in, path) : RS_ENOMEM;
    if (rc < 0) rs__ctx_fail(ctx, rc, "%s: %s", path, rc == RS_EIO ? in.why : "out of memory");
    if (rc == 0) rc = header_read(ctx, path, &in, h);
    /* not a splat PLY, or a header of no splats (nothing to take as splats): read as points */
    if (rc == 0 || (rc == 1 && h->count == 0)) rc = 1;
    else if (rc == 1 && (rc = count_check(ctx, path, &in, h)) == 0) {
        sload l = {ctx, path, &in, h, NULL, 0, 0};
        if ((rc = rows_read(&l)) == 0) {
            *out = l.s;
            *out_count = l.count;
        } else {
            free(l.s);
        }
    }
    rs__in_close(&in);
    free(h);
    return rc;
}

void rs_splats_free(rs_splat *splats)
{
    free(splats);
}
