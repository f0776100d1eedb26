"""The small-image shift and the rotation it predicts (issue 15: not only 16:9 frames): each
axis scaled by its own ratio, the vertical turn by fy."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from monoexplore.slam.motion import image_shift, rotation_from_shift
from monoexplore.slam.pyramid import small_blurry_image


def _texture(w: int, h: int) -> np.ndarray:
    rng = np.random.default_rng(3)
    small = rng.integers(0, 255, (h // 16, w // 16)).astype(np.uint8)
    return cv2.GaussianBlur(cv2.resize(small, (w, h), interpolation=cv2.INTER_CUBIC), (0, 0), 3)


@pytest.mark.parametrize("full", [(640, 360), (960, 720), (752, 480)])
def test_the_shift_is_measured_in_full_image_pixels_on_both_axes(full) -> None:
    w, h = full
    big = _texture(w + 200, h + 200)
    dx, dy = 30, 40  # the scene moves right and down by this many full-size pixels
    a = big[100:100 + h, 100:100 + w]
    b = big[100 - dy:100 - dy + h, 100 - dx:100 - dx + w]
    size = (64, 36)  # the config's small image: 16:9 whatever the frame
    shift, response = image_shift(small_blurry_image(a, size, 0.75),
                                  small_blurry_image(b, size, 0.75), size, full)
    assert response > 0.2
    assert abs(shift[0] - dx) < 0.1 * dx + 2 and abs(shift[1] - dy) < 0.1 * dy + 2


def test_the_vertical_turn_uses_fy() -> None:
    R = rotation_from_shift(np.array([0.0, 50.0]), 400.0, 500.0)
    phi = math.atan2(R[2, 1], R[1, 1])  # rotation about the camera's x axis
    assert math.isclose(abs(phi), math.atan2(50.0, 500.0), rel_tol=1e-9)
    R1 = rotation_from_shift(np.array([0.0, 50.0]), 400.0)  # fy defaults to fx
    assert math.isclose(abs(math.atan2(R1[2, 1], R1[1, 1])), math.atan2(50.0, 400.0))
