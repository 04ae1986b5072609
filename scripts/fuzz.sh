#!/usr/bin/env bash
# Fuzzes every parser of outside data for SECONDS each (default 60): the ground-link
# decoder, the mission file, camera intrinsics YAML, the arena file, fault lists, board
# files and the PX4 link's incoming messages. Stable toolchain: a mutation fuzzer over the
# seeds in fuzz/corpus/ (tests/src/fuzz.rs); a crash is saved under fuzz/crashes/.
#   scripts/fuzz.sh [SECONDS]
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
source scripts/env.sh
export FUZZ_SECONDS=${1:-60}
for target in "groundlink --test fuzz" "common --test fuzz" "sim --test fuzz" "calib --test fuzz" "air --test fuzz_px4"; do
  # shellcheck disable=SC2086
  cargo test --release --quiet -p $target -- --nocapture 2>&1 | grep -E "^fuzz |panicked|FAILED" || true
done
