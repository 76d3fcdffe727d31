#!/bin/bash
# The occupancy grid on a GPU against one read of its volume: dpprender
# makes the grid of bricks of 8^3 (render.dpp's occupancy entry) for the
# procedural volume at each size and prints its time; PyTorch, where it is
# installed, times one read of a u8 volume of the same size (torch.amax,
# the median of 5 after one untimed) on the same GPU.  Builds the CUDA
# configuration (common.sh's ensure_build) if needed.
# usage: bench/gpu/grid.sh LEXER_C OUT_DIR [SIZES]
set -uo pipefail
lexer=$(realpath "$1") out=$2 sizes=${3:-1024,2048}
mkdir -p "$out"
. bench/gpu/common.sh
ensure_build "$lexer" build-gpu renderers/dpprender 240 "$out/build.log" "$out/grid.log" || exit 1
export DPP_CACHE_DIR=$PWD/build-gpu/kernel-cache
gpu_header "$out/grid.log"
for n in ${sizes//,/ }; do
  echo "== procedural $n, bricks of 8" >>"$out/grid.log"
  build-gpu/renderers/dpprender --procedural "$n" --brick 8 --size 64x64 --method sr --target cuda \
    -o "$out/grid$n.png" >>"$out/grid.log" 2>&1
  echo "exit $?" >>"$out/grid.log"
  python3 - "$n" >>"$out/grid.log" 2>&1 <<'PY'
import sys, time
try:
    import torch
except ImportError:
    print("no torch: no device read measured")
    sys.exit(0)
n = int(sys.argv[1])
x = torch.randint(0, 255, (n, n, n), dtype=torch.uint8, device="cuda")
times = []
for i in range(6):
    torch.cuda.synchronize()
    t0 = time.perf_counter()
    m = torch.amax(x)
    torch.cuda.synchronize()
    if i:
        times.append((time.perf_counter() - t0) * 1e3)
times.sort()
print(f"device read of {n}^3 u8 ({x.numel()} bytes, torch.amax): {times[len(times) // 2]:.3f} ms, "
      f"{x.numel() / times[len(times) // 2] / 1e6:.1f} GB/s")
PY
done
