"""esg: a Python client of esgd, the elliptic surface grid server.

esg.Session      a daemon session: surfaces (builtin, lattice, remote served
                 from Python), patches, shared edges, solve with a progress
                 callback that can cancel, grids as numpy arrays, export
esg.Client       the bare JSON-RPC connection (pyzmq; no numpy)
esg.RpcError     an error reply (code, message, data); esg.Cancelled (-32007)

proto/PROTOCOL.md is the protocol; client/python/README.md the guide.
"""

from .wire import PROTOCOL, Cancelled, Client, RpcError  # noqa: F401



def __getattr__(name):
    # esg.Session needs numpy; an engine importing esg.wire does not.
    if name == "Session":
        from .session import Session
        return Session
    raise AttributeError("module 'esg' has no attribute %r" % name)


__all__ = ["PROTOCOL", "Cancelled", "Client", "RpcError", "Session"]
