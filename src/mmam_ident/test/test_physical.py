"""Discrete model -> physical parameters (Eq. 20 corrected, Eqs. 10-11), with uncertainty."""

import dataclasses

import numpy as np
import pytest
import yaml
from scipy import signal

from mmam_common.rig.params import load_rig_parameters
from mmam_common.rig.units import from_si
from mmam_ident.greybox import refine_on_rig_model, simulate_rig_model
from mmam_ident.models import IdentificationError, PolynomialModel, fit_oe
from mmam_ident.physical import (
    actuator_parameters,
    actuator_transfer_function,
    base_parameters,
    discrete_to_continuous,
    write_rig_yaml,
)

N_ESTIMATION = 1000


def _model_from_tf(num, den, sample_time_s=0.002):
    return PolynomialModel("oe", np.ones(1), np.asarray(num[1:], float), np.ones(1), np.asarray(den, float),
                           1, sample_time_s, np.zeros((4, 4)), 0.0)


def test_d2c_inverts_the_zero_order_hold(rig):
    num_c, den_c = actuator_transfer_function(rig)
    nd, dd, _ = signal.cont2discrete((num_c, den_c), 0.002, "zoh")
    c = discrete_to_continuous(_model_from_tf(np.ravel(nd), dd))
    assert c.beta1 == pytest.approx(0.0, abs=1e-9 * num_c[0])
    assert c.beta0 == pytest.approx(num_c[0], rel=1e-9)
    assert c.alpha1 == pytest.approx(den_c[1], rel=1e-9)
    assert c.alpha0 == pytest.approx(den_c[2], rel=1e-9)
    assert c.natural_frequency == pytest.approx(np.sqrt(rig.K1 / rig.m_c), rel=1e-9)


def test_negative_real_pole_has_no_continuous_equivalent():
    model = _model_from_tf([0.0, 1.0, 0.5], [1.0, 0.3, -0.4])  # poles 0.5 and -0.8
    with pytest.raises(IdentificationError, match="negative real axis"):
        discrete_to_continuous(model)


def test_wrong_shape_is_refused():
    model = dataclasses.replace(_model_from_tf([0.0, 1.0, 0.5], [1.0, -0.5, 0.1]), f=np.array([1.0, -0.5]))
    with pytest.raises(IdentificationError, match="second-order"):
        discrete_to_continuous(model)


@pytest.mark.parametrize("seed", [0, 1])
def test_actuator_round_trip_recovers_table1(rig, actuator_experiment, seed):
    """Eq. 20 with Table 1 values -> PRBS -> OE -> Kt1, Ke1, K1, B1 of Table 1."""
    u, y0, _, _ = actuator_experiment
    y = y0 + np.random.default_rng(seed).normal(0.0, 0.01 * y0.std(), u.size)
    estimate = actuator_parameters(fit_oe(u[:N_ESTIMATION], y[:N_ESTIMATION]), rig)
    for name in ("Kt1", "K1", "B1"):
        truth = getattr(rig, name)
        assert estimate.values[name] == pytest.approx(truth, rel=0.01), name
        assert abs(estimate.values[name] - truth) < 4.0 * estimate.std[name], name
        assert estimate.std[name] < 0.01 * truth
    assert estimate.values["Ke1"] == estimate.values["Kt1"]
    # Table 1's Ke1 [V/(in/s)] is Kt1 [lbf/A] in SI, the split this module relies on.
    paper = estimate.paper_units()
    assert paper["Ke1"]["unit"] == "V/(in/s)"
    assert paper["Ke1"]["value"] == pytest.approx(0.061441, rel=0.01)
    assert paper["Kt1"]["value"] == pytest.approx(0.54376, rel=0.01)
    assert paper["K1"]["value"] == pytest.approx(0.68771, rel=0.01)
    assert paper["B1"]["value"] == pytest.approx(1.8082e-2, rel=0.01)


def test_base_round_trip_recovers_j_and_b2(rig, base_experiment):
    u, y0, _, _ = base_experiment
    y = y0 + np.random.default_rng(7).normal(0.0, 0.005 * y0.std(), u.size)
    estimate = base_parameters(fit_oe(u[:N_ESTIMATION], y[:N_ESTIMATION]), rig)
    assert estimate.values["J"] == pytest.approx(rig.J, rel=0.02)
    assert estimate.values["B2"] == pytest.approx(rig.B2, rel=0.05)
    for name in ("J", "B2"):
        assert abs(estimate.values[name] - getattr(rig, name)) < 4.0 * estimate.std[name]
    assert from_si(estimate.values["J"], "ozf*in*s^2") == pytest.approx(9.5206e-4, rel=0.02)


def test_unphysical_model_is_refused(rig):
    num_c, den_c = actuator_transfer_function(rig)
    nd, dd, _ = signal.cont2discrete(([-num_c[0]], den_c), 0.002, "zoh")
    with pytest.raises(IdentificationError, match="positive gain"):
        actuator_parameters(_model_from_tf(np.ravel(nd), dd), rig)


def test_written_rig_file_loads_and_keeps_the_rest(rig, actuator_experiment, tmp_path, repo_root=None):
    from mmam_common.rig.params import default_rig_file

    u, y0, _, _ = actuator_experiment
    estimate = actuator_parameters(fit_oe(u[:N_ESTIMATION], y0[:N_ESTIMATION] + 1e-9), rig)
    out = tmp_path / "sub" / "rig_identified.yaml"
    loaded = write_rig_yaml(default_rig_file(), out, estimate, "OE model, test")
    assert loaded == load_rig_parameters(out)
    assert loaded.Kt1 == pytest.approx(estimate.values["Kt1"], rel=1e-5)
    assert loaded.K1 == pytest.approx(estimate.values["K1"], rel=1e-5)
    for name in ("R1", "m_c", "L", "J", "B2", "dead_zone", "E"):
        assert getattr(loaded, name) == getattr(rig, name), name
    document = yaml.safe_load(out.read_text())
    assert document["table1"]["Kt1"]["unit"] == "lbf/A"
    assert "identified by mmam_ident" in document["table1"]["Kt1"]["source"]
    assert "1-sigma" in document["table1"]["Kt1"]["source"]


def test_writing_from_a_bad_rig_file_fails(rig, actuator_experiment, tmp_path):
    from mmam_common.rig.validation import ParameterError

    u, y0, _, _ = actuator_experiment
    estimate = actuator_parameters(fit_oe(u[:N_ESTIMATION], y0[:N_ESTIMATION] + 1e-9), rig)
    bad = tmp_path / "bad.yaml"
    bad.write_text("table1: {}\n")
    with pytest.raises(ParameterError, match="missing entry"):
        write_rig_yaml(bad, tmp_path / "out.yaml", estimate, "x")


def test_plant_with_flexible_beam_biases_eq20_and_the_rig_model_fit_removes_it(rig, plant_stroke_run):
    """On the held-slide rig the beam bends: the 2nd-order match is off, the plant-model fit is not."""
    u, y = plant_stroke_run(rig, hold_base=True)
    np.testing.assert_allclose(simulate_rig_model(rig, "actuator", u, 0.002), y, atol=1e-3 * np.abs(y).max())
    y = y + np.random.default_rng(3).normal(0.0, 2e-6, y.size)
    eq20 = actuator_parameters(fit_oe(u[:N_ESTIMATION], y[:N_ESTIMATION]), rig)
    assert abs(eq20.values["Kt1"] / rig.Kt1 - 1) > 0.2  # the bias the refinement exists for
    refined = refine_on_rig_model(u[:N_ESTIMATION], y[:N_ESTIMATION], rig, "actuator", 0.002, eq20.values)
    for name in ("Kt1", "K1", "B1"):
        assert refined.values[name] == pytest.approx(getattr(rig, name), rel=0.005), name
        assert abs(refined.values[name] - getattr(rig, name)) < 5.0 * refined.std[name], name


@pytest.mark.slow
def test_the_one_sigma_of_the_bench_fit_covers_the_truth(rig):
    # Issue 11: 1-sigma from the residuals means something: over 50 seeded noise realizations
    # of the bench experiment (Eq. 20, +/-1 V PRBS, 2 % noise), the truth lies within 3 sigma
    # in at least 90 % of them, for Kt1, K1 and the total damping c.
    from mmam_ident.prbs import PrbsSignal
    from mmam_ident.workflow import identify_record
    from mmam_plant_sim.model import build_linear_model, discretize

    model = discretize(build_linear_model(rig, hold_housing=True), 0.002)
    b = model.B[:, 0]
    c_row = model.C[2]
    u = PrbsSignal(1.0, 4000).samples()
    x = np.zeros(model.A.shape[0])
    clean = np.empty(u.size)
    for k, value in enumerate(u):
        clean[k] = c_row @ x
        x = model.A @ x + b * value
    c_true = rig.Kt1 * rig.Ke1 / rig.R1 + rig.B1
    inside = {"Kt1": 0, "K1": 0, "c": 0}
    seeds = range(50)
    for seed in seeds:
        y = clean + np.random.default_rng(seed).normal(0.0, 0.02 * clean.std(), u.size)
        result = identify_record(u, y, 0.002, "actuator", ("oe",), rig=rig, refine=["fixed_mount"])
        estimate = result.structures["fixed_mount"].estimate
        for name, true in (("Kt1", rig.Kt1), ("K1", rig.K1), ("c", c_true)):
            inside[name] += abs(estimate.values[name] - true) <= 3 * estimate.std[name]
    assert all(n >= 45 for n in inside.values()), inside
