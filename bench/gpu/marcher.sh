#!/bin/bash
# dpp's fused renderers against a hand-written CUDA ray marcher on the same
# GPU (bench/gpu/marcher.cu: one thread a ray, front to back, the same
# samples, skipping and early termination), in one call: builds
# (bench/gpu/build.sh) if needed; for each volume and image size, dpprender
# renders the procedural volume with over, sr and aor (the kernel time a
# median of RUNS more renders) and writes the scene, the marcher renders
# the scene (median of RUNS), and the images are compared (relative L2 of
# the marcher's image from each of dpp's).  Writes OUT_DIR/marcher.log.
# usage: bench/gpu/marcher.sh LEXER_C OUT_DIR [SIZES] [IMAGES] [RUNS]
set -uo pipefail
lexer=$1 out=$2 sizes=${3:-512,1024,2048} images=${4:-512x512,1024x1024} runs=${5:-10}
mkdir -p "$out"
[ -x build-gpu/marcher ] || bench/gpu/build.sh "$lexer" build-gpu >"$out/build.log" 2>&1 ||
  { tail -30 "$out/build.log"; exit 1; }
export DPP_CACHE_DIR=$PWD/build-gpu/kernel-cache
r=build-gpu/renderers/dpprender
log=$out/marcher.log
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader >"$log" 2>&1 || true
echo "commit $(git rev-parse HEAD 2>/dev/null || echo unknown); $(date -u +%F)" >>"$log"
scene=$(mktemp -d)
for n in ${sizes//,/ }; do
  for im in ${images//,/ }; do
    echo "== procedural $n, $im" >>"$log"
    $r --procedural "$n" --size "$im" --method over --target cuda --repeat "$runs" --scene "$scene" \
       -o "$scene/over.png" --npy "$scene/over.npy" >>"$log" 2>&1
    for m in sr aor; do
      $r --procedural "$n" --size "$im" --method "$m" --target cuda --repeat "$runs" -o "$scene/$m.png" \
         --npy "$scene/$m.npy" >>"$log" 2>&1
    done
    build-gpu/marcher "$scene" "$scene/marcher.npy" "$runs" >>"$log" 2>&1
    python3 - "$scene" >>"$log" 2>&1 <<'EOF'
import sys
import numpy as np
d = sys.argv[1]
m = np.load(d + "/marcher.npy")
for name in ("over", "sr", "aor"):
    try:
        a = np.load(f"{d}/{name}.npy")
        print(f"marcher image vs dpp {name}: relative L2 {np.linalg.norm(m - a) / np.linalg.norm(a):.3e}, "
              f"largest difference {np.abs(m - a).max():.3e}")
    except OSError:
        print(f"dpp {name}: no image")
EOF
    rm -f "$scene"/*.npy
  done
done
rm -rf "$scene"
grep -E "^==|median|marcher|relative|error" "$log"
