import enum
import re
from dataclasses import dataclass, field

import pytest

from monoexplore.config import from_mapping, to_mapping
from monoexplore.errors import ConfigError


class Mode(enum.StrEnum):
    A = "a"
    B = "b"


@dataclass(frozen=True)
class Inner:
    gain: float = 0.5
    steps: int = 3


@dataclass(frozen=True)
class Outer:
    dt_s: float = 0.005
    mode: Mode = Mode.A
    inner: Inner = field(default_factory=Inner)
    limits: tuple[float, float] = (-1.0, 1.0)
    name: str | None = None


def test_defaults_and_overrides() -> None:
    assert from_mapping(Outer, None) == Outer()
    cfg = from_mapping(Outer, {"dt_s": 0.01, "mode": "b", "inner": {"steps": 5}, "limits": [0, 2]})
    assert cfg == Outer(dt_s=0.01, mode=Mode.B, inner=Inner(steps=5), limits=(0.0, 2.0))
    assert from_mapping(Outer, to_mapping(cfg)) == cfg


@pytest.mark.parametrize(
    ("data", "needle"),
    [
        ({"dt": 0.01}, "unknown config key"),
        ({"inner": {"gian": 1.0}}, "inner.gian"),
        ({"dt_s": "fast"}, "dt_s"),
        ({"dt_s": float("nan")}, "finite"),
        ({"inner": {"steps": 2.5}}, "inner.steps"),
        ({"mode": "c"}, "mode"),
        ({"limits": [1.0]}, "limits"),
        ({"dt_s": True}, "dt_s"),
    ],
)
def test_bad_values_name_the_field(data: dict, needle: str) -> None:
    with pytest.raises(ConfigError, match=needle):
        from_mapping(Outer, data)


# --- the mission tree at the edge (issue 12: --config, config show) ---------------------------
def test_the_whole_mission_tree_round_trips_through_yaml() -> None:
    import yaml

    from monoexplore.mission.config import (
        MissionConfig,
        mission_config_from,
        mission_config_yaml,
    )

    cfg = MissionConfig()
    assert mission_config_from(yaml.safe_load(mission_config_yaml(cfg))) == cfg


def test_a_partial_file_changes_only_what_it_names_over_the_mission_defaults(tmp_path) -> None:
    from monoexplore.mission.config import MissionConfig, load_mission_config

    f = tmp_path / "run.yaml"
    f.write_text("explore:\n  raycast:\n    report_max_height_m: 0.3\nmission:\n"
                 "  blind_wait_s: 0\n")
    cfg, base = load_mission_config(f), MissionConfig()
    assert cfg.explore.raycast.report_max_height_m == 0.3 and cfg.mission.blind_wait_s == 0.0
    # the rest is the mission's defaults, not the components' class defaults (the simulator's
    # camera extrinsics live in the mission's fusion default, not in FusionConfig())
    assert cfg.fusion == base.fusion and cfg.fusion.t_body_cam_m == (0.12, 0.0, 0.0)
    assert cfg.explore.raycast.clear_max_height_m == base.explore.raycast.clear_max_height_m
    assert cfg.slam == base.slam


@pytest.mark.parametrize(("text", "message"), [
    ("explore:\n  raycast:\n    nope: 1\n", "unknown config key(s): explore.raycast.nope"),
    ("floor_view:\n  min_ncc: high\n", "floor_view.min_ncc"),
    ("mission:\n  blind_wait_s: -1\n", "blind_wait_s"),
    ("- 1\n- 2\n", "expected a mapping at the top"),
    ("mission: [1\n", "is not valid YAML"),
    ("mission:\n  cruise_height_m: .nan\n", "cruise_height_m"),
])
def test_a_bad_config_file_names_the_problem(tmp_path, text: str, message: str) -> None:
    from monoexplore.mission.config import load_mission_config

    f = tmp_path / "bad.yaml"
    f.write_text(text)
    with pytest.raises(ConfigError, match=re.escape(message)) as info:
        load_mission_config(f)
    assert "\n" not in str(info.value) and str(f) in str(info.value)


def test_cli_config_show_and_a_bad_file_before_take_off(tmp_path, capsys) -> None:
    from monoexplore.cli import main

    f = tmp_path / "run.yaml"
    f.write_text("explore:\n  targets:\n    unknown_clearance_m: 0.6\n")
    assert main(["config", "show", "--config", str(f)]) == 0
    assert "unknown_clearance_m: 0.6" in capsys.readouterr().out
    missing = tmp_path / "none.yaml"
    out = tmp_path / "run"
    assert main(["explore", "--config", str(missing), "--out", str(out), "--quiet"]) == 2
    assert "does not exist" in capsys.readouterr().err and not out.exists()


def test_bench_explore_refuses_a_bad_config_before_any_mission(tmp_path) -> None:
    from monoexplore.bench.explore import bench_explore

    f = tmp_path / "bad.yaml"
    f.write_text("explore:\n  nope: 1\n")
    out = tmp_path / "grid"
    with pytest.raises(ConfigError, match=r"explore\.nope"):
        bench_explore(["airlab"], ["dynamic"], [1], None, out, jobs=0, config_path=f)
    assert not out.exists()


@pytest.mark.parametrize(("yaml_text", "path"), [
    ("control:\n  pid:\n    kp_rp: -1.0\n", "control.pid: "),
    ("slam:\n  pyramid_levels: 1\n", "slam: "),
    ("explore:\n  cloud_filter:\n    radius_m: -1\n", "explore.cloud_filter: "),
    ("mission:\n  brake_release_mps: 5.0\n", "mission.brake_release_mps"),
])
def test_a_bad_value_names_where_it_is_in_the_tree(tmp_path, yaml_text, path):
    """Issue 12: a value a section refuses names its dotted path, not only the class."""
    from monoexplore.errors import ConfigError
    from monoexplore.mission.config import load_mission_config

    f = tmp_path / "bad.yaml"
    f.write_text(yaml_text)
    with pytest.raises(ConfigError) as err:
        load_mission_config(str(f))
    assert path in str(err.value)
