/* esg_json.h: strict JSON helpers shared by the codec, the runner, the
   daemon and the client: parsing that rejects trailing bytes, doubles printed
   with 17 significant digits, and typed, case-sensitive field access whose
   errors name the field by its path ("patches[1].dims"). */
#ifndef ESG_JSON_H
#define ESG_JSON_H

#include "esg_error.h"

#include <cjson/cJSON.h>
#include <stddef.h>

/* Parse exactly len bytes (need not be NUL-terminated). Trailing bytes other
   than whitespace, embedded NULs, or depth beyond cJSON's limit are errors
   (ESG_EINVAL, message gives the byte offset). Caller owns the result
   (cJSON_Delete). */
/* The offset of the first byte of buf[0..len) that is not well-formed
   UTF-8 (overlong forms and surrogates included), or len. */
size_t esg_utf8_check(const char *buf, size_t len);

cJSON *esg_json_parse(const char *buf, size_t len, esg_error_t *err);

/* A number node that prints with %.17g, so doubles round-trip exactly
   (cJSON's own printer keeps 15 digits when they compare equal within an
   epsilon). NULL for NaN/Inf or OOM. Caller owns it. */
cJSON *esg_json_number(double v);

/* An array node of n such numbers. Caller owns it. */
cJSON *esg_json_array(const double *v, size_t n);

/* Add item under `key` to object obj / append it to array arr, taking it:
   it is deleted when it cannot be added. 0 when item is NULL or on OOM, so
   that a chain `ok = ok && esg_json_add_item(o, "k", cJSON_Create...(...))`
   checks the creation and the addition at once. */
int esg_json_add_item(cJSON *obj, const char *key, cJSON *item);
int esg_json_append(cJSON *arr, cJSON *item);

/* Add a number / array under `key` to object `obj`; 0 on OOM or non-finite. */
int esg_json_add_number(cJSON *obj, const char *key, double v);
int esg_json_add_array(cJSON *obj, const char *key, const double *v, size_t n);

/* Unformatted text of `item`, every number in %.17g (cJSON's own printer
   rounds to 15 digits); caller frees with free(). */
char *esg_json_print(const cJSON *item);
/* The same, indented when `formatted`. */
char *esg_json_print_fmt(const cJSON *item, int formatted);
/* As esg_json_print without the copy: the number nodes of `item` become Raw
   %.17g text in place (the tree stays readable). Caller frees with free(). */
char *esg_json_print_take(cJSON *item);

/* Typed getters. `path` names `obj` in messages (e.g. "patches[0]"); the
   field is reported as "<path>.<key>". A missing key is an error only when
   `required`; then *out is left untouched (so preset defaults stay). Wrong
   type, NaN/Inf and out-of-range values are errors (ESG_EINVAL). Return
   ESG_OK, or the error after filling err. Keys match case-sensitively. */
esg_status esg_json_get_double(const cJSON *obj, const char *key, const char *path,
                               int required, double *out, esg_error_t *err);
esg_status esg_json_get_int(const cJSON *obj, const char *key, const char *path,
                            int required, long lo, long hi, long *out, esg_error_t *err);
esg_status esg_json_get_bool(const cJSON *obj, const char *key, const char *path,
                             int required, int *out, esg_error_t *err);
/* *out is borrowed from obj. Strings longer than maxlen are errors. */
esg_status esg_json_get_string(const cJSON *obj, const char *key, const char *path,
                               int required, size_t maxlen, const char **out,
                               esg_error_t *err);
/* A JSON array of exactly n finite numbers into out[n]. */
esg_status esg_json_get_doubles(const cJSON *arr, const char *path, double *out, size_t n,
                                esg_error_t *err);

/* Fail with ESG_EINVAL naming the first key of `obj` not in the
   NULL-terminated list `allowed` (typos in case files must not pass). */
esg_status esg_json_check_keys(const cJSON *obj, const char *path, const char *const *allowed,
                               esg_error_t *err);

#endif
