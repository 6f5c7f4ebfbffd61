"""The default reward: minus the eq. 7.15 cost of one control step.

Eq. 7.15 is J = 1/2 int_0^T [y'y + r u'u - rho^2 d'd] dt on the linearized error system,
y'y weighted as e'Qe. Without the disturbance term (the environment does not know d) one
control period dt of it is

    reward_k = -(1/2) (e_{k+1}' Q e_{k+1} + r (u_k - u*_k)'(u_k - u*_k)) dt

with e_{k+1} = x_{k+1} - x_ref(t_{k+1}) (angles wrapped) the tracking error the step's
input led to, and u_k - u*_k the input's departure from the reference's feedforward u*
(eqs. 7.5 / 7.82: the u of the linearized system). The sum of an episode's rewards is
-J by the rectangle rule. Q = diag(q) and r are the scenario's `controller.q` and
`controller.r` (the vehicle's default Q and r = 0.1 where its controller has none).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple, Protocol

from unimoto.harness.gym.kernels import eq715_cost
from unimoto.models.base import FloatArray


class Transition(NamedTuple):
    """One control step as a reward sees it (model state and input order, SI units).

    t: the time reached [s]; x, x_ref, e (n,): true state, reference and tracking error
    (x - x_ref, angles wrapped) at t; u, u_ref (m,): the input held over the step and the
    reference's feedforward at its start; dt: the control period [s]."""

    t: float
    x: FloatArray
    x_ref: FloatArray
    e: FloatArray
    u: FloatArray
    u_ref: FloatArray
    dt: float


class Reward(Protocol):
    """A reward: one number per control step."""

    def __call__(self, step: Transition) -> float: ...


@dataclass(frozen=True)
class Eq715Reward:
    """-(1/2) (e'Qe + r |u - u*|^2) dt (module text). q (n,): the diagonal of Q (eq. 7.15's
    state weights); r: eq. 7.15's input weight."""

    q: FloatArray
    r: float

    def __call__(self, step: Transition) -> float:
        return -0.5 * step.dt * eq715_cost(step.e, self.q, self.r, step.u - step.u_ref)
