#!/bin/bash
# Isosurfaces on the GPU: dppiso (meshes/isosurface.dpp) on the procedural
# mixing layer made on the device (512^3 and 1024^3, value 127.5) and on the
# MRI head (NIfTI, value 100.5), each the median kernel time of RUNS more
# extractions, with the peak device memory against the volume and the mesh
# (the kernel time excludes the volume's making and the copies back; the
# run time includes them).  Builds the CUDA
# configuration (dppc, dppiso) if BUILD_DIR lacks dppiso.  Writes
# OUT_DIR/iso.log, rewritten after each step, so a call cut short keeps
# what was done.
# usage: bench/gpu/iso.sh LEXER_C OUT_DIR [NIFTI] [RUNS] [BUILD_DIR]
set -uo pipefail
lexer=$(realpath "$1") out=$2 nifti=${3:-} runs=${4:-10} build=${5:-build-gpu}
mkdir -p "$out"
log=$out/iso.log
. bench/gpu/common.sh
gpu_header "$log"
ensure_build "$lexer" "$build" meshes/dppiso 150 "$out/iso_build.log" "$log" || exit 1
export DPP_CACHE_DIR=$PWD/$build/kernel-cache
iso=$build/meshes/dppiso
for n in 512 1024; do
  echo "== procedural $n, value 127.5, cuda" >>"$log"
  timeout 120 "$iso" --procedural $n --value 127.5 --target cuda --repeat "$runs" --no-write >>"$log" 2>&1
  echo "[exit $?]" >>"$log"
done
if [ -n "$nifti" ] && [ -f "$nifti" ]; then
  echo "== $nifti, value 100.5, cuda" >>"$log"
  timeout 60 "$iso" --volume "$nifti" --value 100.5 --target cuda --repeat "$runs" --no-write >>"$log" 2>&1
  echo "[exit $?]" >>"$log"
fi
cat "$log"
