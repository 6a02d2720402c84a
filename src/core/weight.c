/* weight.c - the sampling weight of every core point, for the size-controlled clustering (cluster.c,
 * rs__cluster_quota): w_i = a_i * g_i, a_i ~ r_i^2 the point's share of the surface area (r_i its
 * kNN radius) and g_i = (C_i^2 + C_f^2 + N_i^2)^(GAMMA/2), with C_i its bend
 * sqrt(MEAN_SHARE H^2 + (1 - MEAN_SHARE) (k1^2 + k2^2) / 2) (H = (k1 + k2) / 2 the mean curvature),
 * C_f a floor and N_i the curvature that its noise is worth.
 *
 * Why: a planar piece of size s on a surface of curvature k deviates by about k s^2 / 8; at a fixed
 * count, the mean deviation is smallest when the density of splats goes as sqrt(k) (GAMMA = 0.5) and
 * the maximum when it goes as k. GAMMA = 0.75 between the two measured best on the plane and MLS
 * measures (bench/history.md: 0.5 and 1.0 lost 1-3% on the meshes). The floor C_f keeps flat regions
 * sampled (splats of bounded size there). Where the surface is noisy, the local error of a splat of
 * size s is the noise sigma as much as the bend: N_i = NOISE_TERM * 8 sigma_i / s^2 is the curvature
 * that would deviate as much, s^2 = pi r_i^2 / (k ratio) the area of a splat at the target ratio
 * (no term without a target). It moves splats from flat clean ground to rough parts (vegetation,
 * misregistered overlaps), where the reconstruction error is large: 16-18% lower error on the LiDAR
 * tile at 6% (2-3% at 2%), 3-8% on the merged scans, the meshes within 0.5% (bench/history.md).
 * Splitting the cluster of largest weight mass first ends with clusters of about equal mass, so
 * the density follows g.
 *
 * Why the mean curvature: a surface is rebuilt from points by planes (or MLS) through each place's
 * nearest samples, which lie around it; their centroid sits off the surface by about
 * (k1 <x^2> + k2 <y^2>) / 2 = H <r^2> / 2, so a saddle (H = 0) is rebuilt as well as a plane and
 * needs no more samples. A splat's own rim still departs by k r^2 / 2 along each principal
 * direction, so the curvedness keeps a quarter of the weight: saddle splats stay bounded. Measured
 * at 6% and 2% on the six shared models (bench/history.md): the plane measure 1.2% lower (geometric
 * mean) than with the curvedness alone, the MLS measure 0.7%, the mean coverage distance lower.
 *
 * The bend is measured from a least-squares quadric z = a x^2 + b xy + c y^2 + d x + e y + f
 * over the point's 2-ring (rs__weight_ring: its kNN row and the farther entries of its neighbours'
 * rows, RS__WEIGHT_RING points) about their PCA normal. Over the kNN row alone, scanner noise swamps the
 * bend: after the discount below it was 0 at 98% of the merged bunny scans' points, so the density
 * there followed only the floor. A coefficient's noise variance goes as sigma^2 / (m r^4), so twice
 * the points over a sqrt(2) times larger radius divide the noise's share by about 8 (bench/history.md:
 * 2% lower error over the shared models, 3-5% on the scans). The streaming partition's sample
 * (stream_part.c) keeps the kNN-row fit and its median: its rows already span many tile kNN radii.
 * Scanner noise in z leaves the coefficients unbiased but inflates their squares by their variance; the residual variance of the fit estimates the noise
 * (sigma^2) and that inflation is subtracted (three times over: pure noise on a plane then gives C
 * near 0, not a split, while a real bend stays positive). rs__weight_median (the sample's) takes the
 * median over the k nearest before the square root, for fits over the kNN row alone (10 degrees of
 * freedom, a heavy upper tail); the 2-ring fit's 26 need none (the median cost 0.2% there). */
#include <math.h>
#include <string.h>

#include "core/core.h"

#define GAMMA 0.75         /* density ~ curvedness^GAMMA (mean-error optimum 0.5, maximum-error 1) */
#define FLOOR_FRAC 0.25    /* C_f = FLOOR_FRAC * the area-weighted mean bend of the tile (0.5: 0.3% worse) */
#define MEAN_SHARE 0.75    /* share of H^2 in the squared bend (1: plane measure 0.5% lower, coverage worse) */
#define NOISE_TERM 0.25    /* N_i in units of 8 sigma / s^2 (0.5 with the kNN-row fit; 0.5 / 1 here: 0.8% / 2.4% more error) */
#define FIT_K_MAX 64
/* Multiple of the expected noise inflation subtracted from the squared curvedness: 1 would be the
 * unbiased discount; 3 keeps the heavy upper tail of pure noise from reading as curvature (a plane
 * with noise of half the point spacing: 1.18 times the splats of a clean one, 1.9 times with 1). */
#define NOISE_DISCOUNT 3.0

/* Two doubles, for sums that the compiler keeps in one SSE2 register (GCC and Clang vectors:
 * element-wise IEEE operations, a scalar operand broadcast). */
typedef double v2d __attribute__((vector_size(16)));

/* rs__chol_factor and rs__chol_solve for n = 6, the same operations in the same order, with their
 * loops unrolled so that the factor stays in registers: their chains of divisions and square roots
 * no longer pass through memory. */
static RS__INLINE_ALWAYS int chol6_factor(double *a)
{
    double ridge = 0;
    _Pragma("GCC unroll 6") for (int i = 0; i < 6; i++) ridge += a[i * 6 + i];
    ridge = ridge * 1e-12 / 6;
    _Pragma("GCC unroll 6") for (int j = 0; j < 6; j++) {
        double d = a[j * 6 + j] + ridge;
        _Pragma("GCC unroll 6") for (int k = 0; k < j; k++) d -= a[j * 6 + k] * a[j * 6 + k];
        if (!(d > 0)) return -1;
        d = sqrt(d);
        a[j * 6 + j] = d;
        _Pragma("GCC unroll 6") for (int i = j + 1; i < 6; i++) {
            double s = a[i * 6 + j];
            _Pragma("GCC unroll 6") for (int k = 0; k < j; k++) s -= a[i * 6 + k] * a[j * 6 + k];
            a[i * 6 + j] = s / d;
        }
    }
    return 0;
}

static RS__INLINE_ALWAYS void chol6_solve(const double *l, const double *b, double *x)
{
    double y[6];
    _Pragma("GCC unroll 6") for (int i = 0; i < 6; i++) {
        double s = b[i];
        _Pragma("GCC unroll 6") for (int k = 0; k < i; k++) s -= l[i * 6 + k] * y[k];
        y[i] = s / l[i * 6 + i];
    }
    _Pragma("GCC unroll 6") for (int i = 5; i >= 0; i--) {
        double s = y[i];
        _Pragma("GCC unroll 6") for (int k = i + 1; k < 6; k++) s -= l[k * 6 + i] * x[k];
        x[i] = s / l[i * 6 + i];
    }
}

/* (A^-1)_cc from the factor l of chol6_factor: chol6_solve's x[c] for b = e_c, bit for bit. Its
 * forward pass gives y = +0 above c, and subtracting l * (+0) leaves every sum as it is, so the
 * sums start at c; the backward pass stops at c, which x[c] alone needs. */
static RS__INLINE_ALWAYS double inv_diag(const double *l, int c)
{
    double y[6], x[6];
    y[c] = 1 / l[c * 6 + c];
    _Pragma("GCC unroll 6") for (int i = c + 1; i < 6; i++) {
        double s = 0;
        _Pragma("GCC unroll 6") for (int k = c; k < i; k++) s -= l[i * 6 + k] * y[k];
        y[i] = s / l[i * 6 + i];
    }
    _Pragma("GCC unroll 6") for (int i = 5; i >= c; i--) {
        double s = y[i];
        _Pragma("GCC unroll 6") for (int k = i + 1; k < 6; k++) s -= l[k * 6 + i] * x[k];
        x[i] = s / l[i * 6 + i];
    }
    return x[c];
}

/* v[3..6) and v[6..9): unit tangent axes for the unit normal v[0..3), the coordinate axis least along
 * it made orthogonal to it, then the normal times that. */
static RS__INLINE_ALWAYS void tangent_axes(double *v)
{
    int ax = fabs(v[0]) <= fabs(v[1]) && fabs(v[0]) <= fabs(v[2]) ? 0 : fabs(v[1]) <= fabs(v[2]) ? 1 : 2;
    double t[3] = {0, 0, 0};
    t[ax] = 1;
    for (int k = 0; k < 3; k++) t[k] -= v[ax] * v[k];
    double tn = sqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2]);
    for (int k = 0; k < 3; k++) v[3 + k] = t[k] / tn;
    v[6] = v[1] * v[5] - v[2] * v[4], v[7] = v[2] * v[3] - v[0] * v[5], v[8] = v[0] * v[4] - v[1] * v[3];
}

/* A fit's points in structure-of-arrays form, two points a vector: lane (a & 1) of x[a / 2] is
 * point a's coordinate. Loops over the points then run two points an instruction, each lane doing
 * the scalar arithmetic of its point; sums over the points still add their terms one point after the
 * other (lo, then hi), in the order of the plain loop. For an odd count the last vector's second lane
 * is a phantom point at the centroid, centred to 0: it adds only zero products, and x + 0 = x for
 * every sum (a sum started at +0 is never -0, and x + (-0) = x for every x), so no sum changes. */
typedef struct fit_pts {
    v2d x[FIT_K_MAX / 2], y[FIT_K_MAX / 2], z[FIT_K_MAX / 2];
} fit_pts;

/* The pair (a[0], b[0]) and the pair (a[1], b[1]): the terms of two sums for the first and for the
 * second point of a vector (unpcklpd, unpckhpd). */
static RS__INLINE_ALWAYS v2d lo2(v2d a, v2d b) { return (v2d){a[0], b[0]}; }
static RS__INLINE_ALWAYS v2d hi2(v2d a, v2d b) { return (v2d){a[1], b[1]}; }

/* The normal equations of the quadric fit (lower triangle of A, and B) over the centred points of d,
 * whose frame coordinates (x, y, z) replace them, v the frame (rows: normal, two tangent axes). The
 * basis is (x^2, xy, y^2, x, y, 1): a row times the constant 1 is the row itself, the sums of x x,
 * y x and y y are those of the basis' x^2, xy and y^2 (the same products), and the sum of 1 * 1 is
 * m (exact). Each sum adds its terms in the plain loop's order; two sums share a register where
 * their terms pair up. */
static RS__INLINE_ALWAYS void normal_equations(double *A, double *B, fit_pts *d, size_t m, const double *v)
{
    v2d s00_10 = {0, 0}, s11_21 = {0, 0}, s20_22 = {0, 0}, s30_31 = {0, 0}, s32_40 = {0, 0};
    v2d s41_42 = {0, 0}, s50_51 = {0, 0}, s52_53 = {0, 0};
    v2d b0_1 = {0, 0}, b2_3 = {0, 0}, b4_5 = {0, 0};
    double s54 = 0;
    for (size_t i = 0; i < (m + 1) / 2; i++) {
        v2d px = d->x[i], py = d->y[i], pz = d->z[i];
        v2d x = px * v[3] + py * v[4] + pz * v[5], y = px * v[6] + py * v[7] + pz * v[8];
        v2d z = px * v[0] + py * v[1] + pz * v[2];
        v2d f0 = x * x, f1 = x * y, f2 = y * y;
        d->x[i] = x, d->y[i] = y, d->z[i] = z;
        v2d a, b;
#define ADD2(s, ta, tb) (a = (ta), b = (tb), s += lo2(a, b), s += hi2(a, b))
        ADD2(s00_10, f0 * f0, f0 * f1), ADD2(s11_21, f1 * f1, f1 * f2), ADD2(s20_22, f2 * f0, f2 * f2);
        ADD2(s30_31, x * f0, x * f1), ADD2(s32_40, x * f2, y * f0), ADD2(s41_42, y * f1, y * f2);
        ADD2(s50_51, f0, f1), ADD2(s52_53, f2, x);
        ADD2(b0_1, z * f0, z * f1), ADD2(b2_3, z * f2, z * x), ADD2(b4_5, z * y, z);
#undef ADD2
        s54 += y[0], s54 += y[1];
    }
    memset(A, 0, 36 * sizeof *A);
    A[0] = s00_10[0];
    A[6] = s00_10[1], A[7] = s11_21[0];
    A[12] = s20_22[0], A[13] = s11_21[1], A[14] = s20_22[1];
    A[18] = s30_31[0], A[19] = s30_31[1], A[20] = s32_40[0], A[21] = s50_51[0];
    A[24] = s32_40[1], A[25] = s41_42[0], A[26] = s41_42[1], A[27] = s50_51[1], A[28] = s52_53[0];
    A[30] = s50_51[0], A[31] = s50_51[1], A[32] = s52_53[0], A[33] = s52_53[1], A[34] = s54, A[35] = (double)m;
    B[0] = b0_1[0], B[1] = b0_1[1], B[2] = b2_3[0], B[3] = b2_3[1], B[4] = b4_5[0], B[5] = b4_5[1];
}

/* The residual sum of squares of the quadric q over the frame coordinates of d, the fit's terms
 * summed from 0 in the basis' order, the squares added point after point. */
static RS__INLINE_ALWAYS double residual_ss(const fit_pts *d, size_t m, const double *q)
{
    double rss = 0;
    for (size_t i = 0; i < (m + 1) / 2; i++) {
        v2d x = d->x[i], y = d->y[i];
        v2d fit = 0.0 + q[0] * (x * x) + q[1] * (x * y) + q[2] * (y * y) + q[3] * x + q[4] * y + q[5];
        v2d e = (d->z[i] - fit) * (d->z[i] - fit);
        rss += e[0];
        if (2 * i + 1 < m) rss += e[1];   /* not the phantom's */
    }
    return rss;
}

/* Noise-discounted squared curvedness (in 1 / model units^2; negative where the noise estimate
 * exceeds the bend) of the m points of d (m >= 7; offsets from the first, which is 0), g their
 * centroid (gather's), r > 0 the neighbourhood radius (coordinates are scaled by it). d is
 * overwritten.
 *
 * Bit for bit the plain loops over the points with their sums through arrays, only cheaper: every
 * sum is a local, so the compiler keeps it in a register, two sums share an SSE2 register where
 * their terms pair up, and two points share one in the arithmetic before the sums (fit_pts). */
RS__CLONES_AVX static double curvedness(fit_pts *d, size_t m, const double *g, double r, double *out_s2)
{
    if (m & 1) {   /* the phantom, centred to +0 */
        d->x[m / 2][1] = g[0], d->y[m / 2][1] = g[1], d->z[m / 2][1] = g[2];
    }
    v2d c00_01 = {0, 0}, c11_12 = {0, 0}, c02_22 = {0, 0};   /* the covariance's upper triangle */
    for (size_t i = 0; i < (m + 1) / 2; i++) {   /* centred and scaled, and their products summed */
        v2d x = (d->x[i] - g[0]) / r, y = (d->y[i] - g[1]) / r, z = (d->z[i] - g[2]) / r;
        d->x[i] = x, d->y[i] = y, d->z[i] = z;
        v2d a = x * x, b = x * y;
        c00_01 += lo2(a, b), c00_01 += hi2(a, b);
        a = y * y, b = y * z;
        c11_12 += lo2(a, b), c11_12 += hi2(a, b);
        a = z * x, b = z * z;
        c02_22 += lo2(a, b), c02_22 += hi2(a, b);
    }
    double c01 = c00_01[1], c02 = c02_22[0], c12 = c11_12[1];
    double cov[9] = {c00_01[0], c01, c02, c01, c11_12[0], c12, c02, c12, c02_22[1]}, w[3], v[9];
    /* The frame: the PCA normal in closed form (Jacobi where that is not defined: a repeated smallest
     * eigenvalue) and any two tangent axes. The bend and the residuals do not change under a turn
     * about the normal, the noise discount hardly (it leaves out the covariance of a and c): the
     * same error as with Jacobi's axes on the shared models, at 15% less of the fit's time
     * (bench/history.md). */
    if (rs__eig3_min(cov, v) == 0) tangent_axes(v);
    else rs__eig3(cov, w, v);   /* v rows: normal (smallest), then the two tangent axes */
    double A[36], B[6], q[6];
    normal_equations(A, B, d, m, v);
    *out_s2 = 0;
    if (chol6_factor(A) < 0) return 0;
    double v0 = inv_diag(A, 0), v1 = inv_diag(A, 1), v2 = inv_diag(A, 2);   /* the variances / s2 */
    chol6_solve(A, B, q);
    double s2 = residual_ss(d, m, q) / (double)(m - 6);
    *out_s2 = s2 * r * r;
    /* Twice the squared bend: (1 - MEAN_SHARE) |Hessian|_F^2 + MEAN_SHARE 2 H^2, with |Hessian|_F^2 =
     * k1^2 + k2^2 = 4a^2 + 2b^2 + 4c^2 and H = a + c; the noise inflation of each by the coefficients'
     * variances (the covariance of a and c left out). */
    double f2 = 4 * q[0] * q[0] + 2 * q[1] * q[1] + 4 * q[2] * q[2], m2 = 2 * (q[0] + q[2]) * (q[0] + q[2]);
    double nf = s2 * (4 * v0 + 2 * v1 + 4 * v2), nm = s2 * 2 * (v0 + v2);
    double h2 = (1 - MEAN_SHARE) * f2 + MEAN_SHARE * m2, noise = (1 - MEAN_SHARE) * nf + MEAN_SHARE * nm;
    return (h2 - NOISE_DISCOUNT * noise) / 2 / (r * r);
}

/* gather's loop, pow2 a constant where it is inlined: dividing by m is multiplying by 1 / m when m
 * is a power of two (both are the exact quotient, rounded once), which the 2-ring's 32 points are. */
static RS__INLINE_ALWAYS double gather_loop(fit_pts *d, double *g, const double *pts, const uint32_t *set, size_t m,
                                 int pow2)
{
    const double *o = &pts[3 * (size_t)set[0]];
    const v2d o01 = {o[0], o[1]};
    const double inv = 1.0 / (double)m, dm = (double)m;
    v2d g01 = {0, 0};
    double g2 = 0, r2 = 0;
    for (size_t a = 0; a < m; a++) {
        const double *q = &pts[3 * (size_t)set[a]];
        v2d d01 = (v2d){q[0], q[1]} - o01;
        double d2 = q[2] - o[2];
        d->x[a / 2][a & 1] = d01[0], d->y[a / 2][a & 1] = d01[1], d->z[a / 2][a & 1] = d2;
        v2d sq = d01 * d01;
        double l2 = sq[0] + sq[1] + d2 * d2;   /* |o - q|^2 bit for bit: negation is exact */
        r2 = RS_MAX(r2, l2);
        if (pow2) g01 += d01 * inv, g2 += d2 * inv;
        else g01 += d01 / dm, g2 += d2 / dm;
    }
    g[0] = g01[0], g[1] = g01[1], g[2] = g2;
    return r2;
}

/* d = the points pts[set[a]] - pts[set[0]] for a < m (m > 0), g = their mean; returns the largest
 * squared length of them. */
static RS__INLINE_ALWAYS double gather(fit_pts *d, double *g, const double *pts, const uint32_t *set, size_t m)
{
    return (m & (m - 1)) == 0 ? gather_loop(d, g, pts, set, m, 1) : gather_loop(d, g, pts, set, m, 0);
}

void rs__weight_c2(float *out_c2, float *out_r, float *out_s2, const double *pts, const uint32_t *rows, size_t k, size_t count)
{
    fit_pts d;
    double g[3];
    size_t m = RS_MIN(k, (size_t)FIT_K_MAX);
    for (size_t t = 0; t < count; t++) {
        const uint32_t *row = &rows[t * k];
        const double *p = &pts[3 * (size_t)row[0]], *q = &pts[3 * (size_t)row[k - 1]];
        double r = sqrt((p[0] - q[0]) * (p[0] - q[0]) + (p[1] - q[1]) * (p[1] - q[1]) + (p[2] - q[2]) * (p[2] - q[2]));
        out_r[t] = (float)r;
        double s2 = 0;
        if (m >= 7 && r > 0) {
            gather(&d, g, pts, row, m);
            out_c2[t] = (float)curvedness(&d, m, g, r, &s2);
        } else {
            out_c2[t] = 0.0f;
        }
        if (out_s2) out_s2[t] = (float)s2;
    }
}

RS__CLONES_AVX void rs__weight_c2_set(float *out_c2, float *out_s2, const double *pts, const uint32_t *set, size_t m)
{
    fit_pts d;
    double g[3], s2 = 0, r = m ? sqrt(gather(&d, g, pts, set, m)) : 0;
    *out_c2 = m >= 7 && r > 0 ? (float)curvedness(&d, m, g, r, &s2) : 0.0f;
    *out_s2 = (float)s2;
}

#define RING_SLOTS 256   /* open addressing for at most FIT_K_MAX keys: never full, rarely a collision (128: 3% fewer instructions, 7% more time, the collisions mispredicting) */

/* Appends q to out[0..m) unless seen holds it, and returns the new count; out[m] is written either
 * way (m < the room of out). Branch-free but for collisions: whether q is new follows no pattern, and
 * a branch on it mispredicted. */
static inline size_t ring_add(uint32_t *seen, uint32_t *out, size_t m, uint32_t q)
{
    uint32_t h = (q * 2654435761u) >> 24;   /* the top 8 bits: RING_SLOTS */
    /* The slot is taken by another key iff s + 1 (0 for an empty slot) and s ^ q are both non-zero:
     * one test of their product (exact in 64 bits), where two comparisons became a branch on each. */
    for (uint32_t s = seen[h]; (uint64_t)(uint32_t)(s + 1u) * (s ^ q) != 0; s = seen[h]) h = (h + 1) & (RING_SLOTS - 1);
    size_t fresh = seen[h] != q;
    seen[h] = q;
    out[m] = q;
    return m + fresh;
}

size_t rs__weight_ring(uint32_t *out, const uint32_t *nbr, size_t k, size_t i, const uint8_t *active, size_t cap)
{
    uint32_t seen[RING_SLOTS];
    const uint32_t *rows[RS__KNN_MAX];   /* the rows of the active neighbours, in row order */
    memset(seen, 0xff, sizeof seen);
    cap = RS_MIN(cap, (size_t)FIT_K_MAX);
    const uint32_t *row = &nbr[i * k];
    size_t m = 0, nr = 0;
    for (size_t t = 0; t < k && m < cap; t++) m = ring_add(seen, out, m, row[t]);
    /* Round robin over the neighbours, farthest entries of their rows first: the ring grows outward
     * evenly on every side rather than toward the nearest neighbour's. */
    if (k > RS__KNN_MAX) {   /* rows longer than the kNN's: the flags read in the loop */
        for (size_t u = k - 1; u > 0 && m < cap; u--)
            for (size_t t = 1; t < k && m < cap; t++)
                if (!active || active[row[t]]) m = ring_add(seen, out, m, nbr[(size_t)row[t] * k + u]);
        return m;
    }
    for (size_t t = 1; t < k; t++)   /* a branch (nearly always taken), not a sum of flags: it lets */
        if (!active || active[row[t]]) rows[nr++] = &nbr[(size_t)row[t] * k];   /* the rows load early */
    for (size_t u = k - 1; u > 0 && m < cap; u--)
        for (size_t t = 0; t < nr && m < cap; t++) m = ring_add(seen, out, m, rows[t][u]);
    return m;
}

/* The 8th and 9th smallest of v[0..16) into v[7] and v[8] (the rest is left in any order): the 53
 * compare-exchanges of Batcher's odd-even merge sort of 16 that reach those two places, branch-free.
 * The insertion sort's data-dependent branches mispredicted; this gives the same two values (equal
 * floats are equal bits, but for -0 and +0, whose order no later use sees). No NaN in v. */
static void middle16(float *v)
{
#define CE(i, j) do { float lo_ = RS_MIN(v[i], v[j]), hi_ = RS_MAX(v[i], v[j]); v[i] = lo_, v[j] = hi_; } while (0)
    CE(0, 1); CE(2, 3); CE(0, 2); CE(1, 3); CE(1, 2); CE(4, 5); CE(6, 7); CE(4, 6); CE(5, 7); CE(5, 6);
    CE(0, 4); CE(2, 6); CE(2, 4); CE(1, 5); CE(3, 7); CE(3, 5); CE(1, 2); CE(3, 4); CE(5, 6); CE(8, 9);
    CE(10, 11); CE(8, 10); CE(9, 11); CE(9, 10); CE(12, 13); CE(14, 15); CE(12, 14); CE(13, 15);
    CE(13, 14); CE(8, 12); CE(10, 14); CE(10, 12); CE(9, 13); CE(11, 15); CE(11, 13); CE(9, 10);
    CE(11, 12); CE(13, 14); CE(0, 8); CE(4, 12); CE(4, 8); CE(2, 10); CE(6, 14); CE(6, 10); CE(6, 8);
    CE(1, 9); CE(5, 13); CE(5, 9); CE(3, 11); CE(7, 15); CE(7, 11); CE(7, 9); CE(7, 8);
#undef CE
}

void rs__weight_median(float *out_curv, const float *c2, const uint32_t *rows, size_t k, size_t count)
{
    float v[FIT_K_MAX];
    size_t m = RS_MIN(k, (size_t)FIT_K_MAX);
    for (size_t t = 0; t < count; t++) {
        int nan = 0;
        for (size_t a = 0; a < m; a++) v[a] = c2[rows[t * k + a]], nan |= v[a] != v[a];
        if (m == 16 && !nan) {
            middle16(v);
            out_curv[t] = (float)sqrt(RS_MAX(0.0, 0.5 * ((double)v[7] + (double)v[8])));
            continue;
        }
        for (size_t a = 1; a < m; a++) {   /* insertion sort (m <= 64), shifting rather than swapping */
            float x = v[a];
            size_t b = a;
            for (; b > 0 && v[b - 1] > x; b--) v[b] = v[b - 1];
            v[b] = x;
        }
        double med = m ? 0.5 * ((double)v[(m - 1) / 2] + (double)v[m / 2]) : 0;
        out_curv[t] = (float)sqrt(RS_MAX(0.0, med));
    }
}

double rs__weight_floor(const float *curv, const float *r, size_t n)
{
    double sa = 0, sc = 0;
    for (size_t i = 0; i < n; i++) {
        double a = (double)r[i] * r[i];
        sa += a;
        sc += a * curv[i];
    }
    return sa > 0 ? FLOOR_FRAC * sc / sa : 0;
}

void rs__weight_finish(double *out_w, const float *curv, const float *r, const float *noise2, size_t n,
                       double floor_c, double ratio, size_t k)
{
    double f2 = floor_c * floor_c;
    for (size_t i = 0; i < n; i++) {
        double c = curv[i], a = (double)r[i] * r[i];
        double cn2 = 0;
        if (noise2 && ratio > 0 && a > 0) {   /* 8 sigma / s^2, s^2 = pi r^2 / (k ratio) the splat's area */
            double cn = NOISE_TERM * 8 * sqrt((double)noise2[i]) * (double)k * ratio / (3.14159265358979 * a);
            cn2 = cn * cn;
        }
        double g = f2 + cn2 + c * c > 0 ? pow(f2 + cn2 + c * c, 0.5 * GAMMA) : 1.0;
        out_w[i] = a * g;
    }
}
