/* test_pool.c - the run's worker threads (stream/pool.c) and the scratch arena (arena.c): loops cover
 * every item once with the chunks of the thread count alone, tasks run and come back, loops nest in
 * tasks; arena arrays are aligned, disjoint and reused after a reset. */
#include <stdatomic.h>
#include <stdint.h>

#include "stream/pool.h"
#include "test.h"

typedef struct marks {
    atomic_uint *seen;        /* per item: times visited */
    atomic_size_t *chunk_of;  /* per item: begin of the chunk that visited it */
} marks;

static void mark_range(void *user, size_t b, size_t e)
{
    marks *m = user;
    for (size_t i = b; i < e; i++) {
        atomic_fetch_add(&m->seen[i], 1u);
        atomic_store(&m->chunk_of[i], b);
    }
}

/* Runs a loop of n items on pool p with threads; 1 if every item was visited once, chunk starts into out. */
static int loop_once(rs__pool *p, unsigned threads, size_t n, size_t grain, size_t *out)
{
    marks m = {calloc(n, sizeof(atomic_uint)), calloc(n, sizeof(atomic_size_t))};
    int ok = m.seen && m.chunk_of && rs__pool_for(p, threads, n, grain, mark_range, &m) == 0;
    for (size_t i = 0; ok && i < n; i++) {
        ok = atomic_load(&m.seen[i]) == 1;
        out[i] = atomic_load(&m.chunk_of[i]);
    }
    free(m.seen);
    free((void *)m.chunk_of);
    return ok;
}

static void test_pool_loops(void)
{
    size_t n = 100003, *a = malloc(n * sizeof *a), *b = malloc(n * sizeof *b);
    ASSERT_TRUE(a && b);
    for (unsigned workers = 0; workers <= 3; workers++) {
        rs__pool *p = NULL;
        ASSERT_EQ(rs__pool_create(&p, workers, NULL, NULL), 0);
        ASSERT_EQ(rs__pool_threads(p), workers);
        for (unsigned threads = 1; threads <= 4; threads++) {
            ASSERT_TRUE(loop_once(NULL, threads, n, 100, a));
            ASSERT_TRUE(loop_once(p, threads, n, 100, b));
            ASSERT_TRUE(memcmp(a, b, n * sizeof *a) == 0);   /* the same chunks, pool or not */
        }
        rs__pool_free(p);
    }
    free(a);
    free(b);
}

typedef struct nested_task {
    rs__task task;
    rs__pool *pool;
    size_t n;
    int ok;
} nested_task;

static void run_nested(rs__task *t)
{
    nested_task *nt = (nested_task *)t;
    size_t *chunks = malloc(nt->n * sizeof *chunks);
    nt->ok = chunks && loop_once(nt->pool, 3, nt->n, 64, chunks);
    free(chunks);
}

static void count_notify(void *user) { atomic_fetch_add((atomic_int *)user, 1); }

static void test_pool_tasks_nest(void)
{
    atomic_int notified;
    atomic_init(&notified, 0);
    rs__pool *p = NULL;
    ASSERT_EQ(rs__pool_create(&p, 2, count_notify, &notified), 0);
    nested_task t[6];
    for (int i = 0; i < 6; i++) {
        t[i] = (nested_task){{run_nested, NULL, NULL}, p, 5000 + 1000 * (size_t)i, 0};
        rs__pool_submit(p, &t[i].task);
    }
    int back = 0;
    while (back < 6) {
        rs__task *d = rs__pool_collect(p);
        if (!d) continue;
        ASSERT_TRUE(((nested_task *)d)->ok);
        back++;
    }
    ASSERT_TRUE(rs__pool_collect(p) == NULL);
    rs__pool_free(p);
    ASSERT_EQ(atomic_load(&notified), 6);
}

static void test_arena(void)
{
    rs__arena *a = NULL;
    ASSERT_EQ(rs__arena_create(&a, 0), 0);
    double *x = rs__arena_array(a, 1000, sizeof *x);
    uint32_t *y = rs__arena_calloc(a, 3000000, sizeof *y);   /* larger than a block: a second one */
    ASSERT_TRUE(x && y);
    ASSERT_EQ((uintptr_t)x % 64, 0);
    ASSERT_EQ((uintptr_t)y % 64, 0);
    ASSERT_EQ(y[2999999], 0);
    for (size_t i = 0; i < 1000; i++) x[i] = (double)i;
    for (size_t i = 0; i < 3000000; i++) y[i] = 7;
    ASSERT_EQ(x[999], 999);   /* disjoint */
    size_t peak = rs__arena_peak(a);
    ASSERT_TRUE(peak >= 1000 * 8 + 3000000 * 4);
    rs__arena_reset(a);
    size_t mapped = rs__arena_mapped(a);
    ASSERT_TRUE(mapped >= peak);
    double *x2 = rs__arena_array(a, 1000, sizeof *x2);
    uint32_t *y2 = rs__arena_array(a, 3000000, sizeof *y2);
    ASSERT_TRUE(x2 && y2);
    ASSERT_EQ(rs__arena_mapped(a), mapped);   /* the same tile again: no new mapping */
    ASSERT_TRUE(rs__arena_array(a, SIZE_MAX / 2, 4) == NULL);
    rs__arena_free(a);
    void *m = rs__arena_array(NULL, 10, 8);   /* no arena: the heap */
    ASSERT_TRUE(m != NULL);
    rs__arena_release(NULL, m);
}

int main(int argc, char **argv)
{
    RUN_TEST(test_pool_loops);
    RUN_TEST(test_pool_tasks_nest);
    RUN_TEST(test_arena);
    return rs_test_finish("test_pool");
}
