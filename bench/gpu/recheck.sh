#!/bin/bash
# After a change to the CUDA kernels, in about five minutes: builds, runs the
# primitive checks, the primitive benchmarks at 2^24 to 2^30, the golden
# programs and COUNT random programs on the GPU, writing each result to
# OUT_DIR as soon as it is made (so a call cut short still reports).
# COUNT 0 leaves out the golden and random programs (the quickest check of
# the primitives); SIZES are the benchmark's log2 sizes.
# usage: bench/gpu/recheck.sh LEXER_C OUT_DIR [COUNT] [SIZES]
set -uo pipefail
lexer=$1 out=$2 count=${3:-100} sizes=${4:-24,26,28,30}
mkdir -p "$out"
timeout 150 bench/gpu/build.sh "$lexer" build-gpu >"$out/build.log" 2>&1 || { tail -30 "$out/build.log"; exit 1; }
dppc=$PWD/build-gpu/tools/dppc/dppc
export DPP_CACHE_DIR=$PWD/build-gpu/kernel-cache DPP_TEST_TARGET=cuda DPP_GOLDEN_TARGETS=cuda
echo "$(date -u +%F); $("$dppc" --version | tail -1)" >"$out/summary.txt"
timeout 90 build-gpu/prims bench/gpu/prims.dpp --check >"$out/prims_check.csv" 2>&1
echo "primitive checks: $(grep -c ',exact\|,ok' "$out/prims_check.csv") passed, $(grep -c WRONG "$out/prims_check.csv") wrong; $(grep matscan "$out/prims_check.csv" | cut -d, -f4)" >>"$out/summary.txt"
timeout 150 build-gpu/prims bench/gpu/prims.dpp --sizes "$sizes" --runs 20 >"$out/prims.csv" 2>&1
if [ "$count" -gt 0 ]; then
  bench/gpu/golden.sh "$dppc" "$out/golden.log" >>"$out/summary.txt"
  timeout 90 python3 tests/compiler/random_programs.py "$dppc" "$count" 2026 >"$out/random.log" 2>&1
  echo "random programs ($count, seed 2026): $(tail -1 "$out/random.log")" >>"$out/summary.txt"
fi
cat "$out/summary.txt"
