#!/usr/bin/env bash
# Installs, idempotently, what the workspace needs on a fresh Debian or Ubuntu machine.
#
#   - Debian packages: OpenCV (dev headers), clang + libclang (for the opencv crate's bindgen),
#     pkg-config, cmake, python3-pip, tmux (for scripts/try-gcs.sh and its test), GNU
#     parallel (docs/eval/parallel.sh), DejaVu fonts (text in `air report`'s PNGs).
#   - The ONNX Runtime shared library, taken from the `onnxruntime` PyPI wheel and unpacked
#     into .local/onnxruntime/lib/ inside this checkout (no download at build or run time).
#   - A project-local Python venv (.local/venv) with the packages the tests use.
#
# Runs as root or through sudo. Safe to run again: each step checks before it acts.
# Environment: SETUP_SKIP_APT=1 skips the Debian step (for machines you manage yourself).
set -euo pipefail

here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
local_dir="$here/.local"
ort_version="${ORT_WHEEL_VERSION:-}"

say() { printf '[setup] %s\n' "$*"; }

if [ "$(id -u)" -eq 0 ]; then
  SUDO=""
elif command -v sudo >/dev/null 2>&1; then
  SUDO="sudo"
else
  SUDO=""
fi

# --- Debian packages --------------------------------------------------------------------
apt_pkgs=(libopencv-dev clang libclang-dev pkg-config cmake python3-pip python3-venv tmux parallel fonts-dejavu-core)
if [ "${SETUP_SKIP_APT:-0}" != "1" ] && command -v apt-get >/dev/null 2>&1; then
  missing=()
  for p in "${apt_pkgs[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  if [ ${#missing[@]} -gt 0 ]; then
    if [ "$(id -u)" -ne 0 ] && [ -z "$SUDO" ]; then
      say "need root or sudo to install: ${missing[*]}" >&2
      exit 1
    fi
    say "installing Debian packages: ${missing[*]}"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
  else
    say "Debian packages present"
  fi
else
  say "skipping Debian packages"
fi

# --- Python venv for test helpers ---------------------------------------------------------
py=python3
venv="$local_dir/venv"
if [ ! -x "$venv/bin/python" ]; then
  say "creating Python venv in $venv"
  mkdir -p "$local_dir"
  "$py" -m venv "$venv"
fi
# module:package. onnx builds the test models, pymavlink and mavsdk are the MAVLink peers
# the interop tests fly `sim px4` with, OpenCV (cv2) draws boards as other users print them,
# and rerun-sdk (the Rerun CLI and Python SDK, the same version as air's rerun crate) checks
# and reads back the flight recordings.
want_py=(onnx:onnx pymavlink:pymavlink numpy:numpy mavsdk:mavsdk cv2:opencv-python-headless rerun:rerun-sdk==0.36.3)
need_py=()
for mp in "${want_py[@]}"; do
  "$venv/bin/python" -c "import ${mp%%:*}" >/dev/null 2>&1 || need_py+=("${mp#*:}")
done
if [ ${#need_py[@]} -gt 0 ]; then
  say "installing Python packages into the venv: ${need_py[*]}"
  "$venv/bin/pip" install -q "${need_py[@]}"
else
  say "Python packages present"
fi

# --- ONNX Runtime shared library from the PyPI wheel ------------------------------------
ort_dir="$local_dir/onnxruntime/lib"
if ! ls "$ort_dir"/libonnxruntime.so* >/dev/null 2>&1; then
  say "fetching the onnxruntime wheel from PyPI to extract libonnxruntime.so"
  tmp=$(mktemp -d)
  trap 'rm -rf "$tmp"' EXIT
  spec="onnxruntime"
  [ -n "$ort_version" ] && spec="onnxruntime==$ort_version"
  "$venv/bin/pip" download -q --no-deps --only-binary=:all: -d "$tmp" "$spec"
  wheel=$(ls "$tmp"/onnxruntime-*.whl | head -n 1)
  mkdir -p "$ort_dir"
  "$venv/bin/python" - "$wheel" "$ort_dir" <<'PY'
import sys, zipfile, os
wheel, out = sys.argv[1], sys.argv[2]
with zipfile.ZipFile(wheel) as z:
    for name in z.namelist():
        base = os.path.basename(name)
        if name.startswith("onnxruntime/capi/") and base.startswith("libonnxruntime") and ".so" in base:
            with z.open(name) as src, open(os.path.join(out, base), "wb") as dst:
                dst.write(src.read())
PY
  lib=$(ls "$ort_dir"/libonnxruntime.so.* | grep -v providers | head -n 1)
  ln -sf "$(basename "$lib")" "$ort_dir/libonnxruntime.so"
  say "ONNX Runtime library: $lib"
else
  say "ONNX Runtime library present in $ort_dir"
fi

say "done"
