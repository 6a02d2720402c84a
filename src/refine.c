/* refine.c - clusters and splats of one analysed tile: the paper's splitting rule, or the size-
 * controlled one (issue 10): the core modes are split by weight mass until the tile holds its quota,
 * the clusters are fitted, and, under a maximum error, any cluster with a member farther than the
 * bound from its own splat's disc is split and refitted, round after round. Every per-point and
 * per-cluster result is written in place, so the output does not depend on the thread count. Given
 * class keys, every stage keeps the clusters class-pure (cluster.c, relax.c; a plane cut of a pure
 * cluster is pure). */
#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "refine.h"

#define FIT_GRAIN 256

size_t rs__tile_quota(const rs_params *p, size_t core)
{
    double q = 1;
    if (p->target_count > 0) q = (double)p->target_count;
    else if (p->target_ratio > 0) q = floor(p->target_ratio * (double)core + 0.5);
    if (q > (double)core) q = (double)core;
    return q < 1 ? 1 : (size_t)q;
}

/* The target ratio the weights' noise term assumes: the run's (a streaming tile's params keep it beside
 * the tile's own count), else the target count's share of the tile; 0 without a target. */
static double noise_ratio(const rs_params *p, size_t core)
{
    if (p->target_ratio > 0) return p->target_ratio;
    return p->target_count > 0 ? RS_MIN(1.0, (double)p->target_count / (double)core) : 0;
}

int rs__tile_weights(const rs_ctx *ctx, const rs__analysis *a, double *out_w, float *out_r)
{
    size_t core = a->core;
    if (!core) return 0;
    if (!a->curv || !a->radius) return RS_EPARAM;   /* analysed without the size control */
    memcpy(out_r, a->radius, core * sizeof *out_r);
    /* A streaming run's tiles share the floor estimated from its sample; one tile alone uses its own. */
    double floor_c = ctx->weight_floor > 0 ? ctx->weight_floor : rs__weight_floor(a->curv, a->radius, core);
    rs__weight_finish(out_w, a->curv, a->radius, a->noise, core, floor_c, noise_ratio(&ctx->params, core), a->k);
    return 0;
}

typedef struct fit_job {
    const rs_ctx *ctx;
    const rs__analysis *a;
    const rs_tile *tile;
    const uint32_t *order, *starts;
    const uint32_t *which;   /* clusters to fit (NULL: all, c = index) */
    rs_splat *splats;
    int *status;             /* per chunk */
} fit_job;

static void fit_range(void *user, size_t b, size_t e)
{
    fit_job *j = user;
    rs__hits hits = {0};
    int rc = 0;
    for (size_t t = b; t < e && rc == 0; t++) {
        if ((t - b) % 64 == 0 && rs__cancelled(j->ctx)) rc = RS_EINTERRUPTED;   /* a chunk may be every cluster */
        if (rc < 0) break;
        size_t c = j->which ? j->which[t] : t;
        rc = rs__splat_fit(&j->splats[c], j->a->kd, j->tile->points.xyz, j->a->nrm, j->a->h,
                           j->order + j->starts[c], j->starts[c + 1] - j->starts[c], &j->ctx->params, &hits);
    }
    rs__hits_free(&hits);
    if (rc < 0) j->status[b / FIT_GRAIN] = rc;
}

/* Fit the clusters which[0..n) (which NULL: clusters 0..n-1) into splats. */
static int fit_some(const rs_ctx *ctx, const rs__analysis *a, const rs_tile *tile, const uint32_t *order,
                    const uint32_t *starts, const uint32_t *which, size_t n, rs_splat *splats)
{
    int *status = rs__calloc_array(n / FIT_GRAIN + 1, sizeof *status);
    if (!status) return RS_ENOMEM;
    fit_job j = {ctx, a, tile, order, starts, which, splats, status};
    int rc = rs__pool_for(ctx->pool, ctx->params.threads, n, FIT_GRAIN, fit_range, &j);
    for (size_t c = 0; rc == 0 && c <= n / FIT_GRAIN; c++) rc = status[c];
    free(status);
    return rc;
}

/* A splat is split again when its major semi-axis exceeds STRAY_AXIS times the distance from its
 * centre to the STRAY_K-th nearest point of the tile (it would stand out of the surface's sampling
 * there; the bound is 4 times the 16th). */
#define STRAY_AXIS 3.9
#define STRAY_K 16
#define STRAY_BUDGET 100   /* with a target: at most count / STRAY_BUDGET such splits */

typedef struct check_job {
    const rs_ctx *ctx;       /* the cancel flag: the clusters left are not checked */
    const rs_tile *tile;
    const rs__analysis *a;
    const uint32_t *order, *starts;
    const rs_splat *splats;
    double bound;            /* 0: no error bound */
    const uint8_t *fresh;    /* per cluster: fitted since the last check (the others passed it) */
    uint8_t *over;           /* per cluster: 1 a member is farther than bound from the disc, 2 stray */
} check_job;

/* 1 if a point at squared distance d2 from a splat of major semi-axis a would have it stray. */
static int stray_reach(double a, double d2) { return a > STRAY_AXIS * sqrt(d2); }

/* 1 if splat s is too large for the sampling around its centre: a > STRAY_AXIS sqrt(d2_k), d2_k the
 * squared distance to the STRAY_K-th nearest point. stray_reach is monotone in d2 (sqrt and the
 * product round monotonically), so that holds exactly when at least STRAY_K points have d2 <= T, T the
 * largest double with stray_reach(a, T): a capped count, without the kNN list's insertions. */
static int stray(const rs__kdtree *kd, const rs_splat *s)
{
    double a = s->axis_major;
    if (!(a > 0)) return 0;   /* stray_reach(a, 0) fails: no distance qualifies (NaN included) */
    double t = (a / STRAY_AXIS) * (a / STRAY_AXIS);   /* within a few ulps of T */
    while (t > 0 && !stray_reach(a, t)) t = nextafter(t, 0);
    while (t < DBL_MAX && stray_reach(a, nextafter(t, INFINITY))) t = nextafter(t, INFINITY);
    return rs__kd_count_within(kd, s->center, t, STRAY_K) == STRAY_K;
}

static void check_range(void *user, size_t b, size_t e)
{
    check_job *j = user;
    for (size_t c = b; c < e; c++) {
        uint8_t over = 0;
        if ((c - b) % 256 == 0 && rs__cancelled(j->ctx)) break;
        if (!j->fresh[c]) {
            j->over[c] = 0;
            continue;
        }
        for (uint32_t m = j->starts[c]; j->bound > 0 && !over && m < j->starts[c + 1]; m++)
            over = rs__splat_disc_dist(&j->splats[c], &j->tile->points.xyz[3 * (size_t)j->order[m]]) > j->bound;
        if (!over && stray(j->a->kd, &j->splats[c])) over = 2;
        j->over[c] = j->starts[c + 1] - j->starts[c] > 1 ? over : 0;
    }
}

/* The error bound in model units: max_error, or times the diagonal of the core points' box. */
static double error_bound(const rs_params *p, const rs_tile *tile)
{
    if (!p->max_error_relative) return p->max_error;
    double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY}, d2 = 0;
    for (size_t i = 0; i < tile->core_count; i++)
        for (int d = 0; d < 3; d++) {
            lo[d] = RS_MIN(lo[d], tile->points.xyz[3 * i + d]);
            hi[d] = RS_MAX(hi[d], tile->points.xyz[3 * i + d]);
        }
    for (int d = 0; tile->core_count && d < 3; d++) d2 += (hi[d] - lo[d]) * (hi[d] - lo[d]);
    return p->max_error * sqrt(d2);
}

/* One round of the refinement: split the clusters with a member farther than bound from their disc
 * (bound > 0) or a stray splat, refit their halves. *done is set when there was none. */
static int refine_round(const rs_ctx *ctx, const rs_tile *tile, const rs__analysis *a, uint32_t *order,
                        uint32_t **starts, rs_splat **splats, size_t *count, double bound, size_t *stray_budget,
                        uint8_t **fresh, int *done)
{
    size_t old = *count, nover = 0;
    uint8_t *over = rs__calloc_array(old, 1), *nf = NULL;   /* zeros where a cancel stops the check */
    if (!over) return RS_ENOMEM;
    check_job cj = {ctx, tile, a, order, *starts, *splats, bound, *fresh, over};
    int rc = rs__pool_for(ctx->pool, ctx->params.threads, old, FIT_GRAIN, check_range, &cj);
    if (rc == 0 && rs__cancelled(ctx)) rc = RS_EINTERRUPTED;   /* over[] is incomplete */
    for (size_t c = 0; c < old; c++) {
        if (over[c] == 2 && *stray_budget == 0) over[c] = 0;
        else if (over[c] == 2) --*stray_budget;
        nover += over[c] != 0;
    }
    *done = nover == 0;
    rs_splat *ns = NULL;
    uint32_t *which = NULL;
    if (rc == 0 && nover) rc = rs__cluster_split(order, starts, count, over, a->mode_pos);
    if (rc == 0 && nover) {
        ns = rs__malloc_array(*count, sizeof *ns);
        nf = rs__calloc_array(*count, 1);
        which = rs__malloc_array(2 * nover, sizeof *which);
        rc = ns && nf && which ? 0 : RS_ENOMEM;
    }
    size_t w = 0;
    for (size_t c = 0, k = 0; rc == 0 && nover && c < old; c++) {
        if (!over[c]) {
            ns[k++] = (*splats)[c];
            continue;
        }
        nf[k] = nf[k + 1] = 1;
        which[w++] = (uint32_t)k++;
        which[w++] = (uint32_t)k++;
    }
    if (rc == 0 && nover) rc = fit_some(ctx, a, tile, order, *starts, which, w, ns);
    if (rc == 0 && nover) {
        free(*splats);
        *splats = ns;
        ns = NULL;
        free(*fresh);
        *fresh = nf;
        nf = NULL;
    }
    free(ns);
    free(nf);
    free(which);
    free(over);
    return rc;
}

void rs__params_for_tiles(rs_params *p, uint64_t points, double diagonal)
{
    if (p->target_count > 0 && points > 0)
        p->target_ratio = RS_MIN(1.0, (double)p->target_count / (double)points), p->target_count = 0;
    if (p->max_error > 0 && p->max_error_relative) p->max_error *= diagonal, p->max_error_relative = 0;
}

#define RELAX_GRAIN 4096
#define RELAX_ROUNDS 4   /* bench/history.md: 2 rounds keep a larger Delta*max, 0 even more */

static void relax_range(void *user, size_t b, size_t e) { rs__relax_assign(user, b, e); }

/* Relax the clusters order/starts (count) of the core points, of weights w and classes cls (NULL: one
 * class), in place (relax.c). */
static int relax_clusters(const rs_ctx *ctx, const rs_tile *tile, const rs__analysis *a, const double *w,
                          const float *r, const uint32_t *cls, uint32_t *order, uint32_t *starts, size_t count)
{
    if (count < 2) return 0;
    size_t core = a->core;
    rs__relax R = {core, a->k, count, tile->points.xyz, a->nrm, a->nbr, r, w, NULL, NULL, NULL, NULL, NULL, NULL, cls};
    R.label = rs__malloc_array(core, sizeof *R.label);
    R.next = rs__malloc_array(core, sizeof *R.next);
    R.cell = rs__malloc_array(RS__RELAX_CELL * count, sizeof *R.cell);
    R.cnrm = rs__malloc_array(3 * count, sizeof *R.cnrm);
    R.mass = rs__malloc_array(2 * count, sizeof *R.mass);
    R.anchor = rs__malloc_array(count, sizeof *R.anchor);
    int rc = R.label && R.next && R.cell && R.cnrm && R.mass && R.anchor ? 0 : RS_ENOMEM;
    if (rc == 0) rs__relax_init(&R, order, starts);
    for (int t = 0; rc == 0 && t < RELAX_ROUNDS; t++) {
        rs__relax_centres(&R);
        rc = rs__pool_for(ctx->pool, ctx->params.threads, core, RELAX_GRAIN, relax_range, &R);
        rs__relax_keep(&R);
        uint32_t *swap = R.label;
        R.label = R.next, R.next = swap;
        if (rc == 0 && rs__cancelled(ctx)) rc = RS_EINTERRUPTED;
    }
    if (rc == 0) rs__relax_order(&R, order, starts);
    free(R.label);
    free(R.next);
    free(R.cell);
    free(R.cnrm);
    free(R.mass);
    free(R.anchor);
    return rc;
}

int rs__tile_cluster(const rs_ctx *ctx, const rs_tile *tile, const rs__analysis *a, const uint32_t *cls,
                     uint32_t *order, uint32_t **out_starts, size_t *out_count, double **out_w)
{
    const rs_params *p = &ctx->params;
    if (!rs__size_controlled(p))
        return rs__split_modes(order, a->core, a->mode_pos, a->mode_nrm, p, 0,
                               &(rs__quota_in){.cancel = ctx->cancel, .cls = cls}, out_starts, out_count);
    double *w = rs__malloc_array(a->core, sizeof *w);
    float *r = rs__malloc_array(a->core, sizeof *r);
    int rc = w && r ? rs__tile_weights(ctx, a, w, r) : RS_ENOMEM;
    rs__quota_in in = {w, tile->points.xyz, r, a->k, ctx->cancel, cls};
    if (rc == 0)
        rc = rs__split_modes(order, a->core, a->mode_pos, a->mode_nrm, p, rs__tile_quota(p, a->core), &in,
                             out_starts, out_count);
    if (rc == 0) rc = relax_clusters(ctx, tile, a, w, r, cls, order, *out_starts, *out_count);
    if (rc == 0 && out_w) *out_w = w, w = NULL;
    free(w);
    free(r);
    return rc;
}

int rs__tile_clusters(const rs_ctx *ctx, const rs_tile *tile, const rs__analysis *a, const uint32_t *cls,
                      uint32_t *order, uint32_t **out_starts, rs_splat **out_splats, size_t *out_count,
                      double **out_w)
{
    const rs_params *p = &ctx->params;
    size_t count = 0;
    uint32_t *starts = NULL;
    rs_splat *splats = NULL;
    double *w = NULL;
    int rc = rs__tile_cluster(ctx, tile, a, cls, order, &starts, &count, out_w ? &w : NULL);
    if (rc == 0) rc = (splats = rs__malloc_array(count, sizeof *splats)) ? 0 : RS_ENOMEM;
    if (rc == 0) rc = fit_some(ctx, a, tile, order, starts, NULL, count, splats);
    double bound = p->max_error > 0 ? error_bound(p, tile) : 0;
    /* Stray splats left by the quota (rare: oversize sets are split first) are split again within 1%
     * of the count, so a target still holds; under a maximum error alone, all of them. */
    size_t stray_budget = p->target_count > 0 || p->target_ratio > 0 ? count / STRAY_BUDGET : SIZE_MAX;
    uint8_t *fresh = NULL;
    int done = !rs__size_controlled(p);
    if (rc == 0 && !done) rc = (fresh = rs__malloc_array(count, 1)) ? 0 : RS_ENOMEM;
    if (fresh) memset(fresh, 1, count);
    while (rc == 0 && !done)
        rc = refine_round(ctx, tile, a, order, &starts, &splats, &count, bound, &stray_budget, &fresh, &done);
    free(fresh);
    if (rc < 0) {
        free(starts);
        free(splats);
        free(w);
        return rc;
    }
    *out_starts = starts;
    *out_splats = splats;
    *out_count = count;
    if (out_w) *out_w = w;
    return 0;
}
