"""Why a plant cannot go on, as the codes its kernels return, and the one table that turns
a code into the `PlantFailure` (status and reason) of the run's metrics."""

from __future__ import annotations

from unimoto.harness.plants.base import ROLL_LIMIT_RAD, PlantFailure

OK = 0
STATE_NOT_FINITE = 1  # qpos or qvel (the model plant: its state) not finite
MUJOCO_WARNING = 2  # figure: the index of MuJoCo's warning (harness/plants/health.py)
TILTED = 3  # figure: the unicycle chassis' tilt [rad]
ROLL = 4  # figure: the motorcycle's roll [rad]
TOUCHED = 5  # figure: the geom (not a tyre) that touched the ground
INPUT_NOT_FINITE = 6  # the plant was given a non-finite input


def plant_failure(
    code: int, figure: float, *, geom_name: str = "", max_tilt: float = 0.5
) -> PlantFailure | None:
    """The PlantFailure of a kernel's (code, figure); None for OK.

    geom_name: the name of the geom a TOUCHED figure indexes (the plant looks it up).
    """
    import mujoco

    if code == OK:
        return None
    if code == STATE_NOT_FINITE:
        return PlantFailure("diverged", "state is not finite")
    if code == MUJOCO_WARNING:
        name = mujoco.mjtWarning(int(figure)).name
        why = f"simulation is not finite: MuJoCo {name}, a NaN, Inf or huge value"
        return PlantFailure("diverged", why)
    if code == TILTED:
        return PlantFailure(
            "fell", f"chassis tilted {figure:.2f} rad > {max_tilt} rad (tipped over)"
        )
    if code == ROLL:
        return PlantFailure("fell", f"roll {figure:+.2f} rad exceeds {ROLL_LIMIT_RAD:g} rad")
    if code == TOUCHED:
        return PlantFailure("fell", f"{geom_name} touched the ground")
    if code == INPUT_NOT_FINITE:
        return PlantFailure("diverged", "input is not finite")
    raise ValueError(f"unknown plant failure code {code}")
