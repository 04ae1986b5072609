#!/usr/bin/env bash
# The crates' layering, checked with cargo tree (ARCHITECTURE.md, "Crates and their arrows"):
# the flight build of `air` has no simulator, no plotting and no evaluation in it (neither
# the `lab` crate nor `sim`, `plotters` or `rayon`), `flight` uses nothing above it, `calib`
# uses neither `air` nor `sim`, no crate uses one above it, and no crate's modules import
# each other in a circle (scripts/check-imports.py).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
fail=0
ours='common|vision|groundlink|sim|flight|lab|air|calib|gcs-tui'
# deps PACKAGE [FEATURE ARGS...]: the workspace crates PACKAGE depends on (normal edges).
deps() {
  local p=$1; shift
  cargo tree -p "$p" "$@" -e normal --prefix none --format '{p}' 2>/dev/null \
    | awk '{print $1}' | { grep -xE "$ours" || true; } \
    | { grep -vx "$p" || true; } | sort -u | tr '\n' ' '
}
# every PACKAGE [FEATURE ARGS...]: every crate in PACKAGE's normal dependency tree.
every() {
  local p=$1; shift
  cargo tree -p "$p" "$@" -e normal --prefix none --format '{p}' 2>/dev/null | awk '{print $1}' | sort -u
}
# forbid WHAT PACKAGE DEPS...: fail if PACKAGE's dependencies include any of DEPS.
forbid() {
  local what=$1 p=$2; shift 2
  local have=" $what "
  for d in "$@"; do
    if [[ "$have" == *" $d "* ]]; then
      echo "[layers] FAILED: $p depends on $d (it must not)"; fail=1
    fi
  done
}
flight_build=(--no-default-features --features opencv,onnx)
air=$(deps air "${flight_build[@]}")
echo "[layers] air (flight build) uses: $air"
forbid "$air" "air (flight build)" lab sim calib gcs-tui
# Nothing of the simulator, the plots or the evaluation anywhere in the flight build's tree:
# plotters draws only `air report`; rayon is the simulator's renderer pool (the rerun SDK
# takes it inside, which is its own business, so only direct edges are looked at for it).
tree=$(every air "${flight_build[@]}" | tr '\n' ' ')
forbid " $tree " "air (flight build)" plotters lab sim
for p in air flight; do
  if cargo tree -p "$p" "${flight_build[@]}" -e normal --depth 1 --prefix none --format '{p}' 2>/dev/null | grep -qE '^rayon '; then
    echo "[layers] FAILED: $p in the flight build uses rayon (the simulator's renderer pool)"; fail=1
  fi
done
flight=$(deps flight --features opencv,onnx); echo "[layers] flight uses: $flight"; forbid "$flight" flight lab air sim calib gcs-tui
lab=$(deps lab); echo "[layers] lab uses: $lab"; forbid "$lab" lab air calib gcs-tui
calib=$(deps calib); echo "[layers] calib uses: $calib"; forbid "$calib" calib flight lab air sim gcs-tui
vision=$(deps vision --features opencv,onnx); echo "[layers] vision uses: $vision"; forbid "$vision" vision flight lab air sim calib groundlink gcs-tui
common=$(deps common); echo "[layers] common uses: $common"; forbid "$common" common vision flight lab air sim calib groundlink gcs-tui
groundlink=$(deps groundlink); echo "[layers] groundlink uses: $groundlink"; forbid "$groundlink" groundlink vision flight lab air sim calib gcs-tui
simdeps=$(deps sim); echo "[layers] sim uses: $simdeps"; forbid "$simdeps" sim flight lab air calib gcs-tui
gcs=$(deps gcs-tui); echo "[layers] gcs-tui uses: $gcs"; forbid "$gcs" gcs-tui flight lab air sim calib vision
python3 scripts/check-imports.py || fail=1
[ "$fail" = 0 ] && echo "[layers] ok"
exit "$fail"
