/* esg_client.h: libesgclient, the C API of ESG's clients and geometry
   engines: connect a DEALER to an esgd, say hello, call methods (with bulk
   arrays as binary frames), receive notifications (`progress`), and serve
   the requests the daemon sends back over the same connection while a call
   is open (`eval` for remote surfaces). The wire protocol is
   proto/PROTOCOL.md; messages are built and read with proto/esg_rpc.h.

   A client is used by one thread at a time. Nothing here aborts on what the
   daemon sends: a malformed message is counted and dropped.

   Typical use:

       esg_rpc_fault_t f = {0};
       esg_client_t *cl = esg_client_connect("ipc:///tmp/esg.sock", "my-cad", 5.0, &f);
       if (!cl) { fprintf(stderr, "%s\n", f.msg); ... }
       esg_msg_t rep;
       if (esg_client_call(cl, "session.open", NULL, 5.0, &rep, &f) == 0) {
           ... cJSON_GetObjectItemCaseSensitive(rep.result, "session") ...
           esg_msg_clear(&rep);
       }
       esg_client_destroy(&cl);
*/
#ifndef ESG_CLIENT_H
#define ESG_CLIENT_H

#include "esg_error.h"
#include "esg_rpc.h"

#include <cjson/cJSON.h>

/* Failures found on this side of the wire. They are positive, so that they
   never collide with the (negative) JSON-RPC codes the daemon sends. */
enum {
    ESG_CLIENT_ETIMEOUT = 1,   /* no message for `timeout` seconds            */
    ESG_CLIENT_ETRANSPORT = 2, /* the socket failed (zmq_strerror in msg)     */
    ESG_CLIENT_EPROTO = 3,     /* the daemon's answer is not what the protocol */
                               /* promises (e.g. hello without "protocol")    */
    ESG_CLIENT_ENOMEM = 4,     /* an allocation failed                        */
    ESG_CLIENT_ECASE = 5,      /* a case does not fit the session (a declared */
                               /* engine surface missing or another domain)   */
};

typedef struct esg_client esg_client_t;

/* Connect to `endpoint` (tcp://HOST:PORT or ipc://PATH) and call hello with
   protocol ESG_PROTO_NAME and `name` (may be NULL). `timeout` bounds the
   hello round trip in seconds. Returns the client (caller owns it:
   esg_client_destroy), or NULL with f filled: the daemon's error (e.g.
   ESG_RPC_VERSION) or an ESG_CLIENT_* code. Honours the CURVE environment
   variables of esg_client_connect_opts. */
esg_client_t *esg_client_connect(const char *endpoint, const char *name, double timeout,
                                 esg_rpc_fault_t *f);

/* Connection options; zero-initialize and set what you need. */
typedef struct {
    /* CURVE: the daemon's public key (Z85, 40 characters). NULL: plain text,
       unless the environment names one (see esg_client_connect). */
    const char *curve_server_key;
    /* The client's key pair (Z85). NULL: taken from the environment, or else
       a fresh ephemeral pair (which an --allow-keys daemon refuses). */
    const char *curve_public, *curve_secret;
    /* ZMQ_ROUTING_ID of the connection (1..255 bytes, not starting with a
       zero byte). It gives no identity: the daemon refuses a second live
       connection with an id in use, and a later one with the same id starts
       from nothing (proto/PROTOCOL.md, "Identity"). NULL (the usual): an id
       chosen by ZeroMQ. */
    const void *routing_id;
    size_t routing_id_len;
} esg_client_opts_t;

/* esg_client_connect with options (opts may be NULL). The environment, when
   opts leaves them NULL: ESG_CURVE_SERVER_KEY (the daemon's public key, or
   the path of a file holding it, as `esgd keygen` writes PREFIX.pub) and
   ESG_CURVE_KEY (the path of the client's secret key file, PREFIX.key; its
   public key is derived). */
esg_client_t *esg_client_connect_opts(const char *endpoint, const char *name, double timeout,
                                      const esg_client_opts_t *opts, esg_rpc_fault_t *f);

/* Close the socket (pending output is dropped after 200 ms) and free
   everything; sets *self_p to NULL; safe on NULL and twice. */
void esg_client_destroy(esg_client_t **self_p);

/* The result object of hello (protocol, version, capabilities, limits);
   borrowed, valid while the client lives. */
const cJSON *esg_client_hello(const esg_client_t *self);

/* The builder of the next request's bulk frames: add arrays with
   esg_out_array(esg_client_out(cl), ...) and put the returned references in
   the params of the next esg_client_call / esg_client_send. Borrowed. */
esg_out_t *esg_client_out(esg_client_t *self);

/* Called for each notification that arrives while the client waits (in
   call or serve). `msg` and its frames are borrowed for the call. */
typedef void (*esg_client_notify_fn)(void *ctx, const esg_msg_t *msg);

/* Called for each request the daemon sends (e.g. "eval"). Put bulk arrays
   into `out` (esg_out_array) and the result object into *result (the
   library takes it), and return 0; or return an ESG_RPC_* code with f
   filled, which goes back as the error reply. */
typedef int (*esg_client_request_fn)(void *ctx, const esg_msg_t *req, esg_out_t *out,
                                     cJSON **result, esg_rpc_fault_t *f);

/* Install the callbacks (NULL: notifications are dropped, requests get a
   "method not found" error). `ctx` is passed through. */
void esg_client_on_notify(esg_client_t *self, esg_client_notify_fn fn, void *ctx);
void esg_client_on_request(esg_client_t *self, esg_client_request_fn fn, void *ctx);

/* Call `method` with `params` (owned by the call, may be NULL) and the bulk
   frames added to esg_client_out, and wait for the reply, serving requests
   and notifications meanwhile. `timeout` is the longest silence, in seconds:
   every message that arrives for this client (a progress notification, an
   eval request) restarts it, so a long solve that reports progress does not
   time out, and a dead daemon does.
   Returns 0 with *reply holding the result (caller clears it with
   esg_msg_clear; its frames stay valid until the next call or serve), or
   the daemon's error code (negative; f has its message and *reply is
   cleared) or an ESG_CLIENT_* code. */
int esg_client_call(esg_client_t *self, const char *method, cJSON *params, double timeout,
                    esg_msg_t *reply, esg_rpc_fault_t *f);

/* Send a request without waiting for its reply (its reply is dropped when
   it arrives during a later call). Returns 0 or an ESG_CLIENT_* code. */
int esg_client_send(esg_client_t *self, const char *method, cJSON *params, esg_rpc_fault_t *f);

/* Send a notification (no id; the daemon does not answer). */
int esg_client_notify(esg_client_t *self, const char *method, cJSON *params,
                      esg_rpc_fault_t *f);

/* Wait at most `timeout` seconds for one incoming message and handle it
   (requests through the request callback, notifications through the notify
   callback; stray replies are dropped). Returns 0 when a message was
   handled, ESG_CLIENT_ETIMEOUT when none came, or ESG_CLIENT_ETRANSPORT.
   An engine's main loop is this call in a loop. */
int esg_client_serve(esg_client_t *self, double timeout, esg_rpc_fault_t *f);

/* Messages received that were dropped as malformed or unexpected. */
unsigned long esg_client_dropped(const esg_client_t *self);

/* The JSON value of `key` in a result, or NULL (borrowed). Convenience for
   reading replies: a string, a number (as double; NaN when absent). */
const char *esg_client_str(const cJSON *obj, const char *key);
double esg_client_num(const cJSON *obj, const char *key);

/* A session file, {"session": id, "token": token, "server": server}:
   written to a temporary name and renamed into place, so that a reader
   polling for it never sees half of it. ESG_EIO / ESG_ENOMEM with err
   saying why. */
esg_status esg_client_session_file_write(const char *path, const char *id, const char *token,
                                         const char *server, esg_error_t *err);

#endif
