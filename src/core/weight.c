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
static inline int chol6_factor(double *a)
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

static inline void chol6_solve(const double *l, const double *b, double *x)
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
static inline double inv_diag(const double *l, int c)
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
static void tangent_axes(double *v)
{
    int ax = fabs(v[0]) <= fabs(v[1]) && fabs(v[0]) <= fabs(v[2]) ? 0 : fabs(v[1]) <= fabs(v[2]) ? 1 : 2;
    double t[3] = {0, 0, 0};
    t[ax] = 1;
    for (int k = 0; k < 3; k++) t[k] -= v[ax] * v[k];
    double tn = sqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2]);
    for (int k = 0; k < 3; k++) v[3 + k] = t[k] / tn;
    v[6] = v[1] * v[5] - v[2] * v[4], v[7] = v[2] * v[3] - v[0] * v[5], v[8] = v[0] * v[4] - v[1] * v[3];
}

/* Noise-discounted squared curvedness (in 1 / model units^2; negative where the noise estimate
 * exceeds the bend) of the m points d[3a..3a+3), a < m (m >= 7; offsets from the first, d[0..3) = 0),
 * around their centroid, r > 0 the neighbourhood radius (coordinates are scaled by it). d is
 * overwritten.
 *
 * Bit for bit the plain loops over the points with their sums through arrays, only cheaper: every
 * sum is a local, so the compiler keeps it in a register, and two sums share an SSE2 register where
 * their terms pair up (each lane is its scalar sum, term for term: a product's factors commute
 * exactly); dividing by m is multiplying by 1 / m when m is a power of two (both are the exact
 * quotient, rounded once), which the 2-ring's 32 points are; the divisions by r, which bound their
 * loop, go two to an instruction. */
static double curvedness(double *d, size_t m, double r, double *out_s2)
{
    double g0 = 0, g1 = 0, g2 = 0;
    if ((m & (m - 1)) == 0) {
        const double inv = 1.0 / (double)m;
        for (size_t a = 0; a < 3 * m; a += 3) g0 += d[a] * inv, g1 += d[a + 1] * inv, g2 += d[a + 2] * inv;
    } else {
        const double dm = (double)m;
        for (size_t a = 0; a < 3 * m; a += 3) g0 += d[a] / dm, g1 += d[a + 1] / dm, g2 += d[a + 2] / dm;
    }
    /* Centred and scaled, two points an iteration: coordinate pairs (0, 1), (2, 0), (1, 2). */
    const v2d g01 = {g0, g1}, g20 = {g2, g0}, g12 = {g1, g2};
    size_t e = 0;
    for (; e + 6 <= 3 * m; e += 6) {
        v2d u = {d[e], d[e + 1]}, w = {d[e + 2], d[e + 3]}, z = {d[e + 4], d[e + 5]};
        u = (u - g01) / r, w = (w - g20) / r, z = (z - g12) / r;
        d[e] = u[0], d[e + 1] = u[1], d[e + 2] = w[0], d[e + 3] = w[1], d[e + 4] = z[0], d[e + 5] = z[1];
    }
    if (e < 3 * m) d[e] = (d[e] - g0) / r, d[e + 1] = (d[e + 1] - g1) / r, d[e + 2] = (d[e + 2] - g2) / r;
    v2d c00_01 = {0, 0}, c11_12 = {0, 0}, c02_22 = {0, 0};   /* the covariance's upper triangle */
    for (size_t a = 0; a < 3 * m; a += 3) {
        const double *p = &d[a];
        v2d p01 = {p[0], p[1]}, p12 = {p[1], p[2]}, p02 = {p[0], p[2]};
        c00_01 += p[0] * p01, c11_12 += p[1] * p12, c02_22 += p[2] * p02;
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
    /* The normal equations' lower triangle (the factor reads no other). The basis is
     * (x^2, xy, y^2, x, y, 1): a row times the constant 1 is the row itself, and the sums of x x,
     * y x and y y are those of the basis' x^2, xy and y^2 (the same products). The frame's
     * coordinates (x, y, z) overwrite d, for the residuals. */
    const v2d t0 = {v[3], v[6]}, t1 = {v[4], v[7]}, t2 = {v[5], v[8]};
    v2d s00_10 = {0, 0}, s11_21 = {0, 0}, s20_22 = {0, 0}, s30_31 = {0, 0}, s32_40 = {0, 0};
    v2d s41_42 = {0, 0}, s50_51 = {0, 0}, s52_53 = {0, 0}, s54_55 = {0, 0};
    v2d b0_1 = {0, 0}, b2_3 = {0, 0}, b4_5 = {0, 0};
    for (size_t a = 0; a < 3 * m; a += 3) {
        double *p = &d[a];
        v2d xy = p[0] * t0 + p[1] * t1 + p[2] * t2;
        double z = p[0] * v[0] + p[1] * v[1] + p[2] * v[2], x = xy[0], y = xy[1];
        v2d f01 = x * xy;   /* (x^2, xy) */
        double f0 = f01[0], f1 = f01[1], f2 = y * y;
        v2d f12 = {f1, f2}, f02 = {f0, f2}, f2x = {f2, x}, f20 = {f2, f0}, y1 = {y, 1.0};
        p[0] = x, p[1] = y, p[2] = z;
        s00_10 += f0 * f01, s11_21 += f1 * f12, s20_22 += f2 * f02;
        s30_31 += x * f01, s32_40 += xy * f20, s41_42 += y * f12;
        s50_51 += f01, s52_53 += f2x, s54_55 += y1;
        b0_1 += z * f01, b2_3 += z * f2x, b4_5 += z * y1;
    }
    double A[36] = {0}, B[6] = {b0_1[0], b0_1[1], b2_3[0], b2_3[1], b4_5[0], b4_5[1]}, q[6];
    A[0] = s00_10[0];
    A[6] = s00_10[1], A[7] = s11_21[0];
    A[12] = s20_22[0], A[13] = s11_21[1], A[14] = s20_22[1];
    A[18] = s30_31[0], A[19] = s30_31[1], A[20] = s32_40[0], A[21] = s50_51[0];
    A[24] = s32_40[1], A[25] = s41_42[0], A[26] = s41_42[1], A[27] = s50_51[1], A[28] = s52_53[0];
    A[30] = s50_51[0], A[31] = s50_51[1], A[32] = s52_53[0], A[33] = s52_53[1], A[34] = s54_55[0], A[35] = s54_55[1];
    *out_s2 = 0;
    if (chol6_factor(A) < 0) return 0;
    double v0 = inv_diag(A, 0), v1 = inv_diag(A, 1), v2 = inv_diag(A, 2);   /* the variances / s2 */
    chol6_solve(A, B, q);
    double rss = 0;
    for (size_t a = 0; a < 3 * m; a += 3) {   /* the fit's terms summed from 0 in the basis' order */
        double x = d[a], y = d[a + 1];
        double fit = 0 + q[0] * (x * x) + q[1] * (x * y) + q[2] * (y * y) + q[3] * x + q[4] * y + q[5];
        rss += (d[a + 2] - fit) * (d[a + 2] - fit);
    }
    double s2 = rss / (double)(m - 6);
    *out_s2 = s2 * r * r;
    /* Twice the squared bend: (1 - MEAN_SHARE) |Hessian|_F^2 + MEAN_SHARE 2 H^2, with |Hessian|_F^2 =
     * k1^2 + k2^2 = 4a^2 + 2b^2 + 4c^2 and H = a + c; the noise inflation of each by the coefficients'
     * variances (the covariance of a and c left out). */
    double f2 = 4 * q[0] * q[0] + 2 * q[1] * q[1] + 4 * q[2] * q[2], m2 = 2 * (q[0] + q[2]) * (q[0] + q[2]);
    double nf = s2 * (4 * v0 + 2 * v1 + 4 * v2), nm = s2 * 2 * (v0 + v2);
    double h2 = (1 - MEAN_SHARE) * f2 + MEAN_SHARE * m2, noise = (1 - MEAN_SHARE) * nf + MEAN_SHARE * nm;
    return (h2 - NOISE_DISCOUNT * noise) / 2 / (r * r);
}

/* d[3a..3a+3) = pts[set[a]] - pts[set[0]] for a < m; returns the largest squared length of them. */
static double gather(double *d, const double *pts, const uint32_t *set, size_t m)
{
    const double *o = &pts[3 * (size_t)set[0]];
    double r2 = 0;
    for (size_t a = 0; a < m; a++) {
        const double *q = &pts[3 * (size_t)set[a]];
        double d0 = q[0] - o[0], d1 = q[1] - o[1], d2 = q[2] - o[2];
        d[3 * a] = d0, d[3 * a + 1] = d1, d[3 * a + 2] = d2;
        double l2 = d0 * d0 + d1 * d1 + d2 * d2;   /* |o - q|^2 bit for bit: negation is exact */
        r2 = RS_MAX(r2, l2);
    }
    return r2;
}

void rs__weight_c2(float *out_c2, float *out_r, float *out_s2, const double *pts, const uint32_t *rows, size_t k, size_t count)
{
    double d[3 * FIT_K_MAX];
    size_t m = RS_MIN(k, (size_t)FIT_K_MAX);
    for (size_t t = 0; t < count; t++) {
        const uint32_t *row = &rows[t * k];
        const double *p = &pts[3 * (size_t)row[0]], *q = &pts[3 * (size_t)row[k - 1]];
        double r = sqrt((p[0] - q[0]) * (p[0] - q[0]) + (p[1] - q[1]) * (p[1] - q[1]) + (p[2] - q[2]) * (p[2] - q[2]));
        out_r[t] = (float)r;
        double s2 = 0;
        if (m >= 7 && r > 0) {
            gather(d, pts, row, m);
            out_c2[t] = (float)curvedness(d, m, r, &s2);
        } else {
            out_c2[t] = 0.0f;
        }
        if (out_s2) out_s2[t] = (float)s2;
    }
}

void rs__weight_c2_set(float *out_c2, float *out_s2, const double *pts, const uint32_t *set, size_t m)
{
    double d[3 * FIT_K_MAX];
    double s2 = 0, r = sqrt(gather(d, pts, set, m));
    *out_c2 = m >= 7 && r > 0 ? (float)curvedness(d, m, r, &s2) : 0.0f;
    *out_s2 = (float)s2;
}

#define RING_SLOTS 256   /* open addressing for at most FIT_K_MAX keys: never full, rarely a collision */

/* Appends q to out[0..m) unless seen holds it, and returns the new count; out[m] is written either
 * way (m < the room of out). Branch-free but for collisions: whether q is new follows no pattern, and
 * a branch on it mispredicted. */
static size_t ring_add(uint32_t *seen, uint32_t *out, size_t m, uint32_t q)
{
    uint32_t h = (q * 2654435761u) >> 24;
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
