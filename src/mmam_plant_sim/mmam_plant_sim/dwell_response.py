"""Frequency responses of Figs. 4, 6 and 7, analytic and "measured" (the library of
``frequency_response``, :mod:`mmam_plant_sim.frequency_response`).

* analytic: C (j w I - A)^-1 B + D of the linear model (``model.py``): for the coil input
  with the slide held, as Eq. 9 assumes; for the base input the full coupled model
  (Eqs. 11-12 corrected) and, dashed, the same with the beam's reaction on the slide
  ignored (Figs. 6-7's dashed curves);
* measured: a sine dwell through :class:`~mmam_plant_sim.simulator.PlantSimulator` (with its
  non-linearities unless asked otherwise) at a set of frequencies, the fundamental fitted by
  least squares and the ZOH / box-car sampling factors divided out (:func:`sine_dwell`),
  plotted as the paper's 'x' marks;
* :func:`plot`: the Bode plot, magnitude above, phase below (unwrapped along each curve,
  :func:`bode_phase`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from mmam_common.plotting import pyplot
from mmam_common.rig.params import RigParameters
from mmam_common.rig.validation import renamed_keywords
from mmam_plant_sim.errors import PlantError
from mmam_plant_sim.model import (
    LinearModel,
    build_linear_model,
    build_reaction_ignored_model,
    discretize,
    frequency_response,
)
from mmam_plant_sim.simulator import NonlinearOptions, PlantOutputs, PlantSimulator

__all__ = ["INPUTS", "OUTPUTS", "DEFAULT_DWELL_HZ", "DEFAULT_AMPLITUDE_V", "PEAK_RTOL", "find_peaks", "sine_dwell",
           "compute", "dataclass_dict", "bode_phase", "plot"]

INPUTS = {"coil": "V_m", "base": "V_b"}
OUTPUTS = {"tip_accel": ("y_ddot", "(m/s^2)/V"), "base_pos": ("X", "m/V")}
_ALL_NONLINEARITIES = NonlinearOptions()

DEFAULT_DWELL_HZ = (0.5, 1.0, 1.5, 2.0, 3.0, 5.0, 8.0, 12.0, 20.0, 30.0, 50.0, 80.0)
CONTROL_PERIOD_S = 2e-3
DEFAULT_AMPLITUDE_V = {"coil": 1.0, "base": 10.0}
"""Sine-dwell amplitudes [V]: the paper drove the base at the full 10 V (Section 3.2)."""


PEAK_RTOL = 1e-7
"""Relative tolerance of a refined resonance peak's frequency [-]: 0.01 %."""


def find_peaks(freqs_hz: np.ndarray, magnitude: np.ndarray,
               response: Callable[[float], float] | None = None) -> list[float]:
    """Frequencies of the strict local maxima of ``magnitude`` (resonance peaks) [Hz].

    Each grid maximum ``k`` is refined: with ``response`` (the exact ``|H(f)|``), by a bounded
    golden-section search on ``[f_(k-1), f_(k+1)]`` to :data:`PEAK_RTOL`; without it, by a
    parabola through the three log-log grid points (a grid estimate, good to a fraction of the
    grid step: 0.4 % on the tool's 400-point grid).
    """
    from scipy.optimize import minimize_scalar

    lf, lm = np.log(freqs_hz), np.log(magnitude)
    peaks = []
    for k in range(1, lm.size - 1):
        if lm[k] > lm[k - 1] and lm[k] > lm[k + 1]:
            if response is not None:
                lo, hi = float(freqs_hz[k - 1]), float(freqs_hz[k + 1])
                best = minimize_scalar(lambda f: -response(f), bounds=(lo, hi), method="bounded",
                                       options={"xatol": PEAK_RTOL * float(freqs_hz[k])})
                peaks.append(float(best.x))
                continue
            denom = lm[k - 1] - 2 * lm[k] + lm[k + 1]
            shift = 0.5 * (lm[k - 1] - lm[k + 1]) / denom if denom else 0.0
            step = 0.5 * (lf[k + 1] - lf[k - 1])
            peaks.append(float(np.exp(lf[k] + shift * step)))
    return peaks


def _magnitude(model: LinearModel, input_name: str, output_name: str) -> Callable[[float], float]:
    """``f -> |H(f)|`` of the model's exact (continuous) response [Hz] -> [output unit / input unit]."""
    return lambda f: float(abs(frequency_response(model, input_name, output_name, [f])[0]))


@renamed_keywords(amplitude="amplitude_v")
def sine_dwell(
    simulator: PlantSimulator,
    input_name: str,
    output_name: str,
    freq_hz: float,
    amplitude_v: float,
    period_s: float = CONTROL_PERIOD_S,
    settle_cycles: float = 1.0,
    measure_cycles: int = 2,
    min_measure_s: float = 0.5,
) -> complex:
    """Measured complex gain of one sine dwell through the simulator core.

    The simulator is first put on the linear model's periodic steady state (so the lightly
    damped beam modes need no long settling), then driven by the staircase
    ``u_k = amplitude_v sin(2 pi f (t_k + T/2))`` held over each period ``[t_k, t_k + T)``
    (ZOH, sampled mid-period so that its fundamental is in phase with ``sin(2 pi f t)``);
    after ``settle_cycles`` the fundamental of the output is fitted by least squares over
    whole cycles. ``y_ddot`` is read as the period mean ``(v_{k+1} - v_k) / T`` at
    ``t_k + T/2`` (a box-car accelerometer), the other outputs at the period ends.
    The known sampling factors are divided out, so the result estimates the continuous
    ``H(j w)``: the staircase's fundamental is ``sinc(w T / 2)`` times the sine, and the
    box-car mean multiplies by ``sinc(w T / 2)`` again. Reading the acceleration at the
    period end instead (input held from the period just ended) would delay its
    feed-through part ``D u`` by T/2 against the state part ``C x``; below the first
    resonance the two nearly cancel (Eq. 9 rises as s^4), and that half-period skew alone
    made the 0.5 Hz coil point three times the analytic value.

    Parameters
    ----------
    simulator : PlantSimulator
        Reset by this function.
    input_name : {"V_m", "V_b"}
    output_name : {"y_ddot", "X", "y", "s"}
    freq_hz : float
        Excitation frequency [Hz], > 0 and below the Nyquist frequency.
    amplitude_v : float
        Input amplitude [V].

    Returns
    -------
    complex
        Output fundamental / input amplitude (phase relative to the sine), sampling
        factors divided out.
    """
    if not (math.isfinite(freq_hz) and 0 < freq_hz < 0.5 / period_s):
        raise PlantError(f"freq_hz: must be in (0, {0.5 / period_s}) Hz, got {freq_hz!r}")
    if not (math.isfinite(amplitude_v) and amplitude_v > 0):
        raise PlantError(f"amplitude: must be finite and > 0, got {amplitude_v!r}")
    omega = 2 * math.pi * freq_hz
    j_in = simulator.linear_model.input_names.index(input_name)
    discrete = discretize(simulator.linear_model, period_s)
    half_period_phase = np.exp(0.5j * omega * period_s)
    steady = np.linalg.solve(np.exp(1j * omega * period_s) * np.eye(discrete.A.shape[0]) - discrete.A,
                             discrete.B[:, j_in] * amplitude_v * half_period_phase)
    simulator.reset()
    x0 = steady.imag.copy()
    names = simulator.linear_model.state_names
    if simulator.options.end_stops and "s" in names:
        # The linear steady state may run through the end stops: start at the stop instead.
        i_s = names.index("s")
        limit = simulator.rig.stroke_limit
        if abs(x0[i_s]) > limit:
            x0[i_s] = math.copysign(limit, x0[i_s])
            x0[i_s + 1] = 0.0
    simulator.set_state(x0)
    period_mean = output_name == "y_ddot"
    n_settle = int(round(settle_cycles / (freq_hz * period_s)))
    cycles = max(measure_cycles, math.ceil(min_measure_s * freq_hz))
    n_measure = max(8, int(round(cycles / (freq_hz * period_s))))
    times = np.empty(n_measure)
    values = np.empty(n_measure)
    u = np.zeros(3)
    velocity = simulator.outputs().tip_velocity
    for k in range(n_settle + n_measure):
        u[j_in] = amplitude_v * math.sin(omega * (k + 0.5) * period_s)
        out = simulator.step(period_s, u[0], u[1], u[2])
        if k >= n_settle:
            i = k - n_settle
            if period_mean:
                times[i] = (k + 0.5) * period_s
                values[i] = (out.tip_velocity - velocity) / period_s
            else:
                times[i] = (k + 1) * period_s
                values[i] = _pick(out, output_name)
        velocity = out.tip_velocity
    basis = np.column_stack((np.sin(omega * times), np.cos(omega * times), np.ones_like(times)))
    coef, *_ = np.linalg.lstsq(basis, values, rcond=None)
    sinc = math.sin(0.5 * omega * period_s) / (0.5 * omega * period_s)
    return complex(coef[0], coef[1]) / (amplitude_v * sinc ** (2 if period_mean else 1))


def _pick(out: PlantOutputs, output_name: str) -> float:
    return {"y_ddot": out.tip_acceleration, "X": out.base_position, "y": out.tip_position, "s": out.stroke}[output_name]


@renamed_keywords(amplitude="amplitude_v")
def compute(
    rig: RigParameters,
    input_key: str,
    output_key: str,
    n_modes: int = 3,
    dwell_hz: Sequence[float] = DEFAULT_DWELL_HZ,
    amplitude_v: float | None = None,
    options: NonlinearOptions = _ALL_NONLINEARITIES,
    n_points: int = 400,
) -> dict[str, Any]:
    """The analytic and measured responses as a JSON-ready dict (see module docstring)."""
    if input_key not in INPUTS:
        raise PlantError(f"input: {input_key!r} is not one of {', '.join(INPUTS)}")
    if output_key not in OUTPUTS:
        raise PlantError(f"output: {output_key!r} is not one of {', '.join(OUTPUTS)}")
    input_name = INPUTS[input_key]
    output_name, unit = OUTPUTS[output_key]
    hold_base = input_key == "coil"
    if hold_base and output_key == "base_pos":
        raise PlantError("output: base_pos needs --input base (the slide is held for --input coil, as in Eq. 9)")
    if amplitude_v is None:
        amplitude_v = DEFAULT_AMPLITUDE_V[input_key]
    model = build_linear_model(rig, n_modes, hold_base=hold_base)
    freqs = np.logspace(-1, math.log10(200.0), n_points)
    analytic = frequency_response(model, input_name, output_name, freqs)
    result: dict[str, Any] = {
        "input": input_key,
        "output": output_key,
        "unit": unit,
        "n_modes": n_modes,
        "slide_held": hold_base,
        "peaks_hz": find_peaks(freqs, np.abs(analytic), _magnitude(model, input_name, output_name)),
        "analytic": _curve(freqs, analytic),
    }
    if not hold_base:
        ignored = frequency_response(build_reaction_ignored_model(rig, n_modes), input_name, output_name, freqs)
        result["reaction_ignored"] = _curve(freqs, ignored)
        ignored_model = build_reaction_ignored_model(rig, n_modes)
        result["reaction_ignored"]["peaks_hz"] = find_peaks(freqs, np.abs(ignored),
                                                            _magnitude(ignored_model, input_name, output_name))
    simulator = PlantSimulator(rig, n_modes, options, hold_base=hold_base)
    measured = np.array([sine_dwell(simulator, input_name, output_name, f, amplitude_v) for f in dwell_hz])
    result["measured"] = _curve(np.asarray(dwell_hz, dtype=float), measured)
    result["measured"]["amplitude_v"] = amplitude_v
    result["measured"]["nonlinear"] = dataclass_dict(options)
    return result


def dataclass_dict(options: NonlinearOptions) -> dict[str, Any]:
    """NonlinearOptions as a plain dict."""
    import dataclasses

    return dataclasses.asdict(options)


def _curve(freqs: np.ndarray, response: np.ndarray) -> dict[str, Any]:
    return {
        "freq_hz": [float(f) for f in freqs],
        "magnitude": [float(abs(h)) for h in response],
        "phase_deg": [float(np.degrees(np.angle(h))) for h in response],
    }


def bode_phase(curve: dict[str, Any], reference: dict[str, Any] | None = None) -> np.ndarray:
    """The phase of a curve of :func:`_curve` for a Bode plot [deg], shape (n,).

    Without ``reference``: unwrapped along the curve (``np.unwrap``: no jump of more than
    180 deg between neighbouring grid points), so a response that falls through -180 deg keeps
    falling instead of jumping to +180. With ``reference`` (the analytic curve, on a fine grid):
    each point is moved by a whole number of turns to lie within 180 deg of the reference's
    unwrapped phase at its frequency (log-frequency interpolation), so the sparse sine-dwell
    marks sit on the branch of the analytic line.
    """
    phase = np.radians(np.asarray(curve["phase_deg"], dtype=float))
    if reference is None:
        return np.degrees(np.unwrap(phase))
    ref = np.radians(bode_phase(reference))
    at = np.interp(np.log(np.asarray(curve["freq_hz"], dtype=float)), np.log(np.asarray(reference["freq_hz"])), ref)
    turns = np.round((at - phase) / (2 * math.pi))
    return np.degrees(phase + 2 * math.pi * turns)


def plot(result: dict[str, Any], path: str) -> None:
    """Bode plot like Figs. 4, 6, 7 with the phase below: analytic line, dashed
    reaction-ignored, 'x' marks of the sine dwell."""
    plt = pyplot()

    fig, (ax, ax_phase) = plt.subplots(2, 1, figsize=(7, 6.5), sharex=True,
                                       gridspec_kw={"height_ratios": (3, 2)})
    a = result["analytic"]
    ax.loglog(a["freq_hz"], a["magnitude"], "-", color="k", label="analytic")
    ax_phase.semilogx(a["freq_hz"], bode_phase(a), "-", color="k")
    if "reaction_ignored" in result:
        r = result["reaction_ignored"]
        ax.loglog(r["freq_hz"], r["magnitude"], "--", color="k", label="beam reaction ignored")
        ax_phase.semilogx(r["freq_hz"], bode_phase(r, a), "--", color="k")
    m = result["measured"]
    # A dwell that left the slide stuck measures ~1e-20: no response, not a point to plot.
    floor = 1e-9 * max(a["magnitude"])
    phases = bode_phase(m, a)
    shown = [(f, g, p) for f, g, p in zip(m["freq_hz"], m["magnitude"], phases) if g > floor]
    if shown:
        freqs, gains, phases_shown = zip(*shown)
        ax.loglog(freqs, gains, "x", color="r", markersize=8, label="simulated sine dwell")
        ax_phase.semilogx(freqs, phases_shown, "x", color="r", markersize=8)
    ax.set_ylabel(f"|{result['output']} / {result['input']}| [{result['unit']}]")
    ax.set_title(f"{result['output']} for {result['input']} input")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    ax_phase.set_xlabel("frequency [Hz]")
    ax_phase.set_ylabel("phase [deg]")
    ax_phase.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
