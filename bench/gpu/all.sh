#!/bin/bash
# Everything a GPU machine is needed for, within one ten-minute command:
# the primitive checks and benchmarks, the golden and random programs
# (bench/gpu/recheck.sh), then the renderers (bench/gpu/render.sh), each
# under its own time limit so that the bundle is always made.  Writes
# OUT_DIR/all.tgz (the logs of both, and the card's name and driver).
# usage: bench/gpu/all.sh LEXER_C OUT_DIR [COUNT] [SIZES] [RENDER_SIZES] [MRI.nii.gz]
set -uo pipefail
lexer=$1 out=$2 count=${3:-100} sizes=${4:-20,24,27,30} render_sizes=${5:-1024,2048} mri=${6:-}
work=$(mktemp -d)
timeout 330 bash bench/gpu/recheck.sh "$lexer" "$work/prims" "$count" "$sizes" >/dev/null 2>&1
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader >>"$work/prims/summary.txt" 2>&1
timeout 170 bash bench/gpu/render.sh "$lexer" "$work/render" "$render_sizes" $mri >/dev/null 2>&1
mkdir -p "$out"
tar czf "$out/all.tgz" -C "$work" prims render
rm -rf "$work"
