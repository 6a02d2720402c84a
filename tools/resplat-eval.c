/* resplat-eval.c - quality measures of a simplified cloud against its original.
 *
 * `resplat-eval [options] ORIGINAL SIMPLIFIED`: the simplified set (resplat's splat PLY or any point
 * cloud the readers know) is loaded whole. Measures: the paper's section 5.3 MLS projection error, the
 * reconstruction measure (plane of the 8 nearest output points), the coverage distance of the input by
 * the splat discs, the output's distance to the input's surface and the curvature contrast (issue 10).
 * The original is streamed in chunks unless a measure needs it whole (surface, contrast). */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <time.h>

#include "resplat_tools.h"

#define CHUNK 262144   /* original points per read: large enough to keep the workers busy */

#define TRY(e)                   \
    do {                         \
        int rc_ = (e);           \
        if (rc_ < 0) return rc_; \
    } while (0)

enum { M_MLS = 1, M_PLANE = 2, M_COVERAGE = 4, M_SURFACE = 8, M_CONTRAST = 16, M_ALL = 31 };

/* The simplified set S': loaded as a cloud, or the centres and normals of splats. */
typedef struct simplified {
    rs_cloud cloud;          /* S' as points (empty for splats) */
    rs_splat *splats;        /* S' as splats (NULL for points) */
    double *splat_xyz;       /* 3 * count: the splats' centres */
    float *splat_nrm;        /* 3 * count: their normals */
    size_t count;
} simplified;

typedef struct measures {
    rs_ctx *ctx;             /* the evaluators' messages */
    unsigned which;          /* M_* */
    rs_eval *mls;            /* evaluator of S' (MLS and plane) */
    rs_coverage *cov;
    rs_surface *surf;
    rs_eval_stats st_mls, st_plane, st_cov;
    double *d;               /* CHUNK scratch */
    FILE *per_point;
} measures;

static void usage(FILE *f)
{
    fprintf(f,
            "usage: resplat-eval [options] ORIGINAL SIMPLIFIED\n"
            "  Quality of SIMPLIFIED (splat PLY from resplat, or points) against ORIGINAL:\n"
            "    mls       d(q, S') = distance of each original point to its MLS projection onto S'\n"
            "              (paper section 5.3): delta_max, delta_avg, and /diagonal (_norm)\n"
            "    plane     distance of each original point to the Gaussian-weighted PCA plane of its 8\n"
            "              nearest points of S': plane_delta_*\n"
            "    coverage  (splats only) distance of each original point to the nearest splat's\n"
            "              elliptical disc: coverage_max, coverage_mean, and _norm\n"
            "    surface   distance of each point/centre of S' to the PCA plane of its 16 nearest\n"
            "              original points: surface_mean, surface_max, and _norm; surface_strata_mean:\n"
            "              the mean over deciles of curvature (see contrast) of each decile's mean\n"
            "    contrast  points of S' per original point (each at its nearest) in the top decile of\n"
            "              curvature (surface variation, 16 neighbours) over the bottom decile\n"
            "  --measure LIST    comma-separated subset of mls,plane,coverage,surface,contrast or all\n"
            "                    (default: all that apply)\n"
            "  --json            one JSON object instead of `name value` lines, with the inputs, the\n"
            "                    settings, wall and CPU seconds and peak memory (peak_rss_bytes)\n"
            "  --per-point FILE  write the mls d(q, S') of every original point, one a line, in input order\n"
            "  -k N              mls: simplified points weighted per projection (10)\n"
            "  --bandwidth-k N   mls: bandwidth = distance to the N-th neighbour in S' (2)\n"
            "  -j N              worker threads (1)\n"
            "  -q                print nothing but errors\n"
            "  -h                this help\n"
            "surface and contrast load ORIGINAL whole; mls, plane and coverage alone stream it.\n"
            "Output (stdout): original_points, simplified_points, splats (1 if S' holds splats), diagonal,\n"
            "then each measure's values; _norm = divided by the original's bounding-box diagonal.\n");
}

/* Parse an unsigned option value in [lo, hi]; exits with a message naming the flag. */
static unsigned parse_uint(const char *flag, const char *s, unsigned lo, unsigned hi)
{
    char *end;
    errno = 0;
    unsigned long v = s ? strtoul(s, &end, 10) : 0;
    if (!s || s[0] < '0' || s[0] > '9' || errno || *end || end == s || v < lo || v > hi) {   /* no sign, no space */
        fprintf(stderr, "resplat-eval: %s needs an integer in [%u, %u]\n", flag, lo, hi);
        exit(1);
    }
    return (unsigned)v;
}

/* Measures of a comma list; exits on an unknown name. */
static unsigned parse_measures(const char *s)
{
    static const char *names[] = {"mls", "plane", "coverage", "surface", "contrast", "all"};
    static const unsigned bits[] = {M_MLS, M_PLANE, M_COVERAGE, M_SURFACE, M_CONTRAST, M_ALL};
    unsigned which = 0;
    while (s && *s) {
        size_t len = strcspn(s, ","), k = 0;
        while (k < 6 && (strlen(names[k]) != len || strncmp(s, names[k], len) != 0)) k++;
        if (k == 6) break;
        which |= bits[k];
        s += len + (s[len] == ',');
    }
    if (!s || *s || !which) {
        fprintf(stderr, "resplat-eval: --measure needs a list of mls, plane, coverage, surface, contrast, all\n");
        exit(1);
    }
    return which;
}

/* ---- the measures over the original ------------------------------------------------------------ */
/* The per-original-point measures of n points; 0 or <0. */
static int measure_chunk(measures *m, const double *xyz, size_t n)
{
    if (m->which & M_MLS) {
        TRY(rs_eval_distances(m->mls, xyz, n, m->d));
        rs_eval_stats_add(&m->st_mls, xyz, m->d, n);
        for (size_t i = 0; m->per_point && i < n; i++) fprintf(m->per_point, "%.9g\n", m->d[i]);
    }
    if (m->which & M_PLANE) {
        TRY(rs_eval_plane_distances(m->mls, xyz, n, m->d));
        rs_eval_stats_add(&m->st_plane, xyz, m->d, n);
    }
    if (m->which & M_COVERAGE) {
        TRY(rs_coverage_distances(m->cov, xyz, n, m->d));
        rs_eval_stats_add(&m->st_cov, xyz, m->d, n);
    }
    if (!(m->which & (M_MLS | M_PLANE | M_COVERAGE))) {   /* the box (diagonal) alone */
        memset(m->d, 0, n * sizeof *m->d);
        rs_eval_stats_add(&m->st_mls, xyz, m->d, n);
    }
    return 0;
}

/* Stream the original from path through the measures; 0 or 1 after printing a message. */
static int stream_original(measures *m, const char *path)
{
    rs_reader *r = NULL;
    if (rs_reader_open(m->ctx, &r, path) < 0) {
        fprintf(stderr, "resplat-eval: %s\n", rs_ctx_last_error(m->ctx));
        return 1;
    }
    double *xyz = malloc(3 * CHUNK * sizeof *xyz);
    int rc = xyz ? 0 : RS_ENOMEM, eval_failed = 0;
    size_t got = 0;
    while (rc == 0 && (rc = rs_reader_read(r, xyz, NULL, CHUNK, &got)) == 0 && got > 0)
        eval_failed = (rc = measure_chunk(m, xyz, got)) < 0;
    /* Reader messages name the file; the evaluators' and a failed allocation here get it in front. */
    if (rc < 0 && !xyz) fprintf(stderr, "resplat-eval: %s: out of memory\n", path);
    else if (rc < 0 && eval_failed) fprintf(stderr, "resplat-eval: %s: %s\n", path, rs_ctx_last_error(m->ctx));
    else if (rc < 0) fprintf(stderr, "resplat-eval: %s\n", rs_ctx_last_error(m->ctx));
    free(xyz);
    rs_reader_free(r);
    return rc < 0;
}

/* The same over an original held in memory. */
static int memory_original(measures *m, const rs_cloud *o, const char *path)
{
    for (size_t b = 0; b < o->count; b += CHUNK) {
        if (measure_chunk(m, o->xyz + 3 * b, o->count - b < CHUNK ? o->count - b : CHUNK) < 0) {
            fprintf(stderr, "resplat-eval: %s: %s\n", path, rs_ctx_last_error(m->ctx));
            return 1;
        }
    }
    return 0;
}

/* ---- output ------------------------------------------------------------------------------------ */
typedef struct printer {
    int json, first;
} printer;

static void put(printer *p, const char *name, double v)
{
    if (p->json) {
        if (isfinite(v)) printf("%s\"%s\": %.9g", p->first ? "{" : ", ", name, v);
        else printf("%s\"%s\": %s", p->first ? "{" : ", ", name, isinf(v) ? "\"inf\"" : "null");
    } else {
        printf("%s %.9g\n", name, v);
    }
    p->first = 0;
}

/* Print raw and normalised max/mean of st under prefix, with the names given. */
static void put_stats(printer *p, const rs_eval_stats *st, double diag, const char *max_name, const char *avg_name)
{
    char name[64];
    rs_eval_summary r = rs_eval_stats_summary(st);
    put(p, max_name, r.delta_max);
    put(p, avg_name, r.delta_avg);
    snprintf(name, sizeof name, "%s_norm", max_name);
    put(p, name, diag > 0 ? r.delta_max / diag : 0);
    snprintf(name, sizeof name, "%s_norm", avg_name);
    put(p, name, diag > 0 ? r.delta_avg / diag : 0);
}

/* Centre-on-surface and contrast of the simplified points; 0 or 1. */
static int put_surface(printer *p, const measures *m, const double *sxyz, size_t sn, double diag)
{
    if (m->which & M_SURFACE) {
        double *d = malloc((sn ? sn : 1) * sizeof *d), sum = 0, mx = 0;
        if (!d || rs_surface_distances(m->surf, sxyz, sn, d) < 0) {
            fprintf(stderr, "resplat-eval: %s\n", d ? rs_ctx_last_error(m->ctx) : "out of memory");
            free(d);
            return 1;
        }
        for (size_t i = 0; i < sn; i++) sum += d[i], mx = d[i] > mx ? d[i] : mx;
        double strata = 0;
        int rc = rs_surface_strata(m->surf, sxyz, d, sn, &strata);
        free(d);
        if (rc < 0) {
            fprintf(stderr, "resplat-eval: %s\n", rs_ctx_last_error(m->ctx));
            return 1;
        }
        put(p, "surface_max", mx);
        put(p, "surface_mean", sum / (double)sn);
        put(p, "surface_max_norm", diag > 0 ? mx / diag : 0);
        put(p, "surface_mean_norm", diag > 0 ? sum / (double)sn / diag : 0);
        put(p, "surface_strata_mean", strata);
        put(p, "surface_strata_mean_norm", diag > 0 ? strata / diag : 0);
    }
    if (m->which & M_CONTRAST) {
        rs_contrast c;
        if (rs_surface_contrast(m->surf, sxyz, sn, &c) < 0) {
            fprintf(stderr, "resplat-eval: %s\n", rs_ctx_last_error(m->ctx));
            return 1;
        }
        put(p, "curvature_rate_top", c.rate_top);
        put(p, "curvature_rate_bottom", c.rate_bottom);
        put(p, "curvature_contrast", c.contrast);
        put(p, "curvature_variation_top", c.variation_top);
        put(p, "curvature_variation_bottom", c.variation_bottom);
    }
    return 0;
}

/* Everything measured, as lines or the measures of the JSON object (json_tail closes it). */
static int print_all(const measures *m, int json, const double *sxyz, size_t sn, int splats)
{
    printer p = {json, 1};
    const rs_eval_stats *box = &m->st_mls;
    if (!(m->which & M_MLS) && (m->which & M_PLANE)) box = &m->st_plane;
    if (!(m->which & (M_MLS | M_PLANE)) && (m->which & M_COVERAGE)) box = &m->st_cov;
    rs_eval_summary b = rs_eval_stats_summary(box);
    put(&p, "original_points", (double)b.count);
    put(&p, "simplified_points", (double)sn);
    put(&p, "splats", splats);
    put(&p, "diagonal", b.diagonal);
    if (m->which & M_MLS) put_stats(&p, &m->st_mls, b.diagonal, "delta_max", "delta_avg");
    if (m->which & M_PLANE) put_stats(&p, &m->st_plane, b.diagonal, "plane_delta_max", "plane_delta_avg");
    if (m->which & M_COVERAGE) put_stats(&p, &m->st_cov, b.diagonal, "coverage_max", "coverage_mean");
    return put_surface(&p, m, sxyz, sn, b.diagonal);
}

/* ---- main -------------------------------------------------------------------------------------- */
typedef struct cli {
    rs_eval_opts o;
    const char *orig, *simp, *per_point;
    unsigned which;          /* 0: all that apply */
    int quiet, json;
    double start;            /* wall clock at start, seconds */
} cli;

static double now_seconds(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* s as a JSON string (quotes, backslashes and control characters escaped). */
static void json_str(const char *s)
{
    putchar('"');
    for (const unsigned char *q = (const unsigned char *)s; *q; q++) {
        if (*q == '"' || *q == '\\') printf("\\%c", *q);
        else if (*q < 0x20) printf("\\u%04x", *q);
        else putchar(*q);
    }
    putchar('"');
}

/* The rest of the JSON object: the inputs, the settings in force, wall and CPU seconds, peak memory. */
static void json_tail(const cli *c, unsigned which)
{
    static const char *names[] = {"mls", "plane", "coverage", "surface", "contrast"};
    struct rusage ru;
    memset(&ru, 0, sizeof ru);
    getrusage(RUSAGE_SELF, &ru);
    double cpu = (double)ru.ru_utime.tv_sec + 1e-6 * (double)ru.ru_utime.tv_usec + (double)ru.ru_stime.tv_sec +
                 1e-6 * (double)ru.ru_stime.tv_usec;
    printf(", \"original\": ");
    json_str(c->orig);
    printf(", \"simplified\": ");
    json_str(c->simp);
    printf(", \"parameters\": {\"measures\": [");
    for (unsigned i = 0, n = 0; i < 5; i++)
        if (which & (1u << i)) printf("%s\"%s\"", n++ ? ", " : "", names[i]);
    printf("], \"k\": %u, \"bandwidth_k\": %u, \"threads\": %u}", c->o.k, c->o.k_bandwidth, c->o.threads);
    printf(", \"wall_seconds\": %.6f, \"cpu_seconds\": %.6f, \"peak_rss_bytes\": %llu}\n", now_seconds() - c->start,
           cpu, (unsigned long long)ru.ru_maxrss * 1024ull);
}

static void parse_args(int argc, char **argv, cli *c)
{
    int npos = 0, done = 0;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (done || a[0] != '-' || a[1] == '\0') {
            if (npos == 2) {
                fprintf(stderr, "resplat-eval: too many arguments\n");
                exit(1);
            }
            *(npos++ ? &c->simp : &c->orig) = a;
        } else if (!strcmp(a, "--")) done = 1;
        else if (!strcmp(a, "-h") || !strcmp(a, "--help")) usage(stdout), exit(0);
        else if (!strcmp(a, "-q")) c->quiet = 1;
        else if (!strcmp(a, "--json")) c->json = 1;
        else if (!strcmp(a, "--measure")) c->which = parse_measures(v), i++;
        else if (!strcmp(a, "-k")) c->o.k = parse_uint("-k", v, 3, 64), i++;
        else if (!strcmp(a, "--bandwidth-k")) c->o.k_bandwidth = parse_uint("--bandwidth-k", v, 1, 64), i++;
        else if (!strcmp(a, "-j")) c->o.threads = parse_uint("-j", v, 1, 256), i++;
        else if (!strcmp(a, "--per-point") && v) c->per_point = v, i++;
        else {
            fprintf(stderr, "resplat-eval: unknown option %s (try -h)\n", a);
            exit(1);
        }
    }
    if (npos != 2) {
        usage(stderr);
        exit(1);
    }
}

/* S' into s: the splats of a splat PLY (their centres and normals as points), else any point cloud
 * the readers know. 0 or 1 after printing a message. */
static int load_simplified(rs_ctx *ctx, const char *path, simplified *s)
{
    memset(s, 0, sizeof *s);
    int k = rs_splats_load(ctx, path, &s->splats, &s->count);
    if (k < 0) {
        fprintf(stderr, "resplat-eval: %s\n", rs_ctx_last_error(ctx));   /* names the file and the place */
        return 1;
    }
    if (k == 1) {
        if (rs_cloud_load(ctx, path, &s->cloud) < 0) {
            fprintf(stderr, "resplat-eval: %s\n", rs_ctx_last_error(ctx));
            return 1;
        }
        s->count = s->cloud.count;
        return 0;
    }
    s->splat_xyz = malloc(3 * s->count * sizeof *s->splat_xyz);
    s->splat_nrm = malloc(3 * s->count * sizeof *s->splat_nrm);
    if (!s->splat_xyz || !s->splat_nrm) {
        fprintf(stderr, "resplat-eval: %s: out of memory\n", path);
        return 1;
    }
    for (size_t i = 0; i < s->count; i++) {
        memcpy(s->splat_xyz + 3 * i, s->splats[i].center, 3 * sizeof *s->splat_xyz);
        memcpy(s->splat_nrm + 3 * i, s->splats[i].normal, 3 * sizeof *s->splat_nrm);
    }
    return 0;
}

/* S' as a view of points (borrowed from s). */
static rs_points simplified_points(const simplified *s)
{
    rs_points p = {s->splats ? s->splat_xyz : s->cloud.xyz, s->splats ? s->splat_nrm : s->cloud.normals, s->count};
    return p;
}

static void simplified_free(simplified *s)
{
    rs_cloud_free(&s->cloud);
    rs_splats_free(s->splats);
    free(s->splat_xyz);
    free(s->splat_nrm);
}

/* Build the evaluators m->which needs; 0 or 1 after printing a message. */
static int build(measures *m, const cli *c, const simplified *s, const rs_cloud *orig)
{
    rs_points sp = simplified_points(s);
    if ((m->which & (M_MLS | M_PLANE)) && rs_eval_create(m->ctx, &m->mls, &sp, &c->o) < 0) {
        fprintf(stderr, "resplat-eval: %s: %s\n", c->simp, rs_ctx_last_error(m->ctx));
        return 1;
    }
    if ((m->which & M_COVERAGE) && rs_coverage_create(m->ctx, &m->cov, s->splats, s->count, c->o.threads) < 0) {
        fprintf(stderr, "resplat-eval: %s: %s\n", c->simp, rs_ctx_last_error(m->ctx));
        return 1;
    }
    rs_points op = {orig->xyz, NULL, orig->count};
    if ((m->which & (M_SURFACE | M_CONTRAST)) && rs_surface_create(m->ctx, &m->surf, &op, c->o.threads) < 0) {
        fprintf(stderr, "resplat-eval: %s: %s\n", c->orig, rs_ctx_last_error(m->ctx));
        return 1;
    }
    if (!(m->d = malloc(CHUNK * sizeof *m->d))) {
        fprintf(stderr, "resplat-eval: out of memory\n");
        return 1;
    }
    if (c->per_point && (m->which & M_MLS) && !(m->per_point = fopen(c->per_point, "w"))) {
        fprintf(stderr, "resplat-eval: %s: %s\n", c->per_point, strerror(errno));
        return 1;
    }
    return 0;
}

/* Load, build, measure and print; 0 or 1 after printing a message. */
static int run(measures *m, const cli *c)
{
    simplified s;
    rs_cloud orig;
    memset(&orig, 0, sizeof orig);
    int bad = load_simplified(m->ctx, c->simp, &s);
    m->which = c->which ? c->which : s.splats ? M_ALL : M_ALL & ~M_COVERAGE;
    if (!bad && (m->which & M_COVERAGE) && !s.splats) {
        fprintf(stderr, "resplat-eval: %s: coverage needs splats (a splat PLY from resplat)\n", c->simp);
        bad = 1;
    }
    int whole = (m->which & (M_SURFACE | M_CONTRAST)) != 0;
    if (!bad && whole && rs_cloud_load(m->ctx, c->orig, &orig) < 0) {
        fprintf(stderr, "resplat-eval: %s\n", rs_ctx_last_error(m->ctx));
        bad = 1;
    }
    if (!bad) bad = build(m, c, &s, &orig);
    if (!bad) bad = whole ? memory_original(m, &orig, c->orig) : stream_original(m, c->orig);
    if (m->per_point && fclose(m->per_point) != 0 && !bad) {
        fprintf(stderr, "resplat-eval: %s: write failed\n", c->per_point);
        bad = 1;
    }
    if (!bad && rs_eval_stats_summary(&m->st_mls).count + m->st_plane.count + m->st_cov.count == 0) {
        fprintf(stderr, "resplat-eval: %s: no points\n", c->orig);
        bad = 1;
    }
    rs_points sp = simplified_points(&s);
    if (!bad && !c->quiet) bad = print_all(m, c->json, sp.xyz, sp.count, s.splats != NULL);
    if (!bad && !c->quiet && c->json) json_tail(c, m->which);
    rs_cloud_free(&orig);
    simplified_free(&s);
    return bad;
}

int main(int argc, char **argv)
{
    cli c;
    memset(&c, 0, sizeof c);
    c.o = rs_eval_opts_default();
    c.start = now_seconds();
    parse_args(argc, argv, &c);
    measures m;
    memset(&m, 0, sizeof m);
    if (rs_ctx_create(&m.ctx) < 0) {
        fprintf(stderr, "resplat-eval: out of memory\n");
        return 1;
    }
    int bad = run(&m, &c);
    rs_surface_free(m.surf);
    rs_coverage_free(m.cov);
    rs_eval_free(m.mls);
    free(m.d);
    rs_ctx_free(m.ctx);
    return bad;
}
