"""Sensors: noisy, possibly slower, measurements of named paper-model states.

GPS gives (x, y), a compass the heading, an IMU gyro the roll rate, an encoder
the steering angle or the wheel speed. Each channel has its own standard
deviation and rate; all noise comes from one generator seeded by the scenario.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from models.base import FloatArray, Model, wrap_angle


@dataclass(frozen=True)
class Sensors:
    """Measured channels of a model's state.

    idx: (k,) state indices measured; std: (k,) noise standard deviations;
    every: (k,) sample every `every[i]` control steps (1 = each step);
    angle: (k,) whether the channel is an angle (wrapped after noise).
    """

    idx: np.ndarray
    std: FloatArray
    every: np.ndarray
    angle: np.ndarray

    @staticmethod
    def build(
        model: Model,
        measure: list[str],
        noise_std: list[float],
        rate_hz: list[float] | None,
        control_rate_hz: float,
    ) -> Sensors:
        idx = np.array([model.index(ch) for ch in measure], dtype=np.intp)
        rates = rate_hz if rate_hz is not None else [control_rate_hz] * len(measure)
        every = np.array([max(1, round(control_rate_hz / r)) for r in rates], dtype=np.intp)
        angle = np.array([i in model.angle_states for i in idx], dtype=bool)
        return Sensors(idx, np.asarray(noise_std, dtype=np.float64), every, angle)

    def noise_std_by_state(self, n: int) -> FloatArray:
        """(n,) noise std per state, nan for unmeasured states."""
        out = np.full(n, np.nan)
        out[self.idx] = self.std
        return out

    def measure(
        self, x_true: FloatArray, step: int, rng: np.random.Generator
    ) -> tuple[FloatArray, np.ndarray]:
        """Measurements due at control step `step`: (z (k',), idx (k',)).

        Noise is drawn for every channel at every step (due or not), so the noise
        sequence of a channel does not depend on the rates of the others.
        """
        noise = rng.standard_normal(len(self.idx)) * self.std
        due = (step % self.every) == 0
        z = x_true[self.idx] + noise
        z = np.where(self.angle, wrap_angle(z), z)
        return z[due], self.idx[due]
