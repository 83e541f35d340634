"""The claims of the paper with this project's numbers (the library of ``paper_claims``,
:mod:`mmam_experiments.reports.paper_claims`; the table of docs/paper_claims.md).

One :class:`Claim` per claim: what the paper says (with its line in
``../shared/seeds/000_55924c3756268c1d.txt``), the project's figure, a status and why, and the
command that produced the figure. Status:

``reproduced``
    Our figure agrees with the paper's within the tolerance stated in ``why``, or the paper's
    qualitative claim holds on the stated metric.
``not_reproduced``
    It does not; ``why`` says by how much and, where known, the reason.
``not_checkable``
    The paper gives no number to compare with (or only a figure read by eye).

The fast claims (model, frequency responses, Kalman figures) take seconds; the others run the
identification experiments, the base PRBS study and two N = 50 ensembles (voltage and current
amplifiers; several minutes, shared with ``reproduce`` through
:mod:`mmam_experiments.reports.shared_runs`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from mmam_common.rig.params import load_rig_parameters
from mmam_common.rig.units import INCH_M
from mmam_estimator.equations import n_step_noise_coefficients, periodic_steady_state
from mmam_experiments.reports import shared_runs
from mmam_ident.workflow import TIE_MARGIN_PERCENT
from mmam_plant_sim.beam import solve_modes
from mmam_plant_sim.dwell_response import compute
from mmam_plant_sim.model import build_linear_model, frequency_response
from mmam_plant_sim.simulator import NonlinearOptions

__all__ = ["STATUSES", "KEYS", "SEED_LINES", "Claim", "ClaimCheck", "CLAIMS", "evaluate", "markdown"]

STATUSES = ("reproduced", "not_reproduced", "not_checkable")

SEED_LINES = {
    "eq9_peaks": 109, "mode_frequencies": 109, "third_mode_share": 362, "ten_times": 458, "kalman_eq25": 336,
    "kalman_accuracy": 458, "table1": 272, "table2": 276, "arx_worst_actuator": 272, "oe_better_than_armax": 272,
    "arx_best_base": 276, "fig18_steady_state": 390, "fig19_integral_steady_state": 414, "fig19_lower_peaks": 414,
    "two_and_a_half_times": 452,
}
"""The line of ``../shared/seeds/000_55924c3756268c1d.txt`` each claim quotes (1-based)."""
KEYS = ("claim", "seed_line", "paper", "ours", "status", "why", "command")


@dataclasses.dataclass(frozen=True)
class Claim:
    """One claim of the paper and the project's answer (the keys of ``--json``)."""
    claim: str
    seed_line: int
    paper: str
    ours: str
    status: str
    why: str
    command: str

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ValueError(f"status: {self.status!r} is not one of {', '.join(STATUSES)}")


@dataclasses.dataclass(frozen=True)
class ClaimCheck:
    """How to compute one claim: ``fast`` ones take seconds; ``compute(jobs)`` returns the claim."""
    name: str
    fast: bool
    compute: Callable[[int | None], Claim]


def _rig() -> Any:
    return load_rig_parameters()


def _status(ok: bool) -> str:
    return "reproduced" if ok else "not_reproduced"


# ----------------------------------------------------------------------------- fast claims
PEAK_MATCH_RTOL = 0.10
"""A resonance peak 'is' a beam mode when within 10 % of it: the proof mass, free in Eq. 9 and
clamped for the comparison modes, moves the first mode by 6 %, the others by < 1 %."""


def _eq9_peaks(_jobs: int | None) -> Claim:
    rig = _rig()

    result = compute(rig, "coil", "tip_accel", 3, dwell_hz=[3.0], options=NonlinearOptions.linear())
    peaks = result["peaks_hz"]

    clamped = build_linear_model(rig, 3, clamp_proof_mass=True, hold_base=True)
    beam = sorted({round(abs(e) / (2 * math.pi), 9) for e in np.linalg.eigvals(clamped.A) if abs(e) > 1e-6})

    def near_beam(f: float) -> bool:
        return any(abs(f / b - 1) <= PEAK_MATCH_RTOL for b in beam)

    ok = len(peaks) == 4 and not near_beam(peaks[1]) and all(near_beam(p) for i, p in enumerate(peaks) if i != 1)
    return Claim(
        "Eq. 9 / Fig. 4: four peaks; the second is the MMAM actuator's resonance, the others the beam's three modes",
        SEED_LINES["eq9_peaks"],
        "four peaks, the second the actuator's (no frequencies printed)",
        "peaks at " + ", ".join(f"{p:.4g}" for p in peaks) + " Hz; beam modes with the proof mass clamped: "
        + ", ".join(f"{b:.4g}" for b in beam[:3]) + " Hz",
        _status(ok),
        f"four peaks; the first, third and fourth lie within {PEAK_MATCH_RTOL:.0%} of the clamped beam's modes, "
        "the second near none of them: the proof mass on its flexure (3.19 Hz housing held) coupled with the "
        "tip. Peaks refined by golden section on |H| to 1e-7.",
        "scripts/ros2run mmam_plant_sim frequency_response --input coil --output tip_accel --json",
    )


def _mode_frequencies(_jobs: int | None) -> Claim:
    modes = solve_modes(_rig(), 3)
    return Claim(
        "The beam's modal frequencies (Figs. 4, 6, 7)",
        SEED_LINES["mode_frequencies"],
        "shown in Figs. 4, 6 and 7; no value printed",
        "beam with the tip mass M (Eqs. 1-6): " + ", ".join(f"{f:.4g}" for f in modes.freq_hz) + " Hz",
        "not_checkable",
        "the paper prints no frequency; its Bode plots are not readable to better than a factor of about 1.2. "
        "docs/model.md lists the modes of every configuration.",
        "scripts/reproduce.sh model_modes (docs/model.md)",
    )


THIRD_MODE_SHARE_PERCENT = 0.14459
SHARE_RTOL = 0.02
"""The share is reproduced within 2 %: Table 1's beam length (29 in) and the text's (28.5 in)
give shares 2.5 % apart, which bracket the paper's figure."""


def third_mode_share(rig: Any) -> float:
    """Mode 3's share of the tip displacement after a tip impulse, relative to mode 1 [%].

    A tip impulse I excites ``q_i = phi_i(L) I sin(w_i t) / w_i``; mode i's tip displacement
    has the amplitude ``phi_i(L)^2 I / w_i``. The beam with its tip mass M (Eqs. 1-6; the proof
    mass is not part of 'the flexible beam being designed').
    """

    modes = solve_modes(rig, 3)
    amplitude = modes.phi_L**2 / modes.omega
    return float(100 * amplitude[2] / amplitude[0])


def _third_mode(_jobs: int | None) -> Claim:
    rig = _rig()
    share = third_mode_share(rig)
    short = third_mode_share(rig.replace(L=28.5 * INCH_M))
    return Claim(
        "Third mode's contribution to the end-point displacement after an impulse, relative to the first",
        SEED_LINES["third_mode_share"],
        f"{THIRD_MODE_SHARE_PERCENT} %", f"{share:.4f} % (L = 29 in); {short:.4f} % (L = 28.5 in)",
        _status(abs(share / THIRD_MODE_SHARE_PERCENT - 1) <= SHARE_RTOL),
        f"metric: amplitude phi_3(L)^2/w_3 over phi_1(L)^2/w_1 of the tip displacement after a tip impulse "
        f"(beam with tip mass M). {abs(share / THIRD_MODE_SHARE_PERCENT - 1):.1%} from the paper; the two beam "
        "lengths of the paper bracket its figure.",
        "scripts/ros2run mmam_experiments paper_claims --fast",
    )


TEN_TIMES = 10.0


def ten_times_band(rig: Any) -> dict[str, Any]:
    """Where ``|y''/V_m|`` is at least 10 times ``|y''/V_b|`` (full coupled model, 0.1-100 Hz).

    Returns ``{"intervals_hz": [[from, to], ...], "crossover_hz", "peak_ratio"}``: the
    frequency intervals (4000-point log grid) where the ratio is >= 10, the highest frequency
    below which the base gives more acceleration, and the ratio of the two responses' maxima
    (the largest acceleration each actuator can generate per volt).
    """

    f = np.geomspace(0.1, 100.0, 4000)
    model = build_linear_model(rig, 3)
    coil = np.abs(frequency_response(model, "V_m", "y_ddot", f))
    base = np.abs(frequency_response(model, "V_b", "y_ddot", f))
    ratio = coil / base
    intervals, start = [], None
    for k, good in enumerate(ratio >= TEN_TIMES):
        if good and start is None:
            start = k
        if start is not None and (not good or k == f.size - 1):
            intervals.append([float(f[start]), float(f[k - 1 if not good else k])])
            start = None
    weaker = np.nonzero(ratio < 1.0)[0]
    return {
        "intervals_hz": intervals,
        "crossover_hz": float(f[int(weaker[-1]) + 1]) if weaker.size else math.nan,
        "peak_ratio": float(coil.max() / base.max()),
    }


def _ten_times(_jobs: int | None) -> Claim:
    band = ten_times_band(_rig())
    intervals = band["intervals_hz"]
    text = ", ".join(f"{a:.2f}-{b:.2f}" for a, b in intervals)
    return Claim(
        "End-point acceleration from the MMAM actuator is 10 times larger than from the slide base",
        SEED_LINES["ten_times"],
        "10 times larger",
        f"ratio of the maxima of |y''/V| over 0.1-100 Hz: {band['peak_ratio']:.1f}; the ratio |y''/V_m| / |y''/V_b| "
        f"is >= 10 on {text} Hz; the base gives more below {band['crossover_hz']:.2f} Hz",
        _status(band["peak_ratio"] >= TEN_TIMES),
        "metric: the largest end-point acceleration per volt each actuator generates (both amplifiers +/-10 V; "
        "the maxima of Figs. 4 and 7's curves, full coupled model): at least 10 times. Frequency by frequency it "
        "holds above the first beam mode, except a narrow notch near the second mode; below the first mode the "
        "slide moves the tip more.",
        "scripts/ros2run mmam_plant_sim frequency_response --input coil|base --output tip_accel --json",
    )


def _kalman_eq25(_jobs: int | None) -> Claim:
    worst = 0.0
    for n in (1, 5, 15, 40):
        t = 2e-3
        printed = (n**3 * t**4 / 3 - n * t**4 / 12, n**2 * t**3 / 2, n * t**2)
        fj = [np.array([t**2 * (j + 0.5), t]) for j in range(n)]
        explicit = np.sum([np.outer(g, g) for g in fj], axis=0)
        ours = n_step_noise_coefficients(n, t)
        for a, b, c in zip(printed, ours, (explicit[0, 0], explicit[0, 1], explicit[1, 1])):
            worst = max(worst, abs(a - b) / abs(c), abs(b - c) / abs(c))
    return Claim(
        "Eq. 25: the N-step covariance growth a1 = N^3 T^4/3 - N T^4/12, a2 = N^2 T^3/2, a3 = N T^2",
        SEED_LINES["kalman_eq25"],
        "a1, a2, a3 as printed", f"equal to the explicit sum of Eq. 24 over N steps (largest relative difference "
        f"{worst:.1e}, N = 1, 5, 15, 40)",
        _status(worst < 1e-12), "derived in docs/estimator.md; the printed a1 is right.",
        "scripts/ros2run mmam_experiments paper_claims --fast",
    )


def _kalman_accuracy(_jobs: int | None) -> Claim:
    accel, vision, n = 0.05, 0.0005, 15
    d = periodic_steady_state(n, 2e-3, accel**2, vision**2).as_dict()
    ok = d["std_y_prior_m"] < vision
    return Claim(
        "Vision + accelerometer (Kalman filter) give an accurate, high-bandwidth end-point estimate",
        SEED_LINES["kalman_accuracy"],
        "accurate, high bandwidth (no figure)",
        f"every 2 ms: std y {d['std_y_post_m'] * 1e3:.3f}-{d['std_y_prior_m'] * 1e3:.3f} mm against the camera's "
        f"{vision * 1e3:g} mm every {n * 2} ms; std y' {d['std_ydot_post_mps'] * 1e3:.2f}-"
        f"{d['std_ydot_prior_mps'] * 1e3:.2f} mm/s",
        _status(ok),
        "the paper gives no noise figures: 0.05 m/s^2 and 0.5 mm are this project's choices (config/nodes.yaml). "
        "The estimate is better than the camera alone between frames, at the accelerometer's rate "
        "(docs/estimator.md, measured fusion 5.9-7.4x better than the held camera).",
        "scripts/ros2run mmam_estimator kalman_design --period 0.002 --vision-every 15 --accel-std 0.05 "
        "--vision-std 0.0005 --json",
    )


# ----------------------------------------------------------------------------- slow claims
def _errors(values: dict[str, Any], truth: dict[str, float]) -> dict[str, float]:
    return {k: values[k]["value"] / truth[k] - 1 for k in truth}


def _table1(_jobs: int | None) -> Claim:
    rig = _rig()
    truth = {"Kt1": rig.Kt1, "K1": rig.K1, "B1": rig.B1}
    bench, slide = shared_runs.identification("bench"), shared_runs.identification("actuator")
    bench_eq20 = _errors(bench["physical"]["si"], truth)
    slide_eq20 = _errors(slide["physical"]["si"], truth)
    slide_rig = _errors(slide["structures"]["slide_held"]["si"], truth)
    worst_bench = max(abs(v) for v in bench_eq20.values())

    def fmt(e: dict[str, float]) -> str:
        return ", ".join(f"{k} {v:+.1%}" for k, v in e.items())

    return Claim(
        "Table 1 (K_t1, K_e1, K_1, B_1) from the OE model of Eq. 21 matched to Eq. 20 (Section 4.1)",
        SEED_LINES["table1"],
        "Table 1's values", f"housing held: the paper's Eq. 20 match gives {fmt(bench_eq20)}; slide held only: "
        f"{fmt(slide_eq20)}, and the rig-model fit {fmt(slide_rig)}",
        _status(worst_bench < 0.01),
        "the simulated rig's truth is Table 1, so this checks the procedure: it recovers Table 1 within 1 % when "
        "the housing is held (Eq. 20's bench); with only the slide held the beam's bending makes the second-order "
        "match 2.4x off (docs/identification.md, 'Two readings of Fig. 8'), and identify's default then fits the "
        "slide-held structure.",
        "bash scripts/identify_actuator.sh --mount housing; bash scripts/identify_actuator.sh",
    )


def _table2(_jobs: int | None) -> Claim:
    rig = _rig()
    lin, nonlin = shared_runs.identification("base_linear"), shared_runs.identification("base")
    j_lin = lin["physical_rig_model"]["si"]["J"]["value"] / rig.J - 1
    j_non = nonlin["physical_rig_model"]["si"]["J"]["value"] / rig.J - 1
    b2_non = nonlin["physical_rig_model"]["si"]["B2"]["value"] / rig.B2
    return Claim(
        "Table 2's J from the base identification (Section 4.2)",
        SEED_LINES["table2"],
        "J = 9.5206e-4 ozf in s^2",
        f"linear plant {j_lin:+.2%}; with friction, stiction, backlash and dead zone {j_non:+.1%} "
        f"(B2 {b2_non:.1f}x the chosen 1e-5 N m s/rad: friction read as damping)",
        _status(abs(j_lin) < 0.01 and abs(j_non) < 0.05),
        "J within 1 % (linear) and 5 % (non-linear) through the rig model, from one 8 s record with the designed "
        "96 ms PRBS bit; B2 is not in Table 2.",
        "bash scripts/identify_base.sh --linear; bash scripts/identify_base.sh",
    )


def _fit(result: dict[str, Any], kind: str) -> float:
    return float(result["models"][kind]["fit_percent"]["validation_simulation"])


def _arx_worst(_jobs: int | None) -> Claim:
    rows = {name: {k: _fit(shared_runs.identification(name), k) for k in ("arx", "armax", "oe")}
            for name in ("actuator", "bench")}
    ok = all(r["arx"] < min(r["armax"], r["oe"]) for r in rows.values())
    return Claim(
        "ARX is the worst of the three models for the actuator (Fig. 9)",
        SEED_LINES["arx_worst_actuator"],
        "ARX worst",
        "; ".join(f"{n}: ARX {r['arx']:.1f}, ARMAX {r['armax']:.1f}, OE {r['oe']:.1f} %" for n, r in rows.items()),
        _status(ok), "validation simulation fits on 2-8 s; ARX's equation error biases it under output noise.",
        "bash scripts/identify_actuator.sh [--mount housing]",
    )


def _oe_better(_jobs: int | None) -> Claim:
    diff = {name: _fit(shared_runs.identification(name), "oe") - _fit(shared_runs.identification(name), "armax")
            for name in ("actuator", "bench")}
    ok = 0 < diff["actuator"] < 5.0
    return Claim(
        "OE is slightly better than ARMAX for the actuator (Figs. 10-11)",
        SEED_LINES["oe_better_than_armax"],
        "OE slightly better",
        f"OE - ARMAX: slide held {diff['actuator']:+.2f} points, housing held {diff['bench']:+.4f} points",
        _status(ok),
        f"'slightly' read as 0-5 points. With only the slide held OE is better; on the Eq. 20 bench the two are a "
        f"tie (within the {TIE_MARGIN_PERCENT:g}-point tie margin) and the tie rule picks OE, fewer parameters.",
        "bash scripts/identify_actuator.sh [--mount housing]",
    )


ARX_MAJORITY = 7
"""'ARX gives the best fit' reproduces when it wins on at least 7 of the 8 sequences."""


def _arx_best_base(jobs: int | None) -> Claim:
    runs = [r for r in shared_runs.base_study(False, jobs) if r.bit_steps != 5]
    wins = {k: sum(r.best == k for r in runs) for k in ("arx", "armax", "oe")}
    graph = shared_runs.identification("base")
    return Claim(
        "ARX gives the best fit for the slide base (Fig. 12)",
        SEED_LINES["arx_best_base"],
        "ARX best",
        f"best of {len(runs)} PRBS sequences (designed clock, non-linear plant): ARX {wins['arx']}, "
        f"ARMAX {wins['armax']}, OE {wins['oe']}; the one graph run picks {graph['chosen_model'].upper()}",
        _status(wins["arx"] >= ARX_MAJORITY),
        "which model fits best changes with the sequence: the simulation fit of an integrating plant is dominated "
        "by the drift of its gain error. Not a property of the slide (docs/identification.md).",
        "scripts/ros2run mmam_experiments base_prbs_study",
    )


STEADY_STATE_MIN_M = 0.5e-3
"""A steady-state error 'exists' when above 0.5 mm: twice the estimator's 0.22-0.25 mm std."""


def _abs_median(result: Any, label: str, metric: str) -> float:
    return float(np.median([abs(r[metric]) for r in result.metrics[label]]))


def _ratio_band(result: Any, a: str, b: str, metric: str = "peak_y_m") -> tuple[float, float, float]:
    band = result.ratios()[f"{a}/{b}"][metric]
    return band["p10"], band["median"], band["p90"]


def _ensembles(jobs: int | None) -> dict[str, Any]:
    return {amp: shared_runs.paper_ensemble(amp, jobs) for amp in ("voltage", "current")}


_ENSEMBLE_COMMAND = "scripts/ros2run mmam_experiments ensemble --n 50 [--amplifier current]"


def _fig18(jobs: int | None) -> Claim:
    parts, oks = [], []
    for amp, result in _ensembles(jobs).items():
        errors = [r["steady_state_error_m"] for r in result.metrics["base"]]
        share = float(np.mean([abs(e) > STEADY_STATE_MIN_M for e in errors]))
        one_side = all(e > 0 for e in errors) or all(e < 0 for e in errors)
        oks.append(share >= 0.9)
        parts.append(f"{amp}: median |e_ss| {_abs_median(result, 'base', 'steady_state_error_m') / INCH_M:.3f} in, "
                     f"{share:.0%} of cases above 0.5 mm{', all on one side' if one_side else ''}")
    return Claim(
        "Fig. 18: with the base only (R = 1e-3) the tip does not return: a steady-state error from stiction and "
        "dead zone",
        SEED_LINES["fig18_steady_state"],
        "a steady-state error", "; ".join(parts), _status(all(oks)),
        "N = 50 cases (strike time, impulse, friction varied); 'exists' = above 0.5 mm (twice the estimator's std) "
        "in at least 90 % of the cases, with either amplifier.", _ENSEMBLE_COMMAND,
    )


def _fig19_steady(jobs: int | None) -> Claim:
    parts, oks = [], {}
    for amp, result in _ensembles(jobs).items():
        base = _abs_median(result, "base", "steady_state_error_m")
        integral = _abs_median(result, "base_integral", "steady_state_error_m")
        oks[amp] = integral < base
        parts.append(f"{amp}: median |e_ss| {base / INCH_M:.3f} -> {integral / INCH_M:.3f} in")
    return Claim(
        "Fig. 19: the integral (q4 = 0.1, R = 1e-5) decreases the steady-state error significantly",
        SEED_LINES["fig19_integral_steady_state"],
        "decreased significantly", "; ".join(parts), _status(oks["voltage"]),
        "medians over the same 50 cases; status for the default (voltage) amplifiers. "
        f"With current amplifiers: {'also lower' if oks['current'] else 'not lower'}. The paper design oscillates "
        "against the +/-10 V clip, so its error falls on either side from case to case (docs/controller.md).",
        _ENSEMBLE_COMMAND,
    )


def _fig19_peaks(jobs: int | None) -> Claim:
    parts, oks = [], {}
    for amp, result in _ensembles(jobs).items():
        low, mid, high = _ratio_band(result, "base_integral", "base")
        oks[amp] = high < 1.0
        parts.append(f"{amp}: peak y base_integral / base {mid:.2f} [{low:.2f}, {high:.2f}]")
    return Claim(
        "Fig. 19: the peaks of the end-point displacement are lowered by the larger control effort R = 1e-5",
        SEED_LINES["fig19_lower_peaks"],
        "lower peaks", "; ".join(parts), _status(oks["voltage"]),
        "per-case ratio, median [10 %, 90 %] of 50 cases; a band below 1 would reproduce it "
        f"(voltage: {'yes' if oks['voltage'] else 'no'}, current: {'yes' if oks['current'] else 'no'}). The design "
        "asks for thousands of volts and the +/-10 V (or 2.5/1.2 A) limit turns it into a bang-bang oscillation; "
        "current amplifiers also remove the back-EMF damping of the slide.", _ENSEMBLE_COMMAND,
    )


PAPER_RATIO = 2.5


def _two_and_half(jobs: int | None) -> Claim:
    ensembles = _ensembles(jobs)
    parts, inside = [], {}
    for amp, result in ensembles.items():
        low, mid, high = _ratio_band(result, "base_integral", "mmam")
        inside[amp] = low <= PAPER_RATIO <= high
        parts.append(f"{amp}: {mid:.2f} [{low:.2f}, {high:.2f}]")
    medians = {amp: _ratio_band(result, "base_integral", "mmam")[1] for amp, result in ensembles.items()}
    further = abs(medians["current"] - PAPER_RATIO) > abs(medians["voltage"] - PAPER_RATIO)
    low, mid, high = _ratio_band(ensembles["voltage"], "base_integral_tuned", "mmam_tuned")
    parts.append(f"tuned designs (voltage): {mid:.2f} [{low:.2f}, {high:.2f}]")
    return Claim(
        "Disturbance rejection with both actuators is about 2.5 times better than with the base motor only "
        "(Figs. 19a vs 20a)",
        SEED_LINES["two_and_a_half_times"],
        "about 2.5", "peak y, base_integral / mmam per case: " + "; ".join(parts),
        _status(inside["voltage"]),
        "metric: the per-case ratio of the peak tip displacement after the strike, median [10 %, 90 %] of 50 "
        "cases; reproduced if 2.5 lies in the band. With the paper's weights the ratio measures the clipped "
        f"base_integral design (current amplifiers {'further from' if further else 'closer to'} 2.5 than voltage); "
        f"between the tuned designs it is {mid:.2f} (docs/controller.md).", _ENSEMBLE_COMMAND,
    )


CLAIMS: tuple[ClaimCheck, ...] = (
    ClaimCheck("eq9_peaks", True, _eq9_peaks),
    ClaimCheck("mode_frequencies", True, _mode_frequencies),
    ClaimCheck("third_mode_share", True, _third_mode),
    ClaimCheck("ten_times", True, _ten_times),
    ClaimCheck("kalman_eq25", True, _kalman_eq25),
    ClaimCheck("kalman_accuracy", True, _kalman_accuracy),
    ClaimCheck("table1", False, _table1),
    ClaimCheck("table2", False, _table2),
    ClaimCheck("arx_worst_actuator", False, _arx_worst),
    ClaimCheck("oe_better_than_armax", False, _oe_better),
    ClaimCheck("arx_best_base", False, _arx_best_base),
    ClaimCheck("fig18_steady_state", False, _fig18),
    ClaimCheck("fig19_integral_steady_state", False, _fig19_steady),
    ClaimCheck("fig19_lower_peaks", False, _fig19_peaks),
    ClaimCheck("two_and_a_half_times", False, _two_and_half),
)
"""Every claim, in the paper's order within each speed class."""


def evaluate(fast_only: bool = False, jobs: int | None = None) -> list[Claim]:
    """Compute the claims (only the fast ones with ``fast_only``)."""
    return [check.compute(jobs) for check in CLAIMS if check.fast or not fast_only]


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def markdown(claims: Sequence[Claim]) -> str:
    """The claims as one markdown table."""
    lines = ["| claim | paper line | paper | ours | status | why | command |", "|---|---|---|---|---|---|---|"]
    for c in claims:
        lines.append("| " + " | ".join(_cell(str(getattr(c, k))) if k != "command" else f"`{_cell(c.command)}`"
                                       for k in KEYS) + " |")
    return "\n".join(lines) + "\n"
