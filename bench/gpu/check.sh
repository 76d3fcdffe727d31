#!/bin/bash
# Correctness of the CUDA target on a GPU machine, in one call: builds the
# CUDA configuration (bench/gpu/build.sh), then runs, each on --target=cuda:
#   - the examples against their independent NumPy checks (fused and --no-fuse),
#   - the golden programs against their .out files (made on a CPU machine),
#   - the renderers against the NumPy marcher and a slab's closed form,
#   - COUNT random programs against the interpreter rebuilt here,
#   - the primitive checks: sizes 0, 1, 1023, 2^20+17, 2^28, and a 2^30
#     matrix-product scan repeated 50 times, bit-exact against the host.
# Writes a summary and the logs to OUT_DIR.
# usage: bench/gpu/check.sh LEXER_C OUT_DIR [COUNT]
set -uo pipefail
lexer=$1 out=$2 count=${3:-1000}
mkdir -p "$out"
bench/gpu/build.sh "$lexer" build-gpu >"$out/build.log" 2>&1 || { cat "$out/build.log"; exit 1; }
dppc=$PWD/build-gpu/tools/dppc/dppc
export DPP_CACHE_DIR=$PWD/build-gpu/kernel-cache DPP_TEST_TARGET=cuda DPP_GOLDEN_TARGETS=cuda
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader >"$out/gpu.txt" 2>&1
status=0
summary() { echo "$1" | tee -a "$out/summary.txt"; }
summary "commit $(git rev-parse HEAD 2>/dev/null || echo unknown); $(date -u +%F); $("$dppc" --version | tail -1)"

python3 tests/examples/check_examples.py "$dppc" dsl/examples >"$out/examples.log" 2>&1 || status=1
summary "examples: $(tail -1 "$out/examples.log")"

golden=$(bench/gpu/golden.sh "$dppc" "$out/golden.log") || status=1
summary "$golden"

python3 tests/renderers/check_renderers.py "$dppc" renderers/render.dpp >"$out/renderers.log" 2>&1 || status=1
summary "renderers: $(tail -1 "$out/renderers.log")"

python3 tests/renderers/check_skipping.py "$dppc" renderers/render.dpp >"$out/skipping.log" 2>&1 || status=1
summary "skipping: $(tail -1 "$out/skipping.log"); $(grep '^ball' "$out/skipping.log")"

python3 tests/accuracy/renderers.py "$dppc" renderers/render.dpp >"$out/accuracy.log" 2>&1 || status=1
summary "accuracy (renderers' hard cases): $(tail -1 "$out/accuracy.log")"

python3 tests/compiler/random_programs.py "$dppc" "$count" 2026 >"$out/random.log" 2>&1 || status=1
summary "random programs ($count, seed 2026, interpreter vs cuda fused, one in four also --no-fuse): $(tail -1 "$out/random.log")"

if [ -x build-gpu/renderers/dpprender ]; then
  for m in sr over; do
    build-gpu/renderers/dpprender --procedural 256 --size 512x512 --target cuda --method $m \
      -o "$out/procedural_$m.png" >>"$out/dpprender.log" 2>&1 || status=1
  done
  summary "dpprender: $(grep -c wrote "$out/dpprender.log") renders written; $(grep ' on ' "$out/dpprender.log" | head -2 | tr '\n' ' ')"
fi

build-gpu/prims bench/gpu/prims.dpp --check >"$out/prims_check.log" 2>&1 || status=1
summary "primitive checks: $(grep -c ',exact\|,ok' "$out/prims_check.log") passed; $(grep -c 'WRONG' "$out/prims_check.log") wrong; $(grep matscan "$out/prims_check.log" | cut -d, -f4)"
exit $status
