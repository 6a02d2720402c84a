/* resplat-eval.c - the paper's section 5.3 error of a simplified cloud against its original.
 *
 * `resplat-eval [options] ORIGINAL SIMPLIFIED`: the simplified set (splat PLY or any point cloud the
 * readers know) is loaded whole; the original is streamed in chunks, so it may exceed RAM. Prints
 * Delta_max, Delta_avg, raw and normalised by the original's bounding-box diagonal, and the counts. */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "resplat_tools.h"

#define CHUNK 262144   /* original points per read: large enough to keep the workers busy */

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

/* Stream the original through the evaluator into st, writing per-point distances to pp if not NULL.
 * 0 or 1 after printing a message. */
static int stream_original(rs_ctx *ctx, const rs_eval *e, const char *path, rs_eval_stats *st, FILE *pp)
{
    rs_reader *r = NULL;
    if (rs_reader_open(ctx, &r, path) < 0) {
        fprintf(stderr, "resplat-eval: %s\n", rs_ctx_last_error(ctx));
        return 1;
    }
    double *xyz = malloc(3 * CHUNK * sizeof *xyz), *d = malloc(CHUNK * sizeof *d);
    int rc = xyz && d ? 0 : RS_ENOMEM, eval_failed = 0;
    while (rc == 0) {
        size_t got = 0;
        if ((rc = rs_reader_read(r, xyz, NULL, CHUNK, &got)) < 0 || got == 0) break;
        if ((rc = rs_eval_distances(e, xyz, got, d)) < 0) {
            eval_failed = 1;
            break;
        }
        rs_eval_stats_add(st, xyz, d, got);
        for (size_t i = 0; pp && i < got; i++) fprintf(pp, "%.9g\n", d[i]);
    }
    /* Reader messages name the file; the evaluator's and a failed allocation here get it in front. */
    if (rc < 0 && (!xyz || !d)) fprintf(stderr, "resplat-eval: %s: out of memory\n", path);
    else if (rc < 0 && eval_failed) fprintf(stderr, "resplat-eval: %s: %s\n", path, rs_ctx_last_error(ctx));
    else if (rc < 0) fprintf(stderr, "resplat-eval: %s\n", rs_ctx_last_error(ctx));
    free(d);
    free(xyz);
    rs_reader_free(r);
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
    rs_ctx *ctx;
    if (rs_ctx_create(&ctx) < 0) {
        fprintf(stderr, "resplat-eval: out of memory\n");
        return 1;
    }
    rs_cloud s;
    if (rs_cloud_load(ctx, pos[1], &s) < 0) {
        fprintf(stderr, "resplat-eval: %s\n", rs_ctx_last_error(ctx));
        rs_ctx_free(ctx);
        return 1;
    }
    rs_points sp = {s.xyz, s.normals, s.count};
    rs_eval *e = NULL;
    if (rs_eval_create(ctx, &e, &sp, &o) < 0) {
        fprintf(stderr, "resplat-eval: %s: %s\n", pos[1], rs_ctx_last_error(ctx));
        rs_cloud_free(&s);
        rs_ctx_free(ctx);
        return 1;
    }
    FILE *pp = NULL;
    if (per_point && !(pp = fopen(per_point, "w"))) fprintf(stderr, "resplat-eval: %s: %s\n", per_point, strerror(errno));
    rs_eval_stats st;
    memset(&st, 0, sizeof st);
    int bad = (per_point && !pp) || stream_original(ctx, e, pos[0], &st, pp);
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
    rs_cloud_free(&s);
    rs_ctx_free(ctx);
    return bad;
}
