"""The long runs that several reports read, each made once per process.

``reproduce`` (the doc tables) and ``paper_claims`` (the claims table) read the same
identification experiments, ensembles and base PRBS study; running ``reproduce`` over every
table runs each of them once. Every function returns what its command prints or writes:

* :func:`identification`: ``scripts/identify_actuator.sh`` / ``identify_base.sh`` JSON;
* :func:`tuned_weights`: ``impulse_experiment --tune`` for ``base_integral`` and ``mmam``;
* :func:`paper_ensemble`: ``ensemble --n 50`` of the paper's three designs (with the voltage
  amplifiers also the two tuned designs), with ``--amplifier``;
* :func:`base_study`: ``base_prbs_study [--linear]``.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

from mmam_common.rig.params import load_rig_parameters
from mmam_common.rig.validation import ParameterError
from mmam_controller.design import paper_weights
from mmam_experiments.runners.processes import repo_root
from mmam_experiments.studies.base_prbs_study import default_clocks, study
from mmam_experiments.studies.ensemble import Variant, run_ensemble
from mmam_experiments.tuning import tune_weights

__all__ = ["ENSEMBLE_N", "IDENTIFICATION_RUNS", "identification", "tuned_weights", "paper_ensemble", "base_study"]

ENSEMBLE_N = 50
"""Cases of the documented ensembles (the ensemble's default)."""

IDENTIFICATION_RUNS = {
    "actuator": ["identify_actuator.sh"],
    "bench": ["identify_actuator.sh", "--mount", "housing"],
    "base_linear": ["identify_base.sh", "--linear"],
    "base": ["identify_base.sh"],
}
"""The identification experiments of docs/identification.md: script and options."""

_IDENT: dict[str, dict[str, Any]] = {}
_TUNED: dict[str, Any] = {}
_ENSEMBLES: dict[str, Any] = {}
_STUDIES: dict[bool, Any] = {}


def identification(name: str) -> dict[str, Any]:
    """Run one identification experiment (:data:`IDENTIFICATION_RUNS`) once per process; its JSON."""
    if name not in _IDENT:
        script, *options = IDENTIFICATION_RUNS[name]
        with tempfile.TemporaryDirectory(prefix=f"mmam_runs_{name}_") as tmp:
            out = Path(tmp) / name
            completed = subprocess.run(["bash", str(repo_root() / "scripts" / script), *options, "--out", str(out)],
                                       capture_output=True, text=True, check=False)
            if completed.returncode != 0:
                raise ParameterError(f"{script} {' '.join(options)} failed ({completed.returncode}): "
                                     f"{completed.stderr.strip().splitlines()[-1:] or completed.stdout[-300:]}")
            _IDENT[name] = json.loads((out / "identify.json").read_text(encoding="utf-8"))
    return _IDENT[name]


def tuned_weights() -> dict[str, Any]:
    """Tune ``base_integral`` and ``mmam`` once per process (``impulse_experiment --tune``'s method)."""
    if not _TUNED:
        rig = load_rig_parameters()
        for mode in ("base_integral", "mmam"):
            _TUNED[mode] = tune_weights(rig, mode, initial=paper_weights(mode), impulse_Ns=0.05)
    return _TUNED


def paper_ensemble(amplifier: str = "voltage", jobs: int | None = None) -> Any:
    """The N = 50 ensemble (``EnsembleResult``) of the paper's designs with ``amplifier`` amplifiers.

    ``voltage`` (config/rig.yaml): ``base``, ``base_integral``, ``mmam`` and the tuned
    ``base_integral_tuned``, ``mmam_tuned``; ``current``: the paper's three.
    """
    if amplifier not in _ENSEMBLES:
        variants = [Variant(m, m, paper_weights(m)) for m in ("base", "base_integral", "mmam")]
        if amplifier == "voltage":
            tuned = tuned_weights()
            variants += [Variant(f"{m}_tuned", m, tuned[m].weights) for m in ("base_integral", "mmam")]
        _ENSEMBLES[amplifier] = run_ensemble(variants, ENSEMBLE_N, seed=0, jobs=jobs, progress=sys.stderr.isatty(),
                                             amplifier=None if amplifier == "voltage" else amplifier)
    return _ENSEMBLES[amplifier]


def base_study(linear: bool = False, jobs: int | None = None) -> Any:
    """``base_prbs_study [--linear]``'s runs (list of ``StudyRun``), once per process."""
    if linear not in _STUDIES:
        _STUDIES[linear] = study(default_clocks(), linear=linear, jobs=jobs)
    return _STUDIES[linear]
