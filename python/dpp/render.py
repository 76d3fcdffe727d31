"""dpp.render: the project's volume renderers (renderers/render.dpp) from
Python, with dpprender's scene model and options: the same camera, transfer
functions and empty-space skipping, so that an image equals dpprender's for
the same volume and options."""
import math
import os

import numpy as np

from . import compile as _compile
from ._lib import lib

TF_SIZE = 256
PRESETS = {
    "gray": [(0, 0, 0, 0, 0), (1, 1, 1, 1, 0.2)],
    "fire": [(0, 0, 0, 0, 0), (0.3, 0.6, 0.1, 0, 0.01), (0.6, 1, 0.5, 0.1, 0.06), (1, 1, 1, 0.8, 0.3)],
    "mixing": [(0, 0, 0, 0, 0), (0.08, 0, 0, 0, 0), (0.3, 1, 0.6, 0.2, 0.08), (0.5, 1, 0.9, 0.6, 0.15),
               (0.7, 0.3, 0.5, 1, 0.08), (1, 0.1, 0.2, 0.5, 0.02)],
    "mri": [(0, 0, 0, 0, 0), (0.3, 0, 0, 0, 0), (0.45, 0.5, 0.18, 0.12, 0.015), (0.62, 0.75, 0.42, 0.3, 0.03),
            (0.8, 0.95, 0.85, 0.7, 0.125), (1, 1, 1, 0.95, 0.2)],
}
_VOXEL = {np.dtype(np.uint8): "u8", np.dtype(np.uint16): "u16", np.dtype(np.float16): "f16",
          np.dtype(np.float32): "f32"}
MAX_SAMPLES = 1 << 24
_programs = {}


def _renderers_dir():
    env = os.environ.get("DPP_RENDERERS")
    if env:
        return env
    here = os.path.dirname(os.path.abspath(__file__))
    for d in (os.path.join(here, "renderers"), os.path.join(os.path.dirname(os.path.dirname(here)), "renderers")):
        if os.path.exists(os.path.join(d, "render.dpp")):
            return d
    raise FileNotFoundError("dpp.render: render.dpp not found; set DPP_RENDERERS to the renderers folder")


def _program(target, voxel, float64, skip):
    key = (target, voxel, float64, skip)
    if key not in _programs:
        path = os.path.join(_renderers_dir(), "render.dpp")
        # without skipping, SKIP is bound to false (as dpprender --no-skip):
        # no sample computes a brick
        types = {"Voxel": voxel} if skip else {"Voxel": voxel, "SKIP": "false"}
        _programs[key] = _compile(path, target=target, types=types, float64=float64, check_ops="off")
    return _programs[key]


def transfer_function(tf="gray"):
    """A 256-entry (r, g, b, kappa) float32 table: from a preset name, from
    control points [(value, r, g, b, kappa), ...] (value in [0, 1], not
    decreasing), as dpprender builds it, or a (256, 4) table as it is."""
    if isinstance(tf, str):
        if tf not in PRESETS:
            raise ValueError(f"tf must be one of {', '.join(PRESETS)} or control points, not {tf!r}")
        tf = PRESETS[tf]
    a = np.asarray(tf, dtype=np.float64)
    if a.shape == (TF_SIZE, 4):
        return a.astype(np.float32)
    if a.ndim != 2 or a.shape[1] != 5 or len(a) == 0:
        raise ValueError(f"control points must be rows of (value, r, g, b, kappa), not shape {a.shape}")
    if (a[:, 0] < 0).any() or (a[:, 0] > 1).any() or (a[:, 4] < 0).any() or (np.diff(a[:, 0]) < 0).any():
        raise ValueError("control points need values in [0, 1], not decreasing, and kappa >= 0")
    out = np.zeros((TF_SIZE, 4), np.float32)
    for i in range(TF_SIZE):
        s = i / (TF_SIZE - 1)
        j = 0
        while j + 1 < len(a) and a[j + 1, 0] < s:
            j += 1
        p, q = a[j], a[min(j + 1, len(a) - 1)]
        t = (s - p[0]) / (q[0] - p[0]) if q[0] > p[0] else 0.0
        t = min(max(t, 0.0), 1.0)
        out[i] = [p[1] + t * (q[1] - p[1]), p[2] + t * (q[2] - p[2]), p[3] + t * (q[3] - p[3]),
                  p[4] + t * (q[4] - p[4])]
    return out


def _normalize(v):
    n = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    return [x / n for x in v]


def _cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def render(volume, method="sr", size=(512, 512), *, spacing=(1.0, 1.0, 1.0), tf="gray", value_range=None,
           azimuth=30.0, elevation=20.0, distance=1.6, fov=30.0, up="y", step=0.5, density=1.0,
           background=(0.0, 0.0, 0.0), tiles=4, brick="auto", target="cpu", float64=False):
    """Renders volume ([nz][ny][nx] of uint8, uint16, float16 or float32,
    x the fastest axis) with method "sr", "tsr", "aor" or "over" and
    returns the linear image, float32 [h][w][3] (float64 with float64=True).

    The options are dpprender's: spacing (x, y, z) in world units, tf a
    preset, control points or a 256x4 table (kappa per voxel of the smallest
    spacing, scaled by density), value_range the values the transfer
    function's [0, 1] spans (default: the volume's range), the orbit angles
    in degrees, distance in volume diagonals, fov vertical, up the axis that
    is up on screen, step in voxels, brick the empty-space skipping brick
    (None: none; "auto", as dpprender: 8 on the GPU, none on the CPU, where
    the brick test costs more than the samples it saves)."""
    vol = np.asarray(volume)
    if vol.dtype not in _VOXEL:
        raise TypeError(f"the volume must be uint8, uint16, float16 or float32, not {vol.dtype}")
    if vol.ndim != 3 or min(vol.shape) < 1:
        raise ValueError(f"the volume must be [nz][ny][nx] with every extent at least 1, not shape {vol.shape}")
    vol = np.ascontiguousarray(vol)
    if method not in ("sr", "tsr", "aor", "over"):
        raise ValueError(f"method must be sr, tsr, aor or over, not {method!r}")
    w, h = (int(size[0]), int(size[1]))
    if not (1 <= w <= 16384 and 1 <= h <= 16384):
        raise ValueError(f"size must be (w, h) from 1 to 16384, not {size}")
    if not (fov > 0 and fov < 180) or not distance > 0.5 or not step > 0 or not density >= 0:
        raise ValueError("fov must be in (0, 180), distance above 0.5, step above 0 and density not negative")
    if up not in ("x", "y", "z"):
        raise ValueError(f"up is 'x', 'y' or 'z', not {up!r}")
    sp = [float(s) for s in spacing]
    if len(sp) != 3 or not all(np.isfinite(sp)) or min(sp) < np.finfo(np.float32).tiny or max(sp) > 3e38:
        raise ValueError(f"spacing must be three positive numbers in float32's normal range, not {spacing}")
    if vol.dtype.kind == "f" and not np.isfinite(vol).all():
        bad = np.argwhere(~np.isfinite(vol))[0]
        raise ValueError(f"voxel (x {bad[2]}, y {bad[1]}, z {bad[0]}) is not finite; dpp renders finite volumes only")
    table = transfer_function(tf)
    lo, hi = (float(vol.min()), float(vol.max())) if value_range is None else map(float, value_range)
    if isinstance(brick, str):
        if brick != "auto":
            raise ValueError(f"brick is a brick size, None or 'auto', not {brick!r}")
        brick = 8 if target == "cuda" else None
    elif brick is not None and not (isinstance(brick, (int, np.integer)) and brick >= 0):
        raise ValueError(f"brick is a brick size (0: none), None or 'auto', not {brick!r}")
    prog = _program(target, _VOXEL[vol.dtype], float64, bool(brick))
    n = [float(vol.shape[2]), float(vol.shape[1]), float(vol.shape[0])]
    centre = [(n[i] - 1) / 2 * sp[i] for i in range(3)]
    sz = [n[i] * sp[i] for i in range(3)]
    diag = math.sqrt(sz[0] * sz[0] + sz[1] * sz[1] + sz[2] * sz[2])
    az, el = azimuth * math.pi / 180, elevation * math.pi / 180
    c = "xyz".index(up)
    a0, b0 = (c + 1) % 3, (c + 2) % 3
    offset = [0.0, 0.0, 0.0]
    offset[a0] = math.cos(el) * math.sin(az)
    offset[b0] = -math.cos(el) * math.cos(az)
    offset[c] = math.sin(el)
    if c == 1:
        offset[0] = math.cos(el) * math.sin(az)
        offset[2] = -math.cos(el) * math.cos(az)
    eye = [centre[i] + distance * diag * offset[i] for i in range(3)]
    fwd = _normalize([centre[i] - eye[i] for i in range(3)])
    world_up = [0.0, 0.0, 0.0]
    world_up[c] = 1.0
    right = _normalize(_cross(fwd, world_up))
    upv = _cross(right, fwd)
    t = math.tan(fov * math.pi / 360)
    right = [x * (t * w / h) for x in right]
    upv = [x * t for x in upv]
    vox = min(sp)
    stepw = step * vox
    steps = math.ceil(diag / stepw)
    if steps > MAX_SAMPLES:
        raise ValueError(f"step {step} gives {steps} samples a ray, more than {MAX_SAMPLES}")
    span = hi - lo if hi > lo else 1.0
    tfk = table.copy()
    tfk[:, 3] = (tfk[:, 3].astype(np.float64) * density / vox).astype(np.float32)
    inputs = {"vol": vol, "tf": tfk, "vscale": 1.0 / span, "voff": (0.0 - lo) / span, "spacing": sp,
              "occ": np.ones((1, 1, 1), np.float32), "brick": 1 << 30, "eye": eye, "right": right, "up": upv,
              "fwd": fwd, "w": w, "h": h, "step": stepw, "nsamples": int(steps), "background": list(background),
              "tiles": int(tiles)}
    if brick:
        b = min(int(brick), max(vol.shape))
        occ_inputs = dict(inputs, brick=b, obz=-(-vol.shape[0] // b), oby=-(-vol.shape[1] // b),
                          obx=-(-vol.shape[2] // b))
        occ = _call(prog, "occupancy", occ_inputs)
        if occ.dtype == np.float64 and target == "interp":
            # as dpprender: the interpreter's float64 grid narrowed away from zero
            f = occ.astype(np.float32)
            occ = np.where(f < occ, np.nextafter(f, np.float32(np.inf)), f).astype(np.float32)
        inputs.update(occ=occ, brick=b)
    image = _call(prog, method, inputs)
    if not np.isfinite(image).all():
        y, x, ch = np.argwhere(~np.isfinite(image))[0]
        raise ValueError(f"pixel ({x}, {y}) of the image is not finite ({'rgb'[ch]}): a transfer function's colours "
                         f"or kappa, or density {density}, too large")
    return image


def _call(prog, entry, inputs):
    e = prog[entry]
    return e(*[inputs[name] for name, _ in e.params])
