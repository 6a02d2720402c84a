/* resplat-baseline.c - the comparison simplifiers on the command line.
 *
 * `resplat-baseline METHOD --target N IN -o OUT`: METHOD is incremental (uniform incremental
 * clustering), hierarchical (splits by size and surface variation) or voxel (grid centroids), the
 * clustering methods of Pauly, Gross, Kobbelt 2002, or fps (farthest-point sampling) or random (a
 * seeded uniform subset), which keep input points. Loads IN whole, runs rs_baseline_run and writes
 * the points with their normals through rs_writer as a point cloud. One summary line on stderr. */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "resplat_tools.h"

static void usage(FILE *f)
{
    fprintf(f,
            "usage: resplat-baseline METHOD (--target N | --fraction F) [options] IN|- [-o OUT|-]\n"
            "  METHOD          incremental | hierarchical | voxel (Pauly, Gross, Kobbelt 2002),\n"
            "                  fps (farthest-point sampling) | random (uniform subset)\n"
            "  --target N      output point count (met within 1%% where the method allows;\n"
            "                  exactly by fps and random)\n"
            "  --fraction F    output count as a fraction of the input count, 0 < F <= 1\n"
            "  --seed N        random: seed of the subset (1)\n"
            "  -o OUT          output point cloud with normals (default: IN.METHOD.ply)\n"
            "  --format F      ply (binary LE, default) | ply-ascii | ply-be | xyz\n"
            "  -q              no summary line\n"
            "  -h              this help\n");
}

static double now_seconds(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* Write the result's points; 0 or 1. */
static int write_points(rs_ctx *ctx, const char *path, rs_format fmt, const rs_baseline_result *r)
{
    rs_writer *w = NULL;
    int rc = rs_writer_open(ctx, &w, path, fmt, RS_CONTENT_POINTS, r->count, NULL);
    if (rc == 0 && (rc = rs_writer_points(w, r->xyz, r->normals, r->count)) < 0) rs_writer_free(w);
    else if (rc == 0) rc = rs_writer_finish(w);
    if (rc < 0) fprintf(stderr, "resplat-baseline: %s\n", rs_ctx_last_error(ctx));
    return rc < 0;
}

static int parse_format(const char *s, rs_format *out)
{
    static const char *names[] = {"ply", "ply-ascii", "ply-be", "xyz"};
    static const rs_format fmts[] = {RS_FMT_PLY_BIN, RS_FMT_PLY_ASCII, RS_FMT_PLY_BE, RS_FMT_XYZ};
    for (size_t i = 0; s && i < 4; i++)
        if (!strcmp(s, names[i])) {
            *out = fmts[i];
            return 0;
        }
    return -1;
}

typedef struct cli {
    rs_baseline_method method;
    rs_baseline_opts opts;
    const char *in, *out;
    double target, fraction;
    rs_format fmt;
    int quiet;
} cli;

/* Parse argv into c; exits on bad usage or -h. */
/* 1 if s is not NULL and spelled with decimal characters only (strtod alone also takes spaces, hex,
 * "inf" and "nan"); strtod then checks the syntax. */
static int decimal(const char *s)
{
    return s && s[0] && s[strspn(s, "0123456789.eE+-")] == '\0';
}

static void parse_args(int argc, char **argv, cli *c)
{
    int have_method = 0, done = 0;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        char *end = NULL;
        if (done || a[0] != '-' || a[1] == '\0') {
            if (!have_method) {
                if (rs_baseline_from_name(a, &c->method) < 0) {
                    fprintf(stderr, "resplat-baseline: unknown method %s (incremental, hierarchical, voxel, fps, "
                                    "random)\n", a);
                    exit(1);
                }
                have_method = 1;
            } else if (!c->in) c->in = a;
            else {
                fprintf(stderr, "resplat-baseline: too many arguments\n");
                exit(1);
            }
            continue;
        }
        if (!strcmp(a, "--")) done = 1;
        else if (!strcmp(a, "-h") || !strcmp(a, "--help")) usage(stdout), exit(0);
        else if (!strcmp(a, "-q")) c->quiet = 1;
        else if (!strcmp(a, "-o") && v) c->out = v, i++;
        else if (!strcmp(a, "--format") && parse_format(v, &c->fmt) == 0) i++;
        else if (!strcmp(a, "--target") && decimal(v) && (c->target = strtod(v, &end), *end == '\0') && c->target >= 1 &&
                 c->target == floor(c->target))
            i++;
        else if (!strcmp(a, "--seed") && v && v[0] >= '0' && v[0] <= '9' &&
                 (errno = 0, c->opts.seed = strtoull(v, &end, 10), *end == '\0' && errno == 0))
            i++;
        else if (!strcmp(a, "--fraction") && decimal(v) && (c->fraction = strtod(v, &end), *end == '\0') && c->fraction > 0 &&
                 c->fraction <= 1)
            i++;
        else {
            fprintf(stderr, "resplat-baseline: bad option or value: %s%s%s (try -h)\n", a, v ? " " : "", v ? v : "");
            exit(1);
        }
    }
    if (!have_method || !c->in || (c->target > 0) == (c->fraction > 0)) {
        usage(stderr);
        exit(1);
    }
}

/* What the result's parameter is, for the summary line. */
static const char *parameter_name(rs_baseline_method m)
{
    switch (m) {
    case RS_BASELINE_INCREMENTAL: return "radius";
    case RS_BASELINE_HIERARCHICAL: return "variation";
    case RS_BASELINE_VOXEL: return "cell";
    case RS_BASELINE_FPS: return "covering radius";
    case RS_BASELINE_RANDOM: return "seed";
    }
    return "parameter";
}

int main(int argc, char **argv)
{
    cli c = {RS_BASELINE_INCREMENTAL, rs_baseline_opts_default(), NULL, NULL, 0, 0, RS_FMT_PLY_BIN, 0};
    parse_args(argc, argv, &c);
    char out_default[4096];
    if (!c.out) {
        snprintf(out_default, sizeof out_default, "%s.%s.ply", c.in, rs_baseline_name(c.method));
        c.out = out_default;
    }
    rs_ctx *ctx;
    if (rs_ctx_create(&ctx) < 0) {
        fprintf(stderr, "resplat-baseline: out of memory\n");
        return 1;
    }
    rs_cloud cloud;
    if (rs_cloud_load(ctx, c.in, &cloud) < 0) {
        fprintf(stderr, "resplat-baseline: %s\n", rs_ctx_last_error(ctx));
        rs_ctx_free(ctx);
        return 1;
    }
    size_t n = cloud.count;
    double t0 = now_seconds();
    size_t target = c.target > 0 ? (size_t)c.target : (size_t)llround(c.fraction * (double)n);
    if (target < 1) target = 1;
    rs_points in = {cloud.xyz, cloud.normals, n};
    rs_baseline_result r;
    int rc = rs_baseline_run(ctx, c.method, &in, target, &c.opts, &r);
    double secs = now_seconds() - t0;
    rs_cloud_free(&cloud);
    if (rc < 0) {
        fprintf(stderr, "resplat-baseline: %s: %s\n", c.in, rs_ctx_last_error(ctx));
        rs_ctx_free(ctx);
        return 1;
    }
    int bad = write_points(ctx, c.out, c.fmt, &r);
    if (!bad && !c.quiet)
        fprintf(stderr, "resplat-baseline: %s: %zu points in, %zu points out (%.2f%%), %.3f s, %s %.6g (%u runs)\n",
                rs_baseline_name(c.method), n, r.count, 100.0 * (double)r.count / (double)n, secs,
                parameter_name(c.method), r.parameter, r.searches);
    rs_baseline_result_free(&r);
    rs_ctx_free(ctx);
    return bad;
}
