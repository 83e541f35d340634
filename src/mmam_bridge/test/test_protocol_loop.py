"""The loop closed through the protocol (device core -> frames -> bridge core -> estimator and
controller cores -> command frames -> device), deterministic, with and without faults."""

import numpy as np
import pytest

from mmam_bridge.faults import FaultConfig
from mmam_experiments.case import ImpulseCase, paper_case
from mmam_experiments.closed_loop import run_case
from mmam_experiments.runners.rig_loop import SETTLING_MMAM_WEIGHTS, run_protocol_loop
from mmam_experiments.runners.run_rig import rig_metrics

# docs/hardware_protocol.md "Tests": the protocol loop differs from the lockstep closed loop only
# by the float32 readings (relative 6e-8) and a constant stamp offset; the non-linear loop
# amplifies round-off (the ensemble's reason to exist), measured at <= 0.3 % (peak) and 1.1 %
# (rms) for base and mmam (`rig_loop`): the stated bound is 5 %.
SAME_LOOP_TOLERANCE = 0.05



@pytest.mark.parametrize("mode", ["base", "mmam"])
def test_the_protocol_loop_rejects_the_impulse_as_the_closed_loop_does(mode):
    case = paper_case(mode)
    run = run_protocol_loop(case)
    got = rig_metrics(run["truth"], case.strike_time_s)
    ref = run_case(case).metrics
    for key in ("peak_y_m", "rms_y_m"):
        assert got[key] == pytest.approx(ref[key], rel=SAME_LOOP_TOLERANCE), key
    assert run["bridge"]["commands"]["commands_sent"] == int(case.duration_s / 0.002)
    assert run["bridge"]["sensor_frames"]["lost"] == 0


def test_with_loss_corruption_duplication_and_reordering_the_loop_is_stable_and_counts_match():
    case = ImpulseCase(mode="mmam", weights=SETTLING_MMAM_WEIGHTS)
    faults = FaultConfig(loss=0.05, corrupt=0.01, duplicate=0.01, reorder=0.01, seed=7)
    run = run_protocol_loop(case, faults)
    m = rig_metrics(run["truth"], case.strike_time_s)
    assert not m["end_stop_contact"]
    assert m["final_over_peak"] < 0.10
    assert np.all(np.abs(run["truth"]["stroke"]) < 0.18 * 0.0254)
    frames, drops, injected = run["bridge"]["sensor_frames"], run["bridge"]["sensor_drops"], run["injected"]
    # The last frame (tick n) is received unless faulted: then the tail is unseen, stated here.
    n = injected["frames"]
    unseen = n - frames["received"] - frames["lost"]
    assert 0 <= unseen <= 3
    assert sum(drops.values()) == injected["corrupted"]
    assert frames["duplicate"] == injected["duplicated"]
    assert frames["late"] == injected["reordered"] - run["held"]
    assert frames["lost"] + unseen == injected["lost"] + injected["corrupted"] + run["held"]
    assert injected["lost"] > 100 and injected["corrupted"] > 10  # the faults did happen (2500 frames)
