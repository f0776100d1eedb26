#!/usr/bin/env bash
# Set everything up and run the main job on the built-in `airlab` room, writing to runs/airlab.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh --no-dev
export MUJOCO_GL="${MUJOCO_GL:-egl}"
export PYOPENGL_PLATFORM="${PYOPENGL_PLATFORM:-egl}"
exec .venv/bin/monoexplore main --room airlab --out runs/airlab "$@"
