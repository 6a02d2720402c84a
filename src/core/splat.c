/* splat.c - one elliptical splat per cluster (paper, section 4.2).
 *
 * Centroid and PCA frame of the tile points near the cluster, a weighted least-squares quadric
 * z = a x^2 + b xy + c y^2 + d x + e y + f in that frame, principal curvatures and directions from the
 * quadric's fundamental forms at the origin, the centre projected onto the quadric (the raw centroid
 * lies inside convex bumps by about r^2 / 2R), and an ellipse aligned with the principal directions,
 * axis ratio sqrt(|k_max| / |k_min|) (equal height error along both axes), scaled to cover the members. */
#include <assert.h>
#include <math.h>
#include <string.h>

#include "core/core.h"

#define MIN_FIT 10         /* fewer points than this in the fit radius: use the MIN_FIT nearest */
#define FIT_AT_CENTRE 32   /* at most this many copies of the centre's own position in a fit set */
#define MAX_RATIO 4.0      /* cap of the axis ratio (a cylinder would otherwise give an infinite one) */
#define FLAT_KR 0.02       /* |k| * fit radius below this counts as flat: circular splat */
/* Trust of the quadric for the guarded fit (size-controlled mode) */
#define TRUST_MIN_MEMBERS 3   /* fewer members: the centre stays on a member or their centroid */
#define TRUST_SHIFT 0.5       /* projection at most this times the cluster's extent */
#define TRUST_RESIDUAL 0.25   /* weighted RMS residual at most this times the extent */
#define TRUST_BEND 2.0        /* |k| * fit radius at most this */

typedef struct frame {
    double c[3];           /* origin: the members' centroid */
    double u[3], v[3], n[3];
    double rho;            /* fit radius */
} frame;

static double dot3(const double *a, const double *b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

static void normalize3(double *a)
{
    double l = sqrt(dot3(a, a));
    if (l > 0) a[0] /= l, a[1] /= l, a[2] /= l;
}

/* Centroid of the members, their mean bandwidth and largest distance from the centroid. */
static void member_stats(double c[3], double *hbar, double *ext, const double *xyz, const float *h,
                         const uint32_t *mem, size_t m)
{
    assert(m > 0);
    const double *o = &xyz[3 * (size_t)mem[0]];
    double s[3] = {0, 0, 0}, hs = 0, e2 = 0;
    for (size_t a = 0; a < m; a++) {
        for (int d = 0; d < 3; d++) s[d] += xyz[3 * (size_t)mem[a] + d] - o[d];
        hs += h[mem[a]];
    }
    for (int d = 0; d < 3; d++) c[d] = o[d] + s[d] / (double)m;
    for (size_t a = 0; a < m; a++) {
        const double *p = &xyz[3 * (size_t)mem[a]];
        double d2 = (p[0] - c[0]) * (p[0] - c[0]) + (p[1] - c[1]) * (p[1] - c[1]) + (p[2] - c[2]) * (p[2] - c[2]);
        if (d2 > e2) e2 = d2;
    }
    *hbar = hs / (double)m;
    *ext = sqrt(e2);
}

/* Gather the fit set around f->c into hits: the points within f->rho, or the MIN_FIT nearest; of the
 * copies of the point f->c itself at most FIT_AT_CENTRE (a cluster of n coincident points would
 * otherwise gather all n for every one of its n / m clusters). */
static int gather_fit(frame *f, rs__hits *hits, const rs__kdtree *kd)
{
    RS_TRY(rs__kd_radius_capped(kd, f->c, f->rho, FIT_AT_CENTRE, hits));
    if (hits->count >= MIN_FIT) return 0;
    size_t cap = hits->cap;
    if (rs__grow((void **)&hits->idx, &cap, MIN_FIT, sizeof *hits->idx) < 0 ||
        rs__grow((void **)&hits->d2, &hits->cap, MIN_FIT, sizeof *hits->d2) < 0)
        return RS_ENOMEM;
    hits->count = rs__kd_knn(kd, f->c, MIN_FIT, hits->idx, hits->d2);
    if (hits->count) f->rho = RS_MAX(f->rho, sqrt(hits->d2[hits->count - 1]));
    return 0;
}

/* PCA frame of the fit set; the normal is turned towards the members' normals. Returns the ratio of
 * the two tangent eigenvalues (small when the set is nearly a line). */
static double pca_frame(frame *f, const rs__hits *hits, const double *xyz, const float *nrm,
                        const uint32_t *mem, size_t m)
{
    /* Sums in named locals (registers), the same terms in the same order as loops over the axes;
     * the covariance's upper triangle mirrored (p[r] p[s] and p[s] p[r] are the same double). */
    double m0 = 0, m1 = 0, m2 = 0, w[3], v[9];
    for (size_t a = 0; a < hits->count; a++) {
        const double *x = &xyz[3 * (size_t)hits->idx[a]];
        m0 += x[0] - f->c[0], m1 += x[1] - f->c[1], m2 += x[2] - f->c[2];
    }
    double dn = (double)hits->count;
    m0 /= dn, m1 /= dn, m2 /= dn;
    double s00 = 0, s01 = 0, s02 = 0, s11 = 0, s12 = 0, s22 = 0;
    for (size_t a = 0; a < hits->count; a++) {
        const double *x = &xyz[3 * (size_t)hits->idx[a]];
        double p0 = x[0] - f->c[0] - m0, p1 = x[1] - f->c[1] - m1, p2 = x[2] - f->c[2] - m2;
        s00 += p0 * p0, s01 += p0 * p1, s02 += p0 * p2;
        s11 += p1 * p1, s12 += p1 * p2, s22 += p2 * p2;
    }
    double cov[9] = {s00, s01, s02, s01, s11, s12, s02, s12, s22};
    rs__eig3(cov, w, v);
    memcpy(f->n, &v[0], sizeof f->n);
    memcpy(f->u, &v[6], sizeof f->u);
    double ns[3] = {0, 0, 0};
    for (size_t a = 0; a < m; a++)
        for (int d = 0; d < 3; d++) ns[d] += nrm[3 * (size_t)mem[a] + d];
    if (dot3(ns, f->n) < 0)
        for (int d = 0; d < 3; d++) f->n[d] = -f->n[d];
    f->v[0] = f->n[1] * f->u[2] - f->n[2] * f->u[1];
    f->v[1] = f->n[2] * f->u[0] - f->n[0] * f->u[2];
    f->v[2] = f->n[0] * f->u[1] - f->n[1] * f->u[0];
    return w[2] > 0 ? w[1] / w[2] : 0;
}

/* Local coordinates of point p in frame f. */
static inline void to_local(double out[3], const frame *f, const double *p)
{
    double d[3] = {p[0] - f->c[0], p[1] - f->c[1], p[2] - f->c[2]};
    out[0] = dot3(d, f->u);
    out[1] = dot3(d, f->v);
    out[2] = dot3(d, f->n);
}

/* Weighted least-squares quadric over the fit set, in units of rho; q = {a, b, c, d, e, f} in model
 * units (z = a x^2 + b xy + c y^2 + d x + e y + f). Returns -1 if the system is singular. The
 * Gaussian weight of each hit is left in hits->d2 (its distances are spent) for quadric_residual. */
static int fit_quadric(double q[6], const frame *f, rs__hits *hits, const double *xyz)
{
    double A[36] = {0}, B[6] = {0}, x6[6];
    for (size_t a = 0; a < hits->count; a++) {
        double l[3];
        to_local(l, f, &xyz[3 * (size_t)hits->idx[a]]);
        double x = l[0] / f->rho, y = l[1] / f->rho, z = l[2] / f->rho;
        double w = exp(-2.0 * (x * x + y * y));
        hits->d2[a] = w;
        double phi[6] = {x * x, x * y, y * y, x, y, 1.0}, wp[6];
        for (int r = 0; r < 6; r++) wp[r] = w * phi[r], B[r] += wp[r] * z;
        /* A's lower triangle only, all the factor reads, written out (a loop to r is not unrolled):
         * A[r][s] += (w phi_r) phi_s. */
        A[0] += wp[0] * phi[0];
        A[6] += wp[1] * phi[0], A[7] += wp[1] * phi[1];
        A[12] += wp[2] * phi[0], A[13] += wp[2] * phi[1], A[14] += wp[2] * phi[2];
        A[18] += wp[3] * phi[0], A[19] += wp[3] * phi[1], A[20] += wp[3] * phi[2], A[21] += wp[3] * phi[3];
        A[24] += wp[4] * phi[0], A[25] += wp[4] * phi[1], A[26] += wp[4] * phi[2], A[27] += wp[4] * phi[3];
        A[28] += wp[4] * phi[4];
        A[30] += wp[5] * phi[0], A[31] += wp[5] * phi[1], A[32] += wp[5] * phi[2], A[33] += wp[5] * phi[3];
        A[34] += wp[5] * phi[4], A[35] += wp[5] * phi[5];
    }
    /* rs__solve_spd's two steps, inline with n constant (unrolled; the same operations). */
    if (hits->count < 6 || rs__chol_factor(A, 6) < 0) return -1;
    rs__chol_solve(A, B, x6, 6);
    q[0] = x6[0] / f->rho, q[1] = x6[1] / f->rho, q[2] = x6[2] / f->rho;
    q[3] = x6[3], q[4] = x6[4], q[5] = x6[5] * f->rho;
    return 0;
}

/* Gaussian-weighted RMS distance (along the frame normal) of the fit set from the quadric q, in model
 * units: the fit's residual. The weights are fit_quadric's, in hits->d2. */
static double quadric_residual(const double q[6], const frame *f, const rs__hits *hits, const double *xyz)
{
    double sw = 0, se = 0;
    for (size_t a = 0; a < hits->count; a++) {
        double l[3];
        to_local(l, f, &xyz[3 * (size_t)hits->idx[a]]);
        double x = l[0], y = l[1], w = hits->d2[a];
        double e = l[2] - (q[0] * x * x + q[1] * x * y + q[2] * y * y + q[3] * x + q[4] * y + q[5]);
        sw += w, se += w * e * e;
    }
    return sw > 0 ? sqrt(se / sw) : 0;
}

/* Principal curvatures kappa[2] (w.r.t. +z, kappa[0] >= kappa[1]) and parameter-space directions t[2][2]
 * of the graph of q at the origin: roots of det(II - kappa I) = 0. */
static void shape_operator(double kappa[2], double t[2][2], const double q[6])
{
    double d = q[3], e = q[4], g = sqrt(1.0 + d * d + e * e);
    double I11 = 1 + d * d, I12 = d * e, I22 = 1 + e * e;
    double L = 2 * q[0] / g, M = q[1] / g, N = 2 * q[2] / g;
    double qa = I11 * I22 - I12 * I12, qb = -(I11 * N + I22 * L - 2 * I12 * M), qc = L * N - M * M;
    double disc = sqrt(RS_MAX(0.0, qb * qb - 4 * qa * qc));
    kappa[0] = (-qb + disc) / (2 * qa);
    kappa[1] = (-qb - disc) / (2 * qa);
    for (int i = 0; i < 2; i++) {
        /* (II - kappa I) t = 0: take the row of larger norm, t orthogonal to it. */
        double r1x = L - kappa[i] * I11, r1y = M - kappa[i] * I12;
        double r2x = M - kappa[i] * I12, r2y = N - kappa[i] * I22;
        double rx = r1x, ry = r1y;
        if (r2x * r2x + r2y * r2y > r1x * r1x + r1y * r1y) rx = r2x, ry = r2y;
        double l = sqrt(rx * rx + ry * ry);
        if (l < 1e-12 * (fabs(L) + fabs(N) + fabs(M) + 1e-300)) {
            t[i][0] = i == 0 ? 1 : 0, t[i][1] = i == 0 ? 0 : 1;   /* umbilic: any direction */
        } else {
            t[i][0] = -ry / l, t[i][1] = rx / l;
        }
    }
}

/* 3D tangent of the quadric for the parameter-space direction t. */
static void tangent3(double out[3], const frame *f, const double q[6], const double t[2])
{
    double dz = q[3] * t[0] + q[4] * t[1];
    for (int d = 0; d < 3; d++) out[d] = t[0] * f->u[d] + t[1] * f->v[d] + dz * f->n[d];
    normalize3(out);
}

/* Semi-axes covering the members: a = max sqrt(x^2 + (ratio y)^2) along (major, minor). */
static void cover_axes(rs_splat *s, const double *xyz, const uint32_t *mem, size_t m, const double major[3],
                       const double minor[3], double ratio, double floor_a)
{
    double a = 0;
    for (size_t i = 0; i < m; i++) {
        const double *p = &xyz[3 * (size_t)mem[i]];
        double d[3] = {p[0] - s->center[0], p[1] - s->center[1], p[2] - s->center[2]};
        double x = dot3(d, major), y = dot3(d, minor) * ratio;
        a = RS_MAX(a, sqrt(x * x + y * y));
    }
    a = RS_MAX(a, floor_a);
    s->axis_major = (float)a;
    s->axis_minor = (float)(a / ratio);
    s->radius = (float)a;
}

/* The guarded variant of cover_axes: the major semi-axis is the members' largest distance from the
 * centre (at least floor_a), and the axis ratio is lowered where needed so that the ellipse
 * still holds every member in its plane: no axis exceeds the members' extent by the curvature ratio. */
static void bounded_axes(rs_splat *s, const double *xyz, const uint32_t *mem, size_t m, const double major[3],
                         const double minor[3], double ratio, double floor_a)
{
    double a = floor_a;
    for (size_t i = 0; i < m; i++) {
        const double *p = &xyz[3 * (size_t)mem[i]];
        double d[3] = {p[0] - s->center[0], p[1] - s->center[1], p[2] - s->center[2]};
        a = RS_MAX(a, sqrt(dot3(d, d)));   /* 3D: the centre is within a of every member */
    }
    for (size_t i = 0; i < m; i++) {
        const double *p = &xyz[3 * (size_t)mem[i]];
        double d[3] = {p[0] - s->center[0], p[1] - s->center[1], p[2] - s->center[2]};
        double x = dot3(d, major), y = fabs(dot3(d, minor));
        if (y > 0) ratio = RS_MIN(ratio, sqrt(RS_MAX(0.0, a * a - x * x)) / y);
    }
    ratio = RS_MAX(ratio, 1.0);
    /* float rounding must not put a member outside: widen by a few ulps */
    s->axis_major = (float)(a * (1 + 1e-6));
    s->axis_minor = (float)(a / ratio * (1 + 1e-6));
    s->radius = s->axis_major;
}

/* Write centre, normal, curvatures, axes from the frame and quadric (q NULL: planar fallback). */
static void finish_splat(rs_splat *s, const frame *f, const double *q, const double *xyz,
                         const uint32_t *mem, size_t m, double hbar, int raw_centroid, int guarded)
{
    double kappa[2] = {0, 0}, t[2][2] = {{1, 0}, {0, 1}}, nrm[3], dir[2][3];
    memcpy(nrm, f->n, sizeof nrm);
    for (int d = 0; d < 3; d++) s->center[d] = f->c[d];
    if (q) {
        shape_operator(kappa, t, q);
        if (!raw_centroid) {
            for (int d = 0; d < 3; d++) {
                s->center[d] = f->c[d] + q[5] * f->n[d];
                nrm[d] = f->n[d] - q[3] * f->u[d] - q[4] * f->v[d];
            }
            normalize3(nrm);
        }
    }
    for (int i = 0; i < 2; i++) {
        tangent3(dir[i], f, q ? q : (const double[6]){0}, t[i]);
        double pr = dot3(dir[i], nrm);   /* keep the axes in the plane of the output normal */
        for (int d = 0; d < 3; d++) dir[i][d] -= pr * nrm[d];
        normalize3(dir[i]);
    }
    /* Our sign: positive where the surface bends away from the normal; k1 >= k2. */
    double k1 = -kappa[1], k2 = -kappa[0];
    int major = fabs(k1) <= fabs(k2) ? 1 : 0;   /* index into dir: kappa[1] belongs to k1 */
    double kmax = RS_MAX(fabs(k1), fabs(k2)), kmin = RS_MIN(fabs(k1), fabs(k2));
    double ratio = 1.0;
    if (kmax * f->rho >= FLAT_KR) ratio = kmin > 0 ? RS_MIN(MAX_RATIO, sqrt(kmax / kmin)) : MAX_RATIO;
    const double *dmaj = dir[major], *dmin = dir[1 - major];
    if (ratio == 1.0) dmaj = f->u, dmin = f->v;
    for (int d = 0; d < 3; d++) {
        s->normal[d] = (float)nrm[d];
        s->major[d] = (float)dmaj[d];
    }
    s->k1 = (float)k1;
    s->k2 = (float)k2;
    s->point_count = (uint32_t)m;
    if (guarded) bounded_axes(s, xyz, mem, m, dmaj, dmin, m <= 2 ? 1.0 : ratio, 0.5 * hbar);
    else cover_axes(s, xyz, mem, m, dmaj, dmin, ratio, 0.5 * hbar);
}

/* 1 if the quadric may place the centre: enough members, a projection short against the cluster's
 * extent, a small residual and a bend that stays moderate over the fit radius. */
static int trusted(const double q[6], const frame *f, const rs__hits *hits, const double *xyz, size_t m,
                   double ext, double hbar)
{
    double size = RS_MAX(ext, 0.5 * hbar);
    if (m < TRUST_MIN_MEMBERS || fabs(q[5]) > TRUST_SHIFT * size) return 0;
    double kmax = 2 * (fabs(q[0]) + fabs(q[2])) + fabs(q[1]);   /* bound of |k| at the origin */
    if (kmax * f->rho > TRUST_BEND) return 0;
    return quadric_residual(q, f, hits, xyz) <= TRUST_RESIDUAL * size;
}

/* Keep the centroid c where it lies near the members (within half their mean bandwidth of one);
 * else move it to the member nearest to it (the centroid of a curled cluster is off the surface). */
static void on_surface_centre(double c[3], const double *xyz, const uint32_t *mem, size_t m, double hbar)
{
    double best = INFINITY;
    size_t bi = 0;
    for (size_t a = 0; a < m; a++) {
        const double *p = &xyz[3 * (size_t)mem[a]];
        double d2 = (p[0] - c[0]) * (p[0] - c[0]) + (p[1] - c[1]) * (p[1] - c[1]) + (p[2] - c[2]) * (p[2] - c[2]);
        if (d2 < best) best = d2, bi = a;
    }
    if (m > 2 && sqrt(best) > 0.5 * hbar) memcpy(c, &xyz[3 * (size_t)mem[bi]], 3 * sizeof *c);
}

void rs__splat_ball(double c[3], double *rho, const double *xyz, const float *h, const uint32_t *mem,
                    size_t m)
{
    double hbar, ext;
    member_stats(c, &hbar, &ext, xyz, h, mem, m);
    *rho = RS_MAX(ext, hbar);
}

int rs__splat_fit(rs_splat *out, const rs__kdtree *kd, const double *xyz, const float *nrm,
                  const float *h, const uint32_t *members, size_t m, const rs_params *p,
                  rs__hits *scratch)
{
    frame f;
    double hbar, ext, q[6];
    if (m == 0) return RS_EPARAM;
    member_stats(f.c, &hbar, &ext, xyz, h, members, m);
    f.rho = RS_MAX(ext, hbar);   /* = rs__splat_ball */
    if (!(f.rho > 0)) f.rho = 1e-30;
    RS_TRY(gather_fit(&f, scratch, kd));
    double flatness = pca_frame(&f, scratch, xyz, nrm, members, m);
    int ok = flatness > 1e-3 && fit_quadric(q, &f, scratch, xyz) == 0;
    int guarded = rs__size_controlled(p), raw = p->raw_centroid;
    memset(out, 0, sizeof *out);
    if (guarded) {
        if (ok && !trusted(q, &f, scratch, xyz, m, ext, hbar)) ok = 0;
        if (!ok || m <= 2) {
            raw = 1;
            on_surface_centre(f.c, xyz, members, m, hbar);
        }
    }
    finish_splat(out, &f, ok ? q : NULL, xyz, members, m, hbar, raw, guarded);
    return 0;
}

int rs__size_controlled(const rs_params *p)
{
    return p->target_count > 0 || p->target_ratio > 0 || p->max_error > 0;
}

double rs__splat_disc_dist(const rs_splat *s, const double p[3])
{
    double n[3] = {s->normal[0], s->normal[1], s->normal[2]}, u[3] = {s->major[0], s->major[1], s->major[2]};
    normalize3(n);
    double pr = dot3(u, n);
    for (int k = 0; k < 3; k++) u[k] -= pr * n[k];
    normalize3(u);
    double v[3] = {n[1] * u[2] - n[2] * u[1], n[2] * u[0] - n[0] * u[2], n[0] * u[1] - n[1] * u[0]};
    double d[3] = {p[0] - s->center[0], p[1] - s->center[1], p[2] - s->center[2]};
    double x = dot3(d, u), y = dot3(d, v), z = dot3(d, n), A = s->axis_major, B = s->axis_minor;
    double t = A > 0 && B > 0 ? (x / A) * (x / A) + (y / B) * (y / B) : (x != 0 || y != 0 ? INFINITY : 0);
    double in = 0;
    if (t > 1) in = isfinite(t) ? sqrt(x * x + y * y) * (1 - 1 / sqrt(t)) : sqrt(x * x + y * y);
    return sqrt(in * in + z * z);
}
