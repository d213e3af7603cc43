"""Solutions, agents and sets pickle: what comes back equals what went in
(values bit for bit), as a saved file does, so they cross process pools."""

from __future__ import annotations

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest

import action_transfer as at


def test_a_solution_pickles_whole():
    env = gym.make("action_transfer/GridWorld-v0", map="aux_a")
    solution = at.solve_auxiliary(env, episodes=3000, seed=2)
    back = pickle.loads(pickle.dumps(solution))
    assert isinstance(back, at.AuxiliarySolution)
    assert np.array_equal(back.q, solution.q)
    assert back.regular == solution.regular and back.rtp == solution.rtp
    assert back.diagnostics == solution.diagnostics
    assert [back.greedy(s) for s in range(20)] == [solution.greedy(s) for s in range(20)]
    assert pickle.loads(pickle.dumps(solution.regular)) == solution.regular


def test_an_agent_pickles_whole():
    env = gym.make("action_transfer/GridWorld-v0", map="aux_a")
    curves = at.learn(env, episodes=200, runs=1, seed=1, keep_agents=True)
    agent = curves.agents[0]
    back = pickle.loads(pickle.dumps(agent))
    assert isinstance(back, at.LearnedAgent)
    assert np.array_equal(back.q, agent.q)
    assert np.array_equal(back.q_values(np.arange(5)), agent.q_values(np.arange(5)))


def _features(obs):
    return [int(obs) % 7, 7 + int(obs) % 5]


def test_a_feature_hook_travels_with_the_pickle():
    env = gym.make("FrozenLake-v1", is_slippery=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", at.TransferWarning)
        solution = at.solve_auxiliary(env, episodes=300, seed=1, rtp=False, features=(_features, 12, 2))
        unpicklable = at.solve_auxiliary(env, episodes=20, seed=1, rtp=False, features=(lambda o: [int(o) % 7], 7, 1))
    back = pickle.loads(pickle.dumps(solution))
    assert [back.greedy(s) for s in range(16)] == [solution.greedy(s) for s in range(16)]
    with pytest.raises((pickle.PicklingError, AttributeError, TypeError)):
        pickle.dumps(unpicklable)
