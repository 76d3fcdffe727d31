#!/bin/bash
# Everything a GPU machine is needed for, within one ten-minute command:
# the primitive checks and benchmarks, the golden and random programs
# (bench/gpu/recheck.sh), then the renderers (bench/gpu/render.sh), each
# under its own time limit so that the bundles are always made.  Writes
# OUT_DIR/prims.tgz (recheck.sh's logs, and the card's name and driver) as
# soon as it ends, so that a call cut short still brings it back, then
# OUT_DIR/render.tgz.
# usage: bench/gpu/all.sh LEXER_C OUT_DIR [COUNT] [SIZES] [RENDER_SIZES] [MRI.nii.gz]
set -uo pipefail
lexer=$1 out=$2 count=${3:-100} sizes=${4:-20,24,27,30} render_sizes=${5:-1024,2048} mri=${6:-}
work=$(mktemp -d)
timeout 330 bash bench/gpu/recheck.sh "$lexer" "$work/prims" "$count" "$sizes" >/dev/null 2>&1
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader >>"$work/prims/summary.txt" 2>&1
mkdir -p "$out"
tar czf "$out/prims.tgz" -C "$work" prims
timeout 170 bash bench/gpu/render.sh "$lexer" "$work/render" "$render_sizes" $mri >/dev/null 2>&1
tar czf "$out/render.tgz" -C "$work" render
rm -rf "$work"
