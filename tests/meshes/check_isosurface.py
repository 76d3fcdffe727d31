#!/usr/bin/env python3
"""dppiso (meshes/isosurface.dpp) against VTK's vtkFlyingEdges3D.

For each volume: dppiso writes a PLY, which is read back (by NumPy here and
by VTK's vtkPLYReader, ParaView's reader) and compared with VTK's surface of
the same volume, value and spacing: the same vertex and triangle counts, the
same vertices (as sets: the orders differ) within 1e-5 voxel, the same
normals within 1e-5 (isotropic spacing: VTK's normals are in index space),
the same triangles with the same winding, and the same number of boundary
edges (edges of one triangle: 0 for a closed surface).  The volumes: a
smooth random f32 field, small integers at an integer value (every tie
`value == iso` decided as VTK decides it, `>=`), a ball wholly inside (a
closed surface), the MRI head at 100.5 (world units, spacing 0.5 mm) and
100 (voxel units, with ties), u16 and f16 raw files, a value outside the
range (an empty mesh), planes along each axis, a slab and a volume crossed
only at its last x (the row spans' edge cases); the interpreter against VTK
on a small one; the
case table against VTK's (meshes/mc_cases.py --check); and bad input.
Normals under anisotropic spacing are not compared: dpp's gradient is in
world units, VTK's in index units.

usage: check_isosurface.py DPPISO SOURCE_DIR
"""
import os
import subprocess
import sys
import tempfile

import numpy as np
from vtkmodules.util import numpy_support
from vtkmodules.vtkCommonDataModel import vtkImageData
from vtkmodules.vtkFiltersCore import vtkFlyingEdges3D
from vtkmodules.vtkIOPLY import vtkPLYReader

dppiso, src = sys.argv[1], sys.argv[2]
work = tempfile.mkdtemp()
failures, passed = [], 0
HEAD = "/usr/share/mricron/templates/ch2better.nii.gz"


def run(*args, ok=True):
    r = subprocess.run([dppiso, *map(str, args)], capture_output=True, text=True, timeout=600)
    if ok and r.returncode != 0:
        raise AssertionError(f"dppiso {' '.join(map(str, args))} failed:\n{r.stderr}")
    return r


def read_ply(path):
    """vertices [n][3], normals [n][3], triangles [m][3] of dppiso's binary PLY"""
    data = open(path, "rb").read()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii").splitlines()
    assert header[:2] == ["ply", "format binary_little_endian 1.0"], header[:2]
    n = int(next(h for h in header if h.startswith("element vertex")).split()[-1])
    m = int(next(h for h in header if h.startswith("element face")).split()[-1])
    verts = np.frombuffer(data, "<f4", 6 * n, end).reshape(n, 6)
    faces = np.frombuffer(data, np.dtype([("k", "u1"), ("v", "<i4", 3)]), m, end + 24 * n)
    assert len(data) == end + 24 * n + 13 * m, "the PLY's size does not match its header"
    assert np.all(faces["k"] == 3)
    return verts[:, :3], verts[:, 3:], faces["v"].astype(np.int64)


def vtk_surface(vol, value, spacing):
    image = vtkImageData()
    image.SetDimensions(vol.shape[2], vol.shape[1], vol.shape[0])
    image.SetSpacing(*spacing)
    image.GetPointData().SetScalars(numpy_support.numpy_to_vtk(vol.ravel().astype(np.float64), deep=1))
    f = vtkFlyingEdges3D()
    f.SetInputData(image)
    f.SetValue(0, value)
    f.ComputeNormalsOn()
    f.Update()
    out = f.GetOutput()
    if out.GetNumberOfPoints() == 0:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3), np.int64)
    pts = numpy_support.vtk_to_numpy(out.GetPoints().GetData())
    nrm = numpy_support.vtk_to_numpy(out.GetPointData().GetNormals())
    tris = numpy_support.vtk_to_numpy(out.GetPolys().GetConnectivityArray()).reshape(-1, 3).astype(np.int64)
    return pts, nrm, tris


def canonical(tris):
    """triangles as rows starting at their smallest vertex (winding kept), sorted"""
    if len(tris) == 0:
        return tris
    r = np.argmin(tris, axis=1)
    rows = np.arange(len(tris))
    t = np.stack([tris[rows, (r + q) % 3] for q in range(3)], 1)
    return t[np.lexsort(t.T[::-1])]


def boundary_edges(tris):
    e = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
    e = np.sort(e, axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    return int(np.sum(counts == 1))


def compare(name, ply, vol, value, spacing, normals=True, closed=None):
    P, N, T = read_ply(ply)
    vp, vn, vt = vtk_surface(vol, value, spacing)
    if (len(P), len(T)) != (len(vp), len(vt)):
        raise AssertionError(f"{len(P)} vertices, {len(T)} triangles; VTK {len(vp)}, {len(vt)}")
    if len(T) and (T.min() < 0 or T.max() >= len(P)):
        raise AssertionError("a triangle names a vertex that is not there")
    ours, theirs = np.lexsort(P.T[::-1]), np.lexsort(vp.T[::-1])
    err = np.abs(P[ours] - vp[theirs]).max() / min(spacing) if len(P) else 0.0
    if err > 1e-5:
        raise AssertionError(f"vertices differ from VTK's by {err:g} voxel")
    if normals and len(P):
        nerr = np.abs(N[ours] - vn[theirs]).max()
        if nerr > 1e-5:
            raise AssertionError(f"normals differ from VTK's by {nerr:g}")
    # our vertex ids in VTK's numbering, through the sorted orders
    to_vtk = np.empty(len(P), np.int64)
    to_vtk[ours] = theirs
    if not np.array_equal(canonical(to_vtk[T]), canonical(vt)):
        raise AssertionError("the triangles (or their winding) differ from VTK's")
    b, vb = boundary_edges(T) if len(T) else 0, boundary_edges(vt) if len(vt) else 0
    if b != vb:
        raise AssertionError(f"{b} boundary edges, VTK's surface {vb}")
    if closed and b != 0:
        raise AssertionError(f"{b} boundary edges on a closed surface")
    # ParaView's reader takes the file
    reader = vtkPLYReader()
    reader.SetFileName(ply)
    reader.Update()
    if reader.GetOutput().GetNumberOfPoints() != len(P) or reader.GetOutput().GetNumberOfCells() != len(T):
        raise AssertionError("vtkPLYReader reads another mesh from the file")
    print(f"ok {name}: {len(P)} vertices, {len(T)} triangles, {b} boundary edges, vertices within {err:.1e} voxel")


def case(name, fn):
    global passed
    try:
        fn()
        passed += 1
    except Exception as e:  # a failed case is reported, the others still run
        failures.append(f"{name}: {e}")


def raw_case(name, vol, value, type_name, spacing=(1, 1, 1), closed=None, target="cpu"):
    def go():
        path = os.path.join(work, name + ".raw")
        vol.astype({"u8": "u1", "u16": "<u2", "f16": "<f2", "f32": "<f4"}[type_name]).tofile(path)
        ply = os.path.join(work, name + ".ply")
        dims = f"{vol.shape[2]},{vol.shape[1]},{vol.shape[0]}"
        run("--raw", path, "--dims", dims, "--type", type_name, "--value", value, "--target", target,
            "--voxel-units", "-o", ply)
        compare(name, ply, vol.astype(np.float64), value, (1, 1, 1), closed=closed)
    case(name, go)


rng = np.random.default_rng(11)
z, y, x = np.mgrid[0:19, 0:17, 0:23].astype(np.float64)
smooth = np.sin(x * 0.4) * np.cos(y * 0.3 + z * 0.2) + 0.3 * rng.standard_normal(x.shape)
raw_case("smooth_f32", smooth.astype(np.float32), 0.1, "f32")
raw_case("smooth_f32_interp", smooth[:7, :8, :9].astype(np.float32), 0.1, "f32", target="interp")
raw_case("ties_u8", rng.integers(0, 4, (13, 11, 17)).astype(np.uint8), 2, "u8")
ball = 100.0 * np.sqrt((x - 11.3) ** 2 + (y - 8.1) ** 2 + (z - 9.2) ** 2)
raw_case("closed_ball_u16", np.minimum(ball, 65535).astype(np.uint16), 600, "u16", closed=True)
raw_case("smooth_f16", (smooth * 10).astype(np.float16), 1.5, "f16")
raw_case("outside_the_range", smooth.astype(np.float32), 100.0, "f32")
# planes across the rows (every row of points all above or all below: no
# x-crossing in any row, so only the rows' differing states find them)
raw_case("plane_z", z.astype(np.float32), 7.5, "f32")
raw_case("plane_y", y.astype(np.float32), 3.25, "f32")
raw_case("plane_x", x.astype(np.float32), 11.5, "f32")
# a thin slab seen by few rows, and a volume crossed only at its far x end
raw_case("slab", (np.abs(z - 9) < 0.5).astype(np.uint8) * 200, 100, "u8")
raw_case("far_end", (x == 22).astype(np.uint8) * 200, 100, "u8")


def mri_head():
    ply = os.path.join(work, "head.ply")
    r = run("--volume", HEAD, "--value", 100.5, "--threads", 2, "-o", ply)
    from vtkmodules.vtkIOImage import vtkNIFTIImageReader
    reader = vtkNIFTIImageReader()
    reader.SetFileName(HEAD)
    reader.Update()
    image = reader.GetOutput()
    nx, ny, nz = image.GetDimensions()
    vol = numpy_support.vtk_to_numpy(image.GetPointData().GetScalars()).reshape(nz, ny, nx)
    compare("mri_head_100.5", ply, vol, 100.5, image.GetSpacing(), normals=False)
    print("  " + r.stdout.splitlines()[1])
    ply2 = os.path.join(work, "head_voxels.ply")
    run("--volume", HEAD, "--value", 100, "--threads", 2, "--voxel-units", "-o", ply2)
    compare("mri_head_100_ties", ply2, vol, 100, (1, 1, 1))


case("mri_head", mri_head)


def table():
    r = subprocess.run([sys.executable, os.path.join(src, "meshes", "mc_cases.py"), "--check",
                        os.path.join(src, "meshes", "isosurface.dpp")], capture_output=True, text=True)
    if r.returncode != 0:
        raise AssertionError(r.stdout + r.stderr)
    print("ok " + r.stdout.strip())


case("case_table", table)


def bad_input():
    good = os.path.join(work, "good.raw")
    np.zeros((3, 3, 3), np.float32).tofile(good)
    flat = os.path.join(work, "flat.raw")
    np.zeros((1, 3, 3), np.float32).tofile(flat)
    expect = [
        (["--raw", good, "--dims", "3,3,3", "--type", "f32"], "--value V is required"),
        (["--raw", good, "--dims", "3,3,3", "--type", "f32", "--value", "nan"], "--value needs a finite number"),
        (["--raw", good, "--dims", "3,3,3", "--type", "f32", "--value", "1x"], "--value needs a finite number"),
        (["--raw", good, "--dims", "4,3,3", "--type", "f32", "--value", "1"], good),
        (["--raw", flat, "--dims", "3,3,1", "--type", "f32", "--value", "1"], "at least 2 along each axis"),
        (["--volume", os.path.join(work, "missing.nii"), "--value", "1"], "missing.nii"),
        (["--volume", good, "--value", "1"], good),
        (["--value", "1"], "give one volume"),
        (["--raw", good, "--dims", "3,3,3", "--type", "f32", "--value", "1", "--bogus"], "unknown option"),
        (["--raw", good, "--dims", "3,3", "--type", "f32", "--value", "1"], "--dims needs X,Y,Z"),
    ]
    for args, text in expect:
        r = run(*args, "--target", "cpu", "-o", os.path.join(work, "bad.ply"), ok=False)
        if r.returncode != 1 or "dppiso: error: " not in r.stderr or text not in r.stderr:
            raise AssertionError(f"dppiso {' '.join(args)}: exit {r.returncode}, expected 1 and '{text}':\n{r.stderr}")
    print(f"ok bad input: {len(expect)} cases, each a located error")


case("bad_input", bad_input)

for f in failures:
    print("FAIL", f)
print(f"{passed} passed, {len(failures)} failed")
sys.exit(1 if failures else 0)
