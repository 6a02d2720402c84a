/* error.c - the status table (RS_ERR_MAP) turned into rs_strerror(), and per-context messages. */
#include <stdio.h>
#include <stdarg.h>
#include <string.h>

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

/* Formatted through a local buffer, so an argument may be ctx's own message (rs_ctx_last_error). */
int rs__ctx_vfail(rs_ctx *ctx, int status, const char *place, const char *fmt, va_list ap)
{
    if (!ctx) return status;
    char msg[sizeof ctx->error];
    if (place) rs__vmessage(msg, sizeof msg, place, fmt, ap);
    else vsnprintf(msg, sizeof msg, fmt, ap);
    memcpy(ctx->error, msg, sizeof msg);
    return status;
}

int rs__ctx_fail(rs_ctx *ctx, int status, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    rs__ctx_vfail(ctx, status, NULL, fmt, ap);
    va_end(ap);
    return status;
}
