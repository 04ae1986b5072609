#!/usr/bin/env bash
# Missions an hour on this machine, measured in one run: the same arenas flown by one
# shard, then by two shards side by side (two processes), then by one process flying two
# at once (`--jobs 2`), each with frames drawn only when read (the default) and with every
# frame drawn (`--every-frame`, as before that existed).
# Every flight is a whole lockstep mission and each row one pass over the arenas: compare
# the rows of one run with each other (the machine's load moves all of them), not with
# another day's.
#
#   docs/eval/bench.sh [COUNT] [SEED]      (default: 8 arenas from seed 9000, the default spec)
# Environment: AIR (the binary, default target/release/air).
set -euo pipefail
count=${1:-8} seed=${2:-9000}
AIR=${AIR:-target/release/air}
work=$(mktemp -d "${TMPDIR:-/tmp}/air-eval-bench.XXXXXX")
trap 'rm -rf "$work"' EXIT
"$AIR" eval gen --count "$count" --seed "$seed" --out "$work/cases" >/dev/null

# Prints missions an hour and the simulated seconds flown per wall second.
rate() { # label milliseconds results...
  local label=$1 secs=$2
  shift 2
  cat "$@" | python3 -c '
import json, sys
label, secs = sys.argv[1], float(sys.argv[2]) / 1000
rows = [json.loads(l) for l in sys.stdin if l.strip()]
sim = sum(r["sim_time_s"] for r in rows)
print(f"{label:<34} {len(rows):>3} missions {secs:7.1f} s  {3600 * len(rows) / secs:7.0f} an hour  {sim / secs:5.2f}x real time")
' "$label" "$secs"
}

for mode in lazy every; do
  flag=() && [ "$mode" = every ] && flag=(--every-frame)
  start=$(date +%s%N)
  "$AIR" eval run "$work/cases" "${flag[@]}" --out "$work/$mode-1.jsonl" --runs "$work/runs" >/dev/null
  end=$(date +%s%N)
  rate "1 shard, frames: $mode" "$(( (end - start) / 1000000 ))" "$work/$mode-1.jsonl"
  start=$(date +%s%N)
  for i in 0 1; do
    "$AIR" eval run "$work/cases" "${flag[@]}" --shard "$i/2" --out "$work/$mode-2-$i.jsonl" --runs "$work/runs" >/dev/null &
  done
  wait
  end=$(date +%s%N)
  rate "2 shards side by side, frames: $mode" "$(( (end - start) / 1000000 ))" "$work/$mode-2-"*.jsonl
  start=$(date +%s%N)
  "$AIR" eval run "$work/cases" "${flag[@]}" --jobs 2 --out "$work/$mode-j2.jsonl" --runs "$work/runs" >/dev/null
  end=$(date +%s%N)
  rate "--jobs 2, frames: $mode" "$(( (end - start) / 1000000 ))" "$work/$mode-j2.jsonl"
done
