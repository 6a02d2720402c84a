/* pool.h - the run's worker threads (pool.c): parallel loops (rs__parallel_for, declared in
 * internal.h) and tasks queued by the loop thread and collected back by it. */
#ifndef RS_POOL_H
#define RS_POOL_H

#include "internal.h"

/* A unit of work for a worker. The caller owns it; the pool links it while it is queued or done. */
typedef struct rs__task {
    void (*run)(struct rs__task *t);   /* runs on a worker thread */
    struct rs__task *next;             /* the pool's */
} rs__task;

/* Start threads workers (0: loops run on their caller alone, tasks are never run). notify(user) is
 * called on a worker each time a task has finished (e.g. uv_async_send); may be NULL. */
int rs__pool_create(rs__pool **out, unsigned threads, void (*notify)(void *user), void *notify_user);
/* Stop and join the workers; tasks still queued are not run. Accepts NULL. */
void rs__pool_free(rs__pool *p);
/* Worker threads of p (0 for NULL). */
unsigned rs__pool_threads(const rs__pool *p);
/* Queue t; it runs on a worker, then waits for rs__pool_collect. Thread-safe. */
void rs__pool_submit(rs__pool *p, rs__task *t);
/* A finished task, in the order they finished, or NULL if none is waiting. Thread-safe. */
rs__task *rs__pool_collect(rs__pool *p);

#endif /* RS_POOL_H */
