"""Schema extremes end with a refusal (one line naming the field) or a status, never a
traceback. Each value that gave a traceback in issue 21 is now refused at validation by a
documented bound (harness/scenario.py); the values at the bounds run to a status."""

from __future__ import annotations

from pathlib import Path

import pytest

import unimoto
from unimoto.harness.cli import main
from unimoto.models.errors import ScenarioError

SHORT = ["duration=0.5", "plant.kind=model"]
EKF = ["estimator.kind=ekf", "estimator.measure=[x, y]", "estimator.noise_std=[0.02, 0.02]"]
UKF = ["estimator.kind=ukf", "estimator.measure=[x, y]", "estimator.noise_std=[0.02, 0.02]"]


@pytest.mark.parametrize(
    ("sets", "needle"),
    [
        # The five: ZeroDivisionError, OverflowError, and three more tracebacks.
        (
            ["controller.rho=1e-300"],
            "controller.rho: Input should be greater than or equal to 0.001",
        ),
        (["reference.size=1e300"], "reference.size: Input should be less than or equal to 10000"),
        ([*EKF, "estimator.initial_std=1e30"], "estimator.initial_std: Input should be less than"),
        (
            [*EKF, "estimator.rate_hz=[1e-300, 1e-300]"],
            "estimator.rate_hz.0: 1e-300 Hz samples less than once in the run's 0.5 s",
        ),
        (
            [*UKF, "estimator.noise_std=[1e300, 1e300]"],
            "estimator.noise_std entries must be positive",
        ),
        ([*UKF, "estimator.process_var=1e300"], "estimator.process_var must be positive, in"),
        # More of the same kind.
        (
            ["controller.r=1e-300"],
            "controller.r: Input should be greater than or equal to 0.000001",
        ),
        (["controller.q=[1e300, 1, 1]"], "controller.q entries must lie in [1e-06, 1e+06]"),
        (["initial_error.theta=1e300"], "initial_error.theta must lie within 1000"),
        (
            ["reference.size=1e-300"],
            "reference.size: Input should be greater than or equal to 0.01",
        ),
        (
            ["reference.path=waypoints", "reference.waypoints=[[0, 0], [1e300, 1]]"],
            "reference.waypoints.1: each coordinate must lie within 100000 m",
        ),
        (["disturbance.input_noise_std=[-1, 0]"], "disturbance.input_noise_std: entries must lie"),
        ([*EKF, "estimator.rate_hz=[30, 30]"], "30 Hz is not controller.rate_hz 100 divided by"),
        ([*EKF, "estimator.rate_hz=[200, 100]"], "200 Hz is faster than controller.rate_hz 100"),
        (
            ["controller.kind=flatness", "controller.poles=[-1e300, -2]"],
            "controller.poles must be negative, in [-1000, -0.001] 1/s",
        ),
    ],
)
def test_a_meaningless_value_is_refused_naming_the_field(sets: list[str], needle: str) -> None:
    with pytest.raises(ScenarioError) as err:
        unimoto.run("unicycle_circle", overrides=[*SHORT, *sets])
    msg = str(err.value)
    assert needle in msg and len(msg.splitlines()) == 1, msg


def test_a_refused_extreme_exits_2_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["run", "unicycle_circle", "--out", str(tmp_path / "out")]
    for sets in (["controller.rho=1e-300"], [*EKF, "estimator.rate_hz=[1e-300, 1e-300]"]):
        rc = main([*argv, *(a for s in [*SHORT, *sets] for a in ("--set", s))])
        err = capsys.readouterr().err
        assert rc == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("scenario", "sets"),
    [
        ("unicycle_circle", ["controller.rho=1e-3"]),
        ("unicycle_circle", ["controller.rho=1e6", "controller.r=1e6"]),
        ("unicycle_circle", ["controller.r=1e-6", "controller.q=[1e6, 1e6, 1e6]"]),
        ("unicycle_circle", ["reference.size=1e4"]),
        ("unicycle_circle", ["reference.size=0.01"]),
        ("unicycle_circle", ["initial_error.theta=1e3"]),
        ("unicycle_circle", ["disturbance.input_noise_std=[1e3, 1e3]"]),
        ("unicycle_circle", [*EKF, "estimator.initial_std=1e3"]),
        ("unicycle_circle", [*EKF, "estimator.rate_hz=[2, 2]"]),
        ("unicycle_circle", [*UKF, "estimator.noise_std=[1e3, 1e3]"]),
        ("unicycle_circle", [*UKF, "estimator.noise_std=[1e-9, 1e-9]"]),
        ("unicycle_circle", [*UKF, "estimator.process_var=1e6"]),
        ("unicycle_circle", [*UKF, "estimator.initial_std=1e-6"]),
        ("motorcycle_circle_model", ["reference.size=0.01"]),
        ("motorcycle_circle_model", ["estimator.initial_std=1e3"]),
        ("motorcycle_circle_model", ["estimator.kind=ukf", "estimator.process_var=1e6"]),
    ],
)
def test_a_value_at_a_bound_ends_with_a_status(scenario: str, sets: list[str]) -> None:
    out = unimoto.run(scenario, overrides=[*SHORT, *sets])
    assert out.status in ("ok", "fell", "diverged", "infeasible"), out.metrics["message"]
    assert len(out.metrics["message"].splitlines()) <= 1
