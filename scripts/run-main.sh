#!/usr/bin/env bash
# The main job on a fresh machine: set up, build, and fly the simulated mission through
# the default arena in real time (`air sim`): the simulated PX4 on loopback, the rendered
# camera, AprilTag detection, IBVS, MiDaS-like depth and avoidance, and a summary at the
# end. Arguments are passed to `air sim` (try --help, --lockstep, --no-avoidance).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup.sh --main
source scripts/env.sh
echo "[run] building and running air (release)"
exec cargo run --release --quiet -p air -- sim "$@"
