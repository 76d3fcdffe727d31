#!/usr/bin/env python3
"""dppiso's isosurfaces against VTK's flying edges and marching cubes on the CPU.

For each volume (the MRI head, NIfTI, at two values; the renderers'
procedural mixing layer at 128^3 and 256^3, the voxels `dpprender --scene`
writes, given to both as a raw file): dppiso (the median of --repeat runs after
the first, whose PLY is written) and VTK 9's
vtkFlyingEdges3D and vtkMarchingCubes with normals (vtkSMPTools on the same
number of threads; median of the repeats), run in turn on the same machine.
The surfaces are compared (vertex and triangle counts; the largest
difference of the sorted vertex coordinates, in voxels) and each
measurement is a JSON object on stdout: bench ("isosurface"), tool, target,
device, volume, dims, value, vertices, triangles, ms, peak_bytes (dppiso's),
max_vertex_err (against VTK's flying edges, voxels), threads, date, commit.

usage: iso_peers.py DPPISO [--threads N] [--repeat N] [--nifti FILE] [--sizes 128,256]
"""
import json
import os
import re
import statistics
import subprocess
import tempfile
import time

import numpy as np
from vtkmodules.util import numpy_support
from vtkmodules.vtkCommonCore import vtkSMPTools
from vtkmodules.vtkCommonDataModel import vtkImageData
from vtkmodules.vtkFiltersCore import vtkFlyingEdges3D, vtkMarchingCubes
from vtkmodules.vtkIOImage import vtkNIFTIImageReader

import peers  # bench/cpu/peers.py, beside this file

ap = peers.arguments("dppiso")
args = ap.parse_args()
work = tempfile.mkdtemp()
facts = peers.facts()
vtkSMPTools.Initialize(args.threads)


def emit(**fields):
    fields.update(facts)
    fields.update(bench="isosurface", target="cpu", threads=args.threads)
    print(json.dumps(fields), flush=True)


def read_ply_vertices(path):
    data = open(path, "rb").read()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    n = int(re.search(rb"element vertex (\d+)", data[:end]).group(1))
    return np.frombuffer(data, "<f4", 6 * n, end).reshape(n, 6)[:, :3]


def dppiso(volume_args, value):
    ply = os.path.join(work, "surface.ply")
    cmd = [args.dppiso, *volume_args, "--value", str(value), "--target", "cpu", "--threads", str(args.threads),
           "--voxel-units", "--repeat", str(args.repeat), "-o", ply]
    log = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
    counts = re.search(r"(\d+) vertices, (\d+) triangles .* peak (\d+) bytes", log)
    ms = float(re.search(r"median ([\d.]+) ms", log).group(1))
    return int(counts.group(1)), int(counts.group(2)), ms, int(counts.group(3)), read_ply_vertices(ply)


def vtk_run(cls, image, value):
    times = []
    for _ in range(args.repeat):
        f = cls()
        f.SetInputData(image)
        f.SetValue(0, value)
        f.ComputeNormalsOn()
        t = time.perf_counter()
        f.Update()
        times.append((time.perf_counter() - t) * 1e3)
    out = f.GetOutput()
    pts = numpy_support.vtk_to_numpy(out.GetPoints().GetData()) if out.GetNumberOfPoints() else np.zeros((0, 3))
    return out.GetNumberOfPoints(), out.GetNumberOfCells(), statistics.median(times), pts


def measure(name, volume_args, voxels, value):
    image = vtkImageData()
    image.SetDimensions(voxels.shape[2], voxels.shape[1], voxels.shape[0])
    image.GetPointData().SetScalars(numpy_support.numpy_to_vtk(voxels.ravel(), deep=1))
    dims = "x".join(map(str, voxels.shape[::-1]))
    nv, nt, ms, peak, ours = dppiso(volume_args, value)
    fe = vtk_run(vtkFlyingEdges3D, image, value)
    err = (float(np.abs(np.sort(ours, axis=0) - np.sort(fe[3], axis=0)).max())
           if len(ours) == len(fe[3]) and len(ours) else None)
    emit(tool="dpp", method="isosurface.dpp", volume=name, dims=dims, value=value, vertices=nv, triangles=nt,
         ms=round(ms, 2), peak_bytes=peak, max_vertex_err=err)
    emit(tool="vtk", method="vtkFlyingEdges3D", volume=name, dims=dims, value=value, vertices=fe[0],
         triangles=fe[1], ms=round(fe[2], 2), peak_bytes=None, max_vertex_err=0.0)
    mc = vtk_run(vtkMarchingCubes, image, value)
    emit(tool="vtk", method="vtkMarchingCubes", volume=name, dims=dims, value=value, vertices=mc[0],
         triangles=mc[1], ms=round(mc[2], 2), peak_bytes=None,
         max_vertex_err=float(np.abs(np.sort(mc[3], axis=0) - np.sort(fe[3], axis=0)).max())
         if len(mc[3]) == len(fe[3]) and len(mc[3]) else None)


reader = vtkNIFTIImageReader()
reader.SetFileName(args.nifti)
reader.Update()
nx, ny, nz = reader.GetOutput().GetDimensions()
head = numpy_support.vtk_to_numpy(reader.GetOutput().GetPointData().GetScalars()).reshape(nz, ny, nx).copy()
for value in (100.5, 60.5):
    measure(os.path.basename(args.nifti), ["--volume", args.nifti], head, value)
for n in map(int, args.sizes.split(",")):
    # the procedural volume as dppiso makes it, read back as a raw file so
    # that VTK contours the same voxels
    raw = os.path.join(work, f"mixing{n}.raw")
    subprocess.run([os.path.join(os.path.dirname(args.dppiso), "..", "renderers", "dpprender"), "--procedural",
                    str(n), "--size", "8x8", "--target", "cpu", "-o", os.path.join(work, "x.png"), "--scene",
                    os.path.join(work, f"scene{n}")], capture_output=True, check=True)
    vol = np.load(os.path.join(work, f"scene{n}", "volume.npy"))
    vol.tofile(raw)
    measure(f"procedural {n}", ["--raw", raw, "--dims", f"{n},{n},{n}", "--type", "u8"], vol, 127.5)
