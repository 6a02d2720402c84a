/* fuzz_text.c - the XYZ/PTS text reader (io_text.c) and the number parser it and the ascii PLY rows
 * use (rs__parse_double, io_read.c), differentially: every number that parser accepts must be the
 * double strtod gives for the same characters, bit for bit (its contract: correctly rounded). Input
 * that another format claims (PLY, LAS, zstd) is left to its target. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fuzz/fuzz.h"
#include "io/io.h"

#define NUMBERS_CAP 4096   /* bytes of the input the differential check runs over */

/* Every token start of s (after a separator or at the start) through rs__parse_double and strtod. */
static void check_numbers(const char *s)
{
    char span[NUMBERS_CAP + 1];
    for (const char *p = s; *p; p++) {
        if (p > s && !strchr(" \t,;\n\r", p[-1])) continue;
        const char *q = p;
        double v;
        if (rs__parse_double(&q, &v) < 0) continue;
        size_t n = (size_t)(q - p);
        RS_FUZZ_CHECK(n > 0 && isfinite(v), "rs__parse_double accepted nothing or a non-finite value");
        memcpy(span, p, n);
        span[n] = '\0';
        char *end;
        double w = strtod(span, &end);
        RS_FUZZ_CHECK(*end == '\0', "rs__parse_double took characters strtod does not");
        RS_FUZZ_CHECK(v == w && signbit(v) == signbit(w), "rs__parse_double differs from strtod");
    }
}

RS_FUZZ_TARGET(text)
{
    if (size >= 4 && (memcmp(data, "LASF", 4) == 0 || memcmp(data, "\x28\xB5\x2F\xFD", 4) == 0)) return -1;
    if (size >= 3 && memcmp(data, "ply", 3) == 0) return -1;
    char s[NUMBERS_CAP + 1];
    size_t n = size < NUMBERS_CAP ? size : NUMBERS_CAP;
    memcpy(s, data, n);
    s[n] = '\0';
    check_numbers(s);
    const rs_fuzz_opts opts = {0, 0, "xyz", 0};
    return rs_fuzz_reader(data, size, &opts) == RS_FUZZ_OTHER ? -1 : 0;
}
