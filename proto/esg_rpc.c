/* esg_rpc.c: JSON-RPC 2.0 envelopes, bulk-array frames and multipart I/O. */
#include "esg_rpc.h"

#include "esg_json.h"

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <zmq.h>

/* Bulk frames are little-endian float64; this codec copies them as they
   are in memory, which is only right on a little-endian host. */
_Static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "ESG needs a little-endian host");

const char *esg_rpc_code_name(int code)
{
    switch (code) {
    case ESG_RPC_PARSE_ERROR: return "parse error";
    case ESG_RPC_INVALID_REQUEST: return "invalid request";
    case ESG_RPC_METHOD_NOT_FOUND: return "method not found";
    case ESG_RPC_INVALID_PARAMS: return "invalid params";
    case ESG_RPC_INTERNAL_ERROR: return "internal error";
    case ESG_RPC_VERSION: return "unsupported protocol version";
    case ESG_RPC_NO_SESSION: return "no session";
    case ESG_RPC_NOT_FOUND: return "not found";
    case ESG_RPC_EXISTS: return "already exists";
    case ESG_RPC_BUSY: return "session busy";
    case ESG_RPC_SOLVE_FAILED: return "solve failed";
    case ESG_RPC_CANCELLED: return "cancelled";
    case ESG_RPC_ENGINE: return "engine failure";
    case ESG_RPC_LIMIT: return "limit exceeded";
    case ESG_RPC_BAD_FRAME: return "bad frame reference";
    case ESG_RPC_IN_USE: return "in use";
    case ESG_RPC_PATH: return "path not allowed";
    case ESG_RPC_IO: return "input/output error";
    case ESG_RPC_HELLO_FIRST: return "hello first";
    case ESG_RPC_NOT_READY: return "not ready";
    case ESG_RPC_SHUTDOWN: return "shutting down";
    case ESG_RPC_TIMEOUT: return "timed out";
    default: return "unknown error";
    }
}

int esg_rpc_fault(esg_rpc_fault_t *f, int code, const char *fmt, ...)
{
    if (f) {
        va_list ap;
        va_start(ap, fmt);
        f->code = code;
        vsnprintf(f->msg, sizeof f->msg, fmt, ap);
        va_end(ap);
    }
    return code;
}

double esg_rpc_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* ------------------------------------------------------------------ */
/* Decoding                                                            */

void esg_msg_clear(esg_msg_t *m)
{
    if (!m)
        return;
    cJSON_Delete(m->root);
    memset(m, 0, sizeof *m);
}

/* JSON-RPC 2.0 ids are strings, numbers or null (null: the reply to a
   message whose id could not be read). */
static int valid_id(const cJSON *id)
{
    return cJSON_IsString(id) || cJSON_IsNumber(id) || cJSON_IsRaw(id) || cJSON_IsNull(id);
}

/* The end of the JSON value that starts at t[k] (text a strict parse has
   accepted, so only strings need care). */
static size_t skip_value(const char *t, size_t n, size_t k)
{
    int depth = 0;
    do {
        if (t[k] == '"') {
            for (k++; k < n && t[k] != '"'; k++)
                if (t[k] == '\\')
                    k++;
            k++;
        } else {
            if (t[k] == '{' || t[k] == '[')
                depth++;
            else if (t[k] == '}' || t[k] == ']')
                depth--;
            k++;
            if (depth == 0)
                while (k < n && !strchr(",}]", t[k]))
                    k++;
        }
    } while (depth > 0 && k < n);
    return k;
}

/* The text of the top-level member "id" of the object in t[0..n), when it
   is a number: *len bytes at the returned pointer. NULL otherwise. */
static const char *raw_id(const char *t, size_t n, size_t *len)
{
    size_t k = 0;
    while (k < n && t[k] != '{')
        k++;
    for (k++; k < n;) {
        while (k < n && (t[k] == ' ' || t[k] == '\t' || t[k] == '\n' || t[k] == '\r' ||
                         t[k] == ','))
            k++;
        if (k >= n || t[k] != '"')
            return NULL;
        size_t key = k + 1, kend = skip_value(t, n, k) - 1;
        k = kend + 1;
        while (k < n && t[k] != ':')
            k++;
        for (k++; k < n && (t[k] == ' ' || t[k] == '\t' || t[k] == '\n' || t[k] == '\r');)
            k++;
        if (k >= n)
            return NULL;
        size_t v = k;
        k = skip_value(t, n, k);
        if (kend - key == 2 && memcmp(t + key, "id", 2) == 0) {
            size_t e = k;
            while (e > v && strchr(" \t\n\r", t[e - 1]))
                e--;
            *len = e - v;
            return (t[v] == '-' || (t[v] >= '0' && t[v] <= '9')) ? t + v : NULL;
        }
    }
    return NULL;
}

/* A numeric id becomes a Raw node with the text as sent (1e999, 2^64 + 1,
   1.0 are echoed byte for byte; cJSON's double would not print them back),
   its valuedouble kept for comparisons. */
static int keep_id_text(esg_msg_t *m, const esg_frame_t *f0)
{
    size_t len = 0;
    const char *t = raw_id(f0->data, f0->size, &len);
    if (!t || len == 0)
        return 0;   /* e.g. a key spelled with escapes: the number stays */
    if (len > 1024)
        return -1;
    char *text = malloc(len + 1);
    if (!text)
        return -1;
    memcpy(text, t, len);
    text[len] = '\0';
    cJSON *raw = cJSON_CreateRaw(text);
    free(text);
    if (!raw)
        return -1;
    raw->valuedouble = m->id->valuedouble;
    raw->valueint = m->id->valueint;
    if (!cJSON_ReplaceItemInObjectCaseSensitive(m->root, "id", raw)) {
        cJSON_Delete(raw);
        return -1;
    }
    m->id = raw;
    return 0;
}

/* Members an object of a message may have; more is refused, so that the
   duplicate check below stays cheap. */
#define MAX_MEMBERS 1024

/* The first duplicated member name in x or below it (JSON leaves duplicates
   undefined and cJSON keeps both: refuse them), or NULL. *too_many is set
   when an object has more than MAX_MEMBERS members. */
static const char *duplicate_key(const cJSON *x, int *too_many)
{
    for (; x; x = x->next) {
        if (cJSON_IsObject(x)) {
            size_t n = 0;
            for (const cJSON *a = x->child; a; a = a->next) {
                if (++n > MAX_MEMBERS) {
                    *too_many = 1;
                    return "";
                }
                for (const cJSON *b = a->next; b; b = b->next)
                    if (strcmp(a->string, b->string) == 0)
                        return a->string;
            }
        }
        if ((cJSON_IsObject(x) || cJSON_IsArray(x)) && x->child) {
            const char *d = duplicate_key(x->child, too_many);
            if (d)
                return d;
        }
    }
    return NULL;
}

int esg_msg_decode(const esg_frame_t *frames, size_t nframes, esg_msg_t *m, esg_rpc_fault_t *f)
{
    memset(m, 0, sizeof *m);
    m->frames = frames;
    m->nframes = nframes;
    if (nframes < 1 || !frames[0].data)
        return esg_rpc_fault(f, ESG_RPC_INVALID_REQUEST, "empty message");
    esg_error_t e = {0};
    m->root = esg_json_parse(frames[0].data, frames[0].size, &e);
    if (!m->root)
        return esg_rpc_fault(f, ESG_RPC_PARSE_ERROR, "%s", e.msg);
    const cJSON *root = m->root;
    int too_many = 0;
    const char *dup = duplicate_key(root, &too_many);
    if (dup)
        return too_many ? esg_rpc_fault(f, ESG_RPC_INVALID_REQUEST,
                                        "an object has more than %d members", MAX_MEMBERS)
                        : esg_rpc_fault(f, ESG_RPC_INVALID_REQUEST,
                                        "duplicate member \"%s\"", dup);
    if (cJSON_IsArray(root))
        return esg_rpc_fault(f, ESG_RPC_INVALID_REQUEST, "batches are not supported");
    if (!cJSON_IsObject(root))
        return esg_rpc_fault(f, ESG_RPC_INVALID_REQUEST, "a message must be a JSON object");
    const cJSON *id = cJSON_GetObjectItemCaseSensitive(root, "id");
    if (id && valid_id(id))
        m->id = id;
    if (cJSON_IsNumber(id) && keep_id_text(m, &frames[0]))
        return esg_rpc_fault(f, ESG_RPC_INVALID_REQUEST,
                             "a numeric \"id\" must be at most 1024 characters");
    if (m->id)
        id = m->id;
    const cJSON *ver = cJSON_GetObjectItemCaseSensitive(root, "jsonrpc");
    if (!cJSON_IsString(ver) || strcmp(ver->valuestring, "2.0") != 0)
        return esg_rpc_fault(f, ESG_RPC_INVALID_REQUEST, "\"jsonrpc\" must be \"2.0\"");
    if (id && !valid_id(id))
        return esg_rpc_fault(f, ESG_RPC_INVALID_REQUEST,
                             "\"id\" must be a string, a number or null");
    const cJSON *method = cJSON_GetObjectItemCaseSensitive(root, "method");
    const cJSON *result = cJSON_GetObjectItemCaseSensitive(root, "result");
    const cJSON *error = cJSON_GetObjectItemCaseSensitive(root, "error");
    if (method) {
        if (!cJSON_IsString(method) || !method->valuestring[0])
            return esg_rpc_fault(f, ESG_RPC_INVALID_REQUEST, "\"method\" must be a string");
        if (result || error)
            return esg_rpc_fault(f, ESG_RPC_INVALID_REQUEST,
                                 "a request cannot carry \"result\" or \"error\"");
        for (const cJSON *c = root->child; c; c = c->next)
            if (strcmp(c->string, "jsonrpc") && strcmp(c->string, "id") &&
                strcmp(c->string, "method") && strcmp(c->string, "params"))
                return esg_rpc_fault(f, ESG_RPC_INVALID_REQUEST, "unknown member \"%s\"",
                                     c->string);
        m->method = method->valuestring;
        m->kind = id ? ESG_MSG_REQUEST : ESG_MSG_NOTIFICATION;
        const cJSON *params = cJSON_GetObjectItemCaseSensitive(root, "params");
        if (params && !cJSON_IsNull(params)) {
            if (cJSON_IsArray(params))
                return esg_rpc_fault(f, ESG_RPC_INVALID_PARAMS,
                                     "params must be an object (by-name), not an array");
            if (!cJSON_IsObject(params))
                return esg_rpc_fault(f, ESG_RPC_INVALID_REQUEST, "params must be an object");
            m->params = params;
        }
        return 0;
    }
    if (!id)
        return esg_rpc_fault(f, ESG_RPC_INVALID_REQUEST, "no \"method\" and no \"id\"");
    if (!!result == !!error)
        return esg_rpc_fault(f, ESG_RPC_INVALID_REQUEST,
                             "a reply carries exactly one of \"result\" and \"error\"");
    if (result) {
        m->kind = ESG_MSG_RESULT;
        m->result = result;
        return 0;
    }
    const cJSON *code = cJSON_GetObjectItemCaseSensitive(error, "code");
    if (!cJSON_IsObject(error) || !cJSON_IsNumber(code) ||
        !(fabs(code->valuedouble) <= 2147483647.0) || code->valuedouble != floor(code->valuedouble))
        return esg_rpc_fault(f, ESG_RPC_INVALID_REQUEST,
                             "\"error\" needs an integer \"code\"");
    const cJSON *msg = cJSON_GetObjectItemCaseSensitive(error, "message");
    m->kind = ESG_MSG_ERROR;
    m->err_code = (int)code->valuedouble;
    m->err_message = cJSON_IsString(msg) ? msg->valuestring : "";
    m->err_data = cJSON_GetObjectItemCaseSensitive(error, "data");
    return 0;
}

static int reserve(double **buf, size_t *cap, size_t need)
{
    if (need <= *cap && *buf)
        return 0;
    size_t n = need ? need : 1;
    double *p = realloc(*buf, n * sizeof *p);
    if (!p)
        return -1;
    *buf = p;
    *cap = n;
    return 0;
}

static double num_value(const cJSON *x, int *ok)
{
    if (cJSON_IsNumber(x) || cJSON_IsRaw(x)) {
        *ok = isfinite(x->valuedouble);
        return x->valuedouble;
    }
    *ok = 0;
    return 0.0;
}

/* An integer-valued JSON number in [lo, hi]. */
static int get_count(const cJSON *x, double lo, double hi, size_t *out)
{
    int ok;
    double v = num_value(x, &ok);
    if (!ok || v != floor(v) || v < lo || v > hi)
        return -1;
    *out = (size_t)v;
    return 0;
}

static int get_frame_ref(const esg_msg_t *m, const cJSON *item, const char *path, size_t cols,
                         size_t max_rows, double **buf, size_t *cap, size_t *n_out,
                         esg_rpc_fault_t *f)
{
    static const char *const keys[] = {"frame", "frames", "dtype", "shape", NULL};
    for (const cJSON *c = item->child; c; c = c->next) {
        int known = 0;
        for (size_t k = 0; keys[k]; k++)
            known |= strcmp(c->string, keys[k]) == 0;
        if (!known)
            return esg_rpc_fault(f, ESG_RPC_BAD_FRAME, "%s: unknown key \"%s\" in a frame reference",
                                 path, c->string);
    }
    size_t k0, nf = 1, n, c2 = 1;
    const cJSON *fr = cJSON_GetObjectItemCaseSensitive(item, "frame");
    const cJSON *fs = cJSON_GetObjectItemCaseSensitive(item, "frames");
    const cJSON *dt = cJSON_GetObjectItemCaseSensitive(item, "dtype");
    const cJSON *sh = cJSON_GetObjectItemCaseSensitive(item, "shape");
    if (!fr || get_count(fr, 1, 1e9, &k0))
        return esg_rpc_fault(f, ESG_RPC_BAD_FRAME, "%s.frame must be an integer >= 1", path);
    if (fs && get_count(fs, 1, 1e9, &nf))
        return esg_rpc_fault(f, ESG_RPC_BAD_FRAME, "%s.frames must be an integer >= 1", path);
    if (!cJSON_IsString(dt) || strcmp(dt->valuestring, "f8") != 0)
        return esg_rpc_fault(f, ESG_RPC_BAD_FRAME, "%s.dtype must be \"f8\"", path);
    int ns = cJSON_IsArray(sh) ? cJSON_GetArraySize(sh) : -1;
    if (ns < 1 || ns > 2 || get_count(cJSON_GetArrayItem(sh, 0), 0, 1e15, &n) ||
        (ns == 2 && get_count(cJSON_GetArrayItem(sh, 1), 0, 1e6, &c2)))
        return esg_rpc_fault(f, ESG_RPC_BAD_FRAME,
                             "%s.shape must be [n] or [n, m] of non-negative integers", path);
    if (c2 != cols)
        return esg_rpc_fault(f, ESG_RPC_BAD_FRAME, "%s.shape: expected [n, %zu], got [%zu, %zu]",
                             path, cols, n, c2);
    if (n > max_rows)
        return esg_rpc_fault(f, ESG_RPC_BAD_FRAME, "%s.shape: %zu rows exceed the limit %zu",
                             path, n, max_rows);
    if (k0 >= m->nframes || nf > m->nframes - k0)
        return esg_rpc_fault(f, ESG_RPC_BAD_FRAME,
                             "%s: frames %zu..%zu do not exist (message has frames 1..%zu)",
                             path, k0, k0 + nf - 1, m->nframes - 1);
    size_t bytes = 0;
    for (size_t k = k0; k < k0 + nf; k++)
        bytes += m->frames[k].size;
    size_t need = n * cols;
    if (bytes != need * sizeof(double))
        return esg_rpc_fault(f, ESG_RPC_BAD_FRAME,
                             "%s: frames hold %zu bytes, shape [%zu, %zu] of f8 needs %zu", path,
                             bytes, n, cols, need * sizeof(double));
    if (reserve(buf, cap, need))
        return esg_rpc_fault(f, ESG_RPC_INTERNAL_ERROR, "%s: out of memory", path);
    char *dst = (char *)*buf;
    for (size_t k = k0; k < k0 + nf; k++) {
        if (m->frames[k].size)
            memcpy(dst, m->frames[k].data, m->frames[k].size);
        dst += m->frames[k].size;
    }
    for (size_t k = 0; k < need; k++)
        if (!isfinite((*buf)[k]))
            return esg_rpc_fault(f, ESG_RPC_INVALID_PARAMS, "%s: value %zu (row %zu) is not finite",
                                 path, k, k / cols);
    *n_out = n;
    return 0;
}

static int get_json_array(const cJSON *item, const char *path, size_t cols, size_t max_rows,
                          double **buf, size_t *cap, size_t *n_out, esg_rpc_fault_t *f)
{
    size_t len = (size_t)cJSON_GetArraySize(item);
    int nested = item->child && cJSON_IsArray(item->child);
    size_t n = nested ? len : len / cols;
    if (!nested && len % cols)
        return esg_rpc_fault(f, ESG_RPC_INVALID_PARAMS,
                             "%s: %zu numbers is not a whole number of rows of %zu", path, len,
                             cols);
    if (n > max_rows)
        return esg_rpc_fault(f, ESG_RPC_INVALID_PARAMS, "%s: %zu rows exceed the limit %zu", path,
                             n, max_rows);
    if (reserve(buf, cap, n * cols))
        return esg_rpc_fault(f, ESG_RPC_INTERNAL_ERROR, "%s: out of memory", path);
    size_t k = 0, row = 0;
    for (const cJSON *r = item->child; r; r = r->next, row++) {
        if (nested) {
            if (!cJSON_IsArray(r) || (size_t)cJSON_GetArraySize(r) != cols)
                return esg_rpc_fault(f, ESG_RPC_INVALID_PARAMS,
                                     "%s[%zu] must be an array of %zu numbers", path, row, cols);
            for (const cJSON *x = r->child; x; x = x->next) {
                int ok;
                (*buf)[k++] = num_value(x, &ok);
                if (!ok)
                    return esg_rpc_fault(f, ESG_RPC_INVALID_PARAMS,
                                         "%s[%zu] holds a non-number or non-finite value", path,
                                         row);
            }
        } else {
            int ok;
            (*buf)[k++] = num_value(r, &ok);
            if (!ok)
                return esg_rpc_fault(f, ESG_RPC_INVALID_PARAMS,
                                     "%s[%zu] is not a finite number", path, row);
        }
    }
    *n_out = n;
    return 0;
}

int esg_msg_get_array(const esg_msg_t *m, const cJSON *item, const char *path, size_t cols,
                      size_t max_rows, double **buf, size_t *cap, size_t *n_out,
                      esg_rpc_fault_t *f)
{
    if (cols < 1)
        return esg_rpc_fault(f, ESG_RPC_INTERNAL_ERROR, "%s: zero columns", path);
    if (!item)
        return esg_rpc_fault(f, ESG_RPC_INVALID_PARAMS, "%s is missing", path);
    if (cJSON_IsObject(item))
        return get_frame_ref(m, item, path, cols, max_rows, buf, cap, n_out, f);
    if (cJSON_IsArray(item))
        return get_json_array(item, path, cols, max_rows, buf, cap, n_out, f);
    return esg_rpc_fault(f, ESG_RPC_INVALID_PARAMS,
                         "%s must be an array or a frame reference {\"frame\": k, ...}", path);
}

/* ------------------------------------------------------------------ */
/* Encoding                                                            */

typedef struct {
    size_t off, size;   /* bytes within bulk */
} span_t;

struct esg_out {
    char *json;          /* frame 0, owned (cJSON print)                    */
    size_t json_len;
    char *bulk;          /* bulk bytes of every array, reused               */
    size_t bulk_len, bulk_cap;
    span_t *span;        /* bulk frames 1..nspan                            */
    size_t nspan, span_cap;
};

esg_out_t *esg_out_new(void)
{
    return calloc(1, sizeof(esg_out_t));
}

void esg_out_destroy(esg_out_t **self_p)
{
    if (!self_p || !*self_p)
        return;
    esg_out_t *self = *self_p;
    free(self->json);
    free(self->bulk);
    free(self->span);
    free(self);
    *self_p = NULL;
}

void esg_out_reset(esg_out_t *self)
{
    free(self->json);
    self->json = NULL;
    self->json_len = 0;
    self->bulk_len = 0;
    self->nspan = 0;
}

static int add_span(esg_out_t *self, size_t off, size_t size)
{
    if (self->nspan == self->span_cap) {
        size_t n = self->span_cap ? 2 * self->span_cap : 16;
        span_t *p = realloc(self->span, n * sizeof *p);
        if (!p)
            return -1;
        self->span = p;
        self->span_cap = n;
    }
    self->span[self->nspan++] = (span_t){off, size};
    return 0;
}

static cJSON *frame_ref(size_t k, size_t nf, size_t n, size_t cols)
{
    cJSON *ref = cJSON_CreateObject();
    cJSON *shape = cJSON_CreateArray();
    if (!ref || !shape)
        goto fail;
    cJSON_AddItemToArray(shape, cJSON_CreateNumber((double)n));
    if (cols > 1)
        cJSON_AddItemToArray(shape, cJSON_CreateNumber((double)cols));
    if (cJSON_GetArraySize(shape) != (cols > 1 ? 2 : 1) ||
        !cJSON_AddNumberToObject(ref, "frame", (double)k) ||
        (nf > 1 && !cJSON_AddNumberToObject(ref, "frames", (double)nf)) ||
        !cJSON_AddStringToObject(ref, "dtype", "f8") ||
        !cJSON_AddItemToObject(ref, "shape", shape))
        goto fail;
    return ref;
fail:
    cJSON_Delete(shape);
    cJSON_Delete(ref);
    return NULL;
}

cJSON *esg_out_array(esg_out_t *self, const double *v, size_t n, size_t cols, int binary)
{
    if (cols < 1)
        return NULL;
    if (!binary) {
        if (cols == 1)
            return esg_json_array(v, n);
        cJSON *arr = cJSON_CreateArray();
        for (size_t r = 0; arr && r < n; r++) {
            cJSON *row = esg_json_array(v + r * cols, cols);
            if (!row || !cJSON_AddItemToArray(arr, row)) {
                cJSON_Delete(row);
                cJSON_Delete(arr);
                return NULL;
            }
        }
        return arr;
    }
    size_t bytes = n * cols * sizeof(double);
    if (self->bulk_len + bytes > self->bulk_cap) {
        size_t cap = self->bulk_cap ? self->bulk_cap : ESG_RPC_CHUNK;
        while (cap < self->bulk_len + bytes)
            cap *= 2;
        char *p = realloc(self->bulk, cap);
        if (!p)
            return NULL;
        self->bulk = p;
        self->bulk_cap = cap;
    }
    size_t off = self->bulk_len;
    if (bytes)
        memcpy(self->bulk + off, v, bytes);
    self->bulk_len += bytes;
    size_t first = self->nspan + 1, nf = 0;
    size_t done = 0;
    do {
        size_t sz = bytes - done < ESG_RPC_CHUNK ? bytes - done : ESG_RPC_CHUNK;
        if (add_span(self, off + done, sz))
            return NULL;
        done += sz;
        nf++;
    } while (done < bytes);
    return frame_ref(first, nf, n, cols);
}

static int set_json(esg_out_t *self, cJSON *root)
{
    free(self->json);
    self->json = esg_json_print_take(root);
    cJSON_Delete(root);
    if (!self->json) {
        self->json_len = 0;
        return -1;
    }
    self->json_len = strlen(self->json);
    return 0;
}

static cJSON *envelope(const cJSON *id)
{
    cJSON *root = cJSON_CreateObject();
    if (!root || !cJSON_AddStringToObject(root, "jsonrpc", "2.0"))
        goto fail;
    if (id) {
        cJSON *idc = cJSON_Duplicate(id, 1);
        if (!idc || !cJSON_AddItemToObject(root, "id", idc)) {
            cJSON_Delete(idc);
            goto fail;
        }
    }
    return root;
fail:
    cJSON_Delete(root);
    return NULL;
}

int esg_out_request(esg_out_t *self, const cJSON *id, const char *method, cJSON *params)
{
    cJSON *root = envelope(id);
    if (!root || !cJSON_AddStringToObject(root, "method", method) ||
        (params && !cJSON_AddItemToObject(root, "params", params))) {
        cJSON_Delete(params);
        cJSON_Delete(root);
        return -1;
    }
    return set_json(self, root);
}

int esg_out_notification(esg_out_t *self, const char *method, cJSON *params)
{
    return esg_out_request(self, NULL, method, params);
}

int esg_out_result(esg_out_t *self, const cJSON *id, cJSON *result)
{
    cJSON *root = envelope(id);
    if (!result)
        result = cJSON_CreateObject();
    if (!root || !result || !cJSON_AddItemToObject(root, "result", result)) {
        cJSON_Delete(result);
        cJSON_Delete(root);
        return -1;
    }
    return set_json(self, root);
}

int esg_out_error(esg_out_t *self, const cJSON *id, const esg_rpc_fault_t *f)
{
    self->bulk_len = 0;
    self->nspan = 0;
    cJSON *root = envelope(NULL);
    cJSON *err = cJSON_CreateObject();
    if (!root || !err)
        goto fail;
    cJSON *idc = id ? cJSON_Duplicate(id, 1) : cJSON_CreateNull();
    if (!idc || !cJSON_AddItemToObject(root, "id", idc)) {
        cJSON_Delete(idc);
        goto fail;
    }
    int code = f && f->code ? f->code : ESG_RPC_INTERNAL_ERROR;
    const char *msg = f && f->msg[0] ? f->msg : esg_rpc_code_name(code);
    /* Messages quote what a peer sent: never echo bytes that are not UTF-8. */
    char clean[sizeof f->msg];
    size_t mlen = strlen(msg), at;
    if (mlen < sizeof clean && (at = esg_utf8_check(msg, mlen)) < mlen) {
        memcpy(clean, msg, mlen + 1);
        while ((at = esg_utf8_check(clean, mlen)) < mlen)
            clean[at] = '?';
        msg = clean;
    }
    if (!cJSON_AddNumberToObject(err, "code", code) ||
        !cJSON_AddStringToObject(err, "message", msg))
        goto fail;
    cJSON *data = cJSON_AddObjectToObject(err, "data");
    if (!data || !cJSON_AddStringToObject(data, "name", esg_rpc_code_name(code)) ||
        (f && f->reason && !cJSON_AddStringToObject(data, "reason", f->reason)))
        goto fail;
    if (!cJSON_AddItemToObject(root, "error", err)) {
        cJSON_Delete(root);
        return set_json(self, NULL);
    }
    return set_json(self, root);
fail:
    cJSON_Delete(err);
    cJSON_Delete(root);
    return set_json(self, NULL);
}

size_t esg_out_nframes(const esg_out_t *self)
{
    return 1 + self->nspan;
}

esg_frame_t esg_out_frame(const esg_out_t *self, size_t k)
{
    if (k == 0)
        return (esg_frame_t){self->json, self->json_len};
    if (k > self->nspan)
        return (esg_frame_t){NULL, 0};
    const span_t *s = &self->span[k - 1];
    return (esg_frame_t){self->bulk + s->off, s->size};
}

static int send_frame(void *sock, const void *data, size_t size, int zflags)
{
    for (;;) {
        if (zmq_send(sock, size ? data : "", size, zflags) >= 0)
            return 0;
        if (errno != EINTR)
            return -1;
    }
}

int esg_out_send(const esg_out_t *self, void *sock, const esg_frame_t *prefix, size_t nprefix,
                 int zflags)
{
    if (!self->json) {
        errno = EINVAL;
        return -1;
    }
    size_t nf = esg_out_nframes(self);
    for (size_t k = 0; k < nprefix; k++)
        if (send_frame(sock, prefix[k].data, prefix[k].size, zflags | ZMQ_SNDMORE))
            return -1;
    for (size_t k = 0; k < nf; k++) {
        esg_frame_t fr = esg_out_frame(self, k);
        /* Once the first part has gone, the rest of a multipart message
           cannot fail on HWM: ZeroMQ queues it atomically. */
        if (send_frame(sock, fr.data, fr.size, zflags | (k + 1 < nf ? ZMQ_SNDMORE : 0)))
            return -1;
    }
    return 0;
}

/* ------------------------------------------------------------------ */
/* Receiving                                                           */

struct esg_in {
    size_t max;           /* frames kept                                    */
    size_t n;             /* frames of the last message                     */
    zmq_msg_t *msg;       /* [max], initialized                             */
    esg_frame_t *view;    /* [max]                                          */
    zmq_msg_t drain;      /* extras                                         */
};

esg_in_t *esg_in_new(size_t max_frames)
{
    if (max_frames < 2)
        max_frames = 2;
    esg_in_t *self = calloc(1, sizeof *self);
    if (!self)
        return NULL;
    self->msg = calloc(max_frames, sizeof *self->msg);
    self->view = calloc(max_frames, sizeof *self->view);
    if (!self->msg || !self->view) {
        free(self->msg);
        free(self->view);
        free(self);
        return NULL;
    }
    self->max = max_frames;
    for (size_t k = 0; k < max_frames; k++)
        zmq_msg_init(&self->msg[k]);
    zmq_msg_init(&self->drain);
    return self;
}

void esg_in_destroy(esg_in_t **self_p)
{
    if (!self_p || !*self_p)
        return;
    esg_in_t *self = *self_p;
    for (size_t k = 0; k < self->max; k++)
        zmq_msg_close(&self->msg[k]);
    zmq_msg_close(&self->drain);
    free(self->msg);
    free(self->view);
    free(self);
    *self_p = NULL;
}

static int more(void *sock)
{
    int m = 0;
    size_t sz = sizeof m;
    if (zmq_getsockopt(sock, ZMQ_RCVMORE, &m, &sz))
        return 0;
    return m;
}

int esg_in_recv(esg_in_t *self, void *sock, int zflags)
{
    self->n = 0;
    int rc;
    while ((rc = zmq_msg_recv(&self->msg[0], sock, zflags)) < 0) {
        if (errno == EAGAIN || errno == EINTR)
            return 0;
        return -1;
    }
    self->n = 1;
    int over = 0;
    while (more(sock)) {
        zmq_msg_t *dst = self->n < self->max ? &self->msg[self->n] : &self->drain;
        while (zmq_msg_recv(dst, sock, 0) < 0)
            if (errno != EINTR)
                return -1;
        if (self->n < self->max)
            self->n++;
        else
            over = 1;
    }
    for (size_t k = 0; k < self->n; k++)
        self->view[k] = (esg_frame_t){zmq_msg_data(&self->msg[k]), zmq_msg_size(&self->msg[k])};
    return over ? -2 : (int)self->n;
}

int esg_in_srcfd(const esg_in_t *self)
{
    /* On a ROUTER, frame 0 is the routing id the socket made up; the
       frames after it came from the connection. */
    if (!self->n)
        return -1;
    return zmq_msg_get((zmq_msg_t *)&self->msg[self->n - 1], ZMQ_SRCFD);
}

const char *esg_in_property(const esg_in_t *self, const char *name)
{
    /* Frame 1: libzmq gives the routing-id frame of a ROUTER its metadata
       only on some paths (not when zmq_poll prefetched it); every frame
       that came off the wire has it. */
    if (self->n < 2)
        return NULL;
    return zmq_msg_gets((zmq_msg_t *)&self->msg[1], name);
}

const void *esg_in_conn(const esg_in_t *self)
{
    /* Every message of a connection shares one metadata object; its
       dictionary's strings live inside it. */
    return esg_in_property(self, "Socket-Type");
}

void *esg_in_pin(const esg_in_t *self, size_t max_bytes)
{
    if (self->n < 2 || zmq_msg_size((zmq_msg_t *)&self->msg[1]) > max_bytes)
        return NULL;
    zmq_msg_t *pin = malloc(sizeof *pin);
    if (!pin)
        return NULL;
    zmq_msg_init(pin);
    if (zmq_msg_copy(pin, (zmq_msg_t *)&self->msg[1]) != 0) {
        zmq_msg_close(pin);
        free(pin);
        return NULL;
    }
    return pin;
}

void esg_in_unpin(void **pin_p)
{
    if (!pin_p || !*pin_p)
        return;
    zmq_msg_close(*pin_p);
    free(*pin_p);
    *pin_p = NULL;
}

size_t esg_in_count(const esg_in_t *self)
{
    return self->n;
}

const esg_frame_t *esg_in_frames(const esg_in_t *self)
{
    return self->view;
}

/* ------------------------------------------------------------------ */
/* Helpers                                                             */

int esg_rpc_check_keys(const cJSON *params, const char *const *allowed, esg_rpc_fault_t *f)
{
    if (!params)
        return 0;
    for (const cJSON *c = params->child; c; c = c->next) {
        int ok = 0;
        for (size_t k = 0; allowed[k] && !ok; k++)
            ok = strcmp(c->string, allowed[k]) == 0;
        if (!ok)
            return esg_rpc_fault(f, ESG_RPC_INVALID_PARAMS, "params: unknown key \"%s\"",
                                 c->string);
    }
    return 0;
}

const char *esg_rpc_get_string(const cJSON *params, const char *key, int required, size_t maxlen,
                               esg_rpc_fault_t *f)
{
    const cJSON *x = params ? cJSON_GetObjectItemCaseSensitive(params, key) : NULL;
    if (!x) {
        if (required)
            esg_rpc_fault(f, ESG_RPC_INVALID_PARAMS, "params.%s is required", key);
        return NULL;
    }
    if (!cJSON_IsString(x) || !x->valuestring[0]) {
        esg_rpc_fault(f, ESG_RPC_INVALID_PARAMS, "params.%s must be a non-empty string", key);
        return NULL;
    }
    if (strlen(x->valuestring) > maxlen) {
        esg_rpc_fault(f, ESG_RPC_INVALID_PARAMS, "params.%s is longer than %zu bytes", key,
                      maxlen);
        return NULL;
    }
    return x->valuestring;
}

int esg_rpc_id_equal(const cJSON *a, const cJSON *b)
{
    if (!a || !b)
        return 0;
    if (cJSON_IsString(a) && cJSON_IsString(b))
        return strcmp(a->valuestring, b->valuestring) == 0;
    if (cJSON_IsRaw(a) && cJSON_IsRaw(b))
        return strcmp(a->valuestring, b->valuestring) == 0;
    if ((cJSON_IsNumber(a) || cJSON_IsRaw(a)) && (cJSON_IsNumber(b) || cJSON_IsRaw(b)))
        return a->valuedouble == b->valuedouble;
    return 0;
}
