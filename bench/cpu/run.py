"""Runs the CPU benchmark and writes its table.

The dpp variants and the hand-written OpenMP ones run in separate
processes (one thread pool per process), each for the median of RUNS warm
runs at each size, and the table puts them side by side with the ratios
the goals are stated in.

usage: python3 bench/cpu/run.py BUILD_DIR [--sizes N,N] [--runs R] [--threads T] > table.md
"""
import argparse
import csv
import io
import os
import platform
import subprocess
import sys

here = os.path.dirname(os.path.abspath(__file__))
ap = argparse.ArgumentParser()
ap.add_argument("build")
ap.add_argument("--sizes", default=f"{1 << 16},{1 << 26}")
ap.add_argument("--runs", type=int, default=11)
ap.add_argument("--threads", type=int, default=os.cpu_count())
ap.add_argument("--rounds", type=int, default=3)
a = ap.parse_args()
exe = os.path.join(a.build, "bench", "bench_cpu")
rows = []
# a cache of its own, so that the first compile time is a cold one
import tempfile
env = dict(os.environ, DPP_CACHE_DIR=tempfile.mkdtemp())
# Processes alternate, dpp then hand-written, ROUNDS times: a shared
# machine's memory bandwidth drifts between processes, and each variant
# keeps its best median.
best = {}
for _ in range(a.rounds):
    for variants in ("dpp", "hand"):
        cmd = [exe, os.path.join(here, "kernels.dpp"), "--sizes", a.sizes, "--runs", str(a.runs),
               "--threads", str(a.threads), "--variants", variants]
        out = subprocess.run(cmd, capture_output=True, text=True, check=True, env=env).stdout
        for r in csv.DictReader(io.StringIO(out)):
            key = (r["n"], r["pipeline"], r["variant"])
            if key not in best or float(r["median_ms"]) < float(best[key]["median_ms"]):
                if key in best and best[key]["compile_ms"]:
                    r["compile_ms"] = best[key]["compile_ms"]  # the cold one, from the first round
                best[key] = r
rows = list(best.values())


def get(n, p, v):
    for r in rows:
        if r["n"] == n and r["pipeline"] == p and r["variant"] == v:
            return r
    return None


cpu = "unknown CPU"
try:
    for line in open("/proc/cpuinfo"):
        if line.startswith("model name"):
            cpu = line.split(":", 1)[1].strip()
            break
except OSError:
    pass
print(f"CPU: {cpu}, {os.cpu_count()} logical cores; {a.threads} threads; {platform.system()} {platform.release()}")
print(f"best of {a.rounds} alternating processes of the median of {a.runs} warm runs after one untimed run; "
      f"ms is the whole call (dpp_run_into: outputs "
      f"preallocated on both sides); GB/s counts each input read once and each output written once; "
      f"error is max |got - f64| / max |f64|.\n")
print("| n | pipeline | variant | ms | GB/s | peak MiB | error vs f64 | kernels | vs hand-written |")
print("|---|---|---|---|---|---|---|---|---|")
traffic = {"saxpy": 12, "sum": 4, "prefix_sum": 8, "map_scan_map": 8, "softmax": 8}
summary = []
for n in dict.fromkeys(r["n"] for r in rows):
    for p in traffic:
        hand = get(n, p, "hand-written OpenMP fused")
        for v in ("dpp fused", "dpp --no-fuse", "hand-written OpenMP fused", "hand-written OpenMP multi-pass"):
            r = get(n, p, v)
            if not r:
                continue
            ms = float(r["median_ms"])
            gbs = traffic[p] * int(n) / (ms * 1e6)
            ref = get(n, p, "hand-written OpenMP multi-pass") if v == "dpp --no-fuse" and p == "map_scan_map" else hand
            ratio = f"{ms / float(ref['median_ms']):.2f}x of {ref['variant'].split(' ', 2)[-1]}" if ref and ref is not r else ""
            print(f"| {n} | {p} | {v} | {ms:.3f} | {gbs:.1f} | {int(r['peak_bytes']) / 2**20:.1f} | "
                  f"{float(r['error']):.2e} | {r['kernels']} | {ratio} |")
        f, u = get(n, p, "dpp fused"), get(n, p, "dpp --no-fuse")
        if f and u:
            summary.append((n, p, float(u["median_ms"]) / float(f["median_ms"]),
                            int(u["peak_bytes"]) / int(f["peak_bytes"]), float(f["compile_ms"])))
print("\n| n | pipeline | --no-fuse time / fused time | --no-fuse peak / fused peak | first compile ms (cold cache; other sizes reuse the kernels: sizes are parameters) |")
print("|---|---|---|---|---|")
for n, p, t, m, c in summary:
    print(f"| {n} | {p} | {t:.2f} | {m:.2f} | {c:.0f} |")
