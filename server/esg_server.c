/* esg_server.c: the dispatch table, the request handlers, and the main
   thread's side of solve jobs and engine calls. */
#include "esg_server.h"

#include "esg_accept.h"
#include "esg_builtin.h"
#include "esg_export.h"
#include "esg_case.h"
#include "esg_cgns.h"
#include "lib/esg_plot.h"
#include "esg_json.h"
#include "esg_lattice.h"
#include "esg_log.h"
#include "esg_report.h"
#include "esg_remote.h"
#include "esg_state.h"
#include "esg_writer.h"

#include <errno.h>
#include <malloc.h>
#include <stdarg.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zmq.h>

void esg_server_opts_default(esg_server_opts_t *opt)
{
    memset(opt, 0, sizeof *opt);
    long nc = sysconf(_SC_NPROCESSORS_ONLN);
    opt->threads = nc > 0 ? (int)nc : 1;
    opt->eval_timeout = 10.0;
    opt->max_frame_bytes = (size_t)64 << 20;
    opt->max_frames = 1024;
    opt->max_patch_nodes = (size_t)1 << 20;
    opt->max_session_nodes = (size_t)4 << 20;
    opt->max_lattice_nodes = (size_t)4 << 20;
    opt->max_sessions = 256;
    opt->max_queue = 64;
    opt->max_peers = 4096;
    opt->heartbeat_ms = 2000;
    opt->handshake_ms = 10000;
    opt->solve_timeout = 3600.0;
    opt->session_idle = 3600.0;
}

/* Static tag of a core status, for error.data.reason. */
static const char *status_tag(esg_status st)
{
    static const char *const tag[ESG_STATUS_COUNT] = {
        [ESG_OK] = "OK", [ESG_EINVAL] = "EINVAL", [ESG_ENOMEM] = "ENOMEM",
        [ESG_EDOMAIN] = "EDOMAIN", [ESG_EDEGENERATE] = "EDEGENERATE", [ESG_EEVAL] = "EEVAL",
        [ESG_ESINGULAR] = "ESINGULAR", [ESG_ENOCONV] = "ENOCONV", [ESG_ECANCEL] = "ECANCEL",
        [ESG_ELIMIT] = "ELIMIT", [ESG_EIO] = "EIO", [ESG_ENOTFOUND] = "ENOTFOUND",
    };
    return (int)st >= 0 && st < ESG_STATUS_COUNT && tag[st] ? tag[st] : "EUNKNOWN";
}

/* A core error as an RPC fault. */
static int core_fault(esg_rpc_fault_t *f, int code, const esg_error_t *e, esg_status st)
{
    esg_rpc_fault(f, code, "%s", e->msg[0] ? e->msg : esg_strerror(st));
    f->reason = status_tag(st);
    return code;
}

/* ------------------------------------------------------------------ */
/* Peers and sessions                                                  */

/* Give freed memory back to the system once a session's objects are gone,
   so that the daemon's RSS returns to its baseline (glibc keeps freed
   arena memory otherwise). */
static void trim_heap(void)
{
    malloc_trim(0);
}

/* ---- connections and their addresses (the identity rules, in one place) ----
   A peer is one connection. Its address (esg_pool.h) is its serial and its
   routing id; whatever is bound to an address (a session's remote surface,
   a solve's replies, an engine call) reaches that connection or nobody. */

static size_t peer_addr(const esg_peer_t *p, unsigned char *out)
{
    for (int k = 0; k < 8; k++)
        out[k] = (unsigned char)(p->conn >> (8 * k));
    memcpy(out + 8, p->id, p->len);
    return 8 + p->len;
}

/* The live peer at address addr, or NULL (gone, or its routing id now
   belongs to another connection). */
static esg_peer_t *peer_at(esg_server_t *srv, const void *addr, size_t len)
{
    if (len <= 8 || len > ESG_ADDR_MAX)
        return NULL;
    const unsigned char *a = addr;
    uint64_t conn = 0;
    for (int k = 0; k < 8; k++)
        conn |= (uint64_t)a[k] << (8 * k);
    for (size_t k = 0; k < srv->npeer; k++)
        if (srv->peer[k].conn == conn && srv->peer[k].len == len - 8 &&
            memcmp(srv->peer[k].id, a + 8, len - 8) == 0)
            return &srv->peer[k];
    return NULL;
}

static void cancel_route(esg_server_t *srv, const void *route, size_t len);

/* The largest first message of a connection (a hello is ~100 bytes). */
#define PIN_MAX_BYTES 4096

/* Forget peer k: its solves are cancelled (nobody is left to read their
   replies), its pin released. */
static void peer_drop(esg_server_t *srv, size_t k)
{
    unsigned char addr[ESG_ADDR_MAX];
    size_t n = peer_addr(&srv->peer[k], addr);
    cancel_route(srv, addr, n);
    esg_in_unpin(&srv->peer[k].pin);
    srv->peer[k] = srv->peer[--srv->npeer];
}

/* The peer that sent the message in `in` (frames[0] its routing id). A
   message from another connection than the one recorded under its routing
   id is from a new peer: the recorded one has gone (libzmq refuses a second
   live connection with an id in use: ROUTER_HANDOVER is off). */
static esg_peer_t *peer_get(esg_server_t *srv, const esg_frame_t *route, const esg_in_t *in)
{
    const void *meta = in ? esg_in_conn(in) : NULL;
    for (size_t k = 0; k < srv->npeer; k++) {
        esg_peer_t *p = &srv->peer[k];
        if (p->len != route->size || memcmp(p->id, route->data, route->size) != 0)
            continue;
        if (p->meta == meta)
            return p;
        esg_log(ESG_LOG_INFO, "a new connection uses the routing id of one that has gone");
        peer_drop(srv, k);
        break;
    }
    if (route->size > ESG_ROUTE_MAX || route->size == 0)
        return NULL;
    if (srv->npeer >= srv->opt.max_peers) {
        /* Forget the connection heard from least recently, one that never
           said hello first. */
        size_t old = 0;
        for (size_t k = 1; k < srv->npeer; k++) {
            const esg_peer_t *a = &srv->peer[k], *b = &srv->peer[old];
            if (a->hello < b->hello || (a->hello == b->hello && a->last < b->last))
                old = k;
        }
        peer_drop(srv, old);
    }
    if (srv->npeer == srv->cappeer) {
        size_t c = srv->cappeer ? 2 * srv->cappeer : 64;
        esg_peer_t *p = realloc(srv->peer, c * sizeof *p);
        if (!p)
            return NULL;
        srv->peer = p;
        srv->cappeer = c;
    }
    /* The pin holds the first message's bytes while the connection lives:
       only a small one (a hello) starts a peer. */
    void *pin = NULL;
    if (meta && !(pin = esg_in_pin(in, PIN_MAX_BYTES)))
        return NULL;
    esg_peer_t *p = &srv->peer[srv->npeer++];
    memset(p, 0, sizeof *p);
    memcpy(p->id, route->data, route->size);
    p->len = route->size;
    p->conn = ++srv->conn_serial;
    p->meta = meta;
    p->pin = pin;
    p->fd = -1;
    const char *user = in ? esg_in_property(in, "User-Id") : NULL;
    if (user)
        snprintf(p->key, sizeof p->key, "%s", user);
    return p;
}

static esg_session_t *session_find(esg_server_t *srv, const char *id)
{
    for (size_t k = 0; k < srv->nsess; k++)
        if (strcmp(srv->sess[k]->id, id) == 0)
            return srv->sess[k];
    return NULL;
}

int esg_server_init(esg_server_t *srv, const esg_server_opts_t *opt, void *router,
                    esg_pool_t *pool)
{
    memset(srv, 0, sizeof *srv);
    srv->opt = *opt;
    srv->router = router;
    srv->pool = pool;
    srv->t_start = esg_rpc_now();
    srv->out = esg_out_new();
    int nw = pool ? esg_pool_size(pool) : 0;
    srv->pending = calloc(nw ? (size_t)nw : 1, sizeof *srv->pending);
    /* Serials start from the clock, so that none repeats across restarts. */
    srv->conn_serial = (uint64_t)(esg_rpc_now() * 1e6);
    if (!srv->out || !srv->pending) {
        esg_out_destroy(&srv->out);
        free(srv->pending);
        return -1;
    }
    srv->export_fd = -1;
    srv->state_lock = -1;
    esg_error_t ee = {0};
    if (opt->export_dir && (srv->export_fd = esg_export_open_root(opt->export_dir, &ee)) < 0) {
        esg_log(ESG_LOG_ERROR, "%s", ee.msg);
        esg_out_destroy(&srv->out);
        free(srv->pending);
        return -1;
    }
    return 0;
}

void esg_server_fini(esg_server_t *srv)
{
    for (size_t k = 0; k < srv->nsess; k++)
        esg_session_destroy(&srv->sess[k]);
    free(srv->sess);
    for (size_t k = 0; k < srv->npeer; k++)
        esg_in_unpin(&srv->peer[k].pin);
    free(srv->peer);
    free(srv->pending);
    if (srv->export_fd >= 0)
        close(srv->export_fd);
    if (srv->state_lock >= 0)
        close(srv->state_lock);
    esg_out_destroy(&srv->out);
    memset(srv, 0, sizeof *srv);
}

/* ------------------------------------------------------------------ */
/* Sending                                                             */

static void send_out(esg_server_t *srv, const void *route, size_t route_len)
{
    esg_frame_t pre = {route, route_len};
    if (esg_out_send(srv->out, srv->router, &pre, 1, ZMQ_DONTWAIT)) {
        srv->n.dropped_replies++;
        esg_log(errno == EHOSTUNREACH ? ESG_LOG_DEBUG : ESG_LOG_WARN,
                "reply dropped: %s", zmq_strerror(errno));
        return;
    }
    for (size_t k = 0; k < esg_out_nframes(srv->out); k++)
        srv->n.bytes_out += esg_out_frame(srv->out, k).size;
}

/* The built message to the connection at address addr, if it still lives. */
static void send_to(esg_server_t *srv, const void *addr, size_t len)
{
    esg_peer_t *p = peer_at(srv, addr, len);
    if (!p) {
        srv->n.dropped_replies++;
        esg_log(ESG_LOG_DEBUG, "reply dropped: its connection has gone");
        return;
    }
    send_out(srv, p->id, p->len);
}

static void send_error_to(esg_server_t *srv, const void *addr, size_t len, const cJSON *id,
                          const esg_rpc_fault_t *f)
{
    srv->n.errors++;
    esg_out_reset(srv->out);
    if (esg_out_error(srv->out, id, f) == 0)
        send_to(srv, addr, len);
}

static void send_error(esg_server_t *srv, const void *route, size_t route_len, const cJSON *id,
                       const esg_rpc_fault_t *f)
{
    srv->n.errors++;
    esg_out_reset(srv->out);
    if (esg_out_error(srv->out, id, f) == 0)
        send_out(srv, route, route_len);
}

/* ------------------------------------------------------------------ */
/* Handlers                                                            */

typedef struct {
    esg_server_t *srv;
    const esg_frame_t *route;
    esg_peer_t *peer;
    unsigned char addr[ESG_ADDR_MAX]; /* the peer's address (esg_pool.h)          */
    size_t addr_len;
    esg_session_t *sess;    /* bound session, or NULL                        */
    const esg_msg_t *msg;
    const cJSON *params;    /* never NULL (an empty object when absent)       */
    esg_out_t *out;         /* bulk arrays of the result go here              */
    cJSON *result;          /* set by the handler on success                  */
    esg_rpc_fault_t fault;
    const char *unlink_kind;  /* "grid"/"lat": the files of an object deleted, */
    char unlink_name[ESG_NAME_MAX + 1]; /* removed after session.json is saved */
} call_t;

#define DEFERRED 1   /* the handler replies later (solve) */

typedef int (*handler_fn)(call_t *c);

enum {
    M_NOHELLO = 1,   /* allowed before hello                                  */
    M_SESSION = 2,   /* needs a bound session                                 */
    M_IDLE = 4,      /* refused while the session has a solve                 */
    M_SAVE = 8,      /* changes the session: written to --state-dir before    */
                     /* the reply                                             */
};

static int fault(call_t *c, int code, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
static int fault(call_t *c, int code, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    c->fault.code = code;
    vsnprintf(c->fault.msg, sizeof c->fault.msg, fmt, ap);
    va_end(ap);
    return code;
}

static int oom(call_t *c)
{
    return fault(c, ESG_RPC_INTERNAL_ERROR, "out of memory");
}

static cJSON *new_result(call_t *c)
{
    c->result = cJSON_CreateObject();
    return c->result;
}

/* params.key as an object (required). */
static const cJSON *get_object(call_t *c, const char *key)
{
    const cJSON *x = cJSON_GetObjectItemCaseSensitive(c->params, key);
    if (!cJSON_IsObject(x)) {
        fault(c, ESG_RPC_INVALID_PARAMS, "params.%s must be an object", key);
        return NULL;
    }
    return x;
}

/* The one name rule (esg_name_check) on a name of the request: 0, or the
   fault (-32602 naming `field`). */
static int check_name(call_t *c, const char *s, const char *field)
{
    esg_error_t e = {0};
    if (esg_name_check(s, field, &e) != ESG_OK)
        return fault(c, ESG_RPC_INVALID_PARAMS, "%s", e.msg);
    return 0;
}

/* params.<key>, a name (required unless !required: NULL and no fault when
   absent); NULL with the fault set when it breaks the name rule. */
static const char *get_name_opt(call_t *c, const char *key, int required)
{
    const char *s = esg_rpc_get_string(c->params, key, required, 4 * ESG_NAME_MAX, &c->fault);
    char field[48];
    snprintf(field, sizeof field, "params.%s", key);
    return s && check_name(c, s, field) ? NULL : s;
}

static const char *get_name(call_t *c, const char *key) { return get_name_opt(c, key, 1); }

/* The "name" of a definition object, named `field` in faults (the one name
   rule); NULL with the fault set. */
static const char *def_name(call_t *c, const cJSON *obj, const char *field)
{
    const cJSON *nm = cJSON_GetObjectItemCaseSensitive(obj, "name");
    if (!cJSON_IsString(nm)) {
        fault(c, ESG_RPC_INVALID_PARAMS, "%s must be a string", field);
        return NULL;
    }
    return check_name(c, nm->valuestring, field) ? NULL : nm->valuestring;
}

static int get_bool(call_t *c, const char *key, int dflt, int *out)
{
    const cJSON *x = cJSON_GetObjectItemCaseSensitive(c->params, key);
    if (!x) {
        *out = dflt;
        return 0;
    }
    if (!cJSON_IsBool(x))
        return fault(c, ESG_RPC_INVALID_PARAMS, "params.%s must be true or false", key);
    *out = cJSON_IsTrue(x);
    return 0;
}

static cJSON *domain_json(const esg_surface_t *s)
{
    double dom[4];
    esg_surface_domain(s, dom);
    return esg_json_array(dom, 4);
}

static const char *kind_name(esg_surf_kind k)
{
    return k == ESG_KIND_LATTICE ? "lattice" : k == ESG_KIND_REMOTE ? "remote" : "builtin";
}

/* ---- hello ---- */

static int h_hello(call_t *c)
{
    const char *proto = esg_rpc_get_string(c->params, "protocol", 1, 32, &c->fault);
    if (!proto)
        return c->fault.code;
    int major = -1, minor = -1, used = 0;
    if (sscanf(proto, "esg/%d.%d%n", &major, &minor, &used) != 2 || (size_t)used != strlen(proto) ||
        major < 0 || minor < 0)
        return fault(c, ESG_RPC_INVALID_PARAMS, "params.protocol must look like \"esg/1.0\"");
    if (major != ESG_PROTO_MAJOR)
        return fault(c, ESG_RPC_VERSION, "protocol %s is not supported; this server speaks %s",
                     proto, ESG_PROTO_NAME);
    const cJSON *cl = cJSON_GetObjectItemCaseSensitive(c->params, "client");
    if (cl && !cJSON_IsString(cl))
        return fault(c, ESG_RPC_INVALID_PARAMS, "params.client must be a string");
    c->peer->hello = 1;
    const esg_server_opts_t *o = &c->srv->opt;
    cJSON *r = new_result(c);
    cJSON *caps = cJSON_CreateArray(), *lim = cJSON_CreateObject(), *bi = cJSON_CreateArray();
    if (!r || !caps || !lim || !bi) {
        cJSON_Delete(caps);
        cJSON_Delete(lim);
        cJSON_Delete(bi);
        return oom(c);
    }
    static const char *const cap[] = {"binary-frames", "json-arrays", "builtin", "lattice",
                                      "remote", "progress", "cancel", "warm-start",
                                      "edge.share", "export", NULL};
    for (size_t k = 0; cap[k]; k++)
        cJSON_AddItemToArray(caps, cJSON_CreateString(cap[k]));
    for (size_t k = 0; k < esg_builtin_count(); k++)
        cJSON_AddItemToArray(bi, cJSON_CreateString(esg_builtin_info(k)->name));
    cJSON_AddNumberToObject(lim, "max_frame_bytes", (double)o->max_frame_bytes);
    cJSON_AddNumberToObject(lim, "max_frames", (double)o->max_frames);
    cJSON_AddNumberToObject(lim, "frame_chunk_bytes", (double)ESG_RPC_CHUNK);
    cJSON_AddNumberToObject(lim, "max_patch_nodes", (double)o->max_patch_nodes);
    cJSON_AddNumberToObject(lim, "max_session_nodes", (double)o->max_session_nodes);
    cJSON_AddNumberToObject(lim, "max_lattice_nodes", (double)o->max_lattice_nodes);
    cJSON_AddNumberToObject(lim, "max_sessions", (double)o->max_sessions);
    cJSON_AddNumberToObject(lim, "max_queue", (double)o->max_queue);
    cJSON_AddNumberToObject(lim, "threads", o->threads);
    cJSON_AddNumberToObject(lim, "eval_timeout", o->eval_timeout);
    cJSON_AddNumberToObject(lim, "eval_batch_max", (double)ESG_REMOTE_MAX_BATCH);
    cJSON_AddNumberToObject(lim, "max_name_bytes", ESG_NAME_MAX);
    cJSON_AddNumberToObject(lim, "max_concurrent_solves", o->threads);
    cJSON_AddNumberToObject(lim, "max_connections", (double)o->max_peers);
    cJSON_AddNumberToObject(lim, "solve_timeout", o->solve_timeout);
    cJSON_AddNumberToObject(lim, "session_idle", o->session_idle);
    cJSON_AddNumberToObject(lim, "handshake_ms", o->handshake_ms);
    cJSON_AddNumberToObject(lim, "heartbeat_ms", o->heartbeat_ms);
    cJSON_AddNumberToObject(lim, "heartbeat_timeout_ms", 3.0 * o->heartbeat_ms);
    cJSON_AddStringToObject(r, "security", o->curve_secret ? "curve" : "none");
    cJSON_AddBoolToObject(r, "durable", o->state_dir != NULL);
    cJSON_AddStringToObject(r, "protocol", ESG_PROTO_NAME);
    cJSON_AddStringToObject(r, "server", "esgd");
    cJSON_AddStringToObject(r, "version", ESG_SERVER_VERSION);
    cJSON_AddItemToObject(r, "capabilities", caps);
    cJSON_AddItemToObject(r, "limits", lim);
    cJSON_AddItemToObject(r, "builtins", bi);
    return 0;
}

/* ---- sessions ---- */

static int bind_session(call_t *c, esg_session_t *s)
{
    snprintf(c->peer->session, sizeof c->peer->session, "%s", s->id);
    c->sess = s;
    cJSON *r = new_result(c);
    if (!r || !cJSON_AddStringToObject(r, "session", s->id) ||
        !cJSON_AddStringToObject(r, "token", s->token))
        return oom(c);
    return 0;
}

static int h_session_open(call_t *c)
{
    esg_server_t *srv = c->srv;
    if (srv->nsess >= srv->opt.max_sessions)
        return fault(c, ESG_RPC_LIMIT, "%zu sessions are open (--max-sessions)", srv->nsess);
    if (srv->nsess == srv->capsess) {
        size_t n = srv->capsess ? 2 * srv->capsess : 16;
        esg_session_t **p = realloc(srv->sess, n * sizeof *p);
        if (!p)
            return oom(c);
        srv->sess = p;
        srv->capsess = n;
    }
    esg_session_t *s = esg_session_new(++srv->sess_serial);
    if (!s)
        return fault(c, ESG_RPC_INTERNAL_ERROR, "cannot make a session (memory or randomness)");
    /* Under CURVE the session belongs to the key that opened it. */
    snprintf(s->owner, sizeof s->owner, "%s", c->peer->key);
    srv->sess[srv->nsess++] = s;
    esg_log(ESG_LOG_INFO, "session %s opened (%zu open)", s->id, srv->nsess);
    return bind_session(c, s);
}

static int h_session_resume(call_t *c)
{
    const char *id = esg_rpc_get_string(c->params, "session", 1, 23, &c->fault);
    const char *tok = id ? esg_rpc_get_string(c->params, "token", 1, 39, &c->fault) : NULL;
    if (!id || !tok)
        return c->fault.code;
    esg_session_t *s = session_find(c->srv, id);
    /* The token, and under CURVE the key that opened the session: another
       allowed key never acts for it, token or not (same answer either way). */
    if (!s || !esg_session_token_ok(s, tok) || strcmp(s->owner, c->peer->key) != 0)
        return fault(c, ESG_RPC_NO_SESSION, "no session %s with that token%s", id,
                     c->peer->key[0] ? " for this key" : "");
    s->t_used = esg_rpc_now();
    int rc = bind_session(c, s);
    if (!rc)
        cJSON_AddBoolToObject(c->result, "busy", s->job != NULL);
    return rc;
}

static int h_session_close(call_t *c)
{
    esg_server_t *srv = c->srv;
    esg_session_t *s = c->sess;
    for (size_t k = 0; k < srv->nsess; k++)
        if (srv->sess[k] == s) {
            srv->sess[k] = srv->sess[--srv->nsess];
            break;
        }
    c->peer->session[0] = '\0';
    c->sess = NULL;
    cJSON *r = new_result(c);
    if (r)
        cJSON_AddStringToObject(r, "closed", s->id);
    esg_log(ESG_LOG_INFO, "session %s closed", s->id);
    if (srv->opt.state_dir)
        esg_state_remove_session(srv->opt.state_dir, s->id);
    esg_session_destroy(&s);
    trim_heap();
    return r ? 0 : oom(c);
}

/* ---- surfaces ---- */

static const esg_surface_t *lookup_surface(void *ctx, const char *name)
{
    esg_session_t *s = ctx;
    long k = esg_session_find_surface(s, name);
    return k < 0 ? NULL : s->surf[k].surf;
}

static int define_remote(call_t *c, const cJSON *obj, const char *name, long existing)
{
    static const char *const keys[] = {"name", "kind", "domain", "transport", NULL};
    esg_error_t e = {0};
    if (esg_json_check_keys(obj, "params.surface", keys, &e))
        return fault(c, ESG_RPC_INVALID_PARAMS, "%s", e.msg);
    const cJSON *d = cJSON_GetObjectItemCaseSensitive(obj, "domain");
    double dom[4];
    if (!d)
        return fault(c, ESG_RPC_INVALID_PARAMS, "params.surface.domain is required");
    if (esg_json_get_doubles(d, "params.surface.domain", dom, 4, &e))
        return fault(c, ESG_RPC_INVALID_PARAMS, "%s", e.msg);
    const char *tr = "binary";
    if (esg_json_get_string(obj, "transport", "params.surface", 0, 16, &tr, &e))
        return fault(c, ESG_RPC_INVALID_PARAMS, "%s", e.msg);
    if (strcmp(tr, "binary") && strcmp(tr, "json"))
        return fault(c, ESG_RPC_INVALID_PARAMS,
                     "params.surface.transport must be \"binary\" or \"json\"");
    int binary = strcmp(tr, "binary") == 0;
    if (existing >= 0) {
        /* An engine that came back re-registers the same surface. */
        esg_surf_obj_t *o = &c->sess->surf[existing];
        double old[4];
        esg_surface_domain(o->surf, old);
        if (o->kind != ESG_KIND_REMOTE || memcmp(old, dom, sizeof dom) != 0)
            return fault(c, ESG_RPC_EXISTS,
                         "surface '%s' exists (only a remote surface with the same domain "
                         "can be re-registered)", name);
        esg_remote_rebind(o->surf, c->addr, c->addr_len, binary);
        memcpy(o->route, c->addr, c->addr_len);
        o->route_len = c->addr_len;
        cJSON *nd = cJSON_Duplicate(obj, 1);
        if (nd) {
            cJSON_Delete(o->def);
            o->def = nd;
        }
        esg_log(ESG_LOG_INFO, "session %s: remote surface '%s' re-registered", c->sess->id,
                name);
        /* The same reply as a first definition, plus rebound. */
        cJSON *r = new_result(c);
        if (!r || !cJSON_AddStringToObject(r, "name", name) ||
            !cJSON_AddStringToObject(r, "kind", "remote") ||
            !cJSON_AddBoolToObject(r, "ready", 1) ||
            !cJSON_AddItemToObject(r, "domain", domain_json(o->surf)) ||
            !cJSON_AddBoolToObject(r, "rebound", 1))
            return oom(c);
        return 0;
    }
    esg_surface_t *s = esg_remote_new(name, c->sess->id, dom, c->addr, c->addr_len,
                                      binary, &e);
    if (!s)
        return fault(c, ESG_RPC_INVALID_PARAMS, "params.surface: %s", e.msg);
    esg_surf_obj_t o = {.kind = ESG_KIND_REMOTE, .surf = s, .def = cJSON_Duplicate(obj, 1)};
    snprintf(o.name, sizeof o.name, "%s", name);
    memcpy(o.route, c->addr, c->addr_len);
    o.route_len = c->addr_len;
    if (!o.def || esg_session_add_surface(c->sess, &o)) {
        esg_surface_destroy(&s);
        cJSON_Delete(o.def);
        return oom(c);
    }
    return 0;
}

static int define_lattice(call_t *c, const cJSON *obj, const char *name)
{
    static const char *const keys[] = {"name", "kind", "u", "v", NULL};
    esg_error_t e = {0};
    if (esg_json_check_keys(obj, "params.surface", keys, &e))
        return fault(c, ESG_RPC_INVALID_PARAMS, "%s", e.msg);
    double *u = NULL, *v = NULL;
    size_t cu = 0, cv = 0, nu = 0, nv = 0;
    size_t lim = c->srv->opt.max_lattice_nodes;
    int rc = esg_msg_get_array(c->msg, cJSON_GetObjectItemCaseSensitive(obj, "u"),
                               "params.surface.u", 1, lim, &u, &cu, &nu, &c->fault);
    if (!rc)
        rc = esg_msg_get_array(c->msg, cJSON_GetObjectItemCaseSensitive(obj, "v"),
                               "params.surface.v", 1, lim, &v, &cv, &nv, &c->fault);
    if (!rc && (nu < 2 || nv < 2))
        rc = fault(c, ESG_RPC_INVALID_PARAMS, "params.surface: a lattice needs u and v of "
                                              "at least 2 values each");
    if (!rc && nu * nv > lim)
        rc = fault(c, ESG_RPC_LIMIT, "lattice %zu x %zu exceeds %zu nodes (--max-lattice-nodes)",
                   nu, nv, lim);
    esg_lattice_t *lat = NULL;
    if (!rc && !(lat = esg_lattice_new(nu, nv, u, v, &e)))
        rc = fault(c, e.status == ESG_ENOMEM ? ESG_RPC_LIMIT : ESG_RPC_INVALID_PARAMS,
                   "params.surface: %s", e.msg);
    const char *sdir = c->srv->opt.state_dir;
    if (!rc && sdir && esg_state_save_lattice(sdir, c->sess, name, nu, nv, u, v, &e) != ESG_OK)
        rc = core_fault(&c->fault, ESG_RPC_IO, &e, e.status);
    free(u);
    free(v);
    if (rc) {
        esg_lattice_destroy(&lat);
        return rc;
    }
    esg_surf_obj_t o = {.kind = ESG_KIND_LATTICE, .lat = lat, .nu = nu, .nv = nv};
    snprintf(o.name, sizeof o.name, "%s", name);
    o.def = cJSON_CreateObject();
    if (!o.def || !cJSON_AddStringToObject(o.def, "name", name) ||
        !cJSON_AddStringToObject(o.def, "kind", "lattice") ||
        esg_session_add_surface(c->sess, &o)) {
        esg_lattice_destroy(&lat);
        cJSON_Delete(o.def);
        return oom(c);
    }
    return 0;
}

/* curve.define {curve: {name, kind: builtin | lattice, ...}} (PROTOCOL.md,
   "Curve objects"): the session's curves, for patches' curve sides. */
static int h_curve_define(call_t *c)
{
    const cJSON *obj = get_object(c, "curve");
    if (!obj)
        return c->fault.code;
    const cJSON *nm = cJSON_GetObjectItemCaseSensitive(obj, "name");
    const long existing = cJSON_IsString(nm) ? esg_session_find_curve(c->sess, nm->valuestring) : -1;
    esg_curve_obj_t o = {0};
    esg_error_t e = {0};
    int binary = 1;
    if (esg_remote_curve_from_json(obj, "params.curve", c->sess->id, c->addr, c->addr_len,
                                   &o.remote, &binary, &o.curve, &e) != ESG_OK)
        return fault(c, e.status == ESG_ENOMEM ? ESG_RPC_INTERNAL_ERROR : ESG_RPC_INVALID_PARAMS,
                     "%s", e.msg);
    if (existing >= 0) {
        /* an engine that came back defines its remote curve again */
        esg_curve_obj_t *x = &c->sess->curve[existing];
        double a[2], b[2];
        esg_curve_domain(x->curve, a);
        esg_curve_domain(o.curve, b);
        const int rebind = x->remote && o.remote && a[0] == b[0] && a[1] == b[1];
        esg_curve_destroy(&o.curve);
        if (!rebind)
            return fault(c, ESG_RPC_EXISTS,
                         "curve '%s' already exists (only a remote curve with the same domain "
                         "can be defined again, by its engine)",
                         nm->valuestring);
        esg_remote_curve_rebind(x->curve, c->addr, c->addr_len, binary);
        cJSON *r = new_result(c);
        cJSON *d = esg_json_array(a, 2);
        if (!r || !d || !cJSON_AddStringToObject(r, "name", x->name) ||
            !cJSON_AddItemToObject(r, "domain", d) || !cJSON_AddBoolToObject(r, "rebound", 1)) {
            cJSON_Delete(d);
            return oom(c);
        }
        return 0;
    }
    snprintf(o.name, sizeof o.name, "%s", esg_curve_name(o.curve));
    if (!(o.def = cJSON_Duplicate(obj, 1)) || esg_session_add_curve(c->sess, &o)) {
        esg_curve_destroy(&o.curve);
        cJSON_Delete(o.def);
        return oom(c);
    }
    double dom[2];
    esg_curve_domain(o.curve, dom);
    cJSON *r = new_result(c);
    cJSON *d = esg_json_array(dom, 2);
    if (!r || !d || !cJSON_AddStringToObject(r, "name", o.name) ||
        !cJSON_AddItemToObject(r, "domain", d)) {
        cJSON_Delete(d);
        return oom(c);
    }
    return 0;
}

static int h_surface_define(call_t *c)
{
    const cJSON *obj = get_object(c, "surface");
    if (!obj)
        return c->fault.code;
    const char *name = def_name(c, obj, "params.surface.name");
    if (!name)
        return c->fault.code;
    const cJSON *kd = cJSON_GetObjectItemCaseSensitive(obj, "kind");
    const char *kind = cJSON_IsString(kd) ? kd->valuestring : NULL;
    if (!kind)
        return fault(c, ESG_RPC_INVALID_PARAMS,
                     "params.surface.kind must be \"builtin\", \"lattice\" or \"remote\"");
    long existing = esg_session_find_surface(c->sess, name);
    int rc;
    if (strcmp(kind, "remote") == 0) {
        rc = define_remote(c, obj, name, existing);
        if (rc || existing >= 0)
            return rc;
    } else {
        if (existing >= 0)
            return fault(c, ESG_RPC_EXISTS, "surface '%s' already exists", name);
        if (strcmp(kind, "lattice") == 0) {
            rc = define_lattice(c, obj, name);
        } else if (strcmp(kind, "builtin") == 0) {
            esg_surface_t *s = NULL;
            esg_error_t e = {0};
            if (esg_surface_from_json(obj, "params.surface", &s, &e) != ESG_OK)
                return fault(c, e.status == ESG_ENOMEM ? ESG_RPC_INTERNAL_ERROR
                                                       : ESG_RPC_INVALID_PARAMS,
                             "%s", e.msg);
            esg_surf_obj_t o = {.kind = ESG_KIND_BUILTIN, .surf = s,
                                .def = cJSON_Duplicate(obj, 1)};
            snprintf(o.name, sizeof o.name, "%s", name);
            rc = !o.def || esg_session_add_surface(c->sess, &o);
            if (rc) {
                esg_surface_destroy(&s);
                cJSON_Delete(o.def);
                return oom(c);
            }
        } else {
            return fault(c, ESG_RPC_INVALID_PARAMS,
                         "params.surface.kind must be \"builtin\", \"lattice\" or \"remote\"");
        }
        if (rc)
            return rc;
    }
    esg_surf_obj_t *o = &c->sess->surf[c->sess->nsurf - 1];
    cJSON *r = new_result(c);
    if (!r || !cJSON_AddStringToObject(r, "name", o->name) ||
        !cJSON_AddStringToObject(r, "kind", kind_name(o->kind)) ||
        !cJSON_AddBoolToObject(r, "ready", o->surf != NULL))
        return oom(c);
    if (o->surf)
        cJSON_AddItemToObject(r, "domain", domain_json(o->surf));
    return 0;
}

static esg_surf_obj_t *find_lattice(call_t *c, const char *name)
{
    long k = esg_session_find_surface(c->sess, name);
    if (k < 0) {
        fault(c, ESG_RPC_NOT_FOUND, "no surface '%s' in this session", name);
        return NULL;
    }
    esg_surf_obj_t *o = &c->sess->surf[k];
    if (o->kind != ESG_KIND_LATTICE || !o->lat) {
        fault(c, ESG_RPC_NOT_READY, "surface '%s' is not a lattice awaiting rows", name);
        return NULL;
    }
    return o;
}

static int h_surface_stream(call_t *c)
{
    const char *name = get_name(c, "name");
    if (!name)
        return c->fault.code;
    esg_surf_obj_t *o = find_lattice(c, name);
    if (!o)
        return c->fault.code;
    long j0;
    esg_error_t e = {0};
    if (esg_json_get_int(c->params, "j0", "params", 1, 0, (long)o->nv - 1, &j0, &e))
        return fault(c, ESG_RPC_INVALID_PARAMS, "%s", e.msg);
    double *rows = NULL;
    size_t cap = 0, n = 0;
    if (esg_msg_get_array(c->msg, cJSON_GetObjectItemCaseSensitive(c->params, "rows"),
                          "params.rows", ESG_LATTICE_STRIDE, o->nu * o->nv, &rows, &cap, &n,
                          &c->fault)) {
        free(rows);
        return c->fault.code;
    }
    int rc = 0;
    if (n == 0 || n % o->nu)
        rc = fault(c, ESG_RPC_INVALID_PARAMS,
                   "params.rows: %zu nodes is not a positive whole number of rows of %zu", n,
                   o->nu);
    else if ((size_t)j0 + n / o->nu > o->nv)
        rc = fault(c, ESG_RPC_INVALID_PARAMS, "params.rows: rows %ld..%zu exceed the %zu rows",
                   j0, (size_t)j0 + n / o->nu - 1, o->nv);
    else {
        /* The log first: rows count as received only once they are on disk
           (a refused record leaves nothing in the log), and a record the
           lattice refuses is cut off again. */
        const char *sdir = c->srv->opt.state_dir;
        long long before = -1;
        if (sdir && esg_state_append_rows(sdir, c->sess, name, (size_t)j0, n / o->nu, o->nu,
                                          rows, &before, &e) != ESG_OK)
            rc = core_fault(&c->fault, ESG_RPC_IO, &e, e.status);
        else if (esg_lattice_put_rows(o->lat, (size_t)j0, n / o->nu, rows, &e) != ESG_OK) {
            rc = fault(c, ESG_RPC_INVALID_PARAMS, "params.rows: %s", e.msg);
            if (sdir)
                esg_state_rows_cut(sdir, c->sess, name, before);
        }
    }
    free(rows);
    if (rc)
        return rc;
    cJSON *r = new_result(c);
    if (!r || !cJSON_AddStringToObject(r, "name", name) ||
        !cJSON_AddNumberToObject(r, "rows_received", (double)esg_lattice_rows_received(o->lat)) ||
        !cJSON_AddNumberToObject(r, "rows_total", (double)o->nv))
        return oom(c);
    return 0;
}

static int h_surface_commit(call_t *c)
{
    const char *name = get_name(c, "name");
    if (!name)
        return c->fault.code;
    esg_surf_obj_t *o = find_lattice(c, name);
    if (!o)
        return c->fault.code;
    esg_error_t e = {0};
    esg_surface_t *s = NULL;
    if (esg_lattice_commit(o->lat, name, &s, &e) != ESG_OK)
        return fault(c, e.status == ESG_ENOMEM ? ESG_RPC_INTERNAL_ERROR : ESG_RPC_NOT_READY,
                     "%s", e.msg);
    o->surf = s;
    esg_lattice_destroy(&o->lat);
    cJSON *r = new_result(c);
    if (!r || !cJSON_AddStringToObject(r, "name", name) ||
        !cJSON_AddItemToObject(r, "domain", domain_json(s)))
        return oom(c);
    return 0;
}

static int h_surface_delete(call_t *c)
{
    const char *name = get_name(c, "name");
    if (!name)
        return c->fault.code;
    long k = esg_session_find_surface(c->sess, name);
    if (k < 0)
        return fault(c, ESG_RPC_NOT_FOUND, "no surface '%s' in this session", name);
    const char *user = c->sess->surf[k].surf
                           ? esg_session_surface_user(c->sess, c->sess->surf[k].surf)
                           : NULL;
    if (user)
        return fault(c, ESG_RPC_IN_USE, "surface '%s' is used by patch '%s'", name, user);
    /* Its files go once session.json without it is durable (handle_msg). */
    c->unlink_kind = "lat";
    snprintf(c->unlink_name, sizeof c->unlink_name, "%s", name);
    esg_session_remove_surface(c->sess, (size_t)k);
    cJSON *r = new_result(c);
    if (!r || !cJSON_AddStringToObject(r, "deleted", name))
        return oom(c);
    return 0;
}

/* ---- patches ---- */

/* Decode a patch object, checking its surface and the node limits
   (`replacing` nodes are given back, for updates). */
static int decode_patch(call_t *c, const cJSON *obj, size_t replacing, esg_patch_t **out)
{
    const cJSON *sn = cJSON_GetObjectItemCaseSensitive(obj, "surface");
    if (cJSON_IsString(sn)) {
        long k = esg_session_find_surface(c->sess, sn->valuestring);
        if (k < 0)
            return fault(c, ESG_RPC_NOT_FOUND, "params.patch.surface: no surface '%s'",
                         sn->valuestring);
        if (!c->sess->surf[k].surf)
            return fault(c, ESG_RPC_NOT_READY,
                         "params.patch.surface: lattice '%s' is not committed yet",
                         sn->valuestring);
    }
    esg_error_t e = {0};
    esg_patch_t *p = NULL;
    if (esg_patch_from_json_curves(obj, "params.patch", lookup_surface, c->sess,
                                   esg_session_lookup_curve, c->sess, &p, &e) != ESG_OK)
        return fault(c, e.status == ESG_ENOMEM ? ESG_RPC_LIMIT : ESG_RPC_INVALID_PARAMS, "%s",
                     e.msg);
    size_t nodes = (size_t)p->I * (size_t)p->J;
    size_t total = esg_session_nodes(c->sess) - replacing + nodes;
    if (nodes > c->srv->opt.max_patch_nodes || total > c->srv->opt.max_session_nodes) {
        esg_patch_destroy(&p);
        return fault(c, ESG_RPC_LIMIT,
                     "patch of %zu nodes: limits are %zu per patch, %zu per session "
                     "(--max-patch-nodes, --max-session-nodes)",
                     nodes, c->srv->opt.max_patch_nodes, c->srv->opt.max_session_nodes);
    }
    *out = p;
    return 0;
}

static int patch_reply(call_t *c, const esg_patch_obj_t *o)
{
    cJSON *r = new_result(c);
    if (!r || !cJSON_AddStringToObject(r, "name", o->name) ||
        !cJSON_AddNumberToObject(r, "I", o->patch->I) ||
        !cJSON_AddNumberToObject(r, "J", o->patch->J) ||
        !cJSON_AddBoolToObject(r, "warm", o->warm))
        return oom(c);
    return 0;
}

static int h_patch_define(call_t *c)
{
    const cJSON *obj = get_object(c, "patch");
    if (!obj)
        return c->fault.code;
    const char *pname = def_name(c, obj, "params.patch.name");
    if (!pname)
        return c->fault.code;
    if (esg_session_find_patch(c->sess, pname) >= 0)
        return fault(c, ESG_RPC_EXISTS, "patch '%s' already exists", pname);
    esg_patch_obj_t o = {0};
    int rc = decode_patch(c, obj, 0, &o.patch);
    if (rc)
        return rc;
    snprintf(o.name, sizeof o.name, "%s", pname);
    o.def = cJSON_Duplicate(obj, 1);
    if (!o.def || esg_session_add_patch(c->sess, &o)) {
        esg_patch_destroy(&o.patch);
        cJSON_Delete(o.def);
        return oom(c);
    }
    return patch_reply(c, &c->sess->patch[c->sess->npatch - 1]);
}

static int same_edges(const esg_patch_t *a, const esg_patch_t *b)
{
    if (a->surf != b->surf)
        return 0;
    for (int s = 0; s < 4; s++)
        if (a->edge[s].kind != b->edge[s].kind || a->edge[s].value != b->edge[s].value ||
            a->edge[s].orthogonal != b->edge[s].orthogonal || a->edge[s].other != b->edge[s].other)
            return 0;
    return 1;
}

static int h_patch_update(call_t *c)
{
    const char *name = get_name(c, "name");
    if (!name)
        return c->fault.code;
    const cJSON *upd = get_object(c, "patch");
    if (!upd)
        return c->fault.code;
    long k = esg_session_find_patch(c->sess, name);
    if (k < 0)
        return fault(c, ESG_RPC_NOT_FOUND, "no patch '%s' in this session", name);
    esg_patch_obj_t *o = &c->sess->patch[k];
    const cJSON *nm = cJSON_GetObjectItemCaseSensitive(upd, "name");
    if (nm && (!cJSON_IsString(nm) || strcmp(nm->valuestring, name)))
        return fault(c, ESG_RPC_INVALID_PARAMS, "params.patch.name cannot rename a patch");
    /* Merge: each top-level member of the update replaces the definition's. */
    cJSON *def = cJSON_Duplicate(o->def, 1);
    if (!def)
        return oom(c);
    for (const cJSON *m = upd->child; m; m = m->next) {
        cJSON *dup = cJSON_Duplicate(m, 1);
        if (!dup) {
            cJSON_Delete(def);
            return oom(c);
        }
        if (cJSON_GetObjectItemCaseSensitive(def, m->string))
            cJSON_ReplaceItemInObjectCaseSensitive(def, m->string, dup);
        else
            cJSON_AddItemToObject(def, m->string, dup);
    }
    esg_patch_t *p = NULL;
    size_t old_nodes = (size_t)o->patch->I * (size_t)o->patch->J;
    int rc = decode_patch(c, def, old_nodes, &p);
    if (rc) {
        cJSON_Delete(def);
        return rc;
    }
    int warm = 0;
    int cuts = 0;   /* intersection sides: their nodes carry the other surface's (u,v) too */
    int curves = 0; /* curve sides: their nodes carry curve parameters (no warm start yet) */
    for (int e = 0; e < 4; e++) {
        cuts |= p->edge[e].kind == ESG_EDGE_INTERSECT;
        curves |= p->edge[e].kind == ESG_EDGE_CURVE;
    }
    if (o->warm && !curves && same_edges(p, o->patch)) {
        if (p->I == o->patch->I && p->J == o->patch->J) {
            memcpy(p->uv, o->patch->uv, 2 * old_nodes * sizeof *p->uv);
            warm = 1;
            for (int e = 0; e < 4 && warm; e++) {
                if (!o->patch->uv2[e])
                    continue;
                size_t m = (size_t)esg_patch_side_nodes(p, e);
                p->uv2[e] = malloc(2 * m * sizeof *p->uv2[e]);
                p->d2[e] = calloc(18 * m, sizeof *p->d2[e]);
                warm = p->uv2[e] && p->d2[e];
                if (warm)
                    memcpy(p->uv2[e], o->patch->uv2[e], 2 * m * sizeof *p->uv2[e]);
            }
        } else if (cuts) {
            esg_log(ESG_LOG_INFO, "patch '%s': no warm start: new dims on intersection edges",
                    name);
        } else {
            esg_error_t e = {0};
            warm = esg_patch_resample_uv(p, o->patch, &e) == ESG_OK;
            if (!warm)
                esg_log(ESG_LOG_INFO, "patch '%s': no warm start: %s", name, e.msg);
        }
    }
    /* The last converged grid stays fetchable until the updated patch is
       solved, as long as it lies on the same surface and edges. */
    esg_patch_t *old = o->patch;
    if (same_edges(p, old)) {
        if (o->solved && o->warm) {
            esg_patch_destroy(&o->prev);
            o->prev = old;
            old = NULL;
        }
    } else {
        esg_patch_destroy(&o->prev);
    }
    esg_patch_destroy(&old);
    cJSON_Delete(o->def);
    o->patch = p;
    o->def = def;
    o->warm = warm;
    o->solved = 0;
    /* Shared edges whose node counts no longer match are dropped. */
    return patch_reply(c, o);
}

static int h_patch_delete(call_t *c)
{
    const char *name = get_name(c, "name");
    if (!name)
        return c->fault.code;
    long k = esg_session_find_patch(c->sess, name);
    if (k < 0)
        return fault(c, ESG_RPC_NOT_FOUND, "no patch '%s' in this session", name);
    c->unlink_kind = "grid";   /* once session.json without it is durable */
    snprintf(c->unlink_name, sizeof c->unlink_name, "%s", name);
    esg_session_remove_patch(c->sess, (size_t)k);
    cJSON *r = new_result(c);
    if (!r || !cJSON_AddStringToObject(r, "deleted", name))
        return oom(c);
    return 0;
}

/* ---- shared edges ---- */

static int side_index(const char *s)
{
    for (int k = 0; k < 4; k++)
        if (strcmp(s, esg_edge_side_name(k)) == 0)
            return k;
    return -1;
}

static int edge_nodes(const esg_patch_t *p, int side)
{
    return side == ESG_IMIN || side == ESG_IMAX ? p->J : p->I;
}

static int get_edge_end(call_t *c, const char *key, char *name, int *side, const esg_patch_t **p)
{
    const cJSON *x = get_object(c, key);
    if (!x)
        return c->fault.code;
    static const char *const keys[] = {"patch", "edge", NULL};
    esg_error_t e = {0};
    const char *pn = NULL, *sd = NULL;
    char path[32], field[48];
    snprintf(path, sizeof path, "params.%s", key);
    snprintf(field, sizeof field, "%s.patch", path);
    if (esg_json_check_keys(x, path, keys, &e) ||
        esg_json_get_string(x, "patch", path, 1, 4 * ESG_NAME_MAX, &pn, &e) ||
        esg_name_check(pn, field, &e) || esg_json_get_string(x, "edge", path, 1, 8, &sd, &e))
        return fault(c, ESG_RPC_INVALID_PARAMS, "%s", e.msg);
    long k = esg_session_find_patch(c->sess, pn);
    if (k < 0)
        return fault(c, ESG_RPC_NOT_FOUND, "%s.patch: no patch '%s'", path, pn);
    if ((*side = side_index(sd)) < 0)
        return fault(c, ESG_RPC_INVALID_PARAMS,
                     "%s.edge must be \"imin\", \"imax\", \"jmin\" or \"jmax\"", path);
    snprintf(name, ESG_NAME_MAX + 1, "%s", pn);
    *p = c->sess->patch[k].patch;
    return 0;
}

static int h_edge_share(call_t *c)
{
    esg_edge_obj_t o = {0};
    const esg_patch_t *pa, *pb;
    int rc = get_edge_end(c, "a", o.a, &o.sa, &pa);
    if (!rc)
        rc = get_edge_end(c, "b", o.b, &o.sb, &pb);
    if (rc)
        return rc;
    if (strcmp(o.a, o.b) == 0 && o.sa == o.sb)
        return fault(c, ESG_RPC_INVALID_PARAMS, "an edge cannot be shared with itself");
    if (edge_nodes(pa, o.sa) != edge_nodes(pb, o.sb))
        return fault(c, ESG_RPC_INVALID_PARAMS, "edge %s.%s has %d nodes, %s.%s has %d", o.a,
                     esg_edge_side_name(o.sa), edge_nodes(pa, o.sa), o.b,
                     esg_edge_side_name(o.sb), edge_nodes(pb, o.sb));
    if (get_bool(c, "reversed", 0, &o.reversed))
        return c->fault.code;
    o.wa = o.wb = 0.5;
    const cJSON *w = cJSON_GetObjectItemCaseSensitive(c->params, "weights");
    esg_error_t e = {0};
    if (w) {
        double ww[2];
        if (esg_json_get_doubles(w, "params.weights", ww, 2, &e))
            return fault(c, ESG_RPC_INVALID_PARAMS, "%s", e.msg);
        if (ww[0] < 0 || ww[1] < 0 || fabs(ww[0] + ww[1] - 1.0) > 1e-12)
            return fault(c, ESG_RPC_INVALID_PARAMS,
                         "params.weights must be two non-negative numbers summing to 1");
        o.wa = ww[0];
        o.wb = ww[1];
    }
    const char *kind = "fixed";
    if (esg_json_get_string(c->params, "kind", "params", 0, 16, &kind, &e))
        return fault(c, ESG_RPC_INVALID_PARAMS, "%s", e.msg);
    if (strcmp(kind, "fixed") == 0)
        o.kind = ESG_SHARE_FIXED;
    else if (strcmp(kind, "floating") == 0)
        o.kind = ESG_SHARE_FLOATING;
    else
        return fault(c, ESG_RPC_INVALID_PARAMS, "params.kind must be \"fixed\" or \"floating\"");
    if (esg_session_add_edge(c->sess, &o))
        return oom(c);
    cJSON *r = new_result(c);
    if (!r || !cJSON_AddNumberToObject(r, "edge", (double)(c->sess->nedge - 1)) ||
        !cJSON_AddNumberToObject(r, "nodes", edge_nodes(pa, o.sa)))
        return oom(c);
    return 0;
}

/* ---- solve / cancel ---- */

static int h_solve(call_t *c)
{
    esg_server_t *srv = c->srv;
    esg_session_t *s = c->sess;
    if (srv->stopping)
        return fault(c, ESG_RPC_SHUTDOWN, "the daemon is shutting down");
    esg_job_t *job = calloc(1, sizeof *job);
    if (!job)
        return oom(c);
    int rc = 0;
    esg_error_t e = {0};
    esg_solve_opts_default(&job->opt);
    const cJSON *so = cJSON_GetObjectItemCaseSensitive(c->params, "solver");
    if (so && esg_solve_opts_from_json(so, "params.solver", &job->opt, &e) != ESG_OK) {
        rc = fault(c, ESG_RPC_INVALID_PARAMS, "%s", e.msg);
        goto fail;
    }
    if ((rc = get_bool(c, "progress", 1, &job->progress)) ||
        (rc = get_bool(c, "keep_iterate", 0, &job->keep_iterate)))
        goto fail;
    const cJSON *names = cJSON_GetObjectItemCaseSensitive(c->params, "patches");
    size_t np = names ? (size_t)cJSON_GetArraySize(names) : s->npatch;
    if (names && !cJSON_IsArray(names)) {
        rc = fault(c, ESG_RPC_INVALID_PARAMS, "params.patches must be an array of names");
        goto fail;
    }
    if (np == 0) {
        rc = fault(c, ESG_RPC_INVALID_PARAMS, "nothing to solve: the session has no patches");
        goto fail;
    }
    job->patches = calloc(np, sizeof *job->patches);
    job->tfi = calloc(np, sizeof *job->tfi);
    job->backup = calloc(np, sizeof *job->backup);
    job->was = calloc(np, sizeof *job->was);
    size_t *idx = calloc(np, sizeof *idx);
    if (!job->patches || !job->tfi || !job->backup || !job->was || !idx) {
        free(idx);
        rc = oom(c);
        goto fail;
    }
    for (size_t k = 0; k < np; k++) {
        long pk = (long)k;
        if (names) {
            const cJSON *nm = cJSON_GetArrayItem(names, (int)k);
            if (!cJSON_IsString(nm)) {
                rc = fault(c, ESG_RPC_INVALID_PARAMS, "params.patches[%zu] must be a name", k);
                break;
            }
            char field[48];
            snprintf(field, sizeof field, "params.patches[%zu]", k);
            if ((rc = check_name(c, nm->valuestring, field)))
                break;
            pk = esg_session_find_patch(s, nm->valuestring);
            if (pk < 0) {
                rc = fault(c, ESG_RPC_NOT_FOUND, "params.patches[%zu]: no patch '%s'", k,
                           nm->valuestring);
                break;
            }
            for (size_t q = 0; q < k && !rc; q++)
                if (idx[q] == (size_t)pk)
                    rc = fault(c, ESG_RPC_INVALID_PARAMS, "params.patches: '%s' is listed twice",
                               nm->valuestring);
            if (rc)
                break;
        }
        idx[k] = (size_t)pk;
        job->patches[k] = s->patch[pk].patch;
        job->tfi[k] = !s->patch[pk].warm;
        job->any_auto |= job->patches[k]->autoctl.enabled;
        /* What a failed or cancelled solve puts back: a grid to fetch or to
           start from. */
        job->was[k] = s->patch[pk].solved | s->patch[pk].warm << 1;
        if (job->was[k] && !(job->backup[k] = esg_patch_clone(job->patches[k]))) {
            rc = oom(c);
            break;
        }
    }
    job->np = np;
    if (!rc) {
        /* Shared edges among the listed patches, by index in the job. */
        job->shared = calloc(s->nedge ? s->nedge : 1, sizeof *job->shared);
        if (!job->shared)
            rc = oom(c);
        for (size_t ei = 0; !rc && ei < s->nedge; ei++) {
            const esg_edge_obj_t *eo = &s->edge[ei];
            int pa = -1, pb = -1;
            for (size_t k = 0; k < np; k++) {
                if (strcmp(s->patch[idx[k]].name, eo->a) == 0)
                    pa = (int)k;
                if (strcmp(s->patch[idx[k]].name, eo->b) == 0)
                    pb = (int)k;
            }
            if (pa < 0 || pb < 0)
                continue;
            if (edge_nodes(job->patches[pa], eo->sa) != edge_nodes(job->patches[pb], eo->sb)) {
                rc = fault(c, ESG_RPC_INVALID_PARAMS,
                           "shared edge %s.%s / %s.%s: the node counts differ after an update",
                           eo->a, esg_edge_side_name(eo->sa), eo->b, esg_edge_side_name(eo->sb));
                break;
            }
            job->shared[job->nshared++] = (esg_shared_t){pa, eo->sa, pb, eo->sb, eo->reversed,
                                                         eo->wa, eo->wb, eo->kind};
        }
    }
    free(idx);
    if (rc)
        goto fail;
    snprintf(job->id, sizeof job->id, "j%lu", ++srv->job_serial);
    job->sess = s;
    memcpy(job->route, c->addr, c->addr_len);
    job->route_len = c->addr_len;
    job->req_id = c->msg->id ? cJSON_Duplicate(c->msg->id, 1) : NULL;
    job->eval_timeout = srv->opt.eval_timeout;
    atomic_init(&job->cancel, 0);
    if (c->msg->id && !job->req_id) {
        rc = oom(c);
        goto fail;
    }
    if (esg_pool_submit(srv->pool, job)) {
        rc = fault(c, ESG_RPC_LIMIT, "%zu solves are waiting (--max-queue)", srv->opt.max_queue);
        goto fail;
    }
    s->job = job;
    srv->n.solves++;
    esg_log(ESG_LOG_DEBUG, "session %s: %s queued (%zu patches)", s->id, job->id, np);
    return DEFERRED;
fail:
    esg_job_free(job);
    return rc;
}

/* The solve reply: the job, the result's members (esg_report.h), its
   timing with the wait in the queue and the job's wall time, the engine
   calls, warm, and each block's quality. NULL on OOM. */
static cJSON *solve_result_json(const esg_job_t *job, const esg_solve_result_t *res)
{
    int warm = 0;
    for (size_t k = 0; k < job->np; k++)
        warm |= !job->tfi[k];
    cJSON *r = cJSON_CreateObject(), *tm = NULL, *blocks = NULL;
    int ok = r && cJSON_AddStringToObject(r, "job", job->id) &&
             esg_result_to_json(r, res, NULL) == ESG_OK &&
             (tm = cJSON_GetObjectItemCaseSensitive(r, "timing")) &&
             esg_json_add_number(tm, "queued", job->t_start - job->t_submit) &&
             esg_json_add_number(tm, "job", job->t_end - job->t_start) &&
             cJSON_AddNumberToObject(r, "engine_calls", (double)job->evals) &&
             cJSON_AddBoolToObject(r, "warm", warm) &&
             (blocks = cJSON_AddArrayToObject(r, "blocks"));
    for (size_t k = 0; ok && k < job->np; k++) {
        const esg_patch_t *p = job->patches[k];
        cJSON *b = cJSON_CreateObject(), *q = NULL;
        ok = b && cJSON_AddItemToArray(blocks, b);
        if (!ok) {
            cJSON_Delete(b);
            break;
        }
        ok = cJSON_AddStringToObject(b, "name", p->name) &&
             cJSON_AddNumberToObject(b, "I", p->I) && cJSON_AddNumberToObject(b, "J", p->J) &&
             (q = esg_quality_json(p)) && cJSON_AddItemToObject(b, "quality", q);
        if (!ok && q && !cJSON_GetObjectItemCaseSensitive(b, "quality"))
            cJSON_Delete(q);
    }
    if (!ok) {
        cJSON_Delete(r);
        return NULL;
    }
    return r;
}

/* Reply to a finished (or cancelled-while-queued) job, update the session,
   free the job. */
static void finish_job(esg_server_t *srv, esg_job_t *job)
{
    esg_session_t *s = job->sess;
    s->job = NULL;
    s->t_used = esg_rpc_now();
    s->solves++;
    int ok = job->status == ESG_OK && job->has_res && job->res.converged;
    int had_res = job->has_res;
    int failed = job->status != ESG_OK && job->status != ESG_ENOCONV;
    int keep = job->keep_iterate && job->status == ESG_ECANCEL && had_res;
    for (size_t k = 0; k < job->np; k++) {
        long pk = esg_session_find_patch(s, job->patches[k]->name);
        if (pk < 0)
            continue;
        esg_patch_obj_t *o = &s->patch[pk];
        if (failed && keep) {
            /* The client asked to start the next solve from the cancelled
               iterate; a converged grid it replaces stays fetchable. */
            if (job->backup[k] && (job->was[k] & 3) == 3) {
                esg_patch_destroy(&o->prev);
                o->prev = job->backup[k];
                job->backup[k] = NULL;
            }
            o->solved = 0;
            o->warm = 1;
        } else if (failed) {
            /* A cancelled or failed solve leaves the grid as it was. */
            if (job->backup[k]) {
                esg_patch_destroy(&o->patch);
                o->patch = job->backup[k];
                job->backup[k] = NULL;
                job->patches[k] = o->patch;
            }
            o->solved = job->was[k] & 1;
            o->warm = job->was[k] >> 1 & 1;
        } else {
            /* An unconverged grid can still be fetched (as esgd run writes
               it); a converged one is the warm start of the next solve. */
            o->solved = job->has_res;
            o->warm = ok;
            if (ok)
                esg_patch_destroy(&o->prev);
        }
    }
    if (ok) {
        srv->n.solves_ok++;
        esg_log(ESG_LOG_INFO, "session %s: %s converged in %d iterations, %.3f s", s->id, job->id,
                job->res.iterations, job->t_end - job->t_start);
    } else {
        srv->n.solves_failed++;
        esg_log(ESG_LOG_INFO, "session %s: %s failed: %s: %s", s->id, job->id,
                status_tag(job->status), job->err.msg);
    }
    if (job->has_res) {
        if (s->has_last)
            esg_solve_result_free(&s->last);
        s->last = job->res;
        s->has_last = 1;
        job->has_res = 0;
    }
    /* Durable before acknowledged: the finished grids, then the session. */
    esg_error_t se = {0};
    esg_status sst = ESG_OK;
    if (srv->opt.state_dir) {
        for (size_t k = 0; sst == ESG_OK && k < job->np; k++) {
            long pk = esg_session_find_patch(s, job->patches[k]->name);
            if (pk >= 0 && s->patch[pk].solved)
                sst = esg_state_save_grid(srv->opt.state_dir, s, &s->patch[pk], &se);
        }
        if (sst == ESG_OK)
            sst = esg_state_save_session(srv->opt.state_dir, s, &se);
        if (sst == ESG_OK)
            srv->n.state_writes++;
        else {
            srv->n.state_errors++;
            esg_log(ESG_LOG_ERROR, "session %s: %s", s->id, se.msg);
        }
    }
    if (job->orphaned) {
        /* Nobody to answer: the requesting connection has gone. */
    } else if (job->req_id && sst != ESG_OK) {
        esg_rpc_fault_t f = {0};
        core_fault(&f, ESG_RPC_IO, &se, sst);
        send_error_to(srv, job->route, job->route_len, job->req_id, &f);
    } else if (job->req_id) {
        esg_out_reset(srv->out);
        if (job->status == ESG_OK && had_res) {
            cJSON *r = solve_result_json(job, &s->last);
            if (r && esg_out_result(srv->out, job->req_id, r) == 0) {
                srv->n.replies++;
                send_to(srv, job->route, job->route_len);
            }
        } else {
            esg_rpc_fault_t f = {0};
            int code = job->timed_out && job->status == ESG_ECANCEL ? ESG_RPC_TIMEOUT
                       : job->status == ESG_ECANCEL                 ? ESG_RPC_CANCELLED
                       : job->engine_failed || job->status == ESG_EEVAL ? ESG_RPC_ENGINE
                                                                        : ESG_RPC_SOLVE_FAILED;
            if (code == ESG_RPC_TIMEOUT)
                esg_error_set(&job->err, ESG_ECANCEL,
                              "%s ran past --solve-timeout (%g s) and was cancelled", job->id,
                              srv->opt.solve_timeout);
            core_fault(&f, code, &job->err, job->status);
            send_error_to(srv, job->route, job->route_len, job->req_id, &f);
        }
    }
    esg_job_free(job);
}

static int h_cancel(call_t *c)
{
    esg_session_t *s = c->sess;
    const char *jid = esg_rpc_get_string(c->params, "job", 0, 23, &c->fault);
    if (c->fault.code)
        return c->fault.code;
    esg_job_t *job = s->job;
    int hit = job && (!jid || strcmp(jid, job->id) == 0);
    cJSON *r = new_result(c);
    if (!r)
        return oom(c);
    cJSON_AddBoolToObject(r, "cancelled", hit);
    if (job)
        cJSON_AddStringToObject(r, "job", job->id);
    if (!hit)
        return 0;
    c->srv->n.cancels++;
    if (esg_pool_unqueue(c->srv->pool, job)) {
        job->status = ESG_ECANCEL;
        esg_error_set(&job->err, ESG_ECANCEL, "cancelled before it started");
        job->t_start = job->t_end = esg_rpc_now();
        /* The reply to cancel goes out after the solve's error reply. */
        cJSON *keep = c->result;
        c->result = NULL;
        finish_job(c->srv, job);
        c->result = keep;
    } else {
        atomic_store(&job->cancel, 1);
    }
    return 0;
}

/* ---- grids ---- */

/* The session's shared edges between the patches ps[0..np), by index in
   ps; caller frees; NULL on OOM. */
static esg_shared_t *session_shared(const esg_session_t *s, esg_patch_t *const *ps, size_t np,
                                    size_t *n)
{
    esg_shared_t *sh = calloc(s->nedge ? s->nedge : 1, sizeof *sh);
    *n = 0;
    for (size_t ei = 0; sh && ei < s->nedge; ei++) {
        const esg_edge_obj_t *eo = &s->edge[ei];
        int pa = -1, pb = -1;
        for (size_t k = 0; k < np; k++) {
            if (strcmp(ps[k]->name, eo->a) == 0)
                pa = (int)k;
            if (strcmp(ps[k]->name, eo->b) == 0)
                pb = (int)k;
        }
        if (pa >= 0 && pb >= 0)
            sh[(*n)++] = (esg_shared_t){pa, eo->sa, pb, eo->sb, eo->reversed,
                                        eo->wa, eo->wb, eo->kind};
    }
    return sh;
}

static int want_field(const cJSON *fields, const char *name)
{
    if (!fields)
        return 1;
    for (const cJSON *x = fields->child; x; x = x->next)
        if (cJSON_IsString(x) && strcmp(x->valuestring, name) == 0)
            return 1;
    return 0;
}

static int h_grid_get(call_t *c)
{
    esg_session_t *s = c->sess;
    const char *format = esg_rpc_get_string(c->params, "format", 0, 16, &c->fault);
    if (c->fault.code)
        return c->fault.code;
    if (format && strcmp(format, "report") == 0) {
        if (!s->has_last)
            return fault(c, ESG_RPC_NOT_READY, "no solve has finished in this session");
        esg_patch_t **ps = calloc(s->npatch ? s->npatch : 1, sizeof *ps);
        if (!ps)
            return oom(c);
        size_t np = 0;
        for (size_t k = 0; k < s->npatch; k++)
            if (s->patch[k].solved)
                ps[np++] = s->patch[k].patch;
        const char *cname = get_name_opt(c, "case", 0);
        if (c->fault.code) {
            free(ps);
            return c->fault.code;
        }
        size_t nsh = 0;
        esg_shared_t *sh = session_shared(s, ps, np, &nsh);
        c->result = sh ? esg_report_json(cname ? cname : s->id, ps, np, sh, nsh, &s->last) : NULL;
        free(sh);
        free(ps);
        return c->result ? 0 : oom(c);
    }
    if (format && strcmp(format, "arrays") != 0)
        return fault(c, ESG_RPC_INVALID_PARAMS, "params.format must be \"arrays\" or \"report\"");
    const char *name = get_name(c, "patch");
    if (!name)
        return c->fault.code;
    long k = esg_session_find_patch(s, name);
    if (k < 0)
        return fault(c, ESG_RPC_NOT_FOUND, "no patch '%s' in this session", name);
    const esg_patch_obj_t *o = &s->patch[k];
    if (!o->solved && !o->prev)
        return fault(c, ESG_RPC_NOT_READY, "patch '%s' has no solved grid", name);
    const cJSON *fields = cJSON_GetObjectItemCaseSensitive(c->params, "fields");
    static const char *const known[] = {"xyz", "uv", "f", "g", "quality", NULL};
    if (fields) {
        if (!cJSON_IsArray(fields))
            return fault(c, ESG_RPC_INVALID_PARAMS, "params.fields must be an array of names");
        for (const cJSON *x = fields->child; x; x = x->next) {
            int ok = 0;
            for (size_t q = 0; known[q] && cJSON_IsString(x); q++)
                ok |= strcmp(x->valuestring, known[q]) == 0;
            if (!ok)
                return fault(c, ESG_RPC_INVALID_PARAMS,
                             "params.fields: each must be one of xyz, uv, f, g, quality");
        }
    }
    int binary;
    if (get_bool(c, "binary", 1, &binary))
        return c->fault.code;
    /* Until an updated patch is solved, its last converged grid. */
    const esg_patch_t *p = o->solved ? o->patch : o->prev;
    size_t n = (size_t)p->I * (size_t)p->J;
    cJSON *r = new_result(c);
    if (!r)
        return oom(c);
    cJSON_AddStringToObject(r, "name", name);
    cJSON_AddBoolToObject(r, "current", o->solved);
    cJSON_AddNumberToObject(r, "I", p->I);
    cJSON_AddNumberToObject(r, "J", p->J);
    struct {
        const char *key;
        const double *v;
        size_t cols;
    } arr[] = {{"xyz", p->xyz, 3}, {"uv", p->uv, 2}, {"f", p->f, 1}, {"g", p->g, 1}};
    for (size_t q = 0; q < 4; q++) {
        if (!want_field(fields, arr[q].key))
            continue;
        cJSON *a = esg_out_array(c->out, arr[q].v, n, arr[q].cols, binary);
        if (!a || !cJSON_AddItemToObject(r, arr[q].key, a)) {
            cJSON_Delete(a);
            return oom(c);
        }
    }
    if (want_field(fields, "quality")) {
        cJSON *q = esg_quality_json(p);
        if (!q || !cJSON_AddItemToObject(r, "quality", q)) {
            cJSON_Delete(q);
            return oom(c);
        }
    }
    return 0;
}

/* An export path: relative, no "..", no empty or dot-led components, only
   [A-Za-z0-9_.-]; its directory opened under --export-dir without following
   any symlink (esg_export.h). *dirfd (closed by the caller) and *base. */
static int export_path(call_t *c, const char *rel, int *dirfd, const char **base)
{
    if (c->srv->export_fd < 0)
        return fault(c, ESG_RPC_PATH, "export is off: the daemon was started without --export-dir");
    if (rel[0] == '/' || strlen(rel) > 200)
        return fault(c, ESG_RPC_PATH, "params.path must be a short relative path");
    const char *p = rel;
    while (*p) {
        const char *e = strchr(p, '/');
        size_t len = e ? (size_t)(e - p) : strlen(p);
        if (len == 0 || p[0] == '.')
            return fault(c, ESG_RPC_PATH,
                         "params.path: empty, \".\", \"..\" or dot-led components are refused");
        for (size_t k = 0; k < len; k++) {
            char ch = p[k];
            if (!((ch >= 'a' && ch <= 'z') || (ch >= 'A' && ch <= 'Z') ||
                  (ch >= '0' && ch <= '9') || ch == '_' || ch == '-' || ch == '.'))
                return fault(c, ESG_RPC_PATH, "params.path: only [A-Za-z0-9_.-] and '/' allowed");
        }
        p += len;
        if (*p == '/')
            p++;
    }
    if (p > rel && p[-1] == '/')
        return fault(c, ESG_RPC_PATH, "params.path must name a file, not a directory");
    esg_error_t e = {0};
    if ((*dirfd = esg_export_dir(c->srv->export_fd, rel, base, &e)) < 0)
        return fault(c, ESG_RPC_PATH, "%s", e.msg);
    return 0;
}

static int h_export(call_t *c)
{
    esg_session_t *s = c->sess;
    const char *format = esg_rpc_get_string(c->params, "format", 1, 16, &c->fault);
    const char *rel = format ? esg_rpc_get_string(c->params, "path", 1, 255, &c->fault) : NULL;
    if (!format || !rel)
        return c->fault.code;
    int fmt = strcmp(format, "plot3d") == 0         ? 0
              : strcmp(format, "plot3d-ascii") == 0 ? 1
              : strcmp(format, "vtk") == 0          ? 2
              : strcmp(format, "cgns") == 0         ? 3
              : strcmp(format, "png") == 0          ? 4
              : strcmp(format, "svg") == 0          ? 5
              : strcmp(format, "vtk-ascii") == 0    ? 6
              : strcmp(format, "vtk-zlib") == 0     ? 7
                                                    : -1;
    if (fmt < 0)
        return fault(c, ESG_RPC_INVALID_PARAMS,
                     "params.format must be \"plot3d\", \"plot3d-ascii\", \"vtk\", "
                     "\"vtk-ascii\", \"vtk-zlib\", \"cgns\", \"png\" or \"svg\"");
    const int picture = fmt == 4 || fmt == 5;
    /* pictures: the view and the shading (the defaults of `esg plot`) */
    esg_plot_opts_t po;
    esg_plot_opts_default(&po);
    if (picture) {
        esg_error_t pe = {0};
        long w = po.width, h = po.height;
        const char *color = NULL;
        if (esg_json_get_int(c->params, "width", "params", 0, 16, 16384, &w, &pe) ||
            esg_json_get_int(c->params, "height", "params", 0, 16, 16384, &h, &pe) ||
            esg_json_get_double(c->params, "az", "params", 0, &po.az, &pe) ||
            esg_json_get_double(c->params, "el", "params", 0, &po.el, &pe) ||
            esg_json_get_bool(c->params, "uv", "params", 0, &po.uv, &pe) ||
            esg_json_get_string(c->params, "color", "params", 0, 16, &color, &pe) ||
            esg_json_get_string(c->params, "title", "params", 0, 200, &po.title, &pe))
            return fault(c, ESG_RPC_INVALID_PARAMS, "%s", pe.msg);
        po.width = (int)w;
        po.height = (int)h;
        /* a view given is kept; else chosen so that every block shows */
        po.auto_view = !cJSON_GetObjectItemCaseSensitive(c->params, "az") &&
                       !cJSON_GetObjectItemCaseSensitive(c->params, "el");
        if (color) {
            if (strcmp(color, "f+g") == 0)
                po.color = ESG_PLOT_COLOR_FG;
            else if (strcmp(color, "quality") == 0)
                po.color = ESG_PLOT_COLOR_QUALITY;
            else if (strcmp(color, "none") == 0)
                po.color = ESG_PLOT_COLOR_NONE;
            else if (strcmp(color, "block") == 0)
                po.color = ESG_PLOT_COLOR_BLOCK;
            else
                return fault(c, ESG_RPC_INVALID_PARAMS,
                             "params.color must be \"f+g\", \"quality\", \"block\" or \"none\"");
        }
    } else {
        static const char *const plot_keys[] = {"width", "height", "az",   "el",
                                                "uv",    "color",  "title"};
        for (size_t k = 0; k < sizeof plot_keys / sizeof plot_keys[0]; k++)
            if (cJSON_GetObjectItemCaseSensitive(c->params, plot_keys[k]))
                return fault(c, ESG_RPC_INVALID_PARAMS,
                             "params.%s: only for the png and svg formats", plot_keys[k]);
    }
    size_t np = 0;
    for (size_t k = 0; k < s->npatch; k++)
        np += s->patch[k].solved != 0;
    if (np == 0)
        return fault(c, ESG_RPC_NOT_READY, "no patch of this session has a solved grid");
    int dirfd = -1;
    const char *base = NULL;
    int rc = export_path(c, rel, &dirfd, &base);
    if (rc)
        return rc;
    /* The writers write into a private staging directory; what they made
       is then published into dirfd (esg_export.h). */
    char stage[PATH_MAX], full[PATH_MAX + 256];
    esg_error_t e = {0};
    if (esg_export_stage(stage, sizeof stage, &e) != ESG_OK) {
        close(dirfd);
        return core_fault(&c->fault, ESG_RPC_IO, &e, e.status);
    }
    snprintf(full, sizeof full, "%s/%s", stage, base);
    esg_patch_t **ps = calloc(s->npatch ? s->npatch : 1, sizeof *ps);
    if (!ps) {
        close(dirfd);
        esg_export_unstage(stage);
        return oom(c);
    }
    np = 0;
    for (size_t k = 0; k < s->npatch; k++)
        if (s->patch[k].solved)
            ps[np++] = s->patch[k].patch;
    esg_status st;
    if (fmt == 2 || fmt == 6 || fmt == 7) {
        char *slash = strrchr(full, '/');
        *slash = '\0';
        esg_vtk_format vf = fmt == 6 ? ESG_VTK_ASCII : fmt == 7 ? ESG_VTK_ZLIB : ESG_VTK_BINARY;
        st = esg_write_vtk(full, slash + 1, (const esg_patch_t *const *)ps, np, vf, &e);
        *slash = '/';
    } else if (fmt == 3) {
        /* 1-to-1 records from the session's shared edges among these patches */
        size_t nsh = 0;
        esg_shared_t *sh = session_shared(s, ps, np, &nsh);
        if (!sh) {
            free(ps);
            close(dirfd);
            esg_export_unstage(stage);
            return oom(c);
        }
        st = esg_cgns_write_shared(full, (const esg_patch_t *const *)ps, np, sh, nsh, &e);
        free(sh);
    } else if (picture) {
        esg_plot_block_t *pb = calloc(np, sizeof *pb);
        if (!pb) {
            free(ps);
            close(dirfd);
            esg_export_unstage(stage);
            return oom(c);
        }
        for (size_t k = 0; k < np; k++)
            pb[k] = (esg_plot_block_t){ps[k]->name, ps[k]->I, ps[k]->J, ps[k]->xyz,
                                       ps[k]->uv,   ps[k]->f, ps[k]->g};
        st = esg_plot_render(pb, np, &po, fmt == 4 ? full : NULL, fmt == 5 ? full : NULL, &e);
        free(pb);
    } else {
        st = esg_write_plot3d(full, (const esg_patch_t *const *)ps, np,
                              fmt == 0 ? ESG_P3D_BINARY : ESG_P3D_ASCII, &e);
    }
    free(ps);
    if (st == ESG_OK) {
        st = esg_export_publish(stage, dirfd, &e);
        if (st == ESG_EINVAL) {
            close(dirfd);
            return fault(c, ESG_RPC_PATH, "params.path: %s", e.msg);
        }
    } else {
        esg_export_unstage(stage);
    }
    close(dirfd);
    if (st != ESG_OK) {
        core_fault(&c->fault, ESG_RPC_IO, &e, st);
        return ESG_RPC_IO;
    }
    cJSON *r = new_result(c);
    if (!r || !cJSON_AddStringToObject(r, "path", rel) ||
        !cJSON_AddStringToObject(r, "format", format) ||
        !cJSON_AddNumberToObject(r, "blocks", (double)np))
        return oom(c);
    return 0;
}

/* ---- status / stats ---- */

static cJSON *session_json(const esg_session_t *s)
{
    cJSON *o = cJSON_CreateObject();
    cJSON *sf = cJSON_CreateArray(), *pt = cJSON_CreateArray();
    if (!o || !sf || !pt) {
        cJSON_Delete(o);
        cJSON_Delete(sf);
        cJSON_Delete(pt);
        return NULL;
    }
    cJSON_AddStringToObject(o, "id", s->id);
    for (size_t k = 0; k < s->nsurf; k++) {
        cJSON *x = cJSON_CreateObject();
        cJSON_AddStringToObject(x, "name", s->surf[k].name);
        cJSON_AddStringToObject(x, "kind", kind_name(s->surf[k].kind));
        cJSON_AddBoolToObject(x, "ready", s->surf[k].surf != NULL);
        if (s->surf[k].surf)
            cJSON_AddItemToObject(x, "domain", domain_json(s->surf[k].surf));
        if (s->surf[k].lat)
            cJSON_AddNumberToObject(x, "rows_received",
                                    (double)esg_lattice_rows_received(s->surf[k].lat));
        cJSON_AddItemToArray(sf, x);
    }
    for (size_t k = 0; k < s->npatch; k++) {
        cJSON *x = cJSON_CreateObject();
        cJSON_AddStringToObject(x, "name", s->patch[k].name);
        cJSON_AddNumberToObject(x, "I", s->patch[k].patch->I);
        cJSON_AddNumberToObject(x, "J", s->patch[k].patch->J);
        cJSON_AddBoolToObject(x, "solved", s->patch[k].solved);
        cJSON_AddBoolToObject(x, "warm", s->patch[k].warm);
        cJSON_AddItemToArray(pt, x);
    }
    cJSON_AddItemToObject(o, "surfaces", sf);
    cJSON_AddItemToObject(o, "patches", pt);
    cJSON_AddNumberToObject(o, "edges", (double)s->nedge);
    cJSON_AddNumberToObject(o, "solves", (double)s->solves);
    if (s->job)
        cJSON_AddStringToObject(o, "job", s->job->id);
    else
        cJSON_AddNullToObject(o, "job");
    if (s->has_last) {
        cJSON *l = cJSON_AddObjectToObject(o, "last");
        cJSON_AddBoolToObject(l, "converged", s->last.converged);
        cJSON_AddNumberToObject(l, "iterations", s->last.iterations);
        esg_json_add_number(l, "residual", s->last.residual);
    }
    return o;
}

static int h_status(call_t *c)
{
    esg_server_t *srv = c->srv;
    size_t q = 0, run = 0;
    esg_pool_counts(srv->pool, &q, &run);
    cJSON *r = new_result(c);
    if (!r)
        return oom(c);
    cJSON_AddStringToObject(r, "server", "esgd");
    cJSON_AddStringToObject(r, "version", ESG_SERVER_VERSION);
    cJSON_AddStringToObject(r, "protocol", ESG_PROTO_NAME);
    esg_json_add_number(r, "uptime", esg_rpc_now() - srv->t_start);
    cJSON_AddNumberToObject(r, "sessions", (double)srv->nsess);
    cJSON_AddNumberToObject(r, "connections", (double)srv->npeer);
    cJSON_AddNumberToObject(r, "workers", esg_pool_size(srv->pool));
    cJSON_AddNumberToObject(r, "jobs_queued", (double)q);
    cJSON_AddNumberToObject(r, "jobs_running", (double)run);
    if (c->sess)
        cJSON_AddItemToObject(r, "session", session_json(c->sess));
    return 0;
}

static int h_stats(call_t *c)
{
    const esg_counters_t *n = &c->srv->n;
    cJSON *r = new_result(c);
    if (!r)
        return oom(c);
#define CNT(f) cJSON_AddNumberToObject(r, #f, (double)n->f)
    CNT(requests);
    CNT(notifications);
    CNT(replies);
    CNT(errors);
    CNT(solves);
    CNT(solves_ok);
    CNT(solves_failed);
    CNT(cancels);
    CNT(evals_forwarded);
    CNT(eval_replies);
    CNT(engine_unreachable);
    CNT(dropped_replies);
    CNT(stray_replies);
    CNT(disconnects);
    CNT(orphan_cancels);
    CNT(timeouts);
    CNT(sessions_expired);
    CNT(state_writes);
    CNT(state_errors);
    CNT(sessions_restored);
    CNT(connections_evicted);
    cJSON_AddNumberToObject(r, "connections_refused", (double)esg_accept_refused());
    CNT(bytes_in);
    CNT(bytes_out);
#undef CNT
    return 0;
}

/* ------------------------------------------------------------------ */
/* The table                                                           */

typedef struct {
    const char *name;
    handler_fn fn;
    unsigned flags;
    const char *const *keys;   /* allowed params keys, NULL-terminated */
} method_t;

#define KEYS(...) ((const char *const[]){__VA_ARGS__, NULL})

static const method_t methods[] = {
    {"hello", h_hello, M_NOHELLO, KEYS("protocol", "client")},
    {"session.open", h_session_open, M_SAVE, KEYS(NULL)},
    {"session.resume", h_session_resume, 0, KEYS("session", "token")},
    {"session.close", h_session_close, M_SESSION | M_IDLE, KEYS(NULL)},
    {"surface.define", h_surface_define, M_SESSION | M_IDLE | M_SAVE, KEYS("surface")},
    {"curve.define", h_curve_define, M_SESSION | M_IDLE | M_SAVE, KEYS("curve")},
    {"surface.stream", h_surface_stream, M_SESSION | M_IDLE, KEYS("name", "j0", "rows")},
    {"surface.commit", h_surface_commit, M_SESSION | M_IDLE | M_SAVE, KEYS("name")},
    {"surface.delete", h_surface_delete, M_SESSION | M_IDLE | M_SAVE, KEYS("name")},
    {"patch.define", h_patch_define, M_SESSION | M_IDLE | M_SAVE, KEYS("patch")},
    {"patch.update", h_patch_update, M_SESSION | M_IDLE | M_SAVE, KEYS("name", "patch")},
    {"patch.delete", h_patch_delete, M_SESSION | M_IDLE | M_SAVE, KEYS("name")},
    {"edge.share", h_edge_share, M_SESSION | M_IDLE | M_SAVE, KEYS("a", "b", "reversed", "weights", "kind")},
    {"solve", h_solve, M_SESSION | M_IDLE, KEYS("patches", "solver", "progress", "keep_iterate")},
    {"cancel", h_cancel, M_SESSION, KEYS("job")},
    {"grid.get", h_grid_get, M_SESSION | M_IDLE,
     KEYS("patch", "fields", "binary", "format", "case")},
    {"export", h_export, M_SESSION | M_IDLE,
     KEYS("format", "path", "width", "height", "az", "el", "uv", "color", "title")},
    {"status", h_status, 0, KEYS(NULL)},
    {"stats", h_stats, 0, KEYS(NULL)},
};

static const method_t *find_method(const char *name)
{
    for (size_t k = 0; k < sizeof methods / sizeof methods[0]; k++)
        if (strcmp(methods[k].name, name) == 0)
            return &methods[k];
    return NULL;
}

/* An engine's reply to an eval: to the worker named by its id, as
   [R] [address] [message...], only when it answers that worker's
   outstanding call and comes from the connection the call went to (the
   worker checks the address again). Anything else is dropped here: nothing
   a peer sends is buffered for a worker unasked. */
static void route_reply(esg_server_t *srv, const esg_peer_t *peer, const esg_frame_t *frames,
                        size_t nframes, const esg_msg_t *m)
{
    int w = -1;
    unsigned long seq;
    if (peer->hello && cJSON_IsString(m->id) &&
        sscanf(m->id->valuestring, "ev:%d:%lu", &w, &seq) == 2 && w >= 0 &&
        w < esg_pool_size(srv->pool) && srv->pending[w].id[0] &&
        srv->pending[w].conn == peer->conn && strcmp(srv->pending[w].id, m->id->valuestring) == 0) {
        srv->pending[w].id[0] = '\0';
        void *sock = esg_pool_socket(srv->pool, w);
        unsigned char addr[ESG_ADDR_MAX];
        size_t alen = peer_addr(peer, addr);
        char tag = ESG_POOL_REPLY;
        int rc = zmq_send(sock, &tag, 1, ZMQ_SNDMORE | ZMQ_DONTWAIT) < 0 ? -1 : 0;
        if (rc == 0)
            rc = zmq_send(sock, addr, alen, ZMQ_SNDMORE | ZMQ_DONTWAIT) < 0 ? -1 : 0;
        for (size_t k = 1; rc == 0 && k < nframes; k++)
            rc = zmq_send(sock, frames[k].size ? frames[k].data : "", frames[k].size,
                          (k + 1 < nframes ? ZMQ_SNDMORE : 0) | ZMQ_DONTWAIT) < 0 ? -1 : 0;
        if (rc == 0) {
            srv->n.eval_replies++;
            return;
        }
    }
    srv->n.stray_replies++;
    esg_log(ESG_LOG_DEBUG, "dropped a reply that answers no pending call");
}

static void handle_msg(esg_server_t *srv, const esg_frame_t *frames, size_t nframes,
                       int too_many, const esg_in_t *in);

static void handle_msg(esg_server_t *srv, const esg_frame_t *frames, size_t nframes,
                       int too_many, const esg_in_t *in)
{
    if (nframes < 2)
        return;   /* a bare routing id: nothing to answer */
    const esg_frame_t *route = &frames[0];
    for (size_t k = 1; k < nframes; k++)
        srv->n.bytes_in += frames[k].size;
    int fd = in ? esg_in_srcfd(in) : -1;
    const unsigned char *rid = route->data;
    if (route->size && rid[0] == 0 && route->size != 5) {
        /* A zero byte first is libzmq's mark of the 5-byte ids it makes up;
           a chosen one could shadow them. */
        esg_rpc_fault_t f = {0}, ignored = {0};
        esg_msg_t m;
        esg_msg_decode(frames + 1, 1, &m, &ignored);
        esg_rpc_fault(&f, ESG_RPC_IDENTITY,
                      "routing ids starting with a zero byte are reserved to the daemon's "
                      "socket: connect without ZMQ_ROUTING_ID or choose another");
        srv->n.requests++;
        if (m.kind == ESG_MSG_REQUEST)
            send_error(srv, route->data, route->size, m.id, &f);
        esg_msg_clear(&m);
        return;
    }
    esg_peer_t *peer = peer_get(srv, route, in);
    if (!peer) {
        esg_rpc_fault_t f = {0};
        esg_rpc_fault(&f, ESG_RPC_HELLO_FIRST,
                      "say hello first (protocol %s), in a message of at most %d bytes",
                      ESG_PROTO_NAME, PIN_MAX_BYTES);
        srv->n.requests++;
        if (route->size && route->size <= ESG_ROUTE_MAX)
            send_error(srv, route->data, route->size, NULL, &f);
        return;
    }
    peer->last = esg_rpc_now();
    if (fd >= 0 && peer->fd != fd) {
        /* A new connection on this fd: any other peer recorded on it has
           closed (fds are unique among open connections). */
        for (size_t k = 0; k < srv->npeer; k++)
            if (&srv->peer[k] != peer && srv->peer[k].fd == fd)
                srv->peer[k].fd = -1;
        peer->fd = fd;
    }
    call_t c = {.srv = srv, .route = route, .peer = peer, .out = srv->out};
    c.addr_len = peer_addr(peer, c.addr);
    esg_msg_t m;
    esg_out_reset(srv->out);
    if (too_many) {
        esg_rpc_fault(&c.fault, ESG_RPC_LIMIT, "a message has at most %zu frames (--max-frames)",
                      srv->opt.max_frames);
        esg_msg_decode(frames + 1, 1, &m, NULL);
        send_error(srv, route->data, route->size, m.kind == ESG_MSG_REQUEST ? m.id : NULL,
                   &c.fault);
        esg_msg_clear(&m);
        return;
    }
    if (esg_msg_decode(frames + 1, nframes - 1, &m, &c.fault)) {
        srv->n.requests++;
        send_error(srv, route->data, route->size, m.id, &c.fault);
        esg_msg_clear(&m);
        return;
    }
    if (m.kind == ESG_MSG_RESULT || m.kind == ESG_MSG_ERROR) {
        route_reply(srv, peer, frames, nframes, &m);
        esg_msg_clear(&m);
        return;
    }
    int notify = m.kind == ESG_MSG_NOTIFICATION;
    if (notify)
        srv->n.notifications++;
    else
        srv->n.requests++;
    c.msg = &m;
    cJSON *empty = NULL;
    c.params = m.params;
    if (!c.params)
        c.params = empty = cJSON_CreateObject();
    const method_t *mt = find_method(m.method);
    int rc;
    if (!c.params)
        rc = oom(&c);
    else if (!mt)
        rc = fault(&c, ESG_RPC_METHOD_NOT_FOUND, "no method \"%s\"", m.method);
    else if (!(mt->flags & M_NOHELLO) && !peer->hello)
        rc = fault(&c, ESG_RPC_HELLO_FIRST, "say hello first (protocol %s)", ESG_PROTO_NAME);
    else if ((rc = esg_rpc_check_keys(c.params, mt->keys, &c.fault)))
        ;
    else {
        if (peer->session[0] && !(c.sess = session_find(srv, peer->session)))
            peer->session[0] = '\0';   /* closed by another connection */
        if ((mt->flags & M_SESSION) && !c.sess)
            rc = fault(&c, ESG_RPC_NO_SESSION, "%s needs a session: session.open or resume",
                       m.method);
        else if ((mt->flags & M_IDLE) && c.sess && c.sess->job)
            rc = fault(&c, ESG_RPC_BUSY, "session %s is running %s; wait or cancel",
                       c.sess->id, c.sess->job->id);
        else {
            if (c.sess)
                c.sess->t_used = peer->last;
            rc = mt->fn(&c);
            if (rc == 0 && (mt->flags & M_SAVE) && c.sess && srv->opt.state_dir) {
                esg_error_t e = {0};
                if (esg_state_save_session(srv->opt.state_dir, c.sess, &e) == ESG_OK) {
                    srv->n.state_writes++;
                    if (c.unlink_kind)
                        esg_state_remove_object(srv->opt.state_dir, c.sess->id, c.unlink_kind,
                                                c.unlink_name);
                } else {
                    srv->n.state_errors++;
                    esg_log(ESG_LOG_ERROR, "session %s: %s", c.sess->id, e.msg);
                    cJSON_Delete(c.result);
                    c.result = NULL;
                    rc = core_fault(&c.fault, ESG_RPC_IO, &e, e.status);
                }
            }
        }
    }
    if (rc == DEFERRED) {
        /* solve: the reply is sent when the job is done */
    } else if (rc) {
        if (!notify)
            send_error(srv, route->data, route->size, m.id, &c.fault);
        else
            srv->n.errors++;
        cJSON_Delete(c.result);
    } else if (!notify) {
        if (esg_out_result(srv->out, m.id, c.result) == 0) {
            srv->n.replies++;
            send_out(srv, route->data, route->size);
        }
    } else {
        cJSON_Delete(c.result);
    }
    esg_out_reset(srv->out);
    cJSON_Delete(empty);
    esg_msg_clear(&m);
}

void esg_server_handle(esg_server_t *srv, const esg_frame_t *frames, size_t nframes,
                       int too_many)
{
    handle_msg(srv, frames, nframes, too_many, NULL);
}

void esg_server_handle_in(esg_server_t *srv, const esg_in_t *in, int too_many)
{
    handle_msg(srv, esg_in_frames(in), esg_in_count(in), too_many, in);
}

/* Cancel the solves asked for over the connection `route`: nobody is left
   to read their replies. A queued job is finished (freed) now; a running
   one when its worker reports. */
static void cancel_route(esg_server_t *srv, const void *route, size_t len)
{
    for (size_t k = 0; k < srv->nsess; k++) {
        esg_job_t *job = srv->sess[k]->job;
        if (!job || job->orphaned || job->route_len != len || memcmp(job->route, route, len))
            continue;
        job->orphaned = 1;
        srv->n.orphan_cancels++;
        esg_log(ESG_LOG_INFO, "session %s: %s cancelled: its client has gone",
                srv->sess[k]->id, job->id);
        if (esg_pool_unqueue(srv->pool, job)) {
            job->status = ESG_ECANCEL;
            esg_error_set(&job->err, ESG_ECANCEL, "its client has gone");
            job->t_start = job->t_end = esg_rpc_now();
            finish_job(srv, job);
        } else {
            atomic_store(&job->cancel, 1);
        }
    }
}

int esg_server_fd_trusted(const esg_server_t *srv, int fd)
{
    for (size_t k = 0; k < srv->npeer; k++)
        if (srv->peer[k].fd == fd && srv->peer[k].hello)
            return 1;
    return 0;
}

void esg_server_peer_gone(esg_server_t *srv, int fd)
{
    if (fd < 0)
        return;
    srv->n.disconnects++;
    for (size_t k = 0; k < srv->npeer;) {
        esg_peer_t *p = &srv->peer[k];
        if (p->fd != fd) {
            k++;
            continue;
        }
        peer_drop(srv, k);
    }
}

static void close_session(esg_server_t *srv, size_t k, const char *why)
{
    esg_session_t *s = srv->sess[k];
    srv->sess[k] = srv->sess[--srv->nsess];
    esg_log(ESG_LOG_INFO, "session %s closed: %s", s->id, why);
    if (srv->opt.state_dir)
        esg_state_remove_session(srv->opt.state_dir, s->id);
    esg_session_destroy(&s);
}

void esg_server_sweep(esg_server_t *srv)
{
    double now = esg_rpc_now();
    int closed = 0;
    for (size_t k = 0; k < srv->nsess;) {
        esg_session_t *s = srv->sess[k];
        esg_job_t *job = s->job;
        if (job && !job->timed_out && now - job->t_submit > srv->opt.solve_timeout) {
            job->timed_out = 1;
            srv->n.timeouts++;
            if (esg_pool_unqueue(srv->pool, job)) {
                job->status = ESG_ECANCEL;
                esg_error_set(&job->err, ESG_ECANCEL, "timed out in the queue");
                job->t_start = job->t_end = now;
                finish_job(srv, job);
            } else {
                atomic_store(&job->cancel, 1);
            }
        }
        if (!s->job && now - s->t_used > srv->opt.session_idle) {
            srv->n.sessions_expired++;
            close_session(srv, k, "idle");
            closed = 1;
            continue;
        }
        k++;
    }
    if (closed)
        trim_heap();
}

static int restore_add(void *ctx, esg_session_t *s)
{
    esg_server_t *srv = ctx;
    if (session_find(srv, s->id) || srv->nsess >= srv->opt.max_sessions)
        return -1;
    if (srv->nsess == srv->capsess) {
        size_t n = srv->capsess ? 2 * srv->capsess : 16;
        esg_session_t **p = realloc(srv->sess, n * sizeof *p);
        if (!p)
            return -1;
        srv->sess = p;
        srv->capsess = n;
    }
    srv->sess[srv->nsess++] = s;
    if (s->serial > srv->sess_serial)
        srv->sess_serial = s->serial;
    return 0;
}

long esg_server_restore(esg_server_t *srv)
{
    if (!srv->opt.state_dir)
        return 0;
    esg_error_t e = {0};
    if (esg_state_init(srv->opt.state_dir, &srv->state_lock, &e) != ESG_OK) {
        esg_log(ESG_LOG_ERROR, "--state-dir: %s", e.msg);
        return -1;
    }
    size_t bad = 0;
    size_t n = esg_state_load(srv->opt.state_dir, restore_add, srv, &bad);
    srv->n.sessions_restored = n;
    esg_log(ESG_LOG_INFO, "state: %zu sessions restored from %s%s", n, srv->opt.state_dir,
            bad ? " (some could not be read: see the warnings)" : "");
    return (long)n;
}

void esg_server_worker_msg(esg_server_t *srv, int k, const esg_frame_t *fr, size_t n)
{
    if (n < 2 || fr[0].size != 1)
        return;
    char tag = *(const char *)fr[0].data;
    if (tag == ESG_POOL_DONE) {
        esg_job_t *job;
        if (fr[1].size != sizeof job)
            return;
        memcpy(&job, fr[1].data, sizeof job);
        finish_job(srv, job);
        return;
    }
    size_t skip = tag == ESG_POOL_EVAL ? 3 : 2;
    if ((tag != ESG_POOL_NOTIFY && tag != ESG_POOL_EVAL) || n <= skip)
        return;
    /* fr[1] is an address: the connection it names, if it still lives (and,
       for an engine call, has said hello). */
    esg_peer_t *p = peer_at(srv, fr[1].data, fr[1].size);
    if (tag == ESG_POOL_EVAL && p && !p->hello)
        p = NULL;
    int rc = !p;
    if (p)
        rc = zmq_send(srv->router, p->id, p->len, ZMQ_SNDMORE | ZMQ_DONTWAIT) < 0;
    for (size_t q = skip; !rc && q < n; q++)
        rc = zmq_send(srv->router, fr[q].size ? fr[q].data : "", fr[q].size,
                      (q + 1 < n ? ZMQ_SNDMORE : 0) | ZMQ_DONTWAIT) < 0;
    if (!rc) {
        for (size_t q = skip; q < n; q++)
            srv->n.bytes_out += fr[q].size;
        if (tag == ESG_POOL_EVAL) {
            srv->n.evals_forwarded++;
            esg_pending_t *pd = &srv->pending[k];
            size_t len = fr[2].size < sizeof pd->id - 1 ? fr[2].size : sizeof pd->id - 1;
            memcpy(pd->id, fr[2].data, len);
            pd->id[len] = '\0';
            pd->conn = p->conn;
        }
        return;
    }
    if (tag == ESG_POOL_EVAL) {
        /* Tell the worker now instead of letting it wait for its deadline. */
        srv->n.engine_unreachable++;
        srv->pending[k].id[0] = '\0';
        esg_log(ESG_LOG_WARN, "engine unreachable: %s",
                p ? zmq_strerror(errno) : "its connection has gone");
        void *sock = esg_pool_socket(srv->pool, k);
        char g = ESG_POOL_GONE;
        if (zmq_send(sock, &g, 1, ZMQ_SNDMORE | ZMQ_DONTWAIT) >= 0)
            zmq_send(sock, fr[2].data, fr[2].size, ZMQ_DONTWAIT);
    } else {
        int gone = !p || errno == EHOSTUNREACH;
        srv->n.dropped_replies++;
        esg_log(ESG_LOG_DEBUG, "progress dropped: %s",
                p ? zmq_strerror(errno) : "its connection has gone");
        /* ROUTER_MANDATORY: the client that asked for this solve has gone. */
        if (gone)
            cancel_route(srv, fr[1].data, fr[1].size);
    }
}

void esg_server_cancel_all(esg_server_t *srv)
{
    srv->stopping = 1;
    for (size_t k = 0; k < srv->nsess; k++)
        if (srv->sess[k]->job)
            atomic_store(&srv->sess[k]->job->cancel, 1);
}

void esg_server_abort_jobs(esg_server_t *srv)
{
    for (size_t k = 0; k < srv->nsess; k++) {
        esg_job_t *job = srv->sess[k]->job;
        if (!job)
            continue;
        /* Either still queued or its DONE message was never read. */
        if (job->req_id) {
            esg_rpc_fault_t f = {0};
            esg_rpc_fault(&f, ESG_RPC_SHUTDOWN, "the daemon shut down before %s finished",
                          job->id);
            send_error_to(srv, job->route, job->route_len, job->req_id, &f);
        }
        srv->sess[k]->job = NULL;
        esg_job_free(job);
    }
}
