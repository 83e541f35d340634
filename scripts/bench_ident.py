#!/usr/bin/env python3
"""Benchmark mmam_ident's ARX/ARMAX/OE against SIPPY and SysIdentPy on the same data.

    source scripts/env.sh
    # optional competitors, for this benchmark only (not in requirements.txt); SysIdentPy pins
    # an older numpy, so put the project's numpy back afterwards:
    pip install sippy-unipi sysidentpy && pip install -c constraints.txt numpy
    python scripts/bench_ident.py [--repeats 5] [--json]

Data: the paper's actuator experiment (corrected Eq. 20 with Table 1 values, PRBS +/-1 V,
2 ms, 8 s), estimation on the first 2 s, validation on 2-8 s, with (a) 2 % white and
(b) 10 % AR(1) (pole 0.9) output noise, seeded. For each toolbox and model: the fit time
(median of ``--repeats`` runs, after one warm-up run) and, as a ratio, the time divided by
mmam_ident's time for the same model in the same run; the validation simulation fit
against the measured and against the noise-free output [%]. A toolbox that is not
installed is reported as skipped. Speed is only ever compared within one run.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import statistics
import sys
import time
import warnings

import numpy as np
from scipy import signal

from mmam_common.cli import add_standard_options
from mmam_common.rig.params import load_rig_parameters
from mmam_ident.models import fit_model, fit_percent
from mmam_ident.physical import actuator_transfer_function
from mmam_ident.prbs import PrbsSignal

T = 0.002
N = 4000
N_EST = 1000


def make_data(kind: str, seed: int = 0):
    rig = load_rig_parameters()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        nd, dd, _ = signal.cont2discrete(actuator_transfer_function(rig), T, "zoh")
    nd = np.ravel(nd)
    u = PrbsSignal(1.0, N).samples()
    y0 = signal.lfilter(nd, dd, u)
    rng = np.random.default_rng(seed)
    if kind == "white":
        noise = rng.normal(0.0, 0.02 * y0.std(), N)
    else:
        e = signal.lfilter([1.0], [1.0, -0.9], rng.normal(0.0, 1.0, N))
        noise = e * (0.10 * y0.std() / e.std())
    return u, y0, y0 + noise


def _mmam(kind):
    def fit(u, y):
        model = fit_model(kind, u[:N_EST], y[:N_EST], 2, 2, 1, T)
        return model.simulate

    return fit


def _sippy(kind):
    from sippy_unipi import system_identification

    orders = {"arx": {"ARX_orders": [2, 2, 0]}, "armax": {"ARMAX_orders": [2, 2, 2, 0]}, "oe": {"OE_orders": [2, 2, 0]}}

    def fit(u, y):
        with contextlib.redirect_stdout(io.StringIO()):
            model = system_identification(y[:N_EST], u[:N_EST], kind.upper(), tsample=T, **orders[kind])
        num = np.ravel(model.NUMERATOR[0][0]) if hasattr(model.NUMERATOR[0][0], "__len__") else np.ravel(model.NUMERATOR)
        den = np.ravel(model.DENOMINATOR[0][0]) if hasattr(model.DENOMINATOR[0][0], "__len__") else np.ravel(model.DENOMINATOR)
        size = max(len(num), len(den))
        num = np.pad(num, (size - len(num), 0))
        den = np.pad(den, (size - len(den), 0))
        return lambda uu: signal.lfilter(num, den, uu)

    return fit


def _sysidentpy(kind):
    from sysidentpy.basis_function import Polynomial
    from sysidentpy.model_structure_selection import FROLS
    from sysidentpy.parameter_estimation import LeastSquares

    def fit(u, y):
        model = FROLS(order_selection=False, n_terms=4, ylag=2, xlag=2, estimator=LeastSquares(),
                      basis_function=Polynomial(degree=1))
        model.fit(X=u[:N_EST].reshape(-1, 1), y=y[:N_EST].reshape(-1, 1))

        def simulate(uu):
            # Free-run simulation from rest (two zero initial outputs, like the other models).
            return model.predict(X=np.asarray(uu).reshape(-1, 1), y=np.zeros((2, 1))).ravel()

        return simulate

    return fit


TOOLBOXES = {
    "mmam_ident": (None, _mmam, ("arx", "armax", "oe")),
    "SIPPY (sippy-unipi)": ("sippy_unipi", _sippy, ("arx", "armax", "oe")),
    "SysIdentPy (FROLS, linear)": ("sysidentpy", _sysidentpy, ("arx",)),
}


INSTALL_HINT = "pip install sippy-unipi sysidentpy && pip install -c constraints.txt numpy"
"""How to install the competitors (SysIdentPy pins an older numpy: put the project's back)."""


def available(module: str | None) -> bool:
    if module is None:
        return True
    try:
        __import__(module)
    except Exception:  # an incompatible install counts as absent
        return False
    return True


def time_fit(fit, u, y, repeats: int):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        simulate = fit(u, y)  # warm-up (imports, JIT, caches)
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            simulate = fit(u, y)
            times.append(time.perf_counter() - start)
    return statistics.median(times), simulate


def run(repeats: int) -> dict:
    results = {"repeats": repeats, "datasets": {}, "skipped": [], "install_skipped_with": INSTALL_HINT}
    for name, (module, _, _) in TOOLBOXES.items():
        if not available(module):
            results["skipped"].append(name)
    for noise in ("white", "coloured"):
        u, y0, y = make_data(noise)
        rows = []
        baseline = {}
        for name, (_module, factory, kinds) in TOOLBOXES.items():
            if name in results["skipped"]:
                continue
            for kind in kinds:
                try:
                    seconds, simulate = time_fit(factory(kind), u, y, repeats)
                    y_sim = simulate(u)
                    fit_measured = fit_percent(y[N_EST:], y_sim[N_EST:])
                    fit_true = fit_percent(y0[N_EST:], y_sim[N_EST:])
                except Exception as exc:  # a competitor failing is a result, not a crash
                    rows.append({"toolbox": name, "model": kind, "error": f"{type(exc).__name__}: {exc}"})
                    continue
                if name == "mmam_ident":
                    baseline[kind] = seconds
                rows.append({
                    "toolbox": name,
                    "model": kind,
                    "time_s": seconds,
                    "time_ratio_vs_mmam_ident": seconds / baseline[kind] if kind in baseline else None,
                    "validation_fit_measured_percent": fit_measured,
                    "validation_fit_noise_free_percent": fit_true,
                })
        results["datasets"][noise] = rows
    return results


def markdown(results: dict) -> str:
    lines = []
    for noise, rows in results["datasets"].items():
        label = "2 % white" if noise == "white" else "10 % AR(1) coloured"
        lines.append(f"Output noise {label} (validation 2-8 s; time: median of {results['repeats']} fits):")
        lines.append("")
        lines.append("| toolbox | model | fit vs measured [%] | fit vs noise-free [%] | time [ms] | time / mmam_ident |")
        lines.append("|---|---|---|---|---|---|")
        for r in rows:
            if "error" in r:
                lines.append(f"| {r['toolbox']} | {r['model'].upper()} | failed: {r['error'][:60]} | | | |")
                continue
            ratio = r["time_ratio_vs_mmam_ident"]
            lines.append(
                f"| {r['toolbox']} | {r['model'].upper()} | {r['validation_fit_measured_percent']:.2f} | "
                f"{r['validation_fit_noise_free_percent']:.2f} | {r['time_s'] * 1e3:.2f} | "
                f"{'-' if ratio is None else f'{ratio:.2f}'} |"
            )
        lines.append("")
    if results["skipped"]:
        lines.append("Skipped (not installed): " + ", ".join(results["skipped"]))
        lines.append(f"To compare with them (benchmark only, not in requirements.txt): {INSTALL_HINT}")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=5, help="timed fits per model (default 5)")
    add_standard_options(parser, "json")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        print("error: --repeats must be >= 1", file=sys.stderr)
        return 2
    results = run(args.repeats)
    print(json.dumps(results) if args.json else markdown(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
