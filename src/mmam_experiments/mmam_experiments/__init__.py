"""The experiments of the MMAM graph (the top layer: it may import every other package).
Re-exported here: the shared floor (a case, its analysis, the closed loop, the tuning model); the tools live in
runners/, studies/, reports/, checks/ (docs/architecture.md, "The tree")."""

from __future__ import annotations

from mmam_experiments.analysis import (
    BAG_TOPICS,
    SETTLE_FRACTION,
    STEADY_STATE_WINDOW_S,
    AnalysisError,
    analyze_bag,
    band_cell,
    compute_metrics,
    median_band,
    plot_run,
    save_figure,
    series_from_messages,
)
from mmam_experiments.case import (
    GRAPH_NODES,
    MAX_DURATION_S,
    WAITED_NODES,
    ImpulseCase,
    add_case_arguments,
    node_parameters,
    paper_case,
    write_rig_variant,
)
from mmam_experiments.closed_loop import (
    CaseRun,
    run_case,
)
from mmam_experiments.errors import (
    ExperimentError,
)
from mmam_experiments.simulation import (
    ImpulseRun,
    plant_options,
    simulate_impulse,
)
from mmam_experiments.tuning import (
    FREE_WEIGHTS,
    TuningResult,
    tune_weights,
    tuning_objective,
)

__all__ = [
    "AnalysisError",
    "BAG_TOPICS",
    "CaseRun",
    "ExperimentError",
    "FREE_WEIGHTS",
    "GRAPH_NODES",
    "ImpulseCase",
    "ImpulseRun",
    "MAX_DURATION_S",
    "SETTLE_FRACTION",
    "STEADY_STATE_WINDOW_S",
    "TuningResult",
    "WAITED_NODES",
    "add_case_arguments",
    "analyze_bag",
    "band_cell",
    "compute_metrics",
    "median_band",
    "node_parameters",
    "paper_case",
    "plant_options",
    "plot_run",
    "run_case",
    "save_figure",
    "series_from_messages",
    "simulate_impulse",
    "tune_weights",
    "tuning_objective",
    "write_rig_variant",
]
