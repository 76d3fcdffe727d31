"""CPU benchmark of plain maps that read their inputs at other indices than
their own (bench/cpu/gathers.dpp): a random gather, a 1-D three-point
stencil, a 3-D seven-point Laplacian and a three-point stencil along a 2-D
array's rows, through `dppc run --repeat` of one
or more dppc binaries (for example a build before and after a compiler
change), their runs interleaved round by round so that a shared machine's
drift falls on each alike.

Each result is checked against NumPy in float64 (rel_l2) before its time
is taken; the time is dppc's median kernel time of REPEAT runs after one,
and the table gives the median and the fastest of the rounds' medians.

usage: python3 bench/cpu/gathers.py DPPC [DPPC ...] [--rounds 3] [--repeat 11] [--threads 2] \
           [--log2 24] [--side 256] [--jsonl FILE]
"""
import argparse
import json
import os
import platform
import re
import statistics
import subprocess
import tempfile
import time

import numpy as np

ap = argparse.ArgumentParser()
ap.add_argument("dppc", nargs="+")
ap.add_argument("--rounds", type=int, default=3)
ap.add_argument("--repeat", type=int, default=11)
ap.add_argument("--threads", type=int, default=2)
ap.add_argument("--log2", type=int, default=24)
ap.add_argument("--side", type=int, default=256)
ap.add_argument("--jsonl")
a = ap.parse_args()

here = os.path.dirname(os.path.abspath(__file__))
program = os.path.join(here, "gathers.dpp")
work = tempfile.mkdtemp()
rng = np.random.default_rng(2026)
n = 1 << a.log2
x = rng.random(n, dtype=np.float32)
idx = rng.integers(0, n, n, dtype=np.int32)
v = rng.random((a.side,) * 3, dtype=np.float32)
m = x.reshape(1 << (a.log2 // 2), -1)
for name, arr in (("x", x), ("idx", idx), ("v", v), ("m", m)):
    np.save(os.path.join(work, name + ".npy"), arr)



# each map in NumPy: in float64 the reference, in float32 a peer
def stencil(x):
    return np.concatenate((x[:1], x[:-1])) + x + np.concatenate((x[1:], x[-1:]))


def laplace(v):
    p = np.pad(v, 1, mode="edge")
    return (p[:-2, 1:-1, 1:-1] + p[2:, 1:-1, 1:-1] + p[1:-1, :-2, 1:-1] + p[1:-1, 2:, 1:-1] +
            p[1:-1, 1:-1, :-2] + p[1:-1, 1:-1, 2:] - v.dtype.type(6.0) * v)


def rows(m):
    p = np.pad(m, ((0, 0), (1, 1)), mode="edge")
    return p[:, :-2] + p[:, 1:-1] + p[:, 2:]


INPUTS = {"x": x, "idx": idx, "v": v, "m": m}
MAPS = {"gather": lambda x, idx: x[idx], "stencil": stencil, "laplace": laplace, "rows": rows}
CASES = [("gather", ["x", "idx"]), ("stencil", ["x"]), ("laplace", ["v"]), ("rows", ["m"])]


def numpy_args(args, dtype):
    return [INPUTS[s] if INPUTS[s].dtype.kind == "i" else INPUTS[s].astype(dtype) for s in args]


refs = {name: MAPS[name](*numpy_args(args, np.float64)) for name, args in CASES}


def run(dppc, name, args):
    out = os.path.join(work, "out.npy")
    r = subprocess.run([dppc, "run", program, "--entry", name, *[os.path.join(work, s + ".npy") for s in args],
                        "--threads", str(a.threads), "--repeat", str(a.repeat), "-o", out],
                       capture_output=True, text=True, timeout=600)
    if r.returncode != 0:
        raise SystemExit(f"{dppc} {name}: {r.stderr.strip()}")
    ms = float(re.search(r"kernels ([0-9.]+) ms\)", r.stderr).group(1))
    return ms, rel_l2(np.load(out), name)


def rel_l2(got, name):
    ref = refs[name]
    return float(np.linalg.norm(got.astype(np.float64) - ref) / np.linalg.norm(ref))


def numpy_ms(name, args):
    """NumPy on the same float32 inputs, one thread, for scale: its median
    time and its result"""
    inputs = numpy_args(args, np.float32)
    got = MAPS[name](*inputs)
    ts = []
    for _ in range(a.repeat):
        t = time.perf_counter()
        MAPS[name](*inputs)
        ts.append((time.perf_counter() - t) * 1e3)
    return statistics.median(ts), got


times = {(d, name): [] for d in a.dppc + ["numpy"] for name, _ in CASES}
errors = {}
for _ in range(a.rounds):
    for name, args in CASES:
        for d in a.dppc:
            ms, err = run(d, name, args)
            times[(d, name)].append(ms)
            errors[(d, name)] = err
        ms, got = numpy_ms(name, args)
        times[("numpy", name)].append(ms)
        errors[("numpy", name)] = rel_l2(got, name)

print(f"# gathering maps, {platform.processor() or platform.machine()}, {a.threads} threads, "
      f"{time.strftime('%Y-%m-%d')}")
print(f"gather and stencil: 2^{a.log2} f32; laplace: {a.side}^3 f32; rows: {m.shape[0]} x {m.shape[1]} f32; each cell: median (fastest) of "
      f"{a.rounds} rounds' median kernel times of {a.repeat} runs, ms; rel_l2 against NumPy float64\n")
tools = a.dppc + ["numpy"]
print("| map | " + " | ".join(tools[:-1]) + " | NumPy (float32, 1 thread) |")
print("|---" * (len(tools) + 1) + "|")
for name, _ in CASES:
    cells = [f"{statistics.median(times[(d, name)]):.1f} ({min(times[(d, name)]):.1f}), rel_l2 "
             f"{errors[(d, name)]:.1e}" for d in tools]
    print(f"| {name} | " + " | ".join(cells) + " |")
if a.jsonl:
    with open(a.jsonl, "w") as f:
        for (d, name), ts in times.items():
            f.write(json.dumps({"bench": "gathers", "tool": "numpy" if d == "numpy" else "dpp", "dppc": d, "map": name, "target": "cpu",
                                "threads": a.threads, "n": a.side ** 3 if name == "laplace" else n,
                                "ms": statistics.median(ts), "ms_rounds": ts, "rel_l2": errors[(d, name)],
                                "date": time.strftime("%Y-%m-%d")}) + "\n")
