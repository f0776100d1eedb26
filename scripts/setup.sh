#!/usr/bin/env bash
# Set up monoexplore on a Debian machine with Python 3.11: system libraries for headless
# MuJoCo rendering (EGL + Mesa's software rasteriser), a virtual environment in .venv, and the
# package with its dev extras. Idempotent: a second run only checks and returns.
#   usage: scripts/setup.sh [--no-dev]
set -euo pipefail
cd "$(dirname "$0")/.."

extras="[dev]"
[ "${1:-}" = "--no-dev" ] && extras=""

say() { printf '[setup] %s\n' "$*"; }

# 1. System libraries (EGL, Mesa DRI incl. llvmpipe, GL dispatch).
need_pkgs=()
for p in libegl1 libgl1-mesa-dri libopengl0; do
  dpkg -s "$p" >/dev/null 2>&1 || need_pkgs+=("$p")
done
if [ ${#need_pkgs[@]} -gt 0 ]; then
  say "installing system packages: ${need_pkgs[*]}"
  SUDO=""
  [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need_pkgs[@]}" >/dev/null
fi

# 1b. Debian's chromium for the ground station's browser tests (Playwright drives it through
#     executable_path=/usr/bin/chromium; `playwright install` is never needed).
if [ "${extras}" = "[dev]" ] && [ ! -x /usr/bin/chromium ]; then
  say "installing Debian's chromium (ground-station browser tests)"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq chromium >/dev/null
fi

# 2. Python 3.11.
PY="${PYTHON:-}"
if [ -z "$PY" ]; then
  for cand in python3.11 python3; do
    if command -v "$cand" >/dev/null 2>&1 && \
       "$cand" -c 'import sys; sys.exit(0 if sys.version_info[:2] == (3, 11) else 1)'; then
      PY="$cand"; break
    fi
  done
fi
if [ -z "$PY" ]; then
  say "Python 3.11 not found; installing Debian's python3.11"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq python3.11 python3.11-venv >/dev/null
  PY=python3.11
fi

# 3. Virtual environment + package (re-installed only when pyproject.toml changed).
if [ ! -x .venv/bin/python ]; then
  say "creating .venv with $($PY --version)"
  "$PY" -m venv .venv
fi
stamp=".venv/.monoexplore-installed${extras}"
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
  say "installing monoexplore${extras} into .venv (first run takes a minute)"
  .venv/bin/python -m pip install -q --upgrade pip >/dev/null 2>&1 || true
  .venv/bin/python -m pip install -q -e ".${extras}" 2>&1 | grep -vE '^(WARNING: Location|  )' || true
  if [ "${extras}" = "[dev]" ]; then
    # a Tello client we did not write, for the emulator's tests; --no-deps: its
    # opencv-python pin would fight our opencv-python-headless (it needs only av and numpy)
    .venv/bin/python -m pip install -q --no-deps "djitellopy==2.5.0" 2>&1 \
      | grep -vE '^(WARNING: Location|  )' || true
  fi
  .venv/bin/python -c "import monoexplore, mujoco, cv2, av"
  touch "$stamp"
fi
say "ready: $(.venv/bin/python --version), $(.venv/bin/python -c 'import mujoco; print("mujoco", mujoco.__version__)')"
