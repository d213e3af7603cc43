"""What a learning run learned: :class:`LearnedAgent`."""

from __future__ import annotations

import os
from typing import Any, Callable, Optional, Union

import numpy as np

from . import _core
from .solution import _Bad, _fail, _Kind, _list, _Meta, _object, _read_npz, _string, _ValuesPolicy

__all__ = ["LearnedAgent"]

#: The ``format`` of a saved agent's metadata.
FORMAT = "action-transfer learned agent"
#: The version of that format this package writes and reads.
VERSION = 1
#: The keys of the metadata.
_META_KEYS = ("format", "version", "package", "layout", "actions", "observation", "action_set", "space_groups",
              "space_actions")


class LearnedAgent(_ValuesPolicy):
    """The agent one run of :func:`learn` trained (``learn(...,
    keep_agents=True)`` gives one per run in ``Curves.agents``): the
    learner's values after its last episode, and their greedy policy, the
    one the run's last score is the score of.

    Its greedy action is the learner's own at every observation: the values
    are kept in the learner's layout and summed as it sums them (ties go to
    the lowest action), and an observation reaches them as it reached the
    learner (clipped into ``bounds``, given to the feature hook, or
    flattened, as ``learn`` was told).

    Attributes:
        action_set: The action set the run learned with, or None when it
            learned with all of the environment's actions.
        space: The environment's action space.
        actions: The action each column of :attr:`q` belongs to (indices
            into the environment's action space, ascending): the set's
            actions, or every action when the run learned over all of them
            or re-admitted the ones the set excludes (``readmit=``).
        layout: How :attr:`q` is laid out, as ``AuxiliarySolution.layout``.
        observation: How an observation reaches the values, as
            ``AuxiliarySolution.observation``.

    Args:
        values: The learned values (the compiled core's ``Values``).
        space: The environment's action space.
        action_set: The set the run learned with, or None.
        observation: How an observation reaches the values (as above).
        features: The feature hook ``f`` of ``features=(f, n, k)`` when the
            values are over features (else None).

    :func:`learn` and :meth:`load` make agents; the constructor is not meant
    to be called otherwise.

    Example:
        >>> import gymnasium as gym
        >>> import action_transfer as atx
        >>> env = gym.make("FrozenLake-v1", is_slippery=False)
        >>> curves = atx.learn(env, episodes=300, checkpoint_every=100, initial_q=1.0, keep_agents=True)
        >>> agent = curves.agents[0]
        >>> action, _ = agent.predict(env.reset(seed=0)[0])
        >>> agent.q_values(0).shape
        (4,)
        >>> import os, tempfile
        >>> path = os.path.join(tempfile.mkdtemp(), "agent.npz")
        >>> agent.save(path)
        >>> atx.LearnedAgent.load(path).greedy(0) == agent.greedy(0)
        True
    """

    def __init__(
        self,
        values: _core.Values,
        space: _core.ActionSpace,
        action_set: Optional[_core.ActionSet],
        observation: dict[str, Any],
        features: Optional[Callable[[Any], Any]] = None,
    ) -> None:
        self._bind(values, features, observation)
        self.space = space
        self.action_set = action_set

    def q_values(self, obs: Any) -> np.ndarray:
        """``Q(obs, a)`` for every action of the environment (``float64``,
        shape ``(n,)`` for ``n`` actions), computed as the learner computes
        it (in ``float32``, then widened). An action the run did not learn
        with (outside :attr:`action_set`, without re-admission) has
        ``-inf``: the agent never takes it.

        Args:
            obs: One observation of the environment (a state, or an array of
                the ``Box``'s shape), or a batch of them (then shape ``(n,
                actions)``).
        """
        if self._batched(obs):
            return np.stack([self.q_values(o) for o in np.asarray(obs)]).reshape(-1, len(self.space))
        out = np.full(len(self.space), -np.inf)
        out[self.actions] = np.asarray(self._values.row(self._point(obs)), dtype=np.float32)
        return out

    def save(self, path: Union[str, os.PathLike]) -> None:
        """Writes the agent to ``path`` (a numpy ``.npz`` file: the values
        as ``q``, everything else as JSON in ``meta``) with the library's
        atomic writer, as ``AuxiliarySolution.save`` writes: a complete file
        or none; a symbolic link is followed; a path that exists and is not
        a regular file is refused and left as it is; at most 1 GiB. A
        feature hook is code, and is not saved: :meth:`load` takes it again.

        Args:
            path: The file to write (replaced if it exists).

        Raises:
            ValueError: ``path`` is not a regular file, the agent's metadata
                is not of the shape :meth:`load` reads (the message names
                the field), its values are not finite (a run that diverged),
                or the file would be over the limit.
            OSError: the file cannot be written.
        """
        self._write(path)

    def _meta(self) -> tuple[dict[str, Any], Callable[[dict[str, Any]], Any], str, str]:
        bad = self._values.non_finite()
        if bad:
            raise ValueError(
                f"agent: {bad} of its learned values are not finite (NaN or infinite): the run diverged, and a "
                "saved agent holds finite values; lower the step size (alpha) or the initial value"
            )
        meta = {
            "format": FORMAT,
            "version": VERSION,
            "package": _core.__version__,
            "layout": self._values.layout(),
            "actions": self.actions.tolist(),
            "observation": self.observation,
            "action_set": None if self.action_set is None else self.action_set.to_json(),
            "space_groups": list(self.space.groups),
            "space_actions": [list(a) for a in self.space.actions],
        }
        return meta, _check, "agent", "observation"

    @classmethod
    def load(cls, path: Union[str, os.PathLike], features: Optional[Callable[[Any], Any]] = None) -> "LearnedAgent":
        """Reads an agent written by :meth:`save`. Its values, greedy
        policy and action set equal the saved ones exactly.

        The file is read and checked as ``AuxiliarySolution.load`` reads a
        solution (only a regular file, at most 1 GiB, every size checked
        before anything is allocated from it), and every field of the
        metadata is checked: its type, range, and agreement with the others
        (the actions in the action space and those of the action set, the
        layout with the values and with the observation form).

        Args:
            path: A file written by :meth:`save`.
            features: For an agent that learned over a feature hook
                (``learn(features=(f, n, k))``), the hook ``f`` again: a
                file holds no code. Without it the agent loads (``q``,
                ``action_set``), and ``greedy``, ``q_values`` and
                ``predict`` raise ``ValueError`` saying so. Ignored for
                other agents.

        Raises:
            ValueError: the file is not a saved agent, or is damaged (the
                message names the file and the field: ``agent.npz:
                meta.actions: action 9 is not in the space of 4
                actions``), or is not a regular file, or is over the limit;
                ``features`` is not a function.
            OSError: the file cannot be read (``FileNotFoundError`` for a
                missing one).
        """
        if features is not None and not callable(features):
            raise ValueError(f"features: expected the feature hook (a function), found {features!r}")
        name = os.fsdecode(os.fspath(path))
        return cls._from_bytes(_core.read_solution_file(name), name, features)

    @classmethod
    def _from_bytes(cls, data: bytes, name: str, features: Optional[Callable[[Any], Any]]) -> "LearnedAgent":
        meta, parts, q, offset = _read_npz(data, name, _AGENT)
        del data
        try:
            values = _core.Values.from_parts(meta["layout"], parts.actions, q, offset)
        except ValueError as e:
            raise ValueError(f"{name}: damaged {_AGENT.noun} ({e})") from None
        del q
        hook = features if meta["observation"]["kind"] == "features" else None
        return cls(values, parts.space, parts.action_set, meta["observation"], features=hook)

    def __repr__(self) -> str:
        learned = "all actions" if self.action_set is None else f"a set of {len(self.action_set)}"
        return (f"LearnedAgent({self.layout['kind']}, {len(self.actions)} of {len(self.space)} actions, "
                f"learned with {learned})")


class _AgentParts:
    """What an agent's metadata builds: the action space, the set, the
    actions of the values' columns."""

    def __init__(self, space: _core.ActionSpace, actions: list[int], action_set: Optional[_core.ActionSet]) -> None:
        self.space = space
        self.actions = actions
        self.action_set = action_set


def _check(meta: Any) -> _AgentParts:
    """Every field of an agent's metadata checked (but ``format`` and
    ``version``, which the reader checks first), with the checks of a
    solution's fields where they are the same fields; raises :class:`_Bad`.
    The values' columns are every action, or the action set's."""
    meta = _object(meta, "", _META_KEYS)
    _string(meta["package"], "package")
    space = _Meta._space(meta["space_groups"], meta["space_actions"])
    n = len(space)
    actions = _Meta._actions(meta["actions"], n)
    _Meta._values_form(meta["layout"], meta["observation"], len(actions))
    action_set = None if meta["action_set"] is None else _Meta._set(meta["action_set"], "action_set", space)
    every = list(range(n))
    if action_set is None:
        if actions != every:
            _fail("actions", f"an agent that learned with every action has all {n} in order, found "
                  f"{_shown_actions(actions)}")
    elif actions != every and actions != list(action_set.actions):
        _fail("actions", f"expected the action set's {len(action_set)} actions or all {n}, in order, found "
              f"{_shown_actions(actions)}")
    return _AgentParts(space, actions, action_set)


def _shown_actions(actions: list[int]) -> str:
    """A list of actions, for a message: at most eight of them shown."""
    _list(actions, "actions")
    shown = ", ".join(str(a) for a in actions[:8])
    return f"[{shown}{', ...' if len(actions) > 8 else ''}] ({len(actions)} actions)"


#: What :meth:`LearnedAgent.load` reads.
_AGENT = _Kind(FORMAT, VERSION, "learned agent", "agent", _check)


def _agents_of(
    d: dict[str, Any],
    space: _core.ActionSpace,
    action_set: Optional[_core.ActionSet],
    observation: dict[str, Any],
    features: Optional[Callable[[Any], Any]] = None,
) -> Optional[list[LearnedAgent]]:
    """The agents of the core's ``learn`` result ``d`` (its ``agents``, one
    ``Values`` per run, or None when they were not kept), each with how an
    observation reached the learner (``observation``, the feature hook)."""
    values = d.get("agents")
    if values is None:
        return None
    return [LearnedAgent(v, space, action_set, observation, features) for v in values]
