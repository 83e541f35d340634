"""Seeded network faults for the rig emulator: loss, corruption, duplication, reordering,
delay and jitter. Pure (numpy's Generator).

Each frame gets at most one of the exclusive faults, drawn in this order with these
probabilities: lost, corrupted (one random bit flipped: always dropped by the decoder, never
a valid frame; bad CRC, or bad magic / version / kind when the bit is in the header),
duplicated (sent twice), reordered (held back and sent after the next frame that goes out
intact). Then its send time is ``t + delay + U(0, jitter)``, made non-decreasing (jitter
keeps the order; reordering is the one fault that changes it), so the receiver's counts
equal the injected ones exactly: lost = lost + corrupted, late = reordered, duplicate =
duplicated, dropped = corrupted.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from mmam_bridge.errors import BridgeError

__all__ = ["FaultConfig", "FaultInjector"]


@dataclasses.dataclass(frozen=True)
class FaultConfig:
    """Probabilities [0, 1) per frame and delays [s] (module docstring)."""

    loss: float = 0.0
    corrupt: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    delay_s: float = 0.0
    jitter_s: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        total = 0.0
        for name in ("loss", "corrupt", "duplicate", "reorder"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= value < 1.0:
                raise BridgeError(f"{name}: expected a probability in [0, 1), got {value!r}")
            total += value
        if total >= 1.0:
            raise BridgeError(f"loss + corrupt + duplicate + reorder: must be < 1, got {total}")
        for name in ("delay_s", "jitter_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                    or not 0.0 <= value <= 1.0:
                raise BridgeError(f"{name}: expected a time in [0, 1] s, got {value!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise BridgeError(f"seed: expected an integer >= 0, got {self.seed!r}")

    @property
    def any(self) -> bool:
        return any((self.loss, self.corrupt, self.duplicate, self.reorder, self.delay_s, self.jitter_s))


class FaultInjector:
    """Apply :class:`FaultConfig` to a stream of frames (module docstring).

    :meth:`push` takes one encoded frame and its due time and returns the datagrams to send
    now-or-later as ``(send_time_ns, bytes)``, in send order.
    """

    def __init__(self, config: FaultConfig) -> None:
        self.config = config
        self._rng = np.random.default_rng(config.seed)
        self._held: bytes | None = None
        self._last_send_ns = -(2**63)
        self.injected = {"frames": 0, "lost": 0, "corrupted": 0, "duplicated": 0, "reordered": 0}

    @property
    def held(self) -> int:
        """1 while a reordered frame waits for the next intact one (never sent if the stream ends)."""
        return 0 if self._held is None else 1

    def _send_time(self, t_ns: int) -> int:
        c = self.config
        extra = c.delay_s + (c.jitter_s * float(self._rng.random()) if c.jitter_s > 0 else 0.0)
        send = max(t_ns + int(round(extra * 1e9)), self._last_send_ns)
        self._last_send_ns = send
        return send

    def push(self, data: bytes, t_ns: int) -> list[tuple[int, bytes]]:
        """The datagrams that result from frame ``data`` due at ``t_ns`` [ns]."""
        c = self.config
        self.injected["frames"] += 1
        u = float(self._rng.random())
        out: list[bytes] = []
        intact = True
        if u < c.loss:
            self.injected["lost"] += 1
        elif u < c.loss + c.corrupt:
            self.injected["corrupted"] += 1
            intact = False
            bit = int(self._rng.integers(0, 8 * len(data)))
            flipped = bytearray(data)
            flipped[bit // 8] ^= 1 << (bit % 8)
            out.append(bytes(flipped))
        elif u < c.loss + c.corrupt + c.duplicate:
            self.injected["duplicated"] += 1
            out += [data, data]
        elif u < c.loss + c.corrupt + c.duplicate + c.reorder and self._held is None:
            self.injected["reordered"] += 1
            self._held = data
            return []
        else:
            out.append(data)
        if self._held is not None and out and intact:
            # The held frame goes right after the next frame that arrives intact (so the
            # receiver has seen a higher number: it is late, not new).
            out.insert(1, self._held)
            self._held = None
        return [(self._send_time(t_ns), d) for d in out]
