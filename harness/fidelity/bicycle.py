"""Physics fidelity of MuJoCo's rolling contact: the benchmark bicycle, linearized in MuJoCo.

The benchmark bicycle of Meijaard, Papadopoulos, Ruina and Schwab (2007) has published
linearized eigenvalues. `assets/mjcf/benchmark_bicycle.xml` builds it in MuJoCo; this module
linearizes it about steady upright rolling with `mujoco.mjd_transitionFD` and picks out the
bicycle's four modes (weave pair, capsize, caster) from the rest of the spectrum.

How the modes are identified. The tangent-space state of the transition map is
(dq, dv), 2 nv = 18 values (nv = 9: free joint 6, rear wheel, steer, front wheel). Upright
rolling is mirror symmetric (y -> -y), so the discrete A splits exactly into a symmetric block
(x, z, pitch, wheel angles and their rates: zero modes of position and wheel angle, forward
speed, the stiff normal-contact modes) and a lateral block (y, roll, yaw, steer and their
rates). In the lateral block the lateral position y is ignorable, and so is the heading psi
once the world-frame lateral velocity vy is replaced by vy - v psi (the velocity relative to
the heading: a rotation of the whole bicycle moves psi and vy together). Dropping y and psi
leaves a 6-state system whose eigenvalues are the four bicycle modes and two lateral-slip
modes of the tyres. The slip modes are all but dead-beat (discrete eigenvalues about -1e-3,
|s| near 3e4 1/s at the 0.25 ms step). The continuous eigenvalues are s = log(lambda) / dt.
The slow complex pair is the weave, the more negative slow real one the caster, the other the
capsize. Below about 0.68 m/s (0.684 in the benchmark) the weave pair is two real
eigenvalues, which meet and turn complex there: then the four slow eigenvalues are real, the
two largest are the weave's, the smallest the caster, the other the capsize. At v = 0 they are
the two inverted-pendulum pairs +-3.1316 and +-5.5309 of the benchmark at rest.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from scipy.optimize import brentq

from unimoto.harness.shipped import mjcf_path
from unimoto.models.base import FloatArray

# Published results, Meijaard et al. (2007), Table 2 and Sect. 7.
PUBLISHED_WEAVE_SPEED = 4.2924  # [m/s]
PUBLISHED_CAPSIZE_SPEED = 6.0243  # [m/s]
PUBLISHED_CASTER_5 = -14.0784  # [1/s] at v = 5 m/s
PUBLISHED_CAPSIZE_5 = -0.3229  # [1/s] at v = 5 m/s
PUBLISHED_WEAVE_5 = complex(-0.7753, 4.4649)  # [1/s] at v = 5 m/s, and its conjugate
# [1/s] at v = 0: +- these, the eigenvalues of det(M s^2 + g K0) = 0 with the published M, K0
PUBLISHED_AT_REST = (3.13164324790656, 5.53094371765393)

REAR_RADIUS = 0.3  # rR [m]
FRONT_RADIUS = 0.35  # rF [m]
FAST_MODE_RATE = 200.0  # [1/s]: |s| above this is a contact mode, not a bicycle mode


@dataclass(frozen=True)
class BicycleModes:
    """The bicycle's eigenvalues at one speed, in continuous time [1/s].

    speed: forward speed of the rear hub at the linearization point [m/s].
    weave: the two eigenvalues of the weave: a conjugate pair, the one with positive
      imaginary part first; below the speed where they meet (0.68 m/s), two real ones, the
      larger first.
    capsize, caster: the two other, real, bicycle modes.
    contact: the remaining eigenvalues of the lateral block (tyre slip modes), shape (2,).
    """

    speed: float
    weave: tuple[complex, complex]
    capsize: float
    caster: float
    contact: tuple[complex, ...]

    @property
    def oscillatory(self) -> bool:
        """True when the weave is a conjugate pair (above the speed where it forms)."""
        return self.weave[0].imag > 0.0


def load_benchmark_bicycle(path: Path | str | None = None) -> mujoco.MjModel:
    """Compile the benchmark bicycle MJCF."""
    return mujoco.MjModel.from_xml_path(str(path or mjcf_path("benchmark_bicycle.xml")))


def _dof(m: mujoco.MjModel, joint: str) -> int:
    return int(m.jnt_dofadr[m.joint(joint).id])


def _qpos(m: mujoco.MjModel, joint: str) -> int:
    return int(m.jnt_qposadr[m.joint(joint).id])


def upright_rolling(m: mujoco.MjModel, speed: float, *, settle_s: float = 0.2) -> mujoco.MjData:
    """Steady upright rolling in +x at `speed` [m/s], with the tyre contacts settled.

    Starts with the hubs at their radii, forward velocity `speed` and wheel spins speed / r,
    steps `settle_s` seconds so that the contact penetration and the rolling constraint settle,
    then sets the lateral (mirror-antisymmetric) part of the state to exactly zero, so that the
    linearization point is exactly symmetric.
    """
    d = mujoco.MjData(m)
    root_v = _dof(m, "root")
    d.qvel[root_v] = speed
    d.qvel[_dof(m, "rear_wheel")] = speed / REAR_RADIUS
    d.qvel[_dof(m, "front_wheel")] = speed / FRONT_RADIUS
    mujoco.mj_forward(m, d)
    for _ in range(round(settle_s / m.opt.timestep)):
        mujoco.mj_step(m, d)
    # Project onto the symmetric subspace: y, roll, yaw, steer and their rates are zero.
    root_q = _qpos(m, "root")
    d.qpos[root_q + 1] = 0.0
    quat = d.qpos[root_q + 3 : root_q + 7]
    quat[[1, 3]] = 0.0  # keep w and the pitch component y of (w, x, y, z)
    quat /= np.linalg.norm(quat)
    d.qpos[_qpos(m, "steer")] = 0.0
    d.qvel[[root_v + 1, root_v + 3, root_v + 5, _dof(m, "steer")]] = 0.0
    mujoco.mj_forward(m, d)
    return d


def transition_matrix(m: mujoco.MjModel, d: mujoco.MjData, *, eps: float = 1e-6) -> FloatArray:
    """Discrete-time A (2nv x 2nv) of one physics step, tangent space, centred differences."""
    nx = 2 * m.nv + m.na
    a = np.zeros((nx, nx))
    mujoco.mjd_transitionFD(m, d, eps, True, a, None, None, None)
    return a


def lateral_indices(m: mujoco.MjModel) -> tuple[list[int], list[int]]:
    """Tangent-state indices of the lateral (antisymmetric) and symmetric coordinates.

    Lateral order: (y, roll, yaw, steer, vy, roll rate, yaw rate, steer rate), shape (8,).
    """
    nv = m.nv
    r, s = _dof(m, "root"), _dof(m, "steer")
    lat_q = [r + 1, r + 3, r + 5, s]
    lat = lat_q + [nv + i for i in lat_q]
    sym = [i for i in range(2 * nv) if i not in lat]
    return lat, sym


def reduced_lateral(a: FloatArray, m: mujoco.MjModel, forward_speed: float) -> FloatArray:
    """The 6 x 6 lateral dynamics without the ignorable y and heading.

    a: discrete A (2nv x 2nv). Takes the lateral block (8 x 8), changes vy into
    w = vy - v psi (velocity across the heading), then drops y and psi. Returned state order:
    (roll, steer, w, roll rate, yaw rate, steer rate).
    """
    lat, _ = lateral_indices(m)
    a_lat = a[np.ix_(lat, lat)]
    t = np.eye(8)
    t[4, 2] = -forward_speed  # w = vy - v psi
    a_t = t @ a_lat @ np.linalg.inv(t)
    keep = [1, 3, 4, 5, 6, 7]
    return np.asarray(a_t[np.ix_(keep, keep)])


def continuous_eigenvalues(a: FloatArray, dt: float) -> np.ndarray:
    """s = log(lambda) / dt for the eigenvalues lambda of a discrete A, complex, sorted."""
    lam = np.linalg.eigvals(a).astype(np.complex128)
    return np.sort_complex(np.log(lam) / dt)


def classify_modes(s: np.ndarray, speed: float) -> BicycleModes:
    """Pick weave, capsize and caster from the 6 eigenvalues of the reduced lateral system."""
    fast = [z for z in s if abs(z) > FAST_MODE_RATE]
    slow = [z for z in s if abs(z) <= FAST_MODE_RATE]
    pair = [z for z in slow if z.imag > 1e-9]
    real = sorted(z.real for z in slow if abs(z.imag) <= 1e-9)
    if len(slow) == 4 and len(pair) == 1 and len(real) == 2:
        weave = (complex(pair[0]), complex(pair[0]).conjugate())
    elif len(slow) == 4 and len(real) == 4:  # below the speed where the weave pair forms
        weave = (complex(real[3]), complex(real[2]))
    else:
        raise ValueError(f"cannot identify the bicycle modes at v={speed:g} m/s: {s}")
    return BicycleModes(
        speed=speed,
        weave=weave,
        capsize=float(real[1]),
        caster=float(real[0]),
        contact=tuple(complex(z) for z in fast),
    )


def bicycle_modes(m: mujoco.MjModel, speed: float, *, settle_s: float = 0.2) -> BicycleModes:
    """Linearize upright rolling at `speed` [m/s] and return the bicycle's modes."""
    d = upright_rolling(m, speed, settle_s=settle_s)
    v = float(d.qvel[_dof(m, "root")])
    a = transition_matrix(m, d)
    return classify_modes(continuous_eigenvalues(reduced_lateral(a, m, v), m.opt.timestep), v)


def weave_speed(
    m: mujoco.MjModel, *, lo: float = 3.5, hi: float = 5.0, xtol: float = 1e-4
) -> float:
    """Speed [m/s] where the weave pair's real part crosses zero (Brent's method)."""
    return float(brentq(lambda v: bicycle_modes(m, v).weave[0].real, lo, hi, xtol=xtol))


def capsize_speed(
    m: mujoco.MjModel, *, lo: float = 5.5, hi: float = 7.0, xtol: float = 1e-4
) -> float:
    """Speed [m/s] where the capsize eigenvalue crosses zero (Brent's method)."""
    return float(brentq(lambda v: bicycle_modes(m, v).capsize, lo, hi, xtol=xtol))
