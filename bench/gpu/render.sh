#!/bin/bash
# The renderers on a GPU, in one call: builds the CUDA configuration
# (bench/gpu/build.sh), then renders the procedural mixing layer at each
# size with every formulation at 512^2 and 1024^2, fused and --no-fuse
# (each in one process, so an out-of-memory render is followed by the
# next), printing time, kernel time, launches, peak device memory and the
# fall in the GPU's free memory; the MRI head, if given; then sr and over
# at the largest size up to 1024^3 in float64 (--f64).  Logs and a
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
# what float64 costs on the GPU: the largest size up to 1024^3 again, compiled
# in float64 (after the MRI head, which is quicker)
n=${sizes##*,}
[ "$n" -gt 1024 ] && n=1024
echo "== procedural $n float64" >>"$out/render.log"
$r --procedural "$n" --size 1024x1024 --method sr,over --target cuda --f64 -o "$out/img/f64_${n}.png" \
   >>"$out/render.log" 2>&1
echo "exit $?" >>"$out/render.log"
grep -E "^==|on .*: [0-9]+x|error|exit" "$out/render.log" | head -200
