#!/bin/bash
# dpp from Python on a GPU machine: builds the CUDA configuration (its
# libdpp.so) if BUILD_DIR lacks it, runs the binding's GPU tests
# (python/tests/test_cuda.py: PyTorch, CuPy and JAX arrays in and out,
# checked by pointer), then times the pipelines of bench/gpu/python_vs_c.dpp
# through the C API (bench/gpu/python_vs_c.c) and through Python on PyTorch
# tensors (bench/gpu/python_vs_c.py) at 2^28 and 2^10 elements.  Writes
# OUT_DIR/python.log and the CSVs.
# usage: bench/gpu/python.sh LEXER_C OUT_DIR [BUILD_DIR] [RUNS]
set -uo pipefail
lexer=$(realpath "$1") out=$2 build=${3:-build-gpu} runs=${4:-50}
mkdir -p "$out"
log=$out/python.log
. bench/gpu/common.sh
gpu_header "$log"
ensure_build "$lexer" "$build" runtime/libdpp.so 150 "$out/python_build.log" "$log" || exit 1
cc -O2 -std=c11 -D_POSIX_C_SOURCE=200809L -Iruntime/include bench/gpu/python_vs_c.c -o "$build/python_vs_c" \
   "$build/runtime/libdpp.so" -Wl,-rpath,"$PWD/$build/runtime" -lm >>"$log" 2>&1 || echo "python_vs_c did not build" >>"$log"
export DPP_CACHE_DIR=$PWD/$build/kernel-cache DPP_LIBRARY=$PWD/$build/runtime/libdpp.so PYTHONPATH=$PWD/python
export PYTHONUNBUFFERED=1
echo "== python/tests/test_cuda.py" >>"$log"
timeout 150 python3 -m pytest -q -p no:cacheprovider python/tests/test_cuda.py >>"$log" 2>&1
echo "[exit $?]" >>"$log"
for k in 28 10; do
  echo "== 2^$k elements: C API, then Python" >>"$log"
  timeout 60 "$build/python_vs_c" bench/gpu/python_vs_c.dpp $k "$runs" >"$out/c_$k.csv" 2>>"$log"
  echo "[exit $?]" >>"$log"
  cat "$out/c_$k.csv" >>"$log"
  timeout 90 python3 bench/gpu/python_vs_c.py bench/gpu/python_vs_c.dpp $k "$runs" "$out/c_$k.csv" \
      >"$out/python_$k.csv" 2>>"$log"
  echo "[exit $?]" >>"$log"
  cat "$out/python_$k.csv" >>"$log"
done
cat "$log"
