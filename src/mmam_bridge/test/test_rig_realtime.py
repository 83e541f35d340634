"""The graph against the rig emulator in real time over loopback UDP (processes, wall clock).

Behind ``MMAM_RIG_TESTS=1`` (``scripts/test_rig.sh``): each run takes 15-30 s and its outcome
depends on the machine holding the 2 ms loop, which a loaded 2-core machine does not
(docs/hardware_protocol.md "Real-time runs"). The deterministic twins of these tests (the
protocol loop, the counts) are in the default suite (test_protocol_loop.py).
"""

import os
import signal
import time

import numpy as np
import pytest

from mmam_controller.design import paper_weights
from mmam_experiments.case import ImpulseCase
from mmam_experiments.runners.rig_loop import SETTLING_MMAM_WEIGHTS
from mmam_experiments.runners.run_rig import RigRun, read_truth, run_rig
from mmam_experiments.studies.ensemble import Variant, run_ensemble

pytestmark = [
    pytest.mark.graph,
    pytest.mark.slow,
    pytest.mark.skipif(not os.environ.get("MMAM_RIG_TESTS"), reason="real-time rig runs: MMAM_RIG_TESTS=1 "
                       "(scripts/test_rig.sh)"),
]

# docs/hardware_protocol.md "Real-time runs": stated before the runs.
LATENCY_BUDGET_MS = 20.0
"""p99 sample-to-command latency for which the margins below hold (10 periods)."""
PEAK_MARGIN = 0.10
RMS_MARGIN = 0.50
"""Widening of the ensemble's [min, max]: the protocol loop with commands 0-10 periods late moved
the peak by <= 1 % and the rms by <= 45 % (base; stick-slip), see the doc."""


def _ensemble_range(mode, n=10):
    result = run_ensemble([Variant(mode, mode, paper_weights(mode))], n, jobs=1, progress=False)
    runs = result.metrics[mode]
    return {k: (min(r[k] for r in runs), max(r[k] for r in runs)) for k in ("peak_y_m", "rms_y_m")}


@pytest.mark.parametrize("layout", ["loop_host", "nodes"])
def test_the_loop_closes_through_the_emulator_and_rejects_the_impulse(tmp_path, layout):
    results, errors = run_rig("base", tmp_path / "run", duration_s=4.5, layout=layout)
    assert errors == []
    latency = results["bridge"]["command_latency"]
    assert latency["p99_ms"] <= LATENCY_BUDGET_MS, (
        f"the machine did not hold the loop: p99 sample-to-command latency {latency['p99_ms']:.1f} ms "
        f"> {LATENCY_BUDGET_MS} ms (load {os.getloadavg()[0]:.1f}); the margins do not apply")
    m = results["metrics"]
    band = _ensemble_range("base")
    lo, hi = band["peak_y_m"]
    assert lo * (1 - PEAK_MARGIN) <= m["peak_y_m"] <= hi * (1 + PEAK_MARGIN)
    lo, hi = band["rms_y_m"]
    assert lo * (1 - RMS_MARGIN) <= m["rms_y_m"] <= hi * (1 + RMS_MARGIN)


def test_with_loss_corruption_and_jitter_the_loop_is_stable_and_counts_match(tmp_path):
    faults = {"loss": 0.05, "corrupt": 0.01, "jitter": 0.002}
    case = ImpulseCase(mode="mmam", weights=SETTLING_MMAM_WEIGHTS)
    results, errors = run_rig("mmam", tmp_path / "run", duration_s=4.5, faults=faults, fault_seed=3, case=case)
    assert errors == []
    m = results["metrics"]
    assert not m["end_stop_contact"]
    assert m["final_over_peak"] < 0.10
    c = results["counts_check"]
    assert c["duplicate"] == [0, 0] and c["late"] == [0, 0]
    # Frames the emulator sent after the bridge stopped are unseen (neither received nor lost):
    # the injected corruptions and losses among them are the difference.
    bridge_dropped, injected_corrupt = c["corrupt_dropped"]
    assert bridge_dropped > 0 and 0 <= injected_corrupt - bridge_dropped <= c["unseen"]
    bridge_lost, injected_lost = c["lost"]
    assert 0 <= injected_lost - bridge_lost <= c["unseen"]


def _started(tmp_path, **kwargs):
    run = RigRun("base", tmp_path / "run", **kwargs)
    errors = run.start()
    assert errors == []
    time.sleep(1.0)
    return run


def test_killing_the_bridge_makes_the_emulator_watchdog_zero_the_outputs(tmp_path):
    run = _started(tmp_path, watchdog_timeout_s=0.1)
    try:
        # The bridge's process (with --compose, the loop's: estimator and controller die with it).
        bridge = run.graph.processes[run.process_of("bridge")]
        os.killpg(bridge.pid, signal.SIGKILL)
        bridge.wait()
        time.sleep(1.0)
        run.graph.stop([n for n in run.nodes if n != run.process_of("bridge")])
        assert run.stop_emulator() == 0
        report = __import__("json").loads(run.emulator_report.read_text())
    finally:
        run.close()
    truth = read_truth(run.truth_log)
    last, first = report["last_command_s"], report["first_watchdog_s"]
    assert first is not None and last is not None
    # Device time: the first tick whose period starts more than the timeout after the last command.
    assert 0.1 < first - last <= 0.1 + 2 * 0.002 + 1e-9
    after = truth["t_s"] >= first
    assert np.all(truth["coil_command"][after] == 0) and np.all(truth["base_command"][after] == 0)
    assert np.all(truth["watchdog"][after] == 1)


def test_killing_the_emulator_makes_the_bridge_report_it_and_command_zero(tmp_path):
    from mmam_bridge.frame_log import HOST_TO_DEVICE, read_frame_log
    from mmam_bridge.protocol import decode

    run = _started(tmp_path)
    try:
        os.killpg(run.emulator.pid, signal.SIGKILL)
        run.emulator.wait()
        assert run.graph.wait_for_log(run.process_of("bridge"), "state device_lost", 30.0)
        time.sleep(1.0)
        run.graph.stop(list(run.nodes))
    finally:
        run.close()
    log = run.graph.log_text(run.process_of("bridge"))
    lost_at = log.index("state device_lost")
    assert "no sensor frame for" in log[lost_at:]
    sent = [(r.t_ns, decode(r.data)) for r in read_frame_log(tmp_path / "run" / "frames.log")
            if r.direction == HOST_TO_DEVICE]
    last_sensor = max(r.t_ns for r in read_frame_log(tmp_path / "run" / "frames.log") if r.direction == 0)
    after = [f for t, f in sent if t > last_sensor + 50_000_000 + 20_000_000]
    assert len(after) >= 5  # zero commands keep coming (every 10 ms; fewer on a loaded machine)
    assert all(f.coil_v == 0.0 and f.base_v == 0.0 and f.flags == 0 for f in after)


def test_the_serial_path_over_a_pty_closes_the_loop(tmp_path):
    results, errors = run_rig("base", tmp_path / "run", duration_s=2.0, serial=True)
    assert errors == []
    b, e = results["bridge"], results["emulator"]
    assert b["sensor_frames"]["received"] > 1000 and sum(b["sensor_drops"].values()) == 0
    assert b["serial"]["drops"]["bad_crc"] == 0  # whole frames only, even when the host lags
    assert e["commands"]["received"] > 1000 and e["serial"]["drops"]["bad_crc"] == 0
    # Frames the emulated UART dropped (host too slow to read) are lost, not corrupt:
    assert b["sensor_frames"]["lost"] <= e["serial"]["overruns"]
    assert results["metrics"]["peak_y_m"] > 0


def test_an_attack_of_foreign_datagrams_changes_no_command_and_disarms_nothing(tmp_path):
    """Issue 21: foreign frames and random datagrams for a second from the strike on; the attacked
    run's frame log, replayed through the cores as received and without the foreign datagrams,
    gives the same commands, and they are the live loop's."""
    from mmam_loop_host.replay_loop import compare, settings_from_params

    results, errors = run_rig("mmam", tmp_path / "run", duration_s=4.5, attack=True)
    assert errors == [] and not results["failed"]
    attack = results["attack"]
    assert attack["sent"]["host"]["total"] == 5000 and attack["sent"]["host"]["send_errors"] == 0
    # Every foreign datagram that reached a socket is dropped by source (a full socket buffer
    # could lose some before anyone reads them: at most what was sent).
    for port, dropped in attack["foreign_source_dropped"].items():
        assert 0 < dropped <= attack["sent"][port]["total"]
    report = compare(tmp_path / "run" / "frames.log", settings_from_params(tmp_path / "run" / "params.yaml"))
    assert report["as_received"]["foreign"] > 0
    assert report["same_commands"] and report["same_as_logged"]
