"""The derived figures quoted in docs/parameters.md, recomputed from config/rig.yaml.

If rig.yaml changes, these fail and name the figure of the doc to update.
"""

import pytest

from mmam_common.rig.params import load_rig_parameters
from mmam_common.rig.units import UNIT_TO_SI

INCH = UNIT_TO_SI["in"]
TABLE2_C2 = 1.8571e-2  # in/rad, as printed in Table 2


@pytest.fixture(scope="module")
def rig():
    return load_rig_parameters()


def test_c2_from_r_and_n(rig):
    c2 = rig.r / rig.N / INCH  # in/rad
    assert c2 == pytest.approx(1.9624e-2, abs=5e-7)
    assert rig.r / INCH / TABLE2_C2 == pytest.approx(80.77, abs=0.005)  # N the table's C2 needs
    assert TABLE2_C2 * rig.N == pytest.approx(1.4195, abs=5e-5)  # or r [in]
    assert 1 - TABLE2_C2 / c2 == pytest.approx(0.054, abs=5e-4)  # "5.4 % below"


def test_base_motor_figures(rig):
    assert rig.Kt2 == pytest.approx(3.531e-3, abs=5e-7)  # 0.50 oz in/A [N m/A]
    assert rig.Ke2 / rig.Kt2 == pytest.approx(11.0, abs=0.05)
    gear = rig.N / rig.r  # motor rad per metre of slide [1/m]
    stall_force = rig.amp_limit_base / rig.R2 * rig.Kt2 * gear  # [N] at 10 V
    assert stall_force == pytest.approx(8.6, abs=0.05)
    electrical_damping = rig.Kt2 * rig.Ke2 / rig.R2  # [N m s/rad] on the motor axis
    assert electrical_damping == pytest.approx(1.67e-5, abs=5e-8)
    assert rig.B2 / electrical_damping == pytest.approx(0.60, abs=0.005)
    assert rig.B2 * gear**2 == pytest.approx(40, abs=0.5)  # [N s/m] at the slide
    assert electrical_damping * gear**2 == pytest.approx(67, abs=0.5)
    assert rig.J * gear**2 == pytest.approx(27.1, abs=0.05)  # [kg] J reflected to the slide
    assert rig.stiction / stall_force == pytest.approx(0.15, abs=0.005)  # breakaway 15 % of stall


def test_beam_section_figures(rig):
    assert rig.m == pytest.approx(0.3275, abs=5e-5)  # [kg/m]
    assert 1.5 * INCH * (INCH / 8) * 2700 == pytest.approx(0.3266, abs=5e-5)  # aluminium section
    assert rig.I / INCH**4 == pytest.approx(1.5 * (1 / 8) ** 3 / 12, rel=1e-4)  # b h^3 / 12
    assert 1 - 28.5 / 29 == pytest.approx(0.017, abs=5e-4)  # text vs Table 1 length
