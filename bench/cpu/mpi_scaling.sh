#!/bin/bash
# dpprender-mpi's per-rank render and compositing times on CPU ranks, for
# the scaling model in bench/README.md: the MRI head at 512x512 (step 0.5,
# the mri transfer function), each rank with one worker thread, 1 to 8
# ranks, each render the median of REPEAT more after the first.  With more
# ranks than cores the ranks share cores: their CPU time, not their wall
# time, is what a rank on a core of its own takes.
# usage: bench/cpu/mpi_scaling.sh BUILD_DIR [REPEAT] [RANKS...]
set -euo pipefail
build=$1 repeat=${2:-3}
shift 2 || shift $#
ranks=("${@:-1 2 4 8}")
head=/usr/share/mricron/templates/ch2better.nii.gz
work=$(mktemp -d)
gunzip -c "$head" >"$work/head.nii"
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
echo "# $(date -u +%F), $(nproc) cores: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2)"
for n in ${ranks[@]}; do
  echo "## $n ranks: mpirun --oversubscribe -n $n $build/renderers/dpprender-mpi --volume head.nii --tf mri --size 512x512 --target cpu --threads 1 --repeat $repeat"
  mpirun --oversubscribe -n "$n" "$build/renderers/dpprender-mpi" --volume "$work/head.nii" --tf mri --size 512x512 \
      --target cpu --threads 1 --repeat "$repeat" -o "$work/head_$n.png" | grep -E "ranks,|rank [0-9]+:"
done
rm -rf "$work"
