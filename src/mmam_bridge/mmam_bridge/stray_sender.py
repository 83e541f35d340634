"""Foreign datagrams at a rate, for the network-trust tests: what a stranger on the host can
send to the bridge's ports. No rclpy.

:func:`send_strays` sends, from its own socket (so from a port that is not the device's), a
seeded mix to one loopback address: sensor frames built with the project's own protocol that
claim the device's next sequence numbers with other values, frames with a sequence number 2^31
ahead, and random datagrams. It is bounded in count and time and refuses any address outside
127.0.0.0/8: a test's traffic stays on this machine.
"""

from __future__ import annotations

import dataclasses
import ipaddress
import socket
import time

import numpy as np

from mmam_bridge.errors import BridgeError
from mmam_bridge.protocol import SensorFrame, encode

__all__ = ["StraySummary", "send_strays", "MAX_STRAY_DATAGRAMS"]

MAX_STRAY_DATAGRAMS = 1_000_000
"""Most datagrams one call sends (at 5 kHz: 200 s)."""


@dataclasses.dataclass
class StraySummary:
    """What :func:`send_strays` sent, by kind, and from which port."""

    forged_next: int = 0
    far_jump: int = 0
    random: int = 0
    send_errors: int = 0
    source_port: int = 0

    @property
    def total(self) -> int:
        return self.forged_next + self.far_jump + self.random


def send_strays(target: tuple[str, int], rate_hz: float, duration_s: float, seed: int = 0,
                first_seq: int = 0, period_ns: int = 2_000_000) -> StraySummary:
    """Send foreign datagrams to ``target`` at ``rate_hz`` for ``duration_s`` (module docstring).

    Parameters
    ----------
    target : (str, int)
        A loopback address and port (the bridge's sensor port).
    rate_hz : float
        Datagrams per second (1 to 50 000).
    duration_s : float
        How long [s] (at most ``MAX_STRAY_DATAGRAMS / rate_hz``).
    seed : int
        Seed of the mix.
    first_seq : int
        The sequence number the forged "next" frames start from (the device's, if known).
    period_ns : int
        The device period the forged frames' clock follows [ns].

    Raises
    ------
    BridgeError
        For an address outside 127.0.0.0/8, or a rate or duration out of range.
    """
    address, port = target
    try:
        loopback = ipaddress.IPv4Address(address) in ipaddress.IPv4Network("127.0.0.0/8")
    except ValueError:
        loopback = False
    if not loopback:
        raise BridgeError(f"target: {address!r} is not a loopback address (127.0.0.0/8)")
    if not (1.0 <= rate_hz <= 50_000.0):
        raise BridgeError(f"rate_hz: expected 1 to 50000, got {rate_hz!r}")
    count = int(round(rate_hz * duration_s))
    if not (0 < count <= MAX_STRAY_DATAGRAMS):
        raise BridgeError(f"duration_s: {duration_s!r} s at {rate_hz} Hz is {count} datagrams; 1 to "
                          f"{MAX_STRAY_DATAGRAMS} allowed")
    rng = np.random.default_rng(seed)
    summary = StraySummary()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind(("127.0.0.1", 0))
        summary.source_port = int(sock.getsockname()[1])
        start = time.monotonic_ns()
        interval_ns = 1e9 / rate_hz
        for i in range(count):
            kind = int(rng.integers(0, 3))
            # The device's next number at this moment (it counts one per period).
            seq = (first_seq + int(i * interval_ns) // period_ns + 1) % 2**32
            if kind == 0:
                data = encode(SensorFrame(seq, seq * period_ns, 1.0, 3.0, 123, 0))
                summary.forged_next += 1
            elif kind == 1:
                data = encode(SensorFrame((seq + 2**31) % 2**32, 0, 0.0, 0.0, 0, 0))
                summary.far_jump += 1
            else:
                data = rng.integers(0, 256, int(rng.integers(1, 64)), dtype=np.uint8).tobytes()
                summary.random += 1
            try:
                sock.sendto(data, (address, int(port)))
            except OSError:
                summary.send_errors += 1
            due = start + int((i + 1) * interval_ns)
            wait = due - time.monotonic_ns()
            if wait > 0:
                time.sleep(wait / 1e9)
    finally:
        sock.close()
    return summary
