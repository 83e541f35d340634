"""Byte transports between the bridge and the device: UDP datagrams (default) and a serial
line (pyserial, frames found again by :class:`~mmam_bridge.protocol.StreamDeframer`).

No rclpy. :meth:`Transport.receive` waits at most ``timeout_s`` and returns
``[(channel, datagram)]`` with channel ``"device"`` or ``"camera"``; on the serial line each
"datagram" is a frame the deframer found (junk is counted in ``deframer.counts``).
"""

from __future__ import annotations

import queue
import select
import socket
from typing import Any, Protocol

from mmam_bridge.protocol import StreamDeframer, encode

__all__ = ["Transport", "UdpTransport", "SerialTransport", "QueueTransport"]


class Transport(Protocol):
    def receive(self, timeout_s: float) -> list[tuple[str, bytes]]: ...

    def send(self, data: bytes) -> None: ...

    def close(self) -> None: ...


class UdpTransport:
    """Sensor frames on ``listen_port``, camera frames on ``camera_port`` (0: none), commands
    to ``device_address:device_port``."""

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
        self._tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.send_errors = 0

    def receive(self, timeout_s: float) -> list[tuple[str, bytes]]:
        ready, _, _ = select.select(list(self._sockets), [], [], timeout_s)
        out = []
        for sock in ready:
            while True:
                try:
                    data = sock.recv(2048, socket.MSG_DONTWAIT)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    break
                out.append((self._sockets[sock], data))
        return out

    def send(self, data: bytes) -> None:
        try:
            self._tx.sendto(data, self.device)
        except OSError:
            self.send_errors += 1  # nobody listening (the device is gone): counted, not fatal

    def close(self) -> None:
        for sock in [*self._sockets, self._tx]:
            sock.close()


class SerialTransport:
    """One serial line (8N1) carrying sensor frames in and command frames out."""

    def __init__(self, port: str, baud: int, serial_module: Any = None) -> None:
        if serial_module is None:
            import serial  # pyserial

            serial_module = serial
        self._port = serial_module.Serial(port, baudrate=int(baud), timeout=0, write_timeout=0.01)
        self.deframer = StreamDeframer()
        self.send_errors = 0

    def receive(self, timeout_s: float) -> list[tuple[str, bytes]]:
        fd = self._port.fileno()
        ready, _, _ = select.select([fd], [], [], timeout_s)
        if not ready:
            return []
        data = self._port.read(4096)
        return [("device", encode(frame)) for frame in self.deframer.feed(data)]

    def send(self, data: bytes) -> None:
        try:
            self._port.write(data)
        except Exception:  # noqa: BLE001 - serial.SerialTimeoutException or OSError: counted
            self.send_errors += 1

    def close(self) -> None:
        self._port.close()


class QueueTransport:
    """In memory: datagrams put into :attr:`inbox` as ``(channel, bytes)`` are received; sent
    frames are appended to :attr:`sent` (decoded). For tests and for feeding recorded frames."""

    def __init__(self) -> None:
        self.inbox: queue.Queue[tuple[str, bytes]] = queue.Queue()
        self.sent: list[object] = []

    def receive(self, timeout_s: float) -> list[tuple[str, bytes]]:
        try:
            return [self.inbox.get(timeout=timeout_s)]
        except queue.Empty:
            return []

    def send(self, data: bytes) -> None:
        from mmam_bridge.protocol import decode

        self.sent.append(decode(data))

    def close(self) -> None:
        pass
