"""EuRoC/ASL writer and reader round-trip, and clear errors on damaged datasets."""

from pathlib import Path

import numpy as np
import pytest

from monoexplore.dataset import EurocDataset, EurocWriter
from monoexplore.errors import DatasetError
from monoexplore.geometry.camera import ardrone_front_camera
from monoexplore.geometry.transforms import R_BODY_CAM, make_T
from monoexplore.messages import Altimeter, CmdVel, FlightState, Header, Image, Navdata


def _write(root: Path, n: int = 5) -> list[np.ndarray]:
    cam = ardrone_front_camera()
    rng = np.random.default_rng(0)
    frames = []
    with EurocWriter(root, cam, make_T(R_BODY_CAM, [0.2, 0, 0]), {"room": "test"}) as w:
        for i in range(n):
            t = 1_000_000_000 + i * 33_333_333
            img = rng.integers(0, 255, size=(360, 640, 3), dtype=np.uint8)
            frames.append(img)
            w.write_image(Image(Header(i, t, "camera"), img), t + 100_000_000)
            nav = Navdata(
                Header(i, t, "base_link"), 0.01, -0.02, 0.3, 0.1, 0.0, 0.0, 1.0, 99.0,
                FlightState.HOVERING, (0.0, 0.0, 0.1), (0.0, 0.0, 9.81),
            )
            w.write_navdata(nav, t + 30_000_000)
            w.write_altimeter(Altimeter(Header(i, t, "sonar"), 1.0 + 0.01 * i), t + 30_000_000)
            w.write_cmd(t, CmdVel(0.1, 0.0, 0.0, 0.0))
            w.write_groundtruth(t, np.array([i, 0.0, 1.0]), (0.0, 0.0, 0.0, 1.0), np.zeros(3))
    return frames


def test_round_trip(tmp_path: Path) -> None:
    frames = _write(tmp_path / "ds")
    ds = EurocDataset(tmp_path / "ds")
    assert len(ds) == 5
    assert ds.camera == ardrone_front_camera()
    assert np.allclose(ds.T_body_cam[:3, :3], R_BODY_CAM)
    for (stamp, img), ref, k in zip(ds.images(), frames, range(5), strict=True):
        assert stamp == 1_000_000_000 + k * 33_333_333
        assert np.array_equal(img, ref)  # PNG is lossless, RGB order kept
    assert np.array_equal(ds.camera_arrivals_ns() - np.array([s for s, _ in ds.frames]),
                          np.full(5, 100_000_000))
    nav = ds.navdata()
    assert nav.shape == (5, 11) and nav[0, 9] == int(FlightState.HOVERING)
    assert ds.altimeter()[4, 1] == pytest.approx(1.04)
    gt = ds.groundtruth()
    assert gt.stamps_ns.dtype == np.int64 and gt.stamps_ns[1] == 1_033_333_333
    assert np.allclose(gt.positions[:, 0], np.arange(5))
    assert np.allclose(gt.quats_xyzw, [0, 0, 0, 1])
    assert ds.commands()[0, 1] == pytest.approx(0.1)
    assert ds.info["room"] == "test"


def test_damaged_dataset_errors_are_clear(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="mav0"):
        EurocDataset(tmp_path)
    _write(tmp_path / "ds", n=2)
    first = sorted((tmp_path / "ds/mav0/cam0/data").iterdir())[0]
    first.unlink()
    ds = EurocDataset(tmp_path / "ds")
    with pytest.raises(DatasetError, match="unreadable"):
        ds.load_image(0)
    nav = tmp_path / "ds/mav0/navdata0/data.csv"
    nav.write_text(nav.read_text() + "1,2,3\n")
    with pytest.raises(DatasetError, match="columns"):
        ds.navdata()
