"""The plants as Gymnasium environments: importing `unimoto.gym` registers them.

    import gymnasium
    import unimoto.gym

    env = gymnasium.make("unimoto/Motorcycle-v0", scenario="motorcycle_lane_change",
                         overrides=["duration=3"], observation="estimate")
    obs, info = env.reset(seed=3)          # the episode of the scenario with seed: 3
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

Any scenario (a shipped name, a file, a Scenario object, with `--set` style overrides)
becomes an environment: the true plant, the reference, the sensors with their noise and
rates, the estimator in the loop (`estimator=False` leaves it out). Spaces, reward,
endings and seeding: unimoto.harness.gym (env.py, spaces.py, reward.py). Needs the
optional extra `gym` (`pip install unimoto[gym]`).
"""

from __future__ import annotations

import gymnasium

from unimoto.harness.gym.env import (
    ActionError,
    ExternalAction,
    MotorcycleEnv,
    UnicycleEnv,
    UnimotoEnv,
)
from unimoto.harness.gym.reward import Eq715Reward, Transition

__all__ = [
    "ActionError",
    "Eq715Reward",
    "ExternalAction",
    "MotorcycleEnv",
    "Transition",
    "UnicycleEnv",
    "UnimotoEnv",
]

IDS = {
    "unimoto/Unicycle-v0": "unimoto.harness.gym.env:UnicycleEnv",
    "unimoto/Motorcycle-v0": "unimoto.harness.gym.env:MotorcycleEnv",
}

for _id, _entry in IDS.items():
    if _id not in gymnasium.registry:
        gymnasium.register(id=_id, entry_point=_entry)
