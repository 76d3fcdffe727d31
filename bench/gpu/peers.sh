#!/bin/bash
# dpp's renderers against the paper's PyTorch formulations (SR, TSR, AoR,
# torch.compile SR) and JAX (an AoR fori_loop, an associative_scan with the
# over operator) on one GPU, in one run: for each scene (the procedural
# volume at N^3 made by dpprender, the MRI head), dpprender writes the scene
# and its float64 sr render (the reference), renders sr, over and aor fused
# (kernel time, the median of RUNS more), then bench/gpu/render_peers.py
# renders the same scene with each peer and compares its image.  Builds the
# CUDA configuration if BUILD_DIR lacks dpprender.  OUT_DIR/peers.jsonl
# (one object a measurement; dpp's rows are parsed from dpprender's log by
# render_peers_dpp below) and OUT_DIR/peers.log, rewritten after each step.
# usage: bench/gpu/peers.sh LEXER_C OUT_DIR [NIFTI] [N] [SIZES] [RUNS] [BUILD_DIR]
#   SIZES: image sizes, e.g. 512x512,1024x1024
set -uo pipefail
lexer=$(realpath "$1") out=$2 nifti=${3:-} n=${4:-1024} sizes=${5:-512x512,1024x1024} runs=${6:-3}
build=${7:-build-gpu}
mkdir -p "$out"
log=$out/peers.log jsonl=$out/peers.jsonl
. bench/gpu/common.sh
gpu_header "$log"
python3 -c "import torch, jax; print('torch', torch.__version__, 'jax', jax.__version__)" 2>&1 | tail -1 >>"$log"
: >"$jsonl"
ensure_build "$lexer" "$build" renderers/dpprender 200 "$out/peers_build.log" "$log" || exit 1
export DPP_CACHE_DIR=$PWD/$build/kernel-cache
render=$build/renderers/dpprender
target=${DEVICE:-cuda} # DEVICE=cpu: the same steps on the CPU (a check of this script)
gpu=$(nvidia-smi --query-gpu=name --format=csv,noheader 2>/dev/null | head -1)
[ "$target" = cpu ] && gpu=cpu
work=$(mktemp -d)
# dpp's row from dpprender's log: the median kernel time and the peak
dpp_row() { # scene label, img, method, log file, ref, image
  python3 - "$@" <<'EOF' >>"$jsonl"
import json, re, sys, datetime
import numpy as np
label, img, method, logf, ref, npy, target, device = sys.argv[1:9]
log = open(logf).read()
ms = re.search(r"kernels ([0-9.]+) ms, the median", log)
peak = re.search(r"peak ([0-9]+) bytes", log)
r = np.load(ref).astype(np.float64)
a = np.load(npy).astype(np.float64)
print(json.dumps(dict(bench="render", tool="dpp", method=method, fused=True, target=target, device=device, scene=label, img=img,
                      ms=float(ms.group(1)) if ms else None, peak_bytes=int(peak.group(1)) if peak else None,
                      rel_l2=float(np.linalg.norm(a - r) / np.linalg.norm(r)), date=datetime.date.today().isoformat())))
EOF
}
scenes=("procedural_$n:--procedural $n")
[ -n "$nifti" ] && [ -f "$nifti" ] && scenes+=("mri_head:--volume $nifti")
for entry in "${scenes[@]}"; do
  label=${entry%%:*} vol=${entry#*:}
  for size in ${sizes//,/ }; do
    dir=$work/${label}_$size
    echo "== $label $size: reference (--f64) and scene" >>"$log"
    timeout 120 "$render" $vol --size "$size" --method sr --f64 --target "$target" --scene "$dir" \
        --npy "$work/ref.npy" -o "$work/ref.png" >>"$log" 2>&1
    echo "[exit $?]" >>"$log"
    for m in sr over aor; do
      timeout 120 "$render" $vol --size "$size" --method $m --target "$target" --repeat "$runs" \
          --npy "$work/dpp.npy" -o "$work/dpp.png" >"$work/dpp.log" 2>&1
      echo "-- dpp $m: exit $?" >>"$log"; grep -E "median|peak" "$work/dpp.log" >>"$log"
      dpp_row "$label" "$size" "$m" "$work/dpp.log" "$work/ref.npy" "$work/dpp.npy" "$target" "$gpu" 2>>"$log"
    done
    echo "-- peers" >>"$log"
    timeout 300 python3 bench/gpu/render_peers.py "$dir" --ref "$work/ref.npy" --repeat "$runs" --label "$label" \
        --device "$target" \
        >>"$jsonl" 2>>"$log"
    echo "[peers exit $?]" >>"$log"
    rm -rf "$dir"
  done
done
rm -rf "$work"
