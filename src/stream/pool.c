/* pool.c - the run's worker threads (libuv threads and locks), started once per pool and used for
 * two kinds of work: parallel loops over index ranges, chunks handed out from a counter, the caller
 * working on its own loop too; and tasks, queued by the loop thread and collected back by it after a
 * notification. A worker that runs a task may run loops inside it: idle workers help them, and the
 * caller's own share guarantees progress, so nesting cannot deadlock. */
#include <stdatomic.h>
#include <stdlib.h>
#include <uv.h>

#include "stream/pool.h"

#define MAX_THREADS 256

typedef struct loop_job {       /* one rs__pool_for call */
    rs__range_fn fn;
    void *user;
    size_t n, chunk, next;      /* next: first item not handed out */
    size_t chunks, finished;    /* chunks in all; chunks run to the end */
    unsigned helpers, max_helpers;
    struct loop_job *next_job;
} loop_job;

struct rs__pool {
    uv_mutex_t lock;
    uv_cond_t work;             /* a task or a loop chunk is there, or the pool stops */
    uv_cond_t finished;         /* a loop chunk finished */
    rs__task *tasks, *tasks_tail;
    rs__task *done, *done_tail;
    loop_job *jobs;             /* loops with chunks left to hand out */
    void (*notify)(void *user);
    void *notify_user;
    unsigned thread_count;
    int stop;
    uv_thread_t threads[MAX_THREADS];
};

/* Chunks of fn over [0, n) for up to threads workers: at least grain items, about 8 a thread. */
static size_t loop_chunk(unsigned threads, size_t n, size_t grain)
{
    size_t per = n / ((size_t)threads * 8);
    return per > grain ? per : grain;
}

/* The next chunk of j, under the lock; 0 if none is left. */
static int take_chunk(loop_job *j, size_t *b, size_t *e)
{
    if (j->next >= j->n) return 0;
    *b = j->next;
    *e = j->n - j->next > j->chunk ? j->next + j->chunk : j->n;
    j->next = *e;
    return 1;
}

/* Remove j from the list of loops with chunks to hand out (under the lock). */
static void unlist_job(rs__pool *p, loop_job *j)
{
    for (loop_job **q = &p->jobs; *q; q = &(*q)->next_job)
        if (*q == j) {
            *q = j->next_job;
            return;
        }
}

/* Run chunks of j until none is left to hand out; the lock is held on entry and on return. */
static void work_on(rs__pool *p, loop_job *j)
{
    size_t b, e;
    while (take_chunk(j, &b, &e)) {
        if (j->next >= j->n) unlist_job(p, j);
        uv_mutex_unlock(&p->lock);
        j->fn(j->user, b, e);
        uv_mutex_lock(&p->lock);
        j->finished++;
        if (j->finished == j->chunks) uv_cond_broadcast(&p->finished);
    }
}

/* A loop that may take one more helper (under the lock), or NULL. */
static loop_job *open_job(rs__pool *p)
{
    for (loop_job *j = p->jobs; j; j = j->next_job)
        if (j->helpers < j->max_helpers && j->next < j->n) return j;
    return NULL;
}

static void run_task(rs__pool *p, rs__task *t)
{
    uv_mutex_unlock(&p->lock);
    t->run(t);
    uv_mutex_lock(&p->lock);
    t->next = NULL;
    if (p->done_tail) p->done_tail->next = t;
    else p->done = t;
    p->done_tail = t;
    uv_mutex_unlock(&p->lock);
    if (p->notify) p->notify(p->notify_user);
    uv_mutex_lock(&p->lock);
}

/* Worker thread: help loops first (a running task waits on them), then take tasks. */
static void worker(void *arg)
{
    rs__pool *p = arg;
    uv_mutex_lock(&p->lock);
    while (!p->stop) {
        loop_job *j = open_job(p);
        if (j) {
            j->helpers++;
            work_on(p, j);
            continue;
        }
        rs__task *t = p->tasks;
        if (t) {
            p->tasks = t->next;
            if (!p->tasks) p->tasks_tail = NULL;
            run_task(p, t);
            continue;
        }
        uv_cond_wait(&p->work, &p->lock);
    }
    uv_mutex_unlock(&p->lock);
}

int rs__pool_create(rs__pool **out, unsigned threads, void (*notify)(void *user), void *notify_user)
{
    rs__pool *p = calloc(1, sizeof *p);
    if (!p) return RS_ENOMEM;
    if (threads > MAX_THREADS) threads = MAX_THREADS;
    p->notify = notify, p->notify_user = notify_user;
    if (uv_mutex_init(&p->lock) < 0) goto fail_mutex;
    if (uv_cond_init(&p->work) < 0) goto fail_work;
    if (uv_cond_init(&p->finished) < 0) goto fail_finished;
    for (; p->thread_count < threads; p->thread_count++)
        if (uv_thread_create(&p->threads[p->thread_count], worker, p) != 0) break;
    if (p->thread_count < threads && threads > 0 && p->thread_count == 0) {
        rs__pool_free(p);
        return RS_ENOMEM;
    }
    *out = p;
    return 0;
fail_finished:
    uv_cond_destroy(&p->work);
fail_work:
    uv_mutex_destroy(&p->lock);
fail_mutex:
    free(p);
    return RS_ENOMEM;
}

void rs__pool_free(rs__pool *p)
{
    if (!p) return;
    uv_mutex_lock(&p->lock);
    p->stop = 1;
    uv_cond_broadcast(&p->work);
    uv_mutex_unlock(&p->lock);
    for (unsigned t = 0; t < p->thread_count; t++) uv_thread_join(&p->threads[t]);
    uv_cond_destroy(&p->finished);
    uv_cond_destroy(&p->work);
    uv_mutex_destroy(&p->lock);
    free(p);
}

unsigned rs__pool_threads(const rs__pool *p) { return p ? p->thread_count : 0; }

void rs__pool_submit(rs__pool *p, rs__task *t)
{
    uv_mutex_lock(&p->lock);
    t->next = NULL;
    if (p->tasks_tail) p->tasks_tail->next = t;
    else p->tasks = t;
    p->tasks_tail = t;
    uv_cond_signal(&p->work);
    uv_mutex_unlock(&p->lock);
}

rs__task *rs__pool_collect(rs__pool *p)
{
    uv_mutex_lock(&p->lock);
    rs__task *t = p->done;
    if (t) {
        p->done = t->next;
        if (!p->done) p->done_tail = NULL;
        t->next = NULL;
    }
    uv_mutex_unlock(&p->lock);
    return t;
}

void rs__pool_reap(rs__pool *p)
{
    rs__task *t;
    while ((t = rs__pool_collect(p)) != NULL)
        if (t->done) t->done(t);
}

/* Without a pool: threads - 1 threads started for this loop alone, the caller working too. */
typedef struct spawned_job {
    const loop_job *j;
    atomic_size_t next;
} spawned_job;

static void spawned_worker(void *arg)
{
    spawned_job *s = arg;
    const loop_job *j = s->j;
    for (;;) {
        size_t b = atomic_fetch_add(&s->next, j->chunk);
        if (b >= j->n) break;
        j->fn(j->user, b, j->n - b > j->chunk ? b + j->chunk : j->n);
    }
}

static int spawned_for(unsigned threads, const loop_job *j)
{
    spawned_job s = {j, 0};
    atomic_init(&s.next, 0);
    uv_thread_t tid[MAX_THREADS];
    unsigned started = 0;
    for (; started + 1 < threads; started++)
        if (uv_thread_create(&tid[started], spawned_worker, &s) != 0) break;
    spawned_worker(&s);
    for (unsigned t = 0; t < started; t++) uv_thread_join(&tid[t]);
    return 0;
}

int rs__pool_for(rs__pool *p, unsigned threads, size_t n, size_t grain, rs__range_fn fn, void *user)
{
    if (grain == 0) grain = 1;
    if (threads <= 1 || n <= grain) {
        if (n) fn(user, 0, n);
        return 0;
    }
    if (threads > MAX_THREADS) threads = MAX_THREADS;
    loop_job j = {fn, user, n, loop_chunk(threads, n, grain), 0, 0, 0, 0, threads - 1, NULL};
    j.chunks = (n + j.chunk - 1) / j.chunk;
    if (!p || p->thread_count == 0) return spawned_for(threads, &j);
    uv_mutex_lock(&p->lock);
    j.next_job = p->jobs;
    p->jobs = &j;
    uv_cond_broadcast(&p->work);
    work_on(p, &j);
    unlist_job(p, &j);
    while (j.finished < j.chunks) uv_cond_wait(&p->finished, &p->lock);
    uv_mutex_unlock(&p->lock);
    return 0;
}
