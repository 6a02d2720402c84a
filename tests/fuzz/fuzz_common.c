/* fuzz_common.c - what every reader target does (fuzz.h): the input through rs_reader_open_memory and
 * rs_reader_read_attrs to its end (attribute rows included), each promise of resplat.h about what comes
 * out checked. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fuzz/fuzz.h"
#include "io/io.h"

#define BATCH 64

void rs_fuzz_fail(const char *file, int line, const char *what)
{
    fprintf(stderr, "fuzz: %s:%d: %s\n", file, line, what);
    abort();
}

/* Read r to its end, with its attribute rows when it has any (rs_reader_read_attrs: the decoders
 * of PLY properties, LAS fields and extra bytes and text columns run, and every value is read back
 * through rs_attr_get); the first failure's status, or 0. */
static int drain(rs_reader *r, const rs_fuzz_opts *opts)
{
    double xyz[3 * BATCH];
    float nrm[3 * BATCH];
    unsigned char rows[BATCH * RS_ATTR_MAX * sizeof(double)];   /* the widest rows a schema can have */
    const rs_attr_schema *s = rs_reader_attributes(r);
    RS_FUZZ_CHECK(s->count <= RS_ATTR_MAX && s->stride <= RS_ATTR_MAX * sizeof(double), "a schema beyond its bounds");
    void *attrs = s->count ? rows : NULL;
    int with_normals = rs_reader_has_normals(r);
    for (;;) {
        size_t n = (size_t)-1;
        int rc = rs_reader_read_attrs(r, xyz, nrm, attrs, BATCH, &n);
        if (rc < 0) {
            size_t m;
            RS_FUZZ_CHECK(rs_reader_read_attrs(r, xyz, nrm, attrs, BATCH, &m) == rc, "a read failure is not sticky");
            return rc;
        }
        volatile double sink = 0;
        for (size_t i = 0; attrs && i < n && i < BATCH; i++)
            for (unsigned a = 0; a < s->count; a++) sink += rs_attr_get(s, rows + i * s->stride, a);
        (void)sink;
        RS_FUZZ_CHECK(n <= BATCH, "more points than asked for");
        if (n == 0) break;
        for (size_t i = 0; i < 3 * n; i++) {
            RS_FUZZ_CHECK(isfinite(xyz[i]), "a coordinate is not finite");
            RS_FUZZ_CHECK(isfinite(nrm[i]), "a normal is not finite");
            RS_FUZZ_CHECK(with_normals || nrm[i] == 0, "normals without has_normals are not zero");
        }
        if (opts->max_points && r->delivered >= opts->max_points) return 0;   /* no end to check */
    }
    uint64_t hint = rs_reader_count_hint(r);
    if (opts->exact_count && hint)
        RS_FUZZ_CHECK(r->delivered == hint, "a complete read delivered another count than the header's");
    return 0;
}

int rs_fuzz_reader(const uint8_t *data, size_t size, const rs_fuzz_opts *opts)
{
    rs_ctx *ctx;
    if (rs_ctx_create(&ctx) < 0) return RS_ENOMEM;
    rs_reader *r = NULL;
    int rc = rs_reader_open_memory(ctx, data, size, "fuzz", &r);
    rs__mesh_sink sink = {0};
    if (rc == 0) {
        const char *format = rs_reader_format(r);
        RS_FUZZ_CHECK(format[0] != '\0', "an open reader has no format name");
        if (opts->format && strncmp(format, opts->format, strlen(opts->format)) != 0) {
            rs_reader_free(r);
            rs_ctx_free(ctx);
            return RS_FUZZ_OTHER;
        }
        if (opts->mesh) r->mesh = &sink;   /* as rs_mesh_load: the face and strip decoders run too */
        rc = drain(r, opts);
        for (size_t i = 0; i < rs_reader_warning_count(r); i++)
            RS_FUZZ_CHECK(strncmp(rs_reader_warning(r, i), "fuzz: ", 6) == 0 || i >= 100,
                          "a warning does not name the input");
    }
    if (rc < 0) {
        const char *msg = rs_ctx_last_error(ctx);
        RS_FUZZ_CHECK(msg[0] != '\0', "a failure without a message");
        RS_FUZZ_CHECK(strncmp(msg, "fuzz: ", 6) == 0, "a message does not name the input");
    }
    free(sink.tri);
    rs_reader_free(r);
    rs_ctx_free(ctx);
    return rc;
}
