"""Free loopback UDP ports for tests that bind real sockets."""

from __future__ import annotations

import socket

__all__ = ["free_udp_ports"]


def free_udp_ports(n: int) -> list[int]:
    """``n`` distinct UDP ports on 127.0.0.1 that were free a moment ago (the kernel picked them;
    another process could take one before the test binds it, so tests use them at once)."""
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(n)]
    try:
        for s in socks:
            s.bind(("127.0.0.1", 0))
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()
