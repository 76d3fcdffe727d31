"""Structure and result tests for each fusion rule.

For every case: the number of kernels fusion makes, the number of arrays
it still puts in memory besides inputs and outputs ("temporaries" of
--emit=plan), the strategy it prints, the --explain-fusion lines it must
give, and that --no-fuse makes one kernel per operation of --emit=ir.
Then the entry runs in the interpreter, on the CPU fused and on the CPU
with --no-fuse: integers must match exactly; floats within the tolerance
stated per case, justified by the operation (a tree-ordered sum against a
sequential one)."""
import os
import re
import subprocess
import sys
import tempfile

import numpy as np

dppc = sys.argv[1]
work = tempfile.mkdtemp()
rng = np.random.default_rng(7)
failures, passed = [], 0

PRELUDE = """
op add(a: f32, b: f32) -> f32 neutral 0.0 = a + b
op addi(a: i32, b: i32) -> i32 neutral 0 = a + b
op mx(a: f32, b: f32) -> f32 neutral -1.0 / 0.0 = max(a, b)
op mul(a: f32, b: f32) -> f32 neutral 1.0 absorbing 0.0 within 1e-7 = a * b
op over(front: (f32, f32), back: (f32, f32)) -> (f32, f32)
    neutral (0.0, 1.0) absorbing (_, 0.0) within 1e-6
    = (front.0 + front.1 * back.0, front.1 * back.1)
"""

# Sums over n floats: a tree order and a sequential order differ by about
# n * eps * sum|x|; 1e-4 relative covers n up to 10^4 with margin.
SUM_TOL = dict(rtol=1e-4, atol=1e-4)


def sh(*cmd, ok=True):
    r = subprocess.run([dppc, *cmd], capture_output=True, text=True, timeout=300)
    if ok and r.returncode != 0:
        raise RuntimeError(f"dppc {' '.join(cmd)} failed: {r.stderr}")
    return r


def save(name, a):
    p = os.path.join(work, name)
    np.save(p, a)
    return p


def write_program(name, program):
    path = os.path.join(work, name + ".dpp")
    with open(path, "w") as f:
        f.write(PRELUDE + program)
    return path


def run_targets(name, path, entry, args, outputs):
    """The entry's arrays and printed numbers on the interpreter, the CPU
    fused and the CPU with --no-fuse; and the fused CPU run's statistics."""
    outs, cpu_stats = {}, ""
    for label, extra in (("interp", ["--target=interp"]), ("cpu", ["--target=cpu"]),
                         ("cpu --no-fuse", ["--target=cpu", "--no-fuse"])):
        files = [os.path.join(work, f"{name}_{label.replace(' ', '_')}_{i}.npy") for i in range(outputs)]
        r = sh("run", path, "--entry", entry, *map(str, args), *extra, "--stats",
               *sum((["-o", f] for f in files), []))
        printed = [float(v) for line in r.stdout.splitlines() if not line.startswith("wrote ")
                   for v in re.findall(r"-?(?:\d+\.?\d*(?:e[-+]?\d+)?|inf|nan)", line)]
        outs[label] = [np.load(f) for f in files] + [np.array(printed)]
        if label == "cpu":
            cpu_stats = r.stderr
    return outs, cpu_stats


def agree(outs, tol):
    """The compiled runs against the interpreter: integers exactly, floats within tol."""
    ref = outs["interp"]
    for label in ("cpu", "cpu --no-fuse"):
        for a, b in zip(ref, outs[label]):
            if a.shape != b.shape:
                raise AssertionError(f"{label}: shape {b.shape}, interpreter {a.shape}")
            if a.dtype.kind in "iub":
                if not np.array_equal(a, b):
                    raise AssertionError(f"{label} differs from the interpreter (integers must match)")
            elif not np.allclose(a, b, **(tol or dict(rtol=0, atol=0)), equal_nan=True):
                err = np.max(np.abs(a.astype(np.float64) - b))
                raise AssertionError(f"{label} differs from the interpreter by {err:g} (tolerance {tol})")


def case(name, program, entry, args, kernels, temporaries=0, strategy=None, explain=(), tol=None,
         plan_sizes=(), early=None, split=None):
    global passed
    path = write_program(name, program)
    try:
        fused = sh("--emit=fused-ir", path, "--entry", entry).stdout
        got = len(re.findall(r"^kernel k", fused, re.M))
        if got != kernels:
            raise AssertionError(f"{got} kernels fused, expected {kernels}\n{fused}")
        if strategy and strategy not in fused:
            raise AssertionError(f"strategy '{strategy}' not in\n{fused}")
        ir = sh("--emit=ir", path, "--entry", entry).stdout
        ops = len([l for l in ir.splitlines() if re.match(r"  n\d+ = (map|reduce|scan|exscan)", l)])
        unfused = sh("--emit=fused-ir", "--no-fuse", path, "--entry", entry).stdout
        nu = len(re.findall(r"^kernel k", unfused, re.M))
        if nu != ops:
            raise AssertionError(f"--no-fuse made {nu} kernels for {ops} operations")
        if plan_sizes:
            plan = sh("--emit=plan", path, "--entry", entry, *sum((["--size", s] for s in plan_sizes), [])).stdout
            temps = len(re.findall(r"^n\d+ +temporary", plan, re.M))
            if temps != temporaries:
                raise AssertionError(f"{temps} temporaries in the plan, expected {temporaries}\n{plan}")
        why = sh("--explain-fusion", path, "--entry", entry).stdout
        for text in explain:
            if text not in why:
                raise AssertionError(f"--explain-fusion lacks '{text}':\n{why}")
        if not explain and "not fused" in why:
            raise AssertionError(f"unexpected boundaries:\n{why}")
        outs, stats = run_targets(name, path, entry, args, output_arrays(ir))
        launched = int(re.search(r"(\d+) kernel launches", stats).group(1))
        if launched == 0 and kernels > 0:
            raise AssertionError("the CPU run launched no kernel")
        if early is not None:
            ev = int(re.search(r"(\d+) elements evaluated", stats).group(1))
            if ev != early:
                raise AssertionError(f"{ev} elements evaluated by early-exit reductions, expected {early}")
        sp = int(re.search(r"(\d+) segments reduced by the whole pool", stats).group(1))
        if sp != (split or 0):
            raise AssertionError(f"{sp} segments reduced by the whole pool, expected {split or 0}")
        agree(outs, tol)
        passed += 1
    except Exception as e:  # report every case
        failures.append(f"{name}: {e}")


def output_arrays(ir):
    """How many arrays the entry returns: its output nodes with axes."""
    shapes = dict(re.findall(r"^  (n\d+) = \w+(?:\(\w+\))? \[([^]]*)\]", ir, re.M))
    outs = re.search(r"^outputs: (.*)$", ir, re.M).group(1).split()
    return sum(1 for o in outs if shapes.get(o, "").strip())


x = save("x.npy", rng.standard_normal(5000).astype(np.float32))
xi = save("xi.npy", rng.integers(-100, 100, 3001).astype(np.int32))
m = save("m.npy", rng.standard_normal((37, 301)).astype(np.float32))
vol = save("vol.npy", rng.uniform(0, 2, (9, 6, 7)).astype(np.float32))
opaque = save("opaque.npy", np.ones((5, 50), np.float32))
g = save("g.npy", rng.uniform(0, 1, (5, 50)).astype(np.float32))

case("vertical", "entry f(x: [n]f32) -> [n]f32 = map(|b| b * b - 1.0, map(|a| 2.0 * a + 1.0, x))",
     "f", [x], kernels=1, strategy="strategy elements", plan_sizes=["n=5000"])
case("horizontal", "entry f(x: [n]f32) -> (f32, f32) = (reduce(add, x), reduce(mx, x))",
     "f", [x], kernels=1, strategy="strategy reduce", tol=SUM_TOL)
case("horizontal_maps", "entry f(x: [n]f32) -> ([n]f32, [n]f32) = (map(|a| a + 1.0, x), map(|a| a * 3.0, x))",
     "f", [x], kernels=1)
case("map_into_reduce", "entry f(x: [n]f32) -> f32 = reduce(add, map(|a| a * a, x))",
     "f", [x], kernels=1, strategy="strategy reduce", tol=SUM_TOL, plan_sizes=["n=5000"])
case("map_into_scan", "entry f(x: [n]i32) -> [n]i32 = scan(addi, map(|a| 3 * a - 1, x))",
     "f", [xi], kernels=1, strategy="strategy scan", plan_sizes=["n=3001"])
case("scan_into_map", "entry f(x: [n]i32) -> [n]i32 = map(|s| s * 2 + 1, exscan(addi, x))",
     "f", [xi], kernels=1, strategy="strategy scan", plan_sizes=["n=3001"])
case("map_scan_map", "entry f(x: [n]f32) -> [n]f32 = map(|s| s * 0.5, scan(add, map(|a| a * a, x)))",
     "f", [x], kernels=1, strategy="strategy scan", tol=SUM_TOL, plan_sizes=["n=5000"])
case("reduce_of_scan", "entry f(x: [n]i32) -> i32 = reduce(addi, scan(addi, x))",
     "f", [xi], kernels=1, strategy="strategy scan")
case("nested_segments", """
entry f(m: [r][c]f32) -> [r]f32 =
    map(|row| {
        let sq = map(|v| v * v, row);
        let t = exscan(add, sq);
        reduce(add, map(|a, b| a * b, sq, t))
    }, m)""", "f", [m], kernels=1, strategy="strategy segments", tol=dict(rtol=1e-3, atol=1e-2),
     plan_sizes=["r=37", "c=301"])
# few long rows: each reduced by the whole pool (its own strategy), the
# same kernel as for many short rows
long_rows = save("long.npy", rng.standard_normal((2, 70001)).astype(np.float32))
case("segments_whole_pool", """
entry f(m: [r][c]f32) -> [r]f32 = map(|row| reduce(add, map(|v| v * v, row)), m)""", "f", [long_rows], kernels=1,
     strategy="the whole pool per segment when segments are few and long", split=2, tol=SUM_TOL)
case("loop_map_interchange", """
entry f(x: [n]f32, steps: i32) -> [n]f32 =
    loop (s = x) for i < steps do map(|v| v * 0.5 + f32(i), s)""", "f", [x, 7], kernels=1,
     tol=dict(rtol=1e-6, atol=1e-6))
case("aor_one_kernel", """
entry render(vol: [d][h][w]f32, steps: i32) -> [h][w]f32 {
    let dx = f32(d) / f32(steps);
    loop (light = replicate(h, replicate(w, 0.0))) for k < steps do {
        let z = (f32(steps - 1 - k) + 0.5) * dx - 0.5;
        map(|py| map(|px| {
            let density = sample(vol, f32x3(f32(px), f32(py), z));
            light[py][px] * exp(-density * dx) + density * dx
        }, iota(w)), iota(h))
    }
}""", "render", [vol, 13], kernels=1, tol=dict(rtol=1e-5, atol=1e-6))
case("sr_one_kernel", """
entry render(vol: [d][h][w]f32, s: i32) -> [h][w]f32 {
    let dx = f32(d) / f32(s);
    map(|py, px| {
        let kappa = map(|k| sample(vol, f32x3(f32(px), f32(py), (f32(k) + 0.5) * dx - 0.5)), iota(s));
        let trans = exscan(mul, map(|kp| exp(-kp * dx), kappa));
        reduce(add, map(|kp, t| kp * dx * t, kappa, trans))
    }, iota(h, w))
}""", "render", [vol, 40], kernels=1, strategy="strategy segments", tol=dict(rtol=1e-5, atol=1e-6))
case("ordered_early_exit", """
entry f(alpha: [r][s]f32, g: [r][s]f32) -> [r]f32 =
    map(|a, e| reduce(over, map(|ai, gi| (gi * ai, 1.0 - ai), a, e)).0, alpha, g)""",
     "f", [opaque, g], kernels=1, strategy="stops early", tol=dict(rtol=1e-6, atol=1e-7), early=5)
case("two_consumers", """
entry f(x: [n]f32) -> (f32, [n]f32) {
    let y = map(|a| a * a + 1.0, x);
    (reduce(add, y), map(|b| b - 1.0, y))
}""", "f", [x], kernels=1, tol=SUM_TOL)
case("let_and_calls", """
fn sumsq(v: [k]f32) -> f32 = reduce(add, map(|a| a * a, v))
fn scale(v: f32, by: f32) -> f32 = v * by
entry f(m: [r][c]f32) -> [r]f32 = map(|row| { let s = sumsq(row); scale(s, 0.5) }, m)""",
     "f", [m], kernels=1, strategy="strategy segments", tol=SUM_TOL)
case("captured_gather", """
entry f(x: [n]f32) -> [n]f32 = map(|i| x[(i + 1) % n] * 2.0 + x[i], iota(n))""", "f", [x], kernels=1)
case("index_space_2d", """
entry f(m: [r][c]f32) -> [r][c]f32 = map(|i, j| m[i][j] * f32(i) + f32(j), iota(r, c))""", "f", [m], kernels=1)
case("index_space_3d", """
entry f(n: i32) -> [n][n][n]i32 = map(|z, y, x| z * 100 + y * 10 + x, iota(n, n, n))""", "f", [5], kernels=1)
case("no_fuse_neighbours_of_scan", """
entry f(x: [n]i32) -> [n]i32 {
    let s = scan(addi, x);
    map(|i| s[i] - s[max(i - 1, 0)], iota(n))
}""", "f", [xi], kernels=2, temporaries=1, plan_sizes=["n=3001"],
     explain=["reads scan n", "gathers elements of 's' at other indices than its own"])
case("no_fuse_loop_reads_neighbours", """
entry f(u0: [n]f32, steps: i32) -> [n]f32 =
    loop (u = u0) for t < steps do
        map(|i| 0.5 * (u[max(i - 1, 0)] + u[min(i + 1, n - 1)]), iota(n))""", "f", [x, 5], kernels=1,
     explain=["loop 0 stays on the host", "reads elements of the state other than the one it computes"],
     tol=dict(rtol=1e-6, atol=1e-6))
case("no_fuse_reduce_barrier", """
entry f(x: [n]f32) -> [n]f32 {
    let s = reduce(add, x);
    map(|v| v / s, x)
}""", "f", [x], kernels=2, explain=["needs the complete result of the reduction"], tol=SUM_TOL)


# Loop state updated in place: only where the next value reads the state at
# its own index alone, before writing it; the initial value computed in the
# same buffer when nothing else reads it.  Results against the interpreter.
def in_place(name, program, entry, args, states, shared):
    global passed
    path = write_program(name, program)
    try:
        fused = sh("--emit=fused-ir", path, "--entry", entry).stdout
        got = fused.count(", in place")
        if got != states:
            raise AssertionError(f"{got} states in place, expected {states}\n{fused}")
        plan = sh("--emit=plan", path, "--entry", entry, "--size", "n=64", "--size", "k=5").stdout
        zero = len(re.findall(r"^n\d+ +temporary .* 0$", plan, re.M))
        if zero != shared:
            raise AssertionError(f"{zero} initial values in the result's buffer, expected {shared}\n{plan}")
        outs, _ = run_targets(name, path, entry, args, 2)
        agree(outs, dict(rtol=1e-6, atol=1e-6))
        passed += 1
    except Exception as e:
        failures.append(f"{name}: {e}")


xs = rng.random(64).astype(np.float32)
in_place("in_place_own_index", """
entry f(x: [n]f32, k: i32) -> ([n]f32, [n]f32) {
    let start = map(|v| v + 1.0, x);
    loop ((a, b) = (x, start)) for t < k do (map(|u, v| u + v, a, b), map(|u, v| u * 2.0 + v, a, b))
}""", "f", [save("ip_x.npy", xs), 5], states=1, shared=1)
in_place("in_place_not_neighbours", """
entry f(x: [n]f32, k: i32) -> ([n]f32, [n]f32) =
    loop ((a, b) = (x, x)) for t < k do (map(|i| a[min(i + 1, n - 1)] + b[i], iota(n)), map(|i| b[max(i - 1, 0)], iota(n)))""",
         "f", [save("ip_x2.npy", xs), 5], states=0, shared=0)
in_place("in_place_init_read_after", """
entry f(x: [n]f32, k: i32) -> ([n]f32, [n]f32) {
    let start = map(|v| v + 1.0, x);
    let r = loop ((a, b) = (x, start)) for t < k do (map(|u, v| u + v, a, b), map(|u, v| u * 2.0 + v, a, b));
    (r.0, map(|p, q| p + q, r.1, start))
}""", "f", [save("ip_x3.npy", xs), 5], states=1, shared=0)

for f in failures:
    print("FAIL", f)
print(f"{passed} passed, {len(failures)} failed")
sys.exit(1 if failures else 0)
