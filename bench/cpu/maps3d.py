"""Times maps over the points of a volume (bench/cpu/maps3d.dpp) with dppc
on the CPU, beside NumPy doing the same, and checks each result: the cell
codes against NumPy's (exact), the Laplacian against a float64 NumPy one
(relative L2).

With --base DPPC, a second dppc (another build) runs the same kernels in
turn with the first, for before-and-after figures on one machine.

usage: python3 bench/cpu/maps3d.py DPPC [--base DPPC] [--volume FILE.nii.gz]
       [--threads T] [--repeat R] [--rounds N] > results.jsonl
"""
import argparse
import datetime
import gzip
import json
import os
import re
import struct
import subprocess
import sys
import tempfile
import time

import numpy as np

here = os.path.dirname(os.path.abspath(__file__))
ap = argparse.ArgumentParser()
ap.add_argument("dppc")
ap.add_argument("--base")
ap.add_argument("--volume", help="a NIfTI-1 u8 volume (else a 256^3 procedural one)")
ap.add_argument("--threads", type=int, default=2)
ap.add_argument("--repeat", type=int, default=5)
ap.add_argument("--rounds", type=int, default=3)
a = ap.parse_args()
work = tempfile.mkdtemp()
program = os.path.join(here, "maps3d.dpp")


def nifti_u8(path):
    raw = gzip.open(path).read() if path.endswith(".gz") else open(path, "rb").read()
    dims = struct.unpack("<8h", raw[40:56])
    datatype = struct.unpack("<h", raw[70:72])[0]
    if datatype != 2:
        sys.exit(f"{path}: datatype {datatype}, not u8 (2)")
    off = int(struct.unpack("<f", raw[108:112])[0])
    nx, ny, nz = dims[1:4]
    return np.frombuffer(raw[off:off + nx * ny * nz], np.uint8).reshape(nz, ny, nx)


if a.volume:
    vol, name, t = nifti_u8(a.volume), os.path.basename(a.volume), 100.5
else:
    z, y, x = np.meshgrid(*(np.linspace(-1, 1, 256),) * 3, indexing="ij")
    vol = np.clip(128 + 100 * np.sin(5 * x) * np.cos(4 * y) * np.sin(3 * z + x), 0, 255).astype(np.uint8)
    name, t = "procedural 256^3", 100.5
volf = (vol.astype(np.float32) / 255.0)
np.save(os.path.join(work, "u8.npy"), vol)
np.save(os.path.join(work, "f32.npy"), volf)


def numpy_cells(v, t):
    above = (v.astype(np.float64) >= t).astype(np.uint8)
    pad = np.pad(above, ((0, 1), (0, 1), (0, 1)), mode="edge")
    d, h, w = v.shape
    c = lambda dk, di, dj: pad[dk:dk + d, di:di + h, dj:dj + w]
    return (c(0, 0, 0) | c(0, 0, 1) << 1 | c(0, 1, 1) << 2 | c(0, 1, 0) << 3 | c(1, 0, 0) << 4 | c(1, 0, 1) << 5
            | c(1, 1, 1) << 6 | c(1, 1, 0) << 7).astype(np.uint8)


def numpy_laplace(v):
    p = np.pad(v, 1, mode="edge")
    d, h, w = v.shape
    s = lambda dk, di, dj: p[1 + dk:1 + dk + d, 1 + di:1 + di + h, 1 + dj:1 + dj + w]
    return s(-1, 0, 0) + s(1, 0, 0) + s(0, -1, 0) + s(0, 1, 0) + s(0, 0, -1) + s(0, 0, 1) - 6 * s(0, 0, 0)


ref = {"cells": numpy_cells(vol, t), "laplace": numpy_laplace(volf.astype(np.float64))}
args = {"cells": [os.path.join(work, "u8.npy"), str(t)], "laplace": [os.path.join(work, "f32.npy")]}


def dpp(dppc, entry):
    out = os.path.join(work, entry + ".npy")
    r = subprocess.run([dppc, "run", program, "--entry", entry, *args[entry], "--target=cpu", "--threads",
                        str(a.threads), "--repeat", str(a.repeat), "-o", out], capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"{dppc} {entry}: {r.stderr[-500:]}")
    ms = float(re.search(r"median run ([0-9.]+) ms", r.stderr).group(1))
    return ms, np.load(out)


def error(entry, got):
    want = ref[entry]
    if entry == "cells":
        return float(np.count_nonzero(got != want))  # points that differ
    return float(np.linalg.norm(got.astype(np.float64) - want) / np.linalg.norm(want))


commit = subprocess.run(["git", "-C", here, "rev-parse", "--short", "HEAD"], capture_output=True,
                        text=True).stdout.strip()
best = {}
for _ in range(a.rounds):
    for entry in ("cells", "laplace"):
        for tool, dppc in (("dpp", a.dppc), ("dpp-base", a.base)):
            if dppc:
                ms, got = dpp(dppc, entry)
                key = (entry, tool)
                if key not in best or ms < best[key][0]:
                    best[key] = (ms, error(entry, got))
        times = []
        for _ in range(a.repeat):
            t0 = time.perf_counter()
            got = numpy_cells(vol, t) if entry == "cells" else numpy_laplace(volf)
            times.append((time.perf_counter() - t0) * 1e3)
        ms = float(np.median(times))
        if (entry, "numpy") not in best or ms < best[(entry, "numpy")][0]:
            best[(entry, "numpy")] = (ms, error(entry, got))
for (entry, tool), (ms, err) in sorted(best.items()):
    print(json.dumps({"bench": "maps3d", "entry": entry, "tool": tool, "volume": name,
                      "shape": list(vol.shape), "threads": a.threads if tool != "numpy" else 1, "ms": round(ms, 2),
                      "error": err, "error_kind": "points differing" if entry == "cells" else "rel_l2 vs float64",
                      "date": datetime.date.today().isoformat(), "commit": commit}))
