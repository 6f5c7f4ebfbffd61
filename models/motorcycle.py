"""Riderless motorcycle: the 7-state joint kinematic-dynamic model of Sect. 7.4.2.

TO BE WRITTEN (motorcycle helper): f, jacobians, motorcycle_model, in the corrected
form of DESIGN.md section 3.5. The parameter dataclass below is a contract: other
modules (reference generation, plants) import it.

States x = (x [m], y [m], psi [rad], phi [rad], phi_dot [rad/s], v [m/s], delta [rad]),
phi positive leaning right (to the outside of a left turn).
Inputs u = (v_dot [m/s^2], delta_dot [rad/s]).
"""

from __future__ import annotations

from dataclasses import dataclass

STATE_NAMES = ("x", "y", "psi", "phi", "phi_dot", "v", "delta")
INPUT_NAMES = ("v_dot", "delta_dot")
ANGLE_STATES = (2, 3, 6)


@dataclass(frozen=True)
class MotorcycleParams:
    p: float = 1.4  # wheelbase [m]
    b: float = 0.6  # horizontal distance of the CoM ahead of the rear contact [m]
    h: float = 0.55  # CoM height above the ground [m]
    g: float = 9.81  # gravity [m/s^2]
