/* linalg.c - the small dense linear algebra the stages need: symmetric 3x3 eigen-decomposition
 * (cyclic Jacobi, accurate for the nearly degenerate covariances of flat patches), the eigenvector of
 * the smallest eigenvalue in closed form, and Cholesky solves
 * of the small normal equations of least-squares fits. */
#include <math.h>
#include <string.h>

#include "core/core.h"

/* One Jacobi rotation zeroing a[p][q] of the symmetric matrix a, accumulated into v (columns). */
static inline void jacobi_rotate(double a[3][3], double v[3][3], int p, int q)
{
    if (a[p][q] == 0.0) return;
    double theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
    double t = (theta >= 0 ? 1.0 : -1.0) / (fabs(theta) + sqrt(theta * theta + 1.0));
    double c = 1.0 / sqrt(t * t + 1.0), s = t * c;
    for (int k = 0; k < 3; k++) {
        double akp = a[k][p], akq = a[k][q];
        a[k][p] = c * akp - s * akq;
        a[k][q] = s * akp + c * akq;
    }
    for (int k = 0; k < 3; k++) {
        double apk = a[p][k], aqk = a[q][k];
        a[p][k] = c * apk - s * aqk;
        a[q][k] = s * apk + c * aqk;
    }
    for (int k = 0; k < 3; k++) {
        double vkp = v[k][p], vkq = v[k][q];
        v[k][p] = c * vkp - s * vkq;
        v[k][q] = s * vkp + c * vkq;
    }
}

void rs__eig3(const double m[9], double w[3], double vout[9])
{
    double a[3][3], v[3][3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
    memcpy(a, m, sizeof a);
    for (int sweep = 0; sweep < 32; sweep++) {
        double off = fabs(a[0][1]) + fabs(a[0][2]) + fabs(a[1][2]);
        double diag = fabs(a[0][0]) + fabs(a[1][1]) + fabs(a[2][2]);
        if (off <= 1e-300 || off <= diag * 1e-17) break;
        jacobi_rotate(a, v, 0, 1);
        jacobi_rotate(a, v, 0, 2);
        jacobi_rotate(a, v, 1, 2);
    }
    int order[3] = {0, 1, 2};
    for (int i = 0; i < 3; i++)
        for (int j = i + 1; j < 3; j++)
            if (a[order[j]][order[j]] < a[order[i]][order[i]]) {
                int t = order[i];
                order[i] = order[j];
                order[j] = t;
            }
    for (int i = 0; i < 3; i++) {
        w[i] = a[order[i]][order[i]];
        for (int k = 0; k < 3; k++) vout[i * 3 + k] = v[k][order[i]];
    }
}

int rs__solve_spd(double *a, double *b, double *x, int n)
{
    if (rs__chol_factor(a, n) < 0) return -1;
    rs__chol_solve(a, b, x, n);
    return 0;
}

/* Cross product a x b. */
static RS__INLINE_ALWAYS void cross3(const double *a, const double *b, double *out)
{
    out[0] = a[1] * b[2] - a[2] * b[1];
    out[1] = a[2] * b[0] - a[0] * b[2];
    out[2] = a[0] * b[1] - a[1] * b[0];
}

/* The smallest root of t^3 - 3t - 2r (r in [-1, 1]), 2 cos(acos(r) / 3 + 2 pi / 3) in [-2, -1]: the
 * smallest eigenvalue of (A - qI) / p, without acos and cos. With t = -1 - u y, u = sqrt(1 - r), the
 * cubic becomes y^2 (3 + u y) = 2, whose root y runs smoothly from sqrt(2/3) (u = 0, the double
 * root of two equal smallest eigenvalues) to 1 / sqrt(2) (u = sqrt(2), r = -1): in y the root is
 * simple and as well conditioned at every u, where Newton's method in t slows down to halving steps
 * as the two smallest eigenvalues meet (strip- and line-like neighbourhoods). The straight line
 * through the two ends starts within 1e-2 of the root, and Newton's method (quadratic here) has
 * converged after 3 steps, which are taken with no test. Against a long double reference over r in
 * [-1, 1] (2e7 values): at most 4.3e-16 off with 3 steps, 4.1e-16 with 4 (they differ by at most
 * 2 ulps, and every output of bench/compare.sh is the same), where 2 cos(acos(r) / 3 + 2 pi / 3) in
 * double was 8.6e-16 off. */
static RS__INLINE_ALWAYS double smallest_root(double r)
{
    double u = sqrt(1 - r);
    double y = 0.81649658092772603 - 0.077350269189625764 * u;   /* sqrt(2/3) - (sqrt(2/3) - sqrt(1/2)) u / sqrt(2) */
    for (int it = 0; it < 3; it++) {
        double uy = u * y;
        y -= (y * y * (3 + uy) - 2) / (y * (6 + 3 * uy));
    }
    return -1 - u * y;
}

RS__CLONES_AVX int rs__eig3_min(const double a[9], double vec[3])
{
    double p1 = a[1] * a[1] + a[2] * a[2] + a[5] * a[5];
    double q = (a[0] + a[4] + a[8]) / 3.0;
    double d0 = a[0] - q, d1 = a[4] - q, d2 = a[8] - q;
    double p = sqrt((d0 * d0 + d1 * d1 + d2 * d2 + 2.0 * p1) / 6.0);
    if (!(p > 0)) return -1;
    /* det((A - qI) / p) / 2 = cos(3 phi) */
    double ip = 1.0 / p;   /* one division, not six */
    double b00 = d0 * ip, b11 = d1 * ip, b22 = d2 * ip, b01 = a[1] * ip, b02 = a[2] * ip, b12 = a[5] * ip;
    double r = 0.5 * (b00 * (b11 * b22 - b12 * b12) - b01 * (b01 * b22 - b12 * b02) + b02 * (b01 * b12 - b11 * b02));
    r = r < -1 ? -1 : (r > 1 ? 1 : r);
    double lmin = q + p * smallest_root(r);
    double r0[3] = {a[0] - lmin, a[1], a[2]}, r1[3] = {a[1], a[4] - lmin, a[5]}, r2[3] = {a[2], a[5], a[8] - lmin};
    double c[3][3];
    cross3(r0, r1, c[0]);
    cross3(r0, r2, c[1]);
    cross3(r1, r2, c[2]);
    int best = 0;
    double bn = 0;
    for (int i = 0; i < 3; i++) {
        double n = c[i][0] * c[i][0] + c[i][1] * c[i][1] + c[i][2] * c[i][2];
        if (n > bn) bn = n, best = i;
    }
    if (!(bn > 0)) return -1;
    bn = 1.0 / sqrt(bn);
    for (int d = 0; d < 3; d++) vec[d] = c[best][d] * bn;
    return 0;
}
