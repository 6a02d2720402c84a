/* shapes.c - analytic test clouds built in memory (sphere, plane, cylinder, bump), seeded. */
#include "shapes.h"

#include <stdlib.h>

double *shape_alloc(size_t n) { return malloc(n * 3 * sizeof(double)); }

/* Uniform on the sphere of radius r centred at c. */
void shape_sphere(double *xyz, size_t n, double r, const double c[3], unsigned long long seed)
{
    unsigned long long s = seed;
    for (size_t i = 0; i < n; i++) {
        double x, y, z, l;
        do {
            x = rs_test_gauss(&s), y = rs_test_gauss(&s), z = rs_test_gauss(&s);
            l = sqrt(x * x + y * y + z * z);
        } while (l < 1e-9);
        xyz[3 * i] = c[0] + r * x / l;
        xyz[3 * i + 1] = c[1] + r * y / l;
        xyz[3 * i + 2] = c[2] + r * z / l;
    }
}

/* Uniform on the square [0, side]^2 in z = 0, or on a jittered grid if jitter < 1 (0 = exact grid). */
void shape_plane(double *xyz, size_t n, double side, unsigned long long seed)
{
    unsigned long long s = seed;
    for (size_t i = 0; i < n; i++) {
        xyz[3 * i] = side * rs_test_rand(&s);
        xyz[3 * i + 1] = side * rs_test_rand(&s);
        xyz[3 * i + 2] = 0;
    }
}

/* Uniform on the open cylinder x^2 + y^2 = r^2, 0 <= z <= height. */
void shape_cylinder(double *xyz, size_t n, double r, double height, unsigned long long seed)
{
    unsigned long long s = seed;
    for (size_t i = 0; i < n; i++) {
        double a = 6.283185307179586 * rs_test_rand(&s);
        xyz[3 * i] = r * cos(a);
        xyz[3 * i + 1] = r * sin(a);
        xyz[3 * i + 2] = height * rs_test_rand(&s);
    }
}

/* The square [-side/2, side/2]^2 with a spherical cap of sphere radius R and base radius b in the middle:
 * z = sqrt(R^2 - r^2) - sqrt(R^2 - b^2) for r < b. Points uniform in (x, y), so the cap is slightly
 * denser per unit area (by its area factor R / sqrt(R^2 - r^2)), which tests account for. */
void shape_bump(double *xyz, size_t n, double side, double R, double b, unsigned long long seed)
{
    unsigned long long s = seed;
    double base = sqrt(R * R - b * b);
    for (size_t i = 0; i < n; i++) {
        double x = side * (rs_test_rand(&s) - 0.5), y = side * (rs_test_rand(&s) - 0.5);
        double r2 = x * x + y * y;
        xyz[3 * i] = x;
        xyz[3 * i + 1] = y;
        xyz[3 * i + 2] = r2 < b * b ? sqrt(R * R - r2) - base : 0;
    }
}

/* Flat for x < x0 = side/2, then waves z = amp sin(2 pi (x - x0) / wavelength) (continuous at x0);
 * uniform in (x, y) on [0, side]^2. */
void shape_wavy(double *xyz, size_t n, double side, double amp, double wavelength, unsigned long long seed)
{
    unsigned long long s = seed;
    double x0 = side / 2;
    for (size_t i = 0; i < n; i++) {
        double x = side * rs_test_rand(&s), y = side * rs_test_rand(&s);
        xyz[3 * i] = x;
        xyz[3 * i + 1] = y;
        xyz[3 * i + 2] = x > x0 ? amp * sin(6.283185307179586 * (x - x0) / wavelength) : 0;
    }
}

/* Surface area of the wavy part over x in [a, b] (all y in [0, side]), by the midpoint rule. */
double shape_wavy_area(double side, double amp, double wavelength, double a, double b)
{
    double x0 = side / 2, sum = 0, k = 6.283185307179586 / wavelength;
    int steps = 100000;
    for (int i = 0; i < steps; i++) {
        double x = a + (b - a) * (i + 0.5) / steps;
        double slope = x > x0 ? amp * k * cos(k * (x - x0)) : 0;
        sum += sqrt(1 + slope * slope);
    }
    return sum * (b - a) / steps * side;
}
