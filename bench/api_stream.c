/* api_stream.c - a program that calls rs_stream_run as any library user would: no allocator or
 * environment set-up of its own. bench_api.sh runs it beside the CLI on the same input to show that
 * the library, not the CLI, owns the speed and the memory of a run.
 * Usage: api_stream IN OUT MEMORY_MIB THREADS */
#include <stdio.h>
#include <stdlib.h>

#include "resplat.h"

int main(int argc, char **argv)
{
    if (argc != 5) {
        fprintf(stderr, "usage: api_stream IN OUT MEMORY_MIB THREADS\n");
        return 1;
    }
    rs_ctx *ctx = NULL;
    if (rs_ctx_create(&ctx) < 0) return 1;
    rs_params p = *rs_ctx_params(ctx);
    p.threads = (unsigned)atoi(argv[4]);
    rs_stream_opts o = rs_stream_opts_default();
    o.memory_bytes = (uint64_t)atoi(argv[3]) << 20;
    rs_stream_stats st = {0};
    int rc = rs_ctx_set_params(ctx, &p);
    if (rc == 0) rc = rs_stream_run(ctx, argv[1], argv[2], &o, &st);
    if (rc < 0) fprintf(stderr, "api_stream: %s\n", rs_ctx_last_error(ctx));
    else fprintf(stderr, "api_stream: %llu points in, %llu splats out, %.3f s\n",
                 (unsigned long long)st.points_in, (unsigned long long)st.splats_out, st.total_seconds);
    rs_ctx_free(ctx);
    return rc < 0;
}
