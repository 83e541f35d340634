"""The non-linear path's stacked sub-step runs against sub-steps taken one at a time."""

from __future__ import annotations

import numpy as np
import pytest

from mmam_common.rig.params import load_rig_parameters
from mmam_plant_sim.simulator import NonlinearOptions, PlantSimulator

PERIOD_S = 2e-3
SUBSTEPS = 10


@pytest.fixture(scope="module")
def rig():
    return load_rig_parameters()


def test_zoh_run_is_the_powers_of_one_substep(rig):
    sim = PlantSimulator(rig, 3, NonlinearOptions())
    cset, _targets = sim._active()
    h = PERIOD_S / SUBSTEPS
    phi, gamma = cset.zoh(h, sim._gen.stiffness)
    powers, drives = cset.zoh_run(h, 4, sim._gen.stiffness)
    rng = np.random.default_rng(3)
    z, f = rng.normal(size=phi.shape[0]), rng.normal(size=gamma.shape[1])
    stacked = (powers @ z + drives @ f).reshape(4, -1)
    for i in range(4):
        z = phi @ z + gamma @ f
        np.testing.assert_allclose(stacked[i], z, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("scale, seed", [((1.0, 3.0, 1.0), 1), ((10.0, 10.0, 0.0), 2), ((0.5, 1.5, 0.0), 3)])
def test_stacked_runs_match_single_substeps(rig, scale, seed):
    # Each 2 ms step of ``batched`` takes its 10 sub-steps as stacked runs; ``single`` is
    # stepped every 0.2 ms, so each of its steps is one sub-step. Same inputs held per 2 ms:
    # the same events (stops, stiction, chain contact) at the same sub-steps, and states equal
    # up to round-off. Scales: random commands [V] / force [N]; (10, 10) drives the proof
    # mass into its end stops and the slide through stick-slip.
    rng = np.random.default_rng(seed)
    inputs = rng.normal(size=(400, 3)) * np.array(scale)
    batched = PlantSimulator(rig, 3, NonlinearOptions())
    single = PlantSimulator(rig, 3, NonlinearOptions())
    for sim in (batched, single):
        sim.apply_tip_impulse(0.05)
    events = {"stroke_at_stop": 0, "base_stuck": 0, "in_backlash": 0}
    for vm, vb, force in inputs:
        a = batched.step(PERIOD_S, vm, vb, force)
        for _ in range(SUBSTEPS):
            b = single.step(PERIOD_S / SUBSTEPS, vm, vb, force)
        for flag in events:
            assert getattr(a, flag) == getattr(b, flag), flag
            events[flag] += getattr(a, flag)
        np.testing.assert_allclose(batched.state, single.state, rtol=0, atol=1e-12)
    assert events["base_stuck"] > 0  # the cases do exercise the events
    if scale[0] >= 10:
        assert events["stroke_at_stop"] > 0
