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

/* Load the partition's record and open the tile file of the work directory into the run. */
static int load_part(rs_dist *d)
{
    rs__run *R = d->R;
    unsigned char *buf = NULL;
    size_t size = 0;
    char path[4096], err[600];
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
    dir_path(d, path, sizeof path, "tiles.zst");
    rc = rs__spill_open_file(&R->part.tiles_spill, R->loop, path, d->o.zstd_level, R->part.with_normals, err, sizeof err);
    if (rc < 0) return rs__ctx_fail(d->ctx, rc, "%s", err);
    rs__spill_set_attrs(R->part.tiles_spill, R->part.attr.stride);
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
    rs__wire w = {0};
    rc = rs__wire_put_part(&w, R, &d->info);
    if (rc < 0) rc = rs__ctx_fail(d->ctx, rc, "out of memory");
    if (rc == 0) rc = file_put(d, "part.bin", w.p, w.n);
    rs__wire_free(&w);
    if (rc == 0) rc = file_put(d, "manifest", manifest, strlen(manifest));
    return rc;
}

/* A resumed run's LAS output takes the georeference of a LAS input, which only a reader that reached
 * the end of the input has (the EVLRs follow the points): read the input through once more. */
static int georef_again(rs_dist *d, const char *in_path)
{
    if (d->o.format != RS_FMT_LAS || strcmp(d->info.input_format, "las")) return 0;
    rs_reader *rd = NULL;
    double *xyz = rs__malloc_array(65536, 3 * sizeof(double));
    int rc = xyz ? rs_reader_open_columns(d->ctx, &rd, in_path, d->o.columns) : RS_ENOMEM;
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

int rs_dist_begin(rs_dist *d, const char *in_path, const char *out_path)
{
    char manifest[MANIFEST_MAX], mpath[4096];
    if (!in_path || !out_path) return rs__ctx_fail(d->ctx, RS_EPARAM, "rs_dist_begin: NULL path");
    if (same_file(in_path, out_path))
        return rs__ctx_fail(d->ctx, RS_EPARAM, "%.500s: the output is the input file (give another -o)", out_path);
    if (manifest_text(d, in_path, manifest, sizeof manifest) < 0) return rs__ctx_fail(d->ctx, RS_EPARAM, "input path too long");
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
    rc = d->resumed ? load_part(d) : partition(d, in_path, manifest);
    if (rc == 0 && d->resumed) rc = clear_dir(d, 1);   /* no other rank runs yet */
    if (rc == 0 && d->resumed && R->part.attr.count) rc = rs_writer_set_attributes(R->w, &R->part.attr);
    if (rc == 0 && d->resumed) rc = georef_again(d, in_path);
    if (rc == 0 && R->part.grid.tile_count) rc = run_failed(d, rs__run_tiles_init(R));
    return rc;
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
