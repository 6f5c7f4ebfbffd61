"""The unicycle robot's tyre slip, identified from its compiled MJCF, and the slip model.

The MuJoCo robot (assets/mjcf/unicycle.xml) does not roll like eq. 7.1: in a turn its tyres
creep sideways, so the velocity of the axle centre points off its heading by a sideslip
angle beta. MuJoCo's friction is a soft constraint whose steady tangential velocity grows
with the force it carries, so the lateral creep velocity is proportional to the lateral
force m v omega (the centripetal force of the turn):

  v_lat = -tau v omega   =>   beta = atan(v_lat / v) = -tau omega        (1)

tau [s] the tyres' lateral creep time. The issue's law beta = -k v omega (k [s^2/m],
i.e. [rad / ((m/s) (rad/s))]) is (1) at one speed v0, k = tau / v0. All of Table 7.1's
paths run at v0 = 1 m/s, where the two laws are the same; `identify_slip` measures both and
says how far the k law is off at other speeds.

The identification is a pure function of the compiled MjModel: steady turns, each on a
fresh MjData of its own, with the wheels driven as the plant drives them (velocity servos
at omega_l,r = (v -+ omega b / 2) / r_w). No run's data is fitted.

The slip model (the issue's opt-in term; the chapter's eq. 7.1 stays the default):

  x_dot = v cos(theta + beta),  y_dot = v sin(theta + beta),  theta_dot = (1 - c v) omega,
  beta = -(k v + tau) omega                                                  (2)

with both laws in one (k = 0: law (1); tau = 0: the issue's law), and its Jacobians.
c [s/m] is the yaw-rate loss, a second, smaller mismatch the steady turns measure
(c = 0: theta_dot = omega, the issue's model).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial

import mujoco
import numpy as np

from unimoto.harness.plants.health import route_warnings
from unimoto.harness.plants.unicycle import (
    quat_mul,
    quat_to_mat,
    wheel_speeds,
    yaw_of_quat,
    yaw_quat,
)
from unimoto.models.base import FloatArray, Model
from unimoto.models.unicycle import ANGLE_STATES, INPUT_NAMES, STATE_NAMES

# Table 7.1's paths (circle R = 2 m, eight a = 2 m, curve R = 2 m) run at 1 m/s; their
# omega_ref spans [-2.40, 2.40] rad/s (eight), [-0.81, 0.96] (curve), 0.5 (circle).
PATH_SPEED = 1.0  # [m/s]
PATH_OMEGAS = (-2.5, -2.0, -1.5, -1.0, -0.5, -0.25, 0.25, 0.5, 1.0, 1.5, 2.0, 2.5)  # [rad/s]
# Other shipped speeds (parking 0.5, waypoints 0.8) and beyond, reversing included: the
# check of how each law carries over to them.
CHECK_SPEEDS = (-0.5, 0.25, 0.5, 0.8, 1.0, 1.5)  # [m/s]
CHECK_OMEGAS = (-2.0, -1.0, -0.5, 0.5, 1.0, 2.0)  # [rad/s]

SETTLE_S = 1.0  # [s] standing still to find the rest height and tilt (as the plant does)
TURN_S = 1.0  # [s] of steady turn before sampling (transients are gone within 0.2 s)
SAMPLE_S = 0.25  # [s] of steady turn averaged
SAMPLE_EVERY = 5  # physics steps between samples


@dataclass(frozen=True)
class SteadyTurn:
    """One steady turn at wheel commands for (v, omega), averaged over SAMPLE_S.

    v, omega: the commanded input [m/s], [rad/s]; beta: mean sideslip [rad] at the axle
    centre, atan(v_lat / v_long) in the chassis frame (the angle between the velocity and
    the heading; the same sign convention reversing); beta_std: its spread over the samples
    [rad] (steadiness); speed: mean signed v_long [m/s]; yaw_rate: mean world-z angular
    velocity of the chassis [rad/s].
    """

    v: float
    omega: float
    beta: float
    beta_std: float
    speed: float
    yaw_rate: float


@dataclass(frozen=True)
class LineFit:
    """Least squares y = -c x through the origin: c, R^2 = 1 - SS_res / SS_tot (SS_tot about
    the mean of y), and the largest |residual| relative to the largest |y| (linearity)."""

    c: float
    r_squared: float
    max_rel_residual: float


@dataclass(frozen=True)
class SlipIdentity:
    """The tyres' cornering compliance of one compiled MJCF.

    k: [s^2/m] = [rad / ((m/s) (rad/s))], beta = -k v omega fitted on steady turns at
      speed (= PATH_SPEED) over path_turns (the omegas of Table 7.1's paths);
      k_fit: that fit's R^2 and linearity.
    tau: [s], beta = -tau omega (law (1)) fitted over all turns (path_turns and
      check_turns, several speeds, reversing included); tau_fit: its fit.
    k_fit_all_speeds: the law beta = -k' v omega refitted over all turns (k' in k_fit's c):
      how badly the k law carries to other speeds.
    yaw_loss: [s/m], omega_achieved = omega (1 - yaw_loss v): the wheels' longitudinal
      creep and servo error under the differential force that balances the turn's yaw
      moment (fitted over all forward turns); yaw_loss_fit: its fit.
    """

    k: float
    speed: float
    k_fit: LineFit
    tau: float
    tau_fit: LineFit
    k_fit_all_speeds: LineFit
    yaw_loss: float
    yaw_loss_fit: LineFit
    path_turns: tuple[SteadyTurn, ...]
    check_turns: tuple[SteadyTurn, ...]


# --- pure functions: the slip model (2) ---------------------------------------------------


@dataclass(frozen=True)
class SlipParams:
    """beta = -(k v + tau) omega: k [s^2/m], tau [s]; theta_dot = (1 - c v) omega: c =
    yaw_loss [s/m] (see the module docstring). All zero: eq. 7.1."""

    k: float = 0.0
    tau: float = 0.0
    yaw_loss: float = 0.0


def sideslip(u: FloatArray, p: SlipParams) -> float:
    """beta [rad] = -(k v + tau) omega for u = (v [m/s], omega [rad/s])."""
    v, w = float(u[0]), float(u[1])
    return -(p.k * v + p.tau) * w


def slip_f(x: FloatArray, u: FloatArray, p: SlipParams) -> FloatArray:
    """(2): x_dot = v cos(theta + beta), y_dot = v sin(theta + beta),
    theta_dot = (1 - c v) omega."""
    v, w = float(u[0]), float(u[1])
    a = float(x[2]) + sideslip(u, p)  # direction of the velocity, theta + beta
    return np.array([v * math.cos(a), v * math.sin(a), (1.0 - p.yaw_loss * v) * w])


def slip_jacobians(x: FloatArray, u: FloatArray, p: SlipParams) -> tuple[FloatArray, FloatArray]:
    """A = df/dx (3 x 3), B = df/du (3 x 2) of (2); beta depends on u, not on x.

    With a = theta + beta, dbeta/dv = -k omega, dbeta/domega = -(k v + tau):
      A = [[0, 0, -v sin a], [0, 0, v cos a], [0, 0, 0]]            (eq. 7.2 at a)
      B = [[cos a - v sin a dbeta/dv,  -v sin a dbeta/domega],
           [sin a + v cos a dbeta/dv,   v cos a dbeta/domega],
           [-c omega,                   1 - c v             ]]         (eq. 7.3 plus slip)
    """
    v, w = float(u[0]), float(u[1])
    a = float(x[2]) + sideslip(u, p)
    c, s = math.cos(a), math.sin(a)
    db_dv = -p.k * w
    db_dw = -(p.k * v + p.tau)
    A = np.array([[0.0, 0.0, -v * s], [0.0, 0.0, v * c], [0.0, 0.0, 0.0]])
    B = np.array(
        [
            [c - v * s * db_dv, -v * s * db_dw],
            [s + v * c * db_dv, v * c * db_dw],
            [-p.yaw_loss * w, 1.0 - p.yaw_loss * v],
        ]
    )
    return A, B


def slip_model(p: SlipParams) -> Model:
    """The slip model (2) as a `Model` (states x, y, theta; inputs v, omega)."""
    return Model(
        name="unicycle_slip",
        state_names=STATE_NAMES,
        input_names=INPUT_NAMES,
        angle_states=ANGLE_STATES,
        f=partial(slip_f, p=p),
        jacobians=partial(slip_jacobians, p=p),
    )


def slip_reference(
    gamma: FloatArray, v: FloatArray, gamma_dot: FloatArray, gamma_ddot: FloatArray,
    p: SlipParams,
) -> tuple[FloatArray, FloatArray]:  # fmt: skip
    """The heading and yaw-rate feedforward that move (2) along a path, each (N,).

    gamma: the path's tangent angle [rad], v its speed [m/s] (constant), gamma_dot,
    gamma_ddot its first two time derivatives. The velocity of (2) points along
    theta + beta, so the heading must be theta_ref = gamma - beta(v, omega_ref), and
    theta_dot = (1 - c v) omega gives (1 - c v) omega_ref = theta_ref_dot
    = gamma_dot - d beta / dt = gamma_dot + s omega_ref_dot, s = k v + tau, g = 1 - c v
    (v constant). Its solution is the series omega_ref = gamma_dot / g + s gamma_ddot / g^2
    + s^2 gamma_dddot / g^3 + ...; to first order in s (s ~ 1e-3 s; the next term is up to
    4.6e-5 rad/s on the eight):
      omega_ref = (gamma_dot + s gamma_ddot / g) / g,   theta_ref = gamma + s omega_ref,
    so theta_ref = gamma - beta(v, omega_ref) holds exactly and theta_ref_dot = g omega_ref
    to O(s^2 gamma_dddot). Returns (theta_ref, omega_ref).
    """
    v = np.asarray(v, dtype=np.float64)
    s = p.k * v + p.tau
    g = 1.0 - p.yaw_loss * v
    omega_ref = (np.asarray(gamma_dot) + s * np.asarray(gamma_ddot) / g) / g
    return np.asarray(gamma, dtype=np.float64) + s * omega_ref, omega_ref


# --- identification -----------------------------------------------------------------------


@dataclass(frozen=True)
class _Robot:
    """Indices and geometry of the robot in a compiled unicycle MjModel."""

    qpos0: int  # free joint qpos address: pos (3), quat wxyz (4)
    qvel0: int  # free joint dof address: world lin. vel (3), body ang. vel (3)
    wheel_qpos: tuple[int, int]
    wheel_dof: tuple[int, int]
    act: tuple[int, int]
    radius: float  # wheel radius r_w [m]
    track: float  # b [m]


def _robot(m: mujoco.MjModel) -> _Robot:
    """Read as MujocoUnicyclePlant reads them (harness/plants/unicycle.py)."""

    def idx(kind: mujoco.mjtObj, name: str) -> int:
        i = int(mujoco.mj_name2id(m, kind, name))
        if i < 0:
            raise ValueError(f"the MJCF has no {kind.name} named {name!r}")
        return i

    J, B = mujoco.mjtObj.mjOBJ_JOINT, mujoco.mjtObj.mjOBJ_BODY
    root = idx(J, "root")
    wl, wr = idx(J, "wheel_left"), idx(J, "wheel_right")
    left, right = idx(B, "wheel_left"), idx(B, "wheel_right")
    tyre = idx(mujoco.mjtObj.mjOBJ_GEOM, "tyre_left")
    A = mujoco.mjtObj.mjOBJ_ACTUATOR
    return _Robot(
        qpos0=int(m.jnt_qposadr[root]),
        qvel0=int(m.jnt_dofadr[root]),
        wheel_qpos=(int(m.jnt_qposadr[wl]), int(m.jnt_qposadr[wr])),
        wheel_dof=(int(m.jnt_dofadr[wl]), int(m.jnt_dofadr[wr])),
        act=(idx(A, "drive_left"), idx(A, "drive_right")),
        radius=float(m.geom_size[tyre][0]),
        track=float(m.body_pos[left][1] - m.body_pos[right][1]),
    )


def _rest(m: mujoco.MjModel, rb: _Robot) -> tuple[float, FloatArray]:
    """Axle height [m] and tilt (wxyz, yaw removed) after standing still SETTLE_S."""
    d = mujoco.MjData(m)
    d.qpos[rb.qpos0 + 2] = rb.radius
    mujoco.mj_step(m, d, max(1, round(SETTLE_S / m.opt.timestep)))
    q = np.array(d.qpos[rb.qpos0 + 3 : rb.qpos0 + 7])
    tilt = quat_mul(yaw_quat(-yaw_of_quat(q)), q)
    return float(d.qpos[rb.qpos0 + 2]), tilt / np.linalg.norm(tilt)


def steady_turn(
    m: mujoco.MjModel, v: float, omega: float, *, rest: tuple[float, FloatArray] | None = None
) -> SteadyTurn:
    """Drive the robot of `m` at wheel commands for (v, omega) on a fresh MjData: start
    rolling at rest height and tilt, wheels already at speed (as the plant's reset), run
    TURN_S, then average SAMPLE_S. rest: `_rest(m, ...)` when already known."""
    rb = _robot(m)
    height, tilt = rest if rest is not None else _rest(m, rb)
    d = mujoco.MjData(m)
    i, j = rb.qpos0, rb.qvel0
    q = quat_mul(yaw_quat(0.0), tilt)
    d.qpos[i : i + 3] = (0.0, 0.0, height)
    d.qpos[i + 3 : i + 7] = q
    d.qvel[j : j + 3] = (v, 0.0, 0.0)
    d.qvel[j + 3 : j + 6] = quat_to_mat(q).T @ np.array([0.0, 0.0, omega])  # body frame
    cmd = wheel_speeds(np.array([v, omega]), radius=rb.radius, track=rb.track)
    d.qvel[list(rb.wheel_dof)] = cmd
    d.ctrl[list(rb.act)] = cmd
    mujoco.mj_forward(m, d)
    mujoco.mj_step(m, d, max(1, round(TURN_S / m.opt.timestep)))
    n = max(1, round(SAMPLE_S / (SAMPLE_EVERY * m.opt.timestep)))
    beta, speed, yaw = np.empty(n), np.empty(n), np.empty(n)
    for s in range(n):
        mujoco.mj_step(m, d, SAMPLE_EVERY)
        th = yaw_of_quat(d.qpos[i + 3 : i + 7])
        vx, vy = float(d.qvel[j]), float(d.qvel[j + 1])
        v_long = vx * math.cos(th) + vy * math.sin(th)  # chassis frame
        v_lat = -vx * math.sin(th) + vy * math.cos(th)
        beta[s] = math.atan(v_lat / v_long)  # x_dot = v cos(theta + beta) for either sign of v
        speed[s] = v_long
        yaw[s] = float((quat_to_mat(d.qpos[i + 3 : i + 7]) @ d.qvel[j + 3 : j + 6])[2])
    if not np.all(np.isfinite(beta)):
        raise ValueError(f"the steady turn at v = {v}, omega = {omega} did not stay finite")
    return SteadyTurn(
        v=float(v),
        omega=float(omega),
        beta=float(beta.mean()),
        beta_std=float(beta.std()),
        speed=float(speed.mean()),
        yaw_rate=float(yaw.mean()),
    )


def fit_through_origin(x: FloatArray, y: FloatArray) -> LineFit:
    """y = -c x by least squares: c = -sum(x y) / sum(x^2); R^2 and max relative residual."""
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    c = -float(x @ y) / float(x @ x)
    res = y + c * x
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    return LineFit(
        c=c,
        r_squared=1.0 - float(res @ res) / ss_tot,
        max_rel_residual=float(np.max(np.abs(res)) / np.max(np.abs(y))),
    )


def identify_slip(
    m: mujoco.MjModel,
    *,
    speed: float = PATH_SPEED,
    omegas: Sequence[float] = PATH_OMEGAS,
    check_speeds: Sequence[float] = CHECK_SPEEDS,
    check_omegas: Sequence[float] = CHECK_OMEGAS,
) -> SlipIdentity:
    """The SlipIdentity of the robot compiled in `m` (its timestep included: MuJoCo clamps
    a contact's time constant to at least 2 timesteps). `m` is not modified."""
    route_warnings()
    rb = _robot(m)
    rest = _rest(m, rb)
    path = tuple(steady_turn(m, speed, w, rest=rest) for w in omegas)
    check = tuple(steady_turn(m, v, w, rest=rest) for v in check_speeds for w in check_omegas)
    turns = path + check

    def arr(ts: Sequence[SteadyTurn], f: str) -> FloatArray:
        return np.array([getattr(t, f) for t in ts])

    # beta = -k v omega on Table 7.1's paths' speed.
    k_fit = fit_through_origin(arr(path, "v") * arr(path, "omega"), arr(path, "beta"))
    # beta = -tau omega, and the k law, over every speed.
    tau_fit = fit_through_origin(arr(turns, "omega"), arr(turns, "beta"))
    k_all = fit_through_origin(arr(turns, "v") * arr(turns, "omega"), arr(turns, "beta"))
    # omega_achieved - omega = -yaw_loss v omega, over the forward turns.
    fwd = tuple(t for t in turns if t.v > 0.0)
    yaw_fit = fit_through_origin(
        arr(fwd, "v") * arr(fwd, "omega"), arr(fwd, "yaw_rate") - arr(fwd, "omega")
    )
    return SlipIdentity(
        k=k_fit.c,
        speed=float(speed),
        k_fit=k_fit,
        tau=tau_fit.c,
        tau_fit=tau_fit,
        k_fit_all_speeds=k_all,
        yaw_loss=yaw_fit.c,
        yaw_loss_fit=yaw_fit,
        path_turns=path,
        check_turns=check,
    )


@functools.lru_cache(maxsize=16)
def _identify_text(xml: str, timestep: float) -> SlipIdentity:
    m = mujoco.MjModel.from_xml_string(xml)
    m.opt.timestep = timestep
    return identify_slip(m)


def slip_of_mjcf(xml: str, *, timestep: float = 0.001) -> SlipIdentity:
    """identify_slip of the MJCF text `xml` compiled at `timestep` [s], with the default
    grids; memoized per (MJCF text, timestep), so a plant built twice identifies once.
    MuJoCo is deterministic: a recomputation gives the same figures bit for bit."""
    return _identify_text(xml, float(timestep))
