/* stream_wire.c - a distributed run's records as bytes (stream_dist.c writes and reads them in the
 * work directory): the partition's metadata (what the tiles and the commits read of rs__part, with
 * the run's tile size) and a tile's result (every field of rs__tile_result). No I/O here. Values are
 * stored in the machine's own layout (the ranks of one run are one kind of machine), each record
 * opened by a magic, a version and the sizes of the structs copied whole, and closed by an FNV-1a
 * hash of everything before it, so a record from another build, cut short or damaged is refused. */
#include <stdlib.h>
#include <string.h>

#include "stream/stream_run.h"

#define WIRE_VERSION 4u   /* 2: the attribute schema, the splats' and the band's attribute rows; 3: tile files;
                             4: the band's weights */
static const char PART_MAGIC[8] = "RSPART\0\1", TILE_MAGIC[8] = "RSTILE\0\1", PIECE_MAGIC[8] = "RSPIECE\1";

/* ---- byte buffers ------------------------------------------------------------------------------- */
/* Append n bytes of v (a failed growth sticks: status, and nothing more is appended). */
static void put(rs__wire *w, const void *v, size_t n)
{
    if (w->status < 0 || n == 0) return;
    if (w->n + n < w->n || rs__grow((void **)&w->p, &w->cap, w->n + n, 1) < 0) {
        w->status = RS_ENOMEM;
        return;
    }
    memcpy(w->p + w->n, v, n);
    w->n += n;
}

static void put_u64(rs__wire *w, uint64_t v) { put(w, &v, sizeof v); }

/* An array of count elements of elem bytes: its count, then its bytes. */
static void put_array(rs__wire *w, const void *v, size_t count, size_t elem)
{
    put_u64(w, count);
    if (count && elem > SIZE_MAX / count) w->status = RS_ENOMEM;
    else put(w, v, count * elem);
}

static uint64_t fnv1a(const unsigned char *p, size_t n)
{
    uint64_t h = 1469598103934665603ull;
    for (size_t i = 0; i < n; i++) h = (h ^ p[i]) * 1099511628211ull;
    return h;
}

/* The version and the sizes of the structs stored whole, as a record's header holds them. */
#define HEADER_SIZES 7
static void header_sizes(uint32_t out[HEADER_SIZES])
{
    const uint32_t v[HEADER_SIZES] = {WIRE_VERSION, sizeof(rs_splat), sizeof(rs__gnode), sizeof(rs__chunk),
                                      sizeof(rs__box), sizeof(rs_stage_times), sizeof(rs_attr_schema)};
    memcpy(out, v, sizeof v);
}

/* The record's header: magic, version, the sizes of the structs stored whole. */
static void put_header(rs__wire *w, const char magic[8])
{
    put(w, magic, 8);
    uint32_t sizes[HEADER_SIZES];
    header_sizes(sizes);
    put(w, sizes, sizeof sizes);
}

/* Close the record with the hash of its bytes. */
static int put_end(rs__wire *w)
{
    if (w->status == 0) put_u64(w, fnv1a(w->p, w->n));
    return w->status;
}

void rs__wire_free(rs__wire *w)
{
    free(w->p);
    memset(w, 0, sizeof *w);
}

typedef struct reader {        /* a record being decoded */
    const unsigned char *p;
    size_t n, off;
    int bad;                   /* set by a read past the end: every later read fails too */
} reader;

static int get(reader *r, void *v, size_t n)
{
    if (r->bad || n > r->n - r->off) {
        r->bad = 1;
        if (n) memset(v, 0, n);
        return RS_EFORMAT;
    }
    memcpy(v, r->p + r->off, n);
    r->off += n;
    return 0;
}

static uint64_t get_u64(reader *r)
{
    uint64_t v = 0;
    get(r, &v, sizeof v);
    return v;
}

/* An array written by put_array into *out (malloc'd, NULL when empty), its count in *count; at most
 * max elements. */
static int get_array(reader *r, void **out, size_t *count, size_t elem, uint64_t max)
{
    uint64_t c = get_u64(r);
    *out = NULL, *count = 0;
    if (r->bad || c > max || c > (r->n - r->off) / elem) return r->bad = 1, RS_EFORMAT;
    if (c == 0) return 0;
    *out = rs__malloc_array((size_t)c, elem);
    if (!*out) return RS_ENOMEM;
    get(r, *out, (size_t)c * elem);
    *count = (size_t)c;
    return 0;
}

/* Check the hash at the end and the header; r then reads the body. */
static int open_record(reader *r, const void *data, size_t size, const char magic[8])
{
    r->p = data, r->n = size, r->off = 0, r->bad = 0;
    uint64_t h;
    if (size < 8 + HEADER_SIZES * sizeof(uint32_t) + sizeof h) return RS_EFORMAT;
    memcpy(&h, r->p + size - sizeof h, sizeof h);
    if (fnv1a(r->p, size - sizeof h) != h) return RS_EFORMAT;
    r->n = size - sizeof h;
    char m[8];
    uint32_t sizes[HEADER_SIZES], want[HEADER_SIZES];
    header_sizes(want);
    get(r, m, 8);
    get(r, sizes, sizeof sizes);
    return memcmp(m, magic, 8) || memcmp(sizes, want, sizeof sizes) ? RS_EFORMAT : 0;
}

/* ---- the partition's metadata -------------------------------------------------------------------- */
int rs__wire_put_part(rs__wire *w, const rs__run *R, const rs__wire_info *info)
{
    const rs__part *p = &R->part;
    size_t tiles = p->grid.tile_count;
    put_header(w, PART_MAGIC);
    put(w, info, sizeof *info);
    put_u64(w, (uint64_t)p->with_normals);
    put(w, &p->attr, sizeof p->attr);
    put_u64(w, p->points);
    put(w, &p->bbox, sizeof p->bbox);
    put_array(w, p->grid.nodes, p->grid.node_count, sizeof *p->grid.nodes);
    put_array(w, p->grid.tile_node, tiles, sizeof *p->grid.tile_node);
    put(w, &p->grid.bbox, sizeof p->grid.bbox);
    for (size_t t = 0; p->smaps && t < tiles; t++) {
        const rs__rmap *m = &p->smaps[t];
        put(w, &m->box, sizeof m->box);
        put(w, &m->cell, sizeof m->cell);
        put(w, m->dim, sizeof m->dim);
        put_array(w, m->r, m->cells, sizeof *m->r);
    }
    put_array(w, p->tile_mass, p->tile_mass ? tiles : 0, sizeof *p->tile_mass);
    put(w, &p->weight_floor, sizeof p->weight_floor);
    put(w, &p->shell_width, sizeof p->shell_width);
    for (size_t s = 0; p->streams && s < 2 * tiles; s++) {
        put_u64(w, p->streams[s].points);
        put_array(w, p->streams[s].chunks, p->streams[s].chunk_count, sizeof *p->streams[s].chunks);
    }
    put_array(w, p->file_sizes, p->file_count, sizeof *p->file_sizes);
    return put_end(w);
}

/* The smaps and streams of `tiles` tiles from r into p. */
static int get_part_tiles(reader *r, rs__part *p, size_t tiles)
{
    p->smaps = rs__calloc_array(tiles, sizeof *p->smaps);
    p->streams = rs__calloc_array(2 * tiles, sizeof *p->streams);
    if (!p->smaps || !p->streams) return RS_ENOMEM;
    for (size_t t = 0; t < tiles; t++) {
        rs__rmap *m = &p->smaps[t];
        get(r, &m->box, sizeof m->box);
        get(r, &m->cell, sizeof m->cell);
        get(r, m->dim, sizeof m->dim);
        RS_TRY(get_array(r, (void **)&m->r, &m->cells, sizeof *m->r, (uint64_t)1 << 32));
        if (r->bad || m->dim[0] < 1 || m->dim[1] < 1 || m->dim[2] < 1 ||
            (uint64_t)m->dim[0] * (uint64_t)m->dim[1] * (uint64_t)m->dim[2] != m->cells)
            return RS_EFORMAT;
    }
    size_t mass_count = 0;
    RS_TRY(get_array(r, (void **)&p->tile_mass, &mass_count, sizeof *p->tile_mass, tiles));
    if (mass_count != 0 && mass_count != tiles) return RS_EFORMAT;
    get(r, &p->weight_floor, sizeof p->weight_floor);
    get(r, &p->shell_width, sizeof p->shell_width);
    for (size_t s = 0; s < 2 * tiles; s++) {
        rs__pstream *st = &p->streams[s];
        st->points = get_u64(r);
        RS_TRY(get_array(r, (void **)&st->chunks, &st->chunk_count, sizeof *st->chunks, UINT64_MAX));
        st->chunk_cap = st->chunk_count;
        uint64_t sum = 0;
        for (size_t c = 0; c < st->chunk_count; c++) sum += st->chunks[c].count;
        if (sum != st->points) return RS_EFORMAT;
    }
    return r->bad ? RS_EFORMAT : 0;
}

/* The schema's count within RS_ATTR_MAX, every value inside the row, the names terminated. */
static int schema_valid(const rs_attr_schema *s)
{
    if (s->count > RS_ATTR_MAX || (s->count == 0) != (s->stride == 0) || s->stride > RS_ATTR_MAX * sizeof(double))
        return 0;
    for (unsigned i = 0; i < s->count; i++) {
        const rs_attr *a = &s->attr[i];
        size_t size = a->type == RS_ATTR_F64 ? sizeof(double) : sizeof(float);
        if ((a->type != RS_ATTR_F32 && a->type != RS_ATTR_F64) || (a->kind != RS_ATTR_MEAN && a->kind != RS_ATTR_MAJORITY) ||
            a->offset > s->stride || size > s->stride - a->offset || !memchr(a->name, 0, sizeof a->name))
            return 0;
    }
    return 1;
}

/* Every node's child and tile index in range, every tile's node a leaf of that tile. */
static int grid_valid(const rs__grid *g)
{
    if (g->tile_count && g->node_count == 0) return 0;
    for (size_t i = 0; i < g->node_count; i++) {
        const rs__gnode *n = &g->nodes[i];
        if (n->child >= 0 ? (size_t)n->child + 1 >= g->node_count || (size_t)n->child <= i || n->axis > 2
                          : n->tile < 0 || (size_t)n->tile >= g->tile_count)
            return 0;
    }
    for (size_t t = 0; t < g->tile_count; t++)
        if (g->tile_node[t] >= g->node_count || g->nodes[g->tile_node[t]].tile != (int32_t)t) return 0;
    return 1;
}

int rs__wire_get_part(rs__run *R, rs__wire_info *info, const void *data, size_t size)
{
    reader r;
    rs__part *p = &R->part;
    RS_TRY(open_record(&r, data, size, PART_MAGIC));
    get(&r, info, sizeof *info);
    info->input_format[sizeof info->input_format - 1] = 0;
    p->with_normals = get_u64(&r) != 0;
    get(&r, &p->attr, sizeof p->attr);
    if (r.bad || !schema_valid(&p->attr)) return RS_EFORMAT;
    p->points = get_u64(&r);
    get(&r, &p->bbox, sizeof p->bbox);
    RS_TRY(get_array(&r, (void **)&p->grid.nodes, &p->grid.node_count, sizeof *p->grid.nodes, (uint64_t)1 << 32));
    p->grid.node_cap = p->grid.node_count;
    RS_TRY(get_array(&r, (void **)&p->grid.tile_node, &p->grid.tile_count, sizeof *p->grid.tile_node, (uint64_t)1 << 31));
    p->grid.tile_cap = p->grid.tile_count;
    get(&r, &p->grid.bbox, sizeof p->grid.bbox);
    if (r.bad || !grid_valid(&p->grid)) return RS_EFORMAT;
    if (p->grid.tile_count) RS_TRY(get_part_tiles(&r, p, p->grid.tile_count));
    RS_TRY(get_array(&r, (void **)&p->file_sizes, &p->file_count, sizeof *p->file_sizes, (uint64_t)1 << 24));
    return r.bad || r.off != r.n ? RS_EFORMAT : 0;
}

/* ---- a rank's piece of a parallel partition ------------------------------------------------------- */
int rs__wire_put_piece(rs__wire *w, const rs__part *p, uint64_t file_size)
{
    size_t streams = 2 * p->grid.tile_count;
    put_header(w, PIECE_MAGIC);
    put_u64(w, file_size);
    put_u64(w, streams);
    for (size_t s = 0; s < streams; s++) {
        put_u64(w, p->streams[s].points);
        put_array(w, p->streams[s].chunks, p->streams[s].chunk_count, sizeof *p->streams[s].chunks);
    }
    return put_end(w);
}

/* Append the chunks of piece r (its offsets moved by base) to the streams of p; its file size. */
static int merge_piece(rs__part *p, const void *data, size_t size, uint64_t base, uint64_t *file_size)
{
    reader r;
    size_t streams = 2 * p->grid.tile_count;
    RS_TRY(open_record(&r, data, size, PIECE_MAGIC));
    *file_size = get_u64(&r);
    if (get_u64(&r) != streams) return RS_EFORMAT;
    for (size_t s = 0; s < streams && !r.bad; s++) {
        rs__pstream *st = &p->streams[s];
        uint64_t points = get_u64(&r), sum = 0, c = get_u64(&r);
        if (r.bad || c > (r.n - r.off) / sizeof(rs__chunk)) return RS_EFORMAT;
        if (rs__grow((void **)&st->chunks, &st->chunk_cap, st->chunk_count + (size_t)c, sizeof *st->chunks) < 0) return RS_ENOMEM;
        for (uint64_t k = 0; k < c; k++) {
            rs__chunk ch;
            get(&r, &ch, sizeof ch);
            if (ch.offset + ch.bytes > *file_size) return RS_EFORMAT;
            ch.offset += base;
            sum += ch.count;
            st->chunks[st->chunk_count++] = ch;
        }
        if (sum != points) return RS_EFORMAT;
        st->points += points;
    }
    return r.bad || r.off != r.n ? RS_EFORMAT : 0;
}

int rs__wire_merge_pieces(rs__part *p, const void *const *data, const size_t *sizes, size_t n)
{
    size_t streams = 2 * p->grid.tile_count;
    free(p->file_sizes);
    p->file_count = 0;
    p->file_sizes = rs__calloc_array(n, sizeof *p->file_sizes);
    if (!p->file_sizes) return RS_ENOMEM;
    p->file_count = n;
    for (size_t s = 0; s < streams; s++) free(p->streams[s].chunks);
    memset(p->streams, 0, streams * sizeof *p->streams);
    uint64_t base = 0;
    for (size_t i = 0; i < n; i++) {
        uint64_t file_size = 0;
        RS_TRY(merge_piece(p, data[i], sizes[i], base, &file_size));
        p->file_sizes[i] = file_size;
        base += file_size;
    }
    return 0;
}

/* ---- a tile's result ----------------------------------------------------------------------------- */
/* Every field of rs__tile_result but done and status (only a finished, successful tile is written)
 * and the band's kd-tree (built again on demand). */
int rs__wire_put_tile(rs__wire *w, const rs__tile_result *res, uint32_t tile, uint64_t run_id, size_t attr_stride)
{
    put_header(w, TILE_MAGIC);
    put_u64(w, run_id);
    put_u64(w, tile);
    put_array(w, res->splats, res->splat_count, sizeof *res->splats);
    put_u64(w, res->border_count);
    for (size_t i = 0; i < res->border_count; i++) {
        const rs__bclus *c = &res->border[i];
        uint64_t head[4] = {c->n, c->touch_n, (uint64_t)c->has_tentative, c->seq};
        put(w, head, sizeof head);
        put(w, &c->tentative, sizeof c->tentative);
        put(w, c->mpos, rs__bclus_block_bytes(c));
    }
    const rs__band *b = &res->band;
    size_t bn = b->xyz ? b->n : 0;
    put_u64(w, bn);
    put(w, b->xyz, bn * 3 * sizeof *b->xyz);
    put(w, b->nrm, bn * 3 * sizeof *b->nrm);
    put(w, b->h, bn * sizeof *b->h);
    put(w, b->rk, bn * sizeof *b->rk);
    put(w, b->w, bn * sizeof *b->w);
    /* the attribute rows (rs__part.attr): each array flagged, since a result may have none */
    int sa = attr_stride && res->splat_attr && res->splat_count, ba = attr_stride && b->attr && bn;
    put_u64(w, (uint64_t)sa);
    if (sa) put(w, res->splat_attr, res->splat_count * attr_stride);
    put_u64(w, (uint64_t)ba);
    if (ba) put(w, b->attr, bn * attr_stride);
    put_array(w, res->adj, res->adj_count, sizeof *res->adj);
    put(w, &res->times, sizeof res->times);
    uint64_t counts[3] = {res->core, res->halo, res->reach_violations};
    put(w, counts, sizeof counts);
    put(w, &res->halo_width, sizeof res->halo_width);
    return put_end(w);
}

/* The border clusters of a result from r into res (member tiles below `tiles`). */
static int get_border(reader *r, rs__tile_result *res, size_t tiles)
{
    uint64_t count = get_u64(r);
    if (r->bad || count > r->n - r->off) return RS_EFORMAT;
    if (count == 0) return 0;
    res->border = rs__calloc_array((size_t)count, sizeof *res->border);
    if (!res->border) return RS_ENOMEM;
    for (size_t i = 0; i < count; i++) {
        uint64_t head[4];
        get(r, head, sizeof head);
        if (r->bad || head[0] == 0 || head[0] > UINT32_MAX || head[1] > tiles) return RS_EFORMAT;
        rs__bclus *c = &res->border[i];
        rs__bclus probe = {.n = (uint32_t)head[0], .touch_n = (uint32_t)head[1]};
        if (rs__bclus_block_bytes(&probe) > r->n - r->off) return RS_EFORMAT;
        RS_TRY(rs__bclus_alloc(c, probe.n, probe.touch_n));
        res->border_count++;
        c->has_tentative = head[2] != 0, c->seq = head[3];
        get(r, &c->tentative, sizeof c->tentative);
        get(r, c->mpos, rs__bclus_block_bytes(c));
        for (uint32_t a = 0; a < c->n; a++)
            if (c->tile[a] >= tiles) return RS_EFORMAT;
        for (uint32_t a = 0; a < c->touch_n; a++)
            if (c->touch[a] >= tiles) return RS_EFORMAT;
    }
    return r->bad ? RS_EFORMAT : 0;
}

/* Attribute rows of count points (flagged by rs__wire_put_tile) from r into *out (malloc'd), if flagged. */
static int get_rows(reader *r, unsigned char **out, size_t count, size_t stride)
{
    uint64_t flag = get_u64(r);
    if (r->bad || flag > 1 || (flag && (!stride || !count || count > (r->n - r->off) / stride))) return RS_EFORMAT;
    if (!flag) return 0;
    if (!*out && !(*out = rs__malloc_array(count, stride))) return RS_ENOMEM;
    get(r, *out, count * stride);
    return r->bad ? RS_EFORMAT : 0;
}

int rs__wire_get_tile(rs__tile_result *res, const void *data, size_t size, uint32_t tile, uint64_t run_id,
                      size_t tiles, size_t attr_stride)
{
    reader r;
    memset(res, 0, sizeof *res);
    int rc = open_record(&r, data, size, TILE_MAGIC);
    if (rc == 0 && (get_u64(&r) != run_id || get_u64(&r) != tile)) rc = RS_EFORMAT;
    if (rc == 0) rc = get_array(&r, (void **)&res->splats, &res->splat_count, sizeof *res->splats, UINT64_MAX);
    if (rc == 0) rc = get_border(&r, res, tiles);
    uint64_t bn = rc == 0 ? get_u64(&r) : 0;
    if (rc == 0 && (r.bad || bn > (r.n - r.off) / (3 * sizeof(double)))) rc = RS_EFORMAT;
    if (rc == 0 && bn) rc = rs__band_alloc(&res->band, (size_t)bn, 0);   /* rows: get_rows below */
    if (rc == 0 && bn) {
        get(&r, res->band.xyz, (size_t)bn * 3 * sizeof *res->band.xyz);
        get(&r, res->band.nrm, (size_t)bn * 3 * sizeof *res->band.nrm);
        get(&r, res->band.h, (size_t)bn * sizeof *res->band.h);
        get(&r, res->band.rk, (size_t)bn * sizeof *res->band.rk);
        get(&r, res->band.w, (size_t)bn * sizeof *res->band.w);
    }
    if (rc == 0) rc = get_rows(&r, &res->splat_attr, res->splat_count, attr_stride);
    if (rc == 0) rc = get_rows(&r, &res->band.attr, res->band.n, attr_stride);
    if (rc == 0) rc = get_array(&r, (void **)&res->adj, &res->adj_count, sizeof *res->adj, tiles);
    for (size_t i = 0; rc == 0 && i < res->adj_count; i++)
        if (res->adj[i] >= tiles) rc = RS_EFORMAT;
    get(&r, &res->times, sizeof res->times);
    uint64_t counts[3];
    get(&r, counts, sizeof counts);
    res->core = counts[0], res->halo = counts[1], res->reach_violations = counts[2];
    get(&r, &res->halo_width, sizeof res->halo_width);
    if (rc == 0 && (r.bad || r.off != r.n)) rc = RS_EFORMAT;
    if (rc < 0) rs__tile_result_free(res);
    else res->done = 1;
    return rc;
}
