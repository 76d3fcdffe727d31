# bench/gpu/common.sh: what the GPU scripts share, sourced by them.

# gpu_header LOG: LOG begins with the card, its driver and memory, the
# commit and the date
gpu_header() {
  { nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader 2>&1
    echo "commit $(git rev-parse HEAD 2>/dev/null || echo unknown); $(date -u +%F)"; } >"$1"
}

# ensure_build LEXER_C BUILD_DIR FILE SECONDS BUILD_LOG LOG: configures and
# builds the CUDA configuration (no LLVM, no tests, the lexer carried
# along) in BUILD_DIR unless FILE exists there, the build within SECONDS;
# its output goes to BUILD_LOG, a failure's last lines to LOG (status 1)
ensure_build() {
  local lexer=$1 build=$2 file=$3 seconds=$4 build_log=$5 log=$6
  [ -e "$build/$file" ] && return 0
  { cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=Release -DDPP_TESTS=OFF -DCMAKE_DISABLE_FIND_PACKAGE_LLVM=ON \
          -DDPP_LEXER_C="$lexer" && timeout "$seconds" cmake --build "$build" -j"$(nproc)"; } >"$build_log" 2>&1 ||
    { echo "build failed: $(tail -5 "$build_log")" >>"$log"; return 1; }
}

# steps_begin OUT_DIR NAME: one call's steps.  Sets work (a new folder
# NAME); then `step STEP COMMAND...` runs the command with its output in
# $work/STEP.stdout, adds its exit status and seconds to $work/steps.txt
# and rewrites OUT_DIR/NAME.tgz (images and arrays left out), so a call
# cut short keeps what was done.
steps_begin() {
  steps_out=$1 steps_name=$2
  work=$(mktemp -d)/$steps_name
  mkdir -p "$work" "$steps_out"
}
step() {
  local name=$1 t0=$SECONDS
  shift
  "$@" >"$work/$name.stdout" 2>&1
  echo "$name: exit $?, $((SECONDS - t0)) s" >>"$work/steps.txt"
  tar czf "$steps_out/$steps_name.tgz" --exclude='*.npy' --exclude='*.png' -C "$(dirname "$work")" "$steps_name"
}
