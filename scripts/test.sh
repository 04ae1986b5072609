#!/usr/bin/env bash
# Every check, on a fresh machine: set up, then formatting, clippy with warnings denied,
# and every test of the workspace (unit tests beside the code, whole-system tests in tests/).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup.sh
source scripts/env.sh
echo "[test] cargo fmt --check"
cargo fmt --all --check
echo "[test] cargo clippy (warnings denied)"
cargo clippy --workspace --all-targets --release --quiet -- -D warnings
echo "[test] cargo test"
cargo test --workspace --release
echo "[test] benches compile"
cargo bench --workspace --no-run --quiet
echo "[test] all checks passed"
