/* stream_commit.c - commits of a streaming run, in tile order on the loop thread: border clusters
 * re-split with the committed neighbours' open ones, splats written, far bands and clusters parked
 * (stream_park.c). The commit state (rs__commit: the next tile, the pending border clusters and the
 * bands they pin) is this file's. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "refine.h"
#include "stream/stream_run.h"

/* ---- commit: border merge and output, in tile order on the loop thread --------------------------- */
/* Move c into the pending list (c is zeroed); its members pin their bands. */
static int pending_push(rs__run *R, rs__bclus *c)
{
    if (rs__grow((void **)&R->commit.pending, &R->commit.pending_cap, R->commit.pending_count + 1, sizeof *R->commit.pending) < 0)
        return RS_ENOMEM;
    for (uint32_t a = 0; a < c->n; a++) R->commit.refs[c->tile[a]]++;
    c->seq = R->commit.next_seq++;
    R->commit.pending[R->commit.pending_count++] = *c;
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
    rs__pbuf p;
    float *h;
    size_t hcap;
    uint32_t *iota;
    size_t iota_cap;
    uint64_t *keys;            /* the members as (tile << 32 | band index), ascending */
    size_t keys_cap;
} support;

static int support_add(support *s, const rs__tile_result *r, uint32_t i)
{
    RS_TRY(rs__pbuf_reserve(&s->p, s->p.n + 1, 1));
    RS_TRY(rs__grow((void **)&s->h, &s->hcap, s->p.n + 1, sizeof *s->h));
    memcpy(&s->p.xyz[3 * s->p.n], &r->band.xyz[3 * (size_t)i], 3 * sizeof(double));
    memcpy(&s->p.nrm[3 * s->p.n], &r->band.nrm[3 * (size_t)i], 3 * sizeof(float));
    s->h[s->p.n++] = r->band.h[i];
    return 0;
}

/* The kd-tree of tile x's band, built on first use in a commit (NULL if the band is empty or memory
 * is short). */
static const rs__kdtree *band_kd(rs__run *R, uint32_t x)
{
    rs__tile_result *r = &R->tiles.res[x];
    if (!r->band.kd && r->band.n && rs__kd_build(&r->band.kd, r->band.xyz, r->band.n) < 0) r->band.kd = NULL;
    return r->band.kd;
}

static int cmp_u64(const void *a, const void *b)
{
    uint64_t x = *(const uint64_t *)a, y = *(const uint64_t *)b;
    return (x > y) - (x < y);
}

/* 1 if (tile, bidx) is one of the m members of s->keys. */
static int is_member(const support *s, uint32_t m, uint32_t tile, uint32_t bidx)
{
    uint64_t key = (uint64_t)tile << 32 | bidx;
    return bsearch(&key, s->keys, m, sizeof *s->keys, cmp_u64) != NULL;
}

/* Move support points [b, e) by sign * the grid's origin: exact both ways (rs__grid_origin). */
static void support_shift(support *s, const rs__grid *g, size_t b, size_t e, double sign)
{
    for (size_t i = b; i < e; i++)
        for (int d = 0; d < 3; d++) s->p.xyz[3 * i + d] += sign * g->origin[d];
}

/* Splat of the members (tile[a], bidx[a]) fitted over the bands of their tiles: the members, then the
 * other band points within 1.5 times the fit radius of their centroid. The fit runs on the support
 * relative to the grid's origin (as a tile's stages run relative to the tile's), so a translated
 * cloud gets the same border splats, translated. */
static int fit_merged(rs__run *R, support *s, const uint32_t *tile, const uint32_t *bidx, uint32_t m,
                      rs_splat *out)
{
    const rs__grid *g = &R->part.grid;
    s->p.n = 0;
    RS_TRY(rs__grow((void **)&s->iota, &s->iota_cap, m, sizeof *s->iota));
    RS_TRY(rs__grow((void **)&s->keys, &s->keys_cap, m, sizeof *s->keys));
    for (uint32_t a = 0; a < m; a++) {
        s->iota[a] = a;
        s->keys[a] = (uint64_t)tile[a] << 32 | bidx[a];
        RS_TRY(support_add(s, &R->tiles.res[tile[a]], bidx[a]));
    }
    qsort(s->keys, m, sizeof *s->keys, cmp_u64);
    support_shift(s, g, 0, m, -1);
    double c[3], rho;
    rs__splat_ball(c, &rho, s->p.xyz, s->h, s->iota, m);
    for (int d = 0; d < 3; d++) c[d] += g->origin[d];   /* the bands' kd-trees are in the input's coordinates */
    for (uint32_t a = 1; a < m; a++) {   /* tiles may disagree on the sign of the normals */
        float *n = &s->p.nrm[3 * a], *n0 = s->p.nrm;
        if (n[0] * n0[0] + n[1] * n0[1] + n[2] * n0[2] < 0) n[0] = -n[0], n[1] = -n[1], n[2] = -n[2];
    }
    for (uint32_t a = 0; a < m; a++) {
        if (has_tile(tile, a, tile[a])) continue;   /* each tile's band once */
        const rs__tile_result *r = &R->tiles.res[tile[a]];
        const rs__kdtree *bkd = band_kd(R, tile[a]);
        if (!bkd) continue;   /* out of memory: fit over the members alone */
        RS_TRY(rs__kd_radius(bkd, c, 1.5 * rho, &R->commit.hits));
        size_t added = s->p.n;
        for (size_t q = 0; q < R->commit.hits.count; q++)
            if (!is_member(s, m, tile[a], R->commit.hits.idx[q])) RS_TRY(support_add(s, r, R->commit.hits.idx[q]));
        support_shift(s, g, added, s->p.n, -1);
    }
    rs__kdtree *kd = NULL;
    rs__hits hits = {0};
    int rc = rs__kd_build(&kd, s->p.xyz, s->p.n);
    if (rc == 0) rc = rs__splat_fit(out, kd, s->p.xyz, s->p.nrm, s->h, s->iota, m, &R->ctx->params, &hits);
    for (int d = 0; rc == 0 && d < 3; d++) out->center[d] += g->origin[d];
    rs__hits_free(&hits);
    rs__kd_free(kd);
    R->dg.merged_clusters++;
    return rc;
}

/* Uncommitted tiles (> t) that member (tile, bidx) touches, merged into the ascending set v[0..*n). */
static void add_touches(const rs__run *R, uint32_t t, uint32_t tile, uint32_t bidx, uint32_t *v, uint32_t *n)
{
    const rs__tile_result *r = &R->tiles.res[tile];
    const double *p = &r->band.xyz[3 * (size_t)bidx];
    for (size_t i = 0; i < r->adj_count; i++) {
        uint32_t nb = r->adj[i];
        if (nb <= t || has_tile(v, *n, nb) || rs__box_dist(rs__grid_box(&R->part.grid, nb), p) > r->band.rk[bidx]) continue;
        uint32_t k = (*n)++;
        while (k > 0 && v[k - 1] > nb) v[k] = v[k - 1], k--;
        v[k] = nb;
    }
}

typedef struct group {         /* the border clusters re-split at one commit */
    rs__bclus *src;
    size_t count, cap;
    double *pos;
    float *nrm;
    double *w, *xyz;           /* per member: split weight and position (relative to the grid's origin) */
    float *rk;                 /* per member: kNN radius */
    uint32_t *tile, *bidx, *origin, *order, *touch;
    uint32_t *cls;             /* per member: class key from its band row, or NULL (no classification) */
    size_t n;
} group;

static void group_free(group *g)
{
    for (size_t i = 0; i < g->count; i++) rs__bclus_free(&g->src[i]);
    free(g->src);
    free(g->pos);
    free(g->nrm);
    free(g->w);
    free(g->xyz);
    free(g->rk);
    free(g->tile);
    free(g->bidx);
    free(g->origin);
    free(g->order);
    free(g->touch);
    free(g->cls);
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

/* The class key of every member of the group from its band row, where the rows hold a classification
 * (g->cls stays NULL otherwise): the re-split then keeps the clusters class-pure, as the tiles did. */
static int group_classes(const rs__run *R, group *g)
{
    const rs_attr_schema *s = &R->part.attr;
    int a = rs__attr_class_index(s);
    if (a < 0 || !g->n) return 0;
    g->cls = rs__malloc_array(g->n, sizeof *g->cls);
    if (!g->cls) return RS_ENOMEM;
    for (size_t i = 0; i < g->n; i++)
        g->cls[i] = rs__attr_class_key(s, R->tiles.res[g->tile[i]].band.attr + (size_t)g->bidx[i] * s->stride, a);
    return 0;
}

/* Flatten the group's clusters into mode arrays for rs__split_modes. */
static int group_flatten(const rs__run *R, group *g)
{
    size_t touch_cap = 0;
    for (size_t i = 0; i < g->count; i++) g->n += g->src[i].n;
    g->pos = rs__malloc_array(g->n, 3 * sizeof(double));
    g->nrm = rs__malloc_array(g->n, 3 * sizeof(float));
    g->tile = rs__malloc_array(g->n, sizeof(uint32_t));
    g->bidx = rs__malloc_array(g->n, sizeof(uint32_t));
    g->origin = rs__malloc_array(g->n, sizeof(uint32_t));
    g->order = rs__malloc_array(g->n, sizeof(uint32_t));
    g->w = rs__malloc_array(g->n, sizeof(double));
    g->xyz = rs__malloc_array(g->n, 3 * sizeof(double));
    g->rk = rs__malloc_array(g->n, sizeof(float));
    if (!g->pos || !g->nrm || !g->tile || !g->bidx || !g->origin || !g->order || !g->w || !g->xyz || !g->rk)
        return RS_ENOMEM;
    size_t k = 0;
    for (size_t i = 0; i < g->count; i++) {
        const rs__bclus *c = &g->src[i];
        memcpy(&g->pos[3 * k], c->mpos, 3 * sizeof(double) * c->n);
        memcpy(&g->nrm[3 * k], c->mnrm, 3 * sizeof(float) * c->n);
        memcpy(&g->tile[k], c->tile, sizeof(uint32_t) * c->n);
        memcpy(&g->bidx[k], c->bidx, sizeof(uint32_t) * c->n);
        for (uint32_t a = 0; a < c->n; a++, k++) g->origin[k] = (uint32_t)i, g->order[k] = (uint32_t)k;
        for (uint32_t a = 0; a < c->n; a++) touch_cap += R->tiles.res[c->tile[a]].adj_count;
    }
    /* the orientation vote and the re-split run on the modes relative to the grid's origin (exact;
     * settle_cluster moves the pending ones back) */
    for (size_t i = 0; i < g->n; i++) {
        const rs__band *b = &R->tiles.res[g->tile[i]].band;
        g->w[i] = b->w[g->bidx[i]], g->rk[i] = b->rk[g->bidx[i]];
        for (int d = 0; d < 3; d++) {
            g->pos[3 * i + d] -= R->part.grid.origin[d];
            g->xyz[3 * i + d] = b->xyz[3 * (size_t)g->bidx[i] + d] - R->part.grid.origin[d];
        }
    }
    g->touch = rs__malloc_array(RS_MIN(touch_cap, R->part.grid.tile_count), sizeof(uint32_t));
    if (!g->touch) return RS_ENOMEM;
    RS_TRY(group_classes(R, g));
    return R->part.with_normals ? 0 : orient_group(g);
}

/* The attribute row of a final border cluster: the reduction of its members' rows in their bands. */
static int merged_attrs(const rs__run *R, const uint32_t *tile, const uint32_t *bidx, uint32_t m, unsigned char *out)
{
    const rs_attr_schema *s = &R->part.attr;
    const unsigned char **rows = rs__malloc_array(RS_MAX(m, 1u), sizeof *rows);
    double *scratch = rs__malloc_array(RS_MAX(m, 1u), sizeof *scratch);
    int rc = rows && scratch ? 0 : RS_ENOMEM;
    for (uint32_t a = 0; rc == 0 && a < m; a++) rows[a] = R->tiles.res[tile[a]].band.attr + (size_t)bidx[a] * s->stride;
    if (rc == 0) rs__attr_reduce(s, out, rows, m, scratch);
    free(rows);
    free(scratch);
    return rc;
}

/* One cluster of the re-split: final (written to *out, its attribute row to out_attr if not NULL) if
 * it touches no uncommitted tile, else pending again. Unchanged clusters keep the splat fitted in
 * their tile. */
static int settle_cluster(rs__run *R, uint32_t t, group *g, const uint32_t *mem, uint32_t m, support *s,
                          rs_splat *out, unsigned char *out_attr, int *final)
{
    uint32_t o = g->origin[mem[0]], tn = 0;
    int same = m == g->src[o].n;
    for (uint32_t a = 0; a < m; a++) {
        same = same && g->origin[mem[a]] == o;
        add_touches(R, t, g->tile[mem[a]], g->bidx[mem[a]], g->touch, &tn);
    }
    const rs__bclus *src = &g->src[o];
    uint32_t *mt = rs__malloc_array(m, sizeof *mt), *mb = rs__malloc_array(m, sizeof *mb);
    int rc = mt && mb ? 0 : RS_ENOMEM;
    for (uint32_t a = 0; rc == 0 && a < m; a++) mt[a] = g->tile[mem[a]], mb[a] = g->bidx[mem[a]];
    *final = tn == 0;
    if (rc == 0 && tn == 0) {
        if (same && src->has_tentative) *out = src->tentative;
        else rc = fit_merged(R, s, mt, mb, m, out);
        if (rc == 0 && out_attr) rc = merged_attrs(R, mt, mb, m, out_attr);
    } else if (rc == 0) {
        rs__bclus c;
        rc = rs__bclus_alloc(&c, m, tn);
        if (rc == 0) {
            memcpy(c.tile, mt, m * sizeof *mt);
            memcpy(c.bidx, mb, m * sizeof *mb);
            memcpy(c.touch, g->touch, tn * sizeof *c.touch);
            for (uint32_t a = 0; a < m; a++) {
                for (int d = 0; d < 3; d++) c.mpos[3 * a + d] = g->pos[3 * (size_t)mem[a] + d] + R->part.grid.origin[d];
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

/* Re-split the group with the core's splitting criteria; write the clusters that are final. */
/* Under a maximum error (size control): split again every final cluster of the re-split with a
 * member farther than the bound from the disc it will get (its tile's splat if unchanged, else the
 * merged fit), until none is; the tiles bounded their own clusters the same way (refine.c). */
static int bound_group(rs__run *R, uint32_t t, group *g, uint32_t **starts, size_t *count, support *s)
{
    rs_params p = R->ctx->params;
    rs__params_for_tiles(&p, R->part.points, R->diagonal);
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
                over[c] = rs__splat_disc_dist(&sp, &R->tiles.res[mt[a]].band.xyz[3 * (size_t)mb[a]]) > p.max_error;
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

static int resplit_group(rs__run *R, uint32_t t, group *g)
{
    uint32_t *starts = NULL;
    size_t count = 0, nout = 0;
    support s;
    memset(&s, 0, sizeof s);
    RS_TRY(group_flatten(R, g));
    /* Size control: the union re-split into as many clusters as came in (each came in class-pure, so
     * the union holds at most that many classes), by the tiles' weight mass and stretch. */
    rs__quota_in in = {g->w, g->xyz, g->rk, R->ctx->params.k, NULL, g->cls};
    RS_TRY(rs__split_modes(g->order, g->n, g->pos, g->nrm, &R->ctx->params, g->count, &in, &starts, &count));
    int rc = rs__size_controlled(&R->ctx->params) ? bound_group(R, t, g, &starts, &count, &s) : 0;
    size_t stride = R->part.attr.stride;
    rs_splat *out = rc == 0 ? rs__malloc_array(count, sizeof *out) : NULL;
    unsigned char *out_attr = rc == 0 && stride ? rs__malloc_array(RS_MAX(count, (size_t)1), stride) : NULL;
    if (rc == 0 && (!out || (stride && !out_attr))) rc = RS_ENOMEM;
    for (size_t c = 0; rc == 0 && c < count; c++) {
        int final = 0;
        rc = settle_cluster(R, t, g, g->order + starts[c], starts[c + 1] - starts[c], &s, &out[nout],
                            out_attr ? out_attr + nout * stride : NULL, &final);
        nout += (size_t)final;
    }
    if (rc == 0 && nout && R->w) rc = rs_writer_splats_attrs(R->w, out, out_attr, nout);
    R->st.splats_out += nout;
    free(out);
    free(out_attr);
    free(starts);
    rs__pbuf_free(&s.p);
    free(s.h);
    free(s.iota);
    free(s.keys);
    return rc;
}

/* Move the pending clusters that touch t, and t's border clusters that touch a committed tile, into
 * the group; t's other border clusters become pending. */
static int gather_group(rs__run *R, uint32_t t, group *g)
{
    rs__tile_result *r = &R->tiles.res[t];
    size_t keep = 0, i = 0;
    int rc = 0;
    for (; i < R->commit.pending_count; i++) {
        rs__bclus *c = &R->commit.pending[i];
        if (!has_tile(c->touch, c->touch_n, t)) {
            R->commit.pending[keep++] = *c;
            continue;
        }
        if ((rc = rs__grow((void **)&g->src, &g->cap, g->count + 1, sizeof *g->src)) < 0) break;
        for (uint32_t a = 0; a < c->n; a++) R->commit.refs[c->tile[a]]--;
        g->src[g->count++] = *c;
    }
    for (; i < R->commit.pending_count; i++) R->commit.pending[keep++] = R->commit.pending[i];   /* after a failure */
    R->commit.pending_count = keep;
    RS_TRY(rc);
    for (size_t b = 0; b < r->border_count; b++) {
        rs__bclus *c = &r->border[b];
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
static int shrink_band(rs__run *R, uint32_t t)
{
    rs__tile_result *r = &R->tiles.res[t];
    if (!r->band.xyz) return 0;
    uint32_t *map = rs__calloc_array(r->band.n, sizeof *map);
    if (!map) return RS_ENOMEM;
    for (size_t c = 0; c < R->commit.pending_count; c++)
        for (uint32_t a = 0; a < R->commit.pending[c].n; a++)
            if (R->commit.pending[c].tile[a] == t) map[R->commit.pending[c].bidx[a]] = 1;
    size_t k = 0;
    for (size_t i = 0; i < r->band.n; i++) {
        for (size_t e = 0; !map[i] && e < r->adj_count; e++)
            map[i] = r->adj[e] > t && rs__box_dist(rs__grid_box(&R->part.grid, r->adj[e]), &r->band.xyz[3 * i]) <=
                                          rs__halo_width(r->band.rk[i], &R->ctx->params);
        if (!map[i]) {
            map[i] = UINT32_MAX;
            continue;
        }
        memmove(&r->band.xyz[3 * k], &r->band.xyz[3 * i], 3 * sizeof(double));
        memmove(&r->band.nrm[3 * k], &r->band.nrm[3 * i], 3 * sizeof(float));
        r->band.h[k] = r->band.h[i], r->band.rk[k] = r->band.rk[i], r->band.w[k] = r->band.w[i];
        if (r->band.attr) memmove(r->band.attr + k * R->part.attr.stride, r->band.attr + i * R->part.attr.stride, R->part.attr.stride);
        map[i] = (uint32_t)k++;
    }
    for (size_t c = 0; c < R->commit.pending_count; c++)
        for (uint32_t a = 0; a < R->commit.pending[c].n; a++)
            if (R->commit.pending[c].tile[a] == t) R->commit.pending[c].bidx[a] = map[R->commit.pending[c].bidx[a]];
    free(map);
    rs__kd_free(r->band.kd);
    r->band.kd = NULL;
    r->band.n = k;
    if (k == 0) return 0;
    double *x = rs__realloc_array(r->band.xyz, k, 3 * sizeof(double));
    float *n = rs__realloc_array(r->band.nrm, k, 3 * sizeof(float));
    float *h = rs__realloc_array(r->band.h, k, sizeof(float)), *q = rs__realloc_array(r->band.rk, k, sizeof(float));
    float *wk = rs__realloc_array(r->band.w, k, sizeof(float));
    if (x) r->band.xyz = x;
    if (n) r->band.nrm = n;
    if (h) r->band.h = h;
    if (q) r->band.rk = q;
    if (wk) r->band.w = wk;
    if (r->band.attr) {
        unsigned char *a = rs__realloc_array(r->band.attr, k, R->part.attr.stride);
        if (a) r->band.attr = a;
    }
    return 0;
}

/* Free the bands no open border needs any more: those of committed tiles holding no member of a
 * pending cluster. (A tile's border clusters stay pending until every neighbour they touch has
 * committed, so a neighbour still finds the band for its orientation vote.) */
static void sweep_bands(rs__run *R)
{
    for (size_t x = R->commit.band_lo; x < R->commit.next; x++) {
        rs__tile_result *r = &R->tiles.res[x];
        if (!r->band.xyz && !r->adj) {
            if (x == R->commit.band_lo) R->commit.band_lo++;
            continue;
        }
        if (R->commit.refs[x]) continue;
        rs__band_free(&r->band);
        rs__park_forget_band(&R->park, (uint32_t)x);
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
static void orient_tile(rs__run *R, uint32_t t)
{
    rs__tile_result *r = &R->tiles.res[t];
    double vote = 0;
    size_t stride = RS_MAX((size_t)1, r->band.n / VOTE_POINTS);
    for (size_t i = 0; i < r->adj_count; i++) {
        const rs__tile_result *o = &R->tiles.res[r->adj[i]];
        const rs__kdtree *bkd = r->adj[i] < t && o->band.xyz ? band_kd(R, r->adj[i]) : NULL;
        if (!bkd) continue;
        const rs__box *box = rs__grid_box(&R->part.grid, r->adj[i]);
        for (size_t p = 0; p < r->band.n; p += stride) {
            const double *x = &r->band.xyz[3 * p];
            double lim = 2.0 * r->band.rk[p], d2;
            uint32_t q;
            if (rs__box_dist(box, x) > lim || !rs__kd_knn(bkd, x, 1, &q, &d2) || d2 > lim * lim) continue;
            const float *a = &r->band.nrm[3 * p], *b = &o->band.nrm[3 * (size_t)q];
            vote += a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        }
    }
    if (vote >= 0) return;
    for (size_t i = 0; i < r->splat_count; i++) flip_splat(&r->splats[i]);
    for (size_t i = 0; i < 3 * r->band.n; i++) r->band.nrm[i] = -r->band.nrm[i];
    for (size_t c = 0; c < r->border_count; c++) {
        rs__bclus *b = &r->border[c];
        for (size_t i = 0; i < 3 * (size_t)b->n; i++) b->mnrm[i] = -b->mnrm[i];
        flip_splat(&b->tentative);
    }
}

/* Every band commit t may read: its committed neighbours' (orientation vote) and those of the member
 * tiles of the pending clusters that touch t (re-split, touches, fits). */
static int load_commit_bands(rs__run *R, uint32_t t)
{
    RS_TRY(rs__park_parcels_load(R, t));
    const rs__tile_result *r = &R->tiles.res[t];
    for (size_t i = 0; i < r->adj_count && r->adj[i] < t; i++) RS_TRY(rs__park_band_load(R, r->adj[i]));
    for (size_t c = 0; c < R->commit.pending_count; c++) {
        const rs__bclus *b = &R->commit.pending[c];
        if (!has_tile(b->touch, b->touch_n, t)) continue;
        for (uint32_t a = 0; a < b->n; a++) RS_TRY(rs__park_band_load(R, b->tile[a]));
    }
    return 0;
}

/* Commit tile t: its final splats, then the border merge with the committed neighbours. */
int rs__commit_tile(rs__run *R, uint32_t t)
{
    rs__tile_result *r = &R->tiles.res[t];
    group g;
    memset(&g, 0, sizeof g);
    int rc = load_commit_bands(R, t);
    if (rc == 0 && !R->part.with_normals) orient_tile(R, t);
    if (rc == 0 && r->splat_count && R->w) rc = rs_writer_splats_attrs(R->w, r->splats, r->splat_attr, r->splat_count);
    R->st.splats_out += r->splat_count;
    free(r->splats);
    free(r->splat_attr);
    r->splats = NULL, r->splat_attr = NULL;
    if (rc == 0) rc = gather_group(R, t, &g);
    for (size_t i = 0; i < r->border_count; i++) rs__bclus_free(&r->border[i]);   /* moved ones are zeroed */
    free(r->border);
    r->border = NULL, r->border_count = 0;
    if (rc == 0 && g.count) rc = resplit_group(R, t, &g);
    group_free(&g);
    R->commit.next = t + 1;
    if (rc == 0) rc = shrink_band(R, t);
    sweep_bands(R);
    if (rc == 0) rc = rs__park_far(R);
    /* Band kd-trees for the next commits within R->kd_keep_points (the budget's slack), the others
     * freed: a band does not change after its commit (shrink_band and parking free its tree), and
     * each commit queries its committed neighbours' bands again. */
    uint64_t open = 0;
    double kept = 0;
    for (size_t x = R->commit.band_lo; x < R->commit.next; x++) {
        rs__band *b = &R->tiles.res[x].band;
        if (b->kd && b->xyz && kept + (double)b->n <= R->kd_keep_points) {
            kept += (double)b->n;
        } else {
            rs__kd_free(b->kd);
            b->kd = NULL;
        }
        open += b->xyz ? b->n : 0;
    }
    R->dg.max_band_points = RS_MAX(R->dg.max_band_points, open);
    return rc;
}

/* ---- commit state ------------------------------------------------------------------------------- */
int rs__commit_init(rs__commit *C, size_t tiles)
{
    memset(C, 0, sizeof *C);
    C->refs = rs__calloc_array(tiles, sizeof *C->refs);
    return C->refs ? 0 : RS_ENOMEM;
}

void rs__commit_free(rs__commit *C)
{
    for (size_t i = 0; i < C->pending_count; i++) rs__bclus_free(&C->pending[i]);
    free(C->pending);
    free(C->refs);
    rs__hits_free(&C->hits);
    memset(C, 0, sizeof *C);
}
