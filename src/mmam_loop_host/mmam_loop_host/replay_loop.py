"""``replay_loop``: a loop host's frame log replayed offline through a fresh :class:`LoopCore`,
with or without the datagrams that came from someone other than the pinned peers. No rclpy.

::

    replay_loop LOG --params FILE [--without-foreign] [--json]

The frame log (``frame_log``, as ``run_rig`` writes it: ``frames.log``) holds every datagram the
loop received, with its sender and arrival time, foreign ones included. :func:`replay_commands`
feeds the device and camera datagrams, in their order and with their logged times, into a
:class:`~mmam_loop_host.loop_core.LoopCore` built from the run's parameters (the ``loop_host``
section of its params file, as :func:`settings_from_params` reads it), and collects the command
frames it answers with. The bridge's timer runs once per datagram from a pinned peer (the
live loop runs it once per receive: here the foreign datagrams must not add runs of it, so
that what is compared is what they did to the frames' answers).

The network-trust check (docs/reliability.md, "Attack"): the commands replayed from an attacked
run's log, once as received and once ``--without-foreign``, are the same, byte for byte: no
foreign datagram changed an answer; and they are the commands the live loop sent (its log's
host-to-device records). The tool prints the command count and a SHA-256 digest of the command
frames for each way.

Exit 0 when the log was read, 1 when the two ways differ (with ``--compare``), 2 for bad
arguments or a log or params file that cannot be read.
"""

from __future__ import annotations

import dataclasses
import hashlib
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mmam_bridge.frame_log import CAMERA_TO_HOST, DEVICE_TO_HOST, HOST_TO_DEVICE, LogSummary, read_frame_log
from mmam_common.cli import ArgumentParser, add_standard_options, print_json, run_tool
from mmam_common.rig.validation import ParameterError
from mmam_loop_host.bare_loop import read_section, settings_from_section
from mmam_loop_host.loop_core import LoopCore, LoopSettings

__all__ = ["ReplayResult", "settings_from_params", "replay_commands", "logged_commands", "compare", "main"]

_TAG = "replay_loop"


def settings_from_params(path: str | Path, node: str = "loop_host") -> LoopSettings:
    """The loop settings of the ``node`` section of a params file (ParameterError naming the file
    for a missing section, or the parameter for a bad value)."""
    return settings_from_section(read_section(path, node))


@dataclasses.dataclass
class ReplayResult:
    """What a replay gave: the command frames (in order), the datagrams fed, the foreign ones
    among them (fed or skipped) and whether the log was cut short."""

    commands: list[bytes]
    datagrams: int
    foreign: int
    truncated: bool

    @property
    def digest(self) -> str:
        """SHA-256 of the command frames, in order (hex)."""
        h = hashlib.sha256()
        for frame in self.commands:
            h.update(len(frame).to_bytes(2, "big"))
            h.update(frame)
        return h.hexdigest()

    def as_dict(self) -> dict[str, Any]:
        return {"commands": len(self.commands), "digest": self.digest, "datagrams": self.datagrams,
                "foreign": self.foreign, "truncated": self.truncated}


def replay_commands(log: str | Path, settings: LoopSettings, *, without_foreign: bool = False) -> ReplayResult:
    """Replay ``log`` through a fresh LoopCore with ``settings`` (module docstring).

    Parameters
    ----------
    log : path
        A frame log (``mmam_bridge.frame_log``, version 2: records carry their sender).
    settings : LoopSettings
        The run's (:func:`settings_from_params`); its peers decide what is foreign.
    without_foreign : bool
        Skip the datagrams whose sender is not the pinned peer of their channel.
    """
    core = LoopCore(settings)
    peers = settings.bridge.peers
    summary = LogSummary()
    commands: list[bytes] = []
    datagrams = foreign = 0
    for record in read_frame_log(log, summary):
        if record.direction not in (DEVICE_TO_HOST, CAMERA_TO_HOST):
            continue
        channel = "device" if record.direction == DEVICE_TO_HOST else "camera"
        pinned = peers.device if channel == "device" else peers.camera
        is_foreign = pinned is not None and record.source != pinned
        foreign += is_foreign
        if is_foreign and without_foreign:
            continue
        datagrams += 1
        commands += core.on_datagram(channel, record.data, record.t_ns, record.t_ns, record.source).frames
        if not is_foreign:
            commands += core.on_tick(record.t_ns, record.t_ns).frames
    return ReplayResult(commands, datagrams, foreign, summary.truncated)


def logged_commands(log: str | Path) -> list[bytes]:
    """The command frames the live loop sent, as its log holds them."""
    return [r.data for r in read_frame_log(log) if r.direction == HOST_TO_DEVICE]


def compare(log: str | Path, settings: LoopSettings) -> dict[str, Any]:
    """Both ways (as received; without the foreign datagrams): whether their commands are the
    same, and whether they are the live loop's (its logged commands; the cores are deterministic
    in the frames and their logged times, so a replay of a run without requests in between,
    such as an e-stop, gives them byte for byte)."""
    received = replay_commands(log, settings)
    cleaned = replay_commands(log, settings, without_foreign=True)
    return {"as_received": received.as_dict(), "without_foreign": cleaned.as_dict(),
            "same_commands": received.commands == cleaned.commands,
            "same_as_logged": received.commands == logged_commands(log)}


def build_parser() -> ArgumentParser:
    p = ArgumentParser(prog=_TAG, description="Replay a loop host's frame log through the cores.")
    p.add_argument("log", help="the frame log (run_rig: frames.log)")
    p.add_argument("--params", required=True, help="the run's params file, with its loop_host section (params.yaml)")
    p.add_argument("--without-foreign", action="store_true", help="skip datagrams from senders other than the peers")
    p.add_argument("--compare", action="store_true", help="both ways; exit 1 when their commands differ")
    add_standard_options(p, "json")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point ``replay_loop``."""
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)

    def work() -> int:
        if not Path(args.log).is_file():
            raise ParameterError(f"log: {args.log} is not a file")
        settings = settings_from_params(args.params)
        if args.compare:
            report = compare(args.log, settings)
        else:
            report = replay_commands(args.log, settings, without_foreign=args.without_foreign).as_dict()
        if args.json:
            if print_json(report, _TAG, sort_keys=True):
                return 1
        else:
            for key, value in report.items():
                print(f"{key}: {value}")
        return 1 if args.compare and not report["same_commands"] else 0

    return run_tool(_TAG, work)
