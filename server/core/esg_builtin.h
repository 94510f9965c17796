/* esg_builtin.h: the analytic surfaces of METHOD §8, with analytic first and
   second derivatives, their parameters and their parameter domains. */
#ifndef ESG_BUILTIN_H
#define ESG_BUILTIN_H

#include "esg_surface.h"

/* A named numeric parameter of a builtin surface. */
typedef struct {
    const char *key;     /* borrowed */
    double value;
} esg_param_t;

#define ESG_BUILTIN_MAX_PARAMS 12

/* Static description of one builtin surface. */
typedef struct {
    const char *name;                                /* "plane", "wing_p1", ...       */
    const char *formula;                             /* one line, for docs and hello  */
    double domain[4];                                /* default umin,umax,vmin,vmax   */
    size_t nparams;                                  /* entries used below            */
    const char *param_names[ESG_BUILTIN_MAX_PARAMS]; /* besides the common ones       */
    double param_defaults[ESG_BUILTIN_MAX_PARAMS];
} esg_builtin_info_t;

/* Number of builtin surfaces, and the k-th description (borrowed, static);
   NULL when k is out of range. */
size_t esg_builtin_count(void);
const esg_builtin_info_t *esg_builtin_info(size_t k);

/* Description by name, or NULL. Names are case-sensitive. */
const esg_builtin_info_t *esg_builtin_find(const char *name);

/* A new builtin surface. Every builtin also accepts the common parameters
   "scale" (r is multiplied by it; default 1) and "umin", "umax", "vmin",
   "vmax" (override the domain). An unknown name or parameter key, a
   non-finite value or an out-of-range value gives ESG_EINVAL with a message
   naming it. `surface_name` is the name the new surface carries (the
   builtin's name when NULL). The caller owns *out (esg_surface_destroy). */
esg_status esg_builtin_new(const char *builtin, const char *surface_name,
                           const esg_param_t *params, size_t nparams,
                           esg_surface_t **out, esg_error_t *err);

#endif
