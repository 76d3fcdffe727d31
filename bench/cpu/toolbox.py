"""CPU benchmark of the toolbox against NumPy: reduce_by_index as a
histogram (np.bincount), scatter (fancy assignment) and the sorts (np.sort,
np.argsort) and filter (boolean masks), each checked
against NumPy's answer (integer results: exactly; float sums: against a
float64 reference) before it is timed.

Runs through the Python package (python/), the library's C API under it;
the time is the call's wall time (arguments in, result array out), the
median of RUNS after one warm-up, NumPy's likewise.

usage: PYTHONPATH=python DPP_LIBRARY=BUILD/runtime/libdpp.so \
       python3 bench/cpu/toolbox.py [--log2 26] [--runs 11] [--threads T] > table.md
"""
import argparse
import os
import platform
import statistics
import time

import numpy as np

import dpp

ap = argparse.ArgumentParser()
ap.add_argument("--log2", type=int, default=26)
ap.add_argument("--runs", type=int, default=11)
ap.add_argument("--threads", type=int, default=0)
ap.add_argument("--sort-log2", type=int, default=24)
a = ap.parse_args()
n = 1 << a.log2

SOURCE = """
op addi(a: i32, b: i32) -> i32 neutral 0 = a + b
op addf(a: f32, b: f32) -> f32 neutral 0.0 = a + b
entry counts(x: [n]i32, bins: i32) -> [bins]i32 =
    reduce_by_index(replicate(bins, 0), addi, x, replicate(n, 1))
entry weighted(x: [n]i32, w: [n]f32, bins: i32) -> [bins]f32 =
    reduce_by_index(replicate(bins, 0.0), addf, x, w)
entry put(d: [m]f32, i: [n]i32, v: [n]f32) -> [m]f32 = scatter(d, i, v)
entry sort_f32(x: [n]f32) -> [n]f32 = sort(x)
entry sort_i32(x: [n]i32) -> [n]i32 = sort(x)
entry by_key(k: [n]f32, v: [n]i32) -> ([n]f32, [n]i32) = sort_by_key(k, v)
entry keep(x: [n]f32, t: f32) -> [_]f32 = filter(|v| v > t, x)
entry kept_sum(x: [n]f32, t: f32) -> f32 = reduce(addf, filter(|v| v > t, x))
"""
options = {"threads": a.threads} if a.threads else {}
prog = dpp.compile(SOURCE, target="cpu", **options)


def median_ms(f):
    f()
    times = []
    for _ in range(a.runs):
        t = time.perf_counter()
        f()
        times.append((time.perf_counter() - t) * 1e3)
    return statistics.median(times)


rng = np.random.default_rng(7)
rows = []
for bins, skew in [(256, False), (256, True), (1 << 16, False), (1 << 24, False)]:
    if skew:  # half of the values in one bin, the rest uniform
        x = np.where(rng.uniform(0, 1, n) < 0.5, 3, rng.integers(0, bins, n)).astype(np.int32)
    else:
        x = rng.integers(0, bins, n).astype(np.int32)
    want = np.bincount(x, minlength=bins)
    got = prog.counts(x, bins)
    assert np.array_equal(got, want.astype(np.int32)), "counts differ from np.bincount"
    d = median_ms(lambda: prog.counts(x, bins))
    b = median_ms(lambda: np.bincount(x, minlength=bins))
    rows.append((f"counts, {bins} bins{' (half in one bin)' if skew else ''}", d, "np.bincount(x, minlength)", b,
                 "exact"))
    w = rng.uniform(0, 1, n).astype(np.float32)
    ref = np.bincount(x, weights=w.astype(np.float64), minlength=bins)
    got = prog.weighted(x, w, bins).astype(np.float64)
    err = float(np.max(np.abs(got - ref) / np.maximum(ref, 1e-30)))
    d = median_ms(lambda: prog.weighted(x, w, bins))
    b = median_ms(lambda: np.bincount(x, weights=w, minlength=bins))
    rows.append((f"weighted f32 sums, {bins} bins{' (half in one bin)' if skew else ''}", d,
                 "np.bincount(x, weights, minlength) (float64)", b, f"max rel {err:.1e}"))
m = 1 << 20
i = rng.integers(0, m, n).astype(np.int32)
v = rng.standard_normal(n).astype(np.float32)
dest = np.zeros(m, np.float32)


def numpy_scatter():
    out = dest.copy()
    out[i] = v
    return out


assert np.array_equal(prog.put(dest, i, v), numpy_scatter()), "scatter differs from NumPy's assignment"
rows.append((f"scatter into 2^20 (last write wins)", median_ms(lambda: prog.put(dest, i, v)),
             "out = d.copy(); out[i] = v", median_ms(numpy_scatter), "exact"))

xu = rng.uniform(0, 1, n).astype(np.float32)
for frac in (0.5, 0.01):
    t = np.float32(1 - frac)
    assert np.array_equal(prog.keep(xu, t), xu[xu > t]), "filter differs from NumPy's mask"
    rows.append((f"filter, {frac:.0%} kept", median_ms(lambda: prog.keep(xu, t)), "x[x > t]",
                 median_ms(lambda: xu[xu > t]), "exact"))
t = np.float32(0.5)
ref = float(np.sum(xu[xu > t], dtype=np.float64))
got = prog.kept_sum(xu, t)
rows.append(("sum of the kept (filter into reduce: no intermediate)", median_ms(lambda: prog.kept_sum(xu, t)),
             "x[x > t].sum()", median_ms(lambda: xu[xu > t].sum()), f"rel {abs(got - ref) / ref:.1e}"))
ns = 1 << a.sort_log2
xf = rng.standard_normal(ns).astype(np.float32)
assert prog.sort_f32(xf).tobytes() == np.sort(xf).tobytes(), "sort differs from np.sort"
rows.append((f"sort of 2^{a.sort_log2} f32 (stable radix)", median_ms(lambda: prog.sort_f32(xf)), "np.sort(x)",
             median_ms(lambda: np.sort(xf)), "exact"))
xi = rng.integers(-2 ** 31, 2 ** 31, ns, dtype=np.int64).astype(np.int32)
assert np.array_equal(prog.sort_i32(xi), np.sort(xi)), "sort differs from np.sort"
rows.append((f"sort of 2^{a.sort_log2} i32", median_ms(lambda: prog.sort_i32(xi)), "np.sort(x)",
             median_ms(lambda: np.sort(xi)), "exact"))
vi = np.arange(ns, dtype=np.int32)
ks, vs = prog.by_key(xf, vi)
order = np.argsort(xf, kind="stable")
assert np.array_equal(ks, xf[order]) and np.array_equal(vs, vi[order]), "sort_by_key differs from NumPy's"


def numpy_by_key():
    o = np.argsort(xf, kind="stable")
    return xf[o], vi[o]


rows.append((f"sort_by_key of 2^{a.sort_log2} (f32 keys, i32 values)", median_ms(lambda: prog.by_key(xf, vi)),
             "o = np.argsort(k, kind='stable'); k[o], v[o]", median_ms(numpy_by_key), "exact"))
cpu = platform.processor() or "unknown CPU"
try:
    cpu = next(line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo") if line.startswith("model name"))
except (OSError, StopIteration):
    pass
print(f"# CPU toolbox: reduce_by_index, scatter and sorts against NumPy, 2^{a.log2} values (sorts 2^{a.sort_log2})\n")
print(f"{cpu}, {os.cpu_count()} logical cores; NumPy {np.__version__}; dpp {dpp.__version__}; "
      f"median of {a.runs} calls after a warm-up, wall time of the call (ms).\n")
print("| dpp (CPU target) | ms | NumPy | ms | NumPy / dpp | dpp's error |")
print("|---|---|---|---|---|---|")
for name, d, other, b, err in rows:
    print(f"| {name} | {d:.1f} | `{other}` | {b:.1f} | {b / d:.2f}x | {err} |")
