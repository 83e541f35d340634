"""MultirateKalman: equality with Eqs. 24-28, statistical consistency, latency, dropouts, bad input."""

import math

import numpy as np
import pytest
from scipy import stats

from mmam_common.rig.validation import ParameterError
from mmam_estimator.config import KalmanConfig, validate_kalman_config
from mmam_estimator.equations import measurement_update, periodic_steady_state, time_update
from mmam_estimator.kalman import EVENT_NAMES, REJECT_REASONS, MultirateKalman
from mmam_estimator.synthetic import simulate

T = 0.002
T_NS = 2_000_000
N = 15
ACCEL_STD = 0.05
VISION_STD = 0.0005


def _config(**changes):
    return KalmanConfig.from_std(ACCEL_STD, VISION_STD, **changes)


def _run(kalman, run, vision_delay_steps=0):
    """Feed a SyntheticRun; vision for step k is delivered after accel step k + delay."""
    visions = {int(k) + vision_delay_steps: (int(run.t_ns[k]), float(z)) for k, z in zip(run.vision_steps, run.vision)}
    estimates = []
    for k in range(run.t_ns.size):
        if vision_delay_steps == 0 and k in visions:
            kalman.vision_update(*visions[k])
        estimates.append(kalman.accel_update(int(run.t_ns[k]), float(run.acceleration[k])))
        if vision_delay_steps and k in visions:
            kalman.vision_update(*visions[k])
    return estimates


def _assert_covariance_ok(P):
    assert np.all(np.isfinite(P))
    assert P[0, 1] == P[1, 0]
    assert P[0, 0] > 0 and P[1, 1] > 0 and P[0, 0] * P[1, 1] - P[0, 1] ** 2 > 0


def test_filter_equals_the_papers_equations_step_by_step():
    rng = np.random.default_rng(11)
    run = simulate(rng, 3000, accel_std=ACCEL_STD, vision_std=VISION_STD)
    P0 = np.diag([1e-4, 1e-2])
    estimates = _run(MultirateKalman(_config(gate_threshold=1e9)), run)
    x, P = np.zeros(2), P0.copy()
    vision = dict(zip(run.vision_steps.tolist(), run.vision.tolist()))
    for k, estimate in enumerate(estimates):
        if k:
            x, P = time_update(x, P, run.acceleration[k - 1], T, ACCEL_STD**2)  # Eq. 24
        if k in vision:
            x, P, _gain, _nis = measurement_update(x, P, vision[k], VISION_STD**2)  # Eqs. 26-28
        assert estimate.vision_updated == (k in vision)
        np.testing.assert_allclose([estimate.position, estimate.velocity], x, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(estimate.covariance, P, rtol=1e-9, atol=1e-18)


def test_nees_and_nis_are_within_chi_square_bounds():
    runs, steps = 40, 1500
    P0 = np.diag([1e-6, 1e-4])
    rng = np.random.default_rng(2024)
    check_steps = np.arange(100, steps, 50)
    nees = np.zeros((runs, check_steps.size))
    nis = []
    for r in range(runs):
        x0 = rng.multivariate_normal([0.0, 0.0], P0)
        run = simulate(rng, steps, accel_std=ACCEL_STD, vision_std=VISION_STD, initial_state=x0)
        kalman = MultirateKalman(_config(initial_covariance=tuple(map(tuple, P0)), gate_threshold=1e9))
        estimates = _run(kalman, run)
        for i, k in enumerate(check_steps):
            error = run.truth[k] - [estimates[k].position, estimates[k].velocity]
            nees[r, i] = error @ np.linalg.solve(estimates[k].covariance, error)
        # NIS of every vision innovation (white, chi-square 1 dof each for a consistent filter)
        for k in run.vision_steps[1:]:
            prior = estimates[k - 1]
            y_prior = prior.position + T * prior.velocity + 0.5 * T * T * run.acceleration[k - 1]
            P_prior = time_update(np.zeros(2), prior.covariance, 0.0, T, ACCEL_STD**2)[1]
            z = run.vision[run.vision_steps == k][0]
            nis.append((z - y_prior) ** 2 / (P_prior[0, 0] + VISION_STD**2))
    # ensemble NEES at each check time: sum over runs ~ chi2(2 runs)
    low, high = stats.chi2.ppf([0.0005, 0.9995], 2 * runs) / runs
    mean_nees = nees.mean(axis=0)
    assert np.all((mean_nees > low) & (mean_nees < high)), (low, high, mean_nees)
    assert 1.85 < nees.mean() < 2.15
    nis = np.asarray(nis)
    low, high = stats.chi2.ppf([0.0005, 0.9995], nis.size) / nis.size
    assert low < nis.mean() < high


def fusion_error_rms(seed, steps=10000):
    """RMS errors of the filter, held vision and double integration on one seeded run.

    Returns ``{"filter_y", "held_y", "integrated_y", "filter_ydot", "integrated_ydot"}`` [m, m/s].
    Prints the figures of docs/estimator.md with::

        PYTHONPATH=src/mmam_estimator/test python -c "from test_estimator_filter import
        fusion_error_rms as f; [print(s, f(s)) for s in range(4)]"
    """
    run = simulate(np.random.default_rng(seed), steps, accel_std=ACCEL_STD, vision_std=VISION_STD)
    kalman = MultirateKalman(_config(initial_state=tuple(run.truth[0]), initial_covariance=((1e-8, 0.0), (0.0, 1e-6))))
    estimates = _run(kalman, run)
    estimated = np.array([[e.position, e.velocity] for e in estimates])
    held = np.repeat(run.vision, N)[:steps]  # zero-order hold of the vision samples
    integrated = np.empty((steps, 2))
    x = run.truth[0].copy()  # double integration from the true initial state
    for k in range(steps):
        integrated[k] = x
        x, _ = time_update(x, np.zeros((2, 2)), run.acceleration[k], T, 0.0)

    def rms(error):
        return float(np.sqrt(np.mean(error**2)))

    return {
        "filter_y": rms(estimated[:, 0] - run.truth[:, 0]),
        "held_y": rms(held - run.truth[:, 0]),
        "integrated_y": rms(integrated[:, 0] - run.truth[:, 0]),
        "filter_ydot": rms(estimated[:, 1] - run.truth[:, 1]),
        "integrated_ydot": rms(integrated[:, 1] - run.truth[:, 1]),
    }


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_fusion_beats_vision_alone_and_double_integration(seed):
    # Stated factors (docs/estimator.md; measured over seeds 0-3, 10^4 steps): the filter's
    # position RMS is > 4 times smaller than the held vision's and > 20 times smaller than
    # the double integration's; its velocity RMS > 2 times smaller than the integration's.
    errors = fusion_error_rms(seed)
    assert errors["filter_y"] * 4.0 < errors["held_y"]
    assert errors["filter_y"] * 20.0 < errors["integrated_y"]
    assert errors["filter_ydot"] * 2.0 < errors["integrated_ydot"]
    steady = periodic_steady_state(N, T, ACCEL_STD**2, VISION_STD**2).as_dict()
    assert 0.7 * steady["std_y_post_m"] < errors["filter_y"] < 1.3 * steady["std_y_prior_m"]


def _steady_filter(**changes):
    kalman = MultirateKalman(_config(**changes))
    for k in range(N * 100):
        if k % N == 0:
            kalman.vision_update(k * T_NS, 0.0)
        kalman.accel_update(k * T_NS, 0.0)
    return kalman, N * 100


def test_gate_rejects_a_ten_sigma_outlier_and_accepts_normal_samples():
    kalman, k = _steady_filter()
    for j in range(k, k + N):
        before = kalman.accel_update(j * T_NS, 0.0)
    after_prior = kalman.accel_update((k + N) * T_NS, 0.0)
    S = after_prior.covariance[0, 0] + VISION_STD**2
    result = kalman.vision_update((k + N) * T_NS, after_prior.position + 10.0 * math.sqrt(S))
    assert result.status == "gated" and result.nis == pytest.approx(100.0, rel=1e-12)
    assert result.replayed_steps == 1
    unchanged = kalman.estimate()
    assert unchanged.position == after_prior.position and not unchanged.vision_updated
    np.testing.assert_array_equal(unchanged.covariance, after_prior.covariance)
    assert before.t_ns < after_prior.t_ns
    assert kalman.gate_statistics().gated == 1

    rng = np.random.default_rng(5)
    run = simulate(rng, 30000, accel_std=ACCEL_STD, vision_std=VISION_STD)
    kalman = MultirateKalman(_config(initial_state=tuple(run.truth[0]), initial_covariance=((1e-8, 0.0), (0.0, 1e-6))))
    _run(kalman, run)
    gate = kalman.gate_statistics()
    assert gate.fused + gate.gated == run.vision.size
    assert gate.gated <= 2  # P(chi2_1 > 16) = 6.3e-5 per sample: about 0.13 expected
    assert 0.9 < gate.mean_nis_fused < 1.1


def test_repeated_outliers_are_forced_in_after_the_limit():
    kalman, k = _steady_filter(max_consecutive_gated=3)
    jump = 0.05  # the landmark really moved 5 cm (e.g. a re-mounted camera)
    statuses = []
    for j in range(k, k + 8 * N):
        if j % N == 0:
            result = kalman.vision_update(j * T_NS, jump)
        estimate = kalman.accel_update(j * T_NS, 0.0)
        if j % N == 0:
            statuses.append(kalman.gate_statistics())
    gate = kalman.gate_statistics()
    assert gate.gated == 3 and gate.forced == 1
    assert result.status == "pending"
    assert abs(estimate.position - jump) < 3 * math.sqrt(estimate.covariance[0, 0])
    assert statuses[3].forced == 1 and statuses[4].gated == 3


def test_late_vision_gives_the_in_order_result():
    rng = np.random.default_rng(8)
    run = simulate(rng, 1500, accel_std=ACCEL_STD, vision_std=VISION_STD)
    in_order = _run(MultirateKalman(_config()), run)
    late_filter = MultirateKalman(_config())
    delay = 4
    late = _run(late_filter, run, vision_delay_steps=delay)
    vision_steps = set(run.vision_steps.tolist())
    for k in range(run.t_ns.size):
        arrived_late = (k - delay) in vision_steps
        if arrived_late or any(k - d in vision_steps for d in range(delay)):
            # published before the late sample arrived: it differs (that sample is missing)
            continue
        np.testing.assert_allclose(late[k].position, in_order[k].position, rtol=1e-10, atol=1e-15)
        np.testing.assert_allclose(late[k].covariance, in_order[k].covariance, rtol=1e-10)
    # the estimate right after each late arrival equals the in-order one
    np.testing.assert_allclose(late_filter.estimate().position, in_order[-1].position, rtol=1e-10)
    # every sample was late, the one at the start stamp too (re-run from the initial state)
    assert late_filter.events["replays"] == run.vision_steps.size
    assert late_filter.events["replayed_steps"] == run.vision_steps.size * (delay + 1)
    assert late_filter.rejected["vision_too_late"] == 0


def test_late_vision_arriving_after_estimates_changes_them_and_too_late_is_rejected():
    kalman, k = _steady_filter(max_latency_s=0.02)
    for j in range(k, k + 5):
        kalman.accel_update(j * T_NS, 0.0)
    before = kalman.estimate()
    result = kalman.vision_update((k + 1) * T_NS, 0.0004)
    assert result.status == "fused" and result.replayed_steps == 4
    after = kalman.estimate()
    assert after.position > before.position and after.covariance[0, 0] < before.covariance[0, 0]
    assert not after.vision_updated  # the update happened at step k + 1, not at the newest one
    assert after.time_since_vision_s == pytest.approx(3 * T)
    result = kalman.vision_update((k + 4 - 11) * T_NS, 0.0)  # 22 ms old > 20 ms
    assert result.status == "rejected" and result.reason == "vision_too_late"
    assert kalman.rejected["vision_too_late"] == 1
    result = kalman.vision_update((k + 1) * T_NS, 0.0)
    assert result.reason == "vision_duplicate"


def test_off_grid_exposure_is_continuous_with_on_grid_ones():
    def final_after(t_e_ns):
        kalman, k = _steady_filter()
        kalman.vision_update((k + 2) * T_NS + t_e_ns, 0.001)
        for j in range(k, k + 6):
            kalman.accel_update(j * T_NS, 0.3)
        return kalman.estimate()

    on_grid = final_after(0)
    just_after = final_after(1)  # fused in the next step, by the split (augmented) path
    just_before = final_after(-1)
    for other in (just_after, just_before):
        np.testing.assert_allclose(other.position, on_grid.position, rtol=1e-6)
        np.testing.assert_allclose(other.velocity, on_grid.velocity, rtol=1e-5)
        np.testing.assert_allclose(other.covariance, on_grid.covariance, rtol=1e-5)
    mid = final_after(T_NS // 2)
    assert mid.position != on_grid.position


def test_dropout_grows_covariance_and_sets_the_flag():
    kalman, k = _steady_filter(dropout_after_s=0.1)
    variances, flags = [], []
    for j in range(k, k + 500):
        if j % N == 0:
            assert kalman.vision_update(j * T_NS, 0.0, valid=False).status == "invalid"
        estimate = kalman.accel_update(j * T_NS, 0.0)
        variances.append(estimate.covariance[0, 0])
        flags.append(estimate.vision_dropout)
        _assert_covariance_ok(estimate.covariance)
    assert np.all(np.diff(variances) > 0)
    last_fused = (k - N) * T_NS if (k - 1) % N else k * T_NS
    first_flag = flags.index(True)
    assert (k + first_flag) * T_NS - last_fused > 0.1e9 >= (k + first_flag - 1) * T_NS - last_fused
    assert all(flags[first_flag:])
    assert kalman.events["vision_invalid"] == sum(1 for j in range(k, k + 500) if j % N == 0)
    j = k + 500 + (-(k + 500)) % N
    kalman.vision_update(j * T_NS, 0.0)
    for i in range(k + 500, j + 1):
        estimate = kalman.accel_update(i * T_NS, 0.0)
    assert estimate.vision_updated and not estimate.vision_dropout and estimate.time_since_vision_s == 0.0
    assert estimate.covariance[0, 0] < variances[-1]


def test_accel_gap_restarts_with_wider_covariance():
    kalman, k = _steady_filter()
    before = kalman.estimate()
    estimate = kalman.accel_update(k * T_NS + 2_000_000_000, 0.0)
    assert kalman.events["accel_gap_resets"] == 1
    assert estimate.covariance[0, 0] == pytest.approx(before.covariance[0, 0] + 1e-4)
    assert estimate.position == before.position


def test_bad_input_sweep_keeps_the_state_finite_and_counts_every_reason():
    rng = np.random.default_rng(99)
    kalman = MultirateKalman(_config())
    expected = dict.fromkeys(REJECT_REASONS, 0)
    events = dict.fromkeys(EVENT_NAMES, 0)
    last = 0
    kalman.accel_update(0, 0.0)
    events["accel_samples"] += 1
    for j in range(1, 200):
        last = j * T_NS
        kalman.accel_update(last, 0.0)
        events["accel_samples"] += 1
    vision_stamps = set()
    last_vision = None
    kinds = ["accel_ok", "accel_nan", "accel_inf", "accel_huge", "accel_repeat", "accel_back", "accel_size",
             "accel_float_stamp", "vision_ok", "vision_nan", "vision_invalid", "vision_dup", "vision_late",
             "vision_early", "vision_size", "vision_bool"]
    for _ in range(10_000):
        kind = kinds[rng.integers(len(kinds))]
        estimate_position = kalman.estimate().position
        if kind.startswith("accel"):
            t, value, reason = last + T_NS * int(rng.integers(1, 4)), float(rng.normal()), None
            if kind == "accel_nan":
                value, reason = math.nan, "accel_nonfinite"
            elif kind == "accel_inf":
                value, reason = -math.inf, "accel_nonfinite"
            elif kind == "accel_huge":
                value, reason = 1e6, "accel_out_of_range"
            elif kind == "accel_size":
                value, reason = [1.0, 2.0], "accel_wrong_size"
            elif kind == "accel_repeat":
                t, reason = last, "accel_repeated_stamp"
            elif kind == "accel_back":
                t, reason = last - T_NS * int(rng.integers(1, 6)), "accel_backwards_stamp"
            elif kind == "accel_float_stamp":
                t, reason = float(last + T_NS), "accel_bad_stamp"
            estimate = kalman.accel_update(t, value)
            assert estimate.rejected == reason
            steps = reason is None or reason in ("accel_nonfinite", "accel_out_of_range", "accel_wrong_size")
            assert estimate.stepped == steps
            if steps:
                last = t
                events["accel_samples"] += 1
        else:
            events["vision_samples"] += 1
            t = last - T_NS * int(rng.integers(0, 6)) + int(rng.integers(1, 1000))
            position, valid, reason = estimate_position + VISION_STD * rng.normal(), True, None
            if kind == "vision_nan":
                position, reason = math.nan, "vision_nonfinite"
            elif kind == "vision_size":
                position, reason = np.zeros(3), "vision_wrong_size"
            elif kind == "vision_bool":
                position, reason = True, "vision_wrong_size"
            elif kind == "vision_invalid":
                valid = False
                events["vision_invalid"] += 1
            elif kind == "vision_dup":
                if last_vision is None or last_vision < last - 10 * T_NS:
                    events["vision_samples"] -= 1
                    continue
                t, reason = last_vision, "vision_duplicate"
            elif kind == "vision_late":
                t, reason = last - 200_000_000, "vision_too_late"
            elif kind == "vision_early":
                t, reason = last + 1_000_000_000, "vision_too_early"
            elif t in vision_stamps:
                events["vision_samples"] -= 1
                continue
            result = kalman.vision_update(t, position, valid)
            assert result.reason == reason
            if kind == "vision_ok":
                vision_stamps.add(t)
                last_vision = t
                assert result.status in ("fused", "gated", "forced", "pending")
        if reason is not None:
            expected[reason] += 1
        estimate = kalman.estimate()
        assert math.isfinite(estimate.position) and math.isfinite(estimate.velocity)
        _assert_covariance_ok(estimate.covariance)
    assert kalman.rejected == expected
    assert expected["numerical"] == 0 and min(v for k, v in expected.items() if k not in (
        "numerical", "vision_before_start", "vision_bad_stamp", "vision_out_of_range")) > 100
    for name in ("accel_samples", "vision_samples", "vision_invalid"):
        assert kalman.events[name] == events[name], name


def test_bad_stamp_before_start_and_vision_before_start():
    kalman = MultirateKalman(_config())
    estimate = kalman.accel_update("soon", 1.0)
    assert not estimate.stepped and estimate.rejected == "accel_bad_stamp"
    with pytest.raises(RuntimeError, match="no accelerometer sample"):
        kalman.estimate()
    assert kalman.vision_update(5 * T_NS, 0.01).status == "pending"
    assert kalman.vision_update(10 * T_NS, 0.01).status == "pending"
    assert kalman.vision_update(1.5, 0.01).reason == "vision_bad_stamp"
    kalman.accel_update(10 * T_NS, 0.0)
    assert kalman.rejected["vision_before_start"] == 1
    assert kalman.estimate().vision_updated  # the one exposed at the first stamp is fused
    assert kalman.vision_update(3 * T_NS, 0.0).reason == "vision_before_start"
    assert kalman.vision_update(0, 1e3).reason == "vision_out_of_range"
    assert kalman.vision_update(11 * T_NS, 0.0, valid=np.array([True, False])).reason == "vision_wrong_size"


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"accel_noise_var": 0.0}, "accel_noise_var: value 0.0 must be > 0"),
        ({"vision_noise_var": -1.0}, "vision_noise_var: value -1.0 must be > 0"),
        ({"period_s": math.nan}, "period_s: value nan is not finite"),
        ({"gate_threshold": 0}, "gate_threshold: value 0 must be > 0"),
        ({"max_latency_s": -0.1}, "max_latency_s: value -0.1 must be >= 0"),
        ({"max_latency_s": 1.0}, r"history_length: value 256 must be >= 502"),
        ({"history_length": 2.5}, "history_length: expected an integer"),
        ({"vision_every": 0}, "vision_every: value 0 must be >= 1"),
        ({"max_accel_gap_s": 0.001}, "max_accel_gap_s: value 0.001 must be > period_s"),
        ({"dropout_after_s": "1"}, "dropout_after_s: expected a number"),
        ({"initial_state": (0.0,)}, "initial_state: expected"),
        ({"initial_covariance": ((1.0, 2.0), (2.0, 1.0))}, "initial_covariance: must be positive definite"),
        ({"initial_covariance": ((1.0, 0.1), (0.0, 1.0))}, "initial_covariance: must be symmetric"),
        ({"initial_covariance": ((1.0, 0.0), (0.0, math.inf))}, "initial_covariance: has non-finite"),
    ],
)
def test_config_validation_names_the_field(changes, match):
    base = dict(accel_noise_var=1e-3, vision_noise_var=1e-6)
    base.update(changes)
    with pytest.raises(ParameterError, match=match):
        MultirateKalman(KalmanConfig(**base))


def test_config_from_std_and_type_check():
    config = validate_kalman_config(KalmanConfig.from_std(0.1, 0.002))
    assert config.accel_noise_var == pytest.approx(0.01) and config.vision_noise_var == pytest.approx(4e-6)
    with pytest.raises(ParameterError, match="accel_noise_std: value nan is not finite"):
        KalmanConfig.from_std(math.nan, 0.1)
    with pytest.raises(ParameterError, match="config: expected a KalmanConfig"):
        validate_kalman_config({"accel_noise_var": 1.0})


def test_vision_backlog_before_the_first_accel_sample_is_bounded():
    kalman = MultirateKalman(_config(history_length=64))
    for j in range(100):
        kalman.vision_update((1000 + j) * T_NS, 0.0)
    assert kalman.rejected["vision_before_start"] == 36
    assert kalman.vision_update(999 * T_NS, 0.0).reason == "vision_before_start"
    kalman.accel_update(1099 * T_NS, 0.0)
    assert kalman.rejected["vision_before_start"] == 37 + 63  # the 63 older than the first stamp
    assert kalman.estimate().vision_updated


def test_first_vision_sample_is_not_gated_even_far_from_the_initial_guess():
    kalman = MultirateKalman(_config())  # y_0 = 0 +/- 1 cm
    kalman.accel_update(0, 0.0)
    result = kalman.vision_update(0, 0.25)  # the tip is 25 cm away: NIS = 625
    assert result.status == "fused" and result.nis > 600
    assert kalman.estimate().position == pytest.approx(0.25 * 1e-4 / (1e-4 + VISION_STD**2), rel=1e-12)
    for k in range(1, N + 1):
        kalman.accel_update(k * T_NS, 0.0)
    assert kalman.vision_update(N * T_NS, 0.25 + 0.05).status == "gated"  # the next 5 cm jump is
