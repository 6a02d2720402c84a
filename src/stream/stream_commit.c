/* stream_commit.c - commits of a streaming run, in tile order on the loop thread: border clusters
 * re-split with the committed neighbours' open ones, splats written, far bands and clusters parked. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "refine.h"
#include "stream/stream_run.h"

/* ---- commit: border merge and output, in tile order on the loop thread --------------------------- */
/* Move c into the pending list (c is zeroed); its members pin their bands. */
static int pending_push(run *R, bclus *c)
{
    if (rs__grow((void **)&R->pending, &R->pending_cap, R->pending_count + 1, sizeof *R->pending) < 0)
        return RS_ENOMEM;
    for (uint32_t a = 0; a < c->n; a++) R->res[c->tile[a]].refs++;
    c->seq = R->next_seq++;
    R->pending[R->pending_count++] = *c;
    memset(c, 0, sizeof *c);
    return 0;
}

static int has_tile(const uint32_t *v, uint32_t n, uint32_t t)
{
    for (uint32_t i = 0; i < n; i++)
        if (v[i] == t) return 1;
    return 0;
}

typedef struct support {       /* points for fitting a splat across tiles */
    pbuf p;
    float *h;
    size_t hcap;
    uint32_t *iota;
    size_t iota_cap;
} support;

static int support_add(support *s, const tres *r, uint32_t i)
{
    RS_TRY(rs__pbuf_reserve(&s->p, s->p.n + 1, 1));
    RS_TRY(rs__grow((void **)&s->h, &s->hcap, s->p.n + 1, sizeof *s->h));
    memcpy(&s->p.xyz[3 * s->p.n], &r->bxyz[3 * (size_t)i], 3 * sizeof(double));
    memcpy(&s->p.nrm[3 * s->p.n], &r->bnrm[3 * (size_t)i], 3 * sizeof(float));
    s->h[s->p.n++] = r->bh[i];
    return 0;
}

/* The kd-tree of tile x's band, built on first use in a commit (NULL if the band is empty or memory
 * is short). */
static const rs__kdtree *band_kd(run *R, uint32_t x)
{
    tres *r = &R->res[x];
    if (!r->bkd && r->bn && rs__kd_build(&r->bkd, r->bxyz, r->bn) < 0) r->bkd = NULL;
    return r->bkd;
}

/* Splat of the members (tile[a], bidx[a]) fitted over the bands of their tiles: the members, then the
 * other band points within 1.5 times the fit radius of their centroid. */
static int fit_merged(run *R, support *s, const uint32_t *tile, const uint32_t *bidx, uint32_t m,
                      rs_splat *out)
{
    s->p.n = 0;
    RS_TRY(rs__grow((void **)&s->iota, &s->iota_cap, m, sizeof *s->iota));
    for (uint32_t a = 0; a < m; a++) {
        s->iota[a] = a;
        RS_TRY(support_add(s, &R->res[tile[a]], bidx[a]));
    }
    double c[3], rho;
    rs__splat_ball(c, &rho, s->p.xyz, s->h, s->iota, m);
    for (uint32_t a = 1; a < m; a++) {   /* tiles may disagree on the sign of the normals */
        float *n = &s->p.nrm[3 * a], *n0 = s->p.nrm;
        if (n[0] * n0[0] + n[1] * n0[1] + n[2] * n0[2] < 0) n[0] = -n[0], n[1] = -n[1], n[2] = -n[2];
    }
    for (uint32_t a = 0; a < m; a++) {
        if (has_tile(tile, a, tile[a])) continue;   /* each tile's band once */
        const tres *r = &R->res[tile[a]];
        const rs__kdtree *bkd = band_kd(R, tile[a]);
        if (!bkd) continue;   /* out of memory: fit over the members alone */
        RS_TRY(rs__kd_radius(bkd, c, 1.5 * rho, &R->hits));
        for (size_t q = 0; q < R->hits.count; q++) {
            int member = 0;
            for (uint32_t b = 0; b < m && !member; b++) member = tile[b] == tile[a] && bidx[b] == R->hits.idx[q];
            if (!member) RS_TRY(support_add(s, r, R->hits.idx[q]));
        }
    }
    rs__kdtree *kd = NULL;
    rs__hits hits = {0};
    int rc = rs__kd_build(&kd, s->p.xyz, s->p.n);
    if (rc == 0) rc = rs__splat_fit(out, kd, s->p.xyz, s->p.nrm, s->h, s->iota, m, &R->ctx->params, &hits);
    rs__hits_free(&hits);
    rs__kd_free(kd);
    R->dg.merged_clusters++;
    return rc;
}

/* Uncommitted tiles (> t) that member (tile, bidx) touches, merged into the ascending set v[0..*n). */
static void add_touches(const run *R, uint32_t t, uint32_t tile, uint32_t bidx, uint32_t *v, uint32_t *n)
{
    const tres *r = &R->res[tile];
    const double *p = &r->bxyz[3 * (size_t)bidx];
    for (size_t i = 0; i < r->adj_count; i++) {
        uint32_t nb = r->adj[i];
        if (nb <= t || has_tile(v, *n, nb) || rs__box_dist(rs__grid_box(&R->grid, nb), p) > r->brk[bidx]) continue;
        uint32_t k = (*n)++;
        while (k > 0 && v[k - 1] > nb) v[k] = v[k - 1], k--;
        v[k] = nb;
    }
}

typedef struct group {         /* the border clusters re-split at one commit */
    bclus *src;
    size_t count, cap;
    double *pos;
    float *nrm;
    uint32_t *tile, *bidx, *origin, *order, *touch;
    size_t n;
} group;

static void group_free(group *g)
{
    for (size_t i = 0; i < g->count; i++) rs__bclus_free(&g->src[i]);
    free(g->src);
    free(g->pos);
    free(g->nrm);
    free(g->tile);
    free(g->bidx);
    free(g->origin);
    free(g->order);
    free(g->touch);
    memset(g, 0, sizeof *g);
}

/* Sum of v[3 * (b..e)] into out. */
static void sum3(double out[3], const double *pv, const float *fv, size_t b, size_t e)
{
    out[0] = out[1] = out[2] = 0;
    for (size_t i = b; i < e; i++)
        for (int d = 0; d < 3; d++) out[d] += pv ? pv[3 * i + d] : (double)fv[3 * i + d];
}

/* Without input normals each tile orients its normals on its own, so two tiles may disagree in sign
 * and the union of their modes would look like a fold to the split criterion. Flip whole source
 * clusters to agree with the nearest (by mode centroid) earlier one, like the orientation of the
 * normals themselves along the kNN graph. O(count^2) on the clusters of one commit. */
static int orient_group(group *g)
{
    double *ctr = rs__malloc_array(g->count, 3 * sizeof(double));
    double *mn = rs__malloc_array(g->count, 3 * sizeof(double));
    if (!ctr || !mn) {
        free(ctr);
        free(mn);
        return RS_ENOMEM;
    }
    for (size_t i = 0, k = 0; i < g->count; k += g->src[i++].n) {
        sum3(&ctr[3 * i], g->pos, NULL, k, k + g->src[i].n);
        sum3(&mn[3 * i], NULL, g->nrm, k, k + g->src[i].n);
        for (int d = 0; d < 3; d++) ctr[3 * i + d] /= g->src[i].n;
        size_t best = i;
        double bd = INFINITY;
        for (size_t j = 0; j < i; j++) {
            double d2 = 0;
            for (int d = 0; d < 3; d++) d2 += (ctr[3 * i + d] - ctr[3 * j + d]) * (ctr[3 * i + d] - ctr[3 * j + d]);
            if (d2 < bd) bd = d2, best = j;
        }
        if (best == i || mn[3 * i] * mn[3 * best] + mn[3 * i + 1] * mn[3 * best + 1] + mn[3 * i + 2] * mn[3 * best + 2] >= 0)
            continue;
        for (int d = 0; d < 3; d++) mn[3 * i + d] = -mn[3 * i + d];
        for (size_t a = 3 * k; a < 3 * (k + g->src[i].n); a++) g->nrm[a] = -g->nrm[a];
    }
    free(ctr);
    free(mn);
    return 0;
}

/* Flatten the group's clusters into mode arrays for rs__cluster. */
static int group_flatten(const run *R, group *g)
{
    size_t touch_cap = 0;
    for (size_t i = 0; i < g->count; i++) g->n += g->src[i].n;
    g->pos = rs__malloc_array(g->n, 3 * sizeof(double));
    g->nrm = rs__malloc_array(g->n, 3 * sizeof(float));
    g->tile = rs__malloc_array(g->n, sizeof(uint32_t));
    g->bidx = rs__malloc_array(g->n, sizeof(uint32_t));
    g->origin = rs__malloc_array(g->n, sizeof(uint32_t));
    g->order = rs__malloc_array(g->n, sizeof(uint32_t));
    if (!g->pos || !g->nrm || !g->tile || !g->bidx || !g->origin || !g->order) return RS_ENOMEM;
    size_t k = 0;
    for (size_t i = 0; i < g->count; i++) {
        const bclus *c = &g->src[i];
        memcpy(&g->pos[3 * k], c->mpos, 3 * sizeof(double) * c->n);
        memcpy(&g->nrm[3 * k], c->mnrm, 3 * sizeof(float) * c->n);
        memcpy(&g->tile[k], c->tile, sizeof(uint32_t) * c->n);
        memcpy(&g->bidx[k], c->bidx, sizeof(uint32_t) * c->n);
        for (uint32_t a = 0; a < c->n; a++, k++) g->origin[k] = (uint32_t)i, g->order[k] = (uint32_t)k;
        for (uint32_t a = 0; a < c->n; a++) touch_cap += R->res[c->tile[a]].adj_count;
    }
    g->touch = rs__malloc_array(RS_MIN(touch_cap, R->grid.tile_count), sizeof(uint32_t));
    if (!g->touch) return RS_ENOMEM;
    return R->with_normals ? 0 : orient_group(g);
}

/* One cluster of the re-split: final (written to *out) if it touches no uncommitted tile, else
 * pending again. Unchanged clusters keep the splat fitted in their tile. */
static int settle_cluster(run *R, uint32_t t, group *g, const uint32_t *mem, uint32_t m, support *s,
                          rs_splat *out, int *final)
{
    uint32_t o = g->origin[mem[0]], tn = 0;
    int same = m == g->src[o].n;
    for (uint32_t a = 0; a < m; a++) {
        same = same && g->origin[mem[a]] == o;
        add_touches(R, t, g->tile[mem[a]], g->bidx[mem[a]], g->touch, &tn);
    }
    const bclus *src = &g->src[o];
    uint32_t *mt = rs__malloc_array(m, sizeof *mt), *mb = rs__malloc_array(m, sizeof *mb);
    int rc = mt && mb ? 0 : RS_ENOMEM;
    for (uint32_t a = 0; rc == 0 && a < m; a++) mt[a] = g->tile[mem[a]], mb[a] = g->bidx[mem[a]];
    *final = tn == 0;
    if (rc == 0 && tn == 0) {
        if (same && src->has_tentative) *out = src->tentative;
        else rc = fit_merged(R, s, mt, mb, m, out);
    } else if (rc == 0) {
        bclus c;
        rc = rs__bclus_alloc(&c, m, tn);
        if (rc == 0) {
            memcpy(c.tile, mt, m * sizeof *mt);
            memcpy(c.bidx, mb, m * sizeof *mb);
            memcpy(c.touch, g->touch, tn * sizeof *c.touch);
            for (uint32_t a = 0; a < m; a++) {
                memcpy(&c.mpos[3 * a], &g->pos[3 * (size_t)mem[a]], 3 * sizeof(double));
                memcpy(&c.mnrm[3 * a], &g->nrm[3 * (size_t)mem[a]], 3 * sizeof(float));
            }
            c.tentative = src->tentative;
            c.has_tentative = same && src->has_tentative;
            rc = pending_push(R, &c);
            if (rc < 0) rs__bclus_free(&c);
        }
    }
    free(mt);
    free(mb);
    return rc;
}

/* Under a maximum error (size control): split again every final cluster of the re-split with a
 * member farther than the bound from the disc it will get (its tile's splat if unchanged, else the
 * merged fit), until none is; the tiles bounded their own clusters the same way (refine.c). */
static int bound_group(run *R, uint32_t t, group *g, uint32_t **starts, size_t *count, support *s)
{
    rs_params p = R->ctx->params;
    rs__params_for_tiles(&p, R->points, rs__run_diagonal(R));
    for (int over_any = p.max_error > 0; over_any;) {
        uint8_t *over = rs__calloc_array(*count, 1);
        if (!over) return RS_ENOMEM;
        over_any = 0;
        for (size_t c = 0; c < *count; c++) {
            const uint32_t *mem = g->order + (*starts)[c];
            uint32_t m = (*starts)[c + 1] - (*starts)[c], tn = 0, o = g->origin[mem[0]];
            int same = m == g->src[o].n && g->src[o].has_tentative, rc = 0;
            for (uint32_t a = 0; a < m; a++) {
                same = same && g->origin[mem[a]] == o;
                add_touches(R, t, g->tile[mem[a]], g->bidx[mem[a]], g->touch, &tn);
            }
            if (tn || m < 2) continue;   /* pending: bounded when it is final */
            rs_splat sp = g->src[o].tentative;
            uint32_t *mt = rs__malloc_array(m, sizeof *mt), *mb = rs__malloc_array(m, sizeof *mb);
            rc = mt && mb ? 0 : RS_ENOMEM;
            for (uint32_t a = 0; rc == 0 && a < m; a++) mt[a] = g->tile[mem[a]], mb[a] = g->bidx[mem[a]];
            if (rc == 0 && !same) rc = fit_merged(R, s, mt, mb, m, &sp);
            for (uint32_t a = 0; rc == 0 && a < m && !over[c]; a++)
                over[c] = rs__splat_disc_dist(&sp, &R->res[mt[a]].bxyz[3 * (size_t)mb[a]]) > p.max_error;
            over_any |= over[c];
            free(mt);
            free(mb);
            if (rc < 0) {
                free(over);
                return rc;
            }
        }
        int rc = over_any ? rs__cluster_split(g->order, starts, count, over, g->pos) : 0;
        free(over);
        RS_TRY(rc);
    }
    return 0;
}

/* Re-split the group with the core's splitting criteria; write the clusters that are final. */
static int resplit_group(run *R, uint32_t t, group *g)
{
    uint32_t *starts = NULL;
    size_t count = 0, nout = 0;
    support s;
    memset(&s, 0, sizeof s);
    RS_TRY(group_flatten(R, g));
    if (rs__size_controlled(&R->ctx->params)) {   /* as many clusters as came in */
        RS_TRY(rs__cluster_quota(g->order, g->n, g->count, &starts, &count, g->pos, &(rs__quota_in){0}));
        int rc = bound_group(R, t, g, &starts, &count, &s);
        if (rc < 0) {
            free(starts);
            rs__pbuf_free(&s.p);
            free(s.h);
            free(s.iota);
            return rc;
        }
    } else
        RS_TRY(rs__cluster(g->order, g->n, &starts, &count, g->pos, g->nrm, &R->ctx->params));
    rs_splat *out = rs__malloc_array(count, sizeof *out);
    int rc = out ? 0 : RS_ENOMEM;
    for (size_t c = 0; rc == 0 && c < count; c++) {
        int final = 0;
        rc = settle_cluster(R, t, g, g->order + starts[c], starts[c + 1] - starts[c], &s, &out[nout], &final);
        nout += (size_t)final;
    }
    if (rc == 0 && nout && R->w) rc = rs_writer_splats(R->w, out, nout);
    R->st.splats_out += nout;
    free(out);
    free(starts);
    rs__pbuf_free(&s.p);
    free(s.h);
    free(s.iota);
    return rc;
}

/* Move the pending clusters that touch t, and t's border clusters that touch a committed tile, into
 * the group; t's other border clusters become pending. */
static int gather_group(run *R, uint32_t t, group *g)
{
    tres *r = &R->res[t];
    size_t keep = 0, i = 0;
    int rc = 0;
    for (; i < R->pending_count; i++) {
        bclus *c = &R->pending[i];
        if (!has_tile(c->touch, c->touch_n, t)) {
            R->pending[keep++] = *c;
            continue;
        }
        if ((rc = rs__grow((void **)&g->src, &g->cap, g->count + 1, sizeof *g->src)) < 0) break;
        for (uint32_t a = 0; a < c->n; a++) R->res[c->tile[a]].refs--;
        g->src[g->count++] = *c;
    }
    for (; i < R->pending_count; i++) R->pending[keep++] = R->pending[i];   /* after a failure */
    R->pending_count = keep;
    RS_TRY(rc);
    for (size_t b = 0; b < r->border_count; b++) {
        bclus *c = &r->border[b];
        if (c->touch_n && c->touch[0] < t) {
            RS_TRY(rs__grow((void **)&g->src, &g->cap, g->count + 1, sizeof *g->src));
            g->src[g->count++] = *c;
            memset(c, 0, sizeof *c);
        } else {
            RS_TRY(pending_push(R, c));
        }
    }
    return 0;
}

/* After t's commit its band only serves the borders with uncommitted tiles: keep the members of
 * pending clusters and the points within the halo width of an uncommitted neighbour's box. */
static int shrink_band(run *R, uint32_t t)
{
    tres *r = &R->res[t];
    if (!r->bxyz) return 0;
    uint32_t *map = rs__calloc_array(r->bn, sizeof *map);
    if (!map) return RS_ENOMEM;
    for (size_t c = 0; c < R->pending_count; c++)
        for (uint32_t a = 0; a < R->pending[c].n; a++)
            if (R->pending[c].tile[a] == t) map[R->pending[c].bidx[a]] = 1;
    size_t k = 0;
    for (size_t i = 0; i < r->bn; i++) {
        for (size_t e = 0; !map[i] && e < r->adj_count; e++)
            map[i] = r->adj[e] > t && rs__box_dist(rs__grid_box(&R->grid, r->adj[e]), &r->bxyz[3 * i]) <=
                                          rs__halo_width(r->brk[i], &R->ctx->params);
        if (!map[i]) {
            map[i] = UINT32_MAX;
            continue;
        }
        memmove(&r->bxyz[3 * k], &r->bxyz[3 * i], 3 * sizeof(double));
        memmove(&r->bnrm[3 * k], &r->bnrm[3 * i], 3 * sizeof(float));
        r->bh[k] = r->bh[i], r->brk[k] = r->brk[i];
        map[i] = (uint32_t)k++;
    }
    for (size_t c = 0; c < R->pending_count; c++)
        for (uint32_t a = 0; a < R->pending[c].n; a++)
            if (R->pending[c].tile[a] == t) R->pending[c].bidx[a] = map[R->pending[c].bidx[a]];
    free(map);
    rs__kd_free(r->bkd);
    r->bkd = NULL;
    r->bn = k;
    if (k == 0) return 0;
    double *x = rs__realloc_array(r->bxyz, k, 3 * sizeof(double));
    float *n = rs__realloc_array(r->bnrm, k, 3 * sizeof(float));
    float *h = rs__realloc_array(r->bh, k, sizeof(float)), *q = rs__realloc_array(r->brk, k, sizeof(float));
    if (x) r->bxyz = x;
    if (n) r->bnrm = n;
    if (h) r->bh = h;
    if (q) r->brk = q;
    return 0;
}

/* Free the bands no open border needs any more: those of committed tiles holding no member of a
 * pending cluster. (A tile's border clusters stay pending until every neighbour they touch has
 * committed, so a neighbour still finds the band for its orientation vote.) */
static void sweep_bands(run *R)
{
    for (size_t x = R->band_lo; x < R->next_commit; x++) {
        tres *r = &R->res[x];
        if (!r->bxyz && !r->adj) {
            if (x == R->band_lo) R->band_lo++;
            continue;
        }
        if (r->refs) continue;
        rs__tres_free_band(r);
        free(r->adj);
        r->adj = NULL, r->adj_count = 0;
    }
}

/* Turn a splat over: the normal flips, the curvatures change sign (and so their order). */
static void flip_splat(rs_splat *s)
{
    float k1 = s->k1;
    for (int d = 0; d < 3; d++) s->normal[d] = -s->normal[d];
    s->k1 = -s->k2, s->k2 = -k1;
}

/* Without input normals each tile orients its own (from its extreme point), so neighbouring tiles
 * may disagree in sign. Before its commit, tile t votes with its band against the bands of its
 * committed neighbours (nearest point within twice the kNN radius) and is turned over as a whole if
 * they disagree: the orientation of tile 0 spreads over every connected run of tiles, as the core's
 * own orientation spreads along the kNN graph of one tile. A band of more than VOTE_POINTS points
 * votes with every stride-th (a dense tile's band ran a second of nearest-point queries on the loop
 * thread, which holds up the commits). */
#define VOTE_POINTS 8192
static void orient_tile(run *R, uint32_t t)
{
    tres *r = &R->res[t];
    double vote = 0;
    size_t stride = RS_MAX((size_t)1, r->bn / VOTE_POINTS);
    for (size_t i = 0; i < r->adj_count; i++) {
        const tres *o = &R->res[r->adj[i]];
        const rs__kdtree *bkd = r->adj[i] < t && o->bxyz ? band_kd(R, r->adj[i]) : NULL;
        if (!bkd) continue;
        const rs__box *box = rs__grid_box(&R->grid, r->adj[i]);
        for (size_t p = 0; p < r->bn; p += stride) {
            const double *x = &r->bxyz[3 * p];
            double lim = 2.0 * r->brk[p], d2;
            uint32_t q;
            if (rs__box_dist(box, x) > lim || !rs__kd_knn(bkd, x, 1, &q, &d2) || d2 > lim * lim) continue;
            const float *a = &r->bnrm[3 * p], *b = &o->bnrm[3 * (size_t)q];
            vote += a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        }
    }
    if (vote >= 0) return;
    for (size_t i = 0; i < r->splat_count; i++) flip_splat(&r->splats[i]);
    for (size_t i = 0; i < 3 * r->bn; i++) r->bnrm[i] = -r->bnrm[i];
    for (size_t c = 0; c < r->border_count; c++) {
        bclus *b = &r->border[c];
        for (size_t i = 0; i < 3 * (size_t)b->n; i++) b->mnrm[i] = -b->mnrm[i];
        flip_splat(&b->tentative);
    }
}

/* ---- parked bands ------------------------------------------------------------------------------
 * A committed tile's band waits for the commits of its uncommitted neighbours, which in depth-first
 * order may be far off: the open front is a cut through the cloud and grows with it. Bands that no
 * commit within PARK_AHEAD needs wait in the tile file instead (zstd, written by the loop thread),
 * and come back when a commit may read them. Parking moves bytes only, so the output is the same. */
#define PARK_AHEAD 2               /* bands a commit this near may read stay in memory */
#define PARK_MIN 64                /* smaller bands are not worth a write */
#define BAND_POINT_BYTES (3 * sizeof(double) + 5 * sizeof(float))

/* Fail the run for a parking read or write that returned rc < 0 (the message names the tile file). */
static int park_fail(run *R, int rc, int writing)
{
    return rs__run_fail(R, rc, rc == RS_ENOMEM ? "out of memory"
                           : writing       ? "cannot write the temporary tile file"
                                           : "cannot read back the temporary tile file");
}

/* Room for bytes in R's parking buffer. */
static int park_reserve(run *R, size_t bytes)
{
    return rs__grow((void **)&R->park_buf, &R->park_cap, bytes, 1);
}

/* Write the band of committed tile x to the tile file (once: a band does not change after its
 * tile's commit) and free its arrays. */
static int band_park(run *R, uint32_t x)
{
    tres *r = &R->res[x];
    size_t n = r->bn;
    if (!r->bstored) {
        RS_TRY(park_reserve(R, n * BAND_POINT_BYTES));
        unsigned char *m = R->park_buf;
        memcpy(m, r->bxyz, n * 3 * sizeof(double)), m += n * 3 * sizeof(double);
        memcpy(m, r->bnrm, n * 3 * sizeof(float)), m += n * 3 * sizeof(float);
        memcpy(m, r->bh, n * sizeof(float)), m += n * sizeof(float);
        memcpy(m, r->brk, n * sizeof(float));
        int rc = rs__spill_put(R->tiles_spill, &R->bcoder, R->park_buf, n * BAND_POINT_BYTES, &r->bpark);
        if (rc < 0) return park_fail(R, rc, 1);
        r->bstored = 1;
    }
    rs__kd_free(r->bkd);
    free(r->bxyz), free(r->bnrm), free(r->bh), free(r->brk);
    r->bkd = NULL, r->bxyz = NULL, r->bnrm = NULL, r->bh = NULL, r->brk = NULL, r->bparked = 1;
    R->dg.parked_bands++;
    return 0;
}

/* Bring the band of tile x back into memory if it is parked. */
static int band_load(run *R, uint32_t x)
{
    tres *r = &R->res[x];
    if (!r->bparked) return 0;
    size_t n = r->bn;
    RS_TRY(park_reserve(R, n * BAND_POINT_BYTES));
    int rc = rs__spill_get(R->tiles_spill, &R->bcoder, &r->bpark, R->park_buf);
    if (rc < 0) return park_fail(R, rc, 0);
    r->bxyz = rs__malloc_array(n, 3 * sizeof(double));
    r->bnrm = rs__malloc_array(n, 3 * sizeof(float));
    r->bh = rs__malloc_array(n, sizeof(float));
    r->brk = rs__malloc_array(n, sizeof(float));
    if (!r->bxyz || !r->bnrm || !r->bh || !r->brk) return RS_ENOMEM;   /* tres_free_band frees */
    const unsigned char *m = R->park_buf;
    memcpy(r->bxyz, m, n * 3 * sizeof(double)), m += n * 3 * sizeof(double);
    memcpy(r->bnrm, m, n * 3 * sizeof(float)), m += n * 3 * sizeof(float);
    memcpy(r->bh, m, n * sizeof(float)), m += n * sizeof(float);
    memcpy(r->brk, m, n * sizeof(float));
    r->bparked = 0;
    return 0;
}

static int load_parcels(run *R, uint32_t t);

/* Every band commit t may read: its committed neighbours' (orientation vote) and those of the member
 * tiles of the pending clusters that touch t (re-split, touches, fits). */
static int load_commit_bands(run *R, uint32_t t)
{
    RS_TRY(load_parcels(R, t));
    const tres *r = &R->res[t];
    for (size_t i = 0; i < r->adj_count && r->adj[i] < t; i++) RS_TRY(band_load(R, r->adj[i]));
    for (size_t c = 0; c < R->pending_count; c++) {
        const bclus *b = &R->pending[c];
        if (!has_tile(b->touch, b->touch_n, t)) continue;
        for (uint32_t a = 0; a < b->n; a++) RS_TRY(band_load(R, b->tile[a]));
    }
    return 0;
}

/* After a commit: park the bands whose nearest uncommitted neighbour is more than PARK_AHEAD commits
 * away and that no pending cluster gathered within PARK_AHEAD has members in. */
static int park_far_bands(run *R)
{
    size_t limit = R->next_commit + PARK_AHEAD;
    for (size_t c = 0; c < R->pending_count; c++) {
        const bclus *b = &R->pending[c];
        if (b->touch_n && b->touch[0] <= limit)
            for (uint32_t a = 0; a < b->n; a++) R->res[b->tile[a]].near_stamp = R->next_commit;
    }
    for (size_t x = R->band_lo; x < R->next_commit; x++) {
        const tres *r = &R->res[x];
        if (!r->bxyz || r->bn < PARK_MIN || r->near_stamp == R->next_commit) continue;
        size_t need = SIZE_MAX;
        for (size_t i = 0; i < r->adj_count && need == SIZE_MAX; i++)
            if (r->adj[i] >= R->next_commit) need = r->adj[i];
        if (need == SIZE_MAX || need > limit) RS_TRY(band_park(R, (uint32_t)x));
    }
    return 0;
}

/* Pending clusters wait the same way: those whose first touched tile (the commit that gathers them)
 * is more than PARK_AHEAD commits away go to the tile file in one parcel per destination tile and
 * per commit, out of the pending list, and come back at that tile's commit. Their members keep
 * pinning their bands. The pending list stays in entry order (seq), so the re-split sees the same
 * order as without parking. */
typedef struct park_head {     /* a parked cluster in a parcel, followed by its member block */
    uint32_t n, touch_n;
    int has_tentative;
    uint64_t seq;
    rs_splat tentative;
} park_head;

/* Bytes of the member block of c (bclus_alloc's layout). */
static size_t bclus_block_bytes(const bclus *c)
{
    return (size_t)c->n * (3 * sizeof(double) + 3 * sizeof(float) + 2 * sizeof(uint32_t)) +
           (size_t)c->touch_n * sizeof(uint32_t);
}

/* Write the pending clusters [b, e) of ids (indices into R->pending, all with first touch dest) as
 * one parcel of tile dest. */
static int parcel_write(run *R, const uint32_t *ids, size_t b, size_t e, uint32_t dest)
{
    size_t bytes = 0;
    for (size_t i = b; i < e; i++) bytes += sizeof(park_head) + bclus_block_bytes(&R->pending[ids[i]]);
    RS_TRY(park_reserve(R, bytes));
    unsigned char *m = R->park_buf;
    for (size_t i = b; i < e; i++) {
        const bclus *c = &R->pending[ids[i]];
        park_head h;
        memset(&h, 0, sizeof h);
        h.n = c->n, h.touch_n = c->touch_n, h.has_tentative = c->has_tentative, h.seq = c->seq;
        h.tentative = c->tentative;
        memcpy(m, &h, sizeof h), m += sizeof h;
        memcpy(m, c->mpos, bclus_block_bytes(c)), m += bclus_block_bytes(c);
    }
    tres *r = &R->res[dest];
    RS_TRY(rs__grow((void **)&r->parcels, &r->parcel_cap, r->parcel_count + 1, sizeof *r->parcels));
    int rc = rs__spill_put(R->tiles_spill, &R->bcoder, R->park_buf, bytes, &r->parcels[r->parcel_count]);
    if (rc < 0) return park_fail(R, rc, 1);
    r->parcel_count++;
    R->dg.parked_clusters += e - b;
    return 0;
}

typedef struct far_id {        /* a pending cluster to park: its index and destination tile */
    uint32_t dest, id;
} far_id;

static int cmp_far(const void *a, const void *b)
{
    const far_id *x = a, *y = b;
    if (x->dest != y->dest) return x->dest < y->dest ? -1 : 1;
    return (x->id > y->id) - (x->id < y->id);
}

#define PARCEL_MAX ((size_t)1 << 22)   /* bytes of one parcel, at most about (the parking buffer) */

/* After a commit: park the pending clusters that wait for a tile more than PARK_AHEAD commits away,
 * grouped by that tile in seq order (pending indices ascend with seq), PARCEL_MAX bytes a parcel. */
static int park_far_clusters(run *R)
{
    size_t far = 0, limit = R->next_commit + PARK_AHEAD;
    for (size_t i = 0; i < R->pending_count; i++) far += R->pending[i].touch_n && R->pending[i].touch[0] > limit;
    if (far < PARK_MIN) return 0;
    far_id *f = rs__malloc_array(far, sizeof *f);
    uint32_t *ids = rs__malloc_array(far, sizeof *ids);
    int rc = f && ids ? 0 : RS_ENOMEM;
    size_t k = 0;
    for (size_t i = 0; rc == 0 && i < R->pending_count; i++)
        if (R->pending[i].touch_n && R->pending[i].touch[0] > limit) f[k].dest = R->pending[i].touch[0], f[k++].id = (uint32_t)i;
    if (rc == 0) qsort(f, far, sizeof *f, cmp_far);
    for (size_t i = 0; rc == 0 && i < far; i++) ids[i] = f[i].id;
    for (size_t b = 0, e; rc == 0 && b < far; b = e) {
        size_t bytes = sizeof(park_head) + bclus_block_bytes(&R->pending[ids[b]]);
        for (e = b + 1; e < far && f[e].dest == f[b].dest && bytes < PARCEL_MAX; e++)
            bytes += sizeof(park_head) + bclus_block_bytes(&R->pending[ids[e]]);
        rc = parcel_write(R, ids, b, e, f[b].dest);
    }
    if (rc == 0) {   /* out of the list, order kept */
        for (size_t i = 0; i < far; i++) {
            rs__bclus_free(&R->pending[ids[i]]);
            R->pending[ids[i]].n = UINT32_MAX;
        }
        size_t keep = 0;
        for (size_t i = 0; i < R->pending_count; i++)
            if (R->pending[i].n != UINT32_MAX) R->pending[keep++] = R->pending[i];
        R->pending_count = keep;
    }
    free(f);
    free(ids);
    return rc;
}

static int cmp_seq(const void *a, const void *b)
{
    uint64_t x = ((const bclus *)a)->seq, y = ((const bclus *)b)->seq;
    return (x > y) - (x < y);
}

/* Bring back the clusters parked for tile t, into the pending list in seq order. */
static int load_parcels(run *R, uint32_t t)
{
    tres *r = &R->res[t];
    for (size_t p = 0; p < r->parcel_count; p++) {
        const rs__chunk *ch = &r->parcels[p];
        RS_TRY(park_reserve(R, ch->count));
        int rc = rs__spill_get(R->tiles_spill, &R->bcoder, ch, R->park_buf);
        if (rc < 0) return park_fail(R, rc, 0);
        for (const unsigned char *m = R->park_buf, *end = m + ch->count; m < end;) {
            park_head h;
            if ((size_t)(end - m) < sizeof h) return park_fail(R, RS_EFORMAT, 0);
            memcpy(&h, m, sizeof h), m += sizeof h;
            bclus probe = {.n = h.n, .touch_n = h.touch_n};
            if (h.n == 0 || (size_t)(end - m) < bclus_block_bytes(&probe)) return park_fail(R, RS_EFORMAT, 0);
            RS_TRY(rs__grow((void **)&R->pending, &R->pending_cap, R->pending_count + 1, sizeof *R->pending));
            bclus *c = &R->pending[R->pending_count];
            RS_TRY(rs__bclus_alloc(c, h.n, h.touch_n));
            memcpy(c->mpos, m, bclus_block_bytes(c)), m += bclus_block_bytes(c);
            c->has_tentative = h.has_tentative, c->seq = h.seq, c->tentative = h.tentative;
            R->pending_count++;
        }
    }
    if (r->parcel_count) qsort(R->pending, R->pending_count, sizeof *R->pending, cmp_seq);
    free(r->parcels);
    r->parcels = NULL, r->parcel_count = r->parcel_cap = 0;
    return 0;
}
/* Commit tile t: its final splats, then the border merge with the committed neighbours. */
int rs__commit_tile(run *R, uint32_t t)
{
    tres *r = &R->res[t];
    group g;
    memset(&g, 0, sizeof g);
    int rc = load_commit_bands(R, t);
    if (rc == 0 && !R->with_normals) orient_tile(R, t);
    if (rc == 0 && r->splat_count && R->w) rc = rs_writer_splats(R->w, r->splats, r->splat_count);
    R->st.splats_out += r->splat_count;
    free(r->splats);
    r->splats = NULL;
    if (rc == 0) rc = gather_group(R, t, &g);
    for (size_t i = 0; i < r->border_count; i++) rs__bclus_free(&r->border[i]);   /* moved ones are zeroed */
    free(r->border);
    r->border = NULL, r->border_count = 0;
    if (rc == 0 && g.count) rc = resplit_group(R, t, &g);
    group_free(&g);
    R->next_commit = t + 1;
    if (rc == 0) rc = shrink_band(R, t);
    sweep_bands(R);
    if (rc == 0) rc = park_far_bands(R);
    if (rc == 0) rc = park_far_clusters(R);
    uint64_t open = 0;
    for (size_t x = R->band_lo; x < R->next_commit; x++) {   /* kd-trees of bands only per commit */
        rs__kd_free(R->res[x].bkd);
        R->res[x].bkd = NULL;
        open += R->res[x].bxyz ? R->res[x].bn : 0;
    }
    R->dg.max_band_points = RS_MAX(R->dg.max_band_points, open);
    return rc;
}
