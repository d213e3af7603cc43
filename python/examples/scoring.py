"""The score the Stable-Baselines3 examples give a trained agent: a Monte
Carlo estimate of its deterministic policy's average state value on the
task, the paper's measure, so the numbers compare with Figure 8's.

Shared by ``sb3_subset.py`` and ``masked_dqn.py`` (both put this directory on
``sys.path`` by being run as scripts from it). Needs only Gymnasium and
numpy; the agent is anything with SB3's ``predict``.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

__all__ = ["policy_value"]


def policy_value(model, env: gym.Env, masks=None, episodes: int = 200, seed: int = 10_000) -> tuple[float, float]:
    """Monte Carlo estimate of the deterministic policy's average state value:
    the mean discounted return (gamma 0.95, 100 steps) over `episodes`
    episodes from the environment's uniform random starts, and its standard
    error.

    Args:
        model: An agent with SB3's ``predict(obs, deterministic=True)``.
        env: The task to score on; episode ``i`` starts from
            ``env.reset(seed=seed + i)``.
        masks: If given, passed to ``predict`` as ``action_masks=``
            (sb3-contrib's ``MaskablePPO``).
        episodes: How many episodes to average.
        seed: The first episode's reset seed.

    Returns:
        tuple: ``(mean, standard error)`` of the discounted returns.
    """
    returns = []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed + i)
        total, discount, done = 0.0, 1.0, False
        while not done:
            if masks is None:
                action, _ = model.predict(obs, deterministic=True)
            else:
                action, _ = model.predict(obs, deterministic=True, action_masks=masks)
            obs, reward, terminated, truncated, _ = env.step(int(action))
            total += discount * reward
            discount *= 0.95
            done = terminated or truncated
        returns.append(total)
    r = np.asarray(returns)
    return float(r.mean()), float(r.std(ddof=1) / np.sqrt(len(r)))
