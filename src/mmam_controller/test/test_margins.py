"""Stability margins at each actuator (``mmam_controller.margins``).

Closed forms: a first-order loop ``x+ = a x + b u``, ``u = -k x`` has ``L(z) = k b / (z - a)``,
the closed loop ``a - g k b``, so ``g`` in ``((a - 1) / kb, (a + 1) / kb)``; its crossover
``|e^{jw} - a| = kb`` at ``cos w = (1 + a^2 - (kb)^2) / (2a)``. For the rig's designs: a phase
lag equal to the margin puts a closed-loop pole on the unit circle at the crossover (an
eigenvalue check, independent of the frequency search). Tolerances: the crossover is refined
to 1e-12 relative (brentq), the gain interval to 4e-12 in log g (40 halvings of log 100).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mmam_common.rig.params import load_rig_parameters
from mmam_controller.design import augment_with_integral, paper_weights
from mmam_controller.designs import build_controller
from mmam_controller.margins import MAX_FACTOR, design_margins, input_gain_margins, loop_margins

DT = 0.002


def test_a_first_order_loop_has_its_closed_form_margins():
    a, b, k = 0.9, 1.0, 0.5
    (m,) = loop_margins(np.array([[a]]), np.array([[b]]), np.array([[k]]), DT, ["u"])
    assert m.input_name == "u"
    assert m.gain_up_db == pytest.approx(20 * math.log10((a + 1) / (k * b)), rel=1e-9)
    assert m.gain_down_db == pytest.approx(20 * math.log10(MAX_FACTOR), rel=1e-12)  # (a - 1)/kb < 0: capped
    w = math.acos((1 + a * a - (k * b) ** 2) / (2 * a))
    assert m.crossover_hz == pytest.approx(w / (2 * math.pi * DT), rel=1e-9)
    lag = abs(math.remainder(math.pi - np.angle(np.exp(1j * w) - a), 2 * math.pi))
    assert m.phase_margin_deg == pytest.approx(math.degrees(lag), rel=1e-9)
    assert m.gain_margin_db == m.gain_up_db
    assert input_gain_margins(np.array([[a]]), np.array([[b]]), np.array([[k]])) == [m.gain_margin_db]


def test_no_crossover_gives_no_phase_margin_and_an_unstable_design_minus_inf():
    (small,) = loop_margins(np.array([[0.5]]), np.array([[1.0]]), np.array([[0.1]]), DT, ["u"])
    assert small.phase_margin_deg is None and small.crossover_hz is None  # |L| = 0.1 / |z - 0.5| < 1
    (unstable,) = loop_margins(np.array([[1.5]]), np.array([[1.0]]), np.array([[0.1]]), DT, ["u"])
    assert unstable.gain_up_db == unstable.gain_down_db == -math.inf and unstable.phase_margin_deg is None


@pytest.mark.parametrize("mode", ["base", "base_integral", "mmam"])
def test_a_lag_of_the_phase_margin_puts_a_pole_on_the_unit_circle_at_the_crossover(mode):
    gain = build_controller(load_rig_parameters(), mode, paper_weights(mode)).gain
    model = augment_with_integral(gain.plant, "y") if gain.integral else gain.plant
    margins = design_margins(gain)
    assert [m.input_name for m in margins] == list(model.input_names)
    k = gain.lqr.K
    for i, m in enumerate(margins):
        others = model.A - np.delete(model.B, i, axis=1) @ np.delete(k, i, axis=0)
        bi, ki = model.B[:, [i]], k[[i]]
        # The gain interval's edges: stable just inside, unstable just outside (unless capped).
        for edge_db, sign in ((m.gain_up_db, 1.0), (-m.gain_down_db, -1.0)):
            if abs(edge_db) < 20 * math.log10(MAX_FACTOR):
                g = 10 ** (edge_db / 20)
                assert max(abs(np.linalg.eigvals(others - g * 10 ** (-sign * 1e-9) * bi @ ki))) < 1.0
                assert max(abs(np.linalg.eigvals(others - g * 10 ** (sign * 1e-6) * bi @ ki))) > 1.0
        if m.phase_margin_deg is None:
            continue
        z_c = np.exp(2j * math.pi * m.crossover_hz * DT)
        loop = (ki @ np.linalg.solve(z_c * np.eye(others.shape[0]) - others, bi))[0, 0]
        assert abs(loop) == pytest.approx(1.0, rel=1e-9)
        phi = math.radians(m.phase_margin_deg)
        distance = min(np.min(np.abs(np.linalg.eigvals(others - np.exp(-1j * s * phi) * bi @ ki) - z_c))
                       for s in (1.0, -1.0))
        assert distance < 1e-7


def test_pareto_design_checks_use_the_same_gain_margins():
    from mmam_experiments.studies import pareto

    rig = load_rig_parameters()
    weights = paper_weights("mmam")
    _rho, margins, _why = pareto.design_checks(rig, weights)
    table = design_margins(build_controller(rig, "mmam", weights).gain)
    assert margins == [m.gain_margin_db for m in table]
    assert pareto.input_gain_margins is input_gain_margins
