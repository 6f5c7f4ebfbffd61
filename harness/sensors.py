"""Sensors: noisy, possibly slower, measurements of named paper-model quantities.

A channel names a state of the model (GPS gives x and y, a compass the heading
theta or psi, an IMU gyro the roll rate phi_dot, an encoder the steering angle
delta or the speed v) or, on the unicycle, an input: wheel odometry measures the
speed v the wheels turn at and a yaw gyro the yaw rate omega the chassis turns at.
State channels feed the estimator's update; input channels replace the commanded
input in its prediction (dead reckoning on what the vehicle did, not on what it
was told). Each channel has its own standard deviation and rate; all noise comes
from one generator seeded by the scenario.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from unimoto.models.base import FloatArray, Model, wrap_angle


@dataclass(frozen=True)
class Channels:
    """Measured entries of one vector (the state or the input).

    idx: (k,) indices measured; std: (k,) noise standard deviations;
    every: (k,) sample every `every[i]` control steps (1 = each step);
    angle: (k,) whether the entry is an angle (wrapped after noise).
    """

    idx: np.ndarray
    std: FloatArray
    every: np.ndarray
    angle: np.ndarray

    def sample(
        self, values: FloatArray, step: int, rng: np.random.Generator
    ) -> tuple[FloatArray, np.ndarray]:
        """Measurements due at control step `step`: (z (k',), idx (k',)).

        Noise is drawn for every channel at every step (due or not), so the noise
        sequence of a channel does not depend on the rates of the others.
        """
        noise = rng.standard_normal(len(self.idx)) * self.std
        due = (step % self.every) == 0
        z = values[self.idx] + noise
        z = np.where(self.angle, wrap_angle(z), z)
        return z[due], self.idx[due]


@dataclass(frozen=True)
class Sensors:
    """The state channels and the input channels of a scenario's estimator."""

    state: Channels
    inputs: Channels

    @property
    def idx(self) -> np.ndarray:
        """Indices of the measured states."""
        return self.state.idx

    @staticmethod
    def build(
        model: Model,
        measure: list[str],
        noise_std: list[float],
        rate_hz: list[float] | None,
        control_rate_hz: float,
    ) -> Sensors:
        rates = rate_hz if rate_hz is not None else [control_rate_hz] * len(measure)
        every = [max(1, round(control_rate_hz / r)) for r in rates]

        def channels(names: tuple[str, ...], angles: tuple[int, ...]) -> Channels:
            pick = [i for i, ch in enumerate(measure) if ch in names]
            idx = np.array([names.index(measure[i]) for i in pick], dtype=np.intp)
            return Channels(
                idx,
                np.array([noise_std[i] for i in pick], dtype=np.float64),
                np.array([every[i] for i in pick], dtype=np.intp),
                np.array([j in angles for j in idx], dtype=bool),
            )

        return Sensors(
            channels(model.state_names, model.angle_states), channels(model.input_names, ())
        )

    def noise_std_by_state(self, n: int) -> FloatArray:
        """(n,) noise std per state, nan for unmeasured states."""
        out = np.full(n, np.nan)
        out[self.state.idx] = self.state.std
        return out

    def measure(
        self, x_true: FloatArray, step: int, rng: np.random.Generator
    ) -> tuple[FloatArray, np.ndarray]:
        """State measurements due at control step `step`: (z, idx)."""
        return self.state.sample(x_true, step, rng)

    def input_for_prediction(
        self, u_command: FloatArray, u_executed: FloatArray, step: int, rng: np.random.Generator
    ) -> FloatArray:
        """The input the estimator predicts with: the command, with the measured entries
        (odometry, gyro) of what the vehicle executed in their place when they are due."""
        if len(self.inputs.idx) == 0:
            return u_command
        z, idx = self.inputs.sample(u_executed, step, rng)
        u = np.array(u_command, dtype=np.float64)
        u[idx] = z
        return u
