/* io_text.c - text readers. XYZ: numbers a line, separated by spaces, tabs, commas or semicolons, '#'
 * comments and blank lines skipped, a UTF-8 BOM at the start skipped. The layout (which column is x, y,
 * z and, only where named, nx ny nz) comes from, in order: the columns declared by the caller
 * (rs_reader_open_columns); a first line of names (`x y z nx ny nz red ...`, `//X,Y,Z,...` as
 * CloudCompare writes it, `"X","Y","Z"` as PDAL does; other names are ignored columns); else the first
 * data line's count: 3-5 numbers x y z (rest ignored), 6 x y z nx ny nz (a unit normal, checked on that
 * line), 7 or more x y z and ignored attributes (`x y z intensity r g b`). PTS: a first line holding one
 * whole number is a point count (Leica PTS, `x y z intensity r g b` lines); a file may hold several
 * such sections and each must hold its count. OBJ: `v x y z` lines (colours after them ignored; `vn`
 * ignored since they need not pair with `v`), and for rs_mesh_load `f` lines (v, v/vt, v//vn, v/vt/vn;
 * negative indices), fanned. */
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "io/io.h"

#define COLS_MAX 64                /* numbers looked at on a line (and columns a layout may name) */
#define LAYOUTS "a first line naming x y z, --columns, PTS (a count line first), 3-5 numbers x y z, " \
                "6 x y z nx ny nz, 7 or more x y z + ignored"

enum { COL_X, COL_Y, COL_Z, COL_NX, COL_NY, COL_NZ, ROLES };

typedef struct text {
    uint64_t line;             /* number of the last line read (from line_from on, if that is not 0) */
    uint64_t line_from;        /* a range's first byte (rs__reader_range), its lines counted on demand */
    uint64_t end;              /* lines starting at or after this byte are not read (a range's end) */
    uint64_t line_at;          /* first byte of the last line read */
    uint64_t points;
    uint64_t cols_line;        /* line that fixed the layout */
    int need;                  /* numbers read from each line: 1 + the last column used */
    int at[ROLES];             /* column of x y z nx ny nz; at[COL_NX] < 0: no normals */
    int declared;              /* the layout came from names (a header line or the caller) */
    int pts;                   /* PTS count lines separate sections */
    uint64_t pts_count, pts_line, pts_seen; /* the current section: its count, its line, points so far */
    int pending;               /* pend holds the first data line, not yet delivered */
    double pend[COLS_MAX];
    int attr_col[COLS_MAX];    /* the attributes' columns: attribute j is column attr_col[j] */
    int attr_count;
} text;

static int is_sep(char c)
{
    return c == ' ' || c == '\t' || c == ',' || c == ';';
}

static const char *skip_seps(const char *s)
{
    while (is_sep(*s)) s++;
    return s;
}

/* Parse up to max leading numbers of s into v. Returns how many; *bad = the first token that is not a
 * number (NULL if the line ended or max was reached). */
static int parse_numbers(const char *s, double *v, int max, const char **bad)
{
    int k = 0;
    *bad = NULL;
    for (s = skip_seps(s); *s && k < max; s = skip_seps(s)) {
        const char *q = s;
        if (rs__parse_double(&q, &v[k]) < 0 || (*q && !is_sep(*q))) {
            *bad = s;
            return k;
        }
        k++;
        s = q;
    }
    return k;
}

/* The whole file's number of the last line read: the lines before a range are counted only for a
 * message (a rank far into a file would otherwise read all before it). */
static unsigned long long line_no(const rs_reader *r, const text *t)
{
    uint64_t before = t->line_from ? rs__in_lines_before(&r->in, t->line_from) : 0;
    return (unsigned long long)(t->line + (before == UINT64_MAX ? 0 : before));
}

/* Next line that is neither blank nor a comment: 1 (in *s), 0 at end, <0 on error. A UTF-8 byte
 * order mark before the first line is skipped. */
static int next_data_line(rs_reader *r, text *t, const char **s)
{
    for (;;) {
        char *line;
        size_t len;
        t->line_at = rs__in_tell(&r->in);
        if (t->line_at >= t->end) return 0;
        int rc = rs__in_line(&r->in, &line, &len);
        if (rc < 0) return rs__reader_fail(r, rc, "line %llu: %s", line_no(r, t) + 1, r->in.why);
        if (rc == 0) return 0;
        t->line++;
        const char *q = line;
        if (t->line == 1 && !t->line_from && len >= 3 && memcmp(q, "\xEF\xBB\xBF", 3) == 0) q += 3;
        while (*q == ' ' || *q == '\t') q++;
        if (*q && *q != '#') {
            *s = q;
            return 1;
        }
    }
}

static int bad_number(rs_reader *r, const text *t, const char *tok)
{
    size_t n = strcspn(tok, " \t,;");
    return rs__reader_fail(r, RS_EFORMAT, "line %llu: bad number '%.*s'", line_no(r, t),
                           (int)RS_MIN(n, 40), tok);
}

/* The role of a column name (case-insensitive, quotes and CloudCompare's leading "//" removed):
 * COL_X..COL_NZ, or ROLES for any other name (an ignored column). */
static int name_role(const char *s, size_t n)
{
    static const char *const names[][4] = {{"x"}, {"y"}, {"z"}, {"nx", "normal_x", "normalx", "n_x"},
                                           {"ny", "normal_y", "normaly", "n_y"},
                                           {"nz", "normal_z", "normalz", "n_z"}};
    if (n >= 2 && s[0] == '/' && s[1] == '/') s += 2, n -= 2;
    if (n >= 2 && (s[0] == '"' || s[0] == '\'') && s[n - 1] == s[0]) s++, n -= 2;
    char low[16];
    if (n == 0 || n >= sizeof low) return ROLES;
    for (size_t i = 0; i < n; i++) low[i] = (char)(s[i] >= 'A' && s[i] <= 'Z' ? s[i] - 'A' + 'a' : s[i]);
    low[n] = 0;
    for (int role = 0; role < ROLES; role++)
        for (int i = 0; i < 4 && names[role][i]; i++)
            if (!strcmp(low, names[role][i])) return role;
    return ROLES;
}

/* Float for the attributes known to fit one (colours, intensity, classes, returns), else double. */
static rs_attr_type text_attr_type(const char *name)
{
    static const char *const small[] = {"red", "green", "blue", "alpha", "nir", "intensity", "classification",
                                        "return_number", "number_of_returns", "user_data", "scan_angle"};
    for (size_t i = 0; i < sizeof small / sizeof *small; i++)
        if (strcmp(name, small[i]) == 0) return RS_ATTR_F32;
    return RS_ATTR_F64;
}

/* The layout from a list of names (a header line or the caller's --columns): 1 if it names x y z
 * (and all or none of nx ny nz), 0 if it names none of them, <0 (message set) if it names some only or
 * one twice. what names the source in messages. */
static int layout_from_names(rs_reader *r, text *t, const char *s, const char *what)
{
    static const char *const role_names[ROLES] = {"x", "y", "z", "nx", "ny", "nz"};
    int at[ROLES], col = 0, found = 0;
    char names[COLS_MAX][RS_ATTR_NAME];
    memset(names, 0, sizeof names);
    for (int i = 0; i < ROLES; i++) at[i] = -1;
    for (s = skip_seps(s); *s; s = skip_seps(s)) {
        size_t n = strcspn(s, " \t,;");
        if (n == 2 && s[0] == '/' && s[1] == '/') {   /* "// X Y Z": the marker alone */
            s += n;
            continue;
        }
        int role = name_role(s, n);
        if (role < ROLES && at[role] >= 0)
            return rs__reader_fail(r, RS_EFORMAT, "%s: column '%s' named twice", what, role_names[role]);
        if (role < ROLES) at[role] = col, found++;
        else if (col < COLS_MAX) rs__attr_name(names[col], s, n);
        s += n;
        col++;
    }
    if (found == 0) return 0;
    int nrm = (at[COL_NX] >= 0) + (at[COL_NY] >= 0) + (at[COL_NZ] >= 0);
    if (at[COL_X] < 0 || at[COL_Y] < 0 || at[COL_Z] < 0 || (nrm != 0 && nrm != 3))
        return rs__reader_fail(r, RS_EFORMAT, "%s: names %s but not all of %s", what,
                               nrm && nrm != 3 ? "some normal columns" : "some of x y z",
                               nrm && nrm != 3 ? "nx ny nz" : "x y z");
    for (int i = 0; i < ROLES; i++)
        if (at[i] >= COLS_MAX)
            return rs__reader_fail(r, RS_EUNSUPPORTED, "%s: column '%s' beyond the %dth", what, role_names[i], COLS_MAX);
    /* the other columns are attributes: the reader's index j is the place of the column in attr_col */
    for (int c = 0; c < RS_MIN(col, COLS_MAX); c++)
        if (names[c][0] && rs__reader_attr(r, names[c], text_attr_type(names[c])) >= 0) t->attr_col[t->attr_count++] = c;
    snprintf(r->attr_where, sizeof r->attr_where, "%s: columns", what);
    if (col > COLS_MAX) rs__reader_drop(r, "those beyond the 64th");
    memcpy(t->at, at, sizeof at);
    t->need = RS_MIN(col, COLS_MAX);    /* every named column must be there */
    t->declared = 1;
    return 1;
}

/* The layout from the count of numbers on the first data line v[0, k) (no names given). */
static int layout_from_count(rs_reader *r, text *t, const double *v, int k)
{
    for (int i = 0; i < ROLES; i++) t->at[i] = i < 3 ? i : -1;
    t->need = 3;
    if (k < 3)
        return rs__reader_fail(r, RS_EFORMAT, "line %llu: %d number%s fit%s no layout (tried: %s)",
                               line_no(r, t), k, k == 1 ? "" : "s", k == 1 ? "s" : "", LAYOUTS);
    if (t->pts && (k == 4 || k >= 7)) {   /* PTS: x y z intensity [r g b] */
        static const char *const names[4] = {"intensity", "red", "green", "blue"};
        for (int c = 0; c < (k == 4 ? 1 : 4); c++)
            if (rs__reader_attr(r, names[c], RS_ATTR_F32) >= 0) t->attr_col[t->attr_count++] = 3 + c;
        t->need = k == 4 ? 4 : 7;
        snprintf(r->attr_where, sizeof r->attr_where, "line %llu: columns", line_no(r, t));
        if (k > 7) rs__reader_drop(r, "8 and after");
        return 0;
    }
    if (k != 6 || t->pts) {
        char cols[32];
        snprintf(cols, sizeof cols, "%d%s%.0d", 4, k > 4 ? "-" : "", k > 4 ? k : 0);
        snprintf(r->attr_where, sizeof r->attr_where, "line %llu: columns", line_no(r, t));
        if (k > 3) rs__reader_drop(r, cols);   /* without names, nothing says what they are */
        return 0;
    }
    double len = sqrt(v[3] * v[3] + v[4] * v[4] + v[5] * v[5]);
    if (!(len > 0.5 && len < 2))
        return rs__reader_fail(r, RS_EFORMAT, "line %llu: 6 numbers without column names are x y z nx ny nz, "
                               "but columns 4-6 are no unit normal (length %g): name the columns in a first "
                               "line or with --columns (tried: %s)", line_no(r, t), len, LAYOUTS);
    for (int i = 3; i < ROLES; i++) t->at[i] = i;
    t->need = 6;
    return 0;
}

/* 1 if the numbers v[0, k) of a line that ended there are a PTS count line. */
static int is_count_line(const double *v, int k, const char *bad)
{
    return k == 1 && !bad && v[0] >= 0 && v[0] <= 1e15 && v[0] == floor(v[0]);
}

/* A PTS section ends (at a count line or the end): it must hold the points its count line said. */
static int pts_section_end(rs_reader *r, text *t)
{
    if (t->pts_seen == t->pts_count) return 0;
    return rs__reader_fail(r, RS_EFORMAT, "line %llu: the PTS count on line %llu says %llu points, the section holds %llu",
                           line_no(r, t), (unsigned long long)t->pts_line,
                           (unsigned long long)t->pts_count, (unsigned long long)t->pts_seen);
}

/* Store the point of the numbers v of a line: x y z, the attributes (if attr), and the normal if the
 * layout has one (a normal component beyond the float range is an error). */
static int put_point(rs_reader *r, const text *t, double *xyz, float *nrm, unsigned char *attr, size_t i,
                     const double *v)
{
    for (int k = 0; k < 3; k++) xyz[3 * i + k] = v[t->at[k]];
    for (int j = 0; attr && j < t->attr_count; j++) rs__attr_put(r, attr + i * r->attr.stride, j, v[t->attr_col[j]]);
    if (t->at[COL_NX] < 0) return 0;
    for (int k = 0; k < 3; k++) {
        double c = v[t->at[COL_NX + k]];
        if (fabs(c) > FLT_MAX)
            return rs__reader_fail(r, RS_ERANGE, "line %llu: normal component %g beyond the float range",
                                   line_no(r, t), c);
        if (nrm) nrm[3 * i + k] = (float)c;
    }
    return 0;
}

/* The numbers of the next point line into v (PTS count lines between sections taken): 1, 0 at the
 * end, <0 on error. */
static int next_point(rs_reader *r, text *t, double *v)
{
    for (;;) {
        const char *s, *bad;
        int rc = next_data_line(r, t, &s);
        if (rc < 0) return rc;
        if (rc == 0) return t->pts ? pts_section_end(r, t) : 0;
        int k = parse_numbers(s, v, t->need, &bad);
        if (t->pts && is_count_line(v, k, bad)) {
            RS_TRY(pts_section_end(r, t));
            t->pts_count = (uint64_t)v[0], t->pts_line = t->line, t->pts_seen = 0;
            continue;
        }
        if (k < t->need && bad) return bad_number(r, t, bad);
        if (k < t->need)
            return rs__reader_fail(r, RS_EFORMAT, "line %llu: expected %d numbers (as on line %llu), found %d",
                                   line_no(r, t), t->need, (unsigned long long)t->cols_line, k);
        t->pts_seen++;
        return 1;
    }
}

static int xyz_read(rs_reader *r, double *xyz, float *nrm, unsigned char *attr, size_t cap, size_t *out)
{
    text *t = r->state;
    size_t n = 0;
    if (t->pending && cap > 0) {
        RS_TRY(put_point(r, t, xyz, nrm, attr, n++, t->pend));
        t->pending = 0;
    }
    double v[COLS_MAX];
    while (n < cap) {
        int rc = next_point(r, t, v);
        if (rc < 0) return rc;
        if (rc == 0) break;
        RS_TRY(put_point(r, t, xyz, nrm, attr, n++, v));
    }
    t->points += n;
    *out = n;
    return 0;
}

/* The first data line after a PTS count line or a line of names, into t->pend. */
static int first_point_line(rs_reader *r, text *t, const char **s, double *v, int *k, const char **bad)
{
    for (;;) {
        int rc = next_data_line(r, t, s);
        if (rc < 0) return rc;
        if (rc == 0) return t->pts ? pts_section_end(r, t) : rs__reader_fail(r, RS_EFORMAT, "no points");
        *k = parse_numbers(*s, v, COLS_MAX, bad);
        if (!(t->pts && is_count_line(v, *k, *bad))) return 1;
        RS_TRY(pts_section_end(r, t));   /* an empty section */
        t->pts_count = (uint64_t)v[0], t->pts_line = t->line, t->pts_seen = 0;
    }
}

/* Read up to the first point and fix the layout: the caller's columns, a first line of names, a PTS
 * count line, else the count of numbers on the first data line. */
static int xyz_first_line(rs_reader *r, text *t, const char *columns)
{
    const char *s, *bad;
    double v[COLS_MAX];
    if (columns) {
        int rc = layout_from_names(r, t, columns, "--columns");
        if (rc < 0) return rc;
        if (rc == 0) return rs__reader_fail(r, RS_EPARAM, "--columns: names none of x y z");
    }
    int rc = next_data_line(r, t, &s);
    if (rc < 0) return rc;
    if (rc == 0) return rs__reader_fail(r, RS_EFORMAT, "no points (empty or not a point cloud)");
    int k = parse_numbers(s, v, COLS_MAX, &bad);
    if (k == 0 && bad) {               /* a line of names */
        char what[32];
        snprintf(what, sizeof what, "line %llu", line_no(r, t));
        if (!columns) RS_TRY(layout_from_names(r, t, s, what));
        RS_TRY(first_point_line(r, t, &s, v, &k, &bad));
    } else if (is_count_line(v, k, bad)) {
        t->pts = 1, t->pts_count = (uint64_t)v[0], t->pts_line = t->line;
        RS_TRY(first_point_line(r, t, &s, v, &k, &bad));
    }
    if (k < 3 && bad) return bad_number(r, t, bad);
    if (!t->declared) RS_TRY(layout_from_count(r, t, v, k));
    if (k < t->need)
        return rs__reader_fail(r, RS_EFORMAT, "line %llu: expected %d numbers (as the column names say), found %d",
                               line_no(r, t), t->need, k);
    t->cols_line = t->line;
    t->pts_seen++;
    memcpy(t->pend, v, sizeof v);
    t->pending = 1;
    return 0;
}

/* rs__reader_range for XYZ text (not PTS: its sections' counts span the ranges). Every range has read
 * the header and the first point line at open; that line (pending) is the range's that holds its
 * first byte, as is every line after it. A range that begins after it starts at the first line that
 * begins at or after begin. */
static int xyz_range(rs_reader *r, uint64_t begin, uint64_t end, uint64_t *first)
{
    text *t = r->state;
    if (t->pts) return 0;
    uint64_t pend_at = t->line_at, data = rs__in_tell(&r->in);
    t->end = end;
    t->pending = t->pending && begin <= pend_at && pend_at < end;
    if (begin <= pend_at) return *first = 0, 1;   /* the points from the first on: nothing to skip */
    if (rs__in_seek(&r->in, begin - 1) < 0)
        return rs__reader_fail(r, RS_EIO, "byte %llu: cannot seek: %s", (unsigned long long)begin, r->in.why);
    int rc = rs__in_need(&r->in, 1);
    if (rc < 0) return rs__reader_fail(r, rc, "byte %llu: %s", (unsigned long long)begin, r->in.why);
    if (rc > 0 && r->in.buf[r->in.pos] != '\n') {   /* inside a line: it is the range before's */
        char *line;
        size_t len;
        rc = rs__in_line(&r->in, &line, &len);
        if (rc < 0) return rs__reader_fail(r, rc, "byte %llu: %s", (unsigned long long)begin, r->in.why);
    } else if (rc > 0) r->in.pos++;
    if (rs__in_tell(&r->in) > data) t->line = 0, t->line_from = rs__in_tell(&r->in);
    *first = UINT64_MAX;
    return 1;
}

static int xyz_open_columns(rs_reader *r, const char *columns)
{
    text *t = calloc(1, sizeof *t);
    if (!t) return rs__reader_fail(r, RS_ENOMEM, "out of memory");
    r->state = t;
    r->free_state = free;
    r->read = xyz_read;
    r->range = xyz_range;
    r->format = "xyz";
    t->end = UINT64_MAX;
    RS_TRY(xyz_first_line(r, t, columns));
    r->has_normals = t->at[COL_NX] >= 0;
    return 0;
}

int rs__xyz_open(rs_reader *r)
{
    return xyz_open_columns(r, r->columns);
}

int rs_reader_open_columns(rs_ctx *ctx, rs_reader **out, const char *path, const char *columns)
{
    rs_reader *r = NULL;
    RS_TRY(rs__reader_open(ctx, &r, path, columns));
    if (columns && strcmp(r->format, "xyz") != 0) {
        int rc = rs__reader_fail(r, RS_EPARAM, "--columns given, but the input is %s, not text", r->format);
        rs_reader_free(r);
        return rc;
    }
    *out = r;
    return 0;
}

/* ---- OBJ -------------------------------------------------------------------------------------- */

/* One index token of an f line ("7", "7/2", "7//3", "-1/..") resolved to 0-based; advances *s. */
static int face_index(rs_reader *r, const text *t, const char **s, uint32_t *out)
{
    const char *q = *s;
    int neg = *q == '-';
    if (neg) q++;
    uint64_t v = 0;
    if (*q < '0' || *q > '9') return bad_number(r, t, *s);
    for (; *q >= '0' && *q <= '9'; q++)
        if ((v = v * 10 + (uint64_t)(*q - '0')) > UINT32_MAX) break;
    if (v == 0 || v > UINT32_MAX || (neg && v > t->points))
        return rs__reader_fail(r, RS_EFORMAT, "line %llu: vertex index %s%llu out of range",
                               line_no(r, t), neg ? "-" : "", (unsigned long long)v);
    while (*q && *q != ' ' && *q != '\t') q++;
    *out = (uint32_t)(neg ? t->points - v : v - 1);
    *s = q;
    return 0;
}

/* An f line (after "f"): fan-triangulate into the mesh sink. */
static int obj_face(rs_reader *r, const text *t, const char *s)
{
    uint32_t first = 0, prev = 0;
    size_t k = 0;
    for (s = skip_seps(s); *s; s = skip_seps(s), k++) {
        uint32_t i = 0;
        RS_TRY(face_index(r, t, &s, &i));
        if (k == 0) first = i;
        if (k >= 2 && rs__sink_tri(r->mesh, first, prev, i) < 0)
            return rs__reader_fail(r, RS_ENOMEM, "out of memory");
        prev = i;
    }
    if (k < 3) return rs__reader_fail(r, RS_EFORMAT, "line %llu: face with fewer than 3 vertices",
                                      line_no(r, t));
    return 0;
}

static int obj_read(rs_reader *r, double *xyz, float *nrm, unsigned char *attr, size_t cap, size_t *out)
{
    (void)nrm, (void)attr;
    text *t = r->state;
    size_t n = 0;
    while (n < cap) {
        const char *s, *bad;
        int rc = next_data_line(r, t, &s);
        if (rc < 0) return rc;
        if (rc == 0) break;
        if (s[0] == 'f' && (s[1] == ' ' || s[1] == '\t') && r->mesh) RS_TRY(obj_face(r, t, s + 1));
        if (s[0] != 'v' || (s[1] != ' ' && s[1] != '\t')) continue;
        int k = parse_numbers(s + 1, xyz + 3 * n, 3, &bad);
        if (k < 3 && bad) return bad_number(r, t, bad);
        if (k < 3) return rs__reader_fail(r, RS_EFORMAT, "line %llu: expected 3 numbers after 'v'",
                                          line_no(r, t));
        n++;
        t->points++;
    }
    if (n == 0 && t->points == 0) return rs__reader_fail(r, RS_EFORMAT, "no 'v' lines");
    *out = n;
    return 0;
}

int rs__obj_open(rs_reader *r)
{
    text *t = calloc(1, sizeof *t);
    if (!t) return rs__reader_fail(r, RS_ENOMEM, "out of memory");
    r->state = t;
    r->free_state = free;
    r->read = obj_read;
    r->format = "obj";
    t->end = UINT64_MAX;
    return 0;
}
