/* core.h - the contracts of the paper's stages (src/core/): small linear algebra, spatial order, kNN,
 * normals, adaptive neighbourhoods, mean-shift, hierarchical clustering and splat fitting. A stage does
 * no I/O, no threading and no printing, and calls no other stage except linalg, order and the kd-tree
 * it is handed; src/pipeline.c chains them. */
#ifndef RS_CORE_H
#define RS_CORE_H

#include <math.h>

#include "internal.h"

/* A hot function built twice, for AVX and for the x86-64 baseline, the build chosen when the program
 * loads (GCC's target_clones, an ifunc): AVX's three-operand (VEX) forms of the same SSE operations
 * need no register copies, 25% fewer instructions in the weight stage's fit (bench/history.md). The
 * results are bit for bit the same on either path: the same IEEE operations in the same order, and
 * no contraction into FMA (ISO C mode keeps -ffp-contract=off, and the avx target has no FMA). GCC on
 * x86-64 with glibc only (the ifunc needs its loader); elsewhere, or built with -DRS_NO_CLONES (to
 * test the baseline build on an AVX machine), the one baseline build. */
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__GLIBC__) && !defined(RS_NO_CLONES)
#define RS__CLONES_AVX __attribute__((target_clones("avx", "default")))
#else
#define RS__CLONES_AVX
#endif
/* For the helpers of an RS__CLONES_AVX function: inlined into each build, so compiled for its target
 * (a helper left out of line is built once, for the baseline). */
#if defined(__GNUC__)
#define RS__INLINE_ALWAYS inline __attribute__((always_inline))
#else
#define RS__INLINE_ALWAYS inline
#endif

/* ---- linear algebra (linalg.c) ----------------------------------------------------------------- */
/* Eigen-decomposition of a symmetric 3x3 matrix a (row-major 9): eigenvalues ascending in w[3],
 * unit eigenvectors as columns... stored as rows v[i*3..] for eigenvalue w[i]. Jacobi, exact to ~1e-15. */
void rs__eig3(const double a[9], double w[3], double v[9]);
/* Unit eigenvector of the smallest eigenvalue of a symmetric 3x3 matrix (closed form: trigonometric
 * eigenvalue, then the largest cross product of two rows of A - l I). -1 if it is not defined
 * (a multiple of the identity, or two smallest eigenvalues equal); vec untouched then. */
int rs__eig3_min(const double a[9], double vec[3]);
/* Solve the n x n symmetric positive system a x = b (a row-major n*n, destroyed) by Cholesky with a
 * tiny ridge. Returns 0, or -1 if a is not positive definite (x untouched). n <= 10. */
int rs__solve_spd(double *a, double *b, double *x, int n);
/* The factor of rs__solve_spd: a's lower triangle (row-major n*n, the upper one is not read) becomes
 * L with a + ridge I = L L^T, the ridge 1e-12 of the mean diagonal. 0, or -1 if a is not positive
 * definite. Inline so that a caller with a constant n gets it unrolled (core/weight.c, n = 6). */
static inline int rs__chol_factor(double *a, int n)
{
    double ridge = 0;
    for (int i = 0; i < n; i++) ridge += a[i * n + i];
    ridge = ridge * 1e-12 / n;
    for (int j = 0; j < n; j++) {
        double d = a[j * n + j] + ridge;
        for (int k = 0; k < j; k++) d -= a[j * n + k] * a[j * n + k];
        if (!(d > 0)) return -1;
        d = sqrt(d);
        a[j * n + j] = d;
        for (int i = j + 1; i < n; i++) {
            double s = a[i * n + j];
            for (int k = 0; k < j; k++) s -= a[i * n + k] * a[j * n + k];
            a[i * n + j] = s / d;
        }
    }
    return 0;
}
/* x = (L L^T)^-1 b for the factor l of rs__chol_factor; n <= 16. */
static inline void rs__chol_solve(const double *l, const double *b, double *x, int n)
{
    double y[16];
    for (int i = 0; i < n; i++) {
        double s = b[i];
        for (int k = 0; k < i; k++) s -= l[i * n + k] * y[k];
        y[i] = s / l[i * n + i];
    }
    for (int i = n - 1; i >= 0; i--) {
        double s = y[i];
        for (int k = i + 1; k < n; k++) s -= l[k * n + i] * x[k];
        x[i] = s / l[i * n + i];
    }
}

/* ---- spatial order (order.c) ------------------------------------------------------------------- */
/* perm[0..e-b) = the indices b..e-1 of xyz sorted along a Morton curve over their bounding box (ties
 * keep index order). Deterministic. 0, RS_ENOMEM, or RS_EINTERRUPTED once *cancel is set (polled
 * between passes; cancel may be NULL). */
int rs__spatial_order(uint32_t *perm, const double *xyz, size_t b, size_t e, volatile const int *cancel);

/* ---- k-nearest neighbours (knn.c) -------------------------------------------------------------- */
typedef struct rs__kdtree rs__kdtree;

/* Hits of a radius query, sorted by (squared distance, index). Owned by the caller. */
typedef struct rs__hits {
    uint32_t *idx;
    double *d2;
    size_t count, cap;
} rs__hits;
void rs__hits_free(rs__hits *h);

/* Build a kd-tree over n points xyz (borrowed: must outlive the tree). n < 2^32. */
int rs__kd_build(rs__kdtree **out, const double *xyz, size_t n);
/* The same with its large arrays from arena (the tree must be freed before the arena's reset), and
 * RS_EINTERRUPTED once *cancel is set (polled about every 64k points built; cancel may be NULL). */
int rs__kd_build_in(rs__kdtree **out, const double *xyz, size_t n, rs__arena *arena, volatile const int *cancel);
void rs__kd_free(rs__kdtree *kd);
/* The n point indices in tree (spatially coherent) order: per-point loops that follow it read
 * neighbouring data from cache. Owned by the tree. */
const uint32_t *rs__kd_order(const rs__kdtree *kd);
/* The k nearest points to q (q itself included if it is a point of the tree), sorted by
 * (squared distance, index): exact, ties broken by the smaller index. Returns the count found,
 * min(k, n). out_idx and out_d2 hold k entries. Thread-safe (the tree is read only). */
size_t rs__kd_knn(const rs__kdtree *kd, const double q[3], size_t k, uint32_t *out_idx, double *out_d2);
/* The number of points whose squared distance from q (computed as rs__kd_knn computes it) is at
 * most r2, counted up to cap: min(cap, that number). Thread-safe. */
size_t rs__kd_count_within(const rs__kdtree *kd, const double q[3], double r2, size_t cap);
/* All points with |p - q| <= r into out (reset first), sorted by (squared distance, index). */
int rs__kd_radius(const rs__kdtree *kd, const double q[3], double r, rs__hits *out);
/* The same, but of the points at squared distance 0 from q only the first at_q_max in tree order
 * (at_q_max 0: all). Coincident copies then cost O(at_q_max + log n) a query, not O(copies). */
int rs__kd_radius_capped(const rs__kdtree *kd, const double q[3], double r, size_t at_q_max, rs__hits *out);
/* All-points kNN, leaf by leaf (rs__kd_leaf_count() leaves): for every point i of leaves [begin, end),
 * row i of out_idx (n*k) gets the same k indices rs__kd_knn gives for q = point i, and out_kth_d2[i]
 * (n) the squared distance of the k-th. If out_pos is not NULL, row t - rs__kd_leaf_first(kd, begin)
 * of it gets the same neighbours as tree positions, for the point at tree position t (its coordinates
 * are rs__kd_points(kd)[3t..]). out_idx may be NULL (only the k-th distances wanted).
 * 1 <= k <= min(n, RS__KNN_MAX). Thread-safe for disjoint leaf ranges.
 * One tree walk per leaf serves all its points. */
#define RS__KNN_MAX 256
size_t rs__kd_leaf_count(const rs__kdtree *kd);
/* Tree position of the first point of a leaf (n for leaf == rs__kd_leaf_count()). */
size_t rs__kd_leaf_first(const rs__kdtree *kd, size_t leaf);
/* The 3n coordinates in tree order (point rs__kd_order(kd)[t] at t). Owned by the tree. */
const double *rs__kd_points(const rs__kdtree *kd);
void rs__kd_knn_leaves(const rs__kdtree *kd, size_t k, size_t begin, size_t end, uint32_t *out_idx,
                       double *out_kth_d2, uint32_t *out_pos);

/* ---- normals (normals.c) ----------------------------------------------------------------------- */
/* Stages below that take (order, begin, end) process the points order[t] for t in [begin, end), or
 * t itself if order is NULL; pass rs__kd_order() for cache-friendly traversal. */

/* For those points: unit PCA normal (eigenvector of the smallest eigenvalue of the covariance
 * of the point's nbr_k nearest neighbours, row i of nbr holds k indices). Sign arbitrary. */
void rs__normals_pca(float *out_nrm, const double *xyz, const uint32_t *nbr, size_t k,
                     const uint32_t *order, size_t begin, size_t end);
/* Make the sign of nrm consistent along the kNN graph: breadth-first from the extreme point (largest x)
 * of each connected component, whose normal is turned to +x; each visited neighbour is flipped to agree
 * with the point it was reached from. Only points with active[i] != 0 take part (active NULL: all);
 * rows of inactive points are never read. Deterministic.
 * RS_EINTERRUPTED once *cancel is set (polled every 64k points visited; cancel may be NULL). */
int rs__normals_orient(float *nrm, const double *xyz, const uint32_t *nbr, size_t k, size_t n,
                       const uint8_t *active, volatile const int *cancel);

/* ---- adaptive neighbourhood (nbhd.c) ----------------------------------------------------------- */
/* For points order[begin, end): keep, in place at the front of row i of nbr (k entries, kNN order), the
 * neighbours whose normal lies within the cone (dot >= cos_cone, or |dot| if !signed_normals) of the
 * point's normal; out_count[i] = kept count (the point itself always kept); out_h[i] = largest distance
 * to a kept neighbour (the adaptive bandwidth), or the nearest other point's distance if none kept. */
void rs__nbhd_cut(uint32_t *nbr, uint8_t *out_count, float *out_h, const double *xyz,
                  const float *nrm, int signed_normals, size_t k, double cos_cone,
                  const uint32_t *order, size_t begin, size_t end);

/* ---- mean-shift (meanshift.c) ------------------------------------------------------------------ */
typedef struct rs__ms_params {
    double sigma_pos, sigma_normal;  /* Gaussian profiles */
    double h_normal;                 /* normal bandwidth (chord of the cone: 2 sin(cone/2)) */
    double tolerance;                /* relative to h */
    unsigned max_iter;
    int signed_normals;              /* 0: align each sample normal to the current estimate */
} rs__ms_params;
/* For points order[begin, end): iterate the joint position/normal mean-shift of point i over its adaptive
 * neighbourhood (first nbr_count[i] entries of row i of nbr) with bandwidth h[i] until a step is below
 * tolerance, or max_iter. Writes out_pos[3i..], out_nrm[3i..] (unit). Returns iterations summed. */
uint64_t rs__meanshift(double *out_pos, float *out_nrm, const double *xyz, const float *nrm,
                       const uint32_t *nbr, const uint8_t *nbr_count, const float *h, size_t k,
                       const rs__ms_params *mp, const uint32_t *order, size_t begin, size_t end);

/* ---- hierarchical clustering of the modes (cluster.c) ------------------------------------------ */
/* Variation of the set idx[0..n) of modes: D_pos, D_nrm in [0, 1] (definitions in README.md).
 * Returns w_pos * D_pos + w_normal * D_nrm. */
double rs__variation(const double *pos, const float *nrm, const uint32_t *idx, size_t n,
                     double w_pos, double w_normal, double *out_dpos, double *out_dnrm);
/* Split the set order[0..n) top-down (binary, by the plane through the centroid normal to the major
 * axis) while a set holds more than max_cluster modes or its variation exceeds threshold. On return
 * order is permuted so each cluster is contiguous and *out_starts (malloc'd, owned by the caller) holds
 * *out_count + 1 offsets. cls (NULL: one class) gives each mode's class key: the set is first split
 * by class (rs__class_split), so no cluster holds two classes. Deterministic.
 * RS_EINTERRUPTED once *cancel is set (polled at every split; cancel may be NULL). */
int rs__cluster(uint32_t *order, size_t n, uint32_t **out_starts, size_t *out_count,
                const double *pos, const float *nrm, const rs_params *p, const uint32_t *cls,
                volatile const int *cancel);
/* Stable partition of order[0..n) by the class keys cls[order[a]], ascending: the runs' starts into
 * *out_starts (malloc'd, *out_count + 1 offsets; one run when every key is equal). 0 or RS_ENOMEM. */
int rs__class_split(uint32_t *order, size_t n, const uint32_t *cls, uint32_t **out_starts, size_t *out_count);

/* What the size-controlled splitting weighs: per-point weights (NULL: 1 each) and, for the stretch
 * term, the points' positions and kNN radii (xyz NULL: no stretch term), k the kNN count of r. */
typedef struct rs__quota_in {
    const double *weight;
    const double *xyz;
    const float *r;
    size_t k;
    volatile const int *cancel;   /* polled at every split: RS_EINTERRUPTED once set (NULL: never) */
    const uint32_t *cls;          /* per mode: class key (NULL: one class); no set mixes two */
} rs__quota_in;
/* Size-controlled splitting (rs_params target_count / target_ratio / max_error): starting from the
 * whole set order[0..n), split the set of highest priority (first the sets with a member farther
 * than 2.75 mean kNN radii from their centroid, then by weight mass, times the square of the stretch
 * where the members spread more than twice as far as compact ones would; ties: more modes, then the
 * smaller start) by the same plane as rs__cluster until quota sets exist or none can be
 * split. With in->cls the start is one set per class (rs__class_split), which uses up quota (more
 * classes than quota: one cluster per class). Output as rs__cluster's (clusters in order of their
 * first offset). Deterministic. */
int rs__cluster_quota(uint32_t *order, size_t n, size_t quota, uint32_t **out_starts, size_t *out_count,
                      const double *pos, const rs__quota_in *in);
/* Split every cluster c with split[c] != 0 and more than one mode in two (same plane); *starts is
 * replaced (the halves are consecutive, the other clusters keep their order). 0 or RS_ENOMEM. */
int rs__cluster_split(uint32_t *order, uint32_t **starts, size_t *count, const uint8_t *split,
                      const double *pos);

/* ---- compact clusters (relax.c) ----------------------------------------------------------------- */
#define RS__RELAX_CELL 8   /* doubles a cluster in rs__relax.cell: what a cost reads, one cache line */
/* The state of the local, size-normalised Lloyd rounds over the clusters of a tile's core points;
 * the caller owns every array (count or core entries as noted). */
typedef struct rs__relax {
    size_t core, k, count;
    const double *xyz;       /* the tile's points (core first) */
    const float *nrm;        /* their unit normals, or NULL (no normal term) */
    const uint32_t *nbr;     /* core * k kNN rows (halo indices >= core are skipped) */
    const float *r;          /* core: kNN radius */
    const double *w;         /* core: sampling weights (weight.c) */
    uint32_t *label, *next;  /* core: cluster of each point, this round's and the next */
    double *cell;            /* RS__RELAX_CELL * count: each cluster's centre (3), S_c and unit mean
                              * normal (3, the values of floats), set by rs__relax_centres */
    float *cnrm;             /* 3 * count: scratch (the normal sums) */
    double *mass;            /* 2 * count: scratch */
    uint32_t *anchor;        /* count: the member that stays */
    const uint32_t *cls;     /* core: class key, or NULL; a point moves only to a cluster of its class */
} rs__relax;
/* Labels from the clusters order[starts[c], starts[c + 1]). */
void rs__relax_init(rs__relax *R, const uint32_t *order, const uint32_t *starts);
/* Centres, mean normals, sizes S_c and anchors of the current labels. */
void rs__relax_centres(rs__relax *R);
/* next[i] for the points b..e-1: the cheapest cluster among its own and its row's (with cls, those of
 * its class: class-pure clusters stay so). */
void rs__relax_assign(const rs__relax *R, size_t b, size_t e);
/* Undo this round's moves out of every cluster they would leave with fewer than 4 members (or fewer
 * than it had); the anchors are overwritten. */
void rs__relax_keep(rs__relax *R);
/* order and starts (count + 1) from the labels: ascending point index within each cluster. */
void rs__relax_order(const rs__relax *R, uint32_t *order, uint32_t *starts);

/* ---- sampling weights (weight.c) --------------------------------------------------------------- */
/* For count points given by their kNN rows (row t: k indices into pts, nearest first, the point
 * itself first): out_r[t] = the distance from the point to its k-th nearest (kNN radius), out_c2[t] =
 * the squared curvedness (k1^2 + k2^2) / 2 of a quadric fitted to the k, less 3 times its expected
 * inflation by the fit's residual noise (may be negative), and (out_s2 non-NULL) that residual variance
 * in model units^2. Thread-safe. */
void rs__weight_c2(float *out_c2, float *out_r, float *out_s2, const double *pts, const uint32_t *rows, size_t k, size_t count);
/* The points a tile's bend is measured over (pipeline.c): the 2-ring of kNN rows, up to this many
 * (64: 0.1% lower error, 50% more of the stage's time; 16, the kNN row alone: 2% higher error). */
#define RS__WEIGHT_RING 32
/* The 2-ring of point i into out (at most cap <= 64 indices, returns the count): its kNN row (row i of
 * nbr, k entries, i first), then the entries of its neighbours' rows (active[q] != 0 ones; active NULL:
 * all), round robin over the neighbours from the far end of their rows, without repeats. */
size_t rs__weight_ring(uint32_t *out, const uint32_t *nbr, size_t k, size_t i, const uint8_t *active, size_t cap);
/* rs__weight_c2's out_c2 and out_s2 for the point set[0] from the m points set[0..m) (m <= 64). */
void rs__weight_c2_set(float *out_c2, float *out_s2, const double *pts, const uint32_t *set, size_t m);
/* out_curv[t] = sqrt(max(0, median of c2 over row t)) for count rows of k indices into c2: the
 * curvedness with the noise discounted. */
void rs__weight_median(float *out_curv, const float *c2, const uint32_t *rows, size_t k, size_t count);
/* The curvedness floor C_f of a set of n points: a fixed fraction of their area-weighted mean. */
double rs__weight_floor(const float *curv, const float *r, size_t n);
/* out_w[i] = r_i^2 * (curv_i^2 + floor_c^2 + N_i^2)^(GAMMA/2): area share times the floored curvedness,
 * N_i the noise term of noise2[i] (residual variance; NULL or ratio 0: none) for splats at the target
 * ratio of a cloud with k-nearest rows. */
void rs__weight_finish(double *out_w, const float *curv, const float *r, const float *noise2, size_t n,
                       double floor_c, double ratio, size_t k);

/* ---- splat fitting (splat.c) ------------------------------------------------------------------- */
/* One splat for the cluster members[0..m) (indices into the tile's xyz/nrm/h): centroid, PCA frame,
 * weighted least-squares quadric over the tile points within the fit radius, principal curvatures and
 * directions, elliptical axes covering the members. scratch is reused between calls. */
/* Centroid c of the members and the radius rho = max(extent, mean bandwidth) within which
 * rs__splat_fit gathers its fit set (at least its MIN_FIT nearest). m > 0. */
void rs__splat_ball(double c[3], double *rho, const double *xyz, const float *h, const uint32_t *mem,
                    size_t m);
int rs__splat_fit(rs_splat *out, const rs__kdtree *kd, const double *xyz, const float *nrm,
                  const float *h, const uint32_t *members, size_t m, const rs_params *p,
                  rs__hits *scratch);
/* Distance from p to the splat's elliptical disc (in-plane offset outside the ellipse, moved to the
 * ellipse radially, combined with the offset along the normal): an upper bound of the exact distance,
 * exact inside the ellipse and on its axes. */
double rs__splat_disc_dist(const rs_splat *s, const double p[3]);
/* 1 if p asks for the size-controlled rules (a target or a maximum error): rs__cluster_quota, and the
 * guarded splat fit (centres projected only where the quadric is trustworthy, axes bounded by the
 * members' extent, one- and two-point clusters sized by the local spacing). */
int rs__size_controlled(const rs_params *p);

#endif /* RS_CORE_H */
