/* resplat.h - curvature-aware adaptive re-sampling of point clouds into elliptical splats.
 *
 * The only public header. Method: Miao, Pajarola, Feng, "Curvature-aware adaptive re-sampling for
 * point-sampled geometry" (adaptive mean-shift in position+normal space, hierarchical splitting of the
 * modes, one splat per cluster). Every fallible function returns 0 or a negative RS_E* status; on error
 * its outputs are untouched and a detail message is available from the handle it was given.
 * Handles are not thread-safe: use one per thread. Nothing here prints, exits or installs handlers. */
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

/* Static string for a status code ("unknown error" for anything else). */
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
 * 0 for the paper's threshold rule). */
RS_API rs_params rs_params_default(void);

/* 0 if every field is in range, else RS_EPARAM with a message naming the field in msg. */
RS_API int rs_params_check(const rs_params *p, char *msg, size_t msg_size);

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

/* ---- in-memory resampling (the core; one tile) ------------------------------------------------- */
typedef struct rs_ctx rs_ctx;

/* Create a context holding a copy of p. RS_EPARAM if p is out of range. */
RS_API int rs_ctx_create(rs_ctx **out, const rs_params *p);
/* Free a context; accepts NULL. */
RS_API void rs_ctx_free(rs_ctx *ctx);
/* Detail message of the last error on ctx ("" if none); owned by ctx. */
RS_API const char *rs_ctx_last_error(const rs_ctx *ctx);
/* Parameters in force (owned by ctx). */
RS_API const rs_params *rs_ctx_params(const rs_ctx *ctx);

/* A tile: points[0, core_count) are core points, points[core_count, count) halo points. Halo points
 * are neighbours only: they shape normals and the mean-shift of core points but join no cluster. */
typedef struct rs_tile {
    rs_points points;
    size_t core_count;
} rs_tile;

/* Result of resampling a tile. All arrays owned by the result until rs_result_free. */
typedef struct rs_result {
    rs_splat *splats;
    size_t splat_count;
    uint32_t *labels;        /* per core point: index of its splat */
    rs_stage_times times;
} rs_result;

/* Resample one tile with ctx's parameters, using ctx->threads workers.
 * tile is borrowed for the call; out is filled only on success. */
RS_API int rs_resample(rs_ctx *ctx, const rs_tile *tile, rs_result *out);
/* Free the arrays of a result and zero it; accepts NULL. */
RS_API void rs_result_free(rs_result *r);

/* ---- reading point clouds ---------------------------------------------------------------------- */
/* Formats are detected from content: PLY (ascii, binary LE/BE), LAS 1.0-1.4, OBJ (v lines),
 * XYZ text (x y z [nx ny nz], spaces, tabs or commas, '#' comments); zstd-compressed input of any of
 * them is decompressed on the fly. */
typedef struct rs_reader rs_reader;

/* Open path ("-" = stdin). On failure returns <0 and, if err is not NULL, a one-line message. */
RS_API int rs_reader_open(rs_reader **out, const char *path, char *err, size_t err_size);
/* Read up to cap points: xyz gets 3*n doubles, normals (may be NULL) 3*n floats (zero if the input
 * has none). *out_count = n; 0 at end of input. Returns 0 or <0 (message in rs_reader_error). */
RS_API int rs_reader_read(rs_reader *r, double *xyz, float *normals, size_t cap, size_t *out_count);
/* 1 if the input carries normals. */
RS_API int rs_reader_has_normals(const rs_reader *r);
/* Number of points declared by the header, or 0 if unknown (XYZ, OBJ, stdin of unknown length). */
RS_API uint64_t rs_reader_count_hint(const rs_reader *r);
/* Short name of the detected format ("ply-ascii", "ply-le", "ply-be", "las", "obj", "xyz"). */
RS_API const char *rs_reader_format(const rs_reader *r);
/* Last error message, "file: place: what" ("" if none); owned by r. */
RS_API const char *rs_reader_error(const rs_reader *r);
/* Number of warnings (skipped unknown header keywords ...); messages through rs_reader_warning. */
RS_API size_t rs_reader_warning_count(const rs_reader *r);
RS_API const char *rs_reader_warning(const rs_reader *r, size_t i);
/* Close; accepts NULL. */
RS_API void rs_reader_close(rs_reader *r);

/* Load a whole point cloud into memory (arrays owned by the caller, free() them). */
RS_API int rs_cloud_load(const char *path, double **out_xyz, float **out_normals, size_t *out_count,
                         char *err, size_t err_size);

/* A triangle mesh (PLY faces or tristrips, OBJ f lines) for sampling and evaluation tools. */
typedef struct rs_mesh {
    double *xyz;           /* 3*vertex_count */
    size_t vertex_count;
    uint32_t *tri;         /* 3*tri_count vertex indices */
    size_t tri_count;
} rs_mesh;
/* Load a mesh; the caller frees it with rs_mesh_free. */
RS_API int rs_mesh_load(const char *path, rs_mesh *out, char *err, size_t err_size);
RS_API void rs_mesh_free(rs_mesh *m);

/* ---- writing ----------------------------------------------------------------------------------- */
typedef enum rs_format {
    RS_FMT_PLY_BIN = 0,    /* binary_little_endian PLY (default) */
    RS_FMT_PLY_ASCII,
    RS_FMT_PLY_BE,         /* binary_big_endian PLY */
    RS_FMT_XYZ             /* text: x y z nx ny nz (points) or the splat properties in PLY order */
} rs_format;

typedef enum rs_content { RS_CONTENT_SPLATS = 0, RS_CONTENT_POINTS } rs_content;

typedef struct rs_writer rs_writer;

/* Open path for writing ("-" = stdout). A file is written under a temporary name beside it and renamed
 * at rs_writer_close; rs_writer_abort removes it. count_hint is the final element count if known (0 =
 * unknown: a seekable file gets its header patched, a pipe gets the body spooled to tmp_dir first).
 * tmp_dir may be NULL ($TMPDIR or /tmp). */
RS_API int rs_writer_open(rs_writer **out, const char *path, rs_format fmt, rs_content content,
                          uint64_t count_hint, const char *tmp_dir, char *err, size_t err_size);
/* Append splats (content SPLATS). */
RS_API int rs_writer_splats(rs_writer *w, const rs_splat *s, size_t n);
/* Append points (content POINTS); normals may be NULL (then no normal properties are written only if
 * the writer was opened for points without normals: see rs_writer_set_normals). */
RS_API int rs_writer_points(rs_writer *w, const double *xyz, const float *normals, size_t n);
/* For content POINTS: whether nx ny nz are written (default 1). Call before the first write. */
RS_API void rs_writer_set_normals(rs_writer *w, int with_normals);
/* Finish: write or patch the header, flush, rename into place, free w. On failure the temporary
 * output is removed and, if err is not NULL, the message ("path: what failed") copied to it. */
RS_API int rs_writer_finish(rs_writer *w, char *err, size_t err_size);
/* rs_writer_finish without the message. */
RS_API int rs_writer_close(rs_writer *w);
/* Abandon: remove the temporary output, free w; accepts NULL. */
RS_API void rs_writer_abort(rs_writer *w);
/* Last error message ("" if none). */
RS_API const char *rs_writer_error(const rs_writer *w);

/* ---- quality measurement and baseline simplifiers (eval.c, baseline.c) ------------------------- */
/* The geometric error of the paper's section 5.3: for a point q of the original S, d(q, S') = |q - P(q)|,
 * P the "almost orthogonal" MLS projection (Alexa & Adamson 2004) onto the surface of the simplified
 * set S': a plane through the Gaussian-weighted mean of q's nearest points of S', normal the weighted
 * mean of their normals (PCA normals if S' has none), iterated until the foot point is stable. */
typedef struct rs_eval_opts {
    unsigned k;            /* points of S' weighted in one projection (10) */
    unsigned k_bandwidth;  /* bandwidth of a point of S' = distance to its k_bandwidth-th neighbour (2) */
    unsigned max_iter;     /* projection iterations per neighbour gathering (30) */
    double tolerance;      /* a projection stops when a step is below tolerance * bandwidth (1e-6) */
    unsigned threads;      /* worker threads (1) */
} rs_eval_opts;

typedef struct rs_eval rs_eval;

/* Running totals of d over the original, filled chunk by chunk. Zero-initialise before use. */
typedef struct rs_eval_stats {
    uint64_t count;        /* original points seen */
    double sum;            /* sum of d(q, S') */
    double max;            /* largest d(q, S') = Delta_max */
    double lo[3], hi[3];   /* bounding box of the original points seen */
} rs_eval_stats;

/* Delta values, raw (model units) and normalised by the original's bounding-box diagonal. */
typedef struct rs_eval_summary {
    uint64_t count;
    double delta_max, delta_avg;
    double diagonal;
    double delta_max_norm, delta_avg_norm;   /* Delta*_max, Delta*_avg */
} rs_eval_summary;

RS_API rs_eval_opts rs_eval_opts_default(void);
/* Build the evaluator of S' = simplified (copied: the view is borrowed for the call; normals may be
 * NULL). RS_EPARAM if fewer than 3 points or opts out of range; a message in err if err is not NULL. */
RS_API int rs_eval_create(rs_eval **out, const rs_points *simplified, const rs_eval_opts *opts,
                          char *err, size_t err_size);
/* Free an evaluator; accepts NULL. */
RS_API void rs_eval_free(rs_eval *e);
/* out_dist[i] = d(q_i, S') for the n points xyz (3n doubles), using opts.threads workers.
 * Several threads may call this on one e at once (e is read only). 0 or <0. */
RS_API int rs_eval_distances(const rs_eval *e, const double *xyz, size_t n, double *out_dist);
/* Fold n points and their distances into s. */
RS_API void rs_eval_stats_add(rs_eval_stats *s, const double *xyz, const double *dist, size_t n);
/* Delta_max, Delta_avg and their normalised values from s (zeros if s holds no point). */
RS_API rs_eval_summary rs_eval_stats_summary(const rs_eval_stats *s);

/* Baselines of Pauly, Gross, Kobbelt 2002, "Efficient simplification of point-sampled surfaces",
 * each driven to a target output count: a parameter of the method is searched for until the count is
 * within 1% of the target where the method allows it (the result says what was found). */
typedef enum rs_baseline_method {
    RS_BASELINE_INCREMENTAL = 0,   /* uniform incremental clustering: region growing within a radius */
    RS_BASELINE_HIERARCHICAL,      /* binary splits by cluster size and surface variation */
    RS_BASELINE_VOXEL              /* centroid of the points of each occupied cell of a grid */
} rs_baseline_method;

/* Output of a baseline; arrays malloc'd, owned by the result until rs_baseline_result_free. */
typedef struct rs_baseline_result {
    double *xyz;           /* 3*count: cluster centroids */
    float *normals;        /* 3*count: unit mean normals of the clusters */
    size_t count;
    uint32_t *labels;      /* per input point: index of its cluster */
    double parameter;      /* radius (incremental), variation bound (hierarchical), cell size (voxel) */
    unsigned searches;     /* runs of the method made to meet the target */
} rs_baseline_result;

/* "incremental", "hierarchical", "voxel" (NULL for anything else). */
RS_API const char *rs_baseline_name(rs_baseline_method m);
/* Method of a name, or RS_EPARAM. */
RS_API int rs_baseline_from_name(const char *name, rs_baseline_method *out);
/* Simplify in (borrowed for the call; PCA normals are computed if in->normals is NULL) into about
 * target clusters. RS_EPARAM if target is 0 or above in->count; message in err. */
RS_API int rs_baseline_run(rs_baseline_method m, const rs_points *in, size_t target,
                           rs_baseline_result *out, char *err, size_t err_size);
/* Free the arrays of a result and zero it; accepts NULL. */
RS_API void rs_baseline_result_free(rs_baseline_result *r);

/* ---- streaming (out-of-core) ------------------------------------------------------------------- */
typedef struct rs_stream_opts {
    uint64_t memory_bytes;         /* budget (default 512 MiB) */
    const char *tmp_dir;           /* NULL: $TMPDIR or /tmp */
    int zstd_level;                /* spill compression level (default 1) */
    double tile_points;            /* 0: derived from the budget; else target core points per tile */
    rs_format format;              /* output format */
    volatile const int *cancel;    /* if not NULL and *cancel != 0, the run stops with RS_EINTERRUPTED */
    void (*progress)(void *user, uint64_t points_read, uint64_t tiles_done, uint64_t tiles_total);
    void *progress_user;
} rs_stream_opts;

typedef struct rs_stream_stats {
    uint64_t points_in;
    uint64_t splats_out;
    uint64_t tiles;
    rs_stage_times times;          /* summed over tiles (CPU seconds of the workers) */
    double partition_seconds;      /* wall seconds of the partition pass */
    double total_seconds;          /* wall seconds of the whole run */
} rs_stream_stats;

RS_API rs_stream_opts rs_stream_opts_default(void);
/* Minimum memory budget for ctx's parameters (bytes). */
RS_API uint64_t rs_estimate_memory(const rs_ctx *ctx);
/* Resample in_path ("-" = stdin) into out_path ("-" = stdout) within opts->memory_bytes. Temporary
 * files are removed on every return path. Message of a failure in rs_ctx_last_error(ctx). */
RS_API int rs_stream_run(rs_ctx *ctx, const char *in_path, const char *out_path,
                         const rs_stream_opts *opts, rs_stream_stats *stats);

#ifdef __cplusplus
}
#endif
#endif /* RESPLAT_H */
