#!/usr/bin/python3
"""test_esg.py: the Python client package (client/python/esg) against a real
bin/esgd ($ESG_BIN, default ./bin) on an ipc:// endpoint in a temporary
directory: a builtin solve equal to `esgd run`'s grid.xyz bit for bit,
progress records and a cancel that keeps the last grid, a remote surface
served from numpy (the design loop: warm re-solves, the grid of the builtin
at the last thickness), a lattice streamed from numpy, export, errors, and
client/python/README.md's quick-start pasted into sh. Run from the top
directory (make test does)."""

import json
import os
import re
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import time
import unittest

import numpy as np

TOP = os.getcwd()
HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, ".."))
sys.path.insert(0, os.path.join(HERE, "..", "examples"))
import esg  # noqa: E402
import design_loop  # noqa: E402

BIN = os.environ.get("ESG_BIN") or os.path.join(TOP, "bin")
PYTHON = "/usr/bin/python3"


def wait_file(path, seconds):
    end = time.time() + seconds
    while time.time() < end:
        if os.path.exists(path) and os.path.getsize(path) > 0:
            return True
        time.sleep(0.05)
    return False


def read_plot3d(path):
    """Blocks [(I, J, xyz (J, I, 3))] of a binary grid.xyz (GRIDFILES.md)."""
    with open(path, "rb") as fp:
        b = fp.read()
    nb = struct.unpack_from("<i", b, 4)[0]
    dims = struct.unpack_from("<%di" % (3 * nb), b, 16)
    off = 20 + 12 * nb
    out = []
    for k in range(nb):
        I, J = dims[3 * k], dims[3 * k + 1]
        n = I * J
        a = np.frombuffer(b, "<f8", 3 * n, off + 4)
        out.append((I, J, np.stack([a[:n], a[n:2 * n], a[2 * n:]], axis=1).reshape(J, I, 3)))
        off += 8 + 24 * n
    return out


def load(path):
    with open(path) as fp:
        return json.load(fp)


class Daemon(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.mkdtemp(prefix="esg_test_py_")
        cls.export = os.path.join(cls.tmp, "export")
        os.mkdir(cls.export)
        cls.ep = "ipc://%s/esgd.sock" % cls.tmp
        ready = os.path.join(cls.tmp, "ready")
        cls.log = open(os.path.join(cls.tmp, "esgd.log"), "w")
        cls.proc = subprocess.Popen([os.path.join(BIN, "esgd"), "--bind", cls.ep, "--ready-file",
                                     ready, "--export-dir", cls.export, "--threads", "2",
                                     "--quiet"], stdout=cls.log, stderr=cls.log)
        if not wait_file(ready, 20):
            cls.proc.kill()
            raise RuntimeError("esgd wrote no ready file")

    @classmethod
    def tearDownClass(cls):
        cls.proc.send_signal(signal.SIGTERM)
        try:
            rc = cls.proc.wait(10)
        except subprocess.TimeoutExpired:
            cls.proc.kill()
            rc = -1
        cls.log.close()
        shutil.rmtree(cls.tmp, ignore_errors=True)
        assert rc == 0, "esgd exited %s" % rc

    def esgd_run(self, case_path, name):
        out = os.path.join(self.tmp, name)
        subprocess.run([os.path.join(BIN, "esgd"), "run", case_path, "--out", out, "--quiet"],
                       check=True, timeout=120)
        return read_plot3d(os.path.join(out, "grid.xyz"))

    def test_builtin_solve_equals_esgd_run(self):
        case = load("examples/t2-p1.json")
        with esg.Session.open(self.ep) as s:
            s.send_case(case)
            res = s.solve(solver=case["solver"])
            self.assertTrue(res["converged"])
            g = s.grid("wing")
            self.assertTrue(g["current"])
            self.assertEqual(g["xyz"].shape, (17, 33, 3))
            self.assertEqual(g["uv"].shape, (17, 33, 2))
            self.assertEqual(g["f"].shape, (17, 33))
            # node (i, j) at [j, i]: imin is u = 0.1, jmax is v = 1
            self.assertTrue(np.all(g["uv"][:, 0, 0] == 0.1))
            self.assertTrue(np.all(g["uv"][-1, :, 1] == 1.0))
            (I, J, xyz), = self.esgd_run("examples/t2-p1.json", "run-t2")
            self.assertEqual((I, J), (33, 17))
            self.assertTrue(np.array_equal(g["xyz"], xyz), "grid.get differs from esgd run")
            rep = s.report("t2-p1")
            self.assertEqual(rep["blocks"][0]["name"], "wing")

    def test_progress_and_cancel_keep_the_grid(self):
        case = load("examples/t2-p1.json")
        with esg.Session.open(self.ep) as s:
            s.send_case(case)
            s.solve()
            good = s.grid("wing")["xyz"]
            # 129 x 65 from the converged 33 x 17 grid, warm; the progress
            # callback cancels at its third record.
            self.assertTrue(s.update_patch("wing", dims=[129, 65])["warm"])
            seen = []

            def progress(p):
                seen.append(p)
                return len(seen) == 3
            with self.assertRaises(esg.Cancelled):
                s.solve(progress=progress)
            self.assertGreaterEqual(len(seen), 3)
            self.assertLessEqual(len(seen), 4)
            for p in seen:
                for key in ("level", "levels", "iteration", "iterations_total", "fraction",
                            "residual"):
                    self.assertIn(key, p)
                self.assertNotIn("frozen", p)   # no automatic control
            g = s.grid("wing")
            self.assertFalse(g["current"])
            self.assertTrue(np.array_equal(g["xyz"], good), "the cancel lost the last grid")
            st = s.status()["session"]["patches"][0]
            self.assertTrue(st["warm"])
            # and the solve runs to the end from the warm start
            fr = []
            res = s.solve(progress=lambda p: fr.append(p["fraction"]))
            self.assertTrue(res["converged"] and res["warm"])
            self.assertEqual(fr, sorted(fr))
            self.assertEqual(fr[-1], 1.0)
            self.assertEqual(s.grid("wing")["xyz"].shape, (65, 129, 3))

    def test_design_loop_remote_numpy(self):
        ts = (0.12, 0.14, 0.16)
        runs = design_loop.run(self.ep, ts, quiet=True)
        cold = runs[0][1]["iterations"]
        self.assertFalse(runs[0][1]["warm"])
        for t, res, xyz in runs[1:]:
            self.assertTrue(res["converged"] and res["warm"])
            self.assertLess(res["iterations"], cold)
        # the last grid is the builtin wing's at t = 0.16, to the tolerance
        case = load("examples/t2-p1.json")
        case["surfaces"][0]["params"]["t"] = ts[-1]
        path = os.path.join(self.tmp, "t16.json")
        with open(path, "w") as fp:
            json.dump(case, fp)
        (I, J, ref), = self.esgd_run(path, "run-t16")
        err = np.max(np.abs(runs[-1][2] - ref))
        self.assertLess(err, 1e-8, "design loop grid vs builtin: %g" % err)

    def test_lattice_from_numpy(self):
        ev = design_loop.wing(0.12)
        u = np.linspace(0.1, 1.0, 201)
        v = np.linspace(0.0, 1.0, 101)
        uu, vv = np.meshgrid(u, v)          # (nv, nu): row j = v[j]
        d = ev(np.stack([uu.ravel(), vv.ravel()], axis=1)).reshape(101, 201, 18)
        with esg.Session.open(self.ep) as s:
            r = s.stream_lattice("wing", u, v, d[..., 0:3], d[..., 3:6], d[..., 6:9],
                                 d[..., 12:15])
            self.assertEqual(r["domain"], [0.1, 1.0, 0.0, 1.0])
            s.define_patch(design_loop.PATCH)
            self.assertTrue(s.solve()["converged"])
            xyz = s.grid("wing", ("xyz",))["xyz"]
        (I, J, ref), = self.esgd_run("examples/t2-p1.json", "run-t2-lat")
        err = np.max(np.abs(xyz - ref))
        self.assertLess(err, 1e-9, "lattice grid vs builtin: %g" % err)

    def test_export_and_errors(self):
        with esg.Session.open(self.ep) as s:
            s.send_case(load("examples/t2-p1.json"))
            with self.assertRaises(esg.RpcError) as e:
                s.define_patch({"name": "bad", "surface": "wing", "dims": [2, 17],
                                "edges": design_loop.PATCH["edges"]})
            self.assertEqual(e.exception.code, -32602)
            self.assertIn("dims[0]", e.exception.message)
            with self.assertRaises(esg.RpcError) as e:
                s.grid("wing")
            self.assertEqual(e.exception.code, -32015)
            s.solve()
            r = s.export("plot3d", "py.xyz")
            self.assertEqual(r["blocks"], 1)
            size = os.path.getsize(os.path.join(self.export, "py.xyz"))
            self.assertEqual(size, 12 + (8 + 12) + (8 + 24 * 33 * 17))
            with self.assertRaises(esg.RpcError) as e:
                s.export("plot3d", "../escape.xyz")
            self.assertEqual(e.exception.code, -32012)

    def test_readme_quickstart_pasted(self):
        """The quick-start of client/python/README.md, pasted into sh with the
        socket and files moved into a temporary directory."""
        with open(os.path.join(HERE, "..", "README.md")) as fp:
            text = fp.read()
        m = re.search(r"## Quick start\n.*?```sh\n(.*?)```", text, re.S)
        self.assertIsNotNone(m, "README.md has no quick-start block")
        script = m.group(1).replace("/tmp/esg", os.path.join(self.tmp, "qs"))
        script = re.sub(r"(?<![/\w])bin/", BIN + "/", script)
        env = dict(os.environ, PATH="/usr/bin:/bin")
        # its own process group, so that nothing it started outlives it
        p = subprocess.Popen(["sh", "-e", "-c", script], cwd=TOP, env=env,
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                             start_new_session=True)
        try:
            out, _ = p.communicate(timeout=120)
        except subprocess.TimeoutExpired:
            out = "(timed out)"
        finally:
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            p.wait()
        self.assertEqual(p.returncode, 0, out)
        grid = os.path.join(self.tmp, "qs-t2", "grid.xyz")
        self.assertTrue(os.path.exists(grid), out)
        (I, J, xyz), = read_plot3d(grid)
        (I2, J2, ref), = self.esgd_run("examples/t2-p1.json", "run-qs")
        self.assertTrue(np.array_equal(xyz, ref))
        self.assertIn("(warm)", out)


if __name__ == "__main__":
    unittest.main(verbosity=2)
