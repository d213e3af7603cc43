"""The MiniGrid study: sets transferred from small empty rooms, learned on
larger rooms, four rooms and the door-and-key tasks.

MiniGrid's seven actions are left, right, forward, pickup, drop, toggle and
done; navigation needs the first three, the door-and-key tasks pickup and
toggle as well.

State. A tabular learner needs the state, and MiniGrid's observation is an
egocentric 7 x 7 view that does not contain the agent's position.
:class:`CompactState` gives the state instead: the agent's cell and
direction, the type of the object it carries, and the state of every door
(open, closed or locked), as one index.

Layouts. Every task is learned on one layout (:class:`CompactState` resets
with the layout's seed every episode): a table over positions cannot
generalise across layouts. Run ``i`` of every set faces layout ``i``, so
the study averages over layouts and every set meets the same ones.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from ._study import Study, Task, require

#: The object types an agent can carry, in index order (none first).
CARRIED = (None, "key", "ball", "box")
#: The states of a door, in index order.
DOOR_STATES = ("open", "closed", "locked")
#: The most states the index may count (a table over more could not be
#: allocated within the learner's limits).
MAX_STATES = 2**31


class CompactState(gym.Wrapper):
    """A MiniGrid environment on one layout, observed as its compact state.

    Every ``reset`` resets the environment with the seed ``layout`` (the
    seed given to ``reset`` is ignored: the layout is the wrapper's), so
    every episode starts from the same layout. The observation is one index
    in ``Discrete(width * height * 4 * 4 * 3**doors)``: the agent's cell
    ``(x, y)``, its direction, the type of the object it carries (none,
    key, ball, box) and the state of each door of the layout (open, closed,
    locked), in that order of significance from last to first.

    Args:
        env: A MiniGrid environment (``gymnasium.make("MiniGrid-...")``).
        layout: The seed of the layout, an integer.

    Raises:
        ValueError: the layout has so many doors that the index would count
            more than ``MAX_STATES`` states.
    """

    def __init__(self, env: gym.Env, layout: int) -> None:
        super().__init__(env)
        self.layout = int(layout)
        super().reset(seed=self.layout)
        core = env.unwrapped
        self._width, self._height = core.width, core.height
        self._doors = [(x, y) for x in range(core.width) for y in range(core.height)
                       if getattr(core.grid.get(x, y), "type", None) == "door"]
        n = self._width * self._height * 4 * len(CARRIED) * len(DOOR_STATES) ** len(self._doors)
        if n > MAX_STATES:
            raise ValueError(f"env: {len(self._doors)} doors on a {self._width} x {self._height} grid make {n:,} "
                             f"states, more than CompactState codes ({MAX_STATES:,})")
        self.observation_space = gym.spaces.Discrete(n)

    def state(self) -> int:
        """The current state's index."""
        core = self.env.unwrapped
        x, y = (int(v) for v in core.agent_pos)
        carried = core.carrying.type if core.carrying is not None else None
        index = ((y * self._width + x) * 4 + int(core.agent_dir)) * len(CARRIED)
        index += CARRIED.index(carried) if carried in CARRIED else 0
        for dx, dy in self._doors:
            door = core.grid.get(dx, dy)
            status = "open" if door is None or door.is_open else "locked" if door.is_locked else "closed"
            index = index * len(DOOR_STATES) + DOOR_STATES.index(status)
        return index

    def reset(self, *, seed: Any = None, options: Any = None) -> tuple[int, dict[str, Any]]:
        _, info = self.env.reset(seed=self.layout, options=options)
        return self.state(), info

    def step(self, action: Any) -> tuple[int, float, bool, bool, dict[str, Any]]:
        _, reward, terminated, truncated, info = self.env.step(action)
        return self.state(), float(reward), bool(terminated), bool(truncated), info


def success(reward: Any, terminated: bool, truncated: bool, info: Any) -> bool:
    """MiniGrid's goal: an episode that terminates with a positive reward
    (reaching the goal; its ``info`` says nothing)."""
    return bool(terminated and reward > 0)


def _maker(env_id: str, **kwargs: Any) -> Any:
    def make(layout: int) -> gym.Env:
        require("minigrid")
        return CompactState(gym.make(env_id, **kwargs), layout)

    make.__qualname__ = f"make({env_id})"
    return make


NAVIGATION = ("left", "right", "forward")
DOOR_AND_KEY = ("left", "right", "forward", "pickup", "toggle")
STATE = "agent cell, direction, carried object, door states (CompactState)"


def study(quick: bool = False) -> Study:
    """The MiniGrid study (``quick``: a smaller form that runs in about a
    minute, for CI)."""
    scale = 0.1 if quick else 1.0

    def episodes(n: int) -> int:
        return max(20, int(n * scale))

    auxiliaries = tuple(
        Task(name, _maker(f"MiniGrid-{name}-v0"), 300 if quick else 1000, state=STATE)
        for name in ("Empty-5x5", "Empty-6x6", "Empty-Random-5x5")
    )
    nav = "MiniGrid's navigation actions (the task needs no others)"
    doorkey = "navigation plus pickup and toggle (the task's documented mission: pick up the key, open the door)"
    primaries = [
        Task("Empty-16x16", _maker("MiniGrid-Empty-16x16-v0"), episodes(400), designers=NAVIGATION,
             designers_source=nav, state=STATE),
        Task("FourRooms", _maker("MiniGrid-FourRooms-v0"), episodes(600), designers=NAVIGATION,
             designers_source=nav, state=STATE),
        Task("DoorKey-5x5", _maker("MiniGrid-DoorKey-5x5-v0"), episodes(300), designers=DOOR_AND_KEY,
             designers_source=doorkey, state=STATE),
        Task("DoorKey-8x8", _maker("MiniGrid-DoorKey-8x8-v0"), episodes(400), designers=DOOR_AND_KEY,
             designers_source=doorkey, state=STATE),
    ]
    if quick:
        primaries = primaries[:1] + primaries[2:3]
    return Study(
        name="minigrid",
        auxiliaries=auxiliaries,
        primaries=tuple(primaries),
        runs=2 if quick else 10,
        auxiliary_layouts=(0,) if quick else (0, 1),
        checkpoint_every=10,
        eval_episodes=1,
        success=success,
        learner=dict(gamma=0.99, initial_q=0.01, alpha=0.5, epsilon=0.1, max_episode_steps=10_000,
                     eval_horizon=10_000),
        auxiliary=dict(gamma=0.9, initial_q=0.0, max_episode_steps=10_000),
        readmit=dict(initial_q=0.0),
        notes=(
            "One layout per run (CompactState resets with the layout's seed), so one greedy scoring episode "
            "is exact: the dynamics are deterministic given the layout.",
            "The learner starts slightly optimistic (Q = 0.01, above the zero reward of every step but the last "
            "and far below what reaching the goal is worth), so that it explores systematically until it finds "
            "the goal and then follows it; re-admitted actions start at 0, below it. (Q = 1 explores the whole "
            "state space first and had not solved Empty-16x16 in 300 episodes; Q = 0 leaves the greedy policy "
            "turning left, the first of tied actions.)",
            "The auxiliary runs discount by 0.9 and start at Q = 0. At 0.99 their annealed step size (down to "
            "0.005) lets a no-op action (pickup, drop, toggle, done in an empty room) that became greedy decay "
            "only by 0.005 x 1% a step while the agent repeats it, so the runs collapsed (return 0.92, then "
            "0.04; every action tied at the start state) and kept all seven actions; the collapse warning said "
            "so. Optimistic starts kept actions never tried.",
            "Reward as MiniGrid gives it: 1 - 0.9 x steps / max_steps at the goal, 0 otherwise; success is "
            "reaching the goal.",
        ),
    )

