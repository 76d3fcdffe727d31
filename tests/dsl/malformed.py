"""Malformed input never crashes, hangs or exits with a signal: each case
gets a located error (or one naming the file) and exit status 1."""
import os
import random
import re
import subprocess
import sys
import tempfile

dppc = sys.argv[1]
work = tempfile.mkdtemp()
random.seed(11)
located = re.compile(r"^\S+\.dpp:\d+:\d+: error\[D\d{3}\]: ", re.M)

cases = {
    "binary.dpp": bytes(random.randrange(256) for _ in range(20000)),
    "nul.dpp": b"entry f(x: i32) -> i32 = x\0 + 1\n",
    "comment.dpp": b"entry f() -> i32 = 1 /* never closed\n" + b"x" * 1000,
    "string.dpp": b'entry f() -> i32 = "never closed\n',
    "parens.dpp": b"entry f() -> i32 = " + b"(" * 100000 + b"1" + b")" * 100000,
    "brackets.dpp": b"entry f() -> i32 = " + b"[" * 100000,
    "unary.dpp": b"entry f() -> i32 = " + b"-" * 100000 + b"1",
    "chain.dpp": b"entry f() -> i32 = 1" + b" + 1" * 250000,
    "long_line.dpp": b"entry f() -> i32 = " + b"1 + " * 262144 + b"@",
    "types.dpp": b"entry f(x: " + b"(" * 100000 + b"f32" + b")" * 100000 + b") -> i32 = 1",
    "lambdas.dpp": b"entry f() -> i32 = " + b"|x| " * 100000 + b"1",
    "empty.dpp": b"",
    "comments_only.dpp": b"// nothing here\n",
    "utf8.dpp": "entry f() -> f32 = 1.0 \u00d7 2.0\n".encode(),
}
failures = []


def check(name, args, want_located=True):
    try:
        r = subprocess.run([dppc, *args], capture_output=True, timeout=60)
    except subprocess.TimeoutExpired:
        failures.append(f"{name}: hung")
        return
    err = r.stderr.decode(errors="replace")
    if r.returncode != 1:
        failures.append(f"{name}: exit status {r.returncode} (negative means a signal)")
    elif want_located and not located.search(err):
        failures.append(f"{name}: no located error in {err[:300]!r}")
    elif len(err) > 200000:
        failures.append(f"{name}: {len(err)} bytes of diagnostics")


for name, data in cases.items():
    path = os.path.join(work, name)
    with open(path, "wb") as f:
        f.write(data)
    check(name, ["check", path])
    check(name + " (run)", ["run", path, "--entry", "f"])
    check(name + " (ast)", ["--emit=ast", path])

check("directory", ["check", work], want_located=False)
check("missing file", ["check", os.path.join(work, "missing.dpp")], want_located=False)
r = subprocess.run([dppc, "check", work], capture_output=True, text=True)
if "is a directory" not in r.stderr:
    failures.append(f"directory: message {r.stderr!r}")
r = subprocess.run([dppc, "check", os.path.join(work, "missing.dpp")], capture_output=True, text=True)
if "missing.dpp" not in r.stderr or "No such file" not in r.stderr:
    failures.append(f"missing file: message {r.stderr!r}")

for f in failures:
    print("FAIL", f)
total = len(cases) * 3 + 2
print(f"{total - len(failures)} passed, {len(failures)} failed")
sys.exit(1 if failures else 0)
