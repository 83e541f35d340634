"""The plant simulator's one error type (docs/architecture.md, "Errors")."""

from __future__ import annotations

__all__ = ["PlantError"]


class PlantError(ValueError):
    """A value handed to the plant's cores is impossible: a non-finite input or sample, a
    negative noise level, a step of zero length, a time that goes backwards. The message
    starts with the name of the value. (A bad *configuration* value, a ROS parameter or a
    rig-file entry, is a :class:`mmam_common.rig.validation.ParameterError` instead.)"""
