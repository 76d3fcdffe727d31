"""How the Python tests count their checks and end: each failure on a line
of its own, then the closing 'N passed, M failed' line that CI reads, and
exit status 1 on any failure."""
import sys

failures = []
passed = 0


def check(name, ok, detail=""):
    global passed
    if ok:
        passed += 1
    else:
        failures.append(f"{name}: {detail}")


def finish():
    for f in failures:
        print("FAIL", f)
    print(f"{passed} passed, {len(failures)} failed")
    sys.exit(1 if failures else 0)
