import enum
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
