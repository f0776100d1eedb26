"""Issue 12: the topic table (``bus/topics.py``, ``mission/topics.py`` and docs/bus.md) says
who publishes and who subscribes each topic; this checks it against the mission's nodes as
written (their AST: every ``publish`` / ``subscribe*`` / ``Liveness`` call with a topic)."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

from monoexplore.mission.topics import mission_registry

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "monoexplore"
NODE_FILES = ("mission/nodes.py", "mission/communication.py", "mission/executive.py",
              "station/tap.py")
#: node class -> its role name in the table
ROLES = {"DroneNode": "drone", "SlamNode": "slam", "FusionNode": "fusion",
         "ControlNode": "control", "CommunicationNode": "communication",
         "MissionExecutive": "communication",  # its Publish actions, carried out by its node
         "ExplorationNode": "explore", "BlankViewNode": "perception",
         "FloorViewNode": "perception", "StationTap": "station"}
#: the station's tap also subscribes every topic of these tables (in a comprehension)
STATION_TABLES = ("LATEST_TOPICS", "RATE_TOPICS")
OUTSIDE: set[str] = set()  # every role is a class scanned here
CONST_FILES = (*NODE_FILES, "mission/commands.py")


def _constants() -> dict[str, object]:
    out: dict[str, object] = {}
    for f in CONST_FILES:
        for n in ast.parse((SRC / f).read_text()).body:
            if isinstance(n, ast.Assign | ast.AnnAssign):
                targets = n.targets if isinstance(n, ast.Assign) else [n.target]
                try:
                    value = ast.literal_eval(n.value) if n.value is not None else None
                except ValueError:
                    value = _type_dict(n.value)
                for t in targets:
                    if isinstance(t, ast.Name) and value is not None:
                        out[t.id] = value
    return out


def _type_dict(node: ast.AST) -> dict | None:
    """``{Image: "/drone/image", ...}``: a dict whose values are topic strings."""
    if isinstance(node, ast.Dict) and all(isinstance(v, ast.Constant) for v in node.values):
        return {i: v.value for i, v in enumerate(node.values)}  # type: ignore[union-attr]
    return None


def _topics(arg: ast.AST, consts: dict[str, object]) -> set[str]:
    if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
        return {arg.value}
    if isinstance(arg, ast.Name) and isinstance(consts.get(arg.id), str):
        return {consts[arg.id]}  # type: ignore[arg-type]
    if isinstance(arg, ast.List | ast.Tuple):
        return set().union(*(_topics(e, consts) for e in arg.elts))
    if isinstance(arg, ast.Subscript) and isinstance(arg.value, ast.Name):
        table = consts.get(arg.value.id)
        if isinstance(table, dict):
            return {v for v in table.values() if isinstance(v, str)}
    return set()


def code_usage() -> tuple[dict[str, set[str]], dict[str, set[str]]]:
    """topic -> publishing roles, topic -> subscribing roles, from the node classes."""
    consts = _constants()
    pubs: dict[str, set[str]] = {}
    subs: dict[str, set[str]] = {}
    for f in NODE_FILES:
        for cls in ast.parse((SRC / f).read_text()).body:
            if not isinstance(cls, ast.ClassDef) or cls.name not in ROLES:
                continue
            role = ROLES[cls.name]
            for n in ast.walk(cls):
                if not isinstance(n, ast.Call) or not n.args:
                    continue
                name = n.func.attr if isinstance(n.func, ast.Attribute) else getattr(
                    n.func, "id", "")
                if name in ("publish", "_publish"):  # _publish: the executive's action
                    for t in _topics(n.args[0], consts):
                        pubs.setdefault(t, set()).add(role)
                elif name.startswith("subscribe"):
                    for t in _topics(n.args[0], consts):
                        subs.setdefault(t, set()).add(role)
                elif name == "Liveness" and len(n.args) > 1:
                    for t in _topics(n.args[1], consts):
                        subs.setdefault(t, set()).add(role)
    for table in STATION_TABLES:
        for t in consts[table]:  # type: ignore[union-attr]
            subs.setdefault(t, set()).add("station")
    return pubs, subs


def _split(text: str) -> set[str]:
    return {p.strip() for p in text.split(",") if p.strip()}


def test_the_scan_sees_the_wiring_it_must_see() -> None:
    """Not vacuous: the known edges are found (a constant topic, a list, a type table)."""
    pubs, subs = code_usage()
    assert pubs["/drone/image"] == {"drone"}  # published through DroneNode's type table
    assert "communication" in subs["/drone/image"]  # its liveness watch
    assert subs["/ground/command"] == {"communication", "station"}  # a named constant
    assert pubs["/cmd_vel"] == {"control"}
    assert pubs["/mission/state"] == {"communication"}  # the executive's Publish actions


@pytest.mark.parametrize("topic", sorted(mission_registry()))
def test_each_topic_declares_exactly_the_nodes_that_use_it(topic: str) -> None:
    spec = mission_registry()[topic]
    pubs, subs = code_usage()
    declared_pub = _split(spec.publisher) - OUTSIDE
    declared_sub = set(spec.subscribers) - OUTSIDE
    assert declared_pub == pubs.get(topic, set()), f"{topic}: publishers"
    assert declared_sub == subs.get(topic, set()), f"{topic}: subscribers"
    assert (_split(spec.publisher) | set(spec.subscribers)) <= set(ROLES.values()) | OUTSIDE


def _doc_rows() -> dict[str, dict[str, str]]:
    rows: dict[str, dict[str, str]] = {}
    header: list[str] = []
    for line in (ROOT / "docs" / "bus.md").read_text().splitlines():
        if line.startswith("| topic |"):
            header = [c.strip() for c in line.strip("|").split("|")]
        elif line.startswith("| `/") and header:
            cells = [c.strip() for c in line.strip("|").split("|")]
            rows[cells[0].strip("`")] = dict(zip(header, cells, strict=False))
    return rows


@pytest.mark.parametrize("topic", sorted(mission_registry()))
def test_docs_bus_md_lists_each_topic_with_the_same_publishers_and_subscribers(topic) -> None:
    spec = mission_registry()[topic]
    row = _doc_rows().get(topic)
    assert row is not None, f"docs/bus.md has no row for {topic}"
    assert _split(row["publisher"]) == _split(spec.publisher), topic
    assert _split(row["subscribers"].replace("–", "")) == set(spec.subscribers), topic
    assert re.fullmatch(r"yes|no", row["logged"]) and (row["logged"] == "yes") == spec.logged
    if "type" in row:  # the message class the bus checks on publish
        assert row["type"] == spec.msg_type.__name__, topic
