/* stream.h - internal interfaces of the out-of-core engine: zstd spill files (spill.c), the adaptive
 * tile grid, point sample and halo geometry (grid.c), and the diagnostics of a streaming run (stream.c).
 * Only the stream*.c files chain them (each stage's state is in stream_run.h); spill.c is the only
 * file here with <zstd.h>, and <uv.h> is in pool.c, spill.c and stream.c alone. */
#ifndef RS_STREAM_H
#define RS_STREAM_H

#include "pipeline.h"

/* ---- spill files (spill.c) --------------------------------------------------------------------- */
#define RS__CHUNK_MAX 65536u   /* most points in one spill chunk */

typedef struct rs__spill rs__spill;

/* One compressed chunk of points in a spill file. */
typedef struct rs__chunk {
    uint64_t offset;       /* byte offset in the file */
    uint32_t bytes;        /* compressed size */
    uint32_t count;        /* points */
} rs__chunk;

/* Per-thread compression state and buffers; zero-initialise, free with rs__coder_free. */
typedef struct rs__coder {
    void *cctx, *dctx;     /* ZSTD_CCtx *, ZSTD_DCtx * (created on first use) */
    unsigned char *raw, *packed;
    size_t raw_cap, packed_cap;
} rs__coder;
void rs__coder_free(rs__coder *c);
/* Bytes a coder holds after coding chunks of up to RS__CHUNK_MAX points (for the budget); the same
 * with attribute rows of attr_stride bytes. */
uint64_t rs__coder_bytes(int with_normals);
uint64_t rs__coder_bytes_attrs(int with_normals, size_t attr_stride);

/* Create the spill file in dir with no name on disk (O_TMPFILE, or dir/name-XXXXXX unlinked at once),
 * so nothing is left whatever happens to the process; the data lives until rs__spill_close; dir/name
 * names it in messages. level is the zstd level (negative = fast modes).
 * loop is handed to libuv's synchronous file calls. Message in err on failure. */
int rs__spill_open(rs__spill **out, void *loop, const char *dir, const char *name, int level,
                   int with_normals, char *err, size_t err_size);
/* The same on the named file path, which stays (a distributed run's tile file in its work directory,
 * stream_dist.c): created (truncated) by rs__spill_create_file; opened read-write by
 * rs__spill_open_file, appends going after its current end. Message in err on failure. */
int rs__spill_create_file(rs__spill **out, void *loop, const char *path, int level, int with_normals, char *err,
                          size_t err_size);
int rs__spill_open_file(rs__spill **out, void *loop, const char *path, int level, int with_normals, char *err,
                        size_t err_size);
/* One spill over the n existing files paths[0..n) (a parallel partition's per-rank tile files, in rank
 * order) of sizes[0..n) bytes as written: file i's byte 0 is at the sum of the sizes before it, so
 * the chunks of file i are read at their offset in it plus that base (a file cut short then fails
 * its reads, naming it); appends go to the end of the last file. */
int rs__spill_open_files(rs__spill **out, void *loop, const char *const *paths, const uint64_t *sizes, size_t n,
                         int level, int with_normals, char *err, size_t err_size);
/* fsync the file (before it is renamed into place). 0 or RS_EIO (message: rs__spill_error). */
int rs__spill_sync(rs__spill *s);
/* Close (frees the disk space); accepts NULL. */
void rs__spill_close(rs__spill *s);
/* 1 if the chunks carry normals. */
int rs__spill_has_normals(const rs__spill *s);
/* Give every chunk written from now an attribute row of attr_stride bytes a point (0: none; the
 * default), after the coordinates and normals as attr_stride byte planes; set before the first write. */
void rs__spill_set_attrs(rs__spill *s, size_t attr_stride);
/* Bytes written so far. */
uint64_t rs__spill_size(const rs__spill *s);
/* The message of the first failed read or write: the file's path, the transfer and the system's
 * reason ("DIR/spool.zst (temporary, unlinked): write of N bytes at byte M: no space left on device");
 * a generic one naming the path if none failed. Owned by s; call once the transfers have ended. */
const char *rs__spill_error(rs__spill *s);
/* Compress count (1..RS__CHUNK_MAX) points and append them at a reserved offset; *out describes the
 * chunk. nrm is ignored (may be NULL) if the spill has no normals. Thread-safe with one coder each. */
int rs__spill_write(rs__spill *s, rs__coder *c, const double *xyz, const float *nrm, size_t count,
                    rs__chunk *out);
/* Read chunk ch back into xyz (3 * ch->count) and nrm (3 * ch->count, or NULL to skip them; zeros if
 * the spill has none). Thread-safe with one coder each. */
int rs__spill_read(rs__spill *s, rs__coder *c, const rs__chunk *ch, double *xyz, float *nrm);
/* The same with the points' attribute rows (count rows; required if the spill has attributes). */
int rs__spill_write_attrs(rs__spill *s, rs__coder *c, const double *xyz, const float *nrm, const void *attr,
                          size_t count, rs__chunk *out);
/* rs__spill_read and the attribute rows into attr (ch->count rows; NULL to skip them). */
int rs__spill_read_attrs(rs__spill *s, rs__coder *c, const rs__chunk *ch, double *xyz, float *nrm, void *attr);
/* Compress size (1..UINT32_MAX) bytes of data, unshuffled, and append them like rs__spill_write; the
 * chunk's count is the size in bytes. Thread-safe with one coder each. */
int rs__spill_put(rs__spill *s, rs__coder *c, const void *data, size_t size, rs__chunk *out);
/* Read a chunk of rs__spill_put back into data (ch->count bytes). */
int rs__spill_get(rs__spill *s, rs__coder *c, const rs__chunk *ch, void *data);

/* ---- geometry, sample and tile grid (grid.c) --------------------------------------------------- */
typedef struct rs__box {
    double lo[3], hi[3];
} rs__box;

/* Euclidean distance from p to the box (0 inside). */
double rs__box_dist(const rs__box *b, const double p[3]);
/* Distance between two boxes (0 if they touch or overlap). */
double rs__box_gap(const rs__box *a, const rs__box *b);
/* Grow b to hold the n points xyz. */
void rs__box_add(rs__box *b, const double *xyz, size_t n);
/* An empty box (lo = +inf, hi = -inf). */
rs__box rs__box_empty(void);

/* A deterministic sample of a stream of points: point i is kept if the low `level` bits of a hash of
 * i are zero; level rises (halving the sample) whenever it would exceed cap points. */
typedef struct rs__sample {
    double *xyz;           /* 3 * count */
    uint32_t *hash;
    size_t count, cap;
    unsigned level;
    uint64_t seen;         /* points offered */
} rs__sample;
int rs__sample_init(rs__sample *s, size_t cap);
void rs__sample_free(rs__sample *s);
/* Offer the next n points of the stream. */
void rs__sample_add(rs__sample *s, const double *xyz, size_t n);

/* A kd-partition of the bounding box into tiles (leaves), built from a sample. */
typedef struct rs__gnode {
    rs__box box;
    double split;          /* left: p[axis] < split */
    int32_t child;         /* left child (right = child + 1), or -1 for a leaf */
    int32_t tile;          /* leaf: tile index, in depth-first order (rs__grid_build) */
    uint8_t axis;
} rs__gnode;

typedef struct rs__grid {
    rs__gnode *nodes;
    size_t node_count, node_cap;
    uint32_t *tile_node;   /* tile -> node index */
    size_t tile_count, tile_cap;
    rs__box bbox;
    double origin[3];      /* rs__grid_origin of bbox: the grid's and the border refits' arithmetic is relative to it */
} rs__grid;

/* The origin of a box's arithmetic (as pipeline.c's tile origin): per axis the box centre rounded to a
 * multiple of u, the power of two in (2s, 4s] for the box's largest side s, and 0 where that multiple
 * is -u, 0 or u. A point p of the box (or within u/4 of it) gives p - o exactly (Sterbenz), and a box
 * moved by a multiple of u moves o alone, so what is computed on p - o does not depend on where the
 * cloud lies. */
void rs__grid_origin(const rs__box *b, double o[3]);

/* Split bbox at the sample mean along the axis of largest sample spread of each node until a node's estimated count
 * (sample points * scale) is at most tile_points, or its sample points cannot be separated. The sample
 * is reordered. Tiles are numbered depth-first: on the path to the point first (if not NULL) the
 * child holding it first, so its tile is tile 0; a child numbered after its sibling starts at their
 * shared plane, so every tile touches one numbered before it (NULL: plain left-first). 0 or
 * RS_ENOMEM. */
int rs__grid_build(rs__grid *g, const rs__box *bbox, double *sample_xyz, size_t n, double scale,
                   double tile_points, const double first[3]);
void rs__grid_free(rs__grid *g);
/* Tile holding p (points outside the bbox go to the nearest leaf along the descent). */
uint32_t rs__grid_locate(const rs__grid *g, const double p[3]);
/* Tiles other than `self` whose box lies within dist of box b, ascending, into *out (malloc'd,
 * *out_count entries; caller frees). 0 or RS_ENOMEM. */
int rs__grid_near(const rs__grid *g, const rs__box *b, double dist, uint32_t self, uint32_t **out,
                  size_t *out_count);
/* Box of a tile. */
const rs__box *rs__grid_box(const rs__grid *g, uint32_t tile);

/* A coarse grid over a box holding the largest kNN radius seen in each cell (0 = none): the local
 * point spacing around a tile. Points outside the box use the cell they clamp to. */
typedef struct rs__rmap {
    rs__box box;
    double cell;
    int dim[3];
    size_t cells;
    float *r;
} rs__rmap;
/* At most max_cells cells along the longest side of box. 0 or RS_ENOMEM. */
int rs__rmap_init(rs__rmap *m, const rs__box *box, int max_cells);
void rs__rmap_free(rs__rmap *m);
void rs__rmap_add(rs__rmap *m, const double p[3], float r);
/* Radius of the cell of p (0 if none was added there, or m is empty). */
double rs__rmap_get(const rs__rmap *m, const double p[3]);
/* Largest radius of the map. */
double rs__rmap_max(const rs__rmap *m);
/* Largest radius of the cells that a point of region may take (clamped into the map's box, as
 * rs__rmap_get does), with one cell of slack each side for the rounding of the region's bounds;
 * *empty = 1 if one of those cells is 0 (or the map is empty). */
double rs__rmap_region_max(const rs__rmap *m, const rs__box *region, int *empty);

/* Distance from p to the nearest face of box b that another tile lies behind (faces on the bounding
 * box bbox have no neighbour). */
double rs__inner_face_dist(const rs__box *b, const rs__box *bbox, const double p[3]);
/* qsort comparison of floats, ascending (for percentiles of radii). */
int rs__cmp_float(const void *a, const void *b);

/* Halo width for a kNN radius r: covers the kNN of core points (r), the normals of their neighbours
 * (2 r) and the splat fit radius of a cluster of max_cluster points (derivation in grid.c). */
double rs__halo_width(double r, const rs_params *p);

/* ---- diagnostics of a run (stream*.c), for tests ------------------------------------------------ */
typedef struct rs__stream_diag {
    uint64_t tiles;            /* tiles of the grid */
    uint64_t max_tile_points;  /* most core points in a tile */
    uint64_t max_tile_total;   /* most core + halo points in a tile */
    uint64_t halo_points;      /* halo points summed over tiles */
    uint64_t border_clusters;  /* clusters that touched a neighbouring tile */
    uint64_t merged_clusters;  /* splats fitted across a tile border */
    uint64_t reach_violations; /* clusters whose fit ball left the halo */
    uint64_t halo_narrowed;    /* halos read again narrower to stay within the budget */
    uint64_t max_band_points;  /* most border-band points held in memory at once (the open front) */
    uint64_t parked_bands;     /* bands written to the tile file to wait for far commits */
    uint64_t parked_clusters;  /* pending clusters written there likewise */
    uint64_t tile_points;      /* target core points per tile */
    double halo_width_max;     /* largest halo width used */
    uint64_t spill_bytes;      /* compressed bytes of the tile spill */
    rs__box bbox;              /* of the input */
    rs__box *boxes;            /* tiles' boxes (malloc'd, the caller frees) */
} rs__stream_diag;

/* rs_stream_run with diagnostics (diag may be NULL). */
int rs__stream_run_diag(rs_ctx *ctx, const char *in_path, const char *out_path,
                        const rs_stream_opts *opts, rs_stream_stats *stats, rs__stream_diag *diag);

#endif /* RS_STREAM_H */
