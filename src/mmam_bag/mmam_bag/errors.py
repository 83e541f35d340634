"""The bag package's one error type (docs/architecture.md, "Errors")."""

from __future__ import annotations

__all__ = ["BagError"]


class BagError(ValueError):
    """A bag, or a request on one, cannot be served: missing, truncated or corrupt files, a
    topic it lacks, an unknown type, a bad remap or rate, a closed writer. The message says
    which file or setting and why. Every error of ``mmam_bag`` is one of these (subclasses
    name the part: :class:`~mmam_bag.writer.BagWriteError`,
    :class:`~mmam_bag.playback.PlaybackError`, :class:`~mmam_bag.completeness.CompletenessError`,
    :class:`~mmam_bag.typestore.TypestoreError`)."""
