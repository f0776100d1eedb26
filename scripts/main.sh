#!/usr/bin/env bash
# Set everything up and run the main job: an autonomous exploration of the built-in `airlab`
# room (seed 1), writing report.json, map.png, coverage.png and run.mcap to runs/airlab.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh --no-dev
export MUJOCO_GL="${MUJOCO_GL:-egl}"
export PYOPENGL_PLATFORM="${PYOPENGL_PLATFORM:-egl}"
exec .venv/bin/monoexplore explore --room airlab --seed 1 --out runs/airlab --force "$@"
