/* test_fuzz.c - the fuzz targets of tests/fuzz/ in every `make test`, without clang: each target's
 * corpus (tests/fuzz/corpus/NAME/, seeds plus every finding ever made, minimised; RS_FUZZ_CORPUS names
 * another root) replayed through the same entry the libFuzzer build uses (zstd's regression_driver.c),
 * then a deterministic mutation run of the reader seeds. A broken promise aborts; the file that did it
 * is named on stderr first. `make fuzz` runs the targets under libFuzzer (tests/fuzz/README.md). */
#include <dirent.h>
#include <signal.h>
#include <stdint.h>
#include <unistd.h>

#include "fuzz/fuzz.h"
#include "test.h"

#define FILE_CAP ((size_t)1 << 20)   /* corpus files are small; bigger is a mistake */
#define MUTANTS 60                   /* per reader seed */

#define DECLARE(name) int rs_fuzz_##name(const uint8_t *data, size_t size);
RS_FUZZ_TARGETS(DECLARE)

static char current[1024];   /* the input under test, for the crash message */

static void say(const char *s)
{
    ssize_t k = write(STDERR_FILENO, s, strlen(s));
    (void)k;
}

/* A crash (or an abort by RS_FUZZ_CHECK) names the input before the default action. */
static void on_crash(int sig)
{
    say("test_fuzz: crashed on ");
    say(current);
    say("\n");
    signal(sig, SIG_DFL);
    raise(sig);
}

#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_UNDEFINED__)
#define RS_SANITIZED 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(undefined_behavior_sanitizer)
#define RS_SANITIZED 1
#endif
#endif
#ifdef RS_SANITIZED
void __sanitizer_set_death_callback(void (*callback)(void));
static void on_sanitizer_death(void)
{
    say("test_fuzz: sanitizer report on ");
    say(current);
    say("\n");
}
#endif

static const char *corpus_root(void)
{
    const char *e = getenv("RS_FUZZ_CORPUS");
    return e && e[0] ? e : "tests/fuzz/corpus";
}

/* The bytes of path into buf (cap bytes); the length, or -1. */
static long slurp(const char *path, uint8_t *buf, size_t cap)
{
    FILE *f = fopen(path, "rb");
    if (!f) return -1;
    size_t n = fread(buf, 1, cap, f);
    int bad = ferror(f) || (n == cap && fgetc(f) != EOF);
    fclose(f);
    return bad ? -1 : (long)n;
}

static int by_name(const void *a, const void *b)
{
    return strcmp(*(char *const *)a, *(char *const *)b);
}

/* The regular files of dir, sorted; *count of them, malloc'd (rs_names_free). */
static char **names_of(const char *dir, size_t *count)
{
    *count = 0;
    DIR *d = opendir(dir);
    if (!d) return NULL;
    char **v = NULL;
    size_t cap = 0;
    for (struct dirent *e; (e = readdir(d));) {
        if (e->d_name[0] == '.') continue;
        if (*count == cap) {
            char **w = realloc(v, (cap = cap ? 2 * cap : 64) * sizeof *v);
            if (!w) break;
            v = w;
        }
        if (!(v[*count] = strdup(e->d_name))) break;
        (*count)++;
    }
    closedir(d);
    if (v) qsort(v, *count, sizeof *v, by_name);
    return v;
}

static void names_free(char **v, size_t count)
{
    for (size_t i = 0; i < count; i++) free(v[i]);
    free(v);
}

/* Every file of the corpus of name through fn; the number of files run, or -1 (unreadable). */
static long replay(const char *name, int (*fn)(const uint8_t *, size_t))
{
    char dir[512];
    snprintf(dir, sizeof dir, "%s/%s", corpus_root(), name);
    size_t count;
    char **files = names_of(dir, &count);
    uint8_t *buf = malloc(FILE_CAP);
    long done = buf ? 0 : -1;
    for (size_t i = 0; i < count && done >= 0; i++) {
        snprintf(current, sizeof current, "%s/%s", dir, files[i]);
        long n = slurp(current, buf, FILE_CAP);
        if (n < 0) done = -1;
        else fn(buf, (size_t)n), done++;
    }
    current[0] = '\0';
    free(buf);
    names_free(files, count);
    return done;
}

#define REPLAY_TEST(name)                                                                    \
    static void test_replay_##name(void)                                                     \
    {                                                                                        \
        long n = replay(#name, rs_fuzz_##name);                                              \
        if (n < 0) fprintf(stderr, "test_fuzz: cannot read the corpus of " #name "\n");      \
        ASSERT_TRUE(n > 0);   /* a missing or empty corpus is a failure, not a pass */       \
    }
RS_FUZZ_TARGETS(REPLAY_TEST)

/* One random mutation of buf (length *n, capacity cap): flip, set, truncate, duplicate or insert. */
static void mutate(uint8_t *buf, size_t *n, size_t cap, unsigned long long *s)
{
    size_t len = *n, at = len ? (size_t)(rs_test_rand(s) * (double)len) : 0;
    switch ((int)(rs_test_rand(s) * 5)) {
    case 0: if (len) buf[at] ^= (uint8_t)(1u << (int)(rs_test_rand(s) * 8)); break;
    case 1: if (len) buf[at] = (uint8_t)"0123456789 -.e\n,#\xff\x00"[(int)(rs_test_rand(s) * 18)]; break;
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

/* Mutants of every seed of one reader's corpus; adds to *runs and *accepted (read without failure). */
static void mutate_corpus(const char *name, unsigned long long *s, int *runs, int *accepted)
{
    static uint8_t base[65536], buf[65536 + 4096];
    char dir[512];
    snprintf(dir, sizeof dir, "%s/%s", corpus_root(), name);
    size_t count;
    char **files = names_of(dir, &count);
    const rs_fuzz_opts opts = {1, 1, NULL, 0};
    for (size_t i = 0; i < count; i++) {
        char path[768];
        snprintf(path, sizeof path, "%s/%s", dir, files[i]);
        long n0 = slurp(path, base, sizeof base);
        if (n0 < 0) continue;
        snprintf(current, sizeof current, "a mutant of %s", path);
        for (int r = 0; r < MUTANTS; r++) {
            size_t n = (size_t)n0;
            memcpy(buf, base, n);
            for (int k = 1 + (int)(rs_test_rand(s) * 3); k > 0; k--) mutate(buf, &n, sizeof buf, s);
            *accepted += rs_fuzz_reader(buf, n, &opts) == 0;
            (*runs)++;
        }
    }
    current[0] = '\0';
    names_free(files, count);
}

static void test_mutations(void)
{
    unsigned long long s = 77;
    int accepted = 0, runs = 0;
    const char *readers[] = {"ply", "las", "text", "obj", "zstd"};
    for (size_t i = 0; i < sizeof readers / sizeof readers[0]; i++) mutate_corpus(readers[i], &s, &runs, &accepted);
    /* Most mutants are refused, some survive (a changed digit is still a number): both paths ran. */
    ASSERT_TRUE(accepted > 0 && accepted < runs);
}

/* Every point of data through rs_reader_open_memory into c (malloc'd arrays of cap points). */
static int load_memory(rs_ctx *ctx, const uint8_t *data, size_t size, rs_cloud *c, size_t cap)
{
    rs_reader *r;
    int rc = rs_reader_open_memory(ctx, data, size, "mem", &r);
    if (rc < 0) return rc;
    c->xyz = malloc(3 * cap * sizeof *c->xyz);
    c->normals = malloc(3 * cap * sizeof *c->normals);
    c->count = 0;
    for (size_t n = 1; rc == 0 && n > 0 && c->xyz && c->normals && c->count < cap; c->count += n)
        rc = rs_reader_read(r, c->xyz + 3 * c->count, c->normals + 3 * c->count, cap - c->count, &n);
    rs_reader_free(r);
    return c->xyz && c->normals ? rc : RS_ENOMEM;
}

/* rs_reader_open_memory gives what rs_reader_open gives on the same bytes as a file, for every reader
 * seed (plain and zstd), and fails the same way, naming its input. */
static void test_open_memory(void)
{
    static uint8_t buf[65536];
    const char *readers[] = {"ply", "las", "text", "obj", "zstd"};
    rs_ctx *ctx;
    ASSERT_EQ(rs_ctx_create(&ctx), 0);
    int compared = 0;
    for (size_t k = 0; k < sizeof readers / sizeof readers[0]; k++) {
        char dir[512], path[768];
        snprintf(dir, sizeof dir, "%s/%s", corpus_root(), readers[k]);
        size_t count;
        char **files = names_of(dir, &count);
        for (size_t i = 0; i < count; i++) {
            snprintf(path, sizeof path, "%s/%s", dir, files[i]);
            long n = slurp(path, buf, sizeof buf);
            rs_cloud f = {0}, m = {0};
            int rf = rs_cloud_load(ctx, path, &f);
            char file_error[512];
            snprintf(file_error, sizeof file_error, "%s", rs_ctx_last_error(ctx) + strlen(path));
            int rm = load_memory(ctx, buf, (size_t)n, &m, 4096);
            int same = n >= 0 && rf == rm && (rf < 0 || (f.count == m.count &&
                       memcmp(f.xyz, m.xyz, 3 * f.count * sizeof *f.xyz) == 0 &&
                       (!f.normals || memcmp(f.normals, m.normals, 3 * f.count * sizeof *f.normals) == 0)));
            if (same && rf < 0)   /* the same message, but for the name: "mem: ..." */
                same = strncmp(rs_ctx_last_error(ctx), "mem", 3) == 0 &&
                       strcmp(rs_ctx_last_error(ctx) + 3, file_error) == 0;
            if (!same) fprintf(stderr, "test_fuzz: %s: memory and file readers differ\n", path);
            compared += rf == 0;
            rs_cloud_free(&f);
            rs_cloud_free(&m);
            ASSERT_TRUE(same);
        }
        names_free(files, count);
    }
    ASSERT_TRUE(compared >= 15);
    rs_reader *r = NULL;
    ASSERT_EQ(rs_reader_open_memory(ctx, NULL, 1, "x", &r), RS_EPARAM);
    ASSERT_EQ(rs_reader_open_memory(ctx, NULL, 0, NULL, &r), RS_EFORMAT);   /* empty: no points */
    ASSERT_TRUE(strncmp(rs_ctx_last_error(ctx), "<memory>: ", 10) == 0);
    ASSERT_TRUE(r == NULL);
    rs_ctx_free(ctx);
}

int main(int argc, char **argv)
{
    signal(SIGSEGV, on_crash);
    signal(SIGABRT, on_crash);
    signal(SIGBUS, on_crash);
    signal(SIGFPE, on_crash);
#ifdef RS_SANITIZED
    __sanitizer_set_death_callback(on_sanitizer_death);
#endif
#define RUN_REPLAY(name) RUN_TEST(test_replay_##name);
    RS_FUZZ_TARGETS(RUN_REPLAY)
    RUN_TEST(test_open_memory);
    RUN_TEST(test_mutations);
    return rs_test_finish(argv[0]);
}
