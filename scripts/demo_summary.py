"""Summary table of the demo's three runs (scripts/demo.sh), with the paper's ratio.

Usage: python scripts/demo_summary.py OUT_DIR   (reads OUT_DIR/<run>/metrics.json)

The paper (Section 6.2) says disturbance rejection with both actuators is "about 2.5 times
better" than with the base motor only, comparing Figs 19(a) and 20(a); it does not name the
metric. We report the ratio base_integral / mmam of the peak end-point displacement and of
its RMS after the strike.
"""

import json
import sys
from pathlib import Path

MODES = (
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


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print("usage: demo_summary.py OUT_DIR", file=sys.stderr)
        return 2
    out = Path(argv[1])
    metrics = {}
    for mode, _ in MODES:
        path = out / mode / "metrics.json"
        try:
            metrics[mode] = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            print(f"error: cannot read {path}: {exc}", file=sys.stderr)
            return 2
    header = "| mode | paper | " + " | ".join(label for _, label, _ in COLUMNS) + " |"
    lines = [header, "|" + "---|" * (len(COLUMNS) + 2)]
    for mode, fig in MODES:
        cells = []
        for key, _, scale in COLUMNS:
            value = metrics[mode].get(key)
            cells.append("n/a" if value is None else f"{value * scale:.3g}")
        lines.append(f"| {mode} | {fig} | " + " | ".join(cells) + " |")
    lines.append("")
    for suffix, what in (("", "paper's weights"), ("_tuned", "tuned weights")):
        for key, label in (("peak_y_m", "peak y"), ("rms_y_m", "rms y")):
            a = metrics["base_integral" + suffix].get(key)
            b = metrics["mmam" + suffix].get(key)
            if a and b:
                lines.append(
                    f"- {what}: ratio base_integral / mmam of {label}: {a / b:.2f} (paper: about 2.5)"
                )
        lines.append(
            f"- {what}: mmam proof-mass stroke within +/-0.18 in: {metrics['mmam' + suffix].get('stroke_ok')}"
        )
    for mode in ("base_integral", "mmam"):
        a, b = metrics[mode].get("rms_y_m"), metrics[mode + "_tuned"].get("rms_y_m")
        if a and b:
            lines.append(f"- {mode}: rms y with tuned weights / paper's weights: {b / a:.2f}")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
