"""The paper's Figure 8 experiment and its sweeps, from Python.

``figure8`` and ``sweep`` run the same experiment as ``atx figure8`` and
``atx sweep`` through the same Rust code, and write the same results
directories: the same configuration gives the same ``curves/``, ``sets/``
and ``runs/`` byte for byte from either front door. A directory can be
continued by calling again with the same arguments (or with ``atx figure8
--resume DIR``), and configuration keys are the TOML config's, spelt with
dots (``{"rtp.phi": 0.2, "learner.episodes": 5000}``).

``figure8(output, primary=env, auxiliary={"name": env, ...})`` runs the
same experiment on Gymnasium environments instead of the paper's maps (the
configuration ``experiments/figure8-gymnasium.toml``): the same runner,
results directory and report, with greedy policies scored by their return.
"""

from __future__ import annotations

import json
import math
import os
from typing import Any, Mapping, Optional, Sequence, Union

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import _checks, _core

__all__ = ["figure8", "sweep"]

PathLike = Union[str, "os.PathLike[str]"]


def _toml_value(key: str, value: Any) -> str:
    """A Python value as TOML text (what ``--set KEY=VALUE`` takes)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(key, v) for v in value) + "]"
    if hasattr(value, "item"):  # numpy scalars
        return _toml_value(key, value.item())
    raise ValueError(f"overrides: {key}: expected a bool, number, string or list, found {value!r}")


def _overrides(overrides: Optional[Mapping[str, Any]]) -> list[tuple[str, str]]:
    if overrides is None:
        return []
    if not isinstance(overrides, Mapping):
        raise ValueError(f"overrides: expected a dict of config keys to values, found {overrides!r}")
    out = []
    for key, value in overrides.items():
        if not isinstance(key, str) or not key:
            raise ValueError(f"overrides: keys are dotted config keys such as 'rtp.phi', found {key!r}")
        out.append((key, _toml_value(key, value)))
    return out


def _memory_limit(overrides: list[tuple[str, str]], memory_limit: Any) -> list[tuple[str, str]]:
    """``overrides`` with the config key ``memory_limit`` set from the
    keyword of that name, if given (the library reads and checks it)."""
    if memory_limit is None:
        return overrides
    if any(key == "memory_limit" for key, _ in overrides):
        raise ValueError("memory_limit: give memory_limit= or overrides['memory_limit'], not both")
    return overrides + [("memory_limit", _toml_value("memory_limit", memory_limit))]


def _path(name: str, value: Optional[PathLike]) -> Optional[str]:
    if value is None:
        return None
    try:
        return os.fspath(value)
    except TypeError:
        raise ValueError(f"{name}: expected a path, found {value!r}") from None


def _shard(shard: Optional[Sequence[int]]) -> Optional[tuple[int, int]]:
    """``shard = (i, n)``: two integers (Python or numpy, not bools or
    floats) with ``0 <= i < n < 2**64``."""
    if shard is None:
        return None
    pair = list(shard) if isinstance(shard, Sequence) and not isinstance(shard, (str, bytes)) else []
    whole = [isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_)) for v in pair]
    if len(pair) != 2 or not all(whole) or not 0 <= pair[0] < pair[1] <= _checks.SEED_MAX:
        raise ValueError(f"shard: expected (i, n), integers with 0 <= i < n, found {shard!r}")
    return int(pair[0]), int(pair[1])


def _named_envs(auxiliary: Any) -> list[tuple[str, gym.Env]]:
    """``auxiliary`` as (name, environment) pairs: a dict's keys, or
    ``aux_1``, ``aux_2``, ... for a list."""
    if isinstance(auxiliary, Mapping):
        pairs = list(auxiliary.items())
    elif isinstance(auxiliary, Sequence) and not isinstance(auxiliary, (str, bytes)):
        pairs = [(f"aux_{i + 1}", env) for i, env in enumerate(auxiliary)]
    else:
        raise ValueError(
            f"auxiliary: expected a dict of names to Gymnasium environments (or a list of them), found {auxiliary!r}"
        )
    if not pairs:
        raise ValueError("auxiliary: give at least one auxiliary environment")
    for name, env in pairs:
        if not isinstance(name, str):
            raise ValueError(f"auxiliary: names are strings, found {name!r}")
        _checks.env(f"auxiliary[{name!r}]", env)
    return pairs


def _scalar(value: Any) -> bool:
    return isinstance(value, (bool, int, float, str, np.integer, np.floating))


def _describe(env: gym.Env) -> str:
    """The text that identifies an environment as a task of ``figure8``.

    It is stored in the results directory (``maps/NAME.txt``), so that a
    directory is continued only with the same tasks, and printed at the end
    of its ``REPORT.md``. It holds the class of the unwrapped environment,
    its registration (``env.spec``: id, keyword arguments, time limit) if it
    has one, its observation and action spaces, and the public attributes
    of the unwrapped environment that are numbers, strings or booleans
    (``power``, ``length``, ``masspole``: what a task changed after
    ``gymnasium.make``).

    Args:
        env: A Gymnasium environment.

    Returns:
        str: The description, one ``key: value`` per line.
    """
    _checks.env("env", env)
    base = env.unwrapped
    lines = [f"class: {type(base).__module__}.{type(base).__qualname__}"]
    spec = env.spec
    if spec is not None:
        lines.append(f"id: {spec.id}")
        lines.append(f"kwargs: {dict(sorted(spec.kwargs.items()))!r}")
        lines.append(f"max_episode_steps: {spec.max_episode_steps}")
    lines.append(f"observation_space: {env.observation_space}")
    lines.append(f"action_space: {env.action_space}")
    for key in sorted(vars(base)):
        value = vars(base)[key]
        if not key.startswith("_") and key != "render_mode" and _scalar(value):
            lines.append(f"{key}: {value!r}")
    return "\n".join(lines) + "\n"


def _bounds_of(section: dict[str, Any], space: spaces.Space) -> Any:
    """``gymnasium.bounds`` as ``(low, high)`` arrays of the observation's
    shape (one pair for every dimension, or one per dimension)."""
    pairs = section.get("bounds")
    if pairs is None:
        return None
    if not isinstance(space, spaces.Box):
        raise ValueError(f"gymnasium.bounds: only a Box observation space has bounds, found {space}")
    low = np.array([p[0] for p in pairs], dtype=np.float64)
    high = np.array([p[1] for p in pairs], dtype=np.float64)
    size = int(np.prod(space.shape))
    if low.size == 1:
        return float(low[0]), float(high[0])
    if low.size != size:
        raise ValueError(
            f"gymnasium.bounds: {low.size} pairs for an observation of {size} numbers "
            "(give one pair for all, or one per number)"
        )
    return low.reshape(space.shape), high.reshape(space.shape)


def _bound_pairs(space: spaces.Space, bounds: Any) -> list[list[float]]:
    """``bounds = (low, high)`` as ``gymnasium.bounds``: one ``[low, high]``
    pair per number of the observation, or one pair when both are numbers."""
    from .api import _bound_arrays

    low, high = _bound_arrays(space, bounds)
    if np.ndim(bounds[0]) == 0 and np.ndim(bounds[1]) == 0:
        return [[float(low.flat[0]), float(high.flat[0])]]
    return [[float(lo), float(hi)] for lo, hi in zip(low.ravel(), high.ravel())]


def _space_named(name: str, env: gym.Env) -> _core.ActionSpace:
    """``action_space_of(env)``, with ``name`` naming ``env`` in messages."""
    from .api import _action_count_of
    from .wrappers import _declared_space

    return _declared_space(env, _action_count_of(name, env), None, name)


def _on_environments(
    output: PathLike,
    primary: Any,
    auxiliary: Any,
    eval_env: Optional[gym.Env],
    config: Optional[PathLike],
    quick: bool,
    overrides: list[tuple[str, str]],
    shard: Optional[tuple[int, int]],
    bounds: Any,
    progress: bool,
) -> Optional[str]:
    from .api import _evaluation_env, _observations_of, _observed

    if bounds is not None and any(key == "gymnasium.bounds" for key, _ in overrides):
        raise ValueError("bounds: give bounds=(low, high) or overrides['gymnasium.bounds'], not both")
    primary = _checks.env("primary", primary)
    if bounds is not None:
        pairs = _bound_pairs(primary.observation_space, bounds)
        overrides = overrides + [("gymnasium.bounds", _toml_value("gymnasium.bounds", pairs))]
    named = _named_envs(auxiliary)
    names = [name for name, _ in named]
    config_path = _path("config", config)
    section = json.loads(
        _core.environments_config("primary", names, config=config_path, quick=bool(quick), overrides=overrides)
    )["gymnasium"]
    space = _space_named("primary", primary)
    for name, env in named:
        where = _checks.difference(_space_named(f"auxiliary[{name!r}]", env), space)
        if where is not None:
            raise ValueError(
                f"auxiliary[{name!r}]: its actions differ from the primary's{where}; every task shares one "
                "action space"
            )
        if env.observation_space != primary.observation_space:
            raise ValueError(
                f"auxiliary[{name!r}]: its observation space {env.observation_space} is not the primary's "
                f"{primary.observation_space}"
            )
    if eval_env is None:
        eval_env = _evaluation_env(primary, "primary")
    else:
        _checks.env("eval_env", eval_env)
    bounds = _bounds_of(section, primary.observation_space)
    box = primary.observation_space
    if bounds is None and isinstance(box, spaces.Box) and not (np.all(np.isfinite(box.low)) and
                                                            np.all(np.isfinite(box.high))):
        raise ValueError(
            f"gymnasium.bounds: the primary's observation space {box} is unbounded; tile coding needs finite "
            "bounds: give them, e.g. overrides={'gymnasium.bounds': [[low, high], ...]} (one pair for all "
            "numbers of the observation, or one per number)"
        )
    descriptions = [_describe(primary)] + [_describe(env) for _, env in named]
    envs = [_observed(primary, bounds)] + [_observed(env, bounds) for _, env in named]
    form = _observations_of(envs[0].observation_space)
    form.pop("tiles_per_dim", None)
    return _core.figure8_environments(
        _path("output", output),
        envs,
        ["primary"] + names,
        _observed(eval_env, bounds),
        space,
        descriptions,
        config=config_path,
        quick=bool(quick),
        overrides=overrides,
        shard=shard,
        progress=progress,
        **form,
    )


def figure8(
    output: PathLike,
    config: Optional[PathLike] = None,
    quick: bool = False,
    overrides: Optional[Mapping[str, Any]] = None,
    continuous: bool = False,
    continuous_actions: bool = False,
    shard: Optional[Sequence[int]] = None,
    *,
    mountain_car: bool = False,
    primary: Optional[gym.Env] = None,
    auxiliary: Any = None,
    eval_env: Optional[gym.Env] = None,
    bounds: Any = None,
    progress: bool = True,
    memory_limit: Any = None,
) -> Optional[dict]:
    """Runs (or continues) the Figure 8 experiment into the directory ``output``.

    With ``primary`` and ``auxiliary``, the tasks are Gymnasium environments
    instead of the paper's maps (the Python guide, "Figure 8 on your own
    environments"): the same protocol (F, O, and per auxiliary environment T
    and R, a random subset of R's size X, and with ``readmit`` T+ and R+),
    runner, results directory and report, with the configuration
    ``experiments/figure8-gymnasium.toml`` (its ``[gymnasium]`` section says
    how the environments are scored). The environments are stepped one job
    at a time on the calling thread's interpreter; each run resets its
    environment with a seed drawn from its own stream, so a run is
    reproducible when the environments are.

    Args:
        output: The results directory (created, or continued if it holds the
            same configuration; another configuration there is a
            ``ValueError``).
        config: A figure8 TOML file; default: the shipped
            ``experiments/figure8.toml`` (or its continuous variant), found
            above the current directory, else the copy built into the package.
        quick: A smoke test of the pipeline (10 runs, 5,000 episodes, 50,000
            auxiliary episodes), not a reproduction.
        overrides: Config keys to set, e.g. ``{"rtp.phi": 0.2}``, applied
            after ``quick``'s.
        continuous: The continuous-state version of the experiment.
        continuous_actions: The continuous-action version.
        mountain_car: The mountain-car version (``atx figure8
            --mountain-car``: cars differing in their engine's power); at
            most one of the three.
        shard: ``(i, n)``: compute only shard ``i`` of ``n`` (combine the
            shards with ``atx merge``).
        primary: The primary task, a Gymnasium environment with a
            ``Discrete(n)`` action space (its ``action_transfer_space``
            gives the actions' structure) and ``Discrete`` or ``Box``
            observations (``gymnasium.bounds`` clips an unbounded ``Box``).
        auxiliary: The auxiliary tasks: a dict of names (letters, digits,
            ``_``, ``-``; they name the curves, ``T-NAME``) to environments
            with the primary's actions and observation space, or a list of
            them (named ``aux_1``, ``aux_2``, ...).
        eval_env: The environment the primary's greedy policies are scored
            on; default a deep copy of ``primary`` (or, when it cannot be
            copied, a fresh one from ``gymnasium.make(primary.spec)``, as
            ``learn`` makes it).
        bounds: ``(low, high)`` to clip a ``Box`` observation into, as
            ``transfer``'s ``bounds`` (numbers, or arrays of the
            observation's shape). It is stored as the config key
            ``gymnasium.bounds``, which spells the same bounds as one
            ``[low, high]`` pair per number (one pair for numbers); give one
            or the other, not both.
        progress: A line on ``sys.stderr`` every 5 seconds
            (``ATX_PROGRESS_INTERVAL`` sets the seconds) with the auxiliary
            tasks and primary runs done, as ``atx figure8`` prints in a log,
            and a line for each damaged file it recomputes; ``False``: none.
        memory_limit: The most memory one job of the experiment (an
            auxiliary run, a primary run) may take: a number of bytes or a
            size such as ``"8GiB"``; the config key ``memory_limit`` (default
            4 GiB, stored only when it differs). An experiment whose largest
            job is estimated to need more is refused before anything is
            written. It changes no result.

    Returns:
        The directory's ``summary.json`` as a dict (the paper's claims with
        their verdicts and every pairwise ordering) when the experiment is
        complete; ``None`` for a shard that leaves runs to others.

    Raises:
        ValueError: A bad configuration, key or value (the message names the
            key, as ``atx figure8`` does), or a directory holding something
            else.
        RuntimeError: The run failed.
        KeyboardInterrupt: On Ctrl-C, once the jobs in flight have finished;
            what was stored is kept, and the same call continues.
    """
    if primary is not None or auxiliary is not None:
        if primary is None or auxiliary is None:
            raise ValueError("primary: give both primary and auxiliary environments, or neither")
        if continuous or continuous_actions or mountain_car:
            raise ValueError(
                "continuous: the grid-world variants take no environments; leave continuous and "
                "continuous_actions False with primary and auxiliary"
            )
        text = _on_environments(output, primary, auxiliary, eval_env, config, quick,
                                _memory_limit(_overrides(overrides), memory_limit),
                                _shard(shard), bounds, _checks.flag("progress", progress))
        return None if text is None else json.loads(text)
    if eval_env is not None:
        raise ValueError("eval_env: only figure8 on environments (primary=, auxiliary=) scores on one")
    if bounds is not None:
        raise ValueError("bounds: only figure8 on environments (primary=, auxiliary=) clips observations")
    text = _core.figure8(
        _path("output", output),
        config=_path("config", config),
        quick=bool(quick),
        overrides=_memory_limit(_overrides(overrides), memory_limit),
        continuous=bool(continuous),
        continuous_actions=bool(continuous_actions),
        shard=_shard(shard),
        mountain_car=bool(mountain_car),
        progress=_checks.flag("progress", progress),
    )
    return None if text is None else json.loads(text)


def sweep(
    output: PathLike,
    config: Optional[PathLike] = None,
    grid: Optional[Mapping[str, Sequence[Any]]] = None,
    overrides: Optional[Mapping[str, Any]] = None,
    quick: bool = False,
    shard: Optional[Sequence[int]] = None,
    *,
    progress: bool = True,
    memory_limit: Any = None,
) -> Optional[dict]:
    """Runs (or continues) Figure 8 over a grid of config values into ``output``.

    Args:
        output: The sweep directory: one figure8 results directory per cell
            under ``cells/``, then ``SUMMARY.md``, ``summary.json`` and heat
            maps.
        config: A sweep file (TOML: ``config``, ``[set]``, ``[grid]``);
            default: the shipped figure8 configuration and the grid given
            here.
        grid: Each swept key's values, e.g. ``{"rtp.phi": [0.1, 0.2]}``
            (added to the file's grid; the last key varies fastest).
        overrides: Keys set in every cell (added to the file's ``[set]``).
        quick: Every cell with figure8's quick settings (a smoke test).
        shard: ``(i, n)``: run only cells ``j`` with ``j % n == i``.
        progress: Progress lines on ``sys.stderr`` as :func:`figure8`
            prints them, with a line as each cell starts; ``False``: none.
        memory_limit: The most memory one job of a cell may take, as in
            :func:`figure8` (set in every cell); every cell is checked
            before any runs.

    Returns:
        The sweep's ``summary.json`` as a dict once every cell is complete,
        else ``None``.

    Raises:
        ValueError: A bad sweep, grid, key or value (the message names it, as
            ``atx sweep`` does), or a run that failed.
        KeyboardInterrupt: On Ctrl-C, once the jobs in flight have finished;
            the same call continues.
    """
    axes = []
    if grid is not None:
        if not isinstance(grid, Mapping):
            raise ValueError(f"grid: expected a dict of config keys to lists of values, found {grid!r}")
        for key, values in grid.items():
            if isinstance(values, (str, bytes)) or not isinstance(values, Sequence):
                raise ValueError(f"grid: {key}: expected a list of values, found {values!r}")
            axes.append(f"{key}=" + ",".join(_toml_value(key, v) for v in values))
    text = _core.sweep(
        _path("output", output),
        config=_path("config", config),
        grid=axes,
        overrides=_memory_limit(_overrides(overrides), memory_limit),
        quick=bool(quick),
        shard=_shard(shard),
        progress=_checks.flag("progress", progress),
    )
    return None if text is None else json.loads(text)
