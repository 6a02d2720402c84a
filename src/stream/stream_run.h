/* stream_run.h - the state of one streaming run, shared by the stages of the out-of-core engine:
 * stream.c (budget, scheduler, setup), stream_part.c (partition pass), stream_tile.c (one tile on a
 * worker), stream_commit.c (border merge, output and parking, on the loop thread). Internal. */
#ifndef RS_STREAM_RUN_H
#define RS_STREAM_RUN_H

#include <uv.h>

#include "stream/stream.h"

#define READ_BATCH ((size_t)1 << 16)
#define FLUSH_SLOTS 4              /* compress jobs in flight in the partition pass */
#define BIN_SLOTS 2                /* spool chunks read back and located at once */
#define HALO_FACTOR 1.2            /* planned core + halo points per core point */

/* ---- run state ---------------------------------------------------------------------------------- */
typedef struct pstream {       /* one stream of chunks in a spill file */
    rs__chunk *chunks;
    size_t chunk_count, chunk_cap;
    uint64_t points;
    double *xyz;               /* fill buffer, cap points */
    float *nrm;
    size_t fill;
} pstream;

typedef struct run run;

typedef struct fslot {         /* a compress-and-write job of the partition pass */
    uv_work_t req;
    run *R;
    rs__spill *spill;
    rs__coder coder;
    double *xyz;
    float *nrm;
    size_t count;
    pstream *dest;
    size_t chunk_index;
    rs__chunk chunk;
    int status, busy;
} fslot;

typedef struct bclus {         /* a cluster at an open tile border */
    uint32_t n;                /* members */
    uint32_t *tile, *bidx;     /* member i: point bidx[i] of the band of tile[i] */
    double *mpos;              /* 3n mode positions */
    float *mnrm;               /* 3n mode normals */
    uint32_t *touch, touch_n;  /* uncommitted tiles it touches, ascending */
    rs_splat tentative;        /* fitted in the tile with its halo; valid if has_tentative */
    int has_tentative;
    uint64_t seq;              /* order of entry into the pending list */
} bclus;

typedef struct tres {          /* a tile's result, kept from its job to its commit (band: longer) */
    int done, status;
    rs_splat *splats;          /* clusters touching no neighbour, final */
    size_t splat_count;
    bclus *border;
    size_t border_count;
    double *bxyz;              /* band: core points near neighbours and border cluster members */
    float *bnrm, *bh, *brk;    /* normals, bandwidths, kNN radii */
    size_t bn;
    rs__kdtree *bkd;
    rs__chunk bpark;           /* the band's copy in the tile file, valid if bstored */
    int bparked, bstored;      /* parked: arrays NULL, bn kept; stored: bpark holds the band */
    size_t near_stamp;         /* commit after which a near pending cluster holds members here */
    rs__chunk *parcels;        /* parked pending clusters whose first touched tile is this one */
    size_t parcel_count, parcel_cap;
    uint32_t *adj;             /* tiles within the band width, ascending */
    size_t adj_count;
    uint32_t refs;             /* members of pending clusters in this band */
    rs_stage_times times;
    uint64_t core, halo, reach_violations;
    double halo_width;
} tres;

typedef struct tjob {          /* a tile job on the thread pool */
    uv_work_t req;
    run *R;
    uint32_t tile;
    rs_ctx wctx;
    rs__coder coder;
    double *tmp_xyz;
    float *tmp_nrm;
    uint64_t narrowed;         /* halos read again narrower */
    int busy;
} tjob;

struct run {
    rs_ctx *ctx;
    rs_stream_opts o;
    rs_stream_stats st;
    rs__stream_diag dg;
    uv_loop_t loop;
    uv_timer_t timer;
    int loop_ok, timer_ok;
    int status;                /* first error, sticky */
    char tmp_dir[4096];
    int tmp_ok;
    rs_writer *w;
    int with_normals;
    unsigned threads, tile_threads;
    double tile_points, shell_width, last_progress;
    double seed[3];            /* the first point of largest x: its tile is tile 0, which orients all */
    uint64_t points;
    rs__box bbox;
    rs__sample sample;
    rs__spill *spool, *tiles_spill;
    pstream spool_stream;
    pstream *streams;          /* 2 per tile: interior, shell */
    size_t stream_cap;         /* points per fill buffer */
    fslot slots[FLUSH_SLOTS];
    unsigned slots_busy;
    rs__grid grid;
    rs__rmap *smaps;           /* per tile: kNN radii estimated from the sample */
    tres *res;
    tjob *jobs;
    unsigned jobs_busy;
    size_t next_sched, next_commit;
    size_t band_lo;            /* tiles below hold no band */
    bclus *pending;
    size_t pending_count, pending_cap;
    rs__hits hits;
    uint64_t next_seq;         /* of the pending clusters */
    rs__coder bcoder;          /* the loop thread's, for parked bands and clusters */
    unsigned char *park_buf;
    size_t park_cap;
};


typedef struct pbuf {          /* growable points */
    double *xyz;
    float *nrm;
    size_t n, cap;
} pbuf;

/* ---- stream.c ---------------------------------------------------------------------------------- */
/* Record the first failure of the run with its message; returns status. */
int rs__run_fail(run *R, int status, const char *msg);
/* 1 (and the run failed with RS_EINTERRUPTED) once the caller's cancel flag is set. */
int rs__run_cancelled(run *R);
/* Report progress at most every PROGRESS_SECONDS of stream.c (always if force). */
void rs__run_progress(run *R, int force);
/* Diagonal of the input's bounding box (known after the partition pass). */
double rs__run_diagonal(const run *R);
/* ---- stream_part.c: the partition pass --------------------------------------------------------- */
/* Pass 1: read the input once into the spool, gathering the bounding box and the sample. */
int rs__spool_input(run *R, const char *in_path);
/* Pass 2: cut the box into tiles from the sample, then re-read the spool into the tile streams. */
int rs__bin_points(run *R);
/* Distance from p to the nearest face of box b that another tile lies behind. */
double rs__inner_face_dist(const rs__box *b, const rs__box *bbox, const double p[3]);
/* qsort comparison of floats, ascending. */
int rs__cmp_float(const void *a, const void *b);
void rs__pstream_free(pstream *st);
void rs__free_slot_buffers(run *R);

/* ---- stream_tile.c: one tile on a worker thread ------------------------------------------------ */
/* Room for need points in b (normals too if with_normals). */
int rs__pbuf_reserve(pbuf *b, size_t need, int with_normals);
void rs__pbuf_free(pbuf *b);
/* One block for the arrays of a border cluster of n members touching touch_n tiles. */
int rs__bclus_alloc(bclus *c, uint32_t n, uint32_t touch_n);
void rs__bclus_free(bclus *c);
/* Free a tile result's band (and its kd-tree); all of the result. */
void rs__tres_free_band(tres *r);
void rs__tres_free(tres *r);
/* The uv work callback of a tile job: load, core, split into final splats, band and border clusters. */
void rs__tile_work(uv_work_t *req);

/* ---- stream_commit.c: border merge and output in tile order ------------------------------------ */
/* Commit tile t (the next in order): merge its border clusters with the committed neighbours', write
 * the splats no open border holds, park what waits for far commits. */
int rs__commit_tile(run *R, uint32_t t);

#endif
