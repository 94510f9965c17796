#!/usr/bin/python3
"""esg_engine.py: a geometry engine for esgd written in Python, with pyzmq
(Debian's python3-zmq) and the standard library only.

It serves surfaces written in Python (the T2/T3 wing in both
parameterizations, the monkey saddle) to a daemon session, in the two ways
proto/PROTOCOL.md offers an engine:

  remote   surface.define kind "remote"; the daemon then sends `eval`
           requests (batches of (u,v), binary frames or JSON) over this same
           DEALER connection, and the engine answers r, ru, rv, ruu, ruv, rvv
           per point (18 float64);
  lattice  surface.define kind "lattice", surface.stream of r, ru, rv, ruv
           (12 float64 per node) in chunks of rows as binary frames of at
           most 1 MB, surface.commit.

It reads the surfaces from a case file: each `builtin` surface there names
the Python formula to serve under the surface's name (with its params).
Then it either hands the session over (--session-file, read by
`esg solve --session-file`) and serves eval requests until SIGINT/SIGTERM,
or (--solve DIR) defines the case's patches itself, solves on the same
connection while answering the daemon's eval requests, and fetches the grid.

This file is a template for a CAD binding: replace the functions in
SURFACES by calls to the CAD kernel's evaluator.
"""

import argparse
import json
import math
import os
import signal
import sys
import time
from array import array

import zmq

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from esg.wire import (FRAME_CHUNK, PROTOCOL, VERSION, Client,  # noqa: E402
                      Outgoing, RpcError, get_array, to_bytes)

STRIDE = 18                    # r, ru, rv, ruu, ruv, rvv
LATTICE_STRIDE = 12            # r, ru, rv, ruv


# ---------------------------------------------------------------------------
# Surfaces: f(params, u, v) -> 18 floats. The arithmetic follows
# server/core/esg_builtin.c operation by operation, so that a remote surface
# served from here gives the builtin grid bit for bit (Python floats are
# IEEE doubles and math.sqrt / math.pow are the C library's).

NACA = (0.2969, -0.126, -0.3537, 0.2843, -0.1015)   # sqrt(x), x, x^2, x^3, x^4


def airfoil_p1(t, u):
    """x = u^2: (X, X', X''), (Y, Y', Y'') in u."""
    n0, n1, n2, n3, n4 = NACA
    c = t / 0.2
    u2 = u * u
    u3 = u2 * u
    u4 = u2 * u2
    u5 = u4 * u
    u6 = u4 * u2
    u7 = u6 * u
    u8 = u4 * u4
    X = (u2, 2 * u, 2.0)
    Y = (c * (n0 * u + n1 * u2 + n2 * u4 + n3 * u6 + n4 * u8),
         c * (n0 + 2 * n1 * u + 4 * n2 * u3 + 6 * n3 * u5 + 8 * n4 * u7),
         c * (2 * n1 + 12 * n2 * u2 + 30 * n3 * u4 + 56 * n4 * u6))
    return X, Y


def airfoil_p2(t, u):
    """x = u: Y has sqrt(u), so u > 0."""
    n0, n1, n2, n3, n4 = NACA
    c = t / 0.2
    sq = math.sqrt(u)
    u2 = u * u
    u3 = u2 * u
    u4 = u2 * u2
    X = (u, 1.0, 0.0)
    Y = (c * (n0 * sq + n1 * u + n2 * u2 + n3 * u3 + n4 * u4),
         c * (n0 / (2 * sq) + n1 + 2 * n2 * u + 3 * n3 * u2 + 4 * n4 * u3),
         c * (-n0 / (4 * sq * u) + 2 * n2 + 6 * n3 * u + 12 * n4 * u2))
    return X, Y


def wing(p, X, Y, v):
    """METHOD §8 T2/T3: unswept r = (X, Y, span v); swept, q = (1+v)^-p,
    r = (q X + 1 - q + v, q Y, span v)."""
    b = p["span"]
    if p["sweep"] == 0:
        return [X[0], Y[0], b * v, X[1], Y[1], 0.0, 0.0, 0.0, b,
                X[2], Y[2], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    e = p["p"]
    s1 = 1 + v
    q = math.pow(s1, -e)
    q1 = -e * q / s1
    q2 = e * (e + 1) * q / (s1 * s1)
    return [q * X[0] + (1 - q) + v, q * Y[0], b * v,
            q * X[1], q * Y[1], 0.0,
            q1 * (X[0] - 1) + 1, q1 * Y[0], b,
            q * X[2], q * Y[2], 0.0,
            q1 * X[1], q1 * Y[1], 0.0,
            q2 * (X[0] - 1), q2 * Y[0], 0.0]


def wing_p1(p, u, v):
    X, Y = airfoil_p1(p["t"], u)
    return wing(p, X, Y, v)


def wing_p2(p, u, v):
    X, Y = airfoil_p2(p["t"], u)
    return wing(p, X, Y, v)


def monkey_saddle(p, u, v):
    """r = (u, v, u^3 - 3 u v^2)."""
    return [u, v, u * u * u - 3 * u * v * v,
            1.0, 0.0, 3 * u * u - 3 * v * v,
            0.0, 1.0, -6 * u * v,
            0.0, 0.0, 6 * u,
            0.0, 0.0, -6 * v,
            0.0, 0.0, -6 * u]


WING_PARAMS = {"t": 0.12, "span": 2.0, "sweep": 0.0, "p": 2.0}

# name -> (evaluator, own parameters with defaults, default domain)
SURFACES = {
    "wing_p1": (wing_p1, WING_PARAMS, (0.1, 1.0, 0.0, 1.0)),
    "wing_p2": (wing_p2, WING_PARAMS, (0.01, 1.0, 0.0, 1.0)),
    "monkey_saddle": (monkey_saddle, {}, (-1.0, 1.0, -1.0, 1.0)),
}


class Surface:
    """One served surface: its name in the session, formula, params, domain."""

    def __init__(self, name, builtin, params):
        if builtin not in SURFACES:
            raise ValueError("surface '%s': builtin '%s' has no Python formula here "
                             "(have: %s)" % (name, builtin, ", ".join(sorted(SURFACES))))
        fn, own, dom = SURFACES[builtin]
        self.name, self.fn = name, fn
        self.p = dict(own)
        dom = list(dom)
        self.scale = 1.0
        common = ("umin", "umax", "vmin", "vmax")
        for k, val in (params or {}).items():
            if k in own:
                self.p[k] = float(val)
            elif k in common:
                dom[common.index(k)] = float(val)
            elif k == "scale":
                self.scale = float(val)
            else:
                raise ValueError("surface '%s': unknown parameter '%s'" % (name, k))
        if builtin == "wing_p2" and not dom[0] > 0:
            raise ValueError("surface '%s': wing_p2 needs umin > 0" % name)
        self.domain = dom

    def eval_into(self, uv, out):
        """out (array 'd') += 18 doubles per (u,v) pair of uv (flat)."""
        fn, p, sc = self.fn, self.p, self.scale
        for k in range(0, len(uv), 2):
            o = fn(p, uv[k], uv[k + 1])
            if sc != 1:
                o = [x * sc for x in o]
            out.extend(o)


# ---------------------------------------------------------------------------
# The engine.

class Engine:
    def __init__(self, client, surfaces, quiet):
        self.cl, self.surfaces, self.quiet = client, surfaces, quiet
        self.evals = self.points = 0
        client.on_request = self.on_request

    def log(self, text):
        if not self.quiet:
            sys.stderr.write("esg_engine.py: %s\n" % text)

    def on_request(self, method, params, frames):
        """The daemon's eval: {surface, uv: [n, 2]} -> {out: [n, 18]}, as
        frames when uv came as frames."""
        if method != "eval":
            raise RpcError(-32601, "esg_engine.py serves only eval, not %s" % method)
        s = self.surfaces.get(params.get("surface"))
        if s is None:
            raise RpcError(-32003, "params.surface: this engine has no surface '%s'"
                           % params.get("surface"))
        uvj = params.get("uv")
        uv = get_array(uvj, frames, 2, "params.uv")
        out = array("d")
        s.eval_into(uv, out)
        self.evals += 1
        self.points += len(uv) // 2
        if isinstance(uvj, dict):
            o = Outgoing()
            return {"out": o.array(out, STRIDE)}, o.frames
        return {"out": [list(out[k:k + STRIDE]) for k in range(0, len(out), STRIDE)]}, ()

    def define_remote(self, s, transport):
        self.cl.call("surface.define", {"surface": {
            "name": s.name, "kind": "remote", "domain": s.domain, "transport": transport}})

    def send_lattice(self, s, nu, nv, chunk_rows=0):
        """Stream s on an nu x nv lattice over its domain, uniform, the last
        node exactly at the domain's end (as bin/esg-engine does), then commit."""
        d = s.domain
        u = [d[1] if i + 1 == nu else d[0] + (d[1] - d[0]) * i / (nu - 1) for i in range(nu)]
        v = [d[3] if j + 1 == nv else d[2] + (d[3] - d[2]) * j / (nv - 1) for j in range(nv)]
        o = Outgoing()
        ref_u, ref_v = o.array(array("d", u), 1), o.array(array("d", v), 1)
        self.cl.call("surface.define", {"surface": {
            "name": s.name, "kind": "lattice", "u": ref_u, "v": ref_v}}, o.frames)
        if not chunk_rows:
            chunk_rows = max(1, FRAME_CHUNK // (nu * LATTICE_STRIDE * 8))
        for j0 in range(0, nv, chunk_rows):
            rows = array("d")
            for j in range(j0, min(nv, j0 + chunk_rows)):
                uv = array("d")
                for ui in u:
                    uv.append(ui)
                    uv.append(v[j])
                d18 = array("d")
                s.eval_into(uv, d18)
                for k in range(0, len(d18), STRIDE):
                    rows.extend(d18[k:k + 9])            # r, ru, rv
                    rows.extend(d18[k + 12:k + 15])      # ruv
            o = Outgoing()
            ref = o.array(rows, LATTICE_STRIDE)
            self.cl.call("surface.stream", {"name": s.name, "j0": j0, "rows": ref}, o.frames)
        self.cl.call("surface.commit", {"name": s.name})


def write_session_file(path, session, token, server):
    tmp = "%s.tmp%d" % (path, os.getpid())
    with open(tmp, "w") as fp:
        json.dump({"session": session, "token": token, "server": server}, fp)
        fp.write("\n")
    os.rename(tmp, path)


def solve(engine, case, outdir, progress):
    """Define the case's patches and shared edges in the bound session,
    solve (answering eval requests meanwhile: same connection), fetch each
    patch's xyz and uv. Writes DIR/result.json (the solve result) and
    DIR/<patch>.xyz.f8, DIR/<patch>.uv.f8 (little-endian float64, nodes
    i-fastest, 3 resp. 2 per node). Returns the solve result."""
    cl = engine.cl
    for p in case["patches"]:
        cl.call("patch.define", {"patch": p})
    for e in case.get("shared_edges", []):
        cl.call("edge.share", e)
    t0 = time.time()

    def on_notify(method, params):
        if method == "progress" and progress:
            sys.stderr.write("esg_engine.py: iteration %d  residual %.3e  elapsed %.3fs\n"
                             % (params.get("iteration", 0), params.get("residual", 0.0),
                                params.get("elapsed", 0.0)))
    cl.on_notify = on_notify
    params = {"progress": bool(progress)}
    if "solver" in case:
        params["solver"] = case["solver"]
    res = cl.call("solve", params)
    wall = time.time() - t0
    os.makedirs(outdir, exist_ok=True)
    for p in case["patches"]:
        g = cl.call("grid.get", {"patch": p["name"], "fields": ["xyz", "uv"], "binary": True})
        n = g["I"] * g["J"]
        for key, cols in (("xyz", 3), ("uv", 2)):
            a = get_array(g[key], cl.last_frames, cols, "result." + key)
            if len(a) != n * cols:
                raise ValueError("grid.get %s: %d values, expected %d" % (key, len(a), n * cols))
            with open(os.path.join(outdir, "%s.%s.f8" % (p["name"], key)), "wb") as fp:
                fp.write(to_bytes(a))
    res["wall"] = wall
    res["engine_evals"] = engine.evals
    with open(os.path.join(outdir, "result.json"), "w") as fp:
        json.dump(res, fp, indent=1)
        fp.write("\n")
    engine.log("%s: %s in %d iterations (residual %.3g), %d eval requests; wrote %s"
               % (case.get("name"), "converged" if res.get("converged") else "NOT converged",
                  res.get("iterations", -1), res.get("residual", float("nan")),
                  engine.evals, outdir))
    return res


stop = []


def main(argv):
    ap = argparse.ArgumentParser(
        prog="esg_engine.py",
        description="Serve the surfaces of CASE.json, computed in Python, to an esgd session.",
        epilog="Exit status: 0 success, 1 failure, 2 usage error.")
    ap.add_argument("case", metavar="CASE.json",
                    help="case file; each builtin surface in it names the Python formula "
                         "(%s) served under the surface's name" % ", ".join(sorted(SURFACES)))
    ap.add_argument("--server", default="tcp://127.0.0.1:5570", help="daemon endpoint")
    ap.add_argument("--as", dest="kind", choices=("remote", "lattice"), default="remote")
    ap.add_argument("--lattice", default="201x101", metavar="NUxNV",
                    help="lattice nodes per surface (default 201x101)")
    ap.add_argument("--chunk-rows", type=int, default=0, help="lattice rows per surface.stream")
    ap.add_argument("--transport", choices=("binary", "json"), default="binary",
                    help="remote: how eval batches travel")
    ap.add_argument("--session", help="join this session (with --token)")
    ap.add_argument("--token")
    ap.add_argument("--session-file", metavar="FILE",
                    help="write {session, token, server} once the surfaces are defined "
                         "(for esg solve --session-file)")
    ap.add_argument("--solve", metavar="DIR",
                    help="then define the case's patches, solve on this connection and write "
                         "DIR/result.json and DIR/<patch>.xyz.f8, .uv.f8")
    ap.add_argument("--progress", action="store_true", help="--solve: print progress lines")
    ap.add_argument("--exit-after", type=float, default=0, metavar="S",
                    help="remote: exit after S seconds without a request")
    ap.add_argument("--timeout", type=float, default=30, metavar="S",
                    help="longest silence from the daemon during a call (default 30)")
    ap.add_argument("--quiet", "-q", action="store_true")
    ap.add_argument("--version", action="version",
                    version="esg_engine.py %s (protocol %s)" % (VERSION, PROTOCOL))
    a = ap.parse_args(argv)
    if bool(a.session) != bool(a.token):
        ap.error("--session and --token go together")
    try:
        nu, nv = (int(x) for x in a.lattice.split("x"))
        if nu < 2 or nv < 2:
            raise ValueError
    except ValueError:
        ap.error("--lattice must be NUxNV, each >= 2")

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda s, f: stop.append(s))
    try:
        with open(a.case) as fp:
            case = json.load(fp)
        surfaces = {}
        for s in case["surfaces"]:
            if s.get("kind", "builtin") != "builtin":
                raise ValueError("surface '%s': kind must be builtin in a case file" % s["name"])
            surfaces[s["name"]] = Surface(s["name"], s["builtin"], s.get("params"))
    except (OSError, ValueError, KeyError, TypeError) as e:
        sys.stderr.write("esg_engine.py: %s: %s\n" % (a.case, e))
        return 1

    cl = None
    try:
        cl = Client(a.server, a.timeout, "esg_engine.py")
        eng = Engine(cl, surfaces, a.quiet)
        if a.session:
            r = cl.call("session.resume", {"session": a.session, "token": a.token})
        else:
            r = cl.call("session.open", {})
        sid, tok = r["session"], r["token"]
        for s in surfaces.values():
            if a.kind == "lattice":
                eng.send_lattice(s, nu, nv, a.chunk_rows)
            else:
                eng.define_remote(s, a.transport)
            eng.log("session %s: surface '%s' served as %s%s" % (
                sid, s.name, a.kind, " (committed)" if a.kind == "lattice" else ""))
        if a.session_file:
            write_session_file(a.session_file, sid, tok, a.server)
        if a.solve:
            res = solve(eng, case, a.solve, a.progress)
            return 0 if res.get("converged") else 1
        if a.kind == "lattice":
            return 0
        last = time.time()
        while not stop:
            if cl.serve(0.25):
                last = time.time()
            elif a.exit_after > 0 and time.time() - last > a.exit_after:
                break
        eng.log("%d eval requests, %d points; stopping" % (eng.evals, eng.points))
        return 0
    except RpcError as e:
        sys.stderr.write("esg_engine.py: %s\n" % e)
        return 1
    except (OSError, ValueError, zmq.ZMQError) as e:
        sys.stderr.write("esg_engine.py: %s\n" % e)
        return 1
    finally:
        if cl:
            cl.close()


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
