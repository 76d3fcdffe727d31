"""The CPU dialect's packets of SIMD lanes and loop guards (compiler/
emit_packet.c, compiler/emit_bounds.c), against elements one at a time and
the interpreter.

Packets compute each element with the operations a single element uses, in
the same order, so a map in packets (the default) and with --no-packets give
the same bits; a loop that a guard ends early ends only where its remaining
iterations change nothing, so both give the interpreter's result too (up to
exp, which the C dialect computes inline to within 1 ulp).  The programs
are what packets and guards must get right: lanes past the end of a range
(lengths around multiples of 8), a reduce that stops at its absorbing
element, guards whose tail does change something (an else branch that reads
the index, a step that is negative or NaN, signed zeros), reads that are
errors only where the element would have made them (an empty array read in
a branch not taken, and in one taken), integer division by 0 and -1,
lookups in tables of 0, 1 and 2 entries holding inf, NaN and -0, samples
outside the volume, a loop inside the element's reduce (which packets
decline), and a loop over scalar state as the element (which packets take
when every lane runs its steps, and leave to LLVM when it has few constant
steps).

Then "check the IR, not the hope": the renderers' sr and over kernels are
compiled as the JIT compiles them (clang, then opt with the JIT's pass
pipeline, read from runtime/jit.c) and LLVM's remarks must say that the loop
over each packet's lanes inside the sample loop was vectorised, 8 wide; and
that the element loops of plain maps that gather (a gather, a stencil, a
3-D Laplacian, a stencil along a 2-D array's rows, a chain of ifs) were
vectorised; that the lanes' loops of row packets (a packet inside one row
of a map over several axes: a column's reduce) were; that a sum's lanes
keep their accumulators in a vector register; and that a filter's loop over
a block of its map's elements is vectorised.

usage: packets.py DPPC SOURCE_DIR [CLANG OPT]
"""
import os
import re
import shutil
import subprocess
import sys
import tempfile

import numpy as np

dppc, source = sys.argv[1], sys.argv[2]
clang = sys.argv[3] if len(sys.argv) > 3 else shutil.which("clang-14") or shutil.which("clang")
opt = sys.argv[4] if len(sys.argv) > 4 else shutil.which("opt-14") or shutil.which("opt")
work = tempfile.mkdtemp()
env = dict(os.environ, DPP_CACHE_DIR=os.path.join(work, "cache"))
failures, checks = [], 0

OPS = """op add(a: f32, b: f32) -> f32 neutral 0.0 = a + b
op addi(a: i32, b: i32) -> i32 neutral 0 = a + b
op mul(a: f32, b: f32) -> f32 neutral 1.0 = a * b
op over(front: (f32, f32), back: (f32, f32)) -> (f32, f32) neutral (0.0, 1.0) absorbing (_, 0.0) within 1e-4
    = (front.0 + front.1 * back.0, front.1 * back.1)
"""

# (name, entry source, arguments: name -> array or scalar text)
CASES = [
    ("reduce per element", "entry e(x: [n]f32, k: i32) -> [n]f32 = map(|a| reduce(add, map(|j| a * f32(j) + 0.25, "
     "iota(k))), x)", {"k": "37"}),
    ("scan and reduce", "entry e(x: [n]f32, k: i32) -> [n]f32 = map(|a| { let s = exscan(mul, map(|j| 0.99 - a * "
     "f32(j) * 0.001, iota(k))); reduce(add, map(|t| t * a, s)) }, x)", {"k": "50"}),
    ("absorbing", "entry e(x: [n]f32, k: i32) -> [n]f32 = map(|a| reduce(over, map(|j| (a, 1.0 - a * 0.1), "
     "iota(k))).0, x)", {"k": "200"}),
    ("guarded", "entry e(x: [n]f32, k: i32, step: f32) -> [n]f32 = map(|a| reduce(add, map(|j| { "
     "let t = a + (f32(j) + 0.5) * step; if t < 3.0 then t * t else 0.0 }, iota(k))), x)",
     {"k": "300", "step": "0.05"}),
    ("guarded, negative step", "entry e(x: [n]f32, k: i32, step: f32) -> [n]f32 = map(|a| reduce(add, map(|j| { "
     "let t = a + (f32(j) + 0.5) * step; if t < 0.5 then t else 0.0 }, iota(k))), x)",
     {"k": "300", "step": "-0.05"}),
    ("guarded, NaN step", "entry e(x: [n]f32, k: i32, step: f32) -> [n]f32 = map(|a| reduce(add, map(|j| { "
     "let t = a + (f32(j) + 0.5) * step; if t < 3.0 then t else 1.0 }, iota(k))), x)",
     {"k": "40", "step": "nan"}),
    ("guarded, the else branch reads the index", "entry e(x: [n]f32, k: i32) -> [n]f32 = map(|a| reduce(add, "
     "map(|j| { let t = a + f32(j) * 0.1; if t < 2.0 then t else f32(j) * 0.001 }, iota(k))), x)", {"k": "120"}),
    ("guarded, the tail turns -0 into +0", "entry e(x: [n]f32, k: i32) -> [n]f32 = map(|a| reduce(add, "
     "map(|j| if f32(j) < a * 10.0 then -0.0 else 0.0, iota(k))), x)", {"k": "30"}),
    ("guarded, the tail adds NaN", "entry e(x: [n]f32, k: i32) -> [n]f32 = map(|a| reduce(add, "
     "map(|j| if f32(j) < 4.0 then a else 0.0 / 0.0, iota(k))), x)", {"k": "30"}),
    ("guarded and absorbing", "entry e(x: [n]f32, k: i32) -> [n]f32 = map(|a| { let r = reduce(over, map(|j| { "
     "let t = f32(j) * 0.25; if t < a * 20.0 then (a, 0.9) else (0.0, 1.0) }, iota(k))); r.0 + r.1 }, x)",
     {"k": "400"}),
    ("an empty array read where the element does not read it",
     "entry e(x: [n]f32, y: [m]f32, k: i32) -> [n]f32 = map(|a| reduce(add, map(|j| if m > 0 then y[j] else "
     "a, iota(k))), x)", {"y": np.zeros(0, np.float32), "k": "9"}),
    ("an empty array read where the element reads it",
     "entry e(x: [n]f32, y: [m]f32, k: i32) -> [n]f32 = map(|a| reduce(add, map(|j| if a > 0.5 then y[j] else "
     "a, iota(k))), x)", {"y": np.zeros(0, np.float32), "k": "9"}),
    # plain maps (no packets): a read records an empty array in a bit of
    # the kernel (no branch, so LLVM vectorises the loop), reported at the
    # first read that made it
    ("an empty array read in a plain map, among other reads",
     "entry e(x: [n]f32, y: [m]f32, z: [q]f32) -> [n]f32 = map(|a| z[i32(a * 3.0)] + y[i32(a)] + y[1] + "
     "z[2], x)", {"y": np.zeros(0, np.float32), "z": np.array([1.0, 2.0, 4.0], np.float32)}),
    ("an empty array read in a plain map where the element does not read it",
     "entry e(x: [n]f32, y: [m]f32, z: [q]f32) -> [n]f32 = map(|a| if a > 2.0 then y[i32(a)] else "
     "z[i32(a * 7.0) - 2], x)", {"y": np.zeros(0, np.float32), "z": np.array([1.0, 2.0, 4.0], np.float32)}),
    ("gathers and a stencil in a plain map", "entry e(x: [n]f32, z: [q]f32) -> [n]f32 = map(|i| "
     "x[max(i - 1, 0)] + 2.0 * x[i] - x[min(i + 1, n - 1)] + z[i32(x[i] * 9.0) - 3], iota(n))",
     {"z": np.array([1.0, 2.0, 4.0, -8.0], np.float32)}),
    # a nest of maps alone: no packets (LLVM vectorises the inner loop over
    # a row's neighbours); its reads at the loops' own indices unclamped
    ("cheap ifs and a read both branches use", "entry e(x: [n]i32, y: [m]f32) -> [n]f32 = map(|a| { "
     "let axis = a & 3; let dx = if axis == 0 then 0 else a & 1; let dy = if axis == 0 then a & 1 else if "
     "axis == 1 then 0 else a >> 1 & 1; let v = y[a % m]; let u = if a > 7 then v * 2.0 else v - 1.0; "
     "f32(dx + 2 * dy) + (if axis == 2 then u / f32(a) else -u) }, x)", {"y": np.array([1.5, -0.0, 3.0], np.float32)}),
    ("a nest of maps", "entry e(x: [n]f32, k: i32) -> [n][k]f32 = map(|a| map(|j| a * f32(j) + "
     "x[min(j, n - 1)] - x[max(n - 1 - j, 0)], iota(k)), x)", {"k": "13"}),
    ("integer division", "entry e(x: [n]i32, k: i32) -> [n]i32 = map(|a| reduce(addi, map(|j| a / (j - 2) + "
     "a % (j - 2) + (-2147483647 - 1) / (j - 1), iota(k))), x)", {"k": "6"}),
] + [
    # by an invariant: a divisor made once per kernel (prelude/common.h's
    # dpp_divisor_i32), in packets and in a plain map
    (f"integer division by {w}", "entry e(x: [n]i32, k: i32, w: i32) -> [n]i32 = map(|a| reduce(addi, map(|j| "
     "{ let b = a * 21474837 + j * 65599; b / w + b % w + b / (w * 3 + 1) + (-2147483647 - 1 + j) / w }, "
     "iota(k))), x)", {"k": "5", "w": str(w)})
    for w in (0, 1, -1, 7, -7, 641, 65536, 2147483647, -2147483648)
] + [
    ("integer division by a let of invariants", "entry e(x: [n]i32, k: i32, w: i32) -> [n]i32 = map(|a| { "
     "let m = w + 1; reduce(addi, map(|q| q / (m * m) + (q / m) % m + q % m + a / m, iota(k))) }, x)",
     {"k": "30", "w": "2"}),
    ("integer division by an invariant, no inner loop", "entry e(x: [n]i32, w: i32) -> [n]i32 = map(|a| "
     "(a * 21474837) / w - (a * 21474837) % (w + 2), x)", {"w": "-3"}),
    ("lookups", "entry e(x: [n]f32, t0: [a0]f32, t1: [a1]f32, t2: [a2]f32, k: i32) -> [n]f32 = map(|a| "
     "reduce(add, map(|j| { let s = a * f32(j) * 0.3 - 0.2; lookup(t0, s) + lookup(t1, s) + lookup(t2, s) }, "
     "iota(k))), x)", {"t0": np.zeros(0, np.float32), "t1": np.array([-0.0], np.float32),
                       "t2": np.array([np.inf, 2.0], np.float32), "k": "7"}),
    ("lookups of one NaN", "entry e(x: [n]f32, t1: [a1]f32, k: i32) -> [n]f32 = map(|a| reduce(add, map(|j| "
     "lookup(t1, a * f32(j)), iota(k))), x)", {"t1": np.array([np.nan], np.float32), "k": "3"}),
    ("samples in and outside the volume", "entry e(x: [n]f32, v: [d][d][d]f32, k: i32) -> [n]f32 = map(|a| "
     "reduce(add, map(|j| sample(v, f32x3(a * 9.0 - 2.0, f32(j) * 0.7 - 1.0, a)), iota(k))), x)",
     {"v": np.arange(125, dtype=np.float32).reshape(5, 5, 5) * 0.5, "k": "11"}),
    # integer voxels take every lane's corners at the same steps (the last
    # point of an axis blended with the one before): positions on the last
    # points, between them and the box's edge, past it, and axes of 1 point
    ("u8 samples on the last points", "entry e(x: [n]f32, v: [d][h][w]u8, k: i32) -> [n]f32 = map(|a| "
     "reduce(add, map(|j| sample(v, f32x3(a * 4.7 - 0.6 + f32(j) * 0.37, f32(j) * 0.31 - 0.4 + a, "
     "a * 3.3 - 0.4)), iota(k))), x)",
     {"v": np.random.default_rng(5).integers(0, 256, (3, 2, 4)).astype(np.uint8), "k": "11"}),
    ("u16 samples, an axis of one point", "entry e(x: [n]f32, v: [d][h][w]u16, k: i32) -> [n]f32 = map(|a| "
     "reduce(add, map(|j| sample(v, f32x3(a * 5.3 - 0.45, f32(j) * 0.29 - 0.5, f32(j % 3) * 0.61 - 0.3 + a)), "
     "iota(k))), x)",
     {"v": np.random.default_rng(6).integers(0, 65536, (2, 1, 5)).astype(np.uint16), "k": "9"}),
    ("u8 samples of one voxel", "entry e(x: [n]f32, v: [d][h][w]u8, k: i32) -> [n]f32 = map(|a| "
     "reduce(add, map(|j| sample(v, f32x3(a - 0.5, f32(j) * 0.25 - 0.75, 0.0)), iota(k))), x)",
     {"v": np.array([[[200]]], np.uint8), "k": "7"}),
    ("a loop inside the element", "entry e(x: [n]f32, k: i32) -> [n]f32 = map(|a| reduce(add, map(|j| "
     "loop (s = a) for i < 3 do s * 0.5 + f32(i), iota(k))), x)", {"k": "5"}),
    ("exp", "entry e(x: [n]f32, k: i32) -> [n]f32 = map(|a| reduce(add, map(|j| exp(a * f32(j) - 40.0), "
     "iota(k))), x)", {"k": "90"}),
    # a loop over scalar state as the element: its steps in packets when
    # every lane takes as many; what its body computes from neither its
    # state nor its index is computed once before it
    ("a loop as the element", "entry e(x: [n]f32, k: i32) -> [n]f32 = map(|a| loop (s = a) for i < k do "
     "{ let d = a * 2.0 + 1.0; let u = f32(i) / d; if s > 0.5 then s * (1.0 - s) * 3.7 + u else s + u * u }, x)",
     {"k": "37"}),
    ("a loop as the element, of no steps", "entry e(x: [n]f32, k: i32) -> [n]f32 = map(|a| loop (s = a) for "
     "i < k do { let d = 7 / (k - k); s + f32(d + i) }, x)", {"k": "0"}),
    ("a loop as the element, tuple state and integer division", "entry e(x: [n]i32, k: i32, w: i32) -> [n]i32 = "
     "map(|a| { let r = loop ((p, q) = (a, 1)) for i < k do { let c = a * 3 + 1; (p / w + q * c % 1000, "
     "q + p % (w + 1) + i) }; r.0 - r.1 }, x)", {"k": "23", "w": "-7"}),
    ("a loop as the element, a count per element", "entry e(x: [n]f32) -> [n]f32 = map(|a| loop (s = 0.0) for "
     "i < i32(a * 20.0) do s + a * f32(i), x)", {}),
    ("a loop as the element, of few constant steps", "entry e(x: [n]f32) -> [n]f32 = map(|a| loop (s = a + 1.0) "
     "for i < 20 do 0.5 * (s + (a + 1.0) / s), x)", {}),
    ("a loop as the element, reading and sampling", "entry e(x: [n]f32, v: [d][d][d]f32, t: [m]f32, k: i32) -> "
     "[n]f32 = map(|a| loop (s = a) for i < k do s * 0.9 + sample(v, f32x3(a * 4.0, f32(i) * 0.3, 1.5)) + "
     "t[i % m] + lookup(t, a - f32(i) * 0.1), x)",
     {"v": np.arange(125, dtype=np.float32).reshape(5, 5, 5) * 0.5, "t": np.array([1.0, -2.0, 0.5], np.float32),
      "k": "13"}),
    # a costly if in such a loop: the packet skips its then side in a step
    # where no lane takes it (some packets take it in some steps only)
    ("a loop as the element, a costly if", "entry e(x: [n]f32, v: [d][d][d]f32, k: i32) -> [n]f32 = map(|a| "
     "loop (s = a) for i < k do { let t = a * 30.0 - f32(i); if t > 0.0 && t < 3.0 then s * (1.0 - exp(-t)) + "
     "sample(v, f32x3(t, a * 4.0, 2.0)) else s * 0.99 - f32(i) * 0.001 }, x)",
     {"v": np.arange(125, dtype=np.float32).reshape(5, 5, 5) * 0.25, "k": "40"}),
    ("a loop as the element, a costly if with a tuple result", "entry e(x: [n]f32, t: [m]f32, k: i32) -> [n]f32 "
     "= map(|a| { let r = loop (s = (a, 0)) for i < k do { let q = if f32(i) * 0.1 > a then (lookup(t, a), 1) "
     "else (-0.0, 0); (s.0 * 0.5 + q.0, s.1 + q.1) }; r.0 + f32(r.1) }, x)",
     {"t": np.array([1.0, -2.0, 0.5], np.float32), "k": "15"}),
    # row packets: over two axes, a tile inside one row takes the row's
    # coordinates (its reads along the row contiguous; rows of n: 0, 1, 7,
    # 8, 9, 17, 64, 300 and 700 wide, the last two in several tiles with a
    # remainder), a packet across rows shorter than 8 the lanes' own
    ("row packets, columns of a volume", "entry e(x: [n]f32, v: [d][h][w]f32, k: i32) -> [3][n]f32 = "
     "map(|c, j| reduce(add, map(|q| v[min(c * 2 + q / 2, d - 1)][min(q % 2, h - 1)][min(j, w - 1)] * x[j], "
     "iota(k))), iota(3, n))",
     {"v": np.random.default_rng(7).random((5, 2, 40)).astype(np.float32), "k": "6"}),
    # a reduce of 600 steps: with rows of 5000 (15000 elements), the
    # runtime's tasks of 30 elements start and end inside rows, so tiles are
    # cut by the task as well as the row (and a row's last lanes repeat
    # only lanes of their own task)
    ("row packets, chunks inside rows", "entry e(x: [n]f32, t: [m]f32) -> [3][n]f32 = map(|c, j| "
     "reduce(add, map(|q| t[q] * x[j] + f32(c), iota(m))), iota(3, n))",
     {"t": np.random.default_rng(9).random(600).astype(np.float32)}),
    ("row packets, an empty array read", "entry e(x: [n]f32, t: [m]f32, k: i32) -> [2][n]f32 = map(|c, j| "
     "reduce(add, map(|q| t[q] * x[j] + f32(c), iota(k))), iota(2, n))", {"t": np.zeros(0, np.float32), "k": "3"}),
    # lets of the reduce's elements that its loop does not vary, defined
    # once before it (the packet carries them into the loop)
    ("row packets, lets the loop does not vary", "entry e(x: [n]f32, t: [m]f32) -> [2][n]f32 = map(|c, j| { "
     "let lo = f32(j) * 0.05 - f32(c) * 0.5; let hi = lo + 0.3; reduce(add, map(|i| { let s = f32(i) / f32(m); "
     "if s >= lo && s <= hi then t[i] * x[j] else 0.0 }, iota(m))) }, iota(2, n))",
     {"t": np.random.default_rng(8).random(50).astype(np.float32)}),
]


# what the C must hold for each case: packets, and a loop its guard ends
# (so that the cases keep exercising them as the compiler changes)
EXPECT = {"a loop inside the element": (False, False), "guarded": (True, True),
          "guarded, negative step": (True, True), "guarded, NaN step": (True, True),
          "guarded, the else branch reads the index": (True, False),
          "guarded, the tail turns -0 into +0": (True, True), "guarded, the tail adds NaN": (True, True),
          "guarded and absorbing": (True, True), "integer division by an invariant, no inner loop": (False, False),
          "a loop as the element": (True, False), "a loop as the element, of no steps": (True, False),
          "a loop as the element, tuple state and integer division": (True, False),
          "a loop as the element, a count per element": (False, False),
          "a loop as the element, of few constant steps": (False, False),
          "a loop as the element, reading and sampling": (True, False),
          "a loop as the element, a costly if": (True, False),
          "a loop as the element, a costly if with a tuple result": (True, False),
          "an empty array read in a plain map, among other reads": (False, False),
          "an empty array read in a plain map where the element does not read it": (False, False),
          "gathers and a stencil in a plain map": (False, False), "a nest of maps": (False, False),
          "cheap ifs and a read both branches use": (False, False)}


# the cases whose programs stop with an error (each other case must run)
ERRORS = {"an empty array read where the element reads it", "an empty array read in a plain map, among other reads",
          "row packets, an empty array read"}


def save(name, value):
    path = os.path.join(work, name + ".npy")
    np.save(path, value)
    return path


def run(path, args, *options):
    out = os.path.join(work, "out.npy")
    if os.path.exists(out):
        os.remove(out)
    r = subprocess.run([dppc, "run", path, "--entry", "e", "--op-checks=off", *options, *args, "-o", out],
                       capture_output=True, text=True, timeout=300, env=env)
    value = np.load(out) if r.returncode == 0 and os.path.exists(out) else None
    return r.returncode, value, r.stderr.strip()


def same_bits(a, b):
    return a is not None and b is not None and a.shape == b.shape and a.dtype == b.dtype and \
        a.tobytes() == b.tobytes()


rng = np.random.default_rng(2026)
for name, entry, extra in CASES:
    path = os.path.join(work, f"case{checks}.dpp")
    with open(path, "w") as f:
        f.write(OPS + entry + "\n")
    integer = "[n]i32" in entry
    c = subprocess.run([dppc, "--emit=c", path], capture_output=True, text=True, timeout=120).stdout
    held = ("e0 += pk_step" in c, "_tail" in c)
    if held != EXPECT.get(name, (True, held[1])):
        failures.append(f"{name}: packets, guard = {held} in the C, not {EXPECT.get(name, (True, held[1]))}")
    if "costly if" in name and "pk_any" not in c:
        failures.append(f"{name}: the packets do not skip the if's then side")
    if name.startswith("row packets") and "pk_row_x + pk" not in c:
        failures.append(f"{name}: no row packets in the C")
    if "does not vary" in name and not re.search(r"pk_v\d+_lo_0\[pk\]", c):
        failures.append(f"{name}: the let `lo` is not defined before the reduce's loop")
    if name.startswith("integer division by") and "dpp_divc_i32(" not in c:
        failures.append(f"{name}: the C divides where it runs, not by a divisor made once")
    # (rows past a tile's lanes, several tiles and a remainder a row)
    for n in (0, 1, 7, 8, 9, 17, 64) + ((300, 700) if name.startswith("row packets") else ()) + \
            ((5000,) if "chunks inside rows" in name else ()):
        x = rng.integers(-100, 100, n).astype(np.int32) if integer else rng.random(n).astype(np.float32)
        args = [save("x", x)]
        for key, value in extra.items():
            args.append(save(key, value) if isinstance(value, np.ndarray) else value)
        ref = run(path, args, "--target=interp")
        packets = run(path, args, "--target=cpu")
        single = run(path, args, "--target=cpu", "--no-packets")
        checks += 1
        where = f"{name} (n={n})"
        if packets[0] != single[0] or (packets[0] == 0 and not same_bits(packets[1], single[1])):
            failures.append(f"{where}: packets and single elements differ: {packets} / {single}")
            continue
        if ref[0] != packets[0]:
            failures.append(f"{where}: interpreter exit {ref[0]} ({ref[2][-300:]}), cpu {packets[0]} "
                            f"({packets[2][-300:]})")
            continue
        if ref[0] != 0 and name not in ERRORS:
            failures.append(f"{where}: the interpreter stops: {ref[2][-300:]}")
            continue
        if ref[0] != 0:
            # the same located error (the first line names the program's position)
            if ref[2].splitlines()[:1] != packets[2].splitlines()[:1]:
                failures.append(f"{where}: errors differ: {ref[2][-300:]} / {packets[2][-300:]}")
            continue
        a, b = ref[1], packets[1]
        if "absorbing" in name:
            # the interpreter folds every element; the compiled targets stop
            # once the transmittance is within the operator's 1e-4 of 0
            ok = np.allclose(a, b, rtol=2e-4, atol=0, equal_nan=True)
        elif integer or "exp" not in entry:
            numbers = ~np.isnan(a) if a.dtype.kind == "f" else np.ones(a.shape, bool)
            ok = same_bits(a, b) or (a.dtype == b.dtype and np.array_equal(a, b, equal_nan=True) and
                                     np.array_equal(np.signbit(a[numbers]), np.signbit(b[numbers])))
        else:
            ok = np.allclose(a, b, rtol=4e-7 * 90, atol=0, equal_nan=True)
        if not ok:
            failures.append(f"{where}: the interpreter's {a[:8]} and the cpu's {b[:8]}")

# maps over several axes, one element at a time, walk their index space a
# row at a time (an inner loop over the last axis): chunks that begin and
# end inside a row (4096 elements a chunk at least, which no row length here
# divides), rows of one element, and a last row cut short give the
# interpreter's bits
ROWS = [("cells", "entry e(v: [d][h][w]f32) -> [d][h][w]i32 = map(|k, i, j| "
         "(if v[k][i][j] > 0.5 then 1 else 0) | (if v[k][i][min(j + 1, w - 1)] > 0.5 then 2 else 0) | "
         "(if v[min(k + 1, d - 1)][i][j] > 0.5 then 4 else 0) | (k * h + i) * 8 + j * 65536, iota(d, h, w))",
         [(37, 41, 43), (3, 2500, 1), (1, 1, 9000), (2, 3, 5)]),
        ("matrix", "entry e(v: [d][h][w]f32) -> [h][w]f32 = map(|i| map(|j| v[0][i][j] * 2.0 + "
         "v[d - 1][i][max(j - 1, 0)], iota(w)), iota(h))", [(2, 97, 131), (1, 8191, 1), (1, 1, 1)]),
        # reads along the row: clamps the other way round, clamp(), an
        # index past the row that the default indexing clamps, a read of a
        # row-long array of its own, and one of an array of another extent
        # (never unchecked), where the row's interior is empty or not
        ("along the row", "entry e(v: [d][h][w]f32, r: [w]f32, q: [n]f32) -> [d][h][w]f32 = map(|k, i, j| "
         "v[k][i][min(w - 1, j + 1)] + 2.0 * v[k][i][clamp(j + 2, 0, w - 1)] - v[k][i][j - 3] + r[j + 1] * "
         "q[j + 1] + v[k][min(i + 1, h - 1)][max(0, j - 1) + 1] + f32(min(j + 5, w - 1) - max(j - 2, 0)), "
         "iota(d, h, w))", [(3, 5, 7), (2, 3, 300), (1, 2, 2), (1, 1, 1), (5, 70, 33), (1, 3, 4100)]),
        # one axis: the range's interior and its ends, in chunks of 4096
        ("along a line", "entry e(v: [d][h][w]f32) -> [w]f32 = map(|j| v[0][0][max(j - 1, 0)] + "
         "v[d - 1][h - 1][min(j + 2, w - 1)] * 3.0 - v[0][0][j - 5] + v[0][h - 1][clamp(j + 9, 0, w - 1)], iota(w))",
         [(1, 1, 1), (1, 1, 3), (2, 2, 5000), (1, 1, 9000), (1, 2, 12)])]
for name, entry, shapes in ROWS:
    path = os.path.join(work, name + ".dpp")
    with open(path, "w") as f:
        f.write(entry + "\n")
    for shape in shapes:
        checks += 1
        args = [save("v", rng.random(shape).astype(np.float32))]
        if "r: [w]f32" in entry:
            args += [save("r", rng.random(shape[2]).astype(np.float32)), save("q", rng.random(7).astype(np.float32))]
        ref = run(path, args, "--target=interp")
        cpu = run(path, args, "--target=cpu", "--threads", "2")
        if ref[0] != 0 or not same_bits(ref[1], cpu[1]):
            failures.append(f"{name} {shape}: the interpreter ({ref[0]}: {ref[2][-200:]}) and the cpu "
                            f"({cpu[0]}: {cpu[2][-200:]}) differ")

# the IR: the lane loops of the renderers' sample loops are vectorised
if clang and opt:
    jit = open(os.path.join(source, "runtime", "jit.c")).read()
    # the JIT's early passes run on bodies with packets alone (NAME_p; the
    # others are optnone meanwhile), then O3 on everything
    pipeline = re.search(r'opt_pipeline\[\] = "([^"]+)"', jit).group(1)
    pipeline_packets = re.search(r'early_pipeline\[\] = "([^"]+)"', jit).group(1) + "," + pipeline
    flags = re.search(r"clang_flags\[\] = \{(.*?)\};", jit, re.S).group(1)
    cflags = [f for f in re.findall(r'"([^"]+)"', flags)
              if f not in ("-x", "c", "-Xclang", "-disable-llvm-passes", "-emit-llvm", "-c", "-o", "-")]
    for entry in ("sr", "over"):
        checks += 1
        c = subprocess.run([dppc, "--emit=c", os.path.join(source, "renderers", "render.dpp"), "--entry", entry],
                           capture_output=True, text=True, timeout=120)
        cpath = os.path.join(work, entry + ".c")
        with open(cpath, "w") as f:
            f.write(c.stdout)
        ll = os.path.join(work, entry + ".ll")
        r = subprocess.run([clang, "-x", "c", *cflags, "-Xclang", "-disable-llvm-passes", "-gline-tables-only",
                            "-S", "-emit-llvm", cpath, "-o", ll], capture_output=True, text=True, timeout=300)
        if r.returncode != 0:
            failures.append(f"{entry}: clang: {r.stderr[-500:]}")
            continue
        if not re.search(r"static __attribute__\(\(noinline\)\) void \w+_run_p\(", c.stdout):
            failures.append(f"{entry}: its body with packets is not named NAME_p (the JIT's early passes)")
        r = subprocess.run([opt, f"-passes={pipeline_packets}", "-pass-remarks=loop-vectorize",
                            "-pass-remarks-missed=loop-vectorize", ll, "-o", os.devnull],
                           capture_output=True, text=True, timeout=300)
        lines = c.stdout.splitlines()
        # the lane loops inside the sample loop (a9's)
        inner = [i + 1 for i, text in enumerate(lines) if "for (int pk = 0; pk < DPP_PACKET; pk++)" in text and
                 i > 0 and lines[i - 1].strip().startswith("_Pragma") and text.startswith(" " * 12)]
        if not inner:
            failures.append(f"{entry}: no packet loop inside a sample loop in the C")
            continue
        for line in inner:
            said = [m for m in r.stderr.splitlines() if f"{entry}.c:{line - 1}:" in m or f"{entry}.c:{line}:" in m]
            if not any("vectorized loop (vectorization width: 8" in m for m in said):
                failures.append(f"{entry}: the lanes' loop at line {line} is not vectorised: {said}")
    # row tiles: every lanes' loop of the variant for a tile inside one row
    # is vectorised (a column's reduce, whose reads along the row are then
    # contiguous loads)
    checks += 1
    src, cpath, ll = (os.path.join(work, "columns" + e) for e in (".dpp", ".c", ".ll"))
    with open(src, "w") as f:
        f.write("op span(a: f32x2, b: f32x2) -> f32x2 neutral f32x2(1.0 / 0.0, -1.0 / 0.0) = "
                "f32x2(min(a.x, b.x), max(a.y, b.y))\n"
                "entry e(v: [d][h][w]u8, b: i32) -> [d][h][w]f32x2 = map(|c, y, x| reduce(span, map(|q| { "
                "let s = f32(v[min(c * b + q / b, d - 1)][min(y * b + q % b, h - 1)][x]); f32x2(s, s) }, "
                "iota(b * b))), iota(d, h, w))\n")
    c = subprocess.run([dppc, "--emit=c", src], capture_output=True, text=True, timeout=120).stdout
    with open(cpath, "w") as f:
        f.write(c)
    r = subprocess.run([clang, "-x", "c", *cflags, "-Xclang", "-disable-llvm-passes", "-gline-tables-only",
                        "-S", "-emit-llvm", cpath, "-o", ll], capture_output=True, text=True, timeout=300)
    r = subprocess.run([opt, f"-passes={pipeline_packets}", "-pass-remarks=loop-vectorize", ll, "-o", os.devnull],
                       capture_output=True, text=True, timeout=300)
    lines = c.splitlines()
    first = [i for i, text in enumerate(lines) if text.strip() == "pk_step = pk_count;"]
    last = [i for i, text in enumerate(lines) if first and i > first[0] and text == "        } else {"]
    lanes = [i + 1 for i, text in enumerate(lines) if first and last and first[0] < i < last[0] and
             "for (int pk = 0; pk < pk_count; pk++)" in text and lines[i - 1].strip().startswith("_Pragma")]
    said = [int(m.group(1)) for m in re.finditer(r"columns\.c:(\d+):\d+: vectorized loop \(vectorization width: 8",
                                                 r.stderr)]
    if not lanes or any(line not in said and line - 1 not in said for line in lanes):
        failures.append(f"row tiles: lanes' loops at lines {lanes}, vectorised at {said}")
    # a reduce over consecutive groups of lanes: its lanes' accumulators are
    # one vector in a register across the loop (a phi of <8 x float>), not
    # stored and loaded again at every group
    checks += 1
    src, cpath, ll = (os.path.join(work, "sum" + e) for e in (".dpp", ".c", ".ll"))
    with open(src, "w") as f:
        f.write("op add(a: f32, b: f32) -> f32 neutral 0.0 = a + b\nentry e(v: [n]f32) -> f32 = reduce(add, v)\n")
    c = subprocess.run([dppc, "--emit=c", src], capture_output=True, text=True, timeout=120).stdout
    with open(cpath, "w") as f:
        f.write(c)
    subprocess.run([clang, "-x", "c", *cflags, "-Xclang", "-disable-llvm-passes", "-S", "-emit-llvm", cpath, "-o", ll],
                   capture_output=True, text=True, timeout=300)
    r = subprocess.run([opt, f"-passes={pipeline}", "-S", ll, "-o", "-"], capture_output=True, text=True, timeout=300)
    if "phi <8 x float>" not in r.stdout:
        failures.append("sum: the lanes' accumulators are not a vector in a register across the loop")
    # a filter fed by a map that gathers: its run phase's loop over a block
    # (the map's values and keeps, apart from the writing) is vectorised
    checks += 1
    src, cpath, ll = (os.path.join(work, "blocks" + e) for e in (".dpp", ".c", ".ll"))
    with open(src, "w") as f:
        f.write("entry e(x: [n]i32, t: [m]f32) -> [_](i32, f32) = filter(|p| p.1 > 0.5, "
                "map(|v| (v, t[v % m] * 2.0), x))\n")
    c = subprocess.run([dppc, "--emit=c", src], capture_output=True, text=True, timeout=120).stdout
    with open(cpath, "w") as f:
        f.write(c)
    subprocess.run([clang, "-x", "c", *cflags, "-Xclang", "-disable-llvm-passes", "-gline-tables-only", "-S",
                    "-emit-llvm", cpath, "-o", ll], capture_output=True, text=True, timeout=300)
    r = subprocess.run([opt, f"-passes={pipeline}", "-pass-remarks=loop-vectorize", ll, "-o", os.devnull],
                       capture_output=True, text=True, timeout=300)
    lines = c.splitlines()
    block = [i + 1 for i, text in enumerate(lines) if "for (int64_t e = fb_begin; e < fb_end; e++)" in text]
    said = [int(m.group(1)) for m in re.finditer(r"blocks\.c:(\d+):\d+: vectorized loop", r.stderr)]
    if not block or block[0] not in said:
        failures.append(f"a filter's block: its loop at lines {block} is not vectorised (remarks at {said})")
    # plain maps that gather, one element at a time: their element loop is
    # vectorised (the buffers are restrict parameters of the kernel's body,
    # and an index records an empty array without a branch)
    PLAIN = [("gather", "entry e(x: [n]f32, idx: [m]i32) -> [m]f32 = map(|i| x[i], idx)"),
             ("stencil", "entry e(x: [n]f32) -> [n]f32 = map(|i| x[max(i - 1, 0)] + x[i] + x[min(i + 1, n - 1)], "
              "iota(n))"),
             ("laplace", "entry e(v: [d][h][w]f32) -> [d][h][w]f32 = map(|k| map(|i| map(|j| "
              "v[max(k - 1, 0)][i][j] + v[min(k + 1, d - 1)][i][j] + v[k][max(i - 1, 0)][j] + "
              "v[k][min(i + 1, h - 1)][j] + v[k][i][max(j - 1, 0)] + v[k][i][min(j + 1, w - 1)] - "
              "6.0 * v[k][i][j], iota(w)), iota(h)), iota(d))"),
             ("cells", "entry e(v: [d][h][w]u8, t: f64) -> [d][h][w]u8 = map(|k, i, j| "
              "u8((if f64(v[k][i][j]) >= t then 1 else 0) | (if f64(v[k][min(i + 1, h - 1)][j]) >= t then 2 else 0) "
              "| (if f64(v[min(k + 1, d - 1)][i][j]) >= t then 4 else 0)), iota(d, h, w))"),
             ("rows", "entry e(m: [h][w]f32) -> [h][w]f32 = map(|i| map(|j| m[i][max(j - 1, 0)] + m[i][j] + "
              "m[i][min(j + 1, w - 1)], iota(w)), iota(h))"),
             # a chain of ifs with cheap sides (selects, not a switch), and
             # a read both branches use (read once, before the if)
             ("ifs", "entry e(x: [n]i32, y: [m]f32) -> [n]f32 = map(|a| { let axis = a & 3; "
              "let dx = if axis == 0 then 0 else a & 1; let dy = if axis == 0 then a & 1 else if axis == 1 then 0 "
              "else a >> 1 & 1; let v = y[a % m]; f32(dx + 2 * dy) + (if a > 7 then v * 2.0 else v - 1.0) }, x)")]
    for name, entry in PLAIN:
        checks += 1
        cpath, ll = os.path.join(work, name + ".c"), os.path.join(work, name + ".ll")
        src = os.path.join(work, name + ".dpp")
        with open(src, "w") as f:
            f.write(entry + "\n")
        c = subprocess.run([dppc, "--emit=c", src], capture_output=True, text=True, timeout=120)
        with open(cpath, "w") as f:
            f.write(c.stdout)
        r = subprocess.run([clang, "-x", "c", *cflags, "-Xclang", "-disable-llvm-passes", "-gline-tables-only",
                            "-S", "-emit-llvm", cpath, "-o", ll], capture_output=True, text=True, timeout=300)
        if r.returncode != 0:
            failures.append(f"{name}: clang: {r.stderr[-500:]}")
            continue
        r = subprocess.run([opt, f"-passes={pipeline}", "-pass-remarks=loop-vectorize", ll, "-o", os.devnull],
                           capture_output=True, text=True, timeout=300)
        lines = c.stdout.splitlines()
        body = [i + 1 for i, text in enumerate(lines) if "_run_b(" in text and text.startswith("static")]
        end = [i + 1 for i, text in enumerate(lines) if body and i + 1 > body[0] and text == "}"]
        said = [int(m.group(1)) for m in re.finditer(rf"{name}\.c:(\d+):\d+: vectorized loop", r.stderr)]
        if not body or not end or not any(body[0] < line < end[0] for line in said):
            failures.append(f"{name}: its element loop is not vectorised (remarks at lines {said}, body at "
                            f"{body[:1]}-{end[:1]})")
        rows = [i + 1 for i, text in enumerate(lines) if "for (int64_t e = e_row; e < e_stop; e++)" in text]
        if name == "cells" and (not rows or not any(line in said for line in rows)):
            failures.append(f"{name}: its loop along a row (lines {rows}) is not vectorised (remarks at {said})")
else:
    print("packets: no clang or opt to read LLVM's remarks with; the IR check is skipped")

for f in failures:
    print("FAIL", f)
print(f"{checks} checks, {len(failures)} failures")
sys.exit(1 if failures else 0)
