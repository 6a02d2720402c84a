/* error.c - the status table (RS_ERR_MAP) turned into rs_strerror(), and per-context messages. */
#include <stdio.h>
#include <stdarg.h>

#include "internal.h"

const char *rs_strerror(int status)
{
    switch (status) {
    case RS_OK: return "ok";
#define RS__ERR_CASE(name, code, msg) \
    case RS_E##name: return msg;
        RS_ERR_MAP(RS__ERR_CASE)
#undef RS__ERR_CASE
    default: return "unknown error";
    }
}

int rs__ctx_fail(rs_ctx *ctx, int status, const char *fmt, ...)
{
    if (ctx) {
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(ctx->error, sizeof ctx->error, fmt, ap);
        va_end(ap);
    }
    return status;
}
