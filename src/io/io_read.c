/* io_read.c - the rs_reader object: buffered input from a file or stdin, transparent streaming zstd
 * decompression (ZSTD_decompressStream), format detection from content (PLY "ply", LAS "LASF", OBJ
 * keywords, else XYZ text), dispatch to the format modules, and the shared number parser.
 * Nothing here seeks, so every format reads from a pipe. */
#define _GNU_SOURCE   /* F_SETPIPE_SZ, where the system has it */
#include <stdio.h>
#include <errno.h>
#include <fcntl.h>
#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zstd.h>

#include "io/io.h"

#define ZBUF_CAP ((size_t)1 << 18)
#define MAX_WARNINGS 100

/* ---- raw and zstd input ----------------------------------------------------------------------- */

/* read() that retries on EINTR. */
static ssize_t read_fd(int fd, void *dst, size_t n)
{
    ssize_t k;
    do k = read(fd, dst, n);
    while (k < 0 && errno == EINTR);
    return k;
}

/* Up to n raw bytes from the memory source, or else from the descriptor. A memory source never gives
 * more than its size in total, so a buffer of mem_size + 1 bytes holds whatever it gives (rs__in_open). */
static ssize_t read_src(rs__in *in, void *dst, size_t n)
{
    if (!in->mem) return read_fd(in->fd, dst, n);
    size_t k = RS_MIN(n, in->mem_size - in->mem_pos);
    memcpy(dst, in->mem + in->mem_pos, k);
    in->mem_pos += k;
    return (ssize_t)k;
}

/* Append raw bytes to buf. Returns bytes added, 0 at end, <0 on error. */
static int fill_raw(rs__in *in)
{
    if (in->raw_eof) return 0;
    ssize_t k = read_src(in, in->buf + in->len, in->cap - in->len);
    if (k < 0) {
        in->why = strerror(errno);
        return RS_EIO;
    }
    if (k == 0) in->raw_eof = 1;
    in->len += (size_t)k;
    return (int)(k > 0);
}

/* Make zin the compressed bytes not yet decoded: the rest of a memory source in place, else zbuf,
 * refilled from the descriptor when it is used up. 0, or RS_EIO. */
static int zstd_input(rs__in *in, ZSTD_inBuffer *zin)
{
    if (in->mem) {
        *zin = (ZSTD_inBuffer){in->mem, in->mem_size, in->mem_pos};
        in->raw_eof = in->mem_pos == in->mem_size;
        return 0;
    }
    if (in->zpos == in->zlen && !in->raw_eof) {
        ssize_t k = read_src(in, in->zbuf, ZBUF_CAP);
        if (k < 0) {
            in->why = strerror(errno);
            return RS_EIO;
        }
        in->zpos = 0;
        in->zlen = (size_t)k;
        if (k == 0) in->raw_eof = 1;
    }
    *zin = (ZSTD_inBuffer){in->zbuf, in->zlen, in->zpos};
    return 0;
}

/* Decode more zstd output into buf. Returns 1 if bytes were added, 0 at a clean end, <0 on error. */
static int fill_zstd(rs__in *in)
{
    ZSTD_outBuffer out = {in->buf, in->cap, in->len};
    for (;;) {
        ZSTD_inBuffer zin;
        RS_TRY(zstd_input(in, &zin));
        if (zin.pos == zin.size && in->raw_eof) {
            if (in->zret == 0 || in->zret == (size_t)-1) return out.pos > in->len;
            in->why = "zstd frame truncated";
            return RS_ETRUNCATED;
        }
        size_t ret = ZSTD_decompressStream((ZSTD_DStream *)in->zds, &out, &zin);
        *(in->mem ? &in->mem_pos : &in->zpos) = zin.pos;
        if (ZSTD_isError(ret)) {
            in->why = ZSTD_getErrorName(ret);
            return RS_EFORMAT;
        }
        in->zret = ret;
        if (out.pos > in->len) {
            in->len = out.pos;
            return 1;
        }
    }
}

/* Double the buffer of a memory source that holds fewer than RS__IN_CAP bytes (the first frame's
 * content size was its guess) and is full while more may come. 0 or RS_ENOMEM. */
static int widen(rs__in *in)
{
    size_t cap = RS_MIN(2 * in->cap, RS__IN_CAP);
    unsigned char *wide = realloc(in->buf, cap + 1);
    if (!wide) {
        in->why = "out of memory";
        return RS_ENOMEM;
    }
    in->buf = wide;
    in->cap = cap;
    return 0;
}

int rs__in_fill(rs__in *in)
{
    if (in->cancel && *in->cancel) {
        in->why = "interrupted";
        return RS_EINTERRUPTED;
    }
    if (in->eof) return 0;
    if (in->pos > 0) {
        memmove(in->buf, in->buf + in->pos, in->len - in->pos);
        in->offset += in->pos;
        in->len -= in->pos;
        in->pos = 0;
    }
    if (in->len == in->cap) {
        if (!in->zds && in->mem && in->mem_pos == in->mem_size) {   /* the whole memory source is in buf */
            in->eof = 1;
            return 0;
        }
        if (in->cap == RS__IN_CAP) return 0;
        RS_TRY(widen(in));
    }
    size_t before = in->len;
    int rc = in->zds ? fill_zstd(in) : fill_raw(in);
    if (rc < 0) return rc;
    if (rc == 0) in->eof = 1;
    return (int)(in->len - before > 0);
}

int rs__in_need(rs__in *in, size_t n)
{
    while (in->len - in->pos < n) {
        int rc = rs__in_fill(in);
        if (rc <= 0) return rc;
    }
    return 1;
}

int rs__in_skip(rs__in *in, uint64_t n)
{
    while (n > 0) {
        size_t avail = in->len - in->pos;
        if (avail == 0) {
            int rc = rs__in_fill(in);
            if (rc <= 0) return rc;
            continue;
        }
        size_t k = n < avail ? (size_t)n : avail;
        in->pos += k;
        n -= k;
    }
    return 1;
}

int rs__in_line(rs__in *in, char **line, size_t *len)
{
    size_t scanned = 0;
    for (;;) {
        char *s = (char *)in->buf + in->pos;
        size_t avail = in->len - in->pos;
        char *nl = memchr(s + scanned, '\n', avail - scanned);
        if (nl || (in->eof && avail > 0)) {
            size_t n = nl ? (size_t)(nl - s) : avail;
            in->unterminated = nl == NULL;
            in->pos += nl ? n + 1 : n;
            s[n] = '\0'; /* buf has one spare byte past RS__IN_CAP for this */
            if (n > 0 && s[n - 1] == '\r') s[--n] = '\0';
            *line = s;
            *len = n;
            return 1;
        }
        if (in->eof) return 0;
        scanned = avail;
        int rc = rs__in_fill(in);
        if (rc < 0) return rc;
        if (rc == 0 && in->len - in->pos == RS__IN_CAP) {
            in->why = "line longer than 1 MiB";
            return RS_EFORMAT;
        }
    }
}

uint64_t rs__row_at(uint64_t a, uint64_t data, uint64_t rs, uint64_t count)
{
    if (a <= data) return 0;
    uint64_t k = (a - data) / rs + ((a - data) % rs != 0);
    return RS_MIN(k, count);
}

uint64_t rs__in_tell(const rs__in *in)
{
    return in->offset + in->pos;
}

int rs__in_seek(rs__in *in, uint64_t off)
{
    if (in->zds || in->mem || in->fd < 0 || off > (uint64_t)INT64_MAX) return RS_EIO;
    if (lseek(in->fd, (off_t)off, SEEK_SET) < 0) {
        in->why = strerror(errno);
        return RS_EIO;
    }
    in->pos = in->len = 0;
    in->offset = off;
    in->eof = in->raw_eof = in->unterminated = 0;
    return 0;
}

uint64_t rs__in_lines_before(const rs__in *in, uint64_t off)
{
    unsigned char buf[1 << 16];
    uint64_t lines = 0;
    for (uint64_t at = 0; at < off;) {
        size_t want = (size_t)RS_MIN((uint64_t)sizeof buf, off - at);
        ssize_t k = pread(in->fd, buf, want, (off_t)at);
        if (k < 0 && errno == EINTR) continue;
        if (k <= 0) return UINT64_MAX;
        for (const unsigned char *p = buf, *e = buf + k; (p = memchr(p, '\n', (size_t)(e - p))); p++) lines++;
        at += (uint64_t)k;
    }
    return lines;
}

void rs__pipe_widen(int fd)
{
#if defined F_SETPIPE_SZ && defined F_GETPIPE_SZ
    struct stat st;
    if (fstat(fd, &st) == 0 && S_ISFIFO(st.st_mode) && fcntl(fd, F_GETPIPE_SZ) < (1 << 20))
        (void)fcntl(fd, F_SETPIPE_SZ, 1 << 20);   /* only ever enlarged */
#else
    (void)fd;
#endif
}

/* 1 if s (4 bytes) starts a zstd frame: a compressed frame or a skippable one (magic 0x184D2A5?,
 * little endian; RFC 8878 section 3.1.2), which ZSTD_decompressStream steps over. */
static int zstd_magic(const unsigned char *s)
{
    static const unsigned char zmagic[4] = {0x28, 0xB5, 0x2F, 0xFD};
    return memcmp(s, zmagic, 4) == 0 || ((s[0] & 0xF0) == 0x50 && s[1] == 0x2A && s[2] == 0x4D && s[3] == 0x18);
}

/* The bytes left to read from fd if it is a regular file, else 0 (pipe, terminal, device). */
static uint64_t bytes_left(int fd)
{
    struct stat st;
    if (fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) return 0;
    off_t at = lseek(fd, 0, SEEK_CUR);   /* stdin may be a file opened further on */
    return at >= 0 && at <= st.st_size ? (uint64_t)(st.st_size - at) : 0;
}

/* Bytes of decoded data a memory source's buffer holds at first: the first frame's declared content
 * size and one (so that a whole frame leaves the buffer not full), at least 4 KiB, at most
 * RS__IN_CAP; 64 KiB (what detection reads) when the frame does not say. A fuzzer runs the reader on
 * tiny inputs, to which a 1 MiB buffer costs more than their parse; a larger input widens it. */
static size_t zstd_guess(const void *src, size_t size)
{
    unsigned long long c = ZSTD_getFrameContentSize(src, size);
    if (c == ZSTD_CONTENTSIZE_UNKNOWN || c == ZSTD_CONTENTSIZE_ERROR) c = 65536;
    return (size_t)RS_MAX(4096, RS_MIN(c + 1, (unsigned long long)RS__IN_CAP));
}

static int zstd_start(rs__in *in)
{
    in->zds = ZSTD_createDStream();
    if (!in->zds) return RS_ENOMEM;
    ZSTD_initDStream((ZSTD_DStream *)in->zds);
    in->zret = 1;
    return 0;
}

int rs__in_open(rs__in *in, const char *path)
{
    in->fd = -1;
    /* a memory source's frames are decoded from the caller's bytes in place, a raw one copied into a
     * buffer of its size */
    int zmem = in->mem && in->mem_size >= 4 && zstd_magic(in->mem);
    in->cap = !in->mem ? RS__IN_CAP : zmem ? zstd_guess(in->mem, in->mem_size) : RS_MIN(in->mem_size, RS__IN_CAP);
    in->buf = malloc(in->cap + 1);
    if (!in->buf) return RS_ENOMEM;
    if (zmem) return zstd_start(in);
    if (in->mem) {
        /* no descriptor: read_src copies from memory */
    } else if (strcmp(path, "-") == 0) {
        in->fd = 0;
    } else {
        do in->fd = open(path, O_RDONLY);
        while (in->fd < 0 && errno == EINTR);
        if (in->fd < 0) {
            in->why = strerror(errno);
            return RS_EIO;
        }
        in->own_fd = 1;
    }
    rs__pipe_widen(in->fd);
    uint64_t size = bytes_left(in->fd);
    while (in->len < 4 && !in->raw_eof) RS_TRY(fill_raw(in));
    if (in->len < 4 || !zstd_magic(in->buf)) {
        in->eof = in->raw_eof && in->len == 0;
        in->size = size;
        return 0;
    }
    in->zbuf = malloc(RS_MAX(ZBUF_CAP, in->len));   /* the first read may have been longer */
    if (!in->zbuf) return RS_ENOMEM;
    RS_TRY(zstd_start(in));
    memcpy(in->zbuf, in->buf, in->len);
    in->zlen = in->len;
    in->len = 0;
    return 0;
}

void rs__in_close(rs__in *in)
{
    if (in->own_fd && in->fd >= 0) close(in->fd);
    if (in->zds) ZSTD_freeDStream((ZSTD_DStream *)in->zds);
    free(in->zbuf);
    free(in->buf);
}

/* ---- detection and the public reader ---------------------------------------------------------- */

/* 1 if the first line that is neither blank nor a '#' comment starts with an OBJ keyword. */
static int looks_like_obj(const unsigned char *s, size_t n)
{
    static const char *const kw[] = {"v", "vn", "vt", "vp", "f", "o", "g", "s", "l", "p", "mtllib",
                                      "usemtl"};
    size_t i = 0;
    while (i < n) {
        while (i < n && (s[i] == ' ' || s[i] == '\t' || s[i] == '\r' || s[i] == '\n')) i++;
        if (i < n && s[i] == '#') {
            while (i < n && s[i] != '\n') i++;
            continue;
        }
        size_t j = i;
        while (j < n && s[j] >= 'a' && s[j] <= 'z') j++;
        if (j == i || j == n || (s[j] != ' ' && s[j] != '\t')) return 0;
        for (size_t k = 0; k < sizeof kw / sizeof kw[0]; k++)
            if (strlen(kw[k]) == j - i && memcmp(kw[k], s + i, j - i) == 0) return 1;
        return 0;
    }
    return 0;
}

/* Pick the format module from the first decoded bytes. */
static int detect(rs_reader *r)
{
    rs__in *in = &r->in;
    int rc = rs__in_need(in, 65536);
    if (rc < 0)
        return rs__reader_fail(r, rc, "byte %llu%s: %s", (unsigned long long)(in->offset + in->len),
                               in->zds ? " of the decompressed data" : "", in->why);
    const unsigned char *s = in->buf + in->pos;
    size_t n = in->len - in->pos;
    if (n >= 3 && memcmp(s, "ply", 3) == 0 && (n == 3 || s[3] == '\n' || s[3] == '\r'))
        return rs__ply_open(r);
    if (n >= 4 && memcmp(s, "LASF", 4) == 0) return rs__las_open(r);
    if (looks_like_obj(s, n)) return rs__obj_open(r);
    return rs__xyz_open(r);
}

int rs__reader_fail(rs_reader *r, int status, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    rs__ctx_vfail(r->ctx, status, r->name, fmt, ap);
    va_end(ap);
    r->status = status;
    return status;
}

void rs__reader_warn(rs_reader *r, const char *fmt, ...)
{
    if (r->warning_count >= MAX_WARNINGS) {
        r->warning_count++;
        return;
    }
    char *w = malloc(512);
    if (!w) return;
    int k = snprintf(w, 512, "%s: ", r->name);
    if (k < 0 || k >= 512) k = 0;
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(w + k, 512 - (size_t)k, fmt, ap);
    va_end(ap);
    r->warnings[r->warning_count++] = w;
}

/* rs__reader_open, or rs_reader_open_memory when mem is not NULL (path is then the name). */
static int reader_open(rs_ctx *ctx, rs_reader **out, const char *path, const void *mem, size_t size,
                       const char *columns)
{
    rs_reader *r = calloc(1, sizeof *r);
    char **warnings = calloc(MAX_WARNINGS, sizeof *warnings);
    if (!r || !warnings) {
        free(r);
        free(warnings);
        return rs__ctx_fail(ctx, RS_ENOMEM, "%s: out of memory", path);
    }
    r->ctx = ctx;
    r->warnings = warnings;
    r->columns = columns;
    snprintf(r->name, sizeof r->name, "%s", !mem && strcmp(path, "-") == 0 ? "<stdin>" : path);
    r->in.cancel = ctx->cancel;   /* a header may skip gigabytes (LAS point data offset) */
    r->in.mem = mem;
    r->in.mem_size = size;
    int rc = rs__in_open(&r->in, path);
    if (rc < 0) rs__reader_fail(r, rc, "%s", rc == RS_ENOMEM ? "out of memory" : r->in.why);
    else rc = detect(r);
    r->columns = NULL;
    r->attr = r->attr_all;   /* every attribute until rs_reader_select_attributes */
    for (unsigned j = 0; j < r->attr_all.count; j++) r->attr_sel[j] = (int)j;
    if (rc < 0) {
        rs_reader_free(r);
        return rc;
    }
    *out = r;
    return 0;
}

int rs_reader_open(rs_ctx *ctx, rs_reader **out, const char *path)
{
    return rs__reader_open(ctx, out, path, NULL);
}

int rs__reader_open(rs_ctx *ctx, rs_reader **out, const char *path, const char *columns)
{
    if (!ctx) return RS_EPARAM;
    if (!out || !path) return rs__ctx_fail(ctx, RS_EPARAM, "rs_reader_open: NULL argument");
    return reader_open(ctx, out, path, NULL, 0, columns);
}

int rs_reader_open_memory(rs_ctx *ctx, const void *data, size_t size, const char *name, rs_reader **out)
{
    if (!ctx) return RS_EPARAM;
    if (!out || (!data && size)) return rs__ctx_fail(ctx, RS_EPARAM, "rs_reader_open_memory: NULL argument");
    return reader_open(ctx, out, name ? name : "<memory>", data ? data : "", size, NULL);
}

/* The one warning naming what the points carry and the splats will not: the attributes not
 * selected and what no attribute can hold. */
static void warn_dropped(rs_reader *r)
{
    char list[320] = "";
    size_t len = 0;
    r->attr_warned = 1;
    for (unsigned j = 0; j < r->attr_all.count; j++)
        if (r->attr_sel[j] < 0 && len + RS_ATTR_NAME + 3 < sizeof list)
            len += (size_t)snprintf(list + len, sizeof list - len, "%s%s", len ? ", " : "", r->attr_all.attr[j].name);
    if (r->attr_dropped[0] && len + 3 < sizeof list)
        snprintf(list + len, sizeof list - len, "%s%s", len ? ", " : "", r->attr_dropped);
    if (list[0] && !r->range_begin) rs__reader_warn(r, "%s %s not carried per splat", r->attr_where[0] ? r->attr_where : "input:", list);
}

int rs_reader_read_attrs(rs_reader *r, double *xyz, float *normals, void *attrs, size_t cap, size_t *out_count)
{
    if (!r) return RS_EPARAM;
    if (!xyz || !out_count) return rs__ctx_fail(r->ctx, RS_EPARAM, "rs_reader_read: NULL argument");
    if (r->status < 0) return r->status;
    if (!r->attr_warned) warn_dropped(r);
    r->in.cancel = r->ctx->cancel;
    size_t n = 0;
    unsigned char *rows = r->attr.count ? attrs : NULL;
    int rc = cap ? r->read(r, xyz, normals, rows, cap, &n) : 0;
    if (rc < 0) {
        if (r->status == 0) rs__reader_fail(r, rc, "point %llu: %s", (unsigned long long)r->delivered, rs_strerror(rc));
        return rc;
    }
    if (normals && !r->has_normals) memset(normals, 0, 3 * n * sizeof *normals);
    r->delivered += n;
    *out_count = n;
    return 0;
}

int rs_reader_read(rs_reader *r, double *xyz, float *normals, size_t cap, size_t *out_count)
{
    return rs_reader_read_attrs(r, xyz, normals, NULL, cap, out_count);
}

const rs_attr_schema *rs_reader_attributes(const rs_reader *r)
{
    static const rs_attr_schema none;
    return r ? &r->attr : &none;
}

/* 1 if name (n bytes) is the name of attribute j, or "rgb" and j is a colour. */
static int spec_names(const rs_reader *r, unsigned j, const char *name, size_t n)
{
    const char *a = r->attr_all.attr[j].name;
    if (n == 3 && memcmp(name, "rgb", 3) == 0) return !strcmp(a, "red") || !strcmp(a, "green") || !strcmp(a, "blue");
    char norm[RS_ATTR_NAME];
    rs__attr_name(norm, name, n);
    return strcmp(norm, a) == 0;
}

int rs_reader_select_attributes(rs_reader *r, const char *spec)
{
    if (!r) return RS_EPARAM;
    if (!spec || r->delivered || r->attr_warned)
        return rs__ctx_fail(r->ctx, RS_EPARAM, "rs_reader_select_attributes: %s", spec ? "after the first read" : "NULL spec");
    int all = strcmp(spec, "all") == 0, none = strcmp(spec, "none") == 0;
    int sel[RS_ATTR_MAX];
    for (unsigned j = 0; j < r->attr_all.count; j++) sel[j] = all;
    for (const char *s = spec; !all && !none && *s;) {
        size_t n = strcspn(s, ",");
        int found = 0;
        for (unsigned j = 0; j < r->attr_all.count; j++)
            if (n && spec_names(r, j, s, n)) sel[j] = 1, found = 1;
        if (!found) {
            char have[400] = "";
            size_t len = 0;
            for (unsigned j = 0; j < r->attr_all.count && len + RS_ATTR_NAME + 3 < sizeof have; j++)
                len += (size_t)snprintf(have + len, sizeof have - len, "%s%s", j ? " " : "", r->attr_all.attr[j].name);
            return rs__reader_fail(r, RS_EPARAM, "--attributes: '%.*s' is not an attribute of the input (it has: %s)",
                                   (int)RS_MIN(n, (size_t)40), s, len ? have : "none");
        }
        s += n;
        if (*s == ',') s++;
    }
    memset(&r->attr, 0, sizeof r->attr);
    for (unsigned j = 0; j < r->attr_all.count; j++) {
        r->attr_sel[j] = sel[j] ? (int)r->attr.count : -1;
        if (sel[j]) r->attr.attr[r->attr.count++] = r->attr_all.attr[j];
    }
    rs__attr_layout(&r->attr);
    return 0;
}

int rs__reader_attr(rs_reader *r, const char *name, rs_attr_type type)
{
    if (rs_attr_add(&r->attr_all, name, rs__attr_kind_of(name), type) < 0) {
        rs__reader_drop(r, name);
        return -1;
    }
    return (int)r->attr_all.count - 1;
}

void rs__reader_drop(rs_reader *r, const char *name)
{
    size_t len = strlen(r->attr_dropped);
    if (len + strlen(name) + 3 < sizeof r->attr_dropped - 12)
        snprintf(r->attr_dropped + len, sizeof r->attr_dropped - len, "%s%s", len ? ", " : "", name);
    else if (!strstr(r->attr_dropped, " and more"))
        snprintf(r->attr_dropped + len, sizeof r->attr_dropped - len, " and more");
}

void rs__attr_name(char *out, const char *s, size_t n)
{
    static const char *const alias[][2] = {{"r", "red"}, {"g", "green"}, {"b", "blue"}, {"diffuse_red", "red"},
                                           {"diffuse_green", "green"}, {"diffuse_blue", "blue"}, {"a", "alpha"},
                                           {"diffuse_alpha", "alpha"}, {"gpstime", "gps_time"}, {"time", "gps_time"},
                                           {"classification", "classification"}, {"class", "classification"},
                                           {"returnnumber", "return_number"}, {"numberofreturns", "number_of_returns"},
                                           {"scanangle", "scan_angle"}, {"scananglerank", "scan_angle"},
                                           {"userdata", "user_data"}, {"pointsourceid", "point_source_id"},
                                           {"infrared", "nir"}};
    if (n >= 2 && s[0] == '/' && s[1] == '/') s += 2, n -= 2;
    if (n >= 2 && (s[0] == '"' || s[0] == '\'') && s[n - 1] == s[0]) s++, n -= 2;
    if (n > 7 && (memcmp(s, "scalar_", 7) == 0 || memcmp(s, "Scalar_", 7) == 0)) s += 7, n -= 7;
    size_t k = 0;
    for (size_t i = 0; i < n && k + 1 < RS_ATTR_NAME; i++) {
        char c = s[i];
        if (c >= 'A' && c <= 'Z') c = (char)(c - 'A' + 'a');
        if (c == ' ') c = '_';
        out[k++] = c;
    }
    out[k] = 0;
    for (size_t i = 0; i < sizeof alias / sizeof *alias; i++)
        if (strcmp(out, alias[i][0]) == 0) {
            snprintf(out, RS_ATTR_NAME, "%s", alias[i][1]);
            return;
        }
}

int rs_reader_has_normals(const rs_reader *r)
{
    return r ? r->has_normals : 0;
}

uint64_t rs_reader_count_hint(const rs_reader *r)
{
    return r ? r->count_hint : 0;
}

const char *rs_reader_format(const rs_reader *r)
{
    return r && r->format ? r->format : "";
}

size_t rs_reader_warning_count(const rs_reader *r)
{
    return r ? r->warning_count : 0;
}

const char *rs_reader_warning(const rs_reader *r, size_t i)
{
    if (!r || i >= r->warning_count || i >= MAX_WARNINGS) return "";
    return r->warnings[i];
}

int rs__reader_range(rs_reader *r, uint64_t begin, uint64_t end, uint64_t *first)
{
    *first = UINT64_MAX;
    if (r->delivered || r->status < 0 || !r->range || r->in.zds || r->in.mem || !r->in.own_fd || !r->in.size || begin > end)
        return 0;
    int rc = r->range(r, begin, end, first);
    if (rc > 0 && begin > 0) {   /* the header's warnings are the range at 0's */
        for (size_t i = 0; i < r->warning_count && i < MAX_WARNINGS; i++) free(r->warnings[i]), r->warnings[i] = NULL;
        r->warning_count = 0;
        r->range_begin = begin;   /* and this warning of the first read too */
    }
    return rc;
}

void rs_reader_free(rs_reader *r)
{
    if (!r) return;
    if (r->free_state) r->free_state(r->state);
    for (size_t i = 0; i < r->warning_count && i < MAX_WARNINGS; i++) free(r->warnings[i]);
    free(r->warnings);
    rs__in_close(&r->in);
    free(r);
}

/* ---- shared helpers --------------------------------------------------------------------------- */

const char *rs__quote(char *buf, size_t size, const char *s, size_t n)
{
    static const char hex[] = "0123456789abcdef";
    size_t k = 0, i = 0;
    for (; i < n && i < 40 && k + 8 < size; i++) {
        unsigned char c = (unsigned char)s[i];
        if (c >= 0x20 && c < 0x7F && c != '\\') {
            buf[k++] = (char)c;
        } else {
            buf[k++] = '\\', buf[k++] = 'x', buf[k++] = hex[c >> 4], buf[k++] = hex[c & 15];
        }
    }
    if (i < n) buf[k++] = '.', buf[k++] = '.', buf[k++] = '.';
    buf[k] = '\0';
    return buf;
}

const char *rs__quote_str(char *buf, size_t size, const char *s)
{
    return rs__quote(buf, size, s, strlen(s));
}

int rs__sink_tri(rs__mesh_sink *s, uint32_t a, uint32_t b, uint32_t c)
{
    if (s->count == s->cap) {
        size_t cap3 = s->cap * 3;
        RS_TRY(rs__grow((void **)&s->tri, &cap3, 3 * (s->count + 1), sizeof *s->tri));
        s->cap = cap3 / 3;
    }
    uint32_t *t = s->tri + 3 * s->count++;
    t[0] = a;
    t[1] = b;
    t[2] = c;
    return 0;
}

static const double pow10_exact[23] = {1e0,  1e1,  1e2,  1e3,  1e4,  1e5,  1e6,  1e7,
                                       1e8,  1e9,  1e10, 1e11, 1e12, 1e13, 1e14, 1e15,
                                       1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};

/* m * 10^e10 correctly rounded through extended precision, for the up-to-19-digit mantissas of
 * round-trip ("%.17g") output that the exact double path cannot take. One rounding to >= 64 bits,
 * then one to 53: the result is correct unless the first rounding landed exactly on a midpoint of two
 * doubles, which is detected (returns 0: use strtod). */
static int wide_fast(uint64_t m, int e10, double *out)
{
#if LDBL_MANT_DIG >= 64
    static const long double p10[28] = {
        1e0L,  1e1L,  1e2L,  1e3L,  1e4L,  1e5L,  1e6L,  1e7L,  1e8L,  1e9L,  1e10L, 1e11L, 1e12L, 1e13L,
        1e14L, 1e15L, 1e16L, 1e17L, 1e18L, 1e19L, 1e20L, 1e21L, 1e22L, 1e23L, 1e24L, 1e25L, 1e26L, 1e27L};
    long double y = e10 >= 0 ? (long double)m * p10[e10] : (long double)m / p10[-e10];
    double d = (double)y;
    long double rest = y - (long double)d;
    if (rest != 0) {
        double nb = nextafter(d, rest > 0 ? HUGE_VAL : -HUGE_VAL);
        if (2 * fabsl(rest) == fabsl((long double)nb - (long double)d)) return 0;
    }
    *out = d;
    return 1;
#else
    (void)m;
    (void)e10;
    (void)out;
    return 0;
#endif
}

/* Digits of an optional exponent at *p ("e-12"); *ok = 0 if 'e' is not followed by digits. */
static int parse_exponent(const char **p, int *ok)
{
    const char *q = *p;
    int e = 0, neg = 0;
    *ok = 1;
    if (*q != 'e' && *q != 'E') return 0;
    q++;
    if (*q == '+' || *q == '-') neg = *q++ == '-';
    if (*q < '0' || *q > '9') {
        *ok = 0;
        return 0;
    }
    while (*q >= '0' && *q <= '9') {
        if (e < 100000) e = e * 10 + (*q - '0');
        q++;
    }
    *p = q;
    return neg ? -e : e;
}

int rs__parse_double(const char **s, double *out)
{
    const char *p = *s;
    int neg = 0, sig = 0, digits = 0, e10 = 0, ok;
    uint64_t m = 0;
    if (*p == '+' || *p == '-') neg = *p++ == '-';
    for (; *p >= '0' && *p <= '9'; p++, digits++) {
        if (m || *p != '0') sig++;
        if (sig <= 19) m = m * 10 + (uint64_t)(*p - '0');
        else e10++;
    }
    if (*p == '.') {
        for (p++; *p >= '0' && *p <= '9'; p++, digits++) {
            if (m || *p != '0') sig++;
            if (sig <= 19) {
                m = m * 10 + (uint64_t)(*p - '0');
                e10--;
            }
        }
    }
    if (digits == 0) return -1;
    e10 += parse_exponent(&p, &ok);
    if (!ok) return -1;
    double v;
    if (m == 0) {
        v = 0.0;
    } else if (sig <= 19 && m <= ((uint64_t)1 << 53) && e10 >= -22 && e10 <= 22) {
        v = e10 >= 0 ? (double)m * pow10_exact[e10] : (double)m / pow10_exact[-e10];
    } else if (sig <= 19 && e10 >= -27 && e10 <= 27 && wide_fast(m, e10, &v)) {
        /* v set */
    } else {
        v = strtod(*s, NULL);
        if (!isfinite(v)) return -1;
        *out = v;
        *s = p;
        return 0;
    }
    *out = neg ? -v : v;
    *s = p;
    return 0;
}
