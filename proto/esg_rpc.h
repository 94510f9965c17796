/* esg_rpc.h: the ESG wire codec: JSON-RPC 2.0 envelopes, bulk float64
   arrays as extra ZeroMQ frames, and multipart send/receive. The daemon, the
   client library and the engine all call it; the spec is proto/PROTOCOL.md,
   "RPC". Handlers never build envelopes by hand. */
#ifndef ESG_RPC_H
#define ESG_RPC_H

#include <cjson/cJSON.h>
#include <stddef.h>

/* The protocol version this codec speaks; hello negotiates "esg/1.x". */
#define ESG_PROTO_NAME "esg/1.0"
/* The release of every ESG program and library (`--version`, the sonames'
   version, esgclient.pc). */
#define ESG_VERSION "0.1.0"
#define ESG_PROTO_MAJOR 1
#define ESG_PROTO_MINOR 0

/* Bulk arrays are cut into frames of this many bytes (a multiple of 8). */
#define ESG_RPC_CHUNK ((size_t)1 << 20)

/* Error codes: the JSON-RPC 2.0 ones, then the project's (-32000..-32099),
   each documented in proto/PROTOCOL.md, "Error codes". */
enum {
    ESG_RPC_PARSE_ERROR = -32700,      /* frame 0 is not JSON                     */
    ESG_RPC_INVALID_REQUEST = -32600,  /* JSON, but not a JSON-RPC 2.0 request    */
    ESG_RPC_METHOD_NOT_FOUND = -32601, /* no such method                          */
    ESG_RPC_INVALID_PARAMS = -32602,   /* params missing, mistyped, out of range  */
    ESG_RPC_INTERNAL_ERROR = -32603,   /* the daemon failed (out of memory, bug)  */
    ESG_RPC_VERSION = -32001,          /* hello: unsupported protocol major       */
    ESG_RPC_NO_SESSION = -32002,       /* no session bound, or bad id / token     */
    ESG_RPC_NOT_FOUND = -32003,        /* a named object does not exist           */
    ESG_RPC_EXISTS = -32004,           /* an object of that name already exists   */
    ESG_RPC_BUSY = -32005,             /* the session has a solve running         */
    ESG_RPC_SOLVE_FAILED = -32006,     /* the core refused or did not converge    */
    ESG_RPC_CANCELLED = -32007,        /* the job was cancelled                   */
    ESG_RPC_ENGINE = -32008,           /* a remote engine timed out, vanished,    */
                                       /* or answered wrong sizes / NaN           */
    ESG_RPC_LIMIT = -32009,            /* a configured limit would be exceeded    */
    ESG_RPC_BAD_FRAME = -32010,        /* a bulk frame reference is invalid       */
    ESG_RPC_IN_USE = -32011,           /* the object is used by another           */
    ESG_RPC_PATH = -32012,             /* export path outside --export-dir        */
    ESG_RPC_IO = -32013,               /* a file could not be written             */
    ESG_RPC_HELLO_FIRST = -32014,      /* the connection has not said hello       */
    ESG_RPC_NOT_READY = -32015,        /* lattice not committed, no grid yet      */
    ESG_RPC_SHUTDOWN = -32016,         /* the daemon is shutting down             */
    ESG_RPC_TIMEOUT = -32017,          /* a solve ran past --solve-timeout        */
    ESG_RPC_IDENTITY = -32018,         /* a routing id the daemon refuses         */
};

/* Short name of a code ("invalid params"); never NULL. */
const char *esg_rpc_code_name(int code);

/* A failure to report: an ESG_RPC_* code, a message naming the field, and
   an optional static tag copied into error.data.reason. Caller-owned. */
typedef struct {
    int code;             /* 0 when unset                                   */
    char msg[512];        /* human-readable, NUL-terminated                 */
    const char *reason;   /* static string or NULL (e.g. "ENOCONV")          */
} esg_rpc_fault_t;

/* Fill f (may be NULL) and return code. */
int esg_rpc_fault(esg_rpc_fault_t *f, int code, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));

/* A borrowed view of one frame. */
typedef struct {
    const void *data;
    size_t size;
} esg_frame_t;

/* ------------------------------------------------------------------ */
/* Decoding                                                            */

typedef enum {
    ESG_MSG_REQUEST = 0,  /* method + id                                     */
    ESG_MSG_NOTIFICATION, /* method, no id: gets no reply                    */
    ESG_MSG_RESULT,       /* reply: id + result                              */
    ESG_MSG_ERROR,        /* reply: id + error{code,message,data}            */
} esg_msg_kind;

/* A decoded message. Every pointer except root is borrowed from root or
   from the frames given to esg_msg_decode, which must outlive it. */
typedef struct {
    esg_msg_kind kind;
    cJSON *root;               /* owned; freed by esg_msg_clear              */
    const cJSON *id;           /* string or number; NULL for notifications   */
    const char *method;        /* requests and notifications                  */
    const cJSON *params;       /* an object, or NULL when absent              */
    const cJSON *result;       /* ESG_MSG_RESULT                              */
    int err_code;              /* ESG_MSG_ERROR                               */
    const char *err_message;   /* ESG_MSG_ERROR; "" when absent               */
    const cJSON *err_data;     /* ESG_MSG_ERROR; may be NULL                  */
    const esg_frame_t *frames; /* all message frames; frames[0] is the JSON   */
    size_t nframes;            /* >= 1                                        */
} esg_msg_t;

/* Decode frames[0] (JSON text, not NUL-terminated) strictly and classify.
   Returns 0, or ESG_RPC_PARSE_ERROR / ESG_RPC_INVALID_REQUEST /
   ESG_RPC_INVALID_PARAMS with f filled. On failure m->id is still set when
   the message carried a usable id (so the error reply can echo it), and m
   must still be cleared. Batches (JSON arrays) are invalid requests. */
int esg_msg_decode(const esg_frame_t *frames, size_t nframes, esg_msg_t *m,
                   esg_rpc_fault_t *f);

/* Frees m->root and zeroes m; safe twice. */
void esg_msg_clear(esg_msg_t *m);

/* Read the bulk array `item` of rows of `cols` doubles: either a frame
   reference {"frame": k, "dtype": "f8", "shape": [n, cols]} (with optional
   "frames": m when the bytes span frames k..k+m-1; shape [n] when cols is
   1), or a JSON array (n rows of cols numbers, or a flat array of n*cols).
   The byte count must equal n*cols*8 and n <= max_rows. The values go into
   *buf, grown with realloc when *cap (doubles) is too small: the caller owns
   *buf and can reuse it across calls. Non-finite values are errors.
   Returns 0 or ESG_RPC_BAD_FRAME (references) / ESG_RPC_INVALID_PARAMS. */
int esg_msg_get_array(const esg_msg_t *m, const cJSON *item, const char *path, size_t cols,
                      size_t max_rows, double **buf, size_t *cap, size_t *n_out,
                      esg_rpc_fault_t *f);

/* ------------------------------------------------------------------ */
/* Encoding                                                            */

/* An outgoing message: frame 0 (JSON text) and bulk frames. Opaque; its
   buffers are kept across esg_out_reset, so a sender that reuses one
   builder does not pay fresh page faults for every big reply. */
typedef struct esg_out esg_out_t;

esg_out_t *esg_out_new(void);
void esg_out_destroy(esg_out_t **self_p);

/* Forget the message (keeps the buffers). */
void esg_out_reset(esg_out_t *self);

/* Add n rows of cols doubles (copied) as bulk frames of at most
   ESG_RPC_CHUNK bytes and return the reference node, or, with binary == 0,
   a JSON array of n rows (cols == 1: a flat array) with 17-digit numbers.
   The caller owns the node until it adds it to params/result. NULL on OOM
   or (JSON) a non-finite value. */
cJSON *esg_out_array(esg_out_t *self, const double *v, size_t n, size_t cols, int binary);

/* Set frame 0 to an envelope. Each takes ownership of params / result (even
   on failure) and copies id. Return 0, or -1 on OOM. */
int esg_out_request(esg_out_t *self, const cJSON *id, const char *method, cJSON *params);
int esg_out_notification(esg_out_t *self, const char *method, cJSON *params);
int esg_out_result(esg_out_t *self, const cJSON *id, cJSON *result);
/* An error reply; id may be NULL (JSON null). f->reason, when set, goes to
   error.data.reason. Drops any bulk frames added so far. */
int esg_out_error(esg_out_t *self, const cJSON *id, const esg_rpc_fault_t *f);

/* Frames of the current message (frame 0 is the JSON); views valid until
   the next reset or change. */
size_t esg_out_nframes(const esg_out_t *self);
esg_frame_t esg_out_frame(const esg_out_t *self, size_t k);

/* Send `nprefix` frames (routing id, tags) then the message as one
   multipart message on a ZeroMQ socket. `zflags` is 0 or ZMQ_DONTWAIT.
   Returns 0 or -1 with errno (EHOSTUNREACH on a ROUTER_MANDATORY socket
   when the peer has gone). */
int esg_out_send(const esg_out_t *self, void *sock, const esg_frame_t *prefix, size_t nprefix,
                 int zflags);

/* ------------------------------------------------------------------ */
/* Receiving                                                           */

/* Received multipart messages; owns its zmq messages and reuses them. */
typedef struct esg_in esg_in_t;

/* At most max_frames frames per message are kept (extras are drained and
   reported); max_frames >= 2. */
esg_in_t *esg_in_new(size_t max_frames);
void esg_in_destroy(esg_in_t **self_p);

/* Receive one whole multipart message. Returns the frame count, 0 when
   zflags has ZMQ_DONTWAIT and nothing is waiting (or EINTR), -1 on error, or
   -2 when the message had more than max_frames frames (all drained; the
   first max_frames are kept). */
int esg_in_recv(esg_in_t *self, void *sock, int zflags);

/* The file descriptor of the connection the last message came from
   (ZMQ_SRCFD), or -1 when unknown (inproc). */
int esg_in_srcfd(const esg_in_t *self);

/* The connection the last message came from, as an opaque token that no
   other connection has while the connection's pin (below) is held: the
   address of the ZMTP metadata that libzmq keeps per connection. NULL when
   the transport has none (inproc). */
const void *esg_in_conn(const esg_in_t *self);

/* A metadata property of the last message ("User-Id": the CURVE client key
   that ZAP accepted), borrowed until the next receive; NULL when absent. */
const char *esg_in_property(const esg_in_t *self, const char *name);

/* A copy of the last message's frame 1 (frame 0 is a ROUTER's routing id),
   which keeps its connection's metadata (and so esg_in_conn's token) alive,
   and its bytes too: caller frees with esg_in_unpin. NULL on OOM, when
   there is no such frame, or when it is longer than max_bytes. */
void *esg_in_pin(const esg_in_t *self, size_t max_bytes);
void esg_in_unpin(void **pin_p);

/* The frames of the last message; valid until the next receive. */
size_t esg_in_count(const esg_in_t *self);
const esg_frame_t *esg_in_frames(const esg_in_t *self);

/* ------------------------------------------------------------------ */
/* Small helpers                                                       */

/* Parameter checks against a spec: the NULL-terminated list of allowed
   keys (unknown keys are invalid params, naming the key). */
int esg_rpc_check_keys(const cJSON *params, const char *const *allowed, esg_rpc_fault_t *f);

/* Returns the string at key (borrowed), or NULL and fills f when missing
   (required) / not a string / empty / longer than maxlen. When not required
   and absent, returns NULL with f->code left 0. */
const char *esg_rpc_get_string(const cJSON *params, const char *key, int required,
                               size_t maxlen, esg_rpc_fault_t *f);

/* Compare two ids (same type and value). */
int esg_rpc_id_equal(const cJSON *a, const cJSON *b);

/* Seconds since an arbitrary start, monotonic. */
double esg_rpc_now(void);

#endif
