/* eval.c - the geometric error of the paper's section 5.3 (Delta_max, Delta_avg, normalised), and the
 * reconstruction measure of issue 10 (distance to the weighted PCA plane of the 8 nearest points of S').
 *
 * d(q, S') is the distance from q to its "almost orthogonal" MLS projection onto the simplified set S'
 * (Alexa & Adamson 2004): a(x) = Gaussian-weighted mean of x's nearest points of S', n(x) = weighted
 * mean of their normals, x <- q - ((q - a(x)) . n(x)) n(x), iterated to a fixed point. Each point of S'
 * carries its own bandwidth (distance to its k_bandwidth-th neighbour), so the kernel follows the local
 * spacing of S' and the surface is as smooth on sparse as on dense parts. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "core/core.h"
#include "resplat_tools.h"

#define EVAL_K_MAX 64       /* cap on opts.k: the query scratch lives on the stack */
#define PCA_K 10            /* neighbours of a PCA normal when S' has no normals */
#define EVAL_GRAIN 1024     /* queries per parallel chunk */

struct rs_eval {
    rs_ctx *ctx;            /* borrowed: receives the messages of failures */
    rs_eval_opts opts;
    size_t n;
    double *xyz;            /* 3n: copy of S' */
    float *nrm;             /* 3n: unit normals of S' (given or PCA), sign arbitrary */
    double *inv_h2;         /* n: 1 / bandwidth^2 */
    double *h;              /* n: bandwidth */
    rs__kdtree *kd;
    rs__pool *pool;         /* opts.threads - 1 workers, started once (NULL for one thread) */
};

/* A narrow kernel (2nd neighbour) smooths scanner noise least: bun_zipper against itself scores
 * Delta*_avg 1.4e-4 with it, 3.0e-4 with the 6th neighbour, and a sphere's error stays O(h^2). */
rs_eval_opts rs_eval_opts_default(void)
{
    rs_eval_opts o = {10, 2, 30, 1e-6, 1};
    return o;
}

/* Bandwidths from the k_bandwidth-th neighbour; PCA normals into e->nrm if need_normals. */
static int build_local_frames(rs_eval *e, int need_normals)
{
    size_t kn = RS_MAX((size_t)e->opts.k_bandwidth + 1, need_normals ? (size_t)PCA_K : 1);
    kn = RS_MIN(kn, e->n);
    uint32_t *nbr = rs__malloc_array(e->n, kn * sizeof *nbr);
    double *d2 = rs__malloc_array(kn, sizeof *d2);
    if (!nbr || !d2) {
        free(nbr);
        free(d2);
        return RS_ENOMEM;
    }
    size_t kb = RS_MIN((size_t)e->opts.k_bandwidth, kn - 1);
    double hmax = 0;
    for (size_t i = 0; i < e->n; i++) {
        size_t got = rs__kd_knn(e->kd, e->xyz + 3 * i, kn, nbr + i * kn, d2);
        e->h[i] = sqrt(d2[RS_MIN(kb, got - 1)]);
        hmax = RS_MAX(hmax, e->h[i]);
    }
    /* Duplicated points give a zero bandwidth: borrow a tiny one so the weights stay finite. */
    for (size_t i = 0; i < e->n; i++) {
        if (e->h[i] <= 1e-9 * hmax) e->h[i] = hmax > 0 ? 1e-9 * hmax : 1.0;
        e->inv_h2[i] = 1.0 / (e->h[i] * e->h[i]);
    }
    if (need_normals) rs__normals_pca(e->nrm, e->xyz, nbr, kn, NULL, 0, e->n);
    free(d2);
    free(nbr);
    return 0;
}

/* Check opts against their ranges; 0 or RS_EPARAM with a message. */
static int check_opts(rs_ctx *ctx, const rs_eval_opts *o)
{
    if (o->k < 3 || o->k > EVAL_K_MAX) return rs__ctx_fail(ctx, RS_EPARAM, "eval: k must be in [3, 64]");
    if (o->k_bandwidth < 1 || o->k_bandwidth > EVAL_K_MAX)
        return rs__ctx_fail(ctx, RS_EPARAM, "eval: k_bandwidth must be in [1, 64]");
    if (o->max_iter < 1) return rs__ctx_fail(ctx, RS_EPARAM, "eval: max_iter must be >= 1");
    if (!(o->tolerance > 0 && o->tolerance < 1))
        return rs__ctx_fail(ctx, RS_EPARAM, "eval: tolerance must be in (0, 1)");
    if (o->threads < 1 || o->threads > 256) return rs__ctx_fail(ctx, RS_EPARAM, "eval: threads must be in [1, 256]");
    return 0;
}

int rs_eval_create(rs_ctx *ctx, rs_eval **out, const rs_points *s, const rs_eval_opts *opts)
{
    if (!ctx) return RS_EPARAM;
    if (!out) return rs__ctx_fail(ctx, RS_EPARAM, "eval: NULL argument");
    rs_eval_opts o = opts ? *opts : rs_eval_opts_default();
    RS_TRY(check_opts(ctx, &o));
    if (!s || !s->xyz || s->count < 3) return rs__ctx_fail(ctx, RS_EPARAM, "eval: the simplified set needs 3 points or more");
    if (s->count >= UINT32_MAX) return rs__ctx_fail(ctx, RS_ERANGE, "eval: the simplified set is too large");
    rs_eval *e = calloc(1, sizeof *e);
    if (!e) return rs__ctx_fail(ctx, RS_ENOMEM, "eval: out of memory");
    e->ctx = ctx;
    e->opts = o;
    e->n = s->count;
    e->xyz = rs__malloc_array(3 * e->n, sizeof *e->xyz);
    e->nrm = rs__malloc_array(3 * e->n, sizeof *e->nrm);
    e->h = rs__malloc_array(e->n, sizeof *e->h);
    e->inv_h2 = rs__malloc_array(e->n, sizeof *e->inv_h2);
    int rc = RS_ENOMEM;
    if (!e->xyz || !e->nrm || !e->h || !e->inv_h2) goto fail;
    memcpy(e->xyz, s->xyz, 3 * e->n * sizeof *e->xyz);
    if (s->normals) memcpy(e->nrm, s->normals, 3 * e->n * sizeof *e->nrm);
    if ((rc = rs__kd_build(&e->kd, e->xyz, e->n)) < 0) goto fail;
    if ((rc = build_local_frames(e, s->normals == NULL)) < 0) goto fail;
    if (o.threads > 1 && (rc = rs__pool_create(&e->pool, o.threads - 1, NULL, NULL)) < 0) goto fail;
    *out = e;
    return 0;
fail:
    rs_eval_free(e);
    return rs__ctx_fail(ctx, rc, "%s", rc == RS_ENOMEM ? "eval: out of memory" : "eval: cannot index the simplified set");
}

void rs_eval_free(rs_eval *e)
{
    if (!e) return;
    rs__pool_free(e->pool);
    rs__kd_free(e->kd);
    free(e->inv_h2);
    free(e->h);
    free(e->nrm);
    free(e->xyz);
    free(e);
}

/* The weighted plane at x over the neighbours idx[0..m): point a, unit normal nrm. Normals are turned
 * to agree with the nearest neighbour's, so unoriented PCA normals average correctly. Weights are
 * shifted by the smallest exponent: a query far from S' still gets the plane of its nearest points. */
static void weighted_plane(const rs_eval *e, const double x[3], const uint32_t *idx, size_t m, double a[3],
                           double nrm[3])
{
    double ex[EVAL_K_MAX], emin = INFINITY;
    for (size_t j = 0; j < m; j++) {
        const double *p = e->xyz + 3 * (size_t)idx[j];
        double dx = p[0] - x[0], dy = p[1] - x[1], dz = p[2] - x[2];
        ex[j] = (dx * dx + dy * dy + dz * dz) * e->inv_h2[idx[j]];
        emin = RS_MIN(emin, ex[j]);
    }
    const float *ref = e->nrm + 3 * (size_t)idx[0];
    double ws = 0, sa[3] = {0, 0, 0}, sn[3] = {0, 0, 0};
    for (size_t j = 0; j < m; j++) {
        double w = exp(emin - ex[j]);
        const double *p = e->xyz + 3 * (size_t)idx[j];
        const float *n = e->nrm + 3 * (size_t)idx[j];
        double sg = (double)n[0] * ref[0] + (double)n[1] * ref[1] + (double)n[2] * ref[2] < 0 ? -w : w;
        ws += w;
        for (int c = 0; c < 3; c++) {
            sa[c] += w * p[c];
            sn[c] += sg * n[c];
        }
    }
    double len = sqrt(sn[0] * sn[0] + sn[1] * sn[1] + sn[2] * sn[2]);
    for (int c = 0; c < 3; c++) {
        a[c] = sa[c] / ws;
        nrm[c] = len > 1e-12 ? sn[c] / len : ref[c];
    }
}

/* Iterate x <- q - ((q - a(x)) . n(x)) n(x) over the fixed neighbour set idx[0..m) from x; the last
 * step length is returned so the caller can tell convergence. */
static void iterate_foot(const rs_eval *e, const double q[3], double x[3], const uint32_t *idx, size_t m,
                         double step_tol)
{
    for (unsigned it = 0; it < e->opts.max_iter; it++) {
        double a[3], n[3];
        weighted_plane(e, x, idx, m, a, n);
        double t = (q[0] - a[0]) * n[0] + (q[1] - a[1]) * n[1] + (q[2] - a[2]) * n[2];
        double step2 = 0;
        for (int c = 0; c < 3; c++) {
            double xc = q[c] - t * n[c];
            step2 += (xc - x[c]) * (xc - x[c]);
            x[c] = xc;
        }
        if (step2 <= step_tol * step_tol) break;
    }
}

/* d(q, S'): gather q's k nearest points, iterate the foot point; if the foot has moved off the
 * gathered patch (far queries), gather again around the foot and iterate once more. */
static double project_distance(const rs_eval *e, const double q[3])
{
    uint32_t idx[EVAL_K_MAX];
    double d2[EVAL_K_MAX], x[3] = {q[0], q[1], q[2]};
    size_t m = rs__kd_knn(e->kd, q, e->opts.k, idx, d2);
    double tol = e->opts.tolerance * e->h[idx[0]];
    iterate_foot(e, q, x, idx, m, tol);
    double mv2 = (x[0] - q[0]) * (x[0] - q[0]) + (x[1] - q[1]) * (x[1] - q[1]) + (x[2] - q[2]) * (x[2] - q[2]);
    if (mv2 > 0.0625 * d2[m - 1]) {
        m = rs__kd_knn(e->kd, x, e->opts.k, idx, d2);
        iterate_foot(e, q, x, idx, m, tol);
        mv2 = (x[0] - q[0]) * (x[0] - q[0]) + (x[1] - q[1]) * (x[1] - q[1]) + (x[2] - q[2]) * (x[2] - q[2]);
    }
    return sqrt(mv2);
}

/* Reconstruction measure at q: the plane through the Gaussian-weighted centroid of q's RS_EVAL_PLANE_K
 * nearest points of S', normal the eigenvector of the smallest eigenvalue of their weighted covariance;
 * the bandwidth h is the distance to the farthest of them, so the weights fall from 1 to 1/e. */
static double plane_distance(const rs_eval *e, const double q[3])
{
    uint32_t idx[RS_EVAL_PLANE_K];
    double d2[RS_EVAL_PLANE_K], w[RS_EVAL_PLANE_K], c[3] = {0, 0, 0}, ws = 0, cov[9] = {0};
    size_t m = rs__kd_knn(e->kd, q, RS_EVAL_PLANE_K, idx, d2);
    double h2 = d2[m - 1];
    if (!(h2 > 0)) return 0;   /* every neighbour at q itself */
    for (size_t j = 0; j < m; j++) {
        const double *p = e->xyz + 3 * (size_t)idx[j];
        w[j] = exp(-d2[j] / h2);
        ws += w[j];
        for (int d = 0; d < 3; d++) c[d] += w[j] * p[d];
    }
    for (int d = 0; d < 3; d++) c[d] /= ws;
    for (size_t j = 0; j < m; j++) {
        const double *p = e->xyz + 3 * (size_t)idx[j];
        double v[3] = {p[0] - c[0], p[1] - c[1], p[2] - c[2]};
        for (int r = 0; r < 3; r++)
            for (int t = 0; t < 3; t++) cov[3 * r + t] += w[j] * v[r] * v[t];
    }
    double ev[3], vec[9];
    rs__eig3(cov, ev, vec);
    return fabs((q[0] - c[0]) * vec[0] + (q[1] - c[1]) * vec[1] + (q[2] - c[2]) * vec[2]);
}

typedef struct dist_job {
    const rs_eval *e;
    const double *xyz;
    double *out;
    double (*fn)(const rs_eval *e, const double q[3]);
} dist_job;

/* Parallel body: distances of the queries [begin, end). */
static void dist_range(void *user, size_t begin, size_t end)
{
    const dist_job *j = user;
    for (size_t i = begin; i < end; i++) j->out[i] = j->fn(j->e, j->xyz + 3 * i);
}

/* out_dist[i] = fn(e, query i) on opts.threads workers. */
static int run_queries(const rs_eval *e, const double *xyz, size_t n, double *out_dist,
                       double (*fn)(const rs_eval *, const double *))
{
    if (!e) return RS_EPARAM;
    if (n && (!xyz || !out_dist)) return rs__ctx_fail(e->ctx, RS_EPARAM, "eval: NULL points or distances");
    dist_job j = {e, xyz, out_dist, fn};
    int rc = rs__pool_for(e->pool, e->opts.threads, n, EVAL_GRAIN, dist_range, &j);
    return rc < 0 ? rs__ctx_fail(e->ctx, rc, "eval: %zu distances: %s", n, rs_strerror(rc)) : 0;
}

int rs_eval_distances(const rs_eval *e, const double *xyz, size_t n, double *out_dist)
{
    return run_queries(e, xyz, n, out_dist, project_distance);
}

int rs_eval_plane_distances(const rs_eval *e, const double *xyz, size_t n, double *out_dist)
{
    return run_queries(e, xyz, n, out_dist, plane_distance);
}

void rs_eval_stats_add(rs_eval_stats *s, const double *xyz, const double *dist, size_t n)
{
    for (size_t i = 0; i < n; i++) {
        const double *p = xyz + 3 * i;
        for (int c = 0; c < 3; c++) {
            if (s->count == 0 || p[c] < s->lo[c]) s->lo[c] = p[c];
            if (s->count == 0 || p[c] > s->hi[c]) s->hi[c] = p[c];
        }
        s->sum += dist[i];
        s->max = RS_MAX(s->max, dist[i]);
        s->count++;
    }
}

rs_eval_summary rs_eval_stats_summary(const rs_eval_stats *s)
{
    rs_eval_summary r;
    memset(&r, 0, sizeof r);
    if (!s || s->count == 0) return r;
    double dx = s->hi[0] - s->lo[0], dy = s->hi[1] - s->lo[1], dz = s->hi[2] - s->lo[2];
    r.count = s->count;
    r.delta_max = s->max;
    r.delta_avg = s->sum / (double)s->count;
    r.diagonal = sqrt(dx * dx + dy * dy + dz * dz);
    r.delta_max_norm = r.diagonal > 0 ? r.delta_max / r.diagonal : 0;
    r.delta_avg_norm = r.diagonal > 0 ? r.delta_avg / r.diagonal : 0;
    return r;
}
