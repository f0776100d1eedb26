"""Issue 13: ``bench explore --ray`` runs the missions as Ray tasks and gives the same per-run
results as the local process runner (deterministic mode: the inline mapper); a failed task
is a failed row with its error, not a lost one."""

from __future__ import annotations

import pytest

from monoexplore.bench.explore import RunSpec, run_grid

pytestmark = pytest.mark.slow
ray = pytest.importorskip("ray", reason="pip install 'ray>=2.40'")

FIELDS = ("outcome", "coverage", "collisions", "min_clearance_m", "unscaled_flight_s",
          "flight_time_s", "stop_reason")


def _grid(root, cfg):
    return [RunSpec(room, "dynamic", seed, root / f"{room}-{seed}", 5.0, str(cfg))
            for room in ("airlab", "bare") for seed in (1, 2)]


def test_ray_tasks_give_the_same_runs_as_local_processes(tmp_path):
    cfg = tmp_path / "det.yaml"
    cfg.write_text("inline_mapper: true\n")  # deterministic: a fixed seed gives the same run
    local = run_grid(_grid(tmp_path / "local", cfg), jobs=1)
    on_ray = run_grid(_grid(tmp_path / "ray", cfg), jobs=2, ray_address="")
    assert len(local) == len(on_ray) == 4
    for (a, _), (b, _) in zip(local, on_ray, strict=True):
        assert not a.failed and not b.failed, (a.error, b.error)
        assert (a.room, a.seed) == (b.room, b.seed)
        assert {f: getattr(a, f) for f in FIELDS} == {f: getattr(b, f) for f in FIELDS}
    assert all((tmp_path / "ray" / f"{r}-{s}" / "report.json").is_file()
               for r in ("airlab", "bare") for s in (1, 2))


def test_a_failed_ray_task_is_a_failed_row_with_its_error(tmp_path):
    grid = [RunSpec("no_such_room", "dynamic", 1, tmp_path / "x", 5.0)]
    ((row, report),) = run_grid(grid, jobs=1, ray_address="")
    assert row.failed and report is None
    assert "no_such_room" in row.error
