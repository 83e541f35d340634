"""Device clock -> ROS time: offset and drift from the arrival times. Pure.

Each sensor frame carries the device clock at its sample instant, ``d``; the host notes the
ROS time it arrived, ``a``. With the device clock running at ``1 + rho`` of ROS time and an
offset, ``a = d + offset + rho (d - d_ref) + delay``, where ``delay >= delay_min`` is the
transport and scheduling latency (jitter only ever adds). The minimum-delay filter keeps,
in each block of ``block`` frames, the one with the smallest ``a - d`` (the least-delayed
frame), and fits a straight line ``a - d = offset + rho (d - d_ref)`` to the last
``blocks`` block minima by least squares. The mapped stamp is then

    t_ros(d) = d + offset + rho (d - d_ref),

which is the sample instant in ROS time *plus* ``delay_min`` (one-way latency is not
observable from one direction; a round trip would be needed: docs/hardware_protocol.md).
Until the first block is complete the running minimum of ``a - d`` is the offset (rho = 0).
Stamps are made strictly increasing (a fit update never moves a stamp back).

Once the first block is fitted, the offset the stamps use follows the fit at a bounded rate,
:data:`MAX_SLEW`, as ntpd slews a clock: a refit never steps the stamps. Why: on a loaded
host a lag that lasts a whole block raises that block's minimum (every frame of it waited), and
the fit then jumps by the lag, tens of milliseconds. Stepped stamps would lead the streams'
time rule by more than its bound (5 periods), and the graph would drop good samples until it
re-synchronised. A real drift (crystals: within +-100 ppm each) is far inside the slew bound.
"""

from __future__ import annotations

import dataclasses
from collections import deque

from mmam_bridge.errors import BridgeError

__all__ = ["ClockMapper", "ClockEstimate", "MAX_SLEW"]

MAX_SLEW = 500e-6
"""Fastest change of the stamps' offset once fitted: 500 ppm of device time (ntpd's slew limit;
two crystals' relative drift is within 200 ppm, so the fit is still followed)."""


@dataclasses.dataclass(frozen=True)
class ClockEstimate:
    """The current mapping (reported on /diagnostics).

    Attributes
    ----------
    offset_ns : float
        ROS time minus device time at ``reference_ns``, minimum delay included [ns].
    drift_ppm : float
        Device clock rate error rho [parts per million] (positive: the device clock is slow).
    reference_ns : int
        Device time d_ref of the fit [ns].
    points : int
        Block minima in the fit (0: running minimum only).
    jitter_ns : float
        Mean arrival delay above the fitted minimum of the last block [ns].
    """

    offset_ns: float
    drift_ppm: float
    reference_ns: int
    points: int
    jitter_ns: float


class ClockMapper:
    """Minimum-delay filter and running linear fit (module docstring).

    Parameters
    ----------
    block : int
        Frames per block (250 = 0.5 s at 2 ms).
    blocks : int
        Block minima kept in the fit (20 = the last 10 s at 2 ms).
    """

    def __init__(self, block: int = 250, blocks: int = 20) -> None:
        for name, value, low in (("block", block, 1), ("blocks", blocks, 2)):
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise BridgeError(f"{name}: expected an integer >= {low}, got {value!r}")
        self.block = block
        self._blocks = blocks
        self._last_stamp: int | None = None
        self._forget_fit()

    def _forget_fit(self) -> None:
        self._points: deque[tuple[int, int]] = deque(maxlen=self._blocks)
        self._block_min: tuple[int, int] | None = None
        self._block_sum = 0.0
        self._block_n = 0
        self._running_min: int | None = None
        self._reference: int | None = None
        self._offset = 0.0
        self._rho = 0.0
        self._jitter = 0.0
        self._applied: tuple[int, float] | None = None  # (device time, offset used) of the last stamp

    def restart(self) -> None:
        """Forget the fit: the device's clock restarted (a new sequence stream). Stamps stay
        strictly increasing across the restart (the last stamp is kept)."""
        self._forget_fit()

    def observe(self, device_ns: int, arrival_ns: int) -> None:
        """Record one frame's device time and arrival time (ROS) [ns]."""
        delta = int(arrival_ns) - int(device_ns)
        if self._reference is None:
            self._reference = int(device_ns)
        if self._running_min is None or delta < self._running_min:
            self._running_min = delta
        if self._block_min is None or delta < self._block_min[1]:
            self._block_min = (int(device_ns), delta)
        self._block_sum += delta - self._predicted_delta(int(device_ns))
        self._block_n += 1
        if self._block_n >= self.block:
            self._points.append(self._block_min)
            self._jitter = self._block_sum / self._block_n
            self._block_min, self._block_sum, self._block_n = None, 0.0, 0
            self._fit()

    def _predicted_delta(self, device_ns: int) -> float:
        if not self._points:
            return float(self._running_min if self._running_min is not None else 0)
        assert self._reference is not None
        return self._offset + self._rho * (device_ns - self._reference)

    def _fit(self) -> None:
        assert self._reference is not None
        if len(self._points) == 1:
            self._offset, self._rho = float(self._points[0][1]), 0.0
            self._reference = self._points[0][0]
            return
        xs = [float(d - self._points[-1][0]) for d, _ in self._points]
        ys = [float(v) for _, v in self._points]
        n = len(xs)
        mx, my = sum(xs) / n, sum(ys) / n
        sxx = sum((x - mx) ** 2 for x in xs)
        rho = sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sxx if sxx > 0 else 0.0
        # Reference at the newest point: the offset there is what stamps use next.
        self._reference = self._points[-1][0]
        self._rho = rho
        self._offset = my - rho * mx

    @property
    def ready(self) -> bool:
        """At least one frame observed."""
        return self._running_min is not None

    def estimate(self) -> ClockEstimate:
        """The current offset and drift."""
        offset = self._offset if self._points else float(self._running_min or 0)
        return ClockEstimate(offset, self._rho * 1e6, int(self._reference or 0), len(self._points), self._jitter)

    def to_ros(self, device_ns: int) -> int:
        """ROS time [ns] of device time ``device_ns`` (strictly increasing over calls).

        Raises
        ------
        BridgeError
            Before the first :meth:`observe`.
        """
        if not self.ready:
            raise BridgeError("to_ros: no frame observed yet")
        delta = self._slewed_delta(int(device_ns))
        if self._points:
            self._applied = (int(device_ns), delta)
        stamp = int(device_ns) + int(round(delta))
        if self._last_stamp is not None and stamp <= self._last_stamp:
            stamp = self._last_stamp + 1
        self._last_stamp = stamp
        return stamp

    def map_only(self, device_ns: int) -> int:
        """ROS time of ``device_ns`` without the monotonic guard (a vision exposure in the past),
        with the offset the stamps use (slew-limited, module docstring)."""
        if not self.ready:
            raise BridgeError("map_only: no frame observed yet")
        return int(device_ns) + int(round(self._slewed_delta(int(device_ns))))

    def _slewed_delta(self, device_ns: int) -> float:
        """The fitted offset at ``device_ns``, moved from the last stamp's offset by at most
        :data:`MAX_SLEW` times the device time between them."""
        target = self._predicted_delta(device_ns)
        if self._applied is None:
            return target
        at, applied = self._applied
        step = MAX_SLEW * abs(device_ns - at)
        return min(max(target, applied - step), applied + step)
