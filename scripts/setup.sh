#!/usr/bin/env bash
# Installs, idempotently, what the workspace needs on a fresh Debian or Ubuntu machine.
#
#   scripts/setup.sh          everything: what the tests need too (scripts/test.sh)
#   scripts/setup.sh --main   only what building and flying `air` needs (scripts/run-main.sh)
#
#   - Debian packages: OpenCV (dev headers), clang + libclang (for the opencv crate's bindgen),
#     pkg-config, cmake, python3-pip (to fetch the onnxruntime wheel), DejaVu fonts (text in
#     `air report`'s PNGs); for the tests also python3-venv, tmux (scripts/try-gcs.sh and its
#     test), GNU parallel (docs/eval/parallel.sh) and systemd (`systemd-analyze verify` of
#     deploy/air.service).
#   - The ONNX Runtime shared library, taken from the `onnxruntime` PyPI wheel and unpacked
#     into .local/onnxruntime/lib/ inside this checkout (no download at build or run time).
#   - For the tests: a project-local Python venv (.local/venv) with the peers and helpers
#     they use (onnx, pymavlink, MAVSDK, OpenCV's Python, Rerun's SDK and CLI).
#
# Runs as root or through sudo. Safe to run again: each step checks before it acts.
# Environment: SETUP_SKIP_APT=1 skips the Debian step (for machines you manage yourself).
set -euo pipefail

main_only=0
case "${1:-}" in
  --main) main_only=1 ;;
  "") ;;
  -h|--help) sed -n '2,17p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
  *) echo "[setup] unknown option $1 (use --main, or nothing for everything)" >&2; exit 2 ;;
esac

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
apt_pkgs=(libopencv-dev clang libclang-dev pkg-config cmake python3-pip fonts-dejavu-core)
[ "$main_only" = 1 ] || apt_pkgs+=(python3-venv tmux parallel systemd)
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
if [ "$main_only" = 1 ]; then
  say "main job only: no test venv (scripts/setup.sh without --main makes it)"
elif [ ! -x "$venv/bin/python" ]; then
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
if [ "$main_only" = 0 ]; then
  for mp in "${want_py[@]}"; do
    "$venv/bin/python" -c "import ${mp%%:*}" >/dev/null 2>&1 || need_py+=("${mp#*:}")
  done
fi
if [ "$main_only" = 1 ]; then
  :
elif [ ${#need_py[@]} -gt 0 ]; then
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
  # The venv's pip where there is one, else the system's (the main job makes no venv).
  pip_py="$py"
  [ -x "$venv/bin/python" ] && pip_py="$venv/bin/python"
  "$pip_py" -m pip download -q --no-deps --only-binary=:all: -d "$tmp" "$spec"
  wheel=$(ls "$tmp"/onnxruntime-*.whl | head -n 1)
  mkdir -p "$ort_dir"
  "$pip_py" - "$wheel" "$ort_dir" <<'PY'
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
