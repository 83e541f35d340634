"""The two amplifier variants (docs/model.md "Amplifiers"): voltage (Fig. 3) and current (Section 2)."""

import numpy as np
import pytest
import yaml
from scipy import signal

from mmam_common.rig.params import default_rig_file, load_rig_parameters
from mmam_common.rig.validation import ParameterError
from mmam_plant_sim.model import actuator_natural_frequency, build_linear_model, coil_current, frequency_response
from mmam_plant_sim.simulator import NonlinearOptions, PlantSimulator

RIG = load_rig_parameters()
CURRENT = RIG.replace(amplifier="current")


def test_the_current_bench_is_eq_20_without_back_emf_damping():
    # Current loop: m_c s'' + B1 s' + K1 s = Kt1 G1 u; the back EMF takes voltage, not force.
    sim = PlantSimulator(CURRENT, options=NonlinearOptions.linear(), hold_housing=True)
    gain = CURRENT.coil_gain
    num, den = [CURRENT.Kt1 * gain / CURRENT.m_c], [1.0, CURRENT.B1 / CURRENT.m_c, CURRENT.K1 / CURRENT.m_c]
    bd, ad, _ = signal.cont2discrete((num, den), 0.002, method="zoh")
    u = np.repeat(np.random.default_rng(2).choice([-1.0, 1.0], size=80), 5)
    s = []
    for value in u:
        s.append(sim.outputs().stroke)
        out = sim.step(0.002, value, 0.0)
        assert out.coil_current == pytest.approx(gain * value)
    np.testing.assert_allclose(s, signal.lfilter(bd.ravel(), ad, u), rtol=0, atol=1e-9 * np.max(np.abs(s)))
    # Less damping than the voltage amplifier's: zeta = B1 / (2 sqrt(K1 m_c)).
    assert actuator_natural_frequency(CURRENT)[1] == pytest.approx(RIG.B1 / (2 * np.sqrt(RIG.K1 * RIG.m_c)))
    assert actuator_natural_frequency(CURRENT)[1] < actuator_natural_frequency(RIG)[1]


def test_the_stall_assumption_keeps_the_force_per_volt_and_the_limit():
    # G = 1/R and I_max = 10 V / R: at rest a volt gives the same force, the clip is at 10 V.
    assert CURRENT.coil_gain == pytest.approx(1 / RIG.R1) and CURRENT.base_gain == pytest.approx(1 / RIG.R2)
    assert CURRENT.coil_command_limit == pytest.approx(RIG.amp_limit_coil)
    assert CURRENT.base_command_limit == pytest.approx(RIG.amp_limit_base)
    for rig in (RIG, CURRENT):
        # the slide's force per volt at DC: X'' response to V_b with the slide stuck at rest
        model = build_linear_model(rig, 3)
        b = model.B[:, model.input_names.index("V_b")]
        assert np.max(np.abs(b)) == pytest.approx(np.max(np.abs(build_linear_model(RIG, 3).B[:, 1])))
    # The base with a current amplifier has only B2 as damping: a much slower pole.
    slow = [min(-e.real for e in np.linalg.eigvals(build_linear_model(r, 3).A) if abs(e) > 1e-9 and abs(e.imag) < 1e-9)
            for r in (RIG, CURRENT)]
    assert slow[1] < slow[0] / 2


def test_a_stated_transconductance_and_limit_set_the_command_clip():
    rig = RIG.replace(amplifier="current", coil_transconductance=0.5, coil_current_limit=1.0)
    assert rig.coil_command_limit == pytest.approx(2.0)  # 1 A / 0.5 A/V
    sim = PlantSimulator(rig)
    assert sim.applied_voltages(5.0, 0.0)[0] == pytest.approx(2.0)
    assert coil_current(rig, 2.0, 0.3) == pytest.approx(1.0)  # no back EMF in the current
    assert coil_current(RIG, 2.0, 0.3) == pytest.approx((2.0 - RIG.Ke1 * 0.3) / RIG.R1)
    # A voltage-amplifier rig ignores the current-amplifier entries.
    assert RIG.replace(coil_transconductance=0.5).coil_command_limit == RIG.amp_limit_coil


def test_the_coil_to_tip_response_differs_only_through_the_damping():
    f = [1.0, 3.0, 10.0]
    voltage = frequency_response(build_linear_model(RIG, 3, hold_base=True), "V_m", "y_ddot", f)
    rig = RIG.replace(amplifier="current", B1=RIG.B1 + RIG.Kt1 * RIG.Ke1 / RIG.R1)
    current = frequency_response(build_linear_model(rig, 3, hold_base=True), "V_m", "y_ddot", f)
    np.testing.assert_allclose(current, voltage, rtol=1e-9)


def test_rig_files_name_the_amplifier_or_get_the_voltage_default(tmp_path):
    document = yaml.safe_load(default_rig_file().read_text(encoding="utf-8"))
    assert load_rig_parameters().amplifier == "voltage"
    del document["choices"]["amplifier"]
    path = tmp_path / "rig.yaml"
    path.write_text(yaml.safe_dump(document), encoding="utf-8")
    assert load_rig_parameters(path).amplifier == "voltage"
    document["choices"]["amplifier"] = {"value": "transistor", "unit": "1"}
    path.write_text(yaml.safe_dump(document), encoding="utf-8")
    with pytest.raises(ParameterError, match="amplifier: 'transistor' is not one of voltage, current"):
        load_rig_parameters(path)
    document["choices"]["amplifier"] = {"value": "current", "unit": "1"}
    document["choices"]["coil_current_limit"] = {"value": -1.0, "unit": "A"}
    path.write_text(yaml.safe_dump(document), encoding="utf-8")
    with pytest.raises(ParameterError, match="coil_current_limit: value -1.0 must be > 0"):
        load_rig_parameters(path)
