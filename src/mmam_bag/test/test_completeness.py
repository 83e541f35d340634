"""Completeness of lockstep bags: the pure check (synthetic stamps) and ``bag_check`` on written bags."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mmam_bag.bag_check import main
from mmam_bag.completeness import (
    PER_STEP_TOPICS,
    CompletenessError,
    check_completeness,
    graph_topic_types,
    header_stamp_ns,
    infer_period_ns,
    period_ns_from_seconds,
    select_checked_topics,
)
from mmam_bag.typestore import get_typestore, stamped_header
from mmam_bag.writer import BagWriter

T = 2_000_000  # step period [ns]
STEPS = 501  # a 1 s run: t_k = k T, k = 0 .. 500
VISION_EVERY = 15  # vision every 15 steps (30 ms)
COMMAND, STATUS, TRUTH, ACCEL, VISION = (
    "/mmam/command", "/mmam/controller/status", "/mmam/truth", "/mmam/accel", "/mmam/vision"
)


def payload(topic: str, stamp_ns: int, variant: int = 0) -> bytes:
    """Stand-in CDR bytes of one message (unique per topic, stamp and variant)."""
    return f"{topic}@{stamp_ns}#{variant}".encode()


def lockstep_topics(steps: int = STEPS, with_vision: bool = True) -> dict[str, list[tuple[int, bytes]]]:
    """A complete synthetic lockstep run: every per-step topic at t_k = k T, vision every 15 steps."""
    topics = {topic: [(k * T, payload(topic, k * T)) for k in range(steps)] for topic in PER_STEP_TOPICS}
    if with_vision:
        topics[VISION] = [(k * T, payload(VISION, k * T)) for k in range(0, steps, VISION_EVERY)]
    return topics


# ----------------------------------------------------------------------------- pure check
def test_a_complete_lockstep_run_passes():
    report = check_completeness(lockstep_topics())
    assert report.lockstep and report.problems == [] and report.notes == []
    assert report.period_ns == T and report.first_stamp_ns == 0 and report.last_stamp_ns == 1_000_000_000
    assert report.steps == STEPS and report.commands_without_truth == 0
    assert set(report.per_topic) == {*PER_STEP_TOPICS, VISION}
    for topic in PER_STEP_TOPICS:
        entry = report.per_topic[topic]
        assert (entry.messages, entry.unique_stamps, entry.duplicates, entry.missing_steps) == (STEPS, STEPS, 0, 0)
    vision = report.per_topic[VISION]
    assert vision.every_steps == VISION_EVERY and vision.missing_steps == 0 and vision.messages == 34
    summary = report.to_dict()
    assert summary["period_s"] == pytest.approx(0.002) and summary["steps"] == STEPS
    assert summary["first_stamp_s"] == 0.0 and summary["last_stamp_s"] == pytest.approx(1.0)
    assert summary["duplicates"] == {topic: 0 for topic in (*PER_STEP_TOPICS, VISION)}


def test_commands_missing_for_the_first_0_9_s_are_a_gap_naming_the_topic_and_range():
    topics = lockstep_topics()
    for topic in (COMMAND, STATUS):  # the demo bag's fault: the first 0.9 s were never recorded
        topics[topic] = [(s, p) for s, p in topics[topic] if s >= 900_000_000]
    report = check_completeness(topics)
    # Steps 0 .. 449 (0.000 .. 0.898 s) are missing: 450 of 501.
    assert report.problems == [
        "/mmam/command: missing 450 steps in [0.000, 0.898] s",
        "/mmam/controller/status: missing 450 steps in [0.000, 0.898] s",
    ]
    entry = report.per_topic[COMMAND]
    assert entry.messages == 51 and entry.missing_steps == 450 and entry.missing_ranges_ns == [(0, 898_000_000)]
    assert entry.to_dict()["missing_ranges_s"] == [[0.0, pytest.approx(0.898)]]
    assert report.steps == STEPS  # the range is that of all per-step topics


def test_a_topic_that_ends_early_has_a_gap_at_the_end():
    topics = lockstep_topics()
    topics["/mmam/estimate"] = topics["/mmam/estimate"][:451]  # last stamp 0.900 s
    report = check_completeness(topics)
    assert report.problems == ["/mmam/estimate: missing 50 steps in [0.902, 1.000] s"]


def test_several_gaps_are_listed_up_to_three_and_counted():
    topics = lockstep_topics()
    missing = {10, 11, 100, 200, 300, 400}  # five gaps, 6 steps
    topics[ACCEL] = [(s, p) for s, p in topics[ACCEL] if s // T not in missing]
    report = check_completeness(topics)
    assert report.problems == [
        "/mmam/accel: missing 6 steps in [0.020, 0.022], [0.200, 0.200] and [0.400, 0.400] s (+ 2 more ranges)"
    ]
    assert report.per_topic[ACCEL].to_dict()["missing_range_count"] == 5
    assert len(report.per_topic[ACCEL].to_dict()["missing_ranges_s"]) == 5


def test_identical_re_sends_are_counted_not_problems():
    topics = lockstep_topics()
    # The plant re-publishes step 0 twice after lockstep timeouts; the sensors answer again.
    for topic in (TRUTH, "/mmam/lvdt", "/mmam/encoder", ACCEL):
        topics[topic][1:1] = [topics[topic][0]] * 2
    report = check_completeness(topics)
    assert report.problems == []
    assert report.duplicates[TRUTH] == 2 and report.duplicates[ACCEL] == 2 and report.duplicates[COMMAND] == 0
    truth = report.per_topic[TRUTH]
    assert (truth.messages, truth.unique_stamps, truth.duplicates) == (STEPS + 2, STEPS, 2)


def test_the_same_stamp_with_a_different_message_is_a_problem():
    topics = lockstep_topics()
    topics[COMMAND].append((500_000_000, payload(COMMAND, 500_000_000, variant=1)))
    report = check_completeness(topics)
    assert report.problems == [
        "/mmam/command: 1 stamp with different messages (same stamp, different content): 0.500000000 s"
    ]
    assert report.per_topic[COMMAND].conflicting_stamps == 1 and report.per_topic[COMMAND].duplicates == 0


def test_an_off_grid_stamp_is_a_problem():
    topics = lockstep_topics()
    topics[ACCEL].append((501_100_000, payload(ACCEL, 501_100_000)))  # 0.5011 s: 0.55 T off the grid
    report = check_completeness(topics)
    assert report.problems == [
        "/mmam/accel: 1 stamp off the 0.002 s step grid (t mod T = 0.000 s): 0.501100000 s"
    ]
    assert report.per_topic[ACCEL].off_grid_stamps == 1 and report.steps == STEPS


def test_a_command_without_its_truth_is_a_problem():
    topics = lockstep_topics()
    topics[TRUTH] = [(s, p) for s, p in topics[TRUTH] if s != 200_000_000]
    report = check_completeness(topics)
    assert report.problems == [
        "/mmam/truth: missing 1 step in [0.200, 0.200] s",
        "/mmam/command: 1 command stamp with no /mmam/truth message (the plant state a command answers) "
        "in [0.200, 0.200] s",
    ]
    assert report.commands_without_truth == 1


def test_the_grid_phase_and_decimals_follow_the_data():
    # A run that starts at 10.0001 s (t_0 not a multiple of T): grid t_0 + k T, stamps printed to 1e-6 s.
    topics = {
        topic: [(10_000_100_000 + k * T, payload(topic, k)) for k in range(100) if topic != COMMAND or k >= 3]
        for topic in (TRUTH, COMMAND)
    }
    report = check_completeness(topics)
    assert report.lockstep and report.first_stamp_ns == 10_000_100_000
    assert report.problems == ["/mmam/command: missing 3 steps in [10.000100, 10.004100] s"]


def test_vision_gaps_are_information_and_off_step_grid_vision_is_a_problem():
    topics = lockstep_topics()
    topics[VISION] = [(s, p) for s, p in topics[VISION] if s not in (0, 450_000_000)]  # two samples lost
    report = check_completeness(topics)
    assert report.problems == []
    assert report.notes == [
        "/mmam/vision: missing 2 samples of its every-15-steps grid in [0.000, 0.000] and [0.450, 0.450] s "
        "(information, not a problem)"
    ]
    assert report.per_topic[VISION].missing_steps == 2
    topics[VISION].append((451_000_000, payload(VISION, 451_000_000)))  # half a step off
    assert check_completeness(topics).problems == [
        "/mmam/vision: 1 stamp off the 0.002 s step grid (t mod T = 0.000 s): 0.451000000 s"
    ]


@pytest.mark.parametrize(
    "case",
    ["command_only", "jittered_truth", "free_run_diagnostics", "switched_off", "no_per_step_topic"],
)
def test_bags_that_are_not_lockstep_get_no_completeness_problems(case):
    rng = np.random.default_rng(3)
    lockstep = plant_mode = None
    if case == "command_only":  # an identification bag: only the PRBS commands, with a gap
        topics = {COMMAND: [(k * T, payload(COMMAND, k)) for k in range(STEPS) if k % 100]}
    elif case == "jittered_truth":  # a plant stamping with a jittery clock (a hardware-like stream)
        stamps = 5_000_000_000 + np.cumsum(rng.integers(1_900_000, 2_100_000, size=300))
        topics = {TRUTH: [(int(s), b"") for s in stamps], COMMAND: [(int(s), b"") for s in stamps[::3]]}
    elif case == "free_run_diagnostics":  # a free-running plant; commands answer only some steps
        topics = lockstep_topics()
        topics[COMMAND] = topics[COMMAND][::7]
        plant_mode = "free_run"
    elif case == "switched_off":
        topics = lockstep_topics()
        topics[COMMAND] = topics[COMMAND][450:]
        lockstep = False
    else:
        topics = {"/mmam/external_force": [(0, b"")], VISION: [(0, b""), (30_000_000, b"")]}
    report = check_completeness(topics, lockstep=lockstep, plant_mode=plant_mode)
    assert not report.lockstep and report.problems == [] and report.per_topic == {}
    assert report.to_dict()["steps"] == 0 and report.reason


def test_forcing_the_check_uses_the_first_per_step_topic_and_a_given_period():
    topics = {COMMAND: [(k * T, payload(COMMAND, k)) for k in range(STEPS) if k != 250]}
    report = check_completeness(topics, lockstep=True)
    assert report.lockstep and report.period_ns == T
    assert report.problems == ["/mmam/command: missing 1 step in [0.500, 0.500] s"]
    # Forced with a wrong period (4 ms on a 2 ms stream): every odd step is off that grid.
    wrong = check_completeness(lockstep_topics(steps=11, with_vision=False), period_ns=4_000_000, lockstep=True)
    assert wrong.problems[0] == (
        "/mmam/truth: 5 stamps off the 0.004 s step grid (t mod T = 0.000 s): "
        "0.002000000, 0.006000000, 0.010000000 s (+ 2 more)"
    )
    # Automatic with that period: truth is only half on the grid, so not a lockstep bag.
    auto = check_completeness(lockstep_topics(steps=11, with_vision=False), period_ns=4_000_000)
    assert not auto.lockstep and "only 55% of the /mmam/truth stamps" in auto.reason


def test_period_input_errors():
    assert period_ns_from_seconds(0.002) == T and infer_period_ns([4, 0, 2, 2, 6]) == 2
    with pytest.raises(CompletenessError, match="positive number of seconds, got -0.002"):
        period_ns_from_seconds(-0.002)
    with pytest.raises(CompletenessError, match="not a whole number of nanoseconds"):
        period_ns_from_seconds(1.5e-9)
    with pytest.raises(CompletenessError, match="from 1 distinct stamp"):
        infer_period_ns([5, 5])
    with pytest.raises(CompletenessError, match="median stamp difference 1.5 ns is not a whole number"):
        infer_period_ns([0, 1, 3])
    with pytest.raises(CompletenessError, match="positive whole number of ns, got 0"):
        check_completeness(lockstep_topics(), period_ns=0)
    with pytest.raises(CompletenessError, match="/mmam/command: cannot infer a step period from 1"):
        check_completeness({COMMAND: [(0, b"")]}, lockstep=True)


def test_only_topics_with_the_graph_types_are_checked():
    types = {TRUTH: "mmam_msgs/msg/PlantState", COMMAND: "std_msgs/msg/Float64", "/other": "x/msg/Y"}
    checked, notes = select_checked_topics(types)
    assert checked == [TRUTH]
    assert notes == ["/mmam/command has type std_msgs/msg/Float64, not the graph's mmam_msgs/msg/ActuatorCommand: "
                     "not checked"]


# ------------------------------------------------------------------------ bags and bag_check
def _default(store, node):
    kind, desc = node
    if kind == 1:  # base type
        name = desc[0]
        return "" if name == "string" else False if name == "bool" else 0.0 if name.startswith("float") else 0
    if kind == 2:  # a nested message
        return _build(store, desc, {})
    if kind == 3:  # fixed-size array
        return np.zeros(desc[1]) if desc[0] == (1, ("float64", 0)) else [_default(store, desc[0])] * desc[1]
    return np.zeros(0) if desc[0] == (1, ("float64", 0)) else []  # sequence


def _build(store, msgtype, values):
    fields = store.fielddefs[msgtype][1]
    return store.types[msgtype](**{
        name: values[name] if name in values else _default(store, node) for name, node in fields
    })


def make_message(msgtype: str, stamp_ns: int, **values):
    """A rosbags message of ``msgtype`` stamped ``stamp_ns``, zero/empty fields but ``values``."""
    return _build(get_typestore(), msgtype, {"header": stamped_header(stamp_ns), **values})


def write_bag(path, topics: dict[str, list[int]], extra=()):
    """A bag with one message per listed stamp (record time = stamp + 0.1 ms), plus ``extra`` records."""
    types = graph_topic_types()
    records = [(s + 100_000, topic, make_message(types[topic], s)) for topic, stamps in topics.items() for s in stamps]
    records += list(extra)
    records.sort(key=lambda record: record[0])
    with BagWriter(path, fsync=False) as writer:
        for topic in sorted({topic for _t, topic, _m in records} | set(topics)):
            writer.add_topic(topic, types[topic])
        for timestamp, topic, message in records:
            writer.write_message(topic, timestamp, message)
    return path


def graph_stamps(steps: int = STEPS) -> dict[str, list[int]]:
    stamps = {topic: [k * T for k in range(steps)] for topic in PER_STEP_TOPICS}
    stamps[VISION] = [k * T for k in range(0, steps, VISION_EVERY)]
    return stamps


def test_header_stamps_are_read_from_the_cdr_bytes_of_every_checked_type():
    store = get_typestore()
    types = graph_topic_types()
    for topic in (*PER_STEP_TOPICS, VISION):
        message = make_message(types[topic], 12_345_678_901)
        raw = bytes(store.serialize_cdr(message, types[topic]))
        assert header_stamp_ns(types[topic], raw) == 12_345_678_901
    big_endian = bytes(store.serialize_cdr(make_message(types[TRUTH], 7), types[TRUTH], little_endian=False))
    assert header_stamp_ns(types[TRUTH], big_endian) == 7
    with pytest.raises(ValueError, match="cannot read the header stamp"):
        header_stamp_ns(types[TRUTH], b"\x00\x01")


def _report(capsys, bag, *flags, code=0):
    """``bag_check BAG FLAGS --json``'s report (its exit code: ``code``)."""
    assert main([str(bag), *flags, "--json"]) == code
    return json.loads(capsys.readouterr().out)


def _text(capsys, bag, *flags, code=0):
    """``bag_check BAG FLAGS``'s text (its exit code: ``code``)."""
    assert main([str(bag), *flags]) == code
    return capsys.readouterr().out


def test_bag_check_passes_a_complete_lockstep_bag(tmp_path, capsys):
    force = (500_000_000, "/mmam/external_force", make_message("mmam_msgs/msg/ExternalForce", 500_000_000))
    bag = write_bag(tmp_path / "bag", graph_stamps(), extra=[force])
    text = _text(capsys, bag)
    assert "completeness: 501 steps of 0.002 s in [0.000, 1.000] s (lockstep: /mmam/truth stamps" in text
    assert "problems:  none" in text
    report = _report(capsys, bag)
    assert report["ok"] and report["problems"] == []
    completeness = report["completeness"]
    assert completeness["lockstep"] and completeness["steps"] == STEPS
    assert completeness["period_s"] == pytest.approx(0.002) and completeness["last_stamp_s"] == pytest.approx(1.0)
    assert completeness["per_topic"][COMMAND] == {
        "messages": STEPS, "unique_stamps": STEPS, "duplicates": 0, "missing_steps": 0, "missing_ranges_s": [],
        "missing_range_count": 0, "conflicting_stamps": 0, "off_grid_stamps": 0,
    }
    assert completeness["per_topic"][VISION]["every_steps"] == VISION_EVERY
    assert "/mmam/external_force" not in completeness["per_topic"]


def test_bag_check_fails_a_bag_missing_the_first_0_9_s_of_commands(tmp_path, capsys):
    stamps = graph_stamps()
    for topic in (COMMAND, STATUS):
        stamps[topic] = [s for s in stamps[topic] if s >= 900_000_000]
    bag = write_bag(tmp_path / "bag", stamps)
    text = _text(capsys, bag, code=1)
    assert "  - /mmam/command: missing 450 steps in [0.000, 0.898] s\n" in text
    assert "  - /mmam/controller/status: missing 450 steps in [0.000, 0.898] s" in text
    report = _report(capsys, bag, code=1)
    assert not report["ok"] and report["problems"] == [
        "/mmam/command: missing 450 steps in [0.000, 0.898] s",
        "/mmam/controller/status: missing 450 steps in [0.000, 0.898] s",
    ]
    entry = report["completeness"]["per_topic"][COMMAND]
    assert entry["messages"] == 51 and entry["missing_steps"] == 450
    assert entry["missing_ranges_s"] == [[0.0, pytest.approx(0.898)]]
    # Skipping the check, the bag is clean again.
    report = _report(capsys, bag, "--no-completeness")
    assert report["ok"] and report["completeness"]["lockstep"] is False


def test_bag_check_counts_re_sends_and_names_conflicts(tmp_path, capsys):
    types = graph_topic_types()
    stamps = graph_stamps(steps=51)
    resend = [(50_000 + 10**9 * i, TRUTH, make_message(types[TRUTH], 0)) for i in (1, 2)]  # step 0 again
    bag = write_bag(tmp_path / "resent", stamps, extra=resend)
    report = _report(capsys, bag)
    assert report["ok"] and report["completeness"]["duplicates"][TRUTH] == 2
    assert report["completeness"]["per_topic"][TRUTH]["unique_stamps"] == 51
    assert "identical re-sends (not problems): /mmam/truth 2" in _text(capsys, bag)

    conflict = [(60_000_000, COMMAND, make_message(types[COMMAND], 40_000_000, coil_voltage=1.0))]
    bag = write_bag(tmp_path / "conflict", stamps, extra=conflict)
    report = _report(capsys, bag, code=1)
    assert report["problems"] == [
        "/mmam/command: 1 stamp with different messages (same stamp, different content): 0.040000000 s"
    ]


def test_bag_check_leaves_non_lockstep_bags_alone(tmp_path, capsys):
    # An identification bag: only PRBS commands (here with a gap) and the LVDT, no truth.
    stamps = {COMMAND: [k * T for k in range(200) if k != 50], "/mmam/lvdt": [k * T for k in range(200)]}
    bag = write_bag(tmp_path / "ident", stamps)
    report = _report(capsys, bag)
    assert report["ok"] and report["completeness"]["lockstep"] is False
    assert report["completeness"]["reason"] == "no /mmam/truth messages: not a lockstep bag"
    assert "completeness: not checked (no /mmam/truth messages: not a lockstep bag)" in _text(capsys, bag)
    # Forced, the gap is found.
    assert _report(capsys, bag, "--lockstep", code=1)["problems"] == ["/mmam/command: missing 1 step in [0.100, 0.100] s"]

    # A free-running plant (its /diagnostics say so) whose controller answered every 5th step.
    stamps = {TRUTH: [k * T for k in range(200)], COMMAND: [k * T for k in range(0, 200, 5)]}
    store = get_typestore()
    status = store.types["diagnostic_msgs/msg/DiagnosticStatus"](
        level=0, name="/plant: plant simulator", message="ok", hardware_id="mmam_plant_sim",
        values=[store.types["diagnostic_msgs/msg/KeyValue"](key="mode", value="free_run")],
    )
    diagnostics = make_message("diagnostic_msgs/msg/DiagnosticArray", 0, status=[status])
    bag = write_bag(tmp_path / "free_run", stamps, extra=[(1, "/diagnostics", diagnostics)])
    report = _report(capsys, bag)
    assert report["completeness"]["reason"] == "the plant's /diagnostics say mode free_run: not a lockstep bag"


def test_bag_check_argument_errors_are_one_line(tmp_path, capsys, usage_error):
    bag = write_bag(tmp_path / "one", {COMMAND: [0]})
    for argv, message in (
        ([str(bag), "--period", "-1"], "error: argument --period: must be in (0, 1] s, got -1"),
        ([str(bag), "--period", "2ms"], "error: argument --period: expected a number in (0, 1] s, got '2ms'"),
        ([str(bag), "--period", "1e-10"], "error: argument --period: the step period 1e-10 s is not a whole number"),
        ([str(bag), "--lockstep", "--no-completeness"], "not allowed with argument --lockstep"),
    ):
        assert message in usage_error(main, argv)
    assert main([str(bag), "--lockstep"]) == 2
    assert capsys.readouterr().err == (
        f"error: {bag}: /mmam/command: cannot infer a step period from 1 distinct stamp(s)\n"
    )
    assert "completeness: 1 step of 0.002 s" in _text(capsys, bag, "--lockstep", "--period", "0.002")


def _optional_topic_notes(tmp_path, capsys, topic, extra):
    """bag_check of a complete lockstep bag plus the optional ``extra`` records: its completeness notes."""
    from mmam_bag.completeness import OPTIONAL_TOPICS

    assert topic in OPTIONAL_TOPICS and topic not in PER_STEP_TOPICS
    bag = write_bag(tmp_path / "bag", graph_stamps(), extra=extra)
    report = _report(capsys, bag)
    completeness = report["completeness"]
    assert report["ok"] and completeness["lockstep"] and completeness["steps"] == STEPS
    assert topic not in completeness["per_topic"]
    return completeness["notes"]


@pytest.mark.parametrize("drawings", [31, 3])
def test_mmam_beam_is_optional_and_not_per_step(tmp_path, capsys, drawings):
    # 31: the beam_view node's 30 Hz over 1 s; 3: a few (a slow viewer): complete alike.
    marker_array = _build(get_typestore(), "visualization_msgs/msg/MarkerArray", {})
    extra = [(round(k * 1e9 / 30) + 200_000, "/mmam/beam", marker_array) for k in range(drawings)]
    notes = _optional_topic_notes(tmp_path, capsys, "/mmam/beam", extra)
    assert f"/mmam/beam: {drawings} messages (optional, not per step: not checked)" in notes


@pytest.mark.parametrize("setpoints", [1, STEPS // 2])
def test_mmam_setpoint_is_recorded_by_default_and_optional(tmp_path, capsys, setpoints):
    # 1: a step; STEPS // 2: a trajectory streamed every step for half the run. Complete alike.
    from mmam_common.ros import topics

    assert topics.SETPOINT in topics.ALL_GRAPH_TOPICS  # the recorder's default list
    extra = [(k * T + 100_000, "/mmam/setpoint", make_message("mmam_msgs/msg/Setpoint", k * T, position=0.01 * k))
             for k in range(setpoints)]
    notes = _optional_topic_notes(tmp_path, capsys, "/mmam/setpoint", extra)
    noun = "message" if setpoints == 1 else "messages"
    assert f"/mmam/setpoint: {setpoints} {noun} (optional, not per step: not checked)" in notes
