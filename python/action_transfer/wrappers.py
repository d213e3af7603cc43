"""Wrappers: a transferred action set as a smaller action space or as a
mask over the full one, and a continuous action discretised into levels."""

from __future__ import annotations

import enum
from typing import Any, Optional

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import RecordConstructorArgs

from . import _checks, _core

__all__ = ["ActionMask", "ActionSubset", "DiscretizedActions"]


class ActionSubset(gym.ActionWrapper, RecordConstructorArgs):
    """Exposes ``Discrete(k)`` over the ``k`` actions kept by ``action_set``:
    reduced action ``i`` is original action ``action_set.actions[i]``.

    ``relevance`` holds each kept action's relevance (for exploration in
    proportion to it), ``labels`` their labels, and
    ``action_transfer_space`` the reduced space with each kept action's
    label, group and parameter, so that ``transfer`` and ``learn`` on the
    wrapped environment generalise over the parameter as on the original.

    ``action_masks()`` is all True, of the reduced space's length ``k``:
    every action of the reduced space is allowed. It is there so that an
    agent looking for a mask through ``get_wrapper_attr("action_masks")``
    (sb3-contrib's ``MaskablePPO``) finds one of the right length here
    rather than a mask of the full space further down. To mask the full
    space instead of reducing it, use ``ActionMask``.

    Args:
        env: An environment with a ``Discrete(n)`` action space.
        action_set: A set over ``env``'s actions (as ``transfer`` returns or
            ``ActionSet.from_json`` reads): over the same action space as
            ``action_space_of(env)``.

    Raises:
        ValueError: ``env`` is not a Gymnasium environment or its action
            space is not ``Discrete``, or ``action_set`` is not an
            ``ActionSet`` over ``env``'s action space.
    """

    def __init__(self, env: gym.Env, action_set: _core.ActionSet) -> None:
        RecordConstructorArgs.__init__(self, action_set=action_set)
        n, start = _discrete(env)
        action_set = _checks.action_set("action_set", action_set, _declared_space(env, n))
        gym.ActionWrapper.__init__(self, env)
        self.kept = np.asarray(action_set.actions, dtype=np.int64)
        self.relevance = np.asarray(action_set.relevance, dtype=np.float64)
        self.labels = list(action_set.labels)
        self._start = start
        self.action_space = spaces.Discrete(len(self.kept))
        self.action_transfer_space = _subspace(action_set)

    def action(self, action: Any) -> int:
        """The original action of a reduced action.

        Args:
            action: A reduced action: an integer (Python or numpy) with
                ``0 <= action < k``.

        Returns:
            int: the original action it stands for.

        Raises:
            ValueError: ``action`` is not an integer in ``Discrete(k)``.
        """
        return self._start + int(self.kept[_checks.action_index("action", action, len(self.kept))])

    def action_masks(self) -> np.ndarray:
        """Every action of the reduced space allowed.

        Returns:
            numpy.ndarray: ``bool``, shape ``(k,)``, all True.
        """
        return np.ones(len(self.kept), dtype=bool)


class ActionMask(gym.Wrapper, RecordConstructorArgs):
    """Keeps ``env``'s full ``Discrete(n)`` action space and offers the
    transferred set as a mask over it, in the conventions agents read:

    * ``action_masks()``: ``numpy.bool_``, shape ``(n,)`` (sb3-contrib's
      ``MaskablePPO``, which finds it through ``get_wrapper_attr`` under
      any further wrappers);
    * ``info["action_mask"]``: ``int8``, shape ``(n,)``, in what ``reset``
      and ``step`` return (Gymnasium's Taxi convention); it replaces an
      ``"action_mask"`` the environment itself put in ``info``;
    * with ``dict_observation=True``, the observation becomes
      ``{"observation": obs, "action_mask": mask}`` (``int8``) and
      ``observation_space`` the matching ``Dict`` (RLlib, PettingZoo).

    The mask is True (1) for the kept actions. Actions are passed to ``env``
    unchanged: the wrapper does not refuse a masked action.

    Args:
        env: An environment with a ``Discrete(n)`` action space.
        action_set: A set over ``env``'s actions: over the same action space
            as ``action_space_of(env)``.
        dict_observation: Whether to put the mask in a ``Dict`` observation
            too. Default False.

    Raises:
        ValueError: ``env`` is not a Gymnasium environment or its action
            space is not ``Discrete``, ``action_set`` is not an
            ``ActionSet`` over ``env``'s action space, or
            ``dict_observation`` is not a bool.
    """

    def __init__(self, env: gym.Env, action_set: _core.ActionSet, dict_observation: bool = False) -> None:
        RecordConstructorArgs.__init__(self, action_set=action_set, dict_observation=dict_observation)
        n, start = _discrete(env)
        action_set = _checks.action_set("action_set", action_set, _declared_space(env, n))
        _checks.flag("dict_observation", dict_observation)
        gym.Wrapper.__init__(self, env)
        self.kept = np.asarray(action_set.actions, dtype=np.int64)
        self.relevance = np.asarray(action_set.relevance, dtype=np.float64)
        self.labels = list(action_set.labels)
        self.dict_observation = bool(dict_observation)
        self._mask = np.zeros(n, dtype=bool)
        self._mask[self.kept] = True
        if self.dict_observation:
            self.observation_space = spaces.Dict(
                {
                    "observation": env.observation_space,
                    "action_mask": spaces.Box(0, 1, shape=(n,), dtype=np.int8),
                }
            )

    def action_masks(self) -> np.ndarray:
        """The kept actions as a mask over the full action space.

        Returns:
            numpy.ndarray: ``bool``, shape ``(n,)``, True for the kept actions.
        """
        return self._mask.copy()

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict[str, Any]] = None) -> tuple[Any, dict[str, Any]]:
        """Resets ``env`` and adds the mask.

        Args:
            seed: Passed to ``env.reset``.
            options: Passed to ``env.reset``.

        Returns:
            tuple: ``(observation, info)`` with ``info["action_mask"]`` (and
            the mask in the observation with ``dict_observation=True``).
        """
        obs, info = self.env.reset(seed=seed, options=options)
        return self._observation(obs), self._info(info)

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        """Steps ``env`` and adds the mask.

        Args:
            action: An action of ``env``'s full action space, passed on
                unchanged.

        Returns:
            tuple: ``(observation, reward, terminated, truncated, info)`` with
            ``info["action_mask"]`` (and the mask in the observation with
            ``dict_observation=True``).
        """
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._observation(obs), reward, terminated, truncated, self._info(info)

    def _observation(self, obs: Any) -> Any:
        if self.dict_observation:
            return {"observation": obs, "action_mask": self._mask.astype(np.int8)}
        return obs

    def _info(self, info: dict[str, Any]) -> dict[str, Any]:
        info = dict(info)
        info["action_mask"] = self._mask.astype(np.int8)
        return info


class DiscretizedActions(gym.ActionWrapper, RecordConstructorArgs):
    """A one-dimensional ``Box`` action (Pendulum's torque, say) as
    ``Discrete(levels)``: action ``i`` is the ``i``-th of ``levels`` values
    evenly spaced from ``low`` to ``high``.

    The levels are declared as the actions' parameter (one group named
    ``name``) in ``action_transfer_space``, so the learner's tile coding
    over the parameter generalises between neighbouring levels, as over the
    grid world's ``p``, and action-set files name each level by its value.

    Args:
        env: An environment with a one-dimensional ``Box`` action space with
            finite bounds.
        levels: How many evenly spaced values, 2 to 10,001. Default 41.
        name: The name of the actions' group (the one "direction"). Default
            ``"torque"``.

    Raises:
        ValueError: ``env`` is not a Gymnasium environment, its action space
            is not a bounded one-dimensional ``Box``, or ``levels`` is out of
            range.
    """

    def __init__(self, env: gym.Env, levels: int = 41, name: str = "torque") -> None:
        RecordConstructorArgs.__init__(self, levels=levels, name=name)
        _checks.env("env", env)
        box = env.action_space
        if not isinstance(box, spaces.Box) or box.shape not in ((1,), ()):
            raise ValueError(f"env: expected a one-dimensional Box action space, found {box}")
        if isinstance(levels, (bool, np.bool_)) or not isinstance(levels, (int, np.integer)) or not 2 <= levels <= 10_001:
            raise ValueError(f"levels: must be an integer from 2 to 10001, found {levels!r}")
        if not isinstance(name, str):
            raise ValueError(f"name: expected a string, found {name!r}")
        low, high = float(np.ravel(box.low)[0]), float(np.ravel(box.high)[0])
        if not (np.isfinite(low) and np.isfinite(high) and low < high):
            raise ValueError(f"env: the action bounds [{low}, {high}] must be finite")
        gym.ActionWrapper.__init__(self, env)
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
            action: A level: an integer (Python or numpy) with
                ``0 <= action < levels``.

        Returns:
            numpy.ndarray: the level's value, in the shape and dtype of the
            wrapped ``Box``.

        Raises:
            ValueError: ``action`` is not an integer in ``Discrete(levels)``.
        """
        i = _checks.action_index("action", action, len(self.values))
        return np.full(self._shape, self.values[i], dtype=self._dtype)


def _discrete(env: Any) -> tuple[int, int]:
    """``(n, start)`` of a Gymnasium environment's ``Discrete`` action space."""
    _checks.env("env", env)
    space = env.action_space
    if not isinstance(space, spaces.Discrete):
        raise ValueError(f"env: the action space must be Discrete, found {space}")
    return int(space.n), int(space.start)


def _space_of(env: gym.Env) -> Optional[_core.ActionSpace]:
    """The action space an environment (or one of its wrappers) declares in
    ``action_transfer_space``."""
    try:
        space = env.get_wrapper_attr("action_transfer_space")
    except AttributeError:
        return None
    return space if isinstance(space, _core.ActionSpace) else None


def _declared_space(env: gym.Env, n: int, labels: Any = None, name: str = "env") -> _core.ActionSpace:
    """The structured space of ``env``'s ``n`` actions (``name`` names
    ``env`` in messages), its labels taken in this order: the space ``env``
    declares (``action_transfer_space``) if it has ``n`` actions, with its
    labels replaced by ``labels`` if given (its groups and parameters
    kept); ``labels``; the names ``env.unwrapped`` gives its actions
    (:func:`_env_names`); ``"0"``, ``"1"``, ... Without a declared space
    each action is its own group, as in a plain space."""
    space = _space_of(env)
    if labels is not None:
        labels = _checks.labels("labels", labels, n)
    if space is not None and len(space) == n:
        return _labelled(space, labels, n)
    return _labelled(None, labels if labels is not None else _env_names(env, n, name), n)


def _labelled(space: Optional[_core.ActionSpace], names: Optional[list[str]], n: int) -> _core.ActionSpace:
    """``space`` with its labels replaced by ``names`` (checked labels, one
    per action; its groups and parameters kept), or without a space ``n``
    plain actions, each its own group, named by ``names`` (``"0"``, ``"1"``,
    ... without names)."""
    if space is not None:
        if names is None:
            return space
        groups, actions = space.__getnewargs__()
        return _core.ActionSpace(groups, [(label, g, p) for label, (_, g, p) in zip(names, actions)])
    if names is None:
        return _core.ActionSpace.plain(n)
    return _core.ActionSpace(names, [(label, i, None) for i, label in enumerate(names)])


def _env_names(env: gym.Env, n: int, name: str) -> Optional[list[str]]:
    """The names ``env.unwrapped`` gives its ``n`` actions, or None.

    Only when no wrapper changed the action space (``env.action_space ==
    env.unwrapped.action_space``: names of the unwrapped actions say nothing
    about a wrapper's). From ``env.unwrapped.actions`` when it is an
    ``Enum`` class (MiniGrid's ``Actions``; member ``i`` must have the value
    ``i``) or a sequence of ``Enum`` members or strings (NLE's and
    MiniHack's tuple of members): the members' names, or, when those repeat
    (NLE's ``CompassDirection.N`` and ``CompassDirectionLonger.N``), every
    member's ``Class.name``; an ``actions`` of anything else is not names
    and is passed over. Else from ``env.unwrapped.get_action_meanings()``
    (ALE) when it returns strings. Names that repeat, are empty, or are not
    ``n`` raise one ``ValueError`` naming ``name`` and where they came
    from."""
    core = getattr(env, "unwrapped", env)
    try:
        if env.action_space != core.action_space:
            return None
    except Exception:  # noqa: BLE001 - an environment without comparable spaces has no names to trust
        return None
    found = getattr(core, "actions", None)
    source = "env.unwrapped.actions"
    if isinstance(found, type) and issubclass(found, enum.Enum):
        members = list(found)
        for i, member in enumerate(members):
            if not (isinstance(member.value, (int, np.integer)) and int(member.value) == i):
                raise ValueError(
                    f"{name}: its action names do not follow the actions: {type(member).__name__}.{member.name} "
                    f"is member {i} but has the value {member.value!r}, not {i} (from {source})")
        names = _names_of(name, members, n, source)
    elif isinstance(found, (list, tuple)) and found and all(isinstance(m, (enum.Enum, str)) for m in found):
        names = _names_of(name, list(found), n, source)
    else:
        names = None
    if names is not None:
        return names
    meanings = getattr(core, "get_action_meanings", None)
    if not callable(meanings):
        return None
    try:
        found = meanings()
    except Exception:  # noqa: BLE001 - an environment whose meanings cannot be had has none to give
        return None
    if isinstance(found, (list, tuple)) and found and all(isinstance(m, str) for m in found):
        return _names_of(name, list(found), n, "env.unwrapped.get_action_meanings()")
    return None


def _names_of(name: str, items: list[Any], n: int, source: str) -> list[str]:
    """The names of ``items`` (``Enum`` members or strings; ``source`` says
    where they came from): member names, qualified by their class when they
    repeat; checked to be ``n`` distinct non-empty strings."""
    if len(items) != n:
        raise ValueError(f"{name}: {len(items)} action names for Discrete({n}) (from {source})")
    plain = [m.name if isinstance(m, enum.Enum) else m for m in items]
    if len(set(plain)) < n:
        plain = [f"{type(m).__name__}.{m.name}" if isinstance(m, enum.Enum) else m for m in items]
    for i, label in enumerate(plain):
        if not label:
            raise ValueError(f"{name}: action {i} has an empty name (from {source})")
    repeat = _checks.repeat(plain)
    if repeat is not None:
        label, first, second = repeat
        raise ValueError(f"{name}: its action names repeat: {label!r} is action {first} and action {second} "
                         f"(from {source})")
    return plain


def _subspace(action_set: _core.ActionSet) -> _core.ActionSpace:
    """The kept actions of ``action_set`` as an action space of their own,
    with their labels, groups and parameters."""
    groups: list[str] = []
    for g in action_set.groups:
        if g not in groups:
            groups.append(g)
    return _core.ActionSpace(
        groups,
        [(label, groups.index(g), p) for label, g, p in zip(action_set.labels, action_set.groups, action_set.params)],
    )
