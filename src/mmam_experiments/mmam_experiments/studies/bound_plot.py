"""The plot of ``rejection_bound --plot``: the optimal trajectory beside the LQR runs."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mmam_common.plotting import pyplot
from mmam_common.rig.units import INCH_M
from mmam_experiments.analysis import save_figure
from mmam_experiments.studies.bound import FloatArray, RejectionBound

__all__ = ["plot_bound"]


def plot_bound(bound: RejectionBound, lqr_runs: dict[str, dict[str, FloatArray]], path: str | Path,
               show_s: float = 2.0) -> None:
    """The optimal trajectory beside the LQR runs: y, stroke, V_m, V_b over the first ``show_s``."""
    plt = pyplot()

    inch = 1.0 / INCH_M
    fig, axes = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    runs = {"bound (optimal, knows the strike)": bound.series, **lqr_runs}
    for label, s in runs.items():
        keep = s["t"] <= show_s
        t = s["t"][keep]
        style = {"lw": 2.0, "color": "k"} if label.startswith("bound") else {"lw": 1.0}
        axes[0].plot(t, s["y"][keep] * inch, label=label, **style)
        axes[1].plot(t, s["stroke"][keep] * inch, **style)
        axes[2].plot(t, s.get("V_m", np.zeros_like(s["t"]))[keep], **style)
        axes[3].plot(t, s["V_b"][keep], **style)
    lim = bound.metrics["peak_stroke_m"] * inch if bound.plant == "mmam" else 0.18
    for sign in (1, -1):
        axes[1].axhline(sign * lim, color="r", ls=":", lw=0.8)
    axes[0].set_ylabel("tip y [in]")
    axes[1].set_ylabel("stroke [in]")
    axes[2].set_ylabel("V_m [V]")
    axes[3].set_ylabel("V_b [V]")
    axes[3].set_xlabel("time after the strike [s]")
    axes[0].set_title(f"Impulse {bound.impulse_Ns:g} N s, linear plant: the bound beside LQR designs")
    for ax in axes[1:]:
        ax.grid(True, alpha=0.3)
    save_figure(fig, path, legend_ax=axes[0])
