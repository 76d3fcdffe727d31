"""Speed against error on the CPU: every renderer formulation of
renderers/render.dpp, swept over samples per voxel (0.25 to 4), the
accumulation choices (transmittance as a product or in log space, plain,
pairwise or compensated sums), the early-termination tolerance of `over`, fused and
--no-fuse, float32 and compiled float64 (--f64); each point's time (dppc
run --repeat, median) and its error against a converged float64 reference
(sr compiled in float64, the step halved from 8 samples per voxel until its
Richardson extrapolation for this first-order scheme changes by less than
1e-5 relative L2; the final step and last change are recorded in every row,
with the compiled reference's distance from the interpreter's float64 mode).
Writes JSON lines.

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
    """as float32 values: the interpreter's float64 mode reads f32 scalars so, the
    compiled float64 program as given, and the two must see the same numbers"""
    return ",".join(repr(float(np.float32(x))) for x in v)


def render(entry, spv, target="cpu", no_fuse=False, f64=False, program=render_dpp, repeat=0, pairwise=False):
    step = 1.0 / spv
    out = os.path.join(work, "img.npy")
    args = [os.path.join(work, "vol.npy"), os.path.join(work, "tf.npy"), "1", "0", "1,1,1",
            os.path.join(work, "whole.npy"), str(1 << 30), vec(eye_), vec(right), vec(up), vec(fwd), str(w), str(w),
            vec([step]), str(int(math.ceil(diag / step))), "0,0,0"]
    if entry == "tsr":
        args.append("4")
    cmd = [a.dppc, "run", program, "--entry", entry, *args, "-o", out, f"--target={target}", "--stats"]
    cmd += (["--no-fuse"] if no_fuse else []) + (["--f64"] if f64 else []) + (["--pairwise"] if pairwise else [])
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


# the reference: sr compiled in float64 (every f32 made f64), the step halved
# from 8 samples per voxel until the Richardson-extrapolated image (2 r(h/2) -
# r(h), this scheme being first order) changes by less than 1e-5 relative L2
print("reference: sr compiled in float64, refined from 8 samples per voxel", file=sys.stderr)
spv, previous = 8, render("sr", 8, f64=True)[0]
extrapolated, ref_change, plain_change = None, math.inf, math.inf
while ref_change >= 1e-5 and spv < 8192:
    spv *= 2
    finer = render("sr", spv, f64=True)[0]
    plain_change = rel_l2(finer, previous)
    richardson = 2 * finer - previous
    if extrapolated is not None:
        ref_change = rel_l2(richardson, extrapolated)
    print(f"  {spv} samples per voxel: change {plain_change:.3g}, extrapolated change {ref_change:.3g}",
          file=sys.stderr)
    previous, extrapolated = finer, richardson
reference = extrapolated
reference_info = {"precision": "f64", "target": "cpu", "samples_per_voxel": spv, "extrapolation": "richardson",
                  "last_change": ref_change, "last_plain_change": plain_change}
np.save(os.path.join(os.path.dirname(os.path.abspath(a.out)), "accuracy_reference.npy"), reference.astype(np.float32))
# the interpreter's float64 mode, an independent evaluation, at the coarsest step
interp8 = render("sr", 8, target="interp", f64=True)[0]
compiled8 = render("sr", 8, f64=True)[0]
reference_info["interp_vs_compiled_f64_at_8"] = rel_l2(compiled8, interp8)
with open(os.path.join(os.path.dirname(os.path.abspath(a.out)), "accuracy_reference.json"), "w") as f:
    json.dump({"image": "accuracy_reference.npy", "entry": "sr", "n": n, "img": w, **reference_info}, f, indent=1)
print(f"reference: {spv} samples per voxel, extrapolated change {ref_change:.3g}, plain change "
      f"{plain_change:.3g}; compiled float64 against the interpreter's float64 at 8 samples per voxel "
      f"{reference_info['interp_vs_compiled_f64_at_8']:.3g}", file=sys.stderr)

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
    "sr_log_plain": ("log", "plain"), "sr_alpha": ("product", "plain"), "sr_f64": ("product", "plain"),
    "tsr": ("product", "plain"), "aor": ("product", "plain"), "over": ("product", "plain"),
}
with open(a.out, "w") as out:
    def record(method, entry, spv, no_fuse, et_tol, program=render_dpp, f64=False, pairwise=False):
        img, st = render(entry, spv, no_fuse=no_fuse, program=program, repeat=a.repeat, f64=f64, pairwise=pairwise)
        tr, summ = choices[entry]
        summ = "pairwise" if pairwise else summ
        # sr_f64 samples and classifies in float32 and accumulates in float64; --f64
        # compiles the whole program with every f32 made f64
        precision = "f64" if f64 else "f32+f64 accumulation" if entry == "sr_f64" else "f32"
        row = {"bench": "render_accuracy", "method": method, "fused": not no_fuse, "target": "cpu", "device": device,
               "n": n, "img": w, "step": 1.0 / spv,
               "precision": precision, "transmittance": tr, "summation": summ,
               "et_tol": et_tol, "ms": st["ms"], "compile_ms": st["compile_ms"], "peak_bytes": st["peak_bytes"],
               "rel_l2": rel_l2(img, reference), "max_abs": float(np.abs(img - reference).max()),
               "reference": reference_info,
               "date": date, "commit": commit}
        out.write(json.dumps(row) + "\n")
        out.flush()
        print(f"{method:15s} {'fused' if not no_fuse else 'unfused':8s} {precision:5s} spv {spv:<5} et {et_tol}: "
              f"{st['ms']:.2f} ms, rel L2 {row['rel_l2']:.3g}", file=sys.stderr)

    for spv in (0.25, 0.5, 1, 2, 4):
        for entry in ("sr", "sr_alpha", "sr_f64", "sr_compensated", "sr_log", "sr_log_plain", "tsr", "aor"):
            for no_fuse in (False, True):
                if no_fuse and entry not in ("sr", "tsr", "aor"):
                    continue
                record(entry, entry, spv, no_fuse, None)
        for tol, program in et_programs.items():
            record("over", "over", spv, False, float(tol), program)
        # whole renderers in float64: what double precision costs
        for entry in ("sr", "sr_alpha"):
            record(entry, entry, spv, False, None, f64=True)
        record("over", "over", spv, False, 1e-4, f64=True)
        # pairwise sums of each ray's radiance (and optical depth) in place of plain ones
        for entry in ("sr", "sr_log_plain"):
            record(entry + " --pairwise", entry, spv, False, None, pairwise=True)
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
