/* esg_json.c: strict JSON parsing, 17-digit number printing and typed,
   path-naming field access on top of cJSON. */
#include "esg_json.h"

#include <errno.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* "<path>.<key>", or "<key>" at the top level. */
static void field_name(char *buf, size_t n, const char *path, const char *key)
{
    if (path && path[0])
        snprintf(buf, n, "%s.%s", path, key);
    else
        snprintf(buf, n, "%s", key);
}

static const char *type_name(const cJSON *item)
{
    if (cJSON_IsNumber(item) || cJSON_IsRaw(item))
        return "a number";
    if (cJSON_IsString(item))
        return "a string";
    if (cJSON_IsBool(item))
        return "a boolean";
    if (cJSON_IsNull(item))
        return "null";
    if (cJSON_IsArray(item))
        return "an array";
    if (cJSON_IsObject(item))
        return "an object";
    return "an invalid value";
}

static int is_ws(char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r'; }

static int is_digit(char c) { return c >= '0' && c <= '9'; }

/* JSON number grammar, -?(0|[1-9][0-9]*)(.[0-9]+)?([eE][+-]?[0-9]+)?, on
   exactly t[0..n). */
static int valid_number(const char *t, size_t n)
{
    size_t k = 0;
    if (k < n && t[k] == '-')
        k++;
    if (k < n && t[k] == '0')
        k++;
    else if (k < n && t[k] >= '1' && t[k] <= '9')
        while (k < n && is_digit(t[k]))
            k++;
    else
        return 0;
    if (k < n && t[k] == '.') {
        k++;
        if (!(k < n && is_digit(t[k])))
            return 0;
        while (k < n && is_digit(t[k]))
            k++;
    }
    if (k < n && (t[k] == 'e' || t[k] == 'E')) {
        k++;
        if (k < n && (t[k] == '+' || t[k] == '-'))
            k++;
        if (!(k < n && is_digit(t[k])))
            return 0;
        while (k < n && is_digit(t[k]))
            k++;
    }
    return k == n;
}

/* What cJSON lets through but RFC 8259 does not: numbers such as 01 or 1.,
   raw control characters in strings, and \u0000 (cJSON would cut the
   string there). Runs on text cJSON accepted; returns the offending
   offset, or len when the text is clean. */
static size_t strict_scan(const char *buf, size_t len, const char **why)
{
    size_t k = 0;
    while (k < len) {
        char c = buf[k];
        if (c == '"') {
            for (k++; k < len && buf[k] != '"'; k++) {
                if ((unsigned char)buf[k] < 0x20) {
                    *why = "a control character inside a string (escape it)";
                    return k;
                }
                if (buf[k] == '\\') {
                    if (k + 5 < len && buf[k + 1] == 'u' && memcmp(buf + k + 2, "0000", 4) == 0) {
                        *why = "\\u0000 inside a string";
                        return k;
                    }
                    k++;
                }
            }
            k++;
        } else if (c == '-' || is_digit(c)) {
            size_t s = k;
            while (k < len && (is_digit(buf[k]) || buf[k] == '-' || buf[k] == '+' ||
                               buf[k] == '.' || buf[k] == 'e' || buf[k] == 'E'))
                k++;
            if (!valid_number(buf + s, k - s)) {
                *why = "a number that is not JSON (leading zero or bare '.')";
                return s;
            }
        } else {
            k++;
        }
    }
    return len;
}

size_t esg_utf8_check(const char *buf, size_t len)
{
    const unsigned char *s = (const unsigned char *)buf;
    size_t k = 0;
    while (k < len) {
        unsigned c = s[k];
        if (c < 0x80) {
            k++;
            continue;
        }
        size_t n = (c >> 5) == 6 ? 1 : (c >> 4) == 14 ? 2 : (c >> 3) == 30 ? 3 : 0;
        if (n == 0 || len - k <= n)
            return k;
        unsigned cp = c & (0x3fu >> n);
        for (size_t q = 1; q <= n; q++) {
            if ((s[k + q] & 0xc0) != 0x80)
                return k;
            cp = (cp << 6) | (s[k + q] & 0x3fu);
        }
        /* overlong forms, UTF-16 surrogates, past U+10FFFF */
        if ((n == 1 && cp < 0x80) || (n == 2 && cp < 0x800) || (n == 3 && cp < 0x10000) ||
            (cp >= 0xd800 && cp <= 0xdfff) || cp > 0x10ffff)
            return k;
        k += n + 1;
    }
    return len;
}

cJSON *esg_json_parse(const char *buf, size_t len, esg_error_t *err)
{
    if (!buf) {
        esg_error_set(err, ESG_EINVAL, "JSON: no input");
        return NULL;
    }
    /* cJSON would silently end a string at an embedded NUL. */
    const char *nul = memchr(buf, '\0', len);
    if (nul) {
        esg_error_set(err, ESG_EINVAL, "JSON: NUL byte at offset %zu", (size_t)(nul - buf));
        return NULL;
    }
    /* RFC 8259: JSON text is UTF-8; what is not would be echoed back broken. */
    size_t bad8 = esg_utf8_check(buf, len);
    if (bad8 < len) {
        esg_error_set(err, ESG_EINVAL, "JSON: invalid UTF-8 at byte offset %zu", bad8);
        return NULL;
    }
    size_t start = 0;
    while (start < len && is_ws(buf[start]))
        start++;
    if (start == len) {
        esg_error_set(err, ESG_EINVAL, "JSON: empty input");
        return NULL;
    }
    const char *end = NULL;
    cJSON *root = cJSON_ParseWithLengthOpts(buf, len, &end, 0);
    if (!root) {
        size_t off = end && end >= buf && end <= buf + len ? (size_t)(end - buf) : 0;
        size_t line = 1, col = 1;
        for (size_t k = 0; k < off; k++, col++)
            if (buf[k] == '\n') {
                line++;
                col = 0;
            }
        /* Quote a little of the text there, printable bytes only. */
        char near[24];
        size_t n = 0;
        for (size_t k = off; k < len && n < sizeof near - 1; k++)
            near[n++] = (buf[k] >= 0x20 && buf[k] < 0x7f) ? buf[k] : ' ';
        near[n] = '\0';
        esg_error_set(err, ESG_EINVAL,
                      "JSON: syntax error at byte offset %zu (line %zu, column %zu) near '%s' "
                      "(NaN and Infinity are not JSON; nesting is limited to %d)",
                      off, line, col, near, CJSON_NESTING_LIMIT);
        return NULL;
    }
    size_t off = end && end >= buf && end <= buf + len ? (size_t)(end - buf) : len;
    const char *why = NULL;
    size_t bad = strict_scan(buf, off, &why);
    if (bad < off) {
        cJSON_Delete(root);
        esg_error_set(err, ESG_EINVAL, "JSON: %s at byte offset %zu", why, bad);
        return NULL;
    }
    while (off < len && is_ws(buf[off]))
        off++;
    if (off < len) {
        cJSON_Delete(root);
        esg_error_set(err, ESG_EINVAL, "JSON: trailing bytes after the value at byte offset %zu",
                      off);
        return NULL;
    }
    return root;
}

/* A Raw node holding the %.17g text; valuedouble is set too, so that code
   reading the tree in process (and the getters below) sees the value. */
cJSON *esg_json_number(double v)
{
    if (!isfinite(v))
        return NULL;
    char text[32];
    snprintf(text, sizeof text, "%.17g", v);
    cJSON *n = cJSON_CreateRaw(text);
    if (!n)
        return NULL;
    n->valuedouble = v;
    n->valueint = v >= (double)INT32_MAX ? INT32_MAX
                  : v <= (double)INT32_MIN ? INT32_MIN
                                           : (int)v;
    return n;
}

cJSON *esg_json_array(const double *v, size_t n)
{
    cJSON *arr = cJSON_CreateArray();
    if (!arr)
        return NULL;
    for (size_t k = 0; k < n; k++) {
        cJSON *x = esg_json_number(v[k]);
        if (!x || !cJSON_AddItemToArray(arr, x)) {
            cJSON_Delete(x);
            cJSON_Delete(arr);
            return NULL;
        }
    }
    return arr;
}

int esg_json_add_item(cJSON *obj, const char *key, cJSON *item)
{
    if (!item || !cJSON_AddItemToObject(obj, key, item)) {
        cJSON_Delete(item);
        return 0;
    }
    return 1;
}

int esg_json_append(cJSON *arr, cJSON *item)
{
    if (!item || !cJSON_AddItemToArray(arr, item)) {
        cJSON_Delete(item);
        return 0;
    }
    return 1;
}

int esg_json_add_number(cJSON *obj, const char *key, double v)
{
    return esg_json_add_item(obj, key, esg_json_number(v));
}

int esg_json_add_array(cJSON *obj, const char *key, const double *v, size_t n)
{
    return esg_json_add_item(obj, key, esg_json_array(v, n));
}

/* Number nodes (from a parse, or made by cJSON itself) become Raw %.17g
   text: cJSON prints them with 15 digits whenever that reads back within
   DBL_EPSILON, which changes the last bit of many doubles. */
static int numbers_to_raw(cJSON *item)
{
    for (; item; item = item->next) {
        if (cJSON_IsNumber(item)) {
            char text[32];
            int len = snprintf(text, sizeof text, "%.17g", item->valuedouble);
            char *copy = cJSON_malloc((size_t)len + 1);
            if (!copy)
                return 0;
            memcpy(copy, text, (size_t)len + 1);
            item->type = cJSON_Raw | (item->type & cJSON_StringIsConst);
            item->valuestring = copy;
        } else if (item->child && !numbers_to_raw(item->child)) {
            return 0;
        }
    }
    return 1;
}

char *esg_json_print_fmt(const cJSON *item, int formatted)
{
    if (!item)
        return NULL;
    cJSON *copy = cJSON_Duplicate(item, 1);
    if (!copy)
        return NULL;
    char *out = NULL;
    if (numbers_to_raw(copy))
        out = formatted ? cJSON_Print(copy) : cJSON_PrintUnformatted(copy);
    cJSON_Delete(copy);
    return out;
}

char *esg_json_print(const cJSON *item)
{
    return esg_json_print_fmt(item, 0);
}

char *esg_json_print_take(cJSON *item)
{
    if (!item)
        return NULL;
    cJSON *next = item->next;
    item->next = NULL; /* convert this node and its children, never its siblings */
    int ok = numbers_to_raw(item);
    item->next = next;
    return ok ? cJSON_PrintUnformatted(item) : NULL;
}

/* The numeric value of a Number node, or of a Raw node made by
   esg_json_number (its text must be a whole number literal). */
static int item_number(const cJSON *item, double *out)
{
    if (cJSON_IsNumber(item)) {
        *out = item->valuedouble;
        return 1;
    }
    if (cJSON_IsRaw(item) && item->valuestring && item->valuestring[0]) {
        char *end = NULL;
        errno = 0;
        double v = strtod(item->valuestring, &end);
        if (end && *end == '\0') {
            *out = v;
            return 1;
        }
    }
    return 0;
}

/* Look up `key`; ESG_OK with *item NULL when it is absent and optional. */
static esg_status lookup(const cJSON *obj, const char *key, const char *path, int required,
                         const cJSON **item, char *field, size_t nfield, esg_error_t *err)
{
    field_name(field, nfield, path, key);
    *item = NULL;
    if (!cJSON_IsObject(obj))
        return esg_error_set(err, ESG_EINVAL, "%s: expected an object, got %s",
                             path && path[0] ? path : "(top level)", obj ? type_name(obj)
                                                                         : "nothing");
    *item = cJSON_GetObjectItemCaseSensitive(obj, key);
    if (!*item && required)
        return esg_error_set(err, ESG_EINVAL, "%s: missing (required)", field);
    return ESG_OK;
}

esg_status esg_json_get_double(const cJSON *obj, const char *key, const char *path,
                               int required, double *out, esg_error_t *err)
{
    char field[256];
    const cJSON *item;
    esg_status st = lookup(obj, key, path, required, &item, field, sizeof field, err);
    if (st != ESG_OK || !item)
        return st;
    double v;
    if (!item_number(item, &v))
        return esg_error_set(err, ESG_EINVAL, "%s: expected a number, got %s", field,
                             type_name(item));
    if (!isfinite(v))
        return esg_error_set(err, ESG_EINVAL, "%s: not a finite number (overflows a double)",
                             field);
    *out = v;
    return ESG_OK;
}

esg_status esg_json_get_int(const cJSON *obj, const char *key, const char *path,
                            int required, long lo, long hi, long *out, esg_error_t *err)
{
    char field[256];
    const cJSON *item;
    esg_status st = lookup(obj, key, path, required, &item, field, sizeof field, err);
    if (st != ESG_OK || !item)
        return st;
    double v;
    if (!item_number(item, &v))
        return esg_error_set(err, ESG_EINVAL, "%s: expected an integer, got %s", field,
                             type_name(item));
    if (!isfinite(v))
        return esg_error_set(err, ESG_EINVAL, "%s: not a finite number", field);
    if (v != floor(v))
        return esg_error_set(err, ESG_EINVAL, "%s: expected an integer, got %.17g", field, v);
    if (v < (double)lo)
        return esg_error_set(err, ESG_EINVAL, "%s: must be >= %ld, got %.17g", field, lo, v);
    if (v > (double)hi)
        return esg_error_set(err, ESG_EINVAL, "%s: must be <= %ld, got %.17g", field, hi, v);
    *out = (long)v;
    return ESG_OK;
}

esg_status esg_json_get_bool(const cJSON *obj, const char *key, const char *path,
                             int required, int *out, esg_error_t *err)
{
    char field[256];
    const cJSON *item;
    esg_status st = lookup(obj, key, path, required, &item, field, sizeof field, err);
    if (st != ESG_OK || !item)
        return st;
    if (!cJSON_IsBool(item))
        return esg_error_set(err, ESG_EINVAL, "%s: expected a boolean, got %s", field,
                             type_name(item));
    *out = cJSON_IsTrue(item) ? 1 : 0;
    return ESG_OK;
}

esg_status esg_json_get_string(const cJSON *obj, const char *key, const char *path,
                               int required, size_t maxlen, const char **out,
                               esg_error_t *err)
{
    char field[256];
    const cJSON *item;
    esg_status st = lookup(obj, key, path, required, &item, field, sizeof field, err);
    if (st != ESG_OK || !item)
        return st;
    if (!cJSON_IsString(item) || !item->valuestring)
        return esg_error_set(err, ESG_EINVAL, "%s: expected a string, got %s", field,
                             type_name(item));
    size_t n = strlen(item->valuestring);
    if (n > maxlen)
        return esg_error_set(err, ESG_EINVAL, "%s: longer than %zu bytes (%zu)", field, maxlen,
                             n);
    *out = item->valuestring;
    return ESG_OK;
}

esg_status esg_json_get_doubles(const cJSON *arr, const char *path, double *out, size_t n,
                                esg_error_t *err)
{
    const char *p = path && path[0] ? path : "(value)";
    if (!cJSON_IsArray(arr))
        return esg_error_set(err, ESG_EINVAL, "%s: expected an array of %zu numbers, got %s", p,
                             n, arr ? type_name(arr) : "nothing");
    size_t k = 0;
    for (const cJSON *x = arr->child; x; x = x->next, k++) {
        if (k >= n)
            return esg_error_set(err, ESG_EINVAL, "%s: expected %zu numbers, got more", p, n);
        double v;
        if (!item_number(x, &v))
            return esg_error_set(err, ESG_EINVAL, "%s[%zu]: expected a number, got %s", p, k,
                                 type_name(x));
        if (!isfinite(v))
            return esg_error_set(err, ESG_EINVAL, "%s[%zu]: not a finite number", p, k);
        out[k] = v;
    }
    if (k != n)
        return esg_error_set(err, ESG_EINVAL, "%s: expected %zu numbers, got %zu", p, n, k);
    return ESG_OK;
}

esg_status esg_json_check_keys(const cJSON *obj, const char *path, const char *const *allowed,
                               esg_error_t *err)
{
    const char *p = path && path[0] ? path : "(top level)";
    if (!cJSON_IsObject(obj))
        return esg_error_set(err, ESG_EINVAL, "%s: expected an object, got %s", p,
                             obj ? type_name(obj) : "nothing");
    char field[256];
    for (const cJSON *x = obj->child; x; x = x->next) {
        const char *key = x->string ? x->string : "";
        int ok = 0;
        for (size_t a = 0; allowed && allowed[a]; a++)
            if (strcmp(allowed[a], key) == 0) {
                ok = 1;
                break;
            }
        field_name(field, sizeof field, path, key);
        if (!ok) {
            char list[200] = "";
            size_t used = 0;
            for (size_t a = 0; allowed && allowed[a] && used < sizeof list; a++) {
                int w = snprintf(list + used, sizeof list - used, "%s%s", a ? ", " : "",
                                 allowed[a]);
                if (w < 0)
                    break;
                used += (size_t)w;
            }
            return esg_error_set(err, ESG_EINVAL, "%s: unknown key (allowed: %s)", field, list);
        }
        /* cJSON keeps both copies of a repeated key and reads the first. */
        for (const cJSON *y = obj->child; y != x; y = y->next)
            if (y->string && strcmp(y->string, key) == 0)
                return esg_error_set(err, ESG_EINVAL, "%s: duplicate key", field);
    }
    return ESG_OK;
}
