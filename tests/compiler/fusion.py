"""Structure and result tests for each fusion rule, one program a rule in
tests/compiler/fusion/NAME.dpp with its expectations in comments at its top,
in the manner of Futhark's `-- structure` tests:

  // run: ENTRY ARG...           the entry and its arguments: a number, or the
                                 name of an array of DATA below
  // structure: kernels=N        the kernels fusion makes
  // temporaries: N at NAME=V... the arrays --emit=plan still puts in memory
                                 besides inputs and outputs, at those sizes
  // peak: BYTES                 the fused plan's peak at those sizes
  // strategy: TEXT              text --emit=fused-ir must print
  // explain: TEXT               a line --explain-fusion must give (repeatable;
                                 without one, no boundary may be reported)
  // tolerance: rtol=R atol=A    floats against the interpreter (else exact)
  // early: N                    elements evaluated by early-exit reductions
  // split: N                    segments reduced by the whole pool
  // in place: N                 loop states updated in place (instead of
  // shared: N                   the above): initial values in the result's buffer

For every structure case: the number of kernels fusion makes, the number of arrays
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

here = os.path.join(os.path.dirname(os.path.abspath(__file__)), "fusion")
# The cases' tolerances: sums over n floats in a tree order and a
# sequential order differ by about n * eps * sum|x|, so 1e-4 relative
# covers n up to 10^4 with margin (rtol=1e-4 atol=1e-4 in the files).


def sh(*cmd, ok=True):
    r = subprocess.run([dppc, *cmd], capture_output=True, text=True, timeout=300)
    if ok and r.returncode != 0:
        raise RuntimeError(f"dppc {' '.join(cmd)} failed: {r.stderr}")
    return r


def save(name, a):
    p = os.path.join(work, name)
    np.save(p, a)
    return p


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


def case(name, path, entry, args, kernels, temporaries=0, strategy=None, explain=(), tol=None,
         plan_sizes=(), early=None, split=None, peak=None):
    global passed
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
            got_peak = int(re.search(r"^fused: .* peak (\d+) bytes", plan, re.M).group(1))
            if peak is not None and got_peak != peak:
                raise AssertionError(f"fused peak {got_peak} bytes, expected {peak}\n{plan}")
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


# Loop state updated in place: only where the next value reads the state at
# its own index alone, before writing it; the initial value computed in the
# same buffer when nothing else reads it.  Results against the interpreter.
def in_place(name, path, entry, args, states, shared, tol):
    global passed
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
        agree(outs, tol)
        passed += 1
    except Exception as e:
        failures.append(f"{name}: {e}")


# The arrays the cases name, made in this order from one seed.
DATA = {}
for name, make in (
        ("x", lambda: rng.standard_normal(5000).astype(np.float32)),
        ("xi", lambda: rng.integers(-100, 100, 3001).astype(np.int32)),
        ("m", lambda: rng.standard_normal((37, 301)).astype(np.float32)),
        ("vol", lambda: rng.uniform(0, 2, (9, 6, 7)).astype(np.float32)),
        ("opaque", lambda: np.ones((5, 50), np.float32)),
        ("g", lambda: rng.uniform(0, 1, (5, 50)).astype(np.float32)),
        ("long", lambda: rng.standard_normal((2, 70001)).astype(np.float32)),
        ("ip_x", lambda: rng.random(64).astype(np.float32))):
    DATA[name] = save(name + ".npy", make())


def expectations(path):
    """The `// key: value` lines at the top of a case's file."""
    keys = {}
    for line in open(path):
        m = re.match(r"// ([a-z ]+): (.*)$", line.rstrip("\n"))
        if not m:
            break
        keys.setdefault(m.group(1), []).append(m.group(2))
    return keys


def numbers(text):
    return dict(part.split("=") for part in text.split())


cases = sorted(f for f in os.listdir(here) if f.endswith(".dpp"))
for file in cases:
    name, path = file[:-4], os.path.join(here, file)
    keys = expectations(path)
    run = keys["run"][0].split()
    entry, args = run[0], [DATA.get(a, a) for a in run[1:]]
    tol = {k: float(v) for k, v in numbers(keys["tolerance"][0]).items()} if "tolerance" in keys else None
    if "in place" in keys:
        in_place(name, path, entry, args, int(keys["in place"][0]), int(keys["shared"][0]), tol)
        continue
    temporaries, plan_sizes = 0, ()
    if "temporaries" in keys:
        count, sizes = keys["temporaries"][0].split(" at ")
        temporaries, plan_sizes = int(count), sizes.split()
    case(name, path, entry, args, int(numbers(keys["structure"][0])["kernels"]), temporaries=temporaries,
         strategy=keys.get("strategy", [None])[0], explain=keys.get("explain", []), tol=tol, plan_sizes=plan_sizes,
         early=int(keys["early"][0]) if "early" in keys else None,
         split=int(keys["split"][0]) if "split" in keys else None,
         peak=int(keys["peak"][0]) if "peak" in keys else None)
if len(cases) < 25:
    failures.append(f"only {len(cases)} cases found in {here}")

for f in failures:
    print("FAIL", f)
print(f"{passed} passed, {len(failures)} failed")
sys.exit(1 if failures else 0)
