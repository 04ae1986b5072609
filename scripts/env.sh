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
# .cargo/config.toml builds x86-64 for x86-64-v3; a CPU without all of its features gets
# the baseline instead of binaries that die on an illegal instruction.
if [ "$(uname -m)" = x86_64 ] && [ -z "${CARGO_TARGET_X86_64_UNKNOWN_LINUX_GNU_RUSTFLAGS:-}" ]; then
  for feature in avx avx2 bmi1 bmi2 f16c fma abm movbe xsave; do
    if ! grep -qw "$feature" /proc/cpuinfo 2>/dev/null; then
      echo "[env] this CPU lacks $feature: building for baseline x86-64, not x86-64-v3" >&2
      export CARGO_TARGET_X86_64_UNKNOWN_LINUX_GNU_RUSTFLAGS="-C target-cpu=x86-64"
      break
    fi
  done
fi
