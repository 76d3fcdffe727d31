"""Runs every program in dsl/examples on each target (the interpreter, and
the CPU fused and with --no-fuse) and compares its results with values
computed independently here, with NumPy, from closed forms or direct loops
(never from dppc's own earlier output).  An example without a check below
fails the test, so none is left unverified."""
import glob
import os
import re
import subprocess
import sys
import tempfile

import numpy as np

dppc, examples = sys.argv[1], sys.argv[2]
work = tempfile.mkdtemp()
rng = np.random.default_rng(2021)
failures, passed = [], 0


def save(name, array):
    path = os.path.join(work, name)
    np.save(path, array)
    return path


# DPP_TEST_TARGET=cuda checks the CUDA target instead of the CPU
COMPILED = "--target=" + os.environ.get("DPP_TEST_TARGET", "cpu")
TARGETS = [["--target=interp"], [COMPILED], [COMPILED, "--no-fuse"]]
target = TARGETS[0]


def run(program, entry, *args, f64=False):
    out = os.path.join(work, f"{program}_{entry}.npy")
    cmd = [dppc, "run", os.path.join(examples, program + ".dpp"), "--entry", entry, *map(str, args), "-o", out]
    cmd += ["--target=interp", "--f64"] if f64 else target
    if COMPILED in cmd:
        cmd.append("--stats")
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)}: {r.stderr}")
    if COMPILED in cmd and not re.search(r"[1-9]\d* kernel launches", r.stderr):
        raise RuntimeError(f"{' '.join(cmd)}: no kernel was launched: {r.stderr}")
    return np.load(out)


def compare(name, got, want, rtol=0.0, atol=0.0):
    global passed
    name = f"{name} [{' '.join(target)}]"
    want = np.asarray(want)
    if got.shape != want.shape:
        failures.append(f"{name}: shape {got.shape}, expected {want.shape}")
    elif not np.allclose(got, want, rtol=rtol, atol=atol):
        err = np.max(np.abs(got.astype(np.float64) - want))
        failures.append(f"{name}: max abs error {err:g} beyond rtol={rtol} atol={atol}")
    else:
        passed += 1


def saxpy():
    x = rng.standard_normal(1000).astype(np.float32)
    y = rng.standard_normal(1000).astype(np.float32)
    a = np.float32(1.75)
    # a * x + y rounded to float32 after each operation, as the language defines
    compare("saxpy", run("saxpy", "saxpy", 1.75, save("x.npy", x), save("y.npy", y)), a * x + y)


def prefix_sum():
    x = rng.integers(-1000, 1000, 777).astype(np.int32)
    path = save("ints.npy", x)
    compare("inclusive", run("prefix_sum", "inclusive", path), np.cumsum(x, dtype=np.int32))
    compare("exclusive", run("prefix_sum", "exclusive", path),
            np.concatenate([[0], np.cumsum(x, dtype=np.int32)[:-1]]).astype(np.int32))
    empty = save("empty.npy", np.zeros(0, np.int32))
    compare("inclusive of nothing", run("prefix_sum", "inclusive", empty), np.zeros(0, np.int32))


def tuple_scan():
    a = rng.uniform(0.5, 1.0, 300).astype(np.float32)
    b = rng.uniform(-1.0, 1.0, 300).astype(np.float32)
    y, want = 0.0, []
    for ai, bi in zip(a.astype(np.float64), b.astype(np.float64)):  # the recurrence itself
        y = ai * y + bi
        want.append(y)
    compare("recurrence", run("tuple_scan", "recurrence", save("a.npy", a), save("b.npy", b)), want,
            rtol=1e-4, atol=1e-5)


def segmented_reduce():
    m = rng.standard_normal((37, 53)).astype(np.float32)
    path = save("m.npy", m)
    compare("row sums", run("segmented_reduce", "row_sums", path), m.astype(np.float64).sum(axis=1),
            rtol=1e-5, atol=1e-5)
    compare("row max", run("segmented_reduce", "row_max", path), m.max(axis=1))


def loop():
    u = rng.uniform(0, 1, 64).astype(np.float32)
    r, steps = np.float32(0.25), 40
    v = u.copy()
    for _ in range(steps):
        w = v.copy()
        w[1:-1] = v[1:-1] + r * (v[:-2] - np.float32(2.0) * v[1:-1] + v[2:])
        v = w
    compare("diffusion", run("loop", "diffuse", save("u.npy", u), 0.25, steps), v)


def trilinear(vol, x, y, z):
    """Border semantics of sample(): 0 outside [-0.5, n-0.5], clamped to the outer voxel centres inside."""
    d, h, w = vol.shape
    out = np.zeros(np.broadcast(x, y, z).shape)
    x, y, z = np.broadcast_arrays(x, y, z)
    inside = (x >= -0.5) & (x <= w - 0.5) & (y >= -0.5) & (y <= h - 0.5) & (z >= -0.5) & (z <= d - 0.5)
    cx, cy, cz = np.clip(x, 0, w - 1), np.clip(y, 0, h - 1), np.clip(z, 0, d - 1)
    x0, y0, z0 = np.floor(cx).astype(int), np.floor(cy).astype(int), np.floor(cz).astype(int)
    x1, y1, z1 = np.minimum(x0 + 1, w - 1), np.minimum(y0 + 1, h - 1), np.minimum(z0 + 1, d - 1)
    tx, ty, tz = cx - x0, cy - y0, cz - z0
    v = lambda zz, yy, xx: vol[zz, yy, xx]
    c00 = v(z0, y0, x0) * (1 - tx) + v(z0, y0, x1) * tx
    c01 = v(z0, y1, x0) * (1 - tx) + v(z0, y1, x1) * tx
    c10 = v(z1, y0, x0) * (1 - tx) + v(z1, y0, x1) * tx
    c11 = v(z1, y1, x0) * (1 - tx) + v(z1, y1, x1) * tx
    c = (c00 * (1 - ty) + c01 * ty) * (1 - tz) + (c10 * (1 - ty) + c11 * ty) * tz
    out[inside] = c[inside]
    return out


def render_sr():
    w, h, s, n = 16, 12, 48, 32
    idx = (np.arange(n) + 0.5) / n - 0.5
    pz, py, px = np.meshgrid(idx, idx, idx, indexing="ij")
    vol = np.maximum(0.0, 1.0 - 4.0 * (px ** 2 + py ** 2 + pz ** 2))
    dx = n / s
    x = ((np.arange(w) + 0.5) * n / w - 0.5)[None, :, None]
    y = ((np.arange(h) + 0.5) * n / h - 0.5)[:, None, None]
    z = ((np.arange(s) + 0.5) * dx - 0.5)[None, None, :]
    kappa = 2.0 * trilinear(vol, x, y, z)
    alpha = 1.0 - np.exp(-kappa * dx / n)
    g = (0.2 + 0.8 * kappa / 2.0) * kappa * dx / n
    trans = np.cumprod(np.concatenate([np.ones((h, w, 1)), 1.0 - alpha[:, :, :-1]], axis=2), axis=2)
    want = (g * trans).sum(axis=2)
    compare("render_sr", run("render_sr", "render", w, h, s), want, rtol=1e-4, atol=1e-6)
    if target == TARGETS[0]:
        compare("render_sr --f64", run("render_sr", "render", w, h, s, f64=True), want, rtol=1e-9, atol=1e-12)


def render_aor():
    vol = rng.uniform(0, 2, (10, 6, 7)).astype(np.float32)
    steps = 23
    d = vol.shape[0]
    dx = d / steps
    light = np.zeros(vol.shape[1:])
    yy, xx = np.meshgrid(np.arange(6.0), np.arange(7.0), indexing="ij")
    for k in range(steps):  # back to front, equation 1 of the paper
        z = (steps - 1 - k + 0.5) * dx - 0.5
        kappa = trilinear(vol.astype(np.float64), xx, yy, np.full_like(xx, z))
        alpha, g = 1 - np.exp(-kappa * dx), kappa * dx
        light = light * (1 - alpha) + g
    compare("render_aor", run("render_aor", "render", save("vol.npy", vol), steps), light, rtol=1e-4, atol=1e-5)


def render_over():
    alpha = rng.uniform(0, 0.3, (9, 40)).astype(np.float32)
    g = rng.uniform(0, 0.5, (9, 40)).astype(np.float32)
    a64, g64 = alpha.astype(np.float64), g.astype(np.float64)
    trans = np.cumprod(np.concatenate([np.ones((9, 1)), 1 - a64[:, :-1]], axis=1), axis=1)
    want = (g64 * trans).sum(axis=1)  # front-to-back closed form
    got = run("render_over", "composite", save("alpha.npy", alpha), save("g.npy", g))
    compare("render_over", got, want, rtol=1e-5, atol=1e-6)


# ---- dsl/examples/toolbox ----
# On the interpreter each entry gives NumPy's answer at sizes 0, 1, odd and
# large.  The CPU target runs the entries whose constructs it compiles
# (all of them so far) and CUDA all but the segmented sort, and each must
# give the same answers; for the others a compiled target must refuse the
# program with a located error.
SIZES = [0, 1, 7, 1001, 1 << 20]
CPU_TOOLBOX = {("histogram", "counts"), ("histogram", "weighted"), ("counting_sort", "counting_sort"),
               ("sort", "sort_f32"), ("sort", "argsort"), ("sort", "sort_i32"), ("sort", "by_key"), ("sort", "sort_rows"),
               ("filter", "positive"), ("filter", "kept"), ("filter", "evens_first"), ("filter", "nonzero")}
CUDA_TOOLBOX = CPU_TOOLBOX - {("sort", "sort_rows")}
REFUSALS = ("runs on the interpreter only so far", "the CUDA target does not support it yet")


def toolbox(program, entry, *args, outputs=1):
    """The entry's array results (and its printed scalars) on this target,
    or None after checking that a compiled target refuses it as it should."""
    global passed
    path = os.path.join(examples, "toolbox", program + ".dpp")
    outs = [os.path.join(work, f"{program}_{entry}_{i}.npy") for i in range(outputs)]
    cmd = [dppc, "run", path, "--entry", entry, *map(str, args), *sum((["-o", o] for o in outs), []), *target]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    runs = (target == TARGETS[0] or (COMPILED == "--target=cpu" and (program, entry) in CPU_TOOLBOX) or
            (COMPILED == "--target=cuda" and (program, entry) in CUDA_TOOLBOX))
    if not runs:
        if r.returncode == 1 and any(m in r.stderr for m in REFUSALS) and f"{program}.dpp:" in r.stderr:
            passed += 1
        else:
            failures.append(f"{program} {entry} [{' '.join(target)}]: not refused as expected: {r.stderr[-300:]}")
        return None
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)}: {r.stderr}")
    arrays = [np.load(o) for o in outs]
    scalars = [float(line) for line in r.stdout.splitlines() if line.strip() and not line.startswith("wrote")]
    return arrays, scalars


def same(name, got, want):
    """Bit for bit, NaNs included."""
    global passed
    want = np.asarray(want)
    if got.dtype != want.dtype or got.shape != want.shape or got.tobytes() != want.tobytes():
        failures.append(f"{name} [{' '.join(target)}]: got {got[:8]}... ({got.dtype}, {got.shape}), "
                        f"expected {want[:8]}... ({want.dtype}, {want.shape})")
    else:
        passed += 1


def total_order(x):
    """The sort's order: -0 before +0, NaNs last, stable."""
    key = np.where(np.isnan(x), np.inf, x).astype(np.float64)
    nan = np.isnan(x)
    neg_zero = (x == 0) & np.signbit(x)
    return np.lexsort((np.arange(len(x)), ~neg_zero & (x == 0), key, nan))


def histogram():
    for n in SIZES:
        x = rng.integers(-3, 40, n).astype(np.int32)  # some outside the 37 bins: dropped
        got = toolbox("histogram", "counts", save("h.npy", x), 37)
        if got:
            inside = x[(x >= 0) & (x < 37)]
            same(f"counts n={n}", got[0][0], np.bincount(inside, minlength=37).astype(np.int32))
        v = rng.uniform(-1.5, 1.5, n).astype(np.float32)
        w = rng.uniform(0, 1, n).astype(np.float32)
        got = toolbox("histogram", "weighted", save("hv.npy", v), save("hw.npy", w), 10, -1.0, 1.0)
        if got:
            scale = np.float32(10) / np.float32(2.0)
            b = np.minimum(np.floor((v - np.float32(-1.0)) * scale).astype(np.int64), 9)
            keep = (v >= -1) & (v < 1)
            want = np.zeros(10, np.float64)
            np.add.at(want, b[keep], w[keep].astype(np.float64))
            # a float32 sum of m terms, folded in order: within m u of the exact sum of nonnegative terms
            m = np.bincount(b[keep], minlength=10).max() if keep.any() else 0
            compare(f"weighted n={n}", got[0][0], want, rtol=1e-6 + m * 2.0 ** -24, atol=1e-7)


def filter_():
    for n in SIZES:
        x = rng.standard_normal(n).astype(np.float32)
        if n > 4:
            x[:4] = [np.nan, -0.0, 0.0, np.inf]
        got = toolbox("filter", "positive", save("f.npy", x))
        if got:
            same(f"positive n={n}", got[0][0], x[x > 0])
        finite = rng.standard_normal(n).astype(np.float32)
        got = toolbox("filter", "kept", save("ff.npy", finite), 0.5, outputs=0)
        if got:
            k = finite[finite > np.float32(0.5)]
            ok = got[1][0] == len(k) and abs(got[1][1] - float(np.sum(k, dtype=np.float64))) <= 1e-4 * max(1, len(k))
            if ok:
                passed_one()
            else:
                failures.append(f"kept n={n}: {got[1]}, expected {len(k)}, {np.sum(k, dtype=np.float64)}")
        xi = rng.integers(-50, 50, n).astype(np.int32)
        got = toolbox("filter", "evens_first", save("fi.npy", xi))
        if got:
            even = xi % 2 == 0
            same(f"evens_first n={n}", got[0][0], np.concatenate([xi[even], xi[~even]]).astype(np.int32))
            if got[1] != [float(even.sum())]:
                failures.append(f"evens_first split n={n}: {got[1]}, expected {even.sum()}")
        z = np.where(rng.uniform(0, 1, n) < 0.3, rng.standard_normal(n), 0).astype(np.float32)
        got = toolbox("filter", "nonzero", save("fz.npy", z))
        if got:
            same(f"nonzero n={n}", got[0][0], np.flatnonzero(z).astype(np.int32))


def passed_one():
    global passed
    passed += 1


def sort_():
    for n in SIZES + [1 << 22]:
        x = rng.standard_normal(n).astype(np.float32)
        if n > 8:
            x[:8] = [np.nan, -0.0, 0.0, np.inf, -np.inf, 0.0, -0.0, np.nan]
        got = toolbox("sort", "sort_f32", save("s.npy", x))
        if got:
            same(f"sort_f32 n={n}", got[0][0], x[total_order(x)])
        got = toolbox("sort", "argsort", save("s.npy", x))
        if got:
            same(f"argsort n={n}", got[0][0], total_order(x).astype(np.int32))
        xi = rng.integers(-2 ** 31, 2 ** 31, n, dtype=np.int64).astype(np.int32)
        got = toolbox("sort", "sort_i32", save("si.npy", xi))
        if got:
            same(f"sort_i32 n={n}", got[0][0], np.sort(xi))
        k = rng.integers(0, 5, n).astype(np.int32)  # many equal keys: stability shows
        v = np.arange(n, dtype=np.float32)
        got = toolbox("sort", "by_key", save("k.npy", k), save("v.npy", v), outputs=2)
        if got:
            order = np.argsort(k, kind="stable")
            same(f"by_key keys n={n}", got[0][0], k[order])
            same(f"by_key values n={n}", got[0][1], v[order])
    m = rng.standard_normal((13, 9)).astype(np.float32)
    got = toolbox("sort", "sort_rows", save("m.npy", m))
    if got:
        same("sort_rows", got[0][0], np.sort(m, axis=1))


def counting_sort():
    for n in SIZES:
        x = rng.integers(0, 12, n).astype(np.int32)
        got = toolbox("counting_sort", "counting_sort", save("c.npy", x), 16)  # buckets 12 to 15 empty
        if got:
            same(f"counting_sort n={n}", got[0][0], np.sort(x))


toolbox_checks = {"histogram": histogram, "filter": filter_, "sort": sort_, "counting_sort": counting_sort}

checks = {"saxpy": saxpy, "prefix_sum": prefix_sum, "tuple_scan": tuple_scan,
          "segmented_reduce": segmented_reduce, "loop": loop, "render_sr": render_sr,
          "render_aor": render_aor, "render_over": render_over}
for target in TARGETS:
    rng = np.random.default_rng(2021)
    for path in sorted(glob.glob(os.path.join(examples, "*.dpp"))):
        name = os.path.basename(path)[:-4]
        if name not in checks:
            failures.append(f"{name}: example without an independent check")
            continue
        try:
            checks[name]()
        except Exception as e:  # report and go on with the rest
            failures.append(f"{name} [{' '.join(target)}]: {e}")
    for path in sorted(glob.glob(os.path.join(examples, "toolbox", "*.dpp"))):
        name = os.path.basename(path)[:-4]
        if name not in toolbox_checks:
            failures.append(f"toolbox/{name}: example without an independent check")
            continue
        try:
            toolbox_checks[name]()
        except Exception as e:
            failures.append(f"toolbox/{name} [{' '.join(target)}]: {e}")
for f in failures:
    print("FAIL", f)
print(f"{passed} passed, {len(failures)} failed")
sys.exit(1 if failures else 0)
