/* test_weight.c - the sampling weights' inputs (core/weight.c) and the 3x3 eigen-solver they use
 * (core/linalg.c): the 2-ring against a plain reference (order, repeats, inactive neighbours, caps,
 * rows longer than the kNN's), the quadric fit's bend and noise on exact and noisy patches in any
 * pose (2-ring and kNN-row entry points, power-of-two and other point counts) and against a plain
 * computation of the same definition, rs__eig3 on known spectra. */
#include <stdint.h>

#include "core/core.h"
#include "test.h"

/* The 2-ring as rs__weight_ring's contract states it, by linear search: row i, then round robin over
 * the active neighbours from the far end of their rows, without repeats, at most min(cap, 64). */
static size_t ring_reference(uint32_t *out, const uint32_t *nbr, size_t k, size_t i, const uint8_t *active, size_t cap)
{
    size_t m = 0;
    cap = cap < 64 ? cap : 64;
    const uint32_t *row = &nbr[i * k];
    for (size_t u = k; u > 0 && m < cap; u--)   /* u = k: the row itself; then entry u of each row */
        for (size_t t = u == k ? 0 : 1; t < k && m < cap; t++) {
            if (u < k && active && !active[row[t]]) continue;
            uint32_t q = u == k ? row[t] : nbr[(size_t)row[t] * k + u];
            size_t j = 0;
            while (j < m && out[j] != q) j++;
            if (j == m) out[m++] = q;
        }
    return m;
}

/* A hand-made case: 4 points, k = 3; the ring of 0 is its row, then 3's and 1's far entries (2 is
 * inactive), then their middle entries, without the repeats. */
static void test_weight_ring_small(void)
{
    const uint32_t nbr[] = {0, 1, 2,   1, 4, 5,   2, 6, 7,   3, 3, 3,   4, 0, 1,   5, 1, 0,   6, 2, 0,   7, 2, 6};
    const uint8_t active[] = {1, 1, 0, 1, 1, 1, 1, 1};
    uint32_t out[64];
    size_t m = rs__weight_ring(out, nbr, 3, 0, active, 64);
    const uint32_t want[] = {0, 1, 2, 5, 4};   /* 0's row, then 1's far and middle entries */
    ASSERT_EQ(m, 5);
    for (size_t a = 0; a < m; a++) ASSERT_EQ(out[a], want[a]);
    m = rs__weight_ring(out, nbr, 3, 0, NULL, 64);   /* all active: 2's far entry 7 comes after 5 */
    const uint32_t all[] = {0, 1, 2, 5, 7, 4, 6};
    ASSERT_EQ(m, 7);
    for (size_t a = 0; a < m; a++) ASSERT_EQ(out[a], all[a]);
    ASSERT_EQ(rs__weight_ring(out, nbr, 3, 0, NULL, 4), 4);   /* the cap ends it mid-round */
    ASSERT_EQ(out[3], 5);
    ASSERT_EQ(rs__weight_ring(out, nbr, 3, 3, NULL, 64), 1);  /* a row of one point repeated */
    ASSERT_EQ(out[0], 3);
    ASSERT_EQ(rs__weight_ring(out, nbr, 3, 0, NULL, 0), 0);
}

/* Random rows over few points (many repeats, hash collisions), random flags and caps: the same
 * indices in the same order as the reference. k = 300 takes the path for rows longer than the kNN's. */
static void test_weight_ring_reference(void)
{
    unsigned long long s = 7;
    const size_t ks[] = {2, 3, 5, 16, 17, 40, 300};
    for (size_t c = 0; c < sizeof ks / sizeof *ks; c++) {
        size_t k = ks[c], n = 200 + 3 * k;
        uint32_t *nbr = malloc(n * k * sizeof *nbr), got[64], want[64];
        uint8_t *active = malloc(n);
        ASSERT_TRUE(nbr && active);
        for (size_t i = 0; i < n; i++) {
            nbr[i * k] = (uint32_t)i;
            for (size_t e = 1; e < k; e++) {   /* near indices, some far, repeats allowed */
                double u = rs_test_rand(&s);
                size_t q = u < 0.9 ? (i + (size_t)(rs_test_rand(&s) * 40)) % n : (size_t)(rs_test_rand(&s) * (double)n);
                nbr[i * k + e] = (uint32_t)q;
            }
            active[i] = rs_test_rand(&s) < 0.8;
        }
        for (size_t i = 0; i < n; i++) {
            size_t cap = i % 5 == 0 ? 64 : i % 5 == 1 ? 32 : 1 + (size_t)(rs_test_rand(&s) * 70);
            const uint8_t *act = i % 3 ? active : NULL;
            size_t m = rs__weight_ring(got, nbr, k, i, act, cap), mw = ring_reference(want, nbr, k, i, act, cap);
            ASSERT_EQ(m, mw);
            for (size_t a = 0; a < m; a++) ASSERT_EQ(got[a], want[a]);
        }
        free(nbr), free(active);
    }
}

/* m points of z = qa x^2 + qb xy + qc y^2 (+ noise sigma) on a disc of radius 1: pairs (x, y),
 * (-x, -y) at jittered radii, and the origin first if m is odd (a point-symmetric set, so that the
 * PCA normal is the quadric's axis), then x, y, z turned by the rotation rot and moved by t. */
static double *patch(size_t m, double qa, double qb, double qc, double sigma, const double rot[9], const double t[3],
                     unsigned long long *s)
{
    double *xyz = malloc(3 * m * sizeof *xyz);
    size_t first = m % 2, pairs = m / 2;
    for (size_t a = 0; a < m; a++) {
        size_t j = (a - first) / 2;
        double jit = fmod(0.6180339887 * (double)(j + 1), 1.0) - 0.5;   /* the same for both of a pair */
        double rad = a < first ? 0 : sqrt(((double)j + 0.5 + 0.4 * jit) / (double)pairs);
        double ang = 2.399963229728653 * (double)j, sign = (a - first) % 2 ? -1 : 1;   /* the golden angle */
        double x = sign * rad * cos(ang), y = sign * rad * sin(ang);
        double z = qa * x * x + qb * x * y + qc * y * y + sigma * rs_test_gauss(s);
        for (int d = 0; d < 3; d++) xyz[3 * a + d] = t[d] + rot[3 * d] * x + rot[3 * d + 1] * y + rot[3 * d + 2] * z;
    }
    return xyz;
}

/* The bend of z = a x^2 + b xy + c y^2 as weight.c defines it: (0.25 (4a^2 + 2b^2 + 4c^2) +
 * 0.75 * 2 (a + c)^2) / 2, the squared sqrt(0.75 H^2 + 0.25 (k1^2 + k2^2) / 2). */
static double bend2(double a, double b, double c)
{
    return (0.25 * (4 * a * a + 2 * b * b + 4 * c * c) + 0.75 * 2 * (a + c) * (a + c)) / 2;
}

/* A rotation about the unit axis u by angle w, row-major. */
static void rotation(double *rot, const double u[3], double w)
{
    double c = cos(w), s = sin(w), v = 1 - c;
    double r[9] = {c + u[0] * u[0] * v, u[0] * u[1] * v - u[2] * s, u[0] * u[2] * v + u[1] * s,
                   u[1] * u[0] * v + u[2] * s, c + u[1] * u[1] * v, u[1] * u[2] * v - u[0] * s,
                   u[2] * u[0] * v - u[1] * s, u[2] * u[1] * v + u[0] * s, c + u[2] * u[2] * v};
    memcpy(rot, r, sizeof r);
}

/* Exact quadrics in several poses, 32 points (the power-of-two path), 23 and 16: the bend is the
 * analytic one and the residual variance 0, to rounding (c2 is a float); a plane gives 0. */
static void test_weight_quadric_exact(void)
{
    unsigned long long s = 3;
    const double qs[][3] = {{0.3, 0, 0.3}, {0.4, 0, -0.4}, {0.2, 0.1, 0.05}, {0, 0, 0}};
    const size_t ms[] = {32, 23, 16};
    for (size_t c = 0; c < sizeof qs / sizeof *qs; c++)
        for (size_t j = 0; j < sizeof ms / sizeof *ms; j++)
            for (int pose = 0; pose < 3; pose++) {
                double rot[9], t[3] = {100.0 * pose, -7.0, 0.25 * pose}, ax[3] = {0.48, -0.6, 0.64};
                rotation(rot, ax, 0.9 * pose);
                size_t m = ms[j];
                double *xyz = patch(m, qs[c][0], qs[c][1], qs[c][2], 0, rot, t, &s);
                uint32_t set[64];
                for (size_t a = 0; a < m; a++) set[a] = (uint32_t)a;
                float c2, s2;
                rs__weight_c2_set(&c2, &s2, xyz, set, m);
                double want = bend2(qs[c][0], qs[c][1], qs[c][2]);
                ASSERT_NEAR(c2, want, 1e-6 * (1 + want));
                ASSERT_NEAR(s2, 0, 1e-20);
                /* the kNN-row entry point: the same fit; r the distance from the first to the last */
                float c2r, rr, s2r;
                rs__weight_c2(&c2r, &rr, &s2r, xyz, set, m, 1);
                const double *p = &xyz[3 * (m - 1)], *o = xyz;
                ASSERT_NEAR(rr, sqrt((p[0] - o[0]) * (p[0] - o[0]) + (p[1] - o[1]) * (p[1] - o[1]) + (p[2] - o[2]) * (p[2] - o[2])), 1e-5 * rr);
                ASSERT_NEAR(c2r, want, 1e-6 * (1 + want));
                free(xyz);
            }
}

/* Noise: on a plane with noise sigma the residual variance estimates sigma^2, and the discount
 * leaves the bend at or below a tenth of what the noise would otherwise read as; on a sphere-like
 * cap with the same noise the bend stays near the true one. Too few points or all in one place
 * give 0. */
static void test_weight_quadric_noise(void)
{
    unsigned long long s = 5;
    double rot[9], t[3] = {1, 2, 3}, ax[3] = {0, 0.6, 0.8};
    rotation(rot, ax, 0.4);
    double sig = 0.01, sum_s2 = 0, sum_c2 = 0, sum_cap = 0;
    int trials = 200;
    for (int i = 0; i < trials; i++) {
        uint32_t set[32];
        for (size_t a = 0; a < 32; a++) set[a] = (uint32_t)a;
        double *xyz = patch(32, 0, 0, 0, sig, rot, t, &s);
        float c2, s2;
        rs__weight_c2_set(&c2, &s2, xyz, set, 32);
        sum_s2 += s2, sum_c2 += c2;
        free(xyz);
        xyz = patch(32, 0.5, 0, 0.5, sig, rot, t, &s);
        rs__weight_c2_set(&c2, &s2, xyz, set, 32);
        sum_cap += c2;
        free(xyz);
    }
    ASSERT_NEAR(sum_s2 / trials, sig * sig, 0.15 * sig * sig);
    ASSERT_TRUE(sum_c2 / trials <= 0);   /* three times the inflation discounted: negative on average */
    ASSERT_NEAR(sum_cap / trials, bend2(0.5, 0, 0.5), 0.1 * bend2(0.5, 0, 0.5));
    double same[3 * 8];
    uint32_t set[8] = {0, 1, 2, 3, 4, 5, 6, 7};
    for (size_t a = 0; a < 3 * 8; a++) same[a] = 1.5;
    float c2 = 1, s2 = 1;
    rs__weight_c2_set(&c2, &s2, same, set, 8);
    ASSERT_TRUE(c2 == 0 && s2 == 0);
    double *xyz = patch(6, 0.5, 0, 0.5, 0, rot, t, &s);
    c2 = 1, s2 = 1;
    rs__weight_c2_set(&c2, &s2, xyz, set, 6);
    ASSERT_TRUE(c2 == 0 && s2 == 0);
    free(xyz);
}

/* The squared bend and residual variance of the points set[0..m) as weight.c's header defines them,
 * computed plainly: the normal of rs__eig3 of the covariance of the points about their centroid,
 * scaled by r (the largest distance from set[0]), the tangent axes from the coordinate axis least
 * along it; the normal equations of the quadric summed entry by entry and solved by rs__solve_spd;
 * the variances' diagonal by solving for unit vectors. */
static double ref_c2(const double *xyz, const uint32_t *set, size_t m, double *out_s2)
{
    double r = 0, mean[3] = {0, 0, 0}, cov[9] = {0}, w[3], v[9], loc[64][3];
    const double *o = &xyz[3 * (size_t)set[0]];
    for (size_t a = 0; a < m; a++) {
        const double *p = &xyz[3 * (size_t)set[a]];
        r = fmax(r, sqrt((p[0] - o[0]) * (p[0] - o[0]) + (p[1] - o[1]) * (p[1] - o[1]) + (p[2] - o[2]) * (p[2] - o[2])));
        for (int d = 0; d < 3; d++) mean[d] += p[d] / (double)m;
    }
    for (size_t a = 0; a < m; a++)
        for (int d = 0; d < 3; d++) loc[a][d] = (xyz[3 * (size_t)set[a] + d] - mean[d]) / r;
    for (size_t a = 0; a < m; a++)
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++) cov[3 * i + j] += loc[a][i] * loc[a][j];
    rs__eig3(cov, w, v);
    int ax = fabs(v[0]) <= fabs(v[1]) && fabs(v[0]) <= fabs(v[2]) ? 0 : fabs(v[1]) <= fabs(v[2]) ? 1 : 2;
    double tn = 0;
    for (int d = 0; d < 3; d++) v[3 + d] = (d == ax) - v[ax] * v[d], tn += v[3 + d] * v[3 + d];
    for (int d = 0; d < 3; d++) v[3 + d] /= sqrt(tn);
    v[6] = v[1] * v[5] - v[2] * v[4], v[7] = v[2] * v[3] - v[0] * v[5], v[8] = v[0] * v[4] - v[1] * v[3];
    double A[36] = {0}, B[6] = {0}, phi[64][6], z[64], q[6];
    for (size_t a = 0; a < m; a++) {
        double x = 0, y = 0;
        z[a] = 0;
        for (int d = 0; d < 3; d++) z[a] += loc[a][d] * v[d], x += loc[a][d] * v[3 + d], y += loc[a][d] * v[6 + d];
        double f[6] = {x * x, x * y, y * y, x, y, 1};
        memcpy(phi[a], f, sizeof f);
        for (int i = 0; i < 6; i++) {
            B[i] += f[i] * z[a];
            for (int j = 0; j < 6; j++) A[6 * i + j] += f[i] * f[j];
        }
    }
    double T[36], var[3];
    memcpy(T, A, sizeof T);
    *out_s2 = 0;
    if (rs__solve_spd(T, B, q, 6) < 0) return 0;
    for (int c = 0; c < 3; c++) {
        double e[6] = {0}, x[6];
        e[c] = 1;
        memcpy(T, A, sizeof T);
        rs__solve_spd(T, e, x, 6);
        var[c] = x[c];
    }
    double rss = 0;
    for (size_t a = 0; a < m; a++) {
        double fit = 0;
        for (int i = 0; i < 6; i++) fit += q[i] * phi[a][i];
        rss += (z[a] - fit) * (z[a] - fit);
    }
    double s2 = rss / (double)(m - 6);
    *out_s2 = s2 * r * r;
    double h2 = 0.25 * (4 * q[0] * q[0] + 2 * q[1] * q[1] + 4 * q[2] * q[2]) + 0.75 * 2 * (q[0] + q[2]) * (q[0] + q[2]);
    double noise = s2 * (0.25 * (4 * var[0] + 2 * var[1] + 4 * var[2]) + 0.75 * 2 * (var[0] + var[2]));
    return (h2 - 3 * noise) / 2 / (r * r);
}

/* Random one-sided, noisy patches of random quadrics in random poses (no symmetry to hide a wrong
 * term), m from 7 to 64: rs__weight_c2_set gives the plain computation's bend and variance to
 * rounding (they differ in the order of a few sums and in the ridge of the factor). */
static void test_weight_quadric_reference(void)
{
    unsigned long long s = 9;
    const size_t ms[] = {7, 16, 23, 32, 33, 64};
    for (int trial = 0; trial < 300; trial++) {
        size_t m = ms[trial % 6];
        double rot[9], ax[3] = {rs_test_gauss(&s), rs_test_gauss(&s), rs_test_gauss(&s)};
        double n = sqrt(ax[0] * ax[0] + ax[1] * ax[1] + ax[2] * ax[2]), t[3] = {5 * rs_test_gauss(&s), 1, -2};
        for (int d = 0; d < 3; d++) ax[d] /= n;
        rotation(rot, ax, 6 * rs_test_rand(&s));
        double qa = 0.5 * rs_test_gauss(&s), qb = 0.5 * rs_test_gauss(&s), qc = 0.5 * rs_test_gauss(&s);
        double *xyz = malloc(3 * m * sizeof *xyz);
        for (size_t a = 0; a < m; a++) {   /* the half disc x >= -0.2, denser near the centre */
            double x = 1.2 * rs_test_rand(&s) - 0.2, y = (2 * rs_test_rand(&s) - 1) * (1 - 0.5 * x);
            double z = qa * x * x + qb * x * y + qc * y * y + 0.3 * x - 0.1 * y + 0.01 * rs_test_gauss(&s);
            for (int d = 0; d < 3; d++) xyz[3 * a + d] = t[d] + rot[3 * d] * x + rot[3 * d + 1] * y + rot[3 * d + 2] * z;
        }
        uint32_t set[64];
        for (size_t a = 0; a < m; a++) set[a] = (uint32_t)((a * 5 + 3) % m);   /* not in input order */
        float c2, s2;
        double rs2, rc2 = ref_c2(xyz, set, m, &rs2);
        rs__weight_c2_set(&c2, &s2, xyz, set, m);
        ASSERT_NEAR(c2, rc2, 1e-5 * (fabs(rc2) + 1e-3));
        ASSERT_NEAR(s2, rs2, 1e-5 * rs2 + 1e-12);
        free(xyz);
    }
}

/* rs__eig3 on rotated diagonal matrices (distinct, repeated, zero eigenvalues) and a diagonal one:
 * ascending eigenvalues, orthonormal rows, A v = w v. */
static void test_eig3_spectra(void)
{
    const double spectra[][3] = {{1, 2, 3}, {1e-6, 1, 1}, {0, 0, 5}, {2, 2, 2}, {-1, 0.5, 4}};
    for (size_t c = 0; c < sizeof spectra / sizeof *spectra; c++)
        for (int pose = 0; pose < 3; pose++) {
            double rot[9], ax[3] = {0.36, 0.48, 0.8}, a[9] = {0}, w[3], v[9];
            rotation(rot, ax, 0.7 * pose);
            for (int i = 0; i < 3; i++)
                for (int j = 0; j < 3; j++)
                    for (int e = 0; e < 3; e++) a[3 * i + j] += rot[3 * i + e] * spectra[c][e] * rot[3 * j + e];
            rs__eig3(a, w, v);
            for (int i = 0; i < 3; i++) ASSERT_NEAR(w[i], spectra[c][i], 1e-12 * 5);
            for (int i = 0; i < 3; i++) {
                for (int j = 0; j < 3; j++) {
                    double dot = v[3 * i] * v[3 * j] + v[3 * i + 1] * v[3 * j + 1] + v[3 * i + 2] * v[3 * j + 2];
                    ASSERT_NEAR(dot, i == j, 1e-12);
                }
                for (int r = 0; r < 3; r++) {
                    double av = a[3 * r] * v[3 * i] + a[3 * r + 1] * v[3 * i + 1] + a[3 * r + 2] * v[3 * i + 2];
                    ASSERT_NEAR(av, w[i] * v[3 * i + r], 1e-12 * 5);
                }
            }
        }
}

/* rs__eig3_min on rotated diagonal matrices: the unit eigenvector of the smallest eigenvalue (up to
 * sign), from a flat patch's spectrum to a strip's (the two smallest 1% of the largest apart), and -1
 * for a multiple of the identity. (Where the two smallest nearly meet, 1e-6 of the largest apart, any
 * closed form loses the vector to the rounding of the eigenvalue: the trigonometric one before it
 * was 6e-6 off there, as this one is.) */
static void test_eig3_min_spectra(void)
{
    const double spectra[][3] = {{1, 2, 3}, {1e-6, 1, 1}, {0, 0.01, 1}, {0, 1, 1}, {-1, 0.5, 4}, {3, 7, 7}};
    for (size_t c = 0; c < sizeof spectra / sizeof *spectra; c++)
        for (int pose = 0; pose < 3; pose++) {
            double rot[9], ax[3] = {0.36, 0.48, 0.8}, a[9] = {0}, v[3] = {0, 0, 0};
            rotation(rot, ax, 0.7 * pose);
            for (int i = 0; i < 3; i++)
                for (int j = 0; j < 3; j++)
                    for (int e = 0; e < 3; e++) a[3 * i + j] += rot[3 * i + e] * spectra[c][e] * rot[3 * j + e];
            ASSERT_EQ(rs__eig3_min(a, v), 0);
            /* column 0 of rot is the eigenvector of spectra[c][0]: the sine of the angle to it, the
             * cross product's length */
            double e[3] = {rot[0], rot[3], rot[6]};
            double x0 = v[1] * e[2] - v[2] * e[1], x1 = v[2] * e[0] - v[0] * e[2], x2 = v[0] * e[1] - v[1] * e[0];
            ASSERT_NEAR(sqrt(x0 * x0 + x1 * x1 + x2 * x2), 0.0, 1e-12);
            ASSERT_NEAR(v[0] * v[0] + v[1] * v[1] + v[2] * v[2], 1.0, 1e-14);
        }
    double iso[9] = {2, 0, 0, 0, 2, 0, 0, 0, 2}, v[3] = {7, 7, 7};
    ASSERT_EQ(rs__eig3_min(iso, v), -1);
    ASSERT_EQ(v[0], 7.0);
}

int main(int argc, char **argv)
{
    RUN_TEST(test_weight_ring_small);
    RUN_TEST(test_weight_ring_reference);
    RUN_TEST(test_weight_quadric_exact);
    RUN_TEST(test_weight_quadric_noise);
    RUN_TEST(test_weight_quadric_reference);
    RUN_TEST(test_eig3_spectra);
    RUN_TEST(test_eig3_min_spectra);
    return rs_test_finish(argv[0]);
}
