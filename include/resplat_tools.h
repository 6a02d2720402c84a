/* resplat_tools.h - the API of the project's tools (resplat-gen, resplat-eval, resplat-baseline,
 * resplat-render, the tests and benchmarks), not of the product: triangle meshes, the paper's error
 * measure and the further quality measures (reconstruction, coverage, centre-on-surface, curvature
 * contrast), and the baseline simplifiers and samplers it is compared with. It may change with the
 * tools; programs that resample point clouds need resplat.h alone.
 *
 * The conventions of resplat.h hold here too: fallible functions return 0 or a negative RS_E* status
 * with the detail message in rs_ctx_last_error(ctx) (ctx given directly or kept by the evaluator),
 * whatever the library creates is freed by rs_<type>_free, pointers passed in are borrowed for the
 * call, and "One thread per ctx" / "Thread-safe" mean what they mean there. */
#ifndef RESPLAT_TOOLS_H
#define RESPLAT_TOOLS_H

#include "resplat.h"

#ifdef __cplusplus
extern "C" {
#endif

/* ---- triangle meshes (src/io/mesh.c) ----------------------------------------------------------- */
/* A triangle mesh (PLY faces or tristrips, OBJ f lines) for sampling and evaluation tools. The
 * arrays are owned by the mesh until rs_mesh_free(&m). */
typedef struct rs_mesh {
    double *xyz;           /* 3*vertex_count */
    size_t vertex_count;
    uint32_t *tri;         /* 3*tri_count vertex indices, each below vertex_count */
    size_t tri_count;
} rs_mesh;
/* Load the mesh of path (as rs_reader_open; borrowed for the call) into out, filled only on success.
 * RS_EFORMAT if a triangle names a vertex that is not there. One thread per ctx. */
RS_API int rs_mesh_load(rs_ctx *ctx, const char *path, rs_mesh *out);
/* Free the arrays of a mesh and zero it; accepts NULL. Thread-safe (on distinct meshes). */
RS_API void rs_mesh_free(rs_mesh *m);

/* ---- splat files (src/io/splat_load.c) --------------------------------------------------------- */
/* Load the splats of the splat PLY path (borrowed for the call): resplat's PLY output or any PLY whose
 * first element is `vertex` with scalar properties only, scalar_axis_major among them; ascii or binary
 * of either byte order, zstd-compressed too. Fills center, normal, radius, major, axis_major,
 * axis_minor, k1, k2, point_count from x y z nx ny nz radius scalar_major_{x,y,z} scalar_axis_major
 * scalar_axis_minor scalar_k1 scalar_k2 scalar_count; other properties are skipped, missing ones are
 * 0. The header's count is checked against the bytes the file holds before it sizes anything (an
 * ascii row takes at least two bytes a property), the rows against the count, and each value against
 * its field (finite centre, float fields within the float range, scalar_count a 32-bit count).
 * Returns 0 with *out (owned by the caller until rs_splats_free) and *out_count set; 1 if path is not
 * a splat PLY (a point cloud, a PLY of other properties, a header of no splats, "-": stdin is read
 * once) and should be read as points (nothing allocated, no message); or <0: RS_ETRUNCATED (a count
 * the data cannot hold, rows missing), RS_EFORMAT (a bad count, a duplicate property, a value out of
 * range), RS_EIO, RS_ENOMEM, with a message naming path and the place (header line, splat, byte or
 * line). One thread per ctx. */
RS_API int rs_splats_load(rs_ctx *ctx, const char *path, rs_splat **out, size_t *out_count);
/* Free what rs_splats_load returned; accepts NULL. Thread-safe. */
RS_API void rs_splats_free(rs_splat *splats);

/* ---- quality measurement (src/eval/eval.c) ----------------------------------------------------- */
/* The geometric error of the paper's section 5.3: for a point q of the original S, d(q, S') = |q - P(q)|,
 * P the "almost orthogonal" MLS projection (Alexa & Adamson 2004) onto the surface of the simplified
 * set S': a plane through the Gaussian-weighted mean of q's nearest points of S', normal the weighted
 * mean of their normals (PCA normals if S' has none), iterated until the foot point is stable. */
typedef struct rs_eval_opts {
    unsigned k;            /* points of S' weighted in one projection (10) */
    unsigned k_bandwidth;  /* bandwidth of a point of S' = distance to its k_bandwidth-th neighbour (2) */
    unsigned max_iter;     /* projection iterations per neighbour gathering (30) */
    double tolerance;      /* a projection stops when a step is below tolerance * bandwidth (1e-6) */
    unsigned threads;      /* worker threads, started once by rs_eval_create (1) */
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

/* The defaults above. Thread-safe. */
RS_API rs_eval_opts rs_eval_opts_default(void);
/* Build the evaluator of S' = simplified (copied: the view is borrowed for the call; normals may be
 * NULL) with opts (borrowed; NULL: the defaults). RS_EPARAM if fewer than 3 points or opts out of
 * range. *out is owned by the caller until rs_eval_free and keeps ctx (borrowed: it must outlive the
 * evaluator), which receives the messages of its failures. ctx's parameters are not used.
 * One thread per ctx. */
RS_API int rs_eval_create(rs_ctx *ctx, rs_eval **out, const rs_points *simplified, const rs_eval_opts *opts);
/* Free an evaluator and stop its workers; accepts NULL. One thread per ctx. */
RS_API void rs_eval_free(rs_eval *e);
/* out_dist[i] = d(q_i, S') for the n points xyz (3n doubles, borrowed for the call) into the caller's
 * out_dist (n doubles), using opts.threads workers. One thread per ctx (a failure writes e's ctx). */
RS_API int rs_eval_distances(const rs_eval *e, const double *xyz, size_t n, double *out_dist);
/* The reconstruction measure (issue 10): out_dist[i] = distance from q_i to the plane through its
 * RS_EVAL_PLANE_K nearest points of S', a Gaussian-weighted PCA plane, weights exp(-d^2 / h^2) with d
 * the distance of the neighbour to q_i and h the distance to the RS_EVAL_PLANE_K-th; the normals of S'
 * and opts other than threads are not used. xyz (3n doubles) is borrowed for the call, out_dist is the
 * caller's (n doubles). One thread per ctx (a failure writes e's ctx). */
#define RS_EVAL_PLANE_K 8
RS_API int rs_eval_plane_distances(const rs_eval *e, const double *xyz, size_t n, double *out_dist);
/* Fold n points and their distances (borrowed for the call) into the caller's s. Thread-safe (on
 * distinct s). */
RS_API void rs_eval_stats_add(rs_eval_stats *s, const double *xyz, const double *dist, size_t n);
/* Delta_max, Delta_avg and their normalised values from s (zeros if s holds no point). Thread-safe. */
RS_API rs_eval_summary rs_eval_stats_summary(const rs_eval_stats *s);

/* ---- coverage by splat discs (src/eval/coverage.c) --------------------------------------------- */
/* How far the input lies from the output's splats: the 3D distance from a point to a splat's filled
 * elliptical disc (centre, normal, major direction, axis_major, axis_minor): the in-plane offset
 * clamped to the ellipse, combined with the offset along the normal; minimised exactly over all
 * splats. */
typedef struct rs_coverage rs_coverage;
/* Index the count splats (copied: borrowed for the call) for queries on threads workers (started
 * once, here). RS_EPARAM if count is 0 or threads outside [1, 256]. *out is owned by the caller until
 * rs_coverage_free and keeps ctx (borrowed: it must outlive the index), which receives the messages
 * of its failures. One thread per ctx. */
RS_API int rs_coverage_create(rs_ctx *ctx, rs_coverage **out, const rs_splat *splats, size_t count,
                              unsigned threads);
/* Free an index and stop its workers; accepts NULL. One thread per ctx. */
RS_API void rs_coverage_free(rs_coverage *c);
/* out_dist[i] = distance from point i of xyz (3n doubles, borrowed for the call) to the nearest disc,
 * into the caller's out_dist (n doubles). One thread per ctx (a failure writes c's ctx). */
RS_API int rs_coverage_distances(const rs_coverage *c, const double *xyz, size_t n, double *out_dist);
/* Distance from q to the disc of s (the function rs_coverage_distances minimises); both borrowed for
 * the call. Thread-safe. */
RS_API double rs_splat_disc_distance(const rs_splat *s, const double q[3]);

/* ---- the input's surface: centre-on-surface, curvature contrast (src/eval/surface.c) ----------- */
/* Where output points sit on the original S: a kd-tree over S and, per point of S, its surface
 * variation l0 / (l0 + l1 + l2) from the PCA of its RS_SURFACE_K nearest points of S (itself
 * included; Pauly et al. 2002). */
#define RS_SURFACE_K 16
typedef struct rs_surface rs_surface;
/* Build from original (copied: borrowed for the call; its normals are not used) on threads workers
 * (started once, here). RS_EPARAM if original has fewer than RS_SURFACE_K points or threads is
 * outside [1, 256]. *out is owned by the caller until rs_surface_free and keeps ctx (borrowed: it
 * must outlive s), which receives the messages of its failures. One thread per ctx. */
RS_API int rs_surface_create(rs_ctx *ctx, rs_surface **out, const rs_points *original, unsigned threads);
/* Free s and stop its workers; accepts NULL. One thread per ctx. */
RS_API void rs_surface_free(rs_surface *s);
/* Centre-on-surface: out_dist[i] = distance from point i of xyz (3n doubles, borrowed for the call)
 * to the PCA plane (centroid, smallest-eigenvalue normal) of its RS_SURFACE_K nearest points of S,
 * into the caller's out_dist (n doubles). One thread per ctx (a failure writes s's ctx). */
RS_API int rs_surface_distances(const rs_surface *s, const double *xyz, size_t n, double *out_dist);
/* Centre-on-surface by curvature: the mean over the deciles of S's surface variation (ranked as by
 * rs_surface_contrast, decile d holding ranks [d ceil(count/10), (d + 1) ceil(count/10))) of the mean
 * of dist[i] over the points i of xyz whose nearest point of S lies in that decile; deciles that hold
 * no point are left out. It compares samplings of different density: a sampler that puts more points
 * where the surface bends has a larger plain mean (a curved place lies farther from its neighbours'
 * plane) at the same distance within each decile. Into *out_mean (0 for n = 0). One thread per ctx. */
RS_API int rs_surface_strata(const rs_surface *s, const double *xyz, const double *dist, size_t n, double *out_mean);
/* Surface variation of point i of S (0 if i is out of range). One thread per ctx. */
RS_API double rs_surface_variation(const rs_surface *s, size_t i);

/* Curvature contrast: each of n output points is counted at its nearest point of S (ties: the smaller
 * index); the points of S are ranked by surface variation (ties: index), the top decile being the
 * ceil(count/10) highest and the bottom decile the ceil(count/10) lowest. */
typedef struct rs_contrast {
    double rate_top;         /* output points per point of S in the top decile of curvature */
    double rate_bottom;      /* the same in the bottom decile */
    double contrast;         /* rate_top / rate_bottom (INFINITY if rate_bottom is 0 and rate_top not) */
    double variation_top;    /* smallest surface variation in the top decile */
    double variation_bottom; /* largest surface variation in the bottom decile */
} rs_contrast;
/* The contrast of the n points xyz (3n doubles, borrowed for the call) into the caller's *out, filled
 * only on success. One thread per ctx (a failure writes s's ctx). */
RS_API int rs_surface_contrast(const rs_surface *s, const double *xyz, size_t n, rs_contrast *out);

/* ---- baseline simplifiers (src/eval/baseline.c) ------------------------------------------------ */

/* Baselines of Pauly, Gross, Kobbelt 2002, "Efficient simplification of point-sampled surfaces",
 * each driven to a target output count: a parameter of the method is searched for until the count is
 * within 1% of the target where the method allows it (the result says what was found). Two samplers
 * keep exactly target input points instead (issue 10):
 * - fps, farthest-point sampling: first the point farthest from the input's centroid, then repeatedly
 *   the point farthest from those chosen (ties: the smaller index), exact; the chosen points in the
 *   order chosen. Each choice rescans only the grid cells within the covering radius (1M points to 6%
 *   in 2-3 s).
 * - random: a uniform subset without repeats, a function of (in->count, target, seed) alone; the
 *   chosen points in input order.
 * Their normals are the input's, else oriented PCA normals of 10 input neighbours; labels[i] is the
 * chosen point nearest to point i. */
typedef enum rs_baseline_method {
    RS_BASELINE_INCREMENTAL = 0,   /* uniform incremental clustering: region growing within a radius */
    RS_BASELINE_HIERARCHICAL,      /* binary splits by cluster size and surface variation */
    RS_BASELINE_VOXEL,             /* centroid of the points of each occupied cell of a grid */
    RS_BASELINE_FPS,               /* farthest-point sampling of exactly target input points */
    RS_BASELINE_RANDOM             /* seeded uniform random subset of exactly target input points */
} rs_baseline_method;

/* Options of rs_baseline_run. */
typedef struct rs_baseline_opts {
    uint64_t seed;         /* random: the seed of the subset (1); unused by the other methods */
} rs_baseline_opts;

/* Output of a baseline; the arrays are owned by the result until rs_baseline_result_free(&r). */
typedef struct rs_baseline_result {
    double *xyz;           /* 3*count: cluster centroids */
    float *normals;        /* 3*count: unit mean normals of the clusters */
    size_t count;
    uint32_t *labels;      /* per input point: index of its cluster (fps, random: nearest chosen point) */
    double parameter;      /* radius (incremental), variation bound (hierarchical), cell size (voxel),
                              covering radius left: largest distance from an input point to the chosen
                              set (fps), seed (random; exact below 2^53) */
    unsigned searches;     /* runs of the method made to meet the target (1 for fps, random) */
} rs_baseline_result;

/* "incremental", "hierarchical", "voxel", "fps", "random" (static strings; NULL for anything else).
 * Thread-safe. */
RS_API const char *rs_baseline_name(rs_baseline_method m);
/* Method of a name (borrowed for the call) into *out, or RS_EPARAM (no message: there is no ctx).
 * Thread-safe. */
RS_API int rs_baseline_from_name(const char *name, rs_baseline_method *out);
/* The defaults above. Thread-safe. */
RS_API rs_baseline_opts rs_baseline_opts_default(void);
/* Simplify in (borrowed for the call; PCA normals are computed if in->normals is NULL) into about
 * target clusters (exactly target points for fps and random) with opts (borrowed for the call; NULL:
 * the defaults). RS_EPARAM if target is 0 or above in->count. out is filled only on success and then
 * owned by the caller until rs_baseline_result_free(out). ctx's parameters are not used.
 * One thread per ctx. */
RS_API int rs_baseline_run(rs_ctx *ctx, rs_baseline_method m, const rs_points *in, size_t target,
                           const rs_baseline_opts *opts, rs_baseline_result *out);
/* Free the arrays of a result and zero it; accepts NULL. Thread-safe (on distinct results). */
RS_API void rs_baseline_result_free(rs_baseline_result *r);

/* ---- distributed runs (src/stream/stream_dist.c) ----------------------------------------------- */
/* rs_stream_run spread over processes (tools/resplat-mpi.c: MPI ranks) that share a work directory.
 * One process calls rs_dist_begin: it partitions the input exactly as rs_stream_run would (or, if the
 * directory already holds the partition of the same input and parameters, reuses it) and opens the
 * output; the others then call rs_dist_attach. Or every process calls rs_dist_begin_ranks, which
 * reads a file's byte ranges in parallel and leaves every process as those two would. Any process runs tiles with rs_dist_tile_run, each tile
 * once, into a result file of the directory; the first process commits them in tile order with
 * rs_dist_commit_ready and ends with rs_dist_finish. The output is rs_stream_run's for the same
 * input, parameters, memory and tile size, byte for byte, whichever process ran which tile. Every
 * file of the directory is written under a temporary name and renamed, so after a crash a rerun with
 * the same arguments skips the partition and every tile whose result exists. One thread per ctx;
 * one rs_dist per process. */
typedef struct rs_dist rs_dist;
/* A distributed run with ctx's parameters (ctx borrowed until rs_dist_free) in work_dir (created by
 * rs_dist_begin if missing) with opts (copied; its pointers borrowed; progress is not called). */
RS_API int rs_dist_create(rs_ctx *ctx, rs_dist **out, const char *work_dir, const rs_stream_opts *opts);
/* Free the run; an output not finished is removed. Accepts NULL. */
RS_API void rs_dist_free(rs_dist *d);
/* The first process: open out_path, then partition in_path ("-" = stdin) into the work directory,
 * or reuse its partition if its manifest matches (RS_EPARAM if it holds another run's). */
RS_API int rs_dist_begin(rs_dist *d, const char *in_path, const char *out_path);
/* The processes' collective that rs_dist_begin_ranks calls on every process in the same order (MPI's
 * gather, by the tool): process `rank` gives size bytes at mine (borrowed for the call); if to_all,
 * every process receives every process's bytes, else process 0 alone (the others get *all = NULL).
 * *all is the concatenation in process order, *sizes (one per process) their lengths, both malloc'd
 * and freed by the caller. 0, or <0 (the run fails). */
typedef int (*rs_dist_gather_fn)(void *user, int to_all, const void *mine, size_t size, unsigned char **all,
                                 size_t **sizes);
/* rs_dist_begin on `ranks` processes at once, each calling this (process 0 opens out_path; the others
 * pass NULL): where in_path is a file whose format has fixed-size records (binary PLY with the
 * vertex element first, LAS) or lines (XYZ text), every process reads its own byte range of it
 * (a record or line belongs to the range holding its first byte), spools it, and bins it into its
 * own tile file; the counts, boxes and samples merge through gather into the grid rs_stream_run
 * builds, and the tile streams are the ranges' pieces in process order, which is input order, so
 * the output is rs_stream_run's, byte for byte. Stdin, zstd input and the other formats: process 0
 * partitions alone (rs_dist_begin). A failure on any process fails every process; process 0's
 * message names the failing process ("rank 2: scan.xyz: line 81004: bad number 'x'"). */
RS_API int rs_dist_begin_ranks(rs_dist *d, const char *in_path, const char *out_path, int rank, int ranks,
                               rs_dist_gather_fn gather, void *user);
/* This process's part of a partition read in ranges (seconds of wall time). */
typedef struct rs_dist_range_stats {
    uint64_t points;           /* of its byte range */
    double read_seconds;       /* pass 1 on its range: read, spool (and for text, the sample read back) */
    double grid_seconds;       /* the grid, radii and masses from the merged sample (every process: serial) */
    double bin_seconds;        /* pass 2: its spool into its tile file */
    double record_seconds;     /* process 0: the chunk lists merged, the record written (serial) */
} rs_dist_range_stats;
/* 1 if the partition of rs_dist_begin_ranks was read in ranges (then *out, if not NULL, is filled). */
RS_API int rs_dist_ranged(const rs_dist *d, rs_dist_range_stats *out);
/* Every other process, once rs_dist_begin has returned 0: load the partition of the directory. */
RS_API int rs_dist_attach(rs_dist *d);
/* Tiles of the partition (after rs_dist_begin or rs_dist_attach). */
RS_API size_t rs_dist_tile_count(const rs_dist *d);
/* 1 if rs_dist_begin reused an earlier partition. */
RS_API int rs_dist_resumed(const rs_dist *d);
/* 1 if the result of tile t is in the work directory. */
RS_API int rs_dist_tile_done(const rs_dist *d, size_t t);
/* Run tile t (below rs_dist_tile_count) on ctx's threads within the memory budget and write its
 * result to the work directory. A failure's message names the tile. */
RS_API int rs_dist_tile_run(rs_dist *d, size_t t);
/* The first process: commit, in tile order, every next tile whose result is there; *committed (may
 * be NULL) = tiles committed so far. */
RS_API int rs_dist_commit_ready(rs_dist *d, size_t *committed);
/* The first process, every tile committed: put the output in place and fill stats (may be NULL; its
 * input_format is owned by d). */
RS_API int rs_dist_finish(rs_dist *d, rs_stream_stats *stats);

#ifdef __cplusplus
}
#endif
#endif /* RESPLAT_TOOLS_H */
