"""The controller contract and the per-step diagnostics controllers report."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

from unimoto.models.base import FloatArray, Reference
from unimoto.models.belief import Belief


@dataclass(frozen=True)
class StepInfo:
    """Diagnostics of the last control step (recorded and summed into metrics).

    rho_used: attenuation level used this step (inf for LQR, nan when no ARE is solved).
    feasible: False when the ARE had no stabilizing solution at the configured rho.
    solve_us: wall time of the Riccati solve [us] (nan when none).
    singular: True when a flatness controller clamped its xi near the singularity.
    P, A, B: the Riccati solution (n x n) and the linearization (A (n x n), B (n x m)) this
      step's feedback used, for the attenuation check of eq. 7.112 (None where no ARE is
      solved). References to the controller's arrays, not copies: read them before the
      next step.
    """

    rho_used: float = float("nan")
    feasible: bool = True
    solve_us: float = float("nan")
    singular: bool = False
    P: FloatArray | None = field(default=None, compare=False, repr=False)
    A: FloatArray | None = field(default=None, compare=False, repr=False)
    B: FloatArray | None = field(default=None, compare=False, repr=False)


class Controller(Protocol):
    """u = controller(t, belief, ref): the input (m,) to hold until the next step."""

    def reset(self, u0: FloatArray) -> None: ...

    def __call__(self, t: float, belief: Belief, ref: Reference) -> FloatArray: ...

    @property
    def info(self) -> StepInfo: ...
