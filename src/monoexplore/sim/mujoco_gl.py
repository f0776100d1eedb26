"""MuJoCo, imported with a headless OpenGL backend.

MuJoCo picks its OpenGL backend from ``MUJOCO_GL`` when it is first imported, so every simulator
module imports ``mujoco`` from here: we default to EGL (offscreen, no display needed) unless the
user chose a backend already. The autonomy cores never import this module.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import mujoco

__all__ = ["mujoco"]
