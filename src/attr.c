/* attr.c - attribute rows (rs_attr_schema): layout, access, the reduction of a cluster's rows to its
 * splat's row (the mean, or the majority with ties to the lowest value), and the class keys that keep
 * clusters class-pure. Shared by the readers, the writers, rs_resample_attrs and the streaming
 * engine. */
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "internal.h"

double rs_attr_get(const rs_attr_schema *s, const void *row, unsigned i)
{
    const unsigned char *p = (const unsigned char *)row + s->attr[i].offset;
    if (s->attr[i].type == RS_ATTR_F64) {
        double d;
        memcpy(&d, p, sizeof d);
        return d;
    }
    float f;
    memcpy(&f, p, sizeof f);
    return f;
}

float rs__attr_f32(double v)
{
    return v > FLT_MAX ? HUGE_VALF : v < -FLT_MAX ? -HUGE_VALF : (float)v;   /* out of range: UB as a cast */
}

void rs_attr_set(const rs_attr_schema *s, void *row, unsigned i, double v)
{
    unsigned char *p = (unsigned char *)row + s->attr[i].offset;
    if (s->attr[i].type == RS_ATTR_F64) {
        memcpy(p, &v, sizeof v);
        return;
    }
    float f = rs__attr_f32(v);
    memcpy(p, &f, sizeof f);
}

int rs_attr_find(const rs_attr_schema *s, const char *name)
{
    for (unsigned i = 0; s && name && i < s->count; i++)
        if (strcmp(s->attr[i].name, name) == 0) return (int)i;
    return -1;
}

void rs__attr_layout(rs_attr_schema *s)
{
    uint32_t off = 0;
    for (int pass = 0; pass < 2; pass++)   /* doubles first, so every value is aligned to its size */
        for (unsigned i = 0; i < s->count; i++)
            if ((s->attr[i].type == RS_ATTR_F64) == (pass == 0)) {
                s->attr[i].offset = off;
                off += s->attr[i].type == RS_ATTR_F64 ? 8 : 4;
            }
    int wide = 0;
    for (unsigned i = 0; i < s->count; i++) wide |= s->attr[i].type == RS_ATTR_F64;
    s->stride = wide ? (off + 7) / 8 * 8 : off;
}

int rs_attr_add(rs_attr_schema *s, const char *name, rs_attr_kind kind, rs_attr_type type)
{
    if (!s || !name || !*name || s->count >= RS_ATTR_MAX || rs_attr_find(s, name) >= 0 ||
        (unsigned)kind > RS_ATTR_MAJORITY || (unsigned)type > RS_ATTR_F64)
        return RS_EPARAM;
    rs_attr *a = &s->attr[s->count++];
    memset(a, 0, sizeof *a);
    snprintf(a->name, sizeof a->name, "%s", name);
    a->kind = kind, a->type = type;
    rs__attr_layout(s);
    return 0;
}

rs_attr_kind rs__attr_kind_of(const char *name)
{
    static const char *const majority[] = {"classification", "return_number", "number_of_returns", "point_source_id"};
    for (size_t i = 0; i < sizeof majority / sizeof *majority; i++)
        if (strcmp(name, majority[i]) == 0) return RS_ATTR_MAJORITY;
    return RS_ATTR_MEAN;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* The most frequent of v[0..m) (sorted here), the lowest among equally frequent ones. */
static double majority(double *v, size_t m)
{
    qsort(v, m, sizeof *v, cmp_double);
    double best = v[0];
    size_t best_n = 0;
    for (size_t i = 0; i < m;) {
        size_t j = i;
        while (j < m && v[j] == v[i]) j++;
        if (j - i > best_n) best = v[i], best_n = j - i;   /* strictly more: ties keep the lower */
        i = j;
    }
    return best;
}

void rs__attr_reduce(const rs_attr_schema *s, void *out, const unsigned char *const *rows, size_t m, double *scratch)
{
    memset(out, 0, s->stride);
    if (m == 0) return;
    for (unsigned i = 0; i < s->count; i++) {
        for (size_t a = 0; a < m; a++) scratch[a] = rs_attr_get(s, rows[a], i);
        if (s->attr[i].kind == RS_ATTR_MAJORITY) {
            rs_attr_set(s, out, i, majority(scratch, m));
            continue;
        }
        /* about the first value: a GPS time of 4e8 s keeps its microseconds in the sum */
        double base = scratch[0], sum = 0;
        for (size_t a = 0; a < m; a++) sum += scratch[a] - base;
        rs_attr_set(s, out, i, base + sum / (double)m);
    }
}

int rs__attr_class_index(const rs_attr_schema *s)
{
    return rs_attr_find(s, "classification");
}

uint32_t rs__attr_class_key(const rs_attr_schema *s, const void *row, int a)
{
    float f = rs__attr_f32(rs_attr_get(s, row, (unsigned)a));
    if (f != f) return UINT32_MAX;   /* NaN */
    if (f == 0) f = 0;               /* -0 */
    uint32_t b;
    memcpy(&b, &f, sizeof b);
    return b & 0x80000000u ? ~b : b | 0x80000000u;   /* the float order as an unsigned order */
}

int rs__attr_class_keys(const rs_attr_schema *s, const unsigned char *rows, size_t n, uint32_t **out)
{
    int a = rs__attr_class_index(s);
    *out = NULL;
    if (a < 0) return 0;
    uint32_t *k = rs__malloc_array(RS_MAX(n, (size_t)1), sizeof *k);
    if (!k) return RS_ENOMEM;
    for (size_t i = 0; i < n; i++) k[i] = rs__attr_class_key(s, rows + i * s->stride, a);
    *out = k;
    return 0;
}
