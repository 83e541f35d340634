"""Command-line tool: modes of the beam (Eqs. 4-6) and the MMAM actuator (Eq. 20).

``modal_analysis --json [--params FILE] [--modes N]`` prints
``{"modes": [{"beta_L", "freq_hz", "phi_L", ...}, ...], "actuator": {"freq_hz",
"damping_ratio"}}``; without ``--json`` a readable table.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any

from mmam_common.cli import ArgumentParser, add_standard_options, number_in, print_json, run_tool
from mmam_common.rig.params import RigParameters, load_rig_parameters
from mmam_plant_sim.beam import MAX_MODES, solve_modes
from mmam_plant_sim.model import actuator_natural_frequency


def analyse(rig: RigParameters, n_modes: int) -> dict[str, Any]:
    """The JSON-ready report: beam modes (SI) and the actuator's Eq. 20 resonance."""
    modes = solve_modes(rig, n_modes)
    freq, zeta = actuator_natural_frequency(rig)
    return {
        "modes": [
            {
                "beta_L": float(modes.beta_L[i]),
                "freq_hz": float(modes.freq_hz[i]),
                "omega_rad_s": float(modes.omega[i]),
                "phi_L": float(modes.phi_L[i]),
                "dphi2_0": float(modes.dphi2_0[i]),
                "dphi3_0": float(modes.dphi3_0[i]),
                "integral_m_phi": float(modes.integral_m_phi[i]),
                "participation": float(modes.participation[i]),
            }
            for i in range(modes.n_modes)
        ],
        "actuator": {"freq_hz": freq, "damping_ratio": zeta},
        "units": {"freq_hz": "Hz", "phi_L": "1/sqrt(kg)", "participation": "sqrt(kg)"},
    }


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code (0 ok, 2 bad arguments or parameter file)."""
    parser = ArgumentParser(prog="modal_analysis", description=__doc__.splitlines()[0])
    add_standard_options(parser, "json")
    parser.add_argument("--params", metavar="FILE", help="rig parameter YAML (default config/rig.yaml)")
    parser.add_argument("--modes", type=number_in(1, MAX_MODES, integer=True), default=3, metavar="N",
                        help=f"number of modes; [1, {MAX_MODES}] (default 3)")
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)

    def work() -> int:
        rig = load_rig_parameters(args.params)
        report = analyse(rig, args.modes)
        if args.json:
            return print_json(report, "modal_analysis")
        print(f"{'mode':>4} {'beta_L':>10} {'freq [Hz]':>10} {'phi_L':>10} {'Gamma':>10}")
        for i, m in enumerate(report["modes"], start=1):
            print(f"{i:>4} {m['beta_L']:10.5f} {m['freq_hz']:10.4f} {m['phi_L']:10.5f} {m['participation']:10.5f}")
        act = report["actuator"]
        print(f"actuator (Eq. 20, fixed tip): {act['freq_hz']:.4f} Hz, damping ratio {act['damping_ratio']:.4f}")
        return 0
    return run_tool("modal_analysis", work, config_errors=(ValueError,))


if __name__ == "__main__":
    sys.exit(main())
