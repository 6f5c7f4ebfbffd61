"""Effort and smoothness of held inputs."""

from __future__ import annotations

import numpy as np
import pytest

from unimoto.harness.output.effort import effort


def test_integral_rate_and_limits_of_known_inputs() -> None:
    t = np.arange(0.0, 10.0 + 1e-9, 0.01)
    u = np.column_stack((np.full_like(t, 2.0), 0.1 * t))  # constant; ramp to 1.0
    u[500:600, 1] = 1.2  # a stretch pinned at the upper limit
    out = effort(t, u, u_max=np.array([5.0, 1.2]))
    assert out.steps == len(t) - 1
    assert out.integral_u2[0] == pytest.approx(4.0 * 10.0, rel=1e-12)
    assert out.at_limit.tolist() == [0, 100]
    assert out.at_limit_any == 100
    ramp = effort(t, np.column_stack((0.3 * t,)))
    assert ramp.rms_rate[0] == pytest.approx(0.3, rel=1e-9)
    # int_0^10 (0.3 t)^2 dt by the held (left) rule: 0.09 * sum t_k^2 dt
    assert ramp.integral_u2[0] == pytest.approx(0.09 * np.sum(t[:-1] ** 2) * 0.01, rel=1e-12)
    assert ramp.integral_u2[0] == pytest.approx(0.09 * 1000 / 3, rel=2e-3)


def test_a_plant_mask_counts_too() -> None:
    t = np.arange(5.0)
    u = np.zeros((5, 2))
    mask = np.zeros((5, 2), dtype=bool)
    mask[1, 0] = mask[1, 1] = mask[3, 1] = True
    out = effort(t, u, at_limit=mask)
    assert out.at_limit.tolist() == [1, 2] and out.at_limit_any == 2
