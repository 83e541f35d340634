"""Every topic of the graph has a type that exists, is Header-stamped and documents its units.

The checks read ``src/mmam_msgs/msg/*.msg`` and ``mmam_common/ros/topics.py`` as text, so a new
message or topic is covered without editing this file.
"""

import ast
import importlib
import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
MSG_DIR = REPO / "src" / "mmam_msgs" / "msg"
TOPICS_PY = REPO / "src" / "mmam_common" / "mmam_common" / "ros" / "topics.py"

FIELD = re.compile(r"^(?P<type>[A-Za-z0-9_/]+)(?P<array>\[\d*\])?\s+(?P<name>[A-Za-z][A-Za-z0-9_]*)\s*(?P<rest>.*)$")
NUMERIC = re.compile(r"^(float(32|64)|u?int(8|16|32|64)|byte|char)$")
UNIT = re.compile(r"\[[^\]]+\]")  # a unit in brackets: [m], [m/s^2], [V], [kg^0.5 m]


def parse_msg(text):
    """Fields of a .msg as (type, name, comment block above it); constants are skipped.

    Parameters
    ----------
    text : str
        The .msg file.

    Returns
    -------
    list of tuple (str, str, str)
        Field type (with ``[N]`` for arrays), name, and the comment lines since the previous
        field, joined (a comment may describe several fields that follow it).
    """
    fields, comment = [], []
    for raw in text.splitlines():
        line = raw.strip()
        if not line:
            continue
        if line.startswith("#"):
            comment.append(line[1:].strip())
            continue
        match = FIELD.match(line)
        if match is None:
            raise ValueError(f"cannot parse .msg line {raw!r}")
        if match["rest"].startswith("="):
            continue  # a constant, e.g. uint8 STATE_OK=0
        fields.append((match["type"] + (match["array"] or ""), match["name"], " ".join(comment)))
        if comment:
            comment = []
    return fields


def documented_unit(fields, index):
    """The nearest comment block at or above field ``index`` (a block covers the fields below)."""
    for _, _, comment in reversed(fields[: index + 1]):
        if comment:
            return comment
    return ""


MSG_FILES = sorted(MSG_DIR.glob("*.msg"))


def test_parse_msg_reads_fields_comments_and_skips_constants():
    fields = parse_msg("# a\nstd_msgs/Header header\nuint8 OK=0\n# speed [m/s]\nfloat64[4] v\nbool b\n")
    assert fields == [("std_msgs/Header", "header", "a"), ("float64[4]", "v", "speed [m/s]"), ("bool", "b", "")]
    with pytest.raises(ValueError, match="cannot parse .msg line"):
        parse_msg("float64\n")


@pytest.mark.parametrize("path", MSG_FILES, ids=lambda p: p.stem)
def test_message_is_header_stamped(path):
    fields = parse_msg(path.read_text())
    assert fields[0][:2] == ("std_msgs/Header", "header")


def fields_without_unit(fields):
    """Names of the numeric fields whose comment block gives no ``[unit]``.

    Integer counters and enumerations are dimensionless and say so ("count", "constants").
    """
    missing = []
    for index, (type_, name, _) in enumerate(fields):
        base = type_.split("[")[0]
        if not NUMERIC.match(base):
            continue
        comment = documented_unit(fields, index)
        if UNIT.search(comment) is None and not (
            base.startswith(("int", "uint")) and re.search(r"count|constants", comment, re.IGNORECASE)
        ):
            missing.append(name)
    return missing


def test_fields_without_unit_finds_an_undocumented_field():
    fields = parse_msg(
        "std_msgs/Header header\n# position [m], velocity [m/s]\nfloat64 p\nfloat64 v\n"
        "# samples counted\nuint32 n\nbool ok\n# a gain\nfloat64 k\n"
    )
    assert fields_without_unit(fields) == ["k"]


@pytest.mark.parametrize("path", MSG_FILES, ids=lambda p: p.stem)
def test_every_numeric_field_has_its_unit_in_a_comment(path):
    missing = fields_without_unit(parse_msg(path.read_text()))
    assert missing == [], f"{path.name}: no [unit] in the comment above {missing}"


def test_the_message_types_the_issue_names_exist():
    from mmam_msgs import msg

    for name, field in {
        "TipAcceleration": "acceleration",
        "VisionPosition": "valid",
        "LvdtStroke": "stroke",
        "BaseEncoder": "position",
        "ActuatorCommand": "coil_voltage",
        "PlantState": "tip_position",
        "EndPointEstimate": "covariance",
        "ControllerStatus": "state",
    }.items():
        assert hasattr(getattr(msg, name)(), field), name
    command = msg.ActuatorCommand()
    assert hasattr(command, "base_voltage")
    estimate = msg.EndPointEstimate()
    assert hasattr(estimate, "position") and hasattr(estimate, "velocity")


def topic_types():
    """(constant, topic, "pkg/Type") for every topic constant documented in topics.py."""
    tree = ast.parse(TOPICS_PY.read_text())
    found = []
    body = tree.body
    for node, after in zip(body, body[1:]):
        if (
            isinstance(node, ast.Assign)
            and isinstance(node.value, ast.Constant)
            and isinstance(node.value.value, str)
            and isinstance(after, ast.Expr)
            and isinstance(after.value, ast.Constant)
        ):
            type_name = re.match(r"\s*([A-Za-z0-9_]+/[A-Za-z0-9_]+)", after.value.value).group(1)
            found.append((node.targets[0].id, node.value.value, type_name))
    return found


TOPIC_TYPES = topic_types()


def test_topics_py_documents_every_graph_topic():
    from mmam_common.ros import topics

    documented = {topic for _, topic, _ in TOPIC_TYPES}
    assert set(topics.ALL_GRAPH_TOPICS) <= documented
    assert {topics.CLOCK, topics.DIAGNOSTICS} <= documented


@pytest.mark.parametrize(("constant", "topic", "type_name"), TOPIC_TYPES, ids=lambda v: str(v))
def test_topic_type_exists_and_is_stamped(constant, topic, type_name):
    package, _, name = type_name.partition("/")
    message_class = getattr(importlib.import_module(f"{package}.msg"), name)
    fields = message_class.get_fields_and_field_types()
    if type_name == "rosgraph_msgs/Clock":
        assert fields == {"clock": "builtin_interfaces/Time"}  # /clock is the time itself
    elif type_name == "visualization_msgs/MarkerArray":  # mmam/beam: each marker carries its stamp
        assert fields == {"markers": "sequence<visualization_msgs/Marker>"}
        from visualization_msgs.msg import Marker

        assert Marker.get_fields_and_field_types()["header"] == "std_msgs/Header"
    else:
        assert fields.get("header") == "std_msgs/Header", f"{constant}: {type_name} has no header"
