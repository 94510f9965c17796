#!/usr/bin/python3
"""test_readers.py: the grid files of `esgd run` ($ESG_BIN, default ./bin)
opened by the readers grid users have: h5py (grid.cgns as HDF5), VTK 9's
vtkCGNSReader, vtkXMLMultiBlockDataReader (grid.vtm, appended raw, zlib and
ASCII), vtkMultiBlockPLOT3DReader with its auto-detect (binary grid.xyz)
and vtkPlot3DMetaReader (grid.p3d, ASCII and binary). Each reads back the
same doubles as report.json holds, bit for bit. Cases: the split saddle (4
blocks, floating interfaces) and T9 (wing and fuselage). Run from the top
directory (make test does); python3-h5py and python3-vtk9 come from
scripts/deps.sh."""

import json
import os
import shutil
import subprocess
import tempfile
import unittest

import h5py
import numpy as np
from vtkmodules.util.numpy_support import vtk_to_numpy
from vtkmodules.vtkIOCGNSReader import vtkCGNSReader
from vtkmodules.vtkIOParallel import vtkMultiBlockPLOT3DReader, vtkPlot3DMetaReader
from vtkmodules.vtkIOXML import vtkXMLMultiBlockDataReader

TOP = os.getcwd()
BIN = os.environ.get("ESG_BIN") or os.path.join(TOP, "bin")
CASES = ("split-saddle", "t9")


def leaves(mb):
    """The datasets of a (nested) vtkMultiBlockDataSet, in order."""
    out = []
    for k in range(mb.GetNumberOfBlocks()):
        b = mb.GetBlock(k)
        if b is None:
            continue
        if b.IsA("vtkMultiBlockDataSet"):
            out.extend(leaves(b))
        else:
            out.append(b)
    return out


class Readers(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.mkdtemp(prefix="esg_test_readers_")
        cls.out = {}
        for case in CASES:
            for fmt in ("binary", "ascii", "zlib"):
                d = os.path.join(cls.tmp, "%s-%s" % (case, fmt))
                subprocess.run([os.path.join(BIN, "esgd"), "run", "examples/%s.json" % case,
                                "--out", d, "--format", fmt, "--quiet"], check=True, timeout=300)
                cls.out[case, fmt] = d
        cls.report = {}
        for case in CASES:
            with open(os.path.join(cls.out[case, "binary"], "report.json")) as fp:
                cls.report[case] = json.load(fp)

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def blocks(self, case):
        """name -> (I, J, xyz (n, 3), uv (n, 2), f, g) from report.json."""
        out = {}
        for b in self.report[case]["blocks"]:
            n = b["I"] * b["J"]
            out[b["name"]] = (b["I"], b["J"], np.array(b["xyz"]).reshape(n, 3),
                              np.array(b["uv"]).reshape(n, 2), np.array(b["f"]),
                              np.array(b["g"]))
        return out

    def test_cgns_h5py(self):
        for case in CASES:
            with h5py.File(os.path.join(self.out[case, "binary"], "grid.cgns"), "r") as f:
                self.assertIn("Base", f)
                base = f["Base"]
                ref = self.blocks(case)
                zones = [k for k in base if base[k].attrs.get("label", b"") == b"Zone_t"]
                fams = [k for k in base if base[k].attrs.get("label", b"") == b"Family_t"]
                self.assertEqual(len(zones), len(ref))
                self.assertEqual(len(fams), len(ref))
                for z in zones:
                    zone = base[z]
                    name = bytes(zone["ESGPatchName"][" data"][()]).decode()
                    I, J, xyz, uv, fv, gv = ref[name]
                    gc = zone["GridCoordinates"]
                    for d, c in enumerate("XYZ"):
                        a = gc["Coordinate" + c][" data"][()].ravel()
                        self.assertTrue(np.array_equal(a, xyz[:, d]), "%s %s" % (z, c))
                    sol = zone["FlowSolution"]
                    # SIDS: no GridLocation node means Vertex
                    if "GridLocation" in sol:
                        loc = bytes(sol["GridLocation"][" data"][()]).decode()
                        self.assertEqual(loc, "Vertex")
                    for key, want in (("f", fv), ("g", gv), ("u", uv[:, 0]), ("v", uv[:, 1])):
                        self.assertTrue(np.array_equal(sol[key][" data"][()].ravel(), want),
                                        "%s FlowSolution %s" % (z, key))
                    fam = bytes(zone["FamilyName"][" data"][()]).decode()
                    self.assertIn(fam, fams)

    def test_cgns_vtk_reader(self):
        for case in CASES:
            r = vtkCGNSReader()
            r.SetFileName(os.path.join(self.out[case, "binary"], "grid.cgns"))
            r.UpdateInformation()
            r.EnableAllPointArrays()
            r.Update()
            grids = leaves(r.GetOutput())
            ref = self.blocks(case)
            self.assertEqual(len(grids), len(ref))
            used = set()
            for g in grids:
                pts = vtk_to_numpy(g.GetPoints().GetData())
                pd = g.GetPointData()
                f = vtk_to_numpy(pd.GetArray("f"))
                # match the block by its coordinates (VTK names zones, not patches)
                match = [n for n, b in ref.items() if b[2].shape == pts.shape and
                         np.array_equal(b[2], pts)]
                self.assertEqual(len(match), 1, "%s: a VTK block matches no patch" % case)
                I, J, xyz, uv, fv, gv = ref[match[0]]
                used.add(match[0])
                self.assertTrue(np.array_equal(f, fv))
                self.assertTrue(np.array_equal(vtk_to_numpy(pd.GetArray("u")), uv[:, 0]))
                self.assertTrue(np.array_equal(vtk_to_numpy(pd.GetArray("g")), gv))
            self.assertEqual(used, set(ref))

    def test_vtm_every_encoding(self):
        for case in CASES:
            ref = self.blocks(case)
            sizes = {}
            for fmt in ("binary", "zlib", "ascii"):
                path = os.path.join(self.out[case, fmt], "grid.vtm")
                r = vtkXMLMultiBlockDataReader()
                r.SetFileName(path)
                r.Update()
                grids = leaves(r.GetOutput())
                self.assertEqual(len(grids), len(ref))
                for g, (name, (I, J, xyz, uv, fv, gv)) in zip(grids, ref.items()):
                    dims = [0, 0, 0]
                    g.GetDimensions(dims)
                    self.assertEqual(dims, [I, J, 1])
                    self.assertTrue(np.array_equal(vtk_to_numpy(g.GetPoints().GetData()), xyz),
                                    "%s %s %s: points" % (case, fmt, name))
                    pd = g.GetPointData()
                    for key, want in (("u", uv[:, 0]), ("v", uv[:, 1]), ("f", fv), ("g", gv)):
                        self.assertTrue(np.array_equal(vtk_to_numpy(pd.GetArray(key)), want),
                                        "%s %s %s: %s" % (case, fmt, name, key))
                d = self.out[case, fmt]
                sizes[fmt] = sum(os.path.getsize(os.path.join(d, x)) for x in os.listdir(d)
                                 if x.endswith(".vts"))
            self.assertLess(sizes["binary"] * 2, sizes["ascii"])
            self.assertLess(sizes["zlib"], sizes["binary"])

    def plot3d_blocks(self, r):
        r.Update()
        return [vtk_to_numpy(g.GetPoints().GetData()) for g in leaves(r.GetOutput())]

    def test_plot3d_autodetect_and_meta(self):
        for case in CASES:
            ref = [b[2] for b in self.blocks(case).values()]
            # ParaView's default: auto-detect, on the binary file
            r = vtkMultiBlockPLOT3DReader()
            r.SetFileName(os.path.join(self.out[case, "binary"], "grid.xyz"))
            r.AutoDetectFormatOn()
            got = self.plot3d_blocks(r)
            self.assertEqual(len(got), len(ref))
            for a, b in zip(got, ref):
                self.assertTrue(np.array_equal(a, b), "%s: auto-detected Plot3D" % case)
            # the meta file, for both forms (ASCII cannot be auto-detected)
            for fmt in ("binary", "ascii"):
                m = vtkPlot3DMetaReader()
                m.SetFileName(os.path.join(self.out[case, fmt], "grid.p3d"))
                m.Update()
                got = [vtk_to_numpy(g.GetPoints().GetData()) for g in leaves(m.GetOutput())]
                self.assertEqual(len(got), len(ref), "%s %s: grid.p3d" % (case, fmt))
                for a, b in zip(got, ref):
                    self.assertTrue(np.array_equal(a, b), "%s %s: grid.p3d" % (case, fmt))


if __name__ == "__main__":
    unittest.main(verbosity=2)
