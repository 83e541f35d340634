"""Shared simulated PRBS experiments (pure transfer-function simulations, seeded noise)."""

import numpy as np
import pytest
from scipy import signal

from mmam_common.rig.params import load_rig_parameters
from mmam_ident.physical import actuator_transfer_function, base_transfer_function
from mmam_ident.prbs import PrbsSignal
from mmam_plant_sim.simulator import NonlinearOptions, PlantSimulator

SAMPLE_TIME = 0.002
N_SAMPLES = 4000  # 8 s, the paper's record
N_ESTIMATION = 1000  # the first 2 s


@pytest.fixture(scope="session")
def rig():
    return load_rig_parameters()


@pytest.fixture(scope="session")
def plant_stroke_run():
    """A function ``run(rig, **hold) -> (u, stroke)``: the paper's +/-1 V PRBS (2 ms, 8 s) on the
    coil of the linear plant simulator of ``rig`` held as ``hold`` says (``hold_base=True`` or
    ``hold_housing=True``), and the noise-free LVDT stroke [V, m]."""

    def run(rig, **hold):
        u = PrbsSignal(1.0, N_SAMPLES).samples()
        plant = PlantSimulator(rig, options=NonlinearOptions.linear(), **hold)
        y = np.empty(u.size)
        y[0] = plant.outputs().stroke
        for k in range(u.size - 1):
            y[k + 1] = plant.step(SAMPLE_TIME, u[k], 0.0).stroke
        return u, y

    return run


def discretize(num, den, sample_time_s=SAMPLE_TIME):
    """ZOH discretisation of a continuous SISO transfer function -> (num, den) in z^-1."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", signal.BadCoefficients)
        nd, dd, _ = signal.cont2discrete((num, den), sample_time_s, "zoh")
    return np.ravel(nd), np.asarray(dd, dtype=float)


@pytest.fixture(scope="session")
def actuator_experiment(rig):
    """(u, y_noise_free, num_d, den_d): the corrected Eq. 20 driven by the paper's PRBS."""
    num_d, den_d = discretize(*actuator_transfer_function(rig))
    u = PrbsSignal(1.0, N_SAMPLES).samples()
    return u, signal.lfilter(num_d, den_d, u), num_d, den_d


@pytest.fixture(scope="session")
def base_experiment(rig):
    """(u, y_noise_free, num_d, den_d): the rigid-load base model, PRBS 5 V, 10 ms bits."""
    num_d, den_d = discretize(*base_transfer_function(rig))
    u = PrbsSignal(5.0, N_SAMPLES, bit_steps=5).samples()
    return u, signal.lfilter(num_d, den_d, u), num_d, den_d
