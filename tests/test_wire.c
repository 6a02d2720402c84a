/* test_wire.c - a distributed run's records (stream/stream_wire.c): a tile result and the partition's
 * metadata come back field for field; every prefix of a record, a changed byte, another tile's or
 * another partition's record are refused, leaving nothing allocated. */
#include "stream/stream_run.h"
#include "test.h"

#define STRIDE 12   /* attribute rows of the made-up result: a double and a float */

/* A result with every kind of field filled: 2 final splats with attribute rows, 2 border clusters,
 * a band of 5 points with rows, 3 adjacent tiles, times and counts. */
static int make_result(rs__tile_result *r)
{
    memset(r, 0, sizeof *r);
    r->splat_count = 2;
    r->splats = calloc(2, sizeof *r->splats);
    r->border_count = 2;
    r->border = calloc(2, sizeof *r->border);
    r->splat_attr = malloc(2 * STRIDE);
    if (!r->splats || !r->border || !r->splat_attr || rs__band_alloc(&r->band, 5, STRIDE) < 0) return -1;
    for (size_t i = 0; i < 2 * STRIDE; i++) r->splat_attr[i] = (unsigned char)(7 * i + 1);
    for (size_t i = 0; i < 5 * STRIDE; i++) r->band.attr[i] = (unsigned char)(3 * i + 2);
    for (size_t i = 0; i < 2; i++) {
        r->splats[i].center[0] = 1.5 + (double)i, r->splats[i].radius = 0.25f, r->splats[i].point_count = 7 + (uint32_t)i;
        rs__bclus *c = &r->border[i];
        if (rs__bclus_alloc(c, 3 + (uint32_t)i, 1 + (uint32_t)i) < 0) return -1;
        for (uint32_t a = 0; a < c->n; a++) {
            c->tile[a] = 4, c->bidx[a] = a;
            for (int d = 0; d < 3; d++) c->mpos[3 * a + d] = 0.1 * a + d, c->mnrm[3 * a + d] = (float)d;
        }
        for (uint32_t a = 0; a < c->touch_n; a++) c->touch[a] = 5 + a;
        c->tentative = r->splats[i];
        c->has_tentative = (int)i;
        c->seq = 40 + i;
    }
    for (size_t i = 0; i < 5; i++) {
        for (int d = 0; d < 3; d++) r->band.xyz[3 * i + d] = 1e6 + (double)i / 3 + d, r->band.nrm[3 * i + d] = 0.5f;
        r->band.h[i] = 0.01f * (float)i, r->band.rk[i] = 0.02f * (float)i;
    }
    r->adj_count = 3;
    r->adj = malloc(3 * sizeof *r->adj);
    if (!r->adj) return -1;
    r->adj[0] = 3, r->adj[1] = 5, r->adj[2] = 6;
    r->times.differential = 1.25, r->times.iteration = 0.5, r->times.clustering = 0.75;
    r->core = 1000, r->halo = 200, r->reach_violations = 1, r->halo_width = 0.125;
    return 0;
}

static void test_tile_round_trip(void)
{
    rs__tile_result a, b;
    rs__wire w = {0};
    ASSERT_EQ(make_result(&a), 0);
    ASSERT_EQ(rs__wire_put_tile(&w, &a, 4, 0x1234, STRIDE), 0);
    ASSERT_EQ(rs__wire_get_tile(&b, w.p, w.n, 4, 0x1234, 8, STRIDE), 0);
    ASSERT_EQ(b.done, 1);
    ASSERT_EQ(b.splat_count, 2);
    ASSERT_TRUE(!memcmp(a.splats, b.splats, 2 * sizeof *a.splats));
    ASSERT_EQ(b.border_count, 2);
    for (size_t i = 0; i < 2; i++) {
        const rs__bclus *x = &a.border[i], *y = &b.border[i];
        ASSERT_EQ(y->n, x->n);
        ASSERT_EQ(y->touch_n, x->touch_n);
        ASSERT_EQ(y->has_tentative, x->has_tentative);
        ASSERT_EQ(y->seq, x->seq);
        ASSERT_TRUE(!memcmp(&x->tentative, &y->tentative, sizeof x->tentative));
        ASSERT_TRUE(!memcmp(x->mpos, y->mpos, rs__bclus_block_bytes(x)));
        ASSERT_EQ(y->touch[y->touch_n - 1], 5 + i);
    }
    ASSERT_EQ(b.band.n, 5);
    ASSERT_TRUE(!memcmp(a.band.xyz, b.band.xyz, 15 * sizeof(double)));
    ASSERT_TRUE(!memcmp(a.band.nrm, b.band.nrm, 15 * sizeof(float)));
    ASSERT_TRUE(!memcmp(a.band.h, b.band.h, 5 * sizeof(float)) && !memcmp(a.band.rk, b.band.rk, 5 * sizeof(float)));
    ASSERT_TRUE(b.splat_attr && !memcmp(a.splat_attr, b.splat_attr, 2 * STRIDE));
    ASSERT_TRUE(b.band.attr && !memcmp(a.band.attr, b.band.attr, 5 * STRIDE));
    ASSERT_EQ(b.adj_count, 3);
    ASSERT_EQ(b.adj[2], 6);
    ASSERT_TRUE(!memcmp(&a.times, &b.times, sizeof a.times));
    ASSERT_EQ(b.core, 1000);
    ASSERT_EQ(b.halo, 200);
    ASSERT_EQ(b.reach_violations, 1);
    ASSERT_TRUE(b.halo_width == 0.125);
    rs__tile_result_free(&b);
    /* every prefix, another tile, another partition, a tile index beyond the grid, a changed byte */
    for (size_t n = 0; n < w.n; n++) {
        ASSERT_TRUE(rs__wire_get_tile(&b, w.p, n, 4, 0x1234, 8, STRIDE) < 0);
        ASSERT_TRUE(!b.splats && !b.border && !b.band.xyz && !b.adj && !b.splat_attr && !b.band.attr);
    }
    ASSERT_TRUE(rs__wire_get_tile(&b, w.p, w.n, 3, 0x1234, 8, STRIDE) < 0);
    ASSERT_TRUE(rs__wire_get_tile(&b, w.p, w.n, 4, 0x1235, 8, STRIDE) < 0);
    ASSERT_TRUE(rs__wire_get_tile(&b, w.p, w.n, 4, 0x1234, 6, STRIDE) < 0);
    for (size_t i = 0; i < w.n; i += 5) {
        w.p[i] ^= 0x10;
        ASSERT_TRUE(rs__wire_get_tile(&b, w.p, w.n, 4, 0x1234, 8, STRIDE) < 0);
        w.p[i] ^= 0x10;
    }
    rs__tile_result_free(&a);
    rs__wire_free(&w);
}

/* A partition of 4096 points of a plane into tiles of at most 1000, with made-up streams. */
static int make_part(rs__run *R)
{
    memset(R, 0, sizeof *R);
    rs__part *p = &R->part;
    double *xyz = malloc(4096 * 3 * sizeof *xyz);
    if (!xyz) return -1;
    for (size_t i = 0; i < 4096; i++) xyz[3 * i] = (double)(i % 64), xyz[3 * i + 1] = (double)(i / 64), xyz[3 * i + 2] = 0;
    p->bbox = rs__box_empty();
    rs__box_add(&p->bbox, xyz, 4096);
    p->points = 4096, p->with_normals = 1, p->weight_floor = 0.5, p->shell_width = 2.5;
    int rc = rs__grid_build(&p->grid, &p->bbox, xyz, 4096, 1.0, 1000, NULL);
    free(xyz);
    size_t tiles = p->grid.tile_count;
    p->smaps = calloc(tiles, sizeof *p->smaps);
    p->streams = calloc(2 * tiles, sizeof *p->streams);
    p->tile_mass = calloc(tiles, sizeof *p->tile_mass);
    if (rc < 0 || !p->smaps || !p->streams || !p->tile_mass) return -1;
    for (size_t t = 0; t < tiles; t++) {
        if (rs__rmap_init(&p->smaps[t], rs__grid_box(&p->grid, (uint32_t)t), 8) < 0) return -1;
        p->smaps[t].r[t % p->smaps[t].cells] = 0.75f;
        p->tile_mass[t] = 1.0 + (double)t;
        rs__pstream *s = &p->streams[2 * t + t % 2];
        s->chunks = calloc(2, sizeof *s->chunks);
        if (!s->chunks) return -1;
        s->chunk_count = s->chunk_cap = 2;
        s->chunks[0] = (rs__chunk){100 * t, 50, 30}, s->chunks[1] = (rs__chunk){100 * t + 50, 40, 12};
        s->points = 42;
    }
    R->tile_points = 1000;
    return 0;
}

static void test_part_round_trip(void)
{
    rs__run a, b;
    rs__wire w = {0};
    rs__wire_info ia = {0x77, 1000, 1.5, 3, 1, "ply"}, ib;
    ASSERT_EQ(make_part(&a), 0);
    size_t tiles = a.part.grid.tile_count;
    ASSERT_TRUE(tiles >= 4);
    ASSERT_EQ(rs__wire_put_part(&w, &a, &ia), 0);
    memset(&b, 0, sizeof b);
    ASSERT_EQ(rs__wire_get_part(&b, &ib, w.p, w.n), 0);
    ASSERT_TRUE(!memcmp(&ia, &ib, sizeof ia));
    ASSERT_EQ(b.part.points, 4096);
    ASSERT_EQ(b.part.with_normals, 1);
    ASSERT_TRUE(b.part.weight_floor == 0.5 && b.part.shell_width == 2.5);
    ASSERT_TRUE(!memcmp(&a.part.bbox, &b.part.bbox, sizeof a.part.bbox));
    ASSERT_EQ(b.part.grid.tile_count, tiles);
    ASSERT_EQ(b.part.grid.node_count, a.part.grid.node_count);
    ASSERT_TRUE(!memcmp(a.part.grid.nodes, b.part.grid.nodes, a.part.grid.node_count * sizeof *a.part.grid.nodes));
    ASSERT_TRUE(!memcmp(a.part.grid.tile_node, b.part.grid.tile_node, tiles * sizeof *a.part.grid.tile_node));
    double q[3] = {10.5, 40.5, 0};
    ASSERT_EQ(rs__grid_locate(&b.part.grid, q), rs__grid_locate(&a.part.grid, q));
    for (size_t t = 0; t < tiles; t++) {
        ASSERT_EQ(b.part.smaps[t].cells, a.part.smaps[t].cells);
        ASSERT_TRUE(!memcmp(a.part.smaps[t].r, b.part.smaps[t].r, a.part.smaps[t].cells * sizeof(float)));
        ASSERT_TRUE(b.part.smaps[t].cell == a.part.smaps[t].cell && b.part.tile_mass[t] == a.part.tile_mass[t]);
        for (size_t s = 2 * t; s < 2 * t + 2; s++) {
            ASSERT_EQ(b.part.streams[s].points, a.part.streams[s].points);
            ASSERT_EQ(b.part.streams[s].chunk_count, a.part.streams[s].chunk_count);
            if (a.part.streams[s].chunk_count)
                ASSERT_TRUE(!memcmp(a.part.streams[s].chunks, b.part.streams[s].chunks, 2 * sizeof(rs__chunk)));
        }
    }
    rs__part_free(&b.part);
    for (size_t n = 0; n < w.n; n += 3) {
        memset(&b, 0, sizeof b);
        ASSERT_TRUE(rs__wire_get_part(&b, &ib, w.p, n) < 0);
        rs__part_free(&b.part);
    }
    w.p[w.n / 2] ^= 1;
    memset(&b, 0, sizeof b);
    ASSERT_TRUE(rs__wire_get_part(&b, &ib, w.p, w.n) < 0);
    rs__part_free(&b.part);
    rs__part_free(&a.part);
    rs__wire_free(&w);
}

/* A parallel partition's pieces: two ranks' chunk lists (the same made-up streams, files of 5000 and
 * 7000 bytes) merge stream by stream in rank order, the second's offsets moved past the first file;
 * the sizes survive the record; a damaged piece, one of another grid and a chunk past its file are
 * refused. */
static void test_pieces_merge(void)
{
    rs__run a, b;
    rs__wire p0 = {0}, p1 = {0}, rec = {0};
    ASSERT_EQ(make_part(&a), 0);
    size_t tiles = a.part.grid.tile_count;
    ASSERT_TRUE(100 * tiles + 90 <= 5000);
    ASSERT_EQ(rs__wire_put_piece(&p0, &a.part, 5000), 0);
    ASSERT_EQ(rs__wire_put_piece(&p1, &a.part, 7000), 0);
    ASSERT_EQ(make_part(&b), 0);
    const void *data[2] = {p0.p, p1.p};
    size_t sizes[2] = {p0.n, p1.n};
    ASSERT_EQ(rs__wire_merge_pieces(&b.part, data, sizes, 2), 0);
    ASSERT_EQ(b.part.file_count, 2);
    ASSERT_TRUE(b.part.file_sizes[0] == 5000 && b.part.file_sizes[1] == 7000);
    for (size_t s = 0; s < 2 * tiles; s++) {
        const rs__pstream *x = &a.part.streams[s], *y = &b.part.streams[s];
        ASSERT_EQ(y->chunk_count, 2 * x->chunk_count);
        ASSERT_EQ(y->points, 2 * x->points);
        for (size_t c = 0; c < x->chunk_count; c++) {
            ASSERT_TRUE(!memcmp(&y->chunks[c], &x->chunks[c], sizeof x->chunks[c]));
            ASSERT_EQ(y->chunks[x->chunk_count + c].offset, x->chunks[c].offset + 5000);
            ASSERT_EQ(y->chunks[x->chunk_count + c].count, x->chunks[c].count);
        }
    }
    rs__wire_info ia = {0x78, 1000, 1.5, 3, 1, "las"}, ib;
    ASSERT_EQ(rs__wire_put_part(&rec, &b, &ia), 0);
    rs__run c;
    memset(&c, 0, sizeof c);
    ASSERT_EQ(rs__wire_get_part(&c, &ib, rec.p, rec.n), 0);
    ASSERT_TRUE(c.part.file_count == 2 && c.part.file_sizes[0] == 5000 && c.part.file_sizes[1] == 7000);
    rs__part_free(&c.part);
    p1.p[p1.n / 2] ^= 1;   /* damaged */
    ASSERT_TRUE(rs__wire_merge_pieces(&b.part, data, sizes, 2) < 0);
    p1.p[p1.n / 2] ^= 1;
    sizes[1] = p1.n - 1;   /* cut short */
    ASSERT_TRUE(rs__wire_merge_pieces(&b.part, data, sizes, 2) < 0);
    sizes[1] = p1.n;
    rs__wire_free(&p1);
    ASSERT_EQ(rs__wire_put_piece(&p1, &a.part, 100), 0);   /* its chunks lie past its file's end */
    data[1] = p1.p, sizes[1] = p1.n;
    ASSERT_TRUE(rs__wire_merge_pieces(&b.part, data, sizes, 2) < 0);
    rs__part_free(&b.part);
    memset(&b, 0, sizeof b);
    b.part.grid.tile_count = tiles + 1;   /* another grid: more streams than the pieces hold */
    b.part.streams = calloc(2 * (tiles + 1), sizeof *b.part.streams);
    ASSERT_TRUE(b.part.streams != NULL);
    ASSERT_TRUE(rs__wire_merge_pieces(&b.part, data, sizes, 1) < 0);
    free(b.part.streams);
    free(b.part.file_sizes);
    rs__part_free(&a.part);
    rs__wire_free(&p0), rs__wire_free(&p1), rs__wire_free(&rec);
}

int main(int argc, char **argv)
{
    RUN_TEST(test_tile_round_trip);
    RUN_TEST(test_part_round_trip);
    RUN_TEST(test_pieces_merge);
    return rs_test_finish(argv[0]);
}
