/* spill.c - zstd-compressed chunks of points in an anonymous temporary file (rs__tmp_anon), written
 * and read through libuv's file API.
 *
 * A chunk is the byte-shuffled structure of arrays of its points (x[], y[], z[] as doubles, then
 * nx[], ny[], nz[] as floats if the spill has normals, then the attribute rows as stride byte planes
 * if it has attributes: byte b of every point's row together): byte plane b of every value together, so the sign, exponent and high
 * mantissa bytes, nearly constant inside a tile, compress well even at zstd's fastest levels. Writers
 * reserve their offset with an atomic add, so any number of threads append to one file at once. */
#include <stdatomic.h>
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <uv.h>
#include <zstd.h>

#include "stream/stream.h"

struct rs__spill {
    uv_loop_t *loop;
    uv_file fd;
    int level, with_normals;
    int named;                 /* a file of a work directory (rs__spill_create_file), not unlinked */
    size_t attr_stride;        /* bytes of a point's attribute row (0: none) */
    atomic_uint_fast64_t end;  /* bytes reserved so far */
    atomic_int failed;         /* set by the first failed read or write, which then writes error */
    char path[4096];           /* for messages (unlinked once open) */
    size_t seg_count;          /* rs__spill_open_files: the files one after another in one offset space */
    uv_file *seg_fd;           /* seg_count files (the last is fd, where appends go) */
    uint64_t *seg_base;        /* offset of each file's byte 0 */
    char **seg_path;
    char error[512];           /* "PATH (temporary, unlinked): write of N bytes at byte M: reason" */
};

/* Raw (unshuffled, unpacked) bytes of count points. */
static size_t raw_bytes(size_t count, int with_normals, size_t attr_stride)
{
    return count * (3 * sizeof(double) + (with_normals ? 3 * sizeof(float) : 0) + attr_stride);
}

uint64_t rs__coder_bytes(int with_normals)
{
    return rs__coder_bytes_attrs(with_normals, 0);
}

uint64_t rs__coder_bytes_attrs(int with_normals, size_t attr_stride)
{
    size_t raw = raw_bytes(RS__CHUNK_MAX, with_normals, attr_stride);
    /* two raw-sized buffers and the zstd contexts of a fast level (about 1.5 MiB together) */
    return (uint64_t)raw + ZSTD_compressBound(raw) + ((uint64_t)3 << 19);
}

void rs__coder_free(rs__coder *c)
{
    if (!c) return;
    ZSTD_freeCCtx(c->cctx);
    ZSTD_freeDCtx(c->dctx);
    free(c->raw);
    free(c->packed);
    memset(c, 0, sizeof *c);
}

/* Make the coder's buffers hold raw bytes of shuffled data and their compressed form. */
static int coder_reserve(rs__coder *c, size_t raw)
{
    size_t bound = ZSTD_compressBound(raw);
    if (raw > c->raw_cap) {
        unsigned char *p = realloc(c->raw, raw);
        if (!p) return RS_ENOMEM;
        c->raw = p, c->raw_cap = raw;
    }
    if (bound > c->packed_cap) {
        unsigned char *p = realloc(c->packed, bound);
        if (!p) return RS_ENOMEM;
        c->packed = p, c->packed_cap = bound;
    }
    return 0;
}

/* Byte planes of n values of size sz (from src, stride stride bytes) appended at dst. */
static unsigned char *shuffle(unsigned char *dst, const unsigned char *src, size_t n, size_t sz,
                              size_t stride)
{
    for (size_t b = 0; b < sz; b++) {
        const unsigned char *s = src + b;
        for (size_t i = 0; i < n; i++, s += stride) *dst++ = *s;
    }
    return dst;
}

/* Inverse of shuffle: n values of size sz written to dst with stride stride bytes. */
static const unsigned char *unshuffle(unsigned char *dst, const unsigned char *src, size_t n, size_t sz,
                                      size_t stride)
{
    for (size_t b = 0; b < sz; b++) {
        unsigned char *d = dst + b;
        for (size_t i = 0; i < n; i++, d += stride) *d = *src++;
    }
    return src;
}

int rs__spill_open(rs__spill **out, void *loop, const char *dir, const char *name, int level,
                   int with_normals, char *err, size_t err_size)
{
    char path[4096];
    if ((size_t)snprintf(path, sizeof path, "%s/%s", dir, name) >= sizeof path) {
        snprintf(err, err_size, "%s: temporary path too long", dir);
        return RS_EPARAM;
    }
    rs__spill *s = calloc(1, sizeof *s);
    if (!s) return RS_ENOMEM;
    int fd = rs__tmp_anon(dir, name, 1);   /* no name on disk, even after SIGKILL (tmpfile.c) */
    if (fd < 0) {
        snprintf(err, err_size, "%s: cannot create: %s", path, strerror(-fd));
        free(s);
        return RS_EIO;
    }
    s->loop = loop, s->fd = fd, s->level = level, s->with_normals = with_normals != 0;
    atomic_init(&s->end, 0);
    atomic_init(&s->failed, 0);
    memcpy(s->path, path, sizeof path);
    *out = s;
    return 0;
}

/* A spill on the named file path (distributed runs, stream_dist.c): create (truncating), or open an
 * existing one whose data then starts at its current size. */
static int spill_open_named(rs__spill **out, void *loop, const char *path, int create, int level, int with_normals,
                            char *err, size_t err_size)
{
    if (strlen(path) >= sizeof((rs__spill *)0)->path) {
        snprintf(err, err_size, "%.300s: path too long", path);
        return RS_EPARAM;
    }
    rs__spill *s = calloc(1, sizeof *s);
    if (!s) return RS_ENOMEM;
    uv_fs_t req;
    int fd = uv_fs_open(loop, &req, path, create ? UV_FS_O_RDWR | UV_FS_O_CREAT | UV_FS_O_TRUNC : UV_FS_O_RDWR, 0644, NULL);
    uv_fs_req_cleanup(&req);
    int64_t size = 0;
    if (fd >= 0 && !create) {
        int r = uv_fs_fstat(loop, &req, fd, NULL);
        size = r < 0 ? r : (int64_t)req.statbuf.st_size;
        uv_fs_req_cleanup(&req);
        if (r < 0) {
            uv_fs_close(loop, &req, fd, NULL);
            uv_fs_req_cleanup(&req);
            fd = r;
        }
    }
    if (fd < 0) {
        snprintf(err, err_size, "%.300s: cannot %s: %s", path, create ? "create" : "open", uv_strerror(fd));
        free(s);
        return RS_EIO;
    }
    s->loop = loop, s->fd = fd, s->level = level, s->with_normals = with_normals != 0, s->named = 1;
    atomic_init(&s->end, (uint_fast64_t)size);
    atomic_init(&s->failed, 0);
    snprintf(s->path, sizeof s->path, "%s", path);
    *out = s;
    return 0;
}

int rs__spill_create_file(rs__spill **out, void *loop, const char *path, int level, int with_normals, char *err,
                          size_t err_size)
{
    return spill_open_named(out, loop, path, 1, level, with_normals, err, err_size);
}

int rs__spill_open_file(rs__spill **out, void *loop, const char *path, int level, int with_normals, char *err,
                        size_t err_size)
{
    return spill_open_named(out, loop, path, 0, level, with_normals, err, err_size);
}

int rs__spill_open_files(rs__spill **out, void *loop, const char *const *paths, const uint64_t *sizes, size_t n,
                         int level, int with_normals, char *err, size_t err_size)
{
    if (n == 0) return RS_EPARAM;
    if (n == 1) return spill_open_named(out, loop, paths[0], 0, level, with_normals, err, err_size);
    rs__spill *s = NULL;
    uv_file *fd = rs__calloc_array(n, sizeof *fd);
    uint64_t *base = rs__calloc_array(n, sizeof *base);
    char **path = rs__calloc_array(n, sizeof *path);
    int rc = fd && base && path ? 0 : RS_ENOMEM;
    uint64_t at = 0;
    size_t opened = 0;
    for (; rc == 0 && opened < n; opened++) {
        rs__spill *one = NULL;
        rc = spill_open_named(&one, loop, paths[opened], 0, level, with_normals, err, err_size);
        if (rc < 0) break;
        fd[opened] = one->fd, base[opened] = at, at += opened + 1 < n ? sizes[opened] : atomic_load(&one->end);
        if (opened + 1 == n && at < base[opened] + sizes[opened]) at = base[opened] + sizes[opened];
        path[opened] = malloc(strlen(paths[opened]) + 1);
        if (path[opened]) strcpy(path[opened], paths[opened]);
        if (opened + 1 == n) s = one;
        else free(one);
        if (!path[opened]) rc = RS_ENOMEM;
    }
    if (rc == 0) {
        s->seg_count = n, s->seg_fd = fd, s->seg_base = base, s->seg_path = path;
        atomic_store(&s->end, (uint_fast64_t)at);   /* appends go after the last file's end */
        *out = s;
        return 0;
    }
    for (size_t i = 0; i < opened && fd; i++) {
        uv_fs_t req;
        uv_fs_close(loop, &req, fd[i], NULL);
        uv_fs_req_cleanup(&req);
        free(path[i]);
    }
    free(s);   /* its descriptor was fd[n - 1] */
    free(fd), free(base), free(path);
    if (rc == RS_ENOMEM) snprintf(err, err_size, "out of memory");
    return rc;
}

int rs__spill_sync(rs__spill *s)
{
    uv_fs_t req;
    int r = uv_fs_fsync(s->loop, &req, s->fd, NULL);
    uv_fs_req_cleanup(&req);
    if (r < 0 && !atomic_exchange(&s->failed, 1))
        snprintf(s->error, sizeof s->error, "%.300s: fsync: %.100s", s->path, uv_strerror(r));
    return r < 0 ? RS_EIO : 0;
}

void rs__spill_close(rs__spill *s)
{
    if (!s) return;
    uv_fs_t req;
    for (size_t i = 0; i + 1 < s->seg_count; i++) {   /* the last is fd */
        uv_fs_close(s->loop, &req, s->seg_fd[i], NULL);
        uv_fs_req_cleanup(&req);
    }
    for (size_t i = 0; i < s->seg_count; i++) free(s->seg_path[i]);
    free(s->seg_fd), free(s->seg_base), free(s->seg_path);
    uv_fs_close(s->loop, &req, s->fd, NULL);
    uv_fs_req_cleanup(&req);
    free(s);
}

int rs__spill_has_normals(const rs__spill *s) { return s->with_normals; }

void rs__spill_set_attrs(rs__spill *s, size_t attr_stride) { s->attr_stride = attr_stride; }

uint64_t rs__spill_size(const rs__spill *s) { return atomic_load(&((rs__spill *)s)->end); }

const char *rs__spill_error(rs__spill *s)
{
    if (!atomic_load(&s->failed))
        snprintf(s->error, sizeof s->error, "%.300s%s: I/O error", s->path, s->named ? "" : " (temporary, unlinked)");
    return s->error;
}

/* Record the first failure of a transfer of len bytes at off (r: libuv's result, 0 = end of file). */
static int io_fail(rs__spill *s, const char *path, int writing, size_t len, uint64_t off, int r)
{
    if (atomic_exchange(&s->failed, 1)) return RS_EIO;
    snprintf(s->error, sizeof s->error, "%.300s%s: %s of %zu bytes at byte %llu: %.100s", path,
             s->named ? "" : " (temporary, unlinked)", writing ? "write" : "read", len, (unsigned long long)off,
             r < 0 ? uv_strerror(r) : writing ? "nothing written" : "unexpected end of file");
    return RS_EIO;
}

/* The file holding byte off of the spill's offset space and off in it (files of rs__spill_open_files:
 * the last one whose base is at most off; a chunk lies in one file). */
static uv_file file_at(const rs__spill *s, uint64_t *off, const char **path)
{
    *path = s->path;
    if (!s->seg_count) return s->fd;
    size_t lo = 0, hi = s->seg_count;
    while (hi - lo > 1) {
        size_t mid = lo + (hi - lo) / 2;
        if (s->seg_base[mid] <= *off) lo = mid;
        else hi = mid;
    }
    *off -= s->seg_base[lo];
    *path = s->seg_path[lo] ? s->seg_path[lo] : s->path;
    return s->seg_fd[lo];
}

/* pwrite/pread of exactly len bytes at off through libuv (synchronous calls). */
static int file_io(rs__spill *s, int writing, unsigned char *p, size_t len, uint64_t off)
{
    uint64_t at = off;
    const char *path;
    uv_file fd = file_at(s, &at, &path);
    while (len) {
        uv_fs_t req;
        uv_buf_t buf = uv_buf_init((char *)p, (unsigned)RS_MIN(len, (size_t)1 << 30));
        int r = writing ? uv_fs_write(s->loop, &req, fd, &buf, 1, (int64_t)at, NULL)
                        : uv_fs_read(s->loop, &req, fd, &buf, 1, (int64_t)at, NULL);
        uv_fs_req_cleanup(&req);
        if (r <= 0) return io_fail(s, path, writing, len, at, r);
        p += r, len -= (size_t)r, off += (uint64_t)r, at += (uint64_t)r;
    }
    return 0;
}

int rs__spill_write(rs__spill *s, rs__coder *c, const double *xyz, const float *nrm, size_t count,
                    rs__chunk *out)
{
    return rs__spill_write_attrs(s, c, xyz, nrm, NULL, count, out);
}

int rs__spill_write_attrs(rs__spill *s, rs__coder *c, const double *xyz, const float *nrm, const void *attr,
                          size_t count, rs__chunk *out)
{
    if (count == 0 || count > RS__CHUNK_MAX || (s->attr_stride && !attr)) return RS_EPARAM;
    size_t raw = raw_bytes(count, s->with_normals, s->attr_stride);
    RS_TRY(coder_reserve(c, raw));
    if (!c->cctx && !(c->cctx = ZSTD_createCCtx())) return RS_ENOMEM;
    unsigned char *d = c->raw;
    for (int a = 0; a < 3; a++)
        d = shuffle(d, (const unsigned char *)(xyz + a), count, sizeof(double), 3 * sizeof(double));
    for (int a = 0; s->with_normals && a < 3; a++)
        d = shuffle(d, (const unsigned char *)(nrm + a), count, sizeof(float), 3 * sizeof(float));
    if (s->attr_stride) d = shuffle(d, attr, count, s->attr_stride, s->attr_stride);
    size_t z = ZSTD_compressCCtx(c->cctx, c->packed, c->packed_cap, c->raw, raw, s->level);
    if (ZSTD_isError(z)) return RS_ENOMEM;
    uint64_t off = atomic_fetch_add(&s->end, (uint_fast64_t)z);
    RS_TRY(file_io(s, 1, c->packed, z, off));
    out->offset = off, out->bytes = (uint32_t)z, out->count = (uint32_t)count;
    return 0;
}

int rs__spill_read(rs__spill *s, rs__coder *c, const rs__chunk *ch, double *xyz, float *nrm)
{
    return rs__spill_read_attrs(s, c, ch, xyz, nrm, NULL);
}

int rs__spill_read_attrs(rs__spill *s, rs__coder *c, const rs__chunk *ch, double *xyz, float *nrm, void *attr)
{
    size_t count = ch->count, raw = raw_bytes(count, s->with_normals, s->attr_stride);
    if (count == 0 || count > RS__CHUNK_MAX || ch->bytes > ZSTD_compressBound(raw)) return RS_EFORMAT;
    RS_TRY(coder_reserve(c, raw));
    if (!c->dctx && !(c->dctx = ZSTD_createDCtx())) return RS_ENOMEM;
    RS_TRY(file_io(s, 0, c->packed, ch->bytes, ch->offset));
    size_t got = ZSTD_decompressDCtx(c->dctx, c->raw, raw, c->packed, ch->bytes);
    if (ZSTD_isError(got) || got != raw) return RS_EFORMAT;
    const unsigned char *p = c->raw;
    for (int a = 0; a < 3; a++)
        p = unshuffle((unsigned char *)(xyz + a), p, count, sizeof(double), 3 * sizeof(double));
    if (nrm && !s->with_normals) memset(nrm, 0, 3 * count * sizeof *nrm);
    for (int a = 0; s->with_normals && a < 3; a++)
        p = nrm ? unshuffle((unsigned char *)(nrm + a), p, count, sizeof(float), 3 * sizeof(float))
                : p + count * sizeof(float);
    if (attr && s->attr_stride) unshuffle(attr, p, count, s->attr_stride, s->attr_stride);
    return 0;
}

int rs__spill_put(rs__spill *s, rs__coder *c, const void *data, size_t size, rs__chunk *out)
{
    if (size == 0 || size > UINT32_MAX) return RS_EPARAM;
    size_t bound = ZSTD_compressBound(size);
    if (bound > c->packed_cap) {
        unsigned char *p = realloc(c->packed, bound);
        if (!p) return RS_ENOMEM;
        c->packed = p, c->packed_cap = bound;
    }
    if (!c->cctx && !(c->cctx = ZSTD_createCCtx())) return RS_ENOMEM;
    size_t z = ZSTD_compressCCtx(c->cctx, c->packed, c->packed_cap, data, size, s->level);
    if (ZSTD_isError(z)) return RS_ENOMEM;
    uint64_t off = atomic_fetch_add(&s->end, (uint_fast64_t)z);
    RS_TRY(file_io(s, 1, c->packed, z, off));
    out->offset = off, out->bytes = (uint32_t)z, out->count = (uint32_t)size;
    return 0;
}

int rs__spill_get(rs__spill *s, rs__coder *c, const rs__chunk *ch, void *data)
{
    if (ch->count == 0 || ch->bytes > ZSTD_compressBound(ch->count)) return RS_EFORMAT;
    if (ch->bytes > c->packed_cap) {
        unsigned char *p = realloc(c->packed, ch->bytes);
        if (!p) return RS_ENOMEM;
        c->packed = p, c->packed_cap = ch->bytes;
    }
    if (!c->dctx && !(c->dctx = ZSTD_createDCtx())) return RS_ENOMEM;
    RS_TRY(file_io(s, 0, c->packed, ch->bytes, ch->offset));
    size_t got = ZSTD_decompressDCtx(c->dctx, data, ch->count, c->packed, ch->bytes);
    return ZSTD_isError(got) || got != ch->count ? RS_EFORMAT : 0;
}
