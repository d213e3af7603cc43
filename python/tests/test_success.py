"""learn()'s success rate and steps at each checkpoint: the share of scoring
episodes that reached the goal (from the env's info or a success= rule),
and the learning steps behind each score."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import action_transfer as at


class Goal(gym.Env):
    """A corridor of `n` cells from cell 0; action 1 moves right, action 0
    stays. Reaching the right end terminates with reward 1; every other
    step gives 0. So an episode's return is 1 exactly when it succeeds, and
    a score (the mean return over the scoring episodes) equals the share
    of them that succeeded. `report` is how the last info says so: under
    "is_success" or "success", as `kind` (bool or float), or not at all."""

    def __init__(self, n=4, report="is_success", kind=bool, slip=0.0):
        self.n, self.report, self.kind, self.slip = n, report, kind, slip
        self.observation_space = gym.spaces.Discrete(n)
        self.action_space = gym.spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.s = 0
        return self.s, {}

    def step(self, action):
        if int(action) == 1 and self.np_random.random() >= self.slip:
            self.s += 1
        done = self.s == self.n - 1
        info = {} if self.report is None else {self.report: self.kind(done)}
        return self.s, (1.0 if done else 0.0), done, False, info


def learned(env, **kw):
    args = dict(episodes=60, runs=3, checkpoint_every=20, initial_q=1.0, gamma=0.9, eval_episodes=6,
                eval_horizon=10, max_episode_steps=10, seed=3)
    args.update(kw)
    return at.learn(gym.wrappers.TimeLimit(env, 10), **args)


def test_success_from_info_is_the_share_of_scoring_episodes_that_reached_the_goal():
    # Slippery moves make some scoring episodes fail within the horizon.
    curves = learned(Goal(slip=0.5))
    assert curves.success is not None and curves.success.shape == curves.values.shape
    # Return 1 exactly on success: the score is the success share.
    np.testing.assert_array_equal(curves.success, curves.values)
    assert 0.0 < curves.success.mean() < 1.0
    np.testing.assert_allclose(curves.success_mean, curves.success.mean(axis=0))
    expected_se = curves.success.std(axis=0, ddof=1) / np.sqrt(3)
    np.testing.assert_allclose(curves.success_std_error, expected_se)


@pytest.mark.parametrize("report,kind", [("success", bool), ("is_success", float), ("success", np.bool_)])
def test_success_keys_and_kinds(report, kind):
    curves = learned(Goal(slip=0.5, report=report, kind=kind))
    np.testing.assert_array_equal(curves.success, curves.values)


def test_a_success_rule_judges_the_last_step():
    calls = []

    def rule(reward, terminated, truncated, info):
        calls.append((terminated, truncated))
        return bool(terminated and reward > 0)

    ruled = learned(Goal(slip=0.5, report=None), success=rule)
    from_info = learned(Goal(slip=0.5))
    np.testing.assert_array_equal(ruled.success, from_info.success)
    np.testing.assert_array_equal(ruled.values, from_info.values)
    # Called once per scoring episode: 3 runs x 4 checkpoints x 6 episodes.
    assert len(calls) == 3 * 4 * 6


def test_no_success_entry_gives_no_success_curve_and_the_same_scores():
    plain = learned(Goal(slip=0.5, report=None))
    assert plain.success is None and plain.success_mean is None
    with pytest.raises(ValueError, match="no success curve"):
        plain.episodes_to(0.5)
    np.testing.assert_array_equal(plain.values, learned(Goal(slip=0.5)).values)


def test_episodes_and_steps_to_a_success_level():
    curves = learned(Goal())
    mean = curves.success_mean
    assert mean[0] == 0.0  # untrained: every action ties, the greedy one stays
    first = int(np.flatnonzero(mean >= 0.9)[0])
    assert curves.episodes_to(0.9) == curves.episodes[first]
    assert curves.steps_to(0.9) == pytest.approx(curves.checkpoint_steps[:, first].mean())
    assert curves.episodes_to(1.0) is not None
    for bad in (-0.1, 1.5, float("nan")):
        with pytest.raises(ValueError, match="level"):
            curves.episodes_to(bad)


def test_checkpoint_steps_count_the_learning_steps():
    curves = learned(Goal(slip=0.3))
    steps = curves.checkpoint_steps
    assert steps.dtype == np.int64 and steps.shape == curves.values.shape
    assert (steps[:, 0] == 0).all()
    assert (np.diff(steps, axis=1) > 0).all()
    # Every learning step is counted once, scoring episodes not at all.
    assert steps[:, -1].sum() == curves.steps
    np.testing.assert_allclose(curves.mean_steps, steps.mean(axis=0))


def test_checkpoint_steps_under_a_step_budget():
    curves = learned(Goal(slip=0.3), episodes=None, total_timesteps=150)
    # Runs end at different episodes; the curves keep the checkpoints every
    # run reached, so the last one is at most each run's end (the budget
    # plus under one episode of 10 steps).
    assert (curves.checkpoint_steps[:, -1] < 150 + 10).all()
    assert (np.diff(curves.checkpoint_steps, axis=1) > 0).all()
    assert curves.checkpoint_steps[:, -1].sum() <= curves.steps


def test_checkpoint_steps_on_a_vector_env():
    envs = gym.vector.SyncVectorEnv([lambda: gym.wrappers.TimeLimit(Goal(slip=0.3), 10) for _ in range(2)])
    curves = at.learn(envs, episodes=40, runs=2, checkpoint_every=10, initial_q=1.0, gamma=0.9, eval_episodes=4,
                      eval_horizon=10, max_episode_steps=10, seed=1,
                      eval_env=gym.wrappers.TimeLimit(Goal(slip=0.3), 10))
    assert curves.checkpoint_steps.shape == curves.values.shape
    assert (curves.checkpoint_steps[:, 0] == 0).all()
    assert (np.diff(curves.checkpoint_steps, axis=1) > 0).all()
    np.testing.assert_array_equal(curves.success, curves.values)


def test_checkpoint_steps_on_a_builtin_world():
    env = gym.make("action_transfer/GridWorld-v0", map="primary")
    curves = at.learn(env, episodes=40, runs=2, checkpoint_every=20, seed=1)
    assert curves.success is None
    assert (curves.checkpoint_steps[:, 0] == 0).all()
    assert (np.diff(curves.checkpoint_steps, axis=1) > 0).all()
    assert curves.checkpoint_steps[:, -1].sum() == curves.steps
    with pytest.raises(ValueError, match="success: a built-in world"):
        at.learn(env, episodes=40, success=lambda *a: True)


def test_bad_success_entries_and_rules_are_named():
    with pytest.raises(ValueError, match=r'env: info\["is_success"\] from env.step\(\) at step \d+ of scoring '
                                         r"episode 1 is 'yes', not a bool or a number 0 or 1"):
        learned(Goal(kind=lambda d: "yes"))
    with pytest.raises(ValueError, match=r'info\["success"\] .* is 0.5, not a bool or a number 0 or 1'):
        learned(Goal(report="success", kind=lambda d: 0.5))
    with pytest.raises(ValueError, match="success: must return True or False, found a result that is 1, not a bool"):
        learned(Goal(report=None), success=lambda r, t, tr, i: 1)
    with pytest.raises(ValueError, match="success: expected None or a function"):
        learned(Goal(), success="is_success")


def test_an_exception_in_the_rule_propagates():
    def rule(reward, terminated, truncated, info):
        raise KeyError("boom")

    with pytest.raises(KeyError, match="boom"):
        learned(Goal(report=None), success=rule)
