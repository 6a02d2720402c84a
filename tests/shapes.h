/* shapes.h - analytic test clouds (see shapes.c). */
#ifndef RS_TEST_SHAPES_H
#define RS_TEST_SHAPES_H
#include <stddef.h>

#include "test.h"

double *shape_alloc(size_t n);
void shape_sphere(double *xyz, size_t n, double r, const double c[3], unsigned long long seed);
void shape_plane(double *xyz, size_t n, double side, unsigned long long seed);
void shape_cylinder(double *xyz, size_t n, double r, double height, unsigned long long seed);
void shape_bump(double *xyz, size_t n, double side, double R, double b, unsigned long long seed);

void shape_wavy(double *xyz, size_t n, double side, double amp, double wavelength, unsigned long long seed);
double shape_wavy_area(double side, double amp, double wavelength, double a, double b);
#endif
