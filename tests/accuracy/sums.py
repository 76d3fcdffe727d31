"""Float32 sums and scans of positive values against float64, for each
accumulation choice in tests/accuracy/sums.dpp, at n = 2^12, 2^16, 2^20 and
2^24, each under its worst-case bound (u = 2^-24, relative to the exact sum,
which for positive values bounds every partial sum's error too):

  sequential loop          (n - 1) u         every addition's rounding, in a chain
  reduce on the CPU        (g/8 + 8 + c) u   chunks of g = max(8192, n/256) values, each
                                             in 8 interleaved lanes, then c = n/g chunks
                                             in order (the depth of that summation tree)
  pairwise (loop of maps)  log2(n) u         a balanced tree
  compensated (operator)   4 u               2u + n u^2 for Fast2Sum pairs, and the last
                                             rounding of sum + compensation
  scan on the CPU          (g + c + 8) u     a chunk's own prefix, then c chunk totals
  compensated scan         4 u
  pairwise scan (maps)     log2(n) u         each prefix a balanced tree (Hillis-Steele)
  a row folded by one      (n - 1) u         a segmented reduce of 32 rows, each folded
  thread, sequential                         along the row by one thread
  the same, --pairwise     log2(n) u         the fold as a cascade (a binary counter of
                                             partial sums): the balanced tree, in order

Negative controls, expected to exceed a bound: the sequential sum and the
plain scan exceed the pairwise bound at 2^24, the sequential row fold exceeds it at 2^20, and the compensated operator compiled with
reassociation allowed (DPP_UNSAFE_MATH_FOR_TESTS: -ffast-math) loses its
compensation and exceeds 4 u.

usage: sums.py DPPC SUMS_DPP
"""
import math
import os
import subprocess
import sys
import tempfile

import numpy as np

dppc, program = sys.argv[1], sys.argv[2]
hooks = "--hooks" in sys.argv[3:]  # a build with DPP_TEST_HOOKS: the -ffast-math negative control
work = tempfile.mkdtemp()
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from tally import check, finish  # noqa: E402

U = 2.0 ** -24


def run(entry, args, target="cpu", env=None):
    out = os.path.join(work, "out.npy")
    cmd = [dppc, "run", program, "--entry", entry, *args, f"--target={target}"]
    scan = entry.startswith("scan")
    if scan:
        cmd += ["-o", out]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=900, env={**os.environ, **(env or {})})
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)}: {r.stderr}")
    return np.load(out).astype(np.float64) if scan else float(r.stdout.split()[-1])


def cpu_reduce_bound(n):
    g = max(8192, (n + 255) // 256)
    return (g / 8 + 8 + (n + g - 1) // g) * U


def cpu_scan_bound(n):
    g = max(8192, min(65536, (n + 255) // 256))
    return (g + (n + g - 1) // g + 8) * U


rng = np.random.default_rng(2026)
for log_n in (12, 16, 20, 24):
    n = 1 << log_n
    x = rng.random(n, dtype=np.float32)
    path = os.path.join(work, f"x{log_n}.npy")
    np.save(path, x)
    exact = math.fsum(x.astype(np.float64))
    prefix = np.cumsum(x.astype(np.float64))  # float64: its own error ~ n 1e-16, far below every bound here

    def rel(v):
        return abs(v - exact) / exact

    targets = ["cpu", "interp"] if log_n <= 16 else ["cpu"]
    results = {}
    for target in targets:
        for name, entry, args, bound in [
            ("sequential", "sum_sequential", [path], (n - 1) * U),
            ("pairwise", "sum_pairwise", [path, str(log_n)], log_n * U),
            ("compensated", "sum_kahan", [path], 4 * U),
        ] + ([("reduce", "sum_reduce", [path], cpu_reduce_bound(n))] if target == "cpu" else []):
            err = rel(run(entry, args, target))
            results[(target, name)] = err
            check(f"2^{log_n} {name} sum on {target} within {bound / U:.0f} u", err <= bound,
                  f"relative error {err:.3g} = {err / U:.2f} u")
    for name, entry, args, bound in [("scan", "scan_plain", [path], cpu_scan_bound(n)),
                                     ("pairwise scan", "scan_pairwise", [path, str(log_n)], log_n * U),
                                     ("compensated scan", "scan_kahan", [path], 4 * U)]:
        got = run(entry, args)
        err = float(np.max(np.abs(got - prefix) / prefix))
        results[("cpu", name)] = err
        check(f"2^{log_n} {name} on cpu within {bound / U:.0f} u at every prefix", err <= bound,
              f"largest relative error {err:.3g} = {err / U:.2f} u")
    print(f"n = 2^{log_n}: " + ", ".join(f"{t} {k} {v / U:.2f} u" for (t, k), v in results.items()))
    if log_n == 24:
        seq = results[("cpu", "sequential")]
        check("negative control: at 2^24 the sequential sum exceeds the pairwise bound", seq > log_n * U,
              f"{seq / U:.1f} u vs {log_n} u")
        plain_scan = results[("cpu", "scan")]
        check("negative control: at 2^24 the plain scan exceeds the pairwise scan's bound", plain_scan > log_n * U,
              f"{plain_scan / U:.1f} u vs {log_n} u")


# Rows folded by one thread each (32 rows: too many to split a row over the
# pool), sequentially and with --pairwise
for log_n in (12, 16, 20):
    n = 1 << log_n
    x = rng.random((32, n), dtype=np.float32)
    path, out = os.path.join(work, f"rows{log_n}.npy"), os.path.join(work, "rows_out.npy")
    np.save(path, x)
    exact = np.array([math.fsum(row) for row in x.astype(np.float64)])
    errs = {}
    for name, extra, bound in [("sequential", [], (n - 1) * U), ("pairwise", ["--pairwise"], log_n * U)]:
        r = subprocess.run([dppc, "run", program, "--entry", "sum_row", path, "-o", out, "--target=cpu", *extra],
                           capture_output=True, text=True, timeout=900)
        err = float(np.max(np.abs(np.load(out).astype(np.float64) - exact) / exact)) if r.returncode == 0 else math.inf
        errs[name] = err
        check(f"2^{log_n} rows, {name} fold by one thread, within {bound / U:.0f} u", err <= bound,
              f"largest relative error {err / U:.2f} u {r.stderr}")
    print(f"rows of 2^{log_n}: sequential fold {errs['sequential'] / U:.2f} u, pairwise {errs['pairwise'] / U:.2f} u")
    if log_n == 20:
        check("negative control: at 2^20 the sequential row fold exceeds the pairwise bound",
              errs["sequential"] > log_n * U, f"{errs['sequential'] / U:.1f} u vs {log_n} u")

# A hard sum: 1 followed by 2^20 - 1 values of 0.75 u, each below half an ulp
# of 1, so a running sum that starts at 1 drops them all.  The CPU's reduce
# drops those of the first lane; compensated summation keeps them, and loses
# them again when reassociation is allowed.
n = 1 << 20
x = np.full(n, 0.75 * U, np.float32)
x[0] = 1.0
path = os.path.join(work, "hard.npy")
np.save(path, x)
exact = math.fsum(x.astype(np.float64))
plain = abs(run("sum_reduce", [path]) - exact) / exact
kahan = abs(run("sum_kahan", [path]) - exact) / exact
check("hard sum: compensated within 4 u", kahan <= 4 * U, f"{kahan / U:.2f} u")
check("hard sum: the plain reduce exceeds 4 u (the case is hard)", plain > 4 * U, f"{plain / U:.1f} u")
if hooks:
    unsafe = abs(run("sum_kahan", [path], "cpu", {"DPP_UNSAFE_MATH_FOR_TESTS": "1"}) - exact) / exact
    check("negative control: compensated summation compiled with -ffast-math exceeds 4 u", unsafe > 4 * U,
          f"{unsafe / U:.1f} u")
    print(f"hard sum (1 and 2^20 - 1 values of 0.75 u): reduce {plain / U:.1f} u, compensated {kahan / U:.2f} u, "
          f"compensated with -ffast-math {unsafe / U:.1f} u")
else:
    print(f"hard sum (1 and 2^20 - 1 values of 0.75 u): reduce {plain / U:.1f} u, compensated {kahan / U:.2f} u "
          "(the -ffast-math negative control needs a DPP_TEST_HOOKS build)")
# A long left fold: 2e6 values of 0.1.  Compensation without
# renormalisation (kahan) loses hundreds of u in the interpreter's left
# fold; the double-word operator's high part stays within 1 u there, in the
# CPU's order and at every prefix of the CPU's scan.
n = 2_000_000
x = np.full(n, 0.1, np.float32)
path = os.path.join(work, "tenths.npy")
np.save(path, x)
exact = math.fsum(x.astype(np.float64))
errs = {}
for target in ("interp", "cpu"):
    errs[f"kahan {target}"] = abs(run("sum_kahan", [path], target) - exact) / exact
    errs[f"dw {target}"] = abs(run("sum_dw", [path], target) - exact) / exact
    check(f"2e6 x 0.1: double-word sum on {target} within 1 u", errs[f"dw {target}"] <= U,
          f"{errs[f'dw {target}'] / U:.2f} u")
prefix = np.cumsum(x.astype(np.float64))
got = run("scan_dw", [path])
errs["dw scan cpu"] = float(np.max(np.abs(got - prefix) / prefix))
check("2e6 x 0.1: double-word scan on cpu within 1 u at every prefix", errs["dw scan cpu"] <= U,
      f"{errs['dw scan cpu'] / U:.2f} u")
check("negative control: compensation without renormalisation loses more than 100 u in a left fold",
      errs["kahan interp"] > 100 * U, f"{errs['kahan interp'] / U:.1f} u")
print("2e6 x 0.1: " + ", ".join(f"{k} {v / U:.2f} u" for k, v in errs.items()))
finish()
