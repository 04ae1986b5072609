#!/usr/bin/env bash
# Trains the project's depth network again from nothing, the way the committed one was
# made: renders the datasets with `air depth-dataset`, trains (train.py), exports float and
# INT8 ONNX (export.py), measures them (evaluate.py) and prints the raw threshold for 1.5 m
# (`air depth-threshold`). About 20 minutes on 2 cores, 5 GB of disk under WORK_DIR.
#
#   bash models/depth/train.sh [WORK_DIR]     # default ~/.cache/ibvs-depth
#
# It writes models/depth/tiny-depth.onnx, tiny-depth-int8.onnx, card-float.json,
# card-int8.json and SHA256SUMS; compare them with the committed ones (git diff). PyTorch's
# CPU kernels are not bit-reproducible across machines, so the figures will differ a little.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/../.."
work="${1:-$HOME/.cache/ibvs-depth}"
bash scripts/setup.sh --main
bash models/depth/setup-venv.sh
source scripts/env.sh
py="${DEPTH_VENV:-models/depth/venv}/bin/python"
cargo build --release --quiet -p air
air="${CARGO_TARGET_DIR:-target}/release/air"
mkdir -p "$work"
# The recipe: arenas from the evaluation's generator, seeds far from every evaluation
# batch's; three families trained on, camo held out.
"$air" depth-dataset --out "$work/train" --count 6000 --seed 50000 --families lab,wood,brick
"$air" depth-dataset --out "$work/test" --count 600 --seed 60000 --families lab,wood,brick
"$air" depth-dataset --out "$work/test-camo" --count 600 --seed 70000 --families camo
"$py" models/depth/train.py --data "$work/train" --out "$work/run" --epochs 12 --seed 7
cp "$work/run/train.log" "$work/run/train.json" models/depth/
"$py" models/depth/export.py --checkpoint "$work/run/model.pt" --out models/depth/tiny-depth.onnx \
  --int8 models/depth/tiny-depth-int8.onnx --calibration "$work/train"
for m in float int8; do
  file=models/depth/tiny-depth.onnx
  [ "$m" = int8 ] && file=models/depth/tiny-depth-int8.onnx
  "$py" models/depth/evaluate.py "$file" "$work/test" "$work/test-camo" --json "models/depth/card-$m.json"
done
"$air" depth-threshold --render --model models/depth/tiny-depth.onnx
(cd models/depth && sha256sum tiny-depth.onnx tiny-depth-int8.onnx > SHA256SUMS)
