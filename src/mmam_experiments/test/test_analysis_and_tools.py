"""Metrics (closed form), the core simulation, tuning, and the command-line tool."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from mmam_common.rig.params import load_rig_parameters
from mmam_common.rig.units import INCH_M
from mmam_controller.design import DesignError, paper_weights
from mmam_experiments.analysis import AnalysisError, compute_metrics, print_table_report
from mmam_experiments.runners.impulse_experiment import REPORT_KEYS, main
from mmam_experiments.simulation import simulate_impulse
from mmam_experiments.tuning import tune_weights, tuning_objective


@pytest.fixture(scope="module")
def rig():
    return load_rig_parameters()


def decaying_response(offset=0.0):
    t = np.arange(0, 3.0, 0.002)
    strike = 0.5
    after = t >= strike
    tau = 0.2
    y = np.where(after, 0.01 * np.exp(-(t - strike) / tau), 0.0) + 0.003  # pre-strike level 3 mm
    y = y + np.where(after, offset, 0.0)
    return t, y, strike, tau


def test_metrics_of_a_known_exponential():
    t, y, strike, tau = decaying_response()
    stroke = 0.001 * np.sin(t)
    vm = np.where(t > 1, -4.0, 1.0)
    vb = 2.0 * np.ones_like(t)
    m = compute_metrics(t, y, stroke, vm, vb, strike)
    assert m["peak_y_m"] == pytest.approx(0.01)  # relative to the pre-strike 3 mm
    # Continuous RMS of 0.01 e^{-s/tau} over 2.5 s: 0.01 sqrt(tau/(2T) (1 - e^{-2T/tau})).
    expected_rms = 0.01 * math.sqrt(tau / (2 * 2.5) * (1 - math.exp(-2 * 2.5 / tau)))
    assert m["rms_y_m"] == pytest.approx(expected_rms, rel=0.02)
    # Settling into 5 % of the peak: e^{-s/tau} = 0.05 -> s = tau ln 20.
    assert m["settling_s"] == pytest.approx(tau * math.log(20), abs=0.003)
    assert m["settled"]
    assert abs(m["steady_state_error_m"]) < 1e-6
    assert m["peak_stroke_m"] == pytest.approx(0.001 * np.max(np.abs(np.sin(t))))
    assert m["peak_vm_v"] == 4.0 and m["peak_vb_v"] == 2.0
    assert m["stroke_ok"]


def test_steady_state_error_and_unsettled_run():
    t, y, strike, _ = decaying_response(offset=0.002)
    m = compute_metrics(t, y, np.zeros_like(t), np.zeros_like(t), np.zeros_like(t), strike)
    assert m["steady_state_error_m"] == pytest.approx(0.002, rel=1e-3)
    assert not m["settled"]  # 2 mm offset stays outside the 5 % band of 12 mm
    big = compute_metrics(t, y, np.full_like(t, 0.2 * INCH_M), np.zeros_like(t), np.zeros_like(t), strike)
    assert not big["stroke_ok"]


@pytest.mark.parametrize(
    "change, match",
    [
        ({"y": [0.0, np.nan, 0.0]}, r"y: has non-finite samples"),
        ({"y": [0.0, 0.0]}, r"y: expected 3 samples like t"),
        ({"t": [0.0, 0.2, 0.1]}, r"t: needs at least 2 strictly increasing samples"),
        ({"strike": 5.0}, r"no samples after the strike at 5.0 s"),
    ],
)
def test_metrics_reject_bad_data(change, match):
    args = {"t": [0.0, 0.1, 0.2], "y": [0.0, 1.0, 0.0], "strike": 0.05}
    args.update(change)
    zeros = np.zeros(3)
    with pytest.raises(AnalysisError, match=match):
        compute_metrics(args["t"], args["y"], zeros, zeros, zeros, args["strike"])


def test_core_simulation_linear_plant_scales_with_the_impulse(rig):
    # Linear plant, no saturation reached: the response is proportional to the impulse.
    weights = paper_weights("mmam")
    small = simulate_impulse(rig, "mmam", weights, impulse_Ns=0.005, duration_s=1.5, plant="linear")
    double = simulate_impulse(rig, "mmam", weights, impulse_Ns=0.01, duration_s=1.5, plant="linear")
    assert small.metrics["peak_vb_demand_v"] < 10.0 and double.metrics["peak_vb_demand_v"] < 10.0
    np.testing.assert_allclose(double.series["y"], 2 * small.series["y"], rtol=1e-9, atol=1e-15)
    assert double.metrics["rms_y_m"] == pytest.approx(2 * small.metrics["rms_y_m"], rel=1e-9)
    assert small.metrics["peak_y_m"] > 0


def test_a_loop_that_gives_up_leaves_the_case_to_the_reference_loop(rig):
    # The compiled loop returns None on a branch it lacks, after it may have stepped the
    # controller: the reference loop then runs the case from a reset controller.
    from mmam_experiments.simulation import reference_loop

    calls = []

    def giving_up(rig_, controller, *rest):
        calls.append(rest)
        reference_loop(rig_, controller, *rest)  # steps the controller through a whole run
        return None

    weights = paper_weights("base_integral")
    ref = simulate_impulse(rig, "base_integral", weights, duration_s=1.0, plant="linear")
    fell_back = simulate_impulse(rig, "base_integral", weights, duration_s=1.0, plant="linear", loop=giving_up)
    assert calls == [("base_integral", "linear", 3, 501, 250, 0.05)]
    assert ref.metrics == fell_back.metrics
    for key, values in ref.series.items():
        np.testing.assert_array_equal(fell_back.series[key], values)


def test_tuning_objective_penalises_violations(rig):
    ok = {"rms_y_m": 0.001, "peak_stroke_m": 0.5 * rig.stroke_limit, "peak_vm_demand_v": 5.0, "peak_vb_demand_v": 9.0}
    value, feasible = tuning_objective(ok, rig.stroke_limit, 10.0)
    assert feasible and value == 0.001
    bad = dict(ok, peak_stroke_m=1.5 * rig.stroke_limit, peak_vb_demand_v=20.0)
    value, feasible = tuning_objective(bad, rig.stroke_limit, 10.0)
    assert not feasible and value == pytest.approx(0.001 * (1 + 10 * (0.5 + 1.0)))


def test_tuning_improves_on_the_start_within_the_constraints(rig):
    result = tune_weights(rig, "mmam", duration_s=1.5, max_evaluations=12)
    assert result.evaluations == 12
    assert result.feasible
    assert result.metrics["peak_stroke_m"] <= 0.9 * rig.stroke_limit
    assert max(result.metrics["peak_vm_demand_v"], result.metrics["peak_vb_demand_v"]) <= 10.0
    assert result.metrics["rms_y_m"] <= result.initial_metrics["rms_y_m"]
    with pytest.raises(DesignError, match=r"max_evaluations: must be an integer >= 1"):
        tune_weights(rig, "mmam", max_evaluations=0)


def test_cli_core_run_prints_one_json_object(capsys):
    code = main(["--mode", "base_integral", "--core", "--plant", "linear", "--duration", "1.0", "--json"])
    assert code == 0
    out = capsys.readouterr().out
    report = json.loads(out)
    assert list(report)[: len(REPORT_KEYS)] == list(REPORT_KEYS)
    assert report["mode"] == "base_integral" and report["source"] == "core"
    assert report["weights"] == paper_weights("base_integral").as_dict()


@pytest.mark.parametrize(
    "argv, match",
    [
        (["--core"], r"--mode: required"),
        (["--mode", "fast"], r"argument --mode: invalid choice"),
        (["--mode", "base", "--duration", "0.2"], r"--duration: must exceed --strike-time"),
        (["--mode", "base", "--impulse", "nan"], r"argument --impulse: must be finite, in \[-10, 10\] N\*s, got 'nan'"),
        (["--mode", "base", "--core", "--r2", "0"], r"argument --r2: must be in \[1e-12, 1e\+12\] 1/V\^2, got 0"),
        (["--mode", "base", "--core", "--q1", "0", "--q3", "0"], r"not detectable"),
        (["--from-bag", "/nonexistent/bag"], r"bag /nonexistent/bag: does not exist"),
    ],
)
def test_cli_bad_arguments_give_one_error_line(argv, match, capsys):
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    captured = capsys.readouterr()
    assert code == 2
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ")
    import re

    assert re.search(match, lines[0])


def test_series_aligns_by_stamp_and_keeps_estimates_and_valid_vision(tmp_path):
    from mmam_common.rig.stamps import set_stamp
    from mmam_experiments.analysis import plot_run, series_from_messages
    from mmam_msgs.msg import ActuatorCommand, EndPointEstimate, PlantState, VisionPosition

    def stamped(msg, k):
        set_stamp(msg.header.stamp, k * 2_000_000)
        return msg

    truth = [stamped(PlantState(tip_position=0.001 * k), k) for k in range(5)]
    commands = [stamped(ActuatorCommand(base_voltage=float(k)), k) for k in range(1, 6)]  # k=5: no truth
    estimates = [stamped(EndPointEstimate(position=0.002 * k, velocity=-k), k) for k in range(5)]
    vision = [stamped(VisionPosition(position=0.01, valid=True), 0),
              stamped(VisionPosition(position=float("nan"), valid=False), 3)]
    series = series_from_messages(truth, commands, vision=vision, estimates=estimates)
    np.testing.assert_allclose(series["t"], [0.002, 0.004, 0.006, 0.008])
    np.testing.assert_allclose(series["base_voltage"], [1, 2, 3, 4])
    np.testing.assert_allclose(series["y"], [0.001, 0.002, 0.003, 0.004])
    np.testing.assert_allclose(series["estimate_y"], [0.0, 0.002, 0.004, 0.006, 0.008])
    np.testing.assert_allclose(series["estimate_y_dot"], [0, -1, -2, -3, -4])
    np.testing.assert_allclose(series["vision_y"], [0.01])  # the dropout is not plotted
    [figure] = plot_run(series, tmp_path)
    assert (tmp_path / "impulse_response.png").stat().st_size > 0 and figure.endswith(".png")


def test_a_table_tools_output_is_the_text_and_figure_or_one_json_object(tmp_path, capsys):
    figure, markdown = tmp_path / "t.png", tmp_path / "t.md"
    assert print_table_report("| a |\n", figure, markdown=str(markdown)) == 0
    assert capsys.readouterr().out == f"| a |\nfigure: {figure}\n" and markdown.read_text() == "| a |\n"
    assert print_table_report("| a |\n", figure, document={"n": 2}, prog="t") == 0
    assert json.loads(capsys.readouterr().out) == {"n": 2, "figure": str(figure)}
    assert print_table_report("| a |\n", figure, document={"rms": math.nan}, prog="t") == 1
    out, err = capsys.readouterr()
    assert out == "" and err.startswith("error: t: ")

