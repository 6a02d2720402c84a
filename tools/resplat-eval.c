/* resplat-eval.c - the paper's section 5.3 error of a simplified cloud against its original.
 *
 * `resplat-eval [options] ORIGINAL SIMPLIFIED`: the simplified set (splat PLY or any point cloud the
 * readers know) is loaded whole; the original is streamed in chunks, so it may exceed RAM. Prints
 * Delta_max, Delta_avg, raw and normalised by the original's bounding-box diagonal, and the counts. */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "resplat.h"

#define CHUNK 262144   /* original points per read: large enough to keep the workers busy */

typedef struct cloud {
    double *xyz;
    float *nrm;
    size_t count, cap;
    int has_normals;
} cloud;

static void usage(FILE *f)
{
    fprintf(f,
            "usage: resplat-eval [options] ORIGINAL SIMPLIFIED\n"
            "  Error of SIMPLIFIED against ORIGINAL (paper section 5.3): for every original point q,\n"
            "  d(q, S') = distance to its MLS projection onto the simplified set.\n"
            "  --per-point FILE  write d(q, S') of every original point, one a line, in input order\n"
            "  -k N              simplified points weighted per projection (10)\n"
            "  --bandwidth-k N   bandwidth = distance to the N-th neighbour in S' (2)\n"
            "  -j N              worker threads (1)\n"
            "  -q                print nothing but errors\n"
            "  -h                this help\n"
            "Output (stdout): lines `name value`: original_points, simplified_points, diagonal,\n"
            "delta_max, delta_avg, delta_max_norm, delta_avg_norm (norm = divided by the diagonal).\n");
}

/* Parse an unsigned option value in [lo, hi]; exits with a message naming the flag. */
static unsigned parse_uint(const char *flag, const char *s, unsigned lo, unsigned hi)
{
    char *end;
    errno = 0;
    unsigned long v = s ? strtoul(s, &end, 10) : 0;
    if (!s || errno || *end || end == s || v < lo || v > hi) {
        fprintf(stderr, "resplat-eval: %s needs an integer in [%u, %u]\n", flag, lo, hi);
        exit(1);
    }
    return (unsigned)v;
}

/* Append up to CHUNK points from r to c, growing its arrays. Returns 0, 1 at end, or <0. */
static int cloud_read_more(cloud *c, rs_reader *r)
{
    if (c->cap - c->count < CHUNK) {
        size_t cap = c->cap ? 2 * c->cap : CHUNK;
        double *x = realloc(c->xyz, 3 * cap * sizeof *x);
        if (x) c->xyz = x;
        float *n = realloc(c->nrm, 3 * cap * sizeof *n);
        if (n) c->nrm = n;
        if (!x || !n) return RS_ENOMEM;
        c->cap = cap;
    }
    size_t got = 0;
    int rc = rs_reader_read(r, c->xyz + 3 * c->count, c->nrm + 3 * c->count, CHUNK, &got);
    if (rc < 0) return rc;
    c->count += got;
    return got == 0;
}

/* Load a whole cloud (the simplified set). 0 or 1 after printing a message. */
static int cloud_load(cloud *c, const char *path)
{
    char err[512] = "";
    rs_reader *r = NULL;
    memset(c, 0, sizeof *c);
    if (rs_reader_open(&r, path, err, sizeof err) < 0) {
        fprintf(stderr, "resplat-eval: %s\n", err[0] ? err : path);
        return 1;
    }
    c->has_normals = rs_reader_has_normals(r);
    int rc;
    while ((rc = cloud_read_more(c, r)) == 0) {
    }
    if (rc < 0) fprintf(stderr, "resplat-eval: %s: %s\n", path, rc == RS_ENOMEM ? "out of memory" : rs_reader_error(r));
    rs_reader_close(r);
    return rc < 0;
}

/* Stream the original through the evaluator into st, writing per-point distances to pp if not NULL. */
static int stream_original(const rs_eval *e, const char *path, rs_eval_stats *st, FILE *pp)
{
    char err[512] = "";
    rs_reader *r = NULL;
    if (rs_reader_open(&r, path, err, sizeof err) < 0) {
        fprintf(stderr, "resplat-eval: %s\n", err[0] ? err : path);
        return 1;
    }
    double *xyz = malloc(3 * CHUNK * sizeof *xyz), *d = malloc(CHUNK * sizeof *d);
    int rc = xyz && d ? 0 : RS_ENOMEM;
    size_t got = 0;
    while (rc == 0 && (rc = rs_reader_read(r, xyz, NULL, CHUNK, &got)) == 0 && got > 0) {
        if ((rc = rs_eval_distances(e, xyz, got, d)) < 0) break;
        rs_eval_stats_add(st, xyz, d, got);
        for (size_t i = 0; pp && i < got; i++) fprintf(pp, "%.9g\n", d[i]);
    }
    if (rc < 0) fprintf(stderr, "resplat-eval: %s: %s\n", path, rc == RS_EFORMAT || rc == RS_EIO || rc == RS_ETRUNCATED ? rs_reader_error(r) : rs_strerror(rc));
    free(d);
    free(xyz);
    rs_reader_close(r);
    return rc < 0;
}

int main(int argc, char **argv)
{
    rs_eval_opts o = rs_eval_opts_default();
    const char *pos[2] = {NULL, NULL}, *per_point = NULL;
    int npos = 0, quiet = 0, opts_done = 0;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        if (opts_done || a[0] != '-' || a[1] == '\0') {
            if (npos == 2) {
                fprintf(stderr, "resplat-eval: too many arguments\n");
                return 1;
            }
            pos[npos++] = a;
        } else if (!strcmp(a, "--")) opts_done = 1;
        else if (!strcmp(a, "-h") || !strcmp(a, "--help")) {
            usage(stdout);
            return 0;
        } else if (!strcmp(a, "-q")) quiet = 1;
        else if (!strcmp(a, "-k")) o.k = parse_uint("-k", i + 1 < argc ? argv[++i] : NULL, 3, 64);
        else if (!strcmp(a, "--bandwidth-k")) o.k_bandwidth = parse_uint("--bandwidth-k", i + 1 < argc ? argv[++i] : NULL, 1, 64);
        else if (!strcmp(a, "-j")) o.threads = parse_uint("-j", i + 1 < argc ? argv[++i] : NULL, 1, 256);
        else if (!strcmp(a, "--per-point") && i + 1 < argc) per_point = argv[++i];
        else {
            fprintf(stderr, "resplat-eval: unknown option %s (try -h)\n", a);
            return 1;
        }
    }
    if (npos != 2) {
        usage(stderr);
        return 1;
    }
    cloud s;
    if (cloud_load(&s, pos[1])) return 1;
    rs_points sp = {s.xyz, s.has_normals ? s.nrm : NULL, s.count};
    rs_eval *e = NULL;
    char err[256] = "";
    if (rs_eval_create(&e, &sp, &o, err, sizeof err) < 0) {
        fprintf(stderr, "resplat-eval: %s: %s\n", pos[1], err);
        free(s.xyz);
        free(s.nrm);
        return 1;
    }
    FILE *pp = NULL;
    if (per_point && !(pp = fopen(per_point, "w"))) fprintf(stderr, "resplat-eval: %s: %s\n", per_point, strerror(errno));
    rs_eval_stats st;
    memset(&st, 0, sizeof st);
    int bad = (per_point && !pp) || stream_original(e, pos[0], &st, pp);
    if (pp && fclose(pp) != 0 && !bad) {
        fprintf(stderr, "resplat-eval: %s: write failed\n", per_point);
        bad = 1;
    }
    rs_eval_summary r = rs_eval_stats_summary(&st);
    if (!bad && r.count == 0) {
        fprintf(stderr, "resplat-eval: %s: no points\n", pos[0]);
        bad = 1;
    }
    if (!bad && !quiet)
        printf("original_points %llu\nsimplified_points %zu\ndiagonal %.9g\ndelta_max %.6g\ndelta_avg %.6g\n"
               "delta_max_norm %.6g\ndelta_avg_norm %.6g\n",
               (unsigned long long)r.count, s.count, r.diagonal, r.delta_max, r.delta_avg, r.delta_max_norm,
               r.delta_avg_norm);
    rs_eval_free(e);
    free(s.xyz);
    free(s.nrm);
    return bad;
}
