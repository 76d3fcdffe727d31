"""An independent NumPy ray marcher for renderers/render.dpp, in float64.

It follows the same model and the same sample positions, written from the
definitions rather than from the dpp code: the camera's rays, their span
inside the box [-1/2, n - 1/2] voxels (in world units, times the spacing),
samples at t_near + (k + 1/2) step, trilinear sampling with the language's
border rule (clamped to the outer voxel centres inside the box, 0 outside),
linear lookup in the transfer-function table, and front-to-back
emission-absorption: L = sum_k g_k T_k + L0 T_end with T_k = prod_{j<k}(1 - alpha_j).
"""
import numpy as np


def camera(w, h, eye, target, fov_deg, world_up=(0.0, 1.0, 0.0)):
    """right and up scaled by tan(fov/2) (right also by the aspect ratio)."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    fwd = target - eye
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, world_up)
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    t = np.tan(np.radians(fov_deg) / 2)
    return eye, right * t * w / h, up * t, fwd


def trilinear(vol, p):
    """vol[z][y][x]; p = (x, y, z) voxel coordinates, one point."""
    n = np.array([vol.shape[2], vol.shape[1], vol.shape[0]])
    if np.any(n == 0) or not np.all((p >= -0.5) & (p <= n - 0.5)):
        return 0.0
    c = np.clip(p, 0, n - 1)
    i0 = np.floor(c).astype(int)
    i1 = np.minimum(i0 + 1, n - 1)
    t = c - i0
    def at(ix, iy, iz):
        return float(vol[iz, iy, ix])
    c00 = at(i0[0], i0[1], i0[2]) + t[0] * (at(i1[0], i0[1], i0[2]) - at(i0[0], i0[1], i0[2]))
    c01 = at(i0[0], i1[1], i0[2]) + t[0] * (at(i1[0], i1[1], i0[2]) - at(i0[0], i1[1], i0[2]))
    c10 = at(i0[0], i0[1], i1[2]) + t[0] * (at(i1[0], i0[1], i1[2]) - at(i0[0], i0[1], i1[2]))
    c11 = at(i0[0], i1[1], i1[2]) + t[0] * (at(i1[0], i1[1], i1[2]) - at(i0[0], i1[1], i1[2]))
    c0 = c00 + t[1] * (c01 - c00)
    c1 = c10 + t[1] * (c11 - c10)
    return c0 + t[2] * (c1 - c0)


def lookup(tf, s):
    if np.isnan(s):
        return tf[0]
    n = len(tf)
    if n <= 1:
        return tf[0]
    pos = min(max(s, 0.0), 1.0) * (n - 1)
    i0 = int(np.floor(pos))
    i1 = min(i0 + 1, n - 1)
    return tf[i0] + (pos - i0) * (tf[i1] - tf[i0])


def pixel_dir(px, py, w, h, right, up, fwd):
    """the unit direction of pixel (py, px)'s ray, as render.dpp's ray_dir"""
    u = (px + 0.5) / w * 2 - 1
    v = 1 - (py + 0.5) / h * 2
    d = fwd + u * right + v * up
    return d / np.linalg.norm(d)


def render(vol, tf, vscale, voff, spacing, eye, right, up, fwd, w, h, step, nsamples, background, border=0.5):
    """border: the box reaches this far past the outer voxel centres, in
    voxels: 0.5 is the sampler's own border; 0 clips at the centres (which
    drops the half-voxel shell the sampler blends, for negative controls)."""
    vol = np.asarray(vol, float)
    tf = np.asarray(tf, float)
    spacing = np.asarray(spacing, float)
    n = np.array([vol.shape[2], vol.shape[1], vol.shape[0]], float)
    lo, hi = -border * spacing, (n - 1 + border) * spacing
    img = np.zeros((h, w, 3))
    with np.errstate(divide="ignore", invalid="ignore"):
        for py in range(h):
            for px in range(w):
                d = pixel_dir(px, py, w, h, right, up, fwd)
                a, b = (lo - eye) / d, (hi - eye) / d
                near, far = np.fmin(a, b), np.fmax(a, b)
                t0, t1 = max(np.nanmax(near), 0.0), np.nanmin(far)
                radiance, trans = np.zeros(3), 1.0
                for k in range(nsamples):
                    t = t0 + (k + 0.5) * step
                    if not t < t1:
                        continue
                    s = trilinear(vol, (eye + t * d) / spacing) * vscale + voff
                    c = lookup(tf, s)
                    radiance += c[:3] * (c[3] * step) * trans
                    trans *= np.exp(-c[3] * step)
                img[py, px] = radiance + np.asarray(background, float) * trans
    return img
