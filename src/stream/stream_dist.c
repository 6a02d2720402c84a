/* stream_dist.c - a streaming run spread over processes that share a work directory (the rs_dist API
 * of resplat_tools.h, for tools/resplat-mpi.c; design in README.md, "Distributed runs").
 * One process (rank 0) partitions the input exactly as rs_stream_run does, into a tile file, the
 * partition's record and a manifest in the work directory; any process then runs single tiles from
 * there into result files; rank 0 commits the results in tile order into the output. Every file is
 * written under a temporary name, synced and renamed, so a rerun after a crash finds only whole files
 * and skips the partition and the tiles already done. The output is rs_stream_run's, byte for byte:
 * the same passes, the same tiles, the same commits; only the place where a tile runs differs. */
#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "resplat_tools.h"
#include "stream/stream_run.h"

#define MANIFEST_MAX 4096

struct rs_dist {
    rs_ctx *ctx;
    rs_stream_opts o;
    rs__run *R;
    rs__wire_info info;
    char dir[3800];
    int resumed;
    int ranged;                /* rs_dist_begin_ranks read the input in ranges */
    int named;                 /* ctx's message already names the rank it comes from */
    rs_dist_range_stats rs;    /* this process's part then */
    double t0;
};

/* ---- files of the work directory ----------------------------------------------------------------- */
/* dir/name into buf (RS_EPARAM if too long). */
static int dir_path(const rs_dist *d, char *buf, size_t size, const char *name)
{
    return (size_t)snprintf(buf, size, "%s/%s", d->dir, name) < size ? 0 : RS_EPARAM;
}

static void tile_name(char *buf, size_t size, size_t t) { snprintf(buf, size, "tile-%06zu.res", t); }

/* Fail ctx with "PATH: what: the system's reason" (errno e). */
static int sys_fail(rs_dist *d, int status, const char *path, const char *what, int e)
{
    return rs__ctx_fail(d->ctx, status, "%s: %s: %s", path, what, strerror(e));
}

/* Write size bytes of data to dir/name durably: a temporary name (with the pid: ranks may race for
 * it after a resume), fsync, rename. */
static int file_put(rs_dist *d, const char *name, const void *data, size_t size)
{
    char path[4096], tmp[4200];
    if (dir_path(d, path, sizeof path, name) < 0) return rs__ctx_fail(d->ctx, RS_EPARAM, "%s: path too long", d->dir);
    snprintf(tmp, sizeof tmp, "%s.tmp.%ld", path, (long)getpid());
    int fd = open(tmp, O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (fd < 0) return sys_fail(d, RS_EIO, tmp, "cannot create", errno);
    const unsigned char *p = data;
    for (size_t left = size; left;) {
        ssize_t n = write(fd, p, left);
        if (n < 0 && errno == EINTR) continue;
        if (n <= 0) {
            int e = n < 0 ? errno : ENOSPC;
            close(fd), unlink(tmp);
            return sys_fail(d, RS_EIO, tmp, "write failed", e);
        }
        p += n, left -= (size_t)n;
    }
    if (fsync(fd) < 0 || close(fd) < 0) {
        int e = errno;
        unlink(tmp);
        return sys_fail(d, RS_EIO, tmp, "write failed", e);
    }
    if (rename(tmp, path) < 0) {
        int e = errno;
        unlink(tmp);
        return sys_fail(d, RS_EIO, path, "cannot rename into place", e);
    }
    return 0;
}

/* The partition's record (R->part and d->info) into part.bin, then the manifest, each durably (the
 * manifest last); 0 or <0 with the message in d->ctx. */
static int put_partition(rs_dist *d, const rs__run *R, const char *manifest)
{
    rs__wire w = {0};
    int rc = rs__wire_put_part(&w, R, &d->info);
    if (rc < 0) rc = rs__ctx_fail(d->ctx, rc, "out of memory");
    if (rc == 0) rc = file_put(d, "part.bin", w.p, w.n);
    rs__wire_free(&w);
    if (rc == 0) rc = file_put(d, "manifest", manifest, strlen(manifest));
    return rc;
}

/* The whole of dir/name into *out (malloc'd, *size bytes). 1 if it does not exist, else 0 or a
 * failure (message in ctx). */
static int file_get(rs_dist *d, const char *name, unsigned char **out, size_t *size)
{
    char path[4096];
    *out = NULL, *size = 0;
    if (dir_path(d, path, sizeof path, name) < 0) return rs__ctx_fail(d->ctx, RS_EPARAM, "%s: path too long", d->dir);
    int fd = open(path, O_RDONLY | O_CLOEXEC);
    if (fd < 0 && errno == ENOENT) return 1;
    if (fd < 0) return sys_fail(d, RS_EIO, path, "cannot open", errno);
    struct stat st;
    if (fstat(fd, &st) < 0 || st.st_size < 0 || (uint64_t)st.st_size > SIZE_MAX - 1) {
        close(fd);
        return rs__ctx_fail(d->ctx, RS_EIO, "%s: cannot read its size", path);
    }
    unsigned char *b = malloc((size_t)st.st_size + 1);
    if (!b) {
        close(fd);
        return rs__ctx_fail(d->ctx, RS_ENOMEM, "out of memory");
    }
    size_t got = 0;
    while (got < (size_t)st.st_size) {
        ssize_t n = read(fd, b + got, (size_t)st.st_size - got);
        if (n < 0 && errno == EINTR) continue;
        if (n <= 0) break;
        got += (size_t)n;
    }
    close(fd);
    if (got != (size_t)st.st_size) {
        free(b);
        return rs__ctx_fail(d->ctx, RS_EIO, "%s: read failed", path);
    }
    b[got] = 0;
    *out = b, *size = got;
    return 0;
}

/* Remove what an earlier partition left in the work directory: its tile results, its record, its
 * tile file, and the temporaries of writes cut short (only those if tmp_only). */
static int clear_dir(rs_dist *d, int tmp_only)
{
    DIR *dh = opendir(d->dir);
    if (!dh) return sys_fail(d, RS_EIO, d->dir, "cannot list", errno);
    char path[4096];
    for (struct dirent *e; (e = readdir(dh));) {
        const char *n = e->d_name;
        if (strncmp(n, "tile-", 5) && strncmp(n, "part.bin", 8) && strncmp(n, "tiles.zst", 9) && strncmp(n, "manifest", 8))
            continue;
        if (tmp_only && !strstr(n, ".tmp")) continue;
        if (dir_path(d, path, sizeof path, n) == 0 && unlink(path) < 0 && errno != ENOENT) {
            int err = errno;
            closedir(dh);
            return sys_fail(d, RS_EIO, path, "cannot remove", err);
        }
    }
    closedir(dh);
    return 0;
}

/* ---- the manifest: what decides the partition and the results ------------------------------------ */
/* The text that must be equal for a work directory to be reused: the input's identity (path, size
 * and modification time of a file; "-" for stdin, which cannot be checked), every parameter that
 * changes the output (not the thread count, the output's format or the compression level) and the
 * engine's budget and tile size. */
static int manifest_text(const rs_dist *d, const char *in_path, char *buf, size_t size)
{
    const rs_params *p = &d->ctx->params;
    struct stat st;
    char input[MANIFEST_MAX / 2];
    if (!strcmp(in_path, "-")) snprintf(input, sizeof input, "input -");
    else if (stat(in_path, &st) == 0)
        snprintf(input, sizeof input, "input %.1800s size %lld mtime %lld.%09ld", in_path, (long long)st.st_size,
                 (long long)st.st_mtim.tv_sec, (long)st.st_mtim.tv_nsec);
    else snprintf(input, sizeof input, "input %.1800s (not found)", in_path);
    int n = snprintf(buf, size,
                     "resplat work directory, version 1 (delete it to start again)\n%s\n"
                     "params k %u cone %.17g sigma_pos %.17g sigma_normal %.17g threshold %.17g weights %.17g %.17g "
                     "max_cluster %u max_iter %u tolerance %.17g raw_centroid %d target %llu ratio %.17g max_error "
                     "%.17g relative %d\nengine memory %llu tile_points %.17g columns %.500s attributes %.500s\n",
                     input, p->k, p->cone_deg, p->sigma_pos, p->sigma_normal, p->threshold, p->w_pos, p->w_normal,
                     p->max_cluster, p->max_iter, p->tolerance, p->raw_centroid, (unsigned long long)p->target_count,
                     p->target_ratio, p->max_error, p->max_error_relative, (unsigned long long)d->o.memory_bytes,
                     d->o.tile_points, d->o.columns ? d->o.columns : "-", d->o.attributes ? d->o.attributes : "all");
    return n > 0 && (size_t)n < size ? 0 : RS_EPARAM;
}

/* ---- setup --------------------------------------------------------------------------------------- */
int rs_dist_create(rs_ctx *ctx, rs_dist **out, const char *work_dir, const rs_stream_opts *opts)
{
    if (!ctx || !out || !work_dir || !*work_dir) return ctx ? rs__ctx_fail(ctx, RS_EPARAM, "rs_dist_create: no work directory") : RS_EPARAM;
    rs_dist *d = calloc(1, sizeof *d);
    if (!d) return rs__ctx_fail(ctx, RS_ENOMEM, "out of memory");
    d->ctx = ctx;
    d->o = opts ? *opts : rs_stream_opts_default();
    d->o.progress = NULL;   /* the tool reports progress itself */
    d->t0 = rs__now();
    if ((size_t)snprintf(d->dir, sizeof d->dir, "%s", work_dir) >= sizeof d->dir) {
        free(d);
        return rs__ctx_fail(ctx, RS_EPARAM, "%.300s: work directory path too long", work_dir);
    }
    *out = d;
    return 0;
}

void rs_dist_free(rs_dist *d)
{
    if (!d) return;
    rs__run_free(d->R);   /* an output still open is dropped: nothing partial is left */
    free(d);
}

/* The run with its plan and workers; the message of a failure into ctx. */
static int open_run(rs_dist *d)
{
    int rc = rs__run_create(&d->R, d->ctx, &d->o);
    if (rc < 0 && d->R && d->R->status < 0) return rs__ctx_fail(d->ctx, d->R->status, "%s", d->R->message);
    return rc;
}

/* Fail ctx with the run's first failure (or rc's text). */
static int run_failed(rs_dist *d, int rc)
{
    if (d->R->status < 0) return rs__ctx_fail(d->ctx, d->R->status, "%s", d->R->message);
    return rc;
}

/* Name of the tile file of process `rank` of a parallel partition (files 0: the one tiles.zst). */
static void tiles_name(char *buf, size_t size, uint32_t files, uint32_t rank)
{
    if (files == 0) snprintf(buf, size, "tiles.zst");
    else snprintf(buf, size, "tiles.zst.%04u", (unsigned)rank);
}

/* Open the partition's tile files (none recorded: tiles.zst; else tiles.zst.0000.. in rank order) as
 * the run's tile spill. */
static int open_tiles(rs_dist *d)
{
    rs__run *R = d->R;
    uint32_t files = (uint32_t)R->part.file_count;
    char err[600], name[64];
    uint32_t n = files ? files : 1;
    char **paths = rs__calloc_array(n, sizeof *paths);
    int rc = paths ? 0 : rs__ctx_fail(d->ctx, RS_ENOMEM, "out of memory");
    for (uint32_t i = 0; rc == 0 && i < n; i++) {
        paths[i] = malloc(4096);
        tiles_name(name, sizeof name, files, i);
        if (!paths[i]) rc = rs__ctx_fail(d->ctx, RS_ENOMEM, "out of memory");
        else if (dir_path(d, paths[i], 4096, name) < 0) rc = rs__ctx_fail(d->ctx, RS_EPARAM, "%s: path too long", d->dir);
    }
    if (rc == 0 && (rc = rs__spill_open_files(&R->part.tiles_spill, R->loop, (const char *const *)paths, R->part.file_sizes, n, d->o.zstd_level,
                                              R->part.with_normals, err, sizeof err)) < 0)
        rs__ctx_fail(d->ctx, rc, "%s", err);
    if (rc == 0) rs__spill_set_attrs(R->part.tiles_spill, R->part.attr.stride);
    for (uint32_t i = 0; paths && i < n; i++) free(paths[i]);
    free(paths);
    return rc;
}

/* Load the partition's record and open the tile file of the work directory into the run. */
static int load_part(rs_dist *d)
{
    rs__run *R = d->R;
    unsigned char *buf = NULL;
    size_t size = 0;
    char path[4096];
    dir_path(d, path, sizeof path, "part.bin");
    int rc = file_get(d, "part.bin", &buf, &size);
    if (rc == 1) return rs__ctx_fail(d->ctx, RS_EFORMAT, "%s: missing (the work directory is incomplete)", path);
    RS_TRY(rc);
    rc = rs__wire_get_part(R, &d->info, buf, size);
    free(buf);
    if (rc < 0) return rs__ctx_fail(d->ctx, rc, "%s: %s", path, rc == RS_ENOMEM ? "out of memory" : "damaged or written by another build");
    R->st.attributes = R->part.attr;
    if (rs__run_plan_attrs(R) < 0) return run_failed(d, R->status);
    if (d->info.tile_points != R->tile_points)
        return rs__ctx_fail(d->ctx, RS_EFORMAT, "%s: tiles of %.0f points, this run plans %.0f", path, d->info.tile_points, R->tile_points);
    R->st.input_normals = d->info.input_normals;
    R->st.warnings = d->info.warnings;
    if (R->part.grid.tile_count == 0) return 0;
    RS_TRY(open_tiles(d));
    return 0;
}

/* Partition the input as rs_stream_run does, into the work directory: the tile file, the record,
 * then the manifest (last: its presence says the partition is whole). */
static int partition(rs_dist *d, const char *in_path, const char *manifest)
{
    rs__run *R = d->R;
    char tmp[4096], path[4096];
    RS_TRY(clear_dir(d, 0));
    dir_path(d, tmp, sizeof tmp, "tiles.zst.tmp");
    dir_path(d, path, sizeof path, "tiles.zst");
    R->tiles_path = tmp;
    double t0 = rs__now();
    int rc = rs__part_spool(R, in_path);
    if (rc == 0) rc = rs__run_plan_attrs(R);   /* as rs_stream_run: the rows count in the tile size */
    if (rc == 0 && R->part.points) rc = rs__part_bin(R);
    R->tiles_path = NULL;
    if (rc == 0 && R->part.tiles_spill && rs__spill_sync(R->part.tiles_spill) < 0)
        rc = rs__run_fail(R, RS_EIO, rs__spill_error(R->part.tiles_spill));
    if (rc == 0 && R->part.tiles_spill && rename(tmp, path) < 0) rc = sys_fail(d, RS_EIO, path, "cannot rename into place", errno);
    if (rc < 0) {
        unlink(tmp);
        return run_failed(d, rc);
    }
    memset(&d->info, 0, sizeof d->info);
    d->info.run_id = ((uint64_t)getpid() << 32) ^ (uint64_t)(rs__now() * 1e6);
    d->info.tile_points = R->tile_points;
    d->info.partition_seconds = rs__now() - t0;
    d->info.warnings = R->st.warnings;
    d->info.input_normals = R->st.input_normals;
    snprintf(d->info.input_format, sizeof d->info.input_format, "%s", R->st.input_format ? R->st.input_format : "");
    return put_partition(d, R, manifest);
}

/* A resumed run's (or a parallel partition's) LAS output takes the georeference of a LAS input, which
 * only a reader that reached the end of the input has (the EVLRs follow the points): read the input
 * after its points again (through once more from a pipe). */
static int georef_again(rs_dist *d, const char *in_path)
{
    const char *format = d->info.input_format[0] ? d->info.input_format : d->R->st.input_format ? d->R->st.input_format : "";
    if (d->o.format != RS_FMT_LAS || strcmp(format, "las")) return 0;
    rs_reader *rd = NULL;
    uint64_t first;
    struct stat st;
    double *xyz = rs__malloc_array(65536, 3 * sizeof(double));
    int rc = xyz ? rs_reader_open_columns(d->ctx, &rd, in_path, d->o.columns) : RS_ENOMEM;
    /* a file: only what follows the points (the range from its end); a pipe: all of it */
    if (rc == 0 && stat(in_path, &st) == 0 && rs__reader_range(rd, (uint64_t)st.st_size, UINT64_MAX, &first) < 0) rc = RS_EIO;
    for (size_t n = 1; rc == 0 && n;) rc = rs_reader_read(rd, xyz, NULL, 65536, &n);
    if (rc == 0) rc = rs_writer_copy_georef(d->R->w, rd);
    rs_reader_free(rd);
    free(xyz);
    return rc;
}

/* 1 if out_path names the file in_path names. */
static int same_file(const char *in_path, const char *out_path)
{
    struct stat a, b;
    if (!strcmp(in_path, "-") || !strcmp(out_path, "-")) return 0;
    return stat(in_path, &a) == 0 && stat(out_path, &b) == 0 && a.st_dev == b.st_dev && a.st_ino == b.st_ino;
}

/* Process 0's start: the manifest checked, the run and the output opened; then, if ranks > 1 and the
 * input can be read in ranges and no partition is to be reused, 1 (the directory cleared); else the
 * partition reused or made here, and 0. */
static int begin_first(rs_dist *d, const char *in_path, const char *out_path, int ranks, char *manifest)
{
    char mpath[4096];
    if (!in_path || !out_path) return rs__ctx_fail(d->ctx, RS_EPARAM, "rs_dist_begin: NULL path");
    if (same_file(in_path, out_path))
        return rs__ctx_fail(d->ctx, RS_EPARAM, "%.500s: the output is the input file (give another -o)", out_path);
    if (manifest_text(d, in_path, manifest, MANIFEST_MAX) < 0) return rs__ctx_fail(d->ctx, RS_EPARAM, "input path too long");
    if (mkdir(d->dir, 0777) < 0 && errno != EEXIST) return sys_fail(d, RS_EIO, d->dir, "cannot create the work directory", errno);
    RS_TRY(open_run(d));
    rs__run *R = d->R;
    int rc = rs_writer_open(d->ctx, &R->w, out_path, d->o.format, RS_CONTENT_SPLATS, 0, d->o.tmp_dir);
    RS_TRY(rc);
    unsigned char *old = NULL;
    size_t old_size = 0;
    rc = file_get(d, "manifest", &old, &old_size);
    RS_TRY(rc < 0 ? rc : 0);
    dir_path(d, mpath, sizeof mpath, "manifest");
    d->resumed = rc == 0;
    if (d->resumed && strcmp((const char *)old, manifest)) {
        free(old);
        return rs__ctx_fail(d->ctx, RS_EPARAM, "%.600s: the work directory holds another run (its arguments or input differ); "
                                               "give another --work-dir, or empty this one", mpath);
    }
    free(old);
    if (!d->resumed && ranks > 1 && strcmp(in_path, "-")) {
        rc = rs__part_can_range(R, in_path);
        if (rc < 0) return run_failed(d, rc);
        if (rc > 0) {
            RS_TRY(clear_dir(d, 0));
            return 1;
        }
    }
    rc = d->resumed ? load_part(d) : partition(d, in_path, manifest);
    if (rc == 0 && d->resumed) rc = clear_dir(d, 1);   /* no other rank runs yet */
    if (rc == 0 && d->resumed && R->part.attr.count) rc = rs_writer_set_attributes(R->w, &R->part.attr);
    if (rc == 0 && d->resumed) rc = georef_again(d, in_path);
    if (rc == 0 && R->part.grid.tile_count) rc = run_failed(d, rs__run_tiles_init(R));
    return rc;
}

int rs_dist_begin(rs_dist *d, const char *in_path, const char *out_path)
{
    char manifest[MANIFEST_MAX];
    return begin_first(d, in_path, out_path, 1, manifest);
}

int rs_dist_attach(rs_dist *d)
{
    RS_TRY(open_run(d));
    RS_TRY(load_part(d));
    return d->R->part.grid.tile_count ? run_failed(d, rs__run_tiles_init(d->R)) : 0;
}

size_t rs_dist_tile_count(const rs_dist *d) { return d->R ? d->R->part.grid.tile_count : 0; }

int rs_dist_resumed(const rs_dist *d) { return d->resumed; }

int rs_dist_tile_done(const rs_dist *d, size_t t)
{
    char name[64], path[4096];
    tile_name(name, sizeof name, t);
    return dir_path(d, path, sizeof path, name) == 0 && access(path, F_OK) == 0;
}

/* ---- the parallel partition (rs_dist_begin_ranks) ------------------------------------------------ */
typedef struct ranks_ctx {     /* one process's part in it */
    rs_dist *d;
    int rank, ranks;
    rs_dist_gather_fn gather;
    void *user;
} ranks_ctx;

typedef struct range_summary { /* what a range's pass 1 tells the others */
    uint64_t points, first, warnings;
    rs__box bbox;
    double seed[3];
} range_summary;

/* The collective: every process's status (a failure's message with it) and size bytes at mine. On
 * return, where this process receives, *all holds the payloads back to back in process order and
 * (*sizes)[i] the length of process i's; if any process failed, every receiving process fails with
 * "rank R: its message" of the first that did (a process that does not receive learns it from a
 * later collective to all). rc: this process's status so far; every process calls each collective
 * whatever its rc, so they stay in step. */
static int exchange(ranks_ctx *k, int rc, int to_all, const void *mine, size_t size, unsigned char **all, size_t **sizes)
{
    rs_dist *d = k->d;
    const char *why = rc < 0 ? rs_ctx_last_error(d->ctx) : "";
    int32_t head[2] = {rc < 0 ? rc : 0, (int32_t)(rc < 0 ? strlen(why) : 0)};
    size_t n = sizeof head + (size_t)head[1] + (rc < 0 ? 0 : size);
    unsigned char *buf = malloc(n), *got = NULL;
    size_t *len = NULL;
    *all = NULL, *sizes = NULL;
    if (!buf) return rs__ctx_fail(d->ctx, RS_ENOMEM, "out of memory");
    memcpy(buf, head, sizeof head);
    memcpy(buf + sizeof head, why, (size_t)head[1]);
    if (rc == 0 && size) memcpy(buf + sizeof head, mine, size);
    int grc = k->gather(k->user, to_all, buf, n, &got, &len);
    free(buf);
    if (grc < 0) return rs__ctx_fail(d->ctx, grc, "rank %d: the exchange between the ranks failed", k->rank);
    if (!got) return rc;
    /* strip the heads: payloads moved to the front of each slot, failures looked for in rank order */
    int failed = 0;
    size_t off = 0, out = 0;
    for (int r = 0; r < k->ranks; r++) {
        int32_t h[2];
        memcpy(h, got + off, sizeof h);
        if (h[0] < 0 && !failed) {
            failed = h[0];
            if (r != k->rank || !d->named)   /* a message of an earlier exchange names its rank already */
                rs__ctx_fail(d->ctx, h[0], "rank %d: %.*s", r, (int)RS_MIN(h[1], 700), (const char *)got + off + sizeof h);
            d->named = 1;
        }
        size_t payload = h[0] < 0 ? 0 : len[r] - sizeof h;
        memmove(got + out, got + off + sizeof h + (h[0] < 0 ? (size_t)h[1] : 0), payload);
        off += len[r], out += payload, len[r] = payload;
    }
    if (failed) {
        free(got), free(len);
        return failed;
    }
    *all = got, *sizes = len;
    return rc;
}

/* Byte where process rank's range begins in a file of size bytes. */
static uint64_t range_cut(uint64_t size, int rank, int ranks)
{
    return size / (uint64_t)ranks * (uint64_t)rank + size % (uint64_t)ranks * (uint64_t)rank / (uint64_t)ranks;
}

/* Pass 1 on this process's range, and the summaries of every range. */
static int ranges_spool(ranks_ctx *k, int rc, const char *in_path, range_summary **sums)
{
    rs__run *R = k->d->R;
    struct stat st;
    rs__spool_range g = {0, UINT64_MAX, UINT64_MAX};
    if (rc == 0 && stat(in_path, &st) < 0) rc = sys_fail(k->d, RS_EIO, in_path, "cannot open", errno);
    if (rc == 0) {
        g.begin = range_cut((uint64_t)st.st_size, k->rank, k->ranks);
        g.end = k->rank + 1 == k->ranks ? UINT64_MAX : range_cut((uint64_t)st.st_size, k->rank + 1, k->ranks);
        double t0 = rs__now();
        rc = run_failed(k->d, rs__part_spool_range(R, in_path, &g));
        k->d->rs.read_seconds = rs__now() - t0;
    }
    if (rc == 0) rc = run_failed(k->d, rs__run_plan_attrs(R));
    range_summary me = {0, g.first, 0, rs__box_empty(), {0, 0, 0}};
    if (rc == 0) me.points = R->part.points, me.warnings = R->st.warnings, me.bbox = R->part.bbox;
    if (rc == 0 && R->part.points) rs__part_seed(R, me.seed);
    size_t *sizes = NULL;
    rc = exchange(k, rc, 1, &me, sizeof me, (unsigned char **)sums, &sizes);
    free(sizes);
    return rc;
}

/* The whole input's count, box and seed from the summaries (the seed: the first point of largest x,
 * so the earliest range's on a tie); this process's first index in *first. */
static void ranges_merge(const ranks_ctx *k, const range_summary *sums, rs__part_whole *w, uint64_t *first, uint64_t *warnings)
{
    int seeded = 0;
    w->points = 0, w->bbox = rs__box_empty(), *warnings = 0;
    for (int r = 0; r < k->ranks; r++) {
        const range_summary *m = &sums[r];
        if (r == k->rank) *first = w->points;
        w->points += m->points, *warnings += m->warnings;
        if (!m->points) continue;
        for (int a = 0; a < 3; a++) {
            w->bbox.lo[a] = RS_MIN(w->bbox.lo[a], m->bbox.lo[a]);
            w->bbox.hi[a] = RS_MAX(w->bbox.hi[a], m->bbox.hi[a]);
        }
        if (!seeded || m->seed[0] > w->seed[0]) memcpy(w->seed, m->seed, sizeof w->seed), seeded = 1;
    }
}

/* The whole input's sample: the ranges' samples at the level of their summed counts, in rank order
 * (input order): the one rs__part_spool keeps, whose hashed indices do not depend on the ranges. */
static int ranges_sample(ranks_ctx *k, int rc, int unsampled, uint64_t first, rs__part_whole *w, double **xyz)
{
    rs__run *R = k->d->R;
    double t0 = rs__now();
    if (rc == 0 && unsampled && R->part.points) rc = run_failed(k->d, rs__part_sample_spool(R, first));
    k->d->rs.read_seconds += rs__now() - t0;
    uint64_t counts[RS__LEVELS], sums[RS__LEVELS] = {0};
    if (rc == 0) rs__part_levels(R, counts);
    uint64_t *all = NULL;
    size_t *sizes = NULL;
    rc = exchange(k, rc, 1, counts, sizeof counts, (unsigned char **)&all, &sizes);
    for (int r = 0; rc == 0 && r < k->ranks; r++)
        for (unsigned l = 0; l < RS__LEVELS; l++) sums[l] = RS_MIN(sums[l] + all[r * RS__LEVELS + l], (uint64_t)1 << 62);
    free(all), free(sizes);
    RS_TRY(rc);
    w->level = rs__part_level_of(sums);
    size_t n = rs__part_sample_at(R, w->level, NULL);
    double *mine = rs__malloc_array(RS_MAX(n, (size_t)1), 3 * sizeof(double));
    if (!mine) rc = rs__ctx_fail(k->d->ctx, RS_ENOMEM, "out of memory");
    else rs__part_sample_at(R, w->level, mine);
    rc = exchange(k, rc, 1, mine, n * 3 * sizeof(double), (unsigned char **)xyz, &sizes);
    free(mine);
    size_t total = 0;
    for (int r = 0; rc == 0 && r < k->ranks; r++) total += sizes[r];
    free(sizes);
    w->sample_xyz = *xyz, w->sample_count = total / (3 * sizeof(double));
    return rc;
}

/* Bin this process's spool into its tile file (temporary name, synced, renamed) and its piece. */
static int ranges_bin(ranks_ctx *k, rs__wire *piece)
{
    rs_dist *d = k->d;
    rs__run *R = d->R;
    char name[64], tmp[4096], path[4096];
    tiles_name(name, sizeof name, (uint32_t)k->ranks, (uint32_t)k->rank);
    dir_path(d, path, sizeof path, name);
    snprintf(tmp, sizeof tmp, "%.4000s.tmp", path);
    R->tiles_path = tmp;
    double t0 = rs__now();
    int rc = rs__part_plan(R);
    double t1 = rs__now();
    if (rc == 0) rc = rs__part_bin_spool(R);
    R->tiles_path = NULL;
    d->rs.grid_seconds = t1 - t0, d->rs.bin_seconds = rs__now() - t1;
    if (rc == 0 && !R->part.tiles_spill) rc = rs__run_fail(R, RS_EIO, "internal: no tile file");
    if (rc == 0 && rs__spill_sync(R->part.tiles_spill) < 0) rc = rs__run_fail(R, RS_EIO, rs__spill_error(R->part.tiles_spill));
    if (rc == 0 && rename(tmp, path) < 0) rc = sys_fail(d, RS_EIO, path, "cannot rename into place", errno);
    if (rc < 0) {
        unlink(tmp);
        return run_failed(d, rc);
    }
    rc = rs__wire_put_piece(piece, &R->part, rs__spill_size(R->part.tiles_spill));
    rs__spill_close(R->part.tiles_spill);
    R->part.tiles_spill = NULL;
    return rc < 0 ? rs__ctx_fail(d->ctx, rc, "out of memory") : 0;
}

/* Process 0: the pieces into the partition's streams, the tile files opened as one, the record and
 * the manifest written. */
static int ranges_commit(ranks_ctx *k, const unsigned char *pieces, const size_t *sizes, const char *manifest,
                         uint64_t warnings, double t0)
{
    rs_dist *d = k->d;
    rs__run *R = d->R;
    const void **data = rs__calloc_array((size_t)k->ranks, sizeof *data);
    if (!data) return rs__ctx_fail(d->ctx, RS_ENOMEM, "out of memory");
    size_t off = 0;
    for (int r = 0; r < k->ranks; r++) data[r] = pieces + off, off += sizes[r];
    int rc = rs__wire_merge_pieces(&R->part, data, sizes, (size_t)k->ranks);
    free(data);
    if (rc < 0) return rs__ctx_fail(d->ctx, rc, "%s", rc == RS_ENOMEM ? "out of memory" : "a rank's piece of the partition is damaged");
    RS_TRY(open_tiles(d));
    memset(&d->info, 0, sizeof d->info);
    d->info.run_id = ((uint64_t)getpid() << 32) ^ (uint64_t)(rs__now() * 1e6);
    d->info.tile_points = R->tile_points;
    d->info.partition_seconds = rs__now() - t0;
    d->info.warnings = warnings;
    d->info.input_normals = R->part.with_normals;
    snprintf(d->info.input_format, sizeof d->info.input_format, "%s", R->st.input_format ? R->st.input_format : "");
    R->st.warnings = warnings;
    return put_partition(d, R, manifest);
}

/* Every process: the ranged partition, from pass 1 to the record (process 0) and its loading (the
 * others). Process 0 has its run open with the output, the work directory cleared. */
static int ranges_partition(ranks_ctx *k, int rc, const char *in_path, const char *manifest)
{
    rs_dist *d = k->d;
    double t0 = rs__now();
    if (rc == 0 && !d->R) rc = open_run(d);
    range_summary *sums = NULL;
    rc = ranges_spool(k, rc, in_path, &sums);
    rs__part_whole w;
    uint64_t first = 0, warnings = 0;
    memset(&w, 0, sizeof w);
    if (rc == 0) ranges_merge(k, sums, &w, &first, &warnings);
    if (rc == 0 && sums[k->rank].first != UINT64_MAX && sums[k->rank].first != first)
        rc = rs__ctx_fail(d->ctx, RS_EFORMAT, "%s: the range of rank %d starts at point %llu, after %llu points", in_path,
                          k->rank, (unsigned long long)sums[k->rank].first, (unsigned long long)first);
    int unsampled = rc == 0 && sums[k->rank].first == UINT64_MAX;
    free(sums);
    if (rc == 0) d->rs.points = d->R->part.points;
    double *sample = NULL;
    rc = ranges_sample(k, rc, unsampled, first, &w, &sample);   /* collectives: every process, whatever rc */
    if (rc == 0) rc = run_failed(d, rs__part_set_whole(d->R, &w));
    free(sample);
    if (rc == 0 && k->rank == 0) rc = georef_again(d, in_path);
    rs__wire piece = {0};
    if (rc == 0 && w.points) rc = ranges_bin(k, &piece);
    unsigned char *pieces = NULL;
    size_t *sizes = NULL;
    rc = exchange(k, rc, 0, piece.p, piece.n, &pieces, &sizes);
    rs__wire_free(&piece);
    double t1 = rs__now();
    if (k->rank == 0 && rc == 0 && w.points) rc = ranges_commit(k, pieces, sizes, manifest, warnings, t0);
    d->rs.record_seconds = rs__now() - t1;
    if (k->rank == 0 && rc == 0 && !w.points) {   /* no points: a record of no tiles, as rs_dist_begin writes */
        memset(&d->info, 0, sizeof d->info);
        d->info.tile_points = d->R->tile_points;
        snprintf(d->info.input_format, sizeof d->info.input_format, "%s", d->R->st.input_format ? d->R->st.input_format : "");
        rc = put_partition(d, d->R, manifest);
    }
    free(pieces), free(sizes);
    rc = exchange(k, k->rank == 0 ? rc : 0, 1, NULL, 0, &pieces, &sizes);   /* the others learn the outcome */
    free(pieces), free(sizes);
    if (rc == 0 && k->rank > 0) rs__run_free(d->R), d->R = NULL;   /* the others attach to the record */
    return rc;
}

static int begin_first(rs_dist *d, const char *in_path, const char *out_path, int ranks, char *manifest);

int rs_dist_begin_ranks(rs_dist *d, const char *in_path, const char *out_path, int rank, int ranks,
                        rs_dist_gather_fn gather, void *user)
{
    char manifest[MANIFEST_MAX];
    if (!d || !in_path || !gather || rank < 0 || rank >= ranks) return d ? rs__ctx_fail(d->ctx, RS_EPARAM, "rs_dist_begin_ranks: bad argument") : RS_EPARAM;
    ranks_ctx k = {d, rank, ranks, gather, user};
    int rc = 0;
    int32_t mode = 0;
    if (rank == 0) {
        rc = begin_first(d, in_path, out_path, ranks, manifest);
        mode = rc > 0;
        rc = rc > 0 ? 0 : rc;
    }
    int32_t *modes = NULL;
    size_t *sizes = NULL;
    rc = exchange(&k, rc, 1, &mode, rank == 0 ? sizeof mode : 0, (unsigned char **)&modes, &sizes);
    if (rc == 0) mode = modes[0];
    free(modes), free(sizes);
    RS_TRY(rc);
    if (mode == 0) return rank == 0 ? 0 : rs_dist_attach(d);
    d->ranged = 1;
    if (rank > 0 && manifest_text(d, in_path, manifest, sizeof manifest) < 0) rc = rs__ctx_fail(d->ctx, RS_EPARAM, "input path too long");
    RS_TRY(ranges_partition(&k, rc, in_path, manifest));
    if (rank > 0) return rs_dist_attach(d);
    return d->R->part.grid.tile_count ? run_failed(d, rs__run_tiles_init(d->R)) : 0;
}

int rs_dist_ranged(const rs_dist *d, rs_dist_range_stats *out)
{
    if (out) *out = d->rs;
    return d->ranged;
}

/* ---- tiles and commits ----------------------------------------------------------------------------- */
int rs_dist_tile_run(rs_dist *d, size_t t)
{
    rs__run *R = d->R;
    if (t >= rs_dist_tile_count(d)) return rs__ctx_fail(d->ctx, RS_EPARAM, "tile %zu: no such tile", t);
    rs__tile_worker *w = &R->tiles.workers[0];
    rs__tile_result *res = &R->tiles.res[t];
    rs__tile_run(R, w, (uint32_t)t);
    int rc = res->status;
    if (rc < 0) {
        const char *why = w->wctx.error[0]      ? w->wctx.error
                          : rc == RS_EIO        ? rs__spill_error(R->part.tiles_spill)
                          : rc == RS_EFORMAT    ? "a chunk of the tile file is damaged"
                                                : rs_strerror(rc);
        rs__ctx_fail(d->ctx, rc, "tile %zu: %s", t, why);
    } else {
        char name[64];
        rs__wire wire = {0};
        tile_name(name, sizeof name, t);
        rc = rs__wire_put_tile(&wire, res, (uint32_t)t, d->info.run_id, R->part.attr.stride);
        if (rc < 0) rc = rs__ctx_fail(d->ctx, rc, "out of memory");
        if (rc == 0) rc = file_put(d, name, wire.p, wire.n);
        rs__wire_free(&wire);
    }
    rs__tile_result_free(res);
    return rc;
}

int rs_dist_commit_ready(rs_dist *d, size_t *committed)
{
    rs__run *R = d->R;
    size_t tiles = rs_dist_tile_count(d);
    int rc = 0;
    while (rc == 0 && R->commit.next < tiles) {
        size_t t = R->commit.next, size = 0;
        unsigned char *buf = NULL;
        char name[64], path[4096];
        tile_name(name, sizeof name, t);
        dir_path(d, path, sizeof path, name);
        rc = file_get(d, name, &buf, &size);
        if (rc == 1) {
            rc = 0;
            break;
        }
        if (rc < 0) break;
        rs__tile_result *res = &R->tiles.res[t];
        rc = rs__wire_get_tile(res, buf, size, (uint32_t)t, d->info.run_id, tiles, R->part.attr.stride);
        free(buf);
        if (rc < 0) {
            rc = rs__ctx_fail(d->ctx, rc, "%s: %s", path, rc == RS_ENOMEM ? "out of memory" : "damaged, or not of this partition");
            break;
        }
        rs__run_fold(R, res);
        rc = rs__commit_tile(R, (uint32_t)t);
        if (rc < 0) rc = rs__ctx_fail(d->ctx, rc, "commit of tile %zu: %s", t, R->status < 0 ? R->message : rs_ctx_last_error(d->ctx));
    }
    if (committed) *committed = R->commit.next;
    return rc;
}

int rs_dist_finish(rs_dist *d, rs_stream_stats *stats)
{
    rs__run *R = d->R;
    if (R->commit.next < rs_dist_tile_count(d)) return rs__ctx_fail(d->ctx, RS_EPARAM, "rs_dist_finish: tiles not committed");
    if (R->commit.pending_count) return rs__ctx_fail(d->ctx, RS_EIO, "internal: open border clusters left");
    rs_writer *w = R->w;
    R->w = NULL;
    RS_TRY(rs_writer_finish(w));
    if (stats) {
        memset(stats, 0, sizeof *stats);
        stats->points_in = R->part.points;
        stats->splats_out = R->st.splats_out;
        stats->tiles = R->part.grid.tile_count;
        stats->times = R->st.times;
        stats->partition_seconds = d->resumed ? 0 : d->info.partition_seconds;
        stats->total_seconds = rs__now() - d->t0;
        stats->input_format = d->info.input_format;
        stats->input_normals = d->info.input_normals;
        stats->warnings = d->info.warnings;
        stats->tile_points = R->tile_points;
    }
    return 0;
}
