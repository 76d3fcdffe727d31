"""Comparisons of a u8 or u16 made a float with a float the kernel does
not vary (`f64(vol[k][i][j]) >= value`), which the CPU dialect makes in
integers against a threshold computed once (compiler/emit_expr.c,
dpp_threshold_* in compiler/prelude/common.h): every operator, both ways
round, in f32 and f64, against the interpreter and NumPy, for thresholds
around and past each type's range, between integers and on them, infinite
and NaN; through a let of the threshold and a threshold that does vary
(which keeps the float comparison).

usage: comparisons.py DPPC
"""
import os
import subprocess
import sys
import tempfile

import numpy as np

dppc = sys.argv[1]
work = tempfile.mkdtemp()
env = dict(os.environ, DPP_CACHE_DIR=os.path.join(work, "cache"))
failures = []
checks = 0

OPS = [(">=", np.greater_equal), (">", np.greater), ("<", np.less), ("<=", np.less_equal)]


def program(elem, fl):
    # bit b of the result: the b-th comparison, x op t, then t op x
    terms = []
    for b, (op, _) in enumerate(OPS):
        terms.append(f"(if {fl}(x) {op} tt then {1 << b} else 0)")
        terms.append(f"(if tt {op} {fl}(x) then {1 << (b + 4)} else 0)")
    # a threshold that varies with the element: the float comparison kept
    terms.append(f"(if {fl}(x) >= {fl}(i % 7) * tt then 256 else 0)")
    body = " | ".join(terms)
    return (f"entry e(v: [n]{elem}, t: {fl}) -> [n]i32 = map(|i| {{ let x = v[i]; let tt = t + {fl}(0); {body} }}, "
            f"iota(n))\n")


def expected(v, t, fl):
    x = v.astype(fl)
    t = fl(t)
    out = np.zeros(len(v), np.int64)
    for b, (_, f) in enumerate(OPS):
        out |= f(x, t).astype(np.int64) << b
        out |= f(t, x).astype(np.int64) << (b + 4)
    with np.errstate(invalid="ignore", over="ignore"):
        out |= (x >= (np.arange(len(v)) % 7).astype(fl) * t).astype(np.int64) << 8
    return out.astype(np.int32)


for elem, hi in (("u8", 255), ("u16", 65535)):
    v = np.concatenate([np.arange(hi + 1), np.random.default_rng(7).integers(0, hi + 1, 999)]).astype(
        np.uint8 if elem == "u8" else np.uint16)
    vpath = os.path.join(work, f"{elem}.npy")
    np.save(vpath, v)
    for fl, npf in (("f64", np.float64), ("f32", np.float32)):
        src = os.path.join(work, f"{elem}_{fl}.dpp")
        with open(src, "w") as f:
            f.write(program(elem, fl))
        c = subprocess.run([dppc, "--emit=c", src], capture_output=True, text=True, timeout=120, env=env).stdout
        checks += 1
        if "dpp_threshold_ceil" not in c or "dpp_threshold_floor1" not in c:
            failures.append(f"{elem} {fl}: the C does not compare in integers")
        for t in ["nan", "inf", "-inf", "-1e300", "1e300", "-1", "-0.5", "-0", "0", "0.5", "1", "100", "100.5",
                  "254.5", "254.99999", "255", "255.5", "256", "65534.5", "65535", "65535.25", "65536",
                  "3e9", "-3e9"]:
            if fl == "f32" and abs(float(t)) > 3.4e38 and float(t) == float(t) and abs(float(t)) != float("inf"):
                continue  # beyond f32's range: an argument dppc refuses
            checks += 1
            want = expected(v, float(t), npf)
            got = {}
            for target in ("interp", "cpu"):
                out = os.path.join(work, f"out_{target}.npy")
                if os.path.exists(out):
                    os.remove(out)
                r = subprocess.run([dppc, "run", src, "--entry", "e", f"--target={target}", vpath, t, "-o", out],
                                   capture_output=True, text=True, timeout=300, env=env)
                got[target] = np.load(out) if r.returncode == 0 and os.path.exists(out) else r.stderr[-300:]
            for target, value in got.items():
                if not isinstance(value, np.ndarray) or not np.array_equal(value, want):
                    bad = np.flatnonzero(value != want)[:5] if isinstance(value, np.ndarray) else value
                    failures.append(f"{elem} {fl} t={t} {target}: differs from NumPy at {bad}")

for f in failures:
    print("FAIL", f)
print(f"{checks} checks, {len(failures)} failures")
sys.exit(1 if failures else 0)
