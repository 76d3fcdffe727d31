"""dppc run with .npy files: every scalar type round-trips through an
identity entry (versions 1 and 2), and each bad file is an error that
names the file and the problem, with exit status 1."""
import os
import subprocess
import sys
import tempfile

import numpy as np

dppc = sys.argv[1]
work = tempfile.mkdtemp()
failures = []

types = {"bool": np.bool_, "u8": np.uint8, "u16": np.uint16, "f16": np.float16, "i32": np.int32,
         "i64": np.int64, "f32": np.float32, "f64": np.float64}
program = os.path.join(work, "id.dpp")
with open(program, "w") as f:
    for name in types:
        f.write(f"entry id_{name}(x: [n]{name}) -> [n]{name} = x\n")
    f.write("entry id_vec(x: [n]f32x3) -> [n]f32x3 = x\n")
    f.write("entry pair(x: [n]f32, y: [n]f32) -> [n]f32 = map(|a, b| a + b, x, y)\n")
    f.write("entry grid(x: [h][w]i32) -> [h][w]i32 = x\n")


def run(*args):
    return subprocess.run([dppc, "run", program, *args], capture_output=True, text=True, timeout=60)


def save(name, array, version=(1, 0)):
    path = os.path.join(work, name)
    with open(path, "wb") as f:
        np.lib.format.write_array(f, array, version=version)
    return path


rng = np.random.default_rng(7)
for name, dtype in types.items():
    for version in [(1, 0), (2, 0)]:
        if dtype == np.bool_:
            data = rng.integers(0, 2, 17).astype(np.bool_)
        elif np.issubdtype(dtype, np.integer):
            info = np.iinfo(dtype)
            data = rng.integers(info.min, info.max, 17, dtype=dtype, endpoint=True)
        else:
            data = rng.standard_normal(17).astype(dtype)
            data[0], data[1] = np.inf, -0.0
        src = save(f"in_{name}.npy", data, version)
        out = os.path.join(work, f"out_{name}.npy")
        r = run("--entry", f"id_{name}", src, "-o", out)
        if r.returncode != 0:
            failures.append(f"{name} v{version}: {r.stderr}")
            continue
        back = np.load(out)
        if back.dtype != data.dtype or not np.array_equal(back.view(np.uint8), data.view(np.uint8)):
            failures.append(f"{name} v{version}: data changed in the round trip")

vec = rng.standard_normal((5, 3)).astype(np.float32)
out = os.path.join(work, "out_vec.npy")
r = run("--entry", "id_vec", save("vec.npy", vec), "-o", out)
if r.returncode != 0 or not np.array_equal(np.load(out), vec):
    failures.append(f"f32x3 round trip: {r.stderr}")

f32 = np.arange(4, dtype=np.float32)
bad = {
    "wrong dtype": (["--entry", "id_f32", save("f64.npy", np.arange(4.0))], "wrong dtype: the file holds float64"),
    "wrong rank": (["--entry", "id_f32", save("2d.npy", np.zeros((2, 2), np.float32))], "wrong shape"),
    "size mismatch": (["--entry", "pair", save("a.npy", f32), save("b.npy", np.arange(5, dtype=np.float32))],
                      "but n is 4 from"),
    "big-endian": (["--entry", "id_f32", save("be.npy", f32.astype(">f4"))], "big-endian"),
    "fortran": (["--entry", "grid", save("fo.npy", np.asfortranarray(np.arange(6, dtype=np.int32).reshape(2, 3)))],
                "Fortran-order"),
    "vector width": (["--entry", "id_vec", save("w4.npy", np.zeros((2, 4), np.float32))], "last dimension must be 3"),
    "missing": (["--entry", "id_f32", os.path.join(work, "nope.npy")], "cannot open"),
    "number for an array": (["--entry", "id_f32", "1.5"], "1.5: cannot open"),
}
truncated = save("trunc.npy", f32)
with open(truncated, "r+b") as f:
    f.truncate(os.path.getsize(truncated) - 3)
bad["truncated"] = (["--entry", "id_f32", truncated], "truncated")
for what, (args, fragment) in bad.items():
    r = run(*args)
    path = next((a for a in args if a.endswith(".npy") or a == "1.5"), "")
    if r.returncode != 1 or fragment not in r.stderr or path not in r.stderr:
        failures.append(f"{what}: exit {r.returncode}, stderr {r.stderr!r}")

# a directory, a FIFO and a device are refused as .npy files before any read
os.mkfifo(os.path.join(work, "fifo.npy"))
hostile = {"directory": (work, "not a regular file (a directory)"),
           "fifo": (os.path.join(work, "fifo.npy"), "not a regular file (a pipe)"),
           "device": ("/dev/zero", "not a regular file (a device)")}
for what, (path, fragment) in hostile.items():
    r = run("--entry", "id_f32", path)
    if r.returncode != 1 or fragment not in r.stderr:
        failures.append(f"{what} as .npy: exit {r.returncode}, stderr {r.stderr!r}")

# A failed write (the file-size limit stands in for a full disk) leaves the
# file that was there byte for byte, and says so; a device is written in
# place, never replaced by a file.
import resource
import signal


def limited():
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (200, 200))


out = os.path.join(work, "kept.npy")
big = save("big.npy", np.arange(1000, dtype=np.float32))
r = run("--entry", "id_f32", big, "-o", out)
before = open(out, "rb").read() if r.returncode == 0 else b""
r = subprocess.run([dppc, "run", program, "--entry", "id_f32", save("other.npy", np.ones(500, np.float32)), "-o", out],
                   capture_output=True, text=True, timeout=60, preexec_fn=limited)
if r.returncode != 1 or "as it was" not in r.stderr or open(out, "rb").read() != before or not before:
    failures.append(f"a failed -o write: exit {r.returncode}, {r.stderr!r}, file kept: {open(out, 'rb').read() == before}")
if [f for f in os.listdir(work) if f.startswith(".kept.npy.")]:
    failures.append("a failed -o write left its temporary behind")
r = run("--entry", "id_f32", big, "-o", "/dev/null")
if r.returncode != 0 or not os.path.exists("/dev/null") or not os.path.stat.S_ISCHR(os.stat("/dev/null").st_mode):
    failures.append(f"-o /dev/null: exit {r.returncode}, {r.stderr!r}")

for f in failures:
    print("FAIL", f)
print(f"{len(types) * 2 + 1 + len(bad) + len(hostile) + 2 - len(failures)} passed, {len(failures)} failed")
sys.exit(1 if failures else 0)
