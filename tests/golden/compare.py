"""Compares a golden program's output with its .out file allowing float
rounding: the text between numbers must match exactly, integers exactly,
and numbers with a fraction or exponent within a relative 1e-6 (about 8
float32 ulps: the CUDA target's exp, log, sin and the like differ from
glibc's by an ulp or two, and a sum reduced in another order differs in
its last bits).  Used by run_golden for targets other than the CPU.

usage: compare.py EXPECTED ACTUAL
"""
import re
import sys

NUM = re.compile(r"-?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?|-?inf|nan")


def split(text):
    return NUM.split(text), NUM.findall(text)


want_text, got_text = (open(p).read() for p in sys.argv[1:3])
(wsep, wnum), (gsep, gnum) = split(want_text), split(got_text)
ok = wsep == gsep and len(wnum) == len(gnum)
for w, g in zip(wnum, gnum) if ok else []:
    if w == g:
        continue
    if not re.search(r"[.eE]|inf|nan", w + g):
        ok = False  # integers must be exact
        break
    a, b = float(w), float(g)
    if not abs(a - b) <= 1e-6 * max(abs(a), abs(b)):
        ok = False
        break
sys.exit(0 if ok else 1)
