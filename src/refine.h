/* refine.h - the clusters and splats of one analysed tile (refine.c): the paper's splitting rule, or
 * the size-controlled one (a quota of clusters by weight mass, then splits until a maximum error). */
#ifndef RS_REFINE_H
#define RS_REFINE_H

#include "pipeline.h"

/* The quota of clusters for a tile of core points under p: target_count if set, else
 * round(target_ratio * core) if set, else 1 (max_error alone); at least 1, at most core. */
size_t rs__tile_quota(const rs_params *p, size_t core);

/* Per core point sampling weight (weight.c: area share x sqrt of the floored curvedness) into
 * out_w[0..a->core) and kNN radius into out_r[0..a->core), from the curvedness and radius rs__analyze
 * kept (a size-controlled run's analysis; else RS_EPARAM), floored by ctx->weight_floor if set. */
int rs__tile_weights(const rs_ctx *ctx, const rs__analysis *a, double *out_w, float *out_r);

/* The streaming engine's per-tile parameters: a target count becomes the ratio target / points (the
 * input's count, known after the partition pass), a relative max_error the absolute bound for the
 * input's bounding-box diagonal. */
void rs__params_for_tiles(rs_params *p, uint64_t points, double diagonal);

/* The clusters alone (as rs__tile_clusters, without the fit and the error refinement). */
int rs__tile_cluster(const rs_ctx *ctx, const rs_tile *tile, const rs__analysis *a, const uint32_t *cls,
                     uint32_t *order, uint32_t **out_starts, size_t *out_count, double **out_w);

/* Cluster the core modes of the analysed tile and fit one splat per cluster, on ctx's threads.
 * order[0..core) holds 0..core-1 on entry and is permuted so each cluster is contiguous; *out_starts
 * (count + 1 offsets) and *out_splats (count) are malloc'd and owned by the caller.
 * Paper mode (rs__size_controlled false): rs__cluster's rule, byte-identical to it. Size-controlled:
 * rs__cluster_quota with rs__tile_quota(p, core) and the weights above; then every cluster whose
 * splat's major semi-axis exceeds 3.9 times the distance from its centre to the 16th nearest tile
 * point (with a target or ratio: at most 1% of the count of them, in cluster order), and, if p->max_error > 0, every cluster with a member farther than the bound (absolute, or
 * times the core points' bounding box diagonal if max_error_relative) from its splat's disc, is split
 * and refitted until none is. cls (NULL: one class): each core point's class key; no cluster holds
 * two classes (the quota's sets start one per class, and the class splits use up quota).
 * Deterministic and independent of the thread count. out_w (NULL: not kept): the split weights of the
 * core points, malloc'd and owned by the caller (NULL under the paper's rule). */
int rs__tile_clusters(const rs_ctx *ctx, const rs_tile *tile, const rs__analysis *a, const uint32_t *cls,
                      uint32_t *order, uint32_t **out_starts, rs_splat **out_splats, size_t *out_count,
                      double **out_w);

#endif /* RS_REFINE_H */
