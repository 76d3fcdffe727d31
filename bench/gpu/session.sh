#!/bin/bash
# One GPU call of the open measurements, under ten minutes: the occupancy
# grid against a read of its volume (bench/gpu/grid.sh, which builds the
# CUDA configuration), the Python binding against the C API
# (bench/gpu/python.sh), the isosurfaces (bench/gpu/iso.sh), the unstructured
# renderer (bench/gpu/unstructured.sh), the toolbox against CUB and
# PyTorch (bench/gpu/toolbox.sh) and the multi-rank renderer at one rank,
# where the machine has an MPI (bench/gpu/mpi_one.sh).  Each step's logs
# go to a folder of its own, and OUT_DIR/results.tgz is rewritten after
# every step (images left out), so a call cut short keeps what was done.
# usage: bench/gpu/session.sh LEXER_C NIFTI OUT_DIR
set -uo pipefail
lexer=$(realpath "$1") nifti=$2 out=$3
. bench/gpu/common.sh
steps_begin "$out" results
{ command -v mpicc mpirun || echo "no mpicc or mpirun on this machine"; } >"$work/mpi_check.txt" 2>&1
# first the shortest: the occupancy grid against a read of the volume
step grid timeout 240 bash bench/gpu/grid.sh "$lexer" "$work/grid" 1024,2048
step python bash bench/gpu/python.sh "$lexer" "$work/python" build-gpu 50
step iso bash bench/gpu/iso.sh "$lexer" "$work/iso" "$nifti" 5 build-gpu
step unstructured bash bench/gpu/unstructured.sh build-gpu "$work/unstructured"
# the toolbox rewrites OUT_DIR/toolbox.tgz itself after each of its steps
step toolbox bash bench/gpu/toolbox.sh "$lexer" "$out" 30 20,24,28
step mpi bash bench/gpu/mpi_one.sh "$lexer" "$work/mpi" "$nifti"
cat "$work/steps.txt"
