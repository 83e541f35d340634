"""Byte transports between the bridge and the device: UDP datagrams (default) and a serial
line (pyserial, frames found again by :class:`~mmam_bridge.protocol.StreamDeframer`).

No rclpy. :meth:`Transport.receive` waits at most ``timeout_s`` and returns a list of
:class:`Datagram` ``(channel, data, source)`` with channel ``"device"`` or ``"camera"`` and the
sender's ``(address, port)``; on the serial line each "datagram" is a frame the deframer found
(junk is counted in ``deframer.counts``) and the source is ``None`` (a serial line has one peer:
it needs no pinning). The transports do not judge the source: the bridge core does
(:class:`~mmam_bridge.bridge_core.Peers`), so that the bridge node and the loop host, over any
transport, follow one rule.

Every UDP endpoint sends from the port it listens on (docs/hardware_protocol.md, "Peers"): the
host's commands leave from ``listen_port``, so a device pins the host as
``(host address, listen_port)``.
"""

from __future__ import annotations

import queue
import select
import socket
from collections.abc import Mapping
from typing import Any, NamedTuple, Protocol

from mmam_bridge.protocol import FrameKey, StreamDeframer, decode

__all__ = ["Transport", "UdpTransport", "SerialTransport", "QueueTransport", "Datagram", "Source", "TransportError",
           "open_transport", "describe_transport"]

Source = tuple[str, int]
"""A UDP sender: (IPv4 address, port)."""

DEFAULT_SOURCES: dict[str, Source | None] = {"device": ("127.0.0.1", 47100), "camera": ("127.0.0.1", 47104)}
"""The bridge's default peers (its parameters ``device_address:device_port`` and
``camera_address:camera_source_port``)."""


class Datagram(NamedTuple):
    """One received datagram: its channel (``device`` or ``camera``), bytes and sender
    (``None`` on a serial line)."""

    channel: str
    data: bytes
    source: Source | None = None


class Transport(Protocol):
    def receive(self, timeout_s: float) -> list[Datagram]: ...

    def send(self, data: bytes) -> None: ...

    def close(self) -> None: ...


class TransportError(OSError):
    """The transport did not open (the message names it and says why)."""


def describe_transport(values: Mapping[str, Any]) -> str:
    """Where the bridge parameters ``values`` listen and send, in words."""
    if values["transport"] == "udp":
        camera = f", camera on {values['camera_port']}" if values["camera_port"] else ""
        return (f"udp: sensor frames on {values['listen_address']}:{values['listen_port']}{camera}, commands to "
                f"{values['device_address']}:{values['device_port']}")
    return f"serial: {values['serial_port']} at {values['serial_baud']} Bd"


def open_transport(values: Mapping[str, Any], key: FrameKey | None = None, serial_module: Any = None) -> Transport:
    """The transport the bridge parameters ``values`` name (``mmam_bridge.node_params.BRIDGE_PARAMS``,
    validated); :class:`TransportError` naming it when it does not open (a port in use, no such
    serial device)."""
    try:
        if values["transport"] == "udp":
            return UdpTransport(values["listen_address"], values["listen_port"], values["camera_port"],
                                values["device_address"], values["device_port"])
        return SerialTransport(values["serial_port"], values["serial_baud"], serial_module, key=key)
    except OSError as exc:  # pyserial's SerialException is an OSError
        raise TransportError(f"the transport did not open ({describe_transport(values)}): "
                             f"{exc.strerror or exc}") from None


class UdpTransport:
    """Sensor frames on ``listen_port``, camera frames on ``camera_port`` (0: none), commands
    to ``device_address:device_port``, sent from ``listen_port``."""

    def __init__(self, listen_address: str, listen_port: int, camera_port: int, device_address: str,
                 device_port: int) -> None:
        self.device = (device_address, int(device_port))
        self._sensor = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sensor.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self._sensor.bind((listen_address, int(listen_port)))
        self._sockets = {self._sensor: "device"}
        if camera_port:
            self._camera = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._camera.bind((listen_address, int(camera_port)))
            self._sockets[self._camera] = "camera"
        self.send_errors = 0

    def receive(self, timeout_s: float) -> list[Datagram]:
        ready, _, _ = select.select(list(self._sockets), [], [], timeout_s)
        out = []
        for sock in ready:
            while True:
                try:
                    data, source = sock.recvfrom(2048, socket.MSG_DONTWAIT)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    break
                out.append(Datagram(self._sockets[sock], data, (str(source[0]), int(source[1]))))
        return out

    def send(self, data: bytes) -> None:
        try:
            self._sensor.sendto(data, self.device)
        except OSError:
            self.send_errors += 1  # nobody listening (the device is gone): counted, not fatal

    def close(self) -> None:
        for sock in self._sockets:
            sock.close()


class SerialTransport:
    """One serial line (8N1) carrying sensor frames in and command frames out."""

    def __init__(self, port: str, baud: int, serial_module: Any = None, key: FrameKey | None = None) -> None:
        if serial_module is None:
            import serial  # pyserial

            serial_module = serial
        self._port = serial_module.Serial(port, baudrate=int(baud), timeout=0, write_timeout=0.01)
        self.deframer = StreamDeframer(key=key)
        self.send_errors = 0

    def receive(self, timeout_s: float) -> list[Datagram]:
        fd = self._port.fileno()
        ready, _, _ = select.select([fd], [], [], timeout_s)
        if not ready:
            return []
        data = self._port.read(4096)
        return [Datagram("device", raw) for raw in self.deframer.feed_bytes(data)]

    def send(self, data: bytes) -> None:
        try:
            self._port.write(data)
        except Exception:  # noqa: BLE001 - serial.SerialTimeoutException or OSError: counted
            self.send_errors += 1

    def close(self) -> None:
        self._port.close()


class QueueTransport:
    """In memory: datagrams put into :attr:`inbox` (a :class:`Datagram`, or ``(channel,
    bytes)`` from ``source``) are received; sent frames are appended to :attr:`sent` (decoded
    with ``key``). For tests (a foreign source is just another tuple) and for feeding recorded
    frames.

    Parameters
    ----------
    sources : dict, optional
        The sender of datagrams put without one, by channel: by default the bridge's default
        peers (device 127.0.0.1:47100, camera 127.0.0.1:47104), so that a pinned core takes them.
    key : FrameKey, optional
        Decode sent version-2 frames with it.
    """

    def __init__(self, sources: dict[str, Source | None] | None = None, key: FrameKey | None = None) -> None:
        self.inbox: queue.Queue[Datagram | tuple[str, bytes] | OSError] = queue.Queue()
        self.sent: list[object] = []
        self.sources = dict(DEFAULT_SOURCES if sources is None else sources)
        self.key = key
        self.closes = 0

    def fail(self, error: OSError) -> None:
        """After the datagrams already put, ``receive`` raises ``error`` (a socket or serial port
        that failed): the transport-failure path."""
        self.inbox.put(error)

    def receive(self, timeout_s: float) -> list[Datagram]:
        try:
            item = self.inbox.get(timeout=timeout_s)
        except queue.Empty:
            return []
        if isinstance(item, OSError):
            raise item
        if isinstance(item, Datagram):
            return [item]
        return [Datagram(item[0], item[1], self.sources.get(item[0]))]

    def send(self, data: bytes) -> None:
        self.sent.append(decode(data, None, self.key))

    def close(self) -> None:
        """Counted in :attr:`closes` (the lifecycle tests: cleanup closes the transport)."""
        self.closes += 1
