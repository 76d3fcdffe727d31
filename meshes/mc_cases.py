#!/usr/bin/env python3
"""Derives the marching-cubes case table of isosurface.dpp from VTK.

For each of the 256 cases (bit v set: corner v at or above the value, corners
in VTK's order (0,0,0) (1,0,0) (1,1,0) (0,1,0) (0,0,1) (1,0,1) (1,1,1) (0,1,1)
as (x, y, z)), VTK's vtkFlyingEdges3D contours one cell of 0s and 1s at 0.5;
each output point lies at the middle of the edge it was made on, which names
the edge, so the triangles come back as edges, in VTK's order and winding.
Edges are numbered by the grid point that owns them and their axis:
edge = 4 * axis + o0 + 2 * o1, where o0, o1 are the owner's offsets along the
other two axes in increasing axis order (x-edges: y, z; y-edges: x, z;
z-edges: x, y).

usage: meshes/mc_cases.py            prints the table as isosurface.dpp holds it
       meshes/mc_cases.py --check F  exits 1 unless F holds this table
Needs VTK's Python modules (Debian: python3-vtk9).
"""
import re
import sys

import numpy as np
from vtkmodules.util import numpy_support
from vtkmodules.vtkCommonDataModel import vtkImageData
from vtkmodules.vtkFiltersCore import vtkFlyingEdges3D, vtkMarchingCubes

CORNERS = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)]


def edge_at(midpoint):
    doubled = [int(round(2 * c)) for c in midpoint]
    axis = [a for a in range(3) if doubled[a] == 1]
    assert len(axis) == 1, midpoint
    a = axis[0]
    o = [doubled[b] // 2 for b in range(3) if b != a]
    return 4 * a + o[0] + 2 * o[1]


def cases(filter_class):
    table = []
    for case in range(256):
        image = vtkImageData()
        image.SetDimensions(2, 2, 2)
        s = np.zeros(8, np.float32)
        for v, (x, y, z) in enumerate(CORNERS):
            if case >> v & 1:
                s[x + 2 * y + 4 * z] = 1.0
        image.GetPointData().SetScalars(numpy_support.numpy_to_vtk(s, deep=1))
        f = filter_class()
        f.SetInputData(image)
        f.SetValue(0, 0.5)
        f.Update()
        out = f.GetOutput()
        tris = []
        if out.GetNumberOfPoints():
            pts = numpy_support.vtk_to_numpy(out.GetPoints().GetData())
            for t in range(out.GetNumberOfCells()):
                ids = out.GetCell(t).GetPointIds()
                tris.append(tuple(edge_at(pts[ids.GetId(q)]) for q in range(3)))
        table.append(tris)
    return table


def dpp_text(table):
    """NTRI[case] triangles; TRI[case] their edges, 4 bits each, triangle r in bits 12r .. 12r + 11."""
    counts = [str(len(t)) for t in table]
    words = []
    for tris in table:
        w = 0
        for r, tri in enumerate(tris):
            for q, e in enumerate(tri):
                w |= e << (12 * r + 4 * q)
        words.append("0x%xi64" % w)
    lines = ["const NTRI: [256]i32 = ["]
    for row in range(0, 256, 32):
        lines.append("    " + ", ".join(counts[row:row + 32]) + ("," if row + 32 < 256 else ""))
    lines += ["]", "const TRI: [256]i64 = ["]
    for row in range(0, 256, 8):
        lines.append("    " + ", ".join(words[row:row + 8]) + ("," if row + 8 < 256 else ""))
    lines.append("]")
    return "\n".join(lines) + "\n"


def main():
    table = cases(vtkFlyingEdges3D)
    if table != cases(vtkMarchingCubes):
        sys.exit("mc_cases: vtkFlyingEdges3D and vtkMarchingCubes disagree on a case")
    text = dpp_text(table)
    if len(sys.argv) == 3 and sys.argv[1] == "--check":
        src = open(sys.argv[2]).read()
        if text not in src:
            sys.exit("mc_cases: %s does not hold VTK's case table (run meshes/mc_cases.py)" % sys.argv[2])
        print("mc_cases: %s holds VTK's 256 cases (%d triangles)" % (sys.argv[2], sum(map(len, table))))
    elif len(sys.argv) == 1:
        sys.stdout.write(text)
    else:
        sys.exit(__doc__)


if __name__ == "__main__":
    main()
