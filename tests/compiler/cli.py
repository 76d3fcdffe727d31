"""The dppc command line: --help documents every option the parser
accepts, misuse exits with 2, --explain knows every code, and a missing
entry point names the ones that exist."""
import re
import subprocess
import sys

dppc = sys.argv[1]
source = open(sys.argv[2]).read()
failures = []


def run(*args):
    return subprocess.run([dppc, *args], capture_output=True, text=True, timeout=60)


help_text = run("--help").stdout
# every option string compared in tools/dppc/options.c must appear in the help text
options = set(re.findall(r'"(--?[a-z][a-z0-9=-]*)"', source)) - {"-h"}
for option in sorted(options):
    if option not in help_text:
        failures.append(f"--help does not document {option}")
for args in (["frobnicate"], ["run"], ["run", "x.dpp"], ["check"], ["--emit=bogus", "x.dpp"],
             ["run", "x.dpp", "--entry"], ["run", "x.dpp", "--entry", "e", "--steps", "0"]):
    r = run(*args)
    if r.returncode != 2 or "dppc: error:" not in r.stderr:
        failures.append(f"{args}: exit {r.returncode}, {r.stderr!r}")
for code in range(1, 15):
    r = run("--explain", f"D{code:03d}")
    if r.returncode != 0 or f"D{code:03d}:" not in r.stdout:
        failures.append(f"--explain D{code:03d}: exit {r.returncode}")
if run("--explain", "D999").returncode != 1:
    failures.append("--explain D999 should fail")
r = run("run", sys.argv[3], "--entry", "nope")
if r.returncode != 1 or "no entry point 'nope'" not in r.stderr or "saxpy" not in r.stderr:
    failures.append(f"missing entry: {r.stderr!r}")
r = run("run", sys.argv[3], "--entry", "saxpy", "1.0")
if r.returncode != 1 or "takes 3 arguments" not in r.stderr:
    failures.append(f"wrong argument count: {r.stderr!r}")
r = run("run", sys.argv[3], "--entry", "saxpy", "abc", "x.npy", "y.npy")
if r.returncode != 1 or "must be a number" not in r.stderr:
    failures.append(f"bad scalar: {r.stderr!r}")
# scalar arguments: a number beyond its type's range is an error, not inf;
# integers are decimal (010 is ten) or hexadecimal after 0x, never octal
import os
import tempfile
scalars = os.path.join(tempfile.mkdtemp(), "scalars.dpp")
open(scalars, "w").write("entry f(x: f32) -> f32 = x\nentry h(x: f16) -> f16 = x\nentry i(n: i32) -> i32 = n\n")
for entry, arg, want, code in [("f", "1e39", "1e39 is beyond f32's range", 1),
                               ("f", "-1e39", "-1e39 is beyond f32's range", 1),
                               ("f", "1e400", "1e400 is beyond f32's range", 1),
                               ("h", "70000", "70000 is beyond f16's range", 1),
                               ("f", "inf", "inf", 0), ("f", "-inf", "-inf", 0), ("f", "3.4e38", "3.39999995e+38", 0),
                               ("i", "010", "10", 0), ("i", "0x10", "16", 0), ("i", "-0x10", "-16", 0),
                               ("i", "08", "8", 0), ("i", "1e3", "must be an integer", 1)]:
    r = run("run", scalars, "--target=interp", "--entry", entry, arg)
    text = r.stdout.strip() if code == 0 else r.stderr
    if r.returncode != code or (want != text if code == 0 else want not in text):
        failures.append(f"scalar {entry} {arg}: exit {r.returncode}, {r.stdout!r} {r.stderr!r}")
# dppc run reads and checks the file once and hands the checked program to
# the runtime, whose own front end then never runs (on every target)
import os
render = os.path.join(os.path.dirname(sys.argv[3]), "render_sr.dpp")
targets = ["interp"] + (["cpu"] if "cpu (available" in run("--version").stdout else [])
for target in targets:
    r = run("run", render, "--entry", "render", "4", "3", "8", f"--target={target}", "--stats")
    if r.returncode != 0 or "front end runs: 1 by dppc, 0 by the library" not in r.stderr:
        failures.append(f"--target={target}: the front end ran more than once: {r.stderr!r}")
# a path that holds "*/" (a folder named "a*") is named in the generated
# code's provenance comments without ending them
import shutil
import tempfile
hostile = tempfile.mkdtemp()
os.mkdir(os.path.join(hostile, "a*"))
shutil.copy(render, os.path.join(hostile, "a*", "b.dpp"))
r = run("run", os.path.join(hostile, "a*", "b.dpp"), "--entry", "render", "4", "3", "8")
if r.returncode != 0:
    failures.append(f"a path with '*/' breaks the generated code: {r.stderr[-500:]!r}")
c = run("--emit=c", os.path.join(hostile, "a*", "b.dpp")).stdout
if "/* from " not in c or "a*/b.dpp" in c:
    failures.append("the provenance comment does not escape '*/' in the path")
# --type binds a type alias: the u8 program reads bytes, a wrong binding
# is an error naming the file and the alias, a malformed one a usage error
typed = os.path.join(hostile, "typed.dpp")
with open(typed, "w") as f:
    f.write("type V = f32\nentry f(n: i32) -> [n]V = map(|i| V(i * 100), iota(n))\n")
typed_checks = 0
for target in targets:
    r = run("run", typed, "--entry", "f", "4", "--type", "V=u8", f"--target={target}")
    typed_checks += 1
    if r.returncode != 0 or r.stdout.split() != ["[0,", "100,", "200,", "44]"]:  # 300 wraps as a u8
        failures.append(f"--type V=u8 on {target}: {r.returncode} {r.stdout!r} {r.stderr!r}")
for binding, says, status in (("W=u8", "declares no type alias or constant 'W'", 1),
                              ("V=u9", "'u9' is not a scalar", 1),
                              ("V", "--type needs ALIAS=TYPE", 2), ("=u8", "--type needs ALIAS=TYPE", 2)):
    r = run("check", typed, "--type", binding)
    typed_checks += 1
    if r.returncode != status or says not in r.stderr:
        failures.append(f"--type {binding}: exit {r.returncode}, {r.stderr!r}")
# --const: a constant bound to a value, on every target; wrong values are
# located errors at the constant, a malformed option a usage error
consts = os.path.join(hostile, "consts.dpp")
with open(consts, "w") as f:
    f.write("const K: i32 = 2\nconst ON: bool = true\n"
            "entry f(n: i32) -> [n]i32 = map(|i| if ON then i * K else -i, iota(n))\n")
for target in targets:
    for binding, want in ((None, "[0, 2, 4]"), ("K=-5", "[0, -5, -10]"), ("ON=false", "[0, -1, -2]")):
        r = run("run", consts, "--entry", "f", "3", f"--target={target}", *(["--const", binding] if binding else []))
        typed_checks += 1
        if r.returncode != 0 or " ".join(r.stdout.split()) != want:
            failures.append(f"--const {binding} on {target}: {r.returncode} {r.stdout!r} {r.stderr!r}")
for binding, says, status in (("K=1.5", f"{consts}:1:16: error", 1), ("ON=maybe", f"{consts}:2:7: error", 1),
                              ("K", "--const needs NAME=VALUE", 2), ("Z=1", "no type alias or constant 'Z'", 1)):
    r = run("check", consts, "--const", binding)
    typed_checks += 1
    if r.returncode != status or says not in r.stderr:
        failures.append(f"--const {binding}: exit {r.returncode}, {r.stderr!r}")
# operators are tested by every command: a warning by default, an error
# with --op-checks=error, nothing with --op-checks=off
bad = os.path.join(hostile, "bad_op.dpp")
with open(bad, "w") as f:
    f.write("op sub(a: f32, b: f32) -> f32 neutral 0.0 = a - b\nentry f(n: i32) -> f32 = "
            "reduce(sub, map(|i| f32(i), iota(n)))\n")
warning = f"{bad}:1:4: warning: operator 'sub' is not associative"
for args, status, warned in ((["check", bad], 0, True), (["check", bad, "--op-checks=error"], 1, True),
                             (["check", bad, "--op-checks=off"], 0, False),
                             (["run", bad, "--entry", "f", "3", "--target=interp"], 0, True),
                             (["--emit=ir", bad], 0, True), (["check", bad, "--op-checks=maybe"], 2, False)):
    r = run(*args)
    typed_checks += 1
    if r.returncode != status or (warning in r.stderr) != warned or r.stderr.count("warning:") > 1:
        failures.append(f"{args}: exit {r.returncode}, {r.stderr!r}")
shutil.rmtree(hostile)
for f in failures:
    print("FAIL", f)
print(f"{len(options) + 7 + 15 + 3 + len(targets) + 2 + typed_checks - len(failures)} passed, {len(failures)} failed")
sys.exit(1 if failures else 0)
