/* pool.h - the run's worker threads (pool.c): parallel loops (rs__pool_for, declared in
 * internal.h) and tasks queued by the loop thread and collected back by it. */
#ifndef RS_POOL_H
#define RS_POOL_H

#include "internal.h"

/* A unit of work for a worker. The caller owns it; the pool links it while it is queued or done. */
typedef struct rs__task {
    void (*run)(struct rs__task *t);   /* runs on a worker thread */
    void (*done)(struct rs__task *t);  /* for whoever collects it (the loop thread); may be NULL */
    struct rs__task *next;             /* the pool's */
} rs__task;

/* Worker threads of p (0 for NULL). */
unsigned rs__pool_threads(const rs__pool *p);
/* Queue t; it runs on a worker, then waits for rs__pool_collect. Thread-safe. */
void rs__pool_submit(rs__pool *p, rs__task *t);
/* A finished task, in the order they finished, or NULL if none is waiting. Thread-safe. */
rs__task *rs__pool_collect(rs__pool *p);
/* Collect every finished task and call its done. */
void rs__pool_reap(rs__pool *p);

#endif /* RS_POOL_H */
