"""meshes/unstructured.dpp against a float64 NumPy reference.

tetrahedralize: the six-tetrahedra (Kuhn) split of a small grid's cells has
the right count, every tetrahedron positively oriented (VTK's convention),
the cells' total volume, and is conforming (every inner face shared by two
tetrahedra, every boundary face by one).

tile: small meshes rendered on the CPU target (and once on the
interpreter) against a float64 reference written here: the same sample
positions (the ray's span in the box, sample k at t_near + (k + 1/2) step),
each sample's value by linear interpolation in the tetrahedron holding it
(found by brute force), the same classification (lookup's clamped linear
interpolation in the transfer function) and the over operator front to
back.  They differ by float32 rounding only: the bound is 1e-4 of the
image's largest value (the samples' float32 positions and barycentric
weights, a few ulps each, moved through a transfer function of slope at
most 50 per unit of value).  A field linear in x, y and z is where
trilinear and per-tetrahedron interpolation agree, so there the
unstructured render matches a trilinear reference too; on a smooth
nonlinear field the difference between the two interpolations is printed.
Rendering in several tiles of rows gives the image of one tile to the bit;
an eye inside the mesh sees what the reference sees.

usage: check_unstructured.py DPP_LIBRARY PROGRAM
"""
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "python"))
os.environ.setdefault("DPP_LIBRARY", sys.argv[1])
from tally import check, finish  # noqa: E402
import dpp  # noqa: E402

source = open(sys.argv[2]).read()
cpu = dpp.compile(source, target="cpu")
interp = dpp.compile(source, target="interp")


def mesh(prog, vol, spacing):
    pts, scal, tets = prog.tetrahedralize(vol, spacing)
    return np.array(pts, np.float32), np.array(scal, np.float32), np.array(tets, np.int32)


# ---- the split ----
rng = np.random.default_rng(7)
vol = rng.random((3, 4, 5)).astype(np.float32)
spacing = (1.0, 2.0, 0.5)
pts, scal, tets = mesh(cpu, vol, spacing)
cells = 2 * 3 * 4
check("six tetrahedra a cell", len(tets) == 6 * cells, f"{len(tets)}")
check("a point a voxel, its value", len(pts) == vol.size and np.array_equal(scal, vol.ravel()))
p = pts.astype(np.float64)
a, b, c = (p[tets[:, i]] - p[tets[:, 0]] for i in (1, 2, 3))
det = np.einsum("ij,ij->i", np.cross(a, b), c)
check("every tetrahedron positively oriented", bool((det > 0).all()), f"min det {det.min()}")
check("the cells' volume", abs(det.sum() / 6 - cells * 1.0 * 2.0 * 0.5) < 1e-9, f"{det.sum() / 6}")
faces = {}
for t in tets:
    for f in ((0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3)):
        key = tuple(sorted(t[list(f)]))
        faces[key] = faces.get(key, 0) + 1
boundary = 2 * (2 * 3 + 3 * 4 + 2 * 4) * 2  # two triangles a boundary square
counts = np.array(list(faces.values()))
check("conforming: faces shared by two inside, one on the boundary",
      counts.max() == 2 and (counts == 1).sum() == boundary, f"{np.bincount(counts)}")
pts_i, scal_i, tets_i = mesh(interp, vol, spacing)
check("the interpreter's split is the CPU's", np.array_equal(tets_i, tets) and np.array_equal(pts_i, pts))

# ---- rendering ----
TF = np.zeros((64, 4), np.float32)
s = np.linspace(0, 1, 64)
TF[:, 0] = s
TF[:, 1] = 1 - s
TF[:, 2] = 0.5
TF[:, 3] = 0.8 * np.clip(np.sin(6 * s) ** 2, 0, 1)


def camera(centre, diag, az, el, w, h, fov=35.0, dist=1.6, eye=None):
    off = np.array([np.cos(el) * np.sin(az), np.sin(el), -np.cos(el) * np.cos(az)])
    e = np.array(centre) + dist * diag * off if eye is None else np.array(eye, np.float64)
    fwd = -off / np.linalg.norm(off)
    right = np.cross(fwd, [0, 1, 0])
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    t = np.tan(np.radians(fov) / 2)
    f32 = lambda v: tuple(float(x) for x in np.asarray(v, np.float32))  # noqa: E731
    return f32(e), f32(right * t * w / h), f32(up * t), f32(fwd)


def lookup(tf, x):
    x = np.clip(x, 0, 1) * (len(tf) - 1)
    i = np.floor(x).astype(int)
    j = np.minimum(i + 1, len(tf) - 1)
    f = (x - i)[..., None]
    return tf[i] * (1 - f) + tf[j] * f


def reference(pts, scal, tets, cam, w, h, step, nsamples, box0, box1, vscale, voff, bg, trilinear=None):
    """float64: each sample's value in the tetrahedron holding it (or, with
    trilinear = (vol, spacing), the volume's trilinear sample there)."""
    eye, right, up, fwd = (np.array(v, np.float64) for v in cam)
    p = pts.astype(np.float64)
    tf = TF.astype(np.float64)
    p0 = p[tets[:, 0]]
    m = np.stack([p[tets[:, i]] - p0 for i in (1, 2, 3)], axis=2)  # [t][xyz][3]
    inv = np.linalg.inv(m)
    img = np.zeros((h, w, 3))
    for py in range(h):
        for px in range(w):
            u = (px + 0.5) / w * 2 - 1
            v = 1 - (py + 0.5) / h * 2
            d = fwd + u * np.array(right) + v * np.array(up)
            d /= np.linalg.norm(d)
            with np.errstate(divide="ignore", invalid="ignore"):
                ta, tb = (np.array(box0) - eye) / d, (np.array(box1) - eye) / d
            near = max(np.minimum(ta, tb).max(), 0.0)
            far = np.maximum(ta, tb).min()
            L, T = np.zeros(3), 1.0
            for k in range(nsamples):
                t = near + (k + 0.5) * step
                if not t < far:
                    break
                x = eye + t * d
                if trilinear is not None:
                    val = trilinear_at(trilinear[0], x / np.array(trilinear[1]))
                else:
                    lam = np.einsum("tij,tj->ti", inv, x - p0)
                    lam = np.concatenate([1 - lam.sum(1, keepdims=True), lam], axis=1)
                    inside = np.nonzero(lam.min(1) >= -1e-9)[0]
                    if len(inside) == 0:
                        continue
                    q = inside[-1]
                    val = (lam[q] * scal[tets[q]].astype(np.float64)).sum()
                c = lookup(tf, val * vscale + voff)
                g = c[:3] * (c[3] * step)
                L += T * g
                T *= np.exp(-c[3] * step)
            img[py, px] = L + np.array(bg) * T
    return img


def trilinear_at(vol, x):
    n = np.array(vol.shape[::-1])
    c = np.clip(x, 0, n - 1)
    i = np.minimum(np.floor(c).astype(int), n - 2)
    f = c - i
    out = 0.0
    for dz in (0, 1):
        for dy in (0, 1):
            for dx in (0, 1):
                wgt = (f[0] if dx else 1 - f[0]) * (f[1] if dy else 1 - f[1]) * (f[2] if dz else 1 - f[2])
                out += wgt * vol[i[2] + dz, i[1] + dy, i[0] + dx]
    return out


def render(prog, pts, scal, tets, cam, w, h, step, nsamples, box0, box1, vscale, voff, bg, tiles=1):
    rows = (h + tiles - 1) // tiles
    parts = []
    for r0 in range(0, h, rows):
        n = min(rows, h - r0)
        parts.append(np.array(prog.tile(pts, scal, tets, TF, vscale, voff, *cam, w, h, step, nsamples, bg,
                                         box0, box1, r0, n), np.float64).reshape(n, w, 3))
    return np.concatenate(parts)


def scene(vol, spacing, w=20, h=16, az=0.6, el=0.35, eye=None, step=0.4, prog=cpu, tiles=1, name=""):
    pts, scal, tets = mesh(cpu, vol, spacing)
    n = np.array(vol.shape[::-1]) - 1
    box0, box1 = (0.0, 0.0, 0.0), tuple(float(x) for x in n * np.array(spacing))
    centre = np.array(box1) / 2
    diag = float(np.linalg.norm(box1))
    cam = camera(centre, diag, az, el, w, h, eye=eye)
    nsamples = int(np.ceil(2 * diag / step))
    lo, hi = float(vol.min()), float(vol.max())
    vscale, voff = 1 / (hi - lo), -lo / (hi - lo)
    bg = (0.1, 0.1, 0.2)
    got = render(prog, pts, scal, tets, cam, w, h, step, nsamples, box0, box1, vscale, voff, bg, tiles)
    want = reference(pts, scal, tets, cam, w, h, step, nsamples, box0, box1, vscale, voff, bg)
    err = np.abs(got - want).max()
    print(f"{name}: max |dpp - float64 reference| {err:.3g} (image max {want.max():.3g})")
    check(f"{name}: within float32 rounding of the float64 reference", err <= 1e-4 * want.max(), f"{err}")
    check(f"{name}: not blank", np.abs(want - np.array(bg)).max() > 0.05, f"{want.max()}")
    return got, (pts, scal, tets, cam, w, h, step, nsamples, box0, box1, vscale, voff, bg)


z, y, x = np.meshgrid(np.arange(6), np.arange(7), np.arange(8), indexing="ij")
smooth = (np.sin(0.7 * x) * np.cos(0.5 * y) + 0.3 * z).astype(np.float32)
img, args = scene(smooth, (1.0, 1.0, 1.0), name="smooth field, outside")
tiled = render(cpu, *args, tiles=3)
check("three tiles of rows give one tile's image to the bit", np.array_equal(tiled, img))
scene(smooth, (1.0, 0.8, 1.3), az=2.4, el=-0.5, name="anisotropic spacing, from below")
scene(smooth, (1.0, 1.0, 1.0), eye=(3.3, 2.8, 2.1), az=0.9, el=0.2, name="eye inside the mesh")
interp_img, _ = scene(np.ascontiguousarray(smooth[:3, :4, :5]), (1.0, 1.0, 1.0), w=8, h=6, prog=interp, name="interpreter")

# a linear field: trilinear and per-tetrahedron interpolation agree
linear = (0.3 * x + 0.2 * y - 0.1 * z).astype(np.float32)
lin_img, lin_args = scene(linear, (1.0, 1.0, 1.0), name="linear field")
tri = reference(*lin_args, trilinear=(linear, (1.0, 1.0, 1.0)))
err = np.abs(lin_img - tri).max()
print(f"linear field: max |unstructured - trilinear| {err:.3g}")
check("linear field: the unstructured render is the trilinear one", err <= 1e-4 * tri.max(), f"{err}")
# a nonlinear field: how far per-tetrahedron linear is from trilinear
tri = reference(*args, trilinear=(smooth, (1.0, 1.0, 1.0)))
d = np.abs(img - tri)
print(f"smooth field: per-tetrahedron linear against trilinear interpolation: max {d.max():.3g}, "
      f"mean {d.mean():.3g} (image max {tri.max():.3g})")
finish()
