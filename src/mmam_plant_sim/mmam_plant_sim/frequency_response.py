"""Command-line tool: frequency responses of Figs. 4, 6 and 7, analytic and "measured".

``frequency_response --input coil|base --output tip_accel|base_pos [--plot FILE.png]
[--params FILE] [--json]``

``--plot`` writes a Bode plot: magnitude above, phase below (unwrapped along each curve,
:func:`~mmam_plant_sim.dwell_response.bode_phase`). The computation is
:mod:`mmam_plant_sim.dwell_response`; this module is the command line.

* analytic: C (j w I - A)^-1 B + D of the linear model (``model.py``): for ``--input coil``
  with the slide held, as Eq. 9 assumes; for ``--input base`` the full coupled model
  (Eqs. 11-12 corrected) and, dashed, the same with the beam's reaction on the slide
  ignored (Figs. 6-7's dashed curves);
* measured: a sine dwell through :class:`~mmam_plant_sim.simulator.PlantSimulator` (with its
  non-linearities unless ``--linear``) at a set of frequencies, the fundamental fitted by
  least squares and the ZOH / box-car sampling factors divided out (:func:`sine_dwell`),
  plotted as the paper's 'x' marks.

``--json`` prints one object: ``{"input", "output", "unit", "peaks_hz", "analytic",
"reaction_ignored" (base only), "measured", ...}``.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence

from mmam_common.cli import ArgumentParser, add_standard_options, fail, number_in, print_json, run_tool
from mmam_common.rig.params import load_rig_parameters
from mmam_plant_sim.beam import MAX_MODES
from mmam_plant_sim.dwell_response import DEFAULT_DWELL_HZ, INPUTS, OUTPUTS, compute, plot
from mmam_plant_sim.simulator import NonlinearOptions

__all__ = ["main"]


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code (0 ok, 2 bad arguments, parameters or plot path)."""
    parser = ArgumentParser(prog="frequency_response", description=__doc__.splitlines()[0])
    parser.add_argument("--input", required=True, choices=sorted(INPUTS))
    parser.add_argument("--output", required=True, choices=sorted(OUTPUTS))
    parser.add_argument("--plot", metavar="FILE.png", help="write the Bode plot (magnitude and phase)")
    parser.add_argument("--params", metavar="FILE", help="rig parameter YAML (default config/rig.yaml)")
    add_standard_options(parser, "json")
    # Ranges: the model's modes; the amplifiers' +-10 V (above it the dwell measures the
    # saturation, not the plant); below the 250 Hz Nyquist frequency of the 2 ms sampling.
    parser.add_argument("--modes", type=number_in(1, MAX_MODES, integer=True), default=3, metavar="N",
                        help=f"beam modes; [1, {MAX_MODES}] (default 3)")
    parser.add_argument("--amplitude", type=number_in(0.0, 10.0, "V", low_open=True), default=None, metavar="V",
                        help="sine-dwell amplitude; (0, 10] V, the amplifier limit (default 1 V coil, 10 V base)")
    parser.add_argument("--dwell-hz", type=number_in(0.0, 250.0, "Hz", low_open=True, high_open=True), nargs="+",
                        metavar="F", default=list(DEFAULT_DWELL_HZ),
                        help="sine-dwell frequencies, each in (0, 250) Hz (below Nyquist of the 2 ms sampling)")
    parser.add_argument("--linear", action="store_true", help="sine dwell without the non-linearities")
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    if args.plot is not None and not args.plot.lower().endswith(".png"):
        return fail(f"--plot: {args.plot!r} must end in .png")
    if args.plot is not None and not os.path.isdir(os.path.dirname(os.path.abspath(args.plot))):
        return fail(f"--plot: cannot write {args.plot}: no such directory")

    def work() -> int:
        rig = load_rig_parameters(args.params)
        options = NonlinearOptions.linear() if args.linear else NonlinearOptions()
        result = compute(rig, args.input, args.output, args.modes, args.dwell_hz, args.amplitude, options)
        if args.plot:
            try:
                plot(result, args.plot)
            except OSError as exc:
                return fail(f"--plot: cannot write {args.plot}: {exc.strerror or exc}")
            result["plot"] = args.plot
        if args.json:
            return print_json(result, "frequency_response")
        print(f"{result['output']} / {result['input']}: resonance peaks at "
              + ", ".join(f"{f:.3f}" for f in result["peaks_hz"]) + " Hz")
        m = result["measured"]
        for f, mag, ph in zip(m["freq_hz"], m["magnitude"], m["phase_deg"]):
            print(f"  dwell {f:8.3f} Hz: |H| = {mag:.5g} {result['unit']}, phase {ph:7.2f} deg")
        return 0
    return run_tool("frequency_response", work, config_errors=(ValueError,))


if __name__ == "__main__":
    sys.exit(main())
