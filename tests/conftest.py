"""Test-wide settings: headless EGL rendering, one BLAS thread, a hypothesis profile for CI."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import pytest
from hypothesis import settings
from threadpoolctl import threadpool_limits

settings.register_profile("ci", max_examples=60, deadline=None)
settings.load_profile("ci")


@pytest.fixture(scope="session", autouse=True)
def _one_blas_thread():
    """OpenBLAS's two threads on this 2-core machine make small NumPy calls 1000x slower under
    load (a 12,000-element norm: 8.6 ms vs 7 us); tests run with one BLAS thread."""
    with threadpool_limits(1, "blas"):
        yield
