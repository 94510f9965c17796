#!/usr/bin/python3
"""design_loop.py: a design loop over a geometry parameter, re-solved warm.

The wing of T2 (METHOD §8: x = u^2, a NACA section of thickness t, span 2)
is evaluated here in numpy and served to the daemon as a remote surface on
the session's own connection. Each step changes t, swaps the evaluator and
solves again: the daemon's surface is the same object, so the patch starts
from the last converged grid (warm) and needs fewer Newton iterations than
the cold first solve. A progress callback that returns True would cancel a
solve that has gone stale; the grid stays the last converged one.

    bin/esgd --bind ipc:///tmp/esg.sock --ready-file /tmp/esg.ready &
    /usr/bin/python3 client/python/examples/design_loop.py ipc:///tmp/esg.sock
"""

import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
import esg  # noqa: E402

NACA = (0.2969, -0.126, -0.3537, 0.2843, -0.1015)
SPAN = 2.0
DOMAIN = (0.1, 1.0, 0.0, 1.0)
PATCH = {"name": "wing", "surface": "wing", "dims": [33, 17],
         "edges": {"imin": {"u": 0.1}, "imax": {"u": 1}, "jmin": {"v": 0}, "jmax": {"v": 1}}}


def wing(t):
    """The T2 wing of thickness t: uv (n, 2) -> r, ru, rv, ruu, ruv, rvv (n, 18)."""
    n0, n1, n2, n3, n4 = NACA
    c = t / 0.2

    def evaluate(uv):
        u, v = uv[:, 0], uv[:, 1]
        out = np.zeros((len(u), 18))
        out[:, 0] = u * u                                              # x = u^2
        out[:, 1] = c * (n0 * u + n1 * u**2 + n2 * u**4 + n3 * u**6 + n4 * u**8)
        out[:, 2] = SPAN * v
        out[:, 3] = 2 * u                                              # ru
        out[:, 4] = c * (n0 + 2 * n1 * u + 4 * n2 * u**3 + 6 * n3 * u**5 + 8 * n4 * u**7)
        out[:, 8] = SPAN                                               # rv
        out[:, 9] = 2.0                                                # ruu
        out[:, 10] = c * (2 * n1 + 12 * n2 * u**2 + 30 * n3 * u**4 + 56 * n4 * u**6)
        return out
    return evaluate


def run(endpoint, thicknesses=(0.12, 0.13, 0.14, 0.15, 0.16), quiet=False):
    """Solve the wing for each thickness, warm from the previous one.
    Returns [(t, result, xyz)] with xyz of shape (J, I, 3)."""
    out = []
    with esg.Session.open(endpoint) as s:
        s.define_remote("wing", DOMAIN, wing(thicknesses[0]))
        s.define_patch(PATCH)
        for k, t in enumerate(thicknesses):
            if k:
                s.replace_evaluator("wing", wing(t))
            res = s.solve(progress=lambda p: False)
            g = s.grid("wing", ("xyz",))
            q = res["blocks"][0]["quality"]
            if not quiet:
                print("t = %.3f: %s in %d iterations (%s), largest cell area %.5f"
                      % (t, "converged" if res["converged"] else "NOT converged",
                         res["iterations"], "warm" if res["warm"] else "cold", q["area_max"]))
            out.append((t, res, g["xyz"]))
    return out


if __name__ == "__main__":
    run(sys.argv[1] if len(sys.argv) > 1 else "tcp://127.0.0.1:5570")
