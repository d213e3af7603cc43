"""The paper's grid worlds as Gymnasium environments.

``GridWorldEnv`` is the discrete grid world of Sherstov & Stone (AAAI-05):
observations are state indices (``Discrete(n_states)``), actions are the 164
pairs ``(d, p)`` of a direction ``d`` in N, S, E, W and ``p`` in 0.50, 0.51,
..., 0.90 (``Discrete(164)``; ``env.unwrapped.actions`` lists each action's
direction and p). Goal and quicksand cells are absorbing (+0.5 and -0.5 per
step forever), so an episode never terminates: it is truncated after 100
steps by the ``TimeLimit`` that ``gymnasium.make`` adds, as in the paper.

``ContinuousGridWorldEnv`` is the continuous-state version: the agent is a
point ``(x, y)`` (``Box``), a move is one cell length with uniform noise, and
entering the goal or quicksand terminates the episode with the absorbing
value folded into that step's reward, so returns equal the discrete task's.

Both step in Rust; ``action_transfer.transfer`` and ``action_transfer.learn``
recognise them and run entirely in Rust, with no Python call per step.
"""

from __future__ import annotations

import os
from typing import Any, NamedTuple, Optional, Union

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import _checks, _core

__all__ = ["Action", "GridWorldEnv", "ContinuousGridWorldEnv", "resolve_map"]


class Action(NamedTuple):
    """One action of the grid world: its index, label, direction and p."""

    index: int
    label: str
    direction: str
    p: Optional[float]


def resolve_map(map: Union[str, os.PathLike]) -> tuple[str, str]:
    """The text and name of a map.

    Args:
        map: A shipped map name (``"primary"``, ``"aux_a"`` ... ``"aux_d"``),
            a path to a map file, or map text (or a JSON MDP).

    Returns:
        tuple[str, str]: ``(text, name)``; ``name`` labels the random streams
        as ``atx transfer`` labels a map file (its stem; ``"map"`` for text).

    Raises:
        ValueError: ``map`` is none of these.
    """
    if isinstance(map, os.PathLike):
        map = os.fspath(map)
    if not isinstance(map, str):
        raise ValueError(f"map: expected a shipped map name, a path or map text, found {type(map).__name__}")
    shipped = _core.shipped_map(map)
    if shipped is not None:
        return shipped, map
    if "\n" not in map and os.path.exists(map):
        # Read as atx reads it: a FIFO, a device or a directory is refused
        # without being opened, and the size is limited before reading.
        text = _core.read_task_file(map)
        return text, os.path.splitext(os.path.basename(map))[0]
    if "\n" in map or map.strip().startswith("{"):
        return map, "map"
    raise ValueError(
        f"map: {map!r} is neither a shipped map ({', '.join(_core.SHIPPED_MAPS)}), "
        "an existing file, nor map text (map text has one line per row)"
    )


class _GridEnvBase(gym.Env):
    metadata = {"render_modes": ["ansi", "rgb_array"], "render_fps": 4}

    core: _core.World

    def __init__(self, core: _core.World, render_mode: Optional[str]) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode: expected one of {self.metadata['render_modes']} or None, found {render_mode!r}")
        self.core = core
        self.render_mode = render_mode
        self.action_space = spaces.Discrete(len(core.action_space))
        self.actions = [
            Action(i, label, direction, p) for i, (label, direction, p) in enumerate(core.action_space.actions)
        ]
        self.gamma = core.gamma
        self._seeded = False

    @property
    def action_transfer_space(self) -> _core.ActionSpace:
        """The action space with each action's direction and p (what
        ``ActionSet`` JSON files name)."""
        return self.core.action_space

    def _seed_core(self, seed: Optional[int]) -> None:
        super().reset(seed=seed)
        if seed is not None or not self._seeded:
            self.core.seed(int(self.np_random.integers(0, 2**63 - 1)))
            self._seeded = True

    def render(self) -> Any:
        if self.render_mode == "ansi":
            return self.core.render_ansi()
        if self.render_mode == "rgb_array":
            data, h, w = self.core.render_rgb(16)
            return np.frombuffer(data, dtype=np.uint8).reshape(h, w, 3).copy()
        return None


class GridWorldEnv(_GridEnvBase):
    """The discrete grid world (see the module docs).

    ``reset(options={"state": s})`` starts in state ``s``.

    Args:
        map: A shipped map name, a path to a map file, or map text (or a JSON
            MDP). Default ``"primary"``.
        render_mode: None (default), ``"ansi"`` or ``"rgb_array"``.

    Raises:
        ValueError: a bad map (the message says why) or render mode.
    """

    def __init__(self, map: Union[str, os.PathLike] = "primary", render_mode: Optional[str] = None) -> None:
        text, name = resolve_map(map)
        super().__init__(_core.World(text, name, continuous=False), render_mode)
        self.observation_space = spaces.Discrete(self.core.n_states)

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict[str, Any]] = None) -> tuple[int, dict[str, Any]]:
        """Starts an episode, in a uniformly random non-wall cell.

        Args:
            seed: Seeds the environment's random stream, or None.
            options: ``{"state": s}`` to start in state ``s``, or None.

        Returns:
            tuple[int, dict]: the state and an empty info dict.

        Raises:
            ValueError: ``s`` is not a state.
        """
        self._seed_core(seed)
        start = (options or {}).get("state")
        return int(self.core.reset(start)), {}

    def step(self, action: Any) -> tuple[int, float, bool, bool, dict[str, Any]]:
        """Takes one action.

        Args:
            action: An action index: an integer (Python or numpy) with
                ``0 <= action < 164``.

        Returns:
            tuple: ``(state, reward, terminated, truncated, info)``;
            ``terminated`` is always False (goal and quicksand are absorbing)
            and ``truncated`` False (the ``TimeLimit`` wrapper truncates).

        Raises:
            ValueError: ``action`` is not an integer in ``Discrete(164)``
                (a float or a bool is refused).
        """
        obs, reward, terminated = self.core.step(_checks.action_index("action", action, self.action_space.n))
        return int(obs), float(reward), bool(terminated), False, {}


class ContinuousGridWorldEnv(_GridEnvBase):
    """The continuous-state grid world (see the module docs).

    ``reset(options={"position": (x, y)})`` starts there.

    Args:
        map: A shipped map name, a path to a map file, or map text. Default
            ``"primary"``.
        render_mode: None (default), ``"ansi"`` or ``"rgb_array"``.
        noise: Half-width of the uniform noise on a move's length, in cell
            lengths (0 to 0.5). Default 0.05.

    Raises:
        ValueError: a bad map, render mode or noise.
    """

    def __init__(
        self,
        map: Union[str, os.PathLike] = "primary",
        render_mode: Optional[str] = None,
        noise: float = 0.05,
    ) -> None:
        text, name = resolve_map(map)
        super().__init__(_core.World(text, name, continuous=True, noise=float(noise)), render_mode)
        rows, cols = self.core.shape
        self.observation_space = spaces.Box(
            low=np.zeros(2), high=np.array([float(cols), float(rows)]), dtype=np.float64
        )

    def reset(
        self, *, seed: Optional[int] = None, options: Optional[dict[str, Any]] = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Starts an episode at a uniformly random point of a random empty cell.

        Args:
            seed: Seeds the environment's random stream, or None.
            options: ``{"position": (x, y)}`` to start there, or None.

        Returns:
            tuple[numpy.ndarray, dict]: the position and an empty info dict.

        Raises:
            ValueError: the position is not in a free cell of the map.
        """
        self._seed_core(seed)
        start = (options or {}).get("position")
        if start is not None:
            start = tuple(float(v) for v in start)
        return np.array(self.core.reset(start), dtype=np.float64), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Takes one action.

        Args:
            action: An action index: an integer (Python or numpy) with
                ``0 <= action < 164``.

        Returns:
            tuple: ``(position, reward, terminated, truncated, info)``;
            ``terminated`` when the agent enters the goal or quicksand (the
            absorbing value folded into the reward).

        Raises:
            ValueError: ``action`` is not an integer in ``Discrete(164)``
                (a float or a bool is refused), or the episode has
                terminated.
        """
        obs, reward, terminated = self.core.step(_checks.action_index("action", action, self.action_space.n))
        return np.array(obs, dtype=np.float64), float(reward), bool(terminated), False, {}
