"""The exception tree of unimoto: one base, one subclass per kind of failure.

The command line maps these to exit codes: ScenarioError -> 2, RunFailure -> 1.
"""

from __future__ import annotations


class UnimotoError(Exception):
    """Base of every error unimoto raises on purpose."""


class ScenarioError(UnimotoError):
    """A scenario file or override is unreadable or invalid (exit code 2)."""


class RiccatiInfeasible(UnimotoError):
    """No stabilizing solution of the H-infinity Riccati equation at this rho."""

    def __init__(self, rho: float, reason: str) -> None:
        super().__init__(f"Riccati equation infeasible at rho={rho:g}: {reason}")
        self.rho = rho
        self.reason = reason


class EstimatorError(UnimotoError):
    """An estimator was configured or driven outside what it can do."""


class RunFailure(UnimotoError):
    """A run could not go on (the vehicle fell, the state went NaN, ...)."""

    def __init__(self, status: str, message: str) -> None:
        super().__init__(message)
        self.status = status
        self.message = message
