"""``calibrate``: the bridge's calibration YAML from the rig at rest.

::
    calibrate --out FILE (--log FRAMELOG [--second-log FRAMELOG] | --listen [--seconds S] [--second])
              [--nominal FILE] [--listen-port N] [--camera-port N] [--rig-file F]

With the amplifiers disarmed and the rig at rest (beam still, proof mass on its flexure's rest
position, slide at its home), the readings are their offsets:

* accelerometer bias ``bias_v`` = mean accelerometer volts (true acceleration 0; the sensing
  axis is horizontal, no gravity);
* LVDT zero ``zero_v`` = mean LVDT volts (stroke 0 at the flexure's rest);
* encoder home ``home_counts`` = the (constant) counter value at home;
* camera: ``u0_px`` = mean landmark column (y = X = 0 at rest at home); the scale ``px_per_m``
  needs a second rest position of the slide (moved by hand; ``--second-log`` or ``--second``):
  at rest the undeflected tip is at y = X, and the encoder gives X exactly (counts · 2π/cpr · r/N),
  so ``px_per_m = Δu / ΔX``.

Sensitivities (V per m/s^2, V per m, counts per revolution) are data-sheet values kept from
``--nominal`` (default config/bridge_calibration.yaml). Statistical uncertainties (standard error
of each mean) are printed and written as comments. The samples come from bridge frame logs
(``--log``: what the bridge recorded with ``frame_log``) or live from the device over UDP
(``--listen``; nothing is sent: the device's watchdog keeps the outputs at zero).
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
import time
from collections.abc import Iterable, Sequence

import numpy as np

from mmam_bridge.bridge_core import Peers
from mmam_bridge.calibration import Calibration, load_calibration, save_calibration
from mmam_bridge.errors import BridgeError
from mmam_bridge.frame_log import CAMERA_TO_HOST, DEVICE_TO_HOST, read_frame_log
from mmam_bridge.node_params import default_calibration_file
from mmam_bridge.protocol import Kind, SensorFrame, VisionFrame, decode
from mmam_bridge.transport import UdpTransport
from mmam_common.cli import ArgumentParser, fail, int_in_range, positive_seconds
from mmam_common.rig.params import load_rig_parameters
from mmam_common.rig.validation import ParameterError

__all__ = ["RestCapture", "capture_from_datagrams", "calibrate", "main"]

MIN_SAMPLES = 100
"""Fewest sensor frames of a rest capture (0.2 s)."""


@dataclasses.dataclass(frozen=True)
class RestCapture:
    """Means (and standard errors) of one rest capture."""
    accel_v: float
    accel_se_v: float
    lvdt_v: float
    lvdt_se_v: float
    encoder_counts: int
    u_px: float
    u_se_px: float
    n_sensor: int
    n_camera: int


def capture_from_datagrams(datagrams: Iterable[tuple[str, bytes] | tuple[str, bytes, object]],
                           peers: Peers | None = None) -> RestCapture:
    """A :class:`RestCapture` from ``(channel, bytes[, source])`` datagrams (junk dropped; with
    ``peers``, a datagram from anyone but its channel's pinned peer too: a stranger's frames must
    not set the calibration's offsets).

    Raises
    ------
    BridgeError
        Fewer than ``MIN_SAMPLES`` sensor frames, or the encoder moved (the rig was not at rest).
    """
    sensors: list[SensorFrame] = []
    camera: list[VisionFrame] = []
    for channel, data, *rest in datagrams:
        if peers is not None:
            pinned = peers.device if channel == "device" else peers.camera
            source = rest[0] if rest else None
            # No sender known (a serial line's log, a version-1 log): nothing to check.
            if pinned is not None and source is not None and source != pinned:
                continue
        frame = decode(data, Kind.SENSOR if channel == "device" else Kind.VISION)
        if isinstance(frame, SensorFrame):
            sensors.append(frame)
        elif isinstance(frame, VisionFrame) and frame.valid:
            camera.append(frame)
    if len(sensors) < MIN_SAMPLES:
        raise BridgeError(f"capture: {len(sensors)} sensor frames, need at least {MIN_SAMPLES} (is the device sending?)")
    counts = {f.encoder_counts for f in sensors}
    if len(counts) > 1:
        raise BridgeError(f"capture: the encoder moved ({min(counts)}..{max(counts)} counts): the rig is not at rest")
    accel = np.array([f.accel_v for f in sensors])
    lvdt = np.array([f.lvdt_v for f in sensors])
    u = np.array([f.u_px for f in camera])

    def se(x: np.ndarray) -> float:
        return float(np.std(x, ddof=1) / math.sqrt(x.size)) if x.size > 1 else math.nan

    return RestCapture(float(accel.mean()), se(accel), float(lvdt.mean()), se(lvdt), counts.pop(),
                       float(u.mean()) if u.size else math.nan, se(u), len(sensors), len(camera))


def calibrate(home: RestCapture, nominal: Calibration, meters_per_motor_rad: float,
              second: RestCapture | None = None) -> tuple[Calibration, list[str]]:
    """The calibration from the rest capture(s) (module docstring); and the report lines."""
    px_per_m, u0 = nominal.camera_px_per_m, nominal.camera_u0_px
    notes = [f"accelerometer bias {home.accel_v:.6f} V (+/- {home.accel_se_v:.1e} V, {home.n_sensor} samples)",
             f"LVDT zero {home.lvdt_v:.6f} V (+/- {home.lvdt_se_v:.1e} V)",
             f"encoder home {home.encoder_counts} counts"]
    if home.n_camera:
        u0 = home.u_px
        notes.append(f"camera u0 {u0:.3f} px (+/- {home.u_se_px:.2f} px, {home.n_camera} frames)")
    else:
        notes.append("camera: no landmark seen; u0 kept from the nominal file")
    if second is not None:
        if not (home.n_camera and second.n_camera):
            raise BridgeError("camera scale: both positions need landmark frames")
        dx = (second.encoder_counts - home.encoder_counts) * 2 * math.pi / nominal.encoder_counts_per_rev \
            * meters_per_motor_rad
        if abs(dx) < 0.01:
            raise BridgeError(f"camera scale: the slide moved {dx * 1e3:.2f} mm between the positions; "
                              "move it at least 10 mm")
        px_per_m = (second.u_px - home.u_px) / dx
        notes.append(f"camera scale {px_per_m:.3f} px/m from {dx * 1e3:.3f} mm of slide travel")
    else:
        notes.append("camera scale kept from the nominal file (no second position)")
    cal = Calibration(nominal.accel_volts_per_mps2, home.accel_v, nominal.lvdt_volts_per_m, home.lvdt_v,
                      nominal.encoder_counts_per_rev, home.encoder_counts, px_per_m, u0)
    return cal, notes


def _from_log(path: str, peers: Peers) -> RestCapture:
    return capture_from_datagrams((("device" if r.direction == DEVICE_TO_HOST else "camera", r.data, r.source)
                                   for r in read_frame_log(path) if r.direction in (DEVICE_TO_HOST, CAMERA_TO_HOST)),
                                  peers)


def _listen(listen_port: int, camera_port: int, seconds: float, peers: Peers) -> RestCapture:
    transport = UdpTransport("127.0.0.1", listen_port, camera_port, "127.0.0.1", 1)
    datagrams: list[tuple[str, bytes] | tuple[str, bytes, object]] = []
    try:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            datagrams += transport.receive(0.05)
    finally:
        transport.close()
    return capture_from_datagrams(datagrams, peers)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point ``calibrate``."""
    p = ArgumentParser(prog="calibrate", description="The bridge's calibration from the rig at rest.")
    p.add_argument("--out", required=True, help="calibration YAML to write")
    p.add_argument("--log", default=None, help="a bridge frame log taken at rest at home")
    p.add_argument("--second-log", default=None, help="a frame log at rest at a second slide position")
    p.add_argument("--listen", action="store_true", help="capture live from the device (UDP)")
    p.add_argument("--second", action="store_true", help="live: then a second capture after moving the slide")
    p.add_argument("--seconds", type=positive_seconds, default=2.0, help="live capture length [s] (2)")
    p.add_argument("--listen-port", type=int_in_range(1024, 65535), default=47101)
    p.add_argument("--camera-port", type=int_in_range(1024, 65535), default=47102)
    p.add_argument("--device-source-port", type=int_in_range(1024, 65535), default=47100,
                   help="the device's port (127.0.0.1), as the bridge's device_port: frames from anyone else "
                        "are ignored (47100)")
    p.add_argument("--camera-source-port", type=int_in_range(1024, 65535), default=47104,
                   help="the camera's source port (127.0.0.1), as the bridge's camera_source_port: frames from "
                        "anyone else are ignored (47104)")
    p.add_argument("--nominal", default=None, help="sensitivities from this calibration (default config's)")
    p.add_argument("--rig-file", default="", help="rig YAML for r / N (default config/rig.yaml)")
    args = p.parse_args(sys.argv[1:] if argv is None else argv)
    if (args.log is None) == (not args.listen):
        p.error("give exactly one of --log or --listen")
    try:
        nominal = load_calibration(args.nominal or default_calibration_file())
        rig = load_rig_parameters(args.rig_file or None)
        peers = Peers(("127.0.0.1", args.device_source_port), ("127.0.0.1", args.camera_source_port))
        if args.log:
            home = _from_log(args.log, peers)
            second = _from_log(args.second_log, peers) if args.second_log else None
        else:
            home = _listen(args.listen_port, args.camera_port, args.seconds, peers)
            second = None
            if args.second:
                print("calibrate: move the slide at least 10 mm to another rest position, then press Enter", flush=True)
                sys.stdin.readline()
                second = _listen(args.listen_port, args.camera_port, args.seconds, peers)
        cal, notes = calibrate(home, nominal, rig.meters_per_motor_rad, second)
        save_calibration(args.out, cal, "Written by `calibrate` (mmam_bridge) with the rig at rest.\n" + "\n".join(notes))
    except (BridgeError, ParameterError) as exc:
        return fail(str(exc))
    except OSError as exc:
        return fail(f"capture: {exc.strerror or exc}")
    for note in notes:
        print(f"calibrate: {note}")
    print(f"calibrate: wrote {os.fspath(args.out)}")
    return 0
