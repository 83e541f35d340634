"""Metrics and figures of the impulse (disturbance-rejection) experiment (Section 6).

Pure module: numpy only, plus matplotlib (imported lazily) for :func:`plot_run` and the
bag reader ``mmam_bag.reader`` (imported lazily) for :func:`analyze_bag`. No rclpy.

Metrics (docs/controller.md, "Metrics"), from samples at the control instants ``t_k``:

* ``y_rel = y - y_0``: tip position relative to its value at the last sample before the
  strike (``y_0``; the first sample if none is before it).
* ``peak_y_m = max |y_rel|`` for ``t >= t_strike``.
* ``rms_y_m = sqrt(mean(y_rel^2))`` over ``t_strike <= t <= t_end``.
* ``settling_s``: time from the strike to the last sample with ``|y_rel|`` above the band
  ``settle_fraction * peak_y_m`` (5 %); ``settled`` is false when the last sample is
  still outside the band (``settling_s`` is then the whole post-strike time).
* ``steady_state_error_m``: mean of ``y_rel`` over the last 0.5 s (signed).
* ``peak_stroke_m = max |Y - y|`` over the run; ``stroke_ok``: within the +/-0.18 in stops.
* ``peak_vm_v``, ``peak_vb_v``: ``max |V_m|``, ``max |V_b|`` commanded (after the
  controller's saturation) over the run.
"""

from __future__ import annotations

import functools
import math
import os
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, TypeAlias

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mmam_bag.reader import read_messages
from mmam_common.cli import print_json
from mmam_common.plotting import pyplot
from mmam_common.rig.arrays import FloatArray
from mmam_common.rig.params import load_rig_parameters
from mmam_common.rig.units import INCH_M
from mmam_common.ros import topics
from mmam_experiments.errors import ExperimentError

__all__ = [
    "STEADY_STATE_WINDOW_S",
    "band_cell",
    "median_band",
    "SETTLE_FRACTION",
    "BAG_TOPICS",
    "AnalysisError",
    "compute_metrics",
    "series_from_messages",
    "analyze_bag",
    "plot_run",
    "save_figure",
    "print_table_report",
    "effort_cells",
]

STEADY_STATE_WINDOW_S = 0.5
"""Window at the end of the run over which the steady-state error is averaged [s]."""

SETTLE_FRACTION = 0.05
"""Settling band as a fraction of the peak displacement."""

@functools.cache
def rig_stroke_limit_m() -> float:
    """The proof mass's working range +/- [m] of config/rig.yaml (0.18 in, Section 6.2)."""
    return load_rig_parameters().stroke_limit

BAG_TOPICS = {
    "truth": topics.TRUTH,
    "command": topics.COMMAND,
    "status": topics.CONTROLLER_STATUS,
    "estimate": topics.ESTIMATE,
    "vision": topics.SENSOR_VISION,
    "lvdt": topics.SENSOR_LVDT,
    "encoder": topics.SENSOR_ENCODER,
    "accel": topics.SENSOR_ACCEL,
}
"""The topics the analysis reads from a bag, by role."""

Series: TypeAlias = dict[str, NDArray[Any]]
"""Named sample arrays of one run: float series, plus counters (``watchdog_steps``) and flags."""


class AnalysisError(ExperimentError):
    """The data cannot be analysed (too short, non-finite, missing topics)."""

def _series(name: str, values: ArrayLike, n: int | None = None) -> FloatArray:
    arr = np.asarray(values, dtype=float).reshape(-1)
    if n is not None and arr.size != n:
        raise AnalysisError(f"{name}: expected {n} samples like t, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise AnalysisError(f"{name}: has non-finite samples")
    return arr


def compute_metrics(
    t: ArrayLike,
    y: ArrayLike,
    stroke: ArrayLike,
    coil_voltage: ArrayLike,
    base_voltage: ArrayLike,
    strike_time_s: float,
    *,
    settle_fraction: float = SETTLE_FRACTION,
    steady_window_s: float = STEADY_STATE_WINDOW_S,
    stroke_limit_m: float | None = None,
) -> dict[str, float | bool]:
    """The impulse-experiment metrics (module docstring) of one run.

    Parameters
    ----------
    t : sequence of float, shape (k,)
        Sample times [s], increasing.
    y : shape (k,)
        Absolute tip position [m].
    stroke : shape (k,)
        Proof-mass stroke ``Y - y`` [m] (zeros when clamped).
    coil_voltage, base_voltage : shape (k,)
        Commanded voltages [V], sampled at the same times (the command of step ``t_k``).
    strike_time_s : float
        When the tip was struck [s].

    Raises
    ------
    AnalysisError
        If the series differ in length, are non-finite, not increasing, or hold no sample
        after the strike.
    """
    if stroke_limit_m is None:
        stroke_limit_m = rig_stroke_limit_m()
    t = _series("t", t)
    n = t.size
    y = _series("y", y, n)
    stroke = _series("stroke", stroke, n)
    vm = _series("coil_voltage", coil_voltage, n)
    vb = _series("base_voltage", base_voltage, n)
    if n < 2 or np.any(np.diff(t) <= 0):
        raise AnalysisError("t: needs at least 2 strictly increasing samples")
    if not math.isfinite(strike_time_s):
        raise AnalysisError(f"strike_time_s: {strike_time_s!r} is not finite")
    before = np.nonzero(t < strike_time_s - 1e-12)[0]
    y0 = y[before[-1]] if before.size else y[0]
    after = t >= strike_time_s - 1e-12
    if np.count_nonzero(after) < 2:
        raise AnalysisError(
            f"no samples after the strike at {strike_time_s} s (data ends at {t[-1]:.3f} s)"
        )
    y_rel = y - y0
    post_t, post_y = t[after], y_rel[after]
    peak = float(np.max(np.abs(post_y)))
    rms = float(np.sqrt(np.mean(post_y**2)))
    band = settle_fraction * peak
    outside = np.nonzero(np.abs(post_y) > band)[0]
    if outside.size == 0:
        settling, settled = 0.0, True
    else:
        last = outside[-1]
        settled = last < post_y.size - 1
        settling = float(post_t[last] - strike_time_s)
    window = t >= t[-1] - steady_window_s
    return {
        "peak_y_m": peak,
        "rms_y_m": rms,
        "settling_s": settling,
        "settled": bool(settled),
        "steady_state_error_m": float(np.mean(y_rel[window])),
        "peak_stroke_m": float(np.max(np.abs(stroke))),
        "stroke_ok": bool(np.max(np.abs(stroke)) <= stroke_limit_m * (1 + 1e-9)),
        "peak_vm_v": float(np.max(np.abs(vm))),
        "peak_vb_v": float(np.max(np.abs(vb))),
        "strike_time_s": float(strike_time_s),
        "duration_s": float(t[-1] - t[0]),
    }


def _stamp_s(msg: Any) -> float:
    stamp = msg.header.stamp
    return int(stamp.sec) + int(stamp.nanosec) * 1e-9


def series_from_messages(
    truth: Sequence[Any],
    commands: Sequence[Any],
    *,
    vision: Sequence[Any] = (),
    statuses: Sequence[Any] = (),
    estimates: Sequence[Any] = (),
) -> Series:
    """Align truth and command messages by header stamp into arrays.

    Returns ``{"t", "y", "y_dot", "stroke", "base_position", "coil_voltage",
    "base_voltage", "vision_t", "vision_y", "estimate_t", "estimate_y", "estimate_y_dot",
    "watchdog_steps"}`` (SI); only stamps that have both a truth sample and a command are
    kept (vision and estimate series keep their own stamps).
    """
    by_stamp: dict[float, Any] = {}
    for msg in truth:
        by_stamp[round(_stamp_s(msg), 9)] = msg
    cmd_by_stamp: dict[float, Any] = {}
    for msg in commands:
        cmd_by_stamp.setdefault(round(_stamp_s(msg), 9), msg)
    stamps = sorted(set(by_stamp) & set(cmd_by_stamp))
    if len(stamps) < 2:
        raise AnalysisError(
            f"need truth and command messages with matching stamps; got {len(truth)} truth, "
            f"{len(commands)} command, {len(stamps)} matching"
        )
    tr = [by_stamp[s] for s in stamps]
    cm = [cmd_by_stamp[s] for s in stamps]
    vis = [m for m in vision if getattr(m, "valid", True)]
    watchdog = sum(1 for m in statuses if int(m.state) == 2)
    return {
        "t": np.array(stamps),
        "y": np.array([m.tip_position for m in tr]),
        "y_dot": np.array([m.tip_velocity for m in tr]),
        "stroke": np.array([m.stroke for m in tr]),
        "base_position": np.array([m.base_position for m in tr]),
        "coil_voltage": np.array([m.coil_voltage for m in cm]),
        "base_voltage": np.array([m.base_voltage for m in cm]),
        "vision_t": np.array([_stamp_s(m) for m in vis]),
        "vision_y": np.array([m.position for m in vis]),
        "estimate_t": np.array([_stamp_s(m) for m in estimates]),
        "estimate_y": np.array([m.position for m in estimates]),
        "estimate_y_dot": np.array([m.velocity for m in estimates]),
        "watchdog_steps": np.array(watchdog),
    }


def analyze_bag(
    bag_dir: str | os.PathLike[str],
    *,
    strike_time_s: float | None = None,
    plot_dir: str | os.PathLike[str] | None = None,
    mode: str | None = None,
) -> dict[str, Any]:
    """Metrics (and optionally figures) of an impulse run recorded in a rosbag2 bag.

    Parameters
    ----------
    bag_dir : path-like
        Bag with ``mmam/truth`` and ``mmam/command`` (and ``mmam/controller/status``,
        ``mmam/vision`` for the mode and the vision marks).
    strike_time_s : float, optional
        Strike time; when omitted, one period before the first ``mmam/truth`` sample with a
        non-zero ``external_force`` (a truth sample reports the force of the period that
        ended at its stamp).
    plot_dir : path-like, optional
        Write the Figs. 18-20 style figures there.
    mode : str, optional
        Overrides the mode read from the controller status.

    Raises
    ------
    AnalysisError
        If the bag cannot be read, lacks topics, or holds no strike.
    """

    path = Path(bag_dir)
    if not path.exists():
        raise AnalysisError(f"bag {path}: does not exist")
    wanted = [BAG_TOPICS[k] for k in ("truth", "command", "status", "vision", "estimate")]
    grouped: dict[str, list[Any]] = {name: [] for name in wanted}
    try:
        for item in read_messages(path, topics=wanted):
            grouped.setdefault(item.topic.lstrip("/"), []).append(item.message)
    except AnalysisError:
        raise
    except Exception as exc:  # the reader's own errors, corrupt files
        raise AnalysisError(f"bag {path}: cannot be read: {exc}") from None
    truth, commands = grouped[BAG_TOPICS["truth"]], grouped[BAG_TOPICS["command"]]
    statuses = grouped[BAG_TOPICS["status"]]
    if not truth or not commands:
        raise AnalysisError(
            f"bag {path}: needs {BAG_TOPICS['truth']} and {BAG_TOPICS['command']} "
            f"(found {len(truth)} and {len(commands)} messages)"
        )
    series = series_from_messages(
        truth, commands, vision=grouped[BAG_TOPICS["vision"]], statuses=statuses,
        estimates=grouped[BAG_TOPICS["estimate"]],
    )
    if strike_time_s is None:
        struck = [m for m in truth if m.external_force != 0.0]
        if not struck:
            raise AnalysisError(f"bag {path}: no strike found (external_force is 0 throughout)")
        # A truth sample at t_k reports the force of the period that ended there, so the
        # strike began one period before the first sample that shows it.
        period = float(np.median(np.diff(series["t"])))
        strike_time_s = round(min(_stamp_s(m) for m in struck) - period, 9)
    if mode is None:
        mode = statuses[-1].mode if statuses else "unknown"
    result: dict[str, Any] = {"mode": mode}
    result.update(
        compute_metrics(
            series["t"], series["y"], series["stroke"], series["coil_voltage"],
            series["base_voltage"], strike_time_s,
        )
    )
    result["watchdog_steps"] = int(series["watchdog_steps"])
    if plot_dir is not None:
        result["figures"] = plot_run(series, plot_dir, title=f"mode {mode}", strike_time_s=strike_time_s)
    return result


def plot_run(
    series: Mapping[str, NDArray[Any]],
    plot_dir: str | os.PathLike[str],
    *,
    title: str = "",
    strike_time_s: float | None = None,
    stroke_limit_m: float | None = None,
) -> list[str]:
    """Figures like Figs. 18-20: tip displacement (truth, the Kalman estimate, vision samples
    marked 'x'), velocity (truth and estimate), proof-mass stroke with the +/-0.18 in stops,
    slide displacement, commands. Inches, like the paper. Returns the written file paths."""
    plt = pyplot()

    out = Path(plot_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise AnalysisError(f"plot dir {out}: cannot be created: {exc.strerror}") from None
    t = np.asarray(series["t"])
    t0 = t[0]
    inch = 1.0 / INCH_M
    fig, axes = plt.subplots(5, 1, figsize=(8, 12), sharex=True)
    axes[0].plot(t - t0, series["y"] * inch, label="y (truth)")
    has_estimate = len(series.get("estimate_t", ())) > 0
    if has_estimate:
        t_est = np.asarray(series["estimate_t"]) - t0
        axes[0].plot(t_est, np.asarray(series["estimate_y"]) * inch, lw=0.8, label="estimate")
    if len(series.get("vision_t", ())):
        axes[0].plot(np.asarray(series["vision_t"]) - t0, np.asarray(series["vision_y"]) * inch,
                     "x", ms=4, label="vision")
    axes[0].set_ylabel("end point y [in]")
    axes[0].legend(loc="upper right")
    axes[1].plot(t - t0, series["y_dot"] * inch, label="truth")
    if has_estimate:
        axes[1].plot(t_est, np.asarray(series["estimate_y_dot"]) * inch, lw=0.8, label="estimate")
        axes[1].legend(loc="upper right")
    axes[1].set_ylabel("velocity [in/s]")
    axes[2].plot(t - t0, series["stroke"] * inch)
    limit = rig_stroke_limit_m() if stroke_limit_m is None else stroke_limit_m
    for sign in (1, -1):
        axes[2].axhline(sign * limit * inch, color="r", ls="--", lw=0.8)
    axes[2].set_ylabel("stroke Y - y [in]")
    axes[3].plot(t - t0, series["base_position"] * inch)
    axes[3].set_ylabel("slide X [in]")
    axes[4].plot(t - t0, series["coil_voltage"], label="V_m")
    axes[4].plot(t - t0, series["base_voltage"], label="V_b")
    axes[4].set_ylabel("command [V]")
    axes[4].set_xlabel("time [s]")
    axes[4].legend(loc="upper right")
    if strike_time_s is not None:
        for ax in axes:
            ax.axvline(strike_time_s - t0, color="k", lw=0.5, alpha=0.5)
    fig.suptitle(title)
    fig.tight_layout()
    path = out / "impulse_response.png"
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return [str(path)]


def save_figure(fig: Any, path: str | Path, *, legend_ax: Any = None, dpi: int = 110) -> None:
    """Grid and legend on ``legend_ax`` (if given), tight layout, write ``path`` (its folder made), close."""
    if legend_ax is not None:
        legend_ax.grid(True, alpha=0.3)
        legend_ax.legend(fontsize=8)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    pyplot().close(fig)


def effort_cells(runs: Sequence[Mapping[str, Any]]) -> str:
    """Four cells of a row of the ensembles' tables, in their order: peak stroke [in], peak V_m and
    peak V_b [V] (each median [p10, p90] over ``runs``' metrics), and the end-stop contacts (cases
    with any, steps in all)."""
    contacts = [int(r["end_stop_steps"]) for r in runs]
    return (f"{band_cell([r['peak_stroke_m'] for r in runs], 1.0 / INCH_M)} | "
            f"{band_cell([r['peak_vm_v'] for r in runs], digits=2)} | "
            f"{band_cell([r['peak_vb_v'] for r in runs], digits=2)} | {sum(c > 0 for c in contacts)}, {sum(contacts)}")


def print_table_report(text: str, figure: Path, *, markdown: str | None = None,
                       document: Mapping[str, Any] | None = None, prog: str = "") -> int:
    """A table tool's output: the Markdown ``text`` also into the file ``markdown`` (if named), then
    on stdout either ``document`` and the ``figure``'s path as one strict JSON object (``document``
    given: a ``--json`` run) or ``text`` and a ``figure: PATH`` line. The exit code: 1 when the
    JSON cannot hold the document (:func:`mmam_common.cli.print_json`), else 0."""
    if markdown:
        Path(markdown).write_text(text, encoding="utf-8")
    if document is not None:
        return print_json({**document, "figure": str(figure)}, prog)
    sys.stdout.write(text)
    print(f"figure: {figure}")
    return 0


def median_band(values: Sequence[float]) -> tuple[float, float, float]:
    """(median, p10, p90) of ``values``: the band the docs' tables print."""
    arr = np.asarray(values, dtype=float)
    p10, med, p90 = np.quantile(arr, (0.1, 0.5, 0.9))
    return float(med), float(p10), float(p90)


def band_cell(values: Sequence[float], scale: float = 1.0, digits: int = 3) -> str:
    """``median [p10, p90]`` of ``values`` times ``scale``, ``digits`` decimals: one table cell."""
    med, lo, hi = median_band(values)
    return f"{med * scale:.{digits}f} [{lo * scale:.{digits}f}, {hi * scale:.{digits}f}]"
