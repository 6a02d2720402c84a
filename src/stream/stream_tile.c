/* stream_tile.c - one tile of a streaming run on a worker thread: core points and halo read back,
 * the tile pipeline (pipeline.c), then final splats, the band and the border clusters. The tile state
 * (rs__tiles: the results and the workers' buffers) is this file's. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "stream/stream_run.h"

typedef struct tile_job {      /* tile `tile` of run R on worker w */
    rs__run *R;
    rs__tile_worker *w;
    uint32_t tile;
} tile_job;

/* ---- one tile on a worker thread ----------------------------------------------------------------- */
/* Room for need points, growing by a quarter (not doubling: a tile's arrays are the budget). */
int rs__pbuf_reserve(rs__pbuf *b, size_t need, int with_normals)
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

void rs__pbuf_free(rs__pbuf *b)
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
    size_t cap;                /* most core + halo points */
} probes;

/* The core points of b within two cells of an inner face of box into *sel (3 * *ns coordinates,
 * malloc'd, in b's order). */
static int probe_support(double **sel, size_t *ns, const rs__box *box, const rs__box *bbox, const rs__pbuf *b,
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

static int probes_build(probes *pr, const rs__box *box, const rs__box *bbox, const rs__pbuf *core,
                        const rs_params *p, volatile const int *cancel)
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
        rc = d2 && all ? rs__kd_build_in(&kd, sel, ns, NULL, cancel) : RS_ENOMEM;
    }
    size_t leaves = kd ? rs__kd_leaf_count(kd) : 0, k = RS_MIN((size_t)p->k, ns);
    size_t stride = RS_MAX((size_t)1, RS_MIN((size_t)PROBE_STRIDE, ns / PROBE_MIN));
    const uint32_t *perm = kd ? rs__kd_order(kd) : NULL;
    for (size_t l = 0; rc == 0 && l < leaves; l += stride) {
        if (l % (256 * stride) == 0 && cancel && *cancel) rc = RS_EINTERRUPTED;
        if (rc < 0) break;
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

/* Append the core points of stream st to b, with their attribute rows into attr (rows for the points
 * from b->n on; NULL: none). */
static int read_core(tile_job *j, const rs__pstream *st, rs__pbuf *b, unsigned char *attr)
{
    rs__run *R = j->R;
    int wn = R->part.with_normals;
    for (size_t c = 0; c < st->chunk_count; c++) {
        const rs__chunk *ch = &st->chunks[c];
        if (rs__cancelled(&j->w->wctx)) return RS_EINTERRUPTED;
        RS_TRY(rs__pbuf_reserve(b, b->n + ch->count, wn));
        RS_TRY(rs__spill_read_attrs(R->part.tiles_spill, &j->w->coder, ch, &b->xyz[3 * b->n], wn ? &b->nrm[3 * b->n] : NULL,
                                    attr));
        b->n += ch->count;
        if (attr) attr += (size_t)ch->count * R->part.attr.stride;
    }
    return 0;
}

/* The halo of a tile: the neighbours' points within the halo width of the local kNN radius, the
 * smaller of the tile's side (the probes) and twice the sample's estimate on the point's side. A
 * single width for the tile would be set by its sparsest part and drag a dense neighbour's points
 * in by the million (a statue beside a sparse floor). Where the halo exceeds the tile's plan every
 * width shrinks by HALO_NARROW, as often as it takes: the read at scale 1 counts, per scale level,
 * the points taken at that level but not at the next, which gives the level at once, and a second
 * read takes the points of that level (rather than one read per level). */
#define HALO_NARROW 0.7

typedef struct halo_read {
    const rs__box *box;        /* the tile's */
    const probes *pr;
    double *scales;            /* scales[l] = HALO_NARROW^l by repeated products, to the last that changes */
    size_t levels;
    size_t level;              /* the scale being read */
    uint64_t *hist;            /* per level: points taken at it but not at the next (first read), or NULL */
    int32_t *deepest;          /* per chunk of the neighbours' streams (adj order, interior then shell):
                                  the deepest level of a point taken from it in the first read, or -1 */
    uint64_t over;             /* points taken beyond the cap, not stored */
    int grow;                  /* take points beyond the cap (at the last level, where narrowing ends) */
} halo_read;

static int halo_read_init(halo_read *h, const rs__box *box, const probes *pr)
{
    memset(h, 0, sizeof *h);
    h->box = box, h->pr = pr;
    size_t n = 1;
    for (double s = 1.0; s * HALO_NARROW != s; s *= HALO_NARROW) n++;   /* the products end at 0 or the least subnormal */
    h->scales = rs__malloc_array(n, sizeof *h->scales);
    h->hist = rs__calloc_array(n, sizeof *h->hist);
    if (!h->scales || !h->hist) return RS_ENOMEM;
    h->scales[0] = 1.0;
    for (h->levels = 0; h->levels + 1 < n; h->levels++) h->scales[h->levels + 1] = h->scales[h->levels] * HALO_NARROW;
    return 0;
}

static void halo_read_free(halo_read *h)
{
    free(h->scales);
    free(h->hist);
    free(h->deepest);
}

/* Halo width for the point q of a neighbour whose sample radii are theirs (at scale 1). */
static double point_width(const probes *pr, const rs__rmap *theirs, const double q[3], const rs_params *p)
{
    double r = probes_radius(pr, q), rn = rs__rmap_get(theirs, q);
    if (rn > 0) r = RS_MIN(r, 2.0 * rn);
    return rs__halo_width(r, p);
}

/* A bound on the distance from the tile's box of every point of neighbour nb that the halo takes at
 * the current level: such a point lies within scale * wmax of the box, so its radii come from the
 * cells of the probes' map and of nb's sample map over that part of nb's box. A neighbour farther
 * than this gives nothing, and its interior nothing unless this exceeds the shell width. */
static double neighbour_width(const rs__run *R, const halo_read *h, uint32_t nb)
{
    const probes *pr = h->pr;
    const rs__box *nbox = rs__grid_box(&R->part.grid, nb);
    double s = h->scales[h->level], e = s * pr->wmax;
    rs__box region;
    for (int d = 0; d < 3; d++) {
        region.lo[d] = RS_MAX(nbox->lo[d], h->box->lo[d] - e);
        region.hi[d] = RS_MIN(nbox->hi[d], h->box->hi[d] + e);
    }
    int empty_pr, empty_nb;
    double rp = rs__rmap_region_max(&pr->map, &region, &empty_pr);
    if (empty_pr) rp = RS_MAX(rp, pr->r99);   /* probes_radius's fallback */
    double rn = rs__rmap_region_max(&R->part.smaps[nb], &region, &empty_nb);
    double r = empty_nb ? rp : RS_MIN(rp, 2.0 * rn);
    return RS_MIN(pr->wmax, s * rs__halo_width(r, &R->ctx->params));
}

/* Append the points of neighbour stream st (sample radii theirs, chunks from h->deepest[slot] on)
 * that the halo takes at h's level to b, up to the cap; count the others in h->over and, on the first
 * read, every point's deepest level in h->hist and every chunk's in h->deepest. Later reads skip the
 * chunks that gave no point at their level. lim (neighbour_width) bounds the distance of the points
 * taken, so a point farther along one axis is passed over at once. */
static int read_halo(tile_job *j, const rs__pstream *st, rs__pbuf *b, halo_read *h, const rs__rmap *theirs, size_t slot,
                     double lim)
{
    rs__run *R = j->R;
    const rs_params *p = &R->ctx->params;
    const probes *pr = h->pr;
    int wn = R->part.with_normals;
    double s = h->scales[h->level];
    for (size_t c = 0; c < st->chunk_count; c++) {
        const rs__chunk *ch = &st->chunks[c];
        int32_t *deep = &h->deepest[slot + c];
        if (!h->hist && *deep < (int32_t)h->level) continue;
        if (rs__cancelled(&j->w->wctx)) return RS_EINTERRUPTED;
        RS_TRY(rs__spill_read(R->part.tiles_spill, &j->w->coder, ch, j->w->tmp_xyz, wn ? j->w->tmp_nrm : NULL));
        for (size_t i = 0; i < ch->count; i++) {
            const double *q = &j->w->tmp_xyz[3 * i];
            const rs__box *x = h->box;   /* the box distance is at least each axis's gap (where its square
                                            does not underflow: lim > 1e-150) */
            if (lim > 1e-150 && (x->lo[0] - q[0] > lim || q[0] - x->hi[0] > lim || x->lo[1] - q[1] > lim || q[1] - x->hi[1] > lim ||
                x->lo[2] - q[2] > lim || q[2] - x->hi[2] > lim))
                continue;
            double d = rs__box_dist(h->box, q);
            if (d > lim) continue;   /* lim <= wmax */
            double hw = point_width(pr, theirs, q, p);
            if (d > s * hw) continue;
            if (h->hist) {
                size_t l = h->level;
                while (l < h->levels && !(d > h->scales[l + 1] * hw)) l++;
                h->hist[l]++;
                *deep = RS_MAX(*deep, (int32_t)l);
            }
            if (b->n >= pr->cap && !h->grow) {
                h->over++;
                continue;
            }
            if (b->n == b->cap) RS_TRY(rs__pbuf_reserve(b, b->n + 1, wn));
            memcpy(&b->xyz[3 * b->n], q, 3 * sizeof(double));
            if (wn) memcpy(&b->nrm[3 * b->n], &j->w->tmp_nrm[3 * i], 3 * sizeof(float));
            b->n++;
        }
    }
    return 0;
}

/* One read of the halo at h's level from the neighbours adj (tile order), after the core points:
 * the interior of a neighbour if a point of it may be taken, then its shell. */
static int halo_pass(tile_job *j, rs__pbuf *b, size_t core, halo_read *h, const uint32_t *adj, size_t adj_count)
{
    rs__run *R = j->R;
    const rs__pstream *st = R->part.streams;
    b->n = core;
    h->over = 0;
    if (!h->deepest) {
        size_t chunks = 0;
        for (size_t i = 0; i < adj_count; i++) chunks += st[2 * adj[i]].chunk_count + st[2 * adj[i] + 1].chunk_count;
        if (!(h->deepest = rs__malloc_array(RS_MAX(chunks, (size_t)1), sizeof *h->deepest))) return RS_ENOMEM;
        for (size_t c = 0; c < chunks; c++) h->deepest[c] = -1;
    }
    for (size_t i = 0, slot = 0; i < adj_count; i++) {
        uint32_t nb = adj[i];
        size_t ni = st[2 * nb].chunk_count, ns = st[2 * nb + 1].chunk_count;
        double wn = neighbour_width(R, h, nb);
        if (rs__box_gap(h->box, rs__grid_box(&R->part.grid, nb)) <= wn) {
            if (wn > R->part.shell_width) RS_TRY(read_halo(j, &st[2 * nb], b, h, &R->part.smaps[nb], slot, wn));
            RS_TRY(read_halo(j, &st[2 * nb + 1], b, h, &R->part.smaps[nb], slot + ni, wn));
        }
        slot += ni + ns;
    }
    return 0;
}

/* Core points of tile t (with their attribute rows into core_attr, if not NULL), then the halo from
 * the neighbours within the largest halo width. Halo points need no attributes: they join no
 * cluster. */
static int load_tile(tile_job *j, rs__pbuf *b, unsigned char *core_attr, double *w, uint32_t **adj, size_t *adj_count)
{
    rs__run *R = j->R;
    uint32_t t = j->tile;
    RS_TRY(rs__pbuf_reserve(b, R->part.streams[2 * t].points + R->part.streams[2 * t + 1].points, R->part.with_normals));
    RS_TRY(read_core(j, &R->part.streams[2 * t], b, core_attr));
    RS_TRY(read_core(j, &R->part.streams[2 * t + 1], b, core_attr ? core_attr + b->n * R->part.attr.stride : NULL));
    *w = 0, *adj = NULL, *adj_count = 0;
    if (R->part.grid.tile_count == 1 || b->n == 0) return 0;
    probes pr;
    memset(&pr, 0, sizeof pr);
    const rs__box *box = rs__grid_box(&R->part.grid, t);
    halo_read h;
    int rc = halo_read_init(&h, box, &pr);
    if (rc == 0) rc = probes_build(&pr, box, &R->part.bbox, b, &R->ctx->params, j->w->wctx.cancel);
    *w = pr.wmax;
    if (rc == 0) rc = rs__grid_near(&R->part.grid, box, *w, t, adj, adj_count);
    /* The tile's memory was planned for tile_points * RS__HALO_FACTOR points: where a denser neighbour
     * would exceed that, the widths shrink (halo_read). */
    size_t core = b->n;
    pr.cap = RS_MAX((size_t)(R->tile_points * RS__HALO_FACTOR), core + core / 8);
    /* The whole cap at once: growing by copies would fault every page twice (untouched pages cost
     * nothing, the array is mapped). */
    if (rc == 0) rc = rs__pbuf_reserve(b, pr.cap, R->part.with_normals);
    if (rc == 0) rc = halo_pass(j, b, core, &h, *adj, *adj_count);
    if (rc == 0 && h.over) {   /* the smallest level whose points fit, read again */
        uint64_t room = pr.cap - core, left = (b->n - core) + h.over;
        size_t l = 0;
        while (l < h.levels && left > room) left -= h.hist[l++];
        h.level = l, h.grow = left > room;
        free(h.hist);
        h.hist = NULL;
        j->w->narrowed += l;
        rc = halo_pass(j, b, core, &h, *adj, *adj_count);
    }
    *w = pr.wmax * (rc == 0 ? h.scales[h.level] : 1.0);
    halo_read_free(&h);
    rs__rmap_free(&pr.map);
    return rc;
}

/* 1 if the box of a tile in adj lies within lim of p, a point of tile t. Another tile's box is
 * never nearer than the nearest inner face of t's own box, which settles most points at once. */
static int adj_within(const rs__run *R, uint32_t t, const uint32_t *adj, size_t na, const double p[3], double lim)
{
    if (rs__inner_face_dist(rs__grid_box(&R->part.grid, t), &R->part.bbox, p) > lim) return 0;
    for (size_t i = 0; i < na; i++)
        if (rs__box_dist(rs__grid_box(&R->part.grid, adj[i]), p) <= lim) return 1;
    return 0;
}

/* One block for the arrays of a border cluster of n members touching touch_n tiles. */
int rs__bclus_alloc(rs__bclus *c, uint32_t n, uint32_t touch_n)
{
    memset(c, 0, sizeof *c);
    c->n = n, c->touch_n = touch_n;
    size_t bytes = rs__bclus_block_bytes(c);
    unsigned char *m = malloc(bytes ? bytes : 1);
    if (!m) {
        memset(c, 0, sizeof *c);
        return RS_ENOMEM;
    }
    c->mpos = (double *)m;
    c->mnrm = (float *)(m + (size_t)n * 3 * sizeof(double));
    c->tile = (uint32_t *)(m + (size_t)n * (3 * sizeof(double) + 3 * sizeof(float)));
    c->bidx = c->tile + n;
    c->touch = c->bidx + n;
    return 0;
}

void rs__bclus_free(rs__bclus *c)
{
    free(c->mpos);
    memset(c, 0, sizeof *c);
}

size_t rs__bclus_block_bytes(const rs__bclus *c)
{
    return (size_t)c->n * (3 * sizeof(double) + 3 * sizeof(float) + 2 * sizeof(uint32_t)) +
           (size_t)c->touch_n * sizeof(uint32_t);
}

int rs__band_alloc(rs__band *b, size_t n, size_t attr_stride)
{
    b->xyz = rs__malloc_array(n, 3 * sizeof(double));
    b->nrm = rs__malloc_array(n, 3 * sizeof(float));
    b->h = rs__malloc_array(n, sizeof(float));
    b->rk = rs__malloc_array(n, sizeof(float));
    b->w = rs__malloc_array(n, sizeof(float));
    b->attr = attr_stride ? rs__malloc_array(RS_MAX(n, (size_t)1), attr_stride) : NULL;
    b->n = n;
    return b->xyz && b->nrm && b->h && b->rk && b->w && (b->attr || !attr_stride) ? 0 : RS_ENOMEM;
}

void rs__band_free(rs__band *b)
{
    rs__kd_free(b->kd);
    free(b->xyz), free(b->nrm), free(b->h), free(b->rk), free(b->w), free(b->attr);
    memset(b, 0, sizeof *b);
}

void rs__tile_result_free(rs__tile_result *r)
{
    free(r->splats);
    free(r->splat_attr);
    for (size_t i = 0; i < r->border_count; i++) rs__bclus_free(&r->border[i]);
    free(r->border);
    rs__band_free(&r->band);
    free(r->adj);
    memset(r, 0, sizeof *r);
}

/* Tiles of adj whose box lies within the kNN radius rk of some member of the cluster, into out
 * (ascending): the cluster touches them. */
static uint32_t touch_list(const rs__run *R, const uint32_t *adj, size_t na, const float *rk, const double *xyz,
                           const uint32_t *mem, size_t m, uint32_t *out)
{
    uint32_t k = 0;
    for (size_t t = 0; t < na; t++) {
        const rs__box *box = rs__grid_box(&R->part.grid, adj[t]);
        for (size_t a = 0; a < m; a++)
            if (rs__box_dist(box, &xyz[3 * (size_t)mem[a]]) <= rk[mem[a]]) {
                out[k++] = adj[t];
                break;
            }
    }
    return k;
}

/* The stream's part of a tile's fit (rs__tile_resample's hooks): the kNN radii of the core points
 * and the classification of each cluster. */
#define CLUSTER_BORDER 1u          /* a member lies within its kNN radius of a neighbour's box */
#define CLUSTER_REACH 2u           /* the fit ball leaves the halo */

typedef struct tile_hook {
    const rs__run *R;
    uint32_t tile;
    const rs__tile_result *r;  /* adj, adj_count */
    rs__pbuf *in;              /* the loaded points, freed once sorted */
    float *rk;                 /* per core point: kNN radius (malloc'd by knn_radii) */
    const unsigned char *attr; /* the core points' attribute rows in loaded order, or NULL */
} tile_hook;

static void free_loaded(void *user)
{
    tile_hook *h = user;
    rs__pbuf_free(h->in);
}

/* kNN radius of every core point (into a new h->rk): the farthest entry of its kNN row (the adaptive
 * cut only reorders the row). */
static int knn_radii(void *user, const rs__tile_out *t)
{
    tile_hook *h = user;
    const rs__analysis *a = &t->a;
    const double *xyz = t->xyz;
    h->rk = rs__malloc_array(a->core, sizeof *h->rk);
    if (!h->rk) return RS_ENOMEM;
    for (size_t i = 0; i < a->core; i++) {
        double m = 0;
        for (size_t e = 0; e < a->k; e++) {
            const double *q = &xyz[3 * (size_t)a->nbr[i * a->k + e]], *p = &xyz[3 * i];
            m = RS_MAX(m, (p[0] - q[0]) * (p[0] - q[0]) + (p[1] - q[1]) * (p[1] - q[1]) + (p[2] - q[2]) * (p[2] - q[2]));
        }
        h->rk[i] = (float)sqrt(m);
    }
    return 0;
}

/* CLUSTER_BORDER if a member of cluster c lies within its kNN radius of a neighbour's box,
 * CLUSTER_REACH if the fit ball leaves the halo. */
static uint8_t classify_cluster(void *user, const rs__tile_out *t, size_t c, const uint32_t *mem, size_t m,
                                const rs_splat *s)
{
    const tile_hook *h = user;
    const rs__run *R = h->R;
    (void)c, (void)s;
    if (h->r->adj_count == 0) return 0;
    double ctr[3], rho, rk = 0;
    uint8_t flags = 0;
    rs__splat_ball(ctr, &rho, t->xyz, t->a.h, mem, m);
    for (size_t a = 0; a < m; a++) rk += h->rk[mem[a]] / (double)m;
    const rs__box *box = rs__grid_box(&R->part.grid, h->tile);
    if (rho - rs__inner_face_dist(box, &R->part.bbox, ctr) > rs__halo_width(rk, &R->ctx->params)) flags |= CLUSTER_REACH;
    for (size_t a = 0; a < m && !(flags & CLUSTER_BORDER); a++)
        if (adj_within(R, h->tile, h->r->adj, h->r->adj_count, &t->xyz[3 * (size_t)mem[a]], h->rk[mem[a]]))
            flags |= CLUSTER_BORDER;
    return flags;
}

/* The band: core points within the halo width of a neighbour's box, and every member of a border
 * cluster, with their normals, bandwidths and split weights (w, NULL: 1); band_of[i] = band index of
 * core point i, or UINT32_MAX. */
static int build_band(tile_job *j, rs__tile_result *r, const rs__tile_out *t, const float *rk, const double *w,
                      const unsigned char *attr, uint32_t *band_of)
{
    rs__run *R = j->R;
    size_t core = r->core;
    for (size_t i = 0; i < core; i++)
        band_of[i] = (uint32_t)adj_within(R, j->tile, r->adj, r->adj_count, &t->xyz[3 * i],
                                          rs__halo_width(rk[i], &R->ctx->params));
    for (size_t c = 0; c < t->count; c++)
        for (uint32_t m = t->starts[c]; (t->flags[c] & CLUSTER_BORDER) && m < t->starts[c + 1]; m++)
            band_of[t->order[m]] = 1;
    size_t bn = 0;
    for (size_t i = 0; i < core; i++) bn += band_of[i];
    rs__band *band = &r->band;
    size_t stride = R->part.attr.stride;
    RS_TRY(rs__band_alloc(band, bn, attr ? stride : 0));
    for (size_t i = 0, k = 0; i < core; i++) {
        if (!band_of[i]) {
            band_of[i] = UINT32_MAX;
            continue;
        }
        memcpy(&band->xyz[3 * k], &t->xyz[3 * i], 3 * sizeof(double));
        memcpy(&band->nrm[3 * k], &t->a.nrm[3 * i], 3 * sizeof(float));
        band->h[k] = t->a.h[i];
        band->rk[k] = rk[i];
        band->w[k] = w ? (float)w[i] : 1.0f;
        if (attr) memcpy(band->attr + k * stride, attr + (size_t)t->perm[i] * stride, stride);
        band_of[i] = (uint32_t)k++;
    }
    return 0;
}

/* The attribute rows of the final splats: each the reduction of its cluster's core points' rows
 * (attr in loaded order: perm maps the sorted members back), in the order of r->splats. */
static int final_attrs(const rs__run *R, rs__tile_result *r, const rs__tile_out *t, const unsigned char *attr)
{
    const rs_attr_schema *s = &R->part.attr;
    size_t most = 1, k = 0;
    for (size_t c = 0; c < t->count; c++) most = RS_MAX(most, (size_t)(t->starts[c + 1] - t->starts[c]));
    r->splat_attr = rs__malloc_array(RS_MAX(r->splat_count, (size_t)1), s->stride);
    const unsigned char **rows = rs__malloc_array(most, sizeof *rows);
    double *scratch = rs__malloc_array(most, sizeof *scratch);
    int rc = r->splat_attr && rows && scratch ? 0 : RS_ENOMEM;
    for (size_t c = 0; rc == 0 && c < t->count; c++) {
        if (t->flags[c] & CLUSTER_BORDER) continue;
        size_t m = 0;
        for (uint32_t a = t->starts[c]; a < t->starts[c + 1]; a++) rows[m++] = attr + (size_t)t->perm[t->order[a]] * s->stride;
        rs__attr_reduce(s, r->splat_attr + k++ * s->stride, rows, m, scratch);
    }
    free(rows);
    free(scratch);
    return rc;
}

/* Border cluster records (members in band indices, their modes, the tentative splat) and the final
 * splats of the other clusters, in cluster order. */
static int split_results(tile_job *j, rs__tile_result *r, const rs__tile_out *t, const float *rk, const uint32_t *band_of)
{
    rs__run *R = j->R;
    size_t nb = 0, ni = 0;
    for (size_t c = 0; c < t->count; c++) nb += t->flags[c] & CLUSTER_BORDER;
    r->splats = rs__malloc_array(RS_MAX(t->count - nb, (size_t)1), sizeof *r->splats);
    r->border = rs__calloc_array(nb, sizeof *r->border);
    uint32_t *touch = rs__malloc_array(r->adj_count, sizeof *touch);
    if (!r->splats || !r->border || !touch) {
        free(touch);
        return RS_ENOMEM;
    }
    for (size_t c = 0; c < t->count; c++) {
        if (!(t->flags[c] & CLUSTER_BORDER)) {
            r->splats[ni++] = t->splats[c];
            continue;
        }
        const uint32_t *mem = t->order + t->starts[c];
        uint32_t m = t->starts[c + 1] - t->starts[c];
        uint32_t tn = touch_list(R, r->adj, r->adj_count, rk, t->xyz, mem, m, touch);
        rs__bclus *bc = &r->border[r->border_count];
        if (rs__bclus_alloc(bc, m, tn) < 0) {
            free(touch);
            return RS_ENOMEM;
        }
        r->border_count++;
        memcpy(bc->touch, touch, tn * sizeof *touch);
        for (uint32_t a = 0; a < m; a++) {
            bc->tile[a] = j->tile;
            bc->bidx[a] = band_of[mem[a]];
            memcpy(&bc->mpos[3 * a], &t->a.mode_pos[3 * (size_t)mem[a]], 3 * sizeof(double));
            memcpy(&bc->mnrm[3 * a], &t->a.mode_nrm[3 * (size_t)mem[a]], 3 * sizeof(float));
        }
        bc->tentative = t->splats[c];
        bc->has_tentative = 1;
    }
    r->splat_count = ni;
    free(touch);
    return 0;
}

/* The loaded tile b through the pipeline (b is freed once sorted), then its results: final splats
 * (with their attribute rows from attr, the core's rows in loaded order, if not NULL), band and border
 * clusters. */
static int resample_tile(tile_job *j, rs__tile_result *r, rs__pbuf *b, const unsigned char *attr)
{
    rs__run *R = j->R;
    tile_hook h = {R, j->tile, r, b, NULL, attr};
    uint32_t *classes = NULL;   /* a classification kept: class-pure clusters */
    if (attr && rs__attr_class_keys(&R->part.attr, attr, r->core, &classes) < 0) return RS_ENOMEM;
    rs__tile_opts opts = {attr != NULL, &h, free_loaded, knn_radii, classify_cluster, classes, r->adj_count > 0};
    rs_tile in = {{b->xyz, R->part.with_normals ? b->nrm : NULL, b->n}, r->core};
    rs__tile_out t;
    uint32_t *band_of = NULL;
    if (R->tiles.quota) j->w->wctx.params.target_count = RS_MAX(1, R->tiles.quota[j->tile]);
    int rc = rs__tile_resample(&j->w->wctx, &in, &opts, &t, &r->times);
    free(classes);
    double t0 = rs__now();
    if (rc == 0 && !(band_of = rs__malloc_array(r->core, sizeof *band_of))) rc = RS_ENOMEM;
    for (size_t c = 0; rc == 0 && c < t.count; c++) r->reach_violations += (t.flags[c] & CLUSTER_REACH) != 0;
    if (rc == 0 && r->adj_count) rc = build_band(j, r, &t, h.rk, t.w, attr, band_of);
    if (rc == 0) rc = split_results(j, r, &t, h.rk, band_of);
    if (rc == 0 && attr) rc = final_attrs(R, r, &t, attr);
    r->times.clustering += rs__now() - t0;
    rs__tile_out_free(&t);
    free(band_of);
    free(h.rk);
    return rc;
}

/* Load and resample tile j->tile into its result slot. */
static int process_tile(tile_job *j, rs__tile_result *r)
{
    rs__run *R = j->R;
    rs__pbuf b = {0};
    double w = 0;
    size_t core = (size_t)(R->part.streams[2 * j->tile].points + R->part.streams[2 * j->tile + 1].points);
    size_t stride = R->part.attr.stride;
    unsigned char *attr = stride ? rs__malloc_array(RS_MAX(core, (size_t)1), stride) : NULL;   /* core rows */
    int rc = stride && !attr ? RS_ENOMEM : load_tile(j, &b, attr, &w, &r->adj, &r->adj_count);
    r->core = core;
    r->halo = b.n - r->core;
    r->halo_width = w;
    if (rc == 0 && r->core) rc = resample_tile(j, r, &b, attr);
    rs__pbuf_free(&b);
    free(attr);
    return rc;
}

void rs__tile_run(rs__run *R, rs__tile_worker *w, uint32_t t)
{
    tile_job j = {R, w, t};
    rs__tile_result *r = &R->tiles.res[t];
    w->wctx.error[0] = 0;
    rs__arena_reset(w->arena);   /* the last tile's arrays are all gone: their pages serve this one */
    r->status = process_tile(&j, r);
}

/* ---- tile state ---------------------------------------------------------------------------------- */
int rs__tiles_init(rs__tiles *T, size_t tiles, unsigned workers, const rs_ctx *ctx, unsigned threads,
                   volatile const int *cancel, size_t tile_bytes)
{
    memset(T, 0, sizeof *T);
    T->res = rs__calloc_array(tiles, sizeof *T->res);
    T->workers = rs__calloc_array(workers, sizeof *T->workers);
    if (!T->res || !T->workers) return RS_ENOMEM;
    T->tile_count = tiles, T->worker_count = workers;
    for (unsigned i = 0; i < workers; i++) {
        rs__tile_worker *w = &T->workers[i];
        w->wctx = *ctx;
        w->wctx.params.threads = threads;
        w->wctx.cancel = cancel;
        w->tmp_xyz = rs__malloc_array(RS__CHUNK_MAX, 3 * sizeof(double));
        w->tmp_nrm = rs__malloc_array(RS__CHUNK_MAX, 3 * sizeof(float));
        if (!w->tmp_xyz || !w->tmp_nrm || rs__arena_create(&w->arena, tile_bytes) < 0) return RS_ENOMEM;
        w->wctx.arena = w->arena;
    }
    return 0;
}

void rs__tiles_free(rs__tiles *T)
{
    for (size_t t = 0; T->res && t < T->tile_count; t++) rs__tile_result_free(&T->res[t]);
    free(T->res);
    free(T->quota);
    for (unsigned i = 0; T->workers && i < T->worker_count; i++) {
        rs__coder_free(&T->workers[i].coder);
        free(T->workers[i].tmp_xyz), free(T->workers[i].tmp_nrm);
        rs__arena_free(T->workers[i].arena);
    }
    free(T->workers);
    memset(T, 0, sizeof *T);
}
