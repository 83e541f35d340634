"""The shipped layouts (config/layouts/) name only topics and fields that exist.

Every topic a layout names must be a graph topic (``mmam_bag.graph_types.GRAPH_TOPIC_TYPES``)
and every field path must resolve, field by field, in the message definitions: the
``mmam_msgs`` types from the source tree's ``src/mmam_msgs/msg/*.msg`` (so a renamed field
breaks this test, not the user), the ROS types from rosbags' Jazzy store. Both layouts must
also hold the same plots (y, ŷ, the vision samples, the stroke, V_m and V_b).
"""

from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from rosbags.typesys import Stores, get_types_from_msg
from rosbags.typesys import get_typestore as rosbags_typestore

from mmam_bag.graph_types import GRAPH_TOPIC_TYPES

REPO = Path(__file__).resolve().parents[1]
LAYOUTS = REPO / "config" / "layouts"
PLOTTED = {  # what the issue asks each layout to plot: y, ŷ, vision, stroke, V_m, V_b
    ("/mmam/truth", "tip_position"), ("/mmam/estimate", "position"), ("/mmam/vision", "position"),
    ("/mmam/lvdt", "stroke"), ("/mmam/command", "coil_voltage"), ("/mmam/command", "base_voltage"),
}


@pytest.fixture(scope="module")
def store():
    typestore = rosbags_typestore(Stores.ROS2_JAZZY)
    types = {}
    for path in sorted((REPO / "src" / "mmam_msgs" / "msg").glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(encoding="utf-8"), f"mmam_msgs/msg/{path.stem}"))
    typestore.register(types)
    return typestore


def topic_type(topic: str) -> str | None:
    return {"/" + name.lstrip("/"): msgtype for name, msgtype in GRAPH_TOPIC_TYPES.items()}.get(topic)


def field_problem(store, topic: str, fields: list[str]) -> str | None:
    """Why ``topic`` + ``fields`` does not resolve (None if it does)."""
    msgtype = topic_type(topic)
    if msgtype is None:
        return f"{topic}: not a graph topic"
    current: object = msgtype
    for name in fields:
        if name.isdigit():  # an array index
            continue
        if not isinstance(current, str) or current not in store.fielddefs:
            return f"{topic}: {'.'.join(fields)}: {name!r} inside a non-message field"
        defs = dict(store.fielddefs[current][1])
        if name not in defs:
            return f"{topic}: {'.'.join(fields)}: {current} has no field {name!r}"
        kind, desc = defs[name]
        # rosbags nodes: 1 base type, 2 message, 3 array, 4 sequence (of a base type or message)
        while kind in (3, 4):
            kind, desc = desc[0]
        current = desc if kind == 2 else None
    return None


_FOXGLOVE_PATH = re.compile(r"^(?P<topic>/[A-Za-z0-9_/]+?)(?P<rest>(\{[^}]*\}|\.[A-Za-z0-9_]+|\[\d+\])*)$")


def foxglove_references(path: str) -> list[tuple[str, list[str]]]:
    """``(topic, fields)`` of a Foxglove message path: the path itself and each filter's field."""
    match = _FOXGLOVE_PATH.match(path)
    if match is None:
        raise AssertionError(f"not a message path: {path!r}")
    topic, rest = match["topic"], match["rest"]
    out = []
    for condition in re.findall(r"\{([^}]*)\}", rest):
        field = re.split(r"==|!=|<=|>=|<|>", condition)[0].strip()
        out.append((topic, field.split(".")))
    plain = re.sub(r"\{[^}]*\}", "", rest)
    fields = [f for f in re.split(r"[.\[\]]", plain) if f]
    out.append((topic, fields))
    return out


def foxglove_layout() -> dict:
    return json.loads((LAYOUTS / "foxglove.json").read_text(encoding="utf-8"))


def _panels_in_tree(node) -> list[str]:
    if isinstance(node, str):
        return [node]
    return _panels_in_tree(node["first"]) + _panels_in_tree(node["second"])


def test_the_foxglove_layout_names_only_existing_topics_and_fields(store):
    layout = foxglove_layout()
    panels = layout["configById"]
    assert sorted(_panels_in_tree(layout["layout"])) == sorted(panels)  # every panel placed, none missing
    kinds = {panel_id.split("!")[0] for panel_id in panels}
    assert {"3D", "Plot", "DiagnosticSummary"} <= kinds
    problems, plotted = [], set()
    for panel_id, config in panels.items():
        if panel_id.startswith("Plot!"):
            for entry in config["paths"]:
                for topic, fields in foxglove_references(entry["value"]):
                    problems.append(field_problem(store, topic, fields))
                    plotted.add((topic, ".".join(fields)))
        elif panel_id.startswith("3D!"):
            for topic in config["topics"]:
                problems.append(None if topic_type(topic) == "visualization_msgs/msg/MarkerArray"
                                else f"{topic}: the 3D panel shows no MarkerArray topic")
            assert config["followTf"] == "world"  # the beam_view node's frame
        elif panel_id.startswith("DiagnosticSummary!"):
            problems.append(None if topic_type(config["topicToRender"]) == "diagnostic_msgs/msg/DiagnosticArray"
                            else f"{config['topicToRender']}: not the diagnostics topic")
    assert [p for p in problems if p] == []
    assert PLOTTED <= plotted
    assert ("/mmam/vision", "valid") in plotted  # only the valid samples are drawn


def test_the_plotjuggler_layout_names_only_existing_topics_and_fields_and_the_same_plots(store):
    root = ET.parse(LAYOUTS / "plotjuggler.xml").getroot()
    curves = [curve.get("name") for curve in root.iter("curve")]
    assert curves
    problems, plotted = [], set()
    graph_topics = sorted({"/" + name.lstrip("/") for name in GRAPH_TOPIC_TYPES}, key=len, reverse=True)
    for name in curves:
        topic = next((t for t in graph_topics if name.startswith(t + "/")), None)
        if topic is None:
            problems.append(f"{name}: no graph topic")
            continue
        fields = name[len(topic) + 1:].split("/")
        problems.append(field_problem(store, topic, fields))
        plotted.add((topic, ".".join(fields)))
    assert [p for p in problems if p] == []
    assert PLOTTED <= plotted
    foxglove_plotted = {(t, ".".join(f)) for c in foxglove_layout()["configById"].values()
                        for e in c.get("paths", []) for t, f in foxglove_references(e["value"])[-1:]}
    assert plotted == foxglove_plotted  # the same plots in both


def test_a_renamed_field_or_topic_is_caught(store):
    assert field_problem(store, "/mmam/truth", ["tip_position"]) is None
    assert field_problem(store, "/mmam/truth", ["header", "stamp", "sec"]) is None
    assert field_problem(store, "/mmam/truth", ["modal_coordinates", "0"]) is None
    assert "has no field 'tip_pos'" in field_problem(store, "/mmam/truth", ["tip_pos"])
    assert "has no field 'nanosecs'" in field_problem(store, "/mmam/truth", ["header", "stamp", "nanosecs"])
    assert "non-message field" in field_problem(store, "/mmam/command", ["coil_voltage", "x"])
    assert field_problem(store, "/mmam/tip", ["position"]) == "/mmam/tip: not a graph topic"
    assert foxglove_references("/mmam/vision{valid==true}.position") == [
        ("/mmam/vision", ["valid"]), ("/mmam/vision", ["position"])]
