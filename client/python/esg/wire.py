"""esg.wire: the JSON-RPC 2.0 connection to esgd over a ZeroMQ DEALER, and
bulk arrays as little-endian float64 frames (proto/PROTOCOL.md, "RPC:
transport", "RPC: bulk arrays"). Standard library and pyzmq only, so that
an engine needs nothing else; esg.session adds numpy on top."""

import json
import sys
from array import array

import zmq

PROTOCOL = "esg/1.0"
VERSION = "0.1.0"              # the ESG release (proto/esg_rpc.h, ESG_VERSION)
FRAME_CHUNK = 1 << 20          # bytes per bulk frame we send (PROTOCOL.md)
LITTLE = sys.byteorder == "little"


# ---------------------------------------------------------------------------
# Bulk arrays: little-endian float64 frames referenced from the JSON.

def to_bytes(a):
    """array('d') (or a numpy float64 array) -> little-endian bytes."""
    if hasattr(a, "dtype"):
        return a.astype("<f8", copy=False).tobytes()
    if not LITTLE:
        a = array("d", a)
        a.byteswap()
    return a.tobytes()


def from_bytes(b):
    a = array("d")
    a.frombytes(b)
    if not LITTLE:
        a.byteswap()
    return a


class Outgoing:
    """The bulk frames of one message under construction."""

    def __init__(self):
        self.frames = []

    def array(self, values, cols):
        """Reference {"frame", "frames", "dtype", "shape"} for values (flat
        array('d') of n * cols), cut into frames of at most FRAME_CHUNK."""
        data = to_bytes(values)
        n = len(data) // (8 * cols)
        first = len(self.frames) + 1
        for off in range(0, max(len(data), 1), FRAME_CHUNK):
            self.frames.append(data[off:off + FRAME_CHUNK])
        ref = {"frame": first, "dtype": "f8", "shape": [n, cols] if cols > 1 else [n]}
        nf = len(self.frames) + 1 - first
        if nf > 1:
            ref["frames"] = nf
        return ref


def get_array(value, frames, cols, what):
    """A bulk array of a received message (frame reference or JSON) as a
    flat array('d'); raises ValueError naming `what`."""
    if isinstance(value, dict):
        k, nf = value.get("frame"), value.get("frames", 1)
        shape = value.get("shape")
        if value.get("dtype", "f8") != "f8" or not isinstance(k, int) or not isinstance(nf, int) \
                or k < 1 or nf < 1 or k + nf > len(frames) or not isinstance(shape, list):
            raise ValueError("%s: bad frame reference %s" % (what, json.dumps(value)))
        m = shape[1] if len(shape) > 1 else 1
        if m != cols:
            raise ValueError("%s: shape %s, expected %d columns" % (what, shape, cols))
        data = b"".join(frames[k:k + nf])
        if len(data) != shape[0] * m * 8:
            raise ValueError("%s: frames hold %d bytes, shape %s needs %d"
                             % (what, len(data), shape, shape[0] * m * 8))
        return from_bytes(data)
    if isinstance(value, list):
        flat = array("d")
        for x in value:
            if isinstance(x, list):
                flat.extend(float(y) for y in x)
            else:
                flat.append(float(x))
        if len(flat) % cols:
            raise ValueError("%s: %d numbers is not rows of %d" % (what, len(flat), cols))
        return flat
    raise ValueError("%s: not an array" % what)


# ---------------------------------------------------------------------------
# The connection.

class RpcError(Exception):
    """An error reply of the daemon (code < 0) or of this side (code -1)."""

    def __init__(self, code, message, data=None):
        Exception.__init__(self, "%s (%d)" % (message, code))
        self.code, self.message, self.data = code, message, data


CANCELLED = -32007


class Cancelled(RpcError):
    """The solve was cancelled (-32007)."""


class Client:
    """A DEALER connected to esgd. call() waits for its reply while serving
    the daemon's requests (eval) and notifications (progress); `timeout` is
    the longest silence, restarted by every message, as libesgclient does."""

    def __init__(self, endpoint, timeout=30.0, name="esg-python"):
        self.ctx = zmq.Context()
        self.sock = self.ctx.socket(zmq.DEALER)
        self.sock.setsockopt(zmq.LINGER, 200)
        self.sock.setsockopt(zmq.SNDTIMEO, int(timeout * 1000))
        self.sock.connect(endpoint)
        self.timeout = timeout
        self.seq = 0
        self.on_request = None        # fn(method, params, frames) -> (result, frames)
        self.on_notify = None         # fn(method, params)
        self.hello = self.call("hello", {"protocol": PROTOCOL, "client": name})
        if not str(self.hello.get("protocol", "")).startswith("esg/1."):
            raise RpcError(-1, "hello: the daemon speaks %r" % self.hello.get("protocol"))

    def close(self):
        self.sock.close()
        self.ctx.term()

    def request(self, method, params=None, frames=()):
        """Send a request and do not wait (its reply is dropped when it
        arrives during a later call). Returns its id."""
        self.seq += 1
        rid = "py%d" % self.seq
        msg = {"jsonrpc": "2.0", "id": rid, "method": method}
        if params is not None:
            msg["params"] = params
        self.send(msg, frames)
        return rid

    def send(self, obj, frames=()):
        text = json.dumps(obj, allow_nan=False, separators=(",", ":")).encode()
        self.sock.send_multipart([text] + list(frames), copy=False)

    def call(self, method, params=None, frames=()):
        rid = self.request(method, params, frames)
        while True:
            got = self.recv(self.timeout)
            if got is None:
                raise RpcError(-1, "%s: no message from the daemon for %g s" % (method, self.timeout))
            obj, fr = got
            if "method" in obj:
                self.dispatch(obj, fr)
                continue
            if obj.get("id") != rid:
                continue                      # a late reply to something else
            if "error" in obj:
                e = obj["error"]
                code = e.get("code", -32603)
                cls = Cancelled if code == CANCELLED else RpcError
                raise cls(code, "%s: %s" % (method, e.get("message")), e.get("data"))
            self.last_frames = fr
            return obj.get("result")

    def recv(self, timeout):
        """One message (json, frames) or None after `timeout` seconds."""
        if not self.sock.poll(int(timeout * 1000)):
            return None
        parts = self.sock.recv_multipart()
        try:
            return json.loads(parts[0].decode()), parts
        except ValueError:
            return {}, parts

    def serve(self, timeout):
        """Handle at most one incoming message; True if one came."""
        got = self.recv(timeout)
        if got is None:
            return False
        obj, fr = got
        if "method" in obj:
            self.dispatch(obj, fr)
        return True

    def dispatch(self, obj, frames):
        method, params, rid = obj.get("method"), obj.get("params") or {}, obj.get("id")
        if rid is None:                       # notification
            if self.on_notify:
                self.on_notify(method, params)
            return
        try:
            if not self.on_request:
                raise RpcError(-32601, "this client serves no requests")
            result, out = self.on_request(method, params, frames)
            self.send({"jsonrpc": "2.0", "id": rid, "result": result}, out)
        except RpcError as e:
            self.send({"jsonrpc": "2.0", "id": rid,
                       "error": {"code": e.code, "message": e.message}})
        except ValueError as e:
            self.send({"jsonrpc": "2.0", "id": rid,
                       "error": {"code": -32602, "message": str(e)}})
