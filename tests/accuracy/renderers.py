"""The renderers of renderers/render.dpp on hard numerical cases, each
against a closed form or the same discrete sum in float64, with the bound it
states and a negative control (the weaker setting, expected to exceed it).

Most cases are one ray along +z through a column of voxels (a volume of
nz x 1 x 1, one pixel), so the float64 reference is a NumPy sum over the
same sample positions: sample k at z = -1/2 + (k + 1/2) step while inside
the box, its value interpolated linearly between voxel centres (constant in
the outer half voxels), looked up linearly in the transfer function.

Flush to zero: none on either target (the CPU kernels are compiled without
fast-math, NVRTC without -ftz), so float32 keeps its subnormals; the log-space
entries never need them.

usage: renderers.py DPPC RENDER_DPP   (DPP_TEST_TARGET=cuda for a GPU)
"""
import math
import os
import subprocess
import sys
import tempfile

import numpy as np

dppc, program = sys.argv[1], sys.argv[2]
TARGET = "--target=" + os.environ.get("DPP_TEST_TARGET", "cpu")
work = tempfile.mkdtemp()
here = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(here, ".."))
sys.path.insert(0, os.path.join(here, "..", "renderers"))
from tally import check, finish  # noqa: E402
import marcher  # noqa: E402

EYE_Z = -10.0


def vec(v):
    """scalars as float32 values, so that every target and mode reads the same numbers"""
    return ",".join(repr(float(np.float32(x))) for x in v)


def render(entry, vol, tf, step, nsamples, background, eye=(0, 0, EYE_Z), fwd=(0, 0, 1), size=(1, 1), target=None,
           scale=1e-3, extra=()):
    """entry's image (h, w, 3 or 4) for vol[z][y][x] and tf rows (r, g, b, kappa)"""
    vp, tp, wp = (os.path.join(work, f) for f in ("vol.npy", "tf.npy", "whole.npy"))
    np.save(vp, np.asarray(vol, np.float32))
    np.save(tp, np.asarray(tf, np.float32))
    np.save(wp, np.ones((1, 1, 1), np.float32))
    fwd = np.asarray(fwd, float) / np.linalg.norm(fwd)
    side = np.cross(fwd, (0, 1, 0)) if abs(fwd[1]) < 0.9 else np.cross(fwd, (1, 0, 0))
    right = side / np.linalg.norm(side) * scale
    up = np.cross(right / scale, fwd) * scale
    out = os.path.join(work, "img.npy")
    w, h = size
    args = [vp, tp, "1", "0", "1,1,1", wp, str(1 << 30), vec(eye), vec(right), vec(up), vec(fwd), str(w), str(h),
            vec([step]), str(nsamples), vec(background)]
    if entry == "tsr":
        args.append("1")
    r = subprocess.run([dppc, "run", program, "--entry", entry, *args, "-o", out, target or TARGET, *extra],
                       capture_output=True, text=True, timeout=900)
    if r.returncode != 0:
        raise RuntimeError(f"{entry}: {r.stderr}")
    return np.load(out).astype(np.float64), (right, up, fwd)


def column(values, tf, step):
    """float64 samples of a ray along +z: per sample (r, g, b, kappa)"""
    nz = len(values)
    z = -0.5 + (np.arange(int(math.ceil(nz / step)) + 2) + 0.5) * step
    z = z[z < nz - 0.5]
    v = np.interp(np.clip(z, 0, nz - 1), np.arange(nz), np.asarray(values, float))
    tf = np.asarray(tf, float)
    knots = np.linspace(0, 1, len(tf))
    return np.stack([np.interp(np.clip(v, 0, 1), knots, tf[:, i]) for i in range(4)], axis=1)


def discrete(samples, step, background):
    """L = sum_k g_k T_k + L0 T, g = c kappa dx, in float64; and tau"""
    depth = samples[:, 3] * step
    tau = np.concatenate([[0.0], np.cumsum(depth)])
    light = (samples[:, :3] * depth[:, None] * np.exp(-tau[:-1])[:, None]).sum(0)
    return light + np.asarray(background) * math.exp(-tau[-1]), tau[-1]


def nsamples_for(nz, step):
    return int(math.ceil(nz / step)) + 1


def rel(a, b):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b)) / np.maximum(np.abs(b), 1e-300)))


# ---- a constant slab: L = c (1 - e^{-kappa d}) + L0 e^{-kappa d}, the g = c kappa dx scheme first order
nz, kappa, c, bg = 10, 0.3, 0.8, (0.25, 0.25, 0.25)
tf = [[c, c, c, kappa]] * 2
exact = c * (1 - math.exp(-kappa * nz)) + bg[0] * math.exp(-kappa * nz)
steps = [0.7, 0.37, 0.19, 0.097, 0.049]  # none divides the slab's length
errors = []
for step in steps:
    img, _ = render("sr", np.ones((nz, 1, 1)), tf, step, nsamples_for(nz, step), bg)
    want, _ = discrete(column(np.ones(nz), tf, step), step, bg)
    check(f"slab, step {step}: sr equals the float64 discrete sum within 1e-5", rel(img[0, 0], want) <= 1e-5,
          f"{rel(img[0, 0], want):.3g}")
    errors.append(abs(img[0, 0, 0] - exact) / exact)
order = np.polyfit(np.log(steps), np.log(errors), 1)[0]
check("slab: the g = c kappa dx scheme converges with fitted order >= 0.9", order >= 0.9, f"order {order:.3f}")
check("slab: finest step within 1% of the closed form", errors[-1] <= 0.01, f"{errors[-1]:.3g}")
check("negative control: the coarsest step exceeds the finest step's 1%", errors[0] > 0.01, f"{errors[0]:.3g}")
# the c alpha variant (sr_alpha: g = c (1 - e^{-kappa dx})) is exact for a slab whose length the step divides
img, _ = render("sr_alpha", np.ones((nz, 1, 1)), tf, 0.5, nsamples_for(nz, 0.5), bg)
check("sr_alpha is exact for a slab (step 0.5) within float32 rounding", rel(img[0, 0, 0], exact) <= 1e-6,
      f"{rel(img[0, 0, 0], exact):.3g}")
img, _ = render("sr", np.ones((nz, 1, 1)), tf, 0.5, nsamples_for(nz, 0.5), bg)
check("negative control: sr (g = c kappa dx) is not, at the same step", rel(img[0, 0, 0], exact) > 1e-3,
      f"{rel(img[0, 0, 0], exact):.3g}")
print(f"slab: relative error against the closed form at steps {steps}: "
      + ", ".join(f"{e:.3g}" for e in errors) + f"; fitted order {order:.3f}")

# ---- a linear ramp of extinction: tau = kappa1 nz / 2 in closed form
nz, k1 = 21, 0.5
values = np.arange(nz) / (nz - 1)
tf = [[1, 1, 1, 0.0], [1, 1, 1, k1]]
ramp_err = []
for step in (0.3, 0.15, 0.075):
    img, _ = render("sr_log", values.reshape(nz, 1, 1), tf, step, nsamples_for(nz, step), (0, 0, 0))
    want, tau = discrete(column(values, tf, step), step, (0, 0, 0))
    check(f"ramp, step {step}: tau equals the float64 discrete sum within 1e-5", rel(img[0, 0, 3], tau) <= 1e-5,
          f"{rel(img[0, 0, 3], tau):.3g}")
    ramp_err.append(abs(img[0, 0, 3] - k1 * nz / 2) / (k1 * nz / 2))
    # the midpoint rule is exact on a linear ramp; only the last, partial interval errs, by at most kappa1 step
    check(f"ramp, step {step}: tau within kappa1 step of the closed form", abs(img[0, 0, 3] - k1 * nz / 2) <= k1 * step,
          f"{img[0, 0, 3]} vs {k1 * nz / 2}")
    check(f"ramp, step {step}: radiance equals the float64 discrete sum within 1e-5", rel(img[0, 0, :3], want) <= 1e-5,
          f"{rel(img[0, 0, :3], want):.3g}")
    # white emission: L = 1 - e^{-tau}; g = L_e alpha gives it exactly here, the paper's g = L_e kappa dx
    # to first order in the step (the negative control)
    alpha_img, _ = render("sr_alpha", values.reshape(nz, 1, 1), tf, step, nsamples_for(nz, step), (0, 0, 0))
    closed = 1 - math.exp(-k1 * nz / 2)
    check(f"ramp, step {step}: sr_alpha's radiance within 1e-5 of 1 - e^(-tau)", rel(alpha_img[0, 0, 0], closed) <= 1e-5,
          f"{rel(alpha_img[0, 0, 0], closed):.3g}")
    if step == 0.3:
        check("negative control: sr's radiance (g = c kappa dx) is 1e-3 or more off at step 0.3",
              rel(img[0, 0, 0], closed) > 1e-3, f"{rel(img[0, 0, 0], closed):.3g}")
print("ramp: tau's relative error against kappa1 nz / 2: " + ", ".join(f"{e:.3g}" for e in ramp_err))

# ---- optical depth up to 200: -log T in log space, where the product underflows
nz, step = 100, 0.5
for tau_want in (50, 100, 150, 200):
    tf = [[0, 0, 0, tau_want / nz]] * 2
    img, _ = render("sr_log", np.ones((nz, 1, 1)), tf, step, nsamples_for(nz, step), (1, 1, 1))
    _, tau = discrete(column(np.ones(nz), tf, step), step, (1, 1, 1))
    check(f"tau {tau_want}: sr_log's -log T within 1e-5 relative", rel(img[0, 0, 3], tau) <= 1e-5,
          f"{img[0, 0, 3]} vs {tau}")
    prod, _ = render("sr", np.ones((nz, 1, 1)), tf, step, nsamples_for(nz, step), (1, 1, 1))
    with np.errstate(divide="ignore"):
        minus_log = -math.log(prod[0, 0, 0]) if prod[0, 0, 0] > 0 else math.inf
    if tau_want == 200:
        check("negative control: tau 200 by the running product: T underflows to 0", minus_log == math.inf,
              f"-log T = {minus_log}")
    print(f"tau {tau_want}: sr_log {img[0, 0, 3]:.7g}, product -log T {minus_log:.7g}")

# ---- a bright emitter (L_e = 1e30) behind tau = 150 of absorber
nz, step = 100, 0.5
values = np.where(np.arange(nz) < 75, 0.25, 0.75)
tf = [[0, 0, 0, 0], [0, 0, 0, 2.0], [0, 0, 0, 1.0], [1e30, 1e30, 1e30, 0.05], [1e30, 1e30, 1e30, 0.05]]
samples = column(values, tf, step)
want, tau = discrete(samples, step, (0, 0, 0))
img, _ = render("sr_log", values.reshape(nz, 1, 1), tf, step, nsamples_for(nz, step), (0, 0, 0))
err = abs(math.log(img[0, 0, 0]) - math.log(want[0])) if img[0, 0, 0] > 0 else math.inf
check("bright emitter behind tau 150: sr_log within 1e-4 in log space", err <= 1e-4,
      f"log L {math.log(img[0, 0, 0]) if img[0, 0, 0] > 0 else '-inf'} vs {math.log(want[0])}")
f64acc, _ = render("sr_f64", values.reshape(nz, 1, 1), tf, step, nsamples_for(nz, step), (0, 0, 0))
err64 = abs(math.log(f64acc[0, 0, 0]) - math.log(want[0])) if f64acc[0, 0, 0] > 0 else math.inf
check("bright emitter behind tau 150: float64 accumulation (sr_f64) within 1e-4 in log space", err64 <= 1e-4,
      f"{f64acc[0, 0, 0]:.6g}")
prod, _ = render("sr", values.reshape(nz, 1, 1), tf, step, nsamples_for(nz, step), (0, 0, 0))
check("negative control: the running product gives 0 for the bright emitter", prod[0, 0, 0] == 0, f"{prod[0, 0, 0]}")
print(f"bright emitter: L = {want[0]:.6g} (float64), sr_log {img[0, 0, 0]:.6g} (log error {err:.3g}), "
      f"sr {prod[0, 0, 0]:.3g}")

# ---- thin media over 10^6 samples: kappa dx = 1e-8, below 2^-25, so 1 - alpha rounds to 1
nz, step = 100, 1e-4
kappa = 1e-8 / step
tf = [[1, 1, 1, kappa]] * 2
n = nsamples_for(nz, step)
want, tau = discrete(column(np.ones(nz), tf, step), step, (0.5, 0.5, 0.5))
results = {}
for entry in ("sr_log", "sr_f64", "sr_log_plain", "sr_compensated", "sr"):
    img, _ = render(entry, np.ones((nz, 1, 1)), tf, step, n, (0.5, 0.5, 0.5))
    results[entry] = rel(img[0, 0, :3], want)
# pairwise sums (--pairwise: a ray's reduces folded as a cascade) in place of compensated ones
img, _ = render("sr_log_plain", np.ones((nz, 1, 1)), tf, step, n, (0.5, 0.5, 0.5), extra=["--pairwise"])
results["sr_log_plain --pairwise"] = rel(img[0, 0, :3], want)
check("thin media: log space with compensated sums within 1e-5", results["sr_log"] <= 1e-5, f"{results['sr_log']:.3g}")
check("thin media: float64 accumulation (sr_f64) within 1e-5", results["sr_f64"] <= 1e-5, f"{results['sr_f64']:.3g}")
check("negative control: the running product (1 - alpha rounds to 1) exceeds 1e-3", results["sr"] > 1e-3,
      f"{results['sr']:.3g}")
check("thin media: log space with pairwise sums (sr_log_plain --pairwise) within 1e-5",
      results["sr_log_plain --pairwise"] <= 1e-5, f"{results['sr_log_plain --pairwise']:.3g}")
check("negative control: log space with plain sums exceeds 1e-5", results["sr_log_plain"] > 1e-5,
      f"{results['sr_log_plain']:.3g}")
check("negative control: compensated sums alone do not fix the product's transmittance",
      results["sr_compensated"] > 1e-3, f"{results['sr_compensated']:.3g}")
print(f"thin media, {n} samples of kappa dx = 1e-8: relative error " +
      ", ".join(f"{k} {v:.3g}" for k, v in results.items()))

# ---- a sharp transfer-function peak: kappa 4 per voxel over 0.5 voxel of a ramp; the
# error against samples per voxel, and the coarsest sampling within 5% (the
# g = c kappa dx scheme is first order: the error halves with the step, and
# below 4 samples per voxel the peak is aliased, hit or missed by luck)
nz = 50
values = np.arange(nz) / (nz - 1)
s_tab = np.linspace(0, 1, 1024)
peak = np.exp(-0.5 * ((s_tab - 0.5) / (0.25 / (nz - 1))) ** 2)  # a Gaussian 0.25 voxel wide (sd)
tf = np.stack([np.full_like(s_tab, 1.0), 0.5 + 0.5 * s_tab, 1 - s_tab, 4 * peak], axis=1)
ref_step = 1 / 256
reference, _ = discrete(column(values, tf, ref_step), ref_step, (0, 0, 0))
finer, _ = discrete(column(values, tf, ref_step / 2), ref_step / 2, (0, 0, 0))
reference = 2 * finer - reference  # Richardson: the scheme is first order
peak_err = {}
for spv in (0.5, 1, 2, 4, 8, 16, 32):
    img, _ = render("sr", values.reshape(nz, 1, 1), tf, 1 / spv, nsamples_for(nz, 1 / spv), (0, 0, 0))
    peak_err[spv] = rel(img[0, 0], reference)
enough = min((spv for spv, e in peak_err.items() if all(peak_err[f] <= 0.05 for f in peak_err if f >= spv)),
             default=None)
check("sharp peak: 32 samples per voxel within 5% of the converged reference", peak_err[32] <= 0.05,
      f"{peak_err[32]:.3g}")
check("negative control: half a sample per voxel misses the peak by more than 5%", peak_err[0.5] > 0.05,
      f"{peak_err[0.5]:.3g}")
check("sharp peak: the error falls as sampling refines", peak_err[32] < peak_err[4] < peak_err[0.5])
print("sharp peak (kappa 4 per voxel, 0.25 voxel wide): relative error at samples per voxel " +
      ", ".join(f"{k:g}: {v:.3g}" for k, v in peak_err.items()) + f"; within 5% from {enough} samples per voxel on")

# ---- rays that miss or graze the box, a camera inside, an empty volume
rng = np.random.default_rng(7)
blob = rng.random((6, 5, 7)).astype(np.float32)
tf = [[0, 0, 0, 0], [1, 0.5, 0.2, 0.8], [0.2, 0.9, 1, 1.5]]
bg = (0.1, 0.2, 0.3)
for entry in ("sr", "tsr", "aor", "over", "sr_log", "sr_compensated", "sr_f64", "sr_alpha"):
    img, _ = render(entry, blob, tf, 0.5, 40, bg, eye=(30, 2, -10), fwd=(0, 0, 1), size=(4, 4))
    check(f"{entry}: rays that miss the box give the background exactly", np.array_equal(img[..., :3],
          np.broadcast_to(np.float32(bg), img[..., :3].shape).astype(np.float64)))
    empty, _ = render(entry, np.zeros((6, 5, 7)), [[1, 1, 1, 0], [1, 1, 1, 0]], 0.5, 40, bg, eye=(3, 2, -10),
                      size=(5, 4), scale=0.4)
    check(f"{entry}: an empty volume gives the background exactly", np.array_equal(empty[..., :3],
          np.broadcast_to(np.float32(bg), empty[..., :3].shape).astype(np.float64)))
# the negative control of the two checks above: rays that cross the blob differ from the background
img, _ = render("sr", blob, tf, 0.5, 40, bg, eye=(3, 2, -10), size=(5, 4), scale=0.4)
check("negative control: rays that cross the blob are not the background",
      not np.array_equal(img, np.broadcast_to(np.float32(bg), img.shape).astype(np.float64)))
# grazing: rays along the box's faces and edges, and a camera inside
cases = [("graze a face", (3, -0.5, -10), (0, 0, 1)), ("graze an edge", (-0.5, -0.5, -10), (0, 0, 1)),
         ("camera inside", (3.1, 2.2, 2.7), (0.3, 0.2, 1))]
for name, eye, fwd in cases:
    img, (right, up, f) = render("sr", blob, tf, 0.25, 80, bg, eye=eye, fwd=fwd, size=(3, 3), scale=0.3)
    want = marcher.render(blob, np.asarray(tf, float), 1.0, 0.0, (1, 1, 1), np.asarray(eye, float), right, up, f, 3, 3,
                          0.25, 80, np.asarray(bg))
    err = float(np.abs(img - want).max())
    check(f"{name}: finite and within 1e-5 of the float64 marcher", np.isfinite(img).all() and err <= 1e-5,
          f"max difference {err:.3g}")
# the clip follows the sampler's border: clipping at the outer voxel centres instead (the negative
# control) drops the half-voxel shell the sampler blends, and changes a whole view of the blob
eye, fwd = (3, 2, -10), (0, 0, 1)
img, (right, up, f) = render("sr", blob, tf, 0.25, 80, bg, eye=eye, fwd=fwd, size=(9, 8), scale=0.35)
args = (blob, np.asarray(tf, float), 1.0, 0.0, (1, 1, 1), np.asarray(eye, float), right, up, f, 9, 8, 0.25, 80,
        np.asarray(bg))
at_border, at_centres = marcher.render(*args), marcher.render(*args, border=0.0)
err_border = float(np.linalg.norm(img - at_border) / np.linalg.norm(at_border))
err_centres = float(np.linalg.norm(img - at_centres) / np.linalg.norm(at_centres))
check("clipped at the sampler's border: within 1e-5 of the marcher", err_border <= 1e-5, f"{err_border:.3g}")
check("negative control: clipping at the outer voxel centres changes the image by more than 1e-3",
      err_centres > 1e-3, f"{err_centres:.3g}")
print(f"clipping: at the sampler's border {err_border:.3g} relative L2 from the marcher; "
      f"at the outer voxel centres {err_centres:.3g}")

# ---- the float64 reference: every renderer compiled with each f32 made f64 (--f64 on a
# compiled target) against the interpreter's float64 mode on the same view; the two
# evaluate the same operations in double, so they agree to a few double roundings
# (the compiled reductions are reordered: 1e-12 relative allows for that)
view = dict(eye=(3.3, 2.1, -10), size=(6, 5), scale=0.4)
f64_entries = ("sr", "tsr", "aor", "over", "sr_compensated", "sr_log", "sr_log_plain", "sr_f64", "sr_alpha")
f64_errs = {}
for entry in f64_entries:
    ref, _ = render(entry, blob, tf, 0.25, 80, bg, target="--target=interp", extra=["--f64"], **view)
    img, _ = render(entry, blob, tf, 0.25, 80, bg, extra=["--f64"], **view)
    err = f64_errs[entry] = float(np.abs(img - ref).max() / np.abs(ref).max())
    check(f"{entry} compiled in float64: within 1e-12 of the interpreter's float64 render", err <= 1e-12,
          f"{err:.3g}")
f32_img, _ = render("sr", blob, tf, 0.25, 80, bg, **view)
ref, _ = render("sr", blob, tf, 0.25, 80, bg, target="--target=interp", extra=["--f64"], **view)
err32 = float(np.abs(f32_img - ref).max() / np.abs(ref).max())
check("negative control: sr in float32 differs from the float64 render by more than 1e-9", err32 > 1e-9,
      f"{err32:.3g}")
# and it is double all through: the plain running product at tau 200, which underflows in float32
nz, step = 100, 0.5
deep = [[0, 0, 0, 200 / nz]] * 2
prod64, _ = render("sr", np.ones((nz, 1, 1)), deep, step, nsamples_for(nz, step), (1, 1, 1), extra=["--f64"])
_, tau = discrete(column(np.ones(nz), deep, step), step, (1, 1, 1))
minus_log = -math.log(prod64[0, 0, 0]) if prod64[0, 0, 0] > 0 else math.inf
check("tau 200: sr's running product compiled in float64 gives -log T within 1e-12 relative",
      rel(minus_log, tau) <= 1e-12, f"{minus_log} vs {tau}")
print("float64 compiled against the interpreter's float64 mode (max relative): " +
      ", ".join(f"{k} {v:.2g}" for k, v in f64_errs.items()))
print(f"float64 compiled: sr float32 differs from the float64 reference by {err32:.3g} (max relative); "
      f"tau 200 product in float64 -log T = {minus_log:.15g}")
# ---- NaN and Inf voxels.  The policy: a sample that is NaN looks up the
# transfer function's entry 0 (the language's lookup rule), an infinite one its
# last entry (lookup clamps), so a render stays finite and the rays that
# never read a bad voxel are unchanged; dpprender refuses such volumes with
# an error naming the first bad voxel (tests/renderers/dpprender_cli.py).
bad = blob.copy()
bad[2, 2, 3] = np.nan
bad[4, 1, 5] = np.inf
clean_img, _ = render("sr", blob, tf, 0.25, 80, bg, eye=(3, 2, -10), size=(7, 6), scale=0.3)
bad_img, _ = render("sr", bad, tf, 0.25, 80, bg, eye=(3, 2, -10), size=(7, 6), scale=0.3)
changed = np.any(bad_img != clean_img, axis=-1)
check("NaN and Inf voxels: every pixel finite", np.isfinite(bad_img).all(), f"{int((~np.isfinite(bad_img)).sum())} not")
check("NaN and Inf voxels: only some rays change", 0 < changed.sum() < changed.size,
      f"{int(changed.sum())} of {changed.size}")
raw = subprocess.run([dppc, "run", os.path.join(here, "raw_samples.dpp"), "--entry", "raw_sum",
                      os.path.join(work, "vol.npy"), "2", "3", "64", TARGET], capture_output=True, text=True,
                     timeout=120)
check("negative control: raw samples through the NaN voxel sum to NaN", raw.returncode == 0 and
      raw.stdout.split()[-1].lower() == "nan", raw.stdout + raw.stderr)
print(f"NaN and Inf voxels: {int(changed.sum())} of {changed.size} pixels change, all finite; "
      f"raw samples through the NaN voxel sum to {raw.stdout.split()[-1] if raw.stdout else '?'}")
finish()
