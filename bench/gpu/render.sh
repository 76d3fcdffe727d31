#!/bin/bash
# The renderers on a GPU, in one call: builds the CUDA configuration
# (bench/gpu/build.sh), then renders the procedural mixing layer at each
# size with every formulation at 512^2 and 1024^2, fused and --no-fuse
# (each in one process, so an out-of-memory render is followed by the
# next), printing time, kernel time, launches, peak device memory and the
# fall in the GPU's free memory; the MRI head, if given; then sr at the
# largest size up to 1024^3 in float32 and float64 (--f64; the relative L2
# between them in the log) and over in float64.  Logs and a
# few images go to OUT_DIR.
# usage: bench/gpu/render.sh LEXER_C OUT_DIR [SIZES] [MRI.nii.gz]
set -uo pipefail
lexer=$1 out=$2 sizes=${3:-128,256,512,1024} mri=${4:-}
mkdir -p "$out"
[ -x build-gpu/renderers/dpprender ] || bench/gpu/build.sh "$lexer" build-gpu >"$out/build.log" 2>&1 ||
  { cat "$out/build.log"; exit 1; }
export DPP_CACHE_DIR=$PWD/build-gpu/kernel-cache
r=build-gpu/renderers/dpprender
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader >"$out/gpu.txt" 2>&1 || true
echo "commit $(git rev-parse HEAD 2>/dev/null || echo unknown); $(date -u +%F)" >>"$out/gpu.txt"
for n in ${sizes//,/ }; do
  for fuse in "" --no-fuse; do
    echo "== procedural $n ${fuse:-fused}" >>"$out/render.log"
    $r --procedural "$n" --size 512x512,1024x1024 --method sr,tsr,aor,over --target cuda $fuse \
       -o "$out/img/mixing${n}${fuse}.png" >>"$out/render.log" 2>&1
    echo "exit $?" >>"$out/render.log"
  done
done
# skipping and early termination, counted, at 512^3 with an opaque preset
for skip in "" --no-skip; do
  echo "== procedural 512 counted ${skip:-skipping}" >>"$out/render.log"
  $r --procedural 512 --size 512x512 --method sr,over --density 8 --count-samples --target cuda $skip \
     -o "$out/img/counted${skip}.png" >>"$out/render.log" 2>&1
  echo "exit $?" >>"$out/render.log"
done
if [ -n "$mri" ]; then
  echo "== MRI $mri" >>"$out/render.log"
  $r --volume "$mri" --tf mri --size 1024x1024 --method sr,over --target cuda -o "$out/img/mri.png" >>"$out/render.log" 2>&1
  echo "exit $?" >>"$out/render.log"
  $r --volume "$mri" --tf mri --size 1024x1024 --method sr --texture --target cuda -o "$out/img/mri_texture.png" \
     --npy "$out/mri_texture.npy" >>"$out/render.log" 2>&1
  $r --volume "$mri" --tf mri --size 1024x1024 --method sr --target cuda -o "$out/img/mri_sr.png" \
     --npy "$out/mri_sr.npy" >>"$out/render.log" 2>&1
fi
# what float64 costs on the GPU, and float32's error against it: sr at the
# largest size up to 1024^3 in float32 and compiled in float64, over in
# float64 (after the MRI head, which is quicker)
n=${sizes##*,}
[ "$n" -gt 1024 ] && n=1024
echo "== procedural $n float64" >>"$out/render.log"
for prec in f32 f64; do
  $r --procedural "$n" --size 1024x1024 --method sr --target cuda $([ $prec = f64 ] && echo --f64) \
     -o "$out/img/${prec}_${n}_sr_1024x1024.png" --npy "$out/${prec}_${n}_sr.npy" >>"$out/render.log" 2>&1
  echo "exit $?" >>"$out/render.log"
done
$r --procedural "$n" --size 1024x1024 --method over --target cuda --f64 -o "$out/img/f64_${n}_over_1024x1024.png" \
   >>"$out/render.log" 2>&1
echo "exit $?" >>"$out/render.log"
python3 - "$out/f32_${n}_sr.npy" "$out/f64_${n}_sr.npy" >>"$out/render.log" 2>&1 <<'EOF'
import sys
import numpy as np
a, ref = np.load(sys.argv[1]), np.load(sys.argv[2])
print(f"sr float32 vs float64: relative L2 {np.linalg.norm(a - ref) / np.linalg.norm(ref):.3e}, "
      f"largest difference {np.abs(a - ref).max():.3e}")
EOF
rm -f "$out/f32_${n}_sr.npy" "$out/f64_${n}_sr.npy"
grep -E "^==|on .*: [0-9]+x|error|exit|vs float64" "$out/render.log" | head -200
