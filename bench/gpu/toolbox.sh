#!/bin/bash
# The toolbox (sort, filter, histogram, scatter) on a GPU machine, in one
# call of under ten minutes: builds the CUDA configuration and
# bench/gpu/toolbox (nvcc, CUB), then on --target=cuda runs the toolbox
# checks (bench/gpu/toolbox --check), the examples against NumPy (the
# toolbox's among them), COUNT random programs against the interpreter,
# the benchmarks against CUB at SIZES, and PyTorch's on the same inputs.
# Each step has its own time limit, and OUT_DIR/toolbox.tgz is rewritten
# after each, so a call cut short still brings back what was done.
# usage: bench/gpu/toolbox.sh LEXER_C OUT_DIR [COUNT] [SIZES]
set -uo pipefail
lexer=$(realpath "$1") out=$2 count=${3:-60} sizes=${4:-20,24,28}
work=$(mktemp -d)
log=$work/toolbox
mkdir -p "$log" "$out"
bundle() { tar czf "$out/toolbox.tgz" -C "$work" toolbox; }
note() { echo "$1" | tee -a "$log/summary.txt"; bundle; }
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader >"$log/gpu.txt" 2>&1
note "commit $(git rev-parse HEAD 2>/dev/null || echo unknown); $(date -u +%F); $(cat "$log/gpu.txt")"
build=build-gpu
{ cmake -S . -B $build -DCMAKE_BUILD_TYPE=Release -DDPP_TESTS=OFF -DCMAKE_DISABLE_FIND_PACKAGE_LLVM=ON \
        -DDPP_LEXER_C="$lexer" && timeout 120 cmake --build $build -j"$(nproc)"; } >"$log/build.log" 2>&1 ||
    { note "build failed: $(tail -5 "$log/build.log")"; exit 1; }
nvcc=${NVCC:-$(command -v nvcc || echo /usr/local/cuda/bin/nvcc)}
timeout 70 "$nvcc" -O3 -arch=sm_90 -std=c++17 -Iruntime/include bench/gpu/toolbox.cu -o $build/toolbox \
    $build/runtime/libdpp_runtime.a $build/compiler/libdpp_compiler.a $build/dsl/libdpp_dsl.a -ldl -lpthread -lm \
    >>"$log/build.log" 2>&1 || note "toolbox.cu did not build: $(tail -5 "$log/build.log")"
dppc=$PWD/$build/tools/dppc/dppc
export DPP_CACHE_DIR=$PWD/$build/kernel-cache DPP_TEST_TARGET=cuda
note "built: $("$dppc" --version | tail -1)"
if [ -x $build/toolbox ]; then
  timeout 40 $build/toolbox bench/gpu/toolbox.dpp --check >"$log/check.csv" 2>&1
  note "toolbox checks: $(grep -c ',ok,' "$log/check.csv") ok, $(grep -c WRONG "$log/check.csv") wrong; $(grep -v '^check' "$log/check.csv" | tail -2 | tr '\n' ' ')"
fi
if [ -x $build/toolbox ]; then
  timeout 100 $build/toolbox bench/gpu/toolbox.dpp --sizes "$sizes" --runs 10 >"$log/toolbox.csv" 2>&1
  note "benchmarks: $(grep -c ',dpp,' "$log/toolbox.csv") dpp rows, $(grep -c ',cub,' "$log/toolbox.csv") CUB rows"
fi
timeout 60 python3 tests/examples/check_examples.py "$dppc" dsl/examples >"$log/examples.log" 2>&1
note "examples on cuda: $(tail -1 "$log/examples.log")"
timeout 40 python3 tests/compiler/random_programs.py "$dppc" "$count" 2026 >"$log/random.log" 2>&1
note "random programs ($count, seed 2026, interpreter vs cuda): $(tail -1 "$log/random.log")"
timeout 50 python3 bench/gpu/toolbox_torch.py --sizes "$sizes" --runs 10 >"$log/torch.csv" 2>&1
note "pytorch: $(grep -c ',torch' "$log/torch.csv") rows; $(head -1 "$log/torch.csv")"
