"""Wrappers: a transferred action set as a smaller action space, and a
continuous action discretised into levels."""

from __future__ import annotations

from typing import Any, Optional

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import _core

__all__ = ["ActionSubset", "DiscretizedActions"]


class ActionSubset(gym.ActionWrapper):
    """Exposes ``Discrete(k)`` over the ``k`` actions kept by ``action_set``:
    reduced action ``i`` is original action ``action_set.actions[i]``.

    ``relevance`` holds each kept action's relevance (for exploration in
    proportion to it); ``action_masks()`` is the boolean mask of the kept
    actions over the *original* ``Discrete(n)`` space, for agents that mask
    instead of reducing (sb3-contrib's ``MaskablePPO`` on the unwrapped
    environment, e.g. through ``sb3_contrib.common.wrappers.ActionMasker``).

    Args:
        env: An environment with a ``Discrete(n)`` action space.
        action_set: A set over ``env``'s ``n`` actions (as ``transfer``
            returns or ``ActionSet.from_json`` reads).

    Raises:
        ValueError: ``env``'s action space is not ``Discrete``, or the set is
            over another number of actions.
    """

    def __init__(self, env: gym.Env, action_set: _core.ActionSet) -> None:
        super().__init__(env)
        if not isinstance(env.action_space, spaces.Discrete):
            raise ValueError(f"env: the action space must be Discrete, found {env.action_space}")
        n = int(env.action_space.n)
        if len(action_set.space) != n:
            raise ValueError(
                f"action_set: the set is over {len(action_set.space)} actions, the environment has {n}"
            )
        self.kept = np.asarray(action_set.actions, dtype=np.int64)
        self.relevance = np.asarray(action_set.relevance, dtype=np.float64)
        self.labels = list(action_set.labels)
        self._start = int(env.action_space.start)
        self._mask = np.zeros(n, dtype=bool)
        self._mask[self.kept] = True
        self.action_space = spaces.Discrete(len(self.kept))

    def action(self, action: Any) -> int:
        """The original action of a reduced action.

        Args:
            action: A reduced action, ``0 <= action < k``.

        Returns:
            int: the original action it stands for.

        Raises:
            ValueError: ``action`` is not in ``Discrete(k)``.
        """
        i = int(action)
        if not 0 <= i < len(self.kept):
            raise ValueError(f"action: {i} is not in Discrete({len(self.kept)})")
        return self._start + int(self.kept[i])

    def action_masks(self) -> np.ndarray:
        """The kept actions as a mask over the original action space.

        Returns:
            numpy.ndarray: ``bool``, shape ``(n,)``, True for the kept actions.
        """
        return self._mask.copy()


class DiscretizedActions(gym.ActionWrapper):
    """A one-dimensional ``Box`` action (Pendulum's torque, say) as
    ``Discrete(levels)``: action ``i`` is the ``i``-th of ``levels`` values
    evenly spaced from ``low`` to ``high``.

    The levels are declared as the actions' parameter (one group named
    ``name``), so the learner's tile coding over the parameter generalises
    between neighbouring levels, as over the grid world's ``p``, and
    action-set files name each level by its value.

    Args:
        env: An environment with a one-dimensional ``Box`` action space with
            finite bounds.
        levels: How many evenly spaced values, 2 to 10,001. Default 41.
        name: The name of the actions' group (the one "direction"). Default
            ``"torque"``.

    Raises:
        ValueError: ``env``'s action space is not a bounded one-dimensional
            ``Box``, or ``levels`` is out of range.
    """

    def __init__(self, env: gym.Env, levels: int = 41, name: str = "torque") -> None:
        super().__init__(env)
        box = env.action_space
        if not isinstance(box, spaces.Box) or box.shape not in ((1,), ()):
            raise ValueError(f"env: expected a one-dimensional Box action space, found {box}")
        if isinstance(levels, bool) or not isinstance(levels, (int, np.integer)) or not 2 <= levels <= 10_001:
            raise ValueError(f"levels: must be an integer from 2 to 10001, found {levels!r}")
        low, high = float(np.ravel(box.low)[0]), float(np.ravel(box.high)[0])
        if not (np.isfinite(low) and np.isfinite(high) and low < high):
            raise ValueError(f"env: the action bounds [{low}, {high}] must be finite")
        self.values = np.linspace(low, high, int(levels))
        self._shape = box.shape
        self._dtype = box.dtype
        self.action_space = spaces.Discrete(int(levels))
        self.action_transfer_space = _core.ActionSpace(
            [name], [(f"{v:+.3f}", 0, float(v)) for v in self.values]
        )

    def action(self, action: Any) -> np.ndarray:
        """The continuous action of a level.

        Args:
            action: A level, ``0 <= action < levels``.

        Returns:
            numpy.ndarray: the level's value, in the shape and dtype of the
            wrapped ``Box``.

        Raises:
            ValueError: ``action`` is not in ``Discrete(levels)``.
        """
        i = int(action)
        if not 0 <= i < len(self.values):
            raise ValueError(f"action: {i} is not in Discrete({len(self.values)})")
        return np.full(self._shape, self.values[i], dtype=self._dtype)


def _space_of(env: gym.Env) -> Optional[_core.ActionSpace]:
    """The action space an environment (or one of its wrappers) declares."""
    try:
        space = env.get_wrapper_attr("action_transfer_space")
    except AttributeError:
        return None
    return space if isinstance(space, _core.ActionSpace) else None
