/* fuzz_zstd.c - the zstd framing of the input layer (io_read.c): frames decoded while the reader runs,
 * truncated, corrupt or concatenated frames, skippable frames, and what a frame decodes to, read to its
 * end by whichever format module it detects, or to its 4096th point. Input that does not start with a
 * zstd or skippable frame's magic is left to the other targets, and so is input whose execution would
 * cost what the reader's own code does not (decodes_within; bench/fuzz.md has the profiles):
 * - frames that decode to more than DECODED_MAX bytes or LINES_MAX lines: a few bytes of frames decode
 *   to megabytes of blank lines or header, which the format modules scan line by line before their
 *   first point (a grown corpus of such bombs ran at 1,300 executions/s, 70% of the time in the text
 *   and PLY openers). 128 KiB is twice what detection reads and the buffer of a frame without a content
 *   size holds, so its widening, the compaction and refill across its end and a line split by a refill
 *   stay within reach (seed-refill-no-size, seed-widen-two-frames); 4096 lines are as many as the
 *   target reads points. The limits at 1 MiB (a line, a PLY header, a zstd bomb of one line) are
 *   cases of tests/bad/run.sh; what lies beyond the bounds is format content, the format targets'.
 * - a frame whose header makes zstd allocate more than BUFFER_MAX bytes of decode buffer (a window of
 *   up to 128 MiB without a content size: one mutated byte): ASan maps, poisons and unmaps every
 *   allocation beyond 128 KiB, which took most of the time left. Nothing in the reader depends on the
 *   window; a window beyond zstd's limit, which the reader refuses, is kept. */
#define ZSTD_STATIC_LINKING_ONLY   /* ZSTD_getFrameHeader, ZSTD_decodingBufferSize_min */
#include <string.h>
#include <zstd.h>

#include "fuzz/fuzz.h"

#define DECODED_MAX ((size_t)1 << 17)
#define BUFFER_MAX ((size_t)1 << 17)
#define LINES_MAX 4096

/* 0 if the frame header at s (n bytes) makes a decoder of the default limits allocate more than
 * BUFFER_MAX bytes of buffer, else 1 (a skippable frame, an incomplete or bad header included). */
static int header_within(const uint8_t *s, size_t n)
{
    ZSTD_frameHeader h;
    if (ZSTD_getFrameHeader(&h, s, n) != 0 || h.frameType != ZSTD_frame) return 1;
    if (h.windowSize > (1ull << ZSTD_WINDOWLOG_LIMIT_DEFAULT)) return 1;   /* refused: kept */
    return ZSTD_decodingBufferSize_min(h.windowSize, h.frameContentSize) <= BUFFER_MAX;
}

/* 1 if data's frames decode to at most DECODED_MAX bytes before they end or fail (a corrupt or
 * truncated input is kept: its failure is what the reader is tested on) and each header is within
 * BUFFER_MAX, else 0. Decoded with the process's one context, reset for each input (a context an
 * input would cost a large allocation). */
static int decodes_within(const uint8_t *data, size_t size)
{
    static ZSTD_DCtx *dctx;
    static unsigned char sink[16384];
    if (!dctx && !(dctx = ZSTD_createDCtx())) return 1;
    ZSTD_DCtx_reset(dctx, ZSTD_reset_session_only);
    ZSTD_inBuffer in = {data, size, 0};
    size_t total = 0, lines = 0;
    int frame_start = 1;
    for (;;) {
        if (frame_start && !header_within(data + in.pos, size - in.pos)) return 0;
        ZSTD_outBuffer out = {sink, sizeof sink, 0};
        size_t before = in.pos;
        size_t ret = ZSTD_decompressStream(dctx, &out, &in);
        total += out.pos;
        for (const unsigned char *p = sink; (p = memchr(p, '\n', (size_t)(sink + out.pos - p))) != NULL; p++) lines++;
        if (total > DECODED_MAX || lines > LINES_MAX) return 0;
        if (ZSTD_isError(ret) || (in.pos == before && out.pos == 0) || (in.pos == in.size && out.pos < out.size))
            return 1;   /* failed, stuck, or all input taken and all output flushed */
        frame_start = ret == 0;   /* a frame ended: the next starts at in.pos */
    }
}

RS_FUZZ_TARGET(zstd)
{
    /* 0xFD2FB528 (a frame) or 0x184D2A5? (skippable), little endian */
    if (size < 4 || !((data[0] == 0x28 && data[1] == 0xB5 && data[2] == 0x2F && data[3] == 0xFD) ||
                      ((data[0] & 0xF0) == 0x50 && data[1] == 0x2A && data[2] == 0x4D && data[3] == 0x18)))
        return -1;
    if (!decodes_within(data, size)) return -1;
    const rs_fuzz_opts opts = {1, 1, NULL, 4096};
    return rs_fuzz_reader(data, size, &opts) == RS_FUZZ_OTHER ? -1 : 0;
}
