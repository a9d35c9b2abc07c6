#!/usr/bin/env bash
# Load a dataset with LeRobot's own LeRobotDataset, in an environment of its own (.venv-lerobot):
# lerobot-dataset 0.4.4 pins numpy < 2.3 and OpenCV < 4.13, which would downgrade the project's .venv.
#   bash scripts/check_lerobot.sh [outputs/pipeline/collect/dataset]
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x .venv-lerobot/bin/python ]; then
  "${PYTHON:-python3}" -m venv .venv-lerobot
  .venv-lerobot/bin/pip install -q "lerobot-dataset==0.4.4" "torch>=2.5,<2.15" "torchvision>=0.20,<0.30"
fi
.venv-lerobot/bin/python scripts/check_lerobot.py "${1:-outputs/pipeline/collect/dataset}"
