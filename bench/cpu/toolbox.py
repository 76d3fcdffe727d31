"""CPU benchmark of the toolbox against NumPy: reduce_by_index as a
histogram (np.bincount), scatter (fancy assignment) and the sorts (np.sort,
np.argsort) and filter (boolean masks), each checked
against NumPy's answer (integer results: exactly; float sums: against a
float64 reference) before it is timed; and against the same operations
written by hand in C with OpenMP (bench/cpu/toolbox_omp.c, built as
BUILD/bench/libtoolbox_omp.so; --omp names it), called through ctypes
with a new result array per call as dpp's and NumPy's calls make.

Runs through the Python package (python/), the library's C API under it;
the time is the call's wall time (arguments in, result array out), the
median of RUNS after one warm-up, NumPy's likewise.

usage: PYTHONPATH=python DPP_LIBRARY=BUILD/runtime/libdpp.so \
       python3 bench/cpu/toolbox.py [--log2 26] [--runs 11] [--threads T] > table.md
"""
import argparse
import ctypes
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
ap.add_argument("--omp", default="build/bench/libtoolbox_omp.so")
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


omp = ctypes.CDLL(os.path.abspath(a.omp)) if os.path.exists(a.omp) else None
P = np.ctypeslib.ndpointer
I64, F32 = ctypes.c_int64, ctypes.c_float
if omp:
    omp.hand_histogram.argtypes = [I64, P(np.int32), ctypes.c_int32, P(np.int32)]
    omp.hand_histogram_f32.argtypes = [I64, P(np.int32), P(np.float32), ctypes.c_int32, P(np.float32)]
    omp.hand_scatter.argtypes = [I64, P(np.float32), I64, P(np.int32), P(np.float32), P(np.float32)]
    omp.hand_filter.argtypes = [I64, P(np.float32), F32, P(np.float32)]
    omp.hand_filter.restype = I64
    omp.hand_filter_sum.argtypes = [I64, P(np.float32), F32]
    omp.hand_filter_sum.restype = F32
    omp.hand_sort_u32.argtypes = [I64, ctypes.c_void_p, ctypes.c_int]


def omp_call(check, run):
    """The hand-written version's median time, after checking its answer; None without the library."""
    if not omp:
        return None
    assert check(run()), "the OpenMP version's answer differs"
    return median_ms(run)


def omp_hist(x, bins):
    out = np.empty(bins, np.int32)
    omp.hand_histogram(len(x), x, bins, out)
    return out


def omp_hist_f32(x, w, bins):
    out = np.empty(bins, np.float32)
    omp.hand_histogram_f32(len(x), x, w, bins, out)
    return out


def omp_sort(x):
    out = x.copy()
    omp.hand_sort_u32(len(out), out.ctypes.data, int(out.dtype == np.float32))
    return out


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
    o = omp_call(lambda r: np.array_equal(r, want), lambda: omp_hist(x, bins))
    rows.append((f"counts, {bins} bins{' (half in one bin)' if skew else ''}", d, "np.bincount(x, minlength)", b,
                 "exact", o))
    w = rng.uniform(0, 1, n).astype(np.float32)
    ref = np.bincount(x, weights=w.astype(np.float64), minlength=bins)
    got = prog.weighted(x, w, bins).astype(np.float64)
    err = float(np.max(np.abs(got - ref) / np.maximum(ref, 1e-30)))
    d = median_ms(lambda: prog.weighted(x, w, bins))
    b = median_ms(lambda: np.bincount(x, weights=w, minlength=bins))
    o = omp_call(lambda r: np.allclose(r, ref, rtol=1e-4), lambda: omp_hist_f32(x, w, bins))
    rows.append((f"weighted f32 sums, {bins} bins{' (half in one bin)' if skew else ''}", d,
                 "np.bincount(x, weights, minlength) (float64)", b, f"max rel {err:.1e}", o))
m = 1 << 20
i = rng.integers(0, m, n).astype(np.int32)
v = rng.standard_normal(n).astype(np.float32)
dest = np.zeros(m, np.float32)


def numpy_scatter():
    out = dest.copy()
    out[i] = v
    return out


def omp_scatter():
    out = np.empty(m, np.float32)
    omp.hand_scatter(m, dest, n, i, v, out)
    return out


want = numpy_scatter()
assert np.array_equal(prog.put(dest, i, v), want), "scatter differs from NumPy's assignment"
rows.append((f"scatter into 2^20 (last write wins)", median_ms(lambda: prog.put(dest, i, v)),
             "out = d.copy(); out[i] = v", median_ms(numpy_scatter), "exact",
             omp_call(lambda r: np.array_equal(r, want), omp_scatter)))

xu = rng.uniform(0, 1, n).astype(np.float32)
for frac in (0.5, 0.01):
    t = np.float32(1 - frac)
    want = xu[xu > t]
    assert np.array_equal(prog.keep(xu, t), want), "filter differs from NumPy's mask"

    def omp_filter():
        out = np.empty(n, np.float32)
        return out[:omp.hand_filter(n, xu, t, out)]
    rows.append((f"filter, {frac:.0%} kept", median_ms(lambda: prog.keep(xu, t)), "x[x > t]",
                 median_ms(lambda: xu[xu > t]), "exact", omp_call(lambda r: np.array_equal(r, want), omp_filter)))
t = np.float32(0.5)
ref = float(np.sum(xu[xu > t], dtype=np.float64))
got = prog.kept_sum(xu, t)
# the hand-written sum is a float32 accumulator per thread (OpenMP's
# reduction): its error is reported, not bounded
hand_err = f"; OpenMP's rel {abs(omp.hand_filter_sum(n, xu, t) - ref) / ref:.1e}" if omp else ""
rows.append(("sum of the kept (filter into reduce: no intermediate)", median_ms(lambda: prog.kept_sum(xu, t)),
             "x[x > t].sum()", median_ms(lambda: xu[xu > t].sum()), f"rel {abs(got - ref) / ref:.1e}{hand_err}",
             omp_call(lambda r: True, lambda: omp.hand_filter_sum(n, xu, t))))
ns = 1 << a.sort_log2
xf = rng.standard_normal(ns).astype(np.float32)
assert prog.sort_f32(xf).tobytes() == np.sort(xf).tobytes(), "sort differs from np.sort"
rows.append((f"sort of 2^{a.sort_log2} f32 (stable radix)", median_ms(lambda: prog.sort_f32(xf)), "np.sort(x)",
             median_ms(lambda: np.sort(xf)), "exact", omp_call(lambda r: np.array_equal(r, np.sort(xf)), lambda: omp_sort(xf))))
xi = rng.integers(-2 ** 31, 2 ** 31, ns, dtype=np.int64).astype(np.int32)
assert np.array_equal(prog.sort_i32(xi), np.sort(xi)), "sort differs from np.sort"
rows.append((f"sort of 2^{a.sort_log2} i32", median_ms(lambda: prog.sort_i32(xi)), "np.sort(x)",
             median_ms(lambda: np.sort(xi)), "exact", omp_call(lambda r: np.array_equal(r, np.sort(xi)), lambda: omp_sort(xi))))
vi = np.arange(ns, dtype=np.int32)
ks, vs = prog.by_key(xf, vi)
order = np.argsort(xf, kind="stable")
assert np.array_equal(ks, xf[order]) and np.array_equal(vs, vi[order]), "sort_by_key differs from NumPy's"


def numpy_by_key():
    o = np.argsort(xf, kind="stable")
    return xf[o], vi[o]


rows.append((f"sort_by_key of 2^{a.sort_log2} (f32 keys, i32 values)", median_ms(lambda: prog.by_key(xf, vi)),
             "o = np.argsort(k, kind='stable'); k[o], v[o]", median_ms(numpy_by_key), "exact", None))
cpu = platform.processor() or "unknown CPU"
try:
    cpu = next(line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo") if line.startswith("model name"))
except (OSError, StopIteration):
    pass
print(f"# CPU toolbox: reduce_by_index, scatter and sorts against NumPy, 2^{a.log2} values (sorts 2^{a.sort_log2})\n")
print(f"{cpu}, {os.cpu_count()} logical cores; NumPy {np.__version__}; dpp {dpp.__version__}; "
      f"median of {a.runs} calls after a warm-up, wall time of the call (ms).\n")
print("| dpp (CPU target) | ms | NumPy | ms | NumPy / dpp | dpp's error | OpenMP by hand, ms | OpenMP / dpp |")
print("|---|---|---|---|---|---|---|---|")
for name, d, other, b, err, o in rows:
    hand = f"{o:.1f} | {o / d:.2f}x" if o is not None else "- | -"
    print(f"| {name} | {d:.1f} | `{other}` | {b:.1f} | {b / d:.2f}x | {err} | {hand} |")
