"""render.dpp's surface entry (the isosurface ray-marched) against its
closed form on a field whose isosurface is known exactly.

The volume holds v = x (its voxel's x index), which trilinear sampling
reproduces exactly inside the box, so the surface at iso = 4.3 is the plane
x = 4.3 with the normal (1, 0, 0): each ray that reaches the plane from the
x < 4.3 side must hit it exactly there (the linear refinement between the
two samples around it is exact for a linear field), with shade
0.15 + 0.85 |dir.x| in the transfer function's colour, and a ray that never
reaches it the background.  Checked on the interpreter and the CPU (and
the GPU with DPP_TEST_TARGET=cuda).  The shade does not show where on the
ray the hit is, so a ball (v = 10 - the distance from its centre) checks that:
the pixels that hit are those whose rays pass the centre nearer than the
radius (with a margin for the trilinear field's error), and not those of
another radius (the control).  Then dpprender on a procedural volume (an
image with a lit surface and background) and its error without --value.

usage: check_surface.py DPPC RENDER_DPP [DPPRENDER]
"""
import os
import subprocess
import sys
import tempfile

import numpy as np

dppc, program = sys.argv[1], sys.argv[2]
dpprender = sys.argv[3] if len(sys.argv) > 3 else None
target = os.environ.get("DPP_TEST_TARGET", "cpu")
work = tempfile.mkdtemp()
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from tally import check, finish  # noqa: E402
from marcher import pixel_dir  # noqa: E402

nz, ny, nx = 8, 9, 10
vol = np.broadcast_to(np.arange(nx, dtype=np.float32), (nz, ny, nx)).copy()
np.save(os.path.join(work, "vol.npy"), vol)
tf = np.array([[0.9, 0.8, 0.7, 1.0]], np.float32)
np.save(os.path.join(work, "tf.npy"), tf)
W, H, step = 24, 20, 0.25


def camera(fwd):
    """(fwd, right, up) of a camera looking along fwd, z up, 30 degrees of
    vertical field of view (right and up scaled as dpprender scales them)"""
    fwd = fwd / np.linalg.norm(fwd)
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right = right / np.linalg.norm(right) * np.tan(np.radians(15)) * W / H
    up = np.cross(right, fwd)
    return fwd, right, up / np.linalg.norm(up) * np.tan(np.radians(15))


eye = np.array([-12.0, 4.1, 3.2])
fwd, right, up = camera(np.array([1.0, 0.05, -0.03]))
background = np.array([0.1, 0.2, 0.3])


def vec(v):
    return ",".join(repr(float(x)) for x in v)


def render(iso, tgt):
    out = os.path.join(work, f"surface_{tgt}_{iso}.npy")
    args = [os.path.join(work, "vol.npy"), os.path.join(work, "tf.npy"), "1", "0", "1,1,1", vec(eye), vec(right),
            vec(up), vec(fwd), str(W), str(H), str(step), "200", vec(background), str(iso)]
    r = subprocess.run([dppc, "run", program, "--entry", "surface", *args, "-o", out, "--target=" + tgt],
                       capture_output=True, text=True, timeout=600)
    if r.returncode != 0:
        raise SystemExit(f"dppc run --entry surface failed on {tgt}:\n{r.stderr}")
    return np.load(out)


def expected(iso):
    """per pixel: the shade where the ray crosses x = iso inside the box
    (away from its other faces by a voxel, where the clamped border and the
    half-voxel gradient stencil leave the linear field), else None"""
    img = np.full((H, W, 3), np.nan)
    for py in range(H):
        for px in range(W):
            d = pixel_dir(px, py, W, H, right, up, fwd).astype(np.float32).astype(np.float64)
            t = (iso - eye[0]) / d[0]
            p = eye + t * d
            if 0.5 < p[1] < ny - 1.5 and 0.5 < p[2] < nz - 1.5:
                img[py, px] = tf[0, :3] * (0.15 + 0.85 * abs(d[0]))
    return img


for tgt in ["interp", target]:
    got = render(4.3, tgt)
    want = expected(4.3)
    inside = ~np.isnan(want[..., 0])
    err = np.abs(got[inside] - want[inside]).max()
    check(f"{tgt}: pixels that see the plane", inside.sum() > W * H // 3)
    check(f"{tgt}: surface shade within {err:.2e} of 0.15 + 0.85 |dir.x| on the plane x = 4.3", err < 1e-5)
    missed = np.all(np.abs(got - background) < 1e-7, axis=-1)
    check(f"{tgt}: no ray that reaches the plane shows the background", not np.any(missed & inside))

# a ball: v = 10 - the distance from the centre, whose surface at 5 is the
# sphere of radius 5 (to the trilinear error, a fraction of a voxel):
# each pixel whose ray passes the centre nearer than iso by a margin must
# hit, each farther by the margin must miss; and against another radius
# (the control) they must not all agree
n = 16
z, y, x = np.mgrid[0:n, 0:n, 0:n].astype(np.float64)
centre = np.array([7.3, 7.6, 7.4])  # (x, y, z)
np.save(os.path.join(work, "vol.npy"),
        (10 - np.sqrt((x - centre[0]) ** 2 + (y - centre[1]) ** 2 + (z - centre[2]) ** 2)).astype(np.float32))
eye = centre + np.array([-30.0, 2.0, 1.5])
fwd, right, up = camera(centre - eye)


def ray_miss_distance():
    dist = np.zeros((H, W))
    for py in range(H):
        for px in range(W):
            d = pixel_dir(px, py, W, H, right, up, fwd)
            c = centre - eye
            dist[py, px] = np.linalg.norm(c - np.dot(c, d) * d)
    return dist


dist = ray_miss_distance()
for tgt in ["interp", target]:
    img = render(5.0, tgt)
    hit = ~np.all(np.abs(img - background) < 1e-7, axis=-1)
    sure = np.abs(dist - 5.0) > 0.35
    check(f"{tgt}: ball: hit pixels are those whose ray passes within the radius ({sure.sum()} sure pixels)",
          np.array_equal(hit[sure], (dist < 5.0)[sure]) and hit.sum() > 20)
    other = np.abs(dist - 6.0) > 0.35
    check(f"{tgt}: ball: control: against radius 6 they differ", not np.array_equal(hit[other], (dist < 6.0)[other]))

if dpprender:
    png = os.path.join(work, "mixing_surface.png")
    npy = os.path.join(work, "mixing_surface.npy")
    r = subprocess.run([dpprender, "--procedural", "48", "--method", "surface", "--value", "127.5", "--size",
                        "64x48", "--target", target, "-o", png, "--npy", npy], capture_output=True, text=True)
    check(f"dpprender --method surface: exit {r.returncode} {r.stderr.strip()}", r.returncode == 0)
    if r.returncode == 0:
        img = np.load(npy)
        lit = np.any(img > 0.05, axis=-1).mean()
        check(f"dpprender --method surface on the mixing layer: {lit:.0%} of the pixels lit", 0.2 < lit < 0.98)
    r = subprocess.run([dpprender, "--procedural", "16", "--method", "surface", "--size", "8x8", "-o", png],
                       capture_output=True, text=True)
    check("dpprender --method surface without --value: an error", r.returncode == 1 and "needs --value" in r.stderr)
finish()
