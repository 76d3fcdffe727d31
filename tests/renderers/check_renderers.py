"""The four renderers of renderers/render.dpp (sr, tsr, aor, over) at small
sizes on the CPU: against each other, against the interpreter's float64
render of the same program, and against the independent NumPy marcher
(tests/renderers/marcher.py, float64).  Then a constant-density slab with a
non-zero background against its closed form.

Tolerances (relative L2 over the image):
  interpreter --f64 vs NumPy: 1e-9 (the same arithmetic in double; only
    rounding in a different order differs);
  float32 renders (interpreter, CPU fused, CPU --no-fuse) vs NumPy: 2e-6
    (about 40 samples a ray, each a few dozen f32 operations: some 1e-7
    each, 2e-7 measured);
  "over" stops once transmittance is below 1e-4, which changes a pixel by at
    most 1e-4 of the radiance behind: 1e-4 for it;
  the methods against SR on the CPU: 2e-6, and 1e-4 for "over".
Slab: kappa D = 1.2 over D = 10 voxels at step 0.5 (20 samples, the step
divides D): the discrete transmittance is exactly exp(-kappa D) and
g = c kappa dx is first order, so the radiance differs from
c (1 - exp(-kappa D)) + L0 exp(-kappa D) by the scheme's error, which for
this slab is sum_k c kappa dx e^{-kappa k dx} - c(1 - e^{-kappa D}), about
3% here: the test checks it within 1e-5 of that discrete sum, and within 4%
of the continuous closed form, and that halving the step halves the
difference (first order).

DPP_TEST_TARGET=cuda checks the CUDA target in place of the CPU.

usage: check_renderers.py DPPC RENDER_DPP
"""
import os
import subprocess
import sys
import tempfile

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import marcher  # noqa: E402

dppc, program = sys.argv[1], sys.argv[2]
COMPILED = "--target=" + os.environ.get("DPP_TEST_TARGET", "cpu")
work = tempfile.mkdtemp()
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from tally import check, finish  # noqa: E402


def rel_l2(a, b):
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-300))


def vec(v):
    return ",".join(repr(float(x)) for x in v)


def run(entry, vol, tf, params, target, tiles=None):
    """entry's image, without empty-space skipping (one occupied brick)"""
    np.save(os.path.join(work, "vol.npy"), vol)
    np.save(os.path.join(work, "tf.npy"), tf)
    np.save(os.path.join(work, "whole.npy"), np.ones((1, 1, 1), np.float32))
    out = os.path.join(work, f"{entry}.npy")
    (vscale, voff, spacing, eye, right, up, fwd, w, h, step, ns, bg) = params
    args = [os.path.join(work, "vol.npy"), os.path.join(work, "tf.npy"), repr(vscale), repr(voff), vec(spacing),
            os.path.join(work, "whole.npy"), str(1 << 30),
            vec(eye), vec(right), vec(up), vec(fwd), str(w), str(h), repr(step), str(ns), vec(bg)]
    if entry == "tsr":
        args.append(str(tiles))
    cmd = [dppc, "run", program, "--entry", entry, *args, "-o", out, *target]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)}: {r.stderr}")
    return np.load(out).astype(np.float64)


# a smooth blob with a hole, 12 x 10 x 14 voxels, anisotropic spacing
nz, ny, nx = 12, 10, 14
z, y, x = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing="ij")
r2 = ((x - 6.5) / 6) ** 2 + ((y - 4.5) / 5) ** 2 + ((z - 5.5) / 6) ** 2
vol = (np.clip(1 - r2, 0, 1) * (1 + 0.3 * np.sin(x + 2 * y))).astype(np.float32)
tf = np.array([[0, 0, 0, 0], [0.9, 0.3, 0.1, 0.05], [0.2, 0.8, 0.3, 0.4], [1.0, 1.0, 0.9, 1.2]], np.float32)
spacing = np.array([1.0, 1.2, 0.9])
w, h = 9, 7
center = np.array([nx - 1, ny - 1, nz - 1]) * spacing / 2
eye, right, up, fwd = marcher.camera(w, h, center + np.array([5.0, 8.0, -22.0]), center, 40.0)
step = 0.45
diag = float(np.linalg.norm(np.array([nx, ny, nz]) * spacing))
ns = int(np.ceil(diag / step))
bg = np.array([0.05, 0.1, 0.2])
# the parameters are f32: the reference takes them as the program sees them
f32 = lambda v: np.asarray(v, np.float32).astype(np.float64)  # noqa: E731
spacing, eye, right, up, fwd, bg, step = (f32(v) for v in (spacing, eye, right, up, fwd, bg, step))
step = float(step)
params = (1.0, 0.0, spacing, eye, right, up, fwd, w, h, step, ns, bg)
ref = marcher.render(vol, tf, 1.0, 0.0, spacing, eye, right, up, fwd, w, h, step, ns, bg)
check("the NumPy image is not blank", np.ptp(ref) > 0.1, f"range {np.ptp(ref)}")

images = {}
for entry in ("sr", "tsr", "aor", "over"):
    tol = 1e-4 if entry == "over" else 2e-6
    for target in (["--target=interp", "--f64"], ["--target=interp"], [COMPILED], [COMPILED, "--no-fuse"]):
        name = f"{entry} [{' '.join(target)}]"
        try:
            img = run(entry, vol, tf, params, target, tiles=3)
        except RuntimeError as e:
            check(name, False, str(e)[-2000:])
            continue
        err = rel_l2(img, ref)
        bound = 1e-9 if "--f64" in target else tol  # the interpreter never stops early
        check(name + " vs NumPy", img.shape == ref.shape and err <= bound, f"relative L2 {err:.3g} > {bound}")
        print(f"{name}: relative L2 against NumPy {err:.3g} (bound {bound})")
        if target == [COMPILED]:
            images[entry] = img
for entry in ("tsr", "aor", "over"):
    if entry in images and "sr" in images:
        err = rel_l2(images[entry], images["sr"])
        bound = 1e-4 if entry == "over" else 2e-6
        check(f"{entry} vs sr [{COMPILED}]", err <= bound, f"relative L2 {err:.3g}")
        print(f"{entry} vs sr [{COMPILED}]: relative L2 {err:.3g} (bound {bound})")

# the slab: every voxel the same value, straight through the box along z
slab = np.full((10, 4, 4), 0.5, np.float32)
kappa, c, bg_slab = 0.12, np.array([0.8, 0.5, 0.2]), np.array([0.3, 0.3, 0.3])
tf_slab = np.array([[c[0], c[1], c[2], kappa]] * 2, np.float32)
D = 10.0
eye_s, right_s, up_s, fwd_s = marcher.camera(1, 1, [1.5, 1.5, -30.0], [1.5, 1.5, 4.5], 1.0)
closed = c * (1 - np.exp(-kappa * D)) + bg_slab * np.exp(-kappa * D)
errors = []
for step_s in (0.5, 0.25):
    n_s = int(round(D / step_s))
    discrete = sum(c * kappa * step_s * np.exp(-kappa * step_s * k) for k in range(n_s)) + bg_slab * np.exp(-kappa * D)
    pars = (1.0, 0.0, np.ones(3), eye_s, right_s, up_s, fwd_s, 1, 1, step_s, n_s + 2, bg_slab)
    for entry in ("sr", "tsr", "aor", "over"):
        got = run(entry, slab, tf_slab, pars, [COMPILED], tiles=1)[0, 0]
        e_disc = float(np.max(np.abs(got - discrete)) / np.max(discrete))
        e_closed = float(np.max(np.abs(got - closed)) / np.max(closed))
        check(f"slab {entry} step {step_s}: the discrete sum", e_disc <= 1e-5, f"{e_disc:.3g}")
        check(f"slab {entry} step {step_s}: the closed form", e_closed <= 0.04, f"{e_closed:.3g}")
        if entry == "sr":
            errors.append(float(np.max(np.abs(got - closed))))
order = np.log2(errors[0] / errors[1]) if len(errors) == 2 and errors[1] > 0 else 0
check("slab: first order in the step", 0.9 <= order <= 1.1, f"fitted order {order:.3f}")
print(f"slab: error against the closed form {errors}, fitted order {order:.3f}")

# preclassification: where it commutes with interpolation (a constant
# colour, kappa linear in the value and never clamped: vscale 0.5 keeps the
# value in [0, 0.65]) the RGBA volume renders SR's image; with a varying
# colour it cannot (interpolated c times interpolated kappa is not the
# interpolated product)
tf_lin = np.array([[0.6, 0.5, 0.4, 0.0], [0.6, 0.5, 0.4, 0.9]], np.float32)
np.save(os.path.join(work, "vol.npy"), vol)
np.save(os.path.join(work, "tf.npy"), tf_lin)
outs = [os.path.join(work, f"rgba{i}.npy") for i in range(4)]
r = subprocess.run([dppc, "run", program, "--entry", "preclassify", os.path.join(work, "vol.npy"),
                    os.path.join(work, "tf.npy"), "0.5", "0.0", COMPILED] + sum((["-o", o] for o in outs), []),
                   capture_output=True, text=True, timeout=300)
if r.returncode == 0:
    out = os.path.join(work, "pre.npy")
    r = subprocess.run([dppc, "run", program, "--entry", "sr_rgba", *outs, vec(spacing), vec(eye), vec(right), vec(up),
                        vec(fwd), str(w), str(h), repr(step), str(ns), vec(bg), "-o", out, COMPILED],
                       capture_output=True, text=True, timeout=300)
if r.returncode == 0:
    pre = np.load(out).astype(np.float64)
    post = run("sr", vol, tf_lin, (0.5,) + params[1:], [COMPILED])
    err = rel_l2(pre, post)
    check("preclassified with a linear transfer function", err <= 2e-6, f"relative L2 {err:.3g}")
    print(f"preclassified vs sr, linear transfer function: relative L2 {err:.3g} (bound 2e-6)")
else:
    check("preclassify and sr_rgba run", False, r.stderr[-2000:])

# the plans: SR's unfused peak grows with samples x h x w, TSR's with a
# tile's share of it, the fused peak with neither
def plan(entry, no_fuse):
    sizes = ["nx=64", "ny=64", "nz=64", "ntf=256", "w=256", "h=256", "nsamples=200", "tiles=4",
             "obx=1", "oby=1", "obz=1", "brick=1073741824"]
    cmd = [dppc, "--emit=plan", program, "--entry", entry] + sum((["--size", x] for x in sizes), [])
    r = subprocess.run(cmd + (["--no-fuse"] if no_fuse else []), capture_output=True, text=True, timeout=60)
    line = [l for l in r.stdout.splitlines() if l.startswith("unfused:" if no_fuse else "fused:")]
    return int(line[0].split("peak ")[1].split()[0]) if line else -1


sr_unfused, tsr_unfused, sr_fused = plan("sr", True), plan("tsr", True), plan("sr", False)
per_sample = 200 * 256 * 256
check("sr unfused peak near samples x h x w x bytes", sr_unfused >= 16 * per_sample, f"{sr_unfused}")
check("tsr unfused peak about a quarter of sr's (4 tiles)", 0.2 <= tsr_unfused / sr_unfused <= 0.3,
      f"{tsr_unfused} / {sr_unfused}")
check("sr fused peak: volume, table and image", 0 < sr_fused < 0.01 * sr_unfused, f"{sr_fused}")
# tsr fused: sr's plus one tile of the image (its loop updates the image in place, and makes the
# first image in the same buffer)
tsr_fused, tile_bytes = plan("tsr", False), (256 // 4) * 256 * 12
check("tsr fused peak: sr's plus one tile", 0 < tsr_fused <= sr_fused + tile_bytes, f"{tsr_fused} vs {sr_fused} + {tile_bytes}")
print(f"plans at 64^3, 256x256, 200 samples: sr unfused {sr_unfused} bytes ({sr_unfused / per_sample:.1f} a sample), "
      f"tsr unfused {tsr_unfused}, sr fused {sr_fused}")

finish()
