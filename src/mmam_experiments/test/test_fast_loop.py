"""The fast closed loop (mmam_experiments.fast_loop) against its reference, closed_loop.run_case.

Tolerances are stated in docs/benchmarks.md, "Fast loop: agreement", with their measurements:

* every non-linearity off: each series equal to ``RELATIVE`` (1e-12) relative, with an absolute
  floor of ``RELATIVE`` times the series' own largest magnitude (a trajectory near zero has no
  relative digits to compare; its scale has);
* non-linearities on: each metric within the one-ulp sensitivity of the reference
  (:data:`ULP_TOLERANCE`), constraint events at the same sub-steps in >= 90 % of the cases, and
  the ensemble bands inside the reference's bootstrap interval (slow).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from mmam_common.rig.params import load_rig_parameters
from mmam_common.rig.stamps import s_to_ns
from mmam_controller.designs import default_weights
from mmam_controller.reference import Reference
from mmam_experiments import closed_loop, fast_kernel, fast_loop
from mmam_experiments.case import ImpulseCase, paper_case
from mmam_experiments.loop_events import fast_events, reference_events
from mmam_experiments.simulation import simulate_impulse
from mmam_experiments.studies.ensemble import BAND_METRICS, Variant, run_ensemble, sample_cases
from mmam_plant_sim import constraints, sensors

MODES = ("base", "base_integral", "mmam", "stroke_aware", "lqr_pareto")
RELATIVE = 1e-12
SERIES = ("y", "y_dot", "stroke", "base_position", "coil_voltage", "base_voltage", "estimate_y", "estimate_y_dot",
          "vision_y")

ULP_TOLERANCE = {"peak_y_m": 1.5e-3, "rms_y_m": 4.5e-2, "peak_stroke_m": 1.0e-3, "peak_vm_v": 0.15, "peak_vb_v": 1e-12}
"""Relative tolerance of each metric with the non-linearities on: ten times the largest change that
moving the reference's strike by one ulp made over 40 cases of the family (5 designs x 8; measured
by ``scripts/bench_sweeps.py --sensitivity 8``: 1.45e-4, 4.4e-3, 1.0e-4, 1.4e-2, 1.5e-15;
docs/benchmarks.md, "Fast loop: agreement"). peak_vb_v saturates at 10 V: its floor is RELATIVE."""

SETTLING_TOLERANCE_S = 1.0
"""Absolute tolerance of the settling time [s]: ten times the one-ulp change measured (0.098 s)."""

END_STOP_STEPS_TOLERANCE = 2
"""End-stop contacts [steps] may differ by this many (measured: 0 by one ulp, 0 fast, over the 40 cases)."""

EVENT_AGREEMENT = 0.9
"""Fraction of the LQR designs' cases whose constraint events are the reference's, step and sub-step
(the issue's 90 %; measured 32 of 32; stroke_aware's are not: see LQR_MODES)."""


ULP_ENVELOPE_FACTOR = 100.0
"""The absolute floor's second part: this many times the reference's own one-ulp sensitivity
(docs/benchmarks.md, "Fast loop: agreement": the closed loop amplifies a one-ulp change about 100
times a second, so after the strike no trajectory is reproducible to 1e-12, not even the
reference's own on another CPU path)."""


def _assert_series_equal(fast, ref, names=SERIES, nudged=None):
    """Each series within RELATIVE |ref| + RELATIVE max|ref| (+ ULP_ENVELOPE_FACTOR times the running
    largest |nudged - ref|, the reference moved by one ulp of the strike, when ``nudged`` is given)."""
    for name in names:
        a, b = np.asarray(fast.series[name], float), np.asarray(ref.series[name], float)
        assert a.shape == b.shape, name
        floor = RELATIVE * float(np.max(np.abs(b))) if b.size else 0.0
        if nudged is not None:
            floor = floor + ULP_ENVELOPE_FACTOR * np.maximum.accumulate(np.abs(np.asarray(nudged.series[name]) - b))
        bad = np.abs(a - b) > RELATIVE * np.abs(b) + floor
        assert not bad.any(), f"{name}: first step off {np.flatnonzero(bad)[:1]}, |diff| {np.max(np.abs(a - b)):.3g}"
    np.testing.assert_array_equal(fast.series["t"], ref.series["t"])
    np.testing.assert_array_equal(fast.series["vision_t"], ref.series["vision_t"])
    np.testing.assert_array_equal(fast.series["estimate_t"], ref.series["estimate_t"])


def test_the_kernels_constants_are_the_plants():
    assert fast_kernel.EVENT_TOLERANCE_M == constraints.EVENT_TOLERANCE_M
    assert fast_kernel.REST_VELOCITY_MPS == constraints.REST_VELOCITY_MPS
    assert fast_kernel.COUNTS_LIMIT == float(sensors.COUNTS_LIMIT)


def test_the_noise_is_the_sensors_own_draws():
    """The arrays passed in are what the sensors draw, one by one, in the reference's order."""
    case = paper_case("mmam", duration_s=1.0, lvdt_seed=11, accel_seed=12, vision_seed=13)
    prepared = fast_loop._prepare(case, None, (), None)
    lvdt = sensors.Lvdt(noise_std=2e-6, seed=11)
    accel = sensors.Accelerometer(noise_std=0.05, bias=0.0, seed=12)
    np.testing.assert_array_equal(prepared.lvdt_noise, [lvdt.read(0.0) for _ in range(prepared.n)])
    np.testing.assert_array_equal(prepared.accel_noise, [accel.sample(0.0) for _ in range(prepared.n)])
    camera = sensors.VisionCamera(period_ns=30_000_000, noise_std=0.0005, latency_ns=0, dropout_probability=0.0,
                                  seed=13)
    drawn = [p for k in range(prepared.n) for _t, p, _v in camera.observe(k * 2_000_000, 0.0)]
    np.testing.assert_array_equal(prepared.vis_noise[prepared.vis_flag == 1], drawn)


LQR_MODES = ("base", "base_integral", "mmam", "lqr_pareto")
"""The modes without a non-linearity in the controller (stroke_aware's QP puts the command exactly
on the 10 V limit, where the anti-windup's |u| > limit is decided by the last bit: it is checked
with the non-linear cases)."""


@pytest.mark.parametrize("mode", LQR_MODES)
def test_linear_plant_trajectories_equal_the_reference(mode):
    case = paper_case(mode, linear_plant=True, duration_s=3.0)
    fast = fast_loop.run_case_fast(case)
    ref = closed_loop.run_case(case)
    assert not fast_loop.FALLBACKS, dict(fast_loop.FALLBACKS)
    # Until the strike and for the first 0.2 s after it: 1e-12 with the plain floor.
    window = fast.series["t"] <= case.strike_time_s + 0.2
    assert window.sum() > 300
    head = [closed_loop.CaseRun({k: v[window] if np.ndim(v) and len(v) == window.size else v
                                 for k, v in run.series.items()}, run.metrics) for run in (fast, ref)]
    _assert_series_equal(*head, names=[n for n in SERIES if n != "vision_y"])
    # The whole run, with the reference's own one-ulp sensitivity in the floor.
    nudged = closed_loop.run_case(case.replace(impulse_Ns=float(np.nextafter(case.impulse_Ns, 1.0))))
    _assert_series_equal(fast, ref, nudged=nudged, names=[n for n in SERIES if n != "vision_y"])
    y_floor = RELATIVE * np.max(np.abs(ref.series["y"])) + ULP_ENVELOPE_FACTOR * np.max(
        np.abs(nudged.series["y"] - ref.series["y"]))
    np.testing.assert_allclose(fast.series["vision_y"], ref.series["vision_y"], rtol=RELATIVE, atol=y_floor)
    assert fast.metrics["waiting_steps"] == ref.metrics["waiting_steps"] > 0


def test_a_setpoint_step_on_the_linear_plant_equals_the_reference():
    case = paper_case("mmam", linear_plant=True, duration_s=2.0, impulse_Ns=0.0)
    setpoints = [(s_to_ns(0.5), Reference(0.0127, 0.0)), (s_to_ns(1.2), Reference(0.005, 0.01))]
    fast = fast_loop.run_case_fast(case, setpoints=setpoints)
    ref = closed_loop.run_case(case, setpoints=setpoints)
    nudged = closed_loop.run_case(case, setpoints=[(t, Reference(float(np.nextafter(r.position_m, 1.0)), r.rate_mps))
                                                   for t, r in setpoints])
    _assert_series_equal(fast, ref, nudged=nudged)


@pytest.mark.parametrize("mode", ("mmam", "base_integral"))
def test_ideal_sensing_on_the_linear_plant_equals_simulate_impulse(mode):
    rig = load_rig_parameters()
    weights = default_weights(mode)
    fast = fast_loop.simulate_impulse_fast(rig, mode, weights, duration_s=1.0, plant="linear")
    ref = simulate_impulse(rig, mode, weights, duration_s=1.0, plant="linear")
    for name in ("y", "stroke", "base_position", "coil_voltage", "base_voltage", "coil_demand", "base_demand"):
        a, b = fast.series[name], ref.series[name]
        assert np.all(np.abs(a - b) <= RELATIVE * np.abs(b) + RELATIVE * np.max(np.abs(b))), name
    assert fast.metrics["peak_vm_demand_v"] == pytest.approx(ref.metrics["peak_vm_demand_v"], rel=RELATIVE, abs=1e-12)


def test_stroke_aware_with_ideal_sensing_counts_the_same_solves():
    rig = load_rig_parameters()
    weights = default_weights("stroke_aware")
    runs = []
    for simulate in (fast_loop.simulate_impulse_fast, simulate_impulse):
        from mmam_controller.designs import build_controller
        ctrl = build_controller(rig, "stroke_aware", weights)
        run = simulate(rig, "stroke_aware", weights, duration_s=1.5, plant="linear", controller=ctrl,
                       mpc_budget_iterations=fast_loop.SWEEP_MPC_ITERATIONS)
        runs.append((run, ctrl.mpc.stats))
    (fast, fast_stats), (ref, ref_stats) = runs
    assert fast_stats.solves == ref_stats.solves > 0 and fast_stats.fallbacks == ref_stats.fallbacks
    for metric in ULP_TOLERANCE:
        assert _within(metric, fast.metrics[metric], ref.metrics[metric]), metric


def _within(metric, fast, ref):
    if metric == "settling_s":
        return abs(fast - ref) <= SETTLING_TOLERANCE_S
    if metric == "end_stop_steps":
        return abs(fast - ref) <= END_STOP_STEPS_TOLERANCE
    return abs(fast - ref) <= ULP_TOLERANCE[metric] * abs(ref)


def test_non_linear_metrics_and_events_agree_with_the_reference(tmp_path):
    """Ten cases of the ensemble's family over the five designs (friction and strike varied): every
    metric within its tolerance; the LQR designs' constraint events the reference's in >= 90 %."""
    samples = sample_cases(2, seed=3)
    agreeing_events = 0
    total = 0
    for mode in MODES:
        variant = Variant(mode, mode, default_weights(mode))
        for sample in samples:
            case = sample.case(variant, tmp_path, 3.0)
            fast, fast_run_events = fast_events(case)
            ref, ref_events = reference_events(case, mpc_budget_iterations=fast_loop.SWEEP_MPC_ITERATIONS)
            assert ref_events, "the reference logged no constraint event (the strike must break the slide free)"
            for metric in (*ULP_TOLERANCE, "settling_s", "end_stop_steps"):
                assert _within(metric, fast.metrics[metric], ref.metrics[metric]), (
                    f"{mode} case {sample.index}: {metric} fast {fast.metrics[metric]!r} ref {ref.metrics[metric]!r}")
            if mode in LQR_MODES:
                agreeing_events += fast_run_events == ref_events
                total += 1
    assert agreeing_events >= EVENT_AGREEMENT * total, f"events agree in {agreeing_events} of {total} cases"


def test_the_sub_step_screen_decides_as_the_whole_state(tmp_path):
    """The kernel screens each sub-step end on the rows its rules read and on precomputed
    constraint-force rows (fast_kernel._screen, SCREEN_MARGIN); with every margin made so wide that
    each constrained sub-step end is decided on the whole state instead, the runs are bit-identical:
    every record and every constraint event (the five designs over four cases of the family)."""
    for mode in MODES:
        variant = Variant(mode, mode, default_weights(mode))
        for sample in sample_cases(4, seed=5):
            case = sample.case(variant, tmp_path, 3.0)
            screened = fast_loop._prepare(case, None, (), fast_loop.SWEEP_MPC_ITERATIONS)
            whole = fast_loop._prepare(case, None, (), fast_loop.SWEEP_MPC_ITERATIONS)
            bundle = whole.bundle
            coef = bundle.check_coef.copy()
            coef[:, bundle.n_sub] *= 1e200  # the bound row: every force row undecided by the screen
            whole.bundle = dataclasses.replace(bundle, check_coef=coef)
            a, b = fast_loop._execute(screened), fast_loop._execute(whole)
            assert a[0] == b[0] == fast_kernel.DONE
            assert np.array_equal(a[1], b[1], equal_nan=True), f"{mode} case {sample.index}: records differ"
            np.testing.assert_array_equal(screened.events, whole.events)
            assert len(screened.events) > 0, "no constraint event: the case does not exercise the screen"


@pytest.mark.slow
@pytest.mark.timeout(1800)  # 50 reference runs
def test_ensemble_bands_agree_within_the_bootstrap_interval():
    """The bands of the five designs over 10 cases: for the 10 %, median and 90 % of every band
    metric, the 95 % paired-bootstrap interval (2000 resamples of the cases) of fast minus reference
    contains 0: the loops' bands differ by no more than their sampling error. (A paired bootstrap:
    the two loops run the same cases; an interval of the reference's own quantile alone cannot reach
    past its sample's extremes, which a tail quantile of 10 cases sits on.)"""
    variants = [Variant(m, m, default_weights(m)) for m in MODES]
    fast = run_ensemble(variants, 10, seed=0, jobs=1, progress=False)
    ref = run_ensemble(variants, 10, seed=0, jobs=1, progress=False, reference_loop=True)
    rng = np.random.default_rng(0)
    outside = []
    for v in variants:
        for metric in BAND_METRICS:
            r = np.array([m[metric] for m in ref.metrics[v.label]], float)
            f = np.array([m[metric] for m in fast.metrics[v.label]], float)
            idx = rng.integers(0, r.size, (2000, r.size))
            diff = np.quantile(f[idx], (0.1, 0.5, 0.9), axis=1) - np.quantile(r[idx], (0.1, 0.5, 0.9), axis=1)
            lo, hi = np.quantile(diff, 0.025, axis=1), np.quantile(diff, 0.975, axis=1)
            slack = 1e-9 * np.max(np.abs(r)) + 1e-15
            for q, a, b in zip(("p10", "median", "p90"), lo, hi):
                if not (a - slack <= 0.0 <= b + slack):
                    outside.append(f"{v.label} {metric} {q}: fast - reference in [{a:.3g}, {b:.3g}]")
    assert outside == []


def test_unsupported_cases_run_on_the_reference_and_are_counted(monkeypatch):
    case = paper_case("mmam", duration_s=1.0)
    monkeypatch.setattr(fast_loop, "_prepare", _raise_unsupported)
    fast_loop.FALLBACKS.clear()
    run = fast_loop.run_case_fast(case)
    assert fast_loop.FALLBACKS == {"plant: hold_base / hold_housing": 1}
    fast_loop.FALLBACKS.clear()
    np.testing.assert_array_equal(run.series["y"], closed_loop.run_case(case).series["y"])


def _raise_unsupported(*_args, **_kwargs):
    raise fast_loop.FastLoopUnsupported("plant: hold_base / hold_housing")


def test_without_numba_the_fast_loop_says_what_to_do(monkeypatch):
    monkeypatch.setitem(sys.modules, "numba", None)
    reason = fast_loop.available()
    assert reason is not None and "--reference-loop" in reason
    with pytest.raises(fast_loop.ExperimentError, match="needs numba"):
        fast_loop.run_case_fast(paper_case("mmam", duration_s=1.0))


def test_mpc_iteration_budget_is_validated():
    from mmam_controller.design import DesignError
    from mmam_controller.mpc import MpcSettings
    assert MpcSettings(budget_iterations=50).budget_iterations == 50
    with pytest.raises(DesignError, match="budget_iterations"):
        MpcSettings(budget_iterations=0)


_ASM_CHECK = """
import json, re
from mmam_experiments import fast_loop, fast_kernel
fast_loop.warm_up()
compiled = [f for f in vars(fast_kernel).values() if hasattr(f, "inspect_asm") and f.signatures]
fma = [f.__name__ for f in compiled if re.search(r"\\bvfn?m(add|sub)\\d*[ps][sd]\\b",
                                                  "\\n".join(f.inspect_asm().values()))]
fast = [f.__name__ for f in compiled if f.targetoptions.get("fastmath")]
print(json.dumps({"compiled": [f.__name__ for f in compiled], "fma": fma, "fastmath": fast}))
"""


@pytest.mark.graph
@pytest.mark.slow
@pytest.mark.timeout(1800)  # a compile in a fresh cache: 16 s quiet, minutes on a loaded machine
def test_the_kernel_does_not_contract_to_fma(tmp_path):
    """No fastmath, and LLVM keeps a * b + c as two roundings: no vfmadd in the machine code.
    (A fresh cache directory: numba cannot show the machine code of a function loaded from its cache.)"""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    done = subprocess.run([sys.executable, "-c", _ASM_CHECK], check=True, capture_output=True, text=True,
                          timeout=1200, env=env)
    found = json.loads(done.stdout.strip().splitlines()[-1])
    assert "run_steps" in found["compiled"]  # every helper is inlined into it (its machine code holds them)
    assert found["fma"] == [] and found["fastmath"] == []


@pytest.mark.graph
@pytest.mark.slow
@pytest.mark.timeout(1800)
def test_the_compile_cache_is_used_by_a_second_process(tmp_path):
    """A second interpreter loads the kernel from numba's cache instead of compiling it again."""
    code = ("from mmam_experiments import fast_loop, fast_kernel; fast_loop.warm_up(); "
            "s = fast_kernel.run_steps.stats; print(len(s.cache_hits), len(s.cache_misses))")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    first = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True, timeout=1200,
                           env=env)
    second = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True, timeout=1200,
                            env=env)
    assert first.stdout.split()[-2:] == ["0", "1"], first.stdout  # compiled, and written to the cache
    assert second.stdout.split()[-2:] == ["1", "0"], second.stdout  # loaded from it


def test_sweep_tools_take_the_standard_reference_loop_option():
    from mmam_common.cli import STANDARD_OPTIONS
    from mmam_experiments.studies import ensemble, pareto_tune, step_experiment, stroke_aware_grid
    text = STANDARD_OPTIONS["reference_loop"].help
    for module in (ensemble, pareto_tune, step_experiment, stroke_aware_grid):
        parser = module.build_parser()
        action = next(a for a in parser._actions if "--reference-loop" in a.option_strings)
        assert action.help == text
        assert parser.parse_args(["--reference-loop"]).reference_loop is True


def test_a_mode_case_finishes_in_fewer_steps_than_it_has(tmp_path):
    # Guard of the kernel's step count: rows t_0 .. the first t_k >= the duration, as run_case.
    case = ImpulseCase(mode="mmam", weights=default_weights("mmam"), duration_s=0.0031, strike_time_s=0.001)
    fast = fast_loop.run_case_fast(case)
    ref = closed_loop.run_case(case)
    assert fast.series["t"].size == ref.series["t"].size == math.ceil(0.0031 / 0.002) + 1


_BLAS_SCRIPT = """
import json, threadpoolctl
from mmam_common.rig.params import load_rig_parameters
from mmam_experiments.fast_loop import single_threaded_blas
from mmam_experiments.studies import pareto
rig = load_rig_parameters()
def checks():
    out = []
    for c in pareto.sample_candidates(4, 0):
        rho, margins, reason = pareto.design_checks(rig, c.weights)
        out.append([rho.hex(), [m.hex() for m in margins], reason, pareto._voltage_demand(rig, c.weights).hex()])
    pareto._design.cache_clear()
    return out
before = checks()
pools_before = [p["num_threads"] for p in threadpoolctl.threadpool_info() if p["user_api"] == "blas"]
done = single_threaded_blas()
print(json.dumps({"done": done, "pools_before": pools_before, "same": checks() == before,
                  "pools": [p["num_threads"] for p in threadpoolctl.threadpool_info() if p["user_api"] == "blas"]}))
"""


@pytest.mark.graph
def test_one_blas_thread_gives_the_same_design_checks_bit_for_bit():
    # The sweeps run BLAS single-threaded (fast_loop.single_threaded_blas: speed only); a fresh
    # process, because the limit is for good.
    pytest.importorskip("threadpoolctl")
    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")}
    out = subprocess.run([sys.executable, "-c", _BLAS_SCRIPT], capture_output=True, text=True, env=env,
                         timeout=300, check=True)
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["done"] is True
    assert result["pools"] and set(result["pools"]) == {1}
    assert result["same"] is True
