"""The arrays of one run, as the loop fills them, and the static scene description.

Everything downstream (metrics, recording, plots) reads these float64 arrays,
never the .rrd file. N is the number of control steps + 1 (the initial sample).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from unimoto.models.base import FloatArray, wrap_angle


@dataclass(frozen=True)
class GeomVisual:
    """One visual geom of the plant, fixed in its body frame.

    body: index into `RunArrays.body_names` (-1: the world).
    kind: "plane" | "sphere" | "capsule" | "ellipsoid" | "cylinder" | "box" | "mesh".
    size: MuJoCo's geom size (3,) (half-sizes / radius, half-length).
    pos: (3,) position in the body frame [m]; quat: (4,) orientation, wxyz (MuJoCo order).
    rgba: (4,) colour in [0, 1].
    vertices / faces: mesh data (V x 3 float, F x 3 int) for kind "mesh", else None.
    """

    name: str
    body: int
    kind: str
    size: FloatArray
    pos: FloatArray
    quat: FloatArray
    rgba: FloatArray
    vertices: FloatArray | None = None
    faces: np.ndarray | None = None


@dataclass
class RunArrays:
    """Time series of a run (float64), filled step by step, trimmed at the end.

    t: (N,) simulated time [s] at the control steps.
    x: (N x n) true paper state; x_ref: (N x n) reference state.
    u: (N x m) applied input (held from t[k] to t[k+1]); u_ref: (N x m) feedforward input.
    x_hat: (N x n) estimate, or None when no estimator runs.
    vel, vel_hat: (N x 2) true and estimated planar velocity [m/s] (vel_hat None without estimator).
    rho_used, solve_us: (N,) Riccati figures per step (nan where none).
    feasible, singular: (N,) bool flags per step.
    body_pos: (N x nbody x 3) world positions, body_quat: (N x nbody x 4) wxyz, or None
      (the model plant has no bodies).
    diagnostics: a plugin's per-step diagnostics, (N,) each, keyed "<role>.<name>"
      (role controller or estimator; nan at steps it did not report the name).

    For the consistency and attenuation checks (docs/metrics.md), None where they do
    not apply:
    P_hat: (N x n x n) the estimator's covariance after the update at each step.
    x_prior, P_prior: (N x n), (N x n x n) the prediction the update at each step began
      from (the reset belief at step 0).
    z_meas: (N x n) the measurements fused at each step, nan for states not measured then.
    meas_std: (n,) the sensors' noise std per state (nan: not measured); R = diag(std^2).
    P_ctrl, A_lin, B_lin: (N x n x n), (N x n x n), (N x n x m) the Riccati solution and
      the linearization the controller's feedback used at each step (nan before a solve).
    ctrl_Q: (n x n) the controller's Q; ctrl_L: (n x k) its L (None: I).
    at_limit: (N x m) bool, each input's actuators at a limit at the end of the step's
      period (plants with limits: the MuJoCo ones).
    d_wrench: (N x 6) the injected disturbance d(t): the mean force [N] and torque [N m]
      (world frame) that the scenario's pushes and gusts applied over step k's period,
      summed over them (the last row 0); None without a push or gust.
    u_applied: (N x m) what the actuators applied at each step under the scenario's
      actuator faults (latency, stuck, weakened: harness/perturbations.py), before the
      input noise; nan at the last sample; None without an actuator fault.
    """

    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    t: FloatArray
    x: FloatArray
    x_ref: FloatArray
    u: FloatArray
    u_ref: FloatArray
    vel: FloatArray
    rho_used: FloatArray
    solve_us: FloatArray
    feasible: np.ndarray
    singular: np.ndarray
    x_hat: FloatArray | None = None
    vel_hat: FloatArray | None = None
    body_pos: FloatArray | None = None
    body_quat: FloatArray | None = None
    body_names: tuple[str, ...] = ()
    geoms: list[GeomVisual] = field(default_factory=list)
    angle_states: tuple[int, ...] = ()
    diagnostics: dict[str, FloatArray] = field(default_factory=dict)
    P_hat: FloatArray | None = None
    x_prior: FloatArray | None = None
    P_prior: FloatArray | None = None
    z_meas: FloatArray | None = None
    meas_std: FloatArray | None = None
    P_ctrl: FloatArray | None = None
    A_lin: FloatArray | None = None
    B_lin: FloatArray | None = None
    ctrl_Q: FloatArray | None = None
    ctrl_L: FloatArray | None = None
    at_limit: np.ndarray | None = None
    d_wrench: FloatArray | None = None
    u_applied: FloatArray | None = None

    @staticmethod
    def allocate(
        n_steps: int,
        state_names: tuple[str, ...],
        input_names: tuple[str, ...],
        *,
        with_estimate: bool,
        angle_states: tuple[int, ...],
        n_bodies: int = 0,
    ) -> RunArrays:
        """Pre-allocate arrays for n_steps + 1 samples, filled with nan.

        angle_states: the indices of the states that are angles (Model.angle_states)."""
        N = n_steps + 1
        n, m = len(state_names), len(input_names)

        def nan(*shape: int) -> FloatArray:
            return np.full(shape, np.nan)

        return RunArrays(
            state_names=state_names,
            input_names=input_names,
            t=nan(N),
            x=nan(N, n),
            x_ref=nan(N, n),
            u=nan(N, m),
            u_ref=nan(N, m),
            vel=nan(N, 2),
            rho_used=nan(N),
            solve_us=nan(N),
            feasible=np.ones(N, dtype=bool),
            singular=np.zeros(N, dtype=bool),
            x_hat=nan(N, n) if with_estimate else None,
            vel_hat=nan(N, 2) if with_estimate else None,
            body_pos=nan(N, n_bodies, 3) if n_bodies else None,
            body_quat=nan(N, n_bodies, 4) if n_bodies else None,
            angle_states=angle_states,
        )

    def trimmed(self, count: int) -> RunArrays:
        """The first `count` samples (a run that stopped early keeps what it has)."""

        def cut(a: np.ndarray | None) -> np.ndarray | None:
            return None if a is None else a[:count]

        return RunArrays(
            state_names=self.state_names,
            input_names=self.input_names,
            t=self.t[:count],
            x=self.x[:count],
            x_ref=self.x_ref[:count],
            u=self.u[:count],
            u_ref=self.u_ref[:count],
            vel=self.vel[:count],
            rho_used=self.rho_used[:count],
            solve_us=self.solve_us[:count],
            feasible=self.feasible[:count],
            singular=self.singular[:count],
            x_hat=cut(self.x_hat),
            vel_hat=cut(self.vel_hat),
            body_pos=cut(self.body_pos),
            body_quat=cut(self.body_quat),
            body_names=self.body_names,
            geoms=self.geoms,
            angle_states=self.angle_states,
            diagnostics={k: v[:count] for k, v in self.diagnostics.items()},
            **{k: cut(getattr(self, k)) for k in _CHECK_SERIES},
            **{k: getattr(self, k) for k in _CHECK_STATIC},
        )

    def allocate_checks(self, *, estimate: bool, riccati: bool, limits: bool = False) -> None:
        """Allocate (nan) the per-step arrays of the consistency check (estimate), of
        the attenuation check (riccati) and (False) the actuator-limit flags (limits) for
        the N samples of this run."""
        N, n, m = len(self.t), len(self.state_names), len(self.input_names)
        if limits:
            self.at_limit = np.zeros((N, m), dtype=bool)
        if estimate:
            self.P_hat = np.full((N, n, n), np.nan)
            self.x_prior = np.full((N, n), np.nan)
            self.P_prior = np.full((N, n, n), np.nan)
            self.z_meas = np.full((N, n), np.nan)
        if riccati:
            self.P_ctrl = np.full((N, n, n), np.nan)
            self.A_lin = np.full((N, n, n), np.nan)
            self.B_lin = np.full((N, n, m), np.nan)


_ARRAY_FIELDS = (
    "t",
    "x",
    "x_ref",
    "u",
    "u_ref",
    "vel",
    "rho_used",
    "solve_us",
    "feasible",
    "singular",
    "x_hat",
    "vel_hat",
    "body_pos",
    "body_quat",
)
# Per-step arrays (trimmed with the run) and static ones of the consistency and
# attenuation checks.
_CHECK_SERIES = (
    "P_hat", "x_prior", "P_prior", "z_meas", "P_ctrl", "A_lin", "B_lin", "at_limit", "d_wrench",
    "u_applied",
)  # fmt: skip
_CHECK_STATIC = ("meas_std", "ctrl_Q", "ctrl_L")
# The .npz key prefix of a diagnostic series ("diag__controller.e_x").
_DIAG = "diag__"


def save_arrays(path: str | Path, arrays: RunArrays) -> None:
    """Write the run's arrays to an uncompressed .npz (float64 kept exactly); geoms are not
    stored."""
    data: dict[str, np.ndarray] = {
        k: getattr(arrays, k)
        for k in _ARRAY_FIELDS + _CHECK_SERIES + _CHECK_STATIC
        if getattr(arrays, k) is not None
    }
    data["state_names"] = np.array(arrays.state_names)
    data["input_names"] = np.array(arrays.input_names)
    data["body_names"] = np.array(arrays.body_names)
    data["angle_states"] = np.array(arrays.angle_states, dtype=np.intp)
    data.update({_DIAG + k: v for k, v in arrays.diagnostics.items()})
    # Uncompressed: for the 30 s motorcycle lane change savez takes 5 ms and writes 6.8 MB,
    # savez_compressed 0.55 s (a fifth of the run) for 3.8 MB.
    with open(path, "wb") as fh:
        np.savez(fh, **data)  # type: ignore[arg-type]


def load_arrays(path: str | Path) -> RunArrays:
    """Read arrays written by `save_arrays`.

    ValueError when they do not fit together (`check_shapes`); KeyError when a required
    array is missing; the zip reader's errors (BadZipFile, EOFError, OSError) for a file
    that is not a whole .npz.
    """
    with np.load(path) as z:
        missing = [k for k in _REQUIRED if k not in z.files]
        if missing:
            raise KeyError(f"no {', '.join(missing)}")
        get = {
            k: (z[k] if k in z.files else None)
            for k in _ARRAY_FIELDS + _CHECK_SERIES + _CHECK_STATIC
        }
        arrays = RunArrays(
            state_names=tuple(str(s) for s in z["state_names"]),
            input_names=tuple(str(s) for s in z["input_names"]),
            body_names=tuple(str(s) for s in z["body_names"]),
            angle_states=tuple(int(i) for i in z["angle_states"]) if "angle_states" in z else (),
            diagnostics={k[len(_DIAG) :]: z[k] for k in z.files if k.startswith(_DIAG)},
            **get,  # type: ignore[arg-type]
        )
    check_shapes(arrays)
    return arrays


# What every run's .npz holds.
_REQUIRED = (*_ARRAY_FIELDS[:10], "state_names", "input_names", "body_names")
# Per-step arrays whose second axis has one entry per state (n) or per input (m).
_PER_STATE = ("x", "x_ref", "x_hat", "x_prior", "z_meas")
_PER_INPUT = ("u", "u_ref", "at_limit")


def check_shapes(arrays: RunArrays) -> None:
    """ValueError (naming the array) unless every per-step array has one row per sample
    of `t` (N), the state arrays n columns and the input arrays m: the arrays of one run."""
    t = np.asarray(arrays.t)
    if t.ndim != 1:
        raise ValueError(f"t has shape {t.shape}, expected (N,)")
    N, n, m = len(t), len(arrays.state_names), len(arrays.input_names)
    per_step = {k: getattr(arrays, k) for k in (*_ARRAY_FIELDS[1:], *_CHECK_SERIES)}
    per_step.update({f"diag__{k}": v for k, v in arrays.diagnostics.items()})
    for name, a in per_step.items():
        if a is None:
            continue
        shape = np.shape(a)
        if len(shape) == 0 or shape[0] != N:
            rows = shape[0] if shape else 0
            raise ValueError(f"{name} has {rows} rows, t has {N}: arrays of unequal length")
        width = n if name in _PER_STATE else m if name in _PER_INPUT else None
        if width is not None and (len(shape) != 2 or shape[1] != width):
            raise ValueError(f"{name} has shape {shape}, expected ({N}, {width})")


def angle_indices(arrays: RunArrays, angle_states: Sequence[int] | None = None) -> list[int]:
    """Indices of the angle states: `angle_states` if given, else the model's, as the loop
    stored them in `arrays.angle_states` (Model.angle_states)."""
    return list(arrays.angle_states if angle_states is None else angle_states)


def on_reference_branch(
    arrays: RunArrays, x: FloatArray, *, angle_states: Sequence[int] | None = None
) -> FloatArray:
    """x (N x n) for display: each angle state moved by whole turns onto the reference's
    branch, x_ref + wrap(x - x_ref), so that a heading that a plant or a filter wraps to
    [-pi, pi) does not jump by 2 pi against a reference that keeps turning."""
    out = np.array(x, dtype=np.float64)
    idx = angle_indices(arrays, angle_states)
    if idx:
        ref = arrays.x_ref[:, idx]
        out[:, idx] = ref + wrap_angle(out[:, idx] - ref)
    return out


def tracking_errors(arrays: RunArrays, *, angle_states: Sequence[int] | None = None) -> FloatArray:
    """x - x_ref (N x n) with the angle states (`angle_indices`) wrapped to [-pi, pi)."""
    e = np.asarray(arrays.x - arrays.x_ref, dtype=np.float64)
    idx = angle_indices(arrays, angle_states)
    if idx:
        e[:, idx] = wrap_angle(e[:, idx])
    return e
