/* coverage.c - how far the input lies from the splats' discs (issue 10, the --max-error promise).
 *
 * The distance from a point to a splat is its 3D distance to the filled ellipse in the splat's
 * tangent plane. The minimum over all splats is exact: splats are grouped by size class (major
 * semi-axis within a factor 2), each class with a kd-tree over its centres; a splat of class c can be
 * nearer than the best found so far, D, only if its centre is within D + (largest axis of c). */
#include <math.h>
#include <stdatomic.h>
#include <stdlib.h>
#include <string.h>

#include "core/core.h"
#include "resplat_tools.h"

#define COV_GRAIN 1024       /* queries per parallel chunk */
#define ELLIPSE_ITER 100     /* cap on Newton steps of the ellipse's closest point */
#define ELLIPSE_REL 1e-14    /* Newton stops when a step is this small relative to t */

typedef struct size_class {
    double *centre;          /* 3 * count, owned */
    uint32_t *splat;         /* count: index into rs_coverage.s */
    size_t count;
    double reach;            /* largest semi-axis of the class */
    rs__kdtree *kd;
} size_class;

struct rs_coverage {
    rs_ctx *ctx;             /* borrowed: receives the messages of failures */
    rs_splat *s;             /* copy of the splats */
    size_t n, classes;
    size_class *cls;
    unsigned threads;
    rs__pool *pool;          /* threads - 1 workers, started once (NULL for one thread) */
};

/* Distance from (x, y), x, y >= 0, outside the ellipse x^2/a^2 + y^2/b^2 = 1 (a >= b > 0), to it: the
 * closest point is (a^2 x / (t + a^2), b^2 y / (t + b^2)) for the root t > 0 of
 * F(t) = (a x / (t + a^2))^2 + (b y / (t + b^2))^2 - 1 (Eberly, "Distance from a point to an ellipse").
 * F is convex and decreasing, and F(t0) >= 0 at t0 = max(a x - a^2, b y - b^2) (one term is 1 there),
 * so Newton's steps from t0 rise monotonically to the root without overshooting. */
static double ellipse_gap(double a, double b, double x, double y)
{
    double t = RS_MAX(RS_MAX(a * x - a * a, b * y - b * b), 0.0);
    for (int it = 0; it < ELLIPSE_ITER; it++) {
        double pa = t + a * a, pb = t + b * b, u = a * x / pa, v = b * y / pb;
        double f = u * u + v * v - 1, df = -2 * (u * u / pa + v * v / pb);
        if (!(f > 0) || !(df < 0)) break;
        double dt = -f / df;
        t += dt;
        if (dt <= ELLIPSE_REL * t) break;
    }
    double px = a * a * x / (t + a * a), py = b * b * y / (t + b * b);
    return sqrt((x - px) * (x - px) + (y - py) * (y - py));
}

/* In-plane distance from (x, y) to the filled ellipse of semi-axes a (along x) and b (along y). */
static double disc_gap(double a, double b, double x, double y)
{
    x = fabs(x), y = fabs(y);
    if (a < b) {   /* major along x */
        double t = a;
        a = b, b = t, t = x, x = y, y = t;
    }
    if (!(a > 0)) return sqrt(x * x + y * y);
    if (!(b > 0)) return sqrt(RS_MAX(x - a, 0.0) * RS_MAX(x - a, 0.0) + y * y);   /* a segment */
    if ((x / a) * (x / a) + (y / b) * (y / b) <= 1) return 0;
    return ellipse_gap(a, b, x, y);
}

/* Distance from q to the disc of s, or INFINITY as soon as a lower bound (the distance to the disc's
 * circumscribed circle) reaches bound: most candidates of a coverage query end there. */
static double disc_distance_below(const rs_splat *s, const double q[3], double bound)
{
    double n[3] = {s->normal[0], s->normal[1], s->normal[2]}, u[3] = {s->major[0], s->major[1], s->major[2]};
    double d[3] = {q[0] - s->center[0], q[1] - s->center[1], q[2] - s->center[2]};
    double nl = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    if (!(nl > 0)) return sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);   /* no plane: the centre */
    for (int c = 0; c < 3; c++) n[c] /= nl;
    double z = d[0] * n[0] + d[1] * n[1] + d[2] * n[2];
    double t[3] = {d[0] - z * n[0], d[1] - z * n[1], d[2] - z * n[2]};
    double r = sqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2]), a = RS_MAX(RS_MAX(s->axis_major, s->axis_minor), 0.0f);
    double lb = RS_MAX(r - a, 0.0);
    if (lb * lb + z * z >= bound * bound) return INFINITY;
    double un = u[0] * n[0] + u[1] * n[1] + u[2] * n[2];   /* make u a unit tangent */
    for (int c = 0; c < 3; c++) u[c] -= un * n[c];
    double ul = sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]), gap;
    if (!(ul > 1e-12)) {   /* no major direction: a circle of the larger axis */
        gap = lb;
    } else {
        double x = (t[0] * u[0] + t[1] * u[1] + t[2] * u[2]) / ul;
        gap = disc_gap(s->axis_major, s->axis_minor, x, sqrt(RS_MAX(r * r - x * x, 0.0)));
    }
    return sqrt(gap * gap + z * z);
}

double rs_splat_disc_distance(const rs_splat *s, const double q[3])
{
    return disc_distance_below(s, q, INFINITY);
}

/* Largest semi-axis of a splat (0 for a degenerate one). */
static double splat_reach(const rs_splat *s)
{
    double a = RS_MAX(s->axis_major, s->axis_minor);
    return a > 0 ? a : 0;
}

static int cmp_reach(const void *pa, const void *pb, const rs_splat *s)
{
    uint32_t a = *(const uint32_t *)pa, b = *(const uint32_t *)pb;
    double ra = splat_reach(&s[a]), rb = splat_reach(&s[b]);
    if (ra != rb) return ra < rb ? -1 : 1;
    return a < b ? -1 : a > b;
}

/* Indices by (reach, index): a bottom-up merge sort, since qsort's comparator could reach the splats
 * only through global state. */
static void sort_by_reach(uint32_t *idx, uint32_t *tmp, size_t n, const rs_splat *s)
{
    for (size_t w = 1; w < n; w *= 2) {
        for (size_t lo = 0; lo < n; lo += 2 * w) {
            size_t mid = RS_MIN(lo + w, n), hi = RS_MIN(lo + 2 * w, n), i = lo, j = mid, k = lo;
            while (i < mid && j < hi) tmp[k++] = cmp_reach(&idx[j], &idx[i], s) < 0 ? idx[j++] : idx[i++];
            while (i < mid) tmp[k++] = idx[i++];
            while (j < hi) tmp[k++] = idx[j++];
        }
        memcpy(idx, tmp, n * sizeof *idx);
    }
}

/* Split the splats, sorted by reach, into classes of reach within a factor 2; build their trees. */
static int build_classes(rs_coverage *c, const uint32_t *idx)
{
    c->cls = rs__calloc_array(c->n, sizeof *c->cls);   /* at most one class per splat */
    if (!c->cls) return RS_ENOMEM;
    for (size_t b = 0; b < c->n;) {
        double r0 = splat_reach(&c->s[idx[b]]);
        size_t e = b + 1;
        while (e < c->n && splat_reach(&c->s[idx[e]]) <= (r0 > 0 ? 2 * r0 : 0)) e++;
        size_class *k = &c->cls[c->classes++];
        k->count = e - b;
        k->reach = splat_reach(&c->s[idx[e - 1]]);
        k->centre = rs__malloc_array(3 * k->count, sizeof *k->centre);
        k->splat = rs__malloc_array(k->count, sizeof *k->splat);
        if (!k->centre || !k->splat) return RS_ENOMEM;
        for (size_t j = 0; j < k->count; j++) {
            k->splat[j] = idx[b + j];
            memcpy(k->centre + 3 * j, c->s[idx[b + j]].center, 3 * sizeof *k->centre);
        }
        RS_TRY(rs__kd_build(&k->kd, k->centre, k->count));
        b = e;
    }
    return 0;
}

int rs_coverage_create(rs_ctx *ctx, rs_coverage **out, const rs_splat *splats, size_t count, unsigned threads)
{
    if (!ctx) return RS_EPARAM;
    if (!out || !splats || count == 0) return rs__ctx_fail(ctx, RS_EPARAM, "coverage: no splats");
    if (count >= UINT32_MAX) return rs__ctx_fail(ctx, RS_ERANGE, "coverage: too many splats");
    if (threads < 1 || threads > 256) return rs__ctx_fail(ctx, RS_EPARAM, "coverage: threads must be in [1, 256]");
    rs_coverage *c = calloc(1, sizeof *c);
    uint32_t *idx = rs__malloc_array(count, sizeof *idx), *tmp = rs__malloc_array(count, sizeof *tmp);
    int rc = RS_ENOMEM;
    if (c && idx && tmp && (c->s = rs__malloc_array(count, sizeof *c->s))) {
        memcpy(c->s, splats, count * sizeof *c->s);
        c->n = count;
        c->threads = threads;
        for (size_t i = 0; i < count; i++) idx[i] = (uint32_t)i;
        sort_by_reach(idx, tmp, count, c->s);
        c->ctx = ctx;
        rc = build_classes(c, idx);
        if (rc == 0 && threads > 1) rc = rs__pool_create(&c->pool, threads - 1, NULL, NULL);
    }
    free(tmp);
    free(idx);
    if (rc < 0) {
        rs_coverage_free(c);
        return rs__ctx_fail(ctx, rc, "coverage: %zu splats: %s", count, rs_strerror(rc));
    }
    *out = c;
    return 0;
}

void rs_coverage_free(rs_coverage *c)
{
    if (!c) return;
    rs__pool_free(c->pool);
    for (size_t k = 0; c->cls && k < c->classes; k++) {
        rs__kd_free(c->cls[k].kd);
        free(c->cls[k].centre);
        free(c->cls[k].splat);
    }
    free(c->cls);
    free(c->s);
    free(c);
}

/* Nearest disc to q: an upper bound from each class's nearest centre (its distance kept in near[k]),
 * then, in the classes whose nearest centre is within bound + reach, every centre within that.
 * hits and near (classes entries) are the caller's scratch. */
static int coverage_one(const rs_coverage *c, const double q[3], rs__hits *hits, double *near, double *out)
{
    double best = INFINITY, d2;
    uint32_t j;
    for (size_t k = 0; k < c->classes; k++) {
        rs__kd_knn(c->cls[k].kd, q, 1, &j, &d2);
        near[k] = sqrt(d2);
        best = RS_MIN(best, disc_distance_below(&c->s[c->cls[k].splat[j]], q, best));
    }
    for (size_t k = 0; k < c->classes && best > 0; k++) {
        const size_class *cl = &c->cls[k];
        if (near[k] - cl->reach >= best) continue;   /* every centre of the class is too far */
        RS_TRY(rs__kd_radius(cl->kd, q, best + cl->reach, hits));
        for (size_t h = 0; h < hits->count; h++) {
            const rs_splat *s = &c->s[cl->splat[hits->idx[h]]];
            if (sqrt(hits->d2[h]) - splat_reach(s) < best) best = RS_MIN(best, disc_distance_below(s, q, best));
        }
    }
    *out = best;
    return 0;
}

typedef struct cov_job {
    const rs_coverage *c;
    const double *xyz;
    double *out;
    atomic_int status;       /* a failure of any chunk (written only on failure, by any worker) */
} cov_job;

static void cov_range(void *user, size_t begin, size_t end)
{
    cov_job *j = user;
    rs__hits hits = {NULL, NULL, 0, 0};
    double *near = rs__malloc_array(j->c->classes, sizeof *near);
    for (size_t i = begin; i < end; i++) {
        if (!near || coverage_one(j->c, j->xyz + 3 * i, &hits, near, &j->out[i]) < 0) {
            atomic_store(&j->status, RS_ENOMEM);
            break;
        }
    }
    free(near);
    rs__hits_free(&hits);
}

int rs_coverage_distances(const rs_coverage *c, const double *xyz, size_t n, double *out_dist)
{
    if (!c) return RS_EPARAM;
    if (n && (!xyz || !out_dist)) return rs__ctx_fail(c->ctx, RS_EPARAM, "coverage: NULL points or distances");
    cov_job j = {c, xyz, out_dist, 0};
    atomic_init(&j.status, 0);
    int rc = rs__pool_for(c->pool, c->threads, n, COV_GRAIN, cov_range, &j);
    if (rc == 0) rc = atomic_load(&j.status);
    return rc < 0 ? rs__ctx_fail(c->ctx, rc, "coverage: %zu distances: %s", n, rs_strerror(rc)) : 0;
}
