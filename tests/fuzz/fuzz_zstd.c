/* fuzz_zstd.c - the zstd framing of the input layer (io_read.c): frames decoded while the reader runs,
 * truncated, corrupt or concatenated frames, skippable frames, and what a frame decodes to, read to its
 * end by whichever format module it detects, or to its 4096th point: a few kilobytes of frames can
 * decode to megabytes of rows, which the format targets parse already, and a run that reads them all
 * spends its time there (1,500 executions/s in a 600 s run; the framing is in the first bytes and
 * the last, which small inputs reach). Input that does not start with a zstd or skippable frame's
 * magic is left to the other targets. */
#include "fuzz/fuzz.h"

RS_FUZZ_TARGET(zstd)
{
    /* 0xFD2FB528 (a frame) or 0x184D2A5? (skippable), little endian */
    if (size < 4 || !((data[0] == 0x28 && data[1] == 0xB5 && data[2] == 0x2F && data[3] == 0xFD) ||
                      ((data[0] & 0xF0) == 0x50 && data[1] == 0x2A && data[2] == 0x4D && data[3] == 0x18)))
        return -1;
    const rs_fuzz_opts opts = {1, 1, NULL, 4096};
    return rs_fuzz_reader(data, size, &opts) == RS_FUZZ_OTHER ? -1 : 0;
}
