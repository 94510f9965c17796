"""esg.session: a daemon session from Python, grids as numpy arrays.

    import esg
    with esg.Session.open("ipc:///tmp/esg.sock") as s:
        s.define_surface({"name": "wing", "kind": "builtin", "builtin": "wing_p1"})
        s.define_patch({"name": "wing", "surface": "wing", "dims": [33, 17],
                        "edges": {"imin": {"u": 0.1}, "imax": {"u": 1},
                                  "jmin": {"v": 0}, "jmax": {"v": 1}}})
        res = s.solve(progress=lambda p: print(p["fraction"]))
        xyz = s.grid("wing")["xyz"]          # shape (J, I, 3): xyz[j, i]

A surface evaluated in Python (`define_remote`) is served on the session's
own connection while a solve runs: the daemon's eval requests reach the
function given, which maps a (n, 2) array of (u, v) to a (n, 18) array of
r, ru, rv, ruu, ruv, rvv (proto/PROTOCOL.md, "RPC: engine callbacks").
"""

import json

import numpy as np

from .wire import Client, Outgoing, RpcError, get_array

STRIDE = 18


def _f8(a, cols):
    """A C-contiguous little-endian float64 copy of a, as (n, cols)."""
    a = np.ascontiguousarray(np.asarray(a, dtype="<f8")).reshape(-1, cols)
    if not np.all(np.isfinite(a)):
        raise ValueError("non-finite value in an array sent to the daemon")
    return a


class Session:
    """One daemon session, bound to this connection (caller closes it).

    Every method raises esg.RpcError with the daemon's code and message on
    an error reply (esg.Cancelled for a cancelled solve)."""

    def __init__(self, client, session, token, owned=True):
        self.client, self.id, self.token = client, session, token
        self._owned = owned
        self._surfaces = {}               # remote surface name -> evaluator
        self.evals = 0                    # eval requests answered
        client.on_request = self._on_request

    # -- opening and closing ------------------------------------------------

    @classmethod
    def open(cls, endpoint, timeout=30.0, name="esg-python"):
        """Connect (hello) and open a new session."""
        cl = Client(endpoint, timeout, name)
        try:
            r = cl.call("session.open", {})
        except Exception:
            cl.close()
            raise
        return cls(cl, r["session"], r["token"])

    @classmethod
    def resume(cls, endpoint, session, token, timeout=30.0, name="esg-python"):
        """Connect and bind to an existing session (an engine's)."""
        cl = Client(endpoint, timeout, name)
        try:
            cl.call("session.resume", {"session": session, "token": token})
        except Exception:
            cl.close()
            raise
        return cls(cl, session, token, owned=False)

    @classmethod
    def from_file(cls, path, endpoint=None, timeout=30.0):
        """Resume the session of a --session-file ({session, token, server})."""
        with open(path) as fp:
            d = json.load(fp)
        return cls.resume(endpoint or d["server"], d["session"], d["token"], timeout)

    def close(self, end_session=None):
        """Close the connection; the session too when this object opened it
        (end_session=True/False overrides)."""
        if self.client is None:
            return
        try:
            if self._owned if end_session is None else end_session:
                self.client.call("session.close", {})
        except RpcError:
            pass
        finally:
            self.client.close()
            self.client = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def call(self, method, params=None, frames=()):
        """Any method of PROTOCOL.md; returns its result object."""
        return self.client.call(method, params, frames)

    # -- objects --------------------------------------------------------------

    def define_surface(self, surface):
        """surface.define with a builtin (or lattice/remote) object as in
        case files; returns the result (name, kind, ready, domain)."""
        return self.call("surface.define", {"surface": surface})

    def define_remote(self, name, domain, evaluate, transport="binary"):
        """A surface evaluated here: evaluate(uv) with uv a (n, 2) float64
        array returns an (n, 18) array (r, ru, rv, ruu, ruv, rvv per
        point). Defining the same name and domain again re-binds it, and
        replace_evaluator swaps the function without telling the daemon."""
        domain = [float(x) for x in domain]
        r = self.call("surface.define", {"surface": {
            "name": name, "kind": "remote", "domain": domain, "transport": transport}})
        self._surfaces[name] = evaluate
        return r

    def replace_evaluator(self, name, evaluate):
        """Serve remote surface `name` by a new function from now on (a
        geometry parameter changed). The daemon sees the same surface: patches
        on it keep their converged grids as warm starts."""
        if name not in self._surfaces:
            raise KeyError("no remote surface '%s' served by this session" % name)
        self._surfaces[name] = evaluate

    def stream_lattice(self, name, u, v, r, ru, rv, ruv, chunk_rows=0):
        """surface.define kind lattice + surface.stream + surface.commit:
        u (nu,), v (nv,) strictly increasing; r, ru, rv, ruv arrays of shape
        (nv, nu, 3) (row j = v[j], u fastest). Returns commit's result."""
        u, v = _f8(u, 1).ravel(), _f8(v, 1).ravel()
        nu, nv = len(u), len(v)
        rows = np.concatenate([_f8(a, 3).reshape(nv, nu, 3) for a in (r, ru, rv, ruv)], axis=2)
        o = Outgoing()
        ref_u, ref_v = o.array(u, 1), o.array(v, 1)
        self.call("surface.define", {"surface": {"name": name, "kind": "lattice",
                                                 "u": ref_u, "v": ref_v}}, o.frames)
        if not chunk_rows:
            chunk_rows = max(1, (1 << 20) // (nu * 12 * 8))
        for j0 in range(0, nv, chunk_rows):
            o = Outgoing()
            ref = o.array(np.ascontiguousarray(rows[j0:j0 + chunk_rows]).reshape(-1, 12), 12)
            self.call("surface.stream", {"name": name, "j0": j0, "rows": ref}, o.frames)
        return self.call("surface.commit", {"name": name})

    def define_patch(self, patch):
        """patch.define with a patch object as in case files."""
        return self.call("patch.define", {"patch": patch})

    def update_patch(self, name, **members):
        """patch.update: each keyword (dims=[I, J], control={...}, edges=...)
        replaces that member; returns {name, I, J, warm}."""
        return self.call("patch.update", {"name": name, "patch": members})

    def share_edge(self, a, b, **opts):
        """edge.share: a, b as (patch, side) pairs; opts reversed, weights,
        kind."""
        p = {"a": {"patch": a[0], "edge": a[1]}, "b": {"patch": b[0], "edge": b[1]}}
        p.update(opts)
        return self.call("edge.share", p)

    def send_case(self, case):
        """Every surface, patch and shared edge of a case object (a dict as
        read from a case file) that the session does not hold yet; patches
        it holds are updated (warm)."""
        st = self.status().get("session", {})
        have_s = {x["name"] for x in st.get("surfaces", [])}
        have_p = {x["name"] for x in st.get("patches", [])}
        for s in case.get("surfaces", []):
            if s["name"] not in have_s:
                if s.get("kind", "builtin") != "builtin":
                    raise ValueError("surface '%s': a %s surface comes from its engine"
                                     % (s["name"], s.get("kind")))
                self.define_surface(s)
        for p in case.get("patches", []):
            if p["name"] in have_p:
                self.call("patch.update", {"name": p["name"], "patch": p})
            else:
                self.define_patch(p)
        for e in case.get("shared_edges", []):
            if e["a"]["patch"] in have_p and e["b"]["patch"] in have_p:
                continue
            self.call("edge.share", e)

    def status(self):
        return self.call("status", {})

    # -- solving --------------------------------------------------------------

    def solve(self, patches=None, solver=None, progress=None, keep_iterate=False):
        """Solve the session's patches (or those named) and return the
        result (converged, iterations, residual, levels, warm, blocks...).

        progress(p) is called with each progress notification's params
        (level, levels, iteration, iterations_total, fraction, residual,
        ...); when it returns True the solve is cancelled and esg.Cancelled
        raised. The patches then keep their grids as they were, unless
        keep_iterate (the cancelled iterate is the next solve's start)."""
        params = {"progress": progress is not None}
        if patches is not None:
            params["patches"] = list(patches)
        if solver is not None:
            params["solver"] = solver
        if keep_iterate:
            params["keep_iterate"] = True
        cancelled = []

        def on_notify(method, p):
            if method != "progress" or progress is None or cancelled:
                return
            if p.get("job") and progress(p):
                cancelled.append(p["job"])
                self.client.request("cancel", {"job": p["job"]})

        self.client.on_notify = on_notify
        try:
            return self.call("solve", params)
        finally:
            self.client.on_notify = None

    def grid(self, patch, fields=("xyz", "uv", "f", "g")):
        """grid.get of one patch: a dict with I, J, current and each field as
        a numpy array of shape (J, I, 3) for xyz, (J, I, 2) for uv, (J, I)
        for f and g (node (i, j) at [j, i]); "quality" as the daemon's
        object."""
        fields = list(fields)
        g = self.call("grid.get", {"patch": patch, "fields": fields, "binary": True})
        frames = self.client.last_frames
        I, J = g["I"], g["J"]
        out = {"I": I, "J": J, "current": g.get("current", True)}
        for key, cols in (("xyz", 3), ("uv", 2), ("f", 1), ("g", 1)):
            if key in g:
                a = np.frombuffer(get_array(g[key], frames, cols, "result." + key).tobytes(),
                                  dtype="<f8").copy()
                if a.size != I * J * cols:
                    raise RpcError(-1, "grid.get %s: %d values for %d x %d nodes"
                                   % (key, a.size, I, J))
                out[key] = a.reshape((J, I, cols) if cols > 1 else (J, I))
        if "quality" in g:
            out["quality"] = g["quality"]
        return out

    def report(self, case=None):
        """The report object of the session's last solve (PROTOCOL.md,
        "Reports")."""
        p = {"format": "report"}
        if case:
            p["case"] = case
        return self.call("grid.get", p)

    def export(self, format, path, **opts):
        """export: format plot3d, plot3d-ascii, vtk, vtk-ascii, cgns, png, svg;
        path relative to the daemon's --export-dir."""
        p = {"format": format, "path": path}
        p.update(opts)
        return self.call("export", p)

    # -- eval requests of remote surfaces ------------------------------------

    def _on_request(self, method, params, frames):
        if method != "eval":
            raise RpcError(-32601, "this client serves only eval, not %s" % method)
        fn = self._surfaces.get(params.get("surface"))
        if fn is None:
            raise RpcError(-32003, "params.surface: no surface '%s' here" % params.get("surface"))
        uvj = params.get("uv")
        uv = np.frombuffer(get_array(uvj, frames, 2, "params.uv").tobytes(),
                           dtype="<f8").reshape(-1, 2)
        out = _f8(fn(uv), STRIDE)
        if out.shape[0] != uv.shape[0]:
            raise ValueError("the evaluator returned %d rows for %d points"
                             % (out.shape[0], uv.shape[0]))
        self.evals += 1
        if isinstance(uvj, dict):
            o = Outgoing()
            return {"out": o.array(out, STRIDE)}, o.frames
        return {"out": out.tolist()}, ()
