"""The names of the reference paths per vehicle: the one list that scenario and builders share."""

from __future__ import annotations

UNICYCLE_PATHS = ("circle", "eight", "curve", "parking", "waypoints")
MOTORCYCLE_PATHS = ("lane_change", "circle", "slalom", "overtake", "waypoints")
PATHS = {"unicycle": UNICYCLE_PATHS, "motorcycle": MOTORCYCLE_PATHS}
