/* fuzz_ply.c - the PLY reader (io_ply.c): header, ascii and binary rows, faces and strips (collected as
 * rs_mesh_load does), on input that starts with "ply" (anything else is another target's). */
#include <string.h>

#include "fuzz/fuzz.h"

RS_FUZZ_TARGET(ply)
{
    if (size < 4 || memcmp(data, "ply", 3) != 0) return -1;   /* -1: not kept in the corpus */
    const rs_fuzz_opts opts = {1, 1, "ply", 0};
    return rs_fuzz_reader(data, size, &opts) == RS_FUZZ_OTHER ? -1 : 0;
}
