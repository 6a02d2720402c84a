/* pipeline.h - one tile through every stage (pipeline.c): the only place that chains the core stages.
 * rs_resample (resample.c) and the streaming engine's tile (stream/stream_tile.c) both call
 * rs__tile_resample. */
#ifndef RS_PIPELINE_H
#define RS_PIPELINE_H

#include "core/core.h"

/* ---- one tile through every stage (pipeline.c) ------------------------------------------------- */
typedef struct rs__analysis {
    size_t n, core, k;
    rs__kdtree *kd;
    float *nrm;          /* 3n: input normals, or oriented PCA normals (zero where inactive) */
    uint32_t *nbr;       /* n*k: kNN; the adaptive neighbourhood first (core points); inactive
                          * points: the point's own index */
    uint8_t *nbr_count;  /* core: adaptive neighbourhood sizes */
    float *h;            /* n: adaptive bandwidth (core), kNN radius (active halo), 0 (inactive) */
    uint8_t *active;     /* n: 1 if the point has a kNN row and a normal: core points and the halo
                          * points of some core point's row (with the rest of their kd leaves) */
    double *mode_pos;    /* 3*core */
    float *mode_nrm;     /* 3*core */
    float *curv;         /* core: noise-discounted curvedness (weight.c), size-controlled runs only */
    float *radius;       /* core: kNN radius of the weights, size-controlled runs only (else NULL) */
    float *noise;        /* core: residual variance of the curvedness fits (median), likewise */
    uint64_t iterations; /* mean-shift iterations summed */
    rs__arena *arena;    /* of the arrays above and the kd-tree (the ctx's; NULL: the heap) */
} rs__analysis;
/* Stages 1-2 for a tile: kNN, normals, adaptive neighbourhoods, mean-shift modes of the core points;
 * under rs__size_controlled, the weights' curvedness and radius of the core points from the full kNN
 * rows (its seconds go to times->clustering, the rest to differential and iteration). */
int rs__analyze(rs_ctx *ctx, const rs_tile *tile, rs__analysis *out, rs_stage_times *times);
void rs__analysis_free(rs__analysis *a);

/* The hierarchical splitting (rs__cluster) of the modes pos/nrm of the set order[0..n) with p's
 * criteria: the one place that calls it, for the core of a tile and for the streaming engine's
 * re-split of the clusters at a tile border, so both split alike. order is permuted, *out_starts
 * (malloc'd) holds *out_count + 1 offsets. qin: the size control's inputs and, for either rule, the
 * cancel flag and the class keys (qin may be NULL under the paper's rule). */
int rs__split_modes(uint32_t *order, size_t n, const double *pos, const float *nrm, const rs_params *p,
                    size_t quota, const rs__quota_in *qin, uint32_t **out_starts, size_t *out_count);

/* A tile after every stage; all arrays owned by it until rs__tile_out_free. */
typedef struct rs__tile_out {
    rs_tile tile;        /* the sorted tile: views of xyz and nrm */
    double origin[3];    /* the stages ran on xyz - origin (a.kd holds those); the rest is moved back */
    double *xyz;         /* 3n: the input points, the core and the halo each in Morton order */
    float *nrm;          /* 3n: their input normals, or NULL */
    uint32_t *perm;      /* n: perm[t] = index in the input tile of sorted point t (if keep_perm) */
    uint32_t *cls;       /* core: class key of sorted core point t (opts->classes), or NULL */
    rs__analysis a;      /* of the sorted tile (kd-tree, normals, kNN rows, bandwidths, modes) */
    uint32_t *order;     /* core: the sorted core indices, each cluster contiguous */
    uint32_t *starts;    /* count + 1 offsets into order */
    size_t count;        /* clusters */
    rs_splat *splats;    /* count: the splat of cluster c */
    uint8_t *flags;      /* count: the hook's value for cluster c (0 without a hook) */
    double *w;           /* core: the size control's split weights (opts->keep_weights), or NULL */
    rs__arena *arena;    /* the arrays above but starts come from it (the ctx's; NULL: the heap) */
} rs__tile_out;

/* What the caller of rs__tile_resample adds to the stages: the permutation kept, and hooks (each may
 * be NULL) with their user pointer. */
typedef struct rs__tile_opts {
    int keep_perm;       /* keep t->perm (else it is freed after the sort: NULL) */
    void *user;
    /* The sorted copy is made and the input tile's arrays are read no more: the caller may free
     * them (a tile in memory then holds one copy of its points). Called once, on the calling thread. */
    void (*sorted)(void *user);
    /* The analysis is done (t->a is set), the splitting comes next: for what the per-cluster hook
     * reads. t->xyz and the modes are still relative to t->origin here. 0, or a negative status
     * that fails the tile. */
    int (*analysed)(void *user, const rs__tile_out *t);
    /* Cluster c is fitted: members mem[0..m) (sorted indices), splat s. Runs on the tile's worker
     * threads, concurrently for distinct clusters; the value is kept in t->flags[c]. */
    uint8_t (*fitted)(void *user, const rs__tile_out *t, size_t c, const uint32_t *mem, size_t m,
                      const rs_splat *s);
    /* Each core point's class key in the input tile's order (rs__attr_class_keys), or NULL: the
     * clusters are then class-pure. Borrowed for the call. */
    const uint32_t *classes;
    int keep_weights;    /* keep t->w (the size control's split weights of the core points) */
} rs__tile_opts;

/* One tile through every stage: a copy with its core [0, core_count) and its halo each in Morton
 * order, relative to the tile's origin, the analysis (rs__analyze), the hierarchical splitting of the
 * core modes, and one splat a cluster fitted in parallel over clusters; then the points, modes and
 * splats moved back to the input's coordinates (the hooks called on the way). opts may be NULL; times
 * (may be NULL) gains the stages' seconds. 0, or a negative status with ctx's message set and *out
 * zeroed. */
int rs__tile_resample(rs_ctx *ctx, const rs_tile *in, const rs__tile_opts *opts, rs__tile_out *out,
                      rs_stage_times *times);
void rs__tile_out_free(rs__tile_out *t);

#endif /* RS_PIPELINE_H */
