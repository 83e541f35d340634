"""paper_claims: the fast claims run here (issue 11); the slow ones are checked by the CI smoke
through ``reproduce --check paper_claims``."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from mmam_common.rig.params import load_rig_parameters
from mmam_experiments.reports import claims as claim_library
from mmam_experiments.reports import paper_claims
from mmam_plant_sim.beam import solve_modes

SEED = Path(__file__).resolve().parents[3].parent / "shared" / "seeds" / "000_55924c3756268c1d.txt"


def test_the_fast_claims_as_json_have_every_key_and_a_known_status(capsys):
    assert paper_claims.main(["--fast", "--json"]) == 0
    claims = json.loads(capsys.readouterr().out)
    assert len(claims) == sum(c.fast for c in claim_library.CLAIMS) >= 6
    for claim in claims:
        assert set(claim) == set(claim_library.KEYS)
        assert claim["status"] in claim_library.STATUSES
        assert isinstance(claim["seed_line"], int) and claim["command"]
    by_claim = {c["claim"].split(":")[0]: c for c in claims}
    assert by_claim["Eq. 9 / Fig. 4"]["status"] == "reproduced"


@pytest.mark.skipif(not SEED.is_file(), reason="the paper is not next to this checkout")
def test_each_seed_line_holds_what_the_claim_quotes():
    lines = SEED.read_text(encoding="utf-8").splitlines()
    quotes = {"third_mode_share": "0.14459", "ten_times": "10 times larger", "kalman_eq25": "N^3T^4/3",
              "arx_worst_actuator": "worst", "oe_better_than_armax": "slightly better", "arx_best_base": "best fit",
              "fig18_steady_state": "does not return", "fig19_lower_peaks": "peak values",
              "two_and_a_half_times": "2.5 times", "eq9_peaks": "four peaks"}
    assert set(claim_library.SEED_LINES) == {c.name for c in claim_library.CLAIMS}
    for name, quote in quotes.items():
        line = claim_library.SEED_LINES[name]
        assert quote in lines[line - 1], (name, line)


def test_the_third_mode_share_is_the_modal_impulse_amplitude_ratio():
    rig = load_rig_parameters()
    modes = solve_modes(rig, 3)
    # tip impulse I: q_i = phi_i(L) I sin(w_i t) / w_i, tip share phi_i(L)^2 / w_i
    expected = 100 * (modes.phi_L[2] ** 2 / modes.omega[2]) / (modes.phi_L[0] ** 2 / modes.omega[0])
    assert claim_library.third_mode_share(rig) == pytest.approx(expected, rel=1e-12)
    # A stiffer third mode (larger w_3) has a smaller share: 1/w scaling.
    assert 0.1 < expected < 0.2


def test_the_ten_times_band_is_where_the_response_ratio_is_at_least_ten():
    from mmam_plant_sim.model import build_linear_model, frequency_response

    rig = load_rig_parameters()
    band = claim_library.ten_times_band(rig)
    model = build_linear_model(rig, 3)
    for low, high in band["intervals_hz"]:
        f = np.geomspace(low, high, 50)
        ratio = np.abs(frequency_response(model, "V_m", "y_ddot", f)) / np.abs(frequency_response(model, "V_b", "y_ddot", f))
        assert np.all(ratio >= 10 * (1 - 1e-3))  # the interval edges are grid points
    below = band["intervals_hz"][0][0] * 0.9
    r = (abs(frequency_response(model, "V_m", "y_ddot", [below])[0])
         / abs(frequency_response(model, "V_b", "y_ddot", [below])[0]))
    assert r < 10 and band["peak_ratio"] > 10 and not math.isnan(band["crossover_hz"])


def test_a_claim_refuses_an_unknown_status_and_the_table_escapes_pipes():
    with pytest.raises(ValueError, match="status: 'maybe' is not one of reproduced, not_reproduced, not_checkable"):
        claim_library.Claim("c", 1, "p", "o", "maybe", "w", "cmd")
    text = claim_library.markdown([claim_library.Claim("a|b", 1, "p", "|H|", "reproduced", "w", "x --a|b")])
    row = text.splitlines()[2]
    assert row.count(" | ") == 6 and "a\\|b" in row and "`x --a\\|b`" in row
