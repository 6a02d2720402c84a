/* mesh.c - whole-file loads on top of the streaming reader: rs_cloud_load (points and normals) and
 * rs_mesh_load (vertices plus the triangles of PLY `face` / `tristrips` elements or OBJ `f` lines,
 * which the format modules push into a rs__mesh_sink while the reader runs through the file). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "io/io.h"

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

static void put_err(char *err, size_t err_size, const char *msg)
{
    if (err && err_size) snprintf(err, err_size, "%s", msg);
}

/* Load r into l; on failure the message goes to err and l is freed. */
static int load_reader(rs_reader *r, loaded *l, int with_normals, char *err, size_t err_size)
{
    int rc = load_all(r, l, with_normals);
    if (rc < 0) {
        put_err(err, err_size, rc == RS_ENOMEM && !*rs_reader_error(r) ? "out of memory" : rs_reader_error(r));
        free(l->xyz);
        free(l->nrm);
    }
    return rc;
}

int rs_cloud_load(const char *path, double **out_xyz, float **out_normals, size_t *out_count, char *err,
                  size_t err_size)
{
    if (!path || !out_xyz || !out_count) {
        put_err(err, err_size, "rs_cloud_load: NULL argument");
        return RS_EPARAM;
    }
    rs_reader *r;
    RS_TRY(rs_reader_open(&r, path, err, err_size));
    loaded l = {0};
    int with_normals = out_normals && rs_reader_has_normals(r);
    int rc = load_reader(r, &l, with_normals, err, err_size);
    rs_reader_close(r);
    if (rc < 0) return rc;
    *out_xyz = l.xyz;
    if (out_normals) *out_normals = l.nrm;
    *out_count = l.count;
    return 0;
}

/* Every triangle index must name a loaded vertex (OBJ may refer forward, so this runs at the end). */
static int check_indices(const rs__mesh_sink *s, size_t vertex_count, const char *name, char *err,
                         size_t err_size)
{
    for (size_t i = 0; i < 3 * s->count; i++) {
        if (s->tri[i] < vertex_count) continue;
        if (err && err_size)
            snprintf(err, err_size, "%s: triangle %zu: vertex index %u out of range (%zu vertices)", name,
                     i / 3, (unsigned)s->tri[i], vertex_count);
        return RS_EFORMAT;
    }
    return 0;
}

int rs_mesh_load(const char *path, rs_mesh *out, char *err, size_t err_size)
{
    if (!path || !out) {
        put_err(err, err_size, "rs_mesh_load: NULL argument");
        return RS_EPARAM;
    }
    rs_reader *r;
    RS_TRY(rs_reader_open(&r, path, err, err_size));
    rs__mesh_sink sink = {0};
    r->mesh = &sink;
    loaded l = {0};
    int rc = load_reader(r, &l, 0, err, err_size);
    if (rc == 0 && l.count > UINT32_MAX) {
        rc = rs__reader_fail(r, RS_ERANGE, "more than 2^32 vertices");
        put_err(err, err_size, rs_reader_error(r));
        free(l.xyz);
    }
    if (rc == 0 && (rc = check_indices(&sink, l.count, r->name, err, err_size)) < 0) free(l.xyz);
    rs_reader_close(r);
    if (rc < 0) {
        free(sink.tri);
        return rc;
    }
    out->xyz = l.xyz;
    out->vertex_count = l.count;
    out->tri = sink.tri ? sink.tri : calloc(1, 3 * sizeof *sink.tri);
    out->tri_count = sink.count;
    if (!out->tri) {
        free(out->xyz);
        memset(out, 0, sizeof *out);
        put_err(err, err_size, "out of memory");
        return RS_ENOMEM;
    }
    return 0;
}

void rs_mesh_free(rs_mesh *m)
{
    if (!m) return;
    free(m->xyz);
    free(m->tri);
    memset(m, 0, sizeof *m);
}
