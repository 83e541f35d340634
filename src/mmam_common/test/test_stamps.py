import pytest

from mmam_common.rig.stamps import ns_to_s, ns_to_sec_nsec, s_to_ns, set_stamp, stamp_to_ns


class _Stamp:
    sec = 0
    nanosec = 0


def test_round_trip_without_drift():
    stamp = _Stamp()
    for k in range(0, 10_000_000, 997):
        t_ns = k * 2_000_000
        set_stamp(stamp, t_ns)
        assert stamp_to_ns(stamp) == t_ns
    assert ns_to_sec_nsec(3_002_000_000) == (3, 2_000_000)
    assert s_to_ns(0.002) == 2_000_000
    assert ns_to_s(2_000_000) == pytest.approx(0.002)


def test_negative_time_rejected():
    with pytest.raises(ValueError, match="negative"):
        ns_to_sec_nsec(-1)
