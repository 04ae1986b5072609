#!/usr/bin/env bash
# Try the ground station: `air sim --wait-for-gcs` in the left tmux pane, `gcs-tui` in the
# right one. The mission waits for you: press a then y (arm), s (start), x or space (abort),
# ? (help), q (quit gcs-tui). Detach from tmux with Ctrl-b d; end with
#   tmux kill-session -t ibvs-gcs
#
#   scripts/try-gcs.sh           build, start both, attach
#   scripts/try-gcs.sh --check   no attach: drive the keys with tmux send-keys, read the
#                                screen with capture-pane, print both panes, and exit 0
#                                only if arm, start, tracking and abort all showed
#
# Environment: AIR and GCS_TUI (paths of built binaries; default: build them in release),
# GROUND (HOST:PORT, default 127.0.0.1:14600), SESSION (default ibvs-gcs), and the usual
# XDG_CONFIG_HOME for where the shared key lives (air sim creates it if missing).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
check=0
[ "${1:-}" = "--check" ] && check=1
session="${SESSION:-ibvs-gcs}"
ground="${GROUND:-127.0.0.1:14600}"
if [ -z "${AIR:-}" ] || [ -z "${GCS_TUI:-}" ]; then
  bash scripts/setup.sh
  source scripts/env.sh
  echo "[try-gcs] building air and gcs-tui (release)"
  cargo build --release --quiet -p air -p gcs-tui
  target="${CARGO_TARGET_DIR:-target}"
  AIR="$target/release/air"
  GCS_TUI="$target/release/gcs-tui"
fi
command -v tmux >/dev/null || { echo "[try-gcs] tmux is missing: run scripts/setup.sh (or apt-get install tmux)"; exit 1; }
[ -n "${ORT_DYLIB_PATH:-}" ] || source scripts/env.sh

tmux kill-session -t "$session" 2>/dev/null || true
# 162 columns: two panes of 80 and 81, so gcs-tui gets the 80x24 it is made for.
tmux new-session -d -s "$session" -x 162 -y 26 \
  "$AIR sim --wait-for-gcs --ground $ground --run-dir ${RUN_DIR:-runs/try-gcs-$(date +%s)}; echo '[air exited]'; sleep 600"
tmux set-option -t "$session" remain-on-exit on >/dev/null
sleep 1
tmux split-window -h -t "$session" "$GCS_TUI --connect udp:$ground; echo '[gcs-tui exited]'; sleep 600"

if [ "$check" = 0 ]; then
  exec tmux attach -t "$session"
fi

air_pane="$session:0.0"
gcs_pane="$session:0.1"
show() {
  echo "----- air (left pane) -----"; tmux capture-pane -p -t "$air_pane" | sed -e :a -e '/^\n*$/{$d;N;ba' -e '}'
  echo "----- gcs-tui (right pane) -----"; tmux capture-pane -p -t "$gcs_pane"
}
# wait_for PANE TEXT SECONDS: poll the pane's screen until TEXT shows.
wait_for() {
  local pane=$1 text=$2 limit=$3 t=0
  while ! tmux capture-pane -p -t "$pane" | grep -qF -- "$text"; do
    sleep 0.5; t=$((t + 1))
    if [ "$t" -ge $((limit * 2)) ]; then
      echo "[try-gcs] FAILED: no \"$text\" after ${limit} s"; show; tmux kill-session -t "$session"; exit 1
    fi
  done
}
finish() { show; tmux kill-session -t "$session" 2>/dev/null || true; }

wait_for "$gcs_pane" "waiting for start" 40
# Arm (with the confirm prompt); PX4 refuses while its estimator warms up, so ask again.
for _ in 1 2 3 4 5 6; do
  tmux send-keys -t "$gcs_pane" a
  sleep 0.3
  tmux send-keys -t "$gcs_pane" y
  sleep 1.5
  tmux capture-pane -p -t "$gcs_pane" | grep -qF "ARMED" && break
done
wait_for "$gcs_pane" "ARMED" 5
tmux send-keys -t "$gcs_pane" s
wait_for "$gcs_pane" "start: accepted" 5
wait_for "$gcs_pane" "track  gate 1/2  tag 0" 40
sleep 2
wait_for "$gcs_pane" "|e| 0." 5
tmux send-keys -t "$gcs_pane" x
wait_for "$gcs_pane" "abort: accepted" 5
wait_for "$gcs_pane" "disarmed" 30
wait_for "$air_pane" "outcome: aborted" 30
echo "[try-gcs] OK: armed, started, tracked tag 0, aborted, landed"
finish
