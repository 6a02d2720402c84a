/* internal.h - rs__ helpers shared by every layer of the library: RS_TRY, checked allocation, the
 * clock and messages, the context, and the parallel for (implemented in stream/pool.c). The layers
 * and the rules between them are in src/README.md (checked by make check-deps). */
#ifndef RS_INTERNAL_H
#define RS_INTERNAL_H

#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include "resplat.h"

#define RS_TRY(e)                    \
    do {                             \
        int rs__rc = (e);            \
        if (rs__rc < 0) return rs__rc; \
    } while (0)

/* Largest coordinate magnitude taken: squared distances of any two points stay finite in double and
 * their distances (bandwidths, splat axes) in float. */
#define RS_COORD_MAX 1e18

#define RS_MIN(a, b) ((a) < (b) ? (a) : (b))
#define RS_MAX(a, b) ((a) > (b) ? (a) : (b))

/* ---- memory (alloc.c) -------------------------------------------------------------------------- */
/* malloc(n * elem) with overflow check; NULL on overflow or failure. n == 0 gives a valid pointer. */
void *rs__malloc_array(size_t n, size_t elem);
void *rs__calloc_array(size_t n, size_t elem);
/* realloc with overflow check; on failure the old block is left alone and NULL returned. */
void *rs__realloc_array(void *p, size_t n, size_t elem);
/* Grow *p (holding *cap elements) to at least need elements, doubling. 0 or RS_ENOMEM. */
int rs__grow(void **p, size_t *cap, size_t need, size_t elem);

/* ---- a worker's scratch arena (arena.c) -------------------------------------------------------- */
/* Arrays for one tile, given back all at once by rs__arena_reset (the pages stay mapped for the next
 * tile). Every function takes NULL for "no arena": then they are rs__malloc_array, rs__calloc_array
 * and free. One thread at a time. */
typedef struct rs__arena rs__arena;
/* reserve: address space mapped at once for the first block (0: none); memory is used only as the
 * arrays touch it. */
int rs__arena_create(rs__arena **out, size_t reserve);
/* Unmap everything; accepts NULL. */
void rs__arena_free(rs__arena *a);
/* n * elem bytes, 64-byte aligned, valid until the next reset; NULL on overflow or failure. */
void *rs__arena_array(rs__arena *a, size_t n, size_t elem);
void *rs__arena_calloc(rs__arena *a, size_t n, size_t elem);
/* Give p back: free(p) without an arena, nothing with one (the reset does it). */
void rs__arena_release(rs__arena *a, void *p);
/* Every array of a given back; the memory is kept for reuse. */
void rs__arena_reset(rs__arena *a);
/* Most bytes handed out between two resets; bytes mapped now. */
size_t rs__arena_peak(const rs__arena *a);
size_t rs__arena_mapped(const rs__arena *a);

/* ---- misc (util.c) ----------------------------------------------------------------------------- */
/* Monotonic wall clock, seconds. */
double rs__now(void);
/* buf = "place: " followed by the formatted message, truncated to size. */
void rs__vmessage(char *buf, size_t size, const char *place, const char *fmt, va_list ap);
/* snprintf into ctx's error buffer (nothing if ctx is NULL); returns status unchanged so callers can
 * `return rs__ctx_fail(...)`. An argument may be ctx's own message: it is formatted aside first. */
int rs__ctx_fail(rs_ctx *ctx, int status, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;
/* The same with a va_list and, if place is not NULL, "place: " in front (rs__vmessage). */
int rs__ctx_vfail(rs_ctx *ctx, int status, const char *place, const char *fmt, va_list ap);

/* The context: parameters and the detail message of the last failure of anything given it (directly,
 * or through a reader, writer or evaluator opened with it). */
typedef struct rs__pool rs__pool;   /* worker threads started once (parallel for below; stream/pool.h) */

struct rs_ctx {
    rs_params params;
    char error[512];
    volatile const int *cancel;   /* borrowed: the run stops with RS_EINTERRUPTED once *cancel != 0 */
    rs__pool *pool;               /* borrowed: the run's workers that help its loops (NULL: none) */
    rs__arena *arena;             /* borrowed: a worker's scratch for one tile (NULL: the heap) */
    double weight_floor;          /* > 0: the curvedness floor the tiles of a run share (refine.c) */
};

/* 1 if ctx's run was asked to stop. */
static inline int rs__cancelled(const rs_ctx *ctx) { return ctx && ctx->cancel && *ctx->cancel; }

/* ---- parallel for on the run's threads (stream/pool.c) ----------------------------------------- */
/* Start threads workers (0: loops run on their caller alone). notify(user) is called on a worker
 * each time a task (stream/pool.h) has finished; may be NULL. 0 or RS_ENOMEM. */
int rs__pool_create(rs__pool **out, unsigned threads, void (*notify)(void *user), void *notify_user);
/* Stop and join the workers; tasks still queued are not run. Accepts NULL. */
void rs__pool_free(rs__pool *p);
typedef void (*rs__range_fn)(void *user, size_t begin, size_t end);
/* Run fn over [0, n) in chunks of at least grain items on up to threads threads (the caller's among
 * them) and wait. With a pool its workers help; without (NULL), threads - 1 threads are started for
 * this call. Chunk boundaries depend only on n, threads and grain, so results written per item are
 * deterministic. Several threads may run loops on one pool at once. */
int rs__pool_for(rs__pool *pool, unsigned threads, size_t n, size_t grain, rs__range_fn fn, void *user);

/* ---- a reader on a byte range of its file (io_read.c; the parallel partition, stream_dist.c) ------- */
/* Make the freshly opened reader r (no point read yet) deliver only the records of its input file
 * that start in the bytes [begin, end) (end UINT64_MAX: to the end of the file, whatever follows the
 * points read as the whole-file reader would): fixed-size records of binary PLY (the vertex element
 * first) and LAS, text lines of XYZ (a line belongs to the range holding its first byte; begin 0 takes
 * the header). Messages keep whole-file places (record numbers, byte offsets, line numbers). *first
 * is the input's index of the range's first point, or UINT64_MAX if only a count of the lines before
 * could tell (text). For begin > 0 the header's warnings are dropped (the range at 0 has them).
 * 1 if done, 0 if the input or its format cannot be read in ranges (a pipe, zstd, ASCII PLY, PTS,
 * OBJ; r unchanged), or <0 with r's message set. */
int rs__reader_range(rs_reader *r, uint64_t begin, uint64_t end, uint64_t *first);

/* ---- files that leave nothing behind (tmpfile.c) ------------------------------------------------ */
/* A read-write file in dir that has no name: O_TMPFILE where dir's filesystem has it (try_anon), else
 * dir/prefix-XXXXXX created and unlinked at once. The descriptor, or -errno. */
int rs__tmp_anon(const char *dir, const char *prefix, int try_anon);

/* An output under construction: anonymous in the target's directory (anon), or, where the filesystem
 * lacks O_TMPFILE or /proc is missing, named tmp = ".NAME.tmp.XXXXXX" beside it (named). */
typedef struct {
    int fd;
    int anon, named;   /* named: tmp exists on disk and is ours to remove */
    char *tmp;
} rs__outfile;
/* Open o for path with permission bits mode (try_anon 0: the named fallback only). 0, or -errno
 * with nothing to abandon. */
int rs__out_create(rs__outfile *o, const char *path, unsigned mode, int try_anon);
/* Close o and put it at path, replacing any old file atomically; on failure the old file is
 * untouched and rs__out_abandon still removes what is ours. 0 or -errno. */
int rs__out_commit(rs__outfile *o, const char *path);
/* Close o and remove its temporary name, if any; nothing if o->tmp is NULL (never created). */
void rs__out_abandon(rs__outfile *o);

/* ---- attribute rows (attr.c) ---------------------------------------------------------------------- */
/* v as a float, infinite beyond the float range (where a cast is undefined). */
float rs__attr_f32(double v);
/* Offsets and stride of s from its attributes' types: doubles first, then floats, in order. */
void rs__attr_layout(rs_attr_schema *s);
/* RS_ATTR_MAJORITY for the categorical names (classification, return_number, number_of_returns,
 * point_source_id), else RS_ATTR_MEAN. */
rs_attr_kind rs__attr_kind_of(const char *name);
/* The splat's row out (s->stride bytes) from its cluster's m rows rows[0..m): per attribute the mean,
 * or the most frequent value with ties to the lowest. scratch holds m doubles. */
void rs__attr_reduce(const rs_attr_schema *s, void *out, const unsigned char *const *rows, size_t m, double *scratch);
/* The attribute whose values are classes that no splat may mix ("classification"): its index in s, or
 * -1 (s may be NULL). */
int rs__attr_class_index(const rs_attr_schema *s);
/* The class key of a row's attribute a (rs__attr_class_index): equal keys for equal values as floats
 * (-0 as 0, every NaN alike), ordered as the values. */
uint32_t rs__attr_class_key(const rs_attr_schema *s, const void *row, int a);
/* The class keys of the n rows rows[0..n) into *out (malloc'd, owned by the caller), or *out NULL
 * when s has no class attribute. 0 or RS_ENOMEM. */
int rs__attr_class_keys(const rs_attr_schema *s, const unsigned char *rows, size_t n, uint32_t **out);

#endif /* RS_INTERNAL_H */
