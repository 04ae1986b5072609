#!/usr/bin/env bash
# Fuzzes every parser of outside data for SECONDS each (default 60): the ground-link
# decoder, the mission file, camera intrinsics YAML, the arena file, fault lists, board
# files and the PX4 link's incoming messages (the targets: crates/fuzz-targets).
#
#   scripts/fuzz.sh [SECONDS] [TARGET...]     libFuzzer, coverage-guided (cargo-fuzz)
#   scripts/fuzz.sh --stable [SECONDS]        the stable toolchain's mutation fuzzer
#
# libFuzzer: installs cargo-fuzz from crates.io if it is missing (once, a few minutes).
# cargo-fuzz passes -Z flags (sanitizer coverage) that only a nightly compiler takes;
# this machine has only the stable toolchain, so the build runs it with RUSTC_BOOTSTRAP=1,
# which lets stable rustc take them. Inputs that find new coverage go to
# .local/fuzz-corpus/<target>/ (the committed seeds in fuzz/corpus/ stay as they are); a
# crash is saved under fuzz/artifacts/<target>/ and stops the run. Each target's last
# libFuzzer status line (executions, coverage "cov", features "ft") is printed and kept
# in .local/fuzz-corpus/<target>.log.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
source scripts/env.sh

targets_all=(ground_frame mission_config camera_yaml arena fault_list board_yaml px4_messages)

if [ "${1:-}" = "--stable" ]; then
  export FUZZ_SECONDS=${2:-60}
  cargo test --release --quiet -p fuzz-targets --test stable -- --nocapture 2>&1 | grep -E "^fuzz |panicked|FAILED" || true
  exit 0
fi

seconds=${1:-60}
shift || true
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=("${targets_all[@]}")

if ! cargo fuzz --version >/dev/null 2>&1; then
  echo "[fuzz] installing cargo-fuzz from crates.io"
  cargo install --locked cargo-fuzz
fi
export RUSTC_BOOTSTRAP=1
export CARGO_TARGET_DIR="$root/target/fuzz"
build=(-s none -a --fuzz-dir fuzz)
echo "[fuzz] building the targets (libFuzzer, debug assertions on)"
cargo fuzz build "${build[@]}"
for t in "${targets[@]}"; do
  corpus="$root/.local/fuzz-corpus/$t"
  mkdir -p "$corpus" "fuzz/artifacts/$t"
  log="$root/.local/fuzz-corpus/$t.log"
  echo "[fuzz] $t for $seconds s"
  status=0
  # The binary built above, run directly: sources edited meanwhile do not rebuild it.
  "$CARGO_TARGET_DIR/x86_64-unknown-linux-gnu/release/$t" "$corpus" "fuzz/corpus/$t" \
    -artifact_prefix="fuzz/artifacts/$t/" -max_total_time="$seconds" -print_final_stats=1 -max_len=8192 \
    >"$log" 2>&1 || status=$?
  grep -E "^#[0-9]+" "$log" | tail -1 || true
  grep -E "^stat::(number_of_executed_units|peak_rss_mb)|^Done " "$log" || true
  if [ $status -ne 0 ]; then
    echo "[fuzz] $t: libFuzzer stopped with status $status (a crash? see $log and fuzz/artifacts/$t/)"
    exit $status
  fi
done
