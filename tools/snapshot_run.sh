#!/usr/bin/env bash
# Copy a training run's resumable state into training/NAME for committing: latest.pt (the
# full training state), config.json, log.jsonl and a fresh progress.png.
#   tools/snapshot_run.sh RUN_DIR NAME
set -euo pipefail
cd "$(dirname "$0")/.."
run="$1"; name="$2"
mkdir -p "training/$name"
cp "$run/latest.pt" "$run/config.json" "$run/log.jsonl" "training/$name/"
.venv/bin/python tools/plot_training.py "training/$name" >/dev/null
