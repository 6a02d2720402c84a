/* grid.c - the adaptive tile grid of the streaming engine, pure computation.
 *
 * A deterministic hashed sample of the input stream stands in for the whole cloud; the bounding box
 * is cut recursively at the sample mean along the axis of largest spread (the core's own top-down
 * split, axis-aligned) until a node's estimated point count fits one tile, so dense regions (a statue beside a sparse room, overlapping LiDAR strips) get
 * small tiles and empty space gets none. Also: box distances, radius maps, and the halo width derived from a kNN radius and the distance to
 * the faces another tile lies behind. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "stream/stream.h"

#define MAX_DEPTH 60

rs__box rs__box_empty(void)
{
    rs__box b;
    for (int d = 0; d < 3; d++) b.lo[d] = INFINITY, b.hi[d] = -INFINITY;
    return b;
}

void rs__box_add(rs__box *b, const double *xyz, size_t n)
{
    for (size_t i = 0; i < n; i++)
        for (int d = 0; d < 3; d++) {
            double v = xyz[3 * i + d];
            if (v < b->lo[d]) b->lo[d] = v;
            if (v > b->hi[d]) b->hi[d] = v;
        }
}

double rs__box_dist(const rs__box *b, const double p[3])
{
    double s = 0;
    for (int d = 0; d < 3; d++) {
        double g = RS_MAX(0.0, RS_MAX(b->lo[d] - p[d], p[d] - b->hi[d]));
        s += g * g;
    }
    return sqrt(s);
}

double rs__box_gap(const rs__box *a, const rs__box *b)
{
    double s = 0;
    for (int d = 0; d < 3; d++) {
        double g = RS_MAX(0.0, RS_MAX(a->lo[d] - b->hi[d], b->lo[d] - a->hi[d]));
        s += g * g;
    }
    return sqrt(s);
}

/* ---- sample ------------------------------------------------------------------------------------ */
/* splitmix64 finaliser: the sample must not alias with periodic input orders (scan lines). */
static uint32_t hash_index(uint64_t i)
{
    uint64_t z = i + 0x9e3779b97f4a7c15ull;
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    return (uint32_t)(z ^ (z >> 31));
}

int rs__sample_init(rs__sample *s, size_t cap)
{
    memset(s, 0, sizeof *s);
    s->xyz = rs__malloc_array(cap, 3 * sizeof(double));
    s->hash = rs__malloc_array(cap, sizeof(uint32_t));
    s->cap = cap;
    if (!s->xyz || !s->hash || cap < 2) {
        rs__sample_free(s);
        return RS_ENOMEM;
    }
    return 0;
}

void rs__sample_free(rs__sample *s)
{
    free(s->xyz);
    free(s->hash);
    memset(s, 0, sizeof *s);
}

/* Raise the level by one, keeping the points whose hash still qualifies. */
static void sample_halve(rs__sample *s)
{
    s->level++;
    uint32_t mask = (uint32_t)((1ull << s->level) - 1);
    size_t k = 0;
    for (size_t i = 0; i < s->count; i++) {
        if (s->hash[i] & mask) continue;
        memmove(&s->xyz[3 * k], &s->xyz[3 * i], 3 * sizeof(double));
        s->hash[k++] = s->hash[i];
    }
    s->count = k;
}

void rs__sample_add(rs__sample *s, const double *xyz, size_t n)
{
    for (size_t i = 0; i < n; i++) {
        uint32_t h = hash_index(s->seen + i);
        if (s->level >= 32 || (h & (uint32_t)((1ull << s->level) - 1))) continue;
        while (s->count == s->cap && s->level < 32) sample_halve(s);
        if (s->level >= 32 || (h & (uint32_t)((1ull << s->level) - 1))) continue;
        memcpy(&s->xyz[3 * s->count], &xyz[3 * i], 3 * sizeof(double));
        s->hash[s->count++] = h;
    }
    s->seen += n;
}

/* ---- tile grid --------------------------------------------------------------------------------- */
void rs__grid_free(rs__grid *g)
{
    free(g->nodes);
    free(g->tile_node);
    memset(g, 0, sizeof *g);
}

static int new_node(rs__grid *g, const rs__box *box)
{
    if (rs__grow((void **)&g->nodes, &g->node_cap, g->node_count + 1, sizeof *g->nodes) < 0) return -1;
    rs__gnode *n = &g->nodes[g->node_count];
    memset(n, 0, sizeof *n);
    n->box = *box, n->child = -1, n->tile = -1;
    return (int)g->node_count++;
}

/* k-th smallest of v[0..n) (v reordered). */
static double select_kth(double *v, size_t n, size_t k)
{
    size_t b = 0, e = n;
    while (e - b > 1) {
        double pivot = v[b + (e - b) / 2];
        size_t lt = b, i = b, gt = e;
        while (i < gt) {
            double x = v[i];
            if (x < pivot) v[i] = v[lt], v[lt++] = x, i++;
            else if (x > pivot) v[i] = v[--gt], v[gt] = x;
            else i++;
        }
        if (k < lt) e = lt;
        else if (k >= gt) b = gt;
        else return pivot;
    }
    return v[b];
}

/* A split value of the points pts[0..n) along axis that leaves both sides non-empty (left: < split),
 * near the median; returns 0 if every point has the same coordinate. tmp holds n doubles. */
static int median_split(const double *pts, size_t n, int axis, double *tmp, double *out)
{
    for (size_t i = 0; i < n; i++) tmp[i] = pts[3 * i + axis];
    double m = select_kth(tmp, n, n / 2), above = INFINITY;
    size_t below = 0;
    for (size_t i = 0; i < n; i++) {
        double v = pts[3 * i + axis];
        below += v < m;
        if (v > m && v < above) above = v;
    }
    if (below > 0) return *out = m, 1;
    if (above < INFINITY) return *out = above, 1;
    return 0;
}

/* Stable-enough in-place partition of pts[0..n) by pts[axis] < split; returns the left count. */
static size_t partition_points(double *pts, size_t n, int axis, double split)
{
    size_t l = 0;
    for (size_t i = 0; i < n; i++)
        if (pts[3 * i + axis] < split) {
            double t[3];
            memcpy(t, &pts[3 * l], sizeof t);
            memmove(&pts[3 * l], &pts[3 * i], sizeof t);
            memcpy(&pts[3 * i], t, sizeof t);
            l++;
        }
    return l;
}

typedef struct build_job {
    rs__grid *g;
    double *tmp, scale, tile_points;
    const double *first;   /* the point whose tile is numbered 0, or NULL */
} build_job;

/* Split value at the mean of the points along axis (the plane of the core's own top-down splitting,
 * so tiles reproduce the top of the cluster hierarchy of a single tile); the median if that leaves a
 * side empty. 0 if the points cannot be separated along axis. */
static int mean_split(const double *pts, size_t n, int axis, double *tmp, double *out)
{
    double s = 0;
    for (size_t i = 0; i < n; i++) s += pts[3 * i + axis] - pts[axis];
    double m = pts[axis] + s / (double)n;
    size_t below = 0;
    for (size_t i = 0; i < n; i++) below += pts[3 * i + axis] < m;
    if (below > 0 && below < n) return *out = m, 1;
    return median_split(pts, n, axis, tmp, out);
}

/* Axes by decreasing variance of the points. */
static void axes_by_spread(const double *pts, size_t n, int order[3])
{
    double mean[3] = {0, 0, 0}, var[3] = {0, 0, 0};
    for (size_t i = 0; i < n; i++)
        for (int d = 0; d < 3; d++) mean[d] += pts[3 * i + d] / (double)n;
    for (size_t i = 0; i < n; i++)
        for (int d = 0; d < 3; d++) var[d] += (pts[3 * i + d] - mean[d]) * (pts[3 * i + d] - mean[d]);
    order[0] = 0, order[1] = 1, order[2] = 2;
    for (int i = 0; i < 3; i++)
        for (int j = i + 1; j < 3; j++)
            if (var[order[j]] > var[order[i]]) {
                int t = order[i];
                order[i] = order[j], order[j] = t;
            }
}

/* Split node ni holding sample points pts[0..n) until it fits a tile; leaves numbered depth-first.
 * Where the node holds j->first (on_path) the child holding it goes first, so its tile is tile 0;
 * elsewhere bit a of sense picks the high side of an axis-a split first. The child numbered second
 * starts on the side of the split plane, so the first tile of every subtree touches the tiles
 * numbered before it (the commit's orientation vote needs a committed neighbour). With no first
 * point that is plain left-first order. */
static int build_node(build_job *j, int ni, double *pts, size_t n, int depth, int on_path, unsigned sense)
{
    rs__grid *g = j->g;
    double split = 0;
    int axis = -1, order[3];
    axes_by_spread(pts, n, order);
    if ((double)n * j->scale > j->tile_points && depth < MAX_DEPTH)
        for (int a = 0; a < 3 && axis < 0; a++)
            if (mean_split(pts, n, order[a], j->tmp, &split)) axis = order[a];
    if (axis < 0) {
        if (rs__grow((void **)&g->tile_node, &g->tile_cap, g->tile_count + 1, sizeof *g->tile_node) < 0)
            return RS_ENOMEM;
        g->nodes[ni].tile = (int32_t)g->tile_count;
        g->tile_node[g->tile_count++] = (uint32_t)ni;
        return 0;
    }
    /* the plane in the input's coordinates, and the sample cut where rs__grid_locate will cut */
    double plane = g->origin[axis] + split;
    split = plane - g->origin[axis];
    size_t left = partition_points(pts, n, axis, split);
    rs__box lb = g->nodes[ni].box, rb = lb;
    lb.hi[axis] = plane, rb.lo[axis] = plane;
    int l = new_node(g, &lb), r = new_node(g, &rb);
    if (l < 0 || r < 0) return RS_ENOMEM;
    g->nodes[ni].child = l, g->nodes[ni].split = plane, g->nodes[ni].axis = (uint8_t)axis;
    unsigned bit = 1u << axis;
    int high_first = on_path ? !(j->first[axis] < split) : (sense & bit) != 0;
    if (high_first) {   /* then the low side, from the plane: its high end first */
        RS_TRY(build_node(j, r, pts + 3 * left, n - left, depth + 1, on_path, sense));
        return build_node(j, l, pts, left, depth + 1, 0, sense | bit);
    }
    RS_TRY(build_node(j, l, pts, left, depth + 1, on_path, sense));
    return build_node(j, r, pts + 3 * left, n - left, depth + 1, 0, sense & ~bit);
}

void rs__grid_origin(const rs__box *b, double o[3])
{
    double side = 0;
    for (int d = 0; d < 3; d++) side = RS_MAX(side, b->hi[d] - b->lo[d]);
    int e;
    (void)frexp(side, &e);   /* 2^(e-1) <= side < 2^e */
    double u = ldexp(1.0, e + 1);
    for (int d = 0; d < 3; d++) {
        double m = side > 0 && isfinite(side) ? nearbyint((b->lo[d] + 0.5 * (b->hi[d] - b->lo[d])) / u) : 0;
        o[d] = fabs(m) <= 1 ? 0 : m * u;
    }
}

/* Move the n points xyz by sign * o (exact both ways for points of the box, rs__grid_origin). */
static void shift_points(double *xyz, size_t n, const double o[3], double sign)
{
    if (o[0] == 0 && o[1] == 0 && o[2] == 0) return;
    for (size_t i = 0; i < n; i++)
        for (int d = 0; d < 3; d++) xyz[3 * i + d] += sign * o[d];
}

/* The sample's means, spreads and split planes are computed relative to the grid's origin (on the
 * sample moved by -origin, moved back after), so they are the same numbers wherever the cloud lies;
 * the boxes and splits are stored in the input's coordinates (origin + plane). */
int rs__grid_build(rs__grid *g, const rs__box *bbox, double *sample_xyz, size_t n, double scale,
                   double tile_points, const double first[3])
{
    memset(g, 0, sizeof *g);
    g->bbox = *bbox;
    rs__grid_origin(bbox, g->origin);
    double first_rel[3];
    for (int d = 0; first && d < 3; d++) first_rel[d] = first[d] - g->origin[d];
    build_job j = {g, rs__malloc_array(n, sizeof(double)), scale, tile_points, first ? first_rel : NULL};
    int rc = j.tmp && new_node(g, bbox) == 0 ? 0 : RS_ENOMEM;
    shift_points(sample_xyz, n, g->origin, -1);
    if (rc == 0) rc = build_node(&j, 0, sample_xyz, n, 0, first != NULL, 0);
    shift_points(sample_xyz, n, g->origin, 1);
    free(j.tmp);
    if (rc < 0) rs__grid_free(g);
    return rc;
}

uint32_t rs__grid_locate(const rs__grid *g, const double p[3])
{
    const rs__gnode *n = &g->nodes[0];
    while (n->child >= 0) n = &g->nodes[n->child + (p[n->axis] < n->split ? 0 : 1)];
    return (uint32_t)n->tile;
}

const rs__box *rs__grid_box(const rs__grid *g, uint32_t tile) { return &g->nodes[g->tile_node[tile]].box; }

typedef struct near_job {
    const rs__grid *g;
    const rs__box *b;
    double dist;
    uint32_t self, *out;
    size_t count, cap;
} near_job;

static int near_node(near_job *j, int ni)
{
    const rs__gnode *n = &j->g->nodes[ni];
    if (rs__box_gap(&n->box, j->b) > j->dist) return 0;
    if (n->child >= 0) {
        RS_TRY(near_node(j, n->child));
        return near_node(j, n->child + 1);
    }
    if ((uint32_t)n->tile == j->self) return 0;
    RS_TRY(rs__grow((void **)&j->out, &j->cap, j->count + 1, sizeof *j->out));
    j->out[j->count++] = (uint32_t)n->tile;
    return 0;
}

static int cmp_u32(const void *a, const void *b)
{
    uint32_t x = *(const uint32_t *)a, y = *(const uint32_t *)b;
    return (x > y) - (x < y);
}

/* The walk visits leaves in tree order, which is tile order only when no subtree is numbered
 * right-first (rs__grid_build with a first point): sort. */
int rs__grid_near(const rs__grid *g, const rs__box *b, double dist, uint32_t self, uint32_t **out,
                  size_t *out_count)
{
    near_job j = {g, b, dist, self, NULL, 0, 0};
    int rc = near_node(&j, 0);
    if (rc < 0) {
        free(j.out);
        return rc;
    }
    if (j.count > 1) qsort(j.out, j.count, sizeof *j.out, cmp_u32);
    *out = j.out;
    *out_count = j.count;
    return 0;
}

/* ---- radius maps ------------------------------------------------------------------------------- */
int rs__rmap_init(rs__rmap *m, const rs__box *box, int max_cells)
{
    double ext = 0;
    for (int d = 0; d < 3; d++) ext = RS_MAX(ext, box->hi[d] - box->lo[d]);
    m->box = *box;
    m->cell = ext > 0 ? ext / max_cells : 1.0;
    size_t cells = 1;
    for (int d = 0; d < 3; d++) {
        m->dim[d] = RS_MIN(max_cells, RS_MAX(1, (int)ceil((box->hi[d] - box->lo[d]) / m->cell)));
        cells *= (size_t)m->dim[d];
    }
    m->cells = cells;
    m->r = rs__calloc_array(cells, sizeof *m->r);
    return m->r ? 0 : RS_ENOMEM;
}

void rs__rmap_free(rs__rmap *m)
{
    free(m->r);
    memset(m, 0, sizeof *m);
}

/* Cell index of coordinate x along axis d, x clamped into the box. */
static int rmap_index(const rs__rmap *m, int d, double x)
{
    double f = floor((x - m->box.lo[d]) / m->cell);
    return f < 0 ? 0 : f >= m->dim[d] ? m->dim[d] - 1 : (int)f;
}

/* Cell of p, p clamped into the box. */
static size_t rmap_cell(const rs__rmap *m, const double p[3])
{
    size_t c = 0;
    for (int d = 2; d >= 0; d--) c = c * (size_t)m->dim[d] + (size_t)rmap_index(m, d, p[d]);
    return c;
}

void rs__rmap_add(rs__rmap *m, const double p[3], float r)
{
    float *c = &m->r[rmap_cell(m, p)];
    if (r > *c) *c = r;
}

double rs__rmap_get(const rs__rmap *m, const double p[3]) { return m->r ? m->r[rmap_cell(m, p)] : 0; }

double rs__rmap_max(const rs__rmap *m)
{
    float x = 0;
    for (size_t c = 0; c < m->cells; c++) x = RS_MAX(x, m->r[c]);
    return x;
}

double rs__rmap_region_max(const rs__rmap *m, const rs__box *region, int *empty)
{
    int lo[3], hi[3];
    *empty = 0;
    if (!m->r) return *empty = 1, 0.0;
    for (int d = 0; d < 3; d++) {   /* rounding of the region's bounds: one cell of slack each side */
        lo[d] = RS_MAX(0, rmap_index(m, d, RS_MIN(region->lo[d], region->hi[d])) - 1);
        hi[d] = RS_MIN(m->dim[d] - 1, rmap_index(m, d, RS_MAX(region->lo[d], region->hi[d])) + 1);
    }
    float x = 0;
    for (int k = lo[2]; k <= hi[2]; k++)
        for (int j = lo[1]; j <= hi[1]; j++) {
            const float *row = &m->r[((size_t)k * (size_t)m->dim[1] + (size_t)j) * (size_t)m->dim[0]];
            for (int i = lo[0]; i <= hi[0]; i++) {
                x = RS_MAX(x, row[i]);
                *empty |= row[i] == 0;
            }
        }
    return x;
}

/* ---- halo geometry ----------------------------------------------------------------------------- */
/* For a kNN radius r (on a surface, a disc of radius r holds k points):
 *  - a core point's kNN and adaptive neighbourhood lie within r of it, and the mean-shift only
 *    averages that fixed neighbourhood;
 *  - the PCA normals of those neighbours use their own kNN: within r + r = 2r of the core point;
 *  - the splat fit gathers the points within rho = max(member extent, mean h) of the cluster centroid.
 *    A cluster holds at most max_cluster modes; modes of that many points span a disc of radius about
 *    r sqrt(max_cluster / k) and a point lies within r of its mode, so the extent is at most about
 *    2 r sqrt(max_cluster / k) (elongated clusters) + r; the centroid is inside the tile.
 * The halo is the largest of these with a safety factor of 1.25 for the spread of r within a tile. */
double rs__halo_width(double r, const rs_params *p)
{
    double fit = 1.0 + 2.0 * sqrt((double)p->max_cluster / (double)RS_MAX(p->k, 1u));
    return 1.25 * r * RS_MAX(2.0, fit);
}

/* The faces of b on the bounding box have no neighbour: points within the shell width of the other
 * faces form the tile's shell, and only through them can a cluster reach another tile. */
double rs__inner_face_dist(const rs__box *b, const rs__box *bbox, const double p[3])
{
    double d = INFINITY;
    for (int a = 0; a < 3; a++) {
        if (b->lo[a] > bbox->lo[a]) d = RS_MIN(d, p[a] - b->lo[a]);
        if (b->hi[a] < bbox->hi[a]) d = RS_MIN(d, b->hi[a] - p[a]);
    }
    return d;
}

int rs__cmp_float(const void *a, const void *b)
{
    float x = *(const float *)a, y = *(const float *)b;
    return (x > y) - (x < y);
}
