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
  the designers' set: crossing lava by putting on a ring, killing a
  minotaur with a wand of death, and levitating by wearing boots, whose key
  action (wear) the auxiliary tasks do not use.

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

LEARNER = dict(gamma=0.99, initial_q=0.01, alpha=0.5, epsilon=0.1, max_episode_steps=10_000, eval_horizon=10_000)
AUXILIARY = dict(gamma=0.9, initial_q=0.0, max_episode_steps=10_000)
NOTES = (
    "Every task uses the full keyboard (nle.nethack.ACTIONS, 121 actions); the designers' sets are named "
    "in it by their enum class and member.",
    "One layout per run (FixedLayout), learned by the paper's tabular Q-learner over the state the "
    "feature hook computes; monsters and the rest of the map are not in the state.",
    "The primaries' learner starts slightly optimistic (Q = 0.01: above a step's reward, far below the "
    "goal's 1), so that it explores until it finds the goal and then follows it; re-admitted actions start "
    "at 0, below it. The auxiliary runs discount by 0.9 from Q = 0, as in the MiniGrid study (optimistic "
    "starts keep actions never tried; a discount of 0.99 under the annealed step size let greedy no-ops "
    "collapse runs there).",
)


def _study(name: str, quick: bool, auxiliaries: tuple[tuple[str, str], ...],
           primaries: tuple[tuple[str, str, int, tuple[str, ...], str], ...], features: Any, keys: tuple[str, ...],
           state: str, checkpoint_every: int) -> Study:
    """A MiniHack study: ``auxiliaries`` as (name, environment id),
    ``primaries`` as (name, environment id, episodes, designers' actions,
    where they come from); every task observed through ``keys`` and coded
    by the hook ``features``."""
    scale = 0.1 if quick else 1.0

    def episodes(n: int) -> int:
        return max(20, int(n * scale))

    aux = tuple(Task(n, _maker(env_id, keys), 300 if quick else 1000, features=features, state=state)
                for n, env_id in auxiliaries)
    tasks = tuple(Task(n, _maker(env_id, keys), episodes(budget), features=features, designers=designers,
                       designers_source=source, state=state)
                  for n, env_id, budget, designers, source in primaries)
    return Study(name=name, auxiliaries=aux, primaries=tasks[:1] if quick else tasks, runs=2 if quick else 10,
                 checkpoint_every=checkpoint_every, eval_episodes=1, success=success, learner=LEARNER,
                 auxiliary=AUXILIARY, readmit=dict(initial_q=0.0), auxiliary_layouts=(0,) if quick else (0, 1),
                 notes=NOTES)


def navigation(quick: bool = False) -> Study:
    """The navigation study: from the 5 x 5 rooms to a 15 x 15 room (plain
    and with traps), corridors and a maze; the designers' set is the 8
    compass directions."""
    source = "the 8 compass directions MiniHack's navigation tasks use"
    primaries = tuple((n, f"MiniHack-{n}-v0", budget, COMPASS, source) for n, budget in (
        ("Room-15x15", 100), ("Room-Trap-15x15", 100), ("Corridor-R2", 150), ("MazeWalk-9x9", 150)))
    return _study("minihack-navigation", quick, (("Room-5x5", "MiniHack-Room-5x5-v0"),
                                                  ("Room-Random-5x5", "MiniHack-Room-Random-5x5-v0")),
                  primaries, NAVIGATION_FEATURES, NAV_KEYS, NAV_STATE, checkpoint_every=2)


def skills(quick: bool = False) -> Study:
    """The skill study: from putting on a ring and zapping a wand at a
    monster to tasks that need those skills or others; the designers' set
    is each task's ``-Restricted`` twin's actions."""
    primaries = tuple(
        (n, f"MiniHack-{n}-Full-v0", 200, restricted_actions(n), f"the actions of MiniHack-{n}-Restricted-v0")
        for n in ("LavaCross-Levitate-Ring-Inv", "WoD-Easy", "Levitate-Boots"))
    return _study("minihack-skills", quick, (("Levitate-Ring", "MiniHack-Levitate-Ring-Full-v0"),
                                              ("Freeze-Wand", "MiniHack-Freeze-Wand-Full-v0")),
                  primaries, SKILL_FEATURES, SKILL_KEYS, SKILL_STATE, checkpoint_every=5)
