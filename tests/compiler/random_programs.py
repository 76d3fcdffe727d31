"""Differential testing with random well-typed pipelines.

Each program is a chain of lets over inputs x, y: [n]T and m: [r][c]T
(T is i32 or f32): maps of one or two arrays with lambdas that capture
scalars, maps over iota(n) that gather from earlier arrays at other
indices, scans and exclusive scans, reduces with user operators (one of
them over tuples, one ordered and non-commutative with an absorbing
element), segmented reduces and scans over the rows of m, loops whose
body is elementwise (fused by loop-map interchange) or reads neighbours
(kept on the host), scalar loops inside lambdas, and replicate.  Sizes
include 0, 1 and each CPU strategy's chunk threshold plus and minus one.

Every program runs in the reference interpreter, on the CPU fused, and
(one in four) on the CPU with --no-fuse.  Integer results must match
exactly.  Float results must match within 1e-3 of the largest magnitude
in the result: float32 sums of up to 10^5 terms in a different order
differ by far less (n * 2^-24 relative at worst), and a wrong fusion
rule is off by O(1).  A mismatch is shrunk (lets dropped or replaced by
their operands, sizes reduced) to a minimal failing program, printed.

With --f64 both sides run in float64: the interpreter's float64 mode
against the program compiled with every f32 made f64 (dppc run --f64 on the
CPU, fused and, one in four, --no-fuse); floats must then agree within
1e-9 of the largest magnitude (double sums in another order differ by
about n 2^-53; an operation left in float32 is off by 1e-7 or more), or
1e-3 where a reduce stops early at its absorbing element.

With --ptx the programs are not run: each one's CUDA kernels, fused and
--no-fuse, must compile through NVRTC (dppc --emit=ptx), which CI checks
without a GPU.

usage: random_programs.py DPPC COUNT SEED [--expect-mismatch | --ptx | --f64]
DPP_TEST_TARGET=cuda compares the CUDA target with the interpreter instead
of the CPU (the GPU check script does this).
"""
import collections
import concurrent.futures
import os
import random
import re
import subprocess
import sys
import tempfile
import zlib

import numpy as np

dppc, count, seed = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
expect_mismatch = "--expect-mismatch" in sys.argv
ptx_only = "--ptx" in sys.argv
float64 = "--f64" in sys.argv
on_cuda = ptx_only or os.environ.get("DPP_TEST_TARGET") == "cuda"
work = tempfile.mkdtemp()

OPS = """
op add(a: f32, b: f32) -> f32 neutral 0.0 = a + b
op mx(a: f32, b: f32) -> f32 neutral -1.0 / 0.0 = max(a, b)
op addi(a: i32, b: i32) -> i32 neutral 0 = a + b
op maxi(a: i32, b: i32) -> i32 neutral -2147483647 - 1 = max(a, b)
op xori(a: i32, b: i32) -> i32 neutral 0 = a ^ b
op sumcount(a: (f32, i32), b: (f32, i32)) -> (f32, i32) neutral (0.0, 0) = (a.0 + b.0, a.1 + b.1)
op over(f: (f32, f32), b: (f32, f32)) -> (f32, f32)
    neutral (0.0, 1.0) absorbing (_, 0.0) within 1e-6
    = (f.0 + f.1 * b.0, f.1 * b.1)
"""

# n: around the element grain (4096), the reduce/scan chunk (8192), small
# and empty; rows x cols: few long rows (one task per row at 65536) and
# many short ones
N_SIZES = [0, 1, 2, 5, 4095, 4096, 4097, 8191, 8192, 8193]
RC_SIZES = [(0, 3), (1, 1), (3, 0), (4, 7), (37, 11), (2, 65535), (1, 65536), (2, 65537), (600, 3)]


class Let:
    def __init__(self, kind, shape, text, deps, construct):
        self.kind, self.shape, self.text, self.deps, self.construct = kind, shape, text, deps, construct


class Program:
    """Lets in order; each a (name, Let).  The result is the last array let
    and a scalar."""

    def __init__(self, ty, lets, result, scalar, n, rc):
        self.ty, self.lets, self.result, self.scalar, self.n, self.rc = ty, lets, result, scalar, n, rc

    def text(self):
        T = self.ty
        lines = [OPS, f"entry main(x: [n]{T}, y: [n]{T}, m: [r][c]{T}, s: {T}) -> ([{ 'n' if self.result_shape() == 'n' else 'r' }]{T}, {T}) {{"]
        if self.result_shape() == "rc":
            lines[-1] = f"entry main(x: [n]{T}, y: [n]{T}, m: [r][c]{T}, s: {T}) -> ([r][c]{T}, {T}) {{"
        for name, let in self.lets:
            lines.append(f"    let {name} = {let.text};")
        lines.append(f"    ({self.result}, {self.scalar})")
        lines.append("}")
        return "\n".join(lines) + "\n"

    def result_shape(self):
        return self.shape_of(self.result)

    def shape_of(self, name):
        if name in ("x", "y"):
            return "n"
        if name == "m":
            return "rc"
        return dict(self.lets)[name].shape

    def constructs(self):
        return [let.construct for _, let in self.lets]


class Gen:
    def __init__(self, rng, ty):
        self.rng, self.ty, self.lets, self.k = rng, ty, [], 0

    def fresh(self):
        self.k += 1
        return f"v{self.k}"

    def arrays(self, shape):
        base = {"n": ["x", "y"], "rc": ["m"], "r": []}[shape]
        return base + [name for name, let in self.lets if let.kind == "array" and let.shape == shape]

    def scalars(self):
        return ["s"] + [name for name, let in self.lets if let.kind == "scalar"]

    def lit(self):
        if self.ty == "i32":
            return str(self.rng.randint(-9, 9))
        return f"{self.rng.uniform(-2, 2):.3f}"

    def elem(self, names, depth=0):
        """A scalar expression over element names and captured scalars."""
        r = self.rng
        leaves = names + ([r.choice(self.scalars())] if r.random() < 0.5 else [])
        if depth > 2 or r.random() < 0.3:
            return r.choice(leaves) if r.random() < 0.8 else self.lit()
        a, b = self.elem(names, depth + 1), self.elem(names, depth + 1)
        if self.ty == "i32":
            op = r.choice(["+", "-", "*", "^", "&", "min", "max", "/", "%"])
        else:
            op = r.choice(["+", "-", "*", "min", "max", "mix", "sqrtabs"])
        if op in ("min", "max"):
            return f"{op}({a}, {b})"
        if op == "mix":
            return f"0.5 * ({a} + {b})"
        if op == "sqrtabs":
            return f"sqrt(abs({a}) + 1.0)"
        if op in ("/", "%"):
            return f"({a} {op} ({b} % 7))"
        if op == "*" and self.ty == "f32":
            return f"clamp({a} * {b}, -4.0, 4.0)"
        return f"({a} {op} {b})"

    def add(self, kind, shape, text, deps, construct):
        # everything the text names: arrays and the scalars lambdas capture
        known = {"x", "y", "m"} | {n for n, _ in self.lets}
        deps = sorted(set(re.findall(r"\b(?:v\d+|x|y|m)\b", text)) & known)
        name = self.fresh()
        self.lets.append((name, Let(kind, shape, text, deps, construct)))
        return name

    def red_op(self):
        if self.ty == "i32":
            return self.rng.choice(["addi", "maxi", "xori"])
        return self.rng.choice(["add", "mx"])

    def step(self):
        r, T = self.rng, self.ty
        choice = r.choice(["map1", "map2", "gather", "scan", "exscan", "reduce", "tuple_reduce", "rows_reduce",
                           "rows_scan", "rows_map", "loop_elementwise", "loop_stencil", "scalar_loop", "scalar_loop_long", "replicate",
                           "ordered", "reduce_of_scan", "normalize", "hist", "scatter", "filter", "sort", "sort_by_key", "rows_sort",
                           "computed_size"])
        if choice == "rows_sort" and on_cuda:
            choice = "sort"  # the CUDA target does not compile a segmented sort yet
        if choice == "ordered" and T != "f32":
            choice = "reduce"
        if choice == "tuple_reduce" and T != "f32":
            choice = "reduce"
        xs = self.arrays("n")
        a = r.choice(xs)
        if choice == "map1":
            return self.add("array", "n", f"map(|e| {self.elem(['e'])}, {a})", [a], "map")
        if choice == "map2":
            b = r.choice(xs)
            return self.add("array", "n", f"map(|e, f| {self.elem(['e', 'f'])}, {a}, {b})", [a, b], "map2")
        if choice == "gather":
            k = r.randint(1, 3)
            body = self.elem([f"{a}[(i + {k}) % n]", f"{a}[i]"])
            return self.add("array", "n", f"map(|i| {body}, iota(n))", [a], "gather")
        if choice in ("scan", "exscan"):
            return self.add("array", "n", f"{choice}({self.red_op()}, {a})", [a], choice)
        if choice in ("hist", "scatter"):
            # indices from the data, some outside 0 .. n-1 (dropped), many repeated
            ix = "(abs(e) % (n + 2)) - 1" if T == "i32" else "(i32(abs(e) * 7.0) % (n + 2)) - 1"
            idx = f"map(|e| {ix}, {r.choice(xs)})"
            vals = f"map(|e| {self.elem(['e'])}, {r.choice(xs)})"
            if choice == "hist":
                return self.add("array", "n", f"reduce_by_index({a}, {self.red_op()}, {idx}, {vals})", [a],
                                "reduce_by_index")
            return self.add("array", "n", f"scatter({a}, {idx}, {vals})", [a], "scatter")
        if choice == "sort":
            return self.add("array", "n", f"sort(map(|e| {self.elem(['e'])}, {a}))", [a], "sort")
        if choice == "computed_size":
            # an extent the program computes: the reduce of a map over iota(m), m a reduce of the data
            digit = "abs(e)" if T == "i32" else "i32(abs(e) * 3.0)"
            m = f"reduce(addi, map(|e| {digit} % 5, {a}))"
            val = "j" if T == "i32" else "f32(j) * 0.25"
            return self.add("scalar", None, f"reduce({self.red_op()}, map(|j| {val}, iota({m})))", [a],
                            "computed_size")
        if choice == "sort_by_key":
            b = r.choice(xs)
            return self.add("array", "n", f"sort_by_key(map(|e| {self.elem(['e'])}, {a}), {b}).{r.randint(0, 1)}",
                            [a, b], "sort_by_key")
        if choice == "filter":
            # a size the program computes: the kept elements' reduce, or their number
            kept = f"filter(|e| {self.elem(['e'])} > {self.lit()}, {a})"
            if r.random() < 0.3:
                return self.add("scalar", None, f"{'f32' if T == 'f32' else 'i32'}(len({kept}))", [a], "filter")
            return self.add("scalar", None, f"reduce({self.red_op()}, {kept})", [a], "filter")
        if choice == "reduce":
            return self.add("scalar", None, f"reduce({self.red_op()}, map(|e| {self.elem(['e'])}, {a}))", [a],
                            "reduce")
        if choice == "normalize":
            total = self.add("scalar", None, f"reduce({self.red_op()}, {a})", [a], "reduce")
            return self.add("array", "n", f"map(|e| {self.elem(['e', total])}, {a})", [a, total], "normalize")
        if choice == "reduce_of_scan":
            op = self.red_op()
            return self.add("scalar", None, f"reduce({op}, scan({op}, {a}))", [a], "reduce_of_scan")
        if choice == "tuple_reduce":
            return self.add("scalar", None, f"reduce(sumcount, map(|e| (e, 1), {a})).0", [a], "tuple_reduce")
        if choice == "ordered":
            mm = r.choice(self.arrays("rc"))
            return self.add("array", "r", f"map(|row| reduce(over, map(|e| (0.1 * e, clamp(1.0 - abs(e), 0.0, 1.0)), "
                                          f"row)).0, {mm})", [mm], "ordered_absorbing")
        ms = self.arrays("rc")
        mm = r.choice(ms)
        if choice == "rows_reduce":
            return self.add("array", "r", f"map(|row| reduce({self.red_op()}, map(|e| {self.elem(['e'])}, row)), {mm})",
                            [mm], "segmented_reduce")
        if choice == "rows_sort":
            return self.add("array", "rc", f"map(|row| sort(map(|e| {self.elem(['e'])}, row)), {mm})", [mm],
                            "segmented_sort")
        if choice == "rows_scan":
            return self.add("array", "rc", f"map(|row| scan({self.red_op()}, row), {mm})", [mm], "segmented_scan")
        if choice == "rows_map":
            return self.add("array", "rc", f"map(|row| map(|e| {self.elem(['e'])}, row), {mm})", [mm], "nested_map")
        if choice == "loop_elementwise":
            return self.add("array", "n", f"loop (st = {a}) for t < 3 do map(|e| {self.elem(['e'])}, st)", [a],
                            "loop_interchange")
        if choice == "loop_stencil":
            return self.add("array", "n", f"loop (st = {a}) for t < 2 do map(|i| {self.elem(['st[(i + 1) % n]', 'st[i]'])}, "
                                          f"iota(n))", [a], "loop_host")
        if choice == "scalar_loop":
            body = self.elem(["acc", "e"])
            return self.add("array", "n", f"map(|e| loop (acc = e) for j < 3 do {body}, {a})", [a], "scalar_loop")
        if choice == "scalar_loop_long":
            # a count from the sizes (the C dialect's packets take its steps)
            # and an if in its body (whose then side the packets skip where
            # it is costly and no lane takes it)
            body, other = self.elem(["acc", "e"]), self.elem(["acc", "e"])
            if T == "f32":
                cond, then = "f32(j) * 0.15 < abs(e) * 3.0", f"0.5 * acc + exp(-abs({body}))"
            else:
                cond, then = "(j ^ e) % 3 == 0", body
            return self.add("array", "n", f"map(|e| loop (acc = e) for j < n % 23 + 9 do if {cond} then {then} "
                                          f"else {other}, {a})", [a], "scalar_loop_long")
        return self.add("array", "n", f"replicate(n, {self.elem([r.choice(self.scalars())])})", [], "replicate")


def generate(i):
    r = random.Random(seed * 100003 + i)
    ty = r.choice(["i32", "f32"])
    g = Gen(r, ty)
    for _ in range(r.randint(1, 6)):
        g.step()
    arrays = [name for name, let in g.lets if let.kind == "array"] or ["x"]
    scalars = [name for name, let in g.lets if let.kind == "scalar"] or ["s"]
    result = arrays[-1] if r.random() < 0.8 else r.choice(arrays)
    scalar = scalars[-1]
    return Program(ty, g.lets, result, scalar, r.choice(N_SIZES), r.choice(RC_SIZES))


def inputs(p, tag):
    # a stable seed: Python's hash() of a string changes from process to process
    r = np.random.default_rng(zlib.crc32(f"{seed}/{tag}".encode()))
    rows, cols = p.rc
    if p.ty == "i32":
        x, y = (r.integers(-50, 50, p.n).astype(np.int32) for _ in range(2))
        m = r.integers(-50, 50, (rows, cols)).astype(np.int32)
        s = "3"
    else:
        x, y = (r.uniform(-1, 1, p.n).astype(np.float32) for _ in range(2))
        m = r.uniform(-1, 1, (rows, cols)).astype(np.float32)
        s = "0.75"
    paths = []
    for name, a in (("x", x), ("y", y), ("m", m)):
        path = os.path.join(work, f"{tag}_{name}.npy")
        np.save(path, a)
        paths.append(path)
    return paths + [s]


def run(p, tag, target):
    src = os.path.join(work, f"{tag}.dpp")
    with open(src, "w") as f:
        f.write(p.text())
    out = os.path.join(work, f"{tag}_{target.replace(' ', '_').replace('-', '')}.npy")
    # the generator's operators are fixed and known to pass their checks
    # (check_ops.py tests the checker): not sampled again for every program
    cmd = [dppc, "run", src, "--entry", "main", *inputs(p, tag), "-o", out, "--op-checks=off", *target.split()]
    env = dict(os.environ)
    if "wrong" in target:
        cmd.remove("wrong")
        env["DPP_WRONG_FUSION_FOR_TESTS"] = "1"
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env)
    for _ in range(3):  # a machine too loaded to start clang is not a wrong result: run it again
        if "cannot start the C compiler" not in r.stderr:
            break
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env)
    if r.returncode != 0:
        return ("error", r.stderr.strip())
    lines = [l for l in r.stdout.splitlines() if not l.startswith("wrote ")]
    return (np.load(out), float(lines[-1]) if lines else None)


def same(p, a, b, tol=1e-3):
    if isinstance(a[0], str) or isinstance(b[0], str):
        return isinstance(a[0], str) and isinstance(b[0], str) and a[1] == b[1]
    (x, s), (y, t) = a, b
    if x.shape != y.shape:
        return False
    if p.ty == "i32":
        return np.array_equal(x, y) and s == t
    finite = np.abs(x[np.isfinite(x)])  # infinities must match exactly, not widen the tolerance
    scale = max(1.0, float(np.max(finite)) if finite.size else 1.0)
    ok = np.allclose(x, y, rtol=0, atol=tol * scale, equal_nan=True)
    if s is not None and t is not None and np.isnan(s) and np.isnan(t):
        return ok  # NaN from both (an infinite neutral element meets its negation)
    sc = max(1.0, abs(s)) if s is not None and np.isfinite(s) else 1.0
    return ok and (s == t or (s is not None and t is not None and abs(s - t) <= tol * sc))


def agree(p, tag, ref, got):
    """The same within tolerance; for floats, or closer to the float64
    oracle than twice the interpreter's own float32 error: a sum that
    cancels (values of +-1 adding to 1e-3) is ill-conditioned in any order,
    and a compiled target that reassociates it is not wrong for differing
    from the interpreter's left fold there, while a wrong fusion rule is off
    by O(1) from both."""
    if same(p, ref, got):
        return True
    if p.ty != "f32" or isinstance(got[0], str) or isinstance(ref[0], str) or got[0].shape != ref[0].shape:
        return False
    exact = run(p, tag, "--target=interp --f64")
    if isinstance(exact[0], str):
        return False
    def err(a):
        d = np.abs(a[0].astype(np.float64) - exact[0])
        e = float(np.max(d)) if d.size else 0.0
        if a[1] is not None and exact[1] is not None:
            e = max(e, abs(a[1] - exact[1]))
        return e
    scale = max(1.0, float(np.max(np.abs(exact[0]))) if exact[0].size else 1.0)
    return err(got) <= max(1e-3 * scale, 2 * err(ref))


def mismatch(p, tag, fused_target):
    ref = run(p, tag, "--target=interp")
    if isinstance(ref[0], str):
        return None  # the interpreter itself rejects it (not expected): reported by the caller
    for target in fused_target:
        got = run(p, tag, target)
        if not agree(p, tag, ref, got):
            return target, ref, got
    return None


def shrink(p, tag, target):
    """Greedy: drop lets, replace a let by one of its operands, shrink sizes."""
    changed = True
    while changed:
        changed = False
        candidates = []
        names = [n for n, _ in p.lets]
        used = {p.result, p.scalar}
        for name, let in reversed(p.lets):
            if name in used:
                used.update(let.deps)
        live = [(n, l) for n, l in p.lets if n in used]
        if len(live) < len(p.lets):
            candidates.append(Program(p.ty, live, p.result, p.scalar, p.n, p.rc))
        for i, (name, let) in enumerate(p.lets):
            for dep in let.deps:
                if let.kind != "array" or (dep not in ("x", "y", "m") and dict(p.lets)[dep].kind != "array"):
                    continue
                if p.shape_of(dep) != let.shape:
                    continue
                if True:
                    lets = [(n, l) for n, l in p.lets if n != name]
                    lets = [(n, Let(l.kind, l.shape, re.sub(rf"\b{name}\b", dep, l.text),
                                    [dep if d == name else d for d in l.deps], l.construct)) for n, l in lets]
                    result = dep if p.result == name else p.result
                    candidates.append(Program(p.ty, lets, result, p.scalar, p.n, p.rc))
        for n in sorted(set(N_SIZES)):
            if n < p.n:
                candidates.append(Program(p.ty, p.lets, p.result, p.scalar, n, p.rc))
        for rc in RC_SIZES:
            if rc[0] * rc[1] < p.rc[0] * p.rc[1]:
                candidates.append(Program(p.ty, p.lets, p.result, p.scalar, p.n, rc))
        for c in candidates:
            if c.scalar not in ["s"] + [n for n, l in c.lets if l.kind == "scalar"]:
                c.scalar = "s"
            if mismatch(c, tag + "_s", [target]):
                p, changed = c, True
                break
    return p


def compile_ptx(p, tag):
    src = os.path.join(work, f"{tag}.dpp")
    with open(src, "w") as f:
        f.write(p.text())
    for extra in ([], ["--no-fuse"]):
        r = subprocess.run([dppc, "--emit=ptx", src, "--entry", "main", *extra], capture_output=True, text=True,
                           timeout=600)
        if r.returncode != 0 or not re.search(r"\.entry main_L\d+_k0\(", r.stdout):
            return ("--emit=ptx " + " ".join(extra), ("error", r.stderr.strip()[-4000:]), None)
    return None


def one(i):
    p = generate(i)
    tag = f"p{i}"
    if ptx_only:
        return i, p, compile_ptx(p, tag)
    compiled = "--target=" + os.environ.get("DPP_TEST_TARGET", "cpu")
    targets = [compiled] + ([compiled + " --no-fuse"] if i % 4 == 0 else [])
    if expect_mismatch:
        targets = [compiled + " wrong"]
    if float64:
        targets = [t + " --f64" for t in targets]
    ref = run(p, tag, "--target=interp" + (" --f64" if float64 else ""))
    if isinstance(ref[0], str):
        return i, p, ("interpreter", ref, None)
    for target in targets:
        got = run(p, tag, target)
        # a reduce that stops at its absorbing element differs from the interpreter's full fold
        # by up to the element's tolerance (1e-4), in float64 as in float32
        tight = 1e-3 if "reduce(over" in p.text() else 1e-9
        if not (same(p, ref, got, tight) if float64 else agree(p, tag, ref, got)):
            return i, p, (target, ref, got)
    return i, p, None


counts = collections.Counter()
sizes = collections.Counter()
bad = []
with concurrent.futures.ThreadPoolExecutor(max_workers=os.cpu_count() or 2) as pool:
    for i, p, result in pool.map(one, range(count)):
        counts.update(p.constructs())
        counts[f"type {p.ty}"] += 1
        sizes[f"n={p.n}"] += 1
        sizes[f"r,c={p.rc[0]},{p.rc[1]}"] += 1
        if result:
            bad.append((i, p, result))
print(f"{count} programs (seed {seed}); constructs:")
for k, v in sorted(counts.items()):
    print(f"  {k:20s} {v}")
print("sizes:", ", ".join(f"{k}: {v}" for k, v in sorted(sizes.items())))
if expect_mismatch:
    if not bad:
        print("FAIL: the deliberately wrong fusion rule went unnoticed")
        sys.exit(1)
    i, p, (target, ref, got) = bad[0]
    small = shrink(p, f"p{i}", target)
    print(f"the wrong rule was caught in {len(bad)} of {count} programs; a minimal one:")
    print(small.text())
    sys.exit(0)
if ptx_only:
    for i, p, (what, err, _) in bad[:3]:
        print(f"NVRTC FAILED on program {i} ({what}):")
        print(p.text())
        print(err[1])
    print(f"{count - len(bad)} passed, {len(bad)} failed")
    sys.exit(1 if bad else 0)
for i, p, (target, ref, got) in bad[:3]:
    small = shrink(p, f"p{i}", target) if target != "interpreter" else p
    print(f"MISMATCH in program {i} on {target}; minimal program (n={small.n}, r,c={small.rc}):")
    print(small.text())
    print("interpreter:", ref[1] if isinstance(ref[0], str) else ref)
    print(f"{target}:", got[1] if got and isinstance(got[0], str) else got)
print(f"{len(bad)} mismatches")
sys.exit(1 if bad else 0)
