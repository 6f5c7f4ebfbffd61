"""The overhead of a Gymnasium `step()` over the pipeline's own control step.

An environment's step (harness/gym/env.py) is two pipeline calls, `given_input` (advance
the plant with the action, the filter's prediction) and `observed` (sample, check, the
filter's update, the observation's channels and error: harness/pipeline/step.py), wrapped
in Python: the action's checks, the reward, the observation and the info dict. Both are
timed here over the same episode of the vehicle's shipped scenario on the compiled
backend, driven by the inputs its own H-infinity run recorded (so the episode is that
run): `env.step(u)` (the environment alone, and as `gymnasium.make` wraps it: Gymnasium's
order and passive checks), and the same two compiled calls made directly. The overhead
is the difference per step (`bench_gym`).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

ENV_IDS = {"motorcycle": "unimoto/Motorcycle-v0", "unicycle": "unimoto/Unicycle-v0"}
OBSERVATION = {"motorcycle": "measured", "unicycle": "state"}  # unicycle_circle: no sensors


class _Direct:
    """The environment's two pipeline calls, made directly on an environment of its own."""

    def __init__(self, env: Any) -> None:
        self.env = env

    def reset(self, seed: int) -> None:
        env = self.env
        env.reset(seed=seed)
        self.sense, self.given = env._fast
        self.args = env._args
        self.loop = env._loop
        self.out = env._out

    def step(self, k: int, u: np.ndarray) -> bool:
        loop, args = self.loop, self.args
        loop.arrays.u[k] = u
        if self.given(k, *args)[0] != 0:
            return True
        last = k + 1 == loop.n_steps
        return bool(self.sense(k + 1, last, *args, *self.out)[0] != 0)


def bench_gym(vehicle: str, out_dir: Path) -> dict[str, Any]:
    """Microseconds per step of env.step (as constructed, and as `gymnasium.make` wraps it)
    and of the pipeline's two calls made directly, over the same episode in lockstep: three
    environments of the scenario, reset with the same seed, take step k one after another,
    each step timed alone, so that the machine's drifts fall on all three alike. Figures
    are medians over the steps; the overhead is the median of the per-step differences."""
    import gymnasium

    import unimoto.gym  # noqa: F401  (registers the environments)
    from unimoto.harness.bench.loop import VEHICLES, _scenario, _tree
    from unimoto.harness.run import run

    scn = _scenario(_tree(VEHICLES[vehicle]), name=f"bench_gym_{vehicle}")
    U = run(scenario=scn, out_dir=out_dir, backend="compiled").arrays.u
    opts: dict[str, Any] = {
        "scenario": scn,
        "backend": "compiled",
        "observation": OBSERVATION[vehicle],
    }
    raw: Any = gymnasium.make(ENV_IDS[vehicle], **opts).unwrapped
    made = gymnasium.make(ENV_IDS[vehicle], **opts)
    direct = _Direct(gymnasium.make(ENV_IDS[vehicle], **opts).unwrapped)
    n = len(U) - 1
    times = np.zeros((3, n))
    clock = time.perf_counter
    for _ in range(2):  # the first episode warms up: the second one is timed
        raw.reset(seed=scn.seed)
        made.reset(seed=scn.seed)
        direct.reset(scn.seed)
        for k in range(n):
            t0 = clock()
            end_raw = any(raw.step(U[k])[2:4])
            t1 = clock()
            end_made = any(made.step(U[k])[2:4])
            t2 = clock()
            end_direct = direct.step(k, U[k])
            t3 = clock()
            times[:, k] = (t1 - t0, t2 - t1, t3 - t2)
            if end_raw or end_made or end_direct:
                break
    steps = k + 1
    same = bool(np.array_equal(raw._loop.arrays.x, direct.loop.arrays.x))
    us = times[:, :steps] * 1e6
    return {
        "scenario": VEHICLES[vehicle],
        "observation": OBSERVATION[vehicle],
        "steps": steps,
        "same_episode": same and end_raw == end_made == end_direct,
        "step_us": float(np.median(us[0])),
        "made_step_us": float(np.median(us[1])),
        "pipeline_us": float(np.median(us[2])),
        "overhead_us": float(np.median(us[0] - us[2])),
        "made_overhead_us": float(np.median(us[1] - us[2])),
    }
