/* io_text.c - text readers. XYZ: "x y z [nx ny nz]" a line, separated by spaces, tabs, commas or
 * semicolons, '#' comments and blank lines skipped, one leading header line of words skipped. The first
 * data line fixes the layout for the whole file: 3-5 numbers -> x y z (the rest ignored), 6 or more ->
 * x y z nx ny nz. OBJ: `v x y z` lines (colours after them ignored; `vn` ignored since they need not
 * pair with `v`), and for rs_mesh_load `f` lines (v, v/vt, v//vn, v/vt/vn; negative indices), fanned. */
#include <stdlib.h>
#include <string.h>

#include "io/io.h"

typedef struct text {
    uint64_t line;             /* number of the last line read */
    uint64_t points;
    uint64_t cols_line;        /* line that fixed the layout */
    int cols;                  /* 3 or 6 */
    int pending;               /* pend holds the first data line, not yet delivered */
    double pend[6];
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

/* Next line that is neither blank nor a comment: 1 (in *s), 0 at end, <0 on error. */
static int next_data_line(rs_reader *r, text *t, const char **s)
{
    for (;;) {
        char *line;
        size_t len;
        int rc = rs__in_line(&r->in, &line, &len);
        if (rc < 0) return rs__reader_fail(r, rc, "line %llu: %s", (unsigned long long)t->line + 1, r->in.why);
        if (rc == 0) return 0;
        t->line++;
        const char *q = line;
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
    return rs__reader_fail(r, RS_EFORMAT, "line %llu: bad number '%.*s'", (unsigned long long)t->line,
                           (int)RS_MIN(n, 40), tok);
}

static void put6(double *xyz, float *nrm, size_t i, const double *v, int cols)
{
    memcpy(xyz + 3 * i, v, 3 * sizeof *v);
    if (nrm && cols == 6)
        for (int k = 0; k < 3; k++) nrm[3 * i + k] = (float)v[3 + k];
}

static int xyz_read(rs_reader *r, double *xyz, float *nrm, size_t cap, size_t *out)
{
    text *t = r->state;
    size_t n = 0;
    if (t->pending && cap > 0) {
        put6(xyz, nrm, n++, t->pend, t->cols);
        t->pending = 0;
    }
    while (n < cap) {
        const char *s, *bad;
        int rc = next_data_line(r, t, &s);
        if (rc < 0) return rc;
        if (rc == 0) break;
        double v[6];
        int k = parse_numbers(s, v, t->cols, &bad);
        if (k < t->cols && bad) return bad_number(r, t, bad);
        if (k < t->cols)
            return rs__reader_fail(r, RS_EFORMAT, "line %llu: expected %d numbers (as on line %llu), found %d",
                                   (unsigned long long)t->line, t->cols,
                                   (unsigned long long)t->cols_line, k);
        put6(xyz, nrm, n++, v, t->cols);
    }
    t->points += n;
    *out = n;
    return 0;
}

/* Find the first data line (skipping one header line of words) and fix the layout from it. */
static int xyz_first_line(rs_reader *r, text *t)
{
    const char *s, *bad;
    double v[6];
    int k = 0;
    for (int tries = 0; tries < 2; tries++) {
        int rc = next_data_line(r, t, &s);
        if (rc < 0) return rc;
        if (rc == 0) return rs__reader_fail(r, RS_EFORMAT, "no points (empty or not a point cloud)");
        k = parse_numbers(s, v, 6, &bad);
        if (k >= 3) break;
        if (k > 0 || tries == 1 || !bad) break;
    }
    if (k < 3 && bad) return bad_number(r, t, bad);
    if (k < 3)
        return rs__reader_fail(r, RS_EFORMAT, "line %llu: expected 3 or 6 numbers, found %d",
                               (unsigned long long)t->line, k);
    t->cols = k >= 6 ? 6 : 3;
    t->cols_line = t->line;
    memcpy(t->pend, v, sizeof v);
    t->pending = 1;
    return 0;
}

int rs__xyz_open(rs_reader *r)
{
    text *t = calloc(1, sizeof *t);
    if (!t) return rs__reader_fail(r, RS_ENOMEM, "out of memory");
    r->state = t;
    r->free_state = free;
    r->read = xyz_read;
    r->format = "xyz";
    RS_TRY(xyz_first_line(r, t));
    r->has_normals = t->cols == 6;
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
                               (unsigned long long)t->line, neg ? "-" : "", (unsigned long long)v);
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
                                      (unsigned long long)t->line);
    return 0;
}

static int obj_read(rs_reader *r, double *xyz, float *nrm, size_t cap, size_t *out)
{
    (void)nrm;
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
                                          (unsigned long long)t->line);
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
    return 0;
}
