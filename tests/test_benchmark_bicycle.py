"""MuJoCo's rolling contact against the benchmark bicycle (Meijaard et al. 2007).

The MJCF's mass and geometry must be the benchmark's; its linearization about upright rolling
must give the published eigenvalues (5 % is the requirement; the bounds below are the
measured errors with a margin, so they also catch regressions):

  quantity            published    measured here   error
  caster at 5 m/s     -14.0784     -14.0955        0.12 %
  capsize at 5 m/s    -0.3229      -0.32227        0.19 %
  weave at 5 m/s      -0.7753      -0.77198        0.43 % (real part)
                      +-4.4649i    +-4.46811i      0.07 % (imaginary part)
  weave speed         4.2924       4.2939          0.04 %
  capsize speed       6.0243       6.0223          0.03 %
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from unimoto.harness.fidelity import bicycle as pb

LAMBDA = np.pi / 10  # steer axis tilt [rad]
W = 1.02  # wheelbase [m]
C = 0.08  # trail [m]
G = 9.81  # [m/s^2]


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return pb.load_benchmark_bicycle()


@pytest.fixture(scope="module")
def modes5(model: mujoco.MjModel) -> pb.BicycleModes:
    return pb.bicycle_modes(model, 5.0)


def _to_mujoco(i_bench: np.ndarray) -> np.ndarray:
    """Inertia tensor from the benchmark frame (x fwd, y right, z down) to MuJoCo's (z up)."""
    r = np.diag([1.0, -1.0, -1.0])
    return r @ i_bench @ r.T


def _world_inertia(m: mujoco.MjModel, d: mujoco.MjData, body: str) -> np.ndarray:
    """A body's inertia tensor about its centre of mass, in world axes (3 x 3)."""
    b = m.body(body).id
    r = d.ximat[b].reshape(3, 3)  # principal axes of inertia in world axes
    return r @ np.diag(m.body_inertia[b]) @ r.T


def test_mass_properties_are_the_benchmark(model: mujoco.MjModel) -> None:
    d = mujoco.MjData(model)
    mujoco.mj_forward(model, d)
    bench = {
        # name: (mass [kg], centre of mass (x, z) in the benchmark frame [m], inertia [kg m^2])
        "rear_wheel": (2.0, (0.0, -0.3), np.diag([0.0603, 0.12, 0.0603])),
        "rear_frame": (85.0, (0.3, -0.9), np.array([[9.2, 0, 2.4], [0, 11, 0], [2.4, 0, 2.8]])),
        "front_frame": (
            4.0,
            (0.9, -0.7),
            np.array([[0.05892, 0, -0.00756], [0, 0.06, 0], [-0.00756, 0, 0.00708]]),
        ),
        "front_wheel": (3.0, (W, -0.35), np.diag([0.1405, 0.28, 0.1405])),
    }
    for name, (mass, (x, z), inertia) in bench.items():
        b = model.body(name).id
        assert model.body_mass[b] == pytest.approx(mass, rel=1e-12)
        np.testing.assert_allclose(d.xipos[b], [x, 0.0, -z], atol=1e-12)
        np.testing.assert_allclose(_world_inertia(model, d, name), _to_mujoco(inertia), atol=1e-9)
    assert model.opt.gravity[2] == pytest.approx(-G)


def test_steer_axis_and_trail(model: mujoco.MjModel) -> None:
    d = mujoco.MjData(model)
    mujoco.mj_forward(model, d)
    j = model.joint("steer").id
    axis, anchor = d.xaxis[j], d.xanchor[j]
    assert np.arctan2(-axis[0], axis[2]) == pytest.approx(LAMBDA, abs=1e-12)  # top tilted back
    x_ground = anchor[0] - anchor[2] * axis[0] / axis[2]  # where the steer axis meets z = 0
    contacts = sorted(d.contact[i].pos[0] for i in range(d.ncon))
    assert contacts == pytest.approx([0.0, W], abs=1e-9)  # rear and front contact points
    assert x_ground - contacts[1] == pytest.approx(C, abs=1e-9)


def test_static_wheel_loads(model: mujoco.MjModel) -> None:
    """Normal forces of the settled, upright rolling bicycle are the moment balance's."""
    d = pb.upright_rolling(model, 5.0)
    normal = {}
    for i in range(d.ncon):
        f = np.zeros(6)
        mujoco.mj_contactForce(model, d, i, f)
        normal[model.geom(d.contact[i].geom[1]).name] = f[0]
    total = float(np.sum(model.body_mass)) * G
    front = G * (85.0 * 0.3 + 4.0 * 0.9 + 3.0 * W) / W  # moments about the rear contact
    assert normal["front_tyre"] == pytest.approx(front, rel=1e-4)
    assert normal["rear_tyre"] == pytest.approx(total - front, rel=1e-4)


def test_linearization_splits_and_reduces_exactly(model: mujoco.MjModel) -> None:
    d = pb.upright_rolling(model, 5.0)
    a = pb.transition_matrix(model, d)
    assert np.array_equal(a, pb.transition_matrix(model, d))  # deterministic
    lat, sym = pb.lateral_indices(model)
    scale = np.abs(a).max()
    # Mirror symmetry: no coupling between the lateral and the symmetric coordinates.
    assert np.abs(a[np.ix_(lat, sym)]).max() < 1e-9 * scale
    assert np.abs(a[np.ix_(sym, lat)]).max() < 1e-9 * scale
    # The reduced 6-state system keeps exactly the bicycle's eigenvalues of the full 18.
    dt = model.opt.timestep
    s_full = pb.continuous_eigenvalues(a, dt)
    v = float(d.qvel[0])
    modes = pb.classify_modes(pb.continuous_eigenvalues(pb.reduced_lateral(a, model, v), dt), v)
    for z in (modes.weave, modes.weave.conjugate(), modes.capsize, modes.caster):
        assert np.abs(s_full - z).min() < 1e-6 * max(1.0, abs(z))
    # The other lateral eigenvalues are the tyres' slip modes, far faster than the bicycle's.
    assert len(modes.contact) == 2
    assert min(abs(z) for z in modes.contact) > 100.0 * abs(modes.caster)
    # The full spectrum has 6 neutral eigenvalues: x, y, heading, both wheel angles, speed.
    assert np.sum(np.abs(s_full) < 1e-2) == 6


def test_eigenvalues_at_5_m_per_s(modes5: pb.BicycleModes) -> None:
    assert modes5.speed == pytest.approx(5.0, rel=1e-6)
    assert modes5.caster == pytest.approx(pb.PUBLISHED_CASTER_5, rel=0.005)  # measured 0.12 %
    assert modes5.capsize == pytest.approx(pb.PUBLISHED_CAPSIZE_5, rel=0.01)  # 0.19 %
    weave = pb.PUBLISHED_WEAVE_5
    assert modes5.weave.real == pytest.approx(weave.real, rel=0.01)  # 0.43 %
    assert modes5.weave.imag == pytest.approx(weave.imag, rel=0.005)  # 0.07 %


def test_weave_and_capsize_speeds(model: mujoco.MjModel) -> None:
    v_weave = pb.weave_speed(model, lo=3.5, hi=5.0)
    v_capsize = pb.capsize_speed(model, lo=5.5, hi=7.0)
    assert v_weave == pytest.approx(pb.PUBLISHED_WEAVE_SPEED, rel=0.005)  # measured 0.04 %
    assert v_capsize == pytest.approx(pb.PUBLISHED_CAPSIZE_SPEED, rel=0.005)  # 0.03 %
    # Between the two speeds the upright bicycle is self-stable: every mode decays.
    mid = pb.bicycle_modes(model, 0.5 * (v_weave + v_capsize))
    assert max(mid.weave.real, mid.capsize, mid.caster) < 0.0


def _roll_history(m: mujoco.MjModel, speed: float, duration: float) -> np.ndarray:
    d = pb.upright_rolling(m, speed)
    d.qvel[3] = 0.05  # roll-rate kick [rad/s]
    roll = np.empty(round(duration / m.opt.timestep))
    for k in range(roll.size):
        mujoco.mj_step(m, d)
        w, x, y, z = d.qpos[3:7]
        roll[k] = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    return roll


def test_nonlinear_rolling_agrees_with_the_modes(model: mujoco.MjModel) -> None:
    """A kicked bicycle recovers above the weave speed and weaves up below it."""
    window = round(2.0 / model.opt.timestep)
    stable = np.abs(_roll_history(model, 5.0, 10.0))
    assert stable[-window:].max() < 0.05 * stable[:window].max()  # measured 0.026
    unstable = np.abs(_roll_history(model, 4.0, 10.0))
    assert unstable[-window:].max() > 4.0 * unstable[:window].max()  # measured 9.2
