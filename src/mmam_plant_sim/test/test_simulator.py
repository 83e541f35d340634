"""PlantSimulator: exact ZOH when linear, energy/momentum, friction, stops, backlash, errors."""

import math

import numpy as np
import pytest

from mmam_common.rig.params import load_rig_parameters
from mmam_plant_sim.beam import solve_modes
from mmam_plant_sim.model import discretize
from mmam_plant_sim.simulator import BatchPlantSimulator, NonlinearOptions, PlantSimulator

RIG = load_rig_parameters()
T = 2e-3
FORCE_PER_VOLT = RIG.N / RIG.r * RIG.Kt2 / RIG.R2
SLIDE_DAMPING = (RIG.B2 + RIG.Kt2 * RIG.Ke2 / RIG.R2) * (RIG.N / RIG.r) ** 2
# every dissipation off: no modal damping, no flexure damping, back-EMF currents ~0
UNDAMPED = RIG.replace(modal_damping=0.0, B1=0.0, R1=1e15, B2=0.0, R2=1e15)
# non-linear path, but with every non-linearity too small / too far to act
INERT = RIG.replace(stiction=0.0, coulomb_friction=0.0, backlash=0.0, dead_zone=0.0,
                    amp_limit_coil=1e9, amp_limit_base=1e9, stroke_limit=100.0)
ONLY = {name: NonlinearOptions(**{k: k == name for k in ("saturation", "dead_zone", "friction", "backlash", "end_stops")})
        for name in ("saturation", "dead_zone", "friction", "backlash", "end_stops")}


def total_momentum(rig, sim):
    """Linear momentum of slide, beam, tip mass and proof mass [kg m/s], from the state."""
    modes = solve_modes(rig, sim.modes.n_modes)
    o = sim.outputs()
    return ((rig.slide_equivalent_mass + rig.m * rig.L + rig.M + rig.m_c) * o.base_velocity
            + (modes.participation + rig.m_c * modes.phi_L) @ o.modal_velocities + rig.m_c * o.stroke_velocity)


def test_linear_simulator_is_exact_zoh_and_nonlinear_path_agrees():
    rng = np.random.default_rng(7)
    inputs = rng.normal(size=(300, 3)) * [1.0, 3.0, 0.5]
    d = discretize(PlantSimulator(RIG, 3, NonlinearOptions.linear()).linear_model, T)
    fast = PlantSimulator(RIG, 3, NonlinearOptions.linear())
    slow = PlantSimulator(INERT, 3, NonlinearOptions())
    x = np.zeros(d.A.shape[0])
    for u in inputs:
        x = d.A @ x + d.B @ u
        out_fast = fast.step(T, *u)
        out_slow = slow.step(T, *u)
    np.testing.assert_allclose(fast.state, x, rtol=0, atol=1e-13 * np.abs(x).max())
    np.testing.assert_allclose(slow.state, x, rtol=0, atol=1e-9 * np.abs(x).max())
    y = d.C @ x + d.D @ inputs[-1]
    assert out_fast.tip_position == pytest.approx(y[0], rel=1e-12)
    assert out_fast.tip_acceleration == pytest.approx(y[4], rel=1e-12)
    assert out_slow.tip_acceleration == pytest.approx(y[4], rel=1e-8)
    assert out_slow.stroke == pytest.approx(y[2], rel=1e-8)
    assert not (out_slow.base_stuck or out_slow.stroke_at_stop or out_slow.in_backlash)


def test_sine_response_equals_discrete_steady_state():
    sim = PlantSimulator(RIG, 3, NonlinearOptions.linear(), hold_base=True)
    d = discretize(sim.linear_model, T)
    omega, amp = 2 * math.pi * 7.0, 0.8
    z = np.exp(1j * omega * T)
    x_hat = np.linalg.solve(z * np.eye(d.A.shape[0]) - d.A, d.B[:, 0] * amp)
    sim.set_state(x_hat.imag)
    for k in range(200):
        out = sim.step(T, amp * math.sin(omega * k * T), 0.0)
        expected = ((d.C[4] @ x_hat) * z ** (k + 1) + d.D[4, 0] * amp * z**k).imag
        assert out.tip_acceleration == pytest.approx(expected, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("options", [NonlinearOptions.linear(), ONLY["end_stops"]], ids=["linear", "substeps"])
def test_energy_is_conserved_without_damping(options):
    sim = PlantSimulator(UNDAMPED.replace(stroke_limit=1.0), 3, options)
    x = np.zeros(len(sim.linear_model.state_names))
    names = sim.linear_model.state_names
    x[names.index("q1")] = 0.01
    x[names.index("q2")] = -0.002
    x[names.index("s")] = 0.003
    x[names.index("X_dot")] = 0.02
    sim.set_state(x)
    e0 = sim.energy()
    p0 = total_momentum(UNDAMPED, sim)
    steps = 1500 if options == NonlinearOptions.linear() else 300
    energies = [sim.step(T, 0.0, 0.0) and sim.energy() for _ in range(steps)]
    assert np.max(np.abs(np.array(energies) - e0)) < 1e-9 * e0
    assert total_momentum(UNDAMPED, sim) == pytest.approx(p0, rel=1e-9)


def test_end_stop_impact_conserves_momentum_and_holds_the_stroke():
    rig = UNDAMPED
    sim = PlantSimulator(rig, 3, ONLY["end_stops"])
    names = sim.linear_model.state_names
    x = np.zeros(len(names))
    x[names.index("s_dot")] = 0.5  # proof mass flying outwards: reaches +0.18 in within ~10 ms
    sim.set_state(x)
    p0 = total_momentum(rig, sim)
    e0 = sim.energy()
    hit = False
    for _ in range(50):
        out = sim.step(T, 0.0, 0.0)
        assert abs(out.stroke) <= rig.stroke_limit * (1 + 1e-12)
        hit |= out.stroke_at_stop
    assert hit
    assert total_momentum(rig, sim) == pytest.approx(p0, rel=1e-9)
    assert sim.energy() < 0.9 * e0  # inelastic stop
    # a coil pushing outwards holds the proof mass at the stop, then it is released when reversed
    held = PlantSimulator(RIG, 3, ONLY["end_stops"], hold_base=True)
    for _ in range(500):
        out = held.step(T, 10.0, 0.0)
    assert out.stroke_at_stop and out.stroke == pytest.approx(RIG.stroke_limit, abs=1e-15)
    assert out.stroke_velocity == 0.0
    for _ in range(3):
        out = held.step(T, -10.0, 0.0)
    assert not out.stroke_at_stop and -RIG.stroke_limit < out.stroke < RIG.stroke_limit
    for _ in range(100):
        out = held.step(T, -10.0, 0.0)
    assert out.stroke_at_stop and out.stroke == pytest.approx(-RIG.stroke_limit, abs=1e-15)


def _regulate_base(rig, options, reference=0.01, seconds=4.0):
    sim = PlantSimulator(rig, 3, options)
    out = sim.outputs()
    for _ in range(int(seconds / T)):
        v_b = 500.0 * (reference - out.base_position) - 50.0 * out.base_velocity
        out = sim.step(T, 0.0, v_b)
    return out, reference - out.base_position


def test_stiction_leaves_a_steady_state_error_a_base_regulator_cannot_remove():
    _out, error_early = _regulate_base(RIG, NonlinearOptions.linear(), seconds=4.0)
    _out, error = _regulate_base(RIG, NonlinearOptions.linear(), seconds=12.0)
    assert abs(error) < 2e-6 and abs(error) < 0.2 * abs(error_early)  # decays to zero
    out, error = _regulate_base(RIG, ONLY["friction"])
    assert out.base_stuck and out.base_velocity == 0.0
    # stuck: the motor force 500 e * Kt2 (N/r)/R2 stays below the breakaway force
    assert 2e-4 < abs(error) <= RIG.stiction / (500.0 * FORCE_PER_VOLT) * 1.01


def test_coulomb_friction_terminal_velocity():
    rig = RIG.replace(modal_damping=0.5)
    sim = PlantSimulator(rig, 2, ONLY["friction"])
    for _ in range(1500):
        out = sim.step(T, 0.0, 10.0)
    expected = (FORCE_PER_VOLT * 10.0 - RIG.coulomb_friction) / SLIDE_DAMPING
    assert out.base_velocity == pytest.approx(expected, rel=1e-4)
    assert not out.base_stuck
    # below breakaway the slide does not move at all
    sim = PlantSimulator(rig, 2, ONLY["friction"])
    v_small = 0.9 * RIG.stiction / FORCE_PER_VOLT
    for _ in range(200):
        out = sim.step(T, 0.0, v_small)
    assert out.base_stuck and out.base_position == 0.0 and out.motor_angle == 0.0


def test_backlash_decouples_motor_and_slide_inside_the_play():
    # A play of 0.01 in (wider than config's 0.002 in) so that a 20 Hz, 10 V swing of the
    # motor (~2e-5 m) stays inside half of it from rest.
    wide = RIG.replace(backlash=0.01 * 0.0254)
    sim = PlantSimulator(wide, 3, ONLY["backlash"])
    omega = 2 * math.pi * 20.0
    meters_per_rad = RIG.r / RIG.N
    max_motor = 0.0
    for k in range(250):
        out = sim.step(T, 0.0, 10.0 * math.cos(omega * k * T))
        assert out.in_backlash and out.base_position == 0.0 and out.tip_position == 0.0
        max_motor = max(max_motor, abs(out.motor_angle * meters_per_rad))
    assert 0 < max_motor < wide.backlash / 2
    # 1 Hz: the chain takes up the play in both directions; the gap never exceeds it
    sim = PlantSimulator(RIG, 3, ONLY["backlash"])
    flags = set()
    for k in range(1000):
        out = sim.step(T, 0.0, 5.0 * math.sin(2 * math.pi * k * T))
        gap = out.motor_angle * meters_per_rad - out.base_position
        assert abs(gap) <= RIG.backlash / 2 * (1 + 1e-9)
        flags.add(out.in_backlash)
    assert flags == {True, False}
    assert abs(out.base_position) > 10 * RIG.backlash


def test_amplifier_saturation_and_dead_zone():
    sim = PlantSimulator(RIG, 2, NonlinearOptions(saturation=True, dead_zone=True, friction=False,
                                                  backlash=False, end_stops=False))
    assert sim.applied_voltages(15.0, 15.0) == (10.0, pytest.approx(10.0 - RIG.dead_zone))
    assert sim.applied_voltages(-3.0, -3.0) == (-3.0, pytest.approx(-3.0 + RIG.dead_zone))
    assert sim.applied_voltages(0.2, 0.2) == (0.2, 0.0)
    out = sim.step(T, 25.0, 0.1)
    assert out.coil_voltage_applied == 10.0 and out.base_voltage_applied == 0.0
    assert out.coil_current == pytest.approx((10.0 - RIG.Ke1 * out.stroke_velocity) / RIG.R1)
    assert PlantSimulator(RIG, 2, NonlinearOptions.linear()).applied_voltages(25.0, 0.1) == (25.0, 0.1)


@pytest.mark.parametrize("options", [NonlinearOptions.linear(), NonlinearOptions(backlash=False)],
                         ids=["linear", "nonlinear"])
def test_tip_impulse_gives_the_system_its_momentum(options):
    rig = RIG.replace(stiction=0.0, coulomb_friction=0.0)
    sim = PlantSimulator(rig, 3, options)  # (backlash off: total_momentum assumes X_m = X)
    out = sim.apply_tip_impulse(0.05)
    assert total_momentum(rig, sim) == pytest.approx(0.05, rel=1e-9)
    assert out.tip_position == 0.0 and out.tip_velocity > 0
    for _ in range(100):
        out = sim.step(T, 0.0, 0.0)
    assert out.tip_position != 0.0


def test_hold_base_ignores_the_motor():
    sim = PlantSimulator(RIG, 2, NonlinearOptions(), hold_base=True)
    for _ in range(50):
        out = sim.step(T, 1.0, 10.0)
    assert out.base_position == 0.0 and out.motor_angle == 0.0 and out.stroke != 0.0
    clamped = PlantSimulator(RIG, 2, NonlinearOptions.linear(), clamp_proof_mass=True)
    out = clamped.step(T, 5.0, 5.0)
    assert out.stroke == 0.0 and out.base_position != 0.0


@pytest.mark.parametrize("options", [NonlinearOptions.linear(), NonlinearOptions()], ids=["linear", "nonlinear"])
def test_bad_inputs_raise_and_leave_the_state_untouched(options):
    sim = PlantSimulator(RIG, 2, options)
    sim.step(T, 1.0, 2.0)
    before = sim.state
    for args, match in (((T, float("nan"), 0.0), "coil_voltage"), ((T, 0.0, float("inf")), "base_voltage"),
                        ((T, 0.0, 0.0, float("nan")), "external_force"), ((0.0, 0.0, 0.0), "period_s"),
                        ((-T, 0.0, 0.0), "period_s"), ((float("nan"), 0.0, 0.0), "period_s"),
                        ((T, "1", 0.0), "coil_voltage")):
        with pytest.raises(ValueError, match=match):
            sim.step(*args)
        np.testing.assert_array_equal(sim.state, before)
    with pytest.raises(ValueError, match="state: expected shape"):
        sim.set_state(np.zeros(3))
    with pytest.raises(ValueError, match="non-finite"):
        sim.set_state(np.full(before.size, np.nan))
    with pytest.raises(ValueError, match="impulse"):
        sim.apply_tip_impulse(float("inf"))
    with pytest.raises(ValueError, match="max_substep_s"):
        PlantSimulator(RIG, 2, options, max_substep_s=0.0)
    with pytest.raises(ValueError, match="n_modes"):
        PlantSimulator(RIG, 0, options)


def test_set_state_rejects_stroke_beyond_the_stops():
    sim = PlantSimulator(RIG, 2, NonlinearOptions())
    x = np.zeros(len(sim.linear_model.state_names))
    x[sim.linear_model.state_names.index("s")] = 2 * RIG.stroke_limit
    with pytest.raises(ValueError, match="beyond the end stops"):
        sim.set_state(x)


def test_batch_simulator_matches_single_plants():
    rng = np.random.default_rng(3)
    batch = BatchPlantSimulator(RIG, 5, 2)
    singles = [PlantSimulator(RIG, 2, NonlinearOptions.linear()) for _ in range(5)]
    for _ in range(20):
        u = rng.normal(size=(3, 5))
        y = batch.step(u)
        outs = [s.step(T, *u[:, p]) for p, s in enumerate(singles)]
    np.testing.assert_allclose(y[0], [o.tip_position for o in outs], rtol=1e-12)
    np.testing.assert_allclose(y[4], [o.tip_acceleration for o in outs], rtol=1e-12)
    with pytest.raises(ValueError, match="inputs: expected shape"):
        batch.step(np.zeros((3, 4)))
    with pytest.raises(ValueError, match="non-finite"):
        batch.step(np.full((3, 5), np.nan))
    with pytest.raises(ValueError, match="n_plants"):
        BatchPlantSimulator(RIG, 0)


def test_static_tip_deflection_under_a_constant_force_is_the_cantilever_value():
    rig = RIG.replace(modal_damping=0.9)  # settle fast; the static value does not depend on it
    exact = rig.L**3 / (3 * rig.EI)
    previous_error = 1.0
    for n in (1, 3, 6):
        sim = PlantSimulator(rig, n, NonlinearOptions.linear(), hold_base=True, clamp_proof_mass=True)
        for _ in range(1500):
            out = sim.step(T, 0.0, 0.0, 2.0)
        modes = sim.modes
        assert out.tip_deflection == pytest.approx(2.0 * np.sum(modes.phi_L**2 / modes.omega**2), rel=1e-6)
        error = 1 - out.tip_deflection / (2.0 * exact)
        assert 0 < error < previous_error
        previous_error = error
    assert previous_error < 1e-3


def test_invalid_parameters_are_clear_errors():
    from mmam_common.rig.validation import ParameterError

    with pytest.raises(ParameterError, match="K1"):
        RIG.replace(K1=-1.0)
    with pytest.raises(ParameterError, match="modal_damping"):
        RIG.replace(modal_damping=1.5)
    with pytest.raises(ValueError, match="rig: expected RigParameters"):
        PlantSimulator({"K1": 1.0})
    with pytest.raises(ValueError, match="options: expected NonlinearOptions"):
        PlantSimulator(RIG, 2, options=True)


@pytest.mark.parametrize("nonlinear", [False, True])
def test_the_housing_held_bench_is_eq_20_exactly(nonlinear):
    # Eq. 20 (corrected): m_c s'' + (B1 + Kt1 Ke1 / R1) s' + K1 s = (Kt1 / R1) V_m, the proof
    # mass against a fixed housing. The bench must be that and nothing else: no beam, no slide.
    from scipy import signal

    from mmam_common.rig.params import load_rig_parameters
    from mmam_plant_sim.simulator import NonlinearOptions, PlantSimulator

    rig = load_rig_parameters()
    options = NonlinearOptions() if nonlinear else NonlinearOptions.linear()
    sim = PlantSimulator(rig, options=options, hold_housing=True)
    c = rig.B1 + rig.Kt1 * rig.Ke1 / rig.R1
    num, den = [rig.Kt1 / rig.R1 / rig.m_c], [1.0, c / rig.m_c, rig.K1 / rig.m_c]
    T = 0.002
    bd, ad, _ = signal.cont2discrete((num, den), T, method="zoh")
    rng = np.random.default_rng(1)
    u = np.repeat(rng.choice([-1.0, 1.0], size=100), 5)  # +/-1 V PRBS-like, 10 ms bits
    s = []
    for value in u:
        s.append(sim.outputs().stroke)
        out = sim.step(T, value, 3.0)  # V_b has no effect on the bench
        assert out.tip_position == 0.0 and out.base_position == 0.0
    expected = signal.lfilter(bd.ravel(), ad, u)  # bd[0] = 0: s[k] is before the k-th input acts
    assert np.max(np.abs(np.array(s))) < rig.stroke_limit  # no end-stop contact in this run
    np.testing.assert_allclose(s, expected, rtol=0, atol=1e-9 * np.max(np.abs(expected)))
