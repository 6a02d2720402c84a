/* baseline.c - the simplifiers the paper compares itself with: Pauly, Gross, Kobbelt 2002, "Efficient
 * simplification of point-sampled surfaces", section 3 (clustering methods), plus a voxel grid.
 * Each method has one size parameter (growth radius, variation bound, cell size) which is searched for
 * until the output count meets the target; every input point lands in exactly one cluster, and each
 * cluster is replaced by its centroid and the normalised mean of its (oriented) normals.
 * Two subset samplers keep input points instead, exactly target of them (issue 10): farthest-point
 * sampling, the strongest peer on scans (a blue-noise sampling), and a seeded uniform random subset. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "core/core.h"
#include "resplat_tools.h"

#define BL_K 10              /* kNN graph of region growing and PCA normals */
#define BL_SEARCHES 48       /* cap on runs of a method while searching its parameter */
#define NO_LABEL UINT32_MAX
#define HIER_SIZE_FACTOR 3.0 /* hierarchical: clusters above 3x the mean target size are always split */
#define STRAY_FRACTION 0.25  /* incremental: clusters below 1/4 of the mean target size are merged */

typedef struct bl_input {
    size_t n;
    const double *xyz;       /* borrowed */
    float *nrm;              /* 3n unit normals: a copy of the input's or oriented PCA normals */
    uint32_t *nbr;           /* n * BL_K kNN rows, the point itself first; NULL if not needed */
    double extent;           /* largest side of the bounding box */
    double lo[3];
} bl_input;


const char *rs_baseline_name(rs_baseline_method m)
{
    switch (m) {
    case RS_BASELINE_INCREMENTAL: return "incremental";
    case RS_BASELINE_HIERARCHICAL: return "hierarchical";
    case RS_BASELINE_VOXEL: return "voxel";
    case RS_BASELINE_FPS: return "fps";
    case RS_BASELINE_RANDOM: return "random";
    }
    return NULL;
}

int rs_baseline_from_name(const char *name, rs_baseline_method *out)
{
    for (int m = RS_BASELINE_INCREMENTAL; m <= RS_BASELINE_RANDOM; m++) {
        if (name && strcmp(name, rs_baseline_name((rs_baseline_method)m)) == 0) {
            *out = (rs_baseline_method)m;
            return 0;
        }
    }
    return RS_EPARAM;
}

void rs_baseline_result_free(rs_baseline_result *r)
{
    if (!r) return;
    free(r->xyz);
    free(r->normals);
    free(r->labels);
    memset(r, 0, sizeof *r);
}

/* ---- shared preparation: bounding box, kNN graph, normals -------------------------------------- */
static void input_free(bl_input *b)
{
    free(b->nrm);
    free(b->nbr);
}

/* kNN rows of every point into b->nbr. */
static int build_graph(bl_input *b)
{
    rs__kdtree *kd = NULL;
    double d2[BL_K];
    b->nbr = rs__malloc_array(b->n, BL_K * sizeof *b->nbr);
    if (!b->nbr) return RS_ENOMEM;
    RS_TRY(rs__kd_build(&kd, b->xyz, b->n));
    for (size_t i = 0; i < b->n; i++) {
        uint32_t *row = b->nbr + i * BL_K;
        size_t got = rs__kd_knn(kd, b->xyz + 3 * i, BL_K, row, d2);
        for (size_t j = got; j < BL_K; j++) row[j] = row[got - 1];   /* fewer than BL_K points */
    }
    rs__kd_free(kd);
    return 0;
}

/* b->lo and b->extent from b->xyz. */
static void bbox(bl_input *b)
{
    double hi[3];
    for (int c = 0; c < 3; c++) b->lo[c] = hi[c] = b->xyz[c];
    for (size_t i = 0; i < b->n; i++) {
        for (int c = 0; c < 3; c++) {
            b->lo[c] = RS_MIN(b->lo[c], b->xyz[3 * i + c]);
            hi[c] = RS_MAX(hi[c], b->xyz[3 * i + c]);
        }
    }
    b->extent = RS_MAX(RS_MAX(hi[0] - b->lo[0], hi[1] - b->lo[1]), hi[2] - b->lo[2]);
}

/* Fill b from in; the kNN graph is built if need_graph or if normals must be estimated. */
static int input_prepare(bl_input *b, const rs_points *in, int need_graph)
{
    memset(b, 0, sizeof *b);
    b->n = in->count;
    b->xyz = in->xyz;
    bbox(b);
    b->nrm = rs__malloc_array(3 * b->n, sizeof *b->nrm);
    if (!b->nrm) return RS_ENOMEM;
    if (need_graph || !in->normals) RS_TRY(build_graph(b));
    if (in->normals) {
        memcpy(b->nrm, in->normals, 3 * b->n * sizeof *b->nrm);
        return 0;
    }
    rs__normals_pca(b->nrm, b->xyz, b->nbr, BL_K, NULL, 0, b->n);
    return rs__normals_orient(b->nrm, b->xyz, b->nbr, BL_K, b->n, NULL, NULL);
}

/* Centroid and mean normal of each of the m clusters of labels into out (labels handed over). */
static int make_result(rs_baseline_result *out, const bl_input *b, uint32_t *labels, size_t m)
{
    double *sum = rs__calloc_array(6 * m, sizeof *sum);
    size_t *cnt = rs__calloc_array(m, sizeof *cnt);
    out->xyz = rs__malloc_array(3 * m, sizeof *out->xyz);
    out->normals = rs__malloc_array(3 * m, sizeof *out->normals);
    if (!sum || !cnt || !out->xyz || !out->normals) {
        free(sum);
        free(cnt);
        return RS_ENOMEM;
    }
    for (size_t i = 0; i < b->n; i++) {
        size_t c = labels[i];
        cnt[c]++;
        for (int d = 0; d < 3; d++) {
            sum[6 * c + d] += b->xyz[3 * i + d];
            sum[6 * c + 3 + d] += b->nrm[3 * i + d];
        }
    }
    for (size_t c = 0; c < m; c++) {
        const double *s = sum + 6 * c;
        double len = sqrt(s[3] * s[3] + s[4] * s[4] + s[5] * s[5]);
        for (int d = 0; d < 3; d++) {
            out->xyz[3 * c + d] = s[d] / (double)cnt[c];
            out->normals[3 * c + d] = len > 1e-12 ? (float)(s[3 + d] / len) : (d == 2 ? 1.0f : 0.0f);
        }
    }
    free(cnt);
    free(sum);
    out->labels = labels;
    out->count = m;
    return 0;
}

/* ---- parameter search -------------------------------------------------------------------------- */
/* A run of a method with parameter x: labels for every point, returns the cluster count or 0 on
 * allocation failure. The count falls (roughly monotonically) as x grows. */
typedef size_t (*run_fn)(void *state, double x, uint32_t *labels);

/* Geometric bisection of x in [lo, hi] until the count is within 1% of target; the labels of the best
 * run are left in best (scratch holds the others). Returns the count, 0 on failure. */
static size_t search(run_fn run, void *state, double lo, double hi, size_t target, size_t n,
                     uint32_t *best, uint32_t *scratch, double *out_x, unsigned *out_runs)
{
    size_t best_count = 0, tol = target / 100;
    double best_err = INFINITY;
    unsigned runs = 0;
    while (runs < BL_SEARCHES) {
        double x = sqrt(lo * hi);
        size_t c = run(state, x, scratch);
        runs++;
        if (c == 0) return 0;
        double e = fabs((double)c - (double)target);
        if (e < best_err) {
            best_err = e;
            best_count = c;
            *out_x = x;
            memcpy(best, scratch, n * sizeof *best);
        }
        if (e <= (double)tol || hi / lo < 1.0 + 1e-9) break;
        if (c > target) lo = x;
        else hi = x;
    }
    *out_runs = runs;
    return best_count;
}

/* ---- uniform incremental clustering (Pauly et al. 2002, section 3.1) ---------------------------- */
typedef struct grow_state {
    const bl_input *b;
    uint32_t *stack, *front;  /* n each */
    uint8_t *queued;          /* n: point already on the front */
    uint32_t *remap;          /* n: stray cluster -> neighbouring cluster */
    uint32_t *size;           /* n: cluster sizes */
    size_t min_size;          /* clusters below this are strays */
} grow_state;

/* Grow cluster c from seed: every unassigned point reachable through the kNN graph without leaving
 * the ball of radius r around the seed; the unassigned neighbours outside it join the front. */
static size_t grow_one(grow_state *g, uint32_t *labels, uint32_t seed, uint32_t c, double r2, size_t *ft)
{
    const double *xyz = g->b->xyz, *s = xyz + 3 * (size_t)seed;
    size_t sp = 0, members = 1;
    labels[seed] = c;
    g->stack[sp++] = seed;
    while (sp) {
        const uint32_t *row = g->b->nbr + (size_t)g->stack[--sp] * BL_K;
        for (size_t k = 1; k < BL_K; k++) {
            uint32_t j = row[k];
            if (labels[j] != NO_LABEL) continue;
            const double *p = xyz + 3 * (size_t)j;
            double d2 = (p[0] - s[0]) * (p[0] - s[0]) + (p[1] - s[1]) * (p[1] - s[1]) + (p[2] - s[2]) * (p[2] - s[2]);
            if (d2 <= r2) {
                labels[j] = c;
                g->stack[sp++] = j;
                members++;
            } else if (!g->queued[j]) {
                g->queued[j] = 1;
                g->front[(*ft)++] = j;
            }
        }
    }
    return members;
}

/* Merge each stray cluster into the cluster of a neighbour of one of its points, then renumber the
 * clusters densely in order of first appearance. Returns the final count. */
static size_t merge_strays(grow_state *g, uint32_t *labels, size_t count)
{
    const bl_input *b = g->b;
    for (size_t c = 0; c < count; c++) g->remap[c] = (uint32_t)c;
    for (size_t i = 0; i < b->n; i++) {
        uint32_t c = labels[i];
        if (g->size[c] >= g->min_size || g->remap[c] != c) continue;
        for (size_t k = 1; k < BL_K; k++) {
            uint32_t c2 = labels[b->nbr[i * BL_K + k]];
            if (g->size[c2] >= g->min_size) {
                g->remap[c] = c2;
                break;
            }
        }
    }
    size_t m = 0;
    for (size_t c = 0; c < count; c++) g->size[c] = NO_LABEL;   /* reused: new number of an old one */
    for (size_t i = 0; i < b->n; i++) {
        uint32_t c = g->remap[labels[i]];
        if (g->size[c] == NO_LABEL) g->size[c] = (uint32_t)m++;
        labels[i] = g->size[c];
    }
    return m;
}

/* One run of incremental clustering with growth radius r; seeds are taken from the front of the
 * clusters made so far (breadth first), so clusters tile the surface like Pauly's region growing. */
static size_t incremental_run(void *state, double r, uint32_t *labels)
{
    grow_state *g = state;
    size_t n = g->b->n, count = 0, scan = 0, fh = 0, ft = 0;
    for (size_t i = 0; i < n; i++) labels[i] = NO_LABEL;
    memset(g->queued, 0, n);
    for (;;) {
        uint32_t seed = NO_LABEL;
        while (fh < ft && seed == NO_LABEL) {
            uint32_t j = g->front[fh++];
            if (labels[j] == NO_LABEL) seed = j;
        }
        while (seed == NO_LABEL && scan < n) {
            if (labels[scan] == NO_LABEL) seed = (uint32_t)scan;
            scan++;
        }
        if (seed == NO_LABEL) break;
        g->size[count] = (uint32_t)grow_one(g, labels, seed, (uint32_t)count, r * r, &ft);
        count++;
    }
    return merge_strays(g, labels, count);
}

static int incremental(const bl_input *b, size_t target, rs_baseline_result *out, uint32_t *best, uint32_t *tmp)
{
    grow_state g = {b, NULL, NULL, NULL, NULL, NULL, 1};
    g.stack = rs__malloc_array(b->n, sizeof *g.stack);
    g.front = rs__malloc_array(b->n, sizeof *g.front);
    g.queued = rs__malloc_array(b->n, 1);
    g.remap = rs__malloc_array(b->n, sizeof *g.remap);
    g.size = rs__malloc_array(b->n, sizeof *g.size);
    g.min_size = (size_t)(STRAY_FRACTION * (double)b->n / (double)target);
    size_t m = 0;
    if (g.stack && g.front && g.queued && g.remap && g.size)
        m = search(incremental_run, &g, b->extent * 1e-7, b->extent * 2, target, b->n, best, tmp, &out->parameter,
                   &out->searches);
    free(g.size);
    free(g.remap);
    free(g.queued);
    free(g.front);
    free(g.stack);
    return m ? make_result(out, b, best, m) : RS_ENOMEM;
}

/* ---- hierarchical clustering (Pauly et al. 2002, section 3.2) ----------------------------------- */
typedef struct hnode {
    size_t b, e;              /* range of order */
    double key;               /* split priority: > 1 forced by size, else surface variation, < 0 never */
    double sigma;             /* surface variation l0 / (l0 + l1 + l2) */
    double c[3], axis[3];     /* centroid, major axis: the split plane */
} hnode;

typedef struct hier_state {
    const bl_input *b;
    uint32_t *order;          /* n: points grouped by leaf */
    hnode *heap;              /* target + 1 leaves, max-heap on key */
    size_t cap, n_max, target;
} hier_state;

/* Centroid, covariance frame and split key of the points order[b, e). */
static hnode node_make(const hier_state *h, size_t b, size_t e)
{
    hnode nd = {b, e, -1, 0, {0, 0, 0}, {1, 0, 0}};
    const double *xyz = h->b->xyz;
    size_t m = e - b;
    for (size_t i = b; i < e; i++)
        for (int d = 0; d < 3; d++) nd.c[d] += xyz[3 * (size_t)h->order[i] + d] / (double)m;
    double cov[9] = {0};
    for (size_t i = b; i < e; i++) {
        const double *p = xyz + 3 * (size_t)h->order[i];
        double v[3] = {p[0] - nd.c[0], p[1] - nd.c[1], p[2] - nd.c[2]};
        for (int r = 0; r < 3; r++)
            for (int s = 0; s < 3; s++) cov[3 * r + s] += v[r] * v[s];
    }
    double w[3], vec[9];
    rs__eig3(cov, w, vec);
    double tr = w[0] + w[1] + w[2];
    if (m < 2 || !(w[2] > 0)) return nd;   /* a single point, or all points coincide */
    memcpy(nd.axis, vec + 6, sizeof nd.axis);
    nd.sigma = RS_MAX(w[0], 0.0) / tr;
    nd.key = m > h->n_max ? 2.0 + (double)m : nd.sigma;
    return nd;
}

/* Max-heap on key, ties to the smaller range start (deterministic). */
static int hnode_above(const hnode *a, const hnode *b)
{
    return a->key > b->key || (a->key == b->key && a->b < b->b);
}

static void heap_push(hnode *hp, size_t *hn, hnode nd)
{
    size_t i = (*hn)++;
    hp[i] = nd;
    while (i > 0 && hnode_above(&hp[i], &hp[(i - 1) / 2])) {
        hnode t = hp[i];
        hp[i] = hp[(i - 1) / 2];
        hp[(i - 1) / 2] = t;
        i = (i - 1) / 2;
    }
}

static hnode heap_pop(hnode *hp, size_t *hn)
{
    hnode top = hp[0];
    hp[0] = hp[--*hn];
    for (size_t i = 0;;) {
        size_t l = 2 * i + 1, r = l + 1, m = i;
        if (l < *hn && hnode_above(&hp[l], &hp[m])) m = l;
        if (r < *hn && hnode_above(&hp[r], &hp[m])) m = r;
        if (m == i) break;
        hnode t = hp[i];
        hp[i] = hp[m];
        hp[m] = t;
        i = m;
    }
    return top;
}

/* Partition order[nd.b, nd.e) by the plane through the centroid normal to the major axis; returns the
 * boundary (nd.b or nd.e if the plane leaves one side empty). */
static size_t split_range(const hier_state *h, const hnode *nd)
{
    size_t i = nd->b, j = nd->e;
    while (i < j) {
        const double *p = h->b->xyz + 3 * (size_t)h->order[i];
        double s = (p[0] - nd->c[0]) * nd->axis[0] + (p[1] - nd->c[1]) * nd->axis[1] + (p[2] - nd->c[2]) * nd->axis[2];
        if (s < 0) {
            i++;
        } else {
            uint32_t t = h->order[i];
            h->order[i] = h->order[--j];
            h->order[j] = t;
        }
    }
    return i;
}

/* Split leaves, largest key first, until there are target leaves or none may be split. The split
 * order is the threshold order: the leaves are those of the tree cut at variation bound sigma of the
 * last split, with every leaf above n_max points split regardless. Returns the leaf count. */
static size_t hierarchical_run(hier_state *h, uint32_t *labels, double *out_sigma)
{
    size_t hn = 0;
    for (size_t i = 0; i < h->b->n; i++) h->order[i] = (uint32_t)i;
    heap_push(h->heap, &hn, node_make(h, 0, h->b->n));
    *out_sigma = 0;
    while (hn < h->target && h->heap[0].key >= 0) {
        hnode nd = heap_pop(h->heap, &hn);
        size_t mid = split_range(h, &nd);
        if (mid == nd.b || mid == nd.e) {
            nd.key = -1;   /* numerically flat along the axis: keep it whole */
            heap_push(h->heap, &hn, nd);
            continue;
        }
        if (nd.key <= 1) *out_sigma = nd.key;
        heap_push(h->heap, &hn, node_make(h, nd.b, mid));
        heap_push(h->heap, &hn, node_make(h, mid, nd.e));
    }
    for (size_t c = 0; c < hn; c++)
        for (size_t i = h->heap[c].b; i < h->heap[c].e; i++) labels[h->order[i]] = (uint32_t)c;
    return hn;
}

static int hierarchical(const bl_input *b, size_t target, rs_baseline_result *out, uint32_t *labels)
{
    hier_state h = {b, NULL, NULL, target + 1, 0, target};
    h.n_max = (size_t)ceil(HIER_SIZE_FACTOR * (double)b->n / (double)target);
    h.order = rs__malloc_array(b->n, sizeof *h.order);
    h.heap = rs__malloc_array(h.cap, sizeof *h.heap);
    size_t m = 0;
    if (h.order && h.heap) m = hierarchical_run(&h, labels, &out->parameter);
    out->searches = 1;
    free(h.heap);
    free(h.order);
    return m ? make_result(out, b, labels, m) : RS_ENOMEM;
}

/* ---- voxel grid --------------------------------------------------------------------------------- */
typedef struct cell_key {
    uint64_t key;
    uint32_t idx;
} cell_key;

typedef struct voxel_state {
    const bl_input *b;
    cell_key *keys;           /* n */
} voxel_state;

static int cmp_cell(const void *pa, const void *pb)
{
    const cell_key *a = pa, *b = pb;
    if (a->key != b->key) return a->key < b->key ? -1 : 1;
    return a->idx < b->idx ? -1 : a->idx > b->idx;
}

/* One run with cells of side `cell`: clusters numbered in key order. */
static size_t voxel_run(void *state, double cell, uint32_t *labels)
{
    voxel_state *v = state;
    const bl_input *b = v->b;
    for (size_t i = 0; i < b->n; i++) {
        uint64_t k = 0;
        for (int d = 0; d < 3; d++) {
            double f = floor((b->xyz[3 * i + d] - b->lo[d]) / cell);
            k = (k << 21) | (uint64_t)RS_MIN(RS_MAX(f, 0.0), 2097151.0);
        }
        v->keys[i].key = k;
        v->keys[i].idx = (uint32_t)i;
    }
    qsort(v->keys, b->n, sizeof *v->keys, cmp_cell);
    size_t m = 0;
    for (size_t i = 0; i < b->n; i++) {
        if (i > 0 && v->keys[i].key != v->keys[i - 1].key) m++;
        labels[v->keys[i].idx] = (uint32_t)m;
    }
    return b->n ? m + 1 : 0;
}

static int voxel(const bl_input *b, size_t target, rs_baseline_result *out, uint32_t *best, uint32_t *tmp)
{
    voxel_state v = {b, rs__malloc_array(b->n, sizeof(cell_key))};
    size_t m = 0;
    double ext = b->extent > 0 ? b->extent : 1.0;
    if (v.keys) m = search(voxel_run, &v, ext / 2000000.0, ext * 2, target, b->n, best, tmp, &out->parameter,
                           &out->searches);
    free(v.keys);
    return m ? make_result(out, b, best, m) : RS_ENOMEM;
}

/* ---- farthest-point sampling -------------------------------------------------------------------- */
/* Exact greedy FPS: after choosing s, only the points nearer to s than to every earlier choice change
 * their distance, and those lie within the current covering radius of s (no point is farther from the
 * chosen set than s was). A grid of buckets answers that radius query; each cell keeps its farthest
 * point, rescanned when the query passes through it, and an indexed max-heap over the cells gives the
 * next choice. The kd-tree's radius query sorts its hits, which is quadratic for the first, large
 * queries; the grid visits cells and points only. */
#define FPS_SAMPLE 1024      /* points whose nearest-neighbour distance estimates the input spacing */

typedef struct fps_grid {
    double lo[3], cell;      /* cell (ix, iy, iz) covers lo + cell * [ix, ix + 1) ... */
    size_t cells;            /* occupied cells */
    uint64_t *key;           /* cells: packed (ix, iy, iz), ascending */
    uint32_t *start;         /* cells + 1: range of pts for each cell */
    uint32_t *pts;           /* n: point indices grouped by cell */
    uint32_t *slot;          /* hash table of cell indices (UINT32_MAX empty), mask + 1 entries */
    size_t mask;
} fps_grid;

typedef struct fps_state {
    const bl_input *b;
    double *d2;              /* n: squared distance to the chosen set; -1 once chosen */
    uint32_t *labels;        /* n: index of the nearest choice */
    double *cmax;            /* cells: largest d2 in the cell */
    uint32_t *carg;          /* cells: its point (the smaller index among ties) */
    uint32_t *heap, *hpos;   /* cells: max-heap on (cmax desc, carg asc); hpos[c] = slot of c */
    fps_grid g;
} fps_state;

static uint64_t cell_pack(const fps_grid *g, const double *p, int64_t out_ijk[3])
{
    uint64_t k = 0;
    for (int d = 0; d < 3; d++) {
        double f = floor((p[d] - g->lo[d]) / g->cell);
        out_ijk[d] = (int64_t)RS_MIN(RS_MAX(f, 0.0), 2097151.0);
        k = (k << 21) | (uint64_t)out_ijk[d];
    }
    return k;
}

static size_t cell_hash(uint64_t k, size_t mask) { return (size_t)((k * 0x9E3779B97F4A7C15ull) >> 20) & mask; }

/* Index of the occupied cell with key k, or UINT32_MAX. */
static uint32_t cell_find(const fps_grid *g, uint64_t k)
{
    for (size_t h = cell_hash(k, g->mask);; h = (h + 1) & g->mask) {
        uint32_t c = g->slot[h];
        if (c == UINT32_MAX || g->key[c] == k) return c;
    }
}

static void grid_free(fps_grid *g)
{
    free(g->key);
    free(g->start);
    free(g->pts);
    free(g->slot);
}

/* Cell side: 4 times the covering radius expected at the target on a surface, spacing * sqrt(n / target),
 * the spacing being the median nearest-neighbour distance of FPS_SAMPLE evenly spread points. Larger
 * cells make the early, wide queries visit fewer cells and the late ones scan more points: on the 1M
 * bunny sampling, 1x took 6.5 s at 6%, 2x 2.9 s, 4x 1.9-3.0 s, 8x 3.4 s (a shared, noisy machine). */
static double fps_cell_size(const bl_input *b, size_t target)
{
    rs__kdtree *kd = NULL;
    size_t m = RS_MIN((size_t)FPS_SAMPLE, b->n), got = 0;
    double *nn = rs__malloc_array(m, sizeof *nn), d2[2];
    uint32_t idx[2];
    double cell = 0;
    if (nn && rs__kd_build(&kd, b->xyz, b->n) == 0) {
        for (size_t s = 0; s < m; s++) {
            size_t i = (size_t)((double)s * (double)b->n / (double)m);
            if (rs__kd_knn(kd, b->xyz + 3 * i, 2, idx, d2) == 2 && d2[1] > 0) nn[got++] = sqrt(d2[1]);
        }
        rs__kd_free(kd);
    }
    if (got) {
        for (size_t i = 1; i < got; i++)   /* insertion sort: got <= FPS_SAMPLE */
            for (size_t j = i; j > 0 && nn[j] < nn[j - 1]; j--) { double t = nn[j]; nn[j] = nn[j - 1]; nn[j - 1] = t; }
        cell = 4.0 * nn[got / 2] * sqrt((double)b->n / (double)target);
    }
    free(nn);
    /* At least extent / 2e6: cell indices then fit their 21 bits without clamping. */
    double ext = b->extent > 0 ? b->extent : 1.0;
    return cell > ext / 2000000.0 ? cell : ext / 2000000.0;
}

/* Bucket the points into cells of side cell. 0 or RS_ENOMEM. */
static int grid_build(fps_grid *g, const bl_input *b, double cell)
{
    memset(g, 0, sizeof *g);
    memcpy(g->lo, b->lo, sizeof g->lo);
    g->cell = cell;
    cell_key *ck = rs__malloc_array(b->n, sizeof *ck);
    g->pts = rs__malloc_array(b->n, sizeof *g->pts);
    if (!ck || !g->pts) { free(ck); return RS_ENOMEM; }
    int64_t ijk[3];
    for (size_t i = 0; i < b->n; i++) ck[i].key = cell_pack(g, b->xyz + 3 * i, ijk), ck[i].idx = (uint32_t)i;
    qsort(ck, b->n, sizeof *ck, cmp_cell);
    for (size_t i = 0; i < b->n; i++) g->cells += i == 0 || ck[i].key != ck[i - 1].key;
    for (g->mask = 1; g->mask < 2 * g->cells; g->mask <<= 1) {
    }
    g->key = rs__malloc_array(g->cells, sizeof *g->key);
    g->start = rs__malloc_array(g->cells + 1, sizeof *g->start);
    g->slot = rs__malloc_array(g->mask, sizeof *g->slot);
    g->mask--;
    if (!g->key || !g->start || !g->slot) { free(ck); return RS_ENOMEM; }
    memset(g->slot, 0xff, (g->mask + 1) * sizeof *g->slot);
    size_t c = 0;
    for (size_t i = 0; i < b->n; i++) {
        if (i == 0 || ck[i].key != ck[i - 1].key) {
            g->key[c] = ck[i].key;
            g->start[c] = (uint32_t)i;
            size_t h = cell_hash(ck[i].key, g->mask);
            while (g->slot[h] != UINT32_MAX) h = (h + 1) & g->mask;
            g->slot[h] = (uint32_t)c++;
        }
        g->pts[i] = ck[i].idx;
    }
    g->start[c] = (uint32_t)b->n;
    free(ck);
    return 0;
}

/* Heap order of cells: the farther farthest point first, then the smaller point index. */
static int fps_above(const fps_state *f, uint32_t a, uint32_t b)
{
    return f->cmax[a] > f->cmax[b] || (f->cmax[a] == f->cmax[b] && f->carg[a] < f->carg[b]);
}

/* Restore the heap below slot i after its cell's key fell (keys only ever fall). */
static void fps_sift_down(fps_state *f, size_t i)
{
    size_t hn = f->g.cells;
    uint32_t c = f->heap[i];
    for (;;) {
        size_t l = 2 * i + 1, r = l + 1, m = l;
        if (l >= hn) break;
        if (r < hn && fps_above(f, f->heap[r], f->heap[l])) m = r;
        if (!fps_above(f, f->heap[m], c)) break;
        f->heap[i] = f->heap[m];
        f->hpos[f->heap[i]] = (uint32_t)i;
        i = m;
    }
    f->heap[i] = c;
    f->hpos[c] = (uint32_t)i;
}

/* Farthest point of cell c into cmax/carg. */
static void fps_cell_rescan(fps_state *f, size_t c)
{
    double mx = -INFINITY;
    uint32_t arg = UINT32_MAX;
    for (uint32_t t = f->g.start[c]; t < f->g.start[c + 1]; t++) {
        uint32_t i = f->g.pts[t];
        if (f->d2[i] > mx || (f->d2[i] == mx && i < arg)) mx = f->d2[i], arg = i;
    }
    f->cmax[c] = mx;
    f->carg[c] = arg;
}

/* Offer choice s (number num) to the points of cell c: each nearer to s than to the earlier choices
 * takes s as its nearest; the cell's farthest point is found on the way and the heap told. */
static void fps_offer_cell(fps_state *f, size_t c, const double *s, uint32_t num)
{
    double mx = -INFINITY;
    uint32_t arg = UINT32_MAX;
    for (uint32_t t = f->g.start[c]; t < f->g.start[c + 1]; t++) {
        uint32_t i = f->g.pts[t];
        const double *p = f->b->xyz + 3 * (size_t)i;
        double d = (p[0] - s[0]) * (p[0] - s[0]) + (p[1] - s[1]) * (p[1] - s[1]) + (p[2] - s[2]) * (p[2] - s[2]);
        if (d < f->d2[i]) f->d2[i] = d, f->labels[i] = num;
        if (f->d2[i] > mx || (f->d2[i] == mx && i < arg)) mx = f->d2[i], arg = i;
    }
    if (mx != f->cmax[c] || arg != f->carg[c]) {
        f->cmax[c] = mx;
        f->carg[c] = arg;
        fps_sift_down(f, f->hpos[c]);
    }
}

/* Squared distance from p to the box of cell (i, j, k). */
static double cell_gap2(const fps_grid *g, const double *p, const int64_t ijk[3])
{
    double s = 0;
    for (int d = 0; d < 3; d++) {
        double a = g->lo[d] + g->cell * (double)ijk[d], z = a + g->cell;
        double t = p[d] < a ? a - p[d] : p[d] > z ? p[d] - z : 0;
        s += t * t;
    }
    return s;
}

/* Offer choice s (number num) to every point within radius r of it: the cells of the box around s,
 * or every occupied cell when that box holds more cells than are occupied. */
static void fps_update(fps_state *f, const double *s, double r, uint32_t num)
{
    const fps_grid *g = &f->g;
    int64_t c0[3], ijk[3];
    cell_pack(g, s, c0);
    double span = ceil(r / g->cell);
    double box = (2 * span + 1) * (2 * span + 1) * (2 * span + 1);
    if (!(box < (double)g->cells)) {
        for (size_t c = 0; c < g->cells; c++) {
            uint64_t k = g->key[c];
            int64_t kk[3] = {(int64_t)(k >> 42), (int64_t)((k >> 21) & 2097151), (int64_t)(k & 2097151)};
            if (cell_gap2(g, s, kk) <= r * r) fps_offer_cell(f, c, s, num);
        }
        return;
    }
    int64_t R = (int64_t)span;
    for (ijk[0] = RS_MAX(c0[0] - R, 0); ijk[0] <= RS_MIN(c0[0] + R, 2097151); ijk[0]++)
        for (ijk[1] = RS_MAX(c0[1] - R, 0); ijk[1] <= RS_MIN(c0[1] + R, 2097151); ijk[1]++)
            for (ijk[2] = RS_MAX(c0[2] - R, 0); ijk[2] <= RS_MIN(c0[2] + R, 2097151); ijk[2]++) {
                if (cell_gap2(g, s, ijk) > r * r) continue;
                uint32_t c = cell_find(g, ((uint64_t)ijk[0] << 42) | ((uint64_t)ijk[1] << 21) | (uint64_t)ijk[2]);
                if (c != UINT32_MAX) fps_offer_cell(f, c, s, num);
            }
}

/* The first choice: the point farthest from the centroid, ties to the smaller index. */
static uint32_t fps_first(const bl_input *b)
{
    double c[3] = {0, 0, 0}, best = -1;
    uint32_t first = 0;
    for (size_t i = 0; i < b->n; i++)
        for (int d = 0; d < 3; d++) c[d] += b->xyz[3 * i + d] / (double)b->n;
    for (size_t i = 0; i < b->n; i++) {
        const double *p = b->xyz + 3 * i;
        double d = (p[0] - c[0]) * (p[0] - c[0]) + (p[1] - c[1]) * (p[1] - c[1]) + (p[2] - c[2]) * (p[2] - c[2]);
        if (d > best) best = d, first = (uint32_t)i;
    }
    return first;
}

/* Choose target points into chosen[]; the labels into f->labels. The first choice sets every
 * distance (one pass, then the cells' maxima and the heap); each later one is offered to the points
 * within the covering radius it was chosen at. */
static void fps_run(fps_state *f, size_t target, uint32_t *chosen, double *out_radius)
{
    const bl_input *b = f->b;
    uint32_t s = fps_first(b);
    const double *p = b->xyz + 3 * (size_t)s;
    for (size_t i = 0; i < b->n; i++) {
        const double *q = b->xyz + 3 * i;
        f->d2[i] = (q[0] - p[0]) * (q[0] - p[0]) + (q[1] - p[1]) * (q[1] - p[1]) + (q[2] - p[2]) * (q[2] - p[2]);
        f->labels[i] = 0;
    }
    f->d2[s] = -1;
    chosen[0] = s;
    for (size_t c = 0; c < f->g.cells; c++) {
        fps_cell_rescan(f, c);
        f->heap[c] = (uint32_t)c;
        f->hpos[c] = (uint32_t)c;
    }
    for (size_t i = f->g.cells / 2 + 1; i-- > 0;) fps_sift_down(f, i);   /* heapify */
    for (size_t c = 1; c < target; c++) {
        s = f->carg[f->heap[0]];
        double r = sqrt(f->d2[s]);
        chosen[c] = s;
        f->d2[s] = -1;   /* never offered again: d >= 0 > -1 */
        f->labels[s] = (uint32_t)c;
        fps_update(f, b->xyz + 3 * (size_t)s, r, (uint32_t)c);   /* s's own cell included: gap 0 */
    }
    double mx = 0;
    for (size_t i = 0; i < b->n; i++) mx = RS_MAX(mx, f->d2[i]);
    *out_radius = sqrt(mx);
}

/* Normals of the m chosen points into out (3m): the input's, else PCA over their BL_K nearest input
 * points, oriented along the kNN graph of the chosen set. Only the chosen points need one, so the
 * input's graph is never built. */
static int subset_normals(float *out, const rs_points *in, const uint32_t *chosen, size_t m)
{
    if (in->normals) {
        for (size_t c = 0; c < m; c++) memcpy(out + 3 * c, in->normals + 3 * (size_t)chosen[c], 3 * sizeof *out);
        return 0;
    }
    size_t k = RS_MIN((size_t)BL_K, in->count), kc = RS_MIN((size_t)BL_K, m);
    uint32_t *nbr = rs__malloc_array(m, BL_K * sizeof *nbr);
    double *cx = rs__malloc_array(3 * m, sizeof *cx), d2[BL_K];
    rs__kdtree *kd = NULL;
    int rc = nbr && cx ? rs__kd_build(&kd, in->xyz, in->count) : RS_ENOMEM;
    for (size_t c = 0; rc == 0 && c < m; c++) {
        rs__kd_knn(kd, in->xyz + 3 * (size_t)chosen[c], k, nbr + c * k, d2);
        memcpy(cx + 3 * c, in->xyz + 3 * (size_t)chosen[c], 3 * sizeof *cx);
    }
    rs__kd_free(kd);
    kd = NULL;
    if (rc == 0) rs__normals_pca(out, in->xyz, nbr, k, NULL, 0, m);
    if (rc == 0) rc = rs__kd_build(&kd, cx, m);
    for (size_t c = 0; rc == 0 && c < m; c++) rs__kd_knn(kd, cx + 3 * c, kc, nbr + c * kc, d2);
    if (rc == 0) rc = rs__normals_orient(out, cx, nbr, kc, m, NULL, NULL);
    rs__kd_free(kd);
    free(cx);
    free(nbr);
    return rc;
}

/* The chosen points and their normals into out (labels handed over). */
static int subset_result(rs_baseline_result *out, const rs_points *in, const uint32_t *chosen, size_t m,
                         uint32_t *labels)
{
    out->xyz = rs__malloc_array(3 * m, sizeof *out->xyz);
    out->normals = rs__malloc_array(3 * m, sizeof *out->normals);
    if (!out->xyz || !out->normals) return RS_ENOMEM;
    for (size_t c = 0; c < m; c++) memcpy(out->xyz + 3 * c, in->xyz + 3 * (size_t)chosen[c], 3 * sizeof *out->xyz);
    RS_TRY(subset_normals(out->normals, in, chosen, m));
    out->labels = labels;
    out->count = m;
    return 0;
}

static int fps(const bl_input *b, const rs_points *in, size_t target, rs_baseline_result *out)
{
    fps_state f;
    memset(&f, 0, sizeof f);
    f.b = b;
    f.d2 = rs__malloc_array(b->n, sizeof *f.d2);
    f.labels = rs__malloc_array(b->n, sizeof *f.labels);
    uint32_t *chosen = rs__malloc_array(target, sizeof *chosen);
    int rc = RS_ENOMEM;
    if (f.d2 && f.labels && chosen && grid_build(&f.g, b, fps_cell_size(b, target)) == 0) {
        f.cmax = rs__malloc_array(f.g.cells, sizeof *f.cmax);
        f.carg = rs__malloc_array(f.g.cells, sizeof *f.carg);
        f.heap = rs__malloc_array(f.g.cells, sizeof *f.heap);
        f.hpos = rs__malloc_array(f.g.cells, sizeof *f.hpos);
    }
    if (f.cmax && f.carg && f.heap && f.hpos) {
        fps_run(&f, target, chosen, &out->parameter);
        out->searches = 1;
        rc = subset_result(out, in, chosen, target, f.labels);
        if (rc == 0) f.labels = NULL;   /* handed to out */
    }
    grid_free(&f.g);
    free(f.hpos);
    free(f.heap);
    free(f.carg);
    free(f.cmax);
    free(chosen);
    free(f.labels);
    free(f.d2);
    return rc;
}

/* ---- uniform random subset ---------------------------------------------------------------------- */
/* splitmix64 (Steele, Lea, Flood 2014): a full-period generator whose stream is fixed by its seed. */
static uint64_t splitmix64(uint64_t *s)
{
    uint64_t z = (*s += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

/* Uniform in [0, bound) without modulo bias (rejection of the incomplete last block). */
static uint64_t rand_below(uint64_t *s, uint64_t bound)
{
    uint64_t limit = UINT64_MAX - UINT64_MAX % bound, x;
    do x = splitmix64(s);
    while (x >= limit);
    return x % bound;
}

static int cmp_u32(const void *pa, const void *pb)
{
    uint32_t a = *(const uint32_t *)pa, b = *(const uint32_t *)pb;
    return a < b ? -1 : a > b;
}

/* labels[i] = index of the chosen point nearest to point i (the chosen points map to themselves). */
static int nearest_labels(const bl_input *b, const uint32_t *chosen, size_t m, uint32_t *labels)
{
    double *cx = rs__malloc_array(3 * m, sizeof *cx), d2;
    rs__kdtree *kd = NULL;
    if (!cx) return RS_ENOMEM;
    for (size_t c = 0; c < m; c++) memcpy(cx + 3 * c, b->xyz + 3 * (size_t)chosen[c], 3 * sizeof *cx);
    int rc = rs__kd_build(&kd, cx, m);
    for (size_t i = 0; rc == 0 && i < b->n; i++) rs__kd_knn(kd, b->xyz + 3 * i, 1, labels + i, &d2);
    for (size_t c = 0; rc == 0 && c < m; c++) labels[chosen[c]] = (uint32_t)c;
    rs__kd_free(kd);
    free(cx);
    return rc;
}

static int random_subset(const bl_input *b, const rs_points *in, size_t target, uint64_t seed,
                         rs_baseline_result *out)
{
    uint32_t *idx = rs__malloc_array(b->n, sizeof *idx);
    uint32_t *labels = rs__malloc_array(b->n, sizeof *labels);
    int rc = RS_ENOMEM;
    if (idx && labels) {
        uint64_t s = seed;
        for (size_t i = 0; i < b->n; i++) idx[i] = (uint32_t)i;
        for (size_t i = 0; i < target; i++) {   /* partial Fisher-Yates */
            size_t j = i + (size_t)rand_below(&s, (uint64_t)(b->n - i));
            uint32_t t = idx[i];
            idx[i] = idx[j];
            idx[j] = t;
        }
        qsort(idx, target, sizeof *idx, cmp_u32);
        rc = nearest_labels(b, idx, target, labels);
        if (rc == 0) rc = subset_result(out, in, idx, target, labels);
        if (rc == 0) labels = NULL;
        out->parameter = (double)seed;
        out->searches = 1;
    }
    free(labels);
    free(idx);
    return rc;
}

/* ---- entry point -------------------------------------------------------------------------------- */
rs_baseline_opts rs_baseline_opts_default(void)
{
    rs_baseline_opts o = {1};
    return o;
}

/* The clustering methods: the shared preparation (normals, the kNN graph if needed), the method's
 * search of its parameter. r is filled on success. 0 or RS_ENOMEM. */
static int clustering_run(rs_baseline_method m, const rs_points *in, size_t target, rs_baseline_result *r)
{
    bl_input b;
    uint32_t *best = rs__malloc_array(in->count, sizeof *best);
    uint32_t *tmp = m == RS_BASELINE_HIERARCHICAL ? NULL : rs__malloc_array(in->count, sizeof *tmp);
    int rc = RS_ENOMEM;
    if (!best || (m != RS_BASELINE_HIERARCHICAL && !tmp)) goto done;
    if ((rc = input_prepare(&b, in, m == RS_BASELINE_INCREMENTAL)) < 0) goto done_input;
    if (m == RS_BASELINE_INCREMENTAL) rc = incremental(&b, target, r, best, tmp);
    else if (m == RS_BASELINE_HIERARCHICAL) rc = hierarchical(&b, target, r, best);
    else rc = voxel(&b, target, r, best, tmp);
    if (rc == 0) best = NULL;   /* handed to r */
done_input:
    input_free(&b);
done:
    free(tmp);
    free(best);
    return rc;
}

/* The subset samplers: the bounding box alone is prepared, since normals are made for the chosen
 * points only. r is filled on success. 0 or RS_ENOMEM. */
static int subset_run(rs_baseline_method m, const rs_points *in, size_t target, uint64_t seed,
                      rs_baseline_result *r)
{
    bl_input b;
    memset(&b, 0, sizeof b);
    b.n = in->count;
    b.xyz = in->xyz;
    bbox(&b);
    return m == RS_BASELINE_FPS ? fps(&b, in, target, r) : random_subset(&b, in, target, seed, r);
}

int rs_baseline_run(rs_ctx *ctx, rs_baseline_method m, const rs_points *in, size_t target,
                    const rs_baseline_opts *opts, rs_baseline_result *out)
{
    if (!ctx) return RS_EPARAM;
    if (!in || !out || !in->xyz || !rs_baseline_name(m)) return rs__ctx_fail(ctx, RS_EPARAM, "baseline: bad argument");
    if (target == 0 || target > in->count) return rs__ctx_fail(ctx, RS_EPARAM, "baseline: target must be in [1, point count]");
    if (in->count >= UINT32_MAX) return rs__ctx_fail(ctx, RS_ERANGE, "baseline: too many points");
    rs_baseline_opts o = opts ? *opts : rs_baseline_opts_default();
    rs_baseline_result r;
    memset(&r, 0, sizeof r);
    int rc = m == RS_BASELINE_FPS || m == RS_BASELINE_RANDOM ? subset_run(m, in, target, o.seed, &r)
                                                              : clustering_run(m, in, target, &r);
    if (rc < 0) {
        rs_baseline_result_free(&r);
        return rs__ctx_fail(ctx, rc, "baseline: %s: %s", rs_baseline_name(m), rs_strerror(rc));
    }
    *out = r;
    return 0;
}
