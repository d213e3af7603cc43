"""The MiniHack studies, with the full NetHack keyboard (``nle.nethack.ACTIONS``,
121 actions) as the action space of every task.

Two families, each its own study with its own auxiliary tasks:

* **Navigation.** Auxiliary: the 5 x 5 rooms (fixed and random start).
  Primaries: a 15 x 15 room, the same with traps, corridors, a maze. The
  designers' set is the 8 compass directions, the action set MiniHack's
  navigation tasks come with.
* **Skills.** Auxiliary: putting on a ring and zapping a wand at a monster
  (``Levitate-Ring``, ``Freeze-Wand``). Primaries: tasks that need more than
  movement, each with a ``-Restricted`` twin whose hand-picked actions are
  the designers' set: wearing boots, crossing lava with a ring already
  worn... and two whose key skill the auxiliary tasks do not show
  (quaffing a potion, wearing boots), the honest negative cases.

State. The tabular learner's state is computed from the observation by a
feature hook: the agent's cell from ``blstats`` (navigation), plus, for the
skills, whether it levitates, how many items it carries beyond the five
every skill task starts with, and the current message (a prompt such as
"What do you want to zap?" changes what a key does), hashed into 8 classes.

Layouts. MiniHack draws a new layout at every reset. Every task here is
learned on one layout: :class:`FixedLayout` seeds NetHack's generators with
the layout's seed before every reset. Run ``i`` of every set faces layout
``i``.
"""

from __future__ import annotations

import zlib
from typing import Any

import gymnasium as gym
import numpy as np

from ._study import Study, Task, require

#: The dungeon's width and height in cells (NetHack's map).
COLUMNS, ROWS = 79, 21
#: Message classes of the skill state (0 is no message).
MESSAGE_CLASSES = 8
#: Items carried beyond the starting five, counted up to this.
EXTRA_ITEMS = 2
#: Skill tasks start with five items (weapon, sling, stones, rocks, armour).
STARTING_ITEMS = 5


class FixedLayout(gym.Wrapper):
    """A NetHack (NLE, MiniHack) environment that starts every episode on
    the layout of one seed: before each ``reset`` it seeds NetHack's core
    and display generators with ``layout`` (``env.unwrapped.seed(layout,
    layout, reseed=False)``), so the level and the game's randomness repeat
    from episode to episode. The seed given to ``reset`` is ignored.

    It also ends an episode (truncated, with reward 0, the last
    observation and ``info["undecodable_message"] = True``) at a step that
    MiniHack's reward manager cannot finish: MiniHack 1.0.2 decodes the
    game's message as strict UTF-8, and a meta key of the full keyboard
    typed at a text prompt echoes a byte that is not (``0xf4``), which
    raises ``UnicodeDecodeError`` inside ``step``. ``undecodable`` counts
    them.

    Args:
        env: An NLE or MiniHack environment.
        layout: The seed, an integer from 0.
    """

    def __init__(self, env: gym.Env, layout: int) -> None:
        super().__init__(env)
        self.layout = int(layout)
        self.undecodable = 0
        self._last: Any = None

    def reset(self, *, seed: Any = None, options: Any = None) -> Any:
        self.env.unwrapped.seed(self.layout, self.layout, False)
        observation, info = self.env.reset(options=options)
        self._last = observation
        return observation, info

    def step(self, action: Any) -> Any:
        try:
            out = self.env.step(action)
        except UnicodeDecodeError:
            self.undecodable += 1
            return self._last, 0.0, False, True, {"undecodable_message": True}
        self._last = out[0]
        return out


def position(observation: Any) -> list[int]:
    """The agent's cell from ``blstats`` as one feature index in
    ``range(COLUMNS * ROWS)``."""
    x, y = int(observation["blstats"][0]), int(observation["blstats"][1])
    return [y * COLUMNS + x]


def skill_state(observation: Any) -> list[int]:
    """The skill tasks' state as one feature index: the agent's cell,
    levitating (or flying) or not, the items carried beyond the starting
    five (0 to ``EXTRA_ITEMS``), and the message's class (0 for none, else
    1 + its CRC-32 modulo ``MESSAGE_CLASSES - 1``)."""
    from nle import nethack

    (cell,) = position(observation)
    condition = int(observation["blstats"][nethack.NLE_BL_CONDITION])
    floating = int(bool(condition & (nethack.BL_MASK_LEV | nethack.BL_MASK_FLY)))
    items = int(np.count_nonzero(observation["inv_letters"]))
    extra = min(max(items - STARTING_ITEMS, 0), EXTRA_ITEMS)
    message = bytes(observation["message"]).rstrip(b"\0")
    kind = 0 if not message else 1 + zlib.crc32(message) % (MESSAGE_CLASSES - 1)
    return [((cell * 2 + floating) * (EXTRA_ITEMS + 1) + extra) * MESSAGE_CLASSES + kind]


#: The feature hooks, as ``transfer`` and ``learn`` take them.
NAVIGATION_FEATURES = (position, COLUMNS * ROWS, 1)
SKILL_FEATURES = (skill_state, COLUMNS * ROWS * 2 * (EXTRA_ITEMS + 1) * MESSAGE_CLASSES, 1)
#: The 8 compass directions, as the full keyboard names them.
COMPASS = tuple(f"CompassDirection.{d}" for d in ("N", "E", "S", "W", "NE", "SE", "SW", "NW"))


def _maker(env_id: str, keys: tuple[str, ...]) -> Any:
    def make(layout: int) -> gym.Env:
        require("minihack")
        from nle import nethack

        env = gym.make(env_id, actions=nethack.ACTIONS, observation_keys=keys)
        return FixedLayout(env, layout)

    make.__qualname__ = f"make({env_id})"
    return make


def restricted_actions(name: str) -> tuple[str, ...]:
    """The action names of the ``-Restricted`` twin of the skill task
    ``name`` (``"Levitate-Boots"``), as the full keyboard names them."""
    require("minihack")
    env = gym.make(f"MiniHack-{name}-Restricted-v0")
    names = tuple(f"{type(a).__name__}.{a.name}" for a in env.unwrapped.actions)
    env.close()
    return names


def success(reward: Any, terminated: bool, truncated: bool, info: Any) -> bool:
    """MiniHack's goal: an episode that terminates with a positive reward
    (the task's reward for success; dying gives none)."""
    return bool(terminated and reward > 0)


NAV_KEYS = ("blstats",)
SKILL_KEYS = ("blstats", "message", "inv_letters")
NAV_STATE = "the agent's cell (position from blstats)"
SKILL_STATE = ("the agent's cell, levitating or not, items carried beyond the starting five (0-2), "
               "the message hashed into 8 classes")

LEARNER = dict(gamma=0.99, initial_q=1.0, alpha=0.5, epsilon=0.1, max_episode_steps=10_000, eval_horizon=10_000)
AUXILIARY = dict(gamma=0.99, initial_q=1.0, max_episode_steps=10_000)
NOTES = (
    "Every task uses the full keyboard (nle.nethack.ACTIONS, 121 actions); the designers' sets are named "
    "in it by their enum class and member.",
    "One layout per run (FixedLayout), learned by the paper's tabular Q-learner over the state the "
    "feature hook computes; monsters and the rest of the map are not in the state.",
    "The learner starts optimistic (Q = 1, the success reward) so that a sparse reward is found; "
    "re-admitted actions start at 0, below it.",
)


def navigation(quick: bool = False) -> Study:
    """The navigation study."""
    scale = 0.1 if quick else 1.0

    def episodes(n: int) -> int:
        return max(20, int(n * scale))

    auxiliaries = tuple(
        Task(name, _maker(f"MiniHack-{name}-v0", NAV_KEYS), episodes(1000), features=NAVIGATION_FEATURES,
             state=NAV_STATE)
        for name in ("Room-5x5", "Room-Random-5x5")
    )
    source = "the 8 compass directions MiniHack's navigation tasks use"
    names = ("Room-15x15", "Room-Trap-15x15", "Corridor-R2", "MazeWalk-9x9")
    budgets = (100, 100, 150, 150)
    primaries = tuple(
        Task(name, _maker(f"MiniHack-{name}-v0", NAV_KEYS), episodes(budget), features=NAVIGATION_FEATURES,
             designers=COMPASS, designers_source=source, state=NAV_STATE)
        for name, budget in zip(names, budgets)
    )
    if quick:
        primaries = primaries[:1]
    return Study(name="minihack-navigation", auxiliaries=auxiliaries, primaries=primaries,
                 runs=2 if quick else 10, checkpoint_every=2, eval_episodes=1, success=success,
                 learner=LEARNER, auxiliary=AUXILIARY, readmit=dict(initial_q=0.0), notes=NOTES)


def skills(quick: bool = False) -> Study:
    """The skill study."""
    scale = 0.1 if quick else 1.0

    def episodes(n: int) -> int:
        return max(20, int(n * scale))

    auxiliaries = tuple(
        Task(name, _maker(f"MiniHack-{name}-Full-v0", SKILL_KEYS), episodes(1000), features=SKILL_FEATURES,
             state=SKILL_STATE)
        for name in ("Levitate-Ring", "Freeze-Wand")
    )
    names = ("LavaCross-Levitate-Ring-Inv", "WoD-Easy", "Levitate-Boots", "LavaCross-Levitate-Potion-Inv")
    primaries = tuple(
        Task(name, _maker(f"MiniHack-{name}-Full-v0", SKILL_KEYS), episodes(500), features=SKILL_FEATURES,
             designers=restricted_actions(name), designers_source=f"the actions of MiniHack-{name}-Restricted-v0",
             state=SKILL_STATE)
        for name in names
    )
    if quick:
        primaries = primaries[:1]
    return Study(name="minihack-skills", auxiliaries=auxiliaries, primaries=primaries,
                 runs=2 if quick else 10, checkpoint_every=10, eval_episodes=1, success=success,
                 learner=LEARNER, auxiliary=AUXILIARY, readmit=dict(initial_q=0.0), notes=NOTES)

