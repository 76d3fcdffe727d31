#!/bin/bash
# Speed of dpp's GPU primitives against CUB and Thrust, in one call: builds
# (bench/gpu/build.sh) and runs bench/gpu/prims on sizes 2^20 to 2^30,
# writing CSV to OUT_DIR/prims.csv.
# usage: bench/gpu/prims.sh LEXER_C OUT_DIR [SIZES] [RUNS]
set -euo pipefail
lexer=$1 out=$2 sizes=${3:-20,22,24,26,28,30} runs=${4:-20}
mkdir -p "$out"
[ -x build-gpu/prims ] || bench/gpu/build.sh "$lexer" build-gpu >"$out/build.log" 2>&1
export DPP_CACHE_DIR=$PWD/build-gpu/kernel-cache
nvidia-smi --query-gpu=name,driver_version,clocks.max.sm,clocks.max.mem --format=csv,noheader >"$out/gpu.txt" 2>&1 || true
build-gpu/prims bench/gpu/prims.dpp --sizes "$sizes" --runs "$runs" | tee "$out/prims.csv"
