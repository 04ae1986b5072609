#!/usr/bin/env bash
# Every check, on a fresh machine: set up, then formatting, the flight build checked with
# clippy (and that its tree carries no simulator, plotting or evaluation), clippy over the
# workspace with warnings denied, every test of the workspace (unit tests beside the code,
# whole-system tests in each crate's tests/), and the benches compile.
#
# The flight build is checked, not compiled to a binary: its features differ from the test
# build's, so compiling it would build the whole dependency tree a second time (about a
# third of a cold run here); `cargo build --release -p air --no-default-features --features
# opencv,onnx` (README, "Flying a real drone") makes the binary.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup.sh
source scripts/env.sh
echo "[test] cargo fmt --check"
cargo fmt --all --check
echo "[test] the flight build: air without the lab crate or the simulator (as on the Jetson), clippy"
cargo clippy --release --quiet -p air -p flight --no-default-features --features opencv,onnx -- -D warnings
bash scripts/check-layers.sh
echo "[test] cargo clippy (warnings denied)"
cargo clippy --workspace --all-targets --release --quiet -- -D warnings
echo "[test] cargo test"
cargo test --workspace --release
echo "[test] benches compile"
cargo bench --workspace --no-run --quiet
echo "[test] all checks passed"
