"""Actuator limits: MuJoCo's force and control ranges, and the plants' report of them."""

from __future__ import annotations

import mujoco
import numpy as np

from unimoto.harness.plants.limits import saturated
from unimoto.harness.plants.model import ModelPlant
from unimoto.harness.plants.unicycle import MujocoUnicyclePlant
from unimoto.models.unicycle import unicycle_model

XML = """
<mujoco>
  <worldbody>
    <body><joint name="j" type="hinge"/><geom size="0.1" mass="1"/></body>
  </worldbody>
  <actuator>
    <motor name="limited" joint="j" ctrlrange="-1 1" forcerange="-0.5 0.5"/>
    <motor name="free" joint="j"/>
  </actuator>
</mujoco>
"""


def test_saturated_reads_force_and_control_ranges() -> None:
    m = mujoco.MjModel.from_xml_string(XML)
    d = mujoco.MjData(m)
    act = np.array([0, 1])
    for ctrl, expected in (
        ([0.2, 0.2], [False, False]),  # force 0.2 inside +-0.5
        ([0.5, 5.0], [True, False]),  # force at its range; the free motor has none
        ([-1.0, 0.0], [True, False]),  # control at its range (force clipped too)
    ):
        d.ctrl[:] = ctrl
        mujoco.mj_forward(m, d)
        assert saturated(m, d, act).tolist() == expected, ctrl


def test_the_robot_reports_its_rate_limit_and_the_model_none() -> None:
    plant = MujocoUnicyclePlant()
    plant.reset(np.zeros(3), np.array([0.0, 0.0]))
    plant.advance(np.array([1.0, 0.0]), 0.01)  # a step to 1 m/s: the rate limiter acts
    assert plant.at_limit().tolist() == [True, True]  # type: ignore[union-attr]
    for _ in range(200):  # 2 s: the servos have reached the command
        plant.advance(np.array([1.0, 0.0]), 0.01)
    assert plant.at_limit().tolist() == [False, False]  # type: ignore[union-attr]
    assert ModelPlant(unicycle_model(), timestep=0.001).at_limit() is None
