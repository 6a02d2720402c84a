/* resplat-gen.c - streaming generator of test point clouds for resplat.
 *
 * Analytic surfaces sampled exactly uniformly by area, composite scenes of strongly varying density,
 * LiDAR-like scan lines over hills, and area-weighted sampling of triangle meshes (rs_mesh_load).
 * Points are made in batches and written through rs_writer, so any count runs in constant memory;
 * the output is a pure function of shape, count, seed and noise (own xoshiro256** generator). */
#include <errno.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "resplat_tools.h"

#define BATCH 65536          /* points per rs_writer_points call */
#define MAX_PARTS 16
#define MAX_COUNT 1000000000000ULL
#define PI 3.14159265358979323846

/* ---- random numbers: xoshiro256** seeded through splitmix64 ------------------------------------ */
typedef struct rng {
    uint64_t s[4];
    double spare;            /* second deviate of the last polar-method pair */
    int has_spare;
} rng;

/* One splitmix64 step: spreads a seed over the xoshiro state. */
static uint64_t splitmix64(uint64_t *x)
{
    uint64_t z = (*x += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
}

/* Seed r deterministically from seed. */
static void rng_seed(rng *r, uint64_t seed)
{
    for (int i = 0; i < 4; i++) r->s[i] = splitmix64(&seed);
    r->has_spare = 0;
    r->spare = 0.0;
}

/* Rotate x left by k bits (0 < k < 64). */
static uint64_t rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }

/* Next 64 random bits (xoshiro256**). */
static uint64_t rng_next(rng *r)
{
    uint64_t *s = r->s;
    uint64_t out = rotl(s[1] * 5, 7) * 9, t = s[1] << 17;
    s[2] ^= s[0];
    s[3] ^= s[1];
    s[1] ^= s[2];
    s[0] ^= s[3];
    s[2] ^= t;
    s[3] = rotl(s[3], 45);
    return out;
}

/* Uniform in [0, 1) with 53 random bits. */
static double rng_uniform(rng *r) { return (double)(rng_next(r) >> 11) * 0x1.0p-53; }

/* Standard normal deviate (Marsaglia's polar method, pairs cached). */
static double rng_gauss(rng *r)
{
    if (r->has_spare) {
        r->has_spare = 0;
        return r->spare;
    }
    double u, v, s;
    do {
        u = 2.0 * rng_uniform(r) - 1.0;
        v = 2.0 * rng_uniform(r) - 1.0;
        s = u * u + v * v;
    } while (s >= 1.0 || s == 0.0);
    double f = sqrt(-2.0 * log(s) / s);
    r->spare = v * f;
    r->has_spare = 1;
    return u * f;
}

/* ---- analytic parts: each is sampled uniformly by area, with its exact outward normal ---------- */
typedef enum part_kind { PART_RECT, PART_GROUND, PART_SPHERE, PART_CAP, PART_CYLINDER, PART_TORUS } part_kind;

typedef struct part {
    part_kind kind;
    double weight;           /* area times relative density: the part's share of the points */
    double c[3];             /* corner (rect), centre (sphere, cap, torus, ground), axis foot (cylinder) */
    double u[3], v[3];       /* rect: edge vectors, normal along u x v */
    double nrm[3];           /* rect: unit normal */
    double r;                /* radius; torus: tube radius; ground: half the side */
    double big_r;            /* torus: radius of the tube's centre circle */
    double lo;               /* cap: cosine of the cap's polar half-angle; cylinder: height */
    double hole_sq;          /* ground: half side of a square hole centred at c (0 = none) */
    double hole_c[2], hole_r;/* ground: a disc hole (hole_r 0 = none), inside the square, off hole_sq */
} part;

/* Exact area of a part. */
static double part_area(const part *p)
{
    switch (p->kind) {
    case PART_RECT: {
        const double *u = p->u, *v = p->v;
        double x = u[1] * v[2] - u[2] * v[1], y = u[2] * v[0] - u[0] * v[2], z = u[0] * v[1] - u[1] * v[0];
        return sqrt(x * x + y * y + z * z);
    }
    case PART_GROUND:
        return 4.0 * (p->r * p->r - p->hole_sq * p->hole_sq) - PI * p->hole_r * p->hole_r;
    case PART_SPHERE: return 4.0 * PI * p->r * p->r;
    case PART_CAP: return 2.0 * PI * p->r * p->r * (1.0 - p->lo);
    case PART_CYLINDER: return 2.0 * PI * p->r * p->lo;
    case PART_TORUS: return 4.0 * PI * PI * p->big_r * p->r;
    }
    return 0.0;
}

/* Uniform point on a horizontal square minus its holes, by rejection (exact). */
static void sample_ground(const part *g, rng *r, double p[3], double n[3])
{
    double x, y;
    for (;;) {
        x = (2.0 * rng_uniform(r) - 1.0) * g->r;
        y = (2.0 * rng_uniform(r) - 1.0) * g->r;
        if (fabs(x) < g->hole_sq && fabs(y) < g->hole_sq) continue;
        double dx = g->c[0] + x - g->hole_c[0], dy = g->c[1] + y - g->hole_c[1];
        if (dx * dx + dy * dy < g->hole_r * g->hole_r) continue;
        break;
    }
    p[0] = g->c[0] + x, p[1] = g->c[1] + y, p[2] = g->c[2];
    n[0] = 0.0, n[1] = 0.0, n[2] = 1.0;
}

/* Unit vector with polar cosine cz and azimuth phi about +z. */
static void polar_dir(double cz, double phi, double n[3])
{
    double s = sqrt(fmax(0.0, 1.0 - cz * cz));
    n[0] = s * cos(phi), n[1] = s * sin(phi), n[2] = cz;
}

/* Uniform point on a torus: the tube angle is drawn with density proportional to the distance from
 * the axis (R + r cos theta), by rejection, which makes the area element exact. */
static void sample_torus(const part *t, rng *r, double p[3], double n[3])
{
    double th;
    do th = 2.0 * PI * rng_uniform(r);
    while (rng_uniform(r) * (t->big_r + t->r) > t->big_r + t->r * cos(th));
    double phi = 2.0 * PI * rng_uniform(r), ring = t->big_r + t->r * cos(th);
    n[0] = cos(th) * cos(phi), n[1] = cos(th) * sin(phi), n[2] = sin(th);
    p[0] = t->c[0] + ring * cos(phi), p[1] = t->c[1] + ring * sin(phi), p[2] = t->c[2] + t->r * sin(th);
}

/* Uniform point on a sphere or a cap about +z, by Archimedes' theorem: the height along the axis is
 * uniform for uniform area. */
static void sample_round(const part *s, rng *r, double p[3], double n[3])
{
    double cz = s->kind == PART_SPHERE ? 2.0 * rng_uniform(r) - 1.0 : s->lo + (1.0 - s->lo) * rng_uniform(r);
    polar_dir(cz, 2.0 * PI * rng_uniform(r), n);
    for (int i = 0; i < 3; i++) p[i] = s->c[i] + s->r * n[i];
}

/* One uniform point p with outward unit normal n on part pt. */
static void sample_part(const part *pt, rng *r, double p[3], double n[3])
{
    double a, b;
    switch (pt->kind) {
    case PART_RECT:
        a = rng_uniform(r), b = rng_uniform(r);
        for (int i = 0; i < 3; i++) p[i] = pt->c[i] + a * pt->u[i] + b * pt->v[i], n[i] = pt->nrm[i];
        return;
    case PART_GROUND: sample_ground(pt, r, p, n); return;
    case PART_TORUS: sample_torus(pt, r, p, n); return;
    case PART_SPHERE:
    case PART_CAP: sample_round(pt, r, p, n); return;
    case PART_CYLINDER:
        a = pt->lo * rng_uniform(r);
        polar_dir(0.0, 2.0 * PI * rng_uniform(r), n);
        p[0] = pt->c[0] + pt->r * n[0], p[1] = pt->c[1] + pt->r * n[1], p[2] = pt->c[2] + a;
        return;
    }
}

/* ---- generator state --------------------------------------------------------------------------- */
#define STRIP_COUNT 8
#define STRIP_HALF 20.0      /* strips domain: [-20, 20]^2 */
static const unsigned strip_weight[STRIP_COUNT] = {5, 2, 8, 3, 6, 4, 7, 1};

typedef struct strips {
    uint64_t total;          /* points to make over all lines */
    uint64_t per_strip;      /* scan lines per strip */
    uint64_t w_total;        /* sum of line weights */
    uint64_t line, i, n;     /* current line, next point in it, points in it */
} strips;

typedef struct gen {
    part parts[MAX_PARTS];
    double cum[MAX_PARTS];   /* cumulative part weights */
    size_t part_count;
    int is_mesh, is_strips;
    rs_mesh mesh;
    double *prob;            /* slot_count alias-table probabilities */
    uint32_t *slot_tri, *alias_tri; /* slot_count: a slot's own triangle and its alias */
    size_t slot_count;       /* triangles of positive area */
    float *tri_nrm;          /* 3*tri_count unit triangle normals */
    strips st;
    double noise;            /* std of the displacement along the normal */
} gen;

/* Append a part with its weight = area * density. */
static part *add_part(gen *g, part_kind kind, double density)
{
    part *p = &g->parts[g->part_count++];
    memset(p, 0, sizeof *p);
    p->kind = kind;
    p->weight = density;     /* multiplied by the area in finish_parts, once the sizes are set */
    return p;
}

/* Add the faces of the box [lo, hi] with outward normals; the bottom face only if with_bottom. */
static void add_box(gen *g, const double lo[3], const double hi[3], int with_bottom, double density)
{
    for (int a = 0; a < 3; a++) {
        int b = (a + 1) % 3, c = (a + 2) % 3;
        for (int side = 0; side < 2; side++) {
            if (a == 2 && side == 0 && !with_bottom) continue;
            part *f = add_part(g, PART_RECT, density);
            f->c[a] = side ? hi[a] : lo[a], f->c[b] = lo[b], f->c[c] = lo[c];
            double *e1 = side ? f->u : f->v, *e2 = side ? f->v : f->u;
            e1[b] = hi[b] - lo[b], e2[c] = hi[c] - lo[c];     /* e_b x e_c = e_a */
            f->nrm[a] = side ? 1.0 : -1.0;
        }
    }
}

/* Set a sphere-like part's centre and radius. */
static void set_round(part *p, double x, double y, double z, double radius)
{
    p->c[0] = x, p->c[1] = y, p->c[2] = z, p->r = radius;
}

/* Turn the parts' densities into weights and build the cumulative table. */
static void finish_parts(gen *g)
{
    double sum = 0.0;
    for (size_t i = 0; i < g->part_count; i++) {
        g->parts[i].weight *= part_area(&g->parts[i]);
        sum += g->parts[i].weight;
        g->cum[i] = sum;
    }
}

/* ---- shapes ------------------------------------------------------------------------------------ */
/* The analytic shapes below: sizes as listed by --help. */
static void build_sphere(gen *g) { set_round(add_part(g, PART_SPHERE, 1.0), 0, 0, 0, 1.0); }

static void build_cylinder(gen *g)
{
    part *c = add_part(g, PART_CYLINDER, 1.0);
    set_round(c, 0, 0, -2.0, 1.0);
    c->lo = 4.0;
}

static void build_plane(gen *g) { add_part(g, PART_GROUND, 1.0)->r = 2.0; }

static void build_torus(gen *g)
{
    part *t = add_part(g, PART_TORUS, 1.0);
    t->r = 0.5, t->big_r = 2.0;
}

static void build_cube(gen *g)
{
    const double lo[3] = {-1, -1, -1}, hi[3] = {1, 1, 1};
    add_box(g, lo, hi, 1, 1.0);
}

/* 4x4 plane z = 0 with a disc hole of radius 1 filled by a spherical cap of height 0.5: sphere radius
 * 1.25 centred at z = -0.75, so the cap meets the plane at the hole's rim (cos of the half-angle 0.6). */
static void build_bump(gen *g)
{
    part *f = add_part(g, PART_GROUND, 1.0);
    f->r = 2.0, f->hole_r = 1.0;
    part *c = add_part(g, PART_CAP, 1.0);
    set_round(c, 0, 0, -0.75, 1.25);
    c->lo = 0.6;
}

/* A dense "statue" (open-bottom box, a sphere resting on it, an open cylinder beside) on a sparse
 * 20x20 ground at 1/64 of the density (8x the spacing), with the objects' footprints cut out. */
static void build_scene(gen *g)
{
    const double lo[3] = {-1, -1, 0}, hi[3] = {1, 1, 2};
    add_box(g, lo, hi, 0, 1.0);
    set_round(add_part(g, PART_SPHERE, 1.0), 0, 0, 2.75, 0.75);
    part *c = add_part(g, PART_CYLINDER, 1.0);
    set_round(c, 2.5, 0, 0, 0.5);
    c->lo = 2.0;
    part *f = add_part(g, PART_GROUND, 1.0 / 64.0);
    f->r = 10.0, f->hole_sq = 1.0, f->hole_c[0] = 2.5, f->hole_r = 0.5;
}

/* Hills of the strips terrain: height and gradient at (x, y). */
static double hills(double x, double y, double *fx, double *fy)
{
    double a = x / 5.0, b = y / 7.0, w = (x + 2.0 * y) / 11.0;
    *fx = 0.3 * cos(a) * cos(b) + (0.5 / 11.0) * cos(w);
    *fy = -(1.5 / 7.0) * sin(a) * sin(b) + (1.0 / 11.0) * cos(w);
    return 1.5 * sin(a) * cos(b) + 0.5 * sin(w);
}

/* Lines per strip for count points: about four times as many points per length along a line as
 * lines per length across, as in airborne LiDAR; each line's share follows its strip's weight. */
static void build_strips(gen *g, uint64_t count)
{
    uint64_t lines = (uint64_t)llround(sqrt((double)count / 4.0));
    g->is_strips = 1;
    g->st.total = count;
    g->st.per_strip = lines / STRIP_COUNT > 0 ? lines / STRIP_COUNT : 1;
    g->st.w_total = 0;
    for (int s = 0; s < STRIP_COUNT; s++) g->st.w_total += g->st.per_strip * strip_weight[s];
}

/* ---- meshes: exact area-weighted sampling through an alias table -------------------------------- */
/* Unit normal (float) and area of triangle t of m. */
static double tri_setup(const rs_mesh *m, size_t t, float nrm[3])
{
    const double *a = m->xyz + 3 * (size_t)m->tri[3 * t], *b = m->xyz + 3 * (size_t)m->tri[3 * t + 1],
                 *c = m->xyz + 3 * (size_t)m->tri[3 * t + 2];
    double e1[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]}, e2[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
    double x = e1[1] * e2[2] - e1[2] * e2[1], y = e1[2] * e2[0] - e1[0] * e2[2], z = e1[0] * e2[1] - e1[1] * e2[0];
    double len = sqrt(x * x + y * y + z * z);
    double inv = len > 0.0 ? 1.0 / len : 0.0;
    nrm[0] = (float)(x * inv), nrm[1] = (float)(y * inv), nrm[2] = (float)(z * inv);
    return 0.5 * len;
}

/* Walker's alias table over the positive areas (Vose's construction): slot k holds triangle
 * slot_tri[k] with probability prob[k], else alias_tri[k], so a draw costs O(1) and is exact up to
 * rounding. Zero-area triangles get no slot. area is n positive areas of triangles tri_id. 0 or -1. */
static int build_alias(gen *g, const double *area, const uint32_t *tri_id, size_t n, double sum)
{
    uint32_t *stack = malloc(n * sizeof *stack);       /* smalls grow up from 0, larges down from n */
    g->prob = malloc(n * sizeof *g->prob);
    g->slot_tri = malloc(n * sizeof *g->slot_tri);
    g->alias_tri = malloc(n * sizeof *g->alias_tri);
    if (!stack || !g->prob || !g->slot_tri || !g->alias_tri) return free(stack), -1;
    size_t ns = 0, nl = n;
    for (size_t k = 0; k < n; k++) {
        g->prob[k] = area[k] * (double)n / sum;
        g->slot_tri[k] = g->alias_tri[k] = tri_id[k];
        if (g->prob[k] < 1.0) stack[ns++] = (uint32_t)k;
        else stack[--nl] = (uint32_t)k;
    }
    while (ns > 0 && nl < n) {
        uint32_t sm = stack[--ns], lg = stack[nl++];
        g->alias_tri[sm] = tri_id[lg];
        g->prob[lg] -= 1.0 - g->prob[sm];
        if (g->prob[lg] < 1.0) stack[ns++] = lg;
        else stack[--nl] = lg;
    }
    for (size_t k = 0; k < ns; k++) g->prob[stack[k]] = 1.0;     /* rounding leftovers, all near 1 */
    for (size_t k = nl; k < n; k++) g->prob[stack[k]] = 1.0;
    g->slot_count = n;
    free(stack);
    return 0;
}

/* Normals and positive areas of m's triangles into g->tri_nrm, area, tri_id; *n_pos = their count.
 * Returns their total area, or -1 if an index is out of range. */
static double mesh_areas(gen *g, double *area, uint32_t *tri_id, size_t *n_pos)
{
    const rs_mesh *m = &g->mesh;
    double sum = 0.0;
    size_t n = 0;
    for (size_t i = 0; i < 3 * m->tri_count; i++)
        if (m->tri[i] >= m->vertex_count) return -1.0;
    for (size_t t = 0; t < m->tri_count; t++) {
        double a = tri_setup(m, t, g->tri_nrm + 3 * t);
        if (!(a > 0.0)) continue;
        area[n] = a, tri_id[n++] = (uint32_t)t;
        sum += a;
    }
    *n_pos = n;
    return sum;
}

/* Load path and build the sampling tables. 0, or -1 with a message in err. */
static int build_mesh(gen *g, rs_ctx *ctx, const char *path, char *err, size_t err_size)
{
    if (rs_mesh_load(ctx, path, &g->mesh) < 0) return snprintf(err, err_size, "%s", rs_ctx_last_error(ctx)), -1;
    g->is_mesh = 1;
    size_t tc = g->mesh.tri_count ? g->mesh.tri_count : 1, n = 0;
    if (g->mesh.tri_count > UINT32_MAX) return snprintf(err, err_size, "%s: too many triangles", path), -1;
    double *area = malloc(tc * sizeof *area);
    uint32_t *tri_id = malloc(tc * sizeof *tri_id);
    g->tri_nrm = malloc(tc * 3 * sizeof *g->tri_nrm);
    int rc = -1;
    double sum = area && tri_id && g->tri_nrm ? mesh_areas(g, area, tri_id, &n) : 0.0;
    if (!area || !tri_id || !g->tri_nrm) snprintf(err, err_size, "out of memory");
    else if (sum < 0.0) snprintf(err, err_size, "%s: triangle vertex index out of range", path);
    else if (n == 0 || !isfinite(sum)) snprintf(err, err_size, "%s: mesh has no triangle of positive area", path);
    else if (build_alias(g, area, tri_id, n, sum) < 0) snprintf(err, err_size, "out of memory");
    else rc = 0;
    free(tri_id);
    free(area);
    return rc;
}

/* Uniform point on the mesh: triangle by area (alias table), then uniform barycentrics (sqrt warp). */
static void sample_mesh(const gen *g, rng *r, double p[3], double n[3])
{
    size_t k = (size_t)(rng_uniform(r) * (double)g->slot_count);
    k = k < g->slot_count ? k : g->slot_count - 1;
    size_t t = rng_uniform(r) < g->prob[k] ? g->slot_tri[k] : g->alias_tri[k];
    const uint32_t *v = g->mesh.tri + 3 * t;
    double s = sqrt(rng_uniform(r)), b = rng_uniform(r);
    double wa = 1.0 - s, wb = s * (1.0 - b), wc = s * b;
    for (int i = 0; i < 3; i++) {
        p[i] = wa * g->mesh.xyz[3 * (size_t)v[0] + i] + wb * g->mesh.xyz[3 * (size_t)v[1] + i] +
               wc * g->mesh.xyz[3 * (size_t)v[2] + i];
        n[i] = g->tri_nrm[3 * t + i];
    }
}

/* ---- strips: scan lines in flight order ------------------------------------------------------- */
/* Points of lines [0, line): floor(total * cumulative weight / w_total), split to avoid overflow. */
static uint64_t strips_before(const strips *st, uint64_t line)
{
    uint64_t s = line / st->per_strip, c = (line % st->per_strip) * strip_weight[s < STRIP_COUNT ? s : 0];
    for (uint64_t k = 0; k < s; k++) c += st->per_strip * strip_weight[k];
    uint64_t q = st->total / st->w_total, m = st->total % st->w_total;
    return q * c + m * c / st->w_total;
}

/* Next point of the scan: lines at constant y, swept alternately in +x and -x, x stratified. */
static void sample_strips(strips *st, rng *r, double p[3], double n[3])
{
    uint64_t lines = st->per_strip * STRIP_COUNT;
    while (st->i >= st->n && st->line < lines) {
        st->n = strips_before(st, st->line + 1) - strips_before(st, st->line);
        st->i = 0;
        st->line++;
    }
    uint64_t j = st->line - 1;
    double f = ((double)st->i++ + rng_uniform(r)) / (double)st->n;
    double x = STRIP_HALF * (2.0 * (j % 2 ? 1.0 - f : f) - 1.0);
    double y = STRIP_HALF * (2.0 * ((double)j + 0.5) / (double)lines - 1.0), fx, fy;
    p[0] = x, p[1] = y, p[2] = hills(x, y, &fx, &fy);
    double inv = 1.0 / sqrt(fx * fx + fy * fy + 1.0);
    n[0] = -fx * inv, n[1] = -fy * inv, n[2] = inv;
}

/* ---- batches ----------------------------------------------------------------------------------- */
/* One point of g's shape, displaced along its normal by the noise. */
static void gen_point(gen *g, rng *r, double p[3], double n[3])
{
    if (g->is_mesh) {
        sample_mesh(g, r, p, n);
    } else if (g->is_strips) {
        sample_strips(&g->st, r, p, n);
    } else {
        double t = rng_uniform(r) * g->cum[g->part_count - 1];
        size_t i = 0;
        while (i + 1 < g->part_count && g->cum[i] <= t) i++;
        sample_part(&g->parts[i], r, p, n);
    }
    if (g->noise > 0.0) {
        double d = g->noise * rng_gauss(r);
        for (int k = 0; k < 3; k++) p[k] += d * n[k];
    }
}

/* Fill count points into xyz (3*count) and nrm (3*count). */
static void gen_fill(gen *g, rng *r, double *xyz, float *nrm, size_t count)
{
    for (size_t i = 0; i < count; i++) {
        double n[3];
        gen_point(g, r, xyz + 3 * i, n);
        for (int k = 0; k < 3; k++) nrm[3 * i + k] = (float)n[k];
    }
}

/* ---- command line ------------------------------------------------------------------------------ */
typedef struct shape_info {
    const char *name;
    const char *desc;
    void (*build)(gen *g);
} shape_info;

static const shape_info shapes[] = {
    {"sphere", "radius 1 at the origin (area 4 pi)", build_sphere},
    {"cylinder", "radius 1, height 4 along z, open ends (area 8 pi)", build_cylinder},
    {"plane", "4x4 square in z = 0 (area 16)", build_plane},
    {"torus", "R = 2, r = 0.5 about z (area 4 pi^2)", build_torus},
    {"cube", "edge 2 at the origin: sharp edges and corners (area 24)", build_cube},
    {"bump", "4x4 plane z = 0, its central unit disc replaced by a spherical cap of height 0.5\n"
             "              (sphere radius 1.25): flat area 16 - pi, cap area 1.25 pi", build_bump},
    {"scene", "open box 2x2x2 on z = 0, sphere r 0.75 on top, open cylinder r 0.5 h 2 at x = 2.5,\n"
              "              on a 20x20 ground at 1/64 of their density (about 16% of the points)", build_scene},
    {"strips", "LiDAR-like: 8 strips of parallel scan lines over hills on [-20,20]^2, point density\n"
               "              per strip 5:2:8:3:6:4:7:1, points in scan order", NULL},
};

typedef struct opts {
    const char *shape, *out;
    uint64_t count, seed;
    double noise;
    int normals, force, colour;
    rs_format fmt;
} opts;

/* Print the usage text to f. */
static void usage(FILE *f)
{
    fprintf(f, "usage: resplat-gen SHAPE [-n COUNT] [--seed S] [--noise SIGMA] [--normals] [--colour]\n"
               "                   [--format ply|ply-ascii|ply-be|xyz|las] [-f] [-o OUT|-]\n"
               "Writes COUNT points (default 100000; suffixes k M G) sampled uniformly by area on SHAPE.\n"
               "  --seed S       random seed (default 1); output is byte-identical for equal arguments\n"
               "  --noise SIGMA  Gaussian displacement along the normal, std SIGMA model units (default 0)\n"
               "  --normals      write the exact outward unit normals (nx ny nz)\n"
               "  --colour       write red green blue (uchar, smooth in the position) and intensity\n"
               "                 (float, from the normal); the positions are those without it\n"
               "  --format F     ply (binary little-endian, default), ply-ascii, ply-be, xyz, las\n"
               "  -o OUT         output file, - for stdout (default); -f writes binary to a terminal\n"
               "shapes:\n");
    for (size_t i = 0; i < sizeof shapes / sizeof shapes[0]; i++) fprintf(f, "  %-10s  %s\n", shapes[i].name, shapes[i].desc);
    fprintf(f, "  mesh:FILE   area-weighted uniform sampling of a triangle mesh (PLY faces or tristrips,\n"
               "              OBJ); normals are the triangle normals (winding order)\n");
}

/* Parse a count with an optional k/M/G suffix into *out. 0, or -1. */
static int parse_count(const char *s, uint64_t *out)
{
    char *end;
    errno = 0;
    if (*s < '0' || *s > '9') return -1;
    unsigned long long v = strtoull(s, &end, 10);
    uint64_t mul = *end == 'k' || *end == 'K' ? 1000ULL : *end == 'M' ? 1000000ULL : *end == 'G' ? 1000000000ULL : 1;
    if (mul != 1) end++;
    if (errno || *end || v > MAX_COUNT / mul) return -1;
    *out = (uint64_t)v * mul;
    return 0;
}

/* Parse a seed (any unsigned 64-bit decimal). 0, or -1. */
static int parse_seed(const char *s, uint64_t *out)
{
    char *end;
    errno = 0;
    if (*s < '0' || *s > '9') return -1;
    unsigned long long v = strtoull(s, &end, 10);
    if (errno || *end) return -1;
    *out = (uint64_t)v;
    return 0;
}

/* Map a --format name to its rs_format. 0, or -1. */
static int parse_format(const char *s, rs_format *out)
{
    static const char *const names[] = {"ply", "ply-ascii", "ply-be", "xyz", "las"};
    static const rs_format fmts[] = {RS_FMT_PLY_BIN, RS_FMT_PLY_ASCII, RS_FMT_PLY_BE, RS_FMT_XYZ, RS_FMT_LAS};
    for (size_t i = 0; i < 5; i++)
        if (strcmp(s, names[i]) == 0) return *out = fmts[i], 0;
    return -1;
}

/* Parse the value of option flag into o. 0, or -1 with a message in err. */
static int parse_value(opts *o, const char *flag, const char *val, char *err, size_t err_size)
{
    char *end;
    if (strcmp(flag, "-n") == 0 || strcmp(flag, "--count") == 0) {
        if (parse_count(val, &o->count) == 0) return 0;
    } else if (strcmp(flag, "--seed") == 0) {
        if (parse_seed(val, &o->seed) == 0) return 0;
    } else if (strcmp(flag, "--noise") == 0) {
        /* decimal only: strtod alone also takes spaces, hex, "inf" and "nan" */
        o->noise = strtod(val, &end);
        if (end != val && !*end && val[strspn(val, "0123456789.eE+-")] == '\0' && isfinite(o->noise) &&
            o->noise >= 0.0)
            return 0;
    } else if (strcmp(flag, "--format") == 0) {
        if (parse_format(val, &o->fmt) == 0) return 0;
    } else if (strcmp(flag, "-o") == 0) {
        o->out = val;
        return 0;
    }
    snprintf(err, err_size, "bad value '%s' for %s (see --help)", val, flag);
    return -1;
}

/* Parse argv into o. 1 for --help, 0, or -1 with a message in err. */
static int parse_args(int argc, char **argv, opts *o, char *err, size_t err_size)
{
    int only_pos = 0;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        if (only_pos || a[0] != '-' || a[1] == '\0') {
            if (o->shape) return snprintf(err, err_size, "unexpected argument '%s'", a), -1;
            o->shape = a;
        } else if (strcmp(a, "--") == 0) only_pos = 1;
        else if (strcmp(a, "-h") == 0 || strcmp(a, "--help") == 0) return 1;
        else if (strcmp(a, "--normals") == 0) o->normals = 1;
        else if (strcmp(a, "--colour") == 0 || strcmp(a, "--color") == 0) o->colour = 1;
        else if (strcmp(a, "-f") == 0 || strcmp(a, "--force") == 0) o->force = 1;
        else if (strcmp(a, "-n") == 0 || strcmp(a, "--count") == 0 || strcmp(a, "--seed") == 0 ||
                 strcmp(a, "--noise") == 0 || strcmp(a, "--format") == 0 || strcmp(a, "-o") == 0) {
            if (i + 1 >= argc) return snprintf(err, err_size, "%s needs a value", a), -1;
            if (parse_value(o, a, argv[++i], err, err_size) < 0) return -1;
        } else {
            return snprintf(err, err_size, "unknown option '%s' (see --help)", a), -1;
        }
    }
    if (!o->shape) return snprintf(err, err_size, "no SHAPE given (see --help)"), -1;
    return 0;
}

/* Set up g for o's shape. 0, or -1 with a message in err. */
static int gen_init(gen *g, const opts *o, rs_ctx *ctx, char *err, size_t err_size)
{
    memset(g, 0, sizeof *g);
    g->noise = o->noise;
    if (strncmp(o->shape, "mesh:", 5) == 0) return build_mesh(g, ctx, o->shape + 5, err, err_size);
    if (strcmp(o->shape, "strips") == 0) return build_strips(g, o->count), 0;
    for (size_t i = 0; i < sizeof shapes / sizeof shapes[0]; i++) {
        if (shapes[i].build && strcmp(o->shape, shapes[i].name) == 0) {
            shapes[i].build(g);
            finish_parts(g);
            return 0;
        }
    }
    snprintf(err, err_size, "unknown shape '%s' (see --help for the list)", o->shape);
    return -1;
}

/* Free what gen_init allocated; g must have been zeroed or set up by gen_init. */
static void gen_free(gen *g)
{
    if (g->is_mesh) rs_mesh_free(&g->mesh);
    free(g->prob);
    free(g->slot_tri);
    free(g->alias_tri);
    free(g->tri_nrm);
}

/* The colour and intensity attributes of n points (--colour): red green blue smooth in the position
 * (period about 2 model units), intensity from the normal's z, whole numbers; no random draw, so the
 * points are those of a run without them. */
static void fill_colour(const rs_attr_schema *s, unsigned char *rows, const double *xyz, const float *nrm, size_t n)
{
    for (size_t i = 0; i < n; i++) {
        unsigned char *row = rows + i * s->stride;
        for (unsigned k = 0; k < 3; k++) rs_attr_set(s, row, k, floor(127.5 + 127.5 * sin(3.0 * xyz[3 * i + k] + k)));
        rs_attr_set(s, row, 3, floor(500.0 + 499.0 * nrm[3 * i + 2]));
    }
}

/* Generate and write all points. 0, or -1 with a message in err. */
static int run(gen *g, const opts *o, rs_ctx *ctx, char *err, size_t err_size)
{
    rs_writer *w = NULL;
    rs_attr_schema s;
    memset(&s, 0, sizeof s);
    if (o->colour) {
        rs_attr_add(&s, "red", RS_ATTR_MEAN, RS_ATTR_F32);
        rs_attr_add(&s, "green", RS_ATTR_MEAN, RS_ATTR_F32);
        rs_attr_add(&s, "blue", RS_ATTR_MEAN, RS_ATTR_F32);
        rs_attr_add(&s, "intensity", RS_ATTR_MEAN, RS_ATTR_F32);
    }
    double *xyz = malloc(3 * BATCH * sizeof *xyz);
    float *nrm = malloc(3 * BATCH * sizeof *nrm);
    unsigned char *rows = o->colour ? malloc(BATCH * s.stride) : NULL;
    int rc = -1;
    if (!xyz || !nrm || (o->colour && !rows)) {
        snprintf(err, err_size, "out of memory");
        goto done;
    }
    if (rs_writer_open(ctx, &w, o->out, o->fmt, RS_CONTENT_POINTS, o->count, NULL) < 0) goto done_api;
    rs_writer_set_normals(w, o->normals);
    if (o->colour && rs_writer_set_attributes(w, &s) < 0) goto fail_write;
    rng r;
    rng_seed(&r, o->seed);
    for (uint64_t done = 0; done < o->count;) {
        size_t n = o->count - done < BATCH ? (size_t)(o->count - done) : BATCH;
        gen_fill(g, &r, xyz, nrm, n);
        if (rows) fill_colour(&s, rows, xyz, nrm, n);
        if (rs_writer_points_attrs(w, xyz, o->normals ? nrm : NULL, rows, n) < 0) goto fail_write;
        done += n;
    }
    rc = rs_writer_finish(w);
    goto done_api;
fail_write:
    rs_writer_free(w);
done_api:
    if (rc < 0) snprintf(err, err_size, "%s", rs_ctx_last_error(ctx));
done:
    free(rows);
    free(nrm);
    free(xyz);
    return rc < 0 ? -1 : 0;
}

int main(int argc, char **argv)
{
    opts o = {.out = "-", .count = 100000, .seed = 1, .fmt = RS_FMT_PLY_BIN};
    char err[512] = "";
    int rc = parse_args(argc, argv, &o, err, sizeof err);
    if (rc == 1) {
        usage(stdout);
        return 0;
    }
    int binary = o.fmt == RS_FMT_PLY_BIN || o.fmt == RS_FMT_PLY_BE;
    if (rc == 0 && binary && !o.force && strcmp(o.out, "-") == 0 && isatty(STDOUT_FILENO)) {
        snprintf(err, sizeof err, "refusing to write binary output to a terminal (use -o FILE or -f)");
        rc = -1;
    }
    gen g;
    memset(&g, 0, sizeof g);
    rs_ctx *ctx = NULL;
    if (rc == 0 && rs_ctx_create(&ctx) < 0) rc = -1, snprintf(err, sizeof err, "out of memory");
    if (rc == 0) rc = gen_init(&g, &o, ctx, err, sizeof err);
    if (rc == 0) rc = run(&g, &o, ctx, err, sizeof err);
    gen_free(&g);
    rs_ctx_free(ctx);
    if (rc < 0) {
        fprintf(stderr, "resplat-gen: %s\n", err[0] ? err : "failed");
        return 1;
    }
    return 0;
}
