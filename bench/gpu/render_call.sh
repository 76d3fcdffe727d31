#!/bin/bash
# One GPU call of the render comparisons, under ten minutes: dpp against
# the hand-written marcher at 1024^3 (bench/gpu/marcher.sh, which builds),
# the occupancy grid at 1024^3 and 2048^3 against a read of the volume
# (bench/gpu/grid.sh), then against PyTorch and JAX (bench/gpu/peers.sh) on the procedural 1024^3
# volume and the MRI head; OUT_DIR/render.tgz is rewritten after each step,
# so a call cut short keeps what was done.
# usage: bench/gpu/render_call.sh LEXER_C NIFTI OUT_DIR
set -uo pipefail
lexer=$(realpath "$1") nifti=$2 out=$3
. bench/gpu/common.sh
steps_begin "$out" render
step marcher timeout 250 bash bench/gpu/marcher.sh "$lexer" "$work/marcher" 1024 512x512,1024x1024 5
step grid timeout 90 bash bench/gpu/grid.sh "$lexer" "$work/grid" 1024,2048
step peers timeout 240 bash bench/gpu/peers.sh "$lexer" "$work/peers" "$nifti" 1024 512x512,1024x1024 3
cat "$work/steps.txt"
