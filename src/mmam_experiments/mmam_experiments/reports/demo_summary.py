"""``demo_summary``: the summary of the demo's runs (scripts/demo.sh), with the paper's ratio.

Usage: ``demo_summary OUT_DIR`` (reads ``OUT_DIR/<run>/metrics.json`` of the five graph runs and
``OUT_DIR/ensemble/bands.json``, the ensemble's JSON, when it is there).

The paper (Section 6.2) says disturbance rejection with both actuators is "about 2.5 times
better" than with the base motor only, comparing Figs 19(a) and 20(a); it does not name the
metric. We report the ratio base_integral / mmam of the peak end-point displacement and of
its RMS after the strike (definitions: docs/controller.md, "Metrics"), and say from the runs'
own numbers why the ratio is not the paper's (docs/controller.md, "The paper's ...").
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mmam_common.rig.params import load_rig_parameters

RUNS = (
    ("base", "Fig. 18"),
    ("base_integral", "Fig. 19"),
    ("mmam", "Fig. 20"),
    ("base_integral_tuned", "Fig. 19, tuned"),
    ("mmam_tuned", "Fig. 20, tuned"),
)
COLUMNS = (
    ("peak_y_m", "peak y [mm]", 1e3),
    ("rms_y_m", "rms y [mm]", 1e3),
    ("settling_s", "settling [s]", 1.0),
    ("steady_state_error_m", "steady-state error [mm]", 1e3),
    ("peak_stroke_m", "peak stroke [mm]", 1e3),
    ("peak_vm_v", "peak V_m [V]", 1.0),
    ("peak_vb_v", "peak V_b [V]", 1.0),
)


def _cell(value: float | None, scale: float) -> str:
    if value is None:
        return "n/a"
    scaled = value * scale
    # A clamped proof mass reports round-off strokes (1e-22 mm): print them as 0.
    return "0" if abs(scaled) < 1e-9 else f"{scaled:.3g}"


def _ratio(a: float | None, b: float | None) -> float | None:
    return a / b if a and b else None


def summary_lines(metrics: dict[str, dict[str, Any]], ensemble: dict[str, Any] | None = None,
                  ensemble_table: str = "") -> list[str]:
    """The summary (markdown lines) of the runs' metrics, keyed by run name (RUNS).

    ``ensemble`` (the ``ensemble --json`` document) adds the family's ratio bands to the
    discussion, ``ensemble_table`` its band table.
    """
    rig = load_rig_parameters()
    stroke_limit_m, amp_limit_v = rig.stroke_limit, rig.base_command_limit
    header = "| mode | paper | " + " | ".join(label for _, label, _ in COLUMNS) + " | settled | watchdog steps |"
    lines = [header, "|" + "---|" * (len(COLUMNS) + 4)]
    for mode, fig in RUNS:
        m = metrics[mode]
        cells = [_cell(m.get(key), scale) for key, _, scale in COLUMNS]
        cells += [str(m.get("settled", "n/a")), str(m.get("watchdog_steps", "n/a"))]
        lines.append(f"| {mode} | {fig} | " + " | ".join(cells) + " |")
    lines.insert(0, "Graph runs (seven processes each, beam_view included; one case: the default seeds, 0.05 N s at 0.5 s):")
    lines.insert(1, "")
    lines += [
        "",
        "Metric: y is the true end-point position from mmam/truth relative to its value just before "
        "the strike; peak = max |y| after the strike, rms = RMS of y from the strike to the end of "
        "the run; the paper's ratio is read as base_integral / mmam (Fig. 19(a) vs Fig. 20(a)).",
        "",
    ]
    for suffix, what in (("", "paper's weights"), ("_tuned", "tuned weights")):
        for key, label in (("peak_y_m", "peak y"), ("rms_y_m", "rms y")):
            ratio = _ratio(metrics["base_integral" + suffix].get(key), metrics["mmam" + suffix].get(key))
            if ratio is not None:
                lines.append(f"- {what}: ratio base_integral / mmam of {label}: {ratio:.2f} (paper: about 2.5)")
        lines.append(
            f"- {what}: mmam proof-mass stroke within +/-0.18 in: {metrics['mmam' + suffix].get('stroke_ok')}"
        )
    for mode in ("base_integral", "mmam"):
        ratio = _ratio(metrics[mode + "_tuned"].get("rms_y_m"), metrics[mode].get("rms_y_m"))
        if ratio is not None:
            lines.append(f"- {mode}: rms y with tuned weights / paper's weights: {ratio:.2f}")
    if ensemble is not None:
        n = ensemble.get("n")
        lines += ["", f"Ensemble ({n} cases: strike time, impulse +/-20 %, friction +/-20 %, sensor seeds; "
                  "median [10 %, 90 %]):", ""]
        if ensemble_table:
            lines += ensemble_table.rstrip("\n").splitlines()
        for key, band in sorted(ensemble.get("ratios", {}).items()):
            if key in ("base_integral/mmam", "base_integral_tuned/mmam_tuned"):
                for metric, label in (("peak_y_m", "peak y"), ("rms_y_m", "rms y")):
                    b = band[metric]
                    lines.append(f"- ensemble: ratio {key} of {label}: {b['median']:.2f} "
                                 f"[{b['p10']:.2f}, {b['p90']:.2f}] (paper: about 2.5)")
    bi, base, mm_t = metrics["base_integral"], metrics["base"], metrics["mmam_tuned"]
    lines += ["", "Why the ratio is not the paper's 2.5 (details: docs/controller.md):"]
    if bi.get("peak_vb_v", 0.0) >= amp_limit_v - 1e-9 and bi.get("peak_y_m", 0.0) > base.get("peak_y_m", 0.0):
        lines.append(
            f"- paper's weights: base_integral (R = 1e-5) drives V_b into the +/-{amp_limit_v:g} V clip and its peak "
            f"({bi['peak_y_m'] * 1e3:.3g} mm) is worse than base-only's ({base['peak_y_m'] * 1e3:.3g} mm), "
            "so the paper-weight ratio measures saturation, not the proof mass."
        )
    if mm_t.get("peak_stroke_m") is not None and mm_t.get("peak_vm_v") is not None:
        lines.append(
            f"- tuned weights: the MMAM uses {mm_t['peak_stroke_m'] * 1e3:.3g} mm of its "
            f"{stroke_limit_m * 1e3:.3g} mm stroke ({mm_t['peak_stroke_m'] / stroke_limit_m:.0%}) but only "
            f"{mm_t['peak_vm_v']:.2g} V of the coil's {rig.coil_command_limit:g} V: the stroke, not the coil's force, caps the "
            "momentum the proof mass can take from the strike."
        )
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point ``demo_summary``."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if len(argv) != 1:
        print("usage: demo_summary OUT_DIR", file=sys.stderr)
        return 2
    out = Path(argv[0])
    metrics = {}
    for mode, _ in RUNS:
        path = out / mode / "metrics.json"
        try:
            metrics[mode] = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            print(f"error: cannot read {path}: {exc}", file=sys.stderr)
            return 2
        if not isinstance(metrics[mode], dict):
            print(f"error: {path}: expected one JSON object", file=sys.stderr)
            return 2
    ensemble, table = None, ""
    bands = out / "ensemble" / "bands.json"
    if bands.exists():
        try:
            ensemble = json.loads(bands.read_text())
            table = (out / "ensemble" / "bands.md").read_text() if (out / "ensemble" / "bands.md").exists() else ""
        except (OSError, ValueError) as exc:
            print(f"error: cannot read {bands}: {exc}", file=sys.stderr)
            return 2
    print("\n".join(summary_lines(metrics, ensemble, table)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
