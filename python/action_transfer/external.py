"""Transfer with your own agent: a set from any value function.

The method needs only a state's greedy actions, so any agent with a
Q-function (a DQN, a table, a fitted model) can be the auxiliary solver.
:func:`transfer_from` takes that Q-function and the states to read it at and
returns the transferred :class:`ActionSet`, by the rule the library applies
to its own learned tables (``ActionSet::of_values`` in the Rust library);
:func:`rollouts` collects those states by running a policy. RTP's form for
function approximation, perturbed heads, is in
:mod:`action_transfer.perturbed`.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from typing import Any, Callable, Optional, Union

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import _checks, _core
from .api import action_space_of
from .wrappers import _labelled

__all__ = ["rollouts", "transfer_from"]

_TIES = ("index", "space")


def _batches(observations: Any) -> Iterator[Any]:
    """``observations`` as batches: one array-like or dict is one batch,
    any other iterable a sequence of them."""
    if observations is None:
        raise ValueError("observations: give the states to read q at (a batch, or an iterable of batches)")
    if hasattr(observations, "__array__") or isinstance(observations, dict):
        yield observations
        return
    if isinstance(observations, (str, bytes)) or not isinstance(observations, Iterable):
        raise ValueError(
            f"observations: expected a batch (an array) or an iterable of batches, found {type(observations).__name__}"
        )
    yield from observations


def _batch_length(batch: Any, i: int) -> int:
    """The number of observations in one batch."""
    if isinstance(batch, dict):
        if not batch:
            raise ValueError(f"observations: batch {i} is an empty dict")
        return _batch_length(next(iter(batch.values())), i)
    shape = np.shape(batch)
    if not shape:
        raise ValueError(
            f"observations: batch {i} is a single value, not a batch; give states as an array "
            f"(np.asarray(states)), one observation per row"
        )
    if shape[0] == 0:
        raise ValueError(f"observations: batch {i} is empty")
    return shape[0]


def _rows(value: Any, i: int, n: int, heads: Optional[int]) -> np.ndarray:
    """``q``'s answer for batch ``i`` as finite ``float64`` rows, checked."""
    try:
        q = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ValueError(f"q: batch {i}: expected an array of action values, found {type(value).__name__} ({e})") from None
    form = "(n, actions)" if heads is None else f"(n, {heads}, actions)"
    if q.ndim != (2 if heads is None else 3) or q.shape[0] != n or (heads is not None and q.shape[1] != heads):
        raise ValueError(f"q: batch {i} of {n} observations gave shape {q.shape}, expected {form}")
    if q.shape[-1] == 0:
        raise ValueError(f"q: batch {i} gave no actions")
    bad = ~np.isfinite(q)
    if bad.any():
        row = int(np.argwhere(bad)[0][0])
        raise ValueError(f"q: batch {i} has NaN or infinite values (row {row})")
    return q


def _space_of(space: Any, labels: Any, n: int) -> _core.ActionSpace:
    """The action space the set is over: ``space`` (an ``ActionSpace``, a
    ``Discrete``, an environment) or ``n`` plain actions named by ``labels``."""
    if isinstance(space, (gym.Env, gym.vector.VectorEnv)):
        found = action_space_of(space, labels)
    elif space is None or isinstance(space, (_core.ActionSpace, spaces.Discrete)):
        if isinstance(space, spaces.Discrete) and int(space.start) != 0:
            raise ValueError(f"space: expected a Discrete space starting at 0, found {space}")
        size = n if space is None else (len(space) if isinstance(space, _core.ActionSpace) else int(space.n))
        if size != n:
            raise _mismatch(size, n)
        declared = space if isinstance(space, _core.ActionSpace) else None
        found = _labelled(declared, None if labels is None else _checks.labels("labels", labels, n), n)
    else:
        raise ValueError(
            f"space: expected an ActionSpace, a Discrete space or an environment, found {type(space).__name__}"
        )
    if len(found) != n:
        raise _mismatch(len(found), n)
    return found


def _mismatch(space_n: int, n: int) -> ValueError:
    return ValueError(f"q: batch 0 gave {n} actions per row, the space has {space_n}")


def transfer_from(
    q: Union[Callable[[Any], Any], Any],
    observations: Any = None,
    method: str = "regular",
    tolerance: float = 0.0,
    labels: Any = None,
    space: Any = None,
    *,
    ties: Union[str, float] = "index",
    perturbation: Any = None,
) -> _core.ActionSet:
    """The transferred action set of a value function.

    Each state keeps its greedy action (``tolerance=0``) or every action
    whose value is within ``tolerance`` of the state's maximum; the set is
    the union of what the states keep, and an action's relevance is the
    share of states that keep it (normalised to sum to one). This is the
    rule the library's learned tables transfer by, so on a table it gives
    the set ``transfer`` gives.

    Args:
        q: The value function: a callable from one batch of observations
            to an ``(n, actions)`` array (numpy, or anything with
            ``__array__``, such as a torch tensor on the CPU), or an
            ``(n, actions)`` array of values, one row per state (then
            ``observations`` may be left out). With ``method="rtp"`` it
            gives ``(n, heads, actions)``: the unperturbed head first.
        observations: The states the set is taken over: one batch (an
            array whose first axis counts the observations, or a dict of
            such arrays) or an iterable of batches, such as
            :func:`rollouts` gives. Ignored when ``q`` is an array.
        method: ``"regular"`` (default) or ``"rtp"``: RTP's set from
            perturbed heads, the regular set and one set per perturbed head
            over the states outside its fixed regions, relevances averaged
            over all of them (the unperturbed first), as the library
            combines its perturbed tables. Needs ``perturbation``.
        tolerance: How far below a state's maximum an action may be and
            still be kept: 0 (default) keeps the greedy action alone. Not
            negative, finite.
        labels: Names of the actions, when ``space`` does not give them.
        space: The action space the set is over: an ``ActionSpace`` (its
            labels, groups and tie order), a ``Discrete(n)`` space, or an
            environment (:func:`action_space_of`). Default: as many plain
            actions as ``q`` gives, named by ``labels`` or ``"0"``,
            ``"1"``, ...
        ties: With ``tolerance=0``, which of several maximal actions a
            state keeps: ``"index"`` (default) the lowest index, exact
            comparison (numpy's ``argmax``; the library's learned tables);
            ``"space"`` the exact solver's rule, the first in ``space``'s
            tie order (lowest parameter, then group, then index) among the
            values within the solver's tie tolerance (1e-9) of the maximum;
            a number ``e >= 0``, the same rule with the values within ``e``
            tied (for values known only to ``e``: equivalent actions then
            give one action, the first, instead of whichever noise favours).
        perturbation: With ``method="rtp"``: the ``Perturbation`` the heads
            learned under (its ``fixed`` regions are left out of each
            head's set).

    Returns:
        ActionSet: the set, over ``space``; its provenance records the
        method (and for RTP, phi and the number of heads).

    Raises:
        ValueError: ``q`` gives the wrong shape, NaN or infinite values, or
            another number of actions than ``space`` (naming ``q`` and the
            batch); an empty batch or no batches; ``tolerance`` negative or
            not finite; an unknown ``method`` or ``ties``; ``method="rtp"``
            without ``perturbation``.

    Example:
        >>> import numpy as np, action_transfer as at
        >>> q = np.array([[1.0, 3.0, 2.9], [0.0, 0.0, 5.0]])
        >>> at.transfer_from(q).labels
        ['1', '2']
        >>> [round(r, 3) for r in at.transfer_from(q, tolerance=0.2).relevance]
        [0.333, 0.667]
    """
    if method not in ("regular", "rtp"):
        raise ValueError(f'method: expected "regular" or "rtp", found {method!r}')
    if isinstance(ties, str):
        if ties not in _TIES:
            raise ValueError(f'ties: expected "index", "space" or a number >= 0, found {ties!r}')
        within = 0.0 if ties == "index" else _core.tie_tolerance()
    else:
        within = _checks.number("ties", ties)
        if within < 0:
            raise ValueError(f'ties: expected "index", "space" or a number >= 0, found {ties!r}')
    tolerance = _checks.number("tolerance", tolerance)  # a finite number
    if tolerance < 0:
        raise ValueError(f"tolerance: expected a finite number >= 0, found {tolerance!r}")
    heads = None
    if method == "rtp":
        if perturbation is None:
            raise ValueError('perturbation: method="rtp" needs the Perturbation the heads learned under')
        heads = perturbation.heads + 1
    if callable(q):
        batches = []
        for i, b in enumerate(_batches(observations)):
            n = _batch_length(b, i)
            batches.append((b, _rows(q(b), i, n, heads)))
        if not batches:
            raise ValueError("observations: no batches")
    else:
        value = np.asarray(q) if hasattr(q, "__array__") or isinstance(q, (list, tuple)) else q
        n = np.shape(value)[0] if np.ndim(value) else 0
        if n == 0:
            raise ValueError("q: no rows (an empty array of values)")
        if heads is not None and observations is None:
            raise ValueError('observations: method="rtp" needs the states the rows are at, for the fixed regions')
        batches = [(observations, _rows(value, 0, n, heads))]
    n_actions = batches[0][1].shape[-1]
    for i, (_, rows) in enumerate(batches):
        if rows.shape[-1] != n_actions:
            raise ValueError(f"q: batch {i} gave {rows.shape[-1]} actions per row, batch 0 gave {n_actions}")
    found = _space_of(space, labels, n_actions)
    keep = "within" if tolerance > 0 else ("greedy" if ties == "index" else "space")

    def set_of(rows: np.ndarray) -> Optional[_core.ActionSet]:
        data = np.ascontiguousarray(rows, dtype="<f8")
        return _core.values_set(found, data.tobytes(), data.shape[0], keep, tolerance if keep == "within" else within)

    regular = set_of(np.concatenate([rows if heads is None else rows[:, 0] for _, rows in batches]))
    if heads is None:
        return regular
    # Each batch's fixed regions once, for every head.
    fixed = [perturbation.fixed(b) for b, _ in batches]
    trials = []
    for j in range(1, heads):
        rows = [r[~f[:, j - 1], j] for f, (_, r) in zip(fixed, batches)]
        trials.append(set_of(np.concatenate(rows)) if sum(len(r) for r in rows) else None)
    return _core.rtp_union(regular, [t for t in trials if t is not None], perturbation.phi, heads - 1)


def rollouts(
    env: gym.Env,
    policy: Union[Callable[[Any], Any], Any, None] = None,
    episodes: int = 10,
    seed: Optional[int] = 0,
    *,
    epsilon: float = 0.0,
    max_steps: Optional[int] = None,
) -> list[np.ndarray]:
    """The observations a policy meets in ``env``: one batch per episode.

    Every observation the policy acts in is recorded (the final one of an
    episode, where it no longer acts, is not). Give the result to
    :func:`transfer_from` as ``observations``.

    Args:
        env: A Gymnasium environment.
        policy: What acts: a callable from one observation to an action, an
            object with Stable-Baselines3's ``predict(obs,
            deterministic=True)`` (a model, an ``AuxiliarySolution``), or
            None for uniformly random actions.
        episodes: Episodes to run, at least 1. Default 10.
        seed: Seeds the first ``env.reset`` (later resets continue its
            stream) and the random actions. Default 0; None leaves both
            unseeded.
        epsilon: The probability of a uniformly random action instead of
            the policy's at each step (an exploratory form of it), in [0, 1].
            Default 0.
        max_steps: Stop an episode after this many steps (default: when the
            environment ends it).

    Returns:
        list of numpy arrays: episode ``i``'s observations stacked along a
        first axis (a dict observation gives a dict of stacked arrays).
    """
    env = _checks.env("env", env)
    episodes = _checks.count("episodes", episodes)
    epsilon = _checks.number("epsilon", epsilon)
    if not 0.0 <= epsilon <= 1.0:
        raise ValueError(f"epsilon: expected a probability in [0, 1], found {epsilon!r}")
    if max_steps is not None:
        max_steps = _checks.count("max_steps", max_steps)
    if policy is not None and not callable(policy) and not hasattr(policy, "predict"):
        raise ValueError(f"policy: expected a callable, an object with predict(), or None, found {type(policy).__name__}")
    rng = np.random.default_rng(seed)
    env.action_space.seed(None if seed is None else int(rng.integers(2**31)))

    def act(obs: Any) -> Any:
        if policy is None or (epsilon > 0 and rng.random() < epsilon):
            return env.action_space.sample()
        if hasattr(policy, "predict"):
            return policy.predict(obs, deterministic=True)[0]
        return policy(obs)

    out = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed if episode == 0 else None)
        seen = []
        done = False
        while not done and (max_steps is None or len(seen) < max_steps):
            seen.append(obs)
            obs, _, terminated, truncated, _ = env.step(act(obs))
            done = terminated or truncated
        if seen:
            out.append(_stacked(seen))
    return out


def _stacked(observations: list[Any]) -> Any:
    """One episode's observations as one batch."""
    if isinstance(observations[0], dict):
        return {k: np.stack([o[k] for o in observations]) for k in observations[0]}
    return np.stack([np.asarray(o) for o in observations])
