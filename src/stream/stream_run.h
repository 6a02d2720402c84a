/* stream_run.h - one streaming run: the state of each stage, owned by the file of that stage (struct,
 * init and free together), and the run that holds them with what every stage reads. Stages:
 * stream.c (budget, scheduler, setup), stream_part.c (partition passes), stream_tile.c (one tile on a
 * worker), stream_commit.c (border merge and output, on the loop thread), stream_park.c (bands and
 * clusters waiting in the tile file). Internal. libuv's types stay in the files that use libuv. */
#ifndef RS_STREAM_RUN_H
#define RS_STREAM_RUN_H

#include "stream/stream.h"

struct uv_loop_s;

#define RS__HALO_FACTOR 1.2        /* planned core + halo points per core point (budget, halo cap) */

typedef struct rs__run rs__run;

/* ---- partition state (stream_part.c) ----------------------------------------------------------- */
typedef struct rs__pstream {   /* one stream of chunks in a spill file */
    rs__chunk *chunks;
    size_t chunk_count, chunk_cap;
    uint64_t points;
    double *xyz;               /* fill buffer during the passes */
    float *nrm;
    unsigned char *attr;       /* its attribute rows (rs__part.attr), or NULL */
    size_t fill;
} rs__pstream;

typedef struct rs__part_work rs__part_work;   /* the passes' own buffers and jobs */

typedef struct rs__part {      /* what the partition passes leave for the tiles */
    int with_normals;          /* the input has normals */
    rs_attr_schema attr;       /* the attributes carried per point and splat (stride 0: none); every
                                  spill chunk and band holds a row of attr.stride bytes a point */
    uint64_t points;           /* points read */
    rs__box bbox;              /* of the input */
    rs__grid grid;             /* the tiles */
    rs__rmap *smaps;           /* per tile: kNN radii estimated from the sample */
    double *tile_mass;         /* per tile: its weight mass estimated from the sample (size control) */
    double weight_floor;       /* the sample's curvedness floor, shared by the tiles (size control) */
    double shell_width;        /* points this near an inner face are in their tile's shell stream */
    rs__spill *tiles_spill;    /* the tile streams' file; parking appends to it */
    rs__pstream *streams;      /* 2 per tile: interior, shell */
    uint64_t *file_sizes;      /* a parallel partition's tile files (one a rank): their sizes, or NULL */
    size_t file_count;
    rs__part_work *work;       /* NULL after rs__part_free */
} rs__part;
int rs__part_init(rs__part *p);
void rs__part_free(rs__part *p);
/* Bytes the partition passes hold at their smallest (for the budget), with attribute rows of
 * attr_stride bytes. */
uint64_t rs__part_bytes(size_t attr_stride);
/* Pass 1: read the input once into the spool, gathering the bounding box and the sample. */
int rs__part_spool(rs__run *R, const char *in_path);
/* Pass 2: cut the box into tiles from the sample, then re-read the spool into the tile streams. */
int rs__part_bin(rs__run *R);
/* Pass 2 in two steps: cut the box into tiles from the sample (the radii and weights too, then the
 * sample is freed); re-read the spool into the tile streams. */
int rs__part_plan(rs__run *R);
int rs__part_bin_spool(rs__run *R);

/* ---- the parallel partition's pieces (stream_dist.c): every rank spools a byte range of the file
 * (pass 1 on a range); the ranks' counts, boxes, seeds and samples merge into the whole input's, from
 * which every rank makes the same grid (rs__part_plan) and bins its own spool (rs__part_bin_spool). */
#define RS__LEVELS 33          /* sample levels 0..32 (grid.c's rs__sample) */
typedef struct rs__spool_range {
    uint64_t begin, end;       /* bytes of the file (rs__reader_range) */
    uint64_t first;            /* out: the input's index of the range's first point, or UINT64_MAX */
} rs__spool_range;
/* 1 if in_path can be read in ranges (rs__reader_range), 0 if not, <0 (a failure of the run). */
int rs__part_can_range(rs__run *R, const char *in_path);
/* Pass 1 on the range g (NULL: the whole input, rs__part_spool): the sample only if g->first is known. */
int rs__part_spool_range(rs__run *R, const char *in_path, rs__spool_range *g);
/* The sample of the spool read back, its points numbered from first (a text range's, once known). */
int rs__part_sample_spool(rs__run *R, uint64_t first);
/* counts[l]: points of this range's sample at level l (more than the cap where the range's own
 * sample rose past l). Summed over the ranges, rs__part_level_of gives the whole input's level. */
void rs__part_levels(const rs__run *R, uint64_t counts[RS__LEVELS]);
unsigned rs__part_level_of(const uint64_t sums[RS__LEVELS]);
/* The sample's points at level (in input order) into xyz (NULL: count only); their count. */
size_t rs__part_sample_at(const rs__run *R, unsigned level, double *xyz);
typedef struct rs__part_whole {   /* the whole input's, merged from the ranges (borrowed) */
    uint64_t points;
    rs__box bbox;
    double seed[3];
    const double *sample_xyz;
    size_t sample_count;
    unsigned level;
} rs__part_whole;
/* Make the run's partition state the whole input's before rs__part_plan. */
int rs__part_set_whole(rs__run *R, const rs__part_whole *w);
/* This range's seed (its first point of largest x; valid if it has points). */
void rs__part_seed(const rs__run *R, double seed[3]);

/* ---- tile state and results (stream_tile.c) ---------------------------------------------------- */
typedef struct rs__pbuf {      /* growable points */
    double *xyz;
    float *nrm;
    size_t n, cap;
} rs__pbuf;
/* Room for need points in b (normals too if with_normals). */
int rs__pbuf_reserve(rs__pbuf *b, size_t need, int with_normals);
void rs__pbuf_free(rs__pbuf *b);

typedef struct rs__bclus {     /* a cluster at an open tile border */
    uint32_t n;                /* members */
    uint32_t *tile, *bidx;     /* member i: point bidx[i] of the band of tile[i] */
    double *mpos;              /* 3n mode positions */
    float *mnrm;               /* 3n mode normals */
    uint32_t *touch, touch_n;  /* uncommitted tiles it touches, ascending */
    rs_splat tentative;        /* fitted in the tile with its halo; valid if has_tentative */
    int has_tentative;
    uint64_t seq;              /* order of entry into the pending list */
} rs__bclus;
/* One block (mpos first) for the arrays of a border cluster of n members touching touch_n tiles. */
int rs__bclus_alloc(rs__bclus *c, uint32_t n, uint32_t touch_n);
/* Bytes of that block. */
size_t rs__bclus_block_bytes(const rs__bclus *c);
void rs__bclus_free(rs__bclus *c);

typedef struct rs__band {      /* a tile's core points near neighbours and border cluster members */
    double *xyz;               /* 3n */
    float *nrm, *h, *rk;       /* 3n normals, n bandwidths, n kNN radii */
    float *w;                  /* n weights of the size control's split (1 under the paper's rule) */
    unsigned char *attr;       /* n attribute rows (rs__part.attr), or NULL without attributes */
    size_t n;                  /* kept while the arrays are parked */
    rs__kdtree *kd;            /* built on demand */
} rs__band;
/* Arrays for n points (b->n = n), with attribute rows of attr_stride bytes if not 0. 0 or RS_ENOMEM
 * (then rs__band_free frees what was made). */
int rs__band_alloc(rs__band *b, size_t n, size_t attr_stride);
/* Free the arrays and the kd-tree; n = 0. */
void rs__band_free(rs__band *b);

typedef struct rs__tile_result {   /* a tile's result, from its job to its commit (band: longer) */
    int done, status;
    rs_splat *splats;          /* clusters touching no neighbour, final */
    size_t splat_count;
    unsigned char *splat_attr; /* their attribute rows (splat_count rows of rs__part.attr), or NULL; a
                                  border cluster's row is made at its commit from the band rows of its
                                  members (tile[a], bidx[a]), so rs__bclus carries none */
    rs__bclus *border;
    size_t border_count;
    rs__band band;
    uint32_t *adj;             /* tiles within the band width, ascending */
    size_t adj_count;
    rs_stage_times times;
    uint64_t core, halo, reach_violations;
    double halo_width;
} rs__tile_result;
void rs__tile_result_free(rs__tile_result *r);

typedef struct rs__tile_worker {   /* what one tile job keeps between tiles */
    rs_ctx wctx;               /* the run's context with the tile's thread count, pool and arena */
    rs__arena *arena;          /* the tile's scratch, reset at the start of each tile */
    rs__coder coder;
    double *tmp_xyz;           /* a chunk read back */
    float *tmp_nrm;
    uint64_t narrowed;         /* halos read again narrower */
} rs__tile_worker;

typedef struct rs__tiles {
    rs__tile_result *res;      /* per tile */
    uint64_t *quota;           /* per tile: its share of a size target (NULL: none) */
    size_t tile_count;
    rs__tile_worker *workers;
    unsigned worker_count;
} rs__tiles;
/* Results for `tiles` tiles, and `workers` workers with copies of ctx that run a tile on `threads`
 * threads and stop once *cancel is set (cancel may be NULL), each with an arena reserving tile_bytes
 * of address space for a tile's scratch. 0 or RS_ENOMEM. */
int rs__tiles_init(rs__tiles *T, size_t tiles, unsigned workers, const rs_ctx *ctx, unsigned threads,
                   volatile const int *cancel, size_t tile_bytes);
void rs__tiles_free(rs__tiles *T);
/* Load and resample tile t on worker w (a worker thread; distinct t and w run concurrently) into
 * R->tiles.res[t]: final splats, band and border clusters; its status in res[t].status, the
 * message of a failure in w->wctx.error. */
void rs__tile_run(rs__run *R, rs__tile_worker *w, uint32_t t);

/* ---- parking state (stream_park.c) ------------------------------------------------------------- */
typedef struct rs__park_tile {
    rs__chunk band;            /* the band's copy in the tile file, valid if stored */
    int parked, stored;        /* parked: band arrays freed, n kept; stored: the copy is written */
    size_t near_stamp;         /* commit after which a near pending cluster holds members here */
    rs__chunk *parcels;        /* parked pending clusters whose first touched tile is this one */
    size_t parcel_count, parcel_cap;
} rs__park_tile;

typedef struct rs__park {
    rs__park_tile *tiles;      /* per tile */
    size_t tile_count;
    rs__coder coder;           /* the loop thread's */
    unsigned char *buf;
    size_t cap;
} rs__park;
int rs__park_init(rs__park *P, size_t tiles);
void rs__park_free(rs__park *P);
/* Bring the band of tile x back into memory if it is parked. */
int rs__park_band_load(rs__run *R, uint32_t x);
/* Bring back the clusters parked for tile t, into the pending list in seq order. */
int rs__park_parcels_load(rs__run *R, uint32_t t);
/* After a commit: park the bands and pending clusters that no commit within PARK_AHEAD needs. */
int rs__park_far(rs__run *R);
/* Tile x's band is freed for good: forget its parked copy. */
void rs__park_forget_band(rs__park *P, uint32_t x);

/* ---- commit state (stream_commit.c) ------------------------------------------------------------ */
typedef struct rs__commit {
    size_t next;               /* the next tile to commit */
    size_t band_lo;            /* tiles below hold no band */
    rs__bclus *pending;        /* open border clusters, in entry (seq) order */
    size_t pending_count, pending_cap;
    uint64_t next_seq;
    uint32_t *refs;            /* per tile: members of pending clusters in its band */
    rs__hits hits;
} rs__commit;
int rs__commit_init(rs__commit *C, size_t tiles);
void rs__commit_free(rs__commit *C);
/* Commit tile t (the next in order): merge its border clusters with the committed neighbours', write
 * the splats no open border holds, park what waits for far commits. */
int rs__commit_tile(rs__run *R, uint32_t t);

/* ---- the run (stream.c) ------------------------------------------------------------------------ */
struct rs__run {
    rs_ctx *ctx;
    rs_stream_opts o;
    rs_stream_stats st;
    rs__stream_diag dg;
    struct uv_loop_s *loop;    /* stream.c's event loop (spill files' libuv calls) */
    rs__pool *pool;            /* the run's workers (stream/pool.h), started once */
    int status;                /* first error, sticky */
    char message[600];         /* its message (ctx's may be overwritten by later failures) */
    char tmp_dir[4096];        /* where the spill files go (nameless: rs__tmp_anon) */
    rs_writer *w;              /* the output */
    unsigned threads;          /* tiles in memory at once */
    double tile_points;        /* target core points per tile */
    double kd_keep_points;     /* band kd-trees kept from commit to commit: at most this many points
                                  (half the budget a tile size below the budget's leaves unused) */
    double diagonal;           /* of the input's bounding box (after the partition) */
    const char *tiles_path;    /* NULL: the tile file is nameless in tmp_dir; else created at this path
                                  (a distributed run's work directory, stream_dist.c) */
    rs__part part;
    rs__tiles tiles;
    rs__commit commit;
    rs__park park;
};
/* With the input's attributes known (R->part.attr, after pass 1 or a partition record), derive the
 * tile size from the budget again with their rows counted (stream.c); a failure is the run's. */
int rs__run_plan_attrs(rs__run *R);
/* Record the first failure of the run with its message; returns status. */
int rs__run_fail(rs__run *R, int status, const char *msg);
/* 1 (and the run failed with RS_EINTERRUPTED) once the caller's cancel flag is set. */
int rs__run_cancelled(rs__run *R);
/* On the loop thread: wait for a finished task (whose done callback then runs) or the cancel timer. */
void rs__run_wait(rs__run *R);
/* Report progress at most every PROGRESS_SECONDS of stream.c (always if force). */
void rs__run_progress(rs__run *R, int force);
/* A run of ctx with opts (NULL: the defaults; copied, the pointers in it borrowed): the budget's plan,
 * the event loop, the workers and the partition state. *out is set whenever it could be allocated,
 * also on failure (then R->status and R->message say why); free it with rs__run_free. */
int rs__run_create(rs__run **out, rs_ctx *ctx, const rs_stream_opts *opts);
/* Free every stage's state and the run; accepts NULL. The output, if still open, is dropped. */
void rs__run_free(rs__run *R);
/* After the partition: the tile phase's state (results, R->threads workers with the tile parameters
 * and the sample's curvedness floor, quotas, commit and parking state). 0 or a failure of the run. */
int rs__run_tiles_init(rs__run *R);
/* Fold the statistics of a tile's result into the run's. */
void rs__run_fold(rs__run *R, const rs__tile_result *r);

/* ---- a distributed run's records as bytes (stream_wire.c) -------------------------------------- */
typedef struct rs__wire {      /* a record being encoded: bytes, growing */
    unsigned char *p;
    size_t n, cap;
    int status;                /* RS_ENOMEM once a growth failed */
} rs__wire;
void rs__wire_free(rs__wire *w);

typedef struct rs__wire_info { /* what the partition's record holds besides rs__part */
    uint64_t run_id;           /* the partition's identity, repeated in every tile result */
    double tile_points;        /* of the run that partitioned */
    double partition_seconds;
    uint64_t warnings;         /* the reader's */
    int32_t input_normals;
    char input_format[28];     /* rs_reader_format's name */
} rs__wire_info;

/* Append the partition's metadata (R->part but the spill files and the passes' buffers) and info. */
int rs__wire_put_part(rs__wire *w, const rs__run *R, const rs__wire_info *info);
/* Decode a record of rs__wire_put_part into R->part (freshly initialised) and info. RS_EFORMAT if it
 * is damaged or from another build; R->part is freed by rs__part_free either way. */
int rs__wire_get_part(rs__run *R, rs__wire_info *info, const void *data, size_t size);
/* A rank's piece of a parallel partition: its tile file's size and its chunks of every stream (p's,
 * the grid made). */
int rs__wire_put_piece(rs__wire *w, const rs__part *p, uint64_t file_size);
/* Make p's streams those of the n pieces in rank order: every stream's chunks of piece 0, then of
 * piece 1 (offsets moved past piece 0's file), and so on: the points of a tile in input order.
 * RS_EFORMAT if a piece is damaged or of another grid. */
int rs__wire_merge_pieces(rs__part *p, const void *const *data, const size_t *sizes, size_t n);
/* Append tile `tile`'s result (every field of rs__tile_result but done, status and the band's
 * kd-tree, the splats' and band's attribute rows of attr_stride bytes included) for the partition
 * run_id. */
int rs__wire_put_tile(rs__wire *w, const rs__tile_result *res, uint32_t tile, uint64_t run_id, size_t attr_stride);
/* Decode a record of rs__wire_put_tile into res (done = 1), checking that it is tile `tile` of
 * partition run_id and names tiles below `tiles` only; on failure res is left empty. */
int rs__wire_get_tile(rs__tile_result *res, const void *data, size_t size, uint32_t tile, uint64_t run_id,
                      size_t tiles, size_t attr_stride);

#endif
