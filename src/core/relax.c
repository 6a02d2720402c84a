/* relax.c - compact clusters (issue 10, item 3): a few rounds of a local, mass-balancing Lloyd
 * relaxation of the size-controlled clusters of a tile's core points.
 *
 * Binary plane cuts leave slivers and clusters of unequal weight mass: a cluster's members can lie
 * far from its centre while a point of the next cluster is nearer, and a cut through the centroid
 * leaves halves of 30 and 70% of the mass. Each round moves every point to the cluster, among its own
 * and those of its kNN row, whose centre is nearest in
 *     D(i, j) = |x_i - c_j|^2 / S_j + MU_NORMAL * (1 - n_i . m_j)
 * with c_j the area-weighted centroid of cluster j, m_j its mean normal (unit), and
 *     S_j = A_j (M / M_j)^BETA,
 * A_j the cluster's area / pi (sum of r_i^2 / k over its members, r_i the kNN radius), M_j its
 * weight mass and M the mean mass of the tile's clusters. A plain Lloyd round (S_j equal) would even
 * the sizes out and the density would follow the input's; a fixed S_j would keep the masses the cuts
 * left. With S_j shrinking where a cluster holds more than the mean mass, the cells drift toward
 * equal mass (a capacity-constrained Voronoi diagram, Balzer et al. 2009): the density follows the
 * weights more closely and the spacing is more even (the coefficient of variation of the nearest
 * splat distance on horse at 2% goes from 0.124 to 0.096; FPS gives 0.074). M is the same in every
 * tile of a streaming run, because tile quotas are proportional to tile masses.
 * The normal term keeps cells from reaching across a crease. The member nearest to its own centre
 * (the anchor) never moves, so no cluster empties and the count is kept.
 * A cluster that would fall below MIN_KEEP members keeps all of them this round (a 2-point cluster
 * has no fit of its own). Rounds are Jacobi sweeps (new labels from the old ones only): the result does not depend on how the
 * points are divided between threads. With class keys a point moves only to a cluster of its own
 * class, so class-pure clusters stay pure. */
#include <math.h>
#include <string.h>

#include "core/core.h"

#define MU_NORMAL 1.0
#define MIN_KEEP 4   /* a cluster keeps at least this many members (or all it has) */
#define BETA 2.0     /* mass balancing of S_j (0: sizes kept; 1: 0.5% and 2: 0.8% lower plane error) */

void rs__relax_init(rs__relax *R, const uint32_t *order, const uint32_t *starts)
{
    for (size_t c = 0; c < R->count; c++)
        for (uint32_t m = starts[c]; m < starts[c + 1]; m++) R->label[order[m]] = (uint32_t)c;
}

/* D(i, c) of the point at x with normal n (its float normal's values; NULL: no normal term) and
 * cluster c (cells set). Inlined into the assignment, which loads a point's x and n once for all
 * its candidate clusters; a cluster's terms are one cache line. */
static inline double cost_at(const rs__relax *R, const double *x, const double *n, uint32_t c)
{
    const double *o = &R->cell[RS__RELAX_CELL * (size_t)c];
    double d2 = (x[0] - o[0]) * (x[0] - o[0]) + (x[1] - o[1]) * (x[1] - o[1]) + (x[2] - o[2]) * (x[2] - o[2]);
    double s = o[3] > 0 ? d2 / o[3] : d2 > 0 ? INFINITY : 0;
    if (n) s += MU_NORMAL * (1.0 - (n[0] * o[4] + n[1] * o[5] + n[2] * o[6]));
    return s;
}

/* Point i's normal as doubles into n; returns n, or NULL without normals. */
static const double *normal_of(const rs__relax *R, size_t i, double n[3])
{
    if (!R->nrm) return NULL;
    const float *m = &R->nrm[3 * i];
    n[0] = m[0], n[1] = m[1], n[2] = m[2];
    return n;
}

/* One pass over the points for every per-cluster sum of a round: S_c's area A_c (sum of r^2 / k) and
 * weight mass M_c, the area-weighted centroid (relative to the cluster's first point seen, for
 * precision far from the origin) and the normal sum; each sum takes the same terms in the same order
 * as a pass of its own would. */
void rs__relax_centres(rs__relax *R)
{
    size_t nc = R->count, filled = 0;
    double *area = R->mass, *wmass = R->mass + nc, total = 0;
    memset(R->cell, 0, RS__RELAX_CELL * nc * sizeof *R->cell);
    memset(R->cnrm, 0, 3 * nc * sizeof *R->cnrm);
    memset(R->mass, 0, 2 * nc * sizeof *R->mass);
    for (size_t c = 0; c < nc; c++) R->anchor[c] = UINT32_MAX;
    for (size_t i = 0; i < R->core; i++) {
        uint32_t c = R->label[i];
        double *cell = &R->cell[RS__RELAX_CELL * (size_t)c];
        if (R->anchor[c] == UINT32_MAX) R->anchor[c] = (uint32_t)i;
        /* The point's terms loaded before the stores (these may alias the inputs for the compiler). */
        const double *o = &R->xyz[3 * (size_t)R->anchor[c]], *x = &R->xyz[3 * i];
        double r2 = (double)R->r[i] * R->r[i], a = r2 > 0 ? r2 : 1e-300, wi = R->w[i];
        double t0 = a * (x[0] - o[0]), t1 = a * (x[1] - o[1]), t2 = a * (x[2] - o[2]);
        cell[3] += r2 / (double)R->k;
        wmass[c] += wi;
        total += wi;
        cell[0] += t0, cell[1] += t1, cell[2] += t2;
        area[c] += a;
        if (R->nrm) {
            const float *n = &R->nrm[3 * i];
            float n0 = n[0], n1 = n[1], n2 = n[2];
            float *m = &R->cnrm[3 * (size_t)c];
            m[0] += n0, m[1] += n1, m[2] += n2;
        }
    }
    /* S_c = A_c (M / M_c)^BETA, M the mean mass of the clusters that have any. */
    for (size_t c = 0; c < nc; c++) filled += wmass[c] > 0;
    double mean = filled ? total / (double)filled : 0;
    for (size_t c = 0; c < nc; c++)
        if (wmass[c] > 0) R->cell[RS__RELAX_CELL * c + 3] *= pow(mean / wmass[c], BETA);
    for (size_t c = 0; c < nc; c++) {
        if (R->anchor[c] == UINT32_MAX) continue;
        double *cell = &R->cell[RS__RELAX_CELL * c];
        const double *o = &R->xyz[3 * (size_t)R->anchor[c]];
        for (int d = 0; d < 3; d++) cell[d] = o[d] + cell[d] / area[c];
        float *m = &R->cnrm[3 * c];
        double len = sqrt((double)m[0] * m[0] + (double)m[1] * m[1] + (double)m[2] * m[2]);
        for (int d = 0; d < 3 && len > 0; d++) m[d] = (float)(m[d] / len);
        for (int d = 0; d < 3; d++) cell[4 + d] = m[d];
    }
    /* The anchors: each cluster's member of least cost (ties: the lower index). */
    double *least = R->mass;
    for (size_t c = 0; c < nc; c++) least[c] = INFINITY;
    for (size_t i = 0; i < R->core; i++) {
        uint32_t c = R->label[i];
        double nd[3];
        double s = cost_at(R, &R->xyz[3 * i], normal_of(R, i, nd), c);
        if (s < least[c]) least[c] = s, R->anchor[c] = (uint32_t)i;
    }
}

void rs__relax_assign(const rs__relax *R, size_t b, size_t e)
{
    for (size_t i = b; i < e; i++) {
        uint32_t own = R->label[i], best = own;
        if (R->anchor[own] == i) {
            R->next[i] = own;
            continue;
        }
        double nd[3];
        const double *x = &R->xyz[3 * i], *n = normal_of(R, i, nd);
        double bc = 0;   /* own's cost, computed once another cluster is met (alone, own stays) */
        const uint32_t *row = &R->nbr[i * R->k];
        /* Each cluster's cost once: a row's neighbours share a few clusters (2.6 distinct in 15 on the
         * 1M scene), and a cluster costed before lost then and loses again (bc only falls, and on a
         * tie best only falls), so skipping it leaves the same argmin. Own is the list's first entry,
         * tested with the others without a branch: half a row's entries are of another cluster, in
         * no order, and a branch on own alone mispredicted (bench/history.md, 2026-12-22 fourth). */
        uint32_t tried[RS__KNN_MAX];
        size_t ntried = 1;
        tried[0] = own;
        for (size_t a = 1; a < R->k; a++) {
            uint32_t j = row[a];
            if (j >= R->core) continue;   /* a halo point: in no cluster of this tile */
            if (R->cls && R->cls[j] != R->cls[i]) continue;   /* a cluster of another class */
            uint32_t c = R->label[j];
            int again = 0;
            for (size_t t = 0; t < ntried; t++) again |= tried[t] == c;
            if (again) continue;
            if (ntried == 1) bc = cost_at(R, x, n, own);
            tried[ntried++] = c;
            double s = cost_at(R, x, n, c);
            if (s < bc || (s == bc && c < best)) bc = s, best = c;
        }
        R->next[i] = best;
    }
}

void rs__relax_order(const rs__relax *R, uint32_t *order, uint32_t *starts)
{
    memset(starts, 0, (R->count + 1) * sizeof *starts);
    for (size_t i = 0; i < R->core; i++) starts[R->label[i] + 1]++;
    for (size_t c = 0; c < R->count; c++) starts[c + 1] += starts[c];
    /* order[] as a scatter by label, ascending point index within a cluster; starts[c] is used as the
     * cursor and restored after. */
    for (size_t i = 0; i < R->core; i++) order[starts[R->label[i]]++] = (uint32_t)i;
    for (size_t c = R->count; c > 0; c--) starts[c] = starts[c - 1];
    starts[0] = 0;
}

void rs__relax_keep(rs__relax *R)
{
    uint32_t *stay = R->anchor;   /* reused (count entries): the anchors are spent */
    double *members = R->mass;    /* reused likewise */
    memset(stay, 0, R->count * sizeof *stay);
    memset(members, 0, R->count * sizeof *members);
    for (size_t i = 0; i < R->core; i++) {
        members[R->label[i]] += 1;
        if (R->next[i] == R->label[i]) stay[R->label[i]]++;
    }
    for (size_t i = 0; i < R->core; i++) {
        uint32_t c = R->label[i];
        if (stay[c] < RS_MIN((double)MIN_KEEP, members[c])) R->next[i] = c;
    }
}
