/* seams.c - how visible the tile seams are: the same cloud streamed as one tile and as many small ones.
 * Prints, as markdown, the splat density in bands of 1-4 mean splat radii around the tile borders over
 * the density away from them (1 = no seam; the one-tile output measured in the same bands as a
 * control), the mean geometric error of both outputs (paper, section 5.3) and the engine's diagnostics
 * of the tiled run. tests/test_stream.c (test_seams) asserts the 2-radius band; this program measures.
 * Usage: seams [TILE_POINTS [CLOUD]]; default 1400 points a tile and the wavy sheet of the tests
 * (100,000 points, seed 7). Built by the Makefile ($(BUILD)/bench/seams), run by bench/bench_seams.sh. */
#include <dirent.h>
#include <unistd.h>

#include "../tests/shapes.h"
#include "resplat_tools.h"
#include "stream/stream.h"

/* Writes n points as XYZ text, exactly (17 significant digits). 0 or -1. */
static int write_xyz(const char *path, const double *xyz, size_t n)
{
    FILE *f = fopen(path, "w");
    if (!f) return -1;
    for (size_t i = 0; i < n; i++) fprintf(f, "%.17g %.17g %.17g\n", xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2]);
    return fclose(f) == 0 ? 0 : -1;
}

/* Distance from p to the nearest face of b that is shared with another tile. */
static double face_dist(const rs__box *b, const rs__box *bbox, const double p[3])
{
    double d = INFINITY;
    for (int a = 0; a < 3; a++) {
        if (b->lo[a] > bbox->lo[a]) d = fmin(d, p[a] - b->lo[a]);
        if (b->hi[a] < bbox->hi[a]) d = fmin(d, b->hi[a] - p[a]);
    }
    return d;
}

/* Distance from p to the nearest tile border (tile found by search: the boxes partition the bbox). */
static double border_dist(const rs__stream_diag *dg, const double p[3])
{
    double best = INFINITY;
    for (uint64_t t = 0; t < dg->tiles; t++) {
        const rs__box *b = &dg->boxes[t];
        int in = 1;
        for (int a = 0; a < 3; a++) in = in && p[a] >= b->lo[a] - 1e-12 && p[a] <= b->hi[a] + 1e-12;
        if (in) best = fmin(best, face_dist(b, &dg->bbox, p));
    }
    return best;
}

/* Splats per input point within delta of a tile border of dg, over the same away from borders; -1 if
 * either region holds no point or no splat. */
static double band_density(const rs__stream_diag *dg, const double *xyz, size_t n, const rs_splat *s,
                           long ns, double delta)
{
    double pb = 0, pi = 0, sb = 0, si = 0;
    for (size_t i = 0; i < n; i++) *(border_dist(dg, &xyz[3 * i]) < delta ? &pb : &pi) += 1;
    for (long i = 0; i < ns; i++) *(border_dist(dg, s[i].center) < delta ? &sb : &si) += 1;
    return pb > 0 && pi > 0 && si > 0 ? (sb / pb) / (si / pi) : -1;
}

/* Mean geometric error of the splats against the points, over the bounding-box diagonal; -1 on failure. */
static double mean_error(const double *xyz, size_t n, const rs_splat *s, long ns)
{
    double *c = malloc((size_t)ns * 3 * sizeof *c), *dist = malloc(n * sizeof *dist);
    float *nr = malloc((size_t)ns * 3 * sizeof *nr);
    double out = -1;
    rs_eval *e = NULL;
    rs_ctx *ctx = NULL;
    if (c && nr && dist && rs_ctx_create(&ctx) == 0) {
        for (long i = 0; i < ns; i++)
            for (int d = 0; d < 3; d++) c[3 * i + d] = s[i].center[d], nr[3 * i + d] = s[i].normal[d];
        rs_points sp = {c, nr, (size_t)ns};
        rs_eval_opts eo = rs_eval_opts_default();
        eo.threads = 2;
        if (rs_eval_create(ctx, &e, &sp, &eo) == 0 && rs_eval_distances(e, xyz, n, dist) == 0) {
            rs_eval_stats st;
            memset(&st, 0, sizeof st);
            rs_eval_stats_add(&st, xyz, dist, n);
            out = rs_eval_stats_summary(&st).delta_avg_norm;
        }
    }
    rs_eval_free(e);
    rs_ctx_free(ctx);
    free(dist), free(c), free(nr);
    return out;
}

/* Streams in -> out with tile_points, one thread, spill files in tmp. 0 or a negative status. */
static int run_stream(const char *in, const char *out, double tile_points, const char *tmp, rs_stream_stats *st,
                      rs__stream_diag *dg)
{
    rs_params p = rs_params_default();
    p.threads = 1;
    rs_ctx *ctx = NULL;
    int rc = rs_ctx_create(&ctx);
    if (rc < 0) return rc;
    rc = rs_ctx_set_params(ctx, &p);
    rs_stream_opts o = rs_stream_opts_default();
    o.tile_points = tile_points;
    o.tmp_dir = tmp;
    if (rc == 0) rc = rs__stream_run_diag(ctx, in, out, &o, st, dg);
    if (rc < 0) fprintf(stderr, "seams: %s: %s\n", in, rs_ctx_last_error(ctx));
    rs_ctx_free(ctx);
    return rc;
}

/* Prints the markdown table and lines of the two runs. */
static void report(const rs_stream_stats *s1, const rs_stream_stats *s2, const rs__stream_diag *d2,
                   const double *xyz, size_t np, const rs_splat *a, long na, const rs_splat *b, long nb)
{
    double rsum = 0;
    for (long i = 0; i < na; i++) rsum += a[i].radius;
    unsigned long long tiles = (unsigned long long)d2->tiles;
    printf("| band half-width | one tile | %llu tiles |\n|---|---|---|\n", tiles);
    for (int f = 1; f <= 4; f++) {
        double delta = f * rsum / (double)na, d1 = band_density(d2, xyz, np, a, na, delta),
               dd = band_density(d2, xyz, np, b, nb, delta);
        printf("| %d x mean radius (%.4g) |", f, delta);
        printf(d1 < 0 ? " n/a |" : " %.3f |", d1);
        printf(dd < 0 ? " n/a |\n" : " %.3f |\n", dd);
    }
    printf("\n(n/a: no point lies that far from every tile border.)\n\n");
    printf("- splats: one tile %llu, %llu tiles %llu; mean error (Delta_avg / bbox diagonal): %.4g and %.4g\n",
           (unsigned long long)s1->splats_out, tiles, (unsigned long long)s2->splats_out, mean_error(xyz, np, a, na),
           mean_error(xyz, np, b, nb));
    printf("- tiled run: %llu border clusters, %llu merged, %llu halo points, %llu reach violations, "
           "largest halo %.4g, largest tile %llu points\n",
           (unsigned long long)d2->border_clusters, (unsigned long long)d2->merged_clusters,
           (unsigned long long)d2->halo_points, (unsigned long long)d2->reach_violations, d2->halo_width_max,
           (unsigned long long)d2->max_tile_points);
}

/* Removes the files of dir (flat) and dir. */
static void rm_dir(const char *dir)
{
    DIR *d = opendir(dir);
    if (!d) return;
    struct dirent *e;
    char p[600];
    while ((e = readdir(d)))
        if (strcmp(e->d_name, ".") && strcmp(e->d_name, "..")) {
            snprintf(p, sizeof p, "%s/%s", dir, e->d_name);
            unlink(p);
        }
    closedir(d);
    rmdir(dir);
}

/* Streams in as one tile and as tiles of tile_points (files in tmp) and prints the report. 0 or 1. */
static int measure(const char *in, double tile_points, const char *tmp)
{
    char one[400], many[400];
    snprintf(one, sizeof one, "%s/one.ply", tmp);
    snprintf(many, sizeof many, "%s/many.ply", tmp);
    rs_cloud cl = {0};
    rs_ctx *ctx = NULL;
    const double *xyz = NULL;
    size_t np = 0;
    rs_splat *a = NULL, *b = NULL;
    long na = -1, nb = -1;
    rs_stream_stats s1, s2;
    rs__stream_diag d1 = {0}, d2 = {0};
    int status = 1;
    if (rs_ctx_create(&ctx) < 0 || rs_cloud_load(ctx, in, &cl) < 0) {
        fprintf(stderr, "seams: %s\n", ctx ? rs_ctx_last_error(ctx) : "out of memory");
        goto done;
    }
    xyz = cl.xyz;
    np = cl.count;
    double all = np > 200000 ? (double)np : 200000;   /* one tile holds every point */
    if (run_stream(in, one, all, tmp, &s1, &d1) < 0 || run_stream(in, many, tile_points, tmp, &s2, &d2) < 0)
        goto done;
    na = rs_test_read_splats(one, &a);
    nb = rs_test_read_splats(many, &b);
    if (na <= 0 || nb <= 0 || d1.tiles != 1) {
        fprintf(stderr, "seams: no splats read back, or the one-tile run took %llu tiles\n",
                (unsigned long long)d1.tiles);
        goto done;
    }
    report(&s1, &s2, &d2, xyz, np, a, na, b, nb);
    status = 0;
done:
    free(a), free(b), free(d1.boxes), free(d2.boxes);
    rs_cloud_free(&cl);
    rs_ctx_free(ctx);
    return status;
}

int main(int argc, char **argv)
{
    char *end = NULL;
    double tile_points = argc > 1 ? strtod(argv[1], &end) : 1400;
    if (argc > 3 || (end && *end) || !(tile_points >= 100)) {
        fprintf(stderr, "usage: seams [TILE_POINTS (>= 100) [CLOUD]]\n");
        return 1;
    }
    const char *base = getenv("TMPDIR");
    char tmp[300], in[400];
    snprintf(tmp, sizeof tmp, "%s/rs-seams-XXXXXX", base && *base ? base : "/tmp");
    if (!mkdtemp(tmp)) {
        perror("seams: mkdtemp");
        return 1;
    }
    int status = 1;
    if (argc > 2) {
        status = measure(argv[2], tile_points, tmp);
    } else {
        size_t n = 100000;
        double *xyz = shape_alloc(n);
        snprintf(in, sizeof in, "%s/wavy.xyz", tmp);
        if (xyz) shape_wavy(xyz, n, 1.0, 0.05, 0.25, 7);
        if (xyz && write_xyz(in, xyz, n) == 0) status = measure(in, tile_points, tmp);
        else fprintf(stderr, "seams: cannot write %s\n", in);
        free(xyz);
    }
    rm_dir(tmp);
    return status;
}
