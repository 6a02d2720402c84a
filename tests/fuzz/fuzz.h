/* fuzz.h - the fuzz targets of tests/fuzz/: each fuzz_NAME.c defines its entry with RS_FUZZ_TARGET(NAME).
 * Built with -DRS_LIBFUZZER (make fuzz, clang -fsanitize=fuzzer) the entry is LLVMFuzzerTestOneInput;
 * otherwise it is rs_fuzz_NAME, which tests/test_fuzz.c calls on every file of tests/fuzz/corpus/NAME/
 * in `make test` (zstd's regression_driver.c). A broken invariant aborts (RS_FUZZ_CHECK): a finding. */
#ifndef RS_FUZZ_H
#define RS_FUZZ_H

#include <stddef.h>
#include <stdint.h>

#include "resplat.h"

#ifdef RS_LIBFUZZER
#define RS_FUZZ_TARGET(name)                                          \
    int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);     \
    int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
#else
#define RS_FUZZ_TARGET(name)                                          \
    int rs_fuzz_##name(const uint8_t *data, size_t size);             \
    int rs_fuzz_##name(const uint8_t *data, size_t size)
#endif

/* Every target, by name, for the replay driver: X(name). */
#define RS_FUZZ_TARGETS(X) X(ply) X(las) X(text) X(obj) X(zstd) X(options) X(resample)

/* Aborts with "fuzz: file:line: what" on stderr unless cond holds. */
#define RS_FUZZ_CHECK(cond, what) ((cond) ? (void)0 : rs_fuzz_fail(__FILE__, __LINE__, what))
void rs_fuzz_fail(const char *file, int line, const char *what);

/* What rs_fuzz_reader checks and collects. */
typedef struct rs_fuzz_opts {
    int mesh;              /* collect PLY faces / OBJ f lines, as rs_mesh_load does */
    int exact_count;       /* a successful read delivers the header's count, if it gives one */
    const char *format;    /* if not NULL: read only when the detected format starts with this */
    uint64_t max_points;   /* stop after about this many points, unchecked (0: read to the end) */
} rs_fuzz_opts;

/* Open data with rs_reader_open_memory and read it to the end in small batches, checking the
 * library's promises: finite coordinates and normals, a message with every failure, sticky failures,
 * faces collected. Returns the status of the open or of the first failed read (0 if all went well). */
int rs_fuzz_reader(const uint8_t *data, size_t size, const rs_fuzz_opts *opts);
/* rs_fuzz_reader's status when opts->format did not match (the input is another target's). */
#define RS_FUZZ_OTHER 1

#endif
