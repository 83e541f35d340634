"""The time rule (mmam_common.rig.time_rule) and the plausibility limits (mmam_common.rig.plausibility)."""

from __future__ import annotations

import math

import pytest
import yaml

from mmam_common.rig.params import default_rig_file, load_rig_parameters
from mmam_common.rig.plausibility import limits_from_document, load_input_limits
from mmam_common.rig.time_rule import (
    MAX_AHEAD_PERIODS,
    RESYNC_SAMPLES,
    ClockVerdict,
    StampRule,
    TimeVerdict,
    clock_verdict,
)
from mmam_common.rig.units import INCH_M, STANDARD_GRAVITY_MPS2
from mmam_common.rig.validation import ParameterError

T = 2_000_000


def test_grid_stamps_are_accepted_and_repeats_named():
    rule = StampRule(T)
    assert [rule.check(k * T) for k in range(3)] == [TimeVerdict.NEW] * 3
    assert rule.check(2 * T) is TimeVerdict.REPEAT and rule.now_ns == 2 * T
    # A gap of up to MAX_AHEAD_PERIODS periods (samples lost) is accepted.
    assert rule.check((2 + MAX_AHEAD_PERIODS) * T) is TimeVerdict.NEW


def test_one_far_ahead_stamp_is_rejected_and_never_moves_now():
    rule = StampRule(T)
    rule.check(600 * T)
    assert rule.check(600 * T + 100 * 10**9) is TimeVerdict.AHEAD  # 100 s ahead
    assert rule.now_ns == 600 * T
    assert [rule.check((601 + k) * T) for k in range(5)] == [TimeVerdict.NEW] * 5
    assert rule.counts["ahead"] == 1 and rule.rejected == 1


def test_bound_is_exactly_max_ahead_periods():
    rule = StampRule(T)
    rule.check(0)
    assert rule.check(MAX_AHEAD_PERIODS * T + 1) is TimeVerdict.AHEAD
    assert rule.check(MAX_AHEAD_PERIODS * T) is TimeVerdict.NEW


@pytest.mark.parametrize("stamp, verdict", [(-1, TimeVerdict.NEGATIVE), (5 * T, TimeVerdict.OLD)])
def test_negative_and_backwards_stamps_are_rejected(stamp, verdict):
    rule = StampRule(T)
    rule.check(10 * T)
    assert rule.check(stamp) is verdict and rule.now_ns == 10 * T


def test_a_stream_that_really_jumped_is_resynchronised_after_consistent_samples():
    rule = StampRule(T)
    rule.check(1000 * T)
    # A restarted plant: back to 0, 1, 2 ... periods.
    verdicts = [rule.check(k * T) for k in range(RESYNC_SAMPLES)]
    assert verdicts == [TimeVerdict.OLD] * (RESYNC_SAMPLES - 1) + [TimeVerdict.RESYNC]
    assert rule.now_ns == (RESYNC_SAMPLES - 1) * T
    assert rule.check(RESYNC_SAMPLES * T) is TimeVerdict.NEW


def test_stray_stamps_that_do_not_agree_never_resynchronise():
    rule = StampRule(T)
    rule.check(0)
    for k in range(10):  # each far ahead, but far from each other
        assert rule.check((k + 1) * 10**10) is TimeVerdict.AHEAD
        assert rule.check((k + 1) * T) is TimeVerdict.NEW
    assert rule.counts["resync"] == 0


def test_first_bad_stamp_is_left_after_resync():
    rule = StampRule(T)
    assert rule.check(100 * 10**9) is TimeVerdict.NEW  # no reference yet
    assert [rule.check(k * T) for k in range(1, 4)][-1] is TimeVerdict.RESYNC


@pytest.mark.parametrize("args, match", [((0,), "period_ns"), ((T, 0), "max_ahead_periods"),
                                         ((T, 5, True), "resync_samples")])
def test_rule_rejects_bad_construction(args, match):
    with pytest.raises(ValueError, match=match):
        StampRule(*args)


def test_clock_rule():
    assert clock_verdict(-1, None) is ClockVerdict.NEGATIVE
    assert clock_verdict(5, 10) is ClockVerdict.RESET
    assert clock_verdict(10, 10) is ClockVerdict.ACCEPTED and clock_verdict(0, None) is ClockVerdict.ACCEPTED


def test_plausibility_limits_from_the_rig_file():
    limits = load_input_limits()
    rig = load_rig_parameters()
    assert limits.stroke == pytest.approx(1.25 * rig.stroke_limit)
    assert limits.slide == pytest.approx(1.25 * 12 * INCH_M)
    assert limits.accel == pytest.approx(1.25 * 50 * STANDARD_GRAVITY_MPS2)
    assert limits.position == pytest.approx(1.25 * 6 * INCH_M)
    a, y = 50 * STANDARD_GRAVITY_MPS2, 6 * INCH_M
    assert limits.velocity == pytest.approx(1.25 * math.sqrt(4 * a * y))
    assert limits.check("stroke", 0.9 * limits.stroke) == ""
    assert "beyond the plausible" in limits.check("stroke", 1e300)
    assert "not finite" in limits.check("accel", math.nan)


@pytest.mark.parametrize("key, entry, match", [
    ("accel_range", None, "accel_range: missing entry sensors.accel_range"),
    ("vision_field", {"value": 0.0, "unit": "in"}, "vision_field: value 0.0 must be > 0"),
    ("limit_margin", {"value": -0.1, "unit": "1"}, "limit_margin: value -0.1 must be >= 0"),
    ("slide_travel", {"value": 1.0, "unit": "furlong"}, "slide_travel: .*furlong"),
])
def test_bad_sensor_entries_are_refused_by_name(key, entry, match):
    document = yaml.safe_load(default_rig_file().read_text(encoding="utf-8"))
    if entry is None:
        del document["sensors"][key]
    else:
        document["sensors"][key] = entry
    with pytest.raises(ParameterError, match=match):
        limits_from_document(document)
