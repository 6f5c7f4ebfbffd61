"""Which states a linearized model's measurements cannot see (docs/mathematics.md)."""

from __future__ import annotations

import numpy as np
import pytest

from unimoto.estimators.observability import (
    observability_matrix,
    observable_basis,
    unobservable_measured,
    unobservable_states,
)
from unimoto.models.errors import EstimatorError
from unimoto.models.unicycle import STATE_NAMES, jacobians, unicycle_model

MOTO_NAMES = ("x", "y", "psi", "phi", "phi_dot", "v", "delta")


def unicycle_A(v: float, theta: float) -> np.ndarray:
    A, _ = jacobians(np.array([0.0, 0.0, theta]), np.array([v, 0.3]))
    return A


def moto_like_A(v: float = 5.0, p: float = 1.4, h: float = 0.55, g: float = 9.81) -> np.ndarray:
    """Corrected 7-state model (docs/mathematics.md) linearized upright and straight, u = 0."""
    A = np.zeros((7, 7))
    A[0, 5] = 1.0  # x_dot = v cos psi
    A[1, 2] = v  # y_dot = v sin psi
    A[2, 6] = v / p  # psi_dot = v tan(delta) / p
    A[3, 4] = 1.0  # phi_dot
    A[4, 3] = g / h  # gravity on the lean
    A[4, 6] = v**2 / (h * p)  # centrifugal term of the steering
    return A


def rows(names: tuple[str, ...], measured: list[str]) -> np.ndarray:
    return np.eye(len(names))[[names.index(m) for m in measured]]


@pytest.mark.parametrize("theta", [0.0, 0.7, -2.5])
def test_unicycle_heading_only_cannot_see_position(theta: float) -> None:
    C = rows(STATE_NAMES, ["theta"])
    assert unobservable_states(unicycle_A(1.0, theta), C, STATE_NAMES) == ("x", "y")


@pytest.mark.parametrize("theta", [0.0, 0.7, np.pi / 2, -2.5])
def test_unicycle_position_sees_everything_when_moving(theta: float) -> None:
    C = rows(STATE_NAMES, ["x", "y"])
    assert unobservable_states(unicycle_A(1.0, theta), C, STATE_NAMES) == ()
    assert np.linalg.matrix_rank(observability_matrix(unicycle_A(1.0, theta), C)) == 3


def test_unicycle_at_rest_loses_the_heading() -> None:
    C = rows(STATE_NAMES, ["x", "y"])
    assert unobservable_states(unicycle_A(0.0, 0.4), C, STATE_NAMES) == ("theta",)
    # tiny but nonzero speed still observable in the linearization
    assert unobservable_states(unicycle_A(1e-3, 0.4), C, STATE_NAMES) == ()


def test_motorcycle_like_position_only_cannot_see_roll() -> None:
    C = rows(MOTO_NAMES, ["x", "y"])
    assert unobservable_states(moto_like_A(), C, MOTO_NAMES) == ("phi", "phi_dot")
    assert observable_basis(moto_like_A(), C).shape[1] == 5  # rank of O


def test_motorcycle_like_with_gyro_sees_everything() -> None:
    C = rows(MOTO_NAMES, ["x", "y", "phi_dot"])
    assert unobservable_states(moto_like_A(), C, MOTO_NAMES) == ()
    assert np.linalg.matrix_rank(observability_matrix(moto_like_A(), C)) == 7


def test_motorcycle_like_roll_sensor_only() -> None:
    # roll angle alone sees phi, phi_dot and delta (through the centrifugal term);
    # x, y, psi and v never reach the roll row, so they stay unobservable.
    C = rows(MOTO_NAMES, ["phi"])
    assert unobservable_states(moto_like_A(), C, MOTO_NAMES) == ("x", "y", "psi", "v")


def test_agrees_with_a_rank_test_on_random_systems() -> None:
    """e_i unobservable <=> appending e_i to O raises its rank (seeded random (A, C))."""
    rng = np.random.default_rng(0)
    names = tuple(f"s{i}" for i in range(5))
    for _ in range(20):
        A = rng.standard_normal((5, 5)) * (rng.random((5, 5)) < 0.35)
        C = rng.standard_normal((1, 5)) * (rng.random((1, 5)) < 0.5)
        O = observability_matrix(A, C)
        r = np.linalg.matrix_rank(O)
        expected = tuple(
            names[i] for i in range(5) if np.linalg.matrix_rank(np.vstack([O, np.eye(5)[i]])) > r
        )
        assert unobservable_states(A, C, names) == expected


def test_unobservable_measured_on_the_model() -> None:
    m = unicycle_model()
    x, u = np.array([0.0, 0.0, 0.3]), np.array([1.0, 0.2])
    assert unobservable_measured(m, x, u, ["theta"]) == ("x", "y")
    assert unobservable_measured(m, x, u, ["x", "y"]) == ()
    assert unobservable_measured(m, x, u, []) == STATE_NAMES
    with pytest.raises(EstimatorError, match="phi"):
        unobservable_measured(m, x, u, ["phi"])
