"""Rest-to-rest moves: the plan, the metrics in closed form, the setpoint streams, the JSON layout,
and every design's move on the linear plant against the certified bound."""

import json
import math

import numpy as np
import pytest

from mmam_common.rig.params import load_rig_parameters
from mmam_common.rig.units import INCH_M
from mmam_controller.designs import DESIGN_NAMES, MOVE_WEIGHTS, default_weights
from mmam_experiments.errors import ExperimentError
from mmam_experiments.studies import moves
from mmam_experiments.studies.bound import bound_problem
from mmam_experiments.studies.input_shaping import design_shaper
from mmam_experiments.studies.move_bound import solve_move_bound
from mmam_experiments.studies.move_plan import plan_move
from mmam_plant_sim.model import rigid_slide

RIG = load_rig_parameters()


def _rigid(plan, accel_per_volt, time_constant_s, substeps=50):
    """The rigid slide driven by the plan's voltage (fine Euler steps): position and velocity per sample."""
    h = plan.period_s / substeps
    p = v = 0.0
    out_p, out_v = [0.0], [0.0]
    for k in range(plan.voltage_v.size - 1):
        for j in range(substeps):
            frac = j / substeps
            volts = plan.voltage_v[k] * (1 - frac) + plan.voltage_v[k + 1] * frac
            a = accel_per_volt * volts - v / time_constant_s
            p, v = p + v * h + 0.5 * a * h * h, v + a * h
        out_p.append(p)
        out_v.append(v)
    return np.array(out_p), np.array(out_v)


@pytest.mark.parametrize("distance_in", [0.05, 0.5, 2.0, -4.0])
def test_the_plan_moves_the_rigid_slide_rest_to_rest_within_its_voltage(distance_in):
    g, tau = rigid_slide(RIG)
    distance = distance_in * INCH_M
    plan = plan_move(distance, accel_per_volt=g, time_constant_s=tau, voltage_limit_v=10.0)
    assert plan.position_m[0] == 0.0 and plan.rate_mps[0] == 0.0
    assert plan.position_m[-1] == pytest.approx(distance, rel=1e-12) and plan.rate_mps[-1] == 0.0
    assert np.max(np.abs(plan.voltage_v)) <= 0.8 * 10.0 * (1 + 1e-9)
    # The reference is what the rigid slide does under the planned voltage (to 0.1 % of the move).
    p, v = _rigid(plan, g, tau)
    assert np.max(np.abs(p - plan.position_m)) < 1e-3 * abs(distance)
    assert np.max(np.abs(v - plan.rate_mps)) < 2e-3 * np.max(np.abs(plan.rate_mps))
    # No faster than the slide at the full plan voltage could go without stopping: D / v_max.
    assert plan.duration_s > abs(distance) / (g * tau * 8.0)


def test_a_short_move_runs_the_smallest_profile_at_a_lower_voltage_and_bad_plans_are_refused():
    g, tau = rigid_slide(RIG)
    plan = plan_move(0.05 * INCH_M, accel_per_volt=g, time_constant_s=tau, voltage_limit_v=10.0)
    assert plan.peak_voltage_v < 8.0 and plan.duration_s > 4 * 0.1  # the four corners and an up-hold
    # Two short moves run the same smallest profile, scaled (the model is linear).
    twice = plan_move(0.1 * INCH_M, accel_per_volt=g, time_constant_s=tau, voltage_limit_v=10.0)
    assert twice.duration_s == plan.duration_s and twice.peak_voltage_v == pytest.approx(2 * plan.peak_voltage_v)
    np.testing.assert_allclose(twice.position_m, 2 * plan.position_m, rtol=1e-9, atol=1e-15)
    with pytest.raises(ExperimentError, match="distance_m"):
        plan_move(0.0, accel_per_volt=g, time_constant_s=tau, voltage_limit_v=10.0)
    with pytest.raises(ExperimentError, match="voltage_fraction"):
        plan_move(0.01, accel_per_volt=g, time_constant_s=tau, voltage_limit_v=10.0, voltage_fraction=1.5)


def test_move_metrics_in_closed_form():
    t = np.arange(0, 11.5, 0.002)
    start, distance = 0.5, 0.05
    tol = 0.02 * distance  # 1 mm > the 0.5 mm floor
    # A first-order approach y = D (1 - exp(-(t - t0) / 0.2)): inside the band from ln(1/0.02) 0.2 s on.
    y = np.where(t < start, 0.0, distance * (1 - np.exp(-(t - start) / 0.2)))
    m = moves.move_metrics(t, y, start, distance)
    assert m["arrived"] and m["tolerance_m"] == tol
    # The entry is interpolated between samples: within the chord's error of the exponential
    # (h^2 / 8 of its curvature over the band: 3e-6 s here), not within a period.
    assert m["move_time_s"] == pytest.approx(0.2 * math.log(1 / 0.02), abs=1e-5)
    # ... and it moves continuously with the run: a 1e-9 shift of the trace moves it by about 1e-9 s.
    shifted = moves.move_metrics(t, np.where(t < start, 0.0, distance * (1 - np.exp(-(t - start - 1e-9) / 0.2))),
                                 start, distance)
    assert 0.0 < shifted["move_time_s"] - m["move_time_s"] < 1e-8
    assert m["residual_m"] == pytest.approx(tol, rel=2e-2)  # from the band's edge to D over 2 s (one step: 1 %)
    # Leaving the band at 9 s: arrives again at 9.1 s.
    late = y + np.where((t > start + 9.0) & (t < start + 9.1), 2 * tol, 0.0)
    assert moves.move_metrics(t, late, start, distance)["move_time_s"] == pytest.approx(9.1, abs=0.0021)  # a jump
    # Outside at the end: 10 s, not arrived, the residual over the run's last 2 s.
    never = 0.5 * y
    m = moves.move_metrics(t, never, start, distance)
    assert m["move_time_s"] == moves.RUN_S and not m["arrived"]
    assert m["residual_m"] == pytest.approx(0.0, abs=1e-9)
    with pytest.raises(ExperimentError, match="cover"):
        moves.move_metrics(t[t < 5.0], y[t < 5.0], start, distance)
    with pytest.raises(ExperimentError, match="distance"):
        moves.move_metrics(t, y, start, 0.0)


def test_setpoint_streams_end_at_rest_at_the_distance_and_shapers_delay_them():
    distance = 2 * INCH_M
    plan_stream = moves.setpoints_for(RIG, moves.DESIGNS["lqr_move"], distance, 0.5)
    step_stream = moves.setpoints_for(RIG, moves.DESIGNS["lqr_zvd_step"], distance, 0.5)
    shaped_plan = moves.setpoints_for(RIG, moves.DESIGNS["lqr_move_zvd"], distance, 0.5)
    for stream in (plan_stream, step_stream, shaped_plan):
        assert stream[0][0] == 500_000_000 and all(b[0] - a[0] == 2_000_000 for a, b in zip(stream, stream[1:]))
        assert stream[-1][1].position_m == pytest.approx(distance, rel=1e-12) and stream[-1][1].rate_mps == 0.0
    # The ZVD step: 1/4, 1/2, 1/4 (nearly: the mode's damping) at 0, Td/2, Td of the design model's first mode.
    f, z = moves.shaper_mode(RIG, moves.DESIGNS["lqr_zvd_step"])
    shaper = design_shaper("zvd", f, z)
    assert step_stream[0][1].position_m == pytest.approx(shaper.amplitudes[0] * distance, rel=1e-12)
    move_shaper = design_shaper("zvd", *moves.shaper_mode(RIG, moves.DESIGNS["lqr_move_zvd"]))
    assert len(shaped_plan) - len(plan_stream) == pytest.approx(move_shaper.duration_s / 0.002, abs=3)
    # The shaped rate is the rate of the shaped position (both convolved with the same impulses).
    pos = np.array([r.position_m for _s, r in shaped_plan])
    rate = np.array([r.rate_mps for _s, r in shaped_plan])
    assert np.max(np.abs(np.gradient(pos, 0.002) - rate)) < 0.02 * np.max(rate)
    # The robustness rows: every shaped design at -10 % and +10 %.
    labels = [d.label for d in moves.robustness_designs()]
    assert labels[:2] == ["lqr_zv (-10 %)", "lqr_zv (+10 %)"] and len(labels) == 10


def test_lqr_move_is_a_registered_controller_design():
    assert "lqr_move" in DESIGN_NAMES and default_weights("lqr_move") == MOVE_WEIGHTS
    assert moves.DESIGNS["lqr_move"].mode == "lqr_move"


MOVING_DESIGNS = ("lqr_move", "lqr_move_zvd", "stroke_aware")
"""The designs made for moving (the plan and weights that track it): they arrive within a second of
the plan's end (measured: within 0.2 s at 0.5 in; docs/beyond_paper.md)."""


@pytest.fixture(scope="module")
def half_inch_bound():
    # The 1.2 s horizon's bound is a lower bound of any longer run's (a 10 s run must stay inside longer).
    return solve_move_bound(bound_problem(RIG), 0.5 * INCH_M, horizon_s=1.2)


@pytest.mark.parametrize("label", list(moves.DESIGNS))
def test_every_design_moves_half_an_inch_on_the_linear_plant_no_faster_than_the_bound(label, half_inch_bound):
    design = moves.DESIGNS[label]
    _label, _dist, index, m = moves.run_move_task((design, "0.5", None, "", False))
    assert index == -1
    assert m["arrived"], f"{label}: not inside +/-0.5 mm at 10 s"
    assert m["peak_vm_v"] <= 10.0 and m["peak_vb_v"] <= 10.0
    if m["peak_stroke_m"] <= RIG.stroke_limit:  # then the run is a feasible point of the bound's problem
        assert m["move_time_s"] >= half_inch_bound.move_time_s - 0.002
    if label in MOVING_DESIGNS:
        plan = moves.design_plan(RIG, 0.5 * INCH_M)
        assert m["move_time_s"] <= plan.duration_s + 1.0, f"{label}: {m['move_time_s']:.3f} s"


def _fake_runs():
    def metrics(t, r, stops=0):
        return {"move_time_s": t, "arrived": t < 10, "residual_m": r, "peak_stroke_m": 0.001, "peak_vm_v": 1.0,
                "peak_vb_v": 10.0, "end_stop_steps": stops, "tolerance_m": 0.001}
    ensemble = {"lqr_zvd": {"2": [metrics(9.0, 0.002), metrics(10.0, 0.003)]},
                "lqr_move": {"2": [metrics(1.2, 0.001), metrics(1.4, 0.001)]},
                "stroke_aware": {"2": [metrics(1.0, 0.001), metrics(1.1, 0.004, stops=3)]}}
    linear = {"lqr_zvd": {"2": metrics(9.5, 0.001)}, "lqr_move": {"2": metrics(0.9, 0.001)},
              "stroke_aware": {"2": metrics(0.8, 0.001)}}
    seeds = {"stroke_aware": [metrics(0.8, 0.001), metrics(0.95, 0.001)]}
    return moves.MoveRuns(2, ensemble, linear, {}, seeds)


def test_the_json_document_has_the_issues_layout_and_the_goals_are_measured():
    summary = moves.summarize(_fake_runs(), {"2": 0.7})
    json.dumps(summary)
    assert summary["bound_move_time_s"] == {"2": 0.7}
    band = summary["designs"]["lqr_move"]["2"]["move_time_s"]
    assert band == {"median": pytest.approx(1.3), "p10": pytest.approx(1.22), "p90": pytest.approx(1.38)}
    assert set(summary["designs"]["lqr_move"]["2"]) >= {"residual_m", "peak_stroke_m", "peak_vm_v", "peak_vb_v",
                                                        "end_stop_steps", "arrived"}
    assert summary["linear"]["stroke_aware"]["2"] == {"move_time_s": 0.8, "residual_m": 0.001, "arrived": True}
    goals = summary["goals"]
    assert goals["linear_2in"]["best"] == "stroke_aware" and goals["linear_2in"]["ratio"] == pytest.approx(0.8 / 0.7)
    assert goals["linear_2in"]["met"]
    seeds = goals["linear_2in"]["seeds"]  # the spread over the sensor seeds: one of two within 1.3 x
    assert seeds["n"] == 2 and seeds["met_cases"] == 1 and seeds["ratio_max"] == pytest.approx(0.95 / 0.7)
    vs = goals["ensemble_vs_lqr_zvd"]
    assert vs["lqr_move"]["2"]["speedup"] == pytest.approx(9.5 / 1.3) and vs["lqr_move"]["2"]["met"]
    assert not vs["stroke_aware"]["2"]["met"] and vs["stroke_aware"]["2"]["end_stop_cases"] == 1
    text = moves.goals_text(summary)
    assert "met" in text and "`lqr_move` (2 in)" in text


def test_the_move_front_keeps_the_undominated_candidates():
    c = [moves.MoveCandidate(n, MOVE_WEIGHTS, t, r) for n, t, r in
         (("a", 1.0, 3.0), ("b", 2.0, 1.0), ("c", 2.0, 2.0), ("d", 3.0, 0.5), ("e", 0.5, 9.0))]
    c.append(moves.MoveCandidate("f", MOVE_WEIGHTS, 0.1, 0.1, reason="a case did not arrive"))
    assert [x.label for x in moves.move_front(c)] == ["e", "a", "b", "d"]


def test_the_cli_refuses_a_distance_it_does_not_run(usage_error):
    from mmam_experiments.studies.move_experiment import main

    assert "invalid choice: '6'" in usage_error(main, ["--distance", "6"])


def test_the_zvd_shaped_plan_arrives_where_the_zvd_shaped_step_saturates_the_base_lqr_into_a_limit_cycle():
    # lqr_zvd_step's first impulse asks 0.27 of 2 in at once: the base LQR's position gain
    # (~15 kV/m) saturates the 10 V amplifier and the saturated loop pumps the first mode
    # (docs/beyond_paper.md, "Moving the end point"). The planned reference stays near 8 V.
    shaped_plan = moves.run_move_task((moves.DESIGNS["lqr_zvd"], "2", None, "", False))[3]
    shaped_step = moves.run_move_task((moves.DESIGNS["lqr_zvd_step"], "2", None, "", False))[3]
    assert shaped_plan["arrived"] and shaped_plan["move_time_s"] < 4.0
    assert not shaped_step["arrived"] and shaped_step["residual_m"] > 25 * INCH_M / 10  # > 2.5 in p-p


AGREEMENT_LQR = 1e-4
"""Relative agreement of the move metrics between the fast loop and the reference for the LQR
designs. The loops agree to 1e-12 per step (test_fast_loop), but over a 10 s move the reference
itself is that sensitive to a one-ulp change (the camera's gate, the slow integral), and the
metrics (interpolated entry, peak-to-peak) follow the series: measured (2026-12-18) 2e-6 on
lqr_zvd's residual (its tip 1.3e-7 m apart at 8.4 s), 1e-10 on its move time. 1e-4: 50 times that."""

AGREEMENT_STROKE_AWARE = 1e-2
"""The same for ``stroke_aware``, as measured (2026-12-18): its tip departs from the reference's
by up to 1.1e-5 m (2e-4 of the 2 in move) from the MPC's first engagement on, the move time by
1.5e-4 s and the residual by 0.3 %. That is its last-bit sensitivity (docs/benchmarks.md: the QP
puts the base command on the 10 V limit, where the anti-windup decides on the last bit; one ulp
of the strike moves the reference by 1.5e-5 m), the same at 5000 QP iterations as at 200."""


@pytest.mark.parametrize("label", ["lqr_zvd", "lqr_move", "stroke_aware", "lqr_move_optimal"])
def test_the_fast_loop_moves_as_the_reference_loop(label):
    design = moves.DESIGNS[label]
    fast = moves.run_move_task((design, "2", None, "", False))[3]
    ref = moves.run_move_task((design, "2", None, "", True))[3]
    tol = AGREEMENT_STROKE_AWARE if label == "stroke_aware" else AGREEMENT_LQR
    assert fast["arrived"] == ref["arrived"] and fast["end_stop_steps"] == ref["end_stop_steps"]
    for key in ("move_time_s", "residual_m", "peak_stroke_m", "peak_vm_v", "peak_vb_v"):
        assert fast[key] == pytest.approx(ref[key], rel=tol, abs=1e-12), key


def test_the_cli_passes_reference_loop_to_the_sweep(monkeypatch, tmp_path):
    from mmam_common.cli import STANDARD_OPTIONS
    from mmam_experiments.studies import move_experiment

    parser = move_experiment.build_parser()
    action = next(a for a in parser._actions if "--reference-loop" in a.option_strings)
    assert action.help == STANDARD_OPTIONS["reference_loop"].help
    seen = {}

    class Stop(Exception):
        pass

    def fake_run_moves(n, **kwargs):
        seen.update(kwargs)
        raise Stop

    monkeypatch.setattr(moves, "move_bounds", lambda distances, **_: {"mmam": {}, "clamped": {}})
    monkeypatch.setattr(moves, "run_moves", fake_run_moves)
    for flag, expected in (([], False), (["--reference-loop"], True)):
        with pytest.raises(Stop):
            move_experiment.main(["--n", "1", "--quiet", "--out", str(tmp_path), *flag])
        assert seen["reference_loop"] is expected
