"""CPU benchmark of the renderers' occupancy grid (renderers/render.dpp's
occupancy entry: each brick of 8^3 voxels' value range through the transfer
function) against one read of its volume, for one or more dppc binaries
(for example a build before and after a compiler change), their runs
interleaved round by round so that a shared machine's drift falls on each
alike.

The volumes are the scenes `dpprender --scene` writes (the procedural
mixing layer at each size, and the MRI head if given).  Each grid is
checked against the first binary's grid (the same bits, or its largest
difference) and against the float64 grid (`--f64`, max |got - f64| / max
|f64|) before its time is taken.  The read is a max over the volume's
bytes as one flat array (dpp, the same threads), and NumPy's max on one
thread.  Times: dppc's median run time of REPEAT runs after one; the table
gives the median and the fastest of the rounds' medians.

Each DPPC may be DPPC=RENDER_DPP: that binary compiles that render.dpp (a
build before a change to the program with the program as it was), else
this checkout's renderers/render.dpp.

usage: python3 bench/cpu/grid.py DPPRENDER DPPC[=RENDER_DPP] [DPPC ...] [--sizes 256,512] [--nifti FILE]
           [--rounds 3] [--repeat 5] [--threads 2] [--jsonl FILE]
"""
import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import peers  # noqa: E402

ap = argparse.ArgumentParser()
ap.add_argument("dpprender")
ap.add_argument("dppc", nargs="+")
ap.add_argument("--sizes", default="256,512")
ap.add_argument("--nifti")
ap.add_argument("--rounds", type=int, default=3)
ap.add_argument("--repeat", type=int, default=5)
ap.add_argument("--threads", type=int, default=2)
ap.add_argument("--jsonl")
a = ap.parse_args()

root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
render_dpp = os.path.join(root, "renderers", "render.dpp")
work = tempfile.mkdtemp()
with open(os.path.join(work, "read.dpp"), "w") as f:
    f.write("op maxu(a: u8, b: u8) -> u8 neutral u8(0) = max(a, b)\n"
            "op maxw(a: u16, b: u16) -> u16 neutral u16(0) = max(a, b)\n"
            "op maxf(a: f32, b: f32) -> f32 neutral -1.0 / 0.0 = max(a, b)\n"
            "entry read_u8(v: [n]u8) -> u8 = reduce(maxu, v)\n"
            "entry read_u16(v: [n]u16) -> u16 = reduce(maxw, v)\n"
            "entry read_f32(v: [n]f32) -> f32 = reduce(maxf, v)\n")
env = dict(os.environ, DPP_CACHE_DIR=os.path.join(work, "cache"))

scenes = []
for n in a.sizes.split(","):
    scenes.append((f"procedural {n}", ["--procedural", n]))
if a.nifti:
    scenes.append(("MRI head", ["--volume", a.nifti]))
types = {"uint8": "u8", "uint16": "u16", "float32": "f32"}


def run(cmd):
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=1800)
    if r.returncode != 0:
        sys.exit(f"grid.py: {' '.join(cmd)}: {r.stderr[-800:]}")
    m = re.search(r"median run ([0-9.]+) ms", r.stderr)
    return float(m.group(1)) if m else None


rows = []
for label, args in scenes:
    folder = os.path.join(work, label.replace(" ", "_"))
    subprocess.run([a.dpprender, *args, "--brick", "8", "--target", "cpu", "--threads", str(a.threads), "--size",
                    "16x16", "--scene", folder, "-o", os.path.join(folder, "r.png")], check=True,
                   capture_output=True, env=env)
    s, vol, tf = peers.read_scene(folder)
    vt = types[str(vol.dtype)]
    flat = os.path.join(folder, "flat.npy")
    np.save(flat, vol.reshape(-1))
    bricks = [str((d + 7) // 8) for d in vol.shape]
    grid_args = [os.path.join(folder, "volume.npy"), os.path.join(folder, "tf.npy"), repr(s["vscale"]),
                 repr(s["voff"]), "8", *bricks]

    def grid(tool, *extra, out):
        dppc, _, program = tool.partition("=")
        return run([dppc, "run", program or render_dpp, "--type", f"Voxel={vt}", "--entry", "occupancy", *grid_args,
                    "--threads", str(a.threads), *extra, "-o", out])

    ref = os.path.join(folder, "f64.npy")
    grid(a.dppc[0], "--f64", out=ref)
    g64 = np.load(ref)
    first = None
    checks = {}
    for i, dppc in enumerate(a.dppc):
        out = os.path.join(folder, f"grid{i}.npy")
        grid(dppc, out=out)
        g = np.load(out)
        first = g if first is None else first
        checks[dppc] = dict(same_bits=g.tobytes() == first.tobytes(),
                            err_f64=float(np.max(np.abs(g.astype(np.float64) - g64)) / max(np.max(np.abs(g64)), 1e-300)))
    times = {d: [] for d in a.dppc}
    reads, numpy_reads = [], []
    for _ in range(a.rounds):
        for i, dppc in enumerate(a.dppc):
            times[dppc].append(grid(dppc, "--repeat", str(a.repeat), out=os.path.join(folder, f"grid{i}.npy")))
        reads.append(run([a.dppc[-1].partition("=")[0], "run", os.path.join(work, "read.dpp"), "--entry", f"read_{vt}", flat,
                          "--threads", str(a.threads), "--repeat", str(a.repeat)]))
        t = []
        for _ in range(a.repeat + 1):
            t0 = time.perf_counter()
            vol.max()
            t.append((time.perf_counter() - t0) * 1e3)
        numpy_reads.append(statistics.median(t[1:]))
    for dppc in a.dppc:
        rows.append(dict(bench="grid", tool="dpp", dppc=dppc, volume=label, shape=list(vol.shape), dtype=vt,
                         target="cpu", threads=a.threads, ms=statistics.median(times[dppc]),
                         ms_rounds=times[dppc], **checks[dppc], **peers.facts()))
    rows.append(dict(bench="grid", tool="dpp read", dppc=a.dppc[-1].partition("=")[0], volume=label, shape=list(vol.shape),
                     dtype=vt, target="cpu", threads=a.threads, bytes=int(vol.nbytes), ms=statistics.median(reads),
                     ms_rounds=reads, **peers.facts()))
    rows.append(dict(bench="grid", tool="numpy read", volume=label, shape=list(vol.shape), dtype=vt, threads=1,
                     bytes=int(vol.nbytes), ms=statistics.median(numpy_reads), ms_rounds=numpy_reads,
                     **peers.facts()))

if a.jsonl:
    with open(a.jsonl, "w") as f:
        for r in rows:
            f.write(json.dumps(r) + "\n")
print("| volume | tool | ms (fastest) | same bits as the first | max err vs f64 |")
print("|---|---|---|---|---|")
for r in rows:
    name = r["tool"] + (f" `{r['dppc']}`" if r["tool"] == "dpp" else "")
    print(f"| {r['volume']} {'x'.join(map(str, r['shape']))} {r['dtype']} | {name} | {r['ms']:.2f} "
          f"({min(r['ms_rounds']):.2f}) | {r.get('same_bits', '')} | "
          f"{'%.1e' % r['err_f64'] if 'err_f64' in r else ''} |")
