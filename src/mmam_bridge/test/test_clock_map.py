"""Device clock -> ROS time: offset and drift from synthetic arrivals (closed form)."""

import numpy as np
import pytest

from mmam_bridge.clock_map import MAX_SLEW, ClockMapper
from mmam_bridge.errors import BridgeError

T_NS = 2_000_000


def _arrivals(rho, offset_ns, delay_min_ns, jitter_ns, n, seed):
    """a = d + offset + rho d + delay_min + Exp(jitter): the model of clock_map's docstring."""
    rng = np.random.default_rng(seed)
    d = np.arange(n, dtype=np.int64) * T_NS + 5_000_000_000
    a = d + offset_ns + np.round(rho * (d - d[0])) + delay_min_ns + np.round(rng.exponential(jitter_ns, n))
    return d, a.astype(np.int64)


@pytest.mark.parametrize(("rho_ppm", "seed"), [(50.0, 1), (-120.0, 2), (0.0, 3)])
def test_drift_and_offset_are_recovered_from_the_minimum_delays(rho_ppm, seed):
    rho = rho_ppm * 1e-6
    offset, delay_min, jitter = 1_700_000_000_000_000_000, 300_000, 500_000
    d, a = _arrivals(rho, offset, delay_min, jitter, 30 * 500, seed)  # 30 s
    mapper = ClockMapper()
    for di, ai in zip(d, a):
        mapper.observe(int(di), int(ai))
    est = mapper.estimate()
    # Bound: each block of 250 frames has its minimum within jitter * ln(250) / 250... of the
    # floor with high probability: P(min > 20 us) = exp(-250 * 20/500) = 4.5e-5 per block.
    # Over the 20-block fit (10 s) a 20 us floor error gives at most 2 ppm of slope.
    assert abs(est.drift_ppm - rho_ppm) < 2.0
    expected_offset_at_ref = offset + delay_min + rho * (est.reference_ns - d[0])
    assert abs(est.offset_ns - expected_offset_at_ref) < 20_000
    # A stamp is the sample instant + delay_min, to the same bound.
    t = int(d[-1])
    true = t + offset + rho * (t - d[0]) + delay_min
    assert abs(mapper.map_only(t) - true) < 20_000
    assert 0.8 * jitter < est.jitter_ns < 1.2 * jitter  # mean delay above the floor = the Exp mean


def test_stamps_increase_strictly_and_before_a_fit_use_the_running_minimum():
    mapper = ClockMapper(block=10, blocks=3)
    with pytest.raises(BridgeError, match="no frame observed"):
        mapper.to_ros(0)
    mapper.observe(0, 1000)
    assert mapper.to_ros(0) == 1000
    mapper.observe(T_NS, T_NS + 400)  # a smaller delay: the offset drops
    assert mapper.estimate().offset_ns == 400
    assert mapper.to_ros(T_NS) == T_NS + 400
    assert mapper.to_ros(T_NS) == T_NS + 401  # never repeats a stamp


def test_bad_sizes_are_refused():
    with pytest.raises(BridgeError, match="blocks"):
        ClockMapper(blocks=1)


def test_a_refit_that_jumps_is_followed_at_the_slew_limit_not_stepped():
    # Two blocks of 10 frames with a 1 ms floor, then a whole block delayed by 80 ms (a host
    # lag): the fit jumps by tens of ms, the stamps may move by at most MAX_SLEW per device ns.
    mapper = ClockMapper(block=10, blocks=3)
    d = 0
    stamps, fitted = [], []
    for k in range(60):
        delay = 80_000_000 if 20 <= k < 30 else 1_000_000
        d = k * T_NS
        mapper.observe(d, d + delay)
        stamps.append(mapper.to_ros(d))
        fitted.append(mapper.estimate().offset_ns)
    assert max(fitted) > 10_000_000  # the fit did jump (a block of 80 ms lag)
    steps = np.diff(stamps)
    # Each step is one period plus at most the slew over it (+1 ns rounding each side).
    assert np.all(np.abs(steps - T_NS) <= MAX_SLEW * T_NS + 2)
    assert np.all(steps > 0)


def test_before_the_first_fit_the_running_minimum_is_not_slew_limited():
    mapper = ClockMapper(block=10, blocks=3)
    mapper.observe(0, 50_000_000)
    assert mapper.to_ros(0) == 50_000_000
    mapper.observe(T_NS, T_NS + 1_000_000)  # the running minimum drops by 49 ms at once
    assert mapper.map_only(T_NS) == T_NS + 1_000_000
