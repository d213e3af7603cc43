"""Vector environments in ``transfer``, ``solve_auxiliary`` and ``learn``:
stepped in batches, autoreset handled in each of Gymnasium's modes."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import action_transfer as at

from conftest import expected_warnings
from test_callback import Corridor
from test_solution import Line


def corridors(n, mode=AutoresetMode.NEXT_STEP, cells=6):
    return SyncVectorEnv([lambda: gym.wrappers.TimeLimit(Corridor(cells), 50)] * n, autoreset_mode=mode)


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP, AutoresetMode.DISABLED])
def test_a_vector_of_corridors_transfers_the_useful_action(mode):
    kw = dict(episodes=3000, seed=1, gamma=0.9, initial_q=1.0)
    sol = at.solve_auxiliary(corridors(4, mode), **kw)
    assert sol.regular.actions == [2]
    assert 2 in sol.rtp.actions
    d = sol.diagnostics
    # Every episode ends at the goal (4 steps at best) or the 50-step limit.
    assert 3000 <= d["episodes"] < 3004 and d["terminated"] > 0
    assert d["steps"] % 4 == 0  # whole batches of 4 copies
    assert d["curve"][-1]["mean_steps"] == pytest.approx(5.0, abs=1.0)  # near the shortest path
    # Same seed, same set.
    assert at.transfer(corridors(4, mode), method="rtp", **kw) == sol.rtp


def test_a_step_budget_counts_every_copys_steps():
    sol = at.solve_auxiliary(corridors(8), total_timesteps=4000, seed=2)
    assert 4000 <= sol.diagnostics["steps"] < 4008


def test_a_vector_of_boxes_with_bounds():
    vec = SyncVectorEnv([lambda: gym.wrappers.TimeLimit(Line(dim=2), 100)] * 3)
    with expected_warnings("the set keeps 4 of 4 actions"):
        sol = at.solve_auxiliary(vec, episodes=300, seed=1, tiles_per_dim=5, bounds=(0.0, 1.0))
    assert sol.q.shape == (1, 6, 6, 4)
    assert sol.greedy(np.array([0.2, 0.3])) in range(4)


def test_feedback_and_a_stopping_callback():
    seen = []
    sol = at.solve_auxiliary(corridors(4), episodes=500, seed=1, callback=lambda s: seen.append(s["steps"]))
    assert seen and seen[-1] <= sol.diagnostics["steps"]
    with pytest.raises(RuntimeError, match="callback: returned False"):
        at.transfer(corridors(4), episodes=10**6, seed=1, callback=lambda s: s["steps"] < 1000)


class Broken(Corridor):
    def step(self, action):
        if self.np_random.random() < 0.01:
            raise KeyError("the copy broke")
        return super().step(action)


class Escaping(Corridor):
    def step(self, action):
        s, r, term, trunc, info = super().step(action)
        return 17, r, term, trunc, info  # outside Discrete(6)


def test_a_copy_that_fails_or_escapes_its_space_is_named():
    with pytest.raises(KeyError, match="the copy broke"):
        at.transfer(SyncVectorEnv([lambda: gym.wrappers.TimeLimit(Broken(), 50)] * 2), episodes=1000)
    with pytest.raises(ValueError, match=r"^env: the observation of copy 0 from env.step\(\) of batch 1 is 17"):
        at.transfer(SyncVectorEnv([lambda: gym.wrappers.TimeLimit(Escaping(), 50)] * 2), episodes=10)


def test_learn_on_a_vector_environment_scores_at_the_checkpoints():
    s = at.ActionSet(at.ActionSpace.plain(8), [0, 1, 2])
    kw = dict(episodes=200, runs=2, checkpoint_every=50, initial_q=1.0, eval_episodes=2, seed=3)
    curves = at.learn(corridors(4), s, **kw)
    # Episodes end several to a batch; each checkpoint is scored at the
    # first batch past it and recorded at its own count.
    assert curves.episodes.tolist() == [0, 50, 100, 150, 200]
    assert curves.best[:, -1] == pytest.approx([0.6, 0.6])  # 4 steps of -0.1 and +1
    again = at.learn(corridors(4), s, **kw)
    assert np.array_equal(again.values, curves.values)
    budget = at.learn(corridors(4), s, total_timesteps=1000, runs=1, checkpoint_every=50, eval_episodes=1)
    assert 1000 <= budget.steps < 1004


def test_an_async_vector_environment_needs_an_evaluation_environment():
    vec = gym.vector.AsyncVectorEnv([lambda: gym.wrappers.TimeLimit(Corridor(), 50)] * 2)
    try:
        with pytest.raises(ValueError, match="^eval_env: give one"):
            at.learn(vec, episodes=10)
        curves = at.learn(vec, episodes=20, checkpoint_every=10, eval_env=gym.wrappers.TimeLimit(Corridor(), 50),
                          eval_episodes=1)
        assert curves.episodes.tolist() == [0, 10, 20]
        sol = at.solve_auxiliary(vec, episodes=300, seed=1, rtp=False)
        assert sol.diagnostics["episodes"] >= 300
    finally:
        vec.close()


def test_copies_with_a_box_of_several_dimensions_are_flattened():
    def line(shape):
        return lambda: gym.wrappers.ReshapeObservation(gym.wrappers.TimeLimit(Line(dim=2), 100), shape)

    with expected_warnings("the set keeps 4 of 4 actions"):
        flat = at.solve_auxiliary(SyncVectorEnv([line((2,))] * 2), episodes=200, seed=1, tiles_per_dim=4)
        shaped = at.solve_auxiliary(SyncVectorEnv([line((1, 2))] * 2), episodes=200, seed=1, tiles_per_dim=4)
    assert shaped.rtp == flat.rtp and np.array_equal(shaped.q, flat.q)
    assert shaped.greedy(np.array([[0.2, 0.7]])) == flat.greedy(np.array([0.2, 0.7]))
