"""Tune Kanayama's gains (examples/kanayama.py) through the Gymnasium environment.

Cross-entropy search over log(k_x, k_y, k_theta) on unicycle_circle (the MuJoCo robot,
started off the circle), each candidate scored by the return of one episode (the eq. 7.15
reward: minus the weighted tracking error and input effort). CI-sized: 5 iterations of 8
candidates on 5 s episodes, about a minute on the interpreted backend. Run from the
repository root (needs `pip install unimoto[gym]`):

    python examples/tune_kanayama.py

It prints the return of the starting gains and of each iteration's mean, then the tuned
gains; `unimoto run examples/unicycle_circle_kanayama.yaml --set controller.params...`
and `unimoto compare` put the tuned law beside H-infinity's run.
"""

from __future__ import annotations

import sys
from pathlib import Path

import gymnasium
import numpy as np

import unimoto.gym  # noqa: F401  (registers the environments)
from unimoto.models.belief import Belief

sys.path.insert(0, str(Path(__file__).parent))
from kanayama import Kanayama  # noqa: E402

NAMES = ("k_x", "k_y", "k_theta")


def episode_return(env: gymnasium.Env, log_gains: np.ndarray, seed: int = 0) -> float:
    """The return of one episode of Kanayama's law with gains exp(log_gains)."""
    law = Kanayama(dict(zip(NAMES, np.exp(log_gains), strict=True)))
    obs, info = env.reset(seed=seed)
    total, n, ref = 0.0, 3, env.unwrapped.reference  # type: ignore[attr-defined]
    while True:
        u = law(info["t"], Belief.exact(obs[:n]), ref)
        obs, r, terminated, truncated, info = env.step(u)
        total += float(r)
        if terminated or truncated:
            return total


def main(
    iterations: int = 5, population: int = 8, elite: int = 3
) -> tuple[float, float, dict[str, float]]:
    """The search (module text): (the starting gains' return, the tuned gains' return,
    the tuned gains)."""
    env = gymnasium.make(
        "unimoto/Unicycle-v0",
        scenario="unicycle_circle",
        overrides=["duration=5"],
        observation="state",
        backend="interpreted",
    )
    rng = np.random.default_rng(0)
    mean, std = np.log([0.2, 0.2, 0.2]), np.full(3, 1.0)  # weak start: slow convergence
    start = episode_return(env, mean)
    print(f"start  return {start:9.4f}  gains {np.exp(mean).round(3)}")
    tuned = start
    for it in range(iterations):
        cand = mean + std * rng.standard_normal((population, 3))
        scores = np.array([episode_return(env, c) for c in cand])
        best = cand[np.argsort(scores)[-elite:]]
        mean, std = best.mean(axis=0), best.std(axis=0) + 0.05
        tuned = episode_return(env, mean)
        print(f"iter {it}  return {tuned:9.4f}  gains {np.exp(mean).round(3)}")
    gains = dict(zip(NAMES, np.exp(mean).round(4).tolist(), strict=True))
    print(f"tuned {gains}: return {start:.4f} -> {tuned:.4f} ({tuned / start:.2f} of the cost)")
    return start, tuned, gains


if __name__ == "__main__":
    main()
