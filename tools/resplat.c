/* resplat.c - the command line: resample a point cloud (file or stdin) into elliptical splats.
 *
 * A client of include/resplat.h only. Exit status: 0 done, 1 bad usage or runtime error, 2 interrupted
 * (partial output and temporary files removed). Display levels: 0 nothing, 1 errors, 2 summary and
 * warnings (default), 3 progress, 4 detail; -q and -v step through them. */
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <signal.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <strings.h>
#include <time.h>
#include <unistd.h>

#include "resplat.h"

/* Set by SIGINT/SIGTERM, read by the library through rs_stream_opts.cancel. */
static volatile int g_cancel;

static void on_signal(int sig)
{
    (void)sig;
    g_cancel = 1;
}

typedef struct cli {
    const char *prog;      /* the program's name in messages ("resplat") */
    int mpi;               /* 1 in resplat-mpi (which includes this file): --work-dir is an option */
    const char *work_dir;  /* --work-dir (resplat-mpi) */
    int silent;            /* no messages, no help (resplat-mpi's ranks but 0, while parsing) */
    rs_params params;
    rs_stream_opts stream;
    const char *in, *out;
    int verbosity;
    int progress;          /* -1 auto (stderr is a terminal), 0 off, 1 on */
    int progress_shown;    /* a progress line may be open on stderr (a warning starts a new line) */
    int force;
    int paper_opts, size_opts; /* --threshold/--weights/--max-cluster, --target/--ratio/--max-error seen */
    int ratio_given;
    int format_given;
    double last_progress;  /* wall time of the last progress line */
    double start;
    const char *stats_path;     /* --stats: FILE or "-" (NULL: none) */
    char *stats_tmp;            /* its temporary name beside it, from after the run until renamed */
    FILE *stats;                /* open on stats_tmp (or stdout, or a non-regular file) */
    int stats_late;             /* a regular file: stats_tmp is created only after the run */
    char **warnings;            /* every warning shown (or that -q kept quiet), for --stats */
    size_t warning_count, warning_cap;
} cli;

static void usage(const cli *c, FILE *f)
{
    fprintf(f,
            "usage: %s [options] IN|- [-o OUT|-]%s\n"
            "Resample a point cloud into curvature-aware elliptical splats (Miao, Pajarola, Feng).\n"
            "Input formats are detected from content: PLY (ascii, binary LE/BE), LAS, OBJ, XYZ/PTS text,\n"
            "and any of them zstd-compressed. '-' reads stdin / writes stdout.\n\n"
            "size (default: --ratio 5%%):\n"
            "  --target N          N splats (streaming: spread over the tiles by their point count)\n"
            "  --ratio F           F splats per input point: 0.05 or 5%%\n"
            "  --max-error E       every point within E of its splat's disc; E%% = percent of the\n"
            "                      bounding-box diagonal. With --target or --ratio, splits further\n"
            "                      where the count alone leaves a point farther than E\n"
            "  Any of these three replaces the paper's rule below (those options are then ignored);\n"
            "  --target wins over --ratio. Giving only the paper's options selects the paper's rule.\n"
            "method (the paper's rule: used when --threshold, --weights or --max-cluster is given):\n"
            "  --threshold T       split while w_pos*D_pos + w_nrm*D_nrm > T        (0.10)\n"
            "  --weights WP,WN     weights of the position and normal variation    (0.2,0.8)\n"
            "  --max-cluster N     split while a cluster holds more than N points  (30)\n"
            "  --k N               nearest neighbours per point                    (16)\n"
            "  --cone DEG          normal cone of the adaptive neighbourhood       (15)\n"
            "  --sigma-pos S       spatial Gaussian profile                        (3.0)\n"
            "  --sigma-normal S    normal Gaussian profile                         (10.0)\n"
            "  --max-iter N        mean-shift iteration cap                        (30)\n"
            "  --tolerance E       mean-shift convergence, relative to bandwidth   (1e-3)\n"
            "  --raw-centroid      splat centre = cluster centroid (not projected on the surface)\n"
            "engine:\n"
            "  -j N                worker threads                                  (1)\n"
            "  --memory SIZE       memory budget, e.g. 256M, 2G (like sort -S)     (512M)\n"
            "  --tmp DIR           directory for temporary tile files    ($TMPDIR or /tmp)\n"
            "  --tile-points N     target core points per tile (default: from the budget)\n"
            "  --zstd-level N      compression level of tile files                 (1)\n"
            "input:\n"
            "  --columns LIST      text input's columns, e.g. x,y,z,intensity,red,green,blue\n"
            "                      (x y z needed; nx ny nz are the normals; other names are attributes)\n"
            "  --attributes A      attributes carried per splat: all, none, or a list such as\n"
            "                      red,green,blue,intensity (rgb = the three colours)   (all)\n"
            "output:\n"
            "  -o OUT              output file, '-' for stdout                     (-)\n"
            "  --format F          ply (binary LE), ply-ascii, ply-be, xyz, las    (from the\n"
            "                      name of OUT: .ply .las .xyz .txt; else ply)\n"
            "  --stats FILE        the run's summary as JSON to FILE ('-': stdout, with -o FILE)\n"
            "  -f                  write binary output to a terminal anyway\n"
            "  -q, -v              less / more messages; --[no-]progress forces the progress line\n"
            "  -h, --help          this help;  -V, --version  the version\n",
            c->prog, c->mpi ? " --work-dir DIR" : "");
    if (c->mpi)
        fprintf(f, "distributed (under mpirun or srun):\n"
                   "  --work-dir DIR      directory every rank can reach (a shared filesystem): the\n"
                   "                      partition and the tile results; a rerun with the same\n"
                   "                      arguments resumes from it\n");
}

/* Prints "resplat: message" at level >= 1; returns 1 (the exit status of an error). */
static int fail(const cli *c, const char *fmt, ...)
{
    if (c->verbosity >= 1 && !c->silent) {
        va_list ap;
        va_start(ap, fmt);
        fprintf(stderr, "%s: ", c->prog);
        vfprintf(stderr, fmt, ap);
        fputc('\n', stderr);
        va_end(ap);
    }
    return 1;
}

/* Record a warning for --stats and print "resplat: warning: message" at level >= 2, once: a message
 * already recorded is neither printed nor kept again. */
static void warn(cli *c, const char *msg)
{
    for (size_t i = 0; i < c->warning_count; i++)
        if (!strcmp(c->warnings[i], msg)) return;
    if (c->verbosity >= 2 && !c->silent) fprintf(stderr, "%s%s: warning: %s\n", c->progress_shown ? "\n" : "", c->prog, msg);
    if (c->warning_count == c->warning_cap) {
        size_t cap = c->warning_cap ? 2 * c->warning_cap : 16;
        char **w = realloc(c->warnings, cap * sizeof *w);
        if (!w) return;
        c->warnings = w;
        c->warning_cap = cap;
    }
    char *copy = malloc(strlen(msg) + 1);
    if (copy) c->warnings[c->warning_count++] = strcpy(copy, msg);
}

/* The library's warning callback (rs_stream_opts.warning): the reader's warnings. */
static void on_warning(void *user, const char *msg)
{
    warn(user, msg);
}

/* Length of the plain decimal number at the start of s (optional sign, digits with at most one '.',
 * optional exponent), 0 if there is none. strtod alone would also take spaces, hex, "inf" and "nan". */
static size_t decimal_prefix(const char *s)
{
    size_t i = (s[0] == '+' || s[0] == '-'), digits = 0;
    for (; s[i] >= '0' && s[i] <= '9'; i++) digits++;
    if (s[i] == '.')
        for (i++; s[i] >= '0' && s[i] <= '9'; i++) digits++;
    if (!digits) return 0;
    if (s[i] == 'e' || s[i] == 'E') {
        size_t j = i + 1 + (s[i + 1] == '+' || s[i + 1] == '-');
        if (s[j] >= '0' && s[j] <= '9') {
            while (s[j] >= '0' && s[j] <= '9') j++;
            i = j;
        }
    }
    return i;
}

/* Parse a double option value within [lo, hi]. */
static int parse_double(const cli *c, const char *flag, const char *s, double lo, double hi, double *out)
{
    size_t n = s ? decimal_prefix(s) : 0;
    errno = 0;
    double v = n ? strtod(s, NULL) : 0;
    if (!n || s[n] || errno || !isfinite(v) || v < lo || v > hi)
        return fail(c, "%s: expected a decimal number in [%g, %g], got '%s'", flag, lo, hi, s ? s : "");
    *out = v;
    return 0;
}

/* Parse a whole-number option value within [lo, hi] ("1.5" is refused, not truncated). */
static int parse_whole(const cli *c, const char *flag, const char *s, double lo, double hi, double *out)
{
    if (parse_double(c, flag, s, lo, hi, out)) return 1;
    if (*out != floor(*out)) return fail(c, "%s: expected a whole number, got '%s'", flag, s);
    return 0;
}

static int parse_uint(const cli *c, const char *flag, const char *s, double lo, double hi, unsigned *out)
{
    double v;
    if (parse_whole(c, flag, s, lo, hi, &v)) return 1;
    *out = (unsigned)v;
    return 0;
}

/* "256M", "2G", "1048576", "64k": bytes, binary multiples. */
static int parse_size(const cli *c, const char *flag, const char *s, uint64_t *out)
{
    size_t n = s && s[0] != '+' && s[0] != '-' ? decimal_prefix(s) : 0;
    const char *end = s ? s + n : NULL;
    errno = 0;
    double v = n ? strtod(s, NULL) : 0;
    if (!n || errno || !(v > 0)) return fail(c, "%s: expected a size like 256M, got '%s'", flag, s ? s : "");
    double mul = 1;
    switch (*end) {
    case 'k': case 'K': mul = 1024.0; end++; break;
    case 'm': case 'M': mul = 1024.0 * 1024; end++; break;
    case 'g': case 'G': mul = 1024.0 * 1024 * 1024; end++; break;
    case 't': case 'T': mul = 1024.0 * 1024 * 1024 * 1024; end++; break;
    default: break;
    }
    if (*end == 'B' || *end == 'b') end++;
    if (*end || v * mul > 1e18) return fail(c, "%s: expected a size like 256M, got '%s'", flag, s);
    *out = (uint64_t)(v * mul);
    return 0;
}

static int parse_format(const cli *c, const char *s, rs_format *out)
{
    if (s && strcmp(s, "ply") == 0) *out = RS_FMT_PLY_BIN;
    else if (s && strcmp(s, "ply-ascii") == 0) *out = RS_FMT_PLY_ASCII;
    else if (s && strcmp(s, "ply-be") == 0) *out = RS_FMT_PLY_BE;
    else if (s && strcmp(s, "xyz") == 0) *out = RS_FMT_XYZ;
    else if (s && strcmp(s, "las") == 0) *out = RS_FMT_LAS;
    else return fail(c, "--format: expected ply, ply-ascii, ply-be, xyz or las, got '%s'", s ? s : "");
    return 0;
}

/* The output format from the name of -o when --format is absent: .ply, .las, .xyz (or .txt); "-" and a
 * name without an extension get the default (PLY). .laz and unknown extensions are refused here,
 * before any work, so nothing is written. */
static int format_from_name(cli *c, int format_given)
{
    const char *base = strrchr(c->out, '/');
    base = base ? base + 1 : c->out;
    const char *dot = strrchr(base, '.');
    if (!strcmp(c->out, "-") || !dot || dot == base) return 0;
    if (!strcasecmp(dot, ".laz"))
        return fail(c, "%s: LAZ is not written (Debian has no LASzip library); write .las and compress it "
                       "with laszip or pdal translate", c->out);
    if (format_given) return 0;
    if (!strcasecmp(dot, ".ply")) c->stream.format = RS_FMT_PLY_BIN;
    else if (!strcasecmp(dot, ".las")) c->stream.format = RS_FMT_LAS;
    else if (!strcasecmp(dot, ".xyz") || !strcasecmp(dot, ".txt")) c->stream.format = RS_FMT_XYZ;
    else return fail(c, "%s: unknown output extension '%s' (.ply, .las, .xyz or .txt; or give --format)",
                     c->out, dot);
    return 0;
}

static int parse_weights(cli *c, const char *s)
{
    char buf[128];
    if (!s || strlen(s) >= sizeof buf || !strchr(s, ','))
        return fail(c, "--weights: expected WPOS,WNRM such as 0.2,0.8, got '%s'", s ? s : "");
    strcpy(buf, s);
    char *comma = strchr(buf, ',');
    *comma = 0;
    if (parse_double(c, "--weights", buf, 0, 1e6, &c->params.w_pos)) return 1;
    return parse_double(c, "--weights", comma + 1, 0, 1e6, &c->params.w_normal);
}

/* "0.05" or "5%" into a fraction (5% = 0.05) within (0, hi]; *pct = 1 if given with '%'. */
static int parse_fraction(const cli *c, const char *flag, const char *s, double hi, double *out, int *pct)
{
    char buf[64];
    size_t len = s ? strlen(s) : 0;
    *pct = len > 0 && len < sizeof buf && s[len - 1] == '%';
    if (*pct) {
        memcpy(buf, s, len - 1);
        buf[len - 1] = 0;
    }
    const char *num = *pct ? buf : s;
    size_t n = num ? decimal_prefix(num) : 0;
    double v = n && !num[n] ? strtod(num, NULL) : 0, top = *pct ? 100 * hi : hi;
    if (!(v > 0 && v <= top))   /* the message quotes the argument as given, '%' and all */
        return fail(c, "%s: expected a decimal number in (0, %g] or a percentage, got '%s'", flag, hi, s ? s : "");
    *out = *pct ? v / 100 : v;
    return 0;
}

/* --target, --ratio, --max-error; returns 1 on a bad value, -1 if the flag is not one of these. */
static int parse_size_opt(cli *c, const char *f, const char *v)
{
    rs_params *p = &c->params;
    int pct;
    if (!strcmp(f, "--target")) {
        double t;
        if (parse_whole(c, f, v, 1, 4294967295.0, &t)) return 1;
        p->target_count = (uint64_t)t;
    } else if (!strcmp(f, "--ratio")) {
        if (parse_fraction(c, f, v, 1, &p->target_ratio, &pct)) return 1;
        c->ratio_given = 1;
    } else if (!strcmp(f, "--max-error")) {
        if (parse_fraction(c, f, v, 1e300, &p->max_error, &pct)) return 1;
        if (pct && p->max_error > 1) return fail(c, "%s: at most 100%%, got '%s'", f, v);
        p->max_error_relative = pct;
    } else {
        return -1;
    }
    c->size_opts = 1;
    return 0;
}

/* Options that take a value; returns 1 on a bad value, -1 if the flag is not one of these. */
static int parse_valued(cli *c, const char *f, const char *v)
{
    rs_params *p = &c->params;
    int size = parse_size_opt(c, f, v);
    if (size >= 0) return size;
    if (!strcmp(f, "--threshold") || !strcmp(f, "--weights") || !strcmp(f, "--max-cluster")) c->paper_opts = 1;
    if (!strcmp(f, "--threshold")) return parse_double(c, f, v, 0, 1e6, &p->threshold);
    if (!strcmp(f, "--weights")) return parse_weights(c, v);
    if (!strcmp(f, "--max-cluster")) return parse_uint(c, f, v, 1, 1e7, &p->max_cluster);
    if (!strcmp(f, "--k")) return parse_uint(c, f, v, 3, 255, &p->k);
    if (!strcmp(f, "--cone")) return parse_double(c, f, v, 0.1, 180, &p->cone_deg);
    if (!strcmp(f, "--sigma-pos")) return parse_double(c, f, v, 1e-3, 1e6, &p->sigma_pos);
    if (!strcmp(f, "--sigma-normal")) return parse_double(c, f, v, 1e-3, 1e6, &p->sigma_normal);
    if (!strcmp(f, "--max-iter")) return parse_uint(c, f, v, 1, 1e5, &p->max_iter);
    if (!strcmp(f, "--tolerance")) return parse_double(c, f, v, 1e-12, 1, &p->tolerance);
    if (!strcmp(f, "-j")) return parse_uint(c, f, v, 1, 256, &p->threads);
    if (!strcmp(f, "--memory")) return parse_size(c, f, v, &c->stream.memory_bytes);
    if (!strcmp(f, "--tmp")) return (c->stream.tmp_dir = v) ? 0 : fail(c, "--tmp: missing directory");
    if (!strcmp(f, "--work-dir") && c->mpi) return (c->work_dir = v) && *v ? 0 : fail(c, "--work-dir: missing directory");
    if (!strcmp(f, "--tile-points")) return parse_double(c, f, v, 16, 1e12, &c->stream.tile_points);
    if (!strcmp(f, "--zstd-level")) {
        double lvl;
        if (parse_whole(c, f, v, -7, 22, &lvl)) return 1;
        c->stream.zstd_level = (int)lvl;
        return 0;
    }
    if (!strcmp(f, "--format")) return c->format_given = 1, parse_format(c, v, &c->stream.format);
    if (!strcmp(f, "-o")) return (c->out = v) ? 0 : fail(c, "-o: missing output path");
    if (!strcmp(f, "--stats")) return (c->stats_path = v) ? 0 : fail(c, "--stats: missing file ('-' for stdout)");
    if (!strcmp(f, "--columns")) return (c->stream.columns = v) ? 0 : fail(c, "--columns: missing column names");
    if (!strcmp(f, "--attributes"))
        return (c->stream.attributes = v) && *v ? 0 : fail(c, "--attributes: missing value (all, none or a list of names)");
    return -1;
}

/* Flags without a value; returns 1 if f is one, 0 if not. Sets *done for -h / -V. */
static int parse_flag(cli *c, const char *f, int *done)
{
    if (!strcmp(f, "-h") || !strcmp(f, "--help")) *done = 1, c->silent ? (void)0 : usage(c, stdout);
    else if (!strcmp(f, "-V") || !strcmp(f, "--version")) *done = 1, c->silent ? 0 : printf("%s %s\n", c->prog, RS_VERSION_STRING);
    else if (!strcmp(f, "-q")) c->verbosity = c->verbosity > 0 ? c->verbosity - 1 : 0;
    else if (!strcmp(f, "-v")) c->verbosity++;
    else if (!strcmp(f, "-f")) c->force = 1;
    else if (!strcmp(f, "--raw-centroid")) c->params.raw_centroid = 1;
    else if (!strcmp(f, "--progress")) c->progress = 1;
    else if (!strcmp(f, "--no-progress")) c->progress = 0;
    else return 0;
    return 1;
}

/* The size rule in force: the library's default ratio unless the user chose a rule. A size option
 * zeroes the size settings it did not name (--max-error alone: as few splats as the bound allows);
 * the paper's options alone select the paper's rule (no size control). */
static void apply_size_mode(cli *c)
{
    rs_params *p = &c->params;
    if (c->size_opts && !c->ratio_given) p->target_ratio = 0;
    if (!c->size_opts && c->paper_opts) p->target_ratio = 0;
    if (c->size_opts && c->paper_opts)
        warn(c, "--target/--ratio/--max-error given: --threshold, --weights and --max-cluster are ignored");
}

/* Parse argv into c. Returns 0 to run, 1 on bad usage, -1 when done (help/version printed). */
static int parse_args(cli *c, int argc, char **argv)
{
    int only_paths = 0, done = 0;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        if (only_paths || a[0] != '-' || !strcmp(a, "-")) {
            if (c->in) return fail(c, "more than one input ('%s' and '%s'); see --help", c->in, a);
            c->in = a;
            continue;
        }
        if (!strcmp(a, "--")) {
            only_paths = 1;
            continue;
        }
        if (parse_flag(c, a, &done)) {
            if (done) return -1;
            continue;
        }
        const char *eq = strchr(a, '=');
        char name[64];
        const char *val;
        if (a[1] == 'j' && a[2]) {   /* -j2 */
            snprintf(name, sizeof name, "-j");
            val = a + 2;
        } else if (eq && a[1] == '-' && (size_t)(eq - a) < sizeof name) {
            memcpy(name, a, (size_t)(eq - a));
            name[eq - a] = 0;
            val = eq + 1;
        } else {
            snprintf(name, sizeof name, "%s", a);
            val = i + 1 < argc ? argv[++i] : NULL;
        }
        int rc = parse_valued(c, name, val);
        if (rc < 0) return fail(c, "unknown option '%s'; see --help", a);
        if (rc) return 1;
    }
    if (!c->in) return fail(c, "no input given; see --help");
    if (c->mpi && !c->work_dir) return fail(c, "--work-dir DIR is needed (a directory every rank can reach)");
    if (!c->out) c->out = "-";
    if (c->stats_path && !strcmp(c->stats_path, "-") && !strcmp(c->out, "-"))
        return fail(c, "--stats -: the splats go to stdout too; give -o FILE or --stats FILE");
    if (c->stats_path && strcmp(c->stats_path, "-") && (!strcmp(c->stats_path, c->out) || !strcmp(c->stats_path, c->in)))
        return fail(c, "--stats %s: the same file as the %s", c->stats_path, strcmp(c->stats_path, c->in) ? "output" : "input");
    if (format_from_name(c, c->format_given)) return 1;
    apply_size_mode(c);
    return 0;
}

static double now_seconds(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

#ifndef RESPLAT_CLI_NO_MAIN   /* resplat-mpi.c includes this file for the parser, the messages and --stats */
/* Progress line on stderr, at most 5 updates a second. */
static void on_progress(void *user, uint64_t points, uint64_t tiles_done, uint64_t tiles_total)
{
    cli *c = user;
    double t = now_seconds();
    if (t - c->last_progress < 0.2 && tiles_done != tiles_total) return;
    c->last_progress = t;
    double el = t - c->start, rate = el > 0 ? (double)points / el : 0;
    if (tiles_total) {
        double eta = tiles_done ? el * (double)(tiles_total - tiles_done) / (double)tiles_done : 0;
        fprintf(stderr, "\rresplat: %llu points read, tiles %llu/%llu, %.2f M points/s, ETA %.0f s   ",
                (unsigned long long)points, (unsigned long long)tiles_done, (unsigned long long)tiles_total,
                rate / 1e6, eta);
    } else {
        fprintf(stderr, "\rresplat: %llu points read, %.2f M points/s   ", (unsigned long long)points, rate / 1e6);
    }
}

#endif

/* The human summary on stderr: wall seconds of the run, then the stages' CPU seconds (summed over the
 * workers, so with -j N they may add up to more than the wall time). */
static void summary(const cli *c, const rs_stream_stats *st)
{
    double pct = st->points_in ? 100.0 * (double)st->splats_out / (double)st->points_in : 0;
    fprintf(stderr,
            "%s: %llu points in, %llu splats out (%.2f%%) in %.3f s: differential %.3f s CPU, "
            "mean-shift iteration %.3f s CPU, mean-shift clustering %.3f s CPU\n",
            c->prog, (unsigned long long)st->points_in, (unsigned long long)st->splats_out, pct, st->total_seconds,
            st->times.differential, st->times.iteration, st->times.clustering);
    if (c->verbosity >= 4)
        fprintf(stderr, "%s: %llu tiles, partition %.3f s\n", c->prog, (unsigned long long)st->tiles,
                st->partition_seconds);
}

/* ---- --stats: the run's summary as JSON ---------------------------------------------------------- */

/* Length of the well-formed UTF-8 sequence at s (1-4), or 0 if there is none there. */
static size_t utf8_len(const unsigned char *s)
{
    size_t n = s[0] < 0x80 ? 1 : (s[0] & 0xe0) == 0xc0 ? 2 : (s[0] & 0xf0) == 0xe0 ? 3 : (s[0] & 0xf8) == 0xf0 ? 4 : 0;
    if (n == 2 && s[0] < 0xc2) return 0;   /* overlong */
    for (size_t i = 1; i < n; i++)
        if ((s[i] & 0xc0) != 0x80) return 0;
    return n;
}

/* s as a JSON string: quotes, backslashes and control characters escaped, a byte that is not UTF-8
 * (a path can hold any) written as U+FFFD. */
static void json_str(FILE *f, const char *s)
{
    fputc('"', f);
    for (const unsigned char *p = (const unsigned char *)s; *p;) {
        size_t n = utf8_len(p);
        if (*p == '"' || *p == '\\') fprintf(f, "\\%c", *p);
        else if (*p < 0x20) fprintf(f, "\\u%04x", *p);
        else if (n == 0) fputs("\\ufffd", f);
        else fwrite(p, 1, n, f);
        p += n ? n : 1;
    }
    fputc('"', f);
}

/* Open c->stats on a temporary ".NAME.tmp.XXXXXX" beside the --stats file, with the old file's mode
 * (or 0644). 0, or -1 with errno set. */
static int stats_temp(cli *c)
{
    struct stat old;
    int exists = stat(c->stats_path, &old) == 0;
    const char *slash = strrchr(c->stats_path, '/');
    size_t dir_len = slash ? (size_t)(slash - c->stats_path) + 1 : 0, n = strlen(c->stats_path) + 16;
    int fd = (c->stats_tmp = malloc(n)) ? 0 : -1;
    if (c->stats_tmp) {
        snprintf(c->stats_tmp, n, "%.*s.%s.tmp.XXXXXX", (int)dir_len, c->stats_path, c->stats_path + dir_len);
        fd = mkstemp(c->stats_tmp);
    }
    if (fd >= 0) fchmod(fd, exists ? (old.st_mode & 07777) : 0644);
    if (fd >= 0 && !(c->stats = fdopen(fd, "w"))) close(fd), unlink(c->stats_tmp);
    if (fd < 0 || !c->stats) free(c->stats_tmp), c->stats_tmp = NULL;
    return c->stats ? 0 : -1;
}

/* Open the --stats output before the run (an unwritable place fails before the work): stdout for "-",
 * a non-regular file (a pipe, /dev/stderr) directly; a regular file is only tried now (its temporary
 * created and removed) and written after the run, so that a run killed meanwhile leaves nothing. */
static int stats_open(cli *c)
{
    struct stat old;
    int exists = stat(c->stats_path, &old) == 0;
    if (!strcmp(c->stats_path, "-")) c->stats = stdout;
    else if (exists && !S_ISREG(old.st_mode)) c->stats = fopen(c->stats_path, "w");
    else if (stats_temp(c) == 0) {
        fclose(c->stats);
        c->stats = NULL;
        unlink(c->stats_tmp);
        free(c->stats_tmp);
        c->stats_tmp = NULL;
        c->stats_late = 1;
        return 0;
    }
    return c->stats ? 0 : fail(c, "--stats: %s: %s", c->stats_path, strerror(errno));
}

/* Close the --stats output: renamed into place if ok, else removed. 0 or 1 after a message. */
static int stats_close(cli *c, int ok)
{
    if (!c->stats) return 0;
    int bad = ferror(c->stats) != 0;
    bad |= c->stats == stdout ? fflush(c->stats) != 0 : fclose(c->stats) != 0;
    c->stats = NULL;
    if (c->stats_tmp && (!ok || bad || rename(c->stats_tmp, c->stats_path) != 0)) {
        bad |= ok;
        unlink(c->stats_tmp);
    }
    free(c->stats_tmp);
    c->stats_tmp = NULL;
    return ok && bad ? fail(c, "--stats: %s: write failed", c->stats_path) : 0;
}

static const char *format_name(rs_format f)
{
    switch (f) {
    case RS_FMT_PLY_BIN: return "ply";
    case RS_FMT_PLY_ASCII: return "ply-ascii";
    case RS_FMT_PLY_BE: return "ply-be";
    case RS_FMT_XYZ: return "xyz";
    case RS_FMT_LAS: return "las";
    }
    return "unknown";
}

/* Which size rule the parameters select (rs_params, "Size control"). */
static const char *size_rule(const rs_params *p)
{
    if (p->target_count) return p->max_error > 0 ? "target+max-error" : "target";
    if (p->target_ratio > 0) return p->max_error > 0 ? "ratio+max-error" : "ratio";
    return p->max_error > 0 ? "max-error" : "paper";
}

/* "parameters": every setting in force (the ctx's, after checking, and the engine's). */
static void stats_params(const cli *c, FILE *f, const rs_params *p, const rs_stream_stats *st)
{
    const char *tmp = c->stream.tmp_dir ? c->stream.tmp_dir : getenv("TMPDIR");
    fprintf(f, "  \"parameters\": {\n    \"size_rule\": \"%s\",\n    \"target\": %llu,\n    \"ratio\": %.17g,\n",
            size_rule(p), (unsigned long long)p->target_count, p->target_ratio);
    fprintf(f, "    \"max_error\": %.17g,\n    \"max_error_relative\": %s,\n", p->max_error,
            p->max_error_relative ? "true" : "false");
    fprintf(f, "    \"threshold\": %.17g,\n    \"weights\": [%.17g, %.17g],\n    \"max_cluster\": %u,\n",
            p->threshold, p->w_pos, p->w_normal, p->max_cluster);
    fprintf(f, "    \"k\": %u,\n    \"cone_deg\": %.17g,\n    \"sigma_pos\": %.17g,\n    \"sigma_normal\": %.17g,\n",
            p->k, p->cone_deg, p->sigma_pos, p->sigma_normal);
    fprintf(f, "    \"max_iter\": %u,\n    \"tolerance\": %.17g,\n    \"raw_centroid\": %s,\n    \"threads\": %u,\n",
            p->max_iter, p->tolerance, p->raw_centroid ? "true" : "false", p->threads);
    fprintf(f, "    \"memory_bytes\": %llu,\n    \"tile_points\": %.17g,\n    \"tile_points_given\": %s,\n",
            (unsigned long long)c->stream.memory_bytes, st->tile_points, c->stream.tile_points > 0 ? "true" : "false");
    fprintf(f, "    \"zstd_level\": %d,\n    \"tmp_dir\": ", c->stream.zstd_level);
    json_str(f, tmp && tmp[0] ? tmp : "/tmp");
    fputs("\n  },\n", f);
}

/* The whole JSON document of a finished run. */
static void stats_write(const cli *c, const rs_params *p, const rs_stream_stats *st)
{
    FILE *f = c->stats;
    struct rusage ru;
    memset(&ru, 0, sizeof ru);
    getrusage(RUSAGE_SELF, &ru);
    double cpu = (double)ru.ru_utime.tv_sec + 1e-6 * (double)ru.ru_utime.tv_usec + (double)ru.ru_stime.tv_sec +
                 1e-6 * (double)ru.ru_stime.tv_usec;
    fprintf(f, "{\n  \"program\": \"%s\",\n  \"version\": \"%s\",\n  \"input\": {\n    \"path\": ", c->prog, RS_VERSION_STRING);
    json_str(f, c->in);
    fputs(",\n    \"format\": ", f);
    json_str(f, st->input_format ? st->input_format : "");
    fprintf(f, ",\n    \"points\": %llu,\n    \"attributes\": [\"position\"%s",
            (unsigned long long)st->points_in, st->input_normals ? ", \"normal\"" : "");
    for (unsigned i = 0; i < st->attributes.count; i++) {
        fputs(", ", f);
        json_str(f, st->attributes.attr[i].name);
    }
    fputs("]\n  },\n", f);
    fputs("  \"output\": {\n    \"path\": ", f);
    json_str(f, c->out);
    fprintf(f, ",\n    \"format\": \"%s\",\n    \"splats\": %llu,\n    \"ratio\": %.17g\n  },\n",
            format_name(c->stream.format), (unsigned long long)st->splats_out,
            st->points_in ? (double)st->splats_out / (double)st->points_in : 0.0);
    stats_params(c, f, p, st);
    fprintf(f, "  \"tiles\": %llu,\n", (unsigned long long)st->tiles);
    fprintf(f, "  \"wall_seconds\": {\"partition\": %.6f, \"tiles_and_output\": %.6f, \"total\": %.6f},\n",
            st->partition_seconds, st->total_seconds - st->partition_seconds, st->total_seconds);
    fprintf(f, "  \"cpu_seconds\": {\"differential\": %.6f, \"iteration\": %.6f, \"clustering\": %.6f, "
               "\"process\": %.6f},\n", st->times.differential, st->times.iteration, st->times.clustering, cpu);
    fprintf(f, "  \"peak_rss_bytes\": %llu,\n  \"warnings\": [", (unsigned long long)ru.ru_maxrss * 1024ull);
    for (size_t i = 0; i < c->warning_count; i++) {
        fputs(i ? ",\n    " : "\n    ", f);
        json_str(f, c->warnings[i]);
    }
    fputs(c->warning_count ? "\n  ]\n}\n" : "]\n}\n", f);
}

/* Install the SIGINT/SIGTERM handlers that ask the library to stop and clean up. SIGPIPE is ignored:
 * a reader that closes the output pipe early (`resplat IN -o - | head`) makes the write fail with
 * EPIPE, which the library reports and cleans up after, instead of killing the process mid-run. */
static void install_signals(void)
{
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
    sa.sa_handler = SIG_IGN;
    sigaction(SIGPIPE, &sa, NULL);
}

/* Free what the CLI holds. */
static void cli_free(cli *c)
{
    for (size_t i = 0; i < c->warning_count; i++) free(c->warnings[i]);
    free(c->warnings);
}

#ifndef RESPLAT_CLI_NO_MAIN
/* Check the ctx's parameters, the terminal and the budget, then run; the exit status. */
static int run(cli *c, rs_ctx *ctx)
{
    if (rs_ctx_set_params(ctx, &c->params) < 0) return fail(c, "%s", rs_ctx_last_error(ctx));
    if (c->stream.format != RS_FMT_XYZ && c->stream.format != RS_FMT_PLY_ASCII && !c->force &&
        !strcmp(c->out, "-") && isatty(STDOUT_FILENO))
        return fail(c, "refusing to write binary output to a terminal (use -o FILE, or -f)");
    uint64_t min_memory = rs_estimate_memory(ctx);
    if (c->stream.memory_bytes < min_memory)
        return fail(c, "--memory: at least %lluM is needed", (unsigned long long)((min_memory + (1 << 20) - 1) >> 20));
    if (c->stats_path && stats_open(c)) return 1;
    int show_progress = c->progress == 1 || (c->progress == -1 && c->verbosity >= 2 && isatty(STDERR_FILENO));
    if (c->verbosity < 1) show_progress = 0;
    c->start = now_seconds();
    c->stream.cancel = &g_cancel;
    if (show_progress) c->stream.progress = on_progress, c->stream.progress_user = c, c->progress_shown = 1;
    c->stream.warning = on_warning, c->stream.warning_user = c;
    install_signals();
    rs_stream_stats st;
    memset(&st, 0, sizeof st);
    int rc = rs_stream_run(ctx, c->in, c->out, &c->stream, &st);
    if (show_progress) fputc('\n', stderr);
    int status = 0;
    if (rc == RS_EINTERRUPTED || g_cancel) {
        if (c->verbosity >= 1) fprintf(stderr, "resplat: interrupted; partial output removed\n");
        status = 2;
    } else if (rc < 0) {
        const char *detail = rs_ctx_last_error(ctx);
        status = fail(c, "%s", detail[0] ? detail : rs_strerror(rc));
    } else {
        if (c->verbosity >= 2) summary(c, &st);
        if (c->stats_late && stats_temp(c) < 0) status = fail(c, "--stats: %s: %s", c->stats_path, strerror(errno));
        if (c->stats) stats_write(c, rs_ctx_params(ctx), &st);
    }
    int srs = stats_close(c, status == 0);
    return status ? status : srs;
}

int main(int argc, char **argv)
{
    cli c;
    memset(&c, 0, sizeof c);
    c.params = rs_params_default();
    c.stream = rs_stream_opts_default();
    c.prog = "resplat";
    c.verbosity = 2;
    c.progress = -1;
    int prc = parse_args(&c, argc, argv);
    if (prc) {
        cli_free(&c);
        return prc < 0 ? 0 : 1;
    }
    rs_ctx *ctx = NULL;
    int status = rs_ctx_create(&ctx) < 0 ? fail(&c, "out of memory") : run(&c, ctx);
    rs_ctx_free(ctx);
    cli_free(&c);
    return status;
}
#endif /* RESPLAT_CLI_NO_MAIN */
