/* util.c - clock and message formatting. */
#include <stdio.h>
#include <time.h>

#include "internal.h"

double rs__now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

void rs__vmessage(char *buf, size_t size, const char *place, const char *fmt, va_list ap)
{
    int k = snprintf(buf, size, "%s: ", place);
    if (k < 0 || (size_t)k >= size) k = 0;
    vsnprintf(buf + k, size - (size_t)k, fmt, ap);
}
