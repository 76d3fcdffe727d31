"""Each CUDA driver call that fails in a run is an error naming what failed,
never a silent result: `dppc run --target=cuda` through the null driver
(bench/host/null_driver.c), with DPP_NULL_FAIL naming the one entry point
that fails.  Without a failure the run ends well (its numbers mean nothing:
the null driver computes nothing), so each case's failure is its own.

usage: cuda_failures.py DPPC NULL_DRIVER SOURCE_DIR
"""
import os
import subprocess
import sys
import tempfile

import numpy as np

dppc, null_driver, root = sys.argv[1:4]
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from tally import check, finish  # noqa: E402

work = tempfile.mkdtemp()
u = os.path.join(work, "u.npy")
np.save(u, np.arange(5, dtype=np.float32))
loop = os.path.join(root, "dsl/examples/loop.dpp")


def run(fail, steps, **more):
    env = dict(os.environ, DPP_LIBCUDA=null_driver, DPP_NULL_FAIL=fail, **more)
    return subprocess.run([dppc, "run", loop, "--entry", "diffuse", "--target=cuda", u, "0.25", str(steps)],
                          capture_output=True, text=True, timeout=120, env=env)


for steps in (0, 3):
    r = run("", steps)
    check(f"no failure, {steps} steps", r.returncode == 0 and r.stdout.startswith("["), r.stderr)

# steps 0: the loop's result is its initial state, copied on the device
cases = [
    ("cuMemcpyDtoD_v2", 0, "copying 20 bytes on the GPU for entry 'diffuse' failed: CUDA_ERROR_NOT_SUPPORTED"),
    ("cuMemcpyHtoD_v2", 3, "copying argument 1 to the GPU failed: CUDA_ERROR_NOT_SUPPORTED"),
    ("cuModuleLoadData", 3, "cuModuleLoadData (sm_90) failed: CUDA_ERROR_NOT_SUPPORTED"),
    ("cuLaunchKernel", 3, "launching kernel k0 of entry 'diffuse' failed: CUDA_ERROR_NOT_SUPPORTED"),
    ("cuEventSynchronize", 3, "a kernel of entry 'diffuse' failed: CUDA_ERROR_NOT_SUPPORTED"),
    ("cuMemAlloc_v2", 3, "the CUDA target is unavailable: cuMemAlloc of the status words failed: "
                         "CUDA_ERROR_OUT_OF_MEMORY"),
]
for fail, steps, message in cases:
    r = run(fail, steps)
    check(f"{fail} fails", r.returncode == 1 and message in r.stderr and not r.stdout.strip(),
          f"exit {r.returncode}: {r.stderr.strip()} {r.stdout.strip()}")
# a memset (of the status words at a run's start, of a scan's tile state
# before its buffer's first launch) that fails
prims = os.path.join(root, "bench/gpu/prims.dpp")
x = os.path.join(work, "x.npy")
np.save(x, np.arange(5000, dtype=np.int32))
for fail, code, message in [("", 0, ""), ("cuMemsetD32Async", 1, "failed: CUDA_ERROR_NOT_SUPPORTED")]:
    r = subprocess.run([dppc, "run", prims, "--entry", "scan_i32", "--target=cuda", x], capture_output=True,
                       text=True, timeout=120, env=dict(os.environ, DPP_LIBCUDA=null_driver, DPP_NULL_FAIL=fail))
    check(f"scan, {fail or 'no failure'}", r.returncode == code and message in r.stderr and
          (code == 0) == bool(r.stdout.strip()), f"exit {r.returncode}: {r.stderr.strip()}")

# the device asked for: one the driver has, as a number
for device, message in [("x", "DPP_CUDA_DEVICE=x: not a device number"),
                        ("3", "DPP_CUDA_DEVICE=3: there is 1 GPU (0 to 0)")]:
    r = run("", 3, DPP_CUDA_DEVICE=device)
    check(f"DPP_CUDA_DEVICE={device}", r.returncode == 1 and message in r.stderr, r.stderr)
r = run("", 3, DPP_CUDA_DEVICE="0")
check("DPP_CUDA_DEVICE=0", r.returncode == 0, r.stderr)

# the kernels' shape for a run: on cuda only, and in range
env = dict(os.environ, DPP_LIBCUDA=null_driver)
for args, code, message in [(["--target=cuda", "--cuda-threads=128", "--cuda-backoff=600"], 0, ""),
                            (["--target=cpu", "--cuda-threads=128"], 2, "need --target=cuda"),
                            (["--target=cuda", "--cuda-threads=100"], 2, "--cuda-threads needs a multiple of 32")]:
    r = subprocess.run([dppc, "run", loop, "--entry", "diffuse", *args, u, "0.25", "3"], capture_output=True,
                       text=True, timeout=120, env=env)
    check(f"run {' '.join(args)}", r.returncode == code and message in r.stderr, r.stderr)
finish()
