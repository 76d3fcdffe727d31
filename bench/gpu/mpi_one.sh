#!/bin/bash
# The multi-rank renderer at one rank on one GPU, where the GPU machine has
# an MPI: dpprender-mpi built with -DDPP_MPI=ON (CUDA only, as build.sh
# builds), the procedural 512^3 volume and the MRI head at 1024x1024 on one
# rank (its bricks composite with over), each image compared with
# dpprender's over and sr on the same GPU.  Without an MPI it says so and stops (exit 0): the multi-rank code
# then runs on CPU ranks only (tests/renderers, bench/cpu/mpi_scaling.sh).
# usage: bench/gpu/mpi_one.sh LEXER_C OUT_DIR NIFTI [BUILD_DIR]
set -uo pipefail
lexer=$(realpath "$1") out=$2 nifti=$3 build=${4:-build-gpu-mpi}
mkdir -p "$out"
{
  echo "# $(date -u +%F): $(nvidia-smi --query-gpu=name --format=csv,noheader | head -1)"
  echo "mpicc: $(command -v mpicc || echo none); mpirun: $(command -v mpirun || echo none)"
  ls /usr/lib/x86_64-linux-gnu/libmpi.so* /usr/lib64/libmpi.so* /opt/*/lib/libmpi.so* 2>/dev/null || true
} >"$out/mpi_one.txt"
if ! command -v mpicc >/dev/null || ! command -v mpirun >/dev/null; then
  echo "no MPI on this machine: the one-rank GPU run is not possible here" >>"$out/mpi_one.txt"
  exit 0
fi
cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=Release -DDPP_TESTS=OFF -DCMAKE_DISABLE_FIND_PACKAGE_LLVM=ON \
      -DDPP_LEXER_C="$lexer" -DDPP_MPI=ON >"$out/mpi_build.log" 2>&1 &&
  cmake --build "$build" -j"$(nproc)" >>"$out/mpi_build.log" 2>&1 || { echo "build failed" >>"$out/mpi_one.txt"; exit 1; }
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
work=$(mktemp -d)
for scene in "--procedural 512" "--volume $nifti"; do
  name=$(echo "$scene" | tr -c 'a-z0-9\n' _)
  echo "## $scene, 1024x1024: one rank of dpprender-mpi (over: the bricks composite with it)" >>"$out/mpi_one.txt"
  timeout 120 mpirun -n 1 "$build/renderers/dpprender-mpi" $scene --size 1024x1024 --target cuda --repeat 3 \
      -o "$work/$name.mpi.png" --npy "$work/$name.mpi.npy" >>"$out/mpi_one.txt" 2>&1
  for m in over sr; do
    echo "## against dpprender --method $m on the same GPU" >>"$out/mpi_one.txt"
    timeout 120 "$build/renderers/dpprender" $scene --method "$m" --size 1024x1024 --target cuda --repeat 3 \
        -o "$work/$name.png" --npy "$work/$name.$m.npy" 2>&1 | grep -E "median|peak" >>"$out/mpi_one.txt"
    python3 -c "
import numpy as np, sys
a = np.load(sys.argv[1]).astype(np.float64); b = np.load(sys.argv[2]).astype(np.float64)
print('rel_l2 of the one-rank image against it: %.3e, max abs %.3e' % (np.linalg.norm(a - b) / np.linalg.norm(b), abs(a - b).max()))
" "$work/$name.mpi.npy" "$work/$name.$m.npy" >>"$out/mpi_one.txt" 2>&1
  done
done
rm -rf "$work"
