"""What the package refuses: observations, rewards and actions an
environment or agent gives it, and arguments of the wrong kind. Every
refusal is a ValueError whose message starts with the argument's name."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

import action_transfer as at

from conftest import expected_warnings
from test_callback import Corridor


class Line(gym.Env):
    """A point on [0, 1] moved left (0), kept (1) or moved right (2) by
    0.25; the episode ends at 1. ``bad`` replaces the observation (or the
    reward) returned by ``reset`` (step 0) or by step ``at`` of every
    episode."""

    def __init__(self, bad_observation=None, bad_reward=None, at=3, dtype=np.float64, high=1.0):
        self.observation_space = gym.spaces.Box(0.0, high, (1,), dtype=dtype)
        self.action_space = gym.spaces.Discrete(3)
        self.bad_observation, self.bad_reward, self.at = bad_observation, bad_reward, at
        self.dtype, self.high = dtype, high

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t, self.x = 0, 0.0
        return self._obs(), {}

    def step(self, action):
        self.t += 1
        self.x = min(max(self.x + 0.25 * (int(action) - 1), 0.0), self.high)
        reward = self.bad_reward if self.bad_reward is not None and self.t == self.at else -0.1
        return self._obs(), reward, self.x >= self.high, False, {}

    def _obs(self):
        if self.bad_observation is not None and self.t == self.at:
            return np.array([self.bad_observation], dtype=self.dtype)
        return np.array([self.x], dtype=self.dtype)


def run(call, env, **kwargs):
    env = gym.wrappers.TimeLimit(env, 20)
    if call == "transfer":
        return at.transfer(env, episodes=20, **kwargs)
    return at.learn(env, episodes=20, checkpoint_every=10, eval_episodes=1, **kwargs)


@pytest.mark.parametrize("call", ["transfer", "learn"])
@pytest.mark.parametrize("at_step, where", [(0, r"env\.reset\(\) of (scoring )?episode 1"), (3, r"env\.step\(\) at step 3 of (scoring )?episode 1")])
def test_a_nan_observation_is_refused_naming_the_env_and_the_step(call, at_step, where):
    with pytest.raises(ValueError, match=rf"^env: the observation from {where} has NaN in dimension 0"):
        run(call, Line(bad_observation=np.nan, at=at_step))


def test_a_nan_observation_of_the_evaluation_env_names_eval_env():
    eval_env = gym.wrappers.TimeLimit(Line(bad_observation=np.nan, at=2), 20)
    with pytest.raises(ValueError, match=r"^eval_env: the observation from eval_env\.step\(\) at step 2 of scoring "
                                         r"episode 1 has NaN"):
        at.learn(gym.wrappers.TimeLimit(Line(), 20), episodes=20, checkpoint_every=10, eval_env=eval_env)
    # Without eval_env, policies are scored on a copy of env, which the
    # message names (the first scoring comes before any learning).
    with pytest.raises(ValueError, match=r"^env: the observation from env\.step\(\) at step 2 of scoring episode 1"):
        at.learn(gym.wrappers.TimeLimit(Line(bad_observation=np.nan, at=2), 20), episodes=20, checkpoint_every=10)


@pytest.mark.parametrize("call", ["transfer", "learn"])
@pytest.mark.parametrize("value, side", [(1.0000001, "above the upper bound 1"), (-1e-12, "below the lower bound 0")])
def test_an_observation_outside_the_box_is_refused_not_clipped(call, value, side):
    with pytest.raises(ValueError, match=rf"^env: the observation from env\.step\(\) at step 3 of (scoring )?episode 1 is outside "
                                         rf"the observation space: dimension 0 is .*, {side}"):
        run(call, Line(bad_observation=value))


def test_observations_on_the_bounds_are_accepted_exactly():
    # 0 and 1 themselves, in float32 as declared: no tolerance is needed for
    # an environment that keeps to its Box.
    with expected_warnings("the set keeps 3 of 3 actions"):  # 20 episodes
        run("transfer", Line(bad_observation=1.0, dtype=np.float32))
        run("transfer", Line(bad_observation=0.0, dtype=np.float32))
        # A float32 bound that is not a round number in binary: the
        # observation clipped to it in float32 is inside.
        run("transfer", Line(bad_observation=np.float32(0.7), dtype=np.float32, high=0.7))
    # But 0.7 in float64 is above that bound (float32(0.7) = 0.69999999):
    # outside, as Box.contains has it.
    with pytest.raises(ValueError, match="outside the observation space: dimension 0 is 0.7, above the upper bound 0.699"):
        run("transfer", Line(bad_observation=0.7, dtype=np.float64, high=float(np.float32(0.7))))


def test_a_discrete_observation_out_of_range_names_the_env():
    class Escapes(Corridor):
        def step(self, action):
            obs, r, term, trunc, info = super().step(action)
            return 99, r, term, trunc, info

    with pytest.raises(ValueError, match=r"^env: the observation from env\.step\(\) at step 1 of episode 1 is 99, not in Discrete\(6\)"):
        at.transfer(Escapes(), episodes=5)


@pytest.mark.parametrize("call", ["transfer", "learn"])
@pytest.mark.parametrize("reward, problem", [(np.nan, "is NaN, not a number"), (np.inf, "is inf, not finite"),
                                             (-np.inf, "is -inf, not finite"), (1e308, "is 1e308: with gamma 0.99")])
def test_a_reward_that_is_not_finite_or_too_large_is_refused(call, reward, problem):
    with pytest.raises(ValueError, match=rf"^env: the reward from env\.step\(\) at step 3 of (scoring )?episode 1 {problem}"):
        run(call, Line(bad_reward=reward))


def test_a_large_finite_reward_is_refused_by_the_value_bound_not_called_infinite():
    # 1e25 / (1 - 0.999999) = 1e31 is over the bound of 1e30 that the CLI
    # puts on a JSON MDP's values.
    with pytest.raises(ValueError, match=r"^env: the reward from env\.step\(\) at step 3 of episode 1 is 1e25") as info:
        run("transfer", Line(bad_reward=1e25), gamma=0.999999)
    message = str(info.value)
    assert "not finite" not in message and "1e30" in message and "(1 - gamma)" in message
    # With gamma 0.99 the same reward bounds the values by 1e27: accepted.
    run("transfer", Line(bad_reward=1e25), gamma=0.99)
    # A JSON MDP with the same reward and discount, as a grid world.
    doc = {"gamma": 0.999999, "actions": [{"label": "a"}], "transitions": [[[[0, 1.0]]]], "rewards": [[1e25]]}
    with pytest.raises(ValueError, match=r"^map: rewards up to 1e25") as info:
        gym.make("action_transfer/GridWorld-v0", map=json.dumps(doc))
    assert "not finite" not in str(info.value)


def subset():
    env = gym.make("action_transfer/GridWorld-v0")
    return at.ActionSubset(env, at.ActionSet(env.unwrapped.action_transfer_space, [3, 5, 9]))


@pytest.mark.parametrize("bad", [1.5, 2.0, True, np.bool_(False), np.array([1]), "1", None, np.float32(1)])
def test_actions_must_be_integers(bad):
    sub = subset()
    with pytest.raises(ValueError, match=r"^action: expected an integer in Discrete\(3\)"):
        sub.action(bad)
    for env_id in ("action_transfer/GridWorld-v0", "action_transfer/ContinuousGridWorld-v0"):
        env = gym.make(env_id)
        env.reset(seed=0)
        with pytest.raises(ValueError, match=r"^action: expected an integer in Discrete\(164\)"):
            env.step(bad)
    levels = at.DiscretizedActions(gym.make("Pendulum-v1"), levels=5)
    with pytest.raises(ValueError, match=r"^action: expected an integer in Discrete\(5\)"):
        levels.action(bad)


def test_python_and_numpy_integers_are_actions():
    sub = subset()
    for good in (1, np.int64(1), np.int32(1), np.uint8(1), np.array(1)):
        assert sub.action(good) == 5
    env = gym.make("action_transfer/GridWorld-v0")
    env.reset(seed=0)
    for good in (163, np.int64(163), np.array(0, dtype=np.int16)):
        env.step(good)
    with pytest.raises(ValueError, match=r"^action: 164 is not in Discrete\(164\)"):
        env.step(164)
    with pytest.raises(ValueError, match=r"^action: -1 is not in Discrete\(3\)"):
        sub.action(-1)


def test_arguments_of_the_wrong_kind_name_themselves():
    env = gym.make("action_transfer/GridWorld-v0")
    space = env.unwrapped.action_transfer_space
    s = at.ActionSet(space, [1, 2])
    cases = [
        (lambda: at.transfer(None), "env"),
        (lambda: at.transfer("CartPole-v1", episodes=5), "env"),
        (lambda: at.learn(None), "env"),
        (lambda: at.action_space_of(None), "env"),
        (lambda: at.ActionSubset(None, s), "env"),
        (lambda: at.ActionSubset(env, None), "action_set"),
        (lambda: at.ActionSubset(env, [1, 2]), "action_set"),
        (lambda: at.ActionMask(None, s), "env"),
        (lambda: at.ActionMask(env, None), "action_set"),
        (lambda: at.ActionMask(env, s, dict_observation="yes"), "dict_observation"),
        (lambda: at.DiscretizedActions(None), "env"),
        (lambda: at.learn(env, "rtp"), "action_set"),
        (lambda: at.learn(Corridor(), episodes=5, eval_env=42), "eval_env"),
    ]
    for call, name in cases:
        with pytest.raises(ValueError, match=f"^{name}: "):
            call()


@pytest.mark.parametrize("bad", [(1.0,), 5, "ab", (2.0, 1.0), (np.nan, 1.0), (0.0, 1.0, 2.0)])
def test_value_range_must_be_a_pair_of_numbers(bad):
    with pytest.raises(ValueError, match="^value_range: "):
        at.transfer(Corridor(), episodes=5, value_range=bad)


@pytest.mark.parametrize("bad", [2**70, 2**64, -1, 1.5, True, "1"])
def test_seeds_are_integers_from_0_to_2_to_the_64_minus_1(bad):
    space = at.ActionSpace.plain(8)
    calls = [
        lambda: at.transfer(Corridor(), episodes=5, seed=bad),
        lambda: at.transfer(gym.make("action_transfer/GridWorld-v0"), episodes=5, seed=bad),
        lambda: at.learn(Corridor(), episodes=5, seed=bad),
        lambda: at.learn(gym.make("action_transfer/GridWorld-v0"), episodes=5, seed=bad),
        lambda: at.ActionSet.random_subset(space, 3, bad),
    ]
    for call in calls:
        with pytest.raises(ValueError, match=r"^seed: .*from 0 to 2\*\*64 - 1 or None"):
            call()
    with pytest.raises(ValueError, match=r"^eval_seed: .*from 0 to 2\*\*64 - 1 - 10 or None"):
        at.learn(Corridor(), episodes=5, eval_seed=bad if bad != 2**70 else 2**64 - 10)


def test_the_largest_seeds_are_accepted():
    top = 2**64 - 1
    # Five episodes learn nothing: the diagnostics say so.
    with expected_warnings("no auxiliary episode reached a terminal state", "greedy only in states where they were never tried", "visited fewer times than there are actions"):
        s = at.transfer(gym.wrappers.TimeLimit(Corridor(), 20), episodes=5, seed=top)
    assert s.seed == top
    curves = at.learn(gym.wrappers.TimeLimit(Corridor(), 20), episodes=5, checkpoint_every=5, seed=top,
                      eval_episodes=2, eval_seed=top - 2)
    assert (curves.seed, curves.eval_seed) == (top, top - 2)
    assert at.ActionSet.random_subset(at.ActionSpace.plain(8), 3, top).seed == top


@pytest.mark.parametrize("builtin", [True, False])
def test_bad_numbers_name_the_argument_first(builtin):
    env = gym.make("action_transfer/GridWorld-v0") if builtin else Corridor()
    for kwargs in ({"epsilon": 2.0}, {"epsilon": -0.5}, {"alpha": -0.1}, {"alpha": 1.5}, {"tile_width": -1.0},
                   {"tilings": 0}, {"tilings": 10**6}, {"runs": 10**9}, {"runs": 0},
                   {"initial_q": float("inf")}, {"checkpoint_every": 0}):
        (name,) = kwargs
        with pytest.raises(ValueError, match=f"^{name}(:| is)") as info:
            at.learn(env, **{"episodes": 10, **kwargs})
        assert "invalid parameter" not in str(info.value)
