"""The CUDA target on a machine without a GPU.

1. Every entry of every example, golden, benchmark and renderer program,
   fused and --no-fuse,
   compiles through NVRTC (dppc --emit=ptx, for sm_90 and compute_90), and
   the PTX has one .entry per kernel --emit=fused-ir lists.
2. --target=cuda fails with a clear message and exit status 1, never a
   crash: with no libcuda at all (DPP_LIBCUDA naming a missing file), and
   with a stub libcuda whose cuInit reports no device, reports success and
   then zero devices, or fails outright.
3. --emit=ptx without NVRTC, and for an unknown architecture, is a clear error.
4. Full tiles and elementwise kernels move their arrays at the element as
   16-byte vectors, and kernels that gather do not.

usage: cuda_nogpu.py DPPC STUB_LIBCUDA SOURCE_DIR
"""
import glob
import os
import re
import subprocess
import sys
import tempfile

import numpy as np

dppc, stub, root = sys.argv[1:4]
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from tally import check, finish  # noqa: E402


def dppc_run(*args, env=None):
    e = dict(os.environ)
    e.update(env or {})
    return subprocess.run([dppc, *args], capture_output=True, text=True, timeout=300, env=e)


programs = sorted(glob.glob(os.path.join(root, "dsl/examples/*.dpp")) +
                  glob.glob(os.path.join(root, "dsl/examples/toolbox/*.dpp")) +
                  glob.glob(os.path.join(root, "tests/golden/run/*.dpp")) +
                  glob.glob(os.path.join(root, "bench/cpu/*.dpp")) +
                  glob.glob(os.path.join(root, "bench/gpu/*.dpp")) +
                  glob.glob(os.path.join(root, "renderers/*.dpp")) +
                  glob.glob(os.path.join(root, "meshes/*.dpp")))
entries = 0
for path in programs:
    text = open(path).read()
    for number, entry in enumerate(re.findall(r"^entry\s+(\w+)", text, re.M)):
        for extra in ([], ["--no-fuse"]):
            fused = dppc_run("--emit=fused-ir", path, "--entry", entry, *extra)
            if fused.returncode != 0:
                continue  # not compiled on the GPU either (a located D003 error)
            kernels = len(re.findall(r"^kernel k\d+", fused.stdout, re.M))
            # the virtual architecture's spelling is checked on each program's first entry
            for arch in ("sm_90", "compute_90") if number == 0 and not extra else ("sm_90",):
                r = dppc_run("--emit=ptx", path, "--entry", entry, f"--arch={arch}", *extra)
                name = f"{os.path.relpath(path, root)}:{entry} {' '.join(extra)} {arch}"
                if r.returncode == 1 and "the CUDA target does not support it yet" in r.stderr:
                    # refused, located (what only the CPU compiles so far)
                    check(name + " refused", re.search(r"\.dpp:\d+:\d+: error", r.stderr) is not None, r.stderr[-500:])
                    continue
                ok = r.returncode == 0 and ".target sm_90" in r.stdout
                found = len(re.findall(r"^\.visible \.entry \w+_L\d+_k\d+\(", r.stdout, re.M))
                check(name, ok and found == kernels and kernels > 0,
                      r.stderr[-3000:] if not ok else f"{found} .entry in the PTX, {kernels} kernels in the IR")
            entries += 1
print(f"NVRTC compiled {entries} entry variants of {len(programs)} programs")

# every renderer compiled in float64 (--f64: double samples and lookups) and
# with pairwise folds (--pairwise: the cascade's local arrays)
render_dpp = os.path.join(root, "renderers/render.dpp")
for entry in re.findall(r"^entry\s+(\w+)", open(render_dpp).read(), re.M):
    for extra in (["--f64"], ["--pairwise"]):
        r = dppc_run("--emit=ptx", render_dpp, "--entry", entry, *extra)
        check(f"renderers/render.dpp:{entry} {extra[0]}", r.returncode == 0 and ".target sm_90" in r.stdout and
              (extra[0] != "--f64" or ".f64" in r.stdout), r.stderr[-3000:])

# volumes sampled through the texture unit
render = os.path.join(root, "dsl/examples/render_sr.dpp")
r = dppc_run("--emit=ptx", render, "--texture")
check("render_sr --texture", r.returncode == 0 and "tex.3d" in r.stdout, r.stderr[-3000:])
r = dppc_run("--emit=ptx", render)
check("render_sr without --texture", r.returncode == 0 and "tex.3d" not in r.stdout, r.stderr[-3000:])

# vector moves: a full tile's and an elementwise kernel's arrays at the
# element go as 16-byte accesses (the loads a thread keeps in flight are 16
# bytes each, not 4); kernels that gather or sample, and the segmented
# thread-per-row kernel, keep one element a thread
prims_dpp = os.path.join(root, "bench/gpu/prims.dpp")
for entry, loads, stores in [("scan_i32", 4, 4), ("reduce_f32", 4, 0), ("madd50", 1, 1), ("map_scan_map", 4, 4)]:
    r = dppc_run("--emit=ptx", prims_dpp, "--entry", entry)
    got = (len(re.findall(r"ld\.global\.v4\.", r.stdout)), len(re.findall(r"st\.global\.v4\.", r.stdout)))
    check(f"vector moves: {entry}", r.returncode == 0 and got == (loads, stores),
          f"{got[0]} 16-byte loads and {got[1]} stores, expected {loads} and {stores}")
# a tuned tile (--cuda-items): 32 items a thread, eight 16-byte loads; a
# count that is not a multiple of 4 from 4 to 32 is a usage error
r = dppc_run("--emit=ptx", prims_dpp, "--entry", "scan_i32", "--cuda-items=32")
check("--cuda-items=32", r.returncode == 0 and len(re.findall(r"ld\.global\.v4\.", r.stdout)) == 8, r.stderr[-3000:])
r = dppc_run("--emit=cuda", prims_dpp, "--entry", "scan_i32", "--cuda-items=7")
check("--cuda-items=7 refused", r.returncode == 2 and "--cuda-items needs a multiple of 4 from 4 to 32" in r.stderr,
      r.stderr[-3000:])
# a tuned block (--cuda-threads, --cuda-backoff): every kernel of every
# primitive is launched with that many threads (.maxntid), a 128-thread scan
# tile of 24 items still moves six 16-byte vectors a thread, and the
# look-back sleeps (nanosleep) only when asked to
for threads in (64, 128, 512):
    r = dppc_run("--emit=ptx", prims_dpp, f"--cuda-threads={threads}", "--cuda-items=24", "--cuda-backoff=600")
    bounds = set(re.findall(r"\.maxntid (\d+), 1, 1", r.stdout))
    check(f"--cuda-threads={threads}", r.returncode == 0 and bounds == {str(threads)}, f"{bounds} {r.stderr[-3000:]}")
r = dppc_run("--emit=ptx", prims_dpp, "--entry", "scan_i32", "--cuda-threads=128", "--cuda-items=24")
check("--cuda-threads=128 --cuda-items=24: six vector loads",
      r.returncode == 0 and len(re.findall(r"ld\.global\.v4\.", r.stdout)) == 6, r.stderr[-3000:])
check("no sleep in the look-back by default", r.returncode == 0 and "nanosleep" not in r.stdout)
r = dppc_run("--emit=ptx", prims_dpp, "--entry", "scan_i32", "--cuda-backoff=600")
check("--cuda-backoff=600 sleeps", r.returncode == 0 and "nanosleep.u32" in r.stdout, r.stderr[-3000:])
for bad, message in [("--cuda-threads=100", "--cuda-threads needs a multiple of 32 from 64 to 512"),
                     ("--cuda-threads=1024", "--cuda-threads needs a multiple of 32 from 64 to 512"),
                     ("--cuda-backoff=-5", "--cuda-backoff needs nanoseconds from 0 to 10000")]:
    r = dppc_run("--emit=cuda", prims_dpp, "--entry", "scan_i32", bad)
    check(f"{bad} refused", r.returncode == 2 and message in r.stderr, r.stderr[-3000:])
for path, entry in [(prims_dpp, "segreduce_f32"), (os.path.join(root, "renderers/render.dpp"), "sr"),
                    (os.path.join(root, "dsl/examples/render_aor.dpp"), "render")]:
    r = dppc_run("--emit=cuda", path, "--entry", entry)
    check(f"no vector moves: {os.path.basename(path)}:{entry}",
          r.returncode == 0 and "total >= 4 * stride" not in r.stdout, r.stderr[-3000:])

# running without a GPU
work = tempfile.mkdtemp()
x = os.path.join(work, "x.npy")
np.save(x, np.arange(5, dtype=np.float32))
saxpy = os.path.join(root, "dsl/examples/saxpy.dpp")
cases = [
    ("no libcuda", {"DPP_LIBCUDA": os.path.join(work, "missing/libcuda.so.1")}, "no CUDA driver on this machine"),
    ("stub: no device", {"DPP_LIBCUDA": stub, "DPP_STUB_MODE": "no-device"},
     "found no usable GPU (cuInit: CUDA_ERROR_NO_DEVICE)"),
    ("stub: zero devices", {"DPP_LIBCUDA": stub, "DPP_STUB_MODE": "zero"}, "reports no GPU"),
    ("stub: broken", {"DPP_LIBCUDA": stub, "DPP_STUB_MODE": "broken"}, "found no usable GPU (cuInit: CUDA_ERROR_UNKNOWN)"),
]
for name, env, message in cases:
    r = dppc_run("run", saxpy, "--entry", "saxpy", "--target=cuda", "2", x, x, env=env)
    check(name, r.returncode == 1 and message in r.stderr and "the CUDA target is unavailable" in r.stderr,
          f"exit {r.returncode}: {r.stderr.strip()}")
    v = dppc_run("--version", env=env)
    check(name + " (--version)", v.returncode == 0 and message in v.stdout, v.stdout + v.stderr)

r = dppc_run("--emit=ptx", saxpy, env={"DPP_NVRTC": os.path.join(work, "missing/libnvrtc.so")})
check("no NVRTC", r.returncode == 1 and "NVRTC could not be loaded" in r.stderr, r.stderr)
r = dppc_run("--emit=ptx", saxpy, "--arch=sm_7")
check("unsupported arch", r.returncode == 1 and "does not support sm_7" in r.stderr, r.stderr)
r = dppc_run("--emit=ptx", saxpy, "--arch=gfx90a")
check("unknown arch", r.returncode == 1 and "unknown architecture 'gfx90a'" in r.stderr, r.stderr)

# a reduce whose operator commutes folds in registers across tiles; one
# whose operator does not (an affine composition) keeps its order through
# shared memory
prims = os.path.join(root, "bench", "gpu", "prims.dpp")
for entry, staged in (("reduce_i32", False), ("reduce_f32", False), ("reduce_compose", True)):
    r = subprocess.run([dppc, "--emit=cuda", prims, "--entry", entry], capture_output=True, text=True, timeout=60)
    code = r.stdout
    check(f"{entry}: {'staged in order' if staged else 'folded in registers'}",
          r.returncode == 0 and ("stage_r" in code) == staged and ("acc_r" in code), r.stderr[-500:])
# the commutativity the register fold relies on, read from operators' bodies
ops = {
    "a + b": True, "b + a": True, "a * b": True, "a - b": False, "a": False, "b": False,
    "max(a, b)": False,  # commutes, but not seen as such: kept in order (conservative)
}
tuple_ops = {"(a.0 + b.0, a.1 * b.1)": True, "(a.0 + b.0, a.1)": False, "(b.0 + a.0, a.1 + b.1)": True,
             "(a.0 + b.1, a.1 + b.0)": False, "(a.0 + b.0, a.0 * b.1 + a.1)": False}
src = ""
cases = []
for i, (body, want) in enumerate(ops.items()):
    src += f"op o{i}(a: f32, b: f32) -> f32 neutral 0.0 = {body}\nentry e{i}(x: [n]f32) -> f32 = reduce(o{i}, x)\n"
    cases.append((f"e{i}", body, want))
for j, (body, want) in enumerate(tuple_ops.items()):
    src += (f"op t{j}(a: (f32, f32), b: (f32, f32)) -> (f32, f32) neutral (0.0, 0.0) = {body}\n"
            f"entry u{j}(x: [n]f32) -> (f32, f32) = reduce(t{j}, map(|v| (v, v), x))\n")
    cases.append((f"u{j}", body, want))
path = os.path.join(tempfile.mkdtemp(), "commute.dpp")
open(path, "w").write(src)
for entry, body, want in cases:
    r = subprocess.run([dppc, "--emit=cuda", path, "--entry", entry], capture_output=True, text=True, timeout=60)
    registers = r.returncode == 0 and "stage_r" not in r.stdout
    check(f"operator {body}: {'folded in registers' if want else 'kept in order'}", r.returncode == 0 and
          registers == want, r.stderr[-300:])
finish()
