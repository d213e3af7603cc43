"""Seeds, round trips and the surface of ActionSet and Curves."""

from __future__ import annotations

import copy
import json
import pickle
import pydoc
import random

import gymnasium as gym
import numpy as np
import pytest

import action_transfer as at

from conftest import expected_warnings
from test_callback import Corridor


def corridor():
    return gym.wrappers.TimeLimit(Corridor(), 30)


def test_seed_none_draws_a_seed_and_records_it():
    a = at.transfer(corridor(), episodes=30, seed=None)
    b = at.transfer(corridor(), episodes=30, seed=None)
    assert isinstance(a.seed, int) and isinstance(b.seed, int)
    assert a.seed != b.seed  # 64 random bits each
    assert json.loads(a.to_json())["seed"] == a.seed
    # The recorded seed gives the same set again.
    assert at.transfer(corridor(), episodes=30, seed=a.seed) == a
    # On a built-in world too.
    grid = gym.make("action_transfer/GridWorld-v0", map="aux_a")
    # 200 episodes are far too few for 164 actions: the diagnostics say so.
    with expected_warnings("greedy only in states where they were never tried", "visited fewer times than there are actions"):
        s = at.transfer(grid, episodes=200, seed=None)
        assert at.transfer(grid, episodes=200, seed=s.seed) == s


def test_learn_records_the_seeds_it_used():
    curves = at.learn(corridor(), episodes=20, checkpoint_every=10, seed=None, eval_seed=None, eval_episodes=2)
    assert isinstance(curves.seed, int) and isinstance(curves.eval_seed, int)
    again = at.learn(corridor(), episodes=20, checkpoint_every=10, seed=curves.seed, eval_seed=curves.eval_seed,
                     eval_episodes=2)
    np.testing.assert_array_equal(again.values, curves.values)
    assert at.learn(corridor(), episodes=20, checkpoint_every=10, seed=7).seed == 7
    grid = gym.make("action_transfer/GridWorld-v0")
    built_in = at.learn(grid, episodes=20, checkpoint_every=10, seed=None)
    assert isinstance(built_in.seed, int) and built_in.eval_seed is None
    np.testing.assert_array_equal(at.learn(grid, episodes=20, checkpoint_every=10, seed=built_in.seed).values,
                                  built_in.values)


def test_random_subsets_record_their_seed():
    space = at.ActionSpace.plain(41)
    s = at.ActionSet.random_subset(space, 10)
    assert isinstance(s.seed, int) and json.loads(s.to_json())["seed"] == s.seed
    assert at.ActionSet.random_subset(space, 10, s.seed) == s
    assert at.ActionSet.random_subset(space, 10, 7).seed == 7


def awkward_sets():
    """Sets whose relevance does not sum to one exactly in floating point."""
    rng = random.Random(0)
    for n in (2, 5, 20, 164):
        space = at.ActionSpace.plain(n)
        for _ in range(25):
            k = rng.randint(1, n)
            actions = rng.sample(range(n), k)
            yield at.ActionSet(space, actions, [rng.random() + 1e-3 for _ in actions])


def test_pickle_and_json_round_trips_are_exact():
    sets = list(awkward_sets())
    grid = gym.make("action_transfer/GridWorld-v0", map="aux_a")
    with expected_warnings("so it transfers little"):
        sets.append(at.transfer(grid, episodes=20_000, seed=1))
    sets.append(at.transfer(corridor(), episodes=100, seed=1))
    for s in sets:
        for again in (pickle.loads(pickle.dumps(s)), at.ActionSet.from_json(s.to_json(), s.space), copy.deepcopy(s)):
            assert again == s
            assert again.relevance == s.relevance and again.to_json() == s.to_json()
        # A set built from another set's actions and relevance is that set,
        # up to its provenance.
        rebuilt = at.ActionSet(s.space, s.actions, s.relevance)
        assert rebuilt.relevance == s.relevance


def test_relevance_that_does_not_sum_to_one_is_still_normalised():
    s = at.ActionSet(at.ActionSpace.plain(4), [0, 2], [1.0, 3.0])
    assert s.relevance == [0.25, 0.75]
    doc = '{"actions": [{"index": 1, "relevance": 2}, {"index": 3, "relevance": 6}]}'
    assert at.ActionSet.from_json(doc, at.ActionSpace.plain(4)).relevance == [0.25, 0.75]


@pytest.mark.parametrize("cls", [at.ActionSet, at.ActionSpace])
def test_no_ordering_in_the_surface(cls):
    for name in ("__lt__", "__le__", "__gt__", "__ge__"):
        assert name not in vars(cls), name
    assert "__lt__" not in pydoc.render_doc(cls)
    s = at.ActionSet.full(at.ActionSpace.plain(3))
    x = s if cls is at.ActionSet else s.space
    with pytest.raises(TypeError):
        x < x  # noqa: B015
    assert x == copy.copy(x) and not (x != copy.copy(x))


def test_curves_name_best_so_far_and_current_performance():
    grid = gym.make("action_transfer/GridWorld-v0")
    curves = at.learn(grid, episodes=300, runs=3, checkpoint_every=100, seed=2)
    np.testing.assert_allclose(curves.best_mean, curves.best.mean(axis=0), rtol=1e-15)
    np.testing.assert_allclose(curves.value_mean, curves.values.mean(axis=0), rtol=1e-15)
    # The former names stay, as aliases.
    assert curves.mean is curves.best_mean and curves.raw_mean is curves.value_mean
    # Best-so-far is never below the current value after learning began.
    assert np.all(curves.best[:, 1:] >= curves.values[:, 1:])
