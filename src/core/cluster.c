/* cluster.c - top-down binary splitting of the mean-shift modes (paper, section 4.1).
 *
 * A set is split while it holds more than max_cluster modes or its variation
 * w_pos * D_pos + w_normal * D_nrm exceeds the threshold. Both come from covariance analysis of the
 * modes: D_pos = 3 l0 / (l0 + l1 + l2), the variance across the surface relative to the mean variance
 * per axis (l0 <= l1 <= l2 eigenvalues of the position covariance; 0 flat, 1 isotropic clump);
 * D_nrm = sqrt(tr C_n / 2) = sqrt((1 - |mean normal|^2) / 2), the RMS tilt of the unit normals per
 * tangent axis in radians (0 parallel, 1/sqrt 2 cancelling). README.md gives the measurements behind
 * these scales. A set is cut by the plane through its centroid normal to its major axis. Where the
 * modes carry class keys (a LiDAR classification) the sets start class-pure, one per class, so no
 * cluster mixes ground with a roof or a tree. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "core/core.h"

/* Two doubles, for two terms computed at once in one SSE2 register (GCC and Clang vectors: element-wise
 * IEEE operations, a scalar operand broadcast). */
typedef double v2d __attribute__((vector_size(16)));

/* Mean and covariance of the mode positions idx[0..n), relative to the first one. The sums are named
 * locals, kept in registers (through an array they stayed in memory, each add waiting on a store);
 * each adds the same terms in the same order as a loop over the upper triangle. */
static void position_moments(const double *pos, const uint32_t *idx, size_t n, double mean[3],
                             double cov[9])
{
    const double *o = &pos[3 * (size_t)idx[0]];
    double s0 = 0, s1 = 0, s2 = 0, s00 = 0, s01 = 0, s02 = 0, s11 = 0, s12 = 0, s22 = 0;
    for (size_t a = 0; a < n; a++) {
        const double *p = &pos[3 * (size_t)idx[a]];
        double d0 = p[0] - o[0], d1 = p[1] - o[1], d2 = p[2] - o[2];
        s0 += d0, s1 += d1, s2 += d2;
        s00 += d0 * d0, s01 += d0 * d1, s02 += d0 * d2;
        s11 += d1 * d1, s12 += d1 * d2, s22 += d2 * d2;
    }
    double s[3] = {s0, s1, s2}, ss[9] = {s00, s01, s02, s01, s11, s12, s02, s12, s22};
    for (int r = 0; r < 3; r++) mean[r] = s[r] / (double)n;
    for (int r = 0; r < 3; r++)
        for (int c = 0; c < 3; c++) cov[r * 3 + c] = ss[r * 3 + c] / (double)n - mean[r] * mean[c];
    for (int r = 0; r < 3; r++) mean[r] += o[r];
}

double rs__variation(const double *pos, const float *nrm, const uint32_t *idx, size_t n,
                     double w_pos, double w_normal, double *out_dpos, double *out_dnrm)
{
    double dpos = 0, dnrm = 0;
    if (n > 1) {
        double mean[3], cov[9], w[3], v[9];
        position_moments(pos, idx, n, mean, cov);
        rs__eig3(cov, w, v);
        double sum = RS_MAX(w[0], 0) + RS_MAX(w[1], 0) + RS_MAX(w[2], 0);
        dpos = sum > 0 ? 3.0 * RS_MAX(w[0], 0) / sum : 0;
        double m[3] = {0, 0, 0};
        for (size_t a = 0; a < n; a++)
            for (int d = 0; d < 3; d++) m[d] += nrm[3 * (size_t)idx[a] + d];
        double len2 = (m[0] * m[0] + m[1] * m[1] + m[2] * m[2]) / ((double)n * (double)n);
        dnrm = sqrt(RS_MAX(0.0, 1.0 - len2) / 2);
    }
    if (out_dpos) *out_dpos = dpos;
    if (out_dnrm) *out_dnrm = dnrm;
    return w_pos * dpos + w_normal * dnrm;
}

/* Stable partition of idx[0..n) by the side of the plane (c, axis); returns the left count.
 * Falls back to the median projection, then to halves, so both sides are never empty. */
static size_t split_set(uint32_t *idx, uint32_t *tmp, double *proj, size_t n, const double *pos)
{
    double mean[3], cov[9], w[3], v[9];
    position_moments(pos, idx, n, mean, cov);
    rs__eig3(cov, w, v);
    const double *axis = &v[6];
    /* The projections and, in the same pass, the partition at the centroid (cut 0): the left side
     * compacted in place (its cursor never passes the read one), the right side through tmp; both
     * stores made and one cursor advanced, so no branch depends on the side. */
    size_t l = 0, r = 0;
    for (size_t a = 0; a < n; a++) {
        const double *p = &pos[3 * (size_t)idx[a]];
        uint32_t x = idx[a];
        proj[a] = (p[0] - mean[0]) * axis[0] + (p[1] - mean[1]) * axis[1] + (p[2] - mean[2]) * axis[2];
        int lt = proj[a] < 0;
        idx[l] = x, tmp[r] = x;
        l += (size_t)lt, r += (size_t)!lt;
    }
    if (l > 0 && l < n) {
        memcpy(idx + l, tmp, r * sizeof *idx);
        return l;
    }
    /* Degenerate spread (one side empty): idx as it was (all right: tmp holds it), cut at the median
     * projection value. */
    if (l == 0) memcpy(idx, tmp, n * sizeof *idx);
    size_t below = 0;
    double lo = proj[0], hi = proj[0];
    for (size_t a = 1; a < n; a++) lo = RS_MIN(lo, proj[a]), hi = RS_MAX(hi, proj[a]);
    double cut = 0.5 * (lo + hi);
    for (size_t a = 0; a < n; a++) below += proj[a] < cut;
    if (below == 0 || below == n) return n / 2;   /* all equal: split by order */
    l = 0, r = 0;
    for (size_t a = 0; a < n; a++) {
        uint32_t x = idx[a];
        int lt = proj[a] < cut;
        idx[l] = x, tmp[r] = x;
        l += (size_t)lt, r += (size_t)!lt;
    }
    memcpy(idx + below, tmp, (n - below) * sizeof *idx);
    return below;
}

/* ---- class-pure sets ------------------------------------------------------------------------- */
typedef struct keyed {
    uint32_t key, at;      /* class key, position in order */
} keyed;

static int cmp_keyed(const void *x, const void *y)
{
    const keyed *a = x, *b = y;
    if (a->key != b->key) return a->key > b->key ? 1 : -1;
    return (a->at > b->at) - (a->at < b->at);
}

int rs__class_split(uint32_t *order, size_t n, const uint32_t *cls, uint32_t **out_starts, size_t *out_count)
{
    size_t mixed = 0;
    for (size_t a = 1; a < n && !mixed; a++) mixed = cls[order[a]] != cls[order[0]];
    if (!mixed) {   /* one run (or none): order as it is */
        uint32_t *starts = rs__malloc_array(2, sizeof *starts);
        if (!starts) return RS_ENOMEM;
        starts[0] = 0, starts[1] = (uint32_t)n;
        *out_starts = starts;
        *out_count = n > 0;
        return 0;
    }
    keyed *k = rs__malloc_array(n, sizeof *k);
    uint32_t *tmp = rs__malloc_array(n, sizeof *tmp), *starts = NULL;
    if (!k || !tmp) goto fail;
    for (size_t a = 0; a < n; a++) k[a] = (keyed){cls[order[a]], (uint32_t)a};
    qsort(k, n, sizeof *k, cmp_keyed);   /* (key, position): stable, deterministic */
    size_t count = 1;
    for (size_t a = 1; a < n; a++) count += k[a].key != k[a - 1].key;
    if (!(starts = rs__malloc_array(count + 1, sizeof *starts))) goto fail;
    starts[0] = 0, starts[count] = (uint32_t)n;
    for (size_t a = 0, c = 0; a < n; a++) {
        if (a > 0 && k[a].key != k[a - 1].key) starts[++c] = (uint32_t)a;
        tmp[a] = order[k[a].at];
    }
    memcpy(order, tmp, n * sizeof *order);
    free(k), free(tmp);
    *out_starts = starts;
    *out_count = count;
    return 0;
fail:
    free(k), free(tmp);
    return RS_ENOMEM;
}

typedef struct span {
    size_t b, e;
} span;

int rs__cluster(uint32_t *order, size_t n, uint32_t **out_starts, size_t *out_count,
                const double *pos, const float *nrm, const rs_params *p, const uint32_t *cls,
                volatile const int *cancel)
{
    uint32_t *tmp = rs__malloc_array(n, sizeof *tmp);
    double *proj = rs__malloc_array(n, sizeof *proj);
    span *stack = rs__malloc_array(n + 1, sizeof *stack);
    uint32_t *starts = NULL, *runs = NULL;
    size_t starts_cap = 0, count = 0, top = 0, nruns = 0;
    int rc = RS_ENOMEM;
    if (!tmp || !proj || !stack) goto done;
    if (cls && rs__class_split(order, n, cls, &runs, &nruns) < 0) goto done;
    for (size_t c = nruns; c > 0; c--) stack[top++] = (span){runs[c - 1], runs[c]};   /* the first class first */
    if (n && !cls) stack[top++] = (span){0, n};
    while (top) {
        if (cancel && *cancel) {
            rc = RS_EINTERRUPTED;
            goto done;
        }
        span s = stack[--top];
        size_t m = s.e - s.b;
        int split = m > p->max_cluster ||
                    (m > 1 && rs__variation(pos, nrm, order + s.b, m, p->w_pos, p->w_normal, NULL, NULL) >
                                  p->threshold);
        if (split) {
            size_t left = split_set(order + s.b, tmp, proj, m, pos);
            stack[top++] = (span){s.b + left, s.e};  /* right first: the left half is emitted first */
            stack[top++] = (span){s.b, s.b + left};
            continue;
        }
        if (rs__grow((void **)&starts, &starts_cap, count + 2, sizeof *starts) < 0) goto done;
        starts[count++] = (uint32_t)s.b;
    }
    if (rs__grow((void **)&starts, &starts_cap, count + 1, sizeof *starts) < 0) goto done;
    starts[count] = (uint32_t)n;
    *out_starts = starts;
    *out_count = count;
    starts = NULL;
    rc = 0;
done:
    free(tmp);
    free(proj);
    free(stack);
    free(starts);
    free(runs);
    return rc;
}

/* ---- size-controlled splitting --------------------------------------------------------------- */
/* A set of the quota splitting: order[b, e), its weight mass. */
typedef struct qspan {
    size_t b, e;
    double mass;
    int oversize;          /* members farther than SIZE_CAP kNN radii from their centroid */
} qspan;

/* 1 if span x is split before span y: oversize sets first, then larger mass, then more modes, then
 * the smaller start. Sets that cannot be split (one mode) come last. A strict total order, so the
 * result is deterministic. */
static int qspan_before(const qspan *x, const qspan *y)
{
    int xs = x->e - x->b > 1, ys = y->e - y->b > 1;
    if (xs != ys) return xs;
    if (x->oversize != y->oversize) return x->oversize;
    if (x->mass != y->mass) return x->mass > y->mass;
    if (x->e - x->b != y->e - y->b) return x->e - x->b > y->e - y->b;
    return x->b < y->b;
}

static void heap_push(qspan *h, size_t *n, qspan s)
{
    size_t i = (*n)++;
    while (i > 0 && qspan_before(&s, &h[(i - 1) / 2])) {
        h[i] = h[(i - 1) / 2];
        i = (i - 1) / 2;
    }
    h[i] = s;
}

static qspan heap_pop(qspan *h, size_t *n)
{
    qspan top = h[0], last = h[--*n];
    size_t i = 0;
    for (;;) {
        size_t c = 2 * i + 1;
        if (c >= *n) break;
        if (c + 1 < *n && qspan_before(&h[c + 1], &h[c])) c++;
        if (!qspan_before(&h[c], &last)) break;
        h[i] = h[c];
        i = c;
    }
    if (*n) h[i] = last;
    return top;
}

/* Priority of the set idx[0..n) = order[b, b + n): its weight mass, raised by the square of its
 * stretch where its members spread farther than STRETCH_MAX times the radius m compact points would
 * cover (r_k sqrt(m / k), r_k the mean kNN radius; a set cutting across two sheets of the surface);
 * oversize if a member is farther than SIZE_CAP r_k from the centroid (its splat would stand out of
 * the sampling: such sets are split first, which bounds the splat size in flat regions). */
#define STRETCH_MAX 2.0
#define SIZE_CAP 3.5
static qspan span_priority(const uint32_t *idx, size_t b, size_t n, const rs__quota_in *in)
{
    qspan out = {b, b + n, 0, 0};
    if (!in->xyz || n < 2) {
        double s = 0;
        for (size_t a = 0; a < n; a++) s += in->weight ? in->weight[idx[a]] : 1.0;
        out.mass = s;
        return out;
    }
    /* Sums in named locals (registers), each term added in the order of a loop over the axes; the
     * mass in the centroid's pass. The divisions bound the loop: two members' are made at once, an
     * SSE2 division a coordinate, then added one after the other (the same terms in the same order). */
    double s = 0, c0 = 0, c1 = 0, c2 = 0, rs = 0, e2 = 0, dn = (double)n;
    const double *o = &in->xyz[3 * (size_t)idx[0]];
    size_t a = 0;
    for (; a + 1 < n; a += 2) {
        const double *p = &in->xyz[3 * (size_t)idx[a]], *q = &in->xyz[3 * (size_t)idx[a + 1]];
        v2d t0 = (v2d){p[0] - o[0], q[0] - o[0]} / dn, t1 = (v2d){p[1] - o[1], q[1] - o[1]} / dn;
        v2d t2 = (v2d){p[2] - o[2], q[2] - o[2]} / dn;
        s += in->weight ? in->weight[idx[a]] : 1.0;
        c0 += t0[0], c1 += t1[0], c2 += t2[0];
        rs += in->r[idx[a]];
        s += in->weight ? in->weight[idx[a + 1]] : 1.0;
        c0 += t0[1], c1 += t1[1], c2 += t2[1];
        rs += in->r[idx[a + 1]];
    }
    for (; a < n; a++) {
        const double *p = &in->xyz[3 * (size_t)idx[a]];
        s += in->weight ? in->weight[idx[a]] : 1.0;
        c0 += (p[0] - o[0]) / dn, c1 += (p[1] - o[1]) / dn, c2 += (p[2] - o[2]) / dn;
        rs += in->r[idx[a]];
    }
    out.mass = s;
    for (a = 0; a < n; a++) {
        const double *p = &in->xyz[3 * (size_t)idx[a]];
        double t0 = p[0] - o[0] - c0, t1 = p[1] - o[1] - c1, t2 = p[2] - o[2] - c2;
        double d2 = 0;
        d2 += t0 * t0, d2 += t1 * t1, d2 += t2 * t2;
        e2 = RS_MAX(e2, d2);
    }
    double expect = rs / (double)n * sqrt(RS_MAX((double)n, (double)in->k) / (double)in->k);
    double stretch = expect > 0 ? sqrt(e2) / (STRETCH_MAX * expect) : 1;
    if (stretch > 1) out.mass *= stretch * stretch;
    out.oversize = sqrt(e2) > SIZE_CAP * rs / (double)n;
    return out;
}

static int cmp_qspan_start(const void *x, const void *y)
{
    const qspan *a = x, *b = y;
    return (a->b > b->b) - (a->b < b->b);
}

int rs__cluster_quota(uint32_t *order, size_t n, size_t quota, uint32_t **out_starts, size_t *out_count,
                      const double *pos, const rs__quota_in *in)
{
    quota = RS_MIN(RS_MAX(quota, (size_t)1), RS_MAX(n, (size_t)1));
    uint32_t *runs = NULL;
    size_t nruns = 0;
    if (in->cls) RS_TRY(rs__class_split(order, n, in->cls, &runs, &nruns));
    size_t cap = RS_MAX(quota, nruns);   /* more classes than quota: one cluster per class */
    uint32_t *tmp = rs__malloc_array(n, sizeof *tmp);
    double *proj = rs__malloc_array(n, sizeof *proj);
    qspan *heap = rs__malloc_array(cap + 1, sizeof *heap);
    uint32_t *starts = rs__malloc_array(cap + 1, sizeof *starts);
    int rc = RS_ENOMEM;
    size_t count = 0;
    if (!tmp || !proj || !heap || !starts) goto done;
    /* Class-pure sets from the start: a plane cut of a pure set is pure, and each class's share of
     * the quota then follows its weight mass like any other set's. */
    for (size_t c = 0; c < nruns; c++) heap_push(heap, &count, span_priority(order + runs[c], runs[c], runs[c + 1] - runs[c], in));
    if (n && !in->cls) heap_push(heap, &count, span_priority(order, 0, n, in));
    while (count > 0 && count < quota && heap[0].e - heap[0].b > 1) {
        if (in->cancel && *in->cancel) {
            rc = RS_EINTERRUPTED;
            goto done;
        }
        qspan s = heap_pop(heap, &count);
        size_t m = s.e - s.b, left = split_set(order + s.b, tmp, proj, m, pos);
        heap_push(heap, &count, span_priority(order + s.b, s.b, left, in));
        heap_push(heap, &count, span_priority(order + s.b + left, s.b + left, m - left, in));
    }
    qsort(heap, count, sizeof *heap, cmp_qspan_start);
    for (size_t c = 0; c < count; c++) starts[c] = (uint32_t)heap[c].b;
    starts[count] = (uint32_t)n;
    *out_starts = starts;
    *out_count = count;
    starts = NULL;
    rc = 0;
done:
    free(tmp);
    free(proj);
    free(heap);
    free(starts);
    free(runs);
    return rc;
}

int rs__cluster_split(uint32_t *order, uint32_t **starts, size_t *count, const uint8_t *split,
                      const double *pos)
{
    size_t n = (*starts)[*count], add = 0;
    for (size_t c = 0; c < *count; c++) add += split[c] && (*starts)[c + 1] - (*starts)[c] > 1;
    uint32_t *ns = rs__malloc_array(*count + add + 1, sizeof *ns);
    uint32_t *tmp = rs__malloc_array(n, sizeof *tmp);
    double *proj = rs__malloc_array(n, sizeof *proj);
    int rc = ns && tmp && proj ? 0 : RS_ENOMEM;
    size_t k = 0;
    for (size_t c = 0; rc == 0 && c < *count; c++) {
        size_t b = (*starts)[c], m = (*starts)[c + 1] - b;
        ns[k++] = (uint32_t)b;
        if (split[c] && m > 1) ns[k++] = (uint32_t)(b + split_set(order + b, tmp, proj, m, pos));
    }
    if (rc == 0) {
        ns[k] = (uint32_t)n;
        free(*starts);
        *starts = ns;
        *count = k;
        ns = NULL;
    }
    free(ns);
    free(tmp);
    free(proj);
    return rc;
}
