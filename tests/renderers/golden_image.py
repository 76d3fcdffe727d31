"""A golden image of a real volume: the skull-stripped MRI brain of Debian's
mricron-data (ch2better.nii.gz, 301 x 370 x 316 u8 at 0.5 mm), rendered by
dpprender on the CPU at 96x96, against tests/renderers/golden/ch2better_96.npy.

The tolerance, 1e-3 relative L2, is far above what rounding changes between
machines (float32 renders differ by ~1e-6) and far below what a change of
the scene does: the negative control turns the camera by 1 degree, which
changes the image by about 4e-2, and must fail the same comparison.

usage: golden_image.py DPPRENDER GOLDEN.npy
"""
import os
import subprocess
import sys
import tempfile

import numpy as np

dpprender, golden = sys.argv[1], sys.argv[2]
brain = "/usr/share/mricron/templates/ch2better.nii.gz"
if not os.path.exists(brain):
    print(f"FAIL {brain} is missing: apt-get install mricron-data (scripts/deps does)")
    print("0 passed, 1 failed")
    sys.exit(1)
work = tempfile.mkdtemp()
TOL = 1e-3


def render(azimuth):
    out = os.path.join(work, f"brain_{azimuth}.npy")
    r = subprocess.run([dpprender, "--volume", brain, "--tf", "mri", "--target", "cpu", "--size", "96x96",
                        "--azimuth", str(azimuth), "--elevation", "20", "-o", os.path.join(work, "b.png"),
                        "--npy", out], capture_output=True, text=True, timeout=300)
    if r.returncode != 0:
        print("FAIL dpprender:", r.stderr)
        print("0 passed, 1 failed")
        sys.exit(1)
    return np.load(out)


want = np.load(golden)
same, turned = render(60), render(61)
e_same = float(np.linalg.norm(same - want) / np.linalg.norm(want))
e_turned = float(np.linalg.norm(turned - want) / np.linalg.norm(want))
print(f"the golden camera: relative L2 {e_same:.3g} (tolerance {TOL}); turned 1 degree: {e_turned:.3g}")
failures = []
if not e_same <= TOL:
    failures.append(f"the image differs from the golden one by {e_same:.3g} > {TOL}")
if not e_turned > TOL:
    failures.append(f"the negative control passed: a 1-degree turn differs by only {e_turned:.3g}")
for f in failures:
    print("FAIL", f)
print(f"{2 - len(failures)} passed, {len(failures)} failed")
sys.exit(1 if failures else 0)
