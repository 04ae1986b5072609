#!/usr/bin/env bash
# What recording costs, measured in one run: the default mission flown in real time
# (`air sim`: the simulated PX4 behind UDP, the threaded runtime) with the recording on and
# then off, printing each flight's frame-to-setpoint latency (p50, p99) and the recording's
# size per minute of flight. Real time, so each flight takes about a minute of wall time;
# the machine's load moves both rows, compare them with each other.
#
#   docs/recording/measure.sh [SEED]        (default 1)
# Environment: AIR (the binary, default target/release/air).
set -euo pipefail
seed=${1:-1}
AIR=${AIR:-target/release/air}
work=$(mktemp -d "${TMPDIR:-/tmp}/air-record-measure.XXXXXX")
trap 'rm -rf "$work"' EXIT
for mode in on off; do
  flag=() && [ "$mode" = off ] && flag=(--no-record)
  "$AIR" sim --headless --no-ground --seed "$seed" --run-dir "$work/$mode" --summary-json "$work/$mode.json" "${flag[@]}" >/dev/null
done
python3 - "$work" <<'PY'
import json, os, sys
work = sys.argv[1]
for mode in ("on", "off"):
    s = json.load(open(f"{work}/{mode}.json"))
    rrd = f"{work}/{mode}/recording.rrd"
    size = os.path.getsize(rrd) if os.path.exists(rrd) else 0
    minutes = s["flight_time_s"] / 60
    per_min = f"{size / 1e6 / minutes:6.2f} MB a minute ({size / 1e6:.2f} MB, {minutes:.2f} min)" if size else "no recording"
    print(f"recording {mode:<3}  {s['outcome']:<10} latency p50 {s['latency_ms_p50']:6.2f} ms  p99 {s['latency_ms_p99']:6.2f} ms  {per_min}")
PY
