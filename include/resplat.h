/* resplat.h - curvature-aware adaptive re-sampling of point clouds into elliptical splats.
 *
 * The product API. Method: Miao, Pajarola, Feng, "Curvature-aware adaptive re-sampling for
 * point-sampled geometry" (adaptive mean-shift in position+normal space, hierarchical splitting of the
 * modes, one splat per cluster). The tools' own API (meshes, error measures, baselines) is in
 * resplat_tools.h.
 *
 * Errors: every fallible function returns 0 or a negative RS_E* status and is given an rs_ctx, either
 * as its first parameter or through the handle it made (a reader, writer or evaluator keeps the ctx it
 * was opened with). On failure its outputs are untouched and the one-line detail message
 * ("file: place: what") is in rs_ctx_last_error(ctx) until the next failure on that ctx. A NULL ctx or
 * handle gives RS_EPARAM and no message (there is nowhere to put it).
 * Memory: whatever the library creates, it frees with rs_<type>_free, which accepts NULL: handles by
 * rs_<type>_free(h), result structs by rs_<type>_free(&r), which frees their arrays and zeroes them.
 * Pointers passed in are borrowed for the call unless a comment says otherwise.
 * Threads: "Thread-safe" functions may be called from any thread at any time. "One thread per ctx"
 * functions must not run concurrently with another call on the same ctx or on a handle opened with it;
 * distinct contexts (and their handles) may be used in parallel.
 * Nothing here prints, exits or installs handlers. */
#ifndef RESPLAT_H
#define RESPLAT_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#if defined(__GNUC__)
#define RS_API __attribute__((visibility("default")))
#else
#define RS_API
#endif

#define RS_VERSION_STRING "0.1.0"

/* ---- errors ------------------------------------------------------------------------------------ */
#define RS_ERR_MAP(X)                                  \
    X(NOMEM, -1, "out of memory")                      \
    X(IO, -2, "I/O error")                             \
    X(FORMAT, -3, "malformed input")                   \
    X(TRUNCATED, -4, "input truncated")                \
    X(PARAM, -5, "bad parameter")                      \
    X(RANGE, -6, "value out of range")                 \
    X(INTERRUPTED, -7, "interrupted")                  \
    X(BUDGET, -8, "memory budget too small")           \
    X(UNSUPPORTED, -9, "unsupported input")

enum {
    RS_OK = 0,
#define RS__ERR_ENUM(name, code, msg) RS_E##name = code,
    RS_ERR_MAP(RS__ERR_ENUM)
#undef RS__ERR_ENUM
    RS_ERR_LAST_ = -10
};

/* Static string for a status code ("unknown error" for anything else). Thread-safe. */
RS_API const char *rs_strerror(int status);

/* ---- parameters -------------------------------------------------------------------------------- */
typedef struct rs_params {
    unsigned k;            /* neighbours per point for kNN (paper: 16) */
    double cone_deg;       /* opening angle of the normal cone cutting the kNN, degrees (15) */
    double sigma_pos;      /* spatial profile k(x) = exp(-x / sigma_pos), x = |dp / h|^2 (3.0) */
    double sigma_normal;   /* normal profile k(x) = exp(-x / sigma_normal), x = |dn / h_n|^2 (10.0) */
    double threshold;      /* split a set while w_pos*D_pos + w_normal*D_nrm > threshold (0.10) */
    double w_pos;          /* weight of the position variation (0.2) */
    double w_normal;       /* weight of the normal variation (0.8) */
    unsigned max_cluster;  /* split a set while it holds more points than this (30) */
    unsigned max_iter;     /* mean-shift iteration cap per point (30) */
    double tolerance;      /* mean-shift stops when a step is below tolerance * bandwidth (1e-3) */
    int raw_centroid;      /* 1: splat centre = cluster centroid; 0: centroid projected on the fit (0) */
    unsigned threads;      /* worker threads, libuv thread pool (1) */
    /* Size control. When any of the three below is set (non-zero), the clusters are made by splitting
     * the cluster of largest weight mass (area share x curvature^0.5 with a floor, noise discounted)
     * until the tile holds its quota, and threshold, w_pos, w_normal and max_cluster are not used;
     * when all three are 0 the paper's rule above applies unchanged. Precedence: target_count gives
     * the quota if set, else target_ratio (of the tile's core points), else the quota is 1; then, if
     * max_error is set, clusters are split further until every core point is within max_error of its
     * own splat's disc (so max_error may raise the count above the target, never lower it). */
    uint64_t target_count; /* splats wanted (0 = off); streaming: spread over the tiles by count */
    double target_ratio;   /* splats wanted per core point (0 = off) (0.05) */
    double max_error;      /* bound on the distance from a point to its splat's disc (0 = off) */
    int max_error_relative;/* 1: max_error is a fraction of the bounding-box diagonal (0) */
} rs_params;

/* The defaults: the paper's parameters, with the size set by target_ratio = 0.05 (set target_ratio to
 * 0 for the paper's threshold rule). Thread-safe. */
RS_API rs_params rs_params_default(void);

/* ---- context ----------------------------------------------------------------------------------- */
/* Parameters in force and the message of the last failure. The ctx must outlive every reader, writer
 * and evaluator opened with it. */
typedef struct rs_ctx rs_ctx;

/* Create a context with rs_params_default(); *out is owned by the caller until rs_ctx_free.
 * RS_EPARAM if out is NULL, RS_ENOMEM (no message: there is no ctx yet). Thread-safe. */
RS_API int rs_ctx_create(rs_ctx **out);
/* Free a context; accepts NULL. Its handles must be freed before. One thread per ctx. */
RS_API void rs_ctx_free(rs_ctx *ctx);
/* Check every field of p (borrowed for the call) and copy it into ctx. RS_EPARAM with a message naming
 * the first field out of range ("k must be in [3, 255], got 2"); ctx's parameters are then unchanged.
 * One thread per ctx. */
RS_API int rs_ctx_set_params(rs_ctx *ctx, const rs_params *p);
/* Parameters in force; owned by ctx until rs_ctx_free (rs_ctx_set_params changes what it points to).
 * One thread per ctx. */
RS_API const rs_params *rs_ctx_params(const rs_ctx *ctx);
/* Detail message of the last failure on ctx or on a handle opened with it ("" if none; "" also for a
 * NULL ctx); owned by ctx until rs_ctx_free, overwritten by the next failure. One thread per ctx. */
RS_API const char *rs_ctx_last_error(const rs_ctx *ctx);

/* ---- data -------------------------------------------------------------------------------------- */
/* A borrowed view of points: xyz is 3*count doubles, normals 3*count floats or NULL. */
typedef struct rs_points {
    const double *xyz;
    const float *normals;
    size_t count;
} rs_points;

/* One output splat: an ellipse in the tangent plane at center. */
typedef struct rs_splat {
    double center[3];      /* on the fitted surface (or the raw centroid, see raw_centroid) */
    float normal[3];       /* unit normal */
    float major[3];        /* unit tangent direction of the major axis */
    float radius;          /* bounding radius = axis_major */
    float axis_major;      /* semi-axis lengths, same unit as the input coordinates */
    float axis_minor;
    float k1, k2;          /* principal curvatures, k1 >= k2; positive where the surface bends away
                              from the normal (a sphere with outward normals has k1 = k2 = 1/R) */
    uint32_t point_count;  /* input points in this splat's cluster */
} rs_splat;

/* Seconds spent in the paper's Table 1 stages. */
typedef struct rs_stage_times {
    double differential;   /* kNN, normals, adaptive neighbourhoods */
    double iteration;      /* mean-shift iteration */
    double clustering;     /* hierarchical splitting + splat fitting */
} rs_stage_times;

/* ---- attributes carried per splat ---------------------------------------------------------------- */
/* What the input's points carry besides position and normal (colour, intensity, classification, GPS
 * time, other PLY properties, LAS extra bytes, named text columns), as rows: one row of `stride`
 * bytes a point or a splat, value i a float or a double at attr[i].offset (aligned to its size).
 * A splat's value is the mean of its cluster's points' values (RS_ATTR_MEAN) or the most frequent
 * value among them, ties to the lowest (RS_ATTR_MAJORITY: classification, return_number,
 * number_of_returns, point_source_id). Names are the input's, lower case, with these spellings
 * made common: red green blue (PLY red/diffuse_red/..., LAS RGB, text r/g/b), nir, alpha, intensity,
 * classification, return_number, number_of_returns, scan_angle (degrees), user_data,
 * point_source_id, gps_time (double); a PLY "scalar_" prefix is dropped. Colours are on the 8-bit
 * scale (0-255) whatever the input: LAS's 16-bit values are divided by 257. */
#define RS_ATTR_MAX 32
#define RS_ATTR_NAME 32
typedef enum rs_attr_kind { RS_ATTR_MEAN = 0, RS_ATTR_MAJORITY } rs_attr_kind;
typedef enum rs_attr_type { RS_ATTR_F32 = 0, RS_ATTR_F64 } rs_attr_type;
typedef struct rs_attr {
    char name[RS_ATTR_NAME];
    rs_attr_kind kind;
    rs_attr_type type;
    uint32_t offset;       /* of the value in a row, bytes */
} rs_attr;
typedef struct rs_attr_schema {
    unsigned count;        /* attributes (0: rows are empty, stride 0) */
    uint32_t stride;       /* bytes a row */
    rs_attr attr[RS_ATTR_MAX];
} rs_attr_schema;
/* Value i of a row of s (borrowed), as a double. Thread-safe. */
RS_API double rs_attr_get(const rs_attr_schema *s, const void *row, unsigned i);
/* Set value i of a row of s (a float attribute gets the value rounded to float, infinite beyond the
 * float range). Thread-safe. */
RS_API void rs_attr_set(const rs_attr_schema *s, void *row, unsigned i, double v);
/* Index of the attribute named name in s, or -1. Thread-safe. */
RS_API int rs_attr_find(const rs_attr_schema *s, const char *name);
/* Append an attribute (name copied, cut at RS_ATTR_NAME - 1 bytes) and lay the rows out again
 * (offsets: doubles first, then floats, in the order added). RS_EPARAM if s is full, the name is
 * empty or already there. Thread-safe (on distinct schemas). */
RS_API int rs_attr_add(rs_attr_schema *s, const char *name, rs_attr_kind kind, rs_attr_type type);

/* ---- in-memory resampling (the core; one tile) ------------------------------------------------- */
/* A tile: points[0, core_count) are core points, points[core_count, count) halo points. Halo points
 * are neighbours only: they shape normals and the mean-shift of core points but join no cluster. */
typedef struct rs_tile {
    rs_points points;
    size_t core_count;
} rs_tile;

/* Result of resampling a tile. The arrays are owned by the result until rs_result_free(&r). */
typedef struct rs_result {
    rs_splat *splats;
    size_t splat_count;
    uint32_t *labels;        /* per core point: index of its splat */
    rs_stage_times times;
    void *attrs;             /* rs_resample_attrs: splat_count rows of its schema (NULL otherwise) */
} rs_result;

/* Resample one tile with ctx's parameters, using their `threads` workers. tile is borrowed for the
 * call; out is filled only on success and then owned by the caller until rs_result_free(out).
 * One thread per ctx. */
RS_API int rs_resample(rs_ctx *ctx, const rs_tile *tile, rs_result *out);
/* rs_resample, and each splat's attributes from the core points' rows: attrs (borrowed for the call)
 * holds at least tile->core_count rows of schema (borrowed), one per point in the tile's order; out->attrs
 * gets splat_count rows of the same schema (NULL if schema->count is 0). The splats are those of
 * rs_resample, except where schema has an attribute named "classification": then no cluster holds
 * points of two classes (the size targets hold as in rs_resample). One thread per ctx. */
RS_API int rs_resample_attrs(rs_ctx *ctx, const rs_tile *tile, const rs_attr_schema *schema, const void *attrs,
                             rs_result *out);
/* Free the arrays of a result and zero it; accepts NULL. Thread-safe (on distinct results). */
RS_API void rs_result_free(rs_result *r);

/* ---- reading point clouds ---------------------------------------------------------------------- */
/* Formats are detected from content: PLY (ascii, binary LE/BE), LAS 1.0-1.4, OBJ (v lines),
 * XYZ text (spaces, tabs or commas, '#' comments; columns from a first line of names such as
 * "x y z nx ny nz red" or "//X,Y,Z", else 3-5 numbers x y z, 6 x y z nx ny nz, 7 or more x y z and
 * ignored columns; normals only from columns named so, other named columns are attributes), PTS (a
 * count line, then x y z intensity r g b: attributes); zstd-compressed input of any of them is
 * decompressed on the fly. */
typedef struct rs_reader rs_reader;

/* Open path ("-" = stdin; path borrowed for the call) and read its header. *out is owned by the
 * caller until rs_reader_free and keeps ctx (borrowed: it must outlive the reader), which receives
 * the messages of its failures. One thread per ctx. */
RS_API int rs_reader_open(rs_ctx *ctx, rs_reader **out, const char *path);
/* rs_reader_open for text input whose columns are declared: columns (borrowed for the call) lists the
 * names of the columns in order, comma-separated ("x,y,z,intensity,red,green,blue"); x y z must be
 * named, nx ny nz all or none, any other name is an attribute (rs_reader_attributes). A first line of names in the file
 * is then skipped. RS_EPARAM if the input is not text. One thread per ctx. */
RS_API int rs_reader_open_columns(rs_ctx *ctx, rs_reader **out, const char *path, const char *columns);
/* As rs_reader_open, on the size bytes at data instead of a file: data is borrowed until rs_reader_free
 * (it must stay unchanged), name (may be NULL: "<memory>") names it in messages and is copied. No
 * descriptor is opened, and plain (not zstd) input buffers at most size + 1 bytes, so opening a small
 * input costs about its size. One thread per ctx. */
RS_API int rs_reader_open_memory(rs_ctx *ctx, const void *data, size_t size, const char *name,
                                 rs_reader **out);
/* Read up to cap points into the caller's arrays: xyz gets 3*n doubles, normals (may be NULL) 3*n
 * floats (zero if the input has none). *out_count = n; 0 at end of input. A failure is sticky: every
 * later read returns it. One thread per ctx. */
RS_API int rs_reader_read(rs_reader *r, double *xyz, float *normals, size_t cap, size_t *out_count);
/* The attributes of the input's points (see rs_attr_schema), as selected (all of them until
 * rs_reader_select_attributes): owned by r until rs_reader_free. One thread per ctx. */
RS_API const rs_attr_schema *rs_reader_attributes(const rs_reader *r);
/* Keep only some attributes, before the first read: spec (borrowed for the call) is "all", "none" or
 * a comma-separated list of names ("red,green,blue,intensity"; "rgb" names the three colours); names
 * the input does not have are an error (RS_EPARAM) naming the first of them and those it has. Every
 * attribute the points carry but the schema does not (and what the reader cannot carry: list
 * properties, LAS flag bits) is named in one reader warning at the first read. One thread per ctx. */
RS_API int rs_reader_select_attributes(rs_reader *r, const char *spec);
/* rs_reader_read, and the points' attribute rows into attrs (n rows of rs_reader_attributes(r);
 * may be NULL: then none are decoded, at the speed of rs_reader_read). One thread per ctx. */
RS_API int rs_reader_read_attrs(rs_reader *r, double *xyz, float *normals, void *attrs, size_t cap,
                                size_t *out_count);
/* 1 if the input carries normals. One thread per ctx. */
RS_API int rs_reader_has_normals(const rs_reader *r);
/* Number of points declared by the header, or 0 if unknown (XYZ, OBJ, stdin of unknown length).
 * One thread per ctx. */
RS_API uint64_t rs_reader_count_hint(const rs_reader *r);
/* Short name of the detected format ("ply-ascii", "ply-le", "ply-be", "las", "obj", "xyz"): a static
 * string. One thread per ctx. */
RS_API const char *rs_reader_format(const rs_reader *r);
/* Number of warnings (skipped unknown header keywords ...), and warning i ("file: place: what"; "" if
 * i is out of range; only the first 100 are kept), owned by r until rs_reader_free. One thread per ctx. */
RS_API size_t rs_reader_warning_count(const rs_reader *r);
RS_API const char *rs_reader_warning(const rs_reader *r, size_t i);
/* Close the input and free r; accepts NULL. One thread per ctx. */
RS_API void rs_reader_free(rs_reader *r);

/* A whole point cloud in memory: xyz is 3*count doubles, normals 3*count floats or NULL if the input
 * has none. Owned by the caller until rs_cloud_free(&c). */
typedef struct rs_cloud {
    double *xyz;
    float *normals;
    size_t count;
} rs_cloud;
/* Load the whole of path (as rs_reader_open) into out, filled only on success. One thread per ctx. */
RS_API int rs_cloud_load(rs_ctx *ctx, const char *path, rs_cloud *out);
/* Free the arrays of a cloud and zero it; accepts NULL. Thread-safe (on distinct clouds). */
RS_API void rs_cloud_free(rs_cloud *c);

/* ---- writing ----------------------------------------------------------------------------------- */
typedef enum rs_format {
    RS_FMT_PLY_BIN = 0,    /* binary_little_endian PLY (default) */
    RS_FMT_PLY_ASCII,
    RS_FMT_PLY_BE,         /* binary_big_endian PLY */
    RS_FMT_XYZ,            /* text: x y z nx ny nz (points) or the splat properties in PLY order */
    RS_FMT_LAS             /* LAS 1.4, point data format 6 (7 with red green blue attributes, 8 with
                              nir too); the splat properties (a point's normal) as extra bytes nx ny nz
                              radius major_x major_y major_z axis_major axis_minor k1 k2 (float)
                              point_count (int32), then the attributes without a LAS field; scale
                              0.0001 (coarser if the extent needs it: rs_writer_set_warning) unless the
                              input was LAS (rs_writer_copy_georef) */
} rs_format;

typedef enum rs_content { RS_CONTENT_SPLATS = 0, RS_CONTENT_POINTS } rs_content;

typedef struct rs_writer rs_writer;

/* Open path for writing ("-" = stdout; path and tmp_dir borrowed for the call). A file is written
 * under a temporary name beside it and renamed into place by rs_writer_finish; rs_writer_free removes
 * it. count_hint is the final element count if known (0 = unknown: a seekable file gets its header
 * patched, a pipe gets the body spooled to tmp_dir first); tmp_dir may be NULL ($TMPDIR or /tmp).
 * *out is owned by the caller until rs_writer_finish or rs_writer_free, and keeps ctx (borrowed: it
 * must outlive the writer), which receives the messages of its failures. One thread per ctx. */
RS_API int rs_writer_open(rs_ctx *ctx, rs_writer **out, const char *path, rs_format fmt, rs_content content,
                          uint64_t count_hint, const char *tmp_dir);
/* Append n splats (content SPLATS), borrowed for the call. A failure is sticky. One thread per ctx. */
RS_API int rs_writer_splats(rs_writer *w, const rs_splat *s, size_t n);
/* Append n points (content POINTS), borrowed for the call; normals may be NULL (zeros are written if
 * the writer writes normals: see rs_writer_set_normals). A failure is sticky. One thread per ctx. */
RS_API int rs_writer_points(rs_writer *w, const double *xyz, const float *normals, size_t n);
/* The attributes of the rows to come (copied), before the first write (default: none). PLY gets them
 * after the splat (or point) properties, named as viewers expect: red green blue alpha as uchar
 * (rounded, clamped to 0-255), intensity float, classification uchar, every other one scalar_NAME
 * (float, or double for a double attribute). XYZ text gets them as named columns. LAS gets its own
 * fields for those it has (intensity, return numbers, classification, scan angle, user data, point
 * source ID, GPS time; red green blue make it point format 7, with nir 8; values rounded and clamped
 * to the field), the others as extra bytes. One thread per ctx. */
RS_API int rs_writer_set_attributes(rs_writer *w, const rs_attr_schema *schema);
/* rs_writer_splats with n attribute rows (borrowed for the call; NULL: zeros). One thread per ctx. */
RS_API int rs_writer_splats_attrs(rs_writer *w, const rs_splat *s, const void *attrs, size_t n);
/* rs_writer_points with n attribute rows (borrowed for the call; NULL: zeros). One thread per ctx. */
RS_API int rs_writer_points_attrs(rs_writer *w, const double *xyz, const float *normals, const void *attrs,
                                  size_t n);
/* A callback for the writer's warnings (such as a LAS scale coarser than 0.1 mm forced by the extent),
 * called on the writing thread with a message "path: what" borrowed for the call. One thread per ctx. */
RS_API void rs_writer_set_warning(rs_writer *w, void (*warning)(void *user, const char *message), void *user);
/* For content POINTS: whether nx ny nz are written (default 1). Call before the first write.
 * One thread per ctx. */
RS_API void rs_writer_set_normals(rs_writer *w, int with_normals);
/* Complete the file: write or patch the header, flush, rename into place; then free w, whether this
 * succeeds or not (on failure the temporary output is removed). One thread per ctx. */
RS_API int rs_writer_finish(rs_writer *w);
/* Abandon: remove the temporary output and free w; accepts NULL. One thread per ctx. */
RS_API void rs_writer_free(rs_writer *w);
/* For LAS output from a LAS input: keep r's scale, offset, system identifier, file source ID, date and
 * coordinate system records (GeoTIFF keys 34735-34737, WKT 2111/2112: VLRs, and EVLRs once r has been
 * read to its end) byte for byte. Any time before rs_writer_finish; r is borrowed for the call. No
 * effect for other formats or inputs (returns 0). 0, RS_ENOMEM, or w's sticky failure. One thread per
 * ctx. */
RS_API int rs_writer_copy_georef(rs_writer *w, const rs_reader *r);

/* ---- streaming (out-of-core) ------------------------------------------------------------------- */
typedef struct rs_stream_opts {
    uint64_t memory_bytes;         /* budget (default 512 MiB) */
    const char *tmp_dir;           /* NULL: $TMPDIR or /tmp */
    int zstd_level;                /* spill compression level (default 1) */
    double tile_points;            /* 0: derived from the budget; else target core points per tile */
    rs_format format;              /* output format */
    const char *columns;           /* text input: its columns declared (rs_reader_open_columns), or NULL */
    const char *attributes;        /* attributes carried per splat (rs_reader_select_attributes): NULL or
                                      "all" (default), "none", or a list of names; with
                                      "classification" among them no splat mixes classes */
    volatile const int *cancel;    /* if not NULL and *cancel != 0, the run stops with RS_EINTERRUPTED */
    void (*progress)(void *user, uint64_t points_read, uint64_t tiles_done, uint64_t tiles_total);
    void *progress_user;
    /* If not NULL: called once for each warning of the input's reader (rs_reader_warning: "file:
     * place: what"; borrowed for the call), on the calling thread, when the input has been read (also
     * when the run then fails); past the reader's first 100, one message gives how many more. */
    void (*warning)(void *user, const char *message);
    void *warning_user;
} rs_stream_opts;

typedef struct rs_stream_stats {
    uint64_t points_in;
    uint64_t splats_out;
    uint64_t tiles;
    rs_stage_times times;          /* summed over tiles (CPU seconds of the workers) */
    double partition_seconds;      /* wall seconds of the partition pass */
    double total_seconds;          /* wall seconds of the whole run */
    const char *input_format;      /* rs_reader_format of the input (static string) */
    int input_normals;             /* 1 if the input carried normals */
    uint64_t warnings;             /* the reader's warnings, all counted (see rs_stream_opts.warning) */
    double tile_points;            /* target core points per tile in force (given or derived) */
    rs_attr_schema attributes;     /* the attributes carried per splat (those written) */
} rs_stream_stats;

/* The defaults above. Thread-safe. */
RS_API rs_stream_opts rs_stream_opts_default(void);
/* Minimum memory budget for ctx's parameters (bytes), without attributes: a run that carries them
 * needs more (their rows count in the budget) and fails with RS_EBUDGET, naming them, once the input
 * is open if the budget cannot hold them. One thread per ctx. */
RS_API uint64_t rs_estimate_memory(const rs_ctx *ctx);
/* Resample in_path ("-" = stdin) into out_path ("-" = stdout) within opts->memory_bytes, with ctx's
 * parameters (threads workers). Paths, opts (NULL: the defaults) and what it points to are borrowed
 * for the call (progress is called on the calling thread); stats (may be NULL) is filled on success.
 * Temporary files are removed on every return path. One thread per ctx. */
RS_API int rs_stream_run(rs_ctx *ctx, const char *in_path, const char *out_path,
                         const rs_stream_opts *opts, rs_stream_stats *stats);

#ifdef __cplusplus
}
#endif
#endif /* RESPLAT_H */
