/* pipeline.h - one tile through every stage (pipeline.c): the only place that chains the core stages. */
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
    uint64_t iterations; /* mean-shift iterations summed */
} rs__analysis;
/* Stages 1-2 for a tile: kNN, normals, adaptive neighbourhoods, mean-shift modes of the core points. */
int rs__analyze(rs_ctx *ctx, const rs_tile *tile, rs__analysis *out, rs_stage_times *times);
void rs__analysis_free(rs__analysis *a);

#endif /* RS_PIPELINE_H */
