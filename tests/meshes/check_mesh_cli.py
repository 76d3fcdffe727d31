"""dpprender --mesh and --tetrahedralize on the CPU: VTK legacy files as VTK
writes them (ASCII and binary, file versions 4.2 and 5.1) render as the
file dpprender itself wrote, VTK's own tetrahedra (vtkDataSetTriangleFilter)
render, tiles of rows within --sample-bytes give the one-tile image, and
every malformed mesh is an error (exit 1) naming the file and the first bad
element.

usage: check_mesh_cli.py DPPRENDER
"""
import os
import subprocess
import sys
import tempfile

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from tally import check, finish  # noqa: E402

import vtk  # noqa: E402
from vtk.util import numpy_support as ns  # noqa: E402

dpprender = sys.argv[1]
work = tempfile.mkdtemp()


def run(*args):
    return subprocess.run([dpprender, "--target", "cpu", "--size", "40x32", *args], capture_output=True, text=True,
                          errors="replace", timeout=300)


def image(name, *args):
    out = os.path.join(work, name + ".npy")
    r = run(*args, "-o", os.path.join(work, name + ".png"), "--npy", out)
    check(f"{name}: renders", r.returncode == 0, r.stderr)
    return np.load(out) if r.returncode == 0 else None


base = os.path.join(work, "base.vtk")
t = image("tetrahedralized", "--tetrahedralize", "--procedural", "10", "--write-mesh", base)
check("the tetrahedralized volume is not blank", t is not None and t.max() > 0.05)
ref = image("written", "--mesh", base)

# the same mesh as VTK writes it
reader = vtk.vtkUnstructuredGridReader()
reader.SetFileName(base)
reader.Update()
grid = reader.GetOutput()
check("VTK reads dpprender's file: 6 tetrahedra a cell", grid.GetNumberOfCells() == 6 * 9 ** 3 and
      grid.GetCellType(0) == vtk.VTK_TETRA, f"{grid.GetNumberOfCells()} cells")
for version, binary in [(42, False), (51, False), (51, True)]:
    name = f"vtk_{version}_{'binary' if binary else 'ascii'}"
    w = vtk.vtkUnstructuredGridWriter()
    w.SetInputData(grid)
    w.SetFileName(os.path.join(work, name + ".vtk"))
    w.SetFileVersion(version)
    if binary:
        w.SetFileTypeToBinary()
    w.Write()
    img = image(name, "--mesh", os.path.join(work, name + ".vtk"))
    if img is not None and ref is not None:
        d = float(np.abs(img - ref).max())
        # ASCII files round the coordinates and scalars as VTK prints them
        check(f"{name}: the same image as dpprender's own file", d <= (0 if binary else 1e-4), f"max diff {d}")

# VTK's own tetrahedra of a grid's cells, with a named scalar among two
img_data = vtk.vtkImageData()
img_data.SetDimensions(7, 6, 5)
img_data.SetSpacing(1.0, 1.5, 2.0)
z, y, x = np.meshgrid(np.arange(5), np.arange(6), np.arange(7), indexing="ij")
for name, field in [("other", np.zeros(x.size)), ("density", (np.sin(x * 0.9) + y * 0.3 + z * 0.2).ravel())]:
    a = ns.numpy_to_vtk(np.ascontiguousarray(field, dtype=np.float64))
    a.SetName(name)
    img_data.GetPointData().AddArray(a)
tri = vtk.vtkDataSetTriangleFilter()
tri.SetInputData(img_data)
tri.Update()
w = vtk.vtkUnstructuredGridWriter()
w.SetInputData(tri.GetOutput())
vtkfile = os.path.join(work, "vtk_tets.vtk")
w.SetFileName(vtkfile)
w.SetFileTypeToBinary()
w.Write()
v = image("VTK's tetrahedra, scalars 'density'", "--mesh", vtkfile, "--scalars", "density")
check("VTK's tetrahedra render a picture", v is not None and v.max() > 0.05, f"{None if v is None else v.max()}")

# tiles of rows within --sample-bytes: the one-tile image, to the bit
r = run("--mesh", base, "--sample-bytes", "20000", "--npy", os.path.join(work, "tiled.npy"), "-o",
        os.path.join(work, "tiled.png"))
check("--sample-bytes 20000 renders in several tiles", r.returncode == 0 and " tiles of " in r.stdout, r.stdout + r.stderr)
if r.returncode == 0 and ref is not None:
    check("the tiled image is the one-tile image", np.array_equal(np.load(os.path.join(work, "tiled.npy")), ref))


# ---- malformed meshes ----
def ascii_mesh(path, points, cells, scalars, types=None, header="# vtk DataFile Version 4.2", extra=""):
    types = types or [10] * len(cells)
    with open(path, "w") as f:
        f.write(f"{header}\nbad\nASCII\nDATASET UNSTRUCTURED_GRID\nPOINTS {len(points)} float\n")
        f.write("\n".join(" ".join(str(c) for c in p) for p in points) + "\n")
        f.write(f"CELLS {len(cells)} {sum(len(c) + 1 for c in cells)}\n")
        f.write("\n".join(f"{len(c)} " + " ".join(str(i) for i in c) for c in cells) + "\n")
        f.write(f"CELL_TYPES {len(cells)}\n" + "\n".join(str(t) for t in types) + "\n")
        if scalars is not None:
            f.write(f"POINT_DATA {len(points)}\nSCALARS s float 1\nLOOKUP_TABLE default\n")
            f.write(" ".join(str(s) for s in scalars) + "\n")
        f.write(extra)


P = [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 1)]
S = [0, 1, 2, 3, 4]
good = [(0, 1, 2, 3), (1, 2, 3, 4)]


def fails(name, path, *want, args=()):
    r = run("--mesh", path, *args, "-o", os.path.join(work, "bad.png"))
    ok = r.returncode == 1 and all(x in r.stderr for x in want) and "Traceback" not in r.stderr
    check(name, ok, f"exit {r.returncode}: {r.stderr}")


bad = os.path.join(work, "bad.vtk")
ascii_mesh(bad, P, good, S)
r = run("--mesh", bad, "-o", os.path.join(work, "small.png"))
check("a hand-written two-tetrahedron mesh renders", r.returncode == 0, r.stderr)
ascii_mesh(bad, P, [(0, 1, 2, 3), (1, 2, 3, 9)], S)
fails("an index out of range", bad, "bad.vtk: cell 1: point index 9 is out of range (5 points)")
ascii_mesh(bad, P, [(0, 1, 2, 3), (1, 3, 2, 4)], S)
fails("an inverted tetrahedron", bad, "bad.vtk: cell 1 (points 1 3 2 4) is inverted")
ascii_mesh(bad, P, [(0, 1, 2, 2)], S)
fails("a degenerate tetrahedron", bad, "bad.vtk: cell 0 (points 0 1 2 2) is degenerate")
ascii_mesh(bad, P + [(2, 2, 2)], [(0, 1, 2, 3), (0, 4, 5, 0)], S + [5])
fails("a flat tetrahedron (repeated point)", bad, "cell 1", "degenerate")
ascii_mesh(bad, P, good, [0, 1, "nan", 3, 4])
fails("a NaN scalar", bad, "bad.vtk: point 2's scalar is NaN")
ascii_mesh(bad, [(0, 0, 0), (1, 0, "inf"), (0, 1, 0), (0, 0, 1), (1, 1, 1)], good, S)
fails("an infinite coordinate", bad, "bad.vtk: point 1 has a non-finite coordinate")
ascii_mesh(bad, P + [(1, 1, 0), (1, 0, 1), (0, 1, 1)], [(0, 1, 2, 3, 4, 5, 6, 7)], S + [5, 6, 7], types=[12])
fails("a hexahedron", bad, "bad.vtk: line", "cell 0 has VTK type 12 with 8 points; only tetrahedra")
ascii_mesh(bad, P, good, None)
fails("no scalars", bad, "bad.vtk: no point scalars")
ascii_mesh(bad, P, good, S)
fails("a scalar name not there", bad, "no point scalars named 'density'", args=("--scalars", "density"))
ascii_mesh(bad, P, good, S[:3])
fails("too few scalars", bad, "bad.vtk: line", "truncated: 3 of 5 values")
open(bad, "w").write("# vtk DataFile Version 4.2\nx\nASCII\nDATASET STRUCTURED_POINTS\n")
fails("another kind of dataset", bad, "a STRUCTURED_POINTS dataset; only UNSTRUCTURED_GRID")
open(bad, "w").write("solid cube\nfacet normal 0 0 1\n")
fails("not a VTK file", bad, "not a VTK legacy file")
binary = open(os.path.join(work, "vtk_51_binary.vtk"), "rb").read()
open(bad, "wb").write(binary[: len(binary) // 2])
fails("a truncated binary file", bad, "bad.vtk: line", "truncated")
# damaged files: bytes changed at random in a binary and an ASCII file, and
# files cut at random; each renders or is an error, never a crash or a hang
rng = np.random.default_rng(11)
ascii51 = open(os.path.join(work, "vtk_51_ascii.vtk"), "rb").read()
crashes = []
for i in range(60):
    src = binary if i % 2 else ascii51
    data = bytearray(src)
    if i % 3 == 0:
        data = data[: int(rng.integers(1, len(data)))]
    else:
        for _ in range(int(rng.integers(1, 8))):
            data[int(rng.integers(0, len(data)))] = int(rng.integers(0, 256))
    open(bad, "wb").write(bytes(data))
    try:
        r = run("--mesh", bad, "-o", os.path.join(work, "bad.png"))
        if r.returncode not in (0, 1) or (r.returncode == 1 and "error" not in r.stderr):
            crashes.append(f"case {i}: exit {r.returncode}: {r.stderr[-300:]}")
    except subprocess.TimeoutExpired:
        crashes.append(f"case {i}: no exit within the time limit")
check("60 damaged files: each renders or is an error", not crashes, "; ".join(crashes[:3]))
fails("a missing file", os.path.join(work, "none.vtk"), "none.vtk")
fails("a directory", work, "not a regular file")
ascii_mesh(bad, P, good, S)
r = run("--mesh", bad, "--procedural", "8")
check("--mesh with a volume is an error", r.returncode == 1 and "--mesh FILE" in r.stderr, r.stderr)
finish()
