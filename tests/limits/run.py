"""The compiler's limits on every target (see make.py for the programs).

A program past a fixed capacity must give a located error
(FILE:LINE:COL: error[...] naming the limit) from `dppc check` and from
each target's run; a program at a capacity, or past one that was removed,
must print its expected value on the interpreter and the CPU, and its CUDA
kernels must compile through NVRTC (--emit=ptx) where the build has CUDA.
Every command runs under a time limit: a hang is a failure.

usage: run.py DPPC [FOLDER]
"""
import glob
import os
import re
import subprocess
import sys
import tempfile
import time

dppc = sys.argv[1]
folder = sys.argv[2] if len(sys.argv) > 2 else os.path.dirname(os.path.abspath(__file__))
version = subprocess.run([dppc, "--version"], capture_output=True, text=True).stdout
targets = ["interp"] + (["cpu"] if "cpu (available" in version else [])
# the CUDA kernels are compiled where this build has NVRTC (no GPU needed)
probe = os.path.join(tempfile.mkdtemp(), "probe.dpp")
with open(probe, "w") as f:
    f.write("entry e(m: i32) -> [m]i32 = map(|i| i + 1, iota(m))\n")
cuda = subprocess.run([dppc, "--emit=ptx", probe], capture_output=True, text=True).returncode == 0
failures, checks = [], 0
print(f"targets: {', '.join(targets)}{', cuda (kernels through NVRTC)' if cuda else ''}")
# compile every kernel afresh: what a new user's first run does
os.environ["DPP_CACHE_DIR"] = tempfile.mkdtemp()


def run(*args, timeout=180):
    try:
        return subprocess.run([dppc, *args], capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return None


for path in sorted(glob.glob(os.path.join(folder, "*.dpp"))):
    name = os.path.basename(path)
    header = dict(re.findall(r"^// (run|expect|error|targets): (.*)$", open(path).read(), re.M))
    started = time.monotonic()
    if "error" in header:
        only = header.get("targets", "").split()
        runs = [] if only else [("check", ["check", path])]
        runs += [(t, ["run", path, "--entry", "e", f"--target={t}", "1"]) for t in targets if not only or t in only]
        for what, args in runs:
            checks += 1
            r = run(*args)
            located = r is not None and re.search(re.escape(path) + r":\d+:\d+: error\[D\d+\]: ", r.stderr)
            if r is None or r.returncode != 1 or not located or header["error"] not in r.stderr:
                failures.append(f"{name} ({what}): want a located '{header['error']}', got "
                                f"{'a hang' if r is None else (r.returncode, r.stderr[-300:])}")
        print(f"{name}: {time.monotonic() - started:.1f} s")
        continue
    for t in targets:
        checks += 1
        r = run("run", path, "--entry", "e", f"--target={t}", *header["run"].split())
        if r is None or r.returncode != 0 or r.stdout.strip() != header["expect"]:
            failures.append(f"{name} on {t}: want {header['expect']!r}, got "
                            f"{'a hang' if r is None else (r.returncode, r.stdout[-200:], r.stderr[-300:])}")
    if cuda:
        checks += 1
        r = run("--emit=ptx", path)
        if r is None or r.returncode != 0 or ".entry" not in r.stdout:
            failures.append(f"{name}: its CUDA kernels do not compile: "
                            f"{'a hang' if r is None else r.stderr[-300:]}")
    print(f"{name}: {time.monotonic() - started:.1f} s")

for f in failures:
    print("FAIL", f)
print(f"{checks - len(failures)} passed, {len(failures)} failed")
sys.exit(1 if failures else 0)
