#!/bin/bash
# The golden programs on the target DPP_GOLDEN_TARGETS names, each against
# its hand-written .out or diagnostics; appends their output to LOG and
# prints one summary line; exit 1 if any failed.
# usage: bench/gpu/golden.sh DPPC LOG
set -uo pipefail
dppc=$1 log=$2
passed=0 failed=0
for f in tests/golden/run/*.dpp tests/golden/exact/*.dpp; do
  if timeout 60 tests/golden/run_golden "$dppc" "$f" >>"$log" 2>&1; then passed=$((passed + 1))
  else failed=$((failed + 1)); echo "FAILED: $f" >>"$log"; fi
done
echo "golden programs: $passed passed, $failed failed"
[ "$failed" -eq 0 ]
