/* testlib.c - support for test.h: runner, skips, data paths, a scratch directory and context, seeded
 * random numbers. */
#include "test.h"

#include <unistd.h>

int rs_test_failures;
int rs_test_checks;
static int tests_run, tests_failed, tests_skipped;
static const char *current_name;   /* the case running, for SKIP's message */
static int current_skipped;
static char tmp_root[512];         /* rs_test_tmp's directory, made on first use */
static rs_ctx *shared_ctx;         /* rs_test_ctx's */

void rs_test_skip(const char *reason)
{
    current_skipped = 1;
    fprintf(stderr, "SKIP %s: %s\n", current_name ? current_name : "?", reason);
}

void rs_test_run(const char *name, void (*fn)(void), int argc, char **argv)
{
    if (argc > 1 && strcmp(argv[1], "--list") == 0) {
        printf("%s\n", name);
        return;
    }
    if (argc > 1 && strcmp(argv[1], name) != 0) return;
    int before = rs_test_failures;
    current_name = name;
    current_skipped = 0;
    fn();
    current_name = NULL;
    tests_run++;
    if (rs_test_failures != before) {
        tests_failed++;
        fprintf(stderr, "FAIL %s\n", name);
    } else if (current_skipped) {
        tests_skipped++;
    } else if (getenv("RS_TEST_VERBOSE")) {
        fprintf(stderr, "ok   %s\n", name);
    }
}

const char *rs_test_tmp(const char *name)
{
    static char path[8][768];
    static int slot;
    if (!tmp_root[0]) {
        const char *dir = getenv("TMPDIR");
        snprintf(tmp_root, sizeof tmp_root, "%.400s/rs_test.XXXXXX", dir && dir[0] ? dir : "/tmp");
        if (!mkdtemp(tmp_root)) abort();
    }
    char *p = path[slot++ % 8];
    snprintf(p, sizeof path[0], "%s/%.200s", tmp_root, name);
    return p;
}

rs_ctx *rs_test_ctx(void)
{
    if (!shared_ctx && rs_ctx_create(&shared_ctx) < 0) abort();
    return shared_ctx;
}

int rs_test_finish(const char *prog)
{
    rs_ctx_free(shared_ctx);
    shared_ctx = NULL;
    if (tmp_root[0] && !getenv("RS_TEST_KEEP")) {
        char cmd[600];
        snprintf(cmd, sizeof cmd, "rm -rf '%s'", tmp_root);
        if (system(cmd) != 0) fprintf(stderr, "could not remove %s\n", tmp_root);
    }
    const char *base = strrchr(prog, '/');
    printf("%s: %d passed, %d failed, %d skipped\n", base ? base + 1 : prog,
           tests_run - tests_failed - tests_skipped, tests_failed, tests_skipped);
    return tests_failed ? 1 : 0;
}

const char *rs_test_data(const char *rel)
{
    static char path[4096];
    const char *root = getenv("RS_SHARED_DATA");
    snprintf(path, sizeof path, "%s/%s", root ? root : "../shared/data", rel);
    return access(path, R_OK) == 0 ? path : NULL;
}

double rs_test_rand(unsigned long long *s)
{
    *s ^= *s << 13;
    *s ^= *s >> 7;
    *s ^= *s << 17;
    return (double)(*s >> 11) * (1.0 / 9007199254740992.0);
}

double rs_test_gauss(unsigned long long *s)
{
    double u = rs_test_rand(s), v = rs_test_rand(s);
    if (u < 1e-300) u = 1e-300;
    return sqrt(-2.0 * log(u)) * cos(6.283185307179586 * v);
}

/* Splats of a binary PLY written by rs_writer (72-byte records: centre, normal, radius, major, axes,
 * curvatures, count; the attribute properties after them skipped). Returns the count or -1; *out
 * malloc'd. */
long rs_test_read_splats(const char *path, rs_splat **out)
{
    FILE *f = fopen(path, "rb");
    if (!f) return -1;
    char line[256], type[32];
    long n = -1;
    size_t row = 0;
    while (fgets(line, sizeof line, f)) {
        sscanf(line, "element vertex %ld", &n);
        if (sscanf(line, "property %31s", type) == 1)
            row += !strcmp(type, "double") ? 8 : !strcmp(type, "uchar") ? 1 : 4;
        if (strcmp(line, "end_header\n") == 0) break;
    }
    rs_splat *s = n >= 0 && row >= 72 && row <= 1024 ? calloc((size_t)n + 1, sizeof *s) : NULL;
    for (long i = 0; s && i < n; i++) {
        unsigned char r[1024];
        float v[11];
        if (fread(r, 1, row, f) != row) {
            free(s);
            s = NULL;
            break;
        }
        memcpy(s[i].center, r, 24);
        memcpy(v, r + 24, 44);
        memcpy(s[i].normal, v, 12);
        s[i].radius = v[3];
        memcpy(s[i].major, v + 4, 12);
        s[i].axis_major = v[7], s[i].axis_minor = v[8], s[i].k1 = v[9], s[i].k2 = v[10];
        memcpy(&s[i].point_count, r + 68, 4);
    }
    fclose(f);
    if (!s) return -1;
    *out = s;
    return n;
}
