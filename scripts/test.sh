#!/usr/bin/env bash
# Every check, on a fresh machine: set up, then formatting, the flight build (and that it
# carries no simulator), clippy with warnings denied, every test of the workspace (unit
# tests beside the code, whole-system tests in each crate's tests/), and the benches compile.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup.sh
source scripts/env.sh
echo "[test] cargo fmt --check"
cargo fmt --all --check
echo "[test] the flight build: air without the simulator (as on the Jetson)"
cargo build --release --quiet -p air --no-default-features --features opencv,onnx
bash scripts/check-layers.sh
echo "[test] cargo clippy (warnings denied)"
cargo clippy --workspace --all-targets --release --quiet -- -D warnings
echo "[test] cargo test"
cargo test --workspace --release
echo "[test] benches compile"
cargo bench --workspace --no-run --quiet
echo "[test] all checks passed"
