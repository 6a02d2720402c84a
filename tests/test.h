/* test.h - a minimal test harness (libuv's task.h style): each tests/test_<stage>.c is a program whose
 * main() calls RUN_TEST for each case; `prog NAME` runs one case, `prog --list` lists them. A case that
 * cannot run here (shared data absent) calls SKIP("reason") and is counted as skipped, not passed. */
#ifndef RS_TEST_H
#define RS_TEST_H

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "resplat.h"

extern int rs_test_failures;
extern int rs_test_checks;

#define ASSERT_TRUE(c)                                                                  \
    do {                                                                                \
        rs_test_checks++;                                                               \
        if (!(c)) {                                                                     \
            fprintf(stderr, "%s:%d: assertion failed: %s\n", __FILE__, __LINE__, #c);   \
            rs_test_failures++;                                                         \
            return;                                                                     \
        }                                                                               \
    } while (0)

#define ASSERT_EQ(a, b)                                                                 \
    do {                                                                                \
        long long rs__a = (long long)(a), rs__b = (long long)(b);                       \
        rs_test_checks++;                                                               \
        if (rs__a != rs__b) {                                                           \
            fprintf(stderr, "%s:%d: %s == %s failed: %lld vs %lld\n", __FILE__, __LINE__, \
                    #a, #b, rs__a, rs__b);                                              \
            rs_test_failures++;                                                         \
            return;                                                                     \
        }                                                                               \
    } while (0)

#define ASSERT_NEAR(a, b, tol)                                                          \
    do {                                                                                \
        double rs__a = (double)(a), rs__b = (double)(b), rs__t = (double)(tol);         \
        rs_test_checks++;                                                               \
        if (!(fabs(rs__a - rs__b) <= rs__t)) {                                          \
            fprintf(stderr, "%s:%d: |%s - %s| <= %s failed: %.9g vs %.9g (tol %.3g)\n",  \
                    __FILE__, __LINE__, #a, #b, #tol, rs__a, rs__b, rs__t);             \
            rs_test_failures++;                                                         \
            return;                                                                     \
        }                                                                               \
    } while (0)

/* Ends the current case as skipped: prints "SKIP <case>: <reason>" on stderr. Only inside a case. */
#define SKIP(reason)                                                                    \
    do {                                                                                \
        rs_test_skip(reason);                                                           \
        return;                                                                         \
    } while (0)
void rs_test_skip(const char *reason);

/* Runs fn if no filter was given or the filter equals its name; counts it as passed, failed or skipped. */
#define RUN_TEST(fn) rs_test_run(#fn, fn, argc, argv)
void rs_test_run(const char *name, void (*fn)(void), int argc, char **argv);
/* Prints "<prog>: N passed, N failed, N skipped" on stdout (tests/run.sh reads this line) and returns the
 * exit code: 0 if no case failed (skips do not fail), 1 otherwise. */
int rs_test_finish(const char *prog);

/* Path of a file under ../shared/data (RS_SHARED_DATA overrides), or NULL if it is not there. */
const char *rs_test_data(const char *rel);
/* A path name inside this run's scratch directory ($TMPDIR or /tmp, made on first use, removed by
 * rs_test_finish unless RS_TEST_KEEP is set); the last 8 returned stay valid. */
const char *rs_test_tmp(const char *name);
/* One context for the program's tests (freed by rs_test_finish). */
rs_ctx *rs_test_ctx(void);
/* Splats of a binary PLY written by rs_writer (72-byte records: centre, normal, radius, major, axes,
 * curvatures, count). Returns the count or -1; *out malloc'd (the caller frees it). */
long rs_test_read_splats(const char *path, rs_splat **out);
/* Deterministic uniform [0,1) and normal(0,1) generators (xorshift). */
double rs_test_rand(unsigned long long *state);
double rs_test_gauss(unsigned long long *state);

#endif
