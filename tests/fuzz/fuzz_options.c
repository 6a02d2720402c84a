/* fuzz_options.c - the command line's parsers (tools/resplat.c, compiled in here with its main
 * renamed, so the CLI keeps them static): the input as one value for the size and fraction parsers
 * (--memory 256M, --ratio 5%), then split at NUL and newline bytes into an argument vector for
 * parse_args. What they accept must be in the documented ranges and, for the library's parameters,
 * accepted or refused with a message by rs_ctx_set_params. Options that only print (-h, -V) or raise
 * the verbosity are dropped from the vector: the parse stays silent. */
#include "fuzz/fuzz.h"

#define main rs_fuzz_cli_main
int rs_fuzz_cli_main(int argc, char **argv);
#include "../../tools/resplat.c"
#undef main

#define ARGS_CAP 32
#define VALUE_CAP 256

static cli cli_defaults(void)
{
    cli c;
    memset(&c, 0, sizeof c);
    c.params = rs_params_default();
    c.stream = rs_stream_opts_default();
    c.verbosity = 0;   /* fail() prints nothing */
    c.progress = -1;
    return c;
}

/* The input as one option value. */
static void check_values(const char *v)
{
    cli c = cli_defaults();
    uint64_t bytes = 0;
    if (parse_size(&c, "--memory", v, &bytes) == 0)
        RS_FUZZ_CHECK(bytes <= (uint64_t)1e18, "parse_size accepted a size beyond 1e18");
    double f = 0;
    int pct = 0;
    if (parse_fraction(&c, "--ratio", v, 1, &f, &pct) == 0)
        RS_FUZZ_CHECK(f > 0 && f <= 1, "parse_fraction gave a ratio outside (0, 1]");
    unsigned u = 0;
    if (parse_uint(&c, "--k", v, 3, 255, &u) == 0) RS_FUZZ_CHECK(u >= 3 && u <= 255, "parse_uint out of range");
    if (parse_weights(&c, v) == 0)
        RS_FUZZ_CHECK(c.params.w_pos >= 0 && c.params.w_normal >= 0, "parse_weights gave a negative weight");
}

/* 1 if a should not reach parse_args here (it prints, or makes fail() print). */
static int noisy(const char *a)
{
    return !strcmp(a, "-h") || !strcmp(a, "--help") || !strcmp(a, "-V") || !strcmp(a, "--version") ||
           !strcmp(a, "-v");
}

/* The input as an argument vector. */
static void check_args(const uint8_t *data, size_t size)
{
    static char store[ARGS_CAP][VALUE_CAP];
    char *argv[ARGS_CAP + 1];
    int argc = 0;
    argv[argc++] = "resplat";
    for (size_t i = 0; i < size && argc < ARGS_CAP;) {
        size_t j = i, n = 0;
        while (j < size && data[j] != '\0' && data[j] != '\n') j++;
        n = j - i < VALUE_CAP - 1 ? j - i : VALUE_CAP - 1;
        memcpy(store[argc], data + i, n);
        store[argc][n] = '\0';
        if (!noisy(store[argc])) argv[argc] = store[argc], argc++;
        i = j + 1;
    }
    argv[argc] = NULL;
    cli c = cli_defaults();
    int bad = parse_args(&c, argc, argv) != 0;
    cli_free(&c);   /* the warnings it kept; the checks below read no pointer it frees */
    if (bad) return;
    RS_FUZZ_CHECK(c.in && c.out, "parse_args accepted no input or no output");
    RS_FUZZ_CHECK(c.stream.memory_bytes <= (uint64_t)1e18, "--memory beyond 1e18");
    RS_FUZZ_CHECK(c.stream.zstd_level >= -7 && c.stream.zstd_level <= 22, "--zstd-level out of range");
    RS_FUZZ_CHECK(c.params.threads >= 1 && c.params.threads <= 256, "-j out of range");
    RS_FUZZ_CHECK(c.params.target_ratio >= 0 && c.params.target_ratio <= 1, "--ratio out of range");
    rs_ctx *ctx;
    if (rs_ctx_create(&ctx) < 0) return;
    if (rs_ctx_set_params(ctx, &c.params) < 0)
        RS_FUZZ_CHECK(rs_ctx_last_error(ctx)[0] != '\0', "rs_ctx_set_params refused without a message");
    rs_ctx_free(ctx);
}

RS_FUZZ_TARGET(options)
{
    char v[VALUE_CAP];
    size_t n = size < VALUE_CAP - 1 ? size : VALUE_CAP - 1;
    memcpy(v, data, n);
    v[n] = '\0';
    check_values(v);
    check_args(data, size);
    return 0;
}
