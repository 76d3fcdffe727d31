"""The hand-written ray marcher (bench/gpu/marcher.h, the baseline of the
GPU render benchmark) renders what dpp's renderers render for the same
inputs: dpprender --scene writes them, marcher_host renders them on the
CPU, and its image is within 1e-5 relative L2 of dpp's "over" render (the
same front-to-back order and early termination) and within 1e-3 of sr's,
and it takes as many volume samples as dpp counts.  A camera 1 degree off
is the negative control: the images must then differ by more than the
tolerance.

usage: marcher_baseline.py DPPRENDER MARCHER_HOST
"""
import os
import re
import subprocess
import sys
import tempfile

import numpy as np

dpprender, marcher = sys.argv[1:3]
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from tally import check, finish  # noqa: E402

work = tempfile.mkdtemp()


def rel_l2(a, b):
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-30))


def dpp(name, *args):
    out = os.path.join(work, name)
    r = subprocess.run([dpprender, "--procedural", "40", "--size", "36x28", "--target", "cpu", "--count-samples",
                        "-o", out + ".png", "--npy", out + ".npy", *args], capture_output=True, text=True,
                       timeout=300)
    check(f"dpprender {name}", r.returncode == 0, r.stderr)
    taken = re.search(r"samples taken: (\d+)", r.stdout)
    return (np.load(out + ".npy") if r.returncode == 0 else None), (int(taken.group(1)) if taken else -1)


def march(scene):
    out = os.path.join(work, os.path.basename(scene) + "_marcher.npy")
    r = subprocess.run([marcher, scene, out], capture_output=True, text=True, timeout=300)
    check(f"marcher_host {scene}", r.returncode == 0, r.stderr)
    taken = re.search(r"(\d+) samples taken", r.stdout)
    return (np.load(out) if r.returncode == 0 else None), (int(taken.group(1)) if taken else -2)


scenes = [("default", []), ("no-skip", ["--no-skip"]),
          ("dense", ["--density", "8", "--azimuth", "200", "--elevation", "-35", "--background", "0.2,0.3,0.4"])]
for name, args in scenes:
    scene = os.path.join(work, "scene_" + name)
    over, over_taken = dpp(name + "_over", "--method", "over", "--scene", scene, *args)
    sr, _ = dpp(name + "_sr", "--method", "sr", *args)
    img, taken = march(scene)
    if over is None or sr is None or img is None:
        continue
    e_over, e_sr = rel_l2(img, over), rel_l2(img, sr)
    check(f"{name}: marcher vs over {e_over:.2e}", e_over < 1e-5 and np.ptp(img) > 0.01, f"{e_over:.3e}")
    check(f"{name}: marcher vs sr {e_sr:.2e}", e_sr < 1e-3, f"{e_sr:.3e}")
    check(f"{name}: samples taken {taken} vs dpp {over_taken}",
          over_taken > 0 and abs(taken - over_taken) <= 1e-3 * over_taken, f"{taken} vs {over_taken}")
    print(f"{name}: relative L2 {e_over:.2e} from over, {e_sr:.2e} from sr; {taken} samples ({over_taken} by dpp)")

# the negative control: the scene of a camera 1 degree off
moved = os.path.join(work, "scene_moved")
dpp("moved", "--method", "over", "--azimuth", "31", "--scene", moved)
img, _ = march(moved)
over, _ = dpp("default_again", "--method", "over")
if img is not None and over is not None:
    e = rel_l2(img, over)
    check(f"1 degree off: {e:.2e} above the tolerance", e > 1e-5, f"{e:.3e}")
finish()
