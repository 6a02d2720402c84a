/* resplat-render.c - draws points or elliptical splats into a PNG (libpng), for the paper's figures.
 *
 * Orthographic view from an azimuth/elevation around an up axis; each splat is ray-cast as an ellipse
 * in its tangent plane (axes scalar_major_* / axis_major / axis_minor of resplat's splat PLY), each
 * point as a disc (oriented if it has a normal), z-buffered, Lambert-shaded, supersampled. Colours:
 * plain, by cluster size (scalar_count, Fig. 2) or by per-point error from resplat-eval (Fig. 6). */
#include <errno.h>
#include <math.h>
#include <png.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "resplat_tools.h"

#define PI 3.14159265358979323846
#define CHUNK 262144
#define MAX_SIDE 8192

typedef struct scene {
    size_t n;
    double *xyz;             /* 3n */
    float *nrm;              /* 3n or NULL */
    float *major;            /* 3n or NULL: splats only */
    float *axes;             /* 2n (major, minor semi-axes) or NULL */
    float *count;            /* n or NULL: points per splat */
    float *value;            /* n or NULL: per-point error to colour by */
} scene;

typedef enum colour_mode { COLOUR_PLAIN, COLOUR_COUNT, COLOUR_ERROR } colour_mode;

typedef struct opts {
    const char *in, *out, *error_path;
    double az, el, radius, error_max;
    int width, height, ss, up;   /* up: 1 = y, 2 = z */
    colour_mode colour;
} opts;

typedef struct view {
    double c[3], right[3], up[3], eye[3], light[3];
    double scale;            /* pixels per model unit */
    int w, h;
} view;

static void usage(FILE *f)
{
    fprintf(f,
            "usage: resplat-render [options] IN -o OUT.png\n"
            "  IN              splat PLY from resplat (ellipses), or any point cloud (discs)\n"
            "  --view AZ,EL    azimuth and elevation of the camera in degrees (30,20)\n"
            "  --up y|z        the model's up axis (y)\n"
            "  --size WxH      image size in pixels (800x800)\n"
            "  --color MODE    plain | count (cluster size, splats) | error (needs --error) (plain)\n"
            "  --error FILE    per-point values (resplat-eval --per-point), one a line, IN's order\n"
            "  --error-max V   value mapped to red (default: 99th percentile of the values)\n"
            "  --radius R      disc radius of plain points, model units (default from the spacing)\n"
            "  --ss N          supersampling per axis, 1-4 (2)\n"
            "  -h              this help\n");
}

/* ---- input: splats (rs_splats_load) or any point cloud --------------------------------------- */
/* Load a splat PLY into s's arrays; 1 = loaded, 0 = not a splat PLY, -1 = error (message printed). */
static int load_splats(rs_ctx *ctx, const char *path, scene *s)
{
    rs_splat *sp = NULL;
    size_t n = 0;
    int k = rs_splats_load(ctx, path, &sp, &n);
    if (k < 0) fprintf(stderr, "resplat-render: %s\n", rs_ctx_last_error(ctx));   /* names the file and the place */
    if (k != 0) return k < 0 ? -1 : 0;
    s->n = n;
    s->xyz = malloc(3 * n * sizeof *s->xyz);
    s->nrm = malloc(3 * n * sizeof *s->nrm);
    s->major = malloc(3 * n * sizeof *s->major);
    s->axes = malloc(2 * n * sizeof *s->axes);
    s->count = malloc(n * sizeof *s->count);
    int ok = s->xyz && s->nrm && s->major && s->axes && s->count;
    for (size_t i = 0; ok && i < n; i++) {
        memcpy(s->xyz + 3 * i, sp[i].center, sizeof sp[i].center);
        memcpy(s->nrm + 3 * i, sp[i].normal, sizeof sp[i].normal);
        memcpy(s->major + 3 * i, sp[i].major, sizeof sp[i].major);
        s->axes[2 * i] = sp[i].axis_major;
        s->axes[2 * i + 1] = sp[i].axis_minor;
        s->count[i] = (float)sp[i].point_count;
    }
    rs_splats_free(sp);
    if (!ok) fprintf(stderr, "resplat-render: %s: out of memory\n", path);
    return ok ? 1 : -1;
}

/* Load any point cloud through rs_reader. 0 or -1. */
static int load_points(rs_ctx *ctx, const char *path, scene *s)
{
    rs_reader *r = NULL;
    if (rs_reader_open(ctx, &r, path) < 0) {
        fprintf(stderr, "resplat-render: %s\n", rs_ctx_last_error(ctx));
        return -1;
    }
    size_t cap = 0, got = 0;
    int rc = 0;
    do {
        if (cap - s->n < CHUNK) {
            cap = cap ? 2 * cap : CHUNK;
            double *x = realloc(s->xyz, 3 * cap * sizeof *x);
            if (x) s->xyz = x;
            float *m = realloc(s->nrm, 3 * cap * sizeof *m);
            if (m) s->nrm = m;
            if (!x || !m) rc = RS_ENOMEM;
        }
        if (rc == 0 && (rc = rs_reader_read(r, s->xyz + 3 * s->n, s->nrm + 3 * s->n, CHUNK, &got)) == 0) s->n += got;
    } while (rc == 0 && got > 0);
    if (rc == RS_ENOMEM) fprintf(stderr, "resplat-render: %s: out of memory\n", path);
    else if (rc < 0) fprintf(stderr, "resplat-render: %s\n", rs_ctx_last_error(ctx));   /* names the file */
    if (!rs_reader_has_normals(r)) {
        free(s->nrm);
        s->nrm = NULL;
    }
    rs_reader_free(r);
    return rc < 0 ? -1 : 0;
}

/* Per-point values, one a line, exactly s->n of them. 0 or -1. */
static int load_values(const char *path, scene *s)
{
    FILE *f = fopen(path, "r");
    if (!f) {
        fprintf(stderr, "resplat-render: %s: %s\n", path, strerror(errno));
        return -1;
    }
    s->value = malloc((s->n ? s->n : 1) * sizeof *s->value);
    size_t i = 0;
    double v;
    while (s->value && i < s->n && fscanf(f, "%lf", &v) == 1) s->value[i++] = (float)v;
    int extra = fscanf(f, "%lf", &v) == 1;
    fclose(f);
    if (!s->value || i != s->n || extra) {
        fprintf(stderr, "resplat-render: %s: expected %zu values, one per point of the input\n", path, s->n);
        return -1;
    }
    return 0;
}

/* ---- camera, colours ---------------------------------------------------------------------------- */
static double dot3(const double a[3], const double b[3])
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

static void cross3(const double a[3], const double b[3], double out[3])
{
    out[0] = a[1] * b[2] - a[2] * b[1];
    out[1] = a[2] * b[0] - a[0] * b[2];
    out[2] = a[0] * b[1] - a[1] * b[0];
}

static void normalize3(double v[3])
{
    double l = sqrt(dot3(v, v));
    if (l > 0) v[0] /= l, v[1] /= l, v[2] /= l;
}

/* Camera frame from azimuth/elevation around the up axis, scaled to fit the scene with a margin. */
static view make_view(const scene *s, const opts *o)
{
    view v;
    memset(&v, 0, sizeof v);
    double U[3] = {0, o->up == 1, o->up == 2}, F0[3] = {0, o->up == 2 ? -1 : 0, o->up == 1}, R0[3];
    cross3(U, F0, R0);
    double az = o->az * PI / 180, el = o->el * PI / 180;
    for (int c = 0; c < 3; c++) v.eye[c] = cos(el) * (sin(az) * R0[c] + cos(az) * F0[c]) + sin(el) * U[c];
    cross3(U, v.eye, v.right);
    if (dot3(v.right, v.right) < 1e-12) v.right[0] = 1;   /* looking straight down the up axis */
    normalize3(v.right);
    cross3(v.eye, v.right, v.up);
    for (int c = 0; c < 3; c++) v.light[c] = v.eye[c] + 0.4 * v.up[c] - 0.3 * v.right[c];
    normalize3(v.light);
    double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (size_t i = 0; i < s->n; i++)
        for (int c = 0; c < 3; c++) lo[c] = fmin(lo[c], s->xyz[3 * i + c]), hi[c] = fmax(hi[c], s->xyz[3 * i + c]);
    for (int c = 0; c < 3; c++) v.c[c] = 0.5 * (lo[c] + hi[c]);
    double ext_x = 0, ext_y = 0;
    for (size_t i = 0; i < s->n; i++) {
        double d[3] = {s->xyz[3 * i] - v.c[0], s->xyz[3 * i + 1] - v.c[1], s->xyz[3 * i + 2] - v.c[2]};
        ext_x = fmax(ext_x, fabs(dot3(d, v.right)));
        ext_y = fmax(ext_y, fabs(dot3(d, v.up)));
    }
    v.w = o->width * o->ss;
    v.h = o->height * o->ss;
    v.scale = 0.92 * fmin(v.w / (2 * fmax(ext_x, 1e-30)), v.h / (2 * fmax(ext_y, 1e-30)));
    return v;
}

/* Colour ramp through the stops of a palette at t in [0, 1]. */
static void ramp(const unsigned char (*stops)[3], int nstops, double t, double out[3])
{
    t = fmin(fmax(t, 0), 1) * (nstops - 1);
    int k = (int)t < nstops - 1 ? (int)t : nstops - 2;
    double f = t - k;
    for (int c = 0; c < 3; c++) out[c] = ((1 - f) * stops[k][c] + f * stops[k + 1][c]) / 255.0;
}

/* Base colour of element i (before shading). */
static void base_colour(const scene *s, const opts *o, size_t i, double cmin, double cmax, double out[3])
{
    /* Fig. 2: pink = small clusters ... blue = large; Fig. 6: blue = small error ... red = large. */
    static const unsigned char size_stops[][3] = {{255, 105, 180}, {255, 170, 60}, {120, 200, 80}, {60, 180, 220}, {40, 60, 200}};
    static const unsigned char err_stops[][3] = {{30, 60, 200}, {40, 190, 230}, {90, 200, 90}, {250, 220, 50}, {220, 40, 30}};
    if (o->colour == COLOUR_COUNT && s->count) {
        double t = cmax > cmin ? (log(fmax(s->count[i], 1)) - cmin) / (cmax - cmin) : 0;
        ramp(size_stops, 5, t, out);
    } else if (o->colour == COLOUR_ERROR && s->value) {
        ramp(err_stops, 5, o->error_max > 0 ? s->value[i] / o->error_max : 0, out);
    } else {
        out[0] = 0.85, out[1] = 0.82, out[2] = 0.76;
    }
}

/* ---- rasterisation ------------------------------------------------------------------------------ */
typedef struct canvas {
    float *rgb, *depth;      /* w*h*3, w*h */
    int w, h;
} canvas;

/* Ray-cast one ellipse (centre p, unit normal n, unit axes u, v, semi-axes a >= b) into cv, shaded by
 * shade if it is >= 0, else by Lambert's law on n. */
static void draw_ellipse(canvas *cv, const view *vw, const double p[3], const double n[3], const double u[3],
                         const double vv[3], double a, double b, const double col[3], double shade)
{
    double d[3] = {p[0] - vw->c[0], p[1] - vw->c[1], p[2] - vw->c[2]};
    double sx = dot3(d, vw->right) * vw->scale + vw->w / 2.0, sy = vw->h / 2.0 - dot3(d, vw->up) * vw->scale;
    double ne = dot3(n, vw->eye), rpx = a * vw->scale + 0.5;
    if (fabs(ne) < 1e-3) return;   /* edge-on: covers no pixel area */
    if (shade < 0) shade = 0.25 + 0.75 * fabs(dot3(n, vw->light));
    int x0 = (int)floor(sx - rpx), x1 = (int)ceil(sx + rpx), y0 = (int)floor(sy - rpx), y1 = (int)ceil(sy + rpx);
    for (int y = y0 < 0 ? 0 : y0; y <= y1 && y < cv->h; y++) {
        for (int x = x0 < 0 ? 0 : x0; x <= x1 && x < cv->w; x++) {
            double X = (x + 0.5 - vw->w / 2.0) / vw->scale, Y = (vw->h / 2.0 - y - 0.5) / vw->scale, q[3];
            for (int c = 0; c < 3; c++) q[c] = X * vw->right[c] + Y * vw->up[c] - d[c];   /* ray base - p */
            double t = -dot3(n, q) / ne, r[3] = {q[0] + t * vw->eye[0], q[1] + t * vw->eye[1], q[2] + t * vw->eye[2]};
            double du = dot3(r, u) / a, dv = dot3(r, vv) / b;
            size_t k = (size_t)y * (size_t)cv->w + (size_t)x;
            float depth = (float)(t + dot3(d, vw->eye));
            if (du * du + dv * dv > 1 || depth <= cv->depth[k]) continue;
            cv->depth[k] = depth;
            for (int c = 0; c < 3; c++) cv->rgb[3 * k + c] = (float)(shade * col[c]);
        }
    }
}

/* Frame of element i: normal, axes and semi-axes (a disc of radius r for a plain point). */
static void element_frame(const scene *s, const view *vw, size_t i, double r, double n[3], double u[3], double v[3],
                          double *a, double *b)
{
    for (int c = 0; c < 3; c++) n[c] = s->nrm ? s->nrm[3 * i + c] : vw->eye[c];
    if (dot3(n, n) < 1e-12) memcpy(n, vw->eye, sizeof vw->eye);
    normalize3(n);
    *a = *b = r;
    if (s->major) {
        for (int c = 0; c < 3; c++) u[c] = s->major[3 * i + c];
        *a = fmax(s->axes[2 * i], 1e-12);
        *b = fmax(s->axes[2 * i + 1], 1e-12);
    } else {
        double t[3] = {fabs(n[0]) < 0.9, fabs(n[0]) >= 0.9, 0};
        cross3(n, t, u);
    }
    normalize3(u);
    cross3(n, u, v);
    if (*b > *a) *b = *a;
}

/* Draw every element; returns the canvas (rgb white where empty). */
static int render(const scene *s, const opts *o, const view *vw, canvas *cv)
{
    cv->w = vw->w, cv->h = vw->h;
    size_t px = (size_t)cv->w * (size_t)cv->h;
    cv->rgb = malloc(3 * px * sizeof *cv->rgb);
    cv->depth = malloc(px * sizeof *cv->depth);
    if (!cv->rgb || !cv->depth) return -1;
    for (size_t k = 0; k < 3 * px; k++) cv->rgb[k] = 1.0f;
    for (size_t k = 0; k < px; k++) cv->depth[k] = -INFINITY;
    double cmin = INFINITY, cmax = -INFINITY;
    for (size_t i = 0; s->count && i < s->n; i++) {
        cmin = fmin(cmin, log(fmax(s->count[i], 1)));
        cmax = fmax(cmax, log(fmax(s->count[i], 1)));
    }
    double r = o->radius > 0 ? o->radius : 0;
    if (r <= 0) r = 1.8 * (vw->w / vw->scale) / (2 * sqrt((double)s->n) + 1);   /* ~ spacing of n points on the view */
    r = fmax(r, 0.7 / vw->scale);
    /* Points without normals face the camera: shade them by depth instead (near = bright). */
    double dmin = INFINITY, dmax = -INFINITY;
    for (size_t i = 0; !s->nrm && i < s->n; i++) {
        double d[3] = {s->xyz[3 * i] - vw->c[0], s->xyz[3 * i + 1] - vw->c[1], s->xyz[3 * i + 2] - vw->c[2]};
        dmin = fmin(dmin, dot3(d, vw->eye));
        dmax = fmax(dmax, dot3(d, vw->eye));
    }
    for (size_t i = 0; i < s->n; i++) {
        double n[3], u[3], v[3], a, b, col[3], shade = -1;
        element_frame(s, vw, i, r, n, u, v, &a, &b);
        base_colour(s, o, i, cmin, cmax, col);
        if (!s->nrm) {
            const double *p = s->xyz + 3 * i;
            double d[3] = {p[0] - vw->c[0], p[1] - vw->c[1], p[2] - vw->c[2]};
            shade = 0.35 + 0.65 * (dmax > dmin ? (dot3(d, vw->eye) - dmin) / (dmax - dmin) : 1);
        }
        draw_ellipse(cv, vw, s->xyz + 3 * i, n, u, v, a, b, col, shade);
    }
    return 0;
}

/* Box-filter the supersampled canvas into 8-bit rows and write the PNG. 0 or -1. */
static int write_png(const char *path, const canvas *cv, int ss)
{
    int w = cv->w / ss, h = cv->h / ss;
    FILE *f = fopen(path, "wb");
    if (!f) {
        fprintf(stderr, "resplat-render: %s: %s\n", path, strerror(errno));
        return -1;
    }
    png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, NULL, NULL, NULL);
    png_infop info = png ? png_create_info_struct(png) : NULL;
    unsigned char *row = malloc(3 * (size_t)w);
    if (!png || !info || !row || setjmp(png_jmpbuf(png))) {
        png_destroy_write_struct(&png, &info);
        free(row);
        fclose(f);
        fprintf(stderr, "resplat-render: %s: PNG encoding failed\n", path);
        return -1;
    }
    png_init_io(png, f);
    png_set_IHDR(png, info, (png_uint_32)w, (png_uint_32)h, 8, PNG_COLOR_TYPE_RGB, PNG_INTERLACE_NONE,
                 PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
    png_write_info(png, info);
    for (int y = 0; y < h; y++) {
        for (int x = 0; x < w; x++)
            for (int c = 0; c < 3; c++) {
                double acc = 0;
                for (int j = 0; j < ss; j++)
                    for (int i = 0; i < ss; i++) acc += cv->rgb[3 * ((size_t)(y * ss + j) * (size_t)cv->w + (size_t)(x * ss + i)) + c];
                row[3 * x + c] = (unsigned char)lround(fmin(fmax(acc / (ss * ss), 0), 1) * 255);
            }
        png_write_row(png, row);
    }
    png_write_end(png, NULL);
    png_destroy_write_struct(&png, &info);
    free(row);
    return fclose(f) == 0 ? 0 : -1;
}

/* ---- command line -------------------------------------------------------------------------------- */
static void bad_value(const char *flag)
{
    fprintf(stderr, "resplat-render: bad value for %s (try -h)\n", flag);
    exit(1);
}

/* v as a plain decimal number (strtod alone, like atof, also takes hex, "inf", "nan" and trailing
 * garbage); exits naming flag if it is not one. */
static double decimal_value(const char *flag, const char *v)
{
    char *end;
    double d = strtod(v, &end);
    if (end == v || *end || v[strspn(v, "0123456789.eE+-")] != '\0' || !isfinite(d)) bad_value(flag);
    return d;
}

/* Parse argv into o; exits on bad usage or -h. */
static void parse_args(int argc, char **argv, opts *o)
{
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (a[0] != '-' || a[1] == '\0') {
            if (o->in) bad_value("IN (one input only)");
            o->in = a;
            continue;
        }
        if (!strcmp(a, "-h") || !strcmp(a, "--help")) usage(stdout), exit(0);
        if (!v) bad_value(a);
        i++;
        if (!strcmp(a, "-o")) o->out = v;
        else if (!strcmp(a, "--view")) {
            if (sscanf(v, "%lf,%lf", &o->az, &o->el) != 2 || fabs(o->el) > 90) bad_value(a);
        } else if (!strcmp(a, "--up")) {
            if (strcmp(v, "y") && strcmp(v, "z")) bad_value(a);
            o->up = v[0] == 'y' ? 1 : 2;
        } else if (!strcmp(a, "--size")) {
            if (sscanf(v, "%dx%d", &o->width, &o->height) != 2 || o->width < 8 || o->height < 8 ||
                o->width > MAX_SIDE || o->height > MAX_SIDE)
                bad_value(a);
        } else if (!strcmp(a, "--color") || !strcmp(a, "--colour")) {
            if (!strcmp(v, "plain")) o->colour = COLOUR_PLAIN;
            else if (!strcmp(v, "count")) o->colour = COLOUR_COUNT;
            else if (!strcmp(v, "error")) o->colour = COLOUR_ERROR;
            else bad_value(a);
        } else if (!strcmp(a, "--error")) o->error_path = v;
        else if (!strcmp(a, "--error-max")) {
            if ((o->error_max = decimal_value(a, v)) <= 0) bad_value(a);
        } else if (!strcmp(a, "--radius")) {
            if ((o->radius = decimal_value(a, v)) <= 0) bad_value(a);
        } else if (!strcmp(a, "--ss")) {
            double ss = decimal_value(a, v);
            if (ss != floor(ss) || ss < 1 || ss > 4) bad_value(a);
            o->ss = (int)ss;
        } else bad_value(a);
    }
    if (!o->in || !o->out || (o->colour == COLOUR_ERROR && !o->error_path)) {
        usage(stderr);
        exit(1);
    }
}

static int cmp_float(const void *a, const void *b)
{
    float x = *(const float *)a, y = *(const float *)b;
    return x < y ? -1 : x > y;
}

/* 99th percentile of the values (the default red end of the error ramp). */
static double percentile99(const scene *s)
{
    float *t = malloc((s->n ? s->n : 1) * sizeof *t);
    if (!t) return 0;
    memcpy(t, s->value, s->n * sizeof *t);
    qsort(t, s->n, sizeof *t, cmp_float);
    double v = s->n ? t[(size_t)(0.99 * (double)(s->n - 1))] : 0;
    free(t);
    return v;
}

int main(int argc, char **argv)
{
    opts o = {NULL, NULL, NULL, 30, 20, 0, 0, 800, 800, 2, 1, COLOUR_PLAIN};
    parse_args(argc, argv, &o);
    scene s;
    memset(&s, 0, sizeof s);
    rs_ctx *ctx = NULL;
    int rc = rs_ctx_create(&ctx) < 0 ? -1 : load_splats(ctx, o.in, &s);
    if (!ctx) fprintf(stderr, "resplat-render: out of memory\n");
    if (rc == 0) rc = load_points(ctx, o.in, &s);
    rs_ctx_free(ctx);
    if (rc >= 0 && s.n == 0) {
        fprintf(stderr, "resplat-render: %s: no points\n", o.in);
        rc = -1;
    }
    if (rc >= 0 && o.colour == COLOUR_COUNT && !s.count) {
        fprintf(stderr, "resplat-render: %s: --color count needs a splat PLY (scalar_count)\n", o.in);
        rc = -1;
    }
    if (rc >= 0 && o.error_path) rc = load_values(o.error_path, &s);
    if (rc >= 0 && o.colour == COLOUR_ERROR && o.error_max <= 0) o.error_max = percentile99(&s);
    canvas cv = {NULL, NULL, 0, 0};
    if (rc >= 0) {
        view vw = make_view(&s, &o);
        rc = render(&s, &o, &vw, &cv);
        if (rc < 0) fprintf(stderr, "resplat-render: out of memory\n");
    }
    if (rc >= 0) rc = write_png(o.out, &cv, o.ss);
    if (rc >= 0 && o.colour == COLOUR_ERROR) fprintf(stderr, "resplat-render: error ramp 0 (blue) .. %.4g (red)\n", o.error_max);
    free(cv.rgb);
    free(cv.depth);
    free(s.xyz);
    free(s.nrm);
    free(s.major);
    free(s.axes);
    free(s.count);
    free(s.value);
    return rc < 0;
}
