"""Rig parameter loading, conversion to SI and validation."""

import copy
import math

import pytest
import yaml

from mmam_common.rig.params import default_rig_file, load_rig_parameters, rig_from_paper_units
from mmam_common.rig.validation import ParameterError, ParamSpec, validate_values


@pytest.fixture()
def document():
    return yaml.safe_load(default_rig_file().read_text())


def test_default_file_loads_and_is_si():
    rig = load_rig_parameters()
    assert rig.m_c == pytest.approx(0.3000, rel=1e-4)  # 0.6614 lbm
    assert rig.L == pytest.approx(29 * 0.0254)
    assert rig.K1 == pytest.approx(0.68771 * 4.4482216152605 / 0.0254)
    assert rig.E == pytest.approx(10.5e6 * 6894.757293168361)
    assert rig.EI == pytest.approx(rig.E * rig.I)
    assert rig.stroke_limit == pytest.approx(0.18 * 0.0254)


def test_table1_transducer_constants_agree_in_si():
    # A voice coil's back-EMF constant [V/(m/s)] equals its force constant [N/A] in SI:
    # the paper's Table 1 values, identified separately, agree to 0.01 %.
    rig = load_rig_parameters()
    assert rig.Ke1 == pytest.approx(rig.Kt1, rel=2e-4)


def test_beam_mass_per_length_matches_aluminium_cross_section():
    rig = load_rig_parameters()
    area = (1.5 * 0.0254) * (0.125 * 0.0254)
    assert rig.m / area == pytest.approx(2700, rel=0.01)  # kg/m^3 of aluminium
    assert rig.I == pytest.approx((1.5 * 0.0254) * (0.125 * 0.0254) ** 3 / 12, rel=1e-4)


def test_derived_drive_quantities():
    rig = load_rig_parameters()
    assert rig.meters_per_motor_rad == pytest.approx(0.0381 / 76.4385)
    assert rig.slide_equivalent_mass == pytest.approx(rig.J * (76.4385 / 0.0381) ** 2)


@pytest.mark.parametrize(
    ("section", "key", "bad", "message"),
    [
        ("table1", "m_c", -0.5, r"m_c: value .* must be > 0"),
        ("table1", "R1", 0.0, r"R1: value 0.0 must be > 0"),
        ("table2", "J", float("nan"), r"J: value nan is not finite"),
        ("table2", "E", float("inf"), r"E: value inf is not finite"),
        ("table2", "N", "many", r"N: expected a number, got 'many'"),
        ("choices", "modal_damping", 1.5, r"modal_damping: value 1.5 must be in \[0, 1\)"),
        ("choices", "B2", -1e-3, r"B2: value .* must be >= 0"),
    ],
)
def test_bad_values_name_the_parameter(document, section, key, bad, message):
    doc = copy.deepcopy(document)
    doc[section][key]["value"] = bad
    with pytest.raises(ParameterError, match=message):
        rig_from_paper_units(doc)


def test_missing_entry_and_unknown_unit(document):
    doc = copy.deepcopy(document)
    del doc["table1"]["K1"]
    with pytest.raises(ParameterError, match=r"K1: missing entry table1.K1"):
        rig_from_paper_units(doc)
    doc = copy.deepcopy(document)
    doc["table1"]["K1"]["unit"] = "lbf/furlong"
    with pytest.raises(ParameterError, match=r"K1: unknown unit 'lbf/furlong'"):
        rig_from_paper_units(doc)


def test_stiction_below_coulomb_is_rejected(document):
    doc = copy.deepcopy(document)
    doc["choices"]["stiction"]["value"] = 0.1
    doc["choices"]["coulomb_friction"]["value"] = 0.2
    with pytest.raises(ParameterError, match=r"stiction: breakaway force"):
        rig_from_paper_units(doc)


def test_file_errors_name_the_file(tmp_path):
    missing = tmp_path / "nope.yaml"
    with pytest.raises(ParameterError, match=r"cannot read .*nope.yaml"):
        load_rig_parameters(missing)
    broken = tmp_path / "broken.yaml"
    broken.write_text("table1: [unclosed\n")
    with pytest.raises(ParameterError, match=r"broken.yaml is not valid YAML at line 2, column 1: ") as info:
        load_rig_parameters(broken)
    assert "\n" not in str(info.value)
    bad = tmp_path / "bad.yaml"
    doc = yaml.safe_load(default_rig_file().read_text())
    doc["table1"]["M"]["value"] = -1
    bad.write_text(yaml.safe_dump(doc))
    with pytest.raises(ParameterError, match=r"M: value -1.0 must be >= 0 \(in .*bad.yaml\)"):
        load_rig_parameters(bad)


def test_replace_validates_again():
    rig = load_rig_parameters()
    assert rig.replace(M=0.0).M == 0.0
    with pytest.raises(ParameterError, match="K1"):
        rig.replace(K1=-1.0)


SPECS = (
    ParamSpec("gain", 1.0, 0.0, 10.0, "V/m", "a gain"),
    ParamSpec("count", 3, 1, 100, "", "a count"),
    ParamSpec("enabled", True),
    ParamSpec("mode", "base"),
)


def test_validate_values_fills_defaults_and_converts():
    values = validate_values(SPECS, {"gain": 2, "count": 4.0})
    assert values == {"gain": 2.0, "count": 4, "enabled": True, "mode": "base"}
    assert isinstance(values["gain"], float) and isinstance(values["count"], int)


@pytest.mark.parametrize(
    ("values", "message"),
    [
        ({"gain": 11.0}, r"gain: value 11.0 is above the maximum 10.0 V/m"),
        ({"gain": -0.1}, r"gain: value -0.1 is below the minimum 0.0"),
        ({"gain": math.nan}, r"gain: value nan is not finite"),
        ({"gain": "x"}, r"gain: expected a number"),
        ({"count": 2.5}, r"count: expected an integer"),
        ({"enabled": 1}, r"enabled: expected true/false"),
        ({"mode": 3}, r"mode: expected a string"),
        ({"gian": 1.0}, r"gian: unknown parameter"),
    ],
)
def test_validate_values_rejects(values, message):
    with pytest.raises(ParameterError, match=message):
        validate_values(SPECS, values)


def test_cached_rig_parameters_reads_a_file_once_and_again_when_it_changes(tmp_path, document):
    from mmam_common.rig.params import cached_rig_parameters
    path = tmp_path / "rig.yaml"
    path.write_text(yaml.safe_dump(document))
    first = cached_rig_parameters(path)
    assert first == load_rig_parameters(path)
    assert cached_rig_parameters(str(path)) is first  # the same file: not parsed again
    changed = copy.deepcopy(document)
    changed["choices"]["stiction"]["value"] = 2.0 * float(document["choices"]["stiction"]["value"])
    path.write_text(yaml.safe_dump(changed))  # at once, maybe within the clock's tick: the text is the key
    again = cached_rig_parameters(path)
    assert again.stiction == pytest.approx(2.0 * first.stiction)
    assert cached_rig_parameters() == load_rig_parameters()


def test_cached_rig_parameters_names_a_missing_file(tmp_path):
    from mmam_common.rig.params import cached_rig_parameters
    with pytest.raises(ParameterError, match="cannot read .*absent.yaml"):
        cached_rig_parameters(tmp_path / "absent.yaml")
