/* alloc.c - every array allocation goes through these overflow-checked helpers. */
#include <stdlib.h>

#include "internal.h"

void *rs__malloc_array(size_t n, size_t elem)
{
    if (elem && n > SIZE_MAX / elem) return NULL;
    size_t bytes = n * elem;
    return malloc(bytes ? bytes : 1);
}

void *rs__calloc_array(size_t n, size_t elem)
{
    if (elem && n > SIZE_MAX / elem) return NULL;
    return calloc(n ? n : 1, elem ? elem : 1);
}

void *rs__realloc_array(void *p, size_t n, size_t elem)
{
    if (elem && n > SIZE_MAX / elem) return NULL;
    size_t bytes = n * elem;
    return realloc(p, bytes ? bytes : 1);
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
