#!/usr/bin/env python3
"""The primitive benchmark's speed ratios: for each bench, dtype and size,
dpp's speed as a fraction of the baseline's (baseline time / dpp time, so
1.0 is parity and the issue's bar is 0.9), from prims.csv.  Segmented
reduces are told apart by their note (the segment count and length).

usage: bench/gpu/ratios.py PRIMS.csv [IMPL]   (IMPL: dpp, dpp_wait; default dpp)
"""
import csv
import sys


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    impl = sys.argv[2] if len(sys.argv) > 2 else "dpp"
    lines = csv.reader(line for line in open(sys.argv[1]) if not line.startswith("#"))
    names = next(lines)
    rows = []
    for f in lines:
        if len(f) == len(names) + 1:  # an unquoted tuple dtype (files before the quoting)
            f = f[:2] + [f[2] + "," + f[3]] + f[4:]
        rows.append(dict(zip(names, f)))
    baselines = {"cub", "thrust", "thrust+cub+thrust"}
    copy = {int(r["n"]): float(r["gbps"]) for r in rows if r["bench"] == "copy"}
    ours, theirs = {}, {}
    for r in rows:
        key = (r["bench"], r["dtype"], int(r["n"]), r["note"] if r["bench"] == "segmented_reduce" else "")
        if r["impl"] == impl:
            ours[key] = r
        elif r["impl"] in baselines:
            theirs[key] = r
    print(f"| bench | dtype | n | {impl} ms | baseline ms | {impl} / baseline speed | {impl} GB/s | note |")
    print("|---|---|---|---|---|---|---|---|")
    for key in sorted(ours, key=lambda k: (k[0], k[1], k[3].split()[-1] if k[3] else "", k[2])):
        o, t = ours[key], theirs.get(key)
        if not t:
            continue
        ratio = float(t["median_ms"]) / float(o["median_ms"])
        note = key[3]
        if key[0] == "scan" and key[2] in copy:
            note = f"{float(o['gbps']) / copy[key[2]]:.2f} of the copy's bandwidth"
        print(f"| {key[0]} | {key[1]} | 2^{key[2].bit_length() - 1} | {float(o['median_ms']):.4f} | "
              f"{float(t['median_ms']):.4f} ({t['impl']}) | {ratio:.2f} | {o['gbps']} | {note} |")


if __name__ == "__main__":
    main()
