#!/bin/bash
# The scan and reduce kernels' shape against CUB, in one call: builds
# (bench/gpu/build.sh) if needed, then runs bench/gpu/prims on the copy, the
# i32/f32 scans and reduces, map-scan-map and the tuple operator (--only
# copy,plain,tuple) once for each shape: items a thread, threads a block and
# the look-back's sleep in nanoseconds (dpp_options.cuda_items, cuda_threads,
# cuda_backoff_ns).  The first shape is the default; the others include
# CUB's own choice for 4-byte scans on sm_90 (128 threads of 24 items, a
# look-back that sleeps between looks).  Each shape's CSV
# (tune_ITEMS_THREADS_BACKOFF.csv), prims' messages (tune.log) and the card
# (gpu.txt) are bundled in OUT_DIR/tune.tgz; OUT_DIR/tune.md has dpp's speed
# over CUB's for each shape (bench/gpu/ratios.py), written as each is made.
# usage: bench/gpu/tune.sh LEXER_C OUT_DIR [SIZES] [SHAPES]
#   SHAPES: ITEMS:THREADS:BACKOFF,... (default below)
set -uo pipefail
lexer=$1 out=$2 sizes=${3:-24,30}
shapes=${4:-16:256:0,24:128:0,24:128:600,16:128:0,24:256:0,32:256:0,16:256:300}
mkdir -p "$out"
work=$(mktemp -d)
[ -x build-gpu/prims ] || timeout 150 bench/gpu/build.sh "$lexer" build-gpu >"$out/build.log" 2>&1 ||
  { tail -30 "$out/build.log"; exit 1; }
export DPP_CACHE_DIR=$PWD/build-gpu/kernel-cache
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader >"$work/gpu.txt" 2>&1 || true
echo "$(date -u +%F); $(build-gpu/tools/dppc/dppc --version | tail -1)" >>"$work/gpu.txt"
: >"$out/tune.md"
for shape in ${shapes//,/ }; do
  IFS=: read -r items threads backoff <<<"$shape"
  csv="$work/tune_${items}_${threads}_${backoff}.csv"
  echo "== $shape" >>"$work/tune.log"
  timeout 120 build-gpu/prims bench/gpu/prims.dpp --sizes "$sizes" --runs 20 --only copy,plain,tuple \
    --items "$items" --threads "$threads" --backoff "$backoff" >"$csv" 2>>"$work/tune.log"
  echo "exit $?" >>"$work/tune.log"
  { echo "## $items items, $threads threads, look-back sleep $backoff ns"; echo
    python3 bench/gpu/ratios.py "$csv" 2>&1; echo; } >>"$out/tune.md"
done
tar czf "$out/tune.tgz" -C "$work" .
rm -rf "$work"
cat "$out/tune.md"
