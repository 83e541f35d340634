"""Shared fixtures: a small synthetic plant (cart + spring + tip mass) for the core tests."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mmam_controller.design import DesignPlant, design_plant_from_linear_model


@dataclasses.dataclass(frozen=True)
class ChainModel:
    """Continuous mass-spring chain shaped like the plant's LinearModel.

    States [p_tip_rel, v_tip_rel, X, X_dot]: tip deflection relative to the cart and the cart
    (a rigid-body mode, two eigenvalues at 0: marginal after discretisation).
    Inputs [V_b, F_ext]; outputs [y, y_dot, X] with y = X + deflection.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    state_names: tuple
    input_names: tuple
    output_names: tuple
    dt: float | None = None


def chain_model(k=40.0, m_tip=0.2, m_cart=1.0, c=0.05, gain=2.0) -> ChainModel:
    # Cart force = gain * V_b; spring k between cart and tip. Relative coordinate w = p_tip - X.
    a = np.zeros((4, 4))
    b = np.zeros((4, 2))
    a[0, 1] = 1.0
    a[2, 3] = 1.0
    # cart: m_cart Xdd = gain V + k w + c wd
    a[3, 0] = k / m_cart
    a[3, 1] = c / m_cart
    b[3, 0] = gain / m_cart
    # tip absolute: m_tip (Xdd + wdd) = -k w - c wd + F
    a[1, 0] = -k / m_tip - k / m_cart
    a[1, 1] = -c / m_tip - c / m_cart
    b[1, 0] = -gain / m_cart
    b[1, 1] = 1.0 / m_tip
    b[3, 1] = 0.0
    cmat = np.array([[1.0, 0, 1.0, 0], [0, 1.0, 0, 1.0], [0, 0, 1.0, 0]])
    return ChainModel(
        A=a, B=b, C=cmat, D=np.zeros((3, 2)),
        state_names=("w", "w_dot", "X", "X_dot"),
        input_names=("V_b", "F_ext"),
        output_names=("y", "y_dot", "X"),
    )


@pytest.fixture
def chain_plant() -> DesignPlant:
    return design_plant_from_linear_model(
        chain_model(), 0.002, inputs=("V_b",), outputs=("y", "y_dot", "X")
    )


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20260512)
