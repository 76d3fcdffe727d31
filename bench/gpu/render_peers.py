#!/usr/bin/env python3
"""The paper's array-library renderers on the scene `dpprender --scene` wrote.

Marshak et al. (EGPGV 2021) wrote volume renderers in PyTorch as array
programs; this renders the same scene (volume, transfer function, camera,
step: bench/cpu/peers.py read_scene) with
  pytorch sr       every sample of every ray at once: positions [h][w][S][3],
                   trilinear samples (grid_sample), classification, an
                   exclusive cumprod of (1 - alpha) and a sum (memory
                   proportional to the image times the samples a ray);
  pytorch tsr      sr over horizontal tiles of --tiles rows' worth, in turn;
  pytorch aor      a loop over the S steps, back to front, each step one
                   array operation over all rays (the paper's Algorithm 1);
  torch.compile    sr compiled by torch.compile (its compile time excluded);
  jax aor          aor as a lax.fori_loop, jitted;
  jax scan         every sample, composited by lax.associative_scan with the
                   over operator (its last element is the ray's);
the emission-absorption model of renderers/render.dpp: sample k of a ray at
t = t_near + (k + 1/2) step inside the box [-1/2, n - 1/2] voxels, value
s = sample * vscale + voff, colour and kappa by linear interpolation in the
table, g = rgb kappa step, alpha = 1 - exp(-kappa step).  Each image is
compared with dpp's float64 render (--ref); a formulation that runs out of
memory is reported as such (ms null, "error").  One JSON object a
measurement on stdout: bench, tool, method, fused (false: each array
operation is a kernel of its own; torch.compile's and jax's own fusion
aside), target, device, n, img, samples (slots a ray times rays), ms (the
median of --repeat after a first run), peak_bytes (the library's peak
device allocation in the run), rel_l2, date, commit.

usage: render_peers.py SCENE_DIR --ref REF.npy [--device cuda] [--repeat 3]
       [--methods sr,tsr,aor,compile,jax_aor,jax_scan] [--tiles 8] [--label NAME]
"""
import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "cpu"))
import peers  # noqa: E402  (bench/cpu/peers.py)

ap = argparse.ArgumentParser()
ap.add_argument("scene")
ap.add_argument("--ref", required=True, help="dpp's float64 render of the scene (.npy, [h][w][3])")
ap.add_argument("--device", default="cuda")
ap.add_argument("--repeat", type=int, default=3)
ap.add_argument("--methods", default="sr,tsr,aor,compile,jax_aor,jax_scan")
ap.add_argument("--tiles", type=int, default=8)
ap.add_argument("--label", default=None, help="the scene's name in the output (default: the folder's)")
args = ap.parse_args()

S_, VOL, TF = peers.read_scene(args.scene)
REF = np.load(args.ref).astype(np.float64)
W, H, STEP, NS = int(S_["w"]), int(S_["h"]), float(S_["step"]), int(S_["nsamples"])
NZ, NY, NX = VOL.shape
FACTS = peers.facts()


def emit(**fields):
    fields.update(FACTS)
    fields.update(bench="render", fused=False, img=f"{W}x{H}", n="x".join(map(str, VOL.shape[::-1])),
                  samples=NS * W * H, scene=args.label or os.path.basename(os.path.normpath(args.scene)))
    print(json.dumps(fields), flush=True)


def timed(run, sync):
    """the median of args.repeat runs after a first one, and the last image"""
    img = run()
    sync()
    times = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        img = run()
        sync()
        times.append((time.perf_counter() - t0) * 1e3)
    return float(np.median(times)), img


# ---- PyTorch ----

def torch_setup():
    import torch
    dev = torch.device(args.device)
    f = dict(dtype=torch.float32, device=dev)
    vol = torch.from_numpy(np.ascontiguousarray(VOL, dtype=np.float32))[None, None].to(dev)  # [1][1][z][y][x]
    tf = torch.from_numpy(TF).to(dev)
    eye, right, up, fwd = (torch.tensor(S_[k], **f) for k in ("eye", "right", "up", "fwd"))
    spacing = torch.tensor(S_["spacing"], **f)
    n = torch.tensor([NX, NY, NZ], **f)
    y, x = torch.meshgrid(torch.arange(H, **f), torch.arange(W, **f), indexing="ij")
    u = (x + 0.5) / W * 2.0 - 1.0
    v = 1.0 - (y + 0.5) / H * 2.0
    d = fwd + u[..., None] * right + v[..., None] * up
    d = d / torch.linalg.vector_norm(d, dim=-1, keepdim=True)
    lo, hi = -0.5 * spacing, (n - 0.5) * spacing
    a, b = (lo - eye) / d, (hi - eye) / d
    near = torch.clamp(torch.minimum(a, b).amax(dim=-1), min=0.0)
    far = torch.maximum(a, b).amin(dim=-1)
    bg = torch.tensor(S_["background"], **f)
    return torch, dict(vol=vol, tf=tf, eye=eye, spacing=spacing, n=n, dir=d, near=near, far=far, bg=bg)


def torch_classify(torch, R, dirs, near, far, k):
    """(g [..][3], alpha [..]) of samples k ([S] or a scalar) of the rays
    given by dirs [..][3], near and far [..]"""
    t = near[..., None] + (k + 0.5) * STEP if k.dim() else near + (k + 0.5) * STEP
    dd = dirs[..., None, :] if k.dim() else dirs
    p = (R["eye"] + t[..., None] * dd) / R["spacing"]  # voxel coordinates, x fastest
    n = R["n"]
    inside = (t < (far[..., None] if k.dim() else far)) & ((p >= -0.5) & (p <= n - 0.5)).all(dim=-1)
    grid = p / (n - 1) * 2.0 - 1.0  # align_corners: -1 and 1 are the first and last voxels' centres
    shape = grid.shape[:-1]
    smp = torch.nn.functional.grid_sample(R["vol"], grid.reshape(1, 1, 1, -1, 3), mode="bilinear",
                                          padding_mode="border", align_corners=True).reshape(shape)
    s = smp * S_["vscale"] + S_["voff"]
    ntf = R["tf"].shape[0]
    pos = torch.clamp(s, 0.0, 1.0) * (ntf - 1)
    f0 = torch.floor(pos)
    i0 = f0.long()
    i1 = torch.clamp(i0 + 1, max=ntf - 1)
    w = (pos - f0)[..., None]
    c = R["tf"][i0] + w * (R["tf"][i1] - R["tf"][i0])
    kd = c[..., 3] * STEP
    g = torch.where(inside[..., None], c[..., :3] * kd[..., None], 0.0)
    alpha = torch.where(inside, 1.0 - torch.exp(-kd), 0.0)
    return g, alpha


def torch_sr(torch, R, rows=None):
    dirs, near, far = R["dir"], R["near"], R["far"]
    if rows is not None:
        dirs, near, far = dirs[rows], near[rows], far[rows]
    k = torch.arange(NS, dtype=torch.float32, device=dirs.device)
    g, alpha = torch_classify(torch, R, dirs, near, far, k)
    clear = 1.0 - alpha
    trans = torch.cumprod(clear, dim=-1)
    trans = torch.cat([torch.ones_like(trans[..., :1]), trans[..., :-1]], dim=-1)  # exclusive
    return (g * trans[..., None]).sum(dim=-2) + R["bg"] * torch.prod(clear, dim=-1)[..., None]


def torch_tsr(torch, R):
    rows = (H + args.tiles - 1) // args.tiles
    return torch.cat([torch_sr(torch, R, slice(t, min(t + rows, H))) for t in range(0, H, rows)], dim=0)


def torch_aor(torch, R):
    light = R["bg"].expand(H, W, 3)
    for i in range(NS):
        k = torch.tensor(float(NS - 1 - i), device=R["dir"].device)
        g, alpha = torch_classify(torch, R, R["dir"], R["near"], R["far"], k)
        light = light * (1.0 - alpha)[..., None] + g
    return light


def run_torch(methods):
    torch, R = torch_setup()
    dev = torch.device(args.device)
    sync = (lambda: torch.cuda.synchronize()) if dev.type == "cuda" else (lambda: None)
    name = torch.cuda.get_device_name(dev) if dev.type == "cuda" else "cpu"
    compiled = torch.compile(lambda: torch_sr(torch, R)) if "compile" in methods else None
    forms = {"sr": ("pytorch", lambda: torch_sr(torch, R)), "tsr": ("pytorch", lambda: torch_tsr(torch, R)),
             "aor": ("pytorch", lambda: torch_aor(torch, R)), "compile": ("torch.compile", compiled)}
    for m in ("sr", "tsr", "aor", "compile"):
        if m not in methods:
            continue
        tool, fn = forms[m]
        if dev.type == "cuda":
            torch.cuda.empty_cache()
            torch.cuda.reset_peak_memory_stats(dev)
        rec = dict(tool=tool, method="sr" if m == "compile" else m, target=dev.type, device=name,
                   torch=torch.__version__)
        try:
            with torch.no_grad():
                ms, img = timed(fn, sync)
            rec.update(ms=ms, rel_l2=peers.rel_l2(img.cpu().numpy(), REF))
        except torch.cuda.OutOfMemoryError as e:
            rec.update(ms=None, rel_l2=None, error="out of memory: " + str(e).split("\n")[0][:200])
        except RuntimeError as e:  # the CPU's allocator, or a size PyTorch refuses
            rec.update(ms=None, rel_l2=None, error=str(e).split("\n")[0][:200])
        rec["peak_bytes"] = torch.cuda.max_memory_allocated(dev) if dev.type == "cuda" else None
        emit(**rec)
    R.clear()
    if dev.type == "cuda":
        torch.cuda.empty_cache()


# ---- JAX ----

def run_jax(methods):
    # JAX takes 75% of the GPU up front unless told not to; PyTorch's cache
    # was emptied after its rows
    os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
    try:
        import jax
        import jax.numpy as jnp
        from jax.scipy.ndimage import map_coordinates
        dev = jax.devices("gpu" if args.device == "cuda" else "cpu")[0]
    except Exception as e:  # no JAX, or a JAX without this device
        for m in ("jax_aor", "jax_scan"):
            if m in methods:
                emit(tool="jax", method="aor" if m == "jax_aor" else "over_scan", target=args.device, ms=None,
                     rel_l2=None, peak_bytes=None, error=str(e).split("\n")[0][:200])
        return
    with jax.default_device(dev):
        vol = jnp.asarray(VOL, dtype=jnp.float32)
        tf = jnp.asarray(TF)
        eye, right, up, fwd, spacing = (jnp.asarray(S_[k], dtype=jnp.float32)
                                        for k in ("eye", "right", "up", "fwd", "spacing"))
        n = jnp.asarray([NX, NY, NZ], dtype=jnp.float32)
        bg = jnp.asarray(S_["background"], dtype=jnp.float32)
        y, x = jnp.meshgrid(jnp.arange(H, dtype=jnp.float32), jnp.arange(W, dtype=jnp.float32), indexing="ij")
        d = fwd + ((x + 0.5) / W * 2.0 - 1.0)[..., None] * right + (1.0 - (y + 0.5) / H * 2.0)[..., None] * up
        d = d / jnp.linalg.norm(d, axis=-1, keepdims=True)
        a, b = (-0.5 * spacing - eye) / d, ((n - 0.5) * spacing - eye) / d
        near = jnp.maximum(jnp.minimum(a, b).max(axis=-1), 0.0)
        far = jnp.maximum(a, b).min(axis=-1)

        def classify(t, dirs, far_):
            """(g [..][3], clear [..]) of the samples at t [..], dirs [..][3]"""
            p = (eye + t[..., None] * dirs) / spacing
            inside = (t < far_) & ((p >= -0.5) & (p <= n - 0.5)).all(axis=-1)
            # trilinear with the border clamped (mode nearest: the edge voxel)
            smp = map_coordinates(vol, [p[..., 2], p[..., 1], p[..., 0]], order=1, mode="nearest")
            s = smp * S_["vscale"] + S_["voff"]
            ntf = tf.shape[0]
            pos = jnp.clip(s, 0.0, 1.0) * (ntf - 1)
            f0 = jnp.floor(pos)
            i0 = f0.astype(jnp.int32)
            i1 = jnp.minimum(i0 + 1, ntf - 1)
            c = tf[i0] + (pos - f0)[..., None] * (tf[i1] - tf[i0])
            kd = c[..., 3] * STEP
            g = jnp.where(inside[..., None], c[..., :3] * kd[..., None], 0.0)
            return g, jnp.where(inside, jnp.exp(-kd), 1.0)

        @jax.jit
        def aor():
            def body(i, light):
                t = near + ((NS - 1 - i).astype(jnp.float32) + 0.5) * STEP
                g, clear = classify(t, d, far)
                return light * clear[..., None] + g
            return jax.lax.fori_loop(0, NS, body, jnp.broadcast_to(bg, (H, W, 3)))

        @jax.jit
        def scan():
            k = jnp.arange(NS, dtype=jnp.float32)
            t = near[..., None] + (k + 0.5) * STEP
            g, clear = classify(t, d[..., None, :], far[..., None])

            def over(front, back):
                return front[0] + front[1][..., None] * back[0], front[1] * back[1]
            lit, trans = jax.lax.associative_scan(over, (g, clear), axis=2)  # along each ray's samples
            return lit[:, :, -1] + bg * trans[:, :, -1][..., None]

        name = dev.device_kind
        for m, fn in (("jax_aor", aor), ("jax_scan", scan)):
            if m not in methods:
                continue
            rec = dict(tool="jax", method="aor" if m == "jax_aor" else "over_scan", target=args.device,
                       device=name, jax=jax.__version__)
            try:
                ms, img = timed(lambda: fn().block_until_ready(), lambda: None)
                rec.update(ms=ms, rel_l2=peers.rel_l2(np.asarray(img), REF))
            except Exception as e:  # XlaRuntimeError RESOURCE_EXHAUSTED: out of memory
                rec.update(ms=None, rel_l2=None, error=str(e).split("\n")[0][:200])
            stats = dev.memory_stats() if hasattr(dev, "memory_stats") else None
            rec["peak_bytes"] = (stats or {}).get("peak_bytes_in_use")
            emit(**rec)


methods = set(args.methods.split(","))
if methods & {"sr", "tsr", "aor", "compile"}:
    run_torch(methods)
if methods & {"jax_aor", "jax_scan"}:
    run_jax(methods)
