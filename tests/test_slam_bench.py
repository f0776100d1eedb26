"""``bench_slam`` end to end on a small EuRoC dataset written from the synthetic scene (no
simulator): figures, TUM files, and the error for a dataset of the wrong room."""

from __future__ import annotations

import json

import numpy as np
import pytest

from monoexplore.bench.slam import bench_slam, rotation_alignment
from monoexplore.dataset import EurocWriter
from monoexplore.errors import ConfigError, DatasetError
from monoexplore.eval.trajectory import read_tum
from monoexplore.geometry.transforms import R_BODY_CAM, make_T, matrix_to_quat
from monoexplore.geometry.transforms import invert_T as invert
from monoexplore.messages import Header, Image
from monoexplore.slam.se3 import so3_exp
from test_slam_scene import box_room, sideways_then_arc

DT_NS = 33_333_333


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("synthetic_euroc")
    scene = box_room()
    T_body_cam = make_T(R_BODY_CAM, np.zeros(3))
    traj = sideways_then_arc(100)[:45]
    with EurocWriter(root, scene.camera, T_body_cam, {"room": "box", "trajectory": "arc"}) as w:
        for i, T in enumerate(traj):
            stamp = (i + 1) * DT_NS
            w.write_image(Image(Header(i, stamp, "camera"), scene.render(T)), stamp)
        for k in range(0, 47 * 10):  # ground truth at 300 Hz, body frame
            t = k * DT_NS // 10
            i = min(max(t / DT_NS - 1, 0), len(traj) - 1)
            T = traj[round(i)]
            T_wb = T @ invert(T_body_cam)
            w.write_groundtruth(t, T_wb[:3, 3], matrix_to_quat(T_wb[:3, :3]), np.zeros(3))
    return root, traj


def test_bench_writes_figures_and_trajectories(dataset, tmp_path) -> None:
    root, traj = dataset
    out = tmp_path / "slam.json"
    res = bench_slam("box", "arc", str(out), dataset_dir=str(root), inline_mapper=True,
                     realtime=False)
    saved = json.loads(out.read_text())
    for key in ("ate_sim3_rmse_m", "tracked_fraction", "lost_events", "relocalisations",
                "track_ms_p50", "track_ms_p95", "keyframes", "map_points", "path_length_m"):
        assert key in saved and saved[key] == res[key]
    assert res["tracked_fraction"] == 1.0 and res["lost_events"] == 0
    assert res["ate_sim3_rmse_m"] < 0.02  # truth is sampled at the nearest frame: ~1 cm steps
    assert res["wild_good_frames"] == 0 and res["keyframes"] >= 2
    first = round(res["init_time_s"] * 30)  # the path is counted from the initialisation
    path = sum(np.linalg.norm(traj[i + 1][:3, 3] - traj[i][:3, 3])
               for i in range(first, len(traj) - 1))
    assert res["path_length_m"] == pytest.approx(path, rel=0.05)
    stamps, poses = read_tum(res["true_tum"])
    assert len(stamps) == 45 and np.allclose(poses[10], traj[10], atol=1e-6)
    est_stamps, _ = read_tum(res["est_tum"][0])
    assert len(est_stamps) == 45 - first


def test_bench_rejects_a_dataset_of_another_room(dataset, tmp_path) -> None:
    root, _ = dataset
    with pytest.raises(DatasetError, match="room 'box'"):
        bench_slam("airlab", "arc", str(tmp_path / "x.json"), dataset_dir=str(root))
    with pytest.raises(ConfigError, match="keyframe policy"):
        bench_slam("box", "arc", str(tmp_path / "x.json"), keyframe_policy="often",
                   dataset_dir=str(root))


def test_an_existing_dataset_decides_its_room_and_trajectory(dataset, tmp_path) -> None:
    """Issue 12: ``bench slam --dataset DIR`` needed ``--trajectory`` (and ``--room``) to
    repeat what the dataset already says; now they are read from it."""
    root, _ = dataset
    res = bench_slam(None, None, str(tmp_path / "slam.json"), dataset_dir=str(root),
                     inline_mapper=True, realtime=False)
    assert (res["room"], res["trajectory"]) == ("box", "arc")
    with pytest.raises(DatasetError, match="trajectory 'arc', not 'survey'"):
        bench_slam(None, "survey", str(tmp_path / "y.json"), dataset_dir=str(root))


def test_bench_slam_benchmarks_the_slam_part_of_a_config_file(dataset, tmp_path) -> None:
    from monoexplore.cli import main

    root, _ = dataset
    f = tmp_path / "run.yaml"
    f.write_text("slam:\n  fast_threshold: 13\n  keyframe_policy: ptam\n")
    out = tmp_path / "slam.json"
    assert main(["bench", "slam", "--dataset", str(root), "--inline-mapper", "--config", str(f),
                 "--json", str(out)]) == 0
    saved = json.loads(out.read_text())
    assert saved["config"]["fast_threshold"] == 13 and saved["keyframe_policy"] == "ptam"
    assert main(["bench", "slam", "--dataset", str(root), "--inline-mapper", "--config", str(f),
                 "--keyframe-policy", "orientation", "--json", str(out)]) == 0
    assert json.loads(out.read_text())["keyframe_policy"] == "orientation"  # the flag wins


def test_rotation_alignment_recovers_a_frame_rotation() -> None:
    rng = np.random.default_rng(0)
    Q = so3_exp(np.array([0.3, -1.0, 2.0]))
    ref = np.array([make_T(so3_exp(rng.normal(size=3)), rng.normal(size=3)) for _ in range(20)])
    est = ref.copy()
    est[:, :3, :3] = np.einsum("ij,njk->nik", Q.T, ref[:, :3, :3])
    assert np.allclose(rotation_alignment(est, ref), Q, atol=1e-9)


def test_wild_good_frames_count_only_good_frames_far_off_after_alignment() -> None:
    """40 frames on a line, estimated exactly (any Sim(3) frame) except frame 30, 0.5 m off:
    GOOD it is one wild GOOD frame; published as POOR it is not counted."""
    from monoexplore.bench.slam import SlamRun, evaluate
    from monoexplore.slam import TrackingQuality, TrackResult
    from monoexplore.slam.types import SlamState

    n = 40
    T_true = np.array([make_T(np.eye(3), [0.1 * i, 0.02 * i * i / n, 1.0]) for i in range(n)])
    S = make_T(so3_exp(np.array([0.1, 0.2, -0.3])), [1.0, -2.0, 0.5])
    est = np.array([S @ T for T in T_true])
    est[:, :3, 3] *= 0.5  # another scale
    est[30, :3, 3] += [0.25, 0.0, 0.0]  # 0.5 m at the true scale

    def run(q30: TrackingQuality) -> dict:
        res = [TrackResult(i, est[i], q30 if i == 30 else TrackingQuality.GOOD,
                           SlamState.TRACKING, 50, 60, (), 0, 0) for i in range(n)]
        z = np.zeros(n)
        run = SlamRun(np.arange(n, dtype=np.int64), res, z, z, 2, 100, 0, 0, 0)
        return evaluate(run, T_true)

    good, poor = run(TrackingQuality.GOOD), run(TrackingQuality.POOR)
    assert good["wild_good_frames"] == 1 and poor["wild_good_frames"] == 0
    assert good["wild_threshold"] == {"position_m": 0.3, "rotation_deg": 10.0}
    assert good["good_position_error_max_m"] > 0.3 > poor["good_position_error_max_m"]


def test_bench_ate_agrees_with_evo(dataset, tmp_path) -> None:
    """The JSON's Sim(3) ATE is what ``evo_ape tum true.tum est.tum -as`` computes from the TUM
    files written beside it (evo's own reader, association and Umeyama alignment)."""
    from evo.core import metrics, sync
    from evo.tools import file_interface

    root, _ = dataset
    res = bench_slam("box", "arc", str(tmp_path / "slam.json"), dataset_dir=str(root),
                     inline_mapper=True, realtime=False)
    assert len(res["est_tum"]) == 1
    ref = file_interface.read_tum_trajectory_file(res["true_tum"])
    est = file_interface.read_tum_trajectory_file(res["est_tum"][0])
    ref, est = sync.associate_trajectories(ref, est, max_diff=0.005)
    est.align(ref, correct_scale=True)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((ref, est))
    evo_rmse = ape.get_statistic(metrics.StatisticsType.rmse)
    assert evo_rmse > 0
    assert res["ate_sim3_rmse_m"] == pytest.approx(evo_rmse, rel=0.02, abs=1e-4)
