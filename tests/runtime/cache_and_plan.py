"""The kernel cache across processes, and the plan's peak against the
runtime's measured peak.

Cache: a first process compiles (Clang and the optimiser run once); a
second process with the compiler made unreachable (DPP_CLANG points
nowhere) still runs, from the cache, with neither; a truncated and a
corrupted entry are detected and rebuilt; with no cache and no compiler,
the run fails with a message naming the compiler (never a silent fall
back to the interpreter).

Plan: for every example, the peak bytes of `dppc run --stats` on the CPU
equal the peak of `dppc --emit=plan` for the same sizes, fused and with
--no-fuse."""
import glob
import os
import re
import subprocess
import sys
import tempfile

import numpy as np

dppc, examples = sys.argv[1], sys.argv[2]  # argv[3]: the clang binary
work = tempfile.mkdtemp()
failures = []


def run(args, cache, clang=None):
    env = dict(os.environ, DPP_CACHE_DIR=cache)
    if clang:
        env["DPP_CLANG"] = clang
    return subprocess.run([dppc, *args], capture_output=True, text=True, env=env, timeout=300)


def stat(r, pattern):
    m = re.search(pattern, r.stderr)
    return int(m.group(1)) if m else None


def check(cond, what):
    if not cond:
        failures.append(what)


# ---- the cache ----
# Both processes use a clang wrapper that logs each time it runs: the
# second process must find its kernels in the cache and never run it.
cache = os.path.join(work, "cache")
log = os.path.join(work, "clang.log")
wrapper = os.path.join(work, "clang")
with open(wrapper, "w") as f:
    f.write(f"#!/bin/sh\necho run >> {log}\nexec {sys.argv[3]} \"$@\"\n")
os.chmod(wrapper, 0o755)
x = os.path.join(work, "x.npy")
np.save(x, np.arange(100, dtype=np.float32))
saxpy = ["run", os.path.join(examples, "saxpy.dpp"), "--entry", "saxpy", "2", x, x, "--target=cpu", "--stats"]
first = run(saxpy, cache, clang=wrapper)
check(first.returncode == 0, f"first run failed: {first.stderr}")
check(stat(first, r"clang [\d.]+ ms in (\d+) runs") == 1, f"first run should run clang once: {first.stderr}")
check(stat(first, r"(\d+) miss") == 1, "first run should miss the cache")
second = run(saxpy, cache, clang=wrapper)
check(second.returncode == 0, f"second run failed: {second.stderr}")
check(stat(second, r"clang [\d.]+ ms in (\d+) runs") == 0, "second run ran clang")
check(stat(second, r"optimiser [\d.]+ ms in (\d+) runs") == 0, "second run ran the optimiser")
check(stat(second, r"(\d+) hit") == 1, "second run should hit the cache")
check(open(log).read().count("run") == 1, "clang ran in the second process")
check(first.stdout == second.stdout, "cached kernels give other results")
entries = glob.glob(os.path.join(cache, "*.o"))
check(len(entries) == 1, f"one cache entry expected, found {entries}")
if entries:
    data = open(entries[0], "rb").read()
    for label, damaged in (("truncated", data[: len(data) // 2]),
                           ("corrupted", data[:100] + bytes([data[100] ^ 0xFF]) + data[101:])):
        with open(entries[0], "wb") as f:
            f.write(damaged)
        r = run(saxpy, cache, clang=wrapper)
        check(r.returncode == 0 and r.stdout == first.stdout, f"{label} entry: run failed or differs: {r.stderr}")
        check(stat(r, r"(\d+) rebuilt") == 1, f"{label} entry was not detected: {r.stderr}")
        check(open(entries[0], "rb").read() == data, f"{label} entry was not rebuilt to the same object")
# sizes and scalars are kernel parameters: another size and another value
# of a reuse the same object code
x2 = os.path.join(work, "x2.npy")
np.save(x2, np.arange(777, dtype=np.float32))
other = run(["run", os.path.join(examples, "saxpy.dpp"), "--entry", "saxpy", "-3.5", x2, x2, "--target=cpu",
             "--stats"], cache, clang=wrapper)
check(other.returncode == 0 and stat(other, r"(\d+) hit") == 1 and stat(other, r"clang [\d.]+ ms in (\d+) runs") == 0,
      f"a new size or scalar recompiled: {other.stderr}")
check(open(log).read().count("run") == 3, "clang ran for a new size or scalar")
nocache = run(saxpy, os.path.join(work, "empty"), clang="/nonexistent/clang")
check(nocache.returncode == 1 and "/nonexistent/clang" in nocache.stderr,
      f"no compiler and no cache must fail naming the compiler: {nocache.returncode} {nocache.stderr}")
leftover = [f for f in os.listdir(cache) if f.endswith(".tmp")]
check(not leftover, f"temporary files left in the cache: {leftover}")

# ---- the plan's peak against the measured peak ----
rng = np.random.default_rng(3)


def save(name, a):
    p = os.path.join(work, name)
    np.save(p, a)
    return p


cases = [
    ("saxpy", "saxpy", ["1.5", save("a.npy", rng.standard_normal(5000).astype(np.float32)),
                        save("b.npy", rng.standard_normal(5000).astype(np.float32))], ["n=5000"]),
    ("prefix_sum", "inclusive", [save("i.npy", rng.integers(0, 9, 20000).astype(np.int32))], ["n=20000"]),
    ("prefix_sum", "exclusive", [save("i.npy", rng.integers(0, 9, 20000).astype(np.int32))], ["n=20000"]),
    ("tuple_scan", "recurrence", [save("ta.npy", rng.uniform(0, 1, 3000).astype(np.float32)),
                                  save("tb.npy", rng.uniform(0, 1, 3000).astype(np.float32))], ["n=3000"]),
    ("segmented_reduce", "row_sums", [save("m.npy", rng.standard_normal((30, 70)).astype(np.float32))],
     ["rows=30", "cols=70"]),
    ("segmented_reduce", "row_max", [save("m.npy", rng.standard_normal((30, 70)).astype(np.float32))],
     ["rows=30", "cols=70"]),
    ("loop", "diffuse", [save("u.npy", rng.uniform(0, 1, 500).astype(np.float32)), "0.25", "7"],
     ["n=500", "steps=7"]),
    ("render_sr", "render", ["20", "16", "40"], ["w=20", "h=16", "s=40"]),
    ("render_aor", "render", [save("v.npy", rng.uniform(0, 1, (8, 9, 10)).astype(np.float32)), "11"],
     ["d=8", "h=9", "w=10", "steps=11"]),
    ("render_over", "composite", [save("al.npy", rng.uniform(0, 0.2, (6, 50)).astype(np.float32)),
                                  save("g.npy", rng.uniform(0, 1, (6, 50)).astype(np.float32))],
     ["rays=6", "samples=50"]),
]
covered = set()
for program, entry, args, sizes in cases:
    covered.add(program)
    path = os.path.join(examples, program + ".dpp")
    for extra in ([], ["--no-fuse"]):
        plan = run(["--emit=plan", path, "--entry", entry, *extra, *sum((["--size", s] for s in sizes), [])], cache)
        m = re.search(r"^peak (\d+) bytes", plan.stdout, re.M)
        r = run(["run", path, "--entry", entry, *args, "--target=cpu", "--stats", *extra], cache)
        got = stat(r, r"peak (\d+) bytes")
        if not m or got is None:
            failures.append(f"{program}.{entry} {extra}: no peak ({plan.stderr} {r.stderr})")
        elif int(m.group(1)) != got:
            failures.append(f"{program}.{entry} {extra}: plan peak {m.group(1)}, measured {got}")
missing = {os.path.basename(p)[:-4] for p in glob.glob(os.path.join(examples, "*.dpp"))} - covered
check(not missing, f"examples without a peak check: {sorted(missing)}")
for f in failures:
    print("FAIL", f)
print(f"{len(failures)} failed")
sys.exit(1 if failures else 0)
