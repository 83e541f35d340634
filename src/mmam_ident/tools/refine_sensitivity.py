"""How the plant-model refinement (greybox.refine_on_rig_model) depends on the 'known' beam data.

The refinement fits K_t1 (= K_e1), K_1, B_1 through the plant's linear model, taking the beam
(E, I, m, L, M, modal damping) from the rig file as exact. This tool refits the estimation
part of an actuator bag with one of those parameters deliberately wrong and prints the
resulting errors against the rig file (docs/identification.md, "The held slide").

    python src/mmam_ident/tools/refine_sensitivity.py output/identify_actuator/bag
"""

from __future__ import annotations

import argparse
import sys

from mmam_common.rig.params import load_rig_parameters
from mmam_ident.greybox import refine_on_rig_model
from mmam_ident.models import IdentificationError, fit_oe
from mmam_ident.physical import actuator_parameters
from mmam_ident.records import load_record, parse_topic_spec

CASES = (
    ("exact beam data", {}),
    ("E +5 %", {"E": 1.05}),
    ("M +10 %", {"M": 1.10}),
    ("modal damping x2", {"modal_damping": 2.0}),
)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("bag", help="actuator PRBS bag (scripts/identify_actuator.sh)")
    args = parser.parse_args(argv)
    rig = load_rig_parameters()
    try:
        record = load_record(args.bag, parse_topic_spec("mmam/command:coil_voltage", "actuator"),
                             parse_topic_spec("mmam/lvdt:stroke", "actuator"), 0.002, 8.0)
    except IdentificationError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    u, y = record.u[:1000], record.y[:1000]
    start = actuator_parameters(fit_oe(u, y, 2, 2, 1, 0.002), rig).values
    print("beam data in the model   K_t1 error  K_1 error  B_1 error  estimation fit")
    for label, factors in CASES:
        wrong = rig.replace(**{name: getattr(rig, name) * f for name, f in factors.items()})
        estimate = refine_on_rig_model(u, y, wrong, "actuator", 0.002, start)
        errors = [100.0 * (estimate.values[n] / getattr(rig, n) - 1.0) for n in ("Kt1", "K1", "B1")]
        fit = estimate.notes[0].rsplit("fit ", 1)[1].rstrip(").")
        print(f"{label:24s} {errors[0]:+9.1f} % {errors[1]:+8.1f} % {errors[2]:+8.1f} %  {fit}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
