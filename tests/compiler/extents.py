"""Run-time extents of zipped arrays, on every target.

A map over arrays of different lengths is an error the interpreter
reports ("map over arrays of different lengths: 5 and 6" at the array
that differs).  Fusion makes a zip's arrays one axis, so the compiled
targets check the lengths on the host before the kernels run
(IrExtentCheck); without that check they silently drop or invent
elements.  Random programs zip arrays whose lengths are expressions of
the sizes and of scalar parameters (n + k, n - k, k, a loop's index ...),
at the top, feeding a scan or a reduce, inside a map over rows, inside a
map over an index space and inside a host loop, and run with lengths that
agree and that do not.  Every compiled run (CPU fused and --no-fuse; the
CUDA target through a do-nothing driver when one is given, for the runs
that must fail before any kernel) must give the interpreter's result or
its exact error.

usage: extents.py DPPC COUNT SEED [NULL_LIBCUDA]
"""
import os
import random
import subprocess
import sys
import tempfile

import numpy as np

dppc, count, seed = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
null_cuda = sys.argv[4] if len(sys.argv) > 4 else None
rng = random.Random(seed)
work = tempfile.mkdtemp()
env = dict(os.environ, DPP_CACHE_DIR=os.path.join(work, "cache"))

HEADER = "op addi(a: i32, b: i32) -> i32 neutral 0 = a + b\n"


def length(size, scalars):
    """An i32 length expression that is usually, not always, size."""
    k = rng.choice(scalars)
    return rng.choice([size, f"{size} + {k}", f"{size} - {k}", k, f"{size} * {k}", f"max({size}, {k})",
                       f"{size} + {k} - {k}", f"2 * {size} - {size}"])


def program():
    """One entry with one zip whose other length may differ."""
    shape = rng.choice(["top", "scan", "reduce", "rows", "space", "two_iotas", "three", "loop", "loop_index"])
    f = rng.choice(["a + j", "a * j - a", "max(a, j)", "(a ^ j) + 1"])
    if shape == "top":
        body = f"map(|a, j| {f}, x, iota({length('n', ['k', 'k2'])}))"
        return "[n]i32", body
    if shape == "scan":
        return "[n]i32", f"scan(addi, map(|a, j| {f}, x, iota({length('n', ['k'])})))"
    if shape == "reduce":
        return "i32", f"reduce(addi, map(|a, j| {f}, x, iota({length('n', ['k', 'k2'])})))"
    if shape == "rows":
        return "[r]i32", f"map(|row| reduce(addi, map(|a, j| {f}, row, iota({length('c', ['k'])}))), m)"
    if shape == "space":
        return "[3]i32", (f"map(|i| reduce(addi, map(|a, j| {f} + i, x, iota({length('n', ['k'])}))), "
                          f"iota(3))")
    if shape == "two_iotas":
        return "[n]i32", f"map(|a, j| {f}, iota(n), iota({length('n', ['k'])}))"
    if shape == "three":
        return "[n]i32", f"map(|a, b, j| {f} + b, x, x, iota({length('n', ['k'])}))"
    if shape == "loop":
        return "[n]i32", f"loop (s = x) for t < k2 do map(|a, j| {f}, s, iota({length('n', ['k'])}))"
    return "[n]i32", f"loop (s = x) for t < k2 do map(|a, j| {f}, s, iota({length('n', ['t', 'k'])}))"


def run(path, args, *options, env_extra=None):
    e = dict(env, **(env_extra or {}))
    r = subprocess.run([dppc, "run", path, "--entry", "e", "--op-checks=off", *options, *args], capture_output=True,
                       text=True,
                       timeout=120, env=e)
    return r.returncode, r.stdout.strip(), r.stderr.strip()


failures, runs, mismatches_seen = [], 0, 0
for p in range(count):
    result, body = program()
    src = HEADER + f"entry e(x: [n]i32, m: [r][c]i32, k: i32, k2: i32) -> {result} =\n    {body}\n"
    path = os.path.join(work, f"p{p}.dpp")
    with open(path, "w") as f:
        f.write(src)
    n, r_, c = rng.choice([0, 1, 3, 5, 9]), rng.choice([1, 2, 4]), rng.choice([0, 1, 3, 5, 9])
    x = np.array([rng.randrange(-50, 50) for _ in range(n)], dtype=np.int32)
    m = np.array([[rng.randrange(-50, 50) for _ in range(c)] for _ in range(r_)], dtype=np.int32).reshape(r_, c)
    np.save(os.path.join(work, "x.npy"), x)
    np.save(os.path.join(work, "m.npy"), m)
    for k in sorted({0, 1, rng.choice([-1, 2, 3, n, c])}):
        k2 = rng.choice([0, 1, 2, 3])
        args = [os.path.join(work, "x.npy"), os.path.join(work, "m.npy"), str(k), str(k2)]
        ref = run(path, args, "--target=interp")
        if ref[0] != 0 and "error[D005]" in ref[2]:
            break  # lengths the checker proves different (iota(t) against [n]): not a run-time case
        if ref[0] != 0 and "runtime error" not in ref[2]:
            failures.append(f"{path} k={k} k2={k2}: the interpreter failed: {ref[2]}")
            continue
        mismatch = ref[0] != 0
        mismatches_seen += mismatch
        targets = [("cpu", ["--target=cpu"], None), ("cpu --no-fuse", ["--target=cpu", "--no-fuse"], None)]
        if null_cuda and mismatch:
            targets.append(("cuda", ["--target=cuda"], {"DPP_LIBCUDA": null_cuda}))
        for name, options, extra in targets:
            got = run(path, args, *options, env_extra=extra)
            runs += 1
            if got != ref:
                failures.append(f"{path} k={k} k2={k2} on {name}: interpreter {ref}, {name} {got}\n{src}")

for f in failures[:10]:
    print("FAIL", f)
print(f"{count} programs, {runs} compiled runs ({mismatches_seen} cases of different lengths): "
      f"{runs - len(failures)} agree with the interpreter, {len(failures)} do not")
if mismatches_seen == 0 or mismatches_seen == runs:
    print("FAIL the generator made no case of one kind")
    sys.exit(1)
sys.exit(1 if failures else 0)
