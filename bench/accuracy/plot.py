"""Error against time from bench/accuracy/sweep.py's JSON lines: log-log,
one curve per choice (formulation, fusion, accumulation, early-termination
tolerance) through its samples-per-voxel points; and, for a stated error,
the cheapest setting that reaches it.

usage: plot.py RESULTS.jsonl OUT.png [--target-error E]
"""
import argparse
import json
import sys
from collections import defaultdict

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

ap = argparse.ArgumentParser()
ap.add_argument("results")
ap.add_argument("out")
ap.add_argument("--target-error", type=float, default=0.02)
a = ap.parse_args()

rows = [json.loads(line) for line in open(a.results) if line.strip()]
timed = [r for r in rows if r.get("ms") is not None]
if not timed:
    sys.exit(f"{a.results}: no timed points")
curves = defaultdict(list)
for r in timed:
    label = r["method"] + ("" if r["fused"] else " --no-fuse") + (" --f64" if r["precision"] == "f64" else "")
    if r["method"] == "over":
        label += f" (et {r['et_tol']:g})"
    curves[label].append(r)

fig, ax = plt.subplots(figsize=(9, 6))
ax.set_prop_cycle(color=[plt.get_cmap("tab20")(i % 20) for i in range(len(curves))])
for label, pts in sorted(curves.items()):
    pts.sort(key=lambda r: -r["step"])  # coarse to fine
    style = "--" if "--no-fuse" in label else ":" if "--f64" in label else "-"
    ax.loglog([r["ms"] for r in pts], [r["rel_l2"] for r in pts], style, marker="o", markersize=3, label=label)
ax.axhline(a.target_error, color="gray", linewidth=0.8)
first = timed[0]
ax.set_xlabel("time per render, ms (median)")
ax.set_ylabel("relative L2 error against the float64 reference")
ax.set_title(f"dpp renderers on the CPU: {first['n']}^3 mixing layer, {first['img']}^2 image, "
             f"0.25 to 4 samples per voxel\n{first['device']}, {first['date']}, commit {first['commit']}",
             fontsize=9)
ax.grid(True, which="both", linewidth=0.3)
ax.legend(fontsize=7, ncol=2)
fig.tight_layout()
fig.savefig(a.out, dpi=120)

good = [r for r in timed if r["rel_l2"] <= a.target_error]
if good:
    best = min(good, key=lambda r: r["ms"])
    print(f"cheapest setting with relative L2 <= {a.target_error:g}: {best['method']} "
          f"({'fused' if best['fused'] else '--no-fuse'}, {best['precision']}, {best['transmittance']} transmittance, "
          f"{best['summation']} sums, et {best['et_tol']}) at step {best['step']:g} voxels: "
          f"{best['ms']:.2f} ms, error {best['rel_l2']:.3g}")
else:
    print(f"no setting reaches relative L2 {a.target_error:g}")
print(f"wrote {a.out} ({len(timed)} points, {len(curves)} curves)")
