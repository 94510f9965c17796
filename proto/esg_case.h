/* esg_case.h: the JSON objects of ESG (surfaces, patches, shared edges,
   solver options) decoded into core structs, and whole case files made of
   them. The daemon's `surface define` / `patch define` carry the same
   objects; the schema is in proto/PROTOCOL.md, "Case files". */
#ifndef ESG_CASE_H
#define ESG_CASE_H

#include "esg_solve.h"

#include <cjson/cJSON.h>

#define ESG_NAME_MAX 63   /* longest object name, bytes */

/* The one rule for the names of surfaces, patches and cases, at every
   entry point (case files, the daemon's definitions and lookups, its state
   directory): 1..ESG_NAME_MAX bytes of [A-Za-z0-9_.-], not starting with
   '.' or '-' (names become file names, grid_<patch>.vts, and must not read
   as options). ESG_OK, or ESG_EINVAL with err naming `field`. */
esg_status esg_name_check(const char *s, const char *field, esg_error_t *err);

/* Resolves a surface name to a surface (the case's own list, or a daemon
   session's); returns NULL when there is none. */
typedef const esg_surface_t *(*esg_surface_lookup_fn)(void *ctx, const char *name);

/* Resolves a curve name (the case's "curves", a daemon session's). */
typedef const esg_curve_t *(*esg_curve_lookup_fn)(void *ctx, const char *name);

/* Decode one curve object of kind "builtin" or "lattice" (PROTOCOL.md,
   "Curve objects"; "remote" belongs to the daemon). Caller owns *out. */
esg_status esg_curve_from_json(const cJSON *obj, const char *path, esg_curve_t **out,
                               esg_error_t *err);

/* Decode one surface object of kind "builtin" (other kinds belong to the
   daemon). `path` names the object in messages ("surfaces[0]"). Caller owns
   *out. */
esg_status esg_surface_from_json(const cJSON *obj, const char *path, esg_surface_t **out,
                                 esg_error_t *err);

/* How a case file's surface is evaluated: a builtin formula in process, or
   an engine through the daemon (declared with its domain only). */
typedef enum { ESG_CASE_BUILTIN, ESG_CASE_REMOTE, ESG_CASE_LATTICE } esg_case_kind;

/* Decode one surface object of a case file: a builtin as above, or a
   declared "remote" / "lattice" surface {name, kind, domain[, transport]}
   whose *out has that domain and fails every evaluation (ESG_EEVAL: its
   engine evaluates it in the daemon). *kind says which. Caller owns *out. */
esg_status esg_case_surface_from_json(const cJSON *obj, const char *path, esg_surface_t **out,
                                      esg_case_kind *kind, esg_error_t *err);

/* Decode one patch object; its surface (and intersection surfaces) are
   resolved through `lookup`. Does not run TFI. Caller owns *out. */
esg_status esg_patch_from_json(const cJSON *obj, const char *path, esg_surface_lookup_fn lookup,
                               void *lookup_ctx, esg_patch_t **out, esg_error_t *err);

/* The same, with curve sides resolved through `clookup` (NULL: no curves,
   and a curve side is an unknown-curve error). */
esg_status esg_patch_from_json_curves(const cJSON *obj, const char *path,
                                      esg_surface_lookup_fn lookup, void *lookup_ctx,
                                      esg_curve_lookup_fn clookup, void *clookup_ctx,
                                      esg_patch_t **out, esg_error_t *err);

/* Decode the "solver" object into *opt, starting from esg_solve_opts_default. */
esg_status esg_solve_opts_from_json(const cJSON *obj, const char *path, esg_solve_opts_t *opt,
                                    esg_error_t *err);

/* A decoded case file. Owns its surfaces and patches. */
typedef struct {
    char name[ESG_NAME_MAX + 1];   /* case name ("t2-p1")                    */
    size_t nsurf;                  /* surfaces                               */
    esg_surface_t **surf;          /* [nsurf], owned                         */
    esg_case_kind *surf_kind;      /* [nsurf], owned: builtin or declared    */
    size_t ncurve;                 /* curves                                 */
    esg_curve_t **curve;           /* [ncurve], owned                        */
    size_t npatch;                 /* patches                                */
    esg_patch_t **patch;           /* [npatch], owned                        */
    size_t nshared;                /* shared edges                           */
    esg_shared_t *shared;          /* [nshared], owned                       */
    esg_solve_opts_t opt;          /* solver options                         */
} esg_case_t;

#define ESG_CASE_FILE_MAX ((size_t)64 << 20)   /* bytes of a case file (PROTOCOL.md) */

/* Decode a whole case from parsed JSON / from a file (at most
   ESG_CASE_FILE_MAX bytes, strict parse). Caller owns *out
   (esg_case_destroy). esg_case_read also hands back the parsed JSON in
   *root (caller frees with cJSON_Delete; NULL on failure), which a client
   sends to a daemon as it is. Errors name the field. */
esg_status esg_case_from_json(const cJSON *root, esg_case_t **out, esg_error_t *err);
esg_status esg_case_load(const char *path, esg_case_t **out, esg_error_t *err);
esg_status esg_case_read(const char *path, cJSON **root, esg_case_t **out, esg_error_t *err);
void esg_case_destroy(esg_case_t **self_p);

#endif
