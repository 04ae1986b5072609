#!/usr/bin/env bash
# The depth network's own Python environment (PyTorch for training, ONNX Runtime's
# quantization tools), kept out of scripts/setup.sh: the flight software, the simulator and
# the tests need none of it. Idempotent; everything comes from PyPI.
#
#   bash models/depth/setup-venv.sh      # then: models/depth/venv/bin/python ...
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
venv="${DEPTH_VENV:-$here/venv}"
if [ ! -x "$venv/bin/python" ]; then
  echo "[depth-venv] creating $venv"
  python3 -m venv "$venv"
fi
want=(torch onnx onnxruntime onnxscript numpy)
missing=()
for p in "${want[@]}"; do
  "$venv/bin/python" -c "import $p" 2>/dev/null || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "[depth-venv] installing ${missing[*]} from PyPI (PyTorch is a large download)"
  "$venv/bin/pip" install -q "${missing[@]}"
fi
"$venv/bin/python" -c "import torch, onnxruntime; print('[depth-venv] torch', torch.__version__, '/ onnxruntime', onnxruntime.__version__)"
