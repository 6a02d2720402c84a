/* test_fuzz.c - the readers against malformed input. LLVMFuzzerTestOneInput is a libFuzzer target
 * (build it with clang -fsanitize=fuzzer,address and tests/test_fuzz.c -DRS_FUZZ_ONLY); the plain
 * main() below replays a deterministic mutation run of small valid files in every `make test`, so
 * `make asan` checks the readers under AddressSanitizer on thousands of broken inputs. */
#include <stdint.h>
#include <unistd.h>

#include "resplat_tools.h"
#include "test.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static char fuzz_path[64];

/* Write data to the scratch file and run both loaders on it; returns how many succeeded. */
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    if (!fuzz_path[0]) snprintf(fuzz_path, sizeof fuzz_path, "/tmp/rs_fuzz_%ld", (long)getpid());
    FILE *f = fopen(fuzz_path, "wb");
    if (!f) return 0;
    fwrite(data, 1, size, f);
    fclose(f);
    rs_ctx *ctx;
    if (rs_ctx_create(&ctx) < 0) return 0;
    int ok = 0;
    rs_cloud c;
    if (rs_cloud_load(ctx, fuzz_path, &c) == 0) {
        for (size_t i = 0; i < 3 * c.count; i++)
            if (!isfinite(c.xyz[i])) abort();   /* the readers promise finite coordinates */
        rs_cloud_free(&c);
        ok++;
    } else if (!rs_ctx_last_error(ctx)[0]) {
        abort();   /* and a message with every failure */
    }
    rs_mesh m;
    if (rs_mesh_load(ctx, fuzz_path, &m) == 0) {
        for (size_t t = 0; t < 3 * m.tri_count; t++)
            if (m.tri[t] >= m.vertex_count) abort();   /* and indices in range */
        rs_mesh_free(&m);
        ok++;
    }
    rs_ctx_free(ctx);
    return ok;
}

#ifndef RS_FUZZ_ONLY
static const char *seeds[] = {
    "ply\nformat ascii 1.0\ncomment c\nelement vertex 3\nproperty float x\nproperty float y\n"
    "property float z\nproperty float nx\nproperty float ny\nproperty float nz\nelement face 1\n"
    "property list uchar int vertex_indices\nend_header\n0 0 0 0 0 1\n1 0 0 0 0 1\n0 1 0 0 0 1\n3 0 1 2\n",
    "ply\nformat ascii 1.0\nelement face 1\nproperty list uchar int vertex_index\nelement vertex 4\n"
    "property double x\nproperty double y\nproperty double z\nproperty uchar red\nend_header\n"
    "4 0 1 2 3\n0 0 0 9\n1 0 0 9\n1 1 0 9\n0 1 0 9\n",
    "# xyz\n1 2 3\n4,5,6\n7\t8\t9\n",
    "1 2 3 0 0 1\n4 5 6 0 1 0\n",
    "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf -1 -2 -3 4\n",
};

/* A small binary PLY (little or big endian) with a tristrips element. */
static size_t binary_seed(uint8_t *buf, size_t cap, int big)
{
    int len = snprintf((char *)buf, cap,
                       "ply\nformat binary_%s_endian 1.0\nelement vertex 4\nproperty float x\n"
                       "property float y\nproperty float z\nelement tristrips 1\n"
                       "property list int int vertex_indices\nend_header\n",
                       big ? "big" : "little");
    size_t at = (size_t)len;
    float v[12] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0};
    int32_t strip[6] = {5, 0, 1, 2, 3, -1};
    for (int i = 0; i < 12; i++) {
        uint8_t *b = (uint8_t *)&v[i];
        for (int c = 0; c < 4; c++) buf[at++] = big ? b[3 - c] : b[c];
    }
    for (int i = 0; i < 6; i++) {
        uint8_t *b = (uint8_t *)&strip[i];
        for (int c = 0; c < 4; c++) buf[at++] = big ? b[3 - c] : b[c];
    }
    return at;
}

/* One random mutation of buf (length *n, capacity cap): flip, set, truncate, duplicate or insert. */
static void mutate(uint8_t *buf, size_t *n, size_t cap, unsigned long long *s)
{
    size_t len = *n, at = len ? (size_t)(rs_test_rand(s) * (double)len) : 0;
    switch ((int)(rs_test_rand(s) * 5)) {
    case 0: if (len) buf[at] ^= (uint8_t)(1u << (int)(rs_test_rand(s) * 8)); break;
    case 1: if (len) buf[at] = "0123456789 -.e\n,#\xff\x00"[(int)(rs_test_rand(s) * 18)]; break;
    case 2: *n = at; break;
    case 3: {
        size_t m = (size_t)(rs_test_rand(s) * 16);
        if (m > len - at) m = len - at;
        if (len + m <= cap) memmove(buf + at + m, buf + at, len - at), *n = len + m;
        break;
    }
    default: {
        const char *tok[] = {"element vertex 99999999999\n", "property list int int x\n", "nan ",
                             "1e999 ", "-", "\n", "property float16 q\n", "v "};
        const char *t = tok[(int)(rs_test_rand(s) * 8)];
        size_t m = strlen(t);
        if (len + m <= cap) memmove(buf + at + m, buf + at, len - at), memcpy(buf + at, t, m), *n = len + m;
    }
    }
}

static void test_mutations(void)
{
    uint8_t base[4096], buf[8192];
    unsigned long long s = 77;
    int accepted = 0, runs = 0;
    for (int seed = 0; seed < 7; seed++) {
        size_t n0 = seed < 5 ? strlen(seeds[seed]) : binary_seed(base, sizeof base, seed == 6);
        if (seed < 5) memcpy(base, seeds[seed], n0);
        ASSERT_TRUE(LLVMFuzzerTestOneInput(base, n0) >= 1);   /* the seed itself is valid */
        for (int r = 0; r < 400; r++) {
            size_t n = n0;
            memcpy(buf, base, n0);
            for (int k = 1 + (int)(rs_test_rand(&s) * 3); k > 0; k--) mutate(buf, &n, sizeof buf, &s);
            accepted += LLVMFuzzerTestOneInput(buf, n) > 0;
            runs++;
        }
    }
    unlink(fuzz_path);
    /* Most mutants are rejected, some survive (a changed digit is still a number): both paths ran. */
    ASSERT_TRUE(accepted > 0 && accepted < runs);
}

int main(int argc, char **argv)
{
    RUN_TEST(test_mutations);
    return rs_test_finish(argv[0]);
}
#endif
