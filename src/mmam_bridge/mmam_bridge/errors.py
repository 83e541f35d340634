"""The bridge package's one error type (docs/architecture.md, "Errors")."""

from __future__ import annotations

__all__ = ["BridgeError"]


class BridgeError(ValueError):
    """A value handed to the bridge's cores is impossible (a bad calibration entry, a
    non-finite voltage to encode, a time that goes backwards). The message starts with the
    name of the value. Junk *frames* are never an error: the decoder counts and drops them."""
