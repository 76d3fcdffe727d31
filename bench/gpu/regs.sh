#!/bin/bash
# Registers, spills and shared memory of every kernel of a program, as
# ptxas assigns them for an architecture: dppc's PTX (NVRTC, no GPU needed)
# through the CUDA Toolkit's ptxas -v.  Prints CSV: entry,kernel,registers,
# spill_stores,spill_loads,smem_bytes,blocks_per_sm (resident blocks allowed
# by registers, shared memory and threads on sm_90: 64K registers, 227 KB of
# shared memory, 2,048 threads and 32 blocks an SM).
# ITEMS, THREADS and BACKOFF, if given, are dppc's --cuda-items (the most
# items a thread takes in a scan or reduce tile), --cuda-threads (a block's
# threads, 256 if not given) and --cuda-backoff (the look-back's sleep).
# usage: bench/gpu/regs.sh [PROGRAM.dpp] [ARCH] [DPPC] [ITEMS] [THREADS] [BACKOFF]
set -euo pipefail
prog=${1:-bench/gpu/prims.dpp} arch=${2:-sm_90} dppc=${3:-build/tools/dppc/dppc} items=${4:-} threads=${5:-} backoff=${6:-}
ptxas=$(command -v ptxas || echo /usr/local/cuda/bin/ptxas)
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
echo "entry,kernel,registers,spill_stores,spill_loads,smem_bytes,blocks_per_sm"
for entry in $(grep -oE '^entry +[A-Za-z_][A-Za-z0-9_]*' "$prog" | awk '{print $2}'); do
    "$dppc" --emit=ptx --arch="$arch" ${items:+--cuda-items="$items"} \
        ${threads:+--cuda-threads="$threads"} ${backoff:+--cuda-backoff="$backoff"} --entry "$entry" "$prog" >"$tmp/k.ptx"
    "$ptxas" -arch="$arch" -v "$tmp/k.ptx" -o /dev/null 2>&1 | awk -v entry="$entry" -v threads="${threads:-256}" '
        /Compiling entry function/ { match($0, /\x27[^\x27]*\x27/); kernel = substr($0, RSTART + 1, RLENGTH - 2) }
        /spill stores/ { split($0, w, /[ ,]+/); for (i in w) { if (w[i] == "stores") st = w[i - 3]; if (w[i] == "loads") ld = w[i - 3] } }
        /Used [0-9]+ registers/ {
            regs = $0; sub(/.*Used /, "", regs); sub(/ registers.*/, "", regs)
            smem = 0; if ($0 ~ /bytes smem/) { smem = $0; sub(/ bytes smem.*/, "", smem); sub(/.*, /, "", smem) }
            by_regs = int(65536 / (threads * (int((regs + 7) / 8) * 8)))
            most = int(2048 / threads); if (most > 32) most = 32
            by_smem = smem > 0 ? int(232448 / (smem + 1024)) : most
            b = by_regs < by_smem ? by_regs : by_smem; if (b > most) b = most
            printf "%s,%s,%s,%s,%s,%s,%d\n", entry, kernel, regs, st, ld, smem, b
        }'
done
