"""A Gymnasium ``VectorEnv`` as the compiled core steps it: in batches, one
Python call per batch, observations clipped with ``bounds`` and then
flattened (or turned into feature indices by a ``features`` hook), and
Gymnasium's autoreset modes turned into transitions and restarts."""

from __future__ import annotations

from typing import Any, Callable, Optional

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import _core
from .wrappers import _space_of


def is_vector(env: Any) -> bool:
    """Whether ``env`` is a Gymnasium vector environment."""
    return isinstance(env, gym.vector.VectorEnv)


def action_space_of(env: gym.vector.VectorEnv) -> _core.ActionSpace:
    """The structured space of one copy's actions: the one the first copy
    of a ``SyncVectorEnv`` declares (``action_transfer_space``) if it has
    the right length, else plain actions. (An ``AsyncVectorEnv``'s copies
    live in other processes, and asking them for an attribute they lack
    closes it, so its actions are plain.)"""
    space = env.single_action_space
    if not isinstance(space, spaces.Discrete) or int(space.start) != 0:
        raise ValueError(
            f"env: each copy's action space must be Discrete(n) starting at 0, found {space} "
            "(wrap a one-dimensional Box with action_transfer.DiscretizedActions before vectorising)"
        )
    n = int(space.n)
    first = getattr(env, "envs", [None])[0]
    if first is not None:
        found = _space_of(first)
        if found is not None and len(found) == n:
            return found
    return _core.ActionSpace.plain(n)


class Feed:
    """What the core calls: ``reset(seed)``, ``step(actions)`` and
    ``restart(mask)``, each one call of the vector environment.

    Gymnasium's autoreset modes: in next-step mode (the default of
    ``gymnasium.make_vec``) and with autoreset disabled, a copy whose
    episode ended is restarted by ``restart`` (``reset(options={"reset_mask":
    mask})``), so no step is spent on Gymnasium's reset step; in same-step
    mode the step's observation of an ended copy is its next episode's
    first, and the transition's is ``info["final_obs"]``.
    """

    def __init__(
        self,
        env: gym.vector.VectorEnv,
        clip: Optional[tuple[np.ndarray, np.ndarray]],
        features: Optional[Callable[[Any], Any]] = None,
    ) -> None:
        self.env = env
        self.n = int(env.num_envs)
        self.features = features
        self.shape = env.single_observation_space.shape
        self.discrete = isinstance(env.single_observation_space, spaces.Discrete)
        self.start = int(env.single_observation_space.start) if self.discrete else 0
        self.clip = clip
        mode = env.metadata.get("autoreset_mode", gym.vector.AutoresetMode.NEXT_STEP)
        self.same_step = str(getattr(mode, "value", mode)) == gym.vector.AutoresetMode.SAME_STEP.value

    def _hooked(self, observation: Any) -> Any:
        """One copy's observation through the feature hook, clipped first
        (in its own shape and dtype, as a single environment's is)."""
        if self.clip is not None:
            a = np.asarray(observation)
            observation = np.clip(a, self.clip[0].reshape(self.shape), self.clip[1].reshape(self.shape)).astype(a.dtype)
        return self.features(observation)

    def _batch(self, observations: Any) -> list:
        if self.features is not None:
            return [self._hooked(o) for o in gym.vector.utils.iterate(self.env.observation_space, observations)]
        a = np.asarray(observations)
        if self.discrete:
            return (a.reshape(self.n) - self.start).tolist()
        a = a.reshape(self.n, -1).astype(np.float64)
        if self.clip is not None:
            a = np.clip(a, self.clip[0], self.clip[1])
        return a.tolist()

    def _one(self, observation: Any) -> Any:
        if self.features is not None:
            return self._hooked(observation)
        a = np.asarray(observation)
        if self.discrete:
            return int(a) - self.start
        a = a.reshape(-1).astype(np.float64)
        if self.clip is not None:
            a = np.clip(a, self.clip[0], self.clip[1])
        return a.tolist()

    def reset(self, seed: Optional[int]) -> list:
        observations, _ = self.env.reset(seed=seed)
        return self._batch(observations)

    def step(self, actions: list[int]) -> tuple[list, list, list, list, list]:
        observations, rewards, terminated, truncated, info = self.env.step(np.asarray(actions, dtype=np.int64))
        terminated, truncated = np.asarray(terminated, dtype=bool), np.asarray(truncated, dtype=bool)
        nexts = self._batch(observations)
        restarts: list = [None] * self.n
        if self.same_step:
            for i in np.flatnonzero(terminated | truncated):
                restarts[i] = nexts[i]
                nexts[i] = self._one(info["final_obs"][i])
        return nexts, np.asarray(rewards, dtype=np.float64).tolist(), terminated.tolist(), truncated.tolist(), restarts

    def restart(self, mask: list[bool]) -> list:
        observations, _ = self.env.reset(options={"reset_mask": np.asarray(mask, dtype=bool)})
        batch = self._batch(observations)
        return [o if m else None for o, m in zip(batch, mask)]
