"""Empty-space skipping and early termination in renderers/render.dpp,
counted: the occupancy entry against a NumPy computation of the same grid,
every formulation's image with skipping equal to the image without it (the
skipped samples add exactly nothing), a negative control (a grid without the
one-voxel apron that trilinear sampling reads changes the image), and the
samples taken (dppc run --count-samples) on two volumes that are 90% empty:
a layer across the view, its front half translucent and its back half
opaque, where skipping and early termination must each cut the samples at
least 3x; and an opaque ball seen whole, where skipping must cut them at
least 3x and early termination at least 3x again of what skipping leaves
(alone it cuts little: most rays miss the ball and never stop).

usage: check_skipping.py DPPC RENDER_DPP   (DPP_TEST_TARGET=cuda for a GPU)
"""
import os
import subprocess
import sys
import tempfile

import numpy as np

dppc, program = sys.argv[1], sys.argv[2]
TARGET = "--target=" + os.environ.get("DPP_TEST_TARGET", "cpu")
work = tempfile.mkdtemp()
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from tally import check, finish  # noqa: E402


def path(name):
    return os.path.join(work, name)


def vec(v):
    return ",".join(repr(float(x)) for x in v)


def run(entry, args, target, count=True):
    """entry's array result and the volume samples it took"""
    out = path(f"{entry}_out.npy")
    cmd = [dppc, "run", program, "--entry", entry, *args, "-o", out, target, "--stats"]
    if count and target != "--target=interp":
        cmd.append("--count-samples")
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)}: {r.stderr}")
    taken = [int(line.split()[-4]) for line in r.stderr.splitlines() if line.endswith("volume samples taken")]
    return np.load(out), (taken[0] if taken else -1)


def occupancy_numpy(vol, tf, vscale, voff, brick, apron=True):
    """the grid as render.dpp's occupancy entry defines it, in float64"""
    nz, ny, nx = vol.shape
    nb = [(n + brick - 1) // brick for n in vol.shape]
    knots = np.arange(len(tf)) / max(len(tf) - 1, 1)
    kappa = np.abs(tf[:, 3].astype(np.float64))
    grid = np.zeros(nb, np.float32)
    for c in range(nb[0]):
        for b in range(nb[1]):
            for a in range(nb[2]):
                reach = brick + 1 if apron else brick
                block = vol[c * brick:c * brick + reach, b * brick:b * brick + reach, a * brick:a * brick + reach]
                lo, hi = float(block.min()), float(block.max())
                if apron and (0 in (a, b, c) or a == nb[2] - 1 or b == nb[1] - 1 or c == nb[0] - 1):
                    lo, hi = min(lo, 0.0), max(hi, 0.0)
                s0, s1 = lo * vscale + voff, hi * vscale + voff
                lo, hi = min(s0, s1) - 1e-4, max(s0, s1) + 1e-4
                inside = kappa[(knots >= lo) & (knots <= hi)]
                ends = np.interp(np.clip([lo, hi], 0, 1), knots, kappa)
                grid[c, b, a] = max(inside.max() if inside.size else 0.0, ends.max())
    return grid


def render_args(vol_file, tf_file, grid_file, brick, camera):
    return [vol_file, tf_file, "1", "0", "1,1,1", grid_file, str(brick), *camera]


# ---- a small blob: the grid, and every formulation's image with and without skipping
nz, ny, nx = 20, 18, 22
z, y, x = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing="ij")
r = np.sqrt(((x - 12) / 7.0) ** 2 + ((y - 8) / 6.0) ** 2 + ((z - 9) / 6.5) ** 2)
blob = np.clip(1.5 * (1 - r), 0, 1).astype(np.float32)
np.save(path("blob.npy"), blob)
tf = np.zeros((32, 4), np.float32)
tf[:, 0], tf[:, 1], tf[:, 2] = 1.0, 0.7, 0.4
tf[6:, 3] = np.linspace(0.05, 1.5, 26)  # zero extinction below 6/31
np.save(path("tf.npy"), tf)
np.save(path("whole.npy"), np.ones((1, 1, 1), np.float32))
brick = 4
nb = [(n + brick - 1) // brick for n in blob.shape]
grid, _ = run("occupancy", [path("blob.npy"), path("tf.npy"), "1", "0", str(brick), *map(str, nb)], TARGET)
want = occupancy_numpy(blob, tf, 1.0, 0.0, brick)
check("occupancy grid shape", grid.shape == want.shape, f"{grid.shape} vs {want.shape}")
check("occupancy grid: empty bricks where NumPy finds them", np.array_equal(grid == 0, want == 0),
      f"{int((grid == 0).sum())} empty vs {int((want == 0).sum())}")
check("occupancy grid: largest extinction per brick", np.allclose(grid, want, rtol=1e-6, atol=1e-7),
      f"max difference {np.abs(grid - want).max():.3g}")
empty = float((grid == 0).mean())
check("the blob's grid has empty and occupied bricks", 0.2 < empty < 0.9, f"{empty:.2f} empty")
np.save(path("grid.npy"), grid)
np.save(path("no_apron.npy"), occupancy_numpy(blob, tf, 1.0, 0.0, brick, apron=False))

# ---- the knots inside each brick's range, at their edges: tables of 1 to
# 1000 entries whose extinction has isolated spikes (a knot one place off
# changes a brick's value by its spike), voxels at the knots' own positions
# and a bias that puts a brick's lo or hi within rounding of a knot; the
# knots part computed in f32 as the program does (which knots are inside is
# then exact), the table at lo and hi in float64 (within 1e-4: its slopes
# at the spikes are steep; a spike's knot left out or taken in is 100x)
def occupancy_f32_knots(vol, tf, vscale, voff, brick):
    f = np.float32
    nb = [(n + brick - 1) // brick for n in vol.shape]
    ntf = len(tf)
    knots = np.arange(ntf, dtype=np.float32) / f(max(ntf - 1, 1))
    kappa = np.abs(tf[:, 3]).astype(np.float32)
    wd = tf[:, 3].astype(np.float64)  # the table is read at lo and hi, then the |kappa| taken
    grid = np.zeros(nb, np.float32)
    for c in range(nb[0]):
        for b in range(nb[1]):
            for a in range(nb[2]):
                block = vol[c * brick:c * brick + brick + 1, b * brick:b * brick + brick + 1,
                            a * brick:a * brick + brick + 1]
                lo, hi = f(block.min()), f(block.max())
                if 0 in (a, b, c) or a == nb[2] - 1 or b == nb[1] - 1 or c == nb[0] - 1:
                    lo, hi = min(lo, f(0)), max(hi, f(0))
                s0, s1 = f(f(lo * f(vscale)) + f(voff)), f(f(hi * f(vscale)) + f(voff))
                lo, hi = f(min(s0, s1) - f(1e-4)), f(max(s0, s1) + f(1e-4))
                inside = kappa[(knots >= lo) & (knots <= hi)]
                ends = np.interp(np.clip([float(lo), float(hi)], 0, 1), knots.astype(np.float64), wd) if ntf > 1 \
                    else [wd[0], wd[0]]
                grid[c, b, a] = max(float(inside.max()) if inside.size else 0.0, *np.abs(ends))
    return grid


rng = np.random.default_rng(11)
for ntf in (1, 2, 3, 5, 32, 255, 256, 1000):
    tfk = np.zeros((ntf, 4), np.float32)
    tfk[:, :3] = 0.5
    tfk[:, 3] = rng.random(ntf).astype(np.float32) * 0.01
    spikes = rng.choice(ntf, size=max(1, ntf // 7), replace=False)
    tfk[spikes, 3] = rng.choice([-1.0, 1.0], spikes.size) * (1.0 + rng.random(spikes.size) * 9.0)
    np.save(path("tfk.npy"), tfk)
    # each brick's voxels a few knots apart (so its range holds few knots),
    # some between knots
    zk, yk, xk = np.meshgrid(np.arange(9), np.arange(11), np.arange(13), indexing="ij")
    index = (rng.integers(0, ntf, 1)[0] + (zk + 2 * yk + 3 * xk) // 4 + rng.integers(0, 2, zk.shape)) % ntf
    volk = (index / max(ntf - 1, 1)).astype(np.float32)
    between = rng.random(volk.shape) < 0.1
    volk[between] += (rng.random(int(between.sum())) / max(ntf - 1, 1)).astype(np.float32)
    np.save(path("volk.npy"), volk)
    for vscale, voff in ((1.0, 0.0), (1.0, 1e-4), (1.0, -1e-4), (-1.25, 0.9)):
        nbk = [(n + brick - 1) // brick for n in volk.shape]
        gk, _ = run("occupancy", [path("volk.npy"), path("tfk.npy"), repr(vscale), repr(voff), str(brick),
                                  *map(str, nbk)], TARGET, count=False)
        wk = occupancy_f32_knots(volk, tfk, vscale, voff, brick)
        bad = ~np.isclose(gk, wk, rtol=1e-4, atol=1e-6)
        check(f"occupancy grid, {ntf} knots, scale {vscale} offset {voff}: the knots inside each range",
              not bad.any(), f"{int(bad.sum())} bricks differ, the first {gk[bad][:3]} vs {wk[bad][:3]}")

camera = [vec([10.5, 8.5, -30]), vec([0.32, 0, 0]), vec([0, 0.3, 0]), vec([0, 0, 1]), "40", "36", "0.5", "80",
          vec([0.1, 0.1, 0.2])]
for target in ["--target=interp", TARGET]:
    for entry in ["sr", "tsr", "aor", "over"]:
        extra = ["3"] if entry == "tsr" else []
        full, _ = run(entry, render_args(path("blob.npy"), path("tf.npy"), path("whole.npy"), 1 << 30, camera) + extra,
                      target)
        skip, _ = run(entry, render_args(path("blob.npy"), path("tf.npy"), path("grid.npy"), brick, camera) + extra,
                      target)
        check(f"{entry} on {target[9:]}: skipping leaves the image unchanged", np.array_equal(full, skip),
              f"max difference {np.abs(full - skip).max():.3g}")
        if entry == "sr":
            # negative control: a grid without the apron skips samples that read a neighbour brick's voxels
            bad, _ = run(entry, render_args(path("blob.npy"), path("tf.npy"), path("no_apron.npy"), brick, camera),
                         target)
            err = float(np.linalg.norm(bad - full) / np.linalg.norm(full))
            check(f"sr on {target[9:]}: negative control, a grid without the apron changes the image",
                  err > 1e-3, f"relative L2 {err:.3g}")
            print(f"{target[9:]}: a grid without the apron changes sr's image by {err:.3g} relative L2")

# the same samples are taken by the compiled target as by the interpreter
_, interp_n = run("sr", render_args(path("blob.npy"), path("tf.npy"), path("grid.npy"), brick, camera),
                  "--target=interp")
_, compiled_n = run("sr", render_args(path("blob.npy"), path("tf.npy"), path("grid.npy"), brick, camera), TARGET)
check("sr takes the same samples compiled as interpreted", interp_n == compiled_n > 0, f"{compiled_n} vs {interp_n}")

# ---- 90% empty, half opaque: a layer across the view a sixth of the way in, a
# tenth of the depth thick, its front half translucent and its back half opaque;
# the camera sees only the layer (every ray crosses it)
n = 96
layer = np.zeros((n, n, n), np.float32)
z0, z1 = 16, 16 + n // 10
layer[z0:(z0 + z1) // 2] = 0.3   # translucent: kappa 0.05 a voxel
layer[(z0 + z1) // 2:z1] = 1.0   # opaque: kappa 8 a voxel
check("the layer volume is 90% empty", abs((layer == 0).mean() - 0.9) < 0.01, f"{(layer == 0).mean():.3f} empty")
np.save(path("layer.npy"), layer)
tf_layer = np.zeros((11, 4), np.float32)
tf_layer[:, :3] = (0.9, 0.8, 0.6)
tf_layer[3, 3], tf_layer[10, 3] = 0.05, 8.0   # kappa at 0.3 and 1.0, 0 at 0 (linear between)
np.save(path("tf_layer.npy"), tf_layer)
brick = 4
nb = [(n + brick - 1) // brick] * 3
grid, _ = run("occupancy", [path("layer.npy"), path("tf_layer.npy"), "1", "0", str(brick), *map(str, nb)], TARGET)
np.save(path("layer_grid.npy"), grid)
c = (n - 1) / 2
camera = [vec([c, c, -2.0 * n]), vec([0.1, 0, 0]), vec([0, 0.1, 0]), vec([0, 0, 1]), "48", "48", "0.5", str(3 * n),
          vec([0.1, 0.1, 0.2])]
whole = render_args(path("layer.npy"), path("tf_layer.npy"), path("whole.npy"), 1 << 30, camera)
skipping = render_args(path("layer.npy"), path("tf_layer.npy"), path("layer_grid.npy"), brick, camera)
img_none, none = run("sr", whole, TARGET)   # sr walks every sample of the ray
img_skip, skip = run("sr", skipping, TARGET)
img_et, et = run("over", whole, TARGET)     # over stops at transmittance 1e-4
img_both, both = run("over", skipping, TARGET)
check("layer: the image unchanged by skipping", np.array_equal(img_none, img_skip) and np.array_equal(img_et, img_both))
err = float(np.abs(img_et - img_none).max() / np.abs(img_none).max())
check("layer: early termination changes the image by less than 1e-3", err < 1e-3, f"{err:.3g}")
check("layer: skipping alone cuts the samples taken at least 3x", none >= 3 * skip, f"{none} / {skip} = {none / skip:.2f}")
check("layer: early termination alone cuts them at least 3x", none >= 3 * et, f"{none} / {et} = {none / et:.2f}")
print(f"layer {n}^3 (90% empty; translucent then opaque, z {z0} to {z1}), 48x48, {3 * n} samples a ray: samples "
      f"taken: neither {none}, skipping {skip} ({none / skip:.2f}x fewer), early termination {et} "
      f"({none / et:.2f}x fewer), both {both} ({none / both:.1f}x fewer)")

# ---- 90% empty, an opaque ball: the samples taken, counted
n = 96
z, y, x = np.meshgrid(*(np.arange(n),) * 3, indexing="ij")
c = (n - 1) / 2
rad = np.sqrt((x - c) ** 2 + (y - c) ** 2 + (z - c) ** 2) / n
ball = np.clip((0.288 - rad) * n, 0, 1).astype(np.float32)
occupied_voxels = float((ball > 0).mean())
check("the ball volume is about 90% empty", 0.85 <= 1 - occupied_voxels <= 0.95, f"{1 - occupied_voxels:.3f} empty")
np.save(path("ball.npy"), ball)
tf_ball = np.zeros((64, 4), np.float32)
tf_ball[:, 0], tf_ball[:, 1], tf_ball[:, 2] = 1.0, 0.6, 0.3
tf_ball[8:, 3] = np.linspace(4, 16, 56)
np.save(path("tf_ball.npy"), tf_ball)
nb = [(n + brick - 1) // brick] * 3
grid, _ = run("occupancy", [path("ball.npy"), path("tf_ball.npy"), "1", "0", str(brick), *map(str, nb)], TARGET)
np.save(path("ball_grid.npy"), grid)
camera = [vec([c, c, -2.0 * n]), vec([0.3, 0, 0]), vec([0, 0.3, 0]), vec([0, 0, 1]), "64", "64", "0.5", str(3 * n),
          vec([0.1, 0.1, 0.2])]
whole = render_args(path("ball.npy"), path("tf_ball.npy"), path("whole.npy"), 1 << 30, camera)
skipping = render_args(path("ball.npy"), path("tf_ball.npy"), path("ball_grid.npy"), brick, camera)
img_none, none = run("sr", whole, TARGET)
img_skip, skip = run("sr", skipping, TARGET)
img_et, et = run("over", whole, TARGET)
img_both, both = run("over", skipping, TARGET)
check("ball: sr image unchanged by skipping", np.array_equal(img_none, img_skip))
check("ball: over image unchanged by skipping", np.array_equal(img_et, img_both))
err = float(np.linalg.norm(img_both - img_none) / np.linalg.norm(img_none))
check("ball: over with both cuts matches sr within early termination's 1e-4", err < 1e-3, f"relative L2 {err:.3g}")
check("ball: skipping cuts the samples taken at least 3x", none >= 3 * skip, f"{none} / {skip} = {none / skip:.2f}")
check("ball: early termination cuts what skipping leaves at least 3x", skip >= 3 * both,
      f"{skip} / {both} = {skip / both:.2f}")
hit = float((np.abs(img_none - np.array([0.1, 0.1, 0.2])).sum(-1) > 1e-3).mean())
print(f"ball {n}^3 ({1 - occupied_voxels:.1%} empty, {(grid != 0).mean():.1%} of {brick}^3 bricks occupied), "
      f"64x64, {3 * n} samples a ray: samples taken: neither {none}, skipping {skip} ({none / skip:.2f}x fewer), "
      f"early termination alone {et} ({none / et:.2f}x: only the {hit:.0%} of rays that reach the ball can stop), "
      f"both {both} ({skip / both:.2f}x fewer than skipping alone, {none / both:.1f}x fewer than neither)")
finish()
