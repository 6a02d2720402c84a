/* micro_knn.c - checks rs__kd_knn_leaves against rs__kd_knn on random, degenerate and real clouds, and
 * times kd build, per-point kNN and leaf-batched kNN (minimum of repeated runs, in CPU seconds of the
 * process, which a shared machine's other work inflates less than the wall clock).
 * Build: gcc -O2 -std=c11 -D_POSIX_C_SOURCE=200809L -Iinclude -Isrc bench/micro_knn.c \
 *        build/perf/libresplat.a $(pkg-config --libs libzstd libuv libpng) -lm -lpthread -o build/perf/micro_knn
 * Run:   build/perf/micro_knn [cloud.ply [reps [a|p|l|b]]]   (a: checks + all timings) */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "core/core.h"

/* CPU seconds of this (single-threaded) process. */
static double cpu_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static unsigned long long rng = 88172645463325252ull;
static double urand(void)
{
    rng ^= rng << 13, rng ^= rng >> 7, rng ^= rng << 17;
    return (double)(rng >> 11) / 9007199254740992.0;
}

/* 0 if both kNN paths agree for every point. */
static int check(const double *xyz, size_t n, size_t k)
{
    rs__kdtree *kd;
    if (rs__kd_build(&kd, xyz, n) < 0) return -1;
    k = RS_MIN(k, n);
    uint32_t *nbr = malloc(n * k * sizeof *nbr), ia[RS__KNN_MAX];
    double *kth = malloc(n * sizeof *kth), da[RS__KNN_MAX];
    rs__kd_knn_leaves(kd, k, 0, rs__kd_leaf_count(kd), nbr, kth, NULL);
    int bad = 0;
    for (size_t i = 0; i < n && !bad; i++) {
        size_t got = rs__kd_knn(kd, &xyz[3 * i], k, ia, da);
        bad = got != k || da[k - 1] != kth[i] || memcmp(ia, &nbr[i * k], k * sizeof *ia) != 0;
        if (bad) fprintf(stderr, "mismatch at point %zu (n %zu k %zu)\n", i, n, k);
    }
    free(nbr), free(kth);
    rs__kd_free(kd);
    return bad;
}

static int checks(void)
{
    size_t n = 5000;
    double *xyz = malloc(3 * n * sizeof *xyz);
    int bad = 0;
    for (size_t i = 0; i < 3 * n; i++) xyz[i] = urand() * 10 - 5;
    size_t ks[] = {1, 3, 12, 13, 16, 40, 255};
    for (size_t a = 0; a < sizeof ks / sizeof *ks; a++) bad |= check(xyz, n, ks[a]);
    bad |= check(xyz, 5, 16) | check(xyz, 1, 1) | check(xyz, 13, 13);
    for (size_t i = 0; i < 300; i++) {   /* duplicates */
        double p[3] = {urand(), urand(), urand()};
        for (size_t c = 0; c < 6; c++) memcpy(&xyz[3 * (i * 6 + c)], p, sizeof p);
    }
    bad |= check(xyz, 1800, 16) | check(xyz, 1800, 40);
    for (size_t i = 0; i < n; i++)   /* integer grid: exact ties */
        xyz[3 * i] = (double)(i % 70), xyz[3 * i + 1] = (double)(i / 70), xyz[3 * i + 2] = 0;
    bad |= check(xyz, n, 16) | check(xyz, n, 9);
    for (size_t i = 0; i < n; i++) xyz[3 * i] = 0.5 * (double)i, xyz[3 * i + 1] = (double)i, xyz[3 * i + 2] = -1;
    bad |= check(xyz, n, 16);
    for (size_t i = 0; i < 3 * n; i++) xyz[i] = 3.25;
    bad |= check(xyz, 100, 16) | check(xyz, 40, 40);
    free(xyz);
    return bad;
}

static double *load(const char *path, size_t *out_n)
{
    rs_ctx *ctx;
    rs_reader *r;
    if (rs_ctx_create(&ctx) < 0) return NULL;
    if (rs_reader_open(ctx, &r, path) < 0) {
        fprintf(stderr, "%s\n", rs_ctx_last_error(ctx));
        rs_ctx_free(ctx);
        return NULL;
    }
    size_t cap = 1 << 16, n = 0, got;
    double *xyz = malloc(3 * cap * sizeof *xyz);
    for (;;) {
        if (n + 65536 > cap) cap *= 2, xyz = realloc(xyz, 3 * cap * sizeof *xyz);
        if (rs_reader_read(r, xyz + 3 * n, NULL, 65536, &got) < 0 || got == 0) break;
        n += got;
    }
    rs_reader_free(r);
    rs_ctx_free(ctx);
    *out_n = n;
    return xyz;
}

/* mode: 'a' all, 'p' per-point kNN only, 'l' leaf kNN only, 'b' build only. */
static void timing(const double *xyz, size_t n, size_t k, int reps, char mode)
{
    double tb = INFINITY, tq = INFINITY, tl = INFINITY;
    uint32_t *nbr = malloc(n * k * sizeof *nbr);
    double *kth = malloc(n * sizeof *kth), d2[RS__KNN_MAX];
    for (int r = 0; r < reps; r++) {
        rs__kdtree *kd;
        double t0 = cpu_now();
        rs__kd_build(&kd, xyz, n);
        double t1 = cpu_now();
        const uint32_t *ord = rs__kd_order(kd);
        for (size_t t = 0; t < n && (mode == 'a' || mode == 'p'); t++) rs__kd_knn(kd, &xyz[3 * (size_t)ord[t]], k, &nbr[ord[t] * k], d2);
        double t2 = cpu_now();
        if (mode == 'a' || mode == 'l') rs__kd_knn_leaves(kd, k, 0, rs__kd_leaf_count(kd), nbr, kth, NULL);
        double t3 = cpu_now();
        tb = RS_MIN(tb, t1 - t0), tq = RS_MIN(tq, t2 - t1), tl = RS_MIN(tl, t3 - t2);
        rs__kd_free(kd);
    }
    printf("n %zu k %zu (CPU s): build %.4f s, per-point knn %.4f s, leaf knn %.4f s\n", n, k, tb, tq, tl);
    free(nbr), free(kth);
}

int main(int argc, char **argv)
{
    char mode = argc > 3 ? argv[3][0] : 'a';
    int bad = mode == 'a' ? checks() : 0;
    if (mode == 'a') printf("synthetic checks: %s\n", bad ? "FAIL" : "ok");
    if (argc > 1) {
        size_t n;
        double *xyz = load(argv[1], &n);
        if (!xyz) return 1;
        int b2 = mode == 'a' ? check(xyz, n, 16) : 0;
        if (mode == 'a') printf("%s: %zu points, check %s\n", argv[1], n, b2 ? "FAIL" : "ok");
        bad |= b2;
        timing(xyz, n, 16, argc > 2 ? atoi(argv[2]) : 5, mode);
        free(xyz);
    }
    return bad;
}
