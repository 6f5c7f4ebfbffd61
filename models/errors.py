"""The exception tree of unimoto: one base, one subclass per kind of failure.

The command line turns a ScenarioError into exit code 2 with one line. A run that fails
(the vehicle falls, the state goes NaN, a Riccati equation is infeasible) is not an
exception but the run's status (harness/loop.py `Failure`), exit code 1.
"""

from __future__ import annotations

import enum
import math


class UnimotoError(Exception):
    """Base of every error unimoto raises on purpose."""


class ScenarioError(UnimotoError):
    """A scenario file or override is unreadable or invalid (exit code 2)."""


class RiccatiCheck(enum.StrEnum):
    """Which check of the Riccati solver (controllers/riccati.py) refused a solution."""

    SCHUR = "schur"  # LAPACK could not compute or reorder the Hamiltonian's Schur form
    IMAGINARY_AXIS = "imaginary_axis"  # a Hamiltonian eigenvalue on the axis within rounding
    STABLE_COUNT = "stable_count"  # not n of the 2n eigenvalues counted stable
    NOT_GRAPH = "not_graph"  # the stable subspace [U1; U2] has U1 singular
    SYMMETRY = "symmetry"  # the candidate P is not symmetric
    RESIDUAL = "residual"  # the candidate's relative residual exceeds the tolerance
    NOT_HURWITZ = "not_hurwitz"  # A - S P is not Hurwitz: the candidate is not stabilizing
    SEMIDEFINITE = "semidefinite"  # the stabilizing solution is singular (P >= 0, not P > 0)
    INDEFINITE = "indefinite"  # the stabilizing solution has a negative eigenvalue
    SCIPY = "scipy"  # scipy.linalg.solve_continuous_are raised
    NO_FEASIBLE_RHO = "no_feasible_rho"  # min_rho found no feasible rho below its ceiling


class RiccatiInfeasible(UnimotoError):
    """No stabilizing solution of the H-infinity Riccati equation at this rho.

    check: which check refused (None where the refusal is not one of the solver's checks,
    e.g. a controller with no P to hold); value and threshold: the quantity that check
    compared and the bound it was compared with (nan where there is none). The reason's
    text says the same for a reader; decisions read `check`, never the text.
    """

    def __init__(
        self,
        rho: float,
        reason: str,
        *,
        check: RiccatiCheck | None = None,
        value: float = math.nan,
        threshold: float = math.nan,
    ) -> None:
        super().__init__(f"Riccati equation infeasible at rho={rho:g}: {reason}")
        self.rho = rho
        self.reason = reason
        self.check = check
        self.value = value
        self.threshold = threshold


class EstimatorError(UnimotoError):
    """An estimator was configured or driven outside what it can do."""
