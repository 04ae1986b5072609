# Sourced by the scripts: environment shared by the run and test commands.
# shellcheck shell=bash
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
export PATH="$HOME/.cargo/bin:$PATH"
# ONNX Runtime from the onnxruntime wheel (scripts/setup.sh puts it here); `air` also
# finds it there on its own, this only makes it explicit.
if [ -z "${ORT_DYLIB_PATH:-}" ] && [ -e "$root/.local/onnxruntime/lib/libonnxruntime.so" ]; then
  export ORT_DYLIB_PATH="$root/.local/onnxruntime/lib/libonnxruntime.so"
fi
# Python with the test helpers (onnx, pymavlink).
export IBVS_PYTHON="$root/.local/venv/bin/python"
