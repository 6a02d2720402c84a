/* tmpfile.c - files that leave nothing behind, even after SIGKILL: anonymous files (Linux O_TMPFILE)
 * for temporary data and for an output under construction, which is linked into place only when
 * complete. Where the filesystem (or the system) lacks O_TMPFILE, a temporary name is the fallback:
 * created and unlinked at once for temporary data, ".NAME.tmp.XXXXXX" beside the target for output. */
#ifndef _GNU_SOURCE
#define _GNU_SOURCE /* O_TMPFILE */
#endif
#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "internal.h"

/* 1 if errno e from open(O_TMPFILE) means "not supported here" (a filesystem without it, or a kernel
 * before 3.11, which opens the directory and fails with EISDIR). */
static int tmpfile_unsupported(int e) { return e == EOPNOTSUPP || e == EISDIR || e == EINVAL || e == ENOSYS; }

/* An O_TMPFILE descriptor (flags | O_TMPFILE) in dir, or -errno. */
static int open_anon(const char *dir, int flags)
{
#ifdef O_TMPFILE
    int fd;
    do fd = open(dir, flags | O_TMPFILE | O_CLOEXEC, 0600);
    while (fd < 0 && errno == EINTR);
    return fd < 0 ? -errno : fd;
#else
    (void)dir, (void)flags;
    return -EOPNOTSUPP;
#endif
}

int rs__tmp_anon(const char *dir, const char *prefix, int try_anon)
{
    if (try_anon) {
        int fd = open_anon(dir, O_RDWR);
        if (fd >= 0 || !tmpfile_unsupported(-fd)) return fd;
    }
    char path[4096];
    if ((size_t)snprintf(path, sizeof path, "%s/%s-XXXXXX", dir, prefix) >= sizeof path) return -ENAMETOOLONG;
    int fd = mkstemp(path);
    if (fd < 0) return -errno;
    unlink(path);   /* the descriptor keeps the data */
    return fd;
}

/* "/proc/self/fd/N" of fd in buf: the name linkat follows to the anonymous file. */
static void proc_name(char *buf, size_t size, int fd) { snprintf(buf, size, "/proc/self/fd/%d", fd); }

/* Free what rs__out_create allocated; -e. */
static int create_failed(rs__outfile *o, int e)
{
    free(o->tmp);
    o->tmp = NULL;
    return -e;
}

int rs__out_create(rs__outfile *o, const char *path, unsigned mode, int try_anon)
{
    memset(o, 0, sizeof *o);
    o->fd = -1;
    const char *slash = strrchr(path, '/');
    size_t dir_len = slash ? (size_t)(slash - path) + 1 : 0;
    size_t n = strlen(path) + 24;
    if (!(o->tmp = malloc(n))) return -ENOMEM;
    snprintf(o->tmp, n, "%.*s.%s.tmp.XXXXXX", (int)dir_len, path, path + dir_len);
    if (try_anon) {
        char dir[4096], proc[64], target[16];
        snprintf(dir, sizeof dir, "%.*s", dir_len ? (int)dir_len : 1, dir_len ? path : ".");
        int fd = open_anon(dir, O_WRONLY);
        /* linkat needs /proc (or a capability for AT_EMPTY_PATH): known now, not after the work */
        if (fd >= 0) proc_name(proc, sizeof proc, fd);
        if (fd >= 0 && readlink(proc, target, sizeof target) < 0) close(fd), fd = -EOPNOTSUPP;
        if (fd >= 0) {
            o->fd = fd, o->anon = 1;
            fchmod(fd, mode);
            return 0;
        }
        if (!tmpfile_unsupported(-fd)) return create_failed(o, -fd);
    }
    int fd = mkstemp(o->tmp);
    if (fd < 0) return create_failed(o, errno);
    o->fd = fd, o->named = 1;
    fchmod(fd, mode);
    return 0;
}

/* Link the anonymous file o->fd to a fresh name o->tmp ("...XXXXXX" filled in); 0 or -errno. */
static int link_anon(rs__outfile *o)
{
    char proc[64];
    proc_name(proc, sizeof proc, o->fd);
    size_t n = strlen(o->tmp);
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    uint64_t x = (uint64_t)ts.tv_nsec * 0x9E3779B97F4A7C15u ^ (uint64_t)getpid() << 32 ^ (uint64_t)(uintptr_t)o;
    static const char digits[] = "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789";
    for (int attempt = 0; attempt < 100; attempt++) {
        x ^= x << 13, x ^= x >> 7, x ^= x << 17;   /* xorshift: a new name each attempt */
        for (int i = 0; i < 6; i++) o->tmp[n - 6 + i] = digits[(x >> (6 * i)) % 62];
        if (linkat(AT_FDCWD, proc, AT_FDCWD, o->tmp, AT_SYMLINK_FOLLOW) == 0) return 0;
        if (errno != EEXIST) return -errno;
    }
    return -EEXIST;
}

int rs__out_commit(rs__outfile *o, const char *path)
{
    /* Linked to a temporary name, closed, then renamed: a failure at any step leaves the old file at
     * path untouched (unlinking path and then linking would lose it if the link failed), and readers
     * of path see the old file or the new, never none. */
    if (o->anon) {
        int rc = link_anon(o);
        if (rc < 0) return rc;
        o->anon = 0, o->named = 1;
    }
    int fd = o->fd;
    o->fd = -1;
    if (fd >= 0 && close(fd) < 0) return -errno;
    if (rename(o->tmp, path) < 0) return -errno;
    o->named = 0;
    return 0;
}

void rs__out_abandon(rs__outfile *o)
{
    if (!o->tmp) return;
    if (o->fd >= 0) close(o->fd);
    if (o->named) unlink(o->tmp);
    free(o->tmp);
    memset(o, 0, sizeof *o);
    o->fd = -1;
}
