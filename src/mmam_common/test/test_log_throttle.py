"""ThrottledLog: one line per call site and period, the held-back lines counted."""

import pytest

from mmam_common.ros.log_throttle import ThrottledLog


class _Logger:
    def __init__(self):
        self.lines = []

    def warning(self, text):
        self.lines.append(("warning", text))

    def error(self, text):
        self.lines.append(("error", text))


def _log_from_two_sites(log, n):
    for i in range(n):
        log("warning", f"a {i}")
        log("error", f"b {i}", 5.0)


def test_one_line_per_call_site_and_period_with_the_held_back_count():
    now = [0]
    logger = _Logger()
    log = ThrottledLog(logger, clock_ns=lambda: now[0])
    _log_from_two_sites(log, 4)  # t = 0: the first of each site goes out, 3 of each held
    assert logger.lines == [("warning", "a 0"), ("error", "b 0")]
    now[0] = 1_000_000_000  # 1 s: site a (1 s) is due again, site b (5 s) is not
    _log_from_two_sites(log, 1)
    assert logger.lines[2:] == [("warning", "a 0 (3 more from here since the last)")]
    now[0] = 5_000_000_000
    _log_from_two_sites(log, 1)
    assert logger.lines[3:] == [("warning", "a 0"), ("error", "b 0 (4 more from here since the last)")]


def test_bad_level_and_period_are_refused():
    log = ThrottledLog(_Logger())
    with pytest.raises(ValueError, match="level: 'loud'"):
        log("loud", "x")
    with pytest.raises(ValueError, match="period_s: must be > 0"):
        log("warning", "x", 0.0)


def test_levels_can_mix_on_an_rclpy_logger():
    # rclpy refuses one call site with two severities: each level has its own call site.
    import rclpy.logging

    log = ThrottledLog(rclpy.logging.get_logger("test_log_throttle"))
    assert log("warning", "first")
    assert log("error", "second")
