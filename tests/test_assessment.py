"""The loop records what the consistency and attenuation checks need, and the metrics
carry their figures and the provenance."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import unimoto
from unimoto.harness.output.attenuation import disturbance_estimate
from unimoto.harness.output.provenance import ENVIRONMENT_FIELDS, scenario_hash
from unimoto.harness.scenario import to_yaml
from unimoto.models.unicycle import unicycle_model

SCENARIO = """\
name: checks
vehicle: unicycle
duration: 6.0
seed: 4
plant: {kind: model, timestep: 0.001}
reference: {path: circle, speed: 1.0}
initial_error: {x: 0.1, y: -0.1, theta: 0.05}
controller: {kind: hinf, rate_hz: 100, r: 0.1, rho: 10.0, q: [10, 10, 10]}
estimator: {kind: ekf, measure: [x, y], noise_std: [0.05, 0.05], rate_hz: [50, 50]}
"""


@pytest.fixture(scope="module")
def outcome(tmp_path_factory: pytest.TempPathFactory) -> unimoto.Outcome:
    path = Path(tmp_path_factory.mktemp("checks")) / "checks.yaml"
    path.write_text(SCENARIO)
    return unimoto.run(path)


def test_metrics_carry_consistency_path_frame_effort_attenuation(outcome) -> None:
    m = outcome.metrics
    N = len(outcome.t)
    nees = m["estimator_consistency"]["nees"]
    assert nees["samples"] == N - 1 and nees["dof"] == 3.0  # every step but the last
    nis = m["estimator_consistency"]["nis"]
    assert nis["samples"] == (N - 1 + 1) // 2  # GPS at 50 Hz: every other control step
    assert nis["dof"] == 2.0
    assert 0.0 < nis["inside"] <= 1.0 and m["consistency"]["nis"] == pytest.approx(nis["ratio"])
    assert set(m["estimator_consistency"]["nees_by_group"]) == {"position", "theta"}
    assert set(m["path_rmse"]) == {"cross_track", "heading", "lag"}
    assert m["effort"]["steps"] == N - 1
    assert m["attenuation_check"]["intervals"] == N - 1
    assert m["attenuation"]["rho_min"] == m["attenuation_check"]["rho_min"]


def test_provenance_names_versions_and_the_resolved_scenario(outcome) -> None:
    fp = outcome.metrics["provenance"]
    assert all(fp.get(k) for k in ("numpy", "mujoco", "scipy", "filterpy", "rerun_sdk"))
    assert set(ENVIRONMENT_FIELDS) <= set(fp)
    assert len(fp["scenario_sha256"]) == 64


def test_recorded_covariances_and_linearization_are_the_loop_s(outcome) -> None:
    a = outcome.arrays
    N = len(a.t)
    assert a.P_hat is not None and np.isfinite(a.P_hat[: N - 1]).all()
    # the prior of step k + 1 is the posterior of step k propagated: larger in x, y
    assert np.all(a.P_prior[1 : N - 1, 0, 0] > a.P_hat[: N - 2, 0, 0])  # type: ignore[index]
    fused = np.isfinite(a.z_meas[:, 0])  # type: ignore[index]
    assert fused[::2][: (N - 1) // 2].all() and not fused[1::2].any()
    # the disturbance estimate on the model plant is the linearization error alone:
    # f(x, u) - f(x_ref, u_ref) - A e - B (u - u_ref) at the interval's midpoint
    model = unicycle_model()
    d = disturbance_estimate(
        a.t,
        a.x - a.x_ref,
        a.u,
        a.u_ref,
        a.A_lin,
        a.B_lin,
        angle_states=(2,),  # type: ignore[arg-type]
    )
    k = np.arange(N - 1)
    xm, xrm = 0.5 * (a.x[k] + a.x[k + 1]), 0.5 * (a.x_ref[k] + a.x_ref[k + 1])
    urm = 0.5 * (a.u_ref[k] + a.u_ref[k + 1])
    em = xm - xrm
    lin = np.array(
        [
            model.f(xm[j], a.u[j])
            - model.f(xrm[j], urm[j])
            - a.A_lin[j] @ em[j]  # type: ignore[index]
            - a.B_lin[j] @ (a.u[j] - urm[j])  # type: ignore[index]
            for j in k
        ]
    )
    scale = np.max(np.abs(lin))
    assert scale > 1e-4  # started off the reference: a linearization error to measure
    np.testing.assert_allclose(d, lin, atol=1e-3 * scale)  # measured: 2.5e-4 * scale


def test_the_scenario_hash_is_of_the_resolved_yaml(tmp_path: Path) -> None:
    path = tmp_path / "checks.yaml"
    path.write_text(SCENARIO.replace("duration: 6.0", "duration: 0.5"))
    out = unimoto.run(path)
    assert out.metrics["provenance"]["scenario_sha256"] == scenario_hash(
        to_yaml(unimoto.load_scenario(path))
    )
