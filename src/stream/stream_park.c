/* stream_park.c - parking of a streaming run, on the loop thread.
 * A committed tile's band waits for the commits of its uncommitted neighbours, which in depth-first
 * order may be far off: the open front is a cut through the cloud and grows with it. Bands that no
 * commit within PARK_AHEAD needs wait in the tile file instead (zstd, written by the loop thread),
 * and come back when a commit may read them. Parking moves bytes only, so the output is the same.
 * The parking state (rs__park: per tile, where its band and its parcels of pending clusters are in
 * the tile file) is this file's. */
#include <stdlib.h>
#include <string.h>

#include "stream/stream_run.h"

#define PARK_AHEAD 2               /* bands a commit this near may read stay in memory */
#define PARK_MIN 64                /* smaller bands are not worth a write */
#define BAND_POINT_BYTES (3 * sizeof(double) + 6 * sizeof(float))   /* and the attribute row */

/* Fail the run for a parking read or write that returned rc < 0 (the message names the tile file). */
static int park_fail(rs__run *R, int rc, int writing)
{
    return rs__run_fail(R, rc, rc == RS_ENOMEM ? "out of memory"
                           : rc == RS_EIO  ? rs__spill_error(R->part.tiles_spill)
                           : writing       ? "cannot write the temporary tile file"
                                           : "cannot read back the temporary tile file");
}

/* Room for bytes in the parking buffer. */
static int park_reserve(rs__park *P, size_t bytes)
{
    return rs__grow((void **)&P->buf, &P->cap, bytes, 1);
}

/* Write the band of committed tile x to the tile file (once: a band does not change after its
 * tile's commit) and free its arrays. */
static int band_park(rs__run *R, uint32_t x)
{
    rs__band *b = &R->tiles.res[x].band;
    rs__park_tile *pt = &R->park.tiles[x];
    size_t n = b->n, stride = R->part.attr.stride, bytes = n * (BAND_POINT_BYTES + stride);
    if (!pt->stored) {
        RS_TRY(park_reserve(&R->park, bytes));
        unsigned char *m = R->park.buf;
        memcpy(m, b->xyz, n * 3 * sizeof(double)), m += n * 3 * sizeof(double);
        memcpy(m, b->nrm, n * 3 * sizeof(float)), m += n * 3 * sizeof(float);
        memcpy(m, b->h, n * sizeof(float)), m += n * sizeof(float);
        memcpy(m, b->rk, n * sizeof(float)), m += n * sizeof(float);
        memcpy(m, b->w, n * sizeof(float)), m += n * sizeof(float);
        if (stride) memcpy(m, b->attr, n * stride);
        int rc = rs__spill_put(R->part.tiles_spill, &R->park.coder, R->park.buf, bytes, &pt->band);
        if (rc < 0) return park_fail(R, rc, 1);
        pt->stored = 1;
    }
    rs__band_free(b);
    b->n = n;
    pt->parked = 1;
    R->dg.parked_bands++;
    return 0;
}

int rs__park_band_load(rs__run *R, uint32_t x)
{
    rs__band *b = &R->tiles.res[x].band;
    rs__park_tile *pt = &R->park.tiles[x];
    if (!pt->parked) return 0;
    size_t n = b->n, stride = R->part.attr.stride;
    RS_TRY(park_reserve(&R->park, n * (BAND_POINT_BYTES + stride)));
    int rc = rs__spill_get(R->part.tiles_spill, &R->park.coder, &pt->band, R->park.buf);
    if (rc < 0) return park_fail(R, rc, 0);
    RS_TRY(rs__band_alloc(b, n, stride));   /* on failure rs__band_free frees */
    const unsigned char *m = R->park.buf;
    memcpy(b->xyz, m, n * 3 * sizeof(double)), m += n * 3 * sizeof(double);
    memcpy(b->nrm, m, n * 3 * sizeof(float)), m += n * 3 * sizeof(float);
    memcpy(b->h, m, n * sizeof(float)), m += n * sizeof(float);
    memcpy(b->rk, m, n * sizeof(float)), m += n * sizeof(float);
    memcpy(b->w, m, n * sizeof(float)), m += n * sizeof(float);
    if (stride) memcpy(b->attr, m, n * stride);
    pt->parked = 0;
    return 0;
}

void rs__park_forget_band(rs__park *P, uint32_t x)
{
    P->tiles[x].parked = P->tiles[x].stored = 0;
}

/* After a commit: park the bands whose nearest uncommitted neighbour is more than PARK_AHEAD commits
 * away and that no pending cluster gathered within PARK_AHEAD has members in. */
static int park_far_bands(rs__run *R)
{
    size_t limit = R->commit.next + PARK_AHEAD;
    for (size_t c = 0; c < R->commit.pending_count; c++) {
        const rs__bclus *b = &R->commit.pending[c];
        if (b->touch_n && b->touch[0] <= limit)
            for (uint32_t a = 0; a < b->n; a++) R->park.tiles[b->tile[a]].near_stamp = R->commit.next;
    }
    for (size_t x = R->commit.band_lo; x < R->commit.next; x++) {
        const rs__tile_result *r = &R->tiles.res[x];
        if (!r->band.xyz || r->band.n < PARK_MIN || R->park.tiles[x].near_stamp == R->commit.next) continue;
        size_t need = SIZE_MAX;
        for (size_t i = 0; i < r->adj_count && need == SIZE_MAX; i++)
            if (r->adj[i] >= R->commit.next) need = r->adj[i];
        if (need == SIZE_MAX || need > limit) RS_TRY(band_park(R, (uint32_t)x));
    }
    return 0;
}

/* Pending clusters wait the same way: those whose first touched tile (the commit that gathers them)
 * is more than PARK_AHEAD commits away go to the tile file in one parcel per destination tile and
 * per commit, out of the pending list, and come back at that tile's commit. Their members keep
 * pinning their bands. The pending list stays in entry order (seq), so the re-split sees the same
 * order as without parking. */
typedef struct park_head {     /* a parked cluster in a parcel, followed by its member block */
    uint32_t n, touch_n;
    int has_tentative;
    uint64_t seq;
    rs_splat tentative;
} park_head;

/* Write the pending clusters [b, e) of ids (indices into R->commit.pending, all with first touch dest) as
 * one parcel of tile dest. */
static int parcel_write(rs__run *R, const uint32_t *ids, size_t b, size_t e, uint32_t dest)
{
    size_t bytes = 0;
    for (size_t i = b; i < e; i++) bytes += sizeof(park_head) + rs__bclus_block_bytes(&R->commit.pending[ids[i]]);
    RS_TRY(park_reserve(&R->park, bytes));
    unsigned char *m = R->park.buf;
    for (size_t i = b; i < e; i++) {
        const rs__bclus *c = &R->commit.pending[ids[i]];
        park_head h;
        memset(&h, 0, sizeof h);
        h.n = c->n, h.touch_n = c->touch_n, h.has_tentative = c->has_tentative, h.seq = c->seq;
        h.tentative = c->tentative;
        memcpy(m, &h, sizeof h), m += sizeof h;
        memcpy(m, c->mpos, rs__bclus_block_bytes(c)), m += rs__bclus_block_bytes(c);
    }
    rs__park_tile *pt = &R->park.tiles[dest];
    RS_TRY(rs__grow((void **)&pt->parcels, &pt->parcel_cap, pt->parcel_count + 1, sizeof *pt->parcels));
    int rc = rs__spill_put(R->part.tiles_spill, &R->park.coder, R->park.buf, bytes, &pt->parcels[pt->parcel_count]);
    if (rc < 0) return park_fail(R, rc, 1);
    pt->parcel_count++;
    R->dg.parked_clusters += e - b;
    return 0;
}

typedef struct far_id {        /* a pending cluster to park: its index and destination tile */
    uint32_t dest, id;
} far_id;

static int cmp_far(const void *a, const void *b)
{
    const far_id *x = a, *y = b;
    if (x->dest != y->dest) return x->dest < y->dest ? -1 : 1;
    return (x->id > y->id) - (x->id < y->id);
}

#define PARCEL_MAX ((size_t)1 << 22)   /* bytes of one parcel, at most about (the parking buffer) */

/* After a commit: park the pending clusters that wait for a tile more than PARK_AHEAD commits away,
 * grouped by that tile in seq order (pending indices ascend with seq), PARCEL_MAX bytes a parcel. */
static int park_far_clusters(rs__run *R)
{
    size_t far = 0, limit = R->commit.next + PARK_AHEAD;
    for (size_t i = 0; i < R->commit.pending_count; i++) far += R->commit.pending[i].touch_n && R->commit.pending[i].touch[0] > limit;
    if (far < PARK_MIN) return 0;
    far_id *f = rs__malloc_array(far, sizeof *f);
    uint32_t *ids = rs__malloc_array(far, sizeof *ids);
    int rc = f && ids ? 0 : RS_ENOMEM;
    size_t k = 0;
    for (size_t i = 0; rc == 0 && i < R->commit.pending_count; i++)
        if (R->commit.pending[i].touch_n && R->commit.pending[i].touch[0] > limit) f[k].dest = R->commit.pending[i].touch[0], f[k++].id = (uint32_t)i;
    if (rc == 0) qsort(f, far, sizeof *f, cmp_far);
    for (size_t i = 0; rc == 0 && i < far; i++) ids[i] = f[i].id;
    for (size_t b = 0, e; rc == 0 && b < far; b = e) {
        size_t bytes = sizeof(park_head) + rs__bclus_block_bytes(&R->commit.pending[ids[b]]);
        for (e = b + 1; e < far && f[e].dest == f[b].dest && bytes < PARCEL_MAX; e++)
            bytes += sizeof(park_head) + rs__bclus_block_bytes(&R->commit.pending[ids[e]]);
        rc = parcel_write(R, ids, b, e, f[b].dest);
    }
    if (rc == 0) {   /* out of the list, order kept */
        for (size_t i = 0; i < far; i++) {
            rs__bclus_free(&R->commit.pending[ids[i]]);
            R->commit.pending[ids[i]].n = UINT32_MAX;
        }
        size_t keep = 0;
        for (size_t i = 0; i < R->commit.pending_count; i++)
            if (R->commit.pending[i].n != UINT32_MAX) R->commit.pending[keep++] = R->commit.pending[i];
        R->commit.pending_count = keep;
    }
    free(f);
    free(ids);
    return rc;
}

static int cmp_seq(const void *a, const void *b)
{
    uint64_t x = ((const rs__bclus *)a)->seq, y = ((const rs__bclus *)b)->seq;
    return (x > y) - (x < y);
}

int rs__park_parcels_load(rs__run *R, uint32_t t)
{
    rs__park_tile *pt = &R->park.tiles[t];
    for (size_t p = 0; p < pt->parcel_count; p++) {
        const rs__chunk *ch = &pt->parcels[p];
        RS_TRY(park_reserve(&R->park, ch->count));
        int rc = rs__spill_get(R->part.tiles_spill, &R->park.coder, ch, R->park.buf);
        if (rc < 0) return park_fail(R, rc, 0);
        for (const unsigned char *m = R->park.buf, *end = m + ch->count; m < end;) {
            park_head h;
            if ((size_t)(end - m) < sizeof h) return park_fail(R, RS_EFORMAT, 0);
            memcpy(&h, m, sizeof h), m += sizeof h;
            rs__bclus probe = {.n = h.n, .touch_n = h.touch_n};
            if (h.n == 0 || (size_t)(end - m) < rs__bclus_block_bytes(&probe)) return park_fail(R, RS_EFORMAT, 0);
            RS_TRY(rs__grow((void **)&R->commit.pending, &R->commit.pending_cap, R->commit.pending_count + 1, sizeof *R->commit.pending));
            rs__bclus *c = &R->commit.pending[R->commit.pending_count];
            RS_TRY(rs__bclus_alloc(c, h.n, h.touch_n));
            memcpy(c->mpos, m, rs__bclus_block_bytes(c)), m += rs__bclus_block_bytes(c);
            c->has_tentative = h.has_tentative, c->seq = h.seq, c->tentative = h.tentative;
            R->commit.pending_count++;
        }
    }
    if (pt->parcel_count) qsort(R->commit.pending, R->commit.pending_count, sizeof *R->commit.pending, cmp_seq);
    free(pt->parcels);
    pt->parcels = NULL, pt->parcel_count = pt->parcel_cap = 0;
    return 0;
}

int rs__park_far(rs__run *R)
{
    RS_TRY(park_far_bands(R));
    return park_far_clusters(R);
}

/* ---- parking state ------------------------------------------------------------------------------ */
int rs__park_init(rs__park *P, size_t tiles)
{
    memset(P, 0, sizeof *P);
    P->tiles = rs__calloc_array(tiles, sizeof *P->tiles);
    if (!P->tiles) return RS_ENOMEM;
    P->tile_count = tiles;
    return 0;
}

void rs__park_free(rs__park *P)
{
    for (size_t t = 0; P->tiles && t < P->tile_count; t++) free(P->tiles[t].parcels);
    free(P->tiles);
    rs__coder_free(&P->coder);
    free(P->buf);
    memset(P, 0, sizeof *P);
}
