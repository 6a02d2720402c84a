/* alloc.c - every array allocation goes through these overflow-checked helpers. */
#define _DEFAULT_SOURCE /* madvise and MADV_HUGEPAGE, where the system has them */
#include <stdint.h>
#include <stdlib.h>
#include <sys/mman.h>

#include "internal.h"

/* Arrays of at least this many bytes ask for transparent huge pages. A tile's arrays are tens of MB,
 * allocated and freed once per tile; where the allocator maps them fresh each time (glibc's default
 * for large blocks, which the CLI changes), faulting them in 4 KiB at a time cost 10-16% of a
 * streaming run's CPU time, most of it in the kernel. */
#define HUGE_MIN ((size_t)2 << 20)
#define HUGE_PAGE ((uintptr_t)2 << 20)

/* advise_huge: mark the 2 MiB-aligned interior of [p, p+bytes) for huge pages; advice only. */
static void advise_huge(void *p, size_t bytes)
{
#if defined(MADV_HUGEPAGE)
    if (!p || bytes < HUGE_MIN) return;
    uintptr_t lo = ((uintptr_t)p + HUGE_PAGE - 1) & ~(HUGE_PAGE - 1);
    uintptr_t hi = ((uintptr_t)p + bytes) & ~(HUGE_PAGE - 1);
    if (hi > lo) (void)madvise((void *)lo, hi - lo, MADV_HUGEPAGE);
#else
    (void)p, (void)bytes;
#endif
}

void *rs__malloc_array(size_t n, size_t elem)
{
    if (elem && n > SIZE_MAX / elem) return NULL;
    size_t bytes = n * elem;
    void *p = malloc(bytes ? bytes : 1);
    advise_huge(p, bytes);
    return p;
}

void *rs__calloc_array(size_t n, size_t elem)
{
    if (elem && n > SIZE_MAX / elem) return NULL;
    void *p = calloc(n ? n : 1, elem ? elem : 1);
    advise_huge(p, n * elem);
    return p;
}

void *rs__realloc_array(void *p, size_t n, size_t elem)
{
    if (elem && n > SIZE_MAX / elem) return NULL;
    size_t bytes = n * elem;
    void *q = realloc(p, bytes ? bytes : 1);
    advise_huge(q, bytes);
    return q;
}

int rs__grow(void **p, size_t *cap, size_t need, size_t elem)
{
    if (need <= *cap) return 0;
    size_t c = *cap ? *cap : 16;
    while (c < need) {
        if (c > SIZE_MAX / 2) return RS_ENOMEM;
        c *= 2;
    }
    void *q = rs__realloc_array(*p, c, elem);
    if (!q) return RS_ENOMEM;
    *p = q;
    *cap = c;
    return 0;
}
