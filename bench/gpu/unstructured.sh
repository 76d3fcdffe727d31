#!/bin/bash
# The unstructured renderer on a GPU: dpprender --tetrahedralize (the
# procedural mixing layer's cells split into six tetrahedra each, made on
# the device) at 64^3 (1.5M tetrahedra, 512x512, a warm-up that also
# compiles the kernels) and 128^3 (12.3M tetrahedra, 1024x1024), with the
# kernel time, the tiles and the peak device memory against mesh + image;
# and the structured sr render of the same volume and camera for the
# difference between trilinear and per-tetrahedron linear interpolation.
# Uses BUILD_DIR's dpprender (bench/gpu/iso.sh builds it).  Writes
# OUT_DIR/unstructured.log, and the images as .npy.
# usage: bench/gpu/unstructured.sh BUILD_DIR OUT_DIR
set -uo pipefail
build=$1 out=$2
mkdir -p "$out"
log=$out/unstructured.log
{ nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader 2>&1
  echo "commit $(git rev-parse HEAD 2>/dev/null || echo unknown); $(date -u +%F)"; } >"$log"
export DPP_CACHE_DIR=$PWD/$build/kernel-cache
r=$build/renderers/dpprender
for spec in "64 512x512" "128 1024x1024"; do
  set -- $spec
  echo "== dpprender --tetrahedralize --procedural $1 --size $2 --target cuda" >>"$log"
  timeout 150 "$r" --tetrahedralize --procedural "$1" --size "$2" --target cuda -o "$out/tets_$1.png" \
      --npy "$out/tets_$1.npy" >>"$log" 2>&1
  echo "[exit $?]" >>"$log"
  echo "== dpprender --procedural $1 --size $2 --method sr --target cuda" >>"$log"
  timeout 60 "$r" --procedural "$1" --size "$2" --method sr --target cuda -o "$out/sr_$1.png" \
      --npy "$out/sr_$1.npy" >>"$log" 2>&1
  echo "[exit $?]" >>"$log"
done
python3 - "$out" >>"$log" 2>&1 <<'PY'
import sys, numpy as np
d = sys.argv[1]
for n in (64, 128):
    try:
        a, b = np.load(f"{d}/tets_{n}.npy"), np.load(f"{d}/sr_{n}.npy")
        e = np.abs(a - b)
        print(f"{n}^3: |tetrahedra - trilinear| max {e.max():.4g}, mean {e.mean():.4g} (image max {b.max():.4g})")
    except Exception as x:
        print(f"{n}^3: no comparison: {x}")
PY
rm -f "$out"/*_128.npy
cat "$log"
