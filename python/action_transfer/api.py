"""``transfer`` and ``learn`` on any Gymnasium environment with a
``Discrete`` action space."""

from __future__ import annotations

import copy
import os
import warnings
from dataclasses import dataclass
from typing import Any, Callable, NamedTuple, Optional, Sequence, Union

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import _checks, _core, _feedback, _vector
from .envs import _GridEnvBase
from .agent import LearnedAgent, _agents_of
from .solution import AuxiliarySolution
from .wrappers import _declared_space

__all__ = ["Curves", "action_space_of", "learn", "solve_auxiliary", "transfer"]


def _builtin(env: gym.Env, builtin: Optional[bool]) -> Optional[_core.World]:
    """The Rust world behind ``env`` when the calls can run without any
    Python callback: ``env.unwrapped`` is a grid world and no wrapper changes
    its action space."""
    core = env.unwrapped if isinstance(env.unwrapped, _GridEnvBase) else None
    usable = core is not None and env.action_space == core.action_space
    if builtin and not usable:
        raise ValueError("builtin: env is not an action_transfer grid world with its own action space")
    if builtin is False or not usable:
        return None
    return core.core  # type: ignore[union-attr]


def _action_count(env: gym.Env) -> int:
    return _action_count_of("env", env)


def _action_count_of(name: str, env: gym.Env) -> int:
    """The ``n`` of the ``Discrete(n)`` action space (starting at 0) of the
    environment ``env``, ``name`` in messages."""
    _checks.env(name, env)
    space = env.action_space
    if not isinstance(space, spaces.Discrete):
        raise ValueError(
            f"{name}: the action space must be Discrete(n), found {space} "
            "(wrap a one-dimensional Box with action_transfer.DiscretizedActions)"
        )
    if int(space.start) != 0:
        raise ValueError(f"{name}: the action space must start at 0, found {space}")
    return int(space.n)


def action_space_of(env: gym.Env, labels: Any = None) -> _core.ActionSpace:
    """The structured action space of ``env``.

    An environment (or any wrapper of it) declares the structure of its
    ``Discrete(n)`` actions in an attribute ``action_transfer_space``: an
    ``ActionSpace`` of ``n`` actions, each with a label, a group and an
    optional real parameter. The grid worlds, ``DiscretizedActions`` and
    ``ActionSubset`` declare theirs; any environment can. Otherwise the
    labels are the names the environment gives its actions (see "Action
    names" in the Python guide), each action its own group.

    Args:
        env: A Gymnasium environment with a ``Discrete(n)`` action space
            starting at 0 (wrappers included).
        labels: None (default), or ``n`` distinct non-empty strings to label
            the actions with: they replace a declared space's labels (its
            groups and parameters kept) or the environment's own names.

    Returns:
        ActionSpace: the ``action_transfer_space`` that ``env`` or one of its
        wrappers declares (found with ``env.get_wrapper_attr``), if it has
        ``n`` actions, relabelled with ``labels`` if given; else ``n``
        actions labelled, in this order, by ``labels``, by
        ``env.unwrapped.actions`` (an ``Enum`` class such as MiniGrid's
        ``Actions``, or a sequence of ``Enum`` members or strings such as
        NLE's and MiniHack's; member names, or ``Class.name`` for every
        action when the names repeat), by
        ``env.unwrapped.get_action_meanings()`` (ALE), else ``"0"``,
        ``"1"``, ... The environment's own names are read only when no
        wrapper changed its action space.

    Raises:
        ValueError: ``env`` is not a Gymnasium environment, or its action
            space is not ``Discrete(n)`` starting at 0; ``labels`` are not
            ``n`` distinct non-empty strings (``labels: 120 names for
            Discrete(121)``); the names the environment gives repeat or are
            not ``n`` (``env: its action names repeat: 'N' is action 0 and
            action 8 (from env.unwrapped.actions)``).
    """
    return _declared_space(env, _action_count(env), labels)


class _Features(NamedTuple):
    """A feature hook, checked: ``hook(observation)`` gives ``active``
    feature indices in ``range(n)``."""

    hook: Callable[[Any], Any]
    n: int
    active: int


def _features(value: Any, tiles_per_dim: Any, state_tilings: Any, defaults: tuple[Any, int]) -> Optional[_Features]:
    """``features = (f, n, k)`` checked (None stays None). The tile coding's
    settings have no effect beside a hook, so one that is not at its
    default (``defaults``: ``tiles_per_dim``'s, ``state_tilings``') is an
    error rather than silently ignored."""
    if value is None:
        return None
    try:
        hook, n, active = value
    except (TypeError, ValueError):
        raise ValueError(
            "features: expected (f, n, k): a function from an observation to k feature indices in range(n), "
            f"the number of features n and the number of active ones k; found {value!r}"
        ) from None
    if not callable(hook):
        raise ValueError(f"features: the first item must be a function of an observation, found {hook!r}")
    n, active = _checks.count("features: n", n), _checks.count("features: k", active)
    # The library's limits on a feature table (indices are 32-bit; at most
    # 64 active, as tilings), with its message, checked before anything is
    # built from them.
    for name, value, top in (("n_features", n, 2**32 - 1), ("active_features", active, 64)):
        if value > top:
            raise ValueError(f"features: {name}: must be 1 to {top}, found {value}")
    for name, given, default in (("tiles_per_dim", tiles_per_dim, defaults[0]), ("state_tilings", state_tilings, defaults[1])):
        if not (isinstance(given, (int, np.integer)) and not isinstance(given, bool) and given == default):
            raise ValueError(
                f"{name}: has no effect with features= (the hook's indices replace the tile coding); "
                f"leave it at its default {default}, found {given!r}"
            )
    return _Features(hook, n, active)


def _observations_of(space: spaces.Space, tiles_per_dim: Any = None,
                     features: Optional[_Features] = None) -> dict[str, Any]:
    """``space`` as the Rust core takes it (``n_states``, a one-dimensional
    ``Box``'s ``low`` and ``high`` with ``tiles_per_dim`` per dimension, or
    ``features = (n, k)`` when a hook computes the observations)."""
    if features is not None:
        return {"features": (features.n, features.active)}
    if isinstance(space, spaces.Discrete):
        if int(space.start) != 0:
            raise ValueError(f"env: a Discrete observation space must start at 0, found {space}")
        return {"n_states": int(space.n)}
    if isinstance(space, spaces.Box) and len(space.shape) == 1:
        dim = int(space.shape[0])
        return {
            "low": [float(v) for v in space.low],
            "high": [float(v) for v in space.high],
            "tiles_per_dim": _tiles("tiles_per_dim", 8 if tiles_per_dim is None else tiles_per_dim, dim),
        }
    raise ValueError(
        f"env: the observation space must be Discrete(n) or a Box, found {space}; flatten a Dict or Tuple "
        "observation with gymnasium.wrappers.FlattenObservation, and give an image as features "
        "(e.g. a small Box of numbers computed by a gymnasium.wrappers.TransformObservation), or "
        "give features=(f, n, k), a function from an observation to k active feature indices"
    )


def _tiles(name: str, value: Any, dim: int) -> list[int]:
    """``tiles_per_dim`` as one count per dimension: a number for every
    dimension, or a list of ``dim`` counts."""
    if isinstance(value, (list, tuple, np.ndarray)):
        counts = [_checks.count(f"{name}[{i}]", v) for i, v in enumerate(value)]
        if len(counts) != dim:
            raise ValueError(f"{name}: {len(counts)} numbers for a Box of {dim} dimensions")
        return counts
    return [_checks.count(name, value)] * dim


def _clip_box(space: spaces.Space, bounds: Any) -> spaces.Box:
    """``bounds = (low, high)`` (numbers, or arrays of the observation's
    shape) checked against ``space``, as the ``Box`` observations are
    clipped into."""
    low, high = _bound_arrays(space, bounds)
    return spaces.Box(low.astype(space.dtype), high.astype(space.dtype), dtype=space.dtype)


def _bound_arrays(space: spaces.Space, bounds: Any) -> tuple[np.ndarray, np.ndarray]:
    """``bounds = (low, high)`` checked against ``space``: ``low`` and
    ``high`` as ``float64`` arrays of the observation's shape."""
    if not isinstance(space, spaces.Box):
        raise ValueError(f"bounds: only a Box observation space has bounds, found {space}")

    def bound(x: Any) -> np.ndarray:
        a = np.asarray(x)
        if a.dtype.kind not in "fiu":
            raise TypeError("not numbers")
        return np.broadcast_to(a.astype(np.float64), space.shape)

    try:
        if not isinstance(bounds, (tuple, list)):
            raise TypeError("not a pair")
        low, high = bounds
        low, high = bound(low), bound(high)
    except (TypeError, ValueError):
        raise ValueError(
            f"bounds: expected (low, high), each a number or an array of shape {space.shape}, found {bounds!r}"
        ) from None
    if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(low < high)):
        raise ValueError(f"bounds: need finite low < high in every dimension, found {bounds!r}")
    return low, high


def _observed(env: gym.Env, bounds: Any, features: Optional[_Features] = None) -> gym.Env:
    """``env`` as the learner observes it (:class:`_Observed`): with ``bounds
    = (low, high)``, observations clipped into ``Box(low, high)``
    (:func:`_clip_box`); then either turned into feature indices by the hook
    of ``features``, or, for a ``Box`` of more than one dimension, flattened
    (as Gymnasium's ``FlattenObservation`` flattens). ``env`` itself when
    there is nothing to do: the core reads a ``Discrete`` index or a
    one-dimensional ``Box``'s numbers as they are, and checks them."""
    space = env.observation_space
    clip = None if bounds is None else _clip_box(space, bounds)
    clipped = space if clip is None else clip
    flat = None
    if features is not None:
        observed: spaces.Space = spaces.MultiDiscrete(np.full(features.active, features.n))
    elif isinstance(space, spaces.Box) and len(space.shape) != 1:
        flat, observed = clipped, spaces.flatten_space(clipped)
    elif clip is None:
        return env
    else:
        observed = clip
    box = space if isinstance(space, spaces.Box) else None
    return _Observed(env, box, clip, None if features is None else features.hook, flat, observed)


class _Observed(gym.Wrapper):
    """An environment's observations as the learner takes them (see
    :func:`_observed`): an observation of a ``Box`` ``box`` is checked to
    be of its shape, as ``Box.contains`` checks it
    (:func:`_checks.box_observation`: a ``(3, 2)`` array for a ``Box`` of
    ``(2, 3)`` is refused, not flattened), then clipped into ``clip``, then
    given to ``hook`` or flattened as a point of ``flat``. What ``reset`` or
    ``step`` returned is passed on as it is when it is not the tuple it
    should be, for the core to refuse with the call."""

    def __init__(self, env: gym.Env, box: Optional[spaces.Box], clip: Optional[spaces.Box],
                 hook: Optional[Callable[[Any], Any]], flat: Optional[spaces.Box], observed: spaces.Space) -> None:
        super().__init__(env)
        self._box, self._clip, self._hook, self._flat = box, clip, hook, flat
        self.observation_space = observed

    def _observation(self, observation: Any) -> Any:
        if self._box is not None:
            _checks.box_observation(self._box, observation)
        if self._clip is not None:
            observation = np.clip(observation, self._clip.low, self._clip.high)
        if self._hook is not None:
            return self._hook(observation)
        if self._flat is not None:
            return spaces.flatten(self._flat, observation)
        return observation

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict[str, Any]] = None) -> Any:
        out = self.env.reset(seed=seed, options=options)
        if isinstance(out, tuple) and len(out) == 2:
            return self._observation(out[0]), out[1]
        return out

    def step(self, action: Any) -> Any:
        out = self.env.step(action)
        if isinstance(out, tuple) and len(out) == 5:
            return (self._observation(out[0]), *out[1:])
        return out


def transfer(
    env: Union[gym.Env, Sequence[gym.Env]],
    method: str = "rtp",
    phi: float = 0.1,
    trials: int = 10,
    episodes: Optional[int] = None,
    seed: Optional[int] = 1,
    *,
    solver: str = "q-learning",
    gamma: float = 0.99,
    value_range: Optional[tuple[float, float]] = None,
    max_episode_steps: int = 1000,
    initial_q: float = 0.0,
    tiles_per_dim: Any = 8,
    state_tilings: int = 1,
    region_cells: int = 10,
    relevance_samples: int = 1000,
    bounds: Any = None,
    features: Optional[tuple[Callable[[Any], Any], int, int]] = None,
    polynomial_degree: Optional[int] = None,
    builtin: Optional[bool] = None,
    total_timesteps: Optional[int] = None,
    progress_bar: bool = False,
    callback: Optional[Callable[[dict[str, Any]], Any]] = None,
    memory_limit: Any = None,
    labels: Any = None,
) -> _core.ActionSet:
    """Learns ``env`` as the auxiliary task and returns its transferred action set.

    ``method="regular"`` keeps the learned greedy policy's actions; ``"rtp"``
    adds those of ``trials`` randomly perturbed tasks (each holding a fraction
    ``phi`` of the states at random values) learned inside the same run from
    the same transitions. The auxiliary learner is annealed Q-learning over
    all actions (step size 0.5 -> 0.005, exploration 0.5 -> 0.05 over
    ``episodes`` episodes, or over ``total_timesteps`` steps).
    :func:`solve_auxiliary` runs the same learner and returns everything it
    learned (values, greedy policy, both sets, its learning curve); this is
    the one-call form that returns the set.

    On a built-in grid world (``gymnasium.make("action_transfer/GridWorld-v0",
    ...)``) everything runs in Rust and gives exactly what ``atx transfer MAP
    --method M --solver S --phi --trials --episodes --seed`` gives; the
    keyword arguments from ``gamma`` to ``bounds`` are for Python
    environments and are ignored there. On any other environment
    (``Discrete`` actions; ``Discrete`` or bounded ``Box`` observations, of
    any shape: a ``Box`` of several dimensions is flattened; ``bounds``
    bounds an unbounded one) the Rust learner steps ``env`` through
    ``env.reset`` / ``env.step``: ``Q`` is a table for ``Discrete``
    observations and tile coding over a ``Box``, where RTP holds cells of a
    grid fixed. Relevance is counted over the observations the run acted in.

    Given a list (or tuple) of environments, each is learned as its own
    auxiliary task, one run after another with the same arguments and seed
    (each run exactly the set ``transfer(env_i, ...)`` gives, as ``atx
    transfer A B`` learns each task from the same master seed), and the set
    is the union of their sets with relevances averaged
    (``ActionSet.union``). Its provenance names the ``sources`` (each
    environment's ``env.spec.id``, else its class name; ``NAME[i]``, with
    its position in the list, when names repeat); each run's warnings are
    issued as :class:`TransferWarning` starting with its source's name, and
    the set's ``diagnostics`` are ``{"sources": {name: that run's
    diagnostics}, "warnings": [...]}`` (see "Several auxiliary tasks" in
    the Python guide). The environments must have the same actions (count,
    labels, groups and parameters).

    Args:
        env: The auxiliary task: a Gymnasium environment with a
            ``Discrete(n)`` action space, or a Gymnasium vector environment
            of such copies (stepped in batches; see "Vector environments"
            in the Python guide); or a non-empty list or tuple of them,
            several auxiliary tasks over the same actions.
        method: ``"rtp"`` (default) or ``"regular"``.
        phi: RTP's probability that a state (or region) is held fixed, in
            [0, 1]. Default 0.1.
        trials: RTP's number of perturbed tasks, at least 1. Default 10.
        episodes: Auxiliary episodes to learn, at least 1. Default: 1,000,000
            on a built-in world; on a Python environment, whose episode
            length is unknown, there is no default: give ``episodes`` or
            ``total_timesteps``.
        seed: Master seed, an integer from 0 to 2**64 - 1: the same seed
            gives the same set. None draws one from the operating system's
            entropy; the seed used is the set's ``seed`` (and ``"seed"`` in
            its JSON document). Default 1.
        solver: ``"q-learning"`` (default) or, on the discrete built-in
            world only, ``"exact"`` (value iteration).
        gamma: Discount factor for a Python environment. Default 0.99.
        value_range: ``(v_min, v_max)``, two finite numbers with ``v_min <=
            v_max``, for RTP's fixed values, or None (default) for the range
            of rewards observed so far divided by ``1 - gamma``.
        max_episode_steps: A step cap per episode, besides the environment's
            own time limit. Default 1000.
        initial_q: The initial value of every ``Q`` (make it optimistic).
            Default 0.
        tiles_per_dim: Tiles per dimension of each tiling over a ``Box``
            observation: one count for every dimension, or a list with one
            per dimension (of the flattened observation). Default 8.
        state_tilings: Offset tilings over a ``Box`` observation, 1 to 64.
            Default 1: one tiling is an averager, under which Q-learning and
            RTP's off-policy perturbed tables provably stay within the range
            of their targets; with several, RTP clips the perturbed tables'
            targets into ``[v_min, v_max]``, which they could otherwise
            leave (see "Observations" in the Python guide).
        region_cells: Cells per dimension of the grid of regions RTP holds
            fixed over a ``Box``. Default 10.
        relevance_samples: Size of the reservoir of observations over which
            relevance is counted for a ``Box``. Default 1000.
        bounds: None (default), or ``(low, high)`` for a ``Box`` observation
            space whose own bounds are infinite or too wide (CartPole's
            velocities): each a number or an array of the observation's
            shape, finite, ``low < high``. Observations are clipped into
            ``Box(low, high)`` (Gymnasium's ``TransformObservation``), which
            the tiles and RTP's regions then cover.
        features: None (default), or ``(f, n, k)``: the learner's own
            features, for observations tile coding does not suit (a
            ``Dict``, an image, a state you already code yourself). ``f(obs)``
            takes an observation as ``env`` gives it (clipped with
            ``bounds``) and returns ``k`` feature indices in ``range(n)``,
            1 <= k <= 64 (a list or an integer array; an index may repeat).
            ``Q(obs, a)`` is the sum of ``k`` learned weights, one per index,
            as tiles3's ``k`` tilings give it, so Sutton's ``tiles3``
            indices fit as they are. RTP holds fixed the observations whose
            first index is in its fixed set: make the first index name a
            region of the state space (tiles3's first tiling does). Give
            ``tiles_per_dim`` and ``state_tilings`` at their defaults: they
            have no effect here. See "Your own features" in the Python
            guide.
        polynomial_degree: None (default: the auxiliary learner is tabular
            over the actions), or 1 to 8: ``Q`` over each group of actions
            sharing a parameter is a polynomial of this degree in the
            parameter (``atx transfer --set learner.polynomial_degree=D``);
            needs actions with a parameter (a structured action space). See
            "Polynomial coding" in the Python guide.
        builtin: None (default) to run in Rust when ``env`` is a built-in
            grid world; True to require that; False to step ``env`` through
            the callback even then.
        total_timesteps: A budget in environment steps instead of
            ``episodes`` (give one, not both), 1 to 10**9: the run ends at
            the first episode boundary at or after it, and the annealed step
            size and exploration run over the steps (an episode that starts
            after ``s`` steps uses the values at ``s / total_timesteps`` of
            the way). The sets' provenance records it with the episodes the
            run took. Default None.
        progress_bar: True to draw a progress line on stderr (episodes, or
            steps with ``total_timesteps``; tqdm's when tqdm is installed),
            updated about every 0.1 s. It changes no result. Default False.
        callback: None (default), or a function called as the auxiliary run
            starts (on a Python environment at its first step; on a built-in
            world within 50 ms, if the run lasts that long) and then about
            every 0.1 s, with a dict of ``steps`` (environment steps so far),
            ``episodes`` (episodes started), ``elapsed`` (seconds) and
            ``run`` (0). If it returns ``False`` (Stable-Baselines3's
            convention; None or True go on) the run stops within one episode
            and ``transfer`` raises ``RuntimeError`` (an auxiliary run cut
            short has no set to give); an exception it raises propagates.
            A callback that never returns False changes no result.
        memory_limit: The most memory the run may take (its tables, RTP's
            perturbed copies and fixed sets), estimated from the sizes
            before anything is allocated: a number of bytes or a size with
            a binary unit such as ``"8GiB"``. Default None: 4 GiB. A run
            estimated to need more raises ``ValueError`` (``memory_limit:
            the auxiliary run needs about ...; the limit is 4 GiB``); it
            changes no result.
        labels: None (default), or ``n`` distinct non-empty strings, the
            actions' labels in the set (see :func:`action_space_of`). On a
            built-in grid world it makes the run take the callback path, as
            ``features`` does (``builtin=True`` with it is an error).

    Returns:
        ActionSet: the transferred actions (indices into ``env``'s action
        space) with their relevance; ``to_json()`` gives ``atx transfer``'s
        file. A learned set carries ``diagnostics`` (the run's curve, steps,
        coverage and warnings), and its warnings are issued as
        :class:`TransferWarning`.

    Raises:
        ValueError: a bad argument; the message starts with its name
            (``phi: must be in [0, 1], found 1.5``), or with ``env`` for
            something that is not a Gymnasium environment, an unsupported
            action or observation space, or an observation or reward that
            ``env`` returned and the learner cannot take (see "Bad
            observations and rewards" in the Python guide).
        RuntimeError: the library failed during the run (its message).
        KeyboardInterrupt: Ctrl-C; the run stops within one episode.
        Exception: whatever ``env.reset`` or ``env.step`` (or ``callback``)
            raised, unchanged, with its traceback.
    """
    several = isinstance(env, (list, tuple))
    if method not in ("rtp", "regular"):
        if not several:
            _checks.env("env", env)
        raise ValueError(f'method: expected "regular" or "rtp", found {method!r}')
    hook = _features(features, tiles_per_dim, state_tilings, (8, 1))

    def one(env: Any, seed: Any) -> _core.ActionSet:
        solution, _ = _solve(env, method, phi, trials, episodes, seed, solver, gamma, value_range, max_episode_steps,
                             initial_q, tiles_per_dim, state_tilings, region_cells, relevance_samples, bounds, hook,
                             polynomial_degree, builtin, total_timesteps, progress_bar, callback, "transfer",
                             memory_limit, labels)
        return solution.rtp if method == "rtp" else solution.regular

    if not several:
        return _warned(one(env, seed), stacklevel=3)
    envs = list(env)
    names = _sources(envs, labels)
    seed = _checks.seed("seed", seed)
    sets = []
    for i, (source, each) in enumerate(zip(names, envs)):
        try:
            result = one(each, seed)
        except ValueError as e:
            # The run's message names "env"; here it is one of several.
            text = str(e)
            if not text.startswith("env:"):
                raise
            raise ValueError(f"env[{i}]:{text[len('env:'):]}") from None
        _warned(result, stacklevel=3, source=source)
        sets.append(result)
    return _core.ActionSet.union(sets, names)


def _source_name(env: Any) -> str:
    """The name of an auxiliary environment in a union's provenance: its
    ``spec.id``, else its (unwrapped) class name."""
    spec = getattr(env, "spec", None)
    if spec is not None and getattr(spec, "id", None):
        return str(spec.id)
    return type(getattr(env, "unwrapped", env)).__name__


def _sources(envs: list[Any], labels: Any) -> list[str]:
    """The names of several auxiliary environments (``NAME[i]`` for a name
    that repeats), each checked to be an environment with the first one's
    actions, before any is learned."""
    if not envs:
        raise ValueError("env: an empty list; give one environment or a list of several")
    spaces_ = []
    for i, env in enumerate(envs):
        name = f"env[{i}]"
        if _vector.is_vector(env):
            space = _vector.action_space_of(env, labels, name)
        else:
            _checks.env(name, env)
            space = _declared_space(env, _action_count_of(name, env), labels, name)
        if spaces_:
            where = _checks.difference(space, spaces_[0])
            if where is not None:
                raise ValueError(f"{name}: its actions differ from env[0]'s{where}")
        spaces_.append(space)
    names = [_source_name(env) for env in envs]
    return [f"{n}[{i}]" if names.count(n) > 1 else n for i, n in enumerate(names)]


def _solve(
    env: gym.Env,
    method: str,
    phi: Any,
    trials: Any,
    episodes: Any,
    seed: Any,
    solver: str,
    gamma: Any,
    value_range: Any,
    max_episode_steps: Any,
    initial_q: Any,
    tiles_per_dim: Any,
    state_tilings: Any,
    region_cells: Any,
    relevance_samples: Any,
    bounds: Any,
    features: Optional[_Features],
    polynomial_degree: Any,
    builtin: Optional[bool],
    total_timesteps: Any,
    progress_bar: bool,
    callback: Any,
    caller: str,
    memory_limit: Any = None,
    labels: Any = None,
) -> tuple[_core.Solution, dict[str, Any]]:
    """The auxiliary run behind ``transfer`` and ``solve_auxiliary``: the
    core's solution, and how observations reach the learner (``kind``,
    ``shape`` and, with ``bounds``, the clipping box)."""
    vector = _vector.is_vector(env)
    if not vector:
        _checks.env("env", env)
    phi = _checks.number("phi", phi)
    if not 0.0 <= phi <= 1.0:
        raise ValueError(f"phi: must be in [0, 1], found {phi}")
    trials = _checks.count("trials", trials)
    seed = _checks.seed("seed", seed)
    if polynomial_degree is not None:
        polynomial_degree = _checks.count("polynomial_degree", polynomial_degree)
    core = _core_of(env, vector, features, builtin, labels)
    episodes, total_timesteps = _feedback.budget(episodes, total_timesteps, 1_000_000 if core is not None else None)
    feedback = _feedback.Feedback(progress_bar, callback, episodes, total_timesteps, 1, caller)
    if core is not None:
        observed = _observation_form(env.observation_space, None, None)
        try:
            result = _core.solve_builtin(core, method, phi, trials, episodes, seed, solver=solver,
                                         total_timesteps=total_timesteps, polynomial_degree=polynomial_degree,
                                         hook=feedback.hook, memory_limit=memory_limit)
        except BaseException:
            feedback.close()
            raise
        feedback.close(*_totals(result))
        return result, observed
    if solver != "q-learning":
        raise ValueError(f'solver: a Python environment has no model; only "q-learning" works, found {solver!r}')
    if vector:
        space = _vector.action_space_of(env, labels)
        target, flat, observed = _vector_feed(env, bounds, features)
        copies: Optional[int] = target.n
    else:
        space = action_space_of(env, labels)
        form_space = env.observation_space
        env = _observed(env, bounds, features)
        observed = _observation_form(form_space, bounds, features)
        target, flat, copies = env, env.observation_space, None
    if value_range is not None:
        value_range = _checks.pair("value_range", value_range)
    try:
        result = _core.solve_callback(
            target,
            space,
            method,
            phi,
            trials,
            episodes,
            seed,
            _checks.number("gamma", gamma),
            value_range=value_range,
            max_episode_steps=_checks.count("max_episode_steps", max_episode_steps),
            initial_q=_checks.number("initial_q", initial_q),
            state_tilings=_checks.count("state_tilings", state_tilings),
            region_cells=_checks.count("region_cells", region_cells),
            relevance_samples=_checks.count("relevance_samples", relevance_samples),
            total_timesteps=total_timesteps,
            polynomial_degree=polynomial_degree,
            copies=copies,
            hook=feedback.hook,
            memory_limit=memory_limit,
            **_observations_of(flat, tiles_per_dim, features),
        )
    except BaseException:
        feedback.close()
        raise
    feedback.close(*_totals(result))
    return result, observed


def _core_of(env: Any, vector: bool, features: Optional[_Features], builtin: Optional[bool],
             labels: Any = None) -> Optional[_core.World]:
    """The built-in world that runs ``env`` in Rust, or None for the
    callback path (a vector environment, a feature hook, or labels of the
    caller's, which the world's own actions do not have, always take
    it)."""
    if vector and builtin:
        raise ValueError("builtin: a vector environment is stepped through the callback")
    if features is not None and builtin:
        raise ValueError("builtin: a feature hook is called on the callback path; a built-in world has its own coding")
    if labels is not None and builtin:
        raise ValueError("builtin: labels= relabels the actions on the callback path; a built-in world has its own labels")
    return None if vector or features is not None or labels is not None else _builtin(env, builtin)


def _bounds(space: spaces.Space, bounds: Any) -> Any:
    """``bounds`` checked against ``space`` as :func:`_observed` checks
    them, as numpy arrays of the space's shape (None stays None)."""
    if bounds is None:
        return None
    box = _clip_box(space, bounds)
    return box.low, box.high


def _vector_feed(
    env: gym.vector.VectorEnv, bounds: Any, features: Optional[_Features] = None
) -> tuple[_vector.Feed, spaces.Space, dict[str, Any]]:
    """A vector environment as the core steps it: its feed (observations
    clipped with ``bounds``, then flattened or given to the feature hook),
    one copy's observation space as the learner then sees it, and the
    observation form (as :func:`_observation_form` gives it)."""
    space = env.single_observation_space
    observed = _observation_form(space, _bounds(space, bounds), features)
    form = observed.get("input", observed)
    clip = None if "clip" not in form else (np.asarray(form["clip"][0]), np.asarray(form["clip"][1]))
    hook = None if features is None else features.hook
    return _vector.Feed(env, clip, hook), _flat_space(space, clip), observed


def _flat_space(space: spaces.Space, clip: Optional[tuple[np.ndarray, np.ndarray]]) -> spaces.Space:
    """``space`` as the learner sees it: a ``Box`` flattened, and bounded by
    ``clip`` when given."""
    if not isinstance(space, spaces.Box):
        return space
    if clip is not None:
        return spaces.Box(clip[0].astype(np.float64), clip[1].astype(np.float64), dtype=np.float64)
    return spaces.Box(space.low.reshape(-1), space.high.reshape(-1), dtype=space.dtype)


def _totals(solution: _core.Solution) -> tuple[Optional[int], Optional[int]]:
    """The steps and episodes a learned run took (None for an exact solution)."""
    diagnostics = solution.regular.diagnostics or {}
    return diagnostics.get("steps"), diagnostics.get("episodes")


def _observation_form(space: spaces.Space, bounds: Any, features: Optional[_Features]) -> dict[str, Any]:
    """How an observation of ``space`` reaches the learner: a state index,
    the numbers of a ``Box`` flattened and, with ``bounds``, clipped (the
    same as :func:`_observed` does to the environment), or with a hook its
    feature indices, ``{"kind": "features", "n_features", "active",
    "input"}`` (``input`` the form of what the hook is given)."""
    if features is not None:
        return {"kind": "features", "n_features": features.n, "active": features.active,
                "input": _observation_form(space, bounds, None)}
    if isinstance(space, spaces.Discrete):
        return {"kind": "discrete", "start": int(space.start), "n": int(space.n)}
    if not isinstance(space, spaces.Box):
        return {"kind": "other"}
    form: dict[str, Any] = {"kind": "box", "shape": [int(d) for d in space.shape]}
    if bounds is not None:
        low, high = bounds
        form["clip"] = [np.broadcast_to(np.asarray(b, dtype=np.float64), space.shape).reshape(-1).tolist()
                        for b in (low, high)]
    return form


def solve_auxiliary(
    env: gym.Env,
    phi: float = 0.1,
    trials: int = 10,
    episodes: Optional[int] = None,
    seed: Optional[int] = 1,
    *,
    rtp: bool = True,
    gamma: float = 0.99,
    value_range: Optional[tuple[float, float]] = None,
    max_episode_steps: int = 1000,
    initial_q: float = 0.0,
    tiles_per_dim: Any = 8,
    state_tilings: int = 1,
    region_cells: int = 10,
    relevance_samples: int = 1000,
    bounds: Any = None,
    features: Optional[tuple[Callable[[Any], Any], int, int]] = None,
    polynomial_degree: Optional[int] = None,
    builtin: Optional[bool] = None,
    total_timesteps: Optional[int] = None,
    progress_bar: bool = False,
    callback: Optional[Callable[[dict[str, Any]], Any]] = None,
    memory_limit: Any = None,
    labels: Any = None,
) -> AuxiliarySolution:
    """Learns ``env`` as the auxiliary task and returns everything it learned.

    The run is exactly ``transfer``'s with the same arguments (``rtp=True``
    is ``method="rtp"``, ``rtp=False`` is ``method="regular"``): the same
    learner, random streams and sets, so ``solve_auxiliary(env,
    ...).set == transfer(env, ...)``. What comes back besides the set is the
    learned ``Q`` (``.q``, ``.q_values(obs)``), its greedy policy
    (``.greedy(obs)``, and ``.predict(obs)`` in Stable-Baselines3's
    convention), both sets (``.regular``, and ``.rtp``, whose perturbed
    tables learn from the same transitions), the learning curve
    (``.curve``) and the diagnostics with their warnings; ``.save(path)``
    and ``AuxiliarySolution.load(path)`` keep it.

    Args:
        env: The auxiliary task: a Gymnasium environment with a
            ``Discrete(n)`` action space, or a vector environment of them.
        phi: RTP's probability that a state (or region) is held fixed, in
            [0, 1]. Default 0.1.
        trials: RTP's number of perturbed tasks, at least 1. Default 10.
        episodes: Auxiliary episodes, as in ``transfer``.
        seed: Master seed, as in ``transfer``. Default 1.
        rtp: True (default) to learn RTP's ``trials`` perturbed tables in the
            same run and give RTP's set as well as the regular one; False
            for the regular set alone (a faster run).
        gamma: Discount factor for a Python environment. Default 0.99.
        value_range: RTP's ``(v_min, v_max)``, as in ``transfer``.
        max_episode_steps: A step cap per episode. Default 1000.
        initial_q: The initial value of every ``Q``. Default 0.
        tiles_per_dim: Tiles per dimension over a ``Box``, as in
            ``transfer``. Default 8.
        state_tilings: Offset tilings over a ``Box``, as in ``transfer``.
            Default 1.
        region_cells: Cells per dimension of RTP's regions over a ``Box``.
            Default 10.
        relevance_samples: Observations relevance is counted over, for a
            ``Box``. Default 1000.
        bounds: ``(low, high)`` to clip a ``Box`` observation into, as in
            ``transfer``; the solution's ``greedy``, ``q_values`` and
            ``predict`` clip the same way.
        features: ``(f, n, k)``, the learner's own features, as in
            ``transfer``; the solution's ``greedy``, ``q_values`` and
            ``predict`` call ``f`` on the observations they are given, and
            ``q`` has one row per feature.
        polynomial_degree: The auxiliary learner's polynomial coding over
            the action parameter, as in ``transfer``.
        builtin: As in ``transfer``.
        total_timesteps: A budget in steps instead of ``episodes``, as in
            ``transfer``.
        progress_bar: As in ``transfer``.
        callback: As in ``transfer``.
        memory_limit: The most memory the run may take, as in
            ``transfer`` (default 4 GiB).
        labels: The actions' labels, as in ``transfer`` (default None: the
            environment's own, see :func:`action_space_of`).

    Returns:
        AuxiliarySolution: the values, greedy policy, sets, curve and
        diagnostics. Its warnings are also issued as :class:`TransferWarning`.

    Raises:
        ValueError, RuntimeError, KeyboardInterrupt, Exception: as
        ``transfer``.
    """
    method = "rtp" if _checks.flag("rtp", rtp) else "regular"
    hook = _features(features, tiles_per_dim, state_tilings, (8, 1))
    solution, observed = _solve(env, method, phi, trials, episodes, seed, "q-learning", gamma, value_range,
                                max_episode_steps, initial_q, tiles_per_dim, state_tilings, region_cells,
                                relevance_samples, bounds, hook, polynomial_degree, builtin, total_timesteps,
                                progress_bar, callback, "solve_auxiliary", memory_limit, labels)
    chosen = _warned(solution.rtp if rtp else solution.regular, stacklevel=3)
    return AuxiliarySolution(solution.values, solution.regular, solution.rtp, chosen.diagnostics or {}, observed,
                             features=None if hook is None else hook.hook)


class TransferWarning(UserWarning):
    """A learned auxiliary solution not to trust: no episode reached a
    terminal state (in a task that can terminate); actions kept only because
    they were greedy where they were never tried (their initial values made
    them so); many of the states the set is taken over visited fewer times
    than there are actions; the set keeps nearly every action, or one action
    per group. The message says which and what to try;
    ``set.diagnostics["warnings"]`` holds the same messages."""


def _warned(result: _core.ActionSet, stacklevel: int, source: Optional[str] = None) -> _core.ActionSet:
    """Issues the run's warnings as :class:`TransferWarning` (attributed to
    the caller ``stacklevel - 1`` frames up), each starting ``"SOURCE: "``
    when ``source`` names the run among several."""
    diagnostics = result.diagnostics
    for message in (diagnostics or {}).get("warnings", []):
        text = message if source is None else f"{source}: {message}"
        warnings.warn(text, TransferWarning, stacklevel=stacklevel)
    return result


@dataclass
class Curves:
    """Learning curves of several runs, as ``learn`` returns them.

    Two curves summarise the runs: ``best_mean``, the mean over the runs of
    each run's best-so-far score (the curve the paper plots, with its
    standard error and 95% interval), and ``value_mean``, the mean of each
    run's current score (how good the greedy policy is at that checkpoint,
    not the best one so far). ``mean`` and ``raw_mean`` are their former
    names, kept as aliases: ``mean`` is ``best_mean``, ``raw_mean`` is
    ``value_mean``.

    Attributes:
        episodes: The checkpoints (``int64``, shape ``(k,)``): 0 (before
            learning), every ``checkpoint_every`` episodes, and the last.
        values: ``values[i, j]``, the score of run ``i``'s greedy policy at
            checkpoint ``j`` (shape ``(runs, k)``): the exact average state
            value on a built-in discrete world, a Monte Carlo estimate
            otherwise.
        best: The running maximum of ``values`` over the checkpoints after
            learning began (the value at episode 0 is the untrained
            policy's, not carried forward).
        best_mean: The mean of ``best`` over the runs (shape ``(k,)``): the
            best-so-far curve the paper plots.
        std_error: The standard error of ``best_mean``.
        ci95_lower: The lower end of ``best_mean``'s 95% t interval.
        ci95_upper: The upper end of ``best_mean``'s 95% t interval.
        value_mean: The mean of ``values`` over the runs (shape ``(k,)``):
            the current performance of the greedy policies.
        steps: The number of environment steps the learners took.
        set_size: The number of actions learned with.
        seed: The master seed the runs drew from (the one drawn when
            ``learn`` was called with ``seed=None``).
        eval_seed: The seed of the first scoring episode on a Python
            environment (the one drawn for ``eval_seed=None``); None on a
            built-in world, whose scores are exact or seeded by ``seed``.
        checkpoint_steps: ``checkpoint_steps[i, j]``, the environment steps
            run ``i`` had learned from at checkpoint ``j`` (``int64``, shape
            ``(runs, k)``; scoring episodes are not counted), for curves
            against steps.
        success: ``success[i, j]``, the share of the scoring episodes of
            run ``i``'s greedy policy at checkpoint ``j`` that succeeded
            (shape ``(runs, k)``), on a Python environment whose ``info``
            says so or with ``learn(success=...)``; None otherwise (see
            ``learn``'s ``success``).
        agents: With ``learn(..., keep_agents=True)``, the agent each run
            trained, in run order (:class:`LearnedAgent`: its values after
            its last episode, ``q_values``, ``greedy``, ``predict``,
            ``save``); None otherwise.
    """

    episodes: np.ndarray
    values: np.ndarray
    best: np.ndarray
    best_mean: np.ndarray
    std_error: np.ndarray
    ci95_lower: np.ndarray
    ci95_upper: np.ndarray
    value_mean: np.ndarray
    steps: int
    set_size: int
    seed: int
    eval_seed: Optional[int] = None
    checkpoint_steps: Optional[np.ndarray] = None
    success: Optional[np.ndarray] = None
    agents: Optional[list[LearnedAgent]] = None

    @property
    def mean_steps(self) -> np.ndarray:
        """The mean over the runs of ``checkpoint_steps`` (shape ``(k,)``):
        the x-axis of a curve against environment steps."""
        return np.asarray(self.checkpoint_steps, dtype=np.float64).mean(axis=0)

    @property
    def success_mean(self) -> Optional[np.ndarray]:
        """The mean over the runs of ``success`` (shape ``(k,)``), or None
        without a success curve."""
        return None if self.success is None else self.success.mean(axis=0)

    @property
    def success_std_error(self) -> Optional[np.ndarray]:
        """The standard error of ``success_mean`` over the runs (0 with one
        run), or None without a success curve."""
        if self.success is None:
            return None
        runs = self.success.shape[0]
        if runs < 2:
            return np.zeros(self.success.shape[1])
        return self.success.std(axis=0, ddof=1) / np.sqrt(runs)

    def episodes_to(self, level: float) -> Optional[int]:
        """The first checkpoint (in episodes) at which ``success_mean``
        reaches ``level``, or None if it never does.

        Args:
            level: A share of successful scoring episodes in [0, 1], e.g.
                0.9.

        Raises:
            ValueError: there is no success curve, or ``level`` is not in
                [0, 1].
        """
        j = self._first_at(level)
        return None if j is None else int(self.episodes[j])

    def steps_to(self, level: float) -> Optional[float]:
        """The mean environment steps (``mean_steps``) at the checkpoint
        ``episodes_to(level)`` names, or None if ``success_mean`` never
        reaches ``level``.

        Args:
            level: A share of successful scoring episodes in [0, 1].

        Raises:
            ValueError: there is no success curve, or ``level`` is not in
                [0, 1].
        """
        j = self._first_at(level)
        return None if j is None else float(self.mean_steps[j])

    def _first_at(self, level: float) -> Optional[int]:
        level = _checks.number("level", level)
        if not 0.0 <= level <= 1.0:
            raise ValueError(f"level: must be a share in [0, 1], found {level}")
        mean = self.success_mean
        if mean is None:
            raise ValueError("level: these curves have no success curve (see learn's success=)")
        reached = np.flatnonzero(mean >= level)
        return int(reached[0]) if reached.size else None

    @property
    def mean(self) -> np.ndarray:
        """``best_mean`` under its former name."""
        return self.best_mean

    @property
    def raw_mean(self) -> np.ndarray:
        """``value_mean`` under its former name."""
        return self.value_mean

    def to_csv(self, path: Union[str, os.PathLike]) -> None:
        """Writes the mean curve to ``path`` as ``atx learn -o CURVE.csv``
        does: columns ``episode``, ``mean`` (``best_mean``), ``std_error``,
        ``ci95_lower``, ``ci95_upper`` and ``raw_mean`` (``value_mean``),
        the numbers spelt as ``atx`` spells them, so that the same runs give
        the same bytes; written atomically, with ``atx``'s refusal of a
        device, FIFO or directory as the target.

        Args:
            path: The file to write (replaced if it exists).

        Raises:
            ValueError: ``path`` is not a path, or names something that is
                not a regular file.
            OSError: The file cannot be written.
        """
        try:
            target = os.fsdecode(os.fspath(path))
        except TypeError:
            raise ValueError(f"path: expected a file path, found {path!r}") from None
        _core.write_curve_csv(
            target,
            [int(e) for e in self.episodes],
            *([float(v) for v in column] for column in (
                self.best_mean, self.std_error, self.ci95_lower, self.ci95_upper, self.value_mean)),
        )

    def to_frame(self) -> Any:
        """The mean curve as a pandas DataFrame, one row per checkpoint:
        ``episode``, ``best_mean``, ``std_error``, ``ci95_lower``,
        ``ci95_upper`` and ``value_mean``; then ``mean_steps`` where the
        checkpoints' steps are known, and ``success_mean`` and
        ``success_std_error`` where there is a success curve.

        Raises:
            ImportError: pandas is not installed (it is not a dependency of
                the package).
        """
        import pandas as pd

        columns = {
            "episode": self.episodes,
            "best_mean": self.best_mean,
            "std_error": self.std_error,
            "ci95_lower": self.ci95_lower,
            "ci95_upper": self.ci95_upper,
            "value_mean": self.value_mean,
        }
        if self.checkpoint_steps is not None:
            columns["mean_steps"] = self.mean_steps
        if self.success is not None:
            columns["success_mean"] = self.success_mean
            columns["success_std_error"] = self.success_std_error
        return pd.DataFrame(columns)

    @classmethod
    def _of(cls, d: dict[str, Any], seed: int, eval_seed: Optional[int] = None) -> "Curves":
        names = {"mean": "best_mean", "raw_mean": "value_mean"}
        arrays = {
            names.get(k, k): np.asarray(d[k], dtype=np.int64 if k == "episodes" else np.float64)
            for k in ("episodes", "values", "best", "mean", "std_error", "ci95_lower", "ci95_upper", "raw_mean")
        }
        success = d.get("success")
        return cls(**arrays, steps=int(d["steps"]), set_size=int(d["set_size"]), seed=seed, eval_seed=eval_seed,
                   checkpoint_steps=np.asarray(d["checkpoint_steps"], dtype=np.int64),
                   success=None if success is None else np.asarray(success, dtype=np.float64))


def learn(
    env: gym.Env,
    action_set: Optional[_core.ActionSet] = None,
    episodes: Optional[int] = None,
    runs: int = 1,
    seed: Optional[int] = 1,
    checkpoint_every: int = 100,
    *,
    epsilon: float = 0.1,
    alpha: float = 0.1,
    tilings: int = 8,
    tile_width: float = 0.08,
    initial_q: Optional[float] = None,
    label: Optional[str] = None,
    threads: Optional[int] = None,
    eval_env: Optional[gym.Env] = None,
    eval_episodes: int = 10,
    eval_seed: Optional[int] = 1_000_000,
    eval_horizon: int = 1000,
    gamma: float = 0.99,
    max_episode_steps: int = 1000,
    state_tilings: int = 8,
    tiles_per_dim: Any = 8,
    bounds: Any = None,
    features: Optional[tuple[Callable[[Any], Any], int, int]] = None,
    polynomial_degree: Optional[int] = None,
    builtin: Optional[bool] = None,
    total_timesteps: Optional[int] = None,
    progress_bar: bool = False,
    callback: Optional[Callable[[dict[str, Any]], Any]] = None,
    readmit: Any = False,
    memory_limit: Any = None,
    labels: Any = None,
    success: Optional[Callable[[Any, bool, bool, dict[str, Any]], Any]] = None,
    keep_agents: bool = False,
) -> Curves:
    """Learns ``env`` ``runs`` times with the paper's Q-learner over ``action_set``.

    The learner is epsilon-greedy with exploratory actions drawn in
    proportion to relevance, a constant step size ``alpha``, tile coding over
    the action parameter and ``Q`` initialised to ``initial_q``. The greedy
    policy is scored before learning, every ``checkpoint_every`` episodes and
    at the end.

    On a built-in grid world this runs in Rust on ``threads`` threads and
    gives exactly the curves of ``atx learn MAP --actions ... --episodes
    --runs --seed --checkpoint-every``: run ``i`` draws from the stream
    ``(seed, label, i)``; episodes are 100 steps. On any other environment
    the runs step ``env`` one after another through the callback (run ``i``
    from stream ``(seed, "learn/python", i)``), and a policy's score is its
    mean undiscounted return over ``eval_episodes`` greedy episodes on
    ``eval_env``, episode ``k`` reset with ``seed = eval_seed + k``.

    Args:
        env: The task to learn: a Gymnasium environment with a
            ``Discrete(n)`` action space, or a vector environment of them
            (stepped in batches; checkpoints scored at the first batch past
            them; ``eval_env`` defaults to a copy of a ``SyncVectorEnv``'s
            first copy).
        action_set: The actions to learn with (an ``ActionSet`` over
            ``env``'s actions), or None (default) for all of them.
        episodes: Episodes per run, at least 1 (at most 10**9). Default:
            30,000 on a built-in world; on a Python environment, whose
            episode length is unknown, there is no default: give
            ``episodes`` or ``total_timesteps``.
        runs: Independent runs, at least 1. Default 1.
        seed: Master seed, an integer from 0 to 2**64 - 1, or None for one
            drawn from the operating system's entropy (``Curves.seed`` is the
            seed used). Default 1.
        checkpoint_every: Episodes between scorings of the greedy policy, at
            least 1. Default 100.
        epsilon: Exploration probability. Default 0.1.
        alpha: Step size. Default 0.1.
        tilings: Tilings over the action parameter. Default 8.
        tile_width: Tile width over the action parameter; 0 for tabular.
            Default 0.08.
        initial_q: Initial ``Q``. Default: 10 (the paper's) on a built-in
            world, 0 on a Python environment.
        label: Names the random streams on a built-in world; default
            ``"learn/full"`` for the full set and ``"learn/" + method`` for a
            set (``atx learn --actions STEM.json`` uses ``learn/STEM``).
        threads: Worker threads on a built-in world (at least 1), or None
            (default) for all cores; results do not depend on it.
        eval_env: The environment greedy policies are scored on, for a
            Python environment; default a deep copy of ``env``, or, when
            ``env`` cannot be copied (NetHack's environments cannot), a
            fresh one from ``gymnasium.make(env.spec)`` with ``env``'s
            spaces; without a spec a ``ValueError`` asks for one.
        eval_episodes: Greedy episodes per score, at least 1. Default 10.
        eval_seed: Seed of the first scoring episode, an integer from 0 to
            ``2**64 - 1 - eval_episodes`` (room for the seeds counted up from
            it), or None for one drawn from the operating system's entropy
            (``Curves.eval_seed`` is the seed used). Default 1,000,000.
        eval_horizon: Step cap of a scoring episode, at least 1. Default 1000.
        gamma: Discount factor for a Python environment. Default 0.99.
        max_episode_steps: A step cap per learning episode (Python
            environments), besides the environment's own time limit. Default
            1000.
        state_tilings: Tilings over a ``Box`` observation. Default 8.
        tiles_per_dim: Tiles per dimension of each tiling over a ``Box``:
            one count for every dimension, or a list with one per dimension
            (of the flattened observation). Default 8.
        bounds: None (default), or ``(low, high)`` for a ``Box`` whose own
            bounds are infinite or too wide, as in ``transfer``: observations
            of ``env`` and ``eval_env`` are clipped into ``Box(low, high)``.
        features: None (default), or ``(f, n, k)``, the learner's own
            features, as in ``transfer``: ``f`` turns every observation of
            ``env`` and ``eval_env`` into ``k`` indices in ``range(n)``, and
            ``Q(obs, a)`` is the sum of their weights (crossed with the
            coding over the action parameter, as tiles are). Leave
            ``state_tilings`` and ``tiles_per_dim`` at their defaults.
        polynomial_degree: None (default: ``tilings`` and ``tile_width``
            code the action parameter), or 1 to 8: ``Q`` over each group of
            actions sharing a parameter is a polynomial of this degree in the
            parameter, and ``tilings`` and ``tile_width`` have no effect
            (``atx learn --set learner.polynomial_degree=D``).
        builtin: None (default) to run in Rust when ``env`` is a built-in
            grid world; True to require that; False to use the callback.
        total_timesteps: A budget in environment steps instead of
            ``episodes`` (give one, not both), at least 1 and at most
            10**9, per run: each run ends at the first episode boundary at
            or after ``total_timesteps`` learning steps (scoring episodes
            are not counted), so it takes at least ``total_timesteps`` and
            less than ``total_timesteps`` plus one episode's length (at most
            ``max_episode_steps``; 100 on a built-in world). Its policy is
            scored there as well as every ``checkpoint_every`` episodes.
            Runs end at different episodes: ``Curves.episodes`` holds the
            checkpoints every run reached. Default None.
        progress_bar: True to draw a progress line on stderr (steps of
            ``runs * total_timesteps``, or episodes of ``runs * episodes``;
            tqdm's when tqdm is installed), updated about every 0.1 s. It
            changes no result. Default False.
        callback: None (default), or a function called as the runs start
            (on a Python environment at the first step; on a built-in world
            within 50 ms, if the runs last that long) and then about every
            0.1 s, with a dict of ``steps`` (learning steps so far, all runs),
            ``episodes`` (learning episodes started, all runs), ``elapsed``
            (seconds) and ``run`` (the run in progress on a Python
            environment; on a built-in world, whose runs go in parallel, the
            number of runs finished). If it returns ``False``
            (Stable-Baselines3's convention; None or True go on), every run
            in progress ends at its next episode boundary, its policy is
            scored, no further run starts, and ``learn`` returns the curves
            computed so far (at the checkpoints every run reached); an
            exception it raises propagates. A callback that never returns
            False changes no result.
        readmit: False (default) to keep to ``action_set``; True, or a dict
            with any of ``share``, ``margin``, ``initial_q`` and
            ``whole_groups``, to let the actions it excludes back in
            (``atx learn --readmit``; the Python guide, "Re-admitting
            excluded actions"). With ``whole_groups`` (default True) a group
            of several actions that the set excludes entirely (see
            ``ActionSpace``'s groups) joins it from the start, started
            optimistically. Of the other excluded actions a share ``share``
            (default 0.1) of the exploratory steps tries one; they start at
            the pessimistic ``initial_q`` and one is taken where its learned
            value beats every kept action's. ``initial_q`` defaults to the
            smallest value of a built-in world's rewards (-16.2); a Python
            environment has no reward model, so give it there, below the
            learner's ``initial_q``. Needs an ``action_set`` that excludes
            actions.

        memory_limit: The most memory one run may take (its tables and the
            scoring of its policies, with every run's curve), estimated
            before anything is allocated: a number of bytes or a size with
            a binary unit such as ``"8GiB"``. Default None: 4 GiB. Runs
            estimated to need more raise ``ValueError`` (``memory_limit: a
            learning run needs about ...; the limit is 4 GiB``). Runs on
            several threads each hold their own tables. It changes no
            result.
        keep_agents: True to keep what each run learned: ``Curves.agents``
            is then a list of :class:`LearnedAgent`, one per run, the
            learner's values after its last episode, whose greedy policy
            (``greedy``, ``predict``) is the learner's own (its score is
            the run's last value in ``Curves.values``), with ``q_values``
            and ``save``/``LearnedAgent.load``; a feature hook is not
            saved (``LearnedAgent.load(path, features=f)`` takes it
            again). ``memory_limit`` counts the values kept of every run.
            Default False: ``Curves.agents`` is None and no table is held
            past its run. It changes no curve value.
        labels: The actions' labels, as in ``transfer`` (default None: the
            environment's own, see :func:`action_space_of`); a set given
            as ``action_set`` must have them.
        success: How a scoring episode on a Python environment counts as
            a success, for ``Curves.success``: None (default) reads the
            ``info`` of the episode's last step (the step that terminates
            or truncates it, or the last one ``eval_horizon`` allows),
            ``info["is_success"]`` (Stable-Baselines3's key) or else
            ``info["success"]``, each a bool or a number 0 or 1; an episode
            whose last ``info`` has neither counts as a failure, and when no
            scoring episode's has either, there is no success curve. Or a
            function ``success(reward, terminated, truncated, info)`` of the
            last step returning True or False: MiniGrid, whose ``info`` is
            empty, succeeds with ``lambda r, term, trunc, info: term and r >
            0``. It changes no score. Not used on a built-in world.
    Returns:
        Curves: the runs' scores and their summary, as numpy arrays (with
        ``keep_agents=True``, the runs' agents in ``Curves.agents``).

    Raises:
        ValueError: a bad argument; the message starts with its name
            (``runs: must be at least 1, found 0``; ``episodes,
            total_timesteps`` when both or, on a Python environment,
            neither is given), or with ``env`` (or
            ``eval_env``) for something that is not a Gymnasium
            environment, an unsupported action or observation space, or an
            observation or reward that it returned and the learner cannot
            take (see "Bad observations and rewards" in the Python guide).
        RuntimeError: the library failed during the run (its message).
        KeyboardInterrupt: Ctrl-C; the run stops within one episode.
        Exception: whatever ``env.reset`` or ``env.step`` (or ``callback``)
            raised, unchanged, with its traceback.
    """
    vector = _vector.is_vector(env)
    hook = _features(features, tiles_per_dim, state_tilings, (8, 8))
    space = _vector.action_space_of(env, labels) if vector else action_space_of(env, labels)
    core = _core_of(env, vector, hook, builtin, labels)
    episodes, total_timesteps = _feedback.budget(episodes, total_timesteps, 30_000 if core is not None else None)
    runs = _checks.count("runs", runs)
    seed = _checks.seed("seed", seed)
    checkpoint_every = _checks.count("checkpoint_every", checkpoint_every)
    epsilon = _checks.number("epsilon", epsilon)
    alpha = _checks.number("alpha", alpha)
    tile_width = _checks.number("tile_width", tile_width)
    tilings = _checks.count("tilings", tilings)
    if polynomial_degree is not None:
        polynomial_degree = _checks.count("polynomial_degree", polynomial_degree)
    if action_set is not None:
        action_set = _checks.action_set("action_set", action_set, space)
    readmit = _checks.readmit("readmit", readmit)
    keep_agents = _checks.flag("keep_agents", keep_agents)
    if success is not None and not callable(success):
        raise ValueError(f"success: expected None or a function (reward, terminated, truncated, info) -> bool, "
                         f"found {success!r}")
    if success is not None and core is not None:
        raise ValueError("success: a built-in world's policies are scored exactly, with no episodes to judge; "
                         "leave success=None")
    feedback = _feedback.Feedback(progress_bar, callback, episodes, total_timesteps, runs, "learn")
    try:
        curves = _learn(env, core, space, action_set, episodes, runs, seed, checkpoint_every, epsilon, alpha, tilings,
                        tile_width, initial_q, label, threads, eval_env, eval_episodes, eval_seed, eval_horizon, gamma,
                        max_episode_steps, state_tilings, tiles_per_dim, total_timesteps, bounds, hook,
                        polynomial_degree, readmit, feedback, memory_limit, success, keep_agents)
    except BaseException:
        feedback.close()
        raise
    feedback.close(curves.steps, int(curves.episodes[-1]) * runs)
    return curves


def _evaluation_env(env: gym.Env, name: str) -> gym.Env:
    """The environment to score greedy policies on when none is given: a
    deep copy of ``env`` (``name`` in messages), or, when it cannot be
    copied (it holds a file, a process or a C simulator, as NetHack's
    environments do), a fresh one made from its registration,
    ``gymnasium.make(env.spec)``: the same id, keyword arguments, time limit
    and the wrappers recorded in the spec, in the state of a new
    environment (attributes changed after ``make`` are not carried). It must
    have ``env``'s action and observation spaces; else, or when ``env`` has
    no spec, or ``make`` fails (a wrapper that does not record its
    arguments), a ``ValueError`` naming ``eval_env`` says to give one."""
    try:
        return copy.deepcopy(env)
    except Exception as e:  # noqa: BLE001 - whatever stops the copy, a fresh environment is the way out
        cannot = f"eval_env: {name} cannot be copied (copy.deepcopy raised {type(e).__name__}: {e})"
    give = ("give eval_env=, an environment to score greedy policies on (another gymnasium.make of the same task, "
            "wrapped the same way)")
    spec = env.spec
    if spec is None:
        raise ValueError(f"{cannot} and has no registration (env.spec) to make a fresh one from; {give}")
    try:
        fresh = gym.make(spec)
    except Exception as e:  # noqa: BLE001 - make's errors are the user's registration's
        raise ValueError(f"{cannot}, and gymnasium.make(env.spec) failed ({type(e).__name__}: {e}); {give}") from None
    if fresh.action_space != env.action_space or fresh.observation_space != env.observation_space:
        fresh.close()
        raise ValueError(
            f"{cannot}, and gymnasium.make(env.spec) makes one with other spaces (actions {fresh.action_space}, "
            f"observations {fresh.observation_space}; {name} has {env.action_space} and {env.observation_space}): "
            f"a wrapper is not in the spec; {give}")
    return fresh


def _learn(
    env: gym.Env,
    core: Optional[_core.World],
    space: _core.ActionSpace,
    action_set: Optional[_core.ActionSet],
    episodes: int,
    runs: int,
    seed: int,
    checkpoint_every: int,
    epsilon: float,
    alpha: float,
    tilings: int,
    tile_width: float,
    initial_q: Optional[float],
    label: Optional[str],
    threads: Optional[int],
    eval_env: Optional[gym.Env],
    eval_episodes: int,
    eval_seed: Optional[int],
    eval_horizon: int,
    gamma: float,
    max_episode_steps: int,
    state_tilings: int,
    tiles_per_dim: int,
    total_timesteps: Optional[int],
    bounds: Any,
    features: Optional[_Features],
    polynomial_degree: Optional[int],
    readmit: Optional[dict[str, Any]],
    feedback: _feedback.Feedback,
    memory_limit: Any = None,
    success: Optional[Callable[..., Any]] = None,
    keep_agents: bool = False,
) -> Curves:
    if core is not None:
        if label is None:
            label = "learn/full" if action_set is None else "learn/" + (action_set.method or "set")
        if threads is not None:
            threads = _checks.count("threads", threads)
        d = _core.learn_builtin(
            core,
            action_set,
            episodes,
            runs,
            seed,
            checkpoint_every,
            label,
            epsilon=epsilon,
            alpha=alpha,
            tilings=tilings,
            tile_width=tile_width,
            initial_q=10.0 if initial_q is None else _checks.number("initial_q", initial_q),
            threads=threads,
            total_timesteps=total_timesteps,
            polynomial_degree=polynomial_degree,
            readmit=readmit,
            hook=feedback.hook,
            memory_limit=memory_limit,
            keep_agents=keep_agents,
        )
        curves = Curves._of(d, seed)
        curves.agents = _agents_of(d, space, action_set, _observation_form(env.observation_space, None, None))
        return curves
    # The name the evaluation environment goes by in messages.
    eval_name = "env" if eval_env is None else "eval_env"
    copies: Optional[int] = None
    if _vector.is_vector(env):
        if eval_env is None:
            if not hasattr(env, "envs"):
                raise ValueError("eval_env: give one (a single environment) to score an AsyncVectorEnv's policies on")
            eval_env = _evaluation_env(env.envs[0], "env's first copy")
        feed, flat, observed = _vector_feed(env, bounds, features)
        copies = feed.n
    if eval_env is not None:
        _checks.env("eval_env", eval_env)
    eval_env = _observed(eval_env if eval_env is not None else _evaluation_env(env, "env"), bounds, features)
    if copies is None:
        observed = _observation_form(env.observation_space, _bounds(env.observation_space, bounds), features)
        env = _observed(env, bounds, features)
        target, flat = env, env.observation_space
    else:
        target = feed
    eval_episodes = _checks.count("eval_episodes", eval_episodes)
    eval_seed = _checks.seed("eval_seed", eval_seed, room=eval_episodes)
    d = _core.learn_callback(
        target,
        eval_env,
        space,
        action_set,
        episodes,
        runs,
        seed,
        checkpoint_every,
        _checks.number("gamma", gamma),
        epsilon=epsilon,
        alpha=alpha,
        tilings=tilings,
        tile_width=tile_width,
        initial_q=0.0 if initial_q is None else _checks.number("initial_q", initial_q),
        max_episode_steps=_checks.count("max_episode_steps", max_episode_steps),
        state_tilings=_checks.count("state_tilings", state_tilings),
        eval_episodes=eval_episodes,
        eval_seed=eval_seed,
        eval_horizon=_checks.count("eval_horizon", eval_horizon),
        eval_name=eval_name,
        total_timesteps=total_timesteps,
        polynomial_degree=polynomial_degree,
        copies=copies,
        readmit=readmit,
        hook=feedback.hook,
        memory_limit=memory_limit,
        success=success,
        keep_agents=keep_agents,
        **_observations_of(flat, tiles_per_dim, features),
    )
    curves = Curves._of(d, seed, eval_seed)
    curves.agents = _agents_of(d, space, action_set, observed, None if features is None else features.hook)
    return curves
