#!/usr/bin/env bash
# Do two builds fly the same flights? Flies, with each `air` binary given, the default
# mission in lockstep (seed 1, with and without avoidance) and ten evaluation arenas
# (seeds 9100-9109 by default, with avoidance), then compares every telemetry.csv and
# events.log byte for byte. A refactor must pass it; a change of behaviour names its flights.
#
#   scripts/same-flights.sh OLD_AIR NEW_AIR [FIRST_SEED] [COUNT]
#
# Exit status 0 when every file is identical, 1 otherwise. Work files go to a temporary
# folder that is removed at the end.
set -euo pipefail
if [ $# -lt 2 ]; then
  sed -n '2,10p' "$0" | sed 's/^# \{0,1\}//'
  exit 2
fi
old=$1; new=$2; seed=${3:-9100}; count=${4:-10}
for b in "$old" "$new"; do
  [ -x "$b" ] || { echo "same-flights: $b is not an executable air binary" >&2; exit 2; }
done
work=$(mktemp -d); trap 'rm -rf "$work"' EXIT
fly() {
  local bin=$1 out=$2
  mkdir -p "$out"
  "$bin" sim --lockstep --headless --no-ground --no-record --seed 1 --run-dir "$out/default" >/dev/null
  "$bin" sim --lockstep --headless --no-ground --no-record --seed 1 --no-avoidance --run-dir "$out/default-ibvs" >/dev/null
  # Each binary writes its own arenas: a mission file carries every setting of its build.
  "$bin" eval gen --count "$count" --seed "$seed" --out "$out/arenas" >/dev/null 2>&1
  "$bin" eval run "$out/arenas" --out "$out/results.jsonl" --runs "$out/runs" --jobs 2 >/dev/null
}
echo "[same-flights] flying with $old"; fly "$old" "$work/old"
echo "[same-flights] flying with $new"; fly "$new" "$work/new"
differ=0; same=0
dirs=("$work"/old/default "$work"/old/default-ibvs)
# The arenas' flights compare only when both generators drew the same arenas.
if diff -rq -x mission.toml -x generation.toml "$work/old/arenas" "$work/new/arenas" >/dev/null; then
  dirs+=("$work"/old/runs/*/)
else
  echo "[same-flights] the two builds generate different arenas from seeds $seed..$((seed + count)) (the generator changed): only the default mission is compared"
fi
for dir in "${dirs[@]}"; do
  rel=${dir#"$work"/old/}; rel=${rel%/}
  for f in telemetry.csv events.log; do
    if cmp -s "$work/old/$rel/$f" "$work/new/$rel/$f"; then
      same=$((same + 1))
    else
      echo "[same-flights] differs: $rel/$f"; differ=$((differ + 1))
    fi
  done
done
echo "[same-flights] $same files identical, $differ differ"
[ "$differ" = 0 ]
