/* mesh.c - whole-file loads on top of the streaming reader: rs_cloud_load (points and normals) and
 * rs_mesh_load (vertices plus the triangles of PLY `face` / `tristrips` elements or OBJ `f` lines,
 * which the format modules push into a rs__mesh_sink while the reader runs through the file). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "io/io.h"
#include "resplat_tools.h"

#define BATCH 65536
#define PRESIZE_CAP ((uint64_t)1 << 20) /* trust a header's count this far before reading */

typedef struct loaded {
    double *xyz;
    float *nrm;
    size_t count, cap;
} loaded;

/* Read every point of r into l (normals too if with_normals). */
static int load_all(rs_reader *r, loaded *l, int with_normals)
{
    uint64_t hint = rs_reader_count_hint(r);
    size_t want = (size_t)RS_MIN(hint, PRESIZE_CAP);
    l->cap = RS_MAX(want, (size_t)BATCH);
    l->xyz = rs__malloc_array(3 * l->cap, sizeof *l->xyz);
    l->nrm = with_normals ? rs__malloc_array(3 * l->cap, sizeof *l->nrm) : NULL;
    if (!l->xyz || (with_normals && !l->nrm)) return RS_ENOMEM;
    for (;;) {
        if (l->cap - l->count < BATCH) {
            size_t c3 = 3 * l->cap, n3 = 3 * l->cap;
            RS_TRY(rs__grow((void **)&l->xyz, &c3, 3 * (l->count + BATCH), sizeof *l->xyz));
            if (with_normals) RS_TRY(rs__grow((void **)&l->nrm, &n3, c3, sizeof *l->nrm));
            l->cap = c3 / 3;
        }
        size_t n;
        RS_TRY(rs_reader_read(r, l->xyz + 3 * l->count, with_normals ? l->nrm + 3 * l->count : NULL,
                              BATCH, &n));
        if (n == 0) return 0;
        l->count += n;
    }
}

/* Load r into l; on failure the message is in r's ctx and l is freed. */
static int load_reader(rs_reader *r, loaded *l, int with_normals)
{
    int rc = load_all(r, l, with_normals);
    if (rc < 0) {
        if (r->status == 0) rs__reader_fail(r, rc, "%s", rs_strerror(rc));   /* not the reader's: memory */
        free(l->xyz);
        free(l->nrm);
    }
    return rc;
}

int rs_cloud_load(rs_ctx *ctx, const char *path, rs_cloud *out)
{
    if (!ctx) return RS_EPARAM;
    if (!path || !out) return rs__ctx_fail(ctx, RS_EPARAM, "rs_cloud_load: NULL argument");
    rs_reader *r;
    RS_TRY(rs_reader_open(ctx, &r, path));
    loaded l = {0};
    int rc = load_reader(r, &l, rs_reader_has_normals(r));
    rs_reader_free(r);
    if (rc < 0) return rc;
    out->xyz = l.xyz;
    out->normals = l.nrm;
    out->count = l.count;
    return 0;
}

void rs_cloud_free(rs_cloud *c)
{
    if (!c) return;
    free(c->xyz);
    free(c->normals);
    memset(c, 0, sizeof *c);
}

/* Every triangle index must name a loaded vertex (OBJ may refer forward, so this runs at the end). */
static int check_indices(rs_reader *r, const rs__mesh_sink *s, size_t vertex_count)
{
    for (size_t i = 0; i < 3 * s->count; i++) {
        if (s->tri[i] < vertex_count) continue;
        return rs__reader_fail(r, RS_EFORMAT, "triangle %zu: vertex index %u out of range (%zu vertices)",
                               i / 3, (unsigned)s->tri[i], vertex_count);
    }
    return 0;
}

int rs_mesh_load(rs_ctx *ctx, const char *path, rs_mesh *out)
{
    if (!ctx) return RS_EPARAM;
    if (!path || !out) return rs__ctx_fail(ctx, RS_EPARAM, "rs_mesh_load: NULL argument");
    rs_reader *r;
    RS_TRY(rs_reader_open(ctx, &r, path));
    rs__mesh_sink sink = {0};
    r->mesh = &sink;
    loaded l = {0};
    int rc = load_reader(r, &l, 0);
    if (rc == 0 && l.count > UINT32_MAX) {
        rc = rs__reader_fail(r, RS_ERANGE, "more than 2^32 vertices");
        free(l.xyz);
    }
    if (rc == 0 && (rc = check_indices(r, &sink, l.count)) < 0) free(l.xyz);
    uint32_t *tri = rc == 0 && !sink.tri ? calloc(1, 3 * sizeof *tri) : sink.tri;   /* never NULL */
    if (rc == 0 && !tri) {
        free(l.xyz);
        rc = rs__reader_fail(r, RS_ENOMEM, "out of memory");
    }
    if (rc == 0) {
        out->xyz = l.xyz;
        out->vertex_count = l.count;
        out->tri = tri;
        out->tri_count = sink.count;
    } else {
        free(sink.tri);
    }
    rs_reader_free(r);
    return rc;
}

void rs_mesh_free(rs_mesh *m)
{
    if (!m) return;
    free(m->xyz);
    free(m->tri);
    memset(m, 0, sizeof *m);
}
