"""Speed against error on the CPU: every renderer formulation of
renderers/render.dpp, swept over samples per voxel (0.25 to 4), the
accumulation choices (transmittance as a product or in log space, plain or
compensated sums), the early-termination tolerance of `over`, fused and
--no-fuse; each point's time (dppc run --repeat, median) and its error
against a converged float64 reference (the interpreter's float64 mode at 8
and 16 samples per voxel, Richardson-extrapolated for this first-order
scheme; the last change is recorded with it).  Writes JSON lines.

usage: sweep.py DPPC OUT.jsonl [--size N] [--image W] [--repeat R]
"""
import argparse
import datetime
import json
import math
import os
import platform
import re
import subprocess
import sys
import tempfile

import numpy as np

here = os.path.dirname(os.path.abspath(__file__))
root = os.path.join(here, "..", "..")
sys.path.insert(0, os.path.join(root, "tests", "renderers"))
import marcher  # noqa: E402

ap = argparse.ArgumentParser()
ap.add_argument("dppc")
ap.add_argument("out")
ap.add_argument("--size", type=int, default=64, help="the procedural volume's edge")
ap.add_argument("--image", type=int, default=48, help="the image's edge")
ap.add_argument("--repeat", type=int, default=5)
a = ap.parse_args()
work = tempfile.mkdtemp()
render_dpp = os.path.join(root, "renderers", "render.dpp")


def sh(cmd):
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=3600)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)}: {r.stderr}")
    return r


# the scene: the procedural mixing layer as float values in [0, 1], a transfer
# function that makes the mixed band dense, an orbit camera
n, w = a.size, a.image
sh([a.dppc, "run", os.path.join(root, "renderers", "procedural.dpp"), "--entry", "mixing", str(n), "-o",
    os.path.join(work, "u8.npy")])
np.save(os.path.join(work, "vol.npy"), (np.load(os.path.join(work, "u8.npy")) / 255.0).astype(np.float32))
points = np.array([[0, 0, 0, 0, 0], [0.08, 0, 0, 0, 0], [0.3, 1, 0.6, 0.2, 0.3], [0.5, 1, 0.9, 0.6, 0.6],
                   [0.7, 0.3, 0.5, 1, 0.3], [1, 0.1, 0.2, 0.5, 0.1]])
s = np.linspace(0, 1, 256)
tf = np.stack([np.interp(s, points[:, 0], points[:, i]) for i in range(1, 5)], axis=1).astype(np.float32)
np.save(os.path.join(work, "tf.npy"), tf)
np.save(os.path.join(work, "whole.npy"), np.ones((1, 1, 1), np.float32))
c = (n - 1) / 2
az, el = math.radians(30), math.radians(20)
eye = np.array([c + 1.6 * n * math.sqrt(3) * math.cos(el) * math.sin(az), c + 1.6 * n * math.sqrt(3) * math.sin(el),
                c - 1.6 * n * math.sqrt(3) * math.cos(el) * math.cos(az)])
eye_, right, up, fwd = marcher.camera(w, w, eye, (c, c, c), 30)
diag = n * math.sqrt(3)


def vec(v):
    return ",".join(repr(float(x)) for x in v)


def render(entry, spv, target="cpu", no_fuse=False, f64=False, program=render_dpp, repeat=0):
    step = 1.0 / spv
    out = os.path.join(work, "img.npy")
    args = [os.path.join(work, "vol.npy"), os.path.join(work, "tf.npy"), "1", "0", "1,1,1",
            os.path.join(work, "whole.npy"), str(1 << 30), vec(eye_), vec(right), vec(up), vec(fwd), str(w), str(w),
            repr(step), str(int(math.ceil(diag / step))), "0,0,0"]
    if entry == "tsr":
        args.append("4")
    cmd = [a.dppc, "run", program, "--entry", entry, *args, "-o", out, f"--target={target}", "--stats"]
    cmd += (["--no-fuse"] if no_fuse else []) + (["--f64"] if f64 else [])
    cmd += ["--repeat", str(repeat)] if repeat else []
    r = sh(cmd)
    img = np.load(out).astype(np.float64)[..., :3]
    stats = {}
    m = re.search(r"compile ([0-9.]+) ms", r.stderr)
    stats["compile_ms"] = float(m.group(1)) if m else None
    m = re.search(r"median run ([0-9.]+) ms", r.stderr)
    stats["ms"] = float(m.group(1)) if m else None
    m = re.search(r"peak (\d+) bytes", r.stderr)
    stats["peak_bytes"] = int(m.group(1)) if m else None
    return img, stats


def rel_l2(x, ref):
    return float(np.linalg.norm(x - ref) / np.linalg.norm(ref))


# the reference: float64 sr at 8 and 16 samples per voxel, extrapolated
print("reference: the interpreter in float64 at 8 and 16 samples per voxel", file=sys.stderr)
r8, _ = render("sr", 8, target="interp", f64=True)
r16, _ = render("sr", 16, target="interp", f64=True)
reference = 2 * r16 - r8
last_change = rel_l2(r16, r8)
np.save(os.path.join(os.path.dirname(os.path.abspath(a.out)), "accuracy_reference.npy"), reference.astype(np.float32))
print(f"reference: change from 8 to 16 samples per voxel {last_change:.3g} relative L2; "
      f"Richardson's correction {rel_l2(reference, r16):.3g}", file=sys.stderr)

commit = subprocess.run(["git", "-C", root, "rev-parse", "--short", "HEAD"], capture_output=True,
                        text=True).stdout.strip() or "unknown"
cpu = "unknown"
try:
    cpu = next(l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name"))
except (OSError, StopIteration):
    pass
device = f"{cpu}, {os.cpu_count()} threads"
date = datetime.date.today().isoformat()

# the early-termination tolerance is over's absorbing tolerance: a program per value
source = open(render_dpp).read()
et_programs = {}
for tol in ("1e-2", "1e-3", "1e-4", "1e-6"):
    path = os.path.join(work, f"render_et{tol}.dpp")
    open(path, "w").write(source.replace("absorbing (_, 0.0) within 1e-4", f"absorbing (_, 0.0) within {tol}"))
    et_programs[tol] = path

choices = {  # entry: (transmittance, summation)
    "sr": ("product", "plain"), "sr_compensated": ("product", "compensated"), "sr_log": ("log", "compensated"),
    "sr_log_plain": ("log", "plain"), "sr_alpha": ("product", "plain"), "sr_f64": ("product", "plain"), "tsr": ("product", "plain"), "aor": ("product", "plain"),
    "over": ("product", "plain"),
}
with open(a.out, "w") as out:
    def record(method, entry, spv, no_fuse, et_tol, program=render_dpp):
        img, st = render(entry, spv, no_fuse=no_fuse, program=program, repeat=a.repeat)
        tr, summ = choices[entry]
        row = {"bench": "render_accuracy", "method": method, "fused": not no_fuse, "target": "cpu", "device": device,
               "n": n, "img": w, "step": 1.0 / spv,
               # sr_f64 samples and classifies in float32 and accumulates in float64
               "precision": "f64" if entry == "sr_f64" else "f32", "transmittance": tr, "summation": summ,
               "et_tol": et_tol, "ms": st["ms"], "compile_ms": st["compile_ms"], "peak_bytes": st["peak_bytes"],
               "rel_l2": rel_l2(img, reference), "max_abs": float(np.abs(img - reference).max()),
               "reference": {"precision": "f64", "samples_per_voxel": [8, 16], "extrapolation": "richardson",
                             "last_change": last_change},
               "date": date, "commit": commit}
        out.write(json.dumps(row) + "\n")
        out.flush()
        print(f"{method:15s} {'fused' if not no_fuse else 'unfused':8s} spv {spv:<5} et {et_tol}: "
              f"{st['ms']:.2f} ms, rel L2 {row['rel_l2']:.3g}", file=sys.stderr)

    for spv in (0.25, 0.5, 1, 2, 4):
        for entry in ("sr", "sr_alpha", "sr_f64", "sr_compensated", "sr_log", "sr_log_plain", "tsr", "aor"):
            for no_fuse in (False, True):
                if no_fuse and entry not in ("sr", "tsr", "aor"):
                    continue
                record(entry, entry, spv, no_fuse, None)
        for tol, program in et_programs.items():
            record("over", "over", spv, False, float(tol), program)
    # the float64 interpreter itself, as a point of its own (its time is the interpreter's)
    for spv in (0.5, 2):
        img, st = render("sr", spv, target="interp", f64=True)
        row = {"bench": "render_accuracy", "method": "sr", "fused": False, "target": "interp", "device": device,
               "n": n, "img": w, "step": 1.0 / spv, "precision": "f64", "transmittance": "product",
               "summation": "plain", "et_tol": None, "ms": None, "compile_ms": st["compile_ms"], "peak_bytes": None,
               "rel_l2": rel_l2(img, reference), "max_abs": float(np.abs(img - reference).max()), "date": date,
               "commit": commit}
        out.write(json.dumps(row) + "\n")
print(f"wrote {a.out}", file=sys.stderr)
