/* baseline.c - the simplifiers the paper compares itself with: Pauly, Gross, Kobbelt 2002, "Efficient
 * simplification of point-sampled surfaces", section 3 (clustering methods), plus a voxel grid.
 * Each method has one size parameter (growth radius, variation bound, cell size) which is searched for
 * until the output count meets the target; every input point lands in exactly one cluster, and each
 * cluster is replaced by its centroid and the normalised mean of its (oriented) normals. */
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
    }
    return NULL;
}

int rs_baseline_from_name(const char *name, rs_baseline_method *out)
{
    for (int m = RS_BASELINE_INCREMENTAL; m <= RS_BASELINE_VOXEL; m++) {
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

/* Fill b from in; the kNN graph is built if need_graph or if normals must be estimated. */
static int input_prepare(bl_input *b, const rs_points *in, int need_graph)
{
    memset(b, 0, sizeof *b);
    b->n = in->count;
    b->xyz = in->xyz;
    double hi[3];
    for (int c = 0; c < 3; c++) b->lo[c] = hi[c] = in->xyz[c];
    for (size_t i = 0; i < b->n; i++) {
        for (int c = 0; c < 3; c++) {
            b->lo[c] = RS_MIN(b->lo[c], in->xyz[3 * i + c]);
            hi[c] = RS_MAX(hi[c], in->xyz[3 * i + c]);
        }
    }
    b->extent = RS_MAX(RS_MAX(hi[0] - b->lo[0], hi[1] - b->lo[1]), hi[2] - b->lo[2]);
    b->nrm = rs__malloc_array(3 * b->n, sizeof *b->nrm);
    if (!b->nrm) return RS_ENOMEM;
    if (need_graph || !in->normals) RS_TRY(build_graph(b));
    if (in->normals) {
        memcpy(b->nrm, in->normals, 3 * b->n * sizeof *b->nrm);
        return 0;
    }
    rs__normals_pca(b->nrm, b->xyz, b->nbr, BL_K, NULL, 0, b->n);
    return rs__normals_orient(b->nrm, b->xyz, b->nbr, BL_K, b->n, NULL);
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

/* ---- entry point -------------------------------------------------------------------------------- */
int rs_baseline_run(rs_ctx *ctx, rs_baseline_method m, const rs_points *in, size_t target,
                    rs_baseline_result *out)
{
    if (!ctx) return RS_EPARAM;
    if (!in || !out || !in->xyz || !rs_baseline_name(m)) return rs__ctx_fail(ctx, RS_EPARAM, "baseline: bad argument");
    if (target == 0 || target > in->count) return rs__ctx_fail(ctx, RS_EPARAM, "baseline: target must be in [1, point count]");
    if (in->count >= UINT32_MAX) return rs__ctx_fail(ctx, RS_ERANGE, "baseline: too many points");
    bl_input b;
    rs_baseline_result r;
    memset(&r, 0, sizeof r);
    uint32_t *best = rs__malloc_array(in->count, sizeof *best);
    uint32_t *tmp = m == RS_BASELINE_HIERARCHICAL ? NULL : rs__malloc_array(in->count, sizeof *tmp);
    int rc = RS_ENOMEM;
    if (!best || (m != RS_BASELINE_HIERARCHICAL && !tmp)) goto done;
    if ((rc = input_prepare(&b, in, m == RS_BASELINE_INCREMENTAL)) < 0) goto done_input;
    if (m == RS_BASELINE_INCREMENTAL) rc = incremental(&b, target, &r, best, tmp);
    else if (m == RS_BASELINE_HIERARCHICAL) rc = hierarchical(&b, target, &r, best);
    else rc = voxel(&b, target, &r, best, tmp);
    if (rc == 0) best = NULL;   /* handed to r */
done_input:
    input_free(&b);
done:
    free(tmp);
    free(best);
    if (rc < 0) {
        rs_baseline_result_free(&r);
        return rs__ctx_fail(ctx, rc, "baseline: out of memory");
    }
    *out = r;
    return 0;
}
