"""The samplers of the Pareto search (``pareto_tune --sampler``), their constraints, their stored
study, and the hypervolume that compares them (``pareto_compare``).

Pure module (numpy, optuna; no rclpy). Three samplers propose the weights of
:mod:`.pareto` on one budget of candidates (:func:`.pareto.search_budget`: the 2 references,
``--candidates``, then ``--candidates / 2`` per further generation):

* ``random``: :func:`.pareto.random_search` (half log-uniform over :data:`.pareto.LOG_RANGES`,
  half log-normal around ``--tune``'s point, then log-normal perturbations of the front);
* ``nsga2``: Optuna's NSGA-II (``optuna.samplers.NSGAIISampler``, population ``--candidates / 2``);
* ``tpe``: Optuna's multi-objective TPE (``optuna.samplers.TPESampler``, 10 random start-up trials,
  the constant liar for the trials of a batch still running).

The Optuna samplers search the log box :data:`.pareto.LOG_RANGES` (``suggest_float(..., log=True)``),
minimise (median rms, peak stroke) over the screening cases, and see the limits as constraints
(:func:`constraint_violations`, each <= 0 when met, given to Optuna by ``Trial.set_constraint``:
optuna 5 deprecates ``constraints_func`` for it; NSGA-II's constrained domination and TPE's split of
infeasible trials read them alike). Trials go out
in batches of ``--candidates / 2`` (at least 2), each batch one ensemble over the cores. ``--tune``'s
weights (inside the box) are the first trial, as the random search starts from them; the paper's
(r1 = 30 lies outside the box) are evaluated beside the first batch and kept as a reference
candidate, not told to the study. A trial that fails a check before its ensemble is told the
objectives of :data:`REFERENCE_POINT` (never on a front: the constraints mark it infeasible).

**Storage** (:func:`open_study`): the study lives in an Optuna journal file (``--study``, default
``OUT/pareto_study.journal``); every finished trial holds its whole :class:`.pareto.Candidate`. A
run interrupted and started again with the same settings loads the study, marks the trials it
left running as failed, and runs only the trials still missing (a resumed search is not bit for
bit the uninterrupted one: the sampler's random state restarts, seeded by the seed and the
number of finished trials). A file that is not a journal, or a study of other settings, is
refused with an error naming the file and the difference.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import optuna
from optuna.storages.journal import JournalFileBackend

from mmam_common.rig.params import RigParameters
from mmam_common.rig.units import INCH_M
from mmam_controller.design import LqrWeights, paper_weights
from mmam_experiments.errors import ExperimentError
from mmam_experiments.studies.pareto import (
    FREE,
    GAIN_MARGIN_DB,
    LOG_RANGES,
    SPECTRAL_RADIUS_MAX,
    TUNED_MMAM_WEIGHTS,
    Candidate,
    Evaluate,
    Search,
    random_search,
    search_budget,
)

__all__ = ["SAMPLERS", "DEFAULT_SAMPLER", "REFERENCE_POINT", "CONSTRAINTS", "hypervolume_2d", "constraint_violations",
           "front_hypervolume", "optuna_search", "make_search", "open_study"]


SAMPLERS = ("random", "nsga2", "tpe")
"""The values of ``pareto_tune --sampler``."""


DEFAULT_SAMPLER = "tpe"
"""``pareto_tune``'s default sampler: the one of the highest confirmed hypervolume over three
seeds on the same budget (``pareto_compare``, docs/beyond_paper.md: TPE 1.889 [1.644, 2.935],
random 1.601 [1.483, 1.801], NSGA-II 1.332 [1.156, 1.384] 10⁻³ in², median [min, max])."""


REFERENCE_POINT = (0.10 * INCH_M, 0.18 * INCH_M)
"""Hypervolume reference point (median rms y [m], peak stroke [m]): 0.10 in of median rms, the
paper's ``mmam`` design's over the 50 cases (0.0943 in, docs/beyond_paper.md's ensemble table)
rounded up, so every design that beats the paper's weights counts; and 0.18 in of peak stroke,
the stroke limit, which every feasible point stays within."""


CONSTRAINTS = ("spectral_radius", "gain_margin", "voltage", "stroke")
"""The names of :func:`constraint_violations`' values (``Trial.set_constraint``)."""


_VIOLATION_CAP = 100.0
"""A normalised violation is capped here (an unstable loop's margin is -inf)."""


def hypervolume_2d(points: Sequence[tuple[float, float]], reference: tuple[float, float]) -> float:
    """The area dominated by ``points`` and bounded by ``reference`` (both objectives minimised).

    Closed form in 2-D: the points sorted by the first objective, each adds the strip between its
    second objective and the lowest one before it, ``(r_x - x_i) (y_min,i-1 - y_i)``. Points not
    below the reference in both objectives add nothing; a dominated point adds nothing.

    Parameters
    ----------
    points : sequence of (float, float)
        Objective pairs, any order, dominated ones allowed; shape (n, 2).
    reference : (float, float)
        The reference point, in the same units.

    Returns
    -------
    float
        The hypervolume, in the product of the two units (0.0 for no point inside).
    """
    rx, ry = (float(v) for v in reference)
    if not (math.isfinite(rx) and math.isfinite(ry)):
        raise ExperimentError(f"hypervolume: the reference point must be finite, got {reference}")
    inside = sorted((float(x), float(y)) for x, y in points if x < rx and y < ry)
    area, low = 0.0, ry
    for x, y in inside:
        if y < low:
            area += (rx - x) * (low - y)
            low = y
    return area


def constraint_violations(c: Candidate, rig: RigParameters) -> list[float]:
    """The limits of :mod:`.pareto`, normalised, as Optuna's constraints (<= 0: met; :data:`CONSTRAINTS`).

    ``[(rho - 0.999) / 0.001, (6 dB - min margin) / 6 dB, (V - 10 V) / 10 V,
    max((stroke - limit) / limit, steps on a stop / 100)]``, each capped at 100; a check not
    reached (an earlier one failed) counts 1. All are <= 0 exactly when ``c.feasible``.
    """
    def capped(value: float) -> float:
        return min(_VIOLATION_CAP, value) if not math.isnan(value) else 1.0

    if c.reason.startswith("design: ") or not math.isfinite(c.spectral_radius):
        return [1.0, 1.0, 1.0, 1.0]
    out = [capped((c.spectral_radius - SPECTRAL_RADIUS_MAX) / (1.0 - SPECTRAL_RADIUS_MAX)),
           capped((GAIN_MARGIN_DB - min(c.gain_margins_db)) / GAIN_MARGIN_DB) if c.gain_margins_db else 1.0]
    limit_v = min(rig.coil_command_limit, rig.base_command_limit)
    out.append(capped((c.peak_demand_v - limit_v) / limit_v))
    if c.n_cases:
        out.append(capped(max((c.peak_stroke_m - rig.stroke_limit) / rig.stroke_limit, c.end_stop_steps / 100.0)))
    else:
        out.append(1.0)
    if not c.feasible and all(v <= 0.0 for v in out):  # a reason the normalised checks do not see
        out[-1] = 1.0
    return out


def _settings(kind: str, n_candidates: int, generations: int, seed: int, n_cases: int, case_seed: int,
              duration_s: float, reference_loop: bool) -> dict[str, Any]:
    return {"sampler": kind, "candidates": n_candidates, "generations": generations, "sampler_seed": seed,
            "cases": n_cases, "case_seed": case_seed, "duration_s": duration_s, "reference_loop": reference_loop}


def open_study(path: str | Path | None, settings: dict[str, Any], sampler: optuna.samplers.BaseSampler) -> optuna.Study:
    """The study of ``settings`` in the journal file ``path`` (None: in memory), created or loaded.

    Raises
    ------
    ExperimentError
        The file cannot be read as an Optuna journal, or holds a study of other settings.
    """
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    storage: Any = None
    if path is not None:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                storage = optuna.storages.JournalStorage(JournalFileBackend(str(path)))
        except Exception as exc:  # noqa: BLE001 - optuna raises several kinds for a corrupt journal
            raise ExperimentError(f"pareto: --study {path}: not an Optuna journal file ({exc!r}); "
                                  "remove it or choose another --study") from None
    try:
        study = optuna.create_study(storage=storage, sampler=sampler, study_name="pareto", load_if_exists=True,
                                    directions=["minimize", "minimize"])
        stored = study.user_attrs.get("settings")
    except Exception as exc:  # noqa: BLE001
        raise ExperimentError(f"pareto: --study {path}: cannot be loaded as a Pareto study ({exc!r}); "
                              "remove it or choose another --study") from None
    if stored is None:
        if study.trials:
            raise ExperimentError(f"pareto: --study {path}: holds trials but no settings: not a pareto_tune study")
        study.set_user_attr("settings", settings)
    elif stored != settings:
        diff = ", ".join(f"{k} {stored.get(k)!r} (now {v!r})" for k, v in settings.items() if stored.get(k) != v)
        raise ExperimentError(f"pareto: --study {path}: a study of other settings: {diff}; "
                              "run with those, or remove it or choose another --study")
    return study


def _sampler(kind: str, seed: int, batch: int) -> optuna.samplers.BaseSampler:
    # The constraints reach both samplers through Trial.set_constraint (optuna 5 deprecates
    # constraints_func for it): NSGA-II's constrained domination, TPE's infeasible split.
    if kind == "nsga2":
        return optuna.samplers.NSGAIISampler(population_size=batch, seed=seed)
    if kind == "tpe":
        return optuna.samplers.TPESampler(seed=seed, multivariate=True, constant_liar=True)
    raise ExperimentError(f"pareto: no Optuna sampler {kind!r} (one of nsga2, tpe)")


def optuna_search(kind: str, n_candidates: int, generations: int, seed: int, rig: RigParameters, *,
                  n_cases: int, case_seed: int, duration_s: float = 5.0, reference_loop: bool = False,
                  study_path: str | Path | None = None, screening_runs: int | None = None) -> Search:
    """The Optuna search of ``kind`` (``nsga2`` or ``tpe``; module docstring) on the budget of
    :func:`.pareto.search_budget`; ``n_cases``, ``case_seed``, ``duration_s`` and
    ``reference_loop`` name the study's settings (the caller's ``evaluate`` runs the cases;
    ``n_cases`` is also a trial's cost for ``screening_runs``).

    Parameters
    ----------
    kind : str
        ``nsga2`` or ``tpe``.
    n_candidates, generations : int
        The budget, as for the random search.
    seed : int
        The sampler's seed.
    rig : RigParameters
        For the limits of :func:`constraint_violations`.
    study_path : str or Path or None
        The journal file of the study (resumed when it holds one of the same settings); None:
        in memory.
    screening_runs : int or None
        A budget in simulations instead: trials go on until the screening ensembles have run this
        many cases (a trial that fails a check runs none; the last batch is cut so the budget is
        passed by less than ``n_cases``); None: the budget in candidates.
    """
    budget = search_budget(n_candidates, generations)
    batch = max(2, n_candidates // 2)
    settings = _settings(kind, n_candidates, generations, seed, n_cases, case_seed, duration_s, reference_loop)
    if screening_runs is not None:
        settings["screening_runs"] = screening_runs

    def wanted(candidates: list[Candidate], paper: Candidate) -> int:
        """Trials to ask next (0: the budget is spent; the paper's reference runs count)."""
        if screening_runs is None:
            return min(batch, budget - 1 - len(candidates))
        runs = paper.n_cases + sum(c.n_cases for c in candidates)
        if runs >= screening_runs or len(candidates) >= 10 * budget:  # the cap: a box without feasible points
            return 0
        return min(batch, -(-(screening_runs - runs) // n_cases))

    def search(evaluate: Evaluate) -> list[Candidate]:
        study = open_study(study_path, settings, _sampler(kind, seed, batch))
        done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
        if done:  # resumed: a fresh random state, seeded by the seed and the trials finished
            study.sampler = _sampler(kind, seed + 1000 * len(done), batch)
        for t in study.trials:
            if t.state == optuna.trial.TrialState.RUNNING:  # left by an interrupted run
                study.tell(t.number, state=optuna.trial.TrialState.FAIL)
        if any("candidate" not in t.user_attrs for t in done):
            raise ExperimentError(f"pareto: --study {study_path}: a finished trial holds no candidate: "
                                  "not a pareto_tune study; remove it or choose another --study")
        candidates = [Candidate.from_dict(t.user_attrs["candidate"]) for t in done]
        paper_doc = study.user_attrs.get("paper")
        paper = Candidate.from_dict(paper_doc) if paper_doc else Candidate("paper", paper_weights("mmam"))
        if not done:
            study.enqueue_trial({name: getattr(TUNED_MMAM_WEIGHTS, name) for name in FREE}, user_attrs={"label": "tune"})
        n_batch = 1 + len(done) // batch
        while (n_ask := wanted(candidates, paper)) > 0:
            trials = [study.ask() for _ in range(n_ask)]
            fresh = []
            for trial in trials:
                values = {name: trial.suggest_float(name, 10.0 ** lo, 10.0 ** hi, log=True)
                          for name, (lo, hi) in LOG_RANGES.items()}
                label = trial.user_attrs.get("label") or f"t{trial.number:03d}"
                fresh.append(Candidate(label, LqrWeights.of({"q1": 1.0, **values})))
            first = not paper_doc
            evaluate(([paper] if first else []) + fresh, f"{kind} {n_batch}")
            if first:
                study.set_user_attr("paper", paper.to_dict())
                paper_doc = paper.to_dict()
            for trial, c in zip(trials, fresh):
                trial.set_user_attr("candidate", c.to_dict())
                for name, value in zip(CONSTRAINTS, constraint_violations(c, rig)):
                    trial.set_constraint(name, value)
                objectives = ([c.median_rms_m, c.peak_stroke_m] if c.n_cases and math.isfinite(c.median_rms_m)
                              else list(REFERENCE_POINT))
                study.tell(trial, objectives)
            candidates += fresh
            n_batch += 1
        return [paper] + candidates  # the references first, as the random search's

    return search


def make_search(sampler: str, n_candidates: int, generations: int, seed: int, rig: RigParameters, **study: Any) -> Search:
    """The :data:`.pareto.Search` of ``sampler`` (:data:`SAMPLERS`); ``study``: the keywords of
    :func:`optuna_search` beyond the budget (ignored by ``random``, which stores nothing)."""
    if sampler == "random":
        return random_search(n_candidates, generations, seed)
    if sampler in ("nsga2", "tpe"):
        return optuna_search(sampler, n_candidates, generations, seed, rig, **study)
    raise ExperimentError(f"pareto: --sampler must be one of {', '.join(SAMPLERS)}, got {sampler!r}")


def front_hypervolume(front: Sequence[Candidate], reference: tuple[float, float] = REFERENCE_POINT) -> float:
    """:func:`hypervolume_2d` of a front's (median rms, peak stroke) [m^2]."""
    return hypervolume_2d([(c.median_rms_m, c.peak_stroke_m) for c in front if c.feasible], reference)

