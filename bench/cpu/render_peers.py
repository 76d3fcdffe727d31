#!/usr/bin/env python3
"""The CPU renders against Halide and VTK, on the scenes `dpprender --scene`
writes.

For each scene (the procedural volume at 128^3 and 256^3, and a NIfTI
volume such as the MRI head), 512x512: dpp's sr, over and aor, each with
every sample in the box (--no-skip, the samples Halide takes), with the
CPU's default (no bricks; over stops at its absorbing element) and with
empty-space skipping over bricks of 8^3 (skip="brick8"), packets on and
off; Halide (Debian's python3-halide) rendering the same
emission-absorption model from the same inputs, 16 rays in vector lanes,
rows over the threads, every slot of every ray guarded by t < t_far as
dpp's programs are; and VTK's fixed-point ray caster (see vtk_raycast).
Each image is
compared with dpp's float64 sr render of the scene (relative L2); every
time is the median of the repeats.  One JSON object a measurement on
stdout (bench, tool, method, fused, target, device, n, img, samples, ms,
peak_bytes, rel_l2, date, commit, and the options).

usage: render_peers.py DPPRENDER [--threads N] [--repeat N] [--nifti FILE] [--sizes 128,256] [--methods sr,over,aor]
"""
import json
import os
import re
import subprocess
import sys
import tempfile
import time

import numpy as np

import peers  # bench/cpu/peers.py, beside this file
from peers import read_scene, rel_l2

ap = peers.arguments("dpprender")
ap.add_argument("--no-halide", action="store_true")
ap.add_argument("--no-vtk", action="store_true")
ap.add_argument("--peers-only", action="store_true", help="only the peers (and the reference render)")
ap.add_argument("--methods", default="sr,over,aor", help="dpp's renderers to run (comma-separated)")
args = ap.parse_args()
work = tempfile.mkdtemp()
os.environ["HL_NUM_THREADS"] = str(args.threads)  # Halide's thread pool, in this process
env = dict(os.environ, DPP_THREADS=str(args.threads))
facts = peers.facts()


def emit(**fields):
    fields.update(facts)
    fields.update(bench="render", target="cpu", img="512x512", threads=args.threads)
    print(json.dumps(fields), flush=True)


def dpprender(volume, *options):
    """dpprender's median kernel time, its image and its log"""
    out = os.path.join(work, "img.npy")
    cmd = [args.dpprender, *volume, "--target", "cpu", "--size", "512x512", "--npy", out,
           "-o", os.path.join(work, "img.png"), *options]
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=1800)
    if r.returncode != 0:
        sys.exit(f"{' '.join(cmd)}: {r.stderr}")
    log = r.stdout + r.stderr
    ms = re.search(r"kernels ([0-9.]+) ms, the median", log)
    peak = re.search(r"peak ([0-9]+) bytes", log)
    peak = int(peak.group(1)) if peak else None
    samples = re.search(r"early termination: ([0-9]+) of", log)
    return (float(ms.group(1)) if ms else None, np.load(out), peak, int(samples.group(1)) if samples else None,
            r.stderr)


def halide_sr(folder):
    """The sr model in Halide: front to back, L += T g, T *= 1 - alpha, every
    slot guarded by t < t_far; vectorised 16 rays wide, rows in parallel."""
    import halide as hl
    s, vol, tf = read_scene(folder)
    nz, ny, nx = vol.shape
    f32 = hl.Float(32)
    vb = hl.Buffer(np.ascontiguousarray(vol.transpose(2, 1, 0)).astype(np.float32) if vol.dtype != np.float32
                   else np.ascontiguousarray(vol.transpose(2, 1, 0)))
    tb = hl.Buffer(np.ascontiguousarray(tf))  # tb[i, c] = tf[i][c]
    ntf = tf.shape[0]
    x, y, c = hl.Var("x"), hl.Var("y"), hl.Var("c")
    w, h, step, ns = int(s["w"]), int(s["h"]), float(s["step"]), int(s["nsamples"])
    eye, right, up, fwd, sp = s["eye"], s["right"], s["up"], s["fwd"], s["spacing"]
    vscale, voff = float(s["vscale"]), float(s["voff"])

    def fc(v):
        return hl.f32(v)

    u = ((hl.f32(x) + fc(0.5)) / fc(w)) * fc(2.0) - fc(1.0)
    v = fc(1.0) - ((hl.f32(y) + fc(0.5)) / fc(h)) * fc(2.0)
    d = [fc(fwd[i]) + u * fc(right[i]) + v * fc(up[i]) for i in range(3)]
    norm = hl.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    direction = hl.Func("direction")
    direction[x, y, c] = hl.mux(c, [d[0] / norm, d[1] / norm, d[2] / norm])
    dirs = [direction[x, y, i] for i in range(3)]
    n = [nx, ny, nz]
    near, far = [], []
    for i in range(3):
        lo = fc(-0.5 * sp[i]) if False else fc(-0.5) * fc(sp[i])
        hi = (fc(n[i]) - fc(0.5)) * fc(sp[i])
        a = (lo - fc(eye[i])) / dirs[i]
        b = (hi - fc(eye[i])) / dirs[i]
        near.append(hl.min(a, b))
        far.append(hl.max(a, b))
    span = hl.Func("span")
    span[x, y, c] = hl.mux(c, [hl.max(hl.max(hl.max(near[0], near[1]), near[2]), fc(0.0)),
                               hl.min(hl.min(far[0], far[1]), far[2])])
    k = hl.Var("k")
    t = span[x, y, 0] + (hl.f32(k) + fc(0.5)) * fc(step)
    p = [(fc(eye[i]) + t * dirs[i]) / fc(sp[i]) for i in range(3)]
    inbox = (t < span[x, y, 1])
    idx0, idx1, wts = [], [], []
    for i in range(3):
        inbox = inbox & (p[i] >= fc(-0.5)) & (p[i] <= fc(n[i] - 0.5))
        cc = hl.min(hl.max(p[i], fc(0.0)), fc(n[i] - 1))
        f = hl.floor(cc)
        i0 = hl.i32(f)
        idx0.append(i0)
        idx1.append(hl.min(i0 + 1, n[i] - 1))
        wts.append(cc - f)

    def at(a, b, cc_):
        return vb[hl.clamp(a, 0, nx - 1), hl.clamp(b, 0, ny - 1), hl.clamp(cc_, 0, nz - 1)]

    X0, X1, Y0, Y1, Z0, Z1 = idx0[0], idx1[0], idx0[1], idx1[1], idx0[2], idx1[2]
    c00 = at(X0, Y0, Z0) + wts[0] * (at(X1, Y0, Z0) - at(X0, Y0, Z0))
    c01 = at(X0, Y1, Z0) + wts[0] * (at(X1, Y1, Z0) - at(X0, Y1, Z0))
    c10 = at(X0, Y0, Z1) + wts[0] * (at(X1, Y0, Z1) - at(X0, Y0, Z1))
    c11 = at(X0, Y1, Z1) + wts[0] * (at(X1, Y1, Z1) - at(X0, Y1, Z1))
    c0 = c00 + wts[1] * (c01 - c00)
    c1 = c10 + wts[1] * (c11 - c10)
    sample = c0 + wts[2] * (c1 - c0)
    sv = sample * fc(vscale) + fc(voff)
    pos = hl.min(hl.max(sv, fc(0.0)), fc(1.0)) * fc(ntf - 1)
    pf = hl.floor(pos)
    j0 = hl.clamp(hl.i32(pf), 0, ntf - 1)
    j1 = hl.min(j0 + 1, ntf - 1)
    wt = pos - pf
    col = [tb[j0, k] + wt * (tb[j1, k] - tb[j0, k]) for k in range(4)]
    kd = col[3] * fc(step)
    alpha = fc(1.0) - hl.exp(-kd)
    # sample k of the ray, classified once (the accumulator's four parts read it)
    cls = hl.Func("cls")
    g = [hl.select(inbox, col[i] * kd, fc(0.0)) for i in range(3)] + [hl.select(inbox, fc(1.0) - alpha, fc(1.0))]
    cls[x, y, k] = hl.Tuple(g)
    r = hl.RDom([(0, ns)])
    acc = hl.Func("acc")
    acc[x, y] = hl.Tuple([fc(0.0), fc(0.0), fc(0.0), fc(1.0)])
    L = [acc[x, y][i] for i in range(4)]
    q = cls[x, y, r.x]
    acc[x, y] = hl.Tuple([L[i] + q[i] * L[3] for i in range(3)] + [L[3] * q[3]])
    bg = s["background"]
    out = hl.Func("out")
    out[x, y, c] = hl.mux(c, [acc[x, y][i] + fc(bg[i]) * acc[x, y][3] for i in range(3)])
    xo, xi = hl.Var("xo"), hl.Var("xi")
    # the rays' set-up once per pixel, in memory (3 + 2 floats a pixel)
    direction.compute_root().bound(c, 0, 3).reorder(c, x, y).vectorize(x, 16).parallel(y)
    span.compute_root().bound(c, 0, 2).reorder(c, x, y).vectorize(x, 16).parallel(y)
    acc.compute_at(out, y).vectorize(x, 16)
    acc.update().split(x, xo, xi, 16).reorder(xi, r.x, xo, y).vectorize(xi)
    cls.compute_at(acc, r.x).vectorize(x)
    out.bound(c, 0, 3).reorder(c, x, y).parallel(y)
    target = hl.get_host_target()
    out.compile_jit(target)
    buf = hl.Buffer(f32, [w, h, 3])
    out.realize(buf)  # warm
    times = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        out.realize(buf)
        times.append((time.perf_counter() - t0) * 1e3)
    img = np.array(buf).transpose(1, 0, 2)  # [x][y][c] -> [y][x][c]
    return float(np.median(times)), img, ns * w * h


def vtk_raycast(folder):
    """VTK's vtkFixedPointVolumeRayCastMapper on the same scene: the same
    camera, trilinear interpolation, samples 'step' apart, the transfer
    function's colours and its kappa as opacity per unit distance
    (1 - exp(-kappa) at unit distance, which VTK corrects to
    1 - exp(-kappa step) per sample), with its own empty-space leaping
    (a min/max grid) and early ray termination, on args.threads threads.
    VTK composites colour times alpha, dpp colour times kappa step (equal
    to first order), and reads its image back through an 8-bit frame
    buffer, so its image differs from dpp's by more than rounding; the
    error is reported as measured.  Needs an X display (run under
    xvfb-run); the time is the mapper's own, the median of the repeats."""
    from vtkmodules.util import numpy_support
    from vtkmodules.vtkCommonCore import vtkFloatArray
    from vtkmodules.vtkCommonDataModel import vtkImageData, vtkPiecewiseFunction
    from vtkmodules.vtkRenderingCore import (vtkColorTransferFunction, vtkRenderer, vtkRenderWindow, vtkVolume,
                                             vtkVolumeProperty)
    from vtkmodules.vtkRenderingVolume import vtkFixedPointVolumeRayCastMapper
    import vtkmodules.vtkRenderingOpenGL2  # noqa: F401 (the render window's implementation)
    import vtkmodules.vtkRenderingVolumeOpenGL2  # noqa: F401
    s, vol, tf = read_scene(folder)
    nz, ny, nx = vol.shape
    w, h, step = int(s["w"]), int(s["h"]), float(s["step"])
    image = vtkImageData()
    image.SetDimensions(nx, ny, nz)
    image.SetSpacing(*s["spacing"])
    data = vol if vol.dtype in (np.uint8, np.uint16, np.float32) else vol.astype(np.float32)
    arr = numpy_support.numpy_to_vtk(np.ascontiguousarray(data).ravel(), deep=True)
    image.GetPointData().SetScalars(arr)
    color, opacity = vtkColorTransferFunction(), vtkPiecewiseFunction()
    vscale, voff = float(s["vscale"]), float(s["voff"])
    for i, (r, g, b, kappa) in enumerate(tf.astype(np.float64)):
        v = (i / max(len(tf) - 1, 1) - voff) / vscale  # the voxel value at which s is this entry's
        color.AddRGBPoint(v, r, g, b)
        opacity.AddPoint(v, 1.0 - np.exp(-kappa))
    prop = vtkVolumeProperty()
    prop.SetColor(color)
    prop.SetScalarOpacity(opacity)
    prop.SetScalarOpacityUnitDistance(1.0)
    prop.SetInterpolationTypeToLinear()
    prop.ShadeOff()
    mapper = vtkFixedPointVolumeRayCastMapper()
    mapper.SetInputData(image)
    mapper.SetNumberOfThreads(args.threads)
    mapper.AutoAdjustSampleDistancesOff()
    mapper.SetSampleDistance(step)
    mapper.SetImageSampleDistance(1.0)
    volume = vtkVolume()
    volume.SetMapper(mapper)
    volume.SetProperty(prop)
    ren = vtkRenderer()
    ren.AddVolume(volume)
    ren.SetBackground(*s["background"])
    cam = ren.GetActiveCamera()
    eye, fwd, up = (np.array(s[k], dtype=np.float64) for k in ("eye", "fwd", "up"))
    cam.SetPosition(*eye)
    cam.SetFocalPoint(*(eye + fwd))
    cam.SetViewUp(*(up / np.linalg.norm(up)))
    cam.SetViewAngle(2 * np.degrees(np.arctan(np.linalg.norm(up) / np.linalg.norm(fwd))))
    ren.ResetCameraClippingRange()
    win = vtkRenderWindow()
    win.SetOffScreenRendering(1)
    win.SetSize(w, h)
    win.AddRenderer(ren)
    win.Render()  # warm: the mapper's min/max grid and gradient tables
    times = []
    for _ in range(args.repeat):
        volume.Modified()
        win.Render()
        times.append(mapper.GetTimeToDraw() * 1e3)
    px = vtkFloatArray()
    win.GetRGBAPixelData(0, 0, w - 1, h - 1, 0, px)
    img = numpy_support.vtk_to_numpy(px).reshape(h, w, 4)[::-1, :, :3]  # rows from the top, as dpp's
    return float(np.median(times)), img


scenes = [(f"procedural {n}", ["--procedural", str(n)]) for n in map(int, args.sizes.split(","))]
if args.nifti and os.path.exists(args.nifti):
    scenes.append(("mri head", ["--volume", args.nifti]))
for name, volume in scenes:
    folder = os.path.join(work, name.replace(" ", "_"))
    _, ref, _, _, _ = dpprender(volume, "--method", "sr", "--f64", "--scene", folder)
    ref = ref.astype(np.float64)
    for method in () if args.peers_only else args.methods.split(","):
        for skip in (False, True, "brick8"):
            for packets in (True, False):
                opts = ["--method", method] + {False: ["--no-skip"], True: [], "brick8": ["--brick", "8"]}[skip] + \
                    ([] if packets else ["--no-packets"])
                ms, img, peak, samples, _ = dpprender(volume, *opts, "--repeat", str(args.repeat))
                emit(tool="dpp", scene=name, method=method, fused=True, skip=skip, packets=packets,
                     n=name.split()[-1], samples=samples, ms=ms, peak_bytes=peak, rel_l2=rel_l2(img, ref))
    if not args.no_halide:
        ms, img, slots = halide_sr(folder)
        emit(tool="halide", scene=name, method="sr", fused=True, skip=False, packets=None, n=name.split()[-1],
             samples=slots, ms=ms, peak_bytes=None, rel_l2=rel_l2(img, ref))
    if not args.no_vtk:
        ms, img = vtk_raycast(folder)
        emit(tool="vtk", scene=name, method="vtkFixedPointVolumeRayCastMapper", fused=None, skip=True, packets=None,
             n=name.split()[-1], samples=None, ms=ms, peak_bytes=None, rel_l2=rel_l2(img, ref))
