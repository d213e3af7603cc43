"""The paper's Figure 8 experiment and its sweeps, from Python.

``figure8`` and ``sweep`` run the same experiment as ``atx figure8`` and
``atx sweep`` through the same Rust code, and write the same results
directories: the same configuration gives the same ``curves/``, ``sets/``
and ``runs/`` byte for byte from either front door. A directory can be
continued by calling again with the same arguments (or with ``atx figure8
--resume DIR``), and configuration keys are the TOML config's, spelt with
dots (``{"rtp.phi": 0.2, "learner.episodes": 5000}``).
"""

from __future__ import annotations

import json
import math
import os
from typing import Any, Mapping, Optional, Sequence, Union

from . import _core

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


def _path(name: str, value: Optional[PathLike]) -> Optional[str]:
    if value is None:
        return None
    try:
        return os.fspath(value)
    except TypeError:
        raise ValueError(f"{name}: expected a path, found {value!r}") from None


def _shard(shard: Optional[Sequence[int]]) -> Optional[tuple[int, int]]:
    if shard is None:
        return None
    try:
        index, count = shard
        return int(index), int(count)
    except (TypeError, ValueError):
        raise ValueError(f"shard: expected (i, n) with 0 <= i < n, found {shard!r}") from None


def figure8(
    output: PathLike,
    config: Optional[PathLike] = None,
    quick: bool = False,
    overrides: Optional[Mapping[str, Any]] = None,
    continuous: bool = False,
    continuous_actions: bool = False,
    shard: Optional[Sequence[int]] = None,
) -> Optional[dict]:
    """Runs (or continues) the Figure 8 experiment into the directory ``output``.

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
        continuous_actions: The continuous-action version (not both).
        shard: ``(i, n)``: compute only shard ``i`` of ``n`` (combine the
            shards with ``atx merge``).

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
    text = _core.figure8(
        _path("output", output),
        config=_path("config", config),
        quick=bool(quick),
        overrides=_overrides(overrides),
        continuous=bool(continuous),
        continuous_actions=bool(continuous_actions),
        shard=_shard(shard),
    )
    return None if text is None else json.loads(text)


def sweep(
    output: PathLike,
    config: Optional[PathLike] = None,
    grid: Optional[Mapping[str, Sequence[Any]]] = None,
    overrides: Optional[Mapping[str, Any]] = None,
    quick: bool = False,
    shard: Optional[Sequence[int]] = None,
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
        overrides=_overrides(overrides),
        quick=bool(quick),
        shard=_shard(shard),
    )
    return None if text is None else json.loads(text)
