/* esg_error.c: status strings and error-record helpers. */
#include "esg_error.h"

#include <stdarg.h>
#include <stdio.h>
#include <string.h>

static const char *const status_text[ESG_STATUS_COUNT] = {
    [ESG_OK] = "ok",
    [ESG_EINVAL] = "invalid argument",
    [ESG_ENOMEM] = "out of memory",
    [ESG_EDOMAIN] = "outside the parameter domain",
    [ESG_EDEGENERATE] = "degenerate surface point",
    [ESG_EEVAL] = "surface evaluation failed",
    [ESG_ESINGULAR] = "singular Newton matrix",
    [ESG_ENOCONV] = "Newton did not converge",
    [ESG_ECANCEL] = "cancelled",
    [ESG_ELIMIT] = "limit exceeded",
    [ESG_EIO] = "input/output error",
    [ESG_ENOTFOUND] = "point not found",
};

const char *esg_strerror(esg_status st)
{
    if ((int)st < 0 || st >= ESG_STATUS_COUNT)
        return "unknown status";
    return status_text[st];
}

esg_status esg_error_set(esg_error_t *err, esg_status st, const char *fmt, ...)
{
    if (err) {
        va_list ap;
        va_start(ap, fmt);
        err->status = st;
        vsnprintf(err->msg, sizeof err->msg, fmt, ap);
        va_end(ap);
    }
    return st;
}

void esg_error_prefix(esg_error_t *err, const char *fmt, ...)
{
    if (!err)
        return;
    char head[256], tail[sizeof err->msg];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(head, sizeof head, fmt, ap);
    va_end(ap);
    memcpy(tail, err->msg, sizeof tail);
    size_t nh = strlen(head);
    if (nh >= sizeof err->msg)
        nh = sizeof err->msg - 1;
    memcpy(err->msg, head, nh);
    size_t nt = strnlen(tail, sizeof tail - 1);
    if (nt > sizeof err->msg - 1 - nh)
        nt = sizeof err->msg - 1 - nh;
    memcpy(err->msg + nh, tail, nt);
    err->msg[nh + nt] = '\0';
}
