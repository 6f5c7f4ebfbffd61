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
  at rest (v = 0)     +-3.131643   +-3.131609      0.0011 %
                      +-5.530944   +-5.530768      0.0032 %

The published values at rest and at 0.5 m/s are the eigenvalues of the benchmark's linearized
equations M q'' + v C1 q' + (g K0 + v^2 K2) q = 0 (Meijaard et al. 2007, eqs. (A1)-(A27)),
computed here from the benchmark's parameters and checked against the paper's matrices.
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
    for z in (*modes.weave, modes.capsize, modes.caster):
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
    assert modes5.oscillatory and modes5.weave[1] == modes5.weave[0].conjugate()
    assert modes5.weave[0].real == pytest.approx(weave.real, rel=0.01)  # 0.43 %
    assert modes5.weave[0].imag == pytest.approx(weave.imag, rel=0.005)  # 0.07 %


def test_weave_and_capsize_speeds(model: mujoco.MjModel) -> None:
    v_weave = pb.weave_speed(model, lo=3.5, hi=5.0)
    v_capsize = pb.capsize_speed(model, lo=5.5, hi=7.0)
    assert v_weave == pytest.approx(pb.PUBLISHED_WEAVE_SPEED, rel=0.005)  # measured 0.04 %
    assert v_capsize == pytest.approx(pb.PUBLISHED_CAPSIZE_SPEED, rel=0.005)  # 0.03 %
    # Between the two speeds the upright bicycle is self-stable: every mode decays.
    mid = pb.bicycle_modes(model, 0.5 * (v_weave + v_capsize))
    assert max(mid.weave[0].real, mid.capsize, mid.caster) < 0.0


BENCH = dict(  # the benchmark's parameters (Meijaard et al. 2007, Table 1), SI units
    rR=0.3, mR=2.0, IRxx=0.0603, IRyy=0.12,
    xB=0.3, zB=-0.9, mB=85.0, IBxx=9.2, IByy=11.0, IBzz=2.8, IBxz=2.4,
    xH=0.9, zH=-0.7, mH=4.0, IHxx=0.05892, IHyy=0.06, IHzz=0.00708, IHxz=-0.00756,
    rF=0.35, mF=3.0, IFxx=0.1405, IFyy=0.28,
)  # fmt: skip


def benchmark_matrices() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(M, C1, K0, K2) of the linearized benchmark bicycle, from its parameters.

    Meijaard et al. (2007), Appendix A: the whole bicycle T and the front assembly A,
    their masses, centres of mass and inertias, then eqs. for M, C1, K0 and K2.
    """
    p = BENCH
    sl, cl = np.sin(LAMBDA), np.cos(LAMBDA)
    mT = p["mR"] + p["mB"] + p["mH"] + p["mF"]
    xT = (p["xB"] * p["mB"] + p["xH"] * p["mH"] + W * p["mF"]) / mT
    zT = (-p["rR"] * p["mR"] + p["zB"] * p["mB"] + p["zH"] * p["mH"] - p["rF"] * p["mF"]) / mT
    ITxx = (
        p["IRxx"] + p["IBxx"] + p["IHxx"] + p["IFxx"] + p["mR"] * p["rR"] ** 2
        + p["mB"] * p["zB"] ** 2 + p["mH"] * p["zH"] ** 2 + p["mF"] * p["rF"] ** 2
    )  # fmt: skip
    ITxz = (
        p["IBxz"] + p["IHxz"] - p["mB"] * p["xB"] * p["zB"] - p["mH"] * p["xH"] * p["zH"]
        + p["mF"] * W * p["rF"]
    )  # fmt: skip
    ITzz = (
        p["IRxx"] + p["IBzz"] + p["IHzz"] + p["IFxx"] + p["mB"] * p["xB"] ** 2
        + p["mH"] * p["xH"] ** 2 + p["mF"] * W**2
    )  # fmt: skip
    mA = p["mH"] + p["mF"]
    xA = (p["xH"] * p["mH"] + W * p["mF"]) / mA
    zA = (p["zH"] * p["mH"] - p["rF"] * p["mF"]) / mA
    IAxx = p["IHxx"] + p["IFxx"] + p["mH"] * (p["zH"] - zA) ** 2 + p["mF"] * (p["rF"] + zA) ** 2
    IAxz = (
        p["IHxz"] - p["mH"] * (p["xH"] - xA) * (p["zH"] - zA)
        + p["mF"] * (W - xA) * (p["rF"] + zA)
    )  # fmt: skip
    IAzz = p["IHzz"] + p["IFxx"] + p["mH"] * (p["xH"] - xA) ** 2 + p["mF"] * (W - xA) ** 2
    uA = (xA - W - C) * cl - zA * sl
    IAll = mA * uA**2 + IAxx * sl**2 + 2 * IAxz * sl * cl + IAzz * cl**2
    IAlx = -mA * uA * zA + IAxx * sl + IAxz * cl
    IAlz = mA * uA * xA + IAxz * sl + IAzz * cl
    mu = C / W * cl
    SR, SF = p["IRyy"] / p["rR"], p["IFyy"] / p["rF"]
    ST = SR + SF
    SA = mA * uA + mu * mT * xT
    M = np.array(
        [[ITxx, IAlx + mu * ITxz], [IAlx + mu * ITxz, IAll + 2 * mu * IAlz + mu**2 * ITzz]]
    )
    K0 = np.array([[mT * zT, -SA], [-SA, -SA * sl]])
    K2 = np.array([[0.0, (ST - mT * zT) / W * cl], [0.0, (SA + SF * sl) / W * cl]])
    C1 = np.array(
        [
            [0.0, mu * ST + SF * cl + ITxz / W * cl - mu * mT * zT],
            [-(mu * ST + SF * cl), IAlz / W * cl + mu * (SA + ITzz / W * cl)],
        ]
    )
    return M, C1, K0, K2


def benchmark_eigenvalues(v: float) -> np.ndarray:
    """The 4 eigenvalues [1/s] of the benchmark at forward speed v [m/s], sorted."""
    M, C1, K0, K2 = benchmark_matrices()
    Mi = np.linalg.inv(M)
    a = np.block([[np.zeros((2, 2)), np.eye(2)], [-Mi @ (G * K0 + v * v * K2), -Mi @ (v * C1)]])
    return np.sort_complex(np.linalg.eigvals(a))


def test_benchmark_equations_are_the_published() -> None:
    """M, C1, K0, K2 from the parameters equal the paper's, and give its eigenvalues."""
    M, C1, K0, K2 = benchmark_matrices()
    np.testing.assert_allclose(
        M, [[80.81722, 2.31941332208709], [2.31941332208709, 0.29784188199686]], rtol=1e-13
    )
    c1 = [[0, 33.86641391492494], [-0.85035641456978, 1.68540397397560]]
    np.testing.assert_allclose(C1, c1, rtol=1e-13)
    k0 = [[-80.95, -2.59951685249872], [-2.59951685249872, -0.80329488458618]]
    np.testing.assert_allclose(K0, k0, rtol=1e-13)
    np.testing.assert_allclose(K2, [[0, 76.59734589573222], [0, 2.65431523794604]], rtol=1e-13)
    s5 = benchmark_eigenvalues(5.0)
    assert s5[0].real == pytest.approx(pb.PUBLISHED_CASTER_5, abs=1e-4)
    assert s5[3].real == pytest.approx(pb.PUBLISHED_CAPSIZE_5, abs=1e-4)
    assert s5[2] == pytest.approx(pb.PUBLISHED_WEAVE_5, abs=1e-4)
    at_rest = benchmark_eigenvalues(0.0)
    np.testing.assert_allclose(at_rest.imag, 0.0, atol=1e-12)
    published = np.sort(np.r_[pb.PUBLISHED_AT_REST, -np.asarray(pb.PUBLISHED_AT_REST)])
    np.testing.assert_allclose(at_rest.real, published, rtol=1e-12)
    # The weave pair forms from two real eigenvalues between 0.68 and 0.69 m/s.
    assert np.all(benchmark_eigenvalues(0.68).imag == 0.0)
    assert np.count_nonzero(benchmark_eigenvalues(0.69).imag) == 2


@pytest.mark.parametrize("speed", [0.0, 0.5])
def test_eigenvalues_below_the_weave_pair(model: mujoco.MjModel, speed: float) -> None:
    """At rest and at 0.5 m/s all four modes are real: MuJoCo finds them to 0.02 %."""
    modes = pb.bicycle_modes(model, speed)
    assert modes.speed == pytest.approx(speed, abs=1e-6)
    assert not modes.oscillatory
    bench = benchmark_eigenvalues(speed).real  # caster, capsize, weave's two, ascending
    ours = np.array([modes.caster, modes.capsize, modes.weave[1].real, modes.weave[0].real])
    # measured: 3.2e-5 at most at v = 0, 1.2e-4 at 0.5 m/s (the weave's faster branch)
    np.testing.assert_allclose(ours, bench, rtol=1e-4 if speed == 0.0 else 2e-4)
    if speed == 0.0:  # at rest: two pairs +-s, the inverted pendulum's
        np.testing.assert_allclose(ours[::-1], -ours, rtol=1e-6)  # measured 5e-8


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
