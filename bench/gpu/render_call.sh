#!/bin/bash
# One GPU call of the render comparisons, under ten minutes: dpp against
# the hand-written marcher at 1024^3 (bench/gpu/marcher.sh, which builds),
# then against PyTorch and JAX (bench/gpu/peers.sh) on the procedural 1024^3
# volume and the MRI head; OUT_DIR/render.tgz is rewritten after each step,
# so a call cut short keeps what was done.
# usage: bench/gpu/render_call.sh LEXER_C NIFTI OUT_DIR
set -uo pipefail
lexer=$(realpath "$1") nifti=$2 out=$3
work=$(mktemp -d)/render
mkdir -p "$work" "$out"
bundle() { tar czf "$out/render.tgz" --exclude='*.npy' --exclude='*.png' -C "$(dirname "$work")" render; }
step() {
  local name=$1
  shift
  local t0=$SECONDS
  "$@" >"$work/$name.stdout" 2>&1
  echo "$name: exit $?, $((SECONDS - t0)) s" >>"$work/steps.txt"
  bundle
}
step marcher timeout 280 bash bench/gpu/marcher.sh "$lexer" "$work/marcher" 1024 512x512,1024x1024 5
step peers timeout 290 bash bench/gpu/peers.sh "$lexer" "$work/peers" "$nifti" 1024 512x512,1024x1024 3
cat "$work/steps.txt"
