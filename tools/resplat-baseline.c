/* resplat-baseline.c - the comparison simplifiers on the command line.
 *
 * `resplat-baseline METHOD --target N IN -o OUT`: METHOD is incremental (uniform incremental
 * clustering), hierarchical (splits by size and surface variation) or voxel (grid centroids), the
 * clustering methods of Pauly, Gross, Kobbelt 2002, or fps (farthest-point sampling) or random (a
 * seeded uniform subset), which keep input points. Loads IN whole, runs the method and writes the
 * points with their normals through rs_writer as a point cloud. One summary line on stderr. */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "resplat.h"

#define CHUNK 262144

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

/* Read every point of path into *xyz / *nrm (normals NULL if the input has none). 0 or 1. */
static int load_all(const char *path, double **out_xyz, float **out_nrm, size_t *out_n)
{
    char err[512] = "";
    rs_reader *r = NULL;
    if (rs_reader_open(&r, path, err, sizeof err) < 0) {
        fprintf(stderr, "resplat-baseline: %s\n", err[0] ? err : path);
        return 1;
    }
    double *xyz = NULL;
    float *nrm = NULL;
    size_t n = 0, cap = 0, got = 0;
    int rc = 0;
    do {
        if (cap - n < CHUNK) {
            cap = cap ? 2 * cap : CHUNK;
            double *x = realloc(xyz, 3 * cap * sizeof *x);
            if (x) xyz = x;
            float *m = realloc(nrm, 3 * cap * sizeof *m);
            if (m) nrm = m;
            if (!x || !m) rc = RS_ENOMEM;
        }
        if (rc == 0) rc = rs_reader_read(r, xyz + 3 * n, nrm + 3 * n, CHUNK, &got);
        if (rc == 0) n += got;
    } while (rc == 0 && got > 0);
    if (rc < 0) fprintf(stderr, "resplat-baseline: %s: %s\n", path, rc == RS_ENOMEM ? "out of memory" : rs_reader_error(r));
    if (rc == 0 && !rs_reader_has_normals(r)) {
        free(nrm);
        nrm = NULL;
    }
    rs_reader_close(r);
    if (rc < 0) {
        free(xyz);
        free(nrm);
        return 1;
    }
    *out_xyz = xyz;
    *out_nrm = nrm;
    *out_n = n;
    return 0;
}

/* Write the result's points; 0 or 1. */
static int write_points(const char *path, rs_format fmt, const rs_baseline_result *r)
{
    char err[512] = "";
    rs_writer *w = NULL;
    if (rs_writer_open(&w, path, fmt, RS_CONTENT_POINTS, r->count, NULL, err, sizeof err) < 0) {
        fprintf(stderr, "resplat-baseline: %s\n", err[0] ? err : path);
        return 1;
    }
    if (rs_writer_points(w, r->xyz, r->normals, r->count) < 0) {
        fprintf(stderr, "resplat-baseline: %s\n", rs_writer_error(w));
        rs_writer_abort(w);
        return 1;
    }
    if (rs_writer_finish(w, err, sizeof err) < 0) {
        fprintf(stderr, "resplat-baseline: %s\n", err);
        return 1;
    }
    return 0;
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

/* Methods beyond rs_baseline_method: the subset samplers. */
enum { SUBSET_NONE = 0, SUBSET_FPS, SUBSET_RANDOM };

typedef struct cli {
    rs_baseline_method method;
    int subset;               /* SUBSET_*: fps or random instead of method */
    unsigned long long seed;
    const char *in, *out;
    double target, fraction;
    rs_format fmt;
    int quiet;
} cli;

/* Parse argv into c; exits on bad usage or -h. */
static void parse_args(int argc, char **argv, cli *c)
{
    int have_method = 0, done = 0;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        char *end = NULL;
        if (done || a[0] != '-' || a[1] == '\0') {
            if (!have_method) {
                if (!strcmp(a, "fps") || !strcmp(a, "random")) c->subset = a[0] == 'f' ? SUBSET_FPS : SUBSET_RANDOM;
                else if (rs_baseline_from_name(a, &c->method) < 0) {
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
        else if (!strcmp(a, "--target") && v && (c->target = strtod(v, &end), *end == '\0') && c->target >= 1 &&
                 c->target == floor(c->target))
            i++;
        else if (!strcmp(a, "--seed") && v && (c->seed = strtoull(v, &end, 10), *end == '\0' && v[0] != '-'))
            i++;
        else if (!strcmp(a, "--fraction") && v && (c->fraction = strtod(v, &end), *end == '\0') && c->fraction > 0 &&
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

static const char *method_name(const cli *c)
{
    return c->subset == SUBSET_FPS ? "fps" : c->subset == SUBSET_RANDOM ? "random" : rs_baseline_name(c->method);
}

/* What the result's parameter is, for the summary line. */
static const char *parameter_name(const cli *c)
{
    if (c->subset) return c->subset == SUBSET_FPS ? "covering radius" : "seed";
    return c->method == RS_BASELINE_INCREMENTAL ? "radius" : c->method == RS_BASELINE_VOXEL ? "cell" : "variation";
}

int main(int argc, char **argv)
{
    cli c = {RS_BASELINE_INCREMENTAL, SUBSET_NONE, 1, NULL, NULL, 0, 0, RS_FMT_PLY_BIN, 0};
    parse_args(argc, argv, &c);
    char out_default[4096];
    if (!c.out) {
        snprintf(out_default, sizeof out_default, "%s.%s.ply", c.in, method_name(&c));
        c.out = out_default;
    }
    double *xyz;
    float *nrm;
    size_t n;
    if (load_all(c.in, &xyz, &nrm, &n)) return 1;
    double t0 = now_seconds();
    size_t target = c.target > 0 ? (size_t)c.target : (size_t)llround(c.fraction * (double)n);
    if (target < 1) target = 1;
    rs_points in = {xyz, nrm, n};
    rs_baseline_result r;
    char err[256] = "";
    int rc = c.subset == SUBSET_FPS      ? rs_baseline_fps(&in, target, &r, err, sizeof err)
             : c.subset == SUBSET_RANDOM ? rs_baseline_random(&in, target, c.seed, &r, err, sizeof err)
                                         : rs_baseline_run(c.method, &in, target, &r, err, sizeof err);
    double secs = now_seconds() - t0;
    free(xyz);
    free(nrm);
    if (rc < 0) {
        fprintf(stderr, "resplat-baseline: %s: %s\n", c.in, err);
        return 1;
    }
    int bad = write_points(c.out, c.fmt, &r);
    if (!bad && !c.quiet)
        fprintf(stderr, "resplat-baseline: %s: %zu points in, %zu points out (%.2f%%), %.3f s, %s %.6g (%u runs)\n",
                method_name(&c), n, r.count, 100.0 * (double)r.count / (double)n, secs, parameter_name(&c),
                r.parameter, r.searches);
    rs_baseline_result_free(&r);
    return bad;
}
