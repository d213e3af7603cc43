"""A failed auxiliary run is named, as a TransferWarning and in the
diagnostics: small environments built to fail one way each (a collapse, a
greedy policy that never terminates, values tied across the actions, a set
of every action), and a corridor learned well that raises none of it."""

from __future__ import annotations

import json
import time

import gymnasium as gym
import numpy as np
import pytest

import action_transfer as at

from conftest import expected_warnings

COLLAPSED = r"^the auxiliary run collapsed: its return reached "
NEVER_TERMINATES = r"^the learned greedy policy reached no terminal state in 5 evaluation rollouts"
TIED = r"^at \d+ of the \d+ states the set is taken over \(\d+%\) every action's value is within"
KEEPS_ALL = r"^the set keeps 3 of 3 actions \(100%\)"


class Corridor(gym.Env):
    """Cells ``0..n-1`` from cell 0; action ``a`` moves by ``moves[a]``;
    reaching the last cell ends the episode with ``goal`` (for the first
    ``pays_for`` episodes, then 0), every other step gives ``step``. The
    seeds its resets were given are kept in ``seeds``."""

    def __init__(self, n=6, moves=(-1, 0, 1), goal=1.0, step=-0.1, pays_for=None):
        self.n, self.moves, self.goal, self.step_reward, self.pays_for = n, moves, goal, step, pays_for
        self.observation_space = gym.spaces.Discrete(n)
        self.action_space = gym.spaces.Discrete(len(moves))
        self.seeds = []

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.seeds.append(seed)
        self.s = 0
        return self.s, {}

    def step(self, action):
        self.s = max(0, min(self.n - 1, self.s + self.moves[int(action)]))
        if self.s < self.n - 1:
            return self.s, self.step_reward, False, False, {}
        pays = self.pays_for is None or len(self.seeds) <= self.pays_for
        return self.s, (self.goal if pays else 0.0), True, False, {}


class Balance(gym.Env):
    """A pole to keep upright: positions 0..4 from 2, actions move by -1, 0,
    +1; reaching 0 or 4 is a fall (terminal, 0), the centre pays 1, either
    side 0.5. Terminating is failure here."""

    observation_space = gym.spaces.Discrete(5)
    action_space = gym.spaces.Discrete(3)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.s = 2
        return self.s, {}

    def step(self, action):
        self.s += int(action) - 1
        fell = self.s in (0, 4)
        return self.s, (0.0 if fell else 1.0 if self.s == 2 else 0.5), fell, False, {}


def limited(env, steps=50):
    return gym.wrappers.TimeLimit(env, steps)


def test_a_corridor_learned_well_raises_none_of_them():
    env = limited(Corridor(moves=(-1, 0, 1, 0, 0, 0, 0, 0)))
    with expected_warnings():
        rtp = at.transfer(env, episodes=400, seed=1, gamma=0.9, initial_q=1.0, max_episode_steps=50)
    d = rtp.diagnostics
    assert d["warnings"] == []
    assert d["collapse"] is None
    # Five greedy rollouts, each the shortest way: 4 steps of -0.1 and +1.
    assert d["rollouts"] == {"episodes": 5, "terminated": 5, "max_steps": 50, "mean_return": pytest.approx(0.6),
                             "mean_steps": 5.0}
    assert d["ties"]["tied"] == 0 and d["ties"]["points"] == 5
    assert d["terminated_return"] > 0


def test_a_run_that_falls_far_below_its_best_is_named_collapsed():
    # The goal pays 10 for 300 episodes, then nothing: the return reaches
    # about 9.5 and falls below 0; the stale values then keep the greedy
    # policy from the goal, and keep every action.
    env = limited(Corridor(goal=10.0, pays_for=300))
    with expected_warnings(COLLAPSED, NEVER_TERMINATES, KEEPS_ALL) as caught:
        rtp = at.transfer(env, episodes=600, seed=1, gamma=0.9, initial_q=1.0, max_episode_steps=50)
    c = rtp.diagnostics["collapse"]
    assert c["window"] == 10
    assert c["best_return"] > 9.0 and c["last_return"] < 0.0
    assert c["best_episodes"][1] <= 300 and c["last_episodes"] == [541, 600]
    message = next(str(w.message) for w in caught if "collapsed" in str(w.message))
    assert f"reached {c['best_return']:.3f} (mean of episodes {c['best_episodes'][0]}-{c['best_episodes'][1]})" in message
    assert f"average {c['last_return']:.3f} (episodes 541-600)" in message
    # The same corridor with a goal that always pays: no collapse.
    with expected_warnings():
        sound = at.transfer(limited(Corridor(goal=10.0)), episodes=600, seed=1, gamma=0.9, initial_q=1.0,
                            max_episode_steps=50)
    assert sound.diagnostics["collapse"] is None


def test_a_greedy_policy_that_never_terminates_is_named():
    # Values far above any return and a discount near 1: staying keeps its
    # optimistic value while the way into the goal learns its true one, so
    # the greedy policy loops, its values all about 10 (tied).
    env = limited(Corridor(goal=1.0, step=0.0))
    with expected_warnings(NEVER_TERMINATES, TIED, KEEPS_ALL) as caught:
        rtp = at.transfer(env, episodes=300, seed=1, gamma=0.999, initial_q=10.0, max_episode_steps=50)
    d = rtp.diagnostics
    assert d["terminated"] > 0 and d["terminated_return"] == 1.0
    assert d["rollouts"] == {"episodes": 5, "terminated": 0, "max_steps": 50, "mean_return": 0.0, "mean_steps": 50.0}
    message = next(str(w.message) for w in caught if "rollouts" in str(w.message))
    assert "of up to 50 steps (mean return 0.000, where the run's episodes that did terminate averaged 1.000)" in message


def test_rollouts_that_never_fall_are_no_failure():
    # Balance's terminal states are falls: a greedy policy that never
    # terminates is the one that balances. (Each action is optimal
    # somewhere: back to the centre from either side, and staying there.)
    with expected_warnings(KEEPS_ALL):
        rtp = at.transfer(limited(Balance()), episodes=300, seed=1, gamma=0.9, max_episode_steps=50)
    d = rtp.diagnostics
    assert d["rollouts"]["terminated"] == 0 and d["rollouts"]["mean_return"] == 50.0
    assert d["terminated_return"] < 50.0


def test_the_rollouts_reset_the_env_with_a_seed_of_their_own():
    env = Corridor(moves=(-1, 0, 1, 0, 0, 0, 0, 0))
    with expected_warnings():
        at.transfer(limited(env), episodes=100, seed=4, gamma=0.9, initial_q=1.0, max_episode_steps=50)
    # The run's first reset is seeded from its stream, its other 99 are not;
    # then the five rollouts, the first seeded from a stream of their own.
    assert len(env.seeds) == 105
    learned, rolled = env.seeds[:100], env.seeds[100:]
    assert learned[0] is not None and learned[1:] == [None] * 99
    assert rolled[0] is not None and rolled[0] != learned[0] and rolled[1:] == [None] * 4
    # A run from the same seed learns the same set and rolls out the same.
    again = Corridor(moves=(-1, 0, 1, 0, 0, 0, 0, 0))
    with expected_warnings():
        at.transfer(limited(again), episodes=100, seed=4, gamma=0.9, initial_q=1.0, max_episode_steps=50)
    assert again.seeds == env.seeds


def test_values_tied_across_the_actions_are_named():
    # Four actions that all move right, and no reward: every value stays 0.
    env = limited(Corridor(n=6, moves=(1, 1, 1, 1), goal=0.0, step=0.0))
    with expected_warnings(TIED) as caught:
        rtp = at.transfer(env, episodes=200, seed=1, max_episode_steps=50)
    t = rtp.diagnostics["ties"]
    assert (t["points"], t["tied"], t["spread"]) == (5, 5, 0.0)
    assert t["step_size"] == pytest.approx(0.005)
    assert str(caught[0].message).startswith("at 5 of the 5 states the set is taken over (100%)")
    assert "step size 5.00e-3" in str(caught[0].message)


def test_a_set_of_every_action_is_named_at_seven_actions():
    # A short optimistic run on seven actions, as a MiniGrid task's: every
    # action is greedy somewhere, and the greedy policy wanders.
    env = limited(Corridor(n=8, moves=(-1, 0, 1, 0, 0, 0, 0), goal=1.0, step=0.0), 30)
    with expected_warnings(r"^the set keeps 7 of 7 actions \(100%\)", NEVER_TERMINATES):
        rtp = at.transfer(env, episodes=30, seed=1, initial_q=1.0, max_episode_steps=30)
    assert len(rtp) == 7


def test_the_diagnostics_are_saved_and_loaded_with_a_solution(tmp_path):
    env = limited(Corridor(goal=1.0, step=0.0))
    with expected_warnings(NEVER_TERMINATES, TIED, KEEPS_ALL):
        sol = at.solve_auxiliary(env, episodes=300, seed=1, gamma=0.999, initial_q=10.0, max_episode_steps=50)
    sol.save(tmp_path / "s.npz")
    back = at.AuxiliarySolution.load(tmp_path / "s.npz")
    assert back.diagnostics == sol.diagnostics
    assert back.diagnostics["rollouts"]["terminated"] == 0
    assert back.warnings == sol.warnings
    # A damaged part is one ValueError naming the file and the field.
    with np.load(tmp_path / "s.npz") as doc:
        meta, q = json.loads(str(doc["meta"])), np.asarray(doc["q"])
    d = meta["diagnostics"]
    collapse = {"window": 10, "first_return": 0.0, "best_return": 1.0, "best_episodes": [1, 30],
                "last_return": 0.0, "last_episodes": [271, 300]}
    cases = [
        ({"rollouts": {**d["rollouts"], "terminated": 6}}, "meta.diagnostics.rollouts.terminated: 6 of 5 episodes"),
        ({"rollouts": {**d["rollouts"], "mean_steps": -1}}, "meta.diagnostics.rollouts.mean_steps: expected a number in"),
        ({"rollouts": {**d["rollouts"], "x": 1}}, "meta.diagnostics.rollouts: unknown key 'x'"),
        ({"ties": {**d["ties"], "tied": 99}}, "meta.diagnostics.ties.tied: 99 of 5 points"),
        ({"ties": {**d["ties"], "spread": "x"}}, "meta.diagnostics.ties.spread: expected a number, found 'x'"),
        ({"terminated_return": "x"}, "meta.diagnostics.terminated_return: expected a number, found 'x'"),
        ({"collapse": {**collapse, "window": 1}}, "meta.diagnostics.collapse.window: expected an integer of at least 2"),
        ({"collapse": {**collapse, "last_episodes": [300]}}, "meta.diagnostics.collapse.last_episodes: expected [first,"),
        ({"collapse": {**collapse, "best_episodes": [30, 1]}}, "meta.diagnostics.collapse.best_episodes[1]: expected an"),
    ]
    for i, (change, message) in enumerate(cases):
        bad = tmp_path / f"bad{i}.npz"
        np.savez(bad, q=q, meta=np.asarray(json.dumps({**meta, "diagnostics": {**d, **change}})))
        with pytest.raises(ValueError) as e:
            at.AuxiliarySolution.load(bad)
        assert str(e.value).startswith(f"{bad}: ") and message in str(e.value), (change, str(e.value))
    # A solution saved before these parts existed still loads.
    old = tmp_path / "old.npz"
    older = {k: v for k, v in d.items() if k not in ("terminated_return", "collapse", "rollouts", "ties")}
    np.savez(old, q=q, meta=np.asarray(json.dumps({**meta, "diagnostics": older})))
    assert at.AuxiliarySolution.load(old).diagnostics == older


def test_a_vector_environment_rolls_out_one_episode_per_copy():
    copies = gym.vector.SyncVectorEnv([lambda: limited(Corridor(moves=(-1, 0, 1, 0, 0, 0, 0, 0)))] * 3)
    with expected_warnings():
        rtp = at.transfer(copies, episodes=400, seed=1, gamma=0.9, initial_q=1.0, max_episode_steps=50)
    assert rtp.diagnostics["rollouts"] == {"episodes": 3, "terminated": 3, "max_steps": 50,
                                           "mean_return": pytest.approx(0.6), "mean_steps": 5.0}
    looping = gym.vector.SyncVectorEnv([lambda: limited(Corridor(goal=1.0, step=0.0))] * 2)
    with expected_warnings(r"^the learned greedy policy reached no terminal state in 2 evaluation rollouts", TIED,
                           KEEPS_ALL):
        at.transfer(looping, episodes=300, seed=1, gamma=0.999, initial_q=10.0, max_episode_steps=50)


class SlowAfter(Corridor):
    """The corridor learned well, whose copies share a count of their
    steps: step ``after + 1`` (the first rollout's, in a run of ``after``
    steps) takes 0.2 s, long enough for a callback's next report, were the
    rollouts counted as the run's."""

    def __init__(self, after, count):
        super().__init__(moves=(-1, 0, 1, 0, 0, 0, 0, 0))
        self.after, self.count = after, count

    def step(self, action):
        self.count[0] += 1
        if self.count[0] == self.after + 1:
            time.sleep(0.2)
        return super().step(action)


@pytest.mark.parametrize("copies", [None, 2])
def test_a_callback_sees_none_of_the_rollouts(copies):
    def make(after):
        count = [0]
        if copies is None:
            return limited(SlowAfter(after, count))
        return gym.vector.SyncVectorEnv([lambda: limited(SlowAfter(after, count))] * copies)

    kwargs = dict(episodes=100, seed=1, gamma=0.9, initial_q=1.0, max_episode_steps=50)
    with expected_warnings():
        steps = at.transfer(make(-1), **kwargs).diagnostics["steps"]
    seen = []

    def callback(stats):
        seen.append((stats["steps"], stats["episodes"]))
        return True

    with expected_warnings():
        rtp = at.transfer(make(steps), callback=callback, **kwargs)
    d = rtp.diagnostics
    assert d["steps"] == steps
    assert d["rollouts"]["terminated"] == d["rollouts"]["episodes"] == (5 if copies is None else copies)
    assert seen and max(s for s, _ in seen) <= steps
    assert max(e for _, e in seen) <= d["episodes"] + (copies or 0)
