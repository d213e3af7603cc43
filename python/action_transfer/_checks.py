"""Argument checks shared by the package's functions and wrappers.

Each check raises ``ValueError`` whose message starts with the argument's
name (``seed: must be an integer from 0 to 2**64 - 1, found -1``), so that
every bad argument reads the same wherever it is taken.
"""

from __future__ import annotations

import secrets
from typing import Any, Optional

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import _core

# Seeds are unsigned 64-bit integers in the library and on the command line.
SEED_MAX = 2**64 - 1


def count(name: str, value: Any, minimum: int = 1) -> int:
    """An integer (Python or numpy, not bool) of at least ``minimum`` and at
    most ``2**64 - 1`` (the library's own limit on the setting, far lower,
    is checked there with its message; above ``2**64 - 1`` the value could
    not even reach it)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name}: expected an integer, found {value!r}")
    if value < minimum:
        raise ValueError(f"{name}: must be at least {minimum}, found {value}")
    if value > SEED_MAX:
        raise ValueError(f"{name}: {value} is far above the limit of this setting")
    return int(value)


def flag(name: str, value: Any) -> bool:
    """``value`` as a bool: ``True`` or ``False`` (numpy's too), nothing
    that is merely truthy."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name}: expected True or False, found {value!r}")
    return bool(value)


def number(name: str, value: Any) -> float:
    """A finite real number (Python or numpy, not bool)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name}: expected a number, found {value!r}")
    value = float(value)
    if not np.isfinite(value):
        raise ValueError(f"{name}: must be a finite number, found {value}")
    return value


def readmit(name: str, value: Any) -> Optional[dict[str, Any]]:
    """Re-admission: False or None for none, True for the library's defaults,
    or a mapping of its keys to numbers, and ``whole_groups`` to a bool (the
    library names an unknown key and checks the ranges, with the command
    line's messages)."""
    if value is None or value is False:
        return None
    if value is True:
        return {}
    if not hasattr(value, "items"):
        raise ValueError(
            f"{name}: expected True, False or a dict of share, margin, initial_q and whole_groups, found {value!r}")
    out: dict[str, Any] = {}
    for key, v in value.items():
        if not isinstance(key, str):
            raise ValueError(f"{name}: keys must be strings, found {key!r}")
        if key == "whole_groups":
            out[key] = flag(f"{name}.{key}", v)
        else:
            out[key] = number(f"{name}.{key}", v)
    return out


def seed(name: str, value: Any, room: int = 0) -> int:
    """A seed: an integer from 0 to ``2**64 - 1 - room`` (``room`` leaves space
    for the seeds counted up from it), or None for one drawn from the
    operating system's entropy (``secrets``), as Gymnasium's ``seed=None``
    means a random seed."""
    top = SEED_MAX - room
    if value is None:
        return secrets.randbelow(top + 1)
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name}: expected an integer from 0 to {_top(room)} or None, found {value!r}")
    if not 0 <= value <= top:
        raise ValueError(f"{name}: must be an integer from 0 to {_top(room)} or None, found {value}")
    return int(value)


def _top(room: int) -> str:
    return "2**64 - 1" if room == 0 else f"2**64 - 1 - {room}"


def pair(name: str, value: Any) -> tuple[float, float]:
    """``(low, high)``: two finite numbers with ``low <= high``."""
    try:
        low, high = value
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a pair (low, high) of numbers, found {value!r}") from None
    low, high = number(name, low), number(name, high)
    if low > high:
        raise ValueError(f"{name}: expected (low, high) with low <= high, found ({low}, {high})")
    return low, high


def env(name: str, value: Any) -> gym.Env:
    """A Gymnasium environment (a ``gymnasium.Env``, wrappers included)."""
    if not isinstance(value, gym.Env):
        raise ValueError(
            f"{name}: expected a gymnasium.Env (reset, step, action_space, observation_space), "
            f"found {type(value).__name__}"
        )
    return value


def action_set(name: str, value: Any, space: _core.ActionSpace) -> _core.ActionSet:
    """An ``ActionSet`` over the action space ``space``: the same actions,
    labels, groups and parameters (``ActionSpace.__eq__``, the comparison the
    learner makes)."""
    if not isinstance(value, _core.ActionSet):
        raise ValueError(f"{name}: expected an ActionSet, found {type(value).__name__}")
    where = difference(value.space, space)
    if where is not None:
        raise ValueError(
            f"{name}: the set is over another action space than the environment's "
            f"({_describe(value.space)}, the environment has {_describe(space)}): its actions differ from the "
            f"environment's{where}"
        )
    return value


def labels(name: str, value: Any, n: int) -> list[str]:
    """Action labels: a sequence of ``n`` distinct non-empty strings."""
    if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple, np.ndarray)):
        raise ValueError(f"{name}: expected a list of {n} distinct non-empty strings, found {_shown(value, 60)}")
    out = list(value)
    for i, label in enumerate(out):
        if not isinstance(label, str) or not label:
            raise ValueError(f"{name}[{i}]: expected a non-empty string, found {label!r}")
    if len(out) != n:
        raise ValueError(f"{name}: {len(out)} names for Discrete({n})")
    found = repeat(out)
    if found is not None:
        label, first, second = found
        raise ValueError(f"{name}: the names repeat: {label!r} is action {first} and action {second}")
    return out


def repeat(names: list[str]) -> Optional[tuple[str, int, int]]:
    """The first name of ``names`` that repeats, with the actions it is
    (the first and the second), or None."""
    seen: dict[str, int] = {}
    for i, label in enumerate(names):
        if label in seen:
            return label, seen[label], i
        seen[label] = i
    return None


def difference(space: _core.ActionSpace, other: _core.ActionSpace) -> Optional[str]:
    """Where ``space`` first differs from ``other``, completing "its
    actions differ from ...'s": ``": 8 actions against 121"``, ``" at action
    3: 'pickup' against 'toggle'"`` (the label, then the group, then the
    parameter), ``": groups ['a'] against ['b']"``; None when they are the
    same space."""
    if space == other:
        return None
    if len(space) != len(other):
        return f": {len(space)} actions against {len(other)}"
    groups, actions = space.__getnewargs__()
    their_groups, their_actions = other.__getnewargs__()
    for i, ((label, g, p), (their_label, their_g, their_p)) in enumerate(zip(actions, their_actions)):
        for what, a, b in (("", label, their_label), ("group ", groups[g], their_groups[their_g]),
                           ("group ", g, their_g), ("parameter ", p, their_p)):
            if a != b:
                return f" at action {i}: {what}{a!r} against {b!r}"
    return f": groups {groups!r} against {their_groups!r}"


def _describe(space: _core.ActionSpace) -> str:
    labels = [label for label, _, _ in space.actions]
    shown = ", ".join(repr(label) for label in labels[:3]) + (", ..." if len(labels) > 3 else "")
    return f"{len(labels)} actions {shown}"


def action_index(name: str, value: Any, n: int) -> int:
    """An action of ``Discrete(n)``: a Python or numpy integer (or a 0-d
    integer array) from 0 to ``n - 1``. A float is refused even if whole
    (``Discrete.contains`` refuses it too), and so is a bool: ``True`` as an
    action is a mask or a flag passed by mistake, not an index."""
    if isinstance(value, np.ndarray) and value.shape == ():
        value = value[()]
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name}: expected an integer in Discrete({n}), found {value!r}")
    if not 0 <= value < n:
        raise ValueError(f"{name}: {value} is not in Discrete({n})")
    return int(value)



class EnvOutputError(ValueError):
    """Something an environment returned that the learner cannot take,
    found by the package in Python (an observation of another shape than its
    ``Box``, a vector environment's batch of the wrong length or type).

    It is raised inside the package's own wrappers and feed, and the
    compiled core, which knows the call, the step and the episode, raises it
    as a ``ValueError`` that says where and names the environment argument:
    ``env: the observation from env.step() at step 3 of episode 1 has shape
    (3, 2), not the Box's (2, 3)``.

    Attributes:
        what: The output (``"observation"``, ``"rewards"``), or None for what
            the call returned as a whole.
        problem: What is wrong with it, completing "the {what} ..." (or
            "env.step() ..." when ``what`` is None).
        copy: The vector environment's copy it came from, if one.
    """

    def __init__(self, what: Optional[str], problem: str, copy: Optional[int] = None) -> None:
        super().__init__(f"the {what} {problem}" if what else problem)
        self.what, self.problem, self.copy = what, problem, copy


def _numbers(value: Any) -> np.ndarray:
    """``value`` as an array of numbers (bools, integers or floats: what
    casts to a ``Box``'s floats, as before), or ``EnvOutputError``'s problem
    as a ``ValueError``."""
    try:
        a = np.asarray(value)
    except (TypeError, ValueError):
        raise ValueError(f"is {_shown(value)}, not an array of numbers") from None
    if a.dtype.kind not in "biuf":
        raise ValueError(f"is an array of {a.dtype}, not of numbers")
    return a


def _shown(value: Any, limit: int = 200) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[:limit] + "..."


def box_observation(space: spaces.Box, value: Any, what: str = "observation", copy: Optional[int] = None) -> None:
    """Checks an observation of the ``Box`` ``space`` as ``Box.contains``
    checks its shape: numbers (any that cast to floats) of exactly the
    space's shape (a ``(3, 2)`` array is not a point of a ``Box`` of ``(2,
    3)``, though it holds as many numbers); raises ``EnvOutputError``
    otherwise. (The bounds and NaN are checked by the core, on the numbers
    it reads.)"""
    try:
        shape = _numbers(value).shape
    except ValueError as e:
        raise EnvOutputError(what, str(e), copy) from None
    if shape != space.shape:
        raise EnvOutputError(what, f"has shape {shape}, not the Box's {space.shape}", copy)


def batch(what: str, value: Any, n: int, shape: tuple[int, ...] = (), kinds: str = "biuf",
          noun: str = "numbers") -> np.ndarray:
    """A vector environment's batch ``value`` of ``n`` copies' outputs
    (observations, rewards, flags), as Gymnasium's ``VectorEnv`` gives it: a
    numpy array of shape ``(n, *shape)`` whose dtype is of one of ``kinds``
    (numpy's kind letters; ``noun`` names them in the message); raises
    ``EnvOutputError`` otherwise (a list, a batch one copy short, flags of
    integers)."""
    if not isinstance(value, np.ndarray):
        found = _shown(value, 60) if value is None or np.isscalar(value) else f"a {type(value).__name__}"
        raise EnvOutputError(what, f"are {found}, not a numpy array of {n} {noun}")
    if value.dtype.kind not in kinds:
        raise EnvOutputError(what, f"are an array of {value.dtype}, not a numpy array of {n} {noun}")
    if value.shape != (n, *shape):
        raise EnvOutputError(what, f"have shape {value.shape}, not {(n, *shape)} (one per copy)")
    return value


def result(value: Any, items: int, form: str) -> tuple:
    """What a vector environment's ``step`` or ``reset`` returned: a tuple
    of ``items`` items (``form`` spells them), else ``EnvOutputError``."""
    if not (isinstance(value, tuple) and len(value) == items):
        found = (f"a {type(value).__name__} of {len(value)} items" if isinstance(value, (tuple, list))
                 else _shown(value, 60))
        raise EnvOutputError(None, f"returned {found}, not {form}")
    return value
