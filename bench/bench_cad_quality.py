#!/usr/bin/python3
"""bench_cad_quality.py MODEL IxJ ESGDIR...: Gmsh's transfinite mesh of the
same faces at the same node counts, with its default smoothing and with 100
smoothing passes, beside ESG's grids (report.json of each ESGDIR), every
row measured here by the same code from node positions:

  max |angle - 90|  over every cell corner, degrees
  folded            cells with a corner whose n . (a x b) is zero or has the
                    sign opposite to most corners of its face (n: the CAD
                    surface's normal there; ESG: its report's count, same rule)
  area ratio        largest cell area / smallest, over all faces
  aspect            largest of (mean of two opposite sides / mean of the
                    other two), over all cells

Chordwise curves (the airfoil sections: root, crank, tip) get I nodes,
spanwise curves (leading and trailing edges) J, as `esg cad --dims IxJ`
gives wing.brep. Prints a table; never passes or fails."""
import json
import math
import sys


def cells_quality(quads):
    """quads: list of (p0, p1, p2, p3) corner points in order round the cell."""
    worst, amin, amax, asp = 0.0, math.inf, 0.0, 0.0
    for q in quads:
        for k in range(4):
            a = [q[(k + 1) % 4][m] - q[k][m] for m in range(3)]
            b = [q[(k + 3) % 4][m] - q[k][m] for m in range(3)]
            la, lb = math.sqrt(sum(x * x for x in a)), math.sqrt(sum(x * x for x in b))
            if la > 0 and lb > 0:
                c = sum(a[m] * b[m] for m in range(3)) / (la * lb)
                ang = math.degrees(math.acos(max(-1.0, min(1.0, c))))
                worst = max(worst, abs(ang - 90))
        d1 = [q[2][m] - q[0][m] for m in range(3)]
        d2 = [q[3][m] - q[1][m] for m in range(3)]
        cr = [d1[1] * d2[2] - d1[2] * d2[1], d1[2] * d2[0] - d1[0] * d2[2],
              d1[0] * d2[1] - d1[1] * d2[0]]
        area = 0.5 * math.sqrt(sum(x * x for x in cr))
        amin, amax = min(amin, area), max(amax, area)
        side = [math.dist(q[k], q[(k + 1) % 4]) for k in range(4)]
        s1, s2 = (side[0] + side[2]) / 2, (side[1] + side[3]) / 2
        if min(s1, s2) > 0:
            asp = max(asp, max(s1, s2) / min(s1, s2))
    return worst, amin, amax, asp


def esg_rows(d):
    rep = json.load(open(d + "/report.json"))
    quads, folded = [], 0
    for b in rep["blocks"]:
        I, J, x = b["I"], b["J"], b["xyz"]
        P = lambda i, j: tuple(x[3 * (i + I * j):3 * (i + I * j) + 3])
        for j in range(J - 1):
            for i in range(I - 1):
                quads.append((P(i, j), P(i + 1, j), P(i + 1, j + 1), P(i, j + 1)))
        folded += b["quality"]["folded"]
    return quads, folded


def gmsh_rows(model, ni, nj, smoothing):
    import gmsh
    gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.model.occ.importShapes(model)
    gmsh.model.occ.healShapes(sewFaces=True)
    gmsh.model.occ.synchronize()
    for (_, c) in gmsh.model.getEntities(1):
        x0, y0, z0, x1, y1, z1 = gmsh.model.getBoundingBox(1, c)
        span = (y1 - y0) > (x1 - x0)
        gmsh.model.mesh.setTransfiniteCurve(c, nj if span else ni)
    for (_, s) in gmsh.model.getEntities(2):
        gmsh.model.mesh.setTransfiniteSurface(s)
        gmsh.model.mesh.setRecombine(2, s)
    if smoothing is not None:
        gmsh.option.setNumber("Mesh.Smoothing", smoothing)
    gmsh.model.mesh.generate(2)
    quads, folded = [], 0
    for (_, s) in gmsh.model.getEntities(2):
        types, _, conn = gmsh.model.mesh.getElements(2, s)
        ntags, coords, par = gmsh.model.mesh.getNodes(2, s, includeBoundary=True)
        pos = {int(t): (coords[3 * k], coords[3 * k + 1], coords[3 * k + 2]) for k, t in enumerate(ntags)}
        uv = {int(t): (par[2 * k], par[2 * k + 1]) for k, t in enumerate(ntags)}
        signs = []
        face = []
        for ty, cn in zip(types, conn):
            if ty != 3:  # 4-node quadrangles only
                continue
            for e in range(len(cn) // 4):
                q = [int(t) for t in cn[4 * e:4 * e + 4]]
                pts = tuple(pos[t] for t in q)
                face.append(pts)
                cs = []
                for k in range(4):
                    a = [pts[(k + 1) % 4][m] - pts[k][m] for m in range(3)]
                    b = [pts[(k + 3) % 4][m] - pts[k][m] for m in range(3)]
                    cr = [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
                    n = gmsh.model.getNormal(s, list(uv[q[k]]))
                    cs.append(sum(cr[m] * n[m] for m in range(3)))
                signs.append(cs)
        pos_n = sum(1 for cs in signs for v in cs if v > 0)
        neg_n = sum(1 for cs in signs for v in cs if v < 0)
        major = 1 if pos_n >= neg_n else -1
        folded += sum(1 for cs in signs if any(v * major <= 0 for v in cs))
        quads += face
    gmsh.finalize()
    return quads, folded


def main(argv):
    if len(argv) < 4:
        print(__doc__)
        return 2
    model, dims, dirs = argv[1], argv[2], argv[3:]
    ni, nj = (int(x) for x in dims.split("x"))
    rows = []
    for label, sm in (("gmsh transfinite, default smoothing", None),
                      ("gmsh transfinite, 100 smoothing passes", 100)):
        q, f = gmsh_rows(model, ni, nj, sm)
        rows.append((label, q, f))
    for d in dirs:
        q, f = esg_rows(d)
        rows.append(("esg " + d.rstrip("/").split("/")[-1], q, f))
    print("%-44s %6s %10s %7s %10s %7s" % ("mesh (%s per face)" % dims, "cells", "max|a-90|",
                                          "folded", "area ratio", "aspect"))
    for label, q, f in rows:
        w, amin, amax, asp = cells_quality(q)
        print("%-44s %6d %10.2f %7d %10.2f %7.2f" % (label, len(q), w, f, amax / amin, asp))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
