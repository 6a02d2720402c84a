/* io.h - internal interfaces of the I/O layer: the buffered (optionally zstd-decoded) input stream, the
 * rs_reader object shared by the format modules (io_ply.c, io_text.c, io_las.c), the triangle sink used
 * by rs_mesh_load, and the number parser. Readers never seek: everything works from a pipe. Buffers are
 * bounded (RS__IN_CAP decoded bytes); a text line or a PLY header longer than that is an error. */
#ifndef RS_IO_H
#define RS_IO_H

#include "internal.h"

#define RS__IN_CAP ((size_t)1 << 20)  /* decoded input buffer, bytes (also the longest text line) */
#define RS__HEADER_CAP ((size_t)1 << 20) /* longest PLY header, bytes */

/* Buffered input from a file descriptor, transparently zstd-decoded if it starts with a zstd frame. */
typedef struct rs__in {
    int fd, own_fd;
    void *zds;                 /* ZSTD_DStream *, or NULL for plain input */
    unsigned char *zbuf;       /* compressed bytes [zpos, zlen) */
    size_t zpos, zlen, zret;   /* zret: last ZSTD_decompressStream hint (0 = frame complete) */
    int raw_eof;               /* the descriptor returned 0 */
    unsigned char *buf;        /* decoded bytes [pos, len), capacity cap + 1 (room for a NUL) */
    size_t pos, len;
    size_t cap;                /* RS__IN_CAP, or less for a memory source (widened up to it as needed) */
    int eof;                   /* no decoded byte will come after buf[len) */
    uint64_t offset;           /* stream offset of buf[0] */
    int unterminated;          /* the last line returned by rs__in_line had no '\n' */
    uint64_t size;             /* decoded bytes in all (a regular file read as is), 0 if unknown */
    volatile const int *cancel; /* borrowed (the ctx's, per read): filling fails with RS_EINTERRUPTED once set */
    const char *why;           /* detail of the last failure */
    const unsigned char *mem;  /* memory source (rs_reader_open_memory) instead of fd, or NULL; zstd
                                  decodes from it in place (no zbuf) */
    size_t mem_size, mem_pos;  /* its length and the bytes taken so far */
} rs__in;

/* Open path ("-": stdin; ignored for a memory source, set in in->mem and mem_size before) and the
 * buffers of a zeroed in (cancel may be set before); if the data start with a zstd frame, switch to
 * decoding. 0, RS_EIO (in->why: the reason) or RS_ENOMEM. rs__in_close frees it, also after a failure. */
int rs__in_open(rs__in *in, const char *path);
void rs__in_close(rs__in *in);
/* Read more decoded bytes (compacting first). Returns bytes added, 0 at end of input, or <0
 * (RS_EINTERRUPTED once *cancel is set: every loop whose length depends on the input reads it). */
int rs__in_fill(rs__in *in);
/* Raise the buffer of the pipe fd (if it is one) to 1 MiB where the system allows (Linux): a
 * pipeline of large clouds then takes far fewer wake-ups. Best effort, silent. */
void rs__pipe_widen(int fd);
/* Make at least n (<= RS__IN_CAP) bytes available at buf + pos. 1 if so, 0 if input ends first, <0. */
int rs__in_need(rs__in *in, size_t n);
/* Consume n bytes. 1 if done, 0 if input ends first, <0 on error. */
int rs__in_skip(rs__in *in, uint64_t n);
/* Next line without its "\n" or "\r\n", NUL-terminated, in place (valid until the next call).
 * 1: a line, 0: end of input, <0: error (line longer than the buffer, I/O). */
int rs__in_line(rs__in *in, char **line, size_t *len);
/* Stream offset of the next unread byte. */
uint64_t rs__in_tell(const rs__in *in);
/* Go to byte off of a plain file (no zstd, no memory source), dropping what is buffered. 0 or RS_EIO. */
int rs__in_seek(rs__in *in, uint64_t off);
/* '\n' bytes of the plain file before byte off (read with pread: the position is kept), or
 * UINT64_MAX if they cannot be read. */
uint64_t rs__in_lines_before(const rs__in *in, uint64_t off);

/* Triangles collected by rs_mesh_load. */
typedef struct rs__mesh_sink {
    uint32_t *tri;             /* 3*count */
    size_t count, cap;
} rs__mesh_sink;
int rs__sink_tri(rs__mesh_sink *s, uint32_t a, uint32_t b, uint32_t c);

/* What a LAS input says of where it lies, kept for a LAS output (io_las.c fills it, io_las_write.c
 * copies it): the coordinate records are the file's bytes, headers included, in the file's order. */
typedef struct rs__las_geo {
    double scale[3], offset[3];
    unsigned char system_id[32];
    uint16_t source_id;        /* file source ID */
    uint16_t day, year;        /* creation date */
    unsigned char *vlr;        /* the CRS VLRs (LASF_Projection 2111, 2112, 34735-34737): 54-byte headers + data */
    size_t vlr_bytes;
    uint32_t vlr_count;
    unsigned char *evlr;       /* the CRS EVLRs (LAS 1.4, after the points): 60-byte headers + data */
    size_t evlr_bytes;
    uint32_t evlr_count;
} rs__las_geo;

/* 1 if a (E)VLR of user ID uid (16 bytes) and record ID rid describes the coordinate system. */
int rs__las_crs_record(const unsigned char *uid, unsigned rid);

/* A format module's read: up to cap points into xyz (nrm if not NULL and has_normals) and, if attr is
 * not NULL, their rows of r->attr (the selected attributes: rs__attr_put). */
typedef int (*rs__read_fn)(rs_reader *r, double *xyz, float *nrm, unsigned char *attr, size_t cap,
                           size_t *out_count);
/* For rows of rs bytes from byte data (count of them): the first row whose first byte is at or after
 * byte a, clamped to count (rs__reader_range's bounds of fixed-size records). */
uint64_t rs__row_at(uint64_t a, uint64_t data, uint64_t rs, uint64_t count);
/* A format module's rs__reader_range (NULL: no ranges): 1, 0 (cannot), <0. */
typedef int (*rs__rangefn)(rs_reader *r, uint64_t begin, uint64_t end, uint64_t *first);

struct rs_reader {
    rs_ctx *ctx;               /* borrowed: receives the messages of failures */
    rs__in in;
    char name[256];            /* path for messages, "<stdin>" for "-" */
    const char *format;
    int has_normals;
    uint64_t count_hint;
    uint64_t delivered;        /* points returned so far */
    rs__read_fn read;          /* format module: fills xyz (and nrm if not NULL and has_normals) */
    rs__rangefn range;        /* format module: rs__reader_range, or NULL */
    void (*free_state)(void *state);
    void *state;
    rs__mesh_sink *mesh;       /* not NULL while rs_mesh_load collects faces */
    int status;                /* sticky: once <0 every read returns it */
    char **warnings;
    size_t warning_count;
    const rs__las_geo *las_geo; /* a LAS input's georeference (owned by state), else NULL */
    const char *columns;       /* declared text columns ("x,y,z,intensity"), borrowed while opening */
    /* Attributes: the module registers every one it can decode (rs__reader_attr: index j in
     * attr_all), and what it cannot carry in attr_dropped; rs_reader_select_attributes picks attr
     * from attr_all (attr_sel[j]: index in attr, or -1). */
    rs_attr_schema attr_all, attr;
    int attr_sel[RS_ATTR_MAX];
    char attr_where[96];       /* "header line 12: vertex properties", for the warning of what is dropped */
    char attr_dropped[256];    /* ", "-separated names the points carry but no attribute can hold */
    int attr_warned;           /* the warning of what is dropped was given (at the first read) */
    uint64_t range_begin;      /* rs__reader_range's begin (not 0: the header's warnings are another's) */
};

/* Register attribute `name` (normalised by the caller) of type type: its index j in r->attr_all, or
 * -1 if there is no room or the name is taken (it is then named as dropped). */
int rs__reader_attr(rs_reader *r, const char *name, rs_attr_type type);
/* Name a property the points carry that no attribute holds (for the warning at the first read). */
void rs__reader_drop(rs_reader *r, const char *name);
/* The common spelling of an attribute name (rs_attr_schema): lower case, a "scalar_" prefix, quotes
 * and "//" dropped, r g b diffuse_* red green blue, into out (RS_ATTR_NAME bytes); n bytes of s. */
void rs__attr_name(char *out, const char *s, size_t n);
/* Value v for registered attribute j into the row (if j is selected). */
static inline void rs__attr_put(const rs_reader *r, unsigned char *row, int j, double v)
{
    int k = j >= 0 ? r->attr_sel[j] : -1;
    if (k >= 0) rs_attr_set(&r->attr, row, (unsigned)k, v);
}

/* rs_reader_open with the declared text columns (NULL: none), which the XYZ module reads at open. */
int rs__reader_open(rs_ctx *ctx, rs_reader **out, const char *path, const char *columns);

/* Set r's ctx message to "name: " + fmt, make status sticky and return it. */
int rs__reader_fail(rs_reader *r, int status, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;
/* Record a warning "name: " + fmt (at most 100 are kept; the rest are counted). */
void rs__reader_warn(rs_reader *r, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;

/* Format modules: called with r->in positioned at the start of the (decoded) data. Parse the header,
 * set r->format, has_normals, count_hint, read, state. 0 or <0 with r's message set. */
int rs__ply_open(rs_reader *r);
int rs__las_open(rs_reader *r);
int rs__xyz_open(rs_reader *r);
int rs__obj_open(rs_reader *r);

/* Quote n bytes of input at s into buf (size >= 8) for a message: printable ASCII as is, '\\' and
 * anything else (control characters, bytes >= 0x80) as \xNN, at most 40 input bytes, "..." after a
 * cut. Returns buf. */
const char *rs__quote(char *buf, size_t size, const char *s, size_t n);
/* The same for a NUL-terminated string. */
const char *rs__quote_str(char *buf, size_t size, const char *s);
/* LAS output (io_las_write.c): splats or points spooled to an unlinked file in tmp_dir, bounds kept;
 * at finish the header (counts, bounds, scale), the VLRs, the records and the EVLRs go out in one
 * pass, so a pipe gets the same bytes as a file. Messages go to ctx with name in front. */
typedef struct rs__las_out rs__las_out;
int rs__las_out_open(rs__las_out **out, rs_ctx *ctx, const char *name, int splats, const char *tmp_dir);
/* Take g's scale, offset, system identifier and CRS records (copied). 0 or RS_ENOMEM. */
int rs__las_out_geo(rs__las_out *o, const rs__las_geo *g);
/* The rows' attributes (copied), before the first row: LAS fields for the names it has (red green
 * blue together make point format 7, with nir 8), extra bytes for the others. 0 or <0. */
int rs__las_out_attrs(rs__las_out *o, const rs_attr_schema *s);
/* Where the warning of a scale coarser than 0.1 mm goes (NULL: nowhere). */
void rs__las_out_warning(rs__las_out *o, void (*warning)(void *user, const char *message), void *user);
/* Rows with their attribute rows (attr: n rows of the schema, NULL for zeros). */
int rs__las_out_splats(rs__las_out *o, const rs_splat *s, const unsigned char *attr, size_t n);
int rs__las_out_points(rs__las_out *o, const double *xyz, const float *nrm, const unsigned char *attr, size_t n);
/* Write the whole file to fd (at its current position); points get nx ny nz if with_normals.
 * 0 or <0 with the message set. */
int rs__las_out_finish(rs__las_out *o, int fd, int with_normals);
void rs__las_out_free(rs__las_out *o);

/* Parse a finite decimal number at *s (optional sign, digits, '.', exponent; no "nan", "inf" or hex).
 * Advances *s past it. 0, or -1 (*s untouched) if there is no valid finite number there. Correctly
 * rounded (fast exact path for up to 19 digits and |exponent| <= 22, strtod otherwise). */
int rs__parse_double(const char **s, double *out);

#endif /* RS_IO_H */
