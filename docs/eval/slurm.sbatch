#!/bin/bash
# A Slurm array that flies a folder of arenas, one shard per task. `air eval run` reads its
# shard from SLURM_ARRAY_TASK_ID, SLURM_ARRAY_TASK_MIN and SLURM_ARRAY_TASK_COUNT.
#
#   air eval gen --count 200 --seed 1000 --out cases/      # once, on a shared file system
#   sbatch docs/eval/slurm.sbatch                         # 8 tasks, both variants each
#   air eval report results/*.jsonl --out docs/eval/report
#
# The binary targets x86-64-v3 (.cargo/config.toml); for nodes without AVX2, build it with
# CARGO_TARGET_X86_64_UNKNOWN_LINUX_GNU_RUSTFLAGS='-C target-cpu=x86-64'.
#
#SBATCH --job-name=ibvs-eval
#SBATCH --array=0-7
#SBATCH --cpus-per-task=2
#SBATCH --mem=4G
#SBATCH --time=02:00:00
#SBATCH --output=results/slurm-%A_%a.log
set -euo pipefail
AIR=${AIR:-target/release/air}
mkdir -p results
# One results file per task: no two tasks append to the same file.
"$AIR" eval run cases/ --out "results/avoidance-${SLURM_ARRAY_TASK_ID}.jsonl"
"$AIR" eval run cases/ --no-avoidance --out "results/ibvs-only-${SLURM_ARRAY_TASK_ID}.jsonl"
