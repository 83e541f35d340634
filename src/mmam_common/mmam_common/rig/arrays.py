"""The array type of the pure cores (numpy only)."""

from __future__ import annotations

from typing import TypeAlias

import numpy as np
from numpy.typing import NDArray

__all__ = ["FloatArray"]

FloatArray: TypeAlias = NDArray[np.float64]
"""A float64 ndarray: the cores' vectors, matrices and series (shapes and units in each docstring)."""
