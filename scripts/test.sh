#!/usr/bin/env bash
# Set everything up (scripts/setup.sh) and run the whole test suite: ruff, the import
# contracts (no ground truth in the autonomy stack) and pytest, on both cores.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export MUJOCO_GL="${MUJOCO_GL:-egl}"
export PYOPENGL_PLATFORM="${PYOPENGL_PLATFORM:-egl}"
exec .venv/bin/python -m pytest -n 2 -q "$@"
