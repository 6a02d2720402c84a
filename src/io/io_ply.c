/* io_ply.c - PLY reader: header parse (ascii, binary little/big endian, both type-name styles, any
 * element order, unknown keywords warned and skipped) and row decoders: a bulk decoder for fixed-size
 * vertex rows, a generic one for rows with list properties, and element passes that skip other
 * elements or, for rs_mesh_load, fan-triangulate `face` lists and unroll `tristrips` (-1 restarts).
 * Every element after the vertex element is also read through, so a file truncated anywhere fails. */
#include <stdio.h>
#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "io/io.h"

enum { T_I8, T_U8, T_I16, T_U16, T_I32, T_U32, T_F32, T_F64, T_COUNT };
enum { F_ASCII, F_LE, F_BE };
enum { K_OTHER, K_FACE, K_STRIP };
enum { ROLE_NONE = -1, ROLE_INDEX = 6 };

#define MAX_ELEMS 64
#define MAX_PROPS 256
#define MAX_LIST 100000000u
#define SCRATCH_ROWS 4096
/* Rows of an element without properties carry nothing and are skipped at no cost, but so many of
 * them say the header is corrupt (the 2^48 such rows of a hostile file were once walked one by one). */
#define MAX_EMPTY_ROWS ((uint64_t)1 << 20)

static const size_t type_size[T_COUNT] = {1, 1, 2, 2, 4, 4, 4, 8};

typedef struct ply_prop {
    char name[64];             /* truncated: names that agree in 63 bytes count as duplicates */
    int type, count_type;      /* count_type < 0: scalar */
    int role;                  /* 0..5: x y z nx ny nz, ROLE_INDEX, ROLE_NONE */
    size_t offset;             /* byte offset in a fixed-size binary row */
    int attr;                  /* vertex: the reader's attribute index (rs__reader_attr), or -1 */
    double attr_scale;         /* applied to its values (1/257 for 16-bit colours) */
} ply_prop;

typedef struct ply_elem {
    char name[64];
    uint64_t count;
    uint64_t line;             /* header line of its 'element' keyword */
    int kind;
    ply_prop *props;
    size_t prop_count;
    size_t row_size;           /* 0 if the element has list properties */
} ply_elem;

typedef struct ply {
    int fmt, swap;
    ply_elem elems[MAX_ELEMS];
    size_t elem_count, vertex, cur;
    uint64_t row;              /* rows done in elems[cur] */
    uint64_t line;             /* ascii: number of the last line read */
    uint64_t vertex_count;
    uint64_t vertex_end;       /* the vertex row to stop at if vertex_stop (a range that ends before the last) */
    int vertex_stop;
    int role_prop[6];          /* property index of each role in the vertex element, -1 if absent */
    double scratch[3 * SCRATCH_ROWS]; /* normals of a batch of binary rows, before conversion */
} ply;

/* Polygon / strip unrolling state for one list of indices. */
typedef struct tri_feed {
    int64_t a, b;              /* fan: first and previous; strip: the two previous */
    uint64_t k;                /* indices seen in the current polygon or strip */
} tri_feed;

static int host_le(void)
{
    const uint16_t one = 1;
    unsigned char c;
    memcpy(&c, &one, 1);
    return c == 1;
}

/* ---- header ----------------------------------------------------------------------------------- */

static int type_from_name(const char *s)
{
    static const char *const names[T_COUNT][2] = {
        {"char", "int8"},   {"uchar", "uint8"},  {"short", "int16"},  {"ushort", "uint16"},
        {"int", "int32"},   {"uint", "uint32"},  {"float", "float32"}, {"double", "float64"}};
    for (int t = 0; t < T_COUNT; t++)
        if (strcmp(s, names[t][0]) == 0 || strcmp(s, names[t][1]) == 0) return t;
    return -1;
}

static int role_from_name(const char *s)
{
    static const char *const names[6][2] = {{"x", "x"}, {"y", "y"}, {"z", "z"},
                                            {"nx", "normal_x"}, {"ny", "normal_y"},
                                            {"nz", "normal_z"}};
    for (int i = 0; i < 6; i++)
        if (strcmp(s, names[i][0]) == 0 || strcmp(s, names[i][1]) == 0) return i;
    return ROLE_NONE;
}

/* Split line into at most max whitespace-separated words (in place). Returns the word count. */
static int split_words(char *line, char **w, int max)
{
    int n = 0;
    char *s = line;
    for (;;) {
        while (*s == ' ' || *s == '\t') s++;
        if (!*s || n == max) return n;
        w[n++] = s;
        while (*s && *s != ' ' && *s != '\t') s++;
        if (*s) *s++ = '\0';
    }
}

/* Parse a decimal unsigned count; -1 if it is not one or exceeds 2^48. */
static int parse_count(const char *s, uint64_t *out)
{
    uint64_t v = 0;
    if (!*s) return -1;
    for (; *s; s++) {
        if (*s < '0' || *s > '9' || v > ((uint64_t)1 << 48)) return -1;
        v = v * 10 + (uint64_t)(*s - '0');
    }
    if (v > ((uint64_t)1 << 48)) return -1;
    *out = v;
    return 0;
}

/* 1 if s is printable ASCII throughout (a name that messages may show as it is). */
static int printable(const char *s)
{
    for (; *s; s++)
        if (*s < 0x21 || *s > 0x7E) return 0;
    return 1;
}

static int header_element(rs_reader *r, ply *p, char **w, int n, uint64_t ln)
{
    if (n != 3) return rs__reader_fail(r, RS_EFORMAT, "header line %llu: expected 'element NAME COUNT'",
                                       (unsigned long long)ln);
    if (p->elem_count == MAX_ELEMS)
        return rs__reader_fail(r, RS_EFORMAT, "header line %llu: more than %d elements",
                               (unsigned long long)ln, MAX_ELEMS);
    ply_elem *e = &p->elems[p->elem_count];
    char q[192];
    if (parse_count(w[2], &e->count) < 0)
        return rs__reader_fail(r, RS_EFORMAT, "header line %llu: bad element count '%s'",
                               (unsigned long long)ln, rs__quote_str(q, sizeof q, w[2]));
    if (!printable(w[1]))
        return rs__reader_fail(r, RS_EFORMAT, "header line %llu: element name '%s' is not printable ASCII",
                               (unsigned long long)ln, rs__quote_str(q, sizeof q, w[1]));
    snprintf(e->name, sizeof e->name, "%s", w[1]);
    for (size_t i = 0; i < p->elem_count; i++)
        if (strcmp(p->elems[i].name, e->name) == 0)
            return rs__reader_fail(r, RS_EFORMAT, "header line %llu: a second element '%s' (the first at line %llu)",
                                   (unsigned long long)ln, rs__quote_str(q, sizeof q, e->name),
                                   (unsigned long long)p->elems[i].line);
    e->line = ln;
    e->kind = strcmp(e->name, "face") == 0 ? K_FACE : strcmp(e->name, "tristrips") == 0 ? K_STRIP : K_OTHER;
    e->props = calloc(MAX_PROPS, sizeof *e->props);
    if (!e->props) return rs__reader_fail(r, RS_ENOMEM, "out of memory");
    p->elem_count++;
    return 0;
}

static int header_property(rs_reader *r, ply *p, char **w, int n, uint64_t ln)
{
    unsigned long long l = (unsigned long long)ln;
    if (p->elem_count == 0)
        return rs__reader_fail(r, RS_EFORMAT, "header line %llu: property before any element", l);
    ply_elem *e = &p->elems[p->elem_count - 1];
    if (e->prop_count == MAX_PROPS)
        return rs__reader_fail(r, RS_EFORMAT, "header line %llu: more than %d properties", l, MAX_PROPS);
    ply_prop *q = &e->props[e->prop_count];
    int list = n >= 2 && strcmp(w[1], "list") == 0;
    if (n != (list ? 5 : 3))
        return rs__reader_fail(r, RS_EFORMAT, "header line %llu: expected 'property %sTYPE NAME'", l,
                               list ? "list TYPE " : "");
    const char *tname = list ? w[3] : w[1], *cname = list ? w[2] : NULL, *name = list ? w[4] : w[2];
    char qb[192];
    q->type = type_from_name(tname);
    q->count_type = list ? type_from_name(cname) : -1;
    if (q->type < 0 || (list && q->count_type < 0))
        return rs__reader_fail(r, RS_EFORMAT, "header line %llu: unknown property type '%s'", l,
                               rs__quote_str(qb, sizeof qb, q->type < 0 ? tname : cname));
    if (list && q->count_type >= T_F32)
        return rs__reader_fail(r, RS_EFORMAT, "header line %llu: list count type '%s' is not an integer",
                               l, cname);
    snprintf(q->name, sizeof q->name, "%s", name);
    for (size_t j = 0; j < e->prop_count; j++)
        if (strcmp(e->props[j].name, q->name) == 0)
            return rs__reader_fail(r, RS_EFORMAT, "header line %llu: property '%s' of element %s declared twice",
                                   l, rs__quote_str(qb, sizeof qb, name), e->name);
    int index = strcmp(name, "vertex_indices") == 0 || strcmp(name, "vertex_index") == 0;
    q->role = list ? (index && e->kind != K_OTHER ? ROLE_INDEX : ROLE_NONE) : role_from_name(name);
    e->prop_count++;
    return 0;
}

/* The body format line. */
static int header_format(rs_reader *r, ply *p, char **w, int n, uint64_t ln)
{
    if (n == 3 && strcmp(w[1], "ascii") == 0) p->fmt = F_ASCII;
    else if (n == 3 && strcmp(w[1], "binary_little_endian") == 0) p->fmt = F_LE;
    else if (n == 3 && strcmp(w[1], "binary_big_endian") == 0) p->fmt = F_BE;
    else return rs__reader_fail(r, RS_EFORMAT, "header line %llu: bad format line", (unsigned long long)ln);
    return 0;
}

/* One header line after "ply". 1 at end_header, 0 to go on, <0 on error. */
static int header_line(rs_reader *r, ply *p, char *line, uint64_t ln, int *have_format)
{
    char *w[8];
    int n = split_words(line, w, 8);
    if (n == 0) return 0;
    if (strcmp(w[0], "comment") == 0 || strcmp(w[0], "obj_info") == 0) return 0;
    if (strcmp(w[0], "end_header") == 0) return 1;
    if (strcmp(w[0], "format") == 0) {
        *have_format = 1;
        return header_format(r, p, w, n, ln);
    }
    if (strcmp(w[0], "element") == 0) return header_element(r, p, w, n, ln);
    if (strcmp(w[0], "property") == 0) return header_property(r, p, w, n, ln);
    char q[192];
    rs__reader_warn(r, "header line %llu: unknown keyword '%s' skipped", (unsigned long long)ln,
                    rs__quote_str(q, sizeof q, w[0]));
    return 0;
}

/* Fewest bytes a row of e can take: binary, its scalars and list counts; ascii, one character and a
 * separator (or the end of line) per property, or the end of line alone. */
static uint64_t min_row_bytes(const ply *p, const ply_elem *e)
{
    if (p->fmt == F_ASCII) return e->prop_count ? 2 * (uint64_t)e->prop_count : 1;
    uint64_t b = 0;
    for (size_t j = 0; j < e->prop_count; j++) {
        const ply_prop *q = &e->props[j];
        b += type_size[q->count_type >= 0 ? q->count_type : q->type];
    }
    return b;
}

/* Refuse element counts that cannot be: rows without properties beyond MAX_EMPTY_ROWS, and (when the
 * input's size is known) rows that cannot fit in the bytes after the header. */
static int check_counts(rs_reader *r, const ply *p)
{
    uint64_t left = r->in.size ? r->in.size - RS_MIN(r->in.size, rs__in_tell(&r->in)) : 0, need = 0;
    for (size_t i = 0; i < p->elem_count; i++) {
        const ply_elem *e = &p->elems[i];
        if (e->prop_count == 0 && e->count > MAX_EMPTY_ROWS)
            return rs__reader_fail(r, RS_EFORMAT, "header line %llu: element %s has no properties but %llu rows "
                                   "(at most %llu)", (unsigned long long)e->line, e->name,
                                   (unsigned long long)e->count, (unsigned long long)MAX_EMPTY_ROWS);
        uint64_t b = min_row_bytes(p, e);   /* <= 2048: the product stays below 2^60 */
        need += e->count * b;
        if (r->in.size && need > left)
            return rs__reader_fail(r, RS_ETRUNCATED, "header line %llu: element %s declares %llu rows of at least "
                                   "%llu bytes, more than the %llu bytes after the header (file truncated?)",
                                   (unsigned long long)e->line, e->name, (unsigned long long)e->count,
                                   (unsigned long long)b, (unsigned long long)left);
    }
    return 0;
}

/* Every vertex property the points do not use for position and normal: a scalar one is an attribute
 * (rs__reader_attr; 16-bit colours scaled to 8 bits, 32-bit and double values kept as doubles; so
 * are nx ny nz when not all three are there), a list is named as dropped (warned at the first read). */
static void register_attrs(rs_reader *r, ply *p, ply_elem *v)
{
    char qb[64];
    snprintf(r->attr_where, sizeof r->attr_where, "header line %llu: vertex properties", (unsigned long long)v->line);
    for (size_t j = 0; j < v->prop_count; j++) {
        ply_prop *q = &v->props[j];
        int role = q->role;
        int used = role >= 0 && role < 3 ? 1 : role >= 3 && role < 6 ? r->has_normals : 0;
        q->attr = -1;
        q->attr_scale = 1;
        if (used && q->count_type < 0 && p->role_prop[role] == (int)j) continue;
        if (q->count_type >= 0) {
            rs__reader_drop(r, rs__quote_str(qb, sizeof qb, q->name));
            continue;
        }
        char name[RS_ATTR_NAME];
        rs__attr_name(name, q->name, strlen(q->name));
        int wide = q->type == T_F64 || q->type == T_I32 || q->type == T_U32;
        q->attr = rs__reader_attr(r, name, wide ? RS_ATTR_F64 : RS_ATTR_F32);
        int colour = !strcmp(name, "red") || !strcmp(name, "green") || !strcmp(name, "blue") || !strcmp(name, "alpha") ||
                     !strcmp(name, "nir");
        if (colour && q->type == T_U16) q->attr_scale = 1.0 / 257.0;
    }
}

/* Row sizes, the vertex element and its x y z (nx ny nz) properties. */
static int header_finish(rs_reader *r, ply *p)
{
    p->vertex = p->elem_count;
    for (size_t i = 0; i < p->elem_count; i++) {
        ply_elem *e = &p->elems[i];
        size_t off = 0;
        for (size_t j = 0; j < e->prop_count; j++) {
            e->props[j].offset = off;
            if (e->props[j].count_type >= 0) off = SIZE_MAX;
            if (off != SIZE_MAX) off += type_size[e->props[j].type];
        }
        e->row_size = off == SIZE_MAX ? 0 : off;
        if (strcmp(e->name, "vertex") == 0 && p->vertex == p->elem_count) p->vertex = i;
    }
    if (p->vertex == p->elem_count)
        return rs__reader_fail(r, RS_EFORMAT, "header (lines 1-%llu): no vertex element", (unsigned long long)p->line);
    const ply_elem *v = &p->elems[p->vertex];
    for (int k = 0; k < 6; k++) p->role_prop[k] = -1;
    for (size_t j = 0; j < v->prop_count; j++)
        if (v->props[j].role >= 0 && v->props[j].role < 6 && v->props[j].count_type < 0)
            p->role_prop[v->props[j].role] = (int)j;
    if (p->role_prop[0] < 0 || p->role_prop[1] < 0 || p->role_prop[2] < 0)
        return rs__reader_fail(r, RS_EFORMAT, "header line %llu: element vertex has no x y z properties",
                               (unsigned long long)v->line);
    r->has_normals = p->role_prop[3] >= 0 && p->role_prop[4] >= 0 && p->role_prop[5] >= 0;
    register_attrs(r, p, &p->elems[p->vertex]);
    p->vertex_count = v->count;
    r->count_hint = v->count;
    return check_counts(r, p);
}

static void ply_free(void *state)
{
    ply *p = state;
    if (!p) return;
    for (size_t i = 0; i < p->elem_count; i++) free(p->elems[i].props);
    free(p);
}

static int read_header(rs_reader *r, ply *p)
{
    int have_format = 0;
    for (uint64_t ln = 1;; ln++) {
        char *line;
        size_t len;
        int rc = rs__in_line(&r->in, &line, &len);
        if (rc < 0) return rs__reader_fail(r, rc, "header line %llu: %s", (unsigned long long)ln, r->in.why);
        if (rc == 0 || (r->in.unterminated && r->in.eof))
            return rs__reader_fail(r, RS_ETRUNCATED, "header line %llu (byte %llu): no end_header (file truncated?)",
                                   (unsigned long long)ln, (unsigned long long)rs__in_tell(&r->in));
        if (rs__in_tell(&r->in) > RS__HEADER_CAP)
            return rs__reader_fail(r, RS_EFORMAT, "header line %llu: header longer than 1 MiB", (unsigned long long)ln);
        if (ln == 1) continue; /* "ply", checked by detection */
        rc = header_line(r, p, line, ln, &have_format);
        p->line = ln;
        if (rc < 0) return rc;
        if (rc == 1) break;
    }
    if (!have_format)
        return rs__reader_fail(r, RS_EFORMAT, "header (lines 1-%llu): no format line", (unsigned long long)p->line);
    return 0;
}

/* ---- values ----------------------------------------------------------------------------------- */

/* Decode one binary value of type t at s (byte-swapped if swap). */
static double get_bin(const unsigned char *s, int t, int swap)
{
    unsigned char b[8];
    size_t n = type_size[t];
    if (swap)
        for (size_t i = 0; i < n; i++) b[i] = s[n - 1 - i];
    else
        memcpy(b, s, n);
    switch (t) {
    case T_I8: { int8_t v; memcpy(&v, b, 1); return v; }
    case T_U8: return b[0];
    case T_I16: { int16_t v; memcpy(&v, b, 2); return v; }
    case T_U16: { uint16_t v; memcpy(&v, b, 2); return v; }
    case T_I32: { int32_t v; memcpy(&v, b, 4); return v; }
    case T_U32: { uint32_t v; memcpy(&v, b, 4); return v; }
    case T_F32: { float v; memcpy(&v, b, 4); return v; }
    default: { double v; memcpy(&v, b, 8); return v; }
    }
}

/* Where a row is being decoded, for messages. */
static void place(const ply *p, char *buf, size_t n)
{
    const ply_elem *e = &p->elems[p->cur];
    if (p->fmt == F_ASCII)
        snprintf(buf, n, "%s %llu (line %llu)", e->name, (unsigned long long)p->row,
                 (unsigned long long)p->line);
    else
        snprintf(buf, n, "%s %llu", e->name, (unsigned long long)p->row);
}

static int row_fail(rs_reader *r, const ply *p, int status, const char *what)
{
    char where[128];
    place(p, where, sizeof where);
    return rs__reader_fail(r, status, "%s: %s", where, what);
}

/* Next binary value of type t from the stream. */
static int bin_value(rs_reader *r, ply *p, int t, double *v)
{
    int rc = rs__in_need(&r->in, type_size[t]);
    if (rc < 0) return row_fail(r, p, rc, r->in.why);
    if (rc == 0) return row_fail(r, p, RS_ETRUNCATED, "row truncated");
    *v = get_bin(r->in.buf + r->in.pos, t, p->swap);
    r->in.pos += type_size[t];
    return 0;
}

/* Next ascii value from the current line at *s. */
static int ascii_value(rs_reader *r, ply *p, const char **s, double *v)
{
    const char *q = *s;
    while (*q == ' ' || *q == '\t') q++;
    if (!*q) return row_fail(r, p, RS_EFORMAT, "too few values");
    const char *start = q;
    if (rs__parse_double(&q, v) < 0 || (*q && *q != ' ' && *q != '\t')) {
        char what[256], quoted[192];
        snprintf(what, sizeof what, "bad number '%s'", rs__quote(quoted, sizeof quoted, start, strcspn(start, " \t")));
        return row_fail(r, p, RS_EFORMAT, what);
    }
    *s = q;
    return 0;
}

static int next_value(rs_reader *r, ply *p, const char **s, int t, double *v)
{
    return p->fmt == F_ASCII ? ascii_value(r, p, s, v) : bin_value(r, p, t, v);
}

/* Read the next body line (ascii) into *s. */
static int ascii_row(rs_reader *r, ply *p, const char **s)
{
    char *line;
    size_t len;
    p->line++;
    int rc = rs__in_line(&r->in, &line, &len);
    if (rc < 0) return row_fail(r, p, rc, r->in.why);
    if (rc == 0) return row_fail(r, p, RS_ETRUNCATED, "row truncated (end of file)");
    if (r->in.unterminated) return row_fail(r, p, RS_ETRUNCATED, "row truncated (no end of line)");
    *s = line;
    return 0;
}

static int ascii_row_end(rs_reader *r, ply *p, const char *s)
{
    while (*s == ' ' || *s == '\t') s++;
    return *s ? row_fail(r, p, RS_EFORMAT, "more values than the header declares") : 0;
}

/* ---- faces and strips ------------------------------------------------------------------------- */

/* Feed index v of the current list (kind K_FACE or K_STRIP) into the mesh sink. */
static int feed_index(rs_reader *r, ply *p, int kind, tri_feed *f, double v)
{
    if (kind == K_STRIP && v == -1.0) {
        f->k = 0;
        return 0;
    }
    if (!(v >= 0 && v < (double)p->vertex_count) || v != floor(v)) {
        char what[96];
        snprintf(what, sizeof what, "vertex index %.17g out of range", v);
        return row_fail(r, p, RS_EFORMAT, what);
    }
    int64_t i = (int64_t)v;
    uint64_t k = f->k++;
    if (k == 0) f->a = i;
    if (k == 1) f->b = i;
    if (k < 2) return 0;
    int rc = 0;
    if (kind == K_FACE) {
        rc = rs__sink_tri(r->mesh, (uint32_t)f->a, (uint32_t)f->b, (uint32_t)i);
        f->b = i;
    } else {
        if (k % 2 == 0) rc = rs__sink_tri(r->mesh, (uint32_t)f->a, (uint32_t)f->b, (uint32_t)i);
        else rc = rs__sink_tri(r->mesh, (uint32_t)f->b, (uint32_t)f->a, (uint32_t)i);
        f->a = f->b;
        f->b = i;
    }
    return rc < 0 ? row_fail(r, p, rc, "out of memory") : 0;
}

/* One list property: count, then items (fed to the mesh sink if collect, else skipped). */
static int list_prop(rs_reader *r, ply *p, const ply_prop *q, int kind, int collect, const char **s)
{
    double c;
    RS_TRY(next_value(r, p, s, q->count_type, &c));
    if (!(c >= 0 && c <= MAX_LIST) || c != floor(c)) return row_fail(r, p, RS_EFORMAT, "bad list count");
    uint64_t n = (uint64_t)c;
    if (!collect && p->fmt != F_ASCII) {
        int rc = rs__in_skip(&r->in, n * type_size[q->type]);
        if (rc < 0) return row_fail(r, p, rc, r->in.why);
        return rc == 0 ? row_fail(r, p, RS_ETRUNCATED, "row truncated") : 0;
    }
    tri_feed f = {0, 0, 0};
    for (uint64_t i = 0; i < n; i++) {
        double v;
        RS_TRY(next_value(r, p, s, q->type, &v));
        if (collect) RS_TRY(feed_index(r, p, kind, &f, v));
    }
    return 0;
}

/* Decode one row of elems[cur] generically; vertex roles land in vals[0..5], attributes in the row
 * attr (if not NULL). */
static int row_generic(rs_reader *r, ply *p, double vals[6], unsigned char *attr)
{
    const ply_elem *e = &p->elems[p->cur];
    const char *s = NULL;
    if (p->fmt == F_ASCII) RS_TRY(ascii_row(r, p, &s));
    for (size_t j = 0; j < e->prop_count; j++) {
        const ply_prop *q = &e->props[j];
        if (q->count_type >= 0) {
            RS_TRY(list_prop(r, p, q, e->kind, r->mesh && q->role == ROLE_INDEX, &s));
            continue;
        }
        double v;
        RS_TRY(next_value(r, p, &s, q->type, &v));
        if (q->role >= 0 && q->role < 6) vals[q->role] = v;
        if (attr && q->attr >= 0) rs__attr_put(r, attr, q->attr, v * q->attr_scale);
    }
    return p->fmt == F_ASCII ? ascii_row_end(r, p, s) : 0;
}

/* Read through every row of elems[cur] (not the vertex element). */
static int elem_pass(rs_reader *r, ply *p)
{
    const ply_elem *e = &p->elems[p->cur];
    int collect = r->mesh && e->kind != K_OTHER;
    if (p->fmt != F_ASCII && (e->row_size || e->prop_count == 0) && !collect) {
        uint64_t at = rs__in_tell(&r->in);
        int rc = rs__in_skip(&r->in, e->count * e->row_size);
        if (rc < 0) return row_fail(r, p, rc, r->in.why);
        if (rc == 0)
            return rs__reader_fail(r, RS_ETRUNCATED, "element %s: %llu rows of %zu bytes from byte %llu: truncated "
                                   "at byte %llu", e->name, (unsigned long long)e->count, e->row_size,
                                   (unsigned long long)at, (unsigned long long)rs__in_tell(&r->in));
        p->row = e->count;
        return 0;
    }
    double vals[6];
    for (; p->row < e->count; p->row++) RS_TRY(row_generic(r, p, vals, NULL));
    return 0;
}

/* ---- vertices --------------------------------------------------------------------------------- */

/* The message for a value that is not finite, or a normal component beyond the float range (which
 * would become infinite in the caller's float array). */
static int bad_value(rs_reader *r, ply *p, double v, int is_normal)
{
    char what[128];
    if (!isfinite(v)) snprintf(what, sizeof what, "non-finite %s", is_normal ? "normal" : "coordinate");
    else snprintf(what, sizeof what, "normal component %g beyond the float range", v);
    return row_fail(r, p, RS_EFORMAT, what);
}

static int check_finite(rs_reader *r, ply *p, const double *v, int n)
{
    for (int k = 0; k < n; k++)
        if (!(fabs(v[k]) <= (k < 3 ? DBL_MAX : FLT_MAX))) return bad_value(r, p, v[k], k >= 3);
    return 0;
}

/* Store vals into point i of the caller's arrays. */
static void put_point(const rs_reader *r, const double vals[6], double *xyz, float *nrm, size_t i)
{
    xyz[3 * i] = vals[0];
    xyz[3 * i + 1] = vals[1];
    xyz[3 * i + 2] = vals[2];
    if (nrm && r->has_normals)
        for (int k = 0; k < 3; k++) nrm[3 * i + k] = (float)vals[3 + k];
}

static uint32_t bswap32(uint32_t v)
{
    return (v >> 24) | ((v >> 8) & 0xff00u) | ((v << 8) & 0xff0000u) | (v << 24);
}

/* One property column of rows fixed-size rows (row_size apart, starting at src) into dst[3*i]. The type
 * switch is hoisted out of the loop: this is the hot loop of binary PLY reading. */
static void column(double *dst, const unsigned char *src, size_t rows, size_t row_size, int type, int swap)
{
    if (type == T_F32) {
        for (size_t i = 0; i < rows; i++, src += row_size) {
            uint32_t u;
            float f;
            memcpy(&u, src, 4);
            if (swap) u = bswap32(u);
            memcpy(&f, &u, 4);
            dst[3 * i] = f;
        }
    } else if (type == T_F64) {
        for (size_t i = 0; i < rows; i++, src += row_size) {
            uint64_t u;
            memcpy(&u, src, 8);
            if (swap) u = (uint64_t)bswap32((uint32_t)u) << 32 | bswap32((uint32_t)(u >> 32));
            memcpy(&dst[3 * i], &u, 8);
        }
    } else {
        for (size_t i = 0; i < rows; i++, src += row_size) dst[3 * i] = get_bin(src, type, swap);
    }
}

/* Index of the first value among n that is not finite or exceeds lim in magnitude, or n. */
static size_t first_beyond(const double *v, size_t n, double lim)
{
    size_t bad = 0;
    for (size_t i = 0; i < n; i++) bad |= !(fabs(v[i]) <= lim);
    if (!bad) return n;
    for (size_t i = 0;; i++)
        if (!(fabs(v[i]) <= lim)) return i;
}

/* The attribute rows of rows binary vertex rows at src (attr: rows rows of r->attr). */
static void decode_attrs(rs_reader *r, const ply *p, const unsigned char *src, size_t rows, unsigned char *attr)
{
    const ply_elem *e = &p->elems[p->vertex];
    size_t stride = r->attr.stride;
    for (size_t j = 0; j < e->prop_count; j++) {
        const ply_prop *q = &e->props[j];
        if (q->attr < 0 || r->attr_sel[q->attr] < 0) continue;
        const unsigned char *s = src + q->offset;
        for (size_t i = 0; i < rows; i++, s += e->row_size)
            rs__attr_put(r, attr + i * stride, q->attr, get_bin(s, q->type, p->swap) * q->attr_scale);
    }
}

/* Decode rows whole rows at src into xyz / nrm / attr (from point 0 of each); scratch holds 3*rows. */
static int decode_rows(rs_reader *r, ply *p, const unsigned char *src, size_t rows, double *xyz, float *nrm,
                       unsigned char *attr)
{
    const ply_elem *e = &p->elems[p->vertex];
    if (attr) decode_attrs(r, p, src, rows, attr);
    for (int k = 0; k < 3; k++) {
        const ply_prop *q = &e->props[p->role_prop[k]];
        column(xyz + k, src + q->offset, rows, e->row_size, q->type, p->swap);
    }
    size_t bad = first_beyond(xyz, 3 * rows, DBL_MAX), bad_n = 3 * rows;
    if (r->has_normals) {
        for (int k = 0; k < 3; k++) {
            const ply_prop *q = &e->props[p->role_prop[3 + k]];
            column(p->scratch + k, src + q->offset, rows, e->row_size, q->type, p->swap);
        }
        bad_n = first_beyond(p->scratch, 3 * rows, FLT_MAX);
        if (nrm && bad_n == 3 * rows)
            for (size_t i = 0; i < 3 * rows; i++) nrm[i] = (float)p->scratch[i];
    }
    if (bad < 3 * rows || bad_n < 3 * rows) {
        int normal = bad_n / 3 < bad / 3;   /* the first bad row; its coordinate before its normal */
        size_t at = normal ? bad_n : bad;
        p->row += at / 3;
        return bad_value(r, p, normal ? p->scratch[at] : xyz[at], normal);
    }
    return 0;
}

/* Bulk decoder for fixed-size binary vertex rows: as many whole rows as the buffer holds. */
static int vertices_fixed(rs_reader *r, ply *p, double *xyz, float *nrm, unsigned char *attr, size_t cap,
                          size_t *out)
{
    const ply_elem *e = &p->elems[p->vertex];
    size_t rs = e->row_size, n = 0;
    uint64_t end = p->vertex_stop ? p->vertex_end : e->count;
    while (n < cap && p->row < end) {
        int rc = rs__in_need(&r->in, rs);
        if (rc < 0) return row_fail(r, p, rc, r->in.why);
        if (rc == 0) return row_fail(r, p, RS_ETRUNCATED, "row truncated");
        size_t rows = RS_MIN((r->in.len - r->in.pos) / rs, RS_MIN(cap - n, (size_t)SCRATCH_ROWS));
        if ((uint64_t)rows > end - p->row) rows = (size_t)(end - p->row);
        RS_TRY(decode_rows(r, p, r->in.buf + r->in.pos, rows, xyz + 3 * n, nrm ? nrm + 3 * n : NULL,
                           attr ? attr + n * r->attr.stride : NULL));
        r->in.pos += rows * rs;
        p->row += rows;
        n += rows;
    }
    *out = n;
    return 0;
}

static int vertices_generic(rs_reader *r, ply *p, double *xyz, float *nrm, unsigned char *attr, size_t cap,
                            size_t *out)
{
    const ply_elem *e = &p->elems[p->vertex];
    size_t n = 0;
    for (; n < cap && p->row < e->count; n++, p->row++) {
        double vals[6] = {0, 0, 0, 0, 0, 0};
        RS_TRY(row_generic(r, p, vals, attr ? attr + n * r->attr.stride : NULL));
        RS_TRY(check_finite(r, p, vals, r->has_normals ? 6 : 3));
        put_point(r, vals, xyz, nrm, n);
    }
    *out = n;
    return 0;
}

/* Read through the elements from cur up to (not including) stop. */
static int pass_until(rs_reader *r, ply *p, size_t stop)
{
    while (p->cur < stop && p->cur < p->elem_count) {
        RS_TRY(elem_pass(r, p));
        p->cur++;
        p->row = 0;
    }
    return 0;
}

/* 1 if anything but whitespace is left in the buffered input (ascii trailer check). */
static int trailing_text(const rs__in *in)
{
    for (size_t i = in->pos; i < in->len; i++)
        if (in->buf[i] != ' ' && in->buf[i] != '\t' && in->buf[i] != '\r' && in->buf[i] != '\n') return 1;
    return 0;
}

static int ply_read(rs_reader *r, double *xyz, float *nrm, unsigned char *attr, size_t cap, size_t *out)
{
    ply *p = r->state;
    RS_TRY(pass_until(r, p, p->vertex));
    if (p->cur == p->vertex) {
        const ply_elem *e = &p->elems[p->vertex];
        size_t n = 0;
        if (p->fmt != F_ASCII && e->row_size) RS_TRY(vertices_fixed(r, p, xyz, nrm, attr, cap, &n));
        else RS_TRY(vertices_generic(r, p, xyz, nrm, attr, cap, &n));
        if (n > 0 || p->vertex_stop) {   /* a range that ends before the last row stops there */
            *out = n;
            return 0;
        }
        p->cur++;
        p->row = 0;
    }
    RS_TRY(pass_until(r, p, p->elem_count));
    if (p->cur == p->elem_count) {
        p->cur++; /* once: note data after the last element */
        int rc = rs__in_need(&r->in, 1);
        if (rc > 0 && (p->fmt != F_ASCII || trailing_text(&r->in)))
            rs__reader_warn(r, "data after the last element ignored");
    }
    *out = 0;
    return 0;
}

/* rs__reader_range for binary rows of fixed size in a vertex element that comes first. */
static int ply_range(rs_reader *r, uint64_t begin, uint64_t end, uint64_t *first)
{
    ply *p = r->state;
    const ply_elem *e = &p->elems[p->vertex];
    if (p->fmt == F_ASCII || p->vertex != 0 || !e->row_size) return 0;
    uint64_t data = rs__in_tell(&r->in);
    uint64_t k0 = rs__row_at(begin, data, e->row_size, e->count), k1 = end == UINT64_MAX ? e->count : rs__row_at(end, data, e->row_size, e->count);
    if (k0 > 0 && rs__in_seek(&r->in, data + k0 * e->row_size) < 0)
        return rs__reader_fail(r, RS_EIO, "byte %llu: cannot seek: %s", (unsigned long long)(data + k0 * e->row_size), r->in.why);
    p->row = k0;
    p->vertex_stop = k1 < e->count, p->vertex_end = RS_MAX(k0, k1);
    *first = k0;
    return 1;
}

int rs__ply_open(rs_reader *r)
{
    ply *p = calloc(1, sizeof *p);
    if (!p) return rs__reader_fail(r, RS_ENOMEM, "out of memory");
    r->state = p;
    r->free_state = ply_free;
    r->read = ply_read;
    r->range = ply_range;
    RS_TRY(read_header(r, p));
    RS_TRY(header_finish(r, p));
    p->swap = p->fmt != F_ASCII && (p->fmt == F_LE) != host_le();
    r->format = p->fmt == F_ASCII ? "ply-ascii" : p->fmt == F_LE ? "ply-le" : "ply-be";
    return 0;
}
