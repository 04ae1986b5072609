#!/usr/bin/env bash
# The main job on a fresh machine: set up, build, and fly.
# Until the simulator lands this runs the closed-loop IBVS demo (`air ibvs-demo`);
# arguments are passed to it.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup.sh
source scripts/env.sh
echo "[run] building and running air (release)"
exec cargo run --release --quiet -p air -- ibvs-demo "$@"
