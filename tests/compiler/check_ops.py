"""--check-ops: wrong operators are found with their source line, right
ones (every operator of the examples) pass."""
import glob
import os
import subprocess
import sys

dppc, here, examples = sys.argv[1], sys.argv[2], sys.argv[3]
renderers = os.path.join(os.path.dirname(examples.rstrip("/")), "..", "renderers")
failures = []

r = subprocess.run([dppc, "--check-ops", os.path.join(here, "ops", "bad.dpp")], capture_output=True, text=True)
out = r.stdout
if r.returncode != 1:
    failures.append(f"bad.dpp: exit {r.returncode}, expected 1")
for line, name, what in [(2, "sub", "is not associative"), (3, "mean", "is not associative"),
                         (5, "off_by_one", "has a neutral element that is not neutral")]:
    if f"bad.dpp:{line}:4: warning: operator '{name}' {what}" not in out:
        failures.append(f"no warning for '{name}' at line {line}:\n{out}")
if "'pairs'" in out:
    failures.append(f"'pairs' is associative with a true neutral element, yet:\n{out}")
if "4 operators checked" not in out or "3 failed" not in out:
    failures.append(f"summary line wrong:\n{out}")
# the examples' and the renderers' operators all pass (dpprender does not
# sample its own at every start: this is where they are tested)
shipped = sorted(glob.glob(os.path.join(examples, "*.dpp")) + glob.glob(os.path.join(renderers, "*.dpp")))
if not any(p.endswith("render.dpp") for p in shipped):
    failures.append(f"render.dpp not found under {renderers}")
for path in shipped:
    r = subprocess.run([dppc, "--check-ops", path], capture_output=True, text=True)
    if r.returncode != 0 or "warning" in r.stdout:
        failures.append(f"{os.path.basename(path)}: {r.stdout}")
for f in failures:
    print("FAIL", f)
print(f"{len(failures)} failed")
sys.exit(1 if failures else 0)
