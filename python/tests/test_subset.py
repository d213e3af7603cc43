"""ActionSubset, DiscretizedActions, ActionSet objects."""

from __future__ import annotations

import copy
import pickle

import gymnasium as gym
import numpy as np
import pytest

import action_transfer as at


class Spy(gym.Wrapper):
    """Records the actions the wrapped environment receives."""

    def __init__(self, env):
        super().__init__(env)
        self.received = []

    def step(self, action):
        self.received.append(action)
        return self.env.step(action)


def test_action_subset_maps_each_reduced_action_to_its_original():
    env = gym.make("action_transfer/GridWorld-v0", map="aux_a")
    space = env.unwrapped.action_transfer_space
    kept = [3, 41, 42, 100, 163]
    s = at.ActionSet(space, kept, [1, 2, 3, 4, 10])
    spy = Spy(env)
    sub = at.ActionSubset(spy, s)
    assert sub.action_space == gym.spaces.Discrete(5)
    sub.reset(seed=0)
    for i in range(5):
        sub.step(i)
    assert spy.received == kept
    assert [env.unwrapped.actions[a].label for a in spy.received] == s.labels == sub.labels
    np.testing.assert_allclose(sub.relevance, np.array([1, 2, 3, 4, 10]) / 20)
    # The reduced space's own mask (ActionMask masks the full space).
    mask = sub.action_masks()
    assert mask.shape == (5,) and mask.all()
    with pytest.raises(ValueError, match="action"):
        sub.step(5)


def test_action_subset_refuses_a_set_of_another_size():
    env = gym.make("FrozenLake-v1")
    s = at.ActionSet.full(at.ActionSpace.plain(3))
    with pytest.raises(ValueError, match="action_set"):
        at.ActionSubset(env, s)


def test_discretized_actions():
    env = at.DiscretizedActions(gym.make("Pendulum-v1"), levels=41)
    assert env.action_space == gym.spaces.Discrete(41)
    assert env.values[0] == -2.0 and env.values[-1] == 2.0 and env.values[20] == 0.0
    spy_values = [env.action(i)[0] for i in (0, 20, 40)]
    assert spy_values == [-2.0, 0.0, 2.0]
    space = at.action_space_of(env)
    assert len(space) == 41 and space.actions[40] == ("+2.000", "torque", 2.0)
    with pytest.raises(ValueError, match="levels"):
        at.DiscretizedActions(gym.make("Pendulum-v1"), levels=1)
    with pytest.raises(ValueError, match="env"):
        at.DiscretizedActions(gym.make("FrozenLake-v1"))


def test_action_set_round_trips():
    env = gym.make("action_transfer/GridWorld-v0")
    space = env.unwrapped.action_transfer_space
    s = at.ActionSet(space, [0, 5, 80], [0.5, 0.25, 0.25])
    again = at.ActionSet.from_json(s.to_json(), space)
    assert again == s and again.to_json() == s.to_json()
    assert s.groups == ["N", "N", "S"] and s.params == [0.5, 0.55, 0.89]
    assert pickle.loads(pickle.dumps(s)) == s
    assert copy.deepcopy(s) == s
    assert pickle.loads(pickle.dumps(space)) == space
    assert s.labels == ["N0.50", "N0.55", "S0.89"] and 5 in s and 6 not in s
    with pytest.raises(ValueError, match="text"):
        at.ActionSet.from_json('{"actions": [{"label": "X0.50", "relevance": 1}]}', space)
    with pytest.raises(ValueError, match="actions"):
        at.ActionSet(space, [0, 0])


def test_random_subset_is_reproducible():
    space = at.ActionSpace.plain(41)
    a = at.ActionSet.random_subset(space, 10, 7)
    assert len(a) == 10 and a == at.ActionSet.random_subset(space, 10, 7)
    with pytest.raises(ValueError, match="size"):
        at.ActionSet.random_subset(space, 42, 7)
