"""The experiments package's one error type (docs/architecture.md, "Errors")."""

from __future__ import annotations

__all__ = ["ExperimentError"]


class ExperimentError(ValueError):
    """An experiment could not run or be analysed: a graph that stalled or a node that failed,
    data too short or non-finite to analyse, a bag without the topics a run needs. Every error
    of ``mmam_experiments`` is one of these (``AnalysisError`` names the analysis part)."""
