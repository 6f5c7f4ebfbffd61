"""EKF, derivative-free KF, H-infinity KF and UKF on a simulated unicycle (and a 7-state model).

The unicycle drives a circle (R = 2 m, 1 m/s) on the paper-model plant, its wheels
slightly noisy (seeded); GPS measures (x, y) with std 0.05 m at 100 Hz for 20 s.
Measured here (seed 0, RMSE over t > 2 s; position = both axes together):
  ekf   position 0.027 m, heading 0.027 rad
  hinf  (theta = 0.01) position 0.027 m, heading 0.029 rad
  ukf   position 0.027 m, heading 0.027 rad
  dkf   position 0.013 m, heading 0.031 rad, velocity 0.054 m/s
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cache

import numpy as np
import pytest

from tests.filterpy_oracle import FilterpyEKF
from tests.helpers import BACKENDS, COMPILE
from unimoto.estimators.base import Estimator
from unimoto.estimators.dkf import (
    DerivativeFreeKF,
    brunovsky_matrices,
    check_channels,
    flat_to_pose,
    fuse_heading,
    kf_predict,
    kf_update,
    velocity_heading,
)
from unimoto.estimators.ekf import EKF
from unimoto.estimators.hinf_kf import HInfinityKF
from unimoto.estimators.propagation import process_noise, propagate, residual, wrap_states
from unimoto.estimators.ukf import UKF, angle_aware_mean
from unimoto.harness.plants.model import ModelPlant
from unimoto.models.base import FloatArray, Model, wrap_angle
from unimoto.models.belief import Belief
from unimoto.models.errors import EstimatorError
from unimoto.models.motorcycle import motorcycle_model
from unimoto.models.unicycle import unicycle_model

DT = 0.01  # filter / sensor period [s]
GPS_STD = 0.05  # [m]
MEAS_STD = np.array([GPS_STD, GPS_STD, 0.05])
UNI = unicycle_model()
XY = np.array([0, 1])


@dataclass(frozen=True)
class Log:
    x: FloatArray  # (N x 3) true state at the sensor instants
    vel: FloatArray  # (N x 2) true planar velocity
    u: FloatArray  # (N x 2) input the filter is told (the plant got it plus wheel noise)
    z: FloatArray  # (N x 2) GPS samples


def simulate(
    u_of_t: Callable[[float], FloatArray],
    *,
    x0: FloatArray,
    seed: int,
    duration: float = 20.0,
    wheel_std: float = 0.02,
) -> Log:
    rng = np.random.default_rng(seed)
    plant = ModelPlant(UNI, timestep=0.002)
    plant.reset(x0, u_of_t(0.0))
    n = round(duration / DT)
    xs, vels, us, zs = [], [], [], []
    for k in range(n):
        u = u_of_t(k * DT)
        x = plant.state()
        xs.append(x)
        zs.append(x[:2] + GPS_STD * rng.standard_normal(2))
        us.append(u)
        plant.advance(u + wheel_std * rng.standard_normal(2), DT)
        vels.append(plant.planar_velocity())
    return Log(np.array(xs), np.array(vels), np.array(us), np.array(zs))


@cache
def circle_log(seed: int = 0) -> Log:
    return simulate(lambda t: np.array([1.0, 0.5]), x0=np.zeros(3), seed=seed)


def run_filter(est: Estimator, log: Log, *, x0_offset=(0.1, -0.1, 0.1)) -> tuple[FloatArray, ...]:
    """Estimates (N x 3) and velocity estimates (N x 2) over the log (update, then predict)."""
    est.reset(log.x[0] + np.array(x0_offset), np.diag([0.1**2, 0.1**2, 0.1**2]))
    xh, vh = [], []
    for k in range(len(log.z)):
        b = est.update(log.z[k], XY)
        xh.append(b.x)
        vh.append(b.velocity if b.velocity is not None else np.full(2, np.nan))
        est.predict(log.u[k], DT)
    return np.array(xh), np.array(vh)


FILTERS: dict[str, Callable[[], Estimator]] = {
    "ekf": lambda: EKF(model=UNI, meas_std=MEAS_STD),
    "hinf": lambda: HInfinityKF(model=UNI, meas_std=MEAS_STD, theta=0.01),
    "ukf": lambda: UKF(model=UNI, meas_std=MEAS_STD),
    "dkf": lambda: DerivativeFreeKF(model=UNI, meas_std=MEAS_STD),
}


def rmse(xh: FloatArray, log: Log) -> tuple[float, float]:
    e = xh - log.x
    e[:, 2] = wrap_angle(e[:, 2])
    late = slice(len(e) // 10, None)
    return float(np.sqrt(np.mean(e[late, :2] ** 2))), float(np.sqrt(np.mean(e[late, 2] ** 2)))


@pytest.mark.parametrize("name", sorted(FILTERS))
def test_filter_beats_gps_noise(name: str) -> None:
    log = circle_log()
    xh, vh = run_filter(FILTERS[name](), log)
    pos, heading = rmse(xh, log)
    raw = float(np.sqrt(np.mean((log.z - log.x[:, :2])[len(log.z) // 10 :] ** 2)))
    assert 0.045 < raw < 0.055  # the GPS noise really is 0.05 m
    assert pos < 0.6 * GPS_STD  # measured 0.027 (ekf, hinf, ukf), 0.013 (dkf)
    assert heading < 0.05  # measured 0.027 (ekf, ukf), 0.029 (hinf), 0.031 (dkf) [rad]
    if name == "dkf":
        late = slice(len(vh) // 10, None)
        vel = float(np.sqrt(np.mean((vh - log.vel)[late] ** 2)))
        assert vel < 0.08  # measured 0.053 m/s


@pytest.mark.parametrize("name", sorted(FILTERS))
def test_same_seed_same_estimates(name: str) -> None:
    log = circle_log()
    a, va = run_filter(FILTERS[name](), log)
    b, vb = run_filter(FILTERS[name](), log)
    assert np.array_equal(a, b) and np.array_equal(va, vb, equal_nan=True)
    other = simulate(lambda t: np.array([1.0, 0.5]), x0=np.zeros(3), seed=1, duration=2.0)
    assert not np.array_equal(other.z, circle_log().z[: len(other.z)])


@pytest.mark.parametrize("backend", BACKENDS)
def test_ekf_equals_filterpy_across_the_wrap(backend: str) -> None:
    """The EKF's kernels vs filterpy's ExtendedKalmanFilter (the oracle), to 1e-12.

    Heading measured too, starting near +pi and turning left, so heading and innovation wrap.
    """
    x0 = np.array([0.0, 0.0, np.pi - 0.05])
    log = simulate(lambda t: np.array([1.0, 0.5]), x0=x0, seed=3, duration=3.0)
    rng = np.random.default_rng(4)
    th_meas = wrap_angle(log.x[:, 2] + 0.05 * rng.standard_normal(len(log.z)))
    q = np.array([0.1, 0.1, 0.05])
    ekf = EKF(model=UNI, meas_std=MEAS_STD, process_var=q, backend=backend)  # type: ignore[arg-type]
    oracle = FilterpyEKF(UNI, MEAS_STD, q)
    P0 = np.diag([0.01, 0.01, 0.04])
    ekf.reset(x0, P0)
    oracle.reset(x0, P0)
    wrapped = 0
    for k in range(len(log.z)):
        z = np.array([*log.z[k], th_meas[k]])
        idx = np.array([0, 1, 2]) if k % 3 else np.array([2, 0])  # channels vary by step
        b = ekf.update(z[idx], idx)
        oracle.update(z[idx], idx)
        assert np.max(np.abs(b.x - oracle.x)) < 1e-12 and np.max(np.abs(b.P - oracle.P)) < 1e-12
        wrapped += int(abs(b.x[2]) > 3.0 and np.sign(b.x[2]) != np.sign(x0[2]))
        b = ekf.predict(log.u[k], DT)
        oracle.predict(log.u[k], DT)
        assert np.max(np.abs(b.x - oracle.x)) < 1e-12 and np.max(np.abs(b.P - oracle.P)) < 1e-12
    assert wrapped > 0  # the heading did cross +-pi
    assert abs(wrap_angle(b.x[2] - log.x[-1, 2])) < 0.1


@pytest.mark.parametrize("name", ["ekf", "hinf", "ukf"])
def test_heading_innovation_is_wrapped(name: str) -> None:
    est = FILTERS[name]()
    prior = est.reset(np.array([0.0, 0.0, np.pi - 0.01]), np.diag([0.01, 0.01, 0.01]))
    post = est.update(np.array([-np.pi + 0.01]), np.array([2]))  # 0.02 rad ahead, across +-pi
    step = float(wrap_angle(post.x[2] - prior.x[2]))
    # K = (1/R) / (1/P - theta + 1/R) = 0.8 at theta = 0, of the wrapped innovation 0.02 rad
    theta = getattr(est, "theta", 0.0)
    gain = (1 / 0.05**2) / (1 / 0.01 - theta + 1 / 0.05**2)
    assert step == pytest.approx(gain * 0.02, rel=1e-6)
    assert -np.pi <= post.x[2] < np.pi


@pytest.mark.parametrize("name", sorted(FILTERS))
def test_empty_idx_leaves_belief_unchanged(name: str) -> None:
    est = FILTERS[name]()
    est.reset(np.array([1.0, 2.0, 0.3]), np.eye(3) * 0.01)
    before = est.predict(np.array([1.0, 0.2]), DT)
    after = est.update(np.zeros(0), np.zeros(0, dtype=int))
    assert np.array_equal(before.x, after.x) and np.array_equal(before.P, after.P)


def test_slow_gps_still_helps() -> None:
    """GPS at 10 Hz (idx empty at 9 of 10 steps): the EKF still beats one GPS sample."""
    log = circle_log()
    ekf = EKF(model=UNI, meas_std=MEAS_STD)
    ekf.reset(log.x[0], np.eye(3) * 0.01)
    xh = []
    for k in range(len(log.z)):
        idx = XY if k % 10 == 0 else np.zeros(0, dtype=int)
        xh.append(ekf.update(log.z[k][idx], idx).x)
        ekf.predict(log.u[k], DT)
    pos, heading = rmse(np.array(xh), log)
    assert pos < GPS_STD and heading < 0.08  # measured 0.044 m, 0.042 rad


def test_dkf_refuses_a_heading_channel() -> None:
    with pytest.raises(EstimatorError, match="theta"):
        DerivativeFreeKF(model=UNI, meas_std=MEAS_STD, measure=("x", "y", "theta"))
    with pytest.raises(EstimatorError, match="theta"):
        check_channels(UNI, ["theta"])
    dkf = DerivativeFreeKF(model=UNI, meas_std=MEAS_STD)
    dkf.reset(np.zeros(3), np.eye(3) * 0.01)
    with pytest.raises(EstimatorError, match="theta"):
        dkf.update(np.array([0.0, 0.0, 0.1]), np.array([0, 1, 2]))


def test_dkf_heading_continuous_through_a_stop_and_reversal() -> None:
    """Straight line at heading 0.7 rad, speed 1 -> 0 -> -1: the heading never flips by pi."""
    heading = 0.7

    def u_of_t(t: float) -> FloatArray:
        return np.array([np.clip(1.0 - 0.25 * (t - 2.0), -1.0, 1.0), 0.0])  # 0 at t = 6 s

    log = simulate(u_of_t, x0=np.array([0.0, 0.0, heading]), seed=5, duration=12.0)
    dkf = DerivativeFreeKF(model=UNI, meas_std=MEAS_STD, process_var=0.01)
    xh, vh = run_filter(dkf, log, x0_offset=(0.0, 0.0, 0.0))
    err = np.abs(wrap_angle(xh[:, 2] - heading))
    assert np.max(err) < 0.25  # measured 0.12, worst just after the stop
    assert np.max(np.abs(np.diff(xh[:, 2]))) < 0.05  # measured 0.015: no jump at the reversal
    moving = np.abs(log.u[:, 0]) > 0.5
    assert np.sqrt(np.mean(err[moving] ** 2)) < 0.05  # measured 0.024
    # the velocity estimate points backwards while reversing
    back = log.u[:, 0] < -0.5
    assert np.all(vh[back] @ np.array([np.cos(heading), np.sin(heading)]) < 0)


def test_dkf_heading_pieces() -> None:
    vel = np.array([-0.6, 0.8])  # |vel| = 1
    P_vel = np.diag([0.04, 0.01])
    th, var = velocity_heading(vel, P_vel, 1.0)
    assert th == pytest.approx(np.arctan2(0.8, -0.6))
    perp = np.array([-0.8, -0.6])
    assert var == pytest.approx(perp @ P_vel @ perp)  # sigma_perp^2 / |vel|^2
    th_back, _ = velocity_heading(vel, P_vel, -1.0)
    assert abs(wrap_angle(th_back - th - np.pi)) < 1e-12
    fused, fvar = fuse_heading(np.pi - 0.1, 0.01, -np.pi + 0.1, 0.03)  # across +-pi
    assert fused == pytest.approx(float(wrap_angle(np.pi - 0.1 + 0.25 * 0.2)))
    assert fvar == pytest.approx(0.0075)


def test_dkf_pose_covariance_is_the_mapped_flat_covariance() -> None:
    """J P4 J' with J the finite-difference Jacobian of (x, y, atan2(y_dot, x_dot))."""
    rng = np.random.default_rng(9)
    z = np.array([1.0, 0.8, -2.0, 0.6])
    M = rng.standard_normal((4, 4))
    P4 = M @ M.T * 0.01

    def pose(zz: FloatArray) -> FloatArray:
        return np.array([zz[0], zz[2], np.arctan2(zz[3], zz[1])])

    eps = 1e-6
    J = np.column_stack([(pose(z + e) - pose(z - e)) / (2 * eps) for e in np.eye(4) * eps])
    expected = J @ P4 @ J.T
    x, P = flat_to_pose(z, P4, 0.64, expected[2, 2], 0.05)
    assert np.array_equal(x, [1.0, -2.0, 0.64])
    assert np.max(np.abs(P - expected)) < 1e-9
    _, P_small = flat_to_pose(z, P4, 0.64, 0.25 * expected[2, 2], 0.05)  # heading filter tighter
    assert P_small[2, 2] == pytest.approx(0.25 * expected[2, 2])
    assert P_small[0, 2] == pytest.approx(0.5 * expected[0, 2])  # correlation kept
    assert np.linalg.eigvalsh(P_small)[0] > 0


def test_angle_aware_mean_across_pi() -> None:
    sig = np.array([[0.0, np.pi - 0.1], [1.0, -np.pi + 0.1], [2.0, np.pi - 0.1]])
    w = np.array([0.25, 0.5, 0.25])
    m = angle_aware_mean(sig, w, np.array([False, True]))
    assert m[0] == pytest.approx(1.0)
    assert abs(wrap_angle(m[1] - np.pi)) < 1e-12  # the naive weighted mean would be ~0


# ---------------------------------------------------------------- a 7-state motorcycle-like model
# the corrected roll equation (docs/mathematics.md), written here so that the truth the generic
# filters are tested against on n = 7 is independent of models/motorcycle.py (whose kernels the
# filters run). Jacobians by central differences.

_P, _B, _H, _G = 1.4, 0.6, 0.55, 9.81


def _moto_f(x: FloatArray, u: FloatArray) -> FloatArray:
    _, _, psi, phi, phid, v, delta = x
    sigma = np.tan(delta) / _P
    psi_dd_u = u[0] * np.tan(delta) / _P + u[1] * v / (_P * np.cos(delta) ** 2)
    phi_dd = (
        _G * np.sin(phi)
        + np.cos(phi) * ((1 + _H * sigma * np.sin(phi)) * sigma * v**2 + _B * psi_dd_u)
    ) / _H
    return np.array([v * np.cos(psi), v * np.sin(psi), v * sigma, phid, phi_dd, u[0], u[1]])


def _fd_jacobians(x: FloatArray, u: FloatArray) -> tuple[FloatArray, FloatArray]:
    eps = 1e-6
    A = np.column_stack(
        [(_moto_f(x + e, u) - _moto_f(x - e, u)) / (2 * eps) for e in np.eye(7) * eps]
    )
    B = np.column_stack(
        [(_moto_f(x, u + e) - _moto_f(x, u - e)) / (2 * eps) for e in np.eye(2) * eps]
    )
    return A, B


MOTO = Model(
    name="motorcycle_like",
    state_names=("x", "y", "psi", "phi", "phi_dot", "v", "delta"),
    input_names=("v_dot", "delta_dot"),
    angle_states=(2, 3, 6),
    f=_moto_f,
    jacobians=_fd_jacobians,
)


@cache
def moto_log() -> tuple[FloatArray, FloatArray, FloatArray]:
    """3 s at 5 m/s, roll held up by steering into the fall; (x, y, phi_dot) sensed."""
    rng = np.random.default_rng(7)
    x = np.array([0.0, 0.0, 0.0, 0.05, 0.0, 5.0, 0.0])
    xs, us, zs = [], [], []
    for _ in range(300):
        delta_cmd = -(1.0 * x[3] + 0.2 * x[4])
        u = np.array([0.0, 20.0 * (delta_cmd - x[6])])
        xs.append(x)
        us.append(u)
        zs.append(x[[0, 1, 4]] + np.array([0.05, 0.05, 0.01]) * rng.standard_normal(3))
        for _ in range(5):  # RK4 at 2 ms
            h = DT / 5
            k1 = _moto_f(x, u)
            k2 = _moto_f(x + 0.5 * h * k1, u)
            k3 = _moto_f(x + 0.5 * h * k2, u)
            k4 = _moto_f(x + h * k3, u)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return np.array(xs), np.array(us), np.array(zs)


# The filters run on the kernels of a built-in model: the motorcycle's, with the parameters
# of _moto_f, which it must equal (the log's truth stays the independent _moto_f).
MOTO_KERNELS = motorcycle_model()


def test_the_built_in_motorcycle_is_moto_f() -> None:
    xs, us, _ = moto_log()
    for x, u in zip(xs[::10], us[::10], strict=True):
        want = _moto_f(x, u)
        assert np.max(np.abs(MOTO_KERNELS.f(x, u) - want)) < 1e-12 * max(1.0, np.max(np.abs(want)))
        A_fd = _fd_jacobians(x, u)[0]
        assert np.max(np.abs(MOTO_KERNELS.jacobians(x, u)[0] - A_fd)) < 1e-6


def test_a_model_without_kernels_is_refused() -> None:
    for make in (EKF, HInfinityKF, UKF):
        with pytest.raises(EstimatorError, match="motorcycle_like"):
            make(model=MOTO, meas_std=np.full(7, 0.1))


@pytest.mark.parametrize("kind", ["ekf", "hinf", "ukf"])
def test_generic_filters_on_seven_states(kind: str) -> None:
    xs, us, zs = moto_log()
    assert np.max(np.abs(xs[:, 3])) < 0.1  # the simulated vehicle stayed up
    std = np.array([0.05, 0.05, 0.05, 0.05, 0.01, 0.1, 0.05])
    q = np.array([1e-4, 1e-4, 1e-4, 1e-4, 1e-3, 1e-4, 1e-4])
    model = MOTO_KERNELS
    est: Estimator = {
        "ekf": lambda: EKF(model=model, meas_std=std, process_var=q),
        "hinf": lambda: HInfinityKF(model=model, meas_std=std, process_var=q, theta=1e-3),
        "ukf": lambda: UKF(model=model, meas_std=std, process_var=q),
    }[kind]()
    x0 = xs[0] + np.array([0.0, 0.0, 0.0, -0.05, 0.0, 0.2, 0.0])  # roll and speed wrong
    est.reset(x0, np.diag([0.01, 0.01, 0.01, 0.01, 0.01, 0.1, 0.01]))
    idx = np.array([0, 1, 4])
    err = []
    for k in range(len(zs)):
        b = est.update(zs[k], idx)
        err.append(MOTO.error(b.x, xs[k]))
        est.predict(us[k], DT)
    e = np.abs(np.array(err))
    late = slice(200, None)
    assert (
        np.max(e[late, 3]) < 0.01
    )  # measured 0.0058: roll recovered from the gyro (0.05 at start)
    assert np.max(e[late, 5]) < 0.05  # measured 0.012: speed recovered from the positions
    assert np.sqrt(np.mean(e[late, :2] ** 2)) < 0.025  # measured 0.011 m


def test_roll_is_lost_without_a_gyro() -> None:
    """(x, y) only: roll is unobservable; its variance explodes and its estimate goes wrong."""
    xs, us, zs = moto_log()
    std = np.array([0.05, 0.05, 0.05, 0.05, 0.01, 0.1, 0.05])
    q = np.array([1e-4, 1e-4, 1e-4, 1e-4, 1e-3, 1e-4, 1e-4])
    ekf = EKF(model=MOTO_KERNELS, meas_std=std, process_var=q)
    ekf.reset(xs[0] + np.array([0, 0, 0, -0.05, 0, 0.2, 0]), np.diag([0.01] * 5 + [0.1, 0.01]))
    for k in range(len(zs)):
        b = ekf.update(zs[k][:2], XY)
        ekf.predict(us[k], DT)
    assert b.P[3, 3] > 10.0  # measured 163 rad^2 (started at 0.01)
    assert abs(b.x[3] - xs[-1][3]) > 0.1  # measured 1.8 rad


# ---------------------------------------------------------------- one source: backends, oracles
# The DKF and the UKF are kernels (estimators/dkf.py, ukf.py): run as written (interpreted)
# and compiled they must give the same bits; filterpy's filters are their oracles.

MOTO_KERNELS = motorcycle_model()  # the built-in motorcycle: its kernels propagate the UKF


def _steps(est: Estimator, n: int, x0: FloatArray, P0: FloatArray, steps: int) -> list[Belief]:
    """Beliefs of a seeded update/predict sequence whose measured channels vary (two, three
    with an angle, one, none), starting with the heading near +pi so that it wraps."""
    rng = np.random.default_rng(11)
    idx_cycle = [np.array([0, 1]), np.array([2, 0, 1]), np.array([1]), np.zeros(0, dtype=int)]
    out = [est.reset(x0, P0)]
    for k in range(steps):
        idx = idx_cycle[k % 4]
        if isinstance(est, DerivativeFreeKF):
            idx = idx[idx < 2]
        z = x0[idx] + 0.05 * rng.standard_normal(len(idx))
        out.append(est.update(z, idx))
        if n == 3:
            u = np.array([1.0, 0.5]) + 0.1 * rng.standard_normal(2)  # (v, omega)
        else:
            u = 0.05 * rng.standard_normal(2)  # (v_dot, delta_dot)
        out.append(est.predict(u, DT))
    return out


KERNEL_FILTERS: dict[str, Callable[[str], tuple[Estimator, int]]] = {
    "dkf": lambda b: (DerivativeFreeKF(model=UNI, meas_std=MEAS_STD, backend=b), 3),  # type: ignore[arg-type]
    "ukf": lambda b: (UKF(model=UNI, meas_std=MEAS_STD, backend=b), 3),  # type: ignore[arg-type]
    "ukf_motorcycle": lambda b: (
        UKF(model=MOTO_KERNELS, meas_std=np.full(7, 0.05), process_var=1e-3, backend=b),  # type: ignore[arg-type]
        7,
    ),
}


def _start(n: int) -> tuple[FloatArray, FloatArray]:
    if n == 3:
        return np.array([0.1, -0.2, np.pi - 0.02]), np.diag([0.01, 0.02, 0.03])
    return np.array([0.0, 0.0, np.pi - 0.02, 0.02, 0.0, 4.0, 0.0]), np.diag(
        [0.01] * 5 + [0.1, 0.01]
    )


@COMPILE
@pytest.mark.parametrize("name", sorted(KERNEL_FILTERS))
def test_kernel_filters_equal_on_both_backends(name: str) -> None:
    """compiled == interpreted, bit for bit: every belief (x, P, velocity) of 300 steps."""
    beliefs = {}
    for backend in ("compiled", "interpreted"):
        est, n = KERNEL_FILTERS[name](backend)
        beliefs[backend] = _steps(est, n, *_start(n), steps=300)
    wrapped = 0
    for a, b in zip(beliefs["compiled"], beliefs["interpreted"], strict=True):
        np.testing.assert_array_equal(a.x, b.x)
        np.testing.assert_array_equal(a.P, b.P)
        assert (a.velocity is None) == (b.velocity is None)
        if a.velocity is not None:
            np.testing.assert_array_equal(a.velocity, b.velocity)
        wrapped += int(a.x[2] < 0.0)
    assert wrapped > 0  # the heading did cross +-pi


def _filterpy_ukf(model: Model, meas_std: FloatArray, process_var: float) -> Callable[..., object]:
    """filterpy's UnscentedKalmanFilter set up as the UKF's equations say (Merwe points
    alpha 1, beta 2, kappa 0; angle-aware mean, wrapped residuals and sum), as steps
    (reset, update, predict) returning beliefs: the oracle."""
    from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

    n = model.n
    mask = np.zeros(n, dtype=bool)
    mask[list(model.angle_states)] = True

    def mean(s: FloatArray, w: FloatArray, m: np.ndarray) -> FloatArray:
        s = np.atleast_2d(s)
        out = w @ s
        if np.any(m):
            a = s[:, m]
            out[m] = np.arctan2(w @ np.sin(a), w @ np.cos(a))
        return out

    pts = MerweScaledSigmaPoints(n, 1.0, 2.0, 0.0, subtract=lambda a, b: residual(a, b, mask))
    f = UnscentedKalmanFilter(
        dim_x=n,
        dim_z=n,
        dt=DT,
        hx=lambda x: x,
        fx=lambda x, dt, u: propagate(model.code, model.prm, x, u, dt, 0.01),
        points=pts,
        x_mean_fn=lambda s, w: wrap_states(mean(s, w, mask), mask),
        residual_x=lambda a, b: residual(a, b, mask),
    )
    f.state_add = lambda x, dx: wrap_states(np.asarray(x) + dx, mask)

    def step(kind: str, *args: FloatArray) -> Belief:
        if kind == "reset":
            f.x, f.P = wrap_states(args[0], mask), np.array(args[1])
        elif kind == "predict":
            f.Q = process_noise(np.broadcast_to(np.float64(process_var), (n,)).copy(), DT)
            f.predict(dt=DT, u=args[0])
        elif len(args[1]):
            i = args[1]
            zm = mask[i]
            f.residual_z = lambda a, b: residual(a, b, zm)
            f.z_mean = lambda s, w: mean(s, w, zm)
            f.sigmas_f = pts.sigma_points(f.x, f.P)
            f.update(args[0], R=np.diag(meas_std[i] ** 2), hx=lambda x: np.asarray(x)[i])
        return Belief(np.array(f.x), np.array(f.P))

    return step


class _Oracle:
    """The Estimator protocol over `_filterpy_ukf`'s steps."""

    def __init__(self, step: Callable[..., Belief]) -> None:
        self.step = step

    def reset(self, x0: FloatArray, P0: FloatArray) -> Belief:
        return self.step("reset", x0, P0)

    def predict(self, u: FloatArray, dt: float) -> Belief:
        return self.step("predict", np.asarray(u, dtype=np.float64))

    def update(self, z: FloatArray, idx: FloatArray) -> Belief:
        return self.step("update", np.asarray(z, dtype=np.float64), np.asarray(idx, dtype=int))


@pytest.mark.parametrize("name", ["ukf", "ukf_motorcycle"])
@pytest.mark.parametrize("backend", BACKENDS)
def test_ukf_equals_filterpy(name: str, backend: str) -> None:
    """The UKF's kernels against filterpy's UnscentedKalmanFilter over 300 seeded steps
    (measured: equal bit for bit on both backends; 1e-12 allowed for other BLAS builds)."""
    est, n = KERNEL_FILTERS[name](backend)
    model = {"ukf": UNI, "ukf_motorcycle": MOTO_KERNELS}[name]
    std = MEAS_STD if n == 3 else np.full(7, 0.05)
    oracle = _Oracle(_filterpy_ukf(model, std, 0.1 if n == 3 else 1e-3))  # type: ignore[arg-type]
    ours = _steps(est, n, *_start(n), steps=300)
    theirs = _steps(oracle, n, *_start(n), steps=300)  # type: ignore[arg-type]
    for a, b in zip(ours, theirs, strict=True):
        np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(a.P, b.P, rtol=0, atol=1e-12)


def test_dkf_kalman_steps_equal_filterpy() -> None:
    """kf_predict / kf_update (the DKF's Brunovsky filter) against filterpy's KalmanFilter,
    with the DKF's F, B, Q and H over 400 seeded steps (measured: equal bit for bit)."""
    from filterpy.kalman import KalmanFilter

    rng = np.random.default_rng(5)
    kf = KalmanFilter(dim_x=4, dim_z=2, dim_u=2)
    z, P = np.array([0.1, 1.0, -0.2, 0.3]), np.diag([0.01, 0.02, 0.01, 0.03])
    kf.x, kf.P = z.copy(), P.copy()
    F, B, Q = brunovsky_matrices(DT, np.array([0.05, 0.02]))
    for k in range(400):
        a = rng.standard_normal(2)
        kf.predict(u=a, B=B, F=F, Q=Q)
        z, P = kf_predict(z, P, a, F, B, Q)
        np.testing.assert_allclose(z, kf.x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(P, kf.P, rtol=0, atol=1e-12)
        rows = [0, 2] if k % 3 else [2]
        H = np.eye(4)[rows]
        R = np.diag(np.full(len(rows), 0.05**2))
        y = z[rows] + 0.05 * rng.standard_normal(len(rows))
        kf.update(y, R=R, H=H)
        status, z, P = kf_update(z, P, y, R, H)
        assert status == 0
        np.testing.assert_allclose(z, kf.x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(P, kf.P, rtol=0, atol=1e-12)


@pytest.mark.parametrize("backend", BACKENDS)
def test_kernel_filters_raise_as_before(backend: str) -> None:
    """The status codes come back as the exceptions the filterpy filters raised."""
    ukf = UKF(model=UNI, meas_std=[0.05, 0.0, 0.05], backend=backend)  # type: ignore[arg-type]
    ukf.reset(np.zeros(3), np.eye(3) * 0.01)
    with pytest.raises(EstimatorError, match=r"finite and > 0 for measured states: \['y'\]"):
        ukf.update(np.zeros(2), np.array([0, 1]))
    ukf.reset(np.zeros(3), np.diag([0.01, -0.01, 0.01]))  # not positive definite
    with pytest.raises(np.linalg.LinAlgError, match="2-th leading minor"):
        ukf.predict(np.array([1.0, 0.0]), DT)
    ukf.reset(np.zeros(3), np.eye(3) * 0.01)
    with pytest.raises(ValueError, match="infs or NaNs"):
        ukf.predict(np.array([np.inf, 0.0]), DT)  # the predicted P is not finite
    dkf = DerivativeFreeKF(model=UNI, meas_std=[0.05, np.nan, 0.1], backend=backend)  # type: ignore[arg-type]
    dkf.reset(np.zeros(3), np.eye(3) * 0.01)
    with pytest.raises(EstimatorError, match=r"measured states: \['y'\]"):
        dkf.update(np.zeros(2), np.array([0, 1]))
    with pytest.raises(EstimatorError, match="cannot measure theta"):
        dkf.update(np.zeros(1), np.array([2]))
