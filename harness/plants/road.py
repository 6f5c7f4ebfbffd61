"""The road under a MuJoCo plant: bumps and ice patches, placed along the reference path.

A road feature stands at arc length `at` [m] along the path the reference traces over the
run (its (x, y) sampled every control period, the distance summed), turned to the path's
heading there.

- bump (height h, length L along the path, width w across it): a static geom of the world
  body added to the MJCF before it is compiled, so the ground plane stays as it is
  everywhere else (DESIGN.md 7: a height field in place of the plane would change the
  tyres' contacts on flat ground too): a cylinder lying across the path, of radius
  R = (L^2 / 4 + h^2) / (2 h), its axis R - h below the ground, so that it stands h above
  the ground over a chord of length L. A wheel rolling slowly over its crest rises by h
  (tests/test_road.py). Its contact parameters are the ground's.
- roughness (amplitude a, wavelength l, over `length`): such bumps side by side, each of
  chord l, their heights drawn (harness/perturbations.py) from the stretch's own stream.
  A pothole is not offered: it cannot be a geom on the plane.
- ice (mu, length L from `at` on, width w): a region of the ground where the tyres'
  sliding friction is mu. It is not a geom to collide with: a box laid on the plane must
  stand above it (1 mm was tried) for a tyre to touch it alone, which puts a step at its
  edges and sends the tyre's contact through MuJoCo's general convex collision in place of
  the plane's analytic one. So the tyres carry priority 1 (assets/mjcf), which makes their
  friction the contact's (the ground's values otherwise, so nothing changes off the ice),
  and `apply_ice`, called before every physics step, sets each tyre's sliding friction to
  the patch's mu while its wheel centre stands over the patch (to the ground's mu
  elsewhere). The patch is drawn as a thin box that collides with nothing (ICE_DRAWN).

Road geoms are named road_<i> (i: the perturbation's index; road_<i>_<j> a rough
stretch's bumps) and count as ground for the
plants' forbidden-contact test. `switched_off` disables their collisions while a plant
settles or is identified at the origin, so that those do not depend on the road.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import NamedTuple

import mujoco
import numpy as np

from unimoto.models.base import FloatArray, Reference
from unimoto.models.kernel import kernel

PREFIX = "road_"
ICE_DRAWN = 0.001  # [m] the drawn patch's thickness (it collides with nothing)


@dataclass(frozen=True)
class RoadGeom:
    """One road feature as the MJCF gets it: kind cylinder (bump) or box (ice); centre
    pos (3,) [m] and heading [rad] (the path's at `at`); size: MuJoCo's (cylinder: radius,
    half-length across the path; box: half-sizes along, across, up); mu: the patch's
    sliding friction (None: the ground's)."""

    name: str
    kind: str
    pos: tuple[float, float, float]
    heading: float
    size: tuple[float, float, float]
    mu: float | None = None


def path_length(ref: Reference, duration: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(s (N,), xy (N x 2)): arc length [m] and position of the reference path at t = k dt,
    k = 0 .. duration / dt."""
    t = np.arange(int(round(duration / dt)) + 1) * dt
    xy = np.array([np.asarray(ref.state(float(ti)))[:2] for ti in t])
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    return s, xy


def point_at(s: np.ndarray, xy: np.ndarray, at: float) -> tuple[float, float, float]:
    """(x, y, heading) of the path at arc length `at` (0 <= at <= s[-1]): linear between
    the samples, the heading that of the segment it falls on."""
    i = int(np.clip(np.searchsorted(s, at, side="right") - 1, 0, len(s) - 2))
    while i > 0 and s[i + 1] == s[i]:  # a standing reference: take the last move
        i -= 1
    ds = s[i + 1] - s[i]
    f = 0.0 if ds == 0.0 else (at - s[i]) / ds
    p = xy[i] + f * (xy[i + 1] - xy[i])
    d = xy[i + 1] - xy[i]
    return float(p[0]), float(p[1]), float(math.atan2(d[1], d[0]))


def bump_geom(name: str, x: float, y: float, heading: float, *, height: float, length: float,
              width: float) -> RoadGeom:  # fmt: skip
    """The cylinder of a bump of `height` over a chord `length` [m] with its crest at
    (x, y), lying across a path of `heading`."""
    radius = (0.25 * length * length + height * height) / (2.0 * height)
    return RoadGeom(name, "cylinder", (x, y, height - radius), heading, (radius, 0.5 * width, 0.0))


def ice_geom(name: str, x: float, y: float, heading: float, *, length: float, width: float,
             mu: float) -> RoadGeom:  # fmt: skip
    """The drawn box of an ice patch that starts at (x, y) and runs `length` [m] along
    `heading`."""
    cx = x + 0.5 * length * math.cos(heading)
    cy = y + 0.5 * length * math.sin(heading)
    half = 0.5 * ICE_DRAWN
    return RoadGeom(name, "box", (cx, cy, half), heading, (0.5 * length, 0.5 * width, half), mu)


def _quat(kind: str, heading: float) -> list[float]:
    """wxyz: the box turned to the heading; the cylinder's axis (its z) first turned to -y
    (90 degrees about x), then with the box: across the path."""
    q = np.array([math.cos(0.5 * heading), 0.0, 0.0, math.sin(0.5 * heading)])
    if kind == "cylinder":
        r = np.zeros(4)
        mujoco.mju_mulQuat(r, q, np.array([math.sqrt(0.5), math.sqrt(0.5), 0.0, 0.0]))
        q = r
    return [float(c) for c in q]


def add_road(spec: mujoco.MjSpec, road: Sequence[RoadGeom], ground: str = "ground") -> None:
    """Add the road's geoms to the spec's world body: a bump with the ground geom's contact
    classes, condim, friction, solref and solimp; an ice patch's drawn box colliding with
    nothing."""
    g = spec.geom(ground)
    kinds = {"cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER, "box": mujoco.mjtGeom.mjGEOM_BOX}
    for r in road:
        ice = r.mu is not None
        spec.worldbody.add_geom(
            name=r.name,
            type=kinds[r.kind],
            pos=list(r.pos),
            quat=_quat(r.kind, r.heading),
            size=list(r.size),
            contype=0 if ice else g.contype,
            conaffinity=0 if ice else g.conaffinity,
            condim=g.condim,
            friction=list(g.friction),
            solref=list(g.solref),
            solimp=list(g.solimp),
            priority=g.priority,
            rgba=[0.75, 0.88, 1.0, 1.0] if ice else [0.45, 0.42, 0.38, 1.0],
        )


def road_ids(m: mujoco.MjModel) -> np.ndarray:
    """The geom ids of the road's geoms in a compiled model."""
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or "" for g in range(m.ngeom)]
    return np.array([g for g, n in enumerate(names) if n.startswith(PREFIX)], dtype=np.int64)


@contextmanager
def switched_off(m: mujoco.MjModel) -> Iterator[None]:
    """The road's geoms collide with nothing inside the block (restored after it)."""
    ids = road_ids(m)
    kept = (m.geom_contype[ids].copy(), m.geom_conaffinity[ids].copy())
    m.geom_contype[ids] = 0
    m.geom_conaffinity[ids] = 0
    try:
        yield
    finally:
        m.geom_contype[ids], m.geom_conaffinity[ids] = kept


class Ice(NamedTuple):
    """The ice patches as `apply_ice` reads them: friction (ngeom x 3), a view of
    MjModel.geom_friction; tyre (t,) geom ids, wheel (t,) their bodies; xpos (nbody x 3),
    a view of MjData.xpos; patch (k x 7): start x, y [m], cos and sin of the heading,
    length [m], half width [m], mu; mu: the tyres' own sliding friction (off the ice)."""

    friction: FloatArray
    tyre: np.ndarray
    wheel: np.ndarray
    xpos: FloatArray
    patch: FloatArray
    mu: float


def ice_record(
    m: mujoco.MjModel, d: mujoco.MjData, road: Sequence[RoadGeom], tyres: Sequence[str]
) -> Ice:
    """The Ice of the road's patches on the plant (m, d) whose tyre geoms are `tyres`."""
    ids = [int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, t)) for t in tyres]
    rows = [
        (r.pos[0] - r.size[0] * math.cos(r.heading), r.pos[1] - r.size[0] * math.sin(r.heading),
         math.cos(r.heading), math.sin(r.heading), 2.0 * r.size[0], r.size[1], r.mu)
        for r in road
        if r.mu is not None
    ]  # fmt: skip
    mus = {float(m.geom_friction[g, 0]) for g in ids}
    assert len(mus) == 1, "the tyres differ in friction"
    return Ice(
        friction=m.geom_friction,
        tyre=np.array(ids, dtype=np.int64),
        wheel=np.array([int(m.geom_bodyid[g]) for g in ids], dtype=np.int64),
        xpos=d.xpos,
        patch=np.array(rows, dtype=np.float64).reshape(len(rows), 7),
        mu=mus.pop(),
    )


@kernel
def apply_ice(ice: Ice) -> None:
    """Set each tyre's sliding friction for the physics step about to be taken: the
    patch's mu where its wheel centre (x, y) lies over a patch (0 <= along <= length,
    |across| <= half width in the patch's frame; xpos as the last step left it), the
    tyres' own elsewhere. No patch: nothing is touched."""
    k = ice.patch.shape[0]
    if k == 0:
        return
    for i in range(len(ice.tyre)):
        x = ice.xpos[ice.wheel[i], 0]
        y = ice.xpos[ice.wheel[i], 1]
        mu = ice.mu
        for j in range(k):
            dx, dy = x - ice.patch[j, 0], y - ice.patch[j, 1]
            c, s = ice.patch[j, 2], ice.patch[j, 3]
            along = c * dx + s * dy
            across = c * dy - s * dx
            if 0.0 <= along <= ice.patch[j, 4] and abs(across) <= ice.patch[j, 5]:
                mu = ice.patch[j, 6]
        ice.friction[ice.tyre[i], 0] = mu
