#!/usr/bin/env bash
# Shards side by side on one machine with GNU parallel: `air eval run --shard {}/N`, one
# results file per shard, then merged.
#
#   docs/eval/parallel.sh CASES_DIR OUT_DIR [SHARDS] [extra air eval run flags...]
# Environment: AIR (the binary, default target/release/air), RUNS (run folders, default OUT_DIR/runs).
set -euo pipefail
cases=$1 out=$2 shards=${3:-2}
shift $(( $# < 3 ? $# : 3 ))
AIR=${AIR:-target/release/air}
command -v parallel >/dev/null || { echo "GNU parallel is missing: apt-get install parallel (scripts/setup.sh does)"; exit 1; }
mkdir -p "$out"
seq 0 $((shards - 1)) | parallel --will-cite --halt now,fail=1 \
  "$AIR" eval run "$cases" --shard "{}/$shards" --out "$out/shard-{}.jsonl" --runs "${RUNS:-$out/runs}" "$@"
cat "$out"/shard-*.jsonl > "$out/results.jsonl"
echo "merged $shards shards into $out/results.jsonl ($(wc -l < "$out/results.jsonl") lines)"
