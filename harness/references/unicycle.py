"""Reference paths for the unicycle (Sects. 7.2.6 and 7.3.3; Figs. 7.2-7.4 and 7.14).

Every reference gives the state x_ref = (x_d [m], y_d [m], theta_d [rad]) and the
feedforward u_ref = (v_d [m/s], omega_d [rad/s]) that moves the model of eq. 7.1 exactly
along it (the u* of eq. 7.5, docs/mathematics.md), and the flat output (position, velocity,
acceleration of the planar point, eq. 7.54). theta_d = atan2(y_d', x_d') as in Sect.
7.2.6, unwrapped (continuous in t, not wrapped to [-pi, pi): compare it through
`Model.error`). The seed does not give its paths; these are:

- "circle": radius R = size (default 2 m), counter-clockwise, centre (0, R): it starts at
  (0, 0) heading +x. Speed exactly `speed`. Periodic (duration None).
- "eight": Gerono's lemniscate (a sin w, (a/2) sin 2w), a = size = half-width (default
  2 m), shifted so that it starts at the top of its right lobe at (0, 0) heading +x; the
  lobes span x in [-a/sqrt2 - a, a - a/sqrt2], y in [-a, 0]. Driven at constant arc-length
  speed `speed` (exactly, to ~1e-10). Periodic.
- "curve": a complex-curved closed path like Fig. 7.14: the polar curve
  rho(w) = R (1 + 0.15 cos 3w + 0.1 sin 2w), R = size (default 2 m); rho > 0, so it never
  stops or crosses itself; its curvature changes sign (concave dents) and stays within
  [-1.62, 1.92] / R. Moved
  rigidly to start at (0, 0) heading +x; constant arc-length speed. Periodic.
- "parking": the parallel-parking manoeuvre of Fig. 7.4, W = size (default 1 m):
  (1) forward along +x from (0, 0), decelerating from `speed` to a stop over L1 = 3 W,
  v(t) = speed (1 - S(t / T1)), T1 = 2 L1 / speed; (2) reverse along the S-curve
  y = -W S((L1 - x) / Lx), Lx = 3 W, with x(t) = L1 - Lx S((t - T1) / T2), starting and
  ending at rest, T2 chosen so the peak reversing speed is `speed`; it ends at (0, -W),
  theta = 0, right below the start. S is the degree-7 smoothstep. While reversing,
  theta_d = atan2(-y_d', -x_d') = atan(dy/dx) (the heading of the vehicle, not of its
  motion) and v_d < 0; theta_d stays continuous through both stops. duration = T1 + T2
  (14.1 s for W = 1 m at 1 m/s); after it the reference holds still.
- "waypoints": the [x, y] points smoothed into a natural cubic spline (C2) over the
  cumulative chord length, run at constant arc-length speed `speed` from the first point
  along its tangent; duration = arc length / speed. Beyond the last point it goes on along
  the last tangent (the natural spline's curvature is zero there, so this stays C2).

`size` and `waypoints` are ignored by the paths that do not use them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from unimoto.harness.references.paths import UNICYCLE_PATHS
from unimoto.harness.references.spline import CurveMotion, curve_motion, smoothstep, waypoint_curve
from unimoto.models.base import FloatArray
from unimoto.models.unicycle import INPUT_NAMES, STATE_NAMES


def _rot(a: float) -> FloatArray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s], [s, c]])


@dataclass(frozen=True)
class CircleCurve:
    """c(w) = (R sin w, R (1 - cos w)): counter-clockwise from (0, 0) heading +x."""

    radius: float  # R [m]
    tau_start: float = 0.0
    tau_end: float = 2.0 * math.pi
    periodic: bool = True
    breaks: tuple[float, ...] = ()

    def derivs(self, tau: FloatArray) -> FloatArray:
        R = self.radius
        s, c = np.sin(tau), np.cos(tau)
        return np.stack(
            [
                np.stack([R * s, R * (1.0 - c)], axis=-1),
                np.stack([R * c, R * s], axis=-1),
                np.stack([-R * s, R * c], axis=-1),
                np.stack([-R * c, -R * s], axis=-1),
            ]
        )


@dataclass(frozen=True)
class EightCurve:
    """Gerono's lemniscate g(w) = (a sin w, (a/2) sin 2w), read from w0 = pi/4, minus g(w0)."""

    half_width: float  # a [m]
    tau_start: float = 0.0
    tau_end: float = 2.0 * math.pi
    periodic: bool = True
    breaks: tuple[float, ...] = ()

    def derivs(self, tau: FloatArray) -> FloatArray:
        a, w = self.half_width, np.asarray(tau) + 0.25 * math.pi
        s1, c1, s2, c2 = np.sin(w), np.cos(w), np.sin(2.0 * w), np.cos(2.0 * w)
        x0, y0 = a * math.sin(0.25 * math.pi), 0.5 * a
        return np.stack(
            [
                np.stack([a * s1 - x0, 0.5 * a * s2 - y0], axis=-1),
                np.stack([a * c1, a * c2], axis=-1),
                np.stack([-a * s1, -2.0 * a * s2], axis=-1),
                np.stack([-a * c1, -4.0 * a * c2], axis=-1),
            ]
        )


@dataclass(frozen=True)
class RoseCurve:
    """Polar curve rho(w) (cos w, sin w), rho = R (1 + 0.15 cos 3w + 0.1 sin 2w), moved
    rigidly (rotation `rot`, offset `origin`) so that it starts at (0, 0) heading +x."""

    radius: float  # R [m]
    tau_start: float = 0.0
    tau_end: float = 2.0 * math.pi
    periodic: bool = True
    breaks: tuple[float, ...] = ()
    rot: FloatArray = field(default_factory=lambda: np.eye(2))
    origin: FloatArray = field(default_factory=lambda: np.zeros(2))

    def _raw(self, tau: FloatArray) -> FloatArray:
        R, w = self.radius, np.asarray(tau)
        rho = R * (1.0 + 0.15 * np.cos(3 * w) + 0.1 * np.sin(2 * w))
        r1 = R * (-0.45 * np.sin(3 * w) + 0.2 * np.cos(2 * w))
        r2 = R * (-1.35 * np.cos(3 * w) - 0.4 * np.sin(2 * w))
        r3 = R * (4.05 * np.sin(3 * w) - 0.8 * np.cos(2 * w))
        u = np.stack([np.cos(w), np.sin(w)], axis=-1)  # radial unit vector
        n = np.stack([-np.sin(w), np.cos(w)], axis=-1)  # its derivative
        col = lambda z: z[..., None]  # noqa: E731
        return np.stack(
            [
                col(rho) * u,
                col(r1) * u + col(rho) * n,  # c' = rho' u + rho n
                col(r2 - rho) * u + col(2.0 * r1) * n,  # c'' = (rho'' - rho) u + 2 rho' n
                col(r3 - 3.0 * r1) * u + col(3.0 * r2 - rho) * n,
            ]
        )

    def derivs(self, tau: FloatArray) -> FloatArray:
        d = self._raw(tau) @ self.rot.T
        d[0] = d[0] - self.origin
        return d

    @staticmethod
    def anchored(radius: float) -> RoseCurve:
        raw = RoseCurve(radius)._raw(np.array([0.0]))
        rot = _rot(-math.atan2(raw[1, 0, 1], raw[1, 0, 0]))
        return RoseCurve(radius, rot=rot, origin=rot @ raw[0, 0])


@dataclass(frozen=True)
class UnicycleCurveReference:
    """A curve run at constant speed: v_d = |r'|, omega_d = (r' x r'') / |r'|^2 (eq. 7.1)."""

    name: str
    motion: CurveMotion
    duration: float | None
    state_names: tuple[str, ...] = STATE_NAMES
    input_names: tuple[str, ...] = INPUT_NAMES
    _last: list = field(default_factory=list, repr=False, compare=False)

    def states(self, t: FloatArray) -> FloatArray:
        """x_ref at times t (N,): (N, 3)."""
        r, heading = self.motion.at(np.atleast_1d(t))
        return np.column_stack([r[0, :, 0], r[0, :, 1], heading])

    def inputs(self, t: FloatArray) -> FloatArray:
        """u_ref at times t (N,): (N, 2) = (v_d, omega_d)."""
        r, _ = self.motion.at(np.atleast_1d(t))
        r1, r2 = r[1], r[2]
        v2 = np.einsum("ij,ij->i", r1, r1)
        omega = (r1[:, 0] * r2[:, 1] - r1[:, 1] * r2[:, 0]) / v2  # theta_dot of atan2(r')
        return np.column_stack([np.sqrt(v2), omega])

    def flats(self, t: FloatArray) -> FloatArray:
        """(3, N, 2): position, velocity, acceleration of the path at times t (N,)."""
        r, _ = self.motion.at(np.atleast_1d(t))
        return r[:3]

    def _one(self, t: float) -> tuple[FloatArray, float]:
        """r (4, 2) and heading at one time, cached: the loop asks state, input, flat at one t."""
        hit = self._last
        if hit and hit[0] == t:
            return hit[1], hit[2]
        r, heading = self.motion.at(np.array([t], dtype=np.float64))
        hit[:] = [t, r[:, 0], float(heading[0])]
        return r[:, 0], float(heading[0])

    def state(self, t: float) -> FloatArray:
        r, heading = self._one(t)
        return np.array([r[0, 0], r[0, 1], heading])

    def input(self, t: float) -> FloatArray:
        r, _ = self._one(t)
        (a, b), (c, d) = r[1], r[2]
        v2 = a * a + b * b
        return np.array([math.sqrt(v2), (a * d - b * c) / v2])

    def flat(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        r, _ = self._one(t)
        return r[0].copy(), r[1].copy(), r[2].copy()


# Antiderivative of the smoothstep, for the decelerating forward run of the parking path.
_S7_INT = np.polynomial.polynomial.polyint([0.0, 0.0, 0.0, 0.0, 35.0, -84.0, 70.0, -20.0])
_S7_PEAK = 2.1875  # S'(1/2) = 140 / 64


@dataclass(frozen=True)
class ParkingReference:
    """The parallel-parking manoeuvre (see the module docstring for its definition).

    speed: v0 [m/s]; width: W [m], the lateral offset of the slot; forward: L1 [m];
    back: Lx [m]; t_forward: T1 [s]; t_back: T2 [s].
    """

    speed: float
    width: float
    forward: float
    back: float
    t_forward: float
    t_back: float
    name: str = "parking"
    state_names: tuple[str, ...] = STATE_NAMES
    input_names: tuple[str, ...] = INPUT_NAMES
    _last: list = field(default_factory=list, repr=False, compare=False)

    @property
    def duration(self) -> float:
        return self.t_forward + self.t_back

    def _eval(self, t: FloatArray) -> tuple[FloatArray, ...]:
        """(x, y, theta, v, omega, xd, yd, xdd, ydd), each (N,)."""
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        v0, W, L1, Lx, T1, T2 = (
            self.speed,
            self.width,
            self.forward,
            self.back,
            self.t_forward,
            self.t_back,
        )
        # Phase 1, t < T1: x = v0 (t - T1 Sint(t/T1)), y = 0, theta = 0 (straight before 0).
        u1 = np.clip(t / T1, 0.0, 1.0)
        x1 = v0 * (t - T1 * np.polynomial.polynomial.polyval(u1, _S7_INT))
        xd1 = v0 * (1.0 - smoothstep(u1))
        xdd1 = -v0 * smoothstep(t / T1, 1) / T1
        # Phase 2, t >= T1: progress q = S(tau) in [0, 1], x = L1 - Lx q, y = -W S(q).
        tau = np.clip((t - T1) / T2, 0.0, 1.0)
        q = smoothstep(tau)
        qd = smoothstep((t - T1) / T2, 1) / T2
        qdd = smoothstep((t - T1) / T2, 2) / T2**2
        k = W / Lx
        s0, s1, s2 = smoothstep(q), smoothstep(q, 1), smoothstep(q, 2)
        x2, xd2, xdd2 = L1 - Lx * q, -Lx * qd, -Lx * qdd
        y2, yd2, ydd2 = -W * s0, -W * s1 * qd, -W * (s2 * qd**2 + s1 * qdd)
        slope = k * s1  # dy/dx along the S-curve
        theta2 = np.arctan(slope)  # = atan2(-yd, -xd) while reversing (xd < 0)
        v2 = -Lx * qd * np.sqrt(1.0 + slope**2)  # signed: reversing
        omega2 = k * s2 * qd / (1.0 + slope**2)  # d/dt atan(k S'(q))
        ph1 = t < T1
        z = np.zeros_like(t)

        def pick(a: FloatArray, b: FloatArray) -> FloatArray:
            return np.asarray(np.where(ph1, a, b), dtype=np.float64)

        return (
            pick(x1, x2),
            pick(z, y2),
            pick(z, theta2),
            pick(xd1, v2),
            pick(z, omega2),
            pick(xd1, xd2),
            pick(z, yd2),
            pick(xdd1, xdd2),
            pick(z, ydd2),
        )

    def states(self, t: FloatArray) -> FloatArray:
        x, y, th, *_ = self._eval(t)
        return np.column_stack([x, y, th])

    def inputs(self, t: FloatArray) -> FloatArray:
        _, _, _, v, w, *_ = self._eval(t)
        return np.column_stack([v, w])

    def flats(self, t: FloatArray) -> FloatArray:
        x, y, _, _, _, xd, yd, xdd, ydd = self._eval(t)
        return np.stack(
            [np.column_stack([x, y]), np.column_stack([xd, yd]), np.column_stack([xdd, ydd])]
        )

    def _one(self, t: float) -> FloatArray:
        """The 9 values of `_eval` at one time, cached for state / input / flat at one t."""
        hit = self._last
        if hit and hit[0] == t:
            return hit[1]
        vals = np.array([a[0] for a in self._eval(np.array([t], dtype=np.float64))])
        hit[:] = [t, vals]
        return vals

    def state(self, t: float) -> FloatArray:
        return self._one(t)[0:3].copy()

    def input(self, t: float) -> FloatArray:
        return self._one(t)[3:5].copy()

    def flat(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        a = self._one(t)
        return a[0:2].copy(), a[5:7].copy(), a[7:9].copy()


def parking_reference(*, speed: float, width: float = 1.0) -> ParkingReference:
    """Parallel parking with slot offset W = width [m] at peak speed `speed` [m/s]."""
    L1 = Lx = 3.0 * width
    t1 = 2.0 * L1 / speed  # the decelerating run covers speed T1 / 2
    t2 = Lx * _S7_PEAK * math.sqrt(1.0 + (width / Lx * _S7_PEAK) ** 2) / speed
    return ParkingReference(speed, width, L1, Lx, t1, t2)


def unicycle_reference(
    path: str,
    *,
    speed: float,
    size: float | None = None,
    waypoints: Sequence[Sequence[float]] | None = None,
) -> UnicycleCurveReference | ParkingReference:
    """The unicycle reference `path` (one of UNICYCLE_PATHS) at `speed` [m/s]; see module doc."""
    if not (speed > 0.0 and math.isfinite(speed)):
        raise ValueError(f"speed must be a positive number [m/s], got {speed}")
    if size is not None and not (size > 0.0 and math.isfinite(size)):
        raise ValueError(f"size must be a positive number [m], got {size}")
    match path:
        case "circle":
            motion = curve_motion(CircleCurve(size or 2.0), speed=speed)
            return UnicycleCurveReference("circle", motion, None)
        case "eight":
            motion = curve_motion(EightCurve(size or 2.0), speed=speed)
            return UnicycleCurveReference("eight", motion, None)
        case "curve":
            motion = curve_motion(RoseCurve.anchored(size or 2.0), speed=speed)
            return UnicycleCurveReference("curve", motion, None)
        case "parking":
            return parking_reference(speed=speed, width=size or 1.0)
        case "waypoints":
            if waypoints is None:
                raise ValueError("path 'waypoints' needs waypoints (a list of [x, y] points)")
            motion = curve_motion(waypoint_curve(waypoints, degree=3), speed=speed)
            return UnicycleCurveReference("waypoints", motion, motion.timing.length / speed)
        case _:
            raise ValueError(
                f"unknown unicycle path {path!r}; valid paths: {', '.join(UNICYCLE_PATHS)}"
            )
