"""Evidence for the unicycle's slip term (issue 23): does a slip-aware model remove the
mismatch on the MuJoCo robot? A scratch experiment, not part of the package.

Run (about 40 s on one core, pure-Python path):

    python docs/slip_evidence.py

It prints
1. the identified slip of the shipped MJCF (harness/plants/unicycle_slip.py);
2. the one-step prediction error of eq. 7.1 and of the slip model (2) over the recorded
   motion of `unicycle_eight_onref_mujoco` (x(k+1) predicted from x(k) and the held
   u(k) by RK4, 10 substeps, against the recorded x(k+1));
3. closed-loop runs of the same scenario with the same H-infinity controller (r 0.1,
   rho 10, q 10, feedforward at t + Ts/2) given eq. 7.1 or the slip model and the
   tangent or the slip-aware reference heading and feedforward, passed to `unimoto.run`
   as a controller object; RMSE of x, y and theta, theta both against the path's tangent
   (the seed's reference, what the metrics report) and against the slip-aware heading.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import unimoto
from unimoto.controllers.hinf import HinfController
from unimoto.harness.plants.unicycle_slip import (
    SlipParams,
    slip_f,
    slip_model,
    slip_of_mjcf,
    slip_reference,
)
from unimoto.harness.references.unicycle import unicycle_reference
from unimoto.harness.shipped import mjcf_path
from unimoto.models.base import FloatArray, Model, Reference, rk4_step, wrap_angle
from unimoto.models.belief import Belief
from unimoto.models.unicycle import unicycle_model

SCENARIO = "unicycle_eight_onref_mujoco"
RATE_HZ = 100.0
H_FD = 1e-4  # [s] central difference of the reference's omega for gamma_ddot


@dataclass
class SlipAwareReference:
    """The tangent reference `ref` with the heading and yaw-rate feedforward of the slip
    model (2): theta_ref = gamma + s omega_ref, omega_ref = (gamma_dot + s gamma_ddot / g) / g
    (slip_reference), gamma and gamma_dot the tangent reference's theta_d and omega_d."""

    ref: Reference
    p: SlipParams

    @property
    def state_names(self) -> tuple[str, ...]:
        return self.ref.state_names

    def _slip(self, t: float) -> tuple[float, float]:
        x, u = self.ref.state(t), self.ref.input(t)
        gdd = (self.ref.input(t + H_FD)[1] - self.ref.input(t - H_FD)[1]) / (2.0 * H_FD)
        th, w = slip_reference(
            np.array([x[2]]), np.array([u[0]]), np.array([u[1]]), np.array([gdd]), self.p
        )
        return float(th[0]), float(w[0])

    def state(self, t: float) -> FloatArray:
        x = self.ref.state(t).copy()
        x[2] = self._slip(t)[0]
        return x

    def input(self, t: float) -> FloatArray:
        u = self.ref.input(t).copy()
        u[1] = self._slip(t)[1]
        return u

    def flat(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        return self.ref.flat(t)


class SlipController:
    """The shipped H-infinity controller on `model`, tracking the slip-aware reference of
    `p` (p None: the reference as given)."""

    def __init__(self, model: Model, p: SlipParams | None) -> None:
        self.inner = HinfController(
            model=model, r=0.1, rho=10.0, q=(10.0, 10.0, 10.0), feedforward_lead=0.5 / RATE_HZ
        )
        self.p = p

    @property
    def info(self) -> object:
        return self.inner.info

    def reset(self, u0: FloatArray) -> None:
        self.inner.reset(u0)

    def __call__(self, t: float, belief: Belief, ref: Reference) -> FloatArray:
        return self.inner(t, belief, ref if self.p is None else SlipAwareReference(ref, self.p))


def rms(a: FloatArray) -> float:
    return float(np.sqrt(np.mean(np.square(a))))


def one_step_errors(
    t: FloatArray, x: FloatArray, u: FloatArray, p: SlipParams
) -> tuple[float, float, float]:
    """RMS over the run of the one-step prediction error of (2) with `p` (all zero: eq.
    7.1): along-heading and cross-heading position [m], heading [rad]."""
    dt = float(t[1] - t[0])
    n_sub = 10
    e = np.empty((len(t) - 1, 3))
    for k in range(len(t) - 1):
        xp = x[k].copy()
        for _ in range(n_sub):
            xp = rk4_step(lambda xx, uu: slip_f(xx, uu, p), xp, u[k], dt / n_sub)
        e[k] = x[k + 1] - xp
    c, s = np.cos(x[:-1, 2]), np.sin(x[:-1, 2])
    along = c * e[:, 0] + s * e[:, 1]
    cross = -s * e[:, 0] + c * e[:, 1]
    return rms(along), rms(cross), rms(wrap_angle(e[:, 2]))


def slip_heading(t: FloatArray, p: SlipParams) -> FloatArray:
    """theta_ref of (2) on the scenario's eight at times t (N,)."""
    ref = unicycle_reference("eight", speed=1.0)
    sar = SlipAwareReference(ref, p)
    return np.array([sar.state(float(ti))[2] for ti in t])


def main() -> None:
    ident = slip_of_mjcf(mjcf_path("unicycle.xml").read_text())
    print(f"k = {ident.k:.6e} s^2/m at v = {ident.speed} m/s, R^2 = {ident.k_fit.r_squared:.12f}")
    print(f"tau = {ident.tau:.6e} s over all speeds, R^2 = {ident.tau_fit.r_squared:.9f}")
    print(f"k law over all speeds: R^2 = {ident.k_fit_all_speeds.r_squared:.3f}")
    print(f"yaw loss c = {ident.yaw_loss:.6e} s/m, R^2 = {ident.yaw_loss_fit.r_squared:.9f}")
    k, c = ident.k, ident.yaw_loss

    base = unimoto.run(SCENARIO)
    a = base.arrays
    beta = wrap_angle(np.arctan2(a.vel[:, 1], a.vel[:, 0]) - a.x[:, 2])
    vw = a.u[:, 0] * a.u[:, 1]
    k_run = -float(vw[1:] @ beta[1:]) / float(vw[1:] @ vw[1:])
    print(f"\nshipped run: rmse {base.metrics['rmse']}")
    print(
        f"run slope of beta on v omega (applied u): {k_run:.6e} s^2/m, k / k_run = {k / k_run:.4f}"
    )

    print("\none-step prediction error, rms over the run (along [m], cross [m], heading [rad]):")
    models = {
        "eq. 7.1": SlipParams(),
        "slip (k)": SlipParams(k=k),
        "yaw loss only": SlipParams(yaw_loss=c),
        "slip (k) + yaw loss": SlipParams(k=k, yaw_loss=c),
    }
    for name, p in models.items():
        print(f"  {name:22s}", "  ".join(f"{e:.3e}" for e in one_step_errors(a.t, a.x, a.u, p)))

    print("\nclosed loop, whole-run RMSE: x, y, theta vs tangent, theta vs slip-aware heading")
    print("  (late = t > 20 s in brackets)")
    late = a.t > 20.0
    runs: dict[str, tuple[Model, SlipParams | None] | None] = {
        "builtin (eq. 7.1)": None,
        "object, eq. 7.1": (unicycle_model(), None),
        "eq. 7.1 model, slip ref": (unicycle_model(), SlipParams(k=k)),
        "slip model, tangent ref": (slip_model(SlipParams(k=k)), None),
        "slip model + slip ref": (slip_model(SlipParams(k=k)), SlipParams(k=k)),
        "slip+yaw model + ref": (
            slip_model(SlipParams(k=k, yaw_loss=c)),
            SlipParams(k=k, yaw_loss=c),
        ),
    }
    th_slip_k = slip_heading(a.t, SlipParams(k=k))
    for name, spec in runs.items():
        if spec is None:
            arr = a
        else:
            model, ref_p = spec
            arr = unimoto.run(SCENARIO, controller=SlipController(model, ref_p)).arrays
        e = arr.x - arr.x_ref
        e_th = wrap_angle(e[:, 2])
        e_ts = wrap_angle(arr.x[:, 2] - th_slip_k)
        cols = [e[:, 0], e[:, 1], e_th, e_ts]
        print(
            f"  {name:26s}",
            "  ".join(f"{rms(col):.3e} [{rms(col[late]):.2e}]" for col in cols),
        )

    # The yaw-rate mismatch with no feedback at all: the plant driven by u_ref alone.
    ol = unimoto.run(SCENARIO, overrides=["controller.kind=none"]).arrays
    w_err = np.diff(ol.x[:, 2]) / np.diff(ol.t) - ol.u[:-1, 1]
    vw_ol = ol.u[:-1, 0] * ol.u[:-1, 1]
    after = w_err + c * vw_ol
    print(
        f"\nopen loop (u = u_ref): achieved - commanded yaw rate rms {rms(w_err):.4e} rad/s,"
        f" {rms(after):.4e} after the steady yaw loss c v omega"
    )

    ref = unicycle_reference("eight", speed=1.0)
    tt = np.linspace(0.0, 20.0, 20001)
    w = ref.inputs(tt)[:, 1]
    gdd = np.gradient(w, tt)
    gddd = np.gradient(gdd, tt)
    s = k * 1.0
    print(
        f"\neight: max |omega_ref| {np.max(np.abs(w)):.3f} rad/s, max |gamma_ddot| "
        f"{np.max(np.abs(gdd)):.3f} rad/s^2, max |gamma_dddot| {np.max(np.abs(gddd)):.2f} rad/s^3;"
        f" first-order term s gamma_ddot up to {s * np.max(np.abs(gdd)):.2e} rad/s, the"
        f" dropped s^2 gamma_dddot up to {s * s * np.max(np.abs(gddd)):.2e} rad/s;"
        f" rms of s omega_ref (the heading shift) {s * rms(w):.3e} rad"
    )


if __name__ == "__main__":
    main()
