"""Graph tests of the plant, accelerometer and vision nodes (GraphHarness, sim time only)."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock as ClockMsg

from mmam_common.rig.stamps import set_stamp, stamp_to_ns
from mmam_common.rig.validation import ParameterError, validate_values
from mmam_common.ros import qos, topics
from mmam_msgs.msg import (
    ActuatorCommand,
    BaseEncoder,
    ExternalForce,
    LvdtStroke,
    PlantState,
    TipAcceleration,
    VisionPosition,
)
from mmam_plant_sim.accelerometer_node import ACCEL_PARAMS, AccelerometerNode
from mmam_plant_sim.plant_node import PLANT_PARAMS, PlantNode
from mmam_plant_sim.vision_node import VISION_PARAMS, VisionNode

T_NS = 2_000_000
MS = 1_000_000


def p(name, value):
    return Parameter(name, value=value)


def fields(msg) -> tuple:
    """Every field of a message, floats as hex (bitwise), arrays as tuples, stamps in ns."""
    out = []
    for name in msg.get_fields_and_field_types():
        value = getattr(msg, name)
        if name == "header":
            out.append((stamp_to_ns(value.stamp), value.frame_id))
        elif isinstance(value, float):
            out.append(value.hex())
        elif hasattr(value, "__len__") and not isinstance(value, str):
            out.append(tuple(float(x).hex() for x in value))
        else:
            out.append(value)
    return tuple(out)


class Collector(Node):
    """Records everything the plant-side nodes publish."""

    TOPICS = {
        "truth": (PlantState, topics.TRUTH),
        "accel": (TipAcceleration, topics.SENSOR_ACCEL),
        "vision": (VisionPosition, topics.SENSOR_VISION),
        "lvdt": (LvdtStroke, topics.SENSOR_LVDT),
        "encoder": (BaseEncoder, topics.SENSOR_ENCODER),
    }

    def __init__(self, **kwargs):
        super().__init__("collector", **kwargs)
        self.got = {key: [] for key in self.TOPICS}
        self.got["clock"] = []
        self.got["diagnostics"] = []
        for key, (kind, topic) in self.TOPICS.items():
            self.create_subscription(kind, topic, self.got[key].append, qos.SENSOR_QOS)
        self.create_subscription(ClockMsg, topics.CLOCK, self.got["clock"].append, qos.CLOCK_QOS)
        self.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self._on_diagnostics, qos.STATUS_QOS)

    def _on_diagnostics(self, array):
        # /diagnostics is absolute: keep only the reports of this graph's namespace.
        if array.status and array.status[0].name.startswith(self.get_namespace() + "/"):
            self.got["diagnostics"].append(array)

    def stamps(self, key) -> list[int]:
        return [stamp_to_ns(m.header.stamp) for m in self.got[key]]

    def unique(self, key) -> list[tuple]:
        """Messages of a topic deduplicated by stamp; a re-send must equal the original."""
        by_stamp: dict[int, tuple] = {}
        for msg in self.got[key]:
            record = fields(msg)
            stamp = record[0][0]
            assert by_stamp.setdefault(stamp, record) == record, f"{key}: re-send differs at {stamp}"
        return [by_stamp[s] for s in sorted(by_stamp)]


class SineController(Node):
    """Answers every plant step t_k with a deterministic command stamped t_k.

    ``extra`` maps a step index to a list of (stamp offset [ns], coil, base) commands sent
    before the proper answer (to provoke stale/future/non-finite rejections); ``strike_at``
    sends one ExternalForce request while answering that step.
    """

    def __init__(self, *, extra=None, nan_every=0, strike_at=None, **kwargs):
        super().__init__("sine_controller", **kwargs)
        self.extra = extra or {}
        self.nan_every = nan_every
        self.strike_at = strike_at
        self.answered = -1
        self.command_pub = self.create_publisher(ActuatorCommand, topics.COMMAND, qos.COMMAND_QOS)
        self.force_pub = self.create_publisher(ExternalForce, topics.EXTERNAL_FORCE, qos.COMMAND_QOS)
        self.create_subscription(PlantState, topics.TRUTH, self._on_truth, qos.SENSOR_QOS)

    def _send(self, t_ns, coil, base):
        msg = ActuatorCommand()
        set_stamp(msg.header.stamp, t_ns)
        msg.coil_voltage, msg.base_voltage = coil, base
        self.command_pub.publish(msg)

    def _on_truth(self, truth):
        t_ns = stamp_to_ns(truth.header.stamp)
        k = t_ns // T_NS
        if k <= self.answered:
            return
        self.answered = k
        if self.strike_at is not None and k == self.strike_at[0]:
            force = ExternalForce()
            set_stamp(force.header.stamp, self.strike_at[1])
            force.force, force.duration = 25.0, 0.002
            self.force_pub.publish(force)
        for offset, coil, base in self.extra.get(k, ()):
            self._send(t_ns + offset, coil, base)
        t = t_ns * 1e-9
        coil = 2.0 * math.sin(2 * math.pi * 7.0 * t)
        if self.nan_every and k % self.nan_every == 3:
            coil = math.nan
        self._send(t_ns, coil, 1.5 * math.sin(2 * math.pi * 1.0 * t))


class TruthDriver(Node):
    """Publishes hand-made truth messages, one step at a time."""

    def __init__(self, **kwargs):
        super().__init__("truth_driver", **kwargs)
        self.pub = self.create_publisher(PlantState, topics.TRUTH, qos.SENSOR_QOS)

    def send(self, t_ns, position, acceleration, velocity=0.0):
        msg = PlantState()
        set_stamp(msg.header.stamp, t_ns)
        msg.tip_position, msg.tip_acceleration, msg.tip_velocity = position, acceleration, velocity
        self.pub.publish(msg)


def wait_matched(graph, pairs):
    """Spin until each (publisher, count) has that many matched subscriptions."""
    assert graph.spin_until(
        lambda: all(pub.get_subscription_count() >= n for pub, n in pairs), wall_timeout_s=30
    ), "discovery did not complete"


def run_lockstep(graph, *, stop_s, plant_params=(), sensors=True, **controller_kwargs):
    """Plant + accelerometer + vision + collector + controller, run to ``stop_s``."""
    collector = graph.add(Collector(**graph.node_kwargs))
    controller = graph.add(SineController(**graph.node_kwargs, **controller_kwargs))
    accel = vision = None
    if sensors:
        accel = graph.add(AccelerometerNode(**graph.node_kwargs))
        vision = graph.add(VisionNode(**graph.node_kwargs))
    params = [p("stop_after_s", stop_s), p("lockstep_timeout_s", 5.0), *plant_params]
    plant = PlantNode(**graph.node_kwargs, parameter_overrides=params)
    n_truth = 4 if sensors else 2
    pairs = [(plant._truth_pub, n_truth), (controller.command_pub, 1), (controller.force_pub, 1)]
    pairs += [(plant._lvdt_pub, 1), (plant._encoder_pub, 1), (plant._clock_pub, 1), (plant._diag_pub, 1)]
    if sensors:
        pairs += [(accel._pub, 1), (vision._pub, 1)]
    wait_matched(graph, pairs)
    graph.add(plant)  # started only once everyone listens, so no node misses step 0
    stop_ns = round(stop_s * 1e9)
    def done():
        last = [collector.stamps(key)[-1:] == [stop_ns] for key in ("truth", "lvdt", "encoder")]
        if sensors:
            last += [collector.stamps("accel")[-1:] == [stop_ns], len(collector.got["vision"]) >= vision.published]
        return plant.stepper.stopped and all(last)

    assert graph.spin_until(done, wall_timeout_s=60), "lockstep run did not reach stop_after_s"
    return plant, collector


@pytest.mark.graph
def test_lockstep_graph_is_deterministic(graph, new_graph):
    runs = []
    for harness in (graph, new_graph()):
        _, collector = run_lockstep(harness, stop_s=0.3, strike_at=(10, 100 * MS))
        runs.append({key: collector.unique(key) for key in ("truth", "accel", "vision", "lvdt", "encoder")})
    first, second = runs
    assert len(first["truth"]) == 151 and len(first["accel"]) == 151
    assert len(first["vision"]) == 11  # 0, 30, ..., 300 ms
    for key in first:
        assert first[key] == second[key], f"{key} differs between two identical runs"


@pytest.mark.graph
def test_lockstep_steps_to_stop_and_strike_moves_the_tip(graph):
    plant, collector = run_lockstep(graph, stop_s=0.2, sensors=False, strike_at=(5, 60 * MS))
    stamps = collector.stamps("truth")
    assert sorted(set(stamps)) == list(range(0, 200 * MS + 1, T_NS))
    assert plant.stepper.k == 100 and plant.stepper.counts.steps == 100
    def last_clock():
        return collector.got["clock"] and stamp_to_ns(collector.got["clock"][-1].clock)

    assert graph.spin_until(lambda: last_clock() == 200 * MS, wall_timeout_s=10)
    forces = {stamp_to_ns(m.header.stamp): m.external_force for m in collector.got["truth"]}
    # The force reported at t_k is the one held over [t_{k-1}, t_k): the pulse [60, 62) ms.
    assert [t for t, f in sorted(forces.items()) if f != 0.0] == [62 * MS]
    assert forces[62 * MS] == pytest.approx(25.0)


@pytest.mark.graph
def test_scheduled_strike_equals_an_external_force_request(graph, new_graph):
    _, by_request = run_lockstep(graph, stop_s=0.1, sensors=False, strike_at=(5, 60 * MS))
    _, by_parameter = run_lockstep(
        new_graph(), stop_s=0.1, sensors=False,
        plant_params=[p("strike_time_s", 0.06), p("strike_impulse_Ns", 0.05), p("strike_duration_s", 0.002)],
    )
    assert by_parameter.unique("truth") == by_request.unique("truth")


@pytest.mark.graph
def test_hold_base_clamps_the_slide(graph, new_graph):
    _, free = run_lockstep(graph, stop_s=0.3, sensors=False)
    _, held = run_lockstep(new_graph(), stop_s=0.3, sensors=False, plant_params=[p("hold_base", True)])
    assert max(abs(m.base_position) for m in free.got["truth"]) > 1e-6
    assert max(abs(m.base_position) for m in held.got["truth"]) < 1e-12  # zero up to rounding


@pytest.mark.graph
def test_non_finite_stale_and_future_commands_are_counted(graph):
    extra = {
        5: [(T_NS, 1.0, 1.0)],  # one step ahead: future
        7: [(-T_NS, 1.0, 1.0)],  # the previous step again: stale
    }
    plant, collector = run_lockstep(graph, stop_s=1.2, sensors=False, extra=extra, nan_every=10)
    counts = plant.stepper.counts
    # ("stopped" is left out: the answer to the last step may or may not have arrived yet.)
    assert {k: counts.rejected[k] for k in ("non_finite", "stale", "future")} == {
        "non_finite": 60, "stale": 1, "future": 1,
    }
    assert counts.steps == 600
    for msg in collector.got["truth"]:
        assert all(math.isfinite(x) for x in fields_as_floats(msg))
    # Diagnostics at 1 Hz of simulated time (t = 0, 1 s) and once more at the stop.
    diagnostics = collector.got["diagnostics"]
    assert graph.spin_until(lambda: len(diagnostics) >= 3, wall_timeout_s=10)
    assert [stamp_to_ns(d.header.stamp) for d in diagnostics] == [0, 1000 * MS, 1200 * MS]
    last = diagnostics[-1]
    assert _diag(last, "steps") == "600" and _diag(last, "rejected_commands_non_finite") == "60"
    assert _diag(last, "rejected_commands_future") == "1" and _diag(last, "rejected_commands_stale") == "1"
    assert last.status[0].level == DiagnosticStatus.ERROR  # a command from the future is an error
    # Residence times: T for every step that ended with the flag set (truth at t_k, k >= 1).
    truth = {stamp_to_ns(m.header.stamp): m for m in collector.got["truth"]}
    for key, flag in (("base_stuck_time_s", "base_stuck"), ("stroke_at_stop_time_s", "stroke_at_stop")):
        expected = 0.002 * sum(getattr(m, flag) for t, m in truth.items() if t > 0)
        assert float(_diag(last, key)) == pytest.approx(expected, abs=1e-6), key


def fields_as_floats(msg):
    return [getattr(msg, n) for n, kind in msg.get_fields_and_field_types().items() if kind == "double"]


def _diag(array, key):
    return {kv.key: kv.value for kv in array.status[0].values}.get(key)


@pytest.mark.graph
def test_free_run_records_a_passive_impulse_response(graph):
    collector = graph.add(Collector(**graph.node_kwargs))
    plant = PlantNode(
        **graph.node_kwargs,
        parameter_overrides=[p("mode", "free_run"), p("stop_after_s", 0.2), p("strike_time_s", 0.05)],
    )
    wait_matched(graph, [(plant._truth_pub, 1)])
    graph.add(plant)
    assert graph.spin_until(lambda: collector.stamps("truth")[-1:] == [200 * MS], wall_timeout_s=60)
    assert collector.stamps("truth") == list(range(0, 200 * MS + 1, T_NS))
    before = [abs(m.tip_position) for m in collector.got["truth"] if stamp_to_ns(m.header.stamp) <= 50 * MS]
    after = [abs(m.tip_position) for m in collector.got["truth"] if stamp_to_ns(m.header.stamp) > 50 * MS]
    assert max(before) == 0.0
    assert max(after) > 1e-5
    assert plant.stepper.stopped and plant.stepper.counts.steps == 100


@pytest.mark.graph
def test_lockstep_republishes_step_zero_for_late_joiners(graph):
    plant = graph.add(PlantNode(**graph.node_kwargs, parameter_overrides=[p("lockstep_timeout_s", 0.05)]))
    assert graph.spin_until(lambda: plant._started, wall_timeout_s=10)
    collector = graph.add(Collector(**graph.node_kwargs))
    assert graph.spin_until(lambda: len(collector.got["truth"]) >= 2, wall_timeout_s=30)
    assert set(collector.stamps("truth")) == {0}
    assert plant.stepper.k == 0 and plant.stepper.counts.republished >= 2


@pytest.mark.graph
def test_wall_clock_mode_steps_without_commands_and_no_clock(graph):
    collector = graph.add(Collector(**graph.node_kwargs))
    plant = PlantNode(**graph.node_kwargs, parameter_overrides=[p("mode", "wall_clock")])
    wait_matched(graph, [(plant._truth_pub, 1)])
    graph.add(plant)
    assert graph.spin_until(lambda: len(collector.got["lvdt"]) >= 5, wall_timeout_s=30)
    stamps = collector.stamps("lvdt")
    assert all(b - a == T_NS for a, b in zip(stamps, stamps[1:]))
    assert plant._clock_pub is None and collector.got["clock"] == []


def drive(graph, driver, sensors, collector, steps, position, acceleration):
    """Send truth for steps 0..steps-1; returns, per vision sample, the truth stamp it followed."""
    published_at = []
    for k in range(steps):
        t_ns = k * T_NS
        before = sum(getattr(s, "published", 0) for s in sensors if isinstance(s, VisionNode))
        driver.send(t_ns, position(t_ns), acceleration(t_ns))
        assert graph.spin_until(lambda t_ns=t_ns: all(s.filter.last_ns == t_ns for s in sensors), wall_timeout_s=10)
        after = sum(getattr(s, "published", 0) for s in sensors if isinstance(s, VisionNode))
        published_at += [t_ns] * (after - before)
    expected = sum(s.published for s in sensors)
    def got():
        return len(collector.got["accel"]) + len(collector.got["vision"])

    assert graph.spin_until(lambda: got() >= expected, wall_timeout_s=10)
    return published_at


def position_of(t_ns):
    return 0.01 * math.sin(2 * math.pi * 3.0 * t_ns * 1e-9) + 0.002


def accel_of(t_ns):
    return -0.5 * math.cos(2 * math.pi * 5.0 * t_ns * 1e-9)


def sensor_graph(graph, accel_params=(), vision_params=()):
    collector = graph.add(Collector(**graph.node_kwargs))
    driver = graph.add(TruthDriver(**graph.node_kwargs))
    accel = graph.add(AccelerometerNode(**graph.node_kwargs, parameter_overrides=list(accel_params)))
    vision = graph.add(VisionNode(**graph.node_kwargs, parameter_overrides=list(vision_params)))
    wait_matched(graph, [(driver.pub, 3), (accel._pub, 1), (vision._pub, 1)])
    return collector, driver, accel, vision


@pytest.mark.graph
def test_accelerometer_every_step_with_bias_and_no_noise(graph):
    collector, driver, accel, vision = sensor_graph(
        graph, [p("noise_std", 0.0), p("bias", 0.25)], [p("noise_std", 0.0)]
    )
    drive(graph, driver, [accel, vision], collector, 40, position_of, accel_of)
    assert collector.stamps("accel") == [k * T_NS for k in range(40)]
    for msg in collector.got["accel"]:
        assert msg.acceleration == pytest.approx(accel_of(stamp_to_ns(msg.header.stamp)) + 0.25, abs=1e-12)


@pytest.mark.graph
def test_accelerometer_period_mean_sampling_reads_the_velocity_change(graph):
    collector, driver, accel, vision = sensor_graph(graph, [p("noise_std", 0.0), p("sampling", "period_mean")])
    def velocity_of(t_ns):
        return 0.3 * math.sin(2 * math.pi * 4.0 * t_ns * 1e-9) + 1e-3 * (t_ns // T_NS) ** 2

    for k in range(12):
        driver.send(k * T_NS, position_of(k * T_NS), accel_of(k * T_NS), velocity_of(k * T_NS))
        assert graph.spin_until(lambda k=k: accel.filter.last_ns == k * T_NS, wall_timeout_s=10)
    assert graph.spin_until(lambda: len(collector.got["accel"]) == 12, wall_timeout_s=10)
    got = [msg.acceleration for msg in collector.got["accel"]]
    assert got[0] == pytest.approx(accel_of(0), abs=1e-12)  # no previous sample: instantaneous
    expected = [(velocity_of(k * T_NS) - velocity_of((k - 1) * T_NS)) / (T_NS * 1e-9) for k in range(1, 12)]
    np.testing.assert_allclose(got[1:], expected, rtol=1e-9)


@pytest.mark.graph
def test_accelerometer_decimation(graph):
    collector, driver, accel, vision = sensor_graph(graph, [p("decimation", 4)])
    drive(graph, driver, [accel, vision], collector, 20, position_of, accel_of)
    assert collector.stamps("accel") == [k * T_NS for k in range(0, 20, 4)]


@pytest.mark.graph
@pytest.mark.parametrize(("n_steps", "latency_s"), [(15, 0.0), (7, 0.0), (7, 0.01), (4, 0.003)])
def test_vision_rate_and_latency_in_sim_time(graph, n_steps, latency_s):
    collector, driver, accel, vision = sensor_graph(
        graph, [], [p("period_steps", n_steps), p("latency_s", latency_s), p("noise_std", 0.0)]
    )
    steps = 3 * 15 + 10
    published_at = drive(graph, driver, [accel, vision], collector, steps, position_of, accel_of)
    exposures = collector.stamps("vision")
    period_ns = n_steps * T_NS
    latency_ns = round(latency_s * 1e9)
    expected = [e for e in range(0, steps * T_NS, period_ns) if e + latency_ns <= (steps - 1) * T_NS]
    assert exposures == expected
    # Published on the first plant step at or after exposure + latency.
    assert published_at == [-(-(e + latency_ns) // T_NS) * T_NS for e in expected]
    for msg in collector.got["vision"]:
        assert msg.valid
        assert msg.position == pytest.approx(position_of(stamp_to_ns(msg.header.stamp)), abs=1e-12)


@pytest.mark.graph
def test_vision_dropouts_at_the_configured_rate(graph):
    collector, driver, accel, vision = sensor_graph(
        graph, [], [p("period_steps", 1), p("dropout_probability", 0.3), p("seed", 11)]
    )
    n = 300
    drive(graph, driver, [accel, vision], collector, n, position_of, accel_of)
    invalid = sum(not m.valid for m in collector.got["vision"])
    assert len(collector.got["vision"]) == n
    sigma = math.sqrt(n * 0.3 * 0.7)
    assert abs(invalid - 0.3 * n) < 4 * sigma


@pytest.mark.graph
def test_sensor_nodes_ignore_old_stamps_and_resend_duplicates_identically(graph):
    collector, driver, accel, vision = sensor_graph(graph)
    drive(graph, driver, [accel, vision], collector, 3, position_of, accel_of)
    driver.send(4 * MS, 0.0, 0.0)  # the last step again (a lockstep re-publish)
    driver.send(2 * MS, 0.0, 0.0)  # older: ignored
    assert graph.spin_until(lambda: accel.ignored == 1 and vision.ignored == 1, wall_timeout_s=10)
    assert graph.spin_until(lambda: len(collector.got["accel"]) == 4, wall_timeout_s=10)
    assert fields(collector.got["accel"][3]) == fields(collector.got["accel"][2])


# ----------------------------------------------------------------------- parameters
@pytest.mark.parametrize(
    ("specs", "values", "match"),
    [
        (PLANT_PARAMS, {"period_s": -0.002}, "^period_s: value -0.002 is below"),
        (PLANT_PARAMS, {"n_modes": 0}, "^n_modes"),
        (PLANT_PARAMS, {"lockstep_timeout_s": math.nan}, "^lockstep_timeout_s: .* not finite"),
        (PLANT_PARAMS, {"saturation": 1}, "^saturation: expected true/false"),
        (PLANT_PARAMS, {"strike_duration_s": 0.0}, "^strike_duration_s"),
        (ACCEL_PARAMS, {"noise_std": -1.0}, "^noise_std"),
        (ACCEL_PARAMS, {"decimation": 0}, "^decimation"),
        (VISION_PARAMS, {"dropout_probability": 1.5}, "^dropout_probability: .* above"),
        (VISION_PARAMS, {"period_steps": 2.5}, "^period_steps: expected an integer"),
        (VISION_PARAMS, {"shutter": 1}, "^shutter: unknown parameter"),
    ],
)
def test_validate_values_rejects_bad_parameters(specs, values, match):
    with pytest.raises(ParameterError, match=match):
        validate_values(specs, values)


@pytest.mark.graph
@pytest.mark.parametrize(
    ("node_class", "params", "match"),
    [
        (PlantNode, [p("n_modes", 0)], "^n_modes"),
        (PlantNode, [p("mode", "fast")], "^mode: 'fast' is not one of"),
        (PlantNode, [p("period_s", 1.0000005e-3)], "^period_s: .* whole number of nanoseconds"),
        (PlantNode, [p("rig_file", "/nonexistent/rig.yaml")], "cannot read /nonexistent/rig.yaml"),
        (PlantNode, [p("seed", -3)], "^seed"),
        (AccelerometerNode, [p("noise_std", -0.1)], "^noise_std"),
        (AccelerometerNode, [p("sampling", "boxcar")], "^sampling: 'boxcar' is not one of"),
        (VisionNode, [p("latency_s", -1.0)], "^latency_s"),
    ],
)
def test_nodes_reject_bad_parameters(graph, node_class, params, match):
    with pytest.raises(ParameterError, match=match):
        node_class(**graph.node_kwargs, parameter_overrides=params)


# ------------------------------------------------------------------- executables
def _run_plant(env, *ros_args, timeout=60):
    code = "import sys; from mmam_plant_sim.plant_node import main; sys.exit(main())"
    return subprocess.run(
        [sys.executable, "-c", code, "--ros-args", *ros_args],
        env=env, capture_output=True, text=True, timeout=timeout, cwd=Path(__file__).parent,
    )


@pytest.mark.graph
def test_exit_on_stop_ends_the_process_cleanly(domain_env):
    result = _run_plant(domain_env, "-p", "mode:=free_run", "-p", "stop_after_s:=0.05", "-p", "exit_on_stop:=true")
    assert result.returncode == 0, result.stderr
    assert "Traceback" not in result.stderr


@pytest.mark.graph
def test_bad_parameter_on_the_command_line_is_one_error_line(domain_env):
    result = _run_plant(domain_env, "-p", "n_modes:=0")
    assert result.returncode == 2
    errors = [line for line in result.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and "n_modes" in errors[0]
    assert "Traceback" not in result.stderr
