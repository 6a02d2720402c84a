/* stream_tile.c - one tile of a streaming run on a worker thread: core points and halo read back,
 * the core (unchanged), then final splats, the band and the border clusters. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "refine.h"
#include "stream/stream_run.h"

/* ---- one tile on a worker thread ----------------------------------------------------------------- */
/* Room for need points, growing by a quarter (not doubling: a tile's arrays are the budget). */
int rs__pbuf_reserve(pbuf *b, size_t need, int with_normals)
{
    if (need <= b->cap) return 0;
    size_t cap = RS_MAX(RS_MAX(need, b->cap + b->cap / 4), (size_t)256);
    double *x = rs__realloc_array(b->xyz, cap, 3 * sizeof(double));
    if (!x) return RS_ENOMEM;
    b->xyz = x;
    if (with_normals) {
        float *n = rs__realloc_array(b->nrm, cap, 3 * sizeof(float));
        if (!n) return RS_ENOMEM;
        b->nrm = n;
    }
    b->cap = cap;
    return 0;
}

void rs__pbuf_free(pbuf *b)
{
    free(b->xyz);
    free(b->nrm);
    memset(b, 0, sizeof *b);
}

/* Local kNN radii around a tile: the largest kNN radius of the probe points in each cell of a coarse
 * grid over the tile's box. Halo points lie outside the box, so only the cells along the inner faces
 * (those another tile lies behind) are ever read: the support is the core points within two cells of
 * an inner face, the probes the points of every stride-th leaf of its kd-tree (leaf-batched kNN).
 * A radius over a subset of the core is never smaller, so the halo is never narrower for it. A point
 * near the tile takes the radius of the cell it projects to; empty cells take the 99th percentile of
 * all probes. */
#define PROBE_CELLS 24
#define PROBE_STRIDE 8             /* one kd leaf in PROBE_STRIDE is probed ... */
#define PROBE_MIN 4096             /* ... while that leaves at least about this many probe points */

typedef struct probes {
    rs__rmap map;
    double r99;                /* 99th percentile of the probes' radii */
    double wmax;               /* the widest halo any cell asks for */
    double scale;              /* applied to every halo width (below 1 when the halo was too big) */
    size_t cap;                /* most core + halo points */
} probes;

/* The core points of b within two cells of an inner face of box into *sel (3 * *ns coordinates,
 * malloc'd, in b's order). */
static int probe_support(double **sel, size_t *ns, const rs__box *box, const rs__box *bbox, const pbuf *b,
                         double cell)
{
    size_t n = 0;
    for (size_t i = 0; i < b->n; i++) n += rs__inner_face_dist(box, bbox, &b->xyz[3 * i]) <= 2 * cell;
    *sel = rs__malloc_array(n, 3 * sizeof(double));
    if (!*sel) return RS_ENOMEM;
    *ns = 0;
    for (size_t i = 0; i < b->n; i++)
        if (rs__inner_face_dist(box, bbox, &b->xyz[3 * i]) <= 2 * cell)
            memcpy(&(*sel)[3 * (*ns)++], &b->xyz[3 * i], 3 * sizeof(double));
    return 0;
}

static int probes_build(probes *pr, const rs__box *box, const rs__box *bbox, const pbuf *core,
                        const rs_params *p)
{
    rs__kdtree *kd = NULL;
    double *sel = NULL, *d2 = NULL;
    float *all = NULL;
    size_t ns = 0, n = 0;
    int rc = rs__rmap_init(&pr->map, box, PROBE_CELLS);
    if (rc == 0) rc = probe_support(&sel, &ns, box, bbox, core, pr->map.cell);
    if (rc == 0 && ns) {
        d2 = rs__malloc_array(ns, sizeof *d2);
        all = rs__malloc_array(ns, sizeof *all);
        rc = d2 && all ? rs__kd_build(&kd, sel, ns) : RS_ENOMEM;
    }
    size_t leaves = kd ? rs__kd_leaf_count(kd) : 0, k = RS_MIN((size_t)p->k, ns);
    size_t stride = RS_MAX((size_t)1, RS_MIN((size_t)PROBE_STRIDE, ns / PROBE_MIN));
    const uint32_t *perm = kd ? rs__kd_order(kd) : NULL;
    for (size_t l = 0; rc == 0 && l < leaves; l += stride) {
        rs__kd_knn_leaves(kd, k, l, l + 1, NULL, d2, NULL);
        for (size_t t = rs__kd_leaf_first(kd, l); t < rs__kd_leaf_first(kd, l + 1); t++) {
            const double *q = &sel[3 * (size_t)perm[t]];
            all[n] = (float)sqrt(d2[perm[t]]);
            rs__rmap_add(&pr->map, q, all[n++]);
        }
    }
    if (rc == 0 && n) {
        qsort(all, n, sizeof *all, rs__cmp_float);
        pr->r99 = all[(size_t)(0.99 * (double)(n - 1))];
        pr->wmax = rs__halo_width(RS_MAX(pr->r99, rs__rmap_max(&pr->map)), p);
    }
    rs__kd_free(kd);
    free(sel);
    free(d2);
    free(all);
    return rc;
}

/* kNN radius of the core near q. */
static double probes_radius(const probes *pr, const double q[3])
{
    double r = rs__rmap_get(&pr->map, q);
    return r > 0 ? r : pr->r99;
}

/* Append the points of stream st to b; with near != NULL only the halo of box near: points within the
 * halo width of the local kNN radius, the smaller of the tile's side (pr) and twice the sample's
 * estimate on the point's side (theirs). A single width for the tile would be set by its sparsest
 * part and drag a dense neighbour's points in by the million (a statue beside a sparse floor). */
static int read_stream(tjob *j, const pstream *st, pbuf *b, const rs__box *near, const probes *pr,
                       const rs__rmap *theirs)
{
    run *R = j->R;
    const rs_params *p = &R->ctx->params;
    int wn = R->with_normals;
    double wmax = pr ? pr->wmax : 0;
    for (size_t c = 0; c < st->chunk_count; c++) {
        const rs__chunk *ch = &st->chunks[c];
        RS_TRY(rs__pbuf_reserve(b, b->n + ch->count, wn));
        if (!near) {
            RS_TRY(rs__spill_read(R->tiles_spill, &j->coder, ch, &b->xyz[3 * b->n], wn ? &b->nrm[3 * b->n] : NULL));
            b->n += ch->count;
            continue;
        }
        RS_TRY(rs__spill_read(R->tiles_spill, &j->coder, ch, j->tmp_xyz, wn ? j->tmp_nrm : NULL));
        for (size_t i = 0; i < ch->count; i++) {
            const double *q = &j->tmp_xyz[3 * i];
            double d = rs__box_dist(near, q);
            if (d > wmax) continue;
            double r = probes_radius(pr, q), rn = rs__rmap_get(theirs, q);
            if (rn > 0) r = RS_MIN(r, 2.0 * rn);
            if (d > pr->scale * rs__halo_width(r, p)) continue;
            if (b->n == pr->cap) return 1;   /* over the cap: the caller narrows the halo */
            memcpy(&b->xyz[3 * b->n], q, 3 * sizeof(double));
            if (wn) memcpy(&b->nrm[3 * b->n], &j->tmp_nrm[3 * i], 3 * sizeof(float));
            b->n++;
        }
    }
    return 0;
}

/* Core points of tile t, then the halo from the neighbours (tile order) within the largest halo
 * width: their shells, or everything if that width exceeds the shell width. */
static int load_tile(tjob *j, pbuf *b, double *w, uint32_t **adj, size_t *adj_count)
{
    run *R = j->R;
    uint32_t t = j->tile;
    RS_TRY(rs__pbuf_reserve(b, R->streams[2 * t].points + R->streams[2 * t + 1].points, R->with_normals));
    RS_TRY(read_stream(j, &R->streams[2 * t], b, NULL, NULL, NULL));
    RS_TRY(read_stream(j, &R->streams[2 * t + 1], b, NULL, NULL, NULL));
    *w = 0, *adj = NULL, *adj_count = 0;
    if (R->grid.tile_count == 1 || b->n == 0) return 0;
    probes pr;
    memset(&pr, 0, sizeof pr);
    const rs__box *box = rs__grid_box(&R->grid, t);
    int rc = probes_build(&pr, box, &R->bbox, b, &R->ctx->params);
    *w = pr.wmax;
    if (rc == 0) rc = rs__grid_near(&R->grid, box, *w, t, adj, adj_count);
    /* The tile's memory was planned for tile_points * HALO_FACTOR points: where a denser neighbour
     * would exceed that, every halo width shrinks by 0.7 and the halo is read again. */
    size_t core = b->n;
    pr.cap = RS_MAX((size_t)(R->tile_points * HALO_FACTOR), core + core / 8);
    pr.scale = 1.0;
    /* The whole cap at once: growing by copies would fault every page twice (untouched pages cost
     * nothing, the array is mapped). */
    if (rc == 0) rc = rs__pbuf_reserve(b, pr.cap, R->with_normals);
    for (rc = rc < 0 ? rc : 1; rc == 1;) {
        b->n = core;
        rc = 0;
        for (size_t i = 0; rc == 0 && i < *adj_count; i++) {
            uint32_t nb = (*adj)[i];
            if (*w > R->shell_width) rc = read_stream(j, &R->streams[2 * nb], b, box, &pr, &R->smaps[nb]);
            if (rc == 0) rc = read_stream(j, &R->streams[2 * nb + 1], b, box, &pr, &R->smaps[nb]);
        }
        if (rc == 1) pr.scale *= 0.7, j->narrowed++;
    }
    *w = pr.wmax * pr.scale;
    rs__rmap_free(&pr.map);
    return rc;
}

/* 1 if the box of a tile in adj lies within lim of p, a point of tile t. Another tile's box is
 * never nearer than the nearest inner face of t's own box, which settles most points at once. */
static int adj_within(const run *R, uint32_t t, const uint32_t *adj, size_t na, const double p[3], double lim)
{
    if (rs__inner_face_dist(rs__grid_box(&R->grid, t), &R->bbox, p) > lim) return 0;
    for (size_t i = 0; i < na; i++)
        if (rs__box_dist(rs__grid_box(&R->grid, adj[i]), p) <= lim) return 1;
    return 0;
}

/* One block for the arrays of a border cluster of n members touching touch_n tiles. */
int rs__bclus_alloc(bclus *c, uint32_t n, uint32_t touch_n)
{
    memset(c, 0, sizeof *c);
    size_t bytes = (size_t)n * (3 * sizeof(double) + 3 * sizeof(float) + 2 * sizeof(uint32_t)) +
                   (size_t)touch_n * sizeof(uint32_t);
    unsigned char *m = malloc(bytes ? bytes : 1);
    if (!m) return RS_ENOMEM;
    c->mpos = (double *)m;
    c->mnrm = (float *)(m + (size_t)n * 3 * sizeof(double));
    c->tile = (uint32_t *)(m + (size_t)n * (3 * sizeof(double) + 3 * sizeof(float)));
    c->bidx = c->tile + n;
    c->touch = c->bidx + n;
    c->n = n, c->touch_n = touch_n;
    return 0;
}

void rs__bclus_free(bclus *c)
{
    free(c->mpos);
    memset(c, 0, sizeof *c);
}

void rs__tres_free_band(tres *r)
{
    rs__kd_free(r->bkd);
    free(r->bxyz);
    free(r->bnrm);
    free(r->bh);
    free(r->brk);
    r->bkd = NULL, r->bxyz = NULL, r->bnrm = NULL, r->bh = NULL, r->brk = NULL, r->bn = 0;
    r->bparked = r->bstored = 0;
}

void rs__tres_free(tres *r)
{
    free(r->splats);
    for (size_t i = 0; i < r->border_count; i++) rs__bclus_free(&r->border[i]);
    free(r->border);
    rs__tres_free_band(r);
    free(r->adj);
    free(r->parcels);
    memset(r, 0, sizeof *r);
}

/* Tiles of adj whose box lies within the kNN radius rk of some member of the cluster, into out
 * (ascending): the cluster touches them. */
static uint32_t touch_list(const run *R, const uint32_t *adj, size_t na, const float *rk, const double *xyz,
                           const uint32_t *mem, size_t m, uint32_t *out)
{
    uint32_t k = 0;
    for (size_t t = 0; t < na; t++) {
        const rs__box *box = rs__grid_box(&R->grid, adj[t]);
        for (size_t a = 0; a < m; a++)
            if (rs__box_dist(box, &xyz[3 * (size_t)mem[a]]) <= rk[mem[a]]) {
                out[k++] = adj[t];
                break;
            }
    }
    return k;
}

/* Scratch of a tile's classification. */
typedef struct tile_fit {
    const pbuf *b;
    const rs__analysis *a;
    const uint32_t *order, *starts;
    size_t count;
    rs_splat *splats;          /* one per cluster */
    uint8_t *border;           /* per cluster */
    uint32_t *band_of;         /* per core point: band index or UINT32_MAX */
    float *rk;                 /* per core point: kNN radius */
    int fitted;                /* splats already fitted (size control: rs__tile_clusters) */
} tile_fit;

/* kNN radius of every core point: the farthest entry of its kNN row (the adaptive cut only reorders
 * the row). */
static void knn_radii(float *rk, const rs__analysis *a, const double *xyz)
{
    for (size_t i = 0; i < a->core; i++) {
        double m = 0;
        for (size_t e = 0; e < a->k; e++) {
            const double *q = &xyz[3 * (size_t)a->nbr[i * a->k + e]], *p = &xyz[3 * i];
            m = RS_MAX(m, (p[0] - q[0]) * (p[0] - q[0]) + (p[1] - q[1]) * (p[1] - q[1]) + (p[2] - q[2]) * (p[2] - q[2]));
        }
        rk[i] = (float)sqrt(m);
    }
}

/* Fit every cluster of the tile (rs__splat_fit with the tile's kd-tree and halo) and flag those with
 * a member within its kNN radius of a neighbour's box; count fits whose ball leaves the halo. The
 * clusters are independent: chunks of them run on the tile's threads, each with its own scratch and
 * counts, summed in chunk order. */
#define FIT_GRAIN 512

typedef struct fit_job {
    tjob *j;
    tres *r;
    tile_fit *f;
    uint64_t *violations;      /* per chunk */
    int *status;               /* per chunk */
} fit_job;

static void fit_range(void *user, size_t b, size_t e)
{
    fit_job *fj = user;
    tjob *j = fj->j;
    tres *r = fj->r;
    tile_fit *f = fj->f;
    run *R = j->R;
    const rs__box *box = rs__grid_box(&R->grid, j->tile);
    rs__hits hits = {0};
    size_t chunk = b / FIT_GRAIN;
    for (size_t c = b; c < e && fj->status[chunk] == 0; c++) {
        const uint32_t *mem = f->order + f->starts[c];
        size_t m = f->starts[c + 1] - f->starts[c];
        if (!f->fitted)
            fj->status[chunk] = rs__splat_fit(&f->splats[c], f->a->kd, f->b->xyz, f->a->nrm, f->a->h, mem, m,
                                              &R->ctx->params, &hits);
        if (r->adj_count == 0) continue;
        double ctr[3], rho, rk = 0;
        rs__splat_ball(ctr, &rho, f->b->xyz, f->a->h, mem, m);
        for (size_t a = 0; a < m; a++) rk += f->rk[mem[a]] / (double)m;
        if (rho - rs__inner_face_dist(box, &R->bbox, ctr) > rs__halo_width(rk, &R->ctx->params)) fj->violations[chunk]++;
        for (size_t a = 0; a < m && !f->border[c]; a++)
            f->border[c] = (uint8_t)adj_within(R, j->tile, r->adj, r->adj_count, &f->b->xyz[3 * (size_t)mem[a]],
                                               f->rk[mem[a]]);
    }
    rs__hits_free(&hits);
}

static int fit_clusters(tjob *j, tres *r, tile_fit *f)
{
    size_t chunks = f->count / FIT_GRAIN + 1;
    fit_job fj = {j, r, f, rs__calloc_array(chunks, sizeof(uint64_t)), rs__calloc_array(chunks, sizeof(int))};
    int rc = fj.violations && fj.status ? 0 : RS_ENOMEM;
    if (rc == 0) rc = rs__parallel_for(j->wctx.params.threads, f->count, FIT_GRAIN, fit_range, &fj);
    for (size_t c = 0; rc == 0 && c < chunks; c++) {
        rc = fj.status[c];
        r->reach_violations += fj.violations[c];
    }
    free(fj.violations);
    free(fj.status);
    return rc;
}

/* The band: core points within the halo width of a neighbour's box, and every member of a border
 * cluster, with their normals and bandwidths; and its kd-tree. */
static int build_band(tjob *j, tres *r, tile_fit *f)
{
    run *R = j->R;
    size_t core = r->core;
    for (size_t i = 0; i < core; i++)
        f->band_of[i] = (uint32_t)adj_within(R, j->tile, r->adj, r->adj_count, &f->b->xyz[3 * i],
                                             rs__halo_width(f->rk[i], &j->R->ctx->params));
    for (size_t c = 0; c < f->count; c++)
        for (uint32_t m = f->starts[c]; f->border[c] && m < f->starts[c + 1]; m++) f->band_of[f->order[m]] = 1;
    size_t bn = 0;
    for (size_t i = 0; i < core; i++) bn += f->band_of[i];
    r->bxyz = rs__malloc_array(bn, 3 * sizeof(double));
    r->bnrm = rs__malloc_array(bn, 3 * sizeof(float));
    r->bh = rs__malloc_array(bn, sizeof(float));
    r->brk = rs__malloc_array(bn, sizeof(float));
    if (!r->bxyz || !r->bnrm || !r->bh || !r->brk) return RS_ENOMEM;
    for (size_t i = 0; i < core; i++) {
        if (!f->band_of[i]) {
            f->band_of[i] = UINT32_MAX;
            continue;
        }
        memcpy(&r->bxyz[3 * r->bn], &f->b->xyz[3 * i], 3 * sizeof(double));
        memcpy(&r->bnrm[3 * r->bn], &f->a->nrm[3 * i], 3 * sizeof(float));
        r->bh[r->bn] = f->a->h[i];
        r->brk[r->bn] = f->rk[i];
        f->band_of[i] = (uint32_t)r->bn++;
    }
    return 0;
}

/* Border cluster records (members in band indices, their modes, the tentative splat) and the final
 * splats of the other clusters, in cluster order. */
static int split_results(tjob *j, tres *r, tile_fit *f)
{
    run *R = j->R;
    size_t nb = 0, ni = 0;
    for (size_t c = 0; c < f->count; c++) nb += f->border[c];
    r->splats = rs__malloc_array(f->count - nb, sizeof *r->splats);
    r->border = rs__calloc_array(nb, sizeof *r->border);
    uint32_t *touch = rs__malloc_array(r->adj_count, sizeof *touch);
    if (!r->splats || !r->border || !touch) {
        free(touch);
        return RS_ENOMEM;
    }
    for (size_t c = 0; c < f->count; c++) {
        if (!f->border[c]) {
            r->splats[ni++] = f->splats[c];
            continue;
        }
        const uint32_t *mem = f->order + f->starts[c];
        uint32_t m = f->starts[c + 1] - f->starts[c];
        uint32_t tn = touch_list(R, r->adj, r->adj_count, f->rk, f->b->xyz, mem, m, touch);
        bclus *bc = &r->border[r->border_count];
        if (rs__bclus_alloc(bc, m, tn) < 0) {
            free(touch);
            return RS_ENOMEM;
        }
        r->border_count++;
        memcpy(bc->touch, touch, tn * sizeof *touch);
        for (uint32_t a = 0; a < m; a++) {
            bc->tile[a] = j->tile;
            bc->bidx[a] = f->band_of[mem[a]];
            memcpy(&bc->mpos[3 * a], &f->a->mode_pos[3 * (size_t)mem[a]], 3 * sizeof(double));
            memcpy(&bc->mnrm[3 * a], &f->a->mode_nrm[3 * (size_t)mem[a]], 3 * sizeof(float));
        }
        bc->tentative = f->splats[c];
        bc->has_tentative = 1;
    }
    r->splat_count = ni;
    free(touch);
    return 0;
}

/* Quota of tile t under a splat ratio: the rounded cumulative count over the tiles up to t less that
 * up to t - 1, so the quotas add up to round(ratio * points) whatever the tile count. */
static uint64_t tile_quota(const run *R, uint32_t t, double ratio)
{
    uint64_t before = 0;
    for (uint32_t u = 0; u < t; u++) before += R->streams[2 * u].points + R->streams[2 * u + 1].points;
    uint64_t upto = before + R->streams[2 * t].points + R->streams[2 * t + 1].points;
    return (uint64_t)floor(ratio * (double)upto + 0.5) - (uint64_t)floor(ratio * (double)before + 0.5);
}

/* Clusters of the analysed tile: fit, classify, band, records. */
static int finish_tile(tjob *j, tres *r, const pbuf *b, const rs__analysis *a)
{
    size_t core = r->core, count = 0;
    uint32_t *order = rs__malloc_array(core, sizeof *order), *starts = NULL;
    if (!order) return RS_ENOMEM;
    for (size_t i = 0; i < core; i++) order[i] = (uint32_t)i;
    rs_tile tile = {{b->xyz, NULL, b->n}, core};
    rs_splat *fitted = NULL;
    int sized = rs__size_controlled(&j->wctx.params);
    if (j->wctx.params.target_ratio > 0)
        j->wctx.params.target_count = RS_MAX(1, tile_quota(j->R, j->tile, j->wctx.params.target_ratio));
    int rc = sized ? rs__tile_clusters(&j->wctx, &tile, a, order, &starts, &fitted, &count)
                   : rs__tile_cluster(&j->wctx, &tile, a, order, &starts, &count);
    tile_fit f = {b, a, order, starts, count, fitted, NULL, NULL, NULL, sized};
    if (rc == 0) {
        if (!sized) f.splats = rs__malloc_array(count, sizeof *f.splats);
        f.border = rs__calloc_array(count, 1);
        f.band_of = rs__malloc_array(core, sizeof *f.band_of);
        f.rk = rs__malloc_array(core, sizeof *f.rk);
        rc = f.splats && f.border && f.band_of && f.rk ? 0 : RS_ENOMEM;
    }
    if (rc == 0) knn_radii(f.rk, a, b->xyz);
    if (rc == 0) rc = fit_clusters(j, r, &f);
    if (rc == 0 && r->adj_count) rc = build_band(j, r, &f);
    if (rc == 0) rc = split_results(j, r, &f);
    free(f.splats);
    free(f.border);
    free(f.band_of);
    free(f.rk);
    free(order);
    free(starts);
    return rc;
}

/* Reorder b's core [0, core) and halo [core, n) each along a Morton curve (order.c): the stages'
 * neighbour reads then hit the cache whatever order the input came in. */
static int sort_tile(pbuf *b, size_t core, int with_normals)
{
    size_t n = b->n;
    uint32_t *perm = rs__malloc_array(n, sizeof *perm);
    double *xyz = rs__malloc_array(b->cap, 3 * sizeof *xyz);
    float *nrm = with_normals ? rs__malloc_array(b->cap, 3 * sizeof *nrm) : NULL;
    int rc = perm && xyz && (nrm || !with_normals) ? 0 : RS_ENOMEM;
    if (rc == 0) rc = rs__spatial_order(perm, b->xyz, 0, core);
    if (rc == 0) rc = rs__spatial_order(perm + core, b->xyz, core, n);
    for (size_t t = 0; rc == 0 && t < n; t++) {
        memcpy(&xyz[3 * t], &b->xyz[3 * (size_t)perm[t]], 3 * sizeof *xyz);
        if (nrm) memcpy(&nrm[3 * t], &b->nrm[3 * (size_t)perm[t]], 3 * sizeof *nrm);
    }
    if (rc == 0) {
        free(b->xyz), b->xyz = xyz, xyz = NULL;
        if (nrm) free(b->nrm), b->nrm = nrm, nrm = NULL;
    }
    free(perm);
    free(xyz);
    free(nrm);
    return rc;
}

/* Load, analyse and cluster tile j->tile into its result slot. */
static int process_tile(tjob *j, tres *r)
{
    run *R = j->R;
    pbuf b = {0};
    rs__analysis a;
    memset(&a, 0, sizeof a);
    double w = 0;
    int rc = load_tile(j, &b, &w, &r->adj, &r->adj_count);
    r->core = R->streams[2 * j->tile].points + R->streams[2 * j->tile + 1].points;
    r->halo = b.n - r->core;
    r->halo_width = w;
    if (rc == 0 && r->core) rc = sort_tile(&b, r->core, R->with_normals);
    if (rc == 0 && r->core) {
        rs_tile tile = {{b.xyz, R->with_normals ? b.nrm : NULL, b.n}, r->core};
        rc = rs__analyze(&j->wctx, &tile, &a, &r->times);
        double t0 = rs__now();
        if (rc == 0) rc = finish_tile(j, r, &b, &a);
        r->times.clustering += rs__now() - t0;
    }
    rs__analysis_free(&a);
    rs__pbuf_free(&b);
    return rc;
}

void rs__tile_work(uv_work_t *req)
{
    tjob *j = req->data;
    tres *r = &j->R->res[j->tile];
    r->status = process_tile(j, r);
}
