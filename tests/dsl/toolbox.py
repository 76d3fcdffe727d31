"""scatter, reduce_by_index, filter, partition, sort and sort_by_key as the
interpreter defines them (dsl/README.md): duplicate scatter indices (the
highest position wins), indices outside the destination (dropped, or a
located error with --debug), reduce_by_index folding in position order,
empty and one-element inputs, every sortable type, [_] extents, sizes
computed by the program; and the compiled targets' located refusal, never
a crash (the data-dependent iota that once crashed every compiled target).

usage: toolbox.py DPPC"""
import os
import subprocess
import sys
import tempfile

import numpy as np

dppc = sys.argv[1]
work = tempfile.mkdtemp()
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from tally import check, finish  # noqa: E402

program = os.path.join(work, "t.dpp")
open(program, "w").write("""
op addi(a: i32, b: i32) -> i32 neutral 0 = a + b
op cat(a: i32, b: i32) -> i32 neutral 0 = a * 10 + b
entry put(d: [m]i32, i: [n]i32, v: [n]i32) -> [m]i32 = scatter(d, i, v)
entry hist(d: [m]i32, i: [n]i32, v: [n]i32) -> [m]i32 = reduce_by_index(d, addi, i, v)
entry digits(d: [m]i32, i: [n]i32, v: [n]i32) -> [m]i32 = reduce_by_index(d, cat, i, v)
entry pairs(i: [n]i32, v: [n]f32, m: i32) -> [m]i32 =
    map(|p| p.0, scatter(replicate(m, (-1, 0.0)), i, map(|x, j| (j, x), v, iota(n))))
entry keep(x: [n]i32) -> [_]i32 = filter(|v| v > 2, x)
entry none(x: [n]i32) -> [_]i32 = filter(|v| false, x)
entry split(x: [n]i32) -> ([n]i32, i32) = partition(|v| v > 2, x)
entry mapped(x: [n]i32) -> ([_]i32, [_]f32) {
    let k = filter(|t| t.0 % 3 != 0, map(|v| (v * 7, f32x2(f32(v), 0.5 * f32(v) - 1.0)), x));
    (map(|t| t.0, k), map(|t| t.1.y, k))
}
entry by_key(k: [n]f32, v: [n](i32, f32)) -> ([n]f32, [n](i32, f32)) = sort_by_key(k, v)
entry total(x: [n]i32) -> i32 { let m = reduce(addi, x); reduce(addi, map(|j| j, iota(m))) }
entry sized(x: [n]i32) -> [_]i32 { let m = reduce(addi, x); map(|j| j * 2, iota(m)) }
entry twice(x: [n]i32, v: f32) -> [_]f32 {
    let m = reduce(addi, x) * 2 - 1;
    map(|a, b| a + b, replicate(m, v), map(|j| f32(j), iota(m)))
}
entry ragged(x: [n]i32) -> [n]i32 = map(|k| reduce(addi, iota(k)), x)
entry zipkept(x: [n]i32, y: [n]i32) -> [_]i32 {
    let a = filter(|v| v > 0, x);
    let b = filter(|v| v > 0, y);
    map(|p, q| p * 10 + q, a, b)
}
entry sort_rows(m: [r][c]f32) -> [r][c]f32 = map(|row| sort(row), m)
entry sort_planes(v: [d][h][w]i32) -> [d][h][w]i32 = map(|p| map(|row| sort(row), p), v)
""")
for t in ["u8", "u16", "i32", "i64", "f16", "f32", "f64", "bool"]:
    open(program, "a").write(f"entry sort_{t}(x: [n]{t}) -> [n]{t} = sort(x)\n")


def save(name, a):
    path = os.path.join(work, name + ".npy")
    np.save(path, a)
    return path


def run(entry, *args, outputs=1, extra=(), target="interp"):
    outs = [os.path.join(work, f"{entry}_{i}.npy") for i in range(outputs)]
    r = subprocess.run([dppc, "run", program, "--entry", entry, *args, *sum((["-o", o] for o in outs), []),
                        "--target=" + target, "--op-checks=off", *extra], capture_output=True, text=True, timeout=120)
    if r.returncode != 0:
        return r
    return [np.load(o) for o in outs] if outputs else r.stdout


i32 = lambda *v: np.array(v, np.int32)  # noqa: E731
# scatter and reduce_by_index run on the interpreter and the CPU target alike
for tg in ["interp", "cpu"]:
    d = save("d", i32(0, 0, 0, 0))
    got = run("put", d, save("i", i32(1, 3, 1, 9, -1, 1, 0)), save("v", i32(10, 20, 30, 40, 50, 60, 70)), target=tg)
    check(f"scatter [{tg}]: the highest position of a duplicate index wins; outside indices are dropped",
          isinstance(got, list) and got[0].tolist() == [70, 60, 0, 20], got)
    for threads in ["2", "12"]:  # owner-computes, claims
        r = run("put", d, save("i", i32(1, 3, 1, 9)), save("v", i32(10, 20, 30, 40)),
                extra=["--debug", "--threads", threads], target=tg)
        message = "index 9 at position 3 is outside the destination's 0 to 3" if tg == "interp" else \
            "index 9 is out of range for extent 4"
        check(f"scatter --debug [{tg}, {threads} threads]: an index outside the destination is a located error",
              not isinstance(r, list) and r.returncode == 1 and "t.dpp:4:" in r.stderr and message in r.stderr,
              getattr(r, "stderr", r))
    got = run("hist", save("d", i32(5, 0, 0)), save("i", i32(0, 2, 2, 0, 7, 2)), save("v", i32(1, 2, 3, 4, 5, 6)),
              target=tg)
    check(f"reduce_by_index [{tg}] adds to the destination", isinstance(got, list) and got[0].tolist() == [10, 0, 11],
          got)
    r = run("hist", save("d", i32(5, 0, 0)), save("i", i32(0, -2)), save("v", i32(1, 2)), extra=["--debug"], target=tg)
    check(f"reduce_by_index --debug [{tg}]: an index outside the destination is a located error",
          not isinstance(r, list) and r.returncode == 1 and "t.dpp:5:" in r.stderr and "index -2" in r.stderr,
          getattr(r, "stderr", r))
    got = run("pairs", save("i", i32(2, 0, 2, 5)), save("v", np.zeros(4, np.float32)), "3", target=tg)
    check(f"scatter of tuples [{tg}]: the highest position wins", isinstance(got, list) and
          got[0].tolist() == [1, -1, 2], got)
    got = run("pairs", save("i", i32()), save("v", np.zeros(0, np.float32)), "0", target=tg)
    check(f"scatter of nothing into nothing [{tg}]", isinstance(got, list) and got[0].shape == (0,), got)
    got = run("hist", save("d", i32()), save("i", i32(0, 1)), save("v", i32(1, 2)), target=tg)
    check(f"reduce_by_index into nothing [{tg}]: every index dropped", isinstance(got, list) and
          got[0].shape == (0,), got)
got = run("digits", save("d", i32(9, 0)), save("i", i32(0, 1, 0, 1, 0)), save("v", i32(1, 2, 3, 4, 5)))
check("reduce_by_index folds in position order on the interpreter", isinstance(got, list) and
      got[0].tolist() == [9135, 24], got)
# at sizes where the CPU target splits the positions over its threads: many
# duplicates per index (scatter keeps the last, as NumPy's assignment does),
# few bins (partial histograms per chunk) and many (atomic updates)
rng = np.random.default_rng(5)
for n, m in [(65535, 7), (65537, 1000), (1 << 20, 3), (300001, 3 << 20)]:
    i = rng.integers(-2, m + 2, n).astype(np.int32)
    v = rng.integers(-1000, 1000, n).astype(np.int32)
    dest = rng.integers(0, 9, m).astype(np.int32)
    inside = (i >= 0) & (i < m)
    want = dest.copy()
    want[i[inside]] = v[inside]
    # with few threads each owns a range of the result; with more than 8,
    # positions claim their indices
    for threads in ["2", "12"]:
        got = run("put", save("d", dest), save("i", i), save("v", v), target="cpu", extra=["--threads", threads])
        check(f"scatter n={n} m={m} [cpu, {threads} threads]: the last write of each index, as NumPy's",
              isinstance(got, list) and np.array_equal(got[0], want), got if not isinstance(got, list) else got[0][:8])
    want = dest.astype(np.int64)
    np.add.at(want, i[inside], v[inside])
    got = run("hist", save("d", dest), save("i", i), save("v", v), target="cpu")
    check(f"reduce_by_index n={n} m={m} [cpu]: numpy.add.at's sums", isinstance(got, list) and
          np.array_equal(got[0], want.astype(np.int32)), got if not isinstance(got, list) else got[0][:8])
for tg in ["interp", "cpu"]:
    for n, x in [(0, i32()), (1, i32(5)), (1, i32(1)), (6, i32(3, 1, 4, 1, 5, 9))]:
        got = run("keep", save("x", x), target=tg)
        check(f"filter n={n} [{tg}]", isinstance(got, list) and got[0].tolist() == [v for v in x.tolist() if v > 2],
              got)
        got = run("split", save("x", x), outputs=1, target=tg)
        want = [v for v in x.tolist() if v > 2] + [v for v in x.tolist() if v <= 2]
        check(f"partition n={n} [{tg}]", isinstance(got, list) and got[0].tolist() == want, got)
    got = run("none", save("x", i32(1, 2, 3)), target=tg)
    check(f"a filter that keeps nothing [{tg}]", isinstance(got, list) and got[0].shape == (0,), got)
# the CPU's chunks: around the element grain (4096), kept all, none, about half
rng = np.random.default_rng(11)
for n in [4095, 4096, 4097, 1 << 20 | 3]:
    for keep in [0.0, 0.5, 1.0]:
        x = (rng.uniform(0, 1, n) < keep).astype(np.int32) * 3 + rng.integers(0, 2, n).astype(np.int32)
        got = run("keep", save("x", x), target="cpu")
        check(f"filter n={n} keep={keep} [cpu]", isinstance(got, list) and np.array_equal(got[0], x[x > 2]), got)
        got = run("split", save("x", x), outputs=1, target="cpu")
        want = np.concatenate([x[x > 2], x[x <= 2]])
        check(f"partition n={n} keep={keep} [cpu]", isinstance(got, list) and np.array_equal(got[0], want), got)
# a map feeding a filter, computed in its kernel (on the CPU in blocks of 256
# elements, whose tuple and vector leaves are stored apart): block, chunk and
# range ends
for n in [0, 1, 255, 256, 257, 4097, 1 << 20 | 3]:
    x = rng.integers(-1000, 1000, n).astype(np.int32)
    kept = x[(x * 7) % 3 != 0] if n else x
    for tg in ["interp", "cpu"] if n <= 4097 else ["cpu"]:
        got = run("mapped", save("x", x), outputs=2, target=tg)
        check(f"a map feeding a filter n={n} [{tg}]", isinstance(got, list) and np.array_equal(got[0], kept * 7) and
              np.array_equal(got[1], 0.5 * kept.astype(np.float32) - np.float32(1.0)), got)
k = np.array([2, np.nan, 1, -0.0, 0.0, 1, np.nan, -np.inf], np.float32)
v = np.arange(8)
got = run("by_key", save("k", k), outputs=1)
check("sort_by_key needs both arrays", not isinstance(got, list) and "takes 2 arguments" in got.stderr, got)
rng = np.random.default_rng(3)
for t, dtype in [("u8", np.uint8), ("u16", np.uint16), ("i32", np.int32), ("i64", np.int64), ("f16", np.float16),
                 ("f32", np.float32), ("f64", np.float64), ("bool", np.bool_)]:
    x = (rng.integers(0, 200, 301) - (0 if t in ("u8", "u16", "bool") else 100)).astype(dtype)
    if t in ("f16", "f32", "f64"):
        x[:4] = [np.nan, -0.0, 0.0, -np.inf]
    want = np.sort(x, kind="stable")
    if t in ("f16", "f32", "f64"):  # -0 before +0, as the total order has it
        nz = np.flatnonzero(want == 0)
        want[nz] = np.where(np.arange(len(nz)) < np.signbit(x[x == 0]).sum(), -0.0, 0.0).astype(dtype)
    for tg in ["interp", "cpu"]:
        got = run(f"sort_{t}", save("s", x), target=tg)
        check(f"sort {t} [{tg}]", isinstance(got, list) and got[0].tobytes() == want.tobytes(),
              got if not isinstance(got, list) else got[0][:10])
# the CPU's radix sort at its chunk boundaries and past them, every key type,
# with NaNs of both signs and payloads (kept as they were, after every
# number), against the interpreter bit for bit
for t, dtype in [("u8", np.uint8), ("u16", np.uint16), ("i32", np.int32), ("i64", np.int64), ("f16", np.float16),
                 ("f32", np.float32), ("f64", np.float64), ("bool", np.bool_)]:
    for n in [32767, 32768, 65537, 300001]:
        if t in ("f16", "f32", "f64"):
            x = rng.standard_normal(n).astype(dtype)
            bits = x.view({2: np.uint16, 4: np.uint32, 8: np.uint64}[x.itemsize])
            # NaNs of either sign, with payloads (f16: the quiet NaN, whose payload the
            # interpreter keeps; it stores f16 through float, which makes any NaN that one)
            if x.itemsize == 2:
                bits[::97] = (bits[::97] & np.uint16(0x8000)) | np.uint16(0x7e00)
            else:
                bits[::97] |= bits.dtype.type({4: 0x7fffffff, 8: 0x7fffffffffffffff}[x.itemsize])
            x[::89] = 0.0
            x[::83] = -0.0
        else:
            x = rng.integers(0, 2 if t == "bool" else 256 if t == "u8" else 40000, n).astype(dtype)
            if t in ("i32", "i64"):
                x = (x - 20000) * (1 if t == "i32" else 1 << 40)
        ref = run(f"sort_{t}", save("s", x))
        got = run(f"sort_{t}", save("s", x), target="cpu")
        check(f"sort {t} n={n} [cpu]: the interpreter's bytes", isinstance(got, list) and isinstance(ref, list) and
              got[0].tobytes() == ref[0].tobytes(), got if not isinstance(got, list) else got[0][:6])
# segmented sorts on the CPU: rows sorted by insertion (up to 32), by radix
# (33 and more, one task per row when long), many and few rows
for shape in [(5000, 7), (37, 32), (37, 33), (3, 70000), (1, 100000), (0, 5), (4, 0)]:
    m = rng.standard_normal(shape).astype(np.float32)
    got = run("sort_rows", save("m", m), target="cpu")
    check(f"segmented sort {shape} [cpu]", isinstance(got, list) and np.array_equal(got[0], np.sort(m, axis=1)),
          got if not isinstance(got, list) else got[0][:2])
v = rng.integers(-50, 50, (3, 5, 40)).astype(np.int32)
got = run("sort_planes", save("v", v), target="cpu")
check("segmented sort of a volume's rows [cpu]", isinstance(got, list) and np.array_equal(got[0], np.sort(v, axis=2)),
      got)
# sizes the program computes (iota(m), replicate(m, v), m from a reduce):
# on every target, including 0 and a negative m (an empty axis, as a
# negative extent is everywhere), fused and not
for target in ["interp", "cpu"]:
    for extra in ([], ["--no-fuse"]) if target == "cpu" else ([],):
        tag = f"[{target}{' ' + extra[0] if extra else ''}]"
        got = run("total", save("x", i32(2, 3)), outputs=0, target=target, extra=extra)
        check(f"a size computed by the program (iota(m), m a reduce) {tag}",
              isinstance(got, str) and got.strip() == str(sum(range(5))), got)
        for xs, want in [((1, 2), [0, 2, 4]), ((0,), []), ((3, -4), [])]:
            got = run("sized", save("x", i32(*xs)), target=target, extra=extra)
            check(f"an entry returning [_] of a computed size {sum(xs)} {tag}",
                  isinstance(got, list) and got[0].tolist() == want, got)
        got = run("twice", save("x", i32(2, 1)), "0.5", target=target, extra=extra)
        check(f"two arrays of one computed size zipped {tag}",
              isinstance(got, list) and got[0].tolist() == [0.5 + j for j in range(5)], got)
        # two filters' results zipped: checked once both have run
        got = run("zipkept", save("x", i32(0, 1, 2)), save("y", i32(3, -1, 4)), target=target, extra=extra)
        check(f"a zip of two filters' results of one length {tag}",
              isinstance(got, list) and got[0].tolist() == [13, 24], got)
        r = run("zipkept", save("x", i32(0, 1, 2)), save("y", i32(1, 2, 3)), target=target, extra=extra)
        line = next(i + 1 for i, text in enumerate(open(program)) if "map(|p, q| p * 10 + q" in text)
        check(f"a zip of two filters' results of different lengths: a located error {tag}",
              not isinstance(r, list) and r.returncode == 1 and f"t.dpp:{line}:" in r.stderr and
              "different lengths: 2 and 3" in r.stderr, r if isinstance(r, list) else r.stderr[-300:])
        big = run("sized", save("x", np.full(600, 2 ** 31 - 1, dtype=np.int32)), target=target, extra=extra)
        check(f"a computed size that wraps below 0 is an empty array {tag}",
              isinstance(big, list) and big[0].size == 0, big)
# an operator that reduce_by_index uses must commute (its values combine in
# any order on a parallel target): the operator checks say so, naming the call
ops = os.path.join(work, "ops.dpp")
open(ops, "w").write("op first(a: i32, b: i32) -> i32 neutral 0 = if a == 0 then b else a\n"
                     "op addi(a: i32, b: i32) -> i32 neutral 0 = a + b\n"
                     "entry h(d: [m]i32, i: [n]i32, v: [n]i32) -> [m]i32 = reduce_by_index(d, first, i, v)\n"
                     "entry g(d: [m]i32, i: [n]i32, v: [n]i32) -> [m]i32 = reduce_by_index(d, addi, i, v)\n"
                     "entry s(x: [n]i32) -> [n]i32 = scan(first, x)\n")
r = subprocess.run([dppc, "check", ops], capture_output=True, text=True, timeout=60)
check("check_ops: a reduce_by_index operator that does not commute is named with the call",
      f"ops.dpp:1:4: warning: operator 'first' is not commutative, but the reduce_by_index at {ops}:3:" in r.stderr
      and "'addi'" not in r.stderr, r.stderr)
open(ops, "w").write("op first(a: i32, b: i32) -> i32 neutral 0 = if a == 0 then b else a\n"
                     "entry s(x: [n]i32) -> [n]i32 = scan(first, x)\n")
r = subprocess.run([dppc, "check", ops], capture_output=True, text=True, timeout=60)
check("...and a scan may use it (it is associative; scans keep the order)", "warning" not in r.stderr, r.stderr)
# the compiled targets refuse what they cannot compile yet, with the location
for target in ["cpu", "cuda"]:
    if target == "cuda":
        # the CUDA dialect prints scatters, filters and sorts (their kernels and phases) ...
        for entry, phase in [("put", "_claim("), ("keep", "_L"), ("sort_f32", "_sort_pass64(")]:
            r = subprocess.run([dppc, "--emit=cuda", program, "--entry", entry], capture_output=True, text=True,
                               timeout=60)
            check(f"--emit=cuda --entry {entry}", r.returncode == 0 and phase in r.stdout, r.stderr[-300:])
        # ... but not a segmented sort yet: refused where it is
        what = "a sort inside a map (a segmented sort) runs on the interpreter and the CPU target only so far"
        line = next(i + 1 for i, text in enumerate(open(program)) if text.startswith("entry sort_planes"))
        r = subprocess.run([dppc, "--emit=cuda", program, "--entry", "sort_planes"], capture_output=True, text=True,
                           timeout=60)
        check(f"--emit=cuda: {what}", r.returncode == 1 and what in r.stderr and f"t.dpp:{line}:" in r.stderr,
              r.stderr[-300:])
    for entry, what in [("ragged", "extent depends on an index or on computed data")]:
        r = subprocess.run([dppc, "--emit=" + ("c" if target == "cpu" else "cuda"), program, "--entry", entry],
                           capture_output=True, text=True, timeout=60)
        check(f"--emit for {target}: {what}", r.returncode == 1 and what in r.stderr and "t.dpp:" in r.stderr,
              r.stderr[-300:])
r = subprocess.run([dppc, "run", program, "--entry", "ragged", save("x", i32(2, 3)), "--target=cpu"],
                   capture_output=True, text=True, timeout=60)
line = next(i + 1 for i, text in enumerate(open(program)) if text.startswith("entry ragged"))
check("run --target=cpu of an extent that depends on an element: a located error, not a signal",
      r.returncode == 1 and f"t.dpp:{line}:" in r.stderr, r.stderr[-300:])
finish()
