"""Command-line tools modal_analysis and frequency_response (in-process and via ros2run)."""

import json
import math
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from mmam_common.rig.params import load_rig_parameters
from mmam_plant_sim import dwell_response, modal_analysis
from mmam_plant_sim import frequency_response as fr_tool
from mmam_plant_sim.model import build_linear_model, discretize, frequency_response
from mmam_plant_sim.simulator import NonlinearOptions, PlantSimulator

RIG = load_rig_parameters()
ROOT = Path(__file__).resolve().parents[3]


def run_main(main, argv, capsys):
    """(exit code, stdout, stderr) of a tool's main(), argparse's SystemExit included."""
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_modal_analysis_json(capsys):
    code, out, err = run_main(modal_analysis.main, ["--json", "--modes", "4"], capsys)
    assert code == 0 and err == ""
    report = json.loads(out)
    assert len(report["modes"]) == 4
    first = report["modes"][0]
    assert first["freq_hz"] == pytest.approx(first["beta_L"] ** 2 / RIG.L**2 * math.sqrt(RIG.EI / RIG.m) / (2 * math.pi))
    assert report["actuator"]["freq_hz"] == pytest.approx(math.sqrt(RIG.K1 / RIG.m_c) / (2 * math.pi))
    assert 0 < report["actuator"]["damping_ratio"] < 1
    assert all(m["phi_L"] > 0 for m in report["modes"])


@pytest.mark.parametrize("argv, match", [
    (["--modes", "0"], "argument --modes: must be in [1, 20], got 0"),
    (["--modes", "x"], "argument --modes: expected an integer in [1, 20]"),
    (["--params", "/nonexistent/rig.yaml"], "cannot read"),
    (["--bogus"], "unrecognized arguments"),
])
def test_modal_analysis_bad_arguments(argv, match, capsys):
    code, out, err = run_main(modal_analysis.main, argv, capsys)
    assert code == 2 and out == "" and err.startswith("error: ") and match in err and err.count("\n") == 1


def test_bad_parameter_file_is_one_line_error(tmp_path, capsys):
    text = (ROOT / "config" / "rig.yaml").read_text().replace("value: 4.0,", "value: -4.0,", 1)
    bad = tmp_path / "rig.yaml"
    bad.write_text(text)
    code, out, err = run_main(modal_analysis.main, ["--json", "--params", str(bad)], capsys)
    assert code == 2 and out == "" and err.startswith("error: R1") and err.count("\n") == 1


def test_frequency_response_base_json_and_plot(tmp_path, capsys):
    plot = tmp_path / "fig6.png"
    dwell = [0.5, 2.0, 5.0]
    code, out, err = run_main(fr_tool.main, ["--input", "base", "--output", "base_pos", "--json", "--linear",
                                             "--plot", str(plot), "--dwell-hz", *map(str, dwell)], capsys)
    assert code == 0, err
    result = json.loads(out)
    assert plot.stat().st_size > 1000
    assert set(result) >= {"peaks_hz", "analytic", "reaction_ignored", "measured"}
    # measured points: the continuous response (the dwell divides out the ZOH factor)
    model = build_linear_model(RIG, 3)
    expected = frequency_response(model, "V_b", "X", dwell)
    np.testing.assert_allclose(result["measured"]["magnitude"], np.abs(expected), rtol=1e-3)
    # the first beam mode shows in the coupled curve, not in the "reaction ignored" one
    assert any(abs(p - 1.53) < 0.1 for p in result["peaks_hz"])
    assert result["reaction_ignored"]["peaks_hz"] == []
    # The Bode plot: magnitude over phase (6.5 in high at 110 dpi), the phase unwrapped.
    import matplotlib.image

    assert matplotlib.image.imread(plot).shape[0] == round(6.5 * 110)
    analytic = dwell_response.bode_phase(result["analytic"])
    # The sine-dwell marks sit on the analytic line's branch (linear plant: the same phase).
    on_branch = np.interp(np.log(dwell), np.log(result["analytic"]["freq_hz"]), analytic)
    np.testing.assert_allclose(dwell_response.bode_phase(result["measured"], result["analytic"]), on_branch, atol=0.5)


def test_the_bode_phase_is_unwrapped_through_minus_180_degrees():
    # y_ddot / V_b (coupled model): each beam mode turns the phase; np.angle wraps it at -180.
    result = dwell_response.compute(RIG, "base", "tip_accel", dwell_hz=[1.0, 3.0], options=NonlinearOptions.linear())
    freqs = result["analytic"]["freq_hz"]
    wrapped = np.degrees(np.angle(frequency_response(build_linear_model(RIG, 3), "V_b", "y_ddot", freqs)))
    assert np.max(np.abs(np.diff(wrapped))) > 300.0  # the wrap the plot must not show
    phase = dwell_response.bode_phase(result["analytic"])
    assert np.max(np.abs(np.diff(phase))) < 90.0  # continuous on the 400-point grid
    assert phase[-1] < -360.0
    np.testing.assert_allclose(np.mod(phase - wrapped + 180.0, 360.0) - 180.0, 0.0, atol=1e-9)  # whole turns only


def test_frequency_response_coil_peaks_are_three_modes_and_the_actuator(capsys):
    code, out, err = run_main(fr_tool.main, ["--input", "coil", "--output", "tip_accel", "--json", "--linear",
                                             "--dwell-hz", "3"], capsys)
    assert code == 0, err
    peaks = json.loads(out)["peaks_hz"]
    assert len(peaks) == 4  # Fig. 4: three beam modes and the actuator resonance
    # Each refined peak is a maximum of the exact |H| to 0.01 % (issue 11): 0.01 % either side is lower.
    model = build_linear_model(RIG, 3, hold_base=True)
    for peak in peaks:
        at, below, above = np.abs(frequency_response(model, "V_m", "y_ddot",
                                                     [peak, peak * (1 - 1e-4), peak * (1 + 1e-4)]))
        assert at > below and at > above, peak


def test_grid_peaks_without_the_exact_response_are_the_log_log_parabola():
    # |H| = exp(-(ln f - ln 3)^2) is a parabola in log-log: the grid estimate is exact.
    freqs = np.geomspace(1.0, 10.0, 41)
    magnitude = np.exp(-(np.log(freqs) - np.log(3.0)) ** 2)
    assert dwell_response.find_peaks(freqs, magnitude) == [pytest.approx(3.0, rel=1e-12)]


def test_sine_dwell_equals_the_exact_discrete_response():
    # Input u_k = sin(w (t_k + T/2)); y_ddot read as (v_{k+1} - v_k) / T at t_k + T/2;
    # X at t_{k+1}; the dwell divides by sinc^2 (y_ddot) or sinc (X) of w T / 2.
    period = 2e-3
    sim = PlantSimulator(RIG, 3, NonlinearOptions.linear(), hold_base=True)
    d = discretize(sim.linear_model, period)
    i_v = sim.linear_model.output_names.index("y_dot")
    for f in (1.0, 6.5, 40.0):
        w = 2 * np.pi * f
        z = np.exp(1j * w * period)
        sinc = np.sin(w * period / 2) / (w * period / 2)
        x_hat = np.linalg.solve(z * np.eye(d.A.shape[0]) - d.A, d.B[:, 0] * np.exp(0.5j * w * period))
        expected = d.C[i_v] @ x_hat * (z - 1) / period * np.exp(-0.5j * w * period) / sinc**2
        assert dwell_response.sine_dwell(sim, "V_m", "y_ddot", f, 1.0) == pytest.approx(expected, rel=1e-7)
    base = PlantSimulator(RIG, 2, NonlinearOptions.linear())
    d = discretize(base.linear_model, period)
    i_x = base.linear_model.output_names.index("X")
    j_b = base.linear_model.input_names.index("V_b")
    w = 2 * np.pi * 3.0
    z = np.exp(1j * w * period)
    sinc = np.sin(w * period / 2) / (w * period / 2)
    x_hat = np.linalg.solve(z * np.eye(d.A.shape[0]) - d.A, d.B[:, j_b] * np.exp(0.5j * w * period))
    assert dwell_response.sine_dwell(base, "V_b", "X", 3.0, 1.0) == pytest.approx(d.C[i_x] @ x_hat / sinc, rel=1e-7)


def test_sine_dwell_matches_the_continuous_response_below_the_resonances():
    # Below the first resonance Eq. 9 rises as s^4: the coil's direct force D u and the
    # state part C x nearly cancel, so a half-period skew between them (the acceleration
    # read at the period end) put the 0.5 Hz point 3x above the curve.
    sim = PlantSimulator(RIG, 3, NonlinearOptions.linear(), hold_base=True)
    freqs = [0.5, 1.0, 3.0, 8.0]
    measured = np.array([dwell_response.sine_dwell(sim, "V_m", "y_ddot", f, 1.0) for f in freqs])
    expected = frequency_response(sim.linear_model, "V_m", "y_ddot", freqs)
    np.testing.assert_allclose(np.abs(measured / expected - 1), 0.0, atol=5e-3)


def test_nonlinear_base_dwell_shows_the_dead_response_at_high_frequency():
    # Section 3.2: no slide response above 20 Hz at 10 V (backlash and friction eat the
    # motor's small swing), while the linear model still responds there.
    def dwell(options, freq_hz):
        return abs(dwell_response.sine_dwell(PlantSimulator(RIG, 2, options), "V_b", "X", freq_hz, 10.0))

    for freq_hz in (20.0, 30.0):
        assert dwell(NonlinearOptions(), freq_hz) < 0.01 * dwell(NonlinearOptions.linear(), freq_hz)
    assert dwell(NonlinearOptions(), 1.0) > 0.5 * dwell(NonlinearOptions.linear(), 1.0)


@pytest.mark.parametrize("argv, match", [
    (["--input", "coil", "--output", "base_pos"], "base_pos needs --input base"),
    (["--input", "base", "--output", "base_pos", "--dwell-hz", "300"], "argument --dwell-hz: must be in (0, 250) Hz, got 300"),
    (["--input", "base", "--output", "base_pos", "--plot", "x.pdf"], "must end in .png"),
    (["--input", "base", "--output", "base_pos", "--plot", "/nonexistent/dir/x.png", "--dwell-hz", "1"],
     "cannot write"),
])
def test_frequency_response_bad_arguments(argv, match, capsys):
    code, out, err = run_main(fr_tool.main, argv + ["--linear"], capsys)
    assert code == 2 and out == "" and err.startswith("error: ") and match in err and err.count("\n") == 1


@pytest.mark.graph
def test_console_script_through_ros2run():
    env = dict(os.environ)
    proc = subprocess.run(["bash", str(ROOT / "scripts" / "ros2run"), "mmam_plant_sim", "modal_analysis", "--json"],
                          capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    assert len(report["modes"]) == 3 and "actuator" in report
    proc = subprocess.run(["bash", str(ROOT / "scripts" / "ros2run"), "mmam_plant_sim", "frequency_response",
                           "--input", "nope", "--output", "X"], capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 2 and proc.stderr.startswith("error: ") and "Traceback" not in proc.stderr
