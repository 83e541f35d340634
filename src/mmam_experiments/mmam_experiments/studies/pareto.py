"""The Pareto search over the LQR weights, median rms against peak stroke: the computation of
``pareto_tune`` (its files: :mod:`.pareto_io`; its command line: :mod:`.pareto_tune`).

Pure module (numpy/scipy, no rclpy). The paper says there is "no systematic way" to choose Q and
R beyond many simulations; this tool makes the many simulations systematic. Weights (paper
units: q1 on y [1/in^2], q2 on the stroke Y - y [1/in^2], q3 on y_dot [1/(in/s)^2], q4 on the
integral of y [1/(in s)^2], r1 on V_m and r2 on V_b [1/V^2]) of the ``mmam`` design; q1 stays 1
(only ratios matter). For every candidate:

1. **Design constraints** (cheap, first): the closed loop of the LQR state feedback on the
   design model with its integral has spectral radius <= 0.999, and a gain margin >= 6 dB at
   each input with the loop broken there and the other closed: the loop stays stable for every
   gain factor in [1/2, 2] on that input (:func:`input_gain_margins`).
2. **Voltage constraint**: the commands *before* the clip stay within 10 V for the family's
   largest strike (0.06 N s) on the tuning model (linear plant, ideal sensors), as ``--tune``
   checks: the design never relies on the amplifier clipping.
3. **Ensemble**: the non-linear closed loop of the node cores (the graph's numbers) over the
   first ``n`` cases of the ensemble's family, on every core (``ensemble.run_ensemble``, with
   its progress bar): median rms y, and the peak stroke and end-stop contacts over the cases.
   Stroke constraint: peak stroke <= 0.18 in in every case, no end-stop contact.

Candidates (:data:`Search`, :mod:`.pareto_search`: ``--sampler``): the paper's and ``--tune``'s
weights, then a sampler's proposals on one budget (:func:`search_budget`): the random search's
seeded samples (half log-uniform over :data:`LOG_RANGES`, half log-normal around ``--tune``'s
point), then (``--generations``) rounds of perturbations of the front's points; or Optuna's
NSGA-II or TPE (the default of ``pareto_tune``) with the limits as constraints.

The front is the feasible candidates not dominated in (median rms, peak stroke). The pick is
the front's point of lowest median rms whose peak stroke stays within 90 % of the limit.

**Confirmation** (``--confirm-cases N``): the search runs on a few screening cases; the front
and the candidates near it (:func:`near_front`: feasible on the screening cases and not beaten
by another feasible one by more than ``--confirm-tolerance`` in *both* objectives) are then
re-simulated over the first N cases of the same family (the screening cases are the first of
them: a peak stroke over N cases is never below the screening's), and the front and the pick
are taken again, by the same rules, on the confirmed results only. ``--screening FILE`` reuses
the candidates of an earlier run's ``pareto.json`` instead of searching again. The pick is
written as a controller parameter file (``mode: lqr_pareto`` and its weights), which
``config/lqr_pareto.yaml`` holds for the committed pick, and a plot of the candidates with the
front, the pick, the paper's weights and ``--tune``'s marked.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import sys
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from mmam_common.cli import finite_or_null
from mmam_common.rig.params import RigParameters, load_rig_parameters
from mmam_common.rig.units import INCH_M
from mmam_controller.controller import LqrController
from mmam_controller.design import DesignError, LqrWeights, augment_with_integral, paper_weights
from mmam_controller.designs import build_controller
from mmam_controller.margins import input_gain_margins
from mmam_experiments.errors import ExperimentError
from mmam_experiments.fast_loop import simulate_impulse_fast, single_threaded_blas
from mmam_experiments.simulation import simulate_impulse
from mmam_experiments.studies.ensemble import Variant, parallel_map, run_ensemble

__all__ = [
    "GAIN_MARGIN_DB",
    "SPECTRAL_RADIUS_MAX",
    "STROKE_PICK_FRACTION",
    "CONFIRM_TOLERANCE",
    "TUNED_MMAM_WEIGHTS",
    "Candidate",
    "sampled_weights",
    "perturbed_weights",
    "input_gain_margins",
    "design_checks",
    "pareto_front",
    "near_front",
    "confirm",
    "run_pareto",
    "random_search",
    "search_budget",
]


SPECTRAL_RADIUS_MAX = 0.999
"""Closed-loop spectral radius allowed (the slide's rigid-body mode sits at 1 without control)."""


GAIN_MARGIN_DB = 6.0
"""Gain margin required at each input, both ways: stable for a gain factor in [1/2, 2]."""


STROKE_PICK_FRACTION = 0.9
"""The pick's peak stroke over the ensemble stays within this fraction of 0.18 in."""


CONFIRM_TOLERANCE = 0.15
"""Relative margin of :func:`near_front` (15 %), from a measurement: confirming the 8-case
screening of ``pareto_tune --sampler random --candidates 40 --cases 8 --generations 2`` over 50 cases moved the
candidates' median rms by -6 % to +5 % and their peak stroke by +1 % to +14.5 %
(docs/beyond_paper.md); 15 % covers the larger shift, so a candidate the extra cases could move
onto the front is re-simulated."""


VOLTAGE_CHECK_IMPULSE_NS = 0.06
"""Strike of the voltage check [N s]: the family's largest (0.05 N s + 20 %)."""


TUNED_MMAM_WEIGHTS = LqrWeights(q1=1.0, q2=1.74, q3=0.356, q4=0.537, r1=1.54, r2=0.0632)
"""``impulse_experiment --mode mmam --tune`` today (docs/controller.md's table), marked on the plot."""


FREE = ("q2", "q3", "q4", "r1", "r2")
"""Weights the tuner moves (log-uniform, :data:`LOG_RANGES`); q1 = 1."""


LOG_RANGES = {"q2": (-3.0, 1.0), "q3": (-3.0, 0.5), "q4": (-2.0, 1.0), "r1": (-3.0, 1.0), "r2": (-4.5, -0.5)}
"""log10 ranges of the sampled weights (paper units), around the paper's and --tune's points."""


@dataclasses.dataclass
class Candidate:
    """One weight set and what the tuner found for it."""
    label: str
    weights: LqrWeights
    spectral_radius: float = math.nan
    gain_margins_db: tuple[float, ...] = ()
    peak_demand_v: float = math.nan
    median_rms_m: float = math.nan
    peak_stroke_m: float = math.nan
    end_stop_steps: int = 0
    reason: str = ""  # why infeasible ("" = feasible)
    n_cases: int = 0  # cases of the ensemble behind median_rms_m and peak_stroke_m (0: not simulated)

    @property
    def feasible(self) -> bool:
        return not self.reason

    def to_dict(self) -> dict[str, Any]:
        """Strict-JSON form: a value that is not finite (not simulated: NaN; a loop unstable at
        gain 1: a margin of -inf) is ``None`` (:func:`mmam_common.cli.finite_or_null`)."""
        return finite_or_null({"label": self.label, "weights": self.weights.as_dict(), "spectral_radius": self.spectral_radius,
                "gain_margins_db": list(self.gain_margins_db), "peak_demand_v": self.peak_demand_v,
                "median_rms_m": self.median_rms_m, "peak_stroke_m": self.peak_stroke_m,
                "end_stop_steps": self.end_stop_steps, "n_cases": self.n_cases, "feasible": self.feasible,
                "reason": self.reason})

    @classmethod
    def from_dict(cls, doc: dict[str, Any]) -> Candidate:
        """The inverse of :meth:`to_dict` (``None`` margins read back as -inf, other ``None`` as NaN).

        Raises
        ------
        ExperimentError
            A field missing or of the wrong type.
        """
        def num(value: Any, missing: float = math.nan) -> float:
            return missing if value is None else float(value)

        try:
            return cls(label=str(doc["label"]), weights=LqrWeights.of({k: float(v) for k, v in doc["weights"].items()}),
                       spectral_radius=num(doc["spectral_radius"]),
                       gain_margins_db=tuple(num(m, -math.inf) for m in doc["gain_margins_db"]),
                       peak_demand_v=num(doc["peak_demand_v"]), median_rms_m=num(doc["median_rms_m"]),
                       peak_stroke_m=num(doc["peak_stroke_m"]), end_stop_steps=int(doc["end_stop_steps"]),
                       reason=str(doc["reason"]), n_cases=int(doc.get("n_cases", 0)))
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise ExperimentError(f"pareto: a candidate of the screening file is malformed ({exc!r}): "
                                  f"{str(doc)[:120]}") from None


def design_checks(rig: RigParameters, weights: LqrWeights) -> tuple[float, list[float], str]:
    """Spectral radius, gain margins [dB] per input, and "" or why the design fails the limits."""
    try:
        ctrl = _design(rig, weights)
    except DesignError as exc:
        return math.nan, [], f"design: {exc}"
    aug = augment_with_integral(ctrl.plant, "y")
    rho = float(ctrl.gain.lqr.spectral_radius)
    margins = input_gain_margins(aug.A, aug.B, ctrl.gain.lqr.K)
    if rho > SPECTRAL_RADIUS_MAX:
        return rho, margins, f"spectral radius {rho:.5f} > {SPECTRAL_RADIUS_MAX}"
    low = [f"{name} {m:.1f} dB" for name, m in zip(ctrl.plant.input_names, margins) if m < GAIN_MARGIN_DB]
    if low:
        return rho, margins, f"gain margin < {GAIN_MARGIN_DB:g} dB at {', '.join(low)}"
    return rho, margins, ""


@functools.lru_cache(maxsize=4)
def _design(rig: RigParameters, weights: LqrWeights) -> LqrController:
    """``build_controller(rig, "mmam", weights)``, designed once for a candidate's design and
    voltage checks (both loops reset the controller before they run it)."""
    return build_controller(rig, "mmam", weights)


def _voltage_demand(rig: RigParameters, weights: LqrWeights, reference_loop: bool = False) -> float:
    simulate = simulate_impulse if reference_loop else simulate_impulse_fast
    run = simulate(rig, "mmam", weights, impulse_Ns=VOLTAGE_CHECK_IMPULSE_NS, duration_s=3.0, plant="linear",
                   controller=_design(rig, weights))
    return max(run.metrics["peak_vm_demand_v"], run.metrics["peak_vb_demand_v"])


def check_candidate(task: tuple[RigParameters, LqrWeights, bool]) -> tuple[float, tuple[float, ...], str, float]:
    """The design checks and, if they pass, the voltage check of one weight set (task: the rig,
    the weights, the reference loop or not): spectral radius, gain margins [dB], "" or the
    reason it fails, the peak command before the clip [V] (NaN: not simulated). Module-level
    for the execution layer's workers."""
    rig, weights, reference_loop = task
    rho, margins, reason = design_checks(rig, weights)
    demand = math.nan
    if not reason:
        demand = _voltage_demand(rig, weights, reference_loop)
        if demand > min(rig.coil_command_limit, rig.base_command_limit):
            reason = f"command before the clip {demand:.1f} V > 10 V at {VOLTAGE_CHECK_IMPULSE_NS} N s"
    return rho, tuple(margins), reason, demand


def sampled_weights(rng: np.random.Generator, n: int, log_ranges: dict[str, tuple[float, float]],
                    centre: LqrWeights, decades: float) -> list[LqrWeights]:
    """``n`` weight sets (q1 = 1) of :data:`FREE`, in turn log-uniform over ``log_ranges``
    (log10, paper units) and log-normal around ``centre`` (``decades``: the standard deviation
    of log10)."""
    out = []
    for i in range(n):
        if i % 2 == 0:
            values = {name: float(10.0 ** rng.uniform(*log_ranges[name])) for name in FREE}
        else:
            values = {name: float(getattr(centre, name) * 10.0 ** rng.normal(0.0, decades)) for name in FREE}
        out.append(LqrWeights.of({"q1": 1.0, **values}))
    return out


def perturbed_weights(rng: np.random.Generator, parents: Sequence[LqrWeights], n: int,
                      decades: float) -> list[LqrWeights]:
    """``n`` log-normal perturbations (``decades``: the standard deviation of log10) of the
    :data:`FREE` weights of ``parents``, in turn (q1 = 1); none without parents."""
    out = []
    for i in range(n if parents else 0):
        parent = parents[i % len(parents)]
        values = {name: float(getattr(parent, name) * 10.0 ** rng.normal(0.0, decades)) for name in FREE}
        out.append(LqrWeights.of({"q1": 1.0, **values}))
    return out


def sample_candidates(n: int, seed: int = 0) -> list[Candidate]:
    """The paper's and --tune's weights, then ``n`` seeded samples: half log-uniform over
    :data:`LOG_RANGES`, half log-normal around --tune's point (0.5 decades)."""
    rng = np.random.default_rng([seed, 15])
    samples = sampled_weights(rng, n, LOG_RANGES, TUNED_MMAM_WEIGHTS, 0.5)
    return [Candidate("paper", paper_weights("mmam")), Candidate("tune", TUNED_MMAM_WEIGHTS),
            *(Candidate(f"c{i:03d}", weights) for i, weights in enumerate(samples))]


def refine_candidates(front: Sequence[Candidate], n: int, seed: int, generation: int) -> list[Candidate]:
    """``n`` seeded log-normal perturbations (0.25 decades) of the front's points, in turn."""
    rng = np.random.default_rng([seed, 15, generation])
    children = perturbed_weights(rng, [c.weights for c in front], n, 0.25)
    return [Candidate(f"g{generation}c{i:03d}", weights) for i, weights in enumerate(children)]


def pareto_front(candidates: Sequence[Candidate]) -> list[Candidate]:
    """The feasible candidates no other feasible one beats in both median rms and peak stroke."""
    ok = [c for c in candidates if c.feasible]
    front = [c for c in ok if not any(
        (o.median_rms_m <= c.median_rms_m and o.peak_stroke_m <= c.peak_stroke_m)
        and (o.median_rms_m < c.median_rms_m or o.peak_stroke_m < c.peak_stroke_m) for o in ok)]
    return sorted(front, key=lambda c: c.peak_stroke_m)


def pick(front: Sequence[Candidate], stroke_limit_m: float) -> Candidate:
    """Lowest median rms with peak stroke <= 90 % of the limit (:data:`STROKE_PICK_FRACTION`)."""
    within = [c for c in front if c.peak_stroke_m <= STROKE_PICK_FRACTION * stroke_limit_m]
    if not within:
        raise ExperimentError(f"pareto: no front point keeps the peak stroke within "
                              f"{STROKE_PICK_FRACTION * 100:.0f} % of the limit (front of {len(front)})")
    return min(within, key=lambda c: c.median_rms_m)


def near_front(candidates: Sequence[Candidate], tolerance: float = CONFIRM_TOLERANCE) -> list[Candidate]:
    """The feasible candidates no feasible other beats by more than ``tolerance`` in *both* objectives.

    ``c`` is left out when some feasible ``o`` has ``o.median_rms_m * (1 + tolerance) < c.median_rms_m``
    and ``o.peak_stroke_m * (1 + tolerance) < c.peak_stroke_m``. With ``tolerance = 0`` this is the
    front plus the points tied with it in one objective; it always contains :func:`pareto_front`.
    Sorted by peak stroke.
    """
    if not (math.isfinite(tolerance) and tolerance >= 0.0):
        raise ExperimentError(f"pareto: the near-front tolerance must be finite and >= 0, got {tolerance}")
    ok = [c for c in candidates if c.feasible]
    scale = 1.0 + tolerance
    near = [c for c in ok if not any(o.median_rms_m * scale < c.median_rms_m and o.peak_stroke_m * scale < c.peak_stroke_m
                                     for o in ok)]
    return sorted(near, key=lambda c: c.peak_stroke_m)


Evaluate = Callable[[Sequence[Candidate], str], None]
"""``evaluate(batch, label)``: the checks and the screening ensemble of a batch of candidates, in
place (:func:`_evaluate` over the screening cases); ``label`` names the batch in the progress."""


Search = Callable[[Evaluate], list[Candidate]]
"""A search: given ``evaluate``, it proposes candidates in batches, evaluates them and returns all
of them, the references first (:func:`random_search`, ``pareto_search.optuna_search``)."""


def search_budget(n_candidates: int, generations: int) -> int:
    """Candidates a search evaluates: the 2 references, ``n_candidates``, and ``n_candidates / 2``
    (at least 1) per further generation; every sampler gets the same (``pareto_search``)."""
    return 2 + n_candidates + (generations - 1) * max(1, n_candidates // 2)


def random_search(n_candidates: int, generations: int, seed: int) -> Search:
    """The seeded random search with log-normal refinement: :func:`sample_candidates`, then
    ``generations - 1`` rounds of :func:`refine_candidates` of the front (``--sampler random``)."""
    def search(evaluate: Evaluate) -> list[Candidate]:
        candidates = sample_candidates(n_candidates, seed)
        evaluate(candidates, "1")
        for gen in range(2, generations + 1):
            more = refine_candidates(pareto_front(candidates), max(1, n_candidates // 2), seed, gen)
            evaluate(more, str(gen))
            candidates += more
        return candidates
    return search


def _simulate(rig: RigParameters, candidates: Sequence[Candidate], n_cases: int, *, seed: int, jobs: int | None,
              progress: bool, duration_s: float, reference_loop: bool = False) -> None:
    """The ensemble over the first ``n_cases`` cases: median rms, peak stroke, end-stop steps, and
    the stroke constraint's verdict (in place; a reason already set is kept)."""

    if not candidates:
        return
    variants = [Variant(c.label, "mmam", c.weights) for c in candidates]
    result = run_ensemble(variants, n_cases, seed=seed, jobs=jobs, duration_s=duration_s, progress=progress,
                          reference_loop=reference_loop)
    for c in candidates:
        runs = result.metrics[c.label]
        c.median_rms_m = float(np.median([r["rms_y_m"] for r in runs]))
        c.peak_stroke_m = float(max(r["peak_stroke_m"] for r in runs))
        c.end_stop_steps = int(sum(r["end_stop_steps"] for r in runs))
        c.n_cases = n_cases
        if c.feasible and (c.peak_stroke_m > rig.stroke_limit or c.end_stop_steps):
            c.reason = (f"peak stroke {c.peak_stroke_m / INCH_M:.3f} in, {c.end_stop_steps} steps on a stop "
                        f"over {n_cases} cases")


def confirm(rig: RigParameters, candidates: Sequence[Candidate], n_cases: int, *,
            tolerance: float = CONFIRM_TOLERANCE, seed: int = 0, jobs: int | None = None, progress: bool = True,
            duration_s: float = 5.0, reuse: Sequence[Candidate] = (), reference_loop: bool = False) -> list[Candidate]:
    """Re-simulate :func:`near_front` of the screened ``candidates`` over ``n_cases`` cases.

    Returns new :class:`Candidate` objects (same labels, weights and design-check results; the
    ensemble's numbers and the stroke verdict from the ``n_cases`` cases), sorted by their
    screening peak stroke; the screened candidates are not changed. ``reuse``: candidates
    already confirmed (an earlier ``pareto.json``); one with the same label, weights and
    ``n_cases`` is taken as it is instead of simulated again (the runs are deterministic).
    """
    chosen = near_front(candidates, tolerance)
    known = {c.label: c for c in reuse if c.n_cases == n_cases}
    out, fresh = [], []
    for c in chosen:
        old = known.get(c.label)
        if old is not None and old.weights == c.weights:
            out.append(dataclasses.replace(old))
        else:
            out.append(dataclasses.replace(c, median_rms_m=math.nan, peak_stroke_m=math.nan, end_stop_steps=0,
                                           reason="", n_cases=0))
            fresh.append(out[-1])
    if progress:
        print(f"pareto confirm: {len(out)} candidates (front and near it, {tolerance * 100:g} %) over {n_cases} cases, "
              f"{len(out) - len(fresh)} of them from the screening file", file=sys.stderr, flush=True)
    _simulate(rig, fresh, n_cases, seed=seed, jobs=jobs, progress=progress, duration_s=duration_s,
              reference_loop=reference_loop)
    return out


def _evaluate(rig: RigParameters, candidates: Sequence[Candidate], n_cases: int, *, seed: int, jobs: int | None,
              progress: bool, duration_s: float, label: str, reference_loop: bool = False) -> None:
    """Design and voltage checks (:func:`check_candidate`, through the execution layer), then the
    ensemble of the candidates that pass (in place)."""
    checks = parallel_map(check_candidate, [(rig, c.weights, reference_loop) for c in candidates], jobs=jobs,
                          label=f"pareto {label}: design checks", progress=progress)
    for c, (rho, margins, reason, demand) in zip(candidates, checks):
        c.spectral_radius, c.gain_margins_db, c.reason, c.peak_demand_v = rho, margins, reason, demand
    # The reference points are simulated whatever the checks say (they are marked on the plot).
    simulate = [c for c in candidates if c.feasible or c.label in ("paper", "tune")]
    _simulate(rig, simulate, n_cases, seed=seed, jobs=jobs, progress=progress, duration_s=duration_s,
              reference_loop=reference_loop)


def run_pareto(n_candidates: int = 40, n_cases: int = 12, *, seed: int = 0, jobs: int | None = None,
               progress: bool = True, duration_s: float = 5.0, generations: int = 1, confirm_cases: int = 0,
               confirm_tolerance: float = CONFIRM_TOLERANCE,
               screening: Sequence[Candidate] | None = None, reuse: Sequence[Candidate] = (),
               reference_loop: bool = False, search: Search | None = None) -> dict[str, Any]:
    """Search over the screening cases (``search``; default :func:`random_search` with
    ``seed``: the candidates of the module docstring, then ``generations - 1`` rounds of
    ``n_candidates / 2`` perturbations of the front); with ``confirm_cases`` > ``n_cases``, the
    confirmation stage (:func:`confirm`) decides the front and the pick. ``seed`` is the family
    of cases (``ensemble.sample_cases``) in every case, and the random search's seed.

    ``screening``: candidates already screened over ``n_cases`` cases (``--screening``; the
    search is skipped); ``reuse``: confirmed candidates of an earlier run (:func:`confirm`);
    ``reference_loop``: every simulation on the reference loops instead of the compiled ones.
    Returns ``{"candidates", "screening_front", "screening_pick", "confirmed",
    "front", "pick", "pick_error", ...}``: ``front`` and ``pick`` are the confirmed ones when
    there is a confirmation, the screening's otherwise. When no confirmed front point keeps the
    stroke within 90 % of the limit, ``pick`` is None and ``pick_error`` says so (the caller
    still writes what was simulated).

    Raises
    ------
    ExperimentError
        Bad counts, or no *screened* front point within 90 % of the limit (the confirmation
        cannot find one then: a candidate's peak stroke over more cases is never lower).
    """
    if n_candidates < 0 or n_cases < 1 or generations < 1:
        raise ExperimentError(f"pareto: needs candidates >= 0, cases >= 1, generations >= 1, got "
                              f"{n_candidates}, {n_cases}, {generations}")
    if confirm_cases and confirm_cases <= n_cases:
        raise ExperimentError(f"pareto: the confirmation needs more cases than the screening, got "
                              f"{confirm_cases} <= {n_cases}")
    rig = load_rig_parameters()
    single_threaded_blas()  # the design checks run here, serially (fast_loop.single_threaded_blas)
    kwargs: dict[str, Any] = {"seed": seed, "jobs": jobs, "progress": progress, "duration_s": duration_s,
                              "reference_loop": reference_loop}
    if screening is not None:
        candidates = list(screening)
    else:
        def evaluate(batch: Sequence[Candidate], label: str) -> None:
            _evaluate(rig, batch, n_cases, label=label, **kwargs)

        candidates = (search or random_search(n_candidates, generations, seed))(evaluate)
    front = pareto_front(candidates)
    screening_pick = pick(front, rig.stroke_limit)
    confirmed: list[Candidate] = []
    final_front: list[Candidate] = front
    final_pick: Candidate | None = screening_pick
    pick_error = ""
    if confirm_cases:
        confirmed = confirm(rig, candidates, confirm_cases, tolerance=confirm_tolerance, reuse=reuse, **kwargs)
        final_front = pareto_front(confirmed)
        try:
            final_pick = pick(final_front, rig.stroke_limit)
        except ExperimentError as exc:
            final_pick, pick_error = None, f"{exc} after the confirmation over {confirm_cases} cases"
    return {"candidates": candidates, "screening_front": front, "screening_pick": screening_pick,
            "confirmed": confirmed, "front": final_front, "pick": final_pick, "pick_error": pick_error,
            "n_cases": n_cases,
            "confirm_cases": confirm_cases, "confirm_tolerance": confirm_tolerance, "seed": seed,
            "stroke_limit_m": rig.stroke_limit, "generations": generations}
