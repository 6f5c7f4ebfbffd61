"""Kanayama's kinematic tracking law for the unicycle, written as a unimoto plugin.

Y. Kanayama, Y. Kimura, F. Miyazaki, T. Noguchi, "A stable tracking control method for
an autonomous mobile robot", Proc. IEEE ICRA 1990, pp. 384-389. With the posture error
in the robot's frame,

    e_x     =  cos(theta) (x_r - x) + sin(theta) (y_r - y)
    e_y     = -sin(theta) (x_r - x) + cos(theta) (y_r - y)
    e_theta =  theta_r - theta                      (wrapped to [-pi, pi))

the law is

    v     = v_r cos(e_theta) + k_x e_x
    omega = omega_r + v_r (k_y e_y + k_theta sin(e_theta))

with (v_r, omega_r) the reference's feedforward. Linearized about e = 0 at constant v_r,
e_y'' + v_r k_theta e_y' + v_r^2 k_y e_y = 0: k_y = k_theta^2 / 4 is critically damped.
The defaults (k_x = 1 /s, k_y = 4 /m^2, k_theta = 4 /m) put both poles at -2 /s at
1 m/s; the paper's own (10, 64, 16) suit its smaller, slower robot.

Use it from a scenario (examples/ on PYTHONPATH):

    controller: {kind: plugin, factory: "kanayama:make_controller",
                 params: {k_x: 1.0, k_y: 4.0, k_theta: 4.0}}
"""

from __future__ import annotations

import math

import numpy as np

from unimoto.harness.plugins import Belief, ControllerContext, FloatArray, Reference

DEFAULTS = {"k_x": 1.0, "k_y": 4.0, "k_theta": 4.0}


def kanayama_law(
    pose: FloatArray, pose_ref: FloatArray, v_r: float, omega_r: float, gains: dict[str, float]
) -> tuple[float, float, tuple[float, float, float]]:
    """(v, omega, (e_x, e_y, e_theta)) of the Kanayama law at pose (x, y, theta)."""
    x, y, theta = pose
    dx, dy = pose_ref[0] - x, pose_ref[1] - y
    c, s = math.cos(theta), math.sin(theta)
    e_x = c * dx + s * dy
    e_y = -s * dx + c * dy
    e_theta = (pose_ref[2] - theta + math.pi) % (2.0 * math.pi) - math.pi
    v = v_r * math.cos(e_theta) + gains["k_x"] * e_x
    omega = omega_r + v_r * (gains["k_y"] * e_y + gains["k_theta"] * math.sin(e_theta))
    return v, omega, (e_x, e_y, e_theta)


class Kanayama:
    """The tracking law as a controller object: reset(u0), then u = obj(t, belief, ref)."""

    def __init__(self, gains: dict[str, float]) -> None:
        self.gains = gains
        self.diagnostics: dict[str, float] = {}

    def reset(self, u0: FloatArray) -> None:
        self.diagnostics = {}

    def __call__(self, t: float, belief: Belief, ref: Reference) -> FloatArray:
        x_ref = ref.state(t)
        v_r, omega_r = ref.input(t)
        v, omega, (e_x, e_y, e_theta) = kanayama_law(belief.x, x_ref, v_r, omega_r, self.gains)
        self.diagnostics = {"e_x": e_x, "e_y": e_y, "e_theta": e_theta}
        return np.array([v, omega])


def make_controller(ctx: ControllerContext) -> Kanayama:
    """The factory: gains from controller.params (k_x, k_y, k_theta), defaults above."""
    if ctx.model.state_names != ("x", "y", "theta"):
        raise ValueError(f"Kanayama's law drives the unicycle, not the {ctx.vehicle}")
    unknown = set(ctx.params) - set(DEFAULTS)
    if unknown:
        raise ValueError(f"unknown params {sorted(unknown)} (known: {sorted(DEFAULTS)})")
    gains = {k: float(ctx.params.get(k, v)) for k, v in DEFAULTS.items()}
    if any(not g > 0.0 for g in gains.values()):
        raise ValueError("the gains k_x, k_y, k_theta must be positive")
    return Kanayama(gains)
