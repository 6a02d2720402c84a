/* fuzz_las.c - the LAS reader (io_las.c): header fields, VLRs read through, point records, on input
 * that starts with "LASF". */
#include <string.h>

#include "fuzz/fuzz.h"

RS_FUZZ_TARGET(las)
{
    if (size < 4 || memcmp(data, "LASF", 4) != 0) return -1;
    const rs_fuzz_opts opts = {0, 1, "las", 0};
    return rs_fuzz_reader(data, size, &opts) == RS_FUZZ_OTHER ? -1 : 0;
}
