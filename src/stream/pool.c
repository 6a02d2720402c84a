/* pool.c - parallel for over index ranges on libuv threads (uv_thread_create), with dynamic chunk
 * hand-out from an atomic counter. Own threads rather than the process-wide uv_queue_work pool, so a
 * tile already running on that pool can use it without waiting on itself. */
#include <stdatomic.h>
#include <stdlib.h>
#include <uv.h>

#include "internal.h"

#define MAX_THREADS 256

typedef struct job {
    rs__range_fn fn;
    void *user;
    size_t n, chunk;
    atomic_size_t next;
} job;

static void worker(void *arg)
{
    job *j = arg;
    for (;;) {
        size_t b = atomic_fetch_add(&j->next, j->chunk);
        if (b >= j->n) break;
        j->fn(j->user, b, RS_MIN(j->n, b + j->chunk));
    }
}

int rs__parallel_for(unsigned threads, size_t n, size_t grain, rs__range_fn fn, void *user)
{
    if (grain == 0) grain = 1;
    if (threads <= 1 || n <= grain) {
        if (n) fn(user, 0, n);
        return 0;
    }
    if (threads > MAX_THREADS) threads = MAX_THREADS;
    job j = {fn, user, n, grain, 0};
    size_t per = n / ((size_t)threads * 8);   /* about 8 chunks per thread balance uneven work */
    if (per > j.chunk) j.chunk = per;
    atomic_init(&j.next, 0);
    uv_thread_t tid[MAX_THREADS];
    unsigned started = 0;
    for (; started + 1 < threads; started++)
        if (uv_thread_create(&tid[started], worker, &j) != 0) break;
    worker(&j);   /* the calling thread works too */
    for (unsigned t = 0; t < started; t++) uv_thread_join(&tid[t]);
    return 0;
}
