"""``monoexplore record``: a short scripted flight lands on disk as a loadable EuRoC dataset."""

from pathlib import Path

import numpy as np
import pytest

from monoexplore.cli import main
from monoexplore.dataset import EurocDataset
from monoexplore.dataset.euroc import interpolate_positions
from monoexplore.sim.record import record_dataset


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, Path]:
    out = tmp_path_factory.mktemp("rec") / "bare-init"
    summary = record_dataset("bare", "init", 4.0, out, seed=3)
    return summary, out


def test_recorded_dataset_loads_back(dataset: tuple[dict, Path]) -> None:
    summary, out = dataset
    ds = EurocDataset(out)
    assert summary["collisions"] == 0
    assert ds.info["room"] == "bare" and ds.info["trajectory"] == "init"
    # ~30 Hz over take-off (~3 s) plus 4 s of trajectory
    duration = (ds.frames[-1][0] - ds.frames[0][0]) / 1e9
    assert len(ds) == pytest.approx(30 * duration + 1, abs=2)
    _, img = next(ds.images())
    assert img.shape == (360, 640, 3) and img.dtype == np.uint8
    assert np.all(ds.camera_arrivals_ns() > np.array([s for s, _ in ds.frames]))
    gt = ds.groundtruth()
    assert np.all(np.diff(gt.stamps_ns) > 0)
    assert gt.positions[-1, 2] > 0.9  # flying
    nav = ds.navdata()
    assert len(nav) == pytest.approx(200 * (gt.stamps_ns[-1] - nav[0, 0]) / 1e9, rel=0.05)
    # the altimeter agrees with the true height over the bare floor
    alt = ds.altimeter()
    ok = np.isfinite(alt[:, 1])
    true_z = interpolate_positions(gt, alt[ok, 0].astype(np.int64))[:, 2]
    assert np.median(np.abs(alt[ok, 1] - true_z)) < 0.1
    assert summary["max_tracking_error_m"] < 0.15  # after the first 3 s


def test_cli_record_refuses_a_bad_room_cleanly(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("version: 1\nname: x\nceiling: -2\n")
    out = tmp_path / "o"
    code = main(["record", "--room", str(bad), "--trajectory", "init", "--out", str(out)])
    assert code == 2
    err = capsys.readouterr().err
    assert "error" in err and "Traceback" not in err
    assert not out.exists()  # refused before anything was written


def test_identify_refuses_a_flight_without_commands(dataset: tuple[dict, Path], tmp_path: Path):
    import shutil

    from monoexplore.bench.identify import identify_dataset
    from monoexplore.errors import DatasetError

    _, out = dataset
    copy = tmp_path / "nocmd"
    shutil.copytree(out, copy)
    cmd = copy / "mav0" / "cmd0" / "data.csv"
    cmd.write_text(cmd.read_text().splitlines()[0] + "\n")
    with pytest.raises(DatasetError, match="no commands"):
        identify_dataset(copy)
