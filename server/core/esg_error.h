/* esg_error.h: status codes and the caller-owned error record of the core. */
#ifndef ESG_ERROR_H
#define ESG_ERROR_H

#include <stddef.h>

/* Every core function that can fail returns one of these. */
typedef enum {
    ESG_OK = 0,
    ESG_EINVAL,      /* an argument or definition is invalid (names the field)  */
    ESG_ENOMEM,      /* an allocation failed                                   */
    ESG_EDOMAIN,     /* a parameter value lies outside a surface's domain      */
    ESG_EDEGENERATE, /* the surface is not regular there (ru x rv = 0)         */
    ESG_EEVAL,       /* a surface evaluator failed or returned NaN / Inf       */
    ESG_ESINGULAR,   /* the Newton matrix is singular                          */
    ESG_ENOCONV,     /* Newton did not converge within its iteration limit     */
    ESG_ECANCEL,     /* the caller cancelled the solve                         */
    ESG_ELIMIT,      /* a configured limit would be exceeded                   */
    ESG_EIO,         /* a file could not be written or read                    */
    ESG_ENOTFOUND,   /* a corner or intersection point could not be found      */
    ESG_STATUS_COUNT
} esg_status;

/* Details of a failure; owned by the caller, filled by the callee.
   `msg` names the field, node or object at fault. */
typedef struct {
    esg_status status;   /* same as the function's return value              */
    char msg[512];       /* human-readable detail, NUL-terminated            */
} esg_error_t;

/* Static string for a status; never NULL. */
const char *esg_strerror(esg_status st);

/* Record `st` and a printf-style message in `err` (which may be NULL);
   returns `st`, so callers can `return esg_error_set(err, ...)`. */
esg_status esg_error_set(esg_error_t *err, esg_status st, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));

/* Prefix the message already in `err` with a context string ("patch 'w': "). */
void esg_error_prefix(esg_error_t *err, const char *fmt, ...)
    __attribute__((format(printf, 2, 3)));

#endif
