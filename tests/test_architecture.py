"""The package boundaries: ruff is clean, the import contracts hold (no ground truth in the
autonomy stack), and no autonomy module reaches the simulator by any import spelling."""

from __future__ import annotations

import ast
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "monoexplore"
AUTONOMY = ("slam", "fusion", "control", "explore", "drone")
GROUND_TRUTH = ("monoexplore.sim", "monoexplore.world", "monoexplore.eval", "mujoco")


def _tool(name: str) -> str:
    exe = Path(sys.executable).parent / name
    found = str(exe) if exe.exists() else shutil.which(name)
    if not found:
        pytest.fail(f"{name} is not installed (pip install -e '.[dev]')")
    return found


def test_ruff_clean() -> None:
    res = subprocess.run(
        [_tool("ruff"), "check", "src", "tests"], cwd=ROOT, capture_output=True, text=True
    )
    assert res.returncode == 0, res.stdout + res.stderr


def test_import_contracts_hold() -> None:
    res = subprocess.run(
        [_tool("lint-imports"), "--no-cache"], cwd=ROOT, capture_output=True, text=True
    )
    assert res.returncode == 0, res.stdout + res.stderr
    assert "broken" not in res.stdout.lower() or " 0 broken" in res.stdout.lower()


def _imports(path: Path) -> list[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    pkg = ".".join(path.relative_to(SRC.parent).with_suffix("").parts[:-1])
    names: list[str] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                mod = ".".join([*base, node.module] if node.module else base)
            else:
                mod = node.module or ""
            names.append(mod)
            names += [f"{mod}.{a.name}" for a in node.names]
        elif (
            isinstance(node, ast.Call)
            and getattr(node.func, "id", "") == "__import__"
            and node.args
            and isinstance(node.args[0], ast.Constant)
        ):
            names.append(str(node.args[0].value))
    return names


@pytest.mark.parametrize("pkg", AUTONOMY)
def test_autonomy_never_imports_ground_truth(pkg: str) -> None:
    """Independent of import-linter: walk every module's AST, including lazy imports inside
    functions and ``__import__`` calls, which a contract checker could miss."""
    offenders = []
    for path in sorted((SRC / pkg).rglob("*.py")):
        for name in _imports(path):
            if any(name == gt or name.startswith(gt + ".") for gt in GROUND_TRUTH):
                offenders.append(f"{path.relative_to(ROOT)} imports {name}")
    assert not offenders, "\n".join(offenders)


def test_the_checker_would_catch_a_leak(tmp_path: Path) -> None:
    """The AST walk above is not vacuous: a planted lazy import of the simulator is found."""
    fake = SRC / "explore" / "_planted_leak_for_test.py"
    (SRC / "explore").mkdir(exist_ok=True)
    fake.write_text("def f():\n    from ..sim import drone\n    return drone\n")
    try:
        names = _imports(fake)
    finally:
        fake.unlink()
    assert "monoexplore.sim.drone" in names


def _names(path: Path) -> set[str]:
    """Every identifier, attribute and imported name a module's AST mentions."""
    tree = ast.parse(path.read_text(), filename=str(path))
    out: set[str] = set(_imports(path)) if path.is_relative_to(SRC) else set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Name):
            out.add(node.id)
        elif isinstance(node, ast.Attribute):
            out.add(node.attr)
        elif isinstance(node, ast.alias):
            out.add(node.asname or node.name.rsplit(".", 1)[-1])
    return out


#: what only the backend registry (and the simulator itself) may name
SIMULATOR_NAMES = {"make_sim_drone", "SimDrone", "SimConfig", "MujocoRenderer",
                   "ProcessRenderer", "RoomScene", "TruthProbe", "ContactSurfaces"}


def test_make_sim_drone_is_named_only_by_the_backend_registry() -> None:
    """Issue 12: ``make_sim_drone`` is named by its definition and by the backend registry,
    nowhere else (the scripted EuRoC recorder and the emulators open the simulator through
    the registry too)."""
    users = sorted(str(p.relative_to(SRC)) for p in SRC.rglob("*.py")
                   if "make_sim_drone" in p.read_text())
    assert users == ["backends/registry.py", "sim/drone.py"], users


@pytest.mark.parametrize("pkg", ("mission", "station"))
def test_mission_and_station_name_no_simulator_class(pkg: str) -> None:
    offenders = []
    for path in sorted((SRC / pkg).rglob("*.py")):
        names = _names(path)
        bad = (names & SIMULATOR_NAMES) | {n for n in names if n.startswith("monoexplore.sim")}
        if bad:
            offenders.append(f"{path.relative_to(ROOT)}: {sorted(bad)}")
    assert not offenders, "\n".join(offenders)


def test_the_name_checker_would_catch_a_simulator_class(tmp_path: Path) -> None:
    fake = tmp_path / "leak.py"
    fake.write_text("def f(d):\n    return isinstance(d, SimDrone) or d.truth\n")
    assert "SimDrone" in _names(fake) & SIMULATOR_NAMES
