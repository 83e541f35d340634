"""Pseudo-random binary sequences (maximum-length LFSR sequences) for identification.

Pure module (numpy only). Section 4 of the paper excites the actuator and the base with a
PRBS of +/-1 V on a 2 ms clock for 8 s. A maximum-length sequence (m-sequence) of order n
has period ``P = 2**n - 1``; mapped to +/-A its circular autocorrelation is ``A**2`` at lag 0
and ``-A**2 / P`` at every other lag, so its power spectrum over one period is flat
(``A**2 (P + 1)`` at every non-zero DFT bin, ``A**2`` at DC): a band-limited white input.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, TypeAlias

import numpy as np
from numpy.typing import NDArray

from mmam_common.rig.arrays import FloatArray
from mmam_common.rig.validation import renamed_keywords

__all__ = ["PRIMITIVE_TAPS", "PrbsDesign", "PrbsSignal", "design_for_rise_time", "mls", "order_for_length"]

BitArray: TypeAlias = NDArray[np.uint8]

PRIMITIVE_TAPS: dict[int, tuple[int, ...]] = {
    2: (2, 1),
    3: (3, 2),
    4: (4, 3),
    5: (5, 3),
    6: (6, 5),
    7: (7, 6),
    8: (8, 6, 5, 4),
    9: (9, 5),
    10: (10, 7),
    11: (11, 9),
    12: (12, 11, 10, 4),
    13: (13, 12, 11, 8),
    14: (14, 13, 12, 2),
    15: (15, 14),
    16: (16, 15, 13, 4),
    17: (17, 14),
    18: (18, 11),
    19: (19, 18, 17, 14),
    20: (20, 17),
}
"""Exponents of a primitive feedback polynomial ``x^n + ... + 1`` per order n (Fibonacci LFSR
taps, Xilinx XAPP052 table): the feedback bit is the XOR of the state bits at these taps."""


def _check_order(order: int) -> int:
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)):
        raise ValueError(f"order: expected an integer, got {order!r}")
    if int(order) not in PRIMITIVE_TAPS:
        raise ValueError(f"order: {order} is not supported; use {min(PRIMITIVE_TAPS)}..{max(PRIMITIVE_TAPS)}")
    return int(order)


def mls(order: int, initial_state: int = 1) -> BitArray:
    """One period of the maximum-length sequence of ``order``.

    Parameters
    ----------
    order : int
        LFSR length n, 2..20.
    initial_state : int
        Non-zero n-bit register content to start from (selects the phase of the sequence).

    Returns
    -------
    ndarray of uint8, shape (2**n - 1,)
        The output bits (0/1), the register's last stage at each clock.

    Raises
    ------
    ValueError
        For an unsupported order or an initial state that is zero or wider than n bits.
    """
    n = _check_order(order)
    if not isinstance(initial_state, (int, np.integer)) or not 0 < int(initial_state) < 2**n:
        raise ValueError(f"initial_state: must be an integer in 1..{2**n - 1}, got {initial_state!r}")
    taps = [n - t for t in PRIMITIVE_TAPS[n]]  # bit positions counted from the output end
    period = 2**n - 1
    state = int(initial_state)
    bits = np.empty(period, dtype=np.uint8)
    for k in range(period):
        bits[k] = state & 1
        feedback = 0
        for t in taps:
            feedback ^= (state >> t) & 1
        state = (state >> 1) | (feedback << (n - 1))
    return bits


def order_for_length(n_bits: int) -> int:
    """The smallest supported order whose period ``2**n - 1`` covers ``n_bits`` bits."""
    if n_bits < 1:
        raise ValueError(f"n_bits: must be >= 1, got {n_bits}")
    order = max(min(PRIMITIVE_TAPS), math.ceil(math.log2(n_bits + 1)))
    if order > max(PRIMITIVE_TAPS):
        raise ValueError(f"n_bits: {n_bits} bits need an order above {max(PRIMITIVE_TAPS)}")
    return order


@dataclasses.dataclass(frozen=True)
class PrbsSignal:
    """A +/-amplitude PRBS held for ``bit_steps`` samples per bit, for ``n_samples`` samples.

    The value at sample k (time ``k * period`` after the first sample) is
    ``+amplitude`` for bit 1 and ``-amplitude`` for bit 0 of bit number ``k // bit_steps``;
    the m-sequence repeats if the signal is longer than one period. After ``n_samples`` the
    value is 0 (the experiment is over).

    Attributes
    ----------
    amplitude : float
        Level [V], > 0.
    n_samples : int
        Length of the excitation [samples] (8 s / 2 ms = 4000 in the paper).
    bit_steps : int
        Samples per bit, >= 1 (the PRBS clock is ``bit_steps * period``).
    order : int
        LFSR order; 0 picks the smallest order whose period covers the whole signal.
    """

    amplitude: float
    n_samples: int
    bit_steps: int = 1
    order: int = 0
    initial_state: int = 1
    if TYPE_CHECKING:
        # Set in __post_init__; declared for the type checker only, so that the runtime
        # dataclass keeps its five fields (fields(), asdict(), replace() are unchanged).
        _bits: BitArray = dataclasses.field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not (isinstance(self.amplitude, (int, float)) and math.isfinite(self.amplitude) and self.amplitude > 0):
            raise ValueError(f"amplitude: must be a finite number > 0, got {self.amplitude!r}")
        if int(self.n_samples) < 1:
            raise ValueError(f"n_samples: must be >= 1, got {self.n_samples!r}")
        if int(self.bit_steps) < 1:
            raise ValueError(f"bit_steps: must be an integer >= 1, got {self.bit_steps!r}")
        n_bits = -(-int(self.n_samples) // int(self.bit_steps))
        order = int(self.order) or order_for_length(n_bits)
        object.__setattr__(self, "order", _check_order(order))
        object.__setattr__(self, "_bits", mls(order, self.initial_state))

    @property
    def period_bits(self) -> int:
        """Period of the underlying m-sequence [bits], ``2**order - 1``."""
        return int(2**self.order - 1)

    def value(self, k: int) -> float:
        """The excitation at sample ``k`` [V] (0 before the start and after the end)."""
        if k < 0 or k >= self.n_samples:
            return 0.0
        bit = self._bits[(k // self.bit_steps) % self.period_bits]
        return self.amplitude if bit else -self.amplitude

    def samples(self) -> FloatArray:
        """All ``n_samples`` values [V], shape (n_samples,)."""
        k = np.arange(self.n_samples)
        bits = self._bits[(k // self.bit_steps) % self.period_bits]
        return np.where(bits == 1, self.amplitude, -self.amplitude).astype(float)


RISE_TIME_PER_TIME_CONSTANT = 2.0 * math.log(3.0)
"""10-90 % rise time of a first-order lag per time constant, ln 9 = 2.197 [-]."""


@dataclasses.dataclass(frozen=True)
class PrbsDesign:
    """A PRBS clock and register chosen for a plant (:func:`design_for_rise_time`).

    Attributes
    ----------
    order : int
        LFSR order n (period ``2**n - 1`` bits).
    bit_steps : int
        Samples per bit p (bit length ``p T``).
    rise_time_s : float
        The plant's rise time the design covers [s].
    """

    order: int
    bit_steps: int
    rise_time_s: float

    @renamed_keywords(sample_time="sample_time_s")
    def bit_s(self, sample_time_s: float) -> float:
        """Bit length p T [s]."""
        return self.bit_steps * sample_time_s

    @renamed_keywords(sample_time="sample_time_s")
    def flat_band_hz(self, sample_time_s: float) -> float:
        """Frequency where the PRBS power spectrum ``sinc^2(pi f p T)`` is 3 dB down [Hz]."""
        return 0.4429 / self.bit_s(sample_time_s)


@renamed_keywords(sample_time="sample_time_s")
def design_for_rise_time(rise_time_s: float, record_samples: int, sample_time_s: float) -> PrbsDesign:
    """Landau's rule for a PRBS: the longest pulse covers the rise time, a period fits the record.

    An m-sequence of order n has ``n`` equal bits as its longest run; with ``p`` samples per bit
    that pulse, ``n p T``, must last at least the plant's rise time so that the data show its
    steady-state gain, and one period ``(2**n - 1) p T`` must fit in the record so that the
    spectrum is the designed one. Among the (n, p) that meet both, the smallest p is kept (the
    PRBS spectrum is flat up to ``0.443 / (p T)``: the widest band), then the smallest n.
    (I. D. Landau, G. Zito, *Digital Control Systems*, Springer 2006, Sec. 5.2.)

    Parameters
    ----------
    rise_time_s : float
        10-90 % rise time of the plant (or of its slowest non-integrating part) [s], > 0.
    record_samples : int
        Length of the excitation [samples].
    sample_time_s : float
        T [s], > 0.

    Raises
    ------
    ValueError
        For bad numbers, or when no order of :data:`PRIMITIVE_TAPS` fits (record too short
        for the rise time).
    """
    for name, value in (("rise_time_s", rise_time_s), ("sample_time_s", sample_time_s)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
            raise ValueError(f"{name}: must be a finite number > 0, got {value!r}")
    if isinstance(record_samples, bool) or not isinstance(record_samples, int) or record_samples < 1:
        raise ValueError(f"record_samples: must be an integer >= 1, got {record_samples!r}")
    candidates = []
    for order in sorted(PRIMITIVE_TAPS):
        p_min = max(1, math.ceil(rise_time_s / (order * sample_time_s) - 1e-9))
        if (2**order - 1) * p_min <= record_samples:
            candidates.append((p_min, order))
    if not candidates:
        raise ValueError(
            f"rise_time_s: a {rise_time_s:g} s rise time needs a longer record than {record_samples} samples of "
            f"{sample_time_s:g} s (Landau's rule: n p T >= rise time and (2^n - 1) p <= samples)"
        )
    p, order = min(candidates)
    return PrbsDesign(order, p, float(rise_time_s))
