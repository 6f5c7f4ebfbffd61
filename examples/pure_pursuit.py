"""A pure-pursuit follower for the unicycle, written as a unimoto plugin.

R. C. Coulter, "Implementation of the pure pursuit path tracking algorithm",
CMU-RI-TR-92-01, 1992. The vehicle steers on the circular arc through the look-ahead
point G: with G at distance d and bearing alpha in the robot's frame, the arc's
curvature is

    kappa = 2 sin(alpha) / d,        omega = v kappa.

unimoto's references are trajectories (a position for every time), so the look-ahead
point is the reference T seconds ahead, G = p_ref(t + T) (a look-ahead distance of about
v_r T along the path), and the speed is the one that reaches G in T seconds,

    v = min(d / T, v_max),

which makes a vehicle that lags behind its reference catch up and one ahead of it wait
(classic pure pursuit fixes the speed and follows the path alone; it would drift along
the path and its time-indexed error would grow without bound). On a circle of radius R
a vehicle on it aiming at a point on it has kappa = 1/R exactly, but the chord to G is
shorter than the arc v_r T, so v = d / T runs slow until the vehicle lags by
s - v_r T, where 2 R sin(s / 2R) = v_r T: 1.3 mm for R = 2 m, v_r T = 0.5 m. Heading is
not fed back; it follows the arc.

Use it from a scenario (examples/ on PYTHONPATH):

    controller: {kind: plugin, factory: "pure_pursuit:make_controller",
                 params: {lookahead_s: 0.5, v_max: 3.0}}
"""

from __future__ import annotations

import math

import numpy as np

from unimoto.harness.plugins import Belief, ControllerContext, FloatArray, Reference

DEFAULTS = {"lookahead_s": 0.5, "v_max": 3.0}
MIN_DISTANCE_M = 1e-3  # below this the look-ahead point gives no bearing: drive straight


def pure_pursuit(
    pose: FloatArray, goal: FloatArray, lookahead_s: float, v_max: float
) -> tuple[float, float, float, float]:
    """(v, omega, d, alpha) steering pose (x, y, theta) onto the arc through goal (x, y)."""
    x, y, theta = pose
    dx, dy = goal[0] - x, goal[1] - y
    c, s = math.cos(theta), math.sin(theta)
    gx, gy = c * dx + s * dy, -s * dx + c * dy  # G in the robot's frame
    d = math.hypot(gx, gy)
    if d < MIN_DISTANCE_M:
        return 0.0, 0.0, d, 0.0
    alpha = math.atan2(gy, gx)
    v = min(d / lookahead_s, v_max)
    kappa = 2.0 * math.sin(alpha) / d
    return v, v * kappa, d, alpha


class PurePursuit:
    """The follower as a controller object: reset(u0), then u = obj(t, belief, ref)."""

    def __init__(self, lookahead_s: float, v_max: float) -> None:
        self.lookahead_s = lookahead_s
        self.v_max = v_max
        self.diagnostics: dict[str, float] = {}

    def reset(self, u0: FloatArray) -> None:
        self.diagnostics = {}

    def __call__(self, t: float, belief: Belief, ref: Reference) -> FloatArray:
        goal = ref.state(t + self.lookahead_s)[:2]
        v, omega, d, alpha = pure_pursuit(belief.x, goal, self.lookahead_s, self.v_max)
        self.diagnostics = {"lookahead_m": d, "alpha": alpha}
        return np.array([v, omega])


def make_controller(ctx: ControllerContext) -> PurePursuit:
    """The factory: controller.params lookahead_s [s] and v_max [m/s], defaults above."""
    if ctx.model.state_names != ("x", "y", "theta"):
        raise ValueError(f"this pure pursuit drives the unicycle, not the {ctx.vehicle}")
    unknown = set(ctx.params) - set(DEFAULTS)
    if unknown:
        raise ValueError(f"unknown params {sorted(unknown)} (known: {sorted(DEFAULTS)})")
    p = {k: float(ctx.params.get(k, v)) for k, v in DEFAULTS.items()}
    if not p["lookahead_s"] >= ctx.dt:
        raise ValueError(f"lookahead_s must be at least the control period {ctx.dt:g} s")
    if not p["v_max"] > 0.0:
        raise ValueError("v_max must be positive")
    return PurePursuit(p["lookahead_s"], p["v_max"])
