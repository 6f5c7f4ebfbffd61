"""The unicycle's tyre slip (harness/plants/unicycle_slip.py): the identification from the
MJCF against closed-loop MuJoCo runs, on two contact softnesses; reproducibility; the slip
model's Jacobians against finite differences; the slip-aware reference's consistency.

Measured when written (mujoco 4.0.1, 1 ms step): the shipped MJCF gives k = 1.0894e-3 s^2/m
at 1 m/s, the run of unicycle_eight_onref_mujoco a slope of 1.1020e-3 (k / slope 0.989);
solref 0.004 s on the tyres and the ground k = 2.178e-3.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

import unimoto
from unimoto.harness.plants.cache import PlantCache
from unimoto.harness.plants.unicycle import MujocoUnicyclePlant
from unimoto.harness.plants.unicycle_slip import (
    SlipIdentity,
    SlipParams,
    identify_slip,
    sideslip,
    slip_f,
    slip_jacobians,
    slip_of_mjcf,
    slip_reference,
)
from unimoto.harness.references.unicycle import unicycle_reference
from unimoto.harness.run import Outcome
from unimoto.harness.run import run as harness_run
from unimoto.harness.shipped import mjcf_path
from unimoto.models import unicycle
from unimoto.models.base import FloatArray, wrap_angle

SCENARIO = "unicycle_eight_onref_mujoco"
SHIPPED_SOLREF = 'solref="0.002 1"'  # the tyre class and the ground (assets/mjcf/unicycle.xml)
SOFT_SOLREF = 'solref="0.004 1"'


def shipped_xml() -> str:
    return mjcf_path("unicycle.xml").read_text()


def soft_xml() -> str:
    xml = shipped_xml()
    assert xml.count(SHIPPED_SOLREF) == 2  # tyres and ground: MuJoCo mixes the two
    return xml.replace(SHIPPED_SOLREF, SOFT_SOLREF)


def run_slope(out: Outcome) -> float:
    """Slope k_run of beta = -k_run v omega over a run: beta the angle between the recorded
    planar velocity and the heading, v omega of the applied input (step 0 left out: the
    reset starts the velocity along the heading)."""
    a = out.arrays
    beta = wrap_angle(np.arctan2(a.vel[1:, 1], a.vel[1:, 0]) - a.x[1:, 2])
    vw = a.u[1:, 0] * a.u[1:, 1]
    return -float(vw @ beta) / float(vw @ vw)


def run_on(xml: str, tmp_path: Path) -> float:
    """k_run of the eight run on a plant compiled from `xml`."""
    path = tmp_path / "unicycle.xml"
    path.write_text(xml)
    scn = unimoto.load_scenario(SCENARIO)
    plants = PlantCache()
    plants.get(
        ("unicycle", scn.plant.timestep, scn.plant.mass_scale, ()),  # no road
        lambda: MujocoUnicyclePlant(timestep=scn.plant.timestep, xml_path=path),
    )
    out = harness_run(scenario=scn, out_dir=None, plants=plants)
    assert out.metrics["status"] == "ok"
    return run_slope(out)


@pytest.fixture(scope="module")
def shipped() -> SlipIdentity:
    return slip_of_mjcf(shipped_xml())


@pytest.fixture(scope="module")
def soft() -> SlipIdentity:
    return slip_of_mjcf(soft_xml())


def test_identified_k_fits_and_matches_the_eight_run(shipped: SlipIdentity) -> None:
    assert shipped.k == pytest.approx(1.0894e-3, rel=1e-3)  # [s^2/m]
    assert shipped.k_fit.r_squared > 1.0 - 1e-9
    assert shipped.k_fit.max_rel_residual < 1e-6  # linear over |omega| <= 2.5 rad/s
    assert max(abs(t.beta_std) for t in shipped.path_turns) < 1e-9  # the turns were steady
    k_run = run_slope(unimoto.run(SCENARIO))
    assert shipped.k / k_run == pytest.approx(1.0, abs=0.05)


def test_sideslip_depends_on_omega_not_on_v_omega(shipped: SlipIdentity) -> None:
    """Over speeds -0.5 .. 1.5 m/s beta = -tau omega holds and beta = -k v omega does not:
    the k law is right only at the paths' 1 m/s (and has the wrong sign reversing)."""
    assert shipped.tau_fit.r_squared > 0.9999
    assert shipped.tau == pytest.approx(shipped.k * shipped.speed, rel=2e-3)
    assert shipped.k_fit_all_speeds.r_squared < 0.8
    back = [t for t in shipped.check_turns if t.v < 0.0 and t.omega > 0.0]
    assert back and all(t.beta < 0.0 for t in back)  # beta = -tau omega, reversing too


def test_a_softer_contact_gives_another_k_that_matches_its_own_run(
    shipped: SlipIdentity, soft: SlipIdentity, tmp_path: Path
) -> None:
    assert soft.k / shipped.k > 1.5  # measured 2.0
    assert soft.k_fit.r_squared > 1.0 - 1e-9
    assert soft.k / run_on(soft_xml(), tmp_path) == pytest.approx(1.0, abs=0.05)
    assert shipped.k / run_on(shipped_xml(), tmp_path) == pytest.approx(1.0, abs=0.05)


def test_identification_is_reproducible(shipped: SlipIdentity) -> None:
    m = mujoco.MjModel.from_xml_string(shipped_xml())
    m.opt.timestep = 0.001
    again = identify_slip(m)
    assert again == shipped  # bit for bit: every float of every turn
    assert slip_of_mjcf(shipped_xml()) is shipped  # memoized per MJCF text and timestep
    assert slip_of_mjcf(shipped_xml(), timestep=0.002) is not shipped


PARAMS = [
    SlipParams(k=1.1e-3),
    SlipParams(tau=1.1e-3),
    SlipParams(k=0.4, tau=0.3, yaw_loss=0.2),  # large, so that every term shows
]


def central_differences(x: FloatArray, u: FloatArray, p: SlipParams) -> tuple[FloatArray, ...]:
    h = 1e-6
    A = np.column_stack(
        [(slip_f(x + h * e, u, p) - slip_f(x - h * e, u, p)) / (2 * h) for e in np.eye(3)]
    )
    B = np.column_stack(
        [(slip_f(x, u + h * e, p) - slip_f(x, u - h * e, p)) / (2 * h) for e in np.eye(2)]
    )
    return A, B


@pytest.mark.parametrize("p", PARAMS)
def test_slip_jacobians_match_central_differences(p: SlipParams) -> None:
    rng = np.random.default_rng(23)
    for _ in range(20):
        x = rng.uniform([-5.0, -5.0, -np.pi], [5.0, 5.0, np.pi])
        u = rng.uniform([-1.5, -2.5], [1.5, 2.5])
        A, B = slip_jacobians(x, u, p)
        A_fd, B_fd = central_differences(x, u, p)
        np.testing.assert_allclose(A, A_fd, atol=1e-8)
        np.testing.assert_allclose(B, B_fd, atol=1e-8)
        # dbeta/du enters B: without it B would be eq. 7.3's at theta + beta
        assert np.max(np.abs(B - unicycle.jacobians(x + [0, 0, sideslip(u, p)], u)[1])) > 0.0


def test_zero_slip_is_eq_7_1() -> None:
    rng = np.random.default_rng(7)
    x, u = rng.normal(size=3), rng.normal(size=2)
    np.testing.assert_array_equal(slip_f(x, u, SlipParams()), unicycle.f(x, u))
    for a, b in zip(slip_jacobians(x, u, SlipParams()), unicycle.jacobians(x, u), strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("p", [SlipParams(k=1.0894e-3), SlipParams(k=1.0894e-3, yaw_loss=1.8e-3)])
def test_slip_reference_is_a_trajectory_of_the_slip_model(p: SlipParams) -> None:
    """On the eight: the heading is the tangent minus beta(u_ref) exactly, and
    d theta_ref / dt = (1 - c v) omega_ref to O(s^2 gamma_dddot) (~5e-5 rad/s)."""
    ref = unicycle_reference("eight", speed=1.0)
    t = np.linspace(0.0, 13.0, 13001)
    dt = t[1] - t[0]
    gamma, (v, gd) = ref.states(t)[:, 2], ref.inputs(t).T
    gdd = np.gradient(gd, dt)
    theta, omega = slip_reference(gamma, v, gd, gdd, p)
    beta = np.array([sideslip(np.array([vi, wi]), p) for vi, wi in zip(v, omega, strict=True)])
    np.testing.assert_allclose(theta, gamma - beta, atol=1e-15)
    rate = np.gradient(theta, dt)[5:-5]
    lhs = ((1.0 - p.yaw_loss * v) * omega)[5:-5]
    assert np.max(np.abs(rate - lhs)) < 1e-4
    # The tangent's feedforward misses by s gamma_ddot: about 4.8e-3 rad/s at the peak.
    assert np.max(np.abs(rate - gd[5:-5])) > 4e-3
