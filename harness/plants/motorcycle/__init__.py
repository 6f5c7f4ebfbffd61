"""The MuJoCo motorcycle: its spec (spec.py), frame kinematics (frame.py), placement on the
ground (pose.py), identification of the paper model's parameters (identify.py), and the plant
(plant.py)."""

from unimoto.harness.plants.motorcycle.frame import ground_contact
from unimoto.harness.plants.motorcycle.plant import MujocoMotorcyclePlant

__all__ = ["MujocoMotorcyclePlant", "ground_contact"]
