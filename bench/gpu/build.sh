#!/bin/bash
# Builds the CUDA configuration on a GPU machine that has CMake, a C
# compiler and the CUDA Toolkit but no re2c, LLVM or cmocka: the lexer is
# one generated elsewhere (by re2c, as any build with re2c makes it in
# build/dsl/lexer.c) and carried along; the CPU target and the tests are
# left out.  Also builds bench/gpu/prims (nvcc, CUB and Thrust) and the
# hand-written ray marcher bench/gpu/marcher.
# usage: bench/gpu/build.sh LEXER_C [BUILD_DIR]
set -euo pipefail
lexer=$(realpath "$1")
build=${2:-build-gpu}
cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=Release -DDPP_TESTS=OFF -DCMAKE_DISABLE_FIND_PACKAGE_LLVM=ON \
      -DDPP_LEXER_C="$lexer" >"$build.cmake.log"
cmake --build "$build" -j"$(nproc)" >"$build.build.log" 2>&1 || { cat "$build.build.log"; exit 1; }
nvcc=${NVCC:-$(command -v nvcc || echo /usr/local/cuda/bin/nvcc)}
"$nvcc" -O3 -arch=sm_90 -std=c++17 -Iruntime/include bench/gpu/prims.cu -o "$build/prims" \
        "$build/runtime/libdpp_runtime.a" "$build/compiler/libdpp_compiler.a" "$build/dsl/libdpp_dsl.a" \
        -ldl -lpthread -lm
"$nvcc" -O3 -arch=sm_90 -std=c++17 -Iruntime/include -Ibench/gpu bench/gpu/marcher.cu -o "$build/marcher" \
        "$build/runtime/libdpp_runtime.a" -ldl -lpthread -lm
"$build/tools/dppc/dppc" --version
