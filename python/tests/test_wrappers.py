"""ActionSubset, ActionMask and DiscretizedActions as Gymnasium wrappers:
the masks each offers, in each library's convention and of the right
length, Gymnasium's checker, and sets from another action space."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import action_transfer as at

from test_callback import Corridor

KEPT = [3, 41, 42, 100, 163]


def grid():
    return gym.make("action_transfer/GridWorld-v0", map="aux_a")


def kept_set(env):
    return at.ActionSet(env.unwrapped.action_transfer_space, KEPT, [1, 2, 3, 4, 10])


def strict_check_env(env):
    """Gymnasium's checker with every warning an error, except the one it
    gives for any wrapper (that the environment is not its own unwrapped
    version): checking a wrapper is the point here."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=r".*is different from the unwrapped version")
        check_env(env, skip_render_check=True)


def mask_lookup(env):
    """The mask as sb3-contrib finds it (``get_action_masks`` calls
    ``action_masks`` found by ``get_wrapper_attr`` on each environment of
    its vector environment), from under two more wrappers."""
    outer = gym.wrappers.RecordEpisodeStatistics(gym.wrappers.TimeLimit(env, 50))
    return outer.get_wrapper_attr("action_masks")()


def test_action_subset_masks_its_own_reduced_space():
    env = grid()
    sub = at.ActionSubset(env, kept_set(env))
    assert sub.action_space == gym.spaces.Discrete(5)
    mask = mask_lookup(sub)
    assert mask.dtype == np.bool_ and mask.shape == (sub.action_space.n,) and mask.all()
    # Even above an ActionMask of the full space, the reduced space's own
    # mask is the one found.
    stacked = at.ActionSubset(at.ActionMask(env, kept_set(env)), kept_set(env))
    assert mask_lookup(stacked).shape == (5,)


def test_action_subset_declares_the_kept_actions_structure():
    env = grid()
    sub = at.ActionSubset(env, kept_set(env))
    space = at.action_space_of(sub)
    labels = [env.unwrapped.actions[a].label for a in KEPT]
    assert [label for label, _, _ in space.actions] == labels == sub.labels
    assert [p for _, _, p in space.actions] == [env.unwrapped.actions[a].p for a in KEPT]
    assert space.groups == ["N", "S", "E", "W"]
    assert [g for _, g, _ in space.actions] == ["N", "S", "S", "E", "W"]


def test_action_mask_offers_the_set_in_each_convention():
    env = grid()
    s = kept_set(env)
    masked = at.ActionMask(env, s)
    assert masked.action_space == env.action_space == gym.spaces.Discrete(164)
    assert masked.observation_space == env.observation_space
    expected = np.zeros(164, dtype=bool)
    expected[KEPT] = True
    # sb3-contrib: action_masks(), bool, full length, found through wrappers.
    for mask in (masked.action_masks(), mask_lookup(masked)):
        assert mask.dtype == np.bool_ and mask.shape == (164,)
        np.testing.assert_array_equal(mask, expected)
    # Gymnasium (Taxi): info["action_mask"], int8, in reset and step.
    obs, info = masked.reset(seed=3)
    assert obs in env.observation_space
    infos = [info] + [masked.step(a)[4] for a in (0, 3, 163)]
    for info in infos:
        assert info["action_mask"].dtype == np.int8 and info["action_mask"].shape == (164,)
        np.testing.assert_array_equal(info["action_mask"], expected.astype(np.int8))
    # A mask handed out is a copy: changing it changes nothing.
    masked.action_masks()[:] = False
    infos[0]["action_mask"][:] = 0
    np.testing.assert_array_equal(masked.action_masks(), expected)
    # Actions pass through unchanged, masked or not.
    masked.reset(seed=3)
    env2 = grid()
    env2.reset(seed=3)
    for a in (0, 3, 163, 1):
        assert masked.step(a)[:4] == env2.step(a)[:4]


def test_action_mask_as_a_dict_observation():
    env = grid()
    masked = at.ActionMask(env, kept_set(env), dict_observation=True)
    space = masked.observation_space
    assert isinstance(space, gym.spaces.Dict) and set(space.keys()) == {"observation", "action_mask"}
    assert space["observation"] == env.observation_space
    assert space["action_mask"] == gym.spaces.Box(0, 1, (164,), np.int8)
    obs, info = masked.reset(seed=1)
    assert obs in space
    np.testing.assert_array_equal(obs["action_mask"], info["action_mask"])
    assert obs["action_mask"][KEPT].all() and obs["action_mask"].sum() == len(KEPT)
    obs, *_ = masked.step(3)
    assert obs in space


def levels_subset():
    levels = at.DiscretizedActions(gym.make("Pendulum-v1"), levels=9)
    return at.ActionSubset(levels, at.ActionSet(at.action_space_of(levels), [0, 4, 8]))


@pytest.mark.parametrize("make", [
    lambda: at.ActionSubset(grid(), kept_set(grid())),
    lambda: at.ActionMask(grid(), kept_set(grid())),
    lambda: at.ActionMask(grid(), kept_set(grid()), dict_observation=True),
    lambda: at.DiscretizedActions(gym.make("Pendulum-v1"), levels=9),
    lambda: levels_subset(),
], ids=["ActionSubset", "ActionMask", "ActionMask-dict", "DiscretizedActions", "ActionSubset-of-levels"])
def test_wrappers_pass_gymnasiums_checker_and_remake_from_their_spec(make):
    env = make()
    strict_check_env(env)
    # RecordConstructorArgs: the spec records the wrapper and its arguments,
    # so gym.make(spec) builds the same thing again.
    again = gym.make(env.spec)
    assert type(again) is type(env)
    assert again.action_space == env.action_space and again.observation_space == env.observation_space
    if hasattr(env, "action_masks"):
        np.testing.assert_array_equal(again.action_masks(), env.action_masks())


def test_a_set_from_another_action_space_is_refused_as_learn_refuses_it():
    # A set of 41 force levels (MountainCarContinuous) on a corridor with
    # 41 plain actions: the same number of actions, another space.
    car = at.DiscretizedActions(gym.make("MountainCarContinuous-v0"), levels=41, name="force")
    foreign = at.ActionSet(at.action_space_of(car), [0, 20, 40])
    corridor = gym.wrappers.TimeLimit(Corridor(actions=41), 50)
    messages = set()
    for call in (lambda: at.ActionSubset(corridor, foreign), lambda: at.ActionMask(corridor, foreign),
                 lambda: at.learn(corridor, foreign, episodes=5)):
        with pytest.raises(ValueError, match="^action_set: the set is over another action space") as info:
            call()
        messages.add(str(info.value))
    assert len(messages) == 1
    # A set over the corridor's own (plain) space is taken by all three.
    own = at.ActionSet(at.action_space_of(corridor), [0, 1, 2])
    at.ActionSubset(corridor, own)
    at.ActionMask(corridor, own)
    at.learn(corridor, own, episodes=5, checkpoint_every=5, eval_episodes=1)
