#!/usr/bin/env bash
# The crates' layering, checked with cargo tree (ARCHITECTURE.md, "Crates and their arrows"):
# the flight build of `air` has no simulator in it, `calib` uses neither `air` nor `sim`, and
# no crate uses one above it.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
fail=0
# deps PACKAGE [FEATURE ARGS...]: the workspace crates PACKAGE depends on (normal edges).
deps() {
  local p=$1; shift
  cargo tree -p "$p" "$@" -e normal --prefix none --format '{p}' 2>/dev/null \
    | awk '{print $1}' | { grep -xE 'common|vision|groundlink|sim|air|calib|gcs-tui' || true; } \
    | { grep -vx "$p" || true; } | sort -u | tr '\n' ' '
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
flight=$(deps air --no-default-features --features opencv,onnx)
echo "[layers] air (flight build) uses: $flight"
forbid "$flight" air sim calib gcs-tui
# air itself must not take rayon (the simulator's renderer pool) in the flight build; the
# rerun SDK uses it inside, which is its own business.
if cargo tree -p air --no-default-features --features opencv,onnx -e normal --depth 1 --prefix none --format '{p}' | grep -qE '^(rayon) '; then
  echo "[layers] FAILED: the flight build of air uses rayon (the simulator's renderer pool)"; fail=1
fi
calib=$(deps calib); echo "[layers] calib uses: $calib"; forbid "$calib" calib air sim gcs-tui
vision=$(deps vision --features opencv,onnx); echo "[layers] vision uses: $vision"; forbid "$vision" vision air sim calib groundlink gcs-tui
common=$(deps common); echo "[layers] common uses: $common"; forbid "$common" common vision air sim calib groundlink gcs-tui
groundlink=$(deps groundlink); echo "[layers] groundlink uses: $groundlink"; forbid "$groundlink" groundlink vision air sim calib gcs-tui
simdeps=$(deps sim); echo "[layers] sim uses: $simdeps"; forbid "$simdeps" sim air calib gcs-tui
gcs=$(deps gcs-tui); echo "[layers] gcs-tui uses: $gcs"; forbid "$gcs" gcs-tui air sim calib vision
[ "$fail" = 0 ] && echo "[layers] ok"
exit "$fail"
