"""The rig as a picture: the beam's deflected shape, the slide, the proof mass and the landmark.

Pure module (numpy, no rclpy): the geometry behind ``mmam/beam``
(``visualization_msgs/MarkerArray``, :mod:`mmam_plant_sim.beam_view_node`). A *pose* is one
drawing of the rig at one stamp, from either source:

* **truth** (simulation, ``mmam/truth``): the modal coordinates of every simulated mode, the
  slide ``X`` and the stroke ``s``;
* **estimate** (simulation and rig, ``mmam/controller/status``): the controller's observer state
  in the design model's order (docs/controller.md, Eq. 29): ``q1, q1', q2, q2', X, X'`` and, with
  the proof mass free, ``s, s'``; with integral action ``x_I`` last. Its length tells which:
  6 or 7 (clamped), 8 or 9 (free).

The beam's absolute lateral position along its length is ``X + w(x) = X + sum_i phi_i(x) q_i``
(Eq. 3, the mode shapes of :mod:`mmam_plant_sim.beam`); the tip is at ``x = L``
(``y = X + w(L)``), the proof mass at ``Y = y + s``, the vision landmark (on the tip) at the
measured ``y``. Coordinates: frame ``world``, ``x`` along the undeflected beam from the clamp on
the slide, ``y`` the bending (and slide) direction, ``z`` up. Lateral coordinates are drawn
``lateral_scale`` times larger (the deflection is millimetres on a 0.74 m beam); the estimate is
drawn ``estimate_offset_m`` beside the truth (in ``z``), in another colour.

:class:`StampDecimator` picks the stamps to draw: the first stamp of each ``1 / rate_hz`` bin
of header-stamp time, so a lockstep run draws the same stamps whatever the scheduling.
"""

from __future__ import annotations

import dataclasses
import math
import struct
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mmam_common.rig.params import RigParameters
from mmam_plant_sim.beam import BeamModes, solve_modes
from mmam_plant_sim.errors import PlantError

__all__ = [
    "BeamPose",
    "BeamView",
    "ESTIMATE",
    "MarkerSpec",
    "StampDecimator",
    "TRUTH",
    "VISION",
    "cdr_header_stamp_ns",
    "estimate_layout",
]

TRUTH = "truth"
"""Marker namespace (and source name) of the simulated plant's true state."""

ESTIMATE = "estimate"
"""Marker namespace of the controller's state estimate."""

VISION = "vision"
"""Marker namespace of the last vision sample (the landmark on the tip)."""

COLOURS: dict[str, tuple[float, float, float, float]] = {
    TRUTH: (0.15, 0.65, 0.25, 1.0),  # green
    ESTIMATE: (1.0, 0.5, 0.05, 1.0),  # orange
    VISION: (0.15, 0.4, 1.0, 1.0),  # blue
}
"""RGBA [0, 1] of each namespace."""

_DESIGN_MODES = 2
"""Beam modes of the controller's design model (docs/controller.md: the third is left out)."""

BEAM_WIDTH_M = 0.01
"""Line width of the beam [m] (drawn size, not the 1.5 in of the real section)."""

BASE_SIZE_M = (0.06, 0.08, 0.04)
"""Slide base cube, x y z [m] (drawn size)."""

PROOF_MASS_DIAMETER_M = 0.035
"""Proof-mass sphere [m] (drawn size)."""

LANDMARK_DIAMETER_M = 0.02
"""Vision landmark sphere [m] (drawn size)."""

PROOF_MASS_GAP_M = 0.03
"""The proof mass is drawn this far beyond the tip along x [m], so the tip stays visible."""


@dataclasses.dataclass(frozen=True)
class BeamPose:
    """One drawing of the rig at one stamp (lateral values in metres, not yet scaled).

    Attributes
    ----------
    source : str
        :data:`TRUTH` or :data:`ESTIMATE`.
    stamp_ns : int
        Header stamp of the source message [ns].
    beam_y : ndarray, shape (k,)
        Absolute lateral position ``X + w(x_j)`` at the view's stations ``x_j`` [m].
    base_position : float
        Slide position X [m].
    tip_position : float
        Absolute tip position ``y = X + w(L)`` [m].
    stroke : float
        Proof-mass stroke ``s = Y - y`` [m] (0 with the proof mass clamped).
    """

    source: str
    stamp_ns: int
    beam_y: NDArray[np.float64]
    base_position: float
    tip_position: float
    stroke: float

    @property
    def proof_mass_position(self) -> float:
        """Absolute proof-mass position ``Y = y + s`` [m]."""
        return self.tip_position + self.stroke


@dataclasses.dataclass(frozen=True)
class MarkerSpec:
    """One marker, as plain data (the node copies it into ``visualization_msgs/Marker``).

    Attributes
    ----------
    ns : str
    id : int
    kind : str
        ``line_strip``, ``cube``, ``sphere``, ``text`` or ``delete`` (remove ``ns``/``id``).
    position : tuple of float
        Pose position x, y, z [m] (the orientation is the identity).
    scale : tuple of float
        Marker scale x, y, z [m] (line strip: x is the width; text: z is the height).
    colour : tuple of float
        RGBA in [0, 1].
    points : tuple of tuple of float
        Line-strip vertices (x, y, z) [m]; empty otherwise.
    text : str
    stamp_ns : int
        Stamp of the source message [ns].
    """

    ns: str
    id: int
    kind: str
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    colour: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    points: tuple[tuple[float, float, float], ...] = ()
    text: str = ""
    stamp_ns: int = 0


def estimate_layout(length: int) -> tuple[bool, bool]:
    """(proof mass free, integral state present) of a ``state_estimate`` of ``length`` entries.

    Raises
    ------
    PlantError
        A length that is none of 6, 7 (clamped), 8, 9 (free).
    """
    layouts = {6: (False, False), 7: (False, True), 8: (True, False), 9: (True, True)}
    if length not in layouts:
        raise PlantError(f"state_estimate: {length} entries; expected 6 or 7 (proof mass clamped), "
                         "8 or 9 (free) in the design model's order (docs/controller.md)")
    return layouts[length]


class BeamView:
    """Poses from truth and estimate messages, and the markers that draw them.

    Parameters
    ----------
    rig : RigParameters
        Uses the beam (L, m, M, E, I) for the mode shapes.
    stations : int
        Points along the beam, clamp to tip, >= 2.
    lateral_scale : float
        Factor on every lateral (y) coordinate drawn, > 0.
    estimate_offset_m : float
        z of the estimate's drawing (the truth's is 0) [m].
    n_modes : int
        Modes whose shapes are kept (the truth's modal coordinates may have up to this many).
    """

    def __init__(self, rig: RigParameters, *, stations: int = 25, lateral_scale: float = 10.0,
                 estimate_offset_m: float = 0.15, n_modes: int = 3) -> None:
        if isinstance(stations, bool) or not isinstance(stations, int) or stations < 2:
            raise PlantError(f"stations: expected an integer >= 2, got {stations!r}")
        if not (math.isfinite(lateral_scale) and lateral_scale > 0):
            raise PlantError(f"lateral_scale: expected a finite number > 0, got {lateral_scale!r}")
        if not math.isfinite(estimate_offset_m):
            raise PlantError(f"estimate_offset_m: expected a finite number, got {estimate_offset_m!r}")
        self.modes: BeamModes = solve_modes(rig, max(n_modes, _DESIGN_MODES))
        self.length = float(rig.L)
        self.x = np.linspace(0.0, self.length, stations)
        self.shapes = self.modes.shape(self.x)  # (n, k)
        self.shapes[:, -1] = self.modes.phi_L  # exactly phi(L) at the tip
        self.lateral_scale = float(lateral_scale)
        self.z = {TRUTH: 0.0, ESTIMATE: float(estimate_offset_m), VISION: float(estimate_offset_m)}

    # ------------------------------------------------------------------ poses
    def _pose(self, source: str, stamp_ns: int, q: NDArray[np.float64], base: float, stroke: float) -> BeamPose:
        if q.size > self.modes.n_modes:
            raise PlantError(f"modal coordinates: {q.size} given, the view has {self.modes.n_modes} modes")
        values = np.concatenate([q, [base, stroke]])
        if not np.all(np.isfinite(values)):
            raise PlantError(f"{source}: non-finite state at stamp {stamp_ns} ns")
        beam_y = base + q @ self.shapes[: q.size]
        return BeamPose(source, int(stamp_ns), beam_y, float(base), float(beam_y[-1]), float(stroke))

    def from_truth(self, stamp_ns: int, modal_coordinates: ArrayLike, base_position: float, stroke: float) -> BeamPose:
        """The pose of a ``mmam/truth`` message (``PlantState``).

        Parameters
        ----------
        stamp_ns : int
        modal_coordinates : array_like, shape (n,)
            q_i [kg^0.5 m], at most the view's ``n_modes``.
        base_position : float
            X [m].
        stroke : float
            s [m].

        Raises
        ------
        PlantError
            Non-finite values, or more modes than the view has.
        """
        q = np.asarray(modal_coordinates, dtype=float).ravel()
        return self._pose(TRUTH, stamp_ns, q, float(base_position), float(stroke))

    def from_estimate(self, stamp_ns: int, state_estimate: Sequence[float] | NDArray[np.float64]) -> BeamPose:
        """The pose of a controller status's ``state_estimate`` (:func:`estimate_layout`).

        Raises
        ------
        PlantError
            A length of no known layout, or non-finite values.
        """
        x = np.asarray(state_estimate, dtype=float).ravel()
        free, _ = estimate_layout(x.size)
        q = x[0:2 * _DESIGN_MODES:2]
        stroke = float(x[2 * _DESIGN_MODES + 2]) if free else 0.0
        return self._pose(ESTIMATE, stamp_ns, q, float(x[2 * _DESIGN_MODES]), stroke)

    # ------------------------------------------------------------------ markers
    def markers(self, pose: BeamPose) -> list[MarkerSpec]:
        """The markers of ``pose``: beam (id 0), slide base (1), proof mass (2), label (3)."""
        ns, z, k = pose.source, self.z[pose.source], self.lateral_scale
        colour = COLOURS[ns]
        points = tuple((float(x), float(k * y), z) for x, y in zip(self.x, pose.beam_y, strict=True))
        base_y, mass_y = k * pose.base_position, k * pose.proof_mass_position
        return [
            MarkerSpec(ns, 0, "line_strip", scale=(BEAM_WIDTH_M, 0.0, 0.0), colour=colour, points=points,
                       stamp_ns=pose.stamp_ns),
            MarkerSpec(ns, 1, "cube", position=(-BASE_SIZE_M[0] / 2, base_y, z), scale=BASE_SIZE_M, colour=colour,
                       stamp_ns=pose.stamp_ns),
            MarkerSpec(ns, 2, "sphere", position=(self.length + PROOF_MASS_GAP_M, mass_y, z),
                       scale=(PROOF_MASS_DIAMETER_M,) * 3, colour=colour, stamp_ns=pose.stamp_ns),
            MarkerSpec(ns, 3, "text", position=(-BASE_SIZE_M[0], base_y, z + 0.06), scale=(0.0, 0.0, 0.04),
                       colour=colour, text=f"{ns} (lateral x{k:g})", stamp_ns=pose.stamp_ns),
        ]

    def vision_markers(self, stamp_ns: int, position: float, valid: bool) -> list[MarkerSpec]:
        """The landmark of one vision sample (id 0), drawn at the tip beside the estimate;
        a dropout (``valid`` false, or a non-finite position) removes it."""
        if not valid or not math.isfinite(position):
            return [MarkerSpec(VISION, 0, "delete", stamp_ns=int(stamp_ns))]
        return [MarkerSpec(VISION, 0, "sphere", position=(self.length, self.lateral_scale * float(position),
                                                            self.z[VISION]),
                           scale=(LANDMARK_DIAMETER_M,) * 3, colour=COLOURS[VISION], stamp_ns=int(stamp_ns))]


def cdr_header_stamp_ns(data: bytes) -> int:
    """The ``header.stamp`` [ns] of a serialized message whose first field is a ``std_msgs/Header``.

    The CDR bytes start with the 4-byte encapsulation header (byte 1: 0 big-, 1 little-endian),
    then ``stamp.sec`` (int32) and ``stamp.nanosec`` (uint32). Reading them lets the node skip
    deserializing the messages it does not draw (most of them: 500 Hz in, 30 Hz drawn).

    Raises
    ------
    PlantError
        Fewer than 12 bytes, an unknown encapsulation, or ``nanosec`` >= 1e9.
    """
    if len(data) < 12 or data[0] != 0 or data[1] not in (0, 1):
        raise PlantError(f"not a CDR message with a header ({len(data)} bytes)")
    sec, nanosec = struct.unpack_from("<iI" if data[1] == 1 else ">iI", data, 4)
    if nanosec >= 1_000_000_000:
        raise PlantError(f"header.stamp.nanosec {nanosec} >= 1e9")
    return int(sec) * 1_000_000_000 + int(nanosec)


class StampDecimator:
    """Pass the first stamp of each ``period_ns`` bin of header-stamp time (module docstring).

    Parameters
    ----------
    period_ns : int
        Bin width [ns], > 0 (``round(1e9 / rate_hz)``).
    """

    def __init__(self, period_ns: int) -> None:
        if isinstance(period_ns, bool) or not isinstance(period_ns, int) or period_ns <= 0:
            raise PlantError(f"period_ns: expected an integer > 0, got {period_ns!r}")
        self.period_ns = period_ns
        self._last_bin: int | None = None

    def due(self, stamp_ns: int) -> bool:
        """True for a stamp in a bin later than the last one passed (a stamp going back, or a
        re-send of one already passed, is not due)."""
        index = int(stamp_ns) // self.period_ns
        if self._last_bin is not None and index <= self._last_bin:
            return False
        self._last_bin = index
        return True
