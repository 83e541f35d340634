"""The base PRBS clock design and its study (docs/identification.md, "PRBS bit length of the base")."""

import math

import numpy as np
import pytest

from mmam_common.rig.params import load_rig_parameters
from mmam_experiments.studies import base_prbs_study
from mmam_experiments.studies.identify_experiment import default_prbs_clock
from mmam_ident.physical import base_time_constant
from mmam_plant_sim.model import build_linear_model


def test_the_slide_time_constant_is_the_coupled_models_slowest_pole():
    rig = load_rig_parameters()
    tau = base_time_constant(rig)
    assert tau == pytest.approx((rig.J + (rig.m * rig.L + rig.M + rig.m_c) * rig.meters_per_motor_rad**2)
                                / (rig.B2 + rig.Kt2 * rig.Ke2 / rig.R2))
    poles = np.linalg.eigvals(build_linear_model(rig, 3).A)
    slowest = min(-p.real for p in poles if abs(p) > 1e-9 and abs(p.imag) < 1e-9)
    assert 1 / tau == pytest.approx(slowest, rel=0.01)  # the beam's reaction moves it by 0.3 %


def test_default_clocks_are_the_seeds_for_the_actuator_and_designed_for_the_base():
    assert default_prbs_clock("actuator", 8.0) == (1, 0)
    assert default_prbs_clock("base", 8.0) == (48, 6)
    rise = math.log(9) * base_time_constant(load_rig_parameters())
    bits, order = default_prbs_clock("base", 8.0)
    assert order * bits * 2e-3 >= rise and (2**order - 1) * bits * 2e-3 <= 8.0


def test_a_linear_base_run_recovers_table2_through_the_rig_model():
    run = base_prbs_study.run_one(48, 6, 1, linear=True)
    assert run.j_ratio == pytest.approx(1.0, abs=2e-3) and run.b2_ratio == pytest.approx(1.0, abs=2e-3)
    assert run.rig_fit > 99.0 and not run.refused
    assert run.best == max(run.fits, key=run.fits.get)


def test_the_table_gives_median_and_range_per_clock_and_counts_refusals():
    def run(bits, state, arx, rig_fit):
        return base_prbs_study.StudyRun(bits, 0, state, {"arx": arx, "armax": 50.0, "oe": 40.0},
                                        "arx" if arx > 50 else "armax", rig_fit, 1.0, 2.0, 0.01)

    text = base_prbs_study.markdown([run(5, 1, 60.0, 70.0), run(5, 2, 10.0, 30.0), run(5, 3, 20.0, 55.0)])
    row = text.splitlines()[2]
    assert row.startswith("| 10 (auto) | 3 | 1 / 2 / 0 | 20.0 [10.0, 60.0] |")
    # refused: the rig model more than 2 points below the best black-box fit:
    # 70 vs 60 kept, 30 vs 50 refused, 55 vs 50 kept.
    assert "| 55.0 [30.0, 70.0] | 1 |" in row


def test_bad_command_lines_are_one_line_errors(usage_error):
    assert "argument --bit-steps: must be in [1, 1000], got 0" in usage_error(base_prbs_study.main, ["--bit-steps", "0"])
