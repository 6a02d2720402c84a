/* fuzz_obj.c - the OBJ reader (io_text.c): v lines and, as rs_mesh_load collects them, f lines in every
 * index form, on input whose first line starts with an OBJ keyword ("v ", "f ", "o ", ...). */
#include "fuzz/fuzz.h"

RS_FUZZ_TARGET(obj)
{
    size_t i = 0;
    while (i < size && (data[i] == ' ' || data[i] == '\t' || data[i] == '\n' || data[i] == '\r')) i++;
    if (i == size || data[i] < 'a' || data[i] > 'z') return -1;   /* not OBJ: the text target's */
    const rs_fuzz_opts opts = {1, 0, "obj", 0};
    return rs_fuzz_reader(data, size, &opts) == RS_FUZZ_OTHER ? -1 : 0;
}
