"""SLAM building blocks with exact answers: features, pyramid mosaic, patch search, keyframe
rules, the state machine, the config and the map's bookkeeping."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from monoexplore.config import from_mapping
from monoexplore.errors import ConfigError, SensorError
from monoexplore.slam import KeyframePolicy, SlamConfig, SlamState, TrackingQuality
from monoexplore.slam.features import detect_corners, grid_best, patch_descriptors
from monoexplore.slam.keyframe_policy import nearest_keyframes, need_keyframe
from monoexplore.slam.map import KeyFrame, SlamMap
from monoexplore.slam.patch_search import (
    align,
    grid_search,
    sample,
    templates_from_samples,
    warped_template_coords,
)
from monoexplore.slam.pyramid import (
    brighten,
    build_mosaic,
    build_pyramid,
    small_blurry_image,
    to_grey,
)
from monoexplore.slam.se3 import so3_exp
from monoexplore.slam.state import TRANSITIONS, Outcome, classify_quality, transition
from monoexplore.slam.types import SlamEvent


def texture(seed: int = 0, shape=(240, 320)) -> np.ndarray:
    rng = np.random.default_rng(seed)
    img = cv2.GaussianBlur(rng.random(shape).astype(np.float32), (0, 0), 2.0)
    img = (img - img.min()) / (img.max() - img.min()) * 255
    return img.astype(np.uint8)


def shifted(img: np.ndarray, dx: float, dy: float) -> np.ndarray:
    M = np.array([[1.0, 0.0, dx], [0.0, 1.0, dy]])
    return cv2.warpAffine(img, M, img.shape[::-1], flags=cv2.INTER_CUBIC,
                          borderMode=cv2.BORDER_REFLECT)


# --- features and pyramid ----------------------------------------------------------------------


def test_corners_are_spread_and_scaled_to_level_zero() -> None:
    levels = build_pyramid(texture(1), 3)
    c = detect_corners(levels, 8, 20.0, 20, 500, 8)
    assert len(c) > 50 and set(np.unique(c.level)) <= {0, 1, 2}
    lv0 = c.px[c.level == 0]
    cells = set(map(tuple, (lv0 // 20).astype(int)))
    assert len(cells) == len(lv0)  # one per cell
    assert (c.px[:, 0] < 320).all() and (c.px[:, 1] < 240).all()
    assert (c.score >= 20.0).all()


def test_blank_image_has_no_corners() -> None:
    levels = build_pyramid(np.full((240, 320), 128, np.uint8), 3)
    assert len(detect_corners(levels, 8, 20.0, 20, 500, 8)) == 0


def test_grid_best_keeps_the_top_score_per_cell() -> None:
    pts = np.array([[1.0, 1.0], [2.0, 2.0], [25.0, 1.0]])
    keep = grid_best(pts, np.array([1.0, 5.0, 2.0]), 10, 10)
    assert sorted(keep.tolist()) == [1, 2]


def test_descriptor_dot_product_is_zncc() -> None:
    img = texture(2)
    levels = build_pyramid(img, 2)
    c = detect_corners(levels, 8, 20.0, 20, 50, 8)
    bright = build_pyramid(np.clip(img.astype(int) * 0.8 + 20, 0, 255).astype(np.uint8), 2)
    d1 = patch_descriptors(levels, c, 8)
    d2 = patch_descriptors(bright, c, 8)
    assert np.allclose((d1 * d2).sum(1), 1.0, atol=0.02)  # gain/bias invariant


def test_mosaic_maps_levels_both_ways() -> None:
    levels = build_pyramid(texture(3), 4)
    m = build_mosaic(levels)
    px0 = np.array([[100.0, 60.0], [100.0, 60.0], [100.0, 60.0], [100.0, 60.0]])
    lv = np.array([0, 1, 2, 3])
    mm = m.to_mosaic(px0, lv)
    assert np.allclose(m.from_mosaic(mm, lv), px0)
    for k in range(4):
        x, y = np.round(mm[k]).astype(int)
        sx, sy = np.round(px0[k] / 2**k).astype(int)
        assert m.image[y, x] == levels[k][sy, sx]


def test_to_grey_rejects_wrong_images() -> None:
    good = np.zeros((36, 64, 3), np.uint8)
    assert to_grey(good, 64, 36).shape == (36, 64)
    for bad, msg in [
        (np.zeros((36, 63, 3), np.uint8), "63x36"),
        (np.zeros((36, 64, 3), np.float32), "uint8"),
        (np.zeros((36, 64, 4), np.uint8), "shape"),
        ([[0]], "NumPy"),
    ]:
        with pytest.raises(SensorError, match=msg):
            to_grey(bad, 64, 36)


def test_small_blurry_images_are_unit_norm() -> None:
    a = small_blurry_image(texture(4), (64, 36), 2.0)
    assert a.shape == (64 * 36,) and np.linalg.norm(a) == pytest.approx(1.0, abs=1e-5)


# --- patch search ------------------------------------------------------------------------------


def one_level(img: np.ndarray):
    m = build_mosaic((img,))
    n = 1
    return m, np.zeros((n, 2)), np.array([[img.shape[1] - 1.0, img.shape[0] - 1.0]])


def templates_at(img: np.ndarray, pts: np.ndarray, A: np.ndarray | None = None):
    A = np.tile(np.eye(2), (len(pts), 1, 1)) if A is None else A
    return templates_from_samples(sample(img, warped_template_coords(pts, A, 8)), 8)


@pytest.mark.parametrize("dx,dy", [(0.3, -0.4), (2.7, 1.2), (-2.0, 0.8)])
def test_alignment_recovers_a_subpixel_shift(dx: float, dy: float) -> None:
    """Within the basin of an 8x8 patch (a few pixels), to ~0.1 px: bilinear sampling of the
    image leaves a bias of a few hundredths of a pixel."""
    img = texture(5)
    moved = shifted(img, dx, dy).astype(np.float32)
    pts = np.array([[80.0, 60.0], [160.5, 120.25], [240.0, 90.0]])
    tpl = templates_at(img, pts)
    lo, hi = np.zeros((3, 2)), np.tile([319.0, 239.0], (3, 1))
    pos, score, ok = align(moved, tpl, pts, lo, hi)
    assert ok.all() and (score > 0.98).all()
    assert np.allclose(pos - pts, [dx, dy], atol=0.1)


def test_alignment_follows_an_affine_warp_given_the_warp() -> None:
    img = texture(6)
    R = so3_exp(np.array([0.0, 0.0, 0.15]))[:2, :2] * 1.2  # rotate and zoom the view
    c = np.array([160.0, 120.0])
    M = np.hstack([R, (c - R @ c)[:, None]])
    view = cv2.warpAffine(img, M, img.shape[::-1], flags=cv2.INTER_CUBIC).astype(np.float32)
    pts = np.array([[150.0, 110.0], [175.0, 130.0]])
    truth = pts @ R.T + (c - R @ c)
    A = np.tile(np.linalg.inv(R), (2, 1, 1))  # current offset -> source offset
    tpl = templates_at(img, pts, A)
    lo, hi = np.zeros((2, 2)), np.tile([319.0, 239.0], (2, 1))
    start = truth + np.array([1.5, -1.0])
    pos, score, ok = align(view, tpl, start, lo, hi)
    assert ok.all() and (score > 0.95).all()
    assert np.allclose(pos, truth, atol=0.1)
    plain = templates_at(img, pts)  # without the warp the match is poor
    _, s_plain, _ = align(view, plain, start, lo, hi)
    assert (s_plain < score).all()


def test_grid_search_finds_a_large_offset() -> None:
    img = texture(7)
    moved = shifted(img, 5.0, -4.0).astype(np.float32)
    pts = np.array([[100.0, 100.0], [200.0, 150.0]])
    tpl = templates_at(img, pts)
    lo, hi = np.zeros((2, 2)), np.tile([319.0, 239.0], (2, 1))
    best, score = grid_search(moved, tpl, pts, 6, lo, hi)
    assert np.allclose(best - pts, [5.0, -4.0], atol=0.51) and (score > 0.95).all()


def test_textureless_templates_are_invalid() -> None:
    flat = np.full((100, 100), 90, np.uint8)
    tpl = templates_at(flat, np.array([[50.0, 50.0]]))
    assert not tpl.valid[0]


# --- keyframe policies -------------------------------------------------------------------------


def cam(yaw_deg: float, x: float = 0.0) -> np.ndarray:
    """T_cw of a camera at (x, 0, 0) turned about its vertical (y) axis."""
    R = so3_exp(np.array([0.0, np.deg2rad(yaw_deg), 0.0]))
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, -R @ np.array([x, 0.0, 0.0])
    return T


def test_ptam_policy_needs_distance_from_every_keyframe() -> None:
    kfs = np.array([cam(0.0, 0.0)])
    assert not need_keyframe(KeyframePolicy.PTAM, cam(90.0, 0.1), kfs, 4.0, 0.075)
    assert need_keyframe(KeyframePolicy.PTAM, cam(0.0, 0.4), kfs, 4.0, 0.075)  # 0.4 > 0.3


def test_orientation_policy_keeps_new_orientations() -> None:
    kfs = np.array([cam(0.0, 0.0)])
    pol = KeyframePolicy.ORIENTATION
    assert need_keyframe(pol, cam(40.0, 0.1), kfs, 4.0, 0.075, 30.0)  # nothing looks that way
    assert not need_keyframe(pol, cam(20.0, 0.1), kfs, 4.0, 0.075, 30.0)  # similar and near
    assert need_keyframe(pol, cam(20.0, 0.4), kfs, 4.0, 0.075, 30.0)  # similar but far
    # depth-dependent: the same 0.4 m is near in a deep scene
    assert not need_keyframe(pol, cam(20.0, 0.4), kfs, 8.0, 0.075, 30.0)


def test_nearest_keyframes_rank_by_position_and_direction() -> None:
    kfs = np.array([cam(0.0, 2.0), cam(90.0, 0.0), cam(5.0, 0.1)])
    assert nearest_keyframes(cam(0.0, 0.0), kfs, 4.0, 2).tolist() == [2, 0]


# --- state machine, quality, config ------------------------------------------------------------


def test_quality_thresholds_follow_tum_ardrone() -> None:
    assert classify_quality(100, 1000, 0.15, 0.3, 30, 12) is TrackingQuality.LOST
    assert classify_quality(200, 1000, 0.15, 0.3, 30, 12) is TrackingQuality.POOR
    assert classify_quality(400, 1000, 0.15, 0.3, 30, 12) is TrackingQuality.GOOD
    assert classify_quality(20, 25, 0.15, 0.3, 30, 12) is TrackingQuality.POOR  # too few
    assert classify_quality(0, 0, 0.15, 0.3, 30, 12) is TrackingQuality.LOST


def test_one_event_per_loss_and_per_recovery() -> None:
    assert transition(SlamState.TRACKING, Outcome.LOSS) == (SlamState.LOST, (SlamEvent.LOST,))
    assert transition(SlamState.LOST, Outcome.RELOC_FAIL) == (SlamState.LOST, ())
    assert transition(SlamState.LOST, Outcome.RELOC_OK) == (
        SlamState.TRACKING, (SlamEvent.RELOCALISED,))
    with pytest.raises(ValueError, match="no SLAM transition"):
        transition(SlamState.INITIALISING, Outcome.LOSS)
    events = [e for _, ev in TRANSITIONS.values() for e in ev]
    assert events.count(SlamEvent.LOST) == 1 and events.count(SlamEvent.RELOCALISED) == 1


def test_config_loads_strictly() -> None:
    cfg = from_mapping(SlamConfig, {"keyframe_policy": "ptam", "quality_good": 0.4})
    assert cfg.keyframe_policy is KeyframePolicy.PTAM and cfg.quality_good == 0.4
    with pytest.raises(ConfigError, match="unknown"):
        from_mapping(SlamConfig, {"qualty_good": 0.4})
    with pytest.raises(ConfigError, match="quality_lost"):
        SlamConfig(quality_lost=0.5, quality_good=0.3)
    with pytest.raises(ConfigError, match="not one of"):
        from_mapping(SlamConfig, {"keyframe_policy": "sometimes"})


# --- map bookkeeping ---------------------------------------------------------------------------


def test_map_counts_observations_and_culls_consistently() -> None:
    m = SlamMap()
    levels = build_pyramid(texture(8), 2)
    mosaic = build_mosaic(levels, np.uint8)
    kf0 = KeyFrame(m.new_keyframe_id(), 0, np.eye(4), levels, mosaic, np.zeros(4))
    kf1 = KeyFrame(m.new_keyframe_id(), 1, cam(0.0, 0.2), levels, mosaic, np.zeros(4))
    pid = m.add_points(np.array([[0, 0, 3.0], [1, 0, 3.0], [0, 1, 3.0]]), kf0.id,
                       np.zeros((3, 2)), np.zeros(3, int))
    kf0.add_observations(pid, np.zeros((3, 2)), np.zeros(3, int))
    kf1.add_observations(pid[:2], np.zeros((2, 2)), np.zeros(2, int))
    m.add_keyframe(kf0)
    m.add_keyframe(kf1)
    snap = m.snapshot()
    assert snap.n_obs.tolist() == [2, 2, 1]
    assert sorted(snap.obs_keyframe_id[snap.obs_point_index == 0].tolist()) == [0, 1]
    m.remove_points(pid[1:2])
    snap = m.snapshot()
    assert snap.point_ids.tolist() == [0, 2] and len(kf1.obs_pid) == 1
    assert np.allclose(snap.keyframe_poses[1][:3, 3], [0.2, 0.0, 0.0])  # T_world_cam
    view = m.tracking_view()
    assert np.allclose(view.src_P, view.xyz)  # source keyframe 0 is the world frame


def test_a_dark_frame_is_brightened_by_one_gain_and_a_bright_one_left_alone() -> None:
    rng = np.random.default_rng(0)
    dark = rng.integers(5, 35, size=(64, 96)).astype(np.uint8)  # mean ~20
    out = brighten(dark, 50.0, 3.0)
    gain = 50.0 / float(dark[::4, ::4].mean())
    np.testing.assert_array_equal(out, np.clip(np.round(dark * gain), 0, 255).astype(np.uint8))
    very_dark = (dark // 8).astype(np.uint8)  # mean ~2: the gain is capped
    np.testing.assert_array_equal(brighten(very_dark, 50.0, 3.0), very_dark * 3)
    bright = (dark + 60).astype(np.uint8)
    assert brighten(bright, 50.0, 3.0) is bright
    assert brighten(dark, 50.0, 1.0) is dark  # max gain 1: off


def test_brightening_lets_the_corners_of_a_dark_textured_view_through() -> None:
    rng = np.random.default_rng(1)
    tex = cv2.GaussianBlur(rng.integers(0, 255, size=(240, 320)).astype(np.float32), (0, 0), 1.2)
    tex = (tex - tex.min()) / (tex.max() - tex.min())
    dark = np.round(8 + 36 * tex).astype(np.uint8)  # a textured wall in poor light
    c = SlamConfig()

    def n_corners(img: np.ndarray) -> int:
        return len(detect_corners(build_pyramid(img, 1), c.fast_threshold,
                                  c.shi_tomasi_min_score, c.feature_cell_px, 500, 8))

    assert n_corners(brighten(dark, c.exposure_target_mean, c.exposure_max_gain)) > 2 * max(
        1, n_corners(dark))


def test_sample_is_opencv_bilinear_remap_with_separate_maps() -> None:
    """``sample`` hands OpenCV one two-channel map; it must give exactly the samples of the
    reference form (separate x and y maps), inside the image, on its border and outside it
    (replicated), and exactly the bilinear value at a known point."""
    rng = np.random.default_rng(3)
    img = rng.uniform(0, 255, (60, 80)).astype(np.float32)
    coords = np.concatenate([rng.uniform(-5, 85, (7, 49, 1)), rng.uniform(-5, 65, (7, 49, 1))],
                            axis=2).astype(np.float32)
    ref = cv2.remap(img, np.ascontiguousarray(coords[..., 0]),
                    np.ascontiguousarray(coords[..., 1]), cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_REPLICATE)
    assert np.array_equal(sample(img, coords), ref)
    flat = np.ones((4, 4), np.float32) * np.arange(4, dtype=np.float32)  # value = x
    assert sample(flat, np.array([[[1.5, 2.0]]], np.float32))[0, 0] == pytest.approx(1.5)
    assert sample(img, np.zeros((0, 49, 2), np.float32)).shape == (0, 49)
