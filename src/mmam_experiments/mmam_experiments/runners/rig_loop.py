"""The experiment through the frame protocol without ROS or sockets: the rig emulator's
device core, the bridge core and the estimator and controller cores in one loop. Pure.

Each period: the device ticks (:class:`~mmam_bridge.emulator_core.RigEmulatorCore`) and its
sensor frame (encoded, through a seeded :class:`~mmam_bridge.faults.FaultInjector`) reaches
the :class:`~mmam_bridge.bridge_core.BridgeCore` ``delay_ns`` later (host time = device time +
delay); each sample the bridge releases goes to the estimator (with the camera frames) and the
controller, whose command goes back through the bridge (saturation, arming) as a command
frame, which the device takes before its next tick. So the command computed from sample
``k`` acts over ``[t_k, t_{k+1})``, as in the lockstep graph: with no faults this loop differs
from :func:`mmam_experiments.closed_loop.run_case` only by the float32 wire format of the
readings and by the stamps' constant offset (``delay_ns``). A lost sensor frame is a step the
controller does not compute: the device holds the last command.

The deterministic reference for the real-time ``run_rig`` (which adds the wall clock, UDP and
the machine's scheduling) and the test of the counts under faults.
"""

from __future__ import annotations

import sys
from collections import deque
from typing import Any

import numpy as np

from mmam_bridge.bridge_core import BridgeConfig, BridgeCore
from mmam_bridge.calibration import Calibration
from mmam_bridge.emulator_core import DeviceConstants, EmulatorConfig, RigEmulatorCore
from mmam_bridge.faults import FaultConfig, FaultInjector
from mmam_bridge.protocol import CommandFrame, decode, encode
from mmam_common.cli import ArgumentParser
from mmam_common.rig.params import load_rig_parameters
from mmam_common.rig.stamps import s_to_ns
from mmam_common.rig.validation import validate_values
from mmam_controller.controller import EngageGate, Measurement
from mmam_controller.design import LqrWeights
from mmam_controller.node_params import CONTROLLER_PARAMS, design_from_values
from mmam_estimator.core import ESTIMATOR_PARAMS, EstimatorCore
from mmam_experiments.case import ImpulseCase, node_parameters, paper_case
from mmam_experiments.closed_loop import run_case
from mmam_experiments.runners.run_rig import rig_metrics

__all__ = ["run_protocol_loop", "device_calibration", "SETTLING_MMAM_WEIGHTS"]

SETTLING_MMAM_WEIGHTS = LqrWeights(q1=1.0, q2=1.740685522349693, q3=0.35601029026085546, q4=0.5368816069801774,
                                   r1=1.5405020266707035, r2=0.06316997070724127)
"""An mmam design that settles, for the fault tests (an input, not a result): the weights
``scripts/ros2run mmam_experiments impulse_experiment --mode mmam --tune --json`` printed here
(the ``mmam_tuned`` row of docs/controller.md), paper units. The paper's mmam weights leave the
stiction-held slide ~20 % of the peak away at 5 s even without faults (steady state 0.057 in of a
0.292 in peak), so "|y| below 10 % of the peak by the end" needs a design that settles."""


def device_calibration(device: DeviceConstants) -> Calibration:
    """The exact calibration of an emulated device (what the calibration tool should find)."""
    return Calibration(device.accel_v_per_mps2, device.accel_bias_v, device.lvdt_v_per_m, device.lvdt_zero_v,
                       device.encoder_counts_per_rev, device.encoder_home_counts, device.camera_px_per_m,
                       device.camera_u0_px)


def run_protocol_loop(case: ImpulseCase, faults: FaultConfig | None = None, delay_ns: int = 300_000,
                      device: DeviceConstants | None = None, command_delay_steps: int = 0) -> dict[str, Any]:
    """Run ``case`` through the protocol (module docstring).

    ``command_delay_steps`` > 0 holds every command frame that many periods before the device
    takes it (a host that answers late: the latency budget of the real-time run).

    Returns
    -------
    dict
        ``truth``: arrays by :data:`~mmam_bridge.emulator_core.TRUTH_FIELDS`; ``bridge``: the
        bridge core's report; ``injected``: the fault counts; ``held``: a reordered frame
        still held at the end (never sent).
    """
    device = device or DeviceConstants()
    params = node_parameters(case, separate_processes=False)
    ev = validate_values(ESTIMATOR_PARAMS, {**params["estimator"], "input_order": "arrival"})
    cv = validate_values(CONTROLLER_PARAMS, params["controller"])
    rig = load_rig_parameters(case.rig_file or None)
    period_ns = 2_000_000
    emulator = RigEmulatorCore(rig, EmulatorConfig(
        period_ns=period_ns, clamp_proof_mass=case.mode != "mmam", linear=case.linear_plant,
        strike_time_ns=s_to_ns(case.strike_time_s), strike_impulse_Ns=case.impulse_Ns,
        seeds=(case.lvdt_seed, case.accel_seed, case.vision_seed), device=device))
    bridge = BridgeCore(device_calibration(device), BridgeConfig(meters_per_motor_rad=rig.meters_per_motor_rad))
    injector = FaultInjector(faults or FaultConfig())
    estimator = EstimatorCore(ev)
    controller = design_from_values(load_rig_parameters(cv["rig_file"] or None), cv)
    gate = EngageGate(cv["engage_position_std"])
    rows = []
    in_flight: deque[CommandFrame] = deque()
    n_steps = int(round(case.duration_s * 1e9 / period_ns))
    for _ in range(n_steps):
        frame, vision, truth = emulator.tick()
        rows.append(truth)
        now = frame.device_time_ns + delay_ns
        for v in vision:
            sample_v = bridge.on_vision_datagram(encode(v), now)
            if sample_v is not None:
                estimator.vision(sample_v.stamp_ns, sample_v.position_m, sample_v.valid, 0)
        for _send_ns, data in injector.push(encode(frame), frame.device_time_ns):
            sample = bridge.on_sensor_datagram(data, now)
            if sample is None:
                continue
            if not bridge.armed:
                bridge.arm(now)
            estimates = estimator.accel(sample.stamp_ns, sample.acceleration_mps2, 0)
            if not estimates:
                continue
            e = estimates[-1]
            measurement = Measurement(float(e.position), float(e.velocity), sample.stroke_m, sample.base_position_m)
            if gate.ready(float(e.covariance[0, 0])):
                step = controller.update(measurement, cv["period_s"])
            else:
                step = controller.observe(measurement, cv["period_s"])
            command = decode(bridge.on_command(sample.stamp_ns, step.coil_voltage, step.base_voltage, now))
            assert isinstance(command, CommandFrame)
            in_flight.append(command)
        while len(in_flight) > command_delay_steps:
            emulator.on_command(in_flight.popleft(), emulator.t_ns)
    truth_arrays = {name: np.array([getattr(r, name) for r in rows], dtype=float) for name in rows[0]._fields}
    return {"truth": truth_arrays, "bridge": bridge.report(), "injected": dict(injector.injected),
            "held": injector.held}


def latency_table(modes: tuple[str, ...] = ("base", "mmam"),
                  delays: tuple[int, ...] = (0, 1, 2, 5, 10, 25, 50, 100)) -> str:
    """The markdown table of docs/hardware_protocol.md "Commands late", and the protocol loop
    against the closed loop (the paper case of each mode)."""

    lines = ["| d (periods) | " + " | ".join(str(d) for d in delays) + " |",
             "|---|" + "---|" * len(delays)]
    compare = []
    for mode in modes:
        case = paper_case(mode)
        cells = []
        for d in delays:
            m = rig_metrics(run_protocol_loop(case, command_delay_steps=d)["truth"], case.strike_time_s)
            cells.append(f"{m['peak_y_m'] * 1e3:.3g} / {m['rms_y_m'] * 1e3:.3g}")
            if d == 0:
                ref = run_case(case).metrics
                peak = 100 * abs(m["peak_y_m"] / ref["peak_y_m"] - 1)
                rms = 100 * abs(m["rms_y_m"] / ref["rms_y_m"] - 1)
                compare.append(f"{mode}: protocol loop vs closed loop: peak {peak:.2f} %, rms {rms:.2f} %")
        lines.append(f"| {mode} peak / rms [mm] | " + " | ".join(cells) + " |")
    return "\n".join(lines + [""] + compare)


def main(argv: list[str] | None = None) -> int:
    """Entry point ``rig_loop``: print :func:`latency_table`."""

    parser = ArgumentParser(prog="rig_loop", description="The loop through the protocol: commands late, "
                            "and against the closed loop (docs/hardware_protocol.md).")
    parser.add_argument("--delays", default="0,1,2,5,10,25,50,100", help="periods, comma-separated")
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    try:
        delays = tuple(int(d) for d in args.delays.split(","))
    except ValueError:
        parser.error(f"argument --delays: expected integers, got {args.delays!r}")
    if any(d < 0 for d in delays):
        parser.error("argument --delays: periods must be >= 0")
    print(latency_table(delays=delays))
    return 0
