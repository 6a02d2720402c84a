/* arena.c - a worker's scratch memory for one tile at a time (STYLE.md section 5): arrays are cut
 * from large mapped blocks and all given back at once by rs__arena_reset, which keeps the pages. A
 * tile's arrays are tens of MB; allocated fresh for every tile, the kernel zero-faulted them in 4 KiB
 * at a time for a quarter of a streaming run's time. Blocks ask for transparent huge pages. */
#define _DEFAULT_SOURCE /* MAP_ANONYMOUS, madvise */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>

#include "internal.h"

#define ALIGN 64                          /* cache line: no two arrays share one */
#define BLOCK_MIN ((size_t)8 << 20)
#define HUGE_PAGE ((size_t)2 << 20)

typedef struct block {
    unsigned char *base;
    size_t size, used;
} block;

struct rs__arena {
    block *blocks;
    size_t count, cap;
    size_t in_use, peak;                  /* bytes handed out since the reset; most ever */
};

static int add_block(rs__arena *a, size_t bytes);

/* A fresh mapping of size bytes (a multiple of HUGE_PAGE), or NULL. Address space only: a page
 * costs memory from its first use. */
static unsigned char *map_block(size_t size)
{
    void *p = mmap(NULL, size, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS | MAP_NORESERVE, -1, 0);
    if (p == MAP_FAILED) return NULL;
#if defined(MADV_HUGEPAGE)
    (void)madvise(p, size, MADV_HUGEPAGE);
#endif
    return p;
}

int rs__arena_create(rs__arena **out, size_t reserve)
{
    rs__arena *a = calloc(1, sizeof *a);
    if (!a) return RS_ENOMEM;
    if (reserve && add_block(a, reserve) < 0) {
        rs__arena_free(a);
        return RS_ENOMEM;
    }
    *out = a;
    return 0;
}

void rs__arena_free(rs__arena *a)
{
    if (!a) return;
    for (size_t i = 0; i < a->count; i++) munmap(a->blocks[i].base, a->blocks[i].size);
    free(a->blocks);
    free(a);
}

/* A new block holding at least bytes, appended to a. 0 or RS_ENOMEM. */
static int add_block(rs__arena *a, size_t bytes)
{
    if (bytes > SIZE_MAX - HUGE_PAGE) return RS_ENOMEM;
    size_t size = RS_MAX(bytes, BLOCK_MIN);
    size = (size + HUGE_PAGE - 1) & ~(HUGE_PAGE - 1);
    RS_TRY(rs__grow((void **)&a->blocks, &a->cap, a->count + 1, sizeof *a->blocks));
    unsigned char *base = map_block(size);
    if (!base) return RS_ENOMEM;
    a->blocks[a->count++] = (block){base, size, 0};
    return 0;
}

void *rs__arena_array(rs__arena *a, size_t n, size_t elem)
{
    if (!a) return rs__malloc_array(n, elem);
    if (elem && n > (SIZE_MAX - ALIGN) / elem) return NULL;
    size_t bytes = (n * elem + ALIGN - 1) & ~(size_t)(ALIGN - 1);
    if (bytes == 0) bytes = ALIGN;
    block *b = a->count ? &a->blocks[a->count - 1] : NULL;
    if (!b || b->size - b->used < bytes) {
        if (add_block(a, bytes) < 0) return NULL;
        b = &a->blocks[a->count - 1];
    }
    void *p = b->base + b->used;
    b->used += bytes;
    a->in_use += bytes;
    a->peak = RS_MAX(a->peak, a->in_use);
    return p;
}

void *rs__arena_calloc(rs__arena *a, size_t n, size_t elem)
{
    if (!a) return rs__calloc_array(n, elem);
    void *p = rs__arena_array(a, n, elem);
    if (p) memset(p, 0, n * elem);
    return p;
}

void rs__arena_release(rs__arena *a, void *p)
{
    if (!a) free(p);
}

void rs__arena_reset(rs__arena *a)
{
    if (!a) return;
    /* Several blocks: one block as large as all of them serves the next tile of this size whole. */
    if (a->count > 1) {
        size_t total = 0;
        for (size_t i = 0; i < a->count; i++) total += a->blocks[i].size, munmap(a->blocks[i].base, a->blocks[i].size);
        a->count = 0;
        (void)add_block(a, total);
    }
    if (a->count) a->blocks[0].used = 0;
    a->in_use = 0;
}

size_t rs__arena_peak(const rs__arena *a) { return a ? a->peak : 0; }

size_t rs__arena_mapped(const rs__arena *a)
{
    size_t total = 0;
    for (size_t i = 0; a && i < a->count; i++) total += a->blocks[i].size;
    return total;
}
