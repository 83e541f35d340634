"""``replay_frames``: play a bridge frame log back (the library: :mod:`mmam_bridge.frame_log`).

::

    replay_frames LOG [--calibration F] [--send PORT [--camera-port PORT] [--speed X]]

Without ``--send``: every device and camera datagram goes through a
:class:`~mmam_bridge.bridge_core.BridgeCore` (arrival times as logged) and the bridge's
counts are printed as JSON: the same counts the live bridge reported. With ``--send PORT``
the datagrams are sent to ``127.0.0.1:PORT`` (camera ones to ``--camera-port``) at their
logged pace (``--speed`` times faster), into a running bridge node.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence

from mmam_bridge.bridge_core import Peers
from mmam_bridge.errors import BridgeError
from mmam_bridge.frame_log import replay_into_core, send_frames
from mmam_common.cli import ArgumentParser, int_in_range, positive_float, run_tool

__all__ = ["build_parser", "main"]


def build_parser() -> ArgumentParser:
    """The command line of ``replay_frames``."""
    parser = ArgumentParser(prog="replay_frames", description="Replay a bridge frame log.")
    parser.add_argument("log", help="the frame log")
    parser.add_argument("--calibration", default=None, metavar="F", help="calibration YAML (default: nominal)")
    parser.add_argument("--send", type=int_in_range(1024, 65535), default=None, metavar="PORT",
                        help="send the device datagrams to 127.0.0.1:PORT at their pace, from the device's port")
    parser.add_argument("--camera-port", type=int_in_range(1024, 65535), default=None, metavar="PORT")
    parser.add_argument("--device-port", type=int_in_range(1024, 65535), default=47100, metavar="PORT",
                        help="with --send: the device's port, which device datagrams are sent from (47100)")
    parser.add_argument("--camera-source-port", type=int_in_range(1024, 65535), default=47104, metavar="PORT",
                        help="with --send: the camera's port, which camera datagrams are sent from (47104)")
    parser.add_argument("--pin", action="store_true",
                        help="without --send: take device datagrams only from 127.0.0.1:--device-port and camera "
                             "datagrams only from 127.0.0.1:--camera-source-port, as the bridge does")
    parser.add_argument("--speed", type=positive_float, default=1.0, metavar="X", help="pace factor (1)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point ``replay_frames``."""
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)

    def work() -> int:
        if args.send is None:
            peers = Peers(("127.0.0.1", args.device_port), ("127.0.0.1", args.camera_source_port)) if args.pin \
                else Peers()
            print(json.dumps(replay_into_core(args.log, args.calibration, peers), sort_keys=True))
            return 0
        sent = send_frames(args.log, args.send, args.camera_port, args.speed, args.device_port, args.camera_source_port)
        print(json.dumps({"sent": sent}))
        return 0

    return run_tool("replay_frames", work, config_errors=(BridgeError,))


if __name__ == "__main__":
    raise SystemExit(main())
