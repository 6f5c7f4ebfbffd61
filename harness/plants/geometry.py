"""The static scene of a MuJoCo plant, for the recording: body names and visual geoms.

Both MuJoCo plants (unicycle, motorcycle) call these. A geom's `body` indexes
`body_names(model)`, which lists every body but the world (MuJoCo body i -> index i - 1;
the world's geoms get -1).
"""

from __future__ import annotations

import mujoco
import numpy as np

from unimoto.harness.output.arrays import GeomVisual

# mjtGeom -> GeomVisual.kind; other types (height fields, SDFs) are not exported.
_KINDS: dict[int, str] = {
    int(mujoco.mjtGeom.mjGEOM_PLANE): "plane",
    int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
    int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
    int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): "ellipsoid",
    int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
    int(mujoco.mjtGeom.mjGEOM_BOX): "box",
    int(mujoco.mjtGeom.mjGEOM_MESH): "mesh",
}

# MuJoCo's default geom colour: a geom with a material and this rgba shows the material's.
_DEFAULT_RGBA = np.array([0.5, 0.5, 0.5, 1.0], dtype=np.float32)


def body_names(model: mujoco.MjModel) -> tuple[str, ...]:
    """Names of bodies 1 .. nbody-1 (the world left out); an unnamed body i is 'body{i}'."""
    names = []
    for i in range(1, model.nbody):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, i)
        names.append(name if name else f"body{i}")
    return tuple(names)


def _rgba(model: mujoco.MjModel, g: int) -> np.ndarray:
    rgba = np.array(model.geom_rgba[g], dtype=np.float32)
    mat = int(model.geom_matid[g])
    if mat >= 0 and np.array_equal(rgba, _DEFAULT_RGBA):
        rgba = np.array(model.mat_rgba[mat], dtype=np.float32)
    return rgba.astype(np.float64)


def visual_geoms(model: mujoco.MjModel) -> list[GeomVisual]:
    """Every exportable geom of `model`, fixed in its body frame (see `GeomVisual`).

    size (3,), pos (3,) and quat (4,, wxyz) are MuJoCo's geom_size / geom_pos / geom_quat;
    for a mesh, vertices (V x 3) are in the geom frame and faces (F x 3) index them.
    """
    geoms: list[GeomVisual] = []
    for g in range(model.ngeom):
        kind = _KINDS.get(int(model.geom_type[g]))
        if kind is None:
            continue
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"
        vertices = faces = None
        if kind == "mesh":
            mesh = int(model.geom_dataid[g])
            v0, nv = int(model.mesh_vertadr[mesh]), int(model.mesh_vertnum[mesh])
            f0, nf = int(model.mesh_faceadr[mesh]), int(model.mesh_facenum[mesh])
            vertices = np.array(model.mesh_vert[v0 : v0 + nv], dtype=np.float64)
            faces = np.array(model.mesh_face[f0 : f0 + nf], dtype=np.int64)
        geoms.append(
            GeomVisual(
                name=name,
                body=int(model.geom_bodyid[g]) - 1,
                kind=kind,
                size=np.array(model.geom_size[g], dtype=np.float64),
                pos=np.array(model.geom_pos[g], dtype=np.float64),
                quat=np.array(model.geom_quat[g], dtype=np.float64),
                rgba=_rgba(model, g),
                vertices=vertices,
                faces=faces,
            )
        )
    return geoms
