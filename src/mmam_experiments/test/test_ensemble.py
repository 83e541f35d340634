"""The ensemble: its seeded family, its bands and ratios, its command line."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mmam_controller.design import paper_weights
from mmam_experiments.studies import ensemble
from mmam_experiments.studies.ensemble import Variant, band, run_ensemble, sample_cases


def test_the_family_is_seeded_and_within_its_ranges():
    samples = sample_cases(200, seed=5)
    assert sample_cases(200, seed=5) == samples
    assert sample_cases(3, seed=5) == samples[:3]  # sample i depends on (seed, i) only
    assert sample_cases(3, seed=6) != samples[:3]
    strike = np.array([s.strike_time_s for s in samples])
    assert strike.min() >= 0.4 and strike.max() <= 1.0
    np.testing.assert_allclose(strike / 0.002, np.round(strike / 0.002), atol=1e-9)  # on the 2 ms grid
    impulse = np.array([s.impulse_Ns for s in samples])
    assert 0.04 <= impulse.min() and impulse.max() <= 0.06 and impulse.std() > 0.004
    for name in ("stiction_factor", "coulomb_factor"):
        values = np.array([getattr(s, name) for s in samples])
        assert 0.8 <= values.min() and values.max() <= 1.2
    assert len({s.seeds for s in samples}) == 200


def test_band_is_numpys_10_50_90_quantiles():
    assert band(range(11)) == {"p10": 1.0, "median": 5.0, "p90": 9.0}
    assert band([2.0]) == {"p10": 2.0, "median": 2.0, "p90": 2.0}
    assert all(np.isnan(v) for v in band([]).values())


@pytest.mark.graph
def test_a_small_ensemble_runs_pairs_and_reports(tmp_path):
    variants = [Variant("base", "base", paper_weights("base")), Variant("mmam", "mmam", paper_weights("mmam"))]
    result = run_ensemble(variants, 2, seed=1, jobs=2, duration_s=1.5, rig_dir=tmp_path, progress=False)
    assert [len(result.metrics[v.label]) for v in variants] == [2, 2]
    bands = result.bands()
    assert set(bands) == {"base", "mmam"} and bands["base"]["peak_stroke_m"]["median"] == 0.0
    ratios = result.ratios()["base/mmam"]["peak_y_m"]
    expected = sorted(result.metrics["base"][i]["peak_y_m"] / result.metrics["mmam"][i]["peak_y_m"] for i in range(2))
    assert ratios["median"] == pytest.approx(np.mean(expected))
    # one worker gives the same numbers (each case is independent and seeded)
    serial = run_ensemble(variants, 2, seed=1, jobs=1, duration_s=1.5, rig_dir=tmp_path, progress=False)
    assert serial.metrics == result.metrics
    text = ensemble.markdown_tables(result, [("base", "mmam")])
    assert "| base | " in text and "| base/mmam |" in text


def test_command_line(tmp_path, capsys, usage_error):
    weights = tmp_path / "w.json"
    weights.write_text(json.dumps({"weights": paper_weights("mmam").as_dict()}))
    code = ensemble.main(["--n", "1", "--duration", "1.5", "--quiet", "--json", "--jobs", "1",
                          "--variant", f"mine:mmam:{weights}", "--out", str(tmp_path / "out")])
    assert code == 0
    document = json.loads(capsys.readouterr().out)
    assert document["n"] == 1 and document["variants"][0]["label"] == "mine"
    assert (tmp_path / "out" / "results.json").exists()
    for argv, match in (  # argparse errors: one line, exit 2
        (["--variant", "x:fast"], "mode 'fast' is not one of"),
        (["--variant", f"x:mmam:{tmp_path / 'missing.json'}"], "cannot be read"),
        (["--duration", "0.5"], "argument --duration: must be in (1, 60] s, got 0.5"),
        (["--n", "0", "--quiet"], "argument --n: must be in [1, 100000], got 0"),
    ):
        assert match in usage_error(ensemble.main, argv)
    for argv, match in (  # checked values: one line, exit 2
        (["--ratio", "base/zzz", "--quiet"], "--ratio: 'base/zzz' names a variant not run"),
    ):
        assert ensemble.main(argv) == 2
        err = capsys.readouterr().err
        assert match in err and err.startswith("error: "), err


def test_rig_variants_scale_the_source_file_as_it_is_now(tmp_path):
    # write_rig_variant parses its source once per process: each variant must still scale the
    # source's own values (not an earlier variant's), and a rewritten source must be read again.
    import yaml

    from mmam_common.rig.params import default_rig_file, load_rig_parameters
    from mmam_experiments.case import write_rig_variant
    source = tmp_path / "source.yaml"
    document = yaml.safe_load(default_rig_file().read_text(encoding="utf-8"))
    source.write_text(yaml.safe_dump(document), encoding="utf-8")
    base = load_rig_parameters(source)
    first = load_rig_parameters(write_rig_variant(tmp_path / "a.yaml", stiction_factor=2.0, source=source))
    second = load_rig_parameters(write_rig_variant(tmp_path / "b.yaml", stiction_factor=2.0, source=source))
    assert first.stiction == second.stiction == pytest.approx(2.0 * base.stiction, rel=1e-15)
    document["choices"]["stiction"]["value"] = 3.0 * float(document["choices"]["stiction"]["value"])
    source.write_text(yaml.safe_dump(document), encoding="utf-8")  # at once: the text is the key
    third = load_rig_parameters(write_rig_variant(tmp_path / "c.yaml", stiction_factor=2.0, source=source))
    assert third.stiction == pytest.approx(6.0 * base.stiction, rel=1e-15)
