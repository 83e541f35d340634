"""The stamp-order rule of the estimator's inputs (mmam_estimator.ordering), closed form."""

import itertools

import pytest

from mmam_estimator.ordering import AccelInput, StampOrder, VisionInput

T = 2_000_000
N = 15


def _stream(steps, latency_steps=0):
    """Accel samples every T; vision exposed every N T, published with step e + latency."""
    items = []
    for k in range(steps):
        items.append(("accel", AccelInput(k * T, float(k))))
        e = k - latency_steps
        if e >= 0 and e % N == 0:
            items.append(("vision", VisionInput(e * T, float(e), True)))
    return items


def _feed(order, items, now=0):
    out = []
    for kind, sample in items:
        out += order.add_accel(sample, now) if kind == "accel" else order.add_vision(sample, now)
    return out


def _shuffle_within_steps(items, seed):
    """Swap vision and accel of the same plant step in a seeded pattern (their race)."""
    import random

    rng = random.Random(seed)
    out, i = [], 0
    while i < len(items):
        if i + 1 < len(items) and items[i][0] == "accel" and items[i + 1][0] == "vision" and rng.random() < 0.5:
            out += [items[i + 1], items[i]]
            i += 2
        else:
            out.append(items[i])
            i += 1
    return out


@pytest.mark.parametrize("latency_steps", [0, 1, 6])
def test_release_order_is_the_same_whatever_the_arrival_order(latency_steps):
    latency = latency_steps * T
    items = _stream(200, latency_steps)
    reference = _feed(StampOrder(N * T, latency, 10**9), items)
    for seed in range(5):
        order = StampOrder(N * T, latency, 10**9)
        assert _feed(order, _shuffle_within_steps(items, seed)) == reference
        assert order.counts["vision_wait_timeouts"] == 0 and order.held == 0
    # the rule: each vision sample goes out just before the first accel at or after t_e + L
    for a, b in itertools.pairwise(reference):
        if isinstance(a, VisionInput):
            assert isinstance(b, AccelInput) and b.t_ns == a.t_ns + latency


def test_an_accel_sample_waits_only_for_the_vision_due_by_its_stamp():
    order = StampOrder(N * T, 0, 10**9)
    assert order.add_accel(AccelInput(0, 0.0), 0) == []  # exposure 0 is due at t = 0
    assert order.held == 1
    vision = VisionInput(0, 0.1, True)
    assert order.add_vision(vision, 0) == [vision, AccelInput(0, 0.0)]
    released = [order.add_accel(AccelInput(k * T, 0.0), 0) for k in range(1, N)]
    assert all(len(r) == 1 for r in released)  # steps 1..14: nothing due
    assert order.add_accel(AccelInput(N * T, 0.0), 0) == []


def test_a_late_camera_times_out_once_then_counts_as_silent_until_it_speaks():
    order = StampOrder(N * T, 0, wait_timeout_ns=50)
    assert order.add_accel(AccelInput(0, 0.0), now_ns=0) == []
    assert order.poll(now_ns=49) == []
    assert order.poll(now_ns=50) == [AccelInput(0, 0.0)]
    assert order.counts["vision_wait_timeouts"] == 1
    # silent camera: exposure 15 T is skipped without waiting
    out = [order.add_accel(AccelInput(k * T, 0.0), 60) for k in range(1, 2 * N)]
    assert all(len(r) == 1 for r in out) and order.counts["vision_skipped"] == 1
    late = VisionInput(0, 0.2, True)
    assert order.add_vision(late, 70) == [late]  # its step is gone: passed on at once
    assert order.counts["vision_late"] == 1
    # the camera spoke again: the next due exposure is waited for
    assert order.add_accel(AccelInput(2 * N * T, 0.0), 80) == []


def test_bad_construction_is_refused():
    with pytest.raises(ValueError, match="vision_period_ns"):
        StampOrder(0, 0, 1)
    with pytest.raises(ValueError, match="vision_latency_ns"):
        StampOrder(T, -1, 1)
    with pytest.raises(ValueError, match="wait_timeout_ns"):
        StampOrder(T, 0, 0)


def test_a_sample_stamped_far_ahead_skips_the_silent_camera_grid_at_once():
    # Issue 13 (bag fuzz): one accel stamp with a flipped high bit made the release loop step one
    # camera period at a time (2^62 ns ahead: 1.5e11 iterations, a hang of estimate_bag).
    order = StampOrder(N * T, 0, wait_timeout_ns=1)
    assert [s.t_ns for s in order.add_accel(AccelInput(0, 0.0), 0)] == []  # waits for the vision at 0
    assert [s.t_ns for s in order.poll(10)] == [0]  # timed out: the camera is silent
    far = 2**62
    released = order.add_accel(AccelInput(far, 1.0), 10)
    assert [s.t_ns for s in released] == [far]
    assert order.counts["vision_skipped"] == far // (N * T)  # every exposure in (0, far], counted
