"""A Gymnasium ``VectorEnv`` as the compiled core steps it: in batches, one
Python call per batch, observations clipped with ``bounds`` and then
flattened (or turned into feature indices by a ``features`` hook), and
Gymnasium's autoreset modes turned into transitions and restarts."""

from __future__ import annotations

from typing import Any, Callable, Optional

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import _checks, _core
from .wrappers import _declared_space


def is_vector(env: Any) -> bool:
    """Whether ``env`` is a Gymnasium vector environment."""
    return isinstance(env, gym.vector.VectorEnv)


def action_space_of(env: gym.vector.VectorEnv, labels: Any = None, name: str = "env") -> _core.ActionSpace:
    """The structured space of one copy's actions: the first copy of a
    ``SyncVectorEnv``'s, found as for a single environment (its
    ``action_transfer_space``, ``labels``, the names it gives its actions),
    else plain actions labelled ``labels`` if given. (An
    ``AsyncVectorEnv``'s copies live in other processes, and asking them for
    an attribute they lack closes it, so its actions are plain.)"""
    space = env.single_action_space
    if not isinstance(space, spaces.Discrete) or int(space.start) != 0:
        raise ValueError(
            f"env: each copy's action space must be Discrete(n) starting at 0, found {space} "
            "(wrap a one-dimensional Box with action_transfer.DiscretizedActions before vectorising)"
        )
    n = int(space.n)
    first = getattr(env, "envs", [None])[0]
    if first is not None:
        return _declared_space(first, n, labels, name)
    if labels is not None:
        names = _checks.labels("labels", labels, n)
        return _core.ActionSpace(names, [(label, i, None) for i, label in enumerate(names)])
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
        self.single = env.single_observation_space
        self.shape = self.single.shape
        self.discrete = isinstance(self.single, spaces.Discrete)
        self.box = isinstance(self.single, spaces.Box)
        self.start = int(self.single.start) if self.discrete else 0
        self.clip = clip
        mode = env.metadata.get("autoreset_mode", gym.vector.AutoresetMode.NEXT_STEP)
        self.same_step = str(getattr(mode, "value", mode)) == gym.vector.AutoresetMode.SAME_STEP.value

    # What the vector environment returns is checked here, as Gymnasium's
    # VectorEnv API has it (numpy arrays of one row per copy; flags of
    # bools; a Box's observations in its shape); a wrong one raises
    # _checks.EnvOutputError, which the core reports with the call.

    def _hooked(self, observation: Any) -> Any:
        """One copy's observation through the feature hook, clipped first
        (in its own shape and dtype, as a single environment's is)."""
        if self.clip is not None:
            a = np.asarray(observation)
            observation = np.clip(a, self.clip[0].reshape(self.shape), self.clip[1].reshape(self.shape)).astype(a.dtype)
        return self.features(observation)

    def _batch(self, observations: Any) -> list:
        if self.features is not None:
            if self.box:
                _checks.batch("observations", observations, self.n, self.shape)
            elif self.discrete:
                _checks.batch("observations", observations, self.n, kinds="iu", noun="integers")
            items = list(gym.vector.utils.iterate(self.env.observation_space, observations))
            if len(items) != self.n:
                raise _checks.EnvOutputError("observations", f"are {len(items)}, not {self.n} (one per copy)")
            return [self._hooked(o) for o in items]
        if self.discrete:
            a = _checks.batch("observations", observations, self.n, kinds="iu", noun="integers")
            return (a - self.start).tolist()
        a = _checks.batch("observations", observations, self.n, self.shape)
        a = a.reshape(self.n, -1).astype(np.float64)
        if self.clip is not None:
            a = np.clip(a, self.clip[0], self.clip[1])
        return a.tolist()

    def _one(self, observation: Any, copy: int, what: str) -> Any:
        """One copy's observation (``what``: its final one, in same-step
        autoreset), checked as the batch's are."""
        if self.box:
            _checks.box_observation(self.single, observation, what, copy)
        if self.features is not None:
            return self._hooked(observation)
        if self.discrete:
            a = np.asarray(observation)
            if a.shape != () or a.dtype.kind not in "iu":
                raise _checks.EnvOutputError(what, f"is {_checks._shown(observation, 60)}, not an integer", copy)
            return int(a) - self.start
        a = np.asarray(observation).reshape(-1).astype(np.float64)
        if self.clip is not None:
            a = np.clip(a, self.clip[0], self.clip[1])
        return a.tolist()

    def reset(self, seed: Optional[int]) -> list:
        observations, _ = _checks.result(self.env.reset(seed=seed), 2, "(observations, infos)")
        return self._batch(observations)

    def step(self, actions: list[int]) -> tuple[list, list, list, list, list]:
        out = _checks.result(self.env.step(np.asarray(actions, dtype=np.int64)), 5,
                             "(observations, rewards, terminated, truncated, infos)")
        observations, rewards, terminated, truncated, info = out
        rewards = _checks.batch("rewards", rewards, self.n, kinds="iuf")
        terminated = _checks.batch("terminated", terminated, self.n, kinds="b", noun="bools")
        truncated = _checks.batch("truncated", truncated, self.n, kinds="b", noun="bools")
        nexts = self._batch(observations)
        restarts: list = [None] * self.n
        if self.same_step:
            ended = np.flatnonzero(terminated | truncated)
            final = info.get("final_obs") if isinstance(info, dict) else None
            if len(ended) and final is None:
                raise _checks.EnvOutputError(
                    "infos", 'have no "final_obs" for the copies that ended (in same-step autoreset it holds '
                    "their last observations)")
            for i in ended:
                restarts[i] = nexts[i]
                nexts[i] = self._one(final[i], int(i), "final observation")
        return nexts, np.asarray(rewards, dtype=np.float64).tolist(), terminated.tolist(), truncated.tolist(), restarts

    def restart(self, mask: list[bool]) -> list:
        observations, _ = _checks.result(self.env.reset(options={"reset_mask": np.asarray(mask, dtype=bool)}), 2,
                                         "(observations, infos)")
        batch = self._batch(observations)
        return [o if m else None for o, m in zip(batch, mask)]
